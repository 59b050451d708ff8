"""The collision-free hand-jerk optimum and the optimality gap among obstacles (issue 21.3).

Truths, each independent of the optimizer's own bookkeeping:

* coal's exact clearance (``CollisionModel.clearance``) at dense times of the optimum's exact
  cubic, and the joint and velocity limits at those times;
* the hand squared jerk written out in the test (the rule of the obstacle-free gap) for both
  motions, and the seed's J as an upper bound of the optimum's;
* with the obstacle out of reach, IPOPT's hand-cost optimum (:func:`optimality_gap`), another
  solver of the same problem;
* the KKT conditions at the optimum: the cost's gradient (checked by central differences) is a
  combination of the equality rows' gradients and, with nonnegative multipliers, of the active
  clearance rows' (nonnegative least squares).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from conftest import load_shipped
from scipy.optimize import nnls

import planner as pl
from planner.collision.model import CollisionModel
from planner.collision.scene import Scene
from planner.collision.shapes import Shape
from planner.control import MultiReferential
from planner.errors import InvalidInput, NotConverged
from planner.metrics import optimality_gap, squared_jerk
from planner.report import markdown
from planner.trajopt.gap_collision import HandClearanceQP, _fit, collision_gap

HOAP_Q0 = np.radians([10.0, 15.0, 0.0, 30.0])  # problems/hoap2_central_reach.toml
HOAP_TARGET = np.array([0.14, 0.03, -0.03])


def _jerk_to_the_end(traj):
    """Return h Σ ‖j_k‖² over x padded with 3 copies of x_0 in front, the last j counted twice."""
    h = traj.t[1] - traj.t[0]
    x = np.vstack([np.repeat(traj.x[:1], 3, axis=0), traj.x])
    j = (x[3:] - 3 * x[2:-1] + 3 * x[1:-2] - x[:-3]) / h**3
    e = np.sum(j**2, axis=1)
    return h * (e.sum() + e[-1])


@cache
def _shelf():
    """The shelf problem run with its cartesian rows: the rollout with collision rows, the blind one.

    With the baseline (``optimal``: the collision-free optimum seeded with the cartesian rollout,
    the reference) and the gaps. Returns (result, model, rollout, optimum, certificate).
    """
    problem = load_shipped("panda_shelf")
    res = pl.problems.run(problem, controllers=["cartesian", "cartesian-blind"])
    model = CollisionModel(problem.arm, problem.scene)
    opt = res.rows["optimal"].traj
    return res, model, res.rows["cartesian"].traj, opt, model.certify(opt, tol=1e-4)


def _hoap_far():
    """HOAP-2 with a ball a metre from its reach, and a smooth-GO hybrid-jla rollout."""
    arm = pl.robots.hoap2()
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 1.0, 1.0]
    model = CollisionModel(arm, Scene({"ball": Shape.sphere(0.05, pose=pose)}))
    ctrl = MultiReferential(arm, "hybrid-jla", dt=0.01, alpha_rate=8.0, beta_rate=3.0, go="smooth")
    return arm, model, ctrl.reach(HOAP_Q0, HOAP_TARGET, steps=600)


def test_the_shelf_optimum_is_free_within_its_limits_and_solves_the_same_reach():
    res, model, traj, opt, cert = _shelf()
    arm = res.problem.arm
    assert opt.result.status == "converged" and opt.result.solver == "sqp-daqp"
    assert cert.ok and cert.min_clearance > 0
    # coal's exact clearance at dense times of the exact cubic, not only at the samples
    t = np.linspace(opt.t[0], opt.t[-1], 1201)
    q, qd, _ = opt.at(t)
    clear = np.array([model.clearance(qi) for qi in q])
    assert clear.min() > 0
    assert clear.min() >= cert.min_clearance - cert.tol
    assert np.all(q >= arm.lower - 1e-9) and np.all(q <= arm.upper + 1e-9)
    assert np.all(np.abs(qd) <= arm.v_max * (1 + 1e-9))
    # the same problem: start, final hand position, duration, rest at both ends
    np.testing.assert_allclose(opt.q[0], traj.q[0], atol=1e-12)
    np.testing.assert_allclose(arm.position(opt.q[-1]), arm.position(traj.q[-1]), atol=1e-8)
    assert opt.duration == pytest.approx(traj.duration)
    np.testing.assert_allclose(opt.qd[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(opt.qdd[[0, -1]], 0.0, atol=1e-9)


def test_the_runner_gives_the_shelf_gap_as_the_ratio_of_the_jerks_and_the_optimum_beats_its_seed():
    res, _, traj, opt, _ = _shelf()
    J_traj, J_opt = _jerk_to_the_end(traj), _jerk_to_the_end(opt)
    cart, best = res.rows["cartesian"].metrics, res.rows["optimal"].metrics
    assert res.failures == []
    assert cart["jerk"] == pytest.approx(J_traj, rel=1e-9)
    assert best["jerk"] == pytest.approx(J_opt, rel=1e-9)
    assert cart["gap"] == pytest.approx(J_traj / J_opt - 1.0, rel=1e-9)
    assert J_opt <= J_traj  # the seed is feasible: the optimum is no worse
    assert opt.result.hand_jerk == pytest.approx(J_opt, rel=0.1)
    # the optimum seeded with itself does not move: its own gap is 0
    assert abs(best["gap"]) < 1e-4
    # the row in contact cannot seed the optimum: no gap, and the report says why
    assert res.rows["cartesian-blind"].metrics["gap"] is None
    assert "in contact" in res.skipped["gap of cartesian-blind"]
    assert "gap of cartesian-blind: the row is in contact" in markdown([res], legend=False)


def test_the_shelf_optimum_meets_the_kkt_conditions_with_its_active_clearance_rows():
    res, model, traj, opt, _ = _shelf()
    arm, T, K = res.problem.arm, opt.duration, opt.result.knots
    qp = HandClearanceQP(
        model, K, traj.q[0], arm.position(traj.q[-1]), T,
        joint_weight=opt.result.joint_weight, clearance=0.005, v_max=arm.v_max,
    )  # fmt: skip
    qp.set_floor(_fit(qp, traj))
    u = (opt.cubic.jerk[: K - 1] * T**3).ravel()  # the normalized jerks U (N, n)
    np.testing.assert_allclose(qp.positions(u)[-1], opt.q[-1], atol=1e-9)
    f, r, dr = qp.cost(u)
    grad = qp.h * dr.T @ r + 2.0 * qp.w * qp.h * u  # ∇f of f = (h/2)‖r‖² + w h ‖u‖²
    rng = np.random.default_rng(7)
    for e in rng.standard_normal((4, u.size)):  # checked by central differences along random directions
        e /= np.linalg.norm(e)
        fd = (qp.cost(u + 1e-5 * e)[0] - qp.cost(u - 1e-5 * e)[0]) / 2e-5
        assert fd == pytest.approx(grad @ e, rel=1e-4, abs=1e-6 * np.linalg.norm(grad))
    _, J_end = qp.end_error(u)
    equal = np.vstack([qp.A_rest, J_end])
    _, d, Jd = qp.distances(u)
    m, p = np.nonzero(d - qp.floor < 1e-4)
    active = (qp.Phi[m][:, :, None] * Jd[m, p][:, None, :]).reshape(m.size, u.size)
    assert m.size > 0  # the shelf presses on the optimum
    # no limit row active (else it would enter the combination)
    margin = np.minimum(qp.A_lim @ u - qp.lim_lo, qp.lim_hi - qp.A_lim @ u)
    assert margin.min() > 1e-6
    basis = np.hstack([equal.T, -equal.T, active.T])
    _, residual = nnls(basis, grad, maxiter=20 * basis.shape[1])
    assert residual <= 1e-3 * np.linalg.norm(grad)  # measured 2.3e-4 (0.35 at the seed's fit)


def test_with_the_obstacle_out_of_reach_the_optimum_is_ipopts():
    arm, model, traj = _hoap_far()
    free = optimality_gap(traj, arm, knots=20)
    res = collision_gap(traj, arm, model, knots=20)
    assert res.certificate.ok
    assert res.j_optimal == pytest.approx(free.j_optimal, rel=1e-4)
    assert res.gap == pytest.approx(free.gap, rel=1e-4)
    assert res.j_controller == pytest.approx(squared_jerk(traj, space="hand", pad_rest="start"), rel=1e-12)


def test_an_unfinished_solve_raises_and_bad_arguments_are_refused():
    arm, model, traj = _hoap_far()
    with pytest.raises(NotConverged, match="after 1 iterations"):
        collision_gap(traj, arm, model, knots=20, max_iterations=1)
    with pytest.raises(InvalidInput, match="model of arm"):
        collision_gap(traj, pl.robots.hoap2(), model)
    with pytest.raises(InvalidInput, match="at least 4 samples"):
        collision_gap(pl.Trajectory(traj.t[:3], traj.q[:3], arm=arm), arm, model)
    with pytest.raises(InvalidInput, match="knots"):
        collision_gap(traj, arm, model, knots=2)


def _hoap_ball(offset: float):
    """HOAP-2's central reach, a 12 mm ball ``offset`` [m] beside the straight hand path's midpoint."""
    arm = pl.robots.hoap2()
    x0 = arm.position(HOAP_Q0)
    side = np.cross(HOAP_TARGET - x0, [0.0, 0.0, 1.0])
    pose = np.eye(4)
    pose[:3, 3] = 0.5 * (x0 + HOAP_TARGET) + offset * side / np.linalg.norm(side)
    return arm, CollisionModel(arm, Scene({"ball": Shape.sphere(0.012, pose=pose)}))


def _segment_contacts(model, q: np.ndarray, points: int = 10) -> int:
    """Samples of q (N, n) and ``points`` − 1 points inside each straight segment in contact (exact model)."""
    s = np.arange(points)[:, None, None] / points
    inner = (q[:-1][None] + s * np.diff(q, axis=0)[None]).reshape(-1, q.shape[1])
    return int(np.count_nonzero(model.in_collision_batch(np.vstack([inner, q[-1:]]))))


def _gaps_in_dt(arm, model, mode, q0, target, seconds, dts=(0.01, 0.005, 0.0025), **options):
    """The collision gap of smooth-GO rollouts with rows (rates a = 8, b = 3 /s) at each dt.

    Each rollout converges with no contact on the exact model (resampled between the samples),
    within its limits, and its optimum is certified free. Returns (gaps, optima's J).
    """
    gaps, optima = [], []
    for dt in dts:
        ctrl = MultiReferential(
            arm, mode, dt=dt, alpha_rate=8.0, beta_rate=3.0, go="smooth", projection="qp",
            collision=model, **options,
        )  # fmt: skip
        traj = ctrl.reach(q0, target, steps=int(round(seconds / dt)))
        assert traj.info["converged"] and traj.info["collision"]["active_steps"] > 0
        assert _segment_contacts(model, traj.q) == 0
        assert np.all(traj.q >= arm.lower) and np.all(traj.q <= arm.upper)
        res = collision_gap(traj, arm, model, knots=20)
        assert res.certificate.ok and res.j_optimal <= res.j_controller
        gaps.append(res.gap)
        optima.append(res.j_optimal)
    return np.array(gaps), np.array(optima)


@pytest.mark.slow
def test_the_gap_among_obstacles_converges_in_dt():
    """Gaps at dt = 0.01, 0.005, 0.0025 s, smooth GO, rates a = 8, b = 3 /s (test_gap_convergence).

    With the ball 15 cm away the rows in the QP (the self pairs') hold no step: the gap is the
    obstacle-free gap at every dt (measured 27.5, 27.6, 27.9). With the ball 3 cm from the path
    the rows engage: their bound on the pair's acceleration (planner.control.damper) keeps the
    velocity continuous, and the gap converges as the obstacle-free one does (measured 276, 249,
    255, while velocity-level rows kinked the velocity: 281, 489, 1334, about 1/dt). The
    optimum's J converges either way (measured 0.907, 0.889, 0.881 m²/s⁵).
    """
    arm, model = _hoap_ball(0.15)
    far, _ = _gaps_in_dt(arm, model, "hybrid-jla", HOAP_Q0, HOAP_TARGET, 6.0)
    for dt, gap in zip((0.01, 0.005, 0.0025), far, strict=True):
        ctrl = MultiReferential(arm, "hybrid-jla", dt=dt, alpha_rate=8.0, beta_rate=3.0, go="smooth")
        free = ctrl.reach(HOAP_Q0, HOAP_TARGET, steps=int(round(6.0 / dt)))
        assert gap == pytest.approx(optimality_gap(free, arm, knots=20).gap, rel=1e-3)
    assert abs(far[-1] / far[0] - 1) < 0.15 and abs(far[-1] / far[1] - 1) < 0.05
    arm, model = _hoap_ball(0.03)
    near, optima = _gaps_in_dt(arm, model, "hybrid-jla", HOAP_Q0, HOAP_TARGET, 6.0)
    assert abs(optima[-1] / optima[0] - 1) < 0.05 and abs(optima[-1] / optima[1] - 1) < 0.02
    assert abs(near[-1] / near[0] - 1) < 0.15 and abs(near[-1] / near[1] - 1) < 0.05


@pytest.mark.slow
def test_the_shelf_gap_converges_in_dt():
    """The shelf's cartesian reach (panda_shelf: go_time 0.5 s) at dt = 0.01, 0.005, 0.0025 s.

    Velocity-level rows jumped joint 7's velocity to its bound in one step at every dt: gap 242,
    2061, 14370 (about 1/dt³). With the rows on the acceleration the gap stays bounded and the
    ratio of successive gaps goes to 1 (measured 81.4, 103.9, 106.5; the optimum's J 12.30,
    12.37, 12.33 m²/s⁵).
    """
    problem = load_shipped("panda_shelf")
    arm, model = problem.arm, CollisionModel(problem.arm, problem.scene)
    q0, target = problem.q0, problem.target
    gaps, _ = _gaps_in_dt(arm, model, "cartesian", q0, target, 4.0, go_time=0.5)
    assert gaps.max() / gaps.min() < 1.6  # was ×60
    assert abs(gaps[-1] / gaps[-2] - 1) < 0.1  # was ×7
