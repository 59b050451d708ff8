"""The hand cost through via points by Newton's method on its KKT system, in B-spline coordinates.

The transcription's motion (:mod:`planner.trajopt.transcription`: constant jerk per interval,
C² at the knots, uniform knots s_k = k h_s, N = K − 1 intervals) is a uniform cubic B-spline:
per joint, on interval k at σ = (s − s_k) / h_s,

    q(s) = [(1 − σ)³ c_k + (3σ³ − 6σ² + 4) c_{k+1} + (−3σ³ + 3σ² + 3σ + 1) c_{k+2} + σ³ c_{k+3}] / 6

with N + 3 control points c_0 … c_{N+2} (n,), and the knot states are linear in them
(:class:`Spline`, the matrix B: q_k = (c_k + 4c_{k+1} + c_{k+2}) / 6, q'_k = (c_{k+2} − c_k) / 2h,
q''_k = (c_k − 2c_{k+1} + c_{k+2}) / h², u_k = (−c_k + 3c_{k+1} − 3c_{k+2} + c_{k+3}) / h³).
Rest at q0 is c_0 = c_1 = c_2 = q0, rest at the end c_N = c_{N+1} = c_{N+2} = q_end. So the
dynamics and the rest conditions vanish: the variables are c_3 … c_{N−1} and q_end (fixed for
a configuration target), (N − 2) n = 329 for ARMAR at 50 knots, and the problem is

    minimize   f(c) = Σ_k Σ_{i=1,2} (h/2) ‖x⃛(s_k + τ_i)‖² + w h Σ_k ‖u_k‖²      (:mod:`planner.trajopt.nlp`)
    subject to p(q(s_v)) = p_v (hand position), q(s_v) = q_v (configuration), q'(s_v) = q''(s_v) = 0
               (stop) at every via point, and p(q_end) = target (a hand-position target)

where each row involves the 4 control points of its interval. The cost of interval k involves
the same 4, so the Hessian of the Lagrangian is block banded (4 blocks of n: half-bandwidth
4n − 1), and Newton's step on the KKT system

    [H  Aᵀ] [d]     [∇f]
    [A  0 ] [λ] = − [g ]

is one banded Cholesky of H (LAPACK ``pbtrf``) and a Schur complement A H⁻¹ Aᵀ of the few
rows (:func:`newton`; exact Hessian: the interval blocks of
:func:`planner.trajopt.nlp._interval_functions` compiled, plus λᵀ∇²p of each hand row).
Where H is indefinite, H + ρAᵀA (the augmented Lagrangian's term: the same step, ρ g moved
into the multipliers). Where no ρ makes it positive definite (the Lagrangian is not convex
on the rows there: far from the optimum, at a small w, where the hand cost is flat along the
self-motion), a Gauss–Newton step: the cost is a sum of squares (h/2)‖r_k‖² + wh‖u_k‖² of
the hand-jerk residuals r_k and the jerks, so H_GN = Σ_k (h J_kᵀJ_k + 2wh on u_k) is positive
definite and banded like H (:func:`_gauss_newton_factor`; damped where the line search keeps
cutting its steps short: :data:`_SHORT`); exact Newton steps resume, for the
quadratic end, once H + ρAᵀA is positive definite again, and only an exact full step ends
a run. From its start, which is on the rows, the steps stay feasible: each trial point
is projected back onto the rows (Newton corrections within the span of H⁻¹Aᵀ) and accepted where the
Lagrangian decreases (Armijo; else the step is halved). Through configurations (no hand-position
via point) a trial point's control points are first moved by the least-change IK to the hand
positions the step's linearization predicts (:func:`_line_search`): the step's self-motion
kept, its hand path off the curved valley brought back (the benchmark's 6 configuration sets
at w = 1e-4: 48 steps in all instead of 82, the same optima). Through hand positions the same
correction, one least-change step (:func:`_least_change`), from the first accepted exact step
on (:data:`_CORRECTED_TAIL`). The start: through hand positions, the
hand-space minimum jerk through them tracked by IK toward the joint-cost optimum and projected
onto the rows (:func:`_hand_path_start`), where that is within the bounds and below the
joint-cost optimum's cost; else (and through configurations only) the joint-cost optimum.

Free via times are variables of the same Newton system (the cost does not depend on them on
the uniform grid; a row's derivative in s_v is its next derivative of the cubic, and q(s) is
C² in s, so the rows are twice differentiable in s across knots): one Newton run instead of
a search over solves at fixed times.

Joint limits enter as an active set (``bounds``, :class:`_Bounds`): the whole NLP bounds the
knots and, with its Bézier rows, the inner Bézier points P1, P2 of every interval's cubic
(linear in the control points: (4c_{k+1} + 2c_{k+2}) / 6, (2c_{k+1} + 4c_{k+2}) / 6), so
within them the cubic is within the limits. The active ones are equality rows beside the via
rows (a few rows each in the Schur complement): each step solves the QP of its model over
the bounds (:func:`_qp_step`: Goldfarb and Idnani's dual active set, the most violated bound
entering, one whose multiplier would take the wrong sign — λ of an upper bound ≥ 0, of a
lower one ≤ 0 with ∇f + Aᵀλ = 0 — leaving), at given and at free times. An answer is a KKT point
of the whole NLP with those bounds: every bound held, the active ones' multipliers of the
right sign, stationarity to :data:`KKT_TOL` with their rows in it. The hand cost is not
convex: the run may end at another local optimum than IPOPT's. From the joint-cost optimum it
ended above IPOPT's by 1e-4 … 2e-3 relative in 6 of the cases tested (below it in others);
from the hand-path start, at IPOPT's or below on the benchmark's 12 hand-position cases
(benchmarks/trajopt.md).
Rate bounds are not rows: :func:`planner.trajopt.min_jerk` accepts the answer only where
the motion stays strictly within them, and solves the whole NLP otherwise.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import math
import os
import re
import time
import weakref
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, get_lapack_funcs

from planner._native import (
    UNUSED_DAYS,
    cache_dir,
    cache_problem,
    compile_enabled,
    file_digest,
    read_checked,
    store_checked,
)
from planner._threads import one_blas_thread
from planner.trajopt.band_solve import band_solve
from planner.trajopt.band_solve import compiled as compiled_band_solve
from planner.trajopt.transcription import Layout
from planner.trajopt.via import MIN_GAP, Via, locate, weights

__all__ = ["Spline", "newton"]

#: Newton's run stops after a full step that moved no control point by more than this [rad]
#: (and no free time by more than it, normalized): the quadratic convergence then leaves the
#: iterate ~1e-12 from the KKT point, where the stationarity is checked (:data:`KKT_TOL`).
FINAL_STEP = 1e-6
#: The stationarity ‖∇f + Aᵀλ‖∞ / max(1, ‖∇f‖∞) (λ by least squares) at which the run stops
#: (the benchmark's answers: ~1e-9, the rounding of the 49 intervals' gradients).
KKT_TOL = 1e-7
#: [m, rad] The rows' residual at which Newton's run may stop (IPOPT's whole NLP: ~1e-12).
ROW_TOL = 1e-11
#: [rad] After a full step this short, the next step reuses the last Hessian (its factor):
#: the benchmark's runs end with steps of ~1e-4 and ~1e-6, each a Hessian less.
REUSE_STEP = 1e-3
#: Steps before the run is declined (the benchmark's hand cases take 8–10 at w = 1e-2; ARMAR
#: through 5 configurations at w = 1e-4: 10–15; through 5 hand positions at w = 1e-4: 13–35,
#: and on held-out random via sets of the Panda, the iiwa 14 and ARMAR up to 69).
MAX_ITER = 150
#: Gauss–Newton steps (where no ρ made H + ρAᵀA positive definite) before the run is
#: declined (the benchmark's hand cases take 1–2 at w = 1e-2). Through hand positions at
#: w = 1e-4 the walk along the self-motion is mostly Gauss–Newton steps: on 30 held-out
#: random via sets (benchmarks/via_heldout.py: the Panda, the iiwa 14 and ARMAR, given and
#: free times) most of the 12 runs declined ended at 30, whose whole NLP then took 0.5–23 s
#: of IPOPT; 6 of them converge within 120 (35–55 Gauss–Newton steps, 0.2–0.4 s at load 6),
#: 3 more with :data:`_EXACT_RETRY` (benchmarks/trajopt.md, via18). A run that does not
#: converge costs up to ~1 s more before IPOPT.
MAX_GAUSS_NEWTON = 120
#: After a Gauss–Newton step the line search shortened, the next is Gauss–Newton too without
#: trying the exact Hessian, except every this many Gauss–Newton steps. Without the retry a
#: walk whose steps were all shortened never tried it again: on held-out via sets (the iiwa 14,
#: seeds 2 and 4, given times; the Panda, seed 2, free) 120 Gauss–Newton steps of α = ⅛ … ½
#: did not converge; with it, 20–44 steps did. The benchmark's 12 runs keep their steps.
_EXACT_RETRY = 4
#: Through hand positions, once a step with the exact Hessian has been accepted (the run is in
#: its optimum's basin: H + ρAᵀA positive definite there), the line search's trial points are
#: corrected as through configurations, each control point moved toward the hand position the
#: step's linearization predicts, by one least-change step (:func:`_line_search`,
#: :func:`_least_change`). The tail's flat self-motion directions (the reduced Hessian's least
#: eigenvalue ~1e-2 of a largest ~1e10 on held-out sets at w = 1e-4) then take longer steps: on
#: the 60 held-out via sets (benchmarks/via_heldout.py, seeds 0–9) 1978 → 1806 steps of the 59
#: Newton runs, the same optima (within 4.4e-12 relative) and solvers. From the first step (the
#: walk toward a basin): 1624 steps, but another local optimum on 24 of the 60, 12 of them above
#: main's (by up to 5.8e-3), 27 above IPOPT's instead of 23; in the tail with the full IK
#: instead of one step: 1819 steps, and the declined run converged, 5.5e-3 above IPOPT's optimum.
_CORRECTED_TAIL = True
#: Levenberg–Marquardt damping of the Gauss–Newton steps where the line search keeps cutting
#: them short: after two Gauss–Newton steps in a row accepted at α ≤ :data:`_SHORT`, the next
#: ones are taken with the joint regularization's term of H_GN scaled by 1 + δ (its 2wh on
#: the jerks), δ = :data:`_DAMPING` at first and :data:`_DAMPING_RATE` times more after
#: each further one; a Gauss–Newton step accepted at α ≥ ½ divides δ by the rate (to 0 below
#: :data:`_DAMPING`). The damping is in the jerk metric, so a damped step stays smooth, and
#: shortens the step most along the self-motion, where H_GN is flattest and the full
#: step went ~100 times too far (the iiwa 14, held-out seed 3, free times: steps of α = 1/128
#: … 1/16 for 120 Gauss–Newton steps, then declined to the whole NLP, 498 IPOPT iterations;
#: damped, 76 steps to a KKT point 1.6 % below IPOPT's). A run that never takes two such
#: steps in a row does not change: of 60 held-out via sets (benchmarks/via_heldout.py, seeds
#: 0–9) two did, both declined before (seed 3 as said; seed 5, free: 88 steps to 6.8e-4 above
#: IPOPT's optimum, which took 399 iterations); 58 end with the same steps and costs. With
#: α ≤ 1/16 as the trigger all 60 solve by Newton, but 5 change, one to 0.77 % above IPOPT's.
_SHORT = 1 / 32
_DAMPING = 1.0
_DAMPING_RATE = 4.0
#: [m²/rad²] The least joint weight w Newton's run takes: below it the hand cost is so flat
#: along the self-motion that the run, from the joint-cost optimum, reached a local optimum
#: above the whole NLP's (w = 1e-5: 2 of 16 cases, by 0.7 % and 2.8e-5 relative; from 1e-4
#: up, 0 of 36: tests/test_trajopt_hand_newton.py's slow family), so the whole NLP solves.
MIN_WEIGHT = 1e-4
#: Newton corrections of the rows that bring a trial point back onto them (else its step is
#: halved), and the residual [m, rad] they bring it to.
_PROJECTIONS = 12
#: [rad] An active bound's point within this of it stays active for the next step's QP.
_ON = 1e-9
#: Iterations of a step's QP (bounds added and released) before the run is declined.
_QP_ITER = 1000
#: [rad] How far beyond its bound an inactive Bézier point may be carried by rounding before
#: it joins the active set (the answer is held to its bounds to :data:`ROW_TOL`).
_BEYOND = 1e-13
_PROJECTED = 1e-12
#: A trial point's projection is abandoned (its step halved) where this many corrections have
#: not halved the rows' residual and it is still above :data:`_DIVERGED` [m, rad]. On the
#: benchmark's 12 hand-position cases at w = 1e-4 such projections stayed at 0.1–1 through all
#: :data:`_PROJECTIONS` (seed 4, given times: 5 of its 59 trial points, 60 of its 312 row
#: evaluations); the slowest that converged halved its residual in 4 (0.4 → 0.06, then 3e-13
#: after 5 more), one rose first (0.03 → 0.05, then 2e-16 after 4 more).
_STALLED = 4
_DIVERGED = 1e-9
#: Rows for bounds joining a step QP's working set beyond those it starts with (:class:`_WorkingSet`;
#: it grows where more join; the benchmark's 12 hand-position cases at w = 1e-4: at most 8 more).
_ROOM = 64
#: LAPACK's LU factorization and solve (:class:`_Kkt`), as ``scipy.linalg.lu_factor`` and
#: ``lu_solve`` call them.
_GETRF, _GETRS = get_lapack_funcs(("getrf", "getrs"), (np.zeros(1),))
#: LAPACK's banded Cholesky factorization, as ``scipy.linalg.cholesky_banded`` calls it (:func:`_cholesky`).
(_PBTRF,) = get_lapack_funcs(("pbtrf",), (np.zeros(1),))
#: LAPACK's LU solve of a square system (the line search's corrections: the same values to the bit
#: as ``numpy.linalg.solve`` on 3000 random systems of 3–60 rows, ~4 µs a call against ~7).
(_GESV,) = get_lapack_funcs(("gesv",), (np.zeros(1),))


def _cholesky(ab: np.ndarray) -> np.ndarray:
    """Return the lower banded Cholesky factor of LAPACK's lower band ab (4n, P n), or raise LinAlgError.

    LAPACK ``pbtrf`` as ``scipy.linalg.cholesky_banded(ab, lower=True, check_finite=False)``
    calls it (the same factor), without its wrappers' checks and lookups (~15 µs a call, 1–4
    calls a step).
    """
    factor, info = _PBTRF(ab, lower=1)
    if info != 0:
        raise LinAlgError(f"the banded matrix is not positive definite (pbtrf info {info})")
    return factor


def _solve(factor: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return H⁻¹b (b (P n,) or (P n, r)) from H's lower banded Cholesky factor (:func:`_factor`).

    All columns at once (:func:`planner.trajopt.band_solve.band_solve`: LAPACK ``pbtrs``'s
    solves column by column, ~30 µs a column for ARMAR at 50 knots, 20–40 columns a step,
    reordered; the same answer to rounding): 25 columns in ~180 µs against ~760.
    """
    return band_solve(factor, b, lib=compiled_band_solve())


