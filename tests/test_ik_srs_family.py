"""SrsIK.nearest within 1e-12 … 1e-6 of aligned axes: no farther than the aligned family's optimum.

At q2 = 0 (q6 = 0) the iiwa's axes 1 and 3 (5 and 7) coincide and the pose fixes only
θ1 + θ3 (θ5 + θ7). A configuration q with |q2| = ε (|q6|) within 1e-12 … 1e-6 of 0 is a
solution of its pose; moving (θ1, θ3) along θ1 + θ3 = q1 + q3 (mod 2π) keeps the pose only
to O(ε). The truth, written here independently of the solver: the member m of that family
nearest q_ref within the limits (a quadratic on each 2π-shifted segment), with q's other
joints, moved onto the arm's exact solutions by Newton on its Pinocchio FK within the limits
(:func:`onto`); nearest must be no farther than that solution p (+ 1e-9), reproduce the pose
and be within the limits.

Why p and not m with an allowance. Write a, b for the outer and middle axes (a ∥ c at the
alignment) and Δ for m's shift of θ1. Then R(a, θ1 + Δ) R(b, ε) R(a, θ3 − Δ) = R(a, θ1)
R(R(a, Δ) b, ε) R(a, θ3): m turns the distal chain by R(R(a, Δ) b, ε) R(b, −ε) against q,
a rotation of angle 2ε |sin(Δ/2)| about a line through S, so ‖e(m)‖ ≤ 2ε |sin(Δ/2)|
√(1 + ‖p_tip − S‖²). The in-limit solution nearest m is δ = J_F⁺ e(m) away to first order
(J_F the Jacobian's columns of the joints not on a limit), so |d(p) − d(m)| ≤ ‖J_F⁺ e(m)‖
≤ ‖e(m)‖ / σ_min(J_F). σ_min(J_F) has no floor over the family (near the stretched elbow,
or with a joint on its limit, it falls to a few 1e-3): no constant c makes c ε a bound. The
20 ε used before was exceeded in the 400-example run (test_member_on_a_limit: 43 ε, the
first-order step and Newton's converged step both 43.07 ε, σ_min(J_F) = 3.4e-3).
"""

import math

import numpy as np
import pinocchio as pin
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


def onto(arm, q, T, iters: int = 60) -> tuple[np.ndarray, float]:
    """Newton from q (7,) onto the solutions of T (4, 4) within the limits: (p, pose_error(p)).

    e = (p* − p(q), log₃(R* R(q)ᵀ)) by Pinocchio, J the tip Jacobian (LOCAL_WORLD_ALIGNED);
    each step δ_F = J_F⁺ e on the joints F not on a limit (least squares, minimum norm), the
    result clipped into the limits, until ‖e‖ ≤ 1e-15 or ``iters`` steps.
    """
    p = np.clip(np.array(q, dtype=float), arm.lower, arm.upper)
    for _ in range(iters):
        F = arm.fk(p)
        e = np.concatenate([T[:3, 3] - F[:3, 3], pin.log3(T[:3, :3] @ F[:3, :3].T)])
        if np.linalg.norm(e) <= 1e-15:
            break
        free = (p > arm.lower) & (p < arm.upper)
        step = np.zeros(7)
        step[free] = np.linalg.lstsq(arm.jacobian(p)[:, free], e, rcond=None)[0]
        p = np.clip(p + step, arm.lower, arm.upper)
    return p, pose_error(arm, p, T)


def first_order_step(arm, m, T) -> float:
    """‖J_F⁺ e(m)‖ [rad]: the first-order distance from m (7,) to the in-limit solutions of T."""
    F = arm.fk(m)
    e = np.concatenate([T[:3, 3] - F[:3, 3], pin.log3(T[:3, :3] @ F[:3, :3].T)])
    free = (m > arm.lower) & (m < arm.upper)
    return float(np.linalg.norm(np.linalg.lstsq(arm.jacobian(m)[:, free], e, rcond=None)[0]))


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
    # the member is a solution only to O(|offset|) (module docstring): its exact neighbour p
    # is the truth, when Newton reaches one (it cannot leave the box: then there is none)
    p, err = onto(arm, member, T)
    if err <= 1e-12:
        assert np.linalg.norm(p - member) <= 2.0 * first_order_step(arm, member, T) + 1e-12
        assert dn <= np.linalg.norm(p - q_ref) + 1e-9


@settings(derandomize=True, deadline=None, max_examples=30)
@given(aligned_cases())
def test_nearest_is_no_farther_than_the_aligned_family_optimum(arms, case):
    """|q2| or |q6| within 1e-12 … 1e-6: nearest ≤ the family's nearest member (and ≤ |q − q_ref|)."""
    _check(arms, case)


@pytest.mark.slow
@settings(derandomize=True, deadline=None, max_examples=400)
@given(aligned_cases())
def test_nearest_is_no_farther_than_the_aligned_family_optimum_400(arms, case):
    """The same over 400 examples."""
    _check(arms, case)


def test_member_on_a_limit(arms):
    """Found by the 400-example run: nominal iiwa, θ2 = 1e-6, θ3 on its lower limit (was a strict xfail).

    nearest answers 2.9799861 from q_ref; the family member m, at 2.9799659, misses the pose by
    2.1 ε (ε = 1e-6) and its exact in-limit neighbour is 43.07 ε away (σ_min(J_F) = 3.4e-3:
    θ4 = −0.065, near the stretched elbow). That neighbour is nearest's answer to 1e-14: nearest
    missed nothing; the old allowance 20 ε was no bound (module docstring).
    """
    case = (
        None,
        1,
        [0.5, 0.5, 0.75, 0.484375, 0.03125, 0.75, 0.5],
        1e-06,
        [0.5, 0.0, 0.0, 0.5, 0.0, 1.0, 0.5],
    )
    _check(arms, case)
    arm, ik = arms(None)
    q = arm.lower + np.array(case[2]) * (arm.upper - arm.lower)
    q[1] = 1e-6  # θ4 = −0.065, θ6 = 1.047: as _check sets them
    T = arm.fk(q)
    q_ref = arm.lower + np.array(case[4]) * (arm.upper - arm.lower)
    member = _family_optimum(q, q_ref, arm.lower, arm.upper, 0, 2)
    p, err = onto(arm, member, T)
    assert err <= 1e-15 and 40e-6 <= np.linalg.norm(p - member) <= 46e-6
    np.testing.assert_allclose(ik.nearest(T, q_ref), p, atol=1e-12)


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
