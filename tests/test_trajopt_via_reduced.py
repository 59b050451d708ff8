"""The joint cost through hand via points on the via configurations (planner.trajopt.reduced).

Truths: the joint QP through the same configurations (an active-set backend, not the KKT
formula), finite differences of the reduced cost in the times, the whole transcription NLP
solved by IPOPT (the path the reduced one replaces), and Flash & Hogan's closed form: through
the returned configurations the motion is the closed form's, and each configuration is
optimal on its hand constraint (the jump of q⁽⁵⁾ there, the multiplier of the interpolation
condition, lies in the row space of the hand Jacobian).
"""

import sys

import numpy as np
import pytest
from scipy.linalg import null_space
from test_trajopt_via import DENSE, Q0, QG, T, evaluate, flash_hogan, via_points

from planner.trajopt import Via, min_jerk
from planner.trajopt.reduced import ReducedCost, reduced_nlp
from planner.trajopt.transcription import Layout

MIN_JERK = sys.modules["planner.trajopt.min_jerk"]


def _whole_nlp(monkeypatch):
    """Make min_jerk skip the reduced problem (the whole transcription NLP by IPOPT)."""

    def declined(*args, **kwargs):
        raise MIN_JERK._NotReduced

    monkeypatch.setattr(MIN_JERK, "_solve_reduced", declined)


@pytest.mark.parametrize("stop", [False, True])
def test_reduced_cost_is_the_qp_cost_through_the_configurations(arm, stop):
    vias, times = via_points(3, seed=21)
    layout = Layout(arm.n, 30)
    stops = [False, stop, False]
    cost = ReducedCost(layout, stops, times / T)
    V = cost.value(np.vstack([Q0, *vias, QG]))
    via = [Via.joint(v, t=t, stop=s) for v, t, s in zip(vias, times, stops, strict=True)]
    qp = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=30, cost="joint", v_max=None, via=via, solver="daqp")
    assert qp.info["kkt_joints"] == 0  # the backend, not the equality formula
    assert V / T**5 == pytest.approx(qp.info["cost"], rel=1e-9)
    Y = np.vstack([Q0, *vias, QG])
    assert np.sum(Y * (cost.M @ Y)) == pytest.approx(V, rel=1e-9)


def test_reduced_gradient_matches_finite_differences(arm):
    vias, times = via_points(4, seed=22)
    layout = Layout(arm.n, 40)
    Y = np.vstack([Q0, *vias, QG])
    for stops in ([False] * 4, [False, True, False, False]):
        s = times / T
        grad = ReducedCost(layout, stops, s).gradient(Y)
        for i in range(4):
            e = np.zeros(4)
            e[i] = 1e-6
            up, down = (ReducedCost(layout, stops, s + d * e).value(Y) for d in (1.0, -1.0))
            fd = (up - down) / 2e-6
            assert grad[i] == pytest.approx(fd, rel=1e-6, abs=1e-6 * np.max(np.abs(grad)))


@pytest.mark.parametrize("given, pose", [(True, False), (False, False), (True, True)])
def test_hand_vias_joint_cost_equal_the_whole_nlp(arm, monkeypatch, given, pose):
    vias, times = via_points(3, seed=23)
    via = [Via.hand(arm.position(v), t=t if given else None) for v, t in zip(vias, times, strict=True)]
    target = arm.fk(QG) if pose else arm.position(QG)
    kwargs = dict(target=target, duration=T, knots=30, cost="joint", v_max=None, via=via)
    reduced = min_jerk(arm, Q0, **kwargs)
    assert reduced.info["kkt_joints"] == arm.n  # the reduced path, every joint on the KKT formula
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, Q0, **kwargs)
    assert "kkt_joints" not in whole.info
    assert reduced.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-8)
    np.testing.assert_allclose(reduced.q, whole.q, atol=1e-6)
    got = np.array([rec["t"] for rec in reduced.info["via"]])
    np.testing.assert_allclose(got, [rec["t"] for rec in whole.info["via"]], atol=1e-6)
    for rec, v in zip(reduced.info["via"], via, strict=True):
        assert np.linalg.norm(arm.position(reduced.at(rec["t"])[0]) - v.value) <= 1e-9
    end = arm.fk(reduced.q[-1])
    assert np.linalg.norm(end[:3, 3] - arm.position(QG)) <= 1e-9
    if pose:
        assert np.linalg.norm(end[:3, :3] - target[:3, :3]) <= 1e-8


def test_hand_via_configurations_are_flash_hogan_optimal(arm):
    """Through its configurations the motion is the closed form's; each is optimal on its constraint.

    At an optimal hand via point z_v, the closed form's q⁽⁵⁾ jump there is normal to the
    manifold p(z) = p_v: its part in the null space of the position Jacobian vanishes (to
    the transcription's O(h²)); at the numeric-IK configuration reaching the same point, not.
    """
    vias, times = via_points(2, seed=24)
    via = [Via.hand(arm.position(v), t=t) for v, t in zip(vias, times, strict=True)]
    traj = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=161, cost="joint", v_max=None, via=via)
    assert traj.info["kkt_joints"] == arm.n
    z = traj.at(times)[0]

    def null_jumps(configurations):
        b, C = flash_hogan(Q0, QG, list(configurations), times)
        out = []
        for t, q in zip(times, configurations, strict=True):
            jump = evaluate(b, C, np.array([t + 1e-9]), 5)[0] - evaluate(b, C, np.array([t - 1e-9]), 5)[0]
            N = null_space(arm.jacobian(q)[:3])
            out.append(np.linalg.norm(N.T @ jump) / np.linalg.norm(jump))
        return b, C, np.array(out)

    b, C, optimal = null_jumps(z)
    assert np.max(np.abs(traj.at(DENSE)[0] - evaluate(b, C, DENSE))) <= 2e-4
    assert np.max(optimal) <= 2e-3
    _, _, ik = null_jumps(vias)  # the configurations the points came from: reach them, not optimal
    assert np.min(ik) >= 0.05


