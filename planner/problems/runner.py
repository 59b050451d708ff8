"""Run a problem: every controller, the optimal baseline and its retimed version.

The metrics of each row, and the check against the file's expectations.

Rows of a reach problem:

* one per ``[[controller]]``: a VITE rollout (Hersch & Billard eqs 6–12,
  :class:`planner.control.MultiReferential`), or ``kind="humanlike"``: the joint-space
  minimum-jerk motion to the human-like IK posture (Asfour & Dillmann Sec. IV) of the
  final target;
* ``optimal``: :func:`planner.trajopt.min_jerk` with the same start, final target and
  joint limits, lasting ``optimizer.duration`` (default: the duration of the reference
  controller's rollout), seeded with that rollout;
* ``optimal-retimed``: that path retimed time-optimally under ``limits.v_max`` and
  ``limits.a_max`` (:func:`planner.timing.retime`), when the limits are given.

Every row is sampled every ``vite.dt`` (the optimizer's piecewise cubic and the retimed
path are resampled on that step), so that the finite-difference metrics compare like
with like.

Rows of a follow problem: one per ``kind="follow"`` controller
(:meth:`planner.ik.ArmarIK.follow`), and ``retimed``: the first follower's path retimed.

Rows of a task problem (``[[via]]`` or ``[pick_place]``, :mod:`planner.problems.tasks`):
``optimal``, :func:`planner.trajopt.min_jerk` through the task's via points (obstacle-free; on a
finer grid when the task's is infeasible, :func:`planner.problems.tasks.optimal`),
and, with a ``[scene]``, ``planned``: the collision-free motion of the hook
:func:`planner.problems.tasks.plan_task` (absent when the hook returns None). No gap: the
row is the optimum; ``via_error_max`` is the largest miss of a via point (module list below).

Metrics of every row (:mod:`planner.metrics`):

* ``converged``: the hand ends within 1 mm of the final target;
* ``time`` to converge [s] (the hand stays within 1 mm afterwards), ``duration`` [s];
* ``straightness``; hand squared jerk ``jerk`` = ∫₀ᵀ‖x⃛‖² dt [m²/s⁵] by the rule of the
  optimality gap (start padded with rest, end not padded, perturbation kicks removed:
  :mod:`planner.trajopt.gap`); ``normalized_jerk`` √(½ J T⁵ / L²) of that J (L without
  the kicks);
* smoothness: ``ldlj`` (log dimensionless jerk, path-length scale, the same J) and
  ``sparc`` (spectral arc length of the hand speed, kicks removed; ``None`` when the
  samples are more than 0.05 s apart, below its 10 Hz cut-off)
  (:func:`planner.metrics.ldlj`, :func:`planner.metrics.sparc`);
* ``path_deviation_mm``: the largest distance [mm] of the row's hand samples from the
  ``optimal`` row's hand path (:func:`planner.metrics.path_distance`; ``None`` without
  that row, and for a follow problem);
* ``duration_ratio``: the row's duration / the ``optimal-retimed`` row's (the
  time-optimal motion along the optimum's path under ``limits``; ``None`` without it);
* ``limit_margin`` [rad] (< 0: a limit is exceeded); ``limit_hits``: steps at which the
  closed-form projection saturated a joint at its limit (the velocity discontinuity of
  Hersch & Billard Fig. 7); ``limit_violation``: a hit, or a margin below −1e-6 rad
  (:data:`VIOLATION_TOL`);
* ``gap`` = J / J* − 1 (:func:`planner.metrics.optimality_gap`; ``None`` for a follow
  problem, whose optimum is not a reach); ``final_error`` [m];
* follow rows: ``tracking_error`` = max_k ‖x_k − p_k‖ [m] against the object trajectory,
  and ``jumps``, the samples where the IK solution could not continue from the previous
  one (its feasible θ1 interval closed; see planner.ik.armar.follow).

A problem with a ``[scene]`` (obstacles) is run among them, with one
:class:`~planner.collision.model.CollisionModel` of the arm and the scene:

* every VITE row with ``projection = "qp"`` gets the velocity-damper collision rows
  (``MultiReferential(..., collision=cm)``, unless the controller sets ``collision = false``:
  then it runs blind to the obstacles, for comparison); rows that cannot hold obstacles (the
  closed-form projection, ``humanlike``) are not run, and are listed in
  :attr:`ProblemResult.skipped` with the reason;
* ``optimal`` is the collision-free hand-jerk optimum of the reference rollout's reach
  (:func:`planner.trajopt.gap_collision.collision_optimum`: the same start, duration and final
  hand position, seeded with that rollout, which must be a row with collision rows and no
  contact; its proxy clearance held at samples and its exact clearance certified over the whole
  motion), and ``optimal-retimed`` its path retimed (the same configurations, so as free);
* every row's ``gap`` is against the collision-free optimum of its own reach, seeded with the
  row (:func:`planner.trajopt.gap_collision.collision_gap`); a row in contact cannot seed it and
  has no gap, and an optimum the solver does not converge to or cannot certify is not used:
  both are listed in ``skipped`` (``"gap of <row>"``, ``"optimal"``) with the reason, as is a
  follow problem's ``retimed``;
* every row gets ``min_clearance`` [m], the smallest exact clearance
  (:meth:`~planner.collision.model.CollisionModel.clearance`) at its samples, ``contact``
  (the exact model finds a contact at a sample or at one of 9 points inside a straight
  segment between samples: a check by sampling, not a proof), ``success`` (converged and
  no contact), and, for a row with collision rows, ``proven_clearance`` [m] (the
  controller's proven lower bound on the exact clearance over every segment, capped at
  d_influence; ``info["collision"]["min_clearance_bound"]``).

A task problem (``[[via]]`` or ``[pick_place]``, :mod:`planner.problems.tasks`) is run as
described at its rows above, its scene (if any) handed to the hook, not to the rollouts:

* task rows: ``via_error_max``, the largest distance [m] of the hand (forward kinematics of
  ``traj.at(t_v)``) from a hand via point, or the largest joint error [rad] at a
  configuration one, at the row's via times (``info["via"]``, else the given times);
  ``collision_checked`` (with a ``[scene]``): whether a collision-free row was planned.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner import metrics
from planner.errors import InvalidInput, NotConverged
from planner.problems.files import BASELINES, Problem
from planner.trajectory import Trajectory

__all__ = ["Row", "ProblemResult", "run", "work_units", "check", "CONVERGE_TOL", "VIOLATION_TOL"]

CONVERGE_TOL = 1e-3  # m: the VITE stop rule's 1 mm (issue 4)
# rad: a limit margin below −VIOLATION_TOL is a violation. The optimizer holds the position
# limits everywhere (knots and the Bézier points of each interval) up to IPOPT's tolerance
# (seen: −1e-8 rad); the tolerance leaves room for that, not for a real overshoot.
VIOLATION_TOL = 1e-6
SPARC_FC = 10.0  # Hz: SPARC's cut-off (planner.metrics.sparc's default)


@dataclass
class Row:
    """One row of a comparison: its trajectory and its metrics."""

    name: str
    kind: str
    traj: Trajectory
    metrics: dict = field(default_factory=dict)


@dataclass
class ProblemResult:
    """Every row of one problem, in order, and the expectation failures (empty: pass).

    ``skipped`` {controller name: why} lists the rows of a problem with a ``[scene]`` that
    cannot run among obstacles (not run).
    """

    problem: Problem
    rows: dict
    failures: list = field(default_factory=list)
    skipped: dict = field(default_factory=dict)


_NO_FREE_RETIMING = "no collision-free retiming of a follow path among obstacles yet"


def _obstacle_note(ctrl) -> str | None:
    """Return why a controller cannot run among obstacles, or None when it can."""
    if ctrl.kind != "vite":
        return f"a '{ctrl.kind}' row plans without obstacles"
    if ctrl.options.get("projection", "closed-form") != "qp":
        return "the closed-form projection (eq. 11) cannot hold collision rows"
    return None


def work_units(problem: Problem, controllers=None, *, baseline: bool = True, gaps: bool = True) -> int:
    """How many solver runs :func:`run` makes with these options (for a progress bar)."""
    if problem.task is not None:
        return 1 + (problem.scene is not None)
    selected = _selected(problem, controllers)
    if problem.scene is not None:  # the rows that can run among obstacles (see run)
        selected = [c for c in selected if _obstacle_note(c) is None]
    n = len(selected)
    retimed = baseline and problem.v_max is not None
    if problem.follow_poses is not None:
        return n + retimed
    rows = n + baseline + retimed  # rollouts, optimal, optimal-retimed
    return rows + gaps * rows


def _selected(problem: Problem, names):
    if not names:
        return list(problem.controllers)
    known = {c.name: c for c in problem.controllers}
    for name in names:
        if name not in known:
            raise InvalidInput(f"{problem.path}: no controller {name!r}; controllers: {', '.join(known)}")
    return [known[n] for n in names]


def _rollout(problem: Problem, ctrl, model=None) -> Trajectory:
    from planner.control import MultiReferential
    from planner.problems.files import DAMPER_KEYS

    options = {k: v for k, v in ctrl.options.items() if k != "collision"}
    if model is not None and ctrl.options.get("collision", True):
        options["collision"] = model
    else:
        options = {k: v for k, v in options.items() if k not in DAMPER_KEYS}
    controller = MultiReferential(problem.arm, ctrl.mode, dt=problem.dt, **options)
    return controller.reach(
        problem.q0,
        problem.target,
        steps=problem.steps,
        switches=problem.switches or None,
        perturbations=problem.perturbations or None,
    )


def _humanlike(problem: Problem, duration: float) -> Trajectory:
    from planner.ik import ArmarIK
    from planner.trajopt import min_jerk

    T = problem.final_target
    if T.shape != (4, 4):
        raise InvalidInput(f"{problem.path}: a 'humanlike' controller needs a pose target (target.rpy_deg)")
    q_goal = ArmarIK(problem.arm).humanlike(T)
    return min_jerk(
        problem.arm,
        problem.q0,
        q_goal=q_goal,
        duration=duration,
        knots=problem.optimizer["knots"],
        cost="joint",
        dt=problem.dt,
    )


def _follow(problem: Problem, ctrl) -> Trajectory:
    from planner.ik import ArmarIK

    if problem.follow_poses is None or problem.follow_dt is None:
        raise InvalidInput(f"{problem.path}: a 'follow' controller needs a follow problem (poses and dt)")
    ik = ArmarIK(problem.arm)
    return ik.follow(problem.follow_poses, q0=problem.q0, dt=problem.follow_dt, **ctrl.options)


def _optimal(problem: Problem, duration: float, seed: Trajectory | None) -> Trajectory:
    from planner.trajopt import min_jerk

    return min_jerk(
        problem.arm,
        problem.q0,
        target=problem.final_target,
        duration=duration,
        knots=problem.optimizer["knots"],
        cost=problem.optimizer["cost"],
        seed=seed,
        dt=problem.dt,
        **_weight(problem),
    )


def _weight(problem: Problem) -> dict:
    """``joint_weight`` of the hand cost when the file sets it (else the library default)."""
    w = problem.optimizer["joint_weight"]
    return {} if w is None else {"joint_weight": w}


def _retimed(problem: Problem, path: Trajectory) -> Trajectory:
    """Retime ``path`` under the file's limits.

    Refused before the solve when even the lower bound T ≥ max_i Σ_k |Δq_i,k| / v_max,i on
    its duration gives more samples (every ``dt``) than :data:`planner._checks.MAX_SAMPLES`.
    """
    from planner._checks import check_samples
    from planner.timing import retime

    travel = np.sum(np.abs(np.diff(path.q, axis=0)), axis=0)
    shortest = float(np.max(travel / problem.v_max)) if len(path) > 1 else 0.0
    check_samples(shortest, f"{problem.path}: retiming under limits.v_max", dt=problem.dt)
    return retime(path, v_max=problem.v_max, a_max=problem.a_max, dt=problem.dt, arm=problem.arm)


def _converged(traj: Trajectory, problem: Problem) -> bool:
    err = float(np.linalg.norm(traj.x[-1] - problem.final_position))
    return bool(err <= CONVERGE_TOL and traj.info.get("converged", True) is not False)


def _smoothness(traj: Trajectory) -> dict:
    """Hand jerk by the gap's rule, normalized jerk, LDLJ and SPARC (kicks removed)."""
    from planner.trajopt.gap import kick_samples

    kicks = kick_samples(traj)
    J = metrics.squared_jerk(traj, space="hand", pad_rest="start", jumps=kicks)
    moves = metrics.path_length(traj) > 0 and J > 0
    nyquist = 0.5 / float(np.median(np.diff(traj.t)))
    ldlj = metrics.ldlj(traj, pad_rest="start", jumps=kicks) if moves else None
    return {
        "jerk": J,
        "normalized_jerk": None if ldlj is None else float(np.sqrt(0.5 * np.exp(-ldlj))),  # LDLJ = −ln 2NJ²
        "ldlj": ldlj,
        # SPARC's published 10 Hz cut-off needs samples at least every 0.05 s
        "sparc": metrics.sparc(traj, jumps=kicks) if moves and nyquist >= SPARC_FC else None,
    }


