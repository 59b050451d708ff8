"""A polyline as a rest-to-rest motion on uniform knots: the optimizer's start and the fallback.

Each edge i of the polyline v_0, …, v_E (joint space) gets m_i ≥ 3 of the N = Σ m_i uniform
intervals of normalized time s ∈ [0, 1] (h = 1 / N), and on them the motion

    q(s) = v_i + (v_{i+1} − v_i) p̂((s − s_i) / D_i),   D_i = m_i h,

with p̂ the rest-to-rest unit profile of :func:`unit_profile`: the discrete minimum-jerk motion
0 → 1 with a constant jerk on each of m intervals (the transcription of
:mod:`planner.trajopt.transcription` in one dimension: minimize Σ û_k² subject to p̂(1) = 1,
p̂'(1) = p̂''(1) = 0, from rest at 0; its minimum-norm solution). p̂ rises monotonically from 0 to
1 (its velocity quadratics are ≥ 0; checked in the tests), so the motion stays on the polyline,
stops at every vertex, and is a C² piecewise cubic: the knot states of a
:class:`~planner.polynomial.KnotStates` on uniform knots.

The intervals are shared in proportion to each edge's weighted length max_j |Δv_j| / w_j (w the
velocity limits, or 1), at least 3 each (the fewest that meet the three end conditions).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from planner.trajopt.qp import propagation

__all__ = ["unit_profile", "allocate", "polyline_states", "MIN_INTERVALS"]

#: The fewest intervals of one edge: a constant jerk per interval meets p̂(1) = 1, p̂'(1) =
#: p̂''(1) = 0 from rest only with three or more.
MIN_INTERVALS = 3


@lru_cache(maxsize=256)
def unit_profile(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return the unit profile on m intervals: p̂, p̂', p̂'' at the m + 1 knots and the jerks û (m,).

    Unit time τ ∈ [0, 1], knots τ_k = k / m; û = Aᵀ (A Aᵀ)⁻¹ (1, 0, 0) with A the end rows of
    the propagation from rest (:func:`planner.trajopt.qp.propagation`). Read-only arrays.
    """
    Gq, Gv, Ga = propagation(m + 1)
    A = np.vstack([Gq[-1], Gv[-1], Ga[-1]])
    u = A.T @ np.linalg.solve(A @ A.T, np.array([1.0, 0.0, 0.0]))
    out = (Gq @ u, Gv @ u, Ga @ u, u)
    out[0][0], out[0][-1], out[1][[0, -1]], out[2][[0, -1]] = 0.0, 1.0, 0.0, 0.0
    for arr in out:
        arr.setflags(write=False)
    return out


def allocate(vertices: np.ndarray, total: int, *, weights: np.ndarray | None = None) -> np.ndarray:
    """Return m_i (E,) intervals per edge: ≥ MIN_INTERVALS, about ``total`` in all, ∝ weighted length.

    Weighted length of edge i: max_j |v_{i+1,j} − v_{i,j}| / w_j (``weights`` w (n,), default 1).
    """
    steps = np.abs(np.diff(vertices, axis=0))
    if weights is not None:
        steps = steps / weights
    length = steps.max(axis=1)
    E = length.shape[0]
    share = length / length.sum() if length.sum() > 0 else np.full(E, 1.0 / E)
    return np.maximum(MIN_INTERVALS, np.round(share * total)).astype(np.int64)


def polyline_states(vertices: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, ...]:
    """Return the normalized knot states (Q, Q', Q'' (K, n), U (K − 1, n)) of the polyline motion.

    K = Σ counts + 1 knots on s ∈ [0, 1]; derivatives with respect to s (module docstring):
    on edge i, Q = v_i + Δ_i p̂, Q' = Δ_i p̂' / D_i, Q'' = Δ_i p̂'' / D_i², U = Δ_i û / D_i³.
    """
    vertices = np.asarray(vertices, dtype=float)
    N = int(np.sum(counts))
    n = vertices.shape[1]
    Q, dQ, ddQ = np.zeros((N + 1, n)), np.zeros((N + 1, n)), np.zeros((N + 1, n))
    U = np.zeros((N, n))
    k = 0
    for i, m in enumerate(counts):
        m = int(m)
        p, dp, ddp, u = unit_profile(m)
        D = m / N
        delta = vertices[i + 1] - vertices[i]
        Q[k : k + m + 1] = vertices[i] + p[:, None] * delta
        dQ[k : k + m + 1] = dp[:, None] * delta / D
        ddQ[k : k + m + 1] = ddp[:, None] * delta / D**2
        U[k : k + m] = u[:, None] * delta / D**3
        k += m
    Q[0], Q[-1] = vertices[0], vertices[-1]
    return Q, dQ, ddQ, U
