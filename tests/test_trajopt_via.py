"""Via points of min_jerk against Flash & Hogan's closed form, and their hand, tolerance and time options.

The closed form is derived here, independently of the code: the minimum of ∫‖x⃛‖² dt through
via points x(t_i) = x_i, at rest at both ends, satisfies the Euler–Lagrange equation x⁽⁶⁾ = 0 on
each segment (a quintic per segment); at a via point the position is given on both sides and
the 1st to 4th derivatives are continuous (the natural conditions: only x⁽⁵⁾ may jump). That is
a linear system of 6 (m + 1) equations per joint for m via points (Flash & Hogan 1985, Appendix).
A free via time adds the condition that the Hamiltonian H = ½‖x⃛‖² ... is continuous there,
which with the continuous lower derivatives leaves [x⁽⁵⁾](t_i) · ẋ(t_i) = 0 (the jump of the
fifth derivative is orthogonal to the velocity).
"""

from math import factorial

import hypothesis
import numpy as np
import pytest
from hypothesis import strategies as st
from scipy.optimize import root

from planner.errors import InfeasibleProblem, InvalidInput, Unreachable
from planner.trajectory import Trajectory
from planner.trajopt import Via, min_jerk
from planner.trajopt.via import MAX_VIAS

Q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
QG = np.array([0.5, 0.1, -0.8, 0.9, 1.5, -0.1, 0.2])
T = 2.0
DENSE = np.linspace(0.0, T, 4001)


# -- the closed form ---------------------------------------------------------------------------
def _row(segments: int, i: int, tau: float, r: int) -> np.ndarray:
    """Coefficients of x⁽ʳ⁾ of segment i at local time τ over the 6 monomials of every segment."""
    out = np.zeros(6 * segments)
    for p in range(r, 6):
        out[6 * i + p] = factorial(p) / factorial(p - r) * tau ** (p - r)
    return out


def flash_hogan(x0, xf, vias, times, *, stops=()):
    """Return (breaks, coefficients (6 S, d)) of the minimum-jerk quintics through ``vias`` at ``times``.

    Rest at both ends; at a via point the position on both sides and the 1st–4th derivatives
    continuous, or, at a stop (index in ``stops``), velocity and acceleration 0 on both sides.
    """
    b = np.r_[0.0, times, T]
    S, L, d = len(b) - 1, np.diff(b), len(x0)
    rows, rhs = [], []

    def add(row, value):
        rows.append(row)
        rhs.append(np.broadcast_to(value, (d,)))

    for r, value in ((0, x0), (1, 0.0), (2, 0.0)):
        add(_row(S, 0, 0.0, r), value)
        add(_row(S, S - 1, L[-1], r), xf if r == 0 else 0.0)
    for i in range(1, S):
        add(_row(S, i - 1, L[i - 1], 0), vias[i - 1])
        add(_row(S, i, 0.0, 0), vias[i - 1])
        if i - 1 in stops:
            for r in (1, 2):
                add(_row(S, i - 1, L[i - 1], r), 0.0)
                add(_row(S, i, 0.0, r), 0.0)
        else:
            for r in range(1, 5):
                add(_row(S, i - 1, L[i - 1], r) - _row(S, i, 0.0, r), 0.0)
    return b, np.linalg.solve(np.array(rows), np.array(rhs))


def evaluate(b, C, t, r=0):
    """x⁽ʳ⁾(t) (M, d) of the piecewise quintic."""
    i = np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(b) - 2)
    tau = t - b[i]
    out = np.zeros((t.size, C.shape[1]))
    for p in range(r, 6):
        out += (factorial(p) / factorial(p - r) * tau ** (p - r))[:, None] * C[6 * i + p]
    return out


def cost(b, C) -> float:
    """∫‖x⃛‖² dt, exactly: the jerk of a segment is a quadratic a + bτ + cτ², integrated in closed form."""
    J = 0.0
    for i, L in enumerate(np.diff(b)):
        a, bb, c = 6 * C[6 * i + 3], 24 * C[6 * i + 4], 60 * C[6 * i + 5]
        J += np.sum(
            a * a * L
            + a * bb * L**2
            + (bb * bb + 2 * a * c) * L**3 / 3
            + bb * c * L**4 / 2
            + c * c * L**5 / 5
        )
    return float(J)