def _metrics(traj: Trajectory, problem: Problem, *, gap: bool, progress) -> dict:
    goal = problem.final_position
    m = {
        "converged": _converged(traj, problem),
        "time": metrics.time_to_converge(traj, goal, tol=CONVERGE_TOL),
        "duration": traj.duration,
        "straightness": metrics.straightness(traj),
        **_smoothness(traj),
        "limit_margin": metrics.limit_margin(traj, problem.arm),
        "final_error": float(np.linalg.norm(traj.x[-1] - goal)),
        "gap": None,
    }
    m["limit_hits"] = int(traj.info.get("limit_hits", 0))
    m["limit_violation"] = bool(m["limit_margin"] < -VIOLATION_TOL or m["limit_hits"] > 0)
    if problem.follow_poses is not None:
        P = problem.follow_poses[:, :3, 3]
        if len(P) == len(traj.x):
            m["tracking_error"] = float(np.max(np.linalg.norm(traj.x - P, axis=1)))
        m["converged"] = bool(m["final_error"] <= CONVERGE_TOL)
        m["jumps"] = len(traj.info.get("jumps", []))
    elif gap:
        progress("gap")
        m["gap"] = metrics.optimality_gap(
            traj, problem.arm, knots=problem.optimizer["knots"], **_weight(problem)
        ).gap
    return m