def test_an_active_bound_falls_back_to_the_whole_nlp(arm, monkeypatch):
    vias, times = via_points(2, seed=25)
    via = [Via.hand(arm.position(v), t=t) for v, t in zip(vias, times, strict=True)]
    kwargs = dict(q_goal=QG, duration=T, knots=30, cost="joint", via=via)
    free = min_jerk(arm, Q0, v_max=None, **kwargs)
    v_max = 0.8 * float(np.max(np.abs(free.qd)))
    bounded = min_jerk(arm, Q0, v_max=v_max, **kwargs)
    assert "kkt_joints" not in bounded.info  # the reduced optimum breaks v_max: declined
    assert bounded.info["velocity_ratio"] <= 1.0 and bounded.info["cost"] > free.info["cost"]
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, Q0, v_max=v_max, **kwargs)
    assert bounded.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-9)


def _toleranced_poses(arm, vias):
    """Poses 1 cm and 0.2 rad off those of ``vias``, within 5 mm and 0.1 rad: every tolerance binds."""
    out = []
    for v in vias:
        F = arm.fk(v)
        F[:3, 3] += [0.01, 0.0, 0.0]
        c, s = np.cos(0.2), np.sin(0.2)
        F[:3, :3] = F[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        out.append(Via.hand(F, tol=0.005, rot_tol=0.1))
    return out


def test_toleranced_poses_free_times_equal_the_whole_nlp(arm, monkeypatch):
    vias, _ = via_points(3, seed=27)
    via = _toleranced_poses(arm, vias)
    kwargs = dict(q_goal=QG, duration=T, knots=20, cost="joint", v_max=None, via=via)
    reduced = min_jerk(arm, Q0, **kwargs)
    assert reduced.info["kkt_joints"] == arm.n
    for rec in reduced.info["via"]:  # on the boundary of both tolerances
        assert rec["error"] == pytest.approx(0.005, abs=1e-8) and rec["rot_error"] == pytest.approx(
            0.1, abs=1e-7
        )
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, Q0, **kwargs)
    assert reduced.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-7)
    np.testing.assert_allclose(reduced.q, whole.q, atol=1e-5)


@pytest.mark.parametrize("toleranced", [False, True])
def test_newton_and_ipopt_agree_on_the_reduced_nlp(arm, toleranced):
    """From the optimum at s, Newton's warm solve at s + δ and IPOPT's cold one end at the same Z.

    With toleranced poses Newton holds the active tolerance rows as equalities (the active set
    of the solve at s).
    """
    vias, times = via_points(3, seed=26)
    via = _toleranced_poses(arm, vias) if toleranced else [Via.hand(arm.position(v)) for v in vias]
    nlp, _ = reduced_nlp(arm, tuple(v.signature() for v in via), "q")
    layout = Layout(arm.n, 30)
    end = np.r_[0.0, np.zeros(3), np.eye(3).ravel()]
    start = np.column_stack([*vias, QG])
    s = times / T
    Z, lam, rec = nlp.solve(ReducedCost(layout, [False] * 3, s).M, Q0, via, end, start, q_goal=QG)
    assert rec["status"] != "newton"
    moved = ReducedCost(layout, [False] * 3, s + 0.01).M
    warm, _, rec_warm = nlp.solve(moved, Q0, via, end, Z, q_goal=QG, multipliers=lam)
    cold, _, rec_cold = nlp.solve(moved, Q0, via, end, start, q_goal=QG)
    assert rec_warm["status"] == "newton" and rec_cold["status"] != "newton"
    np.testing.assert_allclose(warm, cold, atol=1e-7)


def test_mixed_via_points_with_a_stop_equal_the_whole_nlp(arm, monkeypatch):
    """A configuration within a binding tolerance at a free time, then a hand stop on a knot."""
    vias, _ = via_points(2, seed=28)
    free = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=21, cost="joint", v_max=None)
    far = free.at(0.6)[0] + 0.2  # the unconstrained motion passes 0.2 rad away from it
    via = [Via.joint(far, tol=0.05), Via.hand(arm.position(vias[1]), t=1.3, stop=True)]  # 1.3 s: knot 13
    kwargs = dict(q_goal=QG, duration=T, knots=21, cost="joint", v_max=None, via=via)
    reduced = min_jerk(arm, Q0, **kwargs)
    assert reduced.info["kkt_joints"] == arm.n
    first, second = reduced.info["via"]
    assert first["error"] == pytest.approx(0.05, abs=1e-9) and first["free"]
    assert second["speed"] <= 1e-9 and second["acceleration"] <= 1e-9 and second["error"] <= 1e-9
    _whole_nlp(monkeypatch)
    whole = min_jerk(arm, Q0, **kwargs)
    assert reduced.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-7)
    assert first["t"] == pytest.approx(whole.info["via"][0]["t"], abs=1e-5)
    np.testing.assert_allclose(reduced.q, whole.q, atol=1e-5)
