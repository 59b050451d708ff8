"""The transcription as a CasADi NLP, solved by IPOPT (hand cost, or a hand-target end).

Variables and dynamics are those of :mod:`planner.trajopt.transcription` (normalized
time s = t/T, knot states, constant jerk u_k per interval). Costs, normalized (the
physical value is T⁻⁵ times it):

* ``"joint"``:  h_s Σ_k ‖u_k‖²                                  (= T⁵ ∫ ‖q⃛‖² dt exactly);
* ``"hand"``:   Σ_k Σ_{i=1,2} (h_s/2) ‖x'''(s_k + τ_i)‖² + w h_s Σ_k ‖u_k‖², the 2-point
  Gauss rule (τ_i = h_s (1/2 ∓ √3/6)) for T⁵ ∫ ‖x⃛‖² dt, plus the joint regularization
  w ∫ ‖q⃛‖² dt (w in m²/rad², a parameter), which fixes the null-space motion the hand
  cost does not see. A 1-point midpoint rule was exploited: at 16 knots IPOPT found
  null-space motions with 80× the joint jerk whose hand jerk the midpoints miss.

The hand jerk is exact for the piecewise-cubic q(s): with the interval's polynomial
state at the Gauss node (q, q', q''), and x(ε) = p(q + q'ε + q''ε²/2 + uε³/6) (the chain
of ``arm.fk_symbolic``), x''' = d³x/dε³ at ε = 0, by truncated Taylor series carried
through the chain (:func:`_hand_jerk_function`; tested against nested CasADi derivatives).

IPOPT gets the exact Hessian of the Lagrangian, assembled from 4n × 4n blocks (the hand
cost of interval k depends only on (q_k, q'_k, q''_k, u_k)) instead of CasADi's
automatic Hessian of the whole graph: the same values (tested), built and evaluated
faster (benchmarks/trajopt.md). The per-interval Hessian h(JᵀJ + Σ_c r_c ∇²r_c) of the
Gauss-point residuals r (~8.6·10⁴ SX instructions for ARMAR with the Taylor-mode jerk,
~6·10⁵ with nested derivatives of ``fk_symbolic``) is what an iteration costs. So the
interval cost (with its Jacobian, for the gradient) and Hessian are compiled to C once per
arm by the system C compiler (``cc -O1``, AVX2-encoded where the CPU runs it: :func:`_cflags`;
benchmarks/trajopt.md measures the build and the interpreted and compiled evaluations) and
cached on disk (``$PLANNER_CACHE_DIR``, else ``~/.cache/planner``); without a compiler, or
with ``PLANNER_COMPILE=0``, the SX functions are used (the same values: tested).
``info["derivatives"]`` says which ran. A seed's multipliers, when it is an IPOPT result of
the same transcription, warm-start IPOPT (:meth:`HandNLP.solve`).

Terminal conditions: ``"q"`` (final configuration fixed by bounds, no constraint),
``"position"`` p(q_{K−1}) = target, or ``"pose"``: position and the orientation error
vee(R_tᵀR − RᵀR_t)/2 = 0 with tr(R_tᵀR) ≥ 0 (which excludes the spurious half-turn
solutions of the skew equation). Parameters ``p`` = [w, target position, vec(R_t)]
so one solver per (arm, K, cost, terminal) is built and cached; bounds carry q0,
the duration and the limits.

Building the NLP (the CasADi graph, its derivatives, the IPOPT interface) takes most of the
first hand-cost call in a process (~0.5 s for ARMAR at 50 knots). So :func:`hand_nlp` keeps
every built NLP in the cache folder as well, serialized by CasADi under a key of everything
it depends on (:func:`nlp_key`), and a later process deserializes it instead (its compiled
derivative libraries are called from the copy; benchmarks/trajopt.md measures both).
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import os
import re
import shutil
import signal
import tempfile
import threading
import time
import weakref
from collections.abc import Iterator
from typing import Any

import numpy as np

from planner._native import (
    AVX2_FLAGS,
    cache_dir,
    cache_problem,
    compile_enabled,
    compile_library,
    cpu_runs_avx2,
    file_digest,
    read_checked,
    store_checked,
    trusted_library,
)
from planner._silence import silenced
from planner.errors import InfeasibleProblem, NotConverged
from planner.trajopt.transcription import Layout, cubic_range, quadratic_range
from planner.trajopt.via import locate, weights

__all__ = ["HandNLP", "hand_nlp", "interval_excess", "nlp_key", "velocity_excess", "via_layout"]

_IPOPT = {
    "print_time": False,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-9,
    "ipopt.acceptable_tol": 1e-7,
    "ipopt.max_iter": 1000,
    "ipopt.mu_strategy": "adaptive",
    # the bounds as given, not widened by IPOPT's default 1e-8 relative relaxation (which
    # let knots end 2.9e-8 rad past a Panda limit), and the final point inside them
    "ipopt.bound_relax_factor": 0.0,
    "ipopt.honor_original_bounds": "yes",
}
_CFLAGS = "-O1 -fPIC -shared"


def _cflags() -> str:
    """Return the compiler flags of the derivatives: :data:`_CFLAGS`, with AVX2's where the CPU runs it.

    :data:`planner._native.AVX2_FLAGS` (VEX-encoded scalar code, no fused multiply-add: the same
    values bit for bit). ARMAR's interval Hessians (49 at 50 knots) took 1.0 ms instead of 1.5
    (median of 200, load ~9; benchmarks/trajopt.md), and built in 10.5 s instead of 16: VEX
    encoding avoids the SSE conversions' false dependencies on the registers' upper halves.
    """
    return f"{_CFLAGS} {AVX2_FLAGS}" if cpu_runs_avx2() else _CFLAGS


_WARM = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6}
#: The warm solver's further options for an NLP with via rows. Its warm solves are the trials
#: of the free-time search (:func:`planner.trajopt.via.search`; min_jerk starts a via NLP cold
#: otherwise), where a failed solve counts as no decrease. Measured on the held-out Panda
#: pick-and-place family and the via tests (benchmarks/trajopt.md, pick6): trials that solved
#: took 2-43 iterations (405), infeasible ones 47-503 (35, 33 over 60), proving local
#: infeasibility in IPOPT's restoration phase; 60 ends those sooner (NotConverged: no decrease,
#: as before), the searches' paths and answers unchanged there.
_TRIAL = {"ipopt.max_iter": 60}
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_INFEASIBLE = ("Infeasible_Problem_Detected", "Restoration_Failed")


def _nlpsol(problem: dict, options: dict):
    """CasADi's IPOPT interface for the NLP ``problem`` {x, p, f, g}."""
    import casadi as ca

    with silenced():
        return ca.nlpsol("min_jerk", "ipopt", problem, options)


@contextlib.contextmanager
def _interrupts() -> Iterator[list[BaseException]]:
    """Yield a list that receives the exception the SIGINT handler raised inside the block.

    The exception is a KeyboardInterrupt for Python's default handler.

    CasADi runs the Python signal handler from IPOPT's iteration callback and turns the
    exception it raises into a stopped solve ("User_Requested_Stop" or
    "NonIpopt_Exception_Thrown"), so Ctrl-C would surface as NotConverged; with the
    exception recorded here, :meth:`HandNLP.solve` re-raises it instead. The handler in
    place is chained, not replaced (an application's own handler still runs); outside the
    main thread, or when SIGINT is ignored or not handled by Python, nothing changes.
    """
    seen: list[BaseException] = []
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield seen
        return

    def handler(signum, frame):
        try:
            previous(signum, frame)
        except BaseException as exc:
            seen.append(exc)
            raise

    signal.signal(signal.SIGINT, handler)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, previous)


