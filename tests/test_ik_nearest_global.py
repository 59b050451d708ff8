"""``nearest`` is the global nearest: of the Panda, ARMAR, SRS and near-SRS closed forms.

For a configuration q (some joints within 1e-3 of a limit) and q_ref = q + noise clipped to the
limits, the answer s of ``nearest(fk(q), q_ref)`` must reproduce the pose and satisfy

- |s − q_ref| ≤ |q − q_ref| + 1e-9 (q itself is a solution of the pose), and
- |s − q_ref| ≤ min over a dense scan of the redundancy parameter of |x − q_ref| + 1e-9, x every
  solution at every scanned value (each a verified solution of the pose, so no resolution
  allowance is needed in this direction).

The scan is independent of the solvers' own search (no grid, bound or refinement of theirs): it
calls ``solve_batch`` at evenly spaced parameter values. The default run draws few examples;
the ``slow`` run many more.
"""

import math

import numpy as np
import pytest
from conftest import dense_min, derandomized, robot_urdf, rtb_urdf
from hypothesis import given
from hypothesis import strategies as st

import planner as pl
from planner.ik import PandaIK, analytic
from planner.ik.srs import SrsIK

IIWA = "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
FAST = derandomized(12)
SLOW = derandomized(300)


@st.composite
def near_limit_cases(draw, scales=(0.01, 0.05, 0.3, 2.0)):
    """Draw (u, edge, noise), one configuration and its reference's offset.

    u ∈ [0, 1]⁷ the position in each range; edge[j] ∈ {0, −1, +1} puts joint j within 1e-3 of
    its lower (−1) or upper (+1) limit; noise (7,) [rad] at one of ``scales`` (near to far).
    """
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    edge = draw(st.lists(st.sampled_from([0, 0, 0, -1, 1]), min_size=7, max_size=7))
    scale = draw(st.sampled_from(scales))
    noise = draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7))
    return np.array(u), np.array(edge), scale * np.array(noise)


def configuration(arm, u, edge) -> np.ndarray:
    """Return q inside the limits: joint j at fraction u_j of its range, or within 1e-3 of a limit."""
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = lo + u * (hi - lo)
    q = np.where(edge < 0, lo + 1e-3 * u, q)
    return np.where(edge > 0, hi - 1e-3 * u, q)


def check_global(arm, ik, case, lo: float, hi: float, n: int, *, usable=None, tol=None) -> None:
    """Check nearest's answer against q and the dense scan of the parameter over [lo, hi].

    ``usable(ik, T, q)`` False skips the example (a known defect pinned by its own test);
    ``tol(q)`` [rad] replaces the 1e-9 of both comparisons (ill-conditioned configurations).
    """
    u, edge, noise = case
    q = configuration(arm, u, edge)
    q_ref = np.clip(q + noise, arm.lower, arm.upper)
    T = arm.fk(q)
    if usable is not None and not usable(ik, T, q):
        return
    s = ik.nearest(T, q_ref)
    F = arm.fk(s)
    assert np.abs(F[:3, 3] - T[:3, 3]).max() < 1e-9 and np.abs(F[:3, :3] - T[:3, :3]).max() < 1e-9
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper)
    d, eps = float(np.linalg.norm(s - q_ref)), 1e-9 if tol is None else tol(q)
    assert d <= float(np.linalg.norm(q - q_ref)) + eps, (q.tolist(), q_ref.tolist())
    assert d <= dense_min(ik, T, q_ref, lo, hi, n) + eps, (q.tolist(), q_ref.tolist())


# -- the Panda: q7 ----------------------------------------------------------------------------------
@pytest.fixture(scope="module", params=["panda_link8", "panda_hand"])
def panda_case(request):
    arm = pl.robots.from_urdf(robot_urdf("panda_description/urdf/panda.urdf"), tip=request.param)
    return arm, PandaIK(arm)


def panda_check(panda_case, case, n=4001):
    arm, ik = panda_case
    check_global(arm, ik, case, arm.lower[6], arm.upper[6], n)


def test_panda_nearest_next_to_an_interval_end(panda_case):
    """The reproducer: the minimum lies inside the partial cell after an interval's start.

    q2 reaches its lower limit at q7 ≈ 2.0773; the nearest solution is at q7 ≈ 2.0913, between
    that end and the first grid point (the search there was skipped on a bound that was not one).
    """
    arm, ik = panda_case
    if arm.tip != "panda_link8":
        pytest.skip("the reproducer's pose is panda_link8's")
    q = np.array([1.2346514585836785, -1.759214631441519, -0.8437032050061433, -0.37769000404661,
                  -2.678156153891682, 0.6048812793083232, 2.084451893911846])  # fmt: skip
    q_ref = np.array([1.2047544266309662, -1.7628, -0.8733725472906914, -0.3332979474445998,
                      -2.662189992236355, 0.5901869867536341, 2.1664371922326984])  # fmt: skip
    T = arm.fk(q)
    d = np.linalg.norm(ik.nearest(T, q_ref) - q_ref)
    assert d <= np.linalg.norm(q - q_ref) + 1e-9
    assert d <= dense_min(ik, T, q_ref, 2.07, 2.17, 20001) + 1e-9


