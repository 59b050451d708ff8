"""The MotionBenchMaker runner (planner.planning.mbm, ``planner mbm``) and the independent verifier.

The runner is driven by a stand-in planner (``tests/mbm_standin.py``: a straight line, refused
where it meets an obstacle) so that these tests do not depend on ``planner.plan``; the
verifier (``tests/verify_mbm.py``: Pinocchio + coal from the URDF, PyYAML for the files)
checks what the runner wrote. Problems come from ``tests/data/mbm/panda/problems``, some with
their scene replaced by one the straight line clears.
"""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import verify_mbm as verify
import yaml
from mbm_standin import straight_plan

import planner as pl
from planner.errors import InvalidInput, ProblemFileError
from planner.planning import mbm, summary

DATA = Path(__file__).parent / "data" / "mbm" / "panda"
URDF, SRDF, SPHERES = DATA / "panda.urdf", DATA / "panda.srdf", DATA / "panda_spherized.urdf"
PROBLEMS = DATA / "problems"

#: A scene the straight lines of box_panda's first requests clear: one small box far away.
FAR_SCENE = """\
name: far
robot_model_name: panda
world:
  collision_objects:
    - id: far_box
      primitives:
        - type: box
          dimensions: [0.1, 0.1, 0.1]
      primitive_poses:
        - position: [2.0, 2.0, 0.0]
          orientation: [0, 0, 0, 1]
"""


@pytest.fixture(scope="module")
def arm():
    return pl.robots.from_urdf(URDF, tip="panda_link7", srdf=SRDF, spheres=SPHERES)


def _copy(dst: Path, scenario: str, number: str, *, scene: str | None = "copy") -> None:
    """Copy request NNNN of ``scenario`` into dst: its scene copied, replaced by ``scene``, or left out."""
    folder = dst / scenario
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(PROBLEMS / scenario / f"request{number}.yaml", folder)
    if scene == "copy":
        shutil.copy(PROBLEMS / scenario / f"scene{number}.yaml", folder)
    elif scene is not None:
        (folder / f"scene{number}.yaml").write_text(scene)


def _request(arm, scenario: str, number: str):
    path = PROBLEMS / scenario / f"request{number}.yaml"
    return mbm.read_request(path, arm.joint_names, arm.lower, arm.upper)


def _edit_request(path: Path, edit) -> None:
    data = yaml.safe_load(path.read_text())
    edit(data)
    path.write_text(yaml.safe_dump(data))


def _goal(data: dict, joint: str) -> dict:
    return next(c for c in data["goal_constraints"][0]["joint_constraints"] if c["joint_name"] == joint)


def _run(folder, out, **options):
    return mbm.run(folder, robot=URDF, srdf=SRDF, spheres=SPHERES, out=out, plan=straight_plan, **options)


# -- reading ---------------------------------------------------------------------------------


def test_request_reads_start_and_goal_ignoring_the_fingers(arm):
    start, goal = mbm.read_request(
        PROBLEMS / "box_panda" / "request0001.yaml", arm.joint_names, arm.lower, arm.upper
    )
    raw_start, raw_goal = verify.read_request(str(PROBLEMS / "box_panda" / "request0001.yaml"))
    assert "panda_finger_joint1" in raw_start  # named by the request, absent from the arm
    np.testing.assert_array_equal(start, [raw_start[j] for j in arm.joint_names])
    np.testing.assert_array_equal(goal, [raw_goal[j] for j in arm.joint_names])


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda t: t.replace("joint_name: panda_joint3", "joint_name: panda_joint3x"),
            "lacks the arm's joint panda_joint3",
        ),
        (lambda t: t.replace("position: 1.7628", "position: 2.5"), "above its upper limit"),
        (lambda t: t.replace("position: 1.7628", "position: .nan"), "finite number"),
        (lambda t: t.replace("goal_constraints:", "goal_constraints: []\nother:"), "expected one goal"),
        (lambda t: t.replace("panda_joint7, panda_finger", "panda_joint1, panda_finger"), "named twice"),
        (lambda t: t + "\n  - [unclosed", "request"),
    ],
)
def test_bad_request_is_one_line(tmp_path, arm, edit, message):
    text = (PROBLEMS / "box_panda" / "request0001.yaml").read_text()
    path = tmp_path / "request0001.yaml"
    path.write_text(edit(text))
    with pytest.raises(ProblemFileError, match=message) as info:
        mbm.read_request(path, arm.joint_names, arm.lower, arm.upper)
    assert "\n" not in str(info.value)


