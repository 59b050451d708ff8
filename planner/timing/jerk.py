"""Jerk-limited time-optimal retiming: TOPP-RA's timing, smoothed in time, on the controller's grid.

The geometric path q(s), s ∈ [0, 1], is that of :func:`planner.timing.retime` (the spline
through every waypoint, limited to the position limits): every sample lies on it, so the
retiming passes through all the waypoints and never cuts a corner. Only the timing s(t)
is new. V, A, J below are a joint's velocity, acceleration and jerk limits.

1. **TOPP-RA** (:mod:`planner.timing.retime`, its grid refinement included) finds the
   fastest rest-to-rest ṡ(s) under the velocity limits β V, β = 1 − 0.3 A²/(J V) (the room
   below V that libfranka's acceleration band needs, step 4), the acceleration limits
   0.99 A, and a *speed cap* ṡ² ≤ x_cap(s) given to toppra with the velocity bound
   (:func:`_speed_limit_curve`: the maximum velocity curve, the jerk ṡ³ |q‴| ≤ 0.8 J of the
   path's own curvature, and the acceleration jumps of a C¹ path at its knots), each
   gridpoint's value spread over the distance ±(w + 2 dt) ṡ the smoothing reaches
   (:func:`_spread`). What the timing overshoots between gridpoints (toppra constrains
   them only) is lowered locally by retime's re-solves (:func:`planner.timing.retime._repaired`:
   the cap and the acceleration limits at the gridpoints of the segments that overshoot), and
   what is left removed by ṡ / r, r the predicted overshoot.

   Where that margin, 0.3 A²/J, exceeds 1 % of V on some joint (A / J ≳ 3 ms: 12 % of
   V = 1 rad/s at 41 ms, lost on the whole cruise), TOPP-RA keeps the band itself instead,
   a_j ≤ r (V_j − |v_j|) with r = 0.7 J/A, as a constraint linear in (s̈, ṡ²): its right
   side is convex in ṡ², so its tangent at the velocity limit lies below it
   (:func:`planner.timing.retime._constraint_classes`' ``Band``). The acceleration then
   falls off towards V at the rate the band allows, and the margin is 0.05 A²/J (room for
   the band's slack where a joint follows its velocity limit along a curved path).
   The smoothed stream is then within the band in most places; where it is not, the repair
   lowers the speed cap there (step 4).
2. **Smoothing.** The timing s(t) (constant s̈ on each grid segment) is averaged over a
   moving window of width w = 2.04 max(A / J):

       σ(t) = (1/w) ∫_{t−w}^{t} s(τ) dτ,    t ∈ [0, T + w]  (s = 0 before 0, 1 after T),

   so σ̇ = (s(t) − s(t−w))/w ≥ 0, σ̈ = (ṡ(t) − ṡ(t−w))/w and σ⃛ = (s̈(t) − s̈(t−w))/w: σ is
   C² with bounded jerk, at rest at both ends, and q(σ(t)) stays on the path. Where
   TOPP-RA's joint acceleration jumps (by at most 2A: from one limit to the other) the
   smoothed one ramps over w, a jerk of at most 2A / w < J. The window integral is a
   difference of compensated prefix sums (the rounding error of each addition kept,
   TwoSum), so that σ keeps its digits on long motions (an error δ in q is 8δ/dt³ in the
   jerk of the samples). A moving average of the samples over 3 steps follows, so that the
   jerk ramps over 3 steps instead of jumping (the cubic spline through the samples
   overshoots a jump of its jerk by up to a third).
3. **Sampling** at t_k = k dt exactly (a 1 kHz controller's grid), k = 0 … N, N =
   ⌈k_d (T + w)/dt⌉ + 4 (k_d ≥ 1 a uniform time dilation, 1 unless step 4 needs it; 2 steps
   of the average, 2 of hold): the last three samples are the goal, so that the controller's
   velocity and acceleration of the last command are 0 (Franka's condition at the end of a
   motion).
4. **Verification and repair.** Every sample is checked as the controller sees it: the
   backward differences of the stream, preceded by the start three times (at rest before)
   (:func:`controller_view`),

       v_k = (q_k − q_{k−1})/dt,   a_k = (v_k − v_{k−1})/dt,   j_k = (a_k − a_{k−1})/dt,

   |v_k| ≤ V, |a_k| ≤ A, |j_k| ≤ J and libfranka's band on the acceleration
   (``franka::limitRate`` for joint positions, ``src/rate_limiting.cpp``):

       max(−A, (J/A)(−V − v_{k−1})) ≤ a_k ≤ min(A, (J/A)(V − v_{k−1})).

   The rate limiter computes exactly these differences against the last command, clamps
   j_k to ±J and a_k to the band and integrates back: within them it returns every command
   unchanged. The C² cubic spline through the samples (clamped: q̇ = 0 at both ends,
   :func:`_knot_states`), the trajectory's exact motion between samples, is then checked
   exactly (:func:`_polynomial_ratios`). Where something exceeds (1 − 10⁻⁶) of its limit,
   TOPP-RA re-solves with, around it (:func:`_grid_factors`), a lower speed cap (a velocity
   or jerk excess; a band excess too where TOPP-RA keeps the band) or lower acceleration
   limits (an acceleration or band excess:
   :func:`_excess_factors`), up to 4 times; then a uniform dilation t → k_d t (q̇ / k_d, q̈ / k_d², q⃛ /
   k_d³) removes what is left, up to 30 times. The stream returned is within every limit
   (≤ limit, with the margin of 10⁻⁶ of it in the loop so that another evaluation order of
   the same differences stays within), otherwise NotConverged with the worst ratio.

**Duration.** At most 1.10 × TOPP-RA's acceleration-only optimum at the FR3's A / J = 2 ms
(about 1.01 on random paths). Longer ramps cost more than the problem requires: on a straight
rest-to-rest line the exact optimum under these same constraints (a linear program's least
feasible number of steps, tests/test_timing_jerk_bound.py) is 1.003 × the acceleration-only
one at 2 ms, 1.01 at 8 ms, 1.07 at 41 ms, and this timing is 1.013, 1.016–1.030 and
1.06–1.11 × that optimum (with the margin 0.3 A² / J instead of the band in TOPP-RA: 1.03 and
1.13–1.15): mostly the window w = 2.04 max(A / J) everywhere, where the optimum's ramps from
and to rest take A / J. On random FR3 walks of 10 waypoints at 41 ms, 1.10 × TOPP-RA's
duration (median; 1.18 with the margin).
"""

