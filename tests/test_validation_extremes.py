"""ndarray subclasses and extreme finite values at the validation layer and the entry points it guards.

An ndarray subclass (np.matrix, a subclass of the test's own, a masked array, a memmap) counts as
the plain array of its entries, so every check gives the answer, or the refusal, that the plain
array gets (the truth here: the same call on ``np.array(value)``); a masked entry is refused.
Extreme finite values (±1e308, 5e-324, -0.0) are accepted or refused with a PlannerError whose
message prints them compactly (never ``inf`` for a finite input, never 309 digits). A problem
file's message names the file and the key; a damaged NPZ trajectory is an InvalidInput.
"""

from __future__ import annotations

import io
import re
import warnings
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner as pl
from planner import _checks as c

INF = re.compile(r"(?<![±\w])inf\b")  # inf echoed for a finite input ("±inf for none" is a rule)
EXTREMES = [1e308, -1e308, 1.7976931348623157e308, 5e-324, -5e-324, -0.0, 2.2250738585072014e-308, 1e300]


class Tagged(np.ndarray):
    """A subclass of the test's own: its arithmetic returns Tagged, its ``tolist`` lies."""

    def tolist(self):
        return "not a list"


def _matrix(v):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        return np.matrix(v)


def subclasses(v: np.ndarray, tmp_path) -> dict:
    """``v`` as each ndarray subclass (np.matrix only for at most 2 axes)."""
    out = {"tagged": v.view(Tagged), "masked": np.ma.masked_array(v, mask=np.zeros(v.shape, dtype=bool))}
    if v.ndim <= 2:
        out["matrix"] = _matrix(v)
    if v.size:
        m = np.memmap(tmp_path / f"m{v.size}-{v.ndim}.dat", dtype=float, mode="w+", shape=v.shape)
        m[...] = v
        out["memmap"] = m
    return out


def outcome(fn, value):
    """(result, None) or (None, (exception type, message)) of ``fn(value)``."""
    try:
        return fn(value), None
    except pl.PlannerError as exc:
        return None, (type(exc), str(exc))


CHECKS = {
    "as_vector": lambda v: c.as_vector(v, 3, "q"),
    "as_matrix": lambda v: c.as_matrix(v, (-1, 3), "x", bound=c.MAX_MAGNITUDE),
    "as_pose": lambda v: c.as_pose(v, "T", bound=c.MAX_MAGNITUDE),
    "as_target": lambda v: c.as_target(v, "target"),
    "as_batch": lambda v: c.as_batch(v, (3,), "Q"),
    "as_rates": lambda v: c.as_rates(v, 3, "v_max"),
    "as_bounds": lambda v: c.as_bounds(v, 3, "lower"),
    "as_times": lambda v: c.as_times(np.ravel(v), "t"),
}

_entries = st.one_of(st.floats(-2.0, 2.0), st.sampled_from(EXTREMES))
_arrays = st.one_of(
    st.lists(_entries, min_size=3, max_size=3).map(np.array),
    st.lists(st.lists(_entries, min_size=3, max_size=3), min_size=1, max_size=4).map(np.array),
    st.sampled_from([np.eye(4), np.zeros((0, 3)), np.array(0.5)]),
    st.lists(_entries, min_size=1, max_size=3).map(lambda e: _rigid(e)),
)


def _rigid(entries) -> np.ndarray:
    """A rotation about z by entries[0] with a translation from the entries (extremes included)."""
    a = entries[0] if abs(entries[0]) < 10 else 0.3
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    T[: len(entries), 3] = entries
    return T


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=_arrays, check=st.sampled_from(sorted(CHECKS)))
def test_a_subclass_gets_the_answer_of_its_plain_array(tmp_path, value, check):
    fn = CHECKS[check]
    with np.errstate(
        over="raise", invalid="raise", divide="raise"
    ):  # no overflow on the way, for any extreme value
        truth, refusal = outcome(fn, value)
        for kind, sub in subclasses(value, tmp_path).items():
            if kind == "matrix" and value.ndim < 2:
                continue  # np.matrix makes every array 2-D: a different array, not the same entries
            got, why = outcome(fn, sub)
            if refusal is not None:
                assert why is not None and why[0] is refusal[0], (kind, why, refusal)
                continue
            assert why is None, (kind, why)
            assert type(got) is np.ndarray and got.dtype == np.float64, (kind, type(got))
            np.testing.assert_array_equal(got, truth)
            assert not np.shares_memory(got, sub), kind  # a copy: later changes to the input do not leak in
    for text in [refusal[1]] if refusal else []:
        assert not INF.search(text) and not re.search(r"\d{20}", text), text


