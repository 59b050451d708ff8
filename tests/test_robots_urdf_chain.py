"""from_urdf's ``base=`` and ``locked=``: the arm's joints from a chosen link, the others at given values.

The truths: Pinocchio's full model of the same URDF (every joint free) at the configuration
that puts the locked joints at their values and the arm's joints at q, and finite
differences of the arm's own FK.
"""

import os
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot_urdf
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner.errors import InvalidInput, ProblemFileError

PR2 = "pr2_description/urdf/pr2.urdf"
TIP = "r_gripper_tool_frame"


def _full_configuration(full: pin.Model, values: dict) -> np.ndarray:
    """Pinocchio's neutral configuration of ``full``, the named joints (1-DoF, continuous) at their value."""
    q = pin.neutral(full)
    for name, value in values.items():
        joint = full.joints[full.getJointId(name)]
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            q[joint.idx_q] = value
    return q


def _chain_names(full: pin.Model, tip: str, skip: int) -> list[str]:
    """Names of the joints from the root to ``tip`` after the first ``skip`` (universe included)."""
    joint = full.frames[full.getFrameId(tip)].parentJoint
    return [full.names[j] for j in full.supports[joint]][skip:]


@pytest.fixture(scope="module")
def pr2():
    path = robot_urdf(PR2)
    with pl._silence.silenced():
        full = pin.buildModelFromUrdf(path)
    return path, full


@settings(deadline=None, max_examples=25, derandomize=True)
@given(
    torso=st.floats(0.0, 0.31),
    shoulder=st.floats(-0.5236, 1.3963),
    u=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7),
)
def test_the_arm_from_the_torso_is_the_full_model_at_the_locked_values(pr2, torso, shoulder, u):
    """PR2's right arm from torso_lift_link, torso and left shoulder locked: the full model's FK, J."""
    path, full = pr2
    locked = {"torso_lift_joint": torso, "l_shoulder_lift_joint": shoulder}
    arm = pl.robots.from_urdf(path, tip=TIP, base="torso_lift_link", locked=locked)
    assert arm.n == 7
    q = np.asarray(arm.lower) + np.asarray(u) * (np.asarray(arm.upper) - np.asarray(arm.lower))
    names = _chain_names(full, TIP, skip=2)  # universe, torso_lift_joint
    qf = _full_configuration(full, {**locked, **dict(zip(names, q, strict=True))})
    data = full.createData()
    pin.framesForwardKinematics(full, data, qf)
    np.testing.assert_allclose(arm.fk(q), data.oMf[full.getFrameId(TIP)].homogeneous, atol=1e-12)
    # the Jacobian against central differences of the arm's own FK (base-aligned: ṗ, ω)
    J, eps = arm.jacobian(q), 1e-6
    for j in range(arm.n):
        dq = np.zeros(arm.n)
        dq[j] = eps
        hi, lo = arm.fk(q + dq), arm.fk(q - dq)
        np.testing.assert_allclose(J[:3, j], (hi[:3, 3] - lo[:3, 3]) / (2 * eps), atol=1e-7)
        W = (hi[:3, :3] - lo[:3, :3]) / (2 * eps) @ arm.fk(q)[:3, :3].T  # [ω]×
        np.testing.assert_allclose(J[3:, j], [W[2, 1], W[0, 2], W[1, 0]], atol=1e-7)


def test_without_base_the_torso_is_an_arm_joint(pr2):
    path, full = pr2
    arm = pl.robots.from_urdf(path, tip=TIP)
    assert arm.n == 8 and np.isclose(arm.upper[0], 0.31)


def test_tiago_from_its_torso():
    """A second robot: TIAGo's arm from torso_lift_link (the torso locked at 0.2 m), 7 joints."""
    path = robot_urdf("tiago_description/robots/tiago.urdf")
    with pl._silence.silenced():
        full = pin.buildModelFromUrdf(path)
    arm = pl.robots.from_urdf(
        path, tip="arm_tool_link", base="torso_lift_link", locked={"torso_lift_joint": 0.2}
    )
    assert arm.n == 7
    rng = np.random.default_rng(7)
    names = _chain_names(full, "arm_tool_link", skip=2)
    data = full.createData()
    for _ in range(20):
        q = rng.uniform(arm.lower, arm.upper)
        pin.framesForwardKinematics(
            full,
            data,
            _full_configuration(full, {"torso_lift_joint": 0.2, **dict(zip(names, q, strict=True))}),
        )
        np.testing.assert_allclose(
            arm.fk(q), data.oMf[full.getFrameId("arm_tool_link")].homogeneous, atol=1e-12
        )