def _series_product(a, b):
    """Cauchy product of two Taylor series (coefficient lists of length 4), truncated at ε³."""
    return [sum(a[i] * b[k - i] for i in range(k + 1)) for k in range(4)]


def _series_rotate(M, p):
    """Multiply a constant 3 × 3 matrix M by a 3-vector of Taylor series p (zero entries skipped)."""
    return [[sum(M[r, c] * p[c][k] for c in range(3) if M[r, c] != 0.0) for k in range(4)] for r in range(3)]


def _hand_jerk_function(arm):
    """Build the exact third derivative of the hand position by Taylor-mode arithmetic.

    CasADi Function (q, q', q'', u) → x''' (3,), exact third derivative of the hand
    position along c(ε) = q + q'ε + q''ε²/2 + uε³/6 at ε = 0, by Taylor-mode arithmetic.

    The tip point is carried from the tip to the base through the chain of
    ``arm.fk_symbolic``: p ← M_j (Rot(k_j, c_j(ε)) p) with Rot p = p + sin c (k×p) +
    (1 − cos c) k×(k×p) (prismatic: p ← M_j (p + k_j c_j(ε))), every quantity a series
    Σ_{m≤3} p_m ε^m; sin and cos of θ(ε) = Σ θ_m ε^m by the recurrences
    s_m = (1/m) Σ_{i=1..m} i θ_i c_{m−i}, c_m = −(1/m) Σ_{i=1..m} i θ_i s_{m−i}. Then
    x''' = 3! p_3. ~830 SX instructions for ARMAR, against ~4 200 for three nested CasADi
    derivatives of ``fk_symbolic``, and a ~6× cheaper interval Hessian.
    """
    import casadi as ca

    n = arm.n
    q, v, a, u = (ca.SX.sym(name, n) for name in ("q", "v", "a", "u"))
    tip = arm.tip_placement
    p = [[ca.SX(tip[r, 3]), 0.0, 0.0, 0.0] for r in range(3)]
    for j in range(n - 1, -1, -1):
        joint = arm.joints[j]
        theta = [q[j], v[j], a[j] / 2, u[j] / 6]
        if joint.revolute:
            s, c = [ca.sin(theta[0])], [ca.cos(theta[0])]
            for m in range(1, 4):
                s.append(sum(i * theta[i] * c[m - i] for i in range(1, m + 1)) / m)
                c.append(-sum(i * theta[i] * s[m - i] for i in range(1, m + 1)) / m)
            k = joint.axis
            K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
            kp = _series_rotate(K, p)
            kkp = _series_rotate(K, kp)
            one_minus_c = [1.0 - c[0]] + [-cm for cm in c[1:]]
            p = [
                [
                    pm + sm + cm
                    for pm, sm, cm in zip(
                        p[r], _series_product(s, kp[r]), _series_product(one_minus_c, kkp[r]), strict=True
                    )
                ]
                for r in range(3)
            ]
        else:
            p = [[p[r][m] + joint.axis[r] * theta[m] for m in range(4)] for r in range(3)]
        M = joint.placement
        p = _series_rotate(M[:3, :3], p)
        for r in range(3):
            p[r][0] = p[r][0] + M[r, 3]
    return ca.Function("hand_jerk", [q, v, a, u], [6.0 * ca.vertcat(*[p[r][3] for r in range(3)])])


def _terminal_function(arm, terminal: str):
    """Build the end conditions of the hand at the last knot.

    SX Function (q_end, p) → end conditions: p(q) − target (3), and for a pose also
    vee(R_tᵀR − RᵀR_t)/2 (3) and tr(R_tᵀR) (1, ≥ 0).
    """
    import casadi as ca

    q, p = ca.SX.sym("q", arm.n), ca.SX.sym("p", 13)
    T_end = arm.fk_symbolic(q)
    out = [T_end[:3, 3] - p[1:4]]
    if terminal == "pose":
        M = ca.mtimes(ca.reshape(p[4:13], 3, 3).T, T_end[:3, :3])
        out += [0.5 * ca.vertcat(M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]), ca.trace(M)]
    return ca.Function("end", [q, p], [ca.vertcat(*out)])


def _interval_functions(arm):
    """Build the hand cost of one interval and its exact Hessian.

    SX Functions of one interval's y = (q_k, q'_k, q''_k, u_k) (4n) and its normalized
    length h: the 2-point Gauss hand cost Σ_i (h/2) ‖x⃛(τ_i)‖² (derivatives in s), and that
    cost's exact Hessian in y (4n × 4n). h is an input, so one compiled library serves
    every K.
    """
    import casadi as ca

    n = arm.n
    y, h = ca.SX.sym("y", 4 * n), ca.SX.sym("h")
    q, v, a, u = (y[i * n : (i + 1) * n] for i in range(4))
    jerk = _hand_jerk_function(arm)
    nodes = [
        jerk(q + v * tau + a * tau**2 / 2 + u * tau**3 / 6, v + a * tau + u * tau**2 / 2, a + u * tau, u)
        for tau in (h * (0.5 - np.sqrt(3.0) / 6.0), h * (0.5 + np.sqrt(3.0) / 6.0))
    ]
    r = ca.vertcat(*nodes)  # residuals: cost = (h/2) ‖r‖²
    # exact Hessian h (JᵀJ + Σ_c r_c ∇²r_c): the Gauss–Newton term plus the residual
    # curvature, 86 k instead of 106 k SX instructions for CasADi's Hessian of the cost
    J, lam = ca.jacobian(r, y), ca.SX.sym("lam", r.numel())
    curvature = ca.substitute(ca.hessian(ca.dot(lam, r), y)[0], lam, r)
    return ca.Function("interval_cost", [y, h], [0.5 * h * ca.sumsqr(r)]), ca.Function(
        "interval_hess", [y, h], [h * (ca.mtimes(J.T, J) + curvature)]
    )


def _mapped(fn, N: int):
    """fn(y, h) over the N columns of Y with one shared h."""
    return fn.map(f"{fn.name()}_map", "serial", N, [1], [])


def _compiled(functions, name: str, *, differentiated=()):
    """Compile the SX ``functions`` into CasADi externals: (externals, library path), or None.

    The SX ``functions`` as CasADi externals of one shared library compiled by the system
    C compiler (:func:`_cflags`), those also in ``differentiated`` with their Jacobian
    ``jac_<name>`` (which CasADi finds and uses for gradients); cached on disk under the
    hash of the generated C, so each arm compiles once per machine (the build times are
    in benchmarks/trajopt.md). Returns None (the caller keeps
    the SX virtual machine) when ``PLANNER_COMPILE=0``, no compiler is found or the
    compilation fails.
    """
    import casadi as ca

    folder = tempfile.mkdtemp(prefix="planner-codegen-")
    try:
        gen = ca.CodeGenerator(f"{name}.c")
        for fn in functions:
            gen.add(fn)
        for fn in differentiated:
            gen.add(fn.jacobian())
        gen.generate(folder + os.sep)
        salt = ca.__version__  # type: ignore[attr-defined]  # casadi.pyi omits __version__
        library = compile_library(os.path.join(folder, f"{name}.c"), name, flags=_cflags(), salt=salt)
        return None if library is None else ([ca.external(fn.name(), library) for fn in functions], library)
    except RuntimeError:
        return None
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _interval_triu(interval_hess, n: int):
    """Build one interval's part of ∇²L, by block column: a Function and its 4n × 4n pattern.

    Function (y (4n), h, λ_f, r) → the upper-triangle nonzeros of λ_f H(y, h) + r D (D: ones on
    the jerk diagonal, r = 2 λ_f w h_s), column-major, as four columns: those of the columns of
    q_k, q'_k, q''_k and u_k (the order of these variables' columns in the whole ∇²L).
    """
    import casadi as ca

    y, h, lam_f, r = ca.MX.sym("y", 4 * n), ca.MX.sym("h"), ca.MX.sym("lam_f"), ca.MX.sym("r")
    jerks = list(range(3 * n, 4 * n))
    D = ca.DM(ca.Sparsity.triplet(4 * n, 4 * n, jerks, jerks), 1.0)
    T = ca.triu(lam_f * interval_hess(y, h) + r * D)
    colind = T.sparsity().colind()
    parts = [T.nz[colind[b * n] : colind[(b + 1) * n]] for b in range(4)]
    return ca.Function("interval_hess_triu", [y, h, lam_f, r], parts), T.sparsity()


