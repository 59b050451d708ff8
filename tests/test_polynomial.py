"""PiecewisePolynomial: evaluation, derivatives, exact ranges and total variation.

Independent truths: ``numpy.polyval`` of each piece's monomial coefficients (a_i / i!) with the
piece looked up here; central differences; dense sampling with its error bound written out
(a sample lies within h/2 of any extremum, where the function differs from its extreme value
by at most max|p''| h²/8; a partition sum Σ|Δp| is ≤ the total variation and misses at most
2 max|p''| h²/8 per extremum); scipy's PPoly and CubicSpline; the transcription's cubic
written out.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline, PPoly

import planner as pl
from planner.polynomial import MAX_DEGREE, KnotStates, PiecewisePolynomial


def _random(seed: int, degree: int, pieces: int, n: int, *, anchored: bool = True) -> PiecewisePolynomial:
    """Random pieces of a degree (not continuous); ``anchored``: origins anywhere in the pieces."""
    rng = np.random.default_rng(seed)
    breaks = np.concatenate([[rng.uniform(-2, 2)], rng.uniform(0.1, 1.5, pieces)]).cumsum()
    taylor = rng.normal(size=(degree + 1, pieces, n)) * rng.uniform(0.2, 3.0, (degree + 1, 1, 1))
    origins = None
    if anchored:  # inside, at the left end or at the right end
        where = rng.choice([rng.uniform(), 0.0, 1.0], size=pieces)
        origins = np.minimum(breaks[:-1] + where * np.diff(breaks), breaks[1:])
    return PiecewisePolynomial(breaks, taylor, origins=origins)


def _piece_polyval(p: PiecewisePolynomial, k: int, t: np.ndarray, nu: int = 0) -> np.ndarray:
    """The ν-th derivative of piece k at t (M,) by numpy.polyval of its monomial coefficients."""
    d = p.degree
    mono = np.array([p.taylor[i, k] / math.factorial(i) for i in range(d + 1)])  # (d + 1, n)
    out = np.empty((t.shape[0], p.n))
    for j in range(p.n):
        c = np.polyder(mono[::-1, j], nu) if nu else mono[::-1, j]
        out[:, j] = np.polyval(c, t - p.origins[k]) if len(c) else 0.0
    return out


def _polyval(p: PiecewisePolynomial, t: np.ndarray, nu: int = 0) -> np.ndarray:
    k = np.clip(np.searchsorted(p.breaks, t, side="right") - 1, 0, p.pieces - 1)
    out = np.empty((t.shape[0], p.n))
    for piece in range(p.pieces):
        sel = k == piece
        if sel.any():
            out[sel] = _piece_polyval(p, piece, t[sel], nu)
    return out


pieces_st = st.tuples(
    st.integers(0, 2**32 - 1), st.integers(0, 7), st.integers(1, 4), st.integers(1, 3), st.booleans()
)


@settings(max_examples=60, deadline=None)
@given(pieces_st)
def test_evaluation_is_polyval(args):
    seed, degree, S, n, anchored = args
    p = _random(seed, degree, S, n, anchored=anchored)
    t = np.concatenate([np.random.default_rng(seed).uniform(p.start, p.end, 50), p.breaks])
    for nu in range(degree + 2):
        got, want = p(t, nu), _polyval(p, t, nu)
        scale = 1.0 + np.max(np.abs(want))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(p(float(t[0])), p(t[:1])[0])


@settings(max_examples=40, deadline=None)
@given(pieces_st)
def test_derivatives_are_finite_differences(args):
    seed, degree, S, n, anchored = args
    p = _random(seed, degree, S, n, anchored=anchored)
    h = 1e-6
    # inside the pieces, away from the breaks
    mid = 0.5 * (p.breaks[:-1] + p.breaks[1:])
    t = np.concatenate([mid, mid + 0.2 * np.diff(p.breaks)])
    for nu in range(degree + 1):
        fd = (p(t + h, nu) - p(t - h, nu)) / (2 * h)
        scale = 1.0 + np.max(np.abs(p(t, nu))) + np.max(np.abs(p(t, nu + 1)))
        np.testing.assert_allclose(p(t, nu + 1), fd, rtol=0, atol=1e-6 * scale)
        np.testing.assert_array_equal(p.derivative(nu)(t), p(t, nu))


def _dense(p: PiecewisePolynomial, k: int, M: int = 4001):
    """Piece k sampled on its closed interval at M points: (t, p, max|p''|, spacing)."""
    t = np.linspace(p.breaks[k], p.breaks[k + 1], M)
    values = _piece_polyval(p, k, t)
    curvature = np.max(np.abs(_piece_polyval(p, k, t, 2)), axis=0) if p.degree >= 2 else np.zeros(p.n)
    # max|p''| on the piece: the samples' largest plus the third derivative over half a step
    third = np.max(np.abs(_piece_polyval(p, k, t, 3)), axis=0) if p.degree >= 3 else np.zeros(p.n)
    h = t[1] - t[0]
    return t, values, curvature + third * h, h


@settings(max_examples=60, deadline=None)
@given(pieces_st)
def test_ranges_are_the_dense_extremes(args):
    seed, degree, S, n, anchored = args
    p = _random(seed, degree, S, n, anchored=anchored)
    low, high = p.ranges()
    assert low.shape == high.shape == (S, n)
    for k in range(S):
        _, values, m2, h = _dense(p, k)
        slack = m2 * h * h / 8
        rounding = 1e-12 * (1.0 + np.max(np.abs(values)))
        lo, hi = values.min(axis=0), values.max(axis=0)
        assert np.all(low[k] <= lo + rounding) and np.all(low[k] >= lo - slack - rounding)
        assert np.all(high[k] >= hi - rounding) and np.all(high[k] <= hi + slack + rounding)


@settings(max_examples=30, deadline=None)
@given(pieces_st, st.integers(0, 3))
def test_ranges_of_derivatives(args, nu):
    seed, degree, S, n, anchored = args
    p = _random(seed, degree, S, n, anchored=anchored)
    low, high = p.ranges(nu)
    dlow, dhigh = p.derivative(nu).ranges()
    np.testing.assert_array_equal(low, dlow)
    np.testing.assert_array_equal(high, dhigh)
    if nu > degree:
        assert np.all(low == 0) and np.all(high == 0)


def _continuous(seed: int, degree: int, S: int, n: int) -> PiecewisePolynomial:
    """Random pieces joined continuously: each piece starts at the value the one before ends."""
    p = _random(seed, degree, S, n, anchored=False)
    taylor = p.taylor.copy()
    for k in range(1, S):
        end = _piece_polyval(PiecewisePolynomial(p.breaks, taylor), k - 1, p.breaks[k : k + 1])[0]
        taylor[0, k] = end
    return PiecewisePolynomial(p.breaks, taylor)


@settings(max_examples=60, deadline=None)
@given(pieces_st)
def test_total_variation_is_the_dense_sum(args):
    seed, degree, S, n, _ = args
    p = _continuous(seed, degree, S, n)
    total = np.zeros(n)
    for k in range(S):
        _, values, m2, h = _dense(p, k)
        dense = np.sum(np.abs(np.diff(values, axis=0)), axis=0)
        extrema = max(degree - 1, 0)
        rounding = 1e-10 * (1.0 + np.max(np.abs(values)))
        tv = p.total_variation(p.breaks[k], p.breaks[k + 1])
        assert np.all(tv >= dense - rounding)
        assert np.all(tv <= dense + extrema * 2 * m2 * h * h / 8 + rounding)
        total += tv
    np.testing.assert_allclose(p.total_variation(p.start, p.end), total, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(p.variation(p.end), total, rtol=1e-12, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(pieces_st, st.floats(0, 1), st.floats(0, 1))
def test_total_variation_is_additive_and_monotone(args, u, w):
    seed, degree, S, n, _ = args
    p = _continuous(seed, degree, S, n)
    a, c = sorted(p.start + np.array([u, w]) * (p.end - p.start))
    b = 0.5 * (a + c)
    whole = p.total_variation(a, c)
    np.testing.assert_allclose(
        whole, p.total_variation(a, b) + p.total_variation(b, c), rtol=1e-12, atol=1e-12
    )
    assert np.all(whole >= np.abs(p(c) - p(a)) - 1e-12 * (1 + np.abs(p(a))))
    t = np.linspace(p.start, p.end, 300)
    assert np.all(np.diff(p.variation(t), axis=0) >= -1e-12)
    np.testing.assert_array_equal(p.total_variation(t[:-1], t[1:]).shape, (299, n))


def test_total_variation_counts_a_jump():
    """Constant pieces 0 and 1: V jumps by 1 at the break, the later piece evaluated there."""
    p = PiecewisePolynomial([0.0, 1.0, 2.0], [[[0.0], [1.0]]])
    np.testing.assert_array_equal(p.total_variation(0.0, 2.0), [1.0])
    np.testing.assert_array_equal(p.total_variation(0.0, 1.0), [1.0])
    np.testing.assert_array_equal(p.total_variation(1.0, 2.0), [0.0])
    np.testing.assert_array_equal(p(1.0), [1.0])


def test_edge_roots():
    """A leading zero, a double root of ṗ, a root at a break, a constant."""
    # cubic with zero jerk: p = σ − σ²  (ṗ = 1 − 2σ, root 0.5): max 0.25
    p = PiecewisePolynomial([0.0, 1.0], [[[0.0]], [[1.0]], [[-2.0]], [[0.0]]])
    low, high = p.ranges()
    assert high[0, 0] == pytest.approx(0.25, abs=1e-15) and low[0, 0] == 0.0
    np.testing.assert_allclose(p.total_variation(0.0, 1.0), [0.5], atol=1e-15)
    # ṗ = 3 (σ − 0.5)² ≥ 0: p monotone, TV = p(1) − p(0) = 0.25
    q = PiecewisePolynomial([0.0, 1.0], np.array([-0.125, 0.75, -3.0, 6.0])[:, None, None])
    np.testing.assert_allclose(q.total_variation(0.0, 1.0), [0.25], atol=1e-15)
    np.testing.assert_allclose(q.ranges()[1], [[0.125]], atol=1e-15)
    # ṗ = σ (σ − 1): roots at both ends only
    r = PiecewisePolynomial([0.0, 1.0], np.array([0.0, 0.0, -1.0, 2.0])[:, None, None])
    np.testing.assert_allclose(r.total_variation(0.0, 1.0), [1 / 6], atol=1e-15)
    c = PiecewisePolynomial([0.0, 1.0], [[[2.0, -1.0]]])
    np.testing.assert_array_equal(c.total_variation(0.0, 1.0), [0.0, 0.0])
    np.testing.assert_array_equal(c(0.5, 1), [0.0, 0.0])


def test_quintic_and_sextic_roots_are_found():
    """Degrees past the closed forms: p = Π (σ − r_i) integrated, extrema at known r_i."""
    roots = np.array([0.1, 0.35, 0.6, 0.9, 0.95])  # ṗ's roots: p of degree 6
    dp = np.poly(roots)  # monomial, decreasing
    mono = np.polyint(dp)[::-1]  # increasing, p(0) = 0
    taylor = np.array([mono[i] * math.factorial(i) for i in range(7)])[:, None, None]
    p = PiecewisePolynomial([0.0, 1.0], taylor)
    points = np.r_[0.0, roots, 1.0]
    values = np.polyval(mono[::-1], points)
    np.testing.assert_allclose(p.total_variation(0.0, 1.0), [np.sum(np.abs(np.diff(values)))], rtol=1e-12)
    low, high = p.ranges()
    np.testing.assert_allclose([low[0, 0], high[0, 0]], [values.min(), values.max()], rtol=0, atol=1e-15)


def test_from_ppoly_is_scipy():
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.uniform(0.1, 0.5, 9))
    spline = CubicSpline(x, rng.normal(size=(9, 3)))
    quintic = PPoly(rng.normal(size=(6, 8)), x)
    t = np.linspace(x[0], x[-1], 777)
    for pp, n in ((spline, 3), (quintic, 1)):
        p = PiecewisePolynomial.from_ppoly(pp)
        assert p.n == n and p.pieces == 8
        for nu in range(4):
            want = pp(t, nu).reshape(len(t), n)
            np.testing.assert_allclose(p(t, nu), want, rtol=0, atol=1e-11 * (1 + np.max(np.abs(want))))
    with pytest.raises(pl.InvalidInput, match="^ppoly: expected a scipy"):
        PiecewisePolynomial.from_ppoly(np.zeros(3))


def test_from_knot_states_is_the_transcription_cubic():
    """The cubic written out: intervals from their first knot, the last from the end state."""
    rng = np.random.default_rng(11)
    K, n, T = 6, 2, 1.5
    q, qd, qdd = rng.normal(size=(3, K, n))
    jerk = rng.normal(size=(K - 1, n))
    p = PiecewisePolynomial.from_knot_states(q, qd, qdd, jerk, T)
    h = T / (K - 1)
    t = np.linspace(0.0, T, 301)
    k = np.minimum((t / h).astype(int), K - 2)
    base = np.where(k == K - 2, K - 1, k)
    tau = (t - base * h)[:, None]
    want = q[base] + qd[base] * tau + qdd[base] * tau**2 / 2 + jerk[k] * tau**3 / 6
    np.testing.assert_allclose(p(t), want, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(p(T), q[-1])  # ends exactly at the last knot
    np.testing.assert_array_equal(p(t, 3), jerk[k])
    states = KnotStates(q, qd, qdd, jerk, T)
    for got, want_nu in zip(states.sample(t), (p(t, nu) for nu in range(4)), strict=True):
        np.testing.assert_array_equal(got, want_nu)


def test_concatenate_and_shift():
    a = _continuous(1, 3, 2, 2)
    b = PiecewisePolynomial(
        a.end + np.array([0.0, 0.5, 1.0]), np.random.default_rng(2).normal(size=(6, 2, 2))
    )
    joined = PiecewisePolynomial.concatenate([a, b])
    assert joined.pieces == 4 and joined.degree == 5
    ta = np.linspace(a.start, a.end, 50, endpoint=False)
    tb = np.linspace(b.start, b.end, 50)
    np.testing.assert_array_equal(joined(ta), a(ta))
    np.testing.assert_array_equal(joined(tb), b(tb))
    moved = a.shifted(2.5)
    np.testing.assert_allclose(moved(ta + 2.5), a(ta), rtol=0, atol=1e-12)
    with pytest.raises(pl.InvalidInput, match="not where the one before ends"):
        PiecewisePolynomial.concatenate([a, moved])
    with pytest.raises(pl.InvalidInput, match="same number of joints"):
        PiecewisePolynomial.concatenate([a, PiecewisePolynomial([a.end, a.end + 1], [[[0.0]]])])
    with pytest.raises(pl.InvalidInput, match="non-empty list"):
        PiecewisePolynomial.concatenate([])
    rest = PiecewisePolynomial([a.end, a.end], [[[0.0, 0.0]]])
    assert PiecewisePolynomial.concatenate([a, rest]).pieces == a.pieces


@pytest.mark.parametrize(
    ("breaks", "taylor", "origins", "match"),
    [
        ([0.0, 1.0, 1.0], np.zeros((1, 2, 1)), None, "^breaks .*increasing"),
        ([0.0, np.nan], np.zeros((1, 1, 1)), None, "^breaks .*finite"),
        ([0.0], np.zeros((1, 0, 1)), None, "at least two breaks"),
        ([0.0, 1.0], np.zeros((1, 2, 1)), None, r"^taylor .*shape"),
        ([0.0, 1.0], np.full((1, 1, 1), np.inf), None, r"^taylor .*finite"),
        ([0.0, 1.0], np.zeros((MAX_DEGREE + 2, 1, 1)), None, "degree"),
        ([0.0, 1.0], np.zeros((1, 1, 0)), None, "joints"),
        ([0.0, 1.0], np.zeros((1, 1, 1)), [1.5], "^origins .*outside"),
    ],
)
def test_bad_input_is_refused(breaks, taylor, origins, match):
    with pytest.raises(pl.InvalidInput, match=match):
        PiecewisePolynomial(breaks, taylor, origins=origins)


def test_bad_times_are_refused():
    p = _continuous(3, 3, 2, 1)
    for bad in (p.start - 1e-9, p.end + 1e-9, float("nan"), np.zeros((2, 2)), "0"):
        with pytest.raises(pl.InvalidInput, match=r"^t \[s\]"):
            p(bad)
    with pytest.raises(pl.InvalidInput, match="a ≤ b"):
        p.total_variation(p.end, p.start)
    with pytest.raises(pl.InvalidInput, match="nu"):
        p(p.start, -1)


def test_a_sampled_trajectory_is_its_spline():
    """Trajectory.polynomial of samples: scipy's not-a-knot spline, exact at every sample."""
    rng = np.random.default_rng(9)
    t = np.cumsum(rng.uniform(0.05, 0.2, 15))
    q = rng.normal(size=(15, 3))
    traj = pl.Trajectory(t, q)
    p = traj.polynomial
    spline = CubicSpline(t, q, bc_type="not-a-knot")
    tt = np.linspace(t[0], t[-1], 999)
    for nu in range(3):
        np.testing.assert_allclose(p(tt, nu), spline(tt, nu), rtol=0, atol=1e-11)
    np.testing.assert_array_equal(p(t), q)
    one = pl.Trajectory([0.5], [[1.0, 2.0]]).polynomial
    np.testing.assert_array_equal(one.total_variation(0.5, 0.5), [0.0, 0.0])
