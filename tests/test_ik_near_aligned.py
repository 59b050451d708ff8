"""NearIK at aligned axes: the elbow stretched with θ2 and/or θ6 at 0, on rounded / offset iiwa 14 URDFs.

The arms are :func:`test_ik_srs_rounded.iiwa_urdf` with 5 … 11 decimals and joint origins moved
by up to 1e-4 m (:mod:`test_ik_near_rounded`'s ``rounded`` fixture). The poses are T = fk(q)
with θ4 and θ2 (shoulder triple aligned), θ6 (wrist triple) or both (the aligned corner) drawn
within 0 … 1e-6 of 0, the other joints anywhere in their limits or on them. The truths: the
arm's own Pinocchio FK, and q itself (a solution within the limits):

- ``nearest(T, q_ref)`` answers, reproduces T to 1e-12 (SrsIK, where the rounding is within
  the exact recognizer's: its documented 1e-9) within the limits, and is no farther from q_ref
  than q (to 1e-8);
- the reduced problem (:mod:`planner.ik.aligned`) from seeds on the ideal family reaches T,
  and its slide ends where the distance's derivative along the real solution curve (the null
  vector of the full 6 × 7 Jacobian, by SVD here) vanishes or a joint is on its bound;
- the flips leave the nominal iiwa's pose unchanged.

The default run draws a few examples per family; ``-m slow`` many more.
"""

import math

import numpy as np
import pytest
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from test_ik_near_rounded import OFFSETS, pose_error, rounded  # noqa: F401 (the fixture)

import planner as pl
from planner.ik import aligned
from planner.ik.near import NearIK

FAST = derandomized(3)
SLOW = derandomized(200)
SMALL = (0.0, 1e-12, 1e-10, 1e-8, 1e-6)  # |θ| of the aligning joints [rad]


#: (digits, offset scale [m], seed) of the default run's arms (test_ik_near_rounded builds them too)
FAST_ARMS = [(5, 1e-5, 3), (6, 1e-4, 1), (5, 0.0, 0), (6, 0.0, 0)]


@st.composite
def aligned_poses(draw, arms=None):
    """Draw (digits, scale, seed, q fractions, aligning joints' values, edges, q_ref fractions, noise).

    Up to two odd joints are put on limits (with one triple aligned, two of its family's joints
    too: test_known_miss_two_family_joints_on_limits). The arm from ``arms`` [(digits, scale,
    seed)], or any (5 … 11 decimals, OFFSETS, seeds 0 … 3).
    """
    if arms is None:
        digits, scale, seed = (
            draw(st.integers(5, 11)),
            draw(st.sampled_from(OFFSETS)),
            draw(st.integers(0, 3)),
        )
    else:
        digits, scale, seed = draw(st.sampled_from(arms))
    u = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    kind = draw(st.sampled_from(["corner", "shoulder", "wrist"]))
    joints = {"corner": [1, 3, 5], "shoulder": [1, 3], "wrist": [3, 5]}[kind]
    small = {j: draw(st.sampled_from([-1.0, 1.0])) * draw(st.sampled_from(SMALL)) for j in joints}
    edge = np.zeros(7, dtype=int)
    for j in draw(st.lists(st.sampled_from([0, 2, 4, 6]), max_size=2, unique=True)):
        edge[j] = draw(st.sampled_from([-1, 1]))
    u_ref = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    noise = draw(st.sampled_from([None, 0.01, 0.3]))
    return digits, scale, seed, u, small, edge, u_ref, noise


def configurations(arm, u, small, edge, u_ref, noise):
    """Return (q, q_ref): q at fractions u (edges on limits, small joints set); q_ref by u_ref or noise."""
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = lo + u * (hi - lo)
    q = np.where(edge < 0, lo, np.where(edge > 0, hi, q))
    for j, v in small.items():
        q[j] = v
    if noise is None:
        return q, lo + u_ref * (hi - lo)
    return q, np.clip(q + noise * (2.0 * u_ref - 1.0), lo, hi)


