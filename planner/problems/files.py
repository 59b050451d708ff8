"""Problem files: the TOML schema, its validation, and :class:`Problem`.

The schema is documented for users in ``problems/README.md``; this module is its single
implementation. Every check raises :class:`~planner.errors.ProblemFileError` (an
:class:`~planner.errors.InvalidInput`) whose message starts with the file and names the
dotted key and what was expected, or :class:`~planner.errors.Unreachable` when a target
is out of the arm's reach. Units: metres, radians (keys ending in ``_deg`` are degrees),
seconds.
"""

from __future__ import annotations

import inspect
import os
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, NoReturn, overload

import numpy as np

from planner import _checks
from planner.errors import InvalidInput, ProblemFileError, SolverError, Unreachable

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

if TYPE_CHECKING:  # not imported at load: the robots import pinocchio
    from planner.collision import Scene
    from planner.problems.tasks import Task
    from planner.robots import Arm

__all__ = ["Problem", "Controller", "load", "MODES", "EXPECT_KEYS"]

MODES = ("cartesian", "joint", "hybrid", "hybrid-jla")
GO_SIGNALS = ("step", "smooth")  # planner.control.vite.GO_SIGNALS (not imported: no pinocchio at load)
KINDS = ("vite", "humanlike", "follow")
EXPECT_KEYS = {
    "converged": bool,
    "limit_violation": bool,
    "gap": float,
    "gap_tol": float,
    "straightness_max": float,
    "time_max": float,
    "tracking_error_max": float,
    "jumps_max": float,
    "success": bool,
    "min_clearance_min": float,
    "via_error_max": float,
    "jerk_max": float,
}
BASELINES = ("optimal", "optimal-retimed", "retimed")
MAX_FILE_BYTES = 1_000_000  # a problem file is a page of text
_MAX_TEXT = 200  # characters of a one-line string (description, file, tip, ...)
MIN_STEPS = 10  # vite.steps: enough samples for every metric and the optimal baseline (≥ 4)
AT_START_TOL = 1e-3  # m: a target this close to the start hand position is already reached


@dataclass(frozen=True)
class Controller:
    """One row of a comparison.

    A VITE controller (``kind="vite"``), the human-like IK posture reached by a joint
    minimum-jerk motion (``"humanlike"``, ARMAR), or the IK following a hand trajectory
    (``"follow"``, ARMAR). ``options`` are the keyword arguments given to
    :class:`planner.control.MultiReferential` (or ``humanlike`` for ``follow``).
    """

    name: str
    kind: str
    mode: str | None = None
    options: dict = field(default_factory=dict)


@dataclass
class Problem:
    """A validated reaching problem.

    Attributes: ``name``, ``path`` (the file), ``description``, ``arm`` (an
    :class:`~planner.robots.Arm`), ``robot`` (kind and parameters as written), ``q0`` (n,)
    [rad], ``target`` (3,) [m] or (4, 4) pose or ``None`` for a follow problem,
    ``switches`` [(step, target)], ``perturbations`` [(step, Δq (n,))], ``follow_poses``
    (N, 4, 4) and ``follow_dt`` [s] for a follow problem, ``steps`` (VITE horizon), ``dt``
    [s per step], ``controllers`` [:class:`Controller`], ``v_max``, ``a_max`` (n,) or
    ``None``, ``optimizer`` (knots, cost, duration or None, reference),
    ``expect`` {row name: {key: value}}, ``scene`` (the ``[scene]`` table's
    :class:`~planner.collision.Scene`, or ``None``), and ``task`` (the ``[[via]]`` or
    ``[pick_place]`` tables', a :class:`~planner.problems.tasks.Task`, or ``None``).
    """

    name: str
    path: str
    description: str
    arm: Arm
    robot: dict
    q0: np.ndarray
    target: np.ndarray | None
    switches: list
    perturbations: list
    follow_poses: np.ndarray | None
    follow_dt: float | None
    steps: int
    dt: float
    controllers: list
    v_max: np.ndarray | None
    a_max: np.ndarray | None
    optimizer: dict
    expect: dict
    scene: Scene | None = None
    task: Task | None = None

    @property
    def final_target(self) -> np.ndarray:
        """Return the last target the hand must reach.

        The last switch's, else ``target`` (or the last pose of a follow problem).
        """
        if self.follow_poses is not None:
            return self.follow_poses[-1]
        if self.switches:
            return self.switches[-1][1]
        if self.target is None:
            raise InvalidInput(f"problem {self.name!r} has neither a target nor follow poses")
        return self.target

    @property
    def final_position(self) -> np.ndarray:
        """(3,) hand position of :attr:`final_target` [m]."""
        t = self.final_target
        return t[:3, 3] if t.shape == (4, 4) else t


