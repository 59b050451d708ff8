"""The 3-D view in a real browser: it draws, the slider moves the arm and a grasped object, offline.

Headless chromium driven by playwright: the one ``PLANNER_TEST_CHROMIUM`` names (``.ci/run``
installs Debian's with apt-get, or else playwright's own, and names it), else Debian's on the
PATH. Where there is no browser or no playwright the tests skip with the reason. Independent
truths: the screenshots' pixels (a blank or unchanged picture fails), the arm's own FK for the
world matrix the page gives the hand and the grasped object, the browser's record of every
request it made.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from test_view_grasp import pick_place_motion

import planner as pl
from planner import view
from planner.problems import load

DATA = Path(__file__).parent / "data" / "mbm" / "panda"
PICK = Path(__file__).parents[1] / "problems" / "panda_pick_place.toml"
SCENE = DATA / "problems" / "bookshelf_small_panda" / "scene0001.yaml"
CHROMIUM = (
    os.environ.get("PLANNER_TEST_CHROMIUM")
    or shutil.which("chromium")
    or shutil.which("chromium-browser")
    or "/usr/bin/chromium"
)
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # WebGL on the CPU (SwiftShader)
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

sync_api = pytest.importorskip(
    "playwright.sync_api", reason="playwright is not installed (pip install '.[view]')"
)
if not os.path.isfile(CHROMIUM):
    pytest.skip(
        f"no chromium browser at {CHROMIUM} (apt-get install chromium, or python -m playwright install"
        " chromium and PLANNER_TEST_CHROMIUM=its path)",
        allow_module_level=True,
    )

Image = pytest.importorskip("PIL.Image")


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),  # a new, empty --user-data-dir
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 900, "height": 600},
        )
        yield context
        context.close()


@pytest.fixture(scope="module")
def panda():
    return pl.robots.from_urdf(DATA / "panda.urdf", tip="panda_hand")


def _motion(arm) -> pl.Trajectory:
    """A rest-to-rest motion across the joint ranges (1.5 s)."""
    t = np.linspace(0.0, 1.5, 31)
    s = t / 1.5
    blend = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    a, b = arm.lower + 0.25 * (arm.upper - arm.lower), arm.lower + 0.75 * (arm.upper - arm.lower)
    return pl.Trajectory(t, a + blend * (b - a), arm=arm)


def _open(browser, url: str):
    page = browser.new_page()
    requests: list[str] = []
    errors: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    return page, requests, errors


def _wait(frame) -> None:
    frame.wait_for_function(
        "window.plannerView && (window.plannerView.ready || window.plannerView.error)", timeout=90_000
    )
    assert frame.evaluate("window.plannerView.error || ''") == ""


#: Press Play, then Pause as soon as the motion has moved (in the page: the machine's load cannot
#: let the motion reach its end in between).
_PLAY_THEN_PAUSE = """() => new Promise((resolve) => {
  const button = document.getElementById("play");
  button.click();
  const check = () => {
    const f = window.plannerView.frame();
    if (f > 0) { button.click(); resolve(f); } else requestAnimationFrame(check);
  };
  requestAnimationFrame(check);
})"""


def _pixels(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"), dtype=float)


def test_the_page_draws_and_the_slider_moves_the_arm(browser, panda, tmp_path):
    traj = _motion(panda)
    scene = pl.collision.Scene.from_moveit(SCENE)
    shown = view.write_html(traj, panda, tmp_path / "motion.html", scene=scene, fps=20, min_clearance=0.0123)
    page, requests, errors = _open(browser, (tmp_path / "motion.html").as_uri())
    _wait(page)
    page.wait_for_timeout(300)  # a requestAnimationFrame or two
    assert "12.30 mm" in page.text_content("#clearance")
    page.screenshot(path=tmp_path / "frame0.png")
    first = _pixels(tmp_path / "frame0.png")
    assert first.std() > 10.0  # not blank: a drawn scene, not one background colour
    box0 = page.evaluate("window.plannerView.armBox()")

    slider = page.locator("#slider").bounding_box()
    y = slider["y"] + slider["height"] / 2
    page.mouse.move(slider["x"] + 6, y)  # the thumb at frame 0
    page.mouse.down()
    page.mouse.move(slider["x"] + 0.75 * slider["width"], y, steps=8)
    page.mouse.up()
    page.wait_for_timeout(300)
    frame = page.evaluate("window.plannerView.frame()")
    assert 0.6 * (shown.frames - 1) <= frame <= 0.9 * (shown.frames - 1)
    assert page.text_content("#time").startswith(f"t = {frame / (shown.frames - 1) * 1.5:.3f}")
    page.screenshot(path=tmp_path / "frame1.png")
    second = _pixels(tmp_path / "frame1.png")
    box1 = page.evaluate("window.plannerView.armBox()")

    changed = np.max(np.abs(second - first), axis=2) > 24
    arm = np.zeros_like(changed)
    for b in (box0, box1):
        arm[
            max(0, int(b["top"]) - 3) : int(b["bottom"]) + 4, max(0, int(b["left"]) - 3) : int(b["right"]) + 4
        ] = True
    overlays = np.zeros_like(changed)
    for selector in ("#bar", "#info"):
        r = page.locator(selector).bounding_box()
        overlays[int(r["y"]) : int(r["y"] + r["height"]) + 1, int(r["x"]) : int(r["x"] + r["width"]) + 1] = (
            True
        )
    assert changed[arm & ~overlays].mean() > 0.05  # the arm moved in its region
    assert changed[~arm & ~overlays].mean() < 1e-3  # and nothing else did

    # the hand's world matrix is the FK of the configuration at that frame
    items = page.evaluate("window.plannerView.items")
    hand = next(i for i, item in enumerate(items) if item["name"] == "panda_hand")
    drawn = np.array(page.evaluate(f"window.plannerView.itemMatrix({hand})")).reshape(4, 4).T  # column-major
    q = traj.at(np.linspace(0.0, 1.5, shown.frames)[frame])[0]
    body = panda.geometry.bodies[panda.geometry.body_index("panda_hand")]
    expected = panda.fk(q) @ np.linalg.inv(panda.tip_placement) @ body.shapes[0].pose
    np.testing.assert_allclose(drawn, expected, atol=2e-5)

    # play and pause
    page.evaluate("window.plannerView.setFrame(0)")
    paused = page.evaluate(_PLAY_THEN_PAUSE)
    assert 0 < paused < shown.frames - 1
    assert page.text_content("#play") == "Play"
    page.wait_for_timeout(300)
    assert page.evaluate("window.plannerView.frame()") == paused
    assert errors == []
    assert all(url.startswith(("file:", "blob:", "data:")) for url in requests), requests
    page.close()


def test_the_notebook_iframe_draws(browser, panda, tmp_path):
    shown = view.show(_motion(panda), panda, fps=10)
    (tmp_path / "notebook.html").write_text(f"<!DOCTYPE html><html><body>{shown._repr_html_()}</body></html>")
    page, requests, errors = _open(browser, (tmp_path / "notebook.html").as_uri())
    inner = page.frame_locator("iframe")
    inner.locator("#slider").wait_for()
    _wait(page.frames[1])
    page.wait_for_timeout(300)
    page.screenshot(path=tmp_path / "notebook.png")
    pixels = _pixels(tmp_path / "notebook.png")
    assert pixels[:500].std() > 10.0  # the iframe (520 px high) holds a drawing
    assert errors == []
    assert all(url.startswith(("file:", "blob:", "data:", "about:")) for url in requests), requests
    page.close()


def test_an_upright_arm_is_in_view_over_the_whole_motion(browser, panda, tmp_path):
    """The Panda stretched upright (joint 4 at its upper limit, 1.1 m tall) turning about joint 1.

    Held out: the camera stood at 0.8 of the distance that fits the motion's bounding sphere into
    the view, and the page showed neither the hand nor the base (the arm's projected box from
    y = −63 to 637 px on a 600 px page). Now its box, at the first frame and the last, lies within
    the page above the play bar.
    """
    t = np.linspace(0.0, 1.0, 11)
    a = np.array([0.0, 0.0, 0.0, -0.0698, 0.0, 0.0, 0.0])
    b = a + np.array([1.0, 0, 0, 0, 0, 0, 0])
    traj = pl.Trajectory(t, a + t[:, None] * (b - a), arm=panda)
    shown = view.write_html(traj, panda, tmp_path / "upright.html", fps=10)
    page, _, _ = _open(browser, (tmp_path / "upright.html").as_uri())
    _wait(page)
    width, height = page.viewport_size["width"], page.viewport_size["height"]
    bar = page.locator("#bar").bounding_box()
    for frame in (0, shown.frames - 1):
        page.evaluate(f"window.plannerView.setFrame({frame})")
        box = page.evaluate("window.plannerView.armBox()")
        assert 0 <= box["left"] < box["right"] <= width, (frame, box)
        assert 0 <= box["top"] < box["bottom"] <= min(height, bar["y"]), (frame, box)
    page.close()


def test_a_problem_files_scene_page_from_the_command_draws_offline(browser, panda, tmp_path, capsys):
    """``planner view --scene problems/panda_pick_place.toml`` (held22c): the table, the can, the arm."""
    from planner.cli import main

    pick_place_motion(panda, load(PICK)).save(tmp_path / "t.npz")
    argv = ["view", str(tmp_path / "t.npz"), "--robot", str(DATA / "panda.urdf"), "--tip", "panda_hand"]
    assert main([*argv, "--scene", str(PICK), "--fps", "20", "--html", str(tmp_path / "pick.html")]) == 0
    capsys.readouterr()
    page, requests, errors = _open(browser, (tmp_path / "pick.html").as_uri())
    _wait(page)
    page.wait_for_timeout(300)
    items = page.evaluate("window.plannerView.items")
    assert {"table_top", "Object4"} <= {item["name"] for item in items if item["joint"] == -1}
    assert [item["name"] for item in items if item["joint"] == panda.n + 1] == ["Can1"]  # carried
    page.screenshot(path=tmp_path / "pick.png")
    assert _pixels(tmp_path / "pick.png").std() > 10.0
    box = page.evaluate("window.plannerView.armBox()")
    assert 0 <= box["left"] < box["right"] <= 900 and 0 <= box["top"] < box["bottom"] <= 600
    assert errors == []
    assert all(url.startswith(("file:", "blob:", "data:")) for url in requests), requests
    page.close()


#: Move the slider to a frame as a user does (its value, then its ``input`` event).
_SLIDE = """(f) => {
  const slider = document.getElementById("slider");
  slider.value = String(f);
  slider.dispatchEvent(new Event("input"));
}"""


def _blue(pixels: np.ndarray, box: dict) -> int:
    """Pixels of the grasped object's colour (GRASP_COLOR, a saturated blue) inside a screen box."""
    top, left = max(0, int(box["top"]) - 2), max(0, int(box["left"]) - 2)
    region = pixels[top : int(box["bottom"]) + 3, left : int(box["right"]) + 3]
    r, g, b = region[..., 0], region[..., 1], region[..., 2]
    return int(np.count_nonzero((b > r + 60) & (b > g + 40)))


