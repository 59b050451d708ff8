"""The grasped object of a pick-and-place in the 3-D view: at the pick, in the hand, at the place.

Held out (issue 22, item 4, the last review): the view drew the can of ``panda_pick_place``
where it stood for the whole motion, the arm reaching it and leaving without it. Independent
truths: the arm's own FK (``arm.fk_batch``, NumPy on the joint chain, not the Pinocchio pass
the view uses) of ``traj.at(t)`` at each frame time, the scene object's pose as the problem
file's ``[scene]`` gives it (the can at the pick), the grasp's place pose, and the page's data
decoded here as ``docs``/``page.py`` document it. The motion is cheap: the arm's IK of the pick
and place poses, joined by rest-to-rest quintics that pass them at t_pick and t_place.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_view import _decode

import planner as pl
from planner import view
from planner.problems import load
from planner.problems.tasks import Grasp
from planner.view.frames import GRASP_POSITION_TOL, held_frames, motion_frames

ROOT = Path(__file__).parents[1]
DATA = Path(__file__).parent / "data" / "mbm" / "panda"
PICK = ROOT / "problems" / "panda_pick_place.toml"


@pytest.fixture(scope="module")
def panda():
    return pl.robots.from_urdf(DATA / "panda.urdf", tip="panda_hand")


@pytest.fixture(scope="module")
def problem():
    return load(PICK)


def pick_place_motion(arm, problem, *, times=None, samples: int = 40) -> pl.Trajectory:
    """Start → IK(pick) at t_pick → IK(place) at t_place → rest until the task's end.

    ``times``: (t_pick, t_place, duration) instead of the task's. Each leg a quintic
    rest-to-rest blend sampled ``samples`` times, the pick and place configurations samples.
    """
    grasp = problem.task.grasp
    t_pick, t_place, end = times or (grasp.t_pick, grasp.t_place, problem.task.duration)
    q_pick = pl.ik.solve_numeric(arm, grasp.pick, problem.q0)
    q_place = pl.ik.solve_numeric(arm, grasp.place, q_pick)
    legs = [(0.0, problem.q0), (t_pick, q_pick), (t_place, q_place), (end, q_place)]
    ts, qs = [], []
    for (ta, a), (tb, b) in zip(legs[:-1], legs[1:], strict=True):
        t = np.linspace(ta, tb, samples + 1)[:-1]
        s = ((t - ta) / (tb - ta))[:, None]
        ts.append(t)
        qs.append(a + (10 * s**3 - 15 * s**4 + 6 * s**5) * (b - a))
    ts.append(np.array([end]))
    qs.append(q_place[None])
    return pl.Trajectory(np.concatenate(ts), np.vstack(qs), arm=arm)


def _carried(page: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The page's frame times and its carrying frame H (F, 4, 4), decoded from its data."""
    header, arrays = _decode(page)
    F = header["frames"]
    assert header["joints"] == n and header["bodies"] == 1
    rows = arrays[header["poses"]].reshape(F, n + 1, 3, 4)[:, n].astype(float)
    H = np.concatenate([rows, np.broadcast_to([[[0.0, 0.0, 0.0, 1.0]]], (F, 1, 4))], axis=1)
    return arrays[header["times"]].astype(float), H


def test_the_object_stands_at_the_pick_rides_in_the_hand_and_stays_at_the_place(panda, problem):
    grasp = problem.task.grasp
    assert grasp.from_scene and grasp.name == "Can1"
    traj = pick_place_motion(panda, problem)
    page = view.show(traj, panda, scene=problem.scene, grasp=grasp, fps=20)
    assert page.size <= view.MAX_PAGE_BYTES
    times, H = _carried(page.html, panda.n)
    assert times.shape == (201,)
    hand = panda.fk_batch(traj.at(times)[0])
    before, after = times < grasp.t_pick, times > grasp.t_place
    between = ~before & ~after
    assert before.sum() == 80 and after.sum() == 40 and between.sum() == 81
    np.testing.assert_allclose(H[before], np.broadcast_to(grasp.pick, H[before].shape), atol=1e-6)
    np.testing.assert_allclose(H[between], hand[between], atol=1e-6)  # float32 of metres
    np.testing.assert_allclose(H[after], np.broadcast_to(grasp.place, H[after].shape), atol=1e-6)

    # the can's shape on that frame: where the problem file's [scene] puts it at the pick, and
    # the scene's own copy no longer drawn (it would be seen twice)
    header, _ = _decode(page.html)
    held = [item for item in header["items"] if item["joint"] == panda.n + 1]
    assert [item["name"] for item in held] == ["Can1"]
    S = np.reshape(held[0]["pose"], (4, 4))
    (can,) = problem.scene.objects[problem.scene.names.index("Can1")].shapes
    np.testing.assert_allclose(H[0] @ S, can.pose, atol=1e-6)
    assert held[0]["kind"] == "cylinder" and held[0]["dims"] == [0.03, 0.12]
    world = {item["name"] for item in header["items"] if item["joint"] == -1}
    assert world == set(problem.scene.names) - {"Can1"}
    np.testing.assert_allclose(H[-1] @ S, grasp.place @ np.linalg.inv(grasp.pick) @ can.pose, atol=1e-6)
    assert "carries Can1 from 4.000 to 8.000 s" in header["details"]


