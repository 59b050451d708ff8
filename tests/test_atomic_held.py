"""An OutputSet's commit holds the stop signals back even where another thread receives them.

The commit blocks SIGINT, SIGTERM and SIGHUP in its thread, so the kernel gives a signal that
arrives to another thread of the process (a BLAS pool's, a library's), if there is one; Python
still runs its handler in the main thread, at its next instruction. Held out: with a second
thread alive, a SIGINT during the renames raised KeyboardInterrupt between two of them and left
the folder with part of the new set and part of the old one. The truth here is the folder's
content when the handler runs and after the commit.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from planner import _atomic

NAMES = ["a.txt", "b.txt", "c.txt"]


def _staged(folder) -> _atomic.OutputSet:
    """A folder holding the old set, and an OutputSet with the new one staged."""
    for name in NAMES:
        (folder / name).write_text("old\n")
    out = _atomic.OutputSet(folder)
    for name in NAMES:
        with open(out.path(name), "w") as f:
            f.write("new\n")
    return out


def _contents(folder) -> dict[str, str]:
    return {name: (folder / name).read_text() for name in NAMES if (folder / name).exists()}


@pytest.fixture
def other_thread():
    """A second thread that does not block the signals, alive for the test."""
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait, daemon=True)
    thread.start()
    yield thread
    stop.set()
    thread.join()


@pytest.fixture
def signal_at_first_rename(monkeypatch):
    """Make the commit's first rename send ``signal_at_first_rename.signum`` to the process."""

    class Trigger:
        signum = signal.SIGINT
        sent = False

    replace = os.replace

    def replace_and_signal(src, dst):
        replace(src, dst)
        if not Trigger.sent:
            Trigger.sent = True
            os.kill(os.getpid(), Trigger.signum)
            time.sleep(0.2)  # the other thread takes the signal; the main thread runs on

    monkeypatch.setattr(_atomic.os, "replace", replace_and_signal)
    return Trigger


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_a_signal_taken_by_another_thread_comes_after_the_whole_set(
    tmp_path, other_thread, signal_at_first_rename, signum
):
    seen = []

    def handler(received, frame):
        seen.append((received, _contents(tmp_path)))
        raise KeyboardInterrupt

    previous = signal.signal(signum, handler)
    try:
        signal_at_first_rename.signum = signum
        out = _staged(tmp_path)
        with pytest.raises(KeyboardInterrupt):
            out.commit(NAMES)
    finally:
        signal.signal(signum, previous)
    assert signal_at_first_rename.sent
    assert seen == [(signum, dict.fromkeys(NAMES, "new\n"))]  # once, with the whole new set in place
    assert _contents(tmp_path) == dict.fromkeys(NAMES, "new\n")


def test_the_handlers_and_the_mask_come_back(tmp_path):
    before = {s: signal.getsignal(s) for s in _atomic._HELD}
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, set())
    _staged(tmp_path).commit(NAMES)
    assert {s: signal.getsignal(s) for s in _atomic._HELD} == before
    assert signal.pthread_sigmask(signal.SIG_BLOCK, set()) == mask
    assert _contents(tmp_path) == dict.fromkeys(NAMES, "new\n")


def test_an_ignored_signal_stays_ignored(tmp_path, other_thread, signal_at_first_rename):
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        signal_at_first_rename.signum = signal.SIGHUP
        _staged(tmp_path).commit(NAMES)
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)
    assert _contents(tmp_path) == dict.fromkeys(NAMES, "new\n")


def _state() -> tuple[dict, set]:
    """The handlers of the held signals and the calling thread's mask."""
    return {s: signal.getsignal(s) for s in _atomic._HELD}, signal.pthread_sigmask(signal.SIG_BLOCK, ())


def _interrupt_pending() -> None:
    """Mark SIGINT received, as its C handler does, without running the Python one.

    ``PyErr_SetInterrupt``: the next call that checks for signals (``pthread_sigmask`` after
    changing the mask, ``signal.signal`` before changing a handler) runs SIGINT's handler.
    """
    import ctypes

    ctypes.pythonapi.PyErr_SetInterrupt()


@pytest.fixture
def interrupt_inside(monkeypatch):
    """Make the ``nth`` call of ``signal.<name>`` inside the hold find a SIGINT pending.

    The truth is CPython's own: the handler runs inside that call (``pthread_sigmask``
    runs the pending handlers after its change, ``signal.signal`` before its change).
    """

    def arm(name: str, nth: int) -> None:
        real, calls = getattr(signal, name), []

        def wrapped(*args):
            calls.append(args)
            if len(calls) == nth:
                _interrupt_pending()
            return real(*args)

        monkeypatch.setattr(_atomic.signal, name, wrapped)

    return arm


@pytest.mark.parametrize(
    "name, nth",
    [
        ("pthread_sigmask", 2),  # the block: raised after the mask changed
        ("pthread_sigmask", 3),  # the restore
        ("signal", 1),  # the first swap to the recorder
        ("signal", 2),  # the second
        ("signal", 4),  # the first handler put back
        ("signal", 5),  # the second put back (the first is the original again)
    ],
)
def test_a_signal_pending_as_the_hold_starts_or_ends_leaves_no_mask_or_handler_behind(
    tmp_path, interrupt_inside, name, nth
):
    """Held out: a SIGINT pending at the first ``pthread_sigmask`` left the signals blocked for good.

    Wherever the KeyboardInterrupt comes out, the handlers and the thread's mask are those
    of before, and the folder holds the old set or the new one, never a mix.
    """
    before = _state()
    out = _staged(tmp_path)
    interrupt_inside(name, nth)
    try:
        out.commit(NAMES)
    except KeyboardInterrupt:
        pass
    finally:
        out.abort()
    assert _state() == before
    assert _contents(tmp_path) in (dict.fromkeys(NAMES, "old\n"), dict.fromkeys(NAMES, "new\n"))


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
@pytest.mark.parametrize("how", ["abort", "commit"])
def test_a_second_signal_during_the_cleanup_leaves_no_staging_folder(tmp_path, monkeypatch, signum, how):
    """A signal as the staging folder is being removed: delivered after, the folder gone, its lock released.

    Held out (round four): ``planner run`` sent SIGINT then SIGTERM 50 ms later exited 130 with
    its staging folder left in ``--out`` (the second signal's KeyboardInterrupt cut the removal
    short). The signal is sent here from the removal itself.
    """
    out = _staged(tmp_path)
    rmtree = _atomic.shutil.rmtree
    sent = []

    def rmtree_after_a_signal(path, *args, **kwargs):
        if not sent:
            sent.append(signum)
            os.kill(os.getpid(), signum)
        return rmtree(path, *args, **kwargs)

    def handler(received, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signum, handler)
    monkeypatch.setattr(_atomic.shutil, "rmtree", rmtree_after_a_signal)
    try:
        with pytest.raises(KeyboardInterrupt):
            out.abort() if how == "abort" else out.commit(NAMES)
    finally:
        signal.signal(signum, previous)
    assert sent == [signum]
    assert not os.path.exists(out.stage) and out._lock is None
    assert sorted(os.listdir(tmp_path)) == NAMES
    assert _contents(tmp_path) == dict.fromkeys(NAMES, "old\n" if how == "abort" else "new\n")