class _Table:
    """One TOML table being read: typed getters that remember which keys were used.

    Each getter validates with :mod:`planner._checks` (the same rules and messages as the
    public functions), naming the value ``"<file>: key '<dotted.key>'"``, and reports a
    failure as :class:`ProblemFileError`.
    """

    def __init__(self, data, path: str, key: str):
        self.path, self.key = path, key
        if not isinstance(data, dict):
            self.fail(key, "a table", data)
        self.data = data
        self.used: set[str] = set()

    def dotted(self, key: str) -> str:
        return f"{self.key}.{key}" if self.key else key

    def where(self, key: str) -> str:
        return f"{self.path}: key '{_printable(key)}'"

    def fail(self, key: str, expected: str, got=None, *, reason: str | None = None) -> NoReturn:
        what = reason or f"expected {expected}, got {_show(got)}"
        raise ProblemFileError(f"{self.where(key)}: {what}", path=self.path, key=key)

    def check(self, key: str, rule, value, **options):
        """``rule(value, name, **options)`` from :mod:`planner._checks`, for the dotted ``key``."""
        try:
            return rule(value, self.where(key), **options)
        except InvalidInput as exc:
            raise ProblemFileError(str(exc), path=self.path, key=key) from None

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default=None, *, required: bool = False):
        self.used.add(key)
        if key not in self.data:
            if required:
                self.fail(self.dotted(key), "", reason="missing (required)")
            return default
        return self.data[key]

    def number(self, key, default=None, *, required=False, positive=False, minimum=None, maximum=None):
        """Return a finite number (> 0 with ``positive``; within [minimum, maximum] when given)."""
        value = self.raw(key, default, required=required)
        if value is None:
            return None
        rule = _checks.check_positive if positive else _checks.check_number
        return self.check(self.dotted(key), rule, value, min=minimum, max=maximum)

    def integer(self, key, default=None, *, required=False, minimum=1, cap):
        """Return an integer in [minimum, cap] (``cap``: one of the caps of :mod:`planner._checks`)."""
        value = self.raw(key, default, required=required)
        if value is None:
            return None
        return self.check(self.dotted(key), _checks.check_count, value, min=minimum, cap=cap)

    def boolean(self, key, default=None, *, required=False):
        value = self.raw(key, default, required=required)
        if value is not None and not isinstance(value, bool):
            self.fail(self.dotted(key), "true or false", value)
        return value

    def string(self, key, default=None, *, required=False, choices=None, max_length=_MAX_TEXT):
        """Return a one-line printable string of at most ``max_length`` characters.

        One of ``choices`` when given.
        """
        value = self.raw(key, default, required=required)
        if value is None:
            return None
        if not isinstance(value, str):
            self.fail(self.dotted(key), "a string", value)
        if choices is not None and value not in choices:
            self.fail(self.dotted(key), "one of " + ", ".join(repr(c) for c in choices), value)
        if len(value) > max_length or not value.isprintable():
            self.fail(self.dotted(key), f"one line of at most {max_length} printable characters", value)
        return value

    def name(self, key, default=None, *, required=False):
        """Return a name that becomes a file name (:func:`planner._checks.as_name`)."""
        value = self.raw(key, default, required=required)
        return None if value is None else self.check(self.dotted(key), _checks.as_name, value)

    def vector(self, key, n=None, *, required=False, scale=1.0, positive=False):
        value = self.raw(key, None, required=required)
        if value is None:
            return None
        return _vector(self, self.dotted(key), value, n, scale=scale, positive=positive)

    @overload
    def table(self, key: str, *, required: Literal[True]) -> _Table: ...
    @overload
    def table(self, key: str, *, required: bool = False) -> _Table | None: ...
    def table(self, key: str, *, required: bool = False) -> _Table | None:
        value = self.raw(key, None, required=required)
        return None if value is None else _Table(value, self.path, self.dotted(key))

    def tables(self, key, *, cap: int = _checks.MAX_WAYPOINTS) -> list[_Table]:
        value = self.raw(key, [])
        if not isinstance(value, list):
            self.fail(self.dotted(key), "an array of tables ([[...]])", value)
        if len(value) > cap:
            self.fail(self.dotted(key), f"at most {cap} tables", value)
        return [_Table(v, self.path, f"{self.dotted(key)}[{i}]") for i, v in enumerate(value)]

    def done(self, allowed=None):
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            keys = sorted(allowed if allowed is not None else self.used)
            self.fail(
                self.dotted(unknown[0]),
                "",
                reason=f"unknown key; allowed here: {', '.join(keys)}",
            )


def _printable(key: str) -> str:
    """Return a key as printed in a message: itself when short and printable, else escaped and cut."""
    if key.isprintable() and len(key) <= 80:
        return key
    text = repr(key)[1:-1]
    return text if len(text) <= 80 else text[:77] + "..."


def _gains(table: _Table) -> dict:
    """Return the VITE gains given in ``table``: α, β, γ, w_x, w_θ.

    Each > 0; the controller checks their ranges.
    """
    gains = {key: table.number(key, positive=True) for key in ("alpha", "beta", "gamma", "w_x", "w_theta")}
    return {key: value for key, value in gains.items() if value is not None}


#: Keys of the velocity-damper collision rows (planner.control.MultiReferential, scene problems).
DAMPER_KEYS = ("xi", "d_influence", "d_safe", "rows_per_pair")


def _damper(table: _Table) -> dict:
    """Return the damper options given in ``table``: ξ [m/s], d_i, d_s [m], rows per exact pair."""
    out = {
        "xi": table.number("xi", positive=True, maximum=_checks.MAX_LENGTH),
        "d_influence": table.number("d_influence", positive=True, maximum=_checks.MAX_LENGTH),
        "d_safe": table.number("d_safe", minimum=0.0, maximum=_checks.MAX_LENGTH),
        "rows_per_pair": table.integer("rows_per_pair", cap=10_000),
    }
    return {key: value for key, value in out.items() if value is not None}


def _go(table: _Table) -> dict:
    """Return the GO signal given in ``table``: ``go`` ("step" | "smooth") and ``go_time`` [s]."""
    out = {"go": table.string("go", None, choices=GO_SIGNALS)}
    out["go_time"] = table.number("go_time", positive=True, maximum=_checks.MAX_DURATION)
    return {key: value for key, value in out.items() if value is not None}


