"""The KUKA LBR iiwa 7 R800 and 14 R820 with their nominal kinematics (SRS arms).

Both are spherical-shoulder / elbow / spherical-wrist (SRS) arms: axes 1–3 meet at the
shoulder S, axes 5–7 at the wrist W, joint 4 is the elbow. At q = 0 the arm stands
straight up along the base z axis; the joint axes are

    z, y, z, −y, z, y, z      (base frame, q = 0)

with the shoulder at height d_bs above the base, the elbow d_se above the shoulder, the
wrist d_ew above the elbow and the flange (``tool0``) d_wf above the wrist [m]:

    ===========  =====  =====  =====  =====
    model        d_bs   d_se   d_ew   d_wf
    ===========  =====  =====  =====  =====
    iiwa 7 R800  0.340  0.400  0.400  0.126
    iiwa 14 R820 0.360  0.420  0.400  0.126
    ===========  =====  =====  =====  =====

Position limits ±170°, ±120°, ±170°, ±120°, ±170°, ±120°, ±175° (both); velocity limits
[deg/s] 98, 98, 100, 130, 140, 180, 180 (iiwa 7) and 85, 85, 100, 75, 130, 135, 135
(iiwa 14), as in KUKA's data sheets and the ROS descriptions.

These are the nominal models, on which the arm-angle closed form is exact. Some URDFs
in circulation differ from them: rtb-data's ``lbr_iiwa_14_r820.urdf`` puts axes 2–4
0.436 mm off axis 1, so its axes 1–3 do not meet and it is not exactly an SRS arm
(:func:`planner.ik.analytic` gives it :class:`planner.ik.near.NearIK`, the nearest SRS arm's
closed form polished on it); :func:`iiwa14` is that URDF without the offset.
"""

from __future__ import annotations

import numpy as np

from planner.robots.arm import Arm
from planner.robots.chains import model_from_axes

__all__ = ["iiwa7", "iiwa14"]

IIWA_JOINTS = [f"iiwa_joint_{i}" for i in range(1, 8)]
IIWA_LIMITS_DEG = np.array([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0])
_AXES = [(0, 0, 1), (0, 1, 0), (0, 0, 1), (0, -1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1)]
_LENGTHS = {"iiwa7": (0.340, 0.400, 0.400, 0.126), "iiwa14": (0.360, 0.420, 0.400, 0.126)}
_VELOCITY_DEG = {
    "iiwa7": (98.0, 98.0, 100.0, 130.0, 140.0, 180.0, 180.0),
    "iiwa14": (85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0),
}


def _iiwa(kind: str) -> Arm:
    d_bs, d_se, d_ew, d_wf = _LENGTHS[kind]
    # offsets from the previous joint [m]: the shoulder joints 1–3 all sit at S, 5–7 at W
    heights = [0.0, d_bs, 0.0, d_se, 0.0, d_ew, 0.0]
    joints = [
        (name, np.array([0.0, 0.0, h]), np.array(axis, dtype=float))
        for name, h, axis in zip(IIWA_JOINTS, heights, _AXES, strict=True)
    ]
    limits = np.radians(IIWA_LIMITS_DEG)
    model = model_from_axes(joints, -limits, limits, tip_offset=np.array([0.0, 0.0, d_wf]), tip="tool0")
    return Arm(model, "tool0", name=kind, v_max=np.radians(_VELOCITY_DEG[kind]))


def iiwa7() -> Arm:
    """Build the LBR iiwa 7 R800, nominal kinematics (module docstring); tip ``tool0``, the flange."""
    return _iiwa("iiwa7")


def iiwa14() -> Arm:
    """Build the LBR iiwa 14 R820, nominal kinematics (module docstring); tip ``tool0``, the flange."""
    return _iiwa("iiwa14")
