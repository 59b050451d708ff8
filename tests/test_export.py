"""planner.export: ROS 2 JointTrajectory points, their proven quintic deviation, the files.

Independent truths: the quintic a joint_trajectory_controller draws is written here in its
Hermite basis form (the six basis polynomials of the two end states on s = σ / T), not by the
exporter's monomial coefficients; ``traj.at(t)`` at 1 kHz is the motion; the files are read
back with PyYAML, ``json`` and ``csv``; a single cubic must be reproduced by one segment; dense
sampling bounds the proven deviation from below.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner import export
from planner.export.points import MAX_RATE, MIN_RATE
from planner.polynomial import KnotStates, PiecewisePolynomial

DATA = Path(__file__).parent / "data" / "mbm" / "panda"
NS = 1_000_000_000


def _hermite(T: float, s: np.ndarray, a, b) -> np.ndarray:
    """The quintic Hermite of end states a = (q, q̇, q̈) at s = 0 and b at s = 1, s = σ / T: (M, n)."""
    s = s[:, None]
    h = [
        1 - 10 * s**3 + 15 * s**4 - 6 * s**5,
        (s - 6 * s**3 + 8 * s**4 - 3 * s**5) * T,
        (s**2 - 3 * s**3 + 3 * s**4 - s**5) * T**2 / 2,
        10 * s**3 - 15 * s**4 + 6 * s**5,
        (-4 * s**3 + 7 * s**4 - 3 * s**5) * T,
        (s**3 - 2 * s**4 + s**5) * T**2 / 2,
    ]
    return h[0] * a[0] + h[1] * a[1] + h[2] * a[2] + h[3] * b[0] + h[4] * b[1] + h[5] * b[2]


def _message_times(message: dict) -> np.ndarray:
    """Return the integer nanoseconds of each point's time_from_start."""
    return np.array(
        [p["time_from_start"]["sec"] * NS + p["time_from_start"]["nanosec"] for p in message["points"]]
    )


def _resampled_error(message: dict, traj: pl.Trajectory, rate: float = 1000.0) -> float:
    """Return the max over a 1 kHz grid (and every point time) of |controller's quintic − traj.at(t)|."""
    ns = _message_times(message)
    state = [
        np.array([p[key] for p in message["points"]]) for key in ("positions", "velocities", "accelerations")
    ]
    grid = np.union1d(np.arange(0, ns[-1] + 1, NS / rate), ns.astype(float))
    worst = 0.0
    for k in range(len(ns) - 1):
        T = (ns[k + 1] - ns[k]) / NS
        sel = grid[(grid >= ns[k]) & (grid <= ns[k + 1])]
        s = (sel - ns[k]) / (ns[k + 1] - ns[k])
        H = _hermite(T, s, [x[k] for x in state], [x[k + 1] for x in state])
        t = np.minimum(traj.t[0] + sel / NS, traj.t[-1])
        worst = max(worst, float(np.max(np.abs(H - traj.at(t)[0]))))
    return worst


@pytest.fixture(scope="module")
def armar_min_jerk():
    arm = pl.robots.armar7()
    q0 = 0.5 * (arm.lower + arm.upper)
    target = arm.position(q0) + np.array([0.12, 0.06, -0.05])
    return pl.trajopt.min_jerk(arm, q0, target=target, duration=1.2, cost="hand")


@pytest.fixture(scope="module")
def panda():
    return pl.robots.from_urdf(DATA / "panda.urdf", tip="panda_hand")


@pytest.fixture(scope="module")
def panda_retimed(panda):
    rng = np.random.default_rng(7)
    path = panda.lower + (panda.upper - panda.lower) * rng.uniform(0.3, 0.7, (4, panda.n))
    return pl.timing.retime(path, v_max="arm", a_max=4.0, arm=panda, dt=0.01)


