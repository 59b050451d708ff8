"""What the viewer draws: the arm's link shapes on their joint frames, and the scene's objects.

The arm
-------
Each link is drawn with its URDF ``<visual>`` geometry where the file has it and it can be read
(boxes, cylinders, spheres, and meshes through :func:`planner.collision.geometry.read_mesh`:
OBJ, STL, DAE, ...), coloured by its ``<material>`` (inline ``<color rgba>`` or a named material
of the robot); a link whose visuals are missing or unreadable (a mesh file not installed, a
format the loader refuses) is drawn with its collision shapes (:attr:`planner.robots.Arm.geometry`),
and so is every link when ``visual`` is False or the visual meshes together exceed
:data:`MAX_VISUAL_TRIANGLES`. Collision meshes that cannot be read matter only for such links
(the links with neither are left out, and the page says which; with no readable visual at
all, the error is raised).
A link's shapes are posed in the frame of the joint that moves it
(as :mod:`planner.collision.bodies`), from the Pinocchio model's link frames.

The scene
---------
Every shape of every :class:`~planner.collision.SceneObject`, in the arm's base frame.

The grasped object
------------------
The shapes of a pick-and-place's :class:`~planner.problems.tasks.Grasp`, posed in the hand
frame, on the frame that carries them (:func:`planner.view.frames.held_frames`), in
:data:`GRASP_COLOR`; a grasped scene object is not drawn again with the scene.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from planner.collision.geometry import load_geometry, origin_pose, read_mesh, read_xml, resolve_mesh_path
from planner.collision.scene import Scene
from planner.collision.shapes import Shape
from planner.errors import InvalidInput
from planner.robots.arm import Arm

__all__ = ["Drawable", "arm_drawables", "grasp_drawables", "scene_drawables", "MAX_VISUAL_TRIANGLES"]

#: Most triangles of all visual meshes together: beyond, the collision meshes are drawn (a page
#: stays well under 10 MB; the Panda's collision meshes have ~10,000).
MAX_VISUAL_TRIANGLES = 400_000

#: Colours (r, g, b, a) of links without a material, alternating along the chain, and of scene
#: objects.
LINK_COLORS = ((0.90, 0.91, 0.93, 1.0), (0.62, 0.66, 0.72, 1.0))
SCENE_COLOR = (0.80, 0.55, 0.30, 0.55)
#: Colour of the grasped object: opaque, a blue neither the links nor the scene have.
GRASP_COLOR = (0.10, 0.40, 0.90, 1.0)


@dataclass(frozen=True, eq=False)
class Drawable:
    """One shape to draw: on joint frame ``joint`` (0 the base; −1 a scene object, in the base frame).

    Attributes
    ----------
    joint : int
        The frame it moves with: 0 … n for the arm, −1 for the scene, n + 1 for the grasped
        object (the frame that carries it, :func:`planner.view.frames.held_frames`).
    shape : Shape
        Its geometry, posed in that frame [m].
    color : tuple of 4 floats
        r, g, b, a in [0, 1].
    name : str
        Its link or object name.
    """

    joint: int
    shape: Shape
    color: tuple[float, float, float, float]
    name: str


def _color(text: str | None) -> tuple[float, float, float, float] | None:
    """Parse an ``rgba`` attribute into four numbers in [0, 1]; None when absent or malformed."""
    try:
        values = [float(v) for v in (text or "").split()]
    except ValueError:
        return None
    if len(values) != 4 or not all(0.0 <= v <= 1.0 for v in values):
        return None
    return (values[0], values[1], values[2], values[3])


def _material(element, named: dict) -> tuple[float, float, float, float] | None:
    """Return the colour of a ``<visual>``'s ``<material>``: its ``<color>``, else the named one's."""
    material = element.find("material")
    if material is None:
        return None
    color = material.find("color")
    if color is not None:
        return _color(color.get("rgba"))
    return named.get(material.get("name", ""))


def _visual_shape(geometry, pose: np.ndarray, name: str, urdf: str, meshes: dict) -> Shape:
    """Return the Shape of one ``<visual><geometry>`` (InvalidInput when it cannot be read)."""
    kinds = [child for child in geometry if isinstance(child.tag, str)]
    if len(kinds) != 1:
        raise InvalidInput(f"{name}: <geometry> must hold exactly one shape")
    g = kinds[0]
    try:
        if g.tag == "box":
            x, y, z = (float(v) for v in g.get("size", "").split())
            return Shape.box(x, y, z, pose=pose, name=name)
        if g.tag == "sphere":
            return Shape.sphere(float(g.get("radius", "")), pose=pose, name=name)
        if g.tag in ("cylinder", "capsule"):
            return Shape(g.tag, (float(g.get("radius", "")), float(g.get("length", ""))), pose, name)
    except ValueError:
        raise InvalidInput(f"{name}: malformed <{g.tag}> dimensions") from None
    if g.tag != "mesh":
        raise InvalidInput(f"{name}: unknown visual geometry <{g.tag}>")
    path = resolve_mesh_path(g.get("filename", ""), urdf)
    try:
        scale = np.broadcast_to(np.array([float(v) for v in g.get("scale", "1 1 1").split()]), (3,))
    except ValueError:
        raise InvalidInput(f"{name}: malformed mesh scale") from None
    key = (os.path.realpath(path), tuple(scale))
    if key not in meshes:
        meshes[key] = read_mesh(path, scale=scale)
    V, F = meshes[key]
    return Shape.mesh(V, F, pose=pose, name=name)


def _visuals(urdf: str) -> dict[str, list[tuple[Shape, tuple | None]]]:
    """Each link's readable visual shapes (link frame) and colours; links with an unreadable one left out."""
    root = read_xml(urdf, "URDF")
    named = {}
    for material in root.findall("material"):
        color = material.find("color")
        rgba = None if color is None else _color(color.get("rgba"))
        if rgba is not None:
            named[material.get("name", "")] = rgba
    out: dict[str, list[tuple[Shape, tuple | None]]] = {}
    meshes: dict = {}
    for link in root.findall("link"):
        lname = str(link.get("name"))
        shapes = []
        try:
            for i, visual in enumerate(link.findall("visual")):
                geometry = visual.find("geometry")
                if geometry is None:
                    raise InvalidInput(f"{lname}: <visual> without <geometry>")
                where = f"{urdf}: {lname}/visual[{i}]"
                pose = origin_pose(visual.find("origin"), where)
                shapes.append(
                    (
                        _visual_shape(geometry, pose, f"{lname}/visual[{i}]", urdf, meshes),
                        _material(visual, named),
                    )
                )
        except InvalidInput:
            continue  # drawn with its collision shapes
        if shapes:
            out[lname] = shapes
    return out


