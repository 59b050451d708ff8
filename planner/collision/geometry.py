"""An arm's collision geometry read from its URDF (and SRDF): exact bodies and their proxy.

What is read
------------
* **URDF** ``<collision>`` elements of every link: ``<box size>``, ``<cylinder radius length>``,
  ``<sphere radius>``, ``<capsule radius length>`` and ``<mesh filename scale>`` at their
  ``<origin xyz rpy>`` (R = Rz(yaw) Ry(pitch) Rx(roll)). Meshes: Wavefront OBJ files are read
  by this module's own parser; every other format (STL, COLLADA DAE, PLY, ...) through coal's
  mesh loader (assimp). coal 3.0's loader drops the vertex offset of the second and later
  meshes of one file node (a multi-material OBJ such as the Panda's ``link6.obj``, many DAE
  files): its triangles then join unrelated vertices. OBJ files never go through it; a file
  it loads with vertices that no triangle uses (the sign of that defect) is refused with a
  message rather than used.
* **Mesh paths**: ``package://<pkg>/<rest>`` is looked for as ``<A>/<pkg>/<rest>`` and then
  ``<A>/<rest>`` for A = the URDF's folder and each of its parents, nearest first;
  ``file://<path>`` and plain paths are taken as given, relative ones against the URDF's
  folder.
* **SRDF** ``<disable_collisions link1 link2>``: the pairs never checked. An SRDF naming a link
  the URDF does not have is refused (a typo would silently enable or disable a pair).
* **Spherized URDF** (``spheres=``): the ``<collision><sphere>`` elements of each link, centred
  at their origin, the link frame being the URDF's. Every link with spheres must be a link of
  the URDF with collision geometry, placed identically (compared at the zero configuration, the
  joints the arm locks at their values); anything else is refused. A body the file gives no
  sphere gets fitted ones.

Where each body is
------------------
A link's frame is taken from the :class:`~planner.robots.Arm`'s Pinocchio model
(``model.frames``: ``parentJoint``, ``placement``): after ``buildReducedModel``, links moved
by locked joints (the Panda's fingers) stay on their parent joint at the locked value. A body
is placed in the frame of its joint (0 = base); see :mod:`planner.collision.bodies`.

Mesh convexity
--------------
A mesh is marked ``convex`` only when :func:`mesh_is_convex` proves it to be its own convex
hull within :data:`CONVEX_TOL` (a distance computer may then use the hull, which contains the
mesh and is at most that far outside it).

XML safety: every XML file is read whole after a size check (:data:`MAX_XML_BYTES`) and refused
when it holds a DOCTYPE or an ENTITY declaration (the entity-expansion bombs need them), then
parsed by :mod:`xml.etree.ElementTree`.
"""

from __future__ import annotations

import hashlib
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from planner._checks import MAX_LENGTH, as_path, file_problem, show
from planner._silence import silenced
from planner.collision.bodies import ArmGeometry, Body
from planner.collision.shapes import MAX_MESH_FACES, MAX_MESH_VERTICES, Shape
from planner.errors import InvalidInput

__all__ = [
    "GeometrySource",
    "load_geometry",
    "read_mesh",
    "mesh_is_convex",
    "resolve_mesh_path",
    "read_srdf",
    "read_sphere_model",
    "MAX_XML_BYTES",
    "MAX_MESH_BYTES",
    "MAX_COLLISIONS",
    "CONVEX_TOL",
]

#: Largest URDF, SRDF or spherized URDF read [bytes].
MAX_XML_BYTES = 50_000_000
#: Largest mesh file read [bytes].
MAX_MESH_BYTES = 200_000_000
#: Most ``<collision>`` elements (and spheres) read from one file.
MAX_COLLISIONS = 10_000
#: Distance [m] within which a mesh must lie on its convex hull's surface to count as convex
#: (the Panda's collision meshes, exported with 6 decimals, are within 0.41 mm of their hulls).
CONVEX_TOL = 5e-4

_DECLARATION = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