# -- the quintic ---------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1e-4, 50.0))
def test_quintic_taylor_is_the_hermite_of_the_end_states(seed, T):
    rng = np.random.default_rng(seed)
    start, end = rng.normal(size=(3, 1, 3)) * [[[1]], [[3]], [[10]]], rng.normal(size=(3, 1, 3))
    a = export.quintic_taylor(np.array([T]), start, end)[:, 0]  # (6, n)
    mono = a / np.array([1, 1, 2, 6, 24, 120])[:, None]
    for nu in range(3):
        for j in range(3):
            c = np.polyder(mono[::-1, j], nu) if nu else mono[::-1, j]
            terms = np.abs(c) * T ** np.arange(len(c))[::-1]  # the sizes the rounding is relative to
            assert np.polyval(c, 0.0) == pytest.approx(start[nu, 0, j], abs=1e-12)
            assert np.polyval(c, T) == pytest.approx(end[nu, 0, j], abs=1e-13 * (1 + terms.sum()))
    s = np.linspace(0, 1, 9)
    value = np.array([np.polyval(mono[::-1, j], s * T) for j in range(3)]).T
    np.testing.assert_allclose(
        value, _hermite(T, s, start[:, 0], end[:, 0]), atol=1e-9 * (1 + np.abs(start).max())
    )


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.integers(1, 5))
def test_deviation_bounds_dense_sampling_and_is_attained(seed, pieces, segments):
    rng = np.random.default_rng(seed)
    breaks = np.concatenate([[0.0], rng.uniform(0.2, 1.0, pieces)]).cumsum()
    p = PiecewisePolynomial(breaks, rng.normal(size=(4, pieces, 2)))
    starts = np.sort(np.concatenate([[0.0, breaks[-1]], rng.uniform(0, breaks[-1], segments - 1)]))
    starts = starts[np.concatenate([[True], np.diff(starts) > 1e-3])]
    starts[-1] = breaks[-1]
    states = np.stack([p(starts, nu) for nu in range(3)])
    bound = export.deviation(p, starts, np.diff(starts), states)
    for k in range(len(starts) - 1):
        t = np.linspace(starts[k], starts[k + 1], 20_001)
        T = starts[k + 1] - starts[k]
        H = _hermite(T, (t - starts[k]) / T, states[:, k], states[:, k + 1])
        e = np.abs(H - p(t))
        sampled = np.max(e, axis=0)
        step = np.max(np.abs(np.diff(e, axis=0)), axis=0)  # what the grid may miss, near a jump of p
        assert np.all(bound[k] >= sampled - 1e-12)
        assert np.all(bound[k] <= sampled + 2 * step + 1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 8), st.integers(3, 7), st.sampled_from([1e-4, 1e-3, 1e-2]))
def test_candidates_are_decided_as_dense_sampling_says(seed, pieces, degree, tol):
    """The search's decisions (``decide``, two starts at once) against 20,001 samples of each quintic.

    A fit's sampled max is ≤ tol; a misfit's is ≥ 0.99 tol less twice the grid's largest step
    (a misfit may be one whose attained value is within 1 % below tol); every start has a
    decided candidate.
    """
    from planner.export.quintic import decide, taylor_at

    rng = np.random.default_rng(seed)
    breaks = np.concatenate([[0.0], rng.uniform(0.2, 1.0, pieces)]).cumsum()
    p = PiecewisePolynomial(breaks, rng.normal(size=(degree + 1, pieces, 2)) * 0.1)
    starts = np.sort(rng.uniform(0.0, 0.5 * breaks[-1], 2))
    ends = [np.unique(rng.uniform(a + 1e-3, breaks[-1], 8)) for a in starts]
    owner = np.repeat([0, 1], [len(x) for x in ends])
    ends = np.concatenate(ends)
    left = np.moveaxis(taylor_at(p.taylor, (breaks[:-1] - p.origins)[:, None], degree), 0, -1)
    k = p.piece_of(starts)
    here = np.moveaxis(taylor_at(p.taylor[:, k], (starts - p.origins[k])[:, None], degree), 0, -1)
    first = np.stack([p(starts, nu) for nu in range(3)])
    stop = np.stack([p(ends, nu) for nu in range(3)])
    status, _ = decide(p, left, starts, here, first, owner, ends, ends - starts[owner], stop, tol)
    for i in (0, 1):
        assert np.any(status[owner == i] >= 0)
    for c in np.flatnonzero(status >= 0):
        a, end = starts[owner[c]], ends[c]
        t = np.linspace(a, end, 20_001)
        e = np.abs(_hermite(end - a, (t - a) / (end - a), first[:, owner[c]], stop[:, c]) - p(t))
        sampled, step = e.max(), np.abs(np.diff(e, axis=0)).max()
        if status[c] == 1:
            assert sampled <= tol + 1e-12
        else:
            assert sampled + 2 * step >= 0.99 * tol - 1e-12


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(5, 8))
def test_unit_maxima_are_the_exact_ranges(seed, degree):
    """The exact max of |g| on [0, 1] from g's companion eigenvalues is PiecewisePolynomial.ranges'.

    Coefficients over four decades, some leading ones zero (the degree drops: ranges takes those).
    """
    from planner.export.quintic import _unit_maxima

    rng = np.random.default_rng(seed)
    g = rng.normal(size=(degree + 1, 300)) * 10.0 ** rng.uniform(-3, 1, (degree + 1, 1))
    g[-1, :30] = 0.0
    low, high = PiecewisePolynomial(np.arange(301.0), g[:, :, None]).ranges(0)
    expected = np.maximum(np.abs(low), np.abs(high))[:, 0]
    np.testing.assert_allclose(_unit_maxima(g), expected, rtol=1e-14, atol=1e-15)
    u = np.linspace(0.0, 1.0, 2001)[:, None]
    sampled = np.abs(sum(g[i] * u**i / math.factorial(i) for i in range(degree + 1))).max(axis=0)
    assert np.all(_unit_maxima(g) >= sampled * (1 - 1e-12) - 1e-15)


