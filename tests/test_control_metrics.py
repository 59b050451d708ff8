"""Metrics added for the controller experiments: velocity_jump and path_deviation."""

import numpy as np
import pytest

import planner as pl
from planner.metrics import path_deviation, velocity_jump


def test_path_deviation_of_known_paths():
    s = np.linspace(0.0, np.pi, 2001)
    # a half circle of radius r from (−r, 0) to (r, 0): max distance r from a chord of 2r
    r = 0.3
    half = pl.Trajectory(s, np.zeros((s.size, 1)), x=np.column_stack([-r * np.cos(s), r * np.sin(s), 0 * s]))
    assert path_deviation(half) == pytest.approx(0.5, abs=1e-6)
    # a straight segment, traversed with overshoot along the line: 0
    u = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    line = pl.Trajectory(s, np.zeros((s.size, 1)), x=np.outer(np.sin(s / 2) * 1.2 - 0.2 * s / np.pi, u))
    assert path_deviation(line) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(pl.InvalidInput, match="ends where it started"):
        path_deviation(pl.Trajectory(s, np.zeros((s.size, 1)), x=np.zeros((s.size, 3))))


def test_velocity_jump_sees_a_kink_and_not_a_smooth_motion():
    t = np.linspace(0.0, 1.0, 1001)
    smooth = pl.Trajectory(t, np.column_stack([np.sin(t), t**2]))
    # |Δq̇| per sample of a C² motion ≈ max |q̈| h = 2 · 0.001
    assert velocity_jump(smooth) == pytest.approx(2e-3, rel=0.05)
    qd = np.where(t < 0.5, 1.0, -1.0)[:, None]  # the velocity reverses in one sample
    kink = pl.Trajectory(t, np.cumsum(qd, axis=0) * 1e-3, qd=qd)
    assert velocity_jump(kink) == pytest.approx(2.0)
    with pytest.raises(pl.InvalidInput, match="two samples"):
        velocity_jump(pl.Trajectory([0.0], [[0.0]]))
