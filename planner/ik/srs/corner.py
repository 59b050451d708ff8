"""The solutions of an SRS arm near its corner, parameterized by the shoulder sum s = θ1 + σ θ3.

At the corner (elbow stretched, both triples aligned: the odd axes on one line,
:func:`planner.ik.srs.family.chains`) the arm angle ψ is ill-conditioned: the elbow circle's
radius is ~|θ4| (1e-12 … 1e-6 m) and the outer angles turn by O(1) over a ψ width of that
order. An exact reparametrization is well conditioned there. For a triple (a, b, c) with
R(b, μ) c = σ a (μ = φ or φ + π, the aligned middle angle) and ε = θ_mid − μ,

    R(a, θ_i) R(b, θ_mid) R(c, θ_k) = R(n, ε) R(a, s) R(b, μ),   n = R(a, θ_i) b,  s = θ_i + σ θ_k,

exactly; the vector c = ε n (⊥ a) is a smooth coordinate where (θ_i, ε) are polar ones. Given
the shoulder sum s and θ4 (the elbow's closed form), with v4 the shoulder-to-wrist vector
before the shoulder turns and w = W − S:

* the shoulder: R(n, ε) takes v' = R(a, s) R(b, μ) v4 to w with n ⊥ a, so n ∥ a × (w − v')
  (the axes that take v' to w are those ⊥ w − v') and ε the angle about n from v' to w
  (subproblem 1);
* the wrist: X = R47 R(b', μ')ᵀ = R(n', ε') R(a', s') with n' ⊥ a', so ε' n' is the least
  rotation taking a' to X a' and s' the angle of R(n', ε')ᵀ X about a'.

Then θ_i = angle of n in the plane ⊥ a (measured from b), θ_mid = μ + ε, θ_k = σ (s − θ_i), or
the other sign (θ_i + π, μ − ε); where |ε| ≤ :data:`FREE_EPS` the pair is free along
θ_i + σ θ_k = s to within 2|ε| of the pose: its member nearest the reference is taken
(:func:`planner.ik.srs.search.family_member`). Every row is a solution to rounding (c and
s are computed in absolute precision), checked by forward kinematics by the caller.

:func:`nearest` scans s over a grid, refines where |ε| or |ε'| has a minimum (the outer
angles turn fast there), and zooms into every local minimum of the distance (and onto the
limits) over all sign choices.
"""

from __future__ import annotations

import math

import numpy as np

from planner.ik.srs.arm_angle import rotation

__all__ = ["FREE_EPS", "GRID", "MODES", "Corner", "configurations", "nearest", "refine"]

FREE_EPS = 1e-11  # rad: |ε| at or below this: the pair's outer angles are free along their sum
GRID = 256  # samples of s over the circle
_ZOOM = 16  # samples per bracket and zoom step
_ZOOMS = 12  # zoom steps (the bracket shrinks 8× each)
_EVENT_STEPS = 40  # halvings of the sample offsets around a minimum of |ε|
_KEPT = 24  # the nearest this many local minima of the grid are zoomed into
_NEWTON = 8  # Newton steps of _zero_of
_FD = 1e-9  # rad: its finite-difference step
_TWO_PI = 2.0 * math.pi
#: the sign modes (g2, g6) of :func:`configurations`, g = ±1 the sign of ε, 0 the free pair
MODES = tuple((g2, g6) for g2 in (1, -1, 0) for g6 in (1, -1, 0))