@pytest.mark.parametrize("shape", [(3,), (4, 4), (2, 3)])
def test_a_masked_entry_is_refused(shape):
    value = np.ma.masked_array(np.ones(shape), mask=np.zeros(shape, dtype=bool))
    value.mask.flat[1] = True
    fn = {(3,): CHECKS["as_vector"], (4, 4): CHECKS["as_pose"], (2, 3): CHECKS["as_matrix"]}[shape]
    with pytest.raises(pl.InvalidInput, match="without masked entries, got a MaskedArray of shape"):
        fn(value)


def test_show_and_fmt_are_compact():
    assert c.show(_matrix(np.eye(2))) == "a matrix of shape (2, 2)"
    assert c.show(np.zeros(3).view(Tagged)) == "a Tagged of shape (3,)"
    assert c.show(np.zeros(3)) == "an array of shape (3,)"
    assert c.fmt(1e308) == "1e+308" and c.fmt(-1e308) == "-1e+308" and c.fmt(5e-324) == "4.94066e-324"
    assert c.fmt(0.14) == "0.14" and c.fmt(-0.0) == "-0"
    assert c.fmt_vector([1e308, 0.14, -0.03]) == "[1e+308, 0.14, -0.03]"


# -- the ARMAR closed form (its fast path of plain float arrays) -------------------------------
@pytest.fixture(scope="module")
def armar():
    arm = pl.robots.armar7()
    return arm, pl.ik.ArmarIK(arm)


def test_armar_ik_treats_a_subclass_pose_as_its_plain_array(armar, tmp_path):
    arm, ik = armar
    rng = np.random.default_rng(18)
    for q in rng.uniform(arm.lower, arm.upper, size=(4, 7)):
        T = arm.fk(q)
        truth = {
            "intervals": ik.intervals(T),
            "solve_all": ik.solve_all(T, per_interval=3),
            "nearest": ik.nearest(T, q),
            "humanlike": ik.humanlike(T),
            "solve": ik.solve(T, q[0]),
        }
        for kind, sub in subclasses(T, tmp_path).items():
            assert ik.intervals(sub) == truth["intervals"], kind
            np.testing.assert_array_equal(ik.solve_all(sub, per_interval=3), truth["solve_all"])
            np.testing.assert_array_equal(ik.nearest(sub, q), truth["nearest"])
            np.testing.assert_array_equal(ik.humanlike(sub), truth["humanlike"])
            np.testing.assert_array_equal(ik.solve(sub, q[0]), truth["solve"])
        np.testing.assert_allclose(arm.fk(truth["nearest"]), T, atol=1e-9)  # and the truth is right


@pytest.mark.parametrize("method", ["humanlike", "humanlike_posture", "intervals", "nearest", "solve_all"])
@pytest.mark.parametrize("value", [1e300, 1e308, -1e308, 1e7])
def test_armar_ik_refuses_a_translation_beyond_the_coordinate_cap(armar, method, value):
    arm, ik = armar
    T = arm.fk(0.5 * (arm.lower + arm.upper))
    T[0, 3] = value
    args = (T, np.zeros(7)) if method == "nearest" else (T,)
    with (
        np.errstate(over="raise", invalid="raise", divide="raise"),
        pytest.raises(pl.InvalidInput, match=r"T \(position\): expected entries within"),
    ):
        getattr(ik, method)(*args)


@pytest.mark.parametrize("value", [1e6, -1e6, 2.0, 0.5])
def test_armar_humanlike_of_a_far_pose_is_unreachable_with_compact_numbers(armar, value):
    """Within the cap but beyond the arm: Unreachable (proved: beyond l_s + l_u + l_f), not a bad q_ref."""
    arm, ik = armar
    T = arm.fk(0.5 * (arm.lower + arm.upper))
    T[:3, 3] = value
    with (
        np.errstate(over="raise", invalid="raise", divide="raise"),
        pytest.raises(pl.Unreachable, match="out of reach") as exc,
    ):
        ik.humanlike(T)
    assert "q_ref" not in str(exc.value) and not re.search(r"\d{12}", str(exc.value))


