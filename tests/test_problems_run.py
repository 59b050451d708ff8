"""Running problems: rows, metrics against independent recomputation, the expectation
check, and the progress count."""

from __future__ import annotations

import numpy as np
import pytest

import planner as pl
from planner.problems import ProblemResult, Row, check


def test_rows_follow_the_file_and_metrics_match_the_trajectories():
    p = pl.problems.load("hoap2_target_switch")
    res = pl.problems.run(p, baseline=False, gaps=False)
    assert list(res.rows) == [c.name for c in p.controllers]
    goal = p.switches[-1][1]
    for row in res.rows.values():
        x = p.arm.fk_batch(row.traj.q)[:, :3, 3]  # hand from FK, not from the controller
        L = np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1))
        assert row.metrics["straightness"] == pytest.approx(L / np.linalg.norm(x[-1] - x[0]), rel=1e-9)
        assert row.metrics["final_error"] == pytest.approx(np.linalg.norm(x[-1] - goal), abs=1e-12)
        assert row.metrics["converged"] == bool(np.linalg.norm(x[-1] - goal) <= 1e-3)
        margin = np.min(np.minimum(row.traj.q - p.arm.lower, p.arm.upper - row.traj.q))
        assert row.metrics["limit_margin"] == pytest.approx(margin, abs=1e-15)
        inside = np.linalg.norm(x - goal, axis=1) <= 1e-3
        first = int(np.flatnonzero(~inside)[-1]) + 1
        assert row.metrics["time"] == pytest.approx(row.traj.t[first] - row.traj.t[0])


def test_progress_count_matches_work_units():
    p = pl.problems.load("hoap2_behind_neck")
    calls = []
    pl.problems.run(p, controllers=["joint", "hybrid"], baseline=False, gaps=False, progress=calls.append)
    assert calls == ["joint", "hybrid"]
    assert pl.problems.work_units(p, ["joint", "hybrid"], baseline=False, gaps=False) == 2
    assert pl.problems.work_units(p) == 2 * (len(p.controllers) + 2)


def _result(metrics: dict, expect: dict) -> ProblemResult:
    p = pl.problems.load("hoap2_central_reach")
    p.expect = {"hybrid-jla": expect}
    traj = pl.Trajectory([0.0, 1.0], [[0.0] * 4, [0.0] * 4])
    return ProblemResult(p, {"hybrid-jla": Row("hybrid-jla", "vite", traj, metrics)})


BASE = {"converged": True, "limit_violation": False, "gap": 1.0, "straightness": 1.05, "time": 1.4}


@pytest.mark.parametrize(
    ("metrics", "expect", "phrase"),
    [
        ({"converged": False}, {"converged": True}, "converged is False, expected True"),
        ({"limit_violation": True}, {"limit_violation": False}, "limit_violation is True"),
        ({"gap": 1.31}, {"gap": 1.0, "gap_tol": 0.3}, "optimality gap 1.31, expected 1 ± 0.3"),
        ({"gap": 0.69}, {"gap": 1.0, "gap_tol": 0.3}, "optimality gap 0.69"),
        ({"gap": None}, {"gap": 1.0, "gap_tol": 0.3}, "optimality gap none"),
        ({"straightness": 1.2}, {"straightness_max": 1.1}, "straightness 1.2, expected ≤ 1.1"),
        ({"time": None}, {"time_max": 2.0}, "time to converge None"),
    ],
)
def test_check_reports_each_unmet_expectation(metrics, expect, phrase):
    res = _result({**BASE, **metrics}, expect)
    failures = check(res)
    assert len(failures) == 1 and "hoap2_central_reach/hybrid-jla: " in failures[0] and phrase in failures[0]
    assert check(_result(BASE, expect)) == []  # the same expectation, met
