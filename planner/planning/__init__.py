"""Collision-free minimum-jerk planning: ``plan`` and its stages, one module each.

:mod:`~planner.planning.goals` (goal configurations), :mod:`~planner.planning.segments` (proven
segments), :mod:`~planner.planning.seed` (RRT-Connect and shortcuts),
:mod:`~planner.planning.polyline` (a polyline as a motion), :mod:`~planner.planning.optimize`
(the clearance-constrained minimum jerk), :mod:`~planner.planning.timing` (the duration),
:mod:`~planner.planning.stops` (legs between via points with a stop, joined) and
:mod:`~planner.planning.pipeline` (``plan``, which runs them and certifies the result).
"""

from planner.planning.pipeline import plan

__all__ = ["plan"]
