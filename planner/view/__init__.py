"""A self-contained 3-D view of a motion: one HTML file, or inline in a notebook.

    view = planner.view.show(traj, arm, scene=scene)     # in Jupyter: displayed inline
    planner.view.write_html(traj, arm, "motion.html", scene=scene)
    planner.view.show(traj, arm, scene=problem.scene, grasp=problem.task.grasp)  # a pick-and-place

The page draws the arm's meshes (its URDF visuals where readable, else its collision geometry)
moving along ``traj``, the scene's objects, the hand's path, and the certified minimum
clearance when the trajectory carries a certificate (:func:`planner.plan` records one), with
play, pause, a time slider and the time; with ``grasp``, the object of a pick-and-place where
it stands, carried by the hand from t_pick to t_place, and where it was left. It is one file
that loads nothing from the network: three.js (vendored, MIT) and the data are inlined,
compressed; the joint poses (and the grasped object's) are computed here, per frame, so the
page only sets matrices (:mod:`planner.view.frames`, :mod:`planner.view.page`).
``docs/view.md`` says why this is not meshcat.
"""

from __future__ import annotations

from planner.view.build import View, build
from planner.view.frames import MAX_FRAMES
from planner.view.page import MAX_PAGE_BYTES

__all__ = ["show", "write_html", "View", "MAX_PAGE_BYTES", "MAX_FRAMES"]


def show(
    traj,
    arm,
    *,
    scene=None,
    grasp=None,
    certificate=None,
    min_clearance=None,
    urdf=None,
    visual: bool = True,
    fps: float = 60.0,
    max_frames: int = MAX_FRAMES,
    title=None,
) -> View:
    """Return the view of ``traj`` played by ``arm``: a :class:`View` (``_repr_html_``: an iframe).

    Parameters
    ----------
    traj : Trajectory
        The motion of the arm's n joints (its :meth:`~planner.Trajectory.at`).
    arm : Arm
        The arm, with its collision geometry (:func:`planner.robots.from_urdf`) or a URDF.
    scene : planner.collision.Scene, optional
        Objects to draw, in the arm's base frame.
    grasp : planner.problems.tasks.Grasp, optional
        The object of a pick-and-place (``problem.task.grasp``): drawn at ``grasp.pick @ S``
        before ``t_pick``, at the hand's pose (the arm's FK of ``traj.at(t)``) times S between
        ``t_pick`` and ``t_place``, at ``grasp.place @ S`` after (S each shape's pose in the
        hand frame; times from the motion's start); a grasped scene object (``from_scene``)
        is not drawn with the scene too. The hand must be at the pick and place poses at those
        times (:func:`planner.view.frames.checked_grasp`).
    certificate : planner.collision.Certificate, optional
        Shows its ``min_clearance`` when ``ok`` (default: the one in ``traj.info``).
    min_clearance : float, optional
        [m] A certified minimum clearance to show instead.
    urdf : str or os.PathLike, optional
        The URDF whose ``<visual>`` meshes are drawn (default: the arm's own URDF).
    visual : bool
        Draw the visual meshes where readable (default); False: the collision shapes.
    fps : float
        Frames per second of motion time (default 60).
    max_frames : int
        At most this many frames (a long motion gets fewer per second).
    title : str, optional
        The page's title (default: the arm's name and the duration).

    Returns
    -------
    View
        ``html`` (the page, ≤ ``MAX_PAGE_BYTES``), ``save(path)``, ``size`` [bytes].

    Raises
    ------
    InvalidInput
        A trajectory of other joints, nothing to draw, a bad option, a grasp that is not the
        trajectory's (its times beyond the duration, the hand elsewhere at them), or a page
        over budget.
    """
    return build(
        traj,
        arm,
        scene=scene,
        grasp=grasp,
        certificate=certificate,
        min_clearance=min_clearance,
        urdf=urdf,
        visual=visual,
        fps=fps,
        max_frames=max_frames,
        title=title,
    )


def write_html(traj, arm, path, **options) -> View:
    """Write the view of ``traj`` (:func:`show`, the same keyword options) to ``path``, atomically.

    Returns the :class:`View`; raises InvalidInput when the file cannot be written.
    """
    view = show(traj, arm, **options)
    view.save(path)
    return view
