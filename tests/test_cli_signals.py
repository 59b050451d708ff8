"""The ``planner`` command under Ctrl-C, SIGTERM, SIGHUP, SIGKILL and a full disk.

A stop signal: exit 128 + its number (130 SIGINT, 143 SIGTERM, 129 SIGHUP) and one line
"interrupted" (not a solver failure), no process left, no staging folder left. A killed run's
staging folder is removed by the next run, never one in use. A write error: exit 1 and one line.
Never a mixed output set (the previous set intact, or the complete new one).
"""

from __future__ import annotations

import argparse
import os
import select
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import uuid

import process_group
import pytest
from conftest import HOAP2_REACH

from planner import _atomic
from planner.cli import main

SMALL = (
    """
name = "small"
"""
    + HOAP2_REACH
    + """[vite]
steps = 400
[[controller]]
name = "hybrid-jla"
[optimizer]
knots = {knots}
"""
)


def write(tmp_path, knots):
    path = tmp_path / "small.toml"
    path.write_text(textwrap.dedent(SMALL.format(knots=knots)))
    return str(path)


def interrupt_when(args, phrase: str, *, delay: float, sig=signal.SIGINT, timeout: float = 120.0):
    """Run ``python -m planner.cli ARGS --progress``; send ``sig`` ``delay`` s after ``phrase`` appears.

    ``phrase`` is looked for in its progress output. The command leads its own process group;
    once it has ended, no process of that group may be running. When the command has already
    ended by the time the signal is due (this process starved of CPU, e.g. under ``nice``), the
    test is skipped: it cannot tell a late signal from an ignored one. Returns (exit code, stdout,
    stderr).
    """
    proc = subprocess.Popen(
        [sys.executable, "-m", "planner.cli", *args, "--progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        bufsize=0,
        start_new_session=True,
    )
    err, end = b"", time.monotonic() + timeout
    try:
        while phrase.encode() not in err:
            assert time.monotonic() < end, f"no {phrase!r} in the progress output: {err!r}"
            ready, _, _ = select.select([proc.stderr], [], [], 1.0)
            if ready:
                chunk = os.read(proc.stderr.fileno(), 4096)
                assert chunk, f"the command ended before {phrase!r}: {err!r}"
                err += chunk
        time.sleep(delay)
        if proc.poll() is not None:  # a starved test process: the signal would come after the end
            pytest.skip(f"the command ended {delay} s after {phrase!r}, before the signal was sent")
        proc.send_signal(sig)
        out, rest = proc.communicate(timeout=timeout)
        left = process_group.wait_until_gone(proc.pid) if os.path.isdir("/proc") else []
    finally:
        process_group.kill_group(proc.pid)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert left == [], f"left behind: {left}"
    return proc.returncode, out.decode(), (err + rest).decode()


def _line(sig) -> str:
    return "planner: interrupted" + ("" if sig == signal.SIGINT else f" ({signal.Signals(sig).name})")


def final_line(stderr: str) -> str:
    """The text after the progress bar's carriage returns: what the terminal shows."""
    assert stderr.count("\n") == 1 and stderr.endswith("\n"), repr(stderr)
    return stderr.split("\r")[-1].strip()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_during_ipopt_is_an_interrupt_and_keeps_the_old_set(tmp_path, sig):
    """400 knots: the baseline's IPOPT solve lasts seconds; the signal 0.5 s into it.

    SIGTERM takes Ctrl-C's road through the solve (IPOPT turns an exception of its callback into
    a stopped solve): exit 143, not a solver failure, not a run that goes on.
    """
    out = tmp_path / "out"
    (out / "small").mkdir(parents=True)
    (out / "small" / "old.csv").write_text("previous run\n")
    code, stdout, stderr = interrupt_when(
        ["run", write(tmp_path, 400), "--out", str(out)], "small: optimal", delay=0.5, sig=sig
    )
    assert code == 128 + sig, stderr
    assert final_line(stderr) == _line(sig)
    assert "NotConverged" not in stderr and "Traceback" not in stderr and stdout == ""
    assert sorted(os.listdir(out)) == ["small"]  # no staging folder left
    assert os.listdir(out / "small") == ["old.csv"]
    assert (out / "small" / "old.csv").read_text() == "previous run\n"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_a_signal_during_plotting_keeps_the_old_set_and_leaves_no_staging(tmp_path, sig):
    """``compare`` stopped while it writes its PNGs: the half-written set and its staging folder go."""
    out = tmp_path / "out"
    (out / "plots").mkdir(parents=True)
    (out / "report.md").write_text("old report\n")
    (out / "plots" / "old.png").write_bytes(b"old")
    (out / "notes.txt").write_text("not ours\n")
    code, stdout, stderr = interrupt_when(
        ["compare", write(tmp_path, 12), "--out", str(out)], "writing files", delay=0.05, sig=sig
    )
    assert code == 128 + sig, stderr
    assert final_line(stderr) == _line(sig)
    assert sorted(os.listdir(out)) == ["notes.txt", "plots", "report.md"]
    assert (out / "report.md").read_text() == "old report\n"
    assert os.listdir(out / "plots") == ["old.png"]


def test_a_killed_runs_staging_is_removed_by_the_next_run(tmp_path, capsys):
    """SIGKILL while the plots are written leaves the staging folder; the next ``compare`` removes it."""
    out = tmp_path / "out"
    problem = write(tmp_path, 12)
    code, _, _ = interrupt_when(
        ["compare", problem, "--out", str(out)], "writing files", delay=0.3, sig=signal.SIGKILL
    )
    assert code == -signal.SIGKILL
    stale = [n for n in os.listdir(out) if n.startswith(_atomic.STAGE_PREFIX)]
    assert len(stale) == 1 and os.listdir(out / stale[0]), "the killed run left no staging to clean"
    assert main(["compare", problem, "--out", str(out), "--no-plots"]) == 0
    capsys.readouterr()
    assert sorted(os.listdir(out)) == ["report.csv", "report.json", "report.md"]


HOLD_STAGE = """
import sys
from planner._atomic import OutputSet
stage = OutputSet(sys.argv[1])
open(stage.path("report.md"), "w").write("half")
print(stage.stage, flush=True)
sys.stdin.read()
"""


def test_a_staging_folder_in_use_is_never_removed(tmp_path):
    """Another process's live staging folder survives every cleaning; once it is killed, it goes.

    The owner's lock is the proof (not a recorded pid, which the system may reuse).
    """
    out = tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_STAGE, str(out)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        stage = holder.stdout.readline().strip()
        assert os.path.isfile(os.path.join(stage, "report.md"))
        for _ in range(2):
            mine = _atomic.OutputSet(out)  # cleans the stale staging of the folder
            assert _atomic.remove_stale_stages(out) == []
            assert os.path.isfile(os.path.join(stage, "report.md"))
            mine.abort()
        assert _atomic.FolderLock.owner(os.path.join(stage, ".planner-owner")) == holder.pid
    finally:
        holder.kill()
        holder.wait(timeout=30)
    legacy = out / ".planner-tmp-legacy"  # an older version's: no lock file, nothing proves it stale
    legacy.mkdir()
    mine = _atomic.OutputSet(out)
    assert not os.path.exists(stage) and legacy.is_dir()
    assert sorted(os.listdir(out)) == sorted([os.path.basename(mine.stage), legacy.name])
    mine.abort()


HOLD_FOLDER = """
import fcntl, os, sys
fd = os.open(sys.argv[1], os.O_RDONLY)
fcntl.flock(fd, fcntl.LOCK_EX)
print("held", flush=True)
sys.stdin.read()
"""


def test_a_set_waits_while_another_moves_into_the_same_folder(tmp_path):
    """Two runs finishing together into one ``--out``: one set moves in at a time, never a mix.

    Held out: two ``OutputSet`` commits started together interleaved their renames in 1 of 100
    tries (a report of one run beside the plots of the other, and an OSError that left a staging
    folder). A commit now holds the folder's own ``flock`` (no file is added): while another
    process holds it, nothing of the new set appears; once it is released, the whole set does.
    """
    import threading

    out = tmp_path / "out"
    mine = _atomic.OutputSet(out)
    for name in ("report.md", "plots/a.png"):
        with open(mine.path(name), "w") as fh:
            fh.write("new")
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_FOLDER, str(out)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        commit = threading.Thread(target=mine.commit, args=(["report.md", "plots"],))
        commit.start()
        commit.join(timeout=0.5)
        assert commit.is_alive() and not (out / "report.md").exists() and not (out / "plots").exists()
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    commit.join(timeout=30)
    assert not commit.is_alive()
    assert sorted(os.listdir(out)) == ["plots", "report.md"] and os.listdir(out / "plots") == ["a.png"]


STAGE_AND_ABORT = """
import sys
from planner._atomic import OutputSet
failed = 0
for _ in range(int(sys.argv[2])):
    try:
        stage = OutputSet(sys.argv[1])
        open(stage.path("report.md"), "w").write("x")
        stage.abort()
    except OSError as exc:
        failed += 1
print(failed, flush=True)
"""


def test_runs_starting_together_in_one_folder_never_remove_each_others_staging(tmp_path):
    """Four processes staging into one folder 150 times each: no staging is taken for stale.

    Held out: 14 of 1,200 failed with an OSError: a run's cleaning found the other's new lock file
    between its creation and its ``flock`` and removed the folder. The lock file is now named
    only once locked.
    """
    out = tmp_path / "out"
    out.mkdir()
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", STAGE_AND_ABORT, str(out), "150"], stdout=subprocess.PIPE, text=True
        )
        for _ in range(4)
    ]
    failed = [int(p.communicate(timeout=120)[0]) for p in procs]
    assert failed == [0, 0, 0, 0]
    assert os.listdir(out) == []


