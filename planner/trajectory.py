"""Sampled joint trajectories with hand positions.

Evaluated at any time, saved to and loaded from CSV or NPZ.
"""

from __future__ import annotations

import json
import math
import os
import struct
import warnings
import zipfile
import zlib

import numpy as np

from planner._atomic import _signals_held, atomic_path, write_reason
from planner._checks import (
    MAX_DERIVATIVE,
    MAX_ELEMENTS,
    MAX_MAGNITUDE,
    MAX_SAMPLES,
    as_label,
    as_matrix,
    as_name,
    as_path,
    as_times,
    check_instance,
    check_number,
    check_positive,
    file_problem,
)
from planner.errors import InvalidInput, PlannerError
from planner.polynomial import KnotStates, PiecewisePolynomial
from planner.results import Result, result_from_info
from planner.robots.arm import Arm

__all__ = ["Trajectory"]

_BLOCK = (
    1024  # samples per block of the cubic check: (1024, n) temporaries come from the heap, not fresh pages
)


class Trajectory:
    """A trajectory sampled at times ``t``.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times [s]: 1 ≤ N ≤ ``MAX_SAMPLES``, within ±``MAX_MAGNITUDE``, increasing
        by steps ≥ ``MIN_DT`` (:func:`planner._checks.as_times`).
    q, qd, qdd : ndarray (N, n)
        Joint positions [rad] (within ±``MAX_MAGNITUDE``), velocities [rad/s] and
        accelerations [rad/s²] (within ±``MAX_DERIVATIVE``). When not given, ``qd`` and
        ``qdd`` are central differences of ``q`` (``numpy.gradient``).
    x : ndarray (N, 3)
        Hand positions [m] (within ±``MAX_MAGNITUDE``): given, or the FK of ``q`` when
        ``arm`` (a :class:`~planner.robots.Arm` of n joints) is given.
    info : dict
        JSON data: a record of how it was made (controller, solver status, ...), kept as
        its JSON round trip (NumPy values become numbers and lists). Given a typed record
        (:mod:`planner.results`), its dict view.
    result : planner.results.Result or None
        The typed record (:class:`~planner.results.ReachInfo`, ``OptimumInfo``,
        ``RetimeInfo``) rebuilt from ``info`` when its ``"result_type"`` names one, else
        None (a plain record). Taken from ``info`` at construction: editing ``info``
        afterwards does not change it.
    extras : dict of str → ndarray (N, k)
        Further per-sample series, e.g. the JLA weight ratios of eq. 12.
    joint_names : tuple of str or None
        The joints' names, in the order of q's columns: given, or the ``arm``'s
        (:attr:`~planner.robots.Arm.joint_names`) when an arm is given; None when neither
        is (saved and loaded with the trajectory; :mod:`planner.export` writes them).
    cubic : planner.polynomial.KnotStates or None
        The knot states of the exact piecewise cubic the samples were taken from (an
        optimizer's result, a :class:`planner.trajopt.transcription.Solution`; after
        :meth:`load`, the saved :class:`~planner.polynomial.KnotStates`), its time origin
        at ``t[0]``, or None. Checked on construction: its duration is ``t[-1] − t[0]`` and
        it reproduces q, qd, qdd at the sample times to 10⁻⁹ (relative to 1 + their
        largest magnitude).
    polynomial : planner.polynomial.PiecewisePolynomial
        The motion :meth:`at` evaluates, on [t[0], t[-1]] (built on first use): the cubic
        when kept, else the not-a-knot spline of the samples.

    Every value is checked on construction (:class:`~planner.errors.InvalidInput`
    otherwise), so that the metrics of any trajectory are finite sums of finite terms.
    """

    def __init__(
        self,
        t,
        q,
        *,
        qd=None,
        qdd=None,
        x=None,
        arm=None,
        info=None,
        extras=None,
        cubic=None,
        joint_names=None,
    ):
        self.t = as_times(t, "t")
        N = self.t.shape[0]
        self.q = as_matrix(q, (N, -1), "q", bound=MAX_MAGNITUDE)
        n = self.q.shape[1]
        if n < 1:
            raise InvalidInput("q: expected at least one joint (column), got none")
        self.qd = self._series(qd, self.q, "qd", (N, n))
        self.qdd = self._series(qdd, self.qd, "qdd", (N, n))
        if arm is not None:
            check_instance(arm, "arm", Arm, "a planner.robots.Arm or None")
            if arm.n != n:
                raise InvalidInput(f"arm: expected an arm of {n} joints (the columns of q), got {arm.n}")
        if x is None and arm is not None:
            x = arm.fk_batch(self.q)[:, :3, 3]
        self.x = None if x is None else as_matrix(x, (N, 3), "x", bound=MAX_MAGNITUDE)
        self.info = _as_info(info.as_info() if isinstance(info, Result) else info)
        self.result = result_from_info(self.info)
        self.extras = _as_extras(extras, N)
        self.cubic = None if cubic is None else self._checked_cubic(cubic)
        if joint_names is None and arm is not None:
            joint_names = arm.joint_names
        self.joint_names = None if joint_names is None else _as_joint_names(joint_names, n)
        self._polynomial: PiecewisePolynomial | None = None

    def _checked_cubic(self, cubic):
        """Return ``cubic`` checked against the samples, else raise InvalidInput.

        ``cubic`` must be the KnotStates (a transcription Solution) of n joints over
        [0, t[-1] − t[0]] that reproduce the samples (q, qd, qdd to 10⁻⁹ (1 + their largest
        magnitude)), evaluated at the sample times by :func:`_cubic_states`.
        """
        check_instance(
            cubic,
            "cubic",
            KnotStates,
            "a planner.trajopt.transcription.Solution (a planner.polynomial.KnotStates) or None",
        )
        K = np.shape(cubic.q)[0] if np.ndim(cubic.q) == 2 else 0
        states = [
            as_matrix(
                getattr(cubic, key), (rows, self.n), f"cubic.{key}", bound=MAX_DERIVATIVE, cap=MAX_SAMPLES
            )
            for key, rows in (("q", K), ("qd", K), ("qdd", K), ("jerk", K - 1))
        ]
        if K < 2:
            raise InvalidInput("cubic: expected at least two knots")
        T = check_positive(cubic.duration, "cubic.duration [s]", max=MAX_MAGNITUDE)
        if not abs(T - self.duration) <= 1e-9 * max(1.0, self.duration):
            raise InvalidInput(f"cubic: its duration {T:.12g} s is not the samples' {self.duration:.12g} s")
        keys, times, errors = ("q", "qd", "qdd"), self.t - self.t[0], np.zeros(3)
        for start in range(0, len(times), _BLOCK):
            block = slice(start, start + _BLOCK)
            for i, value in enumerate(_cubic_states(*states, T, times[block])):
                value -= getattr(self, keys[i])[block]
                errors[i] = max(errors[i], float(np.max(np.abs(value, out=value))))
        for key, err in zip(keys, errors, strict=True):
            sampled = getattr(self, key)
            if not err <= 1e-9 * (1.0 + max(float(np.max(sampled)), -float(np.min(sampled)))):
                raise InvalidInput(f"cubic: its {key} differs from the samples' by {err:.3g}")
        return cubic

    # -- evaluation ------------------------------------------------------------------
    @property
    def polynomial(self) -> PiecewisePolynomial:
        """The exact motion q(t) on [t[0], t[-1]] that :meth:`at` evaluates.

        An optimizer's trajectory (``cubic`` kept): its piecewise cubic
        (:meth:`~planner.polynomial.PiecewisePolynomial.from_knot_states`) moved to start at
        t[0]. A sampled one: the not-a-knot cubic spline of the samples q(t_k)
        (``scipy.interpolate.CubicSpline``), its last interval split at its midpoint and the
        second half expanded about t[-1] with the last sample as its value there, so that
        q is every sample itself at its time. One sample: a constant on [t[0], t[0]].
        Built on first use.
        """
        if self._polynomial is None:
            self._polynomial = self._cubic_polynomial() if self.cubic is not None else self._spline()
        return self._polynomial

    def _cubic_polynomial(self) -> PiecewisePolynomial:
        """Return the cubic on [t[0], t[-1]] (its last piece, about the end, ends at t[-1])."""
        p = self.cubic.polynomial()
        t0, t1 = float(self.t[0]), float(self.t[-1])
        breaks, origins = p.breaks + t0, p.origins + t0
        breaks[-1] = origins[-1] = t1  # T + t0 rounded as the samples' end (≤ 10⁻⁹ T off)
        return PiecewisePolynomial(breaks, p.taylor, origins=origins)

    def _spline(self) -> PiecewisePolynomial:
        """Return the not-a-knot spline of the samples, exact at every sample (:attr:`polynomial`)."""
        if len(self) == 1:
            return PiecewisePolynomial(self.t[[0, 0]], self.q[None])
        from scipy.interpolate import CubicSpline

        p = PiecewisePolynomial.from_ppoly(CubicSpline(self.t, self.q, axis=0, bc_type="not-a-knot"))
        t1 = float(self.t[-1])
        end = np.stack([p(t1, nu) for nu in range(p.degree + 1)])
        end[0] = self.q[-1]
        middle = 0.5 * (float(self.t[-2]) + t1)
        return PiecewisePolynomial(
            np.r_[self.t[:-1], middle, t1],
            np.concatenate([p.taylor, end[:, None]], axis=1),
            origins=np.r_[self.t[:-1], t1],
        )

    def at(self, t):
        """Joint positions, velocities and accelerations at time(s) t.

        The values and derivatives of :attr:`polynomial`. An optimizer's trajectory
        (``cubic`` kept, :func:`planner.trajopt.min_jerk`) is evaluated exactly: its
        piecewise cubic, the same numbers as its own samples at any dt. A sampled one (a
        rollout, a retimed path, a loaded file without a cubic) is interpolated by the
        not-a-knot cubic spline of its samples q(t_k) (``scipy.interpolate.CubicSpline``,
        C²; a line through two samples, a parabola through three); q̇ and q̈ are that
        spline's derivatives, not the stored ``qd``, ``qdd`` (a controller's own
        differences), and q at a sample time is the sample itself. A trajectory of one
        sample is at rest there.

        Parameters
        ----------
        t : float or array (M,)
            Times [s] within [t[0], t[-1]] (finite; M ≤ ``MAX_SAMPLES``).

        Returns
        -------
        (q, qd, qdd)
            Each (n,) for a scalar t, else (M, n) [rad, rad/s, rad/s²].

        Raises
        ------
        InvalidInput
            t not a finite number or 1-D array, too long, or outside [t[0], t[-1]]
            (the range in the message).
        """
        scalar = np.ndim(t) == 0
        times = self._checked_times(t, scalar)
        q, qd, qdd = (self.polynomial(times, nu) for nu in range(3))
        return (q[0], qd[0], qdd[0]) if scalar else (q, qd, qdd)

    def _checked_times(self, t, scalar: bool) -> np.ndarray:
        t0, t1 = float(self.t[0]), float(self.t[-1])
        name = f"t [s] (within the trajectory's [{t0:.9g}, {t1:.9g}])"
        if scalar:
            return np.array([check_number(t, name, min=t0, max=t1)])
        times = as_matrix(t, (-1,), "t [s]", cap=MAX_SAMPLES)
        if times.size and (times.min() < t0 or times.max() > t1):
            bad = times[(times < t0) | (times > t1)][0]
            raise InvalidInput(f"{name}: got {bad:.9g}")
        return times

    def _gradient(self, y: np.ndarray) -> np.ndarray:
        if len(self.t) < 2:
            return np.zeros_like(y)
        return np.gradient(y, self.t, axis=0, edge_order=1)

    def _series(self, value, base: np.ndarray, name: str, shape) -> np.ndarray:
        """Return ``value`` checked (shape, finite, within ±MAX_DERIVATIVE).

        When None, the
        time derivative of ``base`` by central differences, bounded alike.
        """
        if value is not None:
            return as_matrix(value, shape, name, bound=MAX_DERIVATIVE)
        y = self._gradient(base)
        largest = float(np.max(np.abs(y)))
        if largest > MAX_DERIVATIVE:
            raise InvalidInput(
                f"{name} (the differences of the samples over t): expected entries within "
                f"±{MAX_DERIVATIVE:g}, got one of magnitude {largest:.3g}"
            )
        return y

    def __len__(self) -> int:
        """Return the number of samples N."""
        return len(self.t)

    def __repr__(self) -> str:
        """Show N, n and the duration [s]."""
        return f"Trajectory(N={len(self)}, n={self.n}, duration={self.duration:.3f} s)"

    @property
    def n(self) -> int:
        """Number of joints n."""
        return self.q.shape[1]

    @property
    def duration(self) -> float:
        """Duration t_{N−1} − t_0 [s]."""
        return float(self.t[-1] - self.t[0])

    # -- files ---------------------------------------------------------------------
    def save(self, path) -> None:
        """Write to ``.npz`` or ``.csv`` (by extension), atomically.

        Raises :class:`~planner.errors.InvalidInput` for a bad path (not a path, an
        unknown extension, a folder, a folder that cannot be made) or when the file
        system refuses the write (its reason and the path in the message); the target
        is then left as it was.
        """
        path = as_path(path, "path")
        ext = os.path.splitext(path)[1].lower()
        if ext not in (".npz", ".csv"):
            raise InvalidInput(f"unknown trajectory file type {ext!r}: use .npz or .csv")
        info = _info_json(self.info)
        try:
            if ext == ".npz":
                self._save_npz(path, info)
            else:
                self._save_csv(path, info)
        except OSError as exc:
            raise InvalidInput(f"cannot write the trajectory file {path}: {write_reason(exc, path)}") from exc

    def _save_npz(self, path: str, info: str) -> None:
        arrays = {"t": self.t, "q": self.q, "qd": self.qd, "qdd": self.qdd}
        if self.x is not None:
            arrays["x"] = self.x
        arrays.update({f"extra_{k}": v for k, v in self.extras.items()})
        if self.cubic is not None:
            arrays.update({f"cubic_{k}": v for k, v in _cubic_arrays(self.cubic).items()})
        if self.joint_names is not None:
            arrays["joint_names"] = np.array(self.joint_names, dtype=str)
        # The stop signals are held back while zipfile writes: one that lands in the close of
        # a member (its header) left the archive "writing" for good, so that np.savez's own
        # close raised ValueError in place of the KeyboardInterrupt, and the garbage
        # collector printed that ValueError again (a traceback on the terminal). Held, the
        # signal is delivered once the archive is complete; atomic_path then removes it.
        with atomic_path(path, suffix=".npz") as tmp, _signals_held():
            np.savez(tmp, info=np.array(info), **arrays)

    def _save_csv(self, path: str, info: str) -> None:
        names, columns = self._columns()
        header = "# info: " + info + "\n"
        if self.joint_names is not None:
            header += "# joints: " + json.dumps(list(self.joint_names)) + "\n"
        if self.cubic is not None:
            cubic = {k: v.tolist() for k, v in _cubic_arrays(self.cubic).items()}
            header += "# cubic: " + json.dumps(cubic) + "\n"
        header += ",".join(names)
        with atomic_path(path) as tmp:
            np.savetxt(tmp, np.column_stack(columns), delimiter=",", header=header, comments="", fmt="%.17g")

    def _columns(self):
        names, columns = ["t"], [self.t]
        for key in ("q", "qd", "qdd"):
            arr = getattr(self, key)
            names += [f"{key}{i}" for i in range(self.n)]
            columns += list(arr.T)
        if self.x is not None:
            names += ["x", "y", "z"]
            columns += list(self.x.T)
        for key, arr in self.extras.items():
            names += [f"{key}:{i}" for i in range(arr.shape[1])]
            columns += list(arr.T)
        return names, columns

    @classmethod
    def load(cls, path) -> Trajectory:
        """Read a trajectory written by :meth:`save`.

        Raises :class:`~planner.errors.InvalidInput` for a bad path, a missing, empty,
        truncated, oversized or foreign file (what was wrong and the path). An NPZ's
        arrays are checked from their headers (plain numbers, at most ``MAX_ELEMENTS``
        in all) before any is read.
        """
        path = as_path(path, "path")
        ext = os.path.splitext(path)[1].lower()
        if ext not in (".npz", ".csv"):
            raise InvalidInput(f"unknown trajectory file type {ext!r}: use .npz or .csv")
        if (why := file_problem(path, "trajectory")) is not None:
            raise InvalidInput(why)
        try:
            size = os.path.getsize(path)
            if size > MAX_FILE_BYTES:
                raise InvalidInput(f"larger than {MAX_FILE_BYTES} bytes")
            return cls._load_npz(path) if ext == ".npz" else cls._load_csv(path)
        except PlannerError as exc:
            raise InvalidInput(f"{path} is not a valid planner trajectory: {exc}") from None
        except _UNREADABLE as exc:
            why = " ".join(str(exc).split())[:200] or type(exc).__name__
            raise InvalidInput(f"{path} is not a planner trajectory ({ext[1:]}): {why}") from None

    @classmethod
    def _load_npz(cls, path: str) -> Trajectory:
        _check_zip_directory(path)
        with zipfile.ZipFile(path) as z:
            arrays = _read_npz(z)
        for key in ("t", "q", "qd", "qdd", "info"):
            if key not in arrays:
                raise InvalidInput(f"no array {key!r}")
        extras = {k[len("extra_") :]: v for k, v in arrays.items() if k.startswith("extra_")}
        cubic = {k[len("cubic_") :]: v for k, v in arrays.items() if k.startswith("cubic_")}
        info = arrays["info"]
        if info.dtype.kind != "U" or info.ndim != 0:
            raise InvalidInput(f"'info' must be a JSON text, got an array of {info.dtype} {info.shape}")
        names = arrays.get("joint_names")
        if names is not None and (names.dtype.kind != "U" or names.ndim != 1):
            raise InvalidInput(
                f"'joint_names' must be a list of texts, got an array of {names.dtype} {names.shape}"
            )
        return cls(
            arrays["t"],
            arrays["q"],
            qd=arrays["qd"],
            qdd=arrays["qdd"],
            x=arrays.get("x"),
            info=json.loads(str(info)),
            extras=extras,
            cubic=_cubic_from(cubic),
            joint_names=None if names is None else names.tolist(),
        )

    @classmethod
    def _load_csv(cls, path: str) -> Trajectory:
        with open(path, encoding="utf-8") as f:
            info_line, line = f.readline(), f.readline()
            cubic, names_json, skip = {}, None, 2
            if line.startswith("# joints: "):
                names_json, line, skip = json.loads(line[len("# joints: ") :]), f.readline(), skip + 1
            if line.startswith("# cubic: "):
                cubic, line, skip = json.loads(line[len("# cubic: ") :]), f.readline(), skip + 1
            names = line.strip().split(",")
        if not info_line.startswith("# info: "):
            raise InvalidInput(f"{path} is not a planner trajectory CSV (no '# info:' line)")
        info = json.loads(info_line[len("# info: ") :])
        if not isinstance(cubic, dict):
            raise InvalidInput("the '# cubic:' line must hold a JSON object")
        if len(set(names)) != len(names) or "t" not in names:
            raise InvalidInput("the header must name distinct columns, starting with 't'")
        with warnings.catch_warnings():  # "input contained no data": refused below
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(path, delimiter=",", skiprows=skip, ndmin=2, encoding="utf-8")
        if data.shape[1] != len(names):
            raise InvalidInput(f"{data.shape[1]} columns of numbers for {len(names)} names in the header")
        col = {name: data[:, i] for i, name in enumerate(names)}
        n = sum(1 for name in names if name.startswith("q") and name[1:].isdigit())
        stack = lambda key: np.column_stack([col[f"{key}{i}"] for i in range(n)])  # noqa: E731
        x = np.column_stack([col["x"], col["y"], col["z"]]) if "x" in col else None
        extras: dict = {}
        for name in names:
            if ":" in name:
                extras.setdefault(name.split(":")[0], []).append(col[name])
        extras = {k: np.column_stack(v) for k, v in extras.items()}
        return cls(
            col["t"],
            stack("q"),
            qd=stack("qd"),
            qdd=stack("qdd"),
            x=x,
            info=info,
            extras=extras,
            cubic=_cubic_from(cubic),
            joint_names=names_json,
        )


