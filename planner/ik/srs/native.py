"""The arm-angle search of :class:`planner.ik.srs.SrsIK` compiled to C (``srs_search.c``).

The per-pose coefficients (A, B, C of R03(ψ) and R47(ψ), the value triples), the eight
branches at one ψ, the limit roots and feasible cells of :mod:`planner.ik.srs.intervals`,
the nearest-solution search of :mod:`planner.ik.srs.search` and the forward-kinematics
check of every answer are the same algorithm in C, loaded through
:func:`planner._native.load_library` and called through ctypes with preallocated buffers.
Two differences of form, not of result: the C cuts the circle per elbow sign at that
sign's own limit roots (NumPy cuts all eight branches at the roots of both), and it
evaluates a cut point only where both neighbouring cells of some branch are infeasible
(elsewhere the chains of :func:`~planner.ik.srs.intervals.assemble` do not read it).
The coefficients of the last pose are kept (the same T again skips them). Without the
library (no compiler, ``PLANNER_COMPILE=0``) :func:`compiled_for` returns None and SrsIK
runs the NumPy reference, which the tests hold the C to.
"""

from __future__ import annotations

import ctypes
import os

import numpy as np

from planner._native import compile_enabled, load_library
from planner.ik.srs import search

__all__ = ["CompiledSrs", "compiled_for", "library"]

SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "srs_search.c")
_FLAGS = "-O2 -fno-math-errno -fPIC -shared"
_LIBRARY: list = []  # [] before the first attempt, then [CDLL or None]


def library():
    """Return the loaded library (argument types set), or None."""
    if not _LIBRARY:
        lib = load_library(SOURCE, "srs_search", flags=_FLAGS, what="the arm-angle search of SrsIK")
        if lib is not None:
            ptr, i32, dbl = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
            lib.srs_sizes.argtypes = [ptr]
            lib.srs_sizes.restype = i32
            lib.srs_max_intervals.argtypes = []
            lib.srs_max_intervals.restype = i32
            lib.srs_solve.argtypes = [ptr, ptr, ptr, dbl, ptr, ptr]
            lib.srs_solve.restype = i32
            lib.srs_solve_batch.argtypes = [ptr, i32, ptr, ptr, ptr, ptr]
            lib.srs_solve_batch.restype = None
            lib.srs_intervals.argtypes = [ptr, ptr, ptr, ptr, ptr]
            lib.srs_intervals.restype = i32
            lib.srs_nearest.argtypes = [ptr, ptr, ptr, ptr, ptr, dbl, dbl, ptr, ptr]
            lib.srs_nearest.restype = i32
            lib.srs_angles.argtypes = [ptr, ptr, i32, ptr, ptr]
            lib.srs_angles.restype = None
            lib.srs_fk.argtypes = [ptr, i32, ptr, ptr]
            lib.srs_fk.restype = None
        _LIBRARY.append(lib)
    return _LIBRARY[0]


def arm_block(form, params, tol: tuple[float, float, float]) -> np.ndarray:
    """Pack the C ``Arm`` block of the arm.

    The C ``Arm`` block (field order of ``srs_search.c``): shoulder, wrist, M⁻¹, the elbow
    equation, φ, the value-triple vectors, axes, limits, the model's placements and tip,
    ``tol`` = (fk_tol, gain_p, gain_r), the search constants of :mod:`search` and the
    reach tolerance and uncertainty of the elbow equation (``form.reach_tol``, ``reach_unc``).
    """
    w4, p4, pe = form._elbow
    parts = [
        form.S,
        form.W0,
        form.Minv,
        w4,
        p4,
        pe,
        [form._K0, form._rho4, form._delta4],
        form.phi,
        form._left,
        form._right,
        params.omega,
        params.lower,
        params.upper,
        params.placements[:, :3, :3],
        params.placements[:, :3, 3],
        params.axes,
        params.tip[:3, :3],
        params.tip[:3, 3],
        tol,
        [search.GRID, search.NEWTON_ITERS, search.REFINE_GAP, search.FAMILY_GAP, search.REFINE_FLOOR],
        [form.reach_tol, form.reach_unc, form.misfit_slack],
    ]
    return np.ascontiguousarray(np.concatenate([np.ravel(np.asarray(x, dtype=float)) for x in parts]))


