"""``plan``: seed → optimize → time → certify, for a start and a goal among obstacles.

1. **goal** (:mod:`planner.planning.goals`): the goal configuration, or the free IK solutions
   of a hand pose, nearest to the start first;
2. **seed** (:mod:`planner.planning.seed`): a proven-free polyline from the start to one of them
   (RRT-Connect on proven segments, shortcut);
3. **optimize** (:mod:`planner.planning.optimize`): from the polyline's stop-at-every-vertex
   motion (:mod:`planner.planning.polyline`), the minimum joint squared jerk on uniform knots
   with proxy clearance rows at the knots and between them (a sequential QP);
4. **time** (:mod:`planner.planning.timing`): the shortest duration within the velocity,
   acceleration and jerk limits, exactly;
5. **certify** (:meth:`planner.collision.CollisionModel.certify`): a proven bound on the exact
   clearance over the whole motion. Where it fails at t*, rows are added at t* (and about it,
   with the required clearance raised) and the optimizer runs again from where it was, at most
   ``cuts`` times. If it still fails, or the optimizer does, the seed's own motion — on the
   proven polyline — is timed and certified instead (``PlanInfo.status`` "fallback"). A motion
   whose certificate fails is never returned.

Through via points with a stop (``via=``), stages 1–5 run for each leg between them (each on
its own collision model when ``scene`` is a list), and the legs are joined by
:mod:`planner.planning.stops`, each certified again as slowed onto the joined grid.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner._checks import (
    MAX_DT,
    MAX_DURATION,
    MAX_JERK,
    MAX_LENGTH,
    MAX_MAGNITUDE,
    MIN_DT,
    MIN_DURATION,
    as_pose,
    as_rates,
    check_count,
    check_instance,
    check_number,
    check_positive,
    check_samples,
)
from planner.errors import InfeasibleProblem, InvalidInput, NotConverged, PlannerError
from planner.planning.goals import check_endpoint, goal_configurations
from planner.planning.optimize import ClearanceQP, sample_basis
from planner.planning.polyline import allocate, polyline_states
from planner.planning.seed import seed_path
from planner.planning.segments import Segments
from planner.planning.stops import join, stop_targets
from planner.planning.timing import shortest_duration
from planner.results import PlanInfo
from planner.robots.arm import Arm
from planner.trajectory import Trajectory
from planner.trajopt.transcription import Layout, Solution, checked_limits

__all__ = ["plan"]

#: Intervals of the optimizer's cubic per polyline edge, and their bounds.
_INTERVALS_PER_EDGE = 5
_MIN_INTERVALS = 24
_MAX_INTERVALS = 40
#: [m] The seed's edges are proven this far above the margin (or half the way to the start's
#: and goal's clearance when that is less), so that the certificate of its motion has room.
_EDGE_CLEARANCE = 0.001
#: [m] The lazy search screens its edges with the margin this far above the edges' target.
_SCREEN_CLEARANCE = 0.002


def _rates(value, arm: Arm, name: str, *, cap: float = 1e4):
    """None, or per-joint limits (n,); ``"arm"`` for v_max takes the arm's (None when it has none)."""
    if isinstance(value, str) and value == "arm":
        return None if arm.v_max is None else as_rates(arm.v_max, arm.n, f"{name} (the arm's)")
    return None if value is None else as_rates(value, arm.n, name, max=cap)


def _goal(arm: Arm, goal) -> np.ndarray:
    """Return the goal checked: a configuration (n,) or a hand pose (4, 4)."""
    shape = np.shape(goal)
    if shape == (4, 4):
        return as_pose(goal, "goal (a hand pose)", bound=MAX_MAGNITUDE)
    if shape == (arm.n,):
        return arm.check_q(goal, "goal")
    raise InvalidInput(
        f"goal: expected a configuration ({arm.n},) [rad] or a hand pose (4, 4), got shape {shape}"
    )


def _model(arm: Arm, scene, margin: float):
    """Return the CollisionModel of ``scene`` (a Scene or None), or ``scene`` when it is one."""
    from planner.collision.model import CollisionModel

    if isinstance(scene, CollisionModel):
        if scene.arm is not arm:
            raise InvalidInput("scene: a CollisionModel given as the scene must be of the same arm")
        if scene.margin != margin:
            raise InvalidInput(
                f"margin: the CollisionModel given as the scene has margin {scene.margin:g} m, "
                f"not {margin:g} m"
            )
        return scene
    return CollisionModel(arm, scene, margin=margin)


