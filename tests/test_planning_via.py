"""planner.plan through via points with a stop, checked against truths built here.

* **collision**: the independent coal check of ``test_planning`` (the URDF's meshes read by
  its own OBJ reader, the scene's primitives) on ``at(t)`` resampled densely;
* **via points**: forward kinematics at the times ``result.legs`` gives (the pose reproduced),
  the configuration via point equal, and rest there (q̇ = q̈ = 0 from the exact cubic);
* **limits**: finite differences of dense samples against v_max and a_max;
* **joining**: the joined cubic against each leg's time scaling q_i(t / σ_i), computed here.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from test_planning import A_MAX, box_plan, panda, request, verify

import planner as pl
from planner.collision import CollisionModel
from planner.errors import InfeasibleProblem, InvalidInput
from planner.planning.stops import common_step, join
from planner.trajopt import Via
from planner.trajopt.transcription import Solution


@functools.cache
def through():
    """The box problem through a configuration and a hand pose taken from its direct plan."""
    arm = panda()
    scene, start, goal = request("box", 1)
    direct = box_plan()  # test_planning's plan of the same problem (cached there)
    qa, qb = direct.at(np.array([0.3, 0.7]) * direct.duration)[0]
    via = [Via.joint(qa, stop=True), Via.hand(arm.fk(qb), stop=True)]
    return scene, start, goal, qa, arm.fk(qb), pl.plan(arm, scene, start, goal, a_max=A_MAX, via=via)


def test_the_motion_stops_on_its_via_points_and_reaches_them():
    arm = panda()
    _, start, goal, qa, Tb, traj = through()
    legs = traj.result.legs
    assert len(legs) == 3 and traj.result.certificate["ok"]
    ends = [leg["end_time"] for leg in legs]
    assert legs[0]["start_time"] == 0.0 and ends[-1] == pytest.approx(traj.duration, abs=1e-12)
    q, qd, qdd = traj.at(np.array([0.0, *ends]))[:3]
    np.testing.assert_allclose(q[0], start, atol=1e-12)
    np.testing.assert_allclose(q[1], qa, atol=1e-9)
    np.testing.assert_allclose(arm.fk(q[2]), Tb, atol=1e-9)  # the pose via point, by FK
    np.testing.assert_allclose(q[3], goal, atol=1e-9)
    np.testing.assert_allclose(qd, 0.0, atol=1e-9)  # rest at both ends and at each stop
    np.testing.assert_allclose(qdd, 0.0, atol=1e-7)
    assert [leg["start_time"] for leg in legs[1:]] == ends[:-1]
    for leg in legs:  # slowed by a few per cent at most here
        assert leg["shortest_duration"] <= leg["duration"] <= 1.1 * leg["shortest_duration"]


def test_the_joined_motion_is_free_on_the_meshes_and_within_its_limits():
    scene, *_, traj = through()
    clearance = verify(traj, scene)
    assert clearance > 0.0
    assert clearance >= traj.result.min_clearance - traj.result.certificate["tol"]
    t = np.linspace(0.0, traj.duration, 20_001)
    q = traj.at(t)[0]
    dt = t[1] - t[0]
    v = np.diff(q, axis=0) / dt
    a = np.diff(q, 2, axis=0) / dt**2
    arm = panda()
    assert np.all(np.abs(v) <= arm.v_max * (1 + 1e-6))
    assert np.all(np.abs(a) <= A_MAX * (1 + 1e-3) + 1e-3)


def _leg(rng, n: int, K: int, T: float, q0) -> Solution:
    """A rest-to-rest uniform cubic of K knots over T from q0: random jerks, the end's rest kept."""
    from planner.trajopt.qp import propagation

    Gq, Gv, Ga = propagation(K)
    U = rng.normal(size=(K - 1, n))
    # remove the end velocity and acceleration: the first two jerks set them (least squares)
    A = np.vstack([Gv[-1], Ga[-1]])
    U -= np.linalg.pinv(A) @ (A @ U)
    Q, dQ, ddQ = q0 + Gq @ U, Gv @ U, Ga @ U
    return Solution(Q, dQ / T, ddQ / T**2, U / T**3, T)


def test_join_is_each_leg_slowed_in_time():
    rng = np.random.default_rng(3)
    legs, q = [], np.zeros(3)
    for K, T in ((9, 0.7), (13, 2.3), (6, 0.4)):
        legs.append(_leg(rng, 3, K, T, q))
        q = legs[-1].q[-1]
    joined, slowed, first = join(legs)
    times = joined.times
    for leg, s, a, b in zip(legs, slowed, first[:-1], first[1:], strict=True):
        sigma = s.duration / leg.duration
        assert sigma >= 1.0
        tau = rng.uniform(0.0, leg.duration, 50)
        want = leg.sample(tau)
        got = joined.sample(times[a] + sigma * tau)
        np.testing.assert_allclose(got[0], want[0], atol=1e-9)
        np.testing.assert_allclose(got[1], want[1] / sigma, atol=1e-8)
        np.testing.assert_allclose(got[2], want[2] / sigma**2, atol=1e-7)
        assert times[b] - times[a] == pytest.approx(s.duration, abs=1e-12)
    total = sum(s.duration for s in slowed)
    assert total == pytest.approx(joined.duration, abs=1e-12)
    assert total <= 1.02 * sum(leg.duration for leg in legs)


def test_common_step_keeps_each_leg_on_whole_intervals():
    h = common_step([0.1, 0.033, 0.2], [24, 30, 40])
    for h_i in (0.1, 0.033, 0.2):
        m = np.ceil(h_i / h * (1 - 1e-12))
        assert 1.0 <= m * h / h_i < 1.0 + h / h_i + 1e-12


def test_via_points_the_plan_refuses_say_why():
    arm = panda()
    scene, start, goal = request("box", 1)
    cases = [
        (Via.joint(start, stop=False), "with a stop only"),
        (Via.joint(start, t=0.5, stop=True), "t=None"),
        (Via.hand(arm.fk(start)[:3, 3], stop=True), "not a hand position"),
    ]
    for via, words in cases:
        with pytest.raises(InvalidInput, match=words):
            pl.plan(arm, scene, start, goal, a_max=A_MAX, via=[via])
    with pytest.raises(InvalidInput, match="must be a list"):
        pl.plan(arm, scene, start, goal, a_max=A_MAX, via=Via.joint(start, stop=True))
    with pytest.raises(InvalidInput, match="one per leg"):
        pl.plan(arm, [scene], start, goal, a_max=A_MAX, via=[Via.joint(start, stop=True)])


def test_a_via_configuration_in_collision_is_named():
    arm = panda()
    scene, start, goal = request("box", 1)
    model = CollisionModel(arm, scene)
    rng = np.random.default_rng(5)
    hit = next(q for q in (rng.uniform(arm.lower, arm.upper) for _ in range(1000)) if model.in_collision(q))
    with pytest.raises(InfeasibleProblem, match=r"via\[0\] configuration is in collision"):
        pl.plan(arm, model, start, goal, a_max=A_MAX, via=[Via.joint(hit, stop=True)])
