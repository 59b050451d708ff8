"""A proved bound on an arm's reach: a ball about its shoulder holding every in-limit hand position.

In product-of-exponentials form (lines of the joint axes at q = 0, revolute joints),
p(q) = e^{ξ₁q₁} ⋯ e^{ξₙqₙ} p₀. The centre c is the shoulder: where axes 1 and 2 meet (the
midpoint of their common perpendicular), or, where they do not come within
:data:`DROP` of each other, the foot of that perpendicular on axis 1 (axis 1's own point for
parallel axes). A rotation about a line at distance δ from c moves every point's distance
from c by at most 2δ, and a rotation about a line at distance δ from a point moves it by at
most 2δ, so with the leading joints 1 … a (their lines within :data:`DROP` of c) and the
trailing joints b … n (p₀ within :data:`DROP` of their lines, taken from the end) set to 0:

    ‖p(q) − c‖ ≤ max over the middle joints q_a+1 … q_b−1 within their limits of
                 ‖p(0, …, 0, q_a+1, …, q_b−1, 0, …, 0) − c‖ + 2 Σ δ           [m]

(δ = 0 on an exact shoulder and wrist: the Panda, the iiwa 14, ARMAR). The maximum is
bounded by branch and bound over the middle joints' box (:func:`_branch_and_bound`): on a
cell of centre x and half-widths h, f = ‖p − c‖² is at most

    f(x) + Σᵢ |∂ᵢf(x)| hᵢ + ½ hᵀ M h,   Mᵢⱼ = 2 ρᵢ ρⱼ + 2 R ρ_max(i,j)

(Taylor with the Lagrange remainder: ∂ᵢp = uᵢ × (p − oᵢ), ‖∂ᵢ∂ⱼp‖ ≤ ‖p − o_max(i,j)‖ for
revolute joints, ρᵢ ≥ ‖p − oᵢ‖ and R ≥ ‖p − c‖ the sums of the link lengths after joint i
and after c), cells are split until the largest such bound is within :data:`GAP` of the
largest f seen at a centre, or the budget :data:`MAX_CELLS` is spent (the bound is then
looser, never smaller). Before the search, the triangle inequality along the joint origins,
‖o_a+1 − c‖ + Σ ‖t_j‖ + ‖t_tip‖ (t the placements' translations), is taken where a local
maximization (:func:`scipy.optimize.minimize` from the middle of the box) already reaches it
within the gap (a stretched arm whose links can align: the iiwa 14, ARMAR).

An arm with a prismatic joint has no bound here (None).

Used by :func:`planner.ik.solve_numeric` (after its searches fail, to prove a target out of
reach: its own first test is the looser ball of the sum of every link length from the first
joint) and by :func:`planner.trajopt.min_jerk` (a hand via point beyond it is Unreachable).
"""

from __future__ import annotations

import heapq
import weakref
from dataclasses import dataclass

import numpy as np

from planner.kinematics.chain import revolute_frames

__all__ = ["DROP", "GAP", "MAX_CELLS", "ReachBound", "reach_bound"]

#: [m] The farthest a line of a leading or trailing joint may pass from the shoulder (or the tip
#: point) for that joint to be set to 0 in the search, at a cost of twice that in the bound.
DROP = 1e-4

#: [m²] How close to the largest found ‖p − c‖² the branch and bound's upper bound comes before
#: it stops (1e-10 m² is 6e-11 m in distance at a reach of 0.8 m).
GAP = 1e-10

#: Most cells the branch and bound evaluates (each one forward kinematics and gradient).
MAX_CELLS = 200_000

#: The factor on every computed radius that covers the rounding of its sums and FK (~1e-16 relative).
_ROUNDING = 1.0 + 1e-12

_BATCH = 4096  # cells split and evaluated together (vectorized)


