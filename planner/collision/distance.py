"""Proxy signed distances and their Jacobians: the kernel's layout, NumPy reference and loader.

The proxy of an arm is a set of spheres (centre c_s fixed in the frame of joint j_s, radius
r_s). Its **proxy pairs** are of two kinds:

* **world** (sphere s, solid k of the scene): d = φ_k(c_s) − r_s, with φ_k the signed distance
  of a point to the solid k (negative inside): exact for boxes, spheres, cylinders and
  capsules; for a mesh, φ of its convex hull (which contains the mesh, so d never exceeds the
  distance to the mesh itself);
* **self** (spheres s, t of two bodies the exact model checks against each other):
  d = ‖c_s − c_t‖ − r_s − r_t.

Where d > 0 it is the distance between the ball and the solid (or the two balls); d ≤ 0 means
they overlap. The Jacobian row is

    ∂d/∂q = n_kᵀ J_c(s)              (world),         n = ∇φ_k(c_s), a unit vector,
    ∂d/∂q = nᵀ (J_c(s) − J_c(t))     (self),          n = (c_s − c_t) / ‖c_s − c_t‖,

with the point Jacobian of a centre J_c = [u_1 × (c − o_1), …, u_j × (c − o_j), 0, …] for
revolute joints (u_i the joint axis and o_i its origin in the base frame; prismatic joints
give the column u_i), zero beyond the sphere's own joint.

Every φ here is the signed distance function of a convex solid, hence a convex function of the
point (so d is convex in the centres). It is differentiable except on a set of measure zero;
there the code returns the gradient of one of the smooth pieces meeting at the point, which is
a subgradient of φ (so nᵀ J_c δq never exceeds the one-sided derivative of d along δq, and it
equals it for the directions pointing into that piece):

* box, point inside: the normal of the nearest face; on a tie (a medial plane inside the box)
  the face of the first axis among the nearest (x before y before z); sign + when the
  coordinate is 0;
* cylinder, inside: the side's radial normal when the side is at least as near as a cap; on the
  axis (ρ = 0) the radial direction is the cylinder's local x axis;
* sphere or capsule with the point on the centre or axis segment: the shape's local x axis;
* two coincident sphere centres: the base frame's z axis;
* convex hull, inside: the normal of the nearest facet plane (the first on a tie).

A box, cylinder or hull point outside has a unique nearest point: φ is differentiable there.

The compiled kernel (``distance.c``) does the same in C and also screens configurations for
:meth:`~planner.collision.CollisionModel.in_collision`: an exact pair whose proxy minimum is ≥
the margin is free (the spheres contain the exact shapes); one where a *witness point* (a vertex
of a mesh, a corner of a box: a point of the body's solid) lies closer than margin − 1e-6 m
(:data:`PROOF_TOL`) to a solid of the other side is in contact; a pair neither decides gets
:func:`gjk` (on the support functions of its shapes: a separating direction it finds is
checked exactly); the rest are left to the exact model. Without a C compiler (or
with ``PLANNER_COMPILE=0``) :class:`Kernel` runs the NumPy functions of this module, which
compute the same values.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass

import numpy as np

from planner._checks import MAX_MAGNITUDE
from planner._native import AVX2_FLAGS, compile_enabled, compile_library, load_library, packaged_library
from planner.collision.shapes import Shape
from planner.errors import InvalidInput

__all__ = [
    "KIND_CODES",
    "PROOF_TOL",
    "Solid",
    "Layout",
    "Kernel",
    "solid_of",
    "witness_points",
    "cloud",
    "point_distances",
    "kinematics",
    "proxy_distances",
    "pair_distances",
    "pair_minima",
    "screen",
    "gjk",
    "library",
    "builds",
    "AVX2_FLAGS",
]

SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "distance.c")
_FLAGS = "-O3 -fno-math-errno -fPIC -shared"
_BUILDS: dict = {}  # {} before the first attempt, then {"generic": CDLL or None, "avx2": CDLL or None}

#: The second build of the kernel, taken where the CPU runs AVX2 (x86-64): wider encodings of the
#: same operations, never contracted into fused multiply-adds (so its results are bit for bit
#: the generic build's).
AVX2_NAME = "distance_avx2"

#: The codes of the solid kinds in the kernel.
KIND_CODES = {"box": 0, "sphere": 1, "cylinder": 2, "capsule": 3, "hull": 4}

#: [m] a witness point proves a contact when its signed distance is below margin − PROOF_TOL
#: (a band wider than coal's GJK tolerance, so that the proof and coal never disagree).
PROOF_TOL = 1e-6

_X = np.array([1.0, 0.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class Solid:
    """A convex solid fixed in one frame of the arm (0: the base, for the world's shapes).

    Attributes
    ----------
    kind : str
        ``"box"``, ``"sphere"``, ``"cylinder"``, ``"capsule"`` or ``"hull"``.
    joint : int
        The frame (0 … n).
    pose : ndarray (4, 4)
        The solid's frame in that frame.
    dims : ndarray (3,)
        Box: half sizes; sphere: (r, 0, 0); cylinder and capsule: (r, half length, 0) [m].
    planes : ndarray (H, 4) or None
        Hull: unit normals ν and offsets β, ν·x + β ≤ 0 inside (solid frame).
    triangles : ndarray (T, 3, 3) or None
        Hull: its boundary triangles (solid frame).
    exact : bool
        True when the solid is the shape itself (a primitive or a convex mesh), False when it
        is the convex hull of a non-convex mesh (a stand-in for the proxy only).
    """

    kind: str
    joint: int
    pose: np.ndarray
    dims: np.ndarray
    planes: np.ndarray | None = None
    triangles: np.ndarray | None = None
    exact: bool = True


def _hull(vertices: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Facet planes (H, 4) and boundary triangles (T, 3, 3) of the convex hull of the vertices."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(vertices)
    except (QhullError, ValueError):
        raise InvalidInput(
            f"{name}: the mesh's convex hull has no volume (a flat or degenerate mesh): give it a thickness"
        ) from None
    planes = np.ascontiguousarray(hull.equations, dtype=float)
    return planes, np.ascontiguousarray(vertices[hull.simplices], dtype=float)


def solid_of(shape: Shape, joint: int) -> Solid:
    """Return the solid of a shape placed in frame ``joint``.

    A mesh becomes its convex hull (``exact`` only when the mesh is convex).
    """
    if shape.kind == "box":
        dims = 0.5 * np.array(shape.dims)
    elif shape.kind == "sphere":
        dims = np.array([shape.dims[0], 0.0, 0.0])
    elif shape.kind in ("cylinder", "capsule"):
        dims = np.array([shape.dims[0], 0.5 * shape.dims[1], 0.0])
    else:
        assert shape.vertices is not None  # a mesh (checked by Shape)
        planes, triangles = _hull(np.asarray(shape.vertices), shape.name)
        return Solid("hull", joint, shape.pose, np.zeros(3), planes, triangles, bool(shape.convex))
    return Solid(shape.kind, joint, shape.pose, dims)


def _parts(faces: np.ndarray, count: int) -> list[int]:
    """One vertex of each connected part of a triangle mesh (vertices joined by its edges)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    a = faces[:, [0, 1, 2]].ravel()
    b = faces[:, [1, 2, 0]].ravel()
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(count, count))
    _, label = connected_components(graph, directed=False)
    used = np.unique(faces)
    _, first = np.unique(label[used], return_index=True)
    return sorted(int(v) for v in used[first])


