"""from_urdf where a link and a joint share a name (the SO-100 of example-robot-data: ``gripper``).

Pinocchio gives the URDF two frames ``gripper`` (the hand link and the jaw's joint); its
``getFrameId`` and ``buildReducedModel`` raised a ValueError on them. The independent truth is
Pinocchio's own unreduced model of the file, its BODY frame looked up by type.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot_urdf
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl

SO100 = "so_arm_description/urdf/so100.urdf"


@pytest.fixture(scope="module")
def so100():
    path = robot_urdf(SO100)
    return path, pin.buildModelFromUrdf(path)


def _link_pose(model, name, q_full):
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_full)
    return data.oMf[model.getFrameId(name, pin.FrameType.BODY)].homogeneous


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6))
def test_a_tip_named_like_a_joint_is_the_link(so100, x):
    path, full = so100
    q_full = np.clip(np.array(x), full.lowerPositionLimit, full.upperPositionLimit)
    hand = pl.robots.from_urdf(path, tip="gripper", locked={"gripper": float(q_full[5])})
    assert hand.n == 5 and hand.joint_names == tuple(full.names[1:6])
    np.testing.assert_allclose(hand.fk(q_full[:5]), _link_pose(full, "gripper", q_full), atol=1e-12)
    jaw = pl.robots.from_urdf(path, tip="jaw")  # the joint "gripper" on the chain keeps its name
    assert jaw.joint_names == tuple(full.names[1:])
    np.testing.assert_allclose(jaw.fk(q_full), _link_pose(full, "jaw", q_full), atol=1e-12)


def test_a_reach_of_the_so100_hand(so100):
    path, full = so100
    arm = pl.robots.from_urdf(path, tip="gripper")
    q0 = 0.5 * (arm.lower + arm.upper)
    target = arm.position(q0) + np.array([0.02, 0.0, 0.01])
    traj = pl.trajopt.min_jerk(arm, q0, target=target, duration=1.5, cost="joint")
    q_full = np.append(traj.q[-1], 0.0)
    np.testing.assert_allclose(_link_pose(full, "gripper", q_full)[:3, 3], target, atol=1e-9)