def _reference(problem: Problem, rows: dict) -> Row:
    ref = problem.optimizer["reference"]
    if ref is not None and ref in rows:
        return rows[ref]
    for c in ("hybrid-jla", *rows):
        if c in rows and rows[c].kind == "vite":
            return rows[c]
    return next(iter(rows.values()))


#: Points per straight segment between samples at which ``contact`` is checked (the samples too).
CONTACT_POINTS = 10


def _collision_metrics(traj: Trajectory, model) -> dict:
    """``min_clearance`` [m] at the samples, ``contact`` (sampled), ``proven_clearance`` [m] or None."""
    Q = traj.q
    s = np.arange(CONTACT_POINTS)[:, None, None] / CONTACT_POINTS
    inner = (Q[:-1][None] + s * np.diff(Q, axis=0)[None]).reshape(-1, Q.shape[1])
    contact = bool(np.any(model.in_collision_batch(np.vstack([inner, Q[-1:]]))))
    record = traj.info.get("collision") or {}
    return {
        "min_clearance": float(min(model.clearance(q) for q in Q)),
        "contact": contact,
        "proven_clearance": record.get("min_clearance_bound"),
    }


def run(
    problem: Problem, *, controllers=None, baseline: bool = True, gaps: bool = True, progress=None
) -> ProblemResult:
    """Run the selected controllers (names; default all) of ``problem``.

    With ``baseline``, the optimal baseline and its retimed version run too; compute every
    row's metrics (with ``gaps``, the optimality gap: one optimization per row) and check
    the file's expectations (:func:`check`).

    ``progress(label)`` is called before each solver run (see :func:`work_units`).
    Solver failures propagate (:class:`~planner.errors.SolverError`), except, among obstacles,
    a collision-free optimum not found (listed in ``skipped`` with the reason).
    """
    step = progress or (lambda label: None)
    if problem.task is not None:
        return _run_task(problem, step)
    selected = _selected(problem, controllers)
    rows: dict[str, Row] = {}
    follow = problem.follow_poses is not None
    model, skipped, solved = None, {}, {}
    if problem.scene is not None:
        from planner.collision.model import CollisionModel

        model = CollisionModel(problem.arm, problem.scene)
        skipped = {c.name: _obstacle_note(c) for c in selected if _obstacle_note(c) is not None}
        selected = [c for c in selected if c.name not in skipped]
        if follow and baseline and problem.v_max is not None:
            skipped["retimed"] = _NO_FREE_RETIMING
            baseline = False
    for ctrl in sorted(selected, key=lambda c: c.kind == "humanlike"):
        step(ctrl.name)
        if ctrl.kind == "vite":
            traj = _rollout(problem, ctrl, model)
        elif ctrl.kind == "follow":
            traj = _follow(problem, ctrl)
        else:
            vite_rows = [r for r in rows.values() if r.kind == "vite"]
            duration = problem.optimizer["duration"] or (
                _reference(problem, rows).traj.duration if vite_rows else None
            )
            if duration is None:
                raise InvalidInput(
                    f"{problem.path}: a 'humanlike' row needs optimizer.duration or a VITE row"
                )
            traj = _humanlike(problem, duration)
        traj.info.setdefault("controller", ctrl.name)
        rows[ctrl.name] = Row(ctrl.name, ctrl.kind, traj)
    rows = {c.name: rows[c.name] for c in selected}
    if baseline and not follow and model is not None:
        solved = _free_baselines(problem, rows, model, skipped, step)
    elif baseline and not follow:
        ref = _reference(problem, rows) if rows else None
        duration = problem.optimizer["duration"] or (ref.traj.duration if ref is not None else None)
        if duration is None:
            raise InvalidInput(
                f"{problem.path}: the optimal baseline needs optimizer.duration or a controller row"
            )
        step("optimal")
        seed = ref.traj if ref is not None and abs(ref.traj.duration - duration) < 1e-9 else None
        opt = _optimal(problem, duration, seed)
        rows["optimal"] = Row("optimal", "optimal", opt)
        if problem.v_max is not None:
            step("optimal-retimed")
            rows["optimal-retimed"] = Row("optimal-retimed", "retimed", _retimed(problem, opt))
    elif baseline and problem.v_max is not None and rows:
        step("retimed")
        first = next(iter(rows.values()))
        rows["retimed"] = Row("retimed", "retimed", _retimed(problem, first.traj))
    for row in rows.values():
        row.metrics = _metrics(row.traj, problem, gap=gaps and not follow and model is None, progress=step)
        if model is not None:
            row.metrics.update(_collision_metrics(row.traj, model))
            row.metrics["success"] = bool(row.metrics["converged"] and not row.metrics["contact"])
            if gaps and not follow:
                row.metrics["gap"] = _free_gap(problem, row, model, skipped, step, solved.get(row.name))
    _compare_with_baselines(rows, follow)
    result = ProblemResult(problem, rows, skipped=skipped)
    result.failures = check(result)
    return result


