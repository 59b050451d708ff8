"""The nearest solution of an SRS arm by a 1-D search over the arm angle ψ.

The search runs on every branch and feasible interval, plus the aligned-axes families
(NumPy reference of ``srs_search.c``).

On branch b the distance D(ψ) = Σ_j w_j (θ_j(ψ) − r_j)² is smooth inside an interval.

* Samples: a grid of :data:`GRID` + 1 points over [−π, π]; where a triple's outer axes
  come within 1 − |U| < :data:`REFINE_GAP` of aligned (U = aᵀ R c, the cosine of the
  middle angle's offset, extreme at ψ_x = atan2(U_s, U_c) or that + π) the outer angles
  turn fast over a ψ width ≈ √(2 gap/ρ) (ρ = |(U_s, U_c)|), so points ψ_x ± h/2^k close in
  on ψ_x down to max(width/20, :data:`REFINE_FLOOR`).
* Every local minimum of [lo, samples inside, hi] starts a safeguarded Newton iteration on
  D'(ψ) (analytic D', D''), bracketed by its neighbours; the interval ends are candidates.
* At an extreme with gap ≤ :data:`FAMILY_GAP` the axes are aligned to rounding: the outer
  angles are a family θ_i + σ θ_k = s (σ = +1 where U = +1, −1 where U = −1). The member
  nearest (r_i, r_k) within both boxes is closed form (a line clipped to a box, over the
  2π shifts of s); its ψ is the root near ψ_x of the tangent-type equation θ_i(ψ) = x
  (N cos x − D sin x = 0), where the regular closed form holds it exactly; where the
  axes are aligned to rounding (|sin(θ_mid − φ)| ≤ :data:`DIRECT_SIN` at ψ_x, the family
  within one ulp of ψ) the member itself: θ_i = x, θ_k from the residual rotation.

The answer is the in-limit candidate of least D.
"""

from __future__ import annotations

import math

import numpy as np

from planner.ik.srs.arm_angle import TAU_MARGIN, rotation
from planner.ik.srs.intervals import LIMIT_TOL

__all__ = ["GRID", "NEWTON_ITERS", "REFINE_GAP", "FAMILY_GAP", "REFINE_FLOOR", "samples", "nearest"]

GRID = 64  # grid intervals over the circle
NEWTON_ITERS = 40
REFINE_GAP = 1e-2  # 1 − |U| below this: refine the samples near the extreme
FAMILY_GAP = 1e-6  # 1 − |U| below this: the aligned family's nearest member is a candidate
REFINE_FLOOR = 1e-9  # rad: the finest refinement offset
DIRECT_SIN = 1e-11  # |sin(θ_mid − φ)| at ψ_x below this: the family member is built directly
_TWO_PI = 2.0 * math.pi


def _wrap_pi(x: float) -> float:
    d = x + math.pi
    if d < 0.0 or d >= _TWO_PI:
        d = math.fmod(d, _TWO_PI)
        if d < 0.0:
            d += _TWO_PI
    return d - math.pi


def extremes(V: np.ndarray) -> list[tuple[float, float, float, int, int, float]]:
    """Return the extremes of U per elbow sign and triple.

    (ψ_x, gap, σ, elbow, triple, ρ) of U's maximum (σ = +1, gap 1 − U) and minimum
    (σ = −1, gap 1 + U), per elbow sign and triple; V (2, 10, 3).
    """
    out = []
    for e in range(2):
        for t in range(2):
            U = V[e, 7 if t else 2]
            rho = math.hypot(U[0], U[1])
            pm = math.atan2(U[0], U[1])
            out.append((pm, 1.0 - (U[2] + rho), 1.0, e, t, rho))
            out.append((_wrap_pi(pm + math.pi), 1.0 + (U[2] - rho), -1.0, e, t, rho))
    return out


def samples(V: np.ndarray) -> np.ndarray:
    """Return the sorted ψ samples (the grid and the refinement near aligned extremes)."""
    pts = [-math.pi + _TWO_PI * i / GRID for i in range(GRID + 1)]
    h = _TWO_PI / GRID
    for px, gap, _s, _e, _t, rho in extremes(V):
        if not gap < REFINE_GAP or not rho > 0:
            continue
        floor = max(0.05 * math.sqrt(2.0 * max(gap, 0.0) / rho), REFINE_FLOOR)
        pts.append(px)
        d = 0.5 * h
        while d > floor:
            pts += [_wrap_pi(px + d), _wrap_pi(px - d)]
            d *= 0.5
    return np.sort(np.array(pts))