def test_the_fewest_points_are_no_more_than_before_and_the_trajectory_s_states(
    armar_min_jerk, panda_retimed, short_motion
):
    """At most the first exporter's counts (a sampled search, its proof shortening by 5 %): 15, 81, 8.

    Each point's state is ``traj.at`` there, bit for bit (the search evaluates the polynomial
    itself, with the same Horner steps), and the proven bound is within 1e-6 rad.
    """
    for traj, before in ((armar_min_jerk, 15), (panda_retimed, 81), (short_motion, 8)):
        chosen = export.points(traj)
        assert len(chosen) <= before
        for mine, theirs in zip((chosen.q, chosen.qd, chosen.qdd), traj.at(chosen.t), strict=True):
            np.testing.assert_array_equal(mine, theirs)
        assert chosen.max_deviation <= 1e-6


def _single_cubic(T: float = 0.8) -> pl.Trajectory:
    """One cubic piece, kept exact (its knot states), sampled at 101 times."""
    q0, v0, a0, u = np.array([0.3, -0.2]), np.array([0.5, 0.1]), np.array([-1.0, 2.0]), np.array([4.0, -3.0])
    q1 = q0 + v0 * T + a0 * T**2 / 2 + u * T**3 / 6
    v1, a1 = v0 + a0 * T + u * T**2 / 2, a0 + u * T
    cubic = KnotStates(np.stack([q0, q1]), np.stack([v0, v1]), np.stack([a0, a1]), u[None], T)
    t = np.linspace(0.0, T, 101)
    q, qd, qdd, _ = cubic.sample(t)
    return pl.Trajectory(t, q, qd=qd, qdd=qdd, cubic=cubic)


def test_a_single_cubic_takes_one_segment():
    traj = _single_cubic()
    chosen = export.points(traj)
    assert chosen.ns.tolist() == [0, 800_000_000]
    assert chosen.max_deviation < 1e-13


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(3, 40), st.floats(0.05, 3.0), st.sampled_from([1e-6, 1e-4]))
def test_the_fewest_points_of_sampled_motions_stay_within_tol(seed, samples, duration, tol):
    rng = np.random.default_rng(seed)
    t = np.sort(np.concatenate([[0.0, duration], rng.uniform(0.0, duration, samples - 2)]))
    t = t[np.concatenate([[True], np.diff(t) > 1e-3])]
    traj = pl.Trajectory(t, rng.normal(size=(t.shape[0], 3)).cumsum(axis=0) * 0.1)
    chosen = export.points(traj, tol=tol)
    assert chosen.max_deviation <= tol
    message = {  # the fields joint_trajectory writes, here from the points already proven
        "points": [
            {"positions": q, "velocities": qd, "accelerations": qdd, "time_from_start": stamp}
            for q, qd, qdd, stamp in zip(
                chosen.q, chosen.qd, chosen.qdd, chosen.time_from_start(), strict=True
            )
        ]
    }
    assert _resampled_error(message, traj, rate=20_000.0) <= tol


