"""Velocity-damper rows for the projection QP, and the proof that each step stays free.

**The rows** (Faverjon & Tournassoud 1987, engaged smoothly). For each proxy pair p of a
:class:`~planner.collision.model.CollisionModel` whose signed distance d_p(θ) [m] is below the
influence distance d_i, with its exact Jacobian J_p = ∂d_p/∂θ (1, n)
(:meth:`~planner.collision.model.CollisionModel.proxy_distances`), the damper's approach speed

    v*(d) = −ξ u / (1 − u|u|³),   u = (d − d_s) / (d_i − d_s)           [m/s]

(ξ [m/s], d_s [m] the safety distance: v* is the damper proper −ξ u to 1 % for u < 0.31, and
v* → −∞ smoothly as d → d_i) bounds the pair's acceleration, not its speed:
d̈ ≥ λ (v*(d) − ḋ), λ = :data:`BRAKE_RATE` [1/s]. Written per step
(ḋ dt ≈ J_p Δθ, the last step θ̇_t = θ_t − θ_{t−1} for ḋ_t dt) that is the row

    J_p Δθ ≥ b_p = min(0, (1 − λdt) J_p θ̇_t + λdt · v*(d_p) dt)      [m per step]

(λdt capped at 1: at dt ≥ 1/λ the row is the velocity damper ḋ ≥ v*, as in the paper; at finer
steps it bounds the acceleration). **The velocity stays continuous as dt → 0.** A
row bounds Δθ − θ̇_t = O(dt²) (an acceleration), so no step jumps the velocity; it becomes
binding only where the free acceleration crosses its bound, and since v* → −∞ at d_i a pair
entering the influence zone at any speed does not bind at once (a velocity-level row
ḋ ≥ −ξ (d − d_s)/(d_i − d_s) would, at ḋ < −ξ, jump the velocity in one step; one that engages
from inactive would kink it). λ ≥ 4 ξ/(d_i − d_s) damps the approach to d_s. The cap at 0 is
where the damper would ask the pair to separate (b_p > 0), which Δθ = 0 does not satisfy;
capped, the row asks only that the pair does not approach, so that
**Δθ = 0 satisfies every row** and, with θ_t within the limits, every bound (0 ∈ [lb, ub]): the
QP is always feasible. A row the QP's box already implies (b_p ≤ min over the box of J_p Δθ) is
left out, and of the others at most ``rows_per_pair`` per exact pair are kept (its nearest proxy
pairs).

**The broadphase by travel.** A proxy pair's distance changes no faster than its spheres move:
a world pair d = φ(c_s) − r_s is 1-Lipschitz in the centre c_s, a self pair
‖c_s − c_t‖ − r_s − r_t in the centres' relative position. Along any motion a centre c on frame
m moves, seen from frame k < m, by at most Σ_{k < j ≤ m} R_j(c) |Δθ_j| (:func:`sphere_weights`:
R_j(c) [m/rad] bounds c's distance from joint j's axis over every configuration). With the
accumulated bounds a_p = Σ_steps of that sum for pair p (k = 0 for a world pair, the other
sphere's frame for a self pair; :func:`pair_keys`) and (d⁰_p, a⁰_p) the last evaluation,
d_p ≥ d⁰_p − (a_p − a⁰_p). A pair is evaluated again only when this bound can fall below d_i:
most pairs are far, and are not touched for many steps.

**The proof of a step** (before it is taken). For the straight segment θ_t → θ_t + Δθ: the pairs
whose bound stays ≥ d_i over it are free on it; the others are evaluated at θ_t + Δθ (d¹) and
bounded on the whole segment by max((ℓ⁰ + d¹ − U)/2, max(ℓ⁰, d¹) − U), ℓ⁰ the bound at θ_t and U
the pair's displacement bound over the step (the same rule as the certificate's windows,
:mod:`planner.collision.certificate`). A proxy bound > the model's margin for every proxy pair of
an exact pair proves that pair's clearance > margin there (the spheres contain the shapes). Where
the proxy cannot (a loose proxy near a surface), the exact pair is measured on the exact geometry
at both ends (coal's distance − :data:`~planner.collision.exact.DISTANCE_TOL`) and bounded the
same way with U_e = Σ_j W_ej |Δθ_j|, W the certificate's weights
(:func:`~planner.collision.certificate.displacement_weights`). A step that is not proven is
refused: the controller halves it (at most :data:`HALVINGS` times) and then stops. The proof is
for the straight segment between the samples, the motion a position-controlled arm is
commanded; the rollout's spline (:meth:`planner.Trajectory.at`) is certified separately
(:meth:`~planner.collision.model.CollisionModel.certify`).

The per-step loops (the scan of the travel bounds, the segment bounds, the rows) run in the
compiled kernel of :mod:`planner.control.row_loops`, which computes the same values as its NumPy
code (the fallback without a C compiler).
"""

