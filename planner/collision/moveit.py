"""MoveIt ``moveit_msgs/PlanningScene`` YAML files ↔ :class:`~planner.collision.Scene`.

What is read (MoveIt's field names; both YAML block and flow style; numbers as
``[x, y, z]`` lists, as MotionBenchMaker and robowflex write them, or as ROS messages'
``{x: ..., y: ..., z: ...}`` mappings):

- ``world.collision_objects[]``: ``id`` (unique), ``primitives[]`` with ``type`` (``box``,
  ``sphere``, ``cylinder``, any case, or the message constants 1, 2, 3) and ``dimensions``
  in MoveIt's order (box [x, y, z], sphere [radius], cylinder [height, radius]: converted
  to :class:`~planner.collision.Shape`'s (radius, length)), ``primitive_poses[]``;
  ``meshes[]`` (``vertices`` as [x, y, z] or {x, y, z}, ``triangles[].vertex_indices``)
  with ``mesh_poses[]``; the object's ``pose`` (newer MoveIt: the shape poses are relative
  to it; identity when absent); ``header.frame_id``; ``operation`` ADD (0), or absent.
  A pose is ``position`` [m] and ``orientation``, a quaternion [x, y, z, w] of norm within
  1 ± 1e-3 (normalized; a zero quaternion is refused).
- ``allowed_collision_matrix``: ``entry_names`` and ``entry_values`` (an n × n symmetric
  matrix of booleans, rows as lists or as ``{enabled: [...]}``); a ``true`` entry is a pair
  never checked. ``default_entry_names``/``default_entry_values`` are accepted when all
  false (the same as no entry).
- Frames: an object's ``header.frame_id`` must be empty, one of ``base_frames`` (default
  ``("world",)``: the frame the arm's base stands at), or a frame that a
  ``fixed_frame_transforms`` entry places on one of them by the identity; any other frame
  is refused with its name (no transform is applied, so none is guessed).

Refused, with a message: cones, planes, prisms and any other primitive; ``operation``
REMOVE, APPEND or MOVE (a scene file lists what is there); attached collision objects and a
virtual-joint transform that is not the identity (both would move geometry relative to
the arm's base, which this reader does not apply); octomap data; a link padding other than
0 or a link scale other than 1 (use ``CollisionModel(margin=...)``); unknown keys (a typo
would silently drop geometry).

Ignored: ``name``, ``robot_model_name``, ``robot_state`` (joint values; apart from the
two checks above), ``object_colors``, ``is_diff``, an object's ``type`` and subframes, the
headers' stamps.

Caps (each refused with the key path before the data grows): the file's size and YAML
structure (:mod:`planner.collision.yaml_safe`), :data:`~planner.collision.scene.MAX_OBJECTS`
objects, :data:`~planner.collision.shapes.MAX_MESH_VERTICES` vertices and
:data:`~planner.collision.shapes.MAX_MESH_FACES` triangles per mesh, ``MAX_ACM_NAMES``
names in the allowed collision matrix.
"""

from __future__ import annotations

from typing import NoReturn

import numpy as np

from planner._atomic import atomic_path, write_reason
from planner._checks import MAX_LENGTH, MIN_LENGTH, as_label, as_path, check_number, check_positive, show
from planner.collision.quaternion import quaternion, rotation
from planner.collision.scene import MAX_OBJECTS, MAX_SHAPES, Scene, SceneObject
from planner.collision.shapes import MAX_MESH_FACES, MAX_MESH_VERTICES, Shape
from planner.collision.yaml_safe import key_text, read_yaml
from planner.errors import InvalidInput, ProblemFileError

__all__ = ["read_scene", "write_scene", "MAX_ACM_NAMES"]

#: Most names in an allowed collision matrix (its n × n entries are read).
MAX_ACM_NAMES = 2_000

