"""The banded Cholesky solves of hand_newton (planner.trajopt.band_solve), compiled and in NumPy.

Truth: the dense matrix H assembled from its band (H x = b to rounding of cond(H)), LAPACK's
``pbtrs`` on the same factor (the same answer to rounding), and the NumPy implementation, whose
operations the C kernel repeats in the same order: the two agree bit for bit.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import get_lapack_funcs

from planner.errors import InvalidInput
from planner.trajopt import band_solve as bs

_PBTRF, _PBTRS = get_lapack_funcs(("pbtrf", "pbtrs"), (np.zeros(1),))


def _banded(rng, size: int, kd: int, spread: float) -> tuple[np.ndarray, np.ndarray]:
    """A random positive definite H (dense) with kd subdiagonals, and its lower band (kd + 1, size).

    Off-diagonals spread over 10^±spread; each diagonal entry its row's sum of |off-diagonals|
    plus a margin of 10^±spread (diagonally dominant: definite, its condition up to ~10^(2 spread)).
    """
    H = np.zeros((size, size))
    for d in range(1, kd + 1):
        v = rng.normal(size=size - d) * 10.0 ** rng.uniform(-spread, spread, size - d)
        H += np.diag(v, -d) + np.diag(v, d)
    H += np.diag(np.abs(H).sum(axis=1) + 10.0 ** rng.uniform(-spread, spread, size))
    ab = np.zeros((kd + 1, size))
    for d in range(kd + 1):
        ab[d, : size - d] = np.diag(H, -d)
    return H, ab


@pytest.fixture(scope="module")
def lib():
    library = bs.compiled()
    if library is None:
        pytest.skip("no C compiler: the kernel is not built")
    return library


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 80),
    st.integers(0, 30),
    st.sampled_from([None, 0, 1, 2, 7, 31]),
    st.floats(0.0, 3.0),
)
def test_the_kernel_is_the_numpy_solve_bit_for_bit_and_solves_h(lib, seed, size, kd, columns, spread):
    """H⁻¹b for b (size,) or (size, r): C == NumPy to the bit, H x = b, and ``pbtrs``'s x to rounding."""
    rng = np.random.default_rng(seed)
    kd = min(kd, size - 1)
    H, ab = _banded(rng, size, kd, spread)
    factor, info = _PBTRF(ab, lower=1)
    assert info == 0
    b = rng.normal(size=size if columns is None else (size, columns)) * 10.0 ** rng.uniform(-3, 3)
    x = bs.band_solve(factor, b, lib=lib)
    reference = bs.band_solve_numpy(factor, b)
    assert x.shape == b.shape == reference.shape
    assert np.array_equal(x, reference)
    if b.size == 0:
        return
    scale = np.abs(H).max() * np.abs(x).max() + np.abs(b).max()
    np.testing.assert_allclose(H @ x, b, rtol=0.0, atol=1e-12 * size * scale)
    lapack = _PBTRS(factor, b, lower=1)[0]
    cond = np.linalg.cond(H)
    np.testing.assert_allclose(x, lapack, rtol=0.0, atol=1e-14 * size * cond * np.abs(lapack).max())


def test_the_solve_leaves_its_input_and_the_factor_as_they_were(lib):
    """band_solve returns a new array: b and the factor are not written (C-ordered b, Fortran factor)."""
    rng = np.random.default_rng(3)
    _, ab = _banded(rng, 40, 5, 1.0)
    factor = _PBTRF(ab, lower=1)[0]
    b = rng.normal(size=(40, 4))
    b_before, factor_before = b.copy(), factor.copy()
    for order in ("C", "F"):
        x = bs.band_solve(factor, np.asarray(b, order=order), lib=lib)
        assert np.array_equal(x, bs.band_solve_numpy(factor, b))
    assert np.array_equal(b, b_before) and np.array_equal(factor, factor_before)


@pytest.mark.parametrize("shape", [(39,), (41, 2), (40, 2, 2)])
def test_a_right_hand_side_of_another_size_is_invalid_input(lib, shape):
    """The right-hand side must have the factor's rows: (N,) or (N, r)."""
    factor = _PBTRF(_banded(np.random.default_rng(0), 40, 3, 0.0)[1], lower=1)[0]
    with pytest.raises(InvalidInput, match="band_solve"):
        bs.band_solve(factor, np.ones(shape), lib=lib)


def test_without_the_kernel_the_solve_is_lapacks():
    """lib=None: ``pbtrs``'s values themselves (the path where the kernel is not built)."""
    rng = np.random.default_rng(5)
    _, ab = _banded(rng, 60, 7, 2.0)
    factor = _PBTRF(ab, lower=1)[0]
    for b in (rng.normal(size=60), rng.normal(size=(60, 9))):
        assert np.array_equal(bs.band_solve(factor, b, lib=None), _PBTRS(factor, b, lower=1)[0])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 40))
def test_each_column_is_solved_alone(lib, seed, columns):
    """One solve's columns are, to the bit, those of solving each alone (the working set relies on it)."""
    rng = np.random.default_rng(seed)
    _, ab = _banded(rng, 50, 9, 2.0)
    factor = _PBTRF(ab, lower=1)[0]
    b = rng.normal(size=(50, columns))
    together = bs.band_solve(factor, b, lib=lib)
    for c in range(columns):
        assert np.array_equal(together[:, c], bs.band_solve(factor, b[:, c], lib=lib))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 80), st.integers(0, 30), st.integers(1, 24), st.booleans())
def test_columns_with_leading_zeros_are_solved_from_their_first_nonzero_row(
    lib, seed, size, kd, columns, signed
):
    """Columns zero down to random rows (some all zero, some −0 there), in random order.

    The kernel's forward pass starts each at its first nonzero row: the NumPy reference's values
    to the bit, each column's as solved alone, H x = b, and ``pbtrs``'s x to rounding.
    """
    rng = np.random.default_rng(seed)
    kd = min(kd, size - 1)
    H, ab = _banded(rng, size, kd, 1.0)
    factor = _PBTRF(ab, lower=1)[0]
    b = rng.normal(size=(size, columns))
    for c, first in enumerate(rng.integers(0, size + 1, columns)):
        b[:first, c] = -0.0 if signed and c % 2 else 0.0
    x = bs.band_solve(factor, b, lib=lib)
    assert np.array_equal(x, bs.band_solve_numpy(factor, b))
    for c in range(columns):
        assert np.array_equal(x[:, c], bs.band_solve(factor, b[:, c], lib=lib))
    scale = np.abs(H).max() * np.abs(x).max() + np.abs(b).max()
    np.testing.assert_allclose(H @ x, b, rtol=0.0, atol=1e-12 * size * max(scale, 1e-300))
    lapack = _PBTRS(factor, b, lower=1)[0]
    tolerance = 1e-14 * size * np.linalg.cond(H) * max(np.abs(lapack).max(), 1e-300)
    np.testing.assert_allclose(x, lapack, rtol=0.0, atol=tolerance)
