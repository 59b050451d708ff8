"""The ``[scene]`` table of a problem file → :class:`~planner.collision.Scene`.

Schema (units: metres, degrees for ``rpy_deg``; file names relative to the problem file;
documented for users in ``problems/README.md`` and ``docs/collision.md``)::

    [scene]
    moveit = "scene0001.yaml"        # optional: a MoveIt PlanningScene YAML file
    base_frames = ["world"]          # optional: its frames meaning the arm's base frame
    allowed = [["table", "panda_link0"]]   # optional: pairs never checked

    [[scene.box]]                    # one table per object; every object has a unique name
    name = "table"
    size = [1.0, 0.8, 0.04]          # full extents x, y, z [m]
    position = [0.5, 0.0, -0.02]     # centre [m], in the arm's base frame
    rpy_deg = [0, 0, 0]              # or quaternion = [x, y, z, w]; default: no rotation

    [[scene.sphere]]      name, radius, position
    [[scene.cylinder]]    name, radius, length (along the local z axis), position, rpy_deg | quaternion
    [[scene.capsule]]     (as a cylinder: the points within radius of the axis segment)
    [[scene.mesh]]        name, file (OBJ, STL, DAE, ...: geometry.read_mesh), scale = 1 or [sx, sy, sz],
                          position, rpy_deg | quaternion

``rpy_deg`` = [roll, pitch, yaw] gives R = Rz(yaw)·Ry(pitch)·Rx(roll), as ``[target]``. The
objects of the ``moveit`` file come first, then the tables' in the order box, sphere,
cylinder, capsule, mesh; ``allowed`` adds to the file's allowed collision matrix. Every
mistake is one :class:`~planner.errors.ProblemFileError` line in the problem loader's form,
``"<file>: key 'scene.box[0].size': expected ..."``.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from planner._checks import (
    MAX_LENGTH,
    MAX_PATH_LENGTH,
    MIN_LENGTH,
    as_label,
    check_number,
    check_positive,
    file_problem,
)
from planner.collision.geometry import read_mesh
from planner.collision.quaternion import rotation
from planner.collision.scene import MAX_ALLOWED_PAIRS, MAX_OBJECTS, Scene, SceneObject
from planner.collision.shapes import Shape
from planner.errors import InvalidInput

if TYPE_CHECKING:
    from planner.problems.files import _Table

__all__ = ["read_table"]

_KINDS = ("box", "sphere", "cylinder", "capsule", "mesh")
_POSE_KEYS = {"name", "position", "rpy_deg", "quaternion"}
_KEYS = {
    "box": {"size"},
    "sphere": {"radius"},
    "cylinder": {"radius", "length"},
    "capsule": {"radius", "length"},
    "mesh": {"file", "scale"},
}


def _length(t: _Table, key: str) -> float:
    return t.number(key, required=True, positive=True, minimum=MIN_LENGTH, maximum=MAX_LENGTH)


def _lengths(t: _Table, key: str, n: int, *, default: float | None = None) -> np.ndarray:
    """Return ``n`` lengths [m] in [MIN_LENGTH, MAX_LENGTH].

    With ``default``: optional, and one number stands for all ``n``.
    """
    value = t.raw(key, default, required=default is None)
    if default is not None and (
        value is default or (isinstance(value, (int, float)) and not isinstance(value, bool))
    ):
        arr = np.full(n, t.check(t.dotted(key), check_number, value))
    else:
        arr = t.vector(key, n, required=True)
    for x in arr:
        t.check(t.dotted(key), check_positive, x, min=MIN_LENGTH, max=MAX_LENGTH)
    return arr


def _pose(t: _Table) -> np.ndarray:
    """Return the (4, 4) pose of ``position`` and ``rpy_deg`` or ``quaternion`` (at most one)."""
    from planner.problems.files import _rpy

    p = t.vector("position", 3, required=True)
    for x in p:
        t.check(t.dotted("position"), check_number, x, min=-MAX_LENGTH, max=MAX_LENGTH)
    T = np.eye(4)
    T[:3, 3] = p
    if t.has("rpy_deg") and t.has("quaternion"):
        t.fail(t.dotted("rpy_deg"), "", reason="give 'rpy_deg' or 'quaternion', not both")
    if t.has("rpy_deg"):
        T[:3, :3] = _rpy(t.vector("rpy_deg", 3))
    elif t.has("quaternion"):
        T[:3, :3] = t.check(t.dotted("quaternion"), rotation, t.vector("quaternion", 4))
    return T


def _mesh_file(t: _Table, key: str, file: str, base: str | None) -> str:
    """Return the path of the mesh ``file`` (relative to ``base``'s folder), which must exist."""
    full = file if os.path.isabs(file) or base is None else os.path.join(os.path.dirname(base), file)
    if (why := file_problem(full, "mesh")) is not None:
        where = "paths are relative to the problem file" if base is not None else "no problem file given"
        t.fail(key, "", reason=f"{why} ({where})")
    return full


def _as_toml(t: _Table) -> None:
    """Refuse what TOML cannot hold but a table built in Python might: a key that is not a string, a None."""
    for key, value in t.data.items():
        if not isinstance(key, str):
            t.fail(t.dotted(repr(key)), "", reason="unknown key (keys are strings)")
        if value is None:
            t.fail(t.dotted(key), "a value (TOML has no null)", value)


def _shape(t: _Table, kind: str, name: str, base: str | None) -> Shape:
    """Return the one shape of a ``[[scene.<kind>]]`` table."""
    _as_toml(t)
    T = _pose(t)
    if kind == "box":
        return Shape("box", tuple(_lengths(t, "size", 3)), T, name)
    if kind == "sphere":
        return Shape("sphere", (_length(t, "radius"),), T, name)
    if kind in ("cylinder", "capsule"):
        return Shape(kind, (_length(t, "radius"), _length(t, "length")), T, name)
    file = t.string("file", required=True, max_length=MAX_PATH_LENGTH)
    scale = _lengths(t, "scale", 3, default=1.0)
    full = _mesh_file(t, t.dotted("file"), file, base)
    try:
        V, F = read_mesh(full, scale=scale)  # its messages name the file
    except InvalidInput as exc:
        t.fail(t.dotted("file"), "", reason=str(exc))
    try:
        return Shape.mesh(V, F, pose=T, name=name)
    except InvalidInput as exc:
        t.fail(t.dotted("file"), "", reason=f"mesh {full}: {exc}")


def _allowed(t: _Table) -> set[tuple[str, str]]:
    """Return the ``allowed`` pairs (sorted name tuples)."""
    raw = t.raw("allowed", [])
    if not isinstance(raw, list) or len(raw) > MAX_ALLOWED_PAIRS:
        t.fail(t.dotted("allowed"), "a list of name pairs [[a, b], ...]", raw)
    pairs = set()
    for i, pair in enumerate(raw):
        key = f"{t.dotted('allowed')}[{i}]"
        if not isinstance(pair, list) or len(pair) != 2 or pair[0] == pair[1]:
            t.fail(key, "a pair of two different names [a, b]", pair)
        a, b = (t.check(key, as_label, x) for x in pair)
        pairs.add((a, b) if a < b else (b, a))
    return pairs


def read_table(data, *, path=None) -> Scene:
    """Return the Scene of a problem file's ``[scene]`` table (``data``: the parsed table).

    Parameters
    ----------
    data : dict
        The table, as TOML parsed it (schema: the module docstring).
    path : str, optional
        The problem file: relative file names are resolved against its folder, and messages
        start with it.

    Raises
    ------
    ProblemFileError
        One line naming the file and the dotted key (``scene.box[0].size``); a MoveIt file's
        own mistakes name that file and its key path.
    """
    from planner.problems.files import _Table

    base = None if path is None else os.fspath(path)
    t = _Table(data, base or "<scene table>", "scene")
    _as_toml(t)
    objects: list[SceneObject] = []
    owner: dict[str, str] = {}
    allowed: set[tuple[str, str]] = set()
    moveit = t.string("moveit", None, max_length=MAX_PATH_LENGTH)
    frames = t.raw("base_frames", None)
    if frames is not None and moveit is None:
        t.fail(t.dotted("base_frames"), "", reason="base_frames applies to the 'moveit' file: give one")
    if moveit is not None:
        if frames is not None and (not isinstance(frames, list) or not 1 <= len(frames) <= 100):
            t.fail(t.dotted("base_frames"), "a list of 1 to 100 frame names", frames)
        frames = [t.check(t.dotted("base_frames"), as_label, x) for x in frames or ["world"]]
        full = (
            moveit if os.path.isabs(moveit) or base is None else os.path.join(os.path.dirname(base), moveit)
        )
        if (why := file_problem(full, "MoveIt scene")) is not None:
            t.fail(t.dotted("moveit"), "", reason=why)
        scene = Scene.from_moveit(full, base_frames=tuple(frames))
        objects.extend(scene.objects)
        owner.update({o.name: f"an object of {moveit}" for o in scene.objects})
        allowed |= scene.allowed
    for kind in _KINDS:
        for sub in t.tables(kind, cap=MAX_OBJECTS):
            name = sub.check(sub.dotted("name"), as_label, sub.raw("name", required=True))
            if name in owner:
                sub.fail(sub.dotted("name"), "", reason=f"the name {name!r} is already {owner[name]}'s")
            owner[name] = sub.key
            objects.append(SceneObject(name, (_shape(sub, kind, name, base),)))
            sub.done(_POSE_KEYS | _KEYS[kind])
            if len(objects) > MAX_OBJECTS:
                sub.fail(sub.key, "", reason=f"more than {MAX_OBJECTS} objects in the scene")
    allowed |= _allowed(t)
    t.done({"moveit", "base_frames", "allowed", *_KINDS})
    return Scene(tuple(objects), allowed=allowed)