from __future__ import annotations

import math

import numpy as np

from planner._checks import MAX_LENGTH, MIN_LENGTH, check_count, check_positive
from planner._silence import silenced
from planner.collision.certificate import displacement_weights
from planner.collision.exact import DISTANCE_TOL
from planner.control.row_loops import RowLoops, library
from planner.errors import InfeasibleProblem, InvalidInput

__all__ = [
    "Damper",
    "sphere_weights",
    "pair_keys",
    "displacements",
    "DEFAULT_XI",
    "DEFAULT_D_INFLUENCE",
    "DEFAULT_D_SAFE",
    "DEFAULT_ROWS_PER_PAIR",
    "HALVINGS",
    "BRAKE_RATE",
]

#: [m/s] ξ: the damper's approach speed ξ (d − d_s)/(d_i − d_s) (away from d_i; module docstring).
DEFAULT_XI = 0.3
#: [m] d_i: proxy pairs closer than this get a row.
DEFAULT_D_INFLUENCE = 0.08
#: [m] d_s: the proxy distance the damper approaches and does not cross.
DEFAULT_D_SAFE = 0.01
#: Rows kept per exact pair (its nearest proxy pairs).
DEFAULT_ROWS_PER_PAIR = 3
#: [1/s] λ: a near pair's acceleration bound is λ (v*(d) − ḋ) (module docstring); ≥ 4ξ/(d_i − d_s)
#: (17 /s for the defaults), so that the approach to d_s is damped; 1/λ = 10 ms, the default dt.
BRAKE_RATE = 100.0
#: Times a step that is not proven free is halved before the controller stops.
HALVINGS = 4


def sphere_weights(arm) -> np.ndarray:
    """Return R (S, n) [m/rad]: R[s, j − 1] ≥ |∂c_s/∂θ_j| for joints j ≤ m_s, 0 for j > m_s.

    For each sphere centre c_s of ``arm.geometry.proxy`` on the frame m_s of its body, at every
    configuration: revolute j < m: |P_j o_{j+1}| + Σ_{i=j+2}^{m} |o_i| + Σ_{prismatic i ∈ (j, m]}
    max|θ_i| + |c| (the distance from joint j's axis, P_j = I − u_j u_jᵀ, of a point reached from
    joint j + 1's origin through the later offsets o_i, c in frame m); j = m: |P_m c|; prismatic
    j: 1 [m/m]. The rule of :func:`planner.collision.certificate.displacement_weights`, for points.
    """
    geometry = arm.geometry
    proxy = geometry.proxy
    joints = arm.joints
    offsets = np.array([np.linalg.norm(j.placement[:3, 3]) for j in joints])
    prismatic = np.array([not j.revolute for j in joints])
    stroke = np.where(prismatic, np.maximum(np.abs(arm.lower), np.abs(arm.upper)), 0.0)
    eye = np.eye(3)
    R = np.zeros((len(proxy), arm.n))
    for s in range(len(proxy)):
        m, c = geometry.bodies[int(proxy.body[s])].joint, proxy.centers[s]
        for j in range(1, m + 1):
            joint = joints[j - 1]
            if not joint.revolute:
                R[s, j - 1] = 1.0
                continue
            P = eye - np.outer(joint.axis, joint.axis)
            if j == m:
                R[s, j - 1] = float(np.linalg.norm(P @ c))
                continue
            R[s, j - 1] = (
                float(np.linalg.norm(P @ joints[j].placement[:3, 3]))
                + float(np.sum(offsets[j + 1 : m]))
                + float(np.sum(stroke[j:m]))
                + float(np.linalg.norm(c))
            )
    return R


