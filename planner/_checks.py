"""Input validation shared by the public functions and the problem-file loader.

One rule, one message, wherever a value comes from: a Python argument or a key of a
problem file. Each check returns the value in canonical form (a float, an int, a float
array) or raises :class:`~planner.errors.InvalidInput` with the message
``"<name>: expected <what>, got <value>"``; the problem loader passes
``name = "<file>: key '<dotted.key>'"`` and so reports the file, the key and the rule in
the same words. Never ``assert`` for user input.

Caps
----
Every array the toolkit allocates from a user-given count has its size computed first
and refused beyond a cap (:func:`check_size`), so that a typo (``steps = 1000000000``)
is an error message, not tens of GiB or hours of silent work. The caps, in one place:

======================  ==========  ===============================================
constant                value       what it bounds
======================  ==========  ===============================================
``MAX_STEPS``           100 000     VITE steps of one rollout
``MAX_KNOTS``           1 000       knots of one trajectory optimization (solve cost:
                                    benchmarks/trajopt.md)
``MAX_SAMPLES``         200 000     samples of one trajectory (duration / dt + 1)
``MAX_WAYPOINTS``       1 000       waypoints of a followed hand path
``MAX_PATH_POINTS``     20 000      waypoints of a retimed joint path (its spline
                                    knots; time and memory at the cap: benchmarks/trajopt.md)
``MIN_DT``, ``MAX_DT``  1e-6, 10    a sample step [s]
``MIN_DURATION``        1e-3        a motion's duration [s]
``MAX_DURATION``        1e4         (idem)
``MIN_RATE``            1e-3        a joint velocity / acceleration limit [rad/s, rad/s²]
``MAX_RATE``            1e4         (idem)
``MAX_JERK``            1e6         a joint jerk limit [rad/s³] (≥ ``MIN_RATE``)
``MIN_LENGTH``          1e-6        a link length [m]
``MAX_LENGTH``          100         (idem)
``MAX_NAME_LENGTH``     64          a name that becomes a file name
``MAX_LABEL_LENGTH``    256         a label that is looked up, not written (a frame name)
``MAX_PATH_LENGTH``     4096        a file path
``MAX_BATCH``           1 000 000   configurations of one vectorized FK call
``MAX_ELEMENTS``        50 000 000  numbers of any one array argument (400 MB)
``MAX_JOINTS``          100         joints of an arm, variables of a projection QP
``MAX_RESTARTS``        10 000      random starts of one numeric IK solve
``MAX_ITERATIONS``      10 000      the patience (iterations without progress) of
                                    one numeric search
``MAX_SEED``            2**63 − 1   a random seed (a non-negative 64-bit integer)
``MAX_PER_INTERVAL``    10 000      samples of the redundancy parameter per feasible
                                    interval of a closed-form ``solve_all`` (~4 s
                                    and ~200 000 rows for the iiwa at the cap)
``MAX_MAGNITUDE``       1e6         a joint value, coordinate or per-step quantity
                                    [rad, m]: larger is refused, so that no sum or
                                    product of a few of them overflows
``MIN_WEIGHT``          1e-9        a weight, a weight ratio or an inverse weight
``MAX_WEIGHT``          1e9         (idem)
``MIN_GAIN``            1e-6        a VITE gain per step (α, β)
``MIN_TOL``             1e-12       a tolerance [m, rad, rad/s]
``MAX_DERIVATIVE``      1e20        a velocity or acceleration sample of a
                                    trajectory [rad/s, rad/s²]: differences of
                                    samples within ±MAX_MAGNITUDE at steps ≥ MIN_DT
                                    stay below it (≤ 3e12 and 9e18)
======================  ==========  ===============================================
"""

from __future__ import annotations

import math
import numbers
import os
import re

import numpy as np

from planner.errors import InvalidInput

