"""The joint cost through hand via points, reduced onto the configurations at the via points.

With the joint cost, a motion through the configurations z_1 … z_m at the normalized times
s_1 < … < s_m, at rest at both ends and ending at z_e, has its smallest normalized cost where
no inequality binds in closed form. Per joint j the jerks u_j (K − 1,) minimize h_s ‖u_j‖²
subject to the equality rows A u_j = c_j of the propagation from rest
(:func:`planner.trajopt.qp.propagation`): the end q(1) − q0 = z_e − q0, q'(1) = q''(1) = 0,
and per via point q(s_v) − q0 = z_v − q0 (and q'(s_v) = q''(s_v) = 0 at a stop), so

    u_j = Aᵀ (A Aᵀ)⁻¹ c_j,     c_j = S y_j,     y_j = (q0_j, z_1j, …, z_mj, z_ej)

and the cost is the quadratic form

    V(Z) = Σ_j y_jᵀ M y_j,     M = h_s Sᵀ (A Aᵀ)⁻¹ S      ((m + 2) × (m + 2), :class:`ReducedCost`).

The hand rows of a via point (:mod:`planner.trajopt.nlp`) and of a hand target involve z_v and
z_e only, so the motion's problem is the small NLP

    minimize_Z  tr(Yᵀ M Y)    (Y = [q0, z_1, …, z_m, z_e]ᵀ)
    subject to  the hand rows of every hand via point on its z_v, the target rows on z_e,
                |z_v − q_v| ≤ tol for a configuration via point (z_e = q_goal for a fixed end)

of (m + 1) n variables (35 + 7 for ARMAR and 5 via points, where the whole NLP has ~1 400),
solved by IPOPT (:class:`ReducedNLP`; M, q0 and the targets are parameters, so one solver
serves every time), or, from the last solve of a time search, by Newton's method on that
solve's active set (:meth:`ReducedNLP.newton`: 1–6 steps where IPOPT restarts its barrier).
The joint limits are not rows of it: the configurations and the motion are checked against
them afterwards. The gradient of V in the times at fixed Z (:meth:`ReducedCost.gradient`)
is the envelope gradient of the free-time search, and its Hessian

    d²V*/ds² = ∂²V/∂s² + ∂²V/∂s∂Z dZ*/ds     (:func:`time_hessian`)

(∂²V/∂s² in closed form, :meth:`ReducedCost.hessian`; dZ*/ds from the KKT system of the small
NLP on its active set, :meth:`ReducedNLP.kkt_matrix`) its Newton step
(:func:`planner.trajopt.via.search`: 5–6 solves for 5 free via points instead of 15–20);
dZ*/ds also predicts the next solve's start, Z* + dZ*/ds Δs. Passing Z to the joint QP as
configuration via points gives the transcription's variables; when every joint of that QP is on its KKT fast
path (no inequality row binds: :func:`planner.trajopt.qp.solve_joint_qp`), the pair is a KKT
point of the whole transcription NLP (the QP's conditions in x, the small NLP's in Z), which
:func:`planner.trajopt.min_jerk` then returns; otherwise it solves the whole NLP.
"""

from __future__ import annotations

import time
import weakref

import numpy as np

from planner._silence import silenced
from planner.errors import InfeasibleProblem, NotConverged
from planner.trajopt.nlp import (
    _INFEASIBLE,
    _IPOPT,
    _SUCCESS,
    _TARGET_SIZE,
    _WARM,
    _nlpsol,
    _terminal_function,
    _via_hand_function,
)
from planner.trajopt.qp import propagation
from planner.trajopt.transcription import Layout
from planner.trajopt.via import locate, weights

__all__ = ["ReducedCost", "ReducedNLP", "reduced_nlp", "time_hessian"]


#: The shortest step of Newton's line search (:meth:`ReducedNLP.newton`): below it the run
#: stops (converged within rounding, else failed: IPOPT solves instead). Measured on the
#: toleranced poses of benchmarks/trajopt.py: a run on a wrong active set stalls with 20
#: halvings per step down to 1e-6, ~25 ms before IPOPT took over.
_MIN_STEP = 1e-3


