"""Trajectory: derived velocities, CSV/NPZ round trips, atomic writes, input errors."""

from __future__ import annotations

import gc
import os
import signal
import sys
import tempfile
import zipfile

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl


def _sine_traj(arm=None):
    t = np.linspace(0.0, 1.0, 201)
    q = np.column_stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), t**2, 0.5 * t])
    return pl.Trajectory(
        t, q, arm=arm, info={"controller": "test", "converged": True}, extras={"w": np.ones((201, 4))}
    )


def test_derived_derivatives_match_analytic():
    traj = _sine_traj()
    t = traj.t
    inner = slice(2, -2)
    np.testing.assert_allclose(traj.qd[inner, 0], 2 * np.pi * np.cos(2 * np.pi * t[inner]), atol=2e-3)
    np.testing.assert_allclose(traj.qdd[inner, 2], 2.0, atol=1e-9)


def test_hand_positions_from_arm():
    arm = pl.robots.hoap2()
    traj = _sine_traj(arm)
    np.testing.assert_allclose(traj.x[37], arm.position(traj.q[37]), atol=1e-14)


@pytest.mark.parametrize("ext", [".npz", ".csv"])
def test_save_load_round_trip(tmp_path, ext):
    traj = _sine_traj(pl.robots.hoap2())
    path = tmp_path / f"traj{ext}"
    traj.save(path)
    back = pl.Trajectory.load(path)
    for key in ("t", "q", "qd", "qdd", "x"):
        np.testing.assert_array_equal(getattr(back, key), getattr(traj, key))
    np.testing.assert_array_equal(back.extras["w"], traj.extras["w"])
    assert back.info == traj.info
    assert [p.name for p in tmp_path.iterdir()] == [f"traj{ext}"]


def test_failed_write_leaves_no_file(tmp_path, monkeypatch):
    traj = _sine_traj()
    path = tmp_path / "traj.csv"

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savetxt", boom)
    with pytest.raises(pl.InvalidInput, match=f"cannot write the trajectory file {path}: disk full"):
        traj.save(path)
    assert os.listdir(tmp_path) == []


def test_errors(tmp_path):
    with pytest.raises(
        pl.InvalidInput, match=r"^t: expected increasing times with steps ≥ 1e-06 s, got a step of 0 s"
    ):
        pl.Trajectory([0.0, 0.0], np.zeros((2, 3)))
    with pytest.raises(pl.InvalidInput, match=r"q must have shape \(3, N\)"):
        pl.Trajectory([0.0, 1.0, 2.0], np.zeros((2, 3)))
    with pytest.raises(pl.InvalidInput, match="finite"):
        pl.Trajectory([0.0, 1.0], [[np.nan], [0.0]])
    traj = _sine_traj()
    with pytest.raises(pl.InvalidInput, match="use .npz or .csv"):
        traj.save(tmp_path / "traj.txt")
    with pytest.raises(pl.InvalidInput, match="not found"):
        pl.Trajectory.load(tmp_path / "none.csv")
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(pl.InvalidInput, match="not a planner trajectory"):
        pl.Trajectory.load(tmp_path / "other.csv")


def test_saved_file_has_ordinary_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        _sine_traj().save(tmp_path / "traj.npz")
    finally:
        os.umask(umask)
    assert (tmp_path / "traj.npz").stat().st_mode & 0o777 == 0o644


