"""Plan problem files: an arm with its collision geometry, a scene, a start and a goal.

The TOML schema (problems/README.md, "Plan problems") follows the reaching problems' rules and
messages (:mod:`planner.problems.files`: every key checked, one ``ProblemFileError`` line naming
the file and the dotted key):

``name``, ``description``; ``[robot]`` ``kind = "urdf"``, ``file``, ``tip``, ``srdf``,
``spheres`` (paths relative to the problem file, or with ``package`` inside that installed data
package: ``example-robot-data``, ``rtb-data``); ``[start]`` ``q`` / ``q_deg``; ``[goal]``
``q`` / ``q_deg`` (a configuration) or ``position`` (+ ``rpy_deg``) / ``pose`` (a hand pose;
a position alone is refused: a plan needs the whole pose); ``[limits]`` ``v_max`` (default the
URDF's), ``a_max``, ``j_max``; ``[plan]`` the options of :func:`planner.plan` (``margin``,
``clearance``, ``seed``, ``time_limit``, ``max_iterations``, ``step``, ``shortcuts``,
``cuts``, ``optimize``); ``[scene]`` the obstacles (docs/collision.md).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from planner import _checks
from planner.errors import InvalidInput
from planner.problems.files import (
    CHAIN_KEYS,
    DATA_PACKAGES,
    _angles,
    _beside,
    _limit,
    _package_file,
    _read_toml,
    _scene,
    _Table,
    _target,
    _vector,
    chain_options,
    urdf_arm,
)

__all__ = ["PlanProblem", "load_plan", "is_plan_problem"]

_ROOT = {"name", "description", "robot", "start", "goal", "limits", "plan", "scene"}
_ROBOT = {"kind", "package", "file", "tip", "srdf", "spheres", *CHAIN_KEYS}


@dataclass(frozen=True)
class PlanProblem:
    """A validated plan problem, solved by ``plan(arm, scene, start, goal, **options)``.

    ``goal`` is a configuration (n,) [rad] or a hand pose (4, 4); ``options`` the keyword
    arguments of :func:`planner.plan` given in ``[limits]`` and ``[plan]``.
    """

    name: str
    path: str
    description: str
    arm: object
    scene: object
    start: np.ndarray
    goal: np.ndarray
    options: dict = field(default_factory=dict)


def is_plan_problem(path) -> bool:
    """Return whether the TOML file ``path`` is a plan problem (it has a ``[goal]`` table)."""
    data = _read_toml(os.fspath(path))
    return isinstance(data.get("goal"), dict)


def _file(table: _Table, key: str, *, required: bool) -> str | None:
    name = table.string(key, None, required=required, max_length=_checks.MAX_PATH_LENGTH)
    if name is None:
        return None
    path = name if os.path.isabs(name) else os.path.join(os.path.dirname(table.path), name)
    if not os.path.isfile(path):
        table.fail(
            table.dotted(key), "", reason=f"file not found: {path} (paths are relative to the problem file)"
        )
    return path


def _robot(table: _Table):
    table.string("kind", required=True, choices=("urdf",))
    package = table.string("package", None, choices=tuple(DATA_PACKAGES))
    if package is None:
        urdf = _file(table, "file", required=True)
        srdf = _file(table, "srdf", required=False)
        spheres = _file(table, "spheres", required=False)
    else:  # the files inside an installed data package, as a reaching or task problem's
        name = table.string("file", required=True, max_length=_checks.MAX_PATH_LENGTH)
        urdf, where = _package_file(table, package, name), f"in the data package {package}"
        if not os.path.isfile(urdf):
            table.fail(table.dotted("file"), "", reason=f"URDF not found: {urdf} ({where})")
        srdf, spheres = (
            (_beside(table, key, package, where) or (None, None))[1] for key in ("srdf", "spheres")
        )
    tip = table.string("tip", required=True)
    chain = chain_options(table)
    table.done(_ROBOT)
    arm = urdf_arm(table, urdf, tip, chain, srdf=srdf, spheres=spheres)
    try:
        if arm.geometry is None:
            raise InvalidInput(f"{urdf}: no link has collision geometry: nothing to plan around")
    except InvalidInput as exc:
        table.fail(table.dotted("file"), "", reason=str(exc))
    return arm


def _goal(table: _Table, arm) -> np.ndarray:
    if table.has("q") or table.has("q_deg"):
        q = _angles(table, "q", arm.n, required=True)
        table.done({"q", "q_deg"})
        return q
    target = _target(table)
    if target.shape != (4, 4):
        table.fail(
            table.dotted("position"),
            "",
            reason="a plan's goal is a configuration (q, q_deg) or a whole hand pose "
            "(position + rpy_deg, or pose)",
        )
    return target


def _options(root: _Table, arm) -> dict:
    options: dict = {}
    limits = root.table("limits") or _Table({}, root.path, "limits")
    if limits.has("v_max"):
        options["v_max"] = _limit(limits, "v_max", arm.n)
    for key, value in (("a_max", _limit(limits, "a_max", arm.n)), ("j_max", _jerk(limits, arm.n))):
        if value is not None:
            options[key] = value
    limits.done({"v_max", "a_max", "j_max"})
    plan = root.table("plan") or _Table({}, root.path, "plan")
    numbers = {
        "margin": (0.0, _checks.MAX_LENGTH),
        "clearance": (0.0, _checks.MAX_LENGTH),
        "time_limit": (1e-3, _checks.MAX_DURATION),
        "step": (1e-6, _checks.MAX_MAGNITUDE),
    }
    for key, (lo, hi) in numbers.items():
        if plan.has(key):
            options[key] = plan.number(key, minimum=lo, maximum=hi)
    integers = {
        "seed": (0, 2**63 - 1),
        "max_iterations": (1, 10_000_000),
        "shortcuts": (0, 100_000),
        "cuts": (0, 20),
    }
    for key, (lo, cap) in integers.items():
        if plan.has(key):
            options[key] = plan.integer(key, minimum=lo, cap=cap)
    if plan.has("optimize"):
        options["optimize"] = plan.boolean("optimize")
    plan.done({*numbers, *integers, "optimize"})
    return options


def _jerk(table: _Table, n: int) -> np.ndarray | None:
    value = table.raw("j_max")
    if value is None:
        return None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * n  # one number for every joint (it was refused: "expected a list of n")
    if not isinstance(value, list):
        table.fail(table.dotted("j_max"), f"{n} numbers or one number", value)
    arr = _vector(table, table.dotted("j_max"), value, n)
    for x in arr:
        table.check(
            table.dotted("j_max"), _checks.check_positive, x, min=_checks.MIN_RATE, max=_checks.MAX_JERK
        )
    return arr


def load_plan(path) -> PlanProblem:
    """Read and validate the plan problem file ``path`` (module docstring).

    Raises
    ------
    ProblemFileError
        A missing or malformed file, an unknown key, a wrong type, length or value, a file it
        names that is missing, a start outside the joint limits.
    """
    path = os.fspath(path)
    root = _Table(_read_toml(path), path, "")
    name = root.name("name", os.path.splitext(os.path.basename(path))[0])
    description = root.string("description", "")
    arm = _robot(root.table("robot", required=True))
    start_table = root.table("start", required=True)
    start = _angles(start_table, "q", arm.n, required=True)
    start_table.done({"q", "q_deg"})
    goal = _goal(root.table("goal", required=True), arm)
    options = _options(root, arm)
    scene = _scene(root)
    root.done(_ROOT)
    return PlanProblem(name, path, description, arm, scene, start, goal, options)