def read_xml(path: str, what: str) -> ET.Element:
    """Parse an XML file safely and return its root element.

    Refuses a missing file, one larger than :data:`MAX_XML_BYTES`, and any DOCTYPE or ENTITY
    declaration (InvalidInput naming ``what`` and the file).
    """
    if (why := file_problem(path, what)) is not None:
        raise InvalidInput(why)
    if os.path.getsize(path) > MAX_XML_BYTES:
        raise InvalidInput(f"{what} {path}: larger than {MAX_XML_BYTES} bytes")
    with open(path, "rb") as fh:
        data = fh.read(MAX_XML_BYTES + 1)
    if _DECLARATION.search(data):
        raise InvalidInput(f"{what} {path}: DOCTYPE and ENTITY declarations are refused (XML bombs use them)")
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise InvalidInput(f"{what} {path}: not well-formed XML ({exc})") from None


def _floats(text: str | None, n: int | tuple[int, ...], where: str) -> np.ndarray:
    """Parse ``n`` (or one of the counts ``n``) whitespace-separated numbers; InvalidInput otherwise."""
    counts = (n,) if isinstance(n, int) else n
    parts = (text or "").split()
    try:
        values = np.array([float(p) for p in parts], dtype=float)
    except ValueError:
        values = None
    if values is None or len(parts) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise InvalidInput(f"{where}: expected {want} numbers, got {show(text)}")
    if not np.all(np.isfinite(values)):
        raise InvalidInput(f"{where}: expected finite numbers, got {show(text)}")
    return values


def _attribute(element: ET.Element, key: str, where: str) -> str:
    value = element.get(key)
    if value is None:
        raise InvalidInput(f"{where}: <{element.tag}> needs a {key!r} attribute")
    return value


def _number(element: ET.Element, key: str, where: str) -> float:
    text = _attribute(element, key, where)
    try:
        return float(text)
    except ValueError:
        raise InvalidInput(f"{where}: {key} must be a number, got {show(text)}") from None


def origin_pose(element: ET.Element | None, where: str) -> np.ndarray:
    """Return the (4, 4) pose of a URDF ``<origin xyz rpy>`` (identity when absent).

    R = Rz(yaw) · Ry(pitch) · Rx(roll), the URDF convention.
    """
    T = np.eye(4)
    if element is None:
        return T
    x = _floats(element.get("xyz", "0 0 0"), 3, f"{where}: origin xyz")
    r, p, y = _floats(element.get("rpy", "0 0 0"), 3, f"{where}: origin rpy")
    if np.max(np.abs(x)) > MAX_LENGTH:
        raise InvalidInput(f"{where}: origin xyz beyond {MAX_LENGTH:g} m")
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = x
    return T


# -- meshes ------------------------------------------------------------------------------


