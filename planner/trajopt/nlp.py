"""The transcription as a CasADi NLP, solved by IPOPT (hand cost, or a hand-target end).

Variables and dynamics are those of :mod:`planner.trajopt.transcription` (normalized
time s = t/T, knot states, constant jerk u_k per interval). Costs, normalized (the
physical value is T⁻⁵ times it):

* ``"joint"``:  h_s Σ_k ‖u_k‖²                                  (= T⁵ ∫ ‖q⃛‖² dt exactly);
* ``"hand"``:   Σ_k Σ_{i=1,2} (h_s/2) ‖x'''(s_k + τ_i)‖² + w h_s Σ_k ‖u_k‖², the 2-point
  Gauss rule (τ_i = h_s (1/2 ∓ √3/6)) for T⁵ ∫ ‖x⃛‖² dt, plus the joint regularization
  w ∫ ‖q⃛‖² dt (w in m²/rad², a parameter), which fixes the null-space motion the hand
  cost does not see. A 1-point midpoint rule was exploited: at 16 knots IPOPT found
  null-space motions with 80× the joint jerk whose hand jerk the midpoints miss.

The hand jerk is exact for the piecewise-cubic q(s): with the interval's polynomial
state at the Gauss node (q, q', q''), and x(ε) = p(q + q'ε + q''ε²/2 + uε³/6) through
``arm.fk_symbolic``, x''' = d³x/dε³ at ε = 0 (CasADi forward differentiation).

Terminal conditions: ``"q"`` (final configuration fixed by bounds, no constraint),
``"position"`` p(q_{K−1}) = target, or ``"pose"``: position and the orientation error
vee(R_tᵀR − RᵀR_t)/2 = 0 with tr(R_tᵀR) ≥ 0 (which excludes the spurious half-turn
solutions of the skew equation). Parameters ``p`` = [w, target position, vec(R_t)]
so one solver per (arm, K, cost, terminal) is built and cached; bounds carry q0,
the duration and the limits.
"""

from __future__ import annotations

import time
import weakref

import numpy as np

from planner.errors import InfeasibleProblem, NotConverged
from planner.trajopt.transcription import Layout

__all__ = ["HandNLP", "hand_nlp"]

_IPOPT = {
    "print_time": False,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-9,
    "ipopt.acceptable_tol": 1e-7,
    "ipopt.max_iter": 1000,
    "ipopt.mu_strategy": "adaptive",
}
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed")


def _hand_jerk_function(arm):
    """CasADi Function (q, q', q'', u) → x''' (3,), exact third derivative of the hand
    position along q + q'ε + q''ε²/2 + uε³/6 at ε = 0."""
    import casadi as ca

    n = arm.n
    q, v, a, u = (ca.SX.sym(name, n) for name in ("q", "v", "a", "u"))
    eps = ca.SX.sym("eps")
    x = arm.fk_symbolic(q + v * eps + a * eps**2 / 2 + u * eps**3 / 6)[:3, 3]
    d3 = ca.jacobian(ca.jacobian(ca.jacobian(x, eps), eps), eps)
    return ca.Function("hand_jerk", [q, v, a, u], [ca.substitute(d3, eps, 0)])


