"""The via configurations of hand-pose via points: each reproduces its pose, and none jumps a branch.

``_ik_configurations`` (planner/trajopt/min_jerk.py) gives the joint-cost guess and the reduced
solve their configurations. The truths: the hand by forward kinematics, the joint limits, and
the Panda's closed-form path following (:func:`planner.ik.panda.follow.follow`) along the
straight hand path between two via points a few centimetres apart (an approach, a retreat):
from the chosen configuration it continues without a jump, onto the branch of the chosen next
configuration. (The greedy choice, each IK nearest to the previous configuration, fails this
on the reproduced variant: the lift 0.10 m above the grasp lies on another wrist branch.)
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner as pl
import planner.trajopt.min_jerk  # noqa: F401  (the module: the package exports the function)
from planner.ik import analytic
from planner.problems.tasks import optimal
from tests.test_problems_pick_variants import load, panda_variant, verify

min_jerk_module = sys.modules["planner.trajopt.min_jerk"]


def _configurations(path):
    problem = load(path)
    task = problem.task
    pb = min_jerk_module._problem(
        problem.arm, problem.q0, task.target, None, task.duration, task.knots, "hand", "arm",
        None, None, None, None, 1e-4, list(task.via),
    )  # fmt: skip
    return problem.arm, pb, min_jerk_module._ik_configurations(pb)


def _check(arm, pb, configurations) -> None:
    assert configurations is not None and len(configurations) == len(pb.via)
    ik = analytic(arm)
    for q, v in zip(configurations, pb.via, strict=True):
        assert v.kind == "pose" and arm.within_limits(q, tol=0.0)
        T = arm.fk(q)
        assert np.linalg.norm(T[:3, 3] - v.value[:3, 3]) < 1e-9
        assert np.linalg.norm(T[:3, :3] - v.value[:3, :3]) < 1e-9
    for k in range(len(pb.via) - 1):
        A, B = pb.via[k].value, pb.via[k + 1].value
        if np.linalg.norm(A[:3, 3] - B[:3, 3]) > 0.15 or np.linalg.norm(A[:3, :3] - B[:3, :3]) > 1e-9:
            continue  # not an approach or a retreat: a transfer, no straight path to follow
        s = np.linspace(0.0, 1.0, 201)
        Ts = np.repeat(A[None], s.size, axis=0)
        Ts[:, :3, 3] = A[:3, 3] + s[:, None] * (B[:3, 3] - A[:3, 3])
        path = ik.follow(Ts, q0=configurations[k])
        assert np.allclose(path.q[0], configurations[k], atol=1e-9)
        assert path.info["jumps"] == [], f"via {k} -> {k + 1}: the hand path jumps a branch"
        end = ik.follow(B[None], q0=configurations[k + 1])
        assert np.allclose(end.q[0], configurations[k + 1], atol=1e-9)
        branch = path.extras["branch"][-1, 0]
        assert branch == end.extras["branch"][0, 0], f"via {k} -> {k + 1}: another branch"


def test_the_lift_stays_on_the_grasps_branch(tmp_path):
    """Approach 0.02 m / retreat 0.10 m: the greedy IK put the lift on another wrist branch.

    (Its grasp had joint 6 at 3.631 rad, 0.12 rad from the limit: the lift's joint 5 went
    from −0.17 to −2.75 rad.)
    """
    arm, pb, configurations = _configurations(panda_variant(tmp_path, approach=0.02, retreat=0.10))
    _check(arm, pb, configurations)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    approach=st.sampled_from([0.02, 0.04, 0.06, 0.08, 0.10, 0.12]),
    retreat=st.sampled_from([0.02, 0.04, 0.06, 0.08, 0.10, 0.12]),
    turn=st.sampled_from([-30.0, -15.0, 0.0, 15.0, 30.0]),
)
def test_via_configurations_of_variants(tmp_path, approach, retreat, turn):
    """Held-out approach, retreat and turn: every configuration on its pose, no jump on the short paths."""
    variant = panda_variant(tmp_path, approach=approach, retreat=retreat, turn=turn)
    arm, pb, configurations = _configurations(variant)
    _check(arm, pb, configurations)


def test_the_guess_ends_near_the_last_via_point(tmp_path):
    """Approach 0.02 m / retreat 0.08 m: solved (verified) on its 21 knots.

    The guess's end was the IK of the target nearest q0: 2.49 rad of joint 1 from the place
    configuration, more than its v_max allows in the last 2 s segment; now the IK nearest the
    place configuration when that one is reached sooner at v_max.
    """
    problem = load(panda_variant(tmp_path, approach=0.02, retreat=0.08))
    traj = optimal(problem, problem.task)
    assert traj.info["knots_tried"] == [problem.task.knots] == [21]
    verify(problem, traj)


def test_near_equal_sequences_keep_the_forward_pass():
    """ARMAR through the via benchmark's 5 hand positions (seed 4): both passes on one branch.

    The backward pass saves 1.7 % of the forward pass's move time there (0.01–0.02 rad apart):
    the forward pass stays (each configuration the IK nearest the previous one, computed here),
    and the hand-cost Newton run from it converges (the near-equal choice was declined to IPOPT
    after its 40 steps).
    """
    import planner as pl
    from planner.ik import solve_numeric
    from planner.trajopt.via import Via

    arm = pl.robots.armar7()
    q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
    qg = np.array([0.5, 0.1, -0.8, 0.9, 1.5, -0.1, 0.2])
    rng = np.random.default_rng(4)
    positions = [arm.position(q0 + (qg - q0) * (i + 1) / 6 + rng.uniform(-0.1, 0.1, 7)) for i in range(5)]
    times = 2.0 * np.arange(1, 6) / 6
    via = [Via.hand(p, t=t) for p, t in zip(positions, times, strict=True)]
    pb = min_jerk_module._problem(
        arm, q0, arm.position(qg), None, 2.0, 50, "hand", None, None, None, None, None, 1e-4, via
    )  # fmt: skip
    forward, q = [], q0
    for p in positions:
        q = np.asarray(solve_numeric(arm, p, q), dtype=float)
        forward.append(q)
    chosen = min_jerk_module._ik_configurations(pb)
    np.testing.assert_array_equal(np.array(chosen), np.array(forward))
    for q, p in zip(chosen, positions, strict=True):
        assert np.linalg.norm(arm.position(q) - p) < 1e-9 and arm.within_limits(q, tol=0.0)
    traj = pl.trajopt.min_jerk(
        arm, q0, target=arm.position(qg), duration=2.0, knots=50, v_max=None, via=via, cost="hand"
    )
    assert traj.info["solver"] == "newton"
    for v, t in zip(positions, times, strict=True):
        assert np.linalg.norm(arm.position(traj.at(t)[0]) - v) < 1e-9


def _guess(path, knots):
    """The joint-cost guess (:func:`_joint_guess`) of a variant on ``knots``, as min_jerk builds it."""
    from planner.ik import solve_numeric

    problem = load(path)
    task = problem.task
    pb = min_jerk_module._problem(
        problem.arm, problem.q0, task.target, None, task.duration, knots, "joint", "arm",
        None, None, None, None, 1e-4, list(task.via),
    )  # fmt: skip
    configurations = min_jerk_module._ik_configurations(pb)
    q_end = min_jerk_module._nearer_end(
        pb, solve_numeric(problem.arm, task.target, problem.q0), configurations[-1]
    )
    return problem, pb, configurations, q_end, min_jerk_module._joint_guess(pb, q_end, configurations)


def _check_guess(problem, pb, configurations, q_end, guess) -> None:
    """The guess's motion: through the configurations at its times, within the limits and v_max."""
    from planner.trajopt.transcription import Solution

    assert guess is not None
    x, s = guess
    sol = Solution.from_normalized(pb.layout, x, pb.duration)
    times = np.asarray(s) * pb.duration
    q, qd = sol.sample(times)[:2]
    np.testing.assert_allclose(q, np.array(configurations), atol=1e-9)
    for v, t, vel in zip(pb.via, times, qd, strict=True):
        if v.t is not None:
            assert t == pytest.approx(v.t, abs=1e-12)
        if v.stop:
            assert np.max(np.abs(vel)) <= 1e-6
    dense = np.linspace(0.0, pb.duration, int(round(pb.duration / 1e-3)) + 1)
    Q, QD = sol.sample(dense)[:2]
    arm = problem.arm
    assert np.all(Q >= arm.lower - 1e-9) and np.all(Q <= arm.upper + 1e-9)
    assert np.all(np.abs(QD) <= arm.v_max * (1.0 + 1e-9))
    np.testing.assert_allclose(Q[[0, -1]], [problem.q0, q_end], atol=1e-9)