def fifth_jumps(b, C, vias_count):
    """[x⁽⁵⁾] · ẋ at every via point (the free-time optimality conditions)."""
    out = []
    for i in range(1, vias_count + 1):
        L = b[i] - b[i - 1]
        left = sum(factorial(p) / factorial(p - 5) * L ** (p - 5) * C[6 * (i - 1) + p] for p in range(5, 6))
        right = 120 * C[6 * i + 5]
        velocity = sum(p * L ** (p - 1) * C[6 * (i - 1) + p] for p in range(1, 6))
        out.append(float((right - left) @ velocity))
    return np.array(out)


def solve_conditions(conditions, start):
    """A root of the free-time conditions, checked: each below 1e-9 of its terms' scale."""
    sol = root(conditions, start, tol=1e-12)
    scale = np.max(np.abs(conditions(start))) + 1.0
    assert np.max(np.abs(conditions(sol.x))) <= 1e-9 * scale, sol.message
    return sol.x


def free_times(x0, xf, vias, start):
    """The closed form's optimal via times: roots of [x⁽⁵⁾] · ẋ = 0, from ``start``."""
    return solve_conditions(lambda ts: fifth_jumps(*flash_hogan(x0, xf, vias, ts), len(vias)), start)


def via_points(m: int, seed: int, spread: float = 0.12):
    """M configurations near the straight joint path, at times T (i + 1)/(m + 1) ± a quarter step."""
    rng = np.random.default_rng(seed)
    vias = [Q0 + (QG - Q0) * (i + 1) / (m + 1) + rng.uniform(-spread, spread, Q0.size) for i in range(m)]
    times = (np.arange(1, m + 1) + rng.uniform(-0.25, 0.25, m)) * T / (m + 1)
    return vias, times


def test_the_closed_form_is_an_optimum():
    """The test's truth checked on its own: the linear system's quintics beat perturbed motions.

    Adding to the closed form any C⁴ bump that vanishes with its derivatives at the ends and the
    via points (so the constraints still hold) raises the cost, and a free time's condition holds
    exactly where the cost over that time is smallest.
    """
    vias, times = via_points(2, seed=0)
    b, C = flash_hogan(Q0, QG, vias, times)
    np.testing.assert_allclose(evaluate(b, C, times), np.array(vias), atol=1e-12)
    J = cost(b, C)
    t = np.linspace(0.0, T, 200001)
    assert J == pytest.approx(np.trapezoid(np.sum(evaluate(b, C, t, 3) ** 2, axis=1), t), rel=1e-6)
    # free time of the first via (the second fixed): the cost along t1 is smallest at the root
    t1 = free_times(Q0, QG, vias[:1], times[:1])[0]
    J1 = cost(*flash_hogan(Q0, QG, vias[:1], [t1]))
    for dt in (-0.05, -0.005, 0.005, 0.05):
        assert cost(*flash_hogan(Q0, QG, vias[:1], [t1 + dt])) > J1


@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_given_times_match_flash_hogan(arm, m):
    vias, times = via_points(m, seed=m)
    assert all(arm.within_limits(v) for v in vias)
    b, C = flash_hogan(Q0, QG, vias, times)
    traj = min_jerk(
        arm,
        Q0,
        q_goal=QG,
        duration=T,
        knots=160,
        cost="joint",
        v_max=None,
        via=[Via.joint(v, t=t) for v, t in zip(vias, times, strict=True)],
    )
    assert np.max(np.abs(traj.at(DENSE)[0] - evaluate(b, C, DENSE))) <= 2e-4
    # the transcription's motions are a subset of all motions: never below the closed form's cost
    J = cost(b, C)
    assert J * (1 - 1e-9) <= traj.info["cost"] <= J * 1.01
    for rec, t in zip(traj.info["via"], times, strict=True):
        assert rec["t"] == pytest.approx(t, abs=1e-12) and not rec["free"]
        assert rec["error"] <= 1e-9
    assert traj.info["via_solves"] == 1


