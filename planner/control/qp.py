"""The projection of eq. 10 as a QP with hard joint bounds.

Linearized at θ_t, with Δθ = θ_{t+1} − θ_t, d = θ^d_{t+1} − θ_t, e = x^d_{t+1} − x_t:

    min_Δθ  ½ Δθᵀ P Δθ + cᵀ Δθ,    P = W^θ + Jᵀ W^x J,   c = −(W^θ d + Jᵀ W^x e)
    s.t.    lb ≤ Δθ ≤ ub,          lb = max(θ_min − θ_t, −v̄ dt),  ub = min(θ_max − θ_t, v̄ dt)

(the same objective as eq. 11 up to a factor 2 and a constant; without active bounds
the minimizer is eq. 11's step). v̄ [rad/s] is the optional per-step velocity bound.

Two ways to solve it:

* :class:`QpsolversQP`: ``qpsolvers.solve_qp(..., solver=name)``, any installed
  solver by name; qpsolvers builds a new problem at every call.
* fast paths that keep the solver's problem between steps: :class:`OSQPQP` (one OSQP
  workspace, ``update`` of P, c, lb, ub and its built-in warm start from the previous
  step), :class:`DAQPQP` and :class:`QuadprogQP` (dense active-set solvers called
  natively, DAQP warm-started from the previous active set).

OSQP runs with eps_abs = eps_rel = 1e-11 on the problem in unit scale (step and cost
O(1), see :func:`_unit_scaled`; OSQP's eps_abs is absolute) and with solution
polishing, so that active bounds hold to 1e-9 rad and the step stays right near
convergence, where c is tiny.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput, SolverError

__all__ = ["qp_problem", "make_qp", "QpsolversQP", "OSQPQP", "DAQPQP", "QuadprogQP", "FAST_SOLVERS"]

OSQP_SETTINGS = {
    # in unit scale (_unit_scaled), i.e. relative to the step. Flat directions of the cost
    # (cartesian mode: curvature λ² ≪ JᵀJ) are resolved to ~1e-5 rad over a reach at 1e-10,
    # ~1e-6 at 1e-11 (~1e-8 away from singularities); at 1e-12 near-singular steps run
    # into max_iter.
    "eps_abs": 1e-11,
    "eps_rel": 1e-11,
    "polishing": True,
    "max_iter": 4000,
    "check_termination": 5,  # test convergence every 5 ADMM iterations (default 25)
    "rho": 0.1,  # OSQP's default, restored on a cold retry
    "verbose": False,
}
_QPSOLVERS_SETTINGS = {
    "osqp": {**{k: v for k, v in OSQP_SETTINGS.items() if k != "verbose"}, "raise_error": False},
    "daqp": {"primal_tol": 1e-12, "dual_tol": 1e-12},
}


def qp_problem(J, e, d, w_theta, w_x, *, out_P=None, out_c=None):
    """P (n, n) and c (n,) of the projection QP for diagonal weights w_theta (n,) > 0 and
    w_x (m,) ≥ 0. Unchecked (hot loop); fills ``out_P``/``out_c`` when given."""
    JW = J.T * w_x
    P = np.matmul(JW, J, out=out_P)
    P.flat[:: P.shape[0] + 1] += w_theta
    c = np.matmul(JW, e, out=out_c)
    c += w_theta * d
    np.negative(c, out=c)
    return P, c


def _unit_scaled(P, c, lb, ub):
    """The same QP in units where the step and the cost are O(1): x = s·y with
    s = max|c| / max diag P, cost divided by s²·max diag P. Returns (P', c', lb', ub', s);
    s = 0 when c = 0. OSQP's tolerances are absolute, so without this a step of 1e-8
    (near convergence) or a flat direction of the cost (cartesian damping λ² ≪ JᵀJ) is
    solved only to the absolute tolerance."""
    pmax = float(np.max(np.diag(P)))
    cmax = float(np.max(np.abs(c)))
    if not cmax > 0.0:
        return P, c, lb, ub, 0.0
    s = cmax / pmax
    return P / pmax, c / cmax, lb / s, ub / s, s


class QpsolversQP:
    """Solve through ``qpsolvers.solve_qp`` with the named solver (tight tolerances for
    OSQP and DAQP, unit-scaled problem), warm-started from the previous solution."""

    def __init__(self, solver: str, n: int):
        self.name = solver
        self._settings = _QPSOLVERS_SETTINGS.get(solver, {})
        self._y = None

    def solve(self, P, c, lb, ub) -> np.ndarray:
        import qpsolvers

        P, c, lb, ub, s = _unit_scaled(P, c, lb, ub)
        if s == 0.0:  # c = 0: the minimizer is the point of the box nearest 0
            return np.clip(np.zeros_like(c), lb, ub)
        if self.name not in qpsolvers.dense_solvers:  # sparse-only solver: give it CSC
            import scipy.sparse as sp

            P = sp.csc_matrix(P)
        y = qpsolvers.solve_qp(P, c, lb=lb, ub=ub, solver=self.name, initvals=self._y, **self._settings)
        if y is None:
            raise SolverError(
                f"qpsolvers/{self.name} found no solution of the projection QP", solver=self.name
            )
        self._y = y
        return y * s


class OSQPQP:
    """One OSQP workspace for the whole rollout: dense upper-triangular P pattern, A = I;
    each step updates P, c, lb, ub and OSQP warm-starts from the previous (x, y).

    The problem is solved in unit scale (:func:`_unit_scaled`; OSQP's tolerances are
    absolute). The data updates and the solve call OSQP's extension object
    (``osqp.OSQP._solver``, osqp ≥ 1.0) directly: the public ``update``/``solve``
    wrappers add ~35 µs of Python per step (bookkeeping for derivatives, a namespace
    of the info fields). Polishing is switched on (and the step re-solved, warm) only
    when a bound is within 1e-8 (in units of the step) of being active: OSQP 1.x prints "Polishing not
    needed" to stdout at every polished solve with an empty active set, whatever
    ``verbose`` (osqp/osqp#785), and without an active bound the ADMM solution at
    eps 1e-11 needs no polishing. A step OSQP reports as "solved inaccurate" (its
    relaxed-tolerance verdict at max_iter) is accepted and counted in ``inaccurate``;
    any other status raises SolverError.
    """

    name = "osqp"
    _ACTIVE = 1e-8

    def __init__(self, n: int):
        import osqp
        import scipy.sparse as sp

        self._solved = osqp.SolverStatus.OSQP_SOLVED
        self._inaccurate = osqp.SolverStatus.OSQP_SOLVED_INACCURATE
        self.inaccurate = 0
        rows, cols = np.tril_indices(n)  # (col, row) pairs of the upper triangle, column-major
        self._iu = (cols, rows)
        pattern = sp.csc_matrix(np.triu(np.ones((n, n)) + np.eye(n)))
        self._solver = osqp.OSQP()
        settings = dict(OSQP_SETTINGS, polishing=False)
        self._solver.setup(
            pattern, np.zeros(n), sp.identity(n, format="csc"), -np.ones(n), np.ones(n), **settings
        )
        self._ext = self._solver._solver
        self._polish = {flag: self._settings(polishing=flag) for flag in (0, 1)}
        self._q, self._l, self._u = np.empty(n), np.empty(n), np.empty(n)

    def _settings(self, **changes):
        """A copy of the workspace's settings with ``changes`` (for the extension's
        ``update_settings``, which takes a settings object)."""
        current = self._solver.settings
        out = type(current)()
        for key in dir(current):
            if not key.startswith("_"):
                setattr(out, key, getattr(current, key))
        for key, value in changes.items():
            setattr(out, key, value)
        return out

    def solve(self, P, c, lb, ub) -> np.ndarray:
        pmax = float(P.diagonal().max())
        cmax = float(np.abs(c).max())
        if not cmax > 0.0:  # c = 0: the minimizer is the point of the box nearest 0
            return np.clip(np.zeros_like(c), lb, ub)
        s = cmax / pmax  # unit scale, as _unit_scaled
        q, lo, hi = self._q, self._l, self._u
        np.multiply(c, 1.0 / cmax, out=q)
        np.multiply(lb, 1.0 / s, out=lo)
        np.multiply(ub, 1.0 / s, out=hi)
        ext = self._ext
        ext.update_data_vec(q=q, l=lo, u=hi)
        ext.update_data_mat(P_x=P[self._iu] * (1.0 / pmax), P_i=None, A_x=None, A_i=None)
        ext.solve()
        if ext.info.status_val not in (self._solved, self._inaccurate):
            # the warm start (iterate and adapted ρ of the previous step) can stall ADMM
            # when bounds switch on a nearly flat cost: retry once from a cold start
            ext.warm_start(np.zeros_like(q), np.zeros_like(q))
            ext.update_rho(OSQP_SETTINGS["rho"])
            ext.solve()
        self._check()
        y = ext.solution.x
        if (y - lo).min() <= self._ACTIVE or (hi - y).min() <= self._ACTIVE:
            ext.update_settings(self._polish[1])
            ext.solve()
            ext.update_settings(self._polish[0])
            self._check()
            y = ext.solution.x
        if ext.info.status_val == self._inaccurate:
            self.inaccurate += 1
        return y * s

    def _check(self) -> None:
        info = self._ext.info
        if info.status_val not in (self._solved, self._inaccurate):
            raise SolverError(
                f"OSQP did not solve the projection QP: {info.status}", status=info.status, solver="osqp"
            )


class DAQPQP:
    """DAQP called natively with simple bounds, warm-started from the last active set;
    primal and dual tolerances 1e-12 (DAQP's default primal tolerance, 1e-6, lets a
    bound be exceeded by ~1e-7)."""

    name = "daqp"

    def __init__(self, n: int):
        import daqp

        self._daqp = daqp
        self._A = np.zeros((0, n))
        self._sense = np.zeros(n, dtype=np.int32)

    def solve(self, P, c, lb, ub) -> np.ndarray:
        x, _, flag, info = self._daqp.solve(P, c, self._A, ub, lb, self._sense, **_QPSOLVERS_SETTINGS["daqp"])
        if flag < 1:
            raise SolverError(
                f"DAQP did not solve the projection QP (exitflag {flag})", status=str(flag), solver="daqp"
            )
        # warm start: the bounds active now start the next step's active set
        # (DAQP sense bits: 1 = active, 2 = at the lower bound; λ < 0 at a lower bound)
        lam = info["lam"]
        self._sense[:] = (lam != 0.0) * 1 + (lam < 0.0) * 2
        return x


class QuadprogQP:
    """quadprog (Goldfarb–Idnani dual active set) called natively: Cᵀx ≥ b with C = [I, −I]."""

    name = "quadprog"

    def __init__(self, n: int):
        import quadprog

        self._solve = quadprog.solve_qp
        self._C = np.hstack([np.eye(n), -np.eye(n)])
        self._b = np.empty(2 * n)
        self._n = n

    def solve(self, P, c, lb, ub) -> np.ndarray:
        self._b[: self._n] = lb
        np.negative(ub, out=self._b[self._n :])
        try:
            return self._solve(P, -c, self._C, self._b)[0]
        except ValueError as exc:
            raise SolverError(f"quadprog did not solve the projection QP: {exc}", solver="quadprog") from None


FAST_SOLVERS = {"osqp": OSQPQP, "daqp": DAQPQP, "quadprog": QuadprogQP}


def make_qp(solver: str, n: int, *, fast: bool = True):
    """The QP backend for ``solver``: the fast native path when there is one and
    ``fast`` is true, else qpsolvers. Raises InvalidInput for an unknown solver."""
    import qpsolvers

    if not isinstance(solver, str) or solver not in qpsolvers.available_solvers:
        raise InvalidInput(
            f"unknown QP solver {solver!r}: installed solvers known to qpsolvers are "
            f"{sorted(qpsolvers.available_solvers)}"
        )
    if fast and solver in FAST_SOLVERS:
        return FAST_SOLVERS[solver](n)
    return QpsolversQP(solver, n)
