"""Feasible q7 intervals of the Panda under all seven joint limits, per branch.

For pose T and branch b (:mod:`planner.ik.panda.closed_form`), q7 is feasible when

    M_b(q7) = min( m_reach + ε_r,  m_ψ + ε_r,  min_{j≤6} δ_j(q_j) + ε_q ) ≥ 0

and lower_7 ≤ q7 ≤ upper_7 (ε_r = REACH_TOL for rounding at the reach events, ε_q =
LIMIT_TOL; δ_j the signed distance of q_j to its range, :func:`.closed_form.joint_margins`). The
terms are taken in the order reach, q4, ψ, q2, q6, q5, q1, q3, and M_b is
the smallest of them up to the first one below −``SKIP`` (rad): an upper bound of the
smallest of all, with the same sign, that lets the compiled search stop at the first
clearly violated term (mostly the other elbow's q4). The joints whose angle can turn fast
near a singularity (q1, q3, q5) have ranges over 2π − 2·SKIP, so their margins (the
distance around the circle to the nearer limit, ≥ −(2π − range)/2) are never below −SKIP
and never stop the evaluation. The method:

* **grid** — q7's range (or a window of it) at a step h ≤ range/``N_GRID``, plus the
  closed-form **reach events**: |W(q7)|² = K0 + A cos q7 + B sin q7 (a sinusoid) equals
  K ± 2 R4 (the elbow triangle closes: q4 = φ4 or φ4 + π) or the |W|² at which q4 sits on
  one of its limits, i.e. A cos q7 + B sin q7 = ρ − K0, q7 = atan2(B, A) ± acos((ρ − K0)/√(A² + B²));
  and the sinusoid's extremes atan2(B, A) (+π), where a tangency leaves an isolated
  feasible point (the stretched elbow with W at its farthest): that point is on the grid;
  and around each event where the elbow triangle closes (x = ±1), at which the angles move
  as √|q7 − event| (acos near ±1), the points event ± h·(k/8)², k = 1…7 (uniform in √);
* **shoulder events** — where the shoulder nears its singularity (z3 → z1, q2 → 0) the
  angles q1, q3 turn by π over a q7 window of width ε/k (ε = sin q2 at the closest
  approach, k = |dr/dq7| for r = (r13, r23), the horizontal part of z3; the subdivision
  has refined the cells where q1 turns fast): from every minimum of |q2| below
  ``_NEAR_POLE`` on the subdivided grid along a curve (e, ψ), Gauss–Newton on r finds the
  closest approach q7*, and the points q7* and q7* + (ε/k) tan(jπ/16), j = ±1…±7 (uniform
  in the direction of r, i.e. in q1) join the grid; at ε < CONTINUUM the branch at q7* is
  on the shoulder's continuum (:func:`.closed_form.centre_split`), an isolated point of
  the feasible set when the splits the neighbours take are out of limits;
* **elbow events** — for an arm whose q4 can reach the elbow's continuum (joint 5's axis
  through the shoulder, ``PandaParams.elbow_singular``: pybullet's q4 upper limit 0), the
  same along each elbow for g = (w4x |h|, w4y Ŵ·z6) (:func:`.closed_form.elbow_g`, zero on
  the continuum, where the arm plane ψ is free and turns by π across the window);
* **ψ events** — where the arm plane's cos ψ reaches ±1 (the two ψ branches meet; the angles
  move as √|q7 − event| next to it, as at an elbow event), found as a change of sign of
  m_ψ = 1 − |cos ψ| between neighbouring points of the subdivided grid and refined by
  bisection to 1e-13 rad: the event and the points event ± w·(k/8)², k = 1…7, within its
  cell (w the cell's width) join the grid (a window between two limits can sit within
  1e-4 rad of it, where the joints turn at tens of rad per rad);
* **subdivision** — a cell over which Δ > ``_SMOOTH`` rad is split into min(⌈Δ/_SMOOTH⌉,
  ``_SUBDIV``) equal cells, Δ the largest over the branches with M_b ≥ −SKIP at both its
  ends of their *bend* (how far a joint's turn over the cell departs from its rate on the
  neighbouring cells: a window can hide only where the joints do not move at a steady
  rate) and over the branches with M_b ≥ −SKIP at one end of the change of M_b;
  ``_ROUNDS`` rounds, each after the first on the cells within one cell of a new point;
  once the events' points have joined the grid, again (``_ROUNDS`` rounds) on the cells
  within one cell of a shoulder or elbow event's point: between the tan-spaced points the
  joints still turn by up to π/16 and more where ε/k is wider than the points' cell, and a
  window between two limits can sit there (q2, q3 1e-7 and 1e-6 inside their lower limits
  and q4 = −1e-5: one of 1.8e-7 rad, across which q3 and q5 turn by 0.08 rad, inside a
  cell of 2.7e-6 rad over which they turned by 0.84 rad and q2's margin rose and fell
  again, so that the chord rates put the window's span past it);
* **chosen rows** — on the elbow's continuum (:func:`chosen`: a q7 band of width
  ~2·ELBOW_CONTINUUM/|dg/dq7|, ~2e-9 rad, round the elbow event's q7*) the rows are the
  arm planes of the largest margin, chosen among near-ties at each point, not a function of
  q7: neighbouring points 1e-12 rad apart can differ by radians, so no cell is smooth
  enough for the subdivision, and splitting ran away (16⁴ points per cell, 5 s compiled,
  over 10 minutes in NumPy, at q4 = 0 on pybullet's limit). A chosen row therefore counts
  as live for the change of M_b (its cell is split when M_b jumps at its other end) but not
  for the bend nor for the joints' chord rates: a cell with a chosen end is not split by
  its bend and not searched by the rates; the band is resolved by the elbow event's
  tan-spaced points, the extremum search of M_b and the bisection of its ends;
* **hidden windows** — around every grid extremum of M_b that could cross 0 within its two
  cells (|M_b| ≤ 2 × its steeper slope × its wider cell; the first and last points, with
  one neighbour, within their one cell), a golden-section search for the extremum; and
  every cell whose ends are live with one feasibility where M_b could take the other
  sign at ``_RATE_SAFETY`` × the fastest chord rate of its joints over the cell and its
  neighbours (M_b's own chords miss a tent between two terms: one joint leaving its limit
  as another reaches one), searched likewise; a crossing found there splits the cells;
* **ends** — every change of feasibility between neighbouring points is refined by
  bisection on the sign of M_b to a bracket below 1e-13 rad; the feasible side is the end.

A zero-width interval (a, a) is an isolated feasible point.

**What is proved, and what is not.** The reach events are closed-form roots; a ψ event, an
interval end and a hidden window found are brackets of a change of sign of M_b refined by
bisection (to 1e-13 rad); every solution returned passes the answer check (forward
kinematics and limits). Not proved: that a cell whose two ends have the same feasibility,
and which the hidden-window test passes over, holds no window or gap. That test takes M_b's
slope over the cell as ``_RATE_SAFETY`` = 2 × the fastest chord rate |Δq_j| / h of its
joints over the cell and its live neighbours: a rate measured on the grid, not a bound of
dq_j/dq7. It fails where a joint turns faster inside a cell than twice its chords say, which
is next to the singular sets (a reach or ψ event, where the joints move as √|q7 − event|, a
shoulder or elbow event, where they turn by π over ε/k); there the event points (√- and
tan-spaced) are added so that the chords resolve the turn, and the subdivision splits cells
whose chords bend. The nearest search's pruning (:mod:`.native`: a cell's lower bound of D
takes each joint within 0.05 rad plus the cell's bend of its chord) rests on the same
smoothness. Cells with a chosen row (the elbow's continuum) are not searched by the joints'
rates at all: a scan with such a cell live at both ends says so (``Scan.approximate``;
``PandaIK.intervals`` returns its list as an ``ApproximateIntervals``). A miss is safe in
one direction only: an interval left out or a nearer solution not found, never a wrong one
(each answer is checked); the tests measure it against dense scans of q7 (4001 points per
branch) across the families. A proof would bound |dq_j/dq7| ≤ ‖J₇‖ / σ_min(J₁…₆) over the
cell (implicit function theorem at fixed pose), with σ_min over the cell bounded below from
its value at an end by Weyl's inequality and a Lipschitz constant of J in q; that bound
blows up at exactly the singular sets the events refine, and is not implemented.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np

from planner.ik.interval_sets import merge_intervals
from planner.ik.panda.closed_form import (
    CONTINUUM,
    ELBOW_CONTINUUM,
    LIMIT_TOL,
    N_BRANCHES,
    REACH_TOL,
    SKIP,
    branches,
    constants,
    elbow_g,
    joint_margins,
    plane_margin,
)
from planner.ik.panda.correction import corrected
from planner.ik.panda.structure import PandaParams

__all__ = [
    "Scan",
    "scan",
    "margin",
    "N_GRID",
    "SKIP",
    "reach_events",
    "chosen",
    "evaluations",
]

N_GRID = 120  # grid cells over q7's range (≈ 48 mrad for the Panda; subdivided where fast)
_CLUSTER = 8  # points event ± step·(k/8)², k = 1…7, around each elbow event
_ORDER = (3, 1, 5, 4, 0, 2)  # the joints after reach, in the order of M_b's terms (q4, q2, q6, q5, q1, q3)
_SMOOTH = 0.05
_SUBDIV = 16
_ROUNDS = 4
_END_TOL = 1e-13
_GOLDEN = 0.5 * (math.sqrt(5.0) - 1.0)
_GOLDEN_ITERS = 40
_NEAR_POLE = 0.3  # rad: a grid minimum of |q2| below this is searched for its closest approach to 0
_POLE_STEP = 1e-6  # rad: the central-difference step of dr/dq7 in that search
_POLE_ITERS = 8
_POLE_FAR = 0.05  # ε at the closest approach above which the grid resolves the turn of q1 itself
_POLE_MIN = 1e-13  # rad: ε/k below this puts every tan-spaced point on q7* itself
_NEAR_ELBOW = 0.1  # m: a grid minimum of |g| (closed_form.elbow_g) below this is searched likewise
_DISTINCT = 1e-14  # rad: of the grid and its events, a point this close to the one before is left out
_RATE_SAFETY = 2.0  # a cell's hidden-window test takes M_b's slope as this × its fastest joint's chord rate
_COUNT = threading.local()  # .points: the q7 values evaluate() has computed on this thread


@dataclass
class Scan:
    """The q7 grid of all eight branches and the refined feasible intervals.

    ``theta`` (m,) sorted q7 values [rad] (grid, events, subdivisions and hidden-window
    points; not the refined interval ends), ``q`` (m, 8, 7), ``ok`` (m, 8) feasibility,
    ``branch_intervals`` eight lists of (lo, hi), ``evaluations`` the q7 values at which
    :func:`evaluate` computed the branches (the scan's work: grid, subdivisions, searches and
    bisections); ``approximate`` True when a cell with a branch live at both ends has a
    :func:`chosen` row at one (the elbow's continuum): its window search was passed over, so a
    gap or window inside it is not ruled out.
    """

    theta: np.ndarray
    q: np.ndarray
    ok: np.ndarray
    branch_intervals: list[list[tuple[float, float]]] = field(default_factory=list)
    evaluations: int = 0
    approximate: bool = False

    def intervals(self) -> list[tuple[float, float]]:
        """Union of the branches' intervals (q7 values with at least one solution)."""
        return merge_intervals([iv for ivs in self.branch_intervals for iv in ivs])


def margin(p: PandaParams, q: np.ndarray, m_reach: np.ndarray, m_psi: np.ndarray) -> np.ndarray:
    """Compute M_b of the module docstring for q (…, 8, 7) and its reach margins (…, 8).

    The terms are reach, q4, ψ, q2, q6, q5, q1, q3; M_b is the smallest up to the first
    below −SKIP.
    """
    jm = joint_margins(p, q) + LIMIT_TOL  # (…, 8, 6)
    parts = [m_reach + REACH_TOL, jm[..., 3], m_psi + REACH_TOL] + [jm[..., j] for j in _ORDER[1:]]
    terms = np.stack(parts, axis=-1)
    low = terms < -SKIP
    first = np.where(low.any(axis=-1), np.argmax(low, axis=-1), terms.shape[-1] - 1)
    running = np.minimum.accumulate(terms, axis=-1)
    M = np.take_along_axis(running, first[..., None], axis=-1)[..., 0]
    return np.where(np.isnan(M), -np.inf, M)


def evaluate(p: PandaParams, R7, P7, t) -> tuple[np.ndarray, np.ndarray]:
    """Return (q (n, 8, 7), M (n, 8)) at q7 = t (n,) by :func:`branches` and :func:`margin`.

    On a rounded arm the rows next to a limit are corrected onto it (:mod:`.correction`).
    Counted in :func:`evaluations`.
    """
    _COUNT.points = evaluations() + np.size(t)
    q, mr, mp = branches(p, R7, P7, t)
    M = margin(p, q, mr, mp)
    if p.chain is None:
        return q, M
    return corrected(p, R7, P7, q, M, lambda i, b, x: margin(p, x, mr[i, b], mp[i, b]))


def evaluations() -> int:
    """Return how many q7 values :func:`evaluate` has computed on this thread (a work counter)."""
    return int(getattr(_COUNT, "points", 0))


def chosen(p: PandaParams, R7, P7, t: np.ndarray) -> np.ndarray:
    """Return (m, 8) bool: the rows at q7 = t (m,) on the elbow's continuum.

    There (|g| < ELBOW_CONTINUUM, :func:`.closed_form.elbow_g`; only on an arm with
    ``p.elbow_singular``) :func:`.closed_form.branches` takes, per shoulder flip, the arm plane
    of the largest margin: a choice among ties, not a function of q7, that can turn the joints
    by radians between two points 1e-11 rad apart. Such rows bound nothing about their cells
    (module docstring, "chosen rows").
    """
    out = np.zeros((t.size, N_BRANCHES), dtype=bool)
    if p.elbow_singular:
        for ie in range(2):
            g = elbow_g(p, R7, P7, t, ie)[1]
            out[:, 4 * ie : 4 * ie + 4] = (np.hypot(g[:, 0], g[:, 1]) < ELBOW_CONTINUUM)[:, None]
    return out


def reach_events(p: PandaParams, R7: np.ndarray, P7: np.ndarray, *, elbow: bool = False) -> np.ndarray:
    """Return the q7 values [rad] of the closed-form reach events (module docstring), in (−π, π]·2.

    With ``elbow`` only those where the elbow triangle closes (x = ±1: q4 = φ4 or φ4 + π).
    """
    K, R4, phi4 = constants(p)
    x7, y7 = R7[:, 0], R7[:, 1]
    K0 = float(P7 @ P7) + p.a7**2
    A, B = -2.0 * p.a7 * float(P7 @ x7), 2.0 * p.a7 * float(P7 @ y7)
    amp = math.hypot(A, B)
    center = math.atan2(B, A)
    out = [] if elbow else [center, center + math.pi, center - math.pi]
    rhos = [K - 2.0 * R4, K + 2.0 * R4]
    if not elbow:
        rhos += [K + 2.0 * R4 * math.cos(p.lower[3] - phi4), K + 2.0 * R4 * math.cos(p.upper[3] - phi4)]
    if amp > 0.0:
        for rho in rhos:
            c = (rho - K0) / amp
            if -1.0 <= c <= 1.0:
                a = math.acos(c)
                out += [center + a, center - a]
    ev = np.array(out)
    return np.concatenate([ev, ev + 2 * math.pi, ev - 2 * math.pi]) if ev.size else ev


def _grid(p: PandaParams, R7, P7, a: float, b: float, n_grid: int) -> np.ndarray:
    step = (p.upper[6] - p.lower[6]) / n_grid
    k = max(int(math.ceil((b - a) / step)), 1)
    t = np.linspace(a, b, k + 1)
    ev = reach_events(p, R7, P7)
    # around an elbow event the angles move as √|q7 − event|: points spaced uniformly in √
    offsets = step * (np.arange(1, _CLUSTER) / _CLUSTER) ** 2
    near = (reach_events(p, R7, P7, elbow=True)[:, None] + np.concatenate([-offsets, offsets])).ravel()
    ev = np.concatenate([ev, near])
    ev = ev[(ev > a) & (ev < b)]
    # two points a rounding apart (a grid point at −4e-16 beside an event at 0) make nearest's
    # local-minimum test a rounding: the minimum in the cell beyond went unsearched
    u = np.unique(np.concatenate([t, ev]))
    return u[np.concatenate([[True], np.diff(u) > _DISTINCT])]


def _pole_rd(p: PandaParams, R7, P7, x: float, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Return r (2,) and dr/dq7 (2,) by central differences, of branch b (s = +1) at q7 = x.

    r = (r13, r23) = sin q2 (cos q1, sin q1), the horizontal part of z3.
    """
    t = np.array([x, x + _POLE_STEP, x - _POLE_STEP])
    q = branches(p, R7, P7, t)[0][:, b]
    r = np.sin(q[:, 1])[:, None] * np.stack([np.cos(q[:, 0]), np.sin(q[:, 0])], axis=1)
    return r[0], (r[1] - r[2]) / (2.0 * _POLE_STEP)


def _segment_gap(u: np.ndarray, v: np.ndarray) -> float:
    """Return the distance from 0 to the segment [u, v] of the plane."""
    d = v - u
    dd = float(d @ d)
    s = min(max(-float(u @ d) / dd, 0.0), 1.0) if dd > 0.0 else 0.0
    return math.hypot(*(u + s * d))


def shoulder_events(p: PandaParams, R7, P7, t: np.ndarray, q: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Return the q7 values the shoulder events add to the grid t (m,) (module docstring).

    ``q`` (m, 8, 7) and ``M`` (m, 8) are the grid's branches and margins; a curve (e, ψ) is
    followed where one of its two shoulder branches is live (M ≥ −SKIP).
    """
    out: list[float] = []
    m = t.size
    for c in range(4):
        b0, b1 = 2 * c, 2 * c + 1
        live = (M[:, b0] >= -SKIP) | (M[:, b1] >= -SKIP)
        row = np.where((M[:, b0] >= -SKIP)[:, None], q[:, b0], q[:, b1])
        a2 = np.where(live, np.abs(row[:, 1]), np.inf)
        r = np.sin(row[:, 1])[:, None] * np.stack(
            [np.cos(row[:, 0]), np.sin(row[:, 0])], axis=1
        )  # either flip
        for i in np.flatnonzero(a2 < _NEAR_POLE):
            if (i > 0 and a2[i - 1] < a2[i]) or (i + 1 < m and a2[i + 1] < a2[i]):
                continue
            # r's chords to the neighbours pass no nearer to 0 than 2 _POLE_FAR: no event here
            gap = min([a2[i]] + [_segment_gap(r[i], r[j]) for j in (i - 1, i + 1) if 0 <= j < m and live[j]])
            if not gap < 2.0 * _POLE_FAR:
                continue
            lo, hi = t[max(i - 1, 0)], t[min(i + 1, m - 1)]
            x, eps, k = _closest_approach(
                lambda x, b=b0: _pole_rd(p, R7, P7, x, b), float(t[i]), lo, hi, CONTINUUM
            )
            if eps >= _POLE_FAR or not k > 0.0:
                continue
            out += _tan_spaced(x, eps, k, lo, hi)
    return np.array(out)


def _closest_approach(f, x: float, lo: float, hi: float, tiny: float) -> tuple[float, float, float]:
    """Return (x*, ε, k): Gauss–Newton on the 2-vector f(x) = (v, dv/dx) for its closest approach to 0.

    From x within [lo, hi]; stops when |v| < ``tiny``; ε = |v(x*)|, k = |dv/dx(x*)|.
    """
    for _ in range(_POLE_ITERS):
        v, d = f(x)
        dd = float(d @ d)
        if math.hypot(*v) < tiny or not dd > 0.0:
            break
        x_new = min(max(x - float(v @ d) / dd, lo), hi)
        done = abs(x_new - x) <= 1e-15
        x = x_new
        if done:
            break
    v, d = f(x)
    return x, math.hypot(*v), math.hypot(*d)


def _tan_spaced(x: float, eps: float, k: float, lo: float, hi: float) -> list[float]:
    """Return x and x + (ε/k) tan(jπ/16), j = ±1…±7, within (lo, hi) (only x when ε/k < _POLE_MIN)."""
    out = [x]
    w = eps / k
    if w >= _POLE_MIN:
        for j in range(1, 8):
            for sg in (-1.0, 1.0):
                y = x + sg * w * math.tan(j * math.pi / 16.0)
                if lo < y < hi:
                    out.append(y)
    return out


def elbow_events(p: PandaParams, R7, P7, t: np.ndarray) -> np.ndarray:
    """Return the q7 values the elbow events add to the grid t (m,) (module docstring).

    Only for an arm whose q4 can reach the elbow's continuum (``p.elbow_singular``).
    """
    if not p.elbow_singular:
        return np.empty(0)
    out: list[float] = []
    m = t.size
    for ie in range(2):
        live, g = elbow_g(p, R7, P7, t, ie)
        a = np.where(live, np.hypot(g[:, 0], g[:, 1]), np.inf)

        def f(x, ie=ie):
            xs = np.array([x, x + _POLE_STEP, x - _POLE_STEP])
            gv = elbow_g(p, R7, P7, xs, ie)[1]
            return gv[0], (gv[1] - gv[2]) / (2.0 * _POLE_STEP)

        for i in np.flatnonzero(a < _NEAR_ELBOW):
            if (i > 0 and a[i - 1] < a[i]) or (i + 1 < m and a[i + 1] < a[i]):
                continue
            lo, hi = t[max(i - 1, 0)], t[min(i + 1, m - 1)]
            x, eps, k = _closest_approach(f, float(t[i]), lo, hi, ELBOW_CONTINUUM)
            if not elbow_g(p, R7, P7, np.array([x]), ie)[0][0] or eps >= _POLE_FAR or not k > 0.0:
                continue
            out += _tan_spaced(x, eps, k, lo, hi)
    return np.array(out)


def psi_events(p: PandaParams, R7, P7, t: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Return the q7 values the ψ events add to the grid t (m,) (module docstring).

    In every cell where m_ψ = 1 − |cos ψ| of an elbow changes sign (a branch of that elbow
    live, M ≥ −SKIP, at one of its ends; ``M`` (m, 8) the grid's margins) the event (the two
    arm planes meet) by bisection to a bracket below 1e-13 rad, its side where the plane
    exists, and the points event ± w (k/8)², k = 1…7, within the cell (w its width).
    """
    out: list[np.ndarray] = []
    if t.size < 2:
        return np.empty(0)

    def m_psi(x: np.ndarray, ie: int) -> np.ndarray:
        g = elbow_g(p, R7, P7, x, ie)[1]  # cos ψ = −g₂/g₁ (closed_form step 4)
        with np.errstate(divide="ignore", invalid="ignore"):
            return plane_margin(g[:, 1] / g[:, 0], g[:, 0])

    for ie in range(2):
        live = np.asarray((M[:, 4 * ie : 4 * ie + 4] >= -SKIP).any(axis=1), dtype=bool)
        f = m_psi(t, ie)
        fin = np.asarray(np.isfinite(f), dtype=bool)
        cells = np.flatnonzero((live[:-1] | live[1:]) & fin[:-1] & fin[1:] & ((f[:-1] >= 0) != (f[1:] >= 0)))
        if not cells.size:
            continue
        a, b, pos = t[cells].copy(), t[cells + 1].copy(), f[cells] >= 0
        for _ in range(200):
            if not np.any(np.abs(b - a) >= _END_TOL):
                break
            x = 0.5 * (a + b)
            same = (m_psi(x, ie) >= 0) == pos
            a, b = np.where(same, x, a), np.where(same, b, x)
        ev = np.where(pos, a, b)
        offsets = (np.arange(1, _CLUSTER) / _CLUSTER) ** 2
        for e, lo, hi in zip(ev, t[cells], t[cells + 1], strict=True):
            y = e + (hi - lo) * np.concatenate([-offsets, offsets])
            out.append(np.concatenate([[e], y[(y > lo) & (y < hi)]]))
    return np.concatenate(out) if out else np.empty(0)


def _bend(t: np.ndarray, q: np.ndarray, live: np.ndarray) -> np.ndarray:
    """Return the bend (m − 1, 8) of each branch's joints q1…q6 over each cell.

    The bend is how far the joints turn over each cell away from their rate on the
    neighbouring cells whose far point is live (M_b ≥ −SKIP), max_j |d_c − d_n h_c/h_n| [rad]
    (d the turns in (−π, π], h the cells' widths); without such a neighbour max_j |d_c|.
    """
    d = np.remainder(np.diff(q[..., :6], axis=0) + math.pi, 2.0 * math.pi) - math.pi  # (m−1, 8, 6)
    h = np.diff(t)
    m1 = d.shape[0]
    out = np.zeros((m1, N_BRANCHES))
    left = np.zeros((m1, N_BRANCHES), dtype=bool)
    right = np.zeros((m1, N_BRANCHES), dtype=bool)
    left[1:] = live[:-2]
    right[:-1] = live[2:]
    with np.errstate(divide="ignore", invalid="ignore"):
        if m1 > 1:
            dev_l = np.abs(d[1:] - d[:-1] * (h[1:] / h[:-1])[:, None, None]).max(axis=-1)
            dev_l = np.where((h[:-1] > 0)[:, None], dev_l, 0.0)
            dev_r = np.abs(d[:-1] - d[1:] * (h[:-1] / h[1:])[:, None, None]).max(axis=-1)
            dev_r = np.where((h[1:] > 0)[:, None], dev_r, 0.0)
            out[1:] = np.where(left[1:], dev_l, 0.0)
            out[:-1] = np.maximum(out[:-1], np.where(right[:-1], dev_r, 0.0))
    return np.where(left | right, out, np.abs(d).max(axis=-1))


def _subdivide(p, R7, P7, t, q, M, fresh=None):
    # fresh: the points whose neighbouring cells the first round examines (None: every cell);
    # after a round, the points it added
    for _ in range(_ROUNDS):
        live = M >= -SKIP
        smooth = live & ~chosen(p, R7, P7, t)  # a chosen row has no bend to measure
        both = smooth[:-1] & smooth[1:]
        one = (live[:-1] ^ live[1:]) & np.isfinite(M[:-1]) & np.isfinite(M[1:])
        with np.errstate(invalid="ignore"):
            change = np.abs(np.diff(M, axis=0))
        jump = np.where(both, _bend(t, q, smooth), np.where(one, change, 0.0)).max(axis=1)
        if fresh is not None:  # after the first round only cells within one cell of a new point change
            near = fresh[:-1] | fresh[1:]
            near[1:] |= fresh[:-2]
            near[:-1] |= fresh[2:]
            jump = np.where(near, jump, 0.0)
        pieces = np.minimum(np.ceil(jump / _SMOOTH), _SUBDIV).astype(int)
        cells = np.flatnonzero(pieces > 1)
        if not cells.size:
            break
        new = np.concatenate(
            [
                t[c] + (t[c + 1] - t[c]) * (np.arange(1, k) / k)
                for c, k in zip(cells, pieces[cells], strict=True)
            ]
        )
        qn, Mn = evaluate(p, R7, P7, new)
        order = np.argsort(np.concatenate([t, new]), kind="stable")
        t = np.concatenate([t, new])[order]
        q = np.concatenate([q, qn])[order]
        M = np.concatenate([M, Mn])[order]
        fresh = np.isin(t, new)
    return t, q, M


def _golden(p, R7, P7, a: np.ndarray, b: np.ndarray, br: np.ndarray, sign: float):
    """Run a golden-section search of sign·M_br on [a, b] (vectorized over searches).

    Returns the maximizer of sign·M and M there.
    """
    x1 = b - _GOLDEN * (b - a)
    x2 = a + _GOLDEN * (b - a)
    idx = np.arange(a.size)

    def f(x):
        return sign * evaluate(p, R7, P7, x)[1][idx, br]

    f1, f2 = f(x1), f(x2)
    for _ in range(_GOLDEN_ITERS):
        left = f1 >= f2  # the maximum is in [a, x2]: x2 becomes b, x1 becomes x2
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        x1, x2 = np.where(left, b - _GOLDEN * (b - a), x2), np.where(left, x1, a + _GOLDEN * (b - a))
        fn = f(np.where(left, x1, x2))
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
    best = np.where(f1 >= f2, x1, x2)
    return best, sign * np.maximum(f1, f2)


def _joint_rates(t: np.ndarray, q: np.ndarray, live: np.ndarray) -> np.ndarray:
    """Return each joint's fastest rate (m − 1, 8, 6) [rad/rad] over each cell and its live neighbours.

    |Δq_j| / h of q1…q6 of each branch over the cell and over the neighbouring cells whose far
    point is live (M_b ≥ −SKIP); read where both of the cell's points are live (0 elsewhere).
    """
    d = np.remainder(np.diff(q[..., :6], axis=0) + math.pi, 2.0 * math.pi) - math.pi  # (m−1, 8, 6)
    h = np.diff(t)
    both = (live[:-1] & live[1:] & (h > 0)[:, None])[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(both, np.abs(d) / h[:, None, None], 0.0)
    out = rate.copy()
    out[1:] = np.maximum(out[1:], np.where(live[:-2, :, None], rate[:-1], 0.0))
    out[:-1] = np.maximum(out[:-1], np.where(live[2:, :, None], rate[1:], 0.0))
    return out


def _window_spans(p: PandaParams, t, q, M, smooth) -> tuple[np.ndarray, ...]:
    """Return the cells (i, b) where M_b can take the other sign, and the spans (lo, hi) to search.

    For the cells whose ends are live and not chosen (``smooth`` (m, 8): M_b ≥ −SKIP and not
    :func:`chosen`) with one feasibility, each joint's margin δ_j moving at
    most L_j = ``_RATE_SAFETY`` × :func:`_joint_rates`: a window (M_b < 0 at both ends) needs
    every δ_j ≥ 0, so δ_j(t0) < 0 puts it after t0 + |δ_j(t0)|/L_j and δ_j(t1) < 0 before
    t1 − |δ_j(t1)|/L_j, and a reach or ψ term below 0 at both ends (their events are grid
    points: their signs hold over a cell) rules it out; a gap (M_b ≥ 0 at both) needs one
    δ_j below 0, δ_j(t0) + δ_j(t1) < L_j h (the whole cell is searched). Cells that fail the
    test with the fastest L_j alone, (M_0 + M_1 ± L h)/2 of the other sign, are left out first.
    """
    live = smooth
    h = np.diff(t)
    L = _RATE_SAFETY * _joint_rates(t, q, live)  # (m−1, 8, 6)
    jm = joint_margins(p, q) + LIMIT_TOL  # (m, 8, 6)
    d0, d1 = jm[:-1], jm[1:]
    M0, M1 = M[:-1], M[1:]
    window = M0 < 0
    with np.errstate(invalid="ignore", divide="ignore"):
        cand = live[:-1] & live[1:] & (window == (M1 < 0)) & (h > 0)[:, None]
        cand &= np.where(window, M0 + M1, -(M0 + M1)) + L.max(axis=-1) * h[:, None] >= 0.0
        start = np.where(d0 < 0, np.where(L > 0, t[:-1, None, None] - d0 / L, np.inf), -np.inf).max(axis=-1)
        stop = np.where(d1 < 0, np.where(L > 0, t[1:, None, None] + d1 / L, -np.inf), np.inf).min(axis=-1)
        lo = np.maximum(t[:-1, None], start)
        hi = np.minimum(t[1:, None], stop)
        sign_terms = (M0 < d0.min(axis=-1)) & (M1 < d1.min(axis=-1))
        ok_window = ~sign_terms & (lo <= hi)
        ok_gap = (d0 + d1 < L * h[:, None, None]).any(axis=-1)
    cand &= np.where(window, ok_window, ok_gap)
    i, b = np.nonzero(cand)
    lo = np.where(window, lo, t[:-1, None])[i, b]
    hi = np.where(window, hi, t[1:, None])[i, b]
    return i, b, lo, hi, np.where(window[i, b], 1.0, -1.0)


def _hidden(p, R7, P7, t, q, M):
    """Return q7 values inside cells where M_b may cross 0 twice.

    Each is the extremum found by a golden search, when it has the other sign than its
    neighbours. A grid point c is searched when it is an extremum (the first and last points
    mirrored: their window is their one cell) with |M_c| ≤ 2·reach,
    reach = (the steeper of its two slopes) × (the wider of its cells). And every cell whose
    ends are live with one feasibility where the joints' rates let M_b take the other sign,
    over the span :func:`_window_spans` leaves: M_b's own chords miss a window between two
    terms (a tent: one joint leaving its limit while another reaches one), the joints' do not.
    """
    m = t.size
    if m < 2:
        return np.empty(0)
    c = np.arange(m)
    il, ir = np.where(c > 0, c - 1, 1), np.where(c < m - 1, c + 1, m - 2)
    Ml, Mc, Mr = M[il], M, M[ir]
    hl, hr = np.abs(t - t[il]), np.abs(t[ir] - t)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.maximum(np.abs(Mc - Ml) / hl[:, None], np.abs(Mc - Mr) / hr[:, None])
        reach = slope * np.maximum(hl, hr)[:, None]
        fin = np.isfinite(Ml) & np.isfinite(Mc) & np.isfinite(Mr)
        near = fin & (np.abs(Mc) <= 2.0 * reach)
    peak = near & (Mc < 0) & (Mc >= Ml) & (Mc >= Mr)
    dip = near & (Mc >= 0) & (Mc <= Ml) & (Mc <= Mr)
    ta, tb = t[np.maximum(c - 1, 0)], t[np.minimum(c + 1, m - 1)]
    out = []
    for mask, sign in ((peak, 1.0), (dip, -1.0)):
        i, br = np.nonzero(mask)
        if not i.size:
            continue
        x, val = _golden(p, R7, P7, ta[i], tb[i], br, sign)
        flip = (val >= 0) if sign > 0 else (val < 0)
        out.append(x[flip])
    _, br, lo, hi, sg = _window_spans(p, t, q, M, (M >= -SKIP) & ~chosen(p, R7, P7, t))
    for sign in (1.0, -1.0):
        k = sg == sign
        if not k.any():
            continue
        x, val = _golden(p, R7, P7, lo[k], hi[k], br[k], sign)
        flip = (val >= 0) if sign > 0 else (val < 0)
        out.append(x[flip])
    return np.concatenate(out) if out else np.empty(0)


def _bisect(p, R7, P7, a: np.ndarray, b: np.ndarray, br: np.ndarray) -> np.ndarray:
    """Return the feasible end of brackets [a, b] (vectorized) for branch br.

    In each bracket a is feasible, b not (either order); bisection on the sign of M_br
    until |b − a| < 1e-13.
    """
    idx = np.arange(a.size)
    a, b = a.copy(), b.copy()
    for _ in range(64):
        if not np.any(np.abs(b - a) >= _END_TOL):
            break
        mid = 0.5 * (a + b)
        feas = evaluate(p, R7, P7, mid)[1][idx, br] >= 0
        a = np.where(feas, mid, a)
        b = np.where(feas, b, mid)
    return a


def scan(p: PandaParams, R7: np.ndarray, P7: np.ndarray, *, window=None, n_grid: int = N_GRID) -> Scan:
    """Scan q7 ∈ [lower_7, upper_7] (∩ ``window``) for pose (R7, P7): :class:`Scan`."""
    lo7, hi7 = float(p.lower[6]), float(p.upper[6])
    a, b = lo7, hi7
    if window is not None:
        a, b = max(a, float(window[0])), min(b, float(window[1]))
    if a > b:
        return Scan(np.empty(0), np.empty((0, N_BRANCHES, 7)), np.empty((0, N_BRANCHES), bool), [[]] * 8)
    start = evaluations()
    t = _grid(p, R7, P7, a, b, n_grid) if b > a else np.array([a])
    q, M = evaluate(p, R7, P7, t)
    t, q, M = _subdivide(p, R7, P7, t, q, M)
    cont = np.concatenate([shoulder_events(p, R7, P7, t, q, M), elbow_events(p, R7, P7, t)])
    pole = np.concatenate([cont, psi_events(p, R7, P7, t, M)])
    if pole.size:
        qe, Me = evaluate(p, R7, P7, pole)
        order = np.argsort(np.concatenate([t, pole]), kind="stable")
        t = np.concatenate([t, pole])[order]
        q = np.concatenate([q, qe])[order]
        M = np.concatenate([M, Me])[order]
    if cont.size:  # the cells round the continua's points, subdivided as the grid's were
        t, q, M = _subdivide(p, R7, P7, t, q, M, fresh=np.isin(t, cont))
    extra = _hidden(p, R7, P7, t, q, M)
    if extra.size:
        qe, Me = evaluate(p, R7, P7, extra)
        order = np.argsort(np.concatenate([t, extra]), kind="stable")
        t = np.concatenate([t, extra])[order]
        q = np.concatenate([q, qe])[order]
        M = np.concatenate([M, Me])[order]
    ok = M >= 0
    # refine every change of feasibility
    i, br = np.nonzero(ok[:-1] != ok[1:])
    if i.size:
        fa = ok[i, br]
        ta = np.where(fa, t[i], t[i + 1])
        tb = np.where(fa, t[i + 1], t[i])
        ends = _bisect(p, R7, P7, ta, tb, br)
    else:
        ends = np.empty(0)
    per: list[list[tuple[float, float]]] = [[] for _ in range(N_BRANCHES)]
    for k in range(N_BRANCHES):
        sel = br == k
        pts = np.concatenate([t[ok[:, k]], ends[sel]])
        if not pts.size:
            continue
        # a run of feasible points is cut by every infeasible grid point
        bad = t[~ok[:, k]]
        pts = np.sort(pts)
        cut = np.searchsorted(bad, pts)
        starts = np.flatnonzero(np.concatenate([[True], cut[1:] != cut[:-1]]))
        stops = np.concatenate([starts[1:], [pts.size]]) - 1
        per[k] = [(float(pts[s]), float(pts[e])) for s, e in zip(starts, stops, strict=True)]
    live = M >= -SKIP
    ch = chosen(p, R7, P7, t)
    passed = bool(np.any(live[:-1] & live[1:] & (ch[:-1] | ch[1:])))
    return Scan(t, q, ok, per, evaluations() - start, passed)