def _b_matrix(h: float) -> np.ndarray:
    """Return B (4, 4): (q_k, q'_k, q''_k, u_k) = B (c_k, c_{k+1}, c_{k+2}, c_{k+3}) (module docstring)."""
    return np.array(
        [
            [1 / 6, 4 / 6, 1 / 6, 0.0],
            [-1 / (2 * h), 0.0, 1 / (2 * h), 0.0],
            [1 / h**2, -2 / h**2, 1 / h**2, 0.0],
            [-1 / h**3, 3 / h**3, -3 / h**3, 1 / h**3],
        ]
    )


@functools.lru_cache(maxsize=16)
def _band_scatter(N: int, n: int, end_free: bool) -> tuple[np.ndarray, np.ndarray]:
    """Return (source, destination) flat indices from interval blocks to LAPACK's lower band.

    Blocks (N, 4, n, 4, n) in the control points, band (4n, P n) in the variables
    (:class:`Spline`): entry (k, a, i, b, j) of the blocks is H[slot_a n + i, slot_b n + j]
    (summed over repeats), kept where both slots are variables and it lies on or below the
    diagonal. Cached: ~3 ms to build for ARMAR at 50 knots.
    """
    slots = Spline.slot_map(N, end_free)
    P = N - 2 if end_free else N - 3
    k, a, i, b, j = np.meshgrid(*(np.arange(m) for m in (N, 4, n, 4, n)), indexing="ij")
    row = slots[k, a] * n + i
    col = slots[k, b] * n + j
    keep = (slots[k, a] >= 0) & (slots[k, b] >= 0) & (row >= col)
    source = np.nonzero(keep.ravel())[0]
    destination = ((row - col) * (P * n) + col).ravel()[source]
    return source, destination


class Spline:
    """The transcription of ``layout`` in B-spline coordinates (module docstring).

    ``end_free``: q_end = c_N = c_{N+1} = c_{N+2} is a variable (a hand target), else fixed.
    The variables c (P, n) are c_3 … c_{N−1} and, when free, q_end: P = N − 2 or N − 3.
    ``slots`` (N, 4) gives the variable block of each interval's 4 control points (−1: fixed).
    """

    def __init__(self, layout: Layout, end_free: bool):
        N, n = layout.intervals, layout.n
        self.layout, self.end_free = layout, end_free
        self.B = _b_matrix(layout.h)
        rows = np.arange(N + 3)
        block = self.blocks(N, end_free)
        self.P = N - 2 if end_free else N - 3
        self.E = np.zeros((N + 3, self.P))
        self.E[rows[block >= 0], block[block >= 0]] = 1.0
        self.slots = self.slot_map(N, end_free)
        self._scatter = _band_scatter(N, n, end_free)
        # where each interval's entries start in the scatter's (sorted) sources (sparse_band)
        self._interval_starts = np.searchsorted(self._scatter[0], 16 * n * n * np.arange(N + 1))
        self._basis: dict[tuple[float, int], tuple[int, np.ndarray]] = {}  # basis() by (s, order)
        self._windows = np.arange(N)[:, None] + np.arange(4)  # pieces()' rows of C per interval
        #: the compiled scatters (band_solve.c; None: NumPy's), and the scatter's index addresses
        self.lib = compiled_band_solve()
        self._addresses = tuple(a.ctypes.data for a in self._scatter)

    @staticmethod
    def blocks(N: int, end_free: bool) -> np.ndarray:
        """Return the variable block (N + 3,) of each control point: rows 3 … N − 1, then q_end; −1 fixed."""
        rows = np.arange(N + 3)
        block = np.where(rows <= 2, -1, np.minimum(rows, N) - 3)
        if not end_free:
            block[rows >= N] = -1
        return block

    @classmethod
    def slot_map(cls, N: int, end_free: bool) -> np.ndarray:
        """Return the variable block (N, 4) of each interval's 4 control points (−1: fixed)."""
        return cls.blocks(N, end_free)[np.arange(N)[:, None] + np.arange(4)]

    def control_points(self, c: np.ndarray, q0: np.ndarray, q_end: np.ndarray | None) -> np.ndarray:
        """Return C (N + 3, n) from the variables c (P, n), the start q0 and a fixed end q_end."""
        N, P = self.layout.intervals, self.P
        C = np.empty((N + 3, c.shape[1]))
        C[:3], C[3 : 3 + P] = q0, c  # the same values as E @ c with the fixed rows set
        C[3 + P :] = c[-1] if self.end_free else q_end
        return C

    def variables(self, C: np.ndarray) -> np.ndarray:
        """Return the variables c (P, n) of control points C (N + 3, n) (rows 3 … N − 1, and N when free)."""
        return C[3 : 3 + self.P].copy()

    def pieces(self, C: np.ndarray) -> np.ndarray:
        """Return Y (N, 4, n): every interval's (q_k, q'_k, q''_k, u_k) (normalized), = B C[k : k + 4]."""
        windows = C[self._windows]  # (N, 4, n), C-ordered: np.stack of the 4 shifted slices' layout
        return np.einsum("ab,kbj->kaj", self.B, windows)

    def knots(self, C: np.ndarray) -> np.ndarray:
        """Return the transcription's normalized variables x (:class:`Layout` order) of C."""
        N, h = self.layout.intervals, self.layout.h
        c0, c1, c2 = C[: N + 1], C[1 : N + 2], C[2 : N + 3]
        Q, V, A = (c0 + 4 * c1 + c2) / 6, (c2 - c0) / (2 * h), (c0 - 2 * c1 + c2) / h**2
        U = (-C[:N] + 3 * C[1 : N + 1] - 3 * C[2 : N + 2] + C[3 : N + 3]) / h**3
        return self.layout.stack(Q, V, A, U)

    def from_knots(self, x: np.ndarray) -> np.ndarray:
        """Return C (N + 3, n) of normalized knot variables x that satisfy the dynamics.

        The inverse of :meth:`knots`:

        c_{k+1} = q_k − h² q''_k / 6 for every knot k, c_0 = 3q_0 − 2c_1 − h q'_0,
        c_{N+2} = 3q_N − 2c_{N+1} + h q'_N.
        """
        Q, V, A, _ = self.layout.split(x)
        h = self.layout.h
        mid = Q - h**2 * A / 6
        first = 3 * Q[0] - 2 * mid[0] - h * V[0]
        last = 3 * Q[-1] - 2 * mid[-1] + h * V[-1]
        return np.vstack([first, mid, last])

    def basis(self, s: float, order: int) -> tuple[int, np.ndarray]:
        """Return (k, b (4,)): the interval of normalized time s and q^(order)(s) = Σ_a b_a c_{k+a}."""
        key = (float(s), order)
        if key not in self._basis:
            k, tau = locate(float(s), self.layout.intervals)
            self._basis[key] = k, weights(tau, order) @ self.B
        return self._basis[key]

    def band(self, blocks: np.ndarray) -> np.ndarray:
        """Return LAPACK's lower band (4n, P n) of the Hessian from interval blocks (N, 4, n, 4, n) in C."""
        n = self.layout.n
        source, destination = self._scatter
        if self.lib is not None:  # bincount's sums, in its order, without the gathered copy (band_solve.c)
            values = np.ascontiguousarray(blocks, dtype=float)
            ab = np.empty((4 * n, self.P * n))
            self.lib.band_scatter(ab.size, 0, source.size, *self._addresses, 0, values.ctypes.data,
                                  ab.ctypes.data, 1)  # fmt: skip
            return ab
        flat = np.bincount(destination, weights=blocks.ravel()[source], minlength=4 * n * self.P * n)
        return flat.reshape(4 * n, self.P * n)

    def sparse_band(self, blocks: dict[int, np.ndarray]) -> np.ndarray:
        """Return :meth:`band` of interval blocks zero but on the intervals ``blocks`` {k: (4, n, 4, n)}.

        The same values to the bit: :meth:`band`'s sums with the zero intervals' terms left out
        (a sum from +0 never is −0, and ±0 added leaves it as it was), the others in its order.
        For the rows' penalty AᵀA of :func:`_factor` (the rows on a few of the N intervals: a
        zero array (N, 4, n, 4, n) and its whole band were built at every exact step).
        """
        n = self.layout.n
        source, destination = self._scatter
        starts, size = self._interval_starts, 16 * n * n
        keys = sorted(blocks)
        if self.lib is not None:  # bincount's sums over the intervals in order, as below (band_solve.c)
            ab = np.empty((4 * n, self.P * n))
            for i, k in enumerate(keys):
                values = np.ascontiguousarray(blocks[k], dtype=float)
                self.lib.band_scatter(ab.size, int(starts[k]), int(starts[k + 1]), *self._addresses,
                                      k * size, values.ctypes.data, ab.ctypes.data, int(i == 0))  # fmt: skip
            if not keys:
                ab[:] = 0.0
            return ab
        parts = [slice(starts[k], starts[k + 1]) for k in keys]
        weights = np.concatenate(
            [blocks[k].ravel()[source[part] - k * size] for k, part in zip(keys, parts, strict=True)]
        )
        index = np.concatenate([destination[part] for part in parts])
        flat = np.bincount(index, weights=weights, minlength=4 * n * self.P * n)
        return flat.reshape(4 * n, self.P * n)

    def gather(self, window: np.ndarray, k: int, *, out: np.ndarray | None = None) -> np.ndarray:
        """Return the rows' Jacobian (r, P n) in the variables of a Jacobian (r, 4, n) in C[k : k + 4].

        ``out``: zeros (r, P n) to write it into (else new).
        """
        r, n = window.shape[0], self.layout.n
        if out is None:
            out = np.zeros((r, self.P * n))
        slots = self.slots[k]
        if slots[0] >= 0 and slots[3] == slots[0] + 3:  # 4 consecutive variable blocks (inner intervals)
            out[:, slots[0] * n : (slots[0] + 4) * n] = window.reshape(r, 4 * n)
            return out
        for a, slot in enumerate(slots):
            if slot >= 0:
                out[:, slot * n : slot * n + n] += window[:, a]
        return out


_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # arm → {name: CasADi Function}


def _hand_point(arm):
    """Return SX Functions of the hand position p(z) (3,).

    (z, λ) → (p, J_p (3, n), ∇²_z(λᵀ p) (n, n)) and z → (p, J_p).
    """
    import casadi as ca

    z, lam = ca.SX.sym("z", arm.n), ca.SX.sym("lam", 3)
    p = ca.densify(arm.fk_symbolic(z)[:3, 3])
    J = ca.densify(ca.jacobian(p, z))
    return (
        ca.Function("hand_point", [z, lam], [p, J, ca.densify(ca.hessian(ca.dot(lam, p), z)[0])]),
        ca.Function("hand_point_jacobian", [z], [p, J]),
    )


def _residual_jacobian(arm):
    """Return the SX Function (y (4n), h) → J (6, 4n): the Jacobian of one interval's hand-jerk residuals.

    The residuals r = (x⃛(τ_1), x⃛(τ_2)) of :func:`planner.trajopt.nlp._interval_functions`
    (its cost (h/2) ‖r‖²): h JᵀJ is the Gauss–Newton part of that cost's Hessian (positive
    semi-definite), the exact one less the residuals' curvature h Σ_c r_c ∇²r_c.
    """
    import casadi as ca

    from planner.trajopt import nlp

    n = arm.n
    y, h = ca.SX.sym("y", 4 * n), ca.SX.sym("h")
    q, v, a, u = (y[i * n : (i + 1) * n] for i in range(4))
    jerk = nlp._hand_jerk_function(arm)
    nodes = [
        jerk(q + v * tau + a * tau**2 / 2 + u * tau**3 / 6, v + a * tau + u * tau**2 / 2, a + u * tau, u)
        for tau in (h * (0.5 - np.sqrt(3.0) / 6.0), h * (0.5 + np.sqrt(3.0) / 6.0))
    ]
    return ca.Function("residual_jacobian", [y, h], [ca.densify(ca.jacobian(ca.vertcat(*nodes), y))])


def _library_key(arm, label: str) -> str:
    """Return the cache key of an arm's compiled functions ``label`` ("interval", "residual" or "point").

    From the label, the arm, CasADi's version, the sources that build them and their compiler
    flags (the residual Jacobian's and the hand point's: also this module, which writes them).
    """
    import casadi as ca

    from planner.trajopt import nlp

    sources = (
        nlp._SOURCES[:1] + nlp._SOURCES[2:] + ((os.path.abspath(__file__),) if label != "interval" else ())
    )
    record = {
        "label": label,  # the residual and point libraries have the same sources
        "arm": nlp._arm_record(arm)[:4],
        "casadi": ca.__version__,  # type: ignore[attr-defined]  # casadi.pyi omits __version__
        "sources": [file_digest(path) for path in sources],
        "cflags": nlp._cflags(),
    }
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:32]


def _recorded_library(arm, label: str, build):
    """Return the path of an arm's compiled library ``label``, from its record or ``build()``, or None.

    The path is kept in the cache folder under :func:`_library_key`, so a later process loads
    the library without generating its C again (~1.4 s for ARMAR's interval functions).
    ``build``: () → the library's path (compiled by :func:`planner.trajopt.nlp._compiled`),
    or None where compiling fails. None when compiling is disabled. A record that served is
    marked used (its time set to now); after a build, the records that can no longer serve
    are removed (:func:`_prune_records`).
    """
    if not compile_enabled():
        return None
    folder = cache_dir()
    usable = cache_problem(folder) is None
    record = os.path.join(folder, f"hand-library-{_library_key(arm, label)}.json")
    raw = read_checked(record) if usable else None
    if raw is not None:
        with contextlib.suppress(ValueError, KeyError, TypeError):
            path, digest = json.loads(raw)["library"]
            from planner._native import trusted_library

            if trusted_library(path, digest):
                with contextlib.suppress(OSError):
                    os.utime(record)
                return path
    library = build()
    if library is not None and usable:
        with contextlib.suppress(OSError):
            store_checked(record, json.dumps({"library": [library, file_digest(library)]}).encode())
        _prune_records(folder, keep=record)
    return library


_RECORD = re.compile(r"hand-library-[0-9a-f]{32}\.json")


def _prune_records(folder: str, *, keep: str) -> None:
    """Remove the ``hand-library-*.json`` records of ``folder`` that can no longer serve, with their digests.

    A record can no longer serve when the library it names is gone (the compiled-library
    cache evicts libraries unused for ``UNUSED_DAYS``), or when it has not served for
    ``UNUSED_DAYS`` itself (its key names sources of another version). ``keep`` (the record
    just written) stays. Each key of a new version of the sources writes a new record, so
    without this the records only accumulated (218 files in a developer's cache). A file
    another process removes first, or that cannot be read or removed, is skipped; a malformed
    one is removed.
    """
    now = time.time()
    for name in os.listdir(folder):
        path = os.path.join(folder, name)
        if not _RECORD.fullmatch(name) or path == keep:
            continue
        try:
            stale = now - os.stat(path).st_mtime > UNUSED_DAYS * 86400.0
            if not stale:
                with open(path, encoding="utf-8") as fh:
                    raw = fh.read()
        except OSError:
            continue
        if not stale:
            try:
                stale = not os.path.isfile(json.loads(raw)["library"][0])
            except (ValueError, KeyError, TypeError, IndexError):  # malformed: it never serves
                stale = True
        if stale:
            for victim in (path, path + ".sha256"):
                with contextlib.suppress(OSError):
                    os.remove(victim)


