"""Recognizing an SRS arm (spherical shoulder, elbow, spherical wrist) from its joint axes.

At q = 0 every joint j of an :class:`~planner.robots.Arm` has a world axis line
(point p_j, unit direction ω_j), read from the chain of joint placements, and the chain
is the product of exponentials

    T(q) = e^{ξ1 θ1} ⋯ e^{ξ7 θ7} M,     ξ_j = (ω_j, p_j),  M = T(0).

The arm is SRS when it has 7 revolute joints and

* axes 1, 2, 3 meet in one point S (the shoulder) with ω1 ⊥ ω2 and ω2 ⊥ ω3,
* axes 5, 6, 7 meet in one point W0 (the wrist centre at q = 0) with ω5 ⊥ ω6, ω6 ⊥ ω7,
* joint 4 changes the shoulder–wrist distance |S − e^{ξ4 θ4} W0| (an elbow),

each within 1e-9 m / 1e-9 rad. :func:`recognize` returns those parameters (else None);
:func:`describe` says in words what the arm is instead.

**Reach margin.** Within that tolerance the axes need not meet exactly (a URDF that writes
π/2 as 1.57079632679 misses by ~1e-12 m). Let r_j be the distance of axis j from S
(j = 1, 2, 3) or from W0 (j = 5, 6, 7). A rotation about axis j moves S (W0) by at most
the chord 2 r_j, so for every q the wrist centre W = G W0 of the pose satisfies

    | |W − S| − |S − e^{ξ4 θ4} W0| |  ≤  ε = 2 Σ_{j ≠ 4} r_j  (+ rounding),

and the elbow equation bounds |S − e^{ξ4 θ4} W0| exactly. ``SrsParams.reach_margin`` is
that ε plus a rounding allowance (64 ulp of the arm's size): a pose whose |W − S| is
more than ε outside the elbow's range is *proved* out of reach; within ε of it the elbow
is taken stretched (folded) and the answer is checked by forward kinematics as always.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["SrsParams", "recognize", "describe", "joint_lines"]

TOL = 1e-9  # m and rad: the structure must hold this exactly
_ROUNDING_ULPS = 64.0  # the reach margin's rounding allowance, in ulp of the arm's size


@dataclass(frozen=True)
class SrsParams:
    """Kinematic parameters of an SRS arm (base frame, q = 0).

    Attributes
    ----------
    omega : ndarray (7, 3)
        Unit joint axes ω_j at q = 0.
    points : ndarray (7, 3)
        A point p_j on each axis [m].
    shoulder : ndarray (3,)
        S, where axes 1–3 meet [m].
    wrist : ndarray (3,)
        W0, where axes 5–7 meet at q = 0 [m].
    home : ndarray (4, 4)
        M = T(0), the tip pose at q = 0.
    placements : ndarray (7, 4, 4)
        The joint placements of the model (the independent FK of the check).
    axes : ndarray (7, 3)
        Joint axes in their own joint frames.
    tip : ndarray (4, 4)
        The tip frame's placement on the last joint.
    lower, upper : ndarray (7,)
        Joint limits [rad].
    upper_arm, forearm : float
        |E0 − S| and |W0 − E0| [m], E0 the foot of S on axis 4 (the elbow point).
    gaps : ndarray (7,)
        r_j: the distance of axis j from S (j = 1…3) or W0 (j = 5…7) [m]; 0 for joint 4.
    reach_margin : float
        ε = 2 Σ r_j plus the rounding allowance [m] (module docstring): how far |W − S|
        may lie outside the elbow's range for a pose the arm reaches.
    misfit : float
        How far the arm is from an exact SRS arm: the largest r_j [m] and |cos| of the
        four angles that should be right angles (≤ 1e-9 for every recognized arm).
    """

    omega: np.ndarray
    points: np.ndarray
    shoulder: np.ndarray
    wrist: np.ndarray
    home: np.ndarray
    placements: np.ndarray
    axes: np.ndarray
    tip: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    upper_arm: float
    forearm: float
    gaps: np.ndarray
    reach_margin: float
    misfit: float


def joint_lines(arm) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[bool]]:
    """Return the world axis lines of every joint at q = 0.

    World axis lines of every joint at q = 0: directions (n, 3), points (n, 3), the tip
    pose M (4, 4) and which joints are revolute.
    """
    T = np.eye(4)
    omega, points, revolute = [], [], []
    for joint in arm.joints:
        T = T @ joint.placement
        omega.append(T[:3, :3] @ joint.axis / np.linalg.norm(joint.axis))
        points.append(T[:3, 3].copy())
        revolute.append(bool(joint.revolute))
    return np.array(omega), np.array(points), T @ arm.tip_placement, revolute


def _line_gap(p1, u1, p2, u2) -> tuple[float, np.ndarray]:
    """Return the distance between two lines and the midpoint of their closest points.

    Distance [m] between two lines (point, unit direction) and the midpoint of their
    closest points (for parallel lines: the distance, and p1).
    """
    n = np.cross(u1, u2)
    nn = float(n @ n)
    d = p2 - p1
    if nn < 1e-24:
        off = d - (d @ u1) * u1
        return float(np.linalg.norm(off)), p1.copy()
    t1 = float(np.cross(d, u2) @ n) / nn
    t2 = float(np.cross(d, u1) @ n) / nn
    a, b = p1 + t1 * u1, p2 + t2 * u2
    return float(np.linalg.norm(a - b)), 0.5 * (a + b)


def _meeting_point(omega, points, idx) -> tuple[float, np.ndarray]:
    """Return the point where three axes meet, and how far they miss it.

    The point where the axes ``idx`` (three) meet, and the largest distance [m] between
    two of them or of any of them from that point.
    """
    i, j, _ = idx
    _, x = _line_gap(points[i], omega[i], points[j], omega[j])
    worst = 0.0
    for m in idx:
        off = x - points[m]
        worst = max(worst, float(np.linalg.norm(off - (off @ omega[m]) * omega[m])))
    for a, b in ((0, 1), (1, 2), (0, 2)):
        gap, _ = _line_gap(points[idx[a]], omega[idx[a]], points[idx[b]], omega[idx[b]])
        worst = max(worst, gap)
    return worst, x


def _elbow_swing(omega, points, S, W0) -> float:
    """Half the range of |S − e^{ξ4 θ4} W0|² over θ4 [m²]: √(A² + B²) of the elbow equation."""
    w4, p4 = omega[3], points[3]
    p, r = W0 - p4, S - p4
    a = r @ p - (r @ w4) * (w4 @ p)
    b = r @ np.cross(w4, p)
    return float(math.hypot(a, b))


def _analyse(arm) -> tuple[SrsParams | None, str]:
    """(params, '') for an SRS arm, else (None, what the structure is instead)."""
    n = getattr(arm, "n", None)
    joints = getattr(arm, "joints", None)
    if n is None or joints is None:
        return None, f"{arm!r} is not a planner Arm"
    omega, points, home, revolute = joint_lines(arm)
    kinds = f"{sum(revolute)} revolute" + (f" and {n - sum(revolute)} prismatic" if not all(revolute) else "")
    if n != 7 or not all(revolute):
        return None, f"{n} joints ({kinds}), not 7 revolute"
    head = "7 revolute joints"
    s_gap, S = _meeting_point(omega, points, (0, 1, 2))
    if s_gap > TOL:
        return None, (f"{head}; axes 1-3 do not meet in a point (shoulder offset {s_gap:.6g} m), so not SRS")
    w_gap, W0 = _meeting_point(omega, points, (4, 5, 6))
    if w_gap > TOL:
        return None, f"{head}; axes 5-7 do not meet in a point (wrist offset {w_gap:.6g} m), so not SRS"
    cosines = []
    for a, b in ((0, 1), (1, 2), (4, 5), (5, 6)):
        c = abs(float(omega[a] @ omega[b]))
        cosines.append(c)
        if c > TOL:
            return None, (
                f"{head}; axes {a + 1} and {b + 1} meet but are not perpendicular "
                f"(angle {math.degrees(math.acos(min(c, 1.0))):.6g}°), so not SRS"
            )
    if np.linalg.norm(W0 - S) <= TOL or _elbow_swing(omega, points, S, W0) <= TOL:
        return None, f"{head}; joint 4 does not change the shoulder-wrist distance (no elbow), so not SRS"
    w4, p4 = omega[3], points[3]
    E0 = p4 + ((S - p4) @ w4) * w4
    gaps = np.zeros(7)
    for j in (0, 1, 2, 4, 5, 6):
        off = (S if j < 3 else W0) - points[j]
        gaps[j] = float(np.linalg.norm(off - (off @ omega[j]) * omega[j]))
    size = float(np.abs(points).max() + np.abs(home[:3, 3]).max() + np.linalg.norm(W0 - S))
    params = SrsParams(
        omega=omega,
        points=points,
        shoulder=S,
        wrist=W0,
        home=home,
        placements=np.array([j.placement for j in arm.joints]),
        axes=np.array([j.axis / np.linalg.norm(j.axis) for j in arm.joints]),
        tip=np.array(arm.tip_placement, dtype=float),
        lower=np.array(arm.lower, dtype=float),
        upper=np.array(arm.upper, dtype=float),
        upper_arm=float(np.linalg.norm(E0 - S)),
        forearm=float(np.linalg.norm(W0 - E0)),
        gaps=gaps,
        reach_margin=2.0 * float(gaps.sum()) + _ROUNDING_ULPS * float(np.spacing(max(size, 1.0))),
        misfit=max(float(gaps.max()), *cosines),
    )
    return params, ""


def recognize(arm) -> SrsParams | None:
    """Return the SRS parameters of ``arm`` (see the module docstring), or None when it is not SRS."""
    return _analyse(arm)[0]


def describe(arm) -> str:
    """Describe the arm's structure in a sentence: '' for an SRS arm, else why it is not SRS."""
    return _analyse(arm)[1]