# -- problem files ------------------------------------------------------------------------------
HOAP = """name = "h"
[robot]
kind = "hoap2"
[start]
q_deg = [10.0, 15.0, 0.0, 30.0]
[target]
position = [0.14, 0.03, -0.03]
[vite]
steps = 300
[[controller]]
name = "hybrid-jla"
[limits]
v_max = 3.0
a_max = 20.0
[optimizer]
knots = 10
"""
#: (the text replaced, its key): every number of the file
NUMBERS = [
    ("q_deg = [10.0,", "start.q_deg"),
    ("position = [0.14,", "target.position"),
    ("steps = 300", "vite.steps"),
    ("v_max = 3.0", "limits.v_max"),
    ("a_max = 20.0", "limits.a_max"),
    ("knots = 10", "optimizer.knots"),
]


def _with(text: str, key: str, value: float) -> str:
    head = text.split(" = ")[0]
    if text.endswith(","):  # the first entry of a list
        return HOAP.replace(text, f"{head} = [{value!r},")
    return HOAP.replace(text, f"{head} = {value!r}")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.sampled_from(NUMBERS), value=st.sampled_from(EXTREMES + [1e6, 1e7, -1e7]))
def test_an_extreme_number_in_a_problem_file_names_the_file_and_key_compactly(tmp_path, where, value):
    path = tmp_path / "h.toml"
    path.write_text(_with(*where, value))
    try:
        pl.problems.load(path)
    except pl.PlannerError as exc:
        text = str(exc)
        assert text.startswith(f"{path}: key '"), text
        top = where[1].split(".")[0]
        assert f"key '{top}" in text, text
        assert not INF.search(text) and not re.search(r"\d{20}", text), text


@pytest.mark.parametrize(
    ("text", "value", "key", "shown"),
    [
        ("position = [0.14,", 1e308, "target.position", "1e+308"),
        ("q_deg = [10.0,", 1e308, "start.q_deg", "1e+308"),
        ("position = [0.14,", 1e5, "target", "[100000, 0.03, -0.03]"),
    ],
)
def test_the_examples_of_the_issue(tmp_path, text, value, key, shown):
    path = tmp_path / "h.toml"
    path.write_text(_with(text, key, value))
    with pytest.raises(pl.PlannerError) as exc:
        pl.problems.load(path)
    assert str(exc.value).startswith(f"{path}: key '{key}'") and shown in str(exc.value), str(exc.value)


def test_a_folder_is_not_a_problem(tmp_path):
    with pytest.raises(pl.ProblemFileError, match=r"is a folder, not a problem file") as exc:
        pl.problems.load(tmp_path)
    assert exc.value.path == str(tmp_path)


# -- damaged trajectory files -----------------------------------------------------------------
def _npz(compression: int) -> bytes:
    arm = pl.robots.hoap2()
    t = np.linspace(0.0, 1.0, 11)
    traj = pl.Trajectory(t, np.outer(t, arm.upper * 0.5) + arm.lower * 0.5)
    buf = io.BytesIO()
    arrays = {"t": traj.t, "q": traj.q, "qd": traj.qd, "qdd": traj.qdd, "info": np.array("{}")}
    with zipfile.ZipFile(buf, "w", compression=compression) as z:
        for name, value in arrays.items():
            with z.open(f"{name}.npy", "w") as f:
                np.lib.format.write_array(f, value)
    return buf.getvalue()


NPZ = {"stored": _npz(zipfile.ZIP_STORED), "deflated": _npz(zipfile.ZIP_DEFLATED)}
try:
    NPZ["lzma"] = _npz(zipfile.ZIP_LZMA)
    NPZ["bzip2"] = _npz(zipfile.ZIP_BZIP2)
except RuntimeError:  # a Python without those compressors
    pass


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    kind=st.sampled_from(sorted(NPZ)),
    edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), min_size=1, max_size=6),
    method=st.sampled_from([None, 1, 6, 9, 12, 14, 97, 99]),
    flag=st.sampled_from([None, 0x01, 0x20, 0x40]),
    cut=st.one_of(st.none(), st.integers(1, 10**6)),
)
def test_a_damaged_npz_is_an_invalid_input(tmp_path, kind, edits, method, flag, cut):
    """Bytes changed, a compression method, an encryption or patch flag set, the file cut: InvalidInput.

    Or, when the damage missed every byte read, a trajectory equal to the saved one.
    """
    blob = bytearray(NPZ[kind])
    for at, byte in edits:
        blob[at % len(blob)] = byte
    for header in (b"PK\x03\x04", b"PK\x01\x02"):  # every local and central header
        start = 0
        while (at := blob.find(header, start)) >= 0:
            off = 8 if header == b"PK\x03\x04" else 10
            if method is not None:
                blob[at + off] = method
            if flag is not None:
                blob[at + off - 2] |= flag
            start = at + 4
    if cut is not None:
        blob = blob[: cut % len(blob)]
    path = tmp_path / "damaged.npz"
    path.write_bytes(bytes(blob))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            traj = pl.Trajectory.load(path)
        except pl.InvalidInput as exc:
            assert str(path) in str(exc)
            return
    assert len(traj) == 11 and np.all(np.isfinite(traj.q))


