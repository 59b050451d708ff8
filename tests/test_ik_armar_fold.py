"""ArmarIK where its two branches meet (θ3 ∈ {0, −π}, θ2 on a limit), and its interval ends.

At θ3 ∈ {0, π} the forearm is normal to the plane of θ1 and the elbow circle touches the
wrist's sphere: q's θ1 is a reach event, the two branches θ2 = γ ± δ meet there (δ = 0 or π),
and δ = acos(k/r) is known to √ε only. With θ2 also on its limit (the upper arm vertical),
q's θ1 was refused (``Unreachable`` for a reachable pose) or ``nearest(fk(q), q)`` answered
2e-8 … 5 rad from q. For q drawn there (θ3 exactly 0 or −π, or 1e-12 … 1e-8 from it; θ2 on,
or 1e-12 inside, a limit; up to three more joints on limits), on the compiled and the NumPy
path:

- q's θ1 is in ``intervals(T)``;
- ``nearest(T, q)`` is q, to 1e-11 + 1e-12 / sin²θ4 (θ3 and θ5 are computed to ~ε / sin²θ4);
- every interval end of either branch is solved by ``solve_batch`` on that branch;
- ``nearest(T, q_ref)`` for q_ref = q + noise reproduces the pose within the limits, no farther
  from q_ref than q and than a dense scan of θ1 (``solve_batch`` at 4001 values, the
  compiled solver's);
- the two paths give the same intervals and nearest answers (to 1e-9).

The interval ends are also checked on the nearly stretched elbow (θ4 = 1e-3) with joints on
limits, where θ3 and θ5 can both be outside their (widened) limits on opposite sides and the
scalar and array closed forms used to differ by ~1e-10: an end the refinement accepted was
refused by ``solve_batch``. The default run draws a few examples; ``-m slow`` many more.

``TANGENT``: a branch whose feasible θ1 around q is a ~1e-10 rad window (θ7 on its limit, θ6
crossing its own with the opposite slope) inside a grid cell whose other end is feasible: the
window search used to skip such cells (now cut by ``_split_mixed``; the family of such cases is
tests/test_ik_armar_tangent.py).
"""

import math

import numpy as np
import pytest
from conftest import dense_min, derandomized
from hypothesis import example, given
from hypothesis import strategies as st

import planner as pl

ARM = pl.robots.armar7()
LO, HI = np.asarray(ARM.lower, float), np.asarray(ARM.upper, float)
FAST = derandomized(6)
SLOW = derandomized(300)


@pytest.fixture(scope="module")
def numpy_ik(arm):
    """ArmarIK on its NumPy path (the compiled θ1 search not used)."""
    return pl.ik.ArmarIK(arm, compiled=False)


def in_intervals(t: float, ivs, slack: float = 1e-12) -> bool:
    """Say whether t lies in one of the intervals [(lo, hi), ...] (to ``slack`` rad)."""
    return any(lo - slack <= t <= hi + slack for lo, hi in ivs)


def on_limit(draw, j: int) -> float:
    """Return joint j on its lower or upper limit, or 1e-12 inside it."""
    gap = draw(st.sampled_from([0.0, 1e-12]))
    return LO[j] + gap if draw(st.booleans()) else HI[j] - gap


@st.composite
def folded(draw):
    """Draw (q, noise): θ3 at 0 or −π (or ±1e-12 … 1e-8 off), θ2 on a limit, 0–3 more joints on limits.

    The other joints at u ∈ [0.01, 0.99] of their ranges; θ4 only on its upper limit (its lower
    limit 0 is the stretched arm, tested elsewhere); noise (7,) [rad] the offset of q_ref.
    """
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    q = LO + u * (HI - LO)
    off = draw(st.sampled_from([0.0, 1e-12, 1e-10, 1e-8])) * draw(st.sampled_from([-1.0, 1.0]))
    q[2] = draw(st.sampled_from([0.0, -math.pi])) + off
    q[1] = on_limit(draw, 1)
    for j in draw(st.lists(st.sampled_from([0, 3, 4, 5, 6]), max_size=3, unique=True)):
        q[j] = HI[3] - draw(st.sampled_from([0.0, 1e-12])) if j == 3 else on_limit(draw, j)
    scale = draw(st.sampled_from([0.0, 0.01, 0.3]))
    noise = scale * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)))
    return q, noise


def self_tol(q) -> float:
    """Return 1e-11 + 1e-12 / sin²θ4 [rad]: how closely ``nearest(fk(q), q)`` gives q back."""
    return 1e-11 + 1e-12 / math.sin(q[3]) ** 2


