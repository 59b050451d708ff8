"""Trajectory: derived velocities, CSV/NPZ round trips, atomic writes, input errors."""

from __future__ import annotations

import os

import numpy as np
import pytest

import planner as pl


def _sine_traj(arm=None):
    t = np.linspace(0.0, 1.0, 201)
    q = np.column_stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), t**2, 0.5 * t])
    return pl.Trajectory(
        t, q, arm=arm, info={"controller": "test", "converged": True}, extras={"w": np.ones((201, 4))}
    )


def test_derived_derivatives_match_analytic():
    traj = _sine_traj()
    t = traj.t
    inner = slice(2, -2)
    np.testing.assert_allclose(traj.qd[inner, 0], 2 * np.pi * np.cos(2 * np.pi * t[inner]), atol=2e-3)
    np.testing.assert_allclose(traj.qdd[inner, 2], 2.0, atol=1e-9)


def test_hand_positions_from_arm():
    arm = pl.robots.hoap2()
    traj = _sine_traj(arm)
    np.testing.assert_allclose(traj.x[37], arm.position(traj.q[37]), atol=1e-14)


@pytest.mark.parametrize("ext", [".npz", ".csv"])
def test_save_load_round_trip(tmp_path, ext):
    traj = _sine_traj(pl.robots.hoap2())
    path = tmp_path / f"traj{ext}"
    traj.save(path)
    back = pl.Trajectory.load(path)
    for key in ("t", "q", "qd", "qdd", "x"):
        np.testing.assert_array_equal(getattr(back, key), getattr(traj, key))
    np.testing.assert_array_equal(back.extras["w"], traj.extras["w"])
    assert back.info == traj.info
    assert [p.name for p in tmp_path.iterdir()] == [f"traj{ext}"]


def test_failed_write_leaves_no_file(tmp_path, monkeypatch):
    traj = _sine_traj()
    path = tmp_path / "traj.csv"

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savetxt", boom)
    with pytest.raises(OSError):
        traj.save(path)
    assert os.listdir(tmp_path) == []


def test_errors(tmp_path):
    with pytest.raises(pl.InvalidInput, match="strictly increasing"):
        pl.Trajectory([0.0, 0.0], np.zeros((2, 3)))
    with pytest.raises(pl.InvalidInput, match=r"q must have shape \(3, N\)"):
        pl.Trajectory([0.0, 1.0, 2.0], np.zeros((2, 3)))
    with pytest.raises(pl.InvalidInput, match="finite"):
        pl.Trajectory([0.0, 1.0], [[np.nan], [0.0]])
    traj = _sine_traj()
    with pytest.raises(pl.InvalidInput, match="use .npz or .csv"):
        traj.save(tmp_path / "traj.txt")
    with pytest.raises(pl.InvalidInput, match="not found"):
        pl.Trajectory.load(tmp_path / "none.csv")
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(pl.InvalidInput, match="not a planner trajectory"):
        pl.Trajectory.load(tmp_path / "other.csv")


def test_saved_file_has_ordinary_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        _sine_traj().save(tmp_path / "traj.npz")
    finally:
        os.umask(umask)
    assert (tmp_path / "traj.npz").stat().st_mode & 0o777 == 0o644
