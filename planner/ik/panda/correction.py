"""The ideal arm's closed form corrected onto the real arm where a row is next to a limit.

A URDF written with rounded constants (pybullet's π/2 = 1.57079632679, 4.9e-12 rad off) has
placements within :data:`~.structure.STRUCTURE_TOL` of the Panda structure but not on it: the
closed form (:mod:`.closed_form`) is that of the ideal arm (the same lengths, the exact
angles), whose rows q̃(q7) are off the real arm's q(q7) by ‖q̃ − q‖ ≈ ‖J⁻¹‖ · ‖e‖, e the pose
error of the placements (1e-11 m), up to ~1e-9 rad on the Panda away from its
singularities. A joint within that distance of its limit is then on the wrong side, and the
sign of the margin M_b (:func:`.intervals.margin`) is wrong: a feasible q7 is dropped.

Where |M_b| < :data:`BAND` on such an arm (``PandaParams.chain`` set) the row is corrected
by Newton's method on the real chain at fixed q7, over q1 … q6,

    J(q) Δq = e(q),   e = (p* − p(q), ½ Σ_k f_k(q) × r*_k),   J_j = (z_j × (p − o_j), z_j),

(the pose error in the shoulder frame, position [m] and rotation vector [rad]; f_k, r*_k the
columns of the chain's and the target's rotations, z_j, o_j joint j's axis and origin), two
steps; the corrected row is kept when it is finite, within :data:`BAND` of the ideal row in
every joint and its error is no larger than the ideal row's (else, e.g. at the singular
shoulder where J is rank-deficient, the ideal row stays), wrapped into the ranges' turns as
the ideal rows are. Its margin is then

    M_b = min(m_reach + ε_r, m_ψ + ε_r, min_{j≤6} δ_j(q_j) + ε_q)

with the ideal arm's reach and arm-plane terms. Away from the band the ideal row's margin
decides: it differs from the real row's by at most max_j |q̃_j − q_j|, which is below
:data:`BAND` wherever the correction itself is accepted (the rows in the band measure it).
The same algorithm runs in ``q7_search.c`` (``corrected``).
"""

from __future__ import annotations

import numpy as np

from planner.ik.panda.closed_form import wrapped
from planner.ik.panda.structure import PandaParams

__all__ = ["BAND", "corrected", "chain_error"]

BAND = 1e-6  # rad: rows with |M_b| below this are corrected on a rounded arm; the largest correction kept


def _rz(x: np.ndarray) -> np.ndarray:
    c, s = np.cos(x), np.sin(x)
    R = np.zeros(x.shape + (4, 4))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    R[..., 2, 2] = R[..., 3, 3] = 1.0
    return R


def chain_error(p: PandaParams, R: np.ndarray, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the real chain's pose error e (k, 6) at x (k, 7) and its Jacobian J (k, 6, 6) in q1…q6.

    R (k, 3, 3), t (k, 3) the target tip pose in the shoulder frame; the chain is joint 1's
    motion, then each ``p.chain`` placement and joint motion, then the tip placement.
    """
    chain = p.chain
    if chain is None:
        raise ValueError("chain_error needs the real placements (PandaParams.chain)")
    A = _rz(x[:, 0])
    z, o = [A[:, :3, 2]], [A[:, :3, 3]]
    for j in range(1, 7):
        A = A @ chain[j - 1]
        if j < 6:
            z.append(A[:, :3, 2])
            o.append(A[:, :3, 3])
        A = A @ _rz(x[:, j])
    F = A @ chain[6]
    pos = F[:, :3, 3]
    w = 0.5 * np.cross(F[:, :3, :3], R, axisa=1, axisb=1, axisc=1).sum(axis=2)
    e = np.concatenate([t - pos, w], axis=1)
    axes, origins = np.stack(z, axis=2), np.stack(o, axis=2)  # (k, 3, 6)
    Jp = np.cross(axes, pos[:, :, None] - origins, axisa=1, axisb=1, axisc=1)
    return e, np.concatenate([Jp, axes], axis=1)


def _solve(J: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Return Δq (k, 6) with J Δq = e; NaN for a singular J."""
    try:
        return np.linalg.solve(J, e[..., None])[..., 0]
    except np.linalg.LinAlgError:
        out = np.full(e.shape, np.nan)
        for i in range(e.shape[0]):
            try:
                out[i] = np.linalg.solve(J[i], e[i])
            except np.linalg.LinAlgError:
                pass
        return out


def corrected(p: PandaParams, R7, P7, q: np.ndarray, M: np.ndarray, terms) -> tuple[np.ndarray, np.ndarray]:
    """Return (q, M) with the rows of |M_b| < BAND corrected onto the real arm (module docstring).

    R7 (3, 3) or (n, 3, 3), P7 (3,) or (n, 3) the joint-7 frames (:func:`.closed_form.flange`),
    q (n, 8, 7), M (n, 8) the ideal rows and margins, ``terms`` a function (i (k,), b (k,),
    rows (k, 7) → margins (k,)) that gives M_b of the corrected rows of points i, branches b
    (:func:`.intervals.margin` with their reach and arm-plane margins). Unchanged when
    ``p.chain`` is None (the arm is ideal).
    """
    if p.chain is None:
        return q, M
    i, b = np.nonzero(np.abs(M) < BAND)
    if not i.size:
        return q, M
    n = q.shape[0]
    R7 = np.broadcast_to(R7, (n, 3, 3))[i]
    P7 = np.broadcast_to(P7, (n, 3))[i]
    c, s = np.cos(p.tip_angle), np.sin(p.tip_angle)
    x7, y7, z7 = R7[:, :, 0], R7[:, :, 1], R7[:, :, 2]
    R = np.stack([c * x7 + s * y7, -s * x7 + c * y7, z7], axis=2)
    t = P7 + p.tip_offset * z7
    x0 = q[i, b]
    x = x0.copy()
    e0 = np.linalg.norm(chain_error(p, R, t, x)[0], axis=1)
    for _ in range(2):
        e, J = chain_error(p, R, t, x)
        x[:, :6] += _solve(J, e)
    e = np.linalg.norm(chain_error(p, R, t, x)[0], axis=1)
    with np.errstate(invalid="ignore"):
        keep = (np.abs(x - x0).max(axis=1) <= BAND) & (e <= e0)
    q, M = q.copy(), M.copy()
    q[i[keep], b[keep]] = wrapped(p, x[keep])  # a row on a limit may cross its turn's wrap point
    M[i[keep], b[keep]] = terms(i[keep], b[keep], x[keep])
    return q, M