from __future__ import annotations

import math
import time

import numpy as np

from planner._checks import check_samples
from planner.errors import NotConverged
from planner.polynomial import KnotStates
from planner.results import RetimeInfo
from planner.timing.retime import (
    _BIG,
    _GeometricPath,
    _limits,
    _piece,
    _position_excess,
    _segment_errors,
    _segment_steps,
    _solve,
    _solve_once,
    _spline_derivatives,
)
from planner.trajectory import Trajectory
from planner.trajopt.transcription import cubic_range

__all__ = ["controller_view", "jerk_limited"]

_THETA = 0.8  # of J: the path-curvature jerk ṡ³ |q‴| allowed by the speed cap
_THETA_JUMP = 0.6  # of J dt: the acceleration jump Δq'' ṡ² allowed at a knot where q'' jumps
_SPREAD = 1.0  # reach of the speed cap's spreading: the smoothing window (× ṡ)
_WIDTH = 1.02  # filter width over 2 max(A / J): the smoothed switches stay 2 % inside J
_MARGIN = 1e-6  # the loop makes every ratio ≤ 1 − _MARGIN
_CAP_ROUNDS = 4  # TOPP-RA re-solves with a lowered speed cap
_DILATIONS = 30  # uniform dilations after them
_CAP_SHRINK = 0.98  # applied to the factor f of the excess
_BAND = 0.3  # velocity margin (1 − β) V = _BAND A² / J below the velocity limit for TOPP-RA
_BAND_FROM = 0.01  # of V: from this margin on (some joint), TOPP-RA keeps to the band instead
_BAND_MARGIN = 0.05  # the velocity margin (of A² / J) with the band in TOPP-RA
_BAND_RATE = 0.7  # of J / A: the band's rate r in TOPP-RA, a ≤ r (V − |v|)
_MIN_BETA = 0.5  # the smallest velocity factor β
_ALPHA = 0.99  # TOPP-RA's acceleration limits: 1 % below A (the smoothing's rounding of them)
_HOLD = 2  # samples after the motion's end (three at the goal: v = a = 0 at the last)
_SPLINE_POSITION_TOL = 1e-6  # rad: the spline between samples beyond a position limit it touches
_AVERAGE = 3  # samples of the moving average of σ