@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_free_times_match_flash_hogan(arm, m):
    vias, times = via_points(m, seed=10 + m)
    t_opt = free_times(Q0, QG, vias, times)
    b, C = flash_hogan(Q0, QG, vias, t_opt)
    traj = min_jerk(
        arm, Q0, q_goal=QG, duration=T, knots=160, cost="joint", v_max=None, via=[Via.joint(v) for v in vias]
    )
    assert np.max(np.abs(traj.at(DENSE)[0] - evaluate(b, C, DENSE))) <= 2e-4
    got = np.array([rec["t"] for rec in traj.info["via"]])
    np.testing.assert_allclose(got, t_opt, atol=2e-3)
    assert all(rec["free"] for rec in traj.info["via"])
    assert traj.info["via_solves"] > 1
    # the free optimum is below the given-time optimum at the test's random times
    given = min_jerk(
        arm,
        Q0,
        q_goal=QG,
        duration=T,
        knots=160,
        cost="joint",
        v_max=None,
        via=[Via.joint(v, t=t) for v, t in zip(vias, times, strict=True)],
    )
    assert traj.info["cost"] < given.info["cost"]


def test_free_and_given_times_mixed(arm):
    """The middle via point's time given, the two others free: each free time's condition holds."""
    vias, times = via_points(3, seed=7)
    fixed = times[1]

    def conditions(free):
        ts = np.array([free[0], fixed, free[1]])
        return fifth_jumps(*flash_hogan(Q0, QG, vias, ts), 3)[[0, 2]]

    free = solve_conditions(conditions, times[[0, 2]])
    t_opt = np.array([free[0], fixed, free[1]])
    b, C = flash_hogan(Q0, QG, vias, t_opt)
    via = [Via.joint(vias[0]), Via.joint(vias[1], t=fixed), Via.joint(vias[2])]
    traj = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=160, cost="joint", v_max=None, via=via)
    assert np.max(np.abs(traj.at(DENSE)[0] - evaluate(b, C, DENSE))) <= 2e-4
    assert [rec["free"] for rec in traj.info["via"]] == [True, False, True]
    assert traj.info["via"][1]["t"] == fixed


def test_a_stop_splits_the_motion_into_rest_to_rest_quintics(arm):
    """At a stop the arm is at rest: each side is Flash & Hogan's rest-to-rest quintic.

    The stop is on a knot (t = 80 T / 160): the jerk, constant on each interval, may jump there
    as the closed form's does (a stop between knots shares one interval's jerk on both sides).
    """
    vias, times = via_points(2, seed=3)
    times = np.array([1.0, max(times[1], 1.4)])
    b, C = flash_hogan(Q0, QG, vias, times, stops=(0,))
    # the first segment is the rest-to-rest quintic q0 → via 0 over [0, t0]
    s = DENSE[DENSE <= times[0]] / times[0]
    quintic = Q0 + (vias[0] - Q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    np.testing.assert_allclose(evaluate(b, C, DENSE[DENSE <= times[0]]), quintic, atol=1e-9)
    via = [Via.joint(vias[0], t=times[0], stop=True), Via.joint(vias[1], t=times[1])]
    traj = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=161, cost="joint", v_max=None, via=via)
    assert np.max(np.abs(traj.at(DENSE)[0] - evaluate(b, C, DENSE))) <= 2e-4
    rec = traj.info["via"][0]
    assert rec["stop"] and rec["speed"] <= 1e-9 and rec["acceleration"] <= 1e-9
    q, qd, qdd = traj.at(times[0])
    assert np.max(np.abs(qd)) <= 1e-9 and np.max(np.abs(qdd)) <= 1e-9


