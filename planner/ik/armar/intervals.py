"""Feasible intervals of the redundancy θ1 of the ARMAR arm under all seven joint limits.

With the wrist w = p − l_h n fixed by the hand pose, write ψ = atan2(w_y, w_x),
ρ = √(w_x² + w_y²) and c = cos(θ1 − ψ). Everything that joints 1, 2 and 4 require is an
algebraic condition on c (ERRATA, "a better redundancy parameter"):

* **reach** — the elbow circle of radius l_u about S = l_s(c1, s1, 0) in the vertical
  plane of θ1 meets the sphere of radius l_f about w iff k² ≤ A² + B², with
  k = (K0 − 2 l_s ρ c) / (2 l_u), K0 = ρ² + l_s² + w_z² + l_u² − l_f², A = ρc − l_s,
  B = −w_z: a quadratic inequality in c,

      ρ²(l_s²/l_u² − 1) c² + l_s ρ (2 − K0/l_u²) c + K0²/(4 l_u²) − l_s² − w_z² ≤ 0;

* **θ4 ≤ θ4max** — ‖w − S‖² = ρ² − 2 l_s ρ c + l_s² + w_z² ≤ l_u² + l_f² + 2 l_u l_f cos θ4max,
  linear in c (θ4 ≥ 0 always holds: θ4 is an arccosine);
* **θ2 = ±90° events** — the upper arm is vertical, u = (0, 0, ∓1), iff k = ∓w_z:
  c = (K0 ± 2 l_u w_z) / (2 l_s ρ), linear in c; between two events θ2 stays on one side
  of its limits (its range is exactly a half-turn);
* **θ1's own limits**.

Each root c ∈ [−1, 1] gives two breakpoints θ1 = ψ ± acos c; a root within 1e-9 of ±1 also
gives ψ (ψ + π) itself, the double point where the condition can hold at one θ1 only. The
reach root at c = 1, the stretched arm (θ4 = 0, ‖w − S(ψ)‖ = l_u + l_f), is not scanned:
θ1 = ψ is then the only feasible value and the solutions form a θ3/θ5 family
(:func:`planner.ik.armar.closed_form.stretched_family`, used by ArmarIK before any scan).
At any other reach event the two branches meet (θ3 ∈ {0, π}; a fold,
:func:`planner.ik.armar.closed_form.is_fold`), where the grid point's solution is the member
of δ's rounding band within the limits (:func:`planner.ik.armar.closed_form.fold_member`):
with θ2 on its limit there, the computed δ alone put a joint ~1e-8 beyond its limit and the
feasible θ1 (sometimes a single point) was lost. θ3 + θ5 counts as a limit of its own
(:func:`planner.ik.armar.closed_form.pair_margin`, in the margins of θ3 and θ5).
The limits of θ3, θ5, θ6 and θ7 have no such closed form. So: the closed-form breakpoints
and a uniform grid of step ≤ π/``n_scan`` (at least 3 points between consecutive breakpoints) are evaluated
at once by :func:`planner.ik.armar.closed_form.solve_arrays`, for both branches σ = ±1; every
change of feasibility between neighbouring points is then refined until the bracket is
below 1e-13 rad: by regula falsi (Illinois) on the smallest signed limit margin of θ3,
θ5, θ6, θ7, which is continuous in θ1, or by bisection next to a closed-form event.
Interval ends at the closed-form events are the events' computed θ1 (the grid contains
them), moved outward past a θ2 or θ4 event by at most its rounding bound
(``_event_error``: |δc| / |sin(θ1 − ψ)|, large where the event's two θ1 nearly meet) as far
as the solution stays within the limits to half ``LIMIT_TOL``; the
others are exact to ~1e-13 rad, where θ3, θ5, θ6, θ7 are within their limits up to half
of ``LIMIT_TOL`` (the solution there is clipped by at most 5e-11 rad), θ3's and θ5's
widened by :func:`planner.ik.armar.closed_form.conditioned_tol` (near the stretched elbow,
where the closed form computes them to ~ε / sin²θ4 only).

Between two grid points (step ≈ 2.6 mrad by default) feasibility could change twice: a
narrow feasible window, or a narrow infeasible dip. These are searched for with the
margins of θ3, θ5, θ6, θ7 (signed distances to the ranges, continuous in θ1): around
grid extrema of a margin that could cross 0 within a cell, and in cells whose two ends
violate different joints (see ``_hidden_windows``). A cell whose ends differ in feasibility
is first cut into 8 where a joint within its limits at both ends could leave them inside
(``_split_mixed``): a window or dip there (with a joint on its limit and another crossing its
own at the same θ1, a window of ~1e-10 rad) then lies in a cell whose ends agree, which that
search covers. That search assumes the margins are
smooth on the scale of a cell; cells over which a margin changes by more than 0.05 rad
are subdivided first (``_subdivide``: near the stretched arm θ3 and θ5 turn by ~0.6 rad
per cell). It is a safeguard, not a proof: a window narrower than a cell with a sharper
margin profile can still be missed (see benchmarks/ik.md for the dense-scan check).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.ik.armar.closed_form import (
    LIMIT_TOL,
    StretchedFamily,
    branch_scalar,
    scanned_margin,
    solve_arrays,
)
from planner.ik.interval_sets import merge_intervals

__all__ = ["Scan", "scan_theta1", "closed_form_breakpoints"]

N_SCAN = 1200  # grid points over the full θ1 range (π rad for Table I)
_SMOOTH = 0.05  # rad: a cell over which a limit margin changes more than this is subdivided
_SUBDIV_MAX = 32  # sub-cells per cell and round
_SUBDIV_ROUNDS = 3
_MIXED_SPLIT = 8  # sub-cells per cell of mixed feasibility that may hide a window (_split_mixed)
_SECTIONS = 33
_CLOSED = [0, 1, 3]  # θ1, θ2, θ4: the limits with closed-form events
# a root c within this of ±1 also puts ψ (ψ + π) on the grid: there the event's two θ1 meet,
# a double root where the condition may hold at that single point (θ2 = −90° with θ3 = 90°:
# the upper arm vertical and the wrist in the plane of θ1), which c = 1 + ε in floating point
# would otherwise drop, and with it every point of the piece around it
_DOUBLE_ROOT = 1e-9
_DOUBLE_PROBES = 6  # θ1 = ψ ± E / 8^k, k < 6, join the breakpoints at a double root (E: _event_error)
_BRACKET_TOL = 1e-13
# rad a refined interval end may lie outside the θ3, θ5, θ6, θ7 limits: half LIMIT_TOL, so
# the ends agree with the grid's feasibility (within LIMIT_TOL) and their solution is clipped
# by at most 5e-11 rad. Not a slack inside the limits: where a joint touches its limit
# tangentially (margin ≈ c δ²) while another crosses its own, a slack ε would cut √(ε / c)
# off the interval (1.4e-7 rad for ε = 1e-13), and where it touches from outside the exact
# feasible set is one point, within a tolerance-feasible interval of ~√(LIMIT_TOL / c)
_END_SLACK = -0.5 * LIMIT_TOL
_MAX_ITER = 200  # regula falsi / bisection steps per interval end (≈ 10–45 are used)
_MAX_ROUNDS = 16  # 33¹⁶ ≫ π / 1e-13: never reached unless the bracket stops shrinking


@dataclass(frozen=True)
class Scan:
    """Grid evaluation of both branches and the refined feasible intervals.

    theta : (M,) sorted θ1 grid (closed-form breakpoints included); q : (M, 2, 7);
    ok : (M, 2) feasible within all limits; branch_intervals : two lists (σ = +1, −1)
    of (lo, hi) in rad. For a stretched-arm pose (θ4 = 0, see
    :func:`planner.ik.armar.closed_form.stretched_family`) ``family`` holds its solutions: the
    single θ1 = ψ, an interval [ψ, ψ] of both branches (they coincide), and θ3 + θ5 fixed.
    """

    theta: np.ndarray
    q: np.ndarray
    ok: np.ndarray
    branch_intervals: tuple[list[tuple[float, float]], list[tuple[float, float]]]
    family: StretchedFamily | None = None

    def intervals(self) -> list[tuple[float, float]]:
        """θ1 intervals where at least one branch is feasible (union of both)."""
        return merge_intervals(self.branch_intervals[0] + self.branch_intervals[1])


def closed_form_breakpoints(lengths, lower, upper, w) -> np.ndarray:
    """Return the θ1 values of the reach, θ4 and θ2 events.

    θ1 values (sorted, within θ1's limits, the limits included) of the reach, θ4 and θ2 events
    (ψ ± acos c for every root c ∈ [−1, 1], and ψ or ψ + π for a root within 1e-9 of ±1,
    with the θ1 at E / 8^k on either side, E its rounding bound (:func:`_event_error`), k < 6).
    """
    ls, lu, lf = lengths
    wx, wy, wz = (float(v) for v in w)
    rho = math.sqrt(wx * wx + wy * wy)
    lo1, hi1 = float(lower[0]), float(upper[0])
    cs = []
    if rho > 1e-12:
        k0 = rho * rho + ls * ls + wz * wz + lu * lu - lf * lf
        a2 = rho * rho * (ls * ls / (lu * lu) - 1.0)
        a1 = ls * rho * (2.0 - k0 / (lu * lu))
        a0 = k0 * k0 / (4.0 * lu * lu) - ls * ls - wz * wz
        cs.extend(_quadratic_roots(a2, a1, a0))
        d2max = lu * lu + lf * lf + 2.0 * lu * lf * math.cos(float(upper[3]))
        cs.append((rho * rho + ls * ls + wz * wz - d2max) / (2.0 * ls * rho))
        cs.append((k0 + 2.0 * lu * wz) / (2.0 * ls * rho))
        cs.append((k0 - 2.0 * lu * wz) / (2.0 * ls * rho))
    psi = math.atan2(wy, wx)
    pts = [lo1, hi1]
    for c in cs:
        if abs(abs(c) - 1.0) <= _DOUBLE_ROOT:  # the event's two θ1 meet at ψ (c = 1) or ψ + π
            th = ((psi if c > 0 else psi + math.pi) + math.pi) % (2.0 * math.pi) - math.pi
            if lo1 < th < hi1:
                pts.append(th)
                # and θ1 within its rounding E of it, at E / 8^k: the condition may hold on a
                # window of up to E there, where a steep θ3 or θ5 limit can cut ψ itself off
                e = _event_error(lengths, (wx, wy, wz), th)
                for k in range(_DOUBLE_PROBES):
                    for x in (th - e / 8.0**k, th + e / 8.0**k):
                        if lo1 < x < hi1:
                            pts.append(x)
        if -1.0 <= c <= 1.0:
            a = math.acos(c)
            for th in (psi + a, psi - a):
                th = (th + math.pi) % (2.0 * math.pi) - math.pi
                if lo1 < th < hi1:
                    pts.append(th)
    return np.unique(np.array(pts))


def _closed_form_ok(lengths, lower, upper, w, th1: float) -> bool:
    """Reach, θ2 and θ4 limits hold at θ1 for at least one branch (θ1 inside its limits)."""
    ls, lu, lf = lengths
    wx, wy, wz = (float(v) for v in w)
    c1, s1 = math.cos(th1), math.sin(th1)
    vx, vy = wx - ls * c1, wy - ls * s1
    d2 = vx * vx + vy * vy + wz * wz
    c4 = (d2 - lu * lu - lf * lf) / (2.0 * lu * lf)
    a_, b_ = c1 * wx + s1 * wy - ls, -wz
    rr = math.sqrt(a_ * a_ + b_ * b_)
    k = (d2 + lu * lu - lf * lf) / (2.0 * lu)
    if rr == 0.0 or abs(k) > rr or c4 > 1.0 or math.acos(max(c4, -1.0)) > upper[3] + LIMIT_TOL:
        return False
    gamma, delta = math.atan2(b_, a_), math.acos(k / rr)
    lo2, hi2 = float(lower[1]), float(upper[1])
    return any(lo2 + (t - lo2) % (2.0 * math.pi) <= hi2 for t in (gamma + delta, gamma - delta))


def _quadratic_roots(a2: float, a1: float, a0: float) -> list[float]:
    scale = max(abs(a2), abs(a1), abs(a0))
    if scale == 0.0:
        return []
    if abs(a2) <= 1e-14 * scale:
        return [] if abs(a1) <= 1e-14 * scale else [-a0 / a1]
    disc = a1 * a1 - 4.0 * a2 * a0
    if disc < 0.0:
        return []
    sq = math.sqrt(disc)
    # numerically stable pair
    t = -0.5 * (a1 + math.copysign(sq, a1))
    roots = [t / a2]
    if t != 0.0:
        roots.append(a0 / t)
    return roots


def scan_theta1(lengths, lower, upper, w, R, *, n_scan: int = N_SCAN, window=None, known=None) -> Scan:
    """Evaluate both branches on the θ1 grid and refine every feasibility change.

    ``window`` = (lo, hi) restricts the scan to θ1 ∈ [lo, hi] ∩ θ1's range: the points of
    the same grid inside it, plus its two bounds, which then end the intervals that cross them.
    ``known`` (a θ1 [rad] with a solution within the limits, e.g. nearest's probe) joins the
    grid: near the stretched elbow, with several joints on their limits, the feasible set
    around it can be narrower (~1e-10 rad) than any grid or window search resolves.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    bps = closed_form_breakpoints(lengths, lower, upper, w)
    step = (upper[0] - lower[0]) / n_scan
    pieces = [bps[:1]]
    for a, b in zip(bps[:-1], bps[1:], strict=True):
        # between two closed-form events reach, θ2 and θ4 feasibility is constant: a piece
        # that fails them at its midpoint keeps only that midpoint and its ends on the grid
        m = 2
        if _closed_form_ok(lengths, lower, upper, w, 0.5 * (a + b)):
            m = max(3, int(math.ceil((b - a) / step)))
        pieces.append(np.linspace(a, b, m + 1)[1:])
    theta = np.concatenate(pieces)
    if window is not None:  # the same grid inside the window, and the window's ends
        lo_w, hi_w = max(float(window[0]), lower[0]), min(float(window[1]), upper[0])
        if hi_w - lo_w < 1e-9:
            mid = 0.5 * (lo_w + hi_w)
            lo_w, hi_w = max(mid - 1e-9, lower[0]), min(mid + 1e-9, upper[0])
        theta = np.concatenate([[lo_w], theta[(theta > lo_w) & (theta < hi_w)], [hi_w]])
    if known is not None and theta[0] < known < theta[-1] and known not in theta:
        theta = np.insert(theta, int(np.searchsorted(theta, known)), known)
    q, exists, inlim, margin = solve_arrays(lengths, lower, upper, w, R, theta, margins=True)
    theta, q, exists, inlim, margin = _subdivide(lengths, lower, upper, w, R, theta, q, exists, inlim, margin)
    theta, q, exists, inlim, margin = _split_mixed(
        lengths, lower, upper, w, R, theta, q, exists, inlim, margin
    )
    ok = exists & inlim.all(axis=-1)
    hidden = _hidden_windows(lengths, lower, upper, w, R, theta, exists & inlim[..., _CLOSED].all(-1), margin)
    if hidden.size:  # evaluated and merged into the grid (its own points as they are)
        theta, q, exists, inlim, margin = _with_points(
            lengths, lower, upper, w, R, (theta, q, exists, inlim, margin), hidden
        )
        ok = exists & inlim.all(axis=-1)
    branch = (
        _refine(lengths, lower, upper, w, R, theta, ok[:, 0], 0),
        _refine(lengths, lower, upper, w, R, theta, ok[:, 1], 1),
    )
    return Scan(theta=theta, q=q, ok=ok, branch_intervals=branch)


def _subdivide(lengths, lower, upper, w, R, theta, q, exists, inlim, margin):
    """Refine the grid where it is too coarse for the margins.

    A cell (both ends within the
    θ1, θ2, θ4 limits, either branch) over which a margin of θ3, θ5, θ6 or θ7 changes by
    Δ > ``_SMOOTH`` rad is cut into k = min(⌈Δ / _SMOOTH⌉, 32) equal sub-cells, for up to
    3 rounds. That happens near the stretched arm (θ4 → 0), where θ3 and θ5 turn fast with
    θ1: ~0.6 rad per 1-mrad cell, with infeasible dips narrower than a cell inside. Returns
    the grid and its evaluation (θ (M,), q, exists, inlim, margin) with the new points.
    """
    grid = (theta, q, exists, inlim, margin)
    for _ in range(_SUBDIV_ROUNDS):
        theta, q, exists, inlim, margin = grid
        base = exists & inlim[..., _CLOSED].all(axis=-1)
        both = base[:-1] & base[1:]
        with np.errstate(invalid="ignore"):
            change = np.where(both[..., None], np.abs(np.diff(margin, axis=0)), 0.0).max(axis=(1, 2))
        k = np.minimum(np.ceil(change / _SMOOTH), _SUBDIV_MAX).astype(int)
        if not np.any(k > 1):
            break
        grid = _cut_cells(lengths, lower, upper, w, R, grid, k)
    return grid


def _split_mixed(lengths, lower, upper, w, R, theta, q, exists, inlim, margin):
    """Cut the cells with one feasible end where another joint could dip to its limit inside.

    In a cell whose ends differ in feasibility the end refinement finds one change; two more
    (a feasible window inside the infeasible part, or an infeasible dip inside the feasible
    part) need a joint k that is within its limits at both ends to leave them inside:
    min(m_k at the ends) − 2 S_k ≤ 0 (m_k, S_k as in :func:`_hidden_windows`). Such a cell is
    cut into ``_MIXED_SPLIT`` equal sub-cells, for up to 3 rounds, so that the window or dip
    lies in a cell whose ends agree, which :func:`_hidden_windows` searches. (A joint on its
    limit at q while another crosses its own there with the opposite slope leaves a window of
    ~1e-10 rad around q's θ1 in such a cell: ``TANGENT`` in tests/test_ik_armar_fold.py.)
    Returns the grid and its evaluation (θ (M,), q, exists, inlim, margin) with the new points.
    """
    grid = (theta, q, exists, inlim, margin)
    for _ in range(_SUBDIV_ROUNDS):
        theta, q, exists, inlim, margin = grid
        m, S, both = _cell_bounds(exists & inlim[..., _CLOSED].all(axis=-1), margin)
        with np.errstate(invalid="ignore"):
            neg = m < 0
            feas = ~np.any(neg, axis=-1)
            inside = ~neg[:-1] & ~neg[1:]  # (M − 1, 2, 4): joint k within its limits at both ends
            dip = inside & (np.fmin(m[:-1], m[1:]) - 2.0 * S <= 0)
        flagged = (both & (feas[:-1] != feas[1:]) & np.any(dip, axis=-1)).any(axis=1)
        if not flagged.any():
            break
        grid = _cut_cells(lengths, lower, upper, w, R, grid, np.where(flagged, _MIXED_SPLIT, 1))
    return grid


def _cut_cells(lengths, lower, upper, w, R, grid, k):
    """Cut cell c of the grid (θ, q, exists, inlim, margin) into k[c] equal sub-cells; the new grid."""
    theta = grid[0]
    cells = np.flatnonzero(k > 1)
    new = np.concatenate([theta[c] + (theta[c + 1] - theta[c]) * (np.arange(1, k[c]) / k[c]) for c in cells])
    return _with_points(lengths, lower, upper, w, R, grid, new)


def _with_points(lengths, lower, upper, w, R, grid, new):
    """Return the grid (θ, q, exists, inlim, margin) with the θ1 values ``new`` evaluated and merged in."""
    parts = solve_arrays(lengths, lower, upper, w, R, new, margins=True)
    order = np.argsort(np.concatenate([grid[0], new]), kind="stable")
    return tuple(np.concatenate([old, add])[order] for old, add in zip(grid, (new, *parts), strict=True))


def _cell_bounds(base_ok, margin):
    """Return (m, S, both), the margins per grid cell.

    m (M, 2, 4) the margins plus LIMIT_TOL, NaN where θ1, θ2 or θ4 fail; S (M − 1, 2, 4) the
    largest change of each over its cell and the two neighbouring cells (a local Lipschitz
    estimate); both (M − 1, 2) the cell's two ends within θ1, θ2, θ4.
    """
    m = np.where(base_ok[..., None], margin + LIMIT_TOL, np.nan)
    d = np.abs(np.diff(m, axis=0))  # change over each cell
    dpad = np.concatenate([d[:1], d, d[-1:]], axis=0)
    with np.errstate(invalid="ignore"):
        S = np.fmax(np.fmax(dpad[:-2], dpad[1:-1]), dpad[2:])
    return m, S, base_ok[:-1] & base_ok[1:]


def _hidden_windows(lengths, lower, upper, w, R, theta, base_ok, margin) -> np.ndarray:
    """θ1 values where feasibility differs from both ends of their grid cell.

    ``margin`` (M, 2, 4) holds the signed distances of θ3, θ5, θ6, θ7 to their ranges
    (continuous in θ1); m_j below is that plus LIMIT_TOL (≥ 0: within the limits' tolerance).
    With S_j the largest change of margin j over the cell and its two neighbours (a local
    Lipschitz estimate), a cell is searched when

    * both ends are infeasible and every joint violated at an end could rise to 0 inside
      it, max(m_j at the ends) + 2 S_j ≥ 0 — a hidden feasible window; or
    * both ends are feasible and some joint could fall to 0 inside it,
      min(m_j at the ends) − 2 S_j ≤ 0 — a hidden infeasible dip.

    The search (:func:`_section_search`) maximizes the smallest margin (windows) or its
    negative (dips) by vectorized 33-point sections; returns the θ1 values found.
    """
    # both branches at once: arrays (M, 2, 4) of the margins, (M − 1, 2, 4) per cell
    # the margins plus LIMIT_TOL: ≥ 0 exactly where a joint counts as within its limits (as the
    # grid's feasibility; a joint on its limit computed −1e-15 outside is not a violation)
    m, S, both = _cell_bounds(base_ok, margin)
    with np.errstate(invalid="ignore"):
        lo_end, hi_end = np.fmin(m[:-1], m[1:]), np.fmax(m[:-1], m[1:])
        neg = m < 0
        feas = ~np.any(neg, axis=-1)
        viol_any = neg[:-1] | neg[1:]
        window = both & ~feas[:-1] & ~feas[1:] & np.all(~viol_any | (hi_end + 2 * S >= 0), axis=-1)
        dip = both & feas[:-1] & feas[1:] & np.any(lo_end - 2 * S <= 0, axis=-1)
    # brackets (lo, hi, branch, sign) of every cell to search, ordered by branch, then windows
    # before dips, then θ1 (the order of the former per-branch loop)
    cw, sw = np.nonzero(window)
    cd, sd = np.nonzero(dip)
    if not (cw.size or cd.size):
        return np.empty(0)
    cells = np.concatenate([cw, cd])
    br = np.concatenate([sw, sd])
    sg = np.concatenate([np.ones(cw.size), -np.ones(cd.size)])
    order = np.lexsort((cells, -sg, br))
    cells, br, sg = cells[order], br[order], sg[order]
    return _section_search(lengths, lower, upper, w, R, theta[cells], theta[cells + 1], br, sg)


def _section_search(lengths, lower, upper, w, R, a, b, br, sign) -> np.ndarray:
    """Search brackets for points of the opposite feasibility.

    Maximize v = sign × (smallest margin) of branch br over brackets [a, b] (all arrays,
    one vectorized evaluation per round) until a point of the opposite feasibility appears
    (for a window: one with v ≥ ``_END_SLACK``, which the end refinement accepts), or the
    samples show v cannot reach that (their maximum plus twice its change to the
    neighbouring samples is below it, and for a window some joint's margin likewise);
    returns the points of opposite feasibility found.
    Each round zooms into the two sections around the maximum (the end section when the
    maximum is at a bracket end).
    """
    frac = np.linspace(0.0, 1.0, _SECTIONS)
    hits = []
    for _ in range(_MAX_ROUNDS):
        if not a.size:
            break
        rows = np.arange(len(a))
        pts = a[:, None] + (b - a)[:, None] * frac
        _, ex, il, mg = solve_arrays(lengths, lower, upper, w, R, pts, margins=True, branch=br[:, None])
        ex, il, mg = ex[rows, :, br], il[rows, :, br], mg[rows, :, br]  # the bracket's branch
        feas = ex & il.all(axis=-1)
        hit = feas == (sign > 0)[:, None]  # feasible points for windows, infeasible for dips
        hits.append(pts[hit])
        val = np.where(ex & il[..., _CLOSED].all(axis=-1), sign[:, None] * mg.min(axis=-1), -np.inf)
        j = np.argmax(val, axis=1)
        jl, jr = np.maximum(j - 1, 0), np.minimum(j + 1, _SECTIONS - 1)
        with np.errstate(invalid="ignore"):
            steps = np.abs(np.stack([val[rows, j] - val[rows, jl], val[rows, jr] - val[rows, j]]))
        change = np.max(np.where(np.isfinite(steps), steps, 0.0), axis=0)
        # keep zooming on an extremum that could still reach 0; one at a bracket end zooms into
        # the end section (the peak can sit within it: a window ending just past a grid point).
        # A window goes on until a point the end refinement accepts (margin ≥ _END_SLACK): a
        # window that is one point at exact limits (several joints on them) is otherwise found
        # only at a point within LIMIT_TOL, whose interval [t, t] can miss that point
        window = sign > 0
        done = np.where(window, val[rows, j] >= _END_SLACK, hit.any(axis=1))
        target = np.where(window, _END_SLACK, 0.0)
        reach = val[rows, j] + 2.0 * change >= target
        # for a window also joint by joint: the smallest margin has a kink where two joints
        # cross (one steep near the stretched elbow), which its own change does not bound; a
        # window may be there when every margin could reach the target over the two sections
        # (n, 3, 4): the margins where the branch exists (also where θ1, θ2 or θ4 fail: the
        # closed-form events are grid points, a cell's inside can hold them)
        m3 = np.where(ex[..., None], mg, np.nan)[rows[:, None], np.stack([jl, j, jr], axis=1)]
        with np.errstate(invalid="ignore"):
            rise = np.abs(np.diff(m3, axis=1)).max(axis=1)
            joints = np.all(m3.max(axis=1) + 2.0 * rise >= target[:, None], axis=-1)
        reach |= window & joints
        live = ~done & reach & (b - a > _BRACKET_TOL)
        a, b, br, sign = pts[rows, jl][live], pts[rows, jr][live], br[live], sign[live]
    return np.concatenate(hits) if hits else np.empty(0)


def _refine(lengths, lower, upper, w, R, theta, ok, s) -> list[tuple[float, float]]:
    """Intervals of one branch: runs of feasible grid points, ends refined by multi-section."""
    if not ok.any():
        return []
    okp = np.concatenate([[False], ok, [False]])
    starts = np.flatnonzero(okp[1:-1] & ~okp[:-2])  # first feasible point of each run
    ends = np.flatnonzero(okp[1:-1] & ~okp[2:])  # last feasible point of each run
    lo = theta[starts].copy()
    hi = theta[ends].copy()
    # brackets (good, bad): the lower end of a run moves left, the upper end right
    left = starts > 0
    right = ends < len(theta) - 1
    good = np.concatenate([theta[starts[left]], theta[ends[right]]])
    bad = np.concatenate([theta[starts[left] - 1], theta[ends[right] + 1]])
    if good.size:
        good = _refine_ends(lengths, lower, upper, w, R, good, bad, s)
        n_left = int(left.sum())
        lo[left] = good[:n_left]
        hi[right] = good[n_left:]
    return [(float(a), float(b)) for a, b in zip(lo, hi, strict=True)]


def _refine_ends(lengths, lower, upper, w, R, good, bad, s) -> np.ndarray:
    """Move each bracket (good feasible, bad infeasible) to the feasibility change, < 1e-13 rad.

    Inside a closed-form sub-interval only θ3, θ5, θ6, θ7 can change feasibility there:
    the change is the root of f(θ1) = margin − ``_END_SLACK``, found by the Illinois variant of
    regula falsi (superlinear, bracketing). Where the closed-form conditions fail at the
    bad end (a breakpoint), plain bisection of the feasibility is used.

    An end at a reach, θ2 or θ4 event (the closed-form conditions failing on the whole piece
    beyond it) is the event's computed θ1, which is exact only to its rounding E
    (:func:`_event_error`: 3e-11 rad with θ2 on 90° and θ4 = 1e-4, where the seed on that
    limit can lie outside it; at a reach end next to the fold with θ4 = 1e-4 the branch went
    on 1e-10 … 1e-9 past it). It is moved outward by at most E, as far as the solution
    there stays within the limits to half LIMIT_TOL, as every other end (θ2's and θ4's
    margins then join f; :func:`_past_event`).
    """
    Rl = R.tolist()
    wl = [float(v) for v in w]
    lo_l, hi_l = list(map(float, lower)), list(map(float, upper))
    tol = LIMIT_TOL

    def evaluate(th):
        """(exists, closed, f) at θ1: the branch exists, θ1, θ2, θ4 within LIMIT_TOL; f as above."""
        q = branch_scalar(lengths, lo_l, wl, Rl, th, s, upper=hi_l)
        if q is None:
            return False, False, -1.0
        closed = lo_l[0] - tol <= th <= hi_l[0] + tol and q[1] <= hi_l[1] + tol and q[3] <= hi_l[3] + tol
        return True, closed, scanned_margin(q, lo_l, hi_l) - _END_SLACK

    def past(th):
        """(ok, f) past a θ2 or θ4 event: f with θ2's and θ4's margins (−inf: no branch), ok: f ≥ 0."""
        q = branch_scalar(lengths, lo_l, wl, Rl, th, s, upper=hi_l)
        if q is None or not lo_l[0] - tol <= th <= hi_l[0] + tol:
            return False, -math.inf
        m = min(scanned_margin(q, lo_l, hi_l), _arc_margin(q[1], lo_l[1], hi_l[1]), hi_l[3] - q[3])
        return m >= _END_SLACK, m - _END_SLACK

    out = np.empty(len(good))
    for k, (a, b) in enumerate(zip(good.tolist(), bad.tolist(), strict=True)):
        _, _, fa = evaluate(a)
        ex_b, base_b, fb = evaluate(b)
        if not base_b:
            # reach, θ2 and θ4 are constant between the closed-form events, which are grid
            # points: if they fail at the midpoint they fail on all of (a, b), and a is the
            # event (exact to its rounding, past which the end may move)
            _, base_m, _ = evaluate(0.5 * (a + b))
            if not base_m:  # a reach end too: its computed θ1 is as inexact (1e-9 next to a fold)
                out[k] = _past_event(past, a, b, _event_error(lengths, wl, a))
                continue
            # else b is the event itself: the end is most often right at it
            c = b + (a - b) * 1e-11 / abs(b - a)
            _, base_c, fc = evaluate(c)
            if base_c and fc >= 0.0:
                a, fa = c, fc
        side = 0
        for _ in range(_MAX_ITER):
            if abs(b - a) <= _BRACKET_TOL:
                break
            if base_b and fa > fb:
                c = b - fb * (b - a) / (fb - fa)  # regula falsi
                c = min(max(c, min(a, b) + 0.01 * abs(b - a)), max(a, b) - 0.01 * abs(b - a))
            else:
                c = 0.5 * (a + b)
            _, base_c, fc = evaluate(c)
            if base_c and fc >= 0.0:
                a, fa = c, fc
                if side == 1:
                    fb *= 0.5  # Illinois: halve the stale end
                side = 1
            else:
                b, fb, base_b = c, (fc if base_c else fb), base_c
                if side == -1:
                    fa *= 0.5
                side = -1
        out[k] = a
    return out


_EVENT_ULPS = 64.0  # the rounding of a θ2 / θ4 event's c: this many ulps of its terms' magnitude
_PROBE_FIRST = 1e-13  # rad past an event: the first probe of _past_event, then ×8 each


def _event_error(lengths, w, th: float) -> float:
    """Return E [rad], the rounding bound of a θ2 or θ4 event's computed θ1 = ``th``.

    The event is θ1 = ψ ± acos c with c = N / (2 l_s ρ) a ratio of sums of squares:
    N = ρ² + l_s² + w_z² + l_u² − l_f² ± 2 l_u w_z for θ2 (ρ² + l_s² + w_z² − d²max for θ4).
    Each of its ~12 operations, and the wrist w = p − l_h n itself, is exact to an ulp of
    the largest term, so |δc| ≤ 64 ε (ρ² + l_s² + w_z² + l_u² + l_f² + 2 l_u |w_z|) / (2 l_s ρ)
    (a generous γ_n bound), and θ1 moves by |δc| / |sin(θ1 − ψ)|, and never by more than
    √(2 |δc|) (|acos(c + δc) − acos c| ≤ √(2 |δc|) for every c). Within ``_DOUBLE_ROOT``
    of c = ±1 (a double root, where the event's two θ1 meet at ψ, put on the grid) E is
    that √(2 |δc|): the condition can hold on up to that much around ψ, not at ψ only.
    """
    ls, lu, lf = lengths
    wx, wy, wz = w
    rho = math.sqrt(wx * wx + wy * wy)
    if rho <= 1e-12:
        return 0.0
    sin = abs(math.sin(th - math.atan2(wy, wx)))
    terms = rho * rho + ls * ls + wz * wz + lu * lu + lf * lf + 2.0 * lu * abs(wz)
    dc = _EVENT_ULPS * math.ulp(1.0) * terms / (2.0 * ls * rho)
    root = math.sqrt(2.0 * dc)
    if sin * sin <= 2.0 * _DOUBLE_ROOT:
        return root
    return min(dc / sin, root)


def _past_event(past, a: float, b: float, E: float) -> float:
    """Return the end at the event a moved toward b by at most E, as far as ``past`` stays ok.

    Probes at min(1e-13 · 8^i, E) rad from a (never beyond the middle of (a, b)), then
    regula falsi (Illinois; bisection where the branch is missing, f = −inf) on past's f between the
    farthest probe that is ok and the first that is not, to 1e-13 rad.
    """
    lim = min(E, 0.5 * abs(b - a))
    if not lim > 0.0:
        return a
    x0, d, h = a, math.copysign(1.0, b - a), min(_PROBE_FIRST, lim)
    f_a = None  # f at a, once a is a probe that is ok
    while True:
        ok, f = past(x0 + d * h)
        if not ok:
            b, f_b = x0 + d * h, f
            break
        a, f_a = x0 + d * h, f
        if h >= lim:
            return a
        h = min(8.0 * h, lim)
    side = 0
    for _ in range(_MAX_ITER):
        if abs(b - a) <= _BRACKET_TOL:
            break
        if f_a is not None and math.isfinite(f_b) and f_a > f_b:
            c = b - f_b * (b - a) / (f_b - f_a)
            c = min(max(c, min(a, b) + 0.01 * abs(b - a)), max(a, b) - 0.01 * abs(b - a))
        else:
            c = 0.5 * (a + b)
        ok, fc = past(c)
        if ok:
            a, f_a = c, fc
            if side == 1:
                f_b *= 0.5
            side = 1
        else:
            b, f_b = c, fc
            if side == -1 and f_a is not None:
                f_a *= 0.5
            side = -1
    return a


def _arc_margin(x: float, lo: float, hi: float) -> float:
    """Signed circular distance (rad) of the angle x to the arc [lo, hi]: > 0 inside, < 0 outside."""
    x = lo + (x - lo) % (2.0 * math.pi)
    return min(x - lo, hi - x) if x <= hi else -min(x - hi, lo + 2.0 * math.pi - x)
