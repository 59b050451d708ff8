"""How far a closed-form branch moves in joint space along its redundancy parameter: a proved bound.

A closed form (:class:`~planner.ik.ArmarIK`, :class:`~planner.ik.PandaIK`,
:class:`~planner.ik.SrsIK`) gives, for a hand pose T, branches q(t) of solutions along a scalar
redundancy parameter t (θ1, q7, the arm angle ψ). On a branch the pose is fixed and t(q) = t, so

    J(q) q' = 0,   c(q)ᵀ q' = 1      (q' = dq/dt)

with J the arm's 6 × 7 Jacobian and c the parameter's gradient on the self-motion: the unit
vector of joint k when t is joint k (θ1: k = 1, q7: k = 7), and for the arm angle
c = (uᵀω₁(q), uᵀω₂(q), uᵀω₃(q), 0, 0, 0, 0), u the unit shoulder–wrist axis and ω_j the world
axes of the shoulder joints (the shoulder turns about u at the rate ψ'). Stacking,

    G(q) q' = e₇,   G = [J_lin / L; J_ang; cᵀ]   (7 × 7),

with the linear rows of J taken at a point p fixed to the last link (joint 7's origin; any such
point gives the same null space) and scaled by a length L [m].

**The bound (a proof).** Let L_G bound the Lipschitz constant of G: ‖G(q) − G(q̄)‖₂ ≤
L_G ‖q − q̄‖₂ (:func:`lipschitz`). Take a sample q̄ = q(a) with σ̄ = σ_min(G(q̄)) and speed
v̄ = G(q̄)⁻¹e₇, and r < σ̄ / L_G. In the ball ‖q − q̄‖ ≤ r, σ_min(G(q)) ≥ σ̄ − L_G r (Weyl), and
v(q) − v̄ = G(q)⁻¹ (G(q̄) − G(q)) v̄ gives

    ‖v(q)‖ ≤ S(r) = ‖v̄‖ σ̄ / (σ̄ − L_G r).

If h S(r) ≤ r, the branch stays in the ball for |t − a| ≤ h: otherwise let t* be the first
parameter at which ‖q(t*) − q̄‖ = r; the speed is ≤ S(r) before it, so r ≤ |t* − a| S(r) < h S(r)
≤ r, a contradiction. The least r with r (σ̄ − L_G r) ≥ h ‖v̄‖ σ̄ is

    r(h) = (σ̄ − √(σ̄² − 4 L_G h ‖v̄‖ σ̄)) / (2 L_G),   real for h ≤ h_max = σ̄ / (4 L_G ‖v̄‖).

So every configuration of the branch over [a − h, a + h] is within r(h) of q̄ (:func:`radius`),
provided the branch is continuous there (it is the closed form's continuous solution of the
equations above: G is invertible on the ball, and the implicit-function theorem makes the
branch the C¹ solution of G q' = e₇). :func:`tube` checks that consecutive samples are within the
bound (a jump of the closed form's branch shows as a violation and is left out).

**L_G.** Column i of [J_lin/L; J_ang] is ξ_i = (u_i × (p − o_i) / L, u_i) (revolute joints).
Along a unit direction d: a joint k ≤ i turns column i rigidly, ∂ξ_i = (ω × a_i, ω × u_i) with
‖ω‖ ≤ Σ_{k≤i} |d_k| ≤ √i; a joint k > i moves p only, by ‖Σ_{k>i} d_k u_k × (p − o_k)‖ ≤
√(Σ_{k>i} ρ_k²). Here ρ_i ≥ dist(p, axis i) for every q: the sum of the joint placements'
offsets from joint i + 1 to joint 7. So ‖∂ξ_i[d]‖² ≤ (√i ρ_i / L + √(Σ_{k>i} ρ_k²) / L)² + i, and
L_G² = Σ_i of that + L_c² (L_c: the row c's constant, 0 for a joint, √3 for the arm angle). The
Frobenius norm bounds the spectral one.

**The SRS arm angle: a G without the task rows.** On an arm that is SRS (axes 1–3 meet at the
shoulder, 5–7 at the wrist; the collision-free intervals take it for :attr:`SrsParams.misfit` ≤
1e-14, ``collision_free.SPLIT_MISFIT``: a URDF's rounding) the arm angle's branch turns
the shoulder frame about the fixed shoulder–wrist axis u, R₀₃(ψ) = Rot(u, ψ) R₀₃(0), keeps θ4
(fixed by |W − S|) and holds the hand still. So its world angular velocities are u from joints
1–3 and 0 from the whole chain: with J_s = [ω₁ ω₂ ω₃] and J_w = [ω₅ ω₆ ω₇] the world axes,

    G̃(q) q' = (u; −u),   G̃ = diag(J_s, J_w)   (6 × 6 on joints 1–3, 5–7; q₄' = 0).

The bound above holds with G̃ for G (its right-hand side is constant too), σ̄ = σ_min(G̃) =
min(σ_min(J_s), σ_min(J_w)) and the same ‖v̄‖ (the same q'). An axis ω_i turns only with the
joints before it, ‖∂ω_i[d]‖ ≤ Σ_{k<i} |d_k| ≤ √(i − 1) ‖d‖ (1-based i), so L_G̃² = Σ_{i ∈ {1,2,3,5,6,7}}
(i − 1) = 18, whatever the link lengths (:func:`split_lipschitz`). G̃ is singular only where a
spherical joint is (θ2 or θ6 at 0), not at the stretched elbow, where the task rows of J lose
rank and σ_min(G) ~ |θ4|: on the iiwa 7 at θ4 = 1e-3 the widest certified half-cell h_max is
5e-3 rad with G̃ against 1.6e-6 with G, 2.5e-2 against 5.6e-3 at a random pose
(:meth:`SelfMotion.of_srs_arm_angle`).

What is proved and what is not: the bound is exact arithmetic up to the stated rounding
allowances (σ̄ is reduced by 10⁻¹², r grown by 10⁻¹²); it needs a revolute arm and the branch's
continuity between samples (checked as above, not proved); for an SRS arm that is SRS only to
rounding (:attr:`SrsParams.misfit` > 0) the arm-angle row is that of the ideal arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInput
from planner.kinematics.chain import revolute_frames

__all__ = ["SelfMotion", "Tube", "lipschitz", "radius", "split_lipschitz", "tube"]

#: Length scale L [m] of the linear rows of G (the arms here reach about a metre).
SCALE = 1.0
#: Rounding allowances of the bound: σ̄ is reduced, r is grown, by this much.
_ROUND = 1e-12
#: Up to this many configurations the Jacobians come from Pinocchio one by one.
_FEW = 8


def _offsets(arm) -> np.ndarray:
    """|t_j| (n,): the length of each joint placement's translation [m]."""
    return np.array([float(np.linalg.norm(j.placement[:3, 3])) for j in arm.joints])


