"""SrsIK on an arm SRS only to a misfit, at the shoulder and the stretched elbow at once (issue 18, family 3).

pybullet's iiwa 14 written with 11 decimals (SrsIK, misfit 4.9e-12), θ2 and θ4 both within
1e-9 … 1e-6 of 0 (axes 1, 3 and 5 nearly on one line: only q1 + q3 + q5 is well determined),
q1 and q7 on their limits. There the ideal closed form's row at q's own arm angle, with q1 on its
limit, can have no real counterpart within the limits that the polish reaches (seen: 1.3e-7 m off
after it), and ``solve`` raised SolverError ("a bug of the IK") for it. Truths: Pinocchio's FK of
every row, the configuration q the pose came from, the numeric IK without the closed form.
"""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from test_ik_srs_exact import assert_no_farther, assert_solution
from test_ik_srs_rounded import iiwa_urdf

import planner as pl
from planner.ik import analytic
from planner.ik.srs import SrsIK


@pytest.fixture(scope="module")
def rounded11(tmp_path_factory):
    path = tmp_path_factory.mktemp("double_singular") / "iiwa_11.urdf"
    path.write_text(iiwa_urdf(11))
    arm = pl.robots.from_urdf(str(path), tip="tool0")
    ik = analytic(arm)
    assert isinstance(ik, SrsIK) and ik.params.misfit > 1e-12
    return arm, ik


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    u=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7),
    ends=st.tuples(st.sampled_from([0.0, 1.0]), st.sampled_from([0.0, 1.0])),
    theta=st.tuples(st.sampled_from([-1.0, 1.0]), st.sampled_from([-1.0, 1.0])),
    exponents=st.tuples(st.floats(-9.0, -6.0), st.floats(-9.0, -6.0)),
    r=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7),
)
@example(  # the draw that raised SolverError (q1 on its lower limit, q7 on its upper one)
    u=[0.0, 0.29784065070553234, 0.43581556922089815, 0.3002809821711031, 0.9871196719403582]
    + [0.0357894041334017, 1.0],
    ends=(0.0, 1.0),
    theta=(1.0, 1.0),
    exponents=(math.log10(2.2161008453794548e-08), math.log10(9.23682048301532e-07)),
    r=[0.7005353731103469, 0.05855102570650361, 0.018527652409945694, 0.9899769907693461, 0.7061463128242802]
    + [0.13705110599182313, 0.1685615955049128],
)
def test_solve_at_both_singularities_answers_solutions(rounded11, u, ends, theta, exponents, r):
    """At q's and nearest's arm angles solve answers solutions (no SolverError); nearest beats q."""
    arm, ik = rounded11
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    q[0], q[6] = (arm.lower[j] + e * (arm.upper[j] - arm.lower[j]) for j, e in ((0, ends[0]), (6, ends[1])))
    q[5] = math.copysign(max(abs(q[5]), 0.05), q[5])
    q[1], q[3] = theta[0] * 10.0 ** exponents[0], theta[1] * 10.0 ** exponents[1]
    T = arm.fk(q)
    q_ref = arm.lower + np.array(r) * (arm.upper - arm.lower)
    qn = ik.nearest(T, q_ref)
    assert_solution(arm, qn, T)
    for x in (q, qn):
        for row in ik.solve(T, ik.arm_angle(x)[0]):
            assert_solution(arm, row, T)
    assert_no_farther(arm, T, q, q_ref, qn)
