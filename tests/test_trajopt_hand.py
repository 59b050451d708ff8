"""Hand-cost minimum jerk (IPOPT): straight quintic reach, pose targets, seeds, failures."""

import numpy as np
import pytest

import planner as pl
from planner.errors import InfeasibleProblem, NotConverged, Unreachable
from planner.metrics import squared_jerk
from planner.trajopt import min_jerk

Q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
DX = np.array([0.08, -0.05, 0.06])
T = 1.0
KNOTS = 16


@pytest.fixture(scope="module")
def reach(arm):
    target = arm.position(Q0) + DX
    return target, min_jerk(arm, Q0, target=target, duration=T, knots=KNOTS, cost="hand", dt=0.005)


def test_central_reach_is_a_straight_quintic_hand_path(arm, reach):
    """Flash & Hogan: the free hand's minimum-jerk reach is x0 + Δx (10s³ − 15s⁴ + 6s⁵)."""
    target, opt = reach
    x0 = arm.position(Q0)
    s = opt.t / T
    ideal = x0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, target - x0)
    assert np.max(np.linalg.norm(opt.x - ideal, axis=1)) < 1e-3  # [m], on a 11 cm reach
    assert pl.metrics.straightness(opt) < 1.001
    J_ideal = 720 * np.sum(DX**2) / T**5
    assert squared_jerk(opt, space="hand") == pytest.approx(J_ideal, rel=0.03)
    assert opt.info["hand_jerk"] == pytest.approx(J_ideal, rel=0.03)
    assert opt.info["target_error"] < 1e-8
    np.testing.assert_allclose(opt.qd[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(opt.qdd[[0, -1]], 0.0, atol=1e-9)
    assert pl.metrics.limit_margin(opt, arm) >= -1e-9


def test_hand_cost_beats_the_joint_cost_on_hand_jerk(arm, reach):
    target, opt = reach
    joint = min_jerk(arm, Q0, target=target, duration=T, knots=KNOTS, cost="joint", dt=0.005)
    assert squared_jerk(opt, space="hand") < squared_jerk(joint, space="hand")
    assert squared_jerk(joint, space="joint") < squared_jerk(opt, space="joint")


def test_feasible_seed_is_never_made_worse(arm, reach):
    """A joint-cost optimum on the same knots is feasible for the hand problem.

    The hand optimum started there has no more hand jerk (checked by the independent metric).
    """
    target, _ = reach
    seed = min_jerk(arm, Q0, target=target, duration=T, knots=KNOTS, cost="joint")
    opt = min_jerk(arm, Q0, target=target, duration=T, knots=KNOTS, cost="hand", seed=seed)
    assert "seed_cost" in opt.info
    assert opt.info["cost"] <= opt.info["seed_cost"] * (1 + 1e-9)

    def dense(**kwargs):
        return min_jerk(arm, Q0, target=target, duration=T, knots=KNOTS, dt=0.005, **kwargs)

    J_seed = squared_jerk(dense(cost="joint"), space="hand")
    J_opt = squared_jerk(dense(cost="hand", seed=seed), space="hand")
    assert J_opt <= J_seed


def test_seed_of_another_duration_is_stretched(arm, reach):
    target, opt = reach
    slow = pl.Trajectory(opt.t * 2.0, opt.q, arm=arm)  # same path, twice as long
    again = min_jerk(arm, Q0, target=target, duration=T, knots=KNOTS, cost="hand", seed=slow)
    assert again.info["cost"] == pytest.approx(opt.info["cost"], rel=1e-5)


def test_pose_target_reached_exactly(arm):
    q_goal = np.array([0.4, 0.2, -0.7, 1.0, 1.3, -0.1, 0.15])
    T_goal = arm.fk(q_goal)
    opt = min_jerk(arm, Q0, target=T_goal, duration=T, knots=KNOTS, cost="hand")
    T_end = arm.fk(opt.q[-1])
    np.testing.assert_allclose(T_end[:3, 3], T_goal[:3, 3], atol=1e-8)
    R_err = T_goal[:3, :3].T @ T_end[:3, :3]
    assert np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1)) < 1e-6
    assert np.all(opt.q >= arm.lower - 1e-9) and np.all(opt.q <= arm.upper + 1e-9)


def test_unreachable_target_raises(arm):
    with pytest.raises(Unreachable):
        min_jerk(arm, Q0, target=np.array([2.0, 0.0, 0.0]), duration=T, knots=KNOTS, cost="hand")


