"""Every answer of the closed form on a near-structured SRS arm is a solution (issue 18, family 3).

A *solution* of T is a q within the limits whose FK reproduces T to SOLUTION_TOL = 1e-12
(docs/closed_forms.md, "What counts as a solution"). The arms: the iiwa 14 in pybullet's form
(tests/test_ik_srs_rounded.py) with π-constants written to 6, 8 and 11 decimals (6 and 8: a
NearIK of the ideal SRS arm; 11: SrsIK on the arm itself, misfit 4.9e-12), through
``planner.ik.analytic``. The poses: configurations with several joints on their limits and
θ2, θ4 or θ6 within 1e-12 … 1e-6 of 0 (where Newton within the limits can stall short of
1e-12). The truths: the arm's own Pinocchio FK, the configuration the pose came from (a
solution), and the numeric IK from q_ref without the closed form (tol 1e-12).
"""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from test_ik_srs_rounded import iiwa_urdf, pose_error

import planner as pl
from planner.errors import NotConverged
from planner.ik import analytic, solve_numeric
from planner.ik.srs import SrsIK
from planner.ik.srs.solver import SOLUTION_TOL

_ARMS: dict = {}


@pytest.fixture(scope="module")
def rounded_ik(tmp_path_factory):
    """rounded_ik(digits) → (arm, analytic(arm)) of pybullet's iiwa 14 written with that many decimals."""
    folder = tmp_path_factory.mktemp("exact_urdfs")

    def make(digits):
        if digits not in _ARMS:
            path = folder / f"iiwa_{digits}.urdf"
            path.write_text(iiwa_urdf(digits))
            arm = pl.robots.from_urdf(str(path), tip="tool0")
            _ARMS[digits] = (arm, analytic(arm))
        return _ARMS[digits]

    return make


def assert_solution(arm, q, T) -> None:
    assert pose_error(arm, q, T) <= SOLUTION_TOL
    assert np.all(q >= arm.lower) and np.all(q <= arm.upper)


@st.composite
def on_limits_near_singular(draw):
    """(digits, q fractions, the near-singular joints and offsets, q_ref fractions)."""
    digits = draw(st.sampled_from([6, 8, 11]))
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    bound = draw(st.lists(st.sampled_from([0, 2, 4, 6]), min_size=2, max_size=4, unique=True))
    for j in bound:  # several joints on a limit
        u[j] = draw(st.sampled_from([0.0, 1.0]))
    singular = draw(st.lists(st.sampled_from([1, 3, 5]), min_size=1, max_size=2, unique=True))
    offsets = {j: draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** -draw(st.floats(6.0, 12.0)) for j in singular}
    ref = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    return digits, u, offsets, ref


def _every_answer_is_a_solution(rounded_ik, case) -> None:
    """The answers of nearest and solve (at the arm angles of q and of the answer) are solutions.

    And nearest is no farther from q_ref than the configuration the pose came from, nor than
    the numeric IK's answer (+1e-9; both solutions, so no allowance for a pose error), for
    SrsIK (11 decimals) and NearIK (6, 8) alike.
    """
    digits, u, offsets, ref = case
    arm, ik = rounded_ik(digits)
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    for j in (1, 3, 5):  # the others at least 0.05 rad from singular
        q[j] = offsets[j] if j in offsets else math.copysign(max(abs(q[j]), 0.05), q[j])
    T = arm.fk(q)
    q_ref = arm.lower + np.array(ref) * (arm.upper - arm.lower)
    qn = ik.nearest(T, q_ref)
    assert_solution(arm, qn, T)
    for x in (q, qn):
        for row in ik.solve(T, ik.arm_angle(x)[0]):
            assert_solution(arm, row, T)
    assert_no_farther(arm, T, q, q_ref, qn)


def assert_no_farther(arm, T, q, q_ref, qn) -> None:
    """Assert that nearest's answer qn is no farther from q_ref than q nor the numeric IK's (+1e-9)."""
    dn = float(np.linalg.norm(qn - q_ref))
    assert dn <= float(np.linalg.norm(q - q_ref)) + 1e-9
    try:
        qm = solve_numeric(arm, T, q_ref, closed_form=False, tol=1e-12)
    except NotConverged:  # no numeric answer to compare with
        return
    assert_solution(arm, qm, T)
    assert dn <= float(np.linalg.norm(qm - q_ref)) + 1e-9


@settings(derandomize=True, deadline=None, max_examples=40)
@given(on_limits_near_singular())
def test_every_answer_is_a_solution(rounded_ik, case):
    """40 draws (:func:`_every_answer_is_a_solution`)."""
    _every_answer_is_a_solution(rounded_ik, case)


@pytest.mark.slow
@settings(derandomize=True, deadline=None, max_examples=300)
@given(on_limits_near_singular())
def test_every_answer_is_a_solution_300(rounded_ik, case):
    """The same over 300 draws."""
    _every_answer_is_a_solution(rounded_ik, case)


