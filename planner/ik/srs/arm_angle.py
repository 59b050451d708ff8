"""The closed form of an SRS arm in the arm angle ψ (after Shimizu et al. 2008, Section 3).

With the product of exponentials T(q) = e^{ξ1 θ1} ⋯ e^{ξ7 θ7} M (see
:mod:`planner.ik.srs.structure`), G = T M⁻¹ and the wrist centre W = G W0:

* the elbow: |S − e^{ξ4 θ4} W0| = |W − S| fixes θ4 = δ4 + GC4·acos(K/ρ4) (Paden–Kahan
  subproblem 3), and v4 = e^{ξ4 θ4} W0 − S is the shoulder-to-wrist vector before the
  shoulder turns;
* the shoulder rotation R03 = R(ω1, θ1) R(ω2, θ2) R(ω3, θ3) maps v4 to w = W − S; every
  such rotation is R_ψ R03° with R_ψ the rotation by ψ about u = w/|w| and R03° the
  reference posture θ3 = 0 (subproblem 2, the root with the larger ω1×ω2 component).
  Rodrigues' formula makes R03 linear in (sin ψ, cos ψ):

      R03(ψ) = A_s sin ψ + B_s cos ψ + C_s,   A_s = [u]× R03°, B_s = −[u]×² R03°, C_s = u uᵀ R03°;

* the wrist R47 = R(ω4, θ4)ᵀ R03(ψ)ᵀ G_R = A_w sin ψ + B_w cos ψ + C_w likewise.

A triple of axes (a, b, c) with a ⊥ b ⊥ c turns R = R(a, θ1) R(b, θ2) R(c, θ3) into

    θ2 = φ + g acos(aᵀ R c),                           φ = atan2(a·(b×c), a·c)   (cosine type)
       = φ + atan2(g |(a×n)ᵀ R c, nᵀ R c|, aᵀ R c)   (the same, computed so)
    θ1 = atan2(g (a×n)ᵀ R c,  g nᵀ R c),               n = b × a                 (tangent type)
    θ3 = atan2(−g aᵀ R (m×c), −g aᵀ R m),              m = b × c                 (tangent type)

with g = GC2 (shoulder) or GC6 (wrist) = ±1, so every joint angle is a function of the
"value triples" pᵀ X q (X = A, B, C) evaluated at (sin ψ, cos ψ, 1): 5 per triple, 10 per
elbow sign. Branch b = 4·i4 + 2·i2 + i6 (i = 0 for GC = +1) of :data:`BRANCHES`.
Where sin(θ2 − φ) vanishes (axes 1 and 3, or 5 and 7, aligned) θ1 and θ3 are not
separately defined; near there one is solved from the residual rotation of the other
(see ``ArmAngleForm._near_aligned``), so the pair reproduces R exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BRANCHES", "ArmAngleForm", "PoseSetup"]

#: (GC2, GC4, GC6) of branch b = 4·i4 + 2·i2 + i6
BRANCHES = tuple((g2, g4, g6) for g4 in (1, -1) for g2 in (1, -1) for g6 in (1, -1))
_G2 = np.array([b[0] for b in BRANCHES], dtype=float)
_G6 = np.array([b[2] for b in BRANCHES], dtype=float)
_I4 = np.array([0 if b[1] == 1 else 1 for b in BRANCHES])
_REACH_TOL = 1e-12  # relative: |K/ρ4| ≤ 1 + this is within reach (clamped), at least
_STRETCH_SNAP = 1e-14  # 1 − |K/ρ4| below this: the elbow exactly stretched or folded
_REACH_ULPS = 16.0  # the rounding of K/ρ4 from a pose, in ulp of 1
_SLACK_GAIN = 4.0  # the limits' widening τ near the stretched elbow, in units of θ4's uncertainty
_MISFIT_GAIN = 10.0  # near aligned axes the outer angles' slack grows by this times the misfit / σ
_MISFIT_CAP = 1e-2  # rad: ... up to this
TAU_MARGIN = 1.05  # the test and the wrap cut allow this times τ (the roots sit at τ): C and NumPy
# compute τ from the ill-conditioned sin θ4 and may differ by ~1 % of it
_LIMIT_TOL = 1e-10  # rad: a joint this close outside its limit counts as within (intervals.LIMIT_TOL)
_ALIGNED = 1e-3  # |sin(θ2 − φ)| below this: the outer angles as in ArmAngleForm._near_aligned


def _skew(u: np.ndarray) -> np.ndarray:
    """[u]× for u (..., 3) → (..., 3, 3)."""
    z = np.zeros(u.shape[:-1])
    return np.stack(
        [
            np.stack([z, -u[..., 2], u[..., 1]], -1),
            np.stack([u[..., 2], z, -u[..., 0]], -1),
            np.stack([-u[..., 1], u[..., 0], z], -1),
        ],
        -2,
    )


def rotation(axis: np.ndarray, angle) -> np.ndarray:
    """R(ω, θ) = I + sin θ [ω]× + (1 − cos θ)[ω]×² for a unit ω (3,) and θ (...) → (..., 3, 3)."""
    K = _skew(axis)
    a = np.asarray(angle, dtype=float)[..., None, None]
    return np.eye(3) + np.sin(a) * K + (1.0 - np.cos(a)) * (K @ K)


def _angle_about(axis: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Return the angle of the rotation about ``axis`` taking x to y (subproblem 1).

    The angle (...) of the rotation about unit ``axis`` (3,) taking x to y (..., 3) (their
    components normal to the axis; 0 where one of them is zero: subproblem 1).
    """
    return np.arctan2(np.cross(x, y) @ axis, (x * y).sum(-1) - (x @ axis) * (y @ axis))