def test_hand_problem_too_fast_for_v_max_raises_with_status(arm, reach):
    target, _ = reach
    with pytest.raises((InfeasibleProblem, NotConverged)) as err:
        min_jerk(arm, Q0, target=target, duration=T, knots=KNOTS, cost="hand", v_max=0.02)
    assert err.value.status and err.value.solver == "ipopt"


def test_hoap2_reach(reach):
    """Any arm: the 4-DOF HOAP-2 with the numeric IK seed."""
    arm = pl.robots.hoap2()
    q0 = np.array([0.3, 0.2, 0.1, 0.8])
    target = arm.position(q0) + np.array([0.03, 0.02, 0.04])
    opt = min_jerk(arm, q0, target=target, duration=1.0, knots=12, cost="hand", dt=0.01)
    assert opt.info["target_error"] < 1e-8
    assert pl.metrics.straightness(opt) < 1.01


@pytest.mark.parametrize(
    ("terminal", "vias"),
    [
        ("position", ()),
        ("pose", ()),
        ("q", (("position", False, True, False), ("q", True, True, True))),
        ("pose", (("pose", False, False, False), ("position", True, True, False, 3))),
    ],
)
def test_assembled_hessian_matches_automatic_differentiation(terminal, vias):
    """The block-assembled ∇²L given to IPOPT equals CasADi's Hessian of the whole Lagrangian.

    The Lagrangian is λ_f f + λ_gᵀ g (built from the solver's own f and g), with the end
    conditions' and the via points' hand rows (their Hessian blocks on z).
    """
    import casadi as ca

    from planner.trajopt.nlp import HandNLP, hand_nlp
    from planner.trajopt.transcription import Layout

    arm = pl.robots.hoap2()
    layout = Layout(arm.n, 6)
    nlp, _ = hand_nlp(arm, layout, "hand", terminal, vias=vias)
    rng = np.random.default_rng(3)
    x = rng.normal(scale=0.5, size=nlp.size)
    p = HandNLP.parameters(1e-3, arm.fk(rng.uniform(arm.lower, arm.upper)))
    p = np.r_[p, rng.uniform(size=nlp.n_p - p.size)]
    m = nlp.lbg.size
    lam_f, lam_g = 0.7, rng.normal(size=m)
    xs, ps, lf, lg = ca.MX.sym("x", nlp.size), ca.MX.sym("p", nlp.n_p), ca.MX.sym("lf"), ca.MX.sym("lg", m)
    f, g = nlp.oracle(xs, ps)
    auto = ca.Function("H", [xs, ps, lf, lg], [ca.hessian(lf * f + ca.dot(lg, g), xs)[0]])
    H_auto = np.triu(np.asarray(ca.densify(auto(x, p, lam_f, lam_g))))
    H_ours = np.asarray(ca.densify(nlp.hess_lag(x, p, lam_f, lam_g)))
    np.testing.assert_allclose(H_ours, H_auto, rtol=1e-9, atol=1e-9 * np.max(np.abs(H_auto)))


