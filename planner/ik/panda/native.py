"""The q7 search of :class:`planner.ik.panda.PandaIK` compiled to C (``q7_search.c``).

The closed form at fixed q7 and its margin (:mod:`.closed_form`, :func:`.intervals.margin`),
the scan of q7 with its refined interval ends (:func:`.intervals.scan`), the nearest
solution (``PandaIK._nearest``) and the answer check by forward kinematics (the product of
the arm's joint placements) are the same algorithm in C, loaded by
:func:`planner._native.load_library` (the library built with the package, else compiled
into the cache) and called through ctypes. Without it (no compiler, ``PLANNER_COMPILE=0``)
:func:`search_for` returns None and PandaIK runs the NumPy implementation, which computes
the same intervals and solutions (the tests hold the two together).

These steps differ in how, not in what they find: the C refines an interval end by
Illinois regula falsi (the reference bisects; both stop on a bracket below 1e-13 rad around
the same change of sign), runs Brent's method for the hidden-window and nearest searches
(the reference takes golden sections), stopping a hidden-window search at the first point
of the other feasibility (to 1e-13 rad) or where M_b, at 8 times its steeper grid slope (a
cell's search: twice its joints' fastest chord rate), cannot reach 0 over the bracket left.
For ``nearest`` the C also prunes: with the smallest D of a feasible
point so far as an upper bound of the answer's, a cell of a branch whose lower bound of D
exceeds it is not subdivided, searched for hidden windows, nor has its interval ends
refined, nor a nearest search over it run, and the grid is evaluated every other point
first, a left-out point only where some branch's cell is not pruned; of the candidates it
keeps the eight nearest, the first that passes the answer check wins. The cell's lower bound
takes q7 exact, and, where the branch is computed at both ends, each joint within 0.05 rad
plus the cell's bend of its chord (the smoothness the scan itself assumes), a wrapped joint's
values taken round its turn: a chord within that pad of the wrap point may cross it, and the
values beyond count 2π away (a joint's path from 3.3847 over the wrap to −2.8849 and back
once hid a nearer interval behind a bound of 22 against a true 4.8). A nearest search's
bound is the least of its bracket's cells' (the q7 term alone in a cell with an uncomputed
end), never a guess from the grid's D.
"""

from __future__ import annotations

import ctypes
import math
import os

import numpy as np

from planner._native import compile_enabled, load_library
from planner.ik.panda import closed_form as cf
from planner.ik.panda import correction
from planner.ik.panda import intervals as ivl
from planner.ik.panda.structure import PandaParams

__all__ = ["CompiledSearch", "search_for", "library"]

_SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "q7_search.c")
_FLAGS = "-O2 -fno-math-errno -fPIC -shared"
_LIBRARY: list = []  # [] before the first attempt, then [CDLL or None]
_IV_CAP = 32  # intervals per branch in the first scan call (retried larger when needed)
_XTOL = 1e-10  # rad: the q7 tolerance of the compiled 1-D minimizations (Brent's method)


def library():
    """Return the loaded library (argument types set), or None."""
    if not _LIBRARY:
        lib = load_library(_SOURCE, "q7_search", flags=_FLAGS, what="the q7 search of PandaIK")
        if lib is not None:
            ptr, i32, dbl = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
            lib.panda_eval.argtypes = [ptr, ptr, ptr, i32, ptr, i32, ptr, ptr]
            lib.panda_eval.restype = None
            lib.panda_scan.argtypes = [ptr, ptr, dbl, dbl, i32, dbl, i32, ptr, ptr]
            lib.panda_scan.restype = i32
            lib.panda_nearest.argtypes = [ptr, ptr, ptr, ptr, i32, dbl, dbl, i32, dbl, dbl, ptr, ptr]
            lib.panda_nearest.restype = i32
            lib.panda_solve.argtypes = [ptr, ptr, dbl, dbl, ptr]
            lib.panda_solve.restype = i32
            lib.panda_solve_batch.argtypes = [ptr, i32, ptr, ptr, ptr, ptr]
            lib.panda_solve_batch.restype = None
            lib.panda_fk.argtypes = [ptr, i32, ptr, ptr]
            lib.panda_fk.restype = None
            lib.panda_verify.argtypes = [ptr, i32, i32, ptr, ptr, ptr]
            lib.panda_verify.restype = None
            lib.panda_atan2.argtypes = [i32, ptr, ptr, ptr]
            lib.panda_atan2.restype = None
            lib.panda_prm_size.argtypes = []
            lib.panda_prm_size.restype = i32
            lib.panda_evaluations.argtypes = []
            lib.panda_evaluations.restype = ctypes.c_long
        _LIBRARY.append(lib)
    return _LIBRARY[0]


def _rows34(M) -> list:
    return list(np.asarray(M, dtype=float)[:3, :4].ravel())


