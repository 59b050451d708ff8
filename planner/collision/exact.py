"""The exact model: the arm's own shapes and the scene's, as a Pinocchio GeometryModel over coal.

Each shape becomes one coal geometry: a primitive as the coal primitive of the same sizes
(``Box``, ``Sphere``, ``Cylinder``, ``Capsule``); a mesh marked convex as a ``coal.Convex``
built from its own vertices and triangles (a solid: GJK/EPA, signed distances); any other mesh
as a ``BVHModelOBBRSS`` of its triangles (its surface, as MoveIt/FCL treat meshes). The arm's
shapes hang on their joints (``Body.joint``), the scene's on the universe (joint 0). Each exact
pair of :class:`~planner.collision.CollisionModel` (a body against an object, or two bodies) is
the set of coal pairs between their shapes.

Contact means "distance < margin": every coal collision request carries the margin as its
``security_margin``. Distances come from coal's ``computeDistance`` (negative in penetration
for convex pairs), GJK run to a relative tolerance :data:`GJK_TOLERANCE` (the returned distance
d is within GJK_TOLERANCE·d of the truth): the lower bounds of
:meth:`~planner.collision.CollisionModel.pair_lower_bounds` subtract :data:`DISTANCE_TOL`, more
than that for any distance below 1 km.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from planner._silence import silenced
from planner.collision.shapes import Shape

__all__ = ["ExactModel", "coal_geometry", "GJK_TOLERANCE", "DISTANCE_TOL"]

#: coal's GJK (relative) and EPA tolerance, set on every request.
GJK_TOLERANCE = 1e-9
#: [m] what an exact distance may exceed the truth by: the lower bounds subtract it.
DISTANCE_TOL = 1e-6


def coal_geometry(shape: Shape):
    """Return the coal geometry of a shape (in its own frame; the pose is the placement)."""
    import coal

    if shape.kind == "box":
        return coal.Box(*shape.dims)
    if shape.kind == "sphere":
        return coal.Sphere(shape.dims[0])
    if shape.kind == "cylinder":
        return coal.Cylinder(shape.dims[0], shape.dims[1])
    if shape.kind == "capsule":
        return coal.Capsule(shape.dims[0], shape.dims[1])
    assert shape.vertices is not None and shape.faces is not None  # a mesh (checked by Shape)
    vertices = np.asarray(shape.vertices, dtype=float)
    faces = np.asarray(shape.faces, dtype=np.int64)
    if shape.convex:
        points = coal.StdVec_Vec3s()
        for v in vertices:
            points.append(v)
        triangles = coal.StdVec_Triangle()
        for a, b, c in faces.tolist():
            triangles.append(coal.Triangle(a, b, c))
        return coal.Convex(points, triangles)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices))
    bvh.addVertices(vertices)
    bvh.addTriangles(faces)
    bvh.endModel()
    return bvh


class ExactModel:
    """The exact shapes of an arm and a world, and the coal pairs of each exact pair.

    Parameters
    ----------
    arm : planner.robots.Arm
        Its Pinocchio model places the joints.
    bodies : sequence of Body
        The arm's bodies (``ArmGeometry.bodies``).
    world : sequence of (str, tuple of Shape)
        The scene's objects: name and shapes, posed in the base frame.
    pairs : sequence of (kind, a, b)
        The exact pairs: ("world", body, object) or ("self", body, body).
    margin : float
        [m] the security margin of every collision request.
    """

    def __init__(self, arm, bodies, world, pairs, *, margin: float):
        import coal

        self._model = arm.model
        self._data = self._model.createData()
        gm = pin.GeometryModel()
        body_geoms: list[list[int]] = []
        with silenced():
            for body in bodies:
                ids = []
                for i, shape in enumerate(body.shapes):
                    obj = pin.GeometryObject(
                        f"{body.name}/{i}", body.joint, pin.SE3(np.array(shape.pose)), coal_geometry(shape)
                    )
                    ids.append(gm.addGeometryObject(obj))
                body_geoms.append(ids)
            world_geoms: list[list[int]] = []
            for name, shapes in world:
                ids = []
                for i, shape in enumerate(shapes):
                    placement = pin.SE3(np.array(shape.pose))
                    obj = pin.GeometryObject(f"{name}/{i}", 0, placement, coal_geometry(shape))
                    ids.append(gm.addGeometryObject(obj))
                world_geoms.append(ids)
        self.ranges: list[range] = []
        count = 0
        for kind, a, b in pairs:
            other = world_geoms[b] if kind == "world" else body_geoms[b]
            start = count
            for i in body_geoms[a]:
                for j in other:
                    gm.addCollisionPair(pin.CollisionPair(i, j))
                    count += 1
            self.ranges.append(range(start, count))
        self.geometry_model = gm
        self.geometry_data = pin.GeometryData(gm)
        for req in [*self.geometry_data.collisionRequests, *self.geometry_data.distanceRequests]:
            # GJK stops when ‖v‖² − v·w ≤ GJK_TOLERANCE ‖v‖² (v the nearest point of its simplex,
            # w the support point along −v): the true distance is then ≥ (1 − GJK_TOLERANCE)·‖v‖.
            # (coal 3.0.3's absolute duality-gap criterion is not safe: it returned 143 µm for two
            # touching Panda links with a tolerance of 1e-6.)
            req.gjk_convergence_criterion = coal.GJKConvergenceCriterion.Default
            req.gjk_convergence_criterion_type = coal.GJKConvergenceCriterionType.Relative
            req.gjk_tolerance = GJK_TOLERANCE
            req.epa_tolerance = GJK_TOLERANCE
        for req in self.geometry_data.collisionRequests:
            req.security_margin = float(margin)
            req.enable_contact = False

    def place(self, q: np.ndarray) -> None:
        """Place every geometry at configuration q (n,) (checked by the caller)."""
        pin.updateGeometryPlacements(self._model, self._data, self.geometry_model, self.geometry_data, q)

    def collides(self, e: int) -> bool:
        """Whether exact pair e is closer than the margin at the last placed q."""
        gm, gd = self.geometry_model, self.geometry_data
        return any(pin.computeCollision(gm, gd, k) for k in self.ranges[e])

    def distance(self, e: int) -> float:
        """Return coal's distance [m] of exact pair e at the last placed q (min over its shapes).

        Negative in penetration (for convex pairs: minus the depth); inf for a pair without shapes.
        """
        gm, gd = self.geometry_model, self.geometry_data
        return min((pin.computeDistance(gm, gd, k).min_distance for k in self.ranges[e]), default=np.inf)
