"""The quintic a ROS 2 joint trajectory controller draws between two points, and its proven deviation.

Between consecutive points of a ``trajectory_msgs/JointTrajectory`` that carry positions,
velocities and accelerations, ros2_control's ``joint_trajectory_controller`` (``spline``
interpolation) follows, joint by joint, the quintic Hermite polynomial of the two end states:
on a segment of duration T, with σ ∈ [0, T] the time since its first point,

    H(σ) = Σ_{m=0}^{5} c_m σ^m,   H^{(i)}(0) = x_0^{(i)},  H^{(i)}(T) = x_1^{(i)},  i = 0, 1, 2,

    c_0 = q_0,  c_1 = q̇_0,  c_2 = q̈_0 / 2,
    c_3 = (20 Δ − (8 q̇_1 + 12 q̇_0) T − (3 q̈_0 − q̈_1) T²) / (2 T³),
    c_4 = (−30 Δ + (14 q̇_1 + 16 q̇_0) T + (3 q̈_0 − 2 q̈_1) T²) / (2 T⁴),
    c_5 = (12 Δ − 6 (q̇_1 + q̇_0) T + (q̈_1 − q̈_0) T²) / (2 T⁵),   Δ = q_1 − q_0.

:func:`deviation` proves how far these quintics stray from a motion p(t) given as a
:class:`~planner.polynomial.PiecewisePolynomial`: on each stretch between a segment's ends and
p's breaks, e(t) = H(t − s_k) − p(t) is one polynomial of degree max(5, d), whose exact range
comes from the real roots of ė (:meth:`PiecewisePolynomial.ranges`), so that max |e| is found
without sampling, to the rounding of the evaluations (≲ 10⁻¹⁴ rad for joint values of a few
radians). The roots (companion-matrix eigenvalues) are taken only where they can matter: the
Bernstein coefficients of e on a stretch bound it from above (e lies in their convex hull), its
ends are attained values, and a stretch whose upper bound is below a value attained elsewhere in
its segment cannot hold the max (:class:`Stretches`, :func:`maxima`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from planner.polynomial import PiecewisePolynomial

__all__ = ["normalized_taylor", "quintic_taylor", "deviation"]

#: Stretches of one PiecewisePolynomial built by :func:`deviation` (its breaks stay far below
#: the polynomial's cap, and the root finding's arrays small).
_CHUNK = 20_000
#: Candidates of a start decided fully: those just before its first misfit at a cut.
_WINDOW = 3
#: (low, high) / tol within which a candidate's attained value and upper bound are close enough to
#: call it a misfit without its exact range.
_TIGHT = (0.99, 1.005)
_FACTORIALS = np.array([math.factorial(i) for i in range(16)], dtype=float)


def normalized_taylor(duration: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Return the Taylor coefficients at s = 0 of each segment's quintic in normalized time s = σ / T.

    b_i = dⁱH/dsⁱ(0) = i! c_i Tⁱ (module docstring), so that H = Σ_i b_i sⁱ / i! on s ∈ [0, 1]:

        b = (q_0, q̇_0 T, q̈_0 T², 3 (20 Δ − (8 q̇_1 + 12 q̇_0) T − (3 q̈_0 − q̈_1) T²),
             12 (−30 Δ + (14 q̇_1 + 16 q̇_0) T + (3 q̈_0 − 2 q̈_1) T²),
             60 (12 Δ − 6 (q̇_1 + q̇_0) T + (q̈_1 − q̈_0) T²)),

    with no division by T: as well conditioned for a nanosecond segment as for a long one.

    Parameters
    ----------
    duration : array (S,)
        T > 0 of each segment [s].
    start, end : arrays (3, S, n)
        (q, q̇, q̈) at σ = 0 and at σ = T [rad, rad/s, rad/s²].

    Returns
    -------
    ndarray (6, S, n) [rad]
    """
    T = np.asarray(duration, dtype=float)[:, None]
    (q0, v0, a0), (q1, v1, a1) = start, end
    delta = q1 - q0
    b3 = 3.0 * (20.0 * delta - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T**2)
    b4 = 12.0 * (-30.0 * delta + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T**2)
    b5 = 60.0 * (12.0 * delta - 6.0 * (v1 + v0) * T + (a1 - a0) * T**2)
    return np.stack([q0, v0 * T, a0 * T**2, b3, b4, b5])


#: b_3, b_4, b_5 of :func:`normalized_taylor` from (Δ, q̇_0 T, q̇_1 T, q̈_0 T², q̈_1 T²).
_HIGH = np.array(
    [
        [60.0, -36.0, -24.0, -9.0, 3.0],
        [-360.0, 192.0, 168.0, 36.0, -24.0],
        [720.0, -360.0, -360.0, -60.0, 60.0],
    ]
)


