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
"""

from __future__ import annotations

import math

import numpy as np

from planner.ik.srs.search import FAMILY_GAP, extremes, family_member

__all__ = ["ALIGNED_SIN", "members"]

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
