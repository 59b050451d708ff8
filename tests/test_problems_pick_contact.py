"""A grasped object resting on its support: the lift and the set-down legs, the supports found.

An object picked off a table touches it at the grasp (distance 0), so no leg from there could
be certified with the pair object–table checked; the planner leaves that pair unchecked on the
lift leg and on the setting-down leg only, and checks by samples that the object does not go
into the support there. Independent truths: the distance of an upright cylinder above a
horizontal box (the gap between the can's bottom and the box's top); coal's distances of the
can carried by the hand, the can's pose at the grasp taken from the scene file and moved by the
arm's forward kinematics from the grasp configuration on.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner.cli import main
from planner.collision import Scene, SceneObject, Shape, supports
from planner.collision.attached import SUPPORT_GAP, shapes_distance
from planner.problems.files import MissingDataPackage

SHIPPED = Path(__file__).parents[1] / "problems" / "panda_pick_place.toml"
#: The shipped scene's table top, 2 cm below the can, and the same raised onto the can's bottom.
TABLE_TOP = "position = [0.44092, 1.026369, 0.198467]"
RAISED = "position = [0.44092, 1.026369, 0.218467]"


def _translation(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


@settings(derandomize=True, deadline=None, max_examples=60)
@given(
    gap=st.floats(-0.9 * SUPPORT_GAP, 3 * SUPPORT_GAP),
    x=st.floats(-0.3, 0.3),
    y=st.floats(-0.3, 0.3),
    turn=st.floats(-np.pi, np.pi),
)
def test_the_supports_of_a_can_over_a_table_are_by_its_gap(gap, x, y, turn):
    """A can (r 0.03, length 0.12) upright over a 1 × 1 × 0.04 table, its bottom ``gap`` above the top."""
    table = SceneObject("table", Shape.box(1.0, 1.0, 0.04, pose=_translation(0.0, 0.0, -0.02)))
    shelf = SceneObject("shelf", Shape.box(0.2, 0.2, 0.02, pose=_translation(0.0, 0.0, 0.5)))
    c, s = np.cos(turn), np.sin(turn)
    pose = _translation(x, y, gap + 0.06)
    pose[:2, :2] = [[c, -s], [s, c]]  # a turn about its own axis changes nothing
    can = [Shape.cylinder(0.03, 0.12, pose=pose, name="can")]
    assert shapes_distance(can, table.shapes) == pytest.approx(gap, abs=1e-6)  # coal's GJK tolerance
    scene = Scene([table, shelf, SceneObject("can", can)])
    assert supports(can, scene, exclude="can") == (("table",) if gap <= SUPPORT_GAP else ())


def _resting(tmp_path: Path, **fields) -> Path:
    """The shipped pick-and-place with its table top raised onto the can (and ``fields`` replaced)."""
    if not SHIPPED.exists():
        pytest.skip("the shipped problem is not in this checkout")
    text = SHIPPED.read_text()
    assert text.count(TABLE_TOP) == 1
    text = text.replace(TABLE_TOP, RAISED)
    kept, expectation = [], False
    for line in text.splitlines():  # the [expect.*] tables left out: they are the shipped scene's
        expectation = line.startswith("[expect") or (expectation and not line.startswith("["))
        kept.append("" if expectation else line)
    text = "\n".join(kept)
    for key, value in fields.items():
        assert f"\n{key} = " in text
        text = "\n".join(
            f"{key} = {value}" if line.startswith(f"{key} = ") else line for line in text.splitlines()
        )
    path = tmp_path / "resting.toml"
    path.write_text(text + "\n")
    try:
        pl.problems.load(str(path))
    except MissingDataPackage:
        pytest.skip("example-robot-data is not installed (the robots extra)")
    return path


def _can_to_table(
    problem, traj, q_pick: np.ndarray, t: np.ndarray, *, can="Can1", table="table_top"
) -> np.ndarray:
    """Coal's distance [m] of the carried can to the table top at times t, the can moved by FK."""
    import coal

    scene = problem.scene
    (can,) = scene[can].shapes
    (top,) = scene[table].shapes
    grip = np.linalg.inv(problem.arm.fk(q_pick)) @ can.pose  # the can in the hand frame
    out = []
    for q in traj.at(t)[0]:
        M = problem.arm.fk(q) @ grip
        out.append(
            coal.distance(
                coal.Cylinder(*can.dims),
                coal.Transform3s(M[:3, :3], M[:3, 3]),
                coal.Box(*top.dims),
                coal.Transform3s(top.pose[:3, :3], top.pose[:3, 3]),
                coal.DistanceRequest(),
                coal.DistanceResult(),
            )
        )
    return np.array(out)


