"""Reach problems with a [scene]: the comparison runner among obstacles (panda_shelf), the loader's checks.

Truths, each independent of the runner's own bookkeeping:

* coal's exact clearance (``CollisionModel.clearance``) at the samples and at points inside the
  straight segments between them, computed here, for "contact", "min clearance" and the
  proven clearance bound (a proven lower bound is below every sampled clearance);
* Pinocchio's forward kinematics of the final sample for "converged";
* the loader's refusals, each checked for the key it names.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from conftest import load_shipped

import planner as pl
from planner.errors import ProblemFileError
from planner.report import json_text, markdown

SHELF = "panda_shelf"


@cache
def _result():
    """The shelf problem without the optimal baseline and the gaps (test_trajopt_gap_collision has them)."""
    return pl.problems.run(load_shipped(SHELF), baseline=False, gaps=False)


def _model(res):
    from planner.collision.model import CollisionModel

    return CollisionModel(res.problem.arm, res.problem.scene)


def _inner(Q: np.ndarray, points: int) -> np.ndarray:
    """``points`` − 1 evenly spaced points inside each straight segment of Q (N, n)."""
    s = np.arange(1, points)[:, None, None] / points
    return (Q[:-1][None] + s * np.diff(Q, axis=0)[None]).reshape(-1, Q.shape[1])


def test_the_shelf_problem_meets_its_expectations_and_lists_what_it_cannot_run():
    res = _result()
    assert res.failures == []
    assert set(res.rows) == {"cartesian", "hybrid-jla", "cartesian-blind"}
    assert "closed-form" in res.skipped["cartesian-closed-form"]
    assert "optimal" not in res.rows and "optimal" not in res.skipped  # baseline=False


def test_rows_with_collision_rows_have_them_and_the_blind_row_does_not():
    res = _result()
    assert res.rows["cartesian"].traj.info["collision"]["active_steps"] > 0
    assert res.rows["hybrid-jla"].traj.info["collision"]["active_steps"] > 0
    assert res.rows["cartesian-blind"].traj.info.get("collision") is None


def test_contact_and_min_clearance_agree_with_coal_along_the_segments():
    res = _result()
    cm = _model(res)
    for row in res.rows.values():
        Q = row.traj.q
        at_samples = np.array([cm.clearance(q) for q in Q])
        inside = np.array([cm.clearance(q) for q in _inner(Q, 3)])
        m = row.metrics
        assert m["min_clearance"] == pytest.approx(at_samples.min(), abs=1e-9)
        touching = bool(np.any(at_samples <= cm.margin) or np.any(inside <= cm.margin))
        if touching:
            assert m["contact"], row.name
        if not m["contact"]:
            assert at_samples.min() > 0.0 and inside.min() > 0.0, row.name
        final = np.linalg.norm(res.problem.arm.position(Q[-1]) - res.problem.final_position)
        assert m["success"] == (final <= 1e-3 and not m["contact"])
    assert res.rows["cartesian-blind"].metrics["contact"]
    assert res.rows["cartesian-blind"].metrics["min_clearance"] < 0.0  # it goes through a board
    assert res.rows["cartesian"].metrics["success"]


def test_the_proven_clearance_is_below_the_sampled_clearance():
    res = _result()
    cm = _model(res)
    for name in ("cartesian", "hybrid-jla"):
        row = res.rows[name]
        bound = row.metrics["proven_clearance"]
        sampled = min(cm.clearance(q) for q in np.vstack([row.traj.q, _inner(row.traj.q, 4)]))
        assert 0.0 < bound <= sampled, name


def test_the_report_shows_the_obstacle_table_and_the_rows_not_run():
    res = _result()
    text = markdown([res], legend=False)
    assert "| controller | success | contact | min clearance [mm]" in text
    assert "- not run: cartesian-closed-form: the closed-form projection" in text
    assert "| cartesian-blind | NO | CONTACT |" in text
    report = json.loads(json_text([res]))["problems"][SHELF]
    assert set(report["not_run"]) == {"cartesian-closed-form"}
    assert report["rows"]["cartesian"]["success"] is True


# -- the loader ------------------------------------------------------------------------------------
_BLOCK = '[[scene.box]]\nname = "block"\nsize = [0.1, 0.1, 0.1]\nposition = [0.5, 0.5, 0.5]\n'


def _arm4(tmp_path, *, vite: str = "", controller: str = "", scene: bool = True):
    """Load a problem of the 4-DOF URDF arm (no collision geometry: the checks come first)."""
    arm4 = Path(pl.problems.shipped_dir()) / "arm4.urdf"
    text = (
        'name = "arm4_scene"\n[robot]\nkind = "urdf"\n'
        f"file = {json.dumps(str(arm4))}\n"
        'tip = "tool"\n[start]\nq = [0.0, 0.3, 0.8, 0.5]\n[target]\nposition = [0.30, 0.15, 0.35]\n'
        f'[vite]\nprojection = "qp"\n{vite}'
        '[[controller]]\nname = "cartesian"\n'
        f'[[controller]]\nname = "other"\nmode = "joint"\n{controller}' + (_BLOCK if scene else "")
    )
    path = tmp_path / "p.toml"
    path.write_text(text, encoding="utf-8")
    return pl.problems.load(path)


def test_collision_rows_need_a_scene(tmp_path):
    with pytest.raises(ProblemFileError, match=r"controller\[1\]\.collision.*need a \[scene\]"):
        _arm4(tmp_path, controller="collision = true\n", scene=False)
    with pytest.raises(ProblemFileError, match=r"controller\[0\]\.d_safe.*need a \[scene\]"):
        _arm4(tmp_path, vite="d_safe = 0.02\n", scene=False)


def test_collision_rows_need_the_qp_projection(tmp_path):
    with pytest.raises(ProblemFileError, match=r"controller\[1\]\.collision.*projection = 'qp'"):
        _arm4(tmp_path, controller='projection = "closed-form"\ncollision = true\n')


@pytest.mark.parametrize(
    ("option", "match"),
    [
        ("d_safe = 0.1", r"controller\[1\].*d_safe = 0\.1 m must be below d_influence"),
        ("xi = -1.0", r"controller\[1\]\.xi.*> 0"),
        ("rows_per_pair = 0", r"controller\[1\]\.rows_per_pair"),
        ("d_influence = 0.0", r"controller\[1\]\.d_influence"),
    ],
)
def test_bad_damper_options_name_the_key(tmp_path, option, match):
    with pytest.raises(ProblemFileError, match=match):
        _arm4(tmp_path, controller=option + "\n")


def test_a_scene_needs_an_arm_with_geometry(tmp_path):
    with pytest.raises(ProblemFileError, match="no collision geometry"):
        _arm4(tmp_path)


def test_the_shelf_robot_reads_its_srdf_from_the_data_package():
    problem = load_shipped(SHELF)
    assert problem.robot["srdf"] == "panda_description/srdf/panda.srdf"
    assert problem.arm.geometry is not None and problem.scene is not None
    assert len(problem.scene.objects) == 7


def test_the_damper_options_of_the_file_reach_the_controller(tmp_path):
    """[vite] options are shared, a controller's override them; the rollout's record says which it used."""
    text = Path(load_shipped("hoap2_switch_obstacle").path).read_text(encoding="utf-8")
    text = text.replace("go_time = 0.5\n", "go_time = 0.5\nxi = 0.2\nd_safe = 0.004\n", 1)
    text = text.replace('name = "joint"\n', 'name = "joint"\nd_influence = 0.05\nrows_per_pair = 1\n', 1)
    path = tmp_path / "hoap2.toml"
    path.write_text(text, encoding="utf-8")
    res = pl.problems.run(pl.problems.load(path), controllers=["cartesian", "joint"], baseline=False)
    shared, own = res.rows["cartesian"].traj.info["collision"], res.rows["joint"].traj.info["collision"]
    assert (shared["xi"], shared["d_safe"], shared["d_influence"], shared["rows_per_pair"]) == (
        0.2,
        0.004,
        0.08,
        3,
    )
    assert (own["xi"], own["d_safe"], own["d_influence"], own["rows_per_pair"]) == (0.2, 0.004, 0.05, 1)
    assert res.rows["joint"].traj.info["collision"]["max_rows"] <= own["exact_pairs"]
