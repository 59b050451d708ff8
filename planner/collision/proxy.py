"""The sphere proxy of an arm's bodies: fitted or given spheres, proved to contain the exact shapes.

Definitions (one body at a time, everything in the frame of its joint)
-----------------------------------------------------------------------
* **Pieces.** Every shape becomes triangles: a mesh its own; a box its 12 triangles; a cylinder
  the prism on a regular polygon *circumscribed* about its circle; a sphere a geodesic polyhedron
  scaled until every face plane is at least the radius from the centre; a capsule both (its two
  balls and its cylinder). Each polyhedron contains its primitive and is at most
  :data:`TESSELLATION_TOL` outside it. A piece is **solid** when it is a closed, consistently
  oriented surface that is star-shaped from a centre point o (every fan tetrahedron (o, a, b, c)
  of its triangles has positive volume): the fan tetrahedra then tile the solid. Every polyhedron
  of a primitive and every convex mesh is solid; a mesh that is not (the Panda's ``link6.obj`` is
  a set of open, overlapping shells) is a **surface** piece.
* **Containment, proved.** The union U of the body's spheres contains every solid piece (each
  fan tetrahedron) and every surface piece (each triangle): recursive bisection of a simplex's
  longest edge until all its vertices lie in one sphere, which then contains the whole simplex (a
  ball is convex). A simplex whose longest edge is below :data:`FLOOR` and is still in no sphere
  grows the sphere that needs the least growth to take its vertices; that growth is the sphere's
  ``inflation``. So for any obstacle disjoint from a solid piece, the distance from U is at most
  the distance from the piece (proxy clearance ≤ exact clearance); for a surface piece the same
  holds for obstacles off the surface.
* **Fitted spheres.** A candidate sphere is centred at a point c inside the body, with radius
  ρ(c) + δ where ρ(c) is the distance from c to the nearest triangle: the ball of radius ρ(c) lies
  in the body, so the candidate reaches at most δ beyond the body (its protrusion is ≤ δ). A
  greedy set cover picks candidates until every sample point (a grid on every triangle, every
  vertex, and interior points) is inside one of them by a margin, then the proof above runs.
* **Given spheres** (a spherized URDF): kept; sample points outside them by more than δ are
  covered by fitted spheres added to the body; points outside by less grow the nearest sphere by
  the least amount; then the proof runs. Sphere order per body: the given ones first.
* **Protrusion** (how far the proxy sticks out, :func:`protrusion`): for points spread uniformly
  over the boundary of U, their distance to the exact body (0 inside it); reported as the median
  and the maximum over the points, per body and overall.

Everything is deterministic: the sample grids are regular, and the one random choice (a subset of
interior candidates) uses a seeded generator.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from planner._checks import check_count, check_positive
from planner.collision.bodies import Body, SphereProxy
from planner.collision.shapes import Shape
from planner.errors import InvalidInput

__all__ = [
    "Piece",
    "tessellate",
    "fit_proxy",
    "prove_cover",
    "protrusion",
    "Protrusion",
    "LADDER",
    "BUDGET",
    "SEED_GAP",
    "FLOOR",
    "TESSELLATION_TOL",
]

#: The protrusions δ [m] a fitted body may get (:func:`fit_proxy` picks one per body).
LADDER = (3e-3, 4e-3, 6e-3, 8e-3, 12e-3, 16e-3, 24e-3, 32e-3, 48e-3)
#: Default most spheres of a fitted proxy.
BUDGET = 128
#: A given sphere model is completed by fitted spheres where the shapes stick out of it by more
#: than SEED_GAP [m]; where by less, its nearest sphere grows (growing a given sphere by more,
#: e.g. the Panda's 59 by up to 8 mm, leaves the link5–link7 pair in contact in every pose).
SEED_GAP = 2e-3
#: Margin [m] by which the greedy cover puts every sample inside a sphere.
MARGIN = 5e-4
#: Sample spacing [m] of the surface grid the greedy cover uses (at most a tenth of the body's size).
SPACING = 8e-3
#: Longest edge [m] below which an uncovered simplex grows a sphere instead of being split.
FLOOR = 5e-4
#: Largest distance [m] of a primitive's circumscribed polyhedron outside the primitive.
TESSELLATION_TOL = 1e-4
#: Most interior candidate centres per body.
CANDIDATES = 1200
#: Safety slack [m] of the proof: a vertex counts as inside when |v − c| ≤ r − SLACK.
SLACK = 1e-9
#: Most surface samples of one body (a larger body gets a coarser grid).
MAX_SAMPLES_BODY = 15_000
#: Samples per block when samples are their own candidates (bounds the memory of the cover).
BLOCK = 2000
#: Most simplices alive during the proof of one body (the fit is refused beyond).
MAX_SIMPLICES = 5_000_000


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


def _medial_candidates(
    T: np.ndarray, tris: TriangleSet, rng: np.random.Generator, *, cells: int = 40
) -> np.ndarray:
    """Return candidate centres near the medial axis of the region the triangles T (m, 3, 3) enclose.

    A voxel grid: walls are the voxels a fine grid of points on the triangles falls into, the
    interior what a flood fill from outside does not reach; the ridge of the interior's distance
    transform (voxels at least as far from the walls as their 26 neighbours) approximates the
    medial axis. Up to :data:`CANDIDATES` ridge voxels (seeded choice) then climb the exact
    distance to the triangles (steps away from their nearest point, halved when they do not gain).
    Only a guess at good centres: containment is decided by the proof.
    """
    from scipy.ndimage import binary_fill_holes, distance_transform_edt, maximum_filter

    lo, hi = T.reshape(-1, 3).min(axis=0), T.reshape(-1, 3).max(axis=0)
    h = max(float(np.max(hi - lo)) / cells, 1e-5)
    origin = lo - 2 * h
    shape = tuple(int(x) for x in np.ceil((hi - lo) / h).astype(int) + 5)
    walls = np.zeros(shape, dtype=bool)
    idx = np.floor((grid_points(T, 0.5 * h, unique=False) - origin) / h).astype(int)
    walls[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    inside = binary_fill_holes(walls) & ~walls
    if not inside.any():
        return np.zeros((0, 3))
    edt = distance_transform_edt(inside)
    ridge = inside & (edt >= maximum_filter(edt, size=3) - 1e-9)
    picked: list[np.ndarray] = []
    for mask in (ridge, inside & ~ridge):  # the ridge first, then any interior voxel
        cells_ = np.argwhere(mask)
        room = CANDIDATES - int(sum(c.shape[0] for c in picked))
        if cells_.shape[0] > room:
            cells_ = cells_[np.sort(rng.choice(cells_.shape[0], room, replace=False))]
        picked.append(cells_)
    C = origin + (np.concatenate(picked) + 0.5) * h
    rho, near = tris.nearest(C)
    step = np.full(C.shape[0], 0.5 * h)
    for _ in range(6):
        away = C - near
        norm = np.linalg.norm(away, axis=1, keepdims=True)
        trial = C + step[:, None] * np.divide(away, norm, out=np.zeros_like(away), where=norm > 0)
        r_t, n_t = tris.nearest(trial)
        better = r_t > rho
        C[better], rho[better], near[better] = trial[better], r_t[better], n_t[better]
        step[~better] *= 0.5
    return C


# -- the fit -------------------------------------------------------------------------------


def _greedy_cover(covered_by: np.ndarray) -> list[int]:
    """Return the candidates that cover every coverable sample, picked greedily; ``covered_by`` (P, C).

    Each step takes the candidate (column) covering the most samples (rows) not yet covered.
    """
    open_ = covered_by.any(axis=1)
    gain = covered_by[open_].sum(axis=0)
    chosen = []
    while gain.size and gain.max() > 0:
        k = int(np.argmax(gain))
        chosen.append(k)
        newly = covered_by[:, k] & open_
        gain -= covered_by[newly].sum(axis=0)
        open_ &= ~newly
    return chosen


def _distances(A: np.ndarray, B: np.ndarray, dtype=np.float64) -> np.ndarray:
    """Return the distances (a, b) [m] between the rows of A (a, 3) and B (b, 3)."""
    A, B = A.astype(dtype), B.astype(dtype)
    d2 = A @ (-2.0 * B.T).astype(dtype)
    d2 += (A * A).sum(axis=1)[:, None]
    d2 += (B * B).sum(axis=1)[None]
    np.maximum(d2, 0.0, out=d2)
    return np.sqrt(d2, out=d2)


def _shrink(
    samples: np.ndarray, centers: np.ndarray, radii: np.ndarray, *, fixed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Shrink each sphere (largest first) to the samples only it covers (with MARGIN); drop it if none.

    The first ``fixed`` spheres are kept as they are (they only count as covering). Every sample
    covered before stays covered.
    """
    D = _distances(samples, centers)  # (P, S)
    cover = D <= radii[None] - MARGIN
    count = cover.sum(axis=1)
    radii = radii.copy()
    keep = np.ones(len(radii), dtype=bool)
    for k in fixed + np.argsort(-radii[fixed:], kind="stable"):
        exclusive = cover[:, k] & (count == 1)
        count -= cover[:, k]
        if not exclusive.any():
            keep[k] = False
            cover[:, k] = False
            continue
        radii[k] = float(D[exclusive, k].max()) + MARGIN
        cover[:, k] = D[:, k] <= radii[k] - MARGIN
        count += cover[:, k]
    return centers[keep], radii[keep]


