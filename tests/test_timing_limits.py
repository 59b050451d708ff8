"""retime keeps paths that rest on a joint limit within it (issue 10 item 4).

A VITE rollout that saturates at a limit stays there for many samples; the cubic spline
through such waypoints overshoots the limit between them (by ~1e-4 rad). The retimed
samples must stay within the limits (to 1e-12 rad), keep the velocity and acceleration
limits (0.5 %) and follow the waypoints' path. Checked against independent truths: a
scipy spline densely sampled (the overshoot the fix removes: the tests can fail), finite
differences of the samples, and the distance of the samples to the waypoints' polyline.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import planner as pl
from planner.control import MultiReferential
from planner.errors import InvalidInput
from planner.timing import retime

TOL = 0.005  # the documented velocity / acceleration tolerance of retime
HOAP2_Q0, HOAP2_NECK = [60.0, 40.0, 60.0, 90.0], [-0.01, 0.072, 0.12]  # hoap2_behind_neck.toml
ARMAR_Q0, ARMAR_NEAR = [0.0, 45.0, -90.0, 60.0, 90.0, 0.0, 0.0], [0.249, 0.133, -0.010]  # armar_near_limits


def _chord(Q):
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    return ss / ss[-1]


def _spline_excess(Q, lower, upper, points=200):
    """How far the plain not-a-knot spline through Q leaves [lower, upper], densely sampled."""
    ss = _chord(Q)
    s = np.concatenate([np.linspace(a, b, points) for a, b in zip(ss[:-1], ss[1:], strict=True)])
    q = CubicSpline(ss, Q)(s)
    return float(max(np.max(q - upper), np.max(lower - q)))


def _polyline_distance(q, Q):
    """Largest distance [rad] of the samples q (M, n) to the polyline through Q (K, n)."""
    a, b = Q[:-1], Q[1:]
    d = b - a
    w = np.clip(np.einsum("mkn,kn->mk", q[:, None] - a[None], d) / np.sum(d * d, axis=1), 0.0, 1.0)
    nearest = a[None] + w[..., None] * d[None]
    return float(np.max(np.min(np.linalg.norm(q[:, None] - nearest, axis=2), axis=1)))


def _check(timed, Q, lower, upper, v_max, a_max, *, path_tol):
    v_max, a_max = np.broadcast_to(v_max, Q.shape[1:]), np.broadcast_to(a_max, Q.shape[1:])
    assert np.all(timed.q <= upper + 1e-12) and np.all(timed.q >= lower - 1e-12)
    assert timed.info["position_excess"] <= 1e-12
    dt = timed.t[1] - timed.t[0]
    qd_fd = np.diff(timed.q, axis=0) / dt
    qdd_fd = np.diff(qd_fd, axis=0) / dt
    assert np.all(np.max(np.abs(timed.qd), axis=0) <= v_max * (1 + TOL))
    assert np.all(np.max(np.abs(timed.qdd), axis=0) <= a_max * (1 + TOL))
    assert np.all(np.max(np.abs(qd_fd), axis=0) <= v_max * (1 + TOL))
    assert np.all(np.max(np.abs(qdd_fd), axis=0) <= a_max * (1 + 2 * TOL))
    # the path's shape: every waypoint is passed (to the sample spacing), and no sample
    # strays from the waypoints' polyline
    for w in Q:
        assert np.min(np.max(np.abs(timed.q - w), axis=1)) <= np.max(v_max) * dt
    assert _polyline_distance(timed.q, Q) <= path_tol
    np.testing.assert_array_equal(timed.q[[0, -1]], Q[[0, -1]])


def _resting_path(rest: int, *, n_samples=60):
    """Joint 0 rises smoothly onto its upper limit 1.0, rests there for `rest` samples and leaves again.

    It is clipped as a saturating rollout is; joints 1, 2 keep moving.
    """
    s = np.linspace(0.0, 1.0, n_samples)
    rise = np.minimum(1.0, 0.6 + 0.9 * np.sin(np.pi * s))
    up = np.flatnonzero(rise >= 1.0)
    mid = (up[0] + up[-1]) // 2
    keep = np.abs(np.arange(n_samples) - mid) <= rest // 2
    q0 = np.where((rise >= 1.0) & ~keep, 1.0 - 1e-3 * np.abs(np.arange(n_samples) - mid), rise)
    q0 = np.minimum(q0, 1.0)
    return np.column_stack([q0, 0.8 * s, 0.3 * np.cos(2 * s)])


@pytest.mark.parametrize("rest", [4, 9, 20])
def test_path_resting_on_a_limit_stays_within_it(rest):
    Q = _resting_path(rest)
    lower, upper = np.full(3, -2.0), np.array([1.0, 2.0, 2.0])
    assert np.sum(Q[:, 0] == 1.0) >= rest  # the path rests on the limit
    assert _spline_excess(Q, lower, upper) > 1e-6  # the plain spline leaves it
    timed = retime(Q, v_max=[1.0, 1.5, 2.0], a_max=[4.0, 5.0, 6.0], lower=lower, upper=upper)
    _check(timed, Q, lower, upper, np.array([1.0, 1.5, 2.0]), np.array([4.0, 5.0, 6.0]), path_tol=5e-3)
    assert timed.info["limited_pieces"] > 0
    assert np.max(timed.q[:, 0]) == 1.0  # it does reach the limit


def test_without_limits_the_spline_is_unchanged():
    """No arm, no limits: the same path as before (the spline's overshoot and all)."""
    Q = _resting_path(9)
    timed = retime(Q, v_max=1.0, a_max=4.0)
    assert timed.info["limited_pieces"] == 0 and timed.info["position_excess"] is None
    assert np.max(timed.q[:, 0]) > 1.0 + 1e-6


@pytest.mark.parametrize(
    ("robot", "mode", "q0_deg", "target", "steps", "v_max", "a_max"),
    [
        ("hoap2", "cartesian", HOAP2_Q0, HOAP2_NECK, 800, 3.0, 20.0),
        ("hoap2", "hybrid", HOAP2_Q0, HOAP2_NECK, 800, 3.0, 20.0),
        ("armar7", "cartesian", ARMAR_Q0, ARMAR_NEAR, 1000, 2.0, 10.0),
    ],
)
def test_saturating_rollouts_retime_within_the_arms_limits(robot, mode, q0_deg, target, steps, v_max, a_max):
    """Real rollouts that run into a limit and stay there; the arm's limits are retime's default.

    The problems are problems/hoap2_behind_neck.toml and armar_near_limits.toml.
    """
    arm = getattr(pl.robots, robot)()
    roll = MultiReferential(arm, mode, dt=0.01).reach(np.radians(q0_deg), np.array(target), steps=steps)
    Q = roll.q
    assert np.sum((Q == arm.lower) | (Q == arm.upper)) >= 10  # rests on a limit
    assert _spline_excess(Q, arm.lower, arm.upper) > 1e-6
    timed = retime(roll, v_max=v_max, a_max=a_max, dt=1e-3, arm=arm)
    _check(timed, Q, arm.lower, arm.upper, v_max, a_max, path_tol=2e-3)
    np.testing.assert_allclose(timed.x, arm.fk_batch(timed.q)[:, :3, 3])


def test_limiting_keeps_every_piece_within_the_limits():
    """_limited_slopes on random walks clipped to a box: each piece's cubic stays within the box.

    Each piece's cubic, densely sampled, is within the box; the pieces it did not touch are the spline's.
    """
    from planner.timing.retime import _limited_slopes

    rng = np.random.default_rng(3)
    for _ in range(20):
        Q = np.clip(np.cumsum(rng.normal(scale=0.3, size=(25, 3)), axis=0), -0.5, 0.5)
        Q = Q[np.concatenate([[True], np.linalg.norm(np.diff(Q, axis=0), axis=1) > 1e-12])]
        ss = _chord(Q)
        spline = CubicSpline(ss, Q)
        c, _ = _limited_slopes(ss, Q, spline, (np.full(3, -0.5), np.full(3, 0.5)))
        sigma = np.linspace(0.0, 1.0, 2001)[:, None, None] * np.diff(ss)[None, :, None]
        q = ((c[0] * sigma + c[1]) * sigma + c[2]) * sigma + c[3]
        assert np.all(q <= 0.5 + 1e-12) and np.all(q >= -0.5 - 1e-12)
        same = np.all(c == spline.c, axis=(0, 2))
        assert np.all(c[:, same] == spline.c[:, same])
        np.testing.assert_allclose(c[3], Q[:-1], atol=0)  # through the waypoints


def test_waypoints_just_outside_are_put_on_the_limit_and_far_outside_refused():
    Q = _resting_path(6)
    upper = np.array([1.0, 2.0, 2.0])
    nudged = Q.copy()
    nudged[Q[:, 0] == 1.0, 0] += 5e-10
    timed = retime(nudged, v_max=1.0, a_max=4.0, upper=upper)
    assert np.all(timed.q <= upper)
    far = Q.copy()
    far[10, 0] = 1.0 + 1e-6
    with pytest.raises(InvalidInput, match="waypoint 10"):
        retime(far, v_max=1.0, a_max=4.0, upper=upper)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(lower=[0.0, 0.0]),
        dict(lower=1.0, upper=0.5),
        dict(upper=np.nan),
        dict(upper="high"),
    ],
)
def test_bad_position_limits(kwargs):
    with pytest.raises(InvalidInput):
        retime(np.array([[0.0, 0.0, 0.0], [0.1, 0.2, 0.3]]), v_max=1.0, a_max=1.0, **kwargs)