def _merged(shared: dict, own: dict) -> dict:
    """Return a controller's options: ``[vite]``'s, overridden by its own.

    A shared ``go_time`` does not follow a controller that sets ``go = "step"`` (it has
    none).
    """
    opts = {**shared, **own}
    if opts.get("go", "step") == "step" and "go_time" not in own:
        opts.pop("go_time", None)
    return opts


_show = _checks.show


def _vector(table: _Table, key: str, value, n, *, scale=1.0, positive=False) -> np.ndarray:
    want = f"a list of {n} numbers" if n else "a list of numbers"
    if not isinstance(value, list):
        table.fail(key, want, value)
    if (n is not None and len(value) != n) or len(value) > _checks.MAX_WAYPOINTS:
        table.fail(key, want, value)
    for i, v in enumerate(value):  # the entry that is not a number, named (a list of n is not news)
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            table.fail(key, "", reason=f"expected {want}, got {_show(v)} at entry {i}")
    bound = _checks.MAX_MAGNITUDE  # a coordinate, an angle (scale ≤ 1: degrees to radians), a rate
    arr = table.check(key, lambda v, name: _checks.as_vector(v, len(v), name, bound=bound), value) * scale
    if positive and not np.all(arr > 0):
        i = int(np.flatnonzero(~(arr > 0))[0])
        table.fail(key, "", reason=f"expected numbers > 0, got {_show(value[i])} at entry {i}")
    return arr


@overload
def _angles(table: _Table, base: str, n: int, *, required: Literal[True]) -> np.ndarray: ...
@overload
def _angles(table: _Table, base: str, n: int, *, required: bool) -> np.ndarray | None: ...
def _angles(table: _Table, base: str, n: int, *, required: bool) -> np.ndarray | None:
    """Return the angles ``base`` [rad] or ``base_deg`` [deg], exactly one of them."""
    both = table.has(base) and table.has(base + "_deg")
    if both:
        table.fail(table.dotted(base), "", reason=f"give '{base}' [rad] or '{base}_deg' [deg], not both")
    if table.has(base + "_deg"):
        return table.vector(base + "_deg", n, scale=np.pi / 180.0)
    if required and not table.has(base):
        table.fail(table.dotted(base), "", reason=f"missing: give '{base}' [rad] or '{base}_deg' [deg]")
    return table.vector(base, n)


def _limit(table: _Table, key: str, n: int) -> np.ndarray | None:
    value = table.raw(key)
    if value is None:
        return None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * n
    arr = _vector(table, table.dotted(key), value, n)
    for x in arr:
        table.check(table.dotted(key), _checks.check_positive, x, min=_checks.MIN_RATE, max=_checks.MAX_RATE)
    return arr


def _rpy(rpy_deg: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) · Ry(pitch) · Rx(roll) from [roll, pitch, yaw] in degrees."""
    r, p, y = np.radians(rpy_deg)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _target(table: _Table, extra=()) -> np.ndarray:
    """Return a hand target.

    ``position`` [m] (3,), optionally with ``rpy_deg`` (a pose), or a ``pose`` (4 × 4,
    rows).
    """
    if table.has("pose"):
        if table.has("position") or table.has("rpy_deg"):
            table.fail(table.dotted("pose"), "", reason="give 'pose', or 'position' (+ 'rpy_deg'), not both")
        rows = table.raw("pose")
        if not isinstance(rows, list) or len(rows) != 4:
            table.fail(table.dotted("pose"), "4 rows of 4 numbers", rows)
        T = np.array([_vector(table, table.dotted("pose"), r, 4) for r in rows])
        from planner._checks import as_pose

        try:
            T = as_pose(T, "pose")
        except InvalidInput as exc:
            table.fail(table.dotted("pose"), "", reason=str(exc))
        table.done({"pose", *extra})
        return T
    p = table.vector("position", 3, required=True)
    rpy = table.vector("rpy_deg", 3)
    table.done({"position", "rpy_deg", *extra})
    if rpy is None:
        return p
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _rpy(rpy), p
    return T


_FACTORIES = ("armar7", "hoap2", "iiwa7", "iiwa14", "urdf")

#: Data packages a URDF can come from (``robot.package``): distribution → its robots folder.
DATA_PACKAGES = {
    "example-robot-data": "cmeel.prefix/share/example-robot-data/robots",
    "rtb-data": "rtbdata",
}


class MissingDataPackage(ProblemFileError):
    """The problem's URDF is in a data package that is not installed (``reach-planner[robots]``).

    Its :attr:`package` names the distribution.
    """

    def __init__(self, message: str, *, package: str | None = None, **where):
        super().__init__(message, **where)
        self.package = package


def _package_file(table, package: str, file: str) -> str:
    """Return the path of ``file`` inside the installed data ``package``."""
    import importlib.metadata

    try:
        dist = importlib.metadata.distribution(package)
    except importlib.metadata.PackageNotFoundError:
        key = table.dotted("package")
        raise MissingDataPackage(
            f"{table.where(key)}: the data package {package!r} is not installed "
            "(pip install 'reach-planner[robots]')",
            package=package,
            path=table.path,
            key=key,
        ) from None
    if os.path.isabs(file) or ".." in file.replace("\\", "/").split("/"):
        table.fail(
            table.dotted("file"), "", reason="a file inside a data package is a relative path without '..'"
        )
    return str(dist.locate_file(f"{DATA_PACKAGES[package]}/{file}"))


def _beside(table: _Table, key: str, package: str | None, where: str) -> tuple[str, str] | None:
    """Return (as written, path) of the URDF's companion file ``key`` (srdf, spheres), or None.

    In the data package when the URDF is, else relative to the problem file.
    """
    name = table.string(key, None, max_length=_checks.MAX_PATH_LENGTH)
    if name is None:
        return None
    if package is not None:
        path = _package_file(table, package, name)
    else:
        path = name if os.path.isabs(name) else os.path.join(os.path.dirname(table.path), name)
    if not os.path.isfile(path):
        table.fail(table.dotted(key), "", reason=f"file not found: {path} ({where})")
    return name, path


#: The [robot] keys of a URDF arm that choose its joints: ``base`` (the frame it starts from)
#: and ``locked`` (a table: joint name → value [rad or m] of joints off the chain or before it).
CHAIN_KEYS = ("base", "locked")


def chain_options(table: _Table) -> dict:
    """Return the [robot] table's ``base`` and ``locked`` (joint name → number) where given."""
    out: dict = {}
    base = table.string("base", None)
    if base is not None:
        out["base"] = base
    locked = table.table("locked")
    if locked is not None:
        out["locked"] = {name: locked.number(name) for name in locked.data}
    return out


