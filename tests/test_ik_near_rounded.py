"""``analytic(arm)`` on iiwa 14 URDFs with rounded constants and link offsets, elbow stretched.

The arms are pybullet's iiwa 14 (:mod:`test_ik_srs_rounded`'s joints) with the π-constants and
limits rounded to 5 … 11 decimals and every joint origin moved by a seeded offset of up to
1e-4 m: ``analytic`` answers them with :class:`planner.ik.near.NearIK` (or SrsIK where
the rounding is within the exact recognizer's 1e-9). The poses are T = fk(q) with the elbow
stretched (|θ4| ≤ 1e-6) and, at the aligned corner, θ2, θ6 ≈ 0 as well, so q is a known
solution within the limits. The truths: the arm's own Pinocchio FK and q itself.

- ``nearest(T, q_ref)`` answers (no SolverError, NotConverged or Unreachable), reproduces T to
  1e-11 (SrsIK: its documented 1e-9) within the limits and is no farther from q_ref than q
  (+ 1e-6 rad: it is the locally nearest solution from the best seed, not a proved global one);
- ``intervals(T)`` contains q's arm angle (within 1e-3 rad: NearIK's intervals are the ideal
  arm's, marked approximate, and differ from the real arm's near their ends);
- at the aligned corner an answer is verified the same way, and a failure is NotConverged
  saying that the pose is at the corner (the real solutions there lie on short arcs of
  ~1e-4 rad basins that the seeds do not always reach).
"""

import numpy as np
import pytest
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from test_ik_srs_rounded import iiwa_urdf, pose_error

import planner as pl
from planner.errors import NotConverged
from planner.ik import analytic
from planner.ik.near import NearIK

FAST = derandomized(6)
SLOW = derandomized(200)
OFFSETS = (0.0, 1e-6, 1e-5, 1e-4)  # m: the largest link offset of an arm


_ARMS: dict = {}


@pytest.fixture(scope="module")
def rounded(tmp_path_factory):
    """rounded(digits, scale, seed) → (arm, analytic(arm)); offsets uniform in ±scale [m]."""
    folder = tmp_path_factory.mktemp("near_rounded")

    def make(digits: int, scale: float, seed: int):
        key = (digits, scale, seed)
        if key not in _ARMS:
            offsets = np.random.default_rng(seed).uniform(-scale, scale, (7, 3))
            path = folder / f"iiwa_{digits}_{scale:g}_{seed}.urdf"
            path.write_text(iiwa_urdf(digits, offsets))
            arm = pl.robots.from_urdf(str(path), tip="tool0")
            _ARMS[key] = (arm, analytic(arm))
        return _ARMS[key]

    return make


def assert_verified(arm, ik, T, s):
    """Check that s is within the limits and reproduces T: to 1e-11 (NearIK) or SrsIK's 1e-9."""
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper), s.tolist()
    assert pose_error(arm, s, T) <= (1e-11 if isinstance(ik, NearIK) else 1e-9)


@st.composite
def stretched(draw, corner: bool):
    """Draw (digits, scale, seed, u, q4, u_ref): an arm and q (θ4 = q4, |q4| ≤ 1e-6), q_ref by fractions u."""
    digits = draw(st.integers(5, 11))
    scale = draw(st.sampled_from(OFFSETS))
    seed = draw(st.integers(0, 3))
    u = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    if not corner:  # θ2, θ6 at least 0.05 of their ranges from 0 (an aligned triple: test_shoulder_aligned)
        side = np.array(draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=2, max_size=2)))
        u[[1, 5]] = 0.5 + side * (0.05 + 0.9 * np.abs(u[[1, 5]] - 0.5))
    q4 = draw(st.floats(-1e-6, 1e-6))
    u_ref = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    q2 = draw(st.floats(-1e-9, 1e-9)) if corner else None
    return digits, scale, seed, u, q4, u_ref, q2


def configurations(arm, u, q4, u_ref, q2):
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = lo + u * (hi - lo)
    q[3] = q4
    if q2 is not None:
        q[1], q[5] = q2, 0.0
    return q, lo + u_ref * (hi - lo)


def stretched_check(rounded, case):
    digits, scale, seed, u, q4, u_ref, q2 = case
    arm, ik = rounded(digits, scale, seed)
    q, q_ref = configurations(arm, u, q4, u_ref, q2)
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert_verified(arm, ik, T, s)
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-6, (q.tolist(), q_ref.tolist())
    ivs = ik.intervals(T)
    psi = ik.arm_angle(q)[0]
    assert any(lo - 1e-3 <= psi <= hi + 1e-3 for lo, hi in ivs), (psi, list(ivs))


def corner_check(rounded, case):
    digits, scale, seed, u, q4, u_ref, q2 = case
    arm, ik = rounded(digits, scale, seed)
    q, q_ref = configurations(arm, u, q4, u_ref, q2)
    T = arm.fk(q)
    try:
        s = ik.nearest(T, q_ref)
    except NotConverged as e:
        assert "aligned corner" in str(e)
        return
    assert_verified(arm, ik, T, s)


@FAST
@given(case=stretched(corner=False))
def test_stretched_elbow(rounded, case):
    stretched_check(rounded, case)