def family_member(lower, upper, ref, w, i: int, k: int, sigma: float, s: float) -> float:
    """Return θ_i of the family member nearest (r_i, r_k) within both boxes.

    The θ_i of the member of θ_i + σ θ_k = s (mod 2π) nearest (r_i, r_k) in the weighted
    norm within both boxes (NaN when none): on each line θ_i + σθ_k = s + 2πm the weighted
    projection x = (w_i r_i + w_k (c − σ r_k))/(w_i + w_k), clipped to the line's box.
    """
    best, bx = math.inf, math.nan
    for m in range(-4, 5):
        c = s + _TWO_PI * m
        lo, hi = (c - upper[k], c - lower[k]) if sigma > 0 else (c + lower[k], c + upper[k])
        lo, hi = max(lo, lower[i]), min(hi, upper[i])
        if lo > hi:
            continue
        wt = w[i] + w[k]
        x = (w[i] * ref[i] + w[k] * (c - sigma * ref[k])) / wt if wt > 0 else 0.5 * (lo + hi)
        x = min(max(x, lo), hi)
        tk = sigma * (c - x)
        v = w[i] * (x - ref[i]) ** 2 + w[k] * (tk - ref[k]) ** 2
        if v < best:
            best, bx = v, x
    return bx


def _aligned_sin(V: np.ndarray, t: int, psi: float) -> float:
    """|sin(θ_mid − φ)| = |(N, D)| of triple t at ψ (V (10, 3) of one elbow sign)."""
    N, D = (V[5], V[6]) if t else (V[0], V[1])
    s, c = math.sin(psi), math.cos(psi)
    return math.hypot(N[0] * s + N[1] * c + N[2], D[0] * s + D[1] * c + D[2])


def _direct_member(form, ps, e: int, t: int, psi: float, q: np.ndarray, x: float, lower) -> np.ndarray:
    """Return Q with θ_i = x and θ_k from the residual rotation.

    Q with θ_i = x and θ_k solved from the residual rotation (R(a, x) R(b, θ_mid))ᵀ R(ψ)
    about c, for a triple aligned to rounding (|sin(θ_mid − φ)| ≤ :data:`DIRECT_SIN`).
    """
    a, b, c = form._triples[t]
    i, j, k = (4, 5, 6) if t else (0, 1, 2)
    X = (ps.wrist if t else ps.shoulder)[0, e]
    R = X[0] * math.sin(psi) + X[1] * math.cos(psi) + X[2]
    m = np.cross(b, c)
    Rr = (rotation(a, x) @ rotation(b, q[j])).T @ R
    last = math.atan2(float(np.cross(m, Rr @ m) @ c), float((Rr @ m) @ m))
    out = q.copy()
    out[i] = x
    base = lower[k] - 1e-10
    out[k] = base + (last - base) % _TWO_PI
    return out


def _root_near(N, D, x: float, psi_x: float) -> float:
    """Return the root ψ nearest ψ_x (within 1e-3) of N(ψ) cos x − D(ψ) sin x = 0, else ψ_x."""
    cx, sx = math.cos(x), math.sin(x)
    A, B, C = (N[m] * cx - D[m] * sx for m in range(3))
    rho = math.hypot(A, B)
    best, gap = psi_x, math.inf
    if rho > 1e-300 and abs(-C / rho) <= 1.0 + 1e-12:
        half, delta = math.acos(min(max(-C / rho, -1.0), 1.0)), math.atan2(A, B)
        for r in (_wrap_pi(delta + half), _wrap_pi(delta - half)):
            g = abs(_wrap_pi(r - psi_x))
            if g < gap:
                best, gap = r, g
    return best if gap <= 1e-3 else psi_x


