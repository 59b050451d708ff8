"""Inverse kinematics: the closed form of the ARMAR arm and a numeric IK for any arm."""

from planner.ik.armar import ArmarIK
from planner.ik.numeric import solve_numeric

__all__ = ["ArmarIK", "solve_numeric"]
