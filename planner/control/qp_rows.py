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
:class:`~planner.errors.SolverError` with both statuses (the controller then stops).
"""

from __future__ import annotations

import numpy as np

from planner._qp_solvers import settings
from planner._silence import silenced
from planner.control.qp import BOUND_TOL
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


def kkt_rows(P, c, x, lb, ub, A, b, lam_box, lam_row) -> str | None:
    """Return None when (x, λ) satisfy the KKT conditions of the QP (module docstring), else why.

    P (n, n), c, x, lb, ub, lam_box (n,), A (R, n) with unit rows, b, lam_row (R,); the
    multipliers in DAQP's convention (negative at a lower bound or a row, positive at an
    upper bound). Unchecked: the caller built the arrays.
    """
    below, above = x - lb, ub - x
    excess = -float(_min(np.minimum(below, above)))
    if not excess <= BOUND_TOL:  # also NaN
        return f"bound exceeded by {excess:.1e} rad"
    slack = A @ x
    slack -= b
    low = float(_min(slack))
    if not low >= -ROW_TOL:
        return f"row violated by {-low:.1e} m"
    # a multiplier that is not zero sits on its active side: λ < 0 at lb (or a row), λ > 0 at ub
    off = np.where(lam_box < 0.0, below, np.where(lam_box > 0.0, above, 0.0))
    if float(_max(off)) > BOUND_TOL or float(_max(lam_row)) > 0.0:
        return "a multiplier of the wrong sign or on an inactive bound"
    if float(_max(np.where(lam_row < 0.0, slack, 0.0))) > ROW_TOL:
        return "a row multiplier on an inactive row"
    g = P @ x
    scale = max(float(_max(np.abs(c))), float(_max(np.abs(g))))
    g += c
    g += lam_box
    g += lam_row @ A
    residual = float(_max(np.abs(g)))
    if not residual <= STATIONARITY_TOL * scale:
        return f"stationarity residual {residual:.1e} > {STATIONARITY_TOL:.0e} × {scale:.1e}"
    return None


def _daqp(P, c, lb, ub, A, b):
    """DAQP: (x, λ_box, λ_row) in its own convention. Raises SolverError on a failure flag."""
    import daqp

    n, R = c.shape[0], b.shape[0]
    upper = np.concatenate([ub, np.full(R, _INF)])
    lower = np.concatenate([lb, b])
    sense = np.zeros(n + R, dtype=np.int32)
    x, _, flag, info = daqp.solve(P, c, A, upper, lower, sense, **_DAQP_SETTINGS)
    if flag < 1:
        raise SolverError(f"DAQP exitflag {flag}", status=str(flag), solver="daqp")
    lam = np.asarray(info["lam"], dtype=float)
    return np.asarray(x, dtype=float), lam[:n], lam[n:]


def _quadprog(P, c, lb, ub, A, b):
    """Solve with quadprog on Cᵀx ≥ b₀ with C = [I, −I, Aᵀ]: (x, λ_box, λ_row) in DAQP's convention."""
    import quadprog

    n = c.shape[0]
    C = np.hstack([np.eye(n), -np.eye(n), A.T])
    b0 = np.concatenate([lb, -ub, b])
    try:
        x, _, _, _, lagr, _ = quadprog.solve_qp(P, -c, C, b0)
    except ValueError as exc:
        raise SolverError(f"quadprog: {exc}", solver="quadprog") from None
    lagr = np.asarray(lagr, dtype=float)
    return np.asarray(x, dtype=float), lagr[n : 2 * n] - lagr[:n], -lagr[2 * n :]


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

    def solve(self, P, c, lb, ub, A, b) -> np.ndarray:
        """Return the verified minimizer x (n,) (clipped into the box by ≤ 1e-9 rad).

        P (n, n) symmetric positive definite, c, lb ≤ 0 ≤ ub (n,), A (R, n), b ≤ 0 (R,),
        rows a_r x ≥ b_r (scaled here to unit norm; a row of norm below 1e-12 is left out: with
        b_r ≤ 0 it holds for every x). Raises SolverError when no solver gives a verified
        answer.
        """
        norm = np.sqrt(np.einsum("ij,ij->i", A, A))
        keep = norm > 1e-12
        if not keep.all():
            A, b, norm = A[keep], b[keep], norm[keep]
        A, b = A / norm[:, None], b / norm
        statuses = []
        for k, name in enumerate(self.order):
            try:
                with silenced():
                    x, lam_box, lam_row = _BACKENDS[name](P, c, lb, ub, A, b)
            except (SolverError, ImportError) as exc:
                statuses.append(f"{name}: {exc}")
                continue
            why = kkt_rows(P, c, x, lb, ub, A, b, lam_box, lam_row)
            if why is None:
                self.fallbacks += k > 0
                return np.minimum(np.maximum(x, lb), ub)
            statuses.append(f"{name}: {why}")
        raise SolverError(
            "no solver found a verified solution of the projection QP with collision rows: "
            + "; ".join(statuses),
            status="; ".join(statuses),
            solver=self.name,
        )
