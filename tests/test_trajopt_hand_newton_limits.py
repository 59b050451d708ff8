"""The hand cost by Newton's method with joint limits active (planner.trajopt.hand_newton's active set).

Where the optimum rests on a joint limit (the hand cost is flat along the self-motion and the
elbow drifts to it: common at the default joint weight w = 1e-4), Newton's system holds the
active Bézier-point bounds as equality rows. Truth: the whole transcription NLP solved by IPOPT
(the path Newton replaces, bounds and all): the same cost (1e-6 relative), the same motion, and
the motion within 1e-6 rad of a limit, as IPOPT's (its bounds are on the Bézier points: the
cubic comes within ~5e-8 rad).
"""

import sys

import numpy as np
import pytest
from test_trajopt_hand_newton import Q0, QG, T, arm  # noqa: F401 (the ARMAR fixture)

from planner.trajopt import Via, min_jerk

# ruff: noqa: F811 (`arm`, the fixture imported above, is every function's first argument)

MIN_JERK = sys.modules["planner.trajopt.min_jerk"]


def _hand_vias(arm, m: int, seed: int, given: bool) -> list[Via]:
    """Return m hand positions of configurations near the path Q0 → QG (±0.1 rad), at T i/(m + 1) if given."""
    rng = np.random.default_rng(seed)
    qs = [Q0 + (QG - Q0) * (i + 1) / (m + 1) + rng.uniform(-0.1, 0.1, Q0.size) for i in range(m)]
    times = T * np.arange(1, m + 1) / (m + 1)
    return [Via.hand(arm.position(q), t=t if given else None) for q, t in zip(qs, times, strict=True)]


def _limit_distance(arm, traj) -> float:
    """Return min over dense samples and joints of the distance [rad] to a joint limit."""
    q = traj.at(np.linspace(0.0, T, 2001))[0]
    return float(np.min(np.minimum(q - arm.lower, arm.upper - q)))


def _against_the_whole_nlp(arm, monkeypatch, kwargs):
    fast = min_jerk(arm, Q0, **kwargs)
    assert fast.info["solver"] == "newton" and fast.info["kkt_residual"] <= 1e-7
    with monkeypatch.context() as patch:
        patch.setattr(MIN_JERK, "_solve_newton", lambda *args, **kw: None)
        whole = min_jerk(arm, Q0, **kwargs)
    assert whole.info["solver"] == "ipopt"
    # the case is one with a limit active: the whole NLP's optimum rests on it (IPOPT's tolerance)
    assert _limit_distance(arm, whole) <= 1e-6
    # Newton's on it too (a Bézier point on its bound: the cubic within 1e-7 of the limit)
    assert 0.0 <= _limit_distance(arm, fast) <= 1e-6
    assert fast.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-6)
    np.testing.assert_allclose(fast.q, whole.q, atol=1e-4)
    got = np.array([rec["t"] for rec in fast.info["via"]])
    np.testing.assert_allclose(got, [rec["t"] for rec in whole.info["via"]], atol=1e-5)
    for rec in fast.info["via"]:
        assert rec["error"] <= 1e-9
    assert fast.info["target_error"] <= 1e-9
    return fast, whole


def test_a_limit_active_at_a_large_weight_equals_the_whole_nlp(arm, monkeypatch):
    """Seed 31 at 20 knots, w = 1e-2: the optimum rests on a joint limit (formerly declined)."""
    via = _hand_vias(arm, 3, seed=31, given=True)
    kwargs = dict(
        target=arm.position(QG), duration=T, knots=20, cost="hand", joint_weight=1e-2, v_max=None, via=via
    )
    _against_the_whole_nlp(arm, monkeypatch, kwargs)


def test_five_hand_positions_at_the_default_weight_equal_the_whole_nlp(arm, monkeypatch):
    """The benchmark's case: 5 hand positions at given times, w = 1e-4, 50 knots; a limit active."""
    via = _hand_vias(arm, 5, seed=0, given=True)
    kwargs = dict(target=arm.position(QG), duration=T, knots=50, cost="hand", v_max=None, via=via)
    fast, _ = _against_the_whole_nlp(arm, monkeypatch, kwargs)
    # the active knot bound's multiplier: nonzero, of the sign of the limit its knot is on
    lam = np.array(fast.info["multipliers"]["q"])
    assert np.any(lam != 0.0)
    for k, j in zip(*np.nonzero(lam), strict=True):
        q = fast.q[k, j]
        upper = arm.upper[j] - q <= 1e-8
        assert upper or q - arm.lower[j] <= 1e-8
        assert (lam[k, j] > 0) == upper


