"""The hand cost through via points by Newton's method in B-spline coordinates (planner.trajopt.hand_newton).

Truths: the uniform cubic B-spline written out here (its basis polynomials, not the module's
matrix) against the transcription's piecewise cubic; a dense assembly of the Hessian written
here against the banded one; and the whole transcription NLP solved by IPOPT (the path Newton
replaces, with its own time search for free times): the same cost (1e-6 relative, in fact
~1e-9), motion and times; the answer's stationarity by the whole NLP's own oracle (a central
difference of its cost along directions that keep every row, to second order).
"""

import sys

import numpy as np
import pytest

import planner as pl
from planner.trajopt import Via, min_jerk
from planner.trajopt.hand_newton import Spline
from planner.trajopt.transcription import Layout, Solution

MIN_JERK = sys.modules["planner.trajopt.min_jerk"]
Q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
QG = np.array([0.5, 0.1, -0.8, 0.9, 1.5, -0.1, 0.2])
T = 2.0


@pytest.fixture(scope="module")
def arm():
    return pl.robots.armar7()


def _configurations(m: int, seed: int) -> list[np.ndarray]:
    """Return m configurations near the straight path from Q0 to QG (±0.1 rad)."""
    rng = np.random.default_rng(seed)
    return [Q0 + (QG - Q0) * (i + 1) / (m + 1) + rng.uniform(-0.1, 0.1, Q0.size) for i in range(m)]


def _whole_nlp(monkeypatch):
    """Make min_jerk skip Newton's method (the whole transcription NLP by IPOPT, as before it)."""
    monkeypatch.setattr(MIN_JERK, "_solve_newton", lambda *args, **kwargs: None)


