"""The joint-cost problem as convex QPs, one per joint, solved by an active-set QP solver.

With cost ∫ ‖q⃛‖² dt = Σ_j ∫ q⃛_j² dt and per-joint constraints (triple integrator of
:mod:`planner.trajopt.transcription`, rest at both ends, q(T) = q_goal, box bounds on
q, q̇, q̈, q⃛), the transcription separates into n independent QPs. Each is condensed
onto its normalized jerks u ∈ R^{K−1} (the start state q0, 0, 0 substituted):

    q_k = q0 + G_q[k] u,   q'_k = G_v[k] u,   q''_k = G_a[k] u       (exact propagation)

    minimize    h_s ‖u‖²                               (P = 2 h_s I: well conditioned)
    subject to  G_q[K−1] u = q_goal − q0,  G_v[K−1] u = 0,  G_a[K−1] u = 0
                lower − q0 ≤ G_q[k] u ≤ upper − q0,  |G_v[k] u| ≤ v_max T,
                lower − q0 ≤ (G_q + h/3 G_v)[k] u, (G_q + 2h/3 G_v + h²/6 G_a)[k] u ≤ upper − q0
                (the Bézier points of each interval's cubic: the limits hold between knots),
                |(G_v + h/2 G_a)[k] u| ≤ v_max T
                (the middle Bézier point of each interval's velocity quadratic: the bound
                holds between knots), |G_a[k] u| ≤ a_max T²   (k = 1 … K−2),   |u| ≤ j_max T³,
                lo_v ≤ W_v u ≤ hi_v   (via points, :mod:`planner.trajopt.via`: the cubic's value
                or derivative at a time inside interval k, W_v = w₀ G_q[k] + w₁ G_v[k] + w₂ G_a[k]
                + w₃ e_k; an equality row when lo_v = hi_v),

with lower and upper moved inward by ``transcription.LIMIT_MARGIN`` (except the Bézier
point fixed at a q_goal on a limit: ``transcription.bezier_bounds``) and the rate bounds scaled
by 1 − ``transcription.RATE_MARGIN``, so that the rounding of the solution leaves the cubic
inside the limits and bounds themselves. (Interval 0 starts at rest: its P1 = P2 = q0 and
its velocity's middle point is 0, so it needs no rows.)

The optimum of a convex QP is global, so never worse than a feasible seed. The dense
active-set solvers (DAQP, quadprog through qpsolvers) solve it to machine precision
(benchmarks/trajopt.md times them); the sparse ADMM of OSQP on the uncondensed
transcription needed 10⁴ iterations and stayed ~1e-4 rad off when bounds were active
(the triple integrator's conditioning grows like K⁶), so it is offered, not default.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.sparse as sp

from planner._qp_solvers import available, qpsolvers_options
from planner._silence import silenced
from planner.errors import InfeasibleProblem, InvalidInput, NotConverged
from planner.trajopt.transcription import Layout
from planner.trajopt.via import weights

__all__ = ["propagation", "solve_joint_qp", "qp_solvers"]


def qp_solvers() -> list[str]:
    """Return the qpsolvers backends usable here, preferred first (:func:`planner._qp_solvers.available`)."""
    return available()


_PROPAGATION: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def propagation(knots: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the knot states' linear dependence on the jerks from rest.

    (G_q, G_v, G_a), each (K, K − 1): the knot states' linear dependence on the jerks
    from rest, by the exact zero-order-hold steps (cached per K).
    """
    if knots not in _PROPAGATION:
        N, h = knots - 1, 1.0 / (knots - 1)
        Gq, Gv, Ga = (np.zeros((knots, N)) for _ in range(3))
        for k in range(N):
            e = np.zeros(N)
            e[k] = 1.0
            Gq[k + 1] = Gq[k] + h * Gv[k] + h**2 / 2 * Ga[k] + h**3 / 6 * e
            Gv[k + 1] = Gv[k] + h * Ga[k] + h**2 / 2 * e
            Ga[k + 1] = Ga[k] + h * e
        _PROPAGATION[knots] = (Gq, Gv, Ga)
    return _PROPAGATION[knots]


