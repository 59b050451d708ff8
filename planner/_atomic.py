"""Write files, and sets of files, atomically; hold an output folder; clean up after a killed run.

A file goes to a temporary file beside the target, then is renamed; a set of files is
written as a whole (:class:`OutputSet`). A staging folder, or a folder a command writes
into (:class:`FolderLock`), is held by an advisory lock (``flock``) on a file in it, taken
by the process that owns it: the kernel releases the lock when that process ends,
however it ends (even ``SIGKILL``), so a later run can tell a staging folder left by a
killed run (its lock is free) from one in use (its lock is held) without trusting a
recorded process id, which the system may have given to another process since. The
owner's pid is written into the lock file all the same, for the messages.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import tempfile
import threading

from planner import _stop

try:
    import fcntl
except ImportError:  # no flock (Windows): no lock is taken, none is ever found free
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "atomic_path",
    "write_reason",
    "inside",
    "FolderLock",
    "OutputSet",
    "remove_stale_stages",
    "STAGE_PREFIX",
]

STAGE_PREFIX = ".planner-tmp-"  # a staging folder in use (or left by a killed run)
_NEW_PREFIX = ".planner-new-"  # a staging folder before its lock is taken (microseconds)
_OWNER = ".planner-owner"  # the lock file inside a staging folder
_HELD = {signal.SIGINT, signal.SIGTERM, *([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])}


@contextlib.contextmanager
def atomic_path(path, suffix: str = ""):
    """Yield a temporary path in the target's folder; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left untouched.
    ``suffix`` keeps an extension some writers need (NumPy appends ``.npz`` otherwise).
    A ``path`` that is a folder is refused (IsADirectoryError) before anything is written.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file", path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=folder)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file ordinary permissions
        _stop.check()  # a stop signal that a library swallowed: the old file stays
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def inside(root, path) -> str:
    """Resolve ``path`` (symbolic links followed) and prove that it lies under ``root``.

    Returns the resolved path; else raises :class:`~planner.errors.InvalidInput`.
    """
    from planner.errors import InvalidInput

    base = os.path.realpath(root)
    full = os.path.realpath(os.path.join(base, path))
    if os.path.commonpath([base, full]) != base or full == base:
        raise InvalidInput(f"refusing to write {path!r}: it is not inside the output folder {root}")
    return full


def _try_lock(path: str, *, create: bool) -> tuple[int, bool] | None:
    """Open the lock file ``path`` and take its exclusive ``flock`` without waiting.

    Returns (the open descriptor, which holds the lock until it is closed or its process
    ends; True), or (the descriptor, False) where the file system has no locks; None when
    another open file holds the lock, or (``create`` False) when there is no such file.
    """
    flags = os.O_RDWR | getattr(os, "O_CLOEXEC", 0) | (os.O_CREAT if create else 0)
    try:
        fd = os.open(path, flags, 0o644)
    except FileNotFoundError:
        if create:
            raise
        return None
    if fcntl is None:
        return fd, False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except OSError as exc:
        if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL):
            os.close(fd)
            raise
        return fd, False
    return fd, True


@contextlib.contextmanager
def _directory_held(folder: str):
    """Hold an exclusive ``flock`` on the folder itself (its directory descriptor), waiting for it.

    Two runs that moved their sets into one folder at the same moment interleaved their renames:
    a mixed set, and an OSError (a non-empty folder in the way) that left a staging folder (1 in
    100 tries of two ``OutputSet`` commits started together). The lock is on the directory, so
    the folder gains no file; where the file system has no locks, none is taken.
    """
    fd = None
    if fcntl is not None:
        with contextlib.suppress(OSError):
            fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        if fd is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError as exc:
                if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EINVAL):
                    raise
        yield
    finally:
        if fd is not None:
            os.close(fd)


def _owner_pid(path: str) -> int | None:
    """Return the pid written in the lock file ``path``, or None."""
    try:
        with open(path, encoding="ascii") as fh:
            return int(fh.read(32).strip())
    except (OSError, ValueError):
        return None