__all__ = [
    "check_margin",
    "MAX_STEPS",
    "MAX_KNOTS",
    "MAX_SAMPLES",
    "MAX_WAYPOINTS",
    "MAX_PATH_POINTS",
    "MIN_DT",
    "MAX_DT",
    "MIN_DURATION",
    "MAX_DURATION",
    "MIN_RATE",
    "MAX_RATE",
    "MAX_JERK",
    "MIN_LENGTH",
    "MAX_LENGTH",
    "MAX_NAME_LENGTH",
    "MAX_LABEL_LENGTH",
    "MAX_PATH_LENGTH",
    "MAX_BATCH",
    "MAX_ELEMENTS",
    "MAX_JOINTS",
    "MAX_RESTARTS",
    "MAX_ITERATIONS",
    "MAX_SEED",
    "MAX_PER_INTERVAL",
    "MAX_MAGNITUDE",
    "MIN_WEIGHT",
    "MAX_WEIGHT",
    "MIN_GAIN",
    "MIN_TOL",
    "MAX_DERIVATIVE",
    "show",
    "fmt",
    "fmt_vector",
    "check_number",
    "check_positive",
    "check_count",
    "check_size",
    "check_samples",
    "file_problem",
    "check_flag",
    "check_choice",
    "check_instance",
    "as_name",
    "as_label",
    "as_path",
    "as_vector",
    "as_matrix",
    "as_pose",
    "as_target",
    "as_limits",
    "as_rates",
    "as_bounds",
    "as_batch",
    "as_times",
]

MAX_STEPS = 100_000
MAX_KNOTS = 1_000
MAX_SAMPLES = 200_000
MAX_WAYPOINTS = 1_000
MAX_PATH_POINTS = 20_000
MIN_DT = 1e-6
MAX_DT = 10.0
MIN_DURATION = 1e-3
MAX_DURATION = 1e4
MIN_RATE = 1e-3
MAX_RATE = 1e4
MAX_JERK = 1e6
MIN_LENGTH = 1e-6
MAX_LENGTH = 100.0
MAX_NAME_LENGTH = 64
MAX_LABEL_LENGTH = 256
MAX_PATH_LENGTH = 4096
MAX_BATCH = 1_000_000
MAX_ELEMENTS = 50_000_000
MAX_JOINTS = 100
MAX_RESTARTS = 10_000
MAX_ITERATIONS = 10_000
MAX_SEED = 2**63 - 1
MAX_PER_INTERVAL = 10_000
MAX_MAGNITUDE = 1e6
MIN_WEIGHT = 1e-9
MAX_WEIGHT = 1e9
MIN_GAIN = 1e-6
MIN_TOL = 1e-12
MAX_DERIVATIVE = 1e20

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def fmt(x) -> str:
    """Format a number for a message: ``%.6g`` (1e+308 stays 1e+308, never inf or 309 digits)."""
    try:
        return f"{float(x):.6g}"
    except (TypeError, ValueError, OverflowError):
        return show(x)


def fmt_vector(v) -> str:
    """Format a vector for a message, each entry by :func:`fmt`: ``[0.14, 0.03, -1e+308]``."""
    return "[" + ", ".join(fmt(x) for x in np.ravel(v)) + "]"


#: What :func:`show` calls the entries of an array of a dtype kind that is not a real number.
_ENTRY_KINDS = {
    "b": "booleans",
    "c": "complex numbers",
    "U": "texts",
    "S": "bytes",
    "O": "Python objects",
    "V": "records",
    "M": "dates",
    "m": "time spans",
}


def show(value) -> str:
    """Describe ``value`` briefly for an error message (never its whole content)."""
    if isinstance(value, str):
        text = repr(value)
        return text if len(text) <= 40 else f"a string of {len(value)} characters"
    if isinstance(value, bool):
        return repr(value)
    if isinstance(value, numbers.Integral) and abs(int(value)) >= 10**15:
        return f"an integer of {len(str(abs(int(value))))} digits"
    if isinstance(value, (numbers.Real, np.generic)):
        return repr(value.item() if isinstance(value, np.generic) else value)
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, np.ndarray):
        kind = "an array" if type(value) is np.ndarray else f"a {type(value).__name__}"
        entries = _ENTRY_KINDS.get(value.dtype.kind, f"{value.dtype.name} entries")
        of = "" if value.dtype.kind in "fiu" else f" of {entries}"
        return f"{kind}{of} of shape {value.shape}"
    return f"a {type(value).__name__}"


def _fail(name: str, expected: str, value):
    raise InvalidInput(f"{name}: expected {expected}, got {show(value)}")


def _unwrapped(value):
    """Return a 0-d plain ndarray (or memmap) of a real dtype as its NumPy scalar, else ``value``.

    ``np.asarray(0.3)``, a reduction's 0-d result or a read-only / big-endian 0-d array
    is the number it holds; a 0-d masked array or a subclass is not unwrapped (refused).
    """
    if type(value) in (np.ndarray, np.memmap) and value.ndim == 0 and value.dtype.kind in "iuf":
        return value[()]
    return value


