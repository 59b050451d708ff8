"""The world around the arm: named objects made of shapes, and the pairs never checked.

A :class:`Scene` is pure data (no collision library objects): :class:`SceneObject` s, each
one or more :class:`~planner.collision.Shape` s posed in the **arm's base frame** [m], and
the allowed collision matrix, the set of name pairs (object–link, link–link, object–object)
that are never checked, as MoveIt's ``allowed_collision_matrix`` gives them. It is read
from a MoveIt ``PlanningScene`` YAML file (:meth:`Scene.from_moveit`, see
:mod:`planner.collision.moveit`) or from the ``[scene]`` table of a problem file
(:meth:`Scene.from_table`, see :mod:`planner.collision.scene_table`), and written back to
MoveIt's format (:meth:`Scene.to_moveit`). Scenes are immutable: :meth:`Scene.with_object`
and :meth:`Scene.without` return new ones.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from planner._checks import as_label, show
from planner.collision.shapes import Shape
from planner.errors import InvalidInput

__all__ = ["Scene", "SceneObject", "MAX_OBJECTS", "MAX_SHAPES", "MAX_ALLOWED_PAIRS"]

#: Most objects in one scene. A MotionBenchMaker scene has 10 to 30; a cluttered scan tens of
#: thousands. The cap is what lets a file listing 10⁶ objects be refused as it is read, after
#: the cap's worth of them (bounded time and memory), instead of after building them all.
MAX_OBJECTS = 100_000
#: Most shapes of one object.
MAX_SHAPES = 10_000
#: Most allowed pairs (an allowed collision matrix of ~1,400 names, all pairs allowed).
MAX_ALLOWED_PAIRS = 1_000_000


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One named object of a scene: one or more shapes in the arm's base frame.

    Attributes
    ----------
    name : str
        The object's id (1 to 256 printable characters), unique in its scene.
    shapes : tuple of Shape
        Its shapes (at least one, at most :data:`MAX_SHAPES`), posed in the base frame [m].
    """

    name: str
    shapes: tuple[Shape, ...]

    def __post_init__(self) -> None:
        """Check the name and the shapes (InvalidInput otherwise)."""
        name = as_label(self.name, "scene object name")
        shapes = (self.shapes,) if isinstance(self.shapes, Shape) else self.shapes
        if not isinstance(shapes, (list, tuple)) or not 1 <= len(shapes) <= MAX_SHAPES:
            raise InvalidInput(
                f"scene object {name!r}: expected 1 to {MAX_SHAPES} shapes (a list of Shape), "
                f"got {show(shapes)}"
            )
        if not all(isinstance(s, Shape) for s in shapes):
            raise InvalidInput(f"scene object {name!r}: shapes must be planner.collision.Shape objects")
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "shapes", tuple(shapes))

    def __repr__(self) -> str:
        """Return e.g. ``SceneObject('table', 5 shapes: box 5)``."""
        return f"SceneObject({self.name!r}, {_kinds(self.shapes)})"


def _kinds(shapes) -> str:
    counts = Counter(s.kind for s in shapes)
    total = sum(counts.values())
    what = ", ".join(f"{k} {counts[k]}" for k in sorted(counts))
    return f"{total} shape{'s' if total != 1 else ''}" + (f": {what}" if what else "")


def _pair(pair, where: str) -> tuple[str, str]:
    """Return the allowed pair ``pair`` as a sorted tuple of two different labels."""
    if (
        isinstance(pair, (str, bytes))
        or not isinstance(pair, (list, tuple, frozenset, set))
        or len(pair) != 2
    ):
        raise InvalidInput(f"{where}: expected a pair of two names, got {show(pair)}")
    a, b = (as_label(x, where) for x in pair)
    if a == b:
        raise InvalidInput(f"{where}: a pair of two different names, got {a!r} twice")
    return (a, b) if a < b else (b, a)


