"""Files that are not regular files (FIFOs, devices, folders) are refused by stat, never opened.

A FIFO blocks ``open`` until a writer comes, and a link to ``/dev/zero`` reads without end: each
reader of a user's file must refuse both at once with one ``PlannerError`` that says what the
path is. Each call runs under a 20 s alarm, so a reader that opens the FIFO fails the test
instead of hanging it.
"""

from __future__ import annotations

import contextlib
import os
import signal

import numpy as np
import pytest

import planner as pl
from planner._checks import file_problem
from planner.collision import Scene, read_mesh

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX FIFOs")


@contextlib.contextmanager
def alarm(seconds: int):
    """Raise TimeoutError in the block after ``seconds`` (a blocked ``open`` is interrupted)."""

    def ring(signum, frame):
        raise TimeoutError(f"still blocked after {seconds} s")

    previous = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(params=["fifo", "device", "folder"])
def odd_path(request, tmp_path):
    """(kind, a path of that kind with the extension each reader expects stripped later)."""
    kind = request.param

    def make(ext: str) -> str:
        path = tmp_path / f"{kind}{ext}"
        if kind == "fifo":
            os.mkfifo(path)
        elif kind == "device":
            os.symlink("/dev/zero", path)
        else:
            path.mkdir()
        return str(path)

    return kind, make


EXPECTED = {"fifo": "not a regular file", "device": "not a regular file", "folder": "is a folder"}


def test_file_problem_says_what_the_path_is(odd_path, tmp_path):
    """The message names the kind; a regular file and a missing one are told apart too."""
    kind, make = odd_path
    path = make(".x")
    assert EXPECTED[kind] in file_problem(path, "thing")
    regular = tmp_path / "plain.x"
    regular.write_text("x")
    assert file_problem(str(regular), "thing") is None
    absent = str(tmp_path / "absent.x")
    assert file_problem(absent, "thing") == f"thing file not found: {absent}"


@pytest.mark.parametrize(
    "reader, ext, error",
    [
        (lambda p: pl.Trajectory.load(p), ".npz", pl.InvalidInput),
        (lambda p: pl.robots.from_urdf(p, tip="tool"), ".urdf", pl.InvalidInput),
        (lambda p: read_mesh(p), ".stl", pl.InvalidInput),
        (lambda p: Scene.from_moveit(p), ".yaml", pl.ProblemFileError),
    ],
    ids=["Trajectory.load", "from_urdf", "read_mesh", "Scene.from_moveit"],
)
def test_readers_refuse_at_once(odd_path, reader, ext, error):
    """Each reader raises its one error naming the path's kind, within the alarm."""
    kind, make = odd_path
    path = make(ext)
    with alarm(20), pytest.raises(error, match=EXPECTED[kind]):
        reader(path)


def test_a_regular_file_still_loads(tmp_path):
    """The check lets a regular trajectory file through (round trip of the samples)."""
    t = np.linspace(0.0, 1.0, 5)
    traj = pl.Trajectory(t, np.outer(t, [1.0, 2.0]))
    traj.save(tmp_path / "ok.npz")
    back = pl.Trajectory.load(tmp_path / "ok.npz")
    assert np.array_equal(back.q, traj.q) and np.array_equal(back.t, traj.t)