def _real(value, name: str, expected: str) -> float:
    """``value`` as a finite float (bool, strings and integers beyond float range refused)."""
    value = _unwrapped(value)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        _fail(name, expected, value)
    try:
        x = float(value)
    except (OverflowError, ValueError, TypeError):
        _fail(name, expected, value)
    if not math.isfinite(x):
        _fail(name, expected, value)
    return x


def _range_text(kind: str, lo, hi, *, lo_open: bool = False) -> str:
    if lo is not None and hi is not None:
        return f"{kind} {'>' if lo_open else '≥'} {lo:g} and ≤ {hi:g}"
    if lo is not None:
        return f"{kind} {'>' if lo_open else '≥'} {lo:g}"
    if hi is not None:
        return f"{kind} ≤ {hi:g}"
    return kind


def check_number(value, name: str, *, min: float | None = None, max: float | None = None) -> float:
    """Check a finite real number with ``min ≤ value ≤ max`` (either bound optional)."""
    expected = _range_text("a finite number", min, max)
    x = _real(value, name, expected)
    if (min is not None and x < min) or (max is not None and x > max):
        _fail(name, expected, value)
    return x


def check_positive(value, name: str, *, min: float | None = None, max: float | None = None) -> float:
    """Check a finite number > 0 (and ≥ ``min``, ≤ ``max`` when given).

    A length, a duration, a rate, a step.
    """
    if min is not None:
        expected = _range_text("a number", min, max)
    else:
        expected = _range_text("a number", 0, max, lo_open=True)
    x = _real(value, name, expected)
    if x <= 0 or (min is not None and x < min) or (max is not None and x > max):
        _fail(name, expected, value)
    return x


def check_margin(margin, lower, upper) -> float:
    """Check a margin to the joint limits [rad]: a real number m with 0 ≤ m < ½ min(upper − lower).

    ``lower``, ``upper`` (n,) [rad]: the limits the margin shrinks at both ends (a closed
    form's ``nearest(..., margin=m)`` searches within [lower + m, upper − m]). A bool, an
    array, a string or an integer beyond float range is refused, as is NaN.
    """
    real = isinstance(margin, numbers.Real) and not isinstance(margin, (bool, np.bool_))
    try:
        m = float(margin) if real else math.nan
    except OverflowError:
        m = math.nan
    half = 0.5 * float(np.min(np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)))
    if not (0.0 <= m < half):
        raise InvalidInput(
            f"margin must be an angle in [0, {half:.4f}) rad (half the narrowest joint range), "
            f"got {show(margin)}"
        )
    return m


def check_count(value, name: str, *, min: int = 1, cap: int) -> int:
    """Check an integer ``min ≤ value ≤ cap`` (a count of steps, knots, samples, ...)."""
    expected = f"an integer ≥ {min} and ≤ {cap}"
    value = _unwrapped(value)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        _fail(name, expected, value)
    k = int(value)
    if k < min or k > cap:
        _fail(name, expected, value)
    return k


def check_size(n_elements, name: str, *, cap: int) -> int:
    """Check a size computed from user input before anything of that size is allocated.

    A size such as ``duration / dt`` or ``segments × samples``: refused beyond ``cap`` (or
    when not finite).
    """
    try:
        size = float(n_elements)
    except (OverflowError, TypeError, ValueError):
        size = math.inf
    if not math.isfinite(size) or size > cap:
        what = "an unbounded number of" if not math.isfinite(size) else f"{size:.4g}"
        raise InvalidInput(f"{name}: this makes {what} samples, beyond the cap of {cap}")
    return int(size)


def check_samples(duration: float, name: str, *, dt: float, cap: int = MAX_SAMPLES) -> int:
    """Return the sample count duration / dt + 1 of a trajectory [s, s], refused beyond ``cap``."""
    try:
        count = duration / dt + 1.0
    except (OverflowError, ZeroDivisionError):
        count = math.inf
    return check_size(count, f"{name} (duration {duration:g} s every dt = {dt:g} s)", cap=cap)


def check_flag(value, name: str) -> bool:
    """Check a yes/no option: ``True`` or ``False`` (a Python or NumPy bool; not 0, 1 or a string)."""
    if not isinstance(value, (bool, np.bool_)):
        _fail(name, "True or False", value)
    return bool(value)


def check_choice(value, name: str, choices) -> str:
    """One of the strings ``choices``, exactly (a ``str``: not bytes, a list, another case)."""
    if not isinstance(value, str) or value not in tuple(choices):
        _fail(name, "one of " + ", ".join(repr(str(c)) for c in choices), value)
    return str(value)