def read_mesh(path, *, scale=(1.0, 1.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh file: vertices (V, 3) [file units × scale], faces (F, 3) int.

    OBJ by this module's parser, other formats by coal's loader (assimp); identical vertices
    are merged and triangles with a repeated vertex dropped. A negative scale product mirrors
    the mesh, so the triangles' order is reversed to keep them facing out.

    Raises
    ------
    InvalidInput
        Missing, too large (:data:`MAX_MESH_BYTES`) or unreadable file, more than
        ``MAX_MESH_VERTICES`` vertices or ``MAX_MESH_FACES`` triangles, a zero scale, or a
        file coal's loader reads wrongly (see the module notes).
    """
    path = as_path(path, "mesh path")
    s = np.asarray(scale, dtype=float).reshape(-1)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s == 0.0) or np.max(np.abs(s)) > 1e6:
        raise InvalidInput(f"mesh {path}: scale must be 3 finite non-zero numbers, got {show(scale)}")
    if (why := file_problem(path, "mesh")) is not None:
        raise InvalidInput(why)
    if os.path.getsize(path) > MAX_MESH_BYTES:
        raise InvalidInput(f"mesh {path}: larger than {MAX_MESH_BYTES} bytes")
    if path.lower().endswith(".obj"):
        V, F = _read_obj(path)
    else:
        _check_stl_count(path)
        V, F = _read_with_coal(path)
    if V.shape[0] > MAX_MESH_VERTICES or F.shape[0] > MAX_MESH_FACES:
        raise InvalidInput(
            f"mesh {path}: more than {MAX_MESH_VERTICES} vertices or {MAX_MESH_FACES} triangles"
        )
    if V.size and not np.all(np.isfinite(V)):
        raise InvalidInput(f"mesh {path}: a vertex is not finite")
    V, inverse = np.unique(V, axis=0, return_inverse=True)
    F = inverse.reshape(-1)[F] if F.size else F.reshape(0, 3)
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    V = V * s
    if np.prod(np.sign(s)) < 0:
        F = F[:, ::-1]
    return np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int64)


def _check_stl_count(path: str) -> None:
    """Refuse a binary STL whose header announces more than ``MAX_MESH_FACES`` triangles, before loading."""
    if not path.lower().endswith(".stl") or os.path.getsize(path) < 84:
        return
    with open(path, "rb") as fh:
        head = fh.read(84)
    if head[:5].lower() == b"solid" and b"facet" in head[5:].lower():
        return  # ASCII STL: its size cap bounds it
    count = int.from_bytes(head[80:84], "little")
    if count > MAX_MESH_FACES:
        raise InvalidInput(f"mesh {path}: its header announces {count} triangles, more than {MAX_MESH_FACES}")


def _read_obj(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Parse the ``v`` and ``f`` lines of a Wavefront OBJ (polygons fanned into triangles)."""
    vertices: list[list[float]] = []
    faces: list[tuple[int, int, int]] = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for number, line in enumerate(fh, 1):
            parts = line.split()
            if not parts or parts[0] not in ("v", "f"):
                continue
            try:
                if parts[0] == "v":
                    vertices.append([float(x) for x in parts[1:4]])
                    if len(vertices[-1]) != 3 or len(vertices) > MAX_MESH_VERTICES:
                        raise ValueError
                    continue
                idx = [int(p.split("/")[0]) for p in parts[1:]]
                n = len(vertices)
                idx = [i - 1 if i > 0 else n + i for i in idx]
                if len(idx) < 3 or min(idx) < 0 or max(idx) >= n:
                    raise ValueError
                faces.extend((idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1))
                if len(faces) > MAX_MESH_FACES:
                    raise ValueError
            except ValueError:
                raise InvalidInput(
                    f"mesh {path}: line {number} is not a valid OBJ vertex or face "
                    f"(or the mesh exceeds {MAX_MESH_VERTICES} vertices / {MAX_MESH_FACES} faces)"
                ) from None
    return np.array(vertices, dtype=float).reshape(-1, 3), np.array(faces, dtype=np.int64).reshape(-1, 3)


def _read_with_coal(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Load a mesh through coal's assimp loader and check that it read it whole."""
    import coal

    try:
        with silenced():
            model = coal.MeshLoader().load(path, np.ones(3))
    except (RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InvalidInput(f"mesh {path}: cannot be read ({first})") from None
    V = np.array(model.vertices(), dtype=float).reshape(-1, 3)
    F = np.empty((model.num_tris, 3), dtype=np.int64)
    for i in range(model.num_tris):
        t = model.tri_indices(i)
        F[i] = (t[0], t[1], t[2])
    if F.size and (F.min() < 0 or F.max() >= V.shape[0]):
        raise InvalidInput(f"mesh {path}: a triangle refers to a vertex that does not exist")
    if V.shape[0] and np.unique(F).size != V.shape[0]:
        raise InvalidInput(
            f"mesh {path}: coal's loader left {V.shape[0] - np.unique(F).size} of its {V.shape[0]} "
            "vertices unused, the sign that it joined the file's parts wrongly (several meshes in "
            "one node); export the collision mesh as one part, or as OBJ"
        )
    return V, F


def mesh_is_convex(vertices, faces, *, tol: float = CONVEX_TOL) -> bool:
    """Return True when the mesh is its own convex hull's surface, within ``tol`` [m].

    Checked, with H the convex hull of the vertices (planes n_k · x + d_k ≤ 0, unit n_k):

    * the mesh is closed (every edge in exactly two triangles);
    * every triangle T lies within ``tol`` of ∂H: its depth max_{p ∈ T} min_k −(n_k · p + d_k)
      is at most ``tol``. It is bounded first by min_k max_{v ∈ T} −(n_k · v + d_k) (the depth
      is a minimum of affine functions), and where that bound is above ``tol`` it is computed
      exactly by a small linear program over T's barycentric coordinates;
    * its area is within a relative 1e-4 of H's, and its volume |Σ a · (b × c)| / 6 is at least
      vol(H) − tol · area(H), so that no part of H is missing from the solid.

    The hull then contains the solid and reaches at most ``tol`` beyond its surface.
    """
    from scipy.optimize import linprog
    from scipy.spatial import ConvexHull, QhullError

    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    if V.shape[0] < 4 or F.shape[0] < 4:
        return False
    edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    if np.any(counts != 2):
        return False
    try:
        hull = ConvexHull(V)
    except (QhullError, ValueError):
        return False
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    area = 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())
    volume = abs(float(np.einsum("ij,ij->", a, np.cross(b, c)))) / 6.0
    if abs(area - hull.area) > 1e-4 * hull.area or volume < hull.volume - tol * hull.area:
        return False
    planes = hull.equations
    below = -(np.einsum("fkj,pj->fkp", V[F], planes[:, :3]) + planes[:, 3])  # (F, 3, planes) ≥ ~0
    if np.min(below) < -tol:
        return False
    bound = np.min(np.max(below, axis=1), axis=1)
    for f in np.flatnonzero(bound > tol):
        # maximize t subject to t ≤ Σ_i λ_i below[f, i, k] for every plane k, λ ≥ 0, Σ λ = 1
        K = below.shape[2]
        res = linprog(
            [0.0, 0.0, 0.0, -1.0],
            A_ub=np.column_stack([-below[f].T, np.ones(K)]),
            b_ub=np.zeros(K),
            A_eq=[[1.0, 1.0, 1.0, 0.0]],
            b_eq=[1.0],
            bounds=[(0.0, None)] * 3 + [(None, None)],
            method="highs",
        )
        if res.status != 0 or -res.fun > tol:
            return False
    return True


# -- URDF, SRDF, spherized URDF ------------------------------------------------------------


def resolve_mesh_path(filename: str, urdf: str) -> str:
    """Return the file a URDF mesh ``filename`` names, or raise InvalidInput naming it.

    ``package://pkg/rest``: ``A/pkg/rest`` then ``A/rest`` for A = the URDF's folder and each
    parent; ``file://path``: the path; otherwise the path, relative to the URDF's folder.
    """
    folder = os.path.dirname(os.path.abspath(urdf))
    if filename.startswith("package://"):
        rest = filename[len("package://") :].lstrip("/")
        package, _, relative = rest.partition("/")
        tried = []
        current = folder
        while True:
            for candidate in (os.path.join(current, package, relative), os.path.join(current, relative)):
                if relative and os.path.isfile(candidate):
                    return candidate
                tried.append(candidate)
            parent = os.path.dirname(current)
            if parent == current:
                break
            current = parent
        raise InvalidInput(
            f"{urdf}: mesh {filename!r} not found in the URDF's folder or its parents "
            f"(e.g. {tried[0]}): are the collision meshes installed?"
        )
    path = filename[len("file://") :] if filename.startswith("file://") else filename
    path = path if os.path.isabs(path) else os.path.join(folder, path)
    if (why := file_problem(path, "mesh")) is not None:
        raise InvalidInput(f"{urdf}: mesh {filename!r}: {why}")
    return path


def _link_names(root: ET.Element, what: str) -> list[str]:
    names = [link.get("name") for link in root.findall("link")]
    if any(not n for n in names):
        raise InvalidInput(f"{what}: a <link> has no name")
    return [str(n) for n in names]


def _geometry_shape(geometry: ET.Element, pose: np.ndarray, name: str, urdf: str, meshes: dict) -> Shape:
    """Return the Shape of one ``<geometry>`` element at ``pose``."""
    kinds = [child for child in geometry if isinstance(child.tag, str)]
    if len(kinds) != 1:
        raise InvalidInput(f"{name}: <geometry> must hold exactly one shape, got {len(kinds)}")
    g = kinds[0]
    if g.tag == "box":
        x, y, z = _floats(_attribute(g, "size", name), 3, f"{name}: box size")
        return Shape.box(x, y, z, pose=pose, name=name)
    if g.tag == "sphere":
        return Shape.sphere(_number(g, "radius", name), pose=pose, name=name)
    if g.tag in ("cylinder", "capsule"):
        radius, length = _number(g, "radius", name), _number(g, "length", name)
        return Shape(g.tag, (radius, length), pose, name)
    if g.tag == "mesh":
        path = resolve_mesh_path(_attribute(g, "filename", name), urdf)
        scale = _floats(g.get("scale", "1 1 1"), (1, 3), f"{name}: mesh scale")
        scale = np.broadcast_to(scale, (3,)).copy()
        key = (os.path.realpath(path), tuple(scale))
        if key not in meshes:
            V, F = read_mesh(path, scale=scale)
            meshes[key] = (V, F, mesh_is_convex(V, F))
        V, F, convex = meshes[key]
        return Shape.mesh(V, F, pose=pose, name=name, convex=convex)
    raise InvalidInput(
        f"{name}: unknown collision geometry <{g.tag}>; expected box, cylinder, sphere, capsule or mesh"
    )


def link_shapes(root: ET.Element, urdf: str) -> dict[str, list[Shape]]:
    """Return each link's collision shapes, posed in the link frame (links without any left out)."""
    out: dict[str, list[Shape]] = {}
    meshes: dict = {}
    total = 0
    for link in root.findall("link"):
        lname = str(link.get("name"))
        shapes = []
        for i, col in enumerate(link.findall("collision")):
            total += 1
            if total > MAX_COLLISIONS:
                raise InvalidInput(f"{urdf}: more than {MAX_COLLISIONS} <collision> elements")
            name = f"{lname}/collision[{i}]"
            geometry = col.find("geometry")
            if geometry is None:
                raise InvalidInput(f"{urdf}: {name} has no <geometry>")
            pose = origin_pose(col.find("origin"), f"{urdf}: {name}")
            shapes.append(_geometry_shape(geometry, pose, name, urdf, meshes))
        if shapes:
            out[lname] = shapes
    return out


def read_srdf(path, links) -> frozenset:
    """Return the SRDF's ``disable_collisions`` pairs as a frozenset of frozenset({link1, link2}).

    ``links`` is the URDF's link names; a pair naming any other link is refused (InvalidInput
    listing the unknown names).
    """
    path = as_path(path, "srdf")
    root = read_xml(path, "SRDF")
    if root.tag != "robot":
        raise InvalidInput(f"SRDF {path}: the root element must be <robot>, got <{root.tag}>")
    known = set(links)
    pairs: set[frozenset] = set()
    unknown: set[str] = set()
    for i, e in enumerate(root.findall("disable_collisions")):
        if i >= MAX_COLLISIONS * 10:
            raise InvalidInput(f"SRDF {path}: more than {MAX_COLLISIONS * 10} disable_collisions entries")
        a = _attribute(e, "link1", f"SRDF {path}")
        b = _attribute(e, "link2", f"SRDF {path}")
        unknown.update(n for n in (a, b) if n not in known)
        if a != b:
            pairs.add(frozenset((a, b)))
    if unknown:
        raise InvalidInput(
            f"SRDF {path}: disable_collisions names links the URDF does not have: {sorted(unknown)[:10]}"
        )
    return frozenset(pairs)


def read_sphere_model(path, links) -> dict[str, np.ndarray]:
    """Return the spheres of a spherized URDF per link: {link: (k, 4) rows x, y, z, r [m]}.

    Centres are in the link frame (each ``<collision>``'s origin). ``links`` is the URDF's link
    names; a link not among them, a non-sphere ``<collision>``, or a bad radius is refused.
    """
    path = as_path(path, "spheres")
    root = read_xml(path, "spherized URDF")
    known = set(links)
    out: dict[str, np.ndarray] = {}
    total = 0
    for link in root.findall("link"):
        lname = str(link.get("name"))
        rows = []
        for i, col in enumerate(link.findall("collision")):
            where = f"spherized URDF {path}: {lname}/collision[{i}]"
            geometry = col.find("geometry")
            sphere = None if geometry is None else geometry.find("sphere")
            if sphere is None:
                raise InvalidInput(f"{where}: a spherized URDF holds only <sphere> collision elements")
            radius = _number(sphere, "radius", where)
            if not 0.0 < radius <= MAX_LENGTH:
                raise InvalidInput(f"{where}: sphere radius must be in (0, {MAX_LENGTH:g}] m, got {radius!r}")
            center = origin_pose(col.find("origin"), where)[:3, 3]
            rows.append([*center, radius])
            total += 1
            if total > MAX_COLLISIONS:
                raise InvalidInput(f"spherized URDF {path}: more than {MAX_COLLISIONS} spheres")
        if rows:
            if lname not in known:
                raise InvalidInput(
                    f"spherized URDF {path}: link {lname!r} is not a link of the URDF: the files do not match"
                )
            out[lname] = np.array(rows, dtype=float)
    return out


def locked_configuration(model, values) -> np.ndarray:
    """Return Pinocchio's neutral configuration of ``model`` with the joints ``values`` names set.

    ``values``: joint name → q [rad or m] of 1-DoF joints; a continuous joint (two
    coordinates) is set to (cos q, sin q). Names ``model`` does not have are left out.
    """
    import pinocchio as pin

    q = pin.neutral(model)
    for name, value in values.items():
        if not model.existJointName(name):
            continue
        joint = model.joints[model.getJointId(name)]
        i = joint.idx_q
        q[i : i + joint.nq] = (np.cos(value), np.sin(value)) if joint.nq == 2 else value
    return q


def _check_sphere_placements(spheres_path: str, links: list[str], model, locked) -> None:
    """Refuse a spherized URDF whose links sit elsewhere than in ``model`` at q = 0.

    The spherized URDF's joints that the arm locks (``locked``: name → value) are set alike.
    """
    import pinocchio as pin

    try:
        with silenced():
            other = pin.buildModelFromUrdf(spheres_path)
    except (RuntimeError, ValueError) as exc:
        raise InvalidInput(f"spherized URDF {spheres_path}: cannot be parsed ({exc})") from None
    data, odata = model.createData(), other.createData()
    pin.framesForwardKinematics(model, data, np.zeros(model.nq))
    pin.framesForwardKinematics(other, odata, locked_configuration(other, locked))
    for name in links:
        if not other.existFrame(name, pin.FrameType.BODY):
            raise InvalidInput(f"spherized URDF {spheres_path}: link {name!r} has no frame")
        a = data.oMf[model.getFrameId(name, pin.FrameType.BODY)].homogeneous
        b = odata.oMf[other.getFrameId(name, pin.FrameType.BODY)].homogeneous
        if np.max(np.abs(a - b)) > 1e-6:
            raise InvalidInput(
                f"spherized URDF {spheres_path}: link {name!r} is not where the URDF puts it (at the "
                "zero configuration, locked joints at their values): the files describe different arms"
            )


def load_geometry(
    model, urdf, *, srdf=None, spheres=None, locked=None, proxy: bool = True
) -> ArmGeometry | None:
    """Read the collision geometry of the arm whose Pinocchio ``model`` was built from ``urdf``.

    Parameters
    ----------
    model : pinocchio.Model
        The arm's model (one joint per arm joint; :attr:`planner.robots.Arm.model`).
    urdf : str or os.PathLike
        The URDF file the model comes from.
    srdf : str or os.PathLike, optional
        Its SRDF: the ``disable_collisions`` pairs.
    spheres : str or os.PathLike, optional
        A spherized URDF whose spheres seed the proxy (checked and grown until they contain the
        shapes, see :func:`planner.collision.proxy.fit_proxy`).
    locked : mapping of str to float, optional
        The values of the joints the model locks, by name, where not zero
        (:func:`planner.robots.from_urdf`'s ``locked``): the spherized URDF is compared at them.
    proxy : bool
        Build the sphere proxy (default); False leaves ``ArmGeometry.proxy`` None.

    Returns
    -------
    ArmGeometry or None
        None when no link of the URDF has collision geometry.
    """
    import pinocchio as pin

    urdf = as_path(urdf, "urdf")
    root = read_xml(urdf, "URDF")
    links = _link_names(root, f"URDF {urdf}")
    disabled = read_srdf(srdf, links) if srdf is not None else frozenset()
    sphere_rows = read_sphere_model(spheres, links) if spheres is not None else {}
    per_link = link_shapes(root, urdf)
    if sphere_rows:
        missing = sorted(set(sphere_rows) - set(per_link))
        if missing:
            raise InvalidInput(
                f"spherized URDF {spheres}: links {missing} have spheres but no collision geometry in {urdf}"
            )
        _check_sphere_placements(str(spheres), list(sphere_rows), model, locked or {})
    if not per_link:
        return None
    bodies = []
    for lname, shapes in per_link.items():
        if not model.existFrame(lname, pin.FrameType.BODY):
            raise InvalidInput(f"{urdf}: link {lname!r} is not a frame of the arm's model")
        frame = model.frames[model.getFrameId(lname, pin.FrameType.BODY)]
        placement = np.array(frame.placement.homogeneous, dtype=float)
        bodies.append(Body(lname, int(frame.parentJoint), tuple(s.placed(placement) for s in shapes)))
    proxy_record = None
    if proxy:
        from planner.collision.proxy import fit_proxy

        seeds = {}
        for i, body in enumerate(bodies):
            if body.name in sphere_rows:
                frame = model.frames[model.getFrameId(body.name, pin.FrameType.BODY)]
                rows = sphere_rows[body.name]
                R, t = frame.placement.rotation, frame.placement.translation
                seeds[i] = np.column_stack([rows[:, :3] @ np.asarray(R).T + np.asarray(t), rows[:, 3]])
        proxy_record = fit_proxy(tuple(bodies), spheres=seeds if spheres is not None else None)
    return ArmGeometry(tuple(bodies), disabled, proxy_record, source=urdf)


def file_sha256(path: str) -> str:
    """Return the SHA-256 of a file's content (64 hex digits)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class GeometrySource:
    """Where an arm's collision geometry comes from, read on first use (:class:`~planner.robots.Arm`).

    Attributes
    ----------
    urdf : str
        The URDF file (absolute path).
    digest : str
        SHA-256 of its content when the arm was built: a URDF changed since is refused.
    srdf, spheres : str or None
        The SRDF and the spherized URDF (absolute paths), if any.
    locked : tuple of (str, float)
        The locked joints' values where not zero (:func:`load_geometry`'s ``locked``).
    """

    urdf: str
    digest: str
    srdf: str | None = None
    spheres: str | None = None
    locked: tuple[tuple[str, float], ...] = ()

    @classmethod
    def of(cls, urdf, *, srdf=None, spheres=None, locked=None) -> GeometrySource:
        """Record the files (made absolute), the URDF's digest and the locked joints' values."""
        urdf = os.path.abspath(as_path(urdf, "urdf"))
        srdf = None if srdf is None else os.path.abspath(as_path(srdf, "srdf"))
        spheres = None if spheres is None else os.path.abspath(as_path(spheres, "spheres"))
        values = tuple(sorted((str(k), float(v)) for k, v in (locked or {}).items()))
        return cls(urdf, file_sha256(urdf), srdf, spheres, values)

    def load(self, model, *, proxy: bool = True) -> ArmGeometry | None:
        """Read the geometry for the arm's Pinocchio ``model`` (see :func:`load_geometry`; ``proxy`` too)."""
        if not os.path.isfile(self.urdf) or file_sha256(self.urdf) != self.digest:
            raise InvalidInput(
                f"URDF {self.urdf} is missing or has changed since the arm was loaded: load the arm again"
            )
        return load_geometry(
            model, self.urdf, srdf=self.srdf, spheres=self.spheres, locked=dict(self.locked), proxy=proxy
        )