def test_locked_links_carry_their_collision_shapes_to_the_locked_value(pr2):
    """A link moved by a locked joint (the torso, the left upper arm) is posed at the locked value.

    Each shape of such a body is fixed to the base: its pose with the values moves by the same
    rigid motion D = oMf(values) oMf(0)⁻¹ as the link's frame in the full model.
    """
    path, full = pr2
    locked = {"torso_lift_joint": 0.2, "l_shoulder_lift_joint": 0.5}
    arms = [pl.robots.from_urdf(path, tip=TIP, base="torso_lift_link", locked=v) for v in (locked, None)]
    # the arm's bodies as arm.geometry reads them, without fitting its sphere proxy (~25 s for PR2)
    moved, zero = (pl.collision.load_geometry(a.model, path, proxy=False) for a in arms)
    data = full.createData()
    frames = {}
    for key, values in (("moved", locked), ("zero", {})):
        pin.framesForwardKinematics(full, data, _full_configuration(full, values))
        frames[key] = {f.name: data.oMf[i].homogeneous.copy() for i, f in enumerate(full.frames)}
    for link in ("torso_lift_link", "l_upper_arm_link"):
        a = next(b for b in moved.bodies if b.name == link)
        b = next(b for b in zero.bodies if b.name == link)
        assert a.joint == b.joint == 0
        D = frames["moved"][link] @ np.linalg.inv(frames["zero"][link])
        for sa, sb in zip(a.shapes, b.shapes, strict=True):
            np.testing.assert_allclose(sa.pose, D @ sb.pose, atol=1e-12)


@pytest.mark.parametrize(
    ("options", "words"),
    [
        (dict(base="l_shoulder_pan_link"), "not on the path from the root to the tip"),
        (dict(base=TIP), "moves with the tip"),
        (dict(base="no_such_link"), "base frame 'no_such_link' not found"),
        (dict(base="torso_lift_link", locked={"r_elbow_flex_joint": 0.1}), "is an arm joint"),
        (dict(locked={"nope": 0.1}), "not a joint of the URDF"),
        (
            dict(base="torso_lift_link", locked={"torso_lift_joint": 0.5}),
            "outside the joint's limits [0, 0.31]",
        ),
        (dict(locked={"l_shoulder_lift_joint": float("nan")}), "expected a finite number"),
        (dict(locked=[("l_shoulder_lift_joint", 0.1)]), "locked must map joint names to values"),
    ],
)
def test_bad_base_or_locked_is_refused(pr2, options, words):
    with pytest.raises(InvalidInput) as info:
        pl.robots.from_urdf(pr2[0], tip=TIP, **options)
    assert words in str(info.value)


def _problem(tmp_path, robot: str, tip: str = TIP) -> str:
    """A reach problem file for PR2's right arm with the given [robot] lines."""
    text = f"""
name = "pr2_reach"
description = "PR2's right arm from its torso"

[robot]
kind = "urdf"
package = "example-robot-data"
file = "{PR2}"
tip = "{tip}"
{robot}

[start]
q = [0.0, 0.0, 0.0, -0.5, 0.0, -0.5, 0.0]

[target]
position = [0.55, -0.35, 0.9]
"""
    path = os.path.join(tmp_path, "pr2_reach.toml")
    with open(path, "w") as f:
        f.write(text)
    return path


def test_a_problem_file_chooses_the_chain(tmp_path, pr2):
    """[robot] base and [robot.locked]: the arm of from_urdf with the same options."""
    path = _problem(tmp_path, 'base = "torso_lift_link"\nlocked = { torso_lift_joint = 0.2 }')
    problem = pl.problems.load(path)
    arm = pl.robots.from_urdf(pr2[0], tip=TIP, base="torso_lift_link", locked={"torso_lift_joint": 0.2})
    q = np.array([0.3, 0.2, -0.4, -1.0, 0.2, -0.8, 0.1])
    assert problem.arm.n == 7
    np.testing.assert_allclose(problem.arm.fk(q), arm.fk(q), atol=1e-15)


@pytest.mark.parametrize(
    ("robot", "key"),
    [
        ('base = "torso_lift_link"\nlocked = { torso_lift_joint = 0.9 }', "robot.locked"),
        ('base = "l_shoulder_pan_link"', "robot.base"),
        ('base = "torso_lift_link"\nlocked = { torso_lift_joint = "high" }', "robot.locked.torso_lift_joint"),
        ('base = "torso_lift_link"\nlocked = 0.2', "robot.locked"),
    ],
)
def test_a_bad_chain_in_a_problem_file_names_its_key(tmp_path, pr2, robot, key):
    path = _problem(tmp_path, robot)
    with pytest.raises(ProblemFileError) as info:
        pl.problems.load(path)
    assert info.value.key == key and path in str(info.value)