def _rows(Gq, Gv, Ga, q0j, lo, hi, hull_lo, hull_hi, vb, ab):
    """Return the inequalities G u ≤ b of one joint and their labels.

    Inequalities G u ≤ b of one joint, each row scaled to unit norm, and their labels
    (block, knot or interval, sign, scale) for the multipliers. ``lo, hi``: the knots' bounds,
    ``hull_lo, hull_hi`` (2, K − 1): the Bézier points' (transcription.bezier_bounds); ``vb``
    bounds the knot velocities and the middle Bézier points of the velocity quadratics
    (block "vmid", transcription.velocity_midpoints).
    """
    inner = slice(1, Gq.shape[0] - 1)
    h = 1.0 / (Gq.shape[0] - 1)
    # Bézier points P1, P2 of the cubic on intervals 1 … K−2 (interval 0 starts at rest:
    # its P1 = P2 = q0): within the limits, the whole interval is (see nlp.HandNLP)
    hull = ((Gq + h / 3 * Gv)[inner], (Gq + 2 * h / 3 * Gv + h**2 / 6 * Ga)[inner])
    G, b, labels = [], [], []
    blocks = [("q", Gq[inner], lo - q0j, hi - q0j)]
    blocks += [("hull", hull[i], hull_lo[i, 1:] - q0j, hull_hi[i, 1:] - q0j) for i in (0, 1)]
    blocks += [("qd", Gv[inner], -vb, vb), ("vmid", (Gv + h / 2 * Ga)[inner], -vb, vb)]
    blocks += [("qdd", Ga[inner], -ab, ab)]
    for block, rows, low, high in blocks:
        if not np.all(np.isfinite(high)):
            continue
        norm = np.linalg.norm(rows, axis=1)
        G += [rows / norm[:, None], -rows / norm[:, None]]
        b += [high / norm, -low / norm]
        ks = np.arange(1, Gq.shape[0] - 1)
        labels += [(block, k, 1.0, s) for k, s in zip(ks, 1.0 / norm, strict=True)]
        labels += [(block, k, -1.0, s) for k, s in zip(ks, 1.0 / norm, strict=True)]
    return np.vstack(G), np.concatenate(b), labels


def _via_rows(Gq, Gv, Ga, via, j: int, q0j: float):
    """Return the via rows of joint j: equalities (A, c), inequalities (G, b) and their labels.

    ``via``: rows (k, τ, order, lo (n,), hi (n,)) of the cubic's derivative ``order`` at τ
    inside interval k (:func:`planner.trajopt.via.weights`; the value for order 0, from which
    q0 is subtracted). Inequalities are scaled to unit norm, labelled (row, sign, scale).
    """
    N = Gq.shape[1]
    A: list = []
    c: list = []
    G: list = []
    b: list = []
    labels: list[tuple] = []
    for r, (k, tau, order, lo, hi) in enumerate(via):
        w = weights(tau, order)
        e = np.zeros(N)
        e[k] = 1.0
        row = w[0] * Gq[k] + w[1] * Gv[k] + w[2] * Ga[k] + w[3] * e
        shift = q0j if order == 0 else 0.0
        low, high = lo[j] - shift, hi[j] - shift
        if low == high:
            A.append(row)
            c.append(low)
            labels.append((r, "eq", 1.0))
            continue
        norm = float(np.linalg.norm(row))
        G += [row / norm, -row / norm]
        b += [high / norm, -low / norm]
        labels += [(r, 1.0, 1.0 / norm), (r, -1.0, 1.0 / norm)]
    return A, c, G, b, labels