def _shape_box(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """Return the exact axis-aligned bounds (lo, hi) (3,) [m] of one shape in its owner's frame.

    With R, c the shape's rotation and centre: a box of half extents h spans c ± |R| h; a
    sphere c ± r; a cylinder of radius r and half length l about the axis a = R e_z spans
    c ± (|a_i| l + r √(1 − a_i²)) per axis i; a capsule c ± (|a_i| l + r); a mesh the min and
    max of its vertices R v + c.
    """
    R, c = shape.pose[:3, :3], shape.pose[:3, 3]
    if shape.kind == "mesh":
        assert shape.vertices is not None  # a mesh (checked on construction)
        world = shape.vertices @ R.T + c
        return world.min(axis=0), world.max(axis=0)
    if shape.kind == "box":
        half = np.abs(R) @ (0.5 * np.asarray(shape.dims))
    elif shape.kind == "sphere":
        half = np.full(3, shape.dims[0])
    else:
        r, length = shape.dims
        a = R[:, 2]
        side = r * np.sqrt(np.clip(1.0 - a * a, 0.0, 1.0)) if shape.kind == "cylinder" else r
        half = np.abs(a) * (0.5 * length) + side
    return c - half, c + half


class Scene:
    """Objects around the arm, in its base frame, and the name pairs that are never checked.

    Parameters
    ----------
    objects : iterable of SceneObject, or mapping of name to Shape or shapes
        The objects, with distinct names (at most :data:`MAX_OBJECTS`).
    allowed : iterable of (str, str), keyword-only
        The allowed collision matrix: pairs of names (objects or arm links) never checked
        against each other (MoveIt's ``true`` entries). Stored as sorted pairs; a pair may name
        links or objects that are not in the scene.

    Iterating gives the :class:`SceneObject` s in order; ``len`` counts them; ``scene[name]``
    is one of them and ``name in scene`` tests for it. A scene is immutable (its attributes
    cannot be set, its shapes' arrays are read-only).
    """

    __slots__ = ("_objects", "_allowed", "_index")
    _objects: tuple[SceneObject, ...]
    _allowed: frozenset[tuple[str, str]]
    _index: dict[str, int]

    def __init__(self, objects=(), *, allowed: Iterable = ()):
        objects = _objects(objects)
        index: dict[str, int] = {}
        for i, obj in enumerate(objects):
            if obj.name in index:
                raise InvalidInput(
                    f"scene: two objects are named {obj.name!r} (objects {index[obj.name]} and {i})"
                )
            index[obj.name] = i
        if isinstance(allowed, (str, bytes, Mapping)) or not isinstance(allowed, Iterable):
            raise InvalidInput(f"scene: allowed must be pairs of names, got {show(allowed)}")
        if isinstance(allowed, (list, tuple, set, frozenset)) and len(allowed) > MAX_ALLOWED_PAIRS:
            raise InvalidInput(
                f"scene: expected at most {MAX_ALLOWED_PAIRS} allowed pairs, got {len(allowed)}"
            )
        pairs = set()
        for k, pair in enumerate(allowed):
            if k >= MAX_ALLOWED_PAIRS:
                raise InvalidInput(f"scene: expected at most {MAX_ALLOWED_PAIRS} allowed pairs")
            pairs.add(_pair(pair, f"scene: allowed pair {k}"))
        object.__setattr__(self, "_objects", objects)
        object.__setattr__(self, "_allowed", frozenset(pairs))
        object.__setattr__(self, "_index", index)

    def __setattr__(self, name, value) -> None:
        """Refuse: a scene is immutable (use :meth:`with_object`, :meth:`without`)."""
        raise AttributeError(f"a Scene is immutable: cannot set {name!r} (use with_object / without)")

    def __delattr__(self, name) -> None:
        """Refuse: a scene is immutable."""
        raise AttributeError(f"a Scene is immutable: cannot delete {name!r}")

    def __reduce__(self):
        """Pickle as (objects, allowed): rebuilt, and so checked, on unpickling."""
        return (_rebuild, (self._objects, tuple(sorted(self._allowed))))

    @property
    def objects(self) -> tuple[SceneObject, ...]:
        """The objects, in order."""
        return self._objects

    @property
    def allowed(self) -> frozenset[tuple[str, str]]:
        """The pairs (a, b), a < b, never checked against each other."""
        return self._allowed

    # -- reading and writing ------------------------------------------------------------------

    @classmethod
    def from_moveit(cls, path, *, base_frames=("world",)) -> Scene:
        """Read a MoveIt ``moveit_msgs/PlanningScene`` YAML file.

        ``world.collision_objects[]`` (boxes, spheres, cylinders in MoveIt's dimension order,
        inline meshes; quaternions [x, y, z, w]) and the ``allowed_collision_matrix``; frames
        named in ``base_frames`` (or placed on one by an identity ``fixed_frame_transforms``
        entry) are the arm's base frame. Every mistake is one
        :class:`~planner.errors.ProblemFileError` line with the file and the key path. The
        accepted format, what is ignored and what is refused: :mod:`planner.collision.moveit`.
        """
        from planner.collision.moveit import read_scene

        return read_scene(path, base_frames=base_frames)

    @classmethod
    def from_table(cls, data, *, path=None) -> Scene:
        """Read the ``[scene]`` table of a problem file (``data``: the table as TOML parsed it).

        ``path`` is the problem file: relative file names (``moveit``, mesh ``file``) are
        resolved against its folder (the current folder without it), and messages name it:
        ``"<path>: key 'scene.box[0].size': expected ..."``. Schema:
        :mod:`planner.collision.scene_table` (and ``problems/README.md``).
        """
        from planner.collision.scene_table import read_table

        return read_table(data, path=path)

    def to_moveit(self, path, *, frame: str = "world") -> None:
        """Write the scene as a MoveIt ``PlanningScene`` YAML file that :meth:`from_moveit` reads.

        Poses in ``frame`` (the arm's base frame); a capsule, which MoveIt lacks, is written
        as the cylinder and the two end spheres whose union it is. The file is replaced
        atomically.
        """
        from planner.collision.moveit import write_scene

        write_scene(self, path, frame=frame)

    # -- editing ------------------------------------------------------------------------------

    def with_object(self, name: str, shapes, *, replace: bool = False) -> Scene:
        """Return a new scene with the object ``name`` made of ``shapes`` (a Shape or a list) added.

        An existing object of that name is an error, unless ``replace`` (then it is replaced in
        place, as MoveIt's ADD does). The allowed pairs are kept.
        """
        obj = SceneObject(name, shapes)
        if obj.name in self._index:
            if not replace:
                raise InvalidInput(f"scene: there is already an object named {obj.name!r} (use replace=True)")
            objects = list(self.objects)
            objects[self._index[obj.name]] = obj
            return Scene(tuple(objects), allowed=self.allowed)
        return Scene((*self.objects, obj), allowed=self.allowed)

    def without(self, name: str) -> Scene:
        """Return a new scene without the object ``name`` (its allowed pairs are kept)."""
        if name not in self:
            raise InvalidInput(f"scene: no object named {show(name)}; objects: {_names(self)}")
        return Scene(tuple(o for o in self.objects if o.name != name), allowed=self.allowed)

    # -- queries ------------------------------------------------------------------------------

    @property
    def names(self) -> tuple[str, ...]:
        """The object names, in order."""
        return tuple(o.name for o in self.objects)

    @property
    def shapes(self) -> tuple[Shape, ...]:
        """Every object's shapes, object after object."""
        return tuple(s for o in self.objects for s in o.shapes)

    def is_allowed(self, a: str, b: str) -> bool:
        """Return True when the pair (a, b), in either order, is never checked."""
        return ((a, b) if a < b else (b, a)) in self.allowed

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (lo, hi), each (3,) [m]: the smallest axis-aligned box holding every shape.

        Exact for every kind (see :func:`_shape_box`). An empty scene has no bounds
        (InvalidInput).
        """
        if not self.objects:
            raise InvalidInput("scene: an empty scene has no bounds")
        boxes = [_shape_box(s) for s in self.shapes]
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        return lo, hi

    def __len__(self) -> int:
        """Return the number of objects."""
        return len(self.objects)

    def __iter__(self) -> Iterator[SceneObject]:
        """Iterate over the objects in order."""
        return iter(self.objects)

    def __contains__(self, name) -> bool:
        """Return True when an object is named ``name``."""
        return isinstance(name, str) and name in self._index

    def __getitem__(self, name: str) -> SceneObject:
        """Return the object named ``name`` (InvalidInput when there is none)."""
        if name not in self:
            raise InvalidInput(f"scene: no object named {show(name)}; objects: {_names(self)}")
        return self.objects[self._index[name]]

    def __repr__(self) -> str:
        """Return e.g. ``Scene(10 objects, 10 shapes: box 9, cylinder 1; 28 allowed pairs)``."""
        n, p = len(self.objects), len(self.allowed)
        return (
            f"Scene({n} object{'s' if n != 1 else ''}, {_kinds(self.shapes)}; "
            f"{p} allowed pair{'s' if p != 1 else ''})"
        )


def _rebuild(objects, allowed) -> Scene:
    return Scene(objects, allowed=allowed)


def _names(scene: Scene) -> str:
    names = scene.names
    text = ", ".join(repr(n) for n in names[:10])
    return (text + f", ... ({len(names)} in all)" if len(names) > 10 else text) or "none"


def _objects(objects) -> tuple[SceneObject, ...]:
    """Return ``objects`` (SceneObjects, or a mapping name → shapes) as a checked tuple."""
    if isinstance(objects, Mapping):
        items: Iterable = (SceneObject(name, shapes) for name, shapes in objects.items())
        count = len(objects)
    elif isinstance(objects, (str, bytes)) or not isinstance(objects, Iterable):
        raise InvalidInput(
            f"scene: objects must be SceneObjects or a mapping name → shapes, got {show(objects)}"
        )
    else:
        items, count = objects, len(objects) if isinstance(objects, (list, tuple)) else 0
    if count > MAX_OBJECTS:
        raise InvalidInput(f"scene: expected at most {MAX_OBJECTS} objects, got {count}")
    out: list[SceneObject] = []
    for obj in items:
        if len(out) >= MAX_OBJECTS:
            raise InvalidInput(f"scene: expected at most {MAX_OBJECTS} objects")
        if not isinstance(obj, SceneObject):
            raise InvalidInput(f"scene: objects must be SceneObjects, got {show(obj)}")
        out.append(obj)
    return tuple(out)
