"""The ``planner`` command: list, run, compare, and its errors.

An error is one line, exit 2 / 1, nothing written.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import HOAP2_REACH

import planner as pl
from planner.cli import Progress, main

SMALL = (
    """
name = "small"
description = "a short HOAP-2 reach"
"""
    + HOAP2_REACH
    + """[vite]
steps = 400
[[controller]]
name = "joint"
[[controller]]
name = "hybrid-jla"
[limits]
v_max = 3.0
a_max = 20.0
[optimizer]
knots = 12
"""
)


def write(tmp_path, text, name="small.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def cli(*args, cwd=None):
    """Run ``python -m planner.cli`` in a fresh process (exit code, stdout, stderr)."""
    proc = subprocess.run(
        [sys.executable, "-m", "planner.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )
    return proc.returncode, proc.stdout, proc.stderr


def test_list_names_every_shipped_problem(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in pl.problems.shipped():
        assert name in out
    assert f"{len(pl.problems.shipped())} problems" in out
    listed = [line for line in out.splitlines() if "controllers:" in line]
    entries = [line.split("controllers:", 1)[1].strip() for line in listed]
    assert len(entries) == len(pl.problems.shipped()) and all(entries), out  # never an empty entry
    for name in pl.problems.shipped():
        if pl.problems.suite.read_table(name).keys() & {"via", "pick_place"}:
            row = next(line for line in out.splitlines() if line.startswith(name + " "))
            assert row.split()[2] == "task", row


def test_malformed_file_one_line_exit_2_nothing_written(tmp_path):
    bad = write(
        tmp_path, SMALL.replace("position = [0.14, 0.03, -0.03]", "position = [0.14, 0.03]"), "bad.toml"
    )
    out = tmp_path / "out"
    code, stdout, stderr = cli("compare", bad, "--out", str(out))
    assert code == 2
    assert stdout == ""
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("planner: error: ") and bad in lines[0] and "'target.position'" in lines[0]
    assert "Traceback" not in stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (["compare", "no_such_problem"], "no shipped problem of that name"),
        (["run", "hoap2_central_reach", "--controller", "fast"], "no controller 'fast'"),
    ],
)
def test_bad_names_exit_2(capsys, tmp_path, args, phrase):
    assert main([*args, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and phrase in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", pl.problems.shipped())
def test_plan_takes_a_shipped_name_and_says_a_reaching_problem_is_not_a_plan(capsys, tmp_path, name):
    """``planner plan NAME``: the name is resolved as ``run`` does; a problem without [goal] is named so.

    Not "cannot read problem file" (the name taken as a path), nor a complaint about a key of
    the plan schema (``robot.kind``, ``robot.file``) the reaching file never meant.
    """
    assert main(["plan", name, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and f"{name}.toml: a reaching problem (no [goal] table)" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["run", "compare", "sweep"])
def test_a_plan_problem_given_to_a_reaching_command_is_named_as_such(capsys, tmp_path, command):
    """A file with [goal] given to ``run`` / ``compare`` / ``sweep``: one line naming it a plan problem."""
    plan_file = write(tmp_path, HOAP2_REACH.replace("[target]", "[goal]"), "p.toml")
    assert main([command, plan_file, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "p.toml: a plan problem" in err and "planner plan" in err, err
    assert not (tmp_path / "out").exists()


def test_unreachable_target_exit_2(capsys, tmp_path):
    far = write(tmp_path, SMALL.replace("[0.14, 0.03, -0.03]", "[0.4, 0.0, 0.0]"), "far.toml")
    assert main(["compare", far, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "out of reach" in err and "'target'" in err


def test_progress_bar_only_on_a_terminal():
    buf = io.StringIO()
    bar = Progress(4, enabled=True, stream=buf)
    bar.prefix = "p: "
    for label in ("a", "b", "c", "d"):
        bar(label)
    bar.close()
    text = buf.getvalue()
    assert "[" + "#" * 21 + " " * 7 + "]   3/4" in text and "p: d" in text
    quiet = io.StringIO()  # StringIO is not a terminal
    Progress(4, stream=quiet)("a")
    assert quiet.getvalue() == ""


def test_run_writes_trajectories_metrics_and_plots(tmp_path, capsys):
    path = write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert main(["run", path, "--controller", "hybrid-jla", "--out", str(out)]) == 0
    assert "| hybrid-jla |" in capsys.readouterr().out
    folder = out / "small"
    files = {p.name for p in folder.iterdir()}
    for row in ("hybrid-jla", "optimal", "optimal-retimed"):
        assert {f"{row}.csv", f"{row}.npz"} <= files
    assert {
        "metrics.json",
        "small_hand_paths.png",
        "small_joints.png",
        "small_speed.png",
        "small_bars.png",
    } <= files
    assert not [f for f in files if f.startswith(".tmp-")]
    assert (folder / "small_hand_paths.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the saved trajectory is a real motion of the arm: hand = FK(q), ends at the target
    traj = pl.Trajectory.load(folder / "hybrid-jla.csv")
    arm = pl.robots.hoap2()
    np.testing.assert_allclose(traj.x, arm.fk_batch(traj.q)[:, :3, 3], atol=1e-12)
    final = float(np.linalg.norm(traj.x[-1] - [0.14, 0.03, -0.03]))
    report = json.loads((folder / "metrics.json").read_text())
    rows = report["problems"]["small"]["rows"]
    assert rows["hybrid-jla"]["converged"] == (final <= 1e-3)
    assert rows["hybrid-jla"]["final_error"] == pytest.approx(final, abs=1e-12)
    # two separate optimizations agree: the baseline (same start, target and duration as the
    # rollout) has the optimum's cost, so J_rollout / J_baseline − 1 is the reported gap
    opt = pl.Trajectory.load(folder / "optimal.npz")
    assert opt.duration == pytest.approx(traj.duration, rel=1e-9)
    ratio = rows["hybrid-jla"]["jerk"] / rows["optimal"]["jerk"] - 1.0
    assert rows["hybrid-jla"]["gap"] == pytest.approx(ratio, rel=0.05)
    assert rows["optimal"]["gap"] == pytest.approx(0.0, abs=0.02)
    # retiming: shorter, within the limits of the file
    timed = pl.Trajectory.load(folder / "optimal-retimed.npz")
    assert timed.duration < opt.duration
    assert np.max(np.abs(timed.qd)) <= 3.0 * 1.005 and np.max(np.abs(timed.qdd)) <= 20.0 * 1.005


def test_compare_json_from_another_directory(tmp_path):
    out = tmp_path / "report"
    code, stdout, stderr = cli(
        "compare", "problems/hoap2_central_reach.toml", "--json", "--out", str(out), cwd=tmp_path
    )
    assert code == 0, stderr
    report = json.loads(stdout)
    problem = report["problems"]["hoap2_central_reach"]
    expected = {c.name for c in pl.problems.load("hoap2_central_reach").controllers} | {
        "optimal",
        "optimal-retimed",
    }
    assert set(problem["rows"]) == expected
    assert problem["baseline"] == "optimal"
    assert all(isinstance(problem["gaps"][row], float) for row in expected)
    assert all(problem["gaps"][row] > -0.02 for row in expected)  # nothing beats the optimum
    for name in ("report.md", "report.csv", "report.json"):
        assert (out / name).is_file()
    assert json.loads((out / "report.json").read_text()) == report
    pngs = list((out / "plots").glob("hoap2_central_reach_*.png"))
    assert len(pngs) >= 5
    assert not [p for p in out.rglob(".tmp-*")]
    header = (out / "report.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["problem", "controller", "kind"] and "gap" in header


def test_failed_solve_one_line_exit_1(tmp_path):
    """A 50 ms reach sampled every 10 ms: the gap refuses the optimum (NotConverged, a SolverError).

    The optimum on those 6 samples disagrees with the transcription's own cost.
    """
    text = SMALL.replace("knots = 12", "knots = 12\nduration = 0.05")
    out = tmp_path / "out"
    code, stdout, stderr = cli("compare", write(tmp_path, text), "--out", str(out), "--no-plots")
    assert code == 1
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("planner: solve failed: NotConverged: "), stderr
    assert "Traceback" not in stderr and not out.exists()


def test_check_exits_1_on_an_unmet_expectation(tmp_path, capsys):
    text = (
        SMALL
        + "[expect.joint]  # deliberately wrong: measured gap is in the hundreds\ngap = 0.5\ngap_tol = 0.1\n"
    )
    out = tmp_path / "out"
    assert main(["compare", write(tmp_path, text), "--out", str(out), "--no-plots", "--check"]) == 1
    captured = capsys.readouterr()
    assert "FAIL small/joint: optimality gap" in captured.out
    assert captured.err.startswith("planner: 1 expectation(s) not met: small/joint: optimality gap")
    assert (out / "report.md").is_file()  # the report is still written, atomically


@pytest.mark.parametrize("args", [["compare", "--bogus"], [], ["run"]])
def test_usage_errors_one_line_exit_2(capsys, args):
    with pytest.raises(SystemExit) as info:
        main(args)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("planner: error: ") and "--help" in err


@pytest.mark.parametrize("kind", ["file", "proc"])
def test_unusable_out_is_bad_input_before_any_work(tmp_path, capsys, kind):
    out = tmp_path / "taken"
    out.write_text("a file\n")
    target = str(out) if kind == "file" else "/proc/planner-out"
    assert main(["run", "hoap2_central_reach", "--out", target]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith(
        f"planner: error: --out {target}: cannot write there"
    )
    assert out.read_text() == "a file\n" and sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_a_bug_is_one_line_and_debug_shows_the_traceback(capsys, monkeypatch):
    import planner.cli as cli

    def broken(args, term):
        raise RuntimeError("a bug\nwith a second line")

    monkeypatch.setattr(cli, "_list", broken)
    monkeypatch.delenv("PLANNER_DEBUG", raising=False)
    assert main(["list"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error: RuntimeError: a bug" in err[0] and "PLANNER_DEBUG=1" in err[0]
    monkeypatch.setenv("PLANNER_DEBUG", "1")
    with pytest.raises(RuntimeError, match="a bug"):
        main(["list"])