@settings(max_examples=25, deadline=None)
@given(
    pick=st.floats(0.0, 1.5),
    hold=st.floats(0.0, 1.5),
    t0=st.floats(-3.0, 3.0),
    fps=st.sampled_from([3.0, 10.0, 29.0]),
)
def test_the_carrying_frame_switches_at_the_grasps_times(panda, pick, hold, t0, fps):
    """Any t_pick ≤ t_place within a motion starting at any t_0: before, the pick; the hand; the place."""
    t = t0 + np.linspace(0.0, 1.5, 16)
    a, b = panda.lower + 0.3 * (panda.upper - panda.lower), panda.lower + 0.7 * (panda.upper - panda.lower)
    traj = pl.Trajectory(t, a + np.linspace(0.0, 1.0, 16)[:, None] ** 2 * (b - a), arm=panda)
    t_place = min(pick + hold, 1.5)
    hands = panda.fk_batch(traj.at(t0 + np.array([pick, t_place]))[0])
    box = pl.collision.Shape.box(0.05, 0.05, 0.1)
    grasp = Grasp("box", (box,), False, hands[0], hands[1], pick, t_place)
    motion = motion_frames(traj, panda, fps=fps)
    H = held_frames(motion, panda, view.frames.checked_grasp(grasp, traj, panda), t0)
    since = motion.times - t0
    truth = panda.fk_batch(traj.at(motion.times)[0])
    truth[since < pick] = hands[0]
    truth[since > t_place] = hands[1]
    np.testing.assert_allclose(H, truth, atol=1e-9)


def test_a_grasp_that_is_not_the_trajectorys_is_refused(panda, problem):
    grasp = problem.task.grasp
    traj = pick_place_motion(panda, problem)
    short = pl.Trajectory(traj.t[:61], traj.q[:61], arm=panda)  # ends at 6 s
    with pytest.raises(pl.InvalidInput, match=r"t_place = 8 s is beyond the trajectory's duration 6 s"):
        view.show(short, panda, grasp=grasp)
    moved = grasp.pick.copy()
    moved[:3, 3] += [0.0, 0.0, 0.05]
    with pytest.raises(pl.InvalidInput, match=r"hand at t_pick = 4 s is 50 mm and 0 deg from the pick pose"):
        view.show(traj, panda, grasp=dataclasses.replace(grasp, pick=moved))
    just = grasp.pick.copy()  # within the tolerance: drawn
    just[:3, 3] += [0.0, 0.0, 0.5 * GRASP_POSITION_TOL]
    view.show(traj, panda, grasp=dataclasses.replace(grasp, pick=just), fps=2)
    with pytest.raises(pl.InvalidInput, match="from the place pose"):
        view.show(traj, panda, grasp=dataclasses.replace(grasp, t_place=7.0))
    with pytest.raises(pl.InvalidInput, match="grasp.t_place"):
        view.show(traj, panda, grasp=dataclasses.replace(grasp, t_pick=8.0, t_place=4.0))
    with pytest.raises(pl.InvalidInput, match="grasp.pick"):
        view.show(traj, panda, grasp=dataclasses.replace(grasp, pick=2 * grasp.pick))
    with pytest.raises(pl.InvalidInput, match="grasp.shapes"):
        view.show(traj, panda, grasp=dataclasses.replace(grasp, shapes=()))
    with pytest.raises(pl.InvalidInput, match="Grasp"):
        view.show(traj, panda, grasp=problem.task)


def _cli(traj_path: Path, page: Path) -> list[str]:
    return [
        "view",
        str(traj_path),
        "--robot",
        str(DATA / "panda.urdf"),
        "--tip",
        "panda_hand",
        "--fps",
        "10",
        "--scene",
        str(PICK),
        "--html",
        str(page),
    ]


