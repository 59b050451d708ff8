"""Tasks of a problem file: a sequence of targets (``[[via]]``) or a pick-and-place (``[pick_place]``).

A task is what the optimizer's motion must do besides reaching its final target: pass through
via points (:class:`planner.trajopt.Via`), stop where it grasps and releases, and, for a
pick-and-place, carry an object between the two. The runner solves it with
:func:`planner.trajopt.min_jerk` through the via points (obstacle-free; the ``optimal`` row)
and, when the problem has a ``[scene]``, hands it to :func:`plan_task` (the hook of the
collision-free planner). Schema, documented for users in ``problems/README.md``::

    [[via]]                          # in the order the motion passes them; [target] is the last point
    position = [0.30, 0.25, -0.20]   # a hand position [m]; + rpy_deg: a pose; or pose = 4 rows; or q / q_deg
    t = 0.8                          # optional [s]: its time; free (optimized) when absent
    tol = 0.002                      # optional [m] (hand) or [rad] (configuration), default 0
    rot_tol_deg = 2.0                # optional, a pose: orientation tolerance [deg], default 0
    stop = false                     # optional: at rest there

    [pick_place]
    durations = [2.0, 2.5, 1.0]      # [s]: reach (start → pick), transfer (pick → place), depart
    approach = 0.10                  # [m]: pre-grasp and pre-place points back along the approach axis
    retreat = 0.10                   # [m]: lift and depart points back along it (default: approach)
    axis = "z"                       # the hand's approach axis in the hand frame: x, y, z, -x, -y, -z
    tol = 0.0                        # [m]: the approach and retreat points' tolerance
    object = "Can1"                  # the grasped object: a [scene] object, or a [pick_place.object] table
    [pick_place.pick]                # the hand pose at the grasp: position + rpy_deg, or pose
    [pick_place.place]               # the hand pose at the release
    [pick_place.object]              # instead of object = "...": a shape in the hand frame at the grasp
    kind = "cylinder"                # box (size), sphere (radius), cylinder / capsule (radius, length), mesh
    radius = 0.03
    length = 0.12
    position = [0.0, 0.0, 0.1]       # [m] in the hand frame; rpy_deg or quaternion

A pick-and-place becomes five via points and a final target: pre-grasp P·Tr(−approach a) (free
time), the grasp P (t = d₁, stop), the lift P·Tr(−retreat a) (free), the pre-place
L·Tr(−approach a) (free), the release L (t = d₁ + d₂, stop), and the final target
L·Tr(−retreat a) at T = d₁ + d₂ + d₃ (a the approach axis, P and L the pick and place poses).
The optimizer's knots are then the fewest ≥ ``optimizer.knots`` that put both stops on knots
(:func:`aligned_knots`: a stop between knots shares one interval's jerk on both sides).

The runner's ``optimal`` row is :func:`optimal`: :func:`planner.trajopt.min_jerk` on those K
knots, and, when the solver finds no motion on that grid (infeasible, or not converged), on
2K − 1 knots, then 4K − 3 (:data:`REFINEMENTS` halvings of the spacing h = T / (K − 1);
every knot stays a knot, so the stops stay on knots).
A coarse grid can be infeasible where a finer one is not: a free via point next to a stop
(the pre-grasp, the lift, the pre-place) that the time search starts within the interval
beside the stop lies on a cubic that leaves rest with one free jerk, q = q_stop + u τ³ / 6,
so reaching it a joint distance d at τ from the stop takes the speed 3 d / τ there, and
the same cubic is (h / τ)³ d from the stop at the interval's far knot (the Panda's pre-place
of approach 0.06 m on 21 knots over 10 s, where IPOPT's search starts it 0.38 s before the
release: joint 4 0.36 rad from it at their IK configurations, 2.8 rad/s against the URDF's
2.175; on 41 knots the search starts elsewhere and solves). When no grid gives a motion,
the error names the fields to change: ``pick_place.durations``, ``pick_place.approach`` /
``retreat`` (a sequence: ``optimizer.duration``, ``via.t``) and ``optimizer.knots``, with
the segments' lower bounds at the arm's velocity limits (:mod:`planner.problems.bounds`): a
segment whose bound exceeds its duration is named with both numbers, and then only the
durations can help. On the held-out Panda variants the bounds were all within their
durations (the 1.5 s reaches need ≥ 1.24–1.26 s), and those that raised were the guess's:
via configurations on a joint limit, free via times where v_max cannot hold
(:func:`planner.trajopt.min_jerk`'s ``_ik_configurations`` and ``_joint_guess``), or a grid
too coarse for a segment so near its bound.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planner import _checks
from planner.errors import InfeasibleProblem, InvalidInput, NotConverged, PlannerError, SolverError

if TYPE_CHECKING:
    from planner.problems.files import Problem, _Table
    from planner.trajectory import Trajectory
    from planner.trajopt import Via

__all__ = [
    "EXTRA_REFINEMENTS",
    "REFINEMENTS",
    "Grasp",
    "Task",
    "aligned_knots",
    "optimal",
    "plan_task",
    "read_task",
]

#: How many times :func:`optimal` halves the knot spacing after a grid without a motion.
REFINEMENTS = 2
#: How many more halvings :func:`optimal` may take after those, where the segments' lower
#: bounds at the velocity limits leave less slack than two knot spacings (:func:`_finer_grid`).
EXTRA_REFINEMENTS = 2

_AXES = {"x": 0, "y": 1, "z": 2}
_VIA_KEYS = {"position", "rpy_deg", "pose", "q", "q_deg", "t", "tol", "rot_tol_deg", "stop"}
_PICK_KEYS = {"durations", "approach", "retreat", "axis", "tol", "object", "pick", "place"}
_OBJECT_KEYS = {
    "name",
    "kind",
    "position",
    "rpy_deg",
    "quaternion",
    "size",
    "radius",
    "length",
    "file",
    "scale",
}


@dataclass(frozen=True)
class Grasp:
    """The object the hand carries from the grasp to the release.

    Attributes
    ----------
    name : str
        The object's name (a scene object's, or the table's ``name``, default "grasped").
    shapes : tuple of Shape
        Its shapes in the hand frame [m] (a scene object's placed by the inverse pick pose).
    from_scene : bool
        Whether it is a scene object (which the collision check must then move with the hand
        between ``t_pick`` and ``t_place`` and leave at the place afterwards).
    pick, place : ndarray (4, 4)
        The hand poses at the grasp and the release.
    t_pick, t_place : float
        Their times [s].
    """

    name: str
    shapes: tuple
    from_scene: bool
    pick: np.ndarray
    place: np.ndarray
    t_pick: float
    t_place: float


@dataclass(frozen=True)
class Task:
    """What the optimizer's motion passes through, and the grasp of a pick-and-place.

    ``kind`` "sequence" ([[via]]) or "pick_place"; ``via`` the :class:`~planner.trajopt.Via`
    points in order; ``target`` the final hand target ((3,) or (4, 4)); ``duration`` T [s];
    ``knots`` the optimizer's knots (stops at given times on knots); ``grasp`` a
    :class:`Grasp` or None.
    """

    kind: str
    via: tuple
    target: np.ndarray
    duration: float
    knots: int
    grasp: Grasp | None = None


def aligned_knots(knots: int, duration: float, times) -> int | None:
    """Return the fewest knots K ≥ ``knots`` (≤ MAX_KNOTS) that put every time on a knot, or None.

    A time t is on a knot when t (K − 1) / T is an integer (to 1e-9 of it).
    """
    s = np.asarray(list(times), dtype=float) / duration
    for K in range(knots, _checks.MAX_KNOTS + 1):
        steps = s * (K - 1)
        if np.all(np.abs(steps - np.round(steps)) <= 1e-9 * np.maximum(1.0, steps)):
            return K
    return None


def _via(table: _Table, arm, q0) -> Via:
    """Return one ``[[via]]`` table: a configuration or a hand target, its time, tolerances and stop."""
    from planner.problems.files import _angles, _check_reach, _target
    from planner.trajopt import Via

    t = table.number("t", positive=True, maximum=_checks.MAX_DURATION)
    stop = table.boolean("stop", False)
    rot = table.number("rot_tol_deg", 0.0, minimum=0.0, maximum=179.0)
    if table.has("q") or table.has("q_deg"):
        if any(table.has(k) for k in ("position", "pose", "rpy_deg")):
            table.fail(
                table.dotted("q"), "", reason="give a configuration (q, q_deg) or a hand target, not both"
            )
        q = _angles(table, "q", arm.n, required=True)
        tol = table.number("tol", 0.0, minimum=0.0, maximum=np.pi)
        if rot:
            table.fail(table.dotted("rot_tol_deg"), "", reason="rot_tol_deg applies to a hand pose")
        table.done(_VIA_KEYS)
        if not arm.within_limits(q):
            table.fail(
                table.dotted("q"), "", reason=f"the configuration is outside the joint limits of {arm.name}"
            )
        return Via.joint(q, t=t, tol=tol, stop=stop)
    tol = table.number("tol", 0.0, minimum=0.0, maximum=_checks.MAX_LENGTH)
    target = _target(table, extra=_VIA_KEYS - {"position", "rpy_deg", "pose"})
    if rot and target.shape != (4, 4):
        table.fail(
            table.dotted("rot_tol_deg"), "", reason="rot_tol_deg applies to a pose (give rpy_deg or pose)"
        )
    _check_reach(table.path, table.key, arm, target, q0)
    return Via.hand(target, t=t, tol=tol, rot_tol=np.radians(rot), stop=stop)


def _sequence(root: _Table, arm, q0, duration: float) -> tuple:
    """Return the ``[[via]]`` points, checked against the duration (order of the given times)."""
    from planner.trajopt.via import MAX_VIAS, checked_vias

    tables = root.tables("via", cap=MAX_VIAS)
    vias = tuple(_via(t, arm, q0) for t in tables)
    try:
        checked_vias(list(vias), arm, duration)
    except InvalidInput as exc:
        root.fail("via", "", reason=f"{exc} (optimizer.duration = {duration:g} s)")
    return vias


def _offset(T: np.ndarray, axis: np.ndarray, distance: float) -> np.ndarray:
    """Return T · Tr(−distance · axis): the pose moved back along its hand-frame ``axis``."""
    out = T.copy()
    out[:3, 3] = T[:3, 3] - distance * (T[:3, :3] @ axis)
    return out


def _grasped(table: _Table, scene, pick: np.ndarray) -> tuple[str, tuple, bool]:
    """Return the grasped object: (name, shapes in the hand frame, from the scene)."""
    from planner.collision.scene_table import _KINDS, _shape
    from planner.collision.shapes import Shape

    if table.has("object") and isinstance(table.data["object"], str):
        name = table.string("object", required=True, max_length=_checks.MAX_LABEL_LENGTH)
        if scene is None or name not in scene.names:
            have = "no [scene]" if scene is None else "the scene's objects: " + ", ".join(scene.names[:20])
            table.fail(table.dotted("object"), "", reason=f"no scene object {name!r} ({have})")
        obj = next(o for o in scene.objects if o.name == name)
        inverse = np.linalg.inv(pick)
        shapes = tuple(
            Shape(s.kind, s.dims, inverse @ s.pose, s.name, s.vertices, s.faces, s.convex) for s in obj.shapes
        )
        return name, shapes, True
    if table.has("object") and not isinstance(table.data["object"], dict):
        table.fail(
            table.dotted("object"),
            "a scene object's name or a [pick_place.object] table",
            table.data["object"],
        )
    sub = table.table("object", required=True)
    kind = sub.string("kind", required=True, choices=_KINDS)
    name = sub.string("name", "grasped", max_length=_checks.MAX_LABEL_LENGTH)
    shape = _shape(sub, kind, name, table.path)
    sub.done(_OBJECT_KEYS)
    return name, (shape,), False


def _pick_place(root: _Table, arm, q0, scene, optimizer: dict) -> Task:
    """Return the ``[pick_place]`` table as five via points and a final target (module docstring)."""
    from planner.problems.files import _check_reach, _target
    from planner.trajopt import Via

    t = root.table("pick_place", required=True)
    durations = t.vector("durations", 3, required=True, positive=True)
    for d in durations:
        t.check(
            t.dotted("durations"),
            _checks.check_positive,
            d,
            min=_checks.MIN_DURATION,
            max=_checks.MAX_DURATION,
        )
    approach = t.number("approach", required=True, minimum=0.0, maximum=_checks.MAX_LENGTH)
    retreat = t.number("retreat", approach, minimum=0.0, maximum=_checks.MAX_LENGTH)
    name = t.string("axis", "z", choices=("x", "y", "z", "-x", "-y", "-z"))
    axis = np.zeros(3)
    axis[_AXES[name[-1]]] = -1.0 if name.startswith("-") else 1.0
    tol = t.number("tol", 0.0, minimum=0.0, maximum=_checks.MAX_LENGTH)
    poses = {}
    for key in ("pick", "place"):
        sub = t.table(key, required=True)
        T = _target(sub)
        if T.shape != (4, 4):
            sub.fail(sub.dotted("position"), "", reason=f"the {key} is a hand pose: give rpy_deg (or pose)")
        _check_reach(root.path, sub.key, arm, T, q0)
        poses[key] = T
    obj_name, shapes, from_scene = _grasped(t, scene, poses["pick"])
    t.done(_PICK_KEYS)
    t_pick, t_place = float(durations[0]), float(durations[0] + durations[1])
    T_total = float(np.sum(durations))
    points = [
        (_offset(poses["pick"], axis, approach), None, tol, False) if approach > 0 else None,
        (poses["pick"], t_pick, 0.0, True),
        (_offset(poses["pick"], axis, retreat), None, tol, False) if retreat > 0 else None,
        (_offset(poses["place"], axis, approach), None, tol, False) if approach > 0 else None,
        (poses["place"], t_place, 0.0, True),
    ]
    via = tuple(Via.hand(P, t=when, tol=tl, stop=stop) for P, when, tl, stop in filter(None, points))
    target = _offset(poses["place"], axis, retreat)
    for i, v in enumerate(via):
        _check_reach(root.path, f"pick_place (via point {i})", arm, v.value, q0)
    if retreat > 0:
        _check_reach(root.path, "pick_place (the final retreat)", arm, target, q0)
    knots = _knots(root, optimizer["knots"], T_total, [t_pick, t_place])
    grasp = Grasp(obj_name, shapes, from_scene, poses["pick"], poses["place"], t_pick, t_place)
    return Task("pick_place", via, target, T_total, knots, grasp)


def _knots(root: _Table, knots: int, duration: float, stops) -> int:
    """Return the optimizer's knots with every stop of a given time on a knot (:func:`aligned_knots`)."""
    K = aligned_knots(knots, duration, stops)
    if K is None:
        times = ", ".join(f"{s:g}" for s in stops)
        root.fail(
            "optimizer.knots",
            "",
            reason=f"no grid of at most {_checks.MAX_KNOTS} knots over {duration:g} s has the stops "
            f"at {times} s on knots: choose durations with a common step",
        )
    return K


def read_task(root: _Table, arm, q0, target, scene, optimizer: dict) -> Task:
    """Read the task of a problem file that has ``[[via]]`` or ``[pick_place]``.

    ``target``: the ``[target]`` (the sequence's last point; None for a pick-and-place, which
    derives it); ``optimizer``: the read ``[optimizer]`` (a sequence needs its ``duration``).
    Raises :class:`~planner.errors.ProblemFileError` naming the key, or
    :class:`~planner.errors.Unreachable` for a hand point out of reach.
    """
    has_via, has_pick = root.has("via"), root.has("pick_place")
    if has_via and has_pick:
        root.fail("via", "", reason="give [[via]] (a sequence) or [pick_place], not both")
    refused = (
        ("controller", "[[controller]]"),
        ("limits", "[limits]"),
        ("switch", "[[switch]]"),
        ("perturbation", "[[perturbation]]"),
        ("follow", "[follow]"),
    )
    for key, what in refused:
        if root.has(key):
            root.fail(
                key, "", reason=f"a task ([[via]] or [pick_place]) compares the optimizer only: no {what}"
            )
    if optimizer["reference"] is not None:
        root.fail("optimizer.reference", "", reason="a task has no controller rows to take a duration from")
    if has_pick:
        if root.has("target"):
            root.fail(
                "target", "", reason="a pick-and-place derives its final target (the retreat from the place)"
            )
        if optimizer["duration"] is not None:
            root.fail(
                "optimizer.duration",
                "",
                reason="a pick-and-place's duration is the sum of pick_place.durations",
            )
        return _pick_place(root, arm, q0, scene, optimizer)
    duration = optimizer["duration"]
    if duration is None:
        root.fail("optimizer.duration", "", reason="a sequence of via points needs optimizer.duration [s]")
    via = _sequence(root, arm, q0, duration)
    stops = [v.t for v in via if v.stop and v.t is not None]
    knots = _knots(root, optimizer["knots"], duration, stops) if stops else optimizer["knots"]
    return Task("sequence", via, target, duration, knots)


def optimal(problem: Problem, task: Task, **options) -> Trajectory:
    """Return :func:`planner.trajopt.min_jerk` through the task's via points, refining an infeasible grid.

    On ``task.knots`` = K knots, then (each time the solver finds no motion on the grid:
    :class:`~planner.errors.InfeasibleProblem`, or :class:`~planner.errors.NotConverged`, an
    IPOPT search that ends infeasible at its iteration limit) on 2K − 1 knots, up to
    :data:`REFINEMENTS` times and :data:`planner._checks.MAX_KNOTS` (module docstring: why a
    finer grid can be feasible). After the first grid fails, the segments' lower bounds
    (:func:`planner.problems.bounds.segment_bounds`, ~0.7 s for the Panda's pick-and-place)
    decide the order of the rest: a grid whose two knot spacings exceed the least slack of a
    segment (:func:`_fits`) is tried only after those that fit, and where none of the planned
    grids fits, the finer grid :func:`_finer_grid` gives (up to :data:`EXTRA_REFINEMENTS` more
    halvings) comes first. (Measured on a held-out Panda variant, reach 1.5 s against its bound
    of 1.27 s, load ~4: 23, 45 and 89 knots failed in 4.7, 12.8 and 18.2 s wall before 177
    solved in 49.7 s; now 45 and 89 wait behind 177.) ``options``: further keywords of
    ``min_jerk`` (``joint_weight``). The answer
    is ``min_jerk``'s, verified by it (limits at every time, via points within tolerance);
    ``info["knots"]`` the grid it was found on, ``info["knots_tried"]`` the grids tried.
    When no grid gives a motion, raises InfeasibleProblem (every grid infeasible) or
    NotConverged, naming the fields to change, each grid's error and the segments' bounds
    (:func:`_what_to_change`).
    """
    from planner.problems.bounds import segment_bounds
    from planner.trajopt import min_jerk

    grids = [task.knots]
    while len(grids) <= REFINEMENTS and 2 * grids[-1] - 1 <= _checks.MAX_KNOTS:
        grids.append(2 * grids[-1] - 1)
    failed: list[tuple[int, SolverError]] = []
    bounds = None  # the segments' lower bounds: computed once the first grid has failed
    k = 0
    while k < len(grids):
        K = grids[k]
        k += 1
        try:
            traj = min_jerk(
                problem.arm,
                problem.q0,
                target=task.target,
                duration=task.duration,
                knots=K,
                cost=problem.optimizer["cost"],
                via=list(task.via),
                dt=problem.dt,
                **options,
            )
        except (InfeasibleProblem, NotConverged) as exc:
            failed.append((K, exc))
            if bounds is None:  # the first failure: the bounds order the grids left
                bounds = segment_bounds(problem, task) or []
                grids[k:] = _ordered(bounds, task.duration, grids[k:], finest=grids[-1])
            continue
        traj.info["knots_tried"] = [K for K, _ in failed] + [K]
        return traj
    tried = "; ".join(f"{K} knots: {exc}" for K, exc in failed)
    kind = InfeasibleProblem if all(isinstance(e, InfeasibleProblem) for _, e in failed) else NotConverged
    raise kind(
        f"no minimum-jerk motion through the task's via points ({tried}): "
        + _what_to_change(task, bounds or [], grids[-1]),
        status=failed[-1][1].status,
        solver=failed[-1][1].solver,
    )


def _fits(bounds: list, duration: float, knots: int) -> bool:
    """Tell whether two knot spacings 2 T / (K − 1) of ``knots`` are within every segment's slack.

    The slack of a segment is d − τ (:func:`_finer_grid`); False without bounds.
    """
    return bool(bounds) and 2.0 * duration / (knots - 1) <= _slack(bounds)


def _slack(bounds: list) -> float:
    """Return the least slack d − τ [s] of the segments (d the duration, τ the bound plus its allowance)."""
    return min(b.duration - b.bound - b.allowance for b in bounds)


def _ordered(bounds: list, duration: float, grids: list[int], *, finest: int) -> list[int]:
    """Return the grids to try, those that fit the segments' slack (:func:`_fits`) first.

    ``grids`` (knot counts, coarsest first) keep their order within each group. Where none
    fits, :func:`_finer_grid` of ``finest`` (the finest grid planned) goes first when it
    exists. Without bounds, ``grids`` as given.
    """
    if not bounds:
        return list(grids)
    fit = [K for K in grids if _fits(bounds, duration, K)]
    if not fit:
        finer = _finer_grid(bounds, duration, finest)
        fit = [] if finer is None else [finer]
    return fit + [K for K in grids if K not in fit]


def _finer_grid(bounds: list, duration: float, knots: int) -> int | None:
    """Return a finer grid on which every segment's slack exceeds two knot spacings, or None.

    Halving h = T / (K − 1) from ``knots`` at most :data:`EXTRA_REFINEMENTS` times (and to
    at most MAX_KNOTS) until 2 h ≤ the least slack, d − τ, of the segments (d the duration,
    τ that of its bound's chain: the bound plus its allowance, a time some motion through
    those configurations keeps v_max in): a segment from rest to rest on knots h apart
    spends about h at each end below v_max. Measured, the QP through the IK configurations
    of the Panda's 1.5 s reaches: of chain 1.316 s, infeasible on 43 knots (h = 0.107 s)
    and feasible on 85 (0.054 s); of chain 1.292 s, infeasible on 89 (0.125 s) and feasible
    on 177 (0.0625 s). None without bounds, when one exceeds its duration (no grid helps),
    or when no allowed grid is fine enough.
    """
    if not bounds or any(b.bound > b.duration for b in bounds):
        return None
    slack = _slack(bounds)
    K = knots
    for _ in range(EXTRA_REFINEMENTS):
        if 2.0 * duration / (K - 1) <= slack or 2 * K - 1 > _checks.MAX_KNOTS:
            break
        K = 2 * K - 1
    return K if K > knots and 2.0 * duration / (K - 1) <= slack else None


def _what_to_change(task: Task, bounds: list, knots: int) -> str:
    """Return what the error of :func:`optimal` tells to change, with the segments' lower bounds.

    :func:`planner.problems.bounds.segment_bounds`: a segment whose bound exceeds its given
    duration has no motion at the arm's velocity limits, on any grid ("segment 1 needs ≥
    1.26 s at the arm's velocity limits (given 0.5 s): lengthen pick_place.durations").
    When every bound is within its duration, the durations are not shown too short, and the
    message says so with the bounds and the finest grid's spacing h = T / (K − 1) [s] (a
    segment from rest to rest on knots h apart spends about h at each end below v_max).
    """
    pick = task.kind == "pick_place"
    field = "pick_place.durations" if pick else "optimizer.duration / via.t"
    short = []
    for b in bounds:
        if b.bound > b.duration:
            short.append(
                f"segment {b.index} ({b.start:g}–{b.end:g} s) needs ≥ {b.bound:.3g} s at the arm's "
                f"velocity limits (given {b.duration:g} s)"
            )
    if short:
        return "; ".join(short) + f": lengthen {field}"
    if pick:
        change = (
            "lengthen pick_place.durations (a segment too short for the joints' travel), lengthen "
            "pick_place.approach / pick_place.retreat (a free via point a few cm from a stop)"
        )
    else:
        change = "lengthen optimizer.duration, give the free via points a time (via.t)"
    if bounds:
        h = task.duration / (knots - 1)
        within = ", ".join(f"segment {b.index} ≥ {b.bound:.3g} s of {b.duration:g} s" for b in bounds)
        change = (
            f"the durations are not shown too short at the arm's velocity limits ({within}; "
            f"{knots} knots {h:.3g} s apart): {change}"
        )
    return f"{change}, or raise optimizer.knots"


def plan_task(problem: Problem, task: Task, motion: Trajectory) -> Trajectory | None:
    """Return the collision-free motion of the task among the scene (:func:`planner.plan` through its stops).

    The runner calls it for a task problem with a ``[scene]``, after the obstacle-free
    ``optimal`` row (``motion``, not used here). The motion is :func:`planner.plan` from the
    start through every via point of ``task.via`` as a stop (a pass-through via point of the
    task becomes a stop: ``plan`` stops at each) to ``task.target``, each leg timed by the
    problem's limits (the arm's velocity limits, ``a_max`` where given), so it reaches its
    via points at its own times, recorded in ``info["via"]`` (what the runner's via error
    reads). Each leg is certified on its own collision model:

    * a sequence (``[[via]]``): the scene, on every leg;
    * a pick-and-place: before the grasp, the scene (a scene object to be grasped in it); on
      the leg into the grasp, the same with the pairs object–hand not checked (the bodies on
      the arm's last joint: the hand closes on it); between the grasp and the release, the
      arm carrying the object (:func:`planner.collision.attached.attach`: exact shapes and
      proved proxy spheres on the last joint, the pairs object–hand not checked), the object
      removed from the scene; after the release, the object left at the place pose in the
      scene, the pairs object–hand not checked on the leg out of the release. Where the object
      rests on scene objects at the grasp (the release), the pairs object–support are also
      not checked on the grasp → lift (pre-place → release) leg, and checked by samples
      instead (:func:`_check_contacts`; ``info["unchecked_contacts"]``).

    Returns the ``planned`` row's trajectory, or None (no ``planned`` row) when the target
    or a via point is a hand position without orientation (``plan`` takes configurations and
    poses); raises what :func:`planner.plan` raises when no certified motion is found, its
    message starting with the file and the row, and naming the point and its key where a via
    pose has no collision-free IK solution (:func:`_named`).
    """
    from planner.planning import plan
    from planner.trajectory import Trajectory
    from planner.trajopt import Via

    arm, scene = problem.arm, problem.scene
    if task.target.shape == (3,) or any(v.kind == "position" for v in task.via):
        return None  # plan's goal IK needs poses
    via = [Via.hand(v.value, stop=True) if v.hand_kind else Via.joint(v.value, stop=True) for v in task.via]
    scenes, unchecked, hint = (
        ([scene] * (len(via) + 1), {}, "") if task.grasp is None else _grasp_scenes(arm, scene, task)
    )
    try:
        traj = plan(
            arm,
            scenes,
            problem.q0,
            task.target,
            via=via,
            v_max="arm" if problem.v_max is None else problem.v_max,
            a_max=problem.a_max,
            dt=problem.dt,
        )
    except PlannerError as exc:
        raise _named(problem, task, scenes, exc, hint) from None
    if unchecked:
        _check_contacts(problem, task, traj, unchecked)
    info = dict(traj.info)
    info["via"] = [{"t": leg["end_time"]} for leg in info["legs"][:-1]]
    if unchecked:
        info["unchecked_contacts"] = unchecked
    return Trajectory(
        traj.t, traj.q, qd=traj.qd, qdd=traj.qdd, arm=arm, info=info, extras=traj.extras, cubic=traj.cubic
    )


#: Samples per leg of :func:`_check_contacts` (and the leg's ends).
CONTACT_SAMPLES = 400
#: [m] How much deeper than at its contact the object may come into a support it leaves or
#: reaches: coal's tolerance (a positive gap below 1e-6 m is returned as 0).
CONTACT_SLACK = 1e-6


def _check_contacts(problem: Problem, task: Task, traj: Trajectory, unchecked: dict) -> None:
    """Check the lift and setting-down legs, where the pairs object–support are not certified.

    On each such leg (:func:`_grasp_scenes`), at :data:`CONTACT_SAMPLES` + 1 evenly spaced times
    (its ends included), the object placed at the hand's pose fk(q(t)) keeps its exact distance to each
    support ≥ min(d₀, 0) − :data:`CONTACT_SLACK`, d₀ its distance at the contact (the grasp or
    the release): it leaves or reaches the support without going into it. Sampled, not proved
    (the other pairs of the leg are certified). Raises NotConverged naming the leg, the support,
    the deepest sample's depth and its time.
    """
    from planner.collision.attached import moved_distances, shapes_distance

    grasp = task.grasp
    scene = problem.scene
    assert grasp is not None and scene is not None  # unchecked contacts come from a grasp in a scene
    pick, place, _approach, _lift = _pick_legs(task)
    legs, arm = traj.info["legs"], problem.arm
    for key, leg, contact, what in (
        ("lift", pick + 1, grasp.pick, "lift"),
        ("set_down", place, grasp.place, "set-down"),
    ):
        for name in unchecked.get(key, ()):
            support = scene[name].shapes
            d0 = shapes_distance([s.placed(contact) for s in grasp.shapes], support)
            t = np.linspace(legs[leg]["start_time"], legs[leg]["end_time"], CONTACT_SAMPLES + 1)
            d = moved_distances(grasp.shapes, arm.fk_batch(traj.at(t)[0]), support)
            k = int(np.argmin(d))
            if d[k] < min(d0, 0.0) - CONTACT_SLACK:
                raise NotConverged(
                    f"{problem.path}: the planned row ([scene]): the {what} leg takes {grasp.name} "
                    f"{-d[k]:.3g} m into {name} at t = {t[k]:.4g} s (that pair is not certified there)",
                    status="contact_violated",
                )


#: The points of a pick-and-place in order (those of offset 0 left out) and their keys.
_PICK_POINTS = (
    ("the pre-grasp", "pick_place.pick"),
    ("the grasp", "pick_place.pick"),
    ("the lift", "pick_place.pick"),
    ("the pre-place", "pick_place.place"),
    ("the release", "pick_place.place"),
)


def _point_names(task: Task) -> list[tuple[str, str]]:
    """Return (what, key) of each via point of ``task`` and of its target, in the motion's order."""
    if task.kind != "pick_place":
        return [(f"via point {i}", f"via[{i}]") for i in range(len(task.via))] + [("the target", "target")]
    pick, place, approach, lift = _pick_legs(task)
    chosen = [_PICK_POINTS[i] for i, kept in enumerate((approach, True, lift, approach, True)) if kept]
    return [(f"{what} (via point {i})", key) for i, (what, key) in enumerate(chosen)] + [
        ("the final retreat", "pick_place.place")
    ]


def _named(problem: Problem, task: Task, scenes: list, exc: PlannerError, hint: str = "") -> PlannerError:
    """Return ``exc`` of :func:`planner.plan` with the file, the row and, where it is one, the point named.

    When ``plan`` found a pose unreachable, the first hand pose whose inverse-kinematics
    solutions (within the limits) are all in collision on its leg's model (the point's own
    scene: the grasped object held, left, or in the scene) is named with its key; any other
    failure (the start in collision: then every point's would be too) is the planned row's.
    """
    from planner.collision.model import CollisionModel
    from planner.errors import Unreachable
    from planner.planning.goals import goal_configurations

    targets = [v.value for v in task.via] + [task.target]
    points = zip(_point_names(task), targets, scenes, strict=True)
    # (any other failure, the start in collision or a leg not solved, is the row's)
    for (what, key), target, scene in points if isinstance(exc, Unreachable) else ():
        if target.shape != (4, 4):
            continue
        model = scene if isinstance(scene, CollisionModel) else CollisionModel(problem.arm, scene)
        try:
            goal_configurations(model, problem.q0, target)
        except Unreachable as why:
            return Unreachable(f"{problem.path}: key '{key}': the planned row ([scene]): {what}: {why}{hint}")
    named = copy.copy(exc)  # its class and attributes (status, solver), the message prefixed
    named.args = (f"{problem.path}: the planned row ([scene]): {exc}{hint}",)
    return named


def _pick_legs(task: Task) -> tuple[int, int, bool, bool]:
    """Return (pick, place, approach, lift) of a pick-and-place: the grasp's and the release's via indices.

    ``approach``: a pre-grasp and a pre-place point precede them (approach > 0); ``lift``: a
    lift point follows the grasp (retreat > 0). Leg i of the motion ends at via point i.
    """
    grasp = task.grasp
    assert grasp is not None  # a pick-and-place has one
    times = [v.t for v in task.via]
    pick, place = times.index(grasp.t_pick), times.index(grasp.t_place)
    approach = pick == 1  # the pre-grasp before the grasp, the pre-place before the release
    lift = place - pick - 1 - approach == 1
    return pick, place, approach, lift


def _contacts(task: Task, free) -> tuple[dict[str, list[str]], str]:
    """Return the supports left unchecked, {"lift": names, "set_down": names}, and a hint, or "".

    The supports (:func:`planner.collision.attached.supports`) are the objects of ``free``
    (the scene without the grasped object) the object rests on at the grasp and at the
    release. Each pair object–support is left unchecked only on the leg that leaves or reaches
    that contact along the approach axis: the grasp → lift leg (retreat > 0), the pre-place →
    release leg (approach > 0); keys with none left out. Without that leg (offset 0) the pairs
    stay checked, and a plan from or to the contact can seldom be certified (its clearance is
    ≤ :data:`~planner.collision.attached.SUPPORT_GAP`, often 0): the hint, appended to a
    planned-row failure's message (:func:`_named`), names the field that gives it its leg.
    """
    from planner.collision.attached import supports

    grasp = task.grasp
    assert grasp is not None  # a pick-and-place has one
    _pick, _place, approach, lift = _pick_legs(task)
    unchecked, hints = {}, []
    for leg, hand, key, what, field in (
        (lift, grasp.pick, "lift", "grasp", "retreat"),
        (approach, grasp.place, "set_down", "release", "approach"),
    ):
        resting = supports([s.placed(hand) for s in grasp.shapes], free, exclude=grasp.name)
        if resting and leg:
            unchecked[key] = sorted(resting)
        elif resting:
            hints.append(
                f"{grasp.name} rests on {', '.join(resting)} at the {what}: give pick_place.{field} > 0"
            )
    hint = f" ({'; '.join(hints)}: the leg along the approach axis on which that contact is not checked)"
    return unchecked, hint if hints else ""


def _grasp_scenes(arm, scene, task: Task) -> tuple[list, dict[str, list[str]], str]:
    """Return each leg's scene or CollisionModel of a pick-and-place (:func:`plan_task`), and its contacts.

    The contacts: the supports left unchecked on the lift and on the setting-down leg, and the
    hint for a failure where an offset of 0 leaves a contact without its leg (:func:`_contacts`).
    """
    from planner.collision import CollisionModel, Scene
    from planner.collision.attached import attach

    grasp = task.grasp
    assert grasp is not None  # the caller's branch
    pick, place, approach, lift = _pick_legs(task)
    hand = [b.name for b in arm.geometry.bodies if b.joint == arm.n]
    touching = {(b, grasp.name) for b in hand}
    before = scene
    into = Scene(scene.objects, allowed=scene.allowed | touching) if grasp.from_scene else scene
    free = scene.without(grasp.name) if grasp.from_scene else scene
    left = tuple(dataclasses.replace(s, pose=grasp.place @ s.pose) for s in grasp.shapes)
    after = free.with_object(grasp.name, left)
    out_of = Scene(after.objects, allowed=after.allowed | touching)
    carrying = attach(arm, grasp.shapes, name=grasp.name)
    held = CollisionModel(carrying, free)
    unchecked, hint = _contacts(task, free)
    # the lift off the supports and the setting down on them: those pairs unchecked there only
    # (one model per set of supports: the usual table is both legs')
    models: dict = {(): held}
    for names in (tuple(unchecked.get(key, ())) for key in ("lift", "set_down")):
        if names not in models:
            allowed = free.allowed | {(grasp.name, b) for b in names}
            models[names] = CollisionModel(carrying, Scene(free.objects, allowed=allowed))
    lifting, lowering = (models[tuple(unchecked.get(key, ()))] for key in ("lift", "set_down"))
    scenes = []
    for i in range(len(task.via) + 1):  # leg i ends at via[i] (the last at the target)
        if i < pick:
            scenes.append(before)
        elif i == pick:
            scenes.append(into)
        elif i == pick + 1 and lift:
            scenes.append(lifting)
        elif i == place and approach:
            scenes.append(lowering)
        elif i <= place:
            scenes.append(held)
        elif i == place + 1:
            scenes.append(out_of)
        else:
            scenes.append(after)
    return scenes, unchecked, hint