class ReducedCost:
    """The reduced cost V(Y) = Σ_j y_jᵀ M y_j at the normalized via times s, and its gradient in s.

    ``stops`` (m,) whether each via point is a stop, ``s`` (m,) their normalized times (module
    docstring). (A Aᵀ)⁻¹ through the QR factorization of (D A)ᵀ, D scaling every row of A to
    unit norm (their scales differ by powers of h_s). ``M`` ((m + 2) × (m + 2)) is None when R
    is singular to 1e-12 of its largest pivot (two via points on the same time, say).
    """

    def __init__(self, layout: Layout, stops, s):
        Gq, Gv, Ga = propagation(layout.knots)
        N, m = layout.intervals, len(s)
        self.h, self.m = layout.h, m
        rows, rates, S = [Gq[-1], Gv[-1], Ga[-1]], [np.zeros(N)] * 3, [np.zeros(m + 2) for _ in range(3)]
        curvatures = [np.zeros(N)] * 3
        S[0][0], S[0][-1] = -1.0, 1.0
        owner = [-1, -1, -1]
        for i, (stop, si) in enumerate(zip(stops, s, strict=True)):
            k, tau = locate(float(si), N)
            e = np.zeros(N)
            e[k] = 1.0
            for order in (0, 1, 2) if stop else (0,):
                for out, r in ((rows, order), (rates, order + 1), (curvatures, order + 2)):
                    w = weights(tau, r)
                    out.append(w[0] * Gq[k] + w[1] * Gv[k] + w[2] * Ga[k] + w[3] * e)
                row = np.zeros(m + 2)
                if order == 0:
                    row[0], row[i + 1] = -1.0, 1.0
                S.append(row)
                owner.append(i)
        self.A, self.rates, self.S, self.owner = np.array(rows), np.array(rates), np.array(S), np.array(owner)
        self.curvatures = np.array(curvatures)
        self.d = 1.0 / np.linalg.norm(self.A, axis=1)
        _, self.R = np.linalg.qr((self.A * self.d[:, None]).T)
        pivots = np.abs(np.diag(self.R))
        self.M = self.B = None
        if pivots.min() > 1e-12 * pivots.max():
            self.B = np.linalg.solve(self.R.T, self.S * self.d[:, None])  # R⁻ᵀ D S: M = h Bᵀ B
            self.M = self.h * (self.B.T @ self.B)

    def value(self, Y: np.ndarray) -> float:
        """Return V = h_s ‖B Y‖²_F at Y ((m + 2, n) as in :meth:`gradient`), B = R⁻ᵀ D S.

        The same as Σ_j y_jᵀ M y_j without its cancellation (M has the null vector 1: a
        common shift of q0 and every z changes nothing).
        """
        assert self.B is not None  # callers check M first
        return float(self.h * np.sum((self.B @ Y) ** 2))

    def gradient(self, Y: np.ndarray) -> np.ndarray:
        """Return ∂V/∂s (m,) at Y ((m + 2, n): q0, z_1 … z_m, z_e as rows), the configurations held.

        With w_j = (A Aᵀ)⁻¹ S y_j and the optimal jerks u_j = Aᵀ w_j, ∂V/∂s_v =
        −2 h_s Σ_j Σ_r w_jr (∂a_r/∂s) u_j over the rows r of via point v, ∂a_r/∂s u_j the next
        derivative of joint j's cubic at s_v (the QP's envelope gradient with its multipliers
        −2 h_s w, :func:`planner.trajopt.min_jerk`).
        """
        W = self._P() @ Y
        D = self.rates @ (self.A.T @ W)
        terms = -2.0 * self.h * np.sum(W * D, axis=1)
        return np.array([terms[self.owner == i].sum() for i in range(self.m)])

    def _inverse(self, X: np.ndarray) -> np.ndarray:
        """Return (A Aᵀ)⁻¹ X = D R⁻¹ R⁻ᵀ D X (rows × ...)."""
        return self.d[:, None] * np.linalg.solve(self.R, np.linalg.solve(self.R.T, self.d[:, None] * X))

    def hessian(self, Y: np.ndarray, free) -> np.ndarray:
        """Return ∂²V/∂s² (m, m) at Y ((m + 2, n) as in :meth:`gradient`), Y held, over the free times.

        With G = A Aᵀ, W = G⁻¹ S Y, U = Aᵀ W (the optimal jerks), Ȧ_k = ∂A/∂s_k (the rows of via
        point k: the next derivative of the cubic) and Ä_k (the one after):

            ∂W/∂s_k = −G⁻¹ (Ȧ_k U + A Ȧ_kᵀ W),   ∂U/∂s_k = Ȧ_kᵀ W + Aᵀ ∂W/∂s_k,
            ∂²V/∂s_i∂s_k = −2 h_s (⟨∂W/∂s_k, Ȧ_i U⟩ + ⟨W, Ȧ_i ∂U/∂s_k⟩ + δ_ik ⟨W, Ä_i U⟩)

        (⟨·,·⟩ the sum of the elementwise product), the derivative of :meth:`gradient`'s
        −2 h_s ⟨W, Ȧ_i U⟩. ``free`` (m,) the mask of free times: the other rows and columns are 0.
        """
        G_inv = self._inverse(np.eye(self.A.shape[0]))
        W = G_inv @ (self.S @ Y)
        U = self.A.T @ W
        RU = self.rates @ U
        mask = np.asarray(free, dtype=bool)
        owners = self.owner[:, None] == np.arange(self.m)[None, :]  # (rows, m)
        H = np.zeros((self.m, self.m))
        for k in np.flatnonzero(mask):
            mine = owners[:, k : k + 1]
            lifted = self.rates.T @ np.where(mine, W, 0.0)  # Ȧ_kᵀ W
            dW = -G_inv @ (np.where(mine, RU, 0.0) + self.A @ lifted)
            dU = lifted + self.A.T @ dW
            per_row = np.sum(dW * RU + W * (self.rates @ dU), axis=1)
            per_row += np.where(mine[:, 0], np.sum(W * (self.curvatures @ U), axis=1), 0.0)
            H[:, k] = per_row @ owners
        H = -2.0 * self.h * np.where(np.outer(mask, mask), H, 0.0)
        return (H + H.T) / 2.0

    def _P(self) -> np.ndarray:
        """Return P = D R⁻¹ R⁻ᵀ D S = (A Aᵀ)⁻¹ S (rows × (m + 2)): the weights W = P Y of :meth:`gradient`."""
        return self._inverse(self.S)

    def gradient_jacobian(self, Y: np.ndarray) -> np.ndarray:
        """Return ∂(∂V/∂s_v)/∂Y (m, m + 2, n) at Y, the times held: the derivative of :meth:`gradient`.

        With W = P Y and D = G W (G = (∂A/∂s) Aᵀ, P of :meth:`_P`), row r's term −2 h_s Σ_j
        W_rj D_rj is bilinear in Y: its derivative in Y_kj is −2 h_s (P_rk D_rj + (G P)_rk W_rj).
        """
        P = self._P()
        GP = self.rates @ (self.A.T @ P)
        W, D = P @ Y, GP @ Y
        terms = -2.0 * self.h * (P[:, :, None] * D[:, None, :] + GP[:, :, None] * W[:, None, :])
        return np.array([terms[self.owner == i].sum(axis=0) for i in range(self.m)])