class _Attempt:
    """A timed, limit-checked, certified motion and its certificate."""

    def __init__(self, sol: Solution, certificate):
        self.sol, self.certificate = sol, certificate


def _solution(layout: Layout, states, rates: dict, arm: Arm, q0, q_goal) -> Solution:
    """Return the Solution of normalized states at the shortest duration (NotConverged off limits)."""
    x = layout.stack(*states)
    T = shortest_duration(layout, x, min_duration=MIN_DURATION, **rates)
    if T > MAX_DURATION:
        raise NotConverged(f"the motion needs {T:.4g} s, beyond {MAX_DURATION:g} s", status="too_long")
    sol = Solution.from_normalized(layout, x, T)
    excess = sol.limit_excess(*checked_limits(arm, q0, q_goal))
    ratios = sol.rate_ratios(rates["v_max"], rates["a_max"], rates["j_max"])
    over = {k: r for k, r in ratios.items() if r is not None and r > 1.0}
    if excess > 0 or over:
        raise NotConverged(
            f"the timed motion leaves its limits (position excess {excess:.3g} rad, ratios {over})",
            status="limits_violated",
        )
    return sol


def _trajectory(arm: Arm, sol: Solution, info: PlanInfo, dt: float | None) -> Trajectory:
    """Return the result: samples at the knots (or every dt at most), the cubic kept."""
    if dt is None:
        t, q, qd, qdd = sol.times, sol.q, sol.qd, sol.qdd
        jerk = np.vstack([sol.jerk, sol.jerk[-1:]])
    else:
        check_samples(sol.duration, "plan samples", dt=dt)
        t = np.linspace(0.0, sol.duration, max(int(np.ceil(sol.duration / dt - 1e-9)), 1) + 1)
        q, qd, qdd, jerk = sol.sample(t)
    return Trajectory(t, q, qd=qd, qdd=qdd, arm=arm, info=info, extras={"jerk": jerk}, cubic=sol)


def _certified(model, arm: Arm, sol: Solution, tol: float) -> tuple[Any, float]:
    """Return the Certificate of the motion of ``sol`` and the seconds it took."""
    start = time.perf_counter()
    traj = Trajectory(sol.times, sol.q, qd=sol.qd, qdd=sol.qdd, cubic=sol)
    cert = model.certify(traj, tol=tol)
    return cert, time.perf_counter() - start


def _states(U: np.ndarray, q0: np.ndarray, q_goal: np.ndarray, K: int):
    """Return the knot states (Q, Q', Q'', U) of jerks U from q0 (the end set to q_goal, at rest)."""
    from planner.trajopt.qp import propagation

    Gq, Gv, Ga = propagation(K)
    Q, dQ, ddQ = q0 + Gq @ U, Gv @ U, Ga @ U
    Q[-1], dQ[-1], ddQ[-1] = q_goal, 0.0, 0.0
    dQ[0], ddQ[0] = 0.0, 0.0
    return Q, dQ, ddQ, U


