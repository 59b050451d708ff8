"""The arm's joint frames along a motion, precomputed for the viewer: the page only sets matrices.

At F frame times t_f spread uniformly over [t_0, t_{N−1}] (``fps`` a second, at most
:data:`MAX_FRAMES`), the pose of every joint frame j = 1 … n of the arm,

    T_j(q) = Π_{i ≤ j} M_i · Rot(u_i, q_i),   q = traj.at(t_f),

from the arm's Pinocchio model (``data.oMi``; frame 0, the base, is the identity). A body of
:class:`~planner.collision.bodies.ArmGeometry` on joint j is drawn at T_j times its own pose.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from planner._checks import as_pose, check_count, check_instance, check_number, check_positive
from planner.errors import InvalidInput
from planner.robots.arm import Arm
from planner.trajectory import Trajectory

__all__ = [
    "GRASP_ANGLE_TOL",
    "GRASP_POSITION_TOL",
    "MAX_FPS",
    "MAX_FRAMES",
    "MotionFrames",
    "checked_grasp",
    "held_frames",
    "motion_frames",
]

#: Most frames of one page (60 frames a second for 100 s): 7 joints × 12 numbers × 4 bytes each.
MAX_FRAMES = 6_000
#: [frames/s] Most frames a second.
MAX_FPS = 240.0
#: [m] Farthest the motion's hand may be from the grasp's pick (place) pose at t_pick (t_place):
#: the object is then drawn at most this far off where the hand takes (leaves) it.
GRASP_POSITION_TOL = 1e-3
#: [rad] The same for the hand's orientation (the rotation angle between the two poses).
GRASP_ANGLE_TOL = 1e-2


@dataclass(frozen=True, eq=False)
class MotionFrames:
    """Joint frame poses at the frame times.

    Attributes
    ----------
    times : ndarray (F,)
        Frame times [s], t_0 … t_{N−1}.
    poses : ndarray (F, n + 1, 4, 4)
        T_j at each time [m], j = 0 (the base, identity) … n.
    """

    times: np.ndarray
    poses: np.ndarray


def frame_times(traj: Trajectory, fps: float, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Return F = min(⌈duration · fps⌉ + 1, max_frames) times spread uniformly over the motion [s].

    One time for a motion of zero duration.
    """
    fps = check_positive(fps, "fps [frames/s]", max=MAX_FPS)
    max_frames = check_count(max_frames, "max_frames", min=2, cap=MAX_FRAMES)
    if traj.duration == 0.0:
        return traj.t[:1].copy()
    count = int(min(np.ceil(traj.duration * fps) + 1, max_frames))
    times = np.linspace(float(traj.t[0]), float(traj.t[-1]), count)
    times[-1] = traj.t[-1]
    return times


def motion_frames(
    traj: Trajectory, arm: Arm, *, fps: float = 60.0, max_frames: int = MAX_FRAMES
) -> MotionFrames:
    """Return the joint frame poses of ``arm`` along ``traj``.

    Parameters
    ----------
    traj : Trajectory
        The motion of the arm's n joints.
    arm : Arm
        The arm it moves.
    fps : float
        Frames per second of the motion's time, in (0, :data:`MAX_FPS`].
    max_frames : int
        At most this many frames (2 … :data:`MAX_FRAMES`); a long motion gets fewer a second.

    Raises
    ------
    InvalidInput
        The trajectory's joints are not the arm's, bad fps or max_frames.
    """
    import pinocchio as pin

    if traj.n != arm.n:
        raise InvalidInput(f"traj: expected a trajectory of the arm's {arm.n} joints, got {traj.n}")
    times = frame_times(traj, fps, max_frames)
    Q = traj.at(times)[0]
    model = arm.model
    data = model.createData()
    poses = np.empty((times.shape[0], arm.n + 1, 4, 4))
    for f, q in enumerate(Q):
        pin.forwardKinematics(model, data, q)
        for j in range(arm.n + 1):
            poses[f, j] = data.oMi[j].homogeneous
    return MotionFrames(times, poses)