def check_instance(value, name: str, kind: type | tuple, what: str):
    """``value`` itself when it is an instance of ``kind`` (described as ``what``)."""
    if not isinstance(value, kind):
        _fail(name, what, value)
    return value


def as_name(value, name: str = "name") -> str:
    """Check a plain file-name-safe identifier.

    Letters, digits, ``_ . + -``, starting with a letter or a digit, at most
    :data:`MAX_NAME_LENGTH` characters (so no ``/``, ``..``, spaces, control characters or
    NUL: it can become a file name under an output folder).
    """
    expected = (
        f"a name of 1 to {MAX_NAME_LENGTH} characters: letters, digits, '_', '.', '+', '-', "
        "starting with a letter or a digit"
    )
    if not isinstance(value, str) or len(value) > MAX_NAME_LENGTH or not _NAME.fullmatch(value):
        _fail(name, expected, value)
    return value


def as_label(value, name: str) -> str:
    """Check a label looked up in a model (a frame or joint name).

    A non-empty string of at most :data:`MAX_LABEL_LENGTH` printable characters.
    """
    expected = f"a name of 1 to {MAX_LABEL_LENGTH} printable characters"
    if not isinstance(value, str) or not 0 < len(value) <= MAX_LABEL_LENGTH or not value.isprintable():
        _fail(name, expected, value)
    return value


def as_path(value, name: str = "path") -> str:
    """Check a file path.

    A ``str`` or ``os.PathLike`` naming a non-empty ``str`` path of at most
    :data:`MAX_PATH_LENGTH` characters without NUL (bytes paths refused).
    """
    expected = f"a file path (str or os.PathLike) of 1 to {MAX_PATH_LENGTH} characters without NUL"
    try:
        path = os.fspath(value)
    except TypeError:
        _fail(name, expected, value)
    if not isinstance(path, str) or not 0 < len(path) <= MAX_PATH_LENGTH or "\0" in path:
        _fail(name, expected, path)
    return path


def file_problem(path: str, what: str) -> str | None:
    """Say why ``path`` cannot be read as a ``what`` file, or None when it is a regular file.

    Decided by ``stat`` alone, so a FIFO (which would block ``open``) or a device (which would
    read without end, e.g. a link to ``/dev/zero``) is never opened: "WHAT file not found: PATH",
    "PATH: is a folder, not a WHAT file" or "PATH: not a regular file (a device, a FIFO or a
    socket)". Symbolic links are followed.
    """
    if os.path.isfile(path):
        return None
    if os.path.isdir(path):
        return f"{path}: is a folder, not a {what} file"
    if os.path.exists(path):
        return f"{path}: not a regular file (a device, a FIFO or a socket)"
    return f"{what} file not found: {path}"


def _size_of(value) -> int | None:
    """Return the number of entries of an array-like, without copying it (None if unknown)."""
    if isinstance(value, np.ndarray):
        return int(value.size)
    if isinstance(value, (list, tuple)):
        total = len(value)
        return total * len(value[0]) if total and isinstance(value[0], (list, tuple, np.ndarray)) else total
    return None


def _plain(value, name: str, expected: str):
    """Return an ndarray subclass as the plain ndarray of its entries (a view, no copy); else ``value``.

    ``np.matrix`` (always 2-D), a memmap or any other subclass then obeys ndarray's rules
    (shape, indexing, products), as ``np.array(value, dtype=float)`` would make it; a
    masked array with a masked entry is refused (the entry has no value).
    """
    if not isinstance(value, np.ndarray) or type(value) is np.ndarray:
        return value
    if isinstance(value, np.ma.MaskedArray) and np.ma.getmaskarray(value).any():
        _fail(name, f"{expected} without masked entries", value)
    return value.view(np.ndarray)


