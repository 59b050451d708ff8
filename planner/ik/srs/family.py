"""The aligned-axes families of an SRS arm: their members nearest a reference, as seeds.

Where a triple's middle angle is at θ_mid = φ (or φ + π) its outer axes a and c
coincide (R(b, φ) c = σ a, σ = ±1), and

    R(a, θ_i) R(b, φ) R(c, θ_k) = R(a, θ_i + σ θ_k) R(b, φ),

so the pose fixes only s = θ_i + σ θ_k (mod 2π): the solutions form a family, a line in
(θ_i, θ_k) per 2π shift of s. Its member nearest (r_i, r_k) in the weighted norm within
both boxes is closed form (:func:`planner.ik.srs.search.family_member`).

Near (not at) the alignment, |sin(θ_mid − φ)| = ε ≪ 1, the arm angle ψ sweeps the same
family over a ψ width ~ε: a grid of ψ, or a root of θ_i(ψ) = x, cannot resolve it when ε
is within a few orders of the rounding (1e-12 … 1e-6). The member built here directly in
joint space is then a solution to O(ε) only; the caller polishes it by Newton on the arm's
own forward kinematics and keeps it only when it reproduces the pose and is within the
limits (:meth:`planner.ik.srs.SrsIK.nearest`).

Where the elbow is also stretched (θ4 at a value δ4 that puts axes 3 and 5 on one line) and
both triples are aligned, the four odd axes 1, 3, 5, 7 lie on one line and commute:

    T = R_line(Σ_j σ_j θ_j) T*,   j ∈ {1, 3, 5, 7},

T* the pose at θ* (the odd angles 0), σ_j = ±1 the direction of axis j along the line. The
pose then fixes only s = Σ σ_j θ_j (mod 2π): a family of dimension three, which no pair
family spans. Its member nearest r within the box is the weighted projection onto the
hyperplane, θ_j = clip(r_j + λ σ_j / w_j) with λ the root of the monotone Σ σ_j θ_j(λ) = s
(:func:`chain_members`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from planner.ik.srs.arm_angle import rotation
from planner.ik.srs.search import FAMILY_GAP, extremes, family_member

__all__ = ["ALIGNED_SIN", "Chain", "chain_members", "chains", "members", "plane_members"]

#: |sin(θ_mid − φ)| at or below this: the triple is taken as aligned (1 − |cos| ≤ FAMILY_GAP)
ALIGNED_SIN = math.sqrt(2.0 * FAMILY_GAP)
_TRIPLES = ((0, 1, 2), (4, 5, 6))  # (first, middle, last) joint indices of shoulder and wrist
_TWO_PI = 2.0 * math.pi


def members(form, ps, lower, upper, ref, w) -> np.ndarray:
    """Return the family members nearest ref, seeded at every near-aligned extreme: (M, 7).

    For every extreme ψ_x of U (the cosine of a middle angle's offset) with gap
    1 − |U| ≤ FAMILY_GAP (``search.extremes``) and every branch of that elbow sign at ψ_x,
    each triple of the row with |sin(θ_mid − φ)| ≤ :data:`ALIGNED_SIN` has its outer angles
    replaced by the family member nearest (r_i, r_k): θ_i = x, θ_k = σ (s − x) wrapped
    into [lower_k, upper_k], s = θ_i + σ θ_k of the row, σ = sign cos(θ_mid − φ); each such
    member is followed by the elbow's closed-form rows at both roots ψ within 1e-3 rad of ψ_x
    of θ_i(ψ) = x (mod π: the two middle-angle signs). Rows whose family has no member within
    the limits, or that are not finite, are left out.

    Parameters
    ----------
    form : ArmAngleForm
        The arm's closed form.
    ps : PoseSetup
        ``form.setup`` of one pose.
    lower, upper : ndarray (7,)
        Joint limits [rad].
    ref, w : ndarray (7,)
        Reference configuration [rad] and weights (≥ 0) of Σ w_j (θ_j − r_j)².

    Returns
    -------
    ndarray (M, 7)
        Seeds [rad], not yet solutions: each reproduces the pose to O(|sin(θ_mid − φ)|).
    """
    near = [(px, e, t) for px, gap, _s, e, t, _rho in extremes(ps.values[0]) if gap <= FAMILY_GAP]
    if not near:
        return np.zeros((0, 7))
    at_x = form.angles(ps, np.array([[px for px, _, _ in near]]), lower=lower, upper=upper)[0]
    out, roots = [], []
    for (px, e, t), rows in zip(near, at_x, strict=True):
        V = ps.values[0, e]
        N, D = (V[5], V[6]) if t else (V[0], V[1])
        for q in rows[4 * e : 4 * e + 4]:
            m = _projected(form, q, lower, upper, ref, w)
            if m is not None:
                out.append(m)
                # and where θ_i(ψ) = x (or x + π): the closed form's rows, exact solutions
                # where it resolves ψ that finely
                roots += [(psi, e) for psi in _roots_near(N, D, m[4 if t else 0], px)]
    if roots:
        at_r = form.angles(ps, np.array([[psi for psi, _ in roots]]), lower=lower, upper=upper)[0]
        for (_psi, e), rows in zip(roots, at_r, strict=True):
            out += list(rows[4 * e : 4 * e + 4])
    Q = np.array(out).reshape(-1, 7)
    Q = _boxed(Q[np.isfinite(Q).all(axis=1)], lower, upper)
    return np.unique(Q, axis=0)


def _roots_near(N, D, x: float, psi_x: float) -> list[float]:
    """Return the roots ψ within 1e-3 rad of ψ_x of N(ψ) cos x − D(ψ) sin x = 0 (N, D (3,): sin, cos, 1)."""
    cx, sx = math.cos(x), math.sin(x)
    A, B, C = (N[m] * cx - D[m] * sx for m in range(3))
    rho = math.hypot(A, B)
    if not rho > 1e-300 or not abs(C / rho) <= 1.0 + 1e-12:
        return []
    half, delta = math.acos(min(max(-C / rho, -1.0), 1.0)), math.atan2(A, B)
    out = []
    for r in (delta + half, delta - half):
        r = math.remainder(r, _TWO_PI)
        if abs(math.remainder(r - psi_x, _TWO_PI)) <= 1e-3:
            out.append(r)
    return out


def _boxed(Q: np.ndarray, lower, upper) -> np.ndarray:
    """Return Q (..., 7), every angle at its 2π shift nearest the limits and clipped into them [rad]."""
    up = lower + np.mod(Q - lower, _TWO_PI)  # in [lower, lower + 2π)
    down = up - _TWO_PI
    return np.clip(np.where((up > upper) & (lower - down < up - upper), down, up), lower, upper)


def _projected(form, q, lower, upper, ref, w) -> np.ndarray | None:
    """Return q with every aligned triple's outer angles moved to its family's nearest member (or None)."""
    if not np.isfinite(q).all():
        return None
    m = _boxed(q, lower, upper)
    moved = False
    for t, (i, j, k) in enumerate(_TRIPLES):
        off = m[j] - form.phi[t]
        if not abs(math.sin(off)) <= ALIGNED_SIN:
            continue
        sigma = 1.0 if math.cos(off) > 0.0 else -1.0
        s = m[i] + sigma * m[k]
        x = family_member(lower, upper, ref, w, i, k, sigma, s)
        if math.isnan(x):
            return None
        m[i] = x
        m[k] = _into(sigma * (s - x), lower[k], upper[k])
        moved = True
    return m if moved else None


def _into(v: float, lo: float, hi: float) -> float:
    """Return the 2π shift of angle v nearest the interval [lo, hi], clipped into it [rad]."""
    return float(_boxed(np.array([v]), np.array([lo]), np.array([hi]))[0])


_ODD = np.array([0, 2, 4, 6])  # the joints of the four axes that a stretched, aligned pose puts on one line
_LINE_TOL = 1e-6  # rad and m: axes 1, 3, 5, 7 at θ* this near one line make a chain
_CHAIN_SEED = 1e-2  # m and rad: a chain member is polished only when it misses the pose by less


@dataclass(frozen=True)
class Chain:
    """A configuration θ* at which axes 1, 3, 5, 7 lie on one line (module docstring).

    Attributes
    ----------
    q : ndarray (7,)
        θ*: θ2, θ4, θ6 at their aligned and stretched values, the odd angles 0 [rad].
    pose : ndarray (4, 4)
        T* = T(θ*), the hand pose at θ* [m].
    axis, point : ndarray (3,)
        The line's unit direction (axis 1's) and a point on it [m].
    signs : ndarray (4,)
        σ_j = ±1: axis j (1, 3, 5, 7) along ``axis`` or against it.
    """

    q: np.ndarray
    pose: np.ndarray
    axis: np.ndarray
    point: np.ndarray
    signs: np.ndarray


def chains(arm, form, lower, upper) -> list[Chain]:
    """Return the in-limit configurations θ* that put axes 1, 3, 5, 7 on one line.

    θ2 ∈ {φ_s, φ_s + π}, θ4 ∈ {δ4, δ4 + π}, θ6 ∈ {φ_w, φ_w + π} (each shifted by 2π into its
    limits, left out when it is not within them), the odd angles 0 (shifted likewise); kept
    when the four axis lines at θ*, from the arm's own joint placements, are within 1e-6 (rad,
    m) of axis 1's line.
    """
    found = []
    for a2, a4, a6 in itertools.product((0.0, math.pi), repeat=3):
        q = np.zeros(7)
        q[[1, 3, 5]] = form.phi[0] + a2, form._delta4 + a4, form.phi[1] + a6
        q = _boxed(q, lower, upper)
        wanted = np.zeros(7)
        wanted[[1, 3, 5]] = form.phi[0] + a2, form._delta4 + a4, form.phi[1] + a6
        if np.abs(np.remainder(q - wanted + math.pi, 2 * math.pi) - math.pi).max() > 1e-12:
            continue  # θ* is outside the limits
        omega, points, pose = _lines_at(arm, q)
        u, p = omega[0], points[0]
        gaps = [np.linalg.norm(np.cross(omega[j], u)) for j in _ODD]
        gaps += [np.linalg.norm(np.cross(points[j] - p, u)) for j in _ODD]
        if max(gaps) <= _LINE_TOL:
            signs = np.sign(omega[_ODD] @ u)
            found.append(Chain(q, pose, u, p, signs))
    return found


def _lines_at(arm, q) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World axis directions (7, 3), points (7, 3) and the hand pose (4, 4) at q (7,)."""
    T = np.eye(4)
    omega, points = [], []
    for joint, angle in zip(arm.joints, q, strict=True):
        T = T @ joint.placement
        axis = np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis)
        omega.append(T[:3, :3] @ axis)
        points.append(T[:3, 3].copy())
        turn = np.eye(4)
        turn[:3, :3] = rotation(axis, angle)
        T = T @ turn
    return np.array(omega), np.array(points), T @ arm.tip_placement


