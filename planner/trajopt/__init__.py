"""Minimum-jerk trajectory optimization (CasADi transcription, active-set QPs and IPOPT) and the
optimality gap of a trajectory against it."""

from planner.trajopt.gap import optimality_gap
from planner.trajopt.min_jerk import min_jerk

__all__ = ["min_jerk", "optimality_gap"]
