"""The closed forms next to their joint limits: ARMAR (θ1), SRS (ψ) and NearIK (the rtb-data iiwa).

For a configuration q with two or three joints within 0 … 1e-3 of a limit (1e-12, 1e-10, …;
the others at least 1 % of their range inside) and T = fk(q), q is a solution of T within the
limits, so

- its own redundancy parameter (ARMAR's θ1 = q[0], SRS's arm angle ψ of q on q's branch) lies
  in ``intervals(T)``;
- ``nearest(T, q)`` is q (to the closed form's accuracy at q);
- for q_ref = q + noise clipped to the limits, ``nearest(T, q_ref)`` is no farther from q_ref
  than q, nor than any solution of a dense, independent scan of the parameter
  (``solve_batch`` at evenly spaced values, each a verified solution of T).

The default run draws a few examples per solver; ``-m slow`` many more.
"""

import math

import numpy as np
import pytest
from conftest import dense_min, derandomized, rtb_urdf
from hypothesis import given, settings
from hypothesis import strategies as st
from test_ik_srs_exact import rounded_ik  # noqa: F401 (the fixture: pybullet's iiwa 14, rounded)

import planner as pl
from planner.ik import analytic
from planner.ik.srs import SrsIK

IIWA = "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
GAPS = (0.0, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3)  # rad from the limit
FAST = derandomized(10)
SLOW = derandomized(300)


@st.composite
def at_limits(draw, scales=(0.0, 0.01, 0.3), free=()):
    """Draw (u, edge, gap, noise): positions in the ranges, which joints sit next to which limit.

    u ∈ [0.01, 0.99]⁷ the position of each joint in its range (1 % inside); edge[j] ∈ {−1, 0, +1}
    puts joint j gap[j] ∈ GAPS from its lower (−1) or upper (+1) limit: two or three joints
    (never those in ``free``); noise (7,) [rad] the offset of q_ref at one of ``scales``.
    """
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    edge = np.zeros(7, dtype=int)
    some = st.sampled_from([j for j in range(7) if j not in free])
    for j in draw(st.lists(some, min_size=2, max_size=3, unique=True)):
        edge[j] = draw(st.sampled_from([-1, 1]))
    gap = np.array(draw(st.lists(st.sampled_from(GAPS), min_size=7, max_size=7)))
    scale = draw(st.sampled_from(scales))
    noise = scale * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)))
    return u, edge, gap, noise


def configuration(arm, u, edge, gap) -> np.ndarray:
    """Return q: joint j at fraction u_j of its range, or gap_j inside its lower / upper limit."""
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = lo + u * (hi - lo)
    q = np.where(edge < 0, lo + gap, q)
    return np.where(edge > 0, hi - gap, q)


def in_intervals(t: float, ivs, slack: float = 1e-12) -> bool:
    """Say whether t lies in one of the intervals [(lo, hi), ...] (to ``slack`` rad: their ends' accuracy)."""
    return any(lo - slack <= t <= hi + slack for lo, hi in ivs)


def check_nearest(arm, ik, T, q, noise, lo: float, hi: float, n: int, tol: float) -> None:
    """nearest(T, q) is q, and nearest(T, q_ref) beats q and the dense scan (all to ``tol`` rad)."""
    s = ik.nearest(T, q)
    assert np.linalg.norm(s - q) <= tol, (q.tolist(), s.tolist())
    q_ref = np.clip(q + noise, arm.lower, arm.upper)
    s = ik.nearest(T, q_ref)
    F = arm.fk(s)
    assert np.abs(F[:3, 3] - T[:3, 3]).max() < 1e-9 and np.abs(F[:3, :3] - T[:3, :3]).max() < 1e-9
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper)
    d = float(np.linalg.norm(s - q_ref))
    assert d <= float(np.linalg.norm(q - q_ref)) + tol, (q.tolist(), q_ref.tolist())
    assert d <= dense_min(ik, T, q_ref, lo, hi, n) + tol, (q.tolist(), q_ref.tolist())


