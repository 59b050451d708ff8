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
parameters. Every bound holds at every time, not only at the knots:

* jerk is constant and acceleration linear on each interval, so their bounds at the knots
  hold everywhere;
* velocity is a quadratic on each interval, q'(τ) = q'_k + q''_k τ + u_k τ²/2 (τ ∈ [0, h_s]),
  with Bézier control points q'_k, M_k = q'_k + h_s q''_k / 2 (= 3 (q_{k+1} − q_k) / h_s −
  q'_k − q'_{k+1} by the dynamics) and q'_{k+1}: bounding M_k by ±v_max T too (linear rows,
  :func:`velocity_midpoints`) keeps the whole quadratic within the bound (convex hull);
* position is a cubic with Bézier points q_k, P1, P2, q_{k+1} (:func:`bezier_bounds`): the QP
  bounds them always, IPOPT when its knot-only optimum comes near a limit between the knots.

The position bounds the solvers see are the limits moved inward by :data:`LIMIT_MARGIN`, the
rate bounds scaled by 1 − :data:`RATE_MARGIN` (the solvers' equality residuals and rounding stay
below both), and every returned motion is checked against the limits and bounds themselves,
exactly: the range of each interval's cubic (:func:`cubic_range`) and of its velocity quadratic
(:func:`quadratic_range`), the accelerations at both ends of every interval and the jerks
(:meth:`Solution.limit_excess`, :meth:`Solution.rate_ratios`).