def _hessian_of_lagrangian(
    arm, layout: Layout, interval_hess, terminal: str, m: int, *, size: int, n_p: int, hand_rows=()
):
    """Build the exact Hessian of the Lagrangian from the interval blocks.

    The exact ∇²ₓ(λ_f f + λ_gᵀ g) assembled from the interval blocks (the hand cost of
    interval k depends on its own 4n variables y_k = (q_k, q'_k, q''_k, u_k) only), the
    regularization 2 w h_s I on the jerks and the end conditions' Hessian on q_{K−1} (the
    dynamics are linear). The same values as CasADi's automatic Hessian of the whole graph,
    at a fraction of its build and evaluation time. The blocks, the end Hessian and the via
    points' touch disjoint entries, and in x's order (all q, then all q', q'', u, z) the
    upper triangle's nonzeros, column-major, are: per variable block b, per interval k, the
    nonzeros of block b's columns of triu(H_k) (:func:`_interval_triu`), the end Hessian's
    after the q columns, the via points' last. So the output is one concatenation of small
    pieces in that order: no index map over all nonzeros, which kept the serialized NLP
    (:func:`hand_nlp`) 2.5 MB larger. The hand rows of via points (``hand_rows``: (Hessian
    function, z offset in x, p offset, λ_g offset) each, :func:`_via_hand_function`) add the
    Hessian of λᵀg(z) on their own configuration variable z; ``size`` and ``n_p`` are the
    sizes of x and p.
    """
    import casadi as ca

    n, K, N, h = layout.n, layout.knots, layout.intervals, layout.h
    x, p = ca.MX.sym("x", size), ca.MX.sym("p", n_p)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", m)
    tri, local = _interval_triu(interval_hess, n)
    starts = [layout.block(b).start for b in ("q", "dq", "ddq", "u")]
    r_loc, c_loc = local.get_triplet()
    r = 2.0 * lam_f * p[0] * h
    calls = []
    for k in range(N):
        y = [starts[b] + k * n + j for b in range(4) for j in range(n)]
        calls.append((y, tri(x[y], h, lam_f, r)))
    pieces: list = []
    rows: list[int] = []
    cols: list[int] = []

    def add(values, pattern, offsets) -> None:
        pieces.append(values)
        rr, cc = pattern
        rows.extend(offsets[i] for i in rr)
        cols.extend(offsets[j] for j in cc)

    def triu_block(H, z0: int) -> None:
        T = ca.triu(H)
        add(T.nz[:], T.sparsity().get_triplet(), range(z0, z0 + n))

    for b in range(4):
        sel = [i for i, c in enumerate(c_loc) if b * n <= c < (b + 1) * n]
        pattern = ([r_loc[i] for i in sel], [c_loc[i] for i in sel])
        for y, parts in calls:
            add(parts[b], pattern, y)
        if b == 0 and terminal in ("position", "pose"):
            end = _terminal_function(arm, terminal)
            qs, ps = ca.SX.sym("q", n), ca.SX.sym("p", 13)
            lam = ca.SX.sym("lam", end.size1_out(0))
            end_hess = ca.Function("end_hess", [qs, ps, lam], [ca.hessian(ca.dot(lam, end(qs, ps)), qs)[0]])
            last = starts[0] + (K - 1) * n
            triu_block(
                end_hess(x[last : last + n], p[:13], lam_g[3 * n * N : 3 * n * N + end.size1_out(0)]), last
            )
    for hess, z0, p0, g0 in hand_rows:
        triu_block(hess(x[z0 : z0 + n], p[p0 : p0 + hess.size1_in(1)], lam_g[g0 : g0 + hess.size1_in(2)]), z0)
    sparsity = ca.Sparsity.triplet(size, size, rows, cols)
    if sparsity.nnz() != len(rows) or [list(v) for v in sparsity.get_triplet()] != [rows, cols]:
        raise RuntimeError("the pieces of ∇²L are not in column-major order")  # a bug, never an input
    return ca.Function(
        "nlp_hess_l",
        [x, p, lam_f, lam_g],
        [ca.MX(sparsity, ca.vertcat(*pieces))],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )


def _constraint_jacobian(arm, layout: Layout, terminal: str, x, p, G):
    """Build the Jacobian of the constraint rows without vias: (x, p) → (g, ∂g/∂x).

    Every row but the end conditions' is linear in x with constant coefficients (the
    dynamics, the Bézier-point and velocity midpoint rows), so ∂g/∂x is one constant
    matrix (CasADi's own Jacobian evaluated once) whose end-condition entries on q_{K−1}
    are set from the SX Jacobian of :func:`_terminal_function`. The same values and
    pattern as CasADi's automatic Jacobian (tested; the rows' linearity is checked here), in a
    ~3× smaller serialization than its graph (:func:`hand_nlp`).
    """
    import casadi as ca

    n, N = layout.n, layout.intervals
    end = _terminal_function(arm, terminal) if terminal in ("position", "pose") else None
    m_end = 0 if end is None else end.size1_out(0)
    J_expr = ca.jacobian(G, x)
    linear = ca.vertcat(J_expr[: 3 * n * N, :], J_expr[3 * n * N + m_end :, :])
    if ca.depends_on(linear, ca.vertcat(x, p)):
        raise RuntimeError("a constraint row other than the end conditions is not linear")  # a bug
    J0 = ca.Function("jac_g0", [x, p], [J_expr])(np.zeros(x.numel()), np.zeros(p.numel()))
    J = ca.MX(J0)
    if end is not None:
        qs, ps = ca.SX.sym("q", n), ca.SX.sym("p", 13)
        jac_end = ca.Function("jac_end", [qs, ps], [ca.jacobian(end(qs, ps), qs)])
        last = (layout.knots - 1) * n
        rows, cols = jac_end.sparsity_out(0).get_triplet()
        m = J0.size1()
        nz = J0.sparsity().get_nz([3 * n * N + r + (last + c) * m for r, c in zip(rows, cols, strict=True)])
        if min(nz, default=0) < 0:
            raise RuntimeError("an end-condition entry outside the constraint Jacobian's pattern")  # a bug
        J.nz[nz] = jac_end(x[last : last + n], p[:13]).nz[:]
    return ca.Function("nlp_jac_g", [x, p], [G, J], ["x", "p"], ["g", "jac_g_x"])


_TARGET_SIZE = {"q": 0, "position": 3, "pose": 12}  # a via point's target parameters