def urdf_arm(table: _Table, urdf, tip, chain: dict, **files):
    """Return :func:`planner.robots.from_urdf` of the table's URDF with ``chain`` (:func:`chain_options`).

    ``files``: ``srdf``, ``spheres`` (paths). A refusal fails the key it is about.
    """
    from planner import robots

    try:
        return robots.from_urdf(urdf, tip=tip, **chain, **files)
    except InvalidInput as exc:
        text = str(exc)
        prefixes = (("locked", "locked"), ("base frame", "base"), ("tip frame", "tip"))
        key = next((key for prefix, key in prefixes if text.startswith(prefix)), "file")
        table.fail(table.dotted(key), "", reason=text)


def _robot(table: _Table):
    from planner import robots

    kind = table.string("kind", required=True, choices=_FACTORIES)
    params = table.table("params")
    kwargs = {}
    if kind == "urdf":
        file = table.string("file", required=True, max_length=4096)
        tip = table.string("tip", required=True)
        package = table.string("package", None, choices=tuple(DATA_PACKAGES))
        if package is not None:
            urdf = _package_file(table, package, file)
            where = f"in the data package {package}"
        else:
            urdf = file if os.path.isabs(file) else os.path.join(os.path.dirname(table.path), file)
            where = "paths are relative to the problem file"
        if not os.path.isfile(urdf):
            table.fail(table.dotted("file"), "", reason=f"URDF not found: {urdf} ({where})")
        if params is not None:
            table.fail(params.key, "", reason="a URDF arm takes no params (edit the URDF)")
        extra = {key: _beside(table, key, package, where) for key in ("srdf", "spheres")}
        chain = chain_options(table)
        table.done({"kind", "file", "tip", "package", "srdf", "spheres", *CHAIN_KEYS})
        arm = urdf_arm(table, urdf, tip, chain, **{k: v[1] for k, v in extra.items() if v})
        record = {"kind": kind, "file": file, "tip": tip, **({"package": package} if package else {})}
        record.update({k: v[0] for k, v in extra.items() if v})
        record.update(chain)
        return arm, record
    table.done({"kind", "params"})
    factory = getattr(robots, kind)
    if params is not None:
        names = [p for p in inspect.signature(factory).parameters]
        for key, value in params.data.items():
            if key not in names:
                params.fail(
                    params.dotted(key), "", reason=f"unknown parameter of {kind}; allowed: {', '.join(names)}"
                )
            if isinstance(value, list):
                kwargs[key] = params.vector(key).tolist()
            else:
                kwargs[key] = params.number(key)
    try:
        arm = factory(**kwargs)
    except InvalidInput as exc:
        table.fail(table.dotted("params"), "", reason=str(exc))
    return arm, {"kind": kind, **kwargs}


def _reach_radius(arm) -> float:
    """Return an upper bound on ‖x − o₁‖ over all q [m], o₁ the first joint's origin.

    The sum of the distances between successive joint origins and to the tip (rigid links),
    plus the largest stroke of each prismatic joint.
    """
    links = [j.placement[:3, 3] for j in arm.joints[1:]] + [arm.tip_placement[:3, 3]]
    total = sum(float(np.linalg.norm(v)) for v in links)
    for j, lo, hi in zip(arm.joints, arm.lower, arm.upper, strict=True):
        if not j.revolute:
            total += max(abs(lo), abs(hi))
    return total


def _first_joint_origin(arm) -> np.ndarray:
    return np.asarray(arm.joints[0].placement[:3, 3], dtype=float)