def _interval_library(arm):
    """Return (interval_cost, jac_interval_cost, interval_hess) of ``arm``, compiled, or None.

    The library :func:`planner.trajopt.nlp._compiled` builds (and caches) from
    :func:`planner.trajopt.nlp._interval_functions` (:func:`_recorded_library`). None when
    compiling is disabled or fails (the caller declines).
    """
    import casadi as ca

    from planner.trajopt import nlp

    def build():
        if arm not in nlp._COMPILED:
            functions = nlp._interval_functions(arm)
            tag = re.sub(r"[^A-Za-z0-9]+", "_", f"hand_jerk_{arm.name}_{arm.n}")  # as HandNLP's
            nlp._COMPILED[arm] = nlp._compiled(list(functions), tag, differentiated=[functions[0]])
        compiled = nlp._COMPILED[arm]
        return None if compiled is None else compiled[1]

    library = _recorded_library(arm, "interval", build)
    if library is None:
        return None
    cost = ca.external("interval_cost", library)
    return cost, cost.jacobian(), ca.external("interval_hess", library)


def _residual_library(arm):
    """Return :func:`_residual_jacobian` of ``arm`` compiled (a CasADi external), or None.

    (The SX virtual machine took ~3.5 ms per call mapped over ARMAR's 49 intervals.)
    """
    import casadi as ca

    from planner.trajopt import nlp

    def build():
        tag = re.sub(r"[^A-Za-z0-9]+", "_", f"hand_residual_{arm.name}_{arm.n}")
        compiled = nlp._compiled([_residual_jacobian(arm)], tag)
        return None if compiled is None else compiled[1]

    library = _recorded_library(arm, "residual", build)
    return None if library is None else ca.external("residual_jacobian", library)


def _point_library(arm):
    """Return :func:`_hand_point`'s two Functions compiled (CasADi externals), or None.

    The same values to the bit as CasADi's virtual machine, faster: mapped over the 6 hand
    rows of the benchmark's cases (ARMAR), the hand positions and Jacobians in ~3 µs a call
    against ~8 µs, with the curvature ~6 against ~35 (the line search's projections call
    the first ~1000 times a run).
    """
    import casadi as ca

    from planner.trajopt import nlp

    def build():
        tag = re.sub(r"[^A-Za-z0-9]+", "_", f"hand_point_{arm.name}_{arm.n}")
        compiled = nlp._compiled(list(_hand_point(arm)), tag)
        return None if compiled is None else compiled[1]

    library = _recorded_library(arm, "point", build)
    if library is None:
        return None
    return ca.external("hand_point", library), ca.external("hand_point_jacobian", library)


def _functions(arm, N: int) -> dict | None:
    """Return the arm's Functions for N intervals, or None (no compiled derivatives).

    {"point", "point_jacobian": :func:`_hand_point` (compiled, :func:`_point_library`; else
    CasADi's virtual machine), "maps": the interval cost, its
    gradient and Hessian mapped over N intervals, "residual_jacobian": :func:`_residual_jacobian`
    mapped over them (compiled, :func:`_residual_library`; else CasADi's virtual machine)}.
    """
    from planner.trajopt import nlp

    per_arm = _FUNCTIONS.setdefault(arm, {})
    if "hand_point" not in per_arm:
        per_arm["hand_point"] = _point_library(arm) or _hand_point(arm)
        per_arm["library"] = _interval_library(arm)
    if per_arm["library"] is None:
        return None
    if N not in per_arm:
        if "residual_jacobian" not in per_arm:
            compiled = _residual_library(arm)
            per_arm["residual_jacobian"] = _residual_jacobian(arm) if compiled is None else compiled
        residual = per_arm["residual_jacobian"]
        per_arm[N] = [nlp._mapped(fn, N) for fn in per_arm["library"]], nlp._mapped(residual, N)
    maps, residual_map = per_arm[N]
    return {
        "point": per_arm["hand_point"][0],
        "point_jacobian": per_arm["hand_point"][1],
        "maps": maps,
        "residual_jacobian": residual_map,
    }


def _densified(fn):
    """Return fn with its outputs dense (structural zeros stored).

    E.g. the cost gradient of an arm whose hand position does not depend on a joint (the
    iiwa's last joint turns the flange about its own axis): a structurally zero column.
    """
    import casadi as ca

    args = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    return ca.Function(f"{fn.name()}_dense", args, [ca.densify(out) for out in fn.call(args)])


class _Buffered:
    """A CasADi Function evaluated on numpy buffers (no DM conversion): dense outputs, column-major, flat.

    Its own buffers: one per solve, so concurrent solves do not share them.
    """

    def __init__(self, fn):
        if not all(fn.sparsity_out(i).is_dense() for i in range(fn.n_out())):
            fn = _densified(fn)
        self.buffer, self.run = fn.buffer()
        self.args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self.args):
            self.buffer.set_arg(i, memoryview(a))
        for i, o in enumerate(self.out):
            self.buffer.set_res(i, memoryview(o))

    def __call__(self, *values, copy: bool = True) -> list[np.ndarray]:
        """Return copies of the outputs at the inputs (arrays, read column-major).

        ``copy=False``: the buffers themselves, valid until the next call (the 49 interval
        Hessians of ARMAR, 307 kB, are read once, at once).
        """
        for a, value in zip(self.args, values, strict=True):
            if a.size == 1 and isinstance(value, float):  # (h: no array made of it)
                a[0] = value
            else:
                a[:] = np.ravel(value, order="F")
        self.run()
        return [o.copy() for o in self.out] if copy else self.out


@dataclass
class _Rows:
    """The rows at one point: their values g (r,), Jacobian (r, P n) in c, and ∂g/∂s (r,) (free times)."""

    g: np.ndarray
    A: np.ndarray
    ds: np.ndarray
    k: int  # the interval of its 4 control points
    window: np.ndarray  # its Jacobian (r, 4, n) in C[k : k + 4]


#: The Bézier points of interval k's cubic in its control points C[k : k + 4] (rows): the knot
#: q_k = (c_k + 4c_{k+1} + c_{k+2}) / 6, P1 = q_k + h q'_k / 3 = (4c_{k+1} + 2c_{k+2}) / 6 and
#: P2 = q_k + 2h q'_k / 3 + h² q''_k / 6 = (2c_{k+1} + 4c_{k+2}) / 6; the last knot q_N is the
#: last interval's σ = 1, (c_N + 4c_{N+1} + c_{N+2}) / 6.
_BEZIER = np.array([[1.0, 4.0, 1.0, 0.0], [0.0, 4.0, 2.0, 0.0], [0.0, 2.0, 4.0, 0.0]]) / 6.0
_LAST_KNOT = np.array([0.0, 1.0, 4.0, 1.0]) / 6.0


