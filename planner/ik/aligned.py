"""The reduced problem of an arm near aligned axes: the elbow stretched, a triple of axes on one line.

On an SRS arm with the elbow stretched (θ4 = 0) and θ2 = 0 (or θ6 = 0, or both), the odd
axes A = {1, 3, 5} ({3, 5, 7}, or all four) lie on one line u, and the solutions of a pose
there form the affine family Σ_{j∈A} s_j θ_j = c (s_j = ±1 the axes' senses along u), with
the even joints between them at 0 and the rest fixed: 2-dimensional (one triple aligned) or
3-dimensional (both, the **aligned corner**). The pose Jacobian J (6 × 7) has rank 5 (4)
there: its columns cannot translate the hand along u (the reach), and at the corner not
along one more direction of the twists of rotations about axes perpendicular to u.

On an arm a deviation δ off that structure (:mod:`planner.ik.near`) the solutions are a
curve near the family, J's smallest singular values are ~δ, and Newton's basin on the full
system is only ~δ / L (L ≈ 1 m the Lipschitz constant of J): ~1e-4 rad for δ = 1e-4 m,
where the family's seeds lie O(1) rad from the curve. This module eliminates the
well-conditioned part (variable projection, Lyapunov–Schmidt):

* the **family coordinates** a = θ_F, F = A without one dependent joint d (|F| = 1 or 2 free
  parameters of the ideal family plus its transverse ones: F has |A| − 1 members);
* the **range variables** b = the other joints, whose Jacobian columns J_b span J's range at
  the family (σ_min(J_b) = O(1) unless the even axes are nearly parallel).

For fixed a, the inner Gauss–Newton steps δb = J_b⁺ e drive e(a, b) onto the cokernel
(e ⟂ range J_b); the outer steps are Gauss–Newton on the reduced residual r(a) = e(a, b(a))
with the projected Jacobian D = (I − J_b J_b⁺) J_a (the Schur complement): r ~ δ and D ~ δ
alike, so the outer iteration converges from O(1) away, where full Newton needs 1e-4. The
zero set of r is the real arm's solution curve (2 equations in 3 unknowns at the corner,
1 in 2 with one triple aligned).

Along it, :func:`slide` minimizes Σ w_j (θ_j − r_j)² within the limits: steps along the
curve's tangent (t_a the null vector of D, t = (t_a, −J_b⁺ J_a t_a)) by the secant on the
directional derivative g = tᵀ W (q − q_ref), each restored onto r = 0 by the reduced
iteration, kept when nearer; a step is cut where a joint meets its bound (the arc's end).

Nothing here is a proof: every point returned is checked by its caller (pose error by the
arm's own forward kinematics, the limits).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from planner.ik import numeric_lm

__all__ = [
    "aligned_sets",
    "bound_cases",
    "family_seeds",
    "flips",
    "landings",
    "pair_landings",
    "reduced_solve",
    "slide",
    "split",
]

_WIDE = 0.2  # rad: θ2 or θ6 this near 0 is also tried as aligned (aligned_sets)
_OUTER = 40  # most outer (family) steps of one reduced solve
_INNER = 8  # most inner (range) Gauss–Newton steps per outer step
_INNER_TOL = 1e-13  # max |δb| [rad] at which the inner iteration stops
_HALVINGS = 8  # the outer step is halved at most this many times
_PATIENCE = 3  # outer steps without halving ‖e‖ before the reduced solve stops (no zero of r near)
_DAMP = 1e-30  # λ of the box least-squares steps (keeps them strictly convex)
_MAX_STEP = 0.5  # rad: largest change of one joint in one step
_SLIDE_ITERS = 40  # most steps of one slide
_SLIDE_GAIN = 1e-14  # slide stops where the secant step would gain less than this [rad²]
_SLIDE_CUTS = 12  # a slide step is quartered at most this many times
_LANDING_STEPS = 2  # Gauss–Newton steps on the range variables at each lattice point (landings)


def aligned_sets(x: np.ndarray, small: float, *, wide: float = _WIDE) -> list[np.ndarray]:
    """Return the sets A (bool, (7,)) of aligned odd joints to try at a 7R SRS arm's configuration x.

    The elbow stretched (|θ4| ≤ ``small`` [rad]) and θ2 or θ6 (or both) within ``small`` of
    0: A = {1, 3, 5}, {3, 5, 7} or all four odd joints (0-based 0, 2, 4, 6). A θ2 or θ6
    within ``wide`` (0.2 rad) but not ``small`` adds the set with its axes aligned too: its
    outer axis is then nearly parallel to the line, and the range variables of the smaller
    set are ill-conditioned (σ_min(J_b) ~ |θ|). Empty otherwise.
    """
    a = np.abs(x)
    if a[3] > small:
        return []
    out = []
    for shoulder in {a[1] <= small, a[1] <= wide}:
        for wrist in {a[5] <= small, a[5] <= wide}:
            if shoulder or wrist:
                A = np.zeros(7, dtype=bool)
                A[[2, 4]] = True
                A[0], A[6] = shoulder, wrist
                out.append(A)
    return out


def flips(x: np.ndarray) -> list[np.ndarray]:
    """Return x and its shoulder and wrist flips, each joint wrapped into [−π, π) (7,) each.

    The shoulder flip (θ1 + π, −θ2, θ3 + π) and the wrist flip (θ5 + π, −θ6, θ7 + π) leave the
    pose of an SRS arm whose axes 1, 3 (5, 7) are parallel at θ2 = 0 (θ6 = 0) unchanged:
    R_u(π) R_v(−θ) R_u(π) = R_v(θ) for u ⟂ v. They are the other branches of x's family
    when the limits cut those off at the ideal arm's parameter values (only seeds: every
    answer is checked).
    """
    out = [x]
    for idx in ((0, 1, 2), (4, 5, 6)):
        y = x.copy()
        y[idx[0]] += math.pi
        y[idx[1]] = -y[idx[1]]
        y[idx[2]] += math.pi
        out.append((y + math.pi) % (2.0 * math.pi) - math.pi)
    return out


def _even_between(A: np.ndarray) -> np.ndarray:
    """Return the even joints between two members of A (bool, (7,)): those the family holds at 0."""
    E = np.zeros(7, dtype=bool)
    for j in (1, 3, 5):
        E[j] = bool(A[j - 1] and A[j + 1])
    return E


def split(A: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Return the family coordinates F (bool, (7,)): A without its joint farthest from its bounds."""
    margin = np.where(A, np.minimum(q - lower, upper - q), -np.inf)
    F = A.copy()
    F[int(np.argmax(margin))] = False
    return F


