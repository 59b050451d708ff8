"""The compiled scatters of planner.trajopt.hand_newton (band_solve.c's band_scatter, rows_scatter).

Truth: the NumPy assemblies they replace (``numpy.bincount`` of the band, the rows' Jacobian's
products and ``numpy.add.at``), run with the kernel switched off: the same values to the bit,
so Newton's iterates do not change (the 60 held-out via sets: the same answers, bit for bit).
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_trajopt_hand_newton import arm  # noqa: F401 (the ARMAR fixture)
from test_trajopt_hand_newton_rows import _problem

from planner.trajopt import hand_newton
from planner.trajopt.hand_newton import Spline
from planner.trajopt.transcription import Layout

# ruff: noqa: F811 (`arm`, the fixture imported above, is an argument)


def _kernel():
    lib = hand_newton.compiled_band_solve()
    if lib is None:
        pytest.skip("no compiled band_solve kernel (PLANNER_COMPILE=0 or no compiler)")
    return lib


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.integers(1, 6), st.booleans())
def test_the_compiled_band_is_numpys(seed, end_free, count, signed_zeros):
    """Spline.band and Spline.sparse_band through the kernel: numpy.bincount's, bit for bit (−0 too)."""
    _kernel()
    rng = np.random.default_rng(seed)
    n, layout = 3, Layout(3, 10)
    spline = Spline(layout, end_free=end_free)
    N = layout.intervals
    full = rng.normal(size=(N, 4, n, 4, n))
    chosen = sorted(int(k) for k in rng.choice(N, size=min(count, N), replace=False))
    blocks = {k: full[k].copy() for k in chosen}
    if signed_zeros:
        full[rng.random(full.shape) < 0.3] = -0.0
        for block in blocks.values():
            block[rng.random(block.shape) < 0.3] = -0.0
    compiled = spline.band(full), spline.sparse_band(blocks)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(hand_newton, "compiled_band_solve", lambda: None)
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
    _kernel()
    pb, C, s = _problem(arm, seed, end_free)
    g, A = pb.stacked_rows(C, s)
    _, rows, _ = pb.evaluate_rows(C, s, jacobian=True)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(hand_newton, "compiled_band_solve", lambda: None)
        g_ref, A_ref = pb.stacked_rows(C, s)
        _, rows_ref, _ = pb.evaluate_rows(C, s, jacobian=True)
    assert np.array_equal(g, g_ref) and np.array_equal(A, A_ref)
    assert np.array_equal(np.signbit(A), np.signbit(A_ref))
    assert np.count_nonzero(A) > 0
    for r, r_ref in zip(rows, rows_ref, strict=True):
        assert np.array_equal(r.A, r_ref.A)
