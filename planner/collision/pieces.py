"""The shapes of a body as polyhedra ("pieces"), and what the proxy's fit and proof ask of them.

* A mesh is its own piece; a box its 12 triangles; a cylinder the prism on the regular polygon
  *circumscribed* about its circle; a sphere a geodesic polyhedron scaled until every face plane
  is at least the radius from the centre; a capsule both (its two balls and its cylinder). Each
  polyhedron contains its primitive and reaches at most :data:`TESSELLATION_TOL` beyond it
  (N sides with r (1/cos(π/N) − 1) ≤ tol; the ball's vertices at r / h_min, h_min the smallest
  distance from the centre to a face plane of the unit polyhedron).
* A piece is **solid** when it is a closed, consistently oriented surface star-shaped from a
  centre o (every fan tetrahedron (o, a, b, c) of its triangles has a positive volume): the fan
  tetrahedra then tile the solid. The primitives' polyhedra and the convex meshes are solid; a
  mesh that is not (the Panda's ``link6.obj``: open, overlapping shells) is a **surface** piece.

Also here: exact point–triangle distances through coal (:class:`TriangleSet`), a sample grid on
triangles (:func:`grid_points`) and generalized winding numbers (:func:`winding_numbers`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.collision.shapes import Shape

__all__ = [
    "Piece",
    "tessellate",
    "star_center",
    "TriangleSet",
    "grid_points",
    "winding_numbers",
    "TESSELLATION_TOL",
]

#: Largest distance [m] of a primitive's circumscribed polyhedron outside the primitive.
TESSELLATION_TOL = 1e-4


@dataclass(frozen=True, eq=False)
class Piece:
    """A closed polyhedron or a triangle surface of one body, in its joint frame.

    ``vertices`` (V, 3) [m], ``faces`` (F, 3) int, ``center`` (3,) the point the solid is
    star-shaped from, or None for a surface piece.
    """

    vertices: np.ndarray
    faces: np.ndarray
    center: np.ndarray | None

    def triangles(self) -> np.ndarray:
        """Return the triangles (F, 3, 3) [m]."""
        return self.vertices[self.faces]

    def simplices(self) -> np.ndarray:
        """Return what the proof covers: fan tetrahedra (F, 4, 3) of a solid, else triangles (F, 3, 3)."""
        T = self.triangles()
        if self.center is None:
            return T
        return np.concatenate([np.broadcast_to(self.center, (T.shape[0], 1, 3)), T], axis=1)


# -- tessellation --------------------------------------------------------------------------


def _prism(radius: float, length: float, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Prism on the regular N-gon whose inscribed circle has ``radius``, |z| ≤ length/2.

    N is the least with radius (1/cos(π/N) − 1) ≤ tol (at least 8).
    """
    n = max(8, int(np.ceil(np.pi / np.arccos(1.0 / (1.0 + tol / radius)))))
    R = radius / np.cos(np.pi / n)
    a = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([R * np.cos(a), R * np.sin(a)])
    h = 0.5 * length
    V = np.vstack([np.column_stack([ring, np.full(n, -h)]), np.column_stack([ring, np.full(n, h)])])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]
    for i in range(1, n - 1):
        faces += [(0, i + 1, i), (n, n + i, n + i + 1)]
    return V, np.array(faces, dtype=np.int64)


