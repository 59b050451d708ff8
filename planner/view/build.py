"""Assemble a view: the drawables, the joint poses along the motion, the clearance, the page."""

from __future__ import annotations

import hashlib
import html
import math

import numpy as np

from planner._atomic import atomic_path, write_reason
from planner._checks import as_label, as_path, check_instance, check_number
from planner.errors import InvalidInput
from planner.robots.arm import Arm
from planner.trajectory import Trajectory
from planner.view.drawables import Drawable, arm_drawables, grasp_drawables, scene_drawables
from planner.view.frames import MAX_FRAMES, checked_grasp, held_frames, motion_frames
from planner.view.page import render

__all__ = ["View", "build", "clearance_of"]


class View:
    """A written page: its HTML text, shown inline by Jupyter, saved by :meth:`save`.

    Attributes
    ----------
    html : str
        The self-contained page.
    frames : int
        Frames of the motion it plays.
    geometry : str
        The arm's geometry drawn: ``"visual"``, ``"collision"`` or ``"visual+collision"``; with
        " (not drawn, ...)" naming the links that have neither a readable visual nor readable
        collision meshes.
    min_clearance : float or None
        [m] The certified minimum clearance it shows, if any.
    """

    def __init__(
        self, page: str, *, frames: int, geometry: str, min_clearance: float | None, height: int = 520
    ):
        self.html, self.frames, self.geometry = page, frames, geometry
        self.min_clearance, self.height = min_clearance, height

    @property
    def size(self) -> int:
        """The page's size [bytes] (UTF-8)."""
        return len(self.html.encode("utf-8"))

    def __repr__(self) -> str:
        """Show the size and the frames."""
        return f"View({self.size / 1e6:.2f} MB, {self.frames} frames, {self.geometry} meshes)"

    def _repr_html_(self) -> str:
        """Return an iframe holding the page (``srcdoc``): Jupyter displays it inline."""
        return (
            f'<iframe srcdoc="{html.escape(self.html, quote=True)}" '
            f'style="width: 100%; height: {self.height}px; border: 0" '
            'title="planner.view" loading="eager"></iframe>'
        )

    def save(self, path) -> str:
        """Write the page to ``path`` atomically; return the path (InvalidInput if it cannot be written)."""
        path = as_path(path, "path")
        try:
            with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
                f.write(self.html)
        except OSError as exc:
            raise InvalidInput(f"cannot write the page {path}: {write_reason(exc, path)}") from exc
        return path


def clearance_of(traj: Trajectory, *, certificate=None, min_clearance=None) -> float | None:
    """Return the certified minimum clearance [m] to show, or None.

    The first that is given: ``min_clearance``; a :class:`~planner.collision.Certificate`
    (its ``min_clearance`` when ``ok``); the certificate the trajectory carries
    (``traj.info["certificate"]`` with ``ok`` and ``min_clearance``, as
    :func:`planner.plan` records it).
    """
    if min_clearance is not None:
        return check_number(min_clearance, "min_clearance [m]", min=-1e6, max=1e6)
    if certificate is not None:
        from planner.collision.certificate import Certificate

        check_instance(certificate, "certificate", Certificate, "a planner.collision.Certificate or None")
        return float(certificate.min_clearance) if certificate.ok else None
    record = traj.info.get("certificate")
    if isinstance(record, dict) and record.get("ok") is True:
        value = record.get("min_clearance")
        if isinstance(value, (int, float)) and math.isfinite(value):
            return float(value)
    return None


def _arrays_of(drawables: list[Drawable], arrays: list[np.ndarray]) -> tuple[list[dict], list[dict]]:
    """Return the page's item and mesh records, appending the mesh arrays (equal meshes once)."""
    items: list[dict] = []
    meshes: list[dict] = []
    seen: dict[tuple[bytes, bytes], int] = {}
    for d in drawables:
        s = d.shape
        record = {
            "joint": d.joint,
            "kind": s.kind,
            "dims": list(s.dims),
            "pose": s.pose.ravel().tolist(),
            "color": list(d.color),
            "name": d.name,
        }
        if s.kind == "mesh":
            assert s.vertices is not None and s.faces is not None  # a mesh (checked by Shape)
            key = (hashlib.sha256(s.vertices.tobytes()).digest(), hashlib.sha256(s.faces.tobytes()).digest())
            if key not in seen:
                seen[key] = len(meshes)
                meshes.append({"vertices": len(arrays), "faces": len(arrays) + 1})
                arrays += [s.vertices.astype(np.float32), s.faces.astype(np.uint32)]
            record["mesh"] = seen[key]
        items.append(record)
    return items, meshes


