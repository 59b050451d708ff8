"""The ``planner`` command without the ``robots`` extra, and its --help and --version.

The data packages are hidden as a user without the extra sees them: ``importlib.metadata``
(what the problem loader asks) does not find them. In a child process by a
``sitecustomize`` module on its path; in this process by monkeypatching.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap

import pytest
from conftest import HOAP2_REACH

import planner as pl
from planner import cli

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

HIDDEN = ("example-robot-data", "rtb-data")  # the robots extra's data packages
EXTRA = "pip install 'reach-planner[robots]'"
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SITECUSTOMIZE = """
import importlib.metadata, os

_hidden = set(os.environ["PLANNER_TEST_HIDDEN"].split(","))
_distribution = importlib.metadata.distribution


def distribution(name):
    if name in _hidden:
        raise importlib.metadata.PackageNotFoundError(name)
    return _distribution(name)


importlib.metadata.distribution = distribution
"""

SMALL = (
    """
name = "small"
description = "a short HOAP-2 reach"
"""
    + HOAP2_REACH
    + """[vite]
steps = 300
[[controller]]
name = "joint"
[optimizer]
knots = 10
"""
)


def _needs_package(name: str) -> str | None:
    """The data package a shipped problem file names (``robot.package``), read here from its TOML."""
    with open(pl.problems.shipped_dir() / f"{name}.toml", "rb") as fh:
        package = tomllib.load(fh).get("robot", {}).get("package")
    return package if isinstance(package, str) else None


def _hide(monkeypatch, names=HIDDEN) -> None:
    real = importlib.metadata.distribution

    def distribution(name):
        if name in names:
            raise importlib.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "distribution", distribution)


def test_list_without_the_extra_shows_every_problem_and_what_it_needs(tmp_path):
    (tmp_path / "sitecustomize.py").write_text(SITECUSTOMIZE)
    env = dict(os.environ, PLANNER_TEST_HIDDEN=",".join(HIDDEN))
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), *filter(None, [env.get("PYTHONPATH")])])
    proc = subprocess.run(
        [sys.executable, "-m", "planner.cli", "list"], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    lines = proc.stdout.splitlines()
    shipped = pl.problems.shipped()
    needing = {n: p for n in shipped if (p := _needs_package(n)) in HIDDEN}
    assert needing, "no shipped problem needs a data package: nothing to test"
    for name in shipped:
        at = next(i for i, line in enumerate(lines) if line.split()[:1] == [name])
        marks = [line.strip() for line in lines[at + 1 : at + 3] if line.startswith(" ")]
        if name in needing:
            assert f"needs: {needing[name]} ({EXTRA})" in marks, (name, marks)
        else:
            assert not any(m.startswith("needs:") for m in marks), (name, marks)
    assert lines[-1].startswith(f"{len(shipped)} problems in ")
    assert re.search(rf"; {len(needing)} needs? a data package not installed here$", lines[-1]), lines[-1]


@pytest.fixture
def suite(tmp_path, monkeypatch):
    """A shipped suite of two problems: a small HOAP-2 reach and the Panda's (its package hidden)."""
    folder = tmp_path / "suite"
    folder.mkdir()
    (folder / "small.toml").write_text(textwrap.dedent(SMALL))
    shutil.copy(pl.problems.shipped_dir() / "panda_reach.toml", folder / "panda_reach.toml")
    monkeypatch.setattr(pl.problems.suite, "shipped_dir", lambda: folder)
    _hide(monkeypatch)
    return folder


def test_compare_skips_a_problem_without_its_data_package_in_one_line(suite, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["compare", "--out", str(out), "--no-plots"]) == 0
    captured = capsys.readouterr()
    skipped = [line for line in captured.out.splitlines() if line.startswith("skipped ")]
    assert skipped == [f"skipped panda_reach: needs the data package example-robot-data ({EXTRA})"]
    assert captured.err == ""
    report = json.loads((out / "report.json").read_text())
    assert list(report["problems"]) == ["small"]
    # named: skipped the same way beside a problem that runs; alone, it is the error
    assert cli.main(["compare", "panda_reach", "small", "--out", str(out), "--no-plots", "--json"]) == 0
    captured = capsys.readouterr()
    assert list(json.loads(captured.out)["problems"]) == ["small"]
    assert captured.err.splitlines() == [
        f"planner: skipped panda_reach: needs the data package example-robot-data ({EXTRA})"
    ]
    assert cli.main(["compare", "panda_reach", "--out", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "the data package 'example-robot-data' is not installed" in err[0]
    assert not (tmp_path / "none").exists()


def test_help_names_every_command_without_markup(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "``" not in text and ":class:" not in text and ":mod:" not in text
    parser = cli.build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    assert set(commands) == {"list", "run", "compare", "sweep", "demo", "plan", "mbm", "export", "view"}
    listed = set(re.findall(r"^ {4}(\w+) ", text, flags=re.M))
    assert listed == set(commands), text
    for name in commands:  # each command's own help too
        with pytest.raises(SystemExit):
            cli.main([name, "--help"])
        assert "``" not in capsys.readouterr().out


def test_version_is_the_distributions(capsys):
    with open(os.path.join(REPO, "pyproject.toml"), "rb") as fh:
        expected = tomllib.load(fh)["project"]["version"]
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"planner {expected}"
    assert pl.__version__ == expected


def test_version_without_the_distributions_metadata(monkeypatch):
    real = importlib.metadata.version

    def version(name):
        if name == "reach-planner":
            raise importlib.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "version", version)
    assert cli.version() == pl.__version__


def test_a_folder_is_not_a_problem_file(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        f"planner: error: {tmp_path}: is a folder, not a problem file "
        "(give a .toml file or a shipped problem's name)"
    ]
    with pytest.raises(pl.ProblemFileError, match="is a folder"):
        pl.problems.load(tmp_path)


@pytest.mark.parametrize("kind", ["fifo", "device"])
@pytest.mark.parametrize("command", ["run", "plan", "sweep"])
def test_a_fifo_or_a_device_is_not_a_problem_file(tmp_path, capsys, kind, command):
    """A FIFO (opening it would block for ever) or a link to /dev/zero: one line, never opened.

    Held out: both were reported as "no such problem file", though they exist.
    """
    path = tmp_path / "p.toml"
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.symlink_to("/dev/zero")
    assert cli.main([command, str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"planner: error: {path}: not a regular file (a device, a FIFO or a socket)"]
    assert not (tmp_path / "out").exists()
