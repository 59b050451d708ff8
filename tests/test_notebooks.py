"""The notebooks run from top to bottom (small settings: PLANNER_FAST=1).

In a single-process run they run in one child process started right after collection
(:func:`start_early`, called by the suite's conftest), so that their ~55 s overlap the tests
before this file on the machine's other core; each test waits for its notebook's result. In a
pytest-xdist worker each test executes its own notebook. ``python
tests/test_notebooks.py FOLDER`` is that child: it executes every notebook in turn and writes
each executed notebook (or its error) into FOLDER.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
CELL_SECONDS = 300  # a cell longer than this is an error (nbclient's timeout)

#: The child process and its folder, once started (:func:`start_early`).
_RUN: list = []


def _execute(path: Path, folder: Path) -> None:
    """Execute notebook ``path`` in a folder of its own.

    Writes ``<stem>.ipynb`` (executed) or ``<stem>.error`` (the traceback), then ``<stem>.done``.
    """
    work = folder / path.stem
    work.mkdir()
    try:
        nb = nbformat.read(path, as_version=4)
        client = nbclient.NotebookClient(
            nb, timeout=CELL_SECONDS, kernel_name="python3", resources={"metadata": {"path": str(work)}}
        )
        client.execute()
        nbformat.write(nb, folder / f"{path.stem}.ipynb")
    except Exception:
        (folder / f"{path.stem}.error").write_text(traceback.format_exc())
    (folder / f"{path.stem}.done").touch()


def start_early() -> None:
    """Start the child that executes every notebook (once), in a session of its own."""
    if _RUN:
        return
    folder = Path(tempfile.mkdtemp(prefix="planner-notebooks-"))
    env = dict(os.environ, PLANNER_FAST="1")
    with open(folder / "stderr", "w") as err:
        proc = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), str(folder)],
            stdout=subprocess.DEVNULL,
            stderr=err,
            env=env,
            start_new_session=True,
        )
    _RUN.extend([proc, folder])


def stop_early() -> None:
    """End the child of :func:`start_early` with its kernels, and remove its folder."""
    if _RUN:
        proc, folder = _RUN
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        shutil.rmtree(folder, ignore_errors=True)
        _RUN.clear()


def _executed_here(path: Path, monkeypatch):
    """Execute ``path`` in this process's kernel (a pytest-xdist worker: its tests are split)."""
    monkeypatch.setenv("PLANNER_FAST", "1")
    folder = Path(tempfile.mkdtemp(prefix="planner-notebook-"))
    try:
        _execute(path, folder)
        error = folder / f"{path.stem}.error"
        if error.exists():
            pytest.fail(f"{path.name} failed:\n{error.read_text()[-3000:]}")
        return nbformat.read(folder / f"{path.stem}.ipynb", as_version=4)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _result(path: Path, monkeypatch):
    """The executed notebook of ``path`` from the child, waiting for it; fails with its error.

    In a pytest-xdist worker (the notebooks' tests split between workers) each is executed by
    the test itself instead (:func:`_executed_here`).
    """
    if not _RUN and os.environ.get("PYTEST_XDIST_WORKER"):
        return _executed_here(path, monkeypatch)
    start_early()
    proc, folder = _RUN
    deadline = time.monotonic() + CELL_SECONDS * 20
    while not (folder / f"{path.stem}.done").exists():
        if proc.poll() is not None and not (folder / f"{path.stem}.done").exists():
            pytest.fail(
                f"the notebooks' child ended ({proc.returncode}): {(folder / 'stderr').read_text()[-3000:]}"
            )
        if time.monotonic() > deadline:
            pytest.fail(f"{path.name} did not finish")
        time.sleep(0.1)
    error = folder / f"{path.stem}.error"
    if error.exists():
        pytest.fail(f"{path.name} failed:\n{error.read_text()[-3000:]}")
    return nbformat.read(folder / f"{path.stem}.ipynb", as_version=4)


def test_there_are_at_least_four_notebooks():
    assert len(NOTEBOOKS) >= 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, monkeypatch):
    nb = _result(path, monkeypatch)
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"
    ]
    assert not errors
    images = sum("image/png" in o.get("data", {}) for c in nb.cells for o in c.get("outputs", []))
    assert images >= 1, f"{path.name} shows no figure"


if __name__ == "__main__":
    out = Path(sys.argv[1])
    for notebook in NOTEBOOKS:
        _execute(notebook, out)
