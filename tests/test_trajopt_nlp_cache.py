"""The built hand-cost NLP kept across processes (planner.trajopt.nlp.hand_nlp's disk cache).

A later process deserializes the NLP instead of building it; the cached copy gives the same
optimum as a fresh build; a tampered serialization, manifest or library is rebuilt, never
loaded; each arm, knot count and option set has its own entry; the folder's size is bounded.
Most tests use interpreted derivatives (PLANNER_COMPILE=0: nothing to compile) in a fresh
cache folder; one runs the compiled derivatives across processes.
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import planner as pl
from planner import _native
from planner.trajopt import min_jerk, nlp
from planner.trajopt.transcription import Layout

Q0 = np.radians([10.0, 15.0, 0.0, 30.0])
TARGET = np.array([0.14, 0.03, -0.03])

#: A child process: two hand-cost optima (cold, then seeded: the warm solver) on HOAP-2 and how
#: its NLPs were obtained, as JSON on stdout.
CHILD = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    import planner as pl
    from planner.trajopt import min_jerk, nlp
    from planner.trajopt.transcription import Layout

    knots = int(sys.argv[1])
    arm = pl.robots.hoap2()
    q0 = np.radians([10.0, 15.0, 0.0, 30.0])
    target = np.array([0.14, 0.03, -0.03])
    first = min_jerk(arm, q0, target=target, duration=1.0, knots=knots, cost="hand")
    moved = min_jerk(arm, q0, target=target + [0.0, 0.0, 0.01], duration=1.0, knots=knots,
                     cost="hand", seed=first)
    solver, _ = nlp.hand_nlp(arm, Layout(arm.n, knots), "hand", "position")
    print(json.dumps({"origin": solver.origin, "derivatives": first.info["derivatives"],
                      "warm": moved.info["warm_start"],
                      "q": first.q.tolist(), "q_moved": moved.q.tolist()}))
    """
)


def _child(folder, knots: int, *, compiled: bool = False) -> dict:
    env = dict(os.environ, PLANNER_CACHE_DIR=str(folder))
    if compiled:
        env.pop("PLANNER_COMPILE", None)
    else:
        env["PLANNER_COMPILE"] = "0"
    done = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", CHILD, str(knots)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A fresh cache folder, interpreted derivatives (no compiling)."""
    path = tmp_path / "cache"
    monkeypatch.setenv("PLANNER_CACHE_DIR", str(path))
    monkeypatch.setenv("PLANNER_COMPILE", "0")
    return path


def _entries(folder) -> list[str]:
    return sorted(glob.glob(os.path.join(folder, "nlp-*.json")))


def _build(arm, knots: int = 6, terminal: str = "position"):
    """hand_nlp on an arm object not seen before in this process (its in-memory cache is empty)."""
    return nlp.hand_nlp(arm, Layout(arm.n, knots), "hand", terminal)[0]


def _optimum(solver, arm, knots: int = 6) -> np.ndarray:
    """The normalized optimum of the NLP from a quintic guess (a fixed, simple problem)."""
    from planner.trajopt.transcription import bounds, quintic_guess

    layout = Layout(arm.n, knots)
    q_end = pl.ik.solve_numeric(arm, TARGET, Q0)
    lb, ub = bounds(layout, arm, Q0, None, 1.0, None, None, None)
    x, _, _ = solver.solve(lb, ub, solver.parameters(1e-4, TARGET), quintic_guess(layout, Q0, q_end))
    return x


def test_a_second_process_loads_the_nlp_and_finds_the_same_optimum(tmp_path):
    """The first process builds and stores the NLP, the second deserializes it: same optima to 1e-12.

    Both the cold solve and the seeded one (the warm solver, unpacked when first asked for).
    """
    folder = tmp_path / "cache"
    built = _child(folder, 7)
    assert built["origin"] == "built" and built["derivatives"] == "interpreted" and built["warm"]
    assert len(_entries(folder)) == 1
    loaded = _child(folder, 7)
    assert loaded["origin"] == "disk" and loaded["warm"]
    for key in ("q", "q_moved"):
        np.testing.assert_allclose(loaded[key], built[key], rtol=0, atol=1e-12)
    assert len(_entries(folder)) == 1


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_compiled_derivatives_across_processes(tmp_path, monkeypatch):
    """With compiled interval derivatives: the manifest names their library; the second process loads.

    The library (compiled once per machine in the default cache by the other hand-cost tests) is
    copied into the fresh folder, so nothing is compiled here.
    """
    monkeypatch.delenv("PLANNER_COMPILE", raising=False)
    arm = pl.robots.hoap2()
    solver = _build(arm, 5)  # default cache folder: compiles the HOAP-2 derivatives if not there yet
    assert solver.derivatives == "compiled"
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    for library in solver.libraries:
        for path in (library, library + ".sha256"):
            shutil.copy2(path, folder / os.path.basename(path))
    built = _child(folder, 7, compiled=True)
    assert built["origin"] == "built" and built["derivatives"] == "compiled"
    (entry,) = _entries(folder)
    with open(entry, encoding="utf-8") as fh:
        manifest = json.load(fh)
    assert [os.path.dirname(path) for path, _ in manifest["libraries"]] == [str(folder)]
    loaded = _child(folder, 7, compiled=True)
    assert loaded["origin"] == "disk" and loaded["derivatives"] == "compiled"
    for key in ("q", "q_moved"):
        np.testing.assert_allclose(loaded[key], built[key], rtol=0, atol=1e-12)


