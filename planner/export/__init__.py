"""Hand a trajectory to a robot: ROS 2 JointTrajectory (YAML, JSON) and CSV at a rate.

A ros2_control ``joint_trajectory_controller`` draws, between consecutive points that carry
positions, velocities and accelerations, the quintic matching both end states
(:mod:`planner.export.quintic`). :func:`joint_trajectory` puts its points where that quintic
stays within 10⁻⁶ rad of ``traj.at(t)`` at every time, proven per segment from the exact
range of the difference polynomial, with as few points as that needs, or uniformly at a
rate (:func:`points`, :class:`QuinticPoints`). :func:`write` writes ``.yaml`` (as ``ros2
topic pub`` reads it), ``.json`` or ``.csv`` (uniform samples, 1 kHz by default), atomically
(:mod:`planner.export.files`). ``docs/export.md`` shows the commands.

    msg = planner.export.joint_trajectory(traj)            # dict: joint_names, points
    planner.export.write(traj, "motion.yaml")               # the fewest points within 1e-6 rad
    planner.export.write(traj, "motion.csv", rate=1000)     # Franka FCI: 1 kHz samples
"""

from planner.export.files import CSV_RATE, FORMATS, joint_trajectory, write
from planner.export.points import DEFAULT_TOL, QuinticPoints, points
from planner.export.quintic import deviation, normalized_taylor, quintic_taylor

__all__ = [
    "joint_trajectory",
    "write",
    "points",
    "QuinticPoints",
    "deviation",
    "quintic_taylor",
    "normalized_taylor",
    "DEFAULT_TOL",
    "CSV_RATE",
    "FORMATS",
]