def _via_hand_function(arm, signature: tuple):
    """Build the hand rows of a via point on its configuration z, and their Hessian.

    SX Functions (z, p_v) → rows and (z, p_v, λ) → ∇²_z(λᵀ rows), p_v = [position (3),
    vec(R_v) (9) column-major for a pose]; with the rows' bounds, those fixed by the signature
    (kind, stop, position equality, orientation equality) and None where a tolerance goes
    (:meth:`HandNLP.via_bounds`): p(z) − p_v = 0 (3) or ‖p(z) − p_v‖² ≤ tol² (1); for a pose
    vee(M − Mᵀ)/2 = 0 (3) and tr M ≥ 0 (1), or tr M ≥ 1 + 2 cos(rot_tol) (1), M = R_vᵀ R(z).
    """
    import casadi as ca

    kind, _, pos_eq, rot_eq = signature
    z, pv = ca.SX.sym("z", arm.n), ca.SX.sym("pv", _TARGET_SIZE[kind])
    T = arm.fk_symbolic(z)
    d = T[:3, 3] - pv[:3]
    lo: list[float | None]
    hi: list[float | None]
    if pos_eq:
        rows, lo, hi = [d], [0.0] * 3, [0.0] * 3
    else:
        rows, lo, hi = [ca.sumsqr(d)], [-np.inf], [None]
    if kind == "pose":
        M = ca.mtimes(ca.reshape(pv[3:12], 3, 3).T, T[:3, :3])
        if rot_eq:
            rows += [0.5 * ca.vertcat(M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]), ca.trace(M)]
            lo, hi = lo + [0.0] * 4, hi + [0.0] * 3 + [np.inf]
        else:
            rows.append(ca.trace(M))
            lo, hi = lo + [None], hi + [np.inf]
    g = ca.vertcat(*rows)
    lam = ca.SX.sym("lam", g.numel())
    fn = ca.Function("via_hand", [z, pv], [g])
    hess = ca.Function("via_hand_hess", [z, pv, lam], [ca.hessian(ca.dot(lam, g), z)[0]])
    return fn, hess, lo, hi


def _via_states(Q, V, A, U, s, sel, h: float, N: int, interval: int | None = None):
    """Return q(s), q'(s), q''(s) (n,) of the cubic at normalized time s on the interval selected by sel.

    sel (N,) is the one-hot parameter of that interval; τ_k = s − k h for every k (only the
    selected term counts): linear in the knot variables (:func:`planner.trajopt.via.weights`).
    With ``interval`` k fixed instead (given times), only that interval's variables enter
    (sparse rows; sel is then not read).
    """
    if interval is not None:
        k = int(interval)
        tau = s - h * k
        q = Q[:, k] + V[:, k] * tau + A[:, k] * (tau**2 / 2) + U[:, k] * (tau**3 / 6)
        return q, V[:, k] + A[:, k] * tau + U[:, k] * (tau**2 / 2), A[:, k] + U[:, k] * tau
    tau = s - h * np.arange(N)
    c1, c2, c3 = sel * tau, sel * tau**2 / 2, sel * tau**3 / 6
    Q0, V0, A0 = Q[:, :-1], V[:, :-1], A[:, :-1]
    q = Q0 @ sel + V0 @ c1 + A0 @ c2 + U @ c3
    qd = V0 @ sel + A0 @ c1 + U @ c2
    qdd = A0 @ sel + U @ c1
    return q, qd, qdd