def _normalized_from(start: np.ndarray, duration: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Return :func:`normalized_taylor` (6, C, n) of quintics from states start to end (3, C, n).

    The same coefficients as one matrix product on (Δ, q̇_0 T, q̇_1 T, q̈_0 T², q̈_1 T²), Δ =
    q_1 − q_0 taken first as there (the rounding differs only in the order of the sums).
    """
    T = duration[:, None]
    (q0, v0, a0), (q1, v1, a1) = start, end
    x = np.stack([q1 - q0, v0 * T, v1 * T, a0 * T**2, a1 * T**2])
    return np.concatenate([q0[None], x[[1, 3]], np.tensordot(_HIGH, x, axes=1)])


def quintic_taylor(duration: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Return the Taylor coefficients at σ = 0 of the quintic Hermite of each segment.

    a_i = H^{(i)}(0) = i! c_i (module docstring), so that H(σ) = Σ_i a_i σ^i / i!: the
    :func:`normalized_taylor` coefficients divided by Tⁱ.

    Parameters
    ----------
    duration : array (S,)
        T > 0 of each segment [s].
    start, end : arrays (3, S, n)
        (q, q̇, q̈) at σ = 0 and at σ = T [rad, rad/s, rad/s²].

    Returns
    -------
    ndarray (6, S, n) [rad/sⁱ]
    """
    T = np.asarray(duration, dtype=float)[None, :, None]
    return normalized_taylor(duration, start, end) / T ** np.arange(6)[:, None, None]


def taylor_at(a: np.ndarray, s: np.ndarray, degree: int) -> np.ndarray:
    """Return the derivatives 0 … degree at s (I, 1) of Σ_m a_m σ^m / m! with a (M + 1, I, n)."""
    out = np.zeros((degree + 1,) + a.shape[1:])
    for nu in range(min(degree, a.shape[0] - 1) + 1):
        r = a[-1] + 0.0 * s
        for m in range(a.shape[0] - 2, nu - 1, -1):
            r = a[m] + r * s / (m - nu + 1)
        out[nu] = r
    return out


@functools.cache
def _bernstein(degree: int) -> np.ndarray:
    """Return the matrix (D + 1, D + 1) taking Taylor coefficients at u = 0 to Bernstein ones on [0, 1].

    g(u) = Σ_i g_i uⁱ / i! = Σ_k β_k C(D, k) u^k (1 − u)^{D−k} with β_k = Σ_{i ≤ k} C(k, i) /
    C(D, i) · g_i / i! (D = degree).
    """
    D = degree
    return np.array(
        [
            [math.comb(k, i) / math.comb(D, i) / math.factorial(i) if i <= k else 0.0 for i in range(D + 1)]
            for k in range(D + 1)
        ]
    )


@dataclass(frozen=True)
class Stretches:
    """The difference e = H_c(t − a_c) − p(t) of segments c on their stretches between p's breaks.

    Stretch r of segment ``owner[r]`` runs from a cut (the segment's start or a break of p inside
    it) to the next cut or the segment's end; on it e is one polynomial of degree D =
    max(5, p's degree), kept as its Taylor coefficients at the cut in the segment's normalized
    time s = (t − a_c) / T_c (``taylor``, (D + 1, R, n)) over a normalized ``width`` w_r ≥ 0.
    The ends of a stretch give attained values of |e| (``low``: a lower bound of its max),
    its Bernstein coefficients on the stretch a proven upper bound (``high``: the polynomial is
    within their convex hull), both (R, n) [rad].
    """

    taylor: np.ndarray
    width: np.ndarray
    owner: np.ndarray
    low: np.ndarray
    high: np.ndarray

    @classmethod
    def of(cls, p: PiecewisePolynomial, a, e, T, start, end) -> Stretches:
        """Cut segments from a (C,) to e (C,) [s] (a ≤ e, within p) of durations T (C,) [s].

        start, end (3, C, n): (q, q̇, q̈) of the quintics' end points. The piece of p on the
        stretch from a break b_k is piece k, on the first one the piece that holds a.
        """
        B = normalized_taylor(T, start, end)  # (6, C, n)
        first = np.searchsorted(p.breaks, a, side="right")  # the first break after a
        count = np.maximum(np.searchsorted(p.breaks, e, side="left") - first, 0) + 1
        owner = np.repeat(np.arange(a.shape[0]), count)
        index = np.arange(owner.shape[0]) - (np.cumsum(count) - count)[owner]
        brk = first[owner] + index - 1  # the break that starts each stretch but the first
        lead = index == 0
        cut = np.where(lead, a[owner], p.breaks[np.maximum(brk, 0)])
        last = index == count[owner] - 1
        stop = np.where(last, e[owner], np.roll(cut, -1))
        piece = np.where(lead, np.clip(first - 1, 0, p.pieces - 1)[owner], brk)
        Tr = T[owner]
        degree = max(5, p.degree)
        taylor = taylor_at(B[:, owner], ((cut - a[owner]) / Tr)[:, None], degree)
        scale = Tr[None, :, None] ** np.arange(p.degree + 1)[:, None, None]
        taylor[: p.degree + 1] -= (
            taylor_at(p.taylor[:, piece], (cut - p.origins[piece])[:, None], p.degree) * scale
        )
        width = (stop - cut) / Tr
        monomial = taylor * (width[None, :, None] ** np.arange(degree + 1)[:, None, None])
        beta = np.abs(np.tensordot(_bernstein(degree), monomial, axes=1))  # (D + 1, R, n)
        low = np.maximum(np.abs(taylor[0]), beta[-1])
        return cls(taylor, width, owner, low, beta.max(axis=0))

    def exact(self, rows: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """Return the exact max |e| (M,) of stretches ``rows`` at ``joints`` (M,) (:func:`_unit_maxima`)."""
        degree = self.taylor.shape[0] - 1
        return _unit_maxima(self.taylor[:, rows, joints] * self.width[rows] ** np.arange(degree + 1)[:, None])


def _unit_maxima(unit: np.ndarray) -> np.ndarray:
    """Return the exact max over u ∈ [0, 1] of |Σ_i g_i uⁱ / i!| for Taylor coefficients g (D + 1, M): (M,).

    A stretch of width w mapped onto [0, 1] has the Taylor coefficients e_i wⁱ (the range of a
    function does not depend on how its variable is scaled). The max is at u = 0, u = 1 or a
    real root of g' in between: the real parts of the eigenvalues of the companion matrix of
    g' (degree D − 1 ≥ 4 here; every real part is used, so a root computed as a slightly
    complex pair is not lost, and an extra point only gives an attained value). A g' whose
    leading coefficient vanishes (or whose companion is not finite) is left to
    :meth:`PiecewisePolynomial.ranges` (which drops the degree), :data:`_CHUNK` at a time.
    """
    D = unit.shape[0] - 1
    out = np.maximum(np.abs(unit[0]), np.abs(_horner_unit(unit, np.ones((1, unit.shape[1])))[0]))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        c = unit[1:] / _FACTORIALS[:D, None]  # g' = Σ_i c_i uⁱ, increasing powers
        companion = np.zeros((unit.shape[1], D - 1, D - 1))
        companion[:, 0, :] = -(c[-2::-1] / c[-1]).T
    companion[:, np.arange(1, D - 1), np.arange(D - 2)] = 1.0
    finite = np.all(np.isfinite(companion), axis=(1, 2))
    if np.any(finite):
        roots = np.linalg.eigvals(companion[finite]).real.T  # (D − 1, M')
        roots = np.where((roots > 0.0) & (roots < 1.0), roots, 0.0)
        values = np.abs(_horner_unit(unit[:, finite], roots)).max(axis=0)
        out[finite] = np.maximum(out[finite], values)
    rest = np.flatnonzero(~finite)
    for first in range(0, rest.shape[0], _CHUNK):
        part = unit[:, rest[first : first + _CHUNK]]
        low, high = PiecewisePolynomial(np.arange(part.shape[1] + 1.0), part[:, :, None]).ranges(0)
        out[rest[first : first + _CHUNK]] = np.maximum(np.abs(low), np.abs(high))[:, 0]
    return out


def _horner_unit(g: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Return Σ_i g_i uⁱ / i! (Horner) for g (D + 1, M) at u (R, M): (R, M)."""
    r = g[-1] + 0.0 * u
    for i in range(g.shape[0] - 2, -1, -1):
        r = g[i] + r * u / (i + 1)
    return r


def decide(p, left, starts, here, first, owner, ends, durations, stop, tol) -> tuple[np.ndarray, np.ndarray]:
    """Decide exactly whether quintics from a few starts to their candidate ends are within tol of p.

    Candidate m runs from ``starts[owner[m]]`` to ``ends[m]`` [s] over ``durations[m]`` [s],
    from the state ``first[:, owner[m]]`` ((3, K, n): (q, q̇, q̈) at the K starts) to
    ``stop[:, m]`` ((3, M, n)); a start's candidates come in increasing order, owners in
    increasing order. The candidates of a start share its cuts: the start and p's breaks after
    it; on the stretch j from cut τ_j the difference of candidate m, in its normalized time,
    has the Taylor coefficients H_m^{(k)}(s_j) − T_mᵏ p^{(k)}(τ_j), s_j = (τ_j − a) / T_m, p's
    from ``left`` (the Taylor coefficients of each piece at its left break, (S, n, d + 1)) but
    at the start itself (``here``, (K, n, d + 1): of the piece that holds it). The values at
    the cuts first (a lower bound of the max): a start's first candidate with one above tol is
    a misfit, and only the :data:`_WINDOW` candidates before it are decided fully (the search
    wants the furthest fit and the misfit after it). On those, the attained values and
    Bernstein upper bounds decide a candidate whose bounds lie on one side of tol; the exact
    range (:func:`_unit_maxima`) is taken only of the stretches of the rest whose upper bound
    exceeds tol.

    Returns
    -------
    status : ndarray (M,) of int
        1: the exact max over the candidate and its joints is ≤ tol; 0: it is not; −1: not
        decided. Decided per start: its first misfit at a cut, and fully the :data:`_WINDOW`
        candidates before it (before the end when none is), where the furthest fit is.
    estimate : ndarray (M,) [rad]
        √(attained · upper bound): a size of the decided candidates' error, for the next guess
        (the attained value for a misfit at a cut; inf for those not decided).
    """
    M, d, D, n = ends.shape[0], p.degree, max(5, p.degree), p.n
    k0 = p.piece_of(starts)  # (K,)
    count = np.maximum(np.searchsorted(p.breaks, ends, side="left") - k0[owner], 1)  # stretches (M,)
    J = int(count.max())
    brk = np.minimum(k0[:, None] + np.arange(J), p.pieces - 1)  # (K, J): the piece of each stretch
    cuts = np.where(np.arange(J) == 0, starts[:, None], p.breaks[brk])  # (K, J)
    P = left[brk]  # (K, J, n, d + 1)
    P[:, 0] = here
    T = durations
    s = (cuts[owner] - starts[owner, None]) / T[:, None]  # (M, J)
    inside = np.arange(J) < count[:, None]
    B = _normalized_from(first[:, owner], T, stop)  # (6, M, n)
    powers = np.empty(s.shape + (6,))  # s^i / i! (M, J, 6)
    powers[..., 0] = 1.0
    for i in range(1, 6):
        powers[..., i] = powers[..., i - 1] * s / i
    value = B[5][:, None, :] / 120.0  # H_m(s_j) (M, J, n), Horner
    for i in range(4, -1, -1):
        value = value * s[:, :, None] + B[i][:, None, :] / _FACTORIALS[i]
    at_cuts = np.abs(value - P[owner, :, :, 0]) * inside[:, :, None]
    attained = at_cuts.max(axis=(1, 2))
    estimate = np.full(M, np.inf)
    index = np.arange(M)
    group = np.cumsum(np.r_[True, owner[1:] != owner[:-1]]) - 1  # the start's rank (M,)
    heads = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    tails = np.r_[heads[1:], M]  # one past each start's last candidate
    first_bad = np.minimum.reduceat(np.where(attained > tol, index, M), heads)  # per start
    status = np.full(M, -1)
    bad = np.minimum(first_bad, tails)  # the first misfit at a cut, or one past the last candidate
    status[first_bad[first_bad < M]] = 0
    estimate[first_bad[first_bad < M]] = attained[first_bad[first_bad < M]]
    keep = index[(index < bad[group]) & (index >= np.maximum(bad - _WINDOW, heads)[group])]
    if keep.size == 0:
        return status, estimate
    o, T, J = owner[keep], T[keep], int(count[keep].max())
    s, inside, powers = s[keep, :J], inside[keep, :J], powers[keep, :J]
    # H_m^{(k)}(s) = Σ_i b_{k+i} s^i / i!: (M, J, i) @ (M, i, n k), one product per candidate
    padded = np.concatenate([B[:, keep], np.zeros((5, keep.shape[0], n))])
    shifted = (
        padded[np.add.outer(np.arange(6), np.arange(6))].transpose(2, 0, 3, 1).reshape(keep.shape[0], 6, -1)
    )
    e = np.zeros((keep.shape[0], J, n, D + 1))
    e[..., :6] = (powers @ shifted).reshape(keep.shape[0], J, n, 6)
    e[..., : d + 1] -= P[o, :J] * (T[:, None, None, None] ** np.arange(d + 1))
    following = np.concatenate([cuts[o, 1:J], np.full((keep.shape[0], 1), np.inf)], axis=1)
    width = (np.minimum(following, ends[keep, None]) - cuts[o, :J]) / T[:, None]
    monomial = e * ((width * inside)[:, :, None, None] ** np.arange(D + 1)) * inside[:, :, None, None]
    beta = np.abs(monomial @ _bernstein(D).T)  # (M', J, n, D + 1)
    low = np.maximum(np.abs(monomial[..., 0]), beta[..., -1]).max(axis=(1, 2))
    worst = beta.reshape(keep.shape[0], -1).max(axis=1)
    ok = worst <= tol
    # bounds both within 1 % of tol: taken as a misfit (the furthest fit is then at most ~0.2 %
    # longer, since the error grows about as the 6th power of the length), no roots needed
    unsure = np.flatnonzero((low <= tol) & ~ok & ((worst > _TIGHT[1] * tol) | (low < _TIGHT[0] * tol)))
    if unsure.size:
        c, j, q = np.nonzero(beta[unsure].max(axis=-1) > tol)
        exact = np.zeros(keep.shape[0])
        np.maximum.at(exact, unsure[c], _unit_maxima(monomial[unsure[c], j, q].T))
        ok[unsure] = exact[unsure] <= tol
    status[keep] = ok
    estimate[keep] = np.sqrt(low * worst)
    return status, estimate


def deviation(
    p: PiecewisePolynomial, starts: np.ndarray, durations: np.ndarray, states: np.ndarray
) -> np.ndarray:
    """Return the proven max |H_k(t − s_k) − p(t)| of each segment, per joint.

    Segment k starts at s_k = ``starts[k]`` and its quintic H_k (of ``durations[k]`` and the
    states of points k and k + 1) is compared with p on [s_k, e_k], e_k = min(s_{k+1}, b_S),
    cut at p's breaks (:class:`Stretches`). On each stretch the difference is one polynomial:
    its ends give attained values, its Bernstein coefficients an upper bound; the exact range
    (from its derivative's real roots, module docstring) is computed only for the stretches
    whose upper bound exceeds the largest attained value of their segment and joint, since no
    other can hold the max. The result is the exact max either way.

    Parameters
    ----------
    p : PiecewisePolynomial
        The motion [rad], n joints, defined on [s_0, s_S] (s_S may exceed its end by a
        nanosecond's rounding: the comparison stops at p's end).
    starts : array (S + 1,)
        Point times s_k [s], increasing, within [p.start, p.end + 1e-9].
    durations : array (S,)
        The controller's segment durations T_k > 0 [s] (the points' integer nanoseconds apart).
    states : array (3, S + 1, n)
        (q, q̇, q̈) of the points.

    Returns
    -------
    ndarray (S, n) [rad]
    """
    S = durations.shape[0]
    ends = np.minimum(starts[1:], p.end)
    count = np.searchsorted(p.breaks, ends, side="left") - np.searchsorted(
        p.breaks, starts[:-1], side="right"
    )
    group = np.cumsum(np.maximum(count, 0) + 1) // _CHUNK  # segments with at most ~_CHUNK stretches at once
    out = np.zeros((S, p.n))
    for g in np.unique(group):
        seg = np.flatnonzero(group == g)
        part = Stretches.of(p, starts[seg], ends[seg], durations[seg], states[:, seg], states[:, seg + 1])
        out[seg] = maxima(part)
    return out


def maxima(part: Stretches, *, within: float | None = None) -> np.ndarray:
    """Return the exact max |e| (C, n) of each segment of ``part`` (C = its last owner + 1) per joint.

    The largest attained value per segment and joint, raised by the exact range of each
    stretch whose upper bound exceeds it (:class:`Stretches`). With ``within`` [rad]: only
    whether each segment's max is ≤ within is kept exact. A segment whose attained values
    exceed it is returned as those (> within); otherwise the exact range is taken only of the
    stretches whose upper bound exceeds within too, so that the segment's value is ≤ within
    exactly when its max is.
    """
    heads = np.flatnonzero(np.r_[True, part.owner[1:] != part.owner[:-1]])
    out = np.maximum.reduceat(part.low, heads, axis=0)  # (C, n): owners 0 … C − 1 in order
    need = part.high > out[part.owner]
    if within is not None:
        need &= (part.high > within) & (out.max(axis=1) <= within)[part.owner][:, None]
    rows, joints = np.nonzero(need)
    if rows.size:
        np.maximum.at(out, (part.owner[rows], joints), part.exact(rows, joints))
    return out