def _grow_to_cover(samples: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Grow radii until every sample is MARGIN inside a sphere, each time by the least growth.

    The sample farthest outside is taken first; it grows the sphere that needs the least growth.
    Returns the new radii.
    """
    radii = radii.copy()
    gap = _distances(samples, centers) - radii[None] + MARGIN  # (P, S): > 0 where outside
    need = gap.min(axis=1)
    while True:
        worst = int(np.argmax(need))
        if need[worst] <= 0:
            return radii
        k = int(np.argmin(gap[worst]))
        grow = gap[worst, k]
        radii[k] += grow
        gap[:, k] -= grow
        np.minimum(need, gap[:, k], out=need)


def prove_cover(
    simplices: np.ndarray, centers: np.ndarray, radii: np.ndarray, *, floor: float = FLOOR
) -> np.ndarray:
    """Return radii (S,) ≥ ``radii`` with which the spheres contain every simplex, proved.

    ``simplices`` (N, k, 3), k = 3 (triangles) or 4 (tetrahedra). A simplex is taken when all
    its vertices are within r − :data:`SLACK` of one centre (a ball is convex); otherwise it is
    bisected across its longest edge, and one whose longest edge is below ``floor`` [m] grows
    the sphere needing the least growth to take its vertices (then it is taken).

    Raises
    ------
    InvalidInput
        No sphere at all, or the bisection would keep more than :data:`MAX_SIMPLICES` simplices
        alive.
    """
    radii = np.array(radii, dtype=float)
    if centers.shape[0] == 0:
        raise InvalidInput("proxy: a body has shapes but no sphere to contain them")
    k = simplices.shape[1]
    pairs = np.array([(i, j) for i in range(k) for j in range(i + 1, k)])
    alive = np.asarray(simplices, dtype=float)
    while alive.shape[0]:
        if alive.shape[0] > MAX_SIMPLICES:
            raise InvalidInput(f"proxy: proving the cover needs more than {MAX_SIMPLICES} pieces")
        rest = []
        step = max(1, 2_000_000 // (k * centers.shape[0]))
        for s in range(0, alive.shape[0], step):
            chunk = alive[s : s + step]
            d = _distances(chunk.reshape(-1, 3), centers).reshape(chunk.shape[0], k, -1)  # (n, k, S)
            rest.append(chunk[~np.any(np.all(d <= radii - SLACK, axis=1), axis=1)])
        alive = np.concatenate(rest)
        if not alive.shape[0]:
            break
        lengths = np.linalg.norm(alive[:, pairs[:, 0]] - alive[:, pairs[:, 1]], axis=2)
        small = lengths.max(axis=1) < floor
        for piece in alive[small]:
            need = np.linalg.norm(piece[:, None, :] - centers[None], axis=2).max(axis=0) + 2 * SLACK  # (S,)
            if np.any(need <= radii):
                continue
            j = int(np.argmin(need - radii))
            radii[j] = need[j]
        big = alive[~small]
        e = pairs[lengths[~small].argmax(axis=1)]
        rows = np.arange(big.shape[0])
        mid = 0.5 * (big[rows, e[:, 0]] + big[rows, e[:, 1]])
        first, second = big.copy(), big.copy()
        first[rows, e[:, 1]] = mid
        second[rows, e[:, 0]] = mid
        alive = np.concatenate([first, second])
    return radii


class _BodyFit:
    """One body's samples and candidate spheres, from which covers at any δ are drawn.

    With ``seeds`` (k, 4) given spheres, the covers keep them first and add fitted spheres only for
    the samples more than :data:`SEED_GAP` outside them.
    """

    def __init__(self, pieces: list[Piece], rng: np.random.Generator, seeds: np.ndarray | None = None):
        self.pieces = pieces
        self.T = np.concatenate([p.triangles() for p in pieces])
        self.tris = TriangleSet(self.T)
        lo, hi = self.T.reshape(-1, 3).min(axis=0), self.T.reshape(-1, 3).max(axis=0)
        self.area = float(
            0.5
            * np.linalg.norm(np.cross(self.T[:, 1] - self.T[:, 0], self.T[:, 2] - self.T[:, 0]), axis=1).sum()
        )
        spacing = min(SPACING, 0.1 * float(np.max(hi - lo)))
        spacing = max(spacing, float(np.sqrt(0.7 * self.area / MAX_SAMPLES_BODY)))  # bounded memory
        self.samples = grid_points(self.T, spacing)
        self.candidates = _medial_candidates(self.T, self.tris, rng)
        self.rho = self._inner_radius(self.candidates)
        self.seeds = np.zeros((0, 4)) if seeds is None else np.asarray(seeds, dtype=float).reshape(-1, 4)
        self.targets = np.ones(self.samples.shape[0], dtype=bool)
        if self.seeds.shape[0]:
            outside = (_distances(self.samples, self.seeds[:, :3]) - self.seeds[None, :, 3]).min(axis=1)
            self.targets = outside > SEED_GAP
        self.weight = self.area * float(self.targets.mean()) if self.targets.size else 0.0
        self.D = _distances(self.samples[self.targets], self.candidates, np.float32)  # (P, C), to rank only

    def _inner_radius(self, C: np.ndarray) -> np.ndarray:
        """ρ(c): the radius of a ball about c inside the body (0 where none is known).

        For c inside a solid piece (winding number ≥ 1/2), its distance to that piece's
        triangles (the largest over such pieces); otherwise its distance to all the triangles.
        """
        rho = self.tris.nearest(C)[0]
        if len(self.pieces) > 1:
            for p in self.pieces:
                if p.center is None:
                    continue
                T = p.triangles()
                inside = winding_numbers(C, T) >= 0.5
                if inside.any():
                    rho[inside] = np.maximum(rho[inside], TriangleSet(T).nearest(C[inside])[0])
        return rho

    def cover(self, delta: float) -> tuple[np.ndarray, np.ndarray]:
        """Return spheres (centres (S, 3), radii (S,)): the given ones, then fitted ones at protrusion δ.

        The fitted ones cover every target sample with MARGIN: greedy over the candidates (radius
        ρ + δ), then over the samples left (themselves candidates), then shrunk (:func:`_shrink`).
        """
        centers, radii = self.seeds[:, :3], self.seeds[:, 3]
        if self.targets.any():
            reach = (self.rho + delta - MARGIN).astype(np.float32)
            covered_by = self.D <= reach[None]
            chosen = _greedy_cover(covered_by)
            centers = np.concatenate([centers, self.candidates[chosen]])
            radii = np.concatenate([radii, self.rho[chosen] + delta])
            left = ~covered_by[:, chosen].any(axis=1)
            if left.any():
                c_own, r_own = self._own_cover(self.samples[self.targets][left], delta)
                centers, radii = np.concatenate([centers, c_own]), np.concatenate([radii, r_own])
        targets = self.samples[self.targets]
        return _shrink(targets, centers, radii, fixed=self.seeds.shape[0])

    def _own_cover(self, S: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
        """Spheres centred at samples S (each its own candidate, radius ρ + δ) covering them all.

        Greedy within blocks of :data:`BLOCK` samples taken along their first principal axis,
        so that memory stays bounded.
        """
        r = self.tris.nearest(S)[0] + delta
        order = np.argsort(
            (S - S.mean(axis=0)) @ np.linalg.svd(S - S.mean(axis=0), full_matrices=False)[2][0]
        )
        centers, radii = [], []
        for b in range(0, S.shape[0], BLOCK):
            idx = order[b : b + BLOCK]
            own = _greedy_cover(_distances(S[idx], S[idx]) <= (r[idx] - MARGIN)[None])
            centers.append(S[idx][own])
            radii.append(r[idx][own])
        return np.concatenate(centers), np.concatenate(radii)

    def prove(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Grow to cover the samples, then prove containment of every piece (:func:`prove_cover`)."""
        radii = _grow_to_cover(self.samples, centers, radii)
        for k in (3, 4):
            group = [s for s in (p.simplices() for p in self.pieces) if s.shape[1] == k]
            if group:
                radii = prove_cover(np.concatenate(group), centers, radii)
        return radii


def _allocate(fits: dict[int, _BodyFit], budget: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Choose each body's δ from :data:`LADDER`: least Σ area · δ with at most ``budget`` spheres.

    (The area of a body with given spheres counts in the proportion of its samples they miss.)

    All bodies start at the largest δ; the step (one body to its next smaller δ) that buys the
    most area · Δδ per added sphere is taken while the total stays within the budget. Covers are
    computed only for the levels the search looks at.
    """
    top = len(LADDER) - 1
    options: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def option(i: int, level: int) -> tuple[np.ndarray, np.ndarray]:
        if (i, level) not in options:
            options[i, level] = fits[i].cover(LADDER[level])
        return options[i, level]

    level = dict.fromkeys(fits, top)
    total = sum(len(option(i, top)[1]) for i in fits)
    while True:
        best, best_ratio = None, -1.0
        for i in fits:
            if level[i] == 0:
                continue
            extra = len(option(i, level[i] - 1)[1]) - len(option(i, level[i])[1])
            if total + extra > budget:
                continue
            ratio = fits[i].weight * (LADDER[level[i]] - LADDER[level[i] - 1]) / max(extra, 0.5)
            if ratio > best_ratio:
                best, best_ratio = i, ratio
        if best is None:
            break
        total += len(option(best, level[best] - 1)[1]) - len(option(best, level[best])[1])
        level[best] -= 1
    return {i: option(i, level[i]) for i in fits}


def fit_proxy(
    bodies: tuple[Body, ...],
    *,
    spheres=None,
    budget: int = BUDGET,
    delta: float | None = None,
    seed: int = 0,
    cache: bool = True,
) -> SphereProxy:
    """Return the sphere proxy of ``bodies``, proved to contain every shape (module notes).

    Parameters
    ----------
    bodies : tuple of Body
        The arm's bodies (shapes in their joint frames).
    spheres : dict of int to ndarray (k, 4), optional
        Given spheres per body index, rows x, y, z, r [m] in the body's joint frame (a
        spherized URDF): kept (first, in order), completed by fitted spheres where the shapes
        stick out of them by more than :data:`SEED_GAP`, grown where by less (the least
        growth). Bodies without an entry are fitted.
    budget : int
        Most spheres in all (given ones included): each body's protrusion δ (of its fitted
        spheres) is chosen from :data:`LADDER` to minimize Σ area · δ within it (see
        :func:`_allocate`); when even the largest δ needs more, the largest is used. Default
        :data:`BUDGET`.
    delta : float, optional
        One protrusion δ [m] for the fitted spheres of every body instead (then ``budget`` is
        not used).
    seed : int
        Seed of the candidates' choice (the fit is deterministic for a given seed).
    cache : bool
        Keep the result in the planner cache folder, keyed by a hash of the bodies, the
        options and this module's source, and take it from there next time after proving
        again that it contains every piece (see :func:`_cached`). Default True.

    Raises
    ------
    InvalidInput
        Bad options.
    """
    budget = check_count(budget, "budget", cap=100_000)
    if delta is not None:
        delta = check_positive(delta, "delta [m]", min=2 * MARGIN, max=1.0)
    seed = check_count(seed, "seed", min=0, cap=2**32 - 1)
    spheres = {int(i): np.asarray(v, dtype=float).reshape(-1, 4) for i, v in (spheres or {}).items()}
    pieces = {i: [p for s in b.shapes for p in tessellate(s)] for i, b in enumerate(bodies)}
    pieces = {i: p for i, p in pieces.items() if p}
    source = "spheres" if spheres else "fitted"
    key = _fit_key(bodies, spheres, budget, delta, seed)
    if cache:
        found = _cached(key, pieces, source)
        if found is not None:
            return found
    fits = {i: _BodyFit(p, np.random.default_rng([seed, i]), spheres.get(i)) for i, p in pieces.items()}
    if delta is not None:
        chosen = {i: f.cover(delta) for i, f in fits.items()}
    else:
        chosen = _allocate(fits, budget)
    body_of, centers, radii, inflation = [], [], [], []
    for i in sorted(chosen):
        c, r0 = chosen[i]
        r = fits[i].prove(c, r0)
        body_of.append(np.full(len(r), i, dtype=np.int64))
        centers.append(c)
        radii.append(r)
        inflation.append(r - r0)
    if not body_of:
        proxy = SphereProxy(np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0), np.zeros(0), source)
    else:
        proxy = SphereProxy(
            np.concatenate(body_of),
            np.concatenate(centers),
            np.concatenate(radii),
            np.concatenate(inflation),
            source,
        )
    if cache:
        _store(key, proxy)
    return proxy


def _fit_key(bodies, spheres: dict, budget: int, delta: float | None, seed: int) -> str:
    """SHA-256 of everything the fit depends on: this module's source, the options, the bodies."""
    from planner._native import file_digest

    h = hashlib.sha256(file_digest(__file__).encode())
    h.update(
        repr((budget, delta, seed, LADDER, MARGIN, SPACING, FLOOR, TESSELLATION_TOL, CANDIDATES)).encode()
    )
    h.update(repr((SEED_GAP, SLACK, np.__version__)).encode())
    for i, b in enumerate(bodies):
        h.update(f"|{i}:{b.name}:{b.joint}:{len(b.shapes)}".encode())
        for s in b.shapes:
            h.update(f"{s.kind}{s.dims}".encode())
            h.update(np.ascontiguousarray(s.pose).tobytes())
            if s.vertices is not None and s.faces is not None:
                h.update(np.ascontiguousarray(s.vertices).tobytes())
                h.update(np.ascontiguousarray(s.faces).tobytes())
        if i in spheres:
            h.update(b"seeds")
            h.update(np.ascontiguousarray(spheres[i]).tobytes())
    return h.hexdigest()


