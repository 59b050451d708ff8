"""The Panda's closed-form inverse kinematics at a fixed q7 (He & Liu 2021, in our own terms).

Notation (frames of :mod:`planner.ik.panda.structure`; everything in the shoulder frame,
i.e. the base frame moved by joint 1's placement, so that the shoulder S is the origin):

1. **The flange.** The tip pose T and the tip frame Rz(φ) Tz(d_t) give the joint-7 frame
   R7 = R Rz(−φ) (columns x7, y7, z7) and its origin P7 = p − d_t z7.
2. **The wrist centre** (origin of joints 5 and 6, W) at a given q7: the joint-7
   placement Rx(π/2) Tx(a7) inverted,

       W(q7) = P7 − a7 (cos q7 x7 − sin q7 y7),    z6 = sin q7 x7 + cos q7 y7,
       x6 = cos q7 x7 − sin q7 y7,                  y6 = −z7.

   |W|² = K0 + A cos q7 + B sin q7 with K0 = |P7|² + a7², A = −2 a7 P7·x7,
   B = 2 a7 P7·y7: a sinusoid in q7 (the reach events of :mod:`.intervals`).
3. **The elbow q4.** In the joint-3 frame, S→W = p(q4) = (a4 + a5 c4 − d5 s4, 0,
   d3 + a5 s4 + d5 c4), so |W|² = K + 2 (A4 c4 + B4 s4), K = d3² + a4² + a5² + d5²,
   A4 = a4 a5 + d3 d5, B4 = d3 a5 − a4 d5:

       q4 = φ4 + e · acos(x),   x = (|W|² − K) / (2 R4),   φ4 = atan2(B4, A4),  e = ±1,

   R4 = √(A4² + B4²); the pose is in reach at q7 iff |x| ≤ 1 (reach margin 1 − |x|).
4. **The arm plane.** S, W and the elbow lie in the x3–z3 plane of joint 3, whose normal
   is m = y3 (⟂ Ŵ = W/|W|). The joint-5 axis z5 = y4 = R03 (−s4, 0, c4) lies in that
   plane, and joint 6's axis z6 must be perpendicular to it (α5 = π/2). In the plane,
   y4 = (g·p̂) Ŵ + (g·k̂) (Ŵ × m) with g = (−s4, 0, c4), p̂ = p/|p|, k̂ = (−p_z, 0, p_x)/|p|,
   so g·p̂ = w4y/|p|, g·k̂ = w4x/|p| with w4x = p_x c4 + p_z s4, w4y = −p_x s4 + p_z c4
   (S→W in the joint-4 frame; w4y = d5 + d3 c4 − a4 s4 ≠ 0 since |d5| > √(d3² + a4²)).
   With h = z6 × Ŵ, e1 = h/|h|, e2 = Ŵ × e1 and m = cos ψ e1 + sin ψ e2, y4 · z6 = 0 reads

       cos ψ = −w4y (Ŵ·z6) / (w4x |h|),   ψ = ±acos(·)       (margin 1 − |cos ψ| + PLANE_TOL / |w4x |h||),

   and R03 = Ŵ p̂ᵀ + m ŷᵀ + (Ŵ × m) k̂ᵀ. Where w4x = a4 cos q4 + a5 + d3 sin q4 = 0 (joint
   5's axis through the shoulder: q4 = 0 on the Panda, within pybullet's limits) and
   Ŵ·z6 = 0 this reads 0 = 0: the **elbow's continuum**, every arm plane holds, q5 turning
   with it (|(w4x |h|, w4y Ŵ·z6)| < ELBOW_CONTINUUM; :func:`_free_planes` takes, per shoulder
   flip, the plane of the largest margin of q1, q2, q3, q5 to their limits). A plane counts
   as existing to |w4y Ŵ·z6| ≤ |w4x |h|| + PLANE_TOL (1e-11 m; cos ψ clamped to ±1): next to
   the continuum both sides are ~1e-10 m and their ratio a 0/0 that rounding moves by 1e-3
   (the ideal arm's closed form at a rounded arm's pose, q4 = −5.9e-10: cos ψ = 1.0043 where
   the plane at cos ψ = 1 reproduces the pose to 4e-12); where |w4x |h|| ≥ 1 cm the term
   adds ≤ 1e-9 to the margin.
5. **The shoulder** q1, q2, q3: R03 = Rz(q1) Ry(q2) Rz(q3) (joint placements Rx(∓π/2)),
   a ZYZ decomposition with two branches (shoulder flip) s = ±1:

       q2 = s atan2(√(r13² + r23²), r33),  q1 = atan2(s r23, s r13),  q3 = σ − q1,
       σ = atan2(r21 − r12, r11 + r22)   (r21 − r12 = (1 + cos q2) sin(q1 + q3), r11 + r22 = …cos);

   singular at q2 = 0 (z3 = z1), where only q1 + q3 = σ is fixed (:func:`split_shoulder`).
   Near it q1 = atan2(s r23, s r13) is ill-conditioned (an error u in r13, r23 turns it by
   u / sin q2) but moves the hand only by that turn times sin q2; q3 = σ − q1 keeps the
   sum, on which the hand depends fully, exact: the rows reproduce the pose at any q2
   (q3 = atan2(s r32, −s r31) would err by u / sin q2 independently, 1e-7 rad at
   q2 = 1e-9).
6. **The wrist** q5, q6: R04 = R03 Rx(π/2) Rz(q4) (columns x4, y4, z4 = −m), and
   R04ᵀ R06 = Ry(q5) Rz(q6), so q5 = atan2(x4·z6, z4·z6), q6 = atan2(y4·x6, −y4·z7)
   (never singular).

Eight branches (e, ψ sign, s) at each q7, indexed b = 4 i_e + 2 i_ψ + i_s (i = 0 for +1,
1 for −1); He & Liu count four because, away from the stretched elbow q4 = φ4, only one e
is within q4's limits. Angles are wrapped into each joint's range's turn
[lower − ε, lower − ε + 2π).
"""

