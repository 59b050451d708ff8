"""The compiled q7 search's own numerical kernels against independent truths.

``fast_atan2`` (``q7_search.c``) replaces libm's ``atan2`` in the closed form at one q7: it must
agree with the C library's correctly rounded ``atan2`` (NumPy's ``arctan2``) to 2 ulp over the
whole plane, every reduction range of its polynomial and the signed zeros and infinities.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.ik.panda import native

LIB = native.library()
pytestmark = pytest.mark.skipif(LIB is None, reason="the q7 search is not compiled here")


def _fast_atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    y = np.ascontiguousarray(y, dtype=float)
    x = np.ascontiguousarray(x, dtype=float)
    out = np.empty_like(y)
    LIB.panda_atan2(ctypes.c_int(y.size), y.ctypes.data, x.ctypes.data, out.ctypes.data)
    return out


def _ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| in units of the last place of b (b's spacing; 0 where both are equal)."""
    return np.where(a == b, 0.0, np.abs(a - b) / np.spacing(np.abs(b)))


def test_fast_atan2_dense_circle_and_magnitudes():
    rng = np.random.default_rng(11)
    n = 200_000
    ang = rng.uniform(-np.pi, np.pi, n)
    r = 10.0 ** rng.uniform(-300.0, 300.0, n)
    y, x = r * np.sin(ang), r * np.cos(ang)
    assert _ulps(_fast_atan2(y, x), np.arctan2(y, x)).max() <= 2.0


@pytest.mark.parametrize("t", [0.0, 1e-300, 1e-17, 0.4375, 0.6875, 1.0, 1.1875, 2.4375, 1e17, 1e300])
def test_fast_atan2_at_and_across_its_reduction_thresholds(t):
    """Each threshold of the reduction in t = |y|/|x| and 64 ulp either side, every quadrant."""
    ts = t + np.spacing(t if t > 0 else 1e-300) * np.arange(-64, 65)
    ts = ts[ts >= 0]
    for sx in (1.0, -1.0):
        for sy in (1.0, -1.0):
            for scale in (1.0, 3.7e-200, 2.9e200):
                x = np.full(ts.size, sx * scale)
                with np.errstate(over="ignore"):  # 1e300 × 2.9e200: y = ±inf, checked as such
                    y = sy * ts * scale
                assert _ulps(_fast_atan2(y, x), np.arctan2(y, x)).max() <= 2.0


def test_fast_atan2_signed_zeros_infinities_and_nan():
    v = [0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, 5e-324, -3e-320, 1.7e308, -1e308]
    y, x = np.array([(a, b) for a in v for b in v]).T
    got, want = _fast_atan2(y, x), np.arctan2(y, x)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    fin = ~np.isnan(want)
    assert _ulps(got[fin], want[fin]).max() <= 2.0
    assert np.array_equal(np.signbit(got[fin]), np.signbit(want[fin]))


@given(
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.floats(allow_nan=False, allow_infinity=False, width=64),
)
def test_fast_atan2_any_finite_pair(y, x):
    got, want = _fast_atan2(np.array([y]), np.array([x])), np.arctan2(y, x)
    assert _ulps(got, np.array([want]))[0] <= 2.0
    assert np.signbit(got[0]) == np.signbit(want)