def _cache_file(key: str) -> str | None:
    """Path of the cached fit for ``key``, or None when the cache folder fails its check."""
    import os

    from planner._native import cache_dir, cache_problem

    folder = cache_dir()
    if cache_problem(folder) is not None:
        return None
    return os.path.join(folder, f"proxy-{key[:32]}.npz")


def _cached(key: str, pieces: dict, source: str) -> SphereProxy | None:
    """Return the cached proxy for ``key`` if its file passes every check, else None.

    Checks: the folder is owner-only (:func:`planner._native.cache_problem`), the file is a
    regular file not writable by others whose SHA-256 matches its ``.sha256`` record, it loads
    without pickles, the arrays make a valid :class:`SphereProxy` of the same bodies, and
    :func:`prove_cover` proves again, without growing anything, that the spheres contain every
    piece. A file that fails is ignored (and overwritten by the next fit).
    """
    import os
    import stat

    from planner._native import file_digest

    path = _cache_file(key)
    if path is None or not os.path.isfile(path):
        return None
    try:
        st = os.lstat(path)
        with open(path + ".sha256", encoding="ascii") as fh:
            recorded = fh.read().strip()
        if not stat.S_ISREG(st.st_mode) or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return None
        if file_digest(path) != recorded:
            return None
        with np.load(path, allow_pickle=False) as data:
            proxy = SphereProxy(data["body"], data["centers"], data["radii"], data["inflation"], source)
    except (OSError, ValueError, KeyError, UnicodeDecodeError, InvalidInput):
        return None
    if set(np.unique(proxy.body).tolist()) != set(pieces):
        return None
    for i, body_pieces in pieces.items():
        mine = proxy.body == i
        C, R = proxy.centers[mine], proxy.radii[mine]
        for k in (3, 4):
            group = [s for s in (p.simplices() for p in body_pieces) if s.shape[1] == k]
            if group and not np.array_equal(prove_cover(np.concatenate(group), C, R), R):
                return None
    return proxy


