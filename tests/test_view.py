"""planner.view without a browser: the poses the page plays, its data, its size, its fallbacks.

Independent truths: the arm's own FK (``arm.fk_batch``, NumPy on the joint chain, not the
Pinocchio pass the view uses) for the joint poses and the hand path; the page's data decoded
here (base64, gzip, the container's layout as documented) and compared with them; the HTML
parsed for anything it could load; a URDF written in the test for the visual fallback.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import os
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

import planner as pl
from planner import view
from planner.view.frames import motion_frames

DATA = Path(__file__).parent / "data" / "mbm" / "panda"
SCENE = DATA / "problems" / "bookshelf_small_panda" / "scene0001.yaml"


@pytest.fixture(scope="module")
def panda():
    return pl.robots.from_urdf(DATA / "panda.urdf", tip="panda_hand")


def _motion(arm, *, duration: float = 1.5, t0: float = 0.0) -> pl.Trajectory:
    """A smooth rest-to-rest joint motion between two configurations inside the limits."""
    t = t0 + np.linspace(0.0, duration, 31)
    s = (t - t0) / duration
    blend = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    a, b = arm.lower + 0.3 * (arm.upper - arm.lower), arm.lower + 0.7 * (arm.upper - arm.lower)
    return pl.Trajectory(t, a + blend * (b - a), arm=arm)


def _decode(page: str) -> tuple[dict, list[np.ndarray]]:
    """The page's data blob: base64 → gzip → uint32 L, JSON header, arrays (planner/view/page.py)."""
    blob = re.search(r'<script id="motion-data" type="application/octet-stream">([^<]*)</script>', page)
    assert blob is not None
    raw = gzip.decompress(base64.b64decode(blob.group(1)))
    length = int.from_bytes(raw[:4], "little")
    header = json.loads(raw[4 : 4 + length])
    base = 4 + length
    kinds = {"f4": "<f4", "u4": "<u4"}
    arrays = [
        np.frombuffer(raw, dtype=kinds[a["type"]], count=a["count"], offset=base + a["offset"])
        for a in header["arrays"]
    ]
    return header, arrays


def test_the_joint_poses_reproduce_the_arms_fk(panda):
    traj = _motion(panda, t0=2.0)
    motion = motion_frames(traj, panda, fps=30)
    assert motion.times[0] == 2.0 and motion.times[-1] == traj.t[-1]
    assert motion.times.shape[0] == int(np.ceil(1.5 * 30)) + 1
    q = traj.at(motion.times)[0]
    tip = motion.poses[:, -1] @ panda.tip_placement
    np.testing.assert_allclose(tip, panda.fk_batch(q), atol=1e-12)
    np.testing.assert_array_equal(motion.poses[:, 0], np.broadcast_to(np.eye(4), (len(q), 4, 4)))


def test_a_long_motion_gets_at_most_max_frames(panda):
    traj = _motion(panda, duration=100.0)
    assert motion_frames(traj, panda, fps=60, max_frames=500).times.shape == (500,)


def test_the_page_holds_the_poses_the_scene_and_nothing_to_fetch(panda):
    traj = _motion(panda)
    scene = pl.collision.Scene.from_moveit(SCENE)
    page = view.show(traj, panda, scene=scene, fps=20)
    header, arrays = _decode(page.html)
    F, n = header["frames"], header["joints"]
    assert (F, n) == (31, 7) and page.frames == F
    times = arrays[header["times"]]
    poses = arrays[header["poses"]].reshape(F, n, 3, 4).astype(float)
    q = traj.at(times.astype(float))[0]
    tip = (
        np.concatenate([poses[:, -1], np.broadcast_to([[[0, 0, 0, 1.0]]], (F, 1, 4))], axis=1)
        @ panda.tip_placement
    )
    np.testing.assert_allclose(tip, panda.fk_batch(q), atol=2e-6)  # float32 of metres and times
    path = arrays[header["hand"]].reshape(-1, 3)
    assert path.shape == (400, 3)
    q_path = traj.at(np.linspace(0.0, 1.5, 400))[0]
    np.testing.assert_allclose(path, panda.fk_batch(q_path)[:, :3, 3], atol=2e-6)
    world = [item for item in header["items"] if item["joint"] == -1]
    assert len(world) == len(scene.shapes)
    assert {item["name"] for item in world} == set(scene.names)
    for item, shape in zip(world, scene.shapes, strict=True):
        np.testing.assert_allclose(np.reshape(item["pose"], (4, 4)), shape.pose)
        assert item["kind"] == shape.kind and item["dims"] == list(shape.dims)
    bodies = {item["name"] for item in header["items"] if item["joint"] >= 0}
    assert bodies == {b.name for b in panda.geometry.bodies}
    for record in header["meshes"]:  # every triangle names a vertex
        assert arrays[record["faces"]].max() < arrays[record["vertices"]].shape[0] // 3

    class Fetches(HTMLParser):
        found: list = []

        def handle_starttag(self, tag, attrs):
            for key, value in attrs:
                if key in ("src", "href", "srcset", "data") or (tag == "link"):
                    self.found.append((tag, key, value))

    parser = Fetches()
    parser.feed(page.html)
    assert parser.found == []
    assert page.size <= view.MAX_PAGE_BYTES


