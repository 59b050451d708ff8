"""planner: optimization-based motion planning of redundant robot arms."""

from planner import control, export, ik, kinematics, metrics, problems, robots, timing, trajopt, view
from planner.errors import (
    InfeasibleProblem,
    InvalidInput,
    NotConverged,
    PlannerError,
    PlannerWarning,
    ProblemFileError,
    SolverError,
    Unreachable,
)
from planner.planning import plan
from planner.trajectory import Trajectory

__all__ = [
    "PlannerError",
    "InvalidInput",
    "Unreachable",
    "SolverError",
    "ProblemFileError",
    "InfeasibleProblem",
    "NotConverged",
    "PlannerWarning",
    "Trajectory",
    "plan",
    "control",
    "export",
    "ik",
    "kinematics",
    "metrics",
    "problems",
    "robots",
    "timing",
    "trajopt",
    "view",
]
__version__ = "0.1.0"
