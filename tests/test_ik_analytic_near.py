"""analytic() on arms near a known structure: the nearest ideal arm's closed form, polished.

Truths: the real arm's own Pinocchio FK (every answer must reproduce its pose to 1e-12), its
limits, the configuration a pose came from (a known solution), the deviation computed by
hand from the URDF's numbers, and, for ARMAR and Panda, the redundancy parameter held exactly.
"""

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot_urdf, rtb_urdf

import planner as pl
from planner.errors import InvalidInput, Unreachable
from planner.ik import analytic
from planner.ik.analytic import structure_of
from planner.ik.near import NEAR_TOL, ApproximateIntervals, NearIK, nearest_ideal
from planner.ik.srs import SrsIK, recognize
from planner.robots.arm import Arm

IIWA = "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
OFFSET = 0.00043624  # m: rtb-data's axes 2-3 sit this far off axis 1 (in x), undone at joint 4


def pose_error(arm, q, T) -> float:
    F = arm.fk(q)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def in_limits(arm, q) -> bool:
    return bool(np.all(q >= arm.lower) and np.all(q <= arm.upper))


@pytest.fixture(scope="module")
def rtb_iiwa():
    return pl.robots.from_urdf(rtb_urdf(IIWA), tip="tool0")


@pytest.fixture(scope="module")
def rtb_ik(rtb_iiwa):
    return analytic(rtb_iiwa)


def test_the_rtb_iiwa_gets_the_polished_srs_closed_form(rtb_iiwa, rtb_ik):
    """The ideal arm: S the least-squares meeting point of axes 1-3, exactly SRS.

    Axis 1 is the z axis, axes 2 (y) and 3 (z) pass through x = −a (a = 0.43624 mm): the point
    minimizing x² + 2 (x + a)² is x = −2a/3, so axis 1 moves 2a/3 and axes 2, 3 move a/3.
    """
    assert structure_of(rtb_iiwa) == "near-srs"
    assert isinstance(rtb_ik, NearIK) and rtb_ik.structure == "srs" and isinstance(rtb_ik.ideal, SrsIK)
    assert rtb_ik.deviation == pytest.approx(2 * OFFSET / 3, rel=1e-9)
    assert recognize(rtb_iiwa) is None and recognize(rtb_ik.ideal_arm).misfit <= 1e-15
    np.testing.assert_allclose(rtb_ik.ideal.params.shoulder, [-2 * OFFSET / 3, 0.0, 0.36], atol=1e-15)
    np.testing.assert_array_equal(rtb_ik.ideal_arm.lower, rtb_iiwa.lower)


def test_rtb_iiwa_nearest_reproduces_every_pose_to_1e_12(rtb_iiwa, rtb_ik):
    """200 random poses and 15 near the stretched elbow: nearest in the limits, pose ≤ 1e-12.

    Also no farther from q_ref than the configuration the pose came from, and from that
    configuration itself it returns it.
    """
    arm, ik = rtb_iiwa, rtb_ik
    rng = np.random.default_rng(1414)
    for _ in range(200):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)
        q_ref = rng.uniform(arm.lower, arm.upper)
        qn = ik.nearest(T, q_ref)
        assert pose_error(arm, qn, T) <= 1e-12 and in_limits(arm, qn)
        assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(q - q_ref) + 1e-9
        assert np.linalg.norm(ik.nearest(T, q) - q) <= 1e-9
    # near the stretched elbow, where the ideal arm's reach differs by the deviation
    for _ in range(15):
        q = rng.uniform(arm.lower, arm.upper)
        q[3] = rng.uniform(-1e-3, 1e-3)
        T = arm.fk(q)
        qn = ik.nearest(T, rng.uniform(arm.lower, arm.upper))
        assert pose_error(arm, qn, T) <= 1e-12 and in_limits(arm, qn)


def test_rtb_iiwa_the_rest_of_the_interface(rtb_iiwa, rtb_ik):
    """solve, solve_all, solve_batch, follow polished to 1e-12; intervals flagged approximate."""
    arm, ik = rtb_iiwa, rtb_ik
    rng = np.random.default_rng(7)
    q = np.array([0.3, 0.8, -0.4, 1.1, 0.5, -0.9, 0.2])
    T = arm.fk(q)
    ivs = ik.intervals(T)
    assert isinstance(ivs, ApproximateIntervals) and ivs.approximate and ivs
    assert all(isinstance(b, ApproximateIntervals) for b in ik.branch_intervals(T))
    psi, _ = ik.arm_angle(q)
    rows = ik.solve(T, psi)
    assert len(rows) and np.abs(rows - q).max(axis=1).min() <= 1e-3  # the real solution near the ideal's
    for r in rows:
        assert pose_error(arm, r, T) <= 1e-12 and in_limits(arm, r)
    for r in ik.solve_all(T, per_interval=3):
        assert pose_error(arm, r, T) <= 1e-12 and in_limits(arm, r)
    Q = rng.uniform(arm.lower, arm.upper, (10, 7))
    Ts = arm.fk_batch(Q)
    qb, ok = ik.solve_batch(Ts, rng.uniform(-np.pi, np.pi, 10))
    assert ok.any()
    for i, b in zip(*np.nonzero(ok), strict=True):
        assert pose_error(arm, qb[i, b], Ts[i]) <= 1e-12
    assert np.isnan(qb[~ok]).all()
    s = np.linspace(0.0, 1.0, 11)
    path = arm.fk_batch(q + np.outer(s, [0.3, -0.2, 0.3, 0.2, 0.4, -0.3, 0.5]))
    traj = ik.follow(path, q0=q)
    assert traj.info["polished"] and np.allclose(traj.x, arm.fk_batch(traj.q)[:, :3, 3], atol=1e-15)
    for qs, Tp in zip(traj.q, path, strict=True):
        assert pose_error(arm, qs, Tp) <= 1e-12 and in_limits(arm, qs)
    assert np.abs(np.diff(traj.q, axis=0)).max() < 0.2


