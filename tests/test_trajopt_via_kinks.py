"""The free-time search at a stop's kinks and within its budget (planner.trajopt.via.search).

A stop's cost V(s) has a kink at every knot (its acceleration row's derivative in s is the
interval's jerk); the search holds a time falling toward a knot from both sides on it and
proves the kink minimum by the one-sided derivatives. Truths here: a function of known
minimizer with a kink of known one-sided slopes, and the motion's cost at given times around
the answer (each free time moved to either side must not lower it).

Before (main at 14faace), measured with via_edge.joint_case(name, seed, 0.05, stop=True,
times="free"), the three arms, seeds 0–3: 11 of 12 NotConverged after 200 QP solves (the 12th
in 141); after, all 12 in 14–25 solves.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_trajopt_via_edge import verified
from via_edge import joint_case

import planner as pl
from planner.errors import NotConverged
from planner.trajopt import Via, min_jerk
from planner.trajopt.via import budget, locate, on_knot, search

N, KNOT = 20, 7  # 20 intervals, the kink at knot 7 (s = 0.35)


def _kinked(a0: float, c0: float, b: float, *, a1: float = 3.0, c1: float = 0.7):
    """V(s) = a0/2 (s0 − c0)² + b |s0 − 7/20| + a1/2 (s1 − c1)², its gradient one-sided as locate puts s0."""

    def value(s):
        side = 1.0 if locate(float(s[0]), N)[0] >= KNOT else -1.0
        V = 0.5 * a0 * (s[0] - c0) ** 2 + b * abs(s[0] - KNOT / N) + 0.5 * a1 * (s[1] - c1) ** 2
        return V, np.array([a0 * (s[0] - c0) + b * side, a1 * (s[1] - c1)])

    return value


@settings(max_examples=30, deadline=None)
@given(c0=st.floats(0.2, 0.5), a0=st.floats(1.0, 30.0), b=st.floats(0.0, 2.0), start=st.floats(0.05, 0.6))
def test_the_search_ends_at_the_minimizer_of_a_kinked_cost(c0, a0, b, start):
    """The minimizer: the knot when |a0 (7/20 − c0)| ≤ b (a kink minimum), else c0 ∓ b / a0."""
    knot = KNOT / N
    if abs(a0 * (knot - c0)) <= b:
        truth = knot
    else:
        truth = c0 - b / a0 if c0 > knot else c0 + b / a0
    s, solves = search(
        _kinked(a0, c0, b),
        np.array([start, 0.8]),
        np.ones(2, bool),
        xtol=1e-10,
        kinks=np.array([True, False]),
        intervals=N,
    )
    assert solves <= budget(2, 1e-10)
    assert s[1] == pytest.approx(0.7, abs=1e-7)
    if truth == knot and abs(abs(a0 * (knot - c0)) - b) > 1e-6:  # a strict kink minimum: held on the knot
        assert s[0] == on_knot(KNOT, N)
    else:
        assert s[0] == pytest.approx(truth, abs=1e-6)


@pytest.mark.parametrize("knot", [1, N - 1])
def test_a_time_held_on_the_first_or_last_inner_knot(knot):
    """A kink minimum on knot 1 or N − 1: the neighbour beyond it (knot 0 or N, an end) is not tried.

    Before, the search asked for the time of knot N (on_knot's loop never ended: locate caps its
    interval at N − 1). V = 5 (s − c)² + |s − knot/N| with c beside the knot: the minimizer is the knot.
    """
    at = knot / N
    c = at + (0.01 if knot == 1 else -0.01)

    def value(s):
        side = 1.0 if locate(float(s[0]), N)[0] >= knot else -1.0
        return 5.0 * (s[0] - c) ** 2 + abs(s[0] - at), np.array([10.0 * (s[0] - c) + side])

    s, _ = search(value, np.array([at]), np.ones(1, bool), xtol=1e-10, kinks=np.array([True]), intervals=N)
    assert s[0] == on_knot(knot, N)
    with pytest.raises(ValueError, match="not an inner knot"):
        on_knot(N, N)


def test_a_kink_minimum_without_its_mask_exhausts_the_budget_naming_the_times():
    """The smooth steps cross the kink and back: NotConverged after exactly budget(2, 1e-10) = 74 solves."""
    value, count = _kinked(10.0, 0.37, 1.0), [0]

    def counted(s):
        count[0] += 1
        return value(s)

    with pytest.raises(NotConverged, match=r"via\[0\], via\[1\] did not converge in 74 solves") as info:
        search(counted, np.array([0.2, 0.5]), np.ones(2, bool), xtol=1e-10)
    assert info.value.status == "via_search"
    assert count[0] == budget(2, 1e-10) == 74


def test_the_budget_is_a_bisection_of_each_free_time_to_its_resolution():
    for r, xtol in [(1, 1e-8), (5, 1e-8), (5, 1e-10), (3, 1e-9)]:
        halvings = int(np.ceil(-np.log2(xtol)))
        assert 2.0**-halvings <= xtol < 2.0 ** -(halvings - 1)
        assert budget(r, xtol) == r * (halvings + 3)


@settings(max_examples=60, deadline=None)
@given(intervals=st.integers(2, 400), data=st.data())
def test_a_knot_lies_on_the_side_asked_for(intervals, data):
    j = data.draw(st.integers(1, intervals - 1))
    right, left = on_knot(j, intervals), on_knot(j, intervals, side=-1)
    assert locate(right, intervals) == (j, pytest.approx(0.0, abs=1e-15))
    k, tau = locate(left, intervals)
    assert k == j - 1 and tau == pytest.approx(1.0 / intervals, abs=1e-15)
    assert abs(right - j / intervals) <= 1e-15 and abs(left - j / intervals) <= 1e-15


def _cost_at(arm, q0, kwargs, times) -> float:
    via = [Via.joint(v.value, t=float(t), stop=v.stop) for v, t in zip(kwargs["via"], times, strict=True)]
    return min_jerk(arm, q0, **dict(kwargs, via=via)).info["cost"]


@pytest.mark.parametrize(("name", "seed"), [("iiwa14", 0), ("panda", 1), ("armar7", 2)])
def test_stops_at_free_times_end_at_a_local_minimum_of_the_cost(name, seed):
    """Through 5 configurations, 1–3 of them stops (joint QP): main's search took 200 solves there."""
    arm, q0, kwargs, edges = joint_case(name, seed, 0.05, stop=True, times="free")
    traj = min_jerk(arm, q0, **kwargs)
    verified(arm, traj, kwargs)
    cost, T, intervals = traj.info["cost"], kwargs["duration"], kwargs["knots"] - 1
    times = np.array([rec["t"] for rec in traj.info["via"]])
    on_knots = [i for i in edges if abs(times[i] / T * intervals - round(times[i] / T * intervals)) <= 1e-9]
    assert on_knots  # a kink minimum, where the smooth steps had cycled
    assert _cost_at(arm, q0, kwargs, times) == pytest.approx(cost, rel=1e-9)
    for i in range(times.size):
        for step in (-1e-3, -1e-5, 1e-5, 1e-3):
            moved = times.copy()
            moved[i] += step * T
            assert _cost_at(arm, q0, kwargs, moved) >= cost * (1.0 - 1e-9), (i, step)


