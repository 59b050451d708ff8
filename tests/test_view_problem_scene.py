"""``planner view --scene PROBLEM.toml``: the scene of a problem file, as the loader reads it.

Held out (held22c): the shipped pick-and-place keeps its scene as ``[scene]`` tables, so the
output of ``planner run panda_pick_place`` could not be viewed with its scene (``--scene``
took MoveIt YAML only: "not valid YAML"). Independent truths: the scene objects the page
holds (decoded from its data) against :meth:`Scene.from_table` of the parsed TOML and
:meth:`Scene.from_moveit` of the MoveIt file a problem names.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import tomllib
from test_view import _decode
from test_view_grasp import pick_place_motion

import planner as pl
from planner.cli import main
from planner.problems import load

ROOT = Path(__file__).parents[1]
DATA = Path(__file__).parent / "data" / "mbm" / "panda"
PICK = ROOT / "problems" / "panda_pick_place.toml"
MOVEIT = DATA / "problems" / "table_pick_panda" / "scene0005.yaml"


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    arm = pl.robots.from_urdf(DATA / "panda.urdf", tip="panda_hand")
    t = np.linspace(0.0, 1.0, 21)
    s = (10 * t**3 - 15 * t**4 + 6 * t**5)[:, None]
    a, b = arm.lower + 0.3 * (arm.upper - arm.lower), arm.lower + 0.6 * (arm.upper - arm.lower)
    path = tmp_path_factory.mktemp("traj") / "t.npz"
    pl.Trajectory(t, a + s * (b - a), arm=arm).save(path)
    return ["view", str(path), "--robot", str(DATA / "panda.urdf"), "--tip", "panda_hand", "--fps", "10"]


def _scene_names(page: Path) -> list[str]:
    header, _ = _decode(page.read_text(encoding="utf-8"))
    return [item["name"] for item in header["items"] if item["joint"] == -1]


def _drawn(names: list[str], scene: pl.collision.Scene) -> bool:
    """Every object of ``scene`` drawn (its shapes share its name), and nothing else in the world."""
    return set(names) == set(scene.names) and len(names) >= len(scene.names)


def test_the_shipped_pick_place_scene_is_drawn_from_its_problem_file(tmp_path, capsys, saved):
    """The scene, its grasped can drawn carried (joint n + 1), not standing (tests/test_view_grasp.py)."""
    arm = pl.robots.from_urdf(DATA / "panda.urdf", tip="panda_hand")
    pick_place_motion(arm, load(PICK)).save(tmp_path / "task.npz")
    argv = [saved[0], str(tmp_path / "task.npz"), *saved[2:]]
    assert main([*argv, "--scene", str(PICK), "--html", str(tmp_path / "v.html")]) == 0
    assert "MB" in capsys.readouterr().out
    with open(PICK, "rb") as f:
        truth = pl.collision.Scene.from_table(tomllib.load(f)["scene"], path=str(PICK))
    assert len(truth.names) == 12 and "Can1" in truth.names
    assert _drawn(_scene_names(tmp_path / "v.html"), truth.without("Can1"))
    header, _ = _decode((tmp_path / "v.html").read_text(encoding="utf-8"))
    assert [item["name"] for item in header["items"] if item["joint"] == arm.n + 1] == ["Can1"]


def test_a_problem_naming_a_moveit_file_draws_that_file(tmp_path, capsys, saved):
    shutil.copy(MOVEIT, tmp_path / "scene.yaml")
    (tmp_path / "p.toml").write_text('[scene]\nmoveit = "scene.yaml"\n')
    other = tmp_path / "elsewhere"
    other.mkdir()
    page = other / "v.html"
    assert main([*saved, "--scene", str(tmp_path / "p.toml"), "--html", str(page)]) == 0
    capsys.readouterr()
    assert _drawn(_scene_names(page), pl.collision.Scene.from_moveit(MOVEIT))


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ('name = "no_scene"\n', "scene"),
        ("scene = 3\n", "scene"),
        ('[scene]\nmoveit = "missing.yaml"\n', "scene.moveit"),
        ("[[scene.box]]\nname = 'b'\nsize = [1, 1]\nposition = [0, 0, 0]\n", "scene.box[0].size"),
        ("[scene\n", None),
    ],
)
def test_a_problem_file_without_a_usable_scene_is_one_line_naming_it(tmp_path, capsys, saved, text, key):
    (tmp_path / "p.toml").write_text(text)
    page = tmp_path / "v.html"
    assert main([*saved, "--scene", str(tmp_path / "p.toml"), "--html", str(page)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path / "p.toml") in err[0], err
    assert key is None or f"key '{key}'" in err[0], err
    assert not page.exists()