def test_via_configurations_keep_off_the_limits(tmp_path):
    """Approach 0.03 m, turned −6.6°, lowered 0.031 m: the IK nearest q0 had joints on their limits.

    (Joint 2 at −1.7628 rad at the pre-grasp and the lift, joint 6 at 3.7525 at the pre-place:
    the guess's QP was infeasible on every grid, and so was IPOPT.) Now each configuration
    is off the limits (``_IK_MARGIN``, 0.05 rad, inside them), and the guess's QP on 51 knots has a motion.
    """
    path = panda_variant(
        tmp_path, approach=0.03, retreat=0.057, durations=(2.5, 4.0, 6.0), turn=-6.6, lift=-0.031
    )
    problem, pb, configurations, q_end, guess = _guess(path, 51)
    _check(problem.arm, pb, configurations)
    inside = np.array([[q - problem.arm.lower, problem.arm.upper - q] for q in configurations])
    assert np.min(inside) >= 0.01, f"a configuration {np.min(inside):.3g} rad from a limit"
    _check_guess(problem, pb, configurations, q_end, guess)


def test_the_guess_times_the_free_via_points_by_the_moves(tmp_path):
    """Durations 1.5 s each: the reach 0 → pre-grasp → grasp is 1.069 s + 0.246 s at v_max.

    The QP's time search started the pre-grasp at 0.76 s, where v_max cannot hold, and found
    no start (no guess; IPOPT then stalled on 22, 43 and 85 knots). The free times placed by
    the moves (:func:`_move_times`) give a motion on 85 knots.
    """
    path = panda_variant(tmp_path, durations=(1.5, 1.5, 1.5))
    problem, pb, configurations, q_end, guess = _guess(path, 85)
    _check_guess(problem, pb, configurations, q_end, guess)
    times = min_jerk_module._move_times(pb, q_end, configurations)
    moves = np.max(
        np.abs(np.diff(np.array([problem.q0, *configurations]), axis=0)) / problem.arm.v_max, axis=1
    )
    assert times[0] >= moves[0] and times[1] - times[0] >= moves[1]  # each move has its time at v_max