def chain_members(chain: Chain, T, lower, upper, ref, w) -> np.ndarray:
    """Return the members nearest ref of ``chain``'s family of pose T, one per 2π shift of s: (M, 7).

    s = Σ σ_j θ_j is the angle of R_T R*ᵀ about the line; a member is θ* with its odd angles
    replaced by the weighted projection of ref onto Σ σ_j θ_j = s + 2πm within their limits
    (weights w, a zero weight taken as 1e-9 of the largest). None when T is not within 1e-2 of
    the family (the line's rotation by s misses T's position or rotation by more): (0, 7).
    Seeds, not yet solutions: each reproduces T to about its distance from the family.
    """
    R = T[:3, :3] @ chain.pose[:3, :3].T
    u = chain.axis
    s = math.atan2(
        0.5 * float(u @ np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])),
        0.5 * (float(np.trace(R)) - 1.0),
    )
    turn = rotation(u, s)
    moved = turn @ (chain.pose[:3, 3] - chain.point) + chain.point
    miss = max(
        float(np.linalg.norm(moved - T[:3, 3])), float(np.abs(turn @ chain.pose[:3, :3] - T[:3, :3]).max())
    )
    if not miss <= _CHAIN_SEED:
        return np.zeros((0, 7))
    base = chain.q.copy()  # θ* (odd angles 0) with Σ σ_j θ_j = s
    base[_ODD[0]] = chain.signs[0] * s
    return plane_members(base, _ODD, chain.signs, lower, upper, ref, w)