MAX_FILE_BYTES = 500_000_000  # a trajectory file: MAX_SAMPLES samples of a few dozen columns
#: What reading a damaged file raises, besides the toolkit's own checks: zipfile's
#: NotImplementedError (an unknown compression method, zip version or flag) and
#: RuntimeError (an encrypted member), the decompressors' errors (zlib, bz2 as OSError,
#: lzma), struct.error (a cut header) and the parsers' (NumPy, JSON, CSV: ValueError ...).
_UNREADABLE: tuple[type[BaseException], ...] = (
    OSError,
    ValueError,
    KeyError,
    EOFError,
    TypeError,
    IndexError,
    OverflowError,
    RuntimeError,
    NotImplementedError,
    struct.error,
    zlib.error,
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
)
try:
    import lzma

    _UNREADABLE += (lzma.LZMAError,)
except ImportError:  # a Python built without lzma: zipfile cannot open such members either
    pass
MAX_NPZ_ARRAYS = 1_000  # arrays of one NPZ trajectory file (t, q, qd, qdd, x, info and extras)
MAX_NPZ_BYTES = 8 * MAX_ELEMENTS  # bytes of all its arrays together, from their headers
_EOCD = b"PK\x05\x06"  # the end-of-central-directory record of a zip file (22 bytes + comment)


