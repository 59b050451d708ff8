"""Inverse kinematics: the closed form of the ARMAR arm and a numeric IK for any arm."""

from planner.ik.numeric import solve_numeric

__all__ = ["solve_numeric"]