# -- ARMAR: θ1 --------------------------------------------------------------------------------------
def armar_tol(q) -> float:
    """Return 1e-9 + 2.5e-14 / sin²θ4 [rad], and 1e-9 at the stretched arm (θ4 = 0, a family).

    θ3 and θ5 are computed to ~5e-15 / sin²θ4 only (4.6e-9 at θ4 = 1e-3, their sum, the pose,
    exact) and accepted up to 64 ε / sin²θ4 = 1.4e-14 / sin²θ4 outside their limits (the
    solver's conditioned_tol): an answer can lie √2 times that from q along θ3 − θ5.
    """
    return 1e-9 + (0.0 if q[3] == 0.0 else 2.5e-14 / math.sin(q[3]) ** 2)


def own_branch_holds(ik, T, q, *, tol: float) -> None:
    """Assert that q's own branch (σ = +1: 0, −1: 1) holds q at q's θ1 (to tol) and in its intervals."""
    Q, ok = ik.solve_batch(T[None], [q[0]])
    own = [s for s in (0, 1) if ok[0, s] and np.abs(Q[0, s] - q).max() <= tol]
    assert own, (q.tolist(), Q[0].tolist())
    assert any(in_intervals(q[0], ik.intervals(T, branch=1 - 2 * s)) for s in own), q.tolist()


def armar_check(arm, ik, case) -> None:
    u, edge, gap, noise = case
    q = configuration(arm, u, edge, gap)
    # θ4's lower limit 0 is the stretched arm: exactly there (a family of its own) or ≥ 1e-3 from
    # it. Nearer, θ3 and θ5 are computed to ~4 ε / θ4² only and the feasible θ1 around q can be
    # ~1e-10 rad wide: test_armar_shoulder_vertical_near_stretched draws θ4 in [1e-4, 1e-3] with
    # θ2 at ±90° (below 1e-4 conditioned_tol reaches its cap)
    if 0.0 < q[3] < 1e-3:
        q[3] = 1e-3
    T = arm.fk(q)
    if q[3] == 0.0:  # the stretched arm: θ1 = ψ only, θ3 + θ5 a family (both branches coincide)
        assert in_intervals(q[0], ik.intervals(T)), q.tolist()
    else:  # q's own branch (σ = +1: 0, −1: 1) has q at q's θ1, and its intervals hold that θ1
        own_branch_holds(ik, T, q, tol=1e-6)
    check_nearest(arm, ik, T, q, noise, arm.lower[0], arm.upper[0], 2001, armar_tol(q))


@FAST
@given(case=at_limits())
def test_armar_at_several_limits(arm, ik, case):
    armar_check(arm, ik, case)


@pytest.mark.slow
@SLOW
@given(case=at_limits())
def test_armar_at_several_limits_many(arm, ik, case):
    armar_check(arm, ik, case)


def armar_corner(arm, name: str) -> np.ndarray:
    """Return one of the configurations with five or six joints on (or next to) their limits."""
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    return {
        # the strict xfail of test_ik_nearest_global until issue 18: θ5 computed −9.5e-10
        "stretched": np.array([lo[0], lo[1], 0.174532925, 1e-3, 0.0, lo[5], lo[6]]),
        # θ5 computed 4.6e-9 below 0 at θ1 = its limit (beyond 16 ε / sin²θ4, within 64 ε)
        "six_near_stretched": np.array([lo[0], lo[1], lo[2] + 0.6875 * (hi[2] - lo[2]), 1e-3, 1e-12,
                                        lo[5] + 1e-4, lo[6] + 1e-12]),
        # a feasible window of 1e-10 rad next to a θ2 event; θ6 computed −1e-15 outside its
        # limit counted as a violation, so the window search skipped the cell
        "six": np.array([lo[0] + 1e-8, lo[1], hi[2] - 1e-10, 0.0625 * hi[3], 0.0, lo[5], lo[6]]),
        # θ7 rises (0.5) and θ5 falls (−356) through their limits 2.8e-11 apart: the smallest
        # margin's kink, which its own change did not bound
        "kink": np.array([lo[0] + 1e-6, lo[1], hi[2] - 1e-8, 1e-3, 0.0, lo[5], lo[6]]),
    }[name]  # fmt: skip


@pytest.mark.parametrize("name", ["stretched", "six_near_stretched", "six", "kink"])
def test_armar_corners_compiled_and_python(arm, ik, name):
    """The C search and the Python reference both hold the seed's θ1 and give the seed back."""
    q = armar_corner(arm, name)
    T = arm.fk(q)
    for solver in (ik, pl.ik.ArmarIK(arm, compiled=False)):
        assert in_intervals(q[0], solver.intervals(T)), (solver.compiled, solver.intervals(T))
        assert np.linalg.norm(solver.nearest(T, q) - q) <= armar_tol(q)


