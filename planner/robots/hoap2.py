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

Collision geometry (:func:`hoap2_bodies`, plausible sizes scaled by ``l_u``, ``l_f``; see
``docs/collision.md``), capsules in the joint frames (which keep the base orientation at q = 0):

=========  =====  ===========================================  ================
body       joint  capsule axis [m]                             radius [m]
=========  =====  ===========================================  ================
torso      0      x = 0, y = y_t, z from −2.2 l_u to −0.6 l_u  r_t = 0.5 l_u
upper_arm  3      (0, 0, 0) → (0, 0, −l_u): shoulder to elbow  r_u = 0.25 l_u
forearm    4      (0, 0, 0) → (0, 0, −(l_f − r_f)): to the hand  r_f = 0.17 l_f
=========  =====  ===========================================  ================

with the torso's side y_t − r_t = 0.5 l_u from the shoulder (at the defaults a torso 10 cm
across centred 10 cm towards the midline, its top 1 cm below the shoulder). Never checked:
upper arm – forearm (joined at the elbow, where their capsules overlap). The torso is checked
against both links: the arm hanging at SAA = −5° clears it by about 1 cm, and a forearm turned
across the chest (SHR and EB flexed) meets it.
"""

from __future__ import annotations

import numpy as np

from planner._checks import MAX_LENGTH, MIN_LENGTH, as_limits, check_positive
from planner.collision.bodies import Body
from planner.errors import InvalidInput
from planner.robots.arm import Arm
from planner.robots.capsules import CapsuleGeometry, capsule_between
from planner.robots.chains import model_from_axes

HOAP2_JOINTS = ["SFE", "SAA", "SHR", "EB"]
HOAP2_LOWER_DEG = (-90.0, -5.0, -90.0, 0.0)
HOAP2_UPPER_DEG = (150.0, 95.0, 90.0, 115.0)
MAX_LIMIT_DEG = 360.0  # |lower_deg|, |upper_deg| ≤ one turn


def hoap2(
    *,
    l_u: float = 0.10,
    l_f: float = 0.13,
    lower_deg=HOAP2_LOWER_DEG,
    upper_deg=HOAP2_UPPER_DEG,
) -> Arm:
    """Build the HOAP-2 arm (approximate dimensions, see the module docstring)."""
    l_u = check_positive(l_u, "l_u [m]", min=MIN_LENGTH, max=MAX_LENGTH)
    l_f = check_positive(l_f, "l_f [m]", min=MIN_LENGTH, max=MAX_LENGTH)
    lower_deg, upper_deg = as_limits(lower_deg, upper_deg, 4, "hoap2 limits [deg]")
    if np.any(np.abs(lower_deg) > MAX_LIMIT_DEG) or np.any(np.abs(upper_deg) > MAX_LIMIT_DEG):
        raise InvalidInput(f"hoap2 limits [deg]: expected values within ±{MAX_LIMIT_DEG:g}°")
    lower, upper = np.radians(lower_deg), np.radians(upper_deg)
    zero = np.zeros(3)
    joints = [
        ("SFE", zero, np.array([0.0, -1.0, 0.0])),
        ("SAA", zero, np.array([-1.0, 0.0, 0.0])),
        ("SHR", zero, np.array([0.0, 0.0, 1.0])),
        ("EB", np.array([0.0, 0.0, -l_u]), np.array([0.0, -1.0, 0.0])),
    ]
    model = model_from_axes(joints, lower, upper, tip_offset=np.array([0.0, 0.0, -l_f]))
    geometry = CapsuleGeometry(hoap2_bodies, (("l_f", l_f), ("l_u", l_u)), name="hoap2")
    return Arm(model, "hand", name="hoap2", geometry=geometry)


def hoap2_bodies(*, l_u: float, l_f: float) -> tuple[tuple[Body, ...], list]:
    """Return the HOAP-2 arm's capsule bodies and its never-checked pairs (module table) [m]."""
    r_t, r_u, r_f = 0.5 * l_u, 0.25 * l_u, 0.17 * l_f
    y_t = 0.5 * l_u + r_t
    torso = capsule_between((0.0, y_t, -2.2 * l_u), (0.0, y_t, -0.6 * l_u), r_t, name="torso")
    bodies = (
        Body("torso", 0, (torso,)),
        Body("upper_arm", 3, (capsule_between((0.0, 0.0, 0.0), (0.0, 0.0, -l_u), r_u, name="upper_arm"),)),
        Body("forearm", 4, (capsule_between((0.0, 0.0, 0.0), (0.0, 0.0, r_f - l_f), r_f, name="forearm"),)),
    )
    return bodies, [("upper_arm", "forearm")]