def _angle_about(axis: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Angle (P,) of the rotation about the unit axes (P, 3) taking x to y (P, 3) (their normal parts)."""
    ax = (x * axis).sum(-1)
    ay = (y * axis).sum(-1)
    return np.arctan2((np.cross(x, y) * axis).sum(-1), (x * y).sum(-1) - ax * ay)


def _unit_normal(v: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return v (P, 3) normalized ((P, 3), ``fallback`` where v = 0) and |v| (P,)."""
    size = np.linalg.norm(v, axis=-1)
    safe = size > 1e-300
    out = np.where(safe[:, None], v / np.where(safe, size, 1.0)[:, None], fallback)
    return out, size


class Corner:
    """The s-parameterized closed form of one arm at one aligned middle-angle pair (module docstring).

    Parameters
    ----------
    form : ArmAngleForm
        The arm's closed form (axes, shoulder and wrist points, elbow).
    mu : tuple of float
        (μ, μ') [rad]: the aligned values of θ2 and θ6 (φ or φ + π), as a chain's θ*.
    """

    def __init__(self, form, mu: tuple[float, float]):
        om = form.p.omega
        self.form = form
        self.mu = mu
        self.triples = []
        for (a, b, c), m in zip((om[0:3], om[4:7]), mu, strict=True):
            sigma = 1.0 if float(rotation(b, m) @ c @ a) > 0.0 else -1.0
            self.triples.append((a, b, np.cross(a, b), rotation(b, m), sigma))

    def parts(self, T: np.ndarray, theta4, s: np.ndarray) -> dict:
        """Return the smooth coordinates at shoulder sums s (P,) for pose T (4, 4) and elbow θ4 [rad].

        θ4 a float or an array (P,) (one per s).

        Keys: ``eps`` (P,) ε ≥ 0 and ``ni`` (P,) θ_i of the + sign (shoulder), ``s`` (P,);
        ``eps_w``, ``ni_w``, ``s_w`` likewise for the wrist.
        """
        form = self.form
        a, b, ab, Rb, _ = self.triples[0]
        G = T @ form.Minv
        w = G[:3, :3] @ form.W0 + G[:3, 3] - form.S
        w4, p4, p = form._elbow
        R4 = rotation(w4, np.broadcast_to(theta4, s.shape))  # (P, 3, 3)
        v4 = R4 @ p + (p4 - form.S)
        Rs = rotation(a, s) @ Rb  # (P, 3, 3)
        v1 = (Rs @ v4[..., None])[..., 0]  # (P, 3)
        n, _ = _unit_normal(np.cross(a, w - v1), b)
        eps = _angle_about(n, v1, np.broadcast_to(w, v1.shape))
        n = np.where((eps < 0)[:, None], -n, n)
        eps = np.abs(eps)
        R03 = rotation(n, eps) @ Rs
        ni = np.arctan2(n @ ab, n @ b)
        a2, b2, ab2, Rb2, _ = self.triples[1]
        X = np.swapaxes(R4, -1, -2) @ np.swapaxes(R03, -1, -2) @ G[:3, :3] @ Rb2.T  # (P, 3, 3)
        y = X @ a2
        n2, size = _unit_normal(np.cross(a2, y), b2)
        eps2 = np.arctan2(size, y @ a2)
        Z = np.swapaxes(rotation(n2, eps2), -1, -2) @ X
        zb = Z @ b2
        s2 = np.arctan2(zb @ ab2, zb @ b2)
        return {"eps": eps, "ni": ni, "s": s, "eps_w": eps2, "ni_w": np.arctan2(n2 @ ab2, n2 @ b2), "s_w": s2}


def _wrapped(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Return each angle x (..., 7) at its 2π shift within [lo, hi] nearest r (else nearest the box) [rad]."""
    best = np.full(x.shape, np.nan)
    gap = np.full(x.shape, np.inf)
    base = lo + np.mod(x - lo, _TWO_PI)
    for k in (-1, 0, 1):
        v = base + k * _TWO_PI
        out = np.maximum(lo - v, 0.0) + np.maximum(v - hi, 0.0)
        g = np.where(out > 0.0, 1e3 + out, np.abs(v - r))
        better = g < gap
        best, gap = np.where(better, v, best), np.where(better, g, gap)
    return best


def configurations(corner: Corner, T, theta4, s, lower, upper, ref, w) -> np.ndarray:
    """Return the rows (P, 9, 7) at shoulder sums s (P,) for the nine sign modes (:data:`MODES`).

    Mode (g2, g6): g = ±1 the sign of ε (θ_i + π for −1; NaN where |ε| ≤ :data:`FREE_EPS`,
    where the free pair is at least as near), 0 the free pair (its member nearest ref; NaN
    where |ε| > FREE_EPS). Every angle at its 2π shift within the limits nearest ref (out of
    the limits where none is within). θ4 [rad] a float or (P,), one per s.
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    c = corner.parts(T, theta4, s)
    P = s.size
    halves = []
    for t, (i, k) in enumerate(((0, 2), (4, 6))):
        eps, ni, ss = (c["eps_w"], c["ni_w"], c["s_w"]) if t else (c["eps"], c["ni"], c["s"])
        sg, mu = corner.triples[t][4], corner.mu[t]
        aligned = eps <= FREE_EPS
        free = np.where(aligned, _members(lower, upper, ref, w, i, k, sg, ss), np.nan)
        xi = np.stack([np.where(aligned, np.nan, ni), np.where(aligned, np.nan, ni + math.pi), free], 1)
        mid = mu + np.stack([eps, -eps, eps], 1)
        halves.append(np.stack([xi, mid, sg * (ss[:, None] - xi)], -1))  # (P, 3, 3)
    Q = np.empty((P, 3, 3, 7))
    Q[..., 0:3] = halves[0][:, :, None]
    Q[..., 3] = np.broadcast_to(theta4, (P,))[:, None, None]
    Q[..., 4:7] = halves[1][:, None]
    return _wrapped(Q.reshape(P, len(MODES), 7), lower, upper, ref)


def _members(lower, upper, ref, w, i: int, k: int, sigma: float, s: np.ndarray) -> np.ndarray:
    """θ_i (P,) of the members of θ_i + σ θ_k = s (mod 2π) nearest (r_i, r_k) within both boxes (NaN: none).

    :func:`planner.ik.srs.search.family_member` for arrays s (P,): on each line
    θ_i + σ θ_k = s + 2πm (|m| ≤ 4) the weighted projection, clipped to the line's box.
    """
    c = s[:, None] + _TWO_PI * np.arange(-4, 5)[None]  # (P, 9)
    lo, hi = (c - upper[k], c - lower[k]) if sigma > 0 else (c + lower[k], c + upper[k])
    lo, hi = np.maximum(lo, lower[i]), np.minimum(hi, upper[i])
    wt = w[i] + w[k]
    x = (w[i] * ref[i] + w[k] * (c - sigma * ref[k])) / wt if wt > 0 else 0.5 * (lo + hi)
    x = np.minimum(np.maximum(x, lo), hi)
    v = w[i] * (x - ref[i]) ** 2 + w[k] * (sigma * (c - x) - ref[k]) ** 2
    v = np.where(lo <= hi, v, np.inf)
    best = np.argmin(v, axis=1)
    rows = np.arange(s.size)
    return np.where(np.isfinite(v[rows, best]), x[rows, best], np.nan)


def _scores(Q, lower, upper, ref, w, tol: float) -> np.ndarray:
    """Σ w (q − r)² per row (...), +inf where a joint is outside its limits by more than tol or NaN."""
    d = (w * (Q - ref) ** 2).sum(-1)
    ok = np.all((Q >= lower - tol) & (Q <= upper + tol), axis=-1)
    return np.where(ok & np.isfinite(d), d, np.inf)


def nearest(
    corner: Corner, T, theta4: float, lower, upper, ref, w, *, tol: float, band: float, zeros=None
) -> list[np.ndarray]:
    """Return the local minima (k, 7) of Σ w_j (θ_j − r_j)² over s and the nine modes, nearest first.

    A grid of :data:`GRID` s over the circle, plus s* ± h/2^m (m < 40) around every grid
    minimum of ε and ε' (refined to its argmin); every local minimum of the distance per mode
    (a row within the limits ± tol whose neighbours are no nearer) is zoomed into
    (:data:`_ZOOMS` steps of :data:`_ZOOM` samples across its bracket). Rows clipped into the
    limits; not yet checked by forward kinematics.

    Where the pose fixes θ4 only to ``band`` (the stretched elbow), a triple's axes can be
    aligned exactly at some θ4 within it (:func:`_zero_of`): those rows are candidates too,
    and their θ4 are appended to the list ``zeros`` (when given) for the caller to scan.
    """
    h = _TWO_PI / GRID
    s = -math.pi + h * np.arange(GRID)
    c = corner.parts(T, theta4, s)
    extra: list = []
    found: list = []
    # |ε n| over s: the distance of a circle's points from 0 (about), one minimum each
    centres = _argmins(corner, T, theta4, (float(s[np.argmin(c["eps"])]), float(s[np.argmin(c["eps_w"])])), h)
    for key, centre in zip(("eps", "eps_w"), centres, strict=True):
        offsets = h * 0.5 ** np.arange(_EVENT_STEPS)
        extra += [centre, *(centre + offsets), *(centre - offsets)]
        zero = _zero_of(corner, T, theta4, centre, key, band)
        if zero is not None:  # and its mirror: the elbow bent the other way, s turned by π
            mirror = _zero_of(corner, T, -zero[0], zero[1] + math.pi, key, band, centre=-theta4)
            for th, s_z in (zero, mirror) if mirror is not None else (zero,):
                found += list(configurations(corner, T, th, s_z, lower, upper, ref, w)[0])
                if zeros is not None:
                    zeros.append(th)
    s = np.sort(np.concatenate([s, np.remainder(np.array(extra) + math.pi, _TWO_PI) - math.pi]))
    s = s[np.concatenate([[True], np.diff(s) > 0.0])]
    Q = configurations(corner, T, theta4, s, lower, upper, ref, w)
    D = _scores(Q, lower, upper, ref, w, tol)  # (P, 9)
    left, right = np.roll(D, 1, axis=0), np.roll(D, -1, axis=0)
    ext = np.concatenate([s[-1:] - _TWO_PI, s, s[:1] + _TWO_PI])
    at, mode = np.nonzero(np.isfinite(D) & (D <= left) & (D <= right))
    keep = np.argsort(D[at, mode])[:_KEPT]
    at, mode = at[keep], mode[keep]
    lo, hi = ext[at], ext[at + 2]
    found += [Q[p, m] for p, m in zip(at, mode, strict=True)]
    for _ in range(_ZOOMS):
        if not lo.size:
            break
        grid = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, _ZOOM)[None]
        Qz = configurations(corner, T, theta4, grid.ravel(), lower, upper, ref, w)
        Qz = Qz.reshape(lo.size, _ZOOM, len(MODES), 7)[np.arange(lo.size), :, mode]  # (K, Z, 7)
        Dz = _scores(Qz, lower, upper, ref, w, tol)
        best = np.argmin(Dz, axis=1)
        good = np.isfinite(Dz[np.arange(lo.size), best])
        found += list(Qz[np.arange(lo.size), best][good])
        step = (hi - lo) / (_ZOOM - 1)
        mid = grid[np.arange(lo.size), best]
        lo, hi, mode = (mid - step)[good], (mid + step)[good], mode[good]
    if not found:
        return []
    F = np.array(found)
    d = _scores(F, lower, upper, ref, w, tol)
    F = np.clip(F[np.isfinite(d)], lower, upper)
    return list(F[np.argsort(d[np.isfinite(d)])])


def refine(corner: Corner, T, rows, lower, upper, ref, w, *, tol: float, band: float) -> list[np.ndarray]:
    """Return rows (k, 7) zoomed from each of ``rows`` (k, 7) over (θ4, s) jointly, all nine modes.

    Where the pose fixes θ4 only to ``band``, the distance over the solutions can change fast
    with θ4 within it (both triples near aligned: which pairs sweep together depends on it).
    From each row (θ4 = q4, s = q1 + σ q3): :data:`_ZOOMS` steps of a 9 × 9 grid over
    θ4 ± min(band, max(|θ4|, 1e-12)) / 8 and s ± 2π / GRID, each step around the nearest point
    so far (never moving θ4 beyond band of the row's), the bracket shrinking 4×.
    """
    rows = np.asarray(rows, dtype=float).reshape(-1, 7)
    k = rows.shape[0]
    if not k:
        return []
    t4 = rows[:, 3].copy()
    centre = np.stack([t4, rows[:, 0] + corner.triples[0][4] * rows[:, 2]], 1)  # (k, 2)
    half = np.stack([np.minimum(band, np.maximum(np.abs(t4), 1e-12)) / 8.0, np.full(k, _TWO_PI / GRID)], 1)
    best, out = _scores(rows, lower, upper, ref, w, tol), rows.copy()
    u = np.linspace(-1.0, 1.0, 9)
    for _ in range(_ZOOMS):
        th = np.clip(centre[:, :1] + half[:, :1] * u, (t4 - band)[:, None], (t4 + band)[:, None])  # (k, 9)
        TH = np.repeat(th, 9, axis=1)  # (k, 81): θ4 major
        S = np.tile(centre[:, 1:] + half[:, 1:] * u, (1, 9))
        Q = configurations(corner, T, TH.ravel(), S.ravel(), lower, upper, ref, w).reshape(
            k, 81 * len(MODES), 7
        )
        D = _scores(Q, lower, upper, ref, w, tol)  # (k, 81 · 9)
        j = np.argmin(D, axis=1)
        better = D[np.arange(k), j] < best
        best = np.where(better, D[np.arange(k), j], best)
        out[better] = Q[np.arange(k), j][better]
        p = j // len(MODES)
        centre[better] = np.stack([TH[np.arange(k), p], S[np.arange(k), p]], 1)[better]
        half *= 0.25
    return list(np.clip(out[np.isfinite(best)], lower, upper))


def _argmins(corner: Corner, T, theta4: float, starts: tuple[float, float], h: float) -> tuple[float, float]:
    """Return the s within h of each start where ε (shoulder) and ε' (wrist) are least, by zooming [rad]."""
    lo = np.array(starts) - h
    hi = np.array(starts) + h
    u = np.linspace(0.0, 1.0, 2 * _ZOOM)
    best = np.array(starts, dtype=float)
    for _ in range(_ZOOMS):
        grid = lo[:, None] + (hi - lo)[:, None] * u  # (2, Z)
        c = corner.parts(T, theta4, grid.ravel())
        e = np.stack([c["eps"][: u.size], c["eps_w"][u.size :]])
        m = np.argmin(e, axis=1)
        best = grid[[0, 1], m]
        step = (hi - lo) / (u.size - 1)
        lo, hi = best - step, best + step
    return float(best[0]), float(best[1])


def _vector(corner: Corner, T, theta4: float, s: float, key: str) -> np.ndarray:
    """Return ε n (2,) of the shoulder (``key`` "eps") or wrist ("eps_w") in the basis (b, a × b)."""
    c = corner.parts(T, theta4, np.array([s]))
    e, ang = float(c[key][0]), float(c["ni" if key == "eps" else "ni_w"][0])
    return np.array([e * math.cos(ang), e * math.sin(ang)])


def _zero_of(
    corner: Corner, T, theta4: float, s0: float, key: str, band: float, *, centre: float | None = None
) -> tuple[float, float] | None:
    """Return (θ4, s) near (theta4, s0) where the triple's ε = 0, θ4 within ``band`` of ``centre``, or None.

    ``centre`` defaults to theta4.

    Where the pose fixes θ4 only to its band (the stretched elbow), the pair's axes can be
    aligned exactly within it: Newton on the 2-vector ε n (θ4, s) = 0 (finite differences of
    step :data:`_FD`), at most :data:`_NEWTON` steps, accepted when |ε| ≤ FREE_EPS / 10.
    """
    mid = theta4 if centre is None else centre
    x = np.array([theta4, s0])
    for _ in range(_NEWTON):
        f = _vector(corner, T, x[0], x[1], key)
        if float(np.hypot(*f)) <= 0.1 * FREE_EPS:
            return (float(x[0]), float(x[1])) if abs(x[0] - mid) <= band else None
        J = np.column_stack(
            [
                (_vector(corner, T, x[0] + _FD, x[1], key) - f) / _FD,
                (_vector(corner, T, x[0], x[1] + _FD, key) - f) / _FD,
            ]
        )
        try:
            x = x - np.linalg.solve(J, f)
        except np.linalg.LinAlgError:
            return None
        if not np.isfinite(x).all() or abs(x[0] - mid) > 2.0 * band + 1e-12:
            return None
    return None