def plan(
    arm,
    scene,
    start,
    goal,
    *,
    margin: float = 0.0,
    clearance: float = 0.005,
    seed: int = 0,
    time_limit: float = 60.0,
    v_max="arm",
    a_max=None,
    j_max=None,
    max_iterations: int = 20_000,
    step: float = 1.0,
    shortcuts: int = 50,
    cuts: int = 3,
    optimize: bool = True,
    tol: float = 1e-3,
    dt: float | None = None,
    via=None,
) -> Trajectory:
    """Plan a certified, collision-free, minimum-jerk, rest-to-rest motion from start to goal.

    The pipeline of :mod:`planner.planning.pipeline`: goal configurations, a proven-free seed
    polyline (RRT-Connect), the minimum joint squared jerk ∫ ‖q⃛‖² dt with proxy clearance
    rows (a sequential QP, the cost of :func:`planner.trajopt.min_jerk` with
    ``cost="joint"``), the shortest duration within the limits, and the certificate of the
    exact model over the whole motion.

    Parameters
    ----------
    arm : planner.robots.Arm
        An arm with collision geometry (``planner.robots.from_urdf(..., srdf=..., spheres=...)``).
    scene : planner.collision.Scene, planner.collision.CollisionModel, None, or a list of them
        The obstacles in the arm's base frame (None: the arm alone, self-collision only). A
        CollisionModel of the same arm and margin is used as it is (reuse it across plans).
        With ``via``, a list of len(via) + 1 of them gives each leg its own (e.g. an object
        carried between two stops: :func:`planner.collision.attach`); a CollisionModel in the
        list may then be of another arm with the same chain (joints, limits and tip).
    start : array (n,)
        [rad] The start configuration, within the limits and free.
    goal : array (n,) or (4, 4)
        A goal configuration [rad], or a hand pose (base frame, [m]): its goal configurations
        come from the closed-form IK's feasible intervals where the arm has one (else numeric
        IK), the free ones nearest to the start first.
    margin : float
        [m] The exact clearance required at every time, 0 ≤ margin ≤ 100.
    clearance : float
        [m] Extra proxy clearance the optimizer asks at its samples (so that the certificate,
        which covers the time between them, holds), 0 ≤ clearance ≤ 100.
    seed : int
        Seed of every random draw (the IK starts, RRT-Connect, the shortcuts): the same seed
        gives the same trajectory.
    time_limit : float
        [s] A last stop for the seed search (NotConverged when it is reached). The answer does
        not depend on it otherwise: the search runs on an iteration budget.
    v_max : "arm", None or array (n,)
        [rad/s] Velocity limits (default the URDF's).
    a_max, j_max : None or array (n,)
        [rad/s², rad/s³] Acceleration and jerk limits, where given.
    max_iterations : int
        RRT-Connect's iteration budget.
    step : float
        [rad] RRT-Connect's extension length.
    shortcuts : int
        Random shortcut attempts on the seed polyline.
    cuts : int
        Most cutting-plane rounds (re-solves after a failed certificate), 0 … 20.
    optimize : bool
        False skips the optimizer: the certified seed motion is returned (status "fallback").
    tol : float
        [m] Accuracy of the certificate's ``min_clearance``.
    dt : float, optional
        [s] Sample the result every dt at most (evenly, both ends included; MIN_DT … MAX_DT);
        default: at the knots.
    via : list of planner.trajopt.Via, optional
        Via points where the arm stops (``Via.joint(q, stop=True)`` or ``Via.hand(T, stop=True)``
        with T a (4, 4) pose, ``t`` None), in order: the motion is the legs start → via[0] →
        … → goal, each planned and certified as above (a pose's configuration from the same
        goal IK as a pose goal, nearest to the leg's start), joined into one trajectory at rest
        at each via point (:mod:`planner.planning.stops`: a leg may be slowed, by at most a
        few per cent usually, so that all share one knot grid). ``result.legs`` says when
        each is reached. A via point without a stop, with a time, or a hand position only is
        refused (InvalidInput).

    Returns
    -------
    Trajectory
        Sampled at its knots (or every ``dt``), its exact piecewise cubic kept (``at(t)`` evaluates it at any
        time), at rest at both ends; ``result`` a :class:`~planner.results.PlanInfo` with the
        certificate. Within the position limits and v_max, a_max, j_max at every time (exact
        ranges of the cubic), certified collision-free on the exact model with the margin
        (with ``via``: each leg on its own model, the certificate of every leg kept).

    Raises
    ------
    InvalidInput
        Bad arguments: shapes, ranges, an arm without geometry.
    InfeasibleProblem
        The start or the goal configuration is outside the limits or in collision; no rate
        limit given (nothing sets the duration).
    Unreachable
        A goal pose with no IK solution within the limits, or none of them free.
    NotConverged
        The seed search ran out of iterations or time, or neither the optimized motion nor the
        seed's could be certified; the message says what was tried.
    """
    clock = time.perf_counter()
    check_instance(arm, "arm", Arm, "a planner.robots.Arm")
    q0 = arm.check_q(start, "start")
    goal_target = _goal(arm, goal)
    margin = check_number(margin, "margin [m]", min=0.0, max=MAX_LENGTH)
    clearance = check_number(clearance, "clearance [m]", min=0.0, max=MAX_LENGTH)
    seed = check_count(seed, "seed", min=0, cap=2**63 - 1)
    time_limit = check_positive(time_limit, "time_limit [s]", max=MAX_DURATION)
    rates = {
        "v_max": _rates(v_max, arm, "v_max [rad/s]"),
        "a_max": _rates(a_max, arm, "a_max [rad/s²]"),
        "j_max": _rates(j_max, arm, "j_max [rad/s³]", cap=MAX_JERK),
    }
    max_iterations = check_count(max_iterations, "max_iterations", min=1, cap=10_000_000)
    step = check_positive(step, "step [rad]", max=MAX_MAGNITUDE)
    shortcuts = check_count(shortcuts, "shortcuts", min=0, cap=100_000)
    cuts = check_count(cuts, "cuts", min=0, cap=20)
    tol = check_positive(tol, "tol [m]", min=1e-9, max=MAX_LENGTH)
    if dt is not None:
        dt = check_positive(dt, "dt [s]", min=MIN_DT, max=MAX_DT)
    if not isinstance(optimize, bool):
        raise InvalidInput(f"optimize: expected True or False, got {optimize!r}")
    if all(r is None for r in rates.values()):
        raise InfeasibleProblem(
            "no velocity, acceleration or jerk limit is given, so nothing sets the duration: give "
            "v_max (or an arm whose URDF has velocity limits), a_max or j_max",
            status="no_limits",
        )
    stops = stop_targets(arm, via)
    models = _models(arm, scene, margin, len(stops) + 1)
    options: dict[str, Any] = {
        "rates": rates,
        "margin": margin,
        "clearance": clearance,
        "seed": seed,
        "deadline": clock + time_limit,
        "max_iterations": max_iterations,
        "step": step,
        "shortcuts": shortcuts,
        "cuts": cuts,
        "optimize": optimize,
        "tol": tol,
    }
    legs = []
    rng = np.random.default_rng(seed)
    q = q0
    for i, (model, target) in enumerate(zip(models, [*stops, goal_target], strict=True)):
        what = (
            ("start", "goal")
            if not stops
            else ("start" if i == 0 else f"via[{i - 1}]", "goal" if i == len(stops) else f"via[{i}]")
        )
        legs.append(_leg(model, arm, q, target, rng=rng, names=what, **options))
        q = legs[-1].q_goal
    if len(legs) == 1:
        leg = legs[0]
        info = _leg_info(leg, margin, clearance, seed, leg.sol, leg.certificate, clock)
        return _trajectory(arm, leg.sol, info, dt)
    return _joined(arm, legs, options, dt, clock)