def parameters(p: PandaParams, arm, tol: tuple[float, float, float]) -> np.ndarray:
    """Return the C parameter block (layout PRM_* of ``q7_search.c``).

    It holds the lengths, K, R4, φ4, the limits, tolerances and search constants, joint 1's
    placement, the tip frame, the arm's seven joint placements and tip placement, and
    ``tol`` = (fk_tol, gain_p, gain_r), and whether the arm is rounded (``p.chain``: its rows
    next to a limit are corrected onto it, :mod:`.correction`) with the band of that correction.
    """
    K, R4, phi4 = cf.constants(p)
    values = [p.d3, p.a4, p.a5, p.d5, p.a7, K, R4, phi4, *p.lower, *p.upper]
    values += [cf.REACH_TOL, cf.LIMIT_TOL, cf._WRAP_EPS]
    values += [cf.SKIP, ivl._SMOOTH, ivl._SUBDIV, ivl._ROUNDS, ivl._END_TOL, _XTOL]
    values += _rows34(p.base) + [p.tip_angle, p.tip_offset]
    for joint in arm.joints:
        values += _rows34(joint.placement)
    values += _rows34(arm.tip_placement) + list(tol) + [cf.SINGULAR_SPLIT, np.cos(phi4), np.sin(phi4)]
    values += [cf.CONTINUUM, ivl._NEAR_POLE, ivl._POLE_STEP, ivl._POLE_ITERS, ivl._POLE_FAR, ivl._POLE_MIN]
    elbow = float(bool(p.elbow_singular))
    values += [cf.ELBOW_CONTINUUM, elbow, cf._FREE_GRID, cf._FREE_ITERS, ivl._NEAR_ELBOW, cf.SNAP]
    values += [ivl._RATE_SAFETY, ivl._DISTINCT, float(p.chain is not None), correction.BAND, cf.PLANE_TOL]
    return np.ascontiguousarray(values, dtype=float)