def test_a_path_with_repeats_resting_on_both_limits_is_timed_near_its_bang_bang_bound():
    """One joint, 19 waypoints with repeats, its lower and upper limits at the path's extremes.

    Held out (one of the jerk family's limited paths, TOPP-RA alone): q'' jumps at the limited
    knots, toppra saw it from the right only, the refined grids overshot ×2.24 at a knot and the
    last was infeasible: retime raised InfeasibleProblem. Independent bound: the joint stops at
    each reversal, so each monotone stretch of length D takes at least its bang-bang time
    (D/v + v/a, or 2 √(D/a)); the timing is within 15 % above their sum (the spline overshoots
    some reversals, so the bound is not tight: 1.69 s against 1.61 s), and within the limits.
    """
    x = np.array(
        [0.05877124619644514, 0.05877124619644514, -0.02131050811237764, 0.04149107831627025,
         0.04610268426005781, -0.06440779259787496, -0.06440779259787496, -0.06440779259787496,
         -0.10692934428581574, -0.10692934428581574, -0.10692934428581574, -0.27109465582170017,
         -0.08289471421047143, -0.0646657463039287, -0.13112659233593757, -0.13112659233593757,
         -0.21402390691147444, -0.10871386937725647, -0.3304736938405733]
    )  # fmt: skip
    v, a = 2.3470880406126238, 11.577906673228076
    timed = retime(x[:, None], v_max=v, a_max=a, lower=x.min(), upper=x.max())
    q = timed.q[:, 0]
    assert x.min() - 1e-12 <= q.min() and q.max() <= x.max() + 1e-12
    h = np.diff(timed.t)
    qd = np.diff(q) / h
    assert np.max(np.abs(qd)) <= 1.005 * v
    assert np.max(np.abs(np.diff(qd) / h[1:])) <= 1.01 * a
    d = np.diff(x)
    d = d[d != 0.0]
    stretches = [
        np.sum(np.abs(p)) for p in np.split(d, np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1])) + 1)
    ]
    bound = sum(D / v + v / a if D > v**2 / a else 2.0 * np.sqrt(D / a) for D in stretches)
    assert bound <= timed.duration <= 1.15 * bound


