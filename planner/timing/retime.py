"""Time-optimal retiming of a joint path under velocity and acceleration limits (TOPP-RA).

The geometric path q(s) is the cubic spline through the waypoints (scipy's not-a-knot
``CubicSpline``, as ``toppra.SplineInterpolator``; s the cumulative chord length in joint
space), made to respect the joint position limits where given: a path that rests on a limit
(a VITE rollout that saturates) makes the spline overshoot it between the waypoints (by
5e-4 rad on HOAP-2's elbow behind the neck). Every piece whose exact range (the roots of
its derivative, :func:`planner.trajopt.transcription.cubic_range`) leaves the limits gets
Fritsch–Carlson-limited Hermite slopes at its ends (zero where the path rests or turns
there, at most three times its secant otherwise), which makes it monotone, so within its
in-limit waypoints; repeated until no piece leaves them (:func:`_limited_slopes`). The path
stays C¹ and passes through every waypoint; elsewhere it is the spline. TOPP-RA (Pham &
Pham 2018) finds the fastest rest-to-rest s(t) with, per joint j,

    |q̇_j| = |q'_j(s) ṡ| ≤ v_max,j,    |q̈_j| = |q'_j(s) s̈ + q''_j(s) ṡ²| ≤ a_max,j,

imposed at the gridpoints only, so the time-parametrized output overshoots between
them. :func:`retime` evaluates each solution exactly (constant path acceleration on each
grid segment, as toppra's ``ParametrizeConstAccel``) and refines the grid where it is off
(adaptive refinement, at most 6 solves, and 2 local re-solves; TOPP-RA's cost is linear in the
gridpoints):

* the first grid is max(120, 20 K) uniform segments (at most 1000; K waypoints: about 20
  per spline piece, where TOPP-RA's constant s̈ per segment loses time on a long piece:
  10 random FR3 walks of 10 waypoints on 121 points ended 1.3 % above toppra on 5,000, on
  200 0.8 %; 20 waypoints on 200 points refined to 2.9 solves and 1.5 %, on 400 2 solves and
  0.8 %), and every knot interval shorter than one of them is cut in 4: a dense path that
  nearly stops or reverses crowds its chord-length knots, and q'' peaks there over a
  stretch far shorter than a segment;
* per segment, the overshoot r_i = max(|q̇_j|/v_max,j, √(|q̈_j|/a_max,j)) is predicted at
  16 points and at the knots inside it (from both sides: a limited piece's q'' jumps
  there), and the change c_i of the constraint terms q'ṡ,
  q's̈, q''ṡ² across it, relative to the limits (where it is large the one constant s̈
  per segment loses time against the optimum: near a stop or a reversal, where q'(s) → 0,
  q''(s) is large and ṡ is bounded by √(a_max / |q''|));
* the grid is refined (segments with r_i > 1.0025 or c_i > 0.75 cut into pieces, their
  neighbours bisected) and TOPP-RA re-solves while some c_i > 0.75 or max r_i exceeds
  1.03 on the first grid, 1.005 on a refined one; dense reversals refine locally;
* where the chosen grid's timing still overshoots (max r_i > 1.004: the first grid's
  r_i ≤ 1.03, or segments the refinement cannot cut, closer than 10⁻⁶ of the path), TOPP-RA
  re-solves on it with the limits lowered at the gridpoints of those segments only, by
  what each overshoots (:func:`_repaired`, at most 2 re-solves): the time is stretched
  near them, not along the whole motion. Held out: one segment of 3·10⁻⁷ of a 1001-sample
  ``min_jerk`` path, where it rests and a joint reverses, overshot its acceleration by
  4.5 % and the uniform dilation below made all of the 3.2 s motion 2.3 % slower than
  toppra on a fine grid (now 0.3 %); 10 random waypoints, r ≈ 1.02 on the first grid,
  one re-solve makes them 1.4 % faster (median).

With ``j_max``, this timing is the first step of the jerk-limited retiming
(:mod:`planner.timing.jerk`).

The remainder is removed by a uniform time dilation t → k t, k = max r_i·(1 + 10⁻³)
(≈ 1.002 after the local re-solves):
ṡ → ṡ/k and s̈ → s̈/k² on every segment scale every q̇ by 1/k and every q̈ by 1/k²
exactly. The returned samples are verified and dilated again if needed, until both limits
hold to 0.5 %; their positions are verified within the position limits (to 10⁻¹², the
rounding of the polynomial evaluation). On the reversal q = sin(πs) through 151 samples (optimum 1.4 s: two
trapezoids) two solves give 1.410 s; one uniform dilation of a 1000-point solution gave
2.82 s (k = 2.04).
"""

from __future__ import annotations

import functools
import math
import time
from typing import Literal, NamedTuple

import numpy as np

from planner._checks import (
    MAX_DT,
    MAX_JERK,
    MAX_JOINTS,
    MAX_MAGNITUDE,
    MAX_PATH_POINTS,
    MIN_DT,
    as_bounds,
    as_matrix,
    as_rates,
    check_count,
    check_instance,
    check_positive,
    check_samples,
)
from planner._silence import silenced
from planner.errors import InfeasibleProblem, InvalidInput, NotConverged
from planner.results import RetimeInfo
from planner.robots.arm import Arm
from planner.trajectory import Trajectory
from planner.trajopt.transcription import cubic_range

__all__ = ["retime"]

_TOL = 0.005
_ROUNDS = 8
_GRID = 120
_PER_WAYPOINT = 20  # first-grid segments per waypoint, at least
_RESOLVE = 1.03
_REFINE_TOL = 0.005
_CHANGE = 0.75
_REFINE_ROUNDS = 5
_PER_KNOT = 4
_JUMP_GAP = 1e-3  # of the piece before a knot where q'' jumps: a second gridpoint there
_WAYPOINT_TOL = 1e-9  # rad: waypoints this close outside a limit are put onto it
_POSITION_TOL = 1e-12  # rad: the returned samples' tolerance on the position limits
_MIN_SPACING = 1e-6  # of the path length: the closest consecutive spline knots (_chord_knots)
_MIN_CHORD = 1e-8  # rad: the least chord length toppra solves in (_Chord)
_MIN_REFINED = 1e-6  # of the path length: a refinement puts no gridpoint closer to another
_LOCAL_TOL = 4e-3  # overshoot above which the limits are lowered locally (_repaired)
_LOCAL_SEGMENT = 1e-3  # and the overshoot of the segments where they are lowered
_LOCAL_MARGIN = 1e-3  # of the lowered limits, below what the overshoot asks for
_LOCAL_ROUNDS = 2  # re-solves with locally lowered limits
_BIG = 1e20  # a bound on ṡ² standing for none


def _waypoints(path) -> np.ndarray:
    """Check the path's waypoints (K, n) [rad].

    2 ≤ K ≤ MAX_PATH_POINTS (refused before any copy
    of a larger array), 1 ≤ n ≤ MAX_JOINTS, finite and within ±MAX_MAGNITUDE.
    """
    if isinstance(path, Trajectory):
        path = path.q
    try:
        Q = as_matrix(path, (-1, -1), "path (K, n) [rad]", bound=MAX_MAGNITUDE, cap=MAX_PATH_POINTS)
    except InvalidInput:
        row = _one_row(path)
        if row is None:
            raise
        raise InvalidInput(  # as_matrix would only ask for a shape "(N, M)"
            f"path: expected waypoints (K, n), one row of n joint values per waypoint (K ≥ 2), got "
            f"one row of shape {row}: stack the configurations, e.g. np.stack([q_start, q_goal])"
        ) from None
    check_count(Q.shape[0], "path (its waypoints K)", min=2, cap=MAX_PATH_POINTS)
    check_count(Q.shape[1], "path (its joints n)", min=1, cap=MAX_JOINTS)
    return Q


def _one_row(path) -> tuple[int, ...] | None:
    """Return the shape (n,) of ``path`` when it is one flat row (a configuration), else None."""
    try:
        shape = np.shape(path)
    except (ValueError, TypeError):  # ragged, or not array-like
        return None
    return shape if len(shape) == 1 else None