def controller_view(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return the controller's velocity, acceleration, jerk and previous velocity of a stream.

    Backward differences of the samples q (N + 1, n) [rad] every dt [s], preceded by
    q_0 three times (the robot at rest before the stream, as libfranka's robot state
    starts: q_d = q_0, dq_d = ddq_d = 0): v_k = (q_k − q_{k−1})/dt, a_k = (v_k −
    v_{k−1})/dt, j_k = (a_k − a_{k−1})/dt, each (N + 1, n) [rad/s, rad/s², rad/s³], and
    v_{k−1} (N + 1, n), the previous velocity that libfranka's acceleration band uses.
    """
    v = np.empty((len(q) + 1, q.shape[1]))  # v_{−1} … v_N
    v[:2] = 0.0
    np.subtract(q[1:], q[:-1], out=v[2:])
    v /= dt
    a = np.empty_like(v)  # a_{−1} … a_N
    a[0] = 0.0
    np.subtract(v[1:], v[:-1], out=a[1:])
    a /= dt
    return v[1:], a[1:], np.diff(a, axis=0) / dt, v[:-1]


def _stream_ratios(q: np.ndarray, dt: float, v_max, a_max, j_max) -> tuple[np.ndarray, ...]:
    """Return per sample (N + 1,) the controller's largest ratios over the joints: |v|/V, |a|/A, |j|/J, band.

    The band entry is k², k the least time dilation that brings a_k within libfranka's
    acceleration band a_k ≤ r (V − v_{k−1}), r = J / A, and its mirror (module docstring;
    :func:`_band_dilation`): ≤ 1 within it (a_k ≤ A is the acceleration ratio's).
    Computed joint by joint along time, each joint's differences (N + 2,) reused for the
    next: a (7,) limit broadcast along the short axis of (N + 1, 7) arrays, or a reduction
    along either axis of them, is an order of magnitude slower in NumPy, and (N + 1, 7)
    temporaries come from fresh pages, (N + 1,) ones from the heap.
    """
    ratios = np.zeros((4, len(q)))
    v = np.zeros(len(q) + 1)  # v_{−1} … v_N
    a = np.zeros(len(q) + 1)  # a_{−1} … a_N
    work = np.empty(len(q))
    for joint in range(q.shape[1]):
        x = q[:, joint]
        np.subtract(x[1:], x[:-1], out=v[2:])
        v[2:] /= dt
        np.subtract(v[1:], v[:-1], out=a[1:])
        a[1:] /= dt
        np.subtract(a[1:], a[:-1], out=work)
        work /= dt
        V, A, J = v_max[joint], a_max[joint], j_max[joint]
        np.maximum(ratios[2], np.divide(np.abs(work, out=work), J, out=work), out=ratios[2])
        np.maximum(ratios[3], _band_dilation(a[1:], v[:-1], J / A, V), out=ratios[3])
        np.maximum(ratios[0], np.divide(np.abs(v[1:], out=work), V, out=work), out=ratios[0])
        np.maximum(ratios[1], np.divide(np.abs(a[1:], out=work), A, out=work), out=ratios[1])
    return tuple(ratios)


def _band_dilation(a: np.ndarray, v_prev: np.ndarray, rate: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """Return k² (N + 1,), k ≥ 0 the least dilation that brings a_k within the band, per sample of a joint.

    The band is a_k ≤ r (V − v_{k−1}) and its mirror −a_k ≤ r (V + v_{k−1}). A dilation
    t → k t scales a_k by 1/k² and v_{k−1} by 1/k, so for a_k > 0 the band holds from the
    positive root of r V k² − r v_{k−1} k − a_k = 0 on, and for a_k < 0 the mirror's, the
    same root with (−a_k, −v_{k−1}): with σ = sign a_k,
    k = (r σ v_{k−1} + √((r σ v_{k−1})² + 4 r V |a_k|)) / (2 r V), 0 where a_k = 0 (the band
    holds for any k ≥ |v_{k−1}| / V, the velocity ratio's). k ≤ 1 within the band. Its
    square is the band entry of :func:`_stream_ratios`, so that √ of it is the dilation the
    repair needs: held out (A / J up to 2.4 s, r V ~ 0.3 rad/s² ≪ A = 24), an excess 0.1
    rad/s² over the band is 1.004 relative to A, and 30 dilations by √1.004 did not remove it.
    """
    rv = rate * v_max
    sign = np.sign(a)
    size = np.multiply(a, sign)  # |a_k|
    size *= 4.0 * rv
    root = np.multiply(v_prev, sign, out=sign)  # σ v_{k−1}
    root *= rate
    k = np.multiply(root, root)
    k += size
    np.sqrt(k, out=k)
    k += root
    k /= 2.0 * rv
    return np.square(k, out=k)


def _knot_states(t: np.ndarray, q: np.ndarray) -> KnotStates:
    """Return the clamped C² cubic spline through the samples (q̇ = 0 at both ends) as knot states.

    On the uniform step h its second derivatives M_k at the samples solve the tridiagonal
    system M_{k−1} + 4 M_k + M_{k+1} = 6 (q_{k+1} − 2 q_k + q_{k−1}) / h², with the clamped
    ends 2 M_0 + M_1 = 6 (q_1 − q_0) / h² and M_{N−1} + 2 M_N = −6 (q_N − q_{N−1}) / h²;
    then on step k the jerk is u_k = (M_{k+1} − M_k) / h and q̇_k = (q_{k+1} − q_k) / h −
    h (2 M_k + M_{k+1}) / 6. Returns q, q̇, q̈ = M (N + 1, n) and the jerks (N, n).
    """
    from scipy.linalg import solve_banded

    h = float(t[1] - t[0])
    steps = np.diff(q, axis=0) / h  # (q_{k+1} − q_k) / h
    rhs = np.empty_like(q)
    rhs[0] = steps[0]
    rhs[1:-1] = np.diff(steps, axis=0)
    rhs[-1] = -steps[-1]
    rhs *= 6.0 / h
    bands = np.empty((3, len(q)))
    bands[0], bands[1], bands[2] = 1.0, 4.0, 1.0
    bands[1, [0, -1]] = 2.0
    M = solve_banded((1, 1), bands, rhs, overwrite_b=True, check_finite=False)
    qd = np.empty_like(q)
    qd[:-1] = steps - h * (2.0 * M[:-1] + M[1:]) / 6.0
    qd[-1] = 0.0
    return KnotStates(q=q, qd=qd, qdd=M, jerk=np.diff(M, axis=0) / h, duration=float(t[-1]))


def _polynomial_ratios(knots: KnotStates, dt: float, v_max, a_max, j_max, limits):
    """Return the spline's exact ratios per step (N,) (largest over the joints) and its position excess.

    The ratios |q̇|/V, |q̈|/A, |q⃛|/J, each the largest over the step.

    On each step the jerk u is constant, the acceleration linear (its extrema at the
    ends), the velocity q̇ + q̈ τ + u τ²/2 quadratic (its extrema at the ends or at
    τ* = −q̈/u inside the step, where it is q̇ − q̈²/(2u)). The position excess [rad] is the
    largest of the steps' exact ranges (:func:`cubic_range`) beyond the position limits,
    on the steps whose samples come within a step's travel of one (None without limits).
    """
    ratio_v, ratio_a, ratio_j = np.zeros((3, len(knots.jerk)))
    near = np.zeros(len(knots.jerk), dtype=bool)
    q = knots.q
    for joint in range(q.shape[1]):  # joint by joint along time, as _stream_ratios
        qd, qdd, u = knots.qd[:, joint], knots.qdd[:, joint], knots.jerk[:, joint]
        speed = np.maximum(np.abs(qd[:-1]), np.abs(qd[1:]))
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = -qdd[:-1] / u
            vertex = np.where((tau > 0.0) & (tau < dt), np.abs(qd[:-1] - qdd[:-1] * tau / 2.0), 0.0)
        np.maximum(ratio_v, np.maximum(speed, vertex) / v_max[joint], out=ratio_v)
        np.maximum(ratio_a, np.maximum(np.abs(qdd[:-1]), np.abs(qdd[1:])) / a_max[joint], out=ratio_a)
        np.maximum(ratio_j, np.abs(u) / j_max[joint], out=ratio_j)
        if limits is not None:
            reach = (speed + (np.abs(qdd[:-1]) + np.abs(u) * dt) * dt) * dt  # |q(τ) − q_k| on the step
            near |= (q[:-1, joint] + reach > limits[1][joint]) | (q[:-1, joint] - reach < limits[0][joint])
    excess = None
    per_step = np.zeros(len(knots.jerk))  # [rad] each step's excess beyond the limits (≥ 0)
    if limits is not None:
        excess = float(max(np.max(q - limits[1]), np.max(limits[0] - q)))
        if near.any():
            low, high = cubic_range(
                q[:-1][near], knots.qd[:-1][near], knots.qdd[:-1][near], knots.jerk[near], dt
            )
            beyond = np.maximum(np.max(high - limits[1], axis=1), np.max(limits[0] - low, axis=1))
            per_step[near] = np.maximum(beyond, 0.0)
            excess = max(excess, float(np.max(beyond)))
    return ratio_v, ratio_a, ratio_j, excess, per_step


def _speed_limit_curve(spline, grid: np.ndarray, v_max, a_max, j_max, dt: float) -> np.ndarray:
    """Return the largest ṡ² (M,) at each gridpoint allowed by the limits and the path's curvature jerk.

    The minimum of three bounds, per gridpoint s (q' = dq/ds, q'' , q‴ of the path):

    * velocity: q'_j² ṡ² ≤ V_j², so ṡ² ≤ V_j² / q'_j²;
    * acceleration: some s̈ = u must satisfy |q'_j u + q''_j ṡ²| ≤ A_j for every joint.
      Each joint bounds u to an interval [(−A_j − q''_j x)/q'_j, (A_j − q''_j x)/q'_j]
      (ordered by the sign of q'_j; x = ṡ²); they intersect iff every lower end is below
      every upper end, for each pair (j, k): D_jk x ≥ −(A_j |q'_k| + A_k |q'_j|) with
      D_jk = q''_j σ_j |q'_k| − q''_k σ_k |q'_j|, σ = sign q' (the pair's inequality
      multiplied by |q'_j q'_k| ≥ 0; with q'_j = 0 it is |q''_j| x ≤ A_j). So ṡ² ≤
      min over D_jk < 0 of (A_j |q'_k| + A_k |q'_j|) / (−D_jk): the maximum velocity curve;
    * jerk: ṡ³ |q‴_j| ≤ θ J_j (q‴ constant on each spline piece: the larger of the two at
      a knot), so ṡ² ≤ (θ J_j / |q‴_j|)^(2/3);
    * a jump of the path's q'' at a knot (a piece limited to the position limits is only
      C¹ there): the joint acceleration jumps by Δq''_j ṡ² as the motion passes it, which
      the controller sees as a jerk of about Δq''_j ṡ² / dt, so ṡ² ≤ θ_jump J_j dt /
      |Δq''_j| at the gridpoints on such a knot (θ_jump = _THETA_JUMP).
    """
    _, dq, ddq = _spline_derivatives(spline, grid)
    c3 = spline.cspl.c[0]
    breaks = spline.cspl.x
    d3 = 6.0 * np.maximum(np.abs(c3[_piece(breaks, grid)]), np.abs(c3[_piece(breaks, grid, "left")]))
    size = np.abs(dq)
    signed = ddq * np.where(dq < 0.0, -1.0, 1.0)
    D = signed[:, :, None] * size[:, None, :] - signed[:, None, :] * size[:, :, None]
    room = a_max[:, None] * size[:, None, :] + a_max[None, :] * size[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        x_acc = np.where(D < 0.0, room / -D, np.inf).min(axis=(1, 2))
        x_vel = np.min(np.where(size > 0.0, v_max**2 / size**2, np.inf), axis=1)
        x_jerk = np.min(np.where(d3 > 0.0, (_THETA * j_max / d3) ** (2.0 / 3.0), np.inf), axis=1)
    x = np.minimum(np.minimum(x_acc, x_vel), x_jerk)
    on_knot = np.isin(grid, breaks[1:-1])
    if on_knot.any():
        g = grid[on_knot]
        jump = np.abs(
            _spline_derivatives(spline, g, side="right")[2] - _spline_derivatives(spline, g, side="left")[2]
        )
        with np.errstate(divide="ignore"):
            x_jump = np.min(np.where(jump > 0.0, _THETA_JUMP * j_max * dt / jump, np.inf), axis=1)
        x[on_knot] = np.minimum(x[on_knot], x_jump)
    return np.where(np.isfinite(x), np.minimum(x, _BIG), _BIG)


def _spread(grid: np.ndarray, x: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Return y_i = min { x_k : |s_i − s_k| ≤ reach_k } (M,): each gridpoint's cap spread over its reach.

    A point without a cap (x ≥ _BIG) reaches nothing. O(M R), R the most gridpoints a
    reach covers.
    """
    reach = np.where(x < _BIG, reach, 0.0)
    y = x.copy()
    for offset in range(1, len(grid)):
        gap = grid[offset:] - grid[:-offset]
        forward = gap <= reach[:-offset]  # point i reaches i + offset
        backward = gap <= reach[offset:]  # point i + offset reaches i
        if not (forward.any() or backward.any()):
            break
        y[offset:] = np.where(forward, np.minimum(y[offset:], x[:-offset]), y[offset:])
        y[:-offset] = np.where(backward, np.minimum(y[:-offset], x[offset:]), y[:-offset])
    return y


def _stream(path: _GeometricPath, timing: _Timing, w: float, dilation: float, dt: float):
    """Return the samples t (N + 1,) [s], σ (N + 1,) and q (N + 1, n) [rad] of the smoothed timing.

    t_k = k dt; σ_k the moving average (:func:`_moving_average`, _AVERAGE samples) of the
    smoothed timing :meth:`_Timing.smoothed` at t_k / dilation; q_k = q(σ_k), the start
    and the goal exactly where σ is 0 or 1. N = ⌈dilation (T + w) / dt⌉ + _AVERAGE − 1 +
    _HOLD: the motion, the average's delay and the hold at the goal (σ = 1 exactly from
    the first sample after the end of the smoothed timing on).
    """
    end = math.ceil(dilation * (timing.T + w) / dt)  # the first sample at rest at the goal
    steps = end + _AVERAGE - 1 + _HOLD
    check_samples(steps * dt, "retimed path", dt=dt)
    t = np.arange(steps + 1) * dt
    smoothed = timing.smoothed(t / dilation, w)
    smoothed[end:] = 1.0
    sigma = _moving_average(smoothed, _AVERAGE)
    q = path.spline.cspl(sigma)
    q[sigma <= 0.0] = path.Q[0]
    q[sigma >= 1.0] = path.Q[-1]
    return t, sigma, q


def _moving_average(x: np.ndarray, m: int) -> np.ndarray:
    """Return y_k = (x_k + x_{k−1} + … + x_{k−m+1}) / m (N,), x_{<0} = x_0."""
    padded = np.concatenate([np.full(m - 1, x[0]), x])
    total = np.zeros(len(x))
    for i in range(m):
        total += padded[i : i + len(x)]
    return total / m


class _Timing:
    """TOPP-RA's timing s(t) on its grid and its exact moving average σ(t) over a window w.

    Segment i of the grid (s_i, ṡ_i): Δt_i = 2Δs_i / (ṡ_i + ṡ_{i+1}), s̈_i = (ṡ_{i+1}² −
    ṡ_i²) / (2Δs_i), s(t_i + τ) = s_i + ṡ_i τ + s̈_i τ²/2, and its integral over the segment
    I_i = s_i Δt_i + ṡ_i Δt_i²/2 + s̈_i Δt_i³/6. The prefix sums P_i = Σ_{m<i} I_m are kept
    with their rounding errors (TwoSum of each addition, summed apart), so that the window
    integral P(t) − P(t − w), a difference of two nearby large sums, is exact to the
    rounding of the window's own terms.
    """

    def __init__(self, grid: np.ndarray, sd: np.ndarray):
        ds = np.diff(grid)
        self.s, self.sd = grid, sd
        self.sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
        steps = _segment_steps(grid, sd)
        self.t = np.concatenate([[0.0], np.cumsum(steps)])
        self.T = float(self.t[-1])
        pieces = grid[:-1] * steps + sd[:-1] * steps**2 / 2.0 + self.sdd * steps**3 / 6.0
        total = np.cumsum(pieces)
        before = np.concatenate([[0.0], total[:-1]])
        back = total - before
        error = (before - (total - back)) + (pieces - back)  # TwoSum: before + pieces = total + error
        self.high = np.concatenate([[0.0], total])
        self.low = np.concatenate([[0.0], np.cumsum(error)])

    def _integral(self, u: np.ndarray):
        """Return ∫_0^u s as (prefix high part, prefix low part, local part) (M,) each; u ∈ [0, T]."""
        i = np.clip(np.searchsorted(self.t, u, side="right") - 1, 0, len(self.sdd) - 1)
        tau = u - self.t[i]
        local = ((self.sdd[i] * tau / 6.0 + self.sd[i] / 2.0) * tau + self.s[i]) * tau
        return self.high[i], self.low[i], local

    def smoothed(self, u: np.ndarray, w: float) -> np.ndarray:
        """Return σ(u) = (1/w) ∫_{u−w}^{u} s (M,) ∈ [0, 1] (s = 0 before 0, 1 after T)."""
        T = self.T
        a = np.clip(u - w, 0.0, T)
        b = np.clip(u, 0.0, T)
        ha, la, ca = self._integral(a)
        hb, lb, cb = self._integral(b)
        inside = ((hb - ha) + (lb - la)) + (cb - ca)
        after = np.maximum(u - T, 0.0) - np.maximum(u - w - T, 0.0)  # the window's part after T (s = 1)
        return np.clip((inside + after) / w, 0.0, 1.0)


def _excess_factors(ratios: tuple[np.ndarray, ...], *, band_speed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Return per sample (N + 1,) the speed and acceleration factors its excess asks for (1 where within).

    A sample exceeds where a ratio r_v, r_a, r_j (N + 1,) (the largest over the joints) is
    above 1 − _MARGIN, or the band entry b above 1. The speed factor f_s = _CAP_SHRINK
    min(1/r_v², r_j^(−2/3)) lowers the speed cap there (ṡ² → f_s ṡ² scales q̇ by about
    √f_s and the curvature's jerk q‴ṡ³ by f_s^(3/2)); the acceleration factor f_a =
    _CAP_SHRINK min(1/r_a, 1/b) lowers TOPP-RA's acceleration limits there (a lower
    speed would put a new dip into the timing, whose smoothing errs again). With
    ``band_speed`` (TOPP-RA keeps to the band: :func:`jerk_limited`) a band excess lowers
    the speed cap too, by _CAP_SHRINK / b: at the end of a ramp into the velocity limit the
    smoothed acceleration falls linearly and the room V − |v| quadratically, which no lower
    acceleration mends (held out: 30 of 40 random FR3 walks at A / J = 41 ms ended in
    uniform dilations, none with it).
    """
    rv, ra, rj, band = ratios
    with np.errstate(divide="ignore"):
        speed = _CAP_SHRINK * np.minimum(1.0 / rv**2, rj ** (-2.0 / 3.0))
        accel = _CAP_SHRINK * np.minimum(1.0 / ra, 1.0 / band)
        if band_speed:
            speed = np.minimum(speed, _CAP_SHRINK / band)
    speed_over = (np.maximum(rv, rj) > 1.0 - _MARGIN) | ((band > 1.0) & band_speed)
    accel_over = (ra > 1.0 - _MARGIN) | (band > 1.0)
    return np.where(speed_over, np.minimum(speed, _CAP_SHRINK), 1.0), np.where(
        accel_over, np.minimum(accel, _CAP_SHRINK), 1.0
    )


def jerk_limited(path: _GeometricPath, *, v_max, a_max, j_max, dt: float, limits, arm) -> Trajectory:
    """Return the jerk-limited retiming of a checked path (module docstring), sampled exactly every dt.

    Called by :func:`planner.timing.retime` with ``j_max`` after it has checked every
    argument: ``path`` its geometric path, the limits (n,) [rad/s, rad/s², rad/s³],
    ``dt`` [s], ``limits`` the position limits or None, ``arm`` the Arm or None.
    """
    spline = path.spline
    start = time.perf_counter()
    w = 2.0 * float(np.max(a_max / j_max)) * _WIDTH
    window = w + (_AVERAGE - 1) * dt  # the smoothing's whole reach in time
    margin = a_max**2 / (j_max * v_max)  # A² / (J V) per joint
    band_limits = None
    if _BAND * np.max(margin) > _BAND_FROM:  # long ramps: the band in TOPP-RA, a small margin
        band_limits = (v_max, _BAND_RATE * j_max / a_max)
    v_topp = v_max * np.maximum(1.0 - (_BAND if band_limits is None else _BAND_MARGIN) * margin, _MIN_BETA)
    a_topp = a_max * _ALPHA

    def speed_cap(grid):
        x = _speed_limit_curve(spline, grid, v_topp, a_topp, j_max, dt)
        return _spread(grid, x, _SPREAD * window * np.sqrt(x))

    # the grid _solve chose, its timing and the speed cap and local acceleration factors (of
    # a_topp) it was solved under, which the repairs below lower further
    grid, sd, overshoot, solves, cap, alpha = _solve(
        spline, path.grid, v_topp, a_topp, cap=speed_cap, band=band_limits
    )

    def solve(cap, alpha):
        """TOPP-RA under ``cap`` and α a_topp on the grid, its overshoot between gridpoints dilated away."""
        sd = _solve_once(spline, grid, _limits(v_topp, a_topp, cap, alpha, band_limits))
        overshoot = _segment_errors(spline, grid, sd, v_topp, a_topp).ratios
        return sd / max(1.0, float(np.max(overshoot)) * (1.0 + 1e-4))

    sd = sd / max(1.0, float(np.max(overshoot)) * (1.0 + 1e-4))  # its overshoot between gridpoints
    dilation = 1.0
    for rounds in range(1, _CAP_ROUNDS + _DILATIONS + 2):
        t, sigma, q = _stream(path, _Timing(grid, sd), w, dilation, dt)
        ratios, checked = _checked(t, q, v_max, a_max, j_max, limits, band_speed=band_limits is not None)
        speed, accel = _excess_factors(ratios, band_speed=band_limits is not None)
        if checked is not None and np.all(speed == 1.0) and np.all(accel == 1.0):
            knots, spline_excess = checked
            rv, ra, rj, _ = (float(np.max(r)) for r in ratios)
            info = RetimeInfo(
                status="solved",
                iterations=solves,
                duration=float(t[-1]),
                peak_jerk=float(np.max(np.abs(knots.jerk))),
                velocity_ratio=rv,
                acceleration_ratio=ra,
                solves=solves,
                rounds=rounds,
                time_dilation=dilation,
                gridpoints=len(grid),
                limited_pieces=path.limited_pieces,
                position_excess=_position_excess(q, limits),
                jerk_ratio=rj,
                smoothing_width=w,
                spline_position_excess=spline_excess,
                solve_time=time.perf_counter() - start,
                solver="toppra",
            )
            return Trajectory(t, q, qd=knots.qd, qdd=knots.qdd, arm=arm, info=info, cubic=knots)
        if rounds <= _CAP_ROUNDS:
            reach = math.ceil(_SPREAD * window * dilation / dt) + 1
            f_speed = _grid_factors(grid, sigma, speed, reach=reach)
            cap = np.where(f_speed < 1.0, np.minimum(cap, sd**2 * f_speed), cap)
            alpha = alpha * _grid_factors(grid, sigma, accel, reach=reach)
            sd = solve(cap, alpha)
            solves += 1
        else:
            rv, ra, rj, band = (float(np.max(r)) for r in ratios)
            dilation *= max(rv, math.sqrt(ra), rj ** (1.0 / 3.0), math.sqrt(band), 1.0 + 1e-4) * (
                1.0 + _MARGIN
            )
    worst = max(float(np.max(r)) for r in ratios)
    raise NotConverged(
        f"the jerk-limited stream still exceeds its limits after {_CAP_ROUNDS} speed caps and "
        f"{_DILATIONS} dilations (worst ratio {worst:.6f}); use fewer, smoother waypoints",
        status="limits_violated",
        solver="toppra",
    )


def _checked(t: np.ndarray, q: np.ndarray, v_max, a_max, j_max, limits, *, band_speed: bool):
    """Check a stream: return its ratios (N + 1,) ×4 and, when the samples are within, (knots, excess).

    The samples first (:func:`_stream_ratios`); when they are within, the clamped spline
    through them (:func:`_knot_states`), its ratios folded into the samples' (each step
    charged to both its samples) and its position excess [rad] beyond the limits (≥ 0;
    None without limits). Where that exceeds _SPLINE_POSITION_TOL (the spline's interpolation
    error, ~J dt³ / 1000, where the path touches a limit; it scales with the speed cubed), the
    step's excess over the tolerance is charged as a jerk ratio and the stream is not within.
    """
    dt = float(t[1] - t[0])
    ratios = _stream_ratios(q, dt, v_max, a_max, j_max)
    if any(np.any(f < 1.0) for f in _excess_factors(ratios, band_speed=band_speed)):
        return ratios, None
    knots = _knot_states(t, q)
    *steps, excess, per_step = _polynomial_ratios(knots, dt, v_max, a_max, j_max, limits)
    over = excess is not None and excess > _SPLINE_POSITION_TOL
    if over:
        # the spline's interpolation error where the path touches a limit, ~ J dt³ / 1000 (at
        # dt = 4 ms, 1–4 µrad on 3 of 117 random walks clipped to the limits): it scales with
        # the speed cubed, so it is charged as a jerk excess (e/tol)·(1 + 10⁻³), which lowers
        # the speed there (or dilates) as a jerk excess would
        steps[2] = np.maximum(steps[2], per_step / _SPLINE_POSITION_TOL * (1.0 + 1e-3))
    folded = []
    for r, p in zip(ratios[:3], steps, strict=True):
        r = r.copy()
        r[:-1] = np.maximum(r[:-1], p)
        r[1:] = np.maximum(r[1:], p)
        folded.append(r)
    if over:
        return (*folded, ratios[3]), None
    return (*folded, ratios[3]), (knots, None if excess is None else max(excess, 0.0))


def _grid_factors(grid: np.ndarray, sigma: np.ndarray, factor: np.ndarray, *, reach: int) -> np.ndarray:
    """Return per gridpoint (M,) the smallest factor of the samples that bear on it.

    Those within ``reach`` samples of where the smoothed timing σ passes gridpoint i, and
    those whose σ lies on one of the two grid segments at gridpoint i.
    """
    from scipy.ndimage import minimum_filter1d

    near = minimum_filter1d(factor, size=2 * reach + 1, mode="nearest")
    k = np.clip(np.searchsorted(sigma, grid), 1, len(sigma) - 1)
    f = np.minimum(near[k - 1], near[k])
    on_segment = np.ones(len(grid) - 1)
    segment = np.clip(np.searchsorted(grid, sigma, side="right") - 1, 0, len(grid) - 2)
    np.minimum.at(on_segment, segment, factor)
    f[:-1] = np.minimum(f[:-1], on_segment)
    f[1:] = np.minimum(f[1:], on_segment)
    return f
