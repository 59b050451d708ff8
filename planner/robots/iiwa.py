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

Collision geometry (:func:`iiwa_bodies`; approximate, not KUKA's meshes): capsules along the
links in the joint frames, radii from the data sheets' link diameters:

=========  =====  ==================================================  ==========
body       joint  capsule axis [m]                                    radius [m]
=========  =====  ==================================================  ==========
base       0      (0, 0, 0.1) → (0, 0, d_bs − 0.1): the column         0.09
upper_arm  3      (0, 0, 0) → (0, 0, d_se): shoulder S to elbow        0.07
forearm    5      (0, 0, 0) → (0, 0, d_ew): elbow to wrist W           0.065
flange     7      (0, 0, 0) → (0, 0, d_wf − 0.05): wrist to flange     0.05
=========  =====  ==================================================  ==========

The column starts 1 cm above the base plane z = 0, so a table top there does not touch it.
Never checked: the pairs joined at a joint, whose capsules overlap there (base – upper arm,
upper arm – forearm, forearm – flange).
"""

from __future__ import annotations

import numpy as np

from planner.collision.bodies import Body
from planner.robots.arm import Arm
from planner.robots.capsules import CapsuleGeometry, capsule_between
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
    lengths = (("d_bs", d_bs), ("d_ew", d_ew), ("d_se", d_se), ("d_wf", d_wf))
    geometry = CapsuleGeometry(iiwa_bodies, lengths, name=kind)
    return Arm(model, "tool0", name=kind, v_max=np.radians(_VELOCITY_DEG[kind]), geometry=geometry)


def iiwa_bodies(*, d_bs: float, d_se: float, d_ew: float, d_wf: float) -> tuple[tuple[Body, ...], list]:
    """Return the iiwa's capsule bodies and its never-checked pairs (module table) [m]."""
    bodies = (
        Body("base", 0, (capsule_between((0.0, 0.0, 0.1), (0.0, 0.0, d_bs - 0.1), 0.09, name="base"),)),
        Body("upper_arm", 3, (capsule_between((0.0, 0.0, 0.0), (0.0, 0.0, d_se), 0.07, name="upper_arm"),)),
        Body("forearm", 5, (capsule_between((0.0, 0.0, 0.0), (0.0, 0.0, d_ew), 0.065, name="forearm"),)),
        Body("flange", 7, (capsule_between((0.0, 0.0, 0.0), (0.0, 0.0, d_wf - 0.05), 0.05, name="flange"),)),
    )
    return bodies, [("base", "upper_arm"), ("upper_arm", "forearm"), ("forearm", "flange")]


def iiwa7() -> Arm:
    """Build the LBR iiwa 7 R800, nominal kinematics (module docstring); tip ``tool0``, the flange."""
    return _iiwa("iiwa7")


def iiwa14() -> Arm:
    """Build the LBR iiwa 14 R820, nominal kinematics (module docstring); tip ``tool0``, the flange."""
    return _iiwa("iiwa14")
