"""The line search's stacked rows (planner.trajopt.hand_newton._Problem.stacked_rows).

Truth: central differences of the rows' values along random directions in the variables (their
Jacobian), and :meth:`_Problem.evaluate_rows` (the same values and Jacobian, bit for bit: the
line search's projections, and so Newton's iterates, are unchanged by the stacking).
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_trajopt_hand_newton import Q0, QG, T, arm  # noqa: F401 (the ARMAR fixture)

from planner.trajopt import Via

# ruff: noqa: F811 (`arm`, the fixture imported above, is every function's first argument)


def _problem(arm, seed: int, end_free: bool = True):
    """Return (problem, C, s): hand, configuration (with a stop) and target rows, bounds active.

    Without ``end_free``, the end configuration QG fixed and no target row. The via times
    from 0.02: the first intervals' fixed control points (q0) are in the rows' windows too.
    """
    from planner.trajopt import hand_newton
    from planner.trajopt.hand_newton import Spline
    from planner.trajopt.transcription import Layout

    layout = Layout(arm.n, 12)
    functions = hand_newton._functions(arm, layout.intervals)
    if functions is None:
        pytest.skip("no compiled interval functions (PLANNER_COMPILE=0 or no compiler)")
    spline = Spline(layout, end_free=end_free)
    rng = np.random.default_rng(seed)
    path = Q0 + np.linspace(0.0, 1.0, layout.intervals + 3)[:, None] ** 2 * (QG - Q0)
    path = path + rng.uniform(-0.05, 0.05, path.shape)
    q_end = None if end_free else QG
    C = spline.control_points(spline.variables(path), Q0, q_end)
    s = np.sort(rng.uniform(0.02, 0.98, 3))
    via = (
        Via.hand(arm.position(QG), t=s[0] * T),
        Via.joint(QG, t=s[1] * T, stop=True),
        Via.hand(arm.position(Q0), t=s[2] * T),
    )
    target = arm.position(QG) if end_free else None
    pb = hand_newton._Problem(arm, spline, Q0, q_end, via, target, 1e-4, functions)
    bounds = hand_newton._Bounds(spline, np.zeros((1, 1)), np.zeros((1, 1)))
    V = bounds.values(C)
    bounds.lo, bounds.hi = V - 1.0, V + 1.0
    movable = np.nonzero(bounds.movable)[0]
    points = rng.choice(movable, size=3, replace=False)
    bounds.active = [(int(p), int(rng.integers(arm.n)), 1 if i % 2 else -1) for i, p in enumerate(points)]
    pb.bounds = bounds
    return pb, C, s


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**16), end_free=st.booleans())
def test_stacked_rows_are_the_rows_and_their_jacobian(arm, seed, end_free):
    pb, C, s = _problem(arm, seed, end_free)
    sp = pb.spline
    g, A = pb.stacked_rows(C, s)
    g_rows, rows, _ = pb.evaluate_rows(C, s, jacobian=True)
    assert g.shape == (pb.size + 3,) and A.shape == (g.size, sp.P * pb.n)
    assert np.array_equal(g, g_rows) and np.array_equal(A, np.vstack([r.A for r in rows]))
    # both from one scatter: against each group's Jacobian gathered from its window, to the bit
    assert np.array_equal(A, np.vstack([sp.gather(r.window, r.k) for r in rows]))
    c = sp.variables(C)
    eps = 1e-6
    for d in np.random.default_rng(seed).standard_normal((3, *c.shape)):
        plus = pb.stacked_rows(sp.control_points(c + eps * d, Q0, pb.q_end), s)[0]
        minus = pb.stacked_rows(sp.control_points(c - eps * d, Q0, pb.q_end), s)[0]
        fd = (plus - minus) / (2 * eps)
        assert np.allclose(A @ d.ravel(), fd, rtol=1e-6, atol=1e-7 * max(1.0, float(np.max(np.abs(fd)))))


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.floats(-0.05, 1.05), max_size=6),
    st.sampled_from([None, 0.999999, 1.0, 1.000001]),
    st.booleans(),
)
def test_ordered_is_the_gaps_of_zero_the_times_and_one(times, near, nan):
    """hand_newton._ordered against np.diff of (0, s, 1) ≥ MIN_GAP, at gaps of MIN_GAP (±1e-6) and NaN."""
    from planner.trajopt.hand_newton import _ordered
    from planner.trajopt.via import MIN_GAP

    s = np.sort(np.array(times, dtype=float))
    if near is not None and s.size > 1:
        s[1] = s[0] + near * MIN_GAP
    if nan and s.size:
        s[-1] = np.nan
    gaps = np.diff(np.concatenate([[0.0], s, [1.0]]))
    assert _ordered(s) == bool(np.all(gaps >= MIN_GAP))
