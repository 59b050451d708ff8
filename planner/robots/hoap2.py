"""The 4-DOF arm of the HOAP-2 humanoid used by Hersch & Billard.

The paper names the joints (shoulder flexion-extension SFE, abduction-adduction SAA,
humeral rotation SHR, elbow EB) but gives no dimensions or limits. The defaults here
are **approximate**, chosen for a 50 cm humanoid:

* base frame at the right shoulder: x forward, y to the robot's left (towards the
  torso), z up; at q = 0 the arm hangs straight down;
* SFE about −y (positive raises the arm forward), SAA about −x (positive raises it
  sideways, away from the torso), SHR about the upper-arm axis z (positive turns the
  forearm inwards), EB about −y (positive flexes the elbow forwards);
* upper arm ``l_u`` = 0.10 m, forearm to hand ``l_f`` = 0.13 m;
* limits (degrees): SFE −90…150, SAA −5…95, SHR −90…90, EB 0…115.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput
from planner.robots.arm import Arm
from planner.robots.chains import model_from_axes

HOAP2_JOINTS = ["SFE", "SAA", "SHR", "EB"]
HOAP2_LOWER_DEG = (-90.0, -5.0, -90.0, 0.0)
HOAP2_UPPER_DEG = (150.0, 95.0, 90.0, 115.0)


def hoap2(
    *,
    l_u: float = 0.10,
    l_f: float = 0.13,
    lower_deg=HOAP2_LOWER_DEG,
    upper_deg=HOAP2_UPPER_DEG,
) -> Arm:
    """The HOAP-2 arm (approximate dimensions, see the module docstring)."""
    for key, value in (("l_u", l_u), ("l_f", l_f)):
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
            raise InvalidInput(f"{key} must be a positive finite length in metres, got {value!r}")
    lower = np.radians(np.asarray(lower_deg, dtype=float))
    upper = np.radians(np.asarray(upper_deg, dtype=float))
    if lower.shape != (4,) or upper.shape != (4,) or not np.all(lower < upper):
        raise InvalidInput("hoap2 limits must be 4 values each, with lower_deg < upper_deg")
    zero = np.zeros(3)
    joints = [
        ("SFE", zero, np.array([0.0, -1.0, 0.0])),
        ("SAA", zero, np.array([-1.0, 0.0, 0.0])),
        ("SHR", zero, np.array([0.0, 0.0, 1.0])),
        ("EB", np.array([0.0, 0.0, -l_u]), np.array([0.0, -1.0, 0.0])),
    ]
    model = model_from_axes(joints, lower, upper, tip_offset=np.array([0.0, 0.0, -l_f]))
    return Arm(model, "hand", name="hoap2")