def _foreign_files(tmp_path, traj):
    """Files named .csv / .npz that are not (whole) planner trajectories."""
    traj.save(tmp_path / "good.csv")
    traj.save(tmp_path / "good.npz")
    csv_text = (tmp_path / "good.csv").read_text()
    npz_bytes = (tmp_path / "good.npz").read_bytes()
    lines = csv_text.splitlines()
    out = {
        "empty.csv": b"",
        "empty.npz": b"",
        "truncated.npz": npz_bytes[: len(npz_bytes) // 2],
        "text.npz": b"hello\n",
        "latin1.csv": b"# info: {}\nt,q0,qd0,qdd0\n" + "caf\xe9".encode("latin-1"),
        "bad-json.csv": ("# info: {not json\n" + "\n".join(lines[1:])).encode(),
        "list-info.csv": ("# info: [1, 2]\n" + "\n".join(lines[1:])).encode(),
        "header-only.csv": ("\n".join(lines[:2]) + "\n").encode(),
        "short-row.csv": ("\n".join(lines[:3]) + "\n" + lines[3].rsplit(",", 2)[0] + "\n").encode(),
        "missing-column.csv": ("\n".join([lines[0], lines[1].replace("qd0", "zz0"), *lines[2:]])).encode(),
        "words.csv": (
            "\n".join(lines[:2]) + "\n" + ",".join(["x"] * len(lines[1].split(","))) + "\n"
        ).encode(),
        "decreasing.csv": ("\n".join([lines[0], lines[1], lines[3], lines[2]]) + "\n").encode(),
    }
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    np.savez(tmp_path / "no-info.npz", t=traj.t, q=traj.q, qd=traj.qd, qdd=traj.qdd)
    np.savez(
        tmp_path / "bad-shape.npz", t=traj.t, q=traj.q[:-1], qd=traj.qd, qdd=traj.qdd, info=np.array("{}")
    )
    for name, blob in out.items():
        (tmp_path / name).write_bytes(blob)
    return [*out, "foreign.npz", "no-info.npz", "bad-shape.npz"]


def test_load_of_a_foreign_empty_or_truncated_file_is_invalid_input(tmp_path):
    traj = _sine_traj()
    for name in _foreign_files(tmp_path, traj):
        with pytest.raises(pl.InvalidInput, match="planner trajectory") as info:
            pl.Trajectory.load(tmp_path / name)
        assert str(tmp_path / name) in str(info.value), name
    # the good files still load, equal to the original
    for ext in ("csv", "npz"):
        back = pl.Trajectory.load(tmp_path / f"good.{ext}")
        np.testing.assert_array_equal(back.q, traj.q)


def test_info_must_be_json_data(tmp_path):
    t, q = [0.0, 1.0], np.zeros((2, 2))
    with pytest.raises(pl.InvalidInput, match="info must be a dict, got list"):
        pl.Trajectory(t, q, info=[1, 2])
    with pytest.raises(pl.InvalidInput, match="info must be JSON data"):
        pl.Trajectory(t, q, info={"f": object()})
    ok = pl.Trajectory(t, q, info={"n": np.int64(3), "v": np.arange(2)})  # NumPy values are fine
    ok.save(tmp_path / "ok.npz")
    assert pl.Trajectory.load(tmp_path / "ok.npz").info == {"n": 3, "v": [0, 1]}
    ok.info["later"] = {1, 2}  # made non-JSON after construction: refused on save, nothing written
    for ext in ("csv", "npz"):
        with pytest.raises(pl.InvalidInput, match="info must be JSON data"):
            ok.save(tmp_path / f"late.{ext}")
    assert sorted(os.listdir(tmp_path)) == ["ok.npz"]


def test_extras_names_and_shapes():
    t, q = [0.0, 1.0], np.zeros((2, 2))
    traj = pl.Trajectory(t, q, extras={"ratio": [1.0, 2.0], "w": np.zeros((2, 3, 2))})
    assert traj.extras["ratio"].shape == (2, 1) and traj.extras["w"].shape == (2, 6)
    for bad in ({"a:b": [1.0, 2.0]}, {"x": [1.0, 2.0, 3.0]}, {"x": ["a", "b"]}):
        with pytest.raises(pl.InvalidInput):
            pl.Trajectory(t, q, extras=bad)


def test_constructor_bounds_times_steps_and_values():
    q = np.zeros((3, 2))
    for t, match in [
        (
            [0.0, 1e-300, 2e-300],
            r"^t: expected increasing times with steps ≥ 1e-06 s, got a step of 1e-300 s",
        ),
        ([0.0, 5e-324, 1e-323], "got a step of 4.94e-324 s"),
        ([0.0, 1.0, 1e300], r"^t: expected entries within ±1e\+06"),
        ([0.0, 2.0, 1.0], "got a step of -1 s"),
    ]:
        with pytest.raises(pl.InvalidInput, match=match):
            pl.Trajectory(t, q)
    # steps of exactly MIN_DT, and k·dt with its rounding, are samples of a rollout
    assert len(pl.Trajectory(np.arange(1000) * 1e-6 + 0.3, np.zeros((1000, 1)))) == 1000
    t = [0.0, 1.0, 2.0]
    with pytest.raises(pl.InvalidInput, match=r"^q: expected entries within ±1e\+06"):
        pl.Trajectory(t, [[0.0], [1e300], [0.0]])
    with pytest.raises(pl.InvalidInput, match=r"^x: expected entries within ±1e\+06"):
        pl.Trajectory(t, q, x=np.full((3, 3), 1e300))
    with pytest.raises(pl.InvalidInput, match=r"^qd: expected entries within ±1e\+20"):
        pl.Trajectory(t, q, qd=np.full((3, 2), 1e300))
    with pytest.raises(pl.InvalidInput, match=r"qdd \(the differences of the samples over t\)"):
        pl.Trajectory([0.0, 1e-6, 2e-6], q, qd=[[0.0, 0.0], [1e20, 0.0], [0.0, 0.0]])
    with pytest.raises(pl.InvalidInput, match="at least one joint"):
        pl.Trajectory(t, np.zeros((3, 0)))
    # at the caps, the derivatives are finite: |qd| ≤ 3·1e6/1e-6, |qdd| ≤ 3/1e-6 · that
    edge = pl.Trajectory(np.arange(5) * 1e-6, np.outer([1, -1, 1, -1, 1], [1e6]))
    assert np.all(np.isfinite(edge.qdd)) and np.max(np.abs(edge.qd)) <= 3e12


def test_arm_must_be_an_arm_of_the_trajectory():
    t, q = [0.0, 1.0], np.zeros((2, 4))
    with pytest.raises(pl.InvalidInput, match="^arm: expected a planner.robots.Arm or None, got 'hoap2'"):
        pl.Trajectory(t, q, arm="hoap2")
    with pytest.raises(pl.InvalidInput, match="^arm: expected an arm of 4 joints"):
        pl.Trajectory(t, q, arm=pl.robots.armar7())


def test_info_is_kept_as_its_json_round_trip():
    info = {"v": np.arange(2.0), "n": np.int64(3), "pairs": [(1, np.zeros(2))]}
    traj = pl.Trajectory([0.0, 1.0], np.zeros((2, 1)), info=info)
    assert traj.info == {"v": [0.0, 1.0], "n": 3, "pairs": [[1, [0.0, 0.0]]]}
    assert type(traj.info["v"]) is list and type(traj.info["n"]) is int
    deep: dict = {}
    for _ in range(100_000):
        deep = {"a": deep}
    with pytest.raises(pl.InvalidInput, match="info must be JSON data"):
        pl.Trajectory([0.0, 1.0], np.zeros((2, 1)), info=deep)


@pytest.mark.parametrize("ext", [".npz", ".csv"])
def test_bad_paths_are_invalid_input_with_the_path(tmp_path, ext):
    traj = _sine_traj()
    (tmp_path / f"folder{ext}").mkdir()
    (tmp_path / "file").write_text("x")
    for path, match in [
        (None, "^path: expected a file path"),
        (f"a\x00{ext}", "^path: expected a file path"),
        ("a" * 5000 + ext, "^path: expected a file path .* of 1 to 4096 characters"),
        (b"x.npz", "^path: expected a file path"),
    ]:
        with pytest.raises(pl.InvalidInput, match=match):
            traj.save(path)
        with pytest.raises(pl.InvalidInput, match=match):
            pl.Trajectory.load(path)
    folder = tmp_path / f"folder{ext}"
    with pytest.raises(pl.InvalidInput, match=f"cannot write the trajectory file {folder}: is a folder"):
        traj.save(folder)
    with pytest.raises(pl.InvalidInput, match=f"{folder}: is a folder, not a trajectory file"):
        pl.Trajectory.load(folder)
    under_a_file = tmp_path / "file" / f"x{ext}"
    with pytest.raises(pl.InvalidInput, match=f"cannot write the trajectory file {under_a_file}: "):
        traj.save(under_a_file)
    long_name = tmp_path / ("a" * 300 + ext)  # a file name beyond the file system's 255 bytes
    with pytest.raises(pl.InvalidInput, match="File name too long"):
        traj.save(long_name)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", f"folder{ext}"]


def _npy_header(shape, descr="<f8") -> bytes:
    text = f"{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}".encode()
    text = text.ljust(117) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(text).to_bytes(2, "little") + text


def test_npz_arrays_are_checked_from_their_headers_before_reading(tmp_path):
    import zipfile

    bomb = tmp_path / "bomb.npz"  # 10¹¹ float64 claimed: 745 GiB if it were read
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("t.npy", _npy_header((100_000_000_000,)) + b"\0" * 1000)
        for key in ("q", "qd", "qdd"):
            z.writestr(f"{key}.npy", _npy_header((2, 1)) + b"\0" * 16)
    with pytest.raises(pl.InvalidInput, match=f"{bomb} is not a valid planner trajectory: .*claim more than"):
        pl.Trajectory.load(bomb)
    wide = tmp_path / "wide-string.npz"  # three strings of 10⁸ characters (1.2 GB)
    with zipfile.ZipFile(wide, "w") as z:
        z.writestr("info.npy", _npy_header((3,), "<U100000000"))
    with pytest.raises(pl.InvalidInput, match="claim more than"):
        pl.Trajectory.load(wide)
    pickled = tmp_path / "pickled.npz"
    with zipfile.ZipFile(pickled, "w") as z:
        z.writestr("t.npy", _npy_header((2,), "|O"))
    with pytest.raises(pl.InvalidInput, match="holds Python objects"):
        pl.Trajectory.load(pickled)
    raw = tmp_path / "raw.npz"
    with zipfile.ZipFile(raw, "w") as z:
        z.writestr("notes.txt", b"hello")
    with pytest.raises(pl.InvalidInput, match="is not a .npy array"):
        pl.Trajectory.load(raw)
    many = tmp_path / "many.npz"  # refused from the zip's end record, before its directory is read
    with zipfile.ZipFile(many, "w") as z:
        for i in range(1001):
            z.writestr(f"extra_{i}.npy", b"")
    with pytest.raises(pl.InvalidInput, match="a zip directory of 1001 entries"):
        pl.Trajectory.load(many)
    short = tmp_path / "short.npz"  # a header that claims more data than the member holds
    with zipfile.ZipFile(short, "w") as z:
        z.writestr("t.npy", _npy_header((1000,)) + b"\0" * 8)
    with pytest.raises(pl.InvalidInput, match="not a planner trajectory"):
        pl.Trajectory.load(short)


def test_deeply_nested_info_in_a_csv_is_invalid_input(tmp_path):
    traj = _sine_traj()
    traj.save(tmp_path / "good.csv")
    lines = (tmp_path / "good.csv").read_text().splitlines()
    deep = tmp_path / "deep.csv"
    deep.write_text("# info: " + "[" * 100_000 + "]" * 100_000 + "\n" + "\n".join(lines[1:]) + "\n")
    with pytest.raises(pl.InvalidInput, match=f"{deep} is not a planner trajectory"):
        pl.Trajectory.load(deep)


_ZIP_STEPS = {  # where in zipfile's writing of an NPZ member a Ctrl-C lands
    "member open": (zipfile.ZipFile, "open"),
    "member write": (zipfile._ZipWriteFile, "write"),
    "member close": (zipfile._ZipWriteFile, "close"),
}


@settings(max_examples=30, deadline=None)
@given(step=st.sampled_from(sorted(_ZIP_STEPS)), nth=st.integers(1, 12))
def test_ctrl_c_while_an_npz_is_written_is_a_clean_keyboard_interrupt(step, nth):
    """SIGINT at the ``nth`` call of a step of zipfile's writing: KeyboardInterrupt, the old file intact.

    The truth: the file saved before, byte for byte, and no other file in the folder; no
    exception left to the garbage collector; the next save loads back equal. Held out: a
    SIGINT inside a member's close (the ``planner run`` signal stress, 1 of 20 runs) raised
    ValueError ("Can't close the ZIP file while there is an open writing handle") instead of
    the KeyboardInterrupt, and the collector printed it again on the terminal.
    """
    owner, name = _ZIP_STEPS[step]
    original = getattr(owner, name)
    calls = []

    def interrupted(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == nth:
            signal.raise_signal(signal.SIGINT)  # the handler's KeyboardInterrupt comes right after
        return original(self, *args, **kwargs)

    traj = _sine_traj()
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "traj.npz")
        traj.save(path)
        with open(path, "rb") as fh:
            before = fh.read()
        unraisable = []
        hook, sys.unraisablehook = sys.unraisablehook, unraisable.append
        gc.freeze()  # the collection below then scans only what the save made (seconds in a full session)
        try:
            setattr(owner, name, interrupted)
            try:
                traj.save(path)
            except KeyboardInterrupt:
                interrupted_by = "KeyboardInterrupt"
            else:
                interrupted_by = None
            finally:
                setattr(owner, name, original)
            gc.collect()
        finally:
            gc.unfreeze()
            sys.unraisablehook = hook
        assert unraisable == []
        if len(calls) < nth:  # fewer calls than nth: no signal, an ordinary save
            assert interrupted_by is None
        else:
            assert interrupted_by == "KeyboardInterrupt"
            with open(path, "rb") as fh:
                assert fh.read() == before
        assert os.listdir(folder) == ["traj.npz"]
        traj.save(path)
        back = pl.Trajectory.load(path)
        assert np.array_equal(back.q, traj.q) and np.array_equal(back.t, traj.t)
