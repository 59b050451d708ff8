"""The duration of a normalized motion: the shortest that keeps every rate within its limit.

A motion q(s) on normalized time s = t / T ∈ [0, 1] (a C² piecewise cubic: knot states Q, Q',
Q'' and jerks U, derivatives in s) run over T seconds has q̇ = Q'(s) / T, q̈ = Q''(s) / T² and
q⃛ = U / T³. Its geometric path and its joint squared jerk's minimizers do not depend on T
(∫ ‖q⃛‖² dt = T⁻⁵ h Σ ‖u_k‖²): time scaling, not retiming. The shortest T within the limits is

    T* = max( max_j V_j / v_j,  √(max_j A_j / a_j),  ∛(max_j J_j / j_j) ) · (1 + RATE_MARGIN)

with V_j, A_j, J_j the exact maxima over s of |Q'_j|, |Q''_j|, |U_j|: per interval the range of
the velocity quadratic (:func:`planner.trajopt.transcription.quadratic_range`: ends and vertex),
the linear Q'' at both ends, the constant jerk. Exact, not sampled, so at T* every rate is
within its limit at every time, and one of them reaches it.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InfeasibleProblem
from planner.trajopt.transcription import RATE_MARGIN, Layout, quadratic_range

__all__ = ["peak_rates", "shortest_duration"]


def peak_rates(layout: Layout, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (V, A, J) (n,): exact maxima over s ∈ [0, 1] of |Q'|, |Q''|, |U| of normalized x."""
    Q, dQ, ddQ, U = layout.split(x)
    low, high = quadratic_range(dQ[:-1], ddQ[:-1], U, layout.h)
    V = np.maximum(np.abs(low), np.abs(high)).max(axis=0)
    A = np.abs(ddQ).max(axis=0)
    J = np.abs(U).max(axis=0)
    return V, A, J


def shortest_duration(
    layout: Layout, x: np.ndarray, *, v_max=None, a_max=None, j_max=None, min_duration: float
) -> float:
    """Return T* [s] (module docstring), at least ``min_duration``.

    ``v_max``, ``a_max``, ``j_max``: (n,) limits [rad/s, rad/s², rad/s³] or None (not bound).
    Raises InfeasibleProblem when no limit is given (any duration would do: nothing fixes T).
    """
    V, A, J = peak_rates(layout, x)
    candidates = [min_duration]
    if v_max is not None:
        candidates.append(float(np.max(V / v_max)))
    if a_max is not None:
        candidates.append(float(np.sqrt(np.max(A / a_max))))
    if j_max is not None:
        candidates.append(float(np.cbrt(np.max(J / j_max))))
    if len(candidates) == 1:
        raise InfeasibleProblem(
            "no velocity, acceleration or jerk limit is given, so nothing sets the duration: give "
            "v_max (or an arm whose URDF has velocity limits), a_max or j_max",
            status="no_limits",
        )
    return max(candidates) * (1.0 + 4.0 * RATE_MARGIN)