def test_armar_open_shoulder_vertical_near_stretched(arm, ik):
    """θ2 on its upper limit 90°, θ3, θ5, θ6 on their lower and θ7 on its upper limit, θ4 = 1e-4.

    The feasible θ1 around q is ~2e-10 wide, and it used to start at the θ2 = 90° event's
    computed θ1, 3.3e-11 (the rounding of c = cos(θ1 − ψ) times 1 / sin(acos c) ≈ 5600):
    intervals() missed q's θ1 = 0. The end is now moved past the event by at most its rounding
    bound, while the solution stays within half LIMIT_TOL of the limits (to −1.4e-10).
    """
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    q = np.array([0.0, hi[1], lo[2], 1e-4, 0.0, lo[5], hi[6]])
    assert in_intervals(q[0], ik.intervals(arm.fk(q)))


@st.composite
def shoulder_vertical(draw):
    """Draw (u, edge, gap, noise) with θ2 at ±90° (its limits), θ4 ∈ [1e-4, 1e-3] and more limits.

    θ2 on (or GAPS from) its lower or upper limit, the upper arm vertical; θ4 log-uniform in
    [1e-4, 1e-3] (the nearly stretched elbow, down to where conditioned_tol reaches its cap);
    one to three of θ1, θ3, θ5, θ6, θ7 on (or next to) a limit, as in :func:`at_limits`.
    """
    u, edge, gap, noise = draw(at_limits(free=(1, 3)))
    if (edge != 0).sum() > 3:  # at_limits puts two or three; θ2 is one more
        edge[np.flatnonzero(edge)[0]] = 0
    edge[1] = draw(st.sampled_from([-1, 1]))
    u[3] = 10.0 ** draw(st.floats(-4.0, -3.0))  # θ4 itself: its range starts at 0
    return u, edge, gap, noise


def shoulder_vertical_check(arm, ik, case) -> None:
    """The seed's θ1 is in its branch's intervals, nearest(T, q) is q, nearest(T, q_ref) beats q, a scan."""
    u, edge, gap, noise = case
    q = configuration(arm, u, edge, gap)
    q[3] = u[3]
    # θ3 ∈ {0, π} is the reach tangency, where the two θ2 branches γ ± δ meet: δ ≈ 0.48 θ4 |sin θ3|
    # there and acos loses ε / δ, 2e-8 rad at θ3 = 0 (a closed form's own limit, not an
    # interval's: θ2 on its limit is then computed beyond LIMIT_TOL). |sin θ3| ≥ 0.2 keeps
    # θ2's error ≤ 2e-11 at θ4 = 1e-4, θ3's and θ5's (÷ θ4) within their conditioned_tol
    if abs(math.sin(q[2])) < 0.2:
        k = round(q[2] / math.pi)  # θ3 next to 0 or −π (its limits are not)
        q[2] = k * math.pi + math.copysign(math.asin(0.2), q[2] - k * math.pi)
    T = arm.fk(q)
    own_branch_holds(ik, T, q, tol=armar_tol(q))
    check_nearest(arm, ik, T, q, noise, arm.lower[0], arm.upper[0], 2001, armar_tol(q))


@settings(FAST, max_examples=6)
@given(case=shoulder_vertical())
def test_armar_shoulder_vertical_near_stretched(arm, ik, case):
    shoulder_vertical_check(arm, ik, case)


@pytest.mark.slow
@SLOW
@given(case=shoulder_vertical())
def test_armar_shoulder_vertical_near_stretched_many(arm, ik, case):
    shoulder_vertical_check(arm, ik, case)


def test_armar_shoulder_vertical_compiled_and_python(arm):
    """The C search and the Python reference agree on the intervals of the open case (to 1e-12 rad)."""
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    T = arm.fk(np.array([0.0, hi[1], lo[2], 1e-4, 0.0, lo[5], hi[6]]))
    fast, slow = (pl.ik.ArmarIK(arm, compiled=c).intervals(T) for c in (True, False))
    assert len(fast) == len(slow) and np.allclose(fast, slow, rtol=0.0, atol=1e-12), (fast, slow)