def _targets(vias) -> np.ndarray:
    """Return the hand via points' target parameters in order: position (3), or position and vec(R) (12)."""
    out = []
    for v in vias:
        if v.kind == "position":
            out.append(v.value)
        elif v.kind == "pose":
            out.append(np.r_[v.value[:3, 3], v.value[:3, :3].ravel(order="F")])
    return np.concatenate(out) if out else np.zeros(0)


class ReducedNLP:
    """IPOPT on the reduced problem of one arm, via signatures and terminal kind (module docstring).

    Variables Z = [z_1, …, z_m, z_e] (n (m + 1), column-major); parameters [vec(M), q0,
    the hand targets (:func:`_targets`), the end target's 13 of
    :meth:`planner.trajopt.nlp.HandNLP.parameters`].
    """

    def __init__(self, arm, signatures: tuple, terminal: str):
        import casadi as ca

        n, m = arm.n, len(signatures)
        self.n, self.m, self.signatures, self.terminal = n, m, signatures, terminal
        Z = ca.SX.sym("Z", n, m + 1)
        M = ca.SX.sym("M", m + 2, m + 2)
        q0 = ca.SX.sym("q0", n)
        pv = ca.SX.sym("pv", sum(_TARGET_SIZE[sig[0]] for sig in signatures))
        pe = ca.SX.sym("pe", 13)
        Y = ca.horzcat(q0, Z)
        f = ca.sum1(ca.sum2(Y * ca.mtimes(Y, M)))  # tr(Y M Yᵀ) = Σ_j y_jᵀ M y_j
        g, self.lbg, self.ubg, self._tol = [], [], [], []
        offset, row = 0, 0
        for i, sig in enumerate(signatures):
            if sig[0] == "q":
                continue
            fn, _, lo, hi = _via_hand_function(arm, sig)
            size = _TARGET_SIZE[sig[0]]
            g.append(fn(Z[:, i], pv[offset : offset + size]))
            offset += size
            self.lbg += [-np.inf if v is None else v for v in lo]
            self.ubg += [np.inf if v is None else v for v in hi]
            self._tol += [
                (i, row + r, lo[r] is None) for r in range(len(lo)) if lo[r] is None or hi[r] is None
            ]
            row += len(lo)
        if terminal in ("position", "pose"):
            end = _terminal_function(arm, terminal)
            g.append(end(Z[:, m], pe))
            size = end.size1_out(0)
            self.lbg += [0.0] * size
            self.ubg += [0.0] * 3 if terminal == "position" else [0.0] * 6 + [np.inf]
        x, p, G = ca.vec(Z), ca.vertcat(ca.vec(M), q0, pv, pe), ca.vertcat(*g)
        self._problem = {"x": x, "p": p, "f": f, "g": G}
        self.solver, self._warm_solver = _nlpsol(self._problem, dict(_IPOPT)), None
        lam = ca.SX.sym("lam", G.numel())
        lagrangian = f + ca.dot(lam, G)
        H = ca.hessian(lagrangian, x)[0]
        parts = [f, ca.gradient(f, x), G, ca.vec(ca.densify(ca.jacobian(G, x))), ca.vec(ca.densify(H))]
        self.kkt = ca.Function("reduced_kkt", [x, p, lam], [ca.vertcat(*parts)])
        # CasADi's buffer interface: the function reads and writes these arrays (no conversions)
        self._args = [np.zeros(x.numel()), np.zeros(p.numel()), np.zeros(lam.numel())]
        self._out = np.zeros(self.kkt.numel_out(0))
        buffer, self._evaluate = self.kkt.buffer()
        # (casadi.pyi wants a byte size too; the binding takes the buffer alone and reads its size)
        for i, arg in enumerate(self._args):
            buffer.set_arg(i, memoryview(arg))  # type: ignore[call-arg, arg-type]
        buffer.set_res(0, memoryview(self._out))  # type: ignore[call-arg, arg-type]
        self._buffer = buffer  # kept alive: it holds the bindings _evaluate uses

    def _derivatives(self, x, p, lam):
        """Return f, ∇f (size,), g (rows,), J (rows, size), ∇²(f + λᵀg) (size, size) at x (one call)."""
        size, rows = x.size, lam.size
        for arg, value in zip(self._args, (x, p, lam), strict=True):
            arg[:] = value
        self._evaluate()
        out = self._out.copy()
        cuts = np.cumsum([1, size, rows, rows * size])
        f, gf, g, J, H = np.split(out, cuts)
        return f[0], gf, g, J.reshape(size, rows).T, H.reshape(size, size)

    def newton(self, x, p, bounds, row_bounds, multipliers, *, max_iter: int = 15):
        """Solve the reduced NLP by Newton's method on its KKT conditions: (x, λ_x, λ_g, iterations) or None.

        From a previous solve's x and multipliers = (λ_x, λ_g) (within a time search: a nearby
        optimum), on an active set: first that solve's, the rows with lbg = ubg or a multiplier
        beyond 1e-6 of the largest (at the bound its sign names: > 0 upper) as equalities, and
        the variables with lb = ub or such a bound multiplier held at that bound; the others
        left out (:meth:`_newton_on`). At its solution, a left-out row or variable beyond its
        bound joins the set at that bound and an active one whose multiplier pulls instead of
        pushing leaves it, and Newton runs again (at most 4 sets). Returns when the solution
        satisfies every left-out bound strictly and every active multiplier has its sign; None
        otherwise, or when a run fails (:meth:`solve` then runs IPOPT).
        """
        (lb, ub), (lbg, ubg) = bounds, row_bounds
        fixed, at_x = _active(lb, ub, multipliers[0])
        eq, target = _active(lbg, ubg, multipliers[1])
        x = np.where(fixed, at_x, np.asarray(x, dtype=float))
        lam = np.where(eq, np.asarray(multipliers[1], dtype=float), 0.0)
        total = 0
        for _ in range(4):
            out = self._newton_on(x, p, lam, (fixed, at_x), (eq, target), max_iter=max_iter)
            if out is None:
                return None
            x, lam, g, J, gf, iterations = out
            total += iterations
            lam_x = np.zeros(x.size)
            lam_x[fixed] = -(gf + J.T @ lam)[fixed]
            changed = False
            for value, mult, active, at, low, high in (
                (x, lam_x, fixed, at_x, lb, ub),
                (g, lam, eq, target, lbg, ubg),
            ):
                one_sided = active & (low != high)
                pulls = one_sided & np.where(at == high, mult < 0.0, mult > 0.0)
                below, above = ~active & (value <= low), ~active & (value >= high)
                if pulls.any() or below.any() or above.any():
                    changed = True
                    active[pulls], at[pulls], mult[pulls] = False, np.nan, 0.0
                    active[below], at[below] = True, low[below]
                    active[above], at[above] = True, high[above]
            if not changed:
                return x, lam_x, lam, total
            x = np.where(fixed, at_x, x)
        return None

    def _newton_on(self, x, p, lam, variables, rows, *, max_iter: int):
        """Run Newton's method on one active set: (x, λ_g, g, J, ∇f, iterations) or None.

        ``variables`` = (held, value) and ``rows`` = (active, value): the variables held at a
        value and the rows that are equalities at one (:meth:`newton`). Each step solves the
        KKT system [H Jᵀ; J 0] of the Lagrangian f + λᵀg on the free variables and active rows
        (exact Hessian, H + δI while the reduced Hessian on the null space of J is not positive
        definite: towards a minimum), with a backtracking line search on the residual
        ‖∇f + Jᵀλ‖² / s² + ‖c‖² (s = max(1, ‖∇f‖∞)). Converged when ‖c‖∞ ≤ 1e-12 and
        ‖∇f + Jᵀλ‖∞ ≤ 1e-11 s on the free variables (the gradient in the times at fixed Z is
        first-order in Z's error), or within 100 times that where the line search stalls at
        rounding, and the reduced Hessian is positive definite there (a strict local minimum);
        None when that takes more than ``max_iter`` steps, a step fails or the point is not
        such a minimum.
        """
        (fixed, _), (eq, target) = variables, rows
        free = ~fixed
        n_free = int(free.sum())
        if int(eq.sum()) > n_free:
            return None

        def residual(x, lam):
            f, gf, g, J, H = self._derivatives(x, p, lam)
            scale = max(1.0, float(np.max(np.abs(gf[free]), initial=0.0)))
            grad, c = gf[free] + J[np.ix_(eq, free)].T @ lam[eq], g[eq] - target[eq]
            return (grad, c, scale, g, J, H, gf), float(grad @ grad) / scale**2 + float(c @ c)

        def converged(state, slack: float) -> bool:
            grad, c, scale = state[:3]
            return bool(
                np.max(np.abs(c), initial=0.0) <= 1e-12 * slack
                and np.max(np.abs(grad), initial=0.0) <= 1e-11 * slack * scale
            )

        lam = np.where(eq, lam, 0.0)
        state, r = residual(x, lam)
        for iterations in range(max_iter + 1):
            grad, c, scale, g, J, H, gf = state
            if converged(state, 1.0):
                break
            if iterations == max_iter:
                return None
            step = self._kkt_step(H[np.ix_(free, free)], J[np.ix_(eq, free)], grad, c)
            if step is None:
                return None
            alpha = 1.0
            while True:
                trial_x, trial_lam = x.copy(), lam.copy()
                trial_x[free] += alpha * step[:n_free]
                trial_lam[eq] += alpha * step[n_free:]
                trial, r_trial = residual(trial_x, trial_lam)
                if r_trial <= (1.0 - 1e-4 * alpha) * r:
                    break
                alpha *= 0.5
                if alpha < _MIN_STEP:
                    break
            if alpha < _MIN_STEP:
                if converged(state, 100.0):
                    break
                return None
            x, lam, state, r = trial_x, trial_lam, trial, r_trial
        curvature = self._curvature(H[np.ix_(free, free)], J[np.ix_(eq, free)])
        if curvature is None or curvature <= 1e-10:  # not a strict local minimum: IPOPT decides
            return None
        return x, lam, g, J, gf, iterations

    @staticmethod
    def _curvature(H, J) -> float | None:
        """Return the lowest eigenvalue of the reduced Hessian Nᵀ H N over 1 + max|H| (N: null space of J).

        None when J is rank-deficient (to 1e-10 of its largest singular value).
        """
        n_eq = J.shape[0]
        _, sigma, Vt = np.linalg.svd(J)
        if n_eq and sigma[-1] <= 1e-10 * sigma[0]:
            return None
        N = Vt[n_eq:].T
        lowest = float(np.min(np.linalg.eigvalsh(N.T @ H @ N), initial=np.inf))
        return lowest / (1.0 + float(np.max(np.abs(H), initial=0.0)))

    @classmethod
    def _kkt_step(cls, H, J, grad, c):
        """Return the Newton step [dx; dλ] of the KKT system, or None when J is rank-deficient.

        With H + δI: δ = 0 when the reduced Hessian on the null space of J is positive definite
        (beyond 1e-10 of H's scale), else the shift that lifts its lowest eigenvalue to 1e-8 of
        that scale, so that the step heads for a minimum, not a saddle.
        """
        n_free, n_eq = H.shape[0], J.shape[0]
        lowest = cls._curvature(H, J)
        if lowest is None:
            return None
        scale = 1.0 + float(np.max(np.abs(H), initial=0.0))
        delta = 0.0 if lowest > 1e-10 else (1e-8 - lowest) * scale
        K = np.block([[H + delta * np.eye(n_free), J.T], [J, np.zeros((n_eq, n_eq))]])
        return np.linalg.solve(K, -np.r_[grad, c])

    def kkt_matrix(self, x, p, bounds, row_bounds, multipliers) -> tuple[np.ndarray, np.ndarray]:
        """Return (free, K): the KKT matrix K = [H Jᵀ; J 0] at a solution x on its active set.

        The active set from the multipliers (λ_x, λ_g) as :meth:`newton` takes it
        (:func:`_active`); ``free`` (size,) the variables not held at a bound, H the Hessian of
        f + λᵀg on them, J the active rows' Jacobian on them. K [dx; dλ] = [−∂(∇f)/∂θ; 0] gives
        the solution's derivative dx/dθ in a parameter θ of the cost only (:func:`time_hessian`).
        """
        (lb, ub), (lbg, ubg) = bounds, row_bounds
        fixed, _ = _active(lb, ub, multipliers[0])
        eq, _ = _active(lbg, ubg, multipliers[1])
        lam = np.where(eq, np.asarray(multipliers[1], dtype=float), 0.0)
        _, _, _, J, H = self._derivatives(np.asarray(x, dtype=float), p, lam)
        free = ~fixed
        H, J = H[np.ix_(free, free)], J[np.ix_(eq, free)]
        K = np.block([[H, J.T], [J, np.zeros((J.shape[0], J.shape[0]))]])
        return free, K

    def solve(self, M, q0, vias, end_target, Z0, *, q_goal=None, multipliers=None, kkt: bool = False):
        """Solve from Z0 (n, m + 1): returns (Z (n, m + 1), (λ_x, λ_g), record).

        ``vias`` the :class:`~planner.trajopt.via.Via` points of the signatures (their
        tolerances set the hand rows' bounds, a configuration's value ± tol its z bounds),
        ``end_target`` the 13 end parameters, ``q_goal`` the fixed end (kind "q"),
        ``multipliers`` a previous solve's (λ_x, λ_g) (IPOPT then starts from them too).
        With ``kkt``, the record's ``kkt`` is :meth:`kkt_matrix` at the solution.
        Raises :class:`InfeasibleProblem` or :class:`NotConverged` with IPOPT's status.
        """
        n, m = self.n, self.m
        lb, ub = np.full((n, m + 1), -np.inf), np.full((n, m + 1), np.inf)
        for i, v in enumerate(vias):
            if v.kind == "q":
                lb[:, i], ub[:, i] = v.value - v.tol, v.value + v.tol
        if q_goal is not None:
            lb[:, m] = ub[:, m] = q_goal
        lbg, ubg = np.array(self.lbg, dtype=float), np.array(self.ubg, dtype=float)
        for i, r, lower in self._tol:
            if lower:
                lbg[r] = 1.0 + 2.0 * np.cos(vias[i].rot_tol)
            else:
                ubg[r] = vias[i].tol ** 2
        lb, ub = lb.ravel(order="F"), ub.ravel(order="F")
        p = np.r_[np.ravel(M, order="F"), q0, _targets(vias), end_target]
        args = dict(x0=np.clip(np.ravel(Z0, order="F"), lb, ub), p=p, lbx=lb, ubx=ub, lbg=lbg, ubg=ubg)
        start = time.perf_counter()
        # Newton from a previous solve's point and multipliers (within a time search); cold
        # starts go to IPOPT, whose barrier globalization Newton's line search lacks
        newton = (
            None if multipliers is None else self.newton(args["x0"], p, (lb, ub), (lbg, ubg), multipliers)
        )
        if newton is not None:
            x, lam_x, lam_g, iterations = newton
            Z = x.reshape(m + 1, n).T
            record = {"status": "newton", "iterations": iterations, "solve_time": time.perf_counter() - start}
            if kkt:
                record["kkt"] = self.kkt_matrix(x, p, (lb, ub), (lbg, ubg), (lam_x, lam_g))
            return Z, (lam_x, lam_g), record
        solver = self.solver
        if multipliers is not None:  # IPOPT from them too (the warm-start options)
            if self._warm_solver is None:
                self._warm_solver = _nlpsol(self._problem, {**_IPOPT, **_WARM})
            solver = self._warm_solver
            args.update(lam_x0=multipliers[0], lam_g0=multipliers[1])
        with silenced():
            res = solver(**args)
        elapsed = time.perf_counter() - start
        stats = solver.stats()
        status = stats["return_status"]
        if status in _INFEASIBLE:
            raise InfeasibleProblem(
                f"IPOPT found no via configurations ({status}): the via points and the target "
                "cannot all be reached (at least near the guess)",
                status=status,
                solver="ipopt",
            )
        if status not in _SUCCESS:
            raise NotConverged(
                f"IPOPT did not solve the reduced via problem ({status})", status=status, solver="ipopt"
            )
        Z = np.asarray(res["x"]).ravel().reshape(m + 1, n).T
        lam = (np.asarray(res["lam_x"]).ravel(), np.asarray(res["lam_g"]).ravel())
        record = {"status": status, "iterations": int(stats["iter_count"]), "solve_time": elapsed}
        if kkt:
            record["kkt"] = self.kkt_matrix(np.asarray(res["x"]).ravel(), p, (lb, ub), (lbg, ubg), lam)
        return Z, lam, record