def test_find_problems_layout(tmp_path, arm):
    _copy(tmp_path, "box_panda", "0001")
    _copy(tmp_path, "box_panda", "0002", scene=None)
    _copy(tmp_path, "cage_panda", "0003")
    found = mbm.find_problems(tmp_path, arm)
    assert [p.label for p in found] == ["box_panda/0001", "box_panda/0002", "cage_panda/0003"]
    assert found[1].scene is None and found[0].scene.endswith("scene0001.yaml")
    # one scenario folder given directly is a folder of one scenario
    assert [p.label for p in mbm.find_problems(tmp_path / "cage_panda", arm)] == ["cage_panda/0003"]
    with pytest.raises(InvalidInput, match="no requestNNNN.yaml"):
        mbm.find_problems(_empty(tmp_path), arm)
    bad = tmp_path / "bad" / "with space"
    bad.mkdir(parents=True)
    shutil.copy(PROBLEMS / "box_panda" / "request0001.yaml", bad)
    with pytest.raises(InvalidInput, match="cannot be a file name"):
        mbm.find_problems(tmp_path / "bad", arm)


def _empty(tmp_path: Path) -> Path:
    folder = tmp_path / "empty"
    folder.mkdir()
    return folder


def test_default_tip():
    from conftest import robot_urdf

    assert mbm.default_tip(URDF) == "panda_link7"
    # example-robot-data's Panda: its fingers are prismatic joints after joint 7
    assert mbm.default_tip(robot_urdf("panda_description/urdf/panda.urdf")) == "panda_link7"
    assert mbm.default_tip(robot_urdf("ur_description/urdf/ur5_robot.urdf")) == "wrist_3_link"


# -- the written trajectory -----------------------------------------------------------------


def test_joint_trajectory_reproduces_the_motion_under_quintic_interpolation(arm):
    """The controller's quintic Hermite through the points is the planner's cubic (independent code)."""
    start, goal = mbm.read_request(
        PROBLEMS / "cage_panda" / "request0002.yaml", arm.joint_names, arm.lower, arm.upper
    )
    traj = straight_plan(arm, None, start, goal)
    message = mbm.joint_trajectory(traj, arm.joint_names)
    names, t, Q, V, A = verify.points_of(message)
    assert names == list(arm.joint_names)
    assert t[0] == 0 and np.all(np.diff(t) > 0) and np.max(np.diff(t)) <= 0.01
    knots = traj.polynomial.breaks
    assert all(np.min(np.abs(t - b)) <= 5e-10 for b in knots)  # every knot is a point
    ts, qs, vs, accs = verify.resample(t, Q, V, A, dt=1e-4)
    q, qd, qdd = traj.at(np.clip(ts, 0, traj.duration))
    np.testing.assert_allclose(qs, q, atol=1e-9)
    np.testing.assert_allclose(vs, qd, atol=1e-7)
    np.testing.assert_allclose(accs, qdd, atol=1e-5)
    # nanosecond stamps
    for p in message["points"]:
        assert 0 <= p["time_from_start"]["nanosec"] < 10**9 and isinstance(p["time_from_start"]["sec"], int)


def test_trajectory_metrics_closed_form(arm):
    """Four pieces of jerk ±J = ±1/(2τ³): ∫ ‖q⃛‖² dt = ‖Δ‖²/τ⁵, path length ‖Δ‖."""
    start, _ = mbm.read_request(
        PROBLEMS / "box_panda" / "request0001.yaml", arm.joint_names, arm.lower, arm.upper
    )
    goal = start + np.array([0.3, -0.2, 0.1, -0.5, 0.4, 0.6, -0.1])
    traj = straight_plan(arm, None, start, goal)
    m = mbm.trajectory_metrics(traj)
    tau = traj.duration / 4
    delta = np.linalg.norm(goal - start)
    assert m["motion_time_s"] == pytest.approx(traj.duration)
    assert m["squared_jerk"] == pytest.approx(delta**2 / tau**5, rel=1e-10)
    assert m["path_length_rad"] == pytest.approx(delta, rel=1e-9)
    names, t, Q, V, A = verify.points_of(mbm.joint_trajectory(traj, arm.joint_names))
    assert verify.squared_jerk(t, Q, V, A) == pytest.approx(delta**2 / tau**5, rel=1e-6)