def _bspline(C: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The uniform cubic B-spline of control points C (N + 3, n) at normalized times s, from its basis."""
    N = C.shape[0] - 3
    k = np.minimum(np.floor(s * N).astype(int), N - 1)
    u = s * N - k
    basis = [(1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1, u**3]
    basis = np.stack(basis, axis=1) / 6
    return np.einsum("ta,tan->tn", basis, np.stack([C[k + a] for a in range(4)], axis=1))


def test_the_transcription_is_a_uniform_cubic_bspline():
    rng = np.random.default_rng(3)
    layout = Layout(3, 12)
    spline = Spline(layout, end_free=True)
    C = rng.normal(size=(layout.intervals + 3, 3))
    x = spline.knots(C)
    # the knot states obey the transcription's dynamics (the cubic of each interval, exactly)
    Q, V, A, U = layout.split(x)
    h = layout.h
    np.testing.assert_allclose(Q[1:], Q[:-1] + h * V[:-1] + h**2 / 2 * A[:-1] + h**3 / 6 * U, atol=1e-9)
    np.testing.assert_allclose(A[1:], A[:-1] + h * U, atol=1e-6)
    s = np.linspace(0.0, 1.0, 97)
    sol = Solution.from_normalized(layout, x, 1.0)
    np.testing.assert_allclose(sol.sample(s)[0], _bspline(C, s), atol=1e-12)
    np.testing.assert_allclose(spline.from_knots(x), C, atol=1e-9)
    # rest at q0 is three equal control points: position q0, speed and acceleration 0
    q0, q1 = rng.normal(size=3), rng.normal(size=3)
    D = spline.control_points(rng.normal(size=(spline.P, 3)), q0, None)
    Q, V, A, _ = layout.split(spline.knots(D))
    np.testing.assert_allclose(Q[0], q0, atol=1e-15)
    assert np.all(V[0] == 0) and np.all(A[0] == 0) and np.all(V[-1] == 0) and np.all(A[-1] == 0)
    fixed = Spline(layout, end_free=False)
    Q, _, _, _ = layout.split(fixed.knots(fixed.control_points(rng.normal(size=(fixed.P, 3)), q0, q1)))
    np.testing.assert_allclose(Q[-1], q1, atol=1e-15)


@pytest.mark.parametrize("end_free", [True, False])
def test_the_banded_hessian_is_the_dense_one(end_free):
    rng = np.random.default_rng(4)
    n, layout = 2, Layout(2, 9)
    spline = Spline(layout, end_free=end_free)
    N, P = layout.intervals, spline.P
    blocks = rng.normal(size=(N, 4 * n, 4 * n))
    blocks = (blocks + blocks.transpose(0, 2, 1)).reshape(N, 4, n, 4, n)
    # dense: H_C = Σ_k (its window's block), then the variables' map c ↦ C (fixed rows dropped,
    # the end's three rows one variable)
    H = np.zeros((N + 3, n, N + 3, n))
    for k in range(N):
        H[k : k + 4, :, k : k + 4, :] += blocks[k]
    E = np.zeros((N + 3, P))
    for row in range(3, N + 3):
        col = min(row, N) - 3
        if col < P and (end_free or row < N):
            E[row, col] = 1.0
    En = np.kron(E, np.eye(n))
    dense = En.T @ H.reshape((N + 3) * n, -1) @ En
    band = spline.band(blocks)
    rebuilt = np.zeros_like(dense)
    for d in range(band.shape[0]):
        idx = np.arange(P * n - d)
        rebuilt[idx + d, idx] = band[d, : P * n - d]
    rebuilt = rebuilt + np.tril(rebuilt, -1).T
    np.testing.assert_allclose(rebuilt, dense, atol=1e-12)
    assert np.all(dense[np.abs(np.subtract.outer(np.arange(P * n), np.arange(P * n))) >= 4 * n] == 0)


def _stationary_along_the_rows(arm, traj, via, target):
    """Central differences of the whole NLP's cost along curves that keep every row: ≈ 0."""
    from planner.trajopt.nlp import hand_nlp

    layout = Layout(arm.n, traj.info["knots"])
    nlp, _ = hand_nlp(arm, layout, "hand", "position")
    p = nlp.parameters(traj.info["joint_weight"], target)
    spline = Spline(layout, end_free=True)
    sol = traj.cubic
    x = layout.stack(sol.q, sol.qd * T, sol.qdd * T**2, sol.jerk * T**3)
    C = spline.from_knots(x)
    times = [rec["t"] / T for rec in traj.info["via"]]
    rng = np.random.default_rng(5)
    scale = nlp.evaluate(x, p)[0]
    for _ in range(3):
        # a direction moving control points away from every via's interval and the end's
        D = rng.normal(size=C.shape)
        D[:3] = 0.0
        D[layout.intervals - 3 :] = 0.0
        for t in times:
            k = int(t * layout.intervals)
            D[max(k - 1, 0) : k + 5] = 0.0
        e = 1e-4
        f = [nlp.evaluate(spline.knots(C + d * e * D), p)[0] for d in (-1.0, 0.0, 1.0)]
        # first order 0 at a stationary point: |f(+e) − f(−e)| / 2e tiny against the curvature
        assert abs(f[2] - f[0]) / (2 * e) <= 1e-6 * scale
        assert f[0] + f[2] - 2 * f[1] >= 0.0  # and no descent to second order
    for rec, v in zip(traj.info["via"], via, strict=True):
        assert np.linalg.norm(arm.position(traj.at(rec["t"])[0]) - v.value) <= 1e-9


@pytest.mark.parametrize("given", [True, False])
def test_newton_equals_the_whole_nlp(arm, monkeypatch, given):
    qs = _configurations(3, seed=32)
    times = T * np.arange(1, 4) / 4
    via = [Via.hand(arm.position(q), t=t if given else None) for q, t in zip(qs, times, strict=True)]
    target = arm.position(QG)
    kwargs = dict(target=target, duration=T, knots=20, cost="hand", joint_weight=1e-2, v_max=None, via=via)
    fast = min_jerk(arm, Q0, **kwargs)
    assert fast.info["solver"] == "newton" and fast.info["kkt_residual"] <= 1e-7
    assert fast.info["via_solves"] == 1
    _stationary_along_the_rows(arm, fast, via, target)
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, Q0, **kwargs)
    assert whole.info["solver"] == "ipopt"
    assert fast.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-6)
    assert fast.info["hand_jerk"] == pytest.approx(whole.info["hand_jerk"], rel=1e-6)
    np.testing.assert_allclose(fast.q, whole.q, atol=1e-5)
    got = np.array([rec["t"] for rec in fast.info["via"]])
    np.testing.assert_allclose(got, [rec["t"] for rec in whole.info["via"]], atol=1e-6)
    assert fast.info["target_error"] <= 1e-9