def witness_points(shape: Shape) -> tuple[np.ndarray, int]:
    """Points (m, 3) of the shape's solid in its owner's frame, and how many lead as probes.

    The probes (first) are one point of each connected part of the shape: a part that lies
    inside another solid without touching its surface has its probe inside. Mesh: the vertices
    of its triangles (points of its surface, the exact model's solid), a vertex of each part
    first; box: the centre, then the 8 corners; sphere: the centre, then the 6 poles;
    cylinder: the centre, the two cap centres and 8 points on each rim; capsule: the centre,
    the two segment ends and the 4 points at ±r on x and y about each.
    """
    if shape.kind == "mesh":
        assert shape.vertices is not None and shape.faces is not None
        V, F = np.asarray(shape.vertices), np.asarray(shape.faces)
        probes = _parts(F, len(V))
        rest = np.setdiff1d(np.unique(F), probes)
        local = V[np.concatenate([probes, rest]).astype(np.int64)]
        count = len(probes)
    else:
        count = 1
        if shape.kind == "box":
            h = 0.5 * np.array(shape.dims)
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
            local = np.vstack([np.zeros((1, 3)), corners * h])
        elif shape.kind == "sphere":
            r = shape.dims[0]
            local = np.vstack([np.zeros((1, 3)), r * np.eye(3), -r * np.eye(3)])
        elif shape.kind == "cylinder":
            r, h = shape.dims[0], 0.5 * shape.dims[1]
            ang = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
            rim = np.column_stack([r * np.cos(ang), r * np.sin(ang), np.zeros(8)])
            local = np.vstack([[[0, 0, 0], [0, 0, h], [0, 0, -h]], rim + [0, 0, h], rim - [0, 0, h]])
        else:
            r, h = shape.dims[0], 0.5 * shape.dims[1]
            ends = np.array([[0, 0, h], [0, 0, -h]], float)
            ring = np.array([[r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0]], float)
            local = np.vstack([np.zeros((1, 3)), ends, *(e + ring for e in ends)])
    P = shape.pose
    return np.asarray(local, float) @ P[:3, :3].T + P[:3, 3], count


def cloud(shapes) -> tuple[np.ndarray, int]:
    """Return the witness points (m, 3) of several shapes, all their probes first, and the probe count."""
    parts = [witness_points(s) for s in shapes]
    probes = [p[:k] for p, k in parts]
    rest = [p[k:] for p, k in parts]
    return np.vstack([np.zeros((0, 3)), *probes, *rest]), sum(k for _, k in parts)


def _ball(points: np.ndarray) -> np.ndarray:
    """Return (centre, radius) (4,) of a ball holding the points: the box centre, the farthest point."""
    if not len(points):
        return np.array([0.0, 0.0, 0.0, -np.inf])  # no point: never within reach
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    return np.append(centre, np.max(np.linalg.norm(points - centre, axis=1)))


def _reach(solid: Solid) -> float:
    """Return the radius [m] of a ball about the solid's origin that holds it."""
    if solid.kind == "hull":
        assert solid.triangles is not None
        return float(np.max(np.linalg.norm(solid.triangles.reshape(-1, 3), axis=1)))
    r, h = solid.dims[0], solid.dims[1]
    radius = {"box": np.linalg.norm(solid.dims), "sphere": r, "cylinder": np.hypot(r, h), "capsule": r + h}
    return float(radius[solid.kind])


def _enclosing(centres: np.ndarray, radii: np.ndarray) -> list[float]:
    """Return a ball (centre, radius) holding the balls (centres (k, 3), radii (k,)), or none."""
    if not len(radii):
        return [0.0, 0.0, 0.0, -np.inf]
    c = 0.5 * (centres.min(axis=0) + centres.max(axis=0))
    return [*c, float(np.max(np.linalg.norm(centres - c, axis=1) + radii)) * (1 + 1e-12)]


def _sphere_balls(layout, own: int, a0: int, a1: int, b0: int, b1: int) -> list[float]:
    """Return the balls (8,) holding a block's sphere sides: side a's, then side b's (self)."""
    c, r = layout.sphere_center, layout.sphere_radius
    side_b = _enclosing(c[b0:b1], r[b0:b1]) if own else [0.0, 0.0, 0.0, 0.0]
    return _enclosing(c[a0:a1], r[a0:a1]) + side_b


def _hull_vertices(solid: Solid) -> np.ndarray:
    """Return the vertices (m, 3) of a hull solid's triangles (none for a primitive)."""
    if solid.kind != "hull":
        return np.zeros((0, 3))
    assert solid.triangles is not None
    return np.unique(solid.triangles.reshape(-1, 3), axis=0)


def _pose12(T: np.ndarray) -> np.ndarray:
    return np.concatenate([np.asarray(T)[:3, :3].ravel(), np.asarray(T)[:3, 3]])


class _Model(ctypes.Structure):
    """The C ``Model`` of distance.c (field for field)."""

    _p = ctypes.c_void_p
    _i = ctypes.c_int
    _fields_ = [
        ("n", _i),
        ("placement", _p),
        ("axis", _p),
        ("revolute", _p),
        ("n_spheres", _i),
        ("sphere_joint", _p),
        ("sphere_center", _p),
        ("sphere_radius", _p),
        ("n_solids", _i),
        ("solid_kind", _p),
        ("solid_joint", _p),
        ("solid_pose", _p),
        ("solid_dims", _p),
        ("solid_hull", _p),
        ("planes", _p),
        ("triangles", _p),
        ("n_pairs", _i),
        ("pair_a", _p),
        ("pair_b", _p),
        ("pair_self", _p),
        ("n_exact", _i),
        ("exact_block", _p),
        ("exact_proxy", _p),
        ("exact_ball", _p),
        ("exact_test", _p),
        ("test_cloud", _p),
        ("test_solid", _p),
        ("test_inner", _p),
        ("n_clouds", _i),
        ("cloud_joint", _p),
        ("cloud_points", _p),
        ("cloud_probes", _p),
        ("cloud_ball", _p),
        ("solid_ball", _p),
        ("points", _p),
        ("n_supports", _i),
        ("supp_kind", _p),
        ("supp_joint", _p),
        ("supp_pose", _p),
        ("supp_dims", _p),
        ("supp_points", _p),
        ("hull_points", _p),
        ("exact_support", _p),
    ]


