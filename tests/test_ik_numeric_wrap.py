"""solve_numeric on arms whose revolute joints span 2π or more (UR10, UR3: ±2π): the nearest solution.

The search without limits wrapped its solution into the limits at the lowest representative,
[lower, lower + 2π): on a UR every joint a turn below the start, so that the nearest phase
descended to that copy's neighbourhood, 6 rad from q0 for a target 1 cm away, and
``min_jerk(..., cost="joint")`` to such a target was infeasible. The independent truth is the
nearest solution found here by SLSQP from q0 on Pinocchio's forward kinematics of the URDF.
"""

from __future__ import annotations

from unittest import mock

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot_urdf
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

import planner as pl
from planner.ik import numeric_lm

ARMS = {"ur10": "ur_description/urdf/ur10_robot.urdf", "ur3": "ur_description/urdf/ur3_robot.urdf"}


@pytest.fixture(scope="module", params=sorted(ARMS))
def ur(request):
    path = robot_urdf(ARMS[request.param])
    arm = pl.robots.from_urdf(path, tip="tool0")
    model = pin.buildModelFromUrdf(path)
    return arm, model, model.getFrameId("tool0")


def _position(model, frame, q):
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[frame].translation.copy()


def _nearest_by_slsqp(model, frame, target, q0):
    """Return argmin ‖q − q0‖² s.t. p(q) = target, from q0 (a local minimum near q0)."""
    result = minimize(
        lambda q: float(np.sum((q - q0) ** 2)),
        q0,
        jac=lambda q: 2 * (q - q0),
        constraints={"type": "eq", "fun": lambda q: _position(model, frame, q) - target},
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert np.linalg.norm(_position(model, frame, result.x) - target) < 1e-8
    return result.x


@pytest.mark.parametrize("compiled", [True, False], ids=["C", "Python"])
@settings(max_examples=12, deadline=None)
@given(
    q0=st.lists(st.floats(-2.5, 2.5), min_size=6, max_size=6),
    distance=st.floats(0.005, 0.05),
    direction=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
        lambda d: np.linalg.norm(d) > 0.1
    ),
)
def test_a_nearby_position_target_gets_a_nearby_solution(ur, compiled, q0, distance, direction):
    arm, model, frame = ur
    if compiled and numeric_lm.compiled() is None:
        pytest.skip("no C compiler")
    q0 = np.array(q0)
    assume(np.linalg.svd(arm.jacobian(q0)[:3], compute_uv=False)[-1] > 0.03)  # away from singularities
    target = _position(model, frame, q0) + distance * np.asarray(direction) / np.linalg.norm(direction)
    reference = _nearest_by_slsqp(model, frame, target, q0)
    with mock.patch.object(numeric_lm, "compiled", numeric_lm.compiled if compiled else lambda: None):
        q = pl.ik.solve_numeric(arm, target, q0)
    assert arm.within_limits(q)
    assert np.linalg.norm(_position(model, frame, q) - target) < 1e-9
    assert np.linalg.norm(q - q0) <= np.linalg.norm(reference - q0) + 1e-6  # was 6–7 rad


def test_a_joint_cost_reach_of_a_ur_is_feasible(ur):
    """min_jerk to a hand position 5.6 cm from the start: it went to a solution a turn away (infeasible)."""
    arm, model, frame = ur
    q0 = np.array([1.057, 1.143, 0.089, -0.951, -1.205, -0.351])
    target = _position(model, frame, q0) + np.array([0.04, -0.025, 0.03])
    traj = pl.trajopt.min_jerk(arm, q0, target=target, duration=1.5, cost="joint")
    assert np.linalg.norm(_position(model, frame, traj.q[-1]) - target) < 1e-9
    assert np.max(np.abs(traj.q[-1] - q0)) < 1.0