Variables are stacked knot-major: x = [vec(Q), vec(Q'), vec(Q''), vec(U)] with
Q (n, K) column k = q_k (CasADi column-major ``veccat``), U (n, K − 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.polynomial import KnotStates

__all__ = [
    "LIMIT_MARGIN",
    "RATE_MARGIN",
    "Layout",
    "Solution",
    "cubic_range",
    "quadratic_range",
    "quintic_guess",
    "resample_guess",
    "velocity_midpoints",
]

#: [rad] The joint limits the solvers see are moved inward by this much (knots and Bézier
#: points): a bound that IPOPT or the QP meets to its tolerance, the dynamics rows' residual and
#: the rounding of the physical conversion then leave the returned cubic inside the limits
#: themselves, which the exact check confirms.
LIMIT_MARGIN = 1e-9

#: The velocity, acceleration and jerk bounds the solvers see are scaled by 1 − RATE_MARGIN
#: (relative: the bounds range over seven decades), for the same reason.
RATE_MARGIN = 1e-9


def cubic_range(q, v, a, u, h):
    """Exact minimum and maximum of c(τ) = q + v τ + a τ²/2 + u τ³/6 over τ ∈ [0, h].

    The extrema of a cubic on a closed interval are at its ends or at the real roots of
    c'(τ) = v + a τ + u τ²/2 inside it; the roots are taken in the cancellation-free form
    τ₁ = r / (u/2), τ₂ = v / r with r = −(a + sign(a) √(a² − 2 u v)) / 2 (τ = −v / a when u = 0),
    and c is evaluated there. No sampling: the result is the true range to the rounding of
    one evaluation of c.

    Parameters
    ----------
    q, v, a, u : array (...)
        Value, first, second and third derivative at τ = 0 (broadcast together), e.g. (N, n)
        knot states and jerks of N intervals of n joints.
    h : float or array (...)
        Interval length (broadcast with them), in the unit of τ.

    Returns
    -------
    (low, high) : arrays of the broadcast shape
    """
    q, v, a, u = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (q, v, a, u)))
    h = np.asarray(h, dtype=float)

    def c(tau):
        return q + tau * (v + tau * (a / 2 + tau * u / 6))

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        disc = a * a - 2.0 * u * v
        r = -0.5 * (a + np.copysign(np.sqrt(np.maximum(disc, 0.0)), a))
        # both roots (the linear one twice when u = 0; NaN or ±inf when there is none)
        tau = np.stack([np.where(u != 0, r / (0.5 * u), -v / a), v / r])
        inside = (disc >= 0) & (tau > 0) & (tau < h)
        values = np.where(inside, c(np.where(inside, tau, 0.0)), q)
    end = c(h)
    low = np.minimum(np.minimum(q, end), values.min(axis=0))
    high = np.maximum(np.maximum(q, end), values.max(axis=0))
    return low, high


def quadratic_range(v, a, u, h):
    """Exact minimum and maximum of w(τ) = v + a τ + u τ²/2 over τ ∈ [0, h].

    E.g. the velocity
    of an interval's cubic, :func:`cubic_range`.

    The extrema of a quadratic on a closed interval are at its ends or at its vertex
    τ* = −a / u, where w = v − a² / (2u), when 0 < τ* < h. No sampling.

    Parameters
    ----------
    v, a, u : array (...)
        Value, first and second derivative at τ = 0 (broadcast together).
    h : float or array (...)
        Interval length (broadcast with them), in the unit of τ.

    Returns
    -------
    (low, high) : arrays of the broadcast shape
    """
    v, a, u = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v, a, u)))
    h = np.asarray(h, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        vertex = -a / u
        inside = (u != 0) & (vertex > 0) & (vertex < h)
        extremum = np.where(inside, v - a * a / (2.0 * np.where(inside, u, 1.0)), v)
    end = v + h * (a + h * u / 2)
    low = np.minimum(np.minimum(v, end), extremum)
    high = np.maximum(np.maximum(v, end), extremum)
    return low, high


@dataclass(frozen=True)
class Layout:
    """Index bookkeeping of the stacked variable vector for n joints and K knots."""

    n: int
    knots: int

    @property
    def intervals(self) -> int:
        """Number of intervals K − 1."""
        return self.knots - 1

    @property
    def h(self) -> float:
        """Normalized interval h_s = 1 / (K − 1)."""
        return 1.0 / self.intervals

    @property
    def size(self) -> int:
        """Number of variables 3 n K + n (K − 1)."""
        return 3 * self.n * self.knots + self.n * self.intervals

    def block(self, name: str) -> slice:
        """Slice of block ``"q"``, ``"dq"``, ``"ddq"`` (n K each) or ``"u"`` (n (K − 1))."""
        nk = self.n * self.knots
        start = {"q": 0, "dq": nk, "ddq": 2 * nk, "u": 3 * nk}[name]
        return slice(start, start + (self.n * self.intervals if name == "u" else nk))

    def split(self, x: np.ndarray):
        """Split x → (Q, Q', Q'', U) as (K, n), (K, n), (K, n), (K − 1, n) arrays."""
        x = np.asarray(x, dtype=float).ravel()
        return tuple(x[self.block(b)].reshape(-1, self.n) for b in ("q", "dq", "ddq", "u"))

    def stack(self, Q, dQ, ddQ, U) -> np.ndarray:
        """Inverse of :meth:`split`."""
        return np.concatenate([np.asarray(a, dtype=float).ravel() for a in (Q, dQ, ddQ, U)])


class Solution(KnotStates):
    """A solved transcription in physical units, evaluated exactly between knots.

    ``q, qd, qdd`` (K, n) are the knot states [rad, rad/s, rad/s²], ``jerk`` (K − 1, n)
    the constant jerk of each interval [rad/s³], ``duration`` T [s]: a
    :class:`~planner.polynomial.KnotStates` (its :meth:`~planner.polynomial.KnotStates.sample`
    and :meth:`~planner.polynomial.KnotStates.polynomial` evaluate the cubic) with the
    solver's views below.
    """

    @classmethod
    def from_normalized(cls, layout: Layout, x: np.ndarray, duration: float) -> Solution:
        """Build the physical Solution of normalized variables x over ``duration`` T [s].

        q = Q, q̇ = Q' / T, q̈ = Q'' / T², jerk U / T³ (s = t / T).
        """
        Q, dQ, ddQ, U = layout.split(x)
        T = float(duration)
        return cls(Q.copy(), dQ / T, ddQ / T**2, U / T**3, T)

    def _pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return (q, v, a, u), each (K − 1, n): every interval's cubic q + v σ + a σ²/2 + u σ³/6.

        σ ∈ [0, h], as :meth:`sample` evaluates it: intervals 0 … K − 3 from their first knot
        (σ = τ), the last one from the end state (σ = −τ, so v and u change sign).
        """
        q = np.vstack([self.q[:-2], self.q[-1:]])
        v = np.vstack([self.qd[:-2], -self.qd[-1:]])
        a = np.vstack([self.qdd[:-2], self.qdd[-1:]])
        u = np.vstack([self.jerk[:-1], -self.jerk[-1:]])
        return q, v, a, u

    def limit_excess(self, lower, upper) -> float:
        """Return the largest excess [rad] of the piecewise cubic of :meth:`sample` over the limits.

        Over [lower, upper] (n,) at any time (≤ 0: within them), from the exact range of every interval's
        cubic (:func:`cubic_range`; the last one about its end state, τ ∈ [−h, 0]).
        """
        h = self.duration / self.jerk.shape[0]
        low, high = cubic_range(*self._pieces(), h)
        return float(max(np.max(high - upper), np.max(lower - low)))

    def rate_ratios(self, v_max=None, a_max=None, j_max=None) -> dict:
        """Return the largest rate ratios of the piecewise cubic of :meth:`sample`.

        max_t |q̇_j(t)| / v_max,j, |q̈_j(t)| / a_max,j and |q⃛_j(t)| / j_max,j
        over all joints and times of the piecewise cubic of :meth:`sample` (≤ 1: within the
        bounds), exactly: per interval the velocity quadratic's range (ends and vertex,
        :func:`quadratic_range`), the linear acceleration at both ends, the constant jerk.

        Parameters
        ----------
        v_max, a_max, j_max : array (n,) or None
            Bounds [rad/s, rad/s², rad/s³]; None: not checked.

        Returns
        -------
        dict
            ``velocity``, ``acceleration``, ``jerk``: the ratio, None for a bound not given.
        """
        h = self.duration / self.jerk.shape[0]
        _, v, a, u = self._pieces()
        low, high = quadratic_range(v, a, u, h)
        peaks = {
            "velocity": np.maximum(np.abs(low), np.abs(high)),
            "acceleration": np.maximum(np.abs(a), np.abs(a + u * h)),
            "jerk": np.abs(u),
        }
        limits = {"velocity": v_max, "acceleration": a_max, "jerk": j_max}
        return {
            key: None if limits[key] is None else float(np.max(peaks[key] / limits[key])) for key in peaks
        }

    @property
    def joint_cost(self) -> float:
        """∫ ‖q⃛‖² dt = h Σ ‖u_k‖² [rad²/s⁵] (exact for piecewise-constant jerk)."""
        h = self.duration / self.jerk.shape[0]
        return float(h * np.sum(self.jerk**2))


def quintic_guess(layout: Layout, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Return the normalized variables of the joint quintic q0 + (q1 − q0)(10s³ − 15s⁴ + 6s⁵).

    Flash & Hogan's rest-to-rest minimum jerk: states at the knots, u_k the mean jerk of each
    interval (the difference of the knot accelerations over h_s).
    """
    s = np.linspace(0.0, 1.0, layout.knots)[:, None]
    dq = (np.asarray(q1) - np.asarray(q0))[None, :]
    Q = q0[None, :] + dq * (10 * s**3 - 15 * s**4 + 6 * s**5)
    dQ = dq * (30 * s**2 - 60 * s**3 + 30 * s**4)
    ddQ = dq * (60 * s - 180 * s**2 + 120 * s**3)
    return layout.stack(Q, dQ, ddQ, np.diff(ddQ, axis=0) / layout.h)