def _ball(radius: float, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Geodesic polyhedron (icosahedron subdivided) whose faces are all ≥ radius from the origin.

    Subdivided until it is at most ``tol`` outside the ball (its vertices at radius / h_min).
    """
    t = (1 + 5**0.5) / 2
    V = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t]]
        + [[0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
        dtype=float,
    )
    F = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4]]
        + [[11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8]]
        + [[3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
        dtype=np.int64,
    )
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    while True:
        T = V[F]
        n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        h_min = float(np.min(np.einsum("ij,ij->i", n / np.linalg.norm(n, axis=1, keepdims=True), T[:, 0])))
        if radius * (1.0 / h_min - 1.0) <= tol or len(F) > 20_000:
            return V * (radius / h_min), F
        V, F = _subdivided(V, F)


def _subdivided(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split each triangle into four at its edge midpoints, pushed onto the unit sphere."""
    edges: dict[tuple[int, int], int] = {}
    points = list(V)

    def mid(i: int, j: int) -> int:
        key = (min(i, j), max(i, j))
        if key not in edges:
            m = V[i] + V[j]
            points.append(m / np.linalg.norm(m))
            edges[key] = len(points) - 1
        return edges[key]

    new = []
    for a, b, c in F:
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    return np.array(points), np.array(new, dtype=np.int64)


def _placed(V: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return V @ pose[:3, :3].T + pose[:3, 3]


def _solid(V: np.ndarray, F: np.ndarray, center: np.ndarray) -> Piece:
    """Return the solid piece of a closed polyhedron star-shaped from ``center``, faces turned outwards."""
    T = V[F] - center
    if np.einsum("ij,ij->", T[:, 0], np.cross(T[:, 1], T[:, 2])) < 0:
        F = F[:, ::-1]
    return Piece(V, np.ascontiguousarray(F), center)


def star_center(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray | None:
    """Return a point the closed mesh is star-shaped from, or None.

    Needed: every edge used once in each direction (closed and consistently oriented) and every
    fan tetrahedron (o, a, b, c) of positive volume, for o the vertex mean or the volume centroid
    (faces facing inwards are flipped first).
    """
    F = faces
    directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    if np.unique(directed, axis=0).shape[0] != directed.shape[0]:
        return None
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    if np.any(counts != 2):
        return None
    T = vertices[F]
    six_vol = np.einsum("ij,ij->i", T[:, 0], np.cross(T[:, 1], T[:, 2]))
    if six_vol.sum() < 0:
        T = T[:, ::-1]
        six_vol = -six_vol
    volume = six_vol.sum()
    centroid = (six_vol[:, None] * T.sum(axis=1)).sum(axis=0) / (4.0 * volume) if volume > 0 else None
    for o in (vertices.mean(axis=0), centroid):
        if o is None:
            continue
        v = np.einsum("ij,ij->i", T[:, 0] - o, np.cross(T[:, 1] - o, T[:, 2] - o))
        if np.all(v > 1e-18):
            return o
    return None


def tessellate(shape: Shape, *, tol: float = TESSELLATION_TOL) -> list[Piece]:
    """Return the pieces of ``shape`` (in its owner's frame): polyhedra containing it.

    A box, a cylinder, a sphere and a capsule give solid pieces at most ``tol`` [m] outside them;
    a mesh gives itself, solid when :func:`star_center` finds a centre.
    """
    kind, dims, pose = shape.kind, shape.dims, shape.pose
    if kind == "mesh":
        assert shape.vertices is not None and shape.faces is not None
        V = _placed(shape.vertices, pose)
        center = star_center(V, shape.faces)
        F = shape.faces
        if (
            center is not None
            and np.einsum("ij,ij->", V[F[:, 0]] - center, np.cross(V[F[:, 1]], V[F[:, 2]])) < 0
        ):
            F = F[:, ::-1]
        return [Piece(V, np.ascontiguousarray(F), center)]
    if kind == "box":
        h = 0.5 * np.array(dims)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) * h
        F = np.array(
            [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1]]
            + [[2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
            dtype=np.int64,
        )
        return [_solid(_placed(corners, pose), F, pose[:3, 3].copy())]
    if kind == "sphere":
        V, F = _ball(dims[0], tol)
        return [_solid(_placed(V, pose), F, pose[:3, 3].copy())]
    radius, length = dims
    V, F = _prism(radius, length, tol)
    pieces = [_solid(_placed(V, pose), F, pose[:3, 3].copy())]
    if kind == "capsule":
        Vb, Fb = _ball(radius, tol)
        for z in (-0.5 * length, 0.5 * length):
            at = pose.copy()
            at[:3, 3] = pose[:3, 3] + z * pose[:3, 2]
            pieces.append(_solid(_placed(Vb, at), Fb, at[:3, 3].copy()))
    return pieces


# -- distances and samples -----------------------------------------------------------------


class TriangleSet:
    """Nearest points on a set of triangles (m, 3, 3) [m], through a coal bounding-volume hierarchy."""

    def __init__(self, T: np.ndarray):
        import coal

        T = np.ascontiguousarray(T, dtype=float)
        self._model = coal.BVHModelOBBRSS()
        self._model.beginModel(T.shape[0], 3 * T.shape[0])
        self._model.addVertices(T.reshape(-1, 3))
        self._model.addTriangles(np.arange(3 * T.shape[0]).reshape(-1, 3))
        self._model.endModel()
        self._point = coal.Sphere(0.0)
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()
        self._identity = coal.Transform3s()
        self._coal = coal

    def nearest(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return distances (n,) [m] from points P (n, 3) to the triangles, and the nearest points (n, 3)."""
        coal = self._coal
        dist = np.empty(P.shape[0])
        near = np.empty((P.shape[0], 3))
        eye = np.eye(3)
        for i, x in enumerate(P):
            self._result.clear()
            dist[i] = coal.distance(
                self._model,
                self._identity,
                self._point,
                coal.Transform3s(eye, x),
                self._request,
                self._result,
            )
            near[i] = self._result.getNearestPoint1()
        return np.abs(dist), near


def grid_points(T: np.ndarray, spacing: float, *, unique: bool = True) -> np.ndarray:
    """Return points on triangles T (m, 3, 3) no farther than ``spacing`` [m] apart along the surface.

    The vertices of the triangles bisected across their longest edge until every edge is at most
    ``spacing`` (so their number grows with the area, not with the square of a sliver's length);
    repeated points are dropped when ``unique``.
    """
    out = [T.reshape(-1, 3)]
    alive = T
    while alive.shape[0]:
        lengths = np.stack(
            [np.linalg.norm(alive[:, i] - alive[:, (i + 1) % 3], axis=1) for i in range(3)], axis=1
        )
        alive = alive[lengths.max(axis=1) > spacing]
        if not alive.shape[0]:
            break
        e = lengths[lengths.max(axis=1) > spacing].argmax(axis=1)
        rows = np.arange(alive.shape[0])
        i, j = e, (e + 1) % 3
        mid = 0.5 * (alive[rows, i] + alive[rows, j])
        out.append(mid)
        first, second = alive.copy(), alive.copy()
        first[rows, j] = mid
        second[rows, i] = mid
        alive = np.concatenate([first, second])
    P = np.concatenate(out)
    if not unique:
        return P
    _, keep = np.unique(
        P @ np.array([0.5773502691896258, 0.3141592653589793, 0.7548776662466927]), return_index=True
    )
    return P[np.sort(keep)]


def winding_numbers(P: np.ndarray, T: np.ndarray, *, block: int = 4_000_000) -> np.ndarray:
    """Return the generalized winding number (n,) of triangles T (m, 3, 3) about points P (n, 3).

    Σ solid angles / 4π (Van Oosterom–Strackee): 1 inside a closed outward surface, 0 outside.
    """
    out = np.empty(P.shape[0])
    step = max(1, block // max(1, T.shape[0]))
    for s in range(0, P.shape[0], step):
        a = T[None, :, 0] - P[s : s + step, None]
        b = T[None, :, 1] - P[s : s + step, None]
        c = T[None, :, 2] - P[s : s + step, None]
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        num = np.einsum("...k,...k", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("...k,...k", a, b) * lc
            + np.einsum("...k,...k", a, c) * lb
            + np.einsum("...k,...k", b, c) * la
        )
        out[s : s + step] = 2.0 * np.arctan2(num, den).sum(axis=1) / (4.0 * np.pi)
    return out
