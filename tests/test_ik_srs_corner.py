"""SrsIK at its corner: the elbow stretched and both triples aligned (θ2, θ4, θ6 within 1e-6 of 0).

The family of issue 18: θ2, θ6 ∈ {0} ∪ ±[1e-12, 1e-6], θ4 ∈ ±[1e-12, 1e-6] (log-uniform),
the other joints and q_ref uniform in the limits, on the iiwa 14 (:func:`planner.robots.iiwa14`)
and pybullet's URDF of it with π/2 written to 11 decimals. The truths: the arm's own Pinocchio
FK (q, the configuration the pose came from, is a known solution) and, where θ2 or θ6 is
exactly 0, the members of the pair families θ1 + θ3, θ5 + θ7 nearest q_ref (written here,
:func:`test_ik_srs_family._family_optimum`), each checked by FK before it is used.
"""

import math

import numpy as np
import pytest
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from test_ik_srs_family import (
    _family_optimum,
    arms,  # noqa: F401 (the fixture: nominal or rounded iiwa 14)
)
from test_ik_srs_rounded import in_limits, pose_error, slack

from planner.ik.srs import corner


@st.composite
def corner_cases(draw):
    """(digits, q fractions, (q2, q4, q6), q_ref fractions) of the family (module docstring)."""

    def small(zero: bool) -> float:
        if zero and draw(st.booleans()):
            return 0.0
        return draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** -draw(st.floats(6.0, 12.0))

    digits = draw(st.sampled_from([None, 11]))
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    ref = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    return digits, u, (small(True), small(False), small(True)), ref


def _case(make, case):
    digits, u, small, ref = case
    arm, ik = make(digits)
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    q[[1, 3, 5]] = small
    q_ref = arm.lower + np.array(ref) * (arm.upper - arm.lower)
    return arm, ik, q, arm.fk(q), q_ref


def _check(make, case):
    """Check that nearest is verified and no farther than q or an exact pair-family member (+ slack)."""
    arm, ik, q, T, q_ref = _case(make, case)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    dn = float(np.linalg.norm(qn - q_ref))
    known = [q]
    for j, (i, k) in ((1, (0, 2)), (5, (4, 6))):
        if q[j] == 0.0:  # that pair's axes coincide exactly: its members are solutions
            known += [_family_optimum(x, q_ref, arm.lower, arm.upper, i, k) for x in list(known)]
    for x in known:
        assert pose_error(arm, x, T) <= 1e-10 and in_limits(arm, x)  # a solution (rounded arm: ~1e-12)
        assert dn <= np.linalg.norm(x - q_ref) + slack(arm, qn, T) + 1e-9


@derandomized(3)
@given(corner_cases())
def test_corner_nearest_is_no_farther_than_the_known_solutions(arms, case):  # noqa: F811 (the fixture)
    """The family of issue 18 at the corner: no farther than q and the exact pair members."""
    _check(arms, case)


@pytest.mark.slow
@derandomized(200)
@given(corner_cases())
def test_corner_nearest_is_no_farther_than_the_known_solutions_200(arms, case):  # noqa: F811 (the fixture)
    """The same over 200 examples."""
    _check(arms, case)


def test_both_pairs_exact_elbow_off_the_chain(arms):  # noqa: F811 (the fixture)
    """θ2 = θ6 = 0 exactly, θ4 = −1e-8 from stretched, q_ref on its lower limits (nominal iiwa).

    Found by the 200-example run: every closed-form candidate failed its check, and of the
    rescue's seeds the chain members (θ4 exactly stretched) settled 4.449 from q_ref, where the
    exact pair members reach 4.374. The chain members are now also finished with θ2 and θ6
    held aligned (θ4 free), which puts them on the pair families before the descent.
    """
    case = (None, [0.25041719231875265, 0.0, 0.1593371213249211, 0.0, 0.75, 0.0, 0.0078125],
            (0.0, -1e-08, 0.0), [0.125, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0])  # fmt: skip
    _check(arms, case)


@derandomized(6)
@given(corner_cases(), st.floats(-math.pi, math.pi))
def test_corner_rows_reproduce_the_pose(arms, case, s):  # noqa: F811 (the fixture)
    """Every row of the shoulder-sum closed form at the pose's θ4 is a solution by the arm's FK.

    Signed rows (|ε| > FREE_EPS) to 1e-12 (+ 100 × the misfit of a rounded arm); free-pair rows
    (the pair's member nearest q_ref, where |ε| ≤ FREE_EPS) to 4 FREE_EPS m more: moving θ_i
    along the pair moves the pose by at most 2 |ε| · reach (reach < 1.5 m). At a drawn s and at
    q's own shoulder sum q1 + q3.
    """
    arm, ik, q, T, q_ref = _case(arms, case)
    form = corner.Corner(ik.form, (0.0, 0.0))
    theta4 = float(ik.form.setup(T[None]).theta4[0, 0])
    for at in (s, q[0] + q[2]):
        Q = corner.configurations(form, T, theta4, np.array([at]), arm.lower, arm.upper, q_ref, np.ones(7))[0]
        parts = form.parts(T, theta4, np.array([at]))
        for m, (g2, g6) in enumerate(corner.MODES):
            if not np.isfinite(Q[m]).all():
                continue
            free = (g2 == 0 and parts["eps"][0] > 0) or (g6 == 0 and parts["eps_w"][0] > 0)
            exact = 1e-12 + 100.0 * ik.params.misfit  # a rounded arm is SRS to its misfit (~1e-12)
            assert pose_error(arm, Q[m], T) <= (4 * corner.FREE_EPS + exact if free else exact), (
                m,
                Q[m].tolist(),
            )
