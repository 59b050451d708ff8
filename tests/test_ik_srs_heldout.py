"""SrsIK.nearest on two misses of the held-out run of issue 18 family 3 (new seeds, 900 poses).

The truth, written here: q itself, a solution of its pose (nearest is no farther from q_ref,
to the slack the answer's own pose error allows, :func:`assert_no_farther_than_q`).
"""

import numpy as np
import pytest
from test_ik_srs_rounded import assert_no_farther_than_q, iiwa_urdf

import planner as pl
from planner.ik.srs import SrsIK


@pytest.fixture(scope="module")
def urdf_arm(tmp_path_factory):
    """urdf_arm(digits, offsets) → (arm, SrsIK) of pybullet's iiwa 14 URDF written that way."""
    folder = tmp_path_factory.mktemp("heldout_urdfs")

    def make(digits, offsets=None):
        path = folder / f"iiwa_{digits}_{offsets is not None}.urdf"
        path.write_text(iiwa_urdf(digits, offsets))
        arm = pl.robots.from_urdf(str(path), tip="tool0")
        return arm, SrsIK(arm)

    return make


def test_corner_of_two_limits_on_an_offset_arm(urdf_arm):
    """θ5 and θ7 on their upper limits, the arm SRS to a misfit of 1.3e-10 (joint origins moved ≤ 1.5e-10 m).

    Nowhere near singular; on the ideal arm whose closed form seeds the search the rows at q's
    arm angle are 8.6e-10 beyond both limits and the feasible interval's end 5.4e-8: no
    candidate near q, and nearest answered 3.347 from q_ref with q at 0.483. On an arm that is
    SRS only to a misfit the interval-end rows with joints beyond their bounds are now finished
    with those joints held there, as near singular poses.
    """
    offsets = np.random.default_rng(2126).uniform(-1.0, 1.0, (7, 3)) * 1.5e-10
    arm, ik = urdf_arm(None, offsets)
    assert 1e-14 < ik.params.misfit <= 1e-9
    q = [-1.9485013671220703, -0.5317044882682562, -0.4103167089155675, 0.3729793994804167,
         2.9670597283903604, -0.42243688824436476, 3.0543261909900767]  # fmt: skip
    q_ref = [-1.9005581363485564, -0.6132592947752142, -0.6984630322778747, 0.7364226804192399,
             2.9670597283903604, -0.4440542953975485, 2.960987103834548]  # fmt: skip
    assert_no_farther_than_q(arm, ik, q, q_ref)


def test_both_triples_near_aligned_elbow_on_its_limit(urdf_arm):
    """10 decimals: θ2 = −3.3e-7, θ6 = 3e-12, θ4 on its upper limit (bent: no line family).

    The pair families' members nearest q_ref (0.625 away) polish only to 2.2e-8 (Newton and
    Gauss–Newton both stall: the solutions sweep the near family over ~ε of arm angle), and
    nearest answered 1.537 from q_ref with q at 0.730. The member finished with its aligned
    middle angles held at the row's, then freed, reaches the pose to 1e-13: 0.714.
    """
    arm, ik = urdf_arm(10)
    q = [-0.45214548014886136, -3.32023918329127e-07, 1.2025313584381139, 2.0943951024,
         1.9853560997779822, 3.08348895732684e-12, 2.941313895893759]  # fmt: skip
    q_ref = [-0.3863525354098692, -0.38032964456020396, 1.7542079673726234, 2.0380749479881803,
             1.877404021547228, -0.22941939336226755, 3.054326191]  # fmt: skip
    assert_no_farther_than_q(arm, ik, q, q_ref)
