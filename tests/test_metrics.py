"""Metrics against closed forms: Flash & Hogan minimum jerk, circles, straight lines."""

from __future__ import annotations

import numpy as np
import pytest

import planner as pl
from planner import metrics


def _min_jerk_line(T=1.2, dt=1e-3, d=(0.3, -0.1, 0.2)):
    """x(t) = x0 + d (10s³ − 15s⁴ + 6s⁵), s = t/T: J = 720‖d‖²/T⁵ (Flash & Hogan)."""
    d = np.asarray(d)
    t = np.arange(0.0, T + dt / 2, dt)
    s = t / T
    x = np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, d) + [0.1, 0.2, 0.3]
    return pl.Trajectory(t, x, x=x), float(d @ d), T


def test_squared_jerk_of_minimum_jerk_line():
    traj, d2, T = _min_jerk_line()
    expected = 720 * d2 / T**5
    assert metrics.squared_jerk(traj) == pytest.approx(expected, rel=4e-3)
    assert metrics.squared_jerk(traj, space="joint") == pytest.approx(expected, rel=4e-3)
    assert metrics.normalized_jerk(traj) == pytest.approx(np.sqrt(360), rel=4e-3)
    assert metrics.straightness(traj) == pytest.approx(1.0, abs=1e-9)
    assert metrics.path_length(traj) == pytest.approx(np.sqrt(d2), rel=1e-9)


def test_squared_jerk_converges_with_step():
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        traj, d2, T = _min_jerk_line(dt=dt)
        errors.append(abs(metrics.squared_jerk(traj) / (720 * d2 / T**5) - 1))
    assert errors[2] < errors[1] < errors[0]


def test_non_uniform_samples_are_resampled():
    T = 1.0
    t = np.sort(np.concatenate([[0.0, T], np.random.default_rng(0).uniform(0, T, 1500)]))
    s = t / T
    x = np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, [0.2, 0.0, 0.0])
    traj = pl.Trajectory(t, x, x=x)
    assert metrics.squared_jerk(traj) == pytest.approx(720 * 0.04, rel=2e-2)


def test_rest_padding_charges_an_abrupt_start():
    t = np.linspace(0, 1, 101)
    x = np.outer(t, [0.1, 0, 0])  # constant velocity from the first sample on
    traj = pl.Trajectory(t, x, x=x)
    assert metrics.squared_jerk(traj, pad_rest=False) == pytest.approx(0.0, abs=1e-12)
    assert metrics.squared_jerk(traj) > 1.0


def test_straightness_of_a_half_circle():
    t = np.linspace(0, 1, 20001)
    x = np.column_stack([np.cos(np.pi * t), np.sin(np.pi * t), 0 * t])
    traj = pl.Trajectory(t, x, x=x)
    assert metrics.straightness(traj) == pytest.approx(np.pi / 2, rel=1e-6)


def test_hand_path_G_of_a_uniform_circle():
    # ẍ has norm ω² r everywhere on a uniform circle: G = (ω² r)² · path length
    w, r = 2 * np.pi, 0.1
    t = np.linspace(0, 1, 20001)
    x = np.column_stack([r * np.cos(w * t), r * np.sin(w * t), 0 * t])
    traj = pl.Trajectory(t, x, x=x)
    assert metrics.hand_path_G(traj) == pytest.approx((w**2 * r) ** 2 * 2 * np.pi * r, rel=1e-3)


def test_limit_margin_and_convergence_time():
    arm = pl.robots.hoap2()
    t = np.linspace(0, 1, 11)
    q = np.tile(0.5 * (arm.lower + arm.upper), (11, 1))
    q[5, 3] = arm.upper[3] + 0.01
    traj = pl.Trajectory(t, q, arm=arm)
    assert metrics.limit_margin(traj, arm) == pytest.approx(-0.01)
    x = np.outer(np.minimum(t, 0.6), [1.0, 0, 0])
    moving = pl.Trajectory(t, x, x=x)
    assert metrics.time_to_converge(moving, [0.6, 0, 0]) == pytest.approx(0.6)
    assert metrics.time_to_converge(moving, [0.7, 0, 0]) is None


def test_metric_errors():
    t = np.linspace(0, 1, 5)
    still = pl.Trajectory(t, np.zeros((5, 2)), x=np.zeros((5, 3)))
    with pytest.raises(pl.InvalidInput, match="does not move"):
        metrics.normalized_jerk(still)
    with pytest.raises(pl.InvalidInput, match="ends where it started"):
        metrics.straightness(still)
    with pytest.raises(pl.InvalidInput, match="space must be"):
        metrics.squared_jerk(still, space="task")
    with pytest.raises(pl.InvalidInput, match="no hand positions"):
        metrics.squared_jerk(pl.Trajectory(t, np.zeros((5, 2))))
