"""The projection QP with inequality rows beside the box: min ½xᵀPx + cᵀx, lb ≤ x ≤ ub, A x ≥ b.

The controller's projection (:mod:`planner.control.qp`) with the velocity-damper rows of
:mod:`planner.control.damper`: x = Δθ (n,) [rad], P (n, n) symmetric positive definite, the box
of the joint (and velocity) bounds, and R rows a_r x ≥ b_r [m per step], each row scaled to
unit norm before the solve (the rows' units are metres per step whatever the Jacobian's scale).

Every answer is *verified* from the solver's multipliers before it is used (:func:`kkt_rows`),
whatever the solver says:

* feasibility: lb − 1e-9 ≤ x ≤ ub + 1e-9 [rad] (:data:`~planner.control.qp.BOUND_TOL`; then
  clipped into the box) and a_r x ≥ b_r − 1e-9 [m] (:data:`ROW_TOL`) for the unit rows;
* signs and complementarity: a multiplier that is not zero belongs to an active bound or row
  (within those tolerances) and has the sign of that side;
* stationarity: ‖P x + c + λ_box + Aᵀ λ_row‖∞ ≤ 1e-8 · max(‖c‖∞, ‖P x‖∞) (:data:`STATIONARITY_TOL`),
  in DAQP's sign convention (λ < 0 at a lower bound or a row, > 0 at an upper bound).

Together these are the KKT conditions of the convex QP, so a verified x is its minimizer (to
the tolerances). The solvers: DAQP (a dense dual active-set method, the default) and quadprog
(Goldfarb–Idnani), called natively; a failed or unverified answer is replaced by the other
one. If neither gives a verified answer, :meth:`RowsQP.solve` raises
:class:`~planner.errors.SolverError` with both statuses (the controller then stops). The unit
scaling and the check run in the compiled kernel of :mod:`planner.control.row_loops` when it is
available (the same tests as the NumPy :func:`kkt_rows`, the reference and the fallback).
"""

from __future__ import annotations

import ctypes
import math

import daqp
import numpy as np

from planner._qp_solvers import settings
from planner._silence import silenced
from planner.control.qp import BOUND_TOL
from planner.control.row_loops import address, library
from planner.errors import InvalidInput, SolverError

__all__ = ["RowsQP", "kkt_rows", "ROW_SOLVERS", "ROW_TOL", "STATIONARITY_TOL"]

#: Solvers that take the rows (native calls).
ROW_SOLVERS = ("daqp", "quadprog")
#: [m] Largest accepted violation of a unit-norm row.
ROW_TOL = 1e-9
#: Largest accepted stationarity residual, relative to max(‖c‖∞, ‖P x‖∞).
STATIONARITY_TOL = 1e-8
_DAQP_SETTINGS = settings("projection", "daqp")
_INF = 1e30  # what DAQP reads as an infinite bound
_min, _max = np.minimum.reduce, np.maximum.reduce  # without ndarray's Python wrappers (hot loop)
#: The failed test of :func:`_kkt` (codes 1 … 5), formatted with its values and the tolerance.
_REASONS = {
    1: "bound exceeded by {0:.1e} rad",
    2: "row violated by {1:.1e} m",
    3: "a multiplier of the wrong sign or on an inactive bound",
    4: "a row multiplier on an inactive row",
    5: "stationarity residual {2:.1e} > {4:.0e} × {3:.1e}",
}


def kkt_rows(P, c, x, lb, ub, A, b, lam_box, lam_row) -> str | None:
    """Return None when (x, λ) satisfy the KKT conditions of the QP (module docstring), else why.

    P (n, n), c, x, lb, ub, lam_box (n,), A (R, n) with unit rows, b, lam_row (R,); the
    multipliers in DAQP's convention (negative at a lower bound or a row, positive at an
    upper bound). Unchecked: the caller built the arrays.
    """
    code, values = _kkt(P, c, x, lb, ub, A, b, np.concatenate([lam_box, lam_row]))
    return None if code == 0 else _REASONS[code].format(*values, STATIONARITY_TOL)