def _same_kinematics(a: Arm, b: Arm) -> bool:
    """Whether arms a and b have the same chain (joints, limits, tip), whatever their geometry."""
    if a is b:
        return True
    if a.n != b.n or not np.allclose(a.tip_placement, b.tip_placement, rtol=0.0, atol=1e-12):
        return False
    if not (np.array_equal(a.lower, b.lower) and np.array_equal(a.upper, b.upper)):
        return False
    return all(
        np.allclose(j.placement, k.placement, rtol=0.0, atol=1e-12)
        and np.allclose(j.axis, k.axis, rtol=0.0, atol=1e-12)
        and j.revolute == k.revolute
        for j, k in zip(a.joints, b.joints, strict=True)
    )


def _models(arm: Arm, scene, margin: float, legs: int) -> list:
    """Return the CollisionModel of each leg: one scene for all, or a list of ``legs`` of them."""
    from planner.collision.model import CollisionModel

    if not isinstance(scene, (list, tuple)):
        model = _model(arm, scene, margin)
        return [model] * legs
    if len(scene) != legs:
        raise InvalidInput(
            f"scene: a list of scenes has one per leg (len(via) + 1 = {legs}), got {len(scene)}"
        )
    out = []
    for i, item in enumerate(scene):
        if isinstance(item, CollisionModel) and item.arm is not arm:
            if not _same_kinematics(item.arm, arm):
                raise InvalidInput(
                    f"scene[{i}]: its CollisionModel's arm has another chain than the arm planned for"
                )
            if item.margin != margin:
                raise InvalidInput(
                    f"margin: scene[{i}]'s CollisionModel has margin {item.margin:g} m, not {margin:g} m"
                )
            out.append(item)
        else:
            out.append(_model(arm, item, margin))
    return out


