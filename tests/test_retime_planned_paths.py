"""retime on the paths of planned pick-and-place motions (held22c), not random paths alone.

The paths: the samples of the shipped ``panda_pick_place``'s planned row (legs at rest at
five via points, a reversal at the release) and subsamplings of them. Hypothesis draws
per-joint velocity, acceleration and jerk limits over three decades. Independent truths:
backward differences of the 1 kHz samples (the robot at rest before the first) against the
limits, TOPP-RA's acceleration-only timing of the same path for the duration (within 1.10 of
it where max A / J ≤ 2 ms, the FR3's 10 / 5000 s: at A / J = 8 ms on one joint the measured
ratio was 1.118, at 41 ms 1.32, each acceleration switch along the path then ramping for
longer), and each
waypoint's distance to the retimed motion (Newton's projection onto ``at(t)``).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from test_regression import result as shipped_result

from planner.timing import retime

DT = 1e-3


@pytest.fixture(scope="module")
def planned():
    res = shipped_result("panda_pick_place")  # skipped without example-robot-data
    return res.problem.arm, res.rows["planned"].traj


def _distance_to(timed, w: np.ndarray) -> float:
    """The distance from waypoint w to the retimed motion: the nearest chord, then Newton on at(t)."""
    a, d = timed.q[:-1], np.diff(timed.q, axis=0)
    u = np.clip(np.einsum("ij,ij->i", w - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
    k = int(np.argmin(np.linalg.norm(a + u[:, None] * d - w, axis=1)))
    t = float(timed.t[k] + u[k] * DT)
    for _ in range(4):
        q, qd = (x[0] for x in timed.at(np.array([t]))[:2])
        t = float(np.clip(t + (w - q) @ qd / max(qd @ qd, 1e-300), timed.t[0], timed.t[-1]))
    return float(np.linalg.norm(timed.at(np.array([t]))[0][0] - w))


def _check(arm, W, v, a, j) -> None:
    fastest = retime(W, v_max=v, a_max=a, arm=arm)
    timed = retime(W, v_max=v, a_max=a, j_max=j, arm=arm, dt=DT)
    np.testing.assert_allclose(np.diff(timed.t), DT, rtol=0, atol=1e-12)
    q = np.vstack([W[:1]] * 3 + [timed.q])  # at rest before the first sample
    qd = np.diff(q, axis=0) / DT
    qdd = np.diff(qd, axis=0) / DT
    qddd = np.diff(qdd, axis=0) / DT
    assert np.max(np.abs(qd) / v) <= 1.0 + 1e-9
    assert np.max(np.abs(qdd) / a) <= 1.0 + 1e-9
    assert np.max(np.abs(qddd) / j) <= 1.0 + 1e-9
    np.testing.assert_array_equal(timed.q[0], W[0])
    np.testing.assert_array_equal(timed.q[-1], W[-1])
    ratio = timed.duration / fastest.duration
    if np.max(a / j) <= 2e-3 * (1 + 1e-12):  # the FR3's A / J (10 / 5000 s) or less: issue 22's bound
        assert ratio <= 1.10, ratio
    step = max(1, len(W) // 40)
    assert max(_distance_to(timed, w) for w in W[::step]) <= 1e-6


@pytest.mark.slow
@derandomized(24)
@given(
    data=st.data(),
    stride=st.sampled_from([1, 3, 10, 40]),
)
def test_planned_paths_keep_per_joint_limits(planned, data, stride):
    arm, traj = planned
    W = traj.q[::stride] if stride > 1 else traj.q
    if stride > 1:
        W = np.vstack([W, traj.q[-1:]])
    scale = st.floats(0.03, 3.0)
    v = arm.v_max * np.array(data.draw(st.lists(scale, min_size=7, max_size=7)))
    a = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]) * np.array(
        data.draw(st.lists(scale, min_size=7, max_size=7))
    )
    jerk = st.floats(1.0, 3.0) if data.draw(st.booleans()) else st.floats(0.05, 2.0)  # A / J ≤ 2 ms, or any
    j = 500.0 * a * np.array(data.draw(st.lists(jerk, min_size=7, max_size=7)))
    _check(arm, W, v, a, j)


def test_the_planned_path_at_the_fr3_limits(planned):
    arm, traj = planned
    a = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
    _check(arm, traj.q, arm.v_max, a, 500.0 * a)
