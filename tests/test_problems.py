"""Problem files: the shipped suite loads, and every kind of mistake is reported.

A mistake is reported with the file, the key and what was expected.
"""

from __future__ import annotations

import fnmatch
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import HOAP2_REACH
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import planner as pl
from planner.problems import files

BASE = (
    """
name = "t"
"""
    + HOAP2_REACH
    + """[vite]
steps = 300
[[controller]]
name = "hybrid-jla"
[limits]
v_max = 3.0
a_max = 20.0
"""
)


def write(tmp_path, text, name="p.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def test_shipped_suite_covers_the_issue():
    names = pl.problems.shipped()
    assert len(names) >= 8
    problems = [pl.problems.load(n) for n in names if n not in pl.problems.suite.missing_packages()]
    kinds = {p.robot["kind"] for p in problems}
    assert {"armar7", "hoap2", "urdf", "iiwa14"} <= kinds
    assert any(p.switches for p in problems)
    assert any(p.follow_poses is not None for p in problems)
    assert any(c.kind == "humanlike" for p in problems for c in p.controllers)
    for p in problems:
        assert p.arm.within_limits(p.q0)
        assert p.expect, f"{p.name} has no expectations"
        for row in p.expect:
            known = {"optimal", "optimal-retimed", "retimed", "planned"}
            assert row in {c.name for c in p.controllers} | known


def test_base_problem_loads(tmp_path):
    p = pl.problems.load(write(tmp_path, BASE))
    assert p.name == "t" and p.arm.n == 4
    np.testing.assert_allclose(p.q0, np.radians([10, 15, 0, 30]))
    np.testing.assert_allclose(p.final_position, [0.14, 0.03, -0.03])
    np.testing.assert_array_equal(p.v_max, [3.0] * 4)
    assert [c.name for c in p.controllers] == ["hybrid-jla"]
    assert p.controllers[0].mode == "hybrid-jla"


def test_rpy_matches_scipy_extrinsic_xyz(tmp_path):
    rng = np.random.default_rng(4)
    for rpy in rng.uniform(-170, 170, size=(20, 3)):
        truth = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
        np.testing.assert_allclose(files._rpy(rpy), truth, atol=1e-12)


def test_follow_path_is_piecewise_minimum_jerk(tmp_path):
    text = """
    [robot]
    kind = "armar7"
    [start]
    q_deg = [20.0, 40.0, -60.0, 90.0, 120.0, 0.0, 0.0]
    [follow]
    waypoints = [[0.0323, 0.2246, -0.4582], [0.10, 0.30, -0.40], [0.05, 0.35, -0.30]]
    rpy_deg = [179.21, 41.56, 158.07]
    segment_time = 1.0
    dt = 0.05
    [[controller]]
    name = "ik"
    kind = "follow"
    """
    p = pl.problems.load(write(tmp_path, text))
    P = p.follow_poses[:, :3, 3]
    assert p.follow_dt == pytest.approx(0.05)
    assert len(P) == 41  # two segments of 20 samples, plus the last waypoint
    np.testing.assert_allclose(
        P[[0, 20, 40]], [[0.0323, 0.2246, -0.4582], [0.10, 0.30, -0.40], [0.05, 0.35, -0.30]]
    )
    # midway through a segment s(1/2) = 1/2; at τ = 1/4, s = 10/64 − 15/256 + 6/1024
    np.testing.assert_allclose(P[10], (P[0] + P[20]) / 2, atol=1e-12)
    s = 10 / 64 - 15 / 256 + 6 / 1024
    np.testing.assert_allclose(P[5], P[0] + s * (P[20] - P[0]), atol=1e-12)
    R = Rotation.from_euler("xyz", [179.21, 41.56, 158.07], degrees=True).as_matrix()
    np.testing.assert_allclose(p.follow_poses[:, :3, :3], np.broadcast_to(R, (41, 3, 3)), atol=1e-12)


def test_reach_radius_bounds_dense_samples():
    rng = np.random.default_rng(0)
    for arm in (pl.robots.hoap2(), pl.robots.armar7(), pl.robots.from_urdf(
        os.path.join(pl.problems.shipped_dir(), "arm4.urdf"), tip="tool")):  # fmt: skip
        Q = arm.lower + rng.random((4000, arm.n)) * (arm.upper - arm.lower)
        d = np.linalg.norm(arm.fk_batch(Q)[:, :3, 3] - files._first_joint_origin(arm), axis=1)
        radius = files._reach_radius(arm)
        assert d.max() <= radius + 1e-12
    # HOAP-2: the straight arm (q = 0) attains l_u + l_f exactly
    assert files._reach_radius(pl.robots.hoap2()) == pytest.approx(0.23)


BAD = [
    # (replace this, with that, the key named, a phrase of the message)
    ('name = "t"', 'name = "t"\ncolour = "red"', "colour", "unknown key"),
    ("position = [0.14, 0.03, -0.03]", "position = [0.14, 0.03]", "target.position", "a list of 3 numbers"),
    ("position = [0.14, 0.03, -0.03]", 'position = "here"', "target.position", "a list of 3 numbers"),
    (
        "position = [0.14, 0.03, -0.03]",
        "position = [0.14, 0.03, -0.03]\nspeed = 1",
        "target.speed",
        "unknown key",
    ),
    ("q_deg = [10.0, 15.0, 0.0, 30.0]", "q_deg = [10.0, 15.0, 0.0]", "start.q_deg", "a list of 4 numbers"),
    (
        "q_deg = [10.0, 15.0, 0.0, 30.0]",
        "q_deg = [10.0, 15.0, 0.0, 300.0]",
        "start.q_deg",
        "outside the joint limits of hoap2: joint 4",
    ),
    (
        "q_deg = [10.0, 15.0, 0.0, 30.0]",
        "q_deg = [10.0, 15.0, 0.0, 30.0]\nq = [0, 0, 0, 0]",
        "start.q",
        "not both",
    ),
    ('kind = "hoap2"', 'kind = "puma"', "robot.kind", "one of 'armar7'"),
    ('kind = "hoap2"', 'kind = "hoap2"\nparams = { l_x = 0.1 }', "robot.params.l_x", "unknown parameter"),
    (
        'kind = "hoap2"',
        'kind = "hoap2"\nparams = { l_u = -0.1 }',
        "robot.params",
        "l_u [m]: expected a number",
    ),
    ('kind = "hoap2"', 'kind = "hoap2"\nparams = { l_u = "long" }', "robot.params.l_u", "a finite number"),
    (
        'kind = "hoap2"',
        'kind = "hoap2"\nparams = { upper_deg = [150, 95, "90", 115] }',
        "robot.params.upper_deg",
        "a list of numbers",
    ),
    ('name = "t"', 'name = "../t"', "name", "a name of 1 to 64 characters"),
    ('name = "hybrid-jla"', 'name = "a b"\nmode = "joint"', "controller[0].name", "a name of"),
    ('name = "t"', 'name = "t"\ndescription = "two\\nlines"', "description", "one line"),
    ("steps = 300", "steps = 100001", "vite.steps", "≤ 100000"),
    ("steps = 300", "steps = 9", "vite.steps", "≥ 10"),
    ("steps = 300", "steps = 300\ndt = 20.0", "vite.dt", "≤ 10"),
    ("steps = 300", "steps = 300\nw_theta = 0.0", "vite.w_theta", "> 0"),
    ("steps = 300", "steps = 300\nalpha = 1e400", "vite.alpha", "got inf"),
    (
        'name = "hybrid-jla"',
        'name = "hybrid-jla"\nsolver = "osqp"',
        "controller[0].solver",
        "projection = 'qp'",
    ),
    ("position = [0.14, 0.03, -0.03]", "position = [0.14, 0.03, nan]", "target.position", "finite"),
    ("a_max = 20.0", "a_max = 1e5", "limits.a_max", "≤ 10000"),
    ('kind = "hoap2"', 'kind = "urdf"\nfile = "none.urdf"\ntip = "tool"', "robot.file", "URDF not found"),
    ("steps = 300", "steps = 1.5", "vite.steps", "an integer"),
    ("steps = 300", "steps = 300\nalpha = -0.1", "vite.alpha", "> 0"),
    ("steps = 300", 'steps = 300\nprojection = "lp"', "vite.projection", "one of"),
    ('name = "hybrid-jla"', 'name = "optimal"', "controller[0].name", "reserved"),
    ('name = "hybrid-jla"', 'name = "fast"', "controller[0].mode", "missing"),
    (
        'name = "hybrid-jla"',
        'name = "hybrid-jla"\nkind = "follow"',
        "controller[0].kind",
        "needs the closed-form IK",
    ),
    ('name = "hybrid-jla"', 'name = "h"\nkind = "humanlike"', "controller[0].kind", "armar7"),
    (
        'name = "hybrid-jla"',
        'name = "hybrid-jla"\nprojection = "qp"\nsolver = "bogus"',
        "controller[0]",
        "unknown QP solver",
    ),
    ('name = "hybrid-jla"', 'name = "hybrid-jla"\nalpha = 2.0', "controller[0]", "alpha: expected a"),
    ("a_max = 20.0", "", "limits.a_max", "both"),
    ("v_max = 3.0", "v_max = [3.0, 3.0]", "limits.v_max", "a list of 4 numbers"),
    ("v_max = 3.0", "v_max = 0.0", "limits.v_max", "≥ 0.001"),
    ("steps = 300", 'steps = 300\ngo = "ramp"', "vite.go", "one of 'step', 'smooth'"),
    ("steps = 300", 'steps = 300\ngo = "smooth"\ngo_time = 0.0', "vite.go_time", "> 0"),
    ('name = "hybrid-jla"', 'name = "hybrid-jla"\ngo = 1', "controller[0].go", "a string"),
    ('name = "hybrid-jla"', 'name = "hybrid-jla"\ngo_time = 0.5', "controller[0]", "go='step' has none"),
]


@pytest.mark.parametrize(("old", "new", "key", "phrase"), BAD)
def test_malformed_file_names_file_key_and_expectation(tmp_path, old, new, key, phrase):
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(pl.ProblemFileError) as info:
        pl.problems.load(path)
    msg = str(info.value)
    assert msg.startswith(path), msg
    assert f"'{key}" in msg, msg
    assert phrase in msg, msg
    assert info.value.path == path
    assert isinstance(info.value, pl.InvalidInput)


@pytest.mark.parametrize(
    ("extra", "key", "phrase"),
    [
        ("[[switch]]\nstep = 500\nposition = [0.12, -0.06, 0.02]\n", "switch", "beyond the horizon"),
        (
            "[[switch]]\nstep = 50\nposition = [0.12, -0.06, 0.02]\nrpy_deg = [0, 0, 0]\n",
            "switch[0].position",
            "same kind",
        ),
        ("[[perturbation]]\nstep = 50\ndq = [0.1]\n", "perturbation[0].dq", "a list of 4 numbers"),
        ("[expect.fast]\nconverged = true\n", "expect.fast", "no such row"),
        ("[expect.hybrid-jla]\ngap = 0.5\n", "expect.hybrid-jla.gap_tol", "go together"),
        ("[expect.hybrid-jla]\nconverged = 1\n", "expect.hybrid-jla.converged", "true or false"),
        ("[expect.hybrid-jla]\nconverge = true\n", "expect.hybrid-jla.converge", "unknown key"),
        ("[optimizer]\ncost = 'energy'\n", "optimizer.cost", "one of 'hand', 'joint'"),
        ("[optimizer]\nknots = 1001\n", "optimizer.knots", "≤ 1000"),
        ("[optimizer]\nduration = 1e5\n", "optimizer.duration", "≤ 10000"),
        ("[optimizer]\nduration = 3000.0\n", "optimizer.duration", "beyond the cap of 200000"),
        (
            "[[perturbation]]\nstep = 50\ndq = [7.0, 0, 0, 0]\n",
            "perturbation[0].dq",
            "larger than the joint's range",
        ),
        ("[[perturbation]]\nstep = 300\ndq = [0.1, 0, 0, 0]\n", "perturbation[0].step", "beyond the horizon"),
        ("[optimizer]\nreference = 'joint'\n", "optimizer.reference", "one of hybrid-jla"),
        ("[follow]\nwaypoints = [[0, 0, 0]]\n", "target", "not both"),
    ],
)
def test_malformed_sections(tmp_path, extra, key, phrase):
    path = write(tmp_path, BASE + extra)
    with pytest.raises(pl.ProblemFileError) as info:
        pl.problems.load(path)
    msg = str(info.value)
    assert msg.startswith(path) and f"'{key}" in msg and phrase in msg, msg


def test_bad_toml_and_missing_file(tmp_path):
    path = write(tmp_path, BASE.replace("[start]", "[start"))
    with pytest.raises(pl.ProblemFileError, match="not valid TOML"):
        pl.problems.load(path)
    with pytest.raises(pl.ProblemFileError, match="no such problem file.*shipped: "):
        pl.problems.load(str(tmp_path / "absent.toml"))
    with pytest.raises(pl.ProblemFileError, match="missing \\(required\\)"):
        pl.problems.load(write(tmp_path, BASE.replace("[target]\nposition = [0.14, 0.03, -0.03]\n", "")))


def test_unreachable_targets_name_the_key(tmp_path):
    far = write(tmp_path, BASE.replace("[0.14, 0.03, -0.03]", "[0.5, 0.0, 0.0]"))
    with pytest.raises(pl.Unreachable, match=r"key 'target'.*out of reach of hoap2 \(distance 0.5 m"):
        pl.problems.load(far)
    switch = write(tmp_path, BASE + "[[switch]]\nstep = 50\nposition = [0.0, 0.0, 0.4]\n")
    with pytest.raises(pl.Unreachable, match=r"key 'switch\[0\]'"):
        pl.problems.load(switch)
    # inside the length bound but only reachable outside the limits: HOAP-2 cannot put its
    # hand straight up and behind the torso (SFE ≤ 150°, SAA ≥ −5°)
    behind = write(tmp_path, BASE.replace("[0.14, 0.03, -0.03]", "[-0.1, 0.15, 0.1]"))
    with pytest.raises(pl.Unreachable, match=r"key 'target'"):
        pl.problems.load(behind)


def test_shipped_names_resolve_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for spelling in ("hoap2_central_reach", "hoap2_central_reach.toml", "problems/hoap2_central_reach.toml"):
        p = pl.problems.load(spelling)
        assert p.name == "hoap2_central_reach"
        assert os.path.isfile(p.path)
    with pytest.raises(pl.ProblemFileError, match="no shipped problem"):
        pl.problems.load("elsewhere/hoap2_central_reach.toml")


def test_every_shipped_file_is_package_data():
    """The package-data patterns of ``pyproject.toml`` cover every file of problems/.

    So a plain ``pip install .`` ships them; and the package's data folder is that directory.
    """
    root = Path(__file__).resolve().parent.parent
    config = files.tomllib.loads((root / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["planner.problems"]
    names = sorted(p.name for p in (root / "problems").iterdir() if p.is_file())
    assert names, "problems/ is empty"
    for name in names:
        assert any(fnmatch.fnmatch(f"data/{name}", pat) for pat in patterns), f"{name} would not be installed"
    data = Path(pl.problems.__file__).resolve().parent / "data"
    assert data.resolve() == (root / "problems").resolve()


def test_go_signal_keys_reach_the_controllers(tmp_path):
    """[vite] go/go_time are inherited; a controller that sets go = "step" drops the shared go_time.

    The step has none; rollouts record what they ran.
    """
    text = BASE.replace("steps = 300", 'steps = 300\ngo = "smooth"\ngo_time = 0.4').replace(
        '[[controller]]\nname = "hybrid-jla"',
        '[[controller]]\nname = "hybrid-jla"\n[[controller]]\nname = "paper"\nmode = "hybrid-jla"'
        '\ngo = "step"\n[[controller]]\nname = "quick"\nmode = "joint"\ngo_time = 0.2',
    )
    p = pl.problems.load(write(tmp_path, text))
    opts = {c.name: c.options for c in p.controllers}
    assert opts == {
        "hybrid-jla": {"go": "smooth", "go_time": 0.4},
        "paper": {"go": "step"},
        "quick": {"go": "smooth", "go_time": 0.2},
    }
    res = pl.problems.run(p, baseline=False, gaps=False)
    assert [res.rows[n].traj.info["go_time"] for n in ("hybrid-jla", "paper", "quick")] == [0.4, None, 0.2]
    assert res.rows["paper"].traj.info["go"] == "step"


def test_shipped_reach_problems_have_smooth_rows_beside_the_step():
    for name in pl.problems.shipped():
        if name in pl.problems.suite.missing_packages():
            continue
        p = pl.problems.load(name)
        vite = {c.name: c for c in p.controllers if c.kind == "vite"}
        for c in vite.values():
            if c.options.get("go", "step") == "step":
                twin = vite.get(f"{c.name}-smooth")
                assert twin is not None, f"{name}: {c.name} has no -smooth twin"
                assert twin.mode == c.mode and twin.options == {**c.options, "go": "smooth", "go_time": 0.5}
                assert f"{c.name}-smooth" in p.expect and "gap" in p.expect[f"{c.name}-smooth"]


@settings(derandomize=True, deadline=None, max_examples=25)
@given(
    joint=st.integers(0, 3),
    side=st.sampled_from([-1.0, 1.0]),
    excess=st.floats(1e-3, 1e5),
    degrees=st.booleans(),
)
def test_a_start_outside_the_limits_names_its_key_joint_and_value(
    tmp_path_factory, joint, side, excess, degrees
):
    """The message names the key the file gives (q or q_deg), the joint and its value in that unit.

    The truth: HOAP-2's own limits, the value written into the file.
    """
    arm = pl.robots.hoap2()
    q = 0.5 * (arm.lower + arm.upper)
    q[joint] = (arm.upper[joint] if side > 0 else arm.lower[joint]) + side * excess * (
        np.pi / 180.0 if degrees else 1.0
    )
    key, shown = ("q_deg", np.degrees(q)) if degrees else ("q", q)
    path = tmp_path_factory.mktemp("start") / "s.toml"
    path.write_text(
        f'name = "s"\n[robot]\nkind = "hoap2"\n[start]\n{key} = {[float(x) for x in shown]}\n'
        "[target]\nposition = [0.14, 0.03, -0.03]\n"
    )
    with pytest.raises(pl.ProblemFileError) as err:
        pl.problems.load(str(path))
    text = str(err.value)
    assert text.startswith(f"{path}: key 'start.{key}': start configuration is outside the joint limits"), (
        text
    )
    assert f"joint {joint + 1} ({arm.joint_names[joint]}) at {pl._checks.fmt(shown[joint])}" in text, text