# -- SRS (the nominal iiwa 14): ψ ------------------------------------------------------------------
@pytest.fixture(scope="module")
def srs_case():
    arm = pl.robots.iiwa14()
    return arm, SrsIK(arm)


def srs_check(arm, ik, case) -> None:
    u, edge, gap, noise = case
    q = configuration(arm, u, edge, gap)
    T = arm.fk(q)
    psi, b = ik.arm_angle(q)
    assert in_intervals(psi, ik.intervals(T, branch=b)), (q.tolist(), psi, ik.intervals(T, branch=b))
    check_nearest(arm, ik, T, q, noise, -math.pi, math.pi, 2001, 1e-9)


@FAST
@given(case=at_limits())
def test_srs_at_several_limits(srs_case, case):
    srs_check(*srs_case, case)


@pytest.mark.slow
@SLOW
@given(case=at_limits())
def test_srs_at_several_limits_many(srs_case, case):
    srs_check(*srs_case, case)


def test_srs_interval_ends_are_within_the_limits(srs_case):
    """Every interval end's solution is within LIMIT_TOL (the cells are cut beyond the limits).

    θ4, θ5 on their lower limits and θ2 1e-8 above its own: the interval used to end 3e-8 past
    θ5's root, where θ5 was 1.8e-10 below its limit.
    """
    arm, ik = srs_case
    u = np.array([0.5, 1e-5, 0.4375, 0.0, 0.0, 0.009765625, 0.5])
    q = configuration(arm, u, np.array([0, -1, 0, -1, -1, 0, 0]), np.array([0, 1e-8, 0, 0, 0, 0, 0]))
    T = arm.fk(q)
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    for b, ivs in enumerate(ik.branch_intervals(T)):
        for end in (x for iv in ivs for x in iv):
            Q, ok = ik.solve_batch(T[None], [end])
            assert ok[0, b], (b, end)
            assert np.all(Q[0, b] >= lo) and np.all(Q[0, b] <= hi)


# -- NearIK (the rtb-data iiwa 14, 0.44 mm off SRS) -------------------------------------------------
@pytest.fixture(scope="module")
def near_case():
    arm = pl.robots.from_urdf(rtb_urdf(IIWA), tip="tool0")
    return arm, analytic(arm)


def near_check(arm, ik, case) -> None:
    u, edge, gap, noise = case
    q = configuration(arm, u, edge, gap)
    # θ2, θ6 kept ≥ 0.2 rad from 0 (aligned axes) and θ4 ≥ 0.3 (beyond the stretched elbow's
    # band of planner/ik/near.py, 0.2 rad on this file): there NearIK at limits has its own
    # tests (NEAR_FIXED, test_near_aligned_corner)
    for j, least in ((1, 0.2), (3, 0.3), (5, 0.2)):
        if abs(q[j]) < least:
            q[j] = math.copysign(least, q[j] if q[j] != 0.0 else 1.0)
    # 1e-8: NearIK's answer is the local descent's (planner/ik/polish.py) on the real arm, settled
    # by Newton on the KKT conditions next to a bound (to ~1e-12 there)
    check_nearest(arm, ik, arm.fk(q), q, noise, -math.pi, math.pi, 361, 1e-8)