def test_summary_statistics():
    """Medians, p95 (linear interpolation) and max over an explicit set of records."""
    times = [0.1, 0.4, 0.2, 3.0, 0.3]
    records = [
        {
            "scenario": "a",
            "name": f"{k:04d}",
            "status": "solved",
            "planning_time_s": x,
            "motion_time_s": 1.0 + k,
            "squared_jerk": 10.0 * k,
            "path_length_rad": 1.0,
            "min_clearance_m": 0.01 * (k + 1),
        }
        for k, x in enumerate(times)
    ]
    records.append(
        {"scenario": "b", "name": "0001", "status": "invalid", "reason": "no scene", "planning_time_s": None}
    )
    s = summary.summarize(records)
    a, b, total = s["rows"]
    assert (a["scenario"], a["solved"], a["problems"], a["success"]) == ("a", 5, 5, 1.0)
    srt = sorted(times)
    assert a["planning_time_median_s"] == pytest.approx(0.3)
    assert a["planning_time_p95_s"] == pytest.approx(srt[3] + 0.8 * (srt[4] - srt[3]))  # rank 0.95·4 = 3.8
    assert a["planning_time_max_s"] == 3.0
    assert a["motion_time_median_s"] == 3.0 and a["min_clearance_min_m"] == pytest.approx(0.01)
    assert b["solved"] == 0 and b["planning_time_median_s"] is None
    assert total["problems"] == 6 and total["success"] == pytest.approx(5 / 6)
    assert s["failures"] == ["b/0001: invalid: no scene"]
    text = summary.markdown(s)
    assert "| a | 5/5 | 100.0 % |" in text and "- b/0001: invalid: no scene" in text
    rows = summary.csv_text(s["rows"]).splitlines()
    assert rows[0].split(",") == list(summary.COLUMNS) and len(rows) == 4


# -- the runner, checked by the verifier ----------------------------------------------------


def test_run_bad_problems_are_one_line_each_and_the_others_run(tmp_path, arm):
    """A missing scene, a request lacking a joint, a goal outside the limits, a start in collision."""
    src = tmp_path / "in"
    for number in ("0001", "0002"):
        _copy(src, "box_panda", number, scene=FAR_SCENE)
    _copy(src, "box_panda", "0003", scene=None)  # missing scene
    _copy(src, "box_panda", "0004", scene=FAR_SCENE)
    _edit_request(
        src / "box_panda" / "request0004.yaml", lambda d: _goal(d, "panda_joint5").update(joint_name="x")
    )
    _copy(src, "box_panda", "0005", scene=FAR_SCENE)
    _edit_request(
        src / "box_panda" / "request0005.yaml", lambda d: _goal(d, "panda_joint6").update(position=3.9)
    )
    # a start in collision: a box around the start posture's hand
    T = arm.fk(verify_start(src / "box_panda" / "request0001.yaml", arm))
    x, y, z = T[:3, 3]
    blocking = FAR_SCENE.replace("[2.0, 2.0, 0.0]", f"[{x}, {y}, {z}]")
    _copy(src, "cage_panda", "0001", scene=blocking)
    (src / "cage_panda" / "request0001.yaml").write_text((src / "box_panda" / "request0001.yaml").read_text())

    seen = []
    res = _run(src, tmp_path / "out", progress=lambda d, n, f: seen.append((d, n, f)))
    status = {f"{r['scenario']}/{r['name']}": r["status"] for r in res.records}
    assert status == {
        "box_panda/0001": "solved",
        "box_panda/0002": "solved",
        "box_panda/0003": "invalid",
        "box_panda/0004": "invalid",
        "box_panda/0005": "invalid",
        "cage_panda/0001": "infeasible",
    }
    fails = res.summary["failures"]
    assert len(fails) == 4 and all("\n" not in line for line in fails)
    assert "scene0003.yaml is missing" in fails[0]
    assert "lacks the arm's joint panda_joint5" in fails[1]
    assert "panda_joint6 at 3.9 rad, above its upper limit" in fails[2]
    assert "cage_panda/0001: infeasible: the start configuration is in collision" in fails[3]
    assert seen[0] == (0, 6, 0) and seen[-1] == (6, 6, 4)

    out = tmp_path / "out"
    for name in ("summary.md", "summary.csv", "summary.json", "problems.csv"):
        assert (out / name).is_file()
    assert json.loads((out / "summary.json").read_text())["rows"][-1]["solved"] == 2
    failed = json.loads((out / "box_panda" / "0003.json").read_text())
    assert failed["points"] == [] and failed["planner"]["status"] == "invalid"
    assert failed["planner"]["reason"] and failed["planner"]["planning_time_s"] is None
    assert not any(p.name.startswith(".") for p in out.iterdir())  # no staging folder left

    # the verifier passes the solved ones on the exact meshes and finds the truth for the far scene
    for number in ("0001", "0002"):
        path = out / "box_panda" / f"{number}.json"
        doc = json.loads(path.read_text())
        assert set(doc["planner"]) >= {"status", "planning_time_s", "min_clearance_m", "reason"}
        exact = verify.ExactModel(str(URDF), str(SRDF), str(src / "box_panda" / f"scene{number}.yaml"))
        verdict = verify.verify_file(path, src, exact)
        assert verdict.ok, verdict.failure
        assert verdict.limit_violations == 0 and verdict.samples >= 1000 * verdict.duration
        assert verdict.squared_jerk == pytest.approx(doc["planner"]["squared_jerk"], rel=1e-6)