from __future__ import annotations

import math

import numpy as np

from planner.ik.panda.structure import PandaParams

__all__ = [
    "N_BRANCHES",
    "REACH_TOL",
    "LIMIT_TOL",
    "flange",
    "branches",
    "split_shoulder",
    "split_shoulders",
    "shoulder_sum",
    "SINGULAR_SPLIT",
    "CONTINUUM",
    "ELBOW_CONTINUUM",
    "PLANE_TOL",
    "plane_margin",
    "joint_margins",
    "elbow_g",
    "free_plane_rows",
    "wrapped",
    "centre_split",
    "constants",
]

N_BRANCHES = 8
REACH_TOL = 1e-12  # |x| ≤ 1 + this (and |cos ψ| ≤ 1 + this) counts as in reach (rounding; clamped)
SNAP = 1e-15  # |x| (and |cos ψ|) within this of 1 is taken as 1 (rounding; see _snap)
LIMIT_TOL = 1e-10  # rad: a joint this close outside its limit counts as within (and is clipped)
SKIP = 0.5  # rad: the q7 search's margin stops at the first term below −SKIP (planner.ik.panda.intervals)
SINGULAR_SPLIT = 1e-6  # |sin q2| below this: the shoulder is singular, q1 + q3 is re-split (PandaIK)
CONTINUUM = 1e-10  # sin q2 below this: the shoulder is on its continuum (any split of q1 + q3 holds)
ELBOW_CONTINUUM = 1e-10  # m: |(w4x |h|, w4y Ŵ·z6)| below this: the elbow is on its continuum (any ψ)
PLANE_TOL = 1e-11  # m: |w4y Ŵ·z6| ≤ |w4x |h|| + this counts as an arm plane (m_ψ of branches; clamped)
_FREE_GRID = 64  # arm planes tried on the elbow's continuum, then refined
_FREE_ITERS = 50
_GOLD = 0.5 * (math.sqrt(5.0) - 1.0)
_WRAP_EPS = 1e-9
_TWO_PI = 2.0 * math.pi


