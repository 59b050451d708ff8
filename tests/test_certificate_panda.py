"""The certificate's must-show on the Panda in MotionBenchMaker scenes, on the exact model.

Truth: the exact model itself, resampled — ``CollisionModel.in_collision_batch`` on ``at(t)``
every 0.1 ms (10 kHz), and ``CollisionModel.clearance`` (coal on the URDF's meshes) at 1 kHz,
refined by a bounded scalar search around its smallest sample.
"""

from __future__ import annotations

import re
from functools import cache, lru_cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

import planner as pl
from planner.collision import Scene, Shape
from planner.collision.model import CollisionModel
from planner.trajopt import min_jerk

DATA = Path(__file__).parent / "data" / "mbm" / "panda"
SCENARIOS = (
    "bookshelf_small",
    "bookshelf_tall",
    "bookshelf_thin",
    "box",
    "cage",
    "table_pick",
    "table_under_pick",
)


@cache
def _panda():
    return pl.robots.from_urdf(
        DATA / "panda.urdf", tip="panda_hand", srdf=DATA / "panda.srdf", spheres=DATA / "panda_spherized.urdf"
    )


@lru_cache(maxsize=8)
def _model(scenario: str, k: int, margin: float = 0.0) -> CollisionModel:
    folder = DATA / "problems" / f"{scenario}_panda"
    return CollisionModel(_panda(), Scene.from_moveit(folder / f"scene{k:04d}.yaml"), margin=margin)


def _start(scenario: str, k: int) -> np.ndarray:
    """The problem's start configuration (its request's first seven joint positions)."""
    text = (DATA / "problems" / f"{scenario}_panda" / f"request{k:04d}.yaml").read_text(encoding="utf-8")
    found = re.search(r"position: \[([^\]]*)\]", text)
    assert found is not None
    return np.array([float(x) for x in found.group(1).split(",")[:7]])


def _true_minimum(cm: CollisionModel, traj: pl.Trajectory) -> float:
    """The exact clearance's minimum over the motion: 1 kHz samples, refined near the smallest."""
    t = np.linspace(traj.t[0], traj.t[-1], int(round(traj.duration * 1e3)) + 1)
    values = np.array([cm.clearance(q) for q in traj.at(t)[0]])
    k = int(np.argmin(values))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, len(t) - 1)]
    found = minimize_scalar(lambda s: cm.clearance(traj.at(s)[0]), bounds=(lo, hi), method="bounded")
    return float(min(values[k], found.fun))


def _contacts_at_10_khz(cm: CollisionModel, traj: pl.Trajectory) -> int:
    t = np.linspace(traj.t[0], traj.t[-1], int(round(traj.duration * 1e4)) + 1)
    return int(np.count_nonzero(cm.in_collision_batch(traj.at(t)[0])))


def test_a_box_thinner_than_a_sample_step_is_refused():
    """Joint 1 swings the Panda 1.6 rad in 1 s, sampled every 0.5 s; a 3 mm plate stands between two samples.

    No sample touches the plate (each is centimetres clear, checked on the exact model), the
    10 kHz resampling does, and the certificate refuses at or before the first contact.
    """
    arm = _panda()
    q0 = _start("box", 1)
    angle = 0.4  # between the samples at θ1 = 0 and 0.8
    T = np.eye(4)
    T[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    T[:3, 3] = [0.45 * np.cos(angle), 0.45 * np.sin(angle), 0.45]
    scene = Scene().with_object("plate", Shape.box(0.3, 0.003, 0.3, pose=T, name="plate"))
    cm = CollisionModel(arm, scene)
    t = np.linspace(0.0, 1.0, 3)
    q = np.repeat(q0[None], 3, axis=0)
    q[:, 0] = -0.8 + 1.6 * t
    traj = pl.Trajectory(t, q)
    assert min(cm.clearance(qk) for qk in traj.q) > 0.01  # a check at the samples sees nothing
    assert _contacts_at_10_khz(cm, traj) > 0  # the motion goes through the plate
    dense_t = np.linspace(0.0, 1.0, 10001)
    first = dense_t[np.argmax(cm.in_collision_batch(traj.at(dense_t)[0]))]
    cert = cm.certify(traj)
    assert not cert.ok
    assert cert.t_fail is not None and cert.t_fail <= first
    assert "plate" in cert.reason
    assert cert.min_clearance <= 0.0


def _motion(rng, arm, q0, kind: str) -> pl.Trajectory:
    goal = np.clip(q0 + rng.uniform(-0.6, 0.6, 7), arm.lower + 0.01, arm.upper - 0.01)
    if kind == "cubic":
        return min_jerk(arm, q0, q_goal=goal, duration=1.0, knots=12, cost="joint")
    t = np.linspace(0.0, 1.0, 6)  # a sampled motion: the spline through 6 waypoints
    q = q0 + (goal - q0) * t[:, None] + rng.normal(scale=0.1, size=(6, 7)) * np.sin(np.pi * t)[:, None]
    return pl.Trajectory(t, np.clip(q, arm.lower, arm.upper))


def _check(seed: int, scenario: str, k: int, kind: str, margin: float) -> None:
    rng = np.random.default_rng(seed)
    cm = _model(scenario, k, margin)
    traj = _motion(rng, cm.arm, _start(scenario, k), kind)
    cert = cm.certify(traj)
    if cert.ok:
        assert _contacts_at_10_khz(cm, traj) == 0
    assert cert.min_clearance <= max(_true_minimum(cm, traj), 0.0)  # unsigned: 0 in contact
    w = cert.windows
    assert w[0, 0] == traj.t[0] and np.all(w[1:, 0] == w[:-1, 1])
    assert w[-1, 1] == traj.t[-1] or cert.min_clearance <= 0.0


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from(SCENARIOS),
    st.integers(1, 20),
    st.sampled_from(["cubic", "sampled"]),
    st.sampled_from([0.0, 0.01]),
)
def test_ok_means_no_contact_at_10_khz_and_the_bound_is_never_above_the_minimum(
    seed, scenario, k, kind, margin
):
    """Random MBM scenes and motions from their start: certified motions have no contact at 10 kHz.

    And every certificate's min_clearance is ≤ the exact clearance's minimum.
    """
    _check(seed, scenario, k, kind, margin)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from(SCENARIOS),
    st.integers(1, 20),
    st.sampled_from(["cubic", "sampled"]),
    st.sampled_from([0.0, 0.01]),
)
def test_the_same_property_on_more_examples(seed, scenario, k, kind, margin):
    _check(seed, scenario, k, kind, margin)
