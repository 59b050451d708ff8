"""Newton's start through hand via points: the hand-space minimum jerk, tracked by IK.

(planner.trajopt.hand_newton._hand_path_start.)

Truths: Flash & Hogan's closed-form minimum-jerk quintics through the same points at the same
times (tests/test_trajopt_via.py's linear system) for the hand-space spline; the arm's own FK
(``arm.position``) and a central-difference Jacobian for the IK; the B-spline written out from
its basis (tests/test_trajopt_hand_newton.py) for the rows the start lies on.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_trajopt_hand_newton import Q0, QG, T, _bspline, arm  # noqa: F401 (the ARMAR fixture)
from test_trajopt_via import evaluate, flash_hogan

from planner.trajopt import Via
from planner.trajopt import hand_newton as HN
from planner.trajopt.transcription import Layout

# ruff: noqa: F811 (`arm`, the fixture imported above, is every function's first argument)


def _problem(arm, knots: int, vias, weight: float = 1e-4):
    """The Newton problem of a hand target (QG's hand position) through ``vias``, and its spline."""
    layout = Layout(arm.n, knots)
    spline = HN.Spline(layout, end_free=True)
    functions = HN._functions(arm, layout.intervals)
    if functions is None:
        pytest.skip("no compiled interval functions (PLANNER_COMPILE=0 or no compiler)")
    return HN._Problem(arm, spline, Q0, None, tuple(vias), arm.position(QG), weight, functions), spline


def _via_positions(arm, seed: int, m: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    qs = [Q0 + (QG - Q0) * (i + 1) / (m + 1) + rng.uniform(-0.1, 0.1, Q0.size) for i in range(m)]
    return [arm.position(q) for q in qs]


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), shift=st.floats(-0.05, 0.05))
def test_the_hand_spline_is_flash_and_hogans_minimum_jerk(arm, seed, shift):
    """Through 3 hand positions at given times, 161 knots: within 2e-4 m of the closed form (as the QP)."""
    positions = _via_positions(arm, seed)
    times = T * (np.arange(1, 4) / 4 + np.array([shift, -shift, shift]))
    vias = [Via.hand(p, t=t) for p, t in zip(positions, times, strict=True)]
    pb, spline = _problem(arm, 161, vias)
    p0, pT = arm.position(Q0), arm.position(QG)
    D = HN._hand_spline(pb, times / T, p0, pT)
    s = np.linspace(0.0, 1.0, 801)
    b, C = flash_hogan(p0, pT, positions, times)
    assert np.max(np.abs(_bspline(D, s) - evaluate(b, C, s * T))) <= 2e-4
    # exactly through the via points, at rest at both ends
    np.testing.assert_allclose(_bspline(D, times / T), np.array(positions), atol=1e-12)
    np.testing.assert_allclose(D[:3], np.tile(p0, (3, 1)), atol=1e-13)
    np.testing.assert_allclose(D[-3:], np.tile(pT, (3, 1)), atol=1e-13)


def _jacobian(arm, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """∂p/∂q (3, n) by central differences of the arm's FK."""
    columns = []
    for j in range(q.size):
        e = np.zeros(q.size)
        e[j] = step
        columns.append((arm.position(q + e) - arm.position(q - e)) / (2 * step))
    return np.column_stack(columns)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), reach=st.floats(0.0, 0.03))
def test_the_nearest_ik_reaches_each_point_with_the_least_move(arm, seed, reach):
    """p(Q_i) = D_i by the arm's FK, and Q_i − R_i normal to the self-motion at Q_i (the least move)."""
    rng = np.random.default_rng(seed)
    pb, spline = _problem(arm, 12, [Via.hand(arm.position(Q0), t=1.0)])
    R = Q0 + rng.uniform(-0.3, 0.3, (spline.layout.intervals + 3, arm.n))
    direction = rng.normal(size=(len(R), 3))
    D = (
        np.array([arm.position(r) for r in R])
        + reach * direction / np.linalg.norm(direction, axis=1)[:, None]
    )
    Q = HN._nearest_ik(pb, D, R)
    assert Q is not None
    for q, d, r in zip(Q, D, R, strict=True):
        assert np.max(np.abs(arm.position(q) - d)) <= 1e-10
        J = _jacobian(arm, q)
        # the Lagrange condition of min ‖q − r‖² s.t. p(q) = d: q − r in the row space of J
        move = q - r
        normal = J.T @ np.linalg.lstsq(J.T, move, rcond=None)[0]
        assert np.linalg.norm(move - normal) <= 1e-6 * max(1.0, np.linalg.norm(move))


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("given_times", [True, False])
def test_the_start_lies_on_the_rows_within_the_limits_below_the_joint_cost_start(arm, seed, given_times):
    """The benchmark's 5 hand positions at 50 knots: on every row, within the bounds, a lower cost.

    The joint-cost start is the optimum min_jerk hands Newton (the reduced joint-cost problem),
    taken from its call; the rows are checked by the B-spline written out here and the arm's FK.
    """
    from planner.trajopt import min_jerk

    if HN._functions(arm, Layout(arm.n, 50).intervals) is None:
        pytest.skip("no compiled interval functions (PLANNER_COMPILE=0 or no compiler): no Newton run")
    positions = _via_positions(arm, seed, m=5)
    times = T * np.arange(1, 6) / 6
    vias = [Via.hand(p, t=t if given_times else None) for p, t in zip(positions, times, strict=True)]
    seen = {}
    original = HN._hand_path_start

    def spy(pb, C, s):
        out = original(pb, C, s)
        seen.update(pb=pb, joint=C, s=s, start=out)
        return out

    HN._hand_path_start = spy
    try:
        traj = min_jerk(
            arm, Q0, target=arm.position(QG), duration=T, knots=50, cost="hand", v_max=None, via=vias
        )
    finally:
        HN._hand_path_start = original
    pb, start, s = seen["pb"], seen["start"], seen["s"]
    assert start is not None and traj.info["solver"] == "newton"
    hand = np.array([arm.position(q) for q in _bspline(start, s)])
    np.testing.assert_allclose(hand, np.array(positions), atol=1e-11)
    end = _bspline(start, np.array([1.0]))[0]
    np.testing.assert_allclose(arm.position(end), arm.position(QG), atol=1e-11)
    # within the joint limits at every time (the convex hull of the Bézier points: dense samples here)
    q = _bspline(start, np.linspace(0.0, 1.0, 2001))
    assert np.all(q >= arm.lower) and np.all(q <= arm.upper)
    assert pb.cost(start) < pb.cost(seen["joint"])