def test_the_certificate_is_shown_where_the_trajectory_carries_one(panda):
    traj = _motion(panda)
    assert _decode(view.show(traj, panda, fps=5).html)[0]["clearance"] == "no clearance certificate"
    carried = pl.Trajectory(
        traj.t, traj.q, arm=panda, info={"certificate": {"ok": True, "min_clearance": 0.01168}}
    )
    page = view.show(carried, panda, fps=5)
    assert page.min_clearance == 0.01168
    assert _decode(page.html)[0]["clearance"] == "certified min clearance: 11.68 mm"
    refused = pl.Trajectory(traj.t, traj.q, info={"certificate": {"ok": False, "min_clearance": 0.02}})
    assert view.show(refused, panda, fps=5).min_clearance is None
    assert view.show(traj, panda, fps=5, min_clearance=0.004).min_clearance == 0.004


def test_the_notebook_view_is_an_iframe_holding_the_page(panda):
    page = view.show(_motion(panda), panda, fps=5)
    shown = page._repr_html_()
    match = re.fullmatch(r'<iframe srcdoc="([^"]*)" [^>]*></iframe>', shown)
    assert match is not None
    assert html.unescape(match.group(1)) == page.html


_URDF = """<?xml version="1.0"?>
<robot name="two">
  <material name="red"><color rgba="1 0 0 1"/></material>
  <link name="base"><collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision></link>
  <link name="upper">
    <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.04" length="0.3"/></geometry>
      <material name="red"/></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.05" length="0.3"/></geometry></collision>
  </link>
  <link name="lower">
    <visual><geometry><mesh filename="package://meshes/missing.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.1"/><geometry><box size="0.05 0.05 0.2"/></geometry></collision>
  </link>
  <link name="hand"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="upper"/><child link="lower"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="tip" type="fixed"><parent link="lower"/><child link="hand"/><origin xyz="0 0 0.2"/></joint>
</robot>
"""


def test_visual_geometry_where_readable_else_collision(tmp_path):
    (tmp_path / "two.urdf").write_text(_URDF)
    arm = pl.robots.from_urdf(tmp_path / "two.urdf", tip="hand")
    traj = pl.Trajectory(np.linspace(0, 1, 5), np.linspace([0, 0], [1, 0.5], 5), arm=arm)
    page = view.show(traj, arm, fps=4, urdf=tmp_path / "two.urdf")
    assert page.geometry == "visual+collision"
    items = {item["name"]: item for item in _decode(page.html)[0]["items"]}
    assert items["upper"]["dims"] == [0.04, 0.3] and items["upper"]["color"] == [1, 0, 0, 1]  # its visual
    assert items["lower"]["kind"] == "box" and items["lower"]["joint"] == 2  # the missing mesh: collision
    assert items["base"]["joint"] == 0
    collision_only = view.show(traj, arm, fps=4, urdf=tmp_path / "two.urdf", visual=False)
    assert collision_only.geometry == "collision"
    assert _decode(collision_only.html)[0]["items"][1]["dims"] == [0.05, 0.3]


def test_bad_input_is_refused(panda, monkeypatch):
    traj = _motion(panda)
    with pytest.raises(pl.InvalidInput, match="7 joints"):
        view.show(pl.Trajectory(traj.t, traj.q[:, :3]), panda)
    with pytest.raises(pl.InvalidInput, match="fps"):
        view.show(traj, panda, fps=0)
    with pytest.raises(pl.InvalidInput, match="Scene"):
        view.show(traj, panda, scene="bookshelf")
    with pytest.raises(pl.InvalidInput, match="Arm"):
        view.show(traj, "panda")
    monkeypatch.setattr("planner.view.page.MAX_PAGE_BYTES", 100_000)
    with pytest.raises(pl.InvalidInput, match="budget"):
        view.show(traj, panda)


