"""Direct transcription of a rest-to-rest motion as a triple integrator with jerk control.

Time is normalized, s = t / T ∈ [0, 1], with K knots s_k = k h_s, h_s = 1 / (K − 1). The
state at knot k is (q_k, q'_k, q''_k) (derivatives with respect to s: q' = T q̇,
q'' = T² q̈), and the control on interval k is a constant jerk u_k = q''' = T³ q⃛.
The exact discretization of q''' = u (zero-order hold) is, per joint,

    q_{k+1}   = q_k + h_s q'_k + h_s²/2 q''_k + h_s³/6 u_k
    q'_{k+1}  = q'_k + h_s q''_k + h_s²/2 u_k
    q''_{k+1} = q''_k + h_s u_k,

so q(s) is a C² piecewise cubic (the class of uniform cubic splines) and every
constraint and cost below is exact for it, not an approximation of a continuous one:

    joint squared jerk  ∫₀ᵀ ‖q⃛‖² dt = T⁻⁵ h_s Σ_k ‖u_k‖²            [rad²/s⁵].

Bounds on q̇, q̈, q⃛ become bounds on q' ≤ v_max T, q'' ≤ a_max T², u ≤ j_max T³, so the
problem's matrices depend on K only; T, q0 and the goal enter through bounds and
parameters. Acceleration (piecewise linear) and jerk (piecewise constant) bounds at
the knots hold everywhere; position bounds hold everywhere too (the QP bounds the Bézier points of
every interval's cubic, IPOPT does when its knot-only optimum overshoots), velocity bounds
are imposed at the knots.

Variables are stacked knot-major: x = [vec(Q), vec(Q'), vec(Q''), vec(U)] with
Q (n, K) column k = q_k (CasADi column-major ``veccat``), U (n, K − 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Layout", "Solution", "quintic_guess", "resample_guess"]


@dataclass(frozen=True)
class Layout:
    """Index bookkeeping of the stacked variable vector for n joints and K knots."""

    n: int
    knots: int

    @property
    def intervals(self) -> int:
        return self.knots - 1

    @property
    def h(self) -> float:
        """Normalized interval h_s = 1 / (K − 1)."""
        return 1.0 / self.intervals

    @property
    def size(self) -> int:
        return 3 * self.n * self.knots + self.n * self.intervals

    def block(self, name: str) -> slice:
        """Slice of block ``"q"``, ``"dq"``, ``"ddq"`` (n K each) or ``"u"`` (n (K − 1))."""
        nk = self.n * self.knots
        start = {"q": 0, "dq": nk, "ddq": 2 * nk, "u": 3 * nk}[name]
        return slice(start, start + (self.n * self.intervals if name == "u" else nk))

    def split(self, x: np.ndarray):
        """x → (Q, Q', Q'', U) as (K, n), (K, n), (K, n), (K − 1, n) arrays."""
        x = np.asarray(x, dtype=float).ravel()
        return tuple(x[self.block(b)].reshape(-1, self.n) for b in ("q", "dq", "ddq", "u"))

    def stack(self, Q, dQ, ddQ, U) -> np.ndarray:
        """Inverse of :meth:`split`."""
        return np.concatenate([np.asarray(a, dtype=float).ravel() for a in (Q, dQ, ddQ, U)])


@dataclass
class Solution:
    """A solved transcription in physical units, evaluated exactly between knots.

    ``q, qd, qdd`` (K, n) are the knot states [rad, rad/s, rad/s²], ``jerk`` (K − 1, n)
    the constant jerk of each interval [rad/s³], ``duration`` T [s].
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    jerk: np.ndarray
    duration: float

    @classmethod
    def from_normalized(cls, layout: Layout, x: np.ndarray, duration: float) -> Solution:
        Q, dQ, ddQ, U = layout.split(x)
        T = float(duration)
        return cls(Q.copy(), dQ / T, ddQ / T**2, U / T**3, T)

    @property
    def times(self) -> np.ndarray:
        """Knot times t_k = k T / (K − 1) [s], shape (K,)."""
        return np.linspace(0.0, self.duration, self.q.shape[0])

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The exact piecewise cubic at times t (M,) in [0, T]: q, q̇, q̈, q⃛, each (M, n).

        On interval k with τ = t − t_k:  q = q_k + q̇_k τ + q̈_k τ²/2 + u_k τ³/6.
        """
        t = np.clip(np.asarray(t, dtype=float).ravel(), 0.0, self.duration)
        h = self.duration / self.jerk.shape[0]
        k = np.minimum((t / h).astype(int), self.jerk.shape[0] - 1)
        tau = (t - k * h)[:, None]
        q0, v0, a0, u = self.q[k], self.qd[k], self.qdd[k], self.jerk[k]
        q = q0 + v0 * tau + a0 * tau**2 / 2 + u * tau**3 / 6
        qd = v0 + a0 * tau + u * tau**2 / 2
        qdd = a0 + u * tau
        return q, qd, qdd, u

    @property
    def joint_cost(self) -> float:
        """∫ ‖q⃛‖² dt = h Σ ‖u_k‖² [rad²/s⁵] (exact for piecewise-constant jerk)."""
        h = self.duration / self.jerk.shape[0]
        return float(h * np.sum(self.jerk**2))


def quintic_guess(layout: Layout, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Normalized variables of the joint quintic q0 + (q1 − q0)(10s³ − 15s⁴ + 6s⁵) (Flash &
    Hogan's rest-to-rest minimum jerk): states at the knots, u_k the mean jerk of each
    interval (the difference of the knot accelerations over h_s)."""
    s = np.linspace(0.0, 1.0, layout.knots)[:, None]
    dq = (np.asarray(q1) - np.asarray(q0))[None, :]
    Q = q0[None, :] + dq * (10 * s**3 - 15 * s**4 + 6 * s**5)
    dQ = dq * (30 * s**2 - 60 * s**3 + 30 * s**4)
    ddQ = dq * (60 * s - 180 * s**2 + 120 * s**3)
    return layout.stack(Q, dQ, ddQ, np.diff(ddQ, axis=0) / layout.h)


def resample_guess(layout: Layout, traj) -> np.ndarray:
    """Normalized variables from a seed :class:`~planner.Trajectory`, its time axis scaled
    onto s ∈ [0, 1] (a seed of another duration is stretched): q, q̇, q̈ interpolated
    linearly at the knot times (exact when the seed is sampled at the knots),
    u_k = (q''_{k+1} − q''_k) / h_s.

    A seed that is itself a transcription on the same knots (``min_jerk(..., dt=None)``)
    is reproduced exactly, so it is a feasible starting point.
    """
    t = traj.t - traj.t[0]
    T_seed = t[-1]
    s_seed = t / T_seed
    s = np.linspace(0.0, 1.0, layout.knots)

    def interp(y):
        return np.column_stack([np.interp(s, s_seed, y[:, j]) for j in range(y.shape[1])])

    Q = interp(traj.q)
    dQ = interp(traj.qd) * T_seed  # q' = dq/ds = T_seed q̇
    ddQ = interp(traj.qdd) * T_seed**2
    return layout.stack(Q, dQ, ddQ, np.diff(ddQ, axis=0) / layout.h)


def bounds(layout: Layout, arm, q0, q_goal, duration: float, v_max, a_max, j_max):
    """Variable bounds (lb, ub) of the normalized problem.

    q_0 = q0 and q'_0 = q''_0 = q'_{K−1} = q''_{K−1} = 0 (rest at both ends) as equal
    bounds; q_{K−1} = q_goal when given; joint limits on every other knot; |q'| ≤ v_max T,
    |q''| ≤ a_max T², |u| ≤ j_max T³ where given (per joint, (n,) arrays or None).
    """
    n, K, T = layout.n, layout.knots, float(duration)
    lb, ub = np.empty((4, K, n)), np.empty((4, K, n))
    lb[0], ub[0] = arm.lower, arm.upper
    for i, (limit, power) in enumerate(((v_max, 1), (a_max, 2), (j_max, 3)), start=1):
        bound = np.inf if limit is None else limit * T**power
        lb[i], ub[i] = -bound, bound
    lb[0, 0] = ub[0, 0] = q0
    if q_goal is not None:
        lb[0, -1] = ub[0, -1] = q_goal
    lb[1:3, [0, -1]] = ub[1:3, [0, -1]] = 0.0
    lo = np.concatenate([lb[0].ravel(), lb[1].ravel(), lb[2].ravel(), lb[3, :-1].ravel()])
    hi = np.concatenate([ub[0].ravel(), ub[1].ravel(), ub[2].ravel(), ub[3, :-1].ravel()])
    return lo, hi
