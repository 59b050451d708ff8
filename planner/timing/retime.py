"""Time-optimal retiming of a joint path under velocity and acceleration limits (TOPP-RA).

The geometric path q(s) is the cubic spline through the waypoints (``toppra.
SplineInterpolator``, s the cumulative chord length in joint space). TOPP-RA (Pham &
Pham 2018) finds the fastest rest-to-rest s(t) with, per joint j,

    |q̇_j| = |q'_j(s) ṡ| ≤ v_max,j,    |q̈_j| = |q'_j(s) s̈ + q''_j(s) ṡ²| ≤ a_max,j,

imposed at the gridpoints only, so the time-parametrized output overshoots between
them. :func:`retime` solves once on a grid of ≥ 120 points (TOPP-RA's cost is linear in
them) and evaluates the solution exactly (constant path acceleration on each grid
segment, as toppra's ``ParametrizeConstAccel``). An overshoot r_v = max |q̇_j|/v_max,j,
r_a = max |q̈_j|/a_max,j > 1 (predicted at 16 path points per segment, then checked on
every returned sample) is removed by a uniform time dilation t → k t,
k = max(r_v, √r_a)·(1 + 10⁻³): ṡ → ṡ/k and s̈ → s̈/k² on every segment scale every q̇ by
1/k and every q̈ by 1/k² exactly, so the dilated profile is within the limits wherever
the solved one overshot by at most r. The samples are verified again and dilated again
if needed, until both limits hold to 0.5 %. A predicted k > 1.03 first re-solves once
on a grid 4× as fine (the overshoot shrinks with the segment length). The price is a
duration k × the grid optimum's (k ≈ 1.02 on 10 random waypoints; k = 1 on straight
joint-space paths, where q'' = 0 and nothing overshoots), against re-solving with
globally tightened limits (two solves, and about as long a duration: 7.52 s against
7.44 s in ``benchmarks/trajopt.py``).
"""

from __future__ import annotations

import functools
import time

import numpy as np

from planner._checks import as_matrix, as_vector
from planner.errors import InfeasibleProblem, InvalidInput, NotConverged
from planner.trajectory import Trajectory

__all__ = ["retime"]

_TOL = 0.005
_ROUNDS = 8
_GRID = 120
_RESOLVE = 1.03


def _waypoints(path) -> np.ndarray:
    Q = path.q if isinstance(path, Trajectory) else as_matrix(path, (-1, -1), "path")
    if Q.shape[0] < 2:
        raise InvalidInput("path needs at least two waypoints (K, n)")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(Q, axis=0), axis=1) > 1e-12])
    Q = Q[keep]
    if Q.shape[0] < 2:
        raise InvalidInput("path does not move: every waypoint is the same configuration")
    return Q


def _limit(value, n: int, name: str) -> np.ndarray:
    arr = np.full(n, float(value)) if np.ndim(value) == 0 else value
    arr = as_vector(arr, n, name)
    if np.any(arr <= 0):
        raise InvalidInput(f"{name} must be positive (a scalar or one value per joint), got {arr.tolist()}")
    return arr


def _spline_derivatives(spline, s: np.ndarray):
    """q(s), q'(s), q''(s) (M, n) of toppra's cubic spline in one pass over its pieces
    (scipy ``CubicSpline`` coefficients c (4, pieces, n), local variable σ = s − x_i)."""
    cs = spline.cspl
    i = np.clip(np.searchsorted(cs.x, s, side="right") - 1, 0, len(cs.x) - 2)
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
    T / round(T / dt).
    """
    ds = np.diff(grid)
    sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    t_grid = np.concatenate([[0.0], np.cumsum(2.0 * ds / (sd[:-1] + sd[1:]))])
    T = t_grid[-1]
    t = np.linspace(0.0, T, max(int(round(T / dt)), 2) + 1)
    i = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(ds) - 1)
    tau = t - t_grid[i]
    s_dot = sd[i] + sdd[i] * tau
    s = np.clip(grid[i] + sd[i] * tau + sdd[i] * tau**2 / 2, 0.0, 1.0)
    q, dq, ddq = _spline_derivatives(spline, s)
    qd = dq * s_dot[:, None]
    qdd = dq * sdd[i][:, None] + ddq * (s_dot**2)[:, None]
    return t, q, qd, qdd


def _peak_ratios(spline, grid: np.ndarray, sd: np.ndarray, v_max, a_max, points: int = 16):
    """Peak |q̇_j| / v_max,j and |q̈_j| / a_max,j of the constant-path-acceleration timing,
    evaluated at ``points`` equally spaced path positions per grid segment (ends included):
    there ṡ² = ṡ_i² + 2 s̈_i (s − s_i) is linear in s, q̇ = q'(s) ṡ, q̈ = q'(s) s̈_i + q''(s) ṡ²."""
    ds = np.diff(grid)
    sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    frac = np.linspace(0.0, 1.0, points)
    s = (grid[:-1, None] + ds[:, None] * frac).ravel()
    x = np.maximum((sd[:-1, None] ** 2 + 2.0 * (sdd * ds)[:, None] * frac).ravel(), 0.0)
    _, dq, ddq = _spline_derivatives(spline, s)
    qd = dq * np.sqrt(x)[:, None]
    qdd = dq * np.repeat(sdd, points)[:, None] + ddq * x[:, None]
    return float(np.max(np.abs(qd) / v_max)), float(np.max(np.abs(qdd) / a_max))


@functools.lru_cache(maxsize=32)
def _constraints(v_max: tuple, a_max: tuple):
    """toppra's joint velocity and acceleration constraints (stateless, reused per limits)."""
    import toppra.constraint as constraint

    return (
        constraint.JointVelocityConstraint(np.column_stack([-np.array(v_max), np.array(v_max)])),
        constraint.JointAccelerationConstraint(np.column_stack([-np.array(a_max), np.array(a_max)])),
    )