def _link_frames(arm: Arm, names) -> dict[str, tuple[int, np.ndarray]]:
    """{link: (joint index, placement (4, 4) in that joint's frame)} of the links the model has."""
    import pinocchio as pin

    model = arm.model
    out = {}
    for name in names:
        if model.existFrame(name, pin.FrameType.BODY):
            frame = model.frames[model.getFrameId(name, pin.FrameType.BODY)]
            out[name] = (int(frame.parentJoint), np.array(frame.placement.homogeneous, dtype=float))
    return out


def arm_drawables(arm: Arm, *, urdf=None, visual: bool = True) -> tuple[list[Drawable], str]:
    """Return the arm's shapes on their joint frames, and which geometry they are.

    Parameters
    ----------
    arm : Arm
        The arm; its collision geometry is the fallback: its exact shapes, without fitting a
        proxy, read from ``urdf`` when given, else :meth:`~planner.robots.Arm.exact_geometry`.
    urdf : str or os.PathLike, optional
        The arm's URDF, to read visuals from; default the file the arm's geometry was read from.
    visual : bool
        Draw the URDF's visual geometry where readable (default); False: the collision shapes.

    Returns
    -------
    (drawables, source)
        ``source`` is ``"visual"``, ``"collision"`` or ``"visual+collision"`` (some links each).
    """
    unread: InvalidInput | None = None  # why the collision shapes could not be read
    if urdf is None:  # the exact shapes: a proxy fitted for a picture took minutes on some arms
        source = arm.geometry_urdf
        urdf = source if source is not None and os.path.isfile(source) else None
        try:
            geometry = arm.exact_geometry()
        except InvalidInput as exc:  # e.g. collision meshes not installed: the visuals may do
            geometry, unread = None, exc
    else:  # the exact shapes only: no sphere proxy to fit for a picture
        try:
            geometry = load_geometry(arm.model, urdf, proxy=False)
        except InvalidInput as exc:
            geometry, unread = None, exc
    visuals = _visuals(os.fspath(urdf)) if visual and urdf is not None else {}
    triangles = sum(s.faces.shape[0] for shapes in visuals.values() for s, _ in shapes if s.faces is not None)
    if triangles > MAX_VISUAL_TRIANGLES:
        visuals = {}
    frames = _link_frames(arm, visuals)
    out: list[Drawable] = []
    drawn = set()
    for name, (joint, placement) in frames.items():
        base = LINK_COLORS[joint % 2]
        for shape, color in visuals[name]:
            out.append(Drawable(joint, shape.placed(placement), color or base, name))
        drawn.add(name)
    fallback = 0
    for body in geometry.bodies if geometry is not None else ():
        if body.name in drawn:
            continue
        fallback += 1
        for shape in body.shapes:
            out.append(Drawable(body.joint, shape, LINK_COLORS[body.joint % 2], body.name))
    if unread is not None and not drawn:
        raise unread  # no readable visual, and the collision shapes cannot be read either
    missing = sorted(_collision_links(urdf) - drawn) if unread is not None else []
    if not out:
        raise InvalidInput(
            f"arm {arm.name!r}: nothing to draw (no readable URDF visuals and no collision geometry); "
            "load it with planner.robots.from_urdf"
        )
    source = "visual" if not fallback else ("visual+collision" if drawn else "collision")
    if missing:  # said on the page: links with neither a readable visual nor readable collision shapes
        source += f" (not drawn, their collision meshes unreadable: {', '.join(missing)})"
    return out, source