# -- memory layouts and 0-d arrays: the same entries, the same answer -------------------------------
def layouts(v: np.ndarray) -> dict:
    """``v`` (float64) in other layouts of the same entries: Fortran order, strided, big-endian, read-only."""
    strided = np.empty(v.shape + (2,))
    strided[..., 0] = v
    frozen = v.copy()
    frozen.setflags(write=False)
    out = {"strided": strided[..., 0], "big-endian": v.astype(">f8"), "read-only": frozen}
    if v.ndim:  # (np.asfortranarray makes a 0-d array 1-d)
        out["fortran"] = np.asfortranarray(v)
    return out


@settings(max_examples=120, deadline=None)
@given(value=_arrays, check=st.sampled_from(sorted(CHECKS)))
def test_a_layout_gets_the_answer_of_its_plain_array(value, check):
    """Non-contiguous, big-endian or read-only arrays: the plain array's answer, or its refusal."""
    fn = CHECKS[check]
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        truth, refusal = outcome(fn, value)
        for kind, other in layouts(np.asarray(value, dtype=float)).items():
            got, why = outcome(fn, other)
            if refusal is not None:
                assert why is not None and why[0] is refusal[0], (kind, why, refusal)
                continue
            assert why is None, (kind, why)
            np.testing.assert_array_equal(got, truth)
            assert not np.shares_memory(got, other), kind


_SCALAR_CHECKS = {
    "check_number": lambda v: c.check_number(v, "x"),
    "check_positive": lambda v: c.check_positive(v, "x", max=1e300),
    "check_count": lambda v: c.check_count(v, "n", min=0, cap=10**6),
}


@settings(max_examples=120, deadline=None)
@given(
    x=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(EXTREMES), st.integers(-5, 10**7)
    ),
    dtype=st.sampled_from(["f8", ">f8", "f4", "i8", ">i4", "u2"]),
    check=st.sampled_from(sorted(_SCALAR_CHECKS)),
)
def test_a_0d_array_is_the_number_it_holds(x, dtype, check):
    """``np.asarray(x)`` (any real dtype, read-only or not) gets the answer of the scalar it holds.

    The truth is the same check on that NumPy scalar; a 0-d masked array and a 0-d bool array
    are refused, as a masked entry and a bool are.
    """
    fn = _SCALAR_CHECKS[check]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a cast that overflows the dtype: whatever it holds is the truth
        try:
            a = np.asarray(x).astype(dtype)
        except (OverflowError, ValueError):
            return
    truth, refusal = outcome(fn, a[()])
    for value in (a, a.copy()):
        value.setflags(write=False)
        got, why = outcome(fn, value)
        assert (why is None) == (refusal is None) and (why is None or why[0] is refusal[0]), (why, refusal)
        assert why is not None or got == truth
        if why is not None and np.isfinite(a[()]):  # a finite input is never echoed as inf
            assert not INF.search(why[1]) and not re.search(r"\d{20}", why[1]), why[1]
    for refused in (np.ma.masked_array(a, mask=True), np.asarray(bool(x))):
        with pytest.raises(pl.InvalidInput):
            fn(refused)


def test_the_closed_forms_take_a_0d_redundancy_parameter(armar):
    """``solve(T, np.float64(t))`` and ``solve(T, np.asarray(t))``: the same rows."""
    arm, ik = armar
    q = np.array([0.3, -0.4, 0.2, 0.5, 1.2, 0.1, -0.2])
    q = np.clip(q, arm.lower + 0.05, arm.upper - 0.05)
    T = arm.fk(q)
    srs = pl.ik.SrsIK(pl.robots.iiwa14())
    Ts = srs.arm.fk(np.array([0.3, 0.5, -0.2, -0.9, 0.4, 0.7, 0.1]))
    for solver, pose, t in ((ik, T, float(q[0])), (srs, Ts, 0.25)):
        plain = solver.solve(pose, t)
        assert len(plain)
        for other in (np.asarray(t), np.asarray(t).astype(">f8")):
            np.testing.assert_array_equal(solver.solve(pose, other), plain)


