"""The records of the hand-Newton libraries in the cache folder (planner.trajopt.hand_newton).

A record (``hand-library-<key>.json``) names a compiled library so that a later process loads
it without generating its C again. Truths: the folder's listing and the files' times, set here;
a record that served is marked used; after a build, the records that can no longer serve
(their library gone, unused for ``UNUSED_DAYS``, malformed) are removed with their digests, and
nothing else is.
"""

from __future__ import annotations

import json
import os
import time

import pytest

import planner as pl
from planner._native import UNUSED_DAYS, store_checked
from planner.trajopt import hand_newton


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("PLANNER_COMPILE", raising=False)
    return tmp_path


def _record(folder, key: str, library, *, age_days: float = 0.0) -> str:
    path = str(folder / f"hand-library-{key}.json")
    store_checked(path, json.dumps({"library": [str(library), "0" * 64]}).encode())
    if age_days:
        then = time.time() - age_days * 86400.0
        os.utime(path, (then, then))
    return path


def test_a_build_removes_the_records_that_cannot_serve_and_keeps_the_others(folder):
    arm = pl.robots.hoap2()
    lib = folder / "hand_jerk_hoap2_4-0123456789abcdef0123.so"
    lib.write_bytes(b"not loaded here")
    fresh = _record(folder, "a" * 32, lib)
    gone = _record(folder, "b" * 32, folder / "removed.so")
    old = _record(folder, "c" * 32, lib, age_days=UNUSED_DAYS + 1)
    malformed = str(folder / f"hand-library-{'d' * 32}.json")
    store_checked(malformed, b"{not json")
    other = folder / "hand-library-notakey.json"
    other.write_text("{}")
    built = []

    def build():
        built.append(1)
        return str(lib)

    assert hand_newton._recorded_library(arm, "interval", build) == str(lib)
    assert built == [1]
    mine = str(folder / f"hand-library-{hand_newton._library_key(arm, 'interval')}.json")
    left = set(os.listdir(folder))
    for kept in (fresh, mine, str(other)):
        assert os.path.basename(kept) in left
    assert os.path.basename(fresh) + ".sha256" in left and os.path.basename(mine) + ".sha256" in left
    for removed in (gone, old, malformed):
        assert os.path.basename(removed) not in left and os.path.basename(removed) + ".sha256" not in left


def test_a_record_that_serves_is_marked_used(folder, monkeypatch):
    arm = pl.robots.hoap2()
    lib = folder / "hand_jerk_hoap2_4-0123456789abcdef0123.so"
    lib.write_bytes(b"not loaded here")
    mine = _record(folder, hand_newton._library_key(arm, "interval"), lib, age_days=UNUSED_DAYS - 1)
    monkeypatch.setattr("planner._native.trusted_library", lambda path, digest: path == str(lib))

    def build():
        raise AssertionError("the record serves: nothing is built")

    assert hand_newton._recorded_library(arm, "interval", build) == str(lib)
    assert time.time() - os.stat(mine).st_mtime < 3600.0
