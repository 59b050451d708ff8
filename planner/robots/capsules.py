"""Collision geometry of the built-in arms: one capsule per link, and its sphere proxy in closed form.

The arms made in code (:func:`~planner.robots.armar7`, :func:`~planner.robots.hoap2`,
:func:`~planner.robots.iiwa7`, :func:`~planner.robots.iiwa14`) have no meshes: each link is a
**capsule** (the points within a radius r of a segment), the base a capsule too (a torso or a
column). A capsule's sphere proxy needs no fitting:

**Covering spheres.** Split the axis segment [a, b] (length L) into m equal parts of length
h = L / m and centre a sphere at each of the m + 1 division points (both ends included), of radius

    R = √(r² + (h/2)²).

*Proof of containment.* A point x of the capsule is within r of its nearest point p on [a, b].
If p is an end, x lies in the ball of radius r ≤ R about that end, a centre. Otherwise x − p is
perpendicular to the axis and p lies within h/2 of a centre c along it, so
|x − c|² = |x − p|² + |p − c|² ≤ r² + h²/4 = R². ∎

The spheres stick out of the capsule by at most R − r (at the middle of each part); m is the
least with R − r ≤ ``protrusion`` (default 2 mm), i.e. h ≤ 2 √(2 r δ + δ²). The proxy's
clearance is therefore never larger than the exact (capsule) clearance and at most ``protrusion``
smaller.

The geometry is built on first use of ``arm.geometry`` (:class:`CapsuleGeometry` is the arm's
lazy geometry source), so arms that never meet an obstacle pay nothing for it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner._checks import MAX_LENGTH, MIN_LENGTH, as_label, as_vector, check_positive
from planner.collision.bodies import ArmGeometry, Body, SphereProxy
from planner.collision.shapes import Shape
from planner.errors import InvalidInput

__all__ = ["capsule_between", "covering_spheres", "CapsuleGeometry", "PROTRUSION"]

#: Default most protrusion [m] of a capsule's covering spheres beyond the capsule.
PROTRUSION = 2e-3
#: Relative enlargement of each covering radius, above the rounding of its square root.
_ROUND = 1e-12


def capsule_between(a, b, radius: float, *, name: str = "capsule") -> Shape:
    """Return the capsule of ``radius`` [m] about the segment from a (3,) to b (3,) [m].

    Its pose has the z axis along b − a and the origin at the midpoint (the frame of
    :meth:`Shape.capsule`); a, b are in the owner's frame (the body's joint frame).
    """
    a = as_vector(a, 3, f"{name}: a [m]", bound=MAX_LENGTH)
    b = as_vector(b, 3, f"{name}: b [m]", bound=MAX_LENGTH)
    length = float(np.linalg.norm(b - a))
    if not length >= MIN_LENGTH:
        raise InvalidInput(f"{name}: the axis ends a and b must be at least {MIN_LENGTH:g} m apart")
    z = (b - a) / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, np.cross(z, x), z, 0.5 * (a + b)
    return Shape.capsule(radius, length, pose=pose, name=name)


def covering_spheres(shape: Shape, *, protrusion: float = PROTRUSION) -> tuple[np.ndarray, np.ndarray]:
    """Return the spheres (centres (m + 1, 3) [m], radii (m + 1,) [m]) that contain a capsule.

    Centres at the m + 1 equally spaced points of the axis (ends included), radius
    R = √(r² + (h/2)²) with h = L / m, m the least with R − r ≤ ``protrusion`` [m] (module
    notes: the proof). In the capsule's owner frame.
    """
    if not isinstance(shape, Shape) or shape.kind != "capsule":
        raise InvalidInput(f"covering_spheres: expected a capsule Shape, got {shape!r}")
    delta = check_positive(protrusion, "protrusion [m]", min=1e-5, max=1.0)
    r, length = shape.dims
    step = 2.0 * math.sqrt(2.0 * r * delta + delta * delta)
    m = max(1, math.ceil(length / step))
    h = length / m
    radius = math.sqrt(r * r + 0.25 * h * h) * (1.0 + _ROUND)
    s = (np.arange(m + 1) / m - 0.5) * length
    centers = shape.pose[:3, 3] + s[:, None] * shape.pose[:3, 2]
    return centers, np.full(m + 1, radius)


def _disabled_pairs(bodies: tuple[Body, ...], pairs) -> frozenset:
    names = {b.name for b in bodies}
    out = set()
    for a, b in pairs:
        if a not in names or b not in names:
            raise InvalidInput(f"disabled pair ({a!r}, {b!r}): no such body; bodies: {sorted(names)}")
        out.add(frozenset((a, b)))
    return frozenset(out)


@dataclass(frozen=True)
class CapsuleGeometry:
    """A built-in arm's collision geometry, built on first use of ``arm.geometry``.

    Attributes
    ----------
    build : callable
        ``build(**params) -> (bodies, disabled)``: the arm's :class:`Body` records (capsules
        only, in their joint frames) and the name pairs never checked (the adjacent links).
        A module-level function, so that the arm pickles.
    params : tuple of (str, float)
        Its keyword arguments (the arm's link lengths [m]).
    protrusion : float
        Most protrusion [m] of the covering spheres (:func:`covering_spheres`).
    name : str
        The arm's name, for messages (``ArmGeometry.source``).
    """

    build: Callable
    params: tuple = field(default_factory=tuple)
    protrusion: float = PROTRUSION
    name: str = "arm"

    def load(self, model=None) -> ArmGeometry:
        """Return the :class:`ArmGeometry`: the bodies, the disabled pairs, the covering spheres.

        ``model`` (the arm's Pinocchio model, optional) is used only to check that every body
        hangs on one of its joints. Raises InvalidInput for a body that is not made of capsules
        or is on a joint the arm does not have.
        """
        bodies, pairs = self.build(**dict(self.params))
        bodies = tuple(bodies)
        n = None if model is None else int(model.njoints) - 1
        beyond = [b.name for b in bodies if n is not None and b.joint > n]
        if beyond:
            raise InvalidInput(f"{self.name}: bodies {beyond} are on a joint beyond the arm's {n} joints")
        body_of, centers, radii = [], [], []
        for i, body in enumerate(bodies):
            for shape in body.shapes:
                if shape.kind != "capsule":
                    raise InvalidInput(
                        f"{self.name}: body {body.name!r} has a {shape.kind}; "
                        "CapsuleGeometry takes capsules only"
                    )
                c, r = covering_spheres(shape, protrusion=self.protrusion)
                body_of.append(np.full(len(r), i, dtype=np.int64))
                centers.append(c)
                radii.append(r)
        proxy = SphereProxy(
            np.concatenate(body_of),
            np.concatenate(centers),
            np.concatenate(radii),
            np.zeros(sum(len(r) for r in radii)),
            "fitted",
        )
        source = f"{as_label(self.name, 'name')} (built-in capsules)"
        return ArmGeometry(bodies, _disabled_pairs(bodies, pairs), proxy, source=source)
