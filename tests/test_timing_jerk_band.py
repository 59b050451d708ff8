"""Jerk-limited retiming with long jerk ramps (A / J ≫ the FR3's 2 ms): libfranka's band kept by TOPP-RA.

With A / J = 8–41 ms the velocity margin that the band needed below V (0.3 A² / J: 12 % of
V = 1 rad/s at 41 ms, on the whole cruise) cost more than the smoothing window. TOPP-RA now
keeps the band itself, linearized (``Band`` in planner.timing.retime), under a margin of
0.05 A² / J. Checked here: the linear row implies the band it stands for (dense sampling
of the states it admits), and on random FR3 walks at those ramps every limit by finite
differences of the 1 kHz samples (tests/test_timing_jerk.py's ``check_stream``), and the
duration against TOPP-RA's acceleration-only optimum: main measured 1.176 median, 1.21 max
at 41 ms on 40 walks of 10 waypoints; now 1.104, 1.123.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from test_timing_jerk import check_stream, random_case

from planner.timing import retime

FR3_V = np.array([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0])


class _Line:
    """A straight path q(u) = u d in toppra's interface (derivatives of order 0–2), q'' = c."""

    def __init__(self, d: np.ndarray, c: np.ndarray):
        self.d, self.c = d, c

    def __call__(self, u, order=0):
        u = np.atleast_1d(u)[:, None]
        return [u * self.d, np.ones_like(u) * self.d, np.ones_like(u) * self.c][order]


@derandomized(50)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_linear_band_row_implies_the_band(seed):
    """Every (u, x) the row admits keeps a_j = q'_j u + q''_j x ≤ r_j (V_j − |q'_j| √x) (and the mirror).

    Sampled densely over x ∈ [0, V² / q'²] (up to the velocity limit) and u over the acceleration
    range, on random q', q'', V, r: the row is the tangent of the convex right side at the limit.
    """
    rng = np.random.default_rng(seed)
    n = 5
    dq, ddq = rng.normal(size=n), rng.normal(scale=3.0, size=n)
    V, r = rng.uniform(0.5, 3.0, n), rng.uniform(5.0, 500.0, n)
    band_class = importlib.import_module("planner.timing.retime")._constraint_classes()[2]
    a, b, c, F, g, _, _ = band_class(V, r).compute_constraint_params(_Line(dq, ddq), np.zeros(1))
    x = np.linspace(0.0, 1.0, 401)[:, None] * np.min(V**2 / dq**2)  # within every velocity limit
    u = np.linspace(-50.0, 50.0, 401)
    X, U = np.meshgrid(x[:, 0], u, indexing="ij")
    for j in range(n):
        row = a[0, j] * U + b[0, j] * X + c[0, j]
        admitted = (F @ np.ones(n))[j] * row <= g[j]
        accel = np.sign(dq[j]) * (dq[j] * U + ddq[j] * X)  # along the joint's own direction
        band = r[j] * (V[j] - abs(dq[j]) * np.sqrt(X))
        assert np.all(accel[admitted] <= band[admitted] + 1e-9 * (1.0 + np.abs(band[admitted])))
        assert admitted.any()  # the row leaves room (at rest: half the band)


@derandomized(12)
@given(seed=st.integers(0, 2**32 - 1), ramp=st.sampled_from([8e-3, 41e-3]), K=st.sampled_from([3, 10]))
def test_long_ramps_keep_every_limit_near_toppra(seed, ramp, K):
    """Random FR3 walks, A = 10 rad/s², J = A / ramp: every limit on the samples, the duration near TOPP-RA's.

    Within 1.15 × TOPP-RA's on 10 waypoints (3–5 s); on 3 (about 1 s) the smoothing window,
    2.04 A / J = 84 ms at 41 ms, is itself 8 % of it: within 1.25.
    """
    rng = np.random.default_rng(seed)
    W = np.cumsum(rng.normal(scale=0.3, size=(K, 7)), axis=0)
    A = np.full(7, 10.0)
    J = A / ramp
    timed = retime(W, v_max=FR3_V, a_max=A, j_max=J)
    check_stream(timed, W, FR3_V, A, J)
    fastest = retime(W, v_max=FR3_V, a_max=A).duration
    assert timed.duration <= (1.15 if K == 10 else 1.25) * fastest, (timed.duration / fastest, ramp)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1, 3))
def test_long_ramps_on_the_random_family(seed):
    """test_timing_jerk.py's random family (walks, hairpins, repeats, position limits), J = A · [25, 125] s⁻¹.

    A / J 8–40 ms, where TOPP-RA keeps the band: every limit on the samples and between them
    (2 × 100 paths). Measured on 60 of them (retime5): 0.7 % shorter than with the margin
    (median; 46 shorter, 12 longer, by up to 4.4 %).
    """
    rng = np.random.default_rng(seed)
    for _ in range(100):
        _, W, v, a, _, lower, upper = random_case(rng)
        j = a * rng.uniform(25.0, 125.0, len(a))
        timed = retime(W, v_max=v, a_max=a, j_max=j, lower=lower, upper=upper)
        check_stream(timed, W, v, a, j, lower=lower, upper=upper)
