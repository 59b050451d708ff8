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
radians).
"""

from __future__ import annotations

import numpy as np

from planner.polynomial import PiecewisePolynomial

__all__ = ["normalized_taylor", "quintic_taylor", "deviation"]

#: Stretches of one PiecewisePolynomial built by :func:`deviation` (its breaks stay far below
#: the polynomial's cap, and the root finding's arrays small).
_CHUNK = 20_000
#: A break of the motion closer than this (in a segment's normalized time) after a cut is not
#: cut at (its piece's polynomial is taken over the sliver).
_SLIVER = 1e-9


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


def _taylor_at(a: np.ndarray, s: np.ndarray, degree: int) -> np.ndarray:
    """Return the derivatives 0 … degree at s (I, 1) of Σ_m a_m σ^m / m! with a (M + 1, I, n)."""
    out = np.zeros((degree + 1,) + a.shape[1:])
    for nu in range(min(degree, a.shape[0] - 1) + 1):
        r = a[-1] + 0.0 * s
        for m in range(a.shape[0] - 2, nu - 1, -1):
            r = a[m] + r * s / (m - nu + 1)
        out[nu] = r
    return out


def deviation(
    p: PiecewisePolynomial, starts: np.ndarray, durations: np.ndarray, states: np.ndarray
) -> np.ndarray:
    """Return the proven max |H_k(t − s_k) − p(t)| of each segment, per joint.

    Segment k starts at s_k = ``starts[k]`` and its quintic H_k (of ``durations[k]`` and the
    states of points k and k + 1) is compared with p on [s_k, e_k], e_k = min(s_{k+1}, b_S):
    the stretch is cut at p's breaks (but not within :data:`_SLIVER` of a cut before it, the
    polynomial of p's piece then taken over the sliver), and on each piece the difference, in the segment's
    normalized time s = (t − s_k) / T_k (:func:`normalized_taylor`; the range of a function does
    not depend on how its variable is scaled), is one polynomial whose exact range is taken from
    its derivative's real roots (module docstring). The pieces of all segments are laid end to
    end on one axis (segment k over [o_k, o_k + (e_k − s_k) / T_k], o_k the lengths before it)
    to make one PiecewisePolynomial.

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
    B = normalized_taylor(durations, states[:, :-1], states[:, 1:])  # (6, S, n)
    ends = np.minimum(starts[1:], p.end)
    spans = (ends - starts[:-1]) / durations  # each segment's length in its normalized time
    offsets = np.concatenate([[0.0], np.cumsum(spans)])
    inner = p.breaks[(p.breaks > starts[0]) & (p.breaks < ends[-1])]
    k_inner = np.clip(np.searchsorted(starts, inner, side="right") - 1, 0, S - 1)
    s_inner = (inner - starts[k_inner]) / durations[k_inner]
    # a break of p within _SLIVER (normalized) of a cut before it is not cut at: on one axis for all
    # segments, the stretches stay longer than the rounding of their ends
    k_cut = np.concatenate([np.arange(S), k_inner])
    s_cut = np.concatenate([np.zeros(S), s_inner])
    order = np.lexsort((s_cut, k_cut))
    k_cut, s_cut, t_cut = k_cut[order], s_cut[order], np.concatenate([starts[:-1], inner])[order]
    keep = np.ones(k_cut.shape[0], dtype=bool)
    keep[1:] = (k_cut[1:] != k_cut[:-1]) | (s_cut[1:] - s_cut[:-1] > _SLIVER)
    keep &= (s_cut == 0.0) | (s_cut < spans[k_cut] - _SLIVER)
    k_cut, s_cut, t_cut = k_cut[keep], s_cut[keep], t_cut[keep]
    axis = np.append(offsets[k_cut] + s_cut, offsets[-1])  # the stretches' ends on the one axis
    t_end = np.append(t_cut[1:], ends[-1])
    t_end = np.where(np.append(k_cut[1:] != k_cut[:-1], True), ends[k_cut], t_end)
    piece = p.piece_of(0.5 * (t_cut + t_end))  # the piece of p that holds each stretch
    degree = max(5, p.degree)
    out = np.zeros((S, p.n))
    for first in range(0, k_cut.shape[0], _CHUNK):
        part = slice(first, first + _CHUNK)
        k, u, j = k_cut[part], t_cut[part], piece[part]
        T = durations[k][:, None]
        e = _taylor_at(B[:, k], s_cut[part][:, None], degree)
        scale = T[None] ** np.arange(p.degree + 1)[:, None, None]
        e[: p.degree + 1] -= _taylor_at(p.taylor[:, j], (u - p.origins[j])[:, None], p.degree) * scale
        breaks = axis[first : first + u.shape[0] + 1]
        low, high = PiecewisePolynomial(breaks, e).ranges(0)
        np.maximum.at(out, k, np.maximum(np.abs(low), np.abs(high)))
    return out
