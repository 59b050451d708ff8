"""The closed-form IK of the ARMAR arm at a fixed redundancy θ1 (Asfour & Dillmann, corrected).

Given the hand pose T = (n o a p) and θ1 (rad), with lengths l_s, l_u, l_f, l_h (m):

* wrist (eq. 4):            w = p − l_h n
* shoulder point (ERRATA):  S = l_s (c1, s1, 0)
* elbow (ERRATA, θ1 route): cos θ4 = (‖w − S‖² − l_u² − l_f²) / (2 l_u l_f), θ4 ≥ 0
* shoulder (ERRATA):        θ2 = atan2(B, A) + σ acos(k / √(A² + B²)),  σ = ±1,
                            A = c1 w_x + s1 w_y − l_s,  B = −w_z,
                            k = (‖w − S‖² + l_u² − l_f²) / (2 l_u)
                            (k = u·(w − S), u = (c1c2, s1c2, −s2) the upper-arm direction)
* humeral rotation:         θ3 = atan2(f·x2, −f·y2), f = (w − E)/l_f the forearm direction,
                            E = S + l_u u the elbow, x2 = (s2c1, s2s1, c2), y2 = (s1, −c1, 0)
                            the axes of DH frame 2 (f·x2 = s4 s3, f·y2 = −s4 c3);
                            this is eq. 20 written with the forearm instead of o'.
* wrist (eqs 15, 22–25 with the errata): M = R04ᵀ R = (n'' o'' a''),
                            θ5 = atan2(−o''_y, −o''_x)   (the root with cos θ6 > 0),
                            θ6 = atan2(−o''_z, −c5 o''_x − s5 o''_y),
                            θ7 = atan2(−s5 n''_x + c5 n''_y, s5 a''_x − c5 a''_y).

θ4 ∈ [0°, 145°] takes the + root of the cosine, θ6 ∈ [−45°, 45°] forces the cos θ6 > 0
root of θ5 (ERRATA, eq. 23), θ1 = atan2(p'_y, p'_x) is unique (ERRATA, eq. 17): at a
fixed θ1 there are therefore at most two solutions, σ = +1 and σ = −1. Every angle is
wrapped into [lower − tol, lower − tol + 2π) and then tested against the upper limit
(θ3 and θ5 span more than a half-turn; ERRATA), accepted ones are clipped into the
limits. Branch index 0 is σ = +1, index 1 is σ = −1.

**The fold.** Where k/√(A² + B²) is within 1e-14 of ±1 (:func:`is_fold`) the two branches
meet: δ = 0 or π, the elbow circle touches the wrist's sphere, the forearm is normal to the
plane of θ1 (θ3 ∈ {0, π}) and θ1 is a reach event. There acos loses half the digits (δ is
known to √(2 · 1e-14) ≈ 1.4e-7 rad), while every δ' of that band closes the chain to
rounding: :func:`fold_member` takes the member of the band within the limits (in
``nearest``, the one nearest to q_ref) instead of the computed δ, which with θ2 on its
limit put θ2 or another joint beyond it by up to ~1e-8.

Two implementations of the same equations: :func:`solve_scalar` (plain ``math``, for
single calls) and :func:`solve_arrays` (NumPy, broadcast over any number of poses and
θ1 values: batches, interval scans). Both, and the compiled θ1 search (theta1_search.c),
do the same floating-point operations (√(x² + y²), no hypot; cos and sin of θ2 by the
addition formulas, of θ3 and θ5 from the arguments of their atan2), so they give the
same values: near the stretched elbow θ3 and θ5 amplify a one-ulp difference to ~ε / sin²θ4,
enough for an interval end accepted by one form to be refused by another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import SolverError

__all__ = [
    "LIMIT_TOL",
    "clip_to_limits",
    "conditioned_tol",
    "StretchedFamily",
    "branch_scalar",
    "fold_member",
    "is_banded",
    "pose_band",
    "is_fold",
    "pair_margin",
    "scanned_margin",
    "snapped_delta",
    "solve_arrays",
    "solve_scalar",
    "stretch_gap",
    "stretch_tol",
    "stretched_family",
    "within_limits",
    "wrist_center",
]

LIMIT_TOL = 1e-10  # rad: a joint this close outside its limit counts as within (and is clipped)
# θ3 and θ5 near the stretched elbow: the closed form computes them to ~c ε / sin²θ4 only (θ2 =
# γ ± acos(k/r) loses ε / θ4 where k/r → 1, and θ3 = atan2 of two numbers of size sin θ4
# magnifies that by 1 / θ4; measured c = 4 … 21: 9.5e-10 and 4.6e-9 at θ4 = 1e-3), their
# errors opposite (θ3 + θ5, the rotation about the common axis, is exact). Their limit
# tolerance is LIMIT_TOL + min(COND_GAIN ε / sin²θ4, COND_CAP): a joint at its limit stays
# within tolerance at every θ4, so a configuration with θ3 or θ5 at a limit is found at its θ1
COND_GAIN = 64.0
COND_CAP = 1e-6  # rad: the largest such allowance (from sin θ4 ≈ 1.2e-4 down); answers are FK-verified
_EPS = 1e-14  # slack on |cos| ≤ 1 (rounding) before a pose counts as out of reach at this θ1
_TWO_PI = 2.0 * math.pi
_WRAP_SLACK = LIMIT_TOL + COND_CAP  # θ3, θ5 are wrapped into [lower − this, lower − this + 2π)
_ULP = 2.220446049250313e-16  # the spacing of doubles at 1.0
# θ2 = γ ± δ is known to ~ε / sin δ from the position (δ = acos(k/r)), and θ3, θ5 divide that
# error by sin θ4 (measured ≤ 3 ε / (sin δ sin θ4)): where θ2 is within SNAP_GAIN ε / sin δ of
# a limit it is taken on that limit, and θ3, θ5 follow from it to ~ε / sin θ4
SNAP_GAIN = 4.0
# near the fold (δ small) and the stretched elbow (θ4 small) at once, every δ' of the band
# |cos δ' − k/r| ≤ 1e-14 closes the chain to rounding while θ3, θ5 turn across it by about
# (δ_max − δ_min) l_u / (l_f sin θ4): where that exceeds BAND_SPAN the band is searched
# (:func:`is_banded`, :func:`fold_member`) instead of trusting the one computed δ
BAND_SPAN = 1e-11  # rad
# the band searched is narrowed to the pose error BAND_POSE next to the stretched elbow (see
# :func:`pose_band`): a tenth of the answers' check (1e-9 m)
BAND_POSE = 1e-10  # m
# a computed member outside its limits by more than REACH_GAIN times the band's reach (the θ3
# turn across it, (δ_max − δ_min) l_u / (l_f sin θ4); measured ≤ 2×) has no member within them
REACH_GAIN = 8.0
# rad: without q_ref a band member this far outside at most (scanned_margin) is preferred to one
# merely within LIMIT_TOL: the interval scan counts a θ1 feasible from −LIMIT_TOL / 2 on
_KEEP = 0.25 * LIMIT_TOL


def conditioned_tol(s4: float) -> float:
    """Return the extra limit tolerance [rad] of θ3 and θ5 at sin θ4 = ``s4``: min(64 ε / s4², 1e-6).

    Their limit tolerance is LIMIT_TOL plus this (see ``COND_GAIN``): the accuracy of the
    closed form's θ3 and θ5 near the stretched elbow.
    """
    s2 = s4 * s4
    return COND_CAP if s2 * COND_CAP <= COND_GAIN * _ULP else COND_GAIN * _ULP / s2


def clip_to_limits(q, lower, upper) -> list[float]:
    """Return q (7 angles) clipped into the limits, θ3 + θ5 kept where θ4 < 60°.

    Where θ3 or θ5 is outside its range, (θ3, θ5) moves along θ3 − θ5 (their sum Σ kept) to the
    nearest point within both ranges, θ3 ∈ [max(l3, Σ − u5), min(u3, Σ − l5)], when there is
    one (else, Σ outside [l3 + l5, u3 + u5], both on the limits Σ passes: Σ changes by its own
    excess only). Near
    the stretched elbow the two turn about nearly one axis, the closed form's error lies along
    θ3 − θ5 (both can be outside, on opposite sides), and a move δ along it changes the pose
    by δ · 2 sin(θ4 / 2) ≤ δ instead of δ (plain clipping; used for θ4 ≥ 60°).
    """
    x = [min(max(v, lo), hi) for v, lo, hi in zip(q, lower, upper, strict=True)]
    if q[3] < math.pi / 3 and (x[2] != q[2] or x[4] != q[4]):
        total = q[2] + q[4]
        a, b = max(lower[2], total - upper[4]), min(upper[2], total - lower[4])
        # a > b: Σ is outside [l3 + l5, u3 + u5], both go to the limits it passes
        x[2] = min(max(q[2], a), b) if a <= b else (lower[2] if total < lower[2] + lower[4] else upper[2])
        x[4] = min(max(total - x[2], lower[4]), upper[4])
    return x


def wrist_center(T: np.ndarray, l_h: float) -> np.ndarray:
    """Eq. 4: w = p − l_h n, for T (..., 4, 4) → (..., 3)."""
    return T[..., :3, 3] - l_h * T[..., :3, 0]


def _elbow(lengths, w, th1: float):
    """Solve the shoulder and elbow at θ1, or return None where no elbow closes the chain.

    Shoulder and elbow at θ1: (c1, s1, v_x, v_y, c4, s4, θ4, γ, δ, band, cos γ, sin γ, cos δ,
    sin δ) with θ2 = γ ± δ, or None where no elbow closes the chain (ERRATA, θ1 route).
    ``band`` = (δ_min, δ_max), the δ with |cos δ − k/r| ≤ 1e-14: the rounding of k/r (see
    :func:`fold_member`). The same operations as :func:`solve_arrays` and the compiled θ1
    search (theta1_search.c): the three give the same floating-point values.
    """
    ls, lu, lf = lengths
    c1, s1 = math.cos(th1), math.sin(th1)
    wx, wy, wz = w
    vx, vy = wx - ls * c1, wy - ls * s1
    d2 = vx * vx + vy * vy + wz * wz
    c4 = (d2 - lu * lu - lf * lf) / (2.0 * lu * lf)
    a_ = c1 * wx + s1 * wy - ls
    b_ = -wz
    rr = math.sqrt(a_ * a_ + b_ * b_)
    k = (d2 + lu * lu - lf * lf) / (2.0 * lu)
    if rr == 0.0 or abs(k) > rr * (1.0 + _EPS) or c4 > 1.0 + _EPS:
        return None
    c4 = max(-1.0, min(1.0, c4))
    s4 = math.sqrt(max(0.0, 1.0 - c4 * c4))
    ratio = k / rr
    cd = max(-1.0, min(1.0, ratio))
    band = (math.acos(min(1.0, ratio + _EPS)), math.acos(max(-1.0, ratio - _EPS)))
    sd = math.sqrt(max(0.0, 1.0 - cd * cd))
    return (c1, s1, vx, vy, c4, s4, math.acos(c4), math.atan2(b_, a_), math.acos(cd), band,
            a_ / rr, b_ / rr, cd, sd)  # fmt: skip


def snapped_delta(elbow, s: int, lower, upper) -> float | None:
    """Return δ' with θ2 = γ + σδ' on θ2's limit, where |δ' − δ| sin δ ≤ 4 ε; else None.

    Branch s (σ = +1 for s = 0, −1 for s = 1) of the elbow at θ1 (see :func:`_elbow`). The
    computed θ2 is that limit to within its own accuracy ε / sin δ [rad]: θ3 and θ5 [rad]
    taken from the limit are exact where θ2 is on it, instead of ε / (sin δ sin θ4) off.
    """
    gamma, delta, sd = elbow[7], elbow[8], elbow[13]
    sig = 1.0 if s == 0 else -1.0
    for lim in (lower[1], upper[1]):
        d = sig * ((lim - gamma + math.pi) % _TWO_PI - math.pi)
        if abs(d - delta) * sd <= SNAP_GAIN * _ULP:
            return d
    return None


def _forearm_and_wrist(lengths, w, R, elbow, s: int, lower, upper, d=None):
    """Solve θ2, θ3, θ5, θ6, θ7 of branch s, or return None outside the limits.

    θ2 = γ + σδ (σ = +1 for s = 0, −1 for s = 1; δ replaced by ``d`` when given), θ3, θ5, θ6,
    θ7, each wrapped into its range; with ``upper`` a sequence of limits, None as soon as one
    of them is exceeded (``upper=None``: no test). cos θ2, sin θ2 come from the addition
    formulas, cos θ3, sin θ3 from the arguments of its atan2.
    """
    _, lu, lf = lengths
    c1, s1, vx, vy, c4, s4 = elbow[:6]
    gamma, cg, sg = elbow[7], elbow[10], elbow[11]
    sig = 1.0 if s == 0 else -1.0
    if d is None:
        th2, cd, sd = gamma + sig * elbow[8], elbow[12], elbow[13]
    else:
        th2, cd, sd = gamma + sig * d, math.cos(d), math.sin(d)
    th2 = _wrap(th2, lower[1])
    tol = LIMIT_TOL
    if upper is not None and th2 > upper[1] + tol:
        return None
    c2, s2 = cg * cd - sig * sg * sd, sg * cd + sig * cg * sd
    wz = w[2]
    # upper arm u = z2, elbow E = S + l_u u, forearm direction f = (w − E) / l_f
    ux, uy, uz = c1 * c2, s1 * c2, -s2
    fx, fy, fz = (vx - lu * ux) / lf, (vy - lu * uy) / lf, (wz - lu * uz) / lf
    x2x, x2y, x2z = s2 * c1, s2 * s1, c2
    y3, x3 = fx * x2x + fy * x2y + fz * x2z, -(fx * s1 - fy * c1)
    th3 = _wrap35(math.atan2(y3, x3), lower[2])
    tol35 = tol + conditioned_tol(s4)
    if upper is not None and not lower[2] - tol35 <= th3 <= upper[2] + tol35:
        return None
    r3 = math.sqrt(x3 * x3 + y3 * y3)
    c3, s3 = (x3 / r3, y3 / r3) if r3 > 0.0 else (1.0, 0.0)
    rest = _wrist_angles(R, c1, s1, c2, s2, c3, s3, c4, s4, lower, upper)
    if rest is None or (upper is not None and pair_margin(th3, rest[0], lower, upper) < -tol):
        return None
    return (th2, th3, *rest)


def _wrist_angles(R, c1, s1, c2, s2, c3: float, s3: float, c4: float, s4: float, lower, upper):
    """Solve the wrist angles θ5, θ6, θ7 once θ1…θ4 are known (cos and sin of θ1…θ4 given).

    θ5, θ6, θ7 (eqs 15, 22–25 with the errata) once θ1…θ4 are known, from M = R04ᵀ R;
    θ5 wrapped into its range; None as soon as one exceeds its limits (``upper=None``: no test).
    """
    tol = LIMIT_TOL
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
    ux, uy, uz = c1 * c2, s1 * c2, -s2
    x2x, x2y, x2z = s2 * c1, s2 * s1, c2
    # frame 3 axes X3 = −s3 x2 + c3 y2, Y3 = z2, Z3 = c3 x2 + s3 y2 (y2 = (s1, −c1, 0))
    X3x, X3y, X3z = -s3 * x2x + c3 * s1, -s3 * x2y - c3 * c1, -s3 * x2z
    Z3x, Z3y, Z3z = c3 * x2x + s3 * s1, c3 * x2y - s3 * c1, c3 * x2z
    # frame 4 axes X4 = c4 X3 + s4 u, Y4 = −Z3, Z4 = −s4 X3 + c4 u
    X4x, X4y, X4z = c4 * X3x + s4 * ux, c4 * X3y + s4 * uy, c4 * X3z + s4 * uz
    Z4x, Z4y, Z4z = -s4 * X3x + c4 * ux, -s4 * X3y + c4 * uy, -s4 * X3z + c4 * uz
    # M = R04ᵀ R: row i = axis i of frame 4 · the columns of R
    nx = X4x * r00 + X4y * r10 + X4z * r20
    ox = X4x * r01 + X4y * r11 + X4z * r21
    ax = X4x * r02 + X4y * r12 + X4z * r22
    ny = -(Z3x * r00 + Z3y * r10 + Z3z * r20)
    oy = -(Z3x * r01 + Z3y * r11 + Z3z * r21)
    ay = -(Z3x * r02 + Z3y * r12 + Z3z * r22)
    oz = Z4x * r01 + Z4y * r11 + Z4z * r21
    r5 = math.sqrt(ox * ox + oy * oy)
    c5, s5 = (-ox / r5, -oy / r5) if r5 > 0.0 else (1.0, 0.0)
    th5 = _wrap35(math.atan2(-oy, -ox), lower[4])
    tol35 = tol + conditioned_tol(s4)
    if upper is not None and not lower[4] - tol35 <= th5 <= upper[4] + tol35:
        return None
    th6 = math.atan2(-oz, -c5 * ox - s5 * oy)
    if upper is not None and (th6 < lower[5] - tol or th6 > upper[5] + tol):
        return None
    th7 = math.atan2(-s5 * nx + c5 * ny, s5 * ax - c5 * ay)
    if upper is not None and (th7 < lower[6] - tol or th7 > upper[6] + tol):
        return None
    return th5, th6, th7


def solve_scalar(lengths, lower, upper, w, R, th1: float, *, q_ref=None, weights=None) -> list[list[float]]:
    """Solutions within the limits at θ1 for one pose: a list of 0–2 lists of 7 angles.

    ``lengths`` = (l_s, l_u, l_f); ``lower``/``upper`` sequences of 7 floats; ``w`` the
    wrist (3 floats); ``R`` the hand rotation as nested 3×3 floats (rows). At a fold of
    the branches (:func:`is_fold`) each branch's row is :func:`fold_member`'s (``q_ref``,
    ``weights`` passed on), and so where δ's band moves θ3 and θ5 (:func:`is_banded`).
    """
    tol = LIMIT_TOL
    if th1 < lower[0] - tol or th1 > upper[0] + tol:
        return []
    th1 = min(max(th1, lower[0]), upper[0])
    elbow = _elbow(lengths, w, th1)
    if elbow is None or elbow[6] > upper[3] + tol:
        return []
    th4 = elbow[6]
    fold = is_fold(elbow) or is_banded(lengths, elbow)
    out = []
    for s in (0, 1):
        if fold:  # the branches meet, or the band moves θ3, θ5: the member of the band within the limits
            q, inside = fold_member(lengths, lower, upper, w, R, elbow, th1, s, q_ref=q_ref, weights=weights)
            if inside:
                out.append(clip_to_limits(q, lower, upper))
            continue
        d = snapped_delta(elbow, s, lower, upper)
        rest = _forearm_and_wrist(lengths, w, R, elbow, s, lower, upper, d)
        if rest is None:
            continue
        th2, th3, th5, th6, th7 = rest
        out.append(clip_to_limits([th1, th2, th3, th4, th5, th6, th7], lower, upper))
    return out


def branch_scalar(
    lengths, lower, w, R, th1: float, s: int, *, upper=None, q_ref=None, weights=None
) -> list[float] | None:
    """Solve branch s at θ1 without the limits, continuous in θ1.

    Branch s (0: σ = +1, 1: σ = −1) at θ1, limits not applied: 7 angles, or None where
    the branch does not exist. θ2, θ3, θ5 are wrapped as in :func:`solve_scalar` (same
    arguments), so the values are continuous in θ1 wherever they are within the limits.
    With ``upper`` (and optionally ``q_ref``, ``weights``), at a fold of the branches
    (:func:`is_fold`) or a banded elbow (:func:`is_banded`) the member of :func:`fold_member`
    instead of the computed δ's.
    """
    elbow = _elbow(lengths, w, th1)
    if elbow is None:
        return None
    if upper is not None and (is_fold(elbow) or is_banded(lengths, elbow)):
        return fold_member(lengths, lower, upper, w, R, elbow, th1, s, q_ref=q_ref, weights=weights)[0]
    d = None if upper is None else snapped_delta(elbow, s, lower, upper)
    th2, th3, th5, th6, th7 = _forearm_and_wrist(lengths, w, R, elbow, s, lower, None, d)
    return [th1, th2, th3, elbow[6], th5, th6, th7]


def is_fold(elbow) -> bool:
    """Say whether the two branches meet at this elbow: k/r within 1e-14 of ±1 (δ's band reaches 0 or π).

    There θ3 ∈ {0, π} (the forearm normal to the plane of θ1: the elbow circle touches the
    wrist's sphere), θ1 is a reach event, and δ = acos(k/r) is known to √(2 · 1e-14) only.
    """
    lo, hi = elbow[9]
    return lo == 0.0 or hi == math.pi


def is_banded(lengths, elbow) -> bool:
    """Say whether δ's band moves θ3 and θ5 by more than BAND_SPAN: (δ_max − δ_min) l_u > BAND_SPAN l_f s4.

    Next to the fold and the stretched elbow at once (sin δ sin θ4 ≲ 2e-3) the computed δ is
    one point of a band whose members all close the chain to rounding (|cos δ' − k/r| ≤
    1e-14), while θ3 and θ5 (atan2 of numbers of size sin θ4) turn across it by about
    (δ_max − δ_min) l_u / (l_f sin θ4) [rad]: the pose fixes them only that well at this θ1.
    """
    lo, hi = elbow[9]
    return (hi - lo) * lengths[1] > BAND_SPAN * lengths[2] * elbow[5]


def pose_band(lengths, elbow) -> tuple[float, float]:
    """Return the δ' [rad] whose members miss the pose by at most BAND_POSE: |cos δ' − k/r| ≤ h.

    h = min(1e-14, BAND_POSE l_f sin θ4 / (l_u + l_f)²). A member at δ' puts the elbow off the
    forearm's sphere by e = r |cos δ' − cos δ*| along the upper arm (δ* the exact δ), and
    next to the stretched elbow the wrist then moves sideways by e (l_u + l_f) / (l_f sin θ4)
    [m] (r ≤ l_u + l_f): so every member of this band reproduces the position to BAND_POSE
    plus the closed form's own error (the orientation is solved by θ5, θ6, θ7 for each member).
    h < 1e-14 only where sin θ4 < 1.2e-4 (Table I lengths).
    """
    _, lu, lf = lengths
    h = min(_EPS, BAND_POSE * lf * elbow[5] / ((lu + lf) * (lu + lf)))
    cd = elbow[12]
    return math.acos(min(1.0, cd + h)), math.acos(max(-1.0, cd - h))


def within_limits(q, lower, upper) -> bool:
    """Say whether q (7 angles) is within the limits.

    To LIMIT_TOL, widened for θ3, θ5 (conditioned_tol), their sum within its range
    (:func:`pair_margin` ≥ −LIMIT_TOL).
    """
    wide = LIMIT_TOL + conditioned_tol(math.sin(q[3]))
    tols = (LIMIT_TOL, LIMIT_TOL, wide, LIMIT_TOL, wide, LIMIT_TOL, LIMIT_TOL)
    each = all(lo - tol <= x <= hi + tol for x, lo, hi, tol in zip(q, lower, upper, tols, strict=True))
    return each and pair_margin(q[2], q[4], lower, upper) >= -LIMIT_TOL


def fold_member(lengths, lower, upper, w, R, elbow, th1: float, s: int, *, q_ref=None, weights=None):
    """Branch s at a fold or a banded elbow: the member of δ's band within the limits, and whether it is.

    Every δ' in the band [δ_min, δ_max] (|cos δ' − k/r| ≤ 1e-14, about 1.4e-7 rad wide at a
    fold, :func:`is_fold`; 1e-14 / sin δ elsewhere) closes the chain to r |cos δ' − k/r| ≤
    1e-14 r: θ2 = γ + σδ' and the angles that follow from it reproduce the pose to rounding,
    while the computed δ is one arbitrary point of the band (2e-8 … 1e-7 from the exact one at
    a fold; ~ε / sin δ elsewhere, which θ3 and θ5 divide by sin θ4). The candidates: the
    computed δ (:func:`snapped_delta`'s off a fold, as the regular path), the δ' that put θ2
    on either limit, the band's ends, with ``q_ref`` the minimizer of D = Σ_j w_j (q_j −
    q_ref,j)² (q is linear in δ' across the band; q − q_ref taken within a half-turn), each
    clamped into the band, and :func:`_band_candidates`' (off a fold first, unless the computed
    δ's member is inside by a margin ≥ 0 (:func:`scanned_margin`; ≥ −_KEEP at a fold): where
    their linear model has no δ' within the limits, no member is). The band is narrowed to
    :func:`pose_band` next to the stretched elbow. Returns (q (7 floats), within): the first
    candidate within the limits, one whose margin is ≥ −_KEEP first (so that the interval
    scan, which asks −LIMIT_TOL / 2, agrees where the members' margins scatter by ~1e-10 next
    to θ4 = 1e-5); with ``q_ref``, the one of least D; else the computed δ's.
    """
    th4, gamma, _, (d_lo, d_hi) = elbow[6:10]
    sig = 1.0 if s == 0 else -1.0

    def member(d: float | None) -> list[float]:
        th2, th3, th5, th6, th7 = _forearm_and_wrist(lengths, w, R, elbow, s, lower, None, d)
        return [th1, th2, th3, th4, th5, th6, th7]

    fold = is_fold(elbow)
    d0 = None if fold else snapped_delta(elbow, s, lower, upper)
    d_lo, d_hi = pose_band(lengths, elbow)
    wts = [1.0] * 7 if weights is None else weights
    qs = [member(d0)]  # the computed δ (its cos and sin from k/r, unless snapped)
    in0 = within_limits(qs[0], lower, upper)
    if q_ref is None and in0 and scanned_margin(qs[0], lower, upper) >= (-_KEEP if fold else 0.0):
        return qs[0], True
    band: list = []
    width = d_hi - d_lo
    off = q_ref is None and not fold and width > 0.0
    if off and _beyond_reach(lengths, elbow, qs[0], width, lower, upper):
        return qs[0], in0
    if not fold and d_hi > d_lo:  # off a fold the linear model first: no range, no member within
        start = elbow[8] if d0 is None else d0
        band, found = _band_candidates(
            member, qs[0], start, d_lo, d_hi, lower, upper, q_ref=q_ref, weights=wts
        )
        qs += band
        if q_ref is None and band and within_limits(band[-1], lower, upper):
            return band[-1], True
        if q_ref is None and (in0 or not found):
            return qs[0], in0
    ds = [min(max(sig * _turn(lim - gamma), d_lo), d_hi) for lim in (lower[1], upper[1])]
    ends = [member(d) for d in ds + [d_lo, d_hi]]
    qs += ends
    if q_ref is not None and d_hi > d_lo:
        a, b = ends[2], ends[3]
        g = [_turn(y - x) / (d_hi - d_lo) for x, y in zip(a, b, strict=True)]
        den = sum(c * gj * gj for c, gj in zip(wts, g, strict=True))
        if den > 0.0:
            num = sum(c * gj * _turn(x - r) for c, gj, x, r in zip(wts, g, a, q_ref, strict=True))
            qs.append(member(min(max(d_lo - num / den, d_lo), d_hi)))
    if fold and d_hi > d_lo:
        qs += _band_candidates(member, qs[0], elbow[8], d_lo, d_hi, lower, upper, q_ref=q_ref, weights=wts)[0]
    inside = [within_limits(q, lower, upper) for q in qs]
    if q_ref is None:  # the first candidate within the limits, one within −_KEEP first
        dist = [0.0 if scanned_margin(q, lower, upper) >= -_KEEP else 1.0 for q in qs]
    else:
        dist = [sum(c * (x - r) ** 2 for c, x, r in zip(wts, q, q_ref, strict=True)) for q in qs]
    i = min(range(len(qs)), key=lambda j: (not inside[j], dist[j], j))
    return qs[i], inside[i]


def _beyond_reach(lengths, elbow, q0, width: float, lower, upper) -> bool:
    """Say whether q0 is outside its limits by more than REACH_GAIN (δ_max − δ_min) l_u / (l_f sin θ4) [rad].

    The margin is the least of :func:`scanned_margin`'s and θ2's (``width`` = δ_max − δ_min): no
    member of the band is then within the limits.
    """
    _, lu, lf = lengths
    s4 = elbow[5]
    if s4 == 0.0:
        return False
    reach = width * lu / (lf * s4)
    x = lower[1] + (q0[1] - lower[1]) % _TWO_PI
    m2 = min(x - lower[1], upper[1] - x) if x <= upper[1] else -min(x - upper[1], lower[1] + _TWO_PI - x)
    return min(scanned_margin(q0, lower, upper), m2) < -REACH_GAIN * reach


def _band_candidates(member, q0, d0: float, d_lo: float, d_hi: float, lower, upper, *, q_ref, weights):
    """Members of δ's band [δ_min, δ_max] found on the local linear model q(δ') ≈ q0 + g (δ' − δ0).

    g [rad/rad] is the secant slope over h = (δ_max − δ_min)/32 from δ0 (q0 = member(δ0)). Every
    joint's limits, and θ3 + θ5's, are linear in δ' on that model: their common range (see
    :func:`_linear_range`) gives the member nearest
    δ0 within the limits, re-linearized once through it when its own evaluation is outside;
    with ``q_ref`` also the model's minimizer of D = Σ_j w_j (q_j − q_ref,j)² clamped into
    that range (into the band where it is empty). Returns (the members (lists of 7 angles),
    whether the model has a range within the limits); the last member is the one found
    nearest δ0, when there is one.
    """
    h = (d_hi - d_lo) / 32.0
    d1 = d0 + h if d0 + h <= d_hi else d0 - h
    out: list = []
    for _ in range(2):  # once more through the member found when its evaluation is outside
        q1 = member(d1)
        g = [_turn(y - x) / (d1 - d0) for x, y in zip(q0, q1, strict=True)]
        span = _linear_range(q0, g, d0, d_lo, d_hi, lower, upper)
        if q_ref is not None:
            den = sum(c * gj * gj for c, gj in zip(weights, g, strict=True))
            if den > 0.0:
                num = sum(c * gj * _turn(x - r) for c, gj, x, r in zip(weights, g, q0, q_ref, strict=True))
                lo, hi = (d_lo, d_hi) if span is None else span
                out.append(member(min(max(d0 - num / den, lo), hi)))
        if span is None:
            return out, False
        d = min(max(d0, span[0]), span[1])
        if d == d0:
            return out, True
        q = member(d)
        out.append(q)
        if within_limits(q, lower, upper):
            return out, True
        d1 = d
    return out, True


def _turn(x: float) -> float:
    """X [rad] moved by whole turns into [−π, π)."""
    return (x + math.pi) % _TWO_PI - math.pi


def _linear_range(q0, g, d0: float, d_lo: float, d_hi: float, lower, upper) -> tuple[float, float] | None:
    """Return the δ' ⊂ [δ_min, δ_max] where q0 + g (δ' − δ0) is within the limits, or None.

    θ2, θ3, θ5, θ6, θ7 within LIMIT_TOL / 4 and θ3 + θ5 within LIMIT_TOL / 4 of
    [l3 + l5, u3 + u5] (each angle taken within a half-turn of its range's middle; a quarter,
    so that a member on the range's edge keeps a margin above the interval scan's
    −LIMIT_TOL / 2); where that range is empty, θ3's and θ5's tolerance widened by
    :func:`conditioned_tol` at θ4 = q0[3]; where that is empty too, the middle of the range
    with every tolerance LIMIT_TOL / 2 (the one point (m, m)): next to θ4 = 1e-5 the model's
    own error reaches ~4e-11 rad, and two limits with opposite slopes (θ5 at 1.7e5 rad/rad and
    θ6 at −0.15) can leave no range at a quarter though q is a member.
    """
    x = list(q0)
    for j in (1, 2, 4, 5, 6):
        x[j] = _centered(q0[j], lower[j], upper[j])
    rows = [(x[j], g[j], lower[j], upper[j], j) for j in (1, 2, 4, 5, 6)]
    rows.append((x[2] + x[4], g[2] + g[4], lower[2] + lower[4], upper[2] + upper[4], 0))
    cond = conditioned_tol(math.sin(q0[3]))
    for base, extra in ((0.25 * LIMIT_TOL, 0.0), (0.25 * LIMIT_TOL, cond), (0.5 * LIMIT_TOL, cond)):
        a, b = d_lo, d_hi
        for x0, gj, lo, hi, j in rows:
            t = base + (extra if j in (2, 4) else 0.0)
            if gj == 0.0:
                if not lo - t <= x0 <= hi + t:
                    a, b = 1.0, 0.0
                continue
            u, v = d0 + (lo - t - x0) / gj, d0 + (hi + t - x0) / gj
            a, b = max(a, min(u, v)), min(b, max(u, v))
        if a <= b:
            return (a, b) if base < 0.5 * LIMIT_TOL else (0.5 * (a + b), 0.5 * (a + b))
    return None


def stretch_tol(lengths) -> float:
    """τ [m]: a wrist within τ of the stretched distance is the stretched arm (θ4 = 0).

    128 ulps of the arm's length l_s + l_u + l_f: T = fk(q) with θ4 = 0 gives |g| ≤ 2 ulps.
    """
    return 128.0 * _ULP * float(sum(lengths))


def stretch_gap(lengths, w) -> tuple[float, float]:
    """(g, ψ): g = ‖w − S(ψ)‖ − (l_u + l_f) [m], ψ = atan2(w_y, w_x) [rad].

    ‖w − S(θ1)‖² = ρ² + l_s² + w_z² − 2 l_s ρ cos(θ1 − ψ) is least at θ1 = ψ, and the chain
    closes only where ‖w − S‖ ≤ l_u + l_f: g > 0 is out of reach for every θ1, and at g = 0
    the arm is stretched (θ4 = 0) at the single θ1 = ψ (see :func:`stretched_family`).
    """
    ls, lu, lf = lengths
    rho = math.sqrt(w[0] * w[0] + w[1] * w[1])
    dr = rho - ls
    return math.sqrt(dr * dr + w[2] * w[2]) - (lu + lf), math.atan2(w[1], w[0])


@dataclass(frozen=True)
class StretchedFamily:
    """The solutions of a hand pose with the arm stretched (θ4 = 0) at one θ1.

    At θ4 = 0 the forearm continues the upper arm and the axes of θ3 and θ5 coincide:
    A3 A4 A5 = Rz(θ3 + θ5 + 90°) Tz(l_u + l_f) Rx(90°) (Table I), so only the sum
    θ3 + θ5 = ``total`` (mod 2π) is fixed, with θ1, θ2 = atan2(−w_z, c1 w_x + s1 w_y − l_s)
    (the upper arm points at the wrist), θ6 and θ7. The family is
    q(t) = (θ1, θ2, t, 0, Σ_k − t, θ6, θ7), Σ_k = total + 2πk, for t in the ``pieces``
    (a, b, Σ_k): the θ3 ranges [a, b] that keep θ5 = Σ_k − t within its limits.
    """

    theta1: float
    theta2: float
    total: float
    theta6: float
    theta7: float
    pieces: tuple
    lower: tuple
    upper: tuple

    def member(self, t: float, total_k: float) -> list[float]:
        """q(t) (7 angles, θ3 and θ5 clipped into their limits)."""
        lo, hi = self.lower, self.upper
        th3 = min(max(t, lo[2]), hi[2])
        th5 = min(max(total_k - th3, lo[4]), hi[4])
        return [self.theta1, self.theta2, th3, 0.0, th5, self.theta6, self.theta7]

    def nearest(self, q_ref, wts) -> tuple[list[float], float]:
        """Argmin over the family of D = Σ_j w_j (q_j − q_ref,j)²: (q, D).

        On a piece D is a convex quadratic in t, w3 (t − r3)² + w5 (Σ_k − t − r5)² plus a
        constant, least at t* = (w3 r3 + w5 (Σ_k − r5)) / (w3 + w5) (t* = r3 when
        w3 = w5 = 0), clamped into [a, b]; the best piece wins.
        """
        r3, r5, w3, w5 = q_ref[2], q_ref[4], wts[2], wts[4]
        best: list[float] | None = None
        best_d = math.inf
        for a, b, tk in self.pieces:
            t = (w3 * r3 + w5 * (tk - r5)) / (w3 + w5) if w3 + w5 > 0 else r3
            q = self.member(min(max(t, a), b), tk)
            d = sum(c * (x - r) ** 2 for c, x, r in zip(wts, q, q_ref, strict=True))
            if d < best_d:
                best, best_d = q, d
        if best is None:
            raise SolverError(f"nearest: no stretched-family member has a finite distance to {q_ref!r}")
        return best, best_d

    def canonical(self) -> list[float]:
        """Return the member nearest to the middle of the θ3 and θ5 ranges (what solve returns)."""
        mid = [0.5 * (a + b) for a, b in zip(self.lower, self.upper, strict=True)]
        return self.nearest(mid, [0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0])[0]

    def spread(self, per: int) -> np.ndarray:
        """``per`` members evenly spaced in θ3 on every piece (ends included): (m, 7)."""
        out = [
            self.member(t, tk) for a, b, tk in self.pieces for t in (np.linspace(a, b, per) if b > a else [a])
        ]
        return np.array(out, dtype=float).reshape(-1, 7)


def stretched_family(lengths, lower, upper, w, R, th1: float) -> StretchedFamily | None:
    """Return the stretched-arm solutions at θ1, or None.

    The stretched-arm solutions at θ1 (see :class:`StretchedFamily`), or None where θ1,
    θ2, θ6 or θ7 is outside its limits or no θ3 keeps θ5 within its limits.

    The caller decides that the arm is stretched (|g| ≤ τ of :func:`stretch_gap`); the
    members reproduce the pose up to the wrist's distance from the stretched arm's reach,
    S(θ1) + (l_u + l_f) u: |g| at θ1 = ψ.
    """
    ls = lengths[0]
    tol = LIMIT_TOL
    if th1 < lower[0] - tol or th1 > upper[0] + tol:
        return None
    th1 = min(max(th1, lower[0]), upper[0])
    c1, s1 = math.cos(th1), math.sin(th1)
    th2 = _wrap(math.atan2(-w[2], c1 * w[0] + s1 * w[1] - ls), lower[1])
    if th2 > upper[1] + tol:
        return None
    th2 = min(max(th2, lower[1]), upper[1])
    c2, s2 = math.cos(th2), math.sin(th2)
    total, th6, th7 = _wrist_angles(R, c1, s1, c2, s2, 1.0, 0.0, 1.0, 0.0, lower, None)
    if not (lower[5] - tol <= th6 <= upper[5] + tol and lower[6] - tol <= th7 <= upper[6] + tol):
        return None
    # θ5 = Σ_k − θ3 ∈ [l5, u5] and θ3 ∈ [l3, u3]: θ3 ∈ [max(l3, Σ_k − u5), min(u3, Σ_k − l5)]
    pieces = []
    k_lo = math.ceil((lower[2] + lower[4] - total) / _TWO_PI) - 1
    k_hi = math.floor((upper[2] + upper[4] - total) / _TWO_PI) + 1
    for k in range(k_lo, k_hi + 1):
        tk = total + _TWO_PI * k
        a, b = max(lower[2], tk - upper[4]), min(upper[2], tk - lower[4])
        if a <= b + 2.0 * tol:
            pieces.append((a, max(a, b), tk))
    if not pieces:
        return None
    return StretchedFamily(
        theta1=th1,
        theta2=th2,
        total=total,
        theta6=min(max(th6, lower[5]), upper[5]),
        theta7=min(max(th7, lower[6]), upper[6]),
        pieces=tuple(pieces),
        lower=tuple(float(x) for x in lower),
        upper=tuple(float(x) for x in upper),
    )


def scanned_margin(q, lower, upper) -> float:
    """Smallest signed circular distance (rad) of θ3, θ5, θ6, θ7 to their ranges (scalar).

    θ3's and θ5's include their :func:`conditioned_tol` at θ4 = q[3] (their limits widened by it),
    and :func:`pair_margin` joins them.
    """
    m = pair_margin(q[2], q[4], lower, upper)
    extra = conditioned_tol(math.sin(q[3]))
    for j in _SCANNED:
        lo, hi = lower[j], upper[j]
        x = lo + (q[j] - lo) % _TWO_PI
        mj = min(x - lo, hi - x) if x <= hi else -min(x - hi, lo + _TWO_PI - x)
        m = min(m, mj + extra if j in (2, 4) else mj)
    return m


def pair_margin(th3: float, th5: float, lower, upper) -> float:
    """Return min(d3 + d5, u3 + u5) + LIMIT_TOL [rad]: how far θ3 + θ5 is inside [l3 + l5, u3 + u5].

    d_j = θ_j − l_j and u_j = u_j − θ_j with θ_j taken within a half-turn of its range's middle.
    θ3 and θ5 are each allowed :func:`conditioned_tol` beyond their limits (their error lies along
    θ3 − θ5), but their sum is exact: ≥ −LIMIT_TOL here (the sum within 2 LIMIT_TOL of its
    range) is what lets :func:`clip_to_limits` move them inside without changing the pose.
    """
    x3, x5 = _centered(th3, lower[2], upper[2]), _centered(th5, lower[4], upper[4])
    return min((x3 - lower[2]) + (x5 - lower[4]), (upper[2] - x3) + (upper[4] - x5)) + LIMIT_TOL


def _centered(x: float, lo: float, hi: float) -> float:
    """X moved by whole turns into [m − π, m + π), m = (lo + hi) / 2."""
    m = 0.5 * (lo + hi)
    return m + ((x - m + math.pi) % _TWO_PI - math.pi)


def _wrap(x: float, lo: float) -> float:
    """X wrapped into [lo − tol, lo − tol + 2π)."""
    return lo - LIMIT_TOL + (x - lo + LIMIT_TOL) % _TWO_PI


def _wrap35(x: float, lo: float) -> float:
    """X (θ3 or θ5) wrapped into [lo − s, lo − s + 2π), s = LIMIT_TOL + COND_CAP ≥ its tolerance."""
    return lo - _WRAP_SLACK + (x - lo + _WRAP_SLACK) % _TWO_PI


def solve_arrays(lengths, lower, upper, w, R, th1, *, clip: bool = True, margins: bool = False, branch=None):
    """Vectorized closed form: w (..., 3), R (..., 3, 3), θ1 (...) broadcast together.

    ``branch`` (an index 0 or 1 per θ1, broadcast with it; None: both) is the one branch
    wanted at each θ1: where the branches meet (:func:`fold_member`, one scalar search per row
    and branch) only that one is searched, and the other's row is the plain closed form's.

    Returns
    -------
    q : ndarray (..., 2, 7)
        Both branches (index 0: σ = +1, 1: σ = −1), angles wrapped into the joint
        ranges (clipped into the limits where within ``LIMIT_TOL`` when ``clip``);
        NaN where the branch does not exist at that θ1.
    exists : ndarray (..., 2) bool
        The branch exists (the pose is reachable at that θ1, limits ignored).
    inlim : ndarray (..., 2, 7) bool
        Joint j of that branch is within its limits (± ``LIMIT_TOL``).
    margin : ndarray (..., 2, 4), only when ``margins``
        For θ3, θ5, θ6, θ7: the signed circular distance (rad) of the angle to its range,
        > 0 inside, < 0 outside; continuous in θ1 (the limits without closed form).
    """
    ls, lu, lf = lengths
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    tol = LIMIT_TOL
    th1 = np.asarray(th1, dtype=float)
    if np.ndim(w) == 1:  # one pose (interval scans): Python floats are cheaper operands
        wx, wy, wz = (float(v) for v in w)
        shape = th1.shape
    else:
        wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
        shape = np.broadcast_shapes(wx.shape, th1.shape)
    c1, s1 = np.cos(th1), np.sin(th1)
    vx, vy = wx - ls * c1, wy - ls * s1
    d2 = vx * vx + vy * vy + wz * wz
    c4 = (d2 - lu * lu - lf * lf) / (2.0 * lu * lf)
    a_ = c1 * wx + s1 * wy - ls
    b_ = -wz
    rr = np.sqrt(a_ * a_ + b_ * b_)
    k = (d2 + lu * lu - lf * lf) / (2.0 * lu)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = k / rr
    exists1 = (np.abs(k) <= rr * (1.0 + _EPS)) & (rr > 0.0) & (c4 <= 1.0 + _EPS)
    c4 = np.clip(c4, -1.0, 1.0)
    th4 = np.arccos(c4)
    s4 = np.sqrt(1.0 - c4 * c4)
    gamma = np.arctan2(b_, a_)
    c_d = np.clip(np.where(rr > 0.0, ratio, 0.0), -1.0, 1.0)  # rr = 0: no branch (exists1 False)
    delta = np.arccos(c_d)
    sig = np.array([1.0, -1.0])
    ex = lambda x: np.asarray(x)[..., None]  # noqa: E731 - broadcast over the branch axis
    th2 = _wrap_arr(ex(gamma) + sig * ex(delta), lower[1])
    # cos and sin of θ2 = γ + σδ by the addition formulas (no trigonometric calls)
    with np.errstate(divide="ignore", invalid="ignore"):
        c_g = np.where(rr > 0.0, a_ / rr, 1.0)
        s_g = np.where(rr > 0.0, b_ / rr, 0.0)
    s_d = np.sqrt(1.0 - c_d * c_d)
    c2 = ex(c_g * c_d) - sig * ex(s_g * s_d)
    s2 = ex(s_g * c_d) + sig * ex(c_g * s_d)
    th2, c2, s2 = _snap_arrays(gamma, delta, s_d, c_g, s_g, sig, th2, c2, s2, lower, upper)
    c1b, s1b, c4b, s4b = ex(c1), ex(s1), ex(c4), ex(s4)
    ux, uy, uz = c1b * c2, s1b * c2, -s2
    fx, fy, fz = (ex(vx) - lu * ux) / lf, (ex(vy) - lu * uy) / lf, (ex(wz) - lu * uz) / lf
    x2x, x2y, x2z = s2 * c1b, s2 * s1b, c2
    y3, x3 = fx * x2x + fy * x2y + fz * x2z, -(fx * s1b - fy * c1b)
    th3 = _wrap_arr(np.arctan2(y3, x3), lower[2], _WRAP_SLACK)
    r3 = np.sqrt(x3 * x3 + y3 * y3)
    with np.errstate(divide="ignore", invalid="ignore"):  # from atan2's arguments, as _forearm_and_wrist
        c3, s3 = np.where(r3 > 0.0, x3 / r3, 1.0), np.where(r3 > 0.0, y3 / r3, 0.0)
    X3x, X3y, X3z = -s3 * x2x + c3 * s1b, -s3 * x2y - c3 * c1b, -s3 * x2z
    Z3x, Z3y, Z3z = c3 * x2x + s3 * s1b, c3 * x2y - s3 * c1b, c3 * x2z
    X4x, X4y, X4z = c4b * X3x + s4b * ux, c4b * X3y + s4b * uy, c4b * X3z + s4b * uz
    Z4x, Z4y, Z4z = -s4b * X3x + c4b * ux, -s4b * X3y + c4b * uy, -s4b * X3z + c4b * uz
    r = (
        np.asarray(R).tolist()
        if np.ndim(R) == 2
        else [[ex(R[..., i, j]) for j in range(3)] for i in range(3)]
    )
    nx = X4x * r[0][0] + X4y * r[1][0] + X4z * r[2][0]
    ox = X4x * r[0][1] + X4y * r[1][1] + X4z * r[2][1]
    ax = X4x * r[0][2] + X4y * r[1][2] + X4z * r[2][2]
    ny = -(Z3x * r[0][0] + Z3y * r[1][0] + Z3z * r[2][0])
    oy = -(Z3x * r[0][1] + Z3y * r[1][1] + Z3z * r[2][1])
    ay = -(Z3x * r[0][2] + Z3y * r[1][2] + Z3z * r[2][2])
    oz = Z4x * r[0][1] + Z4y * r[1][1] + Z4z * r[2][1]
    th5 = _wrap_arr(np.arctan2(-oy, -ox), lower[4], _WRAP_SLACK)
    r5 = np.sqrt(ox * ox + oy * oy)
    with np.errstate(divide="ignore", invalid="ignore"):
        c5, s5 = np.where(r5 > 0.0, -ox / r5, 1.0), np.where(r5 > 0.0, -oy / r5, 0.0)
    th6 = np.arctan2(-oz, -c5 * ox - s5 * oy)
    th7 = np.arctan2(-s5 * nx + c5 * ny, s5 * ax - c5 * ay)
    q = np.empty(shape + (2, 7))
    q[..., 0] = ex(th1)
    q[..., 1] = th2
    q[..., 2] = th3
    q[..., 3] = ex(th4)
    q[..., 4] = th5
    q[..., 5] = th6
    q[..., 6] = th7
    # θ3's and θ5's tolerance widened by conditioned_tol (near the stretched elbow)
    s4s4 = s4 * s4
    extra = np.where(
        s4s4 * COND_CAP <= COND_GAIN * _ULP, COND_CAP, COND_GAIN * _ULP / np.maximum(s4s4, 1e-300)
    )
    widen = np.zeros(shape + (1, 7))
    widen[..., 0, 2] = widen[..., 0, 4] = extra
    inlim = (q >= lower - tol - widen) & (q <= upper + tol + widen)
    pair = _pair_margin_arr(q[..., 2], q[..., 4], lower, upper)  # θ3 + θ5 within its range
    inlim[..., 2] &= pair >= -tol
    inlim[..., 4] &= pair >= -tol
    exists = np.repeat(np.reshape(exists1, shape + (1,)), 2, axis=-1)
    margin = None
    if margins:
        margin = _circular_margin(q[..., _SCANNED], lower[_SCANNED], upper[_SCANNED])
        margin[..., :2] += extra[..., None, None]
        margin[..., :2] = np.minimum(margin[..., :2], pair[..., None])
    with np.errstate(invalid="ignore"):
        fold = exists1 & ((ratio + _EPS >= 1.0) | (ratio - _EPS <= -1.0))
        # is_banded, generously (the scalar test decides in _fold_rows), where a branch is not
        # clearly inside (inside it is the computed δ's member, this row)
        band = np.arccos(np.maximum(-1.0, ratio - _EPS)) - np.arccos(np.minimum(1.0, ratio + _EPS))
        banded = exists1 & (band * lu > 0.5 * BAND_SPAN * lf * s4)
    if np.any(banded):  # and a branch neither clearly inside nor surely beyond the band's reach
        m = _circular_margin(q[..., _SCANNED], lower[_SCANNED], upper[_SCANNED])
        m[..., :2] = np.minimum(m[..., :2] + extra[..., None, None], pair[..., None])
        m = m.min(axis=-1)
        clear = inlim.all(axis=-1) & (m >= _CLEAR)
        h = np.minimum(_EPS, BAND_POSE * lf * s4 / ((lu + lf) * (lu + lf)))
        with np.errstate(invalid="ignore", divide="ignore"):
            width = np.arccos(np.maximum(-1.0, ratio - h)) - np.arccos(np.minimum(1.0, ratio + h))
            reach = np.where(s4 > 0.0, width * lu / (lf * np.maximum(s4, 1e-300)), np.inf)
        m2 = _circular_margin(q[..., 1], lower[1], upper[1])
        far = np.minimum(m, m2) < -2.0 * REACH_GAIN * ex(reach)
        fold |= banded & ~(clear | far).all(axis=-1)
    if np.any(fold):  # the branches meet (is_fold) or banded: the scalar fold_member there (few points)
        wanted = None if branch is None else np.broadcast_to(branch, shape)
        _fold_rows(lengths, lower, upper, w, R, np.broadcast_to(th1, shape), fold, q, inlim, margin, wanted)
    if clip:
        _clip_arrays(q, lower, upper)
    np.copyto(q, np.nan, where=~exists[..., None])
    if margins:
        return q, exists, inlim, margin
    return q, exists, inlim


_SCANNED = [2, 4, 5, 6]  # θ3, θ5, θ6, θ7: the limits without a closed form in θ1
_CLEAR = 1e-12  # rad: a banded branch this far inside (its margins) keeps the vectorized row


def _snap_arrays(gamma, delta, s_d, c_g, s_g, sig, th2, c2, s2, lower, upper):
    """Return θ2 and its cos, sin (..., 2) with :func:`snapped_delta` applied to each branch."""
    g, de, sde = (np.asarray(x)[..., None] for x in (gamma, delta, s_d))
    dl = sig * ((lower[1] - g + math.pi) % _TWO_PI - math.pi)
    du = sig * ((upper[1] - g + math.pi) % _TWO_PI - math.pi)
    with np.errstate(invalid="ignore"):
        on_lo = np.abs(dl - de) * sde <= SNAP_GAIN * _ULP
        snap = on_lo | (np.abs(du - de) * sde <= SNAP_GAIN * _ULP)
    if not snap.any():
        return th2, c2, s2
    d = np.where(on_lo, dl, du)
    cd, sd = np.cos(d), np.sin(d)
    cg, sg = np.asarray(c_g)[..., None], np.asarray(s_g)[..., None]
    th2 = np.where(snap, _wrap_arr(g + sig * d, lower[1]), th2)
    c2 = np.where(snap, cg * cd - sig * sg * sd, c2)
    s2 = np.where(snap, sg * cd + sig * cg * sd, s2)
    return th2, c2, s2


def _fold_rows(lengths, lower, upper, w, R, th1, fold, q, inlim, margin, branch=None) -> None:
    """Replace, in place, the rows of :func:`solve_arrays` at folds by :func:`fold_member`'s.

    ``fold`` (shape of θ1) marks them; q (..., 2, 7) unclipped, inlim (..., 2, 7) and margin
    (..., 2, 4) (or None) are rewritten there for both branches, or for the one ``branch``
    (shape of θ1, 0 or 1) names.
    """
    lo_l, hi_l = lower.tolist(), upper.tolist()
    ws = np.broadcast_to(np.asarray(w, dtype=float), fold.shape + (3,))
    Rs = np.broadcast_to(np.asarray(R, dtype=float), fold.shape + (3, 3))
    at, rows, extra, pair = [], [], [], []  # the (index, branch), member, conditioned_tol, pair_margin
    for idx in zip(*np.nonzero(fold), strict=True):
        wl, Rl, t = ws[idx].tolist(), Rs[idx].tolist(), float(th1[idx])
        elbow = _elbow(lengths, wl, t)
        if elbow is None or not (is_fold(elbow) or is_banded(lengths, elbow)):
            continue
        for s in (0, 1) if branch is None else (int(branch[idx]),):
            x = fold_member(lengths, lo_l, hi_l, wl, Rl, elbow, t, s)[0]
            at.append(idx + (s,))
            rows.append(x)
            extra.append(conditioned_tol(math.sin(x[3])))
            pair.append(pair_margin(x[2], x[4], lo_l, hi_l))
    if not rows:
        return
    X, ext, pr = np.array(rows), np.array(extra), np.array(pair)
    where = tuple(np.array(at).T)
    widen = np.zeros_like(X)
    widen[:, 2] = widen[:, 4] = ext
    inside = (X >= lower - LIMIT_TOL - widen) & (X <= upper + LIMIT_TOL + widen)
    inside[:, [2, 4]] &= (pr >= -LIMIT_TOL)[:, None]
    q[where] = X
    inlim[where] = inside
    if margin is not None:
        m = _circular_margin(X[:, _SCANNED], lower[_SCANNED], upper[_SCANNED])
        m[:, :2] = np.minimum(m[:, :2] + ext[:, None], pr[:, None])
        margin[where] = m


def _circular_margin(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Signed angular distance of x to the arc [lo, hi]: positive inside, negative outside.

    r − |d|, with r = (hi − lo)/2 the half-width and d = x − (lo + hi)/2 wrapped into
    [−π, π] (its circular offset from the arc's centre): min(x − lo, hi − x) inside, minus
    the circular distance to the nearer end outside.
    """
    d = x - 0.5 * (lo + hi)
    d -= _TWO_PI * np.rint(d * (1.0 / _TWO_PI))
    return 0.5 * (hi - lo) - np.abs(d)