def test_the_command_draws_the_problems_grasp_at_the_rows_own_times(panda, problem, tmp_path, capsys):
    from planner.cli import main

    grasp = problem.task.grasp
    pick_place_motion(panda, problem).save(tmp_path / "task.npz")
    assert main(_cli(tmp_path / "task.npz", tmp_path / "task.html")) == 0
    assert "MB" in capsys.readouterr().out
    times, H = _carried((tmp_path / "task.html").read_text(encoding="utf-8"), panda.n)
    np.testing.assert_allclose(H[0], grasp.pick, atol=1e-6)
    np.testing.assert_allclose(H[-1], grasp.place, atol=1e-6)

    # a row that reaches its via points at its own times (the planned row's info["via"]):
    # carried between its times of the grasp and the release, not the task's
    fast = pick_place_motion(panda, problem, times=(2.0, 3.5, 4.5))
    record = [{"t": t} for t in (1.5, 2.0, 2.5, 3.0, 3.5)]  # pre-grasp, grasp, lift, pre-place, release
    pl.Trajectory(fast.t, fast.q, arm=panda, info={"via": record}).save(tmp_path / "row.npz")
    assert main(_cli(tmp_path / "row.npz", tmp_path / "row.html")) == 0
    capsys.readouterr()
    times, H = _carried((tmp_path / "row.html").read_text(encoding="utf-8"), panda.n)
    carried = (times >= 2.0) & (times <= 3.5)
    np.testing.assert_allclose(H[carried], panda.fk_batch(fast.at(times[carried])[0]), atol=1e-6)
    np.testing.assert_allclose(H[times > 3.5], np.broadcast_to(grasp.place, H[times > 3.5].shape), atol=1e-6)

    # the same motion without its record is not the task's (t_place = 8 s beyond its 4.5 s):
    # one line naming the file and the key, exit 2, no page
    fast.save(tmp_path / "bare.npz")
    assert main(_cli(tmp_path / "bare.npz", tmp_path / "bare.html")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"{PICK}: key 'pick_place'" in err[0] and "t_place = 8 s is beyond" in err[0], err
    assert not (tmp_path / "bare.html").exists()


def _rows(T: np.ndarray) -> str:
    """A pose as TOML rows, every digit kept."""
    return "[" + ", ".join("[" + ", ".join(f"{x:.17g}" for x in r) + "]" for r in T) + "]"


def test_the_command_draws_an_object_table_without_a_scene(panda, problem, tmp_path, capsys):
    """``[pick_place.object]`` (a shape in the hand frame) and no ``[scene]``: the object alone, carried."""
    from planner.cli import main

    grasp = problem.task.grasp
    path = tmp_path / "boxed.toml"
    path.write_text(
        f"""[robot]
kind = "urdf"
file = "{DATA / "panda.urdf"}"
tip = "panda_hand"
[start]
q = [{", ".join(f"{x:.17g}" for x in problem.q0)}]
[pick_place]
durations = [4.0, 4.0, 2.0]
approach = 0.10
[pick_place.pick]
pose = {_rows(grasp.pick)}
[pick_place.place]
pose = {_rows(grasp.place)}
[pick_place.object]
kind = "box"
size = [0.04, 0.05, 0.06]
position = [0.0, 0.0, 0.1]
[optimizer]
knots = 20
"""
    )
    pick_place_motion(panda, problem).save(tmp_path / "task.npz")
    argv = _cli(tmp_path / "task.npz", tmp_path / "boxed.html")
    argv[argv.index(str(PICK))] = str(path)
    assert main(argv) == 0, capsys.readouterr().err
    capsys.readouterr()
    page = (tmp_path / "boxed.html").read_text(encoding="utf-8")
    header, _ = _decode(page)
    assert [item["joint"] for item in header["items"] if not 0 <= item["joint"] <= panda.n] == [panda.n + 1]
    (box,) = [item for item in header["items"] if item["joint"] == panda.n + 1]
    assert box["name"] == "grasped" and box["kind"] == "box" and box["dims"] == [0.04, 0.05, 0.06]
    _, H = _carried(page, panda.n)
    offset = np.eye(4)
    offset[2, 3] = 0.1
    np.testing.assert_allclose(H[0] @ np.reshape(box["pose"], (4, 4)), grasp.pick @ offset, atol=1e-6)
    np.testing.assert_allclose(H[-1] @ np.reshape(box["pose"], (4, 4)), grasp.place @ offset, atol=1e-6)