def aligned_check(rounded, case):  # noqa: F811 (the fixture)
    digits, scale, seed, u, small, edge, u_ref, noise = case
    arm, ik = rounded(digits, scale, seed)
    q, q_ref = configurations(arm, u, small, edge, u_ref, noise)
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper), s.tolist()
    assert pose_error(arm, s, T) <= (1e-12 if isinstance(ik, NearIK) else 1e-9), (q.tolist(), q_ref.tolist())
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-8, (q.tolist(), q_ref.tolist())


@FAST
@given(case=aligned_poses(FAST_ARMS))
def test_nearest_at_aligned_axes(rounded, case):  # noqa: F811
    aligned_check(rounded, case)


@pytest.mark.slow
@SLOW
@given(case=aligned_poses())
def test_nearest_at_aligned_axes_many(rounded, case):  # noqa: F811
    aligned_check(rounded, case)


def _family(ik, q):
    """Return (A, sense) of q's aligned family on the arm (the senses from its axes at q)."""
    A = aligned.aligned_sets(q, 1e-2)[0]
    omega = ik._polisher._search(ik.arm.fk(q)).error_jacobian(q)[1][3:]
    return A, np.sign(omega[:, int(np.flatnonzero(A)[0])] @ omega)


@pytest.mark.parametrize("kind", ["corner", "shoulder"])
def test_reduced_solve_and_slide(rounded, kind):  # noqa: F811
    """From family seeds the reduced solve reaches T (Pinocchio FK, 1e-12); the slide ends at a KKT point.

    1e-4 m offsets, 6 decimals: full Newton's basin is ~1e-4 rad there, the seeds O(1) rad off.
    At the slide's end the derivative of ½‖q − q_ref‖² along the curve, tᵀ(q − q_ref) with t
    the null vector of the 6 × 7 Jacobian (SVD), is ~0 relative to ‖q − q_ref‖, unless a joint
    is on its bound.
    """
    arm, ik = rounded(6, 1e-4, 1)
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    q = lo + np.array([0.3, 0.5, 0.6, 0.5, 0.45, 0.8, 0.35]) * (hi - lo)
    q[[1, 3, 5]] = [1e-9, -1e-8, 0.0]
    if kind == "shoulder":
        q[5] = lo[5] + 0.8 * (hi[5] - lo[5])
    q_ref = lo + np.array([0.4, 0.45, 0.5, 0.55, 0.5, 0.75, 0.4]) * (hi - lo)
    T = arm.fk(q)
    search = ik._polisher._search(T)
    A, sense = _family(ik, q)
    seeds = aligned.family_seeds(q, A, sense, q_ref, lo, hi, scatter=4, rng=np.random.default_rng(3))
    solved = 0
    for y in seeds:
        F = aligned.split(A, y, lo, hi)
        p, err = aligned.reduced_solve(search, y, F, lo, hi, tol=1e-14)
        if err > 1e-13:
            continue
        solved += 1
        assert pose_error(arm, p, T) <= 1e-12
        s = aligned.slide(search, p, q_ref, np.ones(7), F, lo, hi, tol=1e-14)
        assert pose_error(arm, s, T) <= 1e-12 and np.all(s >= lo) and np.all(s <= hi)
        assert np.linalg.norm(s - q_ref) <= np.linalg.norm(p - q_ref) + 1e-15
        on_bound = np.any((s <= lo) | (s >= hi))
        t = np.linalg.svd(pl.ik.numeric_lm.chain_of(arm).error_jacobian(s, T[:3, 3], T[:3, :3])[1])[2][-1]
        assert on_bound or abs(t @ (s - q_ref)) <= 1e-6 * np.linalg.norm(s - q_ref), t @ (s - q_ref)
    assert solved >= len(seeds) // 2, (solved, len(seeds))