def _pair_margin_arr(th3: np.ndarray, th5: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """:func:`pair_margin` on arrays (the same operations)."""
    m3, m5 = 0.5 * (lower[2] + upper[2]), 0.5 * (lower[4] + upper[4])
    x3 = m3 + (np.mod(th3 - m3 + math.pi, _TWO_PI) - math.pi)
    x5 = m5 + (np.mod(th5 - m5 + math.pi, _TWO_PI) - math.pi)
    return np.minimum((x3 - lower[2]) + (x5 - lower[4]), (upper[2] - x3) + (upper[4] - x5)) + LIMIT_TOL


def _wrap_arr(x: np.ndarray, lo: float, slack: float = LIMIT_TOL) -> np.ndarray:
    return lo - slack + np.mod(x - lo + slack, _TWO_PI)


def _clip_arrays(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
    """:func:`clip_to_limits` in place on q (..., 7) (NaN rows stay NaN)."""
    raw3, raw5, bent = q[..., 2].copy(), q[..., 4].copy(), q[..., 3] < math.pi / 3
    np.clip(q, lower, upper, out=q)
    total = raw3 + raw5
    a = np.maximum(lower[2], total - upper[4])
    b = np.minimum(upper[2], total - lower[4])
    with np.errstate(invalid="ignore"):
        move = bent & ((q[..., 2] != raw3) | (q[..., 4] != raw5))
        side = np.where(total < lower[2] + lower[4], lower[2], upper[2])  # a > b: Σ outside its range
        th3 = np.where(a <= b, np.minimum(np.maximum(raw3, a), b), side)
    q[..., 2] = np.where(move, th3, q[..., 2])
    q[..., 4] = np.where(move, np.clip(total - th3, lower[4], upper[4]), q[..., 4])