def _check_zip_directory(path: str) -> None:
    """Refuse (InvalidInput) a zip file whose end record announces too large a directory.

    More than
    MAX_NPZ_ARRAYS entries or a central directory over 1 MB, before ``zipfile`` reads
    the directory into memory (millions of entries fit in a file of MAX_FILE_BYTES).
    """
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - 22 - 65535))
        tail = f.read()
    at = tail.rfind(_EOCD)
    if at < 0 or len(tail) - at < 22:
        raise InvalidInput("not a zip file (no end-of-central-directory record)")
    entries = int.from_bytes(tail[at + 10 : at + 12], "little")
    directory = int.from_bytes(tail[at + 12 : at + 16], "little")
    if entries > MAX_NPZ_ARRAYS or directory > 2**20:
        raise InvalidInput(
            f"a zip directory of {entries} entries in {directory} bytes, more than the "
            f"{MAX_NPZ_ARRAYS} arrays of a trajectory"
        )


def _npy_header(f) -> tuple[tuple[int, ...], np.dtype]:
    """(shape, dtype) of the ``.npy`` stream ``f`` from its header (format 1.0 or 2.0)."""
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
    else:
        raise InvalidInput(f"unsupported .npy format version {version}")
    return shape, dtype


def _read_npz(z: zipfile.ZipFile) -> dict[str, np.ndarray]:
    """Read the arrays of an NPZ archive {name without .npy: array}.

    Every member's header is
    read first and the archive refused (InvalidInput) when a member is not a ``.npy``
    array, holds Python objects, or the arrays claim more than MAX_NPZ_BYTES together;
    only then the arrays are read (``allow_pickle=False``).
    """
    members = z.namelist()
    if len(members) > MAX_NPZ_ARRAYS:
        raise InvalidInput(f"{len(members)} arrays, more than the {MAX_NPZ_ARRAYS} of a trajectory")
    total = 0
    for member in members:
        if not member.endswith(".npy"):
            raise InvalidInput(f"member {member[:60]!r} is not a .npy array")
        with z.open(member) as f:
            shape, dtype = _npy_header(f)
        if dtype.hasobject:
            raise InvalidInput(f"array {member[:-4]!r} holds Python objects (pickles are not read)")
        total += math.prod(shape) * dtype.itemsize
        if total > MAX_NPZ_BYTES:
            raise InvalidInput(f"its arrays claim more than {MAX_NPZ_BYTES} bytes (array {member[:-4]!r})")
    arrays = {}
    for member in members:
        with z.open(member) as f:
            arrays[member[:-4]] = np.lib.format.read_array(f, allow_pickle=False)
    return arrays