def time_hessian(layout: Layout, stops, s, Y: np.ndarray, kkt, free) -> tuple[np.ndarray, np.ndarray]:
    """Return (d²V*/ds² (m, m), dZ*/ds (n (m + 1), m)) of the reduced optimum at the normalized times s.

    V*(s) = V(s, Z*(s)), Z* the solution of the reduced NLP; dZ*/ds in the NLP's variable
    order x = vec(Z) (column-major), 0 for the variables held at a bound.

    Its gradient is ∂V/∂s at Z* (the rows do not depend on s: envelope theorem), so

        d²V*/ds² = ∂²V/∂s² + ∂²V/∂s∂Z dZ*/ds,    K [dZ*/ds; dλ/ds] = [−∂²V/∂Z∂s; 0]

    with ∂²V/∂s² of :meth:`ReducedCost.hessian`, ∂²V/∂s∂Z of
    :meth:`ReducedCost.gradient_jacobian`, and K = (free, KKT matrix) of
    :meth:`ReducedNLP.kkt_matrix` at the solve. ``Y`` (m + 2, n) = [q0, Z*ᵀ], ``free`` (m,)
    the mask of free times: the rows and columns of the others are 0. The Newton step of the
    free-time search (:func:`planner.trajopt.via.search`) uses it; an error in it changes the
    number of solves, not the times found (the gradient is exact). Raises numpy's LinAlgError
    when K is singular. dZ*/ds is the tangent that predicts the next solve's start in the
    search (Z* + dZ*/ds Δs).
    """
    s = np.asarray(s, dtype=float)
    m = s.size
    cost = ReducedCost(layout, stops, s)
    H = cost.hessian(Y, free)
    mask = np.asarray(free, dtype=bool)
    in_x, K = kkt
    VsZ = cost.gradient_jacobian(Y)[:, 1:, :].reshape(m, -1)[:, in_x]  # x = vec(Z), column-major
    rhs = np.zeros((K.shape[0], m))
    rhs[: VsZ.shape[1]] = -VsZ.T
    dZ = np.linalg.solve(K, rhs)[: VsZ.shape[1]]
    H += np.where(np.outer(mask, mask), VsZ @ dZ, 0.0)
    tangent = np.zeros((in_x.size, m))
    tangent[in_x] = np.where(mask[None, :], dZ, 0.0)
    return (H + H.T) / 2.0, tangent