_PRIMITIVES = {"box": "box", "sphere": "sphere", "cylinder": "cylinder", 1: "box", 2: "sphere", 3: "cylinder"}
_UNSUPPORTED = {"cone": "cone", 4: "cone", "prism": "prism", 5: "prism"}
_DIMS = {"box": "[x, y, z]", "sphere": "[radius]", "cylinder": "[height, radius]"}
_OPERATIONS = ("ADD", "REMOVE", "APPEND", "MOVE")  # CollisionObject's constants 0, 1, 2, 3

_SCENE_KEYS = {
    "name",
    "robot_state",
    "robot_model_name",
    "fixed_frame_transforms",
    "allowed_collision_matrix",
    "link_padding",
    "link_scale",
    "object_colors",
    "world",
    "is_diff",
}
_OBJECT_KEYS = {
    "header",
    "pose",
    "id",
    "type",
    "primitives",
    "primitive_poses",
    "meshes",
    "mesh_poses",
    "planes",
    "plane_poses",
    "subframe_names",
    "subframe_poses",
    "operation",
}
_ITEM_CAPS = {"collision_objects": MAX_OBJECTS, "vertices": MAX_MESH_VERTICES, "triangles": MAX_MESH_FACES}
_IDENTITY_TOL = 1e-9


class _File:
    """Messages for one file: ``"<file>: <key path>: <what>"`` as ProblemFileError."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, where: str, reason: str) -> NoReturn:
        raise ProblemFileError(f"{self.path}: {where}: {reason}", path=self.path, key=where)

    def mapping(self, value, where: str, keys) -> dict:
        """Return ``value``, a mapping whose keys are all among ``keys``."""
        if not isinstance(value, dict):
            self.fail(where, f"expected a mapping, got {show(value)}")
        unknown = sorted(key_text(k) for k in value if k not in keys)
        if unknown:
            self.fail(
                f"{where}.{unknown[0]}" if where else unknown[0],
                f"unknown key; allowed: {', '.join(sorted(keys))}",
            )
        return value

    def sequence(self, value, where: str, cap: int = MAX_SHAPES) -> list:
        """Return ``value``, a list of at most ``cap`` items (None counts as empty)."""
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(where, f"expected a list, got {show(value)}")
        if len(value) > cap:
            self.fail(where, f"expected at most {cap} items, got {len(value)}")
        return value

    def string(self, value, where: str) -> str:
        if not isinstance(value, str):
            self.fail(where, f"expected a string, got {show(value)}")
        return value

    def label(self, value, where: str) -> str:
        try:
            return as_label(value, f"{self.path}: {where}")
        except InvalidInput as exc:
            raise ProblemFileError(str(exc), path=self.path, key=where) from None

    def numbers(self, value, where: str, names: str) -> np.ndarray:
        """Return a vector given as a list of len(names) numbers or a mapping with keys ``names``."""
        if isinstance(value, dict):
            if set(value) != set(names):
                self.fail(
                    where,
                    f"expected the keys {', '.join(names)}, got {', '.join(sorted(map(key_text, value)))}",
                )
            value = [value[k] for k in names]
        if not isinstance(value, list) or len(value) != len(names):
            self.fail(where, f"expected {len(names)} numbers [{', '.join(names)}], got {show(value)}")
        out = np.empty(len(names))
        for i, v in enumerate(value):
            try:
                out[i] = check_number(v, f"{self.path}: {where}[{i}]")
            except InvalidInput as exc:
                raise ProblemFileError(str(exc), path=self.path, key=f"{where}[{i}]") from None
        return out

    def pose(self, value, where: str) -> np.ndarray:
        """Return the (4, 4) transform of a ``geometry_msgs/Pose`` {position, orientation}."""
        pose = self.mapping(value, where, {"position", "orientation"})
        for key in ("position", "orientation"):
            if key not in pose:
                self.fail(f"{where}.{key}", "missing (required)")
        p = self.numbers(pose["position"], f"{where}.position", "xyz")
        if np.max(np.abs(p)) > MAX_LENGTH:
            self.fail(f"{where}.position", f"expected coordinates within ±{MAX_LENGTH:g} m, got {p.tolist()}")
        q = self.numbers(pose["orientation"], f"{where}.orientation", "xyzw")
        T = np.eye(4)
        try:
            T[:3, :3] = rotation(q, f"{self.path}: {where}.orientation")
        except InvalidInput as exc:
            raise ProblemFileError(str(exc), path=self.path, key=f"{where}.orientation") from None
        T[:3, 3] = p
        return T


def _is_identity(f: _File, transform, where: str) -> bool:
    """Return True when a ``geometry_msgs/Transform`` {translation, rotation} is the identity."""
    t = f.mapping(transform, where, {"translation", "rotation"})
    p = f.numbers(t.get("translation", [0, 0, 0]), f"{where}.translation", "xyz")
    q = f.numbers(t.get("rotation", [0, 0, 0, 1]), f"{where}.rotation", "xyzw")
    return bool(
        np.all(np.abs(p) <= _IDENTITY_TOL) and np.all(np.abs(np.abs(q) - [0, 0, 0, 1]) <= _IDENTITY_TOL)
    )


def _frames(f: _File, data: dict, base_frames: tuple[str, ...]) -> tuple[set[str], dict[str, str]]:
    """Return (the frames that are the base frame, {other fixed frame: why it is refused})."""
    base = set(base_frames) | {""}
    other: dict[str, str] = {}
    for i, entry in enumerate(f.sequence(data.get("fixed_frame_transforms"), "fixed_frame_transforms")):
        where = f"fixed_frame_transforms[{i}]"
        e = f.mapping(entry, where, {"header", "child_frame_id", "transform"})
        child = f.string(e.get("child_frame_id", ""), f"{where}.child_frame_id").lstrip("/")
        header = f.mapping(e.get("header", {}), f"{where}.header", {"frame_id", "stamp", "seq"})
        parent = f.string(header.get("frame_id", ""), f"{where}.header.frame_id").lstrip("/")
        if _is_identity(f, e.get("transform", {}), f"{where}.transform") and parent in base:
            base.add(child)
        else:
            other[child] = f"{where} places it by a transform that is not the identity (or not on the base)"
    return base, other


def _check_robot_state(f: _File, data: dict) -> None:
    """Refuse what in ``robot_state`` would move geometry relative to the arm's base."""
    state = data.get("robot_state")
    if state is None:
        return
    if not isinstance(state, dict):
        f.fail("robot_state", f"expected a mapping, got {show(state)}")
    if f.sequence(state.get("attached_collision_objects"), "robot_state.attached_collision_objects"):
        f.fail("robot_state.attached_collision_objects", "attached objects are not supported")
    multi = state.get("multi_dof_joint_state")
    if multi is None:
        return
    if not isinstance(multi, dict):
        f.fail("robot_state.multi_dof_joint_state", f"expected a mapping, got {show(multi)}")
    where = "robot_state.multi_dof_joint_state.transforms"
    for i, t in enumerate(f.sequence(multi.get("transforms"), where)):
        if not _is_identity(f, t, f"{where}[{i}]"):
            f.fail(
                f"{where}[{i}]",
                "the virtual joint moves the arm's base away from the world frame: not supported "
                "(give the obstacles in the arm's base frame)",
            )


