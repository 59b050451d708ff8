"""Solves H⁻¹B with a banded Cholesky factor H = L Lᵀ, for all columns of B at once.

LAPACK's ``pbtrs`` (as ``scipy.linalg.cho_solve_banded`` calls it) solves column by column,
each a pair of banded triangular solves (``tbsv``) whose inner products and updates are
vectors of at most kd = 4n − 1 entries: ~30 µs a column for ARMAR at 50 knots (P n = 329,
kd = 27), 20–40 columns a step in :mod:`planner.trajopt.hand_newton`'s step QP. Here both passes
run row by row over every column at once (the updates of a row are one vector of r entries):

    L y = b:   y_i = b_i / L_ii,  then b_{i+d} −= L_{i+d,i} y_i   (d = 1 … kd, i = 0 … N − 1)
    Lᵀ x = y:  x_i = y_i / L_ii,  then y_{i−d} −= L_{i,i−d} x_i   (d = 1 … kd, i = N − 1 … 0)

the forward pass from the first row with a nonzero entry (above it the quotients and updates
are zeros: the same values, up to the signs of zero entries, with fewer operations; the step
QP's columns are the rows' Jacobians, nonzero on a few intervals, and one of them alone, a
bound's row, on one), in C (``band_solve.c``, built
with the package by setup.py, else at first use into the cache like the project's other
kernels, :func:`planner._native.compile_library`; no fused multiply-add).
:func:`band_solve_numpy` does the same operations in the same order in NumPy (the same
values to the bit, ~40 times slower): the kernel's reference. Where the kernel is not
available (no compiler, ``PLANNER_COMPILE=0``, no source), :func:`band_solve` calls
``pbtrs`` itself. The two passes are ``pbtrs``'s arithmetic reordered: the same answer to
rounding (tests/test_trajopt_hand_newton_band_solve.py: the kernel against ``pbtrs`` and H,
and against the NumPy bit for bit).
"""

from __future__ import annotations

import ctypes
import os

import numpy as np
from scipy.linalg import get_lapack_funcs

from planner._native import AVX2_FLAGS, compile_enabled, cpu_runs_avx2, load_library
from planner.errors import InvalidInput

__all__ = ["band_solve", "band_solve_numpy", "compiled"]

_SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "band_solve.c")
_FLAGS = "-O3 -fno-math-errno -ffp-contract=off -fPIC -shared"  # -O3: the row updates vectorized
_LIBRARY: list = []  # [] before the first attempt, then [CDLL or None]
#: LAPACK's banded Cholesky solve, as ``scipy.linalg.cho_solve_banded`` calls it (no kernel).
(_PBTRS,) = get_lapack_funcs(("pbtrs",), (np.zeros(1),))


def _library():
    if not _LIBRARY:
        # the package's build (setup.py: generic, and for AVX2 CPUs a second one; the same
        # operations without fused multiply-adds, so the same answers), else one compiled now
        avx2 = cpu_runs_avx2()
        lib = load_library(
            _SOURCE,
            "band_solve_avx2" if avx2 else "band_solve",
            flags=f"{_FLAGS} {AVX2_FLAGS}" if avx2 else _FLAGS,
            what="the banded solves of the hand-cost Newton run",
        )
        if lib is not None:
            i32, ptr = ctypes.c_int, ctypes.c_void_p
            lib.band_solve.argtypes = [i32, i32, ptr, i32, ptr]
            lib.band_solve.restype = None
            i64 = ctypes.c_int64
            lib.band_scatter.argtypes = [i64, i64, i64, ptr, ptr, i64, ptr, ptr, i32]
            lib.band_scatter.restype = None
            lib.rows_scatter.argtypes = [i64, i64, ptr, ptr, ptr, ptr, ptr, ptr]
            lib.rows_scatter.restype = None
            lib.equilibrate.argtypes = [i64, ptr, ptr, ptr]
            lib.equilibrate.restype = None
            lib.pivots_fit.argtypes = [i64, ptr]
            lib.pivots_fit.restype = i32
        _LIBRARY.append(lib)
    return _LIBRARY[0]


def compiled():
    """Return the compiled kernel (ctypes.CDLL), or None.

    None: no compiler or no source (``band_solve.c``), a failed build, or ``PLANNER_COMPILE=0``.
    """
    return _library() if compile_enabled() else None


def band_solve_numpy(factor: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return H⁻¹b (b (N,) or (N, r)) from H's lower banded Cholesky factor (kd + 1, N), in NumPy.

    The module docstring's two passes, one NumPy update per row: the C kernel's operations.
    """
    kd, size = factor.shape[0] - 1, factor.shape[1]
    x = np.array(b, dtype=float, order="C").reshape(size, -1)
    nonzero = ((x != 0.0) | np.isnan(x)).any(axis=1)
    first = int(nonzero.argmax()) if nonzero.any() else size  # the first row with a nonzero entry
    for i in range(first, size):
        x[i] /= factor[0, i]
        length = min(kd, size - 1 - i)
        x[i + 1 : i + 1 + length] -= factor[1 : 1 + length, i, None] * x[i]
    for i in range(size - 1, -1, -1):
        x[i] /= factor[0, i]
        length = min(kd, i)
        d = np.arange(length, 0, -1)  # rows i − length … i − 1: L[i, i − d] = factor[d, i − d]
        x[i - length : i] -= factor[d, i - d, None] * x[i]
    return x.reshape(np.shape(b))


def band_solve(factor: np.ndarray, b: np.ndarray, *, lib=None) -> np.ndarray:
    """Return H⁻¹b (b (N,) or (N, r), a new array) from H's lower banded Cholesky factor (kd + 1, N).

    ``factor``: LAPACK ``pbtrf``'s lower band storage, L[i + d, i] = factor[d, i]. ``lib``:
    :func:`compiled`'s kernel (the values of :func:`band_solve_numpy`), or None for LAPACK's
    ``pbtrs`` (the same answer to rounding).
    """
    if lib is None:
        return _PBTRS(factor, b, lower=1)[0]
    kd, size = factor.shape[0] - 1, factor.shape[1]
    ab = np.asfortranarray(factor, dtype=float)
    x = np.array(b, dtype=float, order="C")
    if x.ndim not in (1, 2) or x.shape[0] != size:
        raise InvalidInput(f"band_solve: b of shape {x.shape} for a factor of {size} columns (N,)")
    columns = 1 if x.ndim == 1 else x.shape[1]
    if columns:
        lib.band_solve(size, kd, ab.ctypes.data, columns, x.ctypes.data)
    return x
