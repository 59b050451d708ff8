"""planner: optimization-based motion planning of redundant robot arms.

The subpackages and :func:`plan` / :class:`Trajectory` are imported at first use (PEP 562
module ``__getattr__``), so ``import planner`` costs only the error classes: the command
line installs its signal handlers before Pinocchio, CasADi and the compiled kernels load.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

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

if TYPE_CHECKING:
    from planner import control, export, ik, kinematics, metrics, problems, robots, timing, trajopt, view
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

# The public names that are not subpackages: (module, attribute), imported at first use.
_ATTRIBUTES = {"Trajectory": ("planner.trajectory", "Trajectory"), "plan": ("planner.planning", "plan")}


def __getattr__(name: str) -> Any:
    """Import a public name of the package (a subpackage, plan, Trajectory) at its first use."""
    if name in _ATTRIBUTES:
        module, attribute = _ATTRIBUTES[name]
        value = getattr(importlib.import_module(module), attribute)
    elif name in __all__:
        value = importlib.import_module(f"planner.{name}")
    else:
        raise AttributeError(f"module 'planner' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