def _check_padding(f: _File, data: dict) -> None:
    """Accept ``link_padding`` of 0 and ``link_scale`` of 1 only (MoveIt writes those by default)."""
    for key, field, neutral in (("link_padding", "padding", 0.0), ("link_scale", "scale", 1.0)):
        for i, entry in enumerate(f.sequence(data.get(key), key, cap=MAX_ACM_NAMES)):
            e = f.mapping(entry, f"{key}[{i}]", {"link_name", field})
            value = e.get(field, neutral)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != neutral:
                f.fail(
                    f"{key}[{i}].{field}",
                    f"only {neutral:g} is supported (link geometry is the URDF's; use "
                    f"CollisionModel(margin=...)), got {show(value)}",
                )


def _allowed(f: _File, data: dict) -> set[tuple[str, str]]:
    """Return the pairs of ``allowed_collision_matrix`` whose entry is ``true``."""
    acm = data.get("allowed_collision_matrix")
    if acm is None:
        return set()
    keys = {"entry_names", "entry_values", "default_entry_names", "default_entry_values"}
    acm = f.mapping(acm, "allowed_collision_matrix", keys)
    where = "allowed_collision_matrix"
    names = [
        f.label(n, f"{where}.entry_names[{i}]")
        for i, n in enumerate(f.sequence(acm.get("entry_names"), f"{where}.entry_names", cap=MAX_ACM_NAMES))
    ]
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        f.fail(f"{where}.entry_names", f"the name {twice!r} is given twice")
    rows = f.sequence(acm.get("entry_values"), f"{where}.entry_values", cap=MAX_ACM_NAMES)
    n = len(names)
    if len(rows) != n:
        f.fail(f"{where}.entry_values", f"expected {n} rows (one per entry name), got {len(rows)}")
    matrix = []
    for i, row in enumerate(rows):
        at = f"{where}.entry_values[{i}]"
        if isinstance(row, dict):
            row = f.mapping(row, at, {"enabled"}).get("enabled")
            at += ".enabled"
        if not isinstance(row, list) or len(row) != n:
            f.fail(at, f"expected {n} booleans, got {show(row)}")
        for j, v in enumerate(row):
            if not isinstance(v, bool):
                f.fail(f"{at}[{j}]", f"expected true or false, got {show(v)}")
        matrix.append(row)
    pairs = set()
    for i in range(n):
        for j in range(i + 1, n):
            if matrix[i][j] != matrix[j][i]:
                f.fail(f"{where}.entry_values[{i}][{j}]", f"not symmetric: [{i}][{j}] ≠ [{j}][{i}]")
            if matrix[i][j]:
                pairs.add((names[i], names[j]) if names[i] < names[j] else (names[j], names[i]))
    defaults = f.sequence(acm.get("default_entry_values"), f"{where}.default_entry_values", cap=MAX_ACM_NAMES)
    f.sequence(acm.get("default_entry_names"), f"{where}.default_entry_names", cap=MAX_ACM_NAMES)
    for i, v in enumerate(defaults):
        if v is not False:
            f.fail(
                f"{where}.default_entry_values[{i}]",
                f"only false is supported (list allowed pairs in entry_names/entry_values), got {show(v)}",
            )
    return pairs