def _check_reach(problem_path: str, key: str, arm, target: np.ndarray, q0: np.ndarray) -> None:
    """Raise :class:`Unreachable` when ``target`` is out of reach.

    Beyond the chain's length, or (ARMAR) with no feasible closed-form IK under the joint
    limits, or (other arms) not reached by the numeric IK within the limits.
    """
    p = target[:3, 3] if target.shape == (4, 4) else target
    radius = _reach_radius(arm)
    dist = _distance(p, _first_joint_origin(arm))
    where = f"{problem_path}: key '{key}'"
    if dist > radius:
        raise Unreachable(
            f"{where}: target {_checks.fmt_vector(p)} m is out of reach of {arm.name} "
            f"(distance {_checks.fmt(dist)} m from the shoulder > arm length {radius:.3f} m)"
        )
    try:
        from planner import ik
    except ImportError:  # the IK module is not installed: the length bound is all we can check
        return
    try:
        if getattr(arm, "dh", None) is not None and target.shape == (4, 4):
            ik.ArmarIK(arm).nearest(target, q0)
        else:
            ik.solve_numeric(arm, target, q0)
    except Unreachable as exc:
        raise Unreachable(f"{where}: {exc}") from None
    except InvalidInput as exc:
        raise ProblemFileError(f"{where}: {exc}", path=problem_path, key=key) from None
    except SolverError as exc:
        raise Unreachable(
            f"{where}: the IK found no configuration within the limits that reaches it ({exc})"
        ) from None


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    """Return ‖a − b‖ without overflow for extreme finite coordinates (scaled by the largest)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if not np.all(np.isfinite(d)):
        return np.inf
    scale = float(np.max(np.abs(d)))
    return 0.0 if scale == 0 else scale * float(np.linalg.norm(d / scale))


def _check_moves(problem_path: str, arm, q0: np.ndarray, target: np.ndarray) -> None:
    """Refuse a first target the hand already reaches at the start.

    Within :data:`AT_START_TOL`, the runner's convergence radius: there is no motion to
    compare.
    """
    p = target[:3, 3] if target.shape == (4, 4) else target
    d = _distance(arm.position(q0), p)
    if d <= AT_START_TOL:
        raise ProblemFileError(
            f"{problem_path}: key 'target': the hand is already there at the start "
            f"(distance {d * 1e3:.3g} mm ≤ {AT_START_TOL * 1e3:g} mm): nothing to reach",
            path=problem_path,
            key="target",
        )


def _check_path(problem_path: str, arm, poses: np.ndarray) -> None:
    """Raise :class:`Unreachable` naming the first pose of a follow path without IK solution.

    The first pose that has no feasible closed-form IK solution (empty θ1 intervals,
    :meth:`ArmarIK.intervals`).
    """
    from planner.ik import ArmarIK

    ik = ArmarIK(arm)
    for k, T in enumerate(poses):
        try:
            feasible = bool(ik.intervals(T))
            why = "no IK solution within the joint limits"
        except Unreachable as exc:
            feasible, why = False, str(exc)
        if not feasible:
            raise Unreachable(
                f"{problem_path}: key 'follow.waypoints': hand pose {k} of the path, at "
                f"{_checks.fmt_vector(T[:3, 3])} m: {why} ({arm.name})",
                index=k,
            )


def _controllers(root: _Table, arm, shared: dict) -> list[Controller]:
    """Return the ``[[controller]]`` rows (``shared``: the ``[vite]`` options they inherit)."""
    tables = root.tables("controller", cap=64)
    if not tables:
        return [Controller(name=m, kind="vite", mode=m) for m in MODES]
    out, names = [], set()
    allowed_vite = {
        "name",
        "kind",
        "mode",
        "projection",
        "solver",
        "alpha",
        "beta",
        "gamma",
        "w_x",
        "w_theta",
        "go",
        "go_time",
        "collision",
        *DAMPER_KEYS,
    }
    for t in tables:
        name = t.name("name", required=True)
        if name in names or name in BASELINES:
            t.fail(t.dotted("name"), "", reason=f"duplicate or reserved controller name {name!r}")
        names.add(name)
        kind = t.string("kind", "vite", choices=KINDS)
        if kind in ("humanlike", "follow") and getattr(arm, "dh", None) is None:
            t.fail(
                t.dotted("kind"), "", reason=f"kind {kind!r} needs the closed-form IK: robot.kind = 'armar7'"
            )
        if kind == "vite":
            mode = t.string(
                "mode", name if name in MODES else None, required=name not in MODES, choices=MODES
            )
            opts = {}
            proj = t.string("projection", None, choices=("closed-form", "qp"))
            if proj is not None:
                opts["projection"] = proj
            solver = t.string("solver")
            if solver is not None:
                opts["solver"] = solver
                where = proj or shared.get("projection")
                if where != "qp":
                    t.fail(
                        t.dotted("solver"),
                        "",
                        reason="a QP solver applies to projection = 'qp' only (set it here or in [vite])",
                    )
            opts.update(_gains(t))
            opts.update(_go(t))
            opts.update(_damper(t))
            collision = t.boolean("collision")
            if collision is not None:
                opts["collision"] = collision
            t.done(allowed_vite)
            out.append(Controller(name=name, kind=kind, mode=mode, options=opts))
        elif kind == "follow":
            humanlike = t.boolean("humanlike", True)
            t.done({"name", "kind", "humanlike"})
            out.append(Controller(name=name, kind=kind, options={"humanlike": humanlike}))
        else:
            t.done({"name", "kind"})
            out.append(Controller(name=name, kind=kind))
    return out


def _check_controllers(root: _Table, arm, controllers: list, dt: float) -> None:
    """Build each VITE controller once, so that a value it refuses is reported now.

    A value the controller refuses (an unknown QP solver, α > 1, …) is reported now,
    naming the controller, not mid-run.
    """
    from planner.control import MultiReferential
    from planner.control.damper import check_damper

    for i, c in enumerate(controllers):
        if c.kind == "vite":
            options = {k: v for k, v in c.options.items() if k != "collision" and k not in DAMPER_KEYS}
            try:
                MultiReferential(arm, c.mode, dt=dt, **options)
                check_damper(*(c.options.get(k) for k in DAMPER_KEYS))
            except InvalidInput as exc:
                root.fail(f"controller[{i}]", "", reason=f"controller {c.name!r}: {exc}")


def _follow(table: _Table) -> tuple[np.ndarray, float]:
    """Return hand poses along ``waypoints`` [m] at constant orientation ``rpy_deg``.

    Each segment a Flash–Hogan minimum-jerk profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ lasting
    ``segment_time`` [s], sampled every ``dt`` [s].
    """
    rows = table.raw("waypoints", required=True)
    if not isinstance(rows, list) or not 2 <= len(rows) <= _checks.MAX_WAYPOINTS:
        table.fail(
            table.dotted("waypoints"), f"a list of 2 to {_checks.MAX_WAYPOINTS} positions [x, y, z]", rows
        )
    W = np.array([_vector(table, f"{table.dotted('waypoints')}[{i}]", r, 3) for i, r in enumerate(rows)])
    rpy = table.vector("rpy_deg", 3, required=True)
    seg = table.number("segment_time", required=True, positive=True, maximum=_checks.MAX_DURATION)
    dt = table.number("dt", required=True, positive=True, minimum=_checks.MIN_DT, maximum=_checks.MAX_DT)
    table.done({"waypoints", "rpy_deg", "segment_time", "dt"})
    ratio = seg / dt
    m = int(round(ratio))
    if m < 2 or abs(ratio - m) > 1e-6 * m:
        table.fail(
            table.dotted("segment_time"),
            "",
            reason=f"segment_time = {seg:g} s must be a whole number (≥ 2) of follow.dt = {dt:g} s steps "
            f"(it is {ratio:.6g} steps)",
        )
    table.check(
        table.dotted("segment_time"), _checks.check_size, (len(W) - 1) * m + 1, cap=_checks.MAX_SAMPLES
    )
    tau = np.arange(m) / m
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    segments = [W[i] + s[:, None] * (W[i + 1] - W[i]) for i in range(len(W) - 1)]
    P = np.vstack([*segments, W[-1:]])
    Ts = np.repeat(np.eye(4)[None], len(P), axis=0)
    Ts[:, :3, :3] = _rpy(rpy)
    Ts[:, :3, 3] = P
    return Ts, dt


def _expect(root: _Table, rows: set[str]) -> dict:
    table = root.table("expect")
    if table is None:
        return {}
    out = {}
    for name in table.data:
        if name not in rows:
            table.fail(table.dotted(name), "", reason=f"no such row; rows are: {', '.join(sorted(rows))}")
        sub = table.table(name, required=True)
        exp = {}
        for key, kind in EXPECT_KEYS.items():
            if kind is bool:
                v = sub.boolean(key)
            else:
                v = sub.number(key, minimum=0.0 if key != "gap" else None)  # any finite
            if v is not None:
                exp[key] = v
        if ("gap" in exp) != ("gap_tol" in exp):
            sub.fail(sub.dotted("gap_tol"), "", reason="'gap' and 'gap_tol' go together")
        sub.done(set(EXPECT_KEYS))
        out[name] = exp
    table.done()
    return out


def _read_toml(path: str) -> dict:
    """Return the TOML table of the file ``path``: UTF-8 text of at most :data:`MAX_FILE_BYTES`."""
    try:
        with open(path, "rb") as f:
            blob = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ProblemFileError(f"{path}: cannot read problem file: {exc.strerror}", path=path) from None
    if len(blob) > MAX_FILE_BYTES:
        raise ProblemFileError(f"{path}: larger than {MAX_FILE_BYTES} bytes: not a problem file", path=path)
    try:
        text = blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProblemFileError(
            f"{path}: not UTF-8 text (byte {exc.start}): a problem file is TOML, which is UTF-8", path=path
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemFileError(f"{path}: not valid TOML: {exc}", path=path) from None
    except RecursionError:
        raise ProblemFileError(
            f"{path}: not valid TOML: arrays or tables nested too deeply", path=path
        ) from None


_ROOT_KEYS = {
    "name",
    "description",
    "robot",
    "start",
    "target",
    "follow",
    "switch",
    "perturbation",
    "vite",
    "controller",
    "limits",
    "optimizer",
    "expect",
    "sweep",
    "scene",
    "via",
    "pick_place",
}
_VITE_KEYS = {"steps", "dt", "alpha", "beta", "gamma", "w_x", "w_theta", "projection", "go", "go_time"}
_VITE_KEYS |= set(DAMPER_KEYS)  # the collision rows' options (problems with a [scene])
_OPTIMIZER_KEYS = {"knots", "cost", "duration", "reference", "joint_weight"}
_REACH_ONLY = "switches and perturbations apply to a reach, not to [follow]"


def _start(root: _Table, arm) -> np.ndarray:
    """[start]: q0 (n,) [rad], within the joint limits."""
    start = root.table("start", required=True)
    q0 = _angles(start, "q", arm.n, required=True)
    start.done({"q", "q_deg"})
    if not arm.within_limits(q0):
        key = "q_deg" if start.has("q_deg") else "q"  # the key the file gives, in its unit
        scale, unit = (180.0 / np.pi, "°") if key == "q_deg" else (1.0, " rad")
        j = int(np.argmax((q0 < arm.lower) | (q0 > arm.upper)))
        start.fail(
            start.dotted(key),
            "",
            reason=f"start configuration is outside the joint limits of {arm.name}: joint {j + 1} "
            f"({arm.joint_names[j]}) at {_checks.fmt(scale * q0[j])}{unit} is outside "
            f"[{_checks.fmt(scale * arm.lower[j])}, {_checks.fmt(scale * arm.upper[j])}]{unit}",
        )
    return q0


def _goal(root: _Table, arm, q0: np.ndarray):
    """Read the goal: (target, follow_poses, follow_dt), the absent ones None.

    [target] (a reach: target (3,) or (4, 4), reachable) or [follow] (a hand trajectory
    of an ARMAR arm).
    """
    if not root.has("follow"):
        target = _target(root.table("target", required=True))
        _check_reach(root.path, "target", arm, target, q0)
        return target, None, None
    if root.has("target"):
        root.fail("target", "", reason="give [target] (a reach) or [follow] (a hand trajectory), not both")
    if getattr(arm, "dh", None) is None:
        root.fail("follow", "", reason="following a hand trajectory needs robot.kind = 'armar7'")
    follow_poses, follow_dt = _follow(root.table("follow", required=True))
    _check_path(root.path, arm, follow_poses)
    return None, follow_poses, follow_dt


def _switches(root: _Table, arm, target, q0: np.ndarray) -> list:
    """Read [[switch]]: [(step, target)], steps increasing.

    Targets of the kind of [target] (none for a [follow] problem, ``target`` None),
    reachable.
    """
    switches: list = []
    tables = root.tables("switch")
    if tables and target is None:
        root.fail("switch", "", reason=_REACH_ONLY)
    for t in tables:
        step = t.integer("step", required=True, cap=_checks.MAX_STEPS)
        tgt = _target(t, extra=("step",))
        if tgt.shape != target.shape:
            t.fail(t.dotted("position"), "", reason="a switch target must be of the same kind as [target]")
        if switches and step <= switches[-1][0]:
            t.fail(t.dotted("step"), "", reason="switch steps must increase")
        _check_reach(root.path, t.key, arm, tgt, q0)
        switches.append((step, tgt))
    return switches


def _perturbations(root: _Table, arm) -> list:
    """[[perturbation]]: [(step, Δq (n,) [rad])], each |Δq_j| within the joint's range."""
    perturbations = []
    for t in root.tables("perturbation"):
        step = t.integer("step", required=True, cap=_checks.MAX_STEPS)
        dq = _angles(t, "dq", arm.n, required=True)
        t.done({"step", "dq", "dq_deg"})
        span = arm.upper - arm.lower
        if np.any(np.abs(dq) > span):
            i = int(np.argmax(np.abs(dq) > span))
            t.fail(
                t.dotted("dq"),
                "",
                reason=f"joint {i}: a kick of {dq[i]:g} rad is larger than the joint's range {span[i]:g} rad",
            )
        perturbations.append((step, dq))
    return perturbations