class HandNLP:
    """An IPOPT solver for one (arm, K, cost, terminal, via points), with its (f, g) oracle.

    Via points (``vias``: their :meth:`planner.trajopt.via.Via.signature`) add rows after the
    others, each with the parameters [s, one-hot interval (K − 1), target] after the 13 of
    :meth:`parameters`: a configuration q_v − tol ≤ q(s) ≤ q_v + tol (linear), a hand point
    z − q(s) = 0 with the hand rows on its own variable z (n, after the transcription's
    variables: its Hessian is one n × n block whatever s), a stop q'(s) = q''(s) = 0.

    A signature may carry a fifth entry, the interval k of the via's time (given times): its
    rows then involve that interval's knot variables only, instead of every interval's through
    the one-hot parameter (which is then not read). Those sparse rows cut IPOPT's time per
    iteration by ~30 % for the hand cost through 5 hand positions at 50 knots
    (benchmarks/trajopt.md), at the price of one NLP per set of intervals; free times keep the
    one NLP for every time, and so do given times that vary between calls (:func:`via_layout`).
    """

    def __init__(
        self,
        arm,
        layout: Layout,
        cost: str,
        terminal: str,
        *,
        hull: bool = False,
        velocity: bool = False,
        vias: tuple = (),
    ):
        import casadi as ca

        n, K, N, h = layout.n, layout.knots, layout.intervals, layout.h
        self.layout, self.cost, self.terminal = layout, cost, terminal
        self.vias = tuple(tuple(v) for v in vias)
        hand = [v for v in self.vias if v[0] != "q"]
        self.size = layout.size + n * len(hand)
        self.n_p = 13 + sum(1 + N + _TARGET_SIZE[v[0]] for v in self.vias)
        # MX: the hand terms stay calls of SX functions. One of the two classes, never a mix:
        # a union type would make every Q ± V a mixed MX/SX operation, which casadi's stubs reject.
        sym: Any = ca.MX if cost == "hand" else ca.SX
        Q, V, A = (sym.sym(name, n, K) for name in ("Q", "V", "A"))
        U = sym.sym("U", n, N)
        Z = sym.sym("Z", n, len(hand))
        p = sym.sym("p", self.n_p)
        w = p[0]

        g = [
            Q[:, 1:] - (Q[:, :-1] + h * V[:, :-1] + h**2 / 2 * A[:, :-1] + h**3 / 6 * U),
            V[:, 1:] - (V[:, :-1] + h * A[:, :-1] + h**2 / 2 * U),
            A[:, 1:] - (A[:, :-1] + h * U),
        ]
        lbg, ubg = [np.zeros(3 * n * N)], [np.zeros(3 * n * N)]
        if terminal in ("position", "pose"):
            end = _terminal_function(arm, terminal)
            g.append(end(Q[:, -1], p[:13]))
            lbg.append(np.zeros(end.size1_out(0)))
            ubg.append(np.zeros(3) if terminal == "position" else np.r_[np.zeros(6), np.inf])
        self._hull = None
        if hull:
            # joint limits inside every interval, not only at the knots: the cubic
            # q_k + h q'_k σ + h²/2 q''_k σ² + h³/6 u_k σ³ (σ ∈ [0, 1]) lies in the convex hull
            # of its Bézier points q_k, P1, P2, q_{k+1}, so P1 = q_k + h q'_k / 3 and
            # P2 = q_k + 2h q'_k / 3 + h² q''_k / 6 within the limits make it hold everywhere
            # (linear rows; sufficient, and tight where the motion touches a limit at rest).
            # Their bounds (transcription.bezier_bounds) are given to solve().
            Q0, V0, A0 = Q[:, :-1], V[:, :-1], A[:, :-1]
            start = sum(b.size for b in lbg)
            for P in (Q0 + h / 3 * V0, Q0 + 2 * h / 3 * V0 + h**2 / 6 * A0):
                g.append(P)
                lbg.append(np.tile(arm.lower, N))
                ubg.append(np.tile(arm.upper, N))
            self._hull = slice(start, start + 2 * n * N)
        self._velocity = None
        if velocity:
            # velocity bounds inside every interval: q'(σ) is a quadratic with Bézier points
            # q'_k, M_k = q'_k + h q''_k / 2, q'_{k+1}; with the knots bounded by their variable
            # bounds, M_k within them too keeps the whole quadratic inside (convex hull).
            # Their bounds (transcription.velocity_midpoints) are given to solve().
            start = sum(b.size for b in lbg)
            g.append(V[:, :-1] + h / 2 * A[:, :-1])
            lbg.append(np.full(n * N, -np.inf))
            ubg.append(np.full(n * N, np.inf))
            self._velocity = slice(start, start + n * N)
        hand_rows = self._add_vias(arm, (Q, V, A, U, Z, p), g, lbg, ubg)
        f = h * ca.sumsqr(U)
        x = ca.veccat(Q, V, A, U, Z)
        G = ca.veccat(*g)
        options = dict(_IPOPT)
        if any(len(v) < 5 for v in self.vias):
            # a via row reaches every interval (its one-hot parameter picks one): quasi-dense
            # rows, which MUMPS's automatic ordering (AMF here) fills in to ~0.4 s per
            # iteration at 30 knots, 5 hand vias; QAMD orders them last (benchmarks/trajopt.md)
            options["ipopt.mumps_pivot_order"] = 6
        elif self.vias:
            # rows on their own interval: banded, AMF (2) ~10 % faster than QAMD or AMD there
            # and than the automatic choice by ~30 % (measured for the hand cost, 5 hand
            # positions at 50 knots)
            options["ipopt.mumps_pivot_order"] = 2
        self.libraries: list[str] = []  # the compiled libraries the functions call
        if cost == "hand":
            interval_cost, interval_hess = _interval_functions(arm)
            Y = ca.vertcat(Q[:, :-1], V[:, :-1], A[:, :-1], U)
            J_hand = ca.sum2(_mapped(interval_cost, N)(Y, h))
            self.hand_cost = ca.Function("hand_cost", [x], [J_hand])
            tag = re.sub(r"[^A-Za-z0-9]+", "_", f"hand_jerk_{arm.name}_{arm.n}")
            compiled = None
            if compile_enabled():
                if arm not in _COMPILED:
                    _COMPILED[arm] = _compiled(
                        [interval_cost, interval_hess], tag, differentiated=[interval_cost]
                    )
                compiled = _COMPILED[arm]
            self.derivatives = "interpreted" if compiled is None else "compiled"
            cost_fn, hess_fn = (interval_cost, interval_hess) if compiled is None else compiled[0]
            self.libraries = [] if compiled is None else [compiled[1]]
            f_solver = ca.sum2(_mapped(cost_fn, N)(Y, h)) + w * f
            f = J_hand + w * f
            self.hess_lag = _hessian_of_lagrangian(
                arm, layout, hess_fn, terminal, G.shape[0], size=self.size, n_p=self.n_p, hand_rows=hand_rows
            )
            options["hess_lag"] = self.hess_lag
            if not self.vias:
                options["jac_g"] = _constraint_jacobian(arm, layout, terminal, x, p, G)
        else:
            f_solver, self.derivatives = f, "interpreted"
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.oracle = ca.Function("fg", [x, p], [f, G])
        self._problem: dict | None = {"x": x, "p": p, "f": f_solver, "g": G}
        self._options: dict | None = options
        self.solver = _nlpsol(self._problem, options)
        self._warm_solver: Any = None
        self.origin = "built"  # or "disk": loaded from the cache folder (hand_nlp)

    def _add_vias(self, arm, symbols, g: list, lbg: list, ubg: list) -> list:
        """Append the via rows to g (and their default bounds); return the hand rows' Hessian data.

        Records ``self._via``: per via point, its rows by part, [(part, slice)] with parts
        "q" (the configuration), "couple" (z − q(s)), "hand" (the hand rows) and "stop"
        (q'(s), q''(s)); and ``self._via_tol``: per via point, the hand rows whose bound its
        tolerances set, (row, lower). Returns [(Hessian function, z offset, p offset, g offset)].
        """
        import casadi as ca

        Q, V, A, U, Z, p = symbols
        n, N, h = self.layout.n, self.layout.intervals, self.layout.h
        self._via: list[list[tuple[str, slice]]] = []
        self._via_tol: list[list[tuple[int, bool]]] = []
        hand_rows, offset, iz = [], 13, 0

        def add(rows, lo, hi) -> slice:
            start = sum(b.size for b in lbg)
            g.append(rows)
            lbg.append(np.asarray(lo, dtype=float))
            ubg.append(np.asarray(hi, dtype=float))
            return slice(start, start + len(lo))

        for signature in self.vias:
            kind, stop = signature[0], signature[1]
            s, sel = p[offset], p[offset + 1 : offset + 1 + N]
            interval = signature[4] if len(signature) > 4 else None
            q, qd, qdd = _via_states(Q, V, A, U, s, sel, h, N, interval)
            parts, tol_rows = [], []
            if kind == "q":
                parts.append(("q", add(q, [-np.inf] * n, [np.inf] * n)))
            else:
                z = Z[:, iz]
                parts.append(("couple", add(z - q, [0.0] * n, [0.0] * n)))
                fn, hess, lo, hi = _via_hand_function(arm, signature[:4])
                pv = p[offset + 1 + N : offset + 1 + N + _TARGET_SIZE[kind]]
                low = [-np.inf if v is None else v for v in lo]
                high = [np.inf if v is None else v for v in hi]
                part = add(fn(z, pv), low, high)
                parts.append(("hand", part))
                tol_rows = [(i, lo[i] is None) for i in range(len(lo)) if lo[i] is None or hi[i] is None]
                hand_rows.append((hess, self.layout.size + n * iz, offset + 1 + N, part.start))
                iz += 1
            if stop:
                parts.append(("stop", add(ca.vertcat(qd, qdd), [0.0] * (2 * n), [0.0] * (2 * n))))
            self._via.append(parts)
            self._via_tol.append(tol_rows)
            offset += 1 + N + _TARGET_SIZE[kind]
        return hand_rows

    def via_parameters(self, vias, s) -> np.ndarray:
        """Return the via part of p: per via point [s, one-hot interval (K − 1), target].

        ``vias``: the :class:`~planner.trajopt.via.Via` points of the signatures this NLP was
        built for, ``s`` (m,) their normalized times.
        """
        N = self.layout.intervals
        out: list = []
        for v, si, signature in zip(vias, s, self.vias, strict=True):
            k, _ = locate(float(si), N)
            if len(signature) > 4 and signature[4] != k:
                raise ValueError(f"a via time on interval {k}, the NLP's rows on interval {signature[4]}")
            sel = np.zeros(N)
            sel[k] = 1.0
            if v.kind == "pose":
                target = np.r_[v.value[:3, 3], v.value[:3, :3].ravel(order="F")]
            else:
                target = v.value if v.kind == "position" else np.zeros(0)
            out += [[float(si)], sel, target]
        return np.concatenate(out) if out else np.zeros(0)

    def via_bounds(self, vias) -> tuple[np.ndarray, np.ndarray]:
        """Return the bounds (lo, hi) of the via rows, in their order, from the via points.

        A configuration within ± tol, a hand position within tol (‖d‖² ≤ tol²), an orientation
        within rot_tol (tr M ≥ 1 + 2 cos rot_tol); the other rows as built (0, tr M ≥ 0).
        """
        lo, hi = [], []
        for v, parts, tol_rows in zip(vias, self._via, self._via_tol, strict=True):
            for part, rows in parts:
                a, b = self.lbg[rows].copy(), self.ubg[rows].copy()
                if part == "q":
                    a, b = v.value - v.tol, v.value + v.tol
                elif part == "hand":
                    for i, lower in tol_rows:
                        if lower:
                            a[i] = 1.0 + 2.0 * np.cos(v.rot_tol)
                        else:
                            b[i] = v.tol**2
                lo.append(a)
                hi.append(b)
        return (np.concatenate(lo), np.concatenate(hi)) if lo else (np.zeros(0), np.zeros(0))

    def via_gradient(self, x: np.ndarray, lam_g: np.ndarray, s) -> np.ndarray:
        """Return ∂V/∂s (m,) at the optimum x with multipliers λ_g (envelope theorem, normalized).

        Per via point: λ_qᵀ q'(s) for a configuration, −λ_zᵀ q'(s) for a hand point (its rows
        z − q(s)), λ_q'ᵀ q''(s) + λ_q''ᵀ q⃛(s) for a stop: the rows' derivatives in s.
        """
        n, N = self.layout.n, self.layout.intervals
        Q, V, A, U = self.layout.split(x)
        lam_g = np.asarray(lam_g, dtype=float).ravel()
        grad = np.zeros(len(self._via))
        for i, (parts, si) in enumerate(zip(self._via, s, strict=True)):
            k, tau = locate(float(si), N)
            state = np.array([Q[k], V[k], A[k], U[k]])
            rate = [weights(tau, r) @ state for r in (1, 2, 3)]
            for part, rows in parts:
                lam = lam_g[rows]
                if part == "q":
                    grad[i] += lam @ rate[0]
                elif part == "couple":
                    grad[i] -= lam @ rate[0]
                elif part == "stop":
                    grad[i] += lam[:n] @ rate[1] + lam[n:] @ rate[2]
        return grad

    def _warm(self):
        """Return the IPOPT solver with the warm-start options (built at first use; unpacked with a copy)."""
        if self._warm_solver is None:
            assert self._problem is not None and self._options is not None  # built here: a copy has it
            trial = _TRIAL if self.vias else {}
            self._warm_solver = _nlpsol(self._problem, {**self._options, **_WARM, **trial})
        return self._warm_solver

    _FUNCTIONS = ("solver", "oracle", "hand_cost", "hess_lag")  # the attributes a cached copy restores

    def _functions(self) -> dict:
        """Return the CasADi functions of the NLP by attribute name (those a cached copy restores)."""
        return {name: getattr(self, name) for name in self._FUNCTIONS if hasattr(self, name)}

    def packed(self) -> str:
        """Serialize the NLP: its functions, the row bounds, then the warm solver (CasADi text).

        One CasADi serializer, so the solvers' shared parts are written once (the warm
        solver adds its options only).
        """
        import casadi as ca

        out = ca.StringSerializer()
        for fn in self._functions().values():
            out.pack(fn)
        out.pack(ca.DM(self.lbg))
        out.pack(ca.DM(self.ubg))
        out.pack(self._warm())
        return out.encode()

    def manifest(self) -> dict:
        """Return what :meth:`unpacked` needs besides the serialized functions (JSON-ready)."""
        rows = {
            name: None if r is None else [r.start, r.stop]
            for name, r in (("hull", self._hull), ("velocity", self._velocity))
        }
        return {
            "functions": list(self._functions()),
            "derivatives": self.derivatives,
            "libraries": [[path, file_digest(path)] for path in self.libraries],
            **rows,
            "vias": [list(v) for v in self.vias],
            "via_rows": [[[part, r.start, r.stop] for part, r in parts] for parts in self._via],
            "via_tol": [[[i, lower] for i, lower in rows] for rows in self._via_tol],
            "size": self.size,
            "n_p": self.n_p,
        }

    @classmethod
    def unpacked(cls, layout: Layout, cost: str, terminal: str, *, blob: str, manifest: dict) -> HandNLP:
        """Restore the NLP of :meth:`packed` and :meth:`manifest`, without building anything.

        Raises RuntimeError (CasADi's) on a malformed serialization, ValueError on a manifest
        naming other functions.
        """
        import casadi as ca

        self = cls.__new__(cls)
        self.layout, self.cost, self.terminal = layout, cost, terminal
        if not set(manifest["functions"]) <= set(cls._FUNCTIONS):
            raise ValueError(f"unknown functions in a cached NLP: {manifest['functions']}")
        stream = ca.StringDeserializer(blob)
        for name in manifest["functions"]:
            setattr(self, name, stream.unpack())
        self.lbg = np.asarray(stream.unpack(), dtype=float).ravel()
        self.ubg = np.asarray(stream.unpack(), dtype=float).ravel()
        hull, velocity = manifest["hull"], manifest["velocity"]
        self._hull = None if hull is None else slice(*hull)
        self._velocity = None if velocity is None else slice(*velocity)
        self.derivatives = manifest["derivatives"]
        self.libraries = [path for path, _ in manifest["libraries"]]
        self.vias = tuple(tuple(v) for v in manifest["vias"])
        self._via = [
            [(str(part), slice(int(a), int(b))) for part, a, b in parts] for parts in manifest["via_rows"]
        ]
        self._via_tol = [[(int(i), bool(lower)) for i, lower in rows] for rows in manifest["via_tol"]]
        self.size, self.n_p = int(manifest["size"]), int(manifest["n_p"])
        self._problem, self._options = None, None
        self._warm_solver = stream.unpack()  # shares all but its options with the solver: ~free
        self.origin = "disk"
        return self

    @staticmethod
    def parameters(joint_weight: float, target) -> np.ndarray:
        """P = [w, position (3,), vec(R) (9,) column-major] from a (3,) or (4, 4) target."""
        pos, R = np.zeros(3), np.eye(3)
        if target is not None:
            target = np.asarray(target, dtype=float)
            pos, R = (target, R) if target.shape == (3,) else (target[:3, 3], target[:3, :3])
        return np.concatenate([[joint_weight], pos, R.ravel(order="F")])

    def constraint_bounds(self, hull=None, velocity=None, via=None) -> tuple[np.ndarray, np.ndarray]:
        """Return the bounds (lbg, ubg) of the constraint rows.

        (lbg, ubg): the constraint rows' bounds, the Bézier-point rows' from ``hull`` =
        (lo, hi), each (2, K − 1, n) (:func:`planner.trajopt.transcription.bezier_bounds`;
        default: the arm's limits), the velocity midpoint rows' from ``velocity`` = (lo, hi),
        each (K − 1, n) (:func:`planner.trajopt.transcription.velocity_midpoints`; default:
        none), the via rows' from ``via`` = (lo, hi) of :meth:`via_bounds` (default: a
        configuration free, the others as built).
        """
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        rows_via = None if not self._via else slice(self._via[0][0][1].start, self.lbg.size)
        for rows, given in ((self._hull, hull), (self._velocity, velocity), (rows_via, via)):
            if rows is not None and given is not None:
                lbg[rows], ubg[rows] = np.ravel(given[0]), np.ravel(given[1])
        return lbg, ubg

    def midpoint_multipliers(self, lam_g: np.ndarray) -> np.ndarray:
        """Return the velocity midpoint rows' multipliers (K − 1, n) in λ_g (zeros without the rows)."""
        if self._velocity is None:
            return np.zeros((self.layout.intervals, self.layout.n))
        return np.asarray(lam_g, dtype=float).ravel()[self._velocity].reshape(-1, self.layout.n)

    def evaluate(
        self, x: np.ndarray, p: np.ndarray, *, hull=None, velocity=None, via=None
    ) -> tuple[float, float]:
        """Return (objective, worst constraint violation) at x.

        ``hull``, ``velocity``, ``via``: :meth:`constraint_bounds`.
        """
        f, g = self.oracle(x, p)
        g = np.asarray(g).ravel()
        lbg, ubg = self.constraint_bounds(hull, velocity, via)
        viol = np.max(np.maximum(lbg - g, g - ubg), initial=0.0)
        return float(f), float(viol)

    def solve(
        self,
        lb: np.ndarray,
        ub: np.ndarray,
        p: np.ndarray,
        x0: np.ndarray,
        *,
        hull=None,
        velocity=None,
        via=None,
        multipliers=None,
    ):
        """Solve from x0.

        Returns (x within [lb, ub], bound multipliers (size,), record); the record's
        ``constraint_multipliers`` are λ_g, its ``midpoint_multipliers`` (K − 1, n) those of
        the velocity midpoint rows. ``hull``, ``velocity``: the Bézier-point and velocity
        midpoint rows' bounds, ``via`` the via rows' (:meth:`constraint_bounds`). With
        ``multipliers`` = (λ_x, λ_g) of a nearby
        solve (a seed's), IPOPT starts from them too (``warm_start_init_point``, barrier
        parameter μ₀ = 10⁻⁶ instead of 0.1: the seed is near the central path's end, and
        4 iterations instead of 6 suffice for a 1 cm moved target); with via rows, at most
        :data:`_TRIAL`'s iterations (NotConverged past them: a free-time search's trial). Raises
        :class:`InfeasibleProblem` or :class:`NotConverged` with IPOPT's return status, and
        the SIGINT handler's exception (KeyboardInterrupt) when Ctrl-C stopped the solve.
        """
        start = time.perf_counter()
        lbg, ubg = self.constraint_bounds(hull, velocity, via)
        args = dict(x0=np.clip(x0, lb, ub), p=p, lbx=lb, ubx=ub, lbg=lbg, ubg=ubg)
        solver = self.solver
        if multipliers is not None:
            solver = self._warm()
            args.update(lam_x0=multipliers[0], lam_g0=multipliers[1])
        with silenced(), _interrupts() as interrupted:
            res = solver(**args)
        if interrupted:  # Ctrl-C during the solve: an interrupt, not a solver failure
            raise interrupted[0]
        elapsed = time.perf_counter() - start
        stats = solver.stats()
        status = stats["return_status"]
        x = np.asarray(res["x"]).ravel()
        if status in _INFEASIBLE:
            raise InfeasibleProblem(
                f"IPOPT found no feasible trajectory ({status}): the target, limits and bounds "
                "cannot all hold (at least near the guess); lengthen the duration or relax the bounds",
                status=status,
                solver="ipopt",
            )
        bound_viol = float(np.max(np.maximum(lb - x, x - ub)))
        # onto the variable bounds: after an acceptable-level stop IPOPT returned fixed
        # variables (q0, the rest conditions) 5e-12 off their values
        x = np.clip(x, lb, ub)
        _, viol = self.evaluate(x, p, hull=hull, velocity=velocity, via=via)
        if status not in _SUCCESS or viol > 1e-6 or bound_viol > 1e-6:
            raise NotConverged(
                f"IPOPT did not converge ({status}, {stats['iter_count']} iterations, constraint "
                f"violation {max(viol, bound_viol):.2e}); try a seed, more knots or looser bounds",
                status=status,
                solver="ipopt",
            )
        record = {
            "solver": "ipopt",
            "status": status,
            "iterations": int(stats["iter_count"]),
            "solve_time": elapsed,
            "derivatives": self.derivatives,
            "warm_start": multipliers is not None,
            "constraint_multipliers": np.asarray(res["lam_g"]).ravel().tolist(),
            "midpoint_multipliers": self.midpoint_multipliers(res["lam_g"]),
        }
        return x, np.asarray(res["lam_x"]).ravel(), record


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # arm → (externals, library) or None