def constants(p: PandaParams) -> tuple[float, float, float]:
    """(K, R4, φ4) of step 3: |W|² = K + 2 R4 cos(q4 − φ4)."""
    A4 = p.a4 * p.a5 + p.d3 * p.d5
    B4 = p.d3 * p.a5 - p.a4 * p.d5
    K = p.d3**2 + p.a4**2 + p.a5**2 + p.d5**2
    return K, math.hypot(A4, B4), math.atan2(B4, A4)


def flange(p: PandaParams, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R7 (…, 3, 3), P7 (…, 3)): the joint-7 frame of tip pose(s) T (…, 4, 4) in the shoulder frame."""
    B = p.base
    Binv_R = B[:3, :3].T
    R = Binv_R @ T[..., :3, :3]
    t = (T[..., :3, 3] - B[:3, 3]) @ B[:3, :3]
    c, s = math.cos(p.tip_angle), math.sin(p.tip_angle)
    Rz_inv = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    R7 = R @ Rz_inv
    P7 = t - p.tip_offset * R7[..., :, 2]
    return R7, P7


def _wrap(x: np.ndarray, lo: float) -> np.ndarray:
    """Wrap the angle x into [lo − ε, lo − ε + 2π)."""
    base = lo - _WRAP_EPS
    return base + np.mod(x - base, _TWO_PI)


def _snap(x: np.ndarray) -> np.ndarray:
    """Clip the acos argument x to [−1, 1], and to ±1 within SNAP (a few roundings) of it.

    Near ±1 acos is √-sensitive (a rounding of 1e-16 in x moves acos by 1.5e-8), so a pose
    made at x = ±1 (the stretched elbow, a merged arm plane) gets its branches back exactly.
    The band is no wider than rounding: at 1 − x = 5e-13 (q4 within 1e-6 of the stretched
    elbow) snapping would move q4 by that 1e-6 and push a joint on its limit out of it.
    """
    return np.where(np.abs(x) >= 1.0 - SNAP, np.sign(x), x)


def _cross(a, b):
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def _dot(a, b):
    return (a * b).sum(axis=-1)


def plane_margin(cpsi: np.ndarray, den: np.ndarray) -> np.ndarray:
    """Return 1 − |cos ψ| + PLANE_TOL / |den| (step 4): ≥ 0 where an arm plane exists.

    ``cpsi`` = cos ψ = −w4y (Ŵ·z6) / den, ``den`` = w4x |h| [m] (same shapes). The one
    definition of the plane's margin, for :func:`branches` and the q7 scan's ψ events
    (:func:`planner.ik.panda.intervals.psi_events`).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return 1.0 - np.abs(cpsi) + PLANE_TOL / np.abs(den)


