"""Pick-and-place on held-out scenes and arms: the planned row end to end, and its failures named.

Held out (held22c): MotionBenchMaker scenes other than the shipped ``table_pick`` 1 (the
``tests/data/mbm`` copies), written as problem files naming the MoveIt file (``scene.moveit``),
the pick pose the hand pose of the scene's request goal, the place pose that turned about the
base's z axis. Independent truths: the via poses by the arm's forward kinematics at the
planned row's leg ends; the problem's points re-derived here from the file's poses.
"""

from __future__ import annotations

import dataclasses
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import robot_urdf, rtb_urdf
from test_problems_pick import ARMAR, Q_PICK, Q_PLACE, pick_place_file

import planner as pl
from planner.cli import main

ROOT = Path(__file__).parents[1]
MBM = Path(__file__).parent / "data" / "mbm" / "panda" / "problems"
SHIPPED = ROOT / "problems" / "panda_pick_place.toml"


def _vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.17g}" for x in v) + "]"


def _rows(T: np.ndarray) -> str:
    return "[" + ", ".join(_vec(row) for row in T) + "]"


@pytest.fixture(scope="module")
def armar(tmp_path_factory):
    """A reach on ``test_problems_pick``'s ARMAR arm (for its ``arm``)."""
    path = tmp_path_factory.mktemp("armar") / "reach.toml"
    path.write_text(ARMAR + "[target]\nposition = [0.35, 0.2, -0.3]\n")
    return pl.problems.load(str(path))


def _one_line_error(capsys, argv, code: int = 2) -> str:
    assert main(argv) == code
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


def _mbm_pick_place(folder: Path, arm, scenario: str, index: int, turn_deg: float) -> Path:
    """A pick-and-place problem on MBM ``scenario`` scene ``index``, its file naming the MoveIt scene.

    The pick pose is the hand pose of the request's goal configuration (a grasp of ``Can1``);
    the place pose is it turned by ``turn_deg`` about the base's z axis.
    """
    from planner.planning.mbm import read_request

    where = MBM / f"{scenario}_panda"
    names = [f"panda_joint{i}" for i in range(1, 8)]
    q0, goal = read_request(str(where / f"request{index:04d}.yaml"), names, arm.lower, arm.upper)
    pick = arm.fk(goal)
    c, s = np.cos(np.radians(turn_deg)), np.sin(np.radians(turn_deg))
    turn = np.eye(4)
    turn[:2, :2] = [[c, -s], [s, c]]
    shutil.copy(where / f"scene{index:04d}.yaml", folder / "scene.yaml")
    path = folder / f"{scenario}_{index}.toml"
    path.write_text(
        textwrap.dedent(
            f"""\
            [robot]
            kind = "urdf"
            package = "example-robot-data"
            file = "panda_description/urdf/panda.urdf"
            srdf = "panda_description/srdf/panda.srdf"
            tip = "panda_hand"
            [start]
            q = [{", ".join(f"{x:.17g}" for x in q0)}]
            [pick_place]
            durations = [4.0, 4.0, 2.0]
            approach = 0.1
            axis = "z"
            object = "Can1"
            [pick_place.pick]
            pose = {_rows(pick)}
            [pick_place.place]
            pose = {_rows(turn @ pick)}
            [optimizer]
            knots = 20
            cost = "joint"
            [scene]
            moveit = "scene.yaml"
            """
        )
    )
    return path


def _collision_free(problem, traj) -> None:
    """Every leg of the planned row free on the independent check (test_problems_pick's phases)."""
    from test_problems_pick import _joint_frame, _Phase

    g, legs = problem.task.grasp, traj.result.legs
    times = [v.t for v in problem.task.via]
    pick, place = times.index(g.t_pick), times.index(g.t_place)
    q = traj.at(np.array([leg["end_time"] for leg in legs]))[0]
    others = [(o.name, o.shapes) for o in problem.scene.objects if o.name != g.name]
    can = problem.scene[g.name].shapes
    grip = np.linalg.inv(_joint_frame(problem, q[pick]))
    held = [(s, grip @ s.pose) for s in can]
    left = [dataclasses.replace(s, pose=_joint_frame(problem, q[place]) @ M) for s, M in held]
    phases = {
        "reach": _Phase(problem, [*others, (g.name, can)]),
        "grasp": _Phase(problem, [*others, (g.name, can)], skip={g.name}),
        "carry": _Phase(problem, others, held=held),
        "release": _Phase(problem, [*others, (g.name, left)], skip={g.name}),
    }
    for i, leg in enumerate(legs):
        kind = "reach" if i < pick else "grasp" if i == pick else "carry" if i <= place else "release"
        t = np.linspace(
            leg["start_time"], leg["end_time"], int((leg["end_time"] - leg["start_time"]) / 0.01) + 2
        )
        assert phases[kind].clearance(traj.at(t)[0]) > 0.0, f"leg {i} ({kind}) in contact"


