"""The 7-DOF arm of ARMAR (Asfour & Dillmann, Table I), standard DH (eq. 1), and its capsule bodies.

Collision geometry (:func:`armar7_bodies`; the paper gives none, so these are plausible
humanoid sizes scaled by the link lengths, see ``docs/collision.md``). The base frame has x
forward, z up along the θ1 axis, +y towards the body's midline (the arm's side is −y, as in the
human-like posture's azimuth χ). In each joint frame (DH frame i − 1 turned by θ_i):

=========  =====  ======================================  ==================
body       joint  capsule axis [m]                        radius [m]
=========  =====  ======================================  ==================
torso      0      x = 0, y = y_t, z from −1.5 l_u to −r_t  r_t = 0.45 l_u
shoulder   1      (0, 0, 0) → (l_s, 0, 0): O to S          r_s = 0.2 l_u
upper_arm  3      (0, 0, 0) → (0, 0, l_u): S to elbow      r_u = l_u / 6
forearm    5      (0, 0, 0) → (0, 0, l_f): elbow to wrist  r_f = l_f / 7
hand       7      (0, 0, 0) → (l_h − r_h, 0, 0)            r_h = 0.3 l_h
=========  =====  ======================================  ==================

with the torso's side y_t − r_t = l_s + r_s + l_u / 30, just beyond the circle the shoulder
sweeps about the θ1 axis (at the defaults: a torso 27 cm across whose side is 17 cm from the
axis, its top at the shoulder's height). Never checked: the pairs joined by a joint (shoulder –
upper arm, upper arm – forearm, forearm – hand, whose capsules overlap at the joint) and torso –
shoulder (the shoulder stays within l_s + r_s of the θ1 axis and |z| ≤ r_s: it cannot reach the
torso at any θ1).
"""

from __future__ import annotations

import numpy as np

from planner._checks import MAX_LENGTH, MIN_LENGTH, check_positive
from planner.collision.bodies import Body
from planner.kinematics.dh import DHTable
from planner.robots.arm import Arm
from planner.robots.capsules import CapsuleGeometry, capsule_between
from planner.robots.chains import model_from_dh

ARMAR_JOINTS = ["theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta7"]

# Table I ranges in degrees; θ7's printed "45° … 45°" read as −45° … 45°
# (docs/errata.md#asfour-dillmann-table-1-theta7).
ARMAR_RANGES_DEG = [(-90, 90), (-90, 90), (-230, 90), (0, 145), (0, 350), (-45, 45), (-45, 45)]


def _length(value, name: str) -> float:
    """Check a link length [m] in [MIN_LENGTH, MAX_LENGTH] (planner._checks' caps)."""
    return check_positive(value, f"{name} [m]", min=MIN_LENGTH, max=MAX_LENGTH)


def armar7_dh(*, l_s: float = 0.10, l_u: float = 0.30, l_f: float = 0.28, l_h: float = 0.12) -> DHTable:
    """Table I of Asfour & Dillmann as a :class:`DHTable` (lengths in metres).

    ====  ============  =====  ====  ====
    i     θ_i           α_i    a_i   d_i
    ====  ============  =====  ====  ====
    1     θ1            −90°   l_s   0
    2     θ2 − 90°      −90°   0     0
    3     θ3 + 90°       90°   0     l_u
    4     θ4            −90°   0     0
    5     θ5             90°   0     l_f
    6     θ6 + 90°      −90°   0     0
    7     θ7             90°   l_h   0
    ====  ============  =====  ====  ====
    """
    lengths = {"l_s": l_s, "l_u": l_u, "l_f": l_f, "l_h": l_h}
    lengths = {key: _length(value, key) for key, value in lengths.items()}
    l_s, l_u, l_f, l_h = (lengths[k] for k in ("l_s", "l_u", "l_f", "l_h"))
    deg = np.pi / 180.0
    ranges = np.array(ARMAR_RANGES_DEG, dtype=float) * deg
    return DHTable(
        a=np.array([l_s, 0, 0, 0, 0, 0, l_h], dtype=float),
        alpha=np.array([-90, -90, 90, -90, 90, -90, 90], dtype=float) * deg,
        d=np.array([0, 0, l_u, 0, l_f, 0, 0], dtype=float),
        offset=np.array([0, -90, 90, 0, 0, 90, 0], dtype=float) * deg,
        lower=ranges[:, 0].copy(),
        upper=ranges[:, 1].copy(),
        lengths={key: float(value) for key, value in lengths.items()},
    )


def armar7(*, l_s: float = 0.10, l_u: float = 0.30, l_f: float = 0.28, l_h: float = 0.12) -> Arm:
    """Build the ARMAR arm from its shoulder, upper-arm, forearm and hand lengths in metres.

    The link lengths are not in the paper; the defaults are plausible humanoid values
    (docs/errata.md#asfour-dillmann-link-lengths). ``arm.dh`` keeps the table for the closed-form IK.
    """
    table = armar7_dh(l_s=l_s, l_u=l_u, l_f=l_f, l_h=l_h)
    geometry = CapsuleGeometry(armar7_bodies, tuple(sorted(table.lengths.items())), name="armar7")
    model = model_from_dh(table, names=ARMAR_JOINTS, tip="tcp")
    return Arm(model, "tcp", name="armar7", dh=table, geometry=geometry)


def armar7_bodies(*, l_s: float, l_u: float, l_f: float, l_h: float) -> tuple[tuple[Body, ...], list]:
    """Return the ARMAR arm's capsule bodies and its never-checked pairs (module table) [m]."""
    r_t, r_s, r_u, r_f, r_h = 0.45 * l_u, 0.2 * l_u, l_u / 6.0, l_f / 7.0, 0.3 * l_h
    y_t = l_s + r_s + l_u / 30.0 + r_t
    hand = l_h - r_h  # the hand's capsule ends at the TCP
    bodies = (
        Body("torso", 0, (capsule_between((0.0, y_t, -1.5 * l_u), (0.0, y_t, -r_t), r_t, name="torso"),)),
        Body("shoulder", 1, (capsule_between((0.0, 0.0, 0.0), (l_s, 0.0, 0.0), r_s, name="shoulder"),)),
        Body("upper_arm", 3, (capsule_between((0.0, 0.0, 0.0), (0.0, 0.0, l_u), r_u, name="upper_arm"),)),
        Body("forearm", 5, (capsule_between((0.0, 0.0, 0.0), (0.0, 0.0, l_f), r_f, name="forearm"),)),
        Body("hand", 7, (capsule_between((0.0, 0.0, 0.0), (hand, 0.0, 0.0), r_h, name="hand"),)),
    )
    joined = [("shoulder", "upper_arm"), ("upper_arm", "forearm"), ("forearm", "hand")]
    return bodies, [("torso", "shoulder"), *joined]
