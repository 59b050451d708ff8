"""The C kernels built with the package: found beside their source, checked against it.

They are used without a compiler; a one-time warning when only the Python implementation is left.
"""

import os
import shutil
import subprocess
import sys
import warnings

import pytest

from planner import _native
from planner.errors import PlannerWarning


def _installed_package() -> str:
    """The folder of the ``planner`` a user's script imports: run from outside the source tree.

    The tests themselves import the checkout (the repository root is on ``sys.path``); after a
    non-editable install the libraries built with the package are in site-packages instead.
    """
    code = "import os, planner; print(os.path.dirname(planner.__file__))"
    run = subprocess.run([sys.executable, "-c", code], cwd=os.sep, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    return run.stdout.strip()


IK = os.path.join(_installed_package(), "ik")
FOLDER = {  # each kernel beside its module
    "theta1_search": os.path.join(IK, "armar"),
    "q7_search": os.path.join(IK, "panda"),
    "srs_search": os.path.join(IK, "srs"),
    "numeric_lm": IK,
    "distance": os.path.join(_installed_package(), "collision"),
    "damper_kernel": os.path.join(_installed_package(), "control"),
}


def _packaged(name):
    path = _native.packaged_library(os.path.join(FOLDER[name], f"{name}.c"), name)
    if path is None:
        pytest.skip(f"the package was built without its {name} library (no C compiler at build time)")
    return path


@pytest.mark.parametrize("name", sorted(FOLDER))
def test_packaged_library_matches_its_source(name):
    path = _packaged(name)
    assert os.path.dirname(path) == FOLDER[name] and os.path.basename(path).startswith(f"_{name}")


def test_a_library_built_from_another_source_is_ignored(tmp_path):
    path = _packaged("numeric_lm")
    shutil.copy(path, tmp_path / os.path.basename(path))
    source = tmp_path / "numeric_lm.c"
    shutil.copy(os.path.join(IK, "numeric_lm.c"), source)
    assert _native.packaged_library(str(source), "numeric_lm") is not None
    with open(source, "a") as fh:
        fh.write("/* changed */\n")
    assert _native.packaged_library(str(source), "numeric_lm") is None


def test_compiled_kernels_without_a_compiler_and_an_empty_cache(tmp_path):
    """A run with no C compiler on PATH and an empty cache still gets the compiled kernels."""
    for name in FOLDER:
        _packaged(name)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    os.symlink(sys.executable, bin_dir / "python")
    env = dict(os.environ, PATH=str(bin_dir), PLANNER_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("PLANNER_COMPILE", None)
    code = (
        "import shutil, warnings\n"
        "warnings.simplefilter('error')\n"
        "assert shutil.which('cc') is None and shutil.which('gcc') is None\n"
        "import numpy as np, planner as pl\n"
        "from planner.ik import numeric_lm\n"
        "arm = pl.robots.armar7()\n"
        "ik = pl.ik.ArmarIK(arm)\n"
        "assert ik.compiled, 'ArmarIK fell back to Python'\n"
        "q = 0.5 * (arm.lower + arm.upper)\n"
        "T = arm.fk(q)\n"
        "s = ik.nearest(T, q)\n"
        "assert np.max(np.abs(arm.fk(s) - T)) < 1e-9\n"
        "lib = numeric_lm.compiled()\n"
        "assert lib is not None and '/_numeric_lm' in lib._name, lib\n"
        "from planner.ik.panda import native as panda_native\n"
        "from planner.ik.srs import native as srs_native\n"
        "from planner.collision import distance as collision_distance\n"
        "for lib, name in ((panda_native.library(), 'q7_search'), (srs_native.library(), 'srs_search'),\n"
        "                  (collision_distance.library(), 'distance')):\n"
        "    assert lib is not None and f'/_{name}' in lib._name, lib\n"
        "iiwa = pl.robots.iiwa14()\n"
        "Ti = iiwa.fk(0.3 * iiwa.upper)\n"
        "assert np.max(np.abs(iiwa.fk(pl.ik.SrsIK(iiwa).nearest(Ti, np.zeros(7))) - Ti)) < 1e-9\n"
        "print('ok')\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=str(tmp_path), capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "ok"
    assert not os.path.exists(tmp_path / "cache") or os.listdir(tmp_path / "cache") == []


def test_python_fallback_is_announced_once(monkeypatch, tmp_path):
    monkeypatch.setenv("PLANNER_COMPILE", "0")
    source = tmp_path / "probe.c"
    source.write_text("int probe(void) { return 1; }\n")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        assert _native.load_library(str(source), "probe_once", flags="-shared", what="the probe") is None
        assert _native.load_library(str(source), "probe_once", flags="-shared", what="the probe") is None
    msgs = [str(w.message) for w in seen if issubclass(w.category, PlannerWarning)]
    assert len(msgs) == 1 and "the probe runs in its Python implementation" in msgs[0]
    assert "PLANNER_COMPILE=0" in msgs[0]