def test_unreachable_comes_with_the_numeric_proof(rtb_iiwa, rtb_ik):
    T = np.eye(4)
    T[:3, 3] = [2.0, 0.0, 0.5]  # 2 m from the base: beyond the sum of the link lengths
    with pytest.raises(Unreachable, match="out of reach"):
        rtb_ik.nearest(T, np.zeros(7))
    with pytest.raises(Unreachable):
        pl.ik.solve_numeric(rtb_iiwa, T, np.zeros(7))


def test_solve_numeric_uses_the_near_closed_form(rtb_iiwa, rtb_ik):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(rtb_iiwa.lower, rtb_iiwa.upper)
        T = rtb_iiwa.fk(q)
        q_ref = rng.uniform(rtb_iiwa.lower, rtb_iiwa.upper)
        np.testing.assert_array_equal(pl.ik.solve_numeric(rtb_iiwa, T, q_ref), rtb_ik.nearest(T, q_ref))


def _offset_iiwa(tmp_path, offset: float) -> Arm:
    text = open(rtb_urdf(IIWA)).read()
    text = text.replace(f'xyz="-{OFFSET} 0 0.36"', f'xyz="-{offset!r} 0 0.36"')
    text = text.replace(f'xyz="{OFFSET} 0 0.42"', f'xyz="{offset!r} 0 0.42"')
    path = tmp_path / f"iiwa_{offset}.urdf"
    path.write_text(text)
    return pl.robots.from_urdf(str(path), tip="tool0")


def test_the_tolerance_is_enforced(tmp_path):
    """1.4 mm (deviation 0.93 mm) is accepted and polished; 1.6 mm (1.07 mm) goes to the numeric IK."""
    inside = _offset_iiwa(tmp_path, 1.4e-3)
    ik = analytic(inside)
    assert isinstance(ik, NearIK) and ik.deviation == pytest.approx(2 * 1.4e-3 / 3, rel=1e-9)
    assert ik.deviation < NEAR_TOL
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.uniform(inside.lower, inside.upper)
        T = inside.fk(q)
        qn = ik.nearest(T, rng.uniform(inside.lower, inside.upper))
        assert pose_error(inside, qn, T) <= 1e-12 and in_limits(inside, qn)
    outside = _offset_iiwa(tmp_path, 1.6e-3)
    near, why = nearest_ideal(outside)
    assert near is None and "srs" in why and f"beyond {NEAR_TOL:g}" in why
    with pytest.raises(InvalidInput, match="not near one"):
        analytic(outside)


def _near_armar() -> Arm:
    """ARMAR with joint 4 shifted by (0.3, −0.2, 0.1) mm and joint 6 turned by 0.4 mrad."""
    model = pl.robots.armar7().model
    p4 = model.jointPlacements[4]
    model.jointPlacements[4] = pin.SE3(p4.rotation, p4.translation + np.array([3e-4, -2e-4, 1e-4]))
    p6 = model.jointPlacements[6]
    model.jointPlacements[6] = pin.SE3(p6.rotation @ pin.exp3(np.array([4e-4, 0.0, 0.0])), p6.translation)
    return Arm(model, pl.robots.armar7().tip, name="armar_offsets")


def test_near_armar_holds_theta1():
    arm = _near_armar()
    ik = analytic(arm)
    assert isinstance(ik, NearIK) and ik.structure == "armar" and 0 < ik.deviation <= NEAR_TOL
    rng = np.random.default_rng(5)
    for _ in range(30):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)
        rows = ik.solve(T, q[0])  # the real arm's solutions at θ1 = q[0] exactly
        assert np.all(rows[:, 0] == q[0])
        if abs(math.sin(q[3])) > 0.05:  # (near the stretched elbow the ideal rows may seed elsewhere)
            assert np.abs(rows - q).max(axis=1).min() <= 1e-7
        for r in rows:
            assert pose_error(arm, r, T) <= 1e-12 and in_limits(arm, r)
        q_ref = rng.uniform(arm.lower, arm.upper)
        qn = ik.nearest(T, q_ref)
        assert pose_error(arm, qn, T) <= 1e-12 and in_limits(arm, qn)
        assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(q - q_ref) + 1e-9


def test_near_panda_holds_q7(tmp_path):
    """example-robot-data's Panda with π/2 written 1.5708 and π/4 written 0.7854 (deviation 7e-6)."""
    text = open(robot_urdf("panda_description/urdf/panda.urdf")).read()
    text = text.replace("1.5707963267948966", "1.5708").replace("0.7853981633974483", "0.7854")
    path = tmp_path / "panda_rounded.urdf"
    path.write_text(text)
    arm = pl.robots.from_urdf(str(path), tip="panda_hand")
    ik = analytic(arm)
    assert isinstance(ik, NearIK) and ik.structure == "panda"
    assert math.pi / 2 - 1.5708 <= ik.deviation <= 1e-4  # two π/2 turns rounded by 3.7e-6 rad each
    rng = np.random.default_rng(9)
    for _ in range(30):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)
        rows = ik.solve(T, q[6])
        assert np.all(rows[:, 6] == q[6])
        assert np.abs(rows - q).max(axis=1).min() <= 1e-7
        qn = ik.nearest(T, rng.uniform(arm.lower, arm.upper))
        assert pose_error(arm, qn, T) <= 1e-12 and in_limits(arm, qn)
