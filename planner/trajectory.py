"""Sampled joint trajectories with hand positions, saved to and loaded from CSV or NPZ."""

from __future__ import annotations

import json
import os

import numpy as np

from planner._atomic import atomic_path
from planner._checks import as_matrix
from planner.errors import InvalidInput

__all__ = ["Trajectory"]


class Trajectory:
    """A trajectory sampled at times ``t``.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times [s], increasing.
    q, qd, qdd : ndarray (N, n)
        Joint positions [rad], velocities [rad/s], accelerations [rad/s²]. When not given,
        ``qd`` and ``qdd`` are central differences of ``q`` (``numpy.gradient``).
    x : ndarray (N, 3)
        Hand positions [m]: given, or the FK of ``q`` when ``arm`` is given.
    info : dict
        JSON-serializable record of how it was made (controller, solver status, ...).
    extras : dict of str → ndarray (N, k)
        Further per-sample series, e.g. the JLA weight ratios of eq. 12.
    """

    def __init__(self, t, q, *, qd=None, qdd=None, x=None, arm=None, info=None, extras=None):
        self.t = as_matrix(t, (-1,), "t")
        N = self.t.shape[0]
        if N < 1:
            raise InvalidInput("a trajectory needs at least one sample")
        if N > 1 and not np.all(np.diff(self.t) > 0):
            raise InvalidInput("t must be strictly increasing")
        self.q = as_matrix(q, (N, -1), "q")
        n = self.q.shape[1]
        self.qd = self._series(qd, lambda: self._gradient(self.q), (N, n), "qd")
        self.qdd = self._series(qdd, lambda: self._gradient(self.qd), (N, n), "qdd")
        if x is None and arm is not None:
            x = arm.fk_batch(self.q)[:, :3, 3]
        self.x = None if x is None else as_matrix(x, (N, 3), "x")
        self.info = dict(info or {})
        self.extras = {
            k: as_matrix(np.asarray(v).reshape(N, -1), (N, -1), k) for k, v in (extras or {}).items()
        }

    def _gradient(self, y: np.ndarray) -> np.ndarray:
        if len(self.t) < 2:
            return np.zeros_like(y)
        return np.gradient(y, self.t, axis=0, edge_order=1)

    @staticmethod
    def _series(value, default, shape, name):
        return default() if value is None else as_matrix(value, shape, name)

    def __len__(self) -> int:
        return len(self.t)

    def __repr__(self) -> str:
        return f"Trajectory(N={len(self)}, n={self.n}, duration={self.duration:.3f} s)"

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    # -- files ---------------------------------------------------------------------
    def save(self, path) -> None:
        """Write to ``.npz`` or ``.csv`` (by extension), atomically."""
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        if ext == ".npz":
            arrays = {"t": self.t, "q": self.q, "qd": self.qd, "qdd": self.qdd}
            if self.x is not None:
                arrays["x"] = self.x
            arrays.update({f"extra_{k}": v for k, v in self.extras.items()})
            with atomic_path(path, suffix=".npz") as tmp:
                np.savez(tmp, info=np.array(json.dumps(self.info)), **arrays)
        elif ext == ".csv":
            names, columns = self._columns()
            header = "# info: " + json.dumps(self.info) + "\n" + ",".join(names)
            with atomic_path(path) as tmp:
                np.savetxt(
                    tmp, np.column_stack(columns), delimiter=",", header=header, comments="", fmt="%.17g"
                )
        else:
            raise InvalidInput(f"unknown trajectory file type {ext!r}: use .npz or .csv")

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
        """Read a trajectory written by :meth:`save`."""
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        if not os.path.isfile(path):
            raise InvalidInput(f"trajectory file not found: {path}")
        if ext == ".npz":
            with np.load(path, allow_pickle=False) as z:
                extras = {k[len("extra_") :]: z[k] for k in z.files if k.startswith("extra_")}
                x = z["x"] if "x" in z.files else None
                return cls(
                    z["t"],
                    z["q"],
                    qd=z["qd"],
                    qdd=z["qdd"],
                    x=x,
                    info=json.loads(str(z["info"])),
                    extras=extras,
                )
        if ext == ".csv":
            with open(path) as f:
                info_line, names = f.readline(), f.readline().strip().split(",")
            if not info_line.startswith("# info: "):
                raise InvalidInput(f"{path} is not a planner trajectory CSV (no '# info:' line)")
            data = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
            col = {name: data[:, i] for i, name in enumerate(names)}
            n = sum(1 for name in names if name.startswith("q") and name[1:].isdigit())
            stack = lambda key: np.column_stack([col[f"{key}{i}"] for i in range(n)])  # noqa: E731
            x = np.column_stack([col["x"], col["y"], col["z"]]) if "x" in col else None
            extras: dict = {}
            for name in names:
                if ":" in name:
                    extras.setdefault(name.split(":")[0], []).append(col[name])
            extras = {k: np.column_stack(v) for k, v in extras.items()}
            info = json.loads(info_line[len("# info: ") :])
            return cls(col["t"], stack("q"), qd=stack("qd"), qdd=stack("qdd"), x=x, info=info, extras=extras)
        raise InvalidInput(f"unknown trajectory file type {ext!r}: use .npz or .csv")