def test_a_complete_run_replaces_the_whole_old_set(tmp_path, capsys):
    """The same layout, not interrupted: the old plot is gone, every new entry is there.

    The old plot (of a problem no longer run) is gone; a foreign file is kept.
    """
    out = tmp_path / "out"
    (out / "plots").mkdir(parents=True)
    (out / "report.md").write_text("old report\n")
    (out / "plots" / "old.png").write_bytes(b"old")
    (out / "notes.txt").write_text("not ours\n")
    assert main(["compare", write(tmp_path, 12), "--out", str(out)]) == 0
    capsys.readouterr()
    assert sorted(os.listdir(out)) == ["notes.txt", "plots", "report.csv", "report.json", "report.md"]
    assert (out / "report.md").read_text().startswith("# planner compare")
    plots = os.listdir(out / "plots")
    assert "old.png" not in plots and len(plots) >= 4 and all(p.startswith("small_") for p in plots)


@pytest.fixture
def small_disk(tmp_path):
    """A 96 KiB tmpfs (root only; skipped where mounting is not allowed)."""
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    mnt = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
    mnt.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)], capture_output=True, timeout=30
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=30)


def test_full_disk_one_line_exit_1_old_set_intact(tmp_path, small_disk, capsys):
    out = small_disk / "out"
    (out / "plots").mkdir(parents=True)
    (out / "report.md").write_text("old report\n")
    (out / "plots" / "old.png").write_bytes(b"old")
    assert main(["compare", write(tmp_path, 12), "--out", str(out)]) == 1
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("planner: error: cannot write output"), captured.err
    assert "No space left on device" in lines[0]
    assert sorted(os.listdir(out)) == ["plots", "report.md"]
    assert (out / "report.md").read_text() == "old report\n"
    assert os.listdir(out / "plots") == ["old.png"]


