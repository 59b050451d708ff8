"""from_urdf and ``<mimic>`` joints: example-robot-data's Panda, whose right finger follows the left.

Pinocchio's model makes ``panda_finger_joint2`` a joint of its own; from_urdf loaded it as an
arm joint (tip ``panda_rightfinger``: 8 joints, the finger moving by itself) and, locking the
left finger open, left the right one closed (``locked={"panda_finger_joint1": 0.03}``: the
right finger's collision body 3 cm from where the robot has it). The independent truth is
Pinocchio's unreduced model with both fingers set as the URDF's mimic says.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot_urdf
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl

PANDA = "panda_description/urdf/panda.urdf"


@pytest.fixture(scope="module")
def panda():
    path = robot_urdf(PANDA)
    return path, pin.buildModelFromUrdf(path)


def _full(model, q7, finger):
    """Pinocchio's configuration of the whole Panda: the arm's q7 and both fingers at ``finger``."""
    q = pin.neutral(model)
    for name, value in [(f"panda_joint{i + 1}", v) for i, v in enumerate(q7)] + [
        ("panda_finger_joint1", finger),
        ("panda_finger_joint2", finger),  # <mimic joint="panda_finger_joint1" multiplier="1" offset="0"/>
    ]:
        q[model.joints[model.getJointId(name)].idx_q] = value
    return q


def _frame(model, q, name):
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(name, pin.FrameType.BODY)].homogeneous


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=7, max_size=7), st.floats(0.0, 0.04))
def test_the_right_finger_follows_the_locked_left_one(panda, q7, finger):
    path, full = panda
    q7 = np.clip(q7, full.lowerPositionLimit[:7], full.upperPositionLimit[:7])
    tip = pl.robots.from_urdf(path, tip="panda_rightfinger", locked={"panda_finger_joint1": finger})
    assert tip.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))  # the finger is not a joint
    np.testing.assert_allclose(
        tip.fk(q7), _frame(full, _full(full, q7, finger), "panda_rightfinger"), atol=1e-12
    )


def test_the_collision_bodies_of_both_fingers_sit_where_the_mimic_puts_them(panda):
    """Each finger's shapes, seen from Pinocchio's link frame, are where they are with the fingers closed."""
    path, full = panda
    q7 = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.7])

    def in_link(finger):
        arm = pl.robots.from_urdf(path, tip="panda_hand", locked={"panda_finger_joint1": finger})
        data = arm.model.createData()
        pin.forwardKinematics(arm.model, data, q7)
        last = data.oMi[7].homogeneous  # the bodies are placed in joint 7's frame
        out = {}
        for name in ("panda_leftfinger", "panda_rightfinger"):
            body = next(b for b in arm.geometry.bodies if b.name == name)
            out[name] = (
                np.linalg.inv(_frame(full, _full(full, q7, finger), name)) @ last @ body.shapes[0].pose
            )
        return out

    closed, open_ = in_link(0.0), in_link(0.03)
    for name in closed:
        np.testing.assert_allclose(open_[name], closed[name], atol=1e-9)  # the right one was 3 cm off


def test_a_joint_that_follows_an_arm_joint_is_refused(panda):
    path, _ = panda
    with pytest.raises(pl.InvalidInput, match="panda_finger_joint2.*follows.*panda_finger_joint1"):
        pl.robots.from_urdf(path, tip="panda_leftfinger")  # finger 1 an arm joint, finger 2 not
    with pytest.raises(pl.InvalidInput, match="follows"):
        pl.robots.from_urdf(
            path, tip="panda_hand", locked={"panda_finger_joint1": 0.01, "panda_finger_joint2": 0.02}
        )
