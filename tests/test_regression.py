"""Regression on the shipped suite: every problem runs and meets its file's expectations.

The expectations: convergence, limit violations, optimality gap within its tolerance. And the check
catches degraded controllers.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from conftest import load_shipped

import planner as pl
from planner.problems import Controller

NAMES = pl.problems.shipped()
_RESULTS: dict = {}


def result(name, *, full=False):
    """The problem's run; one with a [scene] without its optimum and gaps unless ``full``.

    Among obstacles the collision-free optimum and each row's gap are an SQP solve each (seconds):
    the default suite checks the rollouts, :func:`test_obstacle_problem_with_its_optimum_and_gaps`
    (slow) the rest.
    """
    if (name, full) not in _RESULTS:
        problem = load_shipped(name)
        fast = problem.scene is not None and problem.task is None and not full
        _RESULTS[name, full] = pl.problems.run(problem, baseline=not fast, gaps=not fast)
    return _RESULTS[name, full]


@pytest.mark.parametrize("name", NAMES)
def test_shipped_problem_meets_its_expectations(name):
    res = result(name)
    assert res.failures == [], "\n".join(res.failures)
    p = res.problem
    for row, exp in p.expect.items():
        assert row in res.rows, f"{name}: expectation for {row!r}, which did not run"
        assert exp, f"{name}/{row}: empty expectation"
    for row in res.rows.values():
        # independent of the controller: the hand really is where FK says, within the limits
        # up to the closed-form saturation (margin ≥ 0) and the optimizer's tolerance (the
        # optimum's cubic is bounded between its knots too)
        np.testing.assert_allclose(row.traj.x, p.arm.fk_batch(row.traj.q)[:, :3, 3], atol=1e-9)
        assert row.metrics["limit_margin"] >= -1e-6, f"{name}/{row.name} leaves the joint limits"


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_obstacle_problem_with_its_optimum_and_gaps(name):
    """Among obstacles: the expectations hold with the optimum and the gaps, every free row has a gap.

    A row without one (in contact, or its optimum not found) is listed with the reason.
    """
    problem = load_shipped(name)
    if problem.scene is None or problem.task is not None:
        pytest.skip(
            "not a reach among obstacles: test_shipped_problem_meets_its_expectations runs it in full"
        )
    res = result(name, full=True)
    assert res.failures == [], "\n".join(res.failures)
    assert "optimal" in res.rows or "optimal" in res.skipped
    for row in res.rows.values():
        gap = row.metrics["gap"]
        assert (gap is not None and gap > -1e-3) or f"gap of {row.name}" in res.skipped, row.name
        if row.name == "optimal":
            # seeded with itself it moves little: the clearance floor min(c, d(seed) − 0.5 mm)
            # relaxes by 0.5 mm where the seed is nearer than c (measured 0.0, 0.007, 0.017)
            assert abs(gap) < 0.05


@pytest.mark.parametrize("name", NAMES)
def test_expectations_are_justified_in_the_file(name):
    """Every [expect.<row>] block carries a comment saying how its numbers were measured."""
    text = open(load_shipped(name).path, encoding="utf-8").read()
    blocks = re.split(r"^(?=\[)", text, flags=re.M)
    expect = [b for b in blocks if b.startswith("[expect.")]
    assert expect, f"{name} has no expectations"
    for block in expect:
        assert re.search(r"#.*measured", block), (
            f"{name}: {block.splitlines()[0]} says not how it was measured"
        )


def _degraded(problem, row, **changes):
    """The problem with controller ``row`` replaced by a degraded one under the same name.

    So the file's expectations for ``row`` apply to it.
    """
    ctrl = next(c for c in problem.controllers if c.name == row)
    mode = changes.pop("mode", ctrl.mode)
    bad = Controller(row, ctrl.kind, mode, {**ctrl.options, **changes})
    return dataclasses.replace(problem, controllers=[bad])


def test_unmodulated_weights_are_caught():
    """hybrid-jla without eq. 12 (fixed hybrid weights) runs into the joint limits behind the neck.

    The expectations of hybrid-jla fail.
    """
    problem = pl.problems.load("hoap2_behind_neck")
    exp = problem.expect["hybrid-jla"]
    assert exp["limit_violation"] is False
    res = pl.problems.run(_degraded(problem, "hybrid-jla", mode="hybrid"), baseline=False)
    assert any("hybrid-jla: limit_violation is True" in f for f in res.failures), res.failures
    assert any("hybrid-jla: optimality gap" in f for f in res.failures), res.failures


def test_wrong_beta_is_caught():
    """β ten times too large (0.3 instead of 0.03 per step) makes the central reach fast and jerky.

    Its optimality gap leaves the file's tolerance.
    """
    problem = pl.problems.load("hoap2_central_reach")
    res = pl.problems.run(_degraded(problem, "hybrid-jla", beta=0.3), baseline=False)
    assert any("hybrid-jla: optimality gap" in f for f in res.failures), res.failures


def test_unmodulated_weights_are_caught_by_the_smooth_gap():
    """The same degradation of the go = "smooth" row: 10 limit hits behind the neck.

    And its gap (measured 2.9e4 against the file's 26.5 ± 2.7) leaves the tolerance.
    """
    problem = pl.problems.load("hoap2_behind_neck")
    res = pl.problems.run(_degraded(problem, "hybrid-jla-smooth", mode="hybrid"), baseline=False)
    assert any("hybrid-jla-smooth: limit_violation is True" in f for f in res.failures), res.failures
    assert any("hybrid-jla-smooth: optimality gap" in f for f in res.failures), res.failures


@pytest.mark.parametrize("beta", [0.3, 0.06, 0.015])
def test_wrong_beta_is_caught_by_the_smooth_gap(beta):
    """The go = "smooth" row with β ten times too large, and even only twice too large or too small.

    Ten times (0.3: measured gap 2.1e5, and a limit hit), twice (0.06: 138; 0.015: 60) against the
    file's 27.9 ± 2.8: without the onset impulse, the gap sees the motion itself.
    """
    problem = pl.problems.load("hoap2_central_reach")
    res = pl.problems.run(_degraded(problem, "hybrid-jla-smooth", beta=beta), baseline=False)
    assert any("hybrid-jla-smooth: optimality gap" in f for f in res.failures), res.failures


def test_the_check_passes_the_undegraded_controller():
    """The counterpart of the tests above: the file's own controllers meet the expectations.

    The same runs with the file's own controllers meet the expectations (so the failures above come
    from the degradation).
    """
    for name in ("hoap2_behind_neck", "hoap2_central_reach"):
        res = result(name)
        assert not [f for f in res.failures if "/hybrid-jla:" in f or "/hybrid-jla-smooth:" in f]
        assert "hybrid-jla-smooth" in res.problem.expect