def lipschitz(arm, *, row_constant: float = 0.0, scale: float = SCALE) -> float:
    """Return L_G, a Lipschitz constant of G(q) = [J_lin/L; J_ang; cᵀ] in ‖·‖₂ (module notes).

    ``row_constant`` is the constant of the row c (0 for a joint parameter, √3 for the arm
    angle); ``scale`` is L [m]. The point p of the linear rows is joint n's origin.
    """
    if not all(j.revolute for j in arm.joints):
        raise InvalidInput(f"{arm!r}: the self-motion bound needs revolute joints only")
    off = _offsets(arm)
    n = arm.n
    rho = np.array([off[i + 1 :].sum() for i in range(n)])  # dist(p, axis i) ≤ Σ_{m>i} |t_m|
    total = row_constant**2
    for i in range(n):
        omega = math.sqrt(i + 1)
        moved = math.sqrt(float(np.sum(rho[i + 1 :] ** 2)))
        total += (omega * rho[i] / scale + moved / scale) ** 2 + omega**2
    return math.sqrt(total) * (1.0 + _ROUND)


#: The SRS arm angle's G̃ (module notes): its blocks' joints (0-based), shoulder and wrist.
SHOULDER, WRIST = (0, 1, 2), (4, 5, 6)


def split_lipschitz() -> float:
    """Return L_G̃ = √18, a Lipschitz constant of G̃(q) = diag(J_s, J_w) in ‖·‖₂ (module notes).

    The world axis ω_i (0-based i) turns only with the i joints before it: ‖∂ω_i[d]‖ ≤ √i ‖d‖,
    so L_G̃² = Σ_{i ∈ SHOULDER ∪ WRIST} i.
    """
    return math.sqrt(float(sum(SHOULDER) + sum(WRIST))) * (1.0 + _ROUND)