# NearIK is not proved global (planner/ik/near.py): θ4 is never drawn at its limit. There the
# ideal arm's θ4 (fixed by the pose) can lie beyond the limit by ~1e-3 while the real arm's
# feasible set shrinks to a small region around q, which the seeds may not reach (NEAR_FIXED
# has two such poses, now solved; docs/closed_forms.md, "Next to the joint limits")
NEAR_FAMILY = at_limits(free=(3,))
NEAR_FIXED = {
    # θ1, θ4, θ5 on their lower limits, θ7 on its upper one, θ6 −0.03 (axes 5 and 7 nearly
    # aligned): was 5.50 rad farther than q (the local solve's polish stalled at ~1e-12)
    "elbow_and_wrist_limits": (
        [-2.9667999999, -1.8251067592137973, -2.230758392081472, -2.0941999999989998, -2.9667,
         -0.029469419123714147, 3.054099],
        [-2.9629695750418388, -1.8876190987380204, -2.186762991193279, -2.038045642174368,
         -2.9202309784830787, 0.2114788447727335, 3.0541],
    ),
    # θ1 on its upper, θ2 on its lower limit, θ4 = 0.2 at the stretched elbow's band: was 4.17 rad
    # farther than q (0.01); the solution is a corner of the box, reached with those two held
    "band_and_two_limits": (
        [2.9668, -2.0942, 0.0, 0.2, -2.2251000000000003, -1.8324249999999997, 0.0],
        [2.9668, -2.0942, 0.0, 0.2, -2.2251000000000003, -1.8224249999999997, 0.0],
    ),
    # the aligned corner (θ2, θ4, θ6 within 1e-8 of 0) with θ3, θ5, θ7 on their lower limits,
    # q_ref 0.34 away: was 3.34 rad farther than q (the corner's seed polished elsewhere; the
    # box corner with those joints held is q)
    "aligned_three_odd_on_limits": (
        [1.4527844020862055, 1e-10, -2.9668, 0.0, -2.9668, -1e-08, -3.0541],
        [1.28597985183224, 0.23425237293483386, -2.9279692229338092, -0.11901063786136627,
         -2.840948037828547, -0.03676857226445193, -3.0541],
    ),
}  # fmt: skip


ELBOW_ON_LIMIT = at_limits()


@settings(FAST, max_examples=24)
@given(case=ELBOW_ON_LIMIT, which=st.sampled_from(["rtb", 6, 8]), side=st.sampled_from([-1, 1]))
def test_near_intervals_hold_the_arm_angle_with_the_elbow_on_its_limit(
    near_case,
    rounded_ik,  # noqa: F811 (the fixture)
    case,
    which,
    side,
):
    """θ4 on a limit (and one or two more joints next to theirs): q's arm angle in intervals(T).

    The ideal arm's counterpart of q needs θ4 beyond its limit, so its intervals were empty for
    30 / 37 of 100 such poses on pybullet's iiwa with 6 / 8 decimals, and left out q's arm angle
    for 37 / 46 (NearIK now takes the widened ideal arm's, padded by the fold step). The arm angle
    of q is the ideal arm's (:meth:`SrsIK.arm_angle`), within ~‖J⁺‖η of the real one's: the slack
    is the fold step, 100 δ.
    """
    arm, ik = near_case if which == "rtb" else rounded_ik(which)
    u, edge, gap, _noise = case
    edge = edge.copy()
    edge[3], gap = side, gap.copy()
    gap[3] = 0.0
    q = configuration(arm, u, edge, gap)
    T = arm.fk(q)
    psi, branch = ik.ideal.arm_angle(q)
    slack = ik._fold_step()
    assert in_intervals(psi, ik.intervals(T), slack=1e-12), (which, q.tolist())
    assert in_intervals(psi, ik.branch_intervals(T)[branch], slack=slack), (which, q.tolist())


@settings(FAST, max_examples=5)
@given(case=NEAR_FAMILY)
def test_near_at_several_limits(near_case, case):
    near_check(*near_case, case)


# with three joints on limits the local descent stopped 1.2e-7 … 2.2e-6 short of the constrained
# minimum at an arc's end, beyond the 1e-8 of near_check: NearIK now settles such answers
# (Polisher.settle, Newton on the KKT conditions along the self-motion)
@pytest.mark.slow
@SLOW
@given(case=NEAR_FAMILY)
def test_near_at_several_limits_many(near_case, case):
    near_check(*near_case, case)


@pytest.mark.parametrize("name", sorted(NEAR_FIXED))
def test_near_fixed_cases(near_case, name):
    """nearest(fk(q), q_ref) reproduces the pose within the limits and is no farther from q_ref than q."""
    arm, ik = near_case
    q, q_ref = (np.array(x) for x in NEAR_FIXED[name])
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert_solves(arm, T, s)
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-9