def _dimensions(f: _File, kind: str, value, where: str) -> tuple[float, ...]:
    """Return Shape dims from MoveIt's ``dimensions`` (cylinder [height, radius] → (radius, height))."""
    want = 3 if kind == "box" else 1 if kind == "sphere" else 2
    if not isinstance(value, list) or len(value) != want:
        f.fail(where, f"a {kind} takes {want} dimensions {_DIMS[kind]} [m], got {show(value)}")
    dims = []
    for i, v in enumerate(value):
        try:
            dims.append(check_positive(v, f"{f.path}: {where}[{i}]", min=MIN_LENGTH, max=MAX_LENGTH))
        except InvalidInput as exc:
            raise ProblemFileError(str(exc), path=f.path, key=f"{where}[{i}]") from None
    return (dims[1], dims[0]) if kind == "cylinder" else tuple(dims)


def _primitive(f: _File, value, where: str) -> tuple[str, tuple[float, ...]]:
    """Return (Shape kind, Shape dims) of a ``shape_msgs/SolidPrimitive``."""
    prim = f.mapping(value, where, {"type", "dimensions", "polygon"})
    if prim.get("polygon"):
        f.fail(f"{where}.polygon", "prisms are not supported")
    if "type" not in prim:
        f.fail(f"{where}.type", "missing (required)")
    raw = prim["type"]
    key = (
        raw.lower()
        if isinstance(raw, str)
        else raw
        if isinstance(raw, int) and not isinstance(raw, bool)
        else None
    )
    if key in _UNSUPPORTED:
        f.fail(
            f"{where}.type",
            f"a {_UNSUPPORTED[key]} is not supported (boxes, spheres, cylinders and meshes are)",
        )
    if key not in _PRIMITIVES:
        f.fail(f"{where}.type", f"expected box, sphere or cylinder (or 1, 2, 3), got {show(raw)}")
    kind = _PRIMITIVES[key]
    if "dimensions" not in prim:
        f.fail(f"{where}.dimensions", "missing (required)")
    return kind, _dimensions(f, kind, prim["dimensions"], f"{where}.dimensions")