def _free_baselines(problem: Problem, rows: dict, model, skipped: dict, step) -> dict:
    """Add ``optimal`` (the collision-free optimum of the reference rollout) and ``optimal-retimed``.

    The reference: ``optimizer.reference``, else hybrid-jla, else the first row, among the rows
    with collision rows and without contact that converged (all of those when none did). Or list
    them in ``skipped`` with the reason: no such row, ``optimizer.duration`` set (the optimum
    lasts as long as its seed), or the optimum not found or not certified
    (:class:`~planner.errors.NotConverged`). Returns {reference row: its GapResult}, whose
    optimum is the ``optimal`` row (so that its gap is not solved twice), or {}.
    """
    from planner.trajopt.gap_collision import collision_gap

    names = BASELINES[: 1 + (problem.v_max is not None)]
    free = {
        n: r
        for n, r in rows.items()
        if "collision" in r.traj.info and not _collision_metrics(r.traj, model)["contact"]
    }
    reached = {n: r for n, r in free.items() if _converged(r.traj, problem)}
    ref = _reference(problem, reached or free) if free else None
    if problem.optimizer["duration"] is not None:
        why = "optimizer.duration is set: among obstacles the optimum lasts as long as its seed rollout"
    elif ref is None:
        why = "no row with collision rows and without contact to seed the collision-free optimum"
    else:
        step("optimal")
        try:
            res = collision_gap(
                ref.traj, problem.arm, model, knots=problem.optimizer["knots"], **_weight(problem)
            )
        except NotConverged as exc:
            why = f"the collision-free optimum was not found: {exc}"
        else:
            rows["optimal"] = Row("optimal", "optimal", res.optimum)
            if problem.v_max is not None:
                step("optimal-retimed")
                rows["optimal-retimed"] = Row("optimal-retimed", "retimed", _retimed(problem, res.optimum))
            return {ref.name: res}
    skipped.update(dict.fromkeys(names, why))
    return {}