_CUBIC_KEYS = ("q", "qd", "qdd", "jerk", "duration")


def _cubic_arrays(cubic) -> dict[str, np.ndarray]:
    """Return the saved form of a piecewise cubic.

    Knot states q, qd, qdd (K, n), jerks (K − 1, n),
    duration (a 0-d array) [SI units].
    """
    return {k: np.asarray(getattr(cubic, k), dtype=float) for k in _CUBIC_KEYS}


def _cubic_from(arrays: dict) -> KnotStates | None:
    """Return the KnotStates of saved cubic arrays (None when there are none).

    Checked as
    Trajectory checks a given cubic; InvalidInput for a partial or malformed set.
    """
    if not arrays:
        return None
    if set(arrays) != set(_CUBIC_KEYS):
        raise InvalidInput(f"the cubic must have the arrays {list(_CUBIC_KEYS)}, got {sorted(arrays)}")
    duration = as_matrix(arrays["duration"], (), "cubic duration")
    parts = {k: as_matrix(arrays[k], (-1, -1), f"cubic {k}", bound=MAX_DERIVATIVE) for k in _CUBIC_KEYS[:4]}
    return KnotStates(**parts, duration=float(duration))


def _as_joint_names(names, n: int) -> tuple[str, ...]:
    """Return ``names`` as a tuple of n distinct labels, else InvalidInput."""
    if isinstance(names, str) or not isinstance(names, (list, tuple)):
        raise InvalidInput(f"joint_names: expected a list of {n} names, got a {type(names).__name__}")
    if len(names) != n:
        raise InvalidInput(f"joint_names: expected {n} names (the columns of q), got {len(names)}")
    out = tuple(as_label(name, f"joint_names[{i}]") for i, name in enumerate(names))
    if len(set(out)) != n:
        raise InvalidInput(f"joint_names: expected distinct names, got {list(out)}")
    return out


