"""The joint-cost problem as a sparse convex QP, solved by OSQP.

With cost ∫ ‖q⃛‖² dt and linear constraints (the triple-integrator dynamics of
:mod:`planner.trajopt.transcription`, rest at both ends, a fixed final configuration,
box bounds on q, q̇, q̈, q⃛), the transcription is the QP

    minimize   ½ xᵀ P x,    P = 2 h_s I on the jerk block (objective h_s Σ ‖u_k‖²)
    subject to D x = 0      (3 n (K − 1) dynamics rows)
               lb ≤ x ≤ ub  (identity rows: fixed ends, limits)

whose matrices depend on (n, K) only: one OSQP workspace is set up per (n, K) and
reused; q0, the goal and the duration change only (lb, ub). Its optimum is global, so
it is never worse than a feasible seed.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from planner.errors import InfeasibleProblem, NotConverged
from planner.trajopt.transcription import Layout

__all__ = ["JointQP", "dynamics_matrix", "joint_qp"]

_SETTINGS = dict(
    verbose=False,
    eps_abs=1e-7,
    eps_rel=1e-7,
    eps_prim_inf=1e-7,
    eps_dual_inf=1e-7,
    polishing=True,
    max_iter=40000,
    adaptive_rho=True,
)


def dynamics_matrix(layout: Layout) -> sp.csc_matrix:
    """D (3 n (K − 1), size) with D x = 0 ⇔ the exact triple-integrator steps (module
    docstring of :mod:`planner.trajopt.transcription`)."""
    n, K, N, h = layout.n, layout.knots, layout.intervals, layout.h
    In = sp.identity(n, format="csr")
    S0 = sp.eye(N, K, 0, format="csr")
    S1 = sp.eye(N, K, 1, format="csr")
    E, P0 = sp.kron(S1 - S0, In), sp.kron(S0, In)
    Iu, Z = sp.identity(n * N), sp.csr_matrix((n * N, n * K))
    return sp.bmat(
        [
            [E, -h * P0, -(h**2) / 2 * P0, -(h**3) / 6 * Iu],
            [Z, E, -h * P0, -(h**2) / 2 * Iu],
            [Z, Z, E, -h * Iu],
        ],
        format="csc",
    )


class JointQP:
    """An OSQP workspace for the joint-cost QP of one (n, K)."""

    def __init__(self, layout: Layout):
        import osqp

        self.layout = layout
        D = dynamics_matrix(layout)
        self.m_dyn = D.shape[0]
        size = layout.size
        diag = np.zeros(size)
        diag[layout.block("u")] = 2.0 * layout.h
        self.P = sp.diags(diag, format="csc")
        self.A = sp.vstack([D, sp.identity(size)], format="csc")
        self.zero = np.zeros(self.m_dyn)
        self.solver = osqp.OSQP()
        self.solver.setup(
            sp.triu(self.P, format="csc"),
            np.zeros(size),
            self.A,
            np.concatenate([self.zero, -np.ones(size)]),
            np.concatenate([self.zero, np.ones(size)]),
            **_SETTINGS,
        )

    def solve(self, lb: np.ndarray, ub: np.ndarray, x0: np.ndarray | None = None):
        """Solve for bounds (lb, ub); returns (x, bound multipliers (size,), record).

        Multipliers are OSQP's duals of the identity rows: > 0 where the upper bound
        is active, < 0 at the lower bound, 0 where inactive. Raises
        :class:`InfeasibleProblem` or :class:`NotConverged` with OSQP's status.
        """
        import osqp

        lb = np.where(np.isfinite(lb), lb, -osqp.constant("OSQP_INFTY"))
        ub = np.where(np.isfinite(ub), ub, osqp.constant("OSQP_INFTY"))
        self.solver.update(l=np.concatenate([self.zero, lb]), u=np.concatenate([self.zero, ub]))
        if x0 is not None:
            self.solver.warm_start(x=x0)
        start = time.perf_counter()
        res = self.solver.solve()
        elapsed = time.perf_counter() - start
        status = res.info.status
        if res.info.status_val in (3, 4):  # primal infeasible (inaccurate)
            raise InfeasibleProblem(
                f"the joint-cost QP is infeasible (OSQP: {status}): the bounds cannot all hold; "
                "lengthen the duration or relax v_max / a_max / j_max",
                status=status,
                solver="osqp",
            )
        if res.info.status_val != 1:
            raise NotConverged(
                f"OSQP did not solve the joint-cost QP (status {status!r} after {res.info.iter} "
                "iterations); try more knots or looser bounds",
                status=status,
                solver="osqp",
            )
        record = {
            "solver": "osqp",
            "status": status,
            "iterations": int(res.info.iter),
            "solve_time": elapsed,
            "polished": bool(res.info.status_polish == 1),
        }
        return np.asarray(res.x), np.asarray(res.y[self.m_dyn :]), record


_CACHE: dict[tuple[int, int], JointQP] = {}


def joint_qp(layout: Layout) -> tuple[JointQP, float]:
    """The cached workspace for ``layout`` and the time [s] spent building it now (0 if cached)."""
    key = (layout.n, layout.knots)
    if key in _CACHE:
        return _CACHE[key], 0.0
    start = time.perf_counter()
    _CACHE[key] = JointQP(layout)
    return _CACHE[key], time.perf_counter() - start