def test_configurations_and_a_stop_with_the_hand_cost_equal_the_whole_nlp(arm, monkeypatch):
    qs = _configurations(3, seed=32)
    times = T * np.arange(1, 4) / 4
    via = [
        Via.joint(qs[0], t=times[0]),
        Via.hand(arm.position(qs[1]), t=times[1], stop=True),
        Via.joint(qs[2], t=times[2]),
    ]
    kwargs = dict(q_goal=QG, duration=T, knots=20, cost="hand", joint_weight=1e-2, v_max=None, via=via)
    fast = min_jerk(arm, Q0, **kwargs)
    assert fast.info["solver"] == "newton"
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, Q0, **kwargs)
    assert fast.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-6)
    np.testing.assert_allclose(fast.q, whole.q, atol=1e-5)
    stop = fast.info["via"][1]
    assert stop["speed"] <= 1e-9 and stop["acceleration"] <= 1e-9


def test_an_active_velocity_bound_leaves_it_to_the_whole_nlp(arm):
    qs = _configurations(2, seed=33)
    times = T * np.arange(1, 3) / 3
    via = [Via.hand(arm.position(q), t=t) for q, t in zip(qs, times, strict=True)]
    kwargs = dict(target=arm.position(QG), duration=T, knots=16, cost="hand", joint_weight=1e-2, via=via)
    free = min_jerk(arm, Q0, v_max=None, **kwargs)
    assert free.info["solver"] == "newton"
    v_max = 0.8 * float(np.max(np.abs(free.at(np.linspace(0, T, 401))[1])))
    bound = min_jerk(arm, Q0, v_max=v_max, **kwargs)
    assert bound.info["solver"] == "ipopt" and bound.info["velocity_ratio"] <= 1.0
    assert bound.info["cost"] > free.info["cost"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(40, 46))
@pytest.mark.parametrize("given", [True, False])
def test_newton_equals_the_whole_nlp_on_more_via_sets(arm, monkeypatch, seed, given):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 6))
    qs = _configurations(m, seed=seed)
    times = T * np.arange(1, m + 1) / (m + 1)
    via = [Via.hand(arm.position(q), t=t if given else None) for q, t in zip(qs, times, strict=True)]
    kwargs = dict(
        target=arm.position(QG), duration=T, knots=50, cost="hand", joint_weight=1e-2, v_max=None, via=via
    )
    fast = min_jerk(arm, Q0, **kwargs)
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, Q0, **kwargs)
    if fast.info["solver"] == "newton":
        assert fast.info["kkt_residual"] <= 1e-7
    assert fast.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-6)
    np.testing.assert_allclose(fast.q, whole.q, atol=1e-5)


def _problem(arm, knots: int, weight: float):
    """The Newton run's cost oracle for a hand target through one hand via (the module's _Problem)."""
    from planner.trajopt import hand_newton

    layout = Layout(arm.n, knots)
    functions = hand_newton._functions(arm, layout.intervals)
    if functions is None:
        pytest.skip("no compiled interval functions (PLANNER_COMPILE=0 or no compiler)")
    spline = Spline(layout, end_free=True)
    via = (Via.hand(arm.position(QG), t=1.0),)
    return hand_newton._Problem(arm, spline, Q0, None, via, arm.position(QG), weight, functions)


