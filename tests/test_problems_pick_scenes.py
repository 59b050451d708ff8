"""Pick-and-place on held-out scenes and arms: the planned row end to end, and its failures named.

Held out (held22c): MotionBenchMaker scenes other than the shipped ``table_pick`` 1 (the
``tests/data/mbm`` copies), written as problem files naming the MoveIt file (``scene.moveit``),
the pick pose the hand pose of the scene's request goal, the place pose that turned about the
base's z axis. Independent truths: the via poses by the arm's forward kinematics at the
planned row's leg ends; the problem's points re-derived here from the file's poses.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import robot_urdf
from test_problems_pick import ARMAR, Q_PICK, Q_PLACE, pick_place_file

import planner as pl
from planner.cli import main

ROOT = Path(__file__).parents[1]
MBM = Path(__file__).parent / "data" / "mbm" / "panda" / "problems"
SHIPPED = ROOT / "problems" / "panda_pick_place.toml"


def _rows(T: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{x:.17g}" for x in row) + "]" for row in T) + "]"


@pytest.fixture(scope="module")
def armar(tmp_path_factory):
    """A reach on ``test_problems_pick``'s ARMAR arm (for its ``arm``)."""
    path = tmp_path_factory.mktemp("armar") / "reach.toml"
    path.write_text(ARMAR + "[target]\nposition = [0.35, 0.2, -0.3]\n")
    return pl.problems.load(str(path))


def _one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize(
    ("point", "key", "what"),
    [(0, "pick_place.pick", "the pre-grasp"), (3, "pick_place.place", "the pre-place")],
)
def test_a_point_whose_every_ik_solution_collides_is_named(tmp_path, capsys, point, key, what):
    """A sphere at a via point's hand-frame origin: every IK solution puts the hand into it.

    The obstacle-free ``optimal`` row solves; the planned row's goal IK finds no free
    solution of that pose. Before: "every one of the N inverse-kinematics solutions of the
    goal pose ... is in collision", naming neither the file nor the point.
    """
    robot_urdf("panda_description/urdf/panda.urdf")  # skip without the robots extra
    problem = pl.problems.load(str(SHIPPED))
    centre = problem.task.via[point].value[:3, 3]
    text = SHIPPED.read_text(encoding="utf-8") + textwrap.dedent(
        f"""
        [[scene.sphere]]
        name = "blocker"
        radius = 0.02
        position = [{", ".join(f"{x:.17g}" for x in centre)}]
        """
    )
    path = tmp_path / "blocked.toml"
    path.write_text(text)
    out = tmp_path / "out"
    err = _one_line_error(capsys, ["run", str(path), "--out", str(out)])
    assert err.startswith(
        f"planner: error: {path}: key '{key}': the planned row ([scene]): {what} (via point {point}):"
    ), err
    assert "in collision" in err
    assert not (out / "blocked").exists()


@pytest.mark.parametrize(("approach", "retreat"), [(0.08, 0.05), (0.0, 0.05), (0.08, 0.0), (0.0, 0.0)])
def test_the_points_are_named_by_their_poses(tmp_path, armar, approach, retreat):
    """Each name's pose from the file's pick and place poses and the offsets (axis -y)."""
    from planner.problems.tasks import _point_names

    text = Path(pick_place_file(tmp_path, armar.arm)).read_text()
    text = text.replace("approach = 0.08", f"approach = {approach}").replace(
        "retreat = 0.05", f"retreat = {retreat}"
    )
    (tmp_path / "p.toml").write_text(text)
    task = pl.problems.load(str(tmp_path / "p.toml")).task
    P, L = armar.arm.fk(Q_PICK), armar.arm.fk(Q_PLACE)
    back = np.array([0.0, 1.0, 0.0])  # −(−y): the hand moved back along its approach axis

    def moved(T, d):
        return T[:3, 3] + d * (T[:3, :3] @ back)

    truth = {
        "the pre-grasp": (moved(P, approach), "pick_place.pick"),
        "the grasp": (P[:3, 3], "pick_place.pick"),
        "the lift": (moved(P, retreat), "pick_place.pick"),
        "the pre-place": (moved(L, approach), "pick_place.place"),
        "the release": (L[:3, 3], "pick_place.place"),
        "the final retreat": (moved(L, retreat), "pick_place.place"),
    }
    names = _point_names(task)
    assert len(names) == len(task.via) + 1 == 3 + 2 * (approach > 0) + (retreat > 0)
    for (what, key), T in zip(names, [*(v.value for v in task.via), task.target], strict=True):
        label = what.split(" (via point")[0]
        np.testing.assert_allclose(T[:3, 3], truth[label][0], atol=1e-12)
        assert key == truth[label][1]
