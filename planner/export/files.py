"""Trajectory files for robots: a ROS 2 JointTrajectory as YAML or JSON, and CSV at a rate.

* ``.yaml``: the ``trajectory_msgs/msg/JointTrajectory`` fields in the form ``ros2 topic pub``
  reads (``ros2 topic pub /arm_controller/joint_trajectory
  trajectory_msgs/msg/JointTrajectory "$(cat motion.yaml)"``): ``joint_names`` and ``points``,
  each with ``positions``, ``velocities``, ``accelerations`` and ``time_from_start``
  {``sec``, ``nanosec``}. The header is left out (a zero stamp: the controller starts the
  motion when it receives it). Every number is written as the shortest text that reads back
  to the same double, with a decimal point in its mantissa (``1.0e-05``) so that YAML 1.1
  readers (PyYAML, which ROS 2 uses) read a float, not a string;
* ``.json``: the same dict;
* ``.csv``: a header row, then one row per sample, uniformly at ``rate`` [Hz] (default
  1,000, the rate of Franka's FCI): ``t`` [s] (the sample's integer nanoseconds, written
  exactly with 9 decimals), then each joint's position, then velocities, then accelerations.

Each file is written atomically (a temporary file beside the target, then renamed): an
interrupted or failed write leaves the target as it was, never half a file.
"""

from __future__ import annotations

import csv
import io
import json
import os

from planner._atomic import atomic_path, write_reason
from planner._checks import as_label, as_path, check_instance
from planner.errors import InvalidInput
from planner.export.points import DEFAULT_TOL, QuinticPoints, points
from planner.trajectory import Trajectory

__all__ = ["joint_trajectory", "write", "CSV_RATE", "FORMATS"]

#: [Hz] The default rate of a CSV file (Franka's FCI runs at 1 kHz).
CSV_RATE = 1000.0
#: The file types :func:`write` takes, by extension.
FORMATS = (".yaml", ".yml", ".json", ".csv")


def _names(traj: Trajectory, joint_names) -> list[str]:
    """Return the joint names: given, else the trajectory's, else ``joint_1`` … ``joint_n``."""
    check_instance(traj, "traj", Trajectory, "a planner.Trajectory")
    if joint_names is None:
        joint_names = traj.joint_names or [f"joint_{i + 1}" for i in range(traj.n)]
    if isinstance(joint_names, str) or not isinstance(joint_names, (list, tuple)):
        raise InvalidInput(
            f"joint_names: expected a list of {traj.n} names, got a {type(joint_names).__name__}"
        )
    if len(joint_names) != traj.n:
        raise InvalidInput(
            f"joint_names: expected {traj.n} names (the trajectory's joints), got {len(joint_names)}"
        )
    names = [as_label(name, f"joint_names[{i}]") for i, name in enumerate(joint_names)]
    if len(set(names)) != len(names):
        raise InvalidInput(f"joint_names: expected distinct names, got {names}")
    return names


def _message(chosen: QuinticPoints, names: list[str]) -> dict:
    """Return the JointTrajectory dict of the points."""
    stamps = chosen.time_from_start()
    rows = zip(chosen.q.tolist(), chosen.qd.tolist(), chosen.qdd.tolist(), stamps, strict=True)
    return {
        "joint_names": names,
        "points": [
            {"positions": q, "velocities": qd, "accelerations": qdd, "time_from_start": stamp}
            for q, qd, qdd, stamp in rows
        ],
    }


def joint_trajectory(traj: Trajectory, *, joint_names=None, rate=None, tol=DEFAULT_TOL) -> dict:
    """Return ``traj`` as a ROS 2 ``trajectory_msgs/JointTrajectory`` (a dict of lists).

    ``{"joint_names": [...], "points": [{"positions", "velocities", "accelerations",
    "time_from_start": {"sec", "nanosec"}}, ...]}``. The points are chosen by
    :func:`planner.export.points`: without ``rate``, as few as needed for the quintic a
    ``joint_trajectory_controller`` draws between consecutive points to stay within ``tol``
    of ``traj.at(t)`` at every time (proven per segment); with ``rate``, uniformly at that
    rate (its proven deviation is ``points(traj, rate=rate).max_deviation``).

    Parameters
    ----------
    traj : Trajectory
        The motion; its ``joint_names`` name the joints unless ``joint_names`` is given.
    joint_names : list of str, optional
        n distinct names; default the trajectory's, else ``joint_1`` … ``joint_n``.
    rate : float, optional
        Uniform point rate [Hz].
    tol : float
        [rad] Bound of the fewest points (default 10⁻⁶).

    Returns
    -------
    dict
        Positions [rad], velocities [rad/s], accelerations [rad/s²] as lists of floats;
        times from the trajectory's first sample, in integer nanoseconds.
    """
    names = _names(traj, joint_names)
    return _message(points(traj, rate=rate, tol=tol), names)