def test_the_gauss_newton_hessian_is_the_exact_one_at_zero_residual(arm):
    """At rest pieces (q' = q'' = u = 0) the hand jerk is 0: the exact Hessian is its JᵀJ part."""
    pb = _problem(arm, 8, 1e-4)
    rng = np.random.default_rng(11)
    N, n = pb.spline.layout.intervals, arm.n
    Y = np.zeros((N, 4, n))
    Y[:, 0] = Q0 + rng.uniform(-0.3, 0.3, size=(N, n))
    exact = pb.hessian_blocks(Y)
    np.testing.assert_allclose(pb.gauss_newton_blocks(Y), exact, atol=1e-9 * np.abs(exact).max())
    # away from rest: positive semi-definite per interval (the exact one is not, in general),
    # and the exact one less it is the residuals' curvature, which vanishes with the residuals
    Y[:, 1:] = rng.normal(size=(N, 3, n))
    gn = pb.gauss_newton_blocks(Y).reshape(N, 4 * n, 4 * n)
    assert np.all(np.linalg.eigvalsh(gn) >= -1e-9 * np.abs(gn).max())
    gaps = []
    for scale in (1e-2, 1e-3):
        Z = Y.copy()
        Z[:, 1:] *= scale
        gaps.append(np.abs(pb.hessian_blocks(Z) - pb.gauss_newton_blocks(Z)).max())
    assert gaps[1] <= 0.2 * gaps[0]  # linear in the residuals (which scale with the rates)


@pytest.mark.parametrize("end", ["target", "q_goal"])
def test_configurations_at_the_default_weight_equal_the_whole_nlp(arm, monkeypatch, end):
    """At the default weight 1e-4 the joint-cost start is far from convex: Gauss–Newton steps, then Newton."""
    qs = _configurations(3, seed=32)
    times = T * np.arange(1, 4) / 4
    via = [Via.joint(q, t=t) for q, t in zip(qs, times, strict=True)]
    goal = {"target": arm.position(QG)} if end == "target" else {"q_goal": QG}
    kwargs = dict(goal, duration=T, knots=20, cost="hand", v_max=None, via=via)
    fast = _newton_through_configurations_equals_the_whole_nlp(arm, monkeypatch, qs, kwargs)
    assert fast.info["joint_weight"] == 1e-4


def _newton_through_configurations_equals_the_whole_nlp(arm, monkeypatch, qs, kwargs):
    """Return Newton's answer, checked against IPOPT on the whole NLP (cost, motion, each via)."""
    fast = min_jerk(arm, Q0, **kwargs)
    assert fast.info["solver"] == "newton" and fast.info["kkt_residual"] <= 1e-7
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, Q0, **kwargs)
    assert whole.info["solver"] == "ipopt"
    assert fast.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-6)
    np.testing.assert_allclose(fast.q, whole.q, atol=1e-5)
    for rec, q in zip(fast.info["via"], qs, strict=True):
        np.testing.assert_allclose(fast.at(rec["t"])[0], q, atol=1e-9)
    return fast