def test_without_file_locks_no_staging_folder_is_called_stale(tmp_path, monkeypatch):
    """A file system without ``flock`` (ENOLCK): the commands still run, and nothing is removed.

    Nothing there proves a staging folder's owner gone.
    """
    import errno

    out = tmp_path / "out"
    other = _atomic.OutputSet(out)  # locked for real: a live run's staging
    monkeypatch.setattr(
        _atomic.fcntl, "flock", lambda fd, op: (_ for _ in ()).throw(OSError(errno.ENOLCK, "no locks"))
    )
    mine = _atomic.OutputSet(out)
    assert _atomic.remove_stale_stages(out) == []
    assert os.path.isdir(other.stage) and os.path.isdir(mine.stage)
    lock = _atomic.FolderLock.acquire(out / "x.lock")
    assert lock is not None and _atomic.FolderLock.owner(out / "x.lock") == os.getpid()
    lock.release()
    mine.abort()
    other.abort()
    assert sorted(os.listdir(out)) == ["x.lock"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT], ids=lambda s: s.name)
@pytest.mark.parametrize("when", ["exit", "restore"])
def test_a_signal_as_the_handlers_are_put_back_is_the_commands_interrupt(monkeypatch, sig, when):
    """A stop signal at the end of a command, while its handlers are put back: its line and 128 + its number.

    ``when``: as ``_Interrupts.__exit__`` starts, or between two of its ``signal.signal`` calls.
    Held out (round four): ``planner export`` stopped by SIGHUP ended with "planner: interrupted"
    and 130 (the SIGINT that the SIGHUP handler raises reached the restored handler), and a
    KeyboardInterrupt could escape the command (status −2).
    """
    from planner import cli

    original_exit, original_signal = cli._Interrupts.__exit__, cli.signal.signal
    sent = []

    def send_once():
        if not sent:
            sent.append(sig)
            os.kill(os.getpid(), sig)

    def exiting(self, *exc):
        if when == "exit":
            send_once()
        return original_exit(self, *exc)

    def setting(signum, handler):
        previous = original_signal(signum, handler)
        ours = isinstance(getattr(handler, "__self__", None), cli._Interrupts)
        if when == "restore" and signum == signal.SIGINT and not ours:
            send_once()  # SIGINT's handler just put back, SIGTERM's and SIGHUP's not yet
        return previous

    monkeypatch.setattr(cli._Interrupts, "__exit__", exiting)
    monkeypatch.setattr(cli.signal, "signal", setting)
    args = argparse.Namespace(func=lambda args, term: (0, "done"))
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    # the handler the command puts back is Python's own SIGINT handler, as in the planner process
    # before cli runs (a worker process of the test run may hold another one: 1 failure in CI)
    original_signal(signal.SIGINT, signal.default_int_handler)
    try:
        outcome = cli._execute(args)
    except KeyboardInterrupt:
        outcome = ("a KeyboardInterrupt escaped the command",)
    finally:
        for s, h in saved.items():
            original_signal(s, h)
    assert sent == [sig]
    assert outcome == (128 + sig, "", _line(sig))