def _free_gap(problem: Problem, row: Row, model, skipped: dict, step, known=None) -> float | None:
    """Return the row's gap against the collision-free optimum of its own reach, or None (see skipped).

    ``known``: the row's GapResult when already solved (the reference row, by _free_baselines).
    """
    from planner.trajopt.gap_collision import collision_gap

    if row.metrics["contact"]:
        skipped[f"gap of {row.name}"] = "the row is in contact: it cannot seed the collision-free optimum"
        return None
    if known is not None:
        return known.gap
    step("gap")
    try:
        return collision_gap(
            row.traj, problem.arm, model, knots=problem.optimizer["knots"], **_weight(problem)
        ).gap
    except NotConverged as exc:
        skipped[f"gap of {row.name}"] = f"the collision-free optimum was not found: {exc}"
        return None


def _run_task(problem: Problem, step) -> ProblemResult:
    """Run a task problem: ``optimal`` through the via points, then the hook with a scene."""
    from planner.problems.tasks import optimal, plan_task

    task = problem.task
    assert task is not None  # the caller's branch
    step("optimal")
    opt = optimal(problem, task, **_weight(problem))
    rows = {"optimal": Row("optimal", "optimal", opt)}
    if problem.scene is not None:
        step("planned")
        planned = plan_task(problem, task, opt)
        if planned is not None:
            rows["planned"] = Row("planned", "planned", planned)
    for row in rows.values():
        row.metrics = _metrics(row.traj, problem, gap=False, progress=step)
        row.metrics["via_error_max"] = _via_error(row.traj, problem)
        row.metrics["collision_checked"] = None if problem.scene is None else "planned" in rows
    _compare_with_baselines(rows, False)
    result = ProblemResult(problem, rows)
    result.failures = check(result)
    return result