def test_panda_nearest_across_a_wrapped_joint(panda_case):
    """The cell bound takes a wrapped joint round its turn.

    Between two grid points q3 runs 3.3847 (−2.8985 wrapped), over its wrap to −2.8849 and
    back to 3.372: the chord bound (22.5) hid branch 4's interval whose end is the answer
    (D = 4.79); the reference (no pruning) finds it.
    """
    arm, ik = panda_case
    if arm.tip != "panda_link8":
        pytest.skip("the pose is panda_link8's")
    q = np.array([-2.8971783119579926, 1.7627501101640144, -2.896656525042776, -2.469791612480905,
                  -2.8969413587547943, 3.458664547966729, 2.897158102095198])  # fmt: skip
    q_ref = np.array([-2.466522669274547, 0.6516990514812719, -1.8429952158980378, -2.987657276077128,
                      -2.767907965490497, 2.8849238684321383, 1.5512097746371567])  # fmt: skip
    T = arm.fk(q)
    d = np.linalg.norm(ik.nearest(T, q_ref) - q_ref)
    assert d <= np.linalg.norm(ik.reference().nearest(T, q_ref) - q_ref) + 1e-9
    assert d <= dense_min(ik, T, q_ref, 1.0, 1.04, 4001) + 1e-9


# Formerly open (strict xfails until the ψ events and the cells' joint-rate test of the scan):
# windows between two limits next to a ψ event, and tents of M_b that its own chords missed
PANDA_OPEN = {
    # the scan's intervals leave out q's own window (q2, q6 within 5e-4 of their limits)
    "intervals_miss_a_window": (
        [-2.3433086611571947, 1.7626770125886744, -2.7156367979593408, -1.2537610905773875,
         1.5787006307066869, 3.752010169199894, -0.5240039152531621],
        [-2.147869910515369, 1.7628, -2.4846520390624383, -1.4912942736120667,
         1.4707262337633125, 3.7525, -0.6481932430247379],
    ),
    # the compiled pruning drops branch 4's interval in the 20 mrad q7 window (a one-cell grid)
    "pruned_in_a_narrow_window": (
        [2.896570274147675, 1.4986775754681916, 2.8965093723799575, -3.0709336599226726,
         2.8967393508682866, 3.751741088150067, 2.641656833110248],
        [2.888011478700449, 1.4982927201130603, 2.8973, -3.0704859423726467,
         2.890864488416453, 3.7525, 2.641083771795621],
    ),
    # the compiled pruned grid loses branch 6's nearest region (4.04 against 0.3375)
    "pruned_grid": (
        [-2.896616661334477, 1.7622710241722372, -2.896343850243467, -2.0587060682381413,
         -0.8534988852943717, -0.01709086812829568, 2.873993917464684],
        [-2.7483431436107715, 1.7628, -2.669517741342781, -2.2152117314471713,
         -0.8266386822843762, 0.10478489136633318, 2.8973],
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(PANDA_OPEN))
def test_panda_open_cases(name):
    arm = pl.robots.from_urdf(robot_urdf("panda_description/urdf/panda.urdf"), tip="panda_link8")
    ik = PandaIK(arm)
    q, q_ref = (np.array(x) for x in PANDA_OPEN[name])
    T = arm.fk(q)
    d = np.linalg.norm(ik.nearest(T, q_ref) - q_ref)
    assert d <= np.linalg.norm(q - q_ref) + 1e-9
    assert d <= dense_min(ik, T, q_ref, arm.lower[6], arm.upper[6], 4001) + 1e-9


@FAST
@given(case=near_limit_cases())
def test_panda_nearest_is_global(panda_case, case):
    panda_check(panda_case, case)


@pytest.mark.slow
@SLOW
@given(case=near_limit_cases())
def test_panda_nearest_is_global_many(panda_case, case):
    panda_check(panda_case, case)


# -- ARMAR: θ1 ----------------------------------------------------------------------------------
def armar_tol(q) -> float:
    """Return 1e-9 + 2e-15 / sin²θ4 [rad].

    Near the stretched elbow the closed form's θ3 and θ5 lose precision as 1/sin²θ4 (measured:
    1.3e-9 from q at θ4 = 1e-3, 4.6e-9 at 5e-4); that is the answer's accuracy, not a miss.
    """
    return 1e-9 + 2e-15 / max(math.sin(q[3]) ** 2, 1e-12)


def armar_check(arm, ik, case, n=4001):
    check_global(arm, ik, case, arm.lower[0], arm.upper[0], n, tol=armar_tol)


def test_armar_stretched_at_the_limits(arm, ik):
    """θ1, θ2, θ5, θ6, θ7 exactly at their lower limits, θ4 = 1e-3 (nearly stretched).

    At θ1 = its lower limit branch σ = +1 computes θ5 9.5e-10 below its limit 0 (θ3 and θ5 are
    accurate to ~ε / sin²θ4 only): it was wrapped to 2π, beyond the tolerance 1e-10, so the
    seed's own θ1 was not feasible and nearest answered 4.93 away. θ3's and θ5's tolerance now
    scales with 1 / sin²θ4, and the clip keeps θ3 + θ5: nearest returns q.
    """
    q = np.array([-math.pi / 2, -math.pi / 2, 0.174532925, 1e-3, 0.0, -math.pi / 4, -math.pi / 4])
    q = np.clip(q, arm.lower, arm.upper)
    assert np.linalg.norm(ik.nearest(arm.fk(q), q) - q) <= 1e-9


@FAST
@given(case=near_limit_cases())
def test_armar_nearest_is_global(arm, ik, case):
    armar_check(arm, ik, case)


@pytest.mark.slow
@SLOW
@given(case=near_limit_cases())
def test_armar_nearest_is_global_many(arm, ik, case):
    armar_check(arm, ik, case)


# -- SRS (the nominal iiwa 14): ψ --------------------------------------------------------------------
@pytest.fixture(scope="module")
def srs_case():
    arm = pl.robots.iiwa14()
    return arm, SrsIK(arm)


def test_srs_at_two_limits(srs_case):
    """θ4, θ5 exactly at their lower limits, θ2 1e-8 above its lower limit.

    ψ lies 3e-8 inside its interval's end, where θ5 crosses its limit; the interval used to
    end at θ2's root, 3e-8 further, where θ5 is 1.8e-10 below its limit (wrapped by 2π): the
    cell between was tested feasible at its middle. q_ref moves θ7 by 0.01 and nearest
    answered 0.116 away; the cuts now sit half the tolerance beyond the limits.
    """
    arm, ik = srs_case
    u = np.array([0.5, 1e-5, 0.4375, 0.0, 0.0, 0.009765625, 0.5])
    q = configuration(arm, u, np.array([0, -1, 0, 0, 0, 0, 0]))
    q_ref = np.clip(q + np.array([0, 0, 0, 0, 0, 0, 0.01]), arm.lower, arm.upper)
    assert np.linalg.norm(ik.nearest(arm.fk(q), q_ref) - q_ref) <= np.linalg.norm(q - q_ref) + 1e-9


@FAST
@given(case=near_limit_cases())
def test_srs_nearest_is_global(srs_case, case):
    check_global(*srs_case, case, -math.pi, math.pi, 4001)


@pytest.mark.slow
@SLOW
@given(case=near_limit_cases())
def test_srs_nearest_is_global_many(srs_case, case):
    check_global(*srs_case, case, -math.pi, math.pi, 4001)


# -- NearIK (the rtb-data iiwa 14, 0.44 mm off SRS): ψ of the ideal arm, polished ----------------------
@pytest.fixture(scope="module")
def near_case():
    arm = pl.robots.from_urdf(rtb_urdf(IIWA), tip="tool0")
    return arm, analytic(arm)


def test_near_far_reference_next_to_the_elbow_limit(near_case):
    """Joints 1, 3 at their lower, 4 and 7 near their upper limits, q_ref 2.83 away.

    q's θ4 (2.0940, 2e-4 inside its limit) has its counterpart on the ideal arm only at 2.0968,
    beyond the limit: the ideal arm had no solution, the local solve answered 3.38 away. The
    ideal arm with widened ranges seeds the polish (2.8301 < 2.8302 of q).
    """
    arm, ik = near_case
    q = np.array([-2.9660817787349067, -0.42521289023967435, -2.96630099069201, 2.0940011741996343,
                  2.5485495178504616, -1.2580068259542343, 3.0535384132959247])  # fmt: skip
    q_ref = np.array([-2.870495521827288, 1.400125747450801, -2.0998696557629355, 2.0942,
                      2.9668, -0.04902220068199936, 1.5430085996779517])  # fmt: skip
    assert np.linalg.norm(ik.nearest(arm.fk(q), q_ref) - q_ref) <= np.linalg.norm(q - q_ref) + 1e-9


# NearIK is not proved global (planner/ik/near.py): held to q and the scan for q_ref within
# 0.3 rad per joint; a far q_ref (2 rad) can still lose to q near the limits (test_ik_near_limits NEAR_OPEN)
NEAR_SCALES = (0.01, 0.05, 0.3)


@FAST
@given(case=near_limit_cases(scales=NEAR_SCALES))
def test_near_nearest_is_global(near_case, case):
    check_global(*near_case, case, -math.pi, math.pi, 721)


@pytest.mark.slow
@SLOW
@given(case=near_limit_cases(scales=NEAR_SCALES))
def test_near_nearest_is_global_many(near_case, case):
    check_global(*near_case, case, -math.pi, math.pi, 721)
