"""The VITE attractor (Bullock & Grossberg), as used by Hersch & Billard.

Continuous form (eq. 3), with time measured in steps:

    r̈ = α (−ṙ + β (r_T − r))

Euler form with a unit time step (eqs 6–9; ERRATA: α and β are per step):

    ṙ_{t+1} = ṙ_t + α (−ṙ_t + β (r_T − r_t))
    r_{t+1} = r_t + ṙ_{t+1}

with ṙ_t = r_t − r_{t−1} the per-step difference. The physical length of a step
(``dt`` seconds) is a separate choice made by the controller; nothing here depends on it.
The same recurrence runs in joint space (r = θ, rad) and in hand space (r = x, m).
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput

__all__ = ["check_gains", "vite_step", "vite_rollout", "analytic_response"]


def check_gains(alpha, beta) -> tuple[float, float]:
    """Validate the VITE gains: 0 < α ≤ 1 and 0 < β < 1 (per step).

    β between 0 and 1 is the paper's condition (Sec. II-B); with α in (0, 1] the
    Euler recurrence is then a stable attractor (both roots of
    z² − (2 − α) z + 1 − α + αβ lie inside the unit circle).
    """
    for name, value in (("alpha", alpha), ("beta", beta)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise InvalidInput(f"{name} must be a real number, got {type(value).__name__}")
        if not np.isfinite(value):
            raise InvalidInput(f"{name} must be finite, got {value!r}")
    if not 0.0 < alpha <= 1.0:
        raise InvalidInput(f"alpha must lie in (0, 1] (a rate per step, e.g. 0.08), got {alpha!r}")
    if not 0.0 < beta < 1.0:
        raise InvalidInput(f"beta must lie in (0, 1) (Hersch & Billard eq. 3, e.g. 0.03), got {beta!r}")
    return float(alpha), float(beta)


def vite_step(r, rdot, r_target, alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """One Euler step of eq. 3 (eqs 6–7, or 8–9 in hand space).

    Parameters are arrays of one shape (k,): position r_t, per-step velocity ṙ_t and
    target r_T. Returns (r_{t+1}, ṙ_{t+1}). Unchecked (hot loop).
    """
    rdot_next = rdot + alpha * (beta * (r_target - r) - rdot)
    return r + rdot_next, rdot_next


def vite_rollout(r0, r_target, steps: int, *, alpha: float = 0.08, beta: float = 0.03) -> np.ndarray:
    """The Euler recurrence from rest at r0: positions r_0 … r_steps, shape (steps + 1, k)."""
    alpha, beta = check_gains(alpha, beta)
    r = np.atleast_1d(np.asarray(r0, dtype=float)).copy()
    target = np.broadcast_to(np.asarray(r_target, dtype=float), r.shape)
    out = np.empty((int(steps) + 1, r.size))
    out[0] = r
    rdot = np.zeros_like(r)
    for k in range(1, int(steps) + 1):
        r, rdot = vite_step(r, rdot, target, alpha, beta)
        out[k] = r
    return out


def analytic_response(t, r0, r_target, *, alpha: float = 0.08, beta: float = 0.03) -> np.ndarray:
    """Exact solution of the continuous eq. 3 from rest at r0 (ṙ(0) = 0).

    With e = r − r_T the error obeys ë + α ė + αβ e = 0, roots
    s₁,₂ = (−α ± √(α² − 4αβ)) / 2, and

        e(t) = e₀ (s₂ e^{s₁t} − s₁ e^{s₂t}) / (s₂ − s₁)        (s₁ ≠ s₂)
        e(t) = e₀ (1 − s t) e^{s t},  s = −α/2                  (critical, α = 4β)

    (complex roots give the underdamped case, e.g. α = 0.08, β = 0.03).
    ``t`` (N,) is in steps; returns r(t), shape (N, k).
    """
    alpha, beta = check_gains(alpha, beta)
    t = np.asarray(t, dtype=float).reshape(-1, 1)
    r0 = np.atleast_1d(np.asarray(r0, dtype=float))
    e0 = r0 - np.asarray(r_target, dtype=float)
    disc = complex(alpha * alpha - 4.0 * alpha * beta)
    root = np.sqrt(disc)
    if abs(root) <= 1e-9 * alpha:
        s = -0.5 * alpha
        shape = (1.0 - s * t) * np.exp(s * t)
    else:
        s1, s2 = 0.5 * (-alpha + root), 0.5 * (-alpha - root)
        shape = np.real((s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1))
    return np.asarray(r_target, dtype=float) + shape * e0
