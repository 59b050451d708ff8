"""The arm's collision geometry as data: its bodies, the pairs never checked, its proxy.

An arm's collision geometry has two views (see ``docs/collision.md``):

* **exact**: each body's shapes from the URDF's ``<collision>`` elements (meshes and
  primitives); what "collision-free" means;
* **proxy**: spheres fixed to the bodies, proved to contain the exact shapes (so the proxy's
  clearance is never larger than the exact one), smooth, for optimization.

This module holds only the records; :mod:`planner.collision.geometry` reads them from a URDF
and an SRDF, :mod:`planner.collision.proxy` fits and checks the spheres.

A body is rigidly attached to one frame of the chain: ``joint = 0`` is the arm's base (fixed
in the base frame), ``joint = j`` (1 … n) the frame of the arm's joint j (after its motion),
i.e. the frame whose pose is ``T_j(q) = Π_{i ≤ j} M_i · Rot(u_i, q_i)`` in
:class:`~planner.robots.Arm`'s notation. Every placement below is in that frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner._checks import MAX_LENGTH, as_label, as_matrix, as_vector
from planner.collision.shapes import Shape
from planner.errors import InvalidInput

__all__ = ["Body", "SphereProxy", "ArmGeometry"]


@dataclass(frozen=True, eq=False)
class Body:
    """One link's collision geometry.

    Attributes
    ----------
    name : str
        The URDF link name.
    joint : int
        0 for the base, j ∈ 1 … n for the frame of the arm's joint j (the link moves with it).
    shapes : tuple of Shape
        The link's collision shapes, posed in that joint frame.
    """

    name: str
    joint: int
    shapes: tuple[Shape, ...]

    def __post_init__(self) -> None:
        """Check the name, the joint index and the shapes."""
        object.__setattr__(self, "name", as_label(self.name, "body name"))
        if not isinstance(self.joint, (int, np.integer)) or isinstance(self.joint, bool) or self.joint < 0:
            raise InvalidInput(f"body {self.name!r}: joint must be an integer ≥ 0, got {self.joint!r}")
        object.__setattr__(self, "joint", int(self.joint))
        shapes = tuple(self.shapes)
        if not all(isinstance(s, Shape) for s in shapes):
            raise InvalidInput(f"body {self.name!r}: shapes must be planner.collision.Shape objects")
        object.__setattr__(self, "shapes", shapes)


@dataclass(frozen=True, eq=False)
class SphereProxy:
    """Spheres fixed to the bodies: the smooth, conservative view of the arm.

    Attributes
    ----------
    body : ndarray (S,) of int
        Index into :attr:`ArmGeometry.bodies` of each sphere's body.
    centers : ndarray (S, 3)
        Centres [m] in the frame of the body's joint (``Body.joint``).
    radii : ndarray (S,)
        Radii [m], inflation included.
    inflation : ndarray (S,)
        How much each radius was grown [m] so that the spheres contain the body's shapes
        (0 where the given sphere already did).
    source : str
        ``"spheres"`` (a spherized URDF, checked and inflated) or ``"fitted"`` (fitted to the
        shapes).
    """

    body: np.ndarray
    centers: np.ndarray
    radii: np.ndarray
    inflation: np.ndarray
    source: str = "fitted"

    def __post_init__(self) -> None:
        """Check the shapes of the arrays and freeze them."""
        body = np.asarray(self.body)
        if body.ndim != 1 or not np.issubdtype(body.dtype, np.integer) or (body.size and body.min() < 0):
            raise InvalidInput("proxy: body must be a 1-D array of body indices ≥ 0")
        S = body.shape[0]
        centers = as_matrix(self.centers, (S, 3), "proxy: centers [m]", bound=MAX_LENGTH)
        radii = as_vector(self.radii, S, "proxy: radii [m]", bound=MAX_LENGTH)
        inflation = as_vector(self.inflation, S, "proxy: inflation [m]", bound=MAX_LENGTH)
        if np.any(radii <= 0) or np.any(inflation < 0):
            raise InvalidInput("proxy: radii must be > 0 and inflation ≥ 0")
        for key, value in (("body", body.astype(np.int64)), ("centers", centers), ("radii", radii)):
            value = np.array(value)
            value.setflags(write=False)
            object.__setattr__(self, key, value)
        inflation = np.array(inflation)
        inflation.setflags(write=False)
        object.__setattr__(self, "inflation", inflation)

    def __len__(self) -> int:
        """Return the number of spheres S."""
        return int(self.body.shape[0])


@dataclass(frozen=True, eq=False)
class ArmGeometry:
    """An arm's collision geometry: its bodies, the body pairs never checked, its sphere proxy.

    Attributes
    ----------
    bodies : tuple of Body
        Every link with collision geometry, the base included (``joint = 0``).
    disabled : frozenset of frozenset of str
        Pairs of body names never checked against each other (the SRDF's
        ``disable_collisions``). Bodies on the same joint frame never move relative to each
        other and are never checked either, whatever the SRDF says.
    proxy : SphereProxy
        The spheres (see :mod:`planner.collision.proxy`).
    source : str
        Where the geometry was read from (the URDF's path), for messages.
    """

    bodies: tuple[Body, ...]
    disabled: frozenset = field(default_factory=frozenset)
    proxy: SphereProxy | None = None
    source: str = ""

    def __post_init__(self) -> None:
        """Check that body names are unique and the proxy refers to existing bodies."""
        bodies = tuple(self.bodies)
        names = [b.name for b in bodies]
        if len(set(names)) != len(names):
            raise InvalidInput(f"{self.source}: body names must be unique, got {names}")
        object.__setattr__(self, "bodies", bodies)
        object.__setattr__(self, "disabled", frozenset(frozenset(p) for p in self.disabled))
        if self.proxy is not None and len(self.proxy) and int(self.proxy.body.max()) >= len(bodies):
            raise InvalidInput(f"{self.source}: a proxy sphere refers to a body that does not exist")

    def body_index(self, name: str) -> int:
        """Return the index of the body named ``name`` (InvalidInput listing the names otherwise)."""
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise InvalidInput(f"no body named {name!r}; bodies: {[b.name for b in self.bodies]}")

    def self_pairs(self) -> list[tuple[int, int]]:
        """Return the body pairs (i, j), i < j, checked against each other, in a fixed order.

        Every pair of bodies on different joint frames that the SRDF does not disable.
        """
        out = []
        for i, a in enumerate(self.bodies):
            for j in range(i + 1, len(self.bodies)):
                b = self.bodies[j]
                if a.joint != b.joint and frozenset((a.name, b.name)) not in self.disabled:
                    out.append((i, j))
        return out