def nearest(form, ps, lower, upper, per, ref, w, *, window=None, ranked: bool = False):
    """Return the in-limit candidate of least D, or None.

    (value, b, ψ, q) of the in-limit candidate of least D, or None (see the module);
    ``per`` the feasible intervals per branch, ``ps`` the pose's setup (one pose). With
    ``ranked``, every in-limit candidate instead, as such tuples sorted by D (for the
    caller to take the first that passes its check).
    """
    lo_w, hi_w = (-math.inf, math.inf) if window is None else window

    def angles(psi):
        return form.angles(ps, np.atleast_1d(np.asarray(psi, dtype=float))[None], lower=lower, upper=upper)[0]

    def dist(q):
        return (w * (q - ref) ** 2).sum(-1)

    best: list = [math.inf, -1, 0.0, None]
    tol = LIMIT_TOL + TAU_MARGIN * float(ps.tau[0])
    every: list = []

    def offer(b, psi, q):
        d = float(dist(q))
        ok = bool(form.within(ps, q[None], lower=lower, upper=upper)[0])
        if ranked and math.isfinite(d) and ok:
            every.append((d, int(b), float(psi), q.copy()))
        if math.isfinite(d) and ok and d < best[0]:
            best[:] = [d, int(b), float(psi), q.copy()]

    ts_all = samples(ps.values[0])
    Dg = dist(angles(ts_all))  # (S, 8)
    starts = []  # (b, t, bracket lo, bracket hi)
    for b, ivs in enumerate(per):
        for lo, hi in ivs:
            qe = angles([lo, hi])[:, b]
            offer(b, lo, qe[0])
            offer(b, hi, qe[1])
            if not hi > lo:
                continue
            inside = np.flatnonzero((ts_all > lo) & (ts_all < hi))
            keep = inside[np.concatenate([[True], np.diff(ts_all[inside]) > 0])] if inside.size else inside
            ts = np.concatenate([[lo], ts_all[keep], [hi]])
            ds = np.concatenate([dist(qe[:1]), Dg[keep, b], dist(qe[1:])])
            left = np.concatenate([[np.inf], ds[:-1]])
            right = np.concatenate([ds[1:], [np.inf]])
            for m in np.flatnonzero((ds <= left) & (ds <= right)):
                starts.append((b, ts[m], ts[max(m - 1, 0)], ts[min(m + 1, ts.size - 1)]))
    if starts:
        br, t, a, c = (np.array(x) for x in zip(*starts, strict=True))
        br = br.astype(int)
        t = _newton(form, ps, lower, upper, ref, w, br, t.astype(float), a.astype(float), c.astype(float))
        qs = angles(t)[np.arange(t.size), br]
        for b, psi, q in zip(br, t, qs, strict=True):
            offer(b, psi, q)
    for px, gap, sigma, e, tr, _rho in extremes(ps.values[0]):
        if not gap <= FAMILY_GAP or px < lo_w or px > hi_w:
            continue
        i, k = (4, 6) if tr else (0, 2)
        Q = angles(px)[0]
        V = ps.values[0, e]
        N, D = (V[5], V[6]) if tr else (V[0], V[1])
        for r in range(4):
            offer(4 * e + r, px, Q[4 * e + r])
        for r in range(4):
            q = Q[4 * e + r]
            x = family_member(lower, upper, ref, w, i, k, sigma, q[i] + sigma * q[k])
            if math.isnan(x):
                continue
            psi = _root_near(N, D, x, px)
            R = angles(psi)[0]
            for rr in range(4):
                offer(4 * e + rr, psi, R[4 * e + rr])
            if _aligned_sin(V, tr, px) <= DIRECT_SIN:  # aligned to rounding: the member itself
                q = _direct_member(form, ps, e, tr, px, q, x, lower - tol + LIMIT_TOL)
                o = 1 - tr
                io, ko = (4, 6) if o else (0, 2)
                if _aligned_sin(V, o, px) <= DIRECT_SIN:  # the other triple aligned at the same ψ too
                    so = 1.0 if V[7 if o else 2] @ [math.sin(px), math.cos(px), 1.0] > 0 else -1.0
                    xo = family_member(lower, upper, ref, w, io, ko, so, q[io] + so * q[ko])
                    if not math.isnan(xo):
                        q = _direct_member(form, ps, e, o, px, q, xo, lower - tol + LIMIT_TOL)
                offer(4 * e + r, px, q)
    if ranked:
        return sorted(every, key=lambda c: c[0])
    if best[1] < 0:
        return None
    return tuple(best)


def _newton(form, ps, lower, upper, ref, w, br, t, a, c):
    """Run a safeguarded Newton iteration on dD/dψ from every start.

    Safeguarded Newton on f(ψ) = ½ dD/dψ for every start (vectorized): the bracket
    [a, c] shrinks on the sign of f; a step leaving it, or D'' ≤ 0, bisects.
    """
    idx = np.arange(t.size)
    active = c > a
    for _ in range(NEWTON_ITERS):
        if not active.any():
            break
        q = form.angles(ps, t[None], lower=lower, upper=upper)[0][idx, br]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # non-finite f: stops
            d1, d2 = form.derivatives(ps, t, br)
        e = q - ref
        f = (w * e * d1).sum(-1)
        h = (w * (d1 * d1 + e * d2)).sum(-1)
        a = np.where(active & (f < 0), t, a)
        c = np.where(active & (f > 0), t, c)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = np.where(h > 0, t - f / h, np.nan)
        new = np.where((new > a) & (new < c), new, 0.5 * (a + c))
        done = (np.abs(new - t) < 1e-13) | (c - a < 1e-13) | ~np.isfinite(f)
        t = np.where(active & np.isfinite(f), new, t)
        active &= ~done
    return t
