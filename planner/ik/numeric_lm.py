"""The iterations of :func:`planner.ik.solve_numeric`, in NumPy and in C.

A box-constrained Levenberg–Marquardt search and a null-space descent to the nearest
solution, in NumPy (the reference) and in C (``numeric_lm.c``, the same algorithm and
constants, built at first use by the system compiler and called through ctypes; the tests
hold the two together).

Notation: q (n,) joint values [rad or m] within lower ≤ q ≤ upper; the error

    e(q) = (p* − p(q), log₃(R* R(q)ᵀ))      (6,) for a pose target (m, rad),
    e(q) = p* − p(q)                        (3,) for a position target,

and J(q) the matching rows of the tip Jacobian (linear then angular, base-aligned), so that
e(q + δ) ≈ e(q) − J δ.

**Reach** (Levenberg–Marquardt with Chan's / Sugihara's damping, projected onto the
limits): each step solves the bound-constrained damped least-squares problem

    δ = argmin ½‖J δ − e‖² + ½ λ ‖δ‖²   s.t.   max(lower − q, −Δ) ≤ δ ≤ min(upper − q, Δ),
    λ = μ E + λ̄,   E = ½‖e‖²,

exactly, by a primal active set over the n box constraints started from the unconstrained
minimizer clipped into the box (:func:`box_lm_step`: each sub-problem is the augmented
least-squares system [J_F; √λ I] δ_F = [e − J_A δ_A; 0], solved by QR). A step is kept
when ‖e‖ decreases (μ ← max(μ/10, 1)), else μ ← 10 μ. The search stops at ‖e‖ ≤ tol, at a
stall (μ > 10⁸), or when ‖e‖ has not halved for ``patience`` iterations (at most
``REACH_CAP · patience`` in all).

**Nearest** (eq. 5 of Hersch & Billard, min ½‖q − q_ref‖² on the solutions): from a
solution q, the step δ = argmin dᵀδ + ½β‖δ‖² s.t. J_F δ_F = e over the joints F not held
at a limit (δ_F = −d_F/β + J_F⁺ (e + J_F d_F/β), d = q − q_ref; a joint that δ would push
out of its limits is held at the limit), clipped into a trust radius, followed by
Gauss–Newton restoration onto e = 0; a step is kept when the restored point is a solution
nearer to q_ref. β is the Barzilai–Borwein secant estimate of the distance's curvature
along the solutions (1 at the start: the projected-gradient step; for a 7-joint arm and a
pose target the solutions form a curve and β is the secant of its 1-D problem). The fixed
point, δ_F = 0, is the stationarity d_F ∈ range(J_Fᵀ) of eq. 5 (a KKT point).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import threading
import weakref

import numpy as np
import pinocchio as pin

from planner._native import compile_enabled, load_library

__all__ = ["Chain", "Search", "box_lm_step", "chain_of", "compiled", "nearest", "reach", "restart_blocks"]

MAX_STEP = 0.5  # Δ [rad or m]: largest change of one joint in one reach step
DAMPING_FLOOR = 1e-12  # λ̄ [m², rad²]: keeps the step defined at a singular solution
REACH_CAP = 20  # a reach runs at most REACH_CAP · patience iterations
MU_MAX = 1e8  # a reach whose μ exceeds this has stalled (a local minimum of ‖e‖)
TIGHT = 1e-14  # restoration target inside the nearest phase
RESTORE_STEPS = 8  # Gauss–Newton steps of one restoration
NEAREST_RADIUS = 0.5  # first trust radius of the nearest phase [rad or m]
STEP_TINY = 1e-13  # a nearest step this small is the KKT point
RESOLUTION = 2.2e-8  # √(2ε): a rejected nearest step below RESOLUTION · ‖q − q_ref‖ / √β ends it
BETA_MIN, BETA_MAX = 0.05, 20.0  # safeguards of the nearest phase's curvature estimate β
MAX_JOINTS_COMPILED = 32  # the C code's fixed array size (MAXN)

_SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "numeric_lm.c")
_FLAGS = "-O2 -fno-math-errno -fPIC -shared"
_LIBRARY: list = []  # [] before the first attempt, then [CDLL or None]


class Chain:
    """An arm's chain packed for the C code, its limits, and its Pinocchio FK for the Python path.

    ``packed`` = (n, placements (n, 16) row-major, axes (n, 3), revolute flags (n,),
    tip placement (16,)) as one float64 array; ``lower``, ``upper`` copies of the arm's
    limits (the cache is rebuilt when the arm's limits change) and ``free_lower``,
    ``free_upper`` = ∓``free`` (the bounds of a search without limits).
    """

    def __init__(self, arm, free: float = 1e3):
        self.arm = arm
        self.n = arm.n
        parts = [[float(arm.n)]]
        parts += [j.placement.ravel() for j in arm.joints]
        parts += [j.axis for j in arm.joints]
        parts += [[1.0 if j.revolute else 0.0 for j in arm.joints], arm.tip_placement.ravel()]
        self.packed = np.ascontiguousarray(np.concatenate(parts), dtype=float)
        self.revolute = np.array([j.revolute for j in arm.joints])
        self.lower = np.array(arm.lower, dtype=float)
        self.upper = np.array(arm.upper, dtype=float)
        self.limits = arm.lower.tobytes() + arm.upper.tobytes()
        # every joint revolute with a range of 2π or more: any solution wraps into the limits
        self.wraps = bool(np.all(self.revolute) and np.all(self.upper - self.lower >= 2 * np.pi - 1e-9))
        self.free_lower, self.free_upper = np.full(arm.n, -free), np.full(arm.n, free)
        names = ("packed", "lower", "upper", "free_lower", "free_upper")
        self.ptr = {name: getattr(self, name).ctypes.data for name in names}
        self.search_args = tuple(self.ptr[name] for name in names)  # the first five of nlm_search
        self._scratch = threading.local()
        # (centre, radius) of the hand's reach, set by solve_numeric
        self.reach_bound: tuple[np.ndarray, float] | None = None
        self.restarts: dict[tuple[int, int], np.ndarray] = {}  # first restart blocks (restart_blocks)

    def scratch(self) -> tuple[np.ndarray, int]:
        """Return this thread's work buffer of :meth:`Search.starts` and its address.

        19 + 4n doubles: the target pose (16, row-major), the state of nlm_search (3), then
        q, over, the first start and q_ref (n each). One per thread, its address looked up
        once (that lookup costs more than a short search); a call fills it first.
        """
        local = self._scratch
        try:
            return local.buf, local.address
        except AttributeError:
            local.buf = np.zeros(19 + 4 * self.n)
            local.address = local.buf.ctypes.data
            return local.buf, local.address

    def error_jacobian(self, q: np.ndarray, p_target, R_target) -> tuple[np.ndarray, np.ndarray]:
        """E (m,) and J (m, n) at q (m = 6 for a pose target, else 3), through Pinocchio."""
        arm = self.arm
        T = arm._fk(q)
        J = arm._jacobian(q)
        e_p = p_target - T[:3, 3]
        if R_target is None:
            return e_p, J[:3]
        return np.concatenate([e_p, pin.log3(R_target @ T[:3, :3].T)]), J


_CHAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
RESTART_BLOCK = 256  # restart points drawn per block (the first block of a seed is cached)
_RESTART_TABLES = 16  # seeds whose first block a chain keeps


def restart_blocks(chain: Chain, seed: int, restarts: int):
    """Yield the ``restarts`` random in-limit starts of ``seed`` as (k, n) arrays, k ≤ RESTART_BLOCK.

    The rows are ``numpy.random.default_rng(seed).uniform(lower, upper)`` drawn ``restarts``
    times, in order (one draw of shape (k, n) gives the same numbers as k draws of shape
    (n,)). The first block of each of the last ``_RESTART_TABLES`` (seed, count) pairs is
    kept on the chain: drawing it costs more than a successful search.
    """
    if restarts <= 0:
        return
    first = min(restarts, RESTART_BLOCK)
    key = (int(seed), first) if isinstance(seed, (int, np.integer)) else None  # other seeds: not kept
    table = chain.restarts.get(key) if key is not None else None
    rng = None
    if table is None:
        rng = np.random.default_rng(seed)
        table = rng.uniform(chain.lower, chain.upper, (first, chain.n))
        table.flags.writeable = False
        if key is not None:
            if len(chain.restarts) >= _RESTART_TABLES:  # the oldest goes (another thread may be first)
                with contextlib.suppress(StopIteration, RuntimeError):
                    chain.restarts.pop(next(iter(chain.restarts)), None)
            chain.restarts[key] = table
    yield table
    left = restarts - first
    if left > 0:
        if rng is None:
            rng = np.random.default_rng(seed)
            rng.uniform(chain.lower, chain.upper, (first, chain.n))  # the cached block's draws
        while left > 0:
            k = min(left, RESTART_BLOCK)
            yield rng.uniform(chain.lower, chain.upper, (k, chain.n))
            left -= k


def chain_of(arm) -> Chain:
    """Return the (cached) :class:`Chain` of an arm."""
    chain = _CHAINS.get(arm)
    if chain is None or chain.limits != arm.lower.tobytes() + arm.upper.tobytes():
        chain = _CHAINS[arm] = Chain(arm)
    return chain


def _damped_lstsq(JF: np.ndarray, r: np.ndarray, lam: float) -> np.ndarray:
    """Argmin ‖J_F x − r‖² + λ‖x‖², from the augmented system [J_F; √λ I] x = [r; 0]."""
    k = JF.shape[1]
    A = np.vstack([JF, np.sqrt(lam) * np.eye(k)])
    return np.linalg.lstsq(A, np.concatenate([r, np.zeros(k)]), rcond=None)[0]


def box_lm_step(J: np.ndarray, e: np.ndarray, lam: float, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """δ = argmin ½‖J δ − e‖² + ½ λ ‖δ‖² s.t. lb ≤ δ ≤ ub (lb ≤ 0 ≤ ub, λ > 0).

    Primal active set from the unconstrained minimizer clipped into the box (a feasible
    point; the clipped variables, held at their bounds, are usually the final active set):
    the free variables F move toward the minimizer with the others held at their bounds, as
    far as the box lets them (the blocking variable joins the held set); at a sub-problem
    minimizer, a held variable whose gradient g = Jᵀ(J δ − e) + λ δ points into the box
    (g < 0 at its lower bound, > 0 at its upper) is released, the most violating first.
    Finite (strictly convex objective); the result satisfies the KKT conditions of the box
    problem.

    Each round is a function of its state (the held set and δ) alone. Where a state recurs
    the rounds cycle to the end of their budget (a variable with lb = ub, which a held joint
    of :meth:`planner.ik.polish.Polisher.finish` is, released and blocked again at once: on
    NearIK's flat descents near half of the calls), and the δ the last round would leave is
    returned at once; a sub-problem met again (the same held set and held values) is not
    solved again: the same δ, bit for bit.
    """
    n = J.shape[1]
    x = _damped_lstsq(J, e, lam)
    held = (x > ub) | (x < lb)
    dq = np.clip(x, lb, ub)
    if not held.any():
        return dq
    rounds = 4 * n + 4
    states: dict[bytes, int] = {}  # the state at each round's start → that round
    history: list[np.ndarray] = []  # δ at each round's start
    solved: dict[bytes, np.ndarray] = {}  # the sub-problems' minimizers by (held set, δ held)
    for k in range(rounds):
        key = held.tobytes() + dq.tobytes()
        if key in states:  # periodic from there on: δ at the start of round `rounds`
            first = states[key]
            return history[first + (rounds - first) % (k - first)]
        states[key] = k
        history.append(dq)
        free = ~held
        target = dq.copy()
        if free.any():
            sub = held.tobytes() + dq[held].tobytes()
            if sub not in solved:
                solved[sub] = _damped_lstsq(J[:, free], e - J[:, held] @ dq[held], lam)
            target[free] = solved[sub]
        p = target - dq
        t, block = 1.0, -1
        for i in np.flatnonzero(free):
            if p[i] > 0.0 and dq[i] + p[i] > ub[i]:
                s = (ub[i] - dq[i]) / p[i]
            elif p[i] < 0.0 and dq[i] + p[i] < lb[i]:
                s = (lb[i] - dq[i]) / p[i]
            else:
                continue
            if s < t:
                t, block = s, int(i)
        if block >= 0:
            dq = dq + t * p
            dq[block] = ub[block] if p[block] > 0.0 else lb[block]
            held[block] = True
            continue
        dq = target
        g = J.T @ (J @ dq - e) + lam * dq
        worst, release = 0.0, -1
        for i in np.flatnonzero(held):
            at_upper = dq[i] >= ub[i]
            v = g[i] if at_upper else -g[i]  # > 0: moving inward decreases the objective
            if v > worst:
                worst, release = v, int(i)
        if release < 0:
            break
        held[release] = False
    return dq


def reach(chain: Chain, q, p_t, R_t, lower, upper, *, tol: float, patience: int) -> tuple[np.ndarray, float]:
    """Box-constrained LM from q within [lower, upper]; returns (q, ‖e(q)‖)."""
    q = np.clip(np.asarray(q, dtype=float), lower, upper)
    e, J = chain.error_jacobian(q, p_t, R_t)
    err = float(np.linalg.norm(e))
    mu = 1.0
    milestone, last_progress = err, 0
    for it in range(1, REACH_CAP * patience + 1):
        if err <= tol or it - last_progress > patience:
            break
        lam = mu * 0.5 * err * err + DAMPING_FLOOR
        lb = np.maximum(lower - q, -MAX_STEP)
        ub = np.minimum(upper - q, MAX_STEP)
        dq = box_lm_step(J, e, lam, lb, ub)
        q_new = np.clip(q + dq, lower, upper)
        e_new, J_new = chain.error_jacobian(q_new, p_t, R_t)
        err_new = float(np.linalg.norm(e_new))
        if err_new < err:
            q, e, J, err = q_new, e_new, J_new, err_new
            mu = max(0.1 * mu, 1.0)
            if err <= 0.5 * milestone:
                milestone, last_progress = err, it
        else:
            mu *= 10.0
            if mu > MU_MAX or float(np.max(np.abs(dq))) < 1e-15:
                break
    return q, err


def _restore(chain: Chain, q, p_t, R_t, lower, upper) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Gauss–Newton (λ = λ̄) box steps from q back onto e = 0, while ‖e‖ decreases.

    Returns (q, ‖e(q)‖, e(q), J(q)).
    """
    e, J = chain.error_jacobian(q, p_t, R_t)
    err = float(np.linalg.norm(e))
    for _ in range(RESTORE_STEPS):
        if err <= TIGHT:
            break
        dq = box_lm_step(J, e, DAMPING_FLOOR, lower - q, upper - q)
        q_new = np.clip(q + dq, lower, upper)
        e_new, J_new = chain.error_jacobian(q_new, p_t, R_t)
        err_new = float(np.linalg.norm(e_new))
        if not err_new < err:
            break
        q, e, J, err = q_new, e_new, J_new, err_new
    return q, err, e, J


def _nearest_step(J: np.ndarray, e: np.ndarray, d: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Compute the nearest step δ with the joints that would leave the box held.

    δ with δ_F = argmin ½‖δ_F + d_F‖² s.t. J_F δ_F = e − J_H δ_H (damped least squares)
    and the joints H held at the end of their box lb ≤ δ ≤ ub: a joint whose δ would leave
    the box joins H (a round at a time, at most n rounds).
    """
    n = d.shape[0]
    held = np.zeros(n, dtype=bool)
    dq = np.zeros(n)
    for _ in range(n):
        free = ~held
        if free.any():
            JF = J[:, free]
            r = e - J[:, held] @ dq[held] + JF @ d[free]
            dq[free] = -d[free] + _damped_lstsq(JF, r, DAMPING_FLOOR)
        leaving = free & ((dq < lb) | (dq > ub))
        if not leaving.any():
            break
        dq = np.clip(dq, lb, ub)
        held |= leaving
    return dq


def _projected(J: np.ndarray, d: np.ndarray) -> np.ndarray:
    """P d = d − J⁺ J d (n,): d projected onto the null space of J (the tangent of the solutions)."""
    return d - _damped_lstsq(J, J @ d, DAMPING_FLOOR)


def _curvature(s: np.ndarray, y: np.ndarray) -> float:
    """β = sᵀy / sᵀs, within [BETA_MIN, BETA_MAX]; 1 when sᵀy ≤ 0 (no positive curvature seen)."""
    sy = float(s @ y)
    return min(max(sy / float(s @ s), BETA_MIN), BETA_MAX) if sy > 0.0 else 1.0


def nearest(chain: Chain, q, q_ref, p_t, R_t, lower, upper, *, tol: float, max_iter: int) -> np.ndarray:
    """Descend from a solution q toward q_ref along the solutions.

    Descent from a solution q (‖e(q)‖ ≤ tol) toward q_ref along the solutions; returns a
    solution at least as near q_ref (a KKT point of eq. 5 when it converges). Each step
    solves the model min dᵀδ + ½β‖δ‖² s.t. J_F δ_F = e (:func:`_nearest_step` with d/β),
    β the Barzilai–Borwein estimate sᵀy / sᵀs of the distance's curvature along the
    solutions from the last kept step s and the change y of the projected gradient P d
    (:func:`_projected`, :func:`_curvature`); β = 1 is the projected-gradient step. It stops
    at a step shorter than ``STEP_TINY``, or at a rejected step δ with
    ‖δ‖ < ``RESOLUTION`` · ‖q − q_ref‖ / √β: the model predicts a change of the distance of
    ≈ β‖δ‖² / (2‖q − q_ref‖), below its rounding ε‖q − q_ref‖ there (RESOLUTION = √(2ε)), so
    such a step cannot be accepted whatever its radius (q is the KKT point to rounding).
    """
    q_r, err_r, e_r, J_r = _restore(chain, q, p_t, R_t, lower, upper)
    if err_r <= tol:
        q, e, J = q_r, e_r, J_r
    else:
        e, J = chain.error_jacobian(q, p_t, R_t)
    radius, beta = NEAREST_RADIUS, 1.0
    dist = float(np.linalg.norm(q - q_ref))
    g = _projected(J, q - q_ref)
    for _ in range(max_iter):
        dq = _nearest_step(J, e, (q - q_ref) / beta, lower - q, upper - q)
        step = float(np.max(np.abs(dq)))
        if step < STEP_TINY:
            break
        length = float(np.linalg.norm(dq))
        dq = np.clip(dq, -radius, radius)
        q_new, err_new, e_new, J_new = _restore(chain, q + dq, p_t, R_t, lower, upper)
        dist_new = float(np.linalg.norm(q_new - q_ref))
        if err_new <= tol and dist_new < dist:
            g_new = _projected(J_new, q_new - q_ref)
            beta = _curvature(q_new - q, g_new - g)
            q, e, J, g, dist = q_new, e_new, J_new, g_new, dist_new
            radius = min(2.0 * radius, 1.0)
        else:
            if length * np.sqrt(beta) < RESOLUTION * dist:
                break
            radius = 0.25 * min(radius, step)
            if radius < 1e-12:
                break
    return q


def _library():
    if not _LIBRARY:
        lib = load_library(_SOURCE, "numeric_lm", flags=_FLAGS, what="the numeric IK (solve_numeric)")
        if lib is not None:
            ptr, i32, f64 = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
            lib.nlm_error_jacobian.argtypes = [ptr, ptr, ptr, i32, ptr, ptr]
            lib.nlm_error_jacobian.restype = None
            lib.nlm_box_step.argtypes = [i32, i32, ptr, ptr, f64, ptr, ptr, ptr]
            lib.nlm_box_step.restype = None
            lib.nlm_reach.argtypes = [ptr, ptr, ptr, ptr, i32, ptr, f64, i32, ptr]
            lib.nlm_reach.restype = f64
            lib.nlm_nearest.argtypes = [ptr, ptr, ptr, ptr, i32, ptr, ptr, f64, i32, ptr]
            lib.nlm_nearest.restype = None
            lib.nlm_search.argtypes = [
                ptr,
                ptr,
                ptr,
                ptr,
                ptr,
                ptr,
                i32,
                ptr,
                ptr,
                i32,
                f64,
                i32,
                i32,
                ptr,
                i32,
            ]
            lib.nlm_search.argtypes += [ptr, ptr, ptr]
            lib.nlm_search.restype = i32
        _LIBRARY.append(lib)
    return _LIBRARY[0]


def compiled():
    """Return the compiled kernels (ctypes.CDLL), or None.

    None: no compiler, a failed build, or PLANNER_COMPILE=0.
    """
    return _library() if compile_enabled() else None


class Search:
    """Reach and nearest for one target on one chain, compiled or in Python.

    Reach and nearest for one target on one chain, compiled (``lib``) or in Python (None),
    within the arm's limits (``free=False``) or the chain's free bounds (``free=True``).

    ``target`` is a position (3,) or a C-contiguous float64 pose (4, 4); ``evals`` counts
    the FK/Jacobian evaluations of the compiled calls.
    """

    def __init__(self, chain: Chain, target: np.ndarray, lib=None):
        self.chain, self.lib = chain, lib
        self.pose = target.shape == (4, 4)
        self.p_t = target[:3, 3] if self.pose else target
        self.R_t = target[:3, :3] if self.pose else None
        if self.pose:
            T = target.ravel().copy()
        else:
            T = np.zeros(16)
            T[0] = T[5] = T[10] = T[15] = 1.0
            T[3], T[7], T[11] = target
        self._target = T  # the target pose, row-major (16,)
        self._state = np.zeros(3)  # FK/Jacobian evaluations, smallest error, "over" flag (nlm_search)
        self._addresses: tuple[int, int] | None = None

    @property
    def _ptr(self) -> tuple[int, int]:
        """The addresses of the target pose and of the state, for the calls outside :meth:`starts`."""
        if self._addresses is None:
            self._addresses = (self._target.ctypes.data, self._state.ctypes.data)
        return self._addresses

    @property
    def evals(self) -> int:
        """Count the FK/Jacobian evaluations of the compiled calls so far."""
        return int(self._state[0])

    def _bounds(self, free: bool):
        c = self.chain
        if free:
            return c.free_lower, c.free_upper, c.ptr["free_lower"], c.ptr["free_upper"]
        return c.lower, c.upper, c.ptr["lower"], c.ptr["upper"]

    def reach(self, q, *, tol: float, patience: int, free: bool = False) -> tuple[np.ndarray, float]:
        """Run :func:`reach` from q: (q, ‖e(q)‖)."""
        lower, upper, lo, hi = self._bounds(free)
        if self.lib is None:
            return reach(self.chain, q, self.p_t, self.R_t, lower, upper, tol=tol, patience=patience)
        q = np.array(q, dtype=float)
        T, evals = self._ptr
        err = self.lib.nlm_reach(
            self.chain.ptr["packed"], lo, hi, T, int(self.pose), q.ctypes.data, tol, int(patience), evals
        )
        return q, float(err)

    def nearest(self, q, q_ref, *, tol: float, max_iter: int) -> np.ndarray:
        """:func:`nearest` from the solution q toward q_ref, within the arm's limits."""
        lower, upper, lo, hi = self._bounds(False)
        if self.lib is None:
            return nearest(self.chain, q, q_ref, self.p_t, self.R_t, lower, upper, tol=tol, max_iter=max_iter)
        q = np.array(q, dtype=float)
        q_ref = np.ascontiguousarray(q_ref, dtype=float)
        T, evals = self._ptr
        self.lib.nlm_nearest(
            self.chain.ptr["packed"],
            lo,
            hi,
            T,
            int(self.pose),
            q.ctypes.data,
            q_ref.ctypes.data,
            tol,
            int(max_iter),
            evals,
        )
        return q

    def starts(
        self, first: np.ndarray, blocks, *, tol: float, patience: int, q_ref=None, nearest_iter: int = 0
    ):
        """Run the starts of :func:`planner.ik.numeric._search` in C (compiled ``lib`` only).

        From ``first`` (n,) clipped into the limits, then, only when it fails, from the rows
        of each C-contiguous float64 (k, n) array of
        the iterable ``blocks`` (drawn when needed) until a start reaches the target; that
        solution then descends toward ``q_ref`` (:meth:`nearest`, ``nearest_iter`` steps)
        when one is given. Returns (q, error, over): the configuration (the last one tried
        when every start fails), the smallest error seen [m and rad], and the first
        solution without limits that does not wrap into them (None if none).
        """
        c, lib = self.chain, self.lib
        n = c.n
        buf, base = c.scratch()
        buf[:16] = self._target
        buf[16], buf[17], buf[18] = self._state[0], np.inf, 0.0
        buf[19 + 2 * n : 19 + 3 * n] = first
        ref, steps = None, 0
        if q_ref is not None and nearest_iter > 0:
            buf[19 + 3 * n :] = q_ref
            ref, steps = base + 8 * (19 + 3 * n), int(nearest_iter)
        at, state = base + 8 * 19, base + 8 * 16
        tail = (tol, int(patience), int(c.wraps), ref, steps, at, at + 8 * n, state)
        head = (*c.search_args, base, int(self.pose))
        found = lib.nlm_search(*head, at + 16 * n, None, 0, *tail)
        if found == -2:
            for block in blocks:
                address = block.__array_interface__["data"][0]
                found = lib.nlm_search(*head, None, address, block.shape[0], *tail)
                if found != -2:
                    break
        self._state[0] = buf[16]
        over = buf[19 + n : 19 + 2 * n].copy() if buf[18] else None
        return buf[19 : 19 + n].copy(), float(buf[17]), over

    def error_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """E (m,) and J (m, n) at q from the compiled chain (Python path: Pinocchio)."""
        q = np.ascontiguousarray(q, dtype=float)
        if self.lib is None:
            return self.chain.error_jacobian(q, self.p_t, self.R_t)
        m, n = (6 if self.pose else 3), self.chain.n
        e, J = np.empty(6), np.empty((6, n))
        T, _ = self._ptr
        self.lib.nlm_error_jacobian(
            self.chain.ptr["packed"], T, q.ctypes.data, int(self.pose), e.ctypes.data, J.ctypes.data
        )
        return e[:m], J[:m]


def box_lm_step_compiled(lib, J: np.ndarray, e: np.ndarray, lam: float, lb, ub) -> np.ndarray:
    """:func:`box_lm_step` in C."""
    J = np.ascontiguousarray(J, dtype=float)
    e = np.ascontiguousarray(e, dtype=float)
    lb = np.ascontiguousarray(lb, dtype=float)
    ub = np.ascontiguousarray(ub, dtype=float)
    dq = np.empty(J.shape[1])
    lib.nlm_box_step(
        J.shape[0],
        J.shape[1],
        J.ctypes.data,
        e.ctypes.data,
        lam,
        lb.ctypes.data,
        ub.ctypes.data,
        dq.ctypes.data,
    )
    return dq
