"""Recognition of the Franka Emika Panda's kinematic structure from an arm's joint placements.

The Panda chain in modified (Craig) DH form: joint j's placement relative to the frame
of joint j − 1 is M_j = Rx(α_j) · Tx(a_j) · Tz(d_j), and its motion is Rz(q_j), with

    j    1     2      3      4      5      6      7
    α    —   −π/2   +π/2   +π/2   −π/2   +π/2   +π/2
    a    —     0      0     a4     a5      0     a7
    d    —     0     d3      0     d5      0      0

(Panda: d3 = 0.316, a4 = 0.0825, a5 = −0.0825, d5 = 0.384, a7 = 0.088 m). Joint 1's
placement M_1 is any rigid transform (it carries d1 = 0.333 m); its origin is the
shoulder point S, where the axes of joints 1, 2 and 3 meet. The tip frame is any fixed
transform after joint 7 of the form Rz(φ) · Tz(d_t): a turn about the joint-7 (flange)
axis and a shift along it (``panda_link8``: φ = 0, d_t = 0.107; ``panda_hand``:
φ = −π/4; ``panda_hand_tcp``: d_t = 0.2104).

The closed form also needs |d5| > √(d3² + a4²) (the Panda: 0.384 > 0.3267 m): then the
component of S→W along the joint-5 axis, d5 + d3 cos q4 − a4 sin q4, never vanishes and
the arm-plane angle is never undetermined (see :mod:`planner.ik.panda.closed_form`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PandaParams", "recognize", "STRUCTURE_TOL", "EXACT_TOL"]

STRUCTURE_TOL = 1e-9  # m and rad: a placement matches the structure within this
EXACT_TOL = 1e-13  # m and rad: a placement this close to the structure is on it (else PandaParams.chain)

_ALPHA = (-0.5 * math.pi, 0.5 * math.pi, 0.5 * math.pi, -0.5 * math.pi, 0.5 * math.pi, 0.5 * math.pi)
# which of (a_j, d_j), j = 2..7, must vanish
_ZERO_A = (True, True, False, False, True, False)
_ZERO_D = (True, False, True, False, True, True)


@dataclass(frozen=True)
class PandaParams:
    """Kinematic parameters of a Panda-like arm (lengths in metres, angles in radians).

    ``base`` (4, 4) is joint 1's placement (the shoulder frame in the base frame);
    ``tip_angle`` φ and ``tip_offset`` d_t give the tip frame Rz(φ) · Tz(d_t) after joint 7;
    ``lower``, ``upper`` (7,) are the joint limits. ``chain`` (7, 4, 4) holds the placements
    of joints 2 … 7 and the tip as the arm has them when one is more than ``EXACT_TOL`` off the
    ideal structure (a URDF with rounded constants; :mod:`planner.ik.panda.correction`), else
    None.
    """

    base: np.ndarray
    d3: float
    a4: float
    a5: float
    d5: float
    a7: float
    tip_angle: float
    tip_offset: float
    lower: np.ndarray
    upper: np.ndarray
    chain: np.ndarray | None = None

    @property
    def elbow_singular(self) -> tuple[float, ...]:
        """The q4 [rad] within q4's limits (± 1e-9) where joint 5's axis passes through the shoulder.

        There S→W lies along z5: w4x = a4 cos q4 + a5 + d3 sin q4 = 0, i.e.
        q4 = β ± acos(−a5 / ρ) with ρ cos β = a4, ρ sin β = d3 (the Panda: q4 = 0, outside
        its limits [−3.0718, −0.0698]; inside pybullet's, whose upper limit is 0). At such a
        q4 the arm plane can turn about S→W with q5 (the elbow's continuum of
        :mod:`planner.ik.panda.closed_form`).
        """
        rho, beta = math.hypot(self.a4, self.d3), math.atan2(self.d3, self.a4)
        c = -self.a5 / rho
        if not -1.0 <= c <= 1.0:
            return ()
        lo, hi = float(self.lower[3]), float(self.upper[3])
        out = []
        for root in (beta + math.acos(c), beta - math.acos(c)):
            x = lo + (root - lo + 1e-9) % (2.0 * math.pi) - 1e-9  # into [lo − 1e-9, lo − 1e-9 + 2π)
            if x <= hi + 1e-9:
                out.append(x)
        return tuple(out)

    def as_array(self) -> np.ndarray:
        """(d3, a4, a5, d5, a7, φ, d_t) as a float array (7,)."""
        return np.array(
            [self.d3, self.a4, self.a5, self.d5, self.a7, self.tip_angle, self.tip_offset], dtype=float
        )


def _rot_x(alpha: float) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _dh_lengths(M: np.ndarray, alpha: float) -> tuple[float, float] | None:
    """Return (a, d) with M = Rx(α) · Tx(a) · Tz(d) within STRUCTURE_TOL, else None.

    Rx(α) Tx(a) Tz(d) has rotation Rx(α) and translation (a, −d sin α, d cos α).
    """
    if np.abs(M[:3, :3] - _rot_x(alpha)).max() > STRUCTURE_TOL:
        return None
    t = M[:3, 3]
    a = float(t[0])
    d = float(-math.sin(alpha) * t[1] + math.cos(alpha) * t[2])
    if np.abs(t - [a, -d * math.sin(alpha), d * math.cos(alpha)]).max() > STRUCTURE_TOL:
        return None
    return a, d


def describe(arm) -> str | None:
    """Why ``arm`` is not Panda-like (a sentence), or None when it is."""
    return _read(arm)[1]


def recognize(arm) -> PandaParams | None:
    """Return the Panda parameters of ``arm``, or None when it is not Panda-like.

    The parameters are returned when its joint axes and placements have the Panda structure
    (module docstring) within 1e-9 m / rad, else None.
    """
    return _read(arm)[0]


def _read(arm) -> tuple[PandaParams | None, str | None]:
    joints = getattr(arm, "joints", None)
    if joints is None or len(joints) != 7:
        return None, f"a Panda-like arm has 7 joints, this one has {len(joints) if joints else 'no'} joints"
    for j, joint in enumerate(joints):
        if not joint.revolute or np.abs(np.asarray(joint.axis) - [0.0, 0.0, 1.0]).max() > STRUCTURE_TOL:
            return None, f"joint {j + 1} is not a revolute joint about its frame's z axis"
    lengths, off = [], 0.0  # off: the largest entry of a placement off the ideal structure
    for j in range(1, 7):
        ad = _dh_lengths(np.asarray(joints[j].placement), _ALPHA[j - 1])
        if ad is None:
            return None, (
                f"joint {j + 1}'s placement is not Rx({_ALPHA[j - 1]:+.4f}) · Tx(a) · Tz(d) "
                "as in the Panda's modified DH table"
            )
        a, d = ad
        if _ZERO_A[j - 1] and abs(a) > STRUCTURE_TOL or _ZERO_D[j - 1] and abs(d) > STRUCTURE_TOL:
            return None, f"joint {j + 1}'s offset (a = {a:.6g}, d = {d:.6g} m) is unlike the Panda's"
        lengths.append((a, d))
        ideal = _rot_x(_ALPHA[j - 1]), [a if not _ZERO_A[j - 1] else 0.0, 0.0, 0.0]
        off = max(off, _off(np.asarray(joints[j].placement), *ideal, d if not _ZERO_D[j - 1] else 0.0))
    d3, a4, a5, d5, a7 = lengths[1][1], lengths[2][0], lengths[3][0], lengths[3][1], lengths[5][0]
    if not abs(d5) > math.hypot(d3, a4) + 1e-6 or a7 == 0.0:
        return None, (
            f"the lengths d3 = {d3:.6g}, a4 = {a4:.6g}, d5 = {d5:.6g}, a7 = {a7:.6g} m leave the closed "
            "form degenerate (it needs |d5| > √(d3² + a4²) and a7 ≠ 0)"
        )
    tip = np.asarray(arm.tip_placement)
    R, t = tip[:3, :3], tip[:3, 3]
    phi = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(phi), math.sin(phi)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if np.abs(R - Rz).max() > STRUCTURE_TOL or max(abs(t[0]), abs(t[1])) > STRUCTURE_TOL:
        return None, (
            "the tip frame is not a turn about the flange (joint 7) z axis and a shift along it; "
            f"its placement after joint 7 is {np.round(tip, 6).tolist()}"
        )
    off = max(off, _off(tip, Rz, [0.0, 0.0, 0.0], float(t[2])))
    lower, upper = np.array(arm.lower, dtype=float), np.array(arm.upper, dtype=float)
    if np.any(upper - lower >= 2.0 * math.pi):
        return None, "a joint range spans a full turn or more (the closed form wraps angles into one turn)"
    params = PandaParams(
        base=np.asarray(joints[0].placement, dtype=float).copy(),
        d3=d3,
        a4=a4,
        a5=a5,
        d5=d5,
        a7=a7,
        tip_angle=phi,
        tip_offset=float(t[2]),
        lower=lower,
        upper=upper,
        chain=None if off <= EXACT_TOL else np.array([joints[j].placement for j in range(1, 7)] + [tip]),
    )
    return params, None


def _off(M: np.ndarray, R: np.ndarray, a: list[float], d: float) -> float:
    """Return max |M − R · Tx(a) · Tz(d)| over the 3 × 4 block (R the ideal rotation, a = (a, 0, 0))."""
    ideal = np.eye(4)
    ideal[:3, :3] = R
    ideal[:3, 3] = R @ (np.array(a) + [0.0, 0.0, d])
    return float(np.abs(np.asarray(M, dtype=float)[:3] - ideal[:3]).max())