def _kept_off_the_limits(arm):
    """Yield (q, T, _off_the_limits's answer) for 4 seeded q with joint 1 0.01 rad inside its lower limit.

    The other joints are well inside; each answer is checked to reproduce T (Pinocchio FK,
    1e-9) and to keep every joint ``_IK_MARGIN`` inside the limits.
    """
    m = min_jerk_module._IK_MARGIN
    rng = np.random.default_rng(7)
    for _ in range(4):
        q = rng.uniform(arm.lower + 0.3, arm.upper - 0.3)
        q[0] = arm.lower[0] + 0.01
        T = arm.fk(q)
        kept = min_jerk_module._off_the_limits(arm, T, q, q)
        assert np.max(np.abs(arm.fk(kept) - T)) <= 1e-9
        assert np.all(kept - arm.lower >= m - 1e-12) and np.all(arm.upper - kept >= m - 1e-12)
        yield q, T, kept


@pytest.mark.parametrize("name", ["iiwa14", "iiwa7"])
def test_via_configurations_of_srs_arms_keep_off_the_limits(name):
    """``_off_the_limits`` on SRS arms (SrsIK's nearest with a margin): off the limits where the pose allows.

    The arm's self-motion moves joint 1 off its limit (:func:`_kept_off_the_limits`). The
    truth: the closed form's rows on a dense ψ grid (50001 per branch) that keep every joint
    0.05 rad inside, the nearest of them to the seed; the answer is no farther. With the
    elbow on its limit no solution keeps it: q comes back unchanged.
    """
    arm = getattr(pl.robots, name)()
    ik = analytic(arm)
    m = min_jerk_module._IK_MARGIN
    psi = np.linspace(-np.pi, np.pi, 50001)
    for q, T, kept in _kept_off_the_limits(arm):
        Q = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0]
        ok = np.all((Q >= arm.lower + m) & (Q <= arm.upper - m), axis=-1)
        assert np.linalg.norm(kept - q) <= np.min(np.linalg.norm(Q - q, axis=-1)[ok]) + 1e-9
    q = 0.5 * (arm.lower + arm.upper)
    q[3] = arm.upper[3]
    np.testing.assert_array_equal(min_jerk_module._off_the_limits(arm, arm.fk(q), q, q), q)


def test_via_configurations_of_a_near_srs_arm_keep_off_the_limits():
    """The roboticstoolbox iiwa 14 (NearIK: its answer is the real arm's local one, not held to a margin).

    Where NearIK's answer does not keep the margin, the numeric IK on the arm with its
    limits shrunk by it does (:func:`_kept_off_the_limits` checks each answer).
    """
    from conftest import rtb_urdf

    arm = pl.robots.from_urdf(
        rtb_urdf("xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"), tip="tool0"
    )
    assert len(list(_kept_off_the_limits(arm))) == 4