def _via_error(traj: Trajectory, problem: Problem) -> float:
    """Return the largest via point error of ``traj``: hand distance [m] or joint error [rad].

    At the row's via times (``info["via"]``, else the task's given ones), by forward kinematics
    of the row's own motion (``traj.at``), not from the optimizer's record of its errors.
    """
    task = problem.task
    assert task is not None
    recorded = traj.info.get("via") or []
    times = [rec["t"] for rec in recorded] if len(recorded) == len(task.via) else [v.t for v in task.via]
    if any(t is None for t in times):
        raise InvalidInput(f"{problem.path}: the row records no times for its free via points")
    q = traj.at(np.asarray(times, dtype=float) + traj.t[0])[0]
    errors = []
    for v, qi in zip(task.via, q, strict=True):
        if v.kind == "q":
            errors.append(float(np.max(np.abs(qi - v.value))))
        else:
            p = v.value if v.kind == "position" else v.value[:3, 3]
            errors.append(float(np.linalg.norm(problem.arm.position(qi) - p)))
    return max(errors, default=0.0)


def _compare_with_baselines(rows: dict, follow: bool) -> None:
    """Compare every row with the baselines.

    ``path_deviation_mm`` against the ``optimal`` row's hand path and ``duration_ratio``
    against the ``optimal-retimed`` row, for every row (``None`` where the baseline is
    missing, and for a follow problem).
    """
    opt = None if follow else rows.get("optimal")
    fast = None if follow else rows.get("optimal-retimed")
    for row in rows.values():
        row.metrics["path_deviation_mm"] = (
            None if opt is None else 1e3 * metrics.path_distance(row.traj, opt.traj)
        )
        row.metrics["duration_ratio"] = None if fast is None else row.traj.duration / fast.traj.duration