def _collision_links(urdf) -> set[str]:
    """Return the names of the URDF's links that have a ``<collision>`` element (none without a URDF)."""
    if urdf is None:
        return set()
    return {
        str(link.get("name"))
        for link in read_xml(os.fspath(urdf), "URDF").findall("link")
        if link.find("collision") is not None
    }


def scene_drawables(scene: Scene | None, *, without: str | None = None) -> list[Drawable]:
    """Return every shape of the scene's objects (base frame), in :data:`SCENE_COLOR`.

    ``without``: the name of an object not to draw (a grasped scene object, drawn carried).
    """
    if scene is None:
        return []
    if not isinstance(scene, Scene):
        raise InvalidInput(f"scene: expected a planner.collision.Scene or None, got a {type(scene).__name__}")
    drawn = [obj for obj in scene if obj.name != without]
    return [Drawable(-1, shape, SCENE_COLOR, obj.name) for obj in drawn for shape in obj.shapes]


def grasp_drawables(grasp, joint: int) -> list[Drawable]:
    """Return the grasped object's shapes (hand frame) on frame ``joint``, in :data:`GRASP_COLOR`.

    ``grasp`` a checked :class:`~planner.problems.tasks.Grasp` (:func:`planner.view.frames.checked_grasp`).
    """
    return [Drawable(joint, shape, GRASP_COLOR, grasp.name) for shape in grasp.shapes]