def landings_check(rounded, case):  # noqa: F811 (the fixture)
    """The landings come within √|F| spacings of q (on A's joints), and one of the nearest solves onto T.

    q (a solution on the arm) lies on one of the real curves; the lattice point nearest it is
    within ½ √|F| spacings, and its landing on the nearest point of the zero set of r within
    as much again (spacings 0.25 rad with one triple aligned, 0.4 at the corner, near.py's).
    From one of the three landings nearest q the reduced solve reaches T (Pinocchio FK,
    1e-12) within the limits: at the corner a landing can sit where r has a minimum short of
    0 (no solution there). Drawn q with a family joint within 2 spacings of a bound are
    skipped: its arc can be shorter than the lattice resolves (0.14 rad from three bounds at the
    corner: the nearest landing 1.97 rad off), and NearIK solves those ends as bound cases.
    """
    digits, scale, seed, u, small, edge, u_ref, noise = case
    arm, ik = rounded(digits, scale, seed)
    if not isinstance(ik, NearIK):
        return
    q, _ = configurations(arm, u, small, edge, u_ref, noise)
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    T = arm.fk(q)
    search = ik._polisher._search(T)
    A, sense = _family(ik, q)
    spacing = 0.25 if A.sum() == 3 else 0.4
    if np.min(np.minimum(q - lo, hi - q)[A]) < 2.0 * spacing:
        return  # q's arc can end within a spacing: the curve ends on bounds are bound_cases' (near.py)
    landed = aligned.landings(search, q, A, sense, lo, hi, spacing=spacing)
    assert np.all(landed >= lo) and np.all(landed <= hi)
    gap = np.abs(landed[:, A] - q[A]).max(1)
    assert gap.min() <= math.sqrt(A.sum() - 1) * spacing, gap.min()
    reached = []
    for z in landed[np.argsort(gap)[:3]]:  # the nearest three: one can be a false landing (docstring)
        p, err = aligned.reduced_solve(search, z, aligned.split(A, z, lo, hi), lo, hi, tol=1e-14)
        if err <= 1e-13:
            assert pose_error(arm, p, T) <= 1e-12 and np.all(p >= lo) and np.all(p <= hi)
            reached.append(p)
    assert reached


@FAST
@given(case=aligned_poses(FAST_ARMS))
def test_landings_visit_the_curve_of_q(rounded, case):  # noqa: F811
    landings_check(rounded, case)


@pytest.mark.slow
@SLOW
@given(case=aligned_poses())
def test_landings_visit_the_curve_of_q_many(rounded, case):  # noqa: F811
    landings_check(rounded, case)


def test_bound_cases():
    """One or two family joints on bounds: C(3, 1)·2 + C(3, 2)·4 = 18 cases for a triple, 32 for four."""
    lo, hi = -np.arange(1.0, 8.0), np.arange(1.0, 8.0)
    A = np.array([True, False, True, False, True, False, False])
    cases = aligned.bound_cases(A, lo, hi)
    assert len(cases) == 18
    seen = set()
    for at in cases:
        H = ~np.isnan(at)
        assert 1 <= H.sum() <= 2 and not (H & ~A).any()
        assert np.all((at[H] == lo[H]) | (at[H] == hi[H]))
        seen.add(tuple(np.nan_to_num(at, nan=0.0)))
    assert len(seen) == 18
    A[6] = True
    assert len(aligned.bound_cases(A, lo, hi)) == 4 * 2 + 6 * 4


@st.composite
def family_slices(draw):
    """Draw (A, sense, lo, hi, x, ref, at): an aligned set, ranges of 1 … 6 rad, ref ≤ 1 rad beyond them."""
    A = np.zeros(7, dtype=bool)
    A[draw(st.sampled_from([[0, 2, 4], [2, 4, 6], [0, 2, 4, 6]]))] = True
    floats = st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7)
    width = 1.0 + 5.0 * np.array(draw(floats))
    lo = -width * np.array(draw(floats))
    hi = lo + width
    sense = np.array(draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=7, max_size=7)))
    x = lo + np.array(draw(floats)) * width
    ref = lo - 1.0 + np.array(draw(floats)) * (width + 2.0)
    cases = aligned.bound_cases(A, lo, hi)
    at = draw(st.sampled_from([None, *cases]))
    return A, sense, lo, hi, x, ref, at


