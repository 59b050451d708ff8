"""The collision-free hand-jerk optimum of a reach, and the optimality gap of a motion among obstacles.

    gap = J(traj) / J(opt) − 1,    J = ∫₀ᵀ ‖x⃛‖² dt    (the rule of :mod:`planner.trajopt.gap`)

where opt is the rest-to-rest motion with the same
start q_0, the same duration T and the same final hand position x_T as a collision-free seed (a
controller's rollout), of least hand squared jerk, within the joint limits (and the arm's
velocity limits), its proxy clearance held at samples and its exact clearance certified over the
whole motion. The transcription is that of :mod:`planner.planning.optimize` (normalized time
s = t/T, K knots, a constant jerk u_k per interval, condensed onto the jerks U (N = K − 1, n)
from rest at q_0), and the cost that of :func:`planner.trajopt.min_jerk` with ``cost="hand"``:

    minimize    Σ_k Σ_{i=1,2} (h/2) ‖x'''(s_k + τ_i)‖² + w h Σ_k ‖u_k‖²    (T⁵ ∫ ‖x⃛‖² + w ‖q⃛‖² dt)
    subject to  p(q(1)) = x_T,  q'(1) = q''(1) = 0                         (the hand there, at rest)
                lower ≤ q ≤ upper at every knot and Bézier point          (the limits at every s)
                |q'| ≤ v_max T at every knot and velocity midpoint       (where the arm has v_max)
                d_p(q(s_m)) ≥ b_{m,p}                                    (proxy clearance at samples)

with the 2-point Gauss rule τ_i = h (1/2 ∓ √3/6) and x''' the exact third derivative of the hand
position along the cubic (``planner.trajopt.nlp``'s Taylor-mode chain), w [m²/rad²] the joint
regularization, b_{m,p} = min(c, d_p(seed) − slack) as :class:`~planner.planning.optimize.ClearanceQP`
sets it from the seed (which is feasible for it).

Each iteration solves, by DAQP, the Gauss–Newton model of the cost (the residuals x''' and the
end position linearized at the current U) with the exact linear rows, the clearance rows of
the near pairs linearized through their exact Jacobians, and a trust region on the sample
positions. A step is kept when every clearance row holds with the true distances and the ℓ₁
merit f + ρ ‖p(q(1)) − x_T‖₁ decreases (ρ ≥ twice the end rows' multipliers); the trust region
doubles when the model held and shrinks when it did not. Each trial step is corrected back onto
the end (two Gauss–Newton steps of p(q(1)) = x_T in the null space of the rest rows): without it
the end error of second order in the step would hold the merit back (the Maratos effect) and
the SQP would crawl. It stops when the model's decrease is
below 10⁻⁶ of the cost and the end is met to 1e-9 m. The result is certified on the exact
model (:meth:`~planner.collision.model.CollisionModel.certify`); where the certificate fails,
rows are added about that time with their clearance raised, and the solve continues (at most
``cuts`` times). A motion that is not certified, or not converged, is never returned.

The gap's J uses the rule of :func:`~planner.trajopt.gap.optimality_gap` (start padded with
rest, end not padded, kicks excluded), on the controller's samples for both motions. With no
obstacle near the motion it is that gap (the same problem; IPOPT there, this SQP here). It
measures what the controller's motion costs in jerk, whatever its cause: a controller whose
collision rows change its velocity abruptly when they engage pays ≈ ‖Δẋ‖²/dt³ for each such
jump, so its gap grows as dt shrinks where a smooth controller's converges.
"""

from __future__ import annotations

import time
import weakref

import numpy as np

from planner._checks import (
    MAX_DURATION,
    MAX_KNOTS,
    MAX_LENGTH,
    MAX_WEIGHT,
    MIN_DURATION,
    MIN_WEIGHT,
    check_count,
    check_instance,
    check_number,
    check_positive,
)
from planner._silence import silenced
from planner.errors import InvalidInput, NotConverged
from planner.planning import optimize as _optimize  # a module: planning.optimize imports this package
from planner.results import GapResult, OptimumInfo
from planner.trajectory import Trajectory
from planner.trajopt.gap import controller_motion, gap_result
from planner.trajopt.qp import propagation
from planner.trajopt.transcription import LIMIT_MARGIN, RATE_MARGIN, Layout, Solution