def retime(path, *, v_max, a_max, dt: float = 1e-3, arm=None) -> Trajectory:
    """Fastest rest-to-rest timing of ``path`` within the limits, sampled every ≈ dt.

    Parameters
    ----------
    path : array (K, n) or Trajectory
        Waypoints [rad] (a Trajectory's ``q``); repeated consecutive waypoints are dropped.
    v_max, a_max : float or array (n,)
        Joint velocity [rad/s] and acceleration [rad/s²] limits.
    dt : float
        Sample step [s]; the step used is T / round(T / dt) so the grid is uniform.
    arm : Arm, optional
        Fills the hand positions ``x`` of the result.

    Returns
    -------
    Trajectory
        q, q̇, q̈ from the retimed spline; ``info``: duration [s], peak_jerk [rad/s³]
        (max over joints of |Δq̈| / dt on the samples), velocity_ratio and
        acceleration_ratio (max |q̇_j| / v_max,j and |q̈_j| / a_max,j, ≤ 1.005), rounds
        (verifications on the samples), solves (TOPP-RA), time_dilation k (≥ 1, the
        duration over the grid optimum's), gridpoints, solve_time [s].

    Raises
    ------
    InvalidInput
        Bad shapes, non-positive limits or dt, a path that does not move.
    InfeasibleProblem
        TOPP-RA found no feasible parametrization.
    NotConverged
        The limits still did not hold to 0.5 % after the corrections.
    """
    import toppra as ta
    import toppra.algorithm as algo

    Q = _waypoints(path)
    n = Q.shape[1]
    v_max, a_max = _limit(v_max, n, "v_max"), _limit(a_max, n, "a_max")
    if isinstance(dt, (str, bytes)) or np.ndim(dt) != 0 or not (np.isfinite(float(dt)) and dt > 0):
        raise InvalidInput(f"dt must be a positive number of seconds, got {dt!r}")
    if arm is not None and arm.n != n:
        raise InvalidInput(f"arm has {arm.n} joints but the path has {n}")
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    ss /= ss[-1]
    spline = ta.SplineInterpolator(ss, Q)
    points = min(max(_GRID, 10 * Q.shape[0]), 1000)
    start = time.perf_counter()
    solves = 0
    while True:
        solves += 1
        grid = np.linspace(0.0, 1.0, points + 1)
        instance = algo.TOPPRA(list(_constraints(tuple(v_max), tuple(a_max))), spline, gridpoints=grid)
        _, sd, _ = instance.compute_parameterization(0.0, 0.0)
        if sd is None or not np.all(np.isfinite(sd)):
            raise InfeasibleProblem(
                "TOPP-RA found no feasible time parametrization of the path under these limits",
                status="infeasible",
                solver="toppra",
            )
        sd = np.maximum(sd, 0.0)
        # predicted overshoot (16 path points per segment): dilate before the dense sampling
        ratio_v, ratio_a = _peak_ratios(spline, grid, sd, v_max, a_max)
        dilation = max(1.0, max(ratio_v, np.sqrt(ratio_a)) * 1.001)
        if dilation <= _RESOLVE or points >= 4 * _GRID:
            break
        points *= 4  # a large dilation: one more solve on a grid 4× as fine (overshoot ∝ Δs)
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
    q[0], q[-1] = Q[0], Q[-1]
    h = t[1] - t[0]
    info = {
        "duration": T,
        "peak_jerk": float(np.max(np.abs(np.diff(qdd, axis=0)) / h)),
        "velocity_ratio": ratio_v,
        "acceleration_ratio": ratio_a,
        "solves": solves,
        "rounds": rounds,
        "time_dilation": dilation,
        "gridpoints": len(grid),
        "solve_time": time.perf_counter() - start,
        "solver": "toppra",
    }
    return Trajectory(t, q, qd=qd, qdd=qdd, arm=arm, info=info)