def _mesh(f: _File, value, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Return (vertices (V, 3) [m], faces (F, 3)) of an inline ``shape_msgs/Mesh``."""
    mesh = f.mapping(value, where, {"vertices", "triangles"})
    raw_v = f.sequence(mesh.get("vertices"), f"{where}.vertices", cap=MAX_MESH_VERTICES)
    raw_t = f.sequence(mesh.get("triangles"), f"{where}.triangles", cap=MAX_MESH_FACES)
    V = np.empty((len(raw_v), 3))
    for i, v in enumerate(raw_v):
        V[i] = f.numbers(v, f"{where}.vertices[{i}]", "xyz")
    if len(V) and np.max(np.abs(V)) > MAX_LENGTH:
        f.fail(f"{where}.vertices", f"expected coordinates within ±{MAX_LENGTH:g} m")
    F = np.empty((len(raw_t), 3), dtype=np.int64)
    for i, t in enumerate(raw_t):
        at = f"{where}.triangles[{i}]"
        if isinstance(t, dict):
            t = f.mapping(t, at, {"vertex_indices"}).get("vertex_indices")
            at += ".vertex_indices"
        if not isinstance(t, list) or len(t) != 3:
            f.fail(at, f"expected 3 vertex indices, got {show(t)}")
        for k, j in enumerate(t):
            if isinstance(j, bool) or not isinstance(j, int) or not 0 <= j < len(V):
                f.fail(f"{at}[{k}]", f"expected a vertex index 0 … {len(V) - 1}, got {show(j)}")
        F[i] = t
    if len(V) < 4 or len(F) < 4:
        f.fail(where, f"a mesh needs at least 4 vertices and 4 triangles, got {len(V)} and {len(F)}")
    return V, F


def _operation(f: _File, obj: dict, where: str) -> None:
    op = obj.get("operation", 0)
    if isinstance(op, str):
        name = op.upper()
    elif isinstance(op, int) and not isinstance(op, bool) and 0 <= op < len(_OPERATIONS):
        name = _OPERATIONS[op]
    else:
        name = None
    if name != "ADD":
        f.fail(
            f"{where}.operation",
            f"only ADD (0) is read: a scene file lists the objects that are there, got {show(op)}",
        )


def _object(f: _File, value, where: str, frames: tuple[set[str], dict[str, str]]) -> SceneObject:
    """Return one ``moveit_msgs/CollisionObject`` as a SceneObject in the base frame."""
    obj = f.mapping(value, where, _OBJECT_KEYS)
    if "id" not in obj:
        f.fail(f"{where}.id", "missing (required)")
    name = f.label(obj["id"], f"{where}.id")
    _operation(f, obj, where)
    header = f.mapping(obj.get("header", {}), f"{where}.header", {"frame_id", "stamp", "seq"})
    frame = f.string(header.get("frame_id", ""), f"{where}.header.frame_id").lstrip("/")
    base, other = frames
    if frame not in base:
        why = other.get(frame, "it is not the base frame and no fixed_frame_transforms entry places it there")
        f.fail(
            f"{where}.header.frame_id",
            f"frame {frame!r} is not supported: {why}; base frames: {sorted(base - {''})}",
        )
    if f.sequence(obj.get("planes"), f"{where}.planes"):
        f.fail(f"{where}.planes", "planes are not supported (give a thin box)")
    T = f.pose(obj["pose"], f"{where}.pose") if "pose" in obj else np.eye(4)
    shapes: list[Shape] = []
    for group, poses_key in (("primitives", "primitive_poses"), ("meshes", "mesh_poses")):
        items = f.sequence(obj.get(group), f"{where}.{group}")
        poses = f.sequence(obj.get(poses_key), f"{where}.{poses_key}")
        if len(poses) != len(items):
            f.fail(
                f"{where}.{poses_key}",
                f"expected one pose per item of {group} ({len(items)}), got {len(poses)}",
            )
        for k, (item, pose) in enumerate(zip(items, poses, strict=True)):
            at = f"{where}.{group}[{k}]"
            placed = T @ f.pose(pose, f"{where}.{poses_key}[{k}]")
            try:
                if group == "primitives":
                    kind, dims = _primitive(f, item, at)
                    shapes.append(Shape(kind, dims, placed, name))
                else:
                    V, F = _mesh(f, item, at)
                    shapes.append(Shape.mesh(V, F, pose=placed, name=name))
            except ProblemFileError:
                raise
            except InvalidInput as exc:  # a composed pose beyond the bounds
                f.fail(at, str(exc))
    if not shapes:
        f.fail(where, f"object {name!r} has no primitives and no meshes")
    if len(shapes) > MAX_SHAPES:
        f.fail(where, f"object {name!r} has more than {MAX_SHAPES} shapes")
    return SceneObject(name, tuple(shapes))


def read_scene(path, *, base_frames=("world",)) -> Scene:
    """Return the :class:`~planner.collision.Scene` of a MoveIt PlanningScene YAML file.

    Parameters
    ----------
    path : str or os.PathLike
        The file (format and caps: the module docstring).
    base_frames : sequence of str
        Frame names meaning the arm's base frame (an object's ``header.frame_id``).

    Raises
    ------
    ProblemFileError
        One line: the file, the key path (``world.collision_objects[3].primitives[0].dimensions``)
        and what was wrong.
    """
    path = as_path(path, "scene file")
    if isinstance(base_frames, str) or not isinstance(base_frames, (list, tuple)) or len(base_frames) > 100:
        raise InvalidInput(f"base_frames: expected a list of frame names, got {show(base_frames)}")
    frames_given = tuple(as_label(b, "base_frames").lstrip("/") for b in base_frames)
    f = _File(path)
    data = read_yaml(path, item_caps=_ITEM_CAPS)
    if not isinstance(data, dict):
        got = show(data) if data is not None else "an empty file"
        f.fail("the top level", f"expected a mapping (a moveit_msgs/PlanningScene), got {got}")
    f.mapping(data, "", _SCENE_KEYS)
    _check_robot_state(f, data)
    _check_padding(f, data)
    frames = _frames(f, data, frames_given)
    world = f.mapping(data.get("world", {}), "world", {"collision_objects", "octomap"})
    octomap = world.get("octomap")
    if octomap is not None:
        inner = f.mapping(octomap, "world.octomap", {"header", "origin", "octomap"}).get("octomap") or {}
        if not isinstance(inner, dict) or inner.get("data"):
            f.fail("world.octomap.octomap", "octomap data is not supported (give boxes or meshes)")
    objects = []
    seen: dict[str, int] = {}
    for i, value in enumerate(
        f.sequence(world.get("collision_objects"), "world.collision_objects", cap=MAX_OBJECTS)
    ):
        where = f"world.collision_objects[{i}]"
        obj = _object(f, value, where, frames)
        if obj.name in seen:
            f.fail(
                f"{where}.id", f"the id {obj.name!r} is already world.collision_objects[{seen[obj.name]}]'s"
            )
        seen[obj.name] = i
        objects.append(obj)
    return Scene(tuple(objects), allowed=_allowed(f, data))


def _pose_data(T: np.ndarray) -> dict:
    return {
        "position": [float(x) for x in T[:3, 3]],
        "orientation": [float(x) for x in quaternion(T[:3, :3])],
    }


def _shape_data(shape: Shape) -> list[tuple[str, dict, dict]]:
    """Return [(group, item, pose)] for one shape (a capsule: its cylinder and two spheres)."""
    if shape.kind == "mesh":
        assert shape.vertices is not None and shape.faces is not None  # a mesh (checked on construction)
        mesh = {
            "vertices": shape.vertices.tolist(),
            "triangles": [{"vertex_indices": t} for t in shape.faces.tolist()],
        }
        return [("meshes", mesh, _pose_data(shape.pose))]
    if shape.kind == "box":
        return [("primitives", {"type": "box", "dimensions": list(shape.dims)}, _pose_data(shape.pose))]
    if shape.kind == "sphere":
        return [("primitives", {"type": "sphere", "dimensions": list(shape.dims)}, _pose_data(shape.pose))]
    r, length = shape.dims
    out = [("primitives", {"type": "cylinder", "dimensions": [length, r]}, _pose_data(shape.pose))]
    if shape.kind == "capsule":
        for end in (-0.5 * length, 0.5 * length):
            T = shape.pose.copy()
            T[:3, 3] = shape.pose[:3, 3] + end * shape.pose[:3, 2]
            out.append(("primitives", {"type": "sphere", "dimensions": [r]}, _pose_data(T)))
    return out


def write_scene(scene: Scene, path, *, frame: str = "world") -> None:
    """Write ``scene`` as a MoveIt PlanningScene YAML file (read back by :func:`read_scene`).

    Poses in ``frame`` as ``position`` [x, y, z] and ``orientation`` [x, y, z, w] (w ≥ 0);
    a capsule becomes a cylinder and its two end spheres (their union is the capsule); the
    allowed pairs become ``allowed_collision_matrix`` over the names they use (sorted).
    Positions, sizes and vertices are written as exact floats; rotations read back equal to
    rounding.
    """
    import yaml

    if not isinstance(scene, Scene):
        raise InvalidInput(f"write_scene: expected a Scene, got {show(scene)}")
    path = as_path(path, "scene file")
    frame = as_label(frame, "frame")
    objects = []
    for obj in scene:
        entry: dict = {"id": obj.name, "header": {"frame_id": frame}}
        for s in obj.shapes:
            for group, item, pose in _shape_data(s):
                poses = "primitive_poses" if group == "primitives" else "mesh_poses"
                entry.setdefault(group, []).append(item)
                entry.setdefault(poses, []).append(pose)
        objects.append(entry)
    names = sorted({n for pair in scene.allowed for n in pair})
    index = {n: i for i, n in enumerate(names)}
    values = [[False] * len(names) for _ in names]
    for a, b in scene.allowed:
        values[index[a]][index[b]] = values[index[b]][index[a]] = True
    data = {
        "name": "",
        "fixed_frame_transforms": [
            {"child_frame_id": frame, "transform": {"translation": [0, 0, 0], "rotation": [0, 0, 0, 1]}}
        ],
        "allowed_collision_matrix": {"entry_names": names, "entry_values": values},
        "world": {"collision_objects": objects},
    }
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    try:
        with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as out:
            yaml.dump(data, out, Dumper=dumper, default_flow_style=None, sort_keys=False, width=110)
    except OSError as exc:
        raise InvalidInput(f"{path}: cannot write the scene: {write_reason(exc, path)}") from None
