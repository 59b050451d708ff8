"""The shipped problem suite: where its files are, and resolving a name to a file.

The files live in the repository's top-level ``problems/`` directory. They reach the
installed package as ``planner/problems/data/`` (a symbolic link in the source tree
that the wheel build follows, so a plain ``pip install .`` copies the files); in a
source checkout without symbolic links the top-level directory is used directly.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from planner.errors import ProblemFileError

__all__ = ["shipped_dir", "shipped", "read_table", "missing_packages", "resolve"]


def shipped_dir() -> Path:
    """Return the directory holding the shipped ``*.toml`` problems (and their URDF files)."""
    here = Path(__file__).resolve().parent
    for folder in (here / "data", here.parent.parent / "problems"):
        if folder.is_dir() and any(folder.glob("*.toml")):
            return folder
    raise ProblemFileError(
        f"the shipped problems are missing from the installation (looked in {here / 'data'})"
    )


def shipped() -> list[str]:
    """Names of the shipped problems (file stems), sorted."""
    return sorted(p.stem for p in shipped_dir().glob("*.toml"))


def read_table(name: str) -> dict:
    """Return the TOML table of the shipped problem ``name``, not validated.

    What :func:`planner.problems.load` reads; for describing a problem that cannot be
    loaded here (its data package is missing, :func:`missing_packages`).
    """
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # Python 3.10
        import tomli as tomllib

    with open(shipped_dir() / f"{name}.toml", "rb") as fh:
        return tomllib.load(fh)


def missing_packages() -> dict[str, str]:
    """Return the shipped problems whose URDF is in a data package that is not installed.

    As {name: package} (``robot.package`` of the file; ``pip install 'reach-planner[robots]'``
    brings them).
    """
    import importlib.metadata

    out = {}
    for name in shipped():
        package = read_table(name).get("robot", {}).get("package")
        if isinstance(package, str):
            try:
                importlib.metadata.distribution(package)
            except importlib.metadata.PackageNotFoundError:
                out[name] = package
    return out


def resolve(path_or_name) -> str:
    """Return the path to a problem file.

    ``path_or_name`` itself when it is an existing file (a folder is refused); else the
    shipped problem of that name, given bare (``hoap2_central_reach``, with or without ``.toml``) or as the
    repository path ``problems/<name>.toml`` (so the README's commands work from any
    directory).
    """
    text = os.fspath(path_or_name)
    if os.path.isfile(text):
        return text
    if os.path.isdir(text):
        raise ProblemFileError(
            f"{text}: is a folder, not a problem file (give a .toml file or a shipped problem's name)",
            path=text,
        )
    if os.path.exists(text):  # a device, a FIFO, a socket: never opened (a FIFO would block)
        raise ProblemFileError(f"{text}: not a regular file (a device, a FIFO or a socket)", path=text)
    parts = Path(text).parts
    bare = len(parts) == 1 or (len(parts) == 2 and parts[0] == "problems")
    stem = parts[-1][:-5] if parts and parts[-1].endswith(".toml") else (parts[-1] if parts else "")
    candidate = shipped_dir() / f"{stem}.toml"
    if bare and candidate.is_file():
        return str(candidate)
    names = ", ".join(shipped())
    raise ProblemFileError(
        f"{text}: no such problem file, and no shipped problem of that name (shipped: {names})", path=text
    )