def _swallowed(sig) -> bool:
    """Send ``sig`` to this process inside a block that swallows the KeyboardInterrupt it raises.

    As CasADi does: a KeyboardInterrupt raised in its Python conversion of a NumPy input
    (``DM_from_array``, called from C++ during a Function call) makes SWIG try the next
    overload, and the call returns normally (1,138 of 2,000 signals landing in a call, on
    CasADi 3.6). Returns whether the interrupt was raised (and swallowed).
    """
    try:
        os.kill(os.getpid(), sig)
        for _ in range(1000):  # the handler raises at one of these bytecodes
            time.sleep(0.001)
    except KeyboardInterrupt:
        return True
    return False


@pytest.mark.parametrize(
    ("where", "sig"),
    [("run", signal.SIGTERM), ("commit", signal.SIGHUP), ("commit", signal.SIGINT)],
    ids=["run-SIGTERM", "commit-SIGHUP", "commit-SIGINT"],
)
def test_a_swallowed_interrupt_still_stops_the_command_and_keeps_the_old_set(
    tmp_path, monkeypatch, capsys, sig, where
):
    """A library that swallows the signal's KeyboardInterrupt: the command still stops, the old set stays.

    ``where``: the signal during the problem's run (the next progress step stops it), or as
    the new set is about to be committed (the commit refuses). Held out (under load): the
    interrupted-IPOPT test above once found the new set written and exit 143, the SIGTERM
    having landed in CasADi's input conversion; ``compare`` under SIGHUP likewise.
    """
    from planner import _atomic as atomic
    from planner import _stop, problems

    out = tmp_path / "out"
    (out / "small").mkdir(parents=True)
    (out / "small" / "old.csv").write_text("previous run\n")
    ran = []
    if where == "run":
        real_run = problems.run

        def run(*args, **kwargs):
            ran.append(_swallowed(sig))
            return real_run(*args, **kwargs)

        monkeypatch.setattr(problems, "run", run)
    else:
        real_commit = atomic.OutputSet.commit

        def commit(self, entries):
            ran.append(_swallowed(sig))
            return real_commit(self, entries)

        monkeypatch.setattr(atomic.OutputSet, "commit", commit)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        code = main(["run", write(tmp_path, 12), "--out", str(out)])
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
    captured = capsys.readouterr()
    assert ran == [True]
    assert code == 128 + sig and captured.out == ""
    assert captured.err.strip() == _line(sig)
    assert sorted(os.listdir(out)) == ["small"]  # no staging folder left
    assert os.listdir(out / "small") == ["old.csv"]
    assert (out / "small" / "old.csv").read_text() == "previous run\n"
    assert _stop.requested() is None  # the record ends with the command


def test_a_recorded_stop_refuses_a_file_and_a_set_and_is_cleared(tmp_path):
    """``planner._stop``: with a stop recorded, neither a file nor a set moves into place."""
    from planner import _atomic as atomic
    from planner import _stop

    target = tmp_path / "a.txt"
    target.write_text("old")
    _stop.request(signal.SIGTERM)
    try:
        with pytest.raises(KeyboardInterrupt), atomic.atomic_path(target) as tmp:
            open(tmp, "w").write("new")
        stage = atomic.OutputSet(str(tmp_path))
        open(stage.path("b.txt"), "w").write("new")
        with pytest.raises(KeyboardInterrupt):
            stage.commit(["b.txt"])
        stage.abort()
    finally:
        _stop.clear()
    assert target.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["a.txt"]
    with atomic.atomic_path(target) as tmp:  # cleared: files move again
        open(tmp, "w").write("new")
    assert target.read_text() == "new"
