"""Via points at the joint limits and the reach boundary (the held-out family's edges, via_edge.py).

Each case ends in one of two ways, anything else is a bug:

* a verified answer: by the arm's FK of ``traj.at(t)`` at the via times, every via point within
  its tolerance + ``VIA_SLACK`` (a configuration per joint, a hand position, a pose's position and
  rotation), given times kept, at rest at a stop, the target reached, the joint limits held at
  2001 dense samples, finite, and Newton's KKT residual ≤ 1e-7;
* a specific PlannerError whose message names one of the edge via points (``via[i]``).

Truths computed here: the reach by the bounded maximization of via_edge.reach (a hand point
beyond it is unreachable), and, for a pose from a configuration folded past its elbow's limit,
whether any in-limit configuration reaches it (bounded least squares from 60 starts).

Before this file (main at 2bec00b), measured with this generator (seed 0, given and free times,
with and without a stop, tolerance 0 and 1e-3, 72 cases): every "beyond" and "outside" case of
tolerance 0 ended in IPOPT's InfeasibleProblem or NotConverged naming no via point (6–11 s, its
whole NLP started from the quintic because the via point's IK had failed) or ran over 60 s; of
:func:`via_edge.joint_case`'s given-time cases (seeds 0–3, the three arms, with and without a stop),
the joint-cost QP was infeasible in all 24 on the limit, and DAQP found no solution in 16 of 24
both 1e-9 and 1e-6 rad from it.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from via_edge import ARMS, arm_of, edge_case, ik_residual, joint_case, reach, shoulder

from planner.errors import PlannerError, Unreachable
from planner.trajopt import min_jerk
from planner.trajopt.via import VIA_SLACK


def _angle(R: np.ndarray) -> float:
    return float(2.0 * np.arcsin(min(1.0, np.linalg.norm(R - np.eye(3)) / np.sqrt(8.0))))


def verified(arm, traj, kwargs) -> None:
    """Assert the answer by the arm's FK of the motion (the module docstring's first outcome)."""
    info = traj.info
    if info["solver"] == "newton":
        assert info["kkt_residual"] <= 1e-7
    for via, rec in zip(kwargs["via"], info["via"], strict=True):
        q, qd, qdd = traj.at(rec["t"])[:3]
        if via.t is not None:
            assert rec["t"] == pytest.approx(via.t, abs=1e-12)
        if via.kind == "q":
            assert np.max(np.abs(q - via.value)) <= via.tol + VIA_SLACK
        else:
            T = arm.fk(q)
            p = via.value if via.kind == "position" else via.value[:3, 3]
            assert np.linalg.norm(T[:3, 3] - p) <= via.tol + VIA_SLACK
            if via.kind == "pose":
                assert _angle(via.value[:3, :3].T @ T[:3, :3]) <= via.rot_tol + VIA_SLACK
        if via.stop:
            assert np.max(np.abs(qd)) <= VIA_SLACK and np.max(np.abs(qdd)) <= VIA_SLACK
    if "target" in kwargs:
        assert np.linalg.norm(arm.position(traj.q[-1]) - kwargs["target"]) <= 1e-9
    else:
        assert np.max(np.abs(traj.q[-1] - kwargs["q_goal"])) <= 1e-9
    Q = traj.at(np.linspace(0.0, traj.duration, 2001))[0]
    assert np.all(np.isfinite(Q))
    assert np.all(Q >= arm.lower) and np.all(Q <= arm.upper)


def outcome(arm, q0, kwargs, edges) -> str:
    """Run min_jerk: "answer" (verified) or "error" (a PlannerError naming an edge via point)."""
    try:
        traj = min_jerk(arm, q0, **kwargs)
    except PlannerError as exc:
        assert any(f"via[{i}]" in str(exc) for i in edges), str(exc)
        return "error"
    verified(arm, traj, kwargs)
    return "answer"


def unreachable(name: str, kind: str, kwargs, edges) -> bool:
    """Whether the edge via point of a "beyond" or "outside" case is unreachable, by the truths here."""
    arm = arm_of(name)
    via = kwargs["via"][edges[0]]
    if kind == "beyond":
        return bool(np.linalg.norm(via.value - shoulder(arm, name)) > reach(name)[0])
    return ik_residual(arm, via.value)[0] > 1e-6


@pytest.mark.parametrize("name", ARMS)
@pytest.mark.parametrize("delta", [0.0, 1e-9, 1e-6])
def test_the_joint_cost_passes_configurations_on_and_next_to_the_limits(name, delta):
    arm, q0, kwargs, edges = joint_case(name, 1, delta, stop=True)
    assert outcome(arm, q0, kwargs, edges) == "answer"


@pytest.mark.parametrize(("name", "seed"), [("iiwa14", 0), ("panda", 0), ("armar7", 0)])
def test_an_exact_hand_point_beyond_the_reach_is_refused_naming_it(name, seed):
    arm, q0, kwargs, edges, _ = edge_case(name, seed, "beyond", times="free")
    assert unreachable(name, "beyond", kwargs, edges)
    assert outcome(arm, q0, kwargs, edges) == "error"


def test_a_pose_reached_only_outside_the_limits_is_unreachable_naming_it():
    arm, q0, kwargs, edges, _ = edge_case("iiwa14", 0, "outside")
    assert unreachable("iiwa14", "outside", kwargs, edges)
    with pytest.raises(Unreachable, match=rf"via\[{edges[0]}\] \(hand pose via point"):
        min_jerk(arm, q0, **kwargs)


@pytest.mark.parametrize(("name", "kind"), [("iiwa14", "reach"), ("panda", "limit")])
def test_the_hand_cost_passes_the_edges_at_given_times(name, kind):
    arm, q0, kwargs, edges, _ = edge_case(name, 0, kind)
    assert outcome(arm, q0, kwargs, edges) == "answer"


@pytest.mark.slow
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(ARMS),
    seed=st.integers(0, 10**6),
    kind=st.sampled_from(["reach", "beyond", "outside"]),
    times=st.sampled_from(["given", "free"]),
    stop=st.booleans(),
    tol=st.sampled_from([0.0, 1e-3]),
)
def test_every_edge_case_is_answered_or_refused_naming_its_via(name, seed, kind, times, stop, tol):
    arm, q0, kwargs, edges, _ = edge_case(name, seed, kind, times=times, stop=stop, tol=tol)
    result = outcome(arm, q0, kwargs, edges)
    if kind != "reach" and tol == 0.0 and unreachable(name, kind, kwargs, edges):
        assert result == "error"


@pytest.mark.slow
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(ARMS),
    seed=st.integers(0, 10**6),
    stop=st.booleans(),
    tol=st.sampled_from([0.0, 1e-3]),
)
def test_every_limit_case_at_given_times_is_answered_or_refused_naming_its_via(name, seed, stop, tol):
    arm, q0, kwargs, edges, _ = edge_case(name, seed, "limit", stop=stop, tol=tol)
    outcome(arm, q0, kwargs, edges)


@pytest.mark.slow
@settings(max_examples=10, deadline=None)
@given(name=st.sampled_from(ARMS), seed=st.integers(0, 10**6), delta=st.sampled_from([0.0, 1e-9, 1e-6, 1e-3]))
def test_every_joint_cost_limit_case_at_given_times_is_answered(name, seed, delta):
    arm, q0, kwargs, edges = joint_case(name, seed, delta, stop=bool(seed % 2))
    assert outcome(arm, q0, kwargs, edges) == "answer"


@pytest.mark.slow
def test_the_free_time_search_through_configurations_at_a_limit_names_them_where_it_fails():
    arm, q0, kwargs, edges = joint_case("iiwa14", 1, 1e-6, stop=False, times="free")
    assert outcome(arm, q0, kwargs, edges) in ("answer", "error")


def _on_knots(traj, kwargs, edges) -> None:
    """Assert that the free via points put on knots (info["via"]'s on_knot) lie on knots: edge ones only."""
    intervals = kwargs["knots"] - 1
    for i, rec in enumerate(traj.info["via"]):
        if rec.get("on_knot"):
            assert i in edges
            k = rec["t"] / kwargs["duration"] * intervals
            assert abs(k - round(k)) <= 1e-9


def test_the_joint_cost_finds_free_times_through_configurations_at_a_limit():
    """Main at 4eb5cbe: NotConverged after 200 QP solves (the cost's valleys at the knots: _on_knots)."""
    arm, q0, kwargs, edges = joint_case("iiwa14", 1, 1e-6, stop=False, times="free")
    traj = min_jerk(arm, q0, **kwargs)
    verified(arm, traj, kwargs)
    _on_knots(traj, kwargs, edges)
    assert any(rec.get("on_knot") for rec in traj.info["via"])


@pytest.mark.slow
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(ARMS),
    seed=st.integers(0, 10**6),
    delta=st.sampled_from([0.0, 1e-9, 1e-6, 1e-4]),
    stop=st.booleans(),
)
def test_every_joint_cost_limit_case_at_free_times_is_answered(name, seed, delta, stop):
    arm, q0, kwargs, edges = joint_case(name, seed, delta, stop=stop, times="free")
    try:
        traj = min_jerk(arm, q0, **kwargs)
    except PlannerError as exc:
        raise AssertionError(f"no answer: {exc}") from exc
    verified(arm, traj, kwargs)
    _on_knots(traj, kwargs, edges)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="planner/trajopt/hand_newton.py: through hand positions 5e-6 … 2e-4 m inside the reach "
    "Newton's run takes only Gauss–Newton steps (no ρ makes H + ρAᵀA positive definite at the "
    "stretched arm) and is declined after MAX_GAUSS_NEWTON = 120 of them; IPOPT's whole NLP answers",
)
def test_newton_passes_hand_points_next_to_the_reach():
    arm, q0, kwargs, edges, _ = edge_case("iiwa14", 0, "reach")
    traj = min_jerk(arm, q0, **kwargs)
    verified(arm, traj, kwargs)
    assert traj.info["solver"] == "newton"