# -- entries that are not real numbers: the message says what they are ------------------------------
NOT_REAL = {
    "booleans": lambda v: np.asarray(v != 0),
    "complex numbers": lambda v: v.astype(complex),
    "texts": lambda v: v.astype(str),
    "Python objects": lambda v: np.array([*np.ravel(v)[:-1], None] if v.size else [None], dtype=object),
}


@settings(max_examples=150, deadline=None)
@given(value=_arrays, kind=st.sampled_from(sorted(NOT_REAL)), check=st.sampled_from(sorted(CHECKS)))
def test_entries_that_are_not_real_numbers_are_named(value, kind, check):
    """Booleans, complex numbers, texts or a None among objects: refused, the message naming them.

    Held out: such an array of the right shape was refused as "expected a numeric array of
    shape (N, 3), got an array of shape (2, 3)", naming nothing that was wrong, and a shape
    of any length was printed as -1 ("(-1, 3)").
    """
    bad = NOT_REAL[kind](value)
    with pytest.raises(pl.InvalidInput) as err:
        CHECKS[check](bad)
    message = str(err.value)
    shape = np.ravel(bad).shape if check == "as_times" else bad.shape  # (as_times gets it raveled)
    assert f"of {kind} of shape {shape}" in message, message
    assert "-1" not in message.replace("-1e", ""), message


def test_entry_points_name_entries_that_are_not_real_numbers(armar, tmp_path):
    """ArmarIK.solve with a complex pose, Trajectory with boolean samples, a file with a text key."""
    arm, ik = armar
    T = arm.fk(0.5 * (arm.lower + arm.upper))
    with pytest.raises(pl.InvalidInput, match=r"^T: .*got an array of complex numbers of shape \(4, 4\)$"):
        ik.solve(T.astype(complex), 0.1)
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(
        pl.InvalidInput, match=r"^q: expected a numeric array of shape \(11, N\), got an array of booleans"
    ):
        pl.Trajectory(t, np.zeros((11, 7), dtype=bool))
    path = tmp_path / "texts.npz"
    pl.Trajectory(t, np.zeros((11, 7))).save(path)
    arrays = dict(np.load(path))
    arrays["qd"] = arrays["qd"].astype(str)
    np.savez(path, **arrays)
    with pytest.raises(pl.InvalidInput) as err:
        pl.Trajectory.load(path)
    assert str(path) in str(err.value) and "qd: " in str(err.value), str(err.value)
    assert "got an array of texts of shape (11, 7)" in str(err.value), str(err.value)


# -- dtypes wider or narrower than float64 --------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(
    value=_arrays,
    check=st.sampled_from(sorted(CHECKS)),
    dtype=st.sampled_from(["f2", "f4", "g", ">f8", "i8", "u1"]),
)
def test_another_float_or_integer_dtype_gets_the_answer_of_its_float64_cast(value, check, dtype):
    """float16 / float32 / long double / integer arrays: the answer the float64 cast of their entries gets.

    The truth: the same check on ``other.astype(float)``, made here (the entries each dtype holds).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # a float16 cast of 1e308 holds inf: the truth says so
        try:
            other = value.astype(dtype)
        except (OverflowError, ValueError):
            return
    fn = CHECKS[check]
    with np.errstate(over="raise", invalid="raise", divide="raise"):
        truth, refusal = outcome(fn, other.astype(float))
        got, why = outcome(fn, other)
    assert (why is None) == (refusal is None) and (why is None or why[0] is refusal[0]), (why, refusal)
    if why is None:
        assert type(got) is np.ndarray and got.dtype == np.float64
        np.testing.assert_array_equal(got, truth)


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_a_long_double_beyond_float_range_is_refused_by_name(check):
    """A long double entry of 1e400 (finite in its dtype, beyond float64's ±1.8e308).

    Held out (round four): the cast to float raised NumPy's RuntimeWarning "overflow encountered in
    cast" (an exception under ``-W error``) on every array check, before the entry was refused as inf.
    """
    if np.finfo(np.longdouble).max <= np.finfo(float).max:
        pytest.skip("long double is float64 on this platform")
    wide = np.longdouble
    value = np.eye(4).astype(wide) if check == "as_pose" else np.full((1, 3), 0.5, dtype=wide)
    if check in ("as_vector", "as_rates", "as_bounds", "as_target", "as_times"):
        value = value[0]
    value.flat[1 if check != "as_pose" else 3] = np.longdouble("1e400")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(pl.InvalidInput, match=r"within float range \(±1\.8e308\), got an array of shape"):
            CHECKS[check](value)