@derandomized(40)
@given(case=family_slices())
def test_family_seeds_nearest_member(case):
    """The projection of ref is its nearest member of each turn of the family (against 4,000 drawn).

    Each turn k of the family (free joints meeting Σ s_j θ_j = c + 2πk, held ones at ``at``)
    gets its first seed; no member drawn on that turn is nearer to ref over A's joints, ref
    within the limits or up to 1 rad beyond them (the clipped ref's projection is not the
    nearest there: 1.658 against a drawn member's 1.504 before).
    """
    A, sense, lo, hi, x, ref, at = case
    rng = np.random.default_rng(0)
    c = float(sense[A] @ x[A])
    seeds = aligned.family_seeds(x, A, sense, ref, lo, hi, scatter=4000, rng=rng, at=at)

    def turn(y):
        return round((float(sense[A] @ y[A]) - c) / (2.0 * math.pi))

    first: dict = {}
    nearest: dict = {}
    for y in seeds:
        assert np.all(y[A] >= lo[A] - 1e-12) and np.all(y[A] <= hi[A] + 1e-12)
        k, d = turn(y), float(np.linalg.norm(y[A] - ref[A]))
        assert abs(float(sense[A] @ y[A]) - c - 2.0 * math.pi * k) <= 1e-9
        first.setdefault(k, d)
        nearest[k] = min(nearest.get(k, math.inf), d)
    for k, d in first.items():
        assert d <= nearest[k] + 1e-9, (k, d, nearest[k])


@pytest.mark.parametrize("on", [(0,), (0, 2)])
def test_reduced_solve_on_bounds(rounded, on):  # noqa: F811
    """Family joints held on bounds: the reduced solve reaches T at the curve's end or the box's corner.

    6 decimals, 1e-4 m offsets, the shoulder triple aligned (θ2 = 1e-9, θ4 = 0) with θ1 (and θ3)
    on the upper limit in q. The seeds (:func:`aligned.family_seeds` with ``at``) come from a
    member moved 0.7 rad along the family and with the other joints 0.05 rad off q's. With two
    held only θ5 of the family is left: the 6 equations in 5 unknowns are consistent at q
    alone, so the answer is q (to 1e-10). With θ1 held the answer is a point of the curve on
    θ1's bound (FK to 1e-12), the held joint exactly there.
    """
    arm, ik = rounded(6, 1e-4, 1)
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    q = lo + np.array([0.9, 0.5, 0.8, 0.5, 0.3, 0.7, 0.35]) * (hi - lo)
    q[[1, 3]] = [1e-9, 0.0]
    q[list(on)] = hi[list(on)]
    T = arm.fk(q)
    search = ik._polisher._search(T)
    A, sense = _family(ik, q)
    x = q.copy()
    x[[0, 4]] += sense[[0, 4]] * np.array([-0.7, 0.7])
    x[[5, 6]] += 0.05
    held = np.isin(np.arange(7), on)
    cases = aligned.bound_cases(A, lo, hi)
    (at,) = [c for c in cases if np.array_equal(~np.isnan(c), held) and np.array_equal(c[held], hi[held])]
    seeds = aligned.family_seeds(x, A, sense, q, lo, hi, scatter=2, rng=np.random.default_rng(0), at=at)
    reached = []
    for y in seeds:
        assert np.array_equal(y[held], hi[held])
        F = aligned.split(A & ~held, y, lo, hi)
        assert F.sum() == 2 - len(on)
        p, err = aligned.reduced_solve(search, y, F, lo, hi, tol=1e-14, held=held)
        if err <= 1e-13:
            assert pose_error(arm, p, T) <= 1e-12 and np.all(p >= lo) and np.all(p <= hi)
            assert np.array_equal(p[held], hi[held])
            reached.append(p)
    assert reached
    if len(on) == 2:
        assert min(float(np.abs(p - q).max()) for p in reached) <= 1e-10