def _hermite_quintic(p0, v0, a0, p1, v1, a1, h):
    """The quintic of a joint_trajectory_controller between two points, at the middle of [0, h]."""
    A = np.array([[h**3, h**4, h**5], [3 * h**2, 4 * h**3, 5 * h**4], [6 * h, 12 * h**2, 20 * h**3]])
    c = np.linalg.solve(A, np.stack([p1 - p0 - v0 * h - a0 * h * h / 2, v1 - v0 - a0 * h, a1 - a0]))
    s = h / 2
    return p0 + v0 * s + a0 * s * s / 2 + c[0] * s**3 + c[1] * s**4 + c[2] * s**5


def _read_points(path: Path):
    """(t, positions, velocities, accelerations) of an exported file, read with the standard readers."""
    import csv
    import json

    import yaml

    if path.suffix == ".csv":
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        M = np.array(rows[1:], dtype=float)
        n = (M.shape[1] - 1) // 3
        return M[:, 0], M[:, 1 : 1 + n], M[:, 1 + n : 1 + 2 * n], M[:, 1 + 2 * n :]
    data = yaml.safe_load(path.read_text()) if path.suffix == ".yaml" else json.loads(path.read_text())
    points = data["points"]
    t = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points])
    return t, *(np.array([p[k] for p in points]) for k in ("positions", "velocities", "accelerations"))