def resample_guess(layout: Layout, traj) -> np.ndarray:
    """Return the normalized variables from a seed :class:`~planner.Trajectory`.

    Its time axis scaled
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
    bounds; q_{K−1} = q_goal when given; the joint limits moved inward by
    :data:`LIMIT_MARGIN` on every other knot; |q'| ≤ v_max T, |q''| ≤ a_max T², |u| ≤ j_max T³
    where given (per joint, (n,) arrays or None; each scaled by 1 − :data:`RATE_MARGIN`).
    """
    n, K, T = layout.n, layout.knots, float(duration)
    lb, ub = np.empty((4, K, n)), np.empty((4, K, n))
    lb[0], ub[0] = arm.lower + LIMIT_MARGIN, arm.upper - LIMIT_MARGIN
    for i, (limit, power) in enumerate(((v_max, 1), (a_max, 2), (j_max, 3)), start=1):
        bound = np.inf if limit is None else limit * (1.0 - RATE_MARGIN) * T**power
        lb[i], ub[i] = -bound, bound
    lb[0, 0] = ub[0, 0] = q0
    if q_goal is not None:
        lb[0, -1] = ub[0, -1] = q_goal
    lb[1:3, [0, -1]] = ub[1:3, [0, -1]] = 0.0
    lo = np.concatenate([lb[0].ravel(), lb[1].ravel(), lb[2].ravel(), lb[3, :-1].ravel()])
    hi = np.concatenate([ub[0].ravel(), ub[1].ravel(), ub[2].ravel(), ub[3, :-1].ravel()])
    return lo, hi


