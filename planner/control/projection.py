"""Closed-form projection of the two VITE proposals onto the arm (Hersch & Billard eq. 11).

Eq. 10 linearized at θ_t (x ≈ x_t + J_t Δθ) is the least-squares problem

    min_Δθ  (Δθ − d)ᵀ W^θ (Δθ − d) + (J Δθ − e)ᵀ W^x (J Δθ − e)

with d = θ^d_{t+1} − θ_t (n,) [rad] and e = x^d_{t+1} − x_t (m,) [m, rad]. Its solution
is eq. 11, Δθ = (W^θ + Jᵀ W^x J)⁻¹ (Jᵀ W^x e + W^θ d). With R = (W^θ)⁻¹ and the
push-through identity it is the same as

    Δθ = d + R Jᵀ (W^x⁻¹ + J R Jᵀ)⁻¹ (e − J d),                                  (*)

an m × m symmetric positive definite solve (m = 3 or 6) instead of n × n, which stays
finite when a joint weight is infinite (R_i = 0 at a limit in eq. 12) and, for
R = I/λ², d = 0, is damped least squares Jᵀ (λ² W^x⁻¹ + J Jᵀ)⁻¹ e.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from planner.errors import SolverError

__all__ = ["closed_form_step"]


def closed_form_step(J: np.ndarray, e: np.ndarray, d: np.ndarray, r: np.ndarray, wx_inv: np.ndarray):
    """Δθ of eq. 11 through (*): J (m, n), e (m,), d (n,), r = diag (W^θ)⁻¹ (n,) ≥ 0,
    wx_inv = diag (W^x)⁻¹ (m,) > 0. Returns Δθ (n,) [rad]. Unchecked (hot loop)."""
    JR = J * r
    M = JR @ J.T
    M.flat[:: M.shape[0] + 1] += wx_inv
    _, y, info = lapack.dposv(M, e - J @ d)
    if info != 0:
        raise SolverError(
            f"eq. 11 system is not positive definite (LAPACK dposv info={info}): weights must be > 0",
            status=str(info),
            solver="lapack-dposv",
        )
    return d + JR.T @ y