def _cubic_states(q, qd, qdd, jerk, T: float, t: np.ndarray):
    """Return q, q̇, q̈ (M, n) at times t (M,) [s] of the C² cubic of knot states (K, n), jerk (K − 1, n).

    The cubic of :meth:`planner.polynomial.PiecewisePolynomial.from_knot_states` (K uniform
    knots t_k = k T / (K − 1); on interval k, q_k + q̇_k τ + q̈_k τ²/2 + u_k τ³/6 with
    τ = t − t_k, the last interval about the end knot, τ ≤ 0), t clipped to [0, T], at
    the later interval on a knot: :meth:`~planner.polynomial.KnotStates.sample`'s values,
    without building the polynomial (its checks repeat those made on the knot states).
    """
    K = q.shape[0]
    knots = np.linspace(0.0, T, K)
    t = np.clip(t, 0.0, T)
    k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, K - 2)
    o = np.where(k < K - 2, k, K - 1)  # the knot each interval is expanded about
    tau = np.repeat(t - knots[o], q.shape[1]).reshape(len(t), -1)  # (M, n): a (M, 1) broadcast is slower
    u, a, v = np.take(jerk, k, axis=0), np.take(qdd, o, axis=0), np.take(qd, o, axis=0)
    w = tau * u
    acceleration = w + a
    velocity = w / 2.0
    velocity += a
    velocity *= tau
    velocity += v
    w /= 6.0  # then w = q_o + τ (q̇_o + τ (q̈_o / 2 + τ u / 6)), in place
    w += a / 2.0
    w *= tau
    w += v
    w *= tau
    w += np.take(q, o, axis=0)
    return w, velocity, acceleration


