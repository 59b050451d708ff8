"""SrsIK.nearest with the elbow stretched and exactly one triple (near) aligned.

θ4 within ±[1e-12, 1e-6] of stretched and one of θ2, θ6 in {0} ∪ ±[1e-12, 1e-6] (the other
at least 0.05 rad from aligned): three odd axes come within that of one line and the pose
fixes only their (signed) sum to first order, while the closed form's arm angle ψ resolves
neither the elbow nor the aligned pair. 0–2 joints on their limits, q_ref uniform or q plus
noise, on the nominal iiwa 14, pybullet's URDF rounded to 9–11 decimals and test_ik_srs's
other SRS arm (no chain families: stretched at θ4 = δ4 + π, wrist aligned at θ6 = −π/2). The truths,
written here: q itself (a solution: nearest is no farther from q_ref, to the slack the pose's
rounding allows) and, where θ_mid is exactly aligned, the aligned pair's member nearest q_ref
with q's other joints (an exact solution then, whatever θ4: to the misfit of a rounded arm).
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_ik_srs import other_srs
from test_ik_srs_family import _family_optimum
from test_ik_srs_rounded import assert_no_farther_than_q, iiwa_urdf, in_limits, pose_error, slack

import planner as pl
from planner.ik.srs import SrsIK

_ARMS: dict = {}


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """arms(digits) → (arm, SrsIK): the nominal iiwa 14 (None), pybullet's rounded URDF, or "other"."""
    folder = tmp_path_factory.mktemp("stretched_one_urdfs")

    def make(digits):
        if digits not in _ARMS:
            if digits is None:
                arm = pl.robots.iiwa14()
            elif digits == "other":
                arm = other_srs()
            else:
                path = folder / f"iiwa_{digits}.urdf"
                path.write_text(iiwa_urdf(digits))
                arm = pl.robots.from_urdf(str(path), tip="tool0")
            _ARMS[digits] = (arm, SrsIK(arm))
        return _ARMS[digits]

    return make


_SMALL = st.tuples(st.sampled_from([-1.0, 1.0]), st.floats(6.0, 12.0)).map(lambda t: t[0] * 10.0 ** -t[1])


@st.composite
def stretched_one_cases(draw):
    """(digits, the aligned middle joint 1 or 5, q (7,) as fractions and overrides, q_ref rule)."""
    digits = draw(st.sampled_from([None, 9, 10, 11, "other"]))
    mid = draw(st.sampled_from([1, 5]))
    # the other joints off their limits by 1 % of the range: the limits are on_limits' draw
    u = draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7))
    theta4 = draw(_SMALL)
    theta_mid = draw(st.one_of(st.just(0.0), _SMALL))
    on_limits = draw(st.lists(st.sampled_from([0, 2, 4, 6, 6 - mid]), max_size=2, unique=True))
    sides = draw(st.lists(st.booleans(), min_size=2, max_size=2))
    ref = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    noisy = draw(st.booleans())
    return digits, mid, u, theta4, theta_mid, list(zip(on_limits, sides, strict=False)), ref, noisy


