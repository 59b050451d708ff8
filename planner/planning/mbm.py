"""MotionBenchMaker folders: read the problems, plan each one, write ROS 2 trajectories and a summary.

A folder laid out as MotionBenchMaker writes its problems (any robot, any number of
scenarios)::

    DIR/<scenario>/sceneNNNN.yaml     moveit_msgs/PlanningScene (planner.collision.Scene.from_moveit)
    DIR/<scenario>/requestNNNN.yaml   moveit_msgs/MotionPlanRequest (start state, joint goal)

(``DIR`` itself is one scenario when it holds request files.) :func:`run` reads every request
(:func:`read_request`), plans each problem with :func:`planner.plan` on one core per worker
process, and writes, for each request, ``OUT/<scenario>/NNNN.json``: a ROS 2
``trajectory_msgs/JointTrajectory`` as JSON (:func:`joint_trajectory`) plus a ``planner``
object ``{status, planning_time_s, min_clearance_m, reason, ...}``; a problem that failed has
no points. Then the summary (:mod:`planner.planning.summary`): ``summary.md``,
``summary.csv`` (one row per scenario and one for all), ``summary.json`` and ``problems.csv``
(one row per problem).

A bad problem never stops the others: a request that lacks one of the arm's joints, a missing
scene file, a start or goal outside the joint limits, a start in collision, a planner failure
or a problem over its time limit is one line of the summary (``failures``). Joints a request
names that the arm lacks (a gripper's fingers) are ignored.

Statuses (``planner.status``): ``solved``; ``invalid`` (the request or scene file refused, a
start or goal outside the limits); ``infeasible`` (:class:`~planner.errors.InfeasibleProblem`:
a start or goal in collision); ``unreachable``; ``not_converged``; ``failed`` (another solver
error); ``time_limit`` (stopped after ``time_limit`` seconds); ``error`` (an internal error or a
worker process that died: a bug to report).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import math
import os
import re
import signal
import threading
import time
import warnings
from collections.abc import Callable

import numpy as np

from planner._checks import (
    MAX_DURATION,
    MAX_MAGNITUDE,
    MAX_SAMPLES,
    as_label,
    as_path,
    as_rates,
    check_count,
    check_number,
    check_positive,
    fmt,
    show,
)
from planner.errors import (
    InfeasibleProblem,
    InvalidInput,
    NotConverged,
    PlannerError,
    ProblemFileError,
    SolverError,
    Unreachable,
)

__all__ = [
    "MbmProblem",
    "MbmRun",
    "find_problems",
    "read_request",
    "default_tip",
    "joint_trajectory",
    "trajectory_metrics",
    "run",
    "MAX_PROBLEMS",
    "POINT_SPACING",
]

#: Most problems in one folder (checked while listing, before anything is read).
MAX_PROBLEMS = 100_000
#: Largest request file [bytes] (a MotionPlanRequest is a few kilobytes).
MAX_REQUEST_BYTES = 1_000_000
#: [s] Largest spacing of a written trajectory's points.
POINT_SPACING = 0.01
#: [s] Points closer than this to a knot of the motion are dropped (the knot is kept).
_NEAR = 1e-6
#: [s] The runner ends a worker that overruns its problem's time limit by this much (a
#: native call that does not return to Python, where the worker's own alarm cannot act).
_GRACE = 30.0
#: [rad, rad/s] An answer must start at the request's start and end at its goal, at rest.
_END_TOL = 1e-6

_REQUEST = re.compile(r"request(\d{1,9})\.yaml")
_SCENARIO = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")
_STATUSES = {
    InfeasibleProblem: "infeasible",
    NotConverged: "not_converged",
    Unreachable: "unreachable",
    InvalidInput: "invalid",
    SolverError: "failed",
}


@dataclasses.dataclass(frozen=True)
class MbmProblem:
    """One MotionBenchMaker problem: ``scenario``/``name`` (``NNNN``), its files, start and goal.

    ``start`` and ``goal`` are the arm's joint values [rad] (n,) in the arm's joint order, or
    None when the request was refused; then ``error`` is the one-line reason (``status``
    "invalid"). ``scene`` is the scene file's path, None when it is missing.
    """

    scenario: str
    name: str
    request: str
    scene: str | None
    start: np.ndarray | None
    goal: np.ndarray | None
    error: str | None = None

    @property
    def label(self) -> str:
        """``scenario/NNNN``: the problem's name in the summary and its file ``OUT/scenario/NNNN.json``."""
        return f"{self.scenario}/{self.name}"