_FORMAT = 1  # of the cached NLP files; a change of their layout changes every key
#: The sources the built NLP depends on (the graph, the transcription's layout, fk_symbolic).
_SOURCES = tuple(
    os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), *part)
    for part in (("trajopt", "nlp.py"), ("trajopt", "transcription.py"), ("robots", "arm.py"))
)
_SOURCE_DIGESTS: list[str] = []
_MAX_ENTRIES = 32  # cached NLPs kept in the cache folder, the least recently used removed first
_MAX_BYTES = 256 << 20  # nor more than this many bytes of them


def _arm_record(arm) -> list:
    """Everything of an arm an NLP is built from: name, joints (placement, axis, kind), tip, limits."""
    joints = [[j.placement.tolist(), j.axis.tolist(), bool(j.revolute)] for j in arm.joints]
    return [arm.name, arm.n, joints, arm.tip_placement.tolist(), arm.lower.tolist(), arm.upper.tolist()]


def nlp_key(
    arm, layout: Layout, cost: str, terminal: str, *, hull: bool, velocity: bool, vias: tuple = ()
) -> tuple[str, str]:
    """Return (key, derivatives): the cache key of an NLP and the derivatives it is built with.

    The key is the SHA-256 of everything the built NLP depends on: the arm (:func:`_arm_record`),
    the knot count, cost, terminal condition and constraint rows (with the via points'
    signatures), the IPOPT options (cold and
    warm), the derivatives (``"compiled"`` when compiling is enabled and a C compiler is
    found, else ``"interpreted"``) and their compiler flags, CasADi's version, the SHA-256 of
    the sources that build it (:data:`_SOURCES`) and the file format.
    """
    import casadi as ca

    if not _SOURCE_DIGESTS:
        _SOURCE_DIGESTS.extend(file_digest(path) for path in _SOURCES)
    compiler = shutil.which("cc") or shutil.which("gcc")
    derivatives = "compiled" if cost == "hand" and compile_enabled() and compiler else "interpreted"
    record = {
        "format": _FORMAT,
        "casadi": ca.__version__,  # type: ignore[attr-defined]  # casadi.pyi omits __version__
        "sources": _SOURCE_DIGESTS,
        "arm": _arm_record(arm),
        "knots": layout.knots,
        "cost": cost,
        "terminal": terminal,
        "hull": hull,
        "velocity": velocity,
        "vias": [list(v) for v in vias],
        "ipopt": sorted((k, repr(v)) for k, v in _IPOPT.items()),
        "warm": sorted((k, repr(v)) for k, v in _WARM.items()),
        "trial": sorted((k, repr(v)) for k, v in _TRIAL.items()),
        "derivatives": derivatives,
        "cflags": _cflags(),
    }
    text = json.dumps(record, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32], derivatives