class _Call(ctypes.Structure):
    """The C ``Call`` of distance.c: the arguments of ``cd_signed_distances``."""

    _p = ctypes.c_void_p
    _fields_ = [
        ("q", _p),
        ("far", ctypes.c_double),
        ("count", ctypes.c_int),
        ("idx", _p),
        ("d", _p),
        ("J", _p),
        ("arg", _p),
        ("buf", _p),
    ]


def _ints(values) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=np.int32).ravel())


def _floats(values, width: int) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=float).reshape(-1, width))


class Layout:
    """Everything the kernel reads, packed: the chain, the spheres, the solids, the pairs.

    Parameters
    ----------
    joints : sequence of planner.robots.JointAxis
        The arm's joints (``Arm.joints``): placement M_j (4, 4), unit axis u_j, revolute flag.
    sphere_joint, sphere_center, sphere_radius : (S,), (S, 3), (S,)
        The proxy spheres, numbered body by body (the spheres of a body are consecutive):
        frame (0 … n), centre in that frame [m], radius [m].
    solids : sequence of Solid
        The world's solids (frame 0; an object's shapes consecutive), then the arm's exact
        solids (for the witness tests).
    blocks : (E, 5) int
        One row per exact pair: (self, a0, a1, b0, b1): spheres a0 … a1 − 1 against solids
        (world) or spheres (self) b0 … b1 − 1. Its proxy pairs are (s, b) for s, then b,
        ascending; the pairs of block e follow those of block e − 1.
    tests : list of E lists of (cloud, solid, inner)
        The witness tests of each exact pair: the cloud's points against the solid; ``inner``
        tests also run where the proxy clears the pair (a cloud inside a solid whose surface
        only the spheres cover).
    cloud_joint : (C,) int, clouds : list of C (points (m_c, 3), probes)
        The frame of each point cloud (the bodies', then the world shapes') and its witness
        points in that frame, the first ``probes`` of them one per connected part (:func:`cloud`).
    supports : sequence of Solid
        Every shape of the bodies in pairs and of the world, for the separation certificate (a
        mesh through its convex hull's vertices).
    sides : (E, 5) int
        Per exact pair (a0, a1, b0, b1, convex): its two sides as ranges of ``supports``, and 1
        when each side is a single exact convex solid.
    """

    def __init__(
        self,
        joints,
        sphere_joint,
        sphere_center,
        sphere_radius,
        solids,
        blocks,
        tests,
        cloud_joint,
        clouds,
        supports,
        sides,
    ):
        self.n = len(joints)
        self.placement = _floats([_pose12(j.placement) for j in joints], 12)
        self.axis = _floats([j.axis for j in joints], 3)
        self.revolute = _ints([1 if j.revolute else 0 for j in joints])
        self.sphere_joint = _ints(sphere_joint)
        self.sphere_center = _floats(sphere_center, 3)
        self.sphere_radius = np.ascontiguousarray(np.asarray(sphere_radius, dtype=float))
        self.solids = tuple(solids)
        self.solid_kind = _ints([KIND_CODES[s.kind] for s in solids])
        self.solid_joint = _ints([s.joint for s in solids])
        self.solid_pose = _floats([_pose12(s.pose) for s in solids], 12)
        self.solid_dims = _floats([s.dims for s in solids], 3)
        hull, planes, triangles = [], [np.zeros((0, 4))], [np.zeros((0, 9))]
        n_planes = n_tris = 0
        for s in solids:
            if s.kind == "hull":
                hull.append([n_planes, len(s.planes), n_tris, len(s.triangles)])
                planes.append(s.planes)
                triangles.append(s.triangles.reshape(-1, 9))
                n_planes += len(s.planes)
                n_tris += len(s.triangles)
            else:
                hull.append([0, 0, 0, 0])
        self.solid_hull = _ints(hull)
        self.planes = _floats(np.vstack(planes), 4)
        self.triangles = _floats(np.vstack(triangles), 9)
        blocks = np.asarray(blocks, dtype=np.int64).reshape(-1, 5)
        rows = [
            np.array([(own, a, b) for a in range(a0, a1) for b in range(b0, b1)], dtype=np.int64).reshape(
                -1, 3
            )
            for own, a0, a1, b0, b1 in blocks.tolist()
        ]
        pairs = np.vstack([np.zeros((0, 3), dtype=np.int64), *rows])
        self.pair_self = _ints(pairs[:, 0])
        self.pair_a = _ints(pairs[:, 1])
        self.pair_b = _ints(pairs[:, 2])
        self.exact_block = _ints(blocks)
        self.exact_proxy = _ints(np.cumsum([0] + [len(r) for r in rows]))
        self.exact_ball = _floats([_sphere_balls(self, *b) for b in blocks.tolist()], 8)
        starts = np.cumsum([0] + [len(t) for t in tests])
        flat = [tb for t in tests for tb in t]
        self.exact_test = _ints(starts)
        self.test_cloud = _ints([c for c, _, _ in flat])
        self.test_solid = _ints([k for _, k, _ in flat])
        self.test_inner = _ints([1 if inner else 0 for _, _, inner in flat])
        self.cloud_joint = _ints(cloud_joint)
        self.cloud_points = _ints(np.cumsum([0] + [len(p) for p, _ in clouds]))
        self.cloud_probes = _ints([k for _, k in clouds])
        self.cloud_ball = _floats([_ball(np.asarray(p, dtype=float).reshape(-1, 3)) for p, _ in clouds], 4)
        self.solid_ball = np.ascontiguousarray([_reach(s) for s in solids], dtype=float)
        self.points = _floats(np.vstack([np.zeros((0, 3)), *(p for p, _ in clouds)]), 3)
        self.supports = tuple(supports)
        self.supp_kind = _ints([KIND_CODES[u.kind] for u in supports])
        self.supp_joint = _ints([u.joint for u in supports])
        self.supp_pose = _floats([_pose12(u.pose) for u in supports], 12)
        self.supp_dims = _floats([u.dims for u in supports], 3)
        corners = [_hull_vertices(u) for u in supports]
        self.supp_points = _ints(np.cumsum([0] + [len(c) for c in corners]))
        self.hull_points = _floats(np.vstack([np.zeros((0, 3)), *corners]), 3)
        self.exact_support = _ints(np.asarray(sides, dtype=np.int64).reshape(-1, 5))
        self.n_pairs = int(pairs.shape[0])
        self.n_exact = len(blocks)
        self.struct = _Model(
            self.n,
            self.placement.ctypes.data,
            self.axis.ctypes.data,
            self.revolute.ctypes.data,
            len(self.sphere_joint),
            self.sphere_joint.ctypes.data,
            self.sphere_center.ctypes.data,
            self.sphere_radius.ctypes.data,
            len(self.solids),
            self.solid_kind.ctypes.data,
            self.solid_joint.ctypes.data,
            self.solid_pose.ctypes.data,
            self.solid_dims.ctypes.data,
            self.solid_hull.ctypes.data,
            self.planes.ctypes.data,
            self.triangles.ctypes.data,
            self.n_pairs,
            self.pair_a.ctypes.data,
            self.pair_b.ctypes.data,
            self.pair_self.ctypes.data,
            self.n_exact,
            self.exact_block.ctypes.data,
            self.exact_proxy.ctypes.data,
            self.exact_ball.ctypes.data,
            self.exact_test.ctypes.data,
            self.test_cloud.ctypes.data,
            self.test_solid.ctypes.data,
            self.test_inner.ctypes.data,
            len(self.cloud_joint),
            self.cloud_joint.ctypes.data,
            self.cloud_points.ctypes.data,
            self.cloud_probes.ctypes.data,
            self.cloud_ball.ctypes.data,
            self.solid_ball.ctypes.data,
            self.points.ctypes.data,
            len(self.supports),
            self.supp_kind.ctypes.data,
            self.supp_joint.ctypes.data,
            self.supp_pose.ctypes.data,
            self.supp_dims.ctypes.data,
            self.supp_points.ctypes.data,
            self.hull_points.ctypes.data,
            self.exact_support.ctypes.data,
        )


