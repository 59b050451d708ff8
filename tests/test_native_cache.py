"""The compile cache: owner-only folder, content records checked before a library is loaded."""

import ctypes
import os
import shutil
import stat
import time

import pytest

from planner import _native

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler"
)

_SOURCE = "int planner_cache_probe(int x) { return 3 * x + 1; }\n"


@pytest.fixture
def source(tmp_path, monkeypatch):
    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("PLANNER_COMPILE", raising=False)
    path = tmp_path / "probe.c"
    path.write_text(_SOURCE)
    return str(path)


def _build(source):
    return _native.compile_library(source, "probe", flags="-O2 -fPIC -shared")


def test_folder_is_created_owner_only_and_library_has_a_matching_record(source):
    library = _build(source)
    assert library is not None
    folder = os.path.dirname(library)
    assert stat.S_IMODE(os.stat(folder).st_mode) == 0o700
    with open(library + ".sha256") as fh:
        assert fh.read().strip() == _native.file_digest(library)
    assert ctypes.CDLL(library).planner_cache_probe(4) == 13


def test_a_tampered_library_is_rebuilt_not_loaded(source):
    library = _build(source)
    original = _native.file_digest(library)
    with open(library, "ab") as fh:
        fh.write(b"tampered")
    assert _native.file_digest(library) != original
    again = _build(source)
    assert again == library
    assert _native.file_digest(again) == original  # rebuilt from the source
    assert ctypes.CDLL(again).planner_cache_probe(1) == 4


def test_a_library_without_its_record_is_rebuilt(source):
    library = _build(source)
    os.remove(library + ".sha256")
    assert _build(source) == library
    assert os.path.exists(library + ".sha256")


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX permissions")
def test_a_folder_writable_by_others_is_not_used(source):
    folder = os.environ["PLANNER_CACHE_DIR"]
    os.makedirs(folder)
    os.chmod(folder, 0o777)
    assert "writable by other users" in _native.cache_problem()
    assert _build(source) is None
    assert os.listdir(folder) == []


def test_a_symbolic_link_as_folder_is_not_used(source, tmp_path):
    real = tmp_path / "elsewhere"
    real.mkdir(mode=0o700)
    os.symlink(real, os.environ["PLANNER_CACHE_DIR"])
    assert "not a directory" in _native.cache_problem()
    assert _build(source) is None


def test_compiling_can_be_turned_off(source, monkeypatch):
    monkeypatch.setenv("PLANNER_COMPILE", "0")
    assert _build(source) is None


# -- data files (the serialized NLPs): store_checked / read_checked / trusted_library --


def test_a_stored_data_file_is_owner_only_and_read_back_only_when_it_matches_its_record(tmp_path):
    import hashlib

    path = str(tmp_path / "entry.bin")
    data = b"\x00serialized\xffbytes" * 100
    _native.store_checked(path, data)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    with open(path + ".sha256") as fh:
        assert fh.read().strip() == hashlib.sha256(data).hexdigest()
    assert _native.read_checked(path) == data
    assert _native.read_checked(path, digest=hashlib.sha256(data).hexdigest()) == data
    assert _native.read_checked(path, digest="0" * 64) is None  # not the content a manifest names
    with open(path, "r+b") as fh:
        fh.write(b"X")
    assert _native.read_checked(path) is None
    _native.store_checked(path, data)
    os.remove(path + ".sha256")
    assert _native.read_checked(path) is None
    assert _native.read_checked(str(tmp_path / "missing.bin")) is None


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX permissions")
def test_a_data_file_writable_by_others_or_behind_a_link_is_not_read(tmp_path):
    path = str(tmp_path / "entry.bin")
    _native.store_checked(path, b"content")
    link = str(tmp_path / "link.bin")
    os.symlink(path, link)
    shutil.copy(path + ".sha256", link + ".sha256")
    assert _native.read_checked(link) is None
    os.chmod(path, 0o622)
    assert _native.read_checked(path) is None


def test_a_library_is_trusted_only_with_its_record_and_the_named_content(source):
    library = _build(source)
    digest = _native.file_digest(library)
    assert _native.trusted_library(library) and _native.trusted_library(library, digest)
    assert not _native.trusted_library(library, "0" * 64)
    with open(library, "ab") as fh:
        fh.write(b"tampered")
    assert not _native.trusted_library(library)


def _age_by(path, days):
    """Set the modification time of ``path`` ``days`` days into the past."""
    then = os.stat(path).st_mtime - days * 86400.0
    os.utime(path, (then, then))


def test_a_build_removes_libraries_of_its_name_unused_for_the_retention_age(source, tmp_path):
    """Another source version's library, unused past UNUSED_DAYS, goes with its record; a used one stays."""
    old = _build(source)
    with open(source, "a") as fh:
        fh.write("int planner_cache_other(void) { return 2; }\n")
    middle = _build(source)
    assert middle != old
    _age_by(old, _native.UNUSED_DAYS + 1.0)
    _age_by(middle, _native.UNUSED_DAYS - 1.0)
    other_name = _native.compile_library(source, "probe_other", flags="-O2 -fPIC -shared")
    _age_by(other_name, _native.UNUSED_DAYS + 1.0)
    killed = os.path.join(os.path.dirname(old), ".tmp-killed-build.so")
    with open(killed, "wb") as fh:
        fh.write(b"partial")
    _age_by(killed, 2.0)
    with open(source, "a") as fh:
        fh.write("int planner_cache_third(void) { return 3; }\n")
    newest = _build(source)
    assert os.path.exists(newest) and os.path.exists(middle)
    assert not os.path.exists(old) and not os.path.exists(old + ".sha256")
    assert os.path.exists(other_name)  # another name: not this build's to remove
    assert not os.path.exists(killed)


def test_a_cache_hit_marks_the_library_used(source):
    """A hit (compile_library, trusted_library) sets the time that the retention age counts from."""
    library = _build(source)
    for hit in (_build, _native.trusted_library):
        _age_by(library, _native.UNUSED_DAYS + 1.0)
        assert hit(source if hit is _build else library)
        assert time.time() - os.stat(library).st_mtime < 60.0, hit