@dataclass
class _Leg:
    """One rest-to-rest leg: its certified motion and what the pipeline recorded on the way."""

    model: Any
    limits: tuple
    q0: np.ndarray
    q_goal: np.ndarray
    sol: Solution
    certificate: Any
    seed_sol: Solution
    status: str
    reason: str
    iterations: int
    rounds: int
    source: str
    candidates: int
    path: Any
    vertices: int
    evaluations: int
    knots: int
    goal_time: float
    seed_time: float
    optimize_time: float
    certify_time: float


def _leg(
    model,
    arm: Arm,
    q0: np.ndarray,
    target: np.ndarray,
    *,
    rng: np.random.Generator,
    names: tuple[str, str],
    rates: dict,
    margin: float,
    clearance: float,
    seed: int,
    deadline: float,
    max_iterations: int,
    step: float,
    shortcuts: int,
    cuts: int,
    optimize: bool,
    tol: float,
) -> _Leg:
    """Plan one leg from q0 to ``target`` on ``model`` (the module's stages 1–5)."""
    clock = time.perf_counter()
    check_endpoint(model, q0, names[0])
    goals, source, candidates = goal_configurations(model, q0, target, seed=seed, what=names[1])
    goal_time = time.perf_counter() - clock

    tick = time.perf_counter()
    segments = Segments(model)
    ends = min(segments.clearance_bound(q) for q in (q0, *goals))
    if ends < margin:
        raise NotConverged(
            f"the clearance bound at the {names[0]} or {names[1]}, {ends:.3g} m, is below the margin "
            f"{margin:g} m (the exact clearance is within the exact distance's tolerance of it): no "
            "segment from there can be proven; lower the margin",
            status="unproven_ends",
        )
    segments.target = margin + min(_EDGE_CLEARANCE, 0.5 * (ends - margin))
    path = seed_path(
        segments,
        q0,
        goals,
        rng=rng,
        step=step,
        max_iterations=max_iterations,
        shortcuts=shortcuts,
        deadline=deadline,
        screen_margin=segments.target + _SCREEN_CLEARANCE,
    )
    q_goal = goals[path.goal]
    seed_time = time.perf_counter() - tick

    vertices = path.vertices
    edges = vertices.shape[0] - 1
    total = int(np.clip(_INTERVALS_PER_EDGE * edges, _MIN_INTERVALS, _MAX_INTERVALS))
    counts = allocate(vertices, total, weights=rates["v_max"])
    K = int(counts.sum()) + 1
    layout = Layout(arm.n, K)
    seed_states = polyline_states(vertices, counts)

    tick = time.perf_counter()
    certify_time = 0.0
    chosen, reason, sqp_iterations, rounds = None, "", 0, 0
    if optimize:
        chosen, reason, sqp_iterations, rounds, certify_time = _optimized(
            model,
            arm,
            layout,
            q0,
            q_goal,
            seed_states,
            rates,
            clearance=margin + clearance,
            cuts=cuts,
            tol=tol,
        )
    else:
        reason = "optimize=False"
    optimize_time = time.perf_counter() - tick - certify_time
    seed_sol = _solution(layout, seed_states, rates, arm, q0, q_goal)
    status = "optimized"
    if chosen is None:
        status = "fallback"
        cert, spent = _certified(model, arm, seed_sol, tol)
        certify_time += spent
        if not cert.ok:
            raise NotConverged(
                f"no certified motion from the {names[0]} to the {names[1]}: the optimizer gave none "
                f"({reason}) and the seed polyline's motion was refused by the certificate ({cert.reason})",
                status="uncertified",
                solver="sqp-daqp",
            )
        chosen = _Attempt(seed_sol, cert)
    return _Leg(
        model=model,
        limits=(rates["v_max"], rates["a_max"], rates["j_max"]),
        q0=q0,
        q_goal=q_goal,
        sol=chosen.sol,
        certificate=chosen.certificate,
        seed_sol=seed_sol,
        status=status,
        reason=reason,
        iterations=sqp_iterations,
        rounds=rounds,
        source=source,
        candidates=candidates,
        path=path,
        vertices=int(vertices.shape[0]),
        evaluations=segments.evaluations,
        knots=K,
        goal_time=goal_time,
        seed_time=seed_time,
        optimize_time=optimize_time,
        certify_time=certify_time,
    )