def test_a_can_resting_on_the_table_is_lifted_off_and_set_down_on_it(tmp_path, capsys):
    path = _resting(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    problem = pl.problems.load(str(path))
    traj = pl.Trajectory.load(out / problem.name / "planned.npz")
    assert traj.info["unchecked_contacts"] == {"lift": ["table_top"], "set_down": ["table_top"]}
    legs, task = traj.result.legs, problem.task
    assert traj.result.certificate["ok"] and len(legs) == len(task.via) + 1
    times = [v.t for v in task.via]
    pick, place = times.index(task.grasp.t_pick), times.index(task.grasp.t_place)
    q_pick = traj.at(np.array([legs[pick]["end_time"]]))[0][0]
    np.testing.assert_allclose(problem.arm.fk(q_pick), task.via[pick].value, atol=1e-9)
    for i in range(pick + 1, place + 1):  # the lift, the carry, the set-down
        t = np.linspace(legs[i]["start_time"], legs[i]["end_time"], 1500)
        d = _can_to_table(problem, traj, q_pick, t)
        if i in (pick + 1, place):  # leaves and reaches the contact, never into the table
            assert abs(d[0 if i == pick + 1 else -1]) <= 1e-9 and d.min() >= -1e-6, (i, d.min())
        else:  # the carry: certified clear of it
            assert d.min() > 0.0, (i, d.min())


@pytest.mark.parametrize(
    ("field", "point", "remedy"), [("retreat", "grasp", "retreat"), ("approach", "release", "approach")]
)
def test_without_the_leg_off_the_contact_the_error_names_the_field(tmp_path, capsys, field, point, remedy):
    """Retreat = 0 (approach = 0): the grasp (release) has no leg along the approach axis."""
    path = _resting(tmp_path, **{field: "0.0"})
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code in (1, 2) and len(err) == 1, err
    assert f"Can1 rests on table_top at the {point}: give pick_place.{remedy} > 0" in err[0]
    assert not (tmp_path / "out" / pl.problems.load(str(path)).name / "planned.npz").exists()


def test_a_lift_leg_that_goes_into_the_support_is_refused(tmp_path):
    """The lift leg replaced by one that lowers the hand 5 mm: the sampled check names it."""
    from planner.errors import NotConverged
    from planner.ik import solve_numeric
    from planner.problems.tasks import _check_contacts

    problem = pl.problems.load(str(_resting(tmp_path)))
    task, arm = problem.task, problem.arm
    times = [v.t for v in task.via]
    pick = times.index(task.grasp.t_pick)
    q_pick = solve_numeric(arm, task.via[pick].value, problem.q0)
    J = arm.jacobian(q_pick)[:3]
    down = q_pick - np.linalg.pinv(J) @ np.array([0.0, 0.0, 0.005])  # the hand (and can) 5 mm lower
    t = np.linspace(0.0, 1.0, 101)
    q = q_pick + np.outer(np.sin(np.pi * t), down - q_pick)  # down and back up
    legs = [{"start_time": 0.0, "end_time": 1.0}] * (len(task.via) + 1)
    fake = pl.Trajectory(t, q, info={"legs": legs})
    depth = -_can_to_table(problem, fake, q_pick, np.array([0.5]))[0]  # the truth, deepest at t = 0.5 s
    assert depth > 0.004
    with pytest.raises(
        NotConverged, match=r"the lift leg takes Can1 (\S+) m into table_top at t = 0\.5 s"
    ) as why:
        _check_contacts(problem, task, fake, {"lift": ["table_top"]})
    reported = float(re.search(r"takes Can1 (\S+) m", str(why.value)).group(1))
    assert reported == pytest.approx(depth, rel=2e-3)  # printed to 3 digits
    _check_contacts(problem, task, fake, {"set_down": []})  # nothing unchecked: nothing to say


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (("not shapes", Scene([])), "shapes must be a list"),
        (([Shape.box(1.0, 1.0, 1.0)], "scene"), "a planner.collision.Scene"),
        (([Shape.box(1.0, 1.0, 1.0)], Scene([]), np.nan), "gap"),
        (([Shape.box(1.0, 1.0, 1.0)], Scene([]), "1"), "gap"),
        (([Shape.box(1.0, 1.0, 1.0)], Scene([]), -1e-3), "gap"),
    ],
)
def test_supports_refuses_bad_arguments(args, phrase):
    from planner.errors import InvalidInput

    shapes, scene, *gap = args
    with pytest.raises(InvalidInput, match=phrase):
        supports(shapes, scene, **({"gap": gap[0]} if gap else {}))