def check(result: ProblemResult) -> list[str]:
    """List the expectations of the problem file that ``result`` does not meet.

    One message each, ``"<problem>/<row>: <what> (expected …, got …)"``; rows that were
    not run are skipped.

    Expectation keys (``[expect.<row>]``): ``converged``, ``limit_violation`` (booleans),
    ``gap`` ± ``gap_tol`` (|gap − expected| ≤ tol), ``straightness_max``, ``time_max``
    [s], ``tracking_error_max`` [m], ``jumps_max`` (follow rows); among obstacles also
    ``success`` (boolean) and ``min_clearance_min`` [m] (min_clearance ≥ this); task rows
    ``via_error_max`` [m or rad] and ``jerk_max`` [m²/s⁵, the hand's ∫‖x⃛‖² dt].
    """
    out = []
    name = result.problem.name
    for row_name, exp in result.problem.expect.items():
        row = result.rows.get(row_name)
        if row is None:
            continue
        m = row.metrics
        where = f"{name}/{row_name}"
        for key in ("converged", "limit_violation", "success"):
            if key in exp and m.get(key) != exp[key]:
                out.append(f"{where}: {key} is {m[key]}, expected {exp[key]}")
        if "gap" in exp:
            if m["gap"] is None or abs(m["gap"] - exp["gap"]) > exp["gap_tol"]:
                got = "none" if m["gap"] is None else f"{m['gap']:.4g}"
                out.append(f"{where}: optimality gap {got}, expected {exp['gap']:.4g} ± {exp['gap_tol']:.4g}")
        pairs = (
            ("straightness_max", "straightness"),
            ("tracking_error_max", "tracking_error"),
            ("jumps_max", "jumps"),
            ("via_error_max", "via_error_max"),
            ("jerk_max", "jerk"),
        )
        for key, metric in pairs:
            if key in exp and not (m.get(metric) is not None and m[metric] <= exp[key]):
                out.append(f"{where}: {metric} {m.get(metric)}, expected ≤ {exp[key]:.4g}")
        if "min_clearance_min" in exp and not (
            m.get("min_clearance") is not None and m["min_clearance"] >= exp["min_clearance_min"]
        ):
            out.append(
                f"{where}: min clearance {m.get('min_clearance')}, "
                f"expected ≥ {exp['min_clearance_min']:.4g} m"
            )
        if "time_max" in exp and not (m["time"] is not None and m["time"] <= exp["time_max"]):
            out.append(f"{where}: time to converge {m['time']}, expected ≤ {exp['time_max']:.4g} s")
    return out
