"""Trajectory.at(t): exact for optimizer results, the samples' cubic spline otherwise.

Independent truths: the optimizer's own dense samples (dt = 1e-3), the cubic Hermite
interpolant of each interval rebuilt here from the knot positions and velocities (a C²
piecewise cubic is fixed on each interval by q and q̇ at its ends), scipy's not-a-knot
spline written out through its defining conditions, finite differences, the analytic
derivatives of a sine.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner.polynomial import KnotStates
from planner.trajopt import min_jerk

HOAP_Q0 = np.array([0.3, 0.2, 0.1, 0.8])
ARMAR_Q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])


def _problem(arm_name):
    arm = pl.robots.hoap2() if arm_name == "hoap2" else pl.robots.armar7()
    q0 = HOAP_Q0 if arm_name == "hoap2" else ARMAR_Q0
    dx = np.array([0.05, 0.03, 0.06]) if arm_name == "hoap2" else np.array([0.08, -0.05, 0.06])
    return arm, q0, arm.position(q0) + dx


@pytest.fixture(scope="module", params=[(a, c) for a in ("hoap2", "armar7") for c in ("joint", "hand")])
def optimum(request):
    """(arm, the knots-only result, the same problem sampled by the optimizer at dt = 1e-3)."""
    arm_name, cost = request.param
    arm, q0, target = _problem(arm_name)
    problem = {"target": target, "duration": 1.0, "knots": 12, "cost": cost}
    return arm, min_jerk(arm, q0, **problem), min_jerk(arm, q0, dt=1e-3, **problem)


def test_at_of_an_optimum_equals_its_dense_samples(optimum):
    """The issue's check: dt need not be fixed before the solve.

    The knots-only result evaluated at the optimizer's own dense
    samples reproduces them to 1e-9 (q, q̇, q̈).
    """
    _, coarse, dense = optimum
    assert len(coarse) == 12 and len(dense) == 1001
    q, qd, qdd = coarse.at(dense.t)
    np.testing.assert_allclose(q, dense.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(qd, dense.qd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(qdd, dense.qdd, rtol=0, atol=1e-9)
    for traj in (coarse, dense):  # and each at its own samples
        for got, want in zip(traj.at(traj.t), (traj.q, traj.qd, traj.qdd), strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def _hermite(traj, t):
    """q, q̇, q̈ of the cubic Hermite interpolant of the knots (q_k, q̇_k) at t (M,)."""
    tk, Q, V = traj.t, traj.q, traj.qd
    k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
    h = (tk[k + 1] - tk[k])[:, None]
    s = ((t - tk[k])[:, None]) / h
    q0, q1, v0, v1 = Q[k], Q[k + 1], V[k] * h, V[k + 1] * h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    e00, e10, e01, e11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
    q = h00 * q0 + h10 * v0 + h01 * q1 + h11 * v1
    qd = (d00 * q0 + d10 * v0 + d01 * q1 + d11 * v1) / h
    qdd = (e00 * q0 + e10 * v0 + e01 * q1 + e11 * v1) / h**2
    return q, qd, qdd


def test_at_between_the_knots_is_the_interval_cubic(optimum):
    _, coarse, _ = optimum
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, coarse.duration, 400))
    for got, want, tol in zip(coarse.at(t), _hermite(coarse, t), (1e-10, 1e-9, 1e-7), strict=True):
        scale = 1.0 + np.max(np.abs(want))
        np.testing.assert_allclose(got, want, rtol=0, atol=tol * scale)


@pytest.mark.parametrize("ext", [".npz", ".csv"])
def test_save_load_keeps_the_cubic(tmp_path, optimum, ext):
    _, coarse, dense = optimum
    path = tmp_path / f"opt{ext}"
    coarse.save(path)
    back = pl.Trajectory.load(path)
    assert back.cubic is not None and back.result == coarse.result
    for got, want in zip(back.at(dense.t), coarse.at(dense.t), strict=True):
        np.testing.assert_array_equal(got, want)


def test_scalar_times_and_the_range():
    arm, q0, target = _problem("hoap2")
    opt = min_jerk(arm, q0, target=target, duration=1.0, knots=8, cost="joint")
    q, qd, qdd = opt.at(0.37)
    assert q.shape == qd.shape == qdd.shape == (4,)
    np.testing.assert_array_equal(q, opt.at(np.array([0.37]))[0][0])
    np.testing.assert_array_equal(opt.at(1.0)[0], opt.q[-1])  # ends exactly at the end knot
    for bad in (-1e-6, 1.0 + 1e-9, float("nan"), np.array([0.5, 2.0]), np.zeros((2, 2)), "0.5"):
        with pytest.raises(pl.InvalidInput, match=r"^t \[s\]"):
            opt.at(bad)
    with pytest.raises(pl.InvalidInput, match=r"within the trajectory's \[0, 1\]"):
        opt.at(1.5)


def test_a_cubic_that_is_not_the_samples_is_refused():
    arm, q0, target = _problem("hoap2")
    opt = min_jerk(arm, q0, target=target, duration=1.0, knots=8, cost="joint")
    with pytest.raises(pl.InvalidInput, match="cubic: its q differs"):
        pl.Trajectory(opt.t, opt.q + 1e-6, qd=opt.qd, qdd=opt.qdd, cubic=opt.cubic)
    with pytest.raises(pl.InvalidInput, match="cubic: its duration"):
        pl.Trajectory(opt.t * 2, opt.q, qd=opt.qd, qdd=opt.qdd, cubic=opt.cubic)
    with pytest.raises(pl.InvalidInput, match="^cubic: expected a planner.trajopt.transcription.Solution"):
        pl.Trajectory(opt.t, opt.q, cubic={"q": opt.q})


@settings(max_examples=40, deadline=None)
@given(
    K=st.integers(2, 9),
    n=st.integers(1, 3),
    T=st.floats(0.05, 1e3),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_cubic_check_evaluates_the_knot_states_cubic(K, n, T, seed):
    """The check's own evaluation (_cubic_states) is KnotStates.sample's, on and between the knots.

    On the knots (where it takes the later interval), at random times, and beyond the
    ends (clipped to [0, T]); and a Trajectory of the cubic's samples keeps it, while one
    whose q moves by 1e-6 (relative) at one random sample (in any of the check's blocks
    of 1024 samples) is refused.
    """
    from planner.trajectory import _cubic_states

    rng = np.random.default_rng(seed)
    q, qd, qdd = rng.normal(size=(3, K, n))
    jerk = rng.normal(size=(K - 1, n)) * (K - 1) / T
    states = KnotStates(q, qd, qdd, jerk, T)
    t = np.unique(np.concatenate([np.linspace(0.0, T, K), rng.uniform(0.0, T, 20)]))
    for got, want in zip(_cubic_states(q, qd, qdd, jerk, T, t), states.sample(t)[:3], strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * (1.0 + np.max(np.abs(want))))
    beyond = np.array([-1.0, 2.0 * T])
    for got, want in zip(
        _cubic_states(q, qd, qdd, jerk, T, beyond), states.sample([0.0, T])[:3], strict=True
    ):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * (1.0 + np.max(np.abs(want))))
    t = np.linspace(0.0, T, 2400 * (K - 1) + 1)  # on and between the knots, in several blocks of the check
    samples = states.sample(t)
    traj = pl.Trajectory(t, samples[0], qd=samples[1], qdd=samples[2], cubic=states)
    assert traj.cubic is states
    moved = samples[0].copy()
    moved[rng.integers(len(t)), rng.integers(n)] += 1e-6 * (1.0 + np.max(np.abs(moved)))
    with pytest.raises(pl.InvalidInput, match="cubic: its q differs"):
        pl.Trajectory(t, moved, qd=samples[1], qdd=samples[2], cubic=states)


# -- sampled trajectories ---------------------------------------------------------------
def _sine():
    t = np.linspace(0.0, 2.0, 401)
    q = np.column_stack([np.sin(3 * t), np.cos(2 * t) + t])
    return pl.Trajectory(t, q)


def test_sampled_at_the_samples_is_the_samples():
    traj = _sine()
    q, _, _ = traj.at(traj.t)
    np.testing.assert_array_equal(q, traj.q)
    np.testing.assert_array_equal(traj.at(traj.t[-1])[0], traj.q[-1])


def test_sampled_derivatives_are_the_splines():
    """q̇, q̈ of at() are the derivatives of its q and approximate the sine's analytic ones.

    The derivatives by central differences of at() itself.
    """
    traj = _sine()
    t = np.linspace(0.01, 1.99, 97)
    h = 1e-5
    q, qd, qdd = traj.at(t)
    np.testing.assert_allclose(qd, (traj.at(t + h)[0] - traj.at(t - h)[0]) / (2 * h), rtol=0, atol=1e-7)
    np.testing.assert_allclose(qdd, (traj.at(t + h)[1] - traj.at(t - h)[1]) / (2 * h), rtol=0, atol=1e-5)
    exact_qd = np.column_stack([3 * np.cos(3 * t), -2 * np.sin(2 * t) + 1])
    exact_qdd = np.column_stack([-9 * np.sin(3 * t), -4 * np.cos(2 * t)])
    np.testing.assert_allclose(qd, exact_qd, atol=1e-6)
    np.testing.assert_allclose(qdd, exact_qdd, atol=1e-3)


def test_sampled_spline_is_not_a_knot():
    """The sampled spline meets its defining not-a-knot conditions.

    C² at the inner samples, the third derivative continuous at
    the second and the last-but-one sample (checked by one-sided values a hair away).
    """
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.05, 0.2, 12))
    traj = pl.Trajectory(t, rng.normal(size=(12, 3)))
    e = 1e-7
    for tk in t[1:-1]:
        left, right = traj.at(tk - e), traj.at(tk + e)
        for a, b, tol in zip(left, right, (1e-5, 1e-4, 1e-3), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=tol * (1 + np.max(np.abs(a))))
    for tk in (t[1], t[-2]):  # no jump of q⃛: q̈ has one slope through the knot
        slope_l = (traj.at(tk - e)[2] - traj.at(tk - 2e-2 * (t[2] - t[1]))[2]) / (2e-2 * (t[2] - t[1]) - e)
        slope_r = (traj.at(tk + 2e-2 * (t[2] - t[1]))[2] - traj.at(tk + e)[2]) / (2e-2 * (t[2] - t[1]) - e)
        np.testing.assert_allclose(slope_l, slope_r, rtol=1e-5, atol=1e-6)


def test_a_retimed_path_is_interpolated_through_its_samples():
    arm = pl.robots.hoap2()
    path = np.linspace(HOAP_Q0, HOAP_Q0 + 0.4, 5)
    timed = pl.timing.retime(path, v_max=1.0, a_max=3.0, arm=arm, dt=0.01)
    assert timed.cubic is None and timed.result.status == "solved"
    np.testing.assert_array_equal(timed.at(timed.t)[0], timed.q)
    mid = 0.5 * (timed.t[:-1] + timed.t[1:])
    q_mid = timed.at(mid)[0]
    assert np.all(np.abs(q_mid - 0.5 * (timed.q[:-1] + timed.q[1:])) < 1e-3)


def test_short_sampled_trajectories():
    one = pl.Trajectory([0.5], [[1.0, 2.0]])
    q, qd, qdd = one.at(0.5)
    np.testing.assert_array_equal(q, [1.0, 2.0])
    np.testing.assert_array_equal(qd, [0.0, 0.0])
    two = pl.Trajectory([0.0, 1.0], [[0.0], [2.0]])
    np.testing.assert_allclose(two.at(0.25)[0], [0.5], atol=1e-15)
    np.testing.assert_allclose(two.at(0.25)[1], [2.0], atol=1e-14)