def test_a_spherized_urdf_is_compared_at_the_locked_values(tmp_path):
    """The spheres' URDF is checked at the arm's locked values, not at zero.

    MotionBenchMaker's Panda with its left finger made a prismatic joint (0 … 0.04 m) in both the
    URDF and its spherized copy, the finger locked at 0.03 m: the files agree there (before, the
    spherized one was compared at 0 and refused as "not where the URDF puts it"); the spheres
    of the finger ride 0.03 m out along its axis; locked at 0.03 in the URDF but compared with a
    spherized copy whose finger is fixed at 0, the files disagree.
    """
    mbm = Path(__file__).parent / "data" / "mbm" / "panda"
    fixed = '<joint name="panda_finger_joint1" type="fixed">'
    prismatic = (
        '<joint name="panda_finger_joint1" type="prismatic">'
        '<limit lower="0" upper="0.04" effort="20" velocity="0.2"/>'
    )
    for name in ("panda.urdf", "panda_spherized.urdf"):
        text = (mbm / name).read_text()
        assert fixed in text
        (tmp_path / name).write_text(text.replace(fixed, prismatic))
    os.symlink(mbm / "meshes", tmp_path / "meshes")
    urdf, spheres = tmp_path / "panda.urdf", tmp_path / "panda_spherized.urdf"
    arm = pl.robots.from_urdf(urdf, tip="panda_hand", locked={"panda_finger_joint1": 0.03})
    model = arm.model
    loaded = pl.collision.load_geometry(
        model, urdf, spheres=spheres, locked={"panda_finger_joint1": 0.03}, proxy=False
    )
    zero = pl.collision.load_geometry(pl.robots.from_urdf(urdf, tip="panda_hand").model, urdf, proxy=False)
    finger = [next(b for b in g.bodies if b.name == "panda_leftfinger") for g in (loaded, zero)]
    hand = model.frames[model.getFrameId("panda_hand")].placement.rotation  # in joint 7's frame
    for a, b in zip(finger[0].shapes, finger[1].shapes, strict=True):  # the finger's axis: y of panda_hand
        np.testing.assert_allclose(a.pose[:3, :3], b.pose[:3, :3], atol=1e-12)
        np.testing.assert_allclose(a.pose[:3, 3] - b.pose[:3, 3], hand @ [0.0, 0.03, 0.0], atol=1e-12)
    with pytest.raises(InvalidInput, match="not where the URDF puts it"):
        pl.collision.load_geometry(
            model, urdf, spheres=mbm / "panda_spherized.urdf", locked={"panda_finger_joint1": 0.03}
        )


def test_planner_view_takes_the_chain(tmp_path, capsys, pr2):
    """``planner view --base --locked``: the page of the 7-joint arm's trajectory; without them, one line."""
    from planner.cli import main

    path, _ = pr2
    arm = pl.robots.from_urdf(path, tip=TIP, base="torso_lift_link", locked={"torso_lift_joint": 0.2})
    q0 = 0.5 * (np.asarray(arm.lower) + np.asarray(arm.upper))
    traj = pl.trajopt.min_jerk(
        arm, q0, q_goal=np.clip(q0 + 0.2, arm.lower, arm.upper), duration=1.0, cost="joint"
    )
    traj.save(tmp_path / "t.npz")
    argv = ["view", str(tmp_path / "t.npz"), "--robot", path, "--tip", TIP]
    chain = ["--base", "torso_lift_link", "--locked", "torso_lift_joint=0.2"]
    assert main([*argv, *chain, "--html", str(tmp_path / "v.html")]) == 0
    assert (tmp_path / "v.html").read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    capsys.readouterr()
    for bad, words in (
        ([], "expected a trajectory of the arm's 8 joints, got 7"),
        (["--base", "torso_lift_link", "--locked", "torso_lift_joint"], "expected JOINT=VALUE"),
        (["--base", "torso_lift_link", "--locked", "torso_lift_joint=0.9"], "outside the joint's limits"),
    ):
        try:
            code = main([*argv, *bad, "--html", str(tmp_path / "w.html")])
        except SystemExit as exc:  # a usage error: argparse's exit
            code = exc.code
        assert code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0]
    assert not (tmp_path / "w.html").exists()


def test_a_bad_tip_in_a_problem_file_names_its_key(tmp_path, pr2):
    path = _problem(tmp_path, 'base = "torso_lift_link"', tip="r_gripper_tool_frme")
    with pytest.raises(ProblemFileError, match="tip frame 'r_gripper_tool_frme' not found") as info:
        pl.problems.load(path)
    assert info.value.key == "robot.tip"
