"""The solutions of an SRS arm where three or four odd axes lie on one line.

Axes 1 and 3 coincide at the aligned shoulder (θ2 = φ_s or φ_s + π), 5 and 7 at the aligned
wrist (θ6 = φ_w or φ_w + π), and axes 3 and 5 at every elbow angle θ4 = θ4* that turns
axis 5 onto axis 3's line: the stretched or folded elbow of an arm without elbow offsets
(the iiwa), but on an arm with offsets another angle (test_ik_srs's other SRS arm: θ4* = 0,
while its elbow stretches at θ4 = −0.20). At a configuration θ* where the axes j ∈ J
(J = {1, 3, 5}, {3, 5, 7} or {1, 3, 5, 7}) lie on one line u they commute, and

    T(θ) = R_u(Σ_{j∈J} σ_j θ_j) T(θ*)   (the other joints of θ* held),

σ_j = ±1 the direction of axis j along u. The pose then fixes only the sum s = Σ σ_j θ_j
(mod 2π) of J's angles: the solutions form a family of dimension |J| − 1 (two or three)
that one arm angle ψ cannot span. Its member nearest r in the box is the weighted
projection of r onto the hyperplane Σ σ_j θ_j = s + 2πm:

    θ_j = clip(r_j + λ σ_j / w_j, lo_j, hi_j),   λ the root of the monotone Σ σ_j θ_j(λ) = c,

one member per shift m within the box's range of the sum
(:func:`planner.ik.srs.family.plane_members`). Where a
joint of J is on its bound, the family's nearest member moves the others along the plane,
which a search over ψ at fixed θ_i + σ θ_k (one aligned pair) does not reach.

A pose is in the family of line (J, θ*) when the points that J's line fixes are where θ*
puts them: the wrist centre W (for 1 ∈ J: W on axis 1 at θ*'s distance from S) and the
shoulder centre S seen from the hand (for 7 ∈ J); :func:`near` tests this to
:data:`NEAR` [m]. The seeds (:func:`seeds`): rows of the closed form that are near θ* in
the other joints of the line, with J's angles replaced by the family's members nearest r.
Not yet solutions: the caller settles each on the arm's forward kinematics.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from planner.ik.srs.family import _boxed, _lines_at, plane_members

__all__ = ["NEAR", "Line", "lines", "near", "seeds"]

NEAR = 1e-2  # m: a pose this near a line's family (W and S as θ* puts them) gives seeds
_LINE_TOL = 1e-6  # rad and m: axes this near one line at θ* make a line
_SEED_GAP = 1e-2  # rad: a closed-form row within this of θ* in the line's other fixed joints is a seed
_ROWS = 4  # seeds: the rows of at most this many distinct sums s
_SETS = ((0, 2, 4), (2, 4, 6), (0, 2, 4, 6))  # the odd joints that can share a line
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Line:
    """A configuration θ* at which the odd axes ``joints`` lie on one line (module docstring).

    Attributes
    ----------
    joints : tuple of int
        The joint indices J (0, 2, 4, 6 for axes 1, 3, 5, 7) on the line.
    fixed : tuple of int
        The joints θ* fixes to put them there (1 and/or 5: the aligned triples, and 3).
    q : ndarray (7,)
        θ*: the fixed joints at their values, J's angles 0 (the others 0) [rad].
    signs : ndarray (|J|,)
        σ_j = ±1: axis j along the line's direction or against it.
    wrist : ndarray (3,)
        W at θ* (world) [m]: where a pose of the family puts the wrist centre (1 ∈ J).
    shoulder : ndarray (3,)
        S in the frame G = T M⁻¹ at θ* [m]: where the family sees the shoulder (7 ∈ J).
    """

    joints: tuple[int, ...]
    fixed: tuple[int, ...]
    q: np.ndarray
    signs: np.ndarray
    wrist: np.ndarray
    shoulder: np.ndarray


def _collinear_elbows(arm, form) -> list[float]:
    """Return the elbow angles θ4 [rad] at which axis 5's direction is ±axis 3's (about axis 4).

    A rotation about the unit w takes the unit a to ±b when w·a = ±w·b (to 1e-9): the angle
    between their parts normal to w (at θ = 0, directions from the arm's joint placements).
    """
    omega, _, _ = _lines_at(arm, np.zeros(7))
    w, a, b = omega[3], omega[4], omega[2]
    out = []
    for sign in (1.0, -1.0):
        if abs(float(w @ a) - sign * float(w @ b)) > 1e-9:
            continue
        x, y = a - (w @ a) * w, sign * b - (w @ (sign * b)) * w
        if np.linalg.norm(x) < 1e-9 or np.linalg.norm(y) < 1e-9:
            continue
        out.append(math.atan2(float(np.cross(x, y) @ w), float(x @ y)))
    return out


def lines(arm, form, lower, upper, *, skip=()) -> list[Line]:
    """Return the in-limit line configurations θ* of the arm (module docstring).

    For J = {1, 3, 5} (θ2 aligned, θ4 = θ4*), {3, 5, 7} (θ4 = θ4*, θ6 aligned) and
    {1, 3, 5, 7} (all three), θ4* from :func:`_collinear_elbows`; each fixed value shifted
    by 2π into its limits (left out when none is within them), kept when J's axis lines at
    θ*, from the arm's joint placements, are within 1e-6 (rad, m) of one line. ``skip``: θ*
    (7,) of four-axis lines found elsewhere (the chain families of
    :func:`planner.ik.srs.family.chains`), left out.
    """
    found = []
    aligned = {1: (form.phi[0], form.phi[0] + math.pi), 5: (form.phi[1], form.phi[1] + math.pi)}
    minv = np.linalg.inv(form.p.home)
    for joints in _SETS:
        fixed = tuple(j for j in (1, 3, 5) if j == 3 or (j == 1 and 0 in joints) or (j == 5 and 6 in joints))
        choices = [aligned[j] if j != 3 else _collinear_elbows(arm, form) for j in fixed]
        for values in itertools.product(*choices):
            wanted = np.zeros(7)
            wanted[list(fixed)] = values
            q = _boxed(wanted, lower, upper)
            if np.abs(np.remainder(q - wanted + math.pi, _TWO_PI) - math.pi).max() > 1e-12:
                continue  # θ* is outside the limits
            if len(joints) == 4 and any(np.abs(q - c).max() <= 1e-9 for c in skip):
                continue
            omega, points, pose = _lines_at(arm, q)
            u, p = omega[joints[0]], points[joints[0]]
            gaps = [np.linalg.norm(np.cross(omega[j], u)) for j in joints]
            gaps += [np.linalg.norm(np.cross(points[j] - p, u)) for j in joints]
            if max(gaps) > _LINE_TOL:
                continue
            G = pose @ minv
            wrist = G[:3, :3] @ form.W0 + G[:3, 3]
            shoulder = G[:3, :3].T @ (form.S - G[:3, 3])
            found.append(Line(joints, fixed, q, np.sign(omega[list(joints)] @ u), wrist, shoulder))
    return found


def near(found: list[Line], form, T) -> list[Line]:
    """Return the lines of ``found`` whose family pose T (4, 4) is within :data:`NEAR` [m] of.

    W = G W0 (G = T M⁻¹) at the line's W (1 ∈ J) and G⁻¹ S at the line's (7 ∈ J).
    """
    G = T @ form.Minv
    R, t = G[:3, :3], G[:3, 3]
    wrist = R @ form.W0 + t
    shoulder = R.T @ (form.S - t)
    out = []
    for line in found:
        if 0 in line.joints and not math.dist(wrist, line.wrist) <= NEAR:
            continue
        if 6 in line.joints and not math.dist(shoulder, line.shoulder) <= NEAR:
            continue
        out.append(line)
    return out


def seeds(line: Line, rows, lower, upper, ref, w) -> tuple[np.ndarray, np.ndarray]:
    """Return the family members nearest ref seeded from closed-form rows, nearest first.

    ``rows`` (k, 7) solutions (or near solutions) of the pose; of the rows whose joints
    ``line.fixed`` are within 1e-2 rad of θ*'s (mod 2π), the one of least such gap per
    distinct sum s (to 1e-3 rad; at most :data:`_ROWS` sums), ``family.plane_members`` of it in
    the box and, per joint j ∈ J and bound b_j, in the box with θ_j = b_j (the family's
    members on that bound: where the pose is only near the family its solutions are a
    curve, which meets the bound at such a point); each of these also with the line's aligned
    middle joints (θ2 and/or θ6) exactly at θ*'s and held (the pair's family, a branch of
    solutions where the pose is in it exactly but θ4 is off θ4*: the rows' θ_mid, ~1e-8 off
    there, are rounding). Returns the seeds (M, 7) [rad] and which joints each holds (on a
    bound, or aligned) (M, 7) bool. Not yet solutions: each reproduces the pose to about
    the row's gap.
    """
    rows = np.asarray(rows, dtype=float).reshape(-1, 7)
    F, J = list(line.fixed), list(line.joints)
    aligned = [j for j in F if j != 3]
    gap = np.abs(np.remainder(rows[:, F] - line.q[F] + math.pi, _TWO_PI) - math.pi).max(axis=1)
    keep = np.isfinite(rows).all(axis=1) & (gap <= _SEED_GAP)
    rows, gap = rows[keep], gap[keep]
    sums = np.remainder(rows[:, J] @ line.signs, _TWO_PI)
    picked: dict = {}
    for k in np.argsort(gap):
        if len(picked) < _ROWS:
            picked.setdefault(round(float(sums[k]), 3) % round(_TWO_PI, 3), k)
    out: list[np.ndarray] = [np.zeros((0, 7))]
    held: list[np.ndarray] = [np.zeros((0, 7), dtype=bool)]
    for k in picked.values():
        boxes: list[tuple[np.ndarray, np.ndarray, int | None]] = [(lower, upper, None)]
        for j in J:
            for b in (lower[j], upper[j]):
                lo, hi = lower.copy(), upper.copy()
                lo[j] = hi[j] = b
                boxes.append((lo, hi, j))
        for lo, hi, pin in boxes:
            M = plane_members(rows[k], J, line.signs, lo, hi, ref, w)
            mask = np.zeros(M.shape, dtype=bool)
            if pin is not None:
                mask[:, pin] = True
            out.append(M)
            held.append(mask)
            # and with the aligned middle joints exactly at θ*'s, held: where the pose is
            # exactly in that pair's family (θ2 or θ6 at φ) but not the line's (θ4 off θ4*),
            # the pair's family is a branch of solutions the row's rounded θ_mid misses
            A = M.copy()
            A[:, aligned] = line.q[aligned]
            out.append(A)
            held.append(mask | np.isin(np.arange(7), aligned))
    S, H = np.concatenate(out), np.concatenate(held)
    order = np.argsort((w * (S - ref) ** 2).sum(-1))
    return S[order], H[order]
