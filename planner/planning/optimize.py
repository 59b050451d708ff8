"""Minimum joint jerk with clearance rows: a feasible sequential QP on DAQP with a trust region.

The transcription of :mod:`planner.trajopt.transcription` on normalized time s ∈ [0, 1]
(K uniform knots, h = 1 / (K − 1), a constant jerk u_k per interval), condensed onto the jerks
U (N = K − 1, n) from the fixed start q_0 (:func:`planner.trajopt.qp.propagation`): every
position is linear in U,

    q(s) = q_0 + φ(s)ᵀ U,   φ(s) = G_q[k] + τ G_v[k] + τ²/2 G_a[k] + τ³/6 e_k   (s = k h + τ),

so a clearance row at any sample s costs nothing more than at a knot. The problem is

    minimize    h Σ_k ‖u_k‖²                                  (∫ ‖q⃛‖² ds, the joint squared jerk)
    subject to  q(1) = q_goal, q'(1) = q''(1) = 0               (rest at both ends)
                lower ≤ q ≤ upper at every knot and Bézier point (the limits at every s)
                d_p(q(s_m)) ≥ b_{m,p}                            (proxy clearance at the samples)

with s_m the knots and ``sub`` − 1 points inside each interval, d_p the proxy signed distances
(:meth:`CollisionModel.proxy_distances`, exact Jacobians) and the required clearance
b_{m,p} = min(c, d_p(seed at s_m) − slack): the clearance c asked of the optimizer, relaxed
to what the seed itself has wherever that is less (pairs already close at the start or goal,
where the proxy may be in contact although the exact model is free, and edges the exact model
proved near a surface). Because the cost does not involve T and the constraints are
geometric, the optimum for one duration is the optimum for all (time scaling, see
:mod:`planner.planning.timing`).

Each iteration linearizes the rows of the near pairs (d < b + ``activation``, at most
``per_pair`` proxy pairs per exact pair and sample, plus the rows a rejected step violated) at
the current U and solves

    minimize    h ‖U‖²
    subject to  the equalities and limit rows (exact: they are linear),
                J_p(q̄_m) φ_mᵀ U ≥ b_{m,p} + lift − d_p(q̄_m) + J_p(q̄_m) (q̄_m − q_0),
                |q_m − q̄_m| ≤ Δ at every sample (the trust region),

a row the current point violates asking only half the way back. From a feasible seed every
QP is feasible (the current point satisfies it), and the iterates stay feasible: a step is
kept when every sample row holds to ``feasibility_tol`` with the true distances; Δ doubles
when the model held at its edge and shrinks when it did not. It stops when the QP's decrease
is below ``tol`` of the cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner._silence import silenced
from planner.trajopt.qp import propagation
from planner.trajopt.transcription import LIMIT_MARGIN, Layout, bezier_bounds

__all__ = ["ClearanceQP", "OptimizeResult", "sample_basis"]


def sample_basis(knots: int, s: np.ndarray) -> np.ndarray:
    """Return Φ (M, N): q(s_m) = q_0 + Φ[m] U for normalized times s (M,) in [0, 1]."""
    Gq, Gv, Ga = propagation(knots)
    N = knots - 1
    h = 1.0 / N
    s = np.asarray(s, dtype=float)
    k = np.clip(np.floor(s / h).astype(np.int64), 0, N - 1)
    tau = (s - k * h)[:, None]
    E = np.zeros((s.shape[0], N))
    E[np.arange(s.shape[0]), k] = 1.0
    return Gq[k] + tau * Gv[k] + tau**2 / 2 * Ga[k] + tau**3 / 6 * E


@dataclass
class OptimizeResult:
    """The end of a :class:`ClearanceQP` solve.

    ``U`` (N, n) normalized jerks; ``status`` "converged", "max_iterations" or
    "trust_region" (the step shrank below its floor); ``iterations`` QPs solved; ``cost`` the
    normalized cost h Σ ‖u_k‖²; ``violation`` [m] the largest max(0, b − d) over every sample
    row.
    """

    U: np.ndarray
    status: str
    iterations: int
    cost: float
    violation: float


class ClearanceQP:
    """The clearance-constrained minimum-jerk problem of one plan (module docstring).

    Parameters
    ----------
    model : planner.collision.CollisionModel
    knots : int
        K ≥ 4.
    q0, q_goal : arrays (n,)
        [rad] The fixed ends.
    clearance : float
        [m] c, the proxy clearance asked at the samples.
    sub : int
        Samples per interval (the knot and sub − 1 inside).
    activation : float
        [m] Rows are linearized for pairs with d < b + activation.
    per_pair : int
        Most proxy rows per exact pair and sample (the nearest).
    slack : float
        [m] How far below the seed's own proxy distance a relaxed row may go.
    """

    def __init__(
        self,
        model,
        knots: int,
        q0: np.ndarray,
        q_goal: np.ndarray,
        *,
        clearance: float,
        sub: int = 2,
        activation: float = 0.03,
        per_pair: int = 3,
        slack: float = 0.0005,
    ):
        self.model = model
        arm = model.arm
        self.n, self.K, self.N = arm.n, knots, knots - 1
        self.h = 1.0 / self.N
        self.q0, self.q_goal = np.asarray(q0, dtype=float), np.asarray(q_goal, dtype=float)
        self.clearance, self.activation, self.per_pair, self.slack = clearance, activation, per_pair, slack
        self.layout = Layout(self.n, knots)
        s = (np.arange(self.N)[:, None] + np.arange(sub)[None, :] / sub).ravel() * self.h
        self.s = s[1:]  # s = 0 is the fixed start
        self.Phi = sample_basis(knots, self.s)
        self.floor: np.ndarray | None = None  # (M, P) b from the seed
        self._cand: np.ndarray | None = None
        self._rows: tuple[np.ndarray, np.ndarray] | None = None
        pair_of = np.array([p.pair for p in model.proxy_pairs], dtype=np.int64)
        self.pair_of = pair_of
        self._static_rows(arm)

    # -- the linear part ---------------------------------------------------------------
    def _joint_rows(self, G: np.ndarray) -> np.ndarray:
        """Rows (n · R, N · n) applying the coefficient rows G (R, N) to each joint of vec U."""
        R = G.shape[0]
        A = np.zeros((self.n, R, self.N * self.n))
        for j in range(self.n):
            A[j][:, j :: self.n] = G
        return A.reshape(self.n * R, self.N * self.n)

    def _static_rows(self, arm) -> None:
        """Equalities (the end state) and the position limits at the knots and Bézier points."""
        K, n, h = self.K, self.n, self.h
        Gq, Gv, Ga = propagation(K)
        self.Gq = Gq
        self.A_eq = self._joint_rows(np.vstack([Gq[-1:], Gv[-1:], Ga[-1:]]))  # rows: joint-major, 3 each
        rhs = np.zeros((n, 3))
        rhs[:, 0] = self.q_goal - self.q0
        self.b_eq = rhs.ravel()
        inner = slice(1, K - 1)
        lo, hi = bezier_bounds(self.layout, arm, self.q0, self.q_goal)  # (2, N, n)
        # the last interval ends at rest with zero acceleration: its P1 = P2 = q_goal too
        lo[0, -1], hi[0, -1] = np.minimum(lo[0, -1], self.q_goal), np.maximum(hi[0, -1], self.q_goal)
        P1 = (Gq + h / 3 * Gv)[inner]
        P2 = (Gq + 2 * h / 3 * Gv + h**2 / 6 * Ga)[inner]
        self.lim_lo = np.minimum(arm.lower + LIMIT_MARGIN, np.minimum(self.q0, self.q_goal)) - self.q0
        self.lim_hi = np.maximum(arm.upper - LIMIT_MARGIN, np.maximum(self.q0, self.q_goal)) - self.q0
        self.A_bez = np.vstack([self._joint_rows(P1), self._joint_rows(P2)])
        self.bez_lo = np.concatenate([(lo[i, 1:] - self.q0).T.ravel() for i in (0, 1)])
        self.bez_hi = np.concatenate([(hi[i, 1:] - self.q0).T.ravel() for i in (0, 1)])

    def _sample_rows(self) -> np.ndarray:
        """Return the rows (n · M, N · n) of every sample's position, joint-major (kept until Φ changes)."""
        if self._rows is None or self._rows[0] is not self.Phi:
            self._rows = (self.Phi, self._joint_rows(self.Phi))
        return self._rows[1]

    # -- evaluation ---------------------------------------------------------------------
    def positions(self, U: np.ndarray) -> np.ndarray:
        """Return q at the samples (M, n) of jerks U (N, n)."""
        return self.q0 + self.Phi @ U

    def distances(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (q (M, n), d (M, C), J (M, C, n)): the proxy distances at the samples.

        Of the candidate pairs C (:meth:`_select`; all P pairs outside :meth:`solve`).
        """
        Qs = self.positions(U)
        pairs = self._cand
        C = len(self.pair_of) if pairs is None else len(pairs)
        d, J = np.empty((len(Qs), C)), np.empty((len(Qs), C, self.n))
        for m, q in enumerate(Qs):
            d[m], J[m] = self.model.proxy_distances(np.ascontiguousarray(q), pairs=pairs)
        return Qs, d, J

    def _select(self, cand: np.ndarray | None) -> None:
        """Restrict the evaluations to the proxy pairs ``cand`` (None: all of them)."""
        assert self.floor is not None
        self._cand = None if cand is None else np.ascontiguousarray(cand, dtype=np.int64)
        self._F = self.floor if cand is None else self.floor[:, cand]
        self._pairs = self.pair_of if cand is None else self.pair_of[cand]

    def _candidates(self, U: np.ndarray):
        """Evaluate every pair at U, keep those within :data:`_CANDIDATE` of their bound somewhere.

        Every pair's distance is computed without its Jacobian (:meth:`proxy_distances`), the
        Jacobians of the kept pairs only. Returns (q, d, J) of the kept pairs (the evaluations
        then ask only them).
        """
        Qs = self.positions(U)
        d = self.proxy_distances(Qs)
        keep = np.flatnonzero(np.min(d - self.floor, axis=0) < _CANDIDATE)
        self._select(keep)
        return self.distances(U)

    def proxy_distances(self, Qs: np.ndarray) -> np.ndarray:
        """Return the distances (M, P) [m] of every proxy pair at the configurations Qs (M, n)."""
        kernel = self.model.kernel
        d = np.empty((len(Qs), len(self.pair_of)))
        for m, q in enumerate(Qs):
            res = kernel.distances(np.ascontiguousarray(q), jacobian=False)
            d[m] = self.model.proxy_distances(q)[0] if res is None else res[0]  # None: it raises
        return d

    def required(self, d_seed: np.ndarray) -> None:
        """Set the required clearance b (M, P) = min(c, d_seed − slack) from the seed's distances."""
        self.floor = np.minimum(self.clearance, d_seed - self.slack)
        self._select(None)

    def add_samples(self, s_new: np.ndarray, d_seed_new: np.ndarray, *, raise_by: float) -> None:
        """Add samples s_new (normalized times) with their required clearance, raised by ``raise_by``."""
        assert self.floor is not None
        self.s = np.concatenate([self.s, s_new])
        self.Phi = np.vstack([self.Phi, sample_basis(self.K, s_new)])
        extra = np.minimum(self.clearance, d_seed_new - self.slack) + raise_by
        self.floor = np.vstack([self.floor, np.minimum(extra, self.clearance)])
        self._select(None)

    def cost(self, U: np.ndarray) -> float:
        """Return h Σ ‖u_k‖² (the normalized joint squared jerk)."""
        return float(self.h * np.sum(U * U))

    def violation(self, d: np.ndarray) -> np.ndarray:
        """Return max(0, b − d) (M, C) of the candidate pairs."""
        return np.maximum(0.0, self._F - d)

    # -- one QP ---------------------------------------------------------------------------
    def _active(self, d: np.ndarray, forced: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the (sample, proxy pair) indices of the rows to linearize.

        The near pairs (d < b + activation), at most ``per_pair`` per exact pair and sample (the
        nearest), and every (sample, pair) in ``forced`` (M, P) (rows a rejected step violated).
        """
        gap = d - self._F
        m_idx, p_idx = np.nonzero((gap < self.activation) & ~forced)
        if m_idx.size and self.per_pair > 0:
            key = m_idx * (int(self._pairs.max()) + 1) + self._pairs[p_idx]
            order = np.lexsort((gap[m_idx, p_idx], key))
            key, m_idx, p_idx = key[order], m_idx[order], p_idx[order]
            first = np.r_[0, np.flatnonzero(np.diff(key)) + 1]
            rank = np.arange(key.size) - np.repeat(first, np.diff(np.r_[first, key.size]))
            keep = rank < self.per_pair
            m_idx, p_idx = m_idx[keep], p_idx[keep]
        fm, fp = np.nonzero(forced)
        return np.r_[m_idx, fm], np.r_[p_idx, fp]

    def _qp(
        self, U: np.ndarray, Qs, d, J, m_idx, p_idx, radius: float, scale: float, jerk: float, lift: float
    ):
        """Solve the QP at U (module docstring): U_new (N, n), or None when DAQP fails.

        Solved in the scaled jerks Ũ = U / ``jerk`` with every row scaled to unit norm (the
        condensed triple integrator is otherwise badly conditioned).
        Each clearance row asks ``lift`` [m] more than b (room for the rows' curvature); a row
        the current point violates asks only half the way back (a feasibility step);
        Bézier rows farther than 2 Δ + :data:`_BEZIER_NEAR` from their limits are left out (a
        step moves a Bézier point at most about Δ).
        """
        import daqp

        assert self.floor is not None
        n, N = self.n, self.N
        nu, R = N * n, m_idx.size
        rows_c = (self.Phi[m_idx][:, :, None] * J[m_idx, p_idx][:, None, :]).reshape(R, nu)
        Jr = J[m_idx, p_idx]
        now_c = np.einsum("rj,rj->r", Jr, Qs[m_idx] - self.q0)
        rhs_c = self._F[m_idx, p_idx] + lift - d[m_idx, p_idx] + now_c
        rhs_c = np.where(rhs_c > now_c, now_c + 0.5 * (rhs_c - now_c), rhs_c)
        A_s = self._sample_rows()
        now = (Qs - self.q0).T.ravel()
        M = self.Phi.shape[0]
        klo = np.maximum(np.repeat(self.lim_lo, M), now - radius)
        khi = np.minimum(np.repeat(self.lim_hi, M), now + radius)
        bez_now = self.A_bez @ U.ravel()
        near = np.minimum(bez_now - self.bez_lo, self.bez_hi - bez_now) < 2.0 * radius + _BEZIER_NEAR
        A = np.vstack([self.A_eq, A_s, self.A_bez[near], rows_c]) * jerk
        lo = np.concatenate([self.b_eq, klo, self.bez_lo[near], rhs_c])
        hi = np.concatenate([self.b_eq, khi, self.bez_hi[near], np.full(R, np.inf)])
        norm = np.linalg.norm(A, axis=1)
        norm[norm == 0] = 1.0
        A /= norm[:, None]
        lo, hi = lo / norm, np.where(np.isfinite(hi), hi / norm, _INF)
        sense = np.zeros(A.shape[0], dtype=np.int32)
        sense[: self.A_eq.shape[0]] = 5
        # the cost h ‖U‖² scaled to ½ ‖Ũ‖² (same minimizer); rows of unit norm in Ũ, which moves
        # the positions by about its own size (``jerk`` = 1 / max ‖φ_m‖), so DAQP's tolerance is
        # a tolerance in radians and metres
        with silenced():
            z, _, flag, _ = daqp.solve(
                np.eye(nu), np.zeros(nu), A, hi, lo, sense, iter_limit=20000, primal_tol=1e-10
            )
        if flag < 1 or z is None or not np.all(np.isfinite(z)):
            return None
        return np.asarray(z).reshape(N, n) * jerk

    def solve(
        self,
        U0: np.ndarray,
        *,
        max_iterations: int = 40,
        radius: float = 0.3,
        min_radius: float = 1e-4,
        tol: float = 1e-4,
        feasibility_tol: float = 2e-4,
    ) -> OptimizeResult:
        """Run the SQP from U0 (N, n) (module docstring); ``required`` must have been set.

        ``radius`` [rad] the first trust region on the knots; ``tol`` the predicted decrease,
        relative to the cost, below which it stops. From a feasible point a step is kept when
        it leaves every sample row met (to ``feasibility_tol`` [m]); from an infeasible one
        (rows added after a failed certificate) when it reduces the largest violation.
        Otherwise the trust region shrinks, and the rows the step violated join the QP.
        """
        U = np.array(U0, dtype=float)
        scale = max(self.cost(U), 1e-12)
        jerk = 1.0 / float(np.linalg.norm(self.Phi, axis=1).max())
        Qs, d, J = self._candidates(U)
        forced = np.zeros(d.shape, dtype=bool)
        worst = float(self.violation(d).max(initial=0.0))
        it, status, moved = 0, "max_iterations", 0.0
        while it < max_iterations:
            it += 1
            if moved > _REFRESH:  # far from where the candidates were chosen: choose again
                Qs, d, J = self._candidates(U)
                forced, moved = np.zeros(d.shape, dtype=bool), 0.0
            m_idx, p_idx = self._active(d, forced)
            U_new = self._qp(U, Qs, d, J, m_idx, p_idx, radius, scale, jerk, 0.5 * feasibility_tol)
            if U_new is None:
                radius *= 0.25
                if radius < min_radius:
                    status = "trust_region"
                    break
                continue
            cost, cost_new = self.cost(U), self.cost(U_new)
            if worst <= feasibility_tol and cost - cost_new <= tol * cost:
                if moved > 0.0:  # check every pair before stopping
                    moved = np.inf
                    continue
                status = "converged"
                break
            Qs_new, d_new, J_new = self.distances(U_new)
            viol_new = self.violation(d_new)
            worst_new = float(viol_new.max(initial=0.0))
            step = float(np.max(np.abs(Qs_new - Qs)))
            if worst <= feasibility_tol:
                kept = worst_new <= feasibility_tol
            else:
                kept = worst_new < worst
            if kept:
                U, Qs, d, J, worst = U_new, Qs_new, d_new, J_new, worst_new
                moved += step
                if step > 0.9 * radius and worst_new <= 0.25 * feasibility_tol:
                    radius = min(2.0 * radius, 2.0)  # the model held at the edge of the region
                elif worst_new > 0.5 * feasibility_tol:
                    radius *= 0.7  # kept, but the rows' curvature shows
            else:
                forced |= viol_new > max(worst, feasibility_tol)
                radius = 0.5 * min(radius, max(step, min_radius))
                if radius < min_radius:
                    status = "trust_region"
                    break
        Qs, d, J = self._candidates(U)
        worst = float(self.violation(d).max(initial=0.0))
        self._select(None)
        return OptimizeResult(U, status, it, self.cost(U), worst)


#: What DAQP reads as an infinite bound.
_INF = 1e30

#: [m] The pairs evaluated during a solve: those within this of their bound at some sample
#: when they were chosen (every pair is evaluated again after :data:`_REFRESH` of motion, and
#: before the solve stops).
_CANDIDATE = 0.2

#: [rad] Motion of the samples (the sum of the kept steps' largest) after which the candidate
#: pairs are chosen again.
_REFRESH = 0.3

#: [rad] Bézier rows within 2 Δ + this of a limit are kept in the QP.
_BEZIER_NEAR = 0.05
