"""Newton polish and local descent of IK answers on an arm's own forward kinematics.

A closed form is exact for its ideal structure. On an arm that is only near that structure
(:mod:`planner.ik.near`), or where the closed form is ill-conditioned (near a singular
configuration, where the pose fixes some joint angles only to ~ε/|sin|), its answer q₀
is a seed, refined here on the arm's own kinematics. Notation as in
:mod:`planner.ik.numeric_lm`: the error

    e(q) = (p* − p(q), log₃(R* R(q)ᵀ))   (6,) [m, rad],   e(q + δ) ≈ e(q) − J(q) δ.

* :meth:`Polisher.polish` — Gauss–Newton within the limits: each step the box-constrained
  least-squares step δ = argmin ½‖J δ − e‖² + ½ λ‖δ‖² (λ = μ ½‖e‖² + 1e-12, the
  Levenberg–Marquardt of :func:`planner.ik.numeric_lm.reach`), kept when ‖e‖ decreases,
  until ‖e‖ ≤ 1e-13. ``hold`` keeps one joint (a redundancy parameter that is a joint
  angle) at its value: the remaining 6 × 6 system is square, and Newton converges
  quadratically from a seed in its basin.
* :meth:`Polisher.finish` — the same box steps with λ = 1e-30 (Gauss–Newton), kept while
  ‖e‖ decreases. At a singular root (the stretched elbow with both wrist and shoulder
  triples aligned: the pose on the border of the reach, σ_min(J) → 0 there), the error
  along the singular direction is ~ c δ² and its singular value ~ 2 c δ, so σ_min² falls
  below the polish's λ̄ = 1e-12 with ‖e‖ still ~1e-12: the damped step shrinks by
  σ²/(σ² + λ̄) and the polish stalls above 1e-13. The undamped step halves δ each
  iteration there (linear convergence, ‖e‖ quartered) down to rounding.
* :meth:`Polisher.descend` — from a solution, the descent along the solutions to the
  locally nearest one to q_ref in the weighted norm Σ w_j (q_j − r_j)²: each step the
  linearized problem δ = argmin ½ (d + δ)ᵀ W (d + δ) s.t. J_F δ_F = e over the joints F
  not held at a limit (d = q − q_ref), clipped into the limits and a trust radius, then
  restored onto e = 0 by Gauss–Newton; a step is kept when the restored point is a
  solution nearer q_ref. Its fixed point is a KKT point of the nearest problem.
* :meth:`Polisher.settle` — from the descent's answer, Newton on the KKT conditions of the
  same problem along the one-dimensional self-motion of a 7-joint arm (J (6, 7) of full
  rank): with t the unit null vector of J and g = tᵀ W (q − q_ref), the stationary points
  are g = 0 (secant steps Δs = −g / h along t, h the secant curvature of g, each step
  restored onto e = 0 by :meth:`finish`'s undamped Gauss–Newton, whose minimum-norm step is
  orthogonal to t) and the ends of the arcs within the limits, where a joint j meets its
  bound b_j: e = 0 with q_j = b_j held (the other six), kept when the bound's multiplier
  has its sign (−g along the arc's inward direction points out of it). Superlinear where
  the descent, a projected gradient, converges linearly and stops ~1e-7 short at such an
  end.
* :meth:`Polisher.descend_flat` — where J is numerically rank-deficient (singular values
  below 1e-9 σ_max: the solutions near q a set of dimension > 1), the gradient of the same
  distance projected onto J's null space, restored by :meth:`finish`.
* :meth:`Polisher.descend_band` — where J has singular values σ_i ≪ σ_max, the solutions to a
  tolerance τ are a band ~τ/σ_i wide across the self-motion (5e-13 / 5e-8 = 1e-5 rad at an
  SRS arm's θ2 ≈ θ6 ≈ 0 on a 6-decimal URDF), and where in it a descent stops decides the
  distance to ~1e-8 (two descents 1.4e-8 rad apart, 1.6e-8 apart in distance). Each step
  the minimizer of the distance over q + span N (N the singular vectors of σ_i ≤ 1e-4
  σ_max and J's null space), restored along the other directions by truncated Gauss–Newton
  (δ = J_k⁺ e), kept when it reproduces T to τ by :meth:`pose_error` nearer q_ref (halved
  otherwise): the nearest point of the band, to first order.
* :meth:`Polisher.into_limits` — from a point just outside the limits' solutions (Newton
  within the limits stalled there), the solutions followed without the limits along the
  self-motion to where they enter the limits, in both senses.
* :meth:`Polisher.pose_error` — the check, by the arm's Pinocchio forward kinematics
  (independent of the compiled chain the iterations use): position error ‖Δp‖ [m] and the
  largest rotation-matrix entry error (max |ΔR|), the larger of the two.

Nothing here proves convergence; every answer is verified instead (the callers accept a
polished q only when :meth:`Polisher.pose_error` ≤ their tolerance and q is within the
limits).
"""