def pair_keys(model) -> np.ndarray:
    """Return key (P,): for each proxy pair, the flat index t·(n + 1) + k into :func:`displacements`.

    The moving sphere t and the frame k it is seen from: a world pair (sphere s on frame m, a
    fixed object) t = s, k = 0; a self pair (spheres on frames m_s ≤ m_t) t the later one, k = m_s.
    The pair's distance changes by at most D[t, k] = Σ_{k < j ≤ m_t} R[t, j − 1] |Δθ_j| over a
    segment Δθ (0 for a sphere on the base against the world, and for spheres on one frame).
    """
    geometry = model.arm.geometry
    frame = np.array([geometry.bodies[int(b)].joint for b in geometry.proxy.body], dtype=np.int64)
    n1 = model.arm.n + 1
    key = np.empty(len(model.proxy_pairs), dtype=np.int64)
    for p, pair in enumerate(model.proxy_pairs):
        if pair.kind == "world":
            key[p] = pair.a * n1
        else:
            s, t = sorted((pair.a, pair.b), key=lambda i: frame[i])
            key[p] = t * n1 + frame[s]
    return key


def displacements(R: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Return D (S, n + 1): D[t, k] = Σ_{j > k} R[t, j − 1] size_j, the bounds of :func:`pair_keys`.

    ``size`` (n,) = |Δθ| [rad] of a segment; D[:, n] = 0.
    """
    D = np.zeros((R.shape[0], R.shape[1] + 1))
    np.cumsum((R * size)[:, ::-1], axis=1, out=D[:, -2::-1])
    return D


def check_damper(xi, d_influence, d_safe, rows_per_pair) -> tuple[float, float, float, int]:
    """Validate ξ [m/s], d_i, d_s [m] (0 ≤ d_s < d_i ≤ MAX_LENGTH) and the rows per exact pair.

    None takes the default (:data:`DEFAULT_XI`, :data:`DEFAULT_D_INFLUENCE`,
    :data:`DEFAULT_D_SAFE`, :data:`DEFAULT_ROWS_PER_PAIR`).
    """
    xi = check_positive(DEFAULT_XI if xi is None else xi, "xi [m/s]", min=MIN_LENGTH, max=MAX_LENGTH)
    d_i = check_positive(
        DEFAULT_D_INFLUENCE if d_influence is None else d_influence,
        "d_influence [m]",
        min=MIN_LENGTH,
        max=MAX_LENGTH,
    )
    d_s = DEFAULT_D_SAFE if d_safe is None else d_safe
    d_s = check_positive(d_s, "d_safe [m]", min=0.0, max=MAX_LENGTH) if d_s != 0 else 0.0
    if not d_s < d_i:
        raise InvalidInput(f"d_safe = {d_s:g} m must be below d_influence = {d_i:g} m")
    rows = check_count(
        DEFAULT_ROWS_PER_PAIR if rows_per_pair is None else rows_per_pair, "rows_per_pair", min=1, cap=10_000
    )
    return xi, d_i, d_s, rows


class Damper:
    """The damper rows and the step proofs of one rollout (module docstring).

    Parameters
    ----------
    model : CollisionModel
        Of the controller's arm; its ``margin`` [m] is the clearance every step must keep.
    xi, d_influence, d_safe : float
        ξ [m/s], d_i, d_s [m] (:func:`check_damper`).
    rows_per_pair : int
        Rows kept per exact pair.
    dt : float
        [s] The controller's step.
    weights : tuple, optional
        (:func:`sphere_weights`, :func:`pair_keys`, the exact pairs' displacement weights (E, n))
        when the controller has them already (they depend on the model only).

    Attributes
    ----------
    evaluations : int
        Proxy pairs evaluated (distance and Jacobian) over the rollout.
    exact_checks : int
        Exact pair distances measured by the step proofs.
    unproven : str
        Why the last refused step was not proven free.
    """

    def __init__(self, model, *, xi, d_influence, d_safe, rows_per_pair, dt, weights=None) -> None:
        self.model = model
        arm = model.arm
        self.margin = float(model.margin)
        self.xi, self.d_i, self.d_s, self.rows_per_pair = xi, d_influence, d_safe, rows_per_pair
        self.lag = min(1.0, BRAKE_RATE * dt)  # λ dt
        self.keep = 1.0 - self.lag
        self.gain = self.lag * xi * dt  # λdt · ξ dt: b's damper part is gain · v*(d)/ξ
        self.inv_span = 1.0 / (d_influence - d_safe)
        if weights is None:
            weights = (
                sphere_weights(arm),
                pair_keys(model),
                displacement_weights(model, arm.lower, arm.upper),
            )
        self.R, self.key, self.W = weights
        # each exact pair's proxy pairs are consecutive in model.proxy_pairs: exact_of is non-decreasing
        self.exact_of = np.array([p.pair for p in model.proxy_pairs], dtype=np.int64)
        P = len(model.proxy_pairs)
        moves = np.zeros(self.R.shape[0] * (arm.n + 1), dtype=bool)
        moves[: moves.size] = displacements(self.R, np.ones(arm.n)).ravel() > 0.0
        self.moving = np.flatnonzero(moves[self.key])  # pairs whose distance can change
        self.n = arm.n
        self.kernel = model.kernel
        self.acc = np.zeros(self.R.shape[0] * (arm.n + 1))  # accumulated bounds, flat (S·(n + 1),)
        self.due = np.full(P, np.inf)  # a_p at which the pair's bound may reach d_i: a⁰ + d⁰ − d_i
        rule = (d_influence, d_safe, self.inv_span, self.gain, self.keep, rows_per_pair)
        # the pairs evaluated at θ_t, their d and J: loops.current, current_d, current_J
        self.loops = RowLoops(
            self.R, self.key, self.exact_of, self.acc, self.due, library(), rule=rule, margin=self.margin
        )
        self.stale = False
        self.exact_now: dict[int, float] = {}  # exact pair → ℓ at θ_t
        self.evaluations = self.exact_checks = 0
        self.active_steps = self.max_rows = 0
        self.min_distance = math.inf  # smallest proxy distance evaluated
        self.min_bound = math.inf  # smallest proven clearance bound over the segments
        self.unproven = ""

    # -- evaluations --------------------------------------------------------------------------
    def _evaluate(self, q: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d, J) of the proxy pairs ``idx`` (int32) at q (a checked, contiguous float (n,))."""
        out = self.kernel.distances(q, idx)
        if out is None:  # not finite or beyond the bound: the public method says why
            self.model.proxy_distances(q, pairs=idx)
            raise InvalidInput(f"q: the collision model refused {q.tolist()}")
        self.evaluations += idx.size
        return out

    def _store(self, idx: np.ndarray, d: np.ndarray, J: np.ndarray, a: np.ndarray) -> None:
        """Record the evaluation (d, J) of pairs ``idx`` at accumulated bounds a; the current set."""
        due = a + d
        due -= self.d_i
        self.due[idx] = due
        self.loops.refresh()
        self.loops.set_current(idx, d, J)

    def _exact(self, q: np.ndarray, pairs) -> dict[int, float]:
        """ℓ_e = coal's distance − DISTANCE_TOL of the exact pairs at q (a proven lower bound)."""
        exact = self.model.exact
        with silenced():
            exact.place(q)
            out = {int(e): float(exact.distance(int(e))) - DISTANCE_TOL for e in pairs}
        self.exact_checks += len(out)
        return out

    # -- the rollout --------------------------------------------------------------------------
    def start(self, q0: np.ndarray) -> None:
        """Check that q0 is free on the exact model and evaluate every moving pair there.

        Raises InfeasibleProblem when q0 is in contact (closer than the margin).
        """
        if self.model.in_collision(q0):
            raise InfeasibleProblem(
                f"q0 is in collision on the exact model (a pair closer than the margin "
                f"{self.margin:g} m): the controller cannot start there",
                status="start_in_collision",
            )
        idx = self.moving.astype(np.int32)
        d, J = self._evaluate(q0, idx)
        self.min_distance = min(self.min_distance, float(d.min(initial=np.inf)))
        self._store(idx, d, J, self.acc[self.key[idx]])

    def rows(
        self, theta: np.ndarray, velocity: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return the damper rows (A (R, n), b (R,)) at θ_t: A Δθ ≥ b (module docstring).

        ``velocity`` (n,) is the last step θ̇_t = θ_t − θ_{t−1} [rad per step]; ``lb``, ``ub`` (n,)
        the QP's box on Δθ: a row the box implies (b ≤ min over the box of J_p Δθ) is left out.
        The pairs that may be within d_i at θ_t are those evaluated there (by the last
        :meth:`admit`, or :meth:`start`); after a perturbation, the ones it brought in range
        are evaluated first.
        """
        if self.stale:  # a perturbation moved the arm: evaluate what may have come in range
            a = self.acc[self.key]
            due = np.flatnonzero(a >= self.due).astype(np.int32)
            d, J = self._evaluate(theta, due)
            self.min_distance = min(self.min_distance, float(d.min(initial=np.inf)))
            self._store(due, d, J, a[due])
            self.stale = False
        A, b = self.loops.rows(velocity, lb, ub)
        if b.size:
            self.active_steps += 1
            self.max_rows = max(self.max_rows, int(b.size))
        return A, b

    def admit(self, theta: np.ndarray, step: np.ndarray) -> bool:
        """Prove the segment θ_t → θ_t + Δθ free on the exact model; if so, take it (the state moves).

        Returns False, with the reason in :attr:`unproven`, when it is not proven.
        """
        loops = self.loops
        m = loops.scan(theta, step)
        cand, q1 = loops.cand[:m], loops.q1
        d1, J1 = self._evaluate(q1, cand)
        least, nearest, taken = loops.segment(d1, J1)
        self.min_distance = min(self.min_distance, nearest)
        bound = min(self.d_i, least)
        if taken:  # proven on the proxy alone, and taken
            self.min_bound = min(self.min_bound, bound)
            self.exact_now = {}
            return True
        # the proxy cannot prove these exact pairs: measure them exactly
        seg = loops.seg[:m]
        weak = seg <= self.margin
        bound = min(self.d_i, float(seg[~weak].min(initial=np.inf)))
        pairs = np.unique(self.exact_of[cand[weak]])
        missing = [int(e) for e in pairs if int(e) not in self.exact_now]
        if missing:
            self.exact_now.update(self._exact(theta, missing))
        exact_next = self._exact(q1, pairs)
        for e, U_e in zip(pairs, self.W[pairs] @ np.abs(step), strict=True):
            la, lb = self.exact_now[int(e)], exact_next[int(e)]
            seg_e = max(0.5 * (la + lb - U_e), max(la, lb) - U_e)
            if not seg_e > self.margin:
                names = self.model.pairs[int(e)].names
                self.unproven = (
                    f"no step is proven free: pair {names[0]}–{names[1]} (exact bound "
                    f"{seg_e * 1e3:.3g} mm over the step, margin {self.margin * 1e3:g} mm)"
                )
                return False
            bound = min(bound, seg_e)
        self.min_bound = min(self.min_bound, bound)
        loops.commit(d1, J1)
        self.exact_now = exact_next
        return True

    def displaced(self, dq: np.ndarray, theta: np.ndarray) -> bool:
        """Account for a perturbation Δq (the arm moved to θ); False when θ is in contact."""
        self.acc += displacements(self.R, np.abs(dq)).ravel()  # in place: the loops hold it
        self.exact_now = {}
        self.stale = True
        return not self.model.in_collision(theta)

    def record(self) -> dict:
        """Return the rollout's collision record (see :meth:`MultiReferential.reach`)."""
        return {
            "xi": self.xi,
            "d_influence": self.d_i,
            "d_safe": self.d_s,
            "rows_per_pair": self.rows_per_pair,
            "margin": self.margin,
            "proxy_pairs": int(self.key.size),
            "exact_pairs": int(self.W.shape[0]),
            "active_steps": self.active_steps,
            "max_rows": self.max_rows,
            "evaluations": self.evaluations,
            "exact_checks": self.exact_checks,
            "min_proxy_distance": None if math.isinf(self.min_distance) else self.min_distance,
            "min_clearance_bound": None if math.isinf(self.min_bound) else self.min_bound,
        }
