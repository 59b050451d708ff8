"""Piecewise polynomials of time: the exact motion of a trajectory between its samples.

A :class:`PiecewisePolynomial` of n joints has S pieces on breaks b_0 ≤ b_1 < … < b_S [s].
On piece k, t ∈ [b_k, b_{k+1}], each joint is a polynomial of degree ≤ d in σ = t − o_k about
the piece's *origin* o_k ∈ [b_k, b_{k+1}] (usually b_k; an optimizer's last piece is expanded
about the end, so that the motion ends exactly at its last knot), kept as its Taylor
coefficients, the derivatives at the origin:

    p(t) = Σ_{i=0}^{d} a_{i,k} σ^i / i!,   a_{i,k} = p^{(i)}(o_k) ∈ ℝⁿ.

The ν-th derivative is the same expansion of a_{ν:}, so derivatives are exact (no
arithmetic on the coefficients) and the optimizer's knot states (q, q̇, q̈, q⃛) *are* the
coefficients of its cubic. Between breaks the extrema of p^{(ν)} are at the piece's ends or
at real roots of p^{(ν+1)}: the per-piece ranges (:meth:`~PiecewisePolynomial.ranges`) and
the total variation ∫_a^b |ṗ_j| dt (:meth:`~PiecewisePolynomial.total_variation`) are taken
from those points, exactly to the rounding of an evaluation, without sampling. Roots come in
closed form up to degree 2 (cancellation-free) and as companion-matrix eigenvalues beyond;
the real part of every root in a piece is used, so that a root computed as a slightly complex
pair is never lost (an extra point is harmless: a value it gives is attained, and refining a
partition of a monotone stretch leaves its variation unchanged).

At a break shared by two pieces the later one is evaluated (the earlier one only at the last
break). Times are not clipped: :meth:`PiecewisePolynomial.__call__` refuses times outside
[b_0, b_S].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from planner._checks import (
    MAX_DERIVATIVE,
    MAX_ELEMENTS,
    MAX_JOINTS,
    MAX_MAGNITUDE,
    MAX_SAMPLES,
    as_matrix,
    check_count,
    check_instance,
    check_number,
    check_positive,
)
from planner.errors import InvalidInput

__all__ = ["MAX_DEGREE", "KnotStates", "PiecewisePolynomial"]

#: The highest degree of a piece (a quintic ROS point is 5, a retimed cubic path 6).
MAX_DEGREE = 15


class PiecewisePolynomial:
    """Piecewise polynomial p: [b_0, b_S] → ℝⁿ in Taylor form about each piece's origin.

    p(t) = Σ_{i=0}^{d} a_{i,k} (t − o_k)^i / i! on piece k, t ∈ [b_k, b_{k+1}] (module
    docstring).

    Parameters
    ----------
    breaks : array (S + 1,)
        b_0 < b_1 < … < b_S [s], finite, within ±``MAX_MAGNITUDE``, 1 ≤ S ≤ ``MAX_SAMPLES``;
        one piece may have zero length when it is the only one (a motion at rest at one time).
    taylor : array (d + 1, S, n)
        a_{i,k} = p^{(i)}(o_k) [unit/sᶦ], finite, within ±``MAX_DERIVATIVE``; 0 ≤ d ≤
        ``MAX_DEGREE``, 1 ≤ n ≤ ``MAX_JOINTS``.
    origins : array (S,), optional
        o_k ∈ [b_k, b_{k+1}]; default b_k (the left end of every piece).

    Raises
    ------
    InvalidInput
        Wrong shapes, non-finite or out-of-range entries, breaks that do not increase, an
        origin outside its piece.
    """

    def __init__(self, breaks, taylor, *, origins=None):
        b = as_matrix(breaks, (-1,), "breaks [s]", bound=MAX_MAGNITUDE, cap=MAX_SAMPLES + 1)
        S = b.shape[0] - 1
        if S < 1:
            raise InvalidInput(f"breaks [s]: expected at least two breaks (one piece), got {b.shape[0]}")
        steps = np.diff(b)
        if not (np.all(steps > 0) or (S == 1 and steps[0] == 0)):
            k = int(np.flatnonzero(~(steps > 0))[0])
            raise InvalidInput(
                f"breaks [s]: expected increasing breaks, got b[{k + 1}] = {b[k + 1]:.9g} "
                f"after b[{k}] = {b[k]:.9g}"
            )
        if isinstance(taylor, np.ndarray) and taylor.size > MAX_ELEMENTS:
            raise InvalidInput(f"taylor: expected at most {MAX_ELEMENTS} numbers, got {taylor.size}")
        a = as_matrix(taylor, (-1, S, -1), "taylor (d + 1, S, n)", bound=MAX_DERIVATIVE)
        check_count(a.shape[0] - 1, "taylor: the degree d (its first axis minus one)", min=0, cap=MAX_DEGREE)
        check_count(a.shape[2], "taylor: the joints n (its last axis)", min=1, cap=MAX_JOINTS)
        if origins is None:
            o = b[:-1].copy()
        else:
            o = as_matrix(origins, (S,), "origins [s]", bound=MAX_MAGNITUDE)
            outside = (o < b[:-1]) | (o > b[1:])
            if np.any(outside):
                k = int(np.flatnonzero(outside)[0])
                raise InvalidInput(
                    f"origins [s]: expected o[k] within its piece [b[k], b[k+1]], "
                    f"got o[{k}] = {o[k]:.9g} outside [{b[k]:.9g}, {b[k + 1]:.9g}]"
                )
        for arr in (b, a, o):
            arr.setflags(write=False)
        self.breaks, self.taylor, self.origins = b, a, o

    # -- shape -----------------------------------------------------------------------
    @property
    def degree(self) -> int:
        """Degree d of the pieces (the coefficients' first axis minus one)."""
        return self.taylor.shape[0] - 1

    @property
    def pieces(self) -> int:
        """Number of pieces S."""
        return self.taylor.shape[1]

    @property
    def n(self) -> int:
        """Number of joints n."""
        return self.taylor.shape[2]

    @property
    def start(self) -> float:
        """First break b_0 [s]."""
        return float(self.breaks[0])

    @property
    def end(self) -> float:
        """Last break b_S [s]."""
        return float(self.breaks[-1])

    def __repr__(self) -> str:
        """Show S, d, n and the domain [s]."""
        return (
            f"PiecewisePolynomial(pieces={self.pieces}, degree={self.degree}, n={self.n}, "
            f"t=[{self.start:.6g}, {self.end:.6g}])"
        )

    # -- evaluation --------------------------------------------------------------------
    def __call__(self, t, nu: int = 0) -> np.ndarray:
        """Return the ν-th derivative p^{(ν)}(t).

        p^{(ν)}(t) = Σ_{i ≥ 0} a_{ν+i,k} σ^i / i! (Horner), σ = t − o_k on the piece k that
        holds t (the later piece at a shared break); 0 for ν > d.

        Parameters
        ----------
        t : float or array (M,)
            Times [s] within [b_0, b_S] (M ≤ ``MAX_SAMPLES``).
        nu : int
            Derivative order ν ≥ 0 (0: the value).

        Returns
        -------
        ndarray (n,) for a number t, else (M, n) [unit/s^ν].

        Raises
        ------
        InvalidInput
            t not a finite number or 1-D array, or outside [b_0, b_S]; ν not an integer ≥ 0.
        """
        nu = check_count(nu, "nu (derivative order)", min=0, cap=MAX_DEGREE + 1)
        times, scalar = self._checked(t)
        k = self.piece_of(times)
        out = _horner(self.taylor[nu:, k], (times - self.origins[k])[:, None], self.n)
        return out[0] if scalar else out

    def piece_of(self, t) -> np.ndarray:
        """Return the index k (M,) of the piece evaluated at each time t (M,) [s].

        k = max{k : b_k ≤ t}, clipped to 0 … S − 1 (t is not checked).
        """
        k = np.searchsorted(self.breaks, np.asarray(t, dtype=float), side="right") - 1
        return np.minimum(np.maximum(k, 0), self.pieces - 1)

    def derivative(self, nu: int = 1) -> PiecewisePolynomial:
        """Return p^{(ν)} as a PiecewisePolynomial of degree max(d − ν, 0).

        Its Taylor coefficients are a_{ν:}, the same breaks and origins (zero for ν > d).
        """
        nu = check_count(nu, "nu (derivative order)", min=0, cap=MAX_DEGREE + 1)
        taylor = self.taylor[nu:] if nu <= self.degree else np.zeros((1, self.pieces, self.n))
        return PiecewisePolynomial(self.breaks, taylor, origins=self.origins)

    def shifted(self, dt: float) -> PiecewisePolynomial:
        """Return q(t − dt): the same motion dt [s] later (breaks and origins + dt)."""
        dt = check_number(dt, "dt [s]", min=-MAX_MAGNITUDE, max=MAX_MAGNITUDE)
        return PiecewisePolynomial(self.breaks + dt, self.taylor, origins=self.origins + dt)

    # -- exact ranges and variation ----------------------------------------------------
    def ranges(self, nu: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Exact minimum and maximum of p^{(ν)} over each piece, from the roots of p^{(ν+1)}.

        min / max over t ∈ [b_k, b_{k+1}] of p_j^{(ν)}(t) are taken at the ends and at the
        real roots of p_j^{(ν+1)} inside the piece (module docstring), to the rounding of
        one evaluation.

        Returns
        -------
        (low, high) : ndarrays (S, n) [unit/s^ν]
        """
        nu = check_count(nu, "nu (derivative order)", min=0, cap=MAX_DEGREE + 1)
        if nu > self.degree:
            zero = np.zeros((self.pieces, self.n))
            return zero, zero.copy()
        _, values = _partition(self.taylor[nu:], self._lo, self._hi)
        return values.min(axis=0), values.max(axis=0)

    def variation(self, t) -> np.ndarray:
        """Return V(t), the total variation of each joint over [b_0, t].

        V(t) = ∫_{b_0}^{t} |ṗ_j(τ)| dτ + Σ_{b_0 < b_k ≤ t} |p_k(b_k) − p_{k−1}(b_k)|: the
        supremum over partitions of Σ |Δp_j|, so a jump at a break (a continuous motion has
        none; an optimizer's cubic has its dynamics residual, ≲ 10⁻¹² rad) counts too.
        Exact: p is monotone between consecutive points of each piece's partition (its ends
        and the roots of ṗ), so V is the sum of the absolute differences of p over the
        partition points up to t, plus |p(t) − p(the last of them)|; V is nondecreasing and
        V(b) − V(a) is the variation over [a, b] (the jump at a break a excluded, at b
        included).

        Parameters
        ----------
        t : float or array (M,)
            Times [s] within [b_0, b_S].

        Returns
        -------
        ndarray (n,) for a number t, else (M, n) [unit].
        """
        times, scalar = self._checked(t)
        out = self._variation(times)
        return out[0] if scalar else out

    def _variation(self, times: np.ndarray) -> np.ndarray:
        """V at checked times (M,): (M, n) (:meth:`variation`)."""
        k = self.piece_of(times)
        s = (times - self.origins[k])[:, None]  # (M, 1)
        points, values, cumulative, before = self._variation_table
        below = np.sum(points[:, k] <= s[None], axis=0) - 1  # (M, n): the last partition point ≤ σ
        below = np.minimum(np.maximum(below, 0), points.shape[0] - 1)
        j = np.arange(self.n)[None, :]
        last = values[below, k[:, None], j]
        here = _horner(self.taylor[:, k], s, self.n)
        return before[k] + cumulative[below, k[:, None], j] + np.abs(here - last)

    def total_variation(self, a, b) -> np.ndarray:
        """Return TV_j(a, b) = ∫_a^b |ṗ_j(t)| dt ≥ 0 (jumps included), exactly: V(b) − V(a).

        See :meth:`variation`.

        Parameters
        ----------
        a, b : float or arrays (M,)
            Interval ends [s] within [b_0, b_S], a ≤ b.

        Returns
        -------
        ndarray (n,) for numbers, else (M, n) [unit]: the distance each joint travels,
        back and forth counted, between a and b.

        Raises
        ------
        InvalidInput
            A time outside [b_0, b_S], shapes that differ, or a > b.
        """
        (ta, scalar_a), (tb, scalar_b) = self._checked(a), self._checked(b)
        if ta.shape != tb.shape:
            raise InvalidInput(f"a, b [s]: expected times of the same shape, got {ta.shape} and {tb.shape}")
        if np.any(ta > tb):
            i = int(np.flatnonzero(ta > tb)[0])
            raise InvalidInput(f"a, b [s]: expected a ≤ b, got a = {ta[i]:.9g} > b = {tb[i]:.9g}")
        tv = np.maximum(self._variation(tb) - self._variation(ta), 0.0)
        return tv[0] if scalar_a and scalar_b else tv

    def _checked(self, t) -> tuple[np.ndarray, bool]:
        """Return (t as checked times (M,), whether t was a number), else InvalidInput."""
        if isinstance(t, float) and self.breaks[0] <= t <= self.breaks[-1]:  # the common case, fast
            return np.array([t]), True
        name = f"t [s] (within [{self.start:.9g}, {self.end:.9g}])"
        if np.ndim(t) == 0:
            return np.array([check_number(t, name, min=self.start, max=self.end)]), True
        times = as_matrix(t, (-1,), "t [s]", cap=MAX_SAMPLES)
        bad = times[(times < self.start) | (times > self.end)]
        if bad.size:
            raise InvalidInput(f"{name}: got {bad[0]:.9g}")
        return times, False

    @property
    def _lo(self) -> np.ndarray:
        """σ at each piece's left end, b_k − o_k (S,)."""
        return self.breaks[:-1] - self.origins

    @property
    def _hi(self) -> np.ndarray:
        """σ at each piece's right end, b_{k+1} − o_k (S,)."""
        return self.breaks[1:] - self.origins

    @cached_property
    def _variation_table(self):
        """(points, values, cumulative, before) of :meth:`variation`.

        points (P, S, n): each piece's sorted partition in σ; values: p there; cumulative:
        the variation from the piece's start to each point; before (S, n): V(b_k), the
        jumps at the breaks included.
        """
        points, values = _partition(self.taylor, self._lo, self._hi)
        steps = np.abs(np.diff(values, axis=0))
        cumulative = np.concatenate([np.zeros((1, self.pieces, self.n)), np.cumsum(steps, axis=0)])
        jumps = np.abs(values[0, 1:] - values[-1, :-1])  # (S − 1, n): p_k(b_k) − p_{k−1}(b_k)
        before = np.concatenate([np.zeros((1, self.n)), np.cumsum(cumulative[-1, :-1] + jumps, axis=0)])
        return points, values, cumulative, before

    # -- construction --------------------------------------------------------------------
    @classmethod
    def concatenate(cls, parts) -> PiecewisePolynomial:
        """Join polynomials end to start: the pieces of each part in turn.

        Each part must begin exactly where the one before ends (b_S of one = b_0 of the
        next) and have the same n; degrees are raised to the largest by zero coefficients.
        Continuity at the joins is not required (the later part is evaluated there). A part
        of one zero-length piece is dropped when there are others.

        Raises
        ------
        InvalidInput
            Not a non-empty list of PiecewisePolynomial, n that differ, a gap or overlap
            between parts.
        """
        parts = list(parts) if isinstance(parts, (list, tuple)) else None
        if not parts:
            raise InvalidInput("parts: expected a non-empty list of PiecewisePolynomial")
        for i, p in enumerate(parts):
            check_instance(p, f"parts[{i}]", cls, "a PiecewisePolynomial")
        if any(p.n != parts[0].n for p in parts):
            raise InvalidInput(f"parts: expected the same number of joints, got {[p.n for p in parts]}")
        kept = [p for p in parts if p.end > p.start] or parts[:1]
        for i, (p, q) in enumerate(zip(kept[:-1], kept[1:], strict=True)):
            if p.end != q.start:
                raise InvalidInput(
                    f"parts: part {i + 1} starts at {q.start:.17g} s, not where the one before "
                    f"ends, {p.end:.17g} s"
                )
        d = max(p.degree for p in kept)
        taylor = np.concatenate(
            [np.concatenate([p.taylor, np.zeros((d - p.degree, p.pieces, p.n))]) for p in kept], axis=1
        )
        breaks = np.concatenate([kept[0].breaks[:1], *(p.breaks[1:] for p in kept)])
        return cls(breaks, taylor, origins=np.concatenate([p.origins for p in kept]))

    @classmethod
    def from_ppoly(cls, ppoly) -> PiecewisePolynomial:
        """Return the PiecewisePolynomial of a scipy ``PPoly`` (e.g. a ``CubicSpline``).

        scipy keeps c[m, k] of (t − x_k)^{d−m} on [x_k, x_{k+1}]; here a_{i,k} = i! c[d − i, k]
        about o_k = x_k. Its x must increase; c of shape (d + 1, S) (n = 1) or (d + 1, S, n).
        """
        x, c = getattr(ppoly, "x", None), getattr(ppoly, "c", None)
        if x is None or c is None:
            raise InvalidInput(f"ppoly: expected a scipy.interpolate.PPoly, got a {type(ppoly).__name__}")
        c = np.asarray(c, dtype=float)
        if c.ndim == 2:
            c = c[:, :, None]
        if c.ndim != 3:
            raise InvalidInput(
                f"ppoly: expected coefficients (d + 1, S) or (d + 1, S, n), got shape {c.shape}"
            )
        factorial = np.array([math.factorial(i) for i in range(c.shape[0])], dtype=float)
        return cls(np.asarray(x, dtype=float), c[::-1] * factorial[:, None, None])

    @classmethod
    def from_knot_states(cls, q, qd, qdd, jerk, duration) -> PiecewisePolynomial:
        """Return the C² piecewise cubic of an optimizer's knot states.

        K uniform knots t_k = k T / (K − 1): on interval k the cubic q_k + q̇_k τ + q̈_k τ²/2
        + u_k τ³/6 (τ = t − t_k), the last interval expanded about the end state instead
        (q_{K−1}, q̇_{K−1}, q̈_{K−1}, u_{K−2}; τ = t − T ≤ 0), so the motion ends exactly at
        q_{K−1} (:mod:`planner.trajopt.transcription`).

        Parameters
        ----------
        q, qd, qdd : array (K, n)
            Knot states [rad, rad/s, rad/s²], K ≥ 2.
        jerk : array (K − 1, n)
            Constant jerk of each interval [rad/s³].
        duration : float
            T > 0 [s].
        """
        q = as_matrix(q, (-1, -1), "q (K, n)", bound=MAX_DERIVATIVE, cap=MAX_SAMPLES)
        K, n = q.shape
        if K < 2:
            raise InvalidInput(f"q (K, n): expected at least two knots, got {K}")
        qd = as_matrix(qd, (K, n), "qd (K, n)", bound=MAX_DERIVATIVE)
        qdd = as_matrix(qdd, (K, n), "qdd (K, n)", bound=MAX_DERIVATIVE)
        jerk = as_matrix(jerk, (K - 1, n), "jerk (K − 1, n)", bound=MAX_DERIVATIVE)
        T = check_positive(duration, "duration [s]", max=MAX_MAGNITUDE)
        base = np.r_[np.arange(K - 2), K - 1]  # the knot each interval is expanded about
        taylor = np.stack([q[base], qd[base], qdd[base], jerk])
        breaks = np.linspace(0.0, T, K)
        return cls(breaks, taylor, origins=breaks[base])


@dataclass
class KnotStates:
    """The knot states of a uniform C² piecewise cubic (an optimizer's exact motion).

    ``q, qd, qdd`` (K, n) are the states at the K knots t_k = k T / (K − 1) [rad, rad/s,
    rad/s²], ``jerk`` (K − 1, n) the constant jerk of each interval [rad/s³], ``duration``
    T [s]; the cubic is :meth:`PiecewisePolynomial.from_knot_states`. What a trajectory
    file keeps of an optimizer's result; :class:`planner.trajopt.transcription.Solution`
    adds the solver's views (normalized variables, exact limit checks).
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    jerk: np.ndarray
    duration: float

    @property
    def times(self) -> np.ndarray:
        """Knot times t_k = k T / (K − 1) [s], shape (K,)."""
        return np.linspace(0.0, self.duration, self.q.shape[0])

    def polynomial(self) -> PiecewisePolynomial:
        """Return the exact piecewise cubic on [0, T] (:meth:`PiecewisePolynomial.from_knot_states`)."""
        return PiecewisePolynomial.from_knot_states(self.q, self.qd, self.qdd, self.jerk, self.duration)

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate the exact piecewise cubic at times t (M,) [s]: q, q̇, q̈, q⃛, each (M, n).

        t is clipped to [0, T]. On interval k with τ = t − t_k: q = q_k + q̇_k τ + q̈_k τ²/2
        + u_k τ³/6; the last interval from its end state (τ = t − T ≤ 0), so the motion ends
        exactly at q_{K−1}, at rest: the solvers meet the dynamics rows to a residual
        (≲ 1e-12 rad), which this puts at knot K − 2 rather than at the end, where q_goal
        may lie on a limit.
        """
        p = self.polynomial()
        t = np.clip(np.asarray(t, dtype=float).ravel(), p.start, p.end)
        q, qd, qdd, u = (p(t, nu) for nu in range(4))
        return q, qd, qdd, u


def _horner(a: np.ndarray, s: np.ndarray, n: int) -> np.ndarray:
    """Σ_i a_i s^i / i! (Horner) of Taylor coefficients a (m + 1, ...) at s (broadcast with a[0])."""
    if a.shape[0] == 0:
        return np.zeros(np.broadcast_shapes(s.shape, (1, n)))
    r = a[-1] + 0.0 * s
    for i in range(a.shape[0] - 2, -1, -1):
        r = a[i] + r * s / (i + 1)
    return r


def _roots(c: np.ndarray) -> np.ndarray:
    """Real parts of the roots of Σ_j c_j x^j, c (D + 1, R) increasing powers: (D, R), NaN for none.

    Degree 1 and 2 in closed form (the quadratic's roots r / A and C / r with r = −(B +
    sign(B) √max(B² − 4AC, 0)) / 2, which for B² < 4AC gives the real part −B / 2A); higher
    degrees by the eigenvalues of the companion matrix. A vanishing leading coefficient
    drops the degree (its root slots NaN).
    """
    D, R = c.shape[0] - 1, c.shape[1]
    out = np.full((max(D, 0), R), np.nan)
    if D <= 0:
        return out
    lead = c[-1] != 0
    if not np.all(lead):
        out[: D - 1, ~lead] = _roots(c[:-1, ~lead])
    if not np.any(lead):
        return out
    cl = c[:, lead]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if D == 1:
            out[:, lead] = -cl[0] / cl[1]
        elif D == 2:
            A, B, C = cl[2], cl[1], cl[0]
            r = -0.5 * (B + np.copysign(np.sqrt(np.maximum(B * B - 4.0 * A * C, 0.0)), B))
            out[0, lead] = r / A
            out[1, lead] = np.where(r != 0, C / r, np.nan)
        else:
            companion = np.zeros((cl.shape[1], D, D))
            companion[:, 0, :] = -(cl[-2::-1] / cl[-1]).T
            companion[:, np.arange(1, D), np.arange(D - 1)] = 1.0
            finite = np.all(np.isfinite(companion), axis=(1, 2))
            roots = np.full((cl.shape[1], D), np.nan)
            if np.any(finite):
                roots[finite] = np.linalg.eigvals(companion[finite]).real
            out[:, lead] = roots.T
    return out


def _partition(a: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted points (P, S, n) in σ of each piece where g = Σ a_i σ^i / i! may have an extremum.

    The ends lo, hi (S,) and the real parts of the roots of g' inside (NaN roots and those
    outside replaced by lo), and g's values (P, S, n) there.
    """
    m, S, n = a.shape[0] - 1, a.shape[1], a.shape[2]
    lo_, hi_ = np.broadcast_to(lo[:, None], (S, n)), np.broadcast_to(hi[:, None], (S, n))
    if m >= 1:
        factorial = np.array([math.factorial(j) for j in range(m)], dtype=float)
        monomial = (a[1:] / factorial[:, None, None]).reshape(m, S * n)  # g' = Σ_j a_{j+1} σ^j / j!
        roots = _roots(monomial).reshape(m - 1, S, n)
        inside = np.isfinite(roots) & (roots > lo_) & (roots < hi_)
        roots = np.where(inside, roots, lo_)
        points = np.sort(np.concatenate([lo_[None], roots, hi_[None]]), axis=0)
    else:
        points = np.stack([lo_, hi_])
    values = _horner(a[:, None], points, n)
    return points, values