def ends_solve(ik, T) -> None:
    """Every end of every interval of either branch is solved by ``solve_batch`` on that branch."""
    for b, ivs in enumerate(ik.scan(T).branch_intervals):
        for end in {x for iv in ivs for x in iv}:
            Q, ok = ik.solve_batch(T[None], [end])
            assert ok[0, b], (ik.compiled, b, end, ivs)
            assert np.all(Q[0, b] >= LO) and np.all(Q[0, b] <= HI)


def fold_check(arm, ik, numpy_ik, q, noise) -> None:
    T = arm.fk(q)
    q_ref = np.clip(q + noise, LO, HI)
    answers, intervals = [], []
    for solver in (ik, numpy_ik):
        ivs = solver.intervals(T)
        assert in_intervals(q[0], ivs), (solver.compiled, q.tolist(), ivs)
        s = solver.nearest(T, q)
        assert np.abs(s - q).max() <= self_tol(q), (solver.compiled, q.tolist(), (s - q).tolist())
        ends_solve(solver, T)
        s = solver.nearest(T, q_ref)
        F = arm.fk(s)
        assert np.abs(F[:3, 3] - T[:3, 3]).max() < 1e-9 and np.abs(F[:3, :3] - T[:3, :3]).max() < 1e-9
        assert np.all(s >= LO) and np.all(s <= HI)
        d = float(np.linalg.norm(s - q_ref))
        assert d <= float(np.linalg.norm(q - q_ref)) + 1e-9, (solver.compiled, q.tolist(), q_ref.tolist())
        answers.append(s)
        intervals.append(ivs)
    d = float(np.linalg.norm(answers[0] - q_ref))
    assert d <= dense_min(ik, T, q_ref, LO[0], HI[0], 4001) + 1e-9, (q.tolist(), q_ref.tolist())
    assert np.abs(answers[0] - answers[1]).max() <= 1e-9, (q.tolist(), q_ref.tolist())
    a, b = intervals
    assert len(a) == len(b) and np.allclose(a, b, rtol=0.0, atol=1e-9), (a, b)


# found by seeded draws of the family: each failed before the fold was its own case
FOLD_FIXED = {
    # θ2, θ5, θ6 on limits, θ3 = 0: θ1 = q[0] is the only feasible value; at it the computed δ
    # put θ6 2.8e-9 beyond its limit, and intervals() was empty (Unreachable)
    "isolated": ([0.17909069165027902, -1.5707963267948966, 0.0, 1.0467456427174149, 6.1086523819801535,
                  0.7853981633974483, 0.7152535408684539], [0.0] * 7),
    # θ2 1e-12 inside its limit, θ3 = −π: the minimum sits 7e-6 rad inside the interval's reach end
    # (q √-singular in θ1 there), answered 7.8e-4 farther than the dense scan
    "reach_end": ([-0.9212608142264419, -1.5707963267938965, -3.141592653589793, 2.2726227073553993,
                   4.235824270112875, -0.24734662557964604, -0.7437097459974559],
                  [0.0038207983, -1e-12, -0.0093189944, 0.0069178021, 0.0017576388, -0.0038258051,
                   -0.0036524672]),
    # θ2 1e-12 inside its upper limit, θ3 = 1e-10, θ4, θ7 on limits: nearest(fk(q), q) answered 3e-10 away
    "near_fold": ([-0.9136483012859717, 1.5707963267938965, 1e-10, 2.530727415390778, 3.513487457288158,
                   0.7261103034676952, -0.7853981633974483], [0.0] * 7),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(FOLD_FIXED))
def test_fold_fixed_cases(arm, ik, numpy_ik, name):
    q, noise = (np.array(x, dtype=float) for x in FOLD_FIXED[name])
    fold_check(arm, ik, numpy_ik, q, noise)


# a held-out draw: on branch σ = +1 q's θ1 is a window of ~3e-10 rad only (θ7 on its upper
# limit, θ6 1e-8 above its lower one, θ3 0.027 from −π, θ4 = 1.66; the margin peaks at 4e-16
# there) in a cell whose upper end is feasible: that branch's intervals missed it (the union
# holds q's θ1 through σ = −1), and nearest(T, q_ref) answered 0.0227 from q_ref against q's 0.0175
TANGENT = [-0.42802311741218335, 0.08280878231374511, -3.1686677925807913, 1.6635914175819548,
           4.71975912689199, -0.7853981533974482, 0.7853981633974483]  # fmt: skip
TANGENT_REF = [-0.41946199765318076, 0.07396634551853438, -3.1615443491735746, 1.6647816820222952,
               4.711732665575739, -0.783127748565962, 0.7795407738504156]  # fmt: skip


def test_tangent_window(arm, ik, numpy_ik):
    q, q_ref = np.array(TANGENT), np.array(TANGENT_REF)
    T = arm.fk(q)
    for solver in (ik, numpy_ik):
        assert in_intervals(q[0], solver.intervals(T, branch=1)), solver.compiled
        s = solver.nearest(T, q_ref)
        assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-9, solver.compiled


