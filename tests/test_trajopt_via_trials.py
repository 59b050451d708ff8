"""The free-time search's trial solves stop at the warm solver's iteration limit (nlp._TRIAL).

The truth is the same problem solved with the limit lifted: the same motion, cost and via
times, the trial that then proved infeasibility in more iterations now stopped at the limit.
"""

from __future__ import annotations

import weakref

import numpy as np
import pytest

import planner.trajopt.nlp as nlp
from planner.trajopt import min_jerk
from tests.test_problems_pick_variants import load, panda_variant, verify

#: A held-out pick-and-place variant whose search meets an infeasible trial (152 iterations).
VARIANT = {"durations": (3.0, 5.0, 2.5)}


def _solve(problem, monkeypatch) -> tuple[object, list[dict]]:
    """min_jerk on the problem's task, and every IPOPT solve's (warm, status, iterations)."""
    solves: list[dict] = []
    solve = nlp.HandNLP.solve

    def recorded(self, *args, multipliers=None, **kwargs):
        try:
            return solve(self, *args, multipliers=multipliers, **kwargs)
        finally:
            stats = (self.solver if multipliers is None else self._warm()).stats()
            status, iterations = stats["return_status"], stats["iter_count"]
            solves.append({"warm": multipliers is not None, "status": status, "iterations": iterations})

    monkeypatch.setattr(nlp.HandNLP, "solve", recorded)
    task = problem.task
    traj = min_jerk(
        problem.arm,
        problem.q0,
        target=task.target,
        duration=task.duration,
        knots=task.knots,
        cost=problem.optimizer["cost"],
        via=list(task.via),
        dt=problem.dt,
    )
    monkeypatch.setattr(nlp.HandNLP, "solve", solve)
    return traj, solves


def test_a_trial_over_the_limit_counts_as_failed_and_leaves_the_answer(tmp_path, monkeypatch):
    problem = load(panda_variant(tmp_path, **VARIANT))
    limit = nlp._TRIAL["ipopt.max_iter"]
    capped, solves = _solve(problem, monkeypatch)
    verify(problem, capped)
    warm = [s for s in solves if s["warm"]]
    assert warm and all(s["iterations"] <= limit for s in warm)
    assert any(s["status"] == "Maximum_Iterations_Exceeded" for s in warm)

    monkeypatch.setattr(nlp, "_TRIAL", {})
    monkeypatch.setattr(nlp, "_CACHE", weakref.WeakKeyDictionary())  # the NLPs built without the limit
    free, unlimited = _solve(problem, monkeypatch)
    verify(problem, free)
    over = [s for s in unlimited if s["warm"] and s["iterations"] > limit]
    assert over and all(s["status"] == "Infeasible_Problem_Detected" for s in over)
    assert len(unlimited) == len(solves)  # the same search: each capped trial failed there too
    assert capped.info["cost"] == pytest.approx(free.info["cost"], rel=1e-12)
    times = [[r["t"] for r in traj.info["via"]] for traj in (capped, free)]
    np.testing.assert_allclose(*times, atol=1e-12)
    np.testing.assert_allclose(capped.q, free.q, atol=1e-12)
