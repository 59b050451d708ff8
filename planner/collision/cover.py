"""Containment of a body's pieces in a union of spheres, proved; and how far the union sticks out.

* **Proof** (:func:`prove_cover`). The union U of a body's spheres contains a simplex (a fan
  tetrahedron of a solid piece, or a triangle of a surface piece) when all its vertices lie in one
  sphere (a ball is convex). A simplex that is in no sphere is bisected across its longest edge;
  one whose longest edge is below :data:`FLOOR` grows the sphere that needs the least growth to
  take its vertices (its recorded ``inflation``). When every simplex is taken, U contains every
  solid piece and every surface piece: for any obstacle disjoint from a solid piece, the distance
  from U is at most the distance from the piece (proxy clearance ≤ exact clearance); for a
  surface piece the same holds for obstacles that do not cross the surface.
* **Protrusion** (:func:`protrusion`): for points spread uniformly over the boundary of U, their
  distance to the exact body (0 inside it: a piece's winding number ≥ 1/2); the median and the
  maximum over the points, per body and overall.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner._checks import check_count
from planner.collision.bodies import Body, SphereProxy
from planner.collision.pieces import TriangleSet, tessellate, winding_numbers
from planner.errors import InvalidInput

__all__ = ["prove_cover", "protrusion", "Protrusion", "distances", "FLOOR", "SLACK", "MAX_SIMPLICES"]

#: Longest edge [m] below which an uncovered simplex grows a sphere instead of being split.
FLOOR = 5e-4
#: Safety slack [m] of the proof: a vertex counts as inside when |v − c| ≤ r − SLACK.
SLACK = 1e-9
#: Most simplices alive during the proof of one body (the fit is refused beyond).
MAX_SIMPLICES = 5_000_000


def distances(A: np.ndarray, B: np.ndarray, dtype=np.float64) -> np.ndarray:
    """Return the distances (a, b) [m] between the rows of A (a, 3) and B (b, 3)."""
    A, B = A.astype(dtype), B.astype(dtype)
    d2 = A @ (-2.0 * B.T).astype(dtype)
    d2 += (A * A).sum(axis=1)[:, None]
    d2 += (B * B).sum(axis=1)[None]
    np.maximum(d2, 0.0, out=d2)
    return np.sqrt(d2, out=d2)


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
            d = distances(chunk.reshape(-1, 3), centers).reshape(chunk.shape[0], k, -1)  # (n, k, S)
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