@pytest.mark.parametrize(
    ("terminal", "rows"),
    [
        ("position", {}),
        ("pose", {"hull": True}),
        ("q", {"velocity": True}),
        ("pose", {"hull": True, "velocity": True}),
    ],
)
def test_constraint_jacobian_matches_automatic_differentiation(terminal, rows):
    """The constant-plus-end-rows ∂g/∂x given to IPOPT equals CasADi's Jacobian of the solver's own g.

    Values at a random point and the sparsity pattern (MUMPS orders the KKT matrix from it).
    """
    import casadi as ca

    from planner.trajopt.nlp import HandNLP, hand_nlp
    from planner.trajopt.transcription import Layout

    arm = pl.robots.hoap2()
    layout = Layout(arm.n, 6)
    nlp, _ = hand_nlp(arm, layout, "hand", terminal, **rows)
    rng = np.random.default_rng(5)
    x = rng.normal(scale=0.5, size=nlp.size)
    p = HandNLP.parameters(1e-3, arm.fk(rng.uniform(arm.lower, arm.upper)))
    xs, ps = ca.MX.sym("x", nlp.size), ca.MX.sym("p", nlp.n_p)
    _, g = nlp.oracle(xs, ps)
    auto = ca.Function("J", [xs, ps], [ca.jacobian(g, xs)])
    ours = nlp.solver.get_function("nlp_jac_g")
    assert ours.sparsity_out(1) == auto.sparsity_out(0)
    g_ours, J_ours = ours(x, p)
    np.testing.assert_allclose(np.asarray(g_ours), np.asarray(nlp.oracle(x, p)[1]), rtol=0, atol=1e-15)
    J_auto = np.asarray(ca.densify(auto(x, p)))
    np.testing.assert_allclose(np.asarray(ca.densify(J_ours)), J_auto, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("robot", ["armar7", "hoap2"])
def test_taylor_mode_hand_jerk_matches_nested_derivatives_of_fk(robot):
    """The hand's x''' by the Taylor-mode chain equals d³/dε³ of fk_symbolic along q + vε + aε²/2 + uε³/6.

    The reference is three nested CasADi derivatives of the 4×4 chain product, and a central finite
    difference of the numeric FK.
    """
    import casadi as ca

    from planner.trajopt.nlp import _hand_jerk_function

    arm = getattr(pl.robots, robot)()
    n = arm.n
    eps = ca.SX.sym("eps")
    args = [ca.SX.sym(name, n) for name in "qvau"]
    curve = args[0] + args[1] * eps + args[2] * eps**2 / 2 + args[3] * eps**3 / 6
    x = arm.fk_symbolic(curve)[:3, 3]
    d3 = ca.jacobian(ca.jacobian(ca.jacobian(x, eps), eps), eps)
    nested = ca.Function("nested", args, [ca.substitute(d3, eps, 0)])
    taylor = _hand_jerk_function(arm)
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, v, a, u = rng.uniform(arm.lower, arm.upper), *rng.normal(size=(3, n))
        expected = np.asarray(nested(q, v, a, u)).ravel()
        got = np.asarray(taylor(q, v, a, u)).ravel()
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
        e = 1e-2
        pos = [arm.position(q + v * s + a * s**2 / 2 + u * s**3 / 6) for s in (-2 * e, -e, e, 2 * e)]
        fd = (pos[3] - 2 * pos[2] + 2 * pos[1] - pos[0]) / (2 * e**3)
        np.testing.assert_allclose(fd, expected, atol=1e-3 * max(1.0, np.max(np.abs(expected))))


def test_compiled_and_interpreted_derivatives_give_the_same_optimum(monkeypatch):
    """The solver's cost and Hessian, compiled C or CasADi's SX virtual machine, are the same functions.

    Both solvers return the same optimum of the HOAP-2 reach.
    """
    from planner.trajopt.nlp import HandNLP
    from planner.trajopt.transcription import Layout, bounds, quintic_guess

    arm = pl.robots.hoap2()
    q0 = np.array([0.3, 0.2, 0.1, 0.8])
    target = arm.position(q0) + np.array([0.03, 0.02, 0.04])
    layout = Layout(arm.n, 8)
    q_end = pl.ik.solve_numeric(arm, target, q0)
    lb, ub = bounds(layout, arm, q0, None, 1.0, None, None, None)
    p = HandNLP.parameters(1e-4, target)
    x0 = quintic_guess(layout, q0, q_end)
    compiled = HandNLP(arm, layout, "hand", "position")
    monkeypatch.setenv("PLANNER_COMPILE", "0")
    interpreted = HandNLP(arm, layout, "hand", "position")
    assert interpreted.derivatives == "interpreted"
    x_c, _, rec_c = compiled.solve(lb, ub, p, x0)
    x_i, _, rec_i = interpreted.solve(lb, ub, p, x0)
    assert rec_c["derivatives"] == compiled.derivatives
    np.testing.assert_allclose(x_c, x_i, atol=1e-8)
    np.testing.assert_allclose(compiled.evaluate(x_c, p)[0], interpreted.evaluate(x_i, p)[0], rtol=1e-10)


def test_warm_start_from_an_ipopt_seed_reaches_the_cold_optimum(arm, reach):
    """A seed that is an IPOPT result of the same transcription also hands IPOPT its multipliers.

    For a moved target it converges to the optimum of a cold start.
    """
    target, _ = reach
    seed = min_jerk(arm, Q0, target=target, duration=T, knots=KNOTS, cost="hand")
    moved = target + np.array([0.0, 0.0, 0.01])
    warm = min_jerk(arm, Q0, target=moved, duration=T, knots=KNOTS, cost="hand", seed=seed)
    cold = min_jerk(arm, Q0, target=moved, duration=T, knots=KNOTS, cost="hand")
    assert warm.info["warm_start"] and not cold.info["warm_start"]
    assert warm.info["iterations"] <= cold.info["iterations"]
    np.testing.assert_allclose(warm.q, cold.q, atol=1e-6)
    assert warm.info["cost"] == pytest.approx(cold.info["cost"], rel=1e-8)
    np.testing.assert_allclose(warm.x[-1], moved, atol=1e-8)