class CompiledSearch:
    """The compiled q7 search for one Panda-like arm (its parameters and limits).

    Parameters
    ----------
    lib : ctypes.CDLL
    p : PandaParams
    arm : Arm
        Its joint placements and tip placement give the forward kinematics of the check.
    tol : (fk_tol, gain_p, gain_r)
        The check: position ≤ fk_tol + gain_p·d [m], every rotation entry ≤ fk_tol + gain_r·d,
        d the pose's max |RᵀR − I|.
    """

    def __init__(self, lib, p: PandaParams, arm, tol):
        self._lib = lib
        self._prm = parameters(p, arm, tol)
        if self._prm.size != lib.panda_prm_size():
            raise RuntimeError("q7_search.c and planner/ik/panda/native.py disagree on the parameter layout")
        self._ptr = self._prm.ctypes.data
        self._w = np.ones(7)
        self._solve = lib.panda_solve
        self._nearest = lib.panda_nearest

    def evaluations(self) -> int:
        """Return how many q7 values the compiled code has evaluated on this thread (a work counter).

        Every call of its ``point`` (the eight branches and margins at one q7) counts: the
        grid, subdivisions, event and hidden-window searches, interval ends, nearest's searches.
        """
        return int(self._lib.panda_evaluations())

    def evaluate(self, R7: np.ndarray, P7: np.ndarray, t) -> tuple[np.ndarray, np.ndarray]:
        """Return (q (n, 8, 7), M (n, 8)) at q7 = t (n,), every angle computed.

        R7 (3, 3) or (n, 3, 3), P7 (3,) or (n, 3) are the joint-7 frames.
        """
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        R7 = np.ascontiguousarray(R7, dtype=float)
        P7 = np.ascontiguousarray(P7, dtype=float)
        q = np.empty((t.size, 8, 7))
        M = np.empty((t.size, 8))
        per_pose = 1 if R7.ndim == 3 else 0
        self._lib.panda_eval(
            self._ptr,
            R7.ctypes.data,
            P7.ctypes.data,
            t.size,
            t.ctypes.data,
            per_pose,
            q.ctypes.data,
            M.ctypes.data,
        )
        return q, M

    def solve(self, T: np.ndarray, q7: float, pose_tol: float) -> tuple[int, np.ndarray]:
        """Return (status, rows) at q7 for T (4, 4) C-contiguous float64.

        Status k ≥ 0 with rows (k, 7) checked; −1 when T fails the rigid-transform test at
        ``pose_tol`` (< 0: not tested); ≤ −3 when a row fails the check (rows then hold all
        k = −3 − status).
        """
        q = np.empty((8, 7))  # per call: ctypes releases the GIL, so threads may call at once
        k = self._solve(self._ptr, T.ctypes.data, pose_tol, q7, q.ctypes.data)
        n = k if k >= 0 else (-3 - k if k <= -3 else 0)
        return k, q[:n]

    def solve_batch(self, Ts: np.ndarray, q7s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return all branches for poses Ts (N, 4, 4) at q7s (N,).

        Returns q (N, 8, 7) clipped, NaN where not ok, and ok (N, 8) feasible and passing the
        check.
        """
        Ts = np.ascontiguousarray(Ts, dtype=float)
        q7s = np.ascontiguousarray(q7s, dtype=float)
        n = Ts.shape[0]
        q = np.empty((n, 8, 7))
        ok = np.empty((n, 8), dtype=np.uint8)
        self._lib.panda_solve_batch(
            self._ptr, n, Ts.ctypes.data, q7s.ctypes.data, q.ctypes.data, ok.ctypes.data
        )
        return q, ok.view(bool)

    def fk(self, Q: np.ndarray) -> np.ndarray:
        """Forward kinematics (N, 4, 4) of Q (N, 7) by the product of the joint placements."""
        Q = np.ascontiguousarray(Q, dtype=float).reshape(-1, 7)
        F = np.empty((Q.shape[0], 4, 4))
        self._lib.panda_fk(self._ptr, Q.shape[0], Q.ctypes.data, F.ctypes.data)
        return F

    def verify(self, Ts: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Return ok (N, k): Q (N, k, 7) within the limits and reproducing Ts (N, 4, 4) (NaN rows fail)."""
        Ts = np.ascontiguousarray(Ts, dtype=float)
        Q = np.ascontiguousarray(Q, dtype=float)
        n, k = Q.shape[:2]
        ok = np.empty((n, k), dtype=np.uint8)
        self._lib.panda_verify(self._ptr, n, k, Ts.ctypes.data, Q.ctypes.data, ok.ctypes.data)
        return ok.view(bool)

    def scan(self, T: np.ndarray, a: float, b: float, n_grid: int, *, pose_tol: float = -1.0):
        """Return (the eight branches' feasible q7 intervals of T (4, 4) within [a, b], approximate).

        The intervals are lists of (lo, hi), ``approximate`` as :attr:`.intervals.Scan.approximate`;
        None when ``pose_tol`` ≥ 0 and T is not a rigid transform at it.
        """
        T = np.ascontiguousarray(T, dtype=float)
        cap = _IV_CAP
        n_iv = np.zeros(8, dtype=np.intc)
        while True:
            iv = np.empty((8, cap, 2))
            status = self._lib.panda_scan(
                self._ptr, T.ctypes.data, a, b, n_grid, pose_tol, cap, iv.ctypes.data, n_iv.ctypes.data
            )
            if status == -1:
                raise MemoryError("the compiled q7 search ran out of memory")
            if status == -3:
                return None
            if status in (0, 1):
                break
            cap = int(n_iv.max())
        return [[(float(x), float(y)) for x, y in iv[k, : n_iv[k]]] for k in range(8)], status == 1

    def nearest(
        self,
        T: np.ndarray,
        q_ref: np.ndarray,
        weights: np.ndarray | None,
        n_grid: int,
        window=None,
        *,
        pose_tol: float = -1.0,
        q_bound: float = 0.0,
    ):
        """Return (status, q (7,), branch, q7) of the nearest solution to q_ref.

        Status 0 found (checked), 1 no solution (in the window), 3 found but failing the
        check (q is that answer); with ``pose_tol`` ≥ 0, −2 when T is not a rigid transform
        at that tolerance and −3 when q_ref has an entry that is not finite or beyond
        ±``q_bound`` (T, q_ref C-contiguous float64). Without an answer (status 1, −2, −3)
        q is NaN, the branch −1 and q7 NaN: the search writes nothing then.
        """
        w = self._w if weights is None else np.ascontiguousarray(weights, dtype=float)
        out = np.empty(10)  # q (7), then branch, q7, D
        restricted = window is not None
        w0, w1 = (float(window[0]), float(window[1])) if restricted else (0.0, 0.0)
        status = self._nearest(
            self._ptr,
            T.ctypes.data,
            q_ref.ctypes.data,
            w.ctypes.data,
            n_grid,
            w0,
            w1,
            int(restricted),
            pose_tol,
            q_bound,
            out.ctypes.data,
            out[7:].ctypes.data,
        )
        if status == -1:
            raise MemoryError("the compiled q7 search ran out of memory")
        if status not in (0, 3):  # nothing written: the buffer's contents are not an answer
            return status, np.full(7, np.nan), -1, math.nan
        return status, out[:7], int(out[7]), float(out[8])


def search_for(p: PandaParams, arm, tol) -> CompiledSearch | None:
    """Return the compiled search for this arm, or None.

    None when there is no library (PLANNER_COMPILE=0, no compiler, the build failed).
    """
    if not compile_enabled():
        return None
    lib = library()
    return None if lib is None else CompiledSearch(lib, p, arm, tol)