class HandNLP:
    """An IPOPT solver for one (arm, K, cost, terminal), with its (f, g) oracle."""

    def __init__(self, arm, layout: Layout, cost: str, terminal: str):
        import casadi as ca

        n, K, N, h = layout.n, layout.knots, layout.intervals, layout.h
        self.layout, self.cost, self.terminal = layout, cost, terminal
        Q, V, A = (ca.SX.sym(name, n, K) for name in ("Q", "V", "A"))
        U = ca.SX.sym("U", n, N)
        p = ca.SX.sym("p", 13)
        w, target, R_t = p[0], p[1:4], ca.reshape(p[4:13], 3, 3)
        g = [
            Q[:, 1:] - (Q[:, :-1] + h * V[:, :-1] + h**2 / 2 * A[:, :-1] + h**3 / 6 * U),
            V[:, 1:] - (V[:, :-1] + h * A[:, :-1] + h**2 / 2 * U),
            A[:, 1:] - (A[:, :-1] + h * U),
        ]
        lbg, ubg = [np.zeros(3 * n * N)], [np.zeros(3 * n * N)]
        if terminal in ("position", "pose"):
            T_end = arm.fk_symbolic(Q[:, -1])
            g.append(T_end[:3, 3] - target)
            lbg.append(np.zeros(3))
            ubg.append(np.zeros(3))
            if terminal == "pose":
                M = ca.mtimes(R_t.T, T_end[:3, :3])
                g.append(0.5 * ca.vertcat(M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]))
                g.append(ca.trace(M))
                lbg += [np.zeros(3), np.zeros(1)]
                ubg += [np.zeros(3), np.full(1, np.inf)]
        f = h * ca.sumsqr(U)
        if cost == "hand":
            hand_jerk = _hand_jerk_function(arm).map(N)
            J_hand = 0
            for tau in h * (0.5 + np.array([-1.0, 1.0]) * np.sqrt(3.0) / 6.0):  # 2-point Gauss
                jerk = hand_jerk(
                    Q[:, :-1] + V[:, :-1] * tau + A[:, :-1] * tau**2 / 2 + U * tau**3 / 6,
                    V[:, :-1] + A[:, :-1] * tau + U * tau**2 / 2,
                    A[:, :-1] + U * tau,
                    U,
                )
                J_hand += 0.5 * h * ca.sumsqr(jerk)
            self.hand_cost = ca.Function("hand_cost", [ca.veccat(Q, V, A, U)], [J_hand])
            f = J_hand + w * f
        x = ca.veccat(Q, V, A, U)
        G = ca.veccat(*g)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.oracle = ca.Function("fg", [x, p], [f, G])
        self.solver = ca.nlpsol("min_jerk", "ipopt", {"x": x, "p": p, "f": f, "g": G}, _IPOPT)

    @staticmethod
    def parameters(joint_weight: float, target) -> np.ndarray:
        """p = [w, position (3,), vec(R) (9,) column-major] from a (3,) or (4, 4) target."""
        pos, R = np.zeros(3), np.eye(3)
        if target is not None:
            target = np.asarray(target, dtype=float)
            pos, R = (target, R) if target.shape == (3,) else (target[:3, 3], target[:3, :3])
        return np.concatenate([[joint_weight], pos, R.ravel(order="F")])

    def evaluate(self, x: np.ndarray, p: np.ndarray) -> tuple[float, float]:
        """(objective, worst constraint violation) at x."""
        f, g = self.oracle(x, p)
        g = np.asarray(g).ravel()
        viol = np.max(np.maximum(self.lbg - g, g - self.ubg), initial=0.0)
        return float(f), float(viol)

    def solve(self, lb: np.ndarray, ub: np.ndarray, p: np.ndarray, x0: np.ndarray):
        """Solve from x0; returns (x, bound multipliers (size,), record). Raises
        :class:`InfeasibleProblem` or :class:`NotConverged` with IPOPT's return status."""
        start = time.perf_counter()
        res = self.solver(x0=np.clip(x0, lb, ub), p=p, lbx=lb, ubx=ub, lbg=self.lbg, ubg=self.ubg)
        elapsed = time.perf_counter() - start
        stats = self.solver.stats()
        status = stats["return_status"]
        x = np.asarray(res["x"]).ravel()
        if status in _INFEASIBLE:
            raise InfeasibleProblem(
                f"IPOPT found no feasible trajectory ({status}): the target, limits and bounds "
                "cannot all hold (at least near the guess); lengthen the duration or relax the bounds",
                status=status,
                solver="ipopt",
            )
        _, viol = self.evaluate(x, p)
        bound_viol = float(np.max(np.maximum(lb - x, x - ub)))
        if status not in _SUCCESS or viol > 1e-6 or bound_viol > 1e-6:
            raise NotConverged(
                f"IPOPT did not converge ({status}, {stats['iter_count']} iterations, constraint "
                f"violation {max(viol, bound_viol):.2e}); try a seed, more knots or looser bounds",
                status=status,
                solver="ipopt",
            )
        record = {
            "solver": "ipopt",
            "status": status,
            "iterations": int(stats["iter_count"]),
            "solve_time": elapsed,
        }
        return x, np.asarray(res["lam_x"]).ravel(), record


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def hand_nlp(arm, layout: Layout, cost: str, terminal: str) -> tuple[HandNLP, float]:
    """The cached solver for (arm, K, cost, terminal), and the time [s] spent building it
    now (0 when cached)."""
    per_arm = _CACHE.setdefault(arm, {})
    key = (layout.knots, cost, terminal)
    if key in per_arm:
        return per_arm[key], 0.0
    start = time.perf_counter()
    per_arm[key] = HandNLP(arm, layout, cost, terminal)
    return per_arm[key], time.perf_counter() - start
