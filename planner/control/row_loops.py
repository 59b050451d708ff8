"""The per-step loops of the collision rows: compiled (``damper_kernel.c``) or in NumPy.

Each step of a rollout with collision rows runs, over a few hundred proxy pairs (and the scan
over all of them), the loops of :class:`~planner.control.damper.Damper`, whose docstrings give
the mathematics:

* :meth:`RowLoops.scan` — the travel bounds D of a step Δθ, the accumulated bounds
  acc + D, and the proxy pairs whose bound may reach d_i (the step's candidates);
* :meth:`RowLoops.segment` — each candidate's bound over the straight segment, and the least;
* :meth:`RowLoops.commit` — the step taken: the candidates' new thresholds, acc ← acc + D;
* :meth:`RowLoops.rows` — the damper rows of the pairs evaluated at θ_t.

The same kernel scales the QP's rows and checks its answer (:mod:`planner.control.qp_rows`).

The compiled kernel computes the same values with the same operations in the same order
(the sums of the rows' products with θ̇ and with the box aside: there NumPy's matrix products
may round differently); without a C compiler (or with ``PLANNER_COMPILE=0``) the NumPy code
here runs instead. The buffers are allocated once per rollout and their addresses passed to
the kernel; the methods take arrays already checked by their callers (float64, contiguous,
the right sizes).
"""

from __future__ import annotations

import ctypes
import math
import os

import numpy as np

from planner._native import compile_enabled, load_library

__all__ = ["RowLoops", "Addresses", "library", "address"]

SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "damper_kernel.c")
_FLAGS = "-O2 -fno-math-errno -fPIC -shared"
_LIBRARY: list = []  # [] before the first attempt, then [CDLL or None]
_min = np.minimum.reduce  # without ndarray's Python wrappers (hot loop)
_NEAR = np.dtype([("d", np.float64), ("i", np.int32), ("pad", np.int32)])  # the kernel's Near


def library():
    """Return the loaded kernel (argument types set), or None (no compiler, PLANNER_COMPILE=0)."""
    if not _LIBRARY:
        what = "the collision rows of MultiReferential"
        lib = load_library(SOURCE, "damper_kernel", flags=_FLAGS, what=what)
        if lib is not None:
            ptr, i32 = ctypes.c_void_p, ctypes.c_int
            lib.dk_mindue.argtypes = [i32, i32, ptr, ptr, i32, ptr]
            lib.dk_mindue.restype = None
            lib.dk_set_current.argtypes = [ptr, i32, ptr, ptr, ptr]
            lib.dk_set_current.restype = None
            lib.dk_scan_loops.argtypes = [ptr]
            lib.dk_scan_loops.restype = i32
            lib.dk_segment_loops.argtypes = [ptr, ptr, ptr]
            lib.dk_segment_loops.restype = i32
            lib.dk_commit_loops.argtypes = [ptr, ptr, ptr]
            lib.dk_commit_loops.restype = None
            lib.dk_rows_loops.argtypes = [ptr, ptr, ptr]
            lib.dk_rows_loops.restype = i32
            lib.dk_qp_unit.argtypes = [ptr, i32, ptr, ptr]
            lib.dk_qp_unit.restype = i32
            lib.dk_qp_check.argtypes = [ptr, i32, ptr, ptr]
            lib.dk_qp_check.restype = i32
        _LIBRARY.append(lib)
    return _LIBRARY[0] if compile_enabled() else None


_from_buffer, _addressof = ctypes.c_char.from_buffer, ctypes.addressof


def address(a: np.ndarray) -> int:
    """Return the address of a contiguous array's data, for the kernel (faster than ``a.ctypes.data``)."""
    try:
        return _addressof(_from_buffer(a))  # type: ignore[arg-type]  # an ndarray exports a buffer
    except (TypeError, ValueError, BufferError):  # read-only or empty
        return a.ctypes.data


class _Groups(ctypes.Structure):
    """The C ``Groups`` of damper_kernel.c (field for field): the proxy pairs grouped by key."""

    _names = ("start", "order", "pos", "dueg", "mindue", "bits", "dirty", "keys")
    _fields_ = [(name, ctypes.c_void_p) for name in _names]