FR3_V = np.array([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0])  # [rad/s]


def _walk_in_a_tight_box(seed: int, walk: int):
    """Walk ``walk`` of seed ``seed``: 8 waypoints of 7 joints, limits 0 … 0.05 rad outside its range."""
    rng = np.random.default_rng(seed)
    for _ in range(walk + 1):
        W = np.cumsum(rng.normal(scale=0.3, size=(8, 7)), axis=0)
        lower, upper = W.min(axis=0) - rng.uniform(0, 0.05, 7), W.max(axis=0) + rng.uniform(0, 0.05, 7)
    return W, lower, upper


def test_walks_in_a_tight_box_are_timed_where_seidels_stage_lp_fails(monkeypatch):
    """Random walks whose limits sit 0 … 0.05 rad outside them: every one is timed, within its limits.

    Held out (retime5's review): 10 of these 60 (seeds 0 … 9, 6 walks each) were refused as
    InfeasibleProblem: toppra's Seidel LP returned NaN on a feasible stage next to a knot where
    the limited path's q'' jumps (the same LP by HiGHS: an optimum, no row violated). Such
    stages are now solved again by HiGHS. Checked by finite differences of the samples, the
    limits and the path (``_check``); the HiGHS stage solves are counted (the family meets them).
    """
    import sys

    module = sys.modules["planner.timing.retime"]
    calls = []
    original = getattr(module, "_highs_stage", None)  # None before the HiGHS stage solves
    if original is not None:
        monkeypatch.setattr(module, "_highs_stage", lambda *a: calls.append(1) or original(*a))
    for seed in range(10):
        for walk in range(6):
            W, lower, upper = _walk_in_a_tight_box(seed, walk)
            timed = retime(W, v_max=FR3_V, a_max=10.0, lower=lower, upper=upper)
            # the path: every waypoint passed (``_check``); the curve between them bends up to
            # ~0.5 rad off the polyline on these walks, so the polyline distance is not a test here
            _check(timed, W, lower, upper, FR3_V, 10.0, path_tol=1.0)
    assert len(calls) > 0