@dataclass(frozen=True)
class ReachBound:
    """A ball holding every in-limit hand position: ‖p(q) − centre‖ ≤ radius for every q in the limits.

    Attributes
    ----------
    centre : ndarray (3,)
        c [m], base frame (the shoulder, module docstring).
    radius : float
        The proved upper bound [m].
    reached : float
        The largest ‖p − c‖ [m] found at an in-limit configuration (≤ the true reach ≤ radius).
    joints : tuple of int
        The middle joints searched (0-based); the others set to 0.
    slack : float
        2 Σ δ [m] of the joints set to 0, included in ``radius``.
    method : str
        "triangle" (the links' lengths along the chain) or "branch-and-bound".
    cells : int
        Cells the branch and bound evaluated (0 for "triangle").
    """

    centre: np.ndarray
    radius: float
    reached: float
    joints: tuple[int, ...]
    slack: float
    method: str
    cells: int


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def reach_bound(arm) -> ReachBound | None:
    """Return the proved :class:`ReachBound` of ``arm`` (module docstring), or None (a prismatic joint).

    Computed once per arm (arms are immutable) and kept while the arm lives.
    """
    try:
        return _CACHE[arm]
    except (KeyError, TypeError):
        pass
    out = _compute(arm)
    try:
        _CACHE[arm] = out
    except TypeError:  # not weak-referenceable: not cached
        pass
    return out


def _chain(arm, Q: np.ndarray):
    """Forward kinematics of the batch Q (N, n): (tip (N, 3), joint origins (N, n, 3), axes (N, n, 3))."""
    origins, axes, R, o = revolute_frames(arm, Q)
    return o + R @ np.asarray(arm.tip_placement, dtype=float)[:3, 3], origins, axes


def _line_distance(point: np.ndarray, origin: np.ndarray, axis: np.ndarray) -> float:
    """Distance [m] of ``point`` from the line through ``origin`` along the unit ``axis``."""
    return float(np.linalg.norm(np.cross(axis, point - origin)))


def _shoulder(origins: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Return the centre c (3,): where axes 1 and 2 meet, else the foot on axis 1 of their perpendicular."""
    o1, u1 = origins[0], axes[0]
    if origins.shape[0] < 2:
        return o1.copy()
    o2, u2 = origins[1], axes[1]
    w = o1 - o2
    b = float(u1 @ u2)
    if 1.0 - b * b <= 1e-12:  # parallel
        return o1.copy()
    d, e = float(u1 @ w), float(u2 @ w)
    s = (b * e - d) / (1.0 - b * b)
    t = (e - b * d) / (1.0 - b * b)
    f1, f2 = o1 + s * u1, o2 + t * u2
    return 0.5 * (f1 + f2) if np.linalg.norm(f1 - f2) <= DROP else f1


def _compute(arm) -> ReachBound | None:
    if not all(joint.revolute for joint in arm.joints):
        return None
    n = arm.n
    tip0, origins, axes = (a[0] for a in _chain(arm, np.zeros((1, n))))
    c = _shoulder(origins, axes)
    slack, a = 0.0, 0
    while a < n and (delta := _line_distance(c, origins[a], axes[a])) <= DROP:
        slack, a = slack + 2.0 * delta, a + 1
    b = n
    while b > a and (delta := _line_distance(tip0, origins[b - 1], axes[b - 1])) <= DROP:
        slack, b = slack + 2.0 * delta, b - 1
    middle = tuple(range(a, b))
    lengths = [float(np.linalg.norm(joint.placement[:3, 3])) for joint in arm.joints]
    tip_length = float(np.linalg.norm(arm.tip_placement[:3, 3]))
    if not middle:
        r = float(np.linalg.norm(tip0 - c))
        return ReachBound(c, r * _ROUNDING + slack, r, middle, slack, "triangle", 0)
    triangle = float(np.linalg.norm(origins[a] - c)) + sum(lengths[a + 1 :]) + tip_length
    lo = np.asarray(arm.lower, dtype=float)[list(middle)]
    hi = np.asarray(arm.upper, dtype=float)[list(middle)]

    def value(X: np.ndarray):
        """Return f = ‖p − c‖² (N,) and its gradient (N, d) at the middle joints X (N, d)."""
        Q = np.zeros((X.shape[0], n))
        Q[:, list(middle)] = X
        p, o, u = _chain(arm, Q)
        r = p - c
        dp = np.cross(u[:, list(middle)], p[:, None, :] - o[:, list(middle)])
        return np.einsum("nk,nk->n", r, r), 2.0 * np.einsum("nk,njk->nj", r, dp)

    best_x = _local_maximum(value, lo, hi)
    best = float(value(best_x[None])[0][0])
    if triangle**2 - best <= GAP:
        r = float(np.sqrt(best))
        return ReachBound(c, triangle * _ROUNDING + slack, r, middle, slack, "triangle", 0)
    # ρ_i ≥ ‖p − o_i‖ (the links after joint i), R ≥ ‖p − c‖ (the triangle bound)
    rho = np.array([sum(lengths[j + 1 :]) + tip_length for j in middle])
    later = np.maximum.outer(np.arange(len(middle)), np.arange(len(middle)))
    M = 2.0 * np.outer(rho, rho) + 2.0 * triangle * rho[later]
    upper, best, cells = _branch_and_bound(value, lo, hi, M, best)
    radius = min(float(np.sqrt(upper)), triangle) * _ROUNDING
    return ReachBound(c, radius + slack, float(np.sqrt(best)), middle, slack, "branch-and-bound", cells)


def _local_maximum(value, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Return a local maximizer (d,) of f over the box: L-BFGS-B from its middle, 1/4 and 3/4 points."""
    from scipy.optimize import minimize

    best_x, best = 0.5 * (lo + hi), -np.inf
    starts = [0.5 * (lo + hi), lo + 0.25 * (hi - lo), lo + 0.75 * (hi - lo)]
    for x0 in starts:
        out = minimize(
            lambda x: tuple(-v[0] for v in value(x[None])),
            x0,
            jac=True,
            bounds=list(zip(lo, hi, strict=True)),
            method="L-BFGS-B",
            options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 500},
        )
        x = np.clip(out.x, lo, hi)
        f = float(value(x[None])[0][0])
        if f > best:
            best_x, best = x, f
    return best_x