def test_free_time_next_to_a_stop_under_a_velocity_bound(arm):
    """A free via point whose spread start time breaks v_max still ends at the closed form's optimum.

    Joint 0 goes out by 0.3 rad and back to a stop at 1 s while joints 2 and 4 move 1 rad: the
    chord-proportional start time (0.83 s) leaves joint 0 too little time to return within its
    bound (infeasible there, checked), while the optimum (the free-time condition at a stop)
    stays 10 % inside every bound, so it is Flash & Hogan's unbounded one.
    """
    v0 = Q0 + np.array([0.3, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0])
    v1 = v0 - np.r_[0.3, np.zeros(6)]
    chords = np.linalg.norm(v0 - Q0), np.linalg.norm(v1 - v0)
    spread = chords[0] / sum(chords)

    def conditions(t):
        return fifth_jumps(*flash_hogan(Q0, QG, [v0, v1], np.r_[t[0], 1.0], stops=(1,)), 2)[[0]]

    t0 = solve_conditions(conditions, np.array([0.6]))[0]
    b, C = flash_hogan(Q0, QG, [v0, v1], np.r_[t0, 1.0], stops=(1,))
    peak = np.max(np.abs(evaluate(b, C, DENSE, 1)), axis=0)
    v_max = 1.1 * np.r_[peak[0], np.full(6, peak[1:].max())]
    with pytest.raises(InfeasibleProblem):
        min_jerk(
            arm,
            Q0,
            q_goal=QG,
            duration=T,
            knots=161,
            cost="joint",
            v_max=v_max,
            via=[Via.joint(v0, t=spread), Via.joint(v1, t=1.0, stop=True)],
        )
    via = [Via.joint(v0), Via.joint(v1, t=1.0, stop=True)]
    traj = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=161, cost="joint", v_max=v_max, via=via)
    assert np.max(np.abs(traj.at(DENSE)[0] - evaluate(b, C, DENSE))) <= 2e-4
    assert abs(traj.info["via"][0]["t"] - t0) <= 2e-3


def test_free_time_search_ends_at_a_stationary_point(arm):
    """Moving the optimized time either way (given-time solves) never lowers the cost."""
    vias, _ = via_points(2, seed=5)
    traj = min_jerk(
        arm, Q0, q_goal=QG, duration=T, knots=40, cost="joint", v_max=None, via=[Via.joint(v) for v in vias]
    )
    t = np.array([rec["t"] for rec in traj.info["via"]])
    for i in range(2):
        for dt in (-0.02, 0.02):
            moved = t.copy()
            moved[i] += dt
            other = min_jerk(
                arm,
                Q0,
                q_goal=QG,
                duration=T,
                knots=40,
                cost="joint",
                v_max=None,
                via=[Via.joint(v, t=ti) for v, ti in zip(vias, moved, strict=True)],
            )
            assert other.info["cost"] > traj.info["cost"]


def test_joint_tolerance(arm):
    """A via within tol: reached within tol, on its boundary when the free path passes outside."""
    free = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=40, cost="joint", v_max=None)
    t = 0.8
    far = free.at(t)[0] + 0.3
    traj = min_jerk(
        arm,
        Q0,
        q_goal=QG,
        duration=T,
        knots=40,
        cost="joint",
        v_max=None,
        via=[Via.joint(far, t=t, tol=0.05)],
    )
    q = traj.at(t)[0]
    assert np.max(np.abs(q - far)) <= 0.05 + 1e-9
    np.testing.assert_allclose(np.abs(q - far), 0.05, atol=1e-9)  # every joint presses on it
    assert traj.info["via"][0]["error"] == pytest.approx(0.05, abs=1e-9)
    # a tolerance the free path already meets changes nothing
    loose = min_jerk(
        arm, Q0, q_goal=QG, duration=T, knots=40, cost="joint", v_max=None, via=[Via.joint(far, t=t, tol=0.4)]
    )
    np.testing.assert_allclose(loose.q, free.q, atol=1e-10)


def test_qp_and_ipopt_agree_through_configurations(arm):
    vias, times = via_points(2, seed=1)
    for given in (True, False):
        via = [Via.joint(v, t=t if given else None) for v, t in zip(vias, times, strict=True)]
        kwargs = dict(q_goal=QG, duration=T, knots=25, cost="joint", v_max=None, via=via)
        qp = min_jerk(arm, Q0, **kwargs)
        nlp = min_jerk(arm, Q0, solver="ipopt", **kwargs)
        assert qp.info["solver"] != "ipopt" and nlp.info["solver"] == "ipopt"
        assert nlp.info["cost"] == pytest.approx(qp.info["cost"], rel=1e-8)
        np.testing.assert_allclose(nlp.q, qp.q, atol=1e-6)