def _vite(root: _Table) -> tuple[int, float, dict]:
    """Read [vite]: (steps, dt [s], the options shared by every VITE controller).

    The shared options: gains, go signal, projection.
    """
    vite = root.table("vite") or _Table({}, root.path, "vite")
    steps = vite.integer("steps", 600, minimum=MIN_STEPS, cap=_checks.MAX_STEPS)
    dt = vite.number("dt", 0.01, positive=True, minimum=_checks.MIN_DT, maximum=_checks.MAX_DT)
    shared = {**_gains(vite), **_go(vite), **_damper(vite)}
    proj = vite.string("projection", None, choices=("closed-form", "qp"))
    if proj is not None:
        shared["projection"] = proj
    vite.done(_VITE_KEYS)
    return steps, dt, shared


def _check_events(root: _Table, steps: int, switches: list, perturbations: list) -> None:
    """Check that every switch and perturbation step lies within the horizon ``steps``."""
    for section, events in (("switch", switches), ("perturbation", perturbations)):
        for i, (s, _) in enumerate(events):
            if s >= steps:
                root.fail(
                    f"{section}[{i}].step", "", reason=f"step {s} is beyond the horizon vite.steps = {steps}"
                )


def _problem_controllers(root: _Table, arm, shared: dict, dt: float, target, follow_poses) -> list:
    """Read [[controller]] with the shared [vite] options merged into the VITE ones.

    Of kinds that fit the problem (follow only for [follow]; humanlike only for a pose
    target).
    """
    controllers = [
        Controller(c.name, c.kind, c.mode, _merged(shared, c.options)) if c.kind == "vite" else c
        for c in _controllers(root, arm, shared)
    ]
    _check_controllers(root, arm, controllers, dt)
    if follow_poses is not None and any(c.kind != "follow" for c in controllers):
        root.fail("controller", "", reason="a [follow] problem takes controllers of kind 'follow' only")
    if follow_poses is None and any(c.kind == "follow" for c in controllers):
        root.fail("controller", "", reason="kind 'follow' needs a [follow] section")
    if target is not None and target.shape != (4, 4):
        for i, c in enumerate(controllers):
            if c.kind == "humanlike":
                root.fail(
                    f"controller[{i}].kind",
                    "",
                    reason="kind 'humanlike' needs a pose target (target.rpy_deg or target.pose)",
                )
    return controllers