def _branch_and_bound(value, lo: np.ndarray, hi: np.ndarray, M: np.ndarray, best: float):
    """Return (an upper bound of max f over the box, the largest f found, cells evaluated).

    Best-first: the cell of largest bound is split in two across its dimension of largest
    share Σ |∂ᵢf| hᵢ + hᵢ (M h)ᵢ of the bound; cells whose bound is below the largest f found
    are dropped. Stops when the largest bound is within :data:`GAP` of it, or after
    :data:`MAX_CELLS` cells (the largest bound left is returned).
    """

    def bounds(centres, halves):
        f, g = value(centres)
        ub = f + np.sum(np.abs(g) * halves, axis=1) + 0.5 * np.einsum("ni,ij,nj->n", halves, M, halves)
        share = np.abs(g) * halves + halves * (halves @ M.T)
        return f, ub, share

    centres, halves = (0.5 * (lo + hi))[None], (0.5 * (hi - lo))[None]
    f, ub, share = bounds(centres, halves)
    best = max(best, float(f.max()))
    heap = [(-float(ub[0]), 0)]
    store = {0: (centres[0], halves[0], share[0])}
    serial, cells = 1, 1
    while True:
        top = -heap[0][0]
        if top - best <= GAP or cells >= MAX_CELLS:
            return max(top, best), best, cells
        picked: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        while heap and len(picked) < _BATCH // 2 and -heap[0][0] > best + GAP:
            picked.append(store.pop(heapq.heappop(heap)[1]))
        if not picked:
            return max(-heap[0][0] if heap else best, best), best, cells
        kids_c, kids_h = [], []
        for x, h, s in picked:
            i = int(np.argmax(s))
            h2 = h.copy()
            h2[i] *= 0.5
            for sign in (-1.0, 1.0):
                x2 = x.copy()
                x2[i] += sign * h2[i]
                kids_c.append(x2)
                kids_h.append(h2)
        C, H = np.array(kids_c), np.array(kids_h)
        f, ub, share = bounds(C, H)
        cells += len(C)
        best = max(best, float(f.max()))
        for k in np.flatnonzero(ub > best):
            heapq.heappush(heap, (-float(ub[k]), serial))
            store[serial] = (C[k], H[k], share[k])
            serial += 1
        if not heap:
            return best, best, cells