from __future__ import annotations

import math

import numpy as np

from planner.ik import numeric_lm

__all__ = ["POLISH_TOL", "Polisher"]

POLISH_TOL = 1e-13  # ‖e‖ [m, rad] at which the Newton polish stops
_PATIENCE = 4  # Newton iterations without halving ‖e‖ before the polish stops
_DESCENT_ITERS = 30  # most steps of one descent (it stops at a KKT point first)
_RESTORE_STEPS = 8  # Gauss–Newton steps of one restoration
_RADIUS = 0.5  # first trust radius of the descent [rad]
_STEP_TINY = 1e-13  # a descent step this small is the KKT point
_DAMPING = 1e-12  # λ̄ of the restoration and of the descent's least squares
_UNDAMPED = 1e-30  # λ of finish's steps (keeps the box sub-problems strictly convex)
_FINISH_STEPS = 40  # most steps of finish
_WEIGHT_FLOOR = 1e-9  # relative: weights below this times the largest are raised to it
_SETTLE_ITERS = 12  # most secant / end steps of settle
_SETTLE_CUTS = 8  # settle's step is cut to a quarter this many times before it stops
_SETTLE_GAIN = 2e-13  # settle stops where Newton's step would bring q_ref nearer by < half this [rad]
_SINGULAR_RATIO = 1e-12  # σ_min / σ_max of J below which settle leaves q as it is
_FLAT_RANK = 1e-9  # relative: J's singular values below this times the largest span descend_flat's null space
_BAND_RANK = 1e-4  # relative: ... and below this, descend_band's near-null directions
_BAND_ITERS = 12  # most steps of descend_band
_BAND_CUTS = 30  # descend_band's step is halved at most this many times
_BAND_RESTORE = 3  # truncated Gauss–Newton steps restoring each of its steps
_TRACE_STEP = 0.02  # [rad] into_limits' step along the self-motion ...
_TRACE_STEPS = 150  # ... at most this many a sense (3 rad)
_TRACE_BOX = 1e3  # [rad] into_limits' iterations are unbounded (a box this wide)