def test_the_kkt_fast_path_is_the_backends_optimum(arm):
    vias, times = via_points(3, seed=2)
    via = [Via.joint(v, t=t) for v, t in zip(vias, times, strict=True)]
    fast = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=30, cost="joint", v_max=None, via=via)
    named = min_jerk(
        arm, Q0, q_goal=QG, duration=T, knots=30, cost="joint", v_max=None, via=via, solver="daqp"
    )
    assert fast.info["kkt_joints"] == arm.n and named.info["kkt_joints"] == 0
    np.testing.assert_allclose(fast.q, named.q, atol=1e-10)
    # an active velocity bound: the joints it binds go to the backend, with the same answer
    v_max = 0.9 * float(np.max(np.abs(fast.qd)))
    a = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=30, cost="joint", v_max=v_max, via=via)
    b = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=30, cost="joint", v_max=v_max, via=via, solver="daqp")
    assert a.info["kkt_joints"] < arm.n
    np.testing.assert_allclose(a.q, b.q, atol=1e-8)
    assert a.info["velocity_ratio"] <= 1.0


def test_hand_position_and_pose_via_points(arm):
    """Hand via points (IPOPT): reached at their times, by forward kinematics of the returned motion."""
    vias, times = via_points(2, seed=4)
    position = arm.position(vias[0])
    pose = arm.fk(vias[1])
    via = [Via.hand(position, t=times[0]), Via.hand(pose, t=times[1])]
    for cost_kind in ("joint", "hand"):
        traj = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=20, cost=cost_kind, v_max=None, via=via)
        assert traj.info["solver"] == "ipopt"
        q = traj.at(times)[0]
        assert np.linalg.norm(arm.position(q[0]) - position) <= 1e-7
        F = arm.fk(q[1])
        assert np.linalg.norm(F[:3, 3] - pose[:3, 3]) <= 1e-7
        assert np.linalg.norm(F[:3, :3] - pose[:3, :3]) <= 1e-6
        assert [rec["kind"] for rec in traj.info["via"]] == ["position", "pose"]
        assert traj.info["via"][1]["rot_error"] <= 1e-6
    # the joint cost through the hand point is at most that through one configuration reaching it
    through_q = min_jerk(
        arm,
        Q0,
        q_goal=QG,
        duration=T,
        knots=20,
        cost="joint",
        v_max=None,
        via=[Via.joint(vias[0], t=times[0])],
    )
    through_p = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=20, cost="joint", v_max=None, via=[via[0]])
    assert through_p.info["cost"] <= through_q.info["cost"] * (1 + 1e-9)


def test_hand_tolerances_press_on_their_boundary(arm):
    free = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=20, cost="joint", v_max=None)
    t = 1.1
    F = arm.fk(free.at(t)[0])
    target = F.copy()
    target[:3, 3] += [0.05, -0.04, 0.03]
    c, s = np.cos(0.4), np.sin(0.4)
    target[:3, :3] = F[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    via = Via.hand(target, t=t, tol=0.01, rot_tol=0.1)
    traj = min_jerk(arm, Q0, q_goal=QG, duration=T, knots=20, cost="joint", v_max=None, via=[via])
    G = arm.fk(traj.at(t)[0])
    assert np.linalg.norm(G[:3, 3] - target[:3, 3]) == pytest.approx(0.01, abs=1e-7)
    R = target[:3, :3].T @ G[:3, :3]
    assert np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)) == pytest.approx(0.1, abs=1e-6)
    rec = traj.info["via"][0]
    assert rec["error"] == pytest.approx(0.01, abs=1e-7) and rec["rot_error"] == pytest.approx(0.1, abs=1e-6)


def test_hand_cost_free_time_is_locally_optimal(arm):
    vias, _ = via_points(1, seed=6)
    via = Via.hand(arm.position(vias[0]))
    kwargs = dict(q_goal=QG, duration=T, knots=16, cost="hand", v_max=None, joint_weight=1e-2)
    traj = min_jerk(arm, Q0, via=[via], **kwargs)
    t = traj.info["via"][0]["t"]
    for dt in (-0.03, 0.03):
        other = min_jerk(arm, Q0, via=[Via.hand(via.value, t=t + dt)], **kwargs)
        assert other.info["cost"] > traj.info["cost"]


def test_via_record_survives_save_and_load(arm, tmp_path):
    vias, times = via_points(2, seed=8)
    traj = min_jerk(
        arm,
        Q0,
        q_goal=QG,
        duration=T,
        knots=20,
        cost="joint",
        v_max=None,
        via=[Via.joint(vias[0]), Via.joint(vias[1], t=times[1])],
    )
    for suffix in (".npz", ".csv"):
        traj.save(tmp_path / f"via{suffix}")
        back = Trajectory.load(tmp_path / f"via{suffix}")
        assert back.info["via"] == traj.info["via"]
        assert back.result.via_solves == traj.info["via_solves"]


