"""Building Pinocchio models for the shipped arms: from a DH table, or from joint axes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from planner.kinematics.dh import DHTable


def _se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(np.asarray(T[:3, :3], dtype=float), np.asarray(T[:3, 3], dtype=float))


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _link(d: float, a: float, alpha: float) -> np.ndarray:
    """Tz(d) · Tx(a) · Rx(α): the constant part of a DH matrix after the joint rotation."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0, a], [0.0, c, -s, 0.0], [0.0, s, c, d], [0.0, 0.0, 0.0, 1.0]])


def model_from_dh(table: DHTable, *, names: list[str], tip: str = "tcp") -> pin.Model:
    """Pinocchio model whose joint j is Rz about the DH z axis, placed so that

        T(q) = Π_i Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(α_i)   (Asfour & Dillmann eq. 1–2).

    Joint j's placement is (link of joint j−1) · Rz(offset_j); the tip frame carries the
    last link's Tz Tx Rx.
    """
    model = pin.Model()
    parent = 0
    previous = np.eye(4)
    for i in range(table.n):
        placement = previous @ _rz(table.offset[i])
        parent = model.addJoint(
            parent,
            pin.JointModelRZ(),
            _se3(placement),
            names[i],
            np.zeros(1),
            np.full(1, 1e3),
            np.array([table.lower[i]]),
            np.array([table.upper[i]]),
        )
        previous = _link(table.d[i], table.a[i], table.alpha[i])
    model.addFrame(pin.Frame(tip, parent, 0, _se3(previous), pin.FrameType.OP_FRAME))
    return model


def model_from_axes(
    joints: list[tuple[str, np.ndarray, np.ndarray]],
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    tip_offset: np.ndarray,
    tip: str = "hand",
) -> pin.Model:
    """Serial model from (name, offset (3,) from the previous joint, unit axis (3,)).

    Joint frames keep the base orientation at q = 0 (placements are pure translations).
    """
    model = pin.Model()
    parent = 0
    for i, (name, offset, axis) in enumerate(joints):
        parent = model.addJoint(
            parent,
            pin.JointModelRevoluteUnaligned(np.asarray(axis, dtype=float)),
            pin.SE3(np.eye(3), np.asarray(offset, dtype=float)),
            name,
            np.zeros(1),
            np.full(1, 1e3),
            np.array([lower[i]]),
            np.array([upper[i]]),
        )
    model.addFrame(
        pin.Frame(
            tip, parent, 0, pin.SE3(np.eye(3), np.asarray(tip_offset, dtype=float)), pin.FrameType.OP_FRAME
        )
    )
    return model