def test_flips_keep_the_pose():
    """The shoulder and wrist flips of q give the nominal iiwa 14's pose of q (to 1e-12)."""
    arm = pl.robots.iiwa14()
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)
        for y in aligned.flips(q):
            assert np.all(np.abs(y) <= math.pi)
            assert pose_error(arm, y, T) <= 1e-12


def test_aligned_sets():
    """The sets follow the small joints: the wide margin adds the set with the nearly aligned axis."""
    x = np.array([0.3, 1e-9, 0.2, -1e-7, 0.1, 0.5, 0.0])
    (A,) = aligned.aligned_sets(x, 1e-2)
    assert A.tolist() == [True, False, True, False, True, False, False]
    x[5] = 0.1  # θ6 within the wide 0.2: the corner too
    assert sorted(a.tolist() for a in aligned.aligned_sets(x, 1e-2)) == sorted(
        [[True, False, True, False, True, False, False], [True, False, True, False, True, False, True]]
    )
    x[3] = 0.5  # elbow bent: none
    assert aligned.aligned_sets(x, 1e-2) == []


def test_known_miss_two_family_joints_on_limits(rounded):  # noqa: F811
    """Found by test_nearest_at_aligned_axes_many: 7 decimals, 1e-6 m offsets, θ1 and θ3 on upper limits.

    θ2 = 1e-6, θ4 = 0 (the shoulder triple aligned): nearest answered 1.98 from q_ref, q is at 1.54
    (a strict xfail until the bound cases). With two of the family's three joints on their bounds
    the solution is an isolated corner of the box, which no free seed's reduced solve reaches: the
    case with θ1 and θ3 held there (:func:`aligned.bound_cases`) solves for it.
    """
    u = np.array([0.91886283, 0.41723948, 0.91886283, 0.71058409, 0.02942349, 0.68504787, 0.2])
    u_ref = u.copy()
    u_ref[0] = 0.81141489
    aligned_check(rounded, (7, 1e-6, 3, u, {1: 1e-6, 3: -0.0}, np.array([1, 0, 1, 0, 0, 0, 0]), u_ref, None))


def test_known_miss_shoulder_on_limit(rounded):  # noqa: F811
    """Found by test_nearest_at_aligned_axes_many: 7 decimals, 1e-6 m offsets, θ1 on its upper limit.

    θ2 = 1e-6, θ4 = 0: nearest answered 1.850 from q_ref, q is at 1.816 (a strict xfail until the
    bound cases: the curve's end on θ1's bound, slid inward).
    """
    u = np.array([0.9375, 0.5, 0.9375, 0.5, 0.125, 0.75, 0.5])
    u_ref = np.array([0.75, 0.5, 0.9375, 0.5, 0.125, 0.5, 0.5])
    aligned_check(rounded, (7, 1e-6, 3, u, {1: 1e-6, 3: -0.0}, np.array([1, 0, 0, 0, 0, 0, 0]), u_ref, None))


# the branch's held-out run (new draws, arm seeds 4-9): nearest is a verified solution and no
# farther than q, but farther than a solution that another variant of the search found
# (digits, offset scale [m], arm seed, q, q_ref, the known solution)
FARTHER_THAN_KNOWN = [
    (11, 1e-5, 9,
     [-0.5526741086397702, -1e-06, -2.96705972839, -1e-08, 2.3638960284519634, -1e-12, -3.05432619099],
     [-1.0354028211571256, 0.941929426601718, 1.9045833290712912, -1.6370022951498657, -2.61994593141869,
      -0.5239462170944598, -1.9294507663428628],
     [0.24062337841269224, 4.205480019483748e-05, -0.5902364237733762, 3.092786996004251e-05,
      -1.7830763145552855, 2.373680501034082e-05, -2.0774746400257693]),
    (11, 1e-6, 7,
     [2.7048892731344263, -1e-10, 2.8320280168955168, 0.0, 2.6465289932847207, 1.7514384053470913,
      1.5770759731820196],
     [0.7331315441519846, -0.383179824914728, -0.6472973290048283, 0.8200851976159274, 2.66157593897181,
      -0.2827414148846581, -0.37598185246236593],
     [0.38888873197536855, 1.0803451594201591e-06, -0.30783356940692636, 4.501132926957728e-06,
      1.8192064134416548, 1.751437234451166, 1.5770793121196507]),
]  # fmt: skip


