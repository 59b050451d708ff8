"""Minimum-jerk trajectory optimization and the optimality gap of a trajectory against it.

By a CasADi transcription, active-set QPs and IPOPT.
"""

from planner.trajopt.gap import optimality_gap
from planner.trajopt.gap_collision import collision_gap
from planner.trajopt.min_jerk import min_jerk

__all__ = ["collision_gap", "min_jerk", "optimality_gap"]