def test_the_grasped_object_stands_at_the_pick_rides_in_the_hand_and_stays_at_the_place(
    browser, panda, tmp_path
):
    """Held out (issue 22, item 4): the can of ``panda_pick_place`` stayed where it stood.

    Independent truths: the arm's FK of ``traj.at(t)`` at the frame's time for the can's world
    matrix in the page (three.js's own product of the frames it was given), the problem's pick
    and place poses, and the screenshots' pixels of the can's blue in its projected box. The
    scene is left out of this page so that the only blue is the can's.
    """
    problem = load(PICK)
    grasp = problem.task.grasp
    traj = pick_place_motion(panda, problem)
    shown = view.write_html(traj, panda, tmp_path / "grasp.html", grasp=grasp, fps=10)
    assert shown.size <= view.MAX_PAGE_BYTES
    F = shown.frames
    times = np.linspace(0.0, traj.duration, F)
    page, requests, errors = _open(browser, (tmp_path / "grasp.html").as_uri())
    _wait(page)
    items = page.evaluate("window.plannerView.items")
    (can,) = [i for i, item in enumerate(items) if item["joint"] == panda.n + 1]
    assert items[can]["name"] == "Can1"
    S = grasp.shapes[0].pose
    shots, boxes = {}, {}
    for label, when, pose in (
        ("before", 2.0, lambda f: grasp.pick),
        ("between", 6.0, lambda f: panda.fk(traj.at(times[f])[0])),
        ("after", 9.0, lambda f: grasp.place),
    ):
        f = int(np.argmin(np.abs(times - when)))
        page.evaluate(_SLIDE, f)
        page.wait_for_timeout(200)
        assert page.evaluate("window.plannerView.frame()") == f
        drawn = np.array(page.evaluate(f"window.plannerView.itemMatrix({can})")).reshape(4, 4).T
        np.testing.assert_allclose(drawn, pose(f) @ S, atol=1e-6)
        page.screenshot(path=tmp_path / f"{label}.png")
        shots[label], boxes[label] = (
            _pixels(tmp_path / f"{label}.png"),
            page.evaluate(f"window.plannerView.itemBox({can})"),
        )
    # the can is seen where it is drawn, and gone from where it was
    assert _blue(shots["before"], boxes["before"]) > 50
    assert _blue(shots["between"], boxes["between"]) > 50
    assert _blue(shots["after"], boxes["after"]) > 50
    assert _blue(shots["after"], boxes["before"]) < 5  # the pick, after the place: the can left it
    assert _blue(shots["before"], boxes["after"]) < 5  # the place, before the pick: not there yet
    changed = np.max(np.abs(shots["after"] - shots["before"]), axis=2) > 24
    b = boxes["before"]
    assert changed[int(b["top"]) : int(b["bottom"]) + 1, int(b["left"]) : int(b["right"]) + 1].mean() > 0.2
    assert errors == []
    assert all(url.startswith(("file:", "blob:", "data:")) for url in requests), requests
    page.close()
