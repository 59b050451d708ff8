"""C sources compiled by the system compiler, once per machine, into a cache folder.

Two parts of the toolkit run compiled C when a compiler is available: the hand-cost
derivatives of the trajectory optimizer (CasADi-generated, :mod:`planner.trajopt.nlp`) and
the θ1 search of the ARMAR IK (hand-written, :mod:`planner.ik.native`). Both are built
at first use with ``cc`` (or ``gcc``) and kept under ``$PLANNER_CACHE_DIR`` (else
``$XDG_CACHE_HOME/planner``, else ``~/.cache/planner``), named by a hash of the source and
flags, so a changed source is rebuilt and never mixed up with an old library.
``PLANNER_COMPILE=0`` turns compiling off; callers then fall back to their pure-Python
(or CasADi virtual machine) paths, which compute the same results more slowly.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess

from planner._atomic import atomic_path

__all__ = ["cache_dir", "compile_enabled", "compile_library"]


def cache_dir() -> str:
    """Folder of the compiled libraries: $PLANNER_CACHE_DIR, else $XDG_CACHE_HOME/planner,
    else ~/.cache/planner."""
    if os.environ.get("PLANNER_CACHE_DIR"):
        return os.environ["PLANNER_CACHE_DIR"]
    return os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "planner")


def compile_enabled() -> bool:
    """False when the environment sets PLANNER_COMPILE=0."""
    return os.environ.get("PLANNER_COMPILE", "1") != "0"


def compile_library(source: str, name: str, *, flags: str, salt: str = "") -> str | None:
    """Path of the shared library built from the C file ``source`` with ``flags``.

    Built once (atomically: a concurrent build never leaves a partial file) and cached
    as ``<cache_dir>/<name>-<hash>.so``, the hash covering the source, ``salt`` (e.g. a
    code generator's version) and the flags. None when compiling is disabled, no
    compiler is found or the build fails.
    """
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None or not compile_enabled():
        return None
    try:
        with open(source, "rb") as fh:
            digest = hashlib.sha256(fh.read() + salt.encode() + flags.encode()).hexdigest()[:20]
        library = os.path.join(cache_dir(), f"{name}-{digest}.so")
        if not os.path.exists(library):
            with atomic_path(library, suffix=".so") as tmp:
                subprocess.run(
                    [compiler, *flags.split(), source, "-o", tmp, "-lm"],
                    check=True,
                    capture_output=True,
                    timeout=600,
                )
        return library
    except (OSError, subprocess.SubprocessError):
        return None
