"""The proved reach bound (planner/kinematics/reach.py), and hand via points beyond it refused as Unreachable.

Truths computed here, independently of the bound: the farthest in-limit hand position from its
centre by bounded maximization from 41 starts (via_edge.farthest, a lower bound of the true
reach), Pinocchio's FK at random in-limit configurations, and via_edge's reach for the "beyond"
via points (built 1e-6 … 1e-3 m beyond it).

Before this file (main at 4eb5cbe): the "beyond" via points of the iiwa 14 and the Panda ended in
NotConverged (their IK found no configuration, and there was no proved bound to say why), and
with ``seed=`` a via point was not checked by IK at all (IPOPT's InfeasibleProblem or
NotConverged, naming no via point).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_ik_srs_rounded import iiwa_urdf
from via_edge import ARMS, arm_of, edge_case, farthest, reach, shoulder

import planner as pl
from planner.errors import Unreachable
from planner.trajectory import Trajectory
from planner.trajopt import Via, min_jerk


def _rounded_iiwa(tmp_path, digits, offsets=None):
    path = tmp_path / f"iiwa_{digits}.urdf"
    path.write_text(iiwa_urdf(digits, offsets))
    return pl.robots.from_urdf(str(path), tip="tool0")


@pytest.mark.parametrize("name", ARMS)
def test_the_bound_holds_the_farthest_hand_and_is_tight_on_the_exact_arms(name):
    from planner.kinematics.reach import reach_bound

    arm = arm_of(name)
    bound = reach_bound(arm)
    assert np.max(np.abs(bound.centre - shoulder(arm, name))) <= 1e-12
    truth = farthest(arm, bound.centre)[0]
    assert bound.reached <= truth + 1e-12
    assert truth <= bound.radius <= truth + 1e-9


def test_the_bound_holds_on_a_rounded_urdf_within_its_stated_slack(tmp_path):
    from planner.kinematics.reach import reach_bound

    arm = _rounded_iiwa(tmp_path, 4)
    bound = reach_bound(arm)
    truth = farthest(arm, bound.centre)[0]
    assert 0.0 < bound.slack <= 1e-5  # the leading and trailing axes miss the shoulder and tip by ~1e-6 m
    assert truth <= bound.radius <= truth + bound.slack + 1e-9


@pytest.mark.slow
def test_the_bound_holds_on_an_arm_of_no_structure(tmp_path):
    """Every joint origin moved by up to 1 cm: no axis meets the shoulder, the search runs to its budget."""
    from planner.kinematics.reach import MAX_CELLS, reach_bound

    arm = _rounded_iiwa(tmp_path, None, np.random.default_rng(1).uniform(-0.01, 0.01, (7, 3)))
    bound = reach_bound(arm)
    truth = farthest(arm, bound.centre)[0]
    assert bound.cells <= MAX_CELLS + 4096
    assert truth <= bound.radius <= truth + 2e-3


@pytest.mark.parametrize("name", ARMS)
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1))
def test_no_in_limit_configuration_leaves_the_ball(name, seed):
    from planner.kinematics.reach import reach_bound

    arm = arm_of(name)
    bound = reach_bound(arm)
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    # uniform, and near the stretched arm (its limits' corners too)
    Q = [lo + (hi - lo) * rng.uniform(size=arm.n) for _ in range(500)]
    q_star = np.array(reach(name)[1])
    Q += [np.clip(q_star + rng.normal(scale=1e-3, size=arm.n), lo, hi) for _ in range(500)]
    distances = [np.linalg.norm(arm.position(q) - bound.centre) for q in Q]
    assert max(distances) <= bound.radius


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(ARMS),
    seed=st.integers(0, 10**6),
    times=st.sampled_from(["given", "free"]),
    stop=st.booleans(),
)
def test_an_exact_hand_point_beyond_the_reach_is_unreachable_naming_it(name, seed, times, stop):
    arm, q0, kwargs, edges, _ = edge_case(name, seed, "beyond", times=times, stop=stop)
    via = kwargs["via"][edges[0]]
    assert np.linalg.norm(via.value - shoulder(arm, name)) > reach(name)[0]  # the truth
    with pytest.raises(Unreachable, match=rf"via\[{edges[0]}\] .* is out of reach of ") as caught:
        min_jerk(arm, q0, **kwargs)
    assert caught.value.index == edges[0]


@pytest.mark.parametrize("name", ARMS)
def test_a_hand_point_farther_than_its_tolerance_beyond_the_reach_is_unreachable(name):
    arm, q0, kwargs, edges, offsets = edge_case(name, 3, "beyond", times="given")
    i = edges[0]
    v = kwargs["via"][i]
    kwargs["via"][i] = Via.hand(v.value, t=v.t, tol=offsets[0] / 2)
    assert np.linalg.norm(v.value - shoulder(arm, name)) - offsets[0] / 2 > reach(name)[0]
    with pytest.raises(Unreachable, match=rf"via\[{i}\] .* is out of reach of .*its tolerance"):
        min_jerk(arm, q0, **kwargs)


def _seed(arm, q0, kwargs) -> Trajectory:
    """A seed: the straight line in joint space from q0 to the configuration of the target found by IK."""
    q_end = pl.ik.solve_numeric(arm, kwargs["target"], q0)
    t = np.linspace(0.0, kwargs["duration"], 11)
    return Trajectory(t, q0 + np.outer(t / t[-1], q_end - q0))


@pytest.mark.parametrize("name", ["iiwa14", "panda"])
def test_with_a_seed_a_hand_point_beyond_the_reach_is_unreachable_naming_it(name):
    arm, q0, kwargs, edges, _ = edge_case(name, 0, "beyond")
    with pytest.raises(Unreachable, match=rf"via\[{edges[0]}\] .* is out of reach of "):
        min_jerk(arm, q0, seed=_seed(arm, q0, kwargs), **kwargs)


def test_with_a_seed_a_pose_reached_only_outside_the_limits_is_unreachable_naming_it():
    from test_trajopt_via_edge import unreachable

    arm, q0, kwargs, edges, _ = edge_case("iiwa14", 0, "outside")
    assert unreachable("iiwa14", "outside", kwargs, edges)
    with pytest.raises(Unreachable, match=rf"via\[{edges[0]}\] \(hand pose via point"):
        min_jerk(arm, q0, seed=_seed(arm, q0, kwargs), **kwargs)


def test_a_solver_error_names_the_hand_points_next_to_the_reach():
    """The clause added to a solver's error through via points (min_jerk._edge_hint)."""
    import importlib

    mj = importlib.import_module("planner.trajopt.min_jerk")
    arm, q0, kwargs, edges, _ = edge_case("panda", 1, "reach", times="free", stop=True)
    pb = mj._problem(
        arm, q0, kwargs["target"], None, 2.0, 50, "hand", None, None, None, None, None, 1e-4, kwargs["via"]
    )
    hint = mj._edge_hint(pb, {})
    c, r = shoulder(arm, "panda"), reach("panda")[0]
    for i, v in enumerate(kwargs["via"]):
        inside = r - np.linalg.norm(v.value - c)  # the truth's reach: the bound is within 1e-9 m of it
        assert (f"via[{i}] " in hint) == (inside <= 1e-3), (i, inside, hint)
    assert all(f"via[{i}] " in hint for i in edges)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_free_times_through_hand_points_next_to_the_panda_reach_with_a_stop(seed):
    """Main at 4eb5cbe: seed 0 NotConverged after IPOPT's 1000 iterations (87–180 s wall).

    Seed 1 InfeasibleProblem; neither error named a via point.
    """
    from test_trajopt_via_edge import outcome

    arm, q0, kwargs, edges, _ = edge_case("panda", seed, "reach", times="free", stop=True)
    result = outcome(arm, q0, kwargs, edges)  # verified, or a PlannerError naming an edge via point
    if seed == 0:
        assert result == "answer"