def test_near_ik_known_miss(rounded_ik):
    """Found by the 300-draw run: 8 decimals (NearIK), θ2 = −1e-6, every joint on a limit.

    nearest answered a solution 7.4392597 from q_ref, farther than the configuration the pose
    came from (6.2928738) and than solve_numeric's (7.4390393): that one is an isolated point of
    the real arm's solutions at a corner of the box, whose ideal counterpart (1e-9 … 5e-9 beyond
    the limits) only the widened ideal arm's ranked candidates reach (NearIK._ranked).
    """
    arm, ik = rounded_ik(8)
    q = arm.lower + np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]) * (arm.upper - arm.lower)
    q[1] = -1e-6
    T = arm.fk(q)
    qn = ik.nearest(T, arm.lower)
    assert_solution(arm, qn, T)
    assert np.linalg.norm(qn - arm.lower) <= np.linalg.norm(q - arm.lower) + 1e-9


@st.composite
def corners_near_singular(draw):
    """(digits, q fractions, offsets, q_ref fractions): every joint on a limit but θ2, θ4 or θ6 near 0.

    6 or 8 decimals (NearIK); one or two of θ2, θ4, θ6 within 1e-12 … 1e-6 of 0 (either sign),
    every other joint on a limit; q_ref a corner of the box or anywhere in it.
    """
    digits = draw(st.sampled_from([6, 8]))
    u = [draw(st.sampled_from([0.0, 1.0])) for _ in range(7)]
    singular = draw(st.lists(st.sampled_from([1, 3, 5]), min_size=1, max_size=2, unique=True))
    offsets = {j: draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** -draw(st.floats(6.0, 12.0)) for j in singular}
    fractions = draw(st.sampled_from([st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)]))
    ref = draw(st.lists(fractions, min_size=7, max_size=7))
    return digits, u, offsets, ref


@settings(derandomize=True, deadline=None, max_examples=40)
@given(corners_near_singular())
@example(case=(6, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], {3: -1e-7}, [0.0] * 6 + [1.0]))
@example(case=(6, [0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0], {3: -1e-7}, [0.0] * 7))
@example(case=(8, [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0], {1: 1.6e-10}, [0.9, 0.1, 0.0, 0.5, 0.0, 1.0, 0.9]))
def test_near_ik_nearest_at_corners(rounded_ik, case):
    """Next to singular configurations at corners of the box NearIK's nearest is no farther than q or numeric.

    There the real arm's solution can be an isolated point (the solutions leave the box at
    once), whose ideal counterpart lies beyond the limits by up to the stretched elbow's band
    (NearIK._pose_widening); or the exact solutions lie just beyond a limit and those within it
    reproduce T to 5e-13 at best (NearIK._in_band). The examples are draws of this family that
    failed before: 7.3773 from q_ref where q is 4.6832; NotConverged where q is a solution;
    6.0440 where the numeric IK's answer is 6.0422 (the 40 draws passed there too: ~3 % of such
    draws missed, 2 of 40 corner poses of a fresh seed).
    """
    digits, u, offsets, ref = case
    arm, ik = rounded_ik(digits)
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    for j, x in offsets.items():
        q[j] = x
    T = arm.fk(q)
    q_ref = arm.lower + np.array(ref) * (arm.upper - arm.lower)
    qn = ik.nearest(T, q_ref)
    assert_solution(arm, qn, T)
    assert_no_farther(arm, T, q, q_ref, qn)


def test_misfit_rows_and_samples_are_solutions(rounded_ik):
    """On the 11-decimal file (SrsIK, misfit 4.9e-12) solve_all, solve_batch and follow answer solutions.

    Before, every row of the ideal closed form reproduced its pose to 5e-12 … 1e-11 only.
    """
    arm, ik = rounded_ik(11)
    assert isinstance(ik, SrsIK) and ik.params.misfit > 1e-12
    rng = np.random.default_rng(11)
    Q = rng.uniform(arm.lower, arm.upper, size=(12, 7))
    Ts = np.array([arm.fk(q) for q in Q])
    for T in Ts[:4]:
        for row in ik.solve_all(T, per_interval=3):
            assert_solution(arm, row, T)
    rows, ok = ik.solve_batch(Ts, np.array([ik.arm_angle(q)[0] for q in Q]))
    assert ok.any(axis=1).all()  # each pose's own arm angle has a solution: q's
    for i, b in zip(*np.nonzero(ok), strict=True):
        assert_solution(arm, rows[i, b], Ts[i])
    path = [arm.fk(Q[0] + s * (Q[1] - Q[0])) for s in np.linspace(0.0, 1.0, 6)]
    traj = ik.follow(np.array(path), q0=Q[0])
    for q, T in zip(traj.q, path, strict=True):
        assert_solution(arm, q, T)
