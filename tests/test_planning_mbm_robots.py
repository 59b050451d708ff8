"""``planner mbm`` on an arm without a spherized URDF: example-robot-data's Panda (automatic proxy).

The same command as for MotionBenchMaker's Panda, given example-robot-data's URDF (STL collision
meshes) and SRDF and no ``--spheres``: the proxy is fitted to its meshes. Its fingers are
prismatic joints (left at 0, closed: the requests' finger values are ignored). Its meshes are not
MotionBenchMaker's, so the MBM goals often touch the MBM scenes; each problem here keeps an MBM
request's start and goal and gets a generated scene instead: a 10 cm cube where the hand passes
halfway along the straight line in joint space (so the straight line is blocked), kept only when
the verifier finds the start and the goal free. Each answer is checked by the independent
verifier on this URDF's own meshes.
"""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import verify_mbm as verify
from conftest import robot_urdf

import planner as pl
from planner import cli

PROBLEMS = Path(__file__).parent / "data" / "mbm" / "panda" / "problems"
#: Problems on which the planner is run (scenario, number).
CHOSEN = [
    ("box_panda", "0001"),
    ("table_pick_panda", "0002"),
    ("cage_panda", "0003"),
    ("bookshelf_tall_panda", "0004"),
]

CUBE = """\
name: generated
world:
  collision_objects:
    - id: cube
      primitives:
        - type: box
          dimensions: [0.1, 0.1, 0.1]
      primitive_poses:
        - position: [{x}, {y}, {z}]
          orientation: [0, 0, 0, 1]
"""


def _scene_blocking(arm, urdf, srdf, share, request, path):
    """Write the cube scene of ``request`` to ``path``; return whether its start and goal are free."""
    start, goal = verify.read_request(str(request))
    q0 = np.array([start[j] for j in arm.joint_names])
    qg = np.array([goal[j] for j in arm.joint_names])
    x, y, z = arm.position(0.5 * (q0 + qg))
    path.write_text(CUBE.format(x=x, y=y, z=z))
    exact = verify.ExactModel(urdf, srdf, str(path), package_dirs=[share])
    columns = exact.coordinates(list(arm.joint_names))
    return not any(exact.collides(exact.full(q[None], columns)[0]) for q in (q0, qg))


def test_mbm_command_on_a_panda_without_spheres(tmp_path, capsys):
    pytest.importorskip("planner.planning.pipeline")
    urdf = robot_urdf("panda_description/urdf/panda.urdf")
    srdf = robot_urdf("panda_description/srdf/panda.srdf")
    share = str(Path(urdf).parents[4])  # package://example-robot-data/... resolves here
    arm = pl.robots.from_urdf(urdf, tip="panda_hand")
    src = tmp_path / "in"
    chosen = []
    for scenario, number in CHOSEN:
        (src / scenario).mkdir(parents=True, exist_ok=True)
        shutil.copy(PROBLEMS / scenario / f"request{number}.yaml", src / scenario)
        scene = src / scenario / f"scene{number}.yaml"
        if _scene_blocking(arm, urdf, srdf, share, PROBLEMS / scenario / f"request{number}.yaml", scene):
            chosen.append((scenario, number))
    assert len(chosen) >= 3
    out = tmp_path / "out"
    code = cli.main(
        [
            "mbm",
            str(src),
            "--robot",
            urdf,
            "--srdf",
            srdf,
            "--tip",
            "panda_hand",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    text = capsys.readouterr().out
    assert code == 0 and "| all |" in text
    solved = 0
    for scenario, number in chosen:
        path = out / scenario / f"{number}.json"
        doc = json.loads(path.read_text())
        assert doc["joint_names"] == [f"panda_joint{k}" for k in range(1, 8)]
        if doc["planner"]["status"] != "solved":
            continue
        solved += 1
        exact = verify.ExactModel(
            urdf, srdf, str(src / scenario / f"scene{number}.yaml"), package_dirs=[share]
        )
        verdict = verify.verify_file(path, src, exact)
        assert verdict.ok, verdict.failure
        assert verdict.limit_violations == 0
        assert verdict.min_distance >= doc["planner"]["min_clearance_m"] - 1e-9
    assert solved >= len(chosen) - 1, json.loads((out / "summary.json").read_text())["failures"]
    assert os.path.isfile(out / "summary.md")