def _export_reads_back(tmp_path, capsys, traj, saved: Path) -> None:
    """``planner export --rate 1000`` to each format: the numbers read back, the quintic within 1e-6 rad."""
    for suffix in (".yaml", ".json", ".csv"):
        out = tmp_path / f"planned{suffix}"
        assert main(["export", str(saved), str(out), "--rate", "1000"]) == 0
        capsys.readouterr()
        t, P, V, A = _read_points(out)
        steps = np.diff(t)
        # the last point at the duration rounded down to the nanosecond (planner.export.points)
        assert t[0] == 0.0 and -1e-12 <= traj.duration - t[-1] < 1e-9 + 1e-12
        np.testing.assert_allclose(steps[:-1], 1e-3, rtol=0, atol=1e-9)
        assert 0.0 < steps[-1] <= 1e-3 + 1e-9
        q, qd, qdd = traj.at(np.minimum(t, traj.duration))[:3]
        np.testing.assert_allclose(P, q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(V, qd, rtol=0, atol=1e-9)
        np.testing.assert_allclose(A, qdd, rtol=0, atol=1e-6)
        middle = np.array(
            [
                _hermite_quintic(P[i], V[i], A[i], P[i + 1], V[i + 1], A[i + 1], steps[i])
                for i in range(len(steps))
            ]
        )
        assert np.max(np.abs(middle - traj.at(t[:-1] + steps / 2)[0])) <= 1e-6


def _view_is_offline(tmp_path, capsys, saved: Path, urdf: str, problem_file: Path, tip="panda_hand") -> None:
    from html.parser import HTMLParser

    page = tmp_path / "planned.html"
    argv = ["view", str(saved), "--robot", urdf, "--tip", tip, "--scene", str(problem_file)]
    assert main([*argv, "--html", str(page)]) == 0
    capsys.readouterr()
    assert page.stat().st_size <= 10_000_000
    found = []

    class Fetches(HTMLParser):
        def handle_starttag(self, tag, attrs):
            found.extend(
                (tag, k, v) for k, v in attrs if k in ("src", "href", "srcset", "data") or tag == "link"
            )

    Fetches().feed(page.read_text(encoding="utf-8"))
    assert found == []


def _retimed_on_the_path(traj, arm) -> None:
    """Retime of the planned row's samples at the FR3-like limits: every 1 kHz sample by differences."""
    from planner.timing import retime

    v, a = arm.v_max, np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
    j = 500.0 * a
    W = traj.q
    fastest = retime(W, v_max=v, a_max=a, arm=arm)
    timed = retime(W, v_max=v, a_max=a, j_max=j, arm=arm, dt=1e-3)
    assert np.all(np.diff(timed.t) == pytest.approx(1e-3, abs=1e-12))
    q = np.vstack([W[:1]] * 3 + [timed.q])  # at rest before the first sample
    qd = np.diff(q, axis=0) / 1e-3
    qdd = np.diff(qd, axis=0) / 1e-3
    assert np.max(np.abs(qd) / v) <= 1.0 and np.max(np.abs(qdd) / a) <= 1.0
    assert np.max(np.abs(np.diff(qdd, axis=0) / 1e-3) / j) <= 1.0
    assert timed.duration <= 1.10 * fastest.duration
    a_, b_ = timed.q[:-1], timed.q[1:]  # every waypoint on the retimed motion
    d = b_ - a_
    for w in W[:: max(1, len(W) // 60)]:
        u = np.clip(np.einsum("ij,ij->i", w - a_, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
        k = int(np.argmin(np.linalg.norm(a_ + u[:, None] * d - w, axis=1)))
        t = float(timed.t[k] + u[k] * 1e-3)
        for _ in range(4):  # Newton's projection of w onto the curve at(t)
            q, qd = (x[0] for x in timed.at(np.array([t]))[:2])
            t = float(np.clip(t + (w - q) @ qd / max(qd @ qd, 1e-300), timed.t[0], timed.t[-1]))
        assert np.linalg.norm(timed.at(np.array([t]))[0][0] - w) <= 1e-6


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scenario", "index", "turn"), [("table_pick", 5, 40.0), ("table_under_pick", 2, 40.0)]
)
def test_mbm_pick_place_run_export_view_retime(tmp_path, capsys, scenario, index, turn):
    """``planner run`` → the planned row through its via poses, collision-free; export, view, retime of it."""
    urdf = robot_urdf("panda_description/urdf/panda.urdf")
    arm = pl.robots.from_urdf(urdf, tip="panda_hand")
    path = _mbm_pick_place(tmp_path, arm, scenario, index, turn)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    problem = pl.problems.load(str(path))
    saved = out / path.stem / "planned.npz"
    traj = pl.Trajectory.load(saved)
    legs = traj.result.legs
    assert len(legs) == len(problem.task.via) + 1 and traj.result.certificate["ok"]
    q, qd = traj.at(np.array([leg["end_time"] for leg in legs]))[:2]
    for k, v in enumerate([*problem.task.via]):
        np.testing.assert_allclose(problem.arm.fk(q[k]), v.value, atol=1e-9)
    np.testing.assert_allclose(problem.arm.fk(q[-1]), problem.task.target, atol=1e-9)
    assert np.max(np.abs(qd)) <= 1e-9
    _collision_free(problem, traj)
    _export_reads_back(tmp_path, capsys, traj, saved)
    _view_is_offline(tmp_path, capsys, saved, urdf, path)
    _retimed_on_the_path(traj, arm)


def test_a_start_in_collision_is_named_as_such_not_as_a_point(tmp_path, capsys):
    """A box around the base: the start collides, and so does every IK solution of every point."""
    robot_urdf("panda_description/urdf/panda.urdf")  # skip without the robots extra
    text = SHIPPED.read_text(encoding="utf-8")
    text += '\n[[scene.box]]\nname = "plinth"\nsize = [0.3, 0.3, 0.1]\nposition = [0.0, 0.0, 0.05]\n'
    path = tmp_path / "plinth.toml"
    path.write_text(text)
    out = ["run", str(path), "--out", str(tmp_path / "out")]
    err = _one_line_error(capsys, out, 1)  # InfeasibleProblem: a failed solve, exit 1
    assert err.startswith("planner: solve failed: InfeasibleProblem: "), err
    assert f"{path}: the planned row ([scene]): the start configuration is in collision" in err
    assert "key '" not in err


def _mbm_text(tmp_path) -> tuple[Path, str]:
    """The MBM table_pick 5 pick-and-place file's text (not run: the loader's checks only)."""
    arm = pl.robots.from_urdf(robot_urdf("panda_description/urdf/panda.urdf"), tip="panda_hand")
    path = _mbm_pick_place(tmp_path, arm, "table_pick", 5, 40.0)
    return path, path.read_text()


#: One field wrong at a time: (what to replace, its replacement, the key named, a phrase).
ONE_FIELD = [
    ("durations = [4.0, 4.0, 2.0]", "durations = [nan, 4.0, 2.0]", "pick_place.durations", "finite"),
    (
        "durations = [4.0, 4.0, 2.0]",
        "durations = [-4.0, 4.0, 2.0]",
        "pick_place.durations",
        "-4.0 at entry 0",
    ),
    (
        "durations = [4.0, 4.0, 2.0]",
        "durations = [4.0, true, 2.0]",
        "pick_place.durations",
        "True at entry 1",
    ),
    ("durations = [4.0, 4.0, 2.0]", "durations = [4.0, 4.0, [2.0]]", "pick_place.durations", "entry 2"),
    ("durations = [4.0, 4.0, 2.0]", "durations = [4.0, 4.0]", "pick_place.durations", "a list of 3"),
    ("durations = [4.0, 4.0, 2.0]", "durations = [1e-9, 4.0, 2.0]", "pick_place.durations", "≥ 0.001"),
    ("approach = 0.1", "approach = -0.1", "pick_place.approach", "≥ 0"),
    ("approach = 0.1", 'approach = "0.1"', "pick_place.approach", "'0.1'"),
    ('axis = "z"', 'axis = "Z"', "pick_place.axis", "one of"),
    ('object = "Can1"', 'object = "Can9"', "pick_place.object", "no scene object 'Can9'"),
    ('object = "Can1"', "object = 1", "pick_place.object", "a scene object's name or"),
    ("knots = 20", "knots = 20.5", "optimizer.knots", "integer"),
    ('cost = "joint"', 'cost = "energy"', "optimizer.cost", "one of"),
    ('moveit = "scene.yaml"', 'moveit = "none.yaml"', "scene.moveit", "not found"),
    ('moveit = "scene.yaml"', 'moveit = "."', "scene.moveit", "folder"),
    ("[pick_place.place]\n", "[pick_place.place]\nfoo = 1\n", "pick_place.place.foo", "unknown key"),
    ('axis = "z"\n', 'axis = "z"\ntol = nan\n', "pick_place.tol", "finite"),
    ("knots = 20\n", "knots = 20\nduration = 10.0\n", "optimizer.duration", "sum of pick_place.durations"),
]


@pytest.mark.parametrize(("old", "new", "key", "phrase"), ONE_FIELD)
def test_one_field_wrong_is_one_line_naming_the_file_and_key(tmp_path, capsys, old, new, key, phrase):
    path, text = _mbm_text(tmp_path)
    assert text.count(old) == 1
    path.write_text(text.replace(old, new))
    out = tmp_path / "out"
    err = _one_line_error(capsys, ["run", str(path), "--out", str(out)])
    assert err.startswith(f"planner: error: {path}: key '{key}'"), err
    assert phrase in err, err
    assert not out.exists()


#: The adjacent links of rtb-data's iiwa 14, never checked (rtb-data has no SRDF for it: without
#: one the start (0, 30, 0, −60, 0, 60, 0)° is "in collision", link_4–link_5 overlapping).
IIWA_SRDF = (
    "<robot name='lbr_iiwa_14_r820'>"
    + "".join(
        f"<disable_collisions link1='{a}' link2='{b}' reason='Adjacent'/>"
        for a, b in zip(
            ["base_link", *(f"link_{i}" for i in range(1, 7))],
            [f"link_{i}" for i in range(1, 8)],
            strict=True,
        )
    )
    + "</robot>"
)


@pytest.mark.slow
def test_iiwa14_pick_place_on_a_table_run_export_view(tmp_path, capsys):
    """The KUKA iiwa 14 (rtb-data's URDF, tip tool0) picks a can off a table and places it 50° round."""
    urdf = rtb_urdf("xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf")
    (tmp_path / "iiwa.srdf").write_text(IIWA_SRDF)
    arm = pl.robots.from_urdf(urdf, tip="tool0")
    pick = arm.fk(np.radians([20.0, 50.0, -10.0, -70.0, 15.0, 60.0, 30.0]))
    c, s = np.cos(np.radians(-50.0)), np.sin(np.radians(-50.0))
    turn = np.eye(4)
    turn[:2, :2] = [[c, -s], [s, c]]
    can = pick[:3, 3] + 0.06 * pick[:3, 2]  # below the tool (its z axis points down here)
    path = tmp_path / "iiwa_pick.toml"
    path.write_text(
        textwrap.dedent(
            f"""\
            [robot]
            kind = "urdf"
            file = "{urdf}"
            srdf = "iiwa.srdf"
            tip = "tool0"
            [start]
            q_deg = [0.0, 30.0, 0.0, -60.0, 0.0, 60.0, 0.0]
            [pick_place]
            durations = [3.0, 3.0, 2.0]
            approach = 0.08
            object = "can"
            [pick_place.pick]
            pose = {_rows(pick)}
            [pick_place.place]
            pose = {_rows(turn @ pick)}
            [optimizer]
            knots = 20
            cost = "joint"
            [scene]
            [[scene.cylinder]]
            name = "can"
            radius = 0.03
            length = 0.10
            position = [{", ".join(f"{x:.17g}" for x in can)}]
            [[scene.box]]
            name = "table"
            size = [0.5, 1.4, 0.04]
            position = [0.65, -0.1, {can[2] - 0.11:.17g}]
            """
        )
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    problem = pl.problems.load(str(path))
    saved = out / path.stem / "planned.npz"
    traj = pl.Trajectory.load(saved)
    legs = traj.result.legs
    assert len(legs) == len(problem.task.via) + 1 and traj.result.certificate["ok"]
    q = traj.at(np.array([leg["end_time"] for leg in legs]))[0]
    for k, v in enumerate(problem.task.via):
        np.testing.assert_allclose(arm.fk(q[k]), v.value, atol=1e-9)
    np.testing.assert_allclose(arm.fk(q[-1]), problem.task.target, atol=1e-9)
    _export_reads_back(tmp_path, capsys, traj, saved)
    _view_is_offline(tmp_path, capsys, saved, urdf, path, tip="tool0")


@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "index"), [("table_pick", 5), ("bookshelf_tall", 3)])
def test_a_sequence_of_five_poses_at_free_times_among_an_mbm_scene(tmp_path, capsys, scenario, index):
    """Four via poses without times and a pose target: FK of free configurations on the request's line.

    The configurations start + f (goal − start), f in [0.15, 0.85], that are free in the scene
    (the independent check); both rows pass every pose (FK at their via times), the planned one
    free on that check.
    """
    from test_problems_pick import _Phase

    from planner.planning.mbm import read_request

    urdf = robot_urdf("panda_description/urdf/panda.urdf")
    where = MBM / f"{scenario}_panda"
    shutil.copy(where / f"scene{index:04d}.yaml", tmp_path / "scene.yaml")
    text = textwrap.dedent(
        """\
        [robot]
        kind = "urdf"
        package = "example-robot-data"
        file = "panda_description/urdf/panda.urdf"
        srdf = "panda_description/srdf/panda.srdf"
        tip = "panda_hand"
        [scene]
        moveit = "scene.yaml"
        """
    )
    arm = pl.robots.from_urdf(urdf, tip="panda_hand")
    q0, goal = read_request(str(where / f"request{index:04d}.yaml"), arm.joint_names, arm.lower, arm.upper)
    (tmp_path / "probe.toml").write_text(
        text + f"[start]\nq = {_vec(q0)}\n[target]\nposition = [0.4, 0.0, 0.5]\n"
    )
    problem = pl.problems.load(str(tmp_path / "probe.toml"))
    check = _Phase(problem, [(o.name, o.shapes) for o in problem.scene.objects])
    line = [q0 + f * (goal - q0) for f in np.linspace(0.15, 0.85, 12)]
    free = [q for q in line if check.clearance(q[None]) > 0.0]
    assert len(free) >= 5
    chosen = [free[i] for i in np.linspace(0, len(free) - 1, 5).astype(int)]
    vias = "".join(f"[[via]]\npose = {_rows(arm.fk(q))}\n" for q in chosen[:4])
    path = tmp_path / f"sequence_{scenario}.toml"
    path.write_text(
        text
        + f"[start]\nq = {_vec(q0)}\n"
        + vias
        + f"[target]\npose = {_rows(arm.fk(chosen[4]))}\n"
        + '[optimizer]\nknots = 30\ncost = "joint"\nduration = 8.0\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    problem = pl.problems.load(str(path))
    for row in ("optimal", "planned"):
        traj = pl.Trajectory.load(out / path.stem / f"{row}.npz")
        times = np.array([v["t"] for v in traj.info["via"]])
        assert np.all(np.diff(times) > 0) and 0 < times[0] and times[-1] < traj.duration
        q = traj.at(times)[0]
        for k, v in enumerate(problem.task.via):
            np.testing.assert_allclose(arm.fk(q[k]), v.value, atol=1e-9)
        np.testing.assert_allclose(arm.fk(traj.q[-1]), problem.task.target, atol=1e-9)
    t = np.linspace(0.0, traj.duration, int(traj.duration / 0.01) + 2)
    assert check.clearance(traj.at(t)[0]) > 0.0  # the planned row, free on the independent check