@pytest.mark.parametrize("case", range(len(FARTHER_THAN_KNOWN)))
def test_known_farther_than_a_known_solution(rounded, case):  # noqa: F811
    """nearest(fk(q), q_ref) is no farther from q_ref than a known verified solution.

    The corner at 11 decimals, 1e-5 m offsets, θ3 and θ7 on limits: nearest answered 4.066 from
    q_ref, a solution at 3.524 is known (main answered 4.057); the shoulder triple at 11 decimals,
    1e-6 m: 3.512 against 3.117 (main's answer). Both were strict xfails while the reduced search
    drew 4 family members per turn, which missed the nearest curve; the landings
    (:func:`aligned.landings`: a lattice over the whole family) visit every curve. The second
    arm is 1e-6 m off its structure and its reduced residual second order, r ~ 1e-12: points
    within 1e-13 of the pose spread ~1e-3 rad across the curve, and along it the slide's
    tangent is noisy at ~1e-5 (answer 3.1168963, known 3.1168920, both at 1e-14 by FK, 3e-4
    rad apart on one curve): its slack is 1e-5 rad, the first case's 1e-8.
    """
    digits, scale, seed, q, q_ref, known = FARTHER_THAN_KNOWN[case]
    arm, ik = rounded(digits, scale, seed)
    q, q_ref, known = np.array(q), np.array(q_ref), np.array(known)
    T = arm.fk(q)
    assert pose_error(arm, known, T) <= 1e-12 and np.all(known >= arm.lower) and np.all(known <= arm.upper)
    s = ik.nearest(T, q_ref)
    assert pose_error(arm, s, T) <= 1e-12
    slack = (1e-8, 1e-5)[case]
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(known - q_ref) + slack, np.linalg.norm(s - q_ref)


# (digits, q, q_ref) of a held-out run (pybullet's iiwa, π/2 and the limits rounded, no offset;
# issue 18 family 3): nearest answered farther than the numeric IK's answer from q_ref (descended,
# reproducing T to 1e-12): 1.995 against 1.985, 2.232 against 2.222, 0.013596 against 0.013592.
# The numeric IK from q_ref now competes at aligned axes
NUMERIC_NEARER = [
    (8, [2.96705973, 1.5088823345951359, 2.5162916094064176, 1e-10, 2.96705973, 1e-10, -1.8606725014811065],
     [2.962030883527345, 1.517568055360293, 2.515085598405728, 0.0054711246661859805, 2.96705973,
      -0.00633287503789745, -1.8647539645409184]),
    (8, [0.04593975062473854, 0.3795027937289661, -2.96705973, 1e-06, -1.2483238068256075, -1e-10,
         0.39990061728130755],
     [0.8588788233910618, -0.9462537307083945, 2.0637947682523574, -0.9222775225408568, 0.9875872907823098,
      0.27418470277764895, 0.7533217357391351]),
    (6, [0.6887883958001293, -1e-10, 1.07050302687849, -1e-08, -2.4189064108215335, -0.4846134467550447,
         -1.0154174859131517],
     [-0.17284276509013008, 1.9791244045849825, -2.7580689950477324, -0.5187654419583827, -0.9438813331017832,
      -0.3796731854973554, 2.165064891578185]),
]  # fmt: skip