@settings(max_examples=30, deadline=None)
@given(st.integers(10_000_000, 5_000_000_000), st.floats(0.0, 0.999), st.sampled_from([None, 1000.0, 333.0]))
def test_every_point_time_read_back_is_within_the_trajectory(whole_ns, fraction, rate):
    """A duration between two nanoseconds: the last point's time_from_start is not past the end.

    It was the duration rounded to the nearest nanosecond (up to 0.5 ns past the end, so that
    ``traj.at`` refused the time read back from the message); each point's stamp, read back,
    is a time of the trajectory and its state the trajectory's there (the last: its end when
    the duration is a whole number of nanoseconds).
    """
    duration = (whole_ns + fraction) / NS
    t = np.linspace(0.0, duration, 5)
    traj = pl.Trajectory(t, np.column_stack([np.sin(t), t**2]))
    message = export.joint_trajectory(traj, rate=rate)
    times = _message_times(message) / NS
    assert times[-1] <= duration and times[-1] > duration - 2e-9
    q = traj.at(times)[0]  # raises if a time is past the end
    np.testing.assert_allclose(np.array([p["positions"] for p in message["points"]]), q, atol=1e-12)
    if float(_message_times(message)[-1]) == traj.duration * NS:  # the last stamp is the end itself
        np.testing.assert_array_equal(message["points"][-1]["positions"], traj.q[-1])


def test_two_cubics_take_two_segments_ending_on_their_break():
    """Five samples over 100 s: the not-a-knot spline is one cubic on [0, 50] s and one on [50, 100] s.

    A quintic reproduces a cubic, so the fewest points are 0, 50 s and 100 s (held out: the
    search stopped 12 ms short of the break, within its 0.1 %, and took a fourth point).
    """
    t = np.linspace(0.0, 100.0, 5)
    traj = pl.Trajectory(t, np.column_stack([np.sin(t / 10), t**2 / 1e4]))
    chosen = export.points(traj)
    assert chosen.ns.tolist() == [0, 50 * NS, 100 * NS]
    assert chosen.max_deviation < 1e-12


def test_a_motion_with_a_jump_is_refused():
    cubic = _single_cubic().cubic
    jerk = np.array([[4.0, -3.0], [4.0, -3.0]])
    q = np.stack([cubic.q[0], cubic.q[1], cubic.q[1] + 0.01])  # the third knot 10 mrad off the cubic
    qd = np.stack([cubic.qd[0], cubic.qd[1], cubic.qd[1]])
    qdd = np.stack([cubic.qdd[0], cubic.qdd[1], cubic.qdd[1]])
    broken = KnotStates(q, qd, qdd, jerk, 1.6)
    ends = [0, 2]  # samples at its two ends agree with it; its pieces do not meet at 0.8 s
    traj = pl.Trajectory([0.0, 1.6], q[ends], qd=qd[ends], qdd=qdd[ends], cubic=broken)
    with pytest.raises(pl.NotConverged, match="continuous"):
        export.points(traj)


# -- the must-show: 1 kHz quintic resampling ≤ 1e-6 rad ------------------------------------


def test_min_jerk_points_reproduce_the_trajectory_at_1khz(armar_min_jerk):
    traj = armar_min_jerk
    message = export.joint_trajectory(traj)
    assert message["joint_names"] == list(pl.robots.armar7().joint_names)
    assert 2 < len(message["points"]) < len(traj)  # fewer than the optimizer's knots
    assert _resampled_error(message, traj) <= 1e-6
    chosen = export.points(traj)
    assert chosen.max_deviation <= 1e-6
    assert _resampled_error(message, traj) <= chosen.max_deviation * (1 + 1e-9)  # the bound holds


def test_retimed_points_reproduce_the_trajectory_at_1khz(panda_retimed):
    traj = panda_retimed
    message = export.joint_trajectory(traj)
    assert message["joint_names"] == [f"panda_joint{i}" for i in range(1, 8)]
    assert len(message["points"]) < len(traj)
    assert _resampled_error(message, traj) <= 1e-6