def _loops_fields() -> list:
    """Return the fields of the C ``Loops``, in order."""
    i, d, p = ctypes.c_int, ctypes.c_double, ctypes.c_void_p
    pointers = ["R", "key", "exact_of", "acc", "acc1", "D", "q1", "due", "cand", "spare", "a1", "U", "seg"]
    pointers += ["A", "b", "pick", "near", "out", "theta", "step", "velocity", "g"]
    return (
        [(name, i) for name in ("S", "n", "P", "SN", "per_pair")]
        + [(name, d) for name in ("d_i", "d_s", "inv_span", "gain", "keep", "margin")]
        + [(name, p) for name in pointers]
        + [("count", i), ("m_cur", i), ("cur_idx", p), ("cur_d", p), ("cur_JT", p)]
    )


class _Loops(ctypes.Structure):
    """The C ``Loops`` of damper_kernel.c (field for field): one rollout's constants and buffers."""

    _fields_ = _loops_fields()


class Addresses:
    """The data addresses of the arrays passed in numbered slots, taken once per array object.

    A rollout passes its own buffers, the same arrays at every step: their address is taken at
    the first call and remembered while the same object comes back in that slot (it is kept
    referenced, so its data cannot be freed or moved meanwhile); another array is looked up.
    """

    __slots__ = ("_arrays", "_addresses")

    def __init__(self, slots: int):
        self._arrays: list = [None] * slots
        self._addresses = [0] * slots

    def __call__(self, slot: int, a: np.ndarray) -> int:
        """Return the address of ``a`` (contiguous) passed in this slot."""
        if a is self._arrays[slot]:
            return self._addresses[slot]
        self._arrays[slot], self._addresses[slot] = a, address(a)
        return self._addresses[slot]


