"""planner.ik.analytic: the closed-form solver picked from the joint axes, not the names."""

import numpy as np
import pytest
from conftest import rtb_urdf

import planner as pl
from planner.errors import InvalidInput
from planner.ik.analytic import analytic, recognize_armar
from planner.ik.near import NearIK
from planner.ik.srs import SrsIK
from planner.robots.arm import Arm

IIWA = "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"


def test_armar_arms_get_armar_ik():
    ik = analytic(pl.robots.armar7())
    assert isinstance(ik, pl.ik.ArmarIK)
    arm = pl.robots.armar7(l_s=0.12, l_u=0.33, l_f=0.25, l_h=0.1)
    assert recognize_armar(arm) == pytest.approx({"l_s": 0.12, "l_u": 0.33, "l_f": 0.25, "l_h": 0.1})
    # the same kinematics under another name is still recognized (structure, not names)
    renamed = Arm(arm.model, arm.tip, name="someone_else")
    ik = analytic(renamed)
    assert isinstance(ik, pl.ik.ArmarIK)
    q = np.array([0.2, -0.3, -0.5, 1.0, 1.2, 0.1, -0.2])
    T = renamed.fk(q)
    qn = ik.nearest(T, q)
    assert np.abs(renamed.fk(qn) - T).max() <= 1e-9


def test_panda_gets_panda_ik(panda):
    mod = pytest.importorskip("planner.ik.panda")
    assert isinstance(analytic(panda), mod.PandaIK)


def test_nominal_iiwa_gets_srs_ik(tmp_path):
    text = open(rtb_urdf(IIWA)).read()
    text = text.replace('xyz="-0.00043624 0 0.36"', 'xyz="0 0 0.36"').replace(
        'xyz="0.00043624 0 0.42"', 'xyz="0 0 0.42"'
    )
    path = tmp_path / "iiwa.urdf"
    path.write_text(text)
    assert isinstance(analytic(pl.robots.from_urdf(str(path), tip="tool0")), SrsIK)


def test_rtb_iiwa_urdf_gets_the_near_closed_form():
    """Its 0.436 mm shoulder offset: not exactly SRS (SrsIK refuses it), within NEAR_TOL (NearIK)."""
    arm = pl.robots.from_urdf(rtb_urdf(IIWA), tip="tool0")
    with pytest.raises(InvalidInput, match=r"shoulder offset 0\.00043624 m"):
        SrsIK(arm)
    assert isinstance(analytic(arm), NearIK)


def test_other_arms_are_refused_saying_what_they_are(ur5):
    with pytest.raises(InvalidInput, match="6 joints") as err:
        analytic(ur5)
    assert "not ARMAR-like" in str(err.value) and "not SRS" in str(err.value)
    with pytest.raises(InvalidInput, match="4 joints"):
        analytic(pl.robots.hoap2())