__all__ = ["collision_gap", "collision_optimum", "HandClearanceQP"]

_GAUSS = (0.5 - np.sqrt(3.0) / 6.0, 0.5 + np.sqrt(3.0) / 6.0)
_INF = 1e30  # what DAQP reads as an infinite bound
#: [m] Pairs within this of their bound at some sample are evaluated during a solve.
_CANDIDATE = 0.15
#: The hand-jerk residual functions of each live arm.
_RESIDUALS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _residual_function(arm):
    """CasADi (q, q', q'', u) → (x''' (3,), ∂x'''/∂(q, q', q'', u) (3, 4n)), cached per arm."""
    fn = _RESIDUALS.get(arm)
    if fn is None:
        import casadi as ca

        from planner.trajopt.nlp import _hand_jerk_function

        n = arm.n
        y = ca.SX.sym("y", 4 * n)
        r = _hand_jerk_function(arm)(y[:n], y[n : 2 * n], y[2 * n : 3 * n], y[3 * n :])
        fn = ca.Function("hand_jerk_and_jacobian", [y], [r, ca.jacobian(r, y)])
        _RESIDUALS[arm] = fn
    return fn


def _bases(knots: int, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (B_q, B_v, B_a, B_u), each (M, N): q(s) − q_0, q'(s), q''(s), q'''(s) = B · U."""
    Gq, Gv, Ga = propagation(knots)
    N = knots - 1
    h = 1.0 / N
    k = np.clip(np.floor(s / h + 1e-12).astype(np.int64), 0, N - 1)
    tau = (s - k * h)[:, None]
    E = np.zeros((s.shape[0], N))
    E[np.arange(s.shape[0]), k] = 1.0
    Bq = Gq[k] + tau * Gv[k] + tau**2 / 2 * Ga[k] + tau**3 / 6 * E
    Bv = Gv[k] + tau * Ga[k] + tau**2 / 2 * E
    Ba = Ga[k] + tau * E
    return Bq, Bv, Ba, E


def _kron(B: np.ndarray, n: int) -> np.ndarray:
    """Rows (M·n, N·n) mapping vec(U) (row-major, U (N, n)) to the M samples' n joints: B ⊗ I."""
    return np.kron(B, np.eye(n))


class HandClearanceQP:
    """The hand-cost problem of one reach (module docstring), solved from a feasible U.

    Parameters
    ----------
    model : CollisionModel
    knots : int
        K ≥ 4.
    q0 : array (n,)
        [rad] The start (at rest).
    target : array (3,)
        [m] The final hand position x_T.
    duration : float
        [s] T.
    joint_weight : float
        w [m²/rad²].
    clearance : float
        [m] c, the proxy clearance asked at the samples.
    v_max : array (n,) or None
        [rad/s] Velocity limits.
    sub : int
        Samples per interval for the clearance rows.
    """

    def __init__(self, model, knots, q0, target, duration, *, joint_weight, clearance, v_max, sub=3):
        arm = model.arm
        self.model, self.arm = model, arm
        self.n, self.K, self.N = arm.n, knots, knots - 1
        self.h = 1.0 / self.N
        self.q0, self.target, self.T = q0, target, duration
        self.w, self.clearance, self.slack = joint_weight, clearance, 0.0005
        n, N, h = self.n, self.N, self.h
        gauss = (np.arange(N)[:, None] * h + np.array(_GAUSS)[None, :] * h).ravel()
        self.gauss = [_kron(B, n) for B in _bases(knots, gauss)]  # (2N·n, N·n) each
        s = (np.arange(N)[:, None] + np.arange(sub)[None, :] / sub).ravel()[1:] * h
        self.s = np.concatenate([s, [1.0]])
        self.Phi = _optimize.sample_basis(knots, self.s)  # (M, N)
        self.residuals = _residual_function(arm).map(2 * N)
        Gq, Gv, Ga = propagation(knots)
        self.end_q = _kron(Gq[-1:], n)  # q(1) − q_0 = end_q vec(U)
        self.A_rest = _kron(np.vstack([Gv[-1:], Ga[-1:]]), n)  # q'(1) = q''(1) = 0
        self._linear_rows(Gq, Gv, Ga, v_max)
        self.floor: np.ndarray | None = None
        self.cand: np.ndarray | None = None

    def _linear_rows(self, Gq, Gv, Ga, v_max) -> None:
        """Set the limit rows: positions at the inner knots and Bézier points, velocities where v_max."""
        arm, n, h, K = self.arm, self.n, self.h, self.K
        inner = slice(1, K - 1)
        P1 = (Gq + h / 3 * Gv)[:-1]
        P2 = (Gq + 2 * h / 3 * Gv + h**2 / 6 * Ga)[:-1]
        rows = [Gq[inner], P1[1:], P2[1:]]
        lo = np.broadcast_to(arm.lower + LIMIT_MARGIN - self.q0, (K, n))
        hi = np.broadcast_to(arm.upper - LIMIT_MARGIN - self.q0, (K, n))
        self.A_lim = np.vstack([_kron(G, n) for G in rows])
        count = sum(G.shape[0] for G in rows)
        self.lim_lo = np.tile(lo[0], count)
        self.lim_hi = np.tile(hi[0], count)
        if v_max is not None:
            bound = v_max * (1.0 - RATE_MARGIN) * self.T
            mid = (Gv + h / 2 * Ga)[:-1]
            V = [Gv[inner], mid]
            self.A_lim = np.vstack([self.A_lim, *(_kron(G, n) for G in V)])
            m = sum(G.shape[0] for G in V)
            self.lim_lo = np.concatenate([self.lim_lo, np.tile(-bound, m)])
            self.lim_hi = np.concatenate([self.lim_hi, np.tile(bound, m)])

    # -- evaluation -------------------------------------------------------------------------------
    def cost(self, u: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Return (f, r (6N,), ∂r/∂vec(U) (6N, N·n)) at vec(U) = u: the normalized hand cost."""
        n = self.n
        Bq, Bv, Ba, Bu = self.gauss
        Y = np.vstack([(self.q0 + (Bq @ u).reshape(-1, n)).T, (Bv @ u).reshape(-1, n).T])
        Y = np.vstack([Y, (Ba @ u).reshape(-1, n).T, (Bu @ u).reshape(-1, n).T])  # (4n, 2N)
        with silenced():
            r, jac = self.residuals(Y)
        r = np.asarray(r).T.ravel()  # (2N·3,), point-major
        jac = np.asarray(jac).reshape(3, 2 * self.N, 4 * n).transpose(1, 0, 2)  # (2N, 3, 4n)
        G = 2 * self.N
        dr = np.zeros((G, 3, u.size))
        for i, B in enumerate((Bq, Bv, Ba, Bu)):
            Bg = B.reshape(G, n, -1)  # the rows of each point's n joints
            dr += np.einsum("gxj,gjk->gxk", jac[:, :, i * n : (i + 1) * n], Bg)
        f = 0.5 * self.h * float(r @ r) + self.w * self.h * float(u @ u)
        return f, r, dr.reshape(3 * G, u.size)

    def end_error(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (p(q(1)) − x_T (3,), its Jacobian (3, N·n))."""
        q1 = self.q0 + self.end_q @ u
        J = self.arm.jacobian(q1)[:3]
        return self.arm.position(q1) - self.target, J @ self.end_q

    def positions(self, u: np.ndarray) -> np.ndarray:
        """Return q at the samples (M, n)."""
        return self.q0 + self.Phi @ u.reshape(self.N, self.n)

    def distances(self, u: np.ndarray, pairs=None):
        """Return (q (M, n), d (M, C), J (M, C, n)) of the proxy pairs ``pairs`` (None: all)."""
        Q = self.positions(u)
        out = [self.model.proxy_distances(np.ascontiguousarray(q), pairs=pairs) for q in Q]
        return Q, np.stack([o[0] for o in out]), np.stack([o[1] for o in out])

    def set_floor(self, u_seed: np.ndarray) -> None:
        """B = min(c, d(seed) − slack) at every sample and pair."""
        _, d, _ = self.distances(u_seed)
        self.floor = np.minimum(self.clearance, d - self.slack)

    def shortfall(self, u: np.ndarray) -> float:
        """Evaluate every pair at u; choose the candidates again; return the largest b − d [m]."""
        assert self.floor is not None
        _, d, _ = self.distances(u)
        self.cand = np.flatnonzero(np.min(d - self.floor, axis=0) < _CANDIDATE)
        return float(np.max(self.floor - d, initial=0.0))

    def add_samples(self, s_new: np.ndarray, u_seed: np.ndarray, raise_by: float) -> None:
        """Add samples with the clearance raised by ``raise_by`` over the seed's (min c)."""
        assert self.floor is not None
        Phi = _optimize.sample_basis(self.K, s_new)
        Q = self.q0 + Phi @ u_seed.reshape(self.N, self.n)
        d = np.stack([self.model.proxy_distances(np.ascontiguousarray(q))[0] for q in Q])
        self.s, self.Phi = np.concatenate([self.s, s_new]), np.vstack([self.Phi, Phi])
        self.floor = np.vstack([self.floor, np.minimum(self.clearance, d - self.slack + raise_by)])

    # -- the solve ---------------------------------------------------------------------------------
    def _qp(self, u, r, dr, e_end, J_end, Q, d, J, radius: float):
        """One trust-region QP in Δu: (Δu, multipliers of the end rows) or None when DAQP fails."""
        import daqp

        assert self.floor is not None and self.cand is not None
        n, h = self.n, self.h
        nu = u.size
        H = h * (dr.T @ dr) + 2.0 * self.w * h * np.eye(nu)
        g = h * (dr.T @ r) + 2.0 * self.w * h * u
        floor = self.floor[:, self.cand]
        near = np.nonzero(d - floor < 0.03)
        m_idx, p_idx = near
        rows_c = (self.Phi[m_idx][:, :, None] * J[m_idx, p_idx][:, None, :]).reshape(m_idx.size, nu)
        need = floor[m_idx, p_idx] - d[m_idx, p_idx]
        need = np.where(need > 0.0, 0.5 * need, need)  # a violated row asks half the way back
        A_s = _kron(self.Phi, n)
        ends = np.concatenate([-self.A_rest @ u, -e_end])
        limits = self.A_lim @ u  # a limit row the fit does not meet may not get worse (Δu = 0 meets it)
        A = np.vstack([self.A_rest, J_end, self.A_lim, A_s, rows_c])
        box = np.full(A_s.shape[0], radius)
        lo = np.concatenate([ends, np.minimum(self.lim_lo - limits, 0.0), -box, need])
        hi = np.concatenate([ends, np.maximum(self.lim_hi - limits, 0.0), box, np.full(need.size, _INF)])
        norm = np.linalg.norm(A, axis=1)
        norm[norm == 0] = 1.0
        A, lo, hi = A / norm[:, None], lo / norm, np.where(hi >= _INF, _INF, hi / norm)
        sense = np.zeros(A.shape[0], dtype=np.int32)
        sense[: self.A_rest.shape[0] + 3] = 5
        scale = float(np.max(np.abs(np.diag(H))))
        with silenced():
            x, _, flag, info = daqp.solve(
                H / scale, g / scale, A, hi, lo, sense, iter_limit=20000, primal_tol=1e-10
            )
        if flag < 1 or x is None or not np.all(np.isfinite(x)):
            return None
        lam = np.asarray(info["lam"], dtype=float)
        k = self.A_rest.shape[0]
        return np.asarray(x, dtype=float), scale * lam[k : k + 3] / norm[k : k + 3]

    def solve(self, u0: np.ndarray, *, max_iterations=200, tol=1e-6, radius=0.2, feasibility_tol=2e-4):
        """Run the SQP from vec(U) = u0 (feasible for the clearance rows): (u, status, iterations, f)."""
        assert self.floor is not None and self.cand is not None
        u = np.array(u0, dtype=float)
        f, r, dr = self.cost(u)
        e_end, J_end = self.end_error(u)
        Q, d, J = self.distances(u, self.cand)
        floor = self.floor[:, self.cand]
        worst = float(np.max(floor - d, initial=0.0))
        rho = (
            10.0 * max(f, 1e-12) / max(float(np.linalg.norm(self.target - self.arm.position(self.q0))), 1e-6)
        )
        status, it = "max_iterations", 0
        while it < max_iterations:
            it += 1
            out = self._qp(u, r, dr, e_end, J_end, Q, d, J, radius)
            if out is None:
                radius *= 0.25
                if radius < 1e-7:
                    status = "trust_region"
                    break
                continue
            du, lam = out
            rho = max(rho, 2.0 * float(np.max(np.abs(lam))))
            model_new = 0.5 * self.h * float(np.sum((r + dr @ du) ** 2)) + self.w * self.h * float(
                (u + du) @ (u + du)
            )
            pred = f + rho * float(np.abs(e_end).sum()) - model_new
            if pred <= tol * max(f, 1e-300) and np.abs(e_end).max() <= 1e-9 and worst <= feasibility_tol:
                status = "converged"
                break
            u_new = self.correct(u + du)
            f_new, r_new, dr_new = self.cost(u_new)
            e_new, J_new_end = self.end_error(u_new)
            Q_new, d_new, J_new = self.distances(u_new, self.cand)
            worst_new = float(np.max(floor - d_new, initial=0.0))
            merit, merit_new = f + rho * np.abs(e_end).sum(), f_new + rho * np.abs(e_new).sum()
            feasible = worst_new <= feasibility_tol if worst <= feasibility_tol else worst_new < worst
            if feasible and merit_new < merit:
                step = float(np.max(np.abs(self.Phi @ du.reshape(self.N, self.n))))
                u, f, r, dr, e_end, J_end = u_new, f_new, r_new, dr_new, e_new, J_new_end
                Q, d, J, worst = Q_new, d_new, J_new, worst_new
                if step > 0.9 * radius and merit - merit_new > 0.5 * pred:
                    radius = min(2.0 * radius, 2.0)
            else:
                radius *= 0.5
                if radius < 1e-7:
                    status = "trust_region"
                    break
        return u, status, it, f

    def correct(self, u: np.ndarray) -> np.ndarray:
        """Second-order correction: the least change of u (rest rows kept) that puts the hand on x_T again.

        Two Gauss–Newton steps of p(q(1)) = x_T in the null space of the (linear) rest rows: a
        step linearized at u leaves an end error of second order in its length, which would
        otherwise hold the merit's decrease back (the Maratos effect).
        """
        zeros = np.zeros(self.A_rest.shape[0])
        for _ in range(2):
            e, J_end = self.end_error(u)
            if np.abs(e).max() <= 1e-12:
                break
            C = np.vstack([self.A_rest, J_end])
            u = u + np.linalg.lstsq(C, np.concatenate([zeros, -e]), rcond=None)[0]
        return u

    def states(self, u: np.ndarray):
        """Return the knot states (Q, Q', Q'', U) of vec(U) = u (normalized; rest at both ends)."""
        Gq, Gv, Ga = propagation(self.K)
        U = u.reshape(self.N, self.n)
        Q, dQ, ddQ = self.q0 + Gq @ U, Gv @ U, Ga @ U
        dQ[0], ddQ[0], dQ[-1], ddQ[-1] = 0.0, 0.0, 0.0, 0.0
        return Q, dQ, ddQ, U


def _fit(qp: HandClearanceQP, seed: Trajectory) -> np.ndarray:
    """Return vec(U) whose cubic is nearest the seed's samples, from q_0 at rest to seed.q[-1] at rest."""
    n, N = qp.n, qp.N
    s = (seed.t - seed.t[0]) / seed.duration
    A = _kron(_optimize.sample_basis(qp.K, s), n)
    b = (seed.q - qp.q0).ravel()
    C = np.vstack([qp.end_q, qp.A_rest])
    c = np.concatenate([seed.q[-1] - qp.q0, np.zeros(2 * n)])
    H = A.T @ A + 1e-10 * np.eye(N * n)
    K = np.block([[H, C.T], [C, np.zeros((C.shape[0], C.shape[0]))]])
    sol = np.linalg.lstsq(K, np.concatenate([A.T @ b, c]), rcond=None)[0]
    return sol[: N * n]


def collision_optimum(
    model,
    seed: Trajectory,
    *,
    knots: int = 30,
    joint_weight: float = 1e-4,
    clearance: float = 0.005,
    cuts: int = 3,
    max_iterations: int = 200,
    tol: float = 1e-4,
):
    """Return the collision-free hand-jerk optimum of the reach of ``seed`` and its certificate.

    The problem of the module docstring: the start q_0 = seed.q[0], the duration T and the final
    hand position x_T = p(seed.q[-1]) of the seed, which must be collision-free (a rollout with
    collision rows is); the seed's fit to the transcription starts the solve. The joint limits and
    the arm's velocity limits hold (as in :func:`planner.trajopt.min_jerk`).

    Parameters
    ----------
    model : planner.collision.CollisionModel
        The arm (with geometry) and the scene.
    seed : Trajectory
        Of the model's arm, ≥ 4 samples, lasting T ∈ [MIN_DURATION, MAX_DURATION].
    knots : int
        K, 4 … MAX_KNOTS.
    joint_weight : float
        w [m²/rad²] (MIN_WEIGHT … MAX_WEIGHT): the joint regularization of the hand cost.
    clearance : float
        [m] c, the proxy clearance asked at the samples (relaxed to the seed's own where less).
    cuts : int
        Most re-solves after a failed certificate, 0 … 20.
    max_iterations : int
        SQP iterations per solve, 1 … 10000.
    tol : float
        [m] The certificate's accuracy.

    Returns
    -------
    (Trajectory, Certificate)
        The optimum sampled at the seed's times (its exact cubic kept: ``at(t)``; ``result`` an
        :class:`~planner.results.OptimumInfo`: ``cost_kind`` "hand", ``solver`` "sqp-daqp",
        ``hand_jerk`` ∫ ‖x⃛‖² dt [m²/s⁵] by the Gauss rule, ``joint_jerk``, ``target_error`` [m],
        ``limit_margin`` [rad], ``velocity_ratio``) and the certificate of its exact clearance over
        the whole motion (``ok`` True).

    Raises
    ------
    InvalidInput
        Bad arguments (a seed of another arm, too short, a bad knot count or weight).
    NotConverged
        The SQP did not converge within ``max_iterations``, ended without meeting the end or the
        clearance rows, left the limits, or no certified motion was found within ``cuts``
        re-solves; the message says which.
    """
    from planner.collision.model import CollisionModel

    check_instance(model, "model", CollisionModel, "a planner.collision.CollisionModel")
    check_instance(seed, "seed", Trajectory, "a planner.Trajectory")
    arm = model.arm
    if seed.n != arm.n or len(seed) < 4:
        raise InvalidInput(f"seed must have {arm.n} joints (the model's arm) and at least 4 samples")
    knots = check_count(knots, "knots", min=4, cap=MAX_KNOTS)
    w = check_positive(joint_weight, "joint_weight [m²/rad²]", min=MIN_WEIGHT, max=MAX_WEIGHT)
    clearance = check_number(clearance, "clearance [m]", min=0.0, max=MAX_LENGTH)
    cuts = check_count(cuts, "cuts", min=0, cap=20)
    max_iterations = check_count(max_iterations, "max_iterations", min=1, cap=10000)
    tol = check_positive(tol, "tol [m]", min=1e-9, max=MAX_LENGTH)
    T = check_positive(seed.duration, "seed (its duration [s])", min=MIN_DURATION, max=MAX_DURATION)
    v_max = arm.v_max
    clock = time.perf_counter()
    q0 = arm.check_q(seed.q[0], "seed.q[0]")
    target = arm.position(seed.q[-1])
    qp = HandClearanceQP(model, knots, q0, target, T, joint_weight=w, clearance=clearance, v_max=v_max)
    u_seed = _fit(qp, seed)
    qp.set_floor(u_seed)
    u, iterations, status, short = u_seed, 0, "", 0.0
    layout = Layout(arm.n, knots)
    for round_ in range(cuts + 1):
        qp.shortfall(u)
        for _ in range(3):  # the candidates chosen where the solve started; every pair checked after
            u, status, its, f = qp.solve(u, max_iterations=max_iterations)
            iterations += its
            short = qp.shortfall(u)
            if short <= 2e-4:
                break
        e_end, _ = qp.end_error(u)
        if status != "converged" or np.abs(e_end).max() > 1e-6 or short > 2e-4:
            raise NotConverged(
                f"the hand-cost SQP ended {status} after {iterations} iterations with the hand "
                f"{np.linalg.norm(e_end):.3g} m from x_T and a clearance row {short:.3g} m short",
                status=status,
                solver="sqp-daqp",
            )
        sol = Solution.from_normalized(layout, layout.stack(*qp.states(u)), T)
        cert = model.certify(Trajectory(sol.times, sol.q, qd=sol.qd, qdd=sol.qdd, cubic=sol), tol=tol)
        if cert.ok:
            break
        if round_ == cuts:
            raise NotConverged(
                f"the hand-cost optimum's certificate failed after {cuts} cuts: {cert.reason}",
                status="certificate",
                solver="sqp-daqp",
            )
        s_fail = float(cert.t_fail) / T
        s_new = np.clip(s_fail + 0.5 / (knots - 1) * np.linspace(-1.0, 1.0, 5), 1e-6, 1.0 - 1e-6)
        qp.add_samples(s_new, u_seed, raise_by=0.002 * (round_ + 1))
    excess = sol.limit_excess(arm.lower, arm.upper)
    ratios = sol.rate_ratios(v_max, None, None)
    if excess > 0 or (ratios["velocity"] is not None and ratios["velocity"] > 1.0):
        raise NotConverged(
            f"the hand-cost optimum leaves its limits (position excess {excess:.3g} rad, velocity ratio "
            f"{ratios['velocity']})",
            status="limits_violated",
            solver="sqp-daqp",
        )
    info = OptimumInfo(
        status=status,
        iterations=iterations,
        solver="sqp-daqp",
        cost_kind="hand",
        knots=knots,
        duration=T,
        target_kind="position",
        velocity_midpoints=v_max is not None,
        solve_time=time.perf_counter() - clock,
        limit_margin=-excess,
        velocity_ratio=ratios["velocity"],
        acceleration_ratio=None,
        jerk_ratio=None,
        cost=f / T**5,
        joint_jerk=sol.joint_cost,
        multipliers={},
        joint_weight=w,
        hand_jerk=0.5 * qp.h * float(np.sum(qp.cost(u)[1] ** 2)) / T**5,
        target_error=float(np.linalg.norm(qp.end_error(u)[0])),
    )
    q, qd, qdd, _ = sol.sample(seed.t - seed.t[0])
    return Trajectory(seed.t, q, qd=qd, qdd=qdd, arm=arm, info=info, cubic=sol), cert


def collision_gap(
    traj: Trajectory,
    arm,
    collision_model,
    *,
    knots: int = 30,
    joint_weight: float = 1e-4,
    clearance: float = 0.005,
    max_iterations: int = 200,
) -> GapResult:
    """J_traj / J_opt − 1 for the hand squared jerk, opt the collision-free optimum (module docstring).

    J by the rule of :func:`~planner.trajopt.gap.optimality_gap` (start padded with rest, end
    not padded, perturbation kicks excluded) on ``traj``'s samples for both motions; opt is
    :func:`collision_optimum` seeded with ``traj``.

    Parameters
    ----------
    traj : Trajectory
        At least four samples, collision-free (it seeds the optimum); its hand positions x (or
        the arm's FK of q when absent).
    arm : Arm
        The arm that produced it: ``collision_model.arm``.
    collision_model : planner.collision.CollisionModel
        The arm and the obstacles.
    knots, joint_weight, clearance, max_iterations
        Of :func:`collision_optimum` (K, w [m²/rad²], c [m], SQP iterations).

    Returns
    -------
    GapResult
        As :func:`~planner.trajopt.gap.optimality_gap`'s (``seeded`` True), with
        ``certificate`` the optimum's certificate of exact clearance over the whole motion.

    Raises
    ------
    InvalidInput
        A trajectory of another arm, too short, whose hand does not move, or a model of
        another arm.
    NotConverged
        The optimum was not found or not certified (see :func:`collision_optimum`), or its
        hand jerk on ``traj``'s samples disagrees with the transcription's by more than 10 %.
    """
    from planner.collision.model import CollisionModel

    traj = controller_motion(traj, arm)
    check_instance(collision_model, "collision_model", CollisionModel, "a planner.collision.CollisionModel")
    if collision_model.arm is not arm:
        raise InvalidInput("collision_model must be a model of arm (collision_model.arm is another arm)")
    opt, cert = collision_optimum(
        collision_model,
        traj,
        knots=knots,
        joint_weight=joint_weight,
        clearance=clearance,
        max_iterations=max_iterations,
    )
    return gap_result(
        traj,
        opt,
        gauss=opt.result.hand_jerk,
        solver="sqp-daqp",
        seeded=True,
        knots=knots,
        joint_weight=joint_weight,
        certificate=cert,
    )