def _as_float(value, name: str, want: str) -> np.ndarray:
    """Return ``value`` as a float ndarray, a new one (never a subclass such as ``np.matrix``).

    Every array check goes through here. An ndarray subclass counts as the plain array
    of its entries (:func:`_plain`). Strings, booleans, numbers beyond float range and
    arrays of more than :data:`MAX_ELEMENTS` entries (checked before any copy) are refused.
    """
    expected = f"a numeric array of shape {want}"
    value = _plain(value, name, expected)
    if isinstance(value, (str, bytes, dict)):
        _fail(name, expected, value)
    size = _size_of(value)
    if size is not None and size > MAX_ELEMENTS:
        raise InvalidInput(f"{name}: expected at most {MAX_ELEMENTS} numbers, got {show(value)}")
    try:
        raw = value if isinstance(value, np.ndarray) else np.array(value, dtype=object)
    except (TypeError, ValueError, RecursionError):
        _fail(name, expected, value)
    if raw.dtype.kind == "O":
        if not all(isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) for v in raw.flat):
            _fail(name, expected, value)
    elif raw.dtype.kind not in "fiu":
        _fail(name, expected, value)
    try:
        with np.errstate(over="raise"):  # a long double or Python int beyond float range
            arr = np.array(raw, dtype=float)
    except FloatingPointError:
        raise InvalidInput(
            f"{name}: expected numbers within float range (±1.8e308), got {show(value)} with one beyond it"
        ) from None
    except (TypeError, ValueError, OverflowError):
        _fail(name, expected, value)
    return arr


def _check_bound(arr: np.ndarray, name: str, bound: float | None) -> np.ndarray:
    largest = float(np.max(np.abs(arr))) if arr.size else 0.0
    if bound is not None and largest > bound:
        raise InvalidInput(f"{name}: expected entries within ±{bound:g}, got one of magnitude {largest:.3g}")
    return arr


def as_vector(value, n: int, name: str = "q", *, bound: float | None = None) -> np.ndarray:
    """Return ``value`` as a finite float array of shape (n,), else raise InvalidInput.

    With ``bound``, entries beyond ±bound are refused too.
    """
    arr = _as_float(value, name, f"({n},)")
    if arr.shape != (n,):
        raise InvalidInput(f"{name} must have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite, got {arr.tolist()}")
    return _check_bound(arr, name, bound)


def as_matrix(
    value, shape: tuple[int, ...], name: str, *, bound: float | None = None, cap: int | None = None
) -> np.ndarray:
    """Return ``value`` as a finite float array of the given shape (-1 = any length).

    A wrong shape is named with a letter per free axis: (−1, 3) as "(N, 3)", (−1, −1) as "(N, M)".

    With ``bound``, entries beyond ±bound are refused; with ``cap``, more than ``cap`` rows
    (first axis) are refused before the array is copied.
    """
    if cap is not None and isinstance(value, np.ndarray) and value.ndim and value.shape[0] > cap:
        raise InvalidInput(f"{name}: expected at most {cap} rows, got {show(value)}")
    free = iter("NMKL")  # each free axis its own letter: (−1, −1) reads "(N, M)", not "(N, N)"
    want = "(" + ", ".join(next(free, "N") if s == -1 else str(s) for s in shape)
    want += ",)" if len(shape) == 1 else ")"
    arr = _as_float(value, name, want)
    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape, strict=True)):
        raise InvalidInput(f"{name} must have shape {want}, got shape {arr.shape}")
    if cap is not None and arr.ndim and arr.shape[0] > cap:
        raise InvalidInput(f"{name}: expected at most {cap} rows, got {show(arr)}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite (it contains NaN or inf)")
    return _check_bound(arr, name, bound)


def as_pose(value, name: str = "T", *, tol: float = 1e-6, bound: float | None = None) -> np.ndarray:
    """Return ``value`` as a (4, 4) rigid transform, else raise InvalidInput.

    The rotation block must satisfy ‖RᵀR − I‖∞ ≤ tol and det R > 0, the last row
    must be (0, 0, 0, 1). The entries are finite; a rotation entry beyond ±(1 + tol) is
    refused before any product is formed (so an extreme finite value cannot overflow);
    with ``bound``, a translation beyond ±bound is refused.
    """
    T = as_matrix(value, (4, 4), name)
    _check_bound(T[:3, 3], f"{name} (position)", bound)
    R = T[:3, :3]
    if np.max(np.abs(R)) > 1.0 + tol or np.max(np.abs(R.T @ R - np.eye(3))) > tol or np.linalg.det(R) <= 0:
        raise InvalidInput(f"{name} is not a rigid transform: its rotation block is not orthonormal")
    if np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        raise InvalidInput(f"{name} is not a homogeneous transform: last row must be (0, 0, 0, 1)")
    return T