def _limits(root: _Table, n: int):
    """[limits]: (v_max, a_max), each (n,) or None, both or neither."""
    limits = root.table("limits") or _Table({}, root.path, "limits")
    v_max, a_max = _limit(limits, "v_max", n), _limit(limits, "a_max", n)
    limits.done({"v_max", "a_max"})
    if (v_max is None) != (a_max is None):
        limits.fail("limits.a_max", "", reason="retiming needs both v_max [rad/s] and a_max [rad/s²]")
    return v_max, a_max


def _optimizer(root: _Table, dt: float, names: list[str]) -> dict:
    """Read [optimizer]: knots, cost, duration, reference, joint_weight.

    duration: ≥ 4 steps of dt, or None; reference: a controller's name, or None.
    """
    opt = root.table("optimizer") or _Table({}, root.path, "optimizer")
    optimizer = {
        "knots": opt.integer("knots", 30, minimum=4, cap=_checks.MAX_KNOTS),
        "cost": opt.string("cost", "hand", choices=("hand", "joint")),
        "duration": opt.number("duration", positive=True, maximum=_checks.MAX_DURATION),
        "reference": opt.string("reference", None),
        "joint_weight": opt.number("joint_weight", minimum=0.0, maximum=1e6),
    }
    duration = optimizer["duration"]
    if duration is not None and duration < 4 * dt:
        opt.fail("optimizer.duration", f"a duration ≥ 4 steps of vite.dt = {dt:g} s", duration)
    if duration is not None:
        opt.check("optimizer.duration", _checks.check_samples, duration, dt=dt)
    if optimizer["reference"] is not None and optimizer["reference"] not in names:
        opt.fail("optimizer.reference", "one of " + ", ".join(names), optimizer["reference"])
    opt.done(_OPTIMIZER_KEYS)
    return optimizer