# -- the NumPy reference ------------------------------------------------------------------------


def kinematics(layout: Layout, q: np.ndarray, *, jacobian: bool = True):
    """Frames, sphere centres and their point Jacobians at q.

    Returns
    -------
    R, p : ndarray (n + 1, 3, 3), (n + 1, 3)
        T_0 = I, T_j = T_{j−1} M_j Rot(u_j, q_j) (or Trans(u_j q_j)).
    c : ndarray (S, 3)
        Sphere centres in the base frame [m].
    Jc : ndarray (S, 3, n) or None
        ∂c/∂q: column i < j_s is u_i × (c − o_i) (revolute) or u_i (prismatic), base frame.
    """
    n = layout.n
    R = np.zeros((n + 1, 3, 3))
    p = np.zeros((n + 1, 3))
    w = np.zeros((n, 3))
    o = np.zeros((n, 3))
    R[0] = np.eye(3)
    for j in range(n):
        M = layout.placement[j]
        MR, Mp = M[:9].reshape(3, 3), M[9:]
        u = layout.axis[j]
        B = R[j] @ MR
        o[j] = R[j] @ Mp + p[j]
        w[j] = B @ u
        if layout.revolute[j]:
            K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
            R[j + 1] = B @ (np.eye(3) + np.sin(q[j]) * K + (1.0 - np.cos(q[j])) * (K @ K))
            p[j + 1] = o[j]
        else:
            R[j + 1] = B
            p[j + 1] = o[j] + q[j] * w[j]
    js = layout.sphere_joint
    c = np.einsum("sij,sj->si", R[js], layout.sphere_center) + p[js]
    if not jacobian:
        return R, p, c, None
    Jc = np.zeros((len(js), 3, n))
    for i in range(n):
        col = np.cross(w[i], c - o[i]) if layout.revolute[i] else np.broadcast_to(w[i], c.shape)
        moving = js > i
        Jc[moving, :, i] = col[moving]
    return R, p, c, Jc