def test_cli_view_writes_the_page(tmp_path, capsys, panda):
    from planner.cli import main

    _motion(panda).save(tmp_path / "t.npz")
    argv = ["view", str(tmp_path / "t.npz"), "--robot", str(DATA / "panda.urdf"), "--tip", "panda_hand"]
    assert main([*argv, "--scene", str(SCENE), "--html", str(tmp_path / "v.html")]) == 0
    assert "MB" in capsys.readouterr().out
    assert (tmp_path / "v.html").read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert main([*argv, "--tip", "nowhere", "--html", str(tmp_path / "w.html")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "w.html").exists()
    fifo = tmp_path / "scene.yaml"  # held out: the scene reader blocked on it for ever
    os.mkfifo(fifo)
    for scene in (fifo, tmp_path):
        assert main([*argv, "--scene", str(scene), "--html", str(tmp_path / "w.html")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [
            f"planner: error: --scene {scene}: not a regular file (a folder, a device, a FIFO or a socket)"
        ]
    assert not (tmp_path / "w.html").exists()


def test_a_urdf_arm_is_drawn_without_fitting_its_collision_proxy(monkeypatch):
    """The UR10 (example-robot-data): its page is drawn from the exact shapes, no proxy fitted.

    The view read ``arm.geometry``, which fits the sphere proxy (192 s of a first view of
    panda_collision.urdf on a loaded machine, before the fit was cached) only to draw the links
    without a readable visual. The links drawn from collision shapes are those of the full
    geometry, shape for shape, and the arm's own geometry is left unread.
    """
    from conftest import robot_urdf

    path = robot_urdf("ur_description/urdf/ur10_robot.urdf")
    arm = pl.robots.from_urdf(path, tip="tool0")
    traj = _motion(arm, duration=1.0)

    def refuse(*args, **kwargs):
        raise AssertionError("a proxy was fitted to draw the arm")

    with monkeypatch.context() as patch:
        patch.setattr("planner.collision.proxy.fit_proxy", refuse)
        page = view.show(traj, arm, fps=10, visual=False)
    assert page.geometry == "collision" and "_geometry" not in arm.__dict__
    items = _decode(page.html)[0]["items"]
    full = pl.robots.from_urdf(path, tip="tool0").geometry  # with its proxy, fitted (or cached)
    expected = [(b.name, b.joint, s.kind) for b in full.bodies for s in b.shapes]
    assert [(i["name"], i["joint"], i["kind"]) for i in items] == expected


def test_unreadable_collision_meshes_leave_the_visuals_drawn(tmp_path):
    """The UR10 with its visual meshes found and its collision meshes not: the page, not an error.

    The view read the whole collision geometry first and refused the arm when one mesh was
    missing, although every link but ``ee_link`` (a collision box, no visual) has a readable
    visual. The page draws the visuals and names the link it could not draw.
    """
    from conftest import robot_urdf

    original = Path(robot_urdf("ur_description/urdf/ur10_robot.urdf"))
    robots = original.parents[2]  # .../example-robot-data/robots
    text = original.read_text()
    text = re.sub(
        r"(<visual>.*?)package://example-robot-data/robots/", rf"\g<1>{robots.as_posix()}/", text, flags=re.S
    )
    text = text.replace(
        "package://example-robot-data/robots/ur_description/meshes/ur10/collision/", "package://gone/"
    )
    (tmp_path / "ur10.urdf").write_text(text)
    arm = pl.robots.from_urdf(tmp_path / "ur10.urdf", tip="tool0")
    with pytest.raises(pl.InvalidInput, match="not found"):
        arm.geometry  # noqa: B018 - the collision meshes cannot be read
    page = view.show(_motion(arm, duration=1.0), arm, fps=10)
    assert page.geometry == "visual (not drawn, their collision meshes unreadable: ee_link)"
    names = {item["name"] for item in _decode(page.html)[0]["items"]}
    assert names == {
        f"{link}_link"
        for link in ("base", "shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3")
    }
    with pytest.raises(pl.InvalidInput, match="not found"):
        view.show(_motion(arm, duration=1.0), arm, fps=10, visual=False)  # nothing to draw it with


def test_a_capsule_arm_is_drawn_with_its_capsules():
    """ARMAR's geometry is capsules (no URDF): drawn from them, one item per capsule body shape."""
    arm = pl.robots.armar7()
    page = view.show(_motion(arm, duration=1.0), arm, fps=5)
    assert page.geometry == "collision"
    items = _decode(page.html)[0]["items"]
    expected = [(b.name, b.joint) for b in arm.geometry.bodies for _ in b.shapes]
    assert [(i["name"], i["joint"]) for i in items] == expected