@pytest.mark.slow
@SLOW
@given(case=stretched(corner=False))
def test_stretched_elbow_many(rounded, case):
    stretched_check(rounded, case)


@FAST
@given(case=stretched(corner=True))
def test_aligned_corner(rounded, case):
    corner_check(rounded, case)


@pytest.mark.slow
@SLOW
@given(case=stretched(corner=True))
def test_aligned_corner_many(rounded, case):
    corner_check(rounded, case)


def test_intervals_beyond_the_ideal_reach(rounded):
    """6 decimals, no offset: T = fk(q) lies 6.5e-9 m beyond the ideal arm's reach; intervals had [].

    They are now the intervals of T moved just within it and contain q's arm angle.
    """
    arm, ik = rounded(6, 0.0, 0)
    q = np.array([-2.204108988343237, -0.0030248825894707565, 0.6023034339399178, -7.40452101201404e-07,
                  -2.089248862987227, 1.793686050866166, -2.6241512066345134])  # fmt: skip
    T = arm.fk(q)
    assert ik.ideal.intervals(T) == []
    psi = ik.arm_angle(q)[0]
    ivs = ik.intervals(T)
    assert ivs.approximate and any(lo <= psi <= hi for lo, hi in ivs)
    assert any(any(lo <= psi <= hi for lo, hi in per) for per in ik.branch_intervals(T))


# θ2 = θ4 = 0 (axes 1 and 3 on one line, elbow stretched), θ6 ≠ 0: the shoulder triple aligned,
# found by test_stretched_elbow_many before it kept θ2, θ6 off 0. NotConverged (the numeric IK's
# searches stop at 2.6e-11 … 6.7e-11); another case answered 2.005 from q_ref with q at 1.852.
# Solved by the reduced problem at aligned axes (planner/ik/aligned.py; test_ik_near_aligned.py)
SHOULDER_ALIGNED = [
    (5, 1e-5, 3, np.array([0.5, 0.5, 0.5, 0.5, 0.5, 0.75, 0.25]), 0.0, np.full(7, 0.5), None),
    (5, 1e-5, 3, np.array([0.5, 0.5, 0.5, 0.5, 0.5, 0.8125, 0.0625]), 0.0, np.full(7, 0.5), None),
]


@pytest.mark.parametrize("index", range(len(SHOULDER_ALIGNED)))
def test_shoulder_aligned(rounded, index):
    """The stretched elbow with θ2 = 0 (not θ6): solved, no farther from q_ref than q (was NotConverged)."""
    stretched_check(rounded, SHOULDER_ALIGNED[index])


def test_no_intervals_far_beyond_the_reach(rounded):
    """The stretched pose moved 5 cm away from the shoulder point S: beyond the 0.82 m reach, no intervals.

    The wrist is 0.126 m from the hand, so the move lengthens |W − S| by ≥ 5 cos 9° cm.
    """
    arm, ik = rounded(6, 1e-5, 1)
    q = configurations(arm, np.full(7, 0.3), 0.0, np.full(7, 0.5), None)[0]
    T = arm.fk(q)
    S = np.array([0.0, 0.0, 0.36])
    T[:3, 3] += 0.05 * (T[:3, 3] - S) / np.linalg.norm(T[:3, 3] - S)
    assert ik.intervals(T) == []
    assert all(per == [] for per in ik.branch_intervals(T))


@pytest.mark.parametrize("seed", range(2))
def test_corner_pose_that_raised(rounded, seed):
    """5 decimals, no offset, at the corner: nearest raised SolverError ("please report this pose").

    The real solutions there lie in basins of ~1e-4 rad: the seeds spread over the corner's
    family find one, and the answer reproduces T within the limits (it is not always as near
    q_ref as q: for seed 1, 7.174 against q's 7.160).
    """
    arm, ik = rounded(5, 0.0, 0)
    q = np.array([-2.1796242468016587, 1e-09, 1.6917303365054668, -1.9672755222296496e-07,
                  1.5949238759121833, 0.0, -2.1438463015562634])  # fmt: skip
    T = arm.fk(q)
    q_ref = np.random.default_rng(seed).uniform(arm.lower, arm.upper)
    s = ik.nearest(T, q_ref)
    assert_verified(arm, ik, T, s)


def test_nearest_no_farther_than_the_known_solution(rounded):
    """6 decimals, no offset, elbow stretched to 4e-8: nearest was 2.609 from q_ref, q 2.537 (issue 18)."""
    arm, ik = rounded(6, 0.0, 0)
    q = np.array([0.45591240995628945, 0.0566990754049268, 0.7573167499928375, -4.1961147073588494e-08,
                  -0.9682529322192086, 0.5930454308949633, -2.5449161958344373])  # fmt: skip
    q_ref = np.array([-0.279961089311191, -1.201217757481674, 0.4040439845158601, 0.711756350754305,
                      -2.2252165685795884, -0.8503974682637367, -2.6754359906528995])  # fmt: skip
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert_verified(arm, ik, T, s)
    assert np.linalg.norm(s - q_ref) <= np.linalg.norm(q - q_ref) + 1e-6