@FAST
@given(case=folded())
def test_fold_family(arm, ik, numpy_ik, case):
    fold_check(arm, ik, numpy_ik, *case)


@pytest.mark.slow
@SLOW
@given(case=folded())
def test_fold_family_many(arm, ik, numpy_ik, case):
    fold_check(arm, ik, numpy_ik, *case)


@st.composite
def nearly_stretched(draw):
    """Draw q with θ4 = 1e-3 … 1e-2 and two or three other joints 0 … 1e-3 from a limit."""
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    q = LO + u * (HI - LO)
    q[3] = 10.0 ** draw(st.floats(-3.0, -2.0))
    for j in draw(st.lists(st.sampled_from([0, 1, 2, 4, 5, 6]), min_size=2, max_size=3, unique=True)):
        gap = draw(st.sampled_from([0.0, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3]))
        q[j] = LO[j] + gap if draw(st.booleans()) else HI[j] - gap
    return q


# seeds whose interval ends solve_batch refused before: branch-0 ends on both paths (θ3 and θ5
# outside on opposite sides, clipped apart); a branch-1 end on the NumPy path (θ5 1.56e-8 outside
# by the array form, within its widened limit by the scalar one); the last two with θ2 1e-6 from
# its limit and θ3 (θ5) on its own: θ3 accepted 1.06e-8 (3.7e-9) outside, within its widened
# limit, while θ3 + θ5 was outside its range, so no clip kept the pose (now θ3 + θ5 is a limit)
ENDS_FIXED = [
    [0.8908812695744759, 0.4048587926359797, -4.014257279586958, 0.001, 6.1086523719801535,
     0.07000107098231301, -0.6483976839373846],
    [0.09971976555440021, 0.16550081273821737, 1.5707963266948965, 0.001, 1e-08, -0.3119894973565415,
     0.003030816351878629],
    [1.022777097709576, -1.4996551227264667, -1.0307608191175008, 0.001, 0.0001, 0.16390639672010576,
     0.31033301925675727],
    [0.8725120745359138, 1.5707953267948966, 1.5707963267938965, 0.0011600245694512927, 6.108652381979153,
     0.6604782028150011, -0.5967581196922526],
    [-0.7207755562252055, 1.5707953267948966, -4.014257279586958, 0.001925531115677244, 1e-12,
     -0.08952559665167692, 0.3528641872551823],
]  # fmt: skip


def ends_check(arm, ik, numpy_ik, q) -> None:
    T = arm.fk(q)
    for solver in (ik, numpy_ik):
        ends_solve(solver, T)


@FAST
@given(q=nearly_stretched())
@example(q=np.array(ENDS_FIXED[0]))
@example(q=np.array(ENDS_FIXED[1]))
@example(q=np.array(ENDS_FIXED[2]))
@example(q=np.array(ENDS_FIXED[3]))
@example(q=np.array(ENDS_FIXED[4]))
def test_interval_ends_solve_nearly_stretched(arm, ik, numpy_ik, q):
    ends_check(arm, ik, numpy_ik, q)


@pytest.mark.slow
@SLOW
@given(q=nearly_stretched())
def test_interval_ends_solve_nearly_stretched_many(arm, ik, numpy_ik, q):
    ends_check(arm, ik, numpy_ik, q)


def test_clip_keeps_the_sum_of_theta3_and_theta5():
    """θ3 below and θ5 above their limits (by 1.4e-8, 4e-9): both clipped, θ3 + θ5 kept."""
    from planner.ik.armar.closed_form import clip_to_limits

    q = [0.1, 0.2, LO[2] - 1.4e-8, 1e-3, HI[4] + 4e-9, 0.0, 0.0]
    x = clip_to_limits(q, LO.tolist(), HI.tolist())
    assert x[2] == LO[2] and LO[4] <= x[4] <= HI[4]
    assert x[2] + x[4] == pytest.approx(q[2] + q[4], abs=1e-15)


def test_clip_without_a_split_changes_the_sum_by_its_excess_only():
    """θ3 + θ5 1e-11 below l3 + l5 (θ3 3.7e-9 below, θ5 3.7e-9 above its limit): both on their limits."""
    from planner.ik.armar.closed_form import clip_to_limits, pair_margin

    q = [0.1, 0.2, LO[2] - 3.7e-9, 2e-3, LO[4] + 3.7e-9 - 1e-11, 0.0, 0.0]
    assert pair_margin(q[2], q[4], LO, HI) == pytest.approx(1e-10 - 1e-11, abs=1e-15)
    x = clip_to_limits(q, LO.tolist(), HI.tolist())
    assert x[2] == LO[2] and x[4] == LO[4]
