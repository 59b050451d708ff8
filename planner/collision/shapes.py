"""Geometric shapes at poses: the building blocks of an arm's bodies and of a scene.

A :class:`Shape` is one primitive or one triangle mesh, placed by a rigid transform in its
owner's frame (a link's joint frame for the arm, the arm's base frame for a scene). Sizes
are full extents in metres, in this module's own order (MoveIt's order is converted by the
scene reader):

=============  =====================  ==================================================
kind           ``dims``               solid, in the shape frame
=============  =====================  ==================================================
``box``        (x, y, z)              |x| ≤ x/2, |y| ≤ y/2, |z| ≤ z/2
``sphere``     (radius,)              ‖p‖ ≤ radius
``cylinder``   (radius, length)       x² + y² ≤ radius², |z| ≤ length/2
``capsule``    (radius, length)       points within radius of the segment |z| ≤ length/2
``mesh``       ()                     the triangles ``faces`` over ``vertices`` (scale
                                      applied); ``convex`` when every vertex lies on the
                                      convex hull and the mesh is that hull's surface
=============  =====================  ==================================================

Shapes are immutable: arrays are read-only copies, checked on construction (finite, sizes
> 0 and ≤ ``MAX_LENGTH``, poses rigid, meshes within :data:`MAX_MESH_VERTICES` and
:data:`MAX_MESH_FACES`, face indices in range).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner._checks import MAX_LENGTH, MIN_LENGTH, as_label, as_matrix, as_pose, check_positive, show
from planner.errors import InvalidInput

__all__ = ["Shape", "KINDS", "MAX_MESH_VERTICES", "MAX_MESH_FACES"]

#: The shape kinds, with the number of ``dims`` each takes.
KINDS = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "mesh": 0}

#: Largest mesh read [vertices] / [triangles]: a collision mesh has hundreds to thousands.
MAX_MESH_VERTICES = 1_000_000
MAX_MESH_FACES = 2_000_000


def _frozen(a: np.ndarray, dtype=float) -> np.ndarray:
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Shape:
    """One primitive or triangle mesh at ``pose`` in its owner's frame.

    Attributes
    ----------
    kind : str
        ``"box"``, ``"sphere"``, ``"cylinder"``, ``"capsule"`` or ``"mesh"``.
    dims : tuple of float
        Full sizes [m] in the order of the module table (empty for a mesh).
    pose : ndarray (4, 4), read-only
        Shape frame in the owner's frame.
    name : str
        Where it comes from (a link and collision index, a scene object id), for messages.
    vertices : ndarray (V, 3) or None
        Mesh vertices [m] in the shape frame, scale applied (meshes only).
    faces : ndarray (F, 3) of int or None
        Mesh triangles, indices into ``vertices`` (meshes only).
    convex : bool
        True for the convex primitives (all but meshes), and for a mesh that is its own
        convex hull (set by whoever built it after checking; see
        :func:`planner.collision.geometry`).
    """

    kind: str
    dims: tuple[float, ...]
    pose: np.ndarray
    name: str = "shape"
    vertices: np.ndarray | None = field(default=None, repr=False)
    faces: np.ndarray | None = field(default=None, repr=False)
    convex: bool = True

    def __post_init__(self) -> None:
        """Check and freeze every field (InvalidInput with the shape's name otherwise)."""
        name = as_label(self.name, "shape name")
        if self.kind not in KINDS:
            raise InvalidInput(f"{name}: unknown shape type {show(self.kind)}; expected one of {list(KINDS)}")
        want = KINDS[self.kind]
        dims = tuple(self.dims)
        if len(dims) != want:
            raise InvalidInput(f"{name}: a {self.kind} takes {want} dimensions, got {len(dims)}")
        dims = tuple(
            check_positive(d, f"{name}: {self.kind} dimension {i}", min=MIN_LENGTH, max=MAX_LENGTH)
            for i, d in enumerate(dims)
        )
        pose = as_pose(self.pose, f"{name}: pose", bound=MAX_LENGTH)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "dims", dims)
        object.__setattr__(self, "pose", _frozen(pose))
        if self.kind != "mesh":
            if self.vertices is not None or self.faces is not None:
                raise InvalidInput(f"{name}: only a mesh has vertices and faces")
            object.__setattr__(self, "convex", True)
            return
        if self.vertices is None or self.faces is None:
            raise InvalidInput(f"{name}: a mesh needs vertices and faces")
        V = as_matrix(
            self.vertices, (-1, 3), f"{name}: vertices [m]", bound=MAX_LENGTH, cap=MAX_MESH_VERTICES
        )
        F = np.asarray(self.faces)
        integer = np.issubdtype(F.dtype, np.integer)
        if F.ndim != 2 or F.shape[1] != 3 or F.shape[0] > MAX_MESH_FACES or not integer:
            raise InvalidInput(
                f"{name}: faces must be an integer array (F, 3) with F ≤ {MAX_MESH_FACES}, got {show(F)}"
            )
        if V.shape[0] < 4 or F.shape[0] < 4:
            raise InvalidInput(f"{name}: a mesh needs at least 4 vertices and 4 triangles")
        if F.min() < 0 or F.max() >= V.shape[0]:
            raise InvalidInput(f"{name}: a face index is outside the {V.shape[0]} vertices")
        object.__setattr__(self, "vertices", _frozen(V))
        object.__setattr__(self, "faces", _frozen(F, np.int64))
        object.__setattr__(self, "convex", bool(self.convex))

    @classmethod
    def box(cls, x: float, y: float, z: float, *, pose=None, name: str = "box") -> Shape:
        """Return a box of full extents x, y, z [m] centred at ``pose`` (default identity)."""
        return cls("box", (x, y, z), np.eye(4) if pose is None else pose, name)

    @classmethod
    def sphere(cls, radius: float, *, pose=None, name: str = "sphere") -> Shape:
        """Return a sphere of ``radius`` [m] centred at ``pose``."""
        return cls("sphere", (radius,), np.eye(4) if pose is None else pose, name)

    @classmethod
    def cylinder(cls, radius: float, length: float, *, pose=None, name: str = "cylinder") -> Shape:
        """Return a cylinder of ``radius`` and ``length`` [m] along the z axis of ``pose``, centred."""
        return cls("cylinder", (radius, length), np.eye(4) if pose is None else pose, name)

    @classmethod
    def capsule(cls, radius: float, length: float, *, pose=None, name: str = "capsule") -> Shape:
        """Return a capsule: points within ``radius`` of the z segment of ``length`` [m], centred."""
        return cls("capsule", (radius, length), np.eye(4) if pose is None else pose, name)

    @classmethod
    def mesh(cls, vertices, faces, *, pose=None, name: str = "mesh", convex: bool = False) -> Shape:
        """Return a triangle mesh (V, 3) [m], (F, 3) at ``pose``; ``convex`` only if checked."""
        return cls("mesh", (), np.eye(4) if pose is None else pose, name, vertices, faces, convex)

    def placed(self, T) -> Shape:
        """Return the same shape with its pose premultiplied by the rigid transform T (4, 4)."""
        T = as_pose(T, f"{self.name}: transform", bound=MAX_LENGTH)
        return Shape(self.kind, self.dims, T @ self.pose, self.name, self.vertices, self.faces, self.convex)

    def bounding_radius(self) -> float:
        """Return the radius [m] of a ball about the shape frame's origin that holds the solid."""
        if self.kind == "box":
            return 0.5 * float(np.linalg.norm(self.dims))
        if self.kind == "sphere":
            return self.dims[0]
        if self.kind == "cylinder":
            return float(np.hypot(self.dims[0], 0.5 * self.dims[1]))
        if self.kind == "capsule":
            return self.dims[0] + 0.5 * self.dims[1]
        assert self.vertices is not None  # a mesh (checked on construction)
        return float(np.max(np.linalg.norm(self.vertices, axis=1)))