def _equality_optimum(A_rows: np.ndarray, C: np.ndarray, h: float):
    """Return (U, Y) of min h‖u‖² s.t. A u = c for every column c of C, or None when A is degenerate.

    The KKT conditions 2 h u + Aᵀ y = 0, A u = c give u = Aᵀ w with (A Aᵀ) w = c and
    y = −2 h w; solved by the QR factorization of (D A)ᵀ with D scaling every row to unit
    norm (the rows' scales differ by powers of h). None when R is singular to 1e-12 of its
    largest pivot (dependent rows: the backend decides feasibility).
    """
    d = 1.0 / np.linalg.norm(A_rows, axis=1)
    Qf, R = np.linalg.qr((A_rows * d[:, None]).T)
    pivots = np.abs(np.diag(R))
    if pivots.min() <= 1e-12 * pivots.max():
        return None
    W = np.linalg.solve(R, np.linalg.solve(R.T, C * d[:, None]))  # (D A Aᵀ D) ŵ = D c
    U = (A_rows * d[:, None]).T @ W
    return U, -2.0 * h * W * d[:, None]


def _inactive(layout: Layout, U, q0, LB, UB, hull, jb, via) -> np.ndarray:
    """Return which joints (n,) satisfy every inequality row of their QP at the jerks U (N, n).

    The rows of :func:`_rows` evaluated directly from the propagated knot states (inner
    knots' limits and rates, the Bézier points of intervals 1 … K − 2, the velocity midpoints),
    the jerk box and the via inequalities: where all hold, the equality-constrained optimum is
    the QP's optimum (a convex QP's optimum with its inactive rows removed).
    """
    Gq, Gv, Ga = propagation(layout.knots)
    h = layout.h
    Q, V, A = q0[None, :] + Gq @ U, Gv @ U, Ga @ U
    inner = slice(1, layout.knots - 1)
    ok = np.all((Q[inner] >= LB[0, 1]) & (Q[inner] <= UB[0, 1]), axis=0)
    P1 = Q[inner] + h / 3 * V[inner]
    P2 = Q[inner] + 2 * h / 3 * V[inner] + h**2 / 6 * A[inner]
    for i, P in enumerate((P1, P2)):
        ok &= np.all((P >= hull[0][i, 1:]) & (P <= hull[1][i, 1:]), axis=0)
    mid = V[inner] + h / 2 * A[inner]
    for value, bound in ((V[inner], UB[1, 1]), (mid, UB[1, 1]), (A[inner], UB[2, 1])):
        ok &= np.all(np.abs(value) <= bound, axis=0)
    ok &= np.all(np.abs(U) <= jb, axis=0)
    for k, tau, order, lo, hi in via:
        if np.any(lo != hi):
            w = weights(tau, order)
            value = w[0] * Q[k] + w[1] * V[k] + w[2] * A[k] + w[3] * U[k]
            ok &= (value >= lo) & (value <= hi)
    return ok


def _infeasible(G, b, A, c, lb, ub) -> bool:
    """Whether {G u ≤ b, A u = c, lb ≤ u ≤ ub} is empty (HiGHS LP with a zero cost)."""
    from scipy.optimize import linprog

    bounds = list(zip(lb, ub, strict=True)) if lb is not None else (None, None)
    res = linprog(np.zeros(A.shape[1]), A_ub=G, b_ub=b, A_eq=A, b_eq=c, bounds=bounds, method="highs")
    return res.status == 2


def _iterations(extras) -> int | None:
    """Return the iterations a qpsolvers backend reports (quadprog, OSQP), else None (DAQP)."""
    if not isinstance(extras, dict):
        return None
    if "iterations" in extras:
        return int(np.ravel(extras["iterations"])[0])
    iterations = getattr(extras.get("info"), "iter", None)
    return None if iterations is None else int(iterations)