def _box(x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.where(x < 0.0, -1.0, 1.0)
    e = np.abs(x) - h
    face = np.argmax(e, axis=1)  # the first of the largest: x before y before z
    worst = e[np.arange(len(x)), face]
    outside = worst > 0.0
    ep = np.maximum(e, 0.0)
    dist = np.sqrt(np.sum(ep * ep, axis=1))
    g = np.zeros_like(x)
    g[np.arange(len(x)), face] = s[np.arange(len(x)), face]
    safe = np.where(outside, dist, 1.0)[:, None]
    g = np.where(outside[:, None], s * ep / safe, g)
    return np.where(outside, dist, worst), g


def _round(v: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """‖v‖ and v / ‖v‖ (``fallback`` where v = 0)."""
    r = np.sqrt(np.sum(v * v, axis=1))
    g = np.where((r > 0.0)[:, None], v / np.where(r > 0.0, r, 1.0)[:, None], fallback)
    return r, g


def _cylinder(x: np.ndarray, r: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rho = np.hypot(x[:, 0], x[:, 1])
    safe = np.where(rho > 0.0, rho, 1.0)
    ux = np.where(rho > 0.0, x[:, 0] / safe, 1.0)
    uy = np.where(rho > 0.0, x[:, 1] / safe, 0.0)
    sz = np.where(x[:, 2] < 0.0, -1.0, 1.0)
    er, ez = rho - r, np.abs(x[:, 2]) - h
    outside = (er > 0.0) | (ez > 0.0)
    a, b = np.maximum(er, 0.0), np.maximum(ez, 0.0)
    dist = np.hypot(a, b)
    safe = np.where(outside, dist, 1.0)
    g_out = np.column_stack([a * ux / safe, a * uy / safe, sz * b / safe])
    side = er >= ez
    g_in = np.where(side[:, None], np.column_stack([ux, uy, 0 * ux]), np.column_stack([0 * ux, 0 * ux, sz]))
    return np.where(outside, dist, np.where(side, er, ez)), np.where(outside[:, None], g_out, g_in)


def _closest_on_triangles(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Closest points (N, T, 3) of the triangles tri (T, 3, 3) to the points x (N, 3)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac = b - a, c - a
    P = x[:, None, :]
    ap, bp, cp = P - a, P - b, P - c
    d1, d2 = np.sum(ab * ap, -1), np.sum(ac * ap, -1)
    d3, d4 = np.sum(ab * bp, -1), np.sum(ac * bp, -1)
    d5, d6 = np.sum(ab * cp, -1), np.sum(ac * cp, -1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = 1.0 / (va + vb + vc)
        out = a + (vb * den)[..., None] * ab + (vc * den)[..., None] * ac  # the face region
        e_bc = b + ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[..., None] * (c - b)
        e_ac = a + (d2 / (d2 - d6))[..., None] * ac
        e_ab = a + (d1 / (d1 - d3))[..., None] * ab
    A, B, C = np.broadcast_to(a, out.shape), np.broadcast_to(b, out.shape), np.broadcast_to(c, out.shape)
    # The regions in the reverse of the C code's order, so that the first test there wins here.
    out = np.where(((va <= 0.0) & ((d4 - d3) >= 0.0) & ((d5 - d6) >= 0.0))[..., None], e_bc, out)
    out = np.where(((vb <= 0.0) & (d2 >= 0.0) & (d6 <= 0.0))[..., None], e_ac, out)
    out = np.where(((d6 >= 0.0) & (d5 <= d6))[..., None], C, out)
    out = np.where(((vc <= 0.0) & (d1 >= 0.0) & (d3 <= 0.0))[..., None], e_ab, out)
    out = np.where(((d3 >= 0.0) & (d4 <= d3))[..., None], B, out)
    out = np.where(((d1 <= 0.0) & (d2 <= 0.0))[..., None], A, out)
    return out


def _hull_distance(x: np.ndarray, solid: Solid, below: float) -> tuple[np.ndarray, np.ndarray]:
    assert solid.planes is not None and solid.triangles is not None
    v = x @ solid.planes[:, :3].T + solid.planes[:, 3]
    face = np.argmax(v, axis=1)
    worst = v[np.arange(len(x)), face]
    g = solid.planes[face, :3].copy()
    sd = worst.copy()
    out = (worst > 0.0) & (worst < below)
    if np.any(out):  # outside: the nearest point on the boundary triangles
        xo = x[out]
        cp = _closest_on_triangles(xo, solid.triangles)
        d2 = np.sum((xo[:, None, :] - cp) ** 2, axis=-1)
        near = cp[np.arange(len(xo)), np.argmin(d2, axis=1)]
        sd[out], g[out] = _round(xo - near, g[out])
    return sd, g


def point_distances(solid: Solid, x: np.ndarray, *, below: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances φ (N,) [m] of points x (N, 3) (solid frame) to the solid, gradients (N, 3).

    The gradients are unit vectors in the solid frame; on the non-differentiable sets, the
    choices of the module docstring. With ``below``, a hull's φ is exact only where it is below
    that value; elsewhere it is a facet plane's distance, a lower bound ≥ ``below`` (the C code's
    ``distance_below``).
    """
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    N = len(x)
    h = np.broadcast_to(solid.dims, (N, 3))
    if solid.kind == "box":
        return _box(x, h)
    if solid.kind == "sphere":
        r, g = _round(x, _X)
        return r - h[:, 0], g
    if solid.kind == "cylinder":
        return _cylinder(x, h[:, 0], h[:, 1])
    if solid.kind == "capsule":
        v = x.copy()
        v[:, 2] -= np.clip(x[:, 2], -h[:, 1], h[:, 1])
        r, g = _round(v, _X)
        return r - h[:, 0], g
    return _hull_distance(x, solid, below)


def _solid_frames(layout: Layout, R: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (K, 3, 3) and origins (K, 3) of the solids in the base frame."""
    jk = layout.solid_joint
    PR = layout.solid_pose[:, :9].reshape(-1, 3, 3)
    Rk = R[jk] @ PR
    pk = np.einsum("kij,kj->ki", R[jk], layout.solid_pose[:, 9:]) + p[jk]
    return Rk, pk


def proxy_distances(layout: Layout, q: np.ndarray, idx: np.ndarray | None = None, *, jacobian: bool = True):
    """Proxy distances d (m,) [m] and Jacobian J (m, n) (None without ``jacobian``) at q (n,).

    ``idx`` selects proxy pairs (default: all P, in order). NumPy reference of ``cd_distances``;
    J is column-major (Fortran order), as the kernel writes it.
    """
    R, p, c, Jc = kinematics(layout, q, jacobian=jacobian)
    Rk, pk = _solid_frames(layout, R, p)
    sel = np.arange(layout.n_pairs) if idx is None else np.asarray(idx, dtype=np.int64)
    a, b, is_self = layout.pair_a[sel], layout.pair_b[sel], layout.pair_self[sel] == 1
    d = np.empty(len(sel))
    G = np.zeros((len(sel), 3))  # the normal in the base frame
    ws = np.flatnonzero(~is_self)
    for k in np.unique(b[ws]):
        rows = ws[b[ws] == k]
        x = np.einsum("ji,nj->ni", Rk[k], c[a[rows]] - pk[k])
        phi, g = point_distances(layout.solids[k], x)
        d[rows] = phi - layout.sphere_radius[a[rows]]
        G[rows] = g @ Rk[k].T
    ss = np.flatnonzero(is_self)
    dist, G[ss] = _round(c[a[ss]] - c[b[ss]], _Z)
    d[ss] = dist - layout.sphere_radius[a[ss]] - layout.sphere_radius[b[ss]]
    if Jc is None:
        return d, None
    Jd = Jc[a].copy()
    Jd[ss] -= Jc[b[ss]]
    J = np.einsum("mi,min->mn", G, Jd)
    # The joints below both spheres of a self pair move it rigidly: those columns are exactly 0.
    below = np.minimum(layout.sphere_joint[a[ss]], layout.sphere_joint[b[ss]])
    J[ss] = np.where(np.arange(layout.n) < below[:, None], 0.0, J[ss])
    return d, np.asfortranarray(J)


def pair_distances(layout: Layout, q: np.ndarray, *, far: float = np.inf, jacobian: bool = True):
    """Per exact pair: the clipped proxy distance d (E,) [m], its Jacobian J (E, n), its proxy pair (E,).

    d_e = min(far, min over the proxy pairs i of exact pair e of d_i); i_e the first (lowest) i
    attaining it where that is below ``far``, else −1; J row e = row i_e of
    :func:`proxy_distances` (0 where i_e = −1; J is None without ``jacobian``). NumPy
    reference of ``cd_signed_distances`` (which skips, by bounds, the rows that cannot attain
    the minimum); J is column-major.
    """
    d_all, J_all = proxy_distances(layout, q, jacobian=jacobian)
    starts = layout.exact_proxy
    E = layout.n_exact
    arg = np.full(E, -1, dtype=np.int64)
    d = np.full(E, float(far))
    for e in range(E):
        if starts[e + 1] > starts[e]:
            i = starts[e] + int(np.argmin(d_all[starts[e] : starts[e + 1]]))
            if d_all[i] < far:
                arg[e], d[e] = i, d_all[i]
    if J_all is None:
        return d, None, arg
    J = np.zeros((E, layout.n), order="F")
    J[arg >= 0] = J_all[arg[arg >= 0]]
    return d, J, arg


def _witness_minimum(layout, frames, e: int, *, inner_only: bool, reach: float, stop: float) -> float:
    """Return the least signed distance of pair e's witness points to their solids (C twin)."""
    R, p, Rk, pk = frames
    least = np.inf
    for t in range(layout.exact_test[e], layout.exact_test[e + 1]):
        if inner_only and not layout.test_inner[t]:
            continue
        c, k = layout.test_cloud[t], layout.test_solid[t]
        jc = layout.cloud_joint[c]
        ball = layout.cloud_ball[c]
        centre = R[jc] @ ball[:3] + p[jc]
        if np.linalg.norm(centre - pk[k]) - ball[3] - layout.solid_ball[k] > reach:
            continue
        first = layout.cloud_points[c]
        last = first + layout.cloud_probes[c] if inner_only else layout.cloud_points[c + 1]
        pts = layout.points[first:last]
        if not len(pts):
            continue
        phi, _ = point_distances(layout.solids[k], (pts @ R[jc].T + p[jc] - pk[k]) @ Rk[k], below=reach)
        least = min(least, float(phi.min()))
        if least < stop:
            return least
    return least


GJK_ITERATIONS = 40
#: [m] slack of the separation certificate (the rounding of its dot products).
SEPARATION_TOL = 1e-9


def _support_point(solid: Solid, R: np.ndarray, p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Return the point of a support shape (placed at R, p) farthest along v, exactly (C twin)."""
    if solid.kind == "hull":
        pts = _hull_vertices(solid) @ R.T + p
        return pts[int(np.argmax(pts @ v))]
    h = solid.dims
    lv = R.T @ v
    n, nxy = float(np.sqrt(lv @ lv)), float(np.hypot(lv[0], lv[1]))
    sz = -1.0 if lv[2] < 0.0 else 1.0
    out = np.zeros(3)
    if solid.kind == "box":
        out = np.where(lv < 0.0, -h, h)
    elif solid.kind == "sphere":
        out = h[0] * lv / n if n > 0.0 else out
    elif solid.kind == "cylinder":
        if nxy > 0.0:
            out[:2] = h[0] * lv[:2] / nxy
        out[2] = sz * h[1]
    else:
        out = h[0] * lv / n if n > 0.0 else out
        out[2] += sz * h[1]
    return R @ out + p


def _nearest_simplex(W: list) -> tuple[np.ndarray, list, bool]:
    """Return the point of conv(W) nearest the origin, the points carrying it, inside (C twin)."""
    if len(W) == 1:
        return W[0].copy(), W, False
    if len(W) == 2:
        d = W[1] - W[0]
        dd = float(d @ d)
        t = -float(W[0] @ d) / dd if dd > 0.0 else 0.0
        if t <= 0.0:
            return W[0].copy(), [W[0]], False
        if t >= 1.0:
            return W[1].copy(), [W[1]], False
        return W[0] + t * d, W, False
    faces = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)] if len(W) == 4 else [(0, 1, 2)]
    if len(W) == 4:
        inside = True
        for f in faces:
            a, b, c, o = W[f[0]], W[f[1]], W[f[2]], W[6 - sum(f)]
            n = np.cross(b - a, c - a)
            inside = inside and float(n @ (o - a)) * float(-(n @ a)) > 0.0
        if inside:
            return np.zeros(3), W, True
    best, v = np.inf, np.zeros(3)
    keep: list[np.ndarray] = []
    for f in faces:
        cp = _closest_on_triangles(np.zeros((1, 3)), np.array([[W[i] for i in f]]))[0, 0]
        dist = float(cp @ cp)
        if dist < best:
            best, v, keep = dist, cp, []
            for i in range(3):
                q1, q2 = W[f[(i + 1) % 3]], W[f[(i + 2) % 3]]
                e = q2 - q1
                ee = float(e @ e)
                t = float((cp - q1) @ e) / ee if ee > 0.0 else 0.0
                r = q1 + min(max(t, 0.0), 1.0) * e - cp
                if float(r @ r) > 1e-24 * (1.0 + dist) or ee == 0.0:
                    keep.append(W[f[i]])
    return v, (keep or [W[i] for i in faces[0]]), False


def gjk(layout: Layout, frames, e: int, margin: float, *, bound: bool = False) -> tuple[int, float]:
    """GJK on the convex hulls of exact pair e's sides A and B: (verdict, lower bound) (C twin).

    Without ``bound``: verdict 0 separated by ≥ margin, proven by a direction v with
    v·w ≥ (margin + SEPARATION_TOL)·‖v‖, w the point of A − B farthest along −v (every point of
    A − B is at least that far along v); 1 contact, only when each side is one exact convex
    solid, by a point of A − B within margin − PROOF_TOL of the origin; 2 neither. With
    ``bound``: run to convergence; the second value is the best lower bound max v·w/‖v‖ −
    SEPARATION_TOL [m] on the distance between the hulls (valid whatever the iterations did; the
    distance itself, to the tolerance, for two convex solids), the verdict 2.
    """
    R, p = frames[0], frames[1]
    a0, a1, b0, b1, convex = (int(x) for x in layout.exact_support.reshape(-1, 5)[e])

    def side(lo, hi, v):
        best, out = -np.inf, np.zeros(3)
        for u in range(lo, hi):
            solid, j = layout.supports[u], layout.supp_joint[u]
            x = _support_point(solid, R[j] @ solid.pose[:3, :3], R[j] @ solid.pose[:3, 3] + p[j], v)
            if float(v @ x) > best:
                best, out = float(v @ x), x
        return out

    v = side(a0, a1, np.array([1.0, 0.0, 0.0])) - side(b0, b1, np.array([-1.0, 0.0, 0.0]))
    W: list = []
    low, verdict = -np.inf, 2
    for _ in range(GJK_ITERATIONS):
        vv = float(v @ v)
        if vv == 0.0:
            verdict = 1 if convex else 2
            break
        nv = np.sqrt(vv)
        if not bound and convex and nv < margin - PROOF_TOL:
            return 1, low
        w = side(a0, a1, -v) - side(b0, b1, v)
        vw = float(v @ w)
        low = max(low, vw / nv)
        if not bound and vw / nv >= margin + SEPARATION_TOL:
            return 0, low
        if vv - vw <= 1e-12 * vv:
            break
        v, W, inside = _nearest_simplex([*W, w])
        if inside:
            verdict = 1 if convex else 2
            break
    return (2, low - SEPARATION_TOL) if bound else (verdict, low)


def _balls_clear(layout: Layout, frames, e: int, margin: float) -> bool:
    """Return whether the balls holding block e's sides are ≥ margin apart (C twin)."""
    R, p, Rk, pk = frames
    own, a0, _, b0, b1 = (int(x) for x in layout.exact_block.reshape(-1, 5)[e])
    ball = layout.exact_ball.reshape(-1, 8)[e]
    ja = layout.sphere_joint[a0]
    ca = R[ja] @ ball[:3] + p[ja]
    if own:
        jb = layout.sphere_joint[b0]
        return bool(np.linalg.norm(ca - (R[jb] @ ball[4:7] + p[jb])) - ball[3] - ball[7] >= margin)
    for k in range(b0, b1):
        phi, _ = point_distances(layout.solids[k], ((ca - pk[k]) @ Rk[k])[None])
        if phi[0] - ball[3] < margin:
            return False
    return True


def _frames(layout: Layout, q: np.ndarray):
    R, p, _, _ = kinematics(layout, q, jacobian=False)
    return (R, p, *_solid_frames(layout, R, p))


def _proxy_minima(layout: Layout, q: np.ndarray) -> np.ndarray:
    d, _ = proxy_distances(layout, q, jacobian=False)
    starts = layout.exact_proxy
    return np.array([d[s:e].min() if e > s else np.inf for s, e in zip(starts[:-1], starts[1:], strict=True)])


def pair_minima(layout: Layout, q: np.ndarray, threshold: float = -np.inf) -> np.ndarray:
    """Return a proven lower bound (E,) [m] on each exact pair's distance at q.

    The pair's proxy minimum (+inf for a pair without spheres), or, where a witness point of
    one side lies inside the other side's solid (whose surface alone the spheres may cover),
    the least of the two (≤ 0: the solids overlap); where that is below ``threshold``, the
    larger of it and :func:`gjk`'s bound on the distance between the two sides' convex hulls.
    """
    frames = _frames(layout, q)
    low = _proxy_minima(layout, q)
    for e in range(layout.n_exact):
        inner = _witness_minimum(layout, frames, e, inner_only=True, reach=0.0, stop=-np.inf)
        if inner < 0.0:
            low[e] = min(low[e], inner)
        if low[e] < threshold:
            low[e] = max(low[e], gjk(layout, frames, e, 0.0, bound=True)[1])
    return low


def screen(layout: Layout, q: np.ndarray, margin: float) -> tuple[int, np.ndarray, np.ndarray]:
    """Screen q: (status, candidates, their bounds); NumPy reference of ``cd_screen``.

    status 0: every exact pair is cleared (proxy minimum ≥ margin, and no point of one side
    within the margin of the other side's solid); 1: a witness point lies closer than margin −
    :data:`PROOF_TOL` to a solid of the other side (in contact); 2: undecided, the candidates
    are the exact pairs left to the exact model, with the least of their proxy and witness minima.
    """
    frames = _frames(layout, q)
    low = _proxy_minima(layout, q)
    cand: list[int] = []
    bound: list[float] = []
    for e in range(layout.n_exact):
        if _balls_clear(layout, frames, e, margin):
            low[e] = np.inf  # the kernel does not evaluate the block
        cleared = bool(low[e] >= margin)
        wit = _witness_minimum(layout, frames, e, inner_only=cleared, reach=margin, stop=margin - PROOF_TOL)
        if wit < margin - PROOF_TOL:
            return 1, np.array(cand, dtype=np.int64), np.array(bound)
        if cleared and wit >= margin:
            continue
        sep, _ = gjk(layout, frames, e, margin)
        if sep == 1:
            return 1, np.array(cand, dtype=np.int64), np.array(bound)
        if sep == 0:
            continue
        cand.append(e)
        bound.append(min(low[e], wit))
    return (2 if cand else 0), np.array(cand, dtype=np.int64), np.array(bound)


# -- the compiled kernel ------------------------------------------------------------------------


def _typed(lib):
    """Set the argument and result types of the kernel's functions; return the library."""
    ptr, i32, dbl = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    lib.cd_work_size.argtypes = [ptr]
    lib.cd_work_size.restype = i32
    lib.cd_distances.argtypes = [ptr, ptr, i32, ptr, ptr, ptr, ptr]
    lib.cd_distances.restype = i32
    lib.cd_signed_distances.argtypes = [ptr, ptr]
    lib.cd_signed_distances.restype = i32
    lib.cd_pair_minima.argtypes = [ptr, ptr, dbl, ptr, ptr]
    lib.cd_pair_minima.restype = i32
    lib.cd_screen.argtypes = [ptr, ptr, dbl, ptr, ptr, ptr, ptr]
    lib.cd_screen.restype = i32
    lib.cd_screen_batch.argtypes = [ptr, i32, ptr, dbl, ptr, ptr]
    lib.cd_screen_batch.restype = None
    lib.cd_cpu_avx2.restype = i32
    lib.cd_built_avx2.restype = i32
    return lib


def _avx2_build():
    """Load the kernel built with :data:`AVX2_FLAGS` (with the package, else now); None when it fails."""
    flags = f"{_FLAGS} {AVX2_FLAGS}"
    path = packaged_library(SOURCE, AVX2_NAME) or compile_library(SOURCE, AVX2_NAME, flags=flags)
    if path is None:
        return None
    try:
        return _typed(ctypes.CDLL(path))
    except (OSError, AttributeError):
        return None


def builds() -> dict:
    """Return the kernel's builds: ``{"generic": CDLL or None, "avx2": CDLL or None}``.

    ``generic``: ``distance.c`` built for the machine's baseline (x86-64: SSE2); ``avx2``: the same
    source built with :data:`AVX2_FLAGS`, only where the CPU runs AVX2 (``cd_cpu_avx2``) and the
    build succeeds. The two give the same d, J and minimizers bit for bit (the same IEEE
    operations in the same order: no fused multiply-add); the AVX2 one takes fewer instructions.
    Both None without a compiler and a packaged build, or with ``PLANNER_COMPILE=0``.
    """
    if not _BUILDS:
        lib = load_library(SOURCE, "distance", flags=_FLAGS, what="the proxy distances of CollisionModel")
        generic = None if lib is None else _typed(lib)
        _BUILDS["generic"] = generic
        _BUILDS["avx2"] = _avx2_build() if generic is not None and generic.cd_cpu_avx2() else None
    return dict(_BUILDS) if compile_enabled() else {"generic": None, "avx2": None}


def library():
    """Return the loaded kernel (argument types set), or None (no compiler, PLANNER_COMPILE=0).

    The AVX2 build where the CPU runs it, else the generic one (:func:`builds`).
    """
    found = builds()
    return found["avx2"] or found["generic"]


class Kernel:
    """The proxy distances of one layout, compiled (``lib``) or in NumPy (``lib=None``).

    The methods take a q already checked for shape; a q that is not finite or beyond
    ±MAX_MAGNITUDE makes them return None (the caller reports it).
    """

    def __init__(self, layout: Layout, lib=None):
        self.layout = layout
        self.lib = lib
        self._ref = ctypes.byref(layout.struct)
        size = int(lib.cd_work_size(self._ref)) if lib is not None else 0
        self._work = np.zeros(max(size, 1))
        self._cand = np.zeros(max(layout.n_exact, 1), dtype=np.int32)
        self._low = np.zeros(max(layout.n_exact, 1))
        self._count = np.zeros(1, dtype=np.int32)
        self._q = np.zeros(layout.n)
        self._far = np.inf
        self._call = _Call(q=self._q.ctypes.data, far=self._far, buf=self._work.ctypes.data)
        self._call_ref = ctypes.byref(self._call)
        self._rows: tuple | None = None  # (row count, output buffers, the address of J's)
        self._mode: bool | None = None  # J wanted, when the call's idx is None (None: set per call)

    @staticmethod
    def _bad(q: np.ndarray) -> bool:
        return not bool(np.all(np.abs(q) <= MAX_MAGNITUDE))

    def distances(self, q: np.ndarray, idx: np.ndarray | None = None, *, jacobian: bool = True):
        """(d (m,), J (m, n) or None) of the proxy pairs ``idx`` (int32 array; None: all), or None."""
        layout = self.layout
        m = layout.n_pairs if idx is None else len(idx)
        if self.lib is None:
            return None if self._bad(q) else proxy_distances(layout, q, idx, jacobian=jacobian)
        d = np.empty(m)
        J = np.zeros((m, layout.n), order="F") if jacobian else None
        code = self.lib.cd_distances(
            self._ref,
            q.ctypes.data,
            m,
            None if idx is None else idx.ctypes.data,
            d.ctypes.data,
            None if J is None else J.ctypes.data,
            self._work.ctypes.data,
        )
        return None if code < 0 else (d, J)

    def pair_distances(self, q: np.ndarray, far: float, *, jacobian: bool = True):
        """(d (E,), J (E, n) or None, proxy pair (E,) int) of :func:`pair_distances`, or None for a bad q."""
        return self.exact_distances(q, far, jacobian=jacobian, index=True)

    def exact_distances(
        self,
        q: np.ndarray,
        far: float,
        idx: np.ndarray | None = None,
        *,
        jacobian: bool = True,
        index: bool = False,
    ):
        """(d, J or None, proxy pair or None) of :func:`pair_distances` for the exact pairs ``idx``.

        ``idx``: an int32 array of exact pair indices (None: all E, in order); the rows come in
        its order; the proxy pairs (int64) only with ``index``. None for a bad q. The compiled
        path copies q into a buffer and writes into buffers kept with the kernel (their
        addresses taken once per row count); the caller gets copies.
        """
        layout = self.layout
        if self.lib is None:
            if self._bad(q):
                return None
            d, J, arg = pair_distances(layout, q, far=far, jacobian=jacobian)
            if idx is not None:
                d, arg, J = d[idx], arg[idx], (None if J is None else np.asfortranarray(J[idx]))
            return d, J, (arg if index else None)
        m = layout.n_exact if idx is None else len(idx)
        call = self._call
        if self._rows is None or self._rows[0] != m:
            bufs = (np.empty(m), np.empty((m, layout.n), order="F"), np.empty(m, dtype=np.int32))
            self._rows = (m, bufs, bufs[1].ctypes.data)
            call.count, call.d, call.arg = m, bufs[0].ctypes.data, bufs[2].ctypes.data
            self._mode = None
        _, (d, J, arg), at_J = self._rows
        self._q[:] = q
        if far != self._far:  # a ctypes field costs a conversion: set only when it changes
            call.far = self._far = far
        if idx is not None or self._mode is not jacobian:  # likewise idx and J
            call.idx = None if idx is None else idx.ctypes.data
            call.J = at_J if jacobian else None
            self._mode = jacobian if idx is None else None
        if self.lib.cd_signed_distances(self._ref, self._call_ref) < 0:
            return None
        return d.copy(), (J.copy(order="K") if jacobian else None), (arg.astype(np.int64) if index else None)

    def minima(self, q: np.ndarray, threshold: float = -np.inf) -> np.ndarray | None:
        """Return the lower bounds of :func:`pair_minima` (E,), or None for a bad q."""
        if self.lib is None:
            return None if self._bad(q) else pair_minima(self.layout, q, threshold)
        out = np.empty(self.layout.n_exact)
        code = self.lib.cd_pair_minima(
            self._ref, q.ctypes.data, threshold, out.ctypes.data, self._work.ctypes.data
        )
        return None if code < 0 else out

    def screen(self, q: np.ndarray, margin: float):
        """(status, candidate exact pairs, their proxy minima) as :func:`screen`, or None."""
        if self.lib is None:
            return None if self._bad(q) else screen(self.layout, q, margin)
        status = self.lib.cd_screen(
            self._ref,
            q.ctypes.data,
            margin,
            self._cand.ctypes.data,
            self._low.ctypes.data,
            self._count.ctypes.data,
            self._work.ctypes.data,
        )
        if status < 0:
            return None
        k = int(self._count[0])
        return status, self._cand[:k].astype(np.int64), self._low[:k].copy()

    def screen_batch(self, Q: np.ndarray, margin: float) -> np.ndarray:
        """Status (M,) int8 of the configurations Q (M, n) (checked finite by the caller)."""
        if self.lib is None:
            return np.array([screen(self.layout, q, margin)[0] for q in Q], dtype=np.int8)
        Q = np.ascontiguousarray(Q, dtype=float)
        status = np.empty(len(Q), dtype=np.int8)
        work = self._work.ctypes.data
        self.lib.cd_screen_batch(self._ref, len(Q), Q.ctypes.data, margin, status.ctypes.data, work)
        return status
