"""The metrics and the optimality gap import no cycle: both measure with planner._jerk.

The gap never imports planner.metrics, and planner.metrics reaches the gap only through its PEP 562
alias (on first use).
"""

import ast
import os

import planner
from planner import _jerk, metrics
from planner.trajopt import gap

ROOT = os.path.dirname(planner.__file__)


def _imports(path: str, *, top_level_only: bool) -> set[str]:
    tree = ast.parse(open(path, encoding="utf-8").read())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
    return out


def test_the_gap_never_imports_metrics():
    used = _imports(os.path.join(ROOT, "trajopt", "gap.py"), top_level_only=False)
    assert "planner._jerk" in used
    assert not any(m == "planner.metrics" or m.startswith("planner.metrics.") for m in used), used


def test_metrics_imports_no_trajopt_at_module_level():
    used = _imports(os.path.join(ROOT, "metrics.py"), top_level_only=True)
    assert "planner._jerk" in used
    assert not any(m.startswith("planner.trajopt") for m in used), used


def test_the_public_names_are_the_same_functions():
    assert metrics.optimality_gap is gap.optimality_gap is planner.trajopt.optimality_gap
    assert metrics.squared_jerk is _jerk.squared_jerk is gap.squared_jerk
    assert "optimality_gap" in dir(metrics)


# -- layers: the trajectory and its polynomial sit below the optimizers and the timing ------------
_ABOVE_TRAJECTORY = (
    "planner.trajopt",
    "planner.timing",
    "planner.control",
    "planner.collision",
    "planner.ik",
)


def test_the_trajectory_layer_imports_nothing_above_it():
    """planner.trajectory and planner.polynomial import no trajopt, timing, control, collision, ik.

    At any level (module or inside functions): the optimizer's exact cubic reaches the trajectory
    as planner.polynomial.KnotStates, which trajopt's Solution extends.
    """
    for name in ("trajectory.py", "polynomial.py"):
        used = _imports(os.path.join(ROOT, name), top_level_only=False)
        above = sorted(m for m in used if m.startswith(_ABOVE_TRAJECTORY))
        assert not above, (name, above)
    used = _imports(os.path.join(ROOT, "polynomial.py"), top_level_only=False)
    assert {m for m in used if m.startswith("planner")} <= {"planner._checks", "planner.errors"}, used


def test_the_solution_is_the_trajectory_layers_knot_states():
    from planner.polynomial import KnotStates
    from planner.trajopt.transcription import Solution

    assert issubclass(Solution, KnotStates)


def test_the_collision_layer_imports_nothing_above_it():
    """planner.collision (its certificate included) calls no ik, control, trajopt or timing."""
    folder = os.path.join(ROOT, "collision")
    for name in sorted(os.listdir(folder)):
        if name.endswith(".py"):
            used = _imports(os.path.join(folder, name), top_level_only=False)
            above = sorted(
                m
                for m in used
                if m.startswith(("planner.ik", "planner.control", "planner.trajopt", "planner.timing"))
            )
            assert not above, (name, above)
