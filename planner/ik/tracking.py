"""First-order steps along a hand-pose segment, shared by the closed forms' ``follow``.

The path's own step from (q, T_a) to T_b is

    δ = min ‖Δq‖  subject to  J(q) Δq = e,  lower ≤ q + Δq ≤ upper    [rad],
    e = (p_b − p_a [m], log(R_b R_aᵀ) [rad]),

the least joint step that moves the hand from T_a to T_b to first order within the limits
(:func:`_own_step`; J the 6×7 Jacobian, linear rows first, world-aligned). The rotation
log and exp (:func:`_log_rotation`, :func:`_exp_rotation`) place the sub-steps on the
geodesic between two orientations. Used by :func:`planner.ik.armar.follow.follow` and
:meth:`planner.ik.SrsIK.follow`; the names are private to planner.ik.
"""

from __future__ import annotations

import math

import numpy as np

__all__: list[str] = []

_RANK_TOL = 1e-9  # σ_min / σ_max below this: J is singular, no null vector


def _own_step(ik, q, T_prev, T) -> float:
    """Return the least joint step δ that tracks the hand from T_prev to T within the limits.

    δ = min ‖Δq‖ [rad] subject to J(q) Δq = e and lower ≤ q + Δq ≤ upper: the least
    joint step that moves the hand from T_prev to T to first order without leaving the
    limits, e = (p − p_prev [m], log(R R_prevᵀ) [rad]), J = ik.arm.jacobian(q) (6, 7),
    linear rows first, world-aligned; q (7,) within the limits.

    With J of rank 6, Δq = J⁺e + z n (n the unit null vector, J⁺e ⟂ n) and every limit
    bounds the scalar z; the z in those bounds nearest to 0 gives δ. When the bounds
    contradict each other (no first-order step stays within the limits: two limits
    meet), z minimizes the worst violation max_j dist(Δq_j, [lower_j − q_j, upper_j − q_j])
    (bisection); when J is singular (σ_min ≤ 10⁻⁹ σ_max), δ = ‖J⁺e‖.
    """
    e = np.empty(6)
    e[:3] = T[:3, 3] - T_prev[:3, 3]
    e[3:] = _log_rotation(T[:3, :3] @ T_prev[:3, :3].T)
    J = ik.arm._jacobian(q)
    U, S, Vt = np.linalg.svd(J)
    if S[-1] <= _RANK_TOL * S[0]:
        return float(np.linalg.norm(np.linalg.lstsq(J, e, rcond=None)[0]))
    dq = Vt[:6].T @ ((U.T @ e) / S)
    nv = Vt[6]
    lo, hi = np.minimum(ik.lower - q, 0.0) - dq, np.maximum(ik.upper - q, 0.0) - dq  # z·n_j ∈ [lo_j, hi_j]
    z_lo, z_hi = -np.inf, np.inf
    for j in range(7):
        if nv[j] > 0.0:
            z_lo, z_hi = max(z_lo, lo[j] / nv[j]), min(z_hi, hi[j] / nv[j])
        elif nv[j] < 0.0:
            z_lo, z_hi = max(z_lo, hi[j] / nv[j]), min(z_hi, lo[j] / nv[j])
    if z_lo <= z_hi:
        return float(np.linalg.norm(dq + min(max(0.0, z_lo), z_hi) * nv))
    a, b = z_hi, z_lo  # contradicting bounds: the z of least worst violation in between
    for _ in range(60):
        z = 0.5 * (a + b)
        viol = np.maximum(lo - z * nv, 0.0)  # below: grows as z n_j falls
        over = np.maximum(z * nv - hi, 0.0)
        below_worse = np.max(np.where(nv > 0, viol, over)) > np.max(np.where(nv > 0, over, viol))
        a, b = (z, b) if below_worse else (a, z)
    return float(np.linalg.norm(dq + 0.5 * (a + b) * nv))


def _log_rotation(R) -> np.ndarray:
    """Rotation vector ω (3,) [rad] with R = exp([ω]×), |ω| ≤ π (closed form; scipy within 1e-6 of π)."""
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # sin φ · axis
    s, c = float(np.linalg.norm(v)), 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    if s < 1e-12 and c > 0:
        return v
    if np.pi - math.atan2(s, c) < 1e-6:
        # imported here: scipy.spatial costs ~60-100 ms to import, and only this rare branch needs it
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(R).as_rotvec()
    return (math.atan2(s, c) / s) * v


def _exp_rotation(w) -> np.ndarray:
    """R = exp([ω]×) (3, 3) for a rotation vector ω (3,) [rad] (Rodrigues)."""
    phi = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if phi < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + (math.sin(phi) / phi) * K + ((1.0 - math.cos(phi)) / phi**2) * (K @ K)
