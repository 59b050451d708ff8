"""Minimum-jerk rest-to-rest motions of an arm (Flash & Hogan), by direct transcription.

    minimize   ∫₀ᵀ ‖q⃛‖² dt                     (cost="joint")
           or  ∫₀ᵀ ‖x⃛‖² dt + w ∫₀ᵀ ‖q⃛‖² dt      (cost="hand", x = p(q) the hand position)
    subject to q(0) = q0, q̇ = q̈ = 0 at t = 0 and t = T,
               q(T) = q_goal, or the hand at the target position / pose,
               through via points q(t_v) ≈ q_v or the hand at p_v / T_v (given or free t_v),
               lower ≤ q ≤ upper, |q̇| ≤ v_max, |q̈| ≤ a_max, |q⃛| ≤ j_max (when given),
               at every time t ∈ [0, T], not only at the knots.

See :mod:`planner.trajopt.transcription` (triple integrator, exact between knots),
:mod:`planner.trajopt.via` (via points and the search of free times),
:mod:`planner.trajopt.qp` (the joint cost as a QP) and :mod:`planner.trajopt.nlp`
(IPOPT). With inactive bounds the joint optimum is the quintic
q0 + Δq (10s³ − 15s⁴ + 6s⁵), of cost 720 ‖Δq‖² / T⁵ (Flash & Hogan 1985).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planner._checks import (
    MAX_DT,
    MAX_DURATION,
    MAX_JERK,
    MAX_KNOTS,
    MAX_MAGNITUDE,
    MAX_RATE,
    MAX_WEIGHT,
    MIN_DT,
    MIN_DURATION,
    MIN_WEIGHT,
    as_matrix,
    as_rates,
    as_target,
    check_choice,
    check_count,
    check_instance,
    check_positive,
    check_samples,
)
from planner.errors import (
    InfeasibleProblem,
    InvalidInput,
    NotConverged,
    PlannerError,
    SolverError,
    Unreachable,
)
from planner.results import OptimumInfo
from planner.robots.arm import Arm
from planner.trajectory import Trajectory
from planner.trajopt.hand_newton import MIN_WEIGHT as NEWTON_MIN_WEIGHT
from planner.trajopt.hand_newton import ROW_TOL as NEWTON_ROW_TOL
from planner.trajopt.hand_newton import newton
from planner.trajopt.nlp import HandNLP, hand_nlp, interval_excess, velocity_excess, via_layout
from planner.trajopt.qp import qp_solvers, solve_joint_qp
from planner.trajopt.reduced import ReducedCost, reduced_nlp, time_hessian
from planner.trajopt.transcription import (
    LIMIT_MARGIN,
    RATE_MARGIN,
    Layout,
    Solution,
    bezier_bounds,
    bounds,
    checked_limits,
    quintic_guess,
    resample_guess,
    velocity_midpoints,
)
from planner.trajopt.via import (
    MIN_GAP,
    VIA_SLACK,
    Via,
    aimed,
    checked_vias,
    locate,
    search,
    spread_times,
    weights,
)

__all__ = ["min_jerk", "solve"]

_COSTS = ("hand", "joint")
#: The initial guess's share of v_max above which the velocity midpoint rows are imposed from
#: the start (measured on the warm ARMAR hand-cost solve, benchmarks/trajopt.py: with an
#: inactive v_max the rows cost an IPOPT iteration, with an active one solving without them
#: and re-solving doubles the iterations).
_NEAR_BOUND = 0.9


def _rates(value, n: int, name: str, *, cap: float = MAX_RATE):
    """None, or a per-joint rate limit (n,) in [MIN_RATE, cap]."""
    return None if value is None else as_rates(value, n, name, max=cap)


def _duration(value) -> float:
    return check_positive(value, "duration [s]", min=MIN_DURATION, max=MAX_DURATION)


def _checked_seed(seed, n: int):
    """Check a seed: None, or a Trajectory of n joints and ≥ 2 samples.

    Of duration in [MIN_DURATION,
    MAX_DURATION] and values within ±MAX_MAGNITUDE (so that its stretch onto the knots,
    q' = T q̇ and q'' = T² q̈, stays finite).
    """
    if seed is None:
        return None
    check_instance(seed, "seed", Trajectory, "a planner.Trajectory or None")
    if seed.n != n or len(seed) < 2:
        raise InvalidInput(f"seed must have {n} joints and at least two samples, got {seed!r}")
    check_positive(seed.duration, "seed (its duration [s])", min=MIN_DURATION, max=MAX_DURATION)
    for key in ("q", "qd", "qdd"):
        as_matrix(getattr(seed, key), (-1, n), f"seed.{key}", bound=MAX_MAGNITUDE)
    return seed


def _seed_multipliers(seed, layout: Layout, nlp, cost: str, kind: str):
    """Return (λ_x, λ_g) of a seed that is an IPOPT result of the same transcription, else None.

    Same knots, cost and target kind: its ``info``.
    """
    info = {} if seed is None else seed.info
    if (info.get("solver"), info.get("knots"), info.get("cost_kind"), info.get("target_kind")) != (
        "ipopt",
        layout.knots,
        cost,
        kind,
    ):
        return None
    lam_g = np.asarray(info.get("constraint_multipliers", []), dtype=float).ravel()
    m = info.get("multipliers", {})
    try:
        lam_x = layout.stack(m["q"], m["qd"], m["qdd"], m["jerk"])
    except (KeyError, TypeError, ValueError):
        return None
    if lam_g.size != nlp.lbg.size or lam_x.size != layout.size or not np.all(np.isfinite(lam_g)):
        return None
    return lam_x, lam_g


def _near_limits(layout: Layout, lower, upper, q0, q_goal):
    """Return the per-interval thresholds (N, n) for the Bézier re-solve.

    The limits moved inward by
    half the margin, except that the first interval may reach q0 and, for a fixed end, the
    last one q_goal (they start or end at rest there, possibly on a limit).
    """
    lo = np.broadcast_to(lower + LIMIT_MARGIN / 2, (layout.intervals, layout.n)).copy()
    hi = np.broadcast_to(upper - LIMIT_MARGIN / 2, (layout.intervals, layout.n)).copy()
    for k, q in ((0, q0), (-1, q_goal)):
        if q is not None:
            lo[k], hi[k] = np.minimum(lo[k], q), np.maximum(hi[k], q)
    return lo, hi


def _guess_needs_rows(layout: Layout, x0, vel) -> bool:
    """Tell whether the initial guess's velocity reaches _NEAR_BOUND × v_max anywhere.

    Judged on the exact range between the knots. If so, the velocity midpoint rows are imposed from the start
    (a warm start from an optimum that presses on the bound keeps its one solve), else only
    when the solution leaves the bound between the knots (a re-solve).
    """
    return velocity_excess(layout, x0, _NEAR_BOUND * vel[1][0]) > 0


def _velocity_bound(value, arm):
    """Return the velocity bound (n,) [rad/s] or None.

    ``"arm"`` is the arm's ``v_max`` (None when it
    has none), None no bound, else a number or (n,) in [MIN_RATE, MAX_RATE].
    """
    if isinstance(value, str) and value == "arm":
        if arm.v_max is None:
            return None
        name = f"v_max [rad/s] (the default: {arm.name}'s v_max; pass v_max=None for no bound)"
        return _rates(arm.v_max, arm.n, name)
    return _rates(value, arm.n, "v_max [rad/s]")


def _check_rates(ratios: dict, solver: str) -> None:
    """Raise :class:`NotConverged` unless |q̇|, |q̈|, |q⃛| stay within their bounds at every time.

    Every ratio of :meth:`Solution.rate_ratios` ≤ 1.
    """
    over = {key: r for key, r in ratios.items() if r is not None and r > 1.0}
    if over:
        text = ", ".join(f"{key} ×{r:.6g}" for key, r in over.items())
        raise NotConverged(
            f"the optimized motion exceeds its bounds ({text} of the bound; exact check between "
            "the knots); try more knots or a longer duration",
            status="limits_violated",
            solver=solver,
        )


def _check_limits(excess: float, where: str, solver: str) -> None:
    """Raise :class:`NotConverged` unless the motion stays within the joint limits (excess ≤ 0)."""
    if excess > 0:
        raise NotConverged(
            f"the optimized motion leaves the joint limits by {excess:.3g} rad {where} (exact check); "
            "try more knots or a longer duration",
            status="limits_violated",
            solver=solver,
        )


@dataclass(frozen=True)
class _Problem:
    """The validated arguments of :func:`solve`.

    ``kind`` is "q" (fixed end ``q_goal``),
    "position" or "pose" (hand ``target``); rates are (n,) arrays or None.
    """

    arm: Arm
    q0: np.ndarray
    target: np.ndarray | None
    q_goal: np.ndarray | None
    kind: str
    duration: float
    layout: Layout
    cost: str
    v_max: np.ndarray | None
    a_max: np.ndarray | None
    j_max: np.ndarray | None
    seed: Trajectory | None
    solver: str
    joint_weight: float
    via: tuple[Via, ...] = ()
    asked: tuple[Via, ...] = ()


def _problem(
    arm, q0, target, q_goal, duration, knots, cost, v_max, a_max, j_max, seed, solver, joint_weight, via=None
):
    """Every argument of :func:`solve` checked (InvalidInput otherwise), as a :class:`_Problem`."""
    check_instance(arm, "arm", Arm, "a planner.robots.Arm")
    n = arm.n
    q0 = arm.check_q(q0, "q0")
    if not arm.within_limits(q0, tol=1e-9):
        raise InvalidInput("q0 is outside the joint limits; start from a configuration within them")
    if (target is None) == (q_goal is None):
        raise InvalidInput("give exactly one of target= (hand position or pose) and q_goal= (configuration)")
    cost = check_choice(cost, "cost", _COSTS)
    knots = check_count(knots, "knots", min=4, cap=MAX_KNOTS)
    duration = _duration(duration)
    joint_weight = check_positive(joint_weight, "joint_weight [m²/rad²]", min=MIN_WEIGHT, max=MAX_WEIGHT)
    v_max = _velocity_bound(v_max, arm)
    a_max = _rates(a_max, n, "a_max [rad/s²]")
    j_max = _rates(j_max, n, "j_max [rad/s³]", cap=MAX_JERK)
    kind = "q"
    if q_goal is not None:
        q_goal = arm.check_q(q_goal, "q_goal")
        if not arm.within_limits(q_goal, tol=1e-9):
            raise InvalidInput("q_goal is outside the joint limits")
    else:
        target = as_target(target, "target (a (3,) position [m] or a (4, 4) pose)", bound=MAX_MAGNITUDE)
        kind = "position" if target.shape == (3,) else "pose"
    asked = checked_vias(via, arm, duration)
    via = aimed(asked, arm.lower, arm.upper)
    hand_via = any(v.hand_kind for v in via)
    if solver is None:
        solver = "qp" if cost == "joint" and not hand_via else "ipopt"
    if not (isinstance(solver, str) and solver in ("ipopt", "qp")):  # the QP solvers' names import qpsolvers
        solver = check_choice(solver, "solver", ("ipopt", "qp", *qp_solvers()))
    if solver != "ipopt" and cost == "hand":
        raise InvalidInput("the hand cost is not quadratic in the joints: use solver='ipopt'")
    if solver != "ipopt" and hand_via:
        raise InvalidInput("a hand via point is not linear in the joints: use solver='ipopt'")
    seed = _checked_seed(seed, n)
    layout = Layout(n, knots)
    return _Problem(
        arm,
        q0,
        target,
        q_goal,
        kind,
        duration,
        layout,
        cost,
        v_max,
        a_max,
        j_max,
        seed,
        solver,
        joint_weight,
        via,
        asked,
    )


def _fixed_end(pb: _Problem, info: dict):
    """Return (q_goal or None, kind, q_end).

    The end configuration the transcription fixes (None for
    IPOPT with a hand target, which leaves it free on the target manifold), the target kind
    then solved for, and the configuration the default guess ends at. A hand target without
    an IPOPT seed gets the in-limit IK solution nearest q0; a QP fixes its end there (min
    720‖Δq‖²/T⁵ over the configurations reaching the target is the nearest one: with inactive
    bounds this fixed end is the optimum of the free-end problem, ``info["q_goal_from"]``).
    """
    if pb.kind == "q":
        return pb.q_goal, "q", pb.q_goal
    q_end = None
    if pb.solver != "ipopt" or pb.seed is None:
        from planner.ik import solve_numeric

        q_end = solve_numeric(pb.arm, pb.target, pb.q0)
        if pb.solver != "ipopt":
            info["q_goal_from"] = "ik"
            q_end = np.asarray(q_end, dtype=float)
            return q_end, "q", q_end
    return None, pb.kind, q_end


def _solve_qp(pb: _Problem, lb, ub, hull, s=None):
    """Solve the joint cost as per-joint QPs: (x, λ_x, record, f) with f = h_s Σ‖u_k‖² (normalized).

    ``s``: the normalized times of the via points (joint ones: the QP has no hand rows).
    With the default solver ("qp"), a backend that finds no solution (NotConverged, status
    "not_found") hands the QPs to the next usable one (:func:`planner.trajopt.qp.qp_solvers`),
    the last one's error raised. Measured: through via configurations 1e-6 rad from a limit,
    the motion resting on it there (tests/test_trajopt_via_edge.py), DAQP solved 2 of 12
    given-time cases without stops and 6 of 12 with, quadprog all 24.
    """
    layout = pb.layout
    backends = [None, *qp_solvers()[1:]] if pb.solver == "qp" else [pb.solver]
    rows = [] if s is None else _qp_via_rows(pb, s)
    for i, backend in enumerate(backends):
        try:
            x, mult, record = solve_joint_qp(layout, lb, ub, hull, solver=backend, via=[r[:5] for r in rows])
            break
        except NotConverged as exc:
            if exc.status != "not_found" or i == len(backends) - 1:
                raise
    record["build_time"] = 0.0
    via_multipliers = record.pop("via_multipliers")
    if s is not None:
        record["via_gradient"] = _via_gradient(layout, x, rows, via_multipliers, len(s))
    return x, mult, record, float(layout.h * np.sum(x[layout.block("u")] ** 2))


def _qp_via_rows(pb: _Problem, s) -> list[tuple]:
    """Return the QP rows (k, τ, order, lo, hi, via index) of the via points at normalized times s.

    A configuration's value within ± tol (order 0); a stop's velocity and acceleration 0
    (orders 1 and 2).
    """
    rows, zero = [], np.zeros(pb.arm.n)
    # the IK configurations of the guesses too, off the limits (via.LIMIT_CLEARANCE)
    for i, (v, si) in enumerate(zip(aimed(pb.via, pb.arm.lower, pb.arm.upper), s, strict=True)):
        k, tau = locate(float(si), pb.layout.intervals)
        if v.kind == "q":
            rows.append((k, tau, 0, v.value - v.tol, v.value + v.tol, i))
        if v.stop:
            rows += [(k, tau, 1, zero, zero, i), (k, tau, 2, zero, zero, i)]
    return rows


def _via_gradient(layout: Layout, x, rows, multipliers, m: int) -> np.ndarray:
    """Return ∂V/∂s (m,): Σ over each via's rows of λ · (the next derivative of the cubic at its time).

    The envelope theorem on the rows (k, τ, order, …, via index) with multipliers (R, n)
    (:mod:`planner.trajopt.via`); normalized units.
    """
    Q, V, A, U = layout.split(x)
    grad = np.zeros(m)
    for (k, tau, order, _, _, i), lam in zip(rows, multipliers, strict=True):
        w = weights(tau, order + 1)
        rate = w[0] * Q[k] + w[1] * V[k] + w[2] * A[k] + w[3] * U[k]
        grad[i] += float(lam @ rate)
    return grad


def _solve_ipopt(
    pb: _Problem,
    kind: str,
    end,
    q_end,
    bounds_: tuple[np.ndarray, np.ndarray],
    hull,
    vel,
    info: dict,
    s=None,
    previous: dict | None = None,
):
    """Solve the transcription by IPOPT, re-solved while rows are missing.

    At most 3 solves; each re-solve adds rows, from
    the last solution, while its cubic comes within half the margin of a joint limit between
    two knots (the Bézier rows) or leaves v_max there (the velocity midpoint rows):
    (x, λ_x, record, f) with f the normalized objective, the record's solve time and
    iterations summed over the solves. A feasible seed's cost is recorded, and an optimum
    worse than it refused (NotConverged).

    ``s``: the via points' normalized times (the record's ``via_gradient`` is ∂f/∂s);
    ``previous``: {"guess": normalized variables to start from} and, within a free-time
    search, the last solve {"x", "lam_x", "lam_g", "rows"}, which warm-starts this one
    (updated here).
    """
    arm, layout = pb.arm, pb.layout
    lb, ub = bounds_
    if previous and "guess" in previous:
        x0 = previous["guess"]
    else:
        x0 = resample_guess(layout, pb.seed) if pb.seed is not None else quintic_guess(layout, pb.q0, q_end)
    signature = tuple(v.signature() for v in pb.via)
    rows = {"hull": False, "velocity": vel is not None and _guess_needs_rows(layout, x0, vel)}
    if previous and "rows" in previous:
        rows = dict(previous["rows"])
    loading = 0.0
    if pb.via and all(v.t is not None for v in pb.via):  # given times: rows on their own intervals
        located = tuple(
            (*sig, locate(float(si), layout.intervals)[0]) for sig, si in zip(signature, s, strict=True)
        )
        signature, loading = via_layout(arm, layout, pb.cost, kind, **rows, plain=signature, located=located)
    nlp, build = hand_nlp(arm, layout, pb.cost, kind, **rows, vias=signature)
    build += loading
    p = nlp.parameters(pb.joint_weight, None if kind == "q" else pb.target)
    warm = _seed_multipliers(pb.seed, layout, nlp, pb.cost, kind) if not pb.via else None
    via_rows = None
    if pb.via:
        p = np.r_[p, nlp.via_parameters(pb.via, s)]
        via_rows = nlp.via_bounds(pb.via)
        x0, lb, ub = _with_via_configurations(pb, x0, lb, ub, s)
        if previous and "x" in previous and previous["x"].size == x0.size:
            x0, warm = previous["x"], (previous["lam_x"], previous["lam_g"])
    start, spent, iterations, solves = x0, 0.0, 0, 0
    near = _near_limits(layout, *checked_limits(arm, pb.q0, end), pb.q0, end)
    while True:
        given = {"hull": hull if rows["hull"] else None, "velocity": vel if rows["velocity"] else None}
        if via_rows is not None:
            given["via"] = via_rows
        x, mult, record = nlp.solve(lb, ub, p, start, multipliers=warm, **given)
        spent, iterations, solves = (
            spent + record["solve_time"],
            iterations + record["iterations"],
            solves + 1,
        )
        more = _rows_needed(layout, x, rows, near, vel)
        if more == rows:
            break
        rows, start, warm = more, x, None
        nlp, extra = hand_nlp(arm, layout, pb.cost, kind, **rows, vias=signature)
        build += extra
    record.update(solve_time=spent, iterations=iterations, solves=solves, build_time=build)
    info["interval_limits"] = "bezier" if rows["hull"] else "knots"
    info["velocity_midpoints"] = rows["velocity"]
    f_opt, _ = nlp.evaluate(x, p)
    _compare_with_seed(pb, nlp, p, x0, f_opt, given, (lb, ub), info)
    if s is not None:
        lam_g = np.asarray(record["constraint_multipliers"])
        record["via_gradient"] = nlp.via_gradient(x, lam_g, s)
        if previous is not None:
            previous.update(x=x, lam_x=mult, lam_g=lam_g, rows=rows)
    if pb.cost == "hand":
        info["hand_jerk"] = float(nlp.hand_cost(x)) / pb.duration**5
    info["joint_weight"] = pb.joint_weight
    return x, mult, record, f_opt


def _with_via_configurations(pb: _Problem, x0, lb, ub, s):
    """Append the hand via points' configuration variables z_v to x0, lb, ub (unbounded).

    Each starts at the guess's q(s_v) (:mod:`planner.trajopt.nlp`: the rows z_v − q(s_v) = 0).
    """
    layout = pb.layout
    Q, V, A, U = layout.split(x0)
    Z = []
    for v, si in zip(pb.via, s, strict=True):
        if v.hand_kind:
            k, tau = locate(float(si), layout.intervals)
            Z.append(weights(tau, 0) @ np.array([Q[k], V[k], A[k], U[k]]))
    if not Z:
        return x0, lb, ub
    free = np.full(len(Z) * layout.n, np.inf)
    return np.r_[x0, np.ravel(Z)], np.r_[lb, -free], np.r_[ub, free]


def _rows_needed(layout: Layout, x, rows: dict, near, vel) -> dict:
    """Return the rows of the next solve.

    Those imposed, plus the Bézier rows where the exact range
    of an interval's cubic comes within half the margin of a limit (``near``), plus the
    velocity midpoint rows where its velocity leaves v_max (1 + RATE_MARGIN / 2) between the
    knots (:mod:`planner.trajopt.nlp`).
    """
    return {
        "hull": rows["hull"] or interval_excess(layout, x, *near) > 0,
        "velocity": rows["velocity"]
        or (vel is not None and velocity_excess(layout, x, vel[1][0] * (1 + RATE_MARGIN / 2)) > 0),
    }


def _compare_with_seed(pb: _Problem, nlp, p, x0, f_opt: float, given: dict, bounds_, info: dict) -> None:
    """Record a feasible seed's cost and refuse an IPOPT optimum above it.

    A seed that satisfies every row solved (and the variable bounds) has its cost recorded
    (``info["seed_cost"]``, physical units), and IPOPT's optimum above it is refused.
    """
    lb, ub = bounds_
    f_seed, viol_seed = nlp.evaluate(x0, p, **given)
    T5 = pb.duration**5
    if pb.seed is not None and viol_seed <= 1e-8 and np.all((x0 >= lb - 1e-9) & (x0 <= ub + 1e-9)):
        info["seed_cost"] = f_seed / T5
        if f_opt > f_seed * (1 + 1e-9) + 1e-12:
            raise NotConverged(
                f"IPOPT ended at a cost {f_opt / T5:.6g} above the feasible seed's "
                f"{f_seed / T5:.6g}; the seed is the better answer",
                status="worse_than_seed",
                solver="ipopt",
            )


def _start_times(pb: _Problem, end, q_end) -> np.ndarray:
    """Return the normalized via times to start from (:func:`planner.trajopt.via.spread_times`).

    The chords between the start, the via points and the end in hand positions when a via
    point or the target is of the hand, else in configurations. A free via point next to a
    stop (a stop via point, the start or the end, all at rest) starts at least two intervals
    2 h_s from it and, through configurations, at least 3 max_j |Δq_j| / v_max,j / T: on the
    interval next to a stop the motion is a cubic from rest, q = q_stop + u τ³ / 6, whose
    speed on reaching a distance d at τ is 3 d / τ (nearer, the guess and the rate-free QP
    are infeasible and IPOPT's first solve with them).
    """
    arm = pb.arm
    q_last = end if end is not None else q_end
    joints = pb.kind == "q" and not any(v.hand_kind for v in pb.via)
    if joints:
        points = [pb.q0, *(v.value for v in pb.via), q_last]
    else:

        def position(v: Via) -> np.ndarray:
            return (
                arm.position(v.value)
                if v.kind == "q"
                else (v.value if v.kind == "position" else v.value[:3, 3])
            )

        goal = (
            arm.position(q_last)
            if pb.target is None
            else (pb.target if pb.kind == "position" else pb.target[:3, 3])
        )
        points = [arm.position(pb.q0), *(position(v) for v in pb.via), goal]
    stop = np.array([True, *(v.stop for v in pb.via), True])
    free = np.array([False, *(v.t is None for v in pb.via), False])
    floors = np.where((stop[:-1] & free[1:]) | (free[:-1] & stop[1:]), 2 * pb.layout.h, 0.0)
    if joints and pb.v_max is not None:
        reach = 3.0 * np.max(np.abs(np.diff(np.array(points), axis=0)) / pb.v_max, axis=1) / pb.duration
        floors = np.where(floors > 0.0, np.maximum(floors, reach), 0.0)
    return spread_times(pb.via, np.array(points, dtype=float), pb.duration, floors=floors)


def _solve_through(
    pb: _Problem, kind: str, end, q_end, bounds_, hull, vel, info: dict, failed=None, best=None
):
    """Solve through the via points: (x, λ_x, record, f, s) with s the normalized via times.

    ``failed``: a dict where the IK failures of via points with a tolerance are recorded
    (:func:`_ik_configurations`); ``best``: a dict where the free-time search keeps its least
    cost's times (:func:`planner.trajopt.via.search`).

    Given times: one solve (the QP, or IPOPT with the re-solves of :func:`_solve_ipopt`).
    Free times: the nested search of :func:`planner.trajopt.via.search` over solves at fixed
    times, each giving the cost and its gradient in the times; the record's times and
    iterations summed over them (``info["via_solves"]`` solves).
    """
    s0 = _start_times(pb, end, q_end)
    free = np.array([v.t is None for v in pb.via])
    seen: dict[bytes, tuple] = {}
    previous: dict = {}  # IPOPT: the guess, then each solve of the search warm-starts the next
    model = None  # the joint-cost time Hessian at its optimum: the hand cost's search starts with it
    if pb.solver == "ipopt" and pb.seed is None:
        configurations = _ik_configurations(pb, failed)
        q_last = q_end if end is None else end
        if end is None and configurations and pb.v_max is not None:
            q_last = _nearer_end(pb, q_end, configurations[-1])
        hand = any(v.hand_kind for v in pb.via)
        # the hand cost by Newton's method (times and all) starts from the joint-cost optimum
        # at fixed times: that one's time search would be spent
        by_newton = pb.cost == "hand" and _newton_applies(pb, kind, free)
        # the QP through the IK configurations: IPOPT's guess, and where a time search starts
        # (its solves are cheap; the reduced search from the spread times took longer)
        guess = _joint_guess(pb, q_last, configurations) if free.any() or not hand else None
        s0 = s0 if guess is None else guess[1]
        if configurations is not None and hand:
            start = np.column_stack([*configurations, q_last])
            # with free times, Newton's start is the reduced optimum at fixed times; should
            # Newton decline, the whole NLP starts from the one at free times (as without it)
            for free_joint in (np.zeros_like(free), free) if by_newton and free.any() else (free,):
                reduced = None
                with contextlib.suppress(_NotReduced, PlannerError):  # then the whole NLP
                    joint = replace(pb, cost="joint")
                    reduced = _solve_reduced(joint, kind, end, start, s0, free_joint, info)
                    model = reduced[2].pop("time_hessian", None)
                    if pb.cost == "joint":
                        return reduced
                    guess = reduced[0], reduced[4]  # the hand cost starts from the joint-cost optimum
                if by_newton and guess is None:  # no joint-cost optimum: the QP through the IK configurations
                    guess = _joint_guess(pb, q_last, configurations)
                if by_newton and guess is not None:
                    prior = None if reduced is None else reduced[2]
                    found = _solve_newton(pb, kind, end, guess, free, bounds_, vel, info, prior=prior)
                    if found is not None:
                        return found
                by_newton = False
            if guess is None:
                guess = _joint_guess(pb, q_last, configurations)
        elif by_newton and guess is not None:
            found = _solve_newton(pb, kind, end, guess, free, bounds_, vel, info)
            if found is not None:
                return found
        if guess is not None:
            previous["guess"], s0 = guess
    elif pb.solver == "ipopt":  # the seed is the guess; its via points are checked as without one
        _forward_ik(pb, failed)

    def solve_at(s):
        key = np.asarray(s, dtype=float).tobytes()
        if key not in seen:
            local: dict = {}  # what this solve records (rows imposed, hand jerk, ...)
            if pb.solver != "ipopt":
                out = _solve_qp(pb, *bounds_, hull, s)
            else:
                out = _solve_ipopt(pb, kind, end, q_end, bounds_, hull, vel, local, s=s, previous=previous)
            seen[key] = (out, local)
        return seen[key][0]

    # through fixed configurations, the QP's cost while no inequality binds is the reduced
    # cost at those configurations: its Hessian in the times gives the search Newton's step
    held = None
    if pb.solver != "ipopt" and end is not None and all(v.kind == "q" and v.tol == 0.0 for v in pb.via):
        held = np.vstack([pb.q0, *(v.value for v in pb.via), end])

    def evaluate(s):
        _, _, record, f = solve_at(s)
        if held is None or record.get("kkt_joints") != pb.arm.n:
            return f, record["via_gradient"]
        reduced = ReducedCost(pb.layout, [v.stop for v in pb.via], s)
        return f, record["via_gradient"], None if reduced.M is None else reduced.hessian(held, free)

    if free.any() and pb.solver != "ipopt" and any(r is not None for r in (pb.v_max, pb.a_max, pb.j_max)):
        try:
            solve_at(s0)
        except InfeasibleProblem:  # the spread times break a rate bound: start where none binds
            s0 = _rate_free_times(pb, end, hull)
    # IPOPT's solves (tol 1e-9) fix the times to ~1e-8 (normalized); the QP's to rounding
    xtol = 1e-8 if pb.solver == "ipopt" else 1e-10
    best = {} if best is None else best
    # through free configurations at a limit, a search that fails takes a shorter budget
    budget = _PINNED_EVALUATIONS if _pinned(pb, free).any() else None
    # a stop's V has a kink at every knot (planner.trajopt.via.search)
    kinks, N = np.array([v.stop for v in pb.via]), pb.layout.intervals
    try:
        s, solves = (
            search(
                evaluate,
                s0,
                free,
                xtol=xtol,
                model=model,
                best=best,
                max_evaluations=budget,
                kinks=kinks,
                intervals=N,
            )
            if free.any()
            else (s0, 1)
        )
    except NotConverged as exc:
        snapped = _on_knots(pb, free, best.get("s")) if exc.status == "via_search" else None
        if snapped is None:
            raise
        s1, on_knots = snapped
        rest = free & ~on_knots
        s, solves = (
            search(evaluate, s1, rest, xtol=xtol, model=model, kinks=kinks, intervals=N)
            if rest.any()
            else (s1, 1)
        )
        solves = len(seen)  # the distinct solves of both searches
        info["via_on_knots"] = np.flatnonzero(on_knots).tolist()
    x, mult, record, f = solve_at(s)
    info.update(seen[np.asarray(s, dtype=float).tobytes()][1])
    spent = [out[2] for out, _ in seen.values()]
    record = dict(record, solve_time=sum(r["solve_time"] for r in spent))
    record["build_time"] = sum(r.get("build_time", 0.0) for r in spent)
    if all(r.get("iterations") is not None for r in spent):
        record["iterations"] = sum(r["iterations"] for r in spent)
    info["via_solves"] = solves
    return x, mult, record, f, s


#: The QP's free-time search budget [solves] through configurations at a joint limit
#: (:func:`_pinned`), before :func:`_on_knots` puts them on knots; otherwise the structural
#: :func:`planner.trajopt.via.budget` (185 for 5 free times at the QP's 1e-10). The searches of
#: the via tests that converge take 5–30 solves.
_PINNED_EVALUATIONS = 60


def _pinned(pb: _Problem, free) -> np.ndarray:
    """Return the mask (m,) of the QP's free configuration via points with a joint within _EDGE of a limit.

    All False for IPOPT.
    """
    mask = np.zeros(len(pb.via), dtype=bool)
    if pb.solver == "ipopt":
        return mask
    for i, v in enumerate(pb.asked):
        if free[i] and v.kind == "q":
            mask[i] = bool(np.any(np.minimum(v.value - pb.arm.lower, pb.arm.upper - v.value) <= _EDGE))
    return mask


def _on_knots(pb: _Problem, free, s) -> tuple[np.ndarray, np.ndarray] | None:
    """Return (times s (m,), mask) with the free configurations at a joint limit moved onto knots, or None.

    The QP's free-time search through a configuration via point with a joint within
    :data:`_EDGE` of a limit: there the interval around the via point has its Bézier points
    pinned to the limit unless the via point sits on a knot, and the cost V(s) has a valley
    narrower than 0.1 h_s at every knot, 20–35 % deep, with walls of slope ~1e9 (the iiwa 14
    through three such configurations 1e-6 rad from their limits, tests/via_edge.py
    ``joint_case``: 200 solves without converging). Those via points (:func:`_pinned`) are put
    on the knot nearest the least-cost times ``s`` of the failed search (normalized, (m,)), the
    other free times searched again. None (the search's error stands) without such a via
    point, without ``s``, for IPOPT, or when two of them would share a knot or come within
    2 :data:`MIN_GAP` of a neighbour.
    """
    mask = _pinned(pb, free)
    if s is None or not mask.any():
        return None
    N = pb.layout.intervals
    out = np.array(s, dtype=float)
    out[mask] = np.clip(np.round(out[mask] * N), 1, N - 1) / N
    if np.min(np.diff(np.r_[0.0, out, 1.0])) < 2 * MIN_GAP:
        return None
    return out, mask


def _newton_applies(pb: _Problem, kind: str, free) -> bool:
    """Tell whether :func:`planner.trajopt.hand_newton.newton` takes the problem.

    Equality via points only (hand positions and configurations, tolerance 0; a stop at a
    given time), a hand-position or configuration end, and no rate bound on the jerk or the
    acceleration (their rows are checked afterwards like the others, but an active one is
    common there and the whole NLP then solves twice), and a joint weight of at least
    :data:`planner.trajopt.hand_newton.MIN_WEIGHT`.
    """
    if kind not in ("position", "q") or pb.a_max is not None or pb.j_max is not None:
        return False
    if pb.joint_weight < NEWTON_MIN_WEIGHT:
        return False
    return all(
        v.kind in ("position", "q") and v.tol == 0.0 and not (v.stop and f)
        for v, f in zip(pb.via, free, strict=True)
    )


def _solve_newton(pb: _Problem, kind: str, end, guess, free, bounds_, vel, info: dict, *, prior=None):
    """Solve the hand cost through the via points by Newton's method: (x, λ_x, record, f, s), or None.

    :func:`planner.trajopt.hand_newton.newton` from the normalized variables and times of
    ``guess`` (the joint-cost optimum), free times as variables; the joint
    limits as an active set on the knots and Bézier points (:func:`_bezier_point_bounds`: the
    whole NLP's variable bounds and Bézier rows). None (the whole NLP then solves) when it does not
    converge, or when its motion leaves a bound the whole NLP imposes (a knot by more than
    the rows' tolerance, within the margin), comes within half the margin of a limit between
    the knots, or reaches v_max. Otherwise it is a KKT point of that NLP (the active bounds'
    multipliers of the right sign, the others 0; ``info["interval_limits"]`` "bezier" when an
    inner Bézier point's bound is active); the record's ``kkt_residual`` is its stationarity.
    ``prior``: the record of the solve that gave the guess (its solve and build times are
    added to the record's).
    """
    layout, arm = pb.layout, pb.arm
    x0, s0 = guess
    found = newton(
        arm,
        layout,
        pb.q0,
        pb.via,
        np.asarray(s0, dtype=float),
        x0,
        weight=pb.joint_weight,
        target=pb.target if kind == "position" else None,
        q_goal=end if kind == "q" else None,
        free=free,
        # the joint limits as an active set, at given and at free times
        bounds=_bezier_point_bounds(pb, end, bounds_),
    )
    if found is None:
        return None
    lb, ub = bounds_
    fixed = lb == ub
    x = np.where(fixed, lb, found["x"])  # q0, the rests, a fixed end: rounding off their values
    # an active bound holds to rounding (its row's residual ≤ ROW_TOL), within the margin
    slack = np.where(np.arange(x.size) < layout.knots * layout.n, NEWTON_ROW_TOL, 0.0)
    if not np.all(fixed | ((x > lb - slack) & (x < ub + slack))):
        return None
    near = _near_limits(layout, *checked_limits(arm, pb.q0, end), pb.q0, end)
    if interval_excess(layout, x, *near) > 0:
        return None
    if vel is not None and velocity_excess(layout, x, vel[1][0]) >= 0:
        return None
    _, _, _, U = layout.split(x)
    f = float(found["f"])
    info.update(
        interval_limits="bezier" if any(point % 3 for point, _, _ in found["active"]) else "knots",
        velocity_midpoints=False,
        joint_weight=pb.joint_weight,
        hand_jerk=(f - pb.joint_weight * layout.h * float(np.sum(U**2))) / pb.duration**5,
        via_solves=1,
        kkt_residual=found["kkt_residual"],
    )
    record = {
        "solver": "newton",
        "status": "converged",
        "iterations": found["iterations"],
        "solve_time": found["time"] + (prior or {}).get("solve_time", 0.0),
        "build_time": found["build_time"] + (prior or {}).get("build_time", 0.0),
        "solves": 1,
        "derivatives": "compiled",
        "warm_start": False,
        "constraint_multipliers": found["lam"].tolist(),
        "midpoint_multipliers": np.zeros((layout.intervals, layout.n)),
    }
    mult = np.zeros(layout.size)  # the active knot bounds' multipliers (λ > 0 upper, < 0 lower)
    knot_mult = mult[layout.block("q")].reshape(layout.knots, layout.n)
    for (point, joint, side), signed in zip(found["active"], found["bound_multipliers"], strict=True):
        if point % 3 == 0:  # a knot (the Bézier rows' multipliers are not variable bounds')
            knot_mult[point // 3, joint] = side * signed
    return x, mult, record, f, found["s"]


def _bezier_point_bounds(pb: _Problem, end, bounds_) -> tuple[np.ndarray, np.ndarray]:
    """Return the bounds (lo, hi) (3N + 1, n) [rad] on the Bézier points, in :func:`newton`'s order.

    Per interval k its knot q_k (the variable bounds ``bounds_``), P1 and P2 (the Bézier-point
    rows' :func:`planner.trajopt.transcription.bezier_bounds`); then the last knot.
    """
    layout = pb.layout
    K, n = layout.knots, layout.n
    knot_lo, knot_hi = (b[: K * n].reshape(K, n) for b in bounds_)
    bez_lo, bez_hi = bezier_bounds(layout, pb.arm, pb.q0, end)
    lo = np.vstack([np.stack([knot_lo[:-1], bez_lo[0], bez_lo[1]], axis=1).reshape(-1, n), knot_lo[-1:]])
    hi = np.vstack([np.stack([knot_hi[:-1], bez_hi[0], bez_hi[1]], axis=1).reshape(-1, n), knot_hi[-1:]])
    return lo, hi


#: [rad] The largest change of a via configuration the tangent dZ*/ds may predict for the next
#: solve of a time search (:func:`_solve_reduced`); a larger one (a near-singular KKT matrix)
#: starts from the last solve's. The benchmark's searches predict at most 0.28 rad (first step).
_MAX_PREDICTION = 1.0


class _NotReduced(Exception):
    """The reduced problem does not give the optimum here (a bound binds, or A is degenerate)."""


def _solve_reduced(pb: _Problem, kind: str, end, start, s0, free, info: dict):
    """Solve the joint cost through hand via points on the via configurations: (x, λ_x, record, f, s).

    :mod:`planner.trajopt.reduced`: at each via time s (the nested search of
    :func:`planner.trajopt.via.search` for free times, from ``s0``), the small NLP over
    Z = [z_1 … z_m, z_e] (from ``start`` (n, m + 1), then from the last solve), with the
    reduced cost's gradient in s at fixed Z as ∂V/∂s (envelope theorem over Z too: the small
    NLP's rows do not depend on s); then the joint QP through the configurations at the
    final times. Raises :class:`_NotReduced` when M is degenerate, a configuration leaves
    the joint limits, an inequality of the QP binds (a joint off its KKT fast path) or the
    QP's cost differs from the reduced one by more than 1e-9 (relative): the pair is then
    not the whole NLP's optimum.
    """
    arm, layout = pb.arm, pb.layout
    nlp, build = reduced_nlp(arm, tuple(v.signature() for v in pb.via), kind)
    end_target = HandNLP.parameters(0.0, None if kind == "q" else pb.target)
    stops = [v.stop for v in pb.via]
    # the last solve: its Z, multipliers, times and tangent dZ/ds (the next start is Z + dZ/ds Δs)
    state: dict = {"Z": start, "lam": None, "s": None, "tangent": None}
    seen: dict[bytes, tuple] = {}

    def reduced_at(s):
        key = np.asarray(s, dtype=float).tobytes()
        if key not in seen:
            reduced = ReducedCost(layout, stops, s)
            if reduced.M is None:
                raise _NotReduced
            Z0 = state["Z"]
            if state["tangent"] is not None:
                step = state["tangent"] @ (np.asarray(s) - state["s"])
                # the first-order prediction, within its linear range (else the last Z)
                if np.all(np.isfinite(step)) and np.max(np.abs(step), initial=0.0) <= _MAX_PREDICTION:
                    Z0 = (Z0.ravel(order="F") + step).reshape(Z0.shape[1], Z0.shape[0]).T
            Z, lam, rec = nlp.solve(
                reduced.M,
                pb.q0,
                pb.via,
                end_target,
                Z0,
                q_goal=end,
                multipliers=state["lam"],
                kkt=bool(free.any()),
            )
            state.update(Z=Z, lam=lam, s=np.array(s, dtype=float), tangent=None)
            Y = np.vstack([pb.q0, Z.T])
            curvature = None
            if free.any():
                with contextlib.suppress(np.linalg.LinAlgError):  # then BFGS's step, from Z
                    curvature, state["tangent"] = time_hessian(layout, stops, s, Y, rec.pop("kkt"), free)
            seen[key] = (Z, reduced.value(Y), reduced.gradient(Y), curvature, rec)
        return seen[key]

    # the times to 1e-9 (normalized): the cost is stationary there, its error O(1e-18)
    kinks, N = np.array(stops), layout.intervals
    s, solves = (
        search(lambda s: reduced_at(s)[1:4], s0, free, xtol=1e-9, kinks=kinks, intervals=N)
        if free.any()
        else (s0, 1)
    )
    Z, f_reduced, _, curvature, _ = reduced_at(s)
    if not all(arm.within_limits(z, tol=0.0) for z in Z.T):
        raise _NotReduced
    via = tuple(Via.joint(z, t=v.t, stop=v.stop) for z, v in zip(Z[:, :-1].T, pb.via, strict=True))
    joint = replace(pb, via=via, q_goal=Z[:, -1], target=None, kind="q", solver="qp")
    lb, ub = bounds(layout, arm, pb.q0, Z[:, -1], pb.duration, pb.v_max, pb.a_max, pb.j_max)
    x, mult, record, f = _solve_qp(joint, lb, ub, bezier_bounds(layout, arm, pb.q0, Z[:, -1]), s)
    if record["kkt_joints"] != arm.n or abs(f - f_reduced) > 1e-9 * max(f, 1.0):
        raise _NotReduced
    spent = [out[4] for out in seen.values()]
    record.update(solver="ipopt", status=spent[-1]["status"], build_time=build, time_hessian=curvature)
    record["solve_time"] += sum(r["solve_time"] for r in spent)
    record["iterations"] = sum(r["iterations"] for r in spent)
    info["via_solves"] = solves
    return x, mult, record, f, s


def _rate_free_times(pb: _Problem, end, hull) -> np.ndarray:
    """Return the normalized via times of the joint-cost QP's optimum without rate bounds.

    Where the free-time search of the bounded QP starts when the spread times
    (:func:`_start_times`) make it infeasible: a via point placed too close to a stop asks for
    more than v_max, a_max or j_max there, while the rate-free optimum spreads the motion.
    """
    free_pb = replace(pb, v_max=None, a_max=None, j_max=None)
    lb, ub = bounds(pb.layout, pb.arm, pb.q0, end, pb.duration, None, None, None)
    return _solve_through(free_pb, "q", end, end, (lb, ub), hull, None, {})[4]


#: The fraction of the forward pass's move time Σ_k max_j |Δq_k,j| / v_max,j that the IK
#: configurations chosen over both passes must save to replace it (:func:`_ik_configurations`).
_BRANCH_GAIN = 0.1


def _ik_configurations(pb: _Problem, failed: dict[int, str] | None = None) -> list[np.ndarray] | None:
    """Return a configuration (n,) per via point: its own, or an IK solution of a hand point.

    Two candidates per hand via point: the IK nearest to the previous configuration (q0
    first, the forward pass) and the IK nearest to the next one (the backward pass, from the
    forward pass's last). The greedy forward pass alone can put a via point near a joint
    limit from where the next pose lies on another branch (a wrist flip). Of the candidate
    sequences the one of least Σ_k max_j |q_k+1,j − q_k,j| / v_max,j (the time [s] each move
    takes at the velocity bound, v_max = 1 rad/s without one) is chosen, by dynamic
    programming, where it is shorter than the forward pass by more than :data:`_BRANCH_GAIN`
    of it; else the forward pass is kept. A branch jump of the forward pass costs a large
    move (the wrist flip: 2.6 rad); where both passes are on the same branches they differ by
    ~0.01–0.04 rad and by 0.5–4 % in that sum (ARMAR through 5 hand positions, seeds 0–5 of
    benchmarks/trajopt.py), and such a choice only moved the start of the hand-cost Newton
    run: from it, seed 4 took more than its 40 steps and was declined to IPOPT (2.9 s and
    14.9 s CPU, against 0.3 s from the forward pass). A pose's IK within :data:`_IK_MARGIN`
    of a joint limit is replaced by one that keeps the margin where the closed form finds it
    (:func:`_off_the_limits`). Every candidate is the IK's verified answer (pose within
    1e-10); None when an IK fails.

    Raises
    ------
    Unreachable, NotConverged
        The forward pass's IK of a hand via point fails (:func:`_forward_ik`) and the point
        lies beyond the arm's proved reach by more than its tolerance (Unreachable,
        :func:`_beyond_reach`); or, of an exact hand via point (tolerances 0): no motion
        passes through it (Unreachable: the IK proves that no in-limit configuration reaches
        it), or none was found (NotConverged); the message names the via point
        (:func:`_named`). A via point with a tolerance may be reached within it where its
        exact value is not: None, and the whole NLP decides (the failure recorded in
        ``failed``, {via index: the IK's message}, for :func:`_edge_hint`).
    """
    forward = _forward_ik(pb, failed)
    if forward is None:
        return None
    backward = list(forward)
    try:
        for k in range(len(pb.via) - 2, -1, -1):
            backward[k] = _via_ik(pb, pb.via[k], backward[k + 1])
    except PlannerError:
        return None
    rate = np.ones(pb.arm.n) if pb.v_max is None else pb.v_max
    candidates = [[f] if np.array_equal(f, b) else [f, b] for f, b in zip(forward, backward, strict=True)]
    # cost[c]: the least time to reach candidate c of the current via point, with its path
    cost, paths = [0.0], [[pb.q0]]
    for options in candidates:
        step = [
            min((cost[i] + float(np.max(np.abs(q - paths[i][-1]) / rate)), i) for i in range(len(cost)))
            for q in options
        ]
        cost = [c for c, _ in step]
        paths = [[*paths[i], q] for (_, i), q in zip(step, options, strict=True)]
    moves = np.abs(np.diff(np.array([pb.q0, *forward]), axis=0)) / rate
    if min(cost) >= (1.0 - _BRANCH_GAIN) * float(np.sum(np.max(moves, axis=1))):
        return forward
    return paths[int(np.argmin(cost))][1:]


def _via_ik(pb: _Problem, v: Via, q_seed: np.ndarray) -> np.ndarray:
    """Return via point v's configuration: its own, or the IK of a hand point nearest q_seed.

    As :func:`_ik_configurations` takes it (a pose's kept off the limits, :func:`_off_the_limits`).
    """
    from planner.ik import solve_numeric

    if v.kind == "q":
        return v.value
    q = np.asarray(solve_numeric(pb.arm, v.value, q_seed), dtype=float)
    return q if v.kind != "pose" else _off_the_limits(pb.arm, v.value, q_seed, q)


def _forward_ik(pb: _Problem, failed: dict[int, str] | None = None) -> list[np.ndarray] | None:
    """Return the forward pass of :func:`_ik_configurations` (each IK nearest the previous), or None.

    Raises Unreachable naming a hand via point beyond the proved reach by more than its
    tolerance (:func:`_beyond_reach`) or, of tolerance 0, whose IK proves it unreachable, and
    NotConverged naming one of tolerance 0 whose IK found none; a failure of a via point with a
    tolerance is recorded in ``failed`` and gives None, as does any other IK error.
    """
    forward, q_seed = [], pb.q0
    for i, v in enumerate(pb.via):
        try:
            q_seed = _via_ik(pb, v, q_seed)
        except (Unreachable, NotConverged) as exc:
            beyond = _beyond_reach(pb.arm, i, v)
            if beyond is not None:
                raise beyond from exc
            if v.tol == 0.0 and v.rot_tol == 0.0:
                raise _named(exc, i, v) from exc
            if failed is not None:
                failed[i] = str(exc)
            return None
        except PlannerError:
            return None
        forward.append(q_seed)
    return forward


def _beyond_reach(arm, i: int, v: Via) -> Unreachable | None:
    """Return Unreachable when hand via point i lies beyond the arm's proved reach by more than its tol.

    ‖p_v − c‖ − tol > r for the ball (c, r) of :func:`planner.kinematics.reach.reach_bound`
    (every in-limit hand position lies in it), p_v the via point's position; else None (also
    for an arm without a bound). Asked only where the via point's IK failed (the bound of the
    Panda takes ~2 s of branch and bound, once per arm).
    """
    found = _from_shoulder(arm, v)
    if found is None:
        return None
    bound, distance = found
    if distance - v.tol <= bound.radius:
        return None
    within = f" (its tolerance {v.tol:g} m)" if v.tol > 0 else ""
    return Unreachable(
        f"via[{i}] ({v.describe()}) is out of reach of {arm.name}: its position is {distance:.9g} m "
        f"from the shoulder point {np.round(bound.centre, 6).tolist()}{within}, farther than any "
        f"in-limit configuration reaches ({bound.radius:.9g} m, proved by {bound.method} over the "
        f"joint indices {list(bound.joints)}); move it {distance - v.tol - bound.radius:.3g} m closer",
        index=i,
    )


def _named(exc: Unreachable | NotConverged, i: int, v: Via) -> Unreachable | NotConverged:
    """Return ``exc`` (the IK's failure on via point i) again, its message naming the via point."""
    message = f"via[{i}] ({v.describe()}) cannot be passed: its IK failed: {exc}"
    if isinstance(exc, Unreachable):
        return Unreachable(message, index=i)
    return NotConverged(message, status=exc.status, solver=exc.solver)


#: [rad] How near its limit a joint of a configuration via point is named by :func:`_edge_hint`.
_EDGE = 1e-3

#: [m] How near the arm's proved reach (:func:`planner.kinematics.reach.reach_bound`) a hand via
#: point is named by :func:`_edge_hint`.
_REACH_EDGE = 1e-3


def _from_shoulder(arm, v: Via):
    """Return (the arm's ReachBound, ‖p_v − c‖ [m]) of hand via point v, or None.

    None for a configuration and for an arm without a bound (:func:`planner.kinematics.reach.reach_bound`).
    """
    from planner.kinematics.reach import reach_bound

    if v.kind == "q" or (bound := reach_bound(arm)) is None:
        return None
    p = v.value if v.kind == "position" else v.value[:3, 3]
    return bound, float(np.linalg.norm(p - bound.centre))


def _inside_reach(arm, v: Via) -> float | None:
    """Return how far [m] hand via point v lies inside the arm's proved reach (r − ‖p_v − c‖), or None.

    None for a configuration and for an arm without a bound.
    """
    found = _from_shoulder(arm, v)
    return None if found is None else found[0].radius - found[1]


def _edge_hint(pb: _Problem, failed: dict[int, str]) -> str:
    """Return a clause naming the via points at the edge of the arm's range, or ''.

    Added to a solver's error through via points: the configurations with joints within
    :data:`_EDGE` of a limit (passed there only at rest in that joint: the rows are nearly
    dependent on the limits', and the free-time search's cost stiff in the times), the hand
    points within :data:`_REACH_EDGE` of the proved reach (:func:`_inside_reach`), and the via
    points of tolerance whose exact value no IK reached (``failed``).
    """
    parts = []
    for i, v in enumerate(pb.asked):
        if v.kind == "q":
            gap = np.minimum(v.value - pb.arm.lower, pb.arm.upper - v.value)
            close = np.flatnonzero(gap <= _EDGE)
            if close.size:
                parts.append(
                    f"via[{i}] ({v.describe()}) holds joint(s) {close.tolist()} within "
                    f"{max(float(gap[close].max()), 0.0):.3g} rad of their limits"
                )
        elif (inside := _inside_reach(pb.arm, v)) is not None and inside <= _REACH_EDGE:
            parts.append(
                f"via[{i}] ({v.describe()}) lies {max(inside, 0.0):.3g} m inside the proved reach of "
                f"{pb.arm.name} (a stretched arm, where the hand's rows are nearly singular)"
            )
        if i in failed:
            parts.append(f"via[{i}] ({v.describe()}): no in-limit IK reaches its exact value ({failed[i]})")
    if not parts:
        return ""
    return "the via points at the edge of the arm's range, a likely cause: " + "; ".join(parts)


#: [rad] How far inside its joint limits a via configuration is asked to keep (:func:`_off_the_limits`).
_IK_MARGIN = 0.05


def _off_the_limits(arm, T: np.ndarray, q_seed: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Return q, or the IK of pose T nearest q_seed at least :data:`_IK_MARGIN` inside the limits.

    A via configuration on a limit can be passed only at rest in that joint; exactly on it
    the guess's QP through the configurations is infeasible (its knot and Bézier-point
    bounds are the limits moved inward by ``LIMIT_MARGIN``). When q (the IK nearest q_seed)
    is within the margin of a limit, the arm's closed form (:func:`planner.ik.analytic`:
    ``nearest(..., margin=)``, the global nearest that keeps it on ARMAR, the Panda and SRS
    arms) is asked first; where it has none that keeps the margin (NearIK's answer is the
    real arm's local one and may not) or the arm has no closed form, the numeric IK on the
    arm with its limits shrunk by the margin, from q_seed. The first answer that keeps the
    margin is returned (each verified by its IK: the pose within 1e-10); else q. Measured: the
    Panda pick-and-place of approach 0.03 m, turned −6.6°, lowered 0.031 m had joints 2 and 6
    on their limits at the pre-grasp, the lift and the pre-place (the nearest IK to q0 on
    another branch), and no grid solved; with the margin it solves on 51 knots.
    """
    from planner.ik import solve_numeric
    from planner.ik.analytic import closed_form_of

    if _keeps(arm, q, _IK_MARGIN) or np.any(arm.upper - arm.lower <= 2.0 * _IK_MARGIN):
        return q

    def kept(ik) -> np.ndarray | None:
        """ik()'s answer where it keeps the margin (None where it does not, or raises)."""
        try:
            x = np.asarray(ik(), dtype=float)
        except PlannerError:
            return None
        return x if _keeps(arm, x, (1.0 - 1e-9) * _IK_MARGIN) else None

    solver = closed_form_of(arm)
    x = None if solver is None else kept(lambda: solver.nearest(T, q_seed, margin=_IK_MARGIN))
    if x is None:  # the numeric IK on the arm with the shrunk limits
        inside = (arm.lower + _IK_MARGIN, arm.upper - _IK_MARGIN)
        x = kept(
            lambda: solve_numeric(
                arm.with_limits(lower=inside[0], upper=inside[1]), T, q_seed, closed_form=False
            )
        )
    return q if x is None else x


def _keeps(arm, q: np.ndarray, margin: float) -> bool:
    """Tell whether every joint of q is at least ``margin`` [rad] inside its limits."""
    return bool(np.all((q - arm.lower >= margin) & (arm.upper - q >= margin)))


def _nearer_end(pb: _Problem, q_end: np.ndarray, q_via: np.ndarray) -> np.ndarray:
    """Return the end configuration of the guess: q_end (the IK nearest q0) or the IK nearest q_via.

    The one the last via point's configuration q_via reaches sooner at v_max
    (max_j |q_j − q_via,j| / v_max,j); q_end when the second IK fails. Asked only with a
    v_max (a last segment too short for q_end at that speed makes the guess infeasible);
    without one the guess keeps q_end, where the hand-cost Newton path starts from (its
    benchmark case at seed 0, free times, was declined to IPOPT with the other end).
    """
    from planner.ik import solve_numeric

    try:
        other = np.asarray(solve_numeric(pb.arm, pb.target, q_via), dtype=float)
    except PlannerError:
        return q_end
    return min((q_end, other), key=lambda q: float(np.max(np.abs(q - q_via) / pb.v_max)))


def _joint_guess(pb: _Problem, q_end, configurations):
    """Return (normalized variables, via times) of the joint-cost QP through ``configurations``, or None.

    The guess of an IPOPT solve through via points when the reduced problem declines: every
    via point replaced by its configuration (:func:`_ik_configurations`), the same bounds and
    free times, the end fixed at ``q_end``. When that QP's time search fails, the QP once at
    the free times :func:`_move_times` gives (its search started where v_max cannot hold),
    then once at the times of the least cost that search solved (a guess needs no optimal
    times: through configurations next to a joint limit the search's cost is stiff in the
    times and took its budget of solves without converging, the Panda's stretched elbow near its
    limit among them). None without configurations or when all fail (IPOPT then starts from
    the quintic to q_end and the spread times).
    """
    if configurations is None:
        return None
    layout, arm = pb.layout, pb.arm
    lb, ub = bounds(layout, arm, pb.q0, q_end, pb.duration, pb.v_max, pb.a_max, pb.j_max)
    hull = bezier_bounds(layout, arm, pb.q0, q_end)
    best: dict = {}  # the first search's least cost

    def attempts():  # (times, the dict its search keeps its least cost in), lazily: best fills first
        yield [v.t for v in pb.via], best
        yield _move_times(pb, q_end, configurations), None
        if "s" in best:
            yield [float(t) for t in best["s"] * pb.duration], None

    for given, kept in attempts():
        if given is None:
            continue
        via = tuple(
            Via.joint(q, t=t, tol=v.tol if v.kind == "q" else 0.0, stop=v.stop)
            for q, v, t in zip(configurations, pb.via, given, strict=True)
        )
        joint = replace(pb, cost="joint", solver="qp", q_goal=q_end, target=None, kind="q", via=via)
        try:
            x, _, _, _, s = _solve_through(joint, "q", q_end, q_end, (lb, ub), hull, None, {}, best=kept)
        except PlannerError:
            continue
        return x, s
    return None


def _move_times(pb: _Problem, q_end, configurations) -> list[float] | None:
    """Return every via point's time [s] with the free ones placed by the moves at v_max, or None.

    Between two points of given time t_a < t_b (the start, a via point with ``t``, the end)
    the configurations c_0 … c_m+1 (m free via points) are m + 1 moves of τ_k = max_j
    |c_k+1,j − c_k,j| / v_max,j [s] at least; the free via point k ends move k at
    t_a + Σ_{i≤k} τ_i + (k + 1) σ / (m + 1), the slack σ = t_b − t_a − Σ τ shared equally
    (each move next to a stop needs some of it to start or end at rest). None without a v_max,
    without a free via point, or when a run has no slack (no motion through these
    configurations keeps v_max). Measured: the Panda pick-and-place reach of 1.5 s (0 →
    pre-grasp → grasp, moves 1.069 s and 0.246 s at v_max): the time search's start put the
    pre-grasp at 0.76 s, the QP was infeasible there and its search found no start; on 85
    knots it is feasible with the pre-grasp at 1.15–1.2 s (1.16 s here).
    """
    if pb.v_max is None or all(v.t is not None for v in pb.via):
        return None
    points = [pb.q0, *configurations, q_end]
    moves = np.max(np.abs(np.diff(np.array(points), axis=0)) / pb.v_max, axis=1)
    anchors = [(0, 0.0), *((i + 1, v.t) for i, v in enumerate(pb.via) if v.t is not None)]
    anchors.append((len(points) - 1, pb.duration))
    out = np.zeros(len(points))
    for (a, t_a), (b, t_b) in zip(anchors[:-1], anchors[1:], strict=True):
        slack = t_b - t_a - float(np.sum(moves[a:b]))
        if slack <= 0.0:
            return None
        out[a + 1 : b + 1] = t_a + np.cumsum(moves[a:b]) + slack * np.arange(1, b - a + 1) / (b - a)
    return [float(t) for t in out[1:-1]]


def _via_report(pb: _Problem, sol: Solution, s, solver: str, on_knots=()) -> list[dict]:
    """Return each via point's achieved time and errors, checked (NotConverged beyond tolerance).

    Per via: kind, t [s], free, on_knot (a free time put on a knot, :func:`_on_knots`: the
    indices ``on_knots``), tol, rot_tol, stop, error (max_j |q_j(t) − q_v,j| [rad] or
    ‖p(q(t)) − p_v‖ [m]), rot_error [rad] (a pose: the angle of R_vᵀ R), speed and
    acceleration (a stop: max_j |q̇_j(t)| [rad/s], |q̈_j(t)| [rad/s²]), evaluated on the
    exact cubic; beyond tol (or 0) by more than :data:`~planner.trajopt.via.VIA_SLACK`, the
    solve is refused.
    """
    times = np.asarray(s, dtype=float) * pb.duration
    q, qd, qdd, _ = sol.sample(times)
    out = []
    for i, v in enumerate(pb.asked):  # the via points asked for, not those aimed at
        rec: dict[str, Any] = {"kind": v.kind, "t": float(times[i]), "free": v.t is None, "tol": v.tol}
        if v.t is None:
            rec["on_knot"] = i in on_knots
        rec["stop"] = v.stop
        if v.kind == "q":
            rec["error"] = float(np.max(np.abs(q[i] - v.value)))
        else:
            T = pb.arm.fk(q[i])
            p = v.value if v.kind == "position" else v.value[:3, 3]
            rec["error"] = float(np.linalg.norm(T[:3, 3] - p))
            if v.kind == "pose":
                rec["rot_tol"] = v.rot_tol
                rec["rot_error"] = _angle(v.value[:3, :3].T @ T[:3, :3])
        excess = {"error": rec["error"] - v.tol}
        if "rot_error" in rec:
            excess["rot_error"] = rec["rot_error"] - v.rot_tol
        if v.stop:
            rec["speed"], rec["acceleration"] = float(np.max(np.abs(qd[i]))), float(np.max(np.abs(qdd[i])))
            excess.update(speed=rec["speed"], acceleration=rec["acceleration"])
        worst = max(excess, key=lambda key: excess[key])
        if excess[worst] > VIA_SLACK:
            raise NotConverged(
                f"the optimized motion misses via[{i}] ({v.describe()}): its {worst} is "
                f"{rec[worst]:.3g} beyond the tolerance by {excess[worst]:.3g}",
                status="via_missed",
                solver=solver,
            )
        out.append(rec)
    return out


def _angle(R: np.ndarray) -> float:
    """Return the rotation angle [rad] of R, 2 asin(‖R − I‖_F / √8) (accurate near 0 and π)."""
    return float(2.0 * np.arcsin(min(1.0, np.linalg.norm(R - np.eye(3)) / np.sqrt(8.0))))


def _verified(pb: _Problem, layout: Layout, x, end, solver: str, info: dict) -> Solution:
    """Return the solution in physical units, checked exactly.

    Against the joint limits and the rate
    bounds at every time (NotConverged otherwise); its margin and ratios recorded.
    """
    sol = Solution.from_normalized(layout, x, pb.duration)
    lower, upper = checked_limits(pb.arm, pb.q0, end)
    excess = sol.limit_excess(lower, upper)
    _check_limits(excess, "between the knots", solver)
    info["limit_margin"] = -excess
    ratios = sol.rate_ratios(pb.v_max, pb.a_max, pb.j_max)
    _check_rates(ratios, solver)
    info.update({f"{key}_ratio": value for key, value in ratios.items()})
    return sol


def _multipliers(layout: Layout, mult, midpoint) -> dict:
    """Return the multipliers of the variable bounds and of the velocity midpoint rows.

    {"q", "qd", "qdd": (K, n), "jerk": (K − 1, n)}
    and of the velocity midpoint rows "qd_mid" (K − 1, n), as lists (normalized problem).
    """
    out = {
        name: np.asarray(mult[layout.block(b)]).reshape(-1, layout.n).tolist()
        for name, b in (("q", "q"), ("qd", "dq"), ("qdd", "ddq"), ("jerk", "u"))
    }
    out["qd_mid"] = np.asarray(midpoint).tolist()
    return out


def solve(
    arm,
    q0,
    *,
    target=None,
    q_goal=None,
    duration,
    knots: int = 50,
    cost: str = "hand",
    v_max="arm",
    a_max=None,
    j_max=None,
    seed=None,
    solver: str | None = None,
    joint_weight: float = 1e-4,
    via=None,
):
    """Solve the transcription; returns (:class:`Solution`, :class:`~planner.results.OptimumInfo`).

    Same arguments as :func:`min_jerk` (its ``dt`` aside).
    """
    pb = _problem(
        arm, q0, target, q_goal, duration, knots, cost, v_max, a_max, j_max, seed, solver, joint_weight, via
    )
    layout, duration = pb.layout, pb.duration
    info = {"cost_kind": pb.cost, "knots": layout.knots, "duration": duration, "target_kind": pb.kind}
    end, kind, q_end = _fixed_end(pb, info)
    lb, ub = bounds(layout, arm, pb.q0, end, duration, pb.v_max, pb.a_max, pb.j_max)
    hull = bezier_bounds(layout, arm, pb.q0, end)
    vel = velocity_midpoints(layout, duration, pb.v_max)
    info["velocity_midpoints"] = vel is not None
    s = None
    if pb.via:
        failed: dict[int, str] = {}
        try:
            out = _solve_through(pb, kind, end, q_end, (lb, ub), hull, vel, info, failed)
        except SolverError as exc:
            hint = _edge_hint(pb, failed)
            if not hint:
                raise
            raise type(exc)(f"{exc}; {hint}", status=exc.status, solver=exc.solver) from exc
        x, mult, record, f_opt, s = out
    elif pb.solver != "ipopt":
        x, mult, record, f_opt = _solve_qp(pb, lb, ub, hull)
    else:
        x, mult, record, f_opt = _solve_ipopt(pb, kind, end, q_end, (lb, ub), hull, vel, info)
    midpoint = record.pop("midpoint_multipliers")
    record.pop("via_gradient", None)
    info.update(record)
    sol = _verified(pb, layout, x, end, record["solver"], info)
    on_knots = info.pop("via_on_knots", [])
    if s is not None:
        info["via"] = _via_report(pb, sol, s, record["solver"], on_knots)
    info["cost"] = f_opt / duration**5
    info["joint_jerk"] = sol.joint_cost
    info["multipliers"] = _multipliers(layout, mult, midpoint)
    if pb.target is not None:
        goal = pb.target if pb.target.shape == (3,) else pb.target[:3, 3]
        info["target_error"] = float(np.linalg.norm(arm.position(sol.q[-1]) - goal))
    return sol, OptimumInfo(**info)


def min_jerk(
    arm,
    q0,
    *,
    target=None,
    q_goal=None,
    duration,
    knots: int = 50,
    cost: str = "hand",
    v_max="arm",
    a_max=None,
    j_max=None,
    seed=None,
    solver: str | None = None,
    joint_weight: float = 1e-4,
    via=None,
    dt: float | None = None,
) -> Trajectory:
    """Minimum-jerk rest-to-rest trajectory from q0 (module docstring for the problem).

    Parameters
    ----------
    arm : Arm
    q0 : array (n,)
        Start configuration [rad], within the joint limits (at rest).
    target : array (3,) or (4, 4), optional
        Final hand position [m] or pose. Exactly one of ``target`` and ``q_goal``.
    q_goal : array (n,), optional
        Final configuration [rad].
    duration : float
        T [s], in [``MIN_DURATION``, ``MAX_DURATION``] (:mod:`planner._checks`).
    knots : int
        4 ≤ K ≤ ``MAX_KNOTS`` knots, K − 1 intervals of constant jerk.
    cost : ``"hand"`` or ``"joint"``
        ∫‖x⃛‖² dt + w ∫‖q⃛‖² dt (hand), or ∫‖q⃛‖² dt (joint).
    v_max : ``"arm"``, float, array (n,) or None
        Bound on |q̇| [rad/s], in [``MIN_RATE``, ``MAX_RATE``]. Default ``"arm"``: the arm's
        ``v_max`` (a URDF's joint velocity limits, :func:`planner.robots.from_urdf`) when it
        has one, else no bound; None: no bound. It holds at every time: at the knots, and
        between them through the middle Bézier point q̇_k + h q̈_k / 2 of each interval's
        velocity quadratic (linear rows; sufficient, and somewhat conservative at few knots:
        the quadratic peaks at most halfway from the chord to that point). The QP always
        has these rows; IPOPT has them from the start when its initial guess reaches 0.9 v_max
        somewhere, and otherwise adds them and re-solves when its optimum leaves v_max
        between the knots (``info["velocity_midpoints"]``).
    a_max, j_max : float or array (n,), optional
        Bounds on |q̈| [rad/s²] (piecewise linear: at the knots, so everywhere) and |q⃛|
        [rad/s³] (constant per interval), in [``MIN_RATE``, ``MAX_RATE``] (j_max:
        ``MAX_JERK``). The solvers see the rate bounds scaled by 1 − 10⁻⁹
        (``transcription.RATE_MARGIN``), and the returned motion is checked against the
        bounds themselves, exactly: per interval the velocity quadratic's extremum (ends and
        vertex), the acceleration at both ends, the jerk (``info["velocity_ratio"]`` etc.).
        Joint position limits hold everywhere too: at the
        knots, and between them through the Bézier points of each interval (always in the
        QP; IPOPT adds those rows and re-solves when its knot-only optimum comes within
        half of ``transcription.LIMIT_MARGIN`` of a limit between the knots,
        ``info["interval_limits"]`` = "bezier"). The solvers see the limits moved inward by
        that margin (10⁻⁹ rad; IPOPT without its default bound relaxation), and the
        returned motion is checked against the limits themselves, exactly: the range of
        every interval's cubic from the roots of its derivative, and the returned samples.
    seed : Trajectory, optional
        Initial guess, its time axis stretched onto [0, T] and resampled on the knots
        (e.g. a VITE rollout). Without one: the joint quintic to q_goal, or to the
        in-limit IK solution nearest q0 (:func:`planner.ik.solve_numeric`; for ARMAR and a
        pose the closed form's :meth:`~planner.ik.ArmarIK.nearest`). A seed that is an
        IPOPT ``min_jerk`` result with the same knots, cost and target kind also warm-starts
        IPOPT's multipliers from its ``info`` (``info["warm_start"]``).
    solver : ``"qp"``, a qpsolvers backend (``"daqp"``, ``"quadprog"``, ``"osqp"``), or ``"ipopt"``
        Default: ``"qp"`` for the joint cost (convex QPs, one per joint, first available
        of DAQP, quadprog, OSQP; :mod:`planner.trajopt.qp`), IPOPT for the hand cost. With
        the joint cost and a target, the QP fixes the final configuration to that nearest
        IK solution — the exact optimum while the bounds are inactive, since
        720‖Δq‖²/T⁵ is smallest at the nearest configuration — and IPOPT leaves it free
        on the target manifold.
    joint_weight : float
        w [m²/rad²] of the joint regularization of the hand cost (default 1e-4: the
        null-space motion, which the hand does not see, is the smoothest one), in
        [``MIN_WEIGHT``, ``MAX_WEIGHT``].
    via : list of :class:`~planner.trajopt.Via`, optional
        Points the motion passes through, in order (at most ``via.MAX_VIAS``): a
        configuration (n,) within ``tol`` [rad] per joint, a hand position (3,) within
        ``tol`` [m], or a hand pose (4, 4) also within ``rot_tol`` [rad]; at a given time
        t ∈ (0, T) or a free one; with ``stop``, at rest there (:mod:`planner.trajopt.via`;
        put a stop on a knot, t = k T / (K − 1), for the accuracy of the rest of the motion).
        A via at t constrains the exact cubic at t (not the nearest knot). Free times are
        optimized by a nested search over solves at fixed times, each giving the cost's
        exact gradient in the times from the via rows' multipliers (and, for the joint cost
        where no inequality binds, its Hessian: Newton's step, :func:`planner.trajopt.via.search`).
        A stop's cost has a kink at every knot (its jerk is constant per interval): a stop's
        free time may end on a knot, held there by the search and proved a minimum along it by
        the one-sided derivatives (and no lower on a neighbouring knot). The search takes at
        most ``via.budget(r, xtol)`` = r (⌈log₂(1 / xtol)⌉ + 3) solves for r free times to the
        resolution xtol (1e-8 with IPOPT, 1e-10 with the QP, 1e-9 for the reduced problem:
        150, 185 and 165 solves for 5 free times), else raises NotConverged (status
        "via_search") naming the via points whose times it searched; the times returned are
        stationary (the last step of every free time below xtol, the one-sided derivatives of
        a held one of opposite signs), never the best of an unfinished search (except the
        ``on_knot`` times below).
        Configurations go into the joint QP; hand points make the default solver IPOPT. With
        the joint cost, IPOPT solves the small problem on the via configurations
        (:mod:`planner.trajopt.reduced`; Newton's method from the last solve within a time
        search) and the joint QP through them gives the motion, which is the whole NLP's
        optimum when no inequality binds (``info["kkt_joints"]`` = n; ``status`` that of the
        last small solve, "newton" for Newton's); otherwise IPOPT solves the whole
        transcription, started from that joint-cost optimum (or the joint QP through
        numeric-IK configurations of the hand points). The hand cost through equality via
        points (hand positions and configurations of tolerance 0, stops at given times) to a
        hand position or a configuration, without a_max or j_max, is solved from that
        joint-cost optimum (at fixed times; through hand positions, from the hand-space
        minimum jerk through them tracked by IK toward it, :mod:`planner.trajopt.hand_newton`)
        by Newton's method on its KKT system in B-spline
        coordinates, the free times among its variables (:mod:`planner.trajopt.hand_newton`;
        ``info["solver"]`` "newton", ``info["kkt_residual"]`` its stationarity). At given
        times the joint limits are in its system as an active set on the knots and Bézier
        points (``info["interval_limits"]`` "bezier" when an inner Bézier point's bound is
        active), and its answer is a KKT point of the whole NLP with its Bézier rows (every
        bound held, the active ones' multipliers of the right sign); with free times it is
        returned only where the motion is strictly within every bound (every bound multiplier
        0); ``info["multipliers"]`` holds the active knot bounds' multipliers, the others 0.
        Else IPOPT solves the whole NLP as above. The result's
        ``info["via"]`` lists per via point its time t [s], ``free``, ``error`` (max_j |Δq_j|
        [rad] or the hand's distance [m]), ``rot_error`` [rad] (a pose), ``speed`` and
        ``acceleration`` (a stop), all on the exact cubic, and ``info["via_solves"]`` the
        solves of the time search (1 when every time is given, and for Newton's run); a via
        missed by more than ``via.VIA_SLACK`` beyond its tolerance raises NotConverged
        (status "via_missed"). The solvers aim a configuration via point of tolerance below
        ``via.LIMIT_CLEARANCE`` = 5e-7 rad at least that far inside the limits
        (:func:`planner.trajopt.via.aimed`; ``info["via"]`` reports the errors from the one
        asked for). A solver's error through via points names those at the edge of the arm's
        range (joints within 1e-3 rad of a limit; a hand point within 1e-3 m of the proved
        reach, :mod:`planner.kinematics.reach`; a hand point of tolerance whose exact value no IK
        reached). With the joint cost, free configuration via points with a joint within
        1e-3 rad of a limit are put on knots when the time search has not converged in 60
        solves (the cost has a narrow valley at every knot there; ``info["via"]``'s
        ``on_knot``), the other free times searched again.
    dt : float, optional
        Return samples every ≈ dt [s] of the exact piecewise cubic (T/round(T/dt)); dt in
        [``MIN_DT``, ``MAX_DT``] and T / dt + 1 ≤ ``MAX_SAMPLES``, checked before the solve.
        Default: the knots, with ``extras["jerk"]`` the jerk of the interval that starts there.

    Returns
    -------
    Trajectory
        Its piecewise cubic kept (``cubic``): ``at(t)`` evaluates it exactly at any time,
        so the samples' dt need not be chosen in advance. ``result``: an
        :class:`~planner.results.OptimumInfo`; ``info``, its dict view: solver, status,
        iterations, solve_time and build_time [s] (IPOPT: summed
        over its solves, ``solves`` of them, a re-solve with the interval rows; build is 0
        when the solver was reused in this process, the load time when another process
        had built it (:func:`planner.trajopt.nlp.hand_nlp` keeps built NLPs on disk); the
        first hand-cost build of an arm on a machine also compiles its derivatives,
        ~10 s), derivatives (IPOPT: "compiled" or
        "interpreted", :mod:`planner.trajopt.nlp`), warm_start, constraint_multipliers
        (IPOPT's λ_g, normalized problem), cost (the minimized objective, physical
        units: rad²/s⁵ or m²/s⁵), joint_jerk, hand_jerk (hand cost: ∫‖x⃛‖² dt by the
        Gauss rule), target_error [m], seed_cost (when the seed is feasible), and
        multipliers {"q", "qd", "qdd": (K, n), "jerk": (K − 1, n)} of the variable bounds
        and "qd_mid" (K − 1, n) of the velocity midpoint rows (normalized problem; > 0 at an
        active upper bound, < 0 at a lower one; the fixed start, rest and end show up as
        nonzero too; the QP's interval 0 has no row), limit_margin [rad] (the smallest
        distance of the piecewise cubic to a joint limit at any time, ≥ 0, exact),
        velocity_midpoints (whether those rows were imposed), velocity_ratio,
        acceleration_ratio, jerk_ratio (max over joints and all times of |q̇_j| / v_max,j,
        |q̈_j| / a_max,j, |q⃛_j| / j_max,j, ≤ 1, exact; None for a bound not given).

    A feasible seed is never improved into something worse: a seed that satisfies the
    transcription (e.g. another ``min_jerk`` result on the same knots, ``dt=None``) has
    cost ≥ the returned one. The QP is convex (its optimum is global); IPOPT's answer
    is compared with the seed's cost and :class:`NotConverged` is raised if worse.

    Raises
    ------
    InvalidInput
        Every argument is validated (:mod:`planner._checks`) before any allocation or
        solve: bad shapes, types or values, numbers out of their documented ranges, q0 or
        q_goal out of limits, both or neither of target / q_goal, a hand cost with a QP
        solver, a seed that is not a Trajectory of n joints; via points of another arm,
        outside the limits or (0, T), out of order, or of the hand with a QP solver.
    Unreachable
        No in-limit configuration reaches the target (from the IK seed), or an exact hand
        via point (tolerances 0; with a seed too), the message naming it (``via[i]``, the
        error's ``index``); where the IK finds none without proving it, NotConverged. A hand
        via point whose IK fails and which lies farther from the shoulder than the arm's
        proved reach (:func:`planner.kinematics.reach.reach_bound`) by more than its tolerance
        is Unreachable too, the message giving both distances.
    InfeasibleProblem
        The bounds cannot hold (e.g. a duration too short for v_max); ``status`` is the solver's.
    NotConverged
        The solver stopped without an accepted solution, or its motion leaves the joint
        limits or exceeds v_max, a_max or j_max somewhere (``status`` "limits_violated";
        not seen in the tests: the margins exceed the solvers' residuals by orders of
        magnitude).
    """
    if dt is not None:
        dt = check_positive(dt, "dt [s]", min=MIN_DT, max=MAX_DT)
        check_samples(_duration(duration), "min_jerk samples", dt=dt)
    sol, info = solve(
        arm,
        q0,
        target=target,
        q_goal=q_goal,
        duration=duration,
        knots=knots,
        cost=cost,
        v_max=v_max,
        a_max=a_max,
        j_max=j_max,
        seed=seed,
        solver=solver,
        joint_weight=joint_weight,
        via=via,
    )
    if dt is None:
        t = sol.times
        q, qd, qdd = sol.q, sol.qd, sol.qdd
        jerk = np.vstack([sol.jerk, sol.jerk[-1:]])
        return Trajectory(t, q, qd=qd, qdd=qdd, arm=arm, info=info, extras={"jerk": jerk}, cubic=sol)
    t = np.linspace(0.0, sol.duration, max(int(round(sol.duration / dt)), 1) + 1)
    q, qd, qdd, jerk = sol.sample(t)
    lower, upper = checked_limits(arm, q[0], q[-1])
    _check_limits(float(max(np.max(q - upper), np.max(lower - q))), "at the samples", info.solver)
    return Trajectory(t, q, qd=qd, qdd=qdd, arm=arm, info=info, extras={"jerk": jerk}, cubic=sol)