def branches(p: PandaParams, R7: np.ndarray, P7: np.ndarray, q7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All eight branches at each q7 (module docstring), reach clamped.

    Parameters
    ----------
    R7 : (3, 3) or (n, 3, 3), P7 : (3,) or (n, 3)
        The joint-7 frame (:func:`flange`), one for all q7 or one per q7.
    q7 : (n,) rad

    Returns
    -------
    q : (n, 8, 7)
        Joint angles [rad], wrapped into the ranges' turns (not checked against limits).
    m_reach : (n, 8)
        1 − |x| of step 3 (≥ 0: the triangle closes).
    m_psi : (n, 8)
        1 − |cos ψ| + PLANE_TOL / |w4x |h|| of step 4 (≥ 0: an arm plane exists); −inf where
        undefined.
    """
    q7 = np.asarray(q7, dtype=float).reshape(-1)
    n = q7.shape[0]
    R7 = np.broadcast_to(R7, (n, 3, 3))
    P7 = np.broadcast_to(P7, (n, 3))
    K, R4, phi4 = constants(p)
    c7, s7 = np.cos(q7)[:, None], np.sin(q7)[:, None]
    x7, y7, z7 = R7[:, :, 0], R7[:, :, 1], R7[:, :, 2]
    x6 = c7 * x7 - s7 * y7
    W = P7 - p.a7 * x6
    z6 = s7 * x7 + c7 * y7
    r2 = _dot(W, W)
    x = (r2 - K) / (2.0 * R4)
    m_reach = 1.0 - np.abs(x)
    acx = np.arccos(_snap(x))
    q4 = phi4 + np.stack([acx, -acx], axis=1)  # (n, 2): e = +1, −1
    c4, s4 = np.cos(q4), np.sin(q4)
    px = p.a4 + p.a5 * c4 - p.d5 * s4
    pz = p.d3 + p.a5 * s4 + p.d5 * c4
    pn = np.hypot(px, pz)
    w4x = px * c4 + pz * s4
    w4y = -px * s4 + pz * c4
    wn = np.sqrt(r2)[:, None]
    Wh = W / wn
    h = _cross(z6, Wh)
    hn = np.sqrt(_dot(h, h))[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        e1 = h / hn
        cpsi = -w4y * _dot(Wh, z6)[:, None] / (w4x * hn)  # (n, 2)
        m_psi = np.where(np.isfinite(cpsi), plane_margin(cpsi, w4x * hn), -np.inf)
    e2 = _cross(Wh, e1)
    cps = _snap(np.nan_to_num(cpsi, nan=0.0))
    sps = np.sqrt(1.0 - cps * cps)
    sps = np.stack([sps, -sps], axis=2)  # (n, 2e, 2ψ)
    m = cps[:, :, None, None] * e1[:, None, None, :] + sps[..., None] * e2[:, None, None, :]  # (n,2,2,3)
    elbow = (c4, s4, px, pz, pn, q4)
    frame = (Wh, z6, x6, z7, q7)
    out = _plane_rows(p, tuple(v[:, :, None] for v in elbow), tuple(v[:, None, None] for v in frame), m)
    if p.elbow_singular:  # on the elbow's continuum: the arm plane is free
        g1, g2 = w4x * hn, w4y * _dot(Wh, z6)[:, None]
        i, ie = np.nonzero(np.hypot(g1, g2) < ELBOW_CONTINUUM)
        if i.size:
            at = (tuple(v[i, ie] for v in elbow), tuple(v[i] for v in frame))
            out[i, ie] = _free_planes(p, *at, e1[i], e2[i])
            m_psi[i, ie] = 1.0
    q = out.reshape(n, N_BRANCHES, 7)
    q[:] = wrapped(p, q)
    m_reach = np.repeat(m_reach[:, None], N_BRANCHES, axis=1)
    m_psi = np.repeat(m_psi, 4, axis=1)
    return q, m_reach, m_psi


def wrapped(p: PandaParams, q: np.ndarray) -> np.ndarray:
    """Return q (…, 7) with q1, q3 … q6 wrapped into their ranges' turns."""
    q = q.copy()
    for j in (0, 2, 3, 4, 5):
        q[..., j] = _wrap(q[..., j], p.lower[j])
    return q


def joint_margins(p: PandaParams, q: np.ndarray) -> np.ndarray:
    """Return the signed distance [rad] of q1…q6 (…, 6) to their ranges, > 0 inside.

    For the angles wrapped into their range's turn (all but q2) it is the distance around
    the circle to the nearer limit, min(q − lower, upper − q) inside and
    −min(q − upper, lower + 2π − q) outside (continuous across the wrap); for q2 ∈ [−π, π]
    the distance along the line.
    """
    x, lo, hi = q[..., :6], p.lower[:6], p.upper[:6]
    inside = np.minimum(x - lo, hi - x)
    outside = -np.minimum(x - hi, lo + 2.0 * math.pi - x)
    circular = np.array([True, False, True, True, True, True])
    return np.where((x <= hi) | ~circular, inside, outside)


def _plane_rows(p: PandaParams, elbow: tuple, frame: tuple, m: np.ndarray) -> np.ndarray:
    """Return the rows (…, 2, 7) of the two shoulder flips s = ±1 (steps 4–6), unwrapped.

    The elbow (c4, s4, px, pz, pn, q4), the frame (Ŵ, z6, x6, z7 (…, 3), q7) and the
    arm-plane normal m (…, 3) broadcast together.
    """
    c4, s4, px, pz, pn, q4 = elbow
    Wh, z6, x6, z7, q7 = frame
    n_ = _cross(np.broadcast_to(Wh, m.shape), m)  # Ŵ × m
    col0 = (Wh * px[..., None] - n_ * pz[..., None]) / pn[..., None]  # R03 x3
    col2 = (Wh * pz[..., None] + n_ * px[..., None]) / pn[..., None]  # R03 z3
    x4 = col0 * c4[..., None] + col2 * s4[..., None]
    y4 = -col0 * s4[..., None] + col2 * c4[..., None]
    z4 = -m
    q5 = np.arctan2(_dot(x4, z6), _dot(z4, z6))
    q6 = np.arctan2(_dot(y4, x6), -_dot(y4, z7))
    r13, r23, r33 = col2[..., 0], col2[..., 1], col2[..., 2]
    sigma = np.arctan2(col0[..., 1] - m[..., 0], col0[..., 0] + m[..., 1])  # q1 + q3 (step 5)
    sin2 = np.hypot(r13, r23)
    out = np.empty(q5.shape + (2, 7))
    for i_s, sg in enumerate((1.0, -1.0)):
        q1 = np.arctan2(sg * r23, sg * r13)
        out[..., i_s, 0] = q1
        out[..., i_s, 1] = sg * np.arctan2(sin2, r33)
        out[..., i_s, 2] = sigma - q1
    out[..., 3] = np.broadcast_to(q4, q5.shape)[..., None]
    out[..., 4] = q5[..., None]
    out[..., 5] = q6[..., None]
    out[..., 6] = np.broadcast_to(q7, q5.shape)[..., None]
    on = sin2 < CONTINUUM  # on the shoulder's continuum: both flips split at the centre
    if on.any():
        rows = out[on]  # (k, 2s, 7)
        rows[..., 0], rows[..., 2] = centre_split(p, rows[..., 0] + rows[..., 2])
        out[on] = rows
    return out


def _elbow(p: PandaParams, R7, P7, t: np.ndarray, ie: int):
    """Return steps 2–4 for elbow ie at q7 = t (n,): (live (n,), g (n, 2), elbow, frame, e1, e2).

    g = (w4x |h|, w4y Ŵ·z6) [m] vanishes on the elbow's continuum; ``live``: in reach and
    q4 within SKIP of its limits (the q7 search's terms).
    """
    K, R4, phi4 = constants(p)
    c7, s7 = np.cos(t)[:, None], np.sin(t)[:, None]
    x7, y7, z7 = R7[:, 0], R7[:, 1], R7[:, 2]
    x6 = c7 * x7 - s7 * y7
    W = P7 - p.a7 * x6
    z6 = s7 * x7 + c7 * y7
    r2 = _dot(W, W)
    x = (r2 - K) / (2.0 * R4)
    acx = np.arccos(_snap(x))
    q4u = phi4 + (acx if ie == 0 else -acx)
    q4, lo4, hi4 = _wrap(q4u, p.lower[3]), p.lower[3], p.upper[3]
    m4 = np.where(q4 <= hi4, np.minimum(q4 - lo4, hi4 - q4), -np.minimum(q4 - hi4, lo4 + _TWO_PI - q4))
    live = (1.0 - np.abs(x) + REACH_TOL >= -SKIP) & (m4 + LIMIT_TOL >= -SKIP)
    c4, s4 = np.cos(q4u), np.sin(q4u)
    px = p.a4 + p.a5 * c4 - p.d5 * s4
    pz = p.d3 + p.a5 * s4 + p.d5 * c4
    pn = np.hypot(px, pz)
    w4x = px * c4 + pz * s4
    w4y = -px * s4 + pz * c4
    Wh = W / np.sqrt(r2)[:, None]
    h = _cross(z6, Wh)
    hn = np.sqrt(_dot(h, h))
    e1 = h / hn[:, None]
    e2 = _cross(Wh, e1)
    g = np.stack([w4x * hn, w4y * _dot(Wh, z6)], axis=1)
    z7b = np.broadcast_to(z7, Wh.shape)
    return live, g, (c4, s4, px, pz, pn, q4u), (Wh, z6, x6, z7b, t), e1, e2


def elbow_g(p: PandaParams, R7, P7, t: np.ndarray, ie: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (live (n,), g (n, 2)) of elbow ie at q7 = t (n,): see :func:`_elbow`."""
    live, g = _elbow(p, R7, P7, np.asarray(t, dtype=float).reshape(-1), ie)[:2]
    return live, g


def free_plane_rows(p: PandaParams, R7, P7, t, ie: int, psi: np.ndarray) -> np.ndarray:
    """Return the rows, wrapped, of elbow ie at q7 = t for the arm planes ψ.

    t a float and ψ (k,): rows (k, 2s, 7); t (n,) and ψ (n, k) (k planes at each q7, searched
    together): rows (n, k, 2s, 7).
    """
    tt = np.asarray(t, dtype=float)
    _, _, elbow, frame, e1, e2 = _elbow(p, R7, P7, tt.reshape(-1), ie)
    ps = np.asarray(psi, dtype=float).reshape(tt.size, -1)
    m = np.cos(ps)[..., None] * e1[:, None, :] + np.sin(ps)[..., None] * e2[:, None, :]
    rows = wrapped(p, _plane_rows(p, tuple(v[:, None] for v in elbow), tuple(v[:, None] for v in frame), m))
    return rows if tt.ndim else rows[0]


def _free_planes(p: PandaParams, elbow, frame, e1, e2) -> np.ndarray:
    """Return the rows (k, 2ψ, 2s, 7) of k elbows on their continuum (the arm plane free).

    At w4x |h| = w4y Ŵ·z6 = 0 (joint 5's axis through the shoulder, z6 ⟂ Ŵ) every arm plane
    m = cos ψ e1 + sin ψ e2 holds, q5 turning with it; for each shoulder flip s the ψ of
    the largest margin of q1, q2, q3, q5 to their limits is taken (on ``_FREE_GRID`` values,
    refined by golden sections on its two cells), for the ψ-branch i_ψ = i_s. The elbow
    (c4, s4, px, pz, pn, q4: (k,)), the frame (Ŵ, z6, x6, z7 (k, 3), q7 (k,)) and e1, e2
    (k, 3) are those of the k points, searched together (the same steps as one at a time).
    """
    el = tuple(v[:, None] for v in elbow)
    fr = tuple(v[:, None] for v in frame)
    flips = np.arange(2)

    def rows_at(psi):  # psi (k, n) → the rows (k, n, 2s, 7), unwrapped
        m = np.cos(psi)[..., None] * e1[:, None, :] + np.sin(psi)[..., None] * e2[:, None, :]
        return _plane_rows(p, el, fr, m)

    def score(rows):  # rows (…, 7) → the smallest margin of q1, q2, q3, q5
        return joint_margins(p, wrapped(p, rows))[..., [0, 1, 2, 4]].min(axis=-1)

    step = 2.0 * math.pi / _FREE_GRID
    grid = -math.pi + step * np.arange(_FREE_GRID)
    at_grid = score(rows_at(np.broadcast_to(grid, (e1.shape[0], _FREE_GRID))))  # (k, n, 2s)
    best = grid[np.argmax(at_grid, axis=1)]  # (k, 2s): the first maximum per flip
    a, b = best - step, best + step
    for _ in range(_FREE_ITERS):  # golden sections for the maximum, per point and flip
        x1, x2 = b - _GOLD * (b - a), a + _GOLD * (b - a)
        f = score(rows_at(np.concatenate([x1, x2], axis=1)))  # (k, 4 planes, 2s)
        f1, f2 = f[:, flips, flips], f[:, 2 + flips, flips]
        left = f1 >= f2
        a, b = np.where(left, a, x1), np.where(left, x2, b)
    return rows_at(0.5 * (a + b))  # (k, 2: ψ-branch i_s at flip i_s's plane, 2s, 7)


def shoulder_sum(p: PandaParams, R7: np.ndarray, q: np.ndarray) -> float:
    """Return q1 + q3 [rad] (mod 2π) of a solution q (7,) of the pose with joint-7 frame R7.

    It is read from R03 = R06 R36ᵀ (the wrist side of q, independent of how q1 and q3
    split): for R03 = Rz(q1) Ry(q2) Rz(q3), r21 − r12 = (1 + cos q2) sin(q1 + q3) and
    r11 + r22 = (1 + cos q2) cos(q1 + q3), well defined at q2 = 0 where the ZYZ angles
    are not.
    """
    R03 = _r06(p, R7, q[6]) @ _rz_chain(q).T
    return math.atan2(R03[1, 0] - R03[0, 1], R03[0, 0] + R03[1, 1])


def _r06(p: PandaParams, R7: np.ndarray, q7: float) -> np.ndarray:
    c7, s7 = math.cos(q7), math.sin(q7)
    x7, y7, z7 = R7[:, 0], R7[:, 1], R7[:, 2]
    return np.stack([c7 * x7 - s7 * y7, -z7, s7 * x7 + c7 * y7], axis=1)


def _rz_chain(q: np.ndarray) -> np.ndarray:
    """R36 = Rx(π/2) Rz(q4) Ry(q5) Rz(q6) (joint 3 → joint 6)."""

    def rz(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def ry(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    rx90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    return rx90 @ rz(q[3]) @ ry(q[4]) @ rz(q[5])


def centre_split(p: PandaParams, total) -> tuple[np.ndarray, np.ndarray]:
    """Split q1 + q3 ≡ ``total`` (mod 2π) at the centre of the widest range of q1 that keeps both in limits.

    ``total`` [rad], any shape (elementwise); returns (q1, q3) of that shape. On the shoulder's
    continuum (sin q2 < CONTINUUM: z3 = z1, R03 = Rz(q1 + q3) to 1e-10) every split reproduces
    the pose to ≤ sin q2 · |Δ(q1 − q3)| · reach, and this one is within the limits whenever any
    split is. For q1 + q3 = t + 2πk the q1 that keep both in limits are [max(lo1, t − hi3),
    min(hi1, t − lo3)]; of the k ∈ −2…2 the widest (the first of equal widths, or, when none
    is feasible, the least negative) is taken, q1 its midpoint (``centre_split`` of
    ``q7_search.c``, one total at a time).
    """
    lo1, hi1, lo3, hi3 = p.lower[0], p.upper[0], p.lower[2], p.upper[2]
    t = np.asarray(total, dtype=float)[..., None] + _TWO_PI * np.arange(-2, 3)  # (…, 5)
    a, b = np.maximum(lo1, t - hi3), np.minimum(hi1, t - lo3)
    k = np.argmax(b - a, axis=-1)[..., None]  # the first widest
    q1 = np.take_along_axis(0.5 * (a + b), k, axis=-1)[..., 0]
    return q1, np.take_along_axis(t, k, axis=-1)[..., 0] - q1


def split_shoulder(
    p: PandaParams, total: float, ref: np.ndarray | None, weights: np.ndarray | None = None
) -> tuple[float, float] | None:
    """Split ``total`` into (q1, q3) within their limits, nearest to ``ref``; None if none fits.

    The split is (q1, q3) with q1 + q3 ≡ total (mod 2π), both within their limits, nearest to
    (ref[0], ref[2]) in the norm w1 (q1 − r1)² + w3 (q3 − r3)² (``weights`` (7,), unit by
    default; to (0, 0) without ``ref``); None when no split fits the limits.

    On the line q1 + q3 = t = total + 2πk the nearest point to (r1, r3) is
    q1 = (w1 r1 + w3 (t − r3)) / (w1 + w3), clipped to the segment the two ranges leave.
    In Python floats (it runs on every call of ``nearest`` next to the shoulder's continuum);
    :func:`split_shoulders` is the same for many totals at once.
    """
    r1, r3 = (0.0, 0.0) if ref is None else (float(ref[0]), float(ref[2]))
    w1, w3 = (1.0, 1.0) if weights is None else (float(weights[0]), float(weights[2]))
    if not w1 + w3 > 0.0:
        w1 = w3 = 1.0
    lo1, hi1, lo3, hi3 = p.lower[0], p.upper[0], p.lower[2], p.upper[2]
    best = None
    for k in range(-3, 4):
        t = total + _TWO_PI * k
        a, b = max(lo1, t - hi3), min(hi1, t - lo3)  # q1 range that keeps q3 = t − q1 in range
        if a > b:
            continue
        q1 = min(max((w1 * r1 + w3 * (t - r3)) / (w1 + w3), a), b)
        d = w1 * (q1 - r1) ** 2 + w3 * (t - q1 - r3) ** 2
        if best is None or d < best[0]:
            best = (d, q1, t - q1)
    return None if best is None else (best[1], best[2])


def split_shoulders(
    p: PandaParams, total: np.ndarray, ref: np.ndarray | None, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (q1, q3, fits) (n,): each of the totals (n,) [rad] split as :func:`split_shoulder` does.

    Vectorized (the free-plane search of the NumPy ``nearest`` splits thousands of rows at
    once). On the line q1 + q3 = t = total + 2πk (k = −3 … 3) the nearest point to (r1, r3)
    is q1 = (w1 r1 + w3 (t − r3)) / (w1 + w3), clipped to the segment [max(lo1, t − hi3),
    min(hi1, t − lo3)] the two ranges leave; the nearest of the k whose segment is not empty
    (the first of equal distances) is taken. ``fits`` is False where no segment is (q1, q3
    then meaningless).
    """
    r1, r3 = (0.0, 0.0) if ref is None else (float(ref[0]), float(ref[2]))
    w1, w3 = (1.0, 1.0) if weights is None else (float(weights[0]), float(weights[2]))
    if not w1 + w3 > 0.0:
        w1 = w3 = 1.0
    lo1, hi1, lo3, hi3 = p.lower[0], p.upper[0], p.lower[2], p.upper[2]
    t = np.asarray(total, dtype=float)[:, None] + _TWO_PI * np.arange(-3, 4)  # (n, 7)
    a, b = np.maximum(lo1, t - hi3), np.minimum(hi1, t - lo3)  # q1 range that keeps q3 = t − q1 in range
    q1 = np.minimum(np.maximum((w1 * r1 + w3 * (t - r3)) / (w1 + w3), a), b)
    d = np.where(a <= b, w1 * (q1 - r1) ** 2 + w3 * (t - q1 - r3) ** 2, np.inf)
    k = np.argmin(d, axis=1)[:, None]
    q1 = np.take_along_axis(q1, k, axis=1)[:, 0]
    return q1, np.take_along_axis(t, k, axis=1)[:, 0] - q1, (a <= b).any(axis=1)