def _hand_path(traj: Trajectory, arm: Arm, frames: int) -> np.ndarray:
    """Return the tip positions (P, 3) [m] at P = clip(frames, 400, MAX_FRAMES) uniform times."""
    if traj.duration == 0.0:
        return arm.fk_batch(traj.q[:1])[:, :3, 3]
    times = np.linspace(float(traj.t[0]), float(traj.t[-1]), int(np.clip(frames, 400, MAX_FRAMES)))
    return arm.fk_batch(traj.at(times)[0])[:, :3, 3]


def build(
    traj: Trajectory,
    arm: Arm,
    *,
    scene=None,
    grasp=None,
    certificate=None,
    min_clearance=None,
    urdf=None,
    visual: bool = True,
    fps: float = 60.0,
    max_frames: int = MAX_FRAMES,
    title: str | None = None,
) -> View:
    """Return the :class:`View` of ``traj`` played by ``arm`` (:func:`planner.view.show`).

    With ``grasp``, the page plays one more frame after the arm's n joint frames: the frame
    H(t_f) carrying the grasped object (:func:`planner.view.frames.held_frames`), its items on
    joint n + 1 (header ``bodies`` = 1).
    """
    check_instance(traj, "traj", Trajectory, "a planner.Trajectory")
    check_instance(arm, "arm", Arm, "a planner.robots.Arm")
    title = as_label(title, "title") if title is not None else f"{arm.name}: {traj.duration:.3f} s"
    if urdf is not None:
        urdf = as_path(urdf, "urdf")
    clearance = clearance_of(traj, certificate=certificate, min_clearance=min_clearance)
    if grasp is not None:
        grasp = checked_grasp(grasp, traj, arm)
    robot, source = arm_drawables(arm, urdf=urdf, visual=visual)
    world = scene_drawables(scene, without=grasp.name if grasp is not None and grasp.from_scene else None)
    motion = motion_frames(traj, arm, fps=fps, max_frames=max_frames)
    F = motion.times.shape[0]
    poses = motion.poses[:, 1:]  # (F, n, 4, 4): T_1 … T_n, then H when carrying
    if grasp is not None:
        world += grasp_drawables(grasp, arm.n + 1)
        held = held_frames(motion, arm, grasp, float(traj.t[0]))
        poses = np.concatenate([poses, held[:, None]], axis=1)
    arrays: list[np.ndarray] = [
        motion.times.astype(np.float32),
        poses[:, :, :3, :].astype(np.float32),  # (F, n [+ 1], 3, 4)
        _hand_path(traj, arm, F).astype(np.float32),
    ]
    items, meshes = _arrays_of(robot + world, arrays)
    details = f"{arm.n} joints · {traj.duration:.3f} s · {F} frames · {source} meshes" + (
        f" · scene: {len(scene)} objects" if scene is not None else ""
    )
    if grasp is not None:
        details += f" · carries {grasp.name} from {grasp.t_pick:.3f} to {grasp.t_place:.3f} s"
    if clearance is None:
        text = "no clearance certificate"
    else:
        text = f"certified min clearance: {1e3 * clearance:.2f} mm"
    header = {
        "joints": arm.n,
        "bodies": 0 if grasp is None else 1,
        "frames": F,
        "duration": traj.duration,
        "times": 0,
        "poses": 1,
        "hand": 2,
        "items": items,
        "meshes": meshes,
        "details": details,
        "clearance": text,
    }
    page = render(header, arrays, title=title)
    return View(page, frames=F, geometry=source, min_clearance=clearance)