class FolderLock:
    """Exclusive hold of a folder by one process: an ``flock`` on the lock file ``path``.

    ``FolderLock.acquire(path)`` returns the lock, or None while another process (or
    another open lock in this one) holds it; :attr:`owner` then reads the holder's pid.
    The lock file stays in place (removing it would let a waiting process lock a file no
    longer in the folder); only the lock is released, by :meth:`release` or when the
    process ends.
    """

    def __init__(self, path: str, fd: int):
        self.path = path
        self._fd: int | None = fd

    @classmethod
    def acquire(cls, path) -> FolderLock | None:
        """Take the lock ``path`` (the file created if missing) and write this process's pid into it."""
        path = os.fspath(path)
        got = _try_lock(path, create=True)
        if got is None:
            return None
        fd = got[0]  # unlocked where the file system has no locks: then nothing is protected
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        return cls(path, fd)

    @staticmethod
    def owner(path) -> int | None:
        """Return the pid of the process that last took the lock ``path`` (None if unknown)."""
        return _owner_pid(os.fspath(path))

    def release(self) -> None:
        """Release the lock (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def remove_stale_stages(folder) -> list[str]:
    """Remove the staging folders of ``folder`` whose owner process has ended; return their paths.

    A staging folder (``.planner-tmp-*``, or ``.planner-new-*`` of a run killed while it
    was being created) is stale when its lock file ``.planner-owner`` exists and its lock
    can be taken: the owner is gone (a live owner holds it). It is removed while that lock
    is held, so two cleaners never race. A staging folder without a lock file (one written
    by an older version of the toolkit), or on a file system without locks, is left alone:
    nothing proves it stale.
    """
    folder = os.fspath(folder)
    removed: list[str] = []
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    for name in names:
        if not name.startswith((STAGE_PREFIX, _NEW_PREFIX)):
            continue
        stage = os.path.join(folder, name)
        if os.path.islink(stage) or not os.path.isdir(stage):
            continue
        try:
            got = _try_lock(os.path.join(stage, _OWNER), create=False)
        except OSError:
            continue
        if got is None:
            continue
        fd, locked = got
        if not locked:  # no locks on this file system: nothing proves the owner gone
            os.close(fd)
            continue
        try:
            shutil.rmtree(stage, ignore_errors=True)
        finally:
            os.close(fd)
        if not os.path.lexists(stage):
            removed.append(stage)
    return removed


def write_reason(exc: OSError, path: str) -> str:
    """Return why writing ``path`` failed: the OS's reason, or the file that stands where a folder must.

    A folder on the path that is a file makes ``os.makedirs`` fail with "File exists" (or the
    open with "Not a directory"), which names neither the file nor the fault.
    """
    folder = os.path.dirname(os.path.abspath(path))
    while folder and not os.path.exists(folder):
        folder = os.path.dirname(folder)
    if folder and not os.path.isdir(folder):
        return f"{folder} is a file, not a folder"
    return exc.strerror or " ".join(str(exc).split())[:200] or type(exc).__name__


def _new_stage(folder: str) -> tuple[str, int]:
    """Create a staging folder ``folder/.planner-tmp-*`` already holding its owner lock.

    Created as ``.planner-new-*``, locked, then renamed: a ``.planner-tmp-*`` folder is
    locked from the moment it has that name. The lock file, too, gets its name
    ``.planner-owner`` only once it is locked: created under another name, a cleaner in
    another run found it between its creation and its ``flock``, took the free lock, and
    removed the new folder (14 of 1,200 stagings by four processes into one folder failed so).
    Returns (its path, the lock's descriptor).
    """
    new = tempfile.mkdtemp(prefix=_NEW_PREFIX, dir=folder)
    fd = None
    try:
        unnamed = os.path.join(new, _OWNER + "-unnamed")
        got = _try_lock(unnamed, create=True)
        if got is None:  # cannot happen: nobody else knows this folder yet
            raise OSError(errno.EAGAIN, "cannot lock a new staging folder", new)
        fd = got[0]
        os.write(fd, f"{os.getpid()}\n".encode())
        os.rename(unnamed, os.path.join(new, _OWNER))
        stage = os.path.join(folder, STAGE_PREFIX + os.path.basename(new)[len(_NEW_PREFIX) :])
        os.rename(new, stage)
    except BaseException:
        if fd is not None:
            os.close(fd)
        shutil.rmtree(new, ignore_errors=True)
        raise
    return stage, fd


def _record(held: list[int]):
    """Return a signal handler that only appends the signal's number to ``held``."""
    return lambda signum, frame: held.append(signum)


def _set_handler(signum: int, handler) -> None:
    """Install ``handler`` for ``signum``, even when a pending signal's handler raises on the way.

    ``signal.signal`` first runs the handlers of the signals already received (a
    KeyboardInterrupt from SIGINT's) and only then installs: when that raises, nothing was
    installed, so it is installed now, and the exception is passed on.
    """
    try:
        signal.signal(signum, handler)
    except BaseException:
        signal.signal(signum, handler)
        raise


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT, SIGTERM and SIGHUP back while the block runs; deliver them after it.

    Two layers. The block's thread blocks the signals (``pthread_sigmask``), so the kernel
    gives one that arrives to another thread of the process, if there is one (a BLAS pool's,
    a library's). Python then runs its handler in the main thread all the same, at its next
    instruction: so in the main thread the handlers of the three signals (Python handlers,
    or the default action) are also replaced for the block by one that only records the
    signal. After the block the mask is lifted (a signal it held is delivered then, to the
    recorder), the handlers are put back, and each recorded signal is raised again
    (``signal.raise_signal``): it takes its usual course, once the block is complete (a
    handler that raises ends the replay). Ignored signals stay ignored; outside the main
    thread only the mask applies.

    A signal that arrived just before is handled inside the calls that set this up or undo
    it: ``pthread_sigmask`` runs the pending handlers after changing the mask, and
    ``signal.signal`` before changing a handler. A SIGINT pending there raised
    KeyboardInterrupt out of the first ``pthread_sigmask``, before its previous mask was
    known, and the thread kept the three signals blocked for good (a later Ctrl-C or
    SIGTERM never delivered), or out of one handler swap, leaving the recorder as SIGHUP's
    handler. So the mask is read before it is changed, and the mask is restored and every
    handler put back whatever raises on the way; that exception is passed on after.
    """
    blocking = hasattr(signal, "pthread_sigmask")
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, ()) if blocking else None  # read: nothing changes
    held: list[int] = []
    previous: dict = {}
    try:
        if blocking:
            signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
        if threading.current_thread() is threading.main_thread():
            for signum in _HELD:
                handler = signal.getsignal(signum)
                if callable(handler) or handler == signal.SIG_DFL:
                    previous[signum] = handler  # before the swap: put back even if the swap raises
                    signal.signal(signum, _record(held))
        yield
    finally:
        error: BaseException | None = None
        if mask is not None:  # first, while the recorders are in place: a signal it lets in is recorded
            try:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            except BaseException as exc:  # not a recorder's: before or after the change; again is harmless
                error = exc
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for signum, handler in previous.items():
            try:
                _set_handler(signum, handler)
            except BaseException as exc:  # a signal whose handler is back: the others go back first
                error = error or exc
        if error is not None:
            raise error
        for signum in dict.fromkeys(held):
            signal.raise_signal(signum)


class OutputSet:
    """A set of files and folders written as a whole into ``folder``.

    A reader sees either the previous set or the complete new one, never a mix.

    Entries are written into a hidden staging folder ``folder/.planner-tmp-*``
    (:meth:`path`), locked by this process (module docstring); :meth:`commit` then moves
    the previous entries of the set aside (into the staging folder), moves the new ones in
    (renames on one file system, with SIGINT, SIGTERM and SIGHUP held back) and deletes
    the staging folder with the previous entries. :meth:`abort` (or leaving a ``with``
    block by an exception) deletes the staging folder and any folder the set created,
    leaving the previous set as it was. Creating the folder and the staging folder happens
    in the constructor, so an unusable ``folder`` (a file, read-only, ``/proc``) is found
    before any work is done; the constructor also removes the staging folders that killed
    runs left in ``folder`` (:func:`remove_stale_stages`), never one in use.
    """

    def __init__(self, folder):
        folder = os.path.abspath(os.fspath(folder))
        if os.path.exists(folder) and not os.path.isdir(folder):
            raise NotADirectoryError(20, "not a folder", folder)
        self.created = []
        missing, probe = [], folder
        while not os.path.exists(probe):
            missing.append(probe)
            probe = os.path.dirname(probe)
        for d in reversed(missing):
            os.mkdir(d)
            self.created.append(d)
        self.folder = folder
        try:
            self.stage, self._lock = _new_stage(folder)
        except OSError:
            self._remove_created()
            raise
        remove_stale_stages(folder)

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is not None:
            self.abort()
        return False

    def path(self, relative: str) -> str:
        """Return the staging path of ``relative`` (proven inside the set); its folder is created."""
        full = inside(self.stage, relative)
        os.makedirs(os.path.dirname(full), exist_ok=True)
        return full

    def commit(self, entries) -> list[str]:
        """Replace the entries ``entries`` (top-level names) of ``folder`` by the staged ones.

        An entry not staged is removed. Returns the final paths of the staged ones. A stop
        signal that a library swallowed (:func:`planner._stop.check`) raises KeyboardInterrupt
        first, before anything moves.
        """
        _stop.check()
        names = [os.path.basename(inside(self.folder, e)) for e in entries]
        old = tempfile.mkdtemp(prefix=".planner-old-", dir=self.stage)
        with _signals_held(), _directory_held(self.folder):  # one set at a time moves into the folder
            for name in names:
                if os.path.lexists(os.path.join(self.folder, name)):
                    os.replace(os.path.join(self.folder, name), os.path.join(old, name))
            written = []
            for name in names:
                src = os.path.join(self.stage, name)
                if os.path.lexists(src):
                    os.replace(src, os.path.join(self.folder, name))
                    written.append(os.path.join(self.folder, name))
            self.created = []  # the folder now holds the set: abort must not remove it
        self._remove_stage()
        return written

    def abort(self) -> None:
        """Delete the staging folder and the folders this set created."""
        self._remove_stage()
        self._remove_created()

    def _remove_stage(self) -> None:
        """Delete the staging folder and release its lock, with the stop signals held back.

        A second signal (SIGTERM 50 ms after Ctrl-C: a supervisor's stop) used to cut the
        removal short, leaving the staging folder for the next run to clean up; it is
        delivered once the folder is gone (:func:`_signals_held`).
        """
        with _signals_held():
            shutil.rmtree(self.stage, ignore_errors=True)
            if self._lock is not None:
                os.close(self._lock)
                self._lock = None

    def _remove_created(self) -> None:
        for d in reversed(self.created):
            try:
                os.rmdir(d)
            except OSError:
                break
        self.created = []