def bezier_bounds(layout: Layout, arm, q0, q_goal) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (lo, hi), each (2, K − 1, n), on the inner Bézier points of every interval's cubic.

    Normalized: P1 = q_k + h_s q'_k / 3, P2 = q_k + 2 h_s q'_k / 3 + h_s² q''_k / 6.

    Within them and with both knots within the limits, the whole cubic is (convex hull of
    q_k, P1, P2, q_{k+1}). The limits moved inward by :data:`LIMIT_MARGIN`, except where a
    point is fixed by the rest conditions: the first interval's P1 = P2 = q0 (q'_0 = q''_0 = 0)
    and, for a fixed end, the last one's P2 = q_{K−1} − h_s q'_{K−1} / 3 = q_goal, whose bounds
    reach out to those configurations (which may lie on a limit).
    """
    N = layout.intervals
    lo = np.broadcast_to(arm.lower + LIMIT_MARGIN, (2, N, layout.n)).copy()
    hi = np.broadcast_to(arm.upper - LIMIT_MARGIN, (2, N, layout.n)).copy()
    lo[:, 0], hi[:, 0] = np.minimum(lo[:, 0], q0), np.maximum(hi[:, 0], q0)
    if q_goal is not None:
        lo[1, -1], hi[1, -1] = np.minimum(lo[1, -1], q_goal), np.maximum(hi[1, -1], q_goal)
    return lo, hi


def velocity_midpoints(layout: Layout, duration: float, v_max):
    """Bounds (lo, hi), each (K − 1, n), on the middle Bézier points of the velocity quadratics.

    M_k = q'_k + h_s q''_k / 2
    of every interval's velocity quadratic (normalized), ∓ v_max T (1 − :data:`RATE_MARGIN`) as
    :func:`bounds` puts on the knots; None without v_max. With q'_k and q'_{k+1} within
    them too, the velocity stays within ±v_max on the whole interval (convex hull).
    """
    if v_max is None:
        return None
    hi = np.broadcast_to(v_max * (1.0 - RATE_MARGIN) * float(duration), (layout.intervals, layout.n)).copy()
    return -hi, hi


def checked_limits(arm, q0, q_goal) -> tuple[np.ndarray, np.ndarray]:
    """Return the limits a returned motion is checked against.

    The arm's, reaching out to q0 and
    q_goal where those lie outside them by the tolerance their checks accept (10⁻⁹ rad).
    """
    ends = [q0] if q_goal is None else [q0, q_goal]
    return np.minimum.reduce([arm.lower, *ends]), np.maximum.reduce([arm.upper, *ends])