def _number(x: float) -> str:
    """Return the shortest text of a double that YAML 1.1 and 1.2 read back as the same float."""
    text = repr(float(x))
    mantissa, e, exponent = text.partition("e")
    if e and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"
    return text


def _yaml(message: dict) -> str:
    """Return the message as block YAML with flow lists (joint names double-quoted)."""

    def flow(values) -> str:
        return "[" + ", ".join(_number(v) for v in values) + "]"

    lines = [
        "joint_names: [" + ", ".join(json.dumps(name) for name in message["joint_names"]) + "]",
        "points:",
    ]
    for point in message["points"]:
        stamp = point["time_from_start"]
        lines += [
            f"- positions: {flow(point['positions'])}",
            f"  velocities: {flow(point['velocities'])}",
            f"  accelerations: {flow(point['accelerations'])}",
            f"  time_from_start: {{sec: {stamp['sec']}, nanosec: {stamp['nanosec']}}}",
        ]
    return "\n".join(lines) + "\n"


def _csv(chosen: QuinticPoints, names: list[str]) -> str:
    """Return the CSV text: a header row, then t [s] (9 decimals), positions, velocities, accelerations."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(
        ["t"]
        + [f"{name}.position" for name in names]
        + [f"{name}.velocity" for name in names]
        + [f"{name}.acceleration" for name in names]
    )
    for ns, q, qd, qdd in zip(
        chosen.ns.tolist(), chosen.q.tolist(), chosen.qd.tolist(), chosen.qdd.tolist(), strict=True
    ):
        sec, nano = divmod(int(ns), 1_000_000_000)
        writer.writerow([f"{sec}.{nano:09d}"] + [repr(v) for v in q + qd + qdd])
    return out.getvalue()


def write(traj: Trajectory, path, *, joint_names=None, rate=None, tol=DEFAULT_TOL) -> QuinticPoints:
    """Write ``traj`` for a robot: ``.yaml`` / ``.yml``, ``.json`` or ``.csv`` (by extension), atomically.

    YAML and JSON hold :func:`joint_trajectory` (``rate`` None: the fewest points within
    ``tol``); CSV holds uniform samples at ``rate`` (default :data:`CSV_RATE`, 1 kHz). See
    the module docstring for the layouts.

    Parameters
    ----------
    traj : Trajectory
        The motion.
    path : str or os.PathLike
        The file to write (its folder is made if needed).
    joint_names, rate, tol
        As in :func:`joint_trajectory`.

    Returns
    -------
    QuinticPoints
        The points written, with their proven deviation (``max_deviation`` [rad]).

    Raises
    ------
    InvalidInput
        An unknown extension, a bad path (a folder, one that cannot be made), a file system
        that refuses the write (the target is then left as it was), or a bad argument.
    """
    path = as_path(path, "path")
    name = os.path.basename(path).lower()
    # a name that is only an extension (".yaml") has no extension to splitext: it is that format
    ext = name if name in FORMATS else os.path.splitext(name)[1]
    if os.path.isdir(path):
        raise InvalidInput(f"{path}: is a folder; give the export file (ending {', '.join(FORMATS)})")
    if not ext:
        ends = ", ".join(FORMATS)
        raise InvalidInput(f"{path}: the export file has no extension: end it with one of {ends}")
    if ext not in FORMATS:
        raise InvalidInput(f"unknown export file type {ext!r}: use one of {', '.join(FORMATS)}")
    names = _names(traj, joint_names)
    if ext == ".csv" and rate is None:
        rate = CSV_RATE
    chosen = points(traj, rate=rate, tol=tol)
    if ext == ".csv":
        text = _csv(chosen, names)
    elif ext == ".json":
        text = json.dumps(_message(chosen, names), allow_nan=False) + "\n"
    else:
        text = _yaml(_message(chosen, names))
    try:
        with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
    except OSError as exc:
        raise InvalidInput(f"cannot write the export file {path}: {write_reason(exc, path)}") from exc
    return chosen
