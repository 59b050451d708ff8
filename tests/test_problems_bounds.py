"""The segments' lower bounds at the velocity limits (planner/problems/bounds.py) and the error using them.

The truths: each bound's chain reproduces its via poses by forward kinematics and lies within
the joint limits; τ recomputed at its configurations is the bound plus its allowance; and the
bound is at most the least τ over an independent, denser sampling of the IK solution sets
(the Panda's closed form at 301 values of q7 over each interval of each branch,
``solve_batch``), and within the allowance (plus 0.01 s) of it. The error of ``optimal``
states the bound it computed, checked against those configurations.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner as pl
from planner.ik import analytic
from planner.problems.bounds import segment_bounds
from planner.problems.tasks import optimal
from tests.test_problems_pick_variants import load, panda_variant


def _tau(chain: np.ndarray, v_max: np.ndarray) -> float:
    return float(np.sum(np.max(np.abs(np.diff(chain, axis=0)) / v_max, axis=1)))


def _dense(ik, T, count=301) -> np.ndarray:
    """Every branch's solutions of pose T at ``count`` values of q7 over each of its intervals."""
    out = []
    for b in range(8):
        for lo, hi in ik.intervals(T, branch=b):
            q7 = np.linspace(lo, hi, count)
            Q, ok = ik.solve_batch(np.repeat(T[None], count, axis=0), q7)
            out.append(Q[ok[:, b], b])
    return np.concatenate(out)


def _least(sets, v_max) -> float:
    """The least τ over one configuration per set (dynamic programming, written out)."""
    cost = np.zeros(len(sets[0]))
    for A, B in zip(sets[:-1], sets[1:], strict=True):
        D = np.max(np.abs(A[:, None, :] - B[None, :, :]) / v_max, axis=2)
        cost = np.min(cost[:, None] + D, axis=0)
    return float(np.min(cost))


def _check(problem, bounds) -> None:
    arm, task = problem.arm, problem.task
    ik = analytic(arm)
    poses = [v.value for v in task.via] + [task.target]
    stops = [0.0] + [v.t for v in task.via if v.t is not None] + [task.duration]
    assert [b.index for b in bounds] == list(range(1, len(stops)))
    first = 0
    for b, (t0, t1) in zip(bounds, zip(stops[:-1], stops[1:], strict=True), strict=True):
        assert (b.start, b.end) == (t0, t1) and b.duration == pytest.approx(t1 - t0)
        last = next(k for k in range(first, len(poses)) if k == len(poses) - 1 or task.via[k].t == t1)
        mine = poses[first : last + 1]  # the segment's poses after its first configuration
        assert len(b.configurations) == len(mine) + 1
        if first == 0:
            np.testing.assert_array_equal(b.configurations[0], problem.q0)
        for q, T in zip(b.configurations[1:], mine, strict=True):
            H = arm.fk(q)
            assert np.linalg.norm(H[:3, 3] - T[:3, 3]) < 1e-9 and np.linalg.norm(H[:3, :3] - T[:3, :3]) < 1e-9
            assert arm.within_limits(q, tol=0.0)
        if first > 0:
            H = arm.fk(b.configurations[0])
            assert np.linalg.norm(H[:3, 3] - poses[first - 1][:3, 3]) < 1e-9
        assert b.allowance >= 0.0
        assert _tau(b.configurations, arm.v_max) == pytest.approx(b.bound + b.allowance, abs=1e-12)
        sets = ([problem.q0[None]] if first == 0 else [_dense(ik, poses[first - 1])]) + [
            _dense(ik, T) for T in mine
        ]
        least = _least(sets, arm.v_max)
        assert b.bound <= least + 1e-12
        assert least - b.bound <= b.allowance + 0.01
        first = last + 1


def test_the_shipped_pick_and_place_bounds(tmp_path):
    """Reach, transfer, depart of the shipped durations: bounds below 4, 4 and 2 s, each checked."""
    problem = load(panda_variant(tmp_path))
    bounds = segment_bounds(problem, problem.task)
    _check(problem, bounds)
    assert all(b.bound < b.duration for b in bounds)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    approach=st.sampled_from([0.02, 0.06, 0.12]),
    turn=st.sampled_from([-30.0, -10.0, 15.0, 30.0]),
    lift=st.sampled_from([-0.05, 0.0, 0.05]),
)
def test_variant_bounds(tmp_path, approach, turn, lift):
    problem = load(panda_variant(tmp_path, approach=approach, retreat=approach, turn=turn, lift=lift))
    _check(problem, segment_bounds(problem, problem.task))


