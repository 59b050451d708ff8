"""How much of the jerk-limited retiming's extra time over TOPP-RA is inherent (issue 22, item 2).

The issue's bound, duration ≤ 1.10 × the acceleration-only TOPP-RA optimum, holds at the FR3's
A / J = 2 ms; held-out planned paths with A / J = 8 ms and 41 ms on a joint measured 1.118 and
1.32. Part of that no timing can avoid: on a straight rest-to-rest line the time optimum under
the very constraints the stream meets is computed here exactly, independently of retime, as
the least number of samples N for which a linear program is feasible (HiGHS, bisection on N).
Its variables are the path positions σ_0 … σ_N of the samples (the line q = q_0 + σ d); its
constraints the controller's backward differences, the robot at rest before the first sample
(as libfranka sees the stream): |v_k|, |a_k|, |j_k| within every joint's limits, libfranka's
acceleration band a_k ≤ (J/A)(V − v_{k−1}) and its mirror, and the stream's own convention,
σ_0 = 0 and the last three samples at the goal.

Measured (retime4, random lines through 7 joints, FR3 velocity limits, A = 10 rad/s²): the
exact optimum over the acceleration-only one is 1.003 at A / J = 2 ms, 1.01 at 8 ms, 1.07–1.08
at 41 ms and 1.16–1.22 at 100 ms (inherent); retime's stream over the exact optimum 1.013,
1.03, 1.11–1.14 and 1.23–1.33 (retime's own loss: its fixed smoothing window 2.04 max A / J,
where the optimum's ramps at rest take A / J, and the velocity margin 0.3 A² / J below V that
its linear acceleration ramps need to stay in libfranka's band), about 2–2.5 A / J + 10 dt
in all (≤ 1.5 % + 3 max A / J + 12 dt, tested). retime5, four lines (seeds 5–8): with the
band kept by TOPP-RA from 8 ms on (its margin 0.05 A² / J), 1.016–1.030 at 8 ms and
1.063–1.109 at 41 ms; 2 ms unchanged.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import linprog

from planner.timing import retime

DT = 1e-3
FR3_V = np.array([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0])


def _difference(m: int) -> sp.csr_matrix:
    """(m − 1, m): row i is x_{i+1} − x_i."""
    return sp.diags([-np.ones(m - 1), np.ones(m - 1)], [0, 1], shape=(m - 1, m), format="csr")


def _feasible(N: int, d: np.ndarray, V: np.ndarray, A: np.ndarray, J: np.ndarray) -> bool:
    """Whether a stream of N steps along q = σ d from σ = 0 to 1 meets every joint's limits.

    As the controller sees them (backward differences, at rest before the first sample).

    Joint j's velocity, acceleration and jerk are d_j times σ's differences; its band
    d_j a ≤ (J_j/A_j)(V_j − d_j v_{k−1}) and the mirror (both signs of d_j: the same pair).
    """
    n = N + 1
    rest = sp.vstack([sp.csr_matrix((3, n)), sp.identity(n, format="csr")]).tocsr()  # σ_0 three times before
    v = _difference(n + 3) @ rest / DT
    a = _difference(n + 2) @ v / DT
    j = _difference(n + 1) @ a / DT
    previous = v[:-1]  # v_{k−1} of each a_k
    rows, bounds = [], []
    # a joint that moves less than 10⁻⁶ of the most moving one is within its limits by a factor
    # ≥ 10⁵ here (limits within 30× of each other), and its rows of ~10⁻¹⁶ made HiGHS
    # report the stream at rest infeasible
    for k in np.flatnonzero(np.abs(d) >= 1e-6 * np.max(np.abs(d))):
        s = abs(d[k])
        for M, b in ((v, V[k]), (a, A[k]), (j, J[k])):
            rows += [s * M, -s * M]
            bounds += [np.full(M.shape[0], b)] * 2
        r = J[k] / A[k]
        band = s * a + r * s * previous
        rows += [band, -band]
        bounds += [np.full(a.shape[0], r * V[k])] * 2
    # the farthest the stream gets in N steps, at rest at the end (its last three samples
    # equal): a feasible LP (σ = 0 meets everything), where HiGHS proving a fixed goal
    # infeasible took up to minutes
    hold = sp.csr_matrix(([1.0, -1.0, 1.0, -1.0], ([0, 0, 1, 1], [n - 3, n - 1, n - 2, n - 1])), shape=(2, n))
    objective = np.zeros(n)
    objective[-1] = -1.0
    box = [(0.0, 0.0)] + [(None, None)] * (n - 1)
    res = linprog(
        objective,
        A_ub=sp.vstack(rows).tocsr(),
        b_ub=np.concatenate(bounds),
        A_eq=hold,
        b_eq=np.zeros(2),
        bounds=box,
        method="highs",
    )
    assert res.status == 0, res.message
    return bool(-res.fun >= 1.0 - 1e-9)


def _jerk_limited(L: float, V: float, A: float, J: float) -> float:
    """The continuous time-optimal rest-to-rest duration [s] over L within |v| ≤ V, |a| ≤ A, |j| ≤ J.

    The S-curve in closed form: with the cruise reached, L/V + V/A + A/J when A is reached
    (V ≥ A²/J), L/V + 2√(V/J) when not; without the cruise, 2(v_p/A + A/J) with the peak
    speed v_p = (−A²/J + √(A⁴/J² + 4AL))/2 when v_p ≥ A²/J, else 4 (L/(2J))^(1/3).
    """
    if V * J >= A * A:
        if L >= V * (V / A + A / J):
            return L / V + V / A + A / J
    elif L >= 2.0 * V * np.sqrt(V / J):
        return L / V + 2.0 * np.sqrt(V / J)
    peak = (-A * A / J + np.sqrt(A**4 / J**2 + 4.0 * A * L)) / 2.0
    if peak >= A * A / J:
        return 2.0 * (peak / A + A / J)
    return 4.0 * (L / (2.0 * J)) ** (1.0 / 3.0)


def _exact_optimum(d, V, A, J, upper: int) -> float:
    """The least duration N·DT [s] of a feasible stream (:func:`_feasible`), by bisection below ``upper``.

    From below, the continuous optimum of σ within the tightest joint's limits
    (:func:`_jerk_limited`), less 3 steps (the stream's differences are not the continuous
    derivatives).
    """
    s, moving = np.abs(d), np.abs(d) > 0
    scaled = [np.min(x[moving] / s[moving]) for x in (V, A, J)]
    lower = max(2, int(_jerk_limited(1.0, *scaled) / DT) - 3)
    assert _feasible(upper, d, V, A, J), "the upper end must be feasible"
    assert not _feasible(lower, d, V, A, J), "the lower end must be infeasible"
    while upper - lower > 1:
        mid = (lower + upper) // 2
        if _feasible(mid, d, V, A, J):
            upper = mid
        else:
            lower = mid
    return upper * DT


def _acceleration_only(d, V, A) -> float:
    """The acceleration-limited optimum [s] of the line: a trapezoid or a triangle in σ ∈ [0, 1]."""
    s = np.abs(d)
    v, a = np.min(V[s > 0] / s[s > 0]), np.min(A[s > 0] / s[s > 0])
    return 1.0 / v + v / a if 1.0 >= v * v / a else 2.0 * np.sqrt(1.0 / a)


def _check(d, V, A, J):
    W = np.vstack([np.zeros(len(d)), d])
    timed = retime(W, v_max=V, a_max=A, j_max=J, dt=DT)
    optimum = _exact_optimum(d, V, A, J, upper=len(timed.t) - 1)
    tau = float(np.max(A / J))
    assert optimum <= timed.duration + 1e-12  # never faster than the exact optimum
    # the 1 % of TOPP-RA's acceleration limits below A, a window 2.04 max(A/J) where the
    # optimum's ramps at rest take A/J, the velocity margin, and the average and hold (4 dt)
    assert timed.duration <= 1.015 * optimum + 3.0 * tau + 12 * DT, (timed.duration, optimum, tau)
    return timed.duration, optimum, _acceleration_only(d, V, A)


@pytest.mark.parametrize("ramp", [2e-3, 8e-3, 41e-3])
def test_a_line_against_its_exact_jerk_limited_optimum(ramp):
    """At the FR3's A / J the exact optimum is 1.003 × the acceleration-only one, at 8 ms 1.01, at 41 ms 1.07.

    So the 1.10 bound is retime's to meet there: within it at 2 ms, beyond it at 41 ms (1.16).
    Over the exact optimum, retime's line took 1.035 at 8 ms and 1.149 at 41 ms with the
    velocity margin 0.3 A² / J (12 % of V = 1 rad/s on the whole cruise at 41 ms); with the
    band kept by TOPP-RA and a margin of 0.05 A² / J, 1.021 and 1.094.
    """
    d = np.random.default_rng(5).normal(scale=0.5, size=7)
    A = np.full(7, 10.0)
    ours, optimum, fastest = _check(d, FR3_V, A, A / ramp)
    if ramp == 2e-3:
        assert optimum <= 1.005 * fastest and ours <= 1.02 * optimum and ours <= 1.10 * fastest
    elif ramp == 8e-3:
        assert optimum <= 1.02 * fastest and ours <= 1.025 * optimum
    else:
        assert 1.05 * fastest <= optimum <= 1.10 * fastest  # inherent: 7 %; what exceeds 1.10 is ours
        assert 1.10 * fastest < ours <= 1.11 * optimum


@pytest.mark.slow
@derandomized(10)
@given(
    data=st.data(),
    ramp=st.sampled_from([1e-3, 2e-3, 8e-3, 41e-3, 0.1]),
)
def test_lines_against_their_exact_optimum(data, ramp):
    """Random lines, per-joint limits: not below the exact optimum, within 1.5 % + 3 max(A/J) + 12 dt."""
    n = data.draw(st.integers(1, 7))
    d = np.array(data.draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n)))
    if not np.any(np.abs(d) > 0.05):
        d[0] = 0.5
    V = np.array(data.draw(st.lists(st.floats(0.5, 3.0), min_size=n, max_size=n)))
    A = np.array(data.draw(st.lists(st.floats(2.0, 20.0), min_size=n, max_size=n)))
    J = A / (ramp * np.array(data.draw(st.lists(st.floats(0.5, 1.0), min_size=n, max_size=n))))
    _check(d, V, A, J)