def verify_start(path: Path, arm) -> np.ndarray:
    start, _ = verify.read_request(str(path))
    return np.array([start[j] for j in arm.joint_names])


def test_verifier_finds_the_contact_the_planner_refused(tmp_path, arm):
    """The straight line of box_panda/0001 meets the box: the stand-in refuses it (planner.collision).

    Written as if it had been solved, the verifier (coal on the meshes) finds the contact
    independently, at a time near the stand-in's, and passes the same line in the far scene.
    """
    start, goal = mbm.read_request(
        PROBLEMS / "box_panda" / "request0001.yaml", arm.joint_names, arm.lower, arm.upper
    )
    free = straight_plan(arm, None, start, goal)
    scene = pl.collision.Scene.from_moveit(PROBLEMS / "box_panda" / "scene0001.yaml")
    with pytest.raises(pl.NotConverged, match=r"meets an obstacle at t = ([0-9.]+) s") as info:
        straight_plan(arm, scene, start, goal)
    t_hit = float(info.value.args[0].split("t = ")[1].split(" s")[0])
    message = mbm.joint_trajectory(free, arm.joint_names)
    raw_start, raw_goal = verify.read_request(str(PROBLEMS / "box_panda" / "request0001.yaml"))
    exact = verify.ExactModel(str(URDF), str(SRDF), str(PROBLEMS / "box_panda" / "scene0001.yaml"))
    verdict = verify.verify_message(message, exact, raw_start, raw_goal)
    assert not verdict.ok and verdict.failure.startswith("contact at t = ")
    t_found = float(verdict.failure.split("t = ")[1].split(" s")[0])
    # planner.collision is never less strict (it also counts link6.obj's 24 vertices that no face
    # uses, so it finds this contact ~46 ms earlier than the mesh surfaces do)
    assert t_hit - 2e-3 <= t_found <= t_hit + 0.1
    empty = verify.ExactModel(str(URDF), str(SRDF), None)
    assert verify.verify_message(message, empty, raw_start, raw_goal).ok


