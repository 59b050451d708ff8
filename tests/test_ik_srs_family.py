"""SrsIK.nearest within 1e-12 … 1e-6 of aligned axes: no farther than the aligned family's optimum.

At q2 = 0 (q6 = 0) the iiwa's axes 1 and 3 (5 and 7) coincide and the pose fixes only
θ1 + θ3 (θ5 + θ7). A configuration q with |q2| (|q6|) within 1e-12 … 1e-6 of 0 is a solution
of its pose; moving (θ1, θ3) along θ1 + θ3 = q1 + q3 (mod 2π) keeps the pose to
~|q2| · |Δθ|. The truth, written here independently of the solver: the member of that
family nearest q_ref within the limits (a quadratic on each 2π-shifted segment), scored with
q's other joints; nearest must be no farther (+ 20 |q2| + 1e-9: the member is a solution only
to O(|q2|)), reproduce the pose and be within the limits.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_ik_srs_rounded import iiwa_urdf, in_limits, pose_error

import planner as pl
from planner.ik.srs import SrsIK

_ARMS: dict = {}


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """arms(digits) → (arm, SrsIK): the nominal iiwa 14 (None) or pybullet's rounded URDF."""
    folder = tmp_path_factory.mktemp("family_urdfs")

    def make(digits):
        if digits not in _ARMS:
            if digits is None:
                arm = pl.robots.iiwa14()
            else:
                path = folder / f"iiwa_{digits}.urdf"
                path.write_text(iiwa_urdf(digits))
                arm = pl.robots.from_urdf(str(path), tip="tool0")
            _ARMS[digits] = (arm, SrsIK(arm))
        return _ARMS[digits]

    return make


def _family_optimum(q, ref, lower, upper, i, k) -> np.ndarray:
    """Return q with (q_i, q_k) replaced by the point of q_i + q_k = s (mod 2π) in the box nearest (r_i, r_k).

    On the segment x + y = s + 2πn, x ∈ [max(lo_i, c − hi_k), min(hi_i, c − lo_k)] (c the
    shifted sum), (x − r_i)² + (c − x − r_k)² is least at x = (r_i + c − r_k)/2 clipped.
    """
    s = q[i] + q[k]
    best, out = math.inf, None
    for n in range(-3, 4):
        c = s + 2.0 * math.pi * n
        lo, hi = max(lower[i], c - upper[k]), min(upper[i], c - lower[k])
        if lo > hi:
            continue
        x = min(max(0.5 * (ref[i] + c - ref[k]), lo), hi)
        v = (x - ref[i]) ** 2 + (c - x - ref[k]) ** 2
        if v < best:
            best, out = v, (x, c - x)
    p = q.copy()
    p[i], p[k] = out
    return p


@st.composite
def aligned_cases(draw):
    """(digits, the aligned middle joint 1 or 5, q fractions, its offset [rad], q_ref fractions)."""
    digits = draw(st.sampled_from([None, 11]))
    joint = draw(st.sampled_from([1, 5]))
    # q off its limits by 1 % of the range: a family member's real neighbour (O(offset) away)
    # is then within them too (at a limit the nearest in-limit solution can be far from it)
    u = draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7))
    offset = draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** -draw(st.floats(6.0, 12.0))
    ref = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    return digits, joint, u, offset, ref


def _check(arms, case):
    digits, joint, u, offset, ref = case
    arm, ik = arms(digits)
    lower, upper = arm.lower, arm.upper
    q = lower + np.array(u) * (upper - lower)
    for j in (1, 3, 5):  # the other middle joints and the elbow at least 0.05 rad from singular
        q[j] = offset if j == joint else math.copysign(max(abs(q[j]), 0.05), q[j])
    T = arm.fk(q)
    q_ref = lower + np.array(ref) * (upper - lower)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    dn = float(np.linalg.norm(qn - q_ref))
    assert dn <= np.linalg.norm(q - q_ref) + 1e-9
    i, k = (0, 2) if joint == 1 else (4, 6)
    member = _family_optimum(q, q_ref, lower, upper, i, k)
    # the member is a solution only to ~|offset| · |Δθ|: the arm's real solutions near it are
    # O(|offset|) away in joint space (seen: up to 7.6 |offset|), so it may be that much nearer
    assert dn <= np.linalg.norm(member - q_ref) + 20.0 * abs(offset) + 1e-9


@settings(derandomize=True, deadline=None, max_examples=30)
@given(aligned_cases())
def test_nearest_is_no_farther_than_the_aligned_family_optimum(arms, case):
    """|q2| or |q6| within 1e-12 … 1e-6: nearest ≤ the family's nearest member (and ≤ |q − q_ref|)."""
    _check(arms, case)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="open: its derandomized examples include test_known_miss_member_on_a_limit (fails on main too)",
)
@settings(derandomize=True, deadline=None, max_examples=400)
@given(aligned_cases())
def test_nearest_is_no_farther_than_the_aligned_family_optimum_400(arms, case):
    """The same over 400 examples."""
    _check(arms, case)


@pytest.mark.xfail(strict=True, reason="open: the member's allowance 20 |offset| is short by 1e-7 here")
def test_known_miss_member_on_a_limit(arms):
    """Found by the 400-example run: nominal iiwa, θ2 = 1e-6, θ3 on its lower limit.

    nearest answers 2.9799861 from q_ref; the family member is at 2.9799659 and the check
    allows 20 |offset| = 2e-5 more: over by 1.2e-7. The member polished by Newton on the
    arm's FK and descended toward q_ref lands on nearest's answer (to 1e-15): no exact
    solution nearer was found; the member's own error (O(|offset| · |Δθ|)) is 20.1 |offset|
    with a joint on its limit, beyond the 7.6 |offset| seen before. Open: a truth for this
    check that is exact (the member is not a solution) without that allowance.
    """
    _check(
        arms,
        (None, 1, [0.5, 0.5, 0.75, 0.484375, 0.03125, 0.75, 0.5], 1e-06, [0.5, 0.0, 0.0, 0.5, 0.0, 1.0, 0.5]),
    )


def test_the_reported_case(arms):
    """Issue 18's case: the rounded iiwa at q2 = −1e-9, where nearest returned 3.7744 (family: 3.667)."""
    arm, ik = arms(11)
    lower, upper = arm.lower, arm.upper
    q = lower + np.array([0.75, 0, 0.75, 0, 0, 0, 0]) * (upper - lower)
    q[1] = -1e-9  # q4 = q6 = their lower limits, −120°
    T = arm.fk(q)
    q_ref = lower + np.array([0.75, 0.75, 0.375, 0, 0, 1, 0.5]) * (upper - lower)
    qn = ik.nearest(T, q_ref)
    member = _family_optimum(q, q_ref, lower, upper, 0, 2)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(member - q_ref) + 1e-9
