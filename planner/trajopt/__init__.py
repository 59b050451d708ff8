"""Minimum-jerk trajectory optimization and the optimality gap of a trajectory against it.

By a CasADi transcription, active-set QPs and IPOPT; through via points (:class:`Via`).
"""

from planner.trajopt.gap import optimality_gap
from planner.trajopt.gap_collision import collision_gap
from planner.trajopt.min_jerk import min_jerk
from planner.trajopt.via import Via

__all__ = ["Via", "collision_gap", "min_jerk", "optimality_gap"]