def _kkt(P, c, x, lb, ub, A, b, lam) -> tuple[int, tuple]:
    """Check :func:`kkt_rows` with λ = [λ_box (n), λ_row (R)]: (0 or the failed test, values).

    The tests in order: 1 bounds, 2 rows, 3 the multipliers' signs on the box, 4 on the rows,
    5 stationarity; the values (bound excess, row violation, stationarity residual, its scale)
    as far as the check got (NaN beyond). The compiled kernel's ``dk_kkt`` is the same check.
    """
    n = c.size
    lam_box, lam_row = lam[:n], lam[n:]
    below, above = x - lb, ub - x
    excess = -float(_min(np.minimum(below, above)))
    if not excess <= BOUND_TOL:  # also NaN
        return 1, (excess, math.nan, math.nan, math.nan)
    slack = A @ x
    slack -= b
    low = float(_min(slack)) if slack.size else math.inf
    if not low >= -ROW_TOL:
        return 2, (excess, -low, math.nan, math.nan)
    # a multiplier that is not zero sits on its active side: λ < 0 at lb (or a row), λ > 0 at ub
    off = np.where(lam_box < 0.0, below, np.where(lam_box > 0.0, above, 0.0))
    if float(_max(off)) > BOUND_TOL or float(_max(lam_row, initial=-math.inf)) > 0.0:
        return 3, (excess, -low, math.nan, math.nan)
    if float(_max(np.where(lam_row < 0.0, slack, 0.0), initial=-math.inf)) > ROW_TOL:
        return 4, (excess, -low, math.nan, math.nan)
    g = P @ x
    scale = max(float(_max(np.abs(c))), float(_max(np.abs(g))))
    g += c
    g += lam_box
    g += lam_row @ A
    residual = float(_max(np.abs(g)))
    if not residual <= STATIONARITY_TOL * scale:
        return 5, (excess, -low, residual, scale)
    return 0, (excess, -low, residual, scale)


def _unit(A, b) -> tuple[np.ndarray, np.ndarray]:
    """Each row of A (R, n) and b_r divided by ‖a_r‖, rows of norm ≤ 1e-12 left out (NumPy)."""
    norm = np.sqrt(np.einsum("ij,ij->i", A, A))
    keep = norm > 1e-12
    if not keep.all():
        A, b, norm = A[keep], b[keep], norm[keep]
    return A / norm[:, None], b / norm


def _daqp(P, c, lb, ub, A, b, upper, lower, sense):
    """DAQP: (x, λ (n + R,)) in its own convention; ``upper``, ``lower``, ``sense`` (n + R,) filled.

    Raises SolverError on a failure flag.
    """
    x, _, flag, info = daqp.solve(P, c, A, upper, lower, sense, **_DAQP_SETTINGS)
    if flag < 1:
        raise SolverError(f"DAQP exitflag {flag}", status=str(flag), solver="daqp")
    return x, info["lam"]


def _quadprog(P, c, lb, ub, A, b, upper, lower, sense):
    """Solve with quadprog on Cᵀx ≥ b₀ with C = [I, −I, Aᵀ]: (x, λ (n + R,)) in DAQP's convention."""
    import quadprog

    n = c.shape[0]
    C = np.hstack([np.eye(n), -np.eye(n), A.T])
    b0 = np.concatenate([lb, -ub, b])
    try:
        x, _, _, _, lagr, _ = quadprog.solve_qp(P, -c, C, b0)
    except ValueError as exc:
        raise SolverError(f"quadprog: {exc}", solver="quadprog") from None
    lagr = np.asarray(lagr, dtype=float)
    return np.asarray(x, dtype=float), np.concatenate([lagr[n : 2 * n] - lagr[:n], -lagr[2 * n :]])


_BACKENDS = {"daqp": _daqp, "quadprog": _quadprog}