def solve_joint_qp(
    layout: Layout, lb: np.ndarray, ub: np.ndarray, hull, *, solver: str | None = None, via=()
):
    """Solve the n joint QPs of the minimum-jerk problem.

    The variable bounds (lb, ub) are those of
    :func:`planner.trajopt.transcription.bounds` (which hold q0, q_goal, the scaled
    limits) and the Bézier-point bounds ``hull`` = (lo, hi), each (2, K − 1, n), of
    :func:`planner.trajopt.transcription.bezier_bounds`. Returns (x normalized variables,
    bound multipliers (size,), record). The end state is set to its equality values
    (q_goal, at rest), which the propagated one meets to rounding.

    Multipliers are those of the inequality rows, rescaled to the unscaled rows, signed
    (> 0 upper active, < 0 lower); at the last knot the end-condition multipliers, at
    the first 0 (q0 is substituted); the record's ``midpoint_multipliers`` (K − 1, n) are
    those of the velocity midpoint rows (the same convention; interval 0 has none). Raises
    :class:`InfeasibleProblem` when the constraints are empty, :class:`NotConverged` when
    the solver fails otherwise. The record's ``iterations`` sums over the joints, ``None``
    when the backend does not report them (DAQP).

    ``via``: rows (k, τ, order, lo (n,), hi (n,)) of the via points (:func:`_via_rows`,
    normalized values); the record's ``via_multipliers`` (R, n) are their multipliers λ
    with the Lagrangian f + λ (row − bound) (> 0 when the upper bound is active), so that
    the cost's derivative in a row's time is λ times the next derivative of the cubic there.
    With via rows and the default backend (``solver`` None), every joint is first solved as
    its equality-constrained KKT system (:func:`_equality_optimum`, one factorization for
    all joints) and kept where every inequality row holds (:func:`_inactive`: then it is the
    QP's optimum); the backend solves the others (the record's ``kkt_joints`` counts the
    first kind; ``iterations`` 0 when the backend never ran).
    """
    from qpsolvers import Problem, solve_problem

    usable = qp_solvers()
    named = solver is not None
    if solver is None:
        if not usable:
            raise InvalidInput("no QP solver found: pip install daqp (or quadprog, osqp)")
        solver = usable[0]
    elif solver not in usable:
        raise InvalidInput(f"QP solver {solver!r} is not available; use one of {usable}")
    n, K, N = layout.n, layout.knots, layout.intervals
    Gq, Gv, Ga = propagation(K)
    LB, UB = (np.stack([v[layout.block(b)].reshape(-1, n) for b in ("q", "dq", "ddq")]) for v in (lb, ub))
    jb = ub[layout.block("u")].reshape(-1, n)[0]
    A = np.vstack([Gq[-1], Gv[-1], Ga[-1]])
    U = np.zeros((N, n))
    mult = np.zeros((4, K, n))
    mid = np.zeros((N, n))
    via_mult = np.zeros((len(via), n))
    iterations, elapsed, reported = None, 0.0, True
    start = time.perf_counter()
    fast = np.zeros(n, dtype=bool)
    if via and not named:  # via points, default backend: first the equality-constrained optimum
        equal = [(k, tau, order, lo) for k, tau, order, lo, hi in via if np.all(lo == hi)]
        rows = [Gq[-1], Gv[-1], Ga[-1]]
        C = [LB[0, -1] - LB[0, 0], np.zeros(n), np.zeros(n)]
        for k, tau, order, lo in equal:
            w, e = weights(tau, order), np.zeros(N)
            e[k] = 1.0
            rows.append(w[0] * Gq[k] + w[1] * Gv[k] + w[2] * Ga[k] + w[3] * e)
            C.append(lo - LB[0, 0] if order == 0 else lo)
        kkt = _equality_optimum(np.array(rows), np.array(C), layout.h)
        if kkt is not None:
            fast = _inactive(layout, kkt[0], LB[0, 0], LB, UB, hull, np.abs(jb), via)
            U[:, fast] = kkt[0][:, fast]
            mult[:3, -1, fast] = kkt[1][:3, fast]
            eq_index = np.array([r for r, (_, _, _, lo, hi) in enumerate(via) if np.all(lo == hi)], dtype=int)
            via_mult[np.ix_(eq_index, np.flatnonzero(fast))] = kkt[1][3:][:, fast]
    elapsed += time.perf_counter() - start
    for j in range(n):
        if fast[j]:
            continue
        q0j = LB[0, 0, j]
        hull_j = (hull[0][:, :, j], hull[1][:, :, j])
        G, b, labels = _rows(Gq, Gv, Ga, q0j, LB[0, 1, j], UB[0, 1, j], *hull_j, UB[1, 1, j], UB[2, 1, j])
        c = np.array([LB[0, -1, j] - q0j, 0.0, 0.0])
        A_j = A
        if via:
            vA, vc, vG, vb, vlabels = _via_rows(Gq, Gv, Ga, via, j, q0j)
            A_j, c = (np.vstack([A, *vA]), np.r_[c, vc]) if vA else (A, c)
            G, b = (np.vstack([G, *vG]), np.r_[b, vb]) if vG else (G, b)
            labels = labels + [("via", *label) for label in vlabels if label[1] != "eq"]
        box = (np.full(N, -jb[j]), np.full(N, jb[j])) if np.isfinite(jb[j]) else (None, None)
        mats = (2.0 * layout.h * np.eye(N), G, A_j)
        if solver == "osqp":  # the sparse solver wants sparse matrices
            mats = tuple(sp.csc_matrix(M) for M in mats)
        problem = Problem(mats[0], np.zeros(N), mats[1], b, mats[2], c, *box)
        start = time.perf_counter()
        with silenced(), warnings.catch_warnings():
            # qpsolvers warns about a failed solve ("OSQP exited with status ..."): it is
            # reported through sol.found below
            warnings.simplefilter("ignore")
            sol = solve_problem(problem, solver=solver, **qpsolvers_options("joint_qp", solver))
        elapsed += time.perf_counter() - start
        if not sol.found or sol.x is None:
            if _infeasible(G, b, A_j, c, *box):
                raise InfeasibleProblem(
                    f"the joint-cost QP of joint {j} is infeasible: its limits and bounds cannot all "
                    "hold over this duration; lengthen the duration or relax v_max / a_max / j_max",
                    status="infeasible",
                    solver=solver,
                )
            raise NotConverged(
                f"{solver} did not solve the joint-cost QP of joint {j}; try another solver= "
                f"({usable}) or more knots",
                status="not_found",
                solver=solver,
            )
        U[:, j] = sol.x
        count = _iterations(sol.extras)
        reported = reported and count is not None
        iterations = (iterations or 0) + count if reported and count is not None else None
        if sol.z is not None:
            for (block, k, sign, scale), z in zip(labels, sol.z, strict=True):
                if block == "via":
                    via_mult[k, j] += sign * scale * z
                elif block == "vmid":
                    mid[k, j] += sign * scale * z
                elif block != "hull":  # the position Bézier rows' multipliers are not reported
                    mult[("q", "qd", "qdd").index(block), k, j] += sign * scale * z
        if sol.y is not None:
            mult[:3, -1, j] = sol.y[:3]
            if via:
                equal = [label[0] for label in vlabels if label[1] == "eq"]
                via_mult[equal, j] = sol.y[3:]
        if sol.z_box is not None and sol.z_box.size == N:
            mult[3, :N, j] = sol.z_box
    Q, V, A = LB[0, 0][None, :] + Gq @ U, Gv @ U, Ga @ U
    Q[-1], V[-1], A[-1] = LB[0, -1], 0.0, 0.0  # the end conditions, met to rounding
    x = layout.stack(Q, V, A, U)
    multipliers = np.concatenate([mult[0].ravel(), mult[1].ravel(), mult[2].ravel(), mult[3, :N].ravel()])
    if via and fast.all():
        iterations = 0  # no backend run
    record = {
        "solver": solver,
        "status": "solved",
        "iterations": iterations,
        "solve_time": elapsed,
        "midpoint_multipliers": mid,
        "via_multipliers": via_mult,
    }
    if via:
        record["kkt_joints"] = int(fast.sum())
    return x, multipliers, record