def _checked_nearest(rounded, digits, q, q_ref):  # noqa: F811
    """(arm, ik, T, s, q, q_ref): s = nearest(fk(q), q_ref) on the rounded iiwa, in the limits, on T."""
    arm, ik = rounded(digits, 0.0, 0)
    q, q_ref = np.array(q), np.array(q_ref)
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper) and pose_error(arm, s, T) <= 1e-12
    return arm, ik, T, s, q, q_ref


@pytest.mark.parametrize("digits, q, q_ref", NUMERIC_NEARER)
def test_nearest_no_farther_than_the_numeric_ik(rounded, digits, q, q_ref):  # noqa: F811
    """nearest(fk(q), q_ref) is no farther (1e-8) than the numeric IK's verified answer from q_ref."""
    arm, ik, T, s, q, q_ref = _checked_nearest(rounded, digits, q, q_ref)
    y = pl.ik.solve_numeric(arm, T, q_ref, closed_form=False)
    y = ik._polisher.descend(T, y, q_ref, tol=1e-13)
    assert pose_error(arm, y, T) <= 1e-12 and np.all(y >= arm.lower) and np.all(y <= arm.upper)
    assert np.linalg.norm(s - q_ref) <= min(np.linalg.norm(y - q_ref), np.linalg.norm(q - q_ref)) + 1e-8


# the same run's other "misses": the numeric IK stopped nearer q_ref but 1.5e-12 (2.8e-12) short
# of the pose, the error along the stretched arm (z), σ_min(J) ~ 2e-12: a stationary point of ‖e‖
# (e ⟂ range J), not a solution, which NearIK rightly does not accept (its 1e-12 is no rounding
# floor: the hand is ~1.3 m from the base, its FK exact to ~1e-16)
SHORT_OF_THE_POSE = [
    ([-2.1403660035565215, 1e-06, 2.96705973, 1e-06, 2.96705973, 1.999399782121417, 2.8197656991393827],
     [-1.0810054837811547, -0.056959401707441515, 2.2188166437539127, 1.745392536970639, -0.8101058788936113,
      0.2876385158097423, -1.044612449428603]),
    ([2.96705973, 1e-06, -2.425349314978859, 0.0, -2.0010768425553858, -1.6292820606309049,
      2.760200295565675],
     [-0.4669686540491118, -0.43241253450025163, -2.0775537715542387, -1.5553351217134206,
      0.12672962245330233, 0.27643437532792436, 0.1095777457607312]),
]  # fmt: skip


@pytest.mark.parametrize("q, q_ref", SHORT_OF_THE_POSE)
def test_the_numeric_ik_stops_short_of_the_pose(rounded, q, q_ref):  # noqa: F811
    """There the numeric IK's point misses T by > 1e-12 with e ⟂ range J (‖Jᵀe‖ ≤ 1e-3 σ_max ‖e‖).

    nearest answers a verified solution (1e-12) within the limits, no farther than q.
    """
    arm, ik = rounded(8, 0.0, 0)
    q, q_ref = np.array(q), np.array(q_ref)
    T = arm.fk(q)
    y = pl.ik.solve_numeric(arm, T, q_ref, closed_form=False)
    y = ik._polisher.descend(T, y, q_ref, tol=1e-13)
    e, J = ik._polisher._search(T).error_jacobian(y)
    assert pose_error(arm, y, T) > 1e-12
    assert np.linalg.norm(J.T @ e) <= 1e-3 * np.linalg.norm(J, 2) * np.linalg.norm(e)
    assert pose_error(arm, ik._polisher.finish(T, y)[0], T) > 1e-12
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper) and pose_error(arm, s, T) <= 1e-12
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-8


