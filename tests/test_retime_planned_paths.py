"""retime on the paths of planned pick-and-place motions (held22c), not random paths alone.

The paths: the samples of the shipped ``panda_pick_place``'s planned row (legs at rest at
five via points, a reversal at the release) and subsamplings of them, and its optimal row
(``min_jerk``'s 1001 samples, crowding where the motion rests). Hypothesis draws
per-joint velocity, acceleration and jerk limits over three decades. Independent truths:
backward differences of the 1 kHz samples (the robot at rest before the first) against the
limits, TOPP-RA's acceleration-only timing of the same path for the duration (within 1.10 of
it where max A / J ≤ 2 ms, the FR3's 10 / 5000 s: at A / J = 8 ms on one joint the measured
ratio was 1.118, at 41 ms 1.32, each acceleration switch along the path then ramping for
longer; test_timing_jerk_bound.py splits such ratios on lines into the exact optimum's and
retime's own loss), and each
waypoint's distance to the retimed motion (Newton's projection onto ``at(t)``). Without a
jerk limit, the duration against toppra's own optimum on a fine grid (:func:`_toppra_fine`).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from test_regression import result as shipped_result

from planner.timing import retime
from planner.trajectory import Trajectory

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
    t = float(timed.t[k] + u[k] * (timed.t[k + 1] - timed.t[k]))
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


def _toppra_fine(W: np.ndarray, v: np.ndarray, a: np.ndarray, points: int = 5000) -> float:
    """Return the duration [s] of toppra's own acceleration-only optimum on a fine grid of the path.

    toppra's SplineInterpolator through the waypoints at their chord lengths (not-a-knot, as
    retime's path; a waypoint within 10⁻⁶ of the length of the last kept one dropped, as
    retime drops it), ``points`` uniform grid segments and every knot interval shorter than
    one cut in 4 (where the samples crowd at a rest). 20,000 segments change it by < 10⁻⁴.
    """
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
    keep = [0]
    for i in range(1, len(ss)):
        if ss[i] - ss[keep[-1]] > 1e-6 * ss[-1]:
            keep.append(i)
    keep[-1] = len(ss) - 1
    ss, W = ss[keep], W[keep]
    short = np.flatnonzero(np.diff(ss) < ss[-1] / points)
    cuts = [np.linspace(ss[i], ss[i + 1], 5) for i in short]
    grid = np.unique(np.concatenate([np.linspace(0.0, ss[-1], points + 1), *cuts]))
    limits = [
        constraint.JointVelocityConstraint(np.column_stack([-v, v])),
        constraint.JointAccelerationConstraint(np.column_stack([-a, a])),
    ]
    fine = algo.TOPPRA(limits, ta.SplineInterpolator(ss, W), gridpoints=grid)
    return fine.compute_trajectory(0.0, 0.0).duration


def _check_fastest(arm, W, v, a, *, dt: float = DT) -> Trajectory:
    """Check retime without j_max: the limits by differences of the samples, the duration near toppra's.

    Held out (retime4): on the optimal row one grid segment of 3·10⁻⁷ of the path, where the
    motion rests and a joint reverses, overshot its acceleration by 4.5 % between gridpoints,
    and the whole motion was dilated by k = 1.023 for it (2.3 % over toppra's fine grid; the
    planned row up to 2.0 %); now the limits are lowered near it only.
    """
    fastest = retime(W, v_max=v, a_max=a, arm=arm, dt=dt)
    h = np.diff(fastest.t)
    qd = np.diff(fastest.q, axis=0) / h[:, None]
    qdd = np.diff(qd, axis=0) / h[1:, None]
    assert np.max(np.abs(qd) / v) <= 1.005
    assert np.max(np.abs(qdd) / a) <= 1.01
    np.testing.assert_array_equal(fastest.q[[0, -1]], W[[0, -1]])
    optimum = _toppra_fine(W, v, a)
    assert 0.995 * optimum <= fastest.duration <= 1.005 * optimum, fastest.duration / optimum
    return fastest


@pytest.fixture(scope="module")
def optimal():
    res = shipped_result("panda_pick_place")
    return res.problem.arm, res.rows["optimal"].traj


def test_the_optimal_row_without_jerk_limit_is_not_dilated_for_one_segment(optimal):
    """Sampled at 10 kHz, so that the spline through the samples (``at``) resolves the rests.

    Every waypoint is within 10⁻⁶ of the path length (+ 10⁻⁶ rad) of that spline: retime
    drops a near-repeat that close to the last kept waypoint. At 1 kHz the spline through
    the samples strays 2·10⁻⁵ rad from the path where a joint reverses at a rest
    (|q''| ~ 10⁷ rad per unit path length squared).
    """
    arm, traj = optimal
    W = traj.q
    fastest = _check_fastest(arm, W, arm.v_max, np.full(7, 10.0), dt=1e-4)
    length = float(np.sum(np.linalg.norm(np.diff(W, axis=0), axis=1)))
    assert max(_distance_to(fastest, w) for w in W[::10]) <= 1e-6 * length + 1e-6


@pytest.mark.slow
@derandomized(12)
@given(data=st.data(), row=st.sampled_from(["optimal", "planned"]))
def test_dense_planned_paths_without_jerk_limit_stay_near_the_optimum(planned, optimal, data, row):
    arm, traj = optimal if row == "optimal" else planned
    scale = st.floats(0.03, 3.0)
    v = arm.v_max * np.array(data.draw(st.lists(scale, min_size=7, max_size=7)))
    a = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]) * np.array(
        data.draw(st.lists(scale, min_size=7, max_size=7))
    )
    _check_fastest(arm, traj.q, v, a)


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


@derandomized(8)
@given(seed=st.integers(0, 2**32 - 1), K=st.sampled_from([10, 20]))
def test_sparse_walks_without_jerk_limit_stay_near_the_fine_grid_optimum(seed, K):
    """10 or 20 waypoints (a spline piece of ~0.5 rad each): within 1.25 % of toppra on 5,000 segments.

    The first grid has 20 segments per waypoint (at least 120): on 10 waypoints its 121 points
    ended 1.3 % (median; up to 1.9 %) above the fine grid's optimum, 200 points 0.8 % (up to
    1.0 %); on 20, 200 points refined to 2.9 solves and 1.5 %, 400 took 2 solves and 0.8 %.
    The limits by finite differences of the samples.
    """
    rng = np.random.default_rng(seed)
    W = np.cumsum(rng.normal(scale=0.3, size=(K, 7)), axis=0)
    v, a = np.array([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0]), np.full(7, 10.0)
    timed = retime(W, v_max=v, a_max=a)
    h = np.diff(timed.t)
    qd = np.diff(timed.q, axis=0) / h[:, None]
    qdd = np.diff(qd, axis=0) / h[1:, None]
    assert np.all(np.abs(qd) <= 1.005 * v) and np.all(np.abs(qdd) <= 1.01 * a)
    assert timed.duration <= 1.0125 * _toppra_fine(W, v, a)
