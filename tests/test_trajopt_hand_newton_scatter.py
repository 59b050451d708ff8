"""The compiled helpers of planner.trajopt.hand_newton in band_solve.c, against their NumPy forms.

band_scatter and rows_scatter (the Hessian's band, the rows' Jacobian), equilibrate and
pivots_fit (:class:`_Kkt`'s scaling and its test of the LU factor). Truth: the NumPy code they
replace (``numpy.bincount``, the products and ``numpy.add.at``, the scaling and the pivots'
test), run with the kernel switched off: the same values to the bit, so Newton's iterates do not
change (the 60 held-out via sets: the same answers, bit for bit), and :class:`_Kkt`'s step
solves its KKT system (the residuals of the dense system).
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_trajopt_hand_newton import arm  # noqa: F401 (the ARMAR fixture)
from test_trajopt_hand_newton_rows import _problem

from planner.trajopt import band_solve, hand_newton
from planner.trajopt.hand_newton import Spline
from planner.trajopt.transcription import Layout

# ruff: noqa: F811 (`arm`, the fixture imported above, is an argument)


def _kernel(spline: Spline) -> None:
    if spline.lib is None:
        pytest.skip("no compiled band_solve kernel (PLANNER_COMPILE=0 or no compiler)")


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.integers(1, 6), st.booleans())
def test_the_compiled_band_is_numpys(seed, end_free, count, signed_zeros):
    """Spline.band and Spline.sparse_band through the kernel: numpy.bincount's, bit for bit (−0 too)."""
    rng = np.random.default_rng(seed)
    n, layout = 3, Layout(3, 10)
    spline = Spline(layout, end_free=end_free)
    _kernel(spline)
    N = layout.intervals
    full = rng.normal(size=(N, 4, n, 4, n))
    chosen = sorted(int(k) for k in rng.choice(N, size=min(count, N), replace=False))
    blocks = {k: full[k].copy() for k in chosen}
    if signed_zeros:
        full[rng.random(full.shape) < 0.3] = -0.0
        for block in blocks.values():
            block[rng.random(block.shape) < 0.3] = -0.0
    compiled = spline.band(full), spline.sparse_band(blocks)
    spline.lib = None  # NumPy's
    reference = spline.band(full), spline.sparse_band(blocks)
    for got, want in zip(compiled, reference, strict=True):
        assert got.shape == want.shape == (4 * n, spline.P * n)
        assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**16), end_free=st.booleans())
def test_the_compiled_rows_jacobian_is_numpys(arm, seed, end_free):
    """The rows' Jacobian through the kernel: the NumPy products and sums, bit for bit.

    With a free end (the last interval's control points repeat q_end: sums) and a fixed one, hand
    positions, a configuration with a stop and active bounds (:func:`_problem`).
    """
    pb, C, s = _problem(arm, seed, end_free)
    _kernel(pb.spline)
    g, A = pb.stacked_rows(C, s)
    _, rows, _ = pb.evaluate_rows(C, s, jacobian=True)
    pb.spline.lib = None  # NumPy's
    g_ref, A_ref = pb.stacked_rows(C, s)
    _, rows_ref, _ = pb.evaluate_rows(C, s, jacobian=True)
    assert np.array_equal(g, g_ref) and np.array_equal(A, A_ref)
    assert np.array_equal(np.signbit(A), np.signbit(A_ref))
    assert np.count_nonzero(A) > 0
    for r, r_ref in zip(rows, rows_ref, strict=True):
        assert np.array_equal(r.A, r_ref.A)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.integers(0, 3), st.booleans())
def test_the_compiled_kkt_scaling_is_numpys(seed, rows, times, dependent):
    """_Kkt with the kernel: NumPy's scale, LU and step to the bit; dependent rows raise in both.

    H (banded, positive definite), the rows A over 10^±6, free times; ``dependent``: a row
    repeated. The step against the dense KKT system's residual.
    """
    if band_solve.compiled() is None:
        pytest.skip("no compiled band_solve kernel (PLANNER_COMPILE=0 or no compiler)")
    rng = np.random.default_rng(seed)
    size, kd = 60, 5
    H = np.diag(np.full(size, 4.0 * kd))
    for d in range(1, kd + 1):
        v = rng.uniform(-1.0, 1.0, size - d)
        H += np.diag(v, -d) + np.diag(v, d)
    ab = np.array([np.r_[np.diag(H, -d), np.zeros(d)] for d in range(kd + 1)])
    factor = hand_newton._cholesky(ab)
    A = rng.normal(size=(rows, size)) * 10.0 ** rng.uniform(-6, 6, (rows, 1))
    A_s = rng.normal(size=(rows, times))
    if dependent and rows > 1:
        A[-1], A_s[-1] = A[0], A_s[0]
    H_cs, H_ss = rng.normal(size=(size, times)), np.eye(times) * 1e3
    r_c, r_s, r_g = rng.normal(size=size), rng.normal(size=times), rng.normal(size=rows)
    solved = hand_newton._solve(factor, A.T), hand_newton._solve(factor, H_cs)  # the same H⁻¹ for both
    y = hand_newton._solve(factor, r_c)
    answers = []
    for lib in (hand_newton.compiled_band_solve, lambda: None):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(hand_newton, "compiled_band_solve", lib)
            try:
                kkt = hand_newton._Kkt(factor, A, A_s, H_cs, H_ss, solved=solved)
            except hand_newton.LinAlgError:
                answers.append(None)
                continue
            answers.append((kkt.scale, *kkt.lu, *kkt.step(r_c, r_s, r_g, y=y)))
    compiled, reference = answers
    assert (compiled is None) == (reference is None)
    if dependent and rows > 1:
        assert compiled is None
    if compiled is None:
        return
    for got, want in zip(compiled, reference, strict=True):
        assert np.array_equal(got, want)
    d_c, d_s, lam = compiled[-3:]
    K = np.block([[H, H_cs, A.T], [H_cs.T, H_ss, A_s.T], [A, A_s, np.zeros((rows, rows))]])
    x, rhs = np.r_[d_c, d_s, lam], -np.r_[r_c, r_s, r_g]
    assert np.linalg.norm(K @ x - rhs) <= 1e-6 * np.linalg.norm(K, 1) * max(np.linalg.norm(x), 1.0)