@dataclasses.dataclass(frozen=True)
class MbmRun:
    """The result of :func:`run`: one record per problem, the summary, the files written.

    ``records`` are the ``planner`` objects of the JSON files (plus ``scenario``, ``name``,
    ``joint_names``), in the order of :func:`find_problems`; ``summary`` is
    :func:`planner.planning.summary.summarize` of them; ``files`` the paths written.
    """

    records: list[dict]
    summary: dict
    files: list[str]


# -- reading ---------------------------------------------------------------------------


def _fail(path: str, where: str, reason: str):
    raise ProblemFileError(f"{path}: {where}: {reason}", path=path, key=where)


def _mapping(path: str, value, where: str) -> dict:
    if not isinstance(value, dict):
        _fail(path, where, f"expected a mapping, got {show(value)}")
    return value


def _list(path: str, value, where: str) -> list:
    if not isinstance(value, list):
        _fail(path, where, f"expected a list, got {show(value)}")
    return value


def _number(path: str, value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(path, where, f"expected a number [rad], got {show(value)}")
    x = float(value)
    if not math.isfinite(x) or abs(x) > MAX_MAGNITUDE:
        _fail(path, where, f"expected a finite number within ±{MAX_MAGNITUDE:g} [rad], got {fmt(x)}")
    return x


def _joint_name(path: str, value, where: str) -> str:
    if not isinstance(value, str) or not value:
        _fail(path, where, f"expected a joint name, got {show(value)}")
    return value


def _start_state(path: str, data: dict) -> dict[str, float]:
    """{joint name: value} of ``start_state.joint_state``."""
    state = _mapping(path, data.get("start_state"), "start_state")
    joints = _mapping(path, state.get("joint_state"), "start_state.joint_state")
    names = _list(path, joints.get("name"), "start_state.joint_state.name")
    values = _list(path, joints.get("position"), "start_state.joint_state.position")
    if len(names) != len(values):
        _fail(
            path,
            "start_state.joint_state",
            f"{len(names)} names but {len(values)} positions",
        )
    out: dict[str, float] = {}
    for i, (name, value) in enumerate(zip(names, values, strict=True)):
        name = _joint_name(path, name, f"start_state.joint_state.name[{i}]")
        if name in out:
            _fail(path, f"start_state.joint_state.name[{i}]", f"joint {name!r} is named twice")
        out[name] = _number(path, value, f"start_state.joint_state.position[{i}]")
    return out


def _goal_state(path: str, data: dict) -> dict[str, float]:
    """{joint name: position} of the request's one ``goal_constraints`` entry (joint constraints only)."""
    goals = _list(path, data.get("goal_constraints"), "goal_constraints")
    if len(goals) != 1:
        _fail(
            path,
            "goal_constraints",
            f"expected one goal (a set of joint constraints), got {len(goals)} "
            "(alternative goals are not read)",
        )
    goal = _mapping(path, goals[0], "goal_constraints[0]")
    for key in ("position_constraints", "orientation_constraints", "visibility_constraints"):
        if goal.get(key):
            _fail(path, f"goal_constraints[0].{key}", "only joint constraints are read (a joint goal)")
    joints = _list(path, goal.get("joint_constraints"), "goal_constraints[0].joint_constraints")
    out: dict[str, float] = {}
    for i, entry in enumerate(joints):
        where = f"goal_constraints[0].joint_constraints[{i}]"
        entry = _mapping(path, entry, where)
        name = _joint_name(path, entry.get("joint_name"), where + ".joint_name")
        if name in out:
            _fail(path, where, f"joint {name!r} is constrained twice")
        out[name] = _number(path, entry.get("position"), where + ".position")
    return out


def _arm_values(path: str, values: dict[str, float], joint_names, lower, upper, what: str) -> np.ndarray:
    """Return the arm's joints in its order, checked within [lower, upper]; others are ignored."""
    missing = [j for j in joint_names if j not in values]
    if missing:
        raise ProblemFileError(
            f"{path}: the {what} lacks the arm's joint{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)} (the arm's joints: {', '.join(joint_names)})",
            path=path,
        )
    q = np.array([values[j] for j in joint_names])
    for j, name in enumerate(joint_names):
        if not lower[j] <= q[j] <= upper[j]:
            side = "below its lower" if q[j] < lower[j] else "above its upper"
            raise ProblemFileError(
                f"{path}: the {what} puts {name} at {fmt(q[j])} rad, {side} limit "
                f"[{fmt(lower[j])}, {fmt(upper[j])}] rad",
                path=path,
            )
    return q


def read_request(path, joint_names, lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """Read a MoveIt ``moveit_msgs/MotionPlanRequest`` YAML file: the start and the joint goal.

    ``start_state.joint_state`` (``name``, ``position``) gives the start q₀ and the one entry of
    ``goal_constraints`` (its ``joint_constraints[]``: ``joint_name``, ``position``) the goal
    q_g, each in the arm's joint order. Joints the request names that are not among
    ``joint_names`` (a gripper's fingers) are ignored; the tolerances, weights and the other
    fields of the request (planner id, workspace, scaling factors) are not read.

    Parameters
    ----------
    path : str or os.PathLike
        The request file (at most ``MAX_REQUEST_BYTES``, read by the bounded YAML reader).
    joint_names : sequence of str
        The arm's joints (n).
    lower, upper : array (n,)
        [rad] Joint limits: q₀ and q_g must lie within them.

    Returns
    -------
    (start, goal)
        Arrays (n,) [rad].

    Raises
    ------
    ProblemFileError
        Malformed YAML or fields, a joint named twice, a non-finite value, several or
        non-joint goals, one of the arm's joints missing from the start or the goal, or a
        value outside the limits: one line naming the file, the key and what was wrong.
    """
    from planner.collision.yaml_safe import read_yaml

    path = as_path(path, "request")
    data = read_yaml(path, max_bytes=MAX_REQUEST_BYTES)
    data = _mapping(path, data, "the document")
    names = [as_label(j, "joint_names[]") for j in joint_names]
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    start = _arm_values(path, _start_state(path, data), names, lo, hi, "start state")
    goal = _arm_values(path, _goal_state(path, data), names, lo, hi, "goal")
    return start, goal


def _scenarios(folder: str) -> list[tuple[str, str]]:
    """(name, path) of each scenario folder of ``folder`` (``folder`` itself when it holds requests)."""
    try:
        entries = sorted(os.listdir(folder))
    except OSError as exc:
        raise InvalidInput(f"{folder}: cannot list the folder: {exc.strerror or exc}") from None
    if any(_REQUEST.fullmatch(e) for e in entries):
        return [(os.path.basename(os.path.normpath(os.path.abspath(folder))), folder)]
    return [(e, os.path.join(folder, e)) for e in entries if os.path.isdir(os.path.join(folder, e))]


def find_problems(folder, arm) -> list[MbmProblem]:
    """List and read the problems of a MotionBenchMaker folder, sorted by scenario and number.

    Every ``requestNNNN.yaml`` of each scenario folder is a problem, its scene the
    ``sceneNNNN.yaml`` beside it. A request that :func:`read_request` refuses is a problem with
    ``error`` set (and no start or goal); a missing scene leaves ``scene`` None. A scenario
    folder whose name cannot be a file name (it becomes ``OUT/<scenario>``) is refused.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder (``<scenario>/sceneNNNN.yaml`` + ``requestNNNN.yaml``, or one scenario's).
    arm : planner.robots.Arm
        The arm: its joint names and limits read the requests.

    Returns
    -------
    list of MbmProblem

    Raises
    ------
    InvalidInput
        ``folder`` is not a readable folder, holds no request, more than ``MAX_PROBLEMS``, or
        a scenario folder with requests whose name is not a plain name.
    """
    folder = as_path(folder, "DIR")
    if not os.path.isdir(folder):
        raise InvalidInput(f"{folder}: not a folder (expected <scenario>/requestNNNN.yaml + sceneNNNN.yaml)")
    problems: list[MbmProblem] = []
    for scenario, where in _scenarios(folder):
        try:
            files = sorted(os.listdir(where))
        except OSError:
            continue
        requests = [f for f in files if _REQUEST.fullmatch(f)]
        if not requests:
            continue
        if not _SCENARIO.fullmatch(scenario):
            raise InvalidInput(
                f"{where}: the scenario name {scenario!r} cannot be a file name (letters, digits, "
                "'_', '.', '+', '-', starting with a letter or a digit, at most 64)"
            )
        if len(problems) + len(requests) > MAX_PROBLEMS:
            raise InvalidInput(f"{folder}: more than {MAX_PROBLEMS} requests: not one benchmark folder")
        for request in requests:
            digits = _REQUEST.fullmatch(request).group(1)  # type: ignore[union-attr]
            scene = os.path.join(where, f"scene{digits}.yaml")
            path = os.path.join(where, request)
            start = goal = None
            error = None
            try:
                start, goal = read_request(path, arm.joint_names, arm.lower, arm.upper)
            except PlannerError as exc:
                error = _one_line(exc)
            problems.append(
                MbmProblem(
                    scenario=scenario,
                    name=digits,
                    request=path,
                    scene=scene if os.path.isfile(scene) else None,
                    start=start,
                    goal=goal,
                    error=error,
                )
            )
    if not problems:
        raise InvalidInput(
            f"{folder}: no requestNNNN.yaml in it or in its subfolders (expected "
            "<scenario>/requestNNNN.yaml + sceneNNNN.yaml, as MotionBenchMaker writes them)"
        )
    return problems


def default_tip(urdf) -> str:
    """Return the link after the last revolute joint of the URDF's deepest revolute chain (the flange).

    The frame whose pose is the arm's hand pose when ``--tip`` is not given: for the Panda
    ``panda_link7`` (its prismatic fingers come after it), for a UR5 ``wrist_3_link``; an arm
    without revolute joints takes its deepest moving joint. Every link with collision geometry
    is part of the collision model whatever the tip (the links after it move rigidly with it,
    the joints after it held at 0).

    Raises
    ------
    InvalidInput
        The file cannot be read as a URDF or has no moving joint.
    """
    import pinocchio as pin

    from planner._silence import silenced

    path = as_path(urdf, "--robot")
    if not os.path.isfile(path):
        raise InvalidInput(f"URDF file not found: {path}")
    try:
        with silenced():
            model = pin.buildModelFromUrdf(path)
    except (ValueError, RuntimeError) as exc:
        raise InvalidInput(f"{path}: not a readable URDF: {_one_line(exc)}") from None
    if model.njoints < 2:
        raise InvalidInput(f"{path}: the URDF has no moving joint")
    depth = [0] * model.njoints  # moving joints from the root to joint j
    turns = [0] * model.njoints  # of them, revolute ones (a gripper's fingers are prismatic)
    for j in range(1, model.njoints):
        depth[j] = depth[model.parents[j]] + 1
        turns[j] = turns[model.parents[j]] + ("R" in model.joints[j].shortname())
    if max(turns) > 0:  # the deepest revolute chain, ended at its last revolute joint
        deepest = max(range(1, model.njoints), key=lambda j: (turns[j], -depth[j], -j))
    else:
        deepest = max(range(1, model.njoints), key=lambda j: (depth[j], -j))
    for frame in model.frames:
        if frame.parentJoint == deepest and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    raise InvalidInput(f"{path}: no link follows the joint {model.names[deepest]}: give --tip")


# -- one problem ------------------------------------------------------------------------


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _status(exc: BaseException) -> str:
    for kind, status in _STATUSES.items():
        if isinstance(exc, kind):
            return status
    return "failed" if isinstance(exc, PlannerError) else "error"


def _stamp(seconds: float) -> dict:
    ns = int(round(seconds * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _point_times(traj, spacing: float) -> np.ndarray:
    """Return times [s] from the start: the motion's knots and a uniform grid, ≤ ``spacing`` apart."""
    T = float(traj.duration)
    knots = np.asarray(traj.polynomial.breaks, dtype=float) - float(traj.t[0])
    knots = np.clip(knots, 0.0, T)
    steps = max(1, math.ceil(T / (spacing - 2 * _NEAR)))
    if steps + knots.size > MAX_SAMPLES:
        raise InvalidInput(
            f"the motion of {T:.6g} s needs {steps + knots.size} points {spacing:g} s apart, more than "
            f"{MAX_SAMPLES}"
        )
    grid = np.linspace(0.0, T, steps + 1)
    near = np.abs(grid[:, None] - knots[None, :]).min(axis=1) < _NEAR
    times = np.union1d(knots, grid[~near])
    return times[np.r_[True, np.diff(times) >= _NEAR]]


def joint_trajectory(traj, joint_names, *, spacing: float = POINT_SPACING) -> dict:
    """Return a ROS 2 ``trajectory_msgs/JointTrajectory`` of ``traj`` as JSON data (a dict).

    ``{"header": {"stamp": {"sec", "nanosec"}, "frame_id": ""}, "joint_names": [...],
    "points": [{"positions", "velocities", "accelerations", "effort": [],
    "time_from_start": {"sec", "nanosec"}}, ...]}``. The points are ``traj.at(t)`` (q [rad],
    q̇ [rad/s], q̈ [rad/s²]) at every knot of the motion (the breaks of ``traj.polynomial``)
    and on a uniform grid, at most ``spacing`` seconds apart, times from the trajectory's start
    rounded to the nanosecond (the values are those at the rounded times). Between two points
    the motion of a piecewise cubic is then one cubic, which the quintic Hermite interpolation
    of a ``joint_trajectory_controller`` reproduces exactly.

    Unlike :func:`planner.export.joint_trajectory`, which puts its points either where a
    ``tol`` needs them (further than 10 ms apart) or uniformly at a ``rate`` (not at the
    knots: there the controller's quintic is within a proven position deviation of the motion,
    not equal to it), these points keep every knot, so that the executed motion is the
    planned (certified) one.

    Parameters
    ----------
    traj : planner.Trajectory
        The motion.
    joint_names : sequence of str
        One name per joint of ``traj`` (n).
    spacing : float
        [s] Largest spacing of the points, 1e-4 ≤ spacing ≤ 10.

    Raises
    ------
    InvalidInput
        A wrong number of names, a bad spacing, a motion needing more than ``MAX_SAMPLES``
        points.
    """
    spacing = check_positive(spacing, "spacing [s]", min=1e-4, max=10.0)
    names = [as_label(j, "joint_names[]") for j in joint_names]
    if len(names) != traj.n:
        raise InvalidInput(
            f"joint_names: expected {traj.n} names (the trajectory's joints), got {len(names)}"
        )
    times = _point_times(traj, spacing)
    stamps = [_stamp(t) for t in times]
    rounded = np.array([s["sec"] + 1e-9 * s["nanosec"] for s in stamps])
    t0, t1 = float(traj.t[0]), float(traj.t[-1])
    q, qd, qdd = traj.at(np.clip(t0 + rounded, t0, t1))
    points = [
        {
            "positions": q[k].tolist(),
            "velocities": qd[k].tolist(),
            "accelerations": qdd[k].tolist(),
            "effort": [],
            "time_from_start": stamps[k],
        }
        for k in range(times.size)
    ]
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": names,
        "points": points,
    }


def trajectory_metrics(traj) -> dict:
    """Return the summary's measures of a motion q(t) = ``traj.polynomial`` on [0, T].

    ``motion_time_s`` T [s]; ``squared_jerk`` ∫₀ᵀ ‖q⃛(t)‖² dt [rad²/s⁵], exact for a
    piecewise polynomial of degree d (Gauss–Legendre with d − 2 nodes per piece); and
    ``path_length_rad`` ∫₀ᵀ ‖q̇(t)‖ dt [rad] as Σ ‖q(t_{k+1}) − q(t_k)‖ over samples 1 ms
    apart and the knots (a lower bound, exact to O(ms²)).
    """
    p = traj.polynomial
    T = float(traj.duration)
    jerk = 0.0
    if p.degree >= 3 and T > 0:
        nodes, weights = np.polynomial.legendre.leggauss(max(1, p.degree - 2))
        a, b = p.breaks[:-1], p.breaks[1:]
        t = (0.5 * (a + b))[:, None] + (0.5 * (b - a))[:, None] * nodes[None, :]
        j = p(np.clip(t.ravel(), p.start, p.end), 3).reshape(t.shape + (p.n,))
        jerk = float(np.sum(0.5 * (b - a)[:, None] * weights[None, :] * np.sum(j**2, axis=2)))
    steps = max(1, math.ceil(T / 1e-3))
    times = np.union1d(np.linspace(p.start, p.end, min(steps, MAX_SAMPLES) + 1), p.breaks)
    q = p(times)
    length = float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))
    return {"motion_time_s": T, "squared_jerk": jerk, "path_length_rad": length}


def _clearance(traj) -> float | None:
    """Return the certificate's proven minimum clearance [m] from the trajectory's record, or None."""
    info = traj.info or {}
    value = info.get("min_clearance")
    if value is None and isinstance(info.get("certificate"), dict):
        value = info["certificate"].get("min_clearance")
    return None if value is None else float(value)


def _checked_ends(traj, start: np.ndarray, goal: np.ndarray) -> None:
    """Refuse (SolverError) a motion that does not start at ``start`` and end at ``goal``, at rest."""
    q, qd, _ = traj.at(np.array([float(traj.t[0]), float(traj.t[-1])]))
    errors = {
        "start position": np.max(np.abs(q[0] - start)),
        "goal position": np.max(np.abs(q[1] - goal)),
        "start velocity": np.max(np.abs(qd[0])),
        "end velocity": np.max(np.abs(qd[1])),
    }
    for what, err in errors.items():
        if not err <= _END_TOL:
            raise SolverError(f"the planner's motion misses its {what} by {fmt(float(err))} (rad or rad/s)")


class _TimeUp(BaseException):
    """The problem's time limit (SIGALRM); a BaseException, so that no ``except Exception`` keeps it."""


@dataclasses.dataclass(frozen=True)
class _Task:
    """What a worker needs to solve one problem (picklable)."""

    problem: MbmProblem
    robot: str
    srdf: str
    spheres: str | None
    tip: str
    time_limit: float
    options: dict
    plan: Callable | None


_ARMS: dict = {}  # (robot, srdf, spheres, tip) → Arm, per process


def _arm(robot: str, srdf: str, spheres: str | None, tip: str):
    key = (robot, srdf, spheres, tip)
    if key not in _ARMS:
        from planner.robots import from_urdf

        _ARMS[key] = from_urdf(robot, tip=tip, srdf=srdf, spheres=spheres)
    return _ARMS[key]


def _default_plan() -> Callable:
    import importlib

    try:
        return importlib.import_module("planner.planning.pipeline").plan
    except (ImportError, AttributeError):  # not in this installation
        raise SolverError(
            "planner.plan is not available in this installation (planner.planning.pipeline)"
        ) from None


def _alarm(seconds: float):
    """Arm SIGALRM to raise _TimeUp after ``seconds`` (main thread only); return the undo function."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        return lambda: None

    def fire(signum, frame):
        raise _TimeUp

    previous = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)

    def undo():
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)

    return undo


def _record(problem: MbmProblem, status: str, reason: str | None, **values) -> dict:
    out = {
        "status": status,
        "planning_time_s": None,
        "planning_cpu_s": None,
        "min_clearance_m": None,
        "reason": reason,
        "scenario": problem.scenario,
        "name": problem.name,
        "request": os.path.basename(problem.request),
        "scene": None if problem.scene is None else os.path.basename(problem.scene),
        "motion_time_s": None,
        "squared_jerk": None,
        "path_length_rad": None,
        "plan_status": None,
    }
    out.update(values)
    return out


def _solve(task: _Task) -> tuple[dict, dict | None]:
    """Solve one problem: its record (the JSON's ``planner`` object) and its JointTrajectory (or None).

    Runs in a worker process (or in the calling one): loads the arm (once per process) and
    the scene, calls the planner with the problem's start and goal, ``time_limit`` and the
    options, and checks that its motion starts at the start and ends at the goal at rest. It
    never raises for a failed problem: the record says why (``status``, ``reason``). The
    planning time is the wall time of the planner's call (the collision model's construction
    included; the arm's loading and the scene file's reading not), ``planning_cpu_s`` the
    processor time of this process over the same call (one core's work, whatever the load). Library output is
    silenced and warnings ignored.
    """
    from planner._silence import silenced

    problem = task.problem
    start, goal = problem.start, problem.goal
    if problem.error is not None or start is None or goal is None:
        return _record(problem, "invalid", problem.error or "no start or goal"), None
    if problem.scene is None:
        return _record(problem, "invalid", f"the scene file scene{problem.name}.yaml is missing"), None
    with silenced(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        elapsed = cpu = None
        try:
            from planner.collision import Scene

            arm = _arm(task.robot, task.srdf, task.spheres, task.tip)
            scene = Scene.from_moveit(problem.scene)
            plan = task.plan or _default_plan()
            undo = _alarm(task.time_limit)
            clock, cpu = time.perf_counter(), time.process_time()
            try:
                traj = plan(arm, scene, start, goal, time_limit=task.time_limit, **task.options)
            finally:
                elapsed = time.perf_counter() - clock
                cpu = time.process_time() - cpu
                undo()
            _checked_ends(traj, start, goal)
            message = joint_trajectory(traj, arm.joint_names)
            info = traj.info or {}
            record = _record(
                problem,
                "solved",
                None,
                planning_time_s=elapsed,
                planning_cpu_s=cpu,
                min_clearance_m=_clearance(traj),
                plan_status=info.get("status"),
                **trajectory_metrics(traj),
            )
            return record, message
        except _TimeUp:
            return _record(
                problem,
                "time_limit",
                f"stopped after the time limit of {fmt(task.time_limit)} s",
                planning_time_s=elapsed,
                planning_cpu_s=cpu,
            ), None
        except Exception as exc:  # a failed problem is a record, never a failed run
            reason = _one_line(exc)
            if not isinstance(exc, PlannerError):
                reason = f"internal {type(exc).__name__}: {reason}"
            return _record(problem, _status(exc), reason, planning_time_s=elapsed, planning_cpu_s=cpu), None


# -- many problems ------------------------------------------------------------------------


def _in_process(tasks: list[_Task]):
    for task in tasks:
        yield task, _solve(task)


def _pool(workers: int):
    from planner.sweep.execute import _context, _worker_init

    return cf.ProcessPoolExecutor(
        max_workers=workers, mp_context=_context(), initializer=_worker_init, initargs=(os.getpid(),)
    )


def _pooled(tasks: list[_Task], workers: int):
    """Yield (task, _solve(task)) from a process pool, one problem per worker at a time.

    A worker that overruns its problem's time limit by ``_GRACE`` seconds (a native call its
    alarm cannot interrupt) ends the pool: its problem gets a "time_limit" record, the other
    problems in flight are queued again on a new pool. A worker that dies breaks the pool
    without saying which problem it ran: the first problem found broken gets an "error" record
    and the others are queued again (each restart settles one problem, so the run ends).
    """
    from planner.sweep.execute import _stop

    todo = list(reversed(tasks))
    while todo:
        pool = _pool(workers)
        pending: dict = {}
        try:
            while todo or pending:
                while todo and len(pending) < workers:
                    task = todo.pop()
                    pending[pool.submit(_solve, task)] = (task, time.monotonic())
                done, _ = cf.wait(pending, timeout=1.0, return_when=cf.FIRST_COMPLETED)
                broken = None
                for fut in done:
                    task, _started = pending.pop(fut)
                    try:
                        yield task, fut.result()
                    except cf.process.BrokenProcessPool:
                        broken = (task, "error", "the worker process died (killed, or out of memory)")
                        break
                now = time.monotonic()
                if broken is None:
                    for fut, (task, started) in pending.items():
                        if now - started > task.time_limit + _GRACE:
                            limit = fmt(task.time_limit)
                            broken = (task, "time_limit", f"stopped after the time limit of {limit} s")
                            pending.pop(fut)
                            break
                if broken is not None:
                    task, status, reason = broken
                    yield task, (_record(task.problem, status, reason), None)
                    todo.extend(t for t, _ in pending.values())
                    pending.clear()
                    break
        finally:
            _stop(pool)


def _tasks(problems, *, robot, srdf, spheres, tip, time_limit, options, plan) -> list[_Task]:
    return [
        _Task(
            problem=p,
            robot=robot,
            srdf=srdf,
            spheres=spheres,
            tip=tip,
            time_limit=time_limit,
            options=options,
            plan=plan,
        )
        for p in problems
    ]


def run(
    folder,
    *,
    robot,
    srdf,
    out,
    spheres=None,
    tip: str | None = None,
    workers: int = 1,
    time_limit: float = 60.0,
    seed: int = 0,
    margin: float = 0.0,
    a_max=None,
    j_max=None,
    plan: Callable | None = None,
    progress: Callable | None = None,
) -> MbmRun:
    """Plan every problem of a MotionBenchMaker folder; write their trajectories and the summary.

    The arm is ``planner.robots.from_urdf(robot, tip=tip, srdf=srdf, spheres=spheres)``; each
    problem is solved by (``plan(arm, scene, start, goal, time_limit=time_limit,
    seed=seed, margin=margin, a_max=a_max, j_max=j_max)``, velocity limits from the URDF). The
    files go into an :class:`planner._atomic.OutputSet` under ``out`` and replace the previous
    ones of the same scenarios together at the end (an interrupted run leaves them as they
    were): ``out/<scenario>/NNNN.json`` per problem, ``summary.md``, ``summary.csv``,
    ``summary.json``, ``problems.csv``.

    Parameters
    ----------
    folder : str or os.PathLike
        The MotionBenchMaker folder (:func:`find_problems`).
    robot, srdf : str or os.PathLike
        The arm's URDF and SRDF.
    out : str or os.PathLike
        Output folder (created).
    spheres : str or os.PathLike, optional
        A spherized URDF of the arm (its proxy); without it the proxy is fitted to the meshes.
    tip : str, optional
        The hand frame (default :func:`default_tip`).
    workers : int
        Worker processes, 1 … 256; 1 solves in this process (one core), more on a process
        pool (forkserver, one problem per worker at a time).
    time_limit : float
        [s] Wall time allowed to one problem (0 < time_limit ≤ 10⁴): the planner's own limit,
        and an alarm that stops it there (status ``time_limit``).
    seed, margin, a_max, j_max
        Passed to the planner (``a_max``, ``j_max``: a number for every joint or one per
        joint [rad/s², rad/s³]; None: no such limit).
    plan : callable, optional
        The planner, with :func:`planner.plan`'s signature (default :func:`planner.plan`); a
        module-level function when ``workers`` > 1.
    progress : callable, optional
        Called as ``progress(done, total, failed)`` before the first and after each problem.

    Returns
    -------
    MbmRun

    Raises
    ------
    InvalidInput
        Bad options, a URDF/SRDF that cannot be loaded, a folder without requests, an
        unusable ``out``. A failed problem never raises: its record says why.
    """
    from planner._atomic import OutputSet
    from planner._silence import silenced
    from planner.planning import summary as summaries

    workers = check_count(workers, "workers", min=1, cap=256)
    time_limit = check_positive(time_limit, "time_limit [s]", max=MAX_DURATION)
    seed = check_count(seed, "seed", min=0, cap=2**63 - 1)
    margin = check_number(margin, "margin [m]", min=0.0, max=1.0)
    robot = os.path.abspath(as_path(robot, "robot"))
    srdf = os.path.abspath(as_path(srdf, "srdf"))
    spheres = None if spheres is None else os.path.abspath(as_path(spheres, "spheres"))
    tip = default_tip(robot) if tip is None else as_label(tip, "tip")
    with silenced():
        arm = _arm(robot, srdf, spheres, tip)
    options: dict = {"seed": seed, "margin": margin}
    if a_max is not None:
        options["a_max"] = as_rates(a_max if np.ndim(a_max) else [a_max] * arm.n, arm.n, "a_max [rad/s²]")
    if j_max is not None:
        options["j_max"] = as_rates(
            j_max if np.ndim(j_max) else [j_max] * arm.n, arm.n, "j_max [rad/s³]", max=1e6
        )
    try:
        output = OutputSet(as_path(out, "out"))
    except OSError as exc:
        raise InvalidInput(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
    with output:
        problems = find_problems(folder, arm)
        tasks = _tasks(
            problems,
            robot=robot,
            srdf=srdf,
            spheres=spheres,
            tip=tip,
            time_limit=time_limit,
            options=options,
            plan=plan,
        )
        results = _in_process(tasks) if workers == 1 else _pooled(tasks, workers)
        by_label: dict[str, dict] = {}
        failed = 0
        if progress is not None:
            progress(0, len(tasks), 0)
        for task, (record, message) in results:
            record = {**record, "joint_names": list(arm.joint_names)}
            document = dict(message or _empty(arm.joint_names))
            document["planner"] = {k: v for k, v in record.items() if k != "joint_names"}
            _write(output.path(f"{task.problem.scenario}/{task.problem.name}.json"), json.dumps(document))
            by_label[task.problem.label] = record
            failed += record["status"] != "solved"
            if progress is not None:
                progress(len(by_label), len(tasks), failed)
        records = [by_label[p.label] for p in problems]
        summary = summaries.summarize(records)
        texts = {
            "summary.md": summaries.markdown(summary),
            "summary.csv": summaries.csv_text(summary["rows"]),
            "summary.json": json.dumps(summary, indent=1),
            "problems.csv": summaries.problems_csv(records),
        }
        for name, text in texts.items():
            _write(output.path(name), text)
        scenarios = sorted({p.scenario for p in problems})
        written = output.commit([*scenarios, *texts])
    files = [os.path.join(output.folder, p.scenario, f"{p.name}.json") for p in problems]
    files += [w for w in written if os.path.isfile(w)]
    return MbmRun(records=records, summary=summary, files=files)


def _empty(joint_names) -> dict:
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(joint_names),
        "points": [],
    }


def _write(path: str, text: str) -> None:
    from planner._atomic import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
