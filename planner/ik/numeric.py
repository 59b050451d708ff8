"""Numeric inverse kinematics for any :class:`~planner.robots.Arm`, within the joint limits.

Hersch & Billard, eq. 5: of the configurations that reach the target, take the one
nearest to a reference configuration q0,

    q* = argmin_q ½‖q − q0‖²   subject to   K(q) = target,   lower ≤ q ≤ upper,

with K the hand position (target (3,), metres) or the hand pose (target (4, 4)). Two
phases (:mod:`planner.ik.numeric_lm`, compiled C with a NumPy reference):

1. **reach** — Levenberg–Marquardt with the damping λ = μ·½‖e‖² + λ̄ (Chan's E·I, with
   Sugihara's floor λ̄), each step the exact minimizer of the damped least-squares model
   within the joint limits (a box-constrained step, so every iterate is within the limits),
   run while it makes progress (‖e‖ halves at least every ``max_iter`` iterations); from q0
   clipped into the limits, then, only when that start fails, from random in-limit
   configurations (seeded), and only when all fail, the same starts with 5× the patience.
   A start whose bounded search stalls is also searched without the limits, the result
   shifted by multiples of 2π into them, nearest to the start (for an arm whose joints are all revolute with
   ranges of at least 2π, where every solution wraps into the limits, that search comes
   first);
2. **nearest** (optional, ``nearest=True``) — a descent along the solutions toward q0:
   each step is the linearized eq. 5 over the joints not held at a limit with a secant
   (Barzilai–Borwein) estimate β of the curvature along the solutions,
   δ = argmin (q − q0)ᵀδ + ½β‖δ‖² s.t. J δ = e, clipped into the limits and a trust
   radius, followed by Gauss–Newton restoration onto K(q) = target; a step is kept when
   the restored point is a solution nearer to q0. It stops at a KKT point of eq. 5.

With the compiled kernels, all the starts of both rounds and the nearest phase run in C
(one call when the first start succeeds); the restart points are the same seeded draws.

The error e is the position error p_target − p(q) (m), followed for a pose target by
the rotation error log₃(R_target R(q)ᵀ) (rad, base frame), matching the Jacobian rows
of :meth:`Arm.jacobian` (linear, then angular, base-frame aligned). Every answer is
checked with Pinocchio's forward kinematics before it is returned.

A failed search is diagnosed only with a proof: :class:`~planner.errors.Unreachable` when
the target position lies farther from the first joint than the sum of the link lengths
(:func:`_reach_bound`, before any search), farther from the shoulder than the arm's proved
reach ball (:func:`_beyond_reach`), or when a branch-and-bound over the joint limits excludes
the target (:func:`_certified_unreachable`); otherwise :class:`~planner.errors.NotConverged`
(e.g. a stall near a singularity, which proves nothing).

For a pose target on an arm with a closed form (ARMAR-, Panda- or SRS-like, recognized by
:func:`planner.ik.analytic` from its joint axes and placements) the exact global nearest
solution of that solver is used, unless ``closed_form=False``. The closed form's
:class:`~planner.errors.Unreachable` is passed on as it is only when it carries a proof
(``proved = True``: e.g. :class:`~planner.ik.SrsIK`'s reach test with its margin); any other
(a verdict on the joint limits, or from the ideal arm of an arm only near its structure) is
checked by the numeric search from q0 and up to 8 random starts, and stands only when that
finds no solution.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from planner._checks import (
    MAX_ITERATIONS,
    MAX_MAGNITUDE,
    MAX_RESTARTS,
    MAX_SEED,
    MIN_TOL,
    as_target,
    check_count,
    check_flag,
    check_positive,
)
from planner.errors import NotConverged, SolverError, Unreachable
from planner.ik import numeric_lm

__all__ = ["solve_numeric"]

_SLOW_ROUND = 5  # patience factor of the second round of starts, run only when the first fails
_NEAREST_ITER = 200  # most steps of the nearest phase (it stops at a KKT point)
_CERTIFY_BUDGET = 200_000  # configurations the branch-and-bound certificate may evaluate
_UNPROVED_RESTARTS = 8  # random starts that check a closed form's Unreachable without a proof


class _Problem:
    """The target and the arm of one solve_numeric call (position (3,) or pose (4, 4))."""

    def __init__(self, arm, target: np.ndarray):
        self.arm = arm
        self.pose = target.shape == (4, 4)
        self.p_target = target[:3, 3] if self.pose else target
        self.R_target = target[:3, :3] if self.pose else None
        self._goal = pin.SE3(target[:3, :3].copy(), target[:3, 3].copy()) if self.pose else None

    def error(self, q: np.ndarray) -> float:
        """‖e(q)‖ through Pinocchio's forward kinematics (m and rad).

        ‖e‖² = ‖p* − p(q)‖² + θ², θ the angle of R* R(q)ᵀ, computed as that of the similar
        matrix R(q)ᵀ R* from M(q)⁻¹ M* = (R(q)ᵀ R*, R(q)ᵀ (p* − p(q))) (the same norms).
        """
        arm = self.arm
        pin.forwardKinematics(arm._model, arm.data, q)
        M = pin.updateFramePlacement(arm._model, arm.data, arm.frame_id)
        if self._goal is None:
            return math.dist(self.p_target.tolist(), M.translation.tolist())
        D = M.actInv(self._goal)
        return math.hypot(*D.translation.tolist(), *pin.log3(D.rotation).tolist())


def _reach_bound(arm) -> tuple[np.ndarray, float]:
    """Centre o (3,) and radius r [m] of a ball holding every in-limit hand position.

    o is the origin of the first joint (fixed by its own motion), and

        ‖p(q) − o‖ ≤ r = Σ_{j>1} ‖t_j‖ + ‖t_tip‖ + Σ_{j prismatic} max(|lower_j|, |upper_j|),

    with t_j the translation of joint j's placement: each is rotated by the joints before
    it (norm-preserving), a prismatic joint adds |q_j|.
    """
    o = arm.joints[0].placement[:3, 3].copy()
    r = sum(float(np.linalg.norm(joint.placement[:3, 3])) for joint in arm.joints[1:])
    r += float(np.linalg.norm(arm.tip_placement[:3, 3]))
    r += sum(max(abs(arm.lower[j]), abs(arm.upper[j])) for j, jt in enumerate(arm.joints) if not jt.revolute)
    return o, r


def _beyond_reach(arm, p: np.ndarray, kind: str) -> str | None:
    """Return the proof that position p (3,) [m] is out of the arm's reach, or None.

    The proved ball ‖p(q) − c‖ ≤ r of every in-limit hand position about the shoulder c
    (:func:`planner.kinematics.reach.reach_bound`: the triangle inequality along the links, or
    a branch and bound over the middle joints; computed once per arm, 0.5–2.5 s), tighter than
    :func:`_reach_bound`'s sum of the link lengths: p beyond it is reached by no configuration
    within the limits. None for p within it, or an arm without the bound (a prismatic joint).
    """
    from planner.kinematics.reach import reach_bound

    bound = reach_bound(arm)
    if bound is None:
        return None
    distance = math.dist(p.tolist(), bound.centre.tolist())
    if distance <= bound.radius:
        return None
    centre = ", ".join(f"{x:.4g}" for x in bound.centre)
    return (
        f"the target {kind} is out of reach of {arm.name}: its position is {distance:.6g} m from the "
        f"shoulder [{centre}] m, farther than any configuration within the joint limits reaches "
        f"({bound.radius:.6g} m, proved by the {bound.method} bound of planner.kinematics.reach); "
        "move the target into the workspace"
    )


def _lipschitz(arm) -> tuple[np.ndarray, np.ndarray]:
    """Bound how fast each joint moves and turns the hand over the limits.

    Bounds L_p, L_R (n,) of ‖∂p/∂q_j‖ [m/rad or 1] and of the rotation speed about
    joint j over the limits: a revolute joint moves the hand at most by its distance to
    the hand, ‖u_j × (p − o_j)‖ ≤ ‖p − o_j‖ (bounded as in :func:`_reach_bound`) and turns
    it by |δq_j|; a prismatic one moves it by |δq_j| without turning it.
    """
    n = arm.n
    Lp, LR = np.ones(n), np.zeros(n)
    extent = [max(abs(arm.lower[j]), abs(arm.upper[j])) for j in range(n)]
    for j, joint in enumerate(arm.joints):
        if joint.revolute:
            rest = arm.joints[j + 1 :]
            Lp[j] = sum(float(np.linalg.norm(k.placement[:3, 3])) for k in rest)
            Lp[j] += float(np.linalg.norm(arm.tip_placement[:3, 3]))
            Lp[j] += sum(extent[j + 1 + i] for i, k in enumerate(rest) if not k.revolute)
            LR[j] = 1.0
    return Lp, LR


def _certified_unreachable(prob: _Problem, *, budget: int = _CERTIFY_BUDGET) -> bool:
    """Return True when a branch-and-bound proof shows that no in-limit q reaches the target.

    A box of the joint limits with centre c and half-widths h holds no solution when

        ‖p_target − p(c)‖ > Σ_j L_p,j h_j    or    ∠(R_target, R(c)) > Σ_j L_R,j h_j

    (mean value bounds with the constants of :func:`_lipschitz`; ∠ is the rotation angle,
    a bi-invariant metric on SO(3)). Boxes not excluded are halved along their largest
    term L_p,j h_j; the proof fails (False) when more than ``budget`` box centres would
    be evaluated.
    """
    arm = prob.arm
    Lp, LR = _lipschitz(arm)
    C = 0.5 * (arm.lower + arm.upper)[None, :]
    H = 0.5 * (arm.upper - arm.lower)[None, :]
    evaluated = 0
    while C.shape[0]:
        evaluated += C.shape[0]
        if evaluated > budget:
            return False
        T = arm.fk_batch(C)
        open_ = np.linalg.norm(T[:, :3, 3] - prob.p_target, axis=1) <= H @ Lp + 1e-9
        if prob.R_target is not None:
            cos = (np.einsum("ij,nij->n", prob.R_target, T[:, :3, :3]) - 1.0) / 2.0
            angle = np.arccos(np.clip(cos, -1.0, 1.0))
            open_ &= angle <= H @ LR + 1e-9
        C, H = C[open_], H[open_]
        if not C.shape[0]:
            break
        axis = np.argmax(H * Lp, axis=1)
        rows = np.arange(C.shape[0])
        H[rows, axis] *= 0.5
        shift = np.zeros_like(C)
        shift[rows, axis] = H[rows, axis]
        C, H = np.concatenate([C - shift, C + shift]), np.concatenate([H, H])
    return True


def _violations(arm, q: np.ndarray) -> str:
    """Describe the joints of q outside the limits, as "name = value outside [lower, upper], ..."."""
    return ", ".join(
        f"{arm.joint_names[j]} = {q[j]:.4g} outside [{arm.lower[j]:.4g}, {arm.upper[j]:.4g}]"
        for j in range(arm.n)
        if not arm.lower[j] <= q[j] <= arm.upper[j]
    )


def _verified(prob: _Problem, q: np.ndarray, tol: float) -> np.ndarray:
    """Q clipped into the limits, after checking ‖e(q)‖ ≤ tol (else SolverError)."""
    q = np.minimum(np.maximum(q, prob.arm.lower), prob.arm.upper)
    err = prob.error(q)
    if not err <= tol:
        raise SolverError(
            f"solve_numeric: internal error, the solution found has error {err:.3g} > tol {tol:.3g}",
            solver="solve_numeric",
        )
    return q


def _wrap_into_limits(arm, q: np.ndarray, revolute: np.ndarray, near: np.ndarray) -> np.ndarray:
    """Shift the revolute joints by multiples of 2π into the limits, nearest to ``near``, where possible.

    Revolute joints (mask ``revolute``): the representative q_i − 2πk nearest to near_i (the
    search's start), or, outside [lower, upper], the one a turn further into it; where neither
    is within the limits, one that is (the lowest), else the representative nearest to the
    range. (Taking the lowest in-limit one always put a UR's joint, limits ±2π, a turn below
    the start: the nearest phase then stayed near that copy, 6 rad from q0 for a 1 cm move.)
    """
    lo, hi = arm.lower, arm.upper
    turn = 2 * np.pi
    x = q - turn * np.round((q - near) / turn)
    x = np.where(x > hi, x - turn, np.where(x < lo, x + turn, x))
    y = lo + np.mod(q - lo, turn)  # in [lo, lo + 2π)
    y = np.where((y <= hi) | (y - hi <= lo - (y - turn)), y, y - turn)
    return np.where(revolute, np.where((x >= lo) & (x <= hi), x, y), q)


def _search(search, arm, q0, rng, *, tol: float, patience: int, restarts: int):
    """Phase 1 from q0, then (only when it fails) from ``restarts`` random in-limit starts.

    Returns (q, ‖e(q)‖, over): the first in-limit solution found (else the last q tried),
    the smallest error seen, and the violations of the first solution without limits
    that could not be wrapped into them ("" if none).
    """
    best_err, over = np.inf, ""
    for attempt in range(restarts + 1):
        start = q0 if attempt == 0 else rng().uniform(arm.lower, arm.upper)
        q, err = np.asarray(start), np.inf
        if not search.chain.wraps:
            q, err = search.reach(start, tol=tol, patience=patience)
        if err > tol:
            # the limits can trap the search in a local minimum of ‖e‖: search without them
            # and shift the revolute joints by 2π into the limits
            q_free, err_free = search.reach(start, tol=tol, patience=patience, free=True)
            if err_free <= tol:
                q_free = _wrap_into_limits(arm, q_free, search.chain.revolute, np.asarray(start))
                if arm.within_limits(q_free):
                    q, err = search.reach(q_free, tol=tol, patience=patience)
                elif not over:
                    over = _violations(arm, q_free)
            if err > tol and search.chain.wraps:
                q, err = search.reach(start, tol=tol, patience=patience)
        best_err = min(best_err, err)
        if err <= tol:
            return q, err, over
    return q, best_err, over


def _compiled_search(search, q0, tol: float, max_iter: int, restarts: int, seed, nearest: bool):
    """Run the two rounds of :func:`_search` and the nearest phase compiled: (q, ‖e(q)‖, over).

    The same starts as :func:`_search` (q0 clipped into the limits, then the seed's restarts
    from :func:`planner.ik.numeric_lm.restart_blocks`), each round one or two calls into C.
    """
    chain = search.chain
    q, err, over_q = q0, np.inf, None
    for patience in (max_iter, _SLOW_ROUND * max_iter):
        blocks = numeric_lm.restart_blocks(chain, seed, restarts)
        q, err, over_q = search.starts(
            q0,
            blocks,
            tol=tol,
            patience=patience,
            q_ref=q0 if nearest else None,
            nearest_iter=_NEAREST_ITER,
        )
        if err <= tol:
            break
    return q, err, "" if over_q is None else _violations(chain.arm, over_q)


def _is_rigid(v: list) -> bool:
    """Return whether the 16 entries v form a rigid transform.

    The 16 row-major entries v of a finite 4×4 matrix form a rigid transform (the
    tolerances of :func:`planner._checks.as_pose`: ‖RᵀR − I‖∞ ≤ 10⁻⁶, det R > 0, last row
    (0, 0, 0, 1) within 10⁻⁶), in scalar arithmetic (no array temporaries).
    """
    a, b, c, _, d, e, f, _, g, h, k, _, x, y, z, w = v
    gram = (  # RᵀR − I: the products of the columns (a, d, g), (b, e, h), (c, f, k)
        a * a + d * d + g * g - 1.0,
        b * b + e * e + h * h - 1.0,
        c * c + f * f + k * k - 1.0,
        a * b + d * e + g * h,
        a * c + d * f + g * k,
        b * c + e * f + h * k,
    )
    det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g)
    return det > 0 and max(map(abs, (*gram, x, y, z, w - 1.0))) <= 1e-6


def _as_target(target) -> np.ndarray:
    """Return the target as a position (3,) or a rigid pose (4, 4) [m], within ±MAX_MAGNITUDE.

    A float64 ndarray whose entries are finite, whose position is within ±MAX_MAGNITUDE
    and, for a pose, whose 16 entries form a rigid transform (:func:`_is_rigid`) is taken
    as it is (scalar checks, no array temporaries); anything else goes to the validation
    layer (:func:`planner._checks.as_target`), which converts it or raises InvalidInput
    saying what is wrong. The bound keeps every square and product of the search finite.
    """
    if type(target) is np.ndarray and target.dtype == np.float64 and target.shape in ((3,), (4, 4)):
        v = target.ravel().tolist()
        p = v if len(v) == 3 else v[3:12:4]
        # a NaN or ±inf makes the sum one; a NaN fails every comparison
        if math.isfinite(sum(v)) and sum(map(abs, p)) <= MAX_MAGNITUDE and (len(v) == 3 or _is_rigid(v)):
            return np.ascontiguousarray(target)
    return as_target(target, "target", bound=MAX_MAGNITUDE)


def _as_q0(arm, q0) -> np.ndarray:
    """Return q0 as a float array (n,) within ±MAX_MAGNITUDE (else :meth:`Arm.check_q` raises).

    A float64 ndarray (n,) whose absolute entries sum to at most MAX_MAGNITUDE (so each is
    finite and within the bound) is taken as it is; anything else goes to ``check_q``.
    """
    if type(q0) is np.ndarray and q0.dtype == np.float64 and q0.shape == (arm.n,):
        if sum(map(abs, q0.tolist())) <= MAX_MAGNITUDE:  # NaN and inf fail
            return q0
    return arm.check_q(q0, "q0")


def _as_count(value, name: str, *, min: int, cap: int) -> int:
    """Return a Python int min ≤ value ≤ cap as it is, else :func:`planner._checks.check_count`'s verdict."""
    if type(value) is int and min <= value <= cap:
        return value
    return check_count(value, name, min=min, cap=cap)


def solve_numeric(
    arm,
    target,
    q0,
    *,
    tol: float = 1e-10,
    max_iter: int = 20,
    restarts: int = 50,
    seed: int = 0,
    nearest: bool = True,
    closed_form: bool = True,
    certify: bool = True,
) -> np.ndarray:
    """Return a configuration within the joint limits reaching ``target``, (locally) nearest to q0.

    Parameters
    ----------
    arm : Arm
        Any arm (HOAP-2, ARMAR, URDF).
    target : array (3,) or (4, 4)
        Hand position [m] or hand pose (rigid 4×4 transform) in the base frame, its
        coordinates within ±MAX_MAGNITUDE = 1e6 m (:mod:`planner._checks`).
    q0 : array (n,)
        Reference configuration [rad], entries within ±1e6: the solution is the nearest to it (eq. 5 of
        Hersch & Billard) when ``nearest``; also the first starting point.
    tol : float
        Accepted error ‖e‖ (m and rad), ≥ MIN_TOL = 1e-12.
    max_iter : int
        Patience of phase 1: a start is abandoned after this many iterations without
        halving the error (at most 20 · max_iter iterations per start). When no start
        succeeds, the same starts are searched again with 5 · max_iter (slow but steady
        convergence, e.g. near a singularity). An integer 1 … MAX_ITERATIONS = 10 000.
    restarts : int
        Random in-limit starting points tried, one after the other, when the search from
        q0 fails: an integer 0 … MAX_RESTARTS = 10 000.
    seed : int
        Seed of the restart sampler (``numpy.random.default_rng(seed)``): an integer
        0 … 2⁶³ − 1.
    nearest : bool
        Run phase 2, the descent to a locally nearest solution to q0 (default). With
        False, the first in-limit solution found is returned (any solution: the fastest).
    closed_form : bool
        For a pose target on an arm with a closed form (:func:`planner.ik.analytic`: ARMAR-,
        Panda- or SRS-like, recognized by its structure), return that solver's exact global
        nearest solution (default) instead of the numeric local one.
    certify : bool
        Where no start finds a solution, try the branch-and-bound proof of unreachability
        (:func:`_certified_unreachable`, ~0.4 s on a 7-joint arm where it fails) before
        NotConverged (default). With False, NotConverged at once: for callers that discard
        the proof (a local retry from a point they already hold) or know the target
        reachable (they hold a solution), where the proof can only fail.

    Returns
    -------
    ndarray (n,)
        q with lower ≤ q ≤ upper and ‖e(q)‖ ≤ tol (checked with Pinocchio's forward
        kinematics); with ``nearest``, a KKT point of eq. 5 at least as near q0 as the
        solution phase 1 found.

    Raises
    ------
    InvalidInput
        Bad target or q0 shape, non-finite values, a non-rigid pose, a target coordinate
        or a q0 entry beyond ±1e6 (refused before any arithmetic, which it could overflow),
        bad options (a count that is not an integer in its range, a flag that is not a
        bool); the message names the argument and the rule.
    Unreachable
        Only with a proof: the target position is farther from the first joint than
        the sum of the link lengths (:func:`_reach_bound`), or, with ``certify``, farther from
        the shoulder than the arm's proved reach (:func:`_beyond_reach`), or a branch-and-bound
        over the joint limits excludes the target (:func:`_certified_unreachable`); the
        message says which, and which joints a solution without limits violates. Or the
        closed form's: passed on when it carries a proof (``proved``), else only when the
        search from q0 and up to 8 random starts finds no solution either.
    NotConverged
        No in-limit solution was found from q0 and the random restarts, and the target
        is not proved unreachable (e.g. a pose near a singularity whose search stalled).
        A :class:`~planner.errors.SolverError`, not an Unreachable.
    """
    q0 = _as_q0(arm, q0)
    target_arr = _as_target(target)
    if not (type(tol) is float and MIN_TOL <= tol < math.inf):
        tol = check_positive(tol, "tol", min=MIN_TOL)
    max_iter = _as_count(max_iter, "max_iter", min=1, cap=MAX_ITERATIONS)
    restarts = _as_count(restarts, "restarts", min=0, cap=MAX_RESTARTS)
    seed = _as_count(seed, "seed", min=0, cap=MAX_SEED)
    if nearest is not True and nearest is not False:
        nearest = check_flag(nearest, "nearest")
    if closed_form is not True and closed_form is not False:
        closed_form = check_flag(closed_form, "closed_form")
    if certify is not True and certify is not False:
        certify = check_flag(certify, "certify")

    verdict = None  # a closed form's Unreachable without a proof: stands if the search finds nothing
    if closed_form and target_arr.shape == (4, 4):
        from planner.ik.analytic import closed_form_of

        solver = closed_form_of(arm)  # ArmarIK, PandaIK, SrsIK by the arm's structure
        if solver is not None:
            try:
                return solver.nearest(target_arr, q0)
            except SolverError:  # its answer failed verification: the numeric search decides
                pass
            except Unreachable as refusal:
                if getattr(refusal, "proved", False):
                    raise
                verdict = refusal
                restarts = min(restarts, _UNPROVED_RESTARTS)

    prob = _Problem(arm, target_arr)
    kind = "pose" if prob.pose else "position"
    chain = numeric_lm.chain_of(arm)
    if chain.reach_bound is None:
        chain.reach_bound = _reach_bound(arm)
    origin, radius = chain.reach_bound
    distance = math.dist(prob.p_target, origin)
    if distance > radius * (1.0 + 1e-12):
        raise Unreachable(
            f"the target {kind} is out of reach of {arm.name}: its position is {distance:.4g} m from "
            f"the first joint, farther than any configuration reaches ({radius:.4g} m, the sum of the "
            "link lengths along the chain); move the target into the workspace"
        )
    lib = numeric_lm.compiled() if arm.n <= numeric_lm.MAX_JOINTS_COMPILED else None
    search = numeric_lm.Search(chain, target_arr, lib)
    rngs: list = []

    def rng():  # created only when a restart needs it
        if not rngs:
            rngs.append(np.random.default_rng(seed))
        return rngs[0]

    # The searches aim at half the tolerance: their error comes from the chain's own FK, the check
    # of the answer from Pinocchio's, and the nearest phase may end on its error bound, so the
    # answer keeps room for the two FKs' rounding and is never refused by its own check.
    inner = 0.5 * tol
    if lib is not None:  # both rounds and the nearest phase in C (which clips q0 into the limits)
        q, err, over = _compiled_search(search, q0, inner, max_iter, restarts, seed, nearest)
        if err <= inner:
            return _verified(prob, q, tol)
    else:
        start = np.clip(q0, arm.lower, arm.upper)
        q, err, over = _search(search, arm, start, rng, tol=inner, patience=max_iter, restarts=restarts)
        if err > inner and verdict is None:  # slow but steady convergence (near a singularity): more patience
            rngs.clear()
            patience = _SLOW_ROUND * max_iter
            q, err, over = _search(search, arm, start, rng, tol=inner, patience=patience, restarts=restarts)
        if err <= inner:
            if nearest:
                q = search.nearest(q, q0, tol=inner, max_iter=_NEAREST_ITER)
            return _verified(prob, q, tol)
    if verdict is not None:
        raise verdict
    if certify and (beyond := _beyond_reach(arm, prob.p_target, kind)) is not None:
        raise Unreachable(beyond)
    if certify and _certified_unreachable(prob):
        outside = (
            f"; without limits it is reached with {over}: the target is reachable only outside "
            "the joint limits"
            if over
            else ""
        )
        raise Unreachable(
            f"no configuration within the joint limits of {arm.name} reaches the target {kind} (a "
            "branch-and-bound bound of the hand over the joint limits excludes it)" + outside
        )
    hint = f"; a configuration without limits reaches it with {over}" if over else ""
    raise NotConverged(
        f"no configuration within the joint limits of {arm.name} reaching the target {kind} was "
        f"found from q0 and {restarts} random restarts (each stopped after "
        f"{_SLOW_ROUND * max_iter} iterations without halving the error; smallest error "
        f"{err:.3g} > {inner:.3g}, the searches' target tol / 2){hint}; the "
        "target is not proved unreachable: raise restarts or max_iter, or try another q0 or seed",
        status="iteration limit",
        solver="solve_numeric",
    )