def _chord_knots(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the waypoints kept and their chord-length positions s ∈ [0, 1].

    The total length
    normalized to 1, consecutive ones at least _MIN_SPACING apart.

    A waypoint that follows the last kept one by less than _MIN_SPACING of the path length
    (a repeat, the rounding-level steps of a motion coming to rest) is dropped, the last
    waypoint kept in place of the one before it: spline knots that close make its q''
    the rounding error of the waypoints over the square of their spacing (ε / h², with
    h = 10⁻⁶ about 10⁻⁴ of the path length per unit s², far below its curvature), and
    TOPP-RA then finds no feasible timing, or one that the verification dilates many
    times over. Held out: 15 pairs of waypoints 10⁻⁷ rad apart (5·10⁻⁹ of the path) took
    181 s, the path without the repeats 23.6 s; q'' on the 3.4·10⁻⁹ piece between a pair
    was not linear (1394, 826, 1747 at its ends and middle). A dropped waypoint is within
    10⁻⁶ of the path length of the path. Raises InvalidInput for a path that does not move
    (length ≤ 10⁻¹² rad).
    """
    for _ in range(len(Q)):
        ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
        if not ss[-1] > 1e-12:
            raise InvalidInput("path does not move: every waypoint is the same configuration")
        ss /= ss[-1]
        if np.all(np.diff(ss) > _MIN_SPACING):
            return Q, ss
        keep = [0]
        while (j := int(np.searchsorted(ss, ss[keep[-1]] + _MIN_SPACING, side="right"))) < len(ss):
            keep.append(j)
        keep[-1] = len(ss) - 1  # within _MIN_SPACING of the last kept one, or it
        Q = Q[keep]
    raise AssertionError("unreachable: every round drops a waypoint")  # pragma: no cover


def _position_limits(lower, upper, arm, n: int):
    """Return (lower, upper) (n,) from the arguments, the arm's limits for the ones not given.

    None when no limit is given and there is no arm.
    """
    if lower is None and upper is None and arm is None:
        return None
    lo = arm.lower if arm is not None else np.full(n, -np.inf)
    hi = arm.upper if arm is not None else np.full(n, np.inf)
    lo = lo if lower is None else as_bounds(lower, n, "lower [rad]")
    hi = hi if upper is None else as_bounds(upper, n, "upper [rad]")
    if np.any(lo >= hi):
        j = int(np.flatnonzero(lo >= hi)[0])
        raise InvalidInput(
            f"position limits: expected lower < upper for every joint, joint {j} has {lo[j]:g} ≥ {hi[j]:g}"
        )
    return lo, hi


def _velocity_limits(v_max, arm, n: int) -> np.ndarray:
    """Return v_max (n,) [rad/s]: the given limits, or for ``"arm"`` the arm's ``v_max``.

    InvalidInput when there is no arm or it has no v_max.
    """
    if isinstance(v_max, str) and v_max == "arm":
        if arm is None or arm.v_max is None:
            whose = "no arm= is given" if arm is None else f"the arm {arm.name!r} has no v_max"
            raise InvalidInput(
                f"v_max [rad/s]: the default 'arm' takes the arm's velocity limits, but {whose}; "
                "give v_max= (a number or one per joint)"
            )
        return as_rates(arm.v_max, n, f"v_max [rad/s] (the default: {arm.name}'s v_max)")
    return as_rates(v_max, n, "v_max [rad/s]")


def _shortest_duration(Q: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> float:
    """Return a lower bound [s] on the duration of any rest-to-rest motion through the waypoints.

    Within the limits, joint j travels at least V_j = Σ_k |Q_{k+1,j} − Q_{k,j}| (its total
    variation along the path), so T ≥ V_j / v_max,j, and T ≥ 2 √(V_j / a_max,j) (each
    monotone stretch of distance D starts and ends at q̇_j = 0, at a reversal or at rest,
    and takes ≥ 2 √(D / a_max,j); √ is subadditive).
    """
    travel = np.sum(np.abs(np.diff(Q, axis=0)), axis=0)
    return float(np.max(np.maximum(travel / v_max, 2.0 * np.sqrt(travel / a_max))))


def _inside(Q: np.ndarray, limits) -> np.ndarray:
    """Return the waypoints with those within _WAYPOINT_TOL outside a limit put onto it.

    InvalidInput for one farther out.
    """
    if limits is None:
        return Q
    lo, hi = limits
    excess = np.maximum(Q - hi, lo - Q)
    if np.max(excess) > _WAYPOINT_TOL:
        k, j = np.unravel_index(np.argmax(excess), excess.shape)
        raise InvalidInput(
            f"path waypoint {k} leaves the position limits of joint {j} by {excess[k, j]:.3g} rad; "
            "give a path within the limits (or other lower= / upper=)"
        )
    return np.clip(Q, lo, hi)


def _hermite(ss: np.ndarray, Q: np.ndarray, m: np.ndarray) -> np.ndarray:
    """PPoly coefficients c (4, K − 1, n) of the cubic Hermite pieces through (s_i, Q_i).

    With slopes m_i: on piece i, with h = s_{i+1} − s_i and the secant d = (Q_{i+1} − Q_i) / h,
    q = Q_i + m_i σ + (3d − 2m_i − m_{i+1}) σ² / h + (m_i + m_{i+1} − 2d) σ³ / h².
    """
    h = np.diff(ss)[:, None]
    d = np.diff(Q, axis=0) / h
    m0, m1 = m[:-1], m[1:]
    return np.stack([(m0 + m1 - 2 * d) / h**2, (3 * d - 2 * m0 - m1) / h, m0, Q[:-1]])


def _leaves(c: np.ndarray, h: np.ndarray, limits) -> np.ndarray:
    """(K − 1, n) bool: the piece's exact range (cubic_range) leaves [lower, upper]."""
    low, high = cubic_range(c[3], c[2], 2.0 * c[1], 6.0 * c[0], h[:, None])
    return (high > limits[1]) | (low < limits[0])


def _fritsch_carlson(d: np.ndarray, m0: np.ndarray, m1: np.ndarray):
    """Slopes (m0', m1') at the ends of pieces of secant d that make each Hermite cubic monotone.

    Fritsch & Carlson 1980: α = m0/d, β = m1/d; a negative one (or d = 0) → 0,
    and (α, β) scaled onto the circle α² + β² = 9 when outside it. |m'| ≤ |m| with the sign
    of m or zero, so a neighbour's later limiting keeps a limited piece monotone.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(d != 0, np.maximum(m0 / d, 0.0), 0.0)
        beta = np.where(d != 0, np.maximum(m1 / d, 0.0), 0.0)
    radius = np.hypot(alpha, beta)
    scale = np.where(radius > 3.0, 3.0 / np.maximum(radius, 3.0), 1.0)
    return scale * alpha * d, scale * beta * d


def _limited_slopes(ss: np.ndarray, Q: np.ndarray, spline, limits):
    """Return the path's PPoly coefficients (4, K − 1, n) and the knots (indices) where its q'' may jump.

    The spline's, except on the pieces whose cubic leaves the position limits
    and their neighbours through a changed slope (C¹ Hermite pieces).

    Round by round, every piece that leaves the limits (exact range) gets Fritsch–Carlson
    slopes at its ends, each node keeping the smallest in magnitude of its proposals (same
    sign or zero). A limited piece is monotone between its waypoints, which are within the
    limits, and stays so; so at most K − 1 rounds of limiting (in practice one or two) and
    one that finds nothing left.
    """
    c = spline.c.copy()
    if limits is None:
        return c, np.zeros(0, dtype=int)
    h = np.diff(ss)
    m = spline(ss, 1)
    d = np.diff(Q, axis=0) / h[:, None]
    limited = np.zeros(d.shape, dtype=bool)
    changed = np.zeros(d.shape, dtype=bool)
    for _ in range(len(h) + 1):  # each round limits a piece more; the last one only checks
        bad = _leaves(c, h, limits) & ~limited
        if not bad.any():
            pieces = np.flatnonzero(np.any(changed, axis=1))
            return c, np.unique(np.concatenate([pieces, pieces + 1]))
        limited |= bad
        m0, m1 = _fritsch_carlson(d, m[:-1], m[1:])
        left = np.where(bad, m0, m[:-1])  # proposals for the start node of each piece
        right = np.where(bad, m1, m[1:])  # and for its end node
        new = m.copy()
        new[:-1] = np.where(np.abs(left) < np.abs(new[:-1]), left, new[:-1])
        new[1:] = np.where(np.abs(right) < np.abs(new[1:]), right, new[1:])
        changed |= (new[:-1] != m[:-1]) | (new[1:] != m[1:])
        m = new
        c = np.where(changed[None], _hermite(ss, Q, m), spline.c)
    raise NotConverged(  # pragma: no cover - every piece limited is within the limits
        "the path's pieces still leave the position limits after limiting them all",
        status="limits_violated",
        solver="toppra",
    )


class _Path:
    """The geometric path q(s) as a scipy ``PPoly`` per joint, with toppra's geometric-path interface.

    That interface is ``toppra.interpolator.AbstractGeometricPath`` (``__call__(s, order)``,
    ``dof``, ``path_interval``, ``waypoints``). ``cspl`` is the PPoly (the name toppra's
    ``SplineInterpolator`` gives its spline).
    """

    def __init__(self, ss: np.ndarray, Q: np.ndarray, coefficients: np.ndarray):
        from scipy.interpolate import PPoly

        self.ss_waypoints, self._q = ss, Q
        self.length = float(np.sum(np.linalg.norm(np.diff(Q, axis=0), axis=1)))  # [rad] of the chords
        self.jumps = np.zeros(0, dtype=int)  # the knots (indices) where q'' may jump (_geometric_path)
        self.cspl = PPoly(coefficients, ss)
        self._derivatives = (self.cspl, self.cspl.derivative(1), self.cspl.derivative(2))

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        return self._derivatives[order](path_positions)

    def eval(self, s):
        return self(s, 0)

    def evald(self, s):
        return self(s, 1)

    def evaldd(self, s):
        return self(s, 2)

    @property
    def dof(self) -> int:
        return self._q.shape[1]

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.ss_waypoints[0], self.ss_waypoints[-1]])

    @property
    def waypoints(self):
        return self.ss_waypoints, self._q


def _piece(x: np.ndarray, s: np.ndarray, side: Literal["left", "right"] = "right") -> np.ndarray:
    """Index of the piece of breakpoints x holding each s.

    At a breakpoint the piece after
    it (``side="right"``) or before it (``"left"``).
    """
    return np.clip(np.searchsorted(x, s, side=side) - 1, 0, len(x) - 2)


def _spline_derivatives(spline, s: np.ndarray, *, side: Literal["left", "right"] = "right", pieces=None):
    """Evaluate q(s), q'(s), q''(s) (M, n) of the path's piecewise cubic in one pass over its pieces.

    (scipy ``PPoly`` coefficients c (4, pieces, n), local variable σ = s − x_i), on the
    given ``pieces`` (M,) or those of :func:`_piece` with ``side``.
    """
    cs = spline.cspl
    i = _piece(cs.x, s, side) if pieces is None else pieces
    sig = (s - cs.x[i])[:, None]
    c3, c2, c1, c0 = cs.c[0, i], cs.c[1, i], cs.c[2, i], cs.c[3, i]
    q = ((c3 * sig + c2) * sig + c1) * sig + c0
    dq = (3.0 * c3 * sig + 2.0 * c2) * sig + c1
    ddq = 6.0 * c3 * sig + 2.0 * c2
    return q, dq, ddq


def _sample(spline, grid: np.ndarray, sd: np.ndarray, dt: float):
    """Exact evaluation of the constant-path-acceleration timing through (s_i, ṡ_i).

    On segment i: s̈_i = (ṡ_{i+1}² − ṡ_i²) / (2Δs_i), Δt_i = 2Δs_i / (ṡ_i + ṡ_{i+1});
    at τ into it ṡ = ṡ_i + s̈_i τ, s = s_i + ṡ_i τ + s̈_i τ²/2; then q̇ = q'(s) ṡ and
    q̈ = q'(s) s̈ + q''(s) ṡ². Returns t (M,), q, q̇, q̈ (M, n) on a uniform grid of step
    T / round(T / dt), refused (InvalidInput) when T / dt exceeds MAX_SAMPLES.
    """
    ds = np.diff(grid)
    sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    t_grid = np.concatenate([[0.0], np.cumsum(_segment_steps(grid, sd))])
    T = t_grid[-1]
    check_samples(T, "retimed path", dt=dt)
    # T / round(T / dt) may be below dt: never below MIN_DT (a Trajectory's least step)
    t = np.linspace(0.0, T, max(1, min(max(int(round(T / dt)), 2), int(T / MIN_DT))) + 1)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(ds) - 1)
    tau = t - t_grid[i]
    s_dot = sd[i] + sdd[i] * tau
    s = np.clip(grid[i] + sd[i] * tau + sdd[i] * tau**2 / 2, 0.0, 1.0)
    q, dq, ddq = _spline_derivatives(spline, s)
    qd = dq * s_dot[:, None]
    qdd = dq * sdd[i][:, None] + ddq * (s_dot**2)[:, None]
    return t, q, qd, qdd


class _Errors(NamedTuple):
    """A timing's errors per grid segment (M − 1,) each (:func:`_segment_errors`).

    ``ratios`` r_i = max(velocity_i, √acceleration_i), ``change`` c_i, ``velocity`` the
    largest |q̇_j| / v_max,j and ``acceleration`` the largest |q̈_j| / a_max,j on the segment.
    """

    ratios: np.ndarray
    change: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def _segment_errors(spline, grid: np.ndarray, sd: np.ndarray, v_max, a_max, points: int = 16) -> _Errors:
    """Return per grid segment i (M − 1,) the overshoot r_i and the coefficient change c_i (:class:`_Errors`).

    Both of the constant-path-acceleration timing through (s_i, ṡ_i), with the velocity and
    acceleration ratios that make up r_i.

    r_i = max(|q̇_j| / v_max,j, √(|q̈_j| / a_max,j)) at ``points`` equally spaced path
    positions of the segment (ends included) and at every spline knot inside it, from both
    sides (q'' is piecewise linear, so its peaks are knots: a cusp of a dense path can be
    far shorter than a grid segment; on a limited piece q'' jumps at its knots). There
    ṡ² = ṡ_i² + 2 s̈_i (s − s_i) is linear in s, q̇ = q'(s) ṡ and
    q̈ = q'(s) s̈_i + q''(s) ṡ²; at a cusp q'(s) = 0 only q''ṡ² remains, which bounds ṡ by
    √(a_max / |q''|). r_i ≤ 1: within the limits; r_i > 1 is the time dilation t → r_i t
    that brings the segment back (q̇ scales by 1/r, q̈ by 1/r²).

    c_i = max_j |Δq'_j| ṡ / v_max,j + (|Δq'_j| |s̈_i| + |Δq''_j| ṡ²) / a_max,j, Δ the change
    from s_i to s_{i+1} and ṡ the larger end value: how much the constraint terms change
    across the segment, relative to the limits. TOPP-RA holds s̈ constant on a segment, so
    where c_i is large (near a stop or a reversal: q' and q'' swing within a few segments)
    its timing loses time against the optimum, in proportion to Δs_i.
    """
    ds = np.diff(grid)
    m = len(ds)
    sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    frac = np.linspace(0.0, 1.0, points)
    breaks = spline.cspl.x
    knots = breaks[1:-1]
    # the segments' points on the piece after each (their ends on the piece before), then
    # the knots from both sides, each with the timing of its grid segment on that side
    # (q'' of a limited path jumps at its knots)
    s_seg = (grid[:-1, None] + ds[:, None] * frac).ravel()
    i_seg = _piece(breaks, s_seg).reshape(m, points)
    i_seg[:, -1] = _piece(breaks, grid[1:], "left")
    k_seg = np.concatenate([_piece(grid, knots), _piece(grid, knots, "left")])
    s = np.concatenate([s_seg, knots, knots])
    pieces = np.concatenate([i_seg.ravel(), _piece(breaks, knots), _piece(breaks, knots, "left")])
    x_segments = (sd[:-1, None] ** 2 + 2.0 * (sdd * ds)[:, None] * frac).ravel()
    x_knots = sd[k_seg] ** 2 + 2.0 * sdd[k_seg] * (s[m * points :] - grid[k_seg])
    x = np.maximum(np.concatenate([x_segments, x_knots]), 0.0)
    speed, path_acceleration = np.sqrt(x), np.concatenate([np.repeat(sdd, points), sdd[k_seg]])
    end = m * points
    x_end = np.maximum(sd[:-1], sd[1:]) ** 2
    speed_end, sdd_size = np.sqrt(x_end), np.abs(sdd)
    # joint by joint along the points (arrays (R,), as jerk._stream_ratios): the largest over the joints
    qd, qdd, change = np.zeros(len(s)), np.zeros(len(s)), np.zeros(m)
    sig = s - breaks[pieces]
    for joint in range(spline.dof):
        c3, c2, c1 = (np.take(spline.cspl.c[k, :, joint], pieces) for k in range(3))
        dq = (3.0 * c3 * sig + 2.0 * c2) * sig + c1
        ddq = 6.0 * c3 * sig + 2.0 * c2
        np.maximum(qd, np.abs(dq * speed) / v_max[joint], out=qd)
        np.maximum(qdd, np.abs(dq * path_acceleration + ddq * x) / a_max[joint], out=qdd)
        d1 = np.abs(dq[points - 1 : end : points] - dq[0:end:points])
        d2 = np.abs(ddq[points - 1 : end : points] - ddq[0:end:points])
        np.maximum(
            change, d1 * speed_end / v_max[joint] + (d1 * sdd_size + d2 * x_end) / a_max[joint], out=change
        )
    velocity = np.max(qd[:end].reshape(m, -1), axis=1)
    acceleration = np.max(qdd[:end].reshape(m, -1), axis=1)
    np.maximum.at(velocity, k_seg, qd[end:])
    np.maximum.at(acceleration, k_seg, qdd[end:])
    return _Errors(np.maximum(velocity, np.sqrt(acceleration)), change, velocity, acceleration)


def _initial_grid(knots: np.ndarray, points: int, jumps: np.ndarray) -> np.ndarray:
    """Return the first grid: ``points`` uniform segments on [0, 1], refined at the knots.

    Every knot interval shorter than one of
    them cut into _PER_KNOT equal pieces (its knots included): where a dense path nearly
    stops or reverses, the chord-length knots crowd and q'' peaks over a stretch far
    shorter than a uniform segment. At the knots ``jumps`` (indices), where the limited
    path's q'' jumps, a gridpoint on the knot and one _JUMP_GAP of the piece before it, so
    that TOPP-RA's constraints see q'' on both sides.
    """
    h = np.diff(knots)
    short = np.flatnonzero(h < 1.0 / points)
    frac = np.arange(0, _PER_KNOT + 1) / _PER_KNOT
    cuts = (knots[short, None] + h[short, None] * frac).ravel()
    jumps = jumps[(jumps > 0) & (jumps < len(knots) - 1)]
    sides = np.concatenate([knots[jumps], knots[jumps] - _JUMP_GAP * h[jumps - 1]])
    return _merge(np.linspace(0.0, 1.0, points + 1), cuts, sides)


def _merge(*parts) -> np.ndarray:
    """Sorted union of the path positions, points closer than 10⁻¹² merged.

    Into the
    earlier one, except at the end: the last point stays, as TOPP-RA wants the grid to end
    at the path's end.
    """
    grid = np.unique(np.concatenate(parts))
    end = grid[-1]
    grid = grid[np.concatenate([[True], np.diff(grid) > 1e-12])]
    grid[-1] = end
    return grid


def _refine(grid: np.ndarray, ratios: np.ndarray, change: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Return the grid with points inserted where the solved timing is off.

    A segment that
    overshoots (r_i > 1 + _REFINE_TOL / 2, a margin: the re-solved ṡ shifts) is cut into
    ⌈4 (r_i − 1) / _REFINE_TOL⌉ equal pieces and receives the spline knots inside it (the
    third derivative jumps there), one whose constraint terms change too much
    (c_i > _CHANGE) is cut into ⌈4 c_i / _CHANGE⌉, at most 16 (both errors shrink with the
    segment length); its neighbours are bisected (the solved ṡ there changes too). No point
    is put within _MIN_REFINED of a gridpoint or of another new one.
    """
    over = ratios > 1.0 + _REFINE_TOL / 2
    need = np.maximum(
        np.where(over, np.ceil(4.0 * (ratios - 1.0) / _REFINE_TOL), 1.0),
        np.where(change > _CHANGE, np.ceil(4.0 * change / _CHANGE), 1.0),
    )
    pieces = np.minimum(need, 16).astype(int)
    bad = np.flatnonzero(pieces > 1)
    near = np.setdiff1d(np.concatenate([bad - 1, bad + 1]), bad)
    near = near[(near >= 0) & (near < len(ratios))]
    cuts = [grid[i] + (grid[i + 1] - grid[i]) * np.arange(1, pieces[i]) / pieces[i] for i in bad]
    inside = over[np.clip(np.searchsorted(grid, knots, side="right") - 1, 0, len(ratios) - 1)]
    new = np.unique(np.concatenate([(grid[near] + grid[near + 1]) / 2, knots[inside], *cuts]))
    # a point closer than _MIN_REFINED to a gridpoint makes a segment on whose left end TOPP-RA's
    # s̈ = Δṡ² / (2Δs) is free (constraints hold at gridpoints only), up to the rounding of ṡ²
    # over its length: refining it made the overshoot grow (held out: 300 random-walk
    # waypoints, r 1.07 on a segment of 9e-8, then 1.9, 6.3, 25 on cuts of it)
    i = np.clip(np.searchsorted(grid, new), 1, len(grid) - 1)
    new = new[np.minimum(new - grid[i - 1], grid[i] - new) > _MIN_REFINED]
    new = new[np.concatenate([[True], np.diff(new) > _MIN_REFINED])] if new.size else new
    return _merge(grid, new)


@functools.lru_cache(maxsize=32)
def _constraints(v_max: tuple, a_max: tuple):
    """Build toppra's joint velocity and acceleration constraints (stateless, reused per limits)."""
    import toppra.constraint as constraint

    velocity = constraint.JointVelocityConstraint(np.column_stack([-np.array(v_max), np.array(v_max)]))
    velocity.velocity_only = True  # q' is continuous: no left-side copy (_solve_once)
    return (
        velocity,
        constraint.JointAccelerationConstraint(np.column_stack([-np.array(a_max), np.array(a_max)])),
    )


@functools.lru_cache(maxsize=1)
def _constraint_classes():
    """Return toppra constraint classes: the velocity limits with a speed cap, local acceleration limits.

    Built on first use (toppra imported then).
    """
    from toppra.constraint.linear_constraint import LinearConstraint

    class VelocityCap(LinearConstraint):
        """ṡ² ∈ [0, min(min_j V_j² / q'_j(s_i)², cap_i)] at gridpoint i (toppra's ``xbound``).

        toppra's joint velocity constraint and a speed cap in one bound, so that the
        solver has one constraint less to intersect.
        """

        velocity_only = True  # q' is continuous: no left-side copy (_solve_once)

        def __init__(self, v_max: np.ndarray, cap: np.ndarray):
            super().__init__()
            self.v_max, self.cap, self.dof = v_max, cap, len(v_max)

        def compute_constraint_params(self, path, gridpoints):
            dq = np.abs(path(gridpoints, 1))
            with np.errstate(divide="ignore", over="ignore"):  # (V / q')² → inf where q' ~ 0
                x_vel = np.min(np.where(dq > 0.0, (self.v_max / dq) ** 2, np.inf), axis=1)
            cap = self.cap * path.scale**2  # ṡ² of the cap on u̇² = (L ṡ)² (_Chord)
            xbound = np.column_stack([np.zeros(len(gridpoints)), np.minimum(np.minimum(x_vel, cap), _BIG)])
            return None, None, None, None, None, None, xbound

    class LocalAcceleration(LinearConstraint):
        """|q'_j(s_i) u + q''_j(s_i) x| ≤ α_i A_j: the joint acceleration limits scaled per gridpoint.

        As rows (q'/α_i) u + (q''/α_i) x within ±A_j, so that F and g stay the same at
        every gridpoint; toppra's interpolated discretization, as its own joint
        acceleration constraint.
        """

        def __init__(self, a_max: np.ndarray, alpha: np.ndarray):
            super().__init__()
            self.a_max, self.alpha, self.dof = a_max, alpha, len(a_max)
            self.identical = True

        def compute_constraint_params(self, path, gridpoints):
            from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

            scale = 1.0 / self.alpha[:, None]
            dq, ddq = path(gridpoints, 1) * scale, path(gridpoints, 2) * scale
            n = self.dof
            F = np.vstack([np.eye(n), -np.eye(n)])
            g = np.concatenate([self.a_max, self.a_max])
            return canlinear_colloc_to_interpolate(
                dq, ddq, np.zeros_like(dq), F, g, None, None, gridpoints, identical=True
            )

    class Band(LinearConstraint):
        """|q'_j| u + (σ_j q''_j + r_j q'_j² / (2 V_j)) x ≤ r_j V_j / 2: libfranka's band, linear in (u, x).

        The band a_j ≤ r_j (V_j − v_j) on a joint moving at v_j = q'_j ṡ ≥ 0 (and its mirror,
        σ_j = sign q'_j): its right side r_j (V_j − |q'_j| √x) is convex in x = ṡ², so its
        tangent at the velocity limit x = V_j² / q'_j², r_j (V_j / 2 − q'_j² x / (2 V_j)),
        lies below it; tight at the limit, half of it at rest. ``rate`` r (n,) [1/s],
        ``v_max`` V (n,) [rad/s]. Collocated (at each gridpoint's own state): on a coarse
        grid the interpolated rows, r q'² / (2V) (x + 2Δ u) with a large r, bound u far
        below the band over the whole acceleration phase.
        """

        def __init__(self, v_max: np.ndarray, rate: np.ndarray):
            super().__init__()
            self.v_max, self.rate, self.dof = v_max, rate, len(v_max)
            self.identical = True

        def compute_constraint_params(self, path, gridpoints):
            dq, ddq = path(gridpoints, 1), path(gridpoints, 2)
            sign = np.sign(dq)
            curvature = sign * ddq + self.rate * dq**2 / (2.0 * self.v_max)
            F, g = np.eye(self.dof), self.rate * self.v_max / 2.0
            return sign * dq, curvature, np.zeros_like(dq), F, g, None, None

    return VelocityCap, LocalAcceleration, Band


class _GeometricPath(NamedTuple):
    """The geometric path of a retiming: the waypoints kept, their knots, the path and TOPP-RA's first grid.

    ``Q`` (K, n) [rad] the waypoints kept (:func:`_chord_knots`), ``ss`` (K,) their chord-length
    knots on [0, 1], ``spline`` the path q(s) (:class:`_Path`, the spline limited to the
    position limits), ``limited_pieces`` the pieces whose slopes were limited, ``grid`` the
    first TOPP-RA grid (:func:`_initial_grid`).
    """

    Q: np.ndarray
    ss: np.ndarray
    spline: _Path
    limited_pieces: int
    grid: np.ndarray


def _geometric_path(Q: np.ndarray, limits) -> _GeometricPath:
    """Return the path through the waypoints Q (K, n) [rad], within ``limits`` (module docstring)."""
    from scipy.interpolate import CubicSpline

    Q, ss = _chord_knots(Q)
    spline_c = CubicSpline(ss, Q)  # not-a-knot, as toppra.SplineInterpolator
    coefficients, jumps = _limited_slopes(ss, Q, spline_c, limits)
    spline = _Path(ss, Q, coefficients)
    spline.jumps = jumps
    grid = _initial_grid(ss, min(max(_GRID, _PER_WAYPOINT * Q.shape[0]), 1000), jumps)
    limited = int(np.sum(np.any(coefficients != spline_c.c, axis=(0, 2))))
    return _GeometricPath(Q, ss, spline, limited, grid)


class _Chord:
    """The path q(s) seen by toppra in its chord length u = L s [rad] (L the chords' length).

    dⁱq/duⁱ = q⁽ⁱ⁾(s) / Lⁱ, so that u̇ = L ṡ is the joint-space speed [rad/s], of the order of
    the velocity limits whatever the path's length: in s ∈ [0, 1], ṡ² ~ (v / L)² passes
    toppra's bounds on a short path (held out: two waypoints 10⁻⁵ rad apart, ṡ² ~ 10¹⁰:
    "no feasible time parametrization"). ``scale`` is L, at least _MIN_CHORD (10⁻⁸ rad:
    on a shorter u the gridpoints would be closer than toppra resolves); a speed cap on
    ṡ² is L² times larger on u̇².
    """

    def __init__(self, spline: _Path, side: Literal["left", "right"] = "right"):
        self.spline, self.scale, self.side = spline, max(spline.length, _MIN_CHORD), side
        self.dof = spline.dof
        self.path_interval = np.array([0.0, self.scale])

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        s = np.asarray(path_positions) / self.scale
        if self.side == "left":  # at a knot, the piece before it
            return _spline_derivatives(self.spline, s, side="left")[order] / self.scale**order
        return self.spline(s, order) / self.scale**order


@functools.lru_cache(maxsize=1)
def _left_side_class():
    """Return the toppra constraint class :class:`LeftSide` (built on first use: toppra imported then)."""
    from toppra.constraint.linear_constraint import LinearConstraint

    class LeftSide(LinearConstraint):
        """A constraint on the path's derivatives from the left: at a knot, those of the piece before it.

        The limited path is C¹ only (:func:`_limited_slopes`): q'' jumps at the ends of its
        limited pieces, and toppra evaluates the path from the right at a gridpoint on such a
        knot, so the end of the segment before it (the interpolated row at s_{i+1}, with u_i)
        went unconstrained by the piece it lies on. Held out: a path with repeated waypoints
        resting on its limits, |q''| three times larger on the left of a knot, overshot
        ×2.24 there on every refined grid, and the last refinement was infeasible
        (InfeasibleProblem from retime). This copy of ``inner`` sees the left derivatives.
        """

        def __init__(self, inner):
            super().__init__()
            self.inner, self.dof, self.identical = inner, inner.dof, inner.identical
            self.discretization_type = inner.discretization_type

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            return self.inner.compute_constraint_params(
                _Chord(path.spline, "left"), gridpoints, *args, **kwargs
            )

    return LeftSide


@functools.lru_cache(maxsize=1)
def _toppra_class():
    """Return toppra's ``TOPPRA`` with its solver wrapper, Seidel's, built directly (once per process).

    toppra's ``ReachabilityAlgorithm.__init__`` calls ``toppra.solverwrapper.available_solvers``
    on every instance, which tries to import ecos, qpoases and cvxpy each time (a failed import
    is not cached: a search of the whole ``sys.path``, about 0.25 ms each solve idle, 1.3 ms
    at load 10), and then, for constraints that are all linear, chooses the first one
    available, always ``"seidel"``: ``seidelWrapper(constraints, path, gridpoints,
    solve_lp1d=True)``. This subclass makes that same wrapper without the search, and its
    :meth:`rest_to_rest` is ``compute_parameterization(0, 0)``'s ṡ, bit for bit
    (tests/test_timing.py), where Seidel's method solves every stage; a stage it returns NaN
    for is solved by HiGHS (:meth:`SeidelTOPPRA._stage`).
    """
    from toppra.algorithm import TOPPRA
    from toppra.algorithm.algorithm import ParameterizationAlgorithm
    from toppra.constants import MAX_TRIES, SMALL, TINY
    from toppra.solverwrapper.cy_seidel_solverwrapper import seidelWrapper

    class SeidelTOPPRA(TOPPRA):
        """toppra's TOPPRA on linear constraints, with the Seidel solver wrapper it would choose."""

        def __init__(self, constraint_list, path, gridpoints):
            ParameterizationAlgorithm.__init__(self, constraint_list, path, gridpoints=gridpoints)
            self.solver_wrapper = seidelWrapper(self.constraints, self.path, self.gridpoints, solve_lp1d=True)
            self._rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        def _stage(self, i, g, x_min, x_max, x_next_min, x_next_max) -> tuple[float, float]:
            """Return (u, x) of stage i's LP by Seidel's method, or by HiGHS where Seidel gives NaN.

            Seidel's 2-D LP returns NaN on some degenerate stages that are feasible (held out:
            8-waypoint walks with position limits 0 … 0.05 rad outside them, 10 of 60 refused as
            infeasible, the stage next to a knot where q'' jumps; HiGHS solves the same rows, no
            row violated). Only then is the stage solved again: the same rows, g·(u, x) minimized
            under A (u, x) ≤ b, x_min ≤ x ≤ x_max, x_next_min ≤ x + 2Δ_i u ≤ x_next_max (NaN: no
            bound); (NaN, NaN) where HiGHS finds no optimum either.
            """
            out = self.solver_wrapper.solve_stagewise_optim(i, None, g, x_min, x_max, x_next_min, x_next_max)
            if not (math.isnan(out[0]) or math.isnan(out[1])):
                return out[0], out[1]
            rows, delta = self._stage_rows(i), float(self.solver_wrapper.get_deltas()[i])
            return _highs_stage(rows, g, (x_min, x_max), (x_next_min, x_next_max), delta)

        def _stage_rows(self, i: int) -> tuple[np.ndarray, np.ndarray]:
            """Return stage i's rows (A (m, 2), b (m,)) over (u, x) from the wrapper's canonical params."""
            if i not in self._rows:
                self._rows[i] = _canonical_rows(self.solver_wrapper.params, self.constraints, i)
            return self._rows[i]

        def rest_to_rest(self) -> np.ndarray | None:
            """Return ṡ (N + 1,) of the time-optimal rest-to-rest parametrization, None where toppra has none.

            toppra's ``compute_parameterization(0, 0)``: the same stage LPs in the same order
            with the same arguments and the same arithmetic on their results. Backward, the
            controllable sets K_i = [min, max] of x_i = ṡ_i² (objective ∓x + 10⁻⁹ u) given
            x_{i+1} ∈ K_{i+1}, K_N = {0}, the lower end clipped at 0; none if a bound is NaN,
            or if x_0 = 0 is not in K_0 (to 10⁻⁵). Forward, from x_0 = 0, the largest u_i
            (objective −2Δ_i u) with x_{i+1} = x_i + 2Δ_i u_i ∈ K_{i+1}, made max(x − 10⁻⁸,
            0.9999 x) and clipped into K_{i+1}; a failed step retries from x_i reduced to
            max(x_i − 10⁻⁸, 0.999 x_i), at most 10 times in a row, else NaN from there on.
            Without toppra's per-stage NumPy temporaries, NaN checks of arrays and logging
            (3.2 → 1.3 ms a solve on 120 segments).
            """
            wrapper, N = self.solver_wrapper, self._N
            solve, nan = self._stage, math.nan
            up = np.zeros(wrapper.get_no_vars())
            up[0], up[1] = 1e-9, -1.0
            down = -up
            K = np.zeros((N + 1, 2))
            low = high = 0.0
            for i in range(N - 1, -1, -1):
                upper = solve(i, up, nan, nan, low, high)[1]
                lower = solve(i, down, nan, nan, low, high)[1]
                if lower < 0:
                    lower = 0.0
                if math.isnan(lower) or math.isnan(upper):
                    return None
                K[i, 0] = low = lower
                K[i, 1] = high = upper
            if SMALL < K[0, 0] or K[0, 1] + SMALL < 0.0:  # x_0 = 0 is not controllable
                return None
            deltas = wrapper.get_deltas()
            xs = np.zeros(N + 1)
            forward = np.zeros(wrapper.get_no_vars())
            forward[1] = -1.0
            tries, i = 0, 0
            while i < N:
                forward[0] = -2 * deltas[i]
                x = xs[i]
                u = solve(i, forward, x, x, K[i + 1, 0], K[i + 1, 1])[0]
                if math.isnan(u):  # pragma: no cover - toppra's recovery from a slightly infeasible step
                    if tries < MAX_TRIES:
                        xs[i] = max(xs[i] - TINY, 0.999 * xs[i])
                        tries += 1
                        continue
                    xs[i + 1 :] = nan
                    break
                tries = 0
                x_next = xs[i] + 2 * deltas[i] * u
                x_next = max(x_next - TINY, 0.9999 * x_next)
                xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], x_next))
                i += 1
            return np.sqrt(xs)

    return SeidelTOPPRA


