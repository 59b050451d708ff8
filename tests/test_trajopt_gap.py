"""Optimality gap: ≥ 0 for every controller rollout, ≈ 0 for the optimum itself."""

import numpy as np
import pytest

import planner as pl
from planner.errors import InvalidInput
from planner.metrics import optimality_gap, squared_jerk
from planner.trajopt import min_jerk

KNOTS = 20
Q0 = np.array([0.3, 0.2, 0.1, 0.8])
DX = np.array([0.05, 0.03, 0.06])


@pytest.fixture(scope="module")
def arm():
    return pl.robots.hoap2()


@pytest.mark.parametrize("mode", ["cartesian", "joint", "hybrid", "hybrid-jla"])
def test_gap_of_controller_rollouts_is_nonnegative(arm, mode):
    target = arm.position(Q0) + DX
    traj = pl.control.MultiReferential(arm, mode=mode).reach(Q0, target, steps=300)
    gap, opt = optimality_gap(traj, arm, knots=KNOTS, return_optimum=True)
    assert gap >= -1e-3
    # the optimum solves the same problem: start, final hand position, duration, rest
    np.testing.assert_allclose(opt.q[0], traj.q[0], atol=1e-12)
    np.testing.assert_allclose(opt.x[-1], arm.position(traj.q[-1]), atol=1e-8)
    assert opt.duration == pytest.approx(traj.duration)
    np.testing.assert_allclose(opt.qd[[0, -1]], 0.0, atol=1e-9)
    assert pl.metrics.limit_margin(opt, arm) >= -1e-9
    # independent check of the definition with the metric itself
    assert gap == pytest.approx(squared_jerk(traj) / squared_jerk(opt) - 1.0, rel=1e-12)


def test_gap_of_a_joint_quintic_is_positive(arm):
    """A smooth rest-to-rest joint quintic whose hand path is curved: not hand-optimal."""
    q1 = Q0 + np.array([0.5, -0.4, 0.6, 0.7])
    t = np.linspace(0.0, 1.0, 101)
    s = t[:, None]
    traj = pl.Trajectory(t, Q0 + (q1 - Q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), arm=arm)
    assert pl.metrics.straightness(traj) > 1.01
    assert optimality_gap(traj, arm, knots=KNOTS) > 0.01


def test_gap_of_the_optimum_is_zero(arm):
    target = arm.position(Q0) + DX
    opt = min_jerk(arm, Q0, target=target, duration=1.0, knots=KNOTS, cost="hand", dt=0.01)
    assert abs(optimality_gap(opt, arm, knots=KNOTS)) < 1e-3


def test_gap_rejects_a_trajectory_of_another_arm(arm):
    traj = pl.Trajectory(np.linspace(0, 1, 10), np.zeros((10, 7)))
    with pytest.raises(InvalidInput):
        optimality_gap(traj, arm)


def test_gap_of_an_armar_rollout_with_the_qp_projection():
    arm = pl.robots.armar7()
    q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
    target = arm.position(q0) + np.array([0.08, -0.05, 0.06])
    traj = pl.control.MultiReferential(arm, mode="hybrid-jla", projection="qp").reach(q0, target, steps=300)
    gap, opt = optimality_gap(traj, arm, knots=16, return_optimum=True)
    assert gap >= -1e-3
    assert squared_jerk(opt) <= squared_jerk(traj)
    np.testing.assert_allclose(opt.x[-1], arm.position(traj.q[-1]), atol=1e-8)