# (digits, q, q_ref) of the same run where q itself was nearer: 0.4816 against 0.4794 (8 decimals,
# the corner, θ1 on its limit), 0.3570 against 0.3554 (6, θ2 = θ4 ≈ 0, θ5 and θ7 on limits), and
# 1.2e-6 farther (6, the corner, θ1 on its limit). J's σ_min there is 1e-18 … 1e-15 of σ_max: the
# solutions near q are more than a curve and the one-dimensional descents crept; the descent
# over the flat set (Polisher.descend_flat) now follows them
Q_NEARER = [
    (8, [-2.96705973, 1e-06, 2.221367202573173, -1e-10, -0.11400388873626799, 1e-08, 1.7703201750368334],
     [-2.8278560126060635, 0.06862494816939799, 1.9383864216412858, 0.13153186359604419,
      -0.4044088510221248, 0.15477061141385684, 1.7779754089940802]),
    (6, [-0.5574725055242729, -1e-08, 0.9780971740269901, -1e-10, -2.96706, 1.8667053175065065, 3.054326],
     [-0.3632800245142963, 0.10863695028368923, 1.2419823569128547, 0.07744847362490628, -2.96706,
      1.9009878450016764, 3.054326]),
    (6, [2.96706, -1e-08, -2.772094179221552, 1e-08, -1.1745372513658943, 0.0, 1.2094269690581618],
     [2.96706, 0.0021016734400485294, -2.696096636418977, -0.25383196326322865, -1.0126631155460457,
      -0.2259586031021078, 1.318251646158583]),
]  # fmt: skip


@pytest.mark.parametrize("digits, q, q_ref", Q_NEARER)
def test_nearest_over_a_flat_solution_set(rounded, digits, q, q_ref):  # noqa: F811
    """nearest(fk(q), q_ref) reproduces T (1e-12) within the limits, no farther from q_ref than q (1e-8)."""
    _, _, _, s, q, q_ref = _checked_nearest(rounded, digits, q, q_ref)
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-8


def against_numeric_check(rounded, case):  # noqa: F811
    """nearest(fk(q), q_ref) is no farther (1e-8) than q, nor than the numeric IK's verified answer.

    The numeric IK's answer from q_ref, descended, counts where it reproduces T to 1e-12 within
    the limits (at aligned axes it can stop 1e-12 … 1e-11 short: test_the_numeric_ik_stops_short_of_the_pose).
    """
    digits, scale, seed, u, small, edge, u_ref, noise = case
    arm, ik = rounded(digits, scale, seed)
    q, q_ref = configurations(arm, u, small, edge, u_ref, noise)
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper) and pose_error(arm, s, T) <= 1e-12
    known = [float(np.linalg.norm(q - q_ref))]
    try:
        y = ik._polisher.descend(T, pl.ik.solve_numeric(arm, T, q_ref, closed_form=False), q_ref, tol=1e-13)
    except pl.errors.PlannerError:
        y = None
    if y is not None and pose_error(arm, y, T) <= 1e-12 and np.all(y >= arm.lower) and np.all(y <= arm.upper):
        known.append(float(np.linalg.norm(y - q_ref)))
    assert np.linalg.norm(s - q_ref) <= min(known) + 1e-8, (q.tolist(), q_ref.tolist())


#: pybullet's iiwa with 8 and 6 decimals, no offset (the held-out run's arms)
ROUNDED_ONLY = [(8, 0.0, 0), (6, 0.0, 0)]


@FAST
@given(case=aligned_poses(ROUNDED_ONLY))
def test_nearest_against_the_numeric_ik(rounded, case):  # noqa: F811
    against_numeric_check(rounded, case)


# Formerly a non-strict xfail: the shoulder triple aligned (θ2 = 1e-10, θ4 = 1e-6) with θ7 on
# its lower limit, 8 decimals, q_ref 0.3 off: the answer was 4.2e-5 farther than q (σ_min(J)
# ~ 1e-13 σ_max). The draw has changed since (the modules' constants seed it), all 200
# examples pass (187 s), and 60 such poses drawn on purpose found no miss.
@pytest.mark.slow
@SLOW
@given(case=aligned_poses(ROUNDED_ONLY))
def test_nearest_against_the_numeric_ik_many(rounded, case):  # noqa: F811
    against_numeric_check(rounded, case)