def test_five_hand_positions_at_free_times_at_the_default_weight_equal_the_whole_nlp(arm, monkeypatch):
    """The benchmark's case at free times, w = 1e-4: Newton (times, active set: one run) = IPOPT's search.

    Formerly declined at its first step: the Schur system's free-time block is ~10¹³ times its
    rows' block, and unequilibrated its pivots read as dependent rows.
    """
    via = _hand_vias(arm, 5, seed=0, given=False)
    kwargs = dict(target=arm.position(QG), duration=T, knots=50, cost="hand", v_max=None, via=via)
    fast, whole = _against_the_whole_nlp(arm, monkeypatch, kwargs)
    assert fast.info["kkt_residual"] <= 1e-7 and whole.info["via_solves"] > 1  # IPOPT: a search over solves


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 31, 32])
@pytest.mark.parametrize("given", [True, False])
def test_the_limit_family_equals_the_whole_nlp_or_declines(arm, monkeypatch, seed, given):
    """Hand positions at w = 1e-4: Newton's answer has the whole NLP's cost or below; else IPOPT's.

    Seed 1 is the benchmark's second via set (benchmarks/trajopt.py --via --seeds). From the
    joint-cost optimum Newton's run ended above IPOPT's optimum on seed 1 (given: 963.246
    against 962.901; free: 577.097 against 576.673) and seed 31 (given: 815.900 against
    815.819), another local optimum; from the hand-path start (hand_newton._hand_path_start)
    it reaches IPOPT's.
    """
    via = _hand_vias(arm, 5, seed=seed, given=given)
    kwargs = dict(target=arm.position(QG), duration=T, knots=50, cost="hand", v_max=None, via=via)
    fast = min_jerk(arm, Q0, **kwargs)
    with monkeypatch.context() as patch:
        patch.setattr(MIN_JERK, "_solve_newton", lambda *args, **kw: None)
        whole = min_jerk(arm, Q0, **kwargs)
    assert fast.info["cost"] <= whole.info["cost"] * (1 + 1e-6)  # or a lower local optimum, feasible:
    assert _limit_distance(arm, fast) >= 0.0 and all(rec["error"] <= 1e-9 for rec in fast.info["via"])
    if fast.info["solver"] == "newton":
        assert fast.info["kkt_residual"] <= 1e-7 and _limit_distance(arm, fast) >= 0.0


def test_the_step_qp_is_the_dense_qp(arm):
    """A step's QP over the Bézier-point bounds (hand_newton's active set) against daqp on the same dense QP.

    minimize ½ dᵀHd + ∇fᵀd subject to the hand rows' linearization A d = −g and
    lo ≤ b(C + d) ≤ hi, with bounds 0.01 or 1 rad from the start's points (several bind)
    and H the Gauss–Newton Hessian: a convex QP, so one minimizer, here assembled densely.
    """
    from qpsolvers import solve_qp
    from scipy.linalg import cholesky_banded

    from planner.trajopt import hand_newton
    from planner.trajopt.hand_newton import Spline
    from planner.trajopt.transcription import Layout, Solution

    layout = Layout(arm.n, 12)
    functions = hand_newton._functions(arm, layout.intervals)
    if functions is None:
        pytest.skip("no compiled interval functions (PLANNER_COMPILE=0 or no compiler)")
    spline = Spline(layout, end_free=True)
    rng = np.random.default_rng(7)
    s = np.array([0.3, 0.6])
    # a start on the rows (the QP from d = 0 feasible, as in Newton's run): the vias its own hand positions
    path = Q0 + np.linspace(0.0, 1.0, layout.intervals + 3)[:, None] ** 2 * (QG - Q0)
    C = spline.control_points(spline.variables(path), Q0, None)
    sol = Solution.from_normalized(layout, spline.knots(C), 1.0)
    via = tuple(Via.hand(arm.position(sol.sample(np.array([t]))[0][0]), t=t * T) for t in s)
    pb = hand_newton._Problem(
        arm, spline, Q0, None, via, arm.position(sol.sample(np.array([1.0]))[0][0]), 1e-4, functions
    )
    bounds = hand_newton._Bounds(spline, np.zeros((1, 1)), np.zeros((1, 1)))
    V0 = bounds.values(C)  # the start's Bézier points: bounds 0.01 or 1 rad away on either side
    bounds.lo = V0 - rng.choice([0.01, 1.0], size=V0.shape)
    bounds.hi = V0 + rng.choice([0.01, 1.0], size=V0.shape)
    pb.bounds = bounds
    _, grad_C, Y = pb.gradient(C)
    grad = (spline.E.T @ grad_C).ravel()
    g, rows, _ = pb.evaluate_rows(C, s, jacobian=True)
    ab = spline.band(pb.gauss_newton_blocks(Y))
    factor = cholesky_banded(ab, lower=True)
    P, n = spline.P, arm.n
    found = hand_newton._qp_step(
        pb, C, factor, rows, np.zeros((g.size, 0)), (np.zeros((P * n, 0)), np.zeros((0, 0))), grad
    )
    assert found is not None
    d, _, _, _ = found
    assert len(bounds.active) >= 3  # bounds bind
    # the same QP, dense: H from its band, the bound rows b(C + d) = b(C) + M d
    H = np.zeros((P * n, P * n))
    for i in range(ab.shape[0]):
        H[np.arange(i, P * n), np.arange(P * n - i)] = ab[i, : P * n - i]
    H = H + np.tril(H, -1).T
    A = np.vstack([r.A for r in rows])
    movable = np.nonzero(bounds.movable)[0]
    M = np.zeros((movable.size * n, P * n))
    for row, (p, j) in enumerate((p, j) for p in movable for j in range(n)):
        M[row, j::n] = bounds.coefficient_matrix[p]
    lo, hi, V = (b[movable].ravel() for b in (bounds.lo, bounds.hi, V0))
    dense = solve_qp(H, grad, np.vstack([M, -M]), np.r_[hi - V, V - lo], A, -g, solver="daqp")
    assert dense is not None
    np.testing.assert_allclose(d, dense, atol=1e-7 * max(1.0, float(np.max(np.abs(dense)))))
    assert np.all(M @ d <= hi - V + 1e-12) and np.all(M @ d >= lo - V - 1e-12)