@dataclass
class PoseSetup:
    """What the closed form needs of N poses, for both elbow signs (index i4).

    Attributes
    ----------
    exists : (N,) bool
        The elbow equation has a root (the wrist is within reach, up to the arm's reach
        margin: |K/ρ4| ≤ 1 + ``ArmAngleForm.reach_tol``).
    theta4 : (N, 2)
        θ4 [rad], not wrapped.
    values : (N, 2, 10, 3)
        The value triples (5 shoulder, 5 wrist) of each elbow sign.
    shoulder, wrist : (N, 2, 3, 3, 3)
        (A, B, C) of R03(ψ) and R47(ψ).
    reach : (N,)
        K/ρ4 of the elbow equation (|·| ≤ 1 within reach; ±1: the elbow stretched or folded).
    tau : (N,)
        τ [rad]: how far the limits are widened for this pose (see ``ArmAngleForm.setup``).
    """

    exists: np.ndarray
    theta4: np.ndarray
    values: np.ndarray
    shoulder: np.ndarray
    wrist: np.ndarray
    reach: np.ndarray
    tau: np.ndarray


class ArmAngleForm:
    """The closed form of one SRS arm (its :class:`~planner.ik.srs.structure.SrsParams`)."""

    def __init__(self, params):
        self.p = params
        om, pts = params.omega, params.points
        self.S, self.W0 = params.shoulder, params.wrist
        self.Minv = np.linalg.inv(params.home)
        w4, p4 = om[3], pts[3]
        p, r = self.W0 - p4, self.S - p4
        self._elbow = (w4, p4, p)
        self._A4 = float(r @ p - (r @ w4) * (w4 @ p))
        self._B4 = float(r @ np.cross(w4, p))
        self._K0 = float(0.5 * (p @ p + r @ r) - (r @ w4) * (w4 @ p))
        self._rho4 = math.hypot(self._A4, self._B4)
        self._delta4 = math.atan2(self._B4, self._A4)
        # |W − S| within the reach margin ε outside [lo, hi] is within reach (clamped):
        # K/ρ4 = (K0 − |W − S|²/2)/ρ4 is then within 1 + (2 hi ε + ε²)/(2 ρ4) of ±1
        eps, hi = params.reach_margin, math.sqrt(2.0 * (self._K0 + self._rho4))
        self.reach_tol = max(_REACH_TOL, (2.0 * hi * eps + eps * eps) / (2.0 * self._rho4))
        # how well a pose fixes K/ρ4: its rounding, and the axes' misfit (2 Σ r_j of the margin)
        gap = 2.0 * float(params.gaps.sum())
        self.reach_unc = _REACH_ULPS * float(np.spacing(1.0))
        self.reach_unc += (2.0 * hi * gap + gap * gap) / (2.0 * self._rho4)
        # an arm SRS only to its misfit: near aligned axes its outer angles are off ~ misfit / σ
        self.misfit_slack = _MISFIT_GAIN * params.misfit
        self.phi = np.empty(2)
        lefts, rights = [], []
        for t, (a, b, c) in enumerate((om[0:3], om[4:7])):
            n, m = np.cross(b, a), np.cross(b, c)
            self.phi[t] = math.atan2(float(a @ np.cross(b, c)), float(a @ c))
            lefts += [np.cross(a, n), n, a, a, a]
            rights += [c, c, c, np.cross(m, c), m]
        self._left = np.array(lefts)  # (10, 3): value k is left[k]ᵀ X right[k]
        self._right = np.array(rights)
        self._triples = (om[0:3], om[4:7])

    # -- per pose ---------------------------------------------------------------------
    def setup(self, Ts: np.ndarray) -> PoseSetup:
        """Compute the ψ-independent part of the closed form for poses Ts (N, 4, 4).

        Near the stretched (folded) elbow the pose fixes θ4 only to δ4 = u / max(|sin θ4'|,
        √(2u)) (θ4' = θ4 − δ4, u = ``reach_unc`` the uncertainty of K/ρ4: acos' slope is
        1/|sin|; plus min(max(4 s0 − |sin θ4'|, 0), 2 s0), s0 = √(2e-14), for θ4 snapped
        onto the stretched elbow where |sin θ4'| ≤ s0), and
        every other joint moves with θ4 by about as much to keep the pose. A joint sitting
        on its limit may then come out up to that far outside: the pose's limits are widened
        by τ = 4 δ4 (negligible, ~1e-14 rad, away from the stretched elbow), every answer is
        clipped into the true limits, and an answer that then misses its pose is polished
        onto it (:class:`planner.ik.polish.Polisher`).
        """
        G = Ts @ self.Minv
        GR = G[:, :3, :3]
        W = GR @ self.W0 + G[:, :3, 3]
        w = W - self.S
        d2 = (w * w).sum(-1)
        reach = (self._K0 - 0.5 * d2) / self._rho4
        exists = np.abs(reach) <= 1.0 + self.reach_tol
        half = np.arccos(np.clip(reach, -1.0, 1.0))
        # within rounding of the stretched (folded) elbow the double root is ill-conditioned
        # (acos' error ~ √ε ≈ 1e-8 rad), while θ4 = δ4 (δ4 + π) reproduces the pose to ~1e-15:
        # take it exactly, so the other joints are not pushed off limits they sit on
        half = np.where(1.0 - np.abs(reach) <= _STRETCH_SNAP, np.where(reach > 0, 0.0, math.pi), half)
        theta4 = self._delta4 + np.stack([half, -half], -1)  # (N, 2)
        w4, p4, p = self._elbow
        R4 = rotation(w4, theta4)  # (N, 2, 3, 3)
        v4 = R4 @ p + (p4 - self.S)  # (N, 2, 3)
        R0 = self._reference(v4, w[:, None, :])  # (N, 2, 3, 3)
        u = w / np.sqrt(np.maximum(d2, 1e-300))[:, None]
        K = _skew(u)[:, None]  # (N, 1, 3, 3)
        uu = (u[:, :, None] * u[:, None, :])[:, None]
        As, Bs, Cs = K @ R0, -(K @ K) @ R0, uu @ R0
        R4t = np.swapaxes(R4, -1, -2)
        GRb = GR[:, None]
        Aw = R4t @ np.swapaxes(As, -1, -2) @ GRb
        Bw = R4t @ np.swapaxes(Bs, -1, -2) @ GRb
        Cw = R4t @ np.swapaxes(Cs, -1, -2) @ GRb
        shoulder = np.stack([As, Bs, Cs], 2)  # (N, 2, 3, 3, 3)
        wrist = np.stack([Aw, Bw, Cw], 2)
        L, Rt = self._left, self._right
        vs = np.einsum("ki,nexij,kj->nekx", L[:5], shoulder, Rt[:5])
        vw = np.einsum("ki,nexij,kj->nekx", L[5:], wrist, Rt[5:])
        values = np.concatenate([vs, vw], 2)
        u = self.reach_unc
        sin4 = np.sqrt(np.maximum(1.0 - np.clip(reach, -1.0, 1.0) ** 2, 0.0))
        # θ4 taken stretched (snapped) is off by up to sin4 ≤ s0: allowed for by a plateau
        # (flat where sin4, ~√ of rounding, is itself uncertain), continuous in sin4
        s0 = math.sqrt(2.0 * _STRETCH_SNAP)
        snap = np.clip(4.0 * s0 - sin4, 0.0, 2.0 * s0)
        tau = _SLACK_GAIN * (u / np.maximum(sin4, math.sqrt(2.0 * u)) + snap)
        return PoseSetup(exists, theta4, values, shoulder, wrist, reach, tau)

    def _reference(self, v4: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Return the reference shoulder rotation R03° at θ3 = 0.

        R03° (..., 3, 3): R(ω1, θ1°) R(ω2, θ2°) v4 = w (θ3 = 0; subproblem 2, root γ ≥ 0);
        where θ3 = 0 cannot reach w, the least rotation taking v4 to w.
        """
        w1, w2 = self.p.omega[0], self.p.omega[1]
        w12 = np.cross(w1, w2)
        alpha = w @ w1
        beta = v4 @ w2
        g2 = (w * w).sum(-1) - alpha**2 - beta**2
        gamma = np.sqrt(np.maximum(g2, 0.0))
        z = alpha[..., None] * w1 + beta[..., None] * w2 + gamma[..., None] * w12
        t2 = _angle_about(w2, v4, z)
        t1 = _angle_about(w1, z, np.broadcast_to(w, z.shape))
        R0 = rotation(w1, t1) @ rotation(w2, t2)
        bad = g2 < -1e-12 * np.maximum((w * w).sum(-1), 1e-300)
        if bad.any():
            R0[bad] = _least_rotation(v4[bad], np.broadcast_to(w, v4.shape)[bad])
        return R0

    # -- per arm angle ----------------------------------------------------------------
    def within(self, ps: PoseSetup, q: np.ndarray, *, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """Return which rows of q (N, ..., 7) (joint angles of the N poses of ``ps``) count as in limits.

        A joint counts as within when it is within LIMIT_TOL + 1.05 τ of its limits (τ = the
        pose's ``ps.tau``, :meth:`setup`); on an arm SRS only to a misfit m, the outer angles
        of a triple within σ = |sin(θ_mid − φ)| of aligned get min(10 m / σ, 1e-2) more (they
        are known only that well there). NaN rows are not within.
        """
        tol = _LIMIT_TOL + TAU_MARGIN * ps.tau
        tol = np.broadcast_to(tol.reshape((-1,) + (1,) * (q.ndim - 1)), q.shape).copy()
        if self.misfit_slack > 0.0:
            for t, (i, j, k) in enumerate(((0, 1, 2), (4, 5, 6))):
                sig = np.maximum(np.abs(np.sin(q[..., j] - self.phi[t])), 1e-300)
                extra = np.minimum(self.misfit_slack / sig, _MISFIT_CAP)
                tol[..., i] += extra
                tol[..., k] += extra
        return np.all((q >= lower - tol) & (q <= upper + tol), axis=-1)

    def angles(self, ps: PoseSetup, psi: np.ndarray, *, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """Return the joint angles of every branch at the arm angles ψ.

        Joint angles (N, P, 8, 7) of every branch at arm angles ψ (N, P) [rad], each
        wrapped into [b, b + 2π), b = lower − 1e-10 − 1.05 τ (the pose's widening
        ``ps.tau``); NaN where the elbow has no root.
        """
        s, c = np.sin(psi), np.cos(psi)
        V = ps.values  # (N, 2, 10, 3)
        vals = (
            V[:, None, :, :, 0] * s[:, :, None, None]
            + V[:, None, :, :, 1] * c[:, :, None, None]
            + V[:, None, :, :, 2]
        )  # (N, P, 2, 10)
        vb = vals[:, :, _I4]  # (N, P, 8, 10)
        g2, g6 = _G2, _G6
        q = np.empty(vb.shape[:3] + (7,))
        # the middle angle as atan2(|sin|, cos): |sin(θ2 − φ)| = |first's (N, D)|, well
        # conditioned where acos is not (θ2 − φ near 0 or π)
        q[..., 0] = np.arctan2(g2 * vb[..., 0], g2 * vb[..., 1])
        q[..., 1] = self.phi[0] + np.arctan2(g2 * np.hypot(vb[..., 0], vb[..., 1]), vb[..., 2])
        q[..., 2] = np.arctan2(-g2 * vb[..., 3], -g2 * vb[..., 4])
        q[..., 3] = ps.theta4[:, None, _I4]
        q[..., 4] = np.arctan2(g6 * vb[..., 5], g6 * vb[..., 6])
        q[..., 5] = self.phi[1] + np.arctan2(g6 * np.hypot(vb[..., 5], vb[..., 6]), vb[..., 7])
        q[..., 6] = np.arctan2(-g6 * vb[..., 8], -g6 * vb[..., 9])
        for t, (u_k, first, last) in enumerate(((2, 0, 2), (7, 4, 6))):
            aligned = 1.0 - np.minimum(vb[..., u_k] ** 2, 1.0) < _ALIGNED**2
            if aligned.any():
                self._near_aligned(ps, s, c, q, aligned, t, (first, first + 1, last), lower, upper)
        base = lower - 1e-10 - TAU_MARGIN * ps.tau[:, None, None, None]
        q = base + np.mod(q - base, 2.0 * math.pi)
        q[~ps.exists] = np.nan
        return q

    def _near_aligned(self, ps, s, c, q, mask, t: int, idx, lower, upper) -> None:
        """Fix the outer angles of nearly aligned triples onto their limits, in place.

        Where a triple's outer axes are nearly aligned (mask (N, P, 8); |sin(θ_mid − φ)| = σ
        < 1e-3) its outer angles are known only to ~1e-14/σ each (on an arm SRS only to a
        misfit m, to ~m/σ), their combination exactly: the first angle is moved onto its
        limit when within (1e-13 + τ + 10 m)/σ outside it, and the last
        is solved from R(c, θ_last) = (R(a, θ_first) R(b, θ_mid))ᵀ R; then the same the other
        way round for the last angle. In place.
        """
        a, b, cc = self._triples[t]
        i, j, k = idx
        n_, p_, br = np.nonzero(mask)
        X = (ps.shoulder if t == 0 else ps.wrist)[n_, _I4[br]]  # (M, 3, 3, 3)
        R = X[:, 0] * s[n_, p_, None, None] + X[:, 1] * c[n_, p_, None, None] + X[:, 2]
        sig = np.maximum(np.abs(np.sin(q[n_, p_, br, j] - self.phi[t])), 1e-300)
        tau = ps.tau[n_]
        slack = (1e-13 + tau + self.misfit_slack) / sig
        th = q[n_, p_, br]
        base = lower - 1e-10 - TAU_MARGIN * tau[:, None]
        th = _below_lower(base + np.mod(th - base, 2.0 * math.pi), lower, slack[:, None])
        near_i = (lower[i] - slack <= th[:, i]) & (th[:, i] <= upper[i] + slack)
        first = np.where(near_i, np.clip(th[:, i], lower[i], upper[i]), th[:, i])
        m = np.cross(b, cc)
        Rr = np.swapaxes(rotation(a, first) @ rotation(b, th[:, j]), -1, -2) @ R
        last = np.arctan2(np.cross(m, Rr @ m) @ cc, (Rr @ m) @ m)
        last = _below_lower(base[:, k] + np.mod(last - base[:, k], 2.0 * math.pi), lower[k], slack)
        near = (last >= lower[k] - slack) & (last <= upper[k] + slack)
        out = (last < lower[k]) | (last > upper[k])
        fix = near & out
        if fix.any():
            last_c = np.clip(last[fix], lower[k], upper[k])
            nvec = np.cross(b, a)
            Rl = R[fix] @ np.swapaxes(rotation(b, th[fix, j]) @ rotation(cc, last_c), -1, -2)
            first[fix] = np.arctan2(np.cross(nvec, Rl @ nvec) @ a, (Rl @ nvec) @ nvec)
            last[fix] = last_c
        q[n_, p_, br, i] = first
        q[n_, p_, br, k] = last

    def derivatives(self, ps: PoseSetup, psi: np.ndarray, branch: np.ndarray):
        """dθ/dψ and d²θ/dψ² (M, 7) of branch ``branch`` (M,) of pose 0 at ψ (M,)."""
        s, c = np.sin(psi)[:, None], np.cos(psi)[:, None]
        V = ps.values[0][_I4[branch]]  # (M, 10, 3)
        v = V[..., 0] * s + V[..., 1] * c + V[..., 2]
        v1 = V[..., 0] * c - V[..., 1] * s
        v2 = -(V[..., 0] * s + V[..., 1] * c)
        d1 = np.zeros((psi.size, 7))
        d2 = np.zeros((psi.size, 7))
        for j, (ni, di) in zip((0, 2, 4, 6), ((0, 1), (3, 4), (5, 6), (8, 9)), strict=True):
            N, D, N1, D1, N2, D2 = v[:, ni], v[:, di], v1[:, ni], v1[:, di], v2[:, ni], v2[:, di]
            r2 = np.maximum(N * N + D * D, 1e-300)
            num = N1 * D - N * D1
            d1[:, j] = num / r2
            d2[:, j] = ((N2 * D - N * D2) * r2 - num * 2.0 * (N * N1 + D * D1)) / (r2 * r2)
        for j, k, g in ((1, 2, _G2[branch]), (5, 7, _G6[branch])):
            U, U1, U2 = v[:, k], v1[:, k], v2[:, k]
            one = np.maximum(1.0 - U * U, 1e-100)
            d1[:, j] = -g * U1 / np.sqrt(one)
            d2[:, j] = -g * (U2 * one + U * U1 * U1) / one**1.5
        return d1, d2


def _below_lower(th, lower, slack):
    """θ − 2π where θ (wrapped into [lower, lower + 2π)) is within ``slack`` below lower that way."""
    return np.where(th - 2.0 * math.pi >= lower - slack, th - 2.0 * math.pi, th)


def _least_rotation(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Return the rotation (k, 3, 3) of least angle taking direction x to y (k, 3) (x ≠ −y)."""
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    v = np.cross(x, y)
    c = (x * y).sum(-1)
    K = _skew(v)
    return np.eye(3) + K + (K @ K) / (1.0 + c)[:, None, None]