def _certificate_record(model, cert) -> dict:
    """Return a Certificate as PlanInfo's JSON data."""
    return {
        "ok": bool(cert.ok),
        "min_clearance": float(cert.min_clearance),
        "margin": float(cert.margin),
        "tol": float(cert.tol),
        "evaluations": int(cert.evaluations),
        "windows": int(len(cert.window_bounds)),
        "pair": cert.pair,
        "pair_names": None if cert.pair is None else list(model.pairs[cert.pair].names),
    }


def _leg_info(leg: _Leg, margin: float, clearance: float, seed: int, sol, cert, clock: float) -> PlanInfo:
    """Return the PlanInfo of a one-leg plan (motion ``sol``, certificate ``cert``)."""
    arm = leg.model.arm
    lower, upper = checked_limits(arm, leg.q0, leg.q_goal)
    ratios = sol.rate_ratios(*leg.limits)
    return PlanInfo(
        status=leg.status,
        iterations=leg.iterations,
        solver="sqp-daqp",
        fallback_reason=None if leg.status == "optimized" else leg.reason,
        margin=margin,
        clearance=clearance,
        duration=sol.duration,
        knots=leg.knots,
        cost=sol.joint_cost,
        seed_cost=leg.seed_sol.joint_cost,
        velocity_ratio=ratios["velocity"],
        acceleration_ratio=ratios["acceleration"],
        jerk_ratio=ratios["jerk"],
        limit_margin=-sol.limit_excess(lower, upper),
        min_clearance=float(cert.min_clearance),
        certificate=_certificate_record(leg.model, cert),
        goal_source=leg.source,
        goal_candidates=leg.candidates,
        goal=leg.q_goal.tolist(),
        seed_iterations=leg.path.iterations,
        seed_nodes=leg.path.nodes,
        seed_vertices=leg.vertices,
        seed_lazy=leg.path.lazy,
        seed_evaluations=leg.evaluations,
        cuts=leg.rounds,
        rng_seed=seed,
        goal_time=leg.goal_time,
        seed_time=leg.seed_time,
        optimize_time=leg.optimize_time,
        certify_time=leg.certify_time,
        planning_time=time.perf_counter() - clock,
    )