def _apart(A: np.ndarray, B: np.ndarray) -> tuple[float, float]:
    """Return the distance [m] and the rotation angle [rad] between two poses."""
    cos = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1.0) / 2.0
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), float(np.arccos(np.clip(cos, -1.0, 1.0)))


def checked_grasp(grasp, traj: Trajectory, arm: Arm):
    """Return ``grasp`` checked against the motion: its poses, its times, the hand at both.

    Parameters
    ----------
    grasp : planner.problems.tasks.Grasp
        Its ``shapes`` (hand frame), ``pick`` and ``place`` hand poses (4, 4) [m] and times
        ``t_pick`` ≤ ``t_place`` [s] from the motion's start t_0.
    traj, arm : Trajectory, Arm
        The motion that carries it.

    Returns
    -------
    Grasp
        The same, its poses as float arrays and its times as floats.

    Raises
    ------
    InvalidInput
        Not a Grasp, no shapes, a pose that is not rigid, times out of order or beyond the
        motion's duration, or the hand at t_pick (t_place) farther from the pick (place) pose
        than :data:`GRASP_POSITION_TOL` / :data:`GRASP_ANGLE_TOL` (not this motion's grasp).
    """
    from planner.collision.shapes import Shape
    from planner.problems.tasks import Grasp

    check_instance(grasp, "grasp", Grasp, "a planner.problems.tasks.Grasp or None")
    shapes = grasp.shapes
    if not isinstance(shapes, tuple) or not shapes or not all(isinstance(s, Shape) for s in shapes):
        raise InvalidInput("grasp.shapes: expected a tuple of one or more planner.collision.Shape")
    pick, place = as_pose(grasp.pick, "grasp.pick"), as_pose(grasp.place, "grasp.place")
    t_pick = check_number(grasp.t_pick, "grasp.t_pick [s]", min=0.0)
    t_place = check_number(grasp.t_place, "grasp.t_place [s]", min=t_pick)
    if t_place > traj.duration * (1.0 + 1e-12):
        raise InvalidInput(
            f"grasp: t_place = {t_place:g} s is beyond the trajectory's duration {traj.duration:g} s "
            "(the task's times are not this trajectory's)"
        )
    hands = arm.fk_batch(traj.at(float(traj.t[0]) + np.array([t_pick, t_place]))[0])
    for what, when, want, hand in (("pick", t_pick, pick, hands[0]), ("place", t_place, place, hands[1])):
        distance, angle = _apart(hand, want)
        if distance > GRASP_POSITION_TOL or angle > GRASP_ANGLE_TOL:
            raise InvalidInput(
                f"grasp: the hand at t_{what} = {when:g} s is {1e3 * distance:.3g} mm and "
                f"{np.degrees(angle):.3g} deg from the {what} pose (at most {1e3 * GRASP_POSITION_TOL:g} mm "
                f"and {np.degrees(GRASP_ANGLE_TOL):.3g} deg): the grasp is not this trajectory's"
            )
    return dataclasses.replace(grasp, pick=pick, place=place, t_pick=t_pick, t_place=t_place)


def held_frames(motion: MotionFrames, arm: Arm, grasp, t0: float) -> np.ndarray:
    """Return the pose H(t_f) (F, 4, 4) [m] of the frame carrying the grasped object (module docstring).

    ``motion``: the arm's joint frames at the frame times t_f; ``grasp``: a
    :func:`checked_grasp`; ``t0``: the motion's start [s] (the grasp's times count from it).
    Between the grasp and the release, H is the last joint's frame times the tip placement.
    """
    since = motion.times - t0
    held = np.empty((since.shape[0], 4, 4))
    held[since < grasp.t_pick] = grasp.pick
    held[since > grasp.t_place] = grasp.place
    carried = (since >= grasp.t_pick) & (since <= grasp.t_place)
    held[carried] = motion.poses[carried, arm.n] @ np.asarray(arm.tip_placement, dtype=float)
    return held