def _load(folder: str, key: str, layout: Layout, cost: str, terminal: str) -> HandNLP | None:
    """Load the NLP of ``key`` from the cache folder; None when it is absent or fails a check.

    Checked before anything is deserialized: the manifest against its record, every compiled
    library the functions call (:func:`planner._native.trusted_library`, and its SHA-256 as
    recorded in the manifest), the serialization against its record and the manifest.
    """
    path = os.path.join(folder, f"nlp-{key}.json")
    raw = read_checked(path)
    if raw is None:
        return None
    try:
        manifest = json.loads(raw)
        blob_name, blob_digest = manifest["blob"]
        if manifest["key"] != key or os.path.basename(blob_name) != blob_name:
            return None
        if not all(trusted_library(lib, digest) for lib, digest in manifest["libraries"]):
            return None
        blob = read_checked(os.path.join(folder, blob_name), digest=blob_digest)
        if blob is None:
            return None
        nlp = HandNLP.unpacked(layout, cost, terminal, blob=blob.decode("ascii"), manifest=manifest)
    except (ValueError, KeyError, TypeError, RuntimeError, UnicodeDecodeError):
        return None
    with contextlib.suppress(OSError):
        os.utime(path)  # recently used (_evict keeps it)
    return nlp


def _store(folder: str, key: str, nlp: HandNLP) -> None:
    """Write the NLP into the cache folder (serialization, then its manifest), then evict.

    Nothing is kept when writing fails.
    """
    try:
        blob = nlp.packed().encode("ascii")
        digest = hashlib.sha256(blob).hexdigest()
        blob_name = f"nlp-{key}-{digest[:16]}.casadi"
        store_checked(os.path.join(folder, blob_name), blob)
        manifest = {"key": key, "blob": [blob_name, digest], **nlp.manifest()}
        store_checked(os.path.join(folder, f"nlp-{key}.json"), json.dumps(manifest).encode())
        for stale in glob.glob(os.path.join(folder, f"nlp-{key}-*.casadi")):  # an earlier write's
            if os.path.basename(stale) != blob_name:
                for leftover in (stale, stale + ".sha256"):
                    with contextlib.suppress(OSError):
                        os.remove(leftover)
        _evict(folder)
    except (OSError, RuntimeError, UnicodeEncodeError):
        return