class Polisher:
    """Newton polish and nearest descent on one arm (module docstring).

    Parameters
    ----------
    arm : Arm
        The arm whose forward kinematics the answers must reproduce (its limits bound
        every iterate).
    """

    def __init__(self, arm):
        self.arm = arm
        self.chain = numeric_lm.chain_of(arm)
        self.lib = numeric_lm.compiled() if arm.n <= numeric_lm.MAX_JOINTS_COMPILED else None
        self.lower = np.array(arm.lower, dtype=float)
        self.upper = np.array(arm.upper, dtype=float)
        self._evals = np.zeros(1)
        self._T = np.zeros((4, 4))  # the compiled calls' buffers
        self._ref = np.zeros(arm.n)

    def _search(self, T: np.ndarray) -> numeric_lm.Search:
        return numeric_lm.Search(self.chain, np.ascontiguousarray(T, dtype=float), self.lib)

    def _bounds(self, q: np.ndarray, hold: int | None) -> tuple[np.ndarray, np.ndarray]:
        lower, upper = self.lower.copy(), self.upper.copy()
        if hold is not None:
            lower[hold] = upper[hold] = min(max(q[hold], self.lower[hold]), self.upper[hold])
        return lower, upper

    def polish(
        self, T: np.ndarray, q: np.ndarray, *, hold: int | None = None, patience: int = _PATIENCE
    ) -> tuple[np.ndarray, float]:
        """Newton from q (n,) toward T (4, 4) within the limits: (q, ‖e(q)‖ [m, rad]).

        ``hold`` = the index of a joint kept at q[hold] (clipped into its limits), or None;
        ``patience`` iterations without halving ‖e‖ end the search (at most 20× that in all).
        """
        lower, upper = self._bounds(np.asarray(q, dtype=float), hold)
        q = np.clip(np.array(q, dtype=float), lower, upper)
        if self.lib is None:
            return numeric_lm.reach(
                self.chain, q, T[:3, 3], T[:3, :3], lower, upper, tol=POLISH_TOL, patience=patience
            )
        self._T[...] = T
        err = self.lib.nlm_reach(
            self.chain.ptr["packed"],
            lower.ctypes.data,
            upper.ctypes.data,
            self._T.ctypes.data,
            1,
            q.ctypes.data,
            POLISH_TOL,
            int(patience),
            self._evals.ctypes.data,
        )
        return q, float(err)

    def finish(
        self, T: np.ndarray, q: np.ndarray, *, held: np.ndarray | None = None
    ) -> tuple[np.ndarray, float]:
        """Gauss–Newton from q (n,) toward T (4, 4) within the limits: (q, ‖e(q)‖ [m, rad]).

        The box step δ = argmin ½‖J δ − e‖² + ½ λ‖δ‖² (λ = 1e-30, each joint's step at most
        0.5 rad) while ‖e‖ decreases, until ‖e‖ ≤ 1e-13 or 40 steps (module docstring: for the
        singular roots where :meth:`polish` stalls). ``held`` (n,) bool: joints kept at q's
        value (clipped into the limits; e.g. those on a limit, where the solution is a corner of
        the box and the free joints' system is overdetermined but consistent).
        """
        q = np.clip(np.array(q, dtype=float), self.lower, self.upper)
        lower, upper = self.lower.copy(), self.upper.copy()
        if held is not None:
            lower[held] = upper[held] = q[held]
        return _restore(
            self._search(T),
            q,
            lower,
            upper,
            _UNDAMPED,
            steps=_FINISH_STEPS,
            tol=POLISH_TOL,
            max_step=numeric_lm.MAX_STEP,
        )

    def descend(
        self,
        T: np.ndarray,
        q: np.ndarray,
        q_ref: np.ndarray,
        *,
        weights=None,
        tol: float,
        singular: bool = False,
    ) -> np.ndarray:
        """Descend from the solution q toward q_ref along the solutions of T (module docstring).

        Returns a solution (‖e‖ ≤ ``tol`` [m, rad]) at least as near q_ref in the weighted
        norm as q is after restoration; q itself (clipped) when its restoration misses ``tol``.
        ``singular``: restore with :meth:`finish`'s λ = 1e-30 (at a singular root the damped
        restoration stalls above ``tol`` and rejects every step; NumPy path).
        """
        q = np.clip(np.array(q, dtype=float), self.lower, self.upper)
        w = None if weights is None else np.asarray(weights, dtype=float)
        if singular:
            w = np.ones(q.shape[0]) if w is None else w
            return _weighted_descent(
                self._search(T), q, np.asarray(q_ref, dtype=float), w, self.lower, self.upper, tol, _UNDAMPED
            )
        if (w is None or np.all(w == w[0]) and w[0] > 0) and self.lib is not None:
            self._T[...] = T
            self._ref[...] = q_ref
            c = self.chain.ptr
            self.lib.nlm_nearest(
                c["packed"],
                c["lower"],
                c["upper"],
                self._T.ctypes.data,
                1,
                q.ctypes.data,
                self._ref.ctypes.data,
                tol,
                _DESCENT_ITERS,
                self._evals.ctypes.data,
            )
            return q
        search = self._search(T)
        if w is None or np.all(w == w[0]) and w[0] > 0:
            return search.nearest(q, np.asarray(q_ref, dtype=float), tol=tol, max_iter=_DESCENT_ITERS)
        return _weighted_descent(search, q, np.asarray(q_ref, dtype=float), w, self.lower, self.upper, tol)

    def descend_flat(
        self, T: np.ndarray, q: np.ndarray, q_ref: np.ndarray, *, weights=None, tol: float
    ) -> np.ndarray:
        """Descend from the solution q toward q_ref where the solutions of T are more than a curve.

        At a singular pose (the iiwa's aligned corner, σ_min(J) ~ 1e-18 … 1e-12 σ_max) the
        solutions near q form a set of dimension n − r > 1 (r the numerical rank of J:
        singular values above :data:`_FLAT_RANK` σ_max), along which :meth:`descend`'s
        one-dimensional steps creep (1e-6 per call). Each step here is the projected
        gradient δ = −N Nᵀ W (q − q_ref) (N the null basis of J over the joints not pushed out
        of a bound by it; ‖δ‖_∞ ≤ :data:`_RADIUS`), restored by :meth:`finish` with the other
        joints held, and kept when the restored point reaches ‖e‖ ≤ ``tol`` nearer q_ref (δ
        quartered up to :data:`_SETTLE_CUTS` times otherwise). Returns that solution (q itself,
        clipped, when no step is kept); at most :data:`_DESCENT_ITERS` steps.
        """
        q = np.clip(np.array(q, dtype=float), self.lower, self.upper)
        r = np.asarray(q_ref, dtype=float)
        w = np.ones(q.shape[0]) if weights is None else np.asarray(weights, dtype=float)
        search = self._search(T)

        def dist(x):
            return float(w @ (x - r) ** 2)

        best = dist(q)
        for _ in range(_DESCENT_ITERS):
            g = w * (q - r)
            free, N = self._near_null(search, q, g, _FLAT_RANK)
            step = np.zeros(q.shape[0])
            step[free] = -(N @ (N.T @ g[free]))
            if not np.abs(step).max() > _STEP_TINY:
                break
            step *= min(1.0, _RADIUS / float(np.abs(step).max()))
            for _ in range(_SETTLE_CUTS):
                x, err = self.finish(T, np.clip(q + step, self.lower, self.upper), held=~free)
                if err <= tol and dist(x) < best:
                    break
                step *= 0.25
            else:
                break
            q, best = x, dist(x)
        return q

    def _near_null(self, search, q: np.ndarray, g: np.ndarray, rank: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (free (n,) bool, N): the joints −g does not push out of a bound, J's near-null basis there.

        N (free joints, k): the right singular vectors of J(q)[:, free] whose singular values
        are at most ``rank`` σ_max (and its null space).
        """
        free = ~(((q <= self.lower) & (g > 0.0)) | ((q >= self.upper) & (g < 0.0)))
        _, J = search.error_jacobian(q)
        _, sv, Vt = np.linalg.svd(J[:, free])
        return free, Vt[int((sv > rank * sv[0]).sum()) :].T

    def descend_band(
        self, T: np.ndarray, q: np.ndarray, q_ref: np.ndarray, *, weights=None, tol: float
    ) -> np.ndarray:
        """Move the solution q (n,) across its tolerance band toward q_ref (module docstring).

        Returns a configuration within the limits reproducing T to ``tol`` (:meth:`pose_error`,
        [m, rad]) at least as near q_ref in Σ w_j (q_j − r_j)² as q; q (clipped) where no step
        is kept. Joints on a bound that the distance's gradient pushes out of it are held.
        """
        q = np.clip(np.array(q, dtype=float), self.lower, self.upper)
        r = np.asarray(q_ref, dtype=float)
        w = np.ones(q.shape[0]) if weights is None else np.maximum(np.asarray(weights, dtype=float), 0.0)
        search = self._search(T)

        def dist(x):
            return float(w @ (x - r) ** 2)

        best = dist(q)
        if not self.pose_error(T, q[None])[0] <= tol:
            return q
        for _ in range(_BAND_ITERS):
            g = w * (q - r)
            free, N = self._near_null(search, q, g, _BAND_RANK)
            H = N.T @ (w[free, None] * N)
            if not N.shape[1] or not np.linalg.matrix_rank(H) == N.shape[1]:
                break
            step = np.zeros(q.shape[0])
            step[free] = -N @ np.linalg.solve(H, N.T @ g[free])  # argmin of the distance over q + span N
            moved = None
            for _ in range(_BAND_CUTS):
                x = np.clip(q + step, self.lower, self.upper)
                err = float(self.pose_error(T, x[None])[0])
                for _ in range(_BAND_RESTORE):  # back onto e = 0 along the well-conditioned directions
                    e, Jx = search.error_jacobian(x)
                    U, sx, Vx = np.linalg.svd(Jx[:, free], full_matrices=False)
                    k = int((sx > _BAND_RANK * sx[0]).sum())
                    y = x.copy()
                    y[free] += Vx[:k].T @ ((U[:, :k].T @ e) / sx[:k])
                    y = np.clip(y, self.lower, self.upper)
                    err_y = float(self.pose_error(T, y[None])[0])
                    if not err_y < err:
                        break
                    x, err = y, err_y
                if err <= tol and dist(x) < best:
                    moved = x
                    break
                step *= 0.5
            if moved is None:
                break
            q, best = moved, dist(moved)
        return q

    def settle(
        self, T: np.ndarray, q: np.ndarray, q_ref: np.ndarray, *, weights=None, tol: float
    ) -> np.ndarray:
        """Newton on the KKT conditions of min Σ w_j (q_j − r_j)² on the solutions, from the solution q.

        q (7,) a solution of T (4, 4) near a KKT point (the descent's answer), q_ref (7,),
        weights (7,) ≥ 0 or None (all 1; floored at 1e-9 × the largest); module docstring.
        Returns a solution (‖e‖ ≤ ``tol`` [m, rad], within the limits) no farther from q_ref
        than q, or q itself (also for arms with other than 7 joints and at a singular q,
        σ_min(J) ≤ 1e-12 σ_max(J), where the self-motion is not one curve). It stops where
        a Newton step would gain less than 1e-13 rad of distance, or a joint on its bound
        blocks it, or after 12 steps.
        """
        q = np.clip(np.array(q, dtype=float), self.lower, self.upper)
        ref = np.asarray(q_ref, dtype=float)
        if q.shape[0] != 7:
            return q
        w = np.ones(7) if weights is None else np.asarray(weights, dtype=float)
        w = np.maximum(w, _WEIGHT_FLOOR * max(float(w.max()), 1e-300))
        search = self._search(T)
        best, best_d = q, float(w @ (q - ref) ** 2)
        x, prev = q, None  # prev: (x, g, t) of the last step, for the secant
        for _ in range(_SETTLE_ITERS):
            e, J = search.error_jacobian(x)
            t = _tangent(J)
            if t is None:
                break
            if prev is not None and t @ prev[2] < 0.0:
                t = -t  # the same sense along the curve as the last step's (SVD's sign is arbitrary)
            g, h = float(t @ (w * (x - ref))), float(t @ (w * t))
            if prev is not None:
                ds = float(t @ (x - prev[0]))
                if ds != 0.0 and (g - prev[1]) / ds > 0.0:
                    h = (g - prev[1]) / ds
            step = -g / h
            dx = step * t
            up, down = x >= self.upper, x <= self.lower
            if ((up & (dx > 0.0)) | (down & (dx < 0.0))).any():
                break  # a joint on its bound blocks the descent: its multiplier has its sign
            # the step along t stops where a joint meets its bound (the arc's end)
            moving = (dx != 0.0) & ~(up | down)
            reach = np.full(7, np.inf)
            reach[moving] = np.where(dx > 0.0, self.upper - x, self.lower - x)[moving] / dx[moving]
            j = int(np.argmin(reach))
            if reach[j] >= 1.0 and g * g / h <= _SETTLE_GAIN * math.sqrt(best_d):
                break  # a stationary point to ~1e-13 rad of distance (its decrease g²/h over 2√D)
            y, d = self._settle_step(search, x, dx, reach[j], j, ref, w, tol)
            if not d < best_d:
                break
            best, best_d = y, d
            prev = (x, g, t)
            if float(np.abs(y - x).max()) < _STEP_TINY:
                break
            x = y
        return best

    def _settle_step(self, search, x, dx, reach: float, j: int, ref, w, tol: float):
        """Return settle's next point and its distance D, (y, D) (D = inf: none within ``tol``).

        The step dx along the curve, to the arc's end when ``reach`` < 1 (joint j then held on
        its bound), restored onto e = 0; where the restoration misses ``tol`` or does not bring
        q_ref nearer (the curve bends sharply next to a singular configuration, σ_min(J) ~
        1e-8 at the iiwa's aligned corner), a quarter of the step, up to 8 times.
        """
        for _ in range(_SETTLE_CUTS):
            lower, upper = self.lower, self.upper
            y = x + min(reach, 1.0) * dx
            if reach < 1.0:  # the arc's end within the step: e = 0 with q_j on its bound
                y[j] = self.upper[j] if dx[j] > 0.0 else self.lower[j]
                lower, upper = self.lower.copy(), self.upper.copy()
                lower[j] = upper[j] = y[j]
            y, err = _restore(
                search, np.clip(y, lower, upper), lower, upper, _UNDAMPED, steps=_FINISH_STEPS, tol=0.1 * tol
            )
            d = float(w @ (y - ref) ** 2)
            if err <= tol and d < float(w @ (x - ref) ** 2):
                return y, d
            dx, reach = 0.25 * dx, 4.0 * reach
        return x, math.inf

    def into_limits(self, T: np.ndarray, q: np.ndarray, *, tol: float) -> list[np.ndarray]:
        """Follow the solutions of T from q (7,) without the limits to where they enter them.

        Where Newton within the limits stalls short of a solution (joints on their bounds,
        the exact set just outside the box), the exact set near q is reached by undamped
        Gauss–Newton without the limits (:func:`_restore`, boxes of ±1e3 rad), then followed
        along the self-motion (J (6, 7) of full rank: its null vector t) in both senses, steps
        of up to :data:`_TRACE_STEP` rad along t each restored onto e = 0 (quartered, up to 8
        times, where the restoration misses, doubled back after), at most :data:`_TRACE_STEPS`
        steps a sense. Returns the first point of each sense within the
        limits whose ‖e‖ ≤ ``tol`` [m, rad] (0, 1 or 2 rows (7,)); none where J is singular
        (σ_min ≤ 1e-12 σ_max: the self-motion is not one curve) or a restoration misses tol.
        """
        if q.shape[0] != 7:
            return []
        search = self._search(T)
        wide = np.full(7, _TRACE_BOX)
        y, err = _restore(
            search, np.array(q, dtype=float), -wide, wide, _UNDAMPED, steps=_FINISH_STEPS, tol=0.1 * tol
        )
        if not err <= tol:
            return []
        out = []
        for sense in (1.0, -1.0):
            x, prev, h = y, None, _TRACE_STEP
            for _ in range(_TRACE_STEPS):
                _, J = search.error_jacobian(x)
                t = _tangent(J)
                if t is None:
                    break
                t = sense * t if prev is None else (t if t @ prev >= 0.0 else -t)
                for _ in range(_SETTLE_CUTS):  # the step quartered where the curve bends too sharply
                    z, err = _restore(
                        search, x + h * t, -wide, wide, _UNDAMPED, steps=_RESTORE_STEPS, tol=0.1 * tol
                    )
                    if err <= tol:
                        break
                    h *= 0.25
                else:
                    break
                x, prev, h = z, t, min(2.0 * h, _TRACE_STEP)
                if np.all((x >= self.lower) & (x <= self.upper)):
                    out.append(x)
                    break
        return out

    def smallest_singular_value(self, T: np.ndarray, q: np.ndarray) -> float:
        """Return σ_min of the pose Jacobian J(q) (6, n) [m or 1 per rad]: 0 at a singular configuration."""
        _, J = self._search(T).error_jacobian(np.asarray(q, dtype=float))
        return float(np.linalg.svd(J, compute_uv=False)[-1])

    def pose_error(self, T: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """(k,) max(‖Δp‖ [m], max |ΔR|) of each row of Q (k, n) by the arm's Pinocchio FK."""
        Q = np.atleast_2d(Q)
        out = np.empty(Q.shape[0])
        for i, q in enumerate(Q):
            if not np.all(np.isfinite(q)):
                out[i] = math.inf
                continue
            F = self.arm._fk(q)
            out[i] = max(
                float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max())
            )
        return out


def _restore(
    search,
    q,
    lower,
    upper,
    damping: float = _DAMPING,
    *,
    steps: int = _RESTORE_STEPS,
    tol: float = 0.1 * POLISH_TOL,
    max_step: float = math.inf,
) -> tuple[np.ndarray, float]:
    """Gauss–Newton box steps from q onto e = 0 while ‖e‖ decreases: (q, ‖e‖ [m, rad]).

    δ = argmin ½‖J δ − e‖² + ½ λ‖δ‖² (λ = ``damping``) within the limits and |δ_j| ≤
    ``max_step`` [rad], at most ``steps`` steps, until ‖e‖ ≤ ``tol``.
    """
    e, J = search.error_jacobian(q)
    err = float(np.linalg.norm(e))
    for _ in range(steps):
        if err <= tol:
            break
        lb = np.maximum(lower - q, -max_step)
        ub = np.minimum(upper - q, max_step)
        dq = numeric_lm.box_lm_step(J, e, damping, lb, ub)
        q_new = np.clip(q + dq, lower, upper)
        e_new, J_new = search.error_jacobian(q_new)
        err_new = float(np.linalg.norm(e_new))
        if not err_new < err:
            break
        q, e, J, err = q_new, e_new, J_new, err_new
    return q, err


def _tangent(J: np.ndarray) -> np.ndarray | None:
    """Return the unit null vector t (7,) of J (6, 7), or None where σ_min(J) ≤ 1e-8 σ_max(J)."""
    _, sv, Vt = np.linalg.svd(J)
    if not sv[-1] > _SINGULAR_RATIO * sv[0]:
        return None
    return Vt[-1]


def _weighted_step(J, e, d, w, lb, ub) -> np.ndarray:
    """δ with δ_F = argmin ½(d + δ)ᵀW(d + δ) s.t. J_F δ_F = e − J_H δ_H, the joints H held at lb or ub.

    δ_F = −d_F + W_F⁻¹ J_Fᵀ (J_F W_F⁻¹ J_Fᵀ + λ̄ I)⁻¹ (r + J_F d_F), r = e − J_H δ_H; a joint
    whose δ would leave its box joins H (a round at a time).
    """
    n = d.shape[0]
    held = np.zeros(n, dtype=bool)
    dq = np.zeros(n)
    for _ in range(n):
        free = ~held
        if free.any():
            JF = J[:, free]
            winv = 1.0 / w[free]
            r = e - J[:, held] @ dq[held] + JF @ d[free]
            A = (JF * winv) @ JF.T + _DAMPING * np.eye(J.shape[0])
            dq[free] = -d[free] + winv * (JF.T @ np.linalg.solve(A, r))
        leaving = free & ((dq < lb) | (dq > ub))
        if not leaving.any():
            break
        dq = np.clip(dq, lb, ub)
        held |= leaving
    return dq


def _weighted_descent(search, q, q_ref, w, lower, upper, tol, damping: float = _DAMPING) -> np.ndarray:
    """:meth:`Polisher.descend` in the weighted norm (NumPy; weights floored at 1e-9 × max).

    ``damping`` is the restoration's λ (:meth:`Polisher.descend`'s ``singular``).
    """
    w = np.maximum(w, _WEIGHT_FLOOR * max(float(w.max()), 1e-300))

    def dist(x):
        return float(w @ (x - q_ref) ** 2)

    q_r, err_r = _restore(search, q, lower, upper, damping)
    if err_r <= tol:
        q = q_r
    radius, best = _RADIUS, dist(q)
    for _ in range(_DESCENT_ITERS):
        e, J = search.error_jacobian(q)
        dq = _weighted_step(J, e, q - q_ref, w, lower - q, upper - q)
        step = float(np.max(np.abs(dq)))
        if step < _STEP_TINY:
            break
        q_new, err_new = _restore(search, q + np.clip(dq, -radius, radius), lower, upper, damping)
        d_new = dist(q_new)
        if err_new <= tol and d_new < best:
            q, best = q_new, d_new
            radius = min(2.0 * radius, 1.0)
        else:
            radius = 0.25 * min(radius, step)
            if radius < 1e-12:
                break
    return q