class RowLoops:
    """The loops of one rollout's :class:`~planner.control.damper.Damper`, with their buffers.

    Parameters
    ----------
    R : ndarray (S, n)
        The spheres' weights [m/rad] (:func:`~planner.control.damper.sphere_weights`).
    key : ndarray (P,) int
        Each proxy pair's index into the flat D (:func:`~planner.control.damper.pair_keys`).
    exact_of : ndarray (P,) int
        Each proxy pair's exact pair (non-decreasing: a pair's proxy pairs are consecutive).
    acc, due : ndarray (S·(n + 1),), (P,)
        The damper's accumulated bounds and the pairs' thresholds, updated in place.
    lib : ctypes.CDLL or None
        The compiled kernel (:func:`library`), or None for the NumPy loops.
    rule : tuple
        The rows' constants (d_i, d_s [m], 1/(d_i − d_s) [1/m], λdt · ξ dt [m], 1 − λdt, rows
        per exact pair) of :meth:`~planner.control.damper.Damper.rows`.

    Attributes
    ----------
    count : int
        Candidates of the last :meth:`scan`: ``cand[:count]``, ``a1``, ``U``, ``seg``.
    current, current_d, current_J : ndarray
        The pairs evaluated at θ_t (int32 (m,)), their distances (m,) and Jacobians (m, n).
    """

    def __init__(self, R, key, exact_of, acc, due, lib, *, rule, margin):
        self.lib = lib
        self.S, self.n = R.shape
        self.rule, self.margin = rule, margin
        self.R = np.ascontiguousarray(R, dtype=float)
        self.key = np.ascontiguousarray(key, dtype=np.int32)
        self.exact_of = np.ascontiguousarray(exact_of, dtype=np.int32)
        self.acc, self.due = acc, due
        P, SN = self.key.size, acc.size
        self.acc1, self.D = np.zeros(SN), np.zeros(SN)
        self.q1 = np.zeros(self.n)
        self.cand, self.spare = np.zeros(P, dtype=np.int32), np.zeros(P, dtype=np.int32)
        self.a1, self.U, self.seg = np.zeros(P), np.zeros(P), np.zeros(P)
        self.A, self.b, self.pick = np.zeros((P, self.n)), np.zeros(P), np.zeros(P, dtype=np.int32)
        self.near = np.zeros(P, dtype=_NEAR)
        self.vec = np.zeros((3, self.n))  # θ, Δθ, θ̇ copied for the kernel
        self.out = np.zeros(2)  # the least bound and the least d¹ of the last segment
        self.pinned = Addresses(2)  # lb, ub: the projection's buffers
        self.count = 0
        self.current, self.current_d, self.current_J = self.cand[:0], np.zeros(0), np.zeros((0, self.n))
        if lib is not None:
            self._groups(SN)
            d_i, d_s, inv_span, gain, keep, per_pair = rule
            ctx = _Loops(self.S, self.n, P, SN, per_pair, d_i, d_s, inv_span, gain, keep, margin)
            buffers = ("R", "key", "exact_of", "acc", "acc1", "D", "q1", "due", "cand", "spare", "a1", "U")
            for name in (*buffers, "seg", "A", "b", "pick", "near", "out"):
                setattr(ctx, name, address(getattr(self, name)))
            ctx.theta, ctx.step, ctx.velocity = (address(row) for row in self.vec)
            ctx.g = self._group
            self.ctx, self._ctx = ctx, ctypes.addressof(ctx)

    def _groups(self, SN: int) -> None:
        """Group the pairs by key for the kernel (its scan skips the keys none of whose pairs is due)."""
        order = np.argsort(self.key, kind="stable")
        start = np.searchsorted(self.key[order], np.arange(SN + 1))
        pos = np.empty(order.size, dtype=np.int32)
        pos[order] = np.arange(order.size)
        self.group_arrays = (
            start.astype(np.int32),
            order.astype(np.int32),
            pos,
            np.zeros(order.size),  # the thresholds in group order
            np.full(SN, np.inf),  # mindue
            np.zeros((self.key.size + 63) // 64, dtype=np.uint64),  # flags
            np.zeros(SN, dtype=np.uint8),  # dirty
            np.zeros(SN, dtype=np.int32),  # keys
        )
        self.group = _Groups(*(address(a) for a in self.group_arrays))
        self._group = ctypes.addressof(self.group)
        self.refresh()

    def refresh(self) -> None:
        """Recompute the groups' least thresholds after ``due`` was written outside the kernel."""
        if self.lib is not None:
            self.lib.dk_mindue(self.acc.size, self.due.size, address(self.due), self._group, 0, None)

    def set_current(self, idx: np.ndarray, d: np.ndarray, J: np.ndarray) -> None:
        """Make the pairs ``idx`` (int32 (m,)), evaluated at θ_t (d (m,), J (m, n)), the current set."""
        J = np.asfortranarray(J)  # the kernel's layout (a copy only for another one)
        self.current, self.current_d, self.current_J = idx, d, J  # referenced while the kernel reads them
        if self.lib is not None:
            m = d.size
            addresses = (address(idx), address(d), address(J.T)) if m else (0, 0, 0)  # J.T: C-contiguous
            self.lib.dk_set_current(self._ctx, m, *addresses)

    # -- the step's proof ----------------------------------------------------------------------
    def scan(self, theta: np.ndarray, step: np.ndarray) -> int:
        """D of Δθ = ``step``, acc + D, q1 = θ + Δθ; the candidates (first :attr:`count` of cand).

        Returns the count; ``cand``, ``a1`` (their accumulated bounds after the step) and ``U``
        (their displacement bounds over it) hold them.
        """
        if self.lib is None:
            D = self.D.reshape(self.S, self.n + 1)
            D[:, -1] = 0.0
            np.cumsum((self.R * np.abs(step))[:, ::-1], axis=1, out=D[:, -2::-1])
            np.add(self.acc, self.D, out=self.acc1)
            np.add(theta, step, out=self.q1)
            a = self.acc1[self.key]
            cand = np.flatnonzero(a >= self.due)
            m = cand.size
            self.cand[:m], self.a1[:m], self.U[:m] = cand, a[cand], self.D[self.key[cand]]
        else:
            self.vec[0], self.vec[1] = theta, step
            m = self.lib.dk_scan_loops(self._ctx)
        self.count = m
        return m

    def segment(self, d1: np.ndarray, J1: np.ndarray) -> tuple[float, float, bool]:
        """Bound each candidate over the segment (into ``seg``; d1, J1 its distances and Jacobians after it).

        Returns (the least bound, the least d1, taken): when the least bound is above the
        margin the step is proven on the proxy alone and taken at once (:meth:`commit`).
        """
        m, d_i = self.count, self.rule[0]
        if self.lib is None:
            lo = self.due[self.cand[:m]] + d_i  # the bound at θ_t: due + d_i − (a1 − U)
            U = self.U[:m]
            lo += U
            lo -= self.a1[:m]
            seg = np.maximum(0.5 * (lo + d1 - U), np.maximum(lo, d1) - U)
            self.seg[:m] = seg
            least, nearest = (float(_min(seg)), float(_min(d1))) if m else (math.inf, math.inf)
            taken = least > self.margin
            if taken:
                self._thresholds(d1)
                self.set_current(self.cand[:m].copy(), d1, J1)
            return least, nearest, taken
        J1 = np.asfortranarray(J1)
        d_at, J_at = (address(d1), address(J1.T)) if m else (0, 0)  # J1.T: the same data, C-contiguous
        taken = bool(self.lib.dk_segment_loops(self._ctx, d_at, J_at))
        if taken:
            self._taken(d1, J1)
        out = self.out
        return float(out[0]), float(out[1]), taken

    def commit(self, d1: np.ndarray, J1: np.ndarray) -> None:
        """Take the scanned step: due = a1 + d1 − d_i (d1: the candidates' distances after it), acc ← acc + D.

        The candidates, their d1 and J1 (m, n) become the current set.
        """
        m = self.count
        if self.lib is None:
            self._thresholds(d1)
            self.set_current(self.cand[:m].copy(), d1, J1)
            return
        J1 = np.asfortranarray(J1)
        d_at, J_at = (address(d1), address(J1.T)) if m else (0, 0)
        self.lib.dk_commit_loops(self._ctx, d_at, J_at)
        self._taken(d1, J1)

    def _thresholds(self, d1: np.ndarray) -> None:
        """Commit in NumPy: due of the candidates = a1 + d1 − d_i, acc ← acc + D."""
        m = self.count
        due = self.a1[:m] + d1
        due -= self.rule[0]
        self.due[self.cand[:m]] = due
        self.acc[:] = self.acc1

    def _taken(self, d1: np.ndarray, J1: np.ndarray) -> None:
        """Mirror the kernel's commit: the candidates' buffer becomes the current set's (swapped)."""
        self.cand, self.spare = self.spare, self.cand
        self.current, self.current_d, self.current_J = self.spare[: self.count], d1, J1

    # -- the rows ------------------------------------------------------------------------------
    def rows(self, velocity: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (A (R, n), b (R,)): the damper rows of the current set (θ̇ = ``velocity``, box lb, ub).

        As :meth:`~planner.control.damper.Damper.rows` documents. The arrays are views of buffers
        that the next call overwrites.
        """
        m = self.current_d.size
        if self.lib is None or m == 0:
            exact = self.exact_of[self.current]
            return _rows(exact, self.current_d, self.current_J, velocity, lb, ub, *self.rule)
        self.vec[2] = velocity
        rows = self.lib.dk_rows_loops(self._ctx, self.pinned(0, lb), self.pinned(1, ub))
        return self.A[:rows], self.b[:rows]


def _rows(exact, d, J, velocity, lb, ub, d_i, d_s, inv_span, gain, keep, per_pair):
    """:meth:`RowLoops.rows` in NumPy (``exact`` (m,) the pairs' exact pairs)."""
    near = np.flatnonzero(d < d_i)
    A = J[near]
    # b = (1 − λdt) J θ̇_t + λdt · v*(d) dt, capped at 0; v*(d)/ξ = −u/(1 − u|u|³)
    u = d[near]
    u -= d_s
    u *= inv_span
    b = u * u
    b *= b
    np.copysign(b, u, out=b)
    b -= 1.0
    np.divide(u, b, out=b)
    b *= gain
    if keep:
        b += keep * (A @ velocity)
    np.minimum(b, 0.0, out=b)
    # min over the box of J_p Δθ = J_p c − |J_p| r, c and r the box's centre and half-widths
    floor = A @ (0.5 * (lb + ub))
    floor -= np.abs(A) @ (0.5 * (ub - lb))
    live = np.flatnonzero(b > floor)
    near, A, b = near[live], A[live], b[live]
    if near.size > per_pair:
        e = exact[near]
        if np.bincount(e).max() > per_pair:  # keep the nearest of each exact pair, in order
            order = np.lexsort((d[near], e))
            e = e[order]
            new = np.empty(e.size, dtype=bool)
            new[0], new[1:] = True, e[1:] != e[:-1]
            starts = np.flatnonzero(new)
            rank = np.arange(e.size) - starts[np.cumsum(new) - 1]
            kept = np.sort(order[rank < per_pair])
            A, b = A[kept], b[kept]
    return A, b