def jacobians(arm, Q: np.ndarray) -> np.ndarray:
    """World-aligned Jacobians (N, 6, n) of joint n's origin at configurations Q (N, n).

    Rows: linear velocity of the point [m/rad], then angular velocity; columns
    (u_j × (p − o_j), u_j) for revolute joints. Pinocchio's joint Jacobian for a few rows, a
    vectorized product of the placements for many.
    """
    N, n = Q.shape
    if N <= _FEW:
        import pinocchio as pin

        model, data = arm._model, arm.data
        out = np.empty((N, 6, n))
        for k in range(N):
            pin.computeJointJacobians(model, data, Q[k])
            out[k] = pin.getJointJacobian(model, data, n, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return out
    origins, axes, _, o = revolute_frames(arm, Q)
    J = np.empty((N, 6, n))
    J[:, :3] = np.swapaxes(np.cross(axes, o[:, None, :] - origins), 1, 2)
    J[:, 3:] = np.swapaxes(axes, 1, 2)
    return J


@dataclass(frozen=True)
class SelfMotion:
    """The speed bound of one solver's branches: L_G and the row c.

    Attributes
    ----------
    arm : Arm
        A 7-joint revolute arm.
    joint : int or None
        The parameter's joint index (0-based) when t is a joint angle, else None.
    axis : ndarray (3,) or None
        The unit shoulder–wrist axis u when t is the arm angle (then ``joint`` is None).
    lipschitz : float
        L_G of :func:`lipschitz` (L_G̃ of :func:`split_lipschitz` when ``split``).
    split : bool
        The SRS arm angle's G̃ = diag(J_s, J_w) instead of G (module notes).
    """

    arm: object
    joint: int | None
    axis: np.ndarray | None
    lipschitz: float
    split: bool = False

    @classmethod
    def of_joint(cls, arm, joint: int) -> SelfMotion:
        """Return the bound for the parameter joint ``joint`` (0-based) itself."""
        return cls(arm, int(joint), None, lipschitz(arm))

    @classmethod
    def of_arm_angle(cls, arm, axis: np.ndarray) -> SelfMotion:
        """Return the bound for the arm angle about the unit shoulder–wrist ``axis`` (3,)."""
        u = np.asarray(axis, dtype=float)
        return cls(arm, None, u / np.linalg.norm(u), lipschitz(arm, row_constant=math.sqrt(3.0)))

    @classmethod
    def of_srs_arm_angle(cls, arm, axis: np.ndarray) -> SelfMotion:
        """Return the G̃ bound for the arm angle about ``axis`` (3,) of an exactly SRS arm (module notes).

        The caller vouches for the structure (axes 1–3 and 5–7 meeting in points, as
        :class:`~planner.ik.SrsIK` finds them to its misfit); the tube's sample check still
        catches a branch that is not this one.
        """
        if arm.n != 7:
            raise InvalidInput(f"{arm!r}: the SRS arm-angle bound needs 7 joints, got {arm.n}")
        u = np.asarray(axis, dtype=float)
        return cls(arm, None, u / np.linalg.norm(u), split_lipschitz(), split=True)

    def speeds(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return σ̄ (N,) = σ_min(G(q)) less the rounding allowance, and v̄ (N, 7) = G⁻¹e₇.

        At configurations Q (N, 7) of a branch. σ̄ ≤ 0 where G is singular (v̄ then NaN). With
        ``split``, σ̄ = σ_min(G̃) and v̄ solves G̃ v̄ = (u; −u), v̄₄ = 0.
        """
        N = Q.shape[0]
        J = jacobians(self.arm, Q)
        if self.split:
            return self._split_speeds(J)
        G = np.zeros((N, 7, 7))
        G[:, :3] = J[:, :3] / SCALE
        G[:, 3:6] = J[:, 3:]
        if self.joint is not None:
            G[:, 6, self.joint] = 1.0
        elif self.axis is not None:
            G[:, 6, :3] = np.einsum("k,nkj->nj", self.axis, J[:, 3:, :3])
        sigma = np.linalg.svd(G, compute_uv=False)[:, -1]
        sigma = sigma - _ROUND * (1.0 + np.linalg.norm(G, axis=(1, 2)))
        v = np.full((N, 7), np.nan)
        good = sigma > 0
        if good.any():
            e = np.zeros((int(good.sum()), 7, 1))
            e[:, 6] = 1.0
            v[good] = np.linalg.solve(G[good], e)[..., 0]
        return sigma, v

    def _split_speeds(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """σ̄ and v̄ of G̃ = diag(J_s, J_w) from the Jacobians J (N, 6, 7)."""
        Js, Jw = J[:, 3:, list(SHOULDER)], J[:, 3:, list(WRIST)]
        sigma = np.minimum(*(np.linalg.svd(M, compute_uv=False)[:, -1] for M in (Js, Jw)))
        norm = np.sqrt(np.sum(Js * Js, axis=(1, 2)) + np.sum(Jw * Jw, axis=(1, 2)))
        sigma = sigma - _ROUND * (1.0 + norm)
        v = np.full((J.shape[0], 7), np.nan)
        good = sigma > 0
        if good.any():
            assert self.axis is not None  # of_srs_arm_angle sets it
            u = np.broadcast_to(self.axis, (int(good.sum()), 3))[..., None]
            v[good] = 0.0
            v[np.ix_(good, SHOULDER)] = np.linalg.solve(Js[good], u)[..., 0]
            v[np.ix_(good, WRIST)] = np.linalg.solve(Jw[good], -u)[..., 0]
        return sigma, v


def step_limit(sigma, speed, lip: float):
    """Return h_max = σ̄ / (4 L_G ‖v̄‖): the widest half-cell the bound certifies about a sample."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sigma > 0, sigma / (4.0 * lip * speed), 0.0)


def radius(h, sigma, speed, lip: float):
    """Return r(h) [rad] (module notes): the ball about the sample that holds the branch for |t − a| ≤ h.

    ``h`` ≤ h_max (:func:`step_limit`); NaN beyond.
    """
    with np.errstate(invalid="ignore"):
        disc = sigma * sigma - 4.0 * lip * h * speed * sigma
        r = (sigma - np.sqrt(disc)) / (2.0 * lip)
        # the root's cancellation for small h: the same root as 2 h‖v‖σ / (σ + √disc)
        r = np.minimum(r, 2.0 * h * speed * sigma / (sigma + np.sqrt(disc)))
    return r * (1.0 + _ROUND) + _ROUND


@dataclass(frozen=True)
class Tube:
    """Cells [t_k, t_{k+1}] of one branch interval, each within a ball about a configuration.

    Attributes
    ----------
    t : ndarray (m + 1,)
        The cell ends [rad], increasing.
    center : ndarray (m, 7)
        Each cell's ball centre: the branch at one of its ends [rad].
    at : ndarray (m,) of int
        Which end the centre is: 0 (t_k) or 1 (t_{k+1}).
    radius : ndarray (m,)
        The ball radius [rad]: ‖q(t) − center_k‖₂ ≤ radius_k on the whole cell; NaN where the
        cell is not proved (a singular stretch, or a jump of the branch).
    q : ndarray (m + 1, 7)
        The branch at the cell ends (NaN where it is not found).
    """

    t: np.ndarray
    center: np.ndarray
    at: np.ndarray
    radius: np.ndarray
    q: np.ndarray

    @property
    def proved(self) -> np.ndarray:
        """(m,) bool: the cells whose ball is proved."""
        return np.isfinite(self.radius)


def _cell_bounds(ta, tb, qa, qb, ends, lip):
    """Per cell: (ok, at, radius) from the better end, with the samples' consistency check.

    ``ends``: per end, (σ̄, ‖v̄‖, h_max) of its samples (:func:`_speeds`).
    """
    h = tb - ta
    out_r = np.full(h.shape, np.nan)
    out_at = np.zeros(h.shape, dtype=np.int64)
    gap = np.linalg.norm(qb - qa, axis=1)
    for end, (s, speed, h_max) in enumerate(ends):
        fits = np.isfinite(speed) & (h <= h_max)
        r = np.where(fits, radius(np.where(fits, h, 0.0), s, speed, lip), np.nan)
        better = fits & (gap <= r) & ~(np.isfinite(out_r) & (out_r <= r))
        out_r = np.where(better, r, out_r)
        out_at = np.where(better, end, out_at)
    return np.isfinite(out_r), out_at, out_r


def tube(
    evaluate, motion: SelfMotion, lo: float, hi: float, *, max_step: float, min_step: float, max_cells: int
) -> Tube:
    """Cover [lo, hi] by cells whose branch configurations are proved within a ball (module notes).

    ``evaluate(t (m,)) -> Q (m, 7)`` gives the branch (NaN rows where it has none). Cells start
    no wider than ``max_step`` and are halved (in vectorized rounds) until the bound certifies
    them from one end and the other end's sample lies in that ball; a cell that would need to be
    narrower than ``min_step`` is left unproved (radius NaN), as are all cells beyond
    ``max_cells``, and so is a cell whose both ends certify less than ``min_step`` (h_max <
    ``min_step`` at both: so near a singular configuration that no cell with either end could be
    proved from it; a halving could only be proved from its new middle sample). That last rule
    gives up only completeness, not soundness: every cell returned proved is proved. It makes
    a branch singular all along (the SRS stretched elbow, where σ_min(G) ~ θ4 on the whole
    self-motion) cost one round instead of halvings down to ``min_step`` (the iiwa 7 at θ4 =
    1e-7 and 0: 14–15 s → 0.09 s of CPU for ``intervals(T, collision=)``, the same answer).
    """
    m0 = max(1, math.ceil((hi - lo) / max_step)) if hi > lo else 1
    pts_t = np.linspace(lo, hi, m0 + 1)
    pts_q = evaluate(pts_t)
    pts_s, pts_v, pts_h = _speeds(motion, pts_q)  # σ̄, ‖v̄‖, h_max of every sample
    a, b = np.arange(m0), np.arange(1, m0 + 1)  # the cells to decide: indices into the point arrays
    done_a, done_b, done_at, done_r = [], [], [], []
    n_done = 0
    while a.size:
        ends = [(pts_s[i], pts_v[i], pts_h[i]) for i in (a, b)]
        ok, at, r = _cell_bounds(pts_t[a], pts_t[b], pts_q[a], pts_q[b], ends, motion.lipschitz)
        # in the cells' order, each one before the k-th is kept or split: the k-th is split while
        # n_done + k < max_cells; a cell whose both ends certify less than min_step is not split
        # (hopeless: no cell of this tube with such an end can be proved from it)
        narrow = pts_t[b] - pts_t[a] < 2.0 * min_step
        hopeless = (pts_h[a] < min_step) & (pts_h[b] < min_step)
        split = ~ok & ~narrow & ~hopeless & (n_done + np.arange(a.size) < max_cells)
        keep = ~split
        done_a.append(a[keep])
        done_b.append(b[keep])
        done_at.append(np.where(ok[keep], at[keep], 0))
        done_r.append(np.where(ok[keep], r[keep], math.nan))
        n_done += int(keep.sum())
        if not split.any():
            break
        sa, sb = a[split], b[split]
        mid = 0.5 * (pts_t[sa] + pts_t[sb])
        Qm = evaluate(mid)
        Sm, Vm, Hm = _speeds(motion, Qm)
        im = pts_t.size + np.arange(mid.size)
        pts_t = np.concatenate([pts_t, mid])
        pts_q = np.concatenate([pts_q, Qm])
        pts_s = np.concatenate([pts_s, Sm])
        pts_v = np.concatenate([pts_v, Vm])
        pts_h = np.concatenate([pts_h, Hm])
        a = np.column_stack([sa, im]).ravel()
        b = np.column_stack([im, sb]).ravel()
    ca, cb = np.concatenate(done_a), np.concatenate(done_b)
    cat, cr = np.concatenate(done_at), np.concatenate(done_r)
    order = np.argsort(pts_t[ca], kind="stable")
    ca, cb, cat, cr = ca[order], cb[order], cat[order], cr[order]
    return Tube(
        np.append(pts_t[ca], pts_t[cb[-1]]),
        pts_q[np.where(cat == 1, cb, ca)],
        cat.astype(np.int64),
        cr,
        np.vstack([pts_q[ca], pts_q[cb[-1]][None]]),
    )


def _speeds(motion: SelfMotion, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """σ̄, ‖v̄‖ and h_max (:func:`step_limit`) at the rows of Q (:meth:`SelfMotion.speeds`).

    Where a row does not exist (NaN), or G is singular there: σ̄ = 0, ‖v̄‖ NaN, h_max 0.
    """
    S = np.zeros(Q.shape[0])
    V = np.full(Q.shape, np.nan)
    fin = np.isfinite(Q).all(axis=1)
    if fin.any():
        S[fin], V[fin] = motion.speeds(Q[fin])
    speed = np.linalg.norm(V, axis=1)
    with np.errstate(invalid="ignore"):
        return S, speed, np.where(np.isfinite(speed), step_limit(S, speed, motion.lipschitz), 0.0)