class CompiledSrs:
    """The compiled search for one SRS arm (its form, parameters and check tolerances)."""

    def __init__(self, lib, form, params, tol):
        sizes = np.zeros(2, dtype=np.int32)
        lib.srs_sizes(sizes.ctypes.data)
        self._lib = lib
        self._arm = arm_block(form, params, tol)
        if self._arm.size != sizes[0]:
            raise RuntimeError(
                f"srs_search.c's Arm holds {sizes[0]} doubles, native.py packs {self._arm.size}"
            )
        self._pose = np.zeros(int(sizes[1]))  # the last pose's coefficients (valid = 0: none yet)
        self._T = np.zeros((4, 4))
        self._q = np.zeros((8, 7))
        self._branch = np.zeros(8, dtype=np.int32)
        self._info = np.zeros(5)
        self._ref = np.zeros(7)
        self._w = np.zeros(7)
        self._cap = int(lib.srs_max_intervals())
        self._ivs = np.zeros((8, self._cap, 2))
        self._counts = np.zeros(8, dtype=np.int32)
        a, p, T = self._arm.ctypes.data, self._pose.ctypes.data, self._T.ctypes.data
        q, br, info = self._q.ctypes.data, self._branch.ctypes.data, self._info.ctypes.data
        ref, w, ivs, cnt = (
            self._ref.ctypes.data,
            self._w.ctypes.data,
            self._ivs.ctypes.data,
            self._counts.ctypes.data,
        )
        solve, nearest, intervals = lib.srs_solve, lib.srs_nearest, lib.srs_intervals
        self._solve = lambda psi: solve(a, p, T, psi, q, br)
        self._nearest = lambda lo, hi: nearest(a, p, T, ref, w, lo, hi, q, info)
        self._intervals = lambda: intervals(a, p, T, ivs, cnt)

    def solve(self, T: np.ndarray, psi: float) -> tuple[int, np.ndarray]:
        """Solve T at ψ and check the rows: (k, rows).

        (k, rows): k ≥ 0 checked solutions in rows[:k] (branches ``self.branches[:k]``),
        -1 when T is not rigid, -2 when a row fails the check (that row is rows[0]).
        """
        self._T[...] = T
        return self._solve(psi), self._q

    @property
    def branches(self) -> np.ndarray:
        """Return the branch index of each row of the last :meth:`solve`."""
        return self._branch

    def branch_intervals(self, T: np.ndarray) -> list[list[tuple[float, float]]] | None:
        """Per branch the feasible ψ intervals; None when T is not rigid."""
        self._T[...] = T
        if self._intervals() < 0:
            return None
        ivs, counts = self._ivs, self._counts
        return [[(x, y) for x, y in ivs[b, :n].tolist()] for b, n in enumerate(counts.tolist())]

    def nearest(self, T, ref, w, window=None) -> tuple[int, np.ndarray, int, float]:
        """Search the nearest solution: (code, q, branch, ψ).

        (code, q, branch, ψ): code 1 found (q checked), 0 no feasible interval, -1 T not
        rigid, -2 the answer fails the check, -3 no candidate within the limits.
        :attr:`near_singular` then holds (least aligned gap, 1 − |K/ρ4|) of the pose.
        """
        self._T[...] = T
        self._ref[...] = ref
        self._w[...] = w
        lo, hi = (-np.inf, np.inf) if window is None else window
        code = self._nearest(lo, hi)
        return code, self._q[0, :7].copy(), int(self._info[0]), float(self._info[1])

    @property
    def near_singular(self) -> tuple[float, float]:
        """(min 1 − |U| over the aligned extremes, 1 − |K/ρ4|) of the last :meth:`nearest`'s pose."""
        return float(self._info[3]), float(self._info[4])

    def solve_batch(self, Ts: np.ndarray, psis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Q (N, 8, 7) (NaN where not ok), ok (N, 8) of rigid poses Ts (N, 4, 4) at ψs (N,)."""
        Ts = np.ascontiguousarray(Ts, dtype=float)
        psis = np.ascontiguousarray(psis, dtype=float)
        n = Ts.shape[0]
        q = np.empty((n, 8, 7))
        ok = np.empty((n, 8), dtype=np.uint8)
        self._lib.srs_solve_batch(
            self._arm.ctypes.data, n, Ts.ctypes.data, psis.ctypes.data, q.ctypes.data, ok.ctypes.data
        )
        return q, ok.astype(bool)

    def angles(self, T: np.ndarray, psi: np.ndarray) -> np.ndarray | None:
        """Return the 8 branches at the arm angles ψ, or None when T is not rigid.

        The 8 branches (P, 8, 7) at ψ (P,) as ``ArmAngleForm.angles`` computes them
        (wrapped, unclipped); None when T is not rigid.
        """
        self._T[...] = T
        if self._intervals() < 0:  # sets up the pose
            return None
        psi = np.ascontiguousarray(psi, dtype=float)
        out = np.empty((psi.size, 8, 7))
        self._lib.srs_angles(
            self._arm.ctypes.data, self._pose.ctypes.data, psi.size, psi.ctypes.data, out.ctypes.data
        )
        return out

    def fk(self, Q: np.ndarray) -> np.ndarray:
        """Return the tip poses (M, 4, 4) of Q (M, 7).

        The product of the model's placements and axis
        rotations (the check's forward kinematics).
        """
        Q = np.ascontiguousarray(Q, dtype=float)
        out = np.empty((Q.shape[0], 4, 4))
        self._lib.srs_fk(self._arm.ctypes.data, Q.shape[0], Q.ctypes.data, out.ctypes.data)
        return out


def compiled_for(form, params, tol) -> CompiledSrs | None:
    """Return the compiled search of one arm, or None without the library."""
    if not compile_enabled():
        return None
    lib = library()
    return None if lib is None else CompiledSrs(lib, form, params, tol)
