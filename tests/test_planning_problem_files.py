"""Plan problem files on an arm of a data package: the UR5 of example-robot-data, held out.

A plan problem took no ``robot.package`` (a reaching or task problem does): the UR5's URDF had
to be copied beside the file; and ``limits.j_max = 5000.0``, one number for every joint as
problems/README.md says, was refused ("expected a list of 6 numbers"). The independent truths:
Pinocchio's FK of the URDF for the goal pose, and finite differences of the planned motion.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot_urdf

import planner as pl
from planner.planning.problem import load_plan
from planner.problems.files import ProblemFileError

PROBLEM = """
name = "ur5_over_a_wall"

[robot]
kind = "urdf"
package = "example-robot-data"
file = "ur_description/urdf/ur5_gripper.urdf"
srdf = "ur_description/srdf/ur5_gripper.srdf"
tip = "tool0"

[start]
q = [0.0, -1.57, 1.2, -1.2, -1.57, 0.0]

[goal]
position = [0.0288, 0.6189, 0.2502]
rpy_deg = [179.9544, -0.0002, -12.8113]

[limits]
a_max = 10.0
j_max = 5000.0

[scene]
[[scene.box]]
name = "wall"
size = [0.05, 0.6, 0.6]
position = [0.35, 0.45, 0.3]
"""


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    urdf = robot_urdf("ur_description/urdf/ur5_gripper.urdf")  # skips without the data package
    path = tmp_path_factory.mktemp("plan") / "ur5.toml"
    path.write_text(PROBLEM)
    return load_plan(path), urdf


def test_a_plan_problem_takes_a_data_package_and_one_jerk_limit(problem):
    loaded, urdf = problem
    assert loaded.arm.n == 6 and loaded.arm.geometry is not None
    np.testing.assert_array_equal(loaded.options["j_max"], np.full(6, 5000.0))
    np.testing.assert_array_equal(loaded.options["a_max"], np.full(6, 10.0))
    traj = pl.plan(loaded.arm, loaded.scene, loaded.start, loaded.goal, **loaded.options)
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    pin.framesForwardKinematics(model, data, traj.q[-1])
    np.testing.assert_allclose(data.oMf[model.getFrameId("tool0")].homogeneous, loaded.goal, atol=1e-9)
    t = np.linspace(0.0, traj.duration, 20_001)
    dt = t[1] - t[0]
    q = traj.at(t)[0]
    jerk = np.diff(q, n=3, axis=0) / dt**3  # finite differences of the motion itself
    assert np.abs(jerk).max() <= 5000.0 * 1.01
    assert np.abs(np.diff(q, n=2, axis=0) / dt**2).max() <= 10.0 * 1.001
    assert traj.result.min_clearance > 0.0


def test_a_data_package_file_that_is_not_there_is_named(tmp_path):
    robot_urdf("ur_description/urdf/ur5_gripper.urdf")
    path = tmp_path / "bad.toml"
    path.write_text(PROBLEM.replace("ur5_gripper.urdf", "ur7.urdf"))
    with pytest.raises(
        ProblemFileError, match=r"robot\.file.*URDF not found.*in the data package example-robot-data"
    ):
        load_plan(path)
    path.write_text(PROBLEM.replace("j_max = 5000.0", 'j_max = "fast"'))
    with pytest.raises(ProblemFileError, match=r"limits\.j_max.*6 numbers or one number"):
        load_plan(path)


def test_a_via_pose_without_a_free_solution_is_named_as_the_via_point(problem):
    """All IK solutions of a stop's hand pose collide with the wall: the message said "the goal pose"."""
    loaded, _ = problem
    arm, start = loaded.arm, loaded.start
    inside = start + np.array([0.4, 0.1, 0.0, 0.0, 0.0, 0.0])  # wrist_1 2 cm into the wall
    with pytest.raises(pl.Unreachable, match=r"solutions of the via\[0\] pose"):
        pl.plan(arm, loaded.scene, start, loaded.goal, via=[pl.trajopt.Via.hand(arm.fk(inside), stop=True)])