# found by seeded runs of the aligned_corner family (not among its derandomized 300 examples);
# solved by the reduced problem at aligned axes (planner/ik/aligned.py)
ALIGNED_OPEN = {
    # θ3 on its lower limit, θ6 = 1e-6, q_ref 0.30 away: answered 0.52 rad farther. The corner
    # family's seed (θ5, θ7 turned by ±0.134 about the common axis) stalls 1.4e-10 from the
    # pose (θ6 ≠ 0 breaks the family); no other seed polishes into q's neighbourhood
    "no_seed_near_q": (
        [2.5341186880374345, -1e-10, -2.9668, 1e-08, -2.6166979605091116, 1e-06, -2.901647295541025],
        [2.608251874821984, 0.15237786730068745, -2.9668, -0.11423523208262265, -2.4092905709342256,
         0.0075784130033043, -2.961310432723314],
    ),
    # θ1 on its lower limit, σ_min(J) = 1.3e-7: answered 6.6e-7 farther, 4.3e-6 from q along θ5 −
    # θ7; the self-motion's tangent there needs θ1 below its limit, so settle stops (q, with θ1
    # on its limit too, is a second root of the nearly singular system with θ1 held)
    "second_root": (
        [-2.9668, 1e-12, 2.848461185340245, -1e-10, 2.726500596906372, -1e-08, 1.6827028283623067],
        [-2.901113725565697, 0.06529242818390701, 2.9668, -0.29762334403159263, 2.9003703367965086,
         -0.24851484799647064, 1.7861521087362398],
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(ALIGNED_OPEN))
def test_near_aligned_open_cases(near_case, name):
    """nearest(fk(q), q_ref) at the aligned corner is no farther from q_ref than q (1e-8): was open."""
    arm, ik = near_case
    q, q_ref = (np.array(x) for x in ALIGNED_OPEN[name])
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert_solves(arm, T, s)
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-8


def assert_solves(arm, T, s) -> None:
    """S is within the limits and reproduces T by the arm's forward kinematics to 1e-12."""
    F = arm.fk(s)
    assert np.abs(F[:3, 3] - T[:3, 3]).max() <= 1e-12 and np.abs(F[:3, :3] - T[:3, :3]).max() <= 1e-12
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper)


def near_singular_corner(arm, edge) -> np.ndarray:
    """Return q with θ2 = θ4 = θ6 = 0 (stretched, both triples aligned), the joints in edge on limits."""
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    edge = np.array(edge)
    q = 0.5 * (lo + hi)
    q[2] = lo[2] + 0.25 * (hi[2] - lo[2]) if edge[4] else q[2]
    return np.where(edge < 0, lo, np.where(edge > 0, hi, q))


def test_near_singular_at_limits(near_case):
    """θ2 = θ4 = θ6 = 0 with θ1, θ5 on their lower limits: nearest is no farther than q (0.01).

    It answered 3.48 rad from q_ref: every seed's polish stalled at ~1e-12 (a singular root);
    the aligned corner's seed (NearIK._aligned_seeds) and undamped Gauss–Newton reach it.
    """
    arm, ik = near_case
    q = near_singular_corner(arm, [-1, 0, 0, 0, -1, 0, 0])
    q_ref = q + np.array([0, 0, 0, 0, 0, 0, 0.01])
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert_solves(arm, T, s)
    assert np.linalg.norm(s - q_ref) <= 0.01 + 1e-9


def test_near_singular_at_limits_solved(near_case):
    """θ2 = θ4 = θ6 = 0 with θ1 on its lower and θ3 on its upper limit: solved, no farther than q.

    It raised SolverError: the numeric IK's answer stalled at 2e-12 under the polish's damping.
    """
    arm, ik = near_case
    q = near_singular_corner(arm, [-1, 0, 1, 0, 0, 0, 0])
    q_ref = q + np.array([0, 0, 0, 0, 0, 0, 0.01])
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert_solves(arm, T, s)
    assert np.linalg.norm(s - q_ref) <= 0.01 + 1e-9


@st.composite
def aligned_corner(draw):
    """Draw (u, edge, bend, noise): θ2, θ4, θ6 = bend within 0 … 1e-6 of 0, 1–3 odd joints on limits.

    u, edge and noise as in :func:`at_limits` (the odd joints at u or on the limit edge).
    """
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    edge = np.zeros(7, dtype=int)
    for j in draw(st.lists(st.sampled_from([0, 2, 4, 6]), min_size=1, max_size=3, unique=True)):
        edge[j] = draw(st.sampled_from([-1, 1]))
    small = st.sampled_from([0.0, 1e-12, 1e-10, 1e-8, 1e-6])
    bend = np.array([draw(st.sampled_from([-1.0, 1.0])) * draw(small) for _ in range(3)])
    scale = draw(st.sampled_from([0.0, 0.01, 0.3]))
    noise = scale * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)))
    return u, edge, bend, noise