def _failing(monkeypatch):
    import planner.trajopt as trajopt

    def infeasible(*args, knots, **kwargs):
        raise pl.errors.InfeasibleProblem("no", status="Infeasible_Problem_Detected", solver="ipopt")

    monkeypatch.setattr(trajopt, "min_jerk", infeasible)


def test_a_reach_too_short_says_how_long_it_must_be(tmp_path, monkeypatch):
    """A 0.5 s reach: the error names segment 1 and its bound (the chain's τ less the allowance)."""
    problem = load(panda_variant(tmp_path, durations=(0.5, 4.0, 2.0)))
    _failing(monkeypatch)
    with pytest.raises(pl.errors.InfeasibleProblem, match="lengthen pick_place.durations") as info:
        optimal(problem, problem.task)
    message = str(info.value)
    found = re.search(
        r"segment 1 \(0–0.5 s\) needs ≥ ([0-9.]+) s at the arm's velocity limits \(given 0.5 s\)", message
    )
    assert found, message
    assert "segment 2" not in message and "segment 3" not in message and "optimizer.knots" not in message
    bound = segment_bounds(problem, problem.task)[0]
    assert float(found.group(1)) == pytest.approx(bound.bound, rel=5e-3)  # printed to 3 digits
    assert _tau(bound.configurations, problem.arm.v_max) - bound.allowance > 0.5
    _check(problem, segment_bounds(problem, problem.task))


def test_durations_not_shown_too_short_say_so(tmp_path, monkeypatch):
    """The shipped durations: the error gives each bound within its duration, the grid, and the fields."""
    problem = load(panda_variant(tmp_path))
    _failing(monkeypatch)
    with pytest.raises(pl.errors.InfeasibleProblem) as info:
        optimal(problem, problem.task)
    message = str(info.value)
    assert "the durations are not shown too short at the arm's velocity limits" in message
    K = 4 * problem.task.knots - 3
    assert f"{K} knots {problem.task.duration / (K - 1):.3g} s apart" in message
    for b in segment_bounds(problem, problem.task):
        assert f"segment {b.index} ≥ {b.bound:.3g} s of {b.duration:g} s" in message
    assert "lengthen pick_place.durations" in message and "raise optimizer.knots" in message


#: The held-out variant whose reach (1.5 s) is 1.29 s at v_max through its IK configurations.
TIGHT = {"approach": 0.092, "retreat": 0.119, "durations": (1.5, 4.5, 5.0), "turn": -16.5, "lift": 0.019}


def test_a_tight_segment_takes_a_finer_grid(tmp_path, monkeypatch):
    """The first grid failing, the grids with two knot spacings within the least slack go first.

    The slack is each segment's duration less its bound's chain τ (recomputed here). The tight
    reach: no planned grid fits, the finer one is tried second, the other planned ones after
    it. The shipped durations leave enough on the planned grids (their order kept), and a
    reach too short gets no finer grid (the planned order).
    """
    import planner.trajopt as trajopt

    tried: list[int] = []

    def infeasible(*args, knots, **kwargs):
        tried.append(knots)
        raise pl.errors.InfeasibleProblem("no", status="Infeasible_Problem_Detected", solver="ipopt")

    monkeypatch.setattr(trajopt, "min_jerk", infeasible)
    for variant, extra in ((TIGHT, 1), ({}, 0), ({"durations": (0.5, 4.0, 2.0)}, 0)):
        problem = load(panda_variant(tmp_path, **variant))
        tried.clear()
        with pytest.raises(pl.errors.InfeasibleProblem):
            optimal(problem, problem.task)
        K, T = problem.task.knots, problem.task.duration
        planned = [K, 2 * K - 1, 4 * K - 3]
        assert len(tried) == 3 + extra
        slack = min(
            b.duration - _tau(b.configurations, problem.arm.v_max)
            for b in segment_bounds(problem, problem.task)
        )
        if extra:
            assert tried == [K, 2 * planned[-1] - 1, *planned[1:]]
            assert 2 * T / (tried[1] - 1) <= slack < 2 * T / (planned[-1] - 1)
        else:
            assert tried == planned
            assert slack <= 0 or 2 * T / (planned[-1] - 1) <= slack


@pytest.mark.slow
def test_the_tight_variant_solves_on_the_finer_grid(tmp_path):
    """The reach of 1.5 s: infeasible on 23 knots, solved (verified) on 177 (≈ 1 min; 45 and 89 not tried)."""
    from tests.test_problems_pick_variants import verify

    problem = load(panda_variant(tmp_path, **TIGHT))
    traj = optimal(problem, problem.task)
    assert traj.info["knots_tried"] == [23, 177]
    verify(problem, traj)