def _as_info(info) -> dict:
    """Return ``info`` as its JSON round trip, a dict of JSON data (``None``: empty).

    Else InvalidInput.
    """
    if info is None:
        return {}
    if not isinstance(info, dict):
        raise InvalidInput(f"info must be a dict, got {type(info).__name__}")
    try:
        return json.loads(_info_json(info))
    except RecursionError:
        raise InvalidInput("info must be JSON data: it is nested too deeply") from None


def _json_default(value):
    """NumPy scalars and arrays as their Python values (for ``json.dumps``)."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"a {type(value).__name__} is not JSON data")


def _info_json(info: dict) -> str:
    """``info`` as JSON text, else InvalidInput (str keys, numbers, strings, lists, dicts)."""
    try:
        return json.dumps(info, default=_json_default)
    except (TypeError, ValueError, RecursionError) as exc:
        raise InvalidInput(f"info must be JSON data (str keys, numbers, strings, lists): {exc}") from None


def _as_extras(extras, N: int) -> dict:
    """Return the per-sample series {name: (N, k)}, checked.

    Names are plain identifiers (they become column
    names and NPZ keys).
    """
    if extras is None:
        return {}
    if not isinstance(extras, dict):
        raise InvalidInput(f"extras must be a dict of name → (N, k) arrays, got {type(extras).__name__}")
    out = {}
    for k, v in extras.items():
        as_name(k, "extras name")
        if isinstance(v, np.ndarray) and v.ndim > 2 and v.shape[0] == N:
            v = v.reshape(N, -1)
        out[k] = as_matrix(v, (N, -1), k) if np.ndim(v) == 2 else as_matrix(v, (N,), k)[:, None]
    return out
