"""Diagnostics of Newton's steps through 5 hand positions at the default weight (issue 22, item 3).

    python benchmarks/via_steps.py [--seeds 6] [--only "4 given"]

For the benchmark's hand-position cases (``benchmarks/trajopt.py --via --only "default
weight" --seeds 6``: ARMAR, 5 hand positions, given and free times, w = 1e-4, 50 knots),
``min_jerk``'s call to :func:`planner.trajopt.hand_newton.newton` is repeated with its
line search observed. Per step it prints:

* the step's kind (G: Gauss–Newton or the blend, E: exact, C: chord), ‖d‖∞ [rad], the slope
  ∇fᵀd, the model curvature dᵀMd (M the step's factor) and the Lagrangian's curvature along
  the straight step dᵀ∇²L d (central differences of f + λᵀg), the rows' residual at C + d
  before the projection, the accepted α, the reduction the two quadratic models predict at α
  and the actual one, and every trial α that reached the merit test with its merit change;
* at given times, the trust-region step of the exact Hessian of the Lagrangian (the hand
  rows' curvature λᵀ∇²p in it) on the null space of the step's rows, in the step's metric M
  (coordinates y = Lᵀd, M = LLᵀ; its normal part the QP step's), at radii ½, 1, 2 and 4
  times the accepted step's tangential length: its predicted and actual reduction (projected onto
  the rows as the line search projects, in the span of H⁻¹Aᵀ), the ratio of the two, and
  whether it leaves the joint limits (the trust-region step here ignores the bounds the QP
  adds). Dense algebra (329 variables): a diagnostic, not a method.

The last line per case sums it up. Normalized costs (``hand_newton``'s f). With ``--run N``, at
given times also a dense trust-region run on the exact Hessian without the joint bounds
(:func:`_trust_region_run`), against Newton's without them from the same start.

    python benchmarks/via_steps.py --ab OTHER.py [--rounds 7]   (e.g. OTHER.py from
                                   git show main:planner/trajopt/hand_newton.py)

Instead: the CPU of :func:`planner.trajopt.hand_newton.newton` against another version of
its module, on the same captured calls, interleaved in one process (per case the two
alternate, the order swapped every round; ``time.thread_time``, one BLAS thread as ``newton``
sets it): per case both medians, their ratio, the steps, the cost's relative difference and
whether the answers' knots are the same to the bit (:func:`_ab`). With ``--split``, the CPU
of each part of the step instead (:func:`_split`; and OTHER.py's, interleaved, where ``--ab``
names one).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import scipy.linalg as sl

sys.path.insert(0, str(Path(__file__).parent))

import trajopt as bench

import planner as pl
import planner.trajopt.hand_newton as hn
import planner.trajopt.min_jerk  # noqa: F401  (the module, not the function planner.trajopt exports)

RADII = (0.5, 1, 2, 4)


def _captured_calls(seeds: int) -> list:
    """Return [(seed, "given" | "free", newton's arguments, keywords)] of min_jerk's calls, in order."""
    module = sys.modules["planner.trajopt.min_jerk"]
    arm, calls, out = pl.robots.armar7(), [], []
    original = module.newton

    def recording(*args, **kwargs):
        calls.append((args, kwargs))
        return original(*args, **kwargs)

    module.newton = recording
    try:
        for seed in range(seeds):
            cases, _, _ = bench._via_cases(arm, np.random.default_rng(seed), 50)
            for label, kwargs, _ in cases:
                if "hand positions" in label and "default weight" in label:
                    calls.clear()
                    module.min_jerk(arm, bench.Q0, **kwargs)
                    times = "free" if "free" in label else "given"
                    out += [(seed, times, a, k) for a, k in calls]
    finally:
        module.newton = original
    return out


def _dense(ab: np.ndarray, symmetric: bool) -> np.ndarray:
    """Return the dense matrix of LAPACK's lower band ``ab`` (symmetric, or its lower triangle)."""
    bw, P = ab.shape
    H = np.zeros((P, P))
    for i in range(bw):
        idx = np.arange(P - i)
        H[idx + i, idx] = ab[i, : P - i]
        if symmetric:
            H[idx, idx + i] = ab[i, : P - i]
    return H


def _trust_region(mu: np.ndarray, V: np.ndarray, g: np.ndarray, radius: float) -> np.ndarray:
    """Return argmin gᵀu + ½uᵀHu over ‖u‖ ≤ radius, H = V diag(mu) Vᵀ (Moré–Sorensen, no hard case)."""
    gv = V.T @ g

    def norm(sigma: float) -> float:
        return float(np.linalg.norm(gv / (mu + sigma)))

    if mu[0] > 0 and norm(0.0) <= radius:
        return -V @ (gv / mu)
    lo = max(0.0, -float(mu[0])) * (1 + 1e-12) + 1e-300
    hi = 2 * lo + 1.0
    while norm(hi) > radius:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if norm(mid) > radius else (lo, mid)
    return -V @ (gv / (mu + hi))


def _project(pb, c: np.ndarray, s: np.ndarray, X: np.ndarray):
    """Return control points of c projected onto the rows by corrections in the span of X, or None."""
    sp = pb.spline
    for _ in range(12):
        C = sp.control_points(c, pb.q0, pb.q_end)
        g, A = pb.stacked_rows(C, s)
        if np.max(np.abs(g)) < 1e-12:
            return C
        if g.size != X.shape[1]:  # a bound joined at the trial point: not this projection's rows
            return None
        c = c - (X @ np.linalg.solve(A @ X, g)).reshape(c.shape)
    return None


class _Observer:
    """Wraps hn._line_search (and notes the kind of each step's factor), printing a line per step."""

    def __init__(self):
        self.kind = "?"
        self.summary: list[dict] = []
        self._search, self._factor, self._gn = hn._line_search, hn._factor, hn._Problem.gauss_newton_blocks

    def __enter__(self):
        observer = self

        def factor(*args, **kwargs):
            out = observer._factor(*args, **kwargs)
            observer.kind = "E"
            return out

        def gauss_newton_blocks(pb, Y):
            observer.kind = "G"
            return observer._gn(pb, Y)

        hn._line_search, hn._factor, hn._Problem.gauss_newton_blocks = self, factor, gauss_newton_blocks
        return self

    def __exit__(self, *exc):
        hn._line_search, hn._factor, hn._Problem.gauss_newton_blocks = self._search, self._factor, self._gn

    def __call__(self, pb, kkt, point, direction, free_idx, slope, *, curved=False):
        C, s, f, lam = point
        d_c, d_s = direction
        sp, m = pb.spline, pb.size
        P, n = sp.P, pb.n
        c0 = sp.variables(C)

        def along(t: float) -> tuple[float, float]:
            s_t = s.copy()
            s_t[free_idx] += t * d_s
            C_t = sp.control_points(c0 + t * d_c.reshape(P, n), pb.q0, pb.q_end)
            g, _ = pb.stacked_rows(C_t, s_t)
            return pb.cost(C_t) + float(lam[:m] @ g[:m]), float(np.max(np.abs(g[:m])))

        eps = 1e-4 / max(1e-12, float(np.max(np.abs(d_c))))
        curvature = (along(eps)[0] + along(-eps)[0] - 2 * along(0.0)[0]) / eps**2
        L = _dense(kkt.factor, symmetric=False)
        model = float(np.linalg.norm(L.T @ d_c) ** 2)
        straight = along(1.0)[1]
        trials: list[tuple[float, float]] = []
        cost = pb.cost

        def observed(C_try):
            value = cost(C_try)
            t = float(np.vdot(sp.variables(C_try) - c0, d_c.reshape(P, n)) / (d_c @ d_c))
            trials.append((t, value - f))
            return value

        before = None if pb.bounds is None else list(pb.bounds.active)
        pb.cost = observed
        try:
            out = self._search(pb, kkt, point, direction, free_idx, slope, curved=curved)
        finally:
            del pb.cost
        kind, self.kind = self.kind, "C"
        if out is None:
            print(f"  {kind} declined", flush=True)
            return out
        alpha = out[2]
        actual = f - cost(out[0])
        line = (
            f"  {kind} |d|={np.max(np.abs(d_c)):.3g} slope={slope:+.3g} dMd={model:.3g} dHd={curvature:+.3g}"
            f" straight={straight:.2g} a={alpha:g} pred(M)={-(alpha * slope + 0.5 * alpha**2 * model):.3g}"
            f" pred(H)={-(alpha * slope + 0.5 * alpha**2 * curvature):.3g} actual={actual:.3g} | trials "
            + " ".join(f"{t:.3g}:{v:+.3g}" for t, v in trials)
        )
        record = {"alpha": alpha, "full_rejected": alpha < 1.0, "straight": straight, "better": False}
        if not free_idx.size:
            after = None if pb.bounds is None else list(pb.bounds.active)
            if pb.bounds is not None:
                pb.bounds.active = before
            line += " || " + self._trust_region_steps(pb, kkt, C, s, f, lam, d_c, alpha, actual, L, record)
            if pb.bounds is not None:
                pb.bounds.active = after
        self.summary.append(record)
        print(line, flush=True)
        return out

    def _trust_region_steps(self, pb, kkt, C, s, f, lam, d_c, alpha, actual, L, record) -> str:
        """The exact Hessian's trust-region steps at this iterate (module docstring): one text."""
        sp, m = pb.spline, pb.size
        _, grad_C, Y = pb.gradient(C)
        grad = (sp.E.T @ grad_C).ravel()
        blocks = pb.hessian_blocks(Y)
        pb.evaluate_rows(C, s, jacobian=True, lam=lam[:m], blocks=blocks)
        H = _dense(sp.band(blocks), symmetric=True)
        Li = sl.solve_triangular(L, np.eye(L.shape[0]), lower=True)
        At, Ht, gt = kkt.A @ Li.T, Li @ H @ Li.T, Li @ grad
        Z = np.linalg.svd(At)[2][kkt.A.shape[0] :].T
        y = L.T @ d_c
        normal = y - Z @ (Z.T @ y)
        Hr, gr = Z.T @ Ht @ Z, Z.T @ (gt + Ht @ normal)
        mu, V = np.linalg.eigh(Hr)
        radius = alpha * float(np.linalg.norm(Z.T @ y))
        record.update(negative=int(np.sum(mu < 0)), ratios=[])
        parts = [f"neg={record['negative']} min={mu[0]:.3g}"]
        for k in RADII:
            u = _trust_region(mu, V, gr, k * radius)
            predicted = -(gr @ u + 0.5 * u @ Hr @ u)
            d = Li.T @ (normal + Z @ u)
            C_tr = _project(pb, sp.variables(C) + d.reshape(sp.P, pb.n), s, kkt.X)
            if C_tr is None:
                parts.append(f"{k}x: no projection (pred {predicted:.3g})")
                record["ratios"].append(None)
                continue
            reduction = f - pb.cost(C_tr)
            beyond = 0.0
            if pb.bounds is not None:
                W = pb.bounds.values(C_tr)
                beyond = float(np.max(np.maximum(W - pb.bounds.hi, pb.bounds.lo - W)))
            record["ratios"].append(reduction / predicted)
            if beyond <= 1e-12 and reduction > 1.25 * actual:
                record["better"] = True
            note = f" beyond limits by {beyond:.2g}" if beyond > 1e-12 else ""
            ratio = reduction / predicted
            parts.append(f"{k}x: pred {predicted:.3g} actual {reduction:.3g} ratio {ratio:.2f}{note}")
        return " | ".join(parts)


def _trust_region_run(pb, C: np.ndarray, s: np.ndarray, max_iter: int) -> tuple[int | None, list]:
    """Run the exact Hessian's trust region from C at given times without joint bounds (``--run``).

    Per iteration: λ by least squares; the exact reduced Hessian of the Lagrangian in
    Gauss–Newton's metric M (coordinates y = Lᵀd); the step of :func:`_trust_region`; projected
    onto the rows in the span of M⁻¹Aᵀ; the radius ×¼ at a ratio below 0.25, ×2 above 0.75 on
    the boundary; accepted above 0.1. The first radius is the Gauss–Newton step's M-length.
    Returns (iterations to KKT ≤ :data:`planner.trajopt.hand_newton.KKT_TOL`, or None after
    ``max_iter`` or a collapsed radius; [(radius, ratio) per iteration]).
    """
    sp = pb.spline
    radius, log = None, []
    for it in range(max_iter):
        f, grad_C, Y = pb.gradient(C)
        grad = (sp.E.T @ grad_C).ravel()
        _, rows, _ = pb.evaluate_rows(C, s, jacobian=True)
        A = np.vstack([r.A for r in rows])
        lam = -np.linalg.lstsq(A.T, grad, rcond=None)[0]
        if np.max(np.abs(grad + A.T @ lam)) <= hn.KKT_TOL * max(1.0, float(np.max(np.abs(grad)))):
            return it, log
        blocks = pb.hessian_blocks(Y)
        pb.evaluate_rows(C, s, jacobian=True, lam=lam, blocks=blocks)
        factor = sl.cholesky_banded(sp.band(pb.gauss_newton_blocks(Y)), lower=True, check_finite=False)
        L = _dense(factor, symmetric=False)
        Li = sl.solve_triangular(L, np.eye(L.shape[0]), lower=True)
        At, Ht, gt = A @ Li.T, Li @ _dense(sp.band(blocks), symmetric=True) @ Li.T, Li @ grad
        Z = np.linalg.svd(At)[2][A.shape[0] :].T
        Hr, gr = Z.T @ Ht @ Z, Z.T @ gt
        mu, V = np.linalg.eigh(Hr)
        radius = float(np.linalg.norm(gr)) if radius is None else radius  # Gauss–Newton's step: −gr here
        if radius < 1e-10:
            return None, log
        u = _trust_region(mu, V, gr, radius)
        boundary = float(np.linalg.norm(u)) >= 0.999 * radius
        predicted = -(gr @ u + 0.5 * u @ Hr @ u)
        d = Li.T @ (Z @ u)
        C_new = _project(pb, sp.variables(C) + d.reshape(sp.P, pb.n), s, hn._solve(factor, A.T))
        ratio = -np.inf if C_new is None else (f - pb.cost(C_new)) / predicted
        log.append((radius, ratio))
        if ratio < 0.25:
            radius /= 4
        elif ratio > 0.75 and boundary:
            radius *= 2
        if ratio > 0.1:
            C = C_new
    return None, log


def _compare_runs(arm, a, k, max_iter: int) -> None:
    """Print Newton's steps without joint bounds and :func:`_trust_region_run`'s from the same start."""
    k = dict(k, bounds=None)
    start: dict = {}
    search = hn._line_search

    def first(pb, kkt, point, *args, **kwargs):
        start.setdefault("point", (pb, point[0].copy(), point[1].copy()))
        return search(pb, kkt, point, *args, **kwargs)

    hn._line_search = first
    try:
        found = hn.newton(arm, *a[1:], **k)
    finally:
        hn._line_search = search
    iterations, log = _trust_region_run(*start["point"], max_iter)
    radii = [r for r, _ in log]
    steps = "declined" if found is None else f"{found['iterations']} steps"
    print(
        f"  newton without bounds: {steps}; trust region:"
        f" {'not converged' if iterations is None else iterations} after {len(log)} iterations,"
        f" {sum(q > 0.1 for _, q in log)} accepted, radius first {radii[0] if radii else float('nan'):.2g},"
        f" median {np.median(radii) if radii else float('nan'):.2g}, ratio median"
        f" {np.median([q for _, q in log]) if log else float('nan'):.2f}",
        flush=True,
    )


def _load(path: str):
    """Return the module of another version of ``hand_newton`` from its file ``path``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("planner.trajopt.hand_newton_other", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _ab(arm, calls: list, other, rounds: int) -> None:
    """Print this tree's ``newton`` against ``other``'s on ``calls``: CPU medians of ``rounds``."""
    import os
    import time

    modules = {"other": other, "this": hn}
    for module in modules.values():  # the functions built (or loaded) before the clock
        module.newton(arm, *calls[0][2][1:], **calls[0][3])
    cpu: dict = {(name, i): [] for name in modules for i in range(len(calls))}
    answers: dict = {}
    for r in range(rounds):
        for i, (_, _, a, k) in enumerate(calls):
            for name in ("other", "this") if (r + i) % 2 == 0 else ("this", "other"):
                start = time.thread_time()
                answers[name, i] = modules[name].newton(arm, *a[1:], **k)
                cpu[name, i].append(time.thread_time() - start)
    print(f"load: {os.getloadavg()}, {rounds} rounds")
    totals: dict = {"other": [], "this": []}
    for i, (seed, times, _, _) in enumerate(calls):
        medians = {name: 1e3 * float(np.median(cpu[name, i])) for name in modules}
        for name in modules:
            totals[name].append(medians[name])
        a, b = answers["other", i], answers["this", i]
        if a is None or b is None:
            print(f"  {seed} {times}: declined ({'other' if a is None else 'this'})")
            continue
        knots = "same" if np.array_equal(a["x"], b["x"]) else f"{np.max(np.abs(a['x'] - b['x'])):.1e} apart"
        print(
            f"  {seed} {times}: steps {a['iterations']}/{b['iterations']}, CPU {medians['other']:.1f}"
            f" / {medians['this']:.1f} ms ({medians['this'] / medians['other']:.3f}), cost"
            f" {(b['f'] - a['f']) / abs(a['f']):+.1e} relative, knots {knots}, KKT"
            f" {a['kkt_residual']:.1e} / {b['kkt_residual']:.1e}"
        )
    for name in ("other", "this"):
        v = np.array(totals[name])
        count = int(np.sum(v <= 100))
        print(f"  {name}: sum {v.sum():.1f} ms, median {np.median(v):.1f} ms, <= 100 ms: {count}")


#: The parts of a step (:func:`_split`): (module attribute, or _Problem method) → label.
_PARTS = {
    "_qp_step": "QP",
    "_line_search": "line search",
    "hessian_blocks": "exact interval Hessians",
    "gauss_newton_blocks": "Gauss-Newton blocks",
    "_factor": "factorizations (exact)",
    "_gauss_newton_factor": "factorizations (Gauss-Newton)",
    "evaluate_rows": "rows, Jacobians, curvature",
    "gradient": "gradient",
    "_hand_path_start": "start",
}


def _split(arm, calls: list, rounds: int, modules: dict) -> None:
    """Print the CPU of each part of ``newton`` (:data:`_PARTS`) per module: medians of ``rounds``, summed.

    ``modules``: label → a version of ``hand_newton``, run interleaved as in :func:`_ab`. Each
    part timed by ``time.thread_time`` around its call: the line search's includes its cost
    and rows, and a part called inside another counts in both (the Gauss–Newton blocks in
    their factorization, the rows in the start). The wrappers add ~2 µs a call.
    """
    import time

    spent: dict = {}
    originals = []
    for module in modules.values():
        for name in _PARTS:
            owner = module._Problem if hasattr(module._Problem, name) else module
            originals.append((owner, name, getattr(owner, name)))

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            start = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] = spent.get(name, 0.0) + time.thread_time() - start

        return wrapper

    for module in modules.values():
        module.newton(arm, *calls[0][2][1:], **calls[0][3])
    rows: dict = {}
    labels = list(modules)
    try:
        for owner, name, fn in originals:
            setattr(owner, name, timed(name, fn))
        for r in range(rounds):
            for i, (_, _, a, k) in enumerate(calls):
                for label in labels if (r + i) % 2 == 0 else labels[::-1]:
                    spent.clear()
                    start = time.thread_time()
                    modules[label].newton(arm, *a[1:], **k)
                    rows.setdefault((label, i), []).append(dict(spent, total=time.thread_time() - start))
    finally:
        for owner, name, fn in originals:
            setattr(owner, name, fn)
    parts = [*_PARTS, "total"]
    sums = {(label, part): 0.0 for label in labels for part in parts}
    for label, i in rows:
        for part in parts:
            sums[label, part] += float(np.median([r.get(part, 0.0) for r in rows[label, i]]))
    print("  part: " + " | ".join(f"{label} [ms] (share)" for label in labels))
    for part in parts:
        cells = [
            f"{1e3 * sums[label, part]:.1f} ({sums[label, part] / sums[label, 'total']:.1%})"
            for label in labels
        ]
        print(f"  {_PARTS.get(part, part)}: " + " | ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--only", default="", help='e.g. "4 given": only that seed and times')
    parser.add_argument(
        "--run", type=int, default=0, help="also a trust-region run of this many iterations (given times)"
    )
    parser.add_argument("--ab", default="", help="another hand_newton.py: CPU against it, interleaved")
    parser.add_argument("--split", action="store_true", help="the CPU of each part of the step (of --ab's)")
    parser.add_argument("--rounds", type=int, default=7, help="rounds of --ab and --split (medians)")
    args = parser.parse_args()
    arm = pl.robots.armar7()
    if args.ab or args.split:
        calls = [c for c in _captured_calls(args.seeds) if not args.only or args.only == f"{c[0]} {c[1]}"]
        if args.split:  # and of the other module where one is given
            _split(
                arm, calls, args.rounds, {"other": _load(args.ab), "this": hn} if args.ab else {"this": hn}
            )
        else:
            _ab(arm, calls, _load(args.ab), args.rounds)
        return
    for seed, times, a, k in _captured_calls(args.seeds):
        if args.only and args.only != f"{seed} {times}":
            continue
        print(f"seed {seed}, {times} times")
        with _Observer() as observer:
            found = hn.newton(arm, *a[1:], **k)
        steps = observer.summary
        unit = RADII.index(1)
        at_unit = [rec["ratios"][unit] for rec in steps if rec.get("ratios")]
        ratios = [r for r in at_unit if r is not None]
        indefinite = [rec for rec in steps if rec.get("negative", 0) > 0]
        answer = "declined" if found is None else f"{found['iterations']} steps"
        print(
            f"  -> {answer}; full step rejected at"
            f" {sum(rec['full_rejected'] for rec in steps)} of {len(steps)}; exact model indefinite on the"
            f" null space at {len(indefinite)}; a trust-region step within the limits reduced f 1.25x"
            f" more than the accepted one at {sum(rec['better'] for rec in steps)}; ratio at 1x: median"
            f" {np.median(ratios) if ratios else float('nan'):.2f}, below 0.25 at"
            f" {sum(r < 0.25 for r in ratios)} of {len(ratios)}",
            flush=True,
        )
        if args.run and times == "given":
            _compare_runs(arm, a, k, args.run)


if __name__ == "__main__":
    main()
