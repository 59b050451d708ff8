"""An independent collision check of the MotionBenchMaker Panda, shared by the tests.

It is built from the URDF itself (``pin.buildGeomFromUrdf`` for the collision objects, their
joints and placements; every pair, the SRDF's pairs removed; a scene's shapes as coal primitives
made here) and asks ``computeCollisions`` / ``computeDistances``: none of the toolkit's collision
code (its geometry loader, its coal geometries, its pair list, its screens). Each mesh is read
again by the few lines of :func:`obj_triangles` into a coal BVH: coal 3.0.3's assimp loader, which
buildGeomFromUrdf uses, joins the wrong vertices in a multi-part OBJ (the Panda's link6.obj: 9
parts), which made a reference that disagreed with the file on 3 configurations in 1,000.
"""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

MBM = Path(__file__).parent / "data" / "mbm" / "panda"


def obj_triangles(path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a Wavefront OBJ file (its polygons split into fans)."""
    V, F = [], []
    with open(path) as fh:
        for line in fh:
            w = line.split()
            if w and w[0] == "v":
                V.append([float(x) for x in w[1:4]])
            elif w and w[0] == "f":
                idx = [int(x.split("/")[0]) for x in w[1:]]
                idx = [i - 1 if i > 0 else len(V) + i for i in idx]
                F += [[idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1)]
    return np.array(V), np.array(F)


def bvh(path):
    """A coal BVH of the OBJ file at ``path``, read by :func:`obj_triangles`."""
    V, F = obj_triangles(path)
    model = coal.BVHModelOBBRSS()
    model.beginModel(len(F), len(V))
    model.addVertices(V)
    model.addTriangles(F)
    model.endModel()
    return model


def primitive(shape):
    """The coal geometry of a primitive :class:`planner.collision.Shape` (box, sphere, cylinder, capsule)."""
    d = shape.dims
    return {
        "box": lambda: coal.Box(*d),
        "sphere": lambda: coal.Sphere(d[0]),
        "cylinder": lambda: coal.Cylinder(d[0], d[1]),
        "capsule": lambda: coal.Capsule(d[0], d[1]),
    }[shape.kind]()


class Independent:
    """The Panda's URDF meshes (BVH) and a scene's primitives in a Pinocchio GeometryModel.

    ``model`` is the arm's Pinocchio model (the MBM Panda's, ``arm.model``); ``scene`` a
    :class:`planner.collision.Scene` or None (the arm alone). World pairs the scene allows are
    left out, as the SRDF's self pairs are.
    """

    def __init__(self, model, scene):
        self.model = model
        self.data = model.createData()
        g = pin.buildGeomFromUrdf(model, str(MBM / "panda.urdf"), pin.COLLISION, package_dirs=[str(MBM)])
        links = len(g.geometryObjects)
        for obj in g.geometryObjects:
            assert np.all(obj.meshScale == 1.0)
            obj.geometry = bvh(obj.meshPath)
        g.addAllCollisionPairs()
        with open(MBM / "panda.srdf") as fh:
            pin.removeCollisionPairsFromXML(model, g, fh.read())
        for obj in [] if scene is None else scene.objects:
            for k, shape in enumerate(obj.shapes):
                placement = pin.SE3(shape.pose[:3, :3], shape.pose[:3, 3])
                gid = g.addGeometryObject(
                    pin.GeometryObject(f"{obj.name}/{k}", 0, placement, primitive(shape))
                )
                for i in range(links):
                    if not scene.is_allowed(g.geometryObjects[i].name.rsplit("_", 1)[0], obj.name):
                        g.addCollisionPair(pin.CollisionPair(i, gid))
        self.geometry = g
        self.gdata = pin.GeometryData(g)

    def closer_than(self, q, distance: float) -> bool:
        """Whether some pair is closer than ``distance`` [m] (coal's security margin) at q."""
        for request in self.gdata.collisionRequests:
            request.security_margin = distance
        return pin.computeCollisions(self.model, self.data, self.geometry, self.gdata, q, True)

    def in_collision(self, q) -> bool:
        """Whether some pair is in contact at q."""
        return self.closer_than(q, 0.0)

    def clearance(self, q) -> float:
        """The least distance over the pairs [m]; 0 where a pair is in contact."""
        if self.closer_than(q, 0.0):
            return 0.0
        pin.computeDistances(self.model, self.data, self.geometry, self.gdata, q)
        return min(r.min_distance for r in self.gdata.distanceResults)