def _evict(folder: str) -> None:
    """Remove the least recently used cached NLPs beyond _MAX_ENTRIES or _MAX_BYTES.

    Also a serialization without its manifest (a write that stopped between the two) once it
    is an hour old (a younger one may be a concurrent write's).
    """
    entries, named = [], set()
    for manifest in glob.glob(os.path.join(folder, "nlp-*.json")):
        key = os.path.basename(manifest)[4:-5]
        files = [manifest, manifest + ".sha256"]
        files += glob.glob(os.path.join(folder, f"nlp-{key}-*.casadi*"))
        named.update(files)
        with contextlib.suppress(OSError):
            entries.append((os.stat(manifest).st_mtime, sum(os.path.getsize(f) for f in files), files))
    for orphan in set(glob.glob(os.path.join(folder, "nlp-*.casadi*"))) - named:
        with contextlib.suppress(OSError):
            if time.time() - os.stat(orphan).st_mtime > 3600.0:
                os.remove(orphan)
    entries.sort(reverse=True)  # the most recently used first
    kept = total = 0
    for _, size, files in entries:
        kept, total = kept + 1, total + size
        if kept > _MAX_ENTRIES or total > _MAX_BYTES:
            for f in files:
                with contextlib.suppress(OSError):
                    os.remove(f)


def hand_nlp(
    arm,
    layout: Layout,
    cost: str,
    terminal: str,
    *,
    hull: bool = False,
    velocity: bool = False,
    vias: tuple = (),
) -> tuple[HandNLP, float]:
    """Return the cached solver and the time spent building or loading it now.

    The cached solver for (arm, K, cost, terminal, hull, velocity, vias), and the time [s]
    spent building it now (0 when already in this process). ``hull`` adds the interval
    Bézier-point limit rows, ``velocity`` the velocity midpoint rows, ``vias`` the rows of
    via points of these signatures (:class:`HandNLP`).

    Across processes, the built NLP is kept in the cache folder of :mod:`planner._native`
    (under :func:`nlp_key`; with the same checks as its compiled libraries, at most
    :data:`_MAX_ENTRIES` NLPs and :data:`_MAX_BYTES` bytes): a later process deserializes
    it (``origin`` "disk") instead of building it again (``origin`` "built"). A folder
    that fails :func:`planner._native.cache_problem` is not used. With ``PLANNER_COMPILE=0``
    (interpreted derivatives: nothing is compiled) the NLP is kept too, under its own key.
    """
    per_arm = _CACHE.setdefault(arm, {})
    vias = tuple(tuple(v) for v in vias)
    key = (layout.knots, cost, terminal, hull, velocity, vias)
    if key in per_arm:
        return per_arm[key], 0.0
    start = time.perf_counter()
    nlp = _available(arm, layout, cost, terminal, hull, velocity, vias)
    if nlp is None:
        nlp = HandNLP(arm, layout, cost, terminal, hull=hull, velocity=velocity, vias=vias)
        folder = cache_dir()
        if cache_problem(folder) is None:
            digest, derivatives = nlp_key(
                arm, layout, cost, terminal, hull=hull, velocity=velocity, vias=vias
            )
            if nlp.derivatives == derivatives:
                _store(folder, digest, nlp)
        per_arm[key] = nlp
    return nlp, time.perf_counter() - start


def _available(arm, layout: Layout, cost: str, terminal: str, hull: bool, velocity: bool, vias: tuple):
    """Return the NLP from this process's cache or the cache folder (loaded into the first), else None."""
    per_arm = _CACHE.setdefault(arm, {})
    key = (layout.knots, cost, terminal, hull, velocity, vias)
    if key in per_arm:
        return per_arm[key]
    folder = cache_dir()
    if cache_problem(folder) is not None:
        return None
    digest, _ = nlp_key(arm, layout, cost, terminal, hull=hull, velocity=velocity, vias=vias)
    nlp = _load(folder, digest, layout, cost, terminal)
    if nlp is not None:
        per_arm[key] = nlp
    return nlp


def via_layout(arm, layout: Layout, cost: str, terminal: str, *, hull: bool, velocity: bool, plain, located):
    """Return the via signatures to build the NLP of given via times with: ``located`` or ``plain``.

    ``located``: each signature with its interval (rows on their own interval, faster to solve:
    :class:`HandNLP`), ``plain``: without (the one-hot rows of one NLP for every time). So that
    a time that varies between calls does not build an NLP per set of intervals: ``located``
    when its NLP is in this process or the cache folder, else ``plain`` when that one is, else
    ``located`` unless this process already holds NLPs of the same rows on other intervals
    (then ``plain``, built once for every later time). Returns (signatures, time [s] spent
    loading an NLP from the cache folder here).
    """
    start = time.perf_counter()
    plain, located = tuple(tuple(v) for v in plain), tuple(tuple(v) for v in located)
    for vias in (located, plain):
        if _available(arm, layout, cost, terminal, hull, velocity, vias) is not None:
            return vias, time.perf_counter() - start
    others = [
        key
        for key in _CACHE.get(arm, {})
        if key[:5] == (layout.knots, cost, terminal, hull, velocity)
        and tuple(v[:4] for v in key[5]) == plain
        and key[5] != plain
    ]
    return (plain if others else located), time.perf_counter() - start


def interval_excess(layout: Layout, x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Return the largest excess of the joint cubics over the limits between the knots.

    Largest excess [rad] of the piecewise cubic of the normalized variables x over
    [lower, upper] ((n,), or (K − 1, n) per interval) between the knots (≤ 0 when it stays
    within them): the exact range of every interval's cubic
    (:func:`~planner.trajopt.transcription.cubic_range`), no sampling.
    """
    n = layout.n
    Q, V, A = (x[layout.block(b)].reshape(-1, n)[:-1] for b in ("q", "dq", "ddq"))
    U = x[layout.block("u")].reshape(-1, n)
    low, high = cubic_range(Q, V, A, U, layout.h)
    return float(max(np.max(high - upper), np.max(lower - low)))


def velocity_excess(layout: Layout, x: np.ndarray, bound: np.ndarray) -> float:
    """Return the largest excess of the joint speeds over ``bound`` between the knots.

    Largest excess of |q'(s)| over ``bound`` ((n,), normalized: v_max T) between the knots
    of the normalized variables x (≤ 0 when within): the exact range of every interval's
    velocity quadratic (:func:`~planner.trajopt.transcription.quadratic_range`), no sampling.
    """
    n = layout.n
    V, A = (x[layout.block(b)].reshape(-1, n)[:-1] for b in ("dq", "ddq"))
    U = x[layout.block("u")].reshape(-1, n)
    low, high = quadratic_range(V, A, U, layout.h)
    return float(np.max(np.maximum(high, -low) - bound))