@pytest.mark.parametrize(
    "via, match",
    [
        (Via.joint(QG), None),  # a single Via, not a list
        ([QG], "Via"),
        ([Via.joint(QG[:3])], "7 joints"),
        ([Via.joint(QG + 10.0)], "limits"),
        ([Via.joint(QG, t=T)], "T ="),
        ([Via.joint(QG, t=1.0), Via.joint(QG, t=0.5)], "previous"),
        ([Via.joint(QG, t=1.0), Via.joint(QG, t=1.0)], "previous"),
        ([Via.joint(QG)] * (MAX_VIAS + 1), "at most"),
    ],
)
def test_bad_via_points_raise_invalid_input(arm, via, match):
    with pytest.raises(InvalidInput, match=match):
        min_jerk(arm, Q0, q_goal=QG, duration=T, knots=10, cost="joint", via=via)


@pytest.mark.parametrize(
    "make",
    [
        lambda: Via.joint([0.1, np.nan]),
        lambda: Via.joint("abc"),
        lambda: Via.hand([0.1, 0.2]),
        lambda: Via.hand(np.eye(4) * 2),
        lambda: Via.hand([0.1, 0.2, 0.3], rot_tol=0.1),
        lambda: Via.hand(np.eye(4), rot_tol=np.pi),
        lambda: Via.joint([0.1], tol=-1.0),
        lambda: Via.joint([0.1], t=-1.0),
        lambda: Via.joint([0.1], t=0.0),
        lambda: Via.joint([0.1], stop="yes"),
        lambda: Via("elbow", [0.1]),
    ],
)
def test_bad_via_fields_raise_invalid_input(make):
    with pytest.raises(InvalidInput):
        make()


def test_hand_via_with_a_qp_solver_is_refused(arm):
    with pytest.raises(InvalidInput, match="ipopt"):
        min_jerk(
            arm,
            Q0,
            q_goal=QG,
            duration=T,
            knots=10,
            cost="joint",
            solver="qp",
            via=[Via.hand(arm.position(QG), t=1.0)],
        )


def test_an_unreachable_hand_via_is_not_returned(arm):
    """A hand position beyond the arm's reach: no motion is returned, the via point named (not a miss).

    Its IK proves it out of reach (5 m from the base), before any solve (IPOPT's SolverError
    before, naming no via point).
    """
    with pytest.raises(Unreachable, match=r"via\[0\] \(hand position via point \(t = 1 s\)\)") as err:
        min_jerk(
            arm, Q0, q_goal=QG, duration=T, knots=10, cost="joint", via=[Via.hand([5.0, 0.0, 0.0], t=1.0)]
        )
    assert err.value.index == 0


@hypothesis.given(
    st.lists(st.floats(0.0, 1.0), min_size=3, max_size=6),
    st.lists(st.floats(0.0, 0.6), min_size=3, max_size=6),
)
@hypothesis.settings(max_examples=60, deadline=None)
def test_spread_times_keep_the_floors_next_to_stops(chords, wanted):
    """Free via points between two stops: each gap ≥ its floor capped at 1 / (m + 1), in order.

    Floors the chord shares already keep leave the times as without them.
    """
    from planner.trajopt.via import MIN_GAP, spread_times

    m = min(len(chords), len(wanted)) - 1
    points = np.r_[0.0, np.cumsum(chords[: m + 1])][:, None]
    floors = np.array(wanted[: m + 1])
    s = spread_times([Via.joint(Q0)] * m, points, T, floors=floors)
    gaps = np.diff(np.r_[0.0, s, 1.0])
    cap = np.clip(floors, 2 * MIN_GAP, 1.0 / (m + 1))
    assert np.all(gaps >= cap - 1e-12) and gaps.sum() == pytest.approx(1.0)
    unfloored = spread_times([Via.joint(Q0)] * m, points, T)
    if np.all(np.diff(np.r_[0.0, unfloored, 1.0]) >= cap):  # floors already kept: the times unchanged
        np.testing.assert_allclose(s, unfloored, atol=1e-12)