def aligned_check(arm, ik, case) -> None:
    """nearest(fk(q), q_ref) solves the pose and is no farther from q_ref than q (to 1e-8 rad).

    1e-8: the descent's stop short of the constrained minimum with joints on limits (near_check).
    """
    u, edge, bend, noise = case
    q = configuration(arm, u, edge, np.zeros(7))
    q[[1, 3, 5]] = bend
    T = arm.fk(q)
    q_ref = np.clip(q + noise, arm.lower, arm.upper)
    s = ik.nearest(T, q_ref)
    assert_solves(arm, T, s)
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-8, (q.tolist(), q_ref.tolist())


# The aligned corner (issue 18, family 3): every pose is solved (it raised SolverError or
# answered radians away) and no farther from q_ref than q
@settings(FAST, max_examples=4)
@given(case=aligned_corner())
def test_near_aligned_corner(near_case, case):
    aligned_check(*near_case, case)


# (u, edge, bend, noise) of aligned_corner that failed before issue 18's last round
ALIGNED_FIXED = {
    # θ5 on its lower limit, q_ref on the ideal arm's corner family: the descent stopped 1.39e-6
    # from θ5's bound, 9.3e-7 farther than q (σ_min(J) = 1.8e-8 there: settle's tangent)
    "wrist_on_limit": ([0.5, 0.5, 0.1875, 0.5, 0.5, 0.5, 0.5], [0, 0, 0, 0, -1, 0, 0], [0.0] * 3,
                       [0, 0, -0.01, 0, 0, 0, 0.01]),
    # θ3 on its lower limit: q's odd joints sum to c − 4π, a turn the corner's seeds skipped
    # (k = −1 … 1): answered 4.07 rad farther than q
    "second_turn": ([0.125, 0.5, 0.5, 0.5, 0.03125, 0.5, 0.25], [0, 0, -1, 0, 0, 0, 0], [0.0] * 3,
                    [0.01, 0, 0.01, 0, 0, 0.01, -0.01]),
    # θ7 on its upper limit, q_ref 0.3 off in θ3: the descent stalled 5.7e-3 rad from θ7's
    # bound along the wrist's self-motion, 1.1e-4 farther than q (settled when doubtful)
    "stalled_far": ([0.5, 0.5, 0.375, 0.5, 0.375, 0.5, 0.5], [0, 0, 0, 0, 0, 0, 1], [0.0] * 3,
                    [0, 0, 0.3, 0, 0, 0, 0]),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(ALIGNED_FIXED))
def test_near_aligned_fixed_cases(near_case, name):
    """nearest(fk(q), q_ref) at the aligned corner solves the pose and is no farther than q (1e-8)."""
    aligned_check(*near_case, tuple(np.array(x, dtype=float) for x in ALIGNED_FIXED[name]))


# with θ5 on its limit and q_ref on the ideal arm's corner family (θ3 − 0.01, θ7 + 0.01) the
# descent stopped 1.4e-6 from q, 9e-7 farther (ALIGNED_FIXED: now settled)
@pytest.mark.slow
@SLOW
@given(case=aligned_corner())
def test_near_aligned_corner_many(near_case, case):
    aligned_check(*near_case, case)


@settings(FAST, max_examples=5)
@given(
    u=st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7),
    offset=st.lists(st.floats(-1e-3, 1e-3), min_size=7, max_size=7),
)
def test_polisher_finish_reaches_the_pose(near_case, u, offset):
    """Polisher.finish from q + offset (≤ 1e-3 rad) reproduces fk(q) to 1e-12 by Pinocchio's FK."""
    arm, ik = near_case
    q = configuration(arm, np.array(u), np.zeros(7, dtype=int), np.zeros(7))
    T = arm.fk(q)
    s, err = ik._polisher.finish(T, q + np.array(offset))
    assert err <= 1e-13
    assert_solves(arm, T, s)
    held = np.zeros(7, dtype=bool)
    held[0] = True  # θ1 kept at q's: the other six, a square system, converge back onto q's branch
    s, err = ik._polisher.finish(T, q + np.where(held, 0.0, offset), held=held)
    assert s[0] == q[0] and err <= 1e-13
    assert_solves(arm, T, s)