def _active(low: np.ndarray, high: np.ndarray, multipliers) -> tuple[np.ndarray, np.ndarray]:
    """Return (active, value): the entries held at a bound, and that bound (NaN elsewhere).

    Equal bounds, or a multiplier beyond 1e-6 of the largest in magnitude at the bound its sign
    names (> 0 the upper one, < 0 the lower one; IPOPT's convention), when that bound is finite.
    """
    mult = np.asarray(multipliers, dtype=float)
    tiny = 1e-6 * max(1.0, float(np.max(np.abs(mult), initial=0.0)))
    upper, lower = (mult > tiny) & np.isfinite(high), (mult < -tiny) & np.isfinite(low)
    active = (low == high) | upper | lower
    value = np.where(low == high, low, np.where(upper, high, np.where(lower, low, np.nan)))
    return active, value


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def reduced_nlp(arm, signatures: tuple, terminal: str) -> tuple[ReducedNLP, float]:
    """Return the cached :class:`ReducedNLP` of (arm, via signatures, terminal) and its build time [s] now."""
    per_arm = _CACHE.setdefault(arm, {})
    key = (tuple(tuple(sig) for sig in signatures), terminal)
    if key in per_arm:
        return per_arm[key], 0.0
    start = time.perf_counter()
    per_arm[key] = ReducedNLP(arm, key[0], terminal)
    return per_arm[key], time.perf_counter() - start