def plane_members(q, joints, signs, lower, upper, ref, w) -> np.ndarray:
    """Return q with J's angles at the members nearest ref of Σ σ_j θ_j = s (mod 2π): (M, 7).

    s = Σ_{j∈J} σ_j q_j; one row per shift c = s + 2πm within the box's range of the sum,
    θ_j = clip(r_j + λ σ_j / w_j) with λ the root of Σ σ_j θ_j(λ) = c by bisection (weights
    w, a zero weight taken as 1e-9 of the largest, at least 1e-9). Every row is the weighted
    projection of ref onto that hyperplane within the box [rad].
    """
    J = list(joints)
    sig = np.asarray(signs, dtype=float)
    lo, hi, r = lower[J], upper[J], ref[J]
    wj = np.maximum(w[J], 1e-9 * max(float(np.max(w[J])), 1.0))
    s = float(sig @ q[J])
    least = float(np.where(sig > 0, lo, -hi).sum())  # the range of Σ σ_j θ_j over the box
    most = float(np.where(sig > 0, hi, -lo).sum())
    out = []
    for m in range(math.ceil((least - s) / _TWO_PI), math.floor((most - s) / _TWO_PI) + 1):
        c = s + _TWO_PI * m
        a, b = -1.0, 1.0  # bracket λ: Σ σ_j clip(r_j + λ σ_j / w_j) is nondecreasing in λ
        while _sum(a, r, sig, wj, lo, hi) > c:
            a *= 2.0
        while _sum(b, r, sig, wj, lo, hi) < c:
            b *= 2.0
        for _ in range(200):
            mid = 0.5 * (a + b)
            if mid in (a, b):
                break
            if _sum(mid, r, sig, wj, lo, hi) < c:
                a = mid
            else:
                b = mid
        row = np.array(q, dtype=float)
        row[J] = np.clip(r + 0.5 * (a + b) * sig / wj, lo, hi)
        out.append(row)
    return np.array(out).reshape(-1, 7)


def _sum(lam: float, r, sig, wj, lo, hi) -> float:
    """Σ σ_j clip(r_j + λ σ_j / w_j, lo_j, hi_j) [rad]."""
    return float(sig @ np.clip(r + lam * sig / wj, lo, hi))