def _joined(arm: Arm, legs: list[_Leg], options: dict, dt: float | None, clock: float) -> Trajectory:
    """Join the legs (:func:`planner.planning.stops.join`), certify each slowed leg, return the motion."""
    rates = options["rates"]
    joined, slowed, first = join([leg.sol for leg in legs])
    tick = time.perf_counter()
    certs = []
    for i, (leg, sol) in enumerate(zip(legs, slowed, strict=True)):
        cert, _ = _certified(leg.model, arm, sol, options["tol"])
        if not cert.ok:
            raise NotConverged(
                f"leg {i} slowed onto the joined grid lost its certificate ({cert.reason})",
                status="uncertified",
                solver="sqp-daqp",
            )
        certs.append(cert)
    join_certify = time.perf_counter() - tick
    worst = int(np.argmin([c.min_clearance for c in certs]))
    record = _certificate_record(legs[worst].model, certs[worst])
    record.update(
        evaluations=int(sum(c.evaluations for c in certs)),
        windows=int(sum(len(c.window_bounds) for c in certs)),
        leg=worst,
    )
    limits = (rates["v_max"], rates["a_max"], rates["j_max"])
    ratios = joined.rate_ratios(*limits)
    margin_q = min(
        -s.limit_excess(*checked_limits(arm, leg.q0, leg.q_goal)) for leg, s in zip(legs, slowed, strict=True)
    )
    fallback = [f"leg {i}: {leg.reason}" for i, leg in enumerate(legs) if leg.status != "optimized"]
    times = joined.times
    records = [
        {
            "status": leg.status,
            "start_time": float(times[first[i]]),
            "end_time": float(times[first[i + 1]]),
            "duration": float(s.duration),
            "shortest_duration": float(leg.sol.duration),
            "knots": int(leg.knots),
            "goal": leg.q_goal.tolist(),
            "goal_source": leg.source,
            "min_clearance": float(c.min_clearance),
            "cuts": int(leg.rounds),
        }
        for i, (leg, s, c) in enumerate(zip(legs, slowed, certs, strict=True))
    ]
    last = legs[-1]
    info = PlanInfo(
        status="optimized" if not fallback else "fallback",
        iterations=sum(leg.iterations for leg in legs),
        solver="sqp-daqp",
        fallback_reason="; ".join(fallback) or None,
        margin=options["margin"],
        clearance=options["clearance"],
        duration=joined.duration,
        knots=int(joined.q.shape[0]),
        cost=joined.joint_cost,
        seed_cost=float(sum(leg.seed_sol.joint_cost for leg in legs)),
        velocity_ratio=ratios["velocity"],
        acceleration_ratio=ratios["acceleration"],
        jerk_ratio=ratios["jerk"],
        limit_margin=float(margin_q),
        min_clearance=float(certs[worst].min_clearance),
        certificate=record,
        goal_source=last.source,
        goal_candidates=last.candidates,
        goal=last.q_goal.tolist(),
        seed_iterations=sum(leg.path.iterations for leg in legs),
        seed_nodes=sum(leg.path.nodes for leg in legs),
        seed_vertices=sum(leg.vertices for leg in legs),
        seed_lazy=any(leg.path.lazy for leg in legs),
        seed_evaluations=sum(leg.evaluations for leg in legs),
        cuts=sum(leg.rounds for leg in legs),
        rng_seed=options["seed"],
        goal_time=sum(leg.goal_time for leg in legs),
        seed_time=sum(leg.seed_time for leg in legs),
        optimize_time=sum(leg.optimize_time for leg in legs),
        certify_time=sum(leg.certify_time for leg in legs) + join_certify,
        planning_time=time.perf_counter() - clock,
        legs=records,
    )
    if dt is not None:
        return _trajectory(arm, joined, info, dt)
    # the legs' own knots (every m_i-th knot of the joined grid), the joins once
    index = np.unique(
        np.concatenate(
            [
                first[i] + (first[i + 1] - first[i]) // (leg.knots - 1) * np.arange(leg.knots)
                for i, leg in enumerate(legs)
            ]
        )
    )
    jerk = np.vstack([joined.jerk, joined.jerk[-1:]])[index]
    return Trajectory(
        times[index],
        joined.q[index],
        qd=joined.qd[index],
        qdd=joined.qdd[index],
        arm=arm,
        info=info,
        extras={"jerk": jerk},
        cubic=joined,
    )


def _optimized(model, arm, layout, q0, q_goal, seed_states, rates, *, clearance, cuts, tol):
    """Run the optimizer and the cuts: (attempt or None, reason, iterations, cuts, certify time [s])."""
    K = layout.knots
    qp = ClearanceQP(model, K, q0, q_goal, clearance=clearance)
    U_seed = seed_states[3]
    d_seed = qp.proxy_distances(qp.positions(U_seed))
    qp.required(d_seed)
    U, iterations, certify_time = U_seed, 0, 0.0
    reason = ""
    for round_ in range(cuts + 1):
        try:
            res = qp.solve(U)
        except PlannerError as exc:
            return None, f"the sequential QP failed: {exc}", iterations, round_, certify_time
        iterations += res.iterations
        if res.violation > 2e-4:
            return (
                None,
                f"the sequential QP ended {res.status} ({res.violation:.3g} m short)",
                iterations,
                round_,
                certify_time,
            )
        U = res.U
        try:
            sol = _solution(layout, _states(U, q0, q_goal, K), rates, arm, q0, q_goal)
        except PlannerError as exc:
            return None, str(exc), iterations, round_, certify_time
        cert, spent = _certified(model, arm, sol, tol)
        certify_time += spent
        if cert.ok:
            return _Attempt(sol, cert), "", iterations, round_, certify_time
        reason = f"the optimized motion's certificate failed after {round_} cuts: {cert.reason}"
        if round_ == cuts:
            break
        s_fail = float(cert.t_fail) / sol.duration
        width = 0.5 / (K - 1)
        s_new = np.clip(s_fail + width * np.linspace(-1.0, 1.0, 5), 1e-6, 1.0 - 1e-6)
        seed_q = q0 + sample_basis(K, s_new) @ U_seed
        d_new = qp.proxy_distances(seed_q)
        qp.add_samples(s_new, d_new, raise_by=0.002 * (round_ + 1))
    return None, reason, iterations, cuts, certify_time