def test_uniform_points_report_their_deviation(panda_retimed):
    traj = panda_retimed
    chosen = export.points(traj, rate=100)
    message = export.joint_trajectory(traj, rate=100)
    err = _resampled_error(message, traj, rate=20_000.0)
    assert err <= chosen.max_deviation * (1 + 1e-9) + 1e-15
    assert chosen.max_deviation <= err * 1.01 + 1e-12  # attained: 200 samples a segment find it within 1 %
    assert np.all(np.diff(chosen.ns)[:-1] == NS // 100)


def test_plan_points_reproduce_the_trajectory_at_1khz(panda):
    plan = getattr(pl, "plan", None)
    if plan is None:
        pytest.skip("planner.plan is not available yet (issue 20): nothing to export")
    scene = pl.collision.Scene.from_moveit(DATA / "problems" / "bookshelf_small_panda" / "scene0001.yaml")
    request = yaml.safe_load((DATA / "problems" / "bookshelf_small_panda" / "request0001.yaml").read_text())
    start = np.array(request["start_state"]["joint_state"]["position"][:7])
    goal = np.array([c["position"] for c in request["goal_constraints"][0]["joint_constraints"]])
    traj = plan(panda, scene, start, goal)
    assert _resampled_error(export.joint_trajectory(traj), traj) <= 1e-6


# -- times -----------------------------------------------------------------------------------


def test_times_are_integer_nanoseconds_normalized_and_consistent():
    t = 5.0 + np.linspace(0.0, 1.0000000004, 30)  # starts at 5 s; the duration is off the ns grid
    q = np.column_stack([np.sin(3 * t), np.cos(2 * t)])
    traj = pl.Trajectory(t, q)
    for rate in (3.0, 7.0, None):
        message = export.joint_trajectory(traj, rate=rate)
        for point in message["points"]:
            stamp = point["time_from_start"]
            assert type(stamp["sec"]) is int and type(stamp["nanosec"]) is int
            assert 0 <= stamp["nanosec"] < NS and stamp["sec"] >= 0
        ns = _message_times(message)
        assert ns[0] == 0 and ns[-1] == 1_000_000_000 and np.all(np.diff(ns) > 0)
        if rate is not None:
            assert ns[:-1].tolist() == [round(k * NS / rate) for k in range(len(ns) - 1)]
        np.testing.assert_array_equal(message["points"][0]["positions"], traj.at(5.0)[0])
        # the end is 0.4 ns after the last point, which takes the motion there, not the end state
        np.testing.assert_array_equal(message["points"][-1]["positions"], traj.at(6.0)[0])


@settings(max_examples=25, deadline=None)
@given(
    st.floats(10.0, 40.0),
    st.floats(-2.0, 2.0),
    st.integers(100_000_000, 1_200_000_000),
    st.floats(0.01, 0.99),
    st.sampled_from([None, 1000.0, 250.0]),
)
def test_a_motion_not_at_rest_at_an_end_off_the_ns_grid_exports_at_tol_1e8(
    speed, bend, whole_ns, fraction, rate
):
    """An end at 10–40 rad/s, the duration between two nanoseconds: within tol = 1e-8 rad.

    The last point sits at the duration floored to the nanosecond; it carried the end state, ~|q̇| ·
    (≤ 1 ns) off the motion there (3·10⁻⁸ rad at 30 rad/s), so tol = 1e-8 raised NotConverged and
    a rate's proven deviation was that offset. Its state is now the motion's at its own time:
    checked against the quintic written here in its Hermite basis, at 20 kHz and every point time.
    """
    duration = (whole_ns + fraction) / NS
    t = np.linspace(0.0, duration, 9)
    traj = pl.Trajectory(t, np.column_stack([speed * t, bend * t**2 + np.sin(t)]))
    assert abs(traj.at(np.array([duration]))[1][0, 0]) > 9.9  # not at rest at the end
    chosen = export.points(traj, rate=rate, tol=1e-8)
    message = export.joint_trajectory(traj, rate=rate, tol=1e-8)
    times = _message_times(message)
    assert times[-1] == math.floor(duration * NS)
    last = traj.at(np.array([times[-1] / NS]))[0][0]
    np.testing.assert_array_equal(message["points"][-1]["positions"], last)
    err = _resampled_error(message, traj, rate=20_000.0 if rate is None else 4_000.0)
    assert err <= chosen.max_deviation * (1 + 1e-9) + 1e-13  # the sampled check's own rounding
    if rate is None:
        assert chosen.max_deviation <= 1e-8
    else:  # samples of the motion itself: only the spline's own rounding-level deviation
        assert chosen.max_deviation <= 1e-8 and chosen.deviation[-1].max() < 1e-12


def test_a_last_segment_of_nanoseconds_is_proven_without_overflow():
    t = np.linspace(0.0, 1.000000002, 40)  # at 3 Hz the end comes 2 ns after the last grid point
    traj = pl.Trajectory(t, np.column_stack([np.sin(2 * t), t**3]))
    chosen = export.points(traj, rate=3.0)
    assert chosen.ns[-2:].tolist() == [1_000_000_000, 1_000_000_002]
    assert chosen.deviation[-1].max() < 1e-12  # a quintic over 2 ns, well conditioned
    assert _resampled_error(export.joint_trajectory(traj, rate=3.0), traj) <= chosen.max_deviation * (
        1 + 1e-9
    )


def test_a_break_a_hair_after_a_point_is_proven():
    p = PiecewisePolynomial([0.0, 0.5 + 1e-13, 1.0], np.random.default_rng(3).normal(size=(4, 2, 1)))
    starts = np.array([0.0, 0.5, 1.0])
    states = np.stack([p(starts, nu) for nu in range(3)])
    bound = export.deviation(p, starts, np.diff(starts), states)
    t = np.linspace(0.5, 1.0, 50_001)
    H = _hermite(0.5, (t - 0.5) / 0.5, states[:, 1], states[:, 2])
    e = np.abs(H - p(t))
    assert e.max() - 1e-12 <= bound[1, 0] <= e.max() + 2 * np.abs(np.diff(e, axis=0)).max() + 1e-12


def test_a_trajectory_at_rest_at_one_time_is_one_point():
    traj = pl.Trajectory([2.0], [[0.1, 0.2, 0.3]])
    for rate in (None, 1000.0):
        message = export.joint_trajectory(traj, rate=rate)
        assert len(message["points"]) == 1
        assert message["points"][0]["time_from_start"] == {"sec": 0, "nanosec": 0}
        assert message["points"][0]["positions"] == [0.1, 0.2, 0.3]


# -- files -----------------------------------------------------------------------------------


def test_yaml_and_json_read_back_to_the_same_numbers(tmp_path, armar_min_jerk):
    traj = armar_min_jerk
    message = export.joint_trajectory(traj)
    for name in ("motion.yaml", "motion.json"):
        chosen = export.write(traj, tmp_path / name)
        text = (tmp_path / name).read_text(encoding="utf-8")
        back = yaml.safe_load(text) if name.endswith(".yaml") else json.loads(text)
        assert back == message  # every float equal, ints ints, names in order
        assert len(chosen) == len(message["points"])


def test_yaml_numbers_with_exponents_stay_floats(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    q = 1e-5 * np.column_stack([t**2, t**3]) + np.array([1e-300, 2e5])
    traj = pl.Trajectory(t, q, joint_names=["a", "b"])
    export.write(traj, tmp_path / "m.yaml", rate=10)
    back = yaml.safe_load((tmp_path / "m.yaml").read_text())
    assert back == export.joint_trajectory(traj, rate=10)
    assert all(isinstance(v, float) for p in back["points"] for v in p["positions"] + p["accelerations"])


def test_csv_reads_back_to_the_same_numbers_at_1khz(tmp_path, panda_retimed):
    traj = panda_retimed
    chosen = export.write(traj, tmp_path / "motion.csv")
    assert chosen.rate == 1000.0
    with open(tmp_path / "motion.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    names = list(traj.joint_names)
    assert rows[0] == ["t"] + [
        f"{j}.{kind}" for kind in ("position", "velocity", "acceleration") for j in names
    ]
    data = np.array(rows[1:], dtype=float)
    reference = export.points(traj, rate=1000)
    np.testing.assert_array_equal(data[:, 0], reference.ns / NS)
    np.testing.assert_array_equal(data[:, 1:], np.hstack([reference.q, reference.qd, reference.qdd]))
    np.testing.assert_array_equal(np.diff(reference.ns)[:-1], 1_000_000)
    q, qd, qdd = traj.at(reference.t)
    np.testing.assert_array_equal(data[:, 1:], np.hstack([q, qd, qdd]))


def test_joint_names_come_from_the_arm_and_survive_save_and_load(tmp_path, panda_retimed):
    traj = panda_retimed
    for ext in (".npz", ".csv"):
        traj.save(tmp_path / f"t{ext}")
        assert pl.Trajectory.load(tmp_path / f"t{ext}").joint_names == traj.joint_names
    unnamed = pl.Trajectory(traj.t, traj.q)
    assert unnamed.joint_names is None
    assert export.joint_trajectory(unnamed, rate=10)["joint_names"] == [f"joint_{i}" for i in range(1, 8)]
    given = [f"j{i}" for i in range(7)]
    assert export.joint_trajectory(unnamed, joint_names=given, rate=10)["joint_names"] == given


def test_bad_arguments_are_refused(tmp_path, panda_retimed):
    traj = panda_retimed
    with pytest.raises(pl.InvalidInput, match="expected 7 names"):
        export.joint_trajectory(traj, joint_names=["a", "b"])
    with pytest.raises(pl.InvalidInput, match="distinct"):
        export.joint_trajectory(traj, joint_names=["a"] * 7)
    with pytest.raises(pl.InvalidInput, match="rate"):
        export.joint_trajectory(traj, rate=-1.0)
    with pytest.raises(pl.InvalidInput, match="rate"):
        export.joint_trajectory(traj, rate=float("nan"))
    for tiny in (5e-324, 1e-300, 1e-12):  # a period of inf (or beyond int64) nanoseconds
        with pytest.raises(pl.InvalidInput, match=r"rate \[Hz\]"):
            export.joint_trajectory(traj, rate=tiny)
    with pytest.raises(pl.InvalidInput, match="cap"):
        export.joint_trajectory(traj, rate=1e6)  # 2.6 million points
    with pytest.raises(pl.InvalidInput, match="tol"):
        export.joint_trajectory(traj, tol=1e-15)
    with pytest.raises(pl.InvalidInput, match="Trajectory"):
        export.joint_trajectory(traj.q)
    with pytest.raises(pl.InvalidInput, match="unknown export file type"):
        export.write(traj, tmp_path / "m.txt")
    with pytest.raises(pl.InvalidInput, match="joint_names"):
        pl.Trajectory(traj.t, traj.q, joint_names=["a"] * 3)


@pytest.fixture(scope="module")
def short_motion():
    """A 0.8 s minimum-jerk reach of HOAP-2 (8 knots)."""
    hoap, q0 = pl.robots.hoap2(), np.radians([10.0, 15.0, 0.0, 30.0])
    return pl.trajopt.min_jerk(hoap, q0, target=hoap.position(q0) + [0.01, 0.01, 0.0], duration=0.8, knots=8)


@settings(max_examples=30, deadline=None)
@given(
    rate=st.floats(allow_nan=True, allow_infinity=True)
    | st.floats(min_value=0.0, max_value=1e-3)
    | st.sampled_from([5e-324, 1e-300, 1e-12, 1e-6, 0.9e-6, 1.0, 1e6, 1e6 + 1, -0.0])
    | st.integers(min_value=-(2**70), max_value=2**70)
)
def test_any_rate_gives_proven_points_on_the_duration_or_invalid_input(short_motion, rate):
    """Every float or integer rate: InvalidInput naming the rate, or the uniform grid itself.

    The grid (independent of the code): 0, the multiples of 10⁹/rate ns below the end, the end;
    no NumPy warning on the way (5e-324 Hz gave "invalid value encountered in multiply").
    """
    import warnings

    end = round(short_motion.duration * 1e9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            chosen = export.points(short_motion, rate=rate)
        except pl.InvalidInput as exc:
            assert "rate [Hz]" in str(exc) or "cap" in str(exc), exc
            return
    period = 1e9 / float(rate)
    grid = [round(k * period) for k in range(int(end // period) + 3) if round(k * period) <= end]
    expected = grid if grid[-1] == end else [*grid, end]
    assert MIN_RATE <= rate <= MAX_RATE
    assert chosen.ns.tolist() == expected
    assert np.all(np.isfinite(chosen.deviation)) and np.all(chosen.deviation >= 0)


def test_a_failed_write_leaves_the_target_as_it_was(tmp_path, monkeypatch, armar_min_jerk):
    target = tmp_path / "motion.yaml"
    target.write_text("previous\n")

    def refuse(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(pl.InvalidInput, match="No space left"):
        export.write(armar_min_jerk, target)
    assert target.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motion.yaml"]  # no temporary file left


# -- the command -----------------------------------------------------------------------------


def test_cli_export_writes_the_file_and_reports_the_bound(tmp_path, capsys, armar_min_jerk):
    from planner.cli import main

    armar_min_jerk.save(tmp_path / "t.npz")
    assert main(["export", str(tmp_path / "t.npz"), str(tmp_path / "m.yaml")]) == 0
    out = capsys.readouterr().out
    assert "points" in out and "proven" in out
    assert yaml.safe_load((tmp_path / "m.yaml").read_text()) == export.joint_trajectory(armar_min_jerk)
    assert main(["export", str(tmp_path / "t.npz"), str(tmp_path / "m.csv"), "--rate", "500"]) == 0
    rows = (tmp_path / "m.csv").read_text().splitlines()
    assert rows[2].startswith("0.002000000,")


def test_cli_export_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    from planner.cli import main

    assert main(["export", str(tmp_path / "missing.npz"), str(tmp_path / "m.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not found" in err[0]
    (tmp_path / "bad.csv").write_text("not a trajectory\n")
    assert main(["export", str(tmp_path / "bad.csv"), str(tmp_path / "m.yaml")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "m.yaml").exists()


def test_a_file_name_without_extension_is_named_and_a_bare_extension_is_its_format(tmp_path, armar_min_jerk):
    """OUT "m" (held out: "unknown export file type ''") is refused by name; OUT ".yaml" is YAML."""
    with pytest.raises(pl.InvalidInput, match=r"the export file has no extension: end it with one of \.yaml"):
        export.write(armar_min_jerk, tmp_path / "m")
    assert list(tmp_path.iterdir()) == []
    chosen = export.write(armar_min_jerk, tmp_path / ".yaml")
    assert (tmp_path / ".yaml").read_text().startswith("joint_names:")
    assert len(chosen) >= 2


def test_cli_export_into_a_folder_says_so(tmp_path, capsys, armar_min_jerk):
    """OUT a folder (held out: "unknown export file type ''"): one line that says it is a folder."""
    from planner.cli import main

    armar_min_jerk.save(tmp_path / "t.npz")
    assert main(["export", str(tmp_path / "t.npz"), str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{tmp_path}: is a folder; give the export file" in err[0], err


def test_a_file_where_a_folder_must_be_is_named(tmp_path, capsys, armar_min_jerk):
    """OUT under a path whose folder is a file (held out: "File exists"): the API and the CLI name it.

    One line, exit 2, nothing written; the same for ``planner view``'s page.
    """
    from planner.cli import main

    armar_min_jerk.save(tmp_path / "t.npz")
    for out in (tmp_path / "t.npz" / "m.yaml", tmp_path / "t.npz" / "a" / "b" / "m.csv"):
        with pytest.raises(pl.errors.InvalidInput, match=f"{tmp_path / 't.npz'} is a file, not a folder"):
            export.write(armar_min_jerk, out)
        assert main(["export", str(tmp_path / "t.npz"), str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"{tmp_path / 't.npz'} is a file, not a folder" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]
    page = pl.view.show(armar_min_jerk, pl.robots.armar7(), fps=4)
    with pytest.raises(pl.errors.InvalidInput, match="is a file, not a folder"):
        page.save(tmp_path / "t.npz" / "v.html")


def _long_stream(samples: int, amplitude: float, frequency: float) -> pl.Trajectory:
    """A smooth motion of two joints sampled at 1 kHz for (samples - 1) / 1000 s."""
    t = np.linspace(0.0, (samples - 1) / 1000.0, samples)
    return pl.Trajectory(t, amplitude * np.sin(frequency * t)[:, None] * [1.0, -2.0])


def test_a_long_dense_stream_exports_with_the_fewest_points():
    """Held out: the fewest points of a 30 s motion sampled at 1 kHz (a retimed stream) were refused.

    The length search evaluated the motion at over 200,000 grid times in one call ("t [s]:
    expected at most 200000 rows"). The controller's quintic through the points found stays
    within 1e-6 rad of ``traj.at(t)`` at 1 kHz.
    """
    traj = _long_stream(30_001, 0.5, 0.2)
    assert _resampled_error(export.joint_trajectory(traj), traj) <= 1e-6


@pytest.mark.slow
@settings(max_examples=6, deadline=None, derandomize=True)
@given(
    samples=st.integers(30_001, 60_001),
    amplitude=st.floats(0.05, 1.0),
    frequency=st.floats(0.05, 0.5),
)
def test_long_dense_streams_export_with_the_fewest_points(samples, amplitude, frequency):
    """The family of the test above: 30-60 s at 1 kHz, amplitudes and frequencies drawn."""
    traj = _long_stream(samples, amplitude, frequency)
    assert _resampled_error(export.joint_trajectory(traj), traj) <= 1e-6
