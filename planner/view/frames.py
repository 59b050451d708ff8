"""The arm's joint frames along a motion, precomputed for the viewer: the page only sets matrices.

At F frame times t_f spread uniformly over [t_0, t_{N−1}] (``fps`` a second, at most
:data:`MAX_FRAMES`), the pose of every joint frame j = 1 … n of the arm,

    T_j(q) = Π_{i ≤ j} M_i · Rot(u_i, q_i),   q = traj.at(t_f),

from the arm's Pinocchio model (``data.oMi``; frame 0, the base, is the identity). A body of
:class:`~planner.collision.bodies.ArmGeometry` on joint j is drawn at T_j times its own pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner._checks import check_count, check_positive
from planner.errors import InvalidInput
from planner.robots.arm import Arm
from planner.trajectory import Trajectory

__all__ = ["MotionFrames", "motion_frames", "MAX_FRAMES", "MAX_FPS"]

#: Most frames of one page (60 frames a second for 100 s): 7 joints × 12 numbers × 4 bytes each.
MAX_FRAMES = 6_000
#: [frames/s] Most frames a second.
MAX_FPS = 240.0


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