def _check(arms, case):
    digits, mid, u, theta4, theta_mid, limits, ref, noisy = case
    arm, ik = arms(digits)
    lower, upper = arm.lower, arm.upper
    q = lower + np.array(u) * (upper - lower)
    stretched = math.remainder(ik.form._delta4 + math.pi, 2.0 * math.pi)
    q[3], q[mid] = stretched + theta4, ik.form.phi[mid // 4] + theta_mid
    q[6 - mid] = math.copysign(max(abs(q[6 - mid]), 0.05), q[6 - mid])
    for j, high in limits:
        q[j] = upper[j] if high else lower[j]
    q = np.clip(q, lower, upper)
    r = lower + np.array(ref) * (upper - lower)
    q_ref = np.clip(q + 0.6 * (np.array(ref) - 0.5), lower, upper) if noisy else r
    T = arm.fk(q)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    dn = float(np.linalg.norm(qn - q_ref))
    assert dn <= np.linalg.norm(q - q_ref) + slack(arm, qn, T) + 1e-9
    if theta_mid == 0.0:  # the pair's axes coincide exactly (any θ4): its members are solutions
        i, k = (0, 2) if mid == 1 else (4, 6)
        member = _family_optimum(q, q_ref, lower, upper, i, k)
        e = pose_error(arm, member, T)  # ~1e-16, or the rounded arm's misfit times the move
        assert e <= 1e-9
        # the elbow's share of the slack: √(e / c), c ≥ 0.1 m the elbow's curvature
        assert dn <= np.linalg.norm(member - q_ref) + math.sqrt(e / 0.1) + slack(arm, qn, T) + 1e-9


@settings(derandomize=True, deadline=None, max_examples=6)
@given(stretched_one_cases())
def test_nearest_is_no_farther_than_known_solutions(arms, case):
    """Stretched elbow, one triple aligned: nearest ≤ q and (θ_mid = 0) ≤ the pair's nearest member."""
    _check(arms, case)


@pytest.mark.slow
@settings(derandomize=True, deadline=None, max_examples=300)
@given(stretched_one_cases())
def test_nearest_is_no_farther_than_known_solutions_slow(arms, case):
    """The same family, 300 draws."""
    _check(arms, case)


# held-out draws of this family (seeded, q on limits by the draw) where nearest was farther than
# q before the corner search took misfit-aligned free pairs, the stretched band and arms
# without chain families: (arm, q, q_ref)
HELD_OUT = [
    (None, [-1.7722795645460614, -2.99903792517594e-11, 1.225566400295076, -4.68987685676969e-10,
            -2.630546879377037, 0.9752598548711773, -3.0543261909900767],
     [-1.8004171429389124, -0.3365428881980682, 1.2056842346853904, -0.011602014329519463,
      -2.2433782680360834, 1.535279891176886, -3.0543261909900767]),
    (None, [-2.9670597283903604, 0.0, -1.2785986512169802, -3.318894842321563e-09, -1.68205721261863,
            -1.5494124846258353, -0.21504280115027807],
     [-2.9670597283903604, -0.08736813955177943, -1.2510100815114915, -0.13056447379531175,
      -1.7071918634305618, -1.8747922172440137, -0.32714191257243364]),
    (None, [2.3358559067945395, 1.97665983145392e-08, -1.4471625755598438, 1.6422279763058378e-08,
            -2.9670597283903604, -2.0943951023931953, 1.6111077410572587],
     [2.292151155018866, -0.052239554755380384, -1.1996473417415392, -0.4099572781161301,
      -2.904231014209858, -2.0943951023931953, 1.5004710257988363]),
    ("other", [1.564753536381831, 6.893876122934563e-11, -0.6214081847036945, -0.20131710837156727,
               1.0159047570074065, -1.2281156421512454, -2.194004795546705],
     [1.3594794129840828, 0.32815370283908235, -1.0027234312209328, -0.24260340125424384,
      1.0136972711200252, -1.6255093073444864, -1.6774133023897613]),
    ("other", [-0.8474912884556074, -3.4602310160479364e-07, 2.6, -0.2013171084594739, 1.0591815565835754,
               0.8544409720654544, -1.8634659988863245],
     [-0.8488207994148992, -0.4086923703999204, 2.6, -0.3, 0.8742382689277912, 0.7661348893001002,
      -2.4860479822597177]),
    ("other", [2.3256097031004908, 1.97665983145392e-08, -0.8218088708963567, -0.20131709195236058, -2.8,
               -1.7, 1.1478322048234717],
     [2.281904951324817, -0.052239554755380384, -0.574293637078052, -0.3, -2.7371712858194974, -1.7,
      1.0371954895650493]),
]  # fmt: skip


@pytest.mark.parametrize("case", range(len(HELD_OUT)))
def test_held_out_stretched_one_aligned(arms, case):
    """nearest(fk(q), q_ref) is no farther from q_ref than q (q clipped into the limits)."""
    digits, q, q_ref = HELD_OUT[case]
    assert_no_farther_than_q(*arms(digits), q, q_ref)


# found by the slow variant before its joints were kept 1 % off their limits: θ1 and θ2 on
# their lower limits, q_ref on its limits, the wrist triple aligned to 3e-8
KNOWN_MISSES = [
    (None, 5, [0.0, 0.0, 0.28256234503380423, 0.0, 0.25, 0.0, 0.125], -1e-06, -3.162277660168379e-08, [],
     [0.0, 0.0, 0.625, 0.0, 0.0, 0.0, 0.0], False),
]  # fmt: skip


@pytest.mark.parametrize("case", range(len(KNOWN_MISSES)))
def test_known_misses_on_limits(arms, case):
    """No farther than q: nearest was 4.350 from q_ref, q at 3.961, before the held-bound candidates."""
    _check(arms, KNOWN_MISSES[case])


# srs7's held-out run, outside this family: other_srs with the shoulder triple aligned (θ2 ≈ 0),
# the elbow 0.2 rad from stretched and a joint on its limit (θ6 = 1.9 or θ1 = 2.9); nearest
# answered 1.271, 5.027 and 3.495 from q_ref where q is at 1.003, 4.579 and 0.531
ALIGNED_NOT_STRETCHED = [
    ("other", [-0.6822723753909739, 0.0, -0.21422724901487356, -5.508856825567854e-07, -1.1012264594567718,
               1.9, 1.6849871815991455],
     [-1.2041775578344152, 0.5283487153890308, -0.12894442275004567, 0.08833493507619578,
      -0.46277055227434516, 1.8786705214730242, 1.859689568962128]),
    ("other", [2.9, 4.867320837997605e-08, 1.1657795890859224, -6.919191108027354e-12, 0.6988564659110441,
               1.9, 0.13514132116414324],
     [1.3286845820500828, -1.7030084343804524, 0.9076896847012872, 1.309132190362447, 0.7763471283679917,
      -1.3614673390459673, 1.915509660484338]),
    ("other", [2.9, -2.912907773029355e-11, 0.5695540327025359, -6.876051906866972e-09, 2.2,
               -0.7903711074402117, 2.3605916739480333],
     [2.6808027226891804, -0.1553112363005554, 0.7170313397481232, -0.017541362478253775, 1.865772536964041,
      -0.9875122192116863, 2.1670076155652427]),
]  # fmt: skip


@pytest.mark.parametrize("case", range(len(ALIGNED_NOT_STRETCHED)))
def test_aligned_not_stretched_known_misses(arms, case):
    """nearest(fk(q), q_ref) no farther from q_ref than q: axes 1, 3, 5 on one line (θ4 = 0 there)."""
    digits, q, q_ref = ALIGNED_NOT_STRETCHED[case]
    assert_no_farther_than_q(*arms(digits), q, q_ref)