def test_polisher_finish_at_the_singular_root(near_case):
    """At the aligned corner (θ2 = θ4 = θ6 = 0, θ1 and θ3 on limits) finish from q_ref reaches the pose.

    The damped polish from the numeric IK's answer there stalled at 2e-12 (the SolverError of
    test_near_singular_at_limits_solved).
    """
    arm, ik = near_case
    q = near_singular_corner(arm, [-1, 0, 1, 0, 0, 0, 0])
    T = arm.fk(q)
    s, _ = ik._polisher.finish(T, np.clip(q + np.array([0, 0, 0, 0, 0, 0, 0.01]), arm.lower, arm.upper))
    assert_solves(arm, T, s)


def test_near_seeds_from_the_widened_ideal_arm(near_case):
    """The seed's θ4, 2e-4 inside its limit, needs 2.0968 > 2.0942 on the ideal arm (none there).

    The ideal arm with widened ranges seeds the polish: nearest(T, q) is q.
    """
    arm, ik = near_case
    q = np.array([-2.9660817787349067, -0.42521289023967435, -2.96630099069201, 2.0940011741996343,
                  2.5485495178504616, -1.2580068259542343, 3.0535384132959247])  # fmt: skip
    T = arm.fk(q)
    with pytest.raises(pl.errors.Unreachable):
        ik.ideal.nearest(T, q)
    assert np.linalg.norm(ik.nearest(T, q) - q) <= 1e-9


@settings(FAST, max_examples=6)
@given(
    u=st.lists(st.floats(0.1, 0.9), min_size=7, max_size=7),
    lam=st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6),
    sense=st.sampled_from([-1, 1]),
)
def test_settle_reaches_the_constrained_minimum_at_an_arc_end(near_case, u, lam, sense):
    """Q_ref built from the KKT conditions at q (θ7 on a bound): settle from 1e-5 along the arc returns q.

    q has θ7 on its upper (sense 1) or lower limit; q_ref = q + sense · 0.1 e7 + Jᵀλ, so
    (q − q_ref) = −Jᵀλ − 0.1 sense e7: the gradient lies in the normal space of the
    solutions plus the bound's outward normal with a positive multiplier, and q is the
    constrained minimum (the arc end; the first-order term rules).
    """
    arm, ik = near_case
    pol = ik._polisher
    q = configuration(arm, np.array(u), np.array([0, 0, 0, 0, 0, 0, sense]), np.zeros(7))
    T = arm.fk(q)
    _, J = pol._search(T).error_jacobian(q)
    q_ref = q + 0.1 * sense * np.eye(7)[6] + J.T @ np.array(lam)
    x, err = pol.polish(T, q - sense * np.eye(7)[6] * 1e-5, hold=6)  # θ7 1e-5 inside: the arc
    assert err <= 1e-13 and abs(x[6] - q[6]) == pytest.approx(1e-5, rel=1e-6)
    s = pol.settle(T, x, q_ref, tol=1e-13)
    assert_solves(arm, T, s)
    assert np.abs(s - q).max() <= 1e-10, (s - q).tolist()


@settings(FAST, max_examples=6)
@given(
    u=st.lists(st.floats(0.1, 0.9), min_size=7, max_size=7),
    lam=st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6),
    off=st.floats(-1e-3, 1e-3),
)
def test_settle_reaches_an_interior_stationary_point(near_case, u, lam, off):
    """q_ref = q + Jᵀλ makes q a stationary point of the distance on the self-motion (a minimum for small λ).

    From a solution ~1e-3 away along the curve settle returns q (to 1e-9 rad: the secant on
    g = tᵀ(x − q_ref), exact to rounding at a simple root), no farther than the start.
    """
    arm, ik = near_case
    pol = ik._polisher
    q = configuration(arm, np.array(u), np.zeros(7, dtype=int), np.zeros(7))
    T = arm.fk(q)
    _, J = pol._search(T).error_jacobian(q)
    q_ref = q + J.T @ np.array(lam)
    x, err = pol.polish(T, q + off * np.eye(7)[0], hold=0)  # θ1 moved by off: another point of the curve
    assert err <= 1e-13
    s = pol.settle(T, x, q_ref, tol=1e-13)
    assert_solves(arm, T, s)
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(x - q_ref) + 1e-15
    assert np.abs(s - q).max() <= 1e-9, (s - q).tolist()