def _reduced(row: dict[int, int], echelon: dict[int, dict[int, int]]) -> dict[int, int]:
    """Return the integer ``row`` {column: value} reduced by ``echelon`` rows (by leading column); {} if 0.

    Each step takes the row's leading column: where an echelon row e leads there, the row
    becomes e_lead row − row_lead e (exact), divided by the gcd of its entries; else the row
    is returned (its leading column is no echelon row's, so it is not in their span).
    """
    row = dict(row)
    while row:
        lead = min(row)
        e = echelon.get(lead)
        if e is None:
            return row
        a, b = e[lead], row[lead]
        out = {c: a * v for c, v in row.items()}
        for c, v in e.items():
            out[c] = out.get(c, 0) - b * v
        row = {c: v for c, v in out.items() if v}
        divisor = math.gcd(*row.values()) if row else 1
        if divisor > 1:
            row = {c: v // divisor for c, v in row.items()}
    return row


class _Bounds:
    """The whole NLP's joint-limit bounds lo ≤ b(C) ≤ hi on the Bézier points, and the active set.

    Points (3N + 1): per interval k its knot, P1 and P2 (:data:`_BEZIER`), then the last knot;
    ``lo``, ``hi`` (3N + 1, n) [rad, normalized as q]: the knots' variable bounds and the
    Bézier-point rows' (:func:`planner.trajopt.transcription.bezier_bounds`), so within them
    the whole cubic is within the limits (convex hull). Points on fixed control points only
    (q0, a fixed end) are not variables and never active; with a free end the last
    interval's P1 and P2 are q_end, the last knot, whose row alone is kept. ``active``: (point, joint, side)
    with side +1 for b = hi, −1 for b = lo; each an equality row b_pj(C) − bound = 0 of
    Newton's system, its multiplier λ of the sign of side at a KKT point (∇f + Aᵀλ = 0).
    """

    def __init__(self, spline: Spline, lo: np.ndarray, hi: np.ndarray):
        N = spline.layout.intervals
        self.k = np.r_[np.repeat(np.arange(N), 3), N - 1]
        self.coef = np.vstack([np.tile(_BEZIER, (N, 1)), _LAST_KNOT])
        self.lo, self.hi = lo, hi
        self.slots, self.P = spline.slots, spline.P
        self.movable = np.any((spline.slots[self.k] >= 0) & (self.coef != 0.0), axis=1)
        if spline.end_free:  # the last interval's P1 = P2 = q_N = q_end, the same bounds: the knot's row
            self.movable[3 * N - 2 : 3 * N] = False
        self.active: list[tuple[int, int, int]] = []
        self._movable_mask = np.zeros((0, 0), dtype=bool)  # unheld()'s start, the movable points (3N + 1, n)
        # every point's coefficients (3N + 1, P) on the variable blocks (the same for every joint)
        self.coefficient_matrix = np.zeros((self.k.size, self.P))
        for a in range(4):
            slot = self.slots[self.k, a]
            used = slot >= 0
            np.add.at(self.coefficient_matrix, (np.nonzero(used)[0], slot[used]), self.coef[used, a])
        # the points in all control points (3N + 1, N + 3): b = points @ C
        self.points = np.zeros((self.k.size, N + 3))
        for a in range(4):
            self.points[np.arange(self.k.size), self.k + a] = self.coef[:, a]
        # rows()'s Jacobians, by (point, joint)
        self._jacobians: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._determined: dict[tuple[tuple, int], bool] = {}  # determined()'s answers, by points
        self._echelons: dict[tuple, dict[int, dict[int, int]]] = {}  # _spanned()'s echelon forms, by points
        # every point's support on the variable blocks: its first and last nonzero column (−1, −2: none)
        nonzero = self.coefficient_matrix != 0.0
        used = nonzero.any(axis=1)
        self._first = np.where(used, nonzero.argmax(axis=1), -1).tolist()
        self._last = np.where(used, self.P - 1 - nonzero[:, ::-1].argmax(axis=1), -2).tolist()
        # the same coefficients × 6 as integers (sixths to rounding), {column: value}: _spanned's
        sixfold = np.rint(6.0 * self.coefficient_matrix)
        assert np.allclose(sixfold, 6.0 * self.coefficient_matrix, rtol=0.0, atol=1e-12)
        self._integer_rows = [{int(c): int(row[c]) for c in np.nonzero(row)[0]} for row in sixfold]
        self._values: tuple[bytes, np.ndarray] = b"", np.zeros(0)  # values()' last C and its points
        self._stacked: tuple[tuple, tuple] = (), ()  # stacked()'s last active set and its arrays
        self._rows: tuple[tuple, np.ndarray] = (), np.zeros(0)  # jacobian_rows()' last active set and rows

    def values(self, C: np.ndarray) -> np.ndarray:
        """Return the Bézier points (3N + 1, n) of control points C (N + 3, n) (linear in C), read-only.

        The last C's are kept: a step asks them at the same C up to five times (the line
        search's projections and its accepted point, the next step's settling and QP).
        """
        key = C.tobytes()
        if key != self._values[0]:
            V = self.points @ C
            V.flags.writeable = False
            self._values = key, V
        return self._values[1]

    def rows(self, spline: Spline, C: np.ndarray) -> list[_Rows]:
        """Return the active bounds' rows b_pj(C) − bound (one each), Jacobian from :data:`_BEZIER`.

        The Jacobians (constant: the points are linear in C) are kept by (point, joint).
        """
        if not self.active:
            return []
        V = self.values(C)
        out = []
        for (p, j, _), g in zip(self.active, self.residuals(V), strict=True):
            row, window = self.jacobian(p, j, spline.layout.n)
            out.append(_Rows(np.array([g]), row, np.zeros(1), int(self.k[p]), window))
        return out

    def jacobian(self, p: int, j: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Return the row (1, P n) and window (1, 4, n) of point p of joint j (constant: kept)."""
        if (p, j) not in self._jacobians:
            window = np.zeros((1, 4, n))
            window[0, :, j] = self.coef[p]
            row = np.zeros((1, self.P * n))
            row[0, j::n] = self.coefficient_matrix[p]
            self._jacobians[p, j] = row, window
        return self._jacobians[p, j]

    def stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (points, joints, bound values) of the active bounds in their order (kept: the last set)."""
        key = tuple(self.active)
        if key != self._stacked[0]:
            points, joints, sides = (np.array(column, dtype=int) for column in zip(*key, strict=True))
            held = np.where(sides > 0, self.hi[points, joints], self.lo[points, joints])
            self._stacked = key, (points, joints, held)
        return self._stacked[1]

    def jacobian_rows(self) -> np.ndarray:
        """Return the active bounds' Jacobian (·, P n) in their order, kept for the last active set.

        Each row the point's coefficients on its joint's columns (constant): the line search's
        projections ask the same set again and again.
        """
        key = tuple(self.active)
        if key != self._rows[0]:
            points, joints, _ = self.stacked()
            n = self.lo.shape[1]
            block = np.zeros((len(key), self.P * n))
            block[np.arange(len(key))[:, None], joints[:, None] + n * np.arange(self.P)] = (
                self.coefficient_matrix[points]
            )
            self._rows = key, block
        return self._rows[1]

    def residuals(self, V: np.ndarray) -> np.ndarray:
        """Return b_pj − bound of every active bound, at the points V (3N + 1, n)."""
        if not self.active:
            return np.zeros(0)
        points, joints, held = self.stacked()
        return V[points, joints] - held

    def unheld(self) -> np.ndarray:
        """Return the mask (3N + 1, n) of the movable points the active set does not hold."""
        if self._movable_mask.shape != self.lo.shape:  # (bounds set after construction)
            self._movable_mask = np.broadcast_to(self.movable[:, None], self.lo.shape).copy()
        mask = self._movable_mask.copy()
        if self.active:
            points, joints, _ = zip(*self.active, strict=True)
            mask[list(points), list(joints)] = False
        return mask

    def determined(self, p: int, j: int) -> bool:
        """Tell whether point p of joint j is determined by the active points of joint j.

        Determined: its coefficients c_p are a combination of the active points' of its joint
        (e.g. P1, P2 of the last interval and the last knot, all q_end for a free end; or
        every point of a segment at rest on a limit): its row would make the system singular.
        Tested as ‖c_p − VᵀV c_p‖ ≤ 10⁻¹⁰ ‖c_p‖ on the held rows' support, V an orthonormal
        basis of their row space (the coefficients are fractions of 6, so a combination is
        exact to rounding and any other point is ≥ ~0.1 away). Asked only of a point about to
        join the set (:func:`_qp_step`, :meth:`activate_beyond`): a step's QP changes the set
        by one bound at a time, and a mask of every determined point, rebuilt at each change,
        took 76 of 534 ms CPU on the benchmark's given-time seed 4 (785 rebuilds).

        Only the held points linked to c_p's support count (:meth:`_linked`): held rows whose
        supports form a chain of overlaps apart from it span vectors on other columns, which no
        combination equal to c_p uses. The answers are kept by (those points, p) (the same
        coefficients for every joint): a bound joining elsewhere leaves them as they were
        (ARMAR's 5 given-time held-out sets, seeds 0–4: 1 721 SVDs of ~45 µs with the whole
        held set as the key, 114 of 1 835 asked found kept).
        """
        held = [pp for pp, jj, _ in self.active if jj == j]
        if not held:
            return False
        key = (self._linked(held, p), p)
        if key not in self._determined:
            self._determined[key] = bool(key[0]) and self._spanned(list(key[0]), p)
        return self._determined[key]

    def _linked(self, held: list[int], p: int) -> tuple[int, ...]:
        """Return the held points (sorted) whose supports reach point p's through overlapping supports.

        Supports as column ranges [first, last] (:attr:`_first`, :attr:`_last`); the held
        points' ranges merged where they share a column, and the merged groups that share one
        with p's range kept.
        """
        first, last = self._first, self._last
        lo, hi = first[p], last[p]
        out: list[int] = []
        group: list[int] = []
        group_lo, end = 0, -3
        for q in sorted(held, key=first.__getitem__):
            if first[q] < 0:  # no variable column: spans nothing
                continue
            if first[q] > end:  # a new group: keep the last where it meets p's range
                if group and group_lo <= hi and end >= lo:
                    out += group
                group, group_lo, end = [], first[q], last[q]
            group.append(q)
            end = max(end, last[q])
        if group and group_lo <= hi and end >= lo:
            out += group
        return tuple(sorted(out))

    def _spanned(self, held: list[int], p: int) -> bool:
        """Tell whether point p's coefficients combine the ``held`` points' (:meth:`determined`), exactly.

        In integers (the coefficients × 6, :attr:`_integer_rows`): the held rows brought to
        echelon form by fraction-free elimination on their leading columns (a row r with the
        leading column of an echelon row e becomes e_lead r − r_lead e, divided by the gcd of
        its entries), then c_p reduced by them the same way: spanned where it vanishes. The
        rows have ≤ 3 adjacent columns, so the elimination stays within them. (An SVD test of
        ‖c_p − VᵀV c_p‖ ≤ 10⁻¹⁰ ‖c_p‖ answered "no" on a chain of 16 held knots whose rows span
        c_p's columns: their smallest singular value 1.9·10⁻⁷ left a residual of 9.6·10⁻¹¹.)
        """
        key = tuple(held)
        echelon = self._echelons.get(key)
        if echelon is None:  # (kept by the held points: asked again of other points)
            echelon = {}
            for q in held:
                row = _reduced(self._integer_rows[q], echelon)
                if row:
                    echelon[min(row)] = row
            self._echelons[key] = echelon
        return not _reduced(self._integer_rows[p], echelon)

    def activate_beyond(self, C: np.ndarray) -> bool:
        """Add every inactive point beyond its bound by more than :data:`_BEYOND`; tell whether any.

        (A projection's nonlinear corrections may carry a point over; a point the active ones
        determine, e.g. on a segment at rest on a limit, stays on it to rounding and is left out.)
        One at a time, the farthest first, each added bound taking the points it determines out
        of the mask: a P2, knot, P1 triple of one joint all carried over at once used to enter
        together, and the knot = (P2 + P1) / 2 made the rows dependent (the benchmark's
        hand-position cases at w = 1e-4: given seed 4, free seeds 2 and 4 declined so).
        """
        V = self.values(C)
        excess = np.maximum(V - self.hi, self.lo - V)
        if float(excess.max()) <= _BEYOND:  # no point beyond (held or not): nothing to add
            return False
        candidates = np.where(self.unheld(), excess, -np.inf)
        added = False
        while True:
            p, j = divmod(int(np.argmax(candidates)), candidates.shape[1])
            if candidates[p, j] <= _BEYOND:
                return added
            candidates[p, j] = -np.inf
            if not self.determined(p, j):
                self.active.append((p, j, 1 if V[p, j] > self.hi[p, j] else -1))
                added = True

    def settle(self, C: np.ndarray) -> None:
        """Keep the active bounds C is on (within :data:`_ON`), and add the points beyond theirs.

        A step the line search shortened leaves the bounds its QP added off them: inactive
        again (the next QP adds them back where they bind).
        """
        V = self.values(C)
        self.active = [
            (p, j, side)
            for p, j, side in self.active
            if abs(V[p, j] - (self.hi[p, j] if side > 0 else self.lo[p, j])) <= _ON
        ]
        self.activate_beyond(C)


class _Problem:
    """f, its derivatives and the rows at control points C (see :func:`newton`)."""

    def __init__(self, arm, spline: Spline, q0, q_end, vias, target, weight: float, functions: dict):
        self.arm, self.spline, self.q0, self.q_end = arm, spline, q0, q_end
        self.vias, self.target, self.w = vias, target, weight
        self.bounds: _Bounds | None = None  # the joint-limit bounds, their active rows after the via rows
        self.cost_map, self.jac_map, self.hess_map = (_Buffered(fn) for fn in functions["maps"])
        self.residual_map = _Buffered(functions["residual_jacobian"])
        n, h = spline.layout.n, spline.layout.h
        self.n, self.h = n, h
        self.B_n = np.kron(spline.B, np.eye(n))  # (q_k, q'_k, q''_k, u_k) stacked = B_n C[k : k + 4] stacked
        # the regularization's Hessian 2wh on the jerks u_k, in C[k : k + 4]: the same for every interval
        self.jerk_hessian = 2 * weight * h * self.B_n[3 * n :].T @ self.B_n[3 * n :]
        # the rows: (kind, value, via index or None); the target a position row at s = 1
        self.rows: list[tuple[str, np.ndarray, int | None]] = []
        for i, v in enumerate(vias):
            self.rows.append(("position" if v.kind == "position" else "q", v.value, i))
            if v.stop:
                self.rows += [("velocity", np.zeros(n), i), ("acceleration", np.zeros(n), i)]
        if target is not None:
            self.rows.append(("position", np.asarray(target, dtype=float), None))
        self.size = sum(3 if kind == "position" else n for kind, _, _ in self.rows)
        self.orders = [self.order(kind) for kind, _, _ in self.rows]
        self.offsets = np.cumsum([0] + [3 if kind == "position" else n for kind, _, _ in self.rows])
        self.position_rows = [r for r, (kind, _, _) in enumerate(self.rows) if kind == "position"]
        # stacked_rows' layout: the position groups' and the joint groups' rows in g, and their values
        self._joint_rows = [r for r, (kind, _, _) in enumerate(self.rows) if kind != "position"]
        self._position_index = np.array(
            [self.offsets[r] + i for r in self.position_rows for i in range(3)], dtype=int
        )
        self._joint_index = np.array(
            [self.offsets[r] + i for r in self._joint_rows for i in range(n)], dtype=int
        )
        self._position_values = np.array([self.rows[r][1] for r in self.position_rows]).reshape(-1, 3)
        self._position_groups = np.array(self.position_rows, dtype=int)  # (an index array: no list converted)
        self._joint_values = np.array([self.rows[r][1] for r in self._joint_rows]).reshape(-1, n)
        self._scatters: dict[bytes, tuple] = {}  # _scatter() by intervals
        self._kept: list[tuple] = []  # the arrays whose addresses _scatters keeps
        self._entry_factors: tuple | None = None  # _factors()
        self._free_indices: dict[bytes, dict[int, int]] = {}  # _free_index() by mask
        # the position rows' multipliers in λ (3, M): column m those of the m-th position row
        self._multiplier_index = self.offsets[self.position_rows][None, :] + np.arange(3)[:, None]
        self._bases: dict[
            bytes, tuple[np.ndarray, np.ndarray, np.ndarray]
        ] = {}  # _points()'s intervals and bases, by s
        self.eye = np.eye(n)
        self.functions = functions
        self._control_point_fk: _Buffered | None = None
        self._evaluated: tuple[bytes, float, np.ndarray] = b"", 0.0, np.zeros(0)  # cost()'s last (C, f, Y)
        M = len(self.position_rows)
        if M:  # the hand rows' FK functions mapped over them: one call each
            self.point = _Buffered(functions["point"].map(M))
            self.point_jacobian = _Buffered(functions["point_jacobian"].map(M))

    def control_point_fk(self) -> _Buffered:
        """Return the hand positions and their Jacobians at all N + 3 control points, in one call (kept)."""
        if self._control_point_fk is None:
            self._control_point_fk = _Buffered(
                self.functions["point_jacobian"].map(self.spline.layout.intervals + 3)
            )
        return self._control_point_fk

    def cost(self, C: np.ndarray) -> float:
        """Return f(C), normalized.

        Kept with C's pieces for :meth:`gradient` at the same C (the line search's accepted
        point is the next iterate: its cost and pieces are not computed again).
        """
        return self._evaluate(C)[0]

    def _evaluate(self, C: np.ndarray) -> tuple[float, np.ndarray]:
        """Return (f, the pieces Y (N, 4, n)) of C, and keep them (:meth:`cost`)."""
        Y = self.spline.pieces(C)
        hand = float(np.sum(self.cost_map(Y.reshape(len(Y), -1).T, self.h)[0]))
        f = hand + self.w * self.h * float(np.sum(Y[:, 3] ** 2))
        self._evaluated = C.tobytes(), f, Y
        return f, Y

    def gradient(self, C: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Return (f, ∇_C f (N + 3, n), the pieces Y (N, 4, n) of C); f, Y as :meth:`cost` kept them at C."""
        sp, n, h = self.spline, self.n, self.h
        key, f, Y = self._evaluated
        if key != C.tobytes():
            f, Y = self._evaluate(C)
        N = len(Y)
        grad_y = self.jac_map(Y.reshape(N, -1).T, h, np.zeros(0))[0].reshape(N, 4, n)
        grad_y[:, 3] += 2 * self.w * h * Y[:, 3]
        grad_window = np.einsum("ab,kaj->kbj", sp.B, grad_y)
        grad = np.zeros_like(C)
        for a in range(4):
            grad[a : a + N] += grad_window[:, a]
        return f, grad, Y

    def hessian_blocks(self, Y: np.ndarray) -> np.ndarray:
        """Return the Hessian of f in C as interval blocks (N, 4, n, 4, n), from the pieces Y (N, 4, n)."""
        N, n = len(Y), self.n
        out = self.hess_map(Y.reshape(N, -1).T, self.h, copy=False)[0]  # read at once: no copy
        hess_y = out.reshape(N, 4 * n, 4 * n)  # symmetric
        return (self.B_n.T @ hess_y @ self.B_n + self.jerk_hessian).reshape(N, 4, n, 4, n)

    def gauss_newton_blocks(self, Y: np.ndarray, *, damping: float = 0.0) -> np.ndarray:
        """Return the Gauss–Newton Hessian of f in C as interval blocks (N, 4, n, 4, n), from the pieces Y.

        Per interval, in y = (q_k, q'_k, q''_k, u_k): h JᵀJ (J (6, 4n): :func:`_residual_jacobian`)
        plus the regularization's 2wh on the jerks; then Bᵀ(·)B in its control points. Positive
        semi-definite per interval, and positive definite summed over them for w > 0 (the
        jerks u_k determine the variable control points: third differences from the fixed start).
        As h (J B)ᵀ(J B) + the jerks' constant term (0.08 ms for ARMAR's 49 intervals, against
        0.45 ms forming JᵀJ (4n × 4n) first and Bᵀ(·)B after). ``damping`` δ ≥ 0 scales the
        jerks' term by 1 + δ (the Levenberg–Marquardt damping of :data:`_SHORT`).
        """
        N, n = len(Y), self.n
        out = self.residual_map(Y.reshape(N, -1).T, self.h, copy=False)[0]  # read at once: no copy
        J = out.reshape(N, 4 * n, 6).transpose(0, 2, 1)
        JB = J @ self.B_n  # (N, 6, 4n): the residuals' Jacobian in C[k : k + 4]
        jerks = self.jerk_hessian if damping == 0.0 else (1.0 + damping) * self.jerk_hessian
        return (self.h * (JB.transpose(0, 2, 1) @ JB) + jerks).reshape(N, 4, n, 4, n)

    def order(self, kind: str) -> int:
        """Return the derivative order of a row kind (position and q: 0, velocity 1, acceleration 2)."""
        return {"position": 0, "q": 0, "velocity": 1, "acceleration": 2}[kind]

    def stacked_rows(self, C: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the rows' values g (m + active bounds,) and Jacobian (·, P n) in c, stacked.

        The values and Jacobian of :meth:`evaluate_rows` (``jacobian=True``), from the same
        :meth:`_points` and FK, written into one array: the line search's projections
        (:func:`_line_search`), without the per-group records. The Jacobian's entries
        D_ri b_a of every group in one scatter (:meth:`_scatter`, summed where a fixed end
        repeats a variable block, in the order :meth:`Spline.gather` adds them): 55 µs a call
        against 86 µs group by group (interleaved, seed 4 given, 6 hand rows and 5 active bounds).
        """
        g, state = self.stacked_values(C, s)
        return g, self.stacked_jacobian(state)

    def stacked_values(self, C: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, tuple]:
        """Return :meth:`stacked_rows`' g, and what :meth:`stacked_jacobian` takes for its Jacobian.

        Apart: the line search's last projection at a trial point (converged, or abandoned)
        uses the values alone (1 of its ~5 calls per trial point).
        """
        active = [] if self.bounds is None else self.bounds.active
        ks, bs, _, Q = self._points(C, s)
        g = np.empty(self.size + len(active))
        J = None
        if self.position_rows:
            P_all, J_all = self.point_jacobian(Q[self._position_groups].T)
            g[self._position_index] = (P_all.reshape(-1, 3) - self._position_values).ravel()
            J = J_all  # (M n 3,): (M, n, 3) row-major
        if self._joint_rows:
            g[self._joint_index] = (Q[self._joint_rows] - self._joint_values).ravel()
        if active:
            bounds = self.bounds
            assert bounds is not None  # active is empty without bounds
            g[self.size :] = bounds.residuals(bounds.values(C))
        return g, (ks, bs, J, len(active))

    def stacked_jacobian(self, state: tuple) -> np.ndarray:
        """Return :meth:`stacked_rows`' Jacobian from :meth:`stacked_values`' ``state``."""
        ks, bs, J_flat, held = state
        sp, n = self.spline, self.n
        index, used, unique, addresses = self._scatter(ks)
        lib = sp.lib
        if lib is not None:  # the products and sums below, one entry at a time (band_solve.c)
            A = np.empty((self.size + held, sp.P * n))
            b = np.ascontiguousarray(bs, dtype=float)
            J_address = None if J_flat is None else J_flat.ctypes.data
            lib.rows_scatter(
                self.size * sp.P * n, index.size, *addresses, J_address, b.ctypes.data, A.ctypes.data
            )
        else:
            values = []  # the Jacobian's entries, in the scatter's order
            if J_flat is not None:
                J = J_flat.reshape(-1, n, 3).transpose(0, 2, 1)  # (M, 3, n)
                values.append((J[:, :, None, :] * bs[self.position_rows][:, None, :, None]).ravel())
            if self._joint_rows:
                values.append(np.repeat(bs[self._joint_rows][:, None, :], n, axis=1).ravel())
            weights = (values[0] if len(values) == 1 else np.concatenate(values))[used]
            A = np.zeros((self.size + held, sp.P * n))
            flat = A[: self.size].reshape(-1)  # a view
            if unique:  # bincount's sums of one term: 0 + w (−0 made +0, else w)
                flat[index] = weights + 0.0
            else:  # repeated blocks (a free end): in order from 0, as bincount sums them
                np.add.at(flat, index, weights)
        if held:
            assert self.bounds is not None and len(self.bounds.active) == held  # the values' set
            A[self.size :] = self.bounds.jacobian_rows()
        return A

    def _scatter(self, ks: np.ndarray) -> tuple:
        """Return (index, used, unique, addresses): the scatter of the rows' Jacobian (m, P n).

        ``index``: the flat indices into it of the entries on variables, ``used`` their mask. The
        entries in :meth:`stacked_rows`' order: the position groups' (group, row, a, joint), then
        the joint groups' (group, joint, a) (their D = I: the diagonal alone). ``unique``:
        no index repeats (else a free end's repeated blocks sum; None where the kernel assembles:
        it does not ask). ``addresses``: of the index and of each entry's two factors
        (:meth:`_factors`), for the compiled scatter (``rows_scatter``). Kept by ks.
        """
        key = ks.tobytes()
        if key not in self._scatters:
            n, width = self.n, self.spline.P * self.n
            slots = self.spline.slots[ks]  # (G, 4)
            parts = []
            if self.position_rows:
                rows = self.offsets[self.position_rows][:, None, None, None] + np.arange(3)[:, None, None]
                blocks = slots[self.position_rows][:, None, :, None]
                index = rows * width + blocks * n + np.arange(n)  # (M, 3, 4, n)
                parts.append((index, np.broadcast_to(blocks >= 0, index.shape)))
            if self._joint_rows:
                joint = np.arange(n)[:, None]
                rows = self.offsets[self._joint_rows][:, None, None] + joint
                blocks = slots[self._joint_rows][:, None, :]
                index = rows * width + blocks * n + joint  # (groups, n, 4)
                parts.append((index, np.broadcast_to(blocks >= 0, index.shape)))
            index = np.concatenate([i.ravel() for i, _ in parts])
            used = np.concatenate([u.ravel() for _, u in parts])
            index = np.ascontiguousarray(index[used], dtype=np.int64)
            jacobian, basis = (np.ascontiguousarray(f[used]) for f in self._factors())
            self._kept.append((index, jacobian, basis))  # the arrays of the addresses, alive with the problem
            self._scatters[key] = index, used, None, tuple(a.ctypes.data for a in self._kept[-1])
        index, used, unique, addresses = self._scatters[key]
        if unique is None and self.spline.lib is None:  # (asked of NumPy's assembly alone)
            unique = bool(np.unique(index).size == index.size)
            self._scatters[key] = index, used, unique, addresses
        return self._scatters[key]

    def _factors(self) -> tuple[np.ndarray, np.ndarray]:
        """Return each entry's factors for :meth:`_scatter`'s kernel (int64, every entry: kept).

        Its flat index in the FK's Jacobian (M, n, 3), column-major as read, or −1 for a joint
        row's 1; and its basis weight's in bs (G, 4). The entries in :meth:`_scatter`'s order.
        """
        if self._entry_factors is None:
            n, parts = self.n, []
            if self.position_rows:
                shape = (len(self.position_rows), 3, 4, n)
                m, i, a, j = np.meshgrid(*(np.arange(d) for d in shape), indexing="ij")
                parts.append(((m * n + j) * 3 + i, np.array(self.position_rows)[m] * 4 + a))
            if self._joint_rows:
                g, _, a = np.meshgrid(*(np.arange(d) for d in (len(self._joint_rows), n, 4)), indexing="ij")
                parts.append((np.full(g.shape, -1), np.array(self._joint_rows)[g] * 4 + a))
            self._entry_factors = tuple(
                np.concatenate([part[side].ravel() for part in parts]).astype(np.int64) for side in (0, 1)
            )
        return self._entry_factors

    def _points(self, C: np.ndarray, s: np.ndarray) -> tuple:
        """Return (ks (G,), bs (G, 4), windows (G, 4, n), Q (G, n)) of the row groups at C, s.

        Per group its interval k, the basis b of its derivative order at its time, the
        window C[k : k + 4] and q^(order)(s) = b · window (one batched product for all groups:
        the same values to the bit as each group's b @ window; an einsum's rounding differed,
        and moved given seed 4 of the benchmark to another optimum). The intervals and bases
        are kept by s (the same at given times).
        """
        key = s.tobytes()
        if key not in self._bases:
            ks, bs = [], []
            for (_, _, i), order in zip(self.rows, self.orders, strict=True):
                k, b = self.spline.basis(1.0 if i is None else float(s[i]), order)
                ks.append(k)
                bs.append(b)
            self._bases[key] = np.array(ks), np.array(bs), np.array(ks)[:, None] + np.arange(4)
        k_all, b_all, window_rows = self._bases[key]
        windows = C[window_rows]
        return k_all, b_all, windows, (b_all[:, None, :] @ windows)[:, 0]

    def _row_groups(self, C: np.ndarray, s: np.ndarray, lam=None) -> tuple[list[tuple], tuple]:
        """Return per row group (k, b, window, g, D, H): its values and derivatives in q at C, s.

        k the interval, b (4,) the basis of its derivative order at its time, window C[k : k + 4],
        g the row's value, D (rows, n) ∂g/∂q; with ``lam`` (m,), H (n, n) the curvature of the
        hand position weighted by its multipliers (position rows; else None). The hand
        positions of every position row in one call of the mapped FK functions. Also
        :meth:`stacked_jacobian`'s state for the rows' Jacobian (no bounds).
        """
        n = self.n
        ks, bs, windows, Q = self._points(C, s)
        hand = Q[self._position_groups].T
        P_all, J_all, H_all = np.zeros(0), np.zeros(0), None
        if self.position_rows and lam is not None:
            ell = lam[self._multiplier_index]  # (3, M)
            P_all, J_all, H_all = self.point(hand, ell)
        elif self.position_rows:
            P_all, J_all = self.point_jacobian(hand)
        out = []
        m = 0  # the position rows' index among them
        for r, (kind, value, _) in enumerate(self.rows):
            Hp = None
            if kind == "position":
                g = P_all[3 * m : 3 * m + 3] - value
                D = J_all[3 * n * m : 3 * n * (m + 1)].reshape(n, 3).T
                if H_all is not None:
                    Hp = H_all[n * n * m : n * n * (m + 1)].reshape(n, n)
                m += 1
            else:
                g, D = Q[r] - value, self.eye
            out.append((int(ks[r]), bs[r], windows[r], g, D, Hp))
        return out, (ks, bs, J_all if self.position_rows else None, 0)

    def _free_index(self, free) -> dict[int, int]:
        """Return {via index: its column among the free times} of the mask ``free`` (m,) (kept by mask)."""
        if free is None:
            return {}
        key = np.asarray(free, dtype=bool).tobytes()
        if key not in self._free_indices:
            self._free_indices[key] = {int(i): j for j, i in enumerate(np.nonzero(free)[0])}
        return self._free_indices[key]

    def evaluate_rows(self, C, s, *, jacobian: bool = False, lam=None, blocks=None, free=None):
        """Return the rows' values at control points C and times s, with their derivatives on request.

        Returns (g (m,), [_Rows per row group], (H_cs, H_ss)). With ``jacobian``, each row
        group's Jacobian in c and ∂g/∂s_v (for the ``free`` times, (m,) bool); with ``lam``
        (m,) also the curvature of λᵀg: added into ``blocks`` (interval Hessian blocks
        (N, 4, n, 4, n) in C), and H_cs (P n, m_s), H_ss (m_s, m_s) of the free times. The
        hand positions of every position row in one call of the mapped FK functions.
        """
        sp, n = self.spline, self.n
        out: list[_Rows] = []
        free_index = self._free_index(free)
        m_s = len(free_index)
        H_cs, H_ss = np.zeros((sp.P * n, m_s)), np.zeros((m_s, m_s))
        values = []
        groups, state = self._row_groups(C, s, lam)
        # every group's Jacobian in c from one scatter (the same values as Spline.gather's, group
        # by group: tests/test_trajopt_hand_newton_rows.py), each group's rows a view of it
        A_all = self.stacked_jacobian(state) if jacobian or lam is not None else None
        for r, ((_, _, i), order, (k, b, window, g, D, Hp)) in enumerate(
            zip(self.rows, self.orders, groups, strict=True)
        ):
            values.append(g)
            if A_all is None:
                continue
            jac_window = D[:, None, :] * b[None, :, None]
            A = A_all[self.offsets[r] : self.offsets[r + 1]]
            ds = np.zeros(g.size)
            j = free_index.get(i) if i is not None else None
            if j is not None:
                si = float(s[i])
                b1, b2 = sp.basis(si, order + 1)[1], sp.basis(si, order + 2)[1]
                q1 = b1 @ window
                ds = D @ q1
                if lam is not None:
                    ell_r = lam[self.offsets[r] : self.offsets[r] + g.size]
                    # ∂²(λᵀg)/∂s² and ∂²(λᵀg)/∂s∂C: the chain rule through q(s), q'(s), q''(s)
                    curv = ell_r @ D @ (b2 @ window)
                    cross = np.outer(b1, D.T @ ell_r)  # (4, n)
                    if Hp is not None:
                        curv += q1 @ Hp @ q1
                        cross += np.outer(b, Hp @ q1)
                    H_ss[j, j] += curv
                    H_cs[:, j] += sp.gather(cross.reshape(1, 4, n), k).ravel()
            if Hp is not None and blocks is not None:
                blocks[k] += np.einsum("a,ij,b->aibj", b, Hp, b)
            out.append(_Rows(g, A, ds, k, jac_window))
        if self.bounds is not None and self.bounds.active:
            extra = self.bounds.rows(sp, C)
            out += extra
            values += [r.g for r in extra]
        g_all = np.concatenate(values) if values else np.zeros(0)
        return g_all, out, (H_cs, H_ss)


def _factor(
    spline: Spline, blocks, rows: list[_Rows], rho: float, *, probe: bool = False
) -> tuple[np.ndarray, float]:
    """Return (banded Cholesky factor, ρ) of H + ρ AᵀA, positive definite, or raise LinAlgError.

    H (the interval ``blocks``) when it is positive definite itself (ρ = 0); else with
    the augmented Lagrangian's term ρ AᵀA (``rows``: each row group's Jacobian on its
    interval, within the band), from the last iterate's ρ (or 10⁻⁸ ‖H‖ / ‖AᵀA‖) × 100ʲ, j < 6: the
    same Newton step (A d = −g makes ρ AᵀA d = −ρ Aᵀg, moved into the multipliers, λ = λ' − ρ g),
    and positive definite for a large enough ρ wherever the Hessian is positive definite on
    the rows' null space (a strict minimum). Failing that, LinAlgError (the caller takes a
    Gauss–Newton step). With ``probe`` (the last step was one: H is likely indefinite on the
    null space still) the largest ρ is tried first, and its failure raises at once: one
    factorization instead of seven (10–23 such steps in the benchmark's hand-position cases
    at w = 1e-4). Without it, once the first ρ fails, the ladder's largest is tried next:
    H + ρAᵀA is positive definite for every ρ above one where it is (AᵀA is semi-definite),
    so where the largest fails all fail, and the answer is the same with two factorizations
    instead of seven (each run's first step there, from the least-squares multipliers).
    """
    ab = spline.band(blocks)
    penalty: dict[int, np.ndarray] = {}  # the nonzero intervals of AᵀA's blocks
    for r in rows:
        if r.k not in penalty:
            penalty[r.k] = np.zeros(blocks.shape[1:])
        penalty[r.k] += np.einsum("rai,rbj->aibj", r.window, r.window)
    ab_penalty = spline.sparse_band(penalty)
    scale = float(np.max(np.abs(ab[0])))
    smallest = 1e-8 * scale / max(float(np.max(np.abs(ab_penalty[0]))), 1e-300)
    if probe:
        _cholesky(ab + smallest * 100.0**5 * ab_penalty)
    ladder = [(rho or smallest) * 100.0**j for j in range(6)]
    first = 0.0 if rho == 0.0 else ladder.pop(0)  # the last step's ρ (or none) first
    with contextlib.suppress(LinAlgError):
        return _cholesky(ab + first * ab_penalty), first
    if not probe:  # the largest next (the probe's ρ where ρ was 0): its failure raises
        _cholesky(ab + ladder[-1] * ab_penalty)
    for value in ladder:
        with contextlib.suppress(LinAlgError):
            return _cholesky(ab + value * ab_penalty), value
    raise LinAlgError("the Hessian is indefinite on the rows' null space")


def newton(
    arm,
    layout: Layout,
    q0: np.ndarray,
    vias: tuple[Via, ...],
    s0: np.ndarray,
    x0: np.ndarray,
    *,
    weight: float,
    target: np.ndarray | None = None,
    q_goal: np.ndarray | None = None,
    free: np.ndarray | None = None,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict | None:
    """Solve the hand cost through ``vias`` by Newton's method on the KKT system (module docstring).

    Parameters
    ----------
    arm : Arm
    layout : Layout
        The transcription (n joints, K knots).
    q0 : array (n,)
        The start [rad], at rest.
    vias : tuple of Via
        Hand positions and configurations with tolerance 0 (equalities), with or without stop.
    s0 : array (m,)
        The via points' normalized times (the start of the free ones).
    x0 : array
        Normalized knot variables to start from (e.g. the joint-cost optimum), satisfying
        the dynamics and the rest conditions.
    weight : float
        w [m²/rad²] of the joint regularization.
    target, q_goal : array (3,) or (n,)
        The hand position at the end, or the end configuration (exactly one).
    free : array of bool (m,), optional
        Which via times are variables.
    bounds : (array (3N + 1, n), array (3N + 1, n)), optional
        The whole NLP's bounds lo ≤ b ≤ hi [rad] on the Bézier points b of the motion
        (:class:`_Bounds`: per interval its knot, P1, P2; then the last knot), held as an
        active set: each step's QP holds its working bounds as equality rows
        (:func:`_qp_step`), and at a stationary point of the run's set a bound whose
        multiplier has the wrong sign is dropped. The start must be within them.

    Returns
    -------
    dict or None
        {"x": normalized knot variables, "s": times (m,), "f": normalized cost, "lam": the
        rows' multipliers (via rows in order, then the target's), "iterations", "time" [s]
        of the run, "build_time" [s] of its functions (0 once built in the process),
        "kkt_residual": ‖∇f + Aᵀλ‖∞ / max(1, ‖∇f‖∞) in the variables (the whole NLP's
        stationarity with its dynamics multipliers eliminated, the active bounds' rows
        included), "rows": the largest row residual [m, rad], "active": the active bounds
        [(point, joint, side)], "bound_multipliers": theirs (side × λ ≥ 0)}; None when it
        does not converge within :data:`MAX_ITER` steps,
        it takes more than :data:`MAX_GAUSS_NEWTON` Gauss–Newton steps, a free time
        leaves its gaps, or the compiled derivatives are unavailable.

    Notes
    -----
    The run's dense algebra (Schur complements of ~20–60 rows, 329 columns at 50 knots) is
    too small for BLAS threads: it runs with one (:func:`planner._threads.one_blas_thread`; with two on the
    2-core benchmark machine under load, its CPU time was ~4× larger, the waiting thread
    spinning).
    """
    with one_blas_thread():
        return _newton(arm, layout, q0, vias, s0, x0, weight, target, q_goal, free, bounds)


def _newton(arm, layout, q0, vias, s0, x0, weight, target, q_goal, free, bounds) -> dict | None:
    """:func:`newton`'s run (its arguments in order)."""
    start = time.perf_counter()
    functions = _functions(arm, layout.intervals)
    if functions is None:
        return None
    built = time.perf_counter()
    spline = Spline(layout, end_free=q_goal is None)
    pb = _Problem(arm, spline, q0, q_goal, vias, target, weight, functions)
    free = np.zeros(len(vias), dtype=bool) if free is None else np.asarray(free, dtype=bool)
    free_idx = np.nonzero(free)[0]
    m_s = free_idx.size
    C = spline.control_points(spline.variables(spline.from_knots(x0)), q0, q_goal)
    s = np.array(s0, dtype=float)
    if bounds is not None:
        pb.bounds = _Bounds(spline, *bounds)
        if pb.bounds.activate_beyond(C):  # the start must be within them
            return None
    started = "joint cost"
    # IK-corrected trial points (:func:`_line_search`) through configurations from the start:
    # through hand positions they took fewer steps (240 against 286 on the benchmark's 12 cases
    # at w = 1e-4) but ended above the whole NLP's optimum on 2 of them; there they begin after
    # the first accepted exact step (_CORRECTED_TAIL)
    through_configurations = not any(kind == "position" for kind, _, i in pb.rows if i is not None)
    curved = through_configurations
    if not through_configurations:
        better = _hand_path_start(pb, C, s)
        if better is not None and pb.bounds is not None and pb.bounds.activate_beyond(better):
            pb.bounds.active, better = [], None  # beyond a bound: the joint-cost optimum
        if better is not None and pb.cost(better) < pb.cost(C):
            C, started = better, "hand path"
    lam: np.ndarray | None = None
    damping, short = 0.0, 0  # δ of the damped Gauss–Newton steps (_SHORT), short steps in a row
    rho, last = 0.0, np.inf  # last: the size of the last step when it was a full Newton step
    gauss_newton = 0  # Gauss–Newton steps taken
    hessian = None  # the last (factor, H_cs, H_ss) of the exact Hessian
    exact = True  # whether the last step's Hessian was the exact one
    alpha_last = 1.0  # the last step's length (of its direction)
    chord, chord_ok = False, True  # whether this step reuses the last Hessian; whether the next may
    for iteration in range(MAX_ITER + 1):
        f, grad_C, Y = pb.gradient(C)
        grad = (spline.E.T @ grad_C).ravel()
        if lam is None or last <= FINAL_STEP:  # the multipliers by least squares of ∇L = 0
            g, rows, _ = pb.evaluate_rows(C, s, jacobian=True, free=free)
            A = np.vstack([r.A for r in rows])
            A_s = _time_columns(rows, free_idx, pb)
            lam = -np.linalg.lstsq(np.hstack([A, A_s]).T, np.r_[grad, np.zeros(m_s)], rcond=None)[0]
            residual = float(np.max(np.abs(np.r_[grad + A.T @ lam, A_s.T @ lam])))
            residual /= max(1.0, float(np.max(np.abs(grad))))
            viol = float(np.abs(g).max(initial=0.0))
            wrong = _wrong_sign(pb, lam, grad)
            if last <= FINAL_STEP and residual <= KKT_TOL and viol <= ROW_TOL and wrong is not None:
                # stationary on the active set, a bound pulling the wrong way: release it
                del pb.bounds.active[wrong]  # type: ignore[union-attr]  # wrong is None without bounds
                g, rows, _ = pb.evaluate_rows(C, s, jacobian=True, free=free)
                lam = np.delete(lam, pb.size + wrong)
                last, hessian = np.inf, None
            elif last <= FINAL_STEP and residual <= KKT_TOL and viol <= ROW_TOL:
                active = [] if pb.bounds is None else list(pb.bounds.active)
                return {
                    "x": spline.knots(C),
                    "s": s,
                    "f": f,
                    "lam": lam[: pb.size],
                    "active": active,
                    "bound_multipliers": np.array([side for _, _, side in active]) * lam[pb.size :],
                    "iterations": iteration,
                    "time": time.perf_counter() - built,
                    "build_time": built - start,
                    "kkt_residual": residual,
                    "rows": viol,
                    "start": started,
                }
        if iteration == MAX_ITER:
            return None
        if pb.bounds is not None:  # the set the step's QP starts from: the bounds C is on
            pb.bounds.settle(C)
        if last <= REUSE_STEP and hessian is not None and chord_ok:
            # the last Hessian again (a chord step): after a full step this short it changed by
            # O(step), so the step still contracts the error by O(step); the rows are new
            chord = True
            g, rows, _ = pb.evaluate_rows(C, s, jacobian=True, free=free)
            factor, H_cs, H_ss = hessian
        elif not exact and alpha_last < 1.0 and gauss_newton % _EXACT_RETRY:
            # a Gauss–Newton step the line search shortened: still far from where the
            # Lagrangian is convex on the rows, so Gauss–Newton again without trying the exact
            # Hessian (its 49 interval Hessians, ~2 ms, and the factorizations): the same steps
            # on the benchmark's hand-position cases at w = 1e-4 (seeds 0–5; one more on seed 3)
            # (every _EXACT_RETRY-th Gauss–Newton step tries it again all the same)
            g, rows, (H_cs, H_ss) = pb.evaluate_rows(C, s, jacobian=True, lam=lam, free=free)
            try:
                factor = _cholesky(spline.band(pb.gauss_newton_blocks(Y, damping=damping)))
            except LinAlgError:  # as in the exact branch: declined to the whole NLP, not raised
                return None
            rho, exact, hessian = 0.0, False, None
        else:
            blocks = pb.hessian_blocks(Y)
            g, rows, (H_cs, H_ss) = pb.evaluate_rows(C, s, jacobian=True, lam=lam, blocks=blocks, free=free)
            A, A_s = np.vstack([r.A for r in rows]), _time_columns(rows, free_idx, pb)
            try:
                factor, rho = _factor(spline, blocks, rows, rho, probe=not exact)
                exact = True
            except LinAlgError:  # not yet where the Lagrangian is convex on the rows: Gauss–Newton
                try:
                    factor, rho, exact = _gauss_newton_factor(pb, Y, blocks, damping=damping), 0.0, False
                except LinAlgError:
                    return None
            if rho > 0:  # the penalty ρ‖g‖²/2 on the time rows too
                H_cs, H_ss = H_cs + rho * A.T @ A_s, H_ss + rho * A_s.T @ A_s
            hessian = (factor, H_cs, H_ss) if exact else None
        via = len(pb.rows)  # the via rows' groups (the active bounds' after them)
        A_s = _time_columns(rows[:via], free_idx, pb)
        try:
            solved = None
            if m_s:  # H⁻¹ of the via rows and of H_cs: the times' curvature, then the QP's own
                A_via = np.vstack([r.A for r in rows[:via]])
                solved = _solve(factor, A_via.T), _solve(factor, H_cs)
                H_ss = _convex_in_time(A_via, A_s, H_cs, H_ss, *solved)
            found = _qp_step(pb, C, factor, rows[:via], A_s, (H_cs, H_ss), grad, solved=solved)
        except LinAlgError:  # dependent rows (a degenerate active set): the whole NLP's interior point
            return None
        if found is None:
            return None
        d_c, d_s, lam, kkt = found
        lam[: pb.size] -= rho * g[: pb.size]  # the multipliers of the unpenalized system
        accepted = _line_search(
            pb,
            kkt,
            (C, s, f, lam),
            (d_c, d_s),
            free_idx,
            float(grad @ d_c),
            curved=curved,
            exact_ik=through_configurations,
        )
        if accepted is None:
            return None
        C, s, alpha = accepted
        curved = curved or (exact and _CORRECTED_TAIL)  # in the optimum's basin: corrected trial points
        alpha_last = alpha
        if not exact:  # Levenberg–Marquardt damping of the next Gauss–Newton steps (_SHORT)
            short = short + 1 if alpha <= _SHORT else 0
            if short >= 2:
                damping = max(_DAMPING, _DAMPING_RATE * damping)
            elif alpha >= 0.5:
                damping = damping / _DAMPING_RATE if damping / _DAMPING_RATE >= _DAMPING else 0.0
        step = max(float(np.abs(d_c).max()), float(np.abs(d_s).max(initial=0.0)))
        # a chord step that shrank the step less than tenfold: the next takes a new Hessian (the
        # benchmark's free-time case at w = 1e-4, seed 5: chord steps halving, past MAX_ITER)
        chord_ok = not chord or step <= 0.1 * last
        chord = False
        last = step if alpha == 1.0 and exact else np.inf
        gauss_newton += not exact
        if gauss_newton > MAX_GAUSS_NEWTON:  # far from a convex region: the whole NLP's interior point
            return None
    return None


def _hand_path_start(pb: _Problem, C: np.ndarray, s: np.ndarray) -> np.ndarray | None:
    """Return control points on the rows whose hand path is near the hand-space minimum jerk, or None.

    From the joint-cost optimum C (N + 3, n) at the via times s (normalized):

    1. The hand-space minimum jerk on the same knots: control points D (N + 3, 3) of a cubic
       B-spline, D_0 = D_1 = D_2 = p(q0) and D_N = D_{N+1} = D_{N+2} = the end's hand position
       (rest), through every via point's hand position (a configuration's: p(q_v); a stop:
       zero velocity and acceleration there), minimizing Σ_k ‖u_k‖² (u_k ∝ −D_k + 3D_{k+1}
       − 3D_{k+2} + D_{k+3}): one equality-constrained QP, its KKT matrix solved once for
       the 3 coordinates (:func:`_hand_spline`).
    2. Each control point by IK toward the joint-cost optimum's: C'_i = argmin ‖q − C_i‖²
       subject to p(q) = D_i (:func:`_nearest_ik`). The joint spline's hand path then
       follows D to O(h²), its self-motion the joint-cost optimum's.
    3. Projected onto the rows in the metric M of the Gauss–Newton Hessian at C' (smooth
       corrections: the Euclidean ones put kinks into the jerk): c ← c − M⁻¹Aᵀ(AM⁻¹Aᵀ)⁻¹ g,
       to :data:`_PROJECTED`.

    The benchmark's 5 hand positions at w = 1e-4 (seed 0, given times, normalized cost):
    the joint-cost optimum 14 556.6, after step 2 13 219.3, after step 3 13 089.1, the optimum
    12 992.5 (0.7 % below); from the joint-cost optimum, Newton's run went to a higher local
    optimum than IPOPT's on 4 of its 12 hand-position cases (seeds 0–5, given and free
    times), from this start to IPOPT's or a lower one on all 12 (benchmarks/trajopt.md). None
    where the IK, the projection or a factorization fails.
    """
    arm, sp = pb.arm, pb.spline
    end = pb.target if pb.target is not None else arm.position(pb.q_end)
    D = _hand_spline(pb, s, arm.position(pb.q0), np.asarray(end, dtype=float))
    if D is None:
        return None
    Q = _nearest_ik(pb, D, C)
    if Q is None:
        return None
    start = sp.control_points(sp.variables(Q), pb.q0, pb.q_end)
    try:
        metric = _cholesky(sp.band(pb.gauss_newton_blocks(sp.pieces(start))))
        for _ in range(_PROJECTIONS):
            g, rows, _ = pb.evaluate_rows(start, s, jacobian=True)
            if float(np.abs(g).max(initial=0.0)) <= _PROJECTED:
                return start
            A = np.vstack([r.A for r in rows])
            X = _solve(metric, A.T)
            c = sp.variables(start) - (X @ np.linalg.solve(A @ X, g)).reshape(sp.P, pb.n)
            start = sp.control_points(c, pb.q0, pb.q_end)
    except (LinAlgError, np.linalg.LinAlgError):
        return None
    return None


def _hand_spline(pb: _Problem, s: np.ndarray, p_start: np.ndarray, p_end: np.ndarray) -> np.ndarray | None:
    """Return the control points D (N + 3, 3) [m] of the hand-space minimum jerk (:func:`_hand_path_start`).

    The KKT system [2UᵀU Eᵀ; E 0] of min ‖U D‖² subject to E D = R (U (N, N + 3) the jerks'
    differences −1, 3, −3, 1, unscaled: the same minimizer, a better conditioned system; E
    the rest and via rows, R their hand positions, velocities or accelerations). None where
    it is singular (rows that determine no curve).
    """
    sp = pb.spline
    N = sp.layout.intervals
    size = N + 3
    U = np.zeros((N, size))
    for a, coefficient in enumerate((-1.0, 3.0, -3.0, 1.0)):
        U[np.arange(N), np.arange(N) + a] = coefficient
    E, R = [], []
    for rest in (0, 1, 2):
        E += [np.eye(size)[rest], np.eye(size)[N + rest]]
        R += [p_start, p_end]
    for (kind, value, i), order in zip(pb.rows, pb.orders, strict=True):
        if i is None:  # the target: the end's rest rows above
            continue
        k, b = sp.basis(float(s[i]), order)
        row = np.zeros(size)
        row[k : k + 4] = b
        E.append(row)
        R.append(value if kind == "position" else pb.arm.position(value) if kind == "q" else np.zeros(3))
    E_, R_ = np.array(E), np.array(R)
    m = len(E)
    K = np.block([[2.0 * U.T @ U, E_.T], [E_, np.zeros((m, m))]])
    try:
        return np.linalg.solve(K, np.vstack([np.zeros((size, 3)), R_]))[:size]
    except np.linalg.LinAlgError:
        return None


def _nearest_ik(pb: _Problem, D: np.ndarray, R: np.ndarray, iterations: int = 8) -> np.ndarray | None:
    """Return Q (N + 3, n): per point, argmin ‖q − R_i‖² subject to p(q) = D_i [m], or None.

    Gauss–Newton on the linearization at the iterate, q ← R_i + J⁺(D_i − p(q) − J (R_i − q))
    (J = ∂p/∂q at q, J⁺ = Jᵀ(JJᵀ)⁻¹: the least-norm move from R_i), from q = R_i, every point
    in one call of the mapped FK; None unless every point reaches D_i to 10⁻¹⁰ m within
    ``iterations`` (a singular J, a D_i out of reach).
    """
    points = len(D)
    fk = pb.control_point_fk()
    Q = R.copy()
    for _ in range(iterations + 1):
        P, J = fk(Q.T)
        P = P.reshape(points, 3)
        error = D - P
        if float(np.abs(error).max()) <= 1e-10:
            return Q
        J = J.reshape(points, pb.n, 3).transpose(0, 2, 1)
        rhs = error - np.einsum("kij,kj->ki", J, R - Q)
        try:
            y = np.linalg.solve(J @ J.transpose(0, 2, 1), rhs[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            return None
        Q = R + np.einsum("kji,kj->ki", J, y)
    return None


def _least_change(pb: _Problem, D: np.ndarray, R: np.ndarray) -> np.ndarray | None:
    """Return Q (N + 3, n): every point R_i moved by R_i + J⁺(D_i − p(R_i)) toward the hand position D_i [m].

    The first step of :func:`_nearest_ik` from q = R (J = ∂p/∂q at R_i, J⁺ = Jᵀ(JJᵀ)⁻¹: the
    least-norm move that reaches D_i to first order, its error O(‖D_i − p(R_i)‖²)), every point
    in one call of the mapped FK, without the iterations to 10⁻¹⁰ m: the line search's
    corrected trial points through hand positions (:data:`_CORRECTED_TAIL`), which its
    projection then puts on the via rows. None where some JJᵀ is singular.
    """
    points = len(D)
    P, J = pb.control_point_fk()(R.T)
    J = J.reshape(points, pb.n, 3).transpose(0, 2, 1)
    try:
        y = np.linalg.solve(J @ J.transpose(0, 2, 1), (D - P.reshape(points, 3))[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        return None
    return R + np.einsum("kji,kj->ki", J, y)


def _gauss_newton_factor(
    pb: _Problem, Y: np.ndarray, blocks: np.ndarray, *, damping: float = 0.0
) -> np.ndarray:
    """Return the banded Cholesky factor of (1 − μ) H + μ H_GN at pieces Y (N, 4, n): μ = ¾, else 1.

    H: the exact Hessian's interval ``blocks`` (indefinite here); the Gauss–Newton Hessian
    H_GN = Σ_k (interval k's h JᵀJ + 2wh on its jerks) (:meth:`_Problem.gauss_newton_blocks`),
    positive definite for w > 0, leaves out the hand rows' curvature λᵀ∇²p in the control
    points (the constrained Gauss–Newton step) and the residuals' (their curvature in the free
    times is kept: without it the times' steps overshoot, halved at every step in the
    benchmark's free-time case). The blend keeps what it can of the exact curvature
    (ARMAR, 5 hand positions at w = 1e-4: 15 steps against 19 with μ = 1 always; of the
    blends ¼, ½, ¾ only ¾ was ever positive definite in the benchmark's hand-position cases,
    seeds 0–2: 1–3 of 10–23 steps, so the others are not tried). H_GN with the jerks' term
    scaled by 1 + ``damping`` (:data:`_SHORT`). Raises LinAlgError where rounding leaves even
    H_GN indefinite (w ≈ 0).
    """
    gauss_newton = pb.gauss_newton_blocks(Y, damping=damping)
    with contextlib.suppress(LinAlgError):
        ab = pb.spline.band(0.25 * blocks + 0.75 * gauss_newton)
        return _cholesky(ab)
    return _cholesky(pb.spline.band(gauss_newton))


def _wrong_sign(pb: _Problem, lam: np.ndarray, grad: np.ndarray) -> int | None:
    """Return the index in the active set of the bound whose multiplier has the most wrong sign, or None.

    Wrong: side × λ < −:data:`KKT_TOL` max(1, ‖∇f‖∞) (an upper bound's λ ≥ 0, a lower one's ≤ 0).
    """
    if pb.bounds is None or not pb.bounds.active:
        return None
    signed = np.array([side for _, _, side in pb.bounds.active]) * lam[pb.size :]
    worst = int(np.argmin(signed))
    return worst if signed[worst] < -KKT_TOL * max(1.0, float(np.max(np.abs(grad)))) else None


def _qp_step(
    pb: _Problem,
    C: np.ndarray,
    factor,
    via_rows: list[_Rows],
    A_s: np.ndarray,
    H_time,
    grad: np.ndarray,
    *,
    solved=None,
):
    """Return (d_c, d_s, λ, the KKT system of its rows) of the step's QP at control points C, or None.

    The QP: minimize ½ dᵀ H d + ∇fᵀ d (H the ``factor``'s metric, H_time = (H_cs, H_ss) its
    free-time blocks) subject to the via rows' linearization A d + A_s d_s = −g and the
    joint-limit bounds lo ≤ b(C + d) ≤ hi (linear in C: exact), by the dual active-set method
    of Goldfarb and Idnani (Math. Programming 27, 1983): from the minimizer of the equality QP
    of a working set whose bound multipliers have the right sign (the bounds C is on, else
    none), the most violated bound enters; along the step that raises its multiplier t,

        H z + Aᵀr = −a,   A z = 0   (a: its row, signed as an upper bound; A the working set),

    d + t z and λ + t r stay a minimizer of the working set, until the bound holds (it joins
    the set) or a working bound's multiplier reaches 0 (it leaves, and the same bound goes on
    entering). Every such step raises the QP's dual, so no working set repeats; the run ends
    where no bound is violated by more than :data:`_BEYOND`, and the returned step is the
    working set's equality QP solved again with :class:`_Kkt` (its rows and multipliers from
    one solve, as the line search needs them). A strictly convex QP has one minimizer: the
    primal active-set method this replaces (from d = 0, each bound the step would cross added
    at its crossing) reached the same one, through 50–120 working sets in the long first steps
    of the benchmark's hand-position cases, where this takes a few more than the bounds that
    bind (:func:`_qp_step`'s test: against daqp on the dense QP). A violated bound that the
    working bounds of its joint determine (:meth:`_Bounds.determined`: its row would make the
    system singular) is left to the line search's :meth:`_Bounds.activate_beyond`.
    λ: the via rows' multipliers, then the working bounds' (the set left in ``pb.bounds.active``).
    None after :data:`_QP_ITER` changes of the set or where no step restores a bound
    (infeasible rows); LinAlgError where the rows are dependent. The step, of a convex QP with
    d = 0 feasible (the rows held by the line search), is a descent direction: ∇fᵀd ≤ −½ dᵀHd.
    ``solved``: (H⁻¹A_viaᵀ, H⁻¹H_cs) where the caller has them (:func:`_convex_in_time`'s).
    """
    spline, bounds, n = pb.spline, pb.bounds, pb.n
    A_via, g_via = np.vstack([r.A for r in via_rows]), np.concatenate([r.g for r in via_rows])
    H_cs, H_ss = H_time
    m_s, m_via = A_s.shape[1], A_via.shape[0]
    if bounds is None:
        kkt = _Kkt(factor, A_via, A_s, H_cs, H_ss, solved=solved)
        return (*kkt.step(grad, np.zeros(m_s), g_via), kkt)
    zero_s = np.zeros(m_s)
    work = _WorkingSet(pb, factor, A_via, A_s, H_time, solved=solved)
    V = bounds.values(C)  # the points at C, fixed within the QP (as H⁻¹∇f)
    y_grad = _solve(factor, grad)

    def minimizer() -> tuple:
        """Return the working set's equality QP solved: (KKT system, d_c, d_s, λ)."""
        kkt = work.system()
        return (kkt, *kkt.step(grad, zero_s, np.concatenate([g_via, bounds.residuals(V)]), y=y_grad))

    kkt, d_c, d_s, lam = minimizer()
    if _wrong_sign(pb, lam, grad) is not None:  # not a dual feasible start: the via rows alone
        work.clear()
        kkt, d_c, d_s, lam = minimizer()
    entering: tuple[int, int, int] | None = None  # the bound entering
    for _ in range(_QP_ITER):
        W = V + bounds.coefficient_matrix @ d_c.reshape(spline.P, n)  # the points at C + d
        if entering is None:  # the most violated bound (not one the working set determines)
            excess = np.where(work.unheld, np.maximum(W - bounds.hi, bounds.lo - W), -np.inf)
            while True:
                p, j = divmod(int(np.argmax(excess)), n)
                if excess[p, j] <= _BEYOND:
                    return d_c, d_s, lam, kkt
                if not bounds.determined(p, j):
                    break
                excess[p, j] = -np.inf
            entering = (p, j, 1 if W[p, j] > bounds.hi[p, j] else -1)
        p, j, side = entering
        violation = side * (W[p, j] - (bounds.hi[p, j] if side > 0 else bounds.lo[p, j]))
        row = side * bounds.jacobian(p, j, n)[0][0]
        x = side * work.solved(p, j)
        z_c, z_s, r = kkt.step(row, zero_s, np.zeros(lam.size), y=x)
        slope = float(row @ z_c)  # < 0: the entering bound's violation falls along z
        # the working bounds' multipliers (side × λ ≥ 0) along t: the first to reach 0 leaves
        signs = np.array([sd for _, _, sd in bounds.active])
        u, du = signs * lam[m_via:], signs * r[m_via:]
        ratios = np.full(du.shape, np.inf)  # max(u, 0) / −du where du < 0 (no np.errstate: ~5 µs)
        falling = du < 0.0
        ratios[falling] = np.maximum(u[falling], 0.0) / -du[falling]
        leaving = int(np.argmin(ratios)) if ratios.size else -1
        t_dual = float(ratios[leaving]) if ratios.size else np.inf
        # a bound dependent on the working set does not move along z: no primal step
        t_primal = violation / -slope if slope < -1e-12 * float(row @ x) else np.inf
        t = min(t_dual, t_primal)
        if not np.isfinite(t):  # no multiplier restores the bound: the rows and bounds conflict
            return None
        d_c, d_s, lam = d_c + t * z_c, d_s + t * z_s, lam + t * r
        if t_primal <= t_dual:  # the bound holds: it joins the set
            work.add(entering)
            entering = None
            kkt, d_c, d_s, lam = minimizer()
        else:  # a working bound's multiplier reached 0: it leaves; the same bound goes on entering
            work.remove(leaving)
            lam = np.delete(lam, m_via + leaving)
            kkt = work.system()
    return None


def _convex_in_time(
    A: np.ndarray, A_s: np.ndarray, H_cs: np.ndarray, H_ss: np.ndarray, X: np.ndarray, Xs: np.ndarray
) -> np.ndarray:
    """Return H_ss, corrected where the step's model is not convex in the free times on the rows.

    The step's model ½dᵀH d + dᵀH_cs d_s + ½d_sᵀH_ss d_s (H positive definite; X = H⁻¹Aᵀ,
    Xs = H⁻¹H_cs) on the via rows' linearization A d + A_s d_s = r, minimized over d at fixed
    d_s, has the Hessian in d_s

        R = H_ss − H_csᵀH⁻¹H_cs + Bᵀ(A H⁻¹Aᵀ)⁻¹B,   B = A_s − A H⁻¹H_cs,

    and the step's KKT system (:class:`_Kkt`'s K) has the inertia of a convex QP (m_s positive
    eigenvalues) exactly where R is positive definite. The times enter only through the rows,
    whose curvature λᵀ∇²g in s is of either sign; where R = VΛVᵀ is not positive definite its
    eigenvalues are replaced by |λ_i| (at least 1e-8 max|λ|: H_ss + V(|Λ| − Λ)Vᵀ, the
    saddle-free step in the times), so the QP's dual active set stays valid and the step
    descends. Seen on held-out free-time cases (iiwa 14, 5 hand positions, w = 1e-4): R with
    2 and 5 negative eigenvalues at the first step, where the QP found the bounds in conflict
    or the line search no decrease, and IPOPT's whole NLP then took 3–17 s. Unchanged (the same
    array) where R is positive definite, as at every step of the benchmark's free-time runs.
    Rows that are linearly dependent (A H⁻¹Aᵀ singular) are left to the QP.
    """
    B = A_s - A @ Xs
    try:
        R = H_ss - H_cs.T @ Xs + B.T @ np.linalg.solve(A @ X, B)
    except LinAlgError:
        return H_ss
    lam, V = np.linalg.eigh(0.5 * (R + R.T))
    floor = 1e-8 * float(np.max(np.abs(lam)))
    if lam[0] > floor:
        return H_ss
    return H_ss + (V * (np.maximum(np.abs(lam), floor) - lam)) @ V.T


def _line_search(
    pb: _Problem,
    kkt: _Kkt,
    point,
    direction,
    free_idx,
    slope: float,
    *,
    curved: bool = False,
    exact_ik: bool = True,
):
    """Return (C, s, α) of the accepted step from ``point`` along ``direction``, or None.

    ``point`` = (C, s, f, λ), ``direction`` = (d_c, d_s) (the QP's, :func:`_qp_step`; λ the via
    rows' multipliers, then the working bounds'), ``slope`` = ∇fᵀd_c. Feasible steps: the
    trial point C + αd; with ``curved`` (through configurations, and through hand positions
    after the first accepted exact step: :func:`_newton`) each control point then moved toward
    the hand position its linearization predicts, p(C_i) + α J_i d_i (the step's self-motion
    kept, the hand positions off the curved valley brought back): with ``exact_ik`` by the
    least-change IK (:func:`_nearest_ik`; where it fails, C + αd itself), else by its first
    step alone (:func:`_least_change`: :data:`_CORRECTED_TAIL`). The trial point is
    projected back onto the via rows by Newton's corrections within the span of H⁻¹Aᵀ that
    bring the working bounds' rows to (1 − α) r_b, their value along the linear step (the
    rows' Jacobian taken at the trial point: quadratic convergence, :data:`_PROJECTIONS` at
    most, to :data:`_PROJECTED`; abandoned, α halved, where :data:`_STALLED` corrections have
    not halved the residual), and accepted where the Lagrangian f + λᵀg of the via rows
    and the working bounds decreases (Armijo on its slope ∇fᵀd − λ_bᵀr_b, within its rounding
    at the answer, ~1e-13 of f over 49 intervals). The bounds' term counts: a working bound
    up to :data:`_ON` off its value with λ ~1e5 makes ∇fᵀd > 0 (with IK-corrected steps
    through hand positions, the benchmark's given-time seed 5: f alone then accepted only
    α = 2⁻⁹, within the rounding allowance, step after step, to the step budget). Else α is
    halved, down to 10⁻⁸. Where the IK or the corrections carry an inactive point over its
    bound, it joins the active set and the corrections continue with its row brought to its
    bound (H⁻¹ of its row added to the span): the accepted point is within every bound.
    """
    spline = pb.spline
    C, s, f, lam = point
    d_c, d_s = direction
    c_vars = spline.variables(C)
    P, n = c_vars.shape
    m = pb.size
    working = None if pb.bounds is None else list(pb.bounds.active)
    held = 0 if working is None else len(working)
    # the working bounds' residuals r_b at C (within _ON of 0) and their term in the Lagrangian
    r_b = np.zeros(0) if pb.bounds is None else pb.bounds.residuals(pb.bounds.values(C))
    lam_b = lam[m : m + held]
    merit_0 = f + float(lam_b @ r_b)
    slope -= float(lam_b @ r_b)  # along αd the bounds' rows go to (1 − α) r_b
    if curved:  # every control point's hand position and its linear change along d
        hand, J = pb.control_point_fk()(C.T)
        hand = hand.reshape(len(C), 3)
        J = J.reshape(len(C), n, 3).transpose(0, 2, 1)
        moved = np.einsum("kij,kj->ki", J, spline.control_points(d_c.reshape(P, n), np.zeros(n), np.zeros(n)))
    alpha = 1.0
    ordered = _ordered(s)  # at given times every trial point's (its times are s)
    while alpha > 1e-8:
        s_try = s.copy()
        s_try[free_idx] += alpha * d_s
        c_try = c_vars + alpha * d_c.reshape(P, n)
        if curved:  # the self-motion of αd kept, the hand positions brought to their linearization's
            D, R = hand + alpha * moved, spline.control_points(c_try, pb.q0, pb.q_end)
            Q = _nearest_ik(pb, D, R) if exact_ik else _least_change(pb, D, R)
            if Q is not None:
                c_try = spline.variables(Q)
        X = kkt.X
        if working is not None:
            pb.bounds.active = list(working)  # type: ignore[union-attr]  # working is None without bounds
        first, since = np.inf, 0  # the rows' residual at the trial point (or where bounds last joined)
        for _ in range(_PROJECTIONS if (_ordered(s_try) if free_idx.size else ordered) else 0):
            C_try = spline.control_points(c_try, pb.q0, pb.q_end)
            g_try, state = pb.stacked_values(C_try, s_try)  # the Jacobian below, where a correction follows
            carried = g_try.size - m - (0 if working is None else len(working))  # rows of bounds held here
            off = float(np.abs(g_try[:m]).max(initial=0.0))  # (the method: no np.max wrapper)
            if carried:
                off = float(np.maximum(off, np.abs(g_try[g_try.size - carried :]).max()))
            if since == _STALLED and off > max(first / 2, _DIVERGED):  # not converging: a shorter step
                break
            first, since = min(first, off), since + 1
            if off <= _PROJECTED:
                if working is not None and pb.bounds.activate_beyond(C_try):  # type: ignore[union-attr]
                    g_try, state = pb.stacked_values(C_try, s_try)
                    A_try = pb.stacked_jacobian(state)
                    new = g_try.size - X.shape[1]  # the bounds just added: one row each, last
                    added = A_try[g_try.size - new :]
                    X = np.hstack([X, _solve(kkt.factor, added.T)])
                    carried = g_try.size - m - len(working)
                    first, since = np.inf, 0
                else:
                    merit = pb.cost(C_try) + float(lam[:m] @ g_try[:m]) + float(lam_b @ g_try[m : m + held])
                    if merit <= merit_0 + 1e-4 * alpha * min(slope, 0.0) + 1e-11 * abs(f):
                        return C_try, s_try, alpha
                    break
            target = g_try.copy()  # the working bounds' rows brought to (1 − α) r_b, the others to 0
            if held:
                target[m : m + held] -= (1.0 - alpha) * r_b
            A_try = pb.stacked_jacobian(state)
            _, _, correction, info = _GESV(A_try @ X, target)
            if info != 0:  # dependent rows at the trial point: a shorter step
                break
            c_try = c_try - (X @ correction).reshape(P, n)
        alpha /= 2.0
    if working is not None:
        pb.bounds.active = working  # type: ignore[union-attr]  # working is None without bounds
    return None


class _Kkt:
    """Newton's KKT system at one iterate, factored: H (banded Cholesky), the rows A, and the free times.

    Solves  H d_c + H_cs d_s + Aᵀλ = −r_c,  H_sc d_c + H_ss d_s + A_sᵀλ = −r_s,
    A d_c + A_s d_s = −r_g  by eliminating d_c = −H⁻¹(r_c + H_cs d_s + Aᵀλ): the rest is a
    small dense system K in (d_s, λ), LU-factored once (LAPACK ``getrf``, as
    ``scipy.linalg.lu_factor``, without its wrappers' checks and warnings context; 30–330
    systems a run in the benchmark's hand-position cases), equilibrated (D K D, D = diag of
    1 / √(the rows' largest |K|): the free times' block is ~10¹³ times the rows' in the
    benchmark's free-time case); a pivot of D K D below 10⁻¹⁴ of the largest counts as
    dependent rows.
    """

    def __init__(self, factor, A, A_s, H_cs, H_ss, *, solved=None, schur=None):
        """``solved``: (H⁻¹Aᵀ, H⁻¹H_cs) and ``schur``: K where the caller has them, else computed here."""
        self.factor, self.A, self.H_cs = factor, A, H_cs
        self.m_s = A_s.shape[1]
        if solved is None:
            both = _solve(factor, np.column_stack([A.T, H_cs]))
            solved = both[:, : A.shape[0]], both[:, A.shape[0] :]
        self.X, self.Xs = solved
        K = _schur(A, A_s, H_cs, H_ss, *solved) if schur is None else schur
        lib = compiled_band_solve()
        if lib is not None:  # the same operations in C (band_solve.c: equilibrate, pivots_fit)
            K = np.ascontiguousarray(K, dtype=float)
            m = K.shape[0]
            self.scale, scaled = np.empty(m), np.empty((m, m), order="F")
            lib.equilibrate(m, K.ctypes.data, self.scale.ctypes.data, scaled.ctypes.data)
            lu, piv, _ = _GETRF(scaled, overwrite_a=1)  # info > 0: an exact zero pivot, below
            fit = bool(lib.pivots_fit(m, lu.ctypes.data))
        else:
            self.scale = 1.0 / np.sqrt(np.maximum(np.abs(K).max(axis=1, initial=0.0), 1e-300))
            lu, piv, _ = _GETRF(self.scale[:, None] * K * self.scale)
            pivots = np.abs(lu.diagonal())
            fit = not pivots.min(initial=1.0) <= 1e-14 * pivots.max(initial=1.0) and np.isfinite(lu).all()
        self.lu = lu, piv
        if not fit:
            raise LinAlgError("the rows are linearly dependent")

    def step(self, r_c, r_s, r_g, *, y=None):
        """Return (d_c, d_s, λ) for the right-hand sides (r_c, r_s, r_g); ``y``: H⁻¹r_c if known."""
        if y is None:
            y = _solve(self.factor, r_c)
        rhs = -r_g + self.A @ y
        if self.m_s:
            rhs = np.concatenate([-r_s + self.H_cs.T @ y, rhs])
        sol = self.scale * _GETRS(*self.lu, self.scale * rhs)[0]
        d_s, lam = sol[: self.m_s], sol[self.m_s :]
        d_c = -(y + self.Xs @ d_s + self.X @ lam)
        return d_c, d_s, lam


def _schur(A, A_s, H_cs, H_ss, X, Xs) -> np.ndarray:
    """Return :class:`_Kkt`'s K = [[H_ss − H_csᵀXs, A_sᵀ − H_csᵀX], [·ᵀ, −A X]] (X = H⁻¹Aᵀ, Xs = H⁻¹H_cs)."""
    if not A_s.shape[1]:
        return -A @ X
    K12 = A_s.T - H_cs.T @ X
    return np.block([[H_ss - H_cs.T @ Xs, K12], [K12.T, -A @ X]])


class _WorkingSet:
    """The step QP's working set (:func:`_qp_step`): its rows, their H⁻¹ and :class:`_Kkt`'s K, kept.

    Rows A: the via rows, then the bounds of ``pb.bounds.active`` in its order; X = H⁻¹Aᵀ; K
    (free times first, :func:`_schur`). A bound joining (row a, x = H⁻¹a; its A_s row 0)
    borders K with one row and column, k = (−H_csᵀx, −A x) with −aᵀx on the diagonal; one
    leaving takes its row and column out. Before, A, X and K = −A X were assembled again at
    every change (30–290 changes a run in the benchmark's hand-position cases): now the
    products with one row (the QPs of given seed 4's 40 steps: 100 → 74 ms CPU, with the
    direct LAPACK calls of :class:`_Kkt`). H⁻¹ of each bound's row is kept by (point, joint).
    It changes ``pb.bounds.active`` with its rows, and keeps the mask of the movable points not
    held (``unheld``, as :meth:`_Bounds.unheld`) with them.
    """

    def __init__(self, pb: _Problem, factor, A_via: np.ndarray, A_s: np.ndarray, H_time, *, solved=None):
        """``solved``: (H⁻¹A_viaᵀ, H⁻¹H_cs) where the caller has them, else solved here."""
        bounds, n = pb.bounds, pb.n
        assert bounds is not None  # asked only with bounds
        self.factor, self.bounds, self.n = factor, bounds, n
        self.A_s, (self.H_cs, self.H_ss) = A_s, H_time
        self.m_s, self.m_via = A_s.shape[1], A_via.shape[0]
        held = [(p, j) for p, j, _ in bounds.active]
        # room for _ROOM more bounds, grown by add() where more join (room for every bound, 2.8 MB
        # each for ARMAR at 50 knots, was allocated anew at every step)
        size, width = min(self.m_via + len(held) + _ROOM, self.m_via + bounds.lo.size), A_via.shape[1]
        self.A, self.XT = np.empty((size, width)), np.empty((size, width))
        columns = [bounds.jacobian(p, j, n)[0][0] for p, j in held]
        m_vs = self.m_via + self.m_s
        if solved is None:
            both = _solve(factor, np.column_stack([A_via.T, self.H_cs, *columns]))
            solved, Xb = (both[:, : self.m_via], both[:, self.m_via : m_vs]), both[:, m_vs:]
        else:  # (_solve treats each column alone: the same bits as one solve of them all)
            Xb = _solve(factor, np.column_stack(columns)) if columns else np.zeros((width, 0))
        X, self.Xs = solved
        self._solved = {key: Xb[:, i] for i, key in enumerate(held)}
        self.m = self.m_via + len(held)
        self.A[: self.m_via], self.XT[: self.m_via] = A_via, X.T
        for i, key in enumerate(held, start=self.m_via):
            self.A[i], self.XT[i] = bounds.jacobian(*key, n)[0][0], self._solved[key]
        A_all_s = np.vstack([A_s, np.zeros((len(held), self.m_s))])
        self.K = _schur(self.A[: self.m], A_all_s, self.H_cs, self.H_ss, self.XT[: self.m].T, self.Xs)
        self.unheld = bounds.unheld()

    def solved(self, p: int, j: int) -> np.ndarray:
        """Return H⁻¹ of bound (p, j)'s row (kept)."""
        if (p, j) not in self._solved:
            row = self.bounds.jacobian(p, j, self.n)[0][0]
            self._solved[p, j] = _solve(self.factor, row)
        return self._solved[p, j]

    def add(self, bound: tuple[int, int, int]) -> None:
        """Append ``bound`` (point, joint, side) to the active set, and its row."""
        p, j, _ = bound
        self.bounds.active.append(bound)
        self.unheld[p, j] = False
        m, x = self.m, self.solved(p, j)
        if m == len(self.A):  # full: twice the room
            self.A, self.XT = (np.vstack([M, np.empty_like(M)]) for M in (self.A, self.XT))
        self.A[m], self.XT[m] = self.bounds.jacobian(p, j, self.n)[0][0], x
        self.m = m + 1
        column = -(self.A[: m + 1] @ x)
        if self.m_s:
            column = np.concatenate([-(self.H_cs.T @ x), column])
        size = column.size
        K = np.empty((size, size))
        K[:-1, :-1], K[:-1, -1], K[-1] = self.K, column[:-1], column
        self.K = K

    def remove(self, i: int) -> None:
        """Take the working bound of index i out of the active set, and its row."""
        p, j, _ = self.bounds.active.pop(i)
        self.unheld[p, j] = True
        row, m = self.m_via + i, self.m
        self.A[row : m - 1], self.XT[row : m - 1] = self.A[row + 1 : m], self.XT[row + 1 : m]
        self.m = m - 1
        old, r = self.K, self.m_s + row  # K without row and column r: its four blocks around them
        K = np.empty((old.shape[0] - 1, old.shape[1] - 1))
        K[:r, :r], K[:r, r:], K[r:, :r], K[r:, r:] = (
            old[:r, :r],
            old[:r, r + 1 :],
            old[r + 1 :, :r],
            old[r + 1 :, r + 1 :],
        )
        self.K = K

    def clear(self) -> None:
        """Empty the active set: the via rows alone."""
        for p, j, _ in self.bounds.active:
            self.unheld[p, j] = True
        self.bounds.active = []
        self.m = self.m_via
        self.K = self.K[: self.m_s + self.m_via, : self.m_s + self.m_via]

    def system(self) -> _Kkt:
        """Return the working set's KKT system, factored."""
        A, X = self.A[: self.m], self.XT[: self.m].T
        return _Kkt(self.factor, A, self.A_s, self.H_cs, self.H_ss, solved=(X, self.Xs), schur=self.K)


def _ordered(s: np.ndarray) -> bool:
    """Whether the normalized times keep :data:`~planner.trajopt.via.MIN_GAP` from each other and the ends.

    The gaps as ``np.diff`` of (0, s, 1) computes them, in Python (a few times: ~1 µs against ~6
    with the arrays); a NaN gap is not ordered.
    """
    previous = 0.0
    for time_ in (*s.tolist(), 1.0):
        if not time_ - previous >= MIN_GAP:
            return False
        previous = time_
    return True


def _time_columns(rows, free_idx, pb) -> np.ndarray:
    """Return ∂g/∂s (rows, free times): each row group's derivative in its own via point's time."""
    total = sum(r.g.size for r in rows)
    out = np.zeros((total, free_idx.size))
    col = {int(i): j for j, i in enumerate(free_idx)}
    offset = 0
    for (_, _, i), r in zip(pb.rows, rows[: len(pb.rows)], strict=True):
        if i is not None and int(i) in col:
            out[offset : offset + r.g.size, col[int(i)]] = r.ds
        offset += r.g.size
    return out
