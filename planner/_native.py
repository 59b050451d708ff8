"""C sources compiled by the system compiler, once per machine, into a checked cache folder.

Parts of the toolkit run compiled C: the hand-cost derivatives of the trajectory optimizer
(CasADi-generated for each arm, :mod:`planner.trajopt.nlp`) and the hand-written kernels of
the IK (the θ1 search of ARMAR, :mod:`planner.ik.armar.native`, the q7 search of the Panda,
the arm-angle search of SRS arms, the numeric IK) and the sphere-pair distance kernel of the
collision model (:mod:`planner.collision.distance`), which are also built into the wheel when
the package is built. The same
folder keeps the trajectory optimizer's built NLPs, serialized by CasADi
(:func:`store_checked`, :func:`read_checked`). What is compiled at run time is kept under
``$PLANNER_CACHE_DIR`` (else ``$XDG_CACHE_HOME/planner``, else ``~/.cache/planner``), named
by a hash of the source and flags, so a changed source is rebuilt and never mixed up with
an old library. ``PLANNER_COMPILE=0`` turns compiling off; callers then fall back to their
pure-Python (or CasADi virtual machine) paths, which compute the same results more slowly.

Loading a shared library runs its code, so the cache is checked before anything in it is
loaded:

* the folder is created owner-only (mode 0700) and must be owned by the current user and
  not writable by group or others;
* every library is written with a ``<library>.sha256`` record of its content, and its
  content is hashed again and compared before the library is returned; a library that
  fails the check is rebuilt, never loaded.

A folder that fails its check is not used at all: the callers take their Python paths and
:func:`cache_problem` says why. Data files (the serialized NLPs) follow the same rules: an
owner-only file beside its ``.sha256`` record, read once and hashed as read before use.

The folder does not grow without end: each library's modification time is set when it is
used, and when a new library is built, those of the same name unused for ``UNUSED_DAYS``
days (other versions of the source, or arms no longer planned for) are removed, with the
temporary files of builds killed more than a day ago. The serialized NLPs have their own
bound (:func:`planner.trajopt.nlp._evict`).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import hashlib
import importlib.machinery
import os
import shutil
import signal
import stat
import subprocess
import time
import warnings

from planner._atomic import atomic_path
from planner.errors import PlannerWarning

__all__ = [
    "AVX2_FLAGS",
    "cache_dir",
    "cache_problem",
    "compile_enabled",
    "compile_library",
    "cpu_runs_avx2",
    "file_digest",
    "load_library",
    "packaged_library",
    "read_checked",
    "store_checked",
    "trusted_library",
]

UNUSED_DAYS = 30.0
"""A cached library unused for this many days [d] is removed when a library of its name is built."""


#: The flags of the AVX2 builds (the collision kernel's, the trajectory optimizer's derivatives):
#: VEX-encoded instructions, no fused multiply-add, so every double is the same IEEE operation in
#: the same order as in the baseline build and the two agree bit for bit.
AVX2_FLAGS = "-mavx2 -ffp-contract=off"


@functools.cache
def cpu_runs_avx2() -> bool:
    """Tell whether this CPU and its OS run AVX2 instructions (NumPy's run-time CPU detection).

    False where NumPy does not say (another architecture, or a NumPy without the table). Asked
    once per process (every NLP cache key asks it, through the derivatives' flags).
    """
    import importlib

    for module in ("numpy._core._multiarray_umath", "numpy.core._multiarray_umath"):  # NumPy 2, 1
        try:
            features = getattr(importlib.import_module(module), "__cpu_features__", None)
        except ImportError:
            continue
        if isinstance(features, dict):
            return bool(features.get("AVX2", False))
    return False


def cache_dir() -> str:
    """Return the folder of the compiled libraries.

    $PLANNER_CACHE_DIR, else $XDG_CACHE_HOME/planner, else ~/.cache/planner.
    """
    if os.environ.get("PLANNER_CACHE_DIR"):
        return os.environ["PLANNER_CACHE_DIR"]
    return os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "planner")


def compile_enabled() -> bool:
    """Return False when the environment sets PLANNER_COMPILE=0."""
    return os.environ.get("PLANNER_COMPILE", "1") != "0"


def file_digest(path: str) -> str:
    """SHA-256 of a file's content, as 64 hex digits."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def cache_problem(folder: str | None = None) -> str | None:
    """Why the cache folder cannot be trusted (a sentence), or None when it can.

    Creates the folder (mode 0700) when it does not exist. It must be a real directory
    (not a symbolic link), owned by the current user, and not writable by group or others.
    """
    folder = cache_dir() if folder is None else folder
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        st = os.lstat(folder)
    except OSError as exc:
        return f"the cache folder {folder} cannot be created or read ({exc.strerror})"
    if not stat.S_ISDIR(st.st_mode):
        return f"the cache folder {folder} is not a directory (a symbolic link or a file)"
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return f"the cache folder {folder} is owned by another user (uid {st.st_uid})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"the cache folder {folder} is writable by other users (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def trusted_library(library: str, digest: str | None = None) -> bool:
    """Check a compiled library before it is loaded (:func:`_trusted`), and its SHA-256 when given.

    A library that passes is marked used (:func:`_used`). The content is hashed once, for both.
    """
    content = _checked_digest(library)
    if content is None or (digest is not None and content != digest):
        return False
    _used(library)
    return True


def _trusted(library: str) -> bool:
    """Check that the library exists, is a regular file not writable by others, and matches its record."""
    return _checked_digest(library) is not None


def _checked_digest(library: str) -> str | None:
    """Return the SHA-256 of the library when it passes :func:`_trusted`'s checks, else None."""
    try:
        st = os.lstat(library)
        with open(library + ".sha256", encoding="ascii") as fh:
            recorded = fh.read().strip()
    except (OSError, UnicodeDecodeError):
        return None
    if not stat.S_ISREG(st.st_mode) or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return None
    content = file_digest(library)
    return content if content == recorded else None


def store_checked(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` (owner-only, atomically) and then its ``<path>.sha256`` record.

    Raises OSError when the file cannot be written (the callers then keep no copy).
    """
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    os.chmod(path, 0o600)
    with atomic_path(path + ".sha256") as tmp_record:
        with open(tmp_record, "w", encoding="ascii") as fh:
            fh.write(hashlib.sha256(data).hexdigest() + "\n")
    os.chmod(path + ".sha256", 0o600)


def read_checked(path: str, *, digest: str | None = None) -> bytes | None:
    """Return the content of ``path`` when it can be trusted, else None.

    Trusted: a regular file (not a symbolic link) not writable by group or others, whose
    SHA-256 (of the bytes read here, the ones returned) equals its ``<path>.sha256`` record,
    and ``digest`` when one is given.
    """
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return None
        with open(path + ".sha256", encoding="ascii") as fh:
            recorded = fh.read().strip()
        with open(path, "rb") as fh:
            data = fh.read()
    except (OSError, UnicodeDecodeError):
        return None
    if digest is not None and recorded != digest:
        return None
    return data if hashlib.sha256(data).hexdigest() == recorded else None


def compile_library(source: str, name: str, *, flags: str, salt: str = "") -> str | None:
    """Path of the shared library built from the C file ``source`` with ``flags``.

    Built once (atomically: a concurrent build never leaves a partial file) and cached
    as ``<cache_dir>/<name>-<hash>.so``, the hash covering the source, ``salt`` (e.g. a
    code generator's version) and the flags, beside its content record
    ``<name>-<hash>.so.sha256``. A cached library is returned only after its content has
    been checked against the record (else it is rebuilt). None when compiling is
    disabled, no compiler is found, the cache folder fails :func:`cache_problem`, or the
    build fails.
    """
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None or not compile_enabled():
        return None
    folder = cache_dir()
    if cache_problem(folder) is not None:
        return None
    try:
        with open(source, "rb") as fh:
            digest = hashlib.sha256(fh.read() + salt.encode() + flags.encode()).hexdigest()[:20]
        library = os.path.join(folder, f"{name}-{digest}.so")
        if _trusted(library):
            _used(library)
            return library
        with atomic_path(library, suffix=".so") as tmp:
            _run_compiler([compiler, *flags.split(), source, "-o", tmp, "-lm"], timeout=600)
            record = file_digest(tmp)
        os.chmod(library, 0o700)  # owner-only, whatever the umask
        with atomic_path(library + ".sha256") as tmp_record:
            with open(tmp_record, "w", encoding="ascii") as fh:
                fh.write(record + "\n")
        os.chmod(library + ".sha256", 0o600)
        _evict_unused(folder, name, keep=library)
        return library if _trusted(library) else None
    except (OSError, subprocess.SubprocessError):
        return None


def _used(path: str) -> None:
    """Set the modification time of ``path`` to now: it was used (:func:`_evict_unused` keeps it)."""
    try:
        os.utime(path)
    except OSError:
        pass  # a read-only cache stays as it is


def _evict_unused(folder: str, name: str, *, keep: str) -> None:
    """Remove the libraries ``<name>-<hash>.so`` of ``folder`` unused for UNUSED_DAYS, with their records.

    ``keep`` (the library just built) stays whatever its time. Also removes the temporary
    files (``.tmp-*``) older than a day: what a build or write killed by SIGKILL left behind (a
    younger one may be a concurrent build's). A file that another process removes first, or
    that cannot be removed, is skipped.
    """
    now = time.time()
    stale = [
        path
        for path in glob.glob(os.path.join(glob.escape(folder), f"{glob.escape(name)}-{'[0-9a-f]' * 20}.so"))
        if path != keep and _age(path, now) > UNUSED_DAYS * 86400.0
    ]
    temporary = glob.glob(os.path.join(glob.escape(folder), ".tmp-*"))
    stale += [path for path in temporary if _age(path, now) > 86400.0]
    for path in stale:
        for victim in (path, path + ".sha256"):
            try:
                os.remove(victim)
            except OSError:
                pass


def _age(path: str, now: float) -> float:
    """Seconds since ``path`` was last modified (0 for a path that is gone or not a regular file)."""
    try:
        st = os.lstat(path)
    except OSError:
        return 0.0
    return now - st.st_mtime if stat.S_ISREG(st.st_mode) else 0.0


def _run_compiler(argv: list[str], *, timeout: float) -> None:
    """Run the compiler ``argv`` in a process group of its own, its output captured.

    A compiler driver starts its passes (``cc1``, ``as``, ``ld``) as children; killing the
    driver alone, as :func:`subprocess.run` does on a timeout or Ctrl-C, leaves them running
    after the command has ended. So whatever ends the wait early (a timeout, KeyboardInterrupt
    from SIGINT, SIGTERM or SIGHUP) kills the whole group before it is passed on. Raises
    :class:`subprocess.CalledProcessError` when the compiler fails and
    :class:`subprocess.TimeoutExpired` after ``timeout`` [s].
    """
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        proc.communicate(timeout=timeout)
    except BaseException:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass  # the group has already ended
        proc.communicate()
        raise
    if proc.returncode != 0:
        raise subprocess.CalledProcessError(proc.returncode, argv)


def packaged_library(source: str, name: str) -> str | None:
    """Path of the library built from ``source`` when the package was built, or None.

    setup.py builds ``<package>/_<name>*.so`` (an extension suffix of this Python) with the
    SHA-256 of the source compiled in, returned by its function ``<name>_source_sha256``;
    a library built from another version of the source (an editable install whose C file
    changed since) is not returned.
    """
    folder = os.path.dirname(os.path.abspath(source))
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        for path in sorted(glob.glob(os.path.join(folder, f"_{name}{suffix}"))):
            try:
                lib = ctypes.CDLL(path)
                get = getattr(lib, f"{name}_source_sha256")
            except (OSError, AttributeError):
                continue
            get.restype = ctypes.c_char_p
            try:
                built_from = (get() or b"").decode("ascii")
            except UnicodeDecodeError:
                continue
            if built_from == file_digest(source):
                return path
    return None


_WARNED: set[str] = set()


def load_library(source: str, name: str, *, flags: str, what: str) -> ctypes.CDLL | None:
    """Load the compiled form of the C file ``source``.

    The library built with the package, else one compiled now into the cache
    (:func:`compile_library`), else None (always None with ``PLANNER_COMPILE=0``, which
    selects the Python implementations).

    When it is None, a :class:`~planner.errors.PlannerWarning` says once per process that
    ``what`` (e.g. "the θ1 search of ArmarIK") runs in Python, and why.
    """
    path = packaged_library(source, name) if compile_enabled() else None
    if path is None:
        path = compile_library(source, name, flags=flags)
    if path is not None:
        try:
            return ctypes.CDLL(path)
        except OSError:
            pass
    if name not in _WARNED:
        _WARNED.add(name)
        if not compile_enabled():
            why = "PLANNER_COMPILE=0 is set"
        elif shutil.which("cc") is None and shutil.which("gcc") is None:
            why = "the package was installed without it and no C compiler (cc) is on PATH"
        elif (problem := cache_problem()) is not None:
            why = problem
        else:
            why = "building it failed"
        warnings.warn(
            f"{what} runs in its Python implementation (slower; same results): the compiled "
            f"library is not available because {why}",
            PlannerWarning,
            stacklevel=3,
        )
    return None