def as_target(value, name: str = "target", *, bound: float | None = None) -> np.ndarray:
    """Check a hand target: a position (3,) [m] or a rigid pose (4, 4), finite.

    With ``bound``: coordinates within ±bound [m].
    """
    arr = _as_float(value, name, "(3,) or (4, 4)")
    if arr.shape == (3,):
        return as_vector(arr, 3, name, bound=bound)
    if arr.shape == (4, 4):
        return as_pose(arr, name, bound=bound)
    raise InvalidInput(f"{name} must be a hand position (3,) [m] or a pose (4, 4), got shape {arr.shape}")


def as_limits(
    lower, upper, n: int, name: str = "limits", *, bound: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Joint limits ``lower`` < ``upper`` (each (n,), finite; with ``bound``, within ±bound)."""
    lo = as_vector(lower, n, f"{name} (lower)", bound=bound)
    hi = as_vector(upper, n, f"{name} (upper)", bound=bound)
    if not np.all(lo < hi):
        i = int(np.flatnonzero(~(lo < hi))[0])
        raise InvalidInput(
            f"{name}: expected lower < upper for every joint, joint {i} has {lo[i]:g} ≥ {hi[i]:g}"
        )
    return lo, hi


def as_rates(value, n: int, name: str, *, min: float = MIN_RATE, max: float = MAX_RATE) -> np.ndarray:
    """Check a per-joint rate limit (a velocity, acceleration or jerk bound).

    One number for every joint or ``n`` numbers, each ``min ≤ x ≤ max``; returned as a
    float array (n,).
    """
    expected = f"{_range_text('a number', min, max)}, or {n} such numbers"
    arr = _as_float(value, name, f"() or ({n},)")
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < min) or np.any(arr > max):
        _fail(name, expected, value)
    return arr


def as_bounds(value, n: int, name: str, *, bound: float = MAX_MAGNITUDE) -> np.ndarray:
    """Check a one-sided bound per joint (a position limit).

    One number for every joint or ``n`` numbers, ``-inf`` / ``inf`` for none, finite ones
    within ±``bound``; NaN refused. Returned as a float array (n,).
    """
    expected = f"a number within ±{bound:g} (or ±inf for none), or {n} such numbers"
    arr = _as_float(value, name, f"() or ({n},)")
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    finite = np.isfinite(arr)
    if arr.shape != (n,) or np.any(np.isnan(arr)) or np.any(np.abs(arr[finite]) > bound):
        _fail(name, expected, value)
    return arr


def as_batch(
    value, tail: tuple[int, ...], name: str, *, bound: float | None = None, cap: int = MAX_BATCH
) -> np.ndarray:
    """Return a finite float array of shape (..., *tail).

    Any number of leading (batch) axes holding at most ``cap`` items (checked before any
    copy of an ndarray), e.g. joint angles (..., n) of a vectorized FK; with ``bound``,
    entries beyond ±bound refused.
    """
    want = "(..., " + ", ".join(str(s) for s in tail) + ")" if tail else "(...)"
    if isinstance(value, np.ndarray) and value.ndim >= len(tail):
        items = math.prod(value.shape[: value.ndim - len(tail)])
        if items > cap:
            raise InvalidInput(f"{name}: expected at most {cap} items of shape {tail}, got {show(value)}")
    arr = _as_float(value, name, want)
    lead = arr.ndim - len(tail)
    if lead < 0 or arr.shape[lead:] != tuple(tail):
        raise InvalidInput(f"{name} must have shape {want}, got shape {arr.shape}")
    if math.prod(arr.shape[:lead]) > cap:
        raise InvalidInput(f"{name}: expected at most {cap} items of shape {tail}, got {show(arr)}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite (it contains NaN or inf)")
    return _check_bound(arr, name, bound)


def as_times(
    value, name: str = "t", *, min_step: float = MIN_DT, bound: float = MAX_MAGNITUDE, cap: int = MAX_SAMPLES
) -> np.ndarray:
    """Check sample times [s]: a finite float array (N,), 1 ≤ N ≤ ``cap``.

    Entries within ±``bound``, strictly increasing by steps t_{k+1} − t_k ≥ ``min_step``
    (up to a relative 1e-3, the rounding of times such as k·dt).
    """
    t = as_matrix(value, (-1,), name, bound=bound, cap=cap)
    if t.shape[0] < 1:
        raise InvalidInput(f"{name}: expected at least one sample time, got none")
    if t.shape[0] > 1:
        steps = np.diff(t)
        smallest = float(np.min(steps))
        if not smallest >= min_step * (1.0 - 1e-3):
            raise InvalidInput(
                f"{name}: expected increasing times with steps ≥ {min_step:g} s, "
                f"got a step of {smallest:.3g} s"
            )
    return t