XARM_PICK = """\
name = "xarm_pick"
[robot]
kind = "urdf"
package = "example-robot-data"
file = "xarm_description/urdf/xarm7.urdf"
srdf = "xarm_description/srdf/xarm7.srdf"
tip = "link_eef"
[start]
q = [0.0, 0.3, 0.0, 1.0, 0.0, 0.7, 0.0]
[pick_place]
durations = [3.0, 3.0, 2.0]
approach = 0.10
retreat = 0.10
object = "can"
[pick_place.pick]
position = [0.40, -0.25, 0.20]
rpy_deg = [180.0, 0.0, 0.0]
[pick_place.place]
position = [0.40, 0.25, 0.20]
rpy_deg = [180.0, 0.0, 0.0]
[scene]
[[scene.box]]
name = "table"
size = [0.6, 1.2, 0.04]
position = [0.55, 0.0, 0.02]
[[scene.cylinder]]
name = "can"
radius = 0.03
length = 0.12
position = [0.40, -0.25, 0.10]
[[scene.box]]
name = "wall"
size = [0.15, 0.02, 0.15]
position = [0.55, 0.0, 0.115]
"""


@pytest.mark.slow
def test_an_xarm_lifts_a_can_off_a_table_and_sets_it_down(tmp_path, capsys):
    """example-robot-data's xArm 7 (no closed form: numeric IK), the can standing on the table."""
    path = tmp_path / "xarm_pick.toml"
    path.write_text(XARM_PICK)
    try:
        problem = pl.problems.load(str(path))
    except MissingDataPackage:
        pytest.skip("example-robot-data is not installed (the robots extra)")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    traj = pl.Trajectory.load(out / problem.name / "planned.npz")
    assert traj.info["unchecked_contacts"] == {"lift": ["table"], "set_down": ["table"]}
    legs, task = traj.result.legs, problem.task
    times = [v.t for v in task.via]
    pick, place = times.index(task.grasp.t_pick), times.index(task.grasp.t_place)
    q_pick = traj.at(np.array([legs[pick]["end_time"]]))[0][0]
    for i in range(pick + 1, place + 1):
        t = np.linspace(legs[i]["start_time"], legs[i]["end_time"], 1500)
        d = _can_to_table(problem, traj, q_pick, t, can="can", table="table")
        assert d.min() >= -1e-6 if i in (pick + 1, place) else d.min() > 0.0, (i, d.min())