def _canonical_rows(params, constraints, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Return A (m, 2), b (m,): toppra's canonical linear constraints at stage i as A (u, x) ≤ b.

    Each constraint's params (a, b, c, F, g, u-bound, x-bound), as toppra's solver wrappers
    read them: F (a_i u + b_i x + c_i) ≤ g (F, g per stage unless ``identical``), and the
    bounds on u and x.
    """
    A, b = [], []
    for (a_, b_, c_, F, g, ubound, xbound), constraint in zip(params, constraints, strict=True):
        if a_ is not None:
            Fi, gi = (F, g) if constraint.identical else (F[i], g[i])
            A.append(np.column_stack([Fi @ a_[i], Fi @ b_[i]]))
            b.append(gi - Fi @ c_[i])
        if ubound is not None:
            A.append(np.array([[1.0, 0.0], [-1.0, 0.0]]))
            b.append(np.array([ubound[i, 1], -ubound[i, 0]]))
        if xbound is not None:
            A.append(np.array([[0.0, 1.0], [0.0, -1.0]]))
            b.append(np.array([xbound[i, 1], -xbound[i, 0]]))
    return np.vstack(A), np.concatenate(b)


def _highs_stage(rows, g, x_range, x_next_range, delta: float) -> tuple[float, float]:
    """Return (u, x) minimizing g · (u, x) under a stage's rows and ranges (NaN ends: none), by HiGHS.

    ``rows`` (A, b) from :func:`_canonical_rows`; x_next = x + 2 ``delta`` u. (NaN, NaN) when
    HiGHS finds no optimum.
    """
    from scipy.optimize import linprog

    A, b = rows
    extra_A, extra_b = [], []
    for (lo, hi), row in ((x_range, (0.0, 1.0)), (x_next_range, (2.0 * delta, 1.0))):
        if not math.isnan(hi):
            extra_A.append(row)
            extra_b.append(hi)
        if not math.isnan(lo):
            extra_A.append((-row[0], -row[1]))
            extra_b.append(-lo)
    if extra_A:
        A, b = np.vstack([A, extra_A]), np.concatenate([b, extra_b])
    result = linprog(np.asarray(g, dtype=float), A_ub=A, b_ub=b, bounds=[(None, None)] * 2, method="highs")
    if result.status != 0:
        return math.nan, math.nan
    return float(result.x[0]), float(result.x[1])


def _solve_once(spline, grid: np.ndarray, constraints: list) -> np.ndarray:
    """Return TOPP-RA's rest-to-rest ṡ (M,) on ``grid`` [1/s], ≥ 0.

    TOPP-RA solves in the chord length u = L s (:class:`_Chord`) and u̇ / L is returned.
    InfeasibleProblem when it finds no parametrization or stops the motion on a whole
    segment (ṡ = 0 at both its ends: it would take forever).
    """
    chord = _Chord(spline)
    gridpoints = grid * chord.scale
    gridpoints[-1] = chord.scale
    if spline.jumps.size:  # q'' jumps at some knots: the acceleration rows from the left too
        left = _left_side_class()
        constraints = constraints + [left(c) for c in constraints if not getattr(c, "velocity_only", False)]
    instance = _toppra_class()(constraints, chord, gridpoints)
    with silenced():
        sd = instance.rest_to_rest()
    if sd is not None:
        sd = sd / chord.scale
    if sd is None or not np.all(np.isfinite(sd)):
        raise InfeasibleProblem(
            "TOPP-RA found no feasible time parametrization of the path under these limits",
            status="infeasible",
            solver="toppra",
        )
    sd = np.maximum(sd, 0.0)
    if np.any(sd[:-1] + sd[1:] <= 0.0):  # ṡ = 0 at both ends of a segment: it takes forever
        raise InfeasibleProblem(
            "TOPP-RA stops the motion inside the path (ṡ = 0 on a whole grid segment): no timing "
            "under these limits; use fewer, smoother waypoints",
            status="infeasible",
            solver="toppra",
        )
    return sd


class _Solved(NamedTuple):
    """A TOPP-RA timing on a grid (:func:`_solve`).

    ``grid`` (M,) and ``sd`` ṡ (M,) [1/s], ``ratios`` the segments' predicted overshoot r_i
    (M − 1,), ``solves`` the TOPP-RA solves it took, and the local limits it was solved
    under: ``cap`` the bound on ṡ² (M,) [1/s²] (_BIG where none) and ``alpha`` (M,) the
    factors of the acceleration limits at the gridpoints (1 where none).
    """

    grid: np.ndarray
    sd: np.ndarray
    ratios: np.ndarray
    solves: int
    cap: np.ndarray
    alpha: np.ndarray


def _limits(v_max, a_max, cap=None, alpha=None, band=None) -> list:
    """Return toppra's constraints: the joint velocity and acceleration limits, locally lowered.

    ``cap`` (M,) bounds ṡ² at the gridpoints [1/s²] with the velocity limits (VelocityCap);
    ``alpha`` (M,) scales the acceleration limits per gridpoint (LocalAcceleration). Without
    them, toppra's own joint velocity and acceleration constraints. ``band`` (V (n,), r (n,)),
    when given, adds libfranka's acceleration band a_j ≤ r_j (V_j − |v_j|), linearized (Band).
    """
    velocity, acceleration = _constraints(tuple(v_max), tuple(a_max))
    cap_class, local_class, band_class = _constraint_classes()
    extra = [] if band is None else [band_class(*band)]
    if cap is None and alpha is None:
        return [velocity, acceleration, *extra]
    if alpha is not None:
        acceleration = local_class(a_max, alpha)
    return [acceleration, cap_class(v_max, np.full(len(alpha), _BIG) if cap is None else cap), *extra]


def _solve(
    spline, grid: np.ndarray, v_max, a_max, *, cap=None, band=None, refinements=_REFINE_ROUNDS
) -> _Solved:
    """Solve TOPP-RA on ``grid``, refined where the solution is off, then repaired locally (module docstring).

    ``cap(grid)``, when given, returns a bound (M,) on ṡ² at a grid's points [1/s²]
    (re-built on every refined grid); at most ``refinements`` refined grids. Keeps the grid
    whose timing, dilated by its predicted overshoot, is the shortest of those solved (a
    refinement can make it worse: segments of 10⁻¹⁰ of the path make TOPP-RA's s̈ the
    rounding of ṡ² over their length; or toppra finds a refined grid infeasible, then the
    refinement stops there), and returns that grid's timing after :func:`_repaired`.
    InfeasibleProblem only from the first grid.
    """
    solves, best_time = 0, np.inf
    best = None
    while True:
        solves += 1
        x = None if cap is None else cap(grid)
        try:
            sd = _solve_once(spline, grid, _limits(v_max, a_max, x, band=band))
        except InfeasibleProblem:
            if best is None:
                raise
            break  # toppra fails on a refined grid: the best grid solved stands
        errors = _segment_errors(spline, grid, sd, v_max, a_max)
        dilated = _dilated_time(grid, sd, errors)
        if best is None or dilated < best_time:
            best, best_time = (grid, sd, errors, x), dilated
        # the first grid's overshoot is dilated away when small, a refined grid's only when tiny
        ratio, change = np.max(errors.ratios), np.max(errors.change)
        refine = ratio > (_RESOLVE if solves == 1 else 1.0 + _REFINE_TOL) or change > _CHANGE
        if not refine or solves > refinements:
            break
        grid = _refine(grid, errors.ratios, errors.change, spline.cspl.x[1:-1])
    return _repaired(spline, *best, v_max, a_max, solves=solves, best_time=best_time, band=band)


def _repaired(
    spline, grid, sd, errors: _Errors, cap, v_max, a_max, *, solves: int, best_time: float, band=None
):
    """Return the timing (:class:`_Solved`), its overshoot beyond 1 + _LOCAL_TOL removed locally.

    TOPP-RA imposes the limits at the gridpoints only, and the refinement stops short of
    some segments (it puts no gridpoint within _MIN_REFINED of another; the first grid's
    overshoot up to _RESOLVE is not refined). Dilating the whole motion by the largest
    overshoot slows all of it for one segment (held out: a segment of 3·10⁻⁷ of the path,
    where a dense path of 1001 samples rests and one joint reverses, |q''| ~ 10⁷, overshot
    its acceleration by 4.5 %: the 3.2 s motion was dilated by k = 1.023). Instead, on the
    same grid, TOPP-RA re-solves with the limits lowered at the gridpoints of the segments
    that overshoot: at both ends of segment i, with the velocity ratio ρ_v,i = max |q̇_j| /
    v_max,j > 1 + _LOCAL_TOL, the bound ṡ² ≤ (1 − _LOCAL_MARGIN) ṡ_k² / ρ_v,i², and with
    the acceleration ratio ρ_a,i > (1 + _LOCAL_TOL)², the factor α_k of the acceleration
    limits multiplied by (1 − _LOCAL_MARGIN) / ρ_a,i (the smallest over the segments at a
    gridpoint). TOPP-RA stays optimal under these limits, so only the time near the
    segments is stretched; up to _LOCAL_ROUNDS re-solves, keeping the shortest timing once
    dilated by its own overshoot (the caller's uniform dilation removes what is left).
    """
    m = len(grid)
    cap = np.full(m, _BIG) if cap is None else cap
    alpha = np.ones(m)
    best = _Solved(grid, sd, errors.ratios, solves, cap, alpha)
    for _ in range(_LOCAL_ROUNDS):
        if not np.max(errors.ratios) > 1.0 + _LOCAL_TOL:
            break
        over_v = errors.velocity > 1.0 + _LOCAL_SEGMENT
        over_a = errors.acceleration > (1.0 + _LOCAL_SEGMENT) ** 2
        f_v, f_a = np.ones(m), np.ones(m)
        for f, over, ratio in ((f_v, over_v, errors.velocity**2), (f_a, over_a, errors.acceleration)):
            factor = np.where(over, (1.0 - _LOCAL_MARGIN) / np.maximum(ratio, 1.0), 1.0)
            np.minimum(f[:-1], factor, out=f[:-1])
            np.minimum(f[1:], factor, out=f[1:])
        cap = np.where(f_v < 1.0, np.minimum(cap, f_v * sd**2), cap)
        alpha = alpha * f_a
        try:
            sd = _solve_once(spline, grid, _limits(v_max, a_max, cap, alpha, band))
        except InfeasibleProblem:
            break  # pragma: no cover - lower limits near a timing that met the others
        solves += 1
        errors = _segment_errors(spline, grid, sd, v_max, a_max)
        dilated = _dilated_time(grid, sd, errors)
        if dilated < best_time:
            best, best_time = _Solved(grid, sd, errors.ratios, solves, cap, alpha), dilated
    return best._replace(solves=solves)


def _dilated_time(grid: np.ndarray, sd: np.ndarray, errors: _Errors) -> float:
    """Return the timing's duration [s] once dilated by its largest predicted overshoot (≥ 1)."""
    return float(np.sum(_segment_steps(grid, sd))) * max(1.0, float(np.max(errors.ratios)))


def _segment_steps(grid: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """Return the segments' durations Δt_i = 2Δs_i / (ṡ_i + ṡ_{i+1}) [s] of the timing through (s_i, ṡ_i).

    Constant path acceleration on each segment; inf on a segment at rest at both ends.
    """
    with np.errstate(over="ignore", divide="ignore"):
        return 2.0 * np.diff(grid) / (sd[:-1] + sd[1:])


def _position_excess(q: np.ndarray, limits) -> float | None:
    """Return the samples' largest excess over the position limits [rad] (None without limits).

    NotConverged when it exceeds 10⁻¹² rad (the limited path is within the limits).
    """
    if limits is None:
        return None
    excess = float(np.max(np.maximum(q - limits[1], limits[0] - q)))
    if excess > _POSITION_TOL:
        raise NotConverged(  # pragma: no cover - the limited path is within the limits
            f"the retimed samples leave the position limits by {excess:.3g} rad",
            status="limits_violated",
            solver="toppra",
        )
    return excess


def retime(
    path, *, v_max="arm", a_max, j_max=None, lower=None, upper=None, dt: float = 1e-3, arm=None
) -> Trajectory:
    """Fastest rest-to-rest timing of ``path`` within the limits, sampled every ≈ dt (with j_max: exactly dt).

    Without ``j_max``: TOPP-RA's timing (module docstring), velocity and acceleration
    within 0.5 %. With ``j_max``: the jerk-limited timing of :mod:`planner.timing.jerk`
    along the same path, sampled exactly every dt from t = 0, every sample within
    velocity, acceleration and jerk limits as a controller sees them (backward finite
    differences of the samples, the robot at rest before the first; libfranka's rate
    limiter, with these limits, changes no command), and so is the C² cubic spline
    between the samples that ``at(t)`` evaluates.

    Parameters
    ----------
    path : array (K, n) or Trajectory
        Waypoints [rad] (a Trajectory's ``q``), 2 ≤ K ≤ ``MAX_PATH_POINTS``, within
        ±``MAX_MAGNITUDE``; a waypoint less than 10⁻⁶ of the path length after the last
        kept one is dropped (repeats, near-repeats, the rounding-level steps of a motion
        at rest).
    v_max : ``"arm"``, float or array (n,)
        Joint velocity limits [rad/s], in [``MIN_RATE``, ``MAX_RATE``] (:mod:`planner._checks`).
        Default ``"arm"``: the ``arm``'s ``v_max`` (a URDF's joint velocity limits); then an
        ``arm`` with v_max must be given (TOPP-RA needs a velocity limit).
    a_max : float or array (n,)
        Joint acceleration limits [rad/s²], in [``MIN_RATE``, ``MAX_RATE``].
    j_max : float or array (n,), optional
        Joint jerk limits [rad/s³], in [``MIN_RATE``, ``MAX_JERK``] (the FR3's: 5000 on
        every joint, with a_max = 10 rad/s²). Given, the retiming is jerk-limited (above).
    lower, upper : float or array (n,), optional
        Joint position limits [rad] (±inf for none), default the ``arm``'s limits, or none
        without an arm. The waypoints must lie within them (those less than 10⁻⁹ rad
        outside are put onto them), and so do the returned samples, to 10⁻¹² rad: the
        geometric path is limited where the spline would overshoot (module docstring).
    dt : float
        Sample step [s] in [``MIN_DT``, ``MAX_DT``]; the step used is T / round(T / dt)
        (never below ``MIN_DT``) so the grid is uniform, or dt itself with ``j_max`` (the
        duration rounded up to whole steps, and two more at the goal: the last three
        samples are the goal, so that the controller's velocity and acceleration of the
        last command are 0). T / dt + 1 ≤ ``MAX_SAMPLES``: checked before TOPP-RA on the
        lower bound T ≥ max_j max(V_j / v_max,j, 2 √(V_j / a_max,j)), V_j = Σ_k |ΔQ_k,j|
        (joint j's travel through the waypoints), and on T itself before sampling.
    arm : Arm, optional
        Fills the hand positions ``x`` of the result; its limits are the default
        position limits, its ``v_max`` the default velocity limits.

    Returns
    -------
    Trajectory
        q, q̇, q̈ from the retimed spline (``at(t)`` interpolates these samples: the timing's
        own spline is not kept); ``result`` a :class:`~planner.results.RetimeInfo`
        (status "solved", iterations = solves), ``info`` its dict view: duration [s],
        peak_jerk [rad/s³]
        (max over joints of |Δq̈| / dt on the samples), velocity_ratio and
        acceleration_ratio (max |q̇_j| / v_max,j and |q̈_j| / a_max,j, ≤ 1.005), rounds
        (verifications on the samples), solves (TOPP-RA, one per grid refinement and per local
        re-solve),
        time_dilation k (≥ 1, the duration over the last grid optimum's), gridpoints (of
        the last grid), solve_time [s], limited_pieces (path pieces whose slopes were
        limited to keep them within the position limits), position_excess [rad] (the
        samples' largest excess over the position limits, ≤ 1e-12; None without limits).

        With ``j_max``: q, q̇, q̈ are the knot states of the clamped C² cubic spline through
        the samples (q̇ = 0 at both ends), kept as the trajectory's ``cubic``, so that
        ``at(t)`` evaluates it; velocity_ratio, acceleration_ratio and jerk_ratio are the
        largest ratios to the limits of the controller's differences and of that spline
        (exact: its jerk is constant on each step, its acceleration linear, its velocity
        quadratic), each ≤ 1; peak_jerk the spline's largest |q⃛| [rad/s³];
        smoothing_width w [s]; spline_position_excess [rad] how far the spline leaves a
        position limit between samples where the path touches it (≥ 0, ≤ 1e-6, its
        interpolation error, ~ j_max dt³ / 1000; None without limits); rounds the
        verifications, solves the TOPP-RA solves (its refinements and the repairs),
        time_dilation the uniform dilation of the last repair (1 unless it was needed).

    Raises
    ------
    InvalidInput
        Every argument is validated (:mod:`planner._checks`) before any work: bad shapes,
        types or values, limits or dt out of range, too many waypoints or samples, a path
        that does not move, ``v_max="arm"`` without an arm that has v_max, position
        limits with lower ≥ upper or waypoints outside them, an ``arm`` that is not an Arm
        of n joints.
    InfeasibleProblem
        TOPP-RA found no feasible parametrization.
    NotConverged
        The limits still did not hold to 0.5 % after the corrections, or the samples
        left the position limits by more than 10⁻¹² rad; with ``j_max``, the stream or
        its spline still exceeded a limit after the repairs (the message gives the worst
        ratio), or the spline left a position limit by more than 10⁻⁶ rad.
    """
    import toppra.algorithm  # noqa: F401 - fail early (ImportError) before any work

    Q = _waypoints(path)
    n = Q.shape[1]
    if arm is not None:
        check_instance(arm, "arm", Arm, "a planner.robots.Arm or None")
        if arm.n != n:
            raise InvalidInput(f"arm has {arm.n} joints but the path has {n}")
    v_max = _velocity_limits(v_max, arm, n)
    a_max = as_rates(a_max, n, "a_max [rad/s²]")
    if j_max is not None:
        j_max = as_rates(j_max, n, "j_max [rad/s³]", max=MAX_JERK)
    dt = check_positive(dt, "dt [s]", min=MIN_DT, max=MAX_DT)
    limits = _position_limits(lower, upper, arm, n)
    Q = _inside(Q, limits)
    check_samples(_shortest_duration(Q, v_max, a_max), "retimed path (its shortest duration)", dt=dt)
    path_ = _geometric_path(Q, limits)
    if j_max is not None:
        from planner.timing.jerk import jerk_limited

        return jerk_limited(path_, v_max=v_max, a_max=a_max, j_max=j_max, dt=dt, limits=limits, arm=arm)
    spline = path_.spline
    start = time.perf_counter()
    grid, sd, ratios, solves, _, _ = _solve(spline, path_.grid, v_max, a_max)
    dilation = max(1.0, float(np.max(ratios)) * 1.001)
    rounds = 0
    while True:
        rounds += 1
        t, q, qd, qdd = _sample(spline, grid, sd / dilation, dt)
        ratio_v = float(np.max(np.abs(qd) / v_max))
        ratio_a = float(np.max(np.abs(qdd) / a_max))
        if ratio_v <= 1 + _TOL and ratio_a <= 1 + _TOL:
            break
        if rounds == _ROUNDS:
            raise NotConverged(
                f"the retimed path still exceeds the limits after {_ROUNDS} corrections "
                f"(velocity ×{ratio_v:.4f}, acceleration ×{ratio_a:.4f}); use fewer, smoother waypoints",
                status="limits_violated",
                solver="toppra",
            )
        # overshoot between gridpoints: dilate time by what was seen (to 0.1 % inside)
        dilation *= max(ratio_v, np.sqrt(ratio_a)) * 1.001
    T = float(t[-1])
    q[0], q[-1] = path_.Q[0], path_.Q[-1]
    excess = _position_excess(q, limits)
    h = t[1] - t[0]
    info = RetimeInfo(
        status="solved",
        iterations=solves,
        duration=T,
        peak_jerk=float(np.max(np.abs(np.diff(qdd, axis=0)) / h)),
        velocity_ratio=ratio_v,
        acceleration_ratio=ratio_a,
        solves=solves,
        rounds=rounds,
        time_dilation=dilation,
        gridpoints=len(grid),
        limited_pieces=path_.limited_pieces,
        position_excess=excess,
        solve_time=time.perf_counter() - start,
        solver="toppra",
    )
    return Trajectory(t, q, qd=qd, qdd=qdd, arm=arm, info=info)