def _store(key: str, proxy: SphereProxy) -> None:
    """Write ``proxy`` to the cache (atomically, with its SHA-256 record); failures are ignored."""
    import os

    from planner._atomic import atomic_path
    from planner._native import file_digest

    path = _cache_file(key)
    if path is None:
        return
    try:
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez(
                tmp, body=proxy.body, centers=proxy.centers, radii=proxy.radii, inflation=proxy.inflation
            )
            record = file_digest(tmp)
        os.chmod(path, 0o600)
        with atomic_path(path + ".sha256") as tmp_record:
            with open(tmp_record, "w", encoding="ascii") as fh:
                fh.write(record + "\n")
        os.chmod(path + ".sha256", 0o600)
    except OSError:
        return


# -- how far the proxy sticks out --------------------------------------------------------------


@dataclass(frozen=True)
class Protrusion:
    """How far a proxy sticks out of the exact bodies [m], from points on its boundary.

    ``median``, ``maximum``: over all points; ``per_body``: {body name: (median, maximum)};
    ``points``: how many boundary points were measured.
    """

    median: float
    maximum: float
    per_body: dict
    points: int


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


def protrusion(
    bodies: tuple[Body, ...], proxy: SphereProxy, *, points: int = 5_000, seed: int = 0
) -> Protrusion:
    """Measure how far ``proxy`` sticks out of ``bodies`` (module notes: Protrusion).

    ``points`` per body are drawn uniformly on the spheres' surfaces; those inside another sphere
    of the body are not on the union's boundary and are dropped. Each remaining point's distance
    to the body is 0 when a piece's winding number about it is ≥ 1/2 (inside), else its distance
    to the nearest triangle.
    """
    points = check_count(points, "points", cap=1_000_000)
    rng = np.random.default_rng(seed)
    all_d, per_body = [], {}
    for i, body in enumerate(bodies):
        mine = np.flatnonzero(proxy.body == i)
        if not mine.size:
            continue
        C, R = proxy.centers[mine], proxy.radii[mine]
        area = R**2
        which = rng.choice(mine.size, points, p=area / area.sum())
        u = rng.normal(size=(points, 3))
        P = C[which] + R[which, None] * u / np.linalg.norm(u, axis=1, keepdims=True)
        inside_other = np.linalg.norm(P[:, None] - C[None], axis=2) < R[None] * (1 - 1e-9)
        inside_other[np.arange(points), which] = False
        P = P[~inside_other.any(axis=1)]
        pieces = [p for s in body.shapes for p in tessellate(s)]
        T = np.concatenate([p.triangles() for p in pieces])
        inside = np.zeros(P.shape[0], dtype=bool)
        for p in pieces:
            inside |= winding_numbers(P, p.triangles()) >= 0.5
        d = np.zeros(P.shape[0])
        d[~inside] = TriangleSet(T).nearest(P[~inside])[0]
        per_body[body.name] = (float(np.median(d)), float(d.max()))
        all_d.append(d)
    d = np.concatenate(all_d) if all_d else np.zeros(1)
    return Protrusion(float(np.median(d)), float(d.max()), per_body, int(d.size))
