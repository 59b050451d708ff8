"""The compiler's own children end with the call that started them.

A compiler driver runs its passes (``cc1``, ``as``) as children. A stand-in ``cc`` on PATH
starts a grandchild that sleeps and records its pid; a KeyboardInterrupt (what SIGINT, SIGTERM
and SIGHUP become under the ``planner`` command) during the build must end it too, and a
failing compiler must give None (the NumPy fallback) with nothing left running.
"""

from __future__ import annotations

import os
import signal
import stat
import time

import pytest

from planner import _native

pytestmark = pytest.mark.skipif(not hasattr(os, "killpg"), reason="needs POSIX process groups")

FAKE_CC = """#!/bin/sh
sleep 60 &
echo $! > "{pidfile}"
{tail}
"""


def fake_compiler(tmp_path, monkeypatch, tail: str):
    """Put a stand-in ``cc`` first on PATH and an empty cache in place; return its grandchild's pid file."""
    bin_dir, pidfile = tmp_path / "bin", tmp_path / "grandchild.pid"
    bin_dir.mkdir()
    cc = bin_dir / "cc"
    cc.write_text(FAKE_CC.format(pidfile=pidfile, tail=tail))
    cc.chmod(cc.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("PLANNER_COMPILE", "1")
    source = tmp_path / "k.c"
    source.write_text("int k(void) { return 1; }\n")
    return str(source), pidfile


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie counts as ended)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def ends(pid: int, within: float = 5.0) -> bool:
    """Whether ``pid`` has ended (:func:`alive`) within ``within`` seconds: a signal takes effect later."""
    end = time.monotonic() + within
    while alive(pid) and time.monotonic() < end:
        time.sleep(0.02)
    return not alive(pid)


def wait_pid(pidfile, deadline: float = 10.0) -> int:
    end = time.monotonic() + deadline
    while not (pidfile.exists() and pidfile.read_text().strip()):
        assert time.monotonic() < end, "the stand-in compiler never started its child"
        time.sleep(0.01)
    return int(pidfile.read_text())


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_an_interrupt_during_the_build_ends_the_compilers_children(tmp_path, monkeypatch):
    source, pidfile = fake_compiler(tmp_path, monkeypatch, tail="wait")

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, 1.0)
    try:
        with pytest.raises(KeyboardInterrupt):
            _native.compile_library(source, "k", flags="-O1 -shared -fPIC")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    assert ends(wait_pid(pidfile)), "the compiler's child outlived the interrupted build"
    assert not [f for f in os.listdir(tmp_path / "cache") if f.endswith(".so")]


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_a_failing_compiler_gives_none(tmp_path, monkeypatch):
    source, pidfile = fake_compiler(tmp_path, monkeypatch, tail="kill $!; exit 3")
    assert _native.compile_library(source, "k", flags="-O1 -shared -fPIC") is None
    assert ends(wait_pid(pidfile)), "the compiler's child outlived the failed build"