class RowsQP:
    """The verified QP with rows of one rollout: the chosen solver, then the other one.

    Parameters
    ----------
    solver : {"daqp", "quadprog"}
    n : int
        Variables (joints).

    Attributes
    ----------
    fallbacks : int
        Solves answered by the second solver.
    """

    def __init__(self, solver: str, n: int):
        if solver not in ROW_SOLVERS:
            raise InvalidInput(
                f"solver {solver!r} cannot take collision rows: choose one of {list(ROW_SOLVERS)}"
            )
        self.name, self.n = solver, n
        self.order = (solver, *(s for s in ROW_SOLVERS if s != solver))
        self.fallbacks = 0
        self.lib = library()
        self._kkt_out = np.zeros(4)
        self._qp = _QP(n, BOUND_TOL, ROW_TOL, STATIONARITY_TOL)
        self._qp.out = address(self._kkt_out)
        self._ctx = ctypes.addressof(self._qp)
        self._bound: list = [None] * 4  # P, c, lb, ub as last given to the kernel (kept referenced)
        self._capacity = -1
        self._grow(16)

    def _grow(self, rows: int) -> None:
        """Buffers for up to ``rows`` rows: the unit rows, DAQP's bounds (then the rows' b) and senses."""
        if rows <= self._capacity:
            return
        n = self.n
        self._capacity = rows
        self._A = np.zeros((rows, n))
        self._upper, self._lower = np.full(n + rows, _INF), np.zeros(n + rows)
        self._sense = np.zeros(n + rows, dtype=np.int32)
        qp = self._qp
        qp.A, qp.upper, qp.lower = address(self._A), address(self._upper), address(self._lower)

    def _bind(self, P, c, lb, ub) -> None:
        """Give the kernel P, c, lb, ub (contiguous float64; their addresses taken when they change)."""
        bound, qp = self._bound, self._qp
        if P is not bound[0]:
            bound[0], qp.P = P, address(P)
        if c is not bound[1]:
            bound[1], qp.c = c, address(c)
        if lb is not bound[2]:
            bound[2], qp.lb = lb, address(lb)
        if ub is not bound[3]:
            bound[3], qp.ub = ub, address(ub)

    def solve(self, P, c, lb, ub, A, b) -> np.ndarray:
        """Return the verified minimizer x (n,) (clipped into the box by ≤ 1e-9 rad).

        P (n, n) symmetric positive definite, c, lb ≤ 0 ≤ ub (n,), A (R, n), b ≤ 0 (R,),
        rows a_r x ≥ b_r (scaled here to unit norm; a row of norm below 1e-12 is left out: with
        b_r ≤ 0 it holds for every x). Raises SolverError when no solver gives a verified
        answer.
        """
        n, lib = self.n, self.lib
        self._grow(b.size)
        if lib is None:
            A, b = _unit(A, b)
            R = b.size
            upper, lower, sense = self._upper[: n + R], self._lower[: n + R], self._sense[: n + R]
            upper[:n], lower[:n], lower[n:] = ub, lb, b
        else:
            P, c = np.ascontiguousarray(P, dtype=float), np.ascontiguousarray(c, dtype=float)
            lb, ub = np.ascontiguousarray(lb, dtype=float), np.ascontiguousarray(ub, dtype=float)
            self._bind(P, c, lb, ub)
            A, b = np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(b, dtype=float)
            R = lib.dk_qp_unit(self._ctx, b.size, address(A), address(b)) if b.size else 0
            upper, lower, sense = self._upper[: n + R], self._lower[: n + R], self._sense[: n + R]
            if not b.size:
                upper[:n], lower[:n] = ub, lb
            A, b = self._A[:R], lower[n:]  # the unit rows, their right-hand sides in DAQP's bounds
        statuses = []
        for k, name in enumerate(self.order):
            try:
                with silenced():
                    x, lam = _BACKENDS[name](P, c, lb, ub, A, b, upper, lower, sense)
            except (SolverError, ImportError) as exc:
                statuses.append(f"{name}: {exc}")
                continue
            code, values = self._check(P, c, x, lb, ub, A, b, lam)
            if code == 0:
                self.fallbacks += k > 0
                return np.minimum(np.maximum(x, lb), ub)
            statuses.append(f"{name}: " + _REASONS[code].format(*values, STATIONARITY_TOL))
        raise SolverError(
            "no solver found a verified solution of the projection QP with collision rows: "
            + "; ".join(statuses),
            status="; ".join(statuses),
            solver=self.name,
        )

    def _check(self, P, c, x, lb, ub, A, b, lam) -> tuple[int, tuple]:
        """:func:`_kkt`, in the compiled kernel when there is one (on the data of the last unit scaling)."""
        x, lam = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(lam, dtype=float)
        if self.lib is None or x.shape != c.shape or lam.shape != (c.size + b.size,):
            return _kkt(P, c, x, lb, ub, A, b, lam)
        code = self.lib.dk_qp_check(self._ctx, b.size, address(x), address(lam))
        o = self._kkt_out
        return int(code), (float(o[0]), float(o[1]), float(o[2]), float(o[3]))


class _QP(ctypes.Structure):
    """The C ``QP`` of damper_kernel.c (field for field)."""

    _fields_ = [("n", ctypes.c_int)] + [(name, ctypes.c_double) for name in ("btol", "rtol", "stol")]
    _fields_ += [(name, ctypes.c_void_p) for name in ("P", "c", "lb", "ub", "A", "upper", "lower", "out")]
