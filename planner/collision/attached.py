"""An object held by the hand: a body of the arm's geometry fixed to the tip frame.

An object grasped with the hand at pose T_hand (base frame) and at pose T_obj there moves with
the hand: in the frame of the arm's last joint (``Body.joint = n``, where the tip frame is at
the fixed placement P_tip) its shapes are at

    P_tip · T_hand⁻¹ · T_obj        (the object in the hand frame, carried by the last joint)

so the held object is one more :class:`~planner.collision.Body` on joint n, checked exactly
(coal) against the scene and against the arm's other bodies like any link. Its proxy
spheres are fitted and proved to contain it by :func:`planner.collision.fit_proxy` (the
same proof as the arm's own spheres) and appended to the arm's proxy. The pairs object–hand
are never checked: the bodies on joint n (the hand and what is fixed to it, e.g. the fingers
of a URDF whose finger joints are fixed) share its frame and are skipped as every same-frame
pair is, and ``allowed`` names further bodies (e.g. fingers on joints of their own).

An object grasped off a table rests on it: at the grasp (and at the release) its distance to
its **supports** is 0, so no leg that starts or ends there can be certified with the pair
checked. :func:`supports` names them (the scene objects within :data:`SUPPORT_GAP` of the
object at a hand pose), for the caller to leave the pairs object–support unchecked on the leg
that lifts it off (and the one that sets it down) only, as MoveIt's pick-and-place stages do.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from planner._checks import MAX_LENGTH, as_label, as_pose, check_count, check_instance, check_number, show
from planner.collision.bodies import ArmGeometry, Body, SphereProxy
from planner.collision.proxy import fit_proxy
from planner.collision.shapes import Shape
from planner.errors import InvalidInput

__all__ = ["ATTACHED_BUDGET", "SUPPORT_GAP", "attach", "moved_distances", "shapes_distance", "supports"]

#: Most fitted proxy spheres of a held object. Few, so that the fit takes about a second (a
#: budget of 12–24 took 6–9 s for a can, for a 2 mm tighter proxy): the proxy only guides the
#: optimizer and screens; the exact shape decides every verdict and the certificate.
ATTACHED_BUDGET = 8
#: [m] A scene object this near a grasped object (or penetrated by it) is one it rests on: a
#: millimetre, the rounding of a scene written to the millimetre.
SUPPORT_GAP = 1e-3


def attach(arm, shapes, *, name: str = "grasped", pose=None, allowed=(), budget: int = ATTACHED_BUDGET):
    """Return ``arm`` carrying an object: its geometry plus one body fixed to the tip frame.

    Parameters
    ----------
    arm : planner.robots.Arm
        An arm with collision geometry (``arm.geometry`` an ArmGeometry with a proxy).
    shapes : sequence of Shape
        The object's shapes, posed in the hand (tip) frame [m] (``pose`` None), or in the base
        frame with the hand at ``pose``.
    name : str
        The body's name (unique among the arm's bodies).
    pose : array (4, 4), optional
        The hand pose T_hand [m] at which ``shapes`` are given in the base frame: they are
        carried as T_hand⁻¹ · T_obj (module docstring).
    allowed : iterable of str
        Names of arm bodies never checked against the object (besides those on the last joint,
        which share its frame).
    budget : int
        Most proxy spheres fitted to the object (1 … 1000).

    Returns
    -------
    planner.robots.Arm
        The same chain (``arm.with_geometry``) whose geometry has the object as its last body
        (joint n), its proxy spheres proved to contain it, and the pairs object–``allowed``
        disabled.

    Raises
    ------
    InvalidInput
        An arm without geometry, no shapes or not Shape objects, a name already taken, an
        unknown allowed body, a bad pose or budget.
    """
    geometry = getattr(arm, "geometry", None)
    if not isinstance(geometry, ArmGeometry) or geometry.proxy is None:
        raise InvalidInput("attach: the arm has no collision geometry with a sphere proxy")
    name = as_label(name, "attach: name")
    shapes = tuple(shapes) if isinstance(shapes, (list, tuple)) else (shapes,)
    if not shapes or not all(isinstance(s, Shape) for s in shapes):
        raise InvalidInput("attach: shapes must be one or more planner.collision.Shape objects")
    if name in {b.name for b in geometry.bodies}:
        raise InvalidInput(f"attach: the arm already has a body named {name!r}")
    budget = check_count(budget, "attach: budget", min=1, cap=1000)
    names = {b.name for b in geometry.bodies}
    allowed = tuple(as_label(a, "attach: allowed body") for a in allowed)
    unknown = [a for a in allowed if a not in names]
    if unknown:
        raise InvalidInput(f"attach: no arm bodies named {unknown}; bodies: {sorted(names)}")
    carry = np.asarray(arm.tip_placement, dtype=float)
    if pose is not None:
        carry = carry @ np.linalg.inv(as_pose(pose, "attach: pose (the hand pose)"))
    placed = tuple(dataclasses.replace(s, pose=carry @ s.pose) for s in shapes)
    body = Body(name, arm.n, placed)
    fitted = fit_proxy((body,), budget=budget)
    index = len(geometry.bodies)
    proxy = geometry.proxy
    joined = SphereProxy(
        np.concatenate([proxy.body, np.full(len(fitted), index, dtype=np.int64)]),
        np.vstack([proxy.centers, fitted.centers]),
        np.concatenate([proxy.radii, fitted.radii]),
        np.concatenate([proxy.inflation, fitted.inflation]),
        proxy.source,
    )
    disabled = set(geometry.disabled) | {frozenset((name, a)) for a in allowed}
    held = ArmGeometry((*geometry.bodies, body), frozenset(disabled), joined, geometry.source)
    return arm.with_geometry(held)


def moved_distances(shapes, poses: np.ndarray, others) -> np.ndarray:
    """Return (N,): the least coal distance [m] of ``shapes`` moved by each pose to the shapes ``others``.

    ``shapes`` are posed in a moving frame, placed at ``poses`` (N, 4, 4) in the frame of
    ``others``; each coal geometry is built once. Negative in penetration (minus the depth, for
    convex pairs); inf when either side is empty. Within coal's GJK tolerance (1e-6 m) of the
    exact distance: a positive gap below it is returned as 0.
    """
    import coal

    from planner.collision.exact import coal_geometry

    def transform(M: np.ndarray):
        return coal.Transform3s(M[:3, :3], M[:3, 3])

    ours = [(coal_geometry(s), s.pose) for s in shapes]
    theirs = [(coal_geometry(s), transform(s.pose)) for s in others]
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    out = np.full(len(poses), math.inf)
    for k, P in enumerate(poses):
        for (ga, pose), (gb, tb) in itertools.product(ours, theirs):
            result.clear()
            out[k] = min(out[k], coal.distance(ga, transform(P @ pose), gb, tb, request, result))
    return out


def shapes_distance(a, b) -> float:
    """Return the least coal distance [m] between shapes ``a`` and ``b`` (each posed in one frame).

    :func:`moved_distances` with ``a`` not moved.
    """
    return float(moved_distances(a, np.eye(4)[None], b)[0])


def supports(shapes, scene, *, exclude: str = "", gap: float = SUPPORT_GAP) -> tuple[str, ...]:
    """Return the names of the scene objects an object rests on: within ``gap`` [m] of it.

    ``shapes`` are the object's shapes posed in the base frame [m], ``scene`` a
    :class:`~planner.collision.Scene` (the object itself, named ``exclude``, left out). The
    distance is :func:`shapes_distance` (negative in penetration), so an object sunk into its
    support is on it too. In the scene's order. Raises InvalidInput for shapes that are not
    :class:`~planner.collision.Shape` objects, a scene that is not a Scene, or a gap outside
    [0, 100] m.
    """
    from planner.collision.scene import Scene

    shapes = tuple(shapes) if isinstance(shapes, (list, tuple)) else shapes
    if not isinstance(shapes, tuple) or not all(isinstance(s, Shape) for s in shapes):
        raise InvalidInput(f"supports: shapes must be a list of planner.collision.Shape, got {show(shapes)}")
    check_instance(scene, "supports: scene", Scene, "a planner.collision.Scene")
    gap = check_number(gap, "supports: gap [m]", min=0.0, max=MAX_LENGTH)
    others = (o for o in scene.objects if o.name != exclude)
    return tuple(o.name for o in others if shapes_distance(shapes, o.shapes) <= gap)
