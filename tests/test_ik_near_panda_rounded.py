"""NearIK on Panda URDFs written with 6 or 8 decimals, at the shoulder singularity and next to limits.

Held out (issue 18 family 2, round four): example-robot-data's Panda URDF with every long decimal
rounded to 8 places (π/2 → 1.57079633: 6.4e-9 off the Panda structure) or 6 (1.570796: 6.5e-7),
which ``analytic`` gives to :class:`planner.ik.near.NearIK`. With q2 within 1e-7 of 0, ``solve(T,
q7)`` was empty on 8 of 60 poses (12 of 60 with 6 decimals) whose own q7 holds a known solution:

* Newton's damping (λ ≥ 1e-12) against σ_min(J) ~ |q2| left the polish at ‖e‖ ~ 1e-9;
* at q2 = 0 the ideal arm fixes only q1 + q3 (one of its values modulo 2π), the real arm one
  split of it, which no Gauss–Newton from another split reaches;
* a joint on its limit (q4 = −0.0698) has its ideal counterpart just beyond it: no ideal row;
* the real arm's pair of shoulder roots (q2 = ±1e-7) can map onto the ideal arm just beyond
  the fold where the pair meets: no ideal row at q7, both 1e-9 beside it.

Truths: the configuration q a pose came from (a solution at its own q7: some answer row is q),
the arm's own Pinocchio FK for every row (1e-12, the NearIK promise) and its limits.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import derandomized, robot_urdf
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner as pl
from planner.ik import analytic
from planner.ik.near import NearIK

#: a row this close to q [rad] is q (plus the split, see _has): at q2 = 0 the rows that reproduce
#: the pose to 1e-12 differ from q by up to ~3e-6 in q2, q4, q5 (the real arm's near-continuum)
_SAME = 1e-5


def _rounded(text: str, digits: int) -> str:
    return re.sub(rf"-?\d+\.\d{{{digits + 1},}}", lambda m: f"{float(m.group()):.{digits}f}", text)


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    text = Path(robot_urdf("panda_description/urdf/panda.urdf")).read_text()
    folder = tmp_path_factory.mktemp("panda_rounded")
    out = {}
    for digits in (6, 8):
        path = folder / f"panda_{digits}.urdf"
        path.write_text(_rounded(text, digits))
        assert f"{math.pi / 2:.{digits}f} " in path.read_text()
        arm = pl.robots.from_urdf(str(path), tip="panda_link8")
        ik = analytic(arm)
        assert isinstance(ik, NearIK) and ik.structure == "panda" and 1e-10 < ik.deviation < 1e-5
        out[digits] = (arm, ik)
    # pybullet's limits (q4's upper limit 0) on the 8-decimal text ("q4_zero") and the 6-decimal one
    old = 'lower="-3.0718" upper="-0.0698"'
    for digits, key in ((8, "q4_zero"), (6, "q4_zero_6")):
        path = folder / f"panda_{digits}_q4_zero.urdf"
        path.write_text(_rounded(text, digits).replace(old, 'lower="-3.0718" upper="0.0"'))
        arm = pl.robots.from_urdf(str(path), tip="panda_link8")
        assert arm.upper[3] == 0.0
        out[key] = (arm, analytic(arm))
    return out


def _error(arm, q, T) -> float:
    F = arm.fk(q)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def _check(arm, ik, q) -> None:
    """solve(fk(q), q7) and solve_batch: rows that reproduce the pose within the limits, q among them."""
    T = arm.fk(q)
    rows = ik.solve(T, q[6])
    assert len(rows), "no row at the seed's own q7"
    for r in rows:
        assert _error(arm, r, T) <= 1e-11 and np.all(r >= arm.lower) and np.all(r <= arm.upper)
        assert r[6] == q[6]
    assert _has(rows, q), rows - q
    Q, ok = ik.solve_batch(T[None], np.array([q[6]]))
    good = Q[0][ok[0]]
    assert _has(good, q), good - q
    assert all(_error(arm, r, T) <= 1e-11 for r in good)


def _has(rows: np.ndarray, q: np.ndarray) -> bool:
    """Whether a row is q up to the split of q1 + q3 (free at q2 ~ 0: the pose fixes their sum).

    On the real arm, δ off its structure, the configurations that reproduce the pose to 1e-12
    at q2 ~ |δ| run ~0.2 rad along the split (both decimals), as on the ideal arm at q2 = 0.
    """
    if not len(rows):
        return False
    same = np.abs(rows[:, 3:] - q[3:]).max(axis=1) <= _SAME
    same &= np.abs(rows[:, 1] - q[1]) <= _SAME
    turn = np.remainder(rows[:, 0] + rows[:, 2] - q[0] - q[2] + math.pi, 2 * math.pi) - math.pi
    return bool(np.any(same & (np.abs(turn) <= _SAME)))


#: the held-out run's misses (digits, q): q2 near 0 with q6 near 0 or joints on limits
MISSES = [
    (8, [1.7365990274537633, -4.1322895086641545e-10, 0.1378831911998959, -1.8790601901014634,
         -0.582103540689368, 0.13925537234976826, 1.7315566902003217]),
    (8, [0.4769542266476643, 0.0, -2.209530681705484, -2.7051456364238176, -2.6347408177713216,
         -2.1548274806262416e-10, -1.4742455566498445]),
    (8, [2.1323971186518986, 4.69024525914229e-07, -1.9533554812202614, -0.6803110643566903,
         1.513177368952515, 0.0, 1.027741440099958]),
    (8, [1.6156765254206662, 1.5294023504776169, -1.387999016431856, -0.0698, -2.1630308816350423,
         2.0043553010390838, -2.258447229990796]),
    (6, [-2.4544012960934016, -7.513294862031599e-10, -1.9306902094217695, -2.1904204690029565,
         -0.32313917073823495, 1.4537089478065557, -0.3028216325727935]),
    (6, [1.6550066670543129, 6.02218541717083e-11, 2.8973, -1.8165072601441294, 1.4144934946586223,
         -1.7422057278999017e-11, -0.8999156087638398]),
]  # fmt: skip


@pytest.mark.parametrize("digits, q", MISSES)
def test_the_held_out_misses(arms, digits, q):
    arm, ik = arms[digits]
    _check(arm, ik, np.array(q))


@st.composite
def shoulder_seeds(draw):
    """(digits, q): q2 at 0 or within 1e-12 … 1e-7 of it, sometimes q6 too, sometimes a joint on a limit.

    The other joints 1 % of their range off the limits but the one drawn on a limit (q5 on its
    lower limit at q2 = 0 had the seed's branch only on the widened ideal arm, while the ideal
    arm had the other branch's two rows: solve missed it).
    """
    digits = draw(st.sampled_from([6, 8]))
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    if draw(st.booleans()):
        u[draw(st.sampled_from([0, 2, 3, 4, 5, 6]))] = draw(st.sampled_from([0.0, 1.0]))

    def near_zero():
        if draw(st.booleans()):
            return 0.0
        return draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** draw(st.floats(-12.0, -7.0))

    return digits, u, near_zero(), (near_zero() if draw(st.booleans()) else None)


@settings(
    derandomize=True,
    deadline=None,
    max_examples=80,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(case=shoulder_seeds())
def test_solve_at_the_seeds_q7_near_the_shoulder_singularity(arms, case):
    digits, u, q2, q6 = case
    arm, ik = arms[digits]
    q = arm.lower + u * (arm.upper - arm.lower)
    q[1] = q2
    if q6 is not None:
        q[5] = min(max(q6, arm.lower[5]), arm.upper[5])
    _check(arm, ik, q)


#: q4 = 0 on its upper limit (the joint-5 axis through the shoulder), 8 decimals
THROUGH_SHOULDER = [
    [2.070621737886055, -1.6775363159793049, -0.2011836874740376, 0.0, -0.14494107885873087,
     2.47425736750876, -1.7080706314128826],
    [0.0010739677324678176, -1.719239915767788, -2.166512280651213, 0.0, -1.6132064781814062,
     3.550072909957199, -0.9302816801687019],
    [-2.797072738053899, 0.19970907397119997, -1.1736433182013364, 0.0, 1.0794302205861364,
     0.5111511448785221, 2.260841761855541],
]  # fmt: skip


@pytest.mark.parametrize("q", THROUGH_SHOULDER)
def test_through_the_shoulder_on_its_limit(arms, q):
    """q4 = 0 on pybullet's upper limit, 8 decimals: solve(fk(q), q7) was empty (4 of 60 held out).

    The ideal arm's feasible q7 near q's is a 4e-10-wide interval 2e-10 from it (an isolated
    feasible point on the exact arm): its rows there, with q7 put back, seed the polish. Not
    fixed: q4 = −2.5e-9 (q2 = 1.41, q6 = 0.08), still empty.
    """
    arm, ik = arms["q4_zero"]
    q = np.array(q)
    T = arm.fk(q)
    rows = ik.solve(T, q[6])
    assert len(rows)
    for r in rows:
        assert _error(arm, r, T) <= 1e-11 and np.all(r >= arm.lower) and np.all(r <= arm.upper)
        assert r[6] == q[6]
    Q, ok = ik.solve_batch(T[None], np.array([q[6]]))
    assert ok.any() and all(_error(arm, r, T) <= 1e-11 for r in Q[0][ok[0]])


@derandomized(40)
@given(
    u=st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7),
    q4=st.one_of(st.just(0.0), st.floats(-12.0, -6.0).map(lambda e: -(10.0**e))),
)
def test_solve_at_q4_next_to_its_zero_limit(arms, u, q4):
    """q4 within 0 … 1e-6 below pybullet's upper limit 0 (axes 3 and 5 coincide at q4 = 0), 8 decimals.

    solve(fk(q), q7) was empty on ~1 in 10 such seeds (held out: q4 = −1e-10, −1e-8): the
    ideal arm fixes only q3 + q5 there and its rows' split, 0.9 … 4 rad from q's, stalls on
    the real arm. Rows: every one reproduces T (Pinocchio FK, 1e-11) within the limits at q7;
    solve_batch has one too.
    """
    arm, ik = arms["q4_zero"]
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    q[3] = q4
    T = arm.fk(q)
    rows = ik.solve(T, q[6])
    assert len(rows), q.tolist()
    for r in rows:
        assert _error(arm, r, T) <= 1e-11 and np.all(r >= arm.lower) and np.all(r <= arm.upper)
        assert r[6] == q[6]
    Q, ok = ik.solve_batch(T[None], np.array([q[6]]))
    assert ok.any(), q.tolist()
    assert all(_error(arm, r, T) <= 1e-11 for r in Q[0][ok[0]])


@st.composite
def shoulder_on_limits(draw):
    """(digits, q, q_ref): q2 = 0, q4 on a limit (or another joint on one), q_ref within 0.3 rad of q."""
    digits = draw(st.sampled_from([6, 8]))
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    u[draw(st.sampled_from([3, 3, 0, 2, 4, 5, 6]))] = draw(st.sampled_from([0.0, 1.0]))
    noise = np.array(draw(st.lists(st.floats(-0.3, 0.3), min_size=7, max_size=7)))
    return digits, u, noise


@settings(
    derandomize=True,
    deadline=None,
    max_examples=100,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(case=shoulder_on_limits())
def test_nearest_at_the_shoulder_with_joints_on_limits(arms, case):
    """nearest(fk(q), q_ref) at q2 = 0 with q4 (or another joint) on a limit is no farther than q.

    Held out: 4 of 60 such poses answered 3.10 (1.43) where q is at 0.11 (0.14) squared
    distance. The ideal arm's nearest there lies on its circle of q1 + q3 splits or beyond
    q4's limit; the real arm's roots are isolated splits. Truths: q itself, and the local
    descent from q along the arm's own solutions (each checked by Pinocchio FK to 1e-12):
    the answer is at most 1e-5 rad farther than either (the descent's stop at q2 = 0, where
    the real arm's solutions nearly form a continuum).
    """
    digits, u, noise = case
    arm, ik = arms[digits]
    q = arm.lower + u * (arm.upper - arm.lower)
    q[1] = 0.0
    q_ref = np.clip(q + noise, arm.lower, arm.upper)
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert _error(arm, s, T) <= 1e-12 and np.all(s >= arm.lower) and np.all(s <= arm.upper)
    known = [q, ik._polisher.descend(T, q, q_ref, tol=1e-13)]
    best = min(float(np.linalg.norm(x - q_ref)) for x in known if _error(arm, x, T) <= 1e-12)
    assert np.linalg.norm(s - q_ref) <= best + 1e-5, (q.tolist(), q_ref.tolist())


def _check_at_own_q7(arm, ik, q) -> None:
    """solve(fk(q), q7) and solve_batch non-empty, each row T by the arm's FK (1e-12) in the limits at q7.

    And q7 inside ``intervals(T)``.
    """
    T = arm.fk(q)
    rows = ik.solve(T, q[6])
    assert len(rows), q.tolist()
    for r in rows:
        assert _error(arm, r, T) <= 1e-12 and np.all(r >= arm.lower) and np.all(r <= arm.upper)
        assert r[6] == q[6]
    Q, ok = ik.solve_batch(T[None], np.array([q[6]]))
    assert ok.any(), q.tolist()
    assert all(_error(arm, r, T) <= 1e-12 and r[6] == q[6] for r in Q[0][ok[0]])
    assert any(lo <= q[6] <= hi for lo, hi in ik.intervals(T)), (q.tolist(), ik.intervals(T))


@pytest.fixture(scope="module")
def q4_zero_arms(arms):
    return {6: arms["q4_zero_6"], 8: arms["q4_zero"]}


#: pq5's held-out miss (6 decimals): q4 = −1.76e-8, the elbow next to its continuum
PQ5_MISS = [-1.5295, 1.745172, -1.6592, -1.76e-8, -0.01485, 3.4006, -2.6092]


def test_the_pq5_miss_at_q4_next_to_zero(q4_zero_arms):
    """solve(fk(q), q7) was empty, and intervals left q7 out.

    The ideal arm has no row at q7; its nearest feasible q7 lies in a 1.2e-7-wide interval
    1.3e-6 away, whose near end has only the other shoulder branch's row (q2 = −1.745): the
    seed's branch is there only inside it.
    """
    arm, ik = q4_zero_arms[6]
    _check_at_own_q7(arm, ik, np.array(PQ5_MISS))


@derandomized(30)
@given(
    digits=st.sampled_from([6, 8]),
    u=st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7),
    gap=st.floats(-12.0, -6.0),
)
def test_solve_and_intervals_at_q4_within_1e_6_of_zero(q4_zero_arms, digits, u, gap):
    """q4 = −10^gap (1e-12 … 1e-6 below pybullet's limit 0), the other joints 1 % off their limits.

    On main intervals(T) left the seed's q7 out on 39 of 200 such seeds (6 decimals; 25 of
    200 with 8): the ideal arm's interval there, 1e-9 … 2e-6 wide, missed it by up to 7 δ.
    """
    arm, ik = q4_zero_arms[digits]
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    q[3] = -(10.0**gap)
    _check_at_own_q7(arm, ik, q)


def test_every_joint_on_its_lower_limit_with_q4_next_to_zero(q4_zero_arms):
    """Every joint on its lower limit, q4 = −1e-6: solve(fk(q), q7) was empty on both decimals.

    The ideal arm's row of q's branch there has q3 + q5 split 0.021 rad off q's (q5 beyond its
    limit; 8 decimals) or no arm plane at all (6 decimals: |cos ψ| = 2.4, joint 5's axis passing
    the shoulder at w4x ~ q4); with 6 decimals intervals(T) also left q7's lower limit out (the
    ideal arm's interval there lies 5.7e-6 … 1.4e-5 below it).
    """
    for digits in (6, 8):
        arm, ik = q4_zero_arms[digits]
        q = arm.lower.copy()
        q[3] = -1e-6
        _check_at_own_q7(arm, ik, q)
        rows = ik.solve(arm.fk(q), q[6])
        assert np.abs(rows - q).max(axis=1).min() <= _SAME  # q itself, every joint on its limit


@st.composite
def on_limits_q4_near_zero(draw):
    """(digits, q): each joint on its lower or upper limit or inside, q4 at 0 or 1e-12 … 1e-6 below it."""
    digits = draw(st.sampled_from([6, 8]))
    where = draw(st.lists(st.sampled_from(["lower", "upper", "inside"]), min_size=7, max_size=7))
    inside = draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7))
    u = np.array([{"lower": 0.0, "upper": 1.0}.get(w, x) for w, x in zip(where, inside, strict=True)])
    q4 = draw(st.one_of(st.just(0.0), st.floats(-12.0, -6.0).map(lambda e: -(10.0**e))))
    return digits, u, q4


@settings(
    derandomize=True,
    deadline=None,
    max_examples=40,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(case=on_limits_q4_near_zero())
def test_joints_on_their_limits_with_q4_next_to_zero(q4_zero_arms, case):
    """Joints on their limits, q4 within 0 … 1e-6 of pybullet's limit 0, both decimals.

    On main solve(fk(q), q7) was empty on 44 of 100 such seeds (30 of 57 with 6 decimals, 14 of
    43 with 8) and intervals(T) left q7 out on 38. Truths: q (a solution at its own q7), the
    arm's own FK for every row (1e-12) and its limits.
    """
    digits, u, q4 = case
    arm, ik = q4_zero_arms[digits]
    q = arm.lower + u * (arm.upper - arm.lower)
    q[3] = q4
    _check_at_own_q7(arm, ik, q)