@pytest.mark.parametrize("kind", ["q", "position"])
def test_a_single_free_stop_of_a_held_out_arm_ends_at_a_local_minimum(kind):
    """One via point, a stop at a free time, on the UR10 (example-robot-data): it raised a ValueError.

    The search's first guess of a stop's time lies on a knot, where it is held (its cost has a
    kink there), so no free time was left to descend along and the gap variables were empty.
    The truths: the stop met on the exact cubic (FK for a hand point), and the cost no lower
    with the time moved by 1e-5 T and 1e-3 T either way (solves at those given times).
    """
    from conftest import robot_urdf

    arm = pl.robots.from_urdf(robot_urdf("ur_description/urdf/ur10_robot.urdf"), tip="tool0")
    q0 = np.array([1.0, -1.2, 1.5, -1.9, -1.57, 0.3])
    q_goal = q0 + np.array([0.3, -0.2, 0.25, 0.1, -0.15, 0.2])
    point = q0 + np.array([0.25, 0.1, -0.1, 0.2, 0.1, -0.1])
    via = Via.joint(point, stop=True) if kind == "q" else Via.hand(arm.position(point), stop=True)
    kwargs = dict(q_goal=q_goal, duration=2.0, knots=21, cost="joint", via=[via])
    traj = min_jerk(arm, q0, **kwargs)
    (record,) = traj.info["via"]
    q, qd, qdd = (x[0] for x in traj.at(np.array([record["t"]])))
    reached = np.abs(q - point).max() if kind == "q" else np.linalg.norm(arm.position(q) - via.value)
    assert reached <= 1e-9 and np.abs(qd).max() <= 1e-9 and np.abs(qdd).max() <= 1e-8

    def cost_at(t):
        stop = Via.joint(via.value, t=t, stop=True) if kind == "q" else Via.hand(via.value, t=t, stop=True)
        return min_jerk(arm, q0, **dict(kwargs, via=[stop])).info["cost"]

    cost = traj.info["cost"]
    for step in (-1e-3, -1e-5, 1e-5, 1e-3):
        assert cost_at(record["t"] + step * 2.0) >= cost * (1.0 - 1e-9), step