def test_verifier_finds_limit_and_format_violations(arm):
    start, goal = mbm.read_request(
        PROBLEMS / "box_panda" / "request0001.yaml", arm.joint_names, arm.lower, arm.upper
    )
    traj = straight_plan(arm, None, start, goal)  # at its velocity limit (peak 2 Δ / T on one joint)
    message = mbm.joint_trajectory(traj, arm.joint_names)
    raw_start, raw_goal = verify.read_request(str(PROBLEMS / "box_panda" / "request0001.yaml"))
    empty = verify.ExactModel(str(URDF), str(SRDF), None)
    ok = verify.verify_message(message, empty, raw_start, raw_goal)
    assert ok.ok and ok.velocity_ratio == pytest.approx(1.0, abs=1e-9)
    # 1 % faster: the same points at 0.99 × the times, velocities / 0.99, accelerations / 0.99²
    fast = json.loads(json.dumps(message))
    for p in fast["points"]:
        ns = round(0.99 * (p["time_from_start"]["sec"] * 1e9 + p["time_from_start"]["nanosec"]))
        p["time_from_start"] = {"sec": ns // 10**9, "nanosec": ns % 10**9}
        p["velocities"] = [v / 0.99 for v in p["velocities"]]
        p["accelerations"] = [a / 0.99**2 for a in p["accelerations"]]
    bad = verify.verify_message(fast, empty, raw_start, raw_goal)
    assert not bad.ok and "velocity or acceleration limit" in bad.failure and bad.limit_violations > 0
    # an acceleration limit below the motion's peak
    peak = float(np.max(np.abs(traj.qdd)))
    assert not verify.verify_message(message, empty, raw_start, raw_goal, a_max=0.9 * peak).ok
    # points too far apart
    sparse = dict(message, points=message["points"][::3])
    assert "≤ 10 ms" in verify.verify_message(sparse, empty, raw_start, raw_goal).failure
    # an end that is not the goal
    moved = dict(raw_goal, panda_joint1=raw_goal["panda_joint1"] + 1e-3)
    assert "goal position" in verify.verify_message(message, empty, raw_start, moved).failure


def test_run_with_a_process_pool_and_the_command(tmp_path, monkeypatch, capsys):
    """``planner mbm`` in one process, the summary on stdout; two workers write the same files."""
    from planner import cli

    src = tmp_path / "in"
    for number in ("0001", "0002", "0003"):
        _copy(src, "box_panda", number, scene=FAR_SCENE)
    monkeypatch.setattr(mbm, "_default_plan", lambda: straight_plan)  # the command's planner
    code = cli.main(
        [
            "mbm",
            str(src),
            "--robot",
            str(URDF),
            "--srdf",
            str(SRDF),
            "--spheres",
            str(SPHERES),
            "--out",
            str(tmp_path / "cli"),
            "--no-progress",
        ]
    )
    out = capsys.readouterr()
    assert code == 0 and "| all | 3/3 | 100.0 % |" in out.out and out.err == ""
    pooled = _run(src, tmp_path / "two", workers=2)
    assert [r["status"] for r in pooled.records] == ["solved"] * 3
    for number in ("0001", "0002", "0003"):
        a, b = (
            json.loads((tmp_path / d / "box_panda" / f"{number}.json").read_text()) for d in ("two", "cli")
        )
        assert a["points"] == b["points"] and a["points"]


def test_time_limit_stops_a_problem(tmp_path):
    src = tmp_path / "in"
    _copy(src, "box_panda", "0001", scene=FAR_SCENE)
    res = mbm.run(
        src, robot=URDF, srdf=SRDF, spheres=SPHERES, out=tmp_path / "out", plan=_slow_plan, time_limit=0.3
    )
    (record,) = res.records
    assert record["status"] == "time_limit" and "0.3 s" in record["reason"]
    assert 0.3 <= record["planning_time_s"] < 5


def _slow_plan(arm, scene, start, goal, **options):
    """A planner that never answers (it sleeps in Python, where the alarm stops it)."""
    import time

    while True:
        time.sleep(0.01)


def test_bad_options_and_folders(tmp_path):
    src = tmp_path / "in"
    _copy(src, "box_panda", "0001", scene=FAR_SCENE)
    with pytest.raises(InvalidInput, match="workers"):
        _run(src, tmp_path / "out", workers=0)
    with pytest.raises(InvalidInput, match="time_limit"):
        _run(src, tmp_path / "out", time_limit=math.nan)
    with pytest.raises(InvalidInput, match="not a folder"):
        _run(tmp_path / "nowhere", tmp_path / "out")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InvalidInput, match="cannot write there"):
        _run(src, tmp_path / "file")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# -- the real planner (skipped until planner.plan is installed) -----------------------------

PANDA_A_MAX = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]  # Franka's datasheet [rad/s²]


@pytest.mark.parametrize("scenario", ["box_panda", "table_pick_panda", "bookshelf_small_panda"])
def test_planner_on_mbm_problems_passes_the_verifier(tmp_path, scenario):
    pytest.importorskip("planner.planning.pipeline")
    src = tmp_path / "in"
    _copy(src, scenario, "0001")
    res = mbm.run(src, robot=URDF, srdf=SRDF, spheres=SPHERES, out=tmp_path / "out", a_max=PANDA_A_MAX)
    (record,) = res.records
    assert record["status"] == "solved", record["reason"]
    exact = verify.ExactModel(str(URDF), str(SRDF), str(src / scenario / "scene0001.yaml"))
    verdict = verify.verify_file(tmp_path / "out" / scenario / "0001.json", src, exact, a_max=PANDA_A_MAX)
    assert verdict.ok, verdict.failure
    assert verdict.min_distance >= record["min_clearance_m"] - 1e-9  # the certificate's bound holds