def _projector(Jb: np.ndarray) -> tuple[np.ndarray, float]:
    """Return (Q, σ_min): an orthonormal basis Q (6, k) of range J_b and its smallest singular value."""
    U, s, _ = np.linalg.svd(Jb, full_matrices=False)
    return U, float(s[-1]) if s.size else 0.0


def _step(J: np.ndarray, e: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Δ = argmin ‖J Δ − e‖ (the minimum-norm one) within lb ≤ Δ ≤ ub: lstsq, else the box step."""
    d = np.linalg.lstsq(J, e, rcond=1e-12)[0]
    if np.all(d >= lb) and np.all(d <= ub):
        return d
    return numeric_lm.box_lm_step(J, e, _DAMP * max(float(np.abs(J).max()), 1e-300) ** 2, lb, ub)


def _inner(
    search, q: np.ndarray, b: np.ndarray, lower, upper, *, steps: int = _INNER
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss–Newton on the range variables b from q within the limits (≤ ``steps``): (q, e, J) at its end."""
    e, J = search.error_jacobian(q)
    err = float(np.linalg.norm(e))
    for _ in range(steps):
        lb, ub = np.maximum(lower[b] - q[b], -_MAX_STEP), np.minimum(upper[b] - q[b], _MAX_STEP)
        db = _step(J[:, b], e, lb, ub)
        if not np.all(np.isfinite(db)):
            break
        x = q.copy()
        x[b] = np.clip(q[b] + db, lower[b], upper[b])
        e_new, J_new = search.error_jacobian(x)
        err_new = float(np.linalg.norm(e_new))
        if not err_new <= err:
            break
        q, e, J, err = x, e_new, J_new, err_new
        if float(np.abs(db).max()) <= _INNER_TOL:
            break
    return q, e, J


def reduced_solve(
    search,
    q: np.ndarray,
    F: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    tol: float,
    held: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Solve e(q) = 0 from q by the reduced iteration (module docstring): (q, ‖e‖ [m, rad]).

    ``search`` gives e and J (:class:`planner.ik.numeric_lm.Search`); F (7,) bool the family
    coordinates; ``held`` (7,) bool joints kept at q's value (on a bound: the solutions there are
    isolated points of the curve's ends, and F solves the cokernel's equations with them);
    q stays within [lower, upper]. It stops at ‖e‖ ≤ ``tol``, where no halved
    outer step lowers ‖e‖, after 3 outer steps without halving it, or after 40. With F empty
    (all the family's joints but one held) only the inner iteration runs, up to 40 steps: the
    6 equations in the 5 unknowns b are then consistent only at an isolated corner of the box,
    where Gauss–Newton converges quadratically (J_b of full column rank).
    """
    b = ~F if held is None else ~F & ~held
    q = np.clip(np.array(q, dtype=float), lower, upper)
    q, e, J = _inner(search, q, b, lower, upper, steps=_INNER if F.any() else _OUTER)
    err = float(np.linalg.norm(e))
    if not F.any():  # every family joint held or dependent: Gauss–Newton on the rest alone
        return q, err
    milestone, since = err, 0
    for _ in range(_OUTER):
        if err <= tol or since >= _PATIENCE:
            break
        Q, _ = _projector(J[:, b])
        D = J[:, F] - Q @ (Q.T @ J[:, F])
        r = e - Q @ (Q.T @ e)
        lb = np.maximum(lower[F] - q[F], -_MAX_STEP)
        ub = np.minimum(upper[F] - q[F], _MAX_STEP)
        da = _step(D, r, lb, ub)
        if not np.all(np.isfinite(da)):
            break
        for _ in range(_HALVINGS):
            x = q.copy()
            x[F] = np.clip(q[F] + da, lower[F], upper[F])
            x, e_new, J_new = _inner(search, x, b, lower, upper)
            err_new = float(np.linalg.norm(e_new))
            if err_new < err:
                break
            da = 0.5 * da
        else:
            break
        q, e, J, err = x, e_new, J_new, err_new
        since += 1
        if err <= 0.5 * milestone:
            milestone, since = err, 0
    return q, err


def _tangent(J: np.ndarray, F: np.ndarray) -> np.ndarray | None:
    """Return the unit tangent t (7,) of the solution curve at a solution (module docstring), or None."""
    b = ~F
    Q, smin = _projector(J[:, b])
    if not smin > 1e-8:
        return None
    D = J[:, F] - Q @ (Q.T @ J[:, F])
    _, s, Vt = np.linalg.svd(D)
    ta = Vt[-1]
    if F.sum() > 1 and not s[-2] > 1e-12 * max(float(s[0]), 1e-300):
        return None  # D of rank < |F| − 1: the curve is not one curve here
    t = np.zeros(7)
    t[F] = ta
    t[b] = -np.linalg.lstsq(J[:, b], J[:, F] @ ta, rcond=None)[0]
    return t / np.linalg.norm(t)


def slide(
    search,
    q: np.ndarray,
    q_ref: np.ndarray,
    w: np.ndarray,
    F: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    tol: float,
) -> np.ndarray:
    """Move the solution q along the solution curve to the nearest point to q_ref (module docstring).

    Minimizes Σ w_j (q_j − r_j)² (w (7,) > 0) within [lower, upper]; each step is restored
    onto e = 0 by :func:`reduced_solve` to ``tol`` and kept when nearer; a step that is not is
    quartered (at most :data:`_SLIDE_CUTS` times), and the next one starts from 4× the fraction
    that worked (up to the full step: the failed restorations, which run to their patience,
    were two thirds of a slide's time where the curve bends). Returns a solution (‖e‖ ≤ tol)
    no farther from q_ref than q, or q itself.
    """

    def dist(x):
        return float(w @ (x - q_ref) ** 2)

    best, best_d = q, dist(q)
    x, prev, trust = q, None, 1.0
    for _ in range(_SLIDE_ITERS):
        _, J = search.error_jacobian(x)
        t = _tangent(J, F)
        if t is None:
            break
        if prev is not None and t @ prev[2] < 0.0:
            t = -t
        g, h = float(t @ (w * (x - q_ref))), float(t @ (w * t))
        if prev is not None:
            ds = float(t @ (x - prev[0]))
            if ds != 0.0 and (g - prev[1]) / ds > 0.0:
                h = (g - prev[1]) / ds
        step = -g / h
        if g * g / h <= _SLIDE_GAIN:
            break
        dx = step * t
        up, down = x >= upper, x <= lower
        if ((up & (dx > 0.0)) | (down & (dx < 0.0))).any():
            break  # a joint on its bound blocks the curve: the arc's end
        moving = (dx != 0.0) & ~(up | down)
        reach = np.full(7, np.inf)
        reach[moving] = np.where(dx > 0.0, upper - x, lower - x)[moving] / dx[moving]
        frac = min(trust, float(reach.min()))
        moved = None
        for _ in range(_SLIDE_CUTS):
            y, err = reduced_solve(search, np.clip(x + frac * dx, lower, upper), F, lower, upper, tol=tol)
            if err <= tol and dist(y) < best_d:
                moved = y
                break
            frac *= 0.25
        if moved is None:
            break
        trust = min(1.0, 4.0 * frac)  # the next step starts from the fraction that worked, quadrupled
        prev = (x, g, t)
        best, best_d = moved, dist(moved)
        if float(np.abs(moved - x).max()) < 1e-13:
            break
        x = moved
    return best


def bound_cases(A: np.ndarray, lower: np.ndarray, upper: np.ndarray, *, most: int = 2) -> list[np.ndarray]:
    """Return the family's joints put on bounds: x_H (7,), NaN off H, for every H ⊂ A of 1 … ``most`` joints.

    Each joint of H at its lower or its upper bound (2^|H| cases per H), H leaving at least one
    joint of A free. Where the real arm's solution curve ends on (or passes through) such a
    face of the box, that end is an isolated point: with |H| = 1 the |A| − 2 free family
    coordinates solve the cokernel's |A| − 2 equations; with |H| = 2 on one triple only the
    dependent joint is left, and the 6 equations in the 5 others are consistent only where
    the curve passes through the box's corner (:func:`reduced_solve` with ``held``).
    """
    idx = np.flatnonzero(A)
    out = []
    for k in range(1, min(most, idx.size - 1) + 1):
        for sub in itertools.combinations(idx, k):
            for sides in itertools.product((lower, upper), repeat=k):
                x = np.full(7, np.nan)
                x[list(sub)] = [side[j] for side, j in zip(sides, sub, strict=True)]
                out.append(x)
    return out


def family_seeds(
    x: np.ndarray,
    A: np.ndarray,
    sense: np.ndarray,
    ref: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    scatter: int,
    rng: np.random.Generator,
    at: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Return seeds on the ideal family through x: Σ_{j∈A} s_j θ_j = c + 2πk, the even joints between at 0.

    x (7,) a member (an ideal solution, :func:`aligned_sets` A), sense (7,) s_j = ±1 on A.
    ``at`` (7,), NaN but on a subset H of A (:func:`bound_cases`): those joints held at its
    values, the others of A (the free ones) meeting the sum. For every turn k whose sum the
    free joints' limits reach: ref's free joints projected onto the sum (φ_j = s_j θ_j =
    clip(s_j r_j + Δ) within φ_j's range, Δ by bisection: the KKT point of the nearest member
    in the unweighted norm, ref within the limits or not), then ``scatter`` members drawn
    uniformly (the dependent φ from the sum, kept when within its range; none with one free
    joint, which the sum fixes). The other joints are x's.
    """
    c = float(sense[A] @ x[A])
    base = x.copy()
    base[_even_between(A)] = 0.0
    free = A.copy()
    if at is not None:
        held = ~np.isnan(at)
        base[held] = at[held]
        c -= float(sense[held] @ at[held])
        free &= ~held
    idx = np.flatnonzero(free)
    s, lo, hi = _phi_ranges(idx, sense, lower, upper)
    out = []
    for k in _turns(c, lo, hi):
        goal = c + 2.0 * math.pi * k
        r = s * ref[idx]
        a, b = float((lo - r).min()), float((hi - r).max())
        for _ in range(60):
            mid = 0.5 * (a + b)
            a, b = (mid, b) if np.clip(r + mid, lo, hi).sum() < goal else (a, mid)
        y = base.copy()
        y[idx] = s * np.clip(r + 0.5 * (a + b), lo, hi)
        out.append(y)
        if idx.size < 2:
            continue
        phi = rng.uniform(lo, hi, (scatter, idx.size))
        phi[:, -1] = goal - phi[:, :-1].sum(1)
        for p in phi[(phi[:, -1] >= lo[-1]) & (phi[:, -1] <= hi[-1])]:
            y = base.copy()
            y[idx] = s * p
            out.append(y)
    return out


def _phi_ranges(idx: np.ndarray, sense: np.ndarray, lower: np.ndarray, upper: np.ndarray):
    """Return (s, lo, hi): the signs s_j and the ranges [lo, hi] of φ_j = s_j θ_j of the joints ``idx``."""
    s = sense[idx]
    return s, np.minimum(s * lower[idx], s * upper[idx]), np.maximum(s * lower[idx], s * upper[idx])


def _turns(c: float, lo: np.ndarray, hi: np.ndarray) -> range:
    """Return the turns k whose sum c + 2πk the ranges [lo, hi] (of the φ_j) reach."""
    turn = 2.0 * math.pi
    return range(math.ceil((lo.sum() - c) / turn), math.floor((hi.sum() - c) / turn) + 1)


def _pinv_solve(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Return M⁺ v for stacked M (N, 6, k), v (N, 6): the SVD, singular values below 1e-12 σ_max dropped."""
    U, S, Vt = np.linalg.svd(M, full_matrices=False)
    inv = np.where(S > 1e-12 * S[:, :1], 1.0 / np.where(S > 0.0, S, 1.0), 0.0)
    return np.einsum("nji,nj,nkj->nk", Vt, inv * np.einsum("nji,nj->ni", U, v), Vt.transpose(0, 2, 1))


def _restored(search, Y: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton on the range variables b of the rows of Y (N, 7), in place: (E (N, 6), J (N, 6, 7)) after.

    :data:`_LANDING_STEPS` unconstrained steps δb = J_b⁺ e, then e and J at the result.
    """
    for step in range(_LANDING_STEPS + 1):
        pairs = [search.error_jacobian(y) for y in Y]
        E = np.array([e for e, _ in pairs]).reshape(-1, 6)
        J = np.array([j for _, j in pairs]).reshape(-1, 6, 7)
        if step < _LANDING_STEPS:
            Y[:, b] += _pinv_solve(J[:, :, b], E)
    return E, J


def landings(
    search,
    x: np.ndarray,
    A: np.ndarray,
    sense: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    spacing: float,
) -> np.ndarray:
    """Return predicted points of the real solution curves over x's whole family: (m, 7).

    The family's slice of the box (every turn k of Σ_{j∈A} s_j θ_j = c + 2πk, the even joints
    between at 0, the other joints x's; :func:`family_seeds`) is covered by a lattice of the
    free φ_j = s_j θ_j (A but its last joint d, which the sum fixes; the centres of cells of
    ``spacing`` [rad], kept where φ_d is within its range). At each lattice point,
    :data:`_LANDING_STEPS` Gauss–Newton steps δb = J_b⁺ e on the range variables b (all but
    F = A without d), then one outer step Δa = D⁺ r (module docstring), predict the nearest
    point of the zero set of r; it is kept where ‖Δa‖∞ ≤ 2 ``spacing``. Every arc of the real
    curves passes within ½ √|F| ``spacing`` of a lattice point, so the landings sample each
    arc longer than about the spacing (the drawn members of :func:`family_seeds` can all
    miss one). Where r has a minimum short of 0 (at the corner, poses at a maximum of the
    real reach over the family) landings are predicted where no solution is: they are seeds
    only, each solved (:func:`reduced_solve`) and checked by the caller. The steps are
    unconstrained (b moves by ~the arm's deviation), on all lattice points at once (stacked
    SVDs), and the points clipped into [lower, upper].
    """
    idx = np.flatnonzero(A)
    base = x.copy()
    base[_even_between(A)] = 0.0
    s, lo, hi = _phi_ranges(idx, sense, lower, upper)
    phi = _lattice(float(sense[A] @ x[A]), lo, hi, spacing)
    Y = np.repeat(base[None], len(phi), 0)
    Y[:, idx] = s * phi if len(phi) else Y[:, idx]
    F = A.copy()
    F[idx[-1]] = False
    return _land(search, Y, F, lower, upper, spacing)


def pair_landings(
    search,
    x: np.ndarray,
    pairs: list[tuple[int, int]],
    sense: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    spacing: float,
) -> np.ndarray:
    """Return predicted points of the real solution curves over x's pair family: (m, 7).

    With the elbow bent and θ2 (θ6) at 0, axes 1 and 3 (5 and 7) coincide on the ideal arm, and
    its solutions keep only each pair's θ_a + s_b θ_b = c (``pairs`` the (a, b), s = ``sense``
    (7,) ±1 at b, +1 at a), the joint between at 0: a family of one free parameter per pair,
    near which the real arm's solutions are a curve (one pair: through it; both: in the
    2-dimensional family). The lattice of :func:`landings` per pair (θ_a on cells of
    ``spacing``, θ_b from the sum on every turn within its range), over both pairs their
    product, each point landed as there (F the pairs' first joints).
    """
    Y = x[None].copy()
    F = np.zeros(7, dtype=bool)
    for a, b in pairs:
        idx = np.array([a, b])
        s, lo, hi = _phi_ranges(idx, sense, lower, upper)
        phi = s * _lattice(float(sense[idx] @ x[idx]), lo, hi, spacing)
        Y = np.repeat(Y, len(phi), 0)
        Y[:, idx] = np.tile(phi, (len(Y) // max(len(phi), 1), 1))
        Y[:, (a + b) // 2] = 0.0
        F[a] = True
    return _land(search, Y, F, lower, upper, spacing)


def _lattice(c: float, lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    """Return the lattice points φ (m, k) of Σ φ_j = c + 2πk in the box [lo, hi] (:func:`landings`).

    The first k − 1 coordinates on the centres of cells of ``spacing``, the last from the sum
    of every turn, kept where within its range.
    """
    cells = [
        lo[j] + spacing * (0.5 + np.arange(max(1, round((hi[j] - lo[j]) / spacing))))
        for j in range(lo.size - 1)
    ]
    grid = np.stack(np.meshgrid(*cells, indexing="ij"), -1).reshape(-1, lo.size - 1)
    phi = []
    for k in _turns(c, lo, hi):
        dep = c + 2.0 * math.pi * k - grid.sum(1)
        inside = (dep >= lo[-1]) & (dep <= hi[-1])
        phi.append(np.column_stack([grid[inside], dep[inside]]))
    return np.concatenate(phi) if phi else np.zeros((0, lo.size))


def _land(search, Y: np.ndarray, F: np.ndarray, lower, upper, spacing: float) -> np.ndarray:
    """Return the rows of Y (m, 7) landed on the real curves (:func:`landings`), clipped, those kept."""
    if not len(Y):
        return Y
    b = ~F
    E, J = _restored(search, Y, b)
    U = np.linalg.svd(J[:, :, b], full_matrices=False)[0]
    r = E - np.einsum("nij,nj->ni", U, np.einsum("nji,nj->ni", U, E))
    D = J[:, :, F] - U @ (U.transpose(0, 2, 1) @ J[:, :, F])
    da = _pinv_solve(D, r)
    keep = np.abs(da).max(1) <= 2.0 * spacing
    Y[:, F] += da
    return np.clip(Y[keep], lower, upper)
