"""ArmarIK.solve / solve_batch: FK round trips on random in-limit configurations."""

import numpy as np
import pytest

import planner as pl
from planner.kinematics import dh_fk


def _random_q(arm, n, seed):
    return np.random.default_rng(seed).uniform(arm.lower, arm.upper, size=(n, 7))


def test_batch_round_trip_10000(arm, ik):
    Q = _random_q(arm, 12000, 0)
    Ts = arm.fk_batch(Q)
    q, ok = ik.solve_batch(Ts, Q[:, 0])
    assert ok.any(axis=1).all()  # the original configuration is always one of the solutions
    sols = q[ok]
    poses = np.repeat(Ts, 2, axis=0)[ok.ravel()]
    # independent truth: the DH product of eq. 2 (not the Pinocchio model)
    T_back = dh_fk(arm.dh, sols)
    assert np.max(np.abs(T_back[:, :3, 3] - poses[:, :3, 3])) < 1e-10
    assert np.max(np.abs(T_back[:, :3, :3] - poses[:, :3, :3])) < 1e-9
    assert np.all(sols >= arm.lower) and np.all(sols <= arm.upper)
    assert np.all(np.isnan(q[~ok]))
    # the original configuration is recovered (angles wrapped into the ranges), except near the
    # stretched arm θ4 ≈ 0 (only θ3 + θ5 is determined there; acos loses half the digits nearby)
    err = np.nanmin(np.abs(q - Q[:, None, :]).max(axis=2), axis=1)
    assert np.all(err[Q[:, 3] > 1e-2] < 1e-8)
    assert np.mean(err < 1e-8) > 0.999


def test_scalar_solve_matches_batch(arm, ik):
    Q = _random_q(arm, 400, 1)
    Ts = arm.fk_batch(Q)
    th = Q[:, 0] + np.random.default_rng(2).normal(scale=0.2, size=len(Q))
    qb, ok = ik.solve_batch(Ts, th)
    for i in range(len(Q)):
        s = ik.solve(Ts[i], th[i])
        assert s.shape == (int(ok[i].sum()), 7)
        np.testing.assert_allclose(s, qb[i][ok[i]], atol=1e-12)
        for sol in s:
            assert arm.within_limits(sol)
            assert np.max(np.abs(arm.fk(sol) - Ts[i])) < 1e-10


def test_wrapping_of_wide_joints(arm, ik):
    # θ3 near −230° and θ5 near 350° and 0°: atan2 gives other representatives
    q = np.array([0.1, 0.3, np.radians(-225.0), 1.0, np.radians(345.0), 0.1, -0.2])
    for th5 in (np.radians(345.0), 0.0, np.radians(1e-9)):
        q[4] = th5
        sols = ik.solve(arm.fk(q), q[0])
        assert min(np.abs(s - q).max() for s in sols) < 1e-9


def test_theta1_outside_limits_has_no_solution(arm, ik):
    T = arm.fk(np.array([0.2, 0.5, -0.5, 1.0, 1.5, 0.1, 0.1]))
    assert ik.solve(T, 2.0).shape == (0, 7)


def test_other_lengths(ik):
    arm2 = pl.robots.armar7(l_s=0.05, l_u=0.25, l_f=0.35, l_h=0.08)
    ik2 = pl.ik.ArmarIK(arm2)
    Q = _random_q(arm2, 2000, 3)
    Ts = arm2.fk_batch(Q)
    q, ok = ik2.solve_batch(Ts, Q[:, 0])
    assert ok.any(axis=1).all()
    assert np.max(np.abs(arm2.fk_batch(q[ok]) - np.repeat(Ts, 2, axis=0)[ok.ravel()])) < 1e-10


def test_errors(arm, ik):
    T = arm.fk(np.zeros(7))
    with pytest.raises(pl.InvalidInput, match="ArmarIK needs"):
        pl.ik.ArmarIK(pl.robots.hoap2())
    bad = T.copy()
    bad[:3, :3] *= 1.1
    with pytest.raises(pl.InvalidInput, match="rigid"):
        ik.solve(bad, 0.0)
    with pytest.raises(pl.InvalidInput):
        ik.solve(T, float("nan"))
    with pytest.raises(pl.InvalidInput):
        ik.solve(T, "zero")
    with pytest.raises(pl.InvalidInput):
        ik.solve(np.eye(3), 0.0)
    with pytest.raises(pl.InvalidInput, match=r"Ts\[1\] is not a rigid"):
        ik.solve_batch(np.stack([T, bad]), [0.0, 0.0])
    with pytest.raises(pl.InvalidInput, match="shape"):
        ik.solve_batch(np.stack([T, T]), [0.0])