def test_the_cached_nlp_equals_the_built_one(folder):
    """A disk copy has the same row bounds, the same f, g and ∇²L values, and the same optimum."""
    import casadi as ca

    built = _build(pl.robots.hoap2(), terminal="pose")
    loaded = _build(pl.robots.hoap2(), terminal="pose")
    assert (built.origin, loaded.origin) == ("built", "disk")
    np.testing.assert_array_equal(loaded.lbg, built.lbg)
    np.testing.assert_array_equal(loaded.ubg, built.ubg)
    rng = np.random.default_rng(7)
    arm = pl.robots.hoap2()
    for _ in range(3):
        x = rng.normal(scale=0.5, size=built.layout.size)
        p = nlp.HandNLP.parameters(1e-3, arm.fk(rng.uniform(arm.lower, arm.upper)))
        lam = rng.normal(size=built.lbg.size)
        for a, b in zip(loaded.oracle(x, p), built.oracle(x, p), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        np.testing.assert_array_equal(
            np.asarray(ca.densify(loaded.hess_lag(x, p, 0.7, lam))),
            np.asarray(ca.densify(built.hess_lag(x, p, 0.7, lam))),
        )
        assert float(loaded.hand_cost(x)) == float(built.hand_cost(x))


def test_a_tampered_serialization_or_manifest_is_rebuilt_not_loaded(folder):
    """A serialization whose content is not its record's, or a manifest that fails its own, is rebuilt.

    The first tamper is a valid serialization (another knot count's NLP) that CasADi would load.
    """
    arm = pl.robots.hoap2()
    reference = _optimum(_build(arm), arm)
    (manifest,) = _entries(folder)
    (blob,) = glob.glob(os.path.join(folder, "nlp-*.casadi"))
    _build(pl.robots.hoap2(), 7)
    (other,) = set(glob.glob(os.path.join(folder, "nlp-*.casadi"))) - {blob}
    shutil.copyfile(other, blob)  # a well-formed NLP, not the recorded one
    assert _native.read_checked(blob) is None
    again = _build(pl.robots.hoap2())
    assert again.origin == "built"
    assert _native.read_checked(blob) is not None  # rewritten whole
    np.testing.assert_allclose(_optimum(again, arm), reference, rtol=0, atol=1e-12)
    with open(blob, "r+b") as fh:  # one character of the serialization changed
        fh.seek(os.path.getsize(blob) // 2)
        c = fh.read(1)
        fh.seek(-1, os.SEEK_CUR)
        fh.write(b"b" if c != b"b" else b"c")
    assert _build(pl.robots.hoap2()).origin == "built"
    with open(manifest, "a", encoding="utf-8") as fh:
        fh.write(" ")
    assert _build(pl.robots.hoap2()).origin == "built"
    os.remove(manifest + ".sha256")
    assert _build(pl.robots.hoap2()).origin == "built"
    assert _build(pl.robots.hoap2()).origin == "disk"  # the rebuilt entry is complete again


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_an_entry_whose_library_was_tampered_with_is_not_loaded(folder, tmp_path, monkeypatch):
    """The manifest records each compiled library's SHA-256; a changed library stops the load.

    A probe library (compiled here, with its record) stands in for the derivatives' library.
    """
    source = tmp_path / "probe.c"
    source.write_text("int planner_nlp_probe(int x) { return x + 1; }\n")
    monkeypatch.delenv("PLANNER_COMPILE")  # the fixture's 0: compiling the probe needs it on
    library = _native.compile_library(str(source), "probe", flags="-O1 -fPIC -shared")
    monkeypatch.setenv("PLANNER_COMPILE", "0")
    assert library is not None
    arm = pl.robots.hoap2()
    _build(arm)
    (path,) = _entries(folder)
    with open(path, encoding="utf-8") as fh:
        manifest = json.load(fh)
    manifest["libraries"] = [[library, _native.file_digest(library)]]
    _native.store_checked(path, json.dumps(manifest).encode())
    key = os.path.basename(path)[4:-5]
    layout = Layout(arm.n, 6)
    assert nlp._load(str(folder), key, layout, "hand", "position") is not None
    with open(library, "ab") as fh:
        fh.write(b"tampered")
    assert nlp._load(str(folder), key, layout, "hand", "position") is None
    with open(library + ".sha256", "w", encoding="ascii") as fh:  # its own record updated too:
        fh.write(_native.file_digest(library) + "\n")  # still not the library the entry recorded
    assert _native.trusted_library(library)
    assert nlp._load(str(folder), key, layout, "hand", "position") is None
    assert _build(pl.robots.hoap2()).origin == "built"


def test_each_arm_knot_count_and_option_set_has_its_own_entry(folder, monkeypatch):
    _build(pl.robots.hoap2(), 6)
    assert _build(pl.robots.hoap2(), 6).origin == "disk"  # an equal arm: the same entry
    assert len(_entries(folder)) == 1
    assert _build(pl.robots.hoap2(), 7).origin == "built"
    assert _build(pl.robots.hoap2(l_f=0.131), 6).origin == "built"
    assert _build(pl.robots.hoap2(upper_deg=(90.0, 90.0, 90.0, 120.0)), 6).origin == "built"
    assert _build(pl.robots.hoap2(), 6, terminal="pose").origin == "built"
    arm = pl.robots.hoap2()
    assert nlp.hand_nlp(arm, Layout(4, 6), "hand", "position", hull=True)[0].origin == "built"
    assert nlp.hand_nlp(pl.robots.hoap2(), Layout(4, 6), "joint", "position")[0].origin == "built"
    monkeypatch.setitem(nlp._IPOPT, "ipopt.tol", 1e-8)
    assert _build(pl.robots.hoap2(), 6).origin == "built"
    assert len(_entries(folder)) == 8
    keys = {
        nlp.nlp_key(pl.robots.hoap2(), Layout(4, k), "hand", "position", hull=False, velocity=False)[0]
        for k in (6, 7)
    }
    assert len(keys) == 2


def test_the_folder_keeps_the_most_recently_used_entries(folder, monkeypatch):
    monkeypatch.setattr(nlp, "_MAX_ENTRIES", 2)
    _build(pl.robots.hoap2(), 5)
    _build(pl.robots.hoap2(), 6)
    os.utime(_entries(folder)[0], (1.0, 1.0))  # make one entry the oldest
    oldest = _entries(folder)[0]
    _build(pl.robots.hoap2(), 7)
    assert len(_entries(folder)) == 2 and oldest not in _entries(folder)
    assert len(glob.glob(os.path.join(folder, "nlp-*.casadi"))) == 2
    monkeypatch.setattr(nlp, "_MAX_BYTES", 1)
    _build(pl.robots.hoap2(), 8)
    assert _entries(folder) == []  # none fits: nothing kept


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX permissions")
def test_a_folder_writable_by_others_is_not_used(folder):
    os.makedirs(folder)
    os.chmod(folder, 0o777)
    assert _build(pl.robots.hoap2()).origin == "built"
    assert _build(pl.robots.hoap2()).origin == "built"
    assert os.listdir(folder) == []


def test_min_jerk_results_do_not_depend_on_the_cache(folder):
    """min_jerk with its NLP built, then with the disk copy (a new arm object), then without the cache."""
    runs = []
    for _ in range(2):
        arm = pl.robots.hoap2()
        runs.append(min_jerk(arm, Q0, target=TARGET, duration=1.0, knots=6, cost="hand").q)
    os.chmod(folder, 0o777)  # the cache folder is no longer trusted: a plain build
    runs.append(min_jerk(pl.robots.hoap2(), Q0, target=TARGET, duration=1.0, knots=6, cost="hand").q)
    for q in runs[1:]:
        np.testing.assert_allclose(q, runs[0], rtol=0, atol=1e-12)


def test_a_serialization_left_without_its_manifest_is_removed_once_old(folder):
    _build(pl.robots.hoap2(), 5)
    (manifest,) = _entries(folder)
    (blob,) = glob.glob(os.path.join(folder, "nlp-*.casadi"))
    os.remove(manifest)  # as if the write had stopped between the serialization and its manifest
    os.remove(manifest + ".sha256")
    _build(pl.robots.hoap2(), 6)
    assert os.path.exists(blob)  # young: maybe another process is still writing its manifest
    for path in (blob, blob + ".sha256"):
        os.utime(path, (1.0, 1.0))
    _build(pl.robots.hoap2(), 7)
    assert not os.path.exists(blob) and not os.path.exists(blob + ".sha256")
    assert len(_entries(folder)) == 2