IIWA_Q0 = np.array([0.1, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
IIWA_QG = np.array([0.6, 0.3, 0.2, -1.5, 0.3, 0.5, 0.4])


def _family_case(name: str, seed: int, kind: str, weight: float):
    """(arm, q0, min_jerk keywords) of one case: 3 via points near the straight path (±0.1 rad)."""
    arm = pl.robots.armar7() if name == "armar7" else pl.robots.iiwa7()
    q0, qg = (Q0, QG) if name == "armar7" else (IIWA_Q0, IIWA_QG)
    rng = np.random.default_rng(seed)
    qs = [q0 + (qg - q0) * (i + 1) / 4 + rng.uniform(-0.1, 0.1, q0.size) for i in range(3)]
    times = T * np.arange(1, 4) / 4
    if kind == "configurations":
        via = [Via.joint(q, t=t) for q, t in zip(qs, times, strict=True)]
    else:
        via = [
            Via.hand(arm.position(q), t=t if kind == "given" else None)
            for q, t in zip(qs, times, strict=True)
        ]
    kwargs = dict(target=arm.position(qg), duration=T, knots=20, cost="hand", joint_weight=weight, v_max=None)
    return arm, q0, dict(kwargs, via=via)


def test_the_iiwa_at_the_default_weight_equals_the_whole_nlp(monkeypatch):
    """A second arm (its hand position independent of the last joint: sparse cost derivatives)."""
    arm, q0, kwargs = _family_case("iiwa7", 0, "configurations", 1e-4)
    fast = min_jerk(arm, q0, **kwargs)
    assert fast.info["solver"] == "newton" and fast.info["kkt_residual"] <= 1e-7
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, q0, **kwargs)
    assert fast.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-6)
    np.testing.assert_allclose(fast.q, whole.q, atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("weight", [1e-5, 1e-4, 1e-3, 1e-2])
@pytest.mark.parametrize("kind", ["configurations", "given", "free"])
@pytest.mark.parametrize("name", ["armar7", "iiwa7"])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_weight_family_equals_the_whole_nlp(request, monkeypatch, name, kind, weight, seed):
    """Whichever path solves (Newton, or the whole NLP where Newton declines): the whole NLP's optimum.

    w = 1e-5 is below Newton's MIN_WEIGHT (there it reached a higher local optimum in 2 of
    these 16 cases): the whole NLP solves.
    """
    if (name, seed, kind, weight) == ("iiwa7", 1, "free", 1e-4):
        request.applymarker(
            pytest.mark.xfail(
                strict=True,
                reason="Newton's run (free times, the active set on the limits) ends at a KKT point "
                "1.9e-3 above the whole NLP's optimum (34.981 against 34.915): another local optimum",
            )
        )
    arm, q0, kwargs = _family_case(name, seed, kind, weight)
    fast = min_jerk(arm, q0, **kwargs)
    assert (fast.info["solver"] == "newton") <= (weight >= 1e-4)
    if fast.info["solver"] == "newton":
        assert fast.info["kkt_residual"] <= 1e-7
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, q0, **kwargs)
    _no_worse_than_the_whole_nlp(arm, fast, whole)


def _no_worse_than_the_whole_nlp(arm, fast, whole):
    """The whole NLP's cost (1e-6 relative), or below it: a lower local optimum, feasible.

    With joint limits active Newton's active set may end at a lower optimum than IPOPT's
    (with free times it did: armar7, seed 0, w = 1e-4, 3.8e-4 below, and IPOPT at Newton's
    times too; a higher one is a known defect, iiwa7, seed 1, free times, w = 1e-4: a strict
    xfail); a lower one is held to the limits by dense sampling and the via points.
    """
    assert fast.info["cost"] <= whole.info["cost"] * (1 + 1e-6)
    if fast.info["cost"] < whole.info["cost"] * (1 - 1e-6):
        q = fast.at(np.linspace(0.0, fast.duration, 2001))[0]
        assert np.all(q >= arm.lower) and np.all(q <= arm.upper)
        assert all(rec["error"] <= 1e-9 for rec in fast.info["via"])
        assert fast.info["target_error"] <= 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_the_benchmarks_configurations_at_the_default_weight_equal_the_whole_nlp(arm, monkeypatch, seed):
    """The via sets of benchmarks/trajopt.py --via --seeds 6: 5 configurations, 50 knots, w = 1e-4.

    Through configurations the line search's trial points are IK-corrected (the hand positions
    of the control points brought to their linearization's, hand_newton._line_search): the
    whole NLP's optimum, every configuration reached at its time.
    """
    qs = _configurations(5, seed)
    times = T * np.arange(1, 6) / 6
    via = [Via.joint(q, t=t) for q, t in zip(qs, times, strict=True)]
    kwargs = dict(target=arm.position(QG), duration=T, knots=50, cost="hand", v_max=None, via=via)
    fast = _newton_through_configurations_equals_the_whole_nlp(arm, monkeypatch, qs, kwargs)
    assert fast.info["target_error"] <= 1e-9