def _rows(names: list[str], follow_poses, v_max) -> set[str]:
    """Return the rows of the comparison: the controllers, and the baselines the problem has."""
    rows = set(names)
    if follow_poses is None:
        rows |= {"optimal"} | ({"optimal-retimed"} if v_max is not None else set())
    elif v_max is not None:
        rows |= {"retimed"}
    return rows


def _scene(root: _Table) -> Scene | None:
    """[scene]: the obstacles (planner.collision.scene_table), or None without the table."""
    if not root.has("scene"):
        return None
    from planner.collision import Scene

    return Scene.from_table(root.raw("scene"), path=root.path)


def _check_collision(root: _Table, arm, controllers: list, scene) -> None:
    """Collision rows need a [scene], an arm with geometry, and the QP projection."""
    for i, c in enumerate(controllers):
        if c.kind != "vite":
            continue
        wants = c.options.get("collision")
        damper = [k for k in DAMPER_KEYS if k in c.options]
        if scene is None and (wants or damper):
            key = "collision" if wants else damper[0]
            root.fail(f"controller[{i}].{key}", "", reason="collision rows need a [scene]")
        if wants and c.options.get("projection", "closed-form") != "qp":
            root.fail(
                f"controller[{i}].collision",
                "",
                reason="collision rows need projection = 'qp' (the closed form has no inequality rows)",
            )
    if scene is not None:
        try:
            geometry = arm.geometry
        except InvalidInput as exc:
            root.fail("robot", "", reason=f"the arm's collision geometry: {exc}")
        if geometry is None:
            root.fail(
                "scene",
                "",
                reason=f"{arm.name} has no collision geometry: give robot.srdf (and robot.spheres) "
                "with a URDF that has <collision> elements",
            )


def load(path) -> Problem:
    """Read and validate the problem file ``path``.

    ``path`` is a ``.toml`` path, or the name of a shipped problem, see
    :func:`planner.problems.shipped`.

    Raises :class:`~planner.errors.ProblemFileError` for a missing file, bad TOML, an
    unknown key, a wrong type, length or value; :class:`~planner.errors.Unreachable` for
    a target the arm cannot reach.
    """
    from planner.problems.suite import resolve

    path = resolve(path)
    data = _read_toml(path)
    if isinstance(data.get("goal"), dict) and "target" not in data:
        raise ProblemFileError(
            f"{path}: a plan problem (a [goal] table, no target): `planner plan` solves it "
            "(planner.planning.problem.load_plan reads it)",
            path=path,
        )
    root = _Table(data, path, "")
    name = root.name("name", os.path.splitext(os.path.basename(path))[0])
    description = root.string("description", "")
    arm, robot = _robot(root.table("robot", required=True))
    q0 = _start(root, arm)
    tasked = root.has("via") or root.has("pick_place")  # planner.problems.tasks
    target, follow_poses, follow_dt = (None, None, None) if root.has("pick_place") else _goal(root, arm, q0)
    switches = _switches(root, arm, target, q0)
    perturbations = _perturbations(root, arm)
    if follow_poses is not None and (switches or perturbations):
        root.fail("switch", "", reason=_REACH_ONLY)
    steps, dt, shared = _vite(root)
    _check_events(root, steps, switches, perturbations)
    if target is not None and not tasked:
        _check_moves(path, arm, q0, target)
    controllers = [] if tasked else _problem_controllers(root, arm, shared, dt, target, follow_poses)
    v_max, a_max = _limits(root, arm.n)
    names = [c.name for c in controllers]
    optimizer = _optimizer(root, dt, names)
    rows = (
        {"optimal", *(["planned"] if root.has("scene") else [])}
        if tasked
        else _rows(names, follow_poses, v_max)
    )
    expect = _expect(root, rows)
    if root.has("sweep"):
        root.table("sweep")  # a table; its content is read and validated by planner.sweep.check.read_spec
    scene = _scene(root)
    _check_collision(root, arm, controllers, scene)
    task = None
    if tasked:
        from planner.problems.tasks import read_task

        task = read_task(root, arm, q0, target, scene, optimizer)
        target = task.target
    root.done(_ROOT_KEYS)
    return Problem(
        name=name,
        path=path,
        description=description,
        arm=arm,
        robot=robot,
        q0=q0,
        target=target,
        switches=switches,
        perturbations=perturbations,
        follow_poses=follow_poses,
        follow_dt=follow_dt,
        steps=steps,
        dt=dt,
        controllers=controllers,
        v_max=v_max,
        a_max=a_max,
        optimizer=optimizer,
        expect=expect,
        scene=scene,
        task=task,
    )