@pytest.mark.slow
def test_planner_on_the_140_mbm_problems(tmp_path):
    """Issue 20: ≥ 98 % verified, planning median ≤ 1 s and p95 ≤ 10 s on one core, 0 limit violations.

    One worker (one core: run it with ``OPENBLAS_NUM_THREADS=1`` so that NumPy's BLAS does not
    add a second thread's time). The times are each problem's processor time
    (``planning_cpu_s``: one core's work, whatever else the machine runs); the wall times are in
    the summary.
    """
    pytest.importorskip("planner.planning.pipeline")
    res = mbm.run(PROBLEMS, robot=URDF, srdf=SRDF, spheres=SPHERES, out=tmp_path / "out", a_max=PANDA_A_MAX)
    assert len(res.records) == 140
    verified, violations = 0, 0
    for r in res.records:
        if r["status"] != "solved":
            continue
        scene = PROBLEMS / r["scenario"] / f"scene{r['name']}.yaml"
        exact = verify.ExactModel(str(URDF), str(SRDF), str(scene))
        path = tmp_path / "out" / r["scenario"] / f"{r['name']}.json"
        verdict = verify.verify_file(path, PROBLEMS, exact, a_max=PANDA_A_MAX)
        verified += verdict.ok
        violations += verdict.limit_violations
    cpu = np.array([r["planning_cpu_s"] for r in res.records if r["planning_cpu_s"] is not None])
    assert verified >= 0.98 * 140, res.summary["failures"]
    assert violations == 0
    assert np.median(cpu) <= 1.0 and np.quantile(cpu, 0.95) <= 10.0


def test_verifier_broadphase_agrees_with_every_pair():
    """The broadphase finds a contact exactly where the loop over every pair does (300 configurations)."""
    import pinocchio as pin

    exact = verify.ExactModel(str(URDF), str(SRDF), str(PROBLEMS / "cage_panda" / "scene0001.yaml"))
    rng = np.random.default_rng(7)
    Q = rng.uniform(exact.lower, exact.upper, (300, exact.model.nq))
    plain = [
        bool(pin.computeCollisions(exact.model, exact.data, exact.geom, exact.gdata, q, True)) for q in Q
    ]
    assert [exact.collides(q) for q in Q] == plain
    assert 30 < sum(plain) < 270  # both verdicts occur


@pytest.mark.parametrize("scenario", ["box_panda", "cage_panda", "bookshelf_tall_panda"])
def test_verifier_scene_reader_agrees_with_scene_from_moveit(scenario):
    """PyYAML + the verifier's quaternions against planner.collision's reader: same objects, poses, sizes."""
    path = PROBLEMS / scenario / "scene0001.yaml"
    shapes, allowed = verify.read_scene(str(path))
    scene = pl.collision.Scene.from_moveit(path)
    ours = [(o.name, s) for o in scene.objects for s in o.shapes]
    assert [s[0] for s in shapes] == [name for name, _ in ours]
    for (_, kind, dims, T), (_, s) in zip(shapes, ours, strict=True):
        assert s.kind == kind
        np.testing.assert_allclose(s.pose, T, atol=1e-12)
        expected = {"box": dims, "sphere": dims, "cylinder": [dims[1], dims[0]]}[kind]  # (radius, length)
        np.testing.assert_allclose(s.dims, expected)
    assert {frozenset(p) for p in scene.allowed} == allowed


def test_command_progress_bar_stays_on_stderr(tmp_path, monkeypatch, capsys):
    from planner import cli

    src = tmp_path / "in"
    _copy(src, "box_panda", "0001", scene=FAR_SCENE)
    monkeypatch.setattr(mbm, "_default_plan", lambda: straight_plan)
    args = ["mbm", str(src), "--robot", str(URDF), "--srdf", str(SRDF), "--spheres", str(SPHERES)]
    assert cli.main([*args, "--out", str(tmp_path / "out"), "--progress"]) == 0
    out = capsys.readouterr()
    assert "1/1 cases" in out.err and "[" in out.err  # the bar, then cleared
    assert out.out.startswith("| scenario |") and "\r" not in out.out
