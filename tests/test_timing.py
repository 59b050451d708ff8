"""TOPP-RA retiming: time-optimal trapezoids and triangles, limits verified on samples."""

import numpy as np
import pytest

import planner as pl
from planner.errors import InvalidInput
from planner.timing import retime


@pytest.mark.parametrize(
    ("L", "v", "a", "expected"),
    [
        (1.0, 1.0, 2.0, 1.0 / 1.0 + 1.0 / 2.0),  # trapezoid L/v + v/a (cruise reached: L > v²/a)
        (0.3, 1.0, 2.0, 2.0 * np.sqrt(0.3 / 2.0)),  # triangle 2√(L/a) (L < v²/a)
        (2.0, 0.5, 0.4, 2.0 / 0.5 + 0.5 / 0.4),
    ],
)
def test_one_joint_straight_path_is_bang_bang(L, v, a, expected):
    timed = retime(np.array([[0.0], [L]]), v_max=v, a_max=a)
    assert timed.info["duration"] == pytest.approx(expected, rel=0.01)
    assert timed.duration == pytest.approx(timed.info["duration"], abs=1e-9)
    assert np.max(np.abs(timed.qd)) <= v * 1.005
    assert np.max(np.abs(timed.qdd)) <= a * 1.005
    assert timed.q[0, 0] == 0.0 and timed.q[-1, 0] == pytest.approx(L, abs=1e-9)


def test_multi_joint_path_respects_every_joint_limit():
    rng = np.random.default_rng(7)
    W = np.cumsum(rng.normal(scale=0.3, size=(10, 7)), axis=0)
    v_max = rng.uniform(0.5, 2.0, 7)
    a_max = rng.uniform(1.0, 5.0, 7)
    timed = retime(W, v_max=v_max, a_max=a_max, dt=1e-3)
    # finite differences of the samples, independent of toppra's derivatives
    qd_fd = np.diff(timed.q, axis=0) / np.diff(timed.t)[:, None]
    qdd_fd = np.diff(qd_fd, axis=0) / np.diff(timed.t)[1:, None]
    assert np.all(np.max(np.abs(qd_fd), axis=0) <= v_max * 1.005)
    assert np.all(np.max(np.abs(qdd_fd), axis=0) <= a_max * 1.01)
    assert np.all(np.max(np.abs(timed.qd), axis=0) <= v_max * 1.005)
    assert np.all(np.max(np.abs(timed.qdd), axis=0) <= a_max * 1.005)
    # time-optimal: some joint presses on its velocity or acceleration limit
    assert max(timed.info["velocity_ratio"], timed.info["acceleration_ratio"]) > 0.99
    # the path passes through every waypoint
    for w in W:
        assert np.min(np.linalg.norm(timed.q - w, axis=1)) < 2e-3
    assert np.allclose(timed.qd[[0, -1]], 0.0, atol=1e-6)
    assert timed.info["peak_jerk"] == pytest.approx(
        np.max(np.abs(np.diff(timed.qdd, axis=0)) / 1e-3), rel=0.01
    )
    steps = np.diff(timed.t)
    assert np.allclose(steps, steps[0]) and steps[0] == pytest.approx(1e-3, rel=1e-3)


def test_trajectory_input_and_hand_positions():
    arm = pl.robots.hoap2()
    q0, q1 = np.array([0.3, 0.2, 0.1, 0.8]), np.array([0.6, 0.1, 0.3, 1.2])
    path = pl.Trajectory(np.linspace(0, 1, 5), np.linspace(q0, q1, 5))
    timed = retime(path, v_max=1.0, a_max=2.0, arm=arm)
    np.testing.assert_allclose(timed.x, arm.fk_batch(timed.q)[:, :3, 3])
    L = np.max(np.abs(q1 - q0))  # straight in joint space: the largest joint sets the time
    assert timed.info["duration"] == pytest.approx(2 * np.sqrt(L / 2.0) if L < 0.5 else L + 0.5, rel=0.01)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(path=np.zeros((1, 2)), v_max=1.0, a_max=1.0),
        dict(path=np.zeros((4, 2)), v_max=1.0, a_max=1.0),
        dict(path=np.array([[0.0], [1.0]]), v_max=0.0, a_max=1.0),
        dict(path=np.array([[0.0], [1.0]]), v_max=1.0, a_max=[1.0, 2.0]),
        dict(path=np.array([[0.0], [np.nan]]), v_max=1.0, a_max=1.0),
        dict(path=np.array([[0.0], [1.0]]), v_max=1.0, a_max=1.0, dt=0.0),
        dict(path=np.array([[0.0], [1.0]]), v_max=1.0, a_max=1.0, dt="fast"),
    ],
)
def test_bad_input(kwargs):
    path = kwargs.pop("path")
    with pytest.raises(InvalidInput):
        retime(path, **kwargs)


def test_exact_sampler_matches_toppras_constant_acceleration_trajectory():
    """The samples retime checks are toppra's own ParametrizeConstAccel trajectory."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    from planner.timing.retime import _sample

    rng = np.random.default_rng(11)
    W = np.cumsum(rng.normal(scale=0.3, size=(6, 3)), axis=0)
    ss = np.linspace(0.0, 1.0, len(W))
    path = ta.SplineInterpolator(ss, W)
    limits = [
        constraint.JointVelocityConstraint(np.column_stack([-np.ones(3), np.ones(3)])),
        constraint.JointAccelerationConstraint(np.column_stack([-2 * np.ones(3), 2 * np.ones(3)])),
    ]
    grid = np.linspace(0.0, 1.0, 61)
    instance = algo.TOPPRA(limits, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)
    t, q, qd, qdd = _sample(path, grid, np.maximum(sd, 0.0), 1e-3)
    reference = instance.compute_trajectory(0.0, 0.0)
    assert t[-1] == pytest.approx(reference.duration, rel=1e-9)
    inner = slice(1, -1)  # toppra's own end samples are clamped
    np.testing.assert_allclose(q[inner], reference(t[inner]), atol=1e-9)
    np.testing.assert_allclose(qd[inner], reference(t[inner], 1), atol=1e-7)
    np.testing.assert_allclose(qdd[inner], reference(t[inner], 2), atol=1e-6)


def test_dense_optimizer_output_retimes_to_the_trapezoid():
    """A min_jerk path is a straight line in joint space (the quintic scales Δq).

    Its fastest timing is the slowest joint's trapezoid L/v + v/a, L = max |Δq_j|.
    """
    arm = pl.robots.armar7()
    q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
    q1 = np.array([0.5, 0.1, -0.8, 0.9, 1.5, -0.1, 0.2])
    opt = pl.trajopt.min_jerk(arm, q0, q_goal=q1, duration=1.2, knots=30, cost="joint", dt=0.01)
    timed = retime(opt, v_max=0.5, a_max=2.0, arm=arm)
    L = np.max(np.abs(q1 - q0))
    assert timed.info["duration"] == pytest.approx(L / 0.5 + 0.5 / 2.0, rel=0.01)
    np.testing.assert_allclose(timed.q[-1], q1, atol=1e-9)


def test_duration_is_near_the_fine_grid_optimum():
    """The dilated timing is feasible on its samples and within 2 % of TOPP-RA's duration on a finer grid.

    The grid is 20× finer (which approaches the true time optimum from below). On this path the
    120-point grid predicts a dilation k ≈ 1.05, 6 % over the optimum: retime re-solves.
    """
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    rng = np.random.default_rng(3)
    W = np.cumsum(rng.normal(scale=0.3, size=(10, 5)), axis=0)
    v_max, a_max = rng.uniform(0.5, 2.0, 5), rng.uniform(1.0, 5.0, 5)
    timed = retime(W, v_max=v_max, a_max=a_max)
    assert np.all(np.max(np.abs(timed.qd), axis=0) <= v_max * 1.005)
    assert np.all(np.max(np.abs(timed.qdd), axis=0) <= a_max * 1.005)
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
    path = ta.SplineInterpolator(ss / ss[-1], W)
    limits = [
        constraint.JointVelocityConstraint(np.column_stack([-v_max, v_max])),
        constraint.JointAccelerationConstraint(np.column_stack([-a_max, a_max])),
    ]
    fine = algo.TOPPRA(limits, path, gridpoints=np.linspace(0.0, 1.0, 2401))
    T_fine = fine.compute_trajectory(0.0, 0.0).duration
    assert T_fine * 0.995 <= timed.duration <= T_fine * 1.02
    assert timed.info["time_dilation"] >= 1.0 and timed.info["solves"] >= 2


def _within_limits(timed, v_max, a_max):
    """q̇, q̈ of the samples and their finite differences are within the limits to 0.5 %.

    The finite differences are independent of the sampler's derivatives (1 % for the second
    difference).
    """
    qd_fd = np.diff(timed.q, axis=0) / np.diff(timed.t)[:, None]
    qdd_fd = np.diff(qd_fd, axis=0) / np.diff(timed.t)[1:, None]
    assert np.all(np.max(np.abs(timed.qd), axis=0) <= v_max * 1.005)
    assert np.all(np.max(np.abs(timed.qdd), axis=0) <= a_max * 1.005)
    assert np.all(np.max(np.abs(qd_fd), axis=0) <= v_max * 1.005)
    assert np.all(np.max(np.abs(qdd_fd), axis=0) <= a_max * 1.01)


@pytest.mark.parametrize("K", [21, 151, 400])
def test_reversal_is_two_trapezoids(K):
    """The path q = sin(πs) goes 0 → 1 → 0: the fastest timing stops at the reversal.

    It is two rest-to-rest trapezoids of length L = 1, each L/v + v/a (cruise reached: L > v²/a).
    Dense samples crowd the chord-length knots at the reversal, where q'(s) → 0 and q''(s) is large;
    the timing must stay optimal there, not slow down everywhere.
    """
    v, a = 2.0, 10.0
    q = np.sin(np.pi * np.linspace(0.0, 1.0, K))[:, None]
    timed = retime(q, v_max=v, a_max=a)
    assert timed.duration == pytest.approx(2 * (1.0 / v + v / a), rel=0.015)
    _within_limits(timed, v, a)
    assert np.max(timed.q) == pytest.approx(1.0, abs=2e-3)
    # the reversal is a stop: the velocity passes through zero near the middle of the motion
    i = np.argmax(timed.q[:, 0])
    assert abs(timed.qd[i, 0]) < 0.05 * v and abs(timed.t[i] - timed.duration / 2) < 0.02 * timed.duration


def _fine_toppra_duration(W, v_max, a_max, points=20_000):
    """The ``toppra`` package on its own on a very fine uniform grid, time-dilated into the limits.

    Its ``compute_trajectory`` (ParametrizeConstAccel) sampled every 0.1 ms, time-dilated by
    max(r_v, √r_a) so that the samples are within the limits.
    """
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
    path = ta.SplineInterpolator(ss / ss[-1], W)
    limits = [
        constraint.JointVelocityConstraint(np.column_stack([-v_max, v_max])),
        constraint.JointAccelerationConstraint(np.column_stack([-a_max, a_max])),
    ]
    instance = algo.TOPPRA(
        limits, path, gridpoints=np.linspace(0.0, 1.0, points + 1), parametrizer="ParametrizeConstAccel"
    )
    traj = instance.compute_trajectory(0.0, 0.0)
    t = np.linspace(0.0, traj.duration, int(traj.duration / 1e-4) + 1)
    r_v = np.max(np.abs(traj(t, 1)) / v_max)
    r_a = np.max(np.abs(traj(t, 2)) / a_max)
    return traj.duration * max(1.0, r_v, np.sqrt(r_a))


def test_one_joint_reversal_matches_a_fine_grid_toppra():
    """Joint 1 creeps on, joint 2 goes out and back: at the reversal of joint 2 the path nearly stops.

    It nearly stops in joint space (the chord-length knots crowd, q'' of joint 2 peaks). Densely
    sampled (300 points) the duration is within 2 % of toppra's own constant-acceleration timing on
    a uniform 20 000-point grid (finer than the crowded knots here).
    """
    s = np.linspace(0.0, 1.0, 300)
    W = np.column_stack([0.1 * s, 0.8 * np.sin(np.pi * s)])
    v_max, a_max = np.array([1.0, 1.5]), np.array([4.0, 6.0])
    timed = retime(W, v_max=v_max, a_max=a_max)
    _within_limits(timed, v_max, a_max)
    T_ref = _fine_toppra_duration(W, v_max, a_max)
    assert timed.duration == pytest.approx(T_ref, rel=0.02)


def test_dense_back_and_forth_path_is_no_slower_than_a_sparse_one():
    """A hand-following-style joint path that goes back and forth twice, sampled densely and sparsely.

    Every joint reverses, with a small drift. Sampled densely (301 points) it retimes to no more
    than 2 % above its sparse subsample (31 points), and both within the limits.
    """
    u = np.linspace(0.0, 1.0, 301)
    d, e = np.array([0.5, -0.3, 0.4]), np.array([0.05, 0.02, -0.04])
    W = d * (1.0 - np.cos(4.0 * np.pi * u))[:, None] / 2.0 + e * u[:, None] ** 2
    v_max, a_max = np.array([1.0, 0.8, 1.2]), np.array([5.0, 4.0, 6.0])
    dense = retime(W, v_max=v_max, a_max=a_max)
    sparse = retime(W[::10], v_max=v_max, a_max=a_max)
    _within_limits(dense, v_max, a_max)
    _within_limits(sparse, v_max, a_max)
    assert dense.duration <= 1.02 * sparse.duration


@pytest.mark.parametrize("K", [21, 301])
def test_out_and_back_on_a_line_stops_at_the_cusp(K):
    """The path q = q0 + d sin(πu): a straight joint-space line out and back.

    Every joint reverses at once (q'(s) = 0 at the cusp, the path must stop). On the line q = q0 + d σ
    the limits are σ̇ ≤ V = min_j v_j/|d_j|, σ̈ ≤ A = min_j a_j/|d_j|, so the optimum is two trapezoids
    of length 1: 2 (1/V + V/A) (cruise reached: 1 > V²/A).
    """
    d, v_max, a_max = np.array([0.8, -0.5, 0.3]), np.array([1.0, 0.6, 0.9]), np.array([4.0, 2.0, 5.0])
    V, A = np.min(v_max / np.abs(d)), np.min(a_max / np.abs(d))
    assert 1.0 > V**2 / A
    W = d * np.sin(np.pi * np.linspace(0.0, 1.0, K))[:, None]
    timed = retime(W, v_max=v_max, a_max=a_max)
    assert timed.duration == pytest.approx(2.0 * (1.0 / V + V / A), rel=0.015)
    _within_limits(timed, v_max, a_max)
    i = np.argmax(timed.q @ d)
    assert np.linalg.norm(timed.qd[i]) < 0.05 * np.linalg.norm(v_max)


def test_long_random_walk_is_near_the_fine_grid_optimum():
    """300 waypoints of a 7-joint random walk (steps N(0, 0.01) rad): the path turns at every knot.

    Held out: the grid refinement cut segments of 9e-8 of the path down to 2e-11, where TOPP-RA's s̈
    is the rounding of ṡ² over the segment, its overshoot grew with every cut (1.07, 1.9, 6.3, 25)
    and the last, worst grid was dilated: 1,048 s against 42 s. Now within 1 % of toppra on a
    uniform 20,000-point grid (67 per knot interval), and within the limits.
    """
    W = np.cumsum(np.random.default_rng(0).normal(scale=0.01, size=(300, 7)), axis=0)
    v_max, a_max = np.ones(7), np.full(7, 2.0)
    timed = retime(W, v_max=v_max, a_max=a_max, dt=0.01)
    _within_limits(timed, v_max, a_max)
    assert timed.duration <= 1.01 * _fine_toppra_duration(W, v_max, a_max)


@pytest.mark.parametrize("offset", [1e-8, 1e-7, 1e-6])
def test_near_duplicate_waypoints_take_the_time_of_the_path_without_them(offset):
    """15 waypoints, each followed by a near-duplicate ``offset`` rad away in a random direction.

    Held out: the spline through pairs 10⁻⁷ rad apart (5·10⁻⁹ of the path length) has q'' that
    is rounding noise on the piece between them, and the timing took 181 s (10⁻⁸: 295 s) against
    23.6 s for the path without the near-duplicates. Now within 1 % of that, within the limits,
    and every waypoint within 10⁻⁶ of the path length of a sample's path.
    """
    rng = np.random.default_rng(5)
    W0 = rng.uniform(-1.0, 1.0, (15, 5))
    W = np.repeat(W0, 2, axis=0)
    W[1::2] += offset * rng.normal(size=W0.shape)
    v_max, a_max = np.ones(5), np.full(5, 3.0)
    timed = retime(W, v_max=v_max, a_max=a_max, dt=0.002)
    _within_limits(timed, v_max, a_max)
    assert timed.duration <= 1.01 * retime(W0, v_max=v_max, a_max=a_max, dt=0.002).duration
    length = np.sum(np.linalg.norm(np.diff(W, axis=0), axis=1))
    step = np.max(np.linalg.norm(np.diff(timed.q, axis=0), axis=1))
    for w in W:
        assert np.min(np.linalg.norm(timed.q - w, axis=1)) <= step + 1e-6 * length


@pytest.mark.parametrize("length", [1e-4, 1e-5, 1e-6, 1e-7, 1e-9])
def test_a_tiny_straight_move_is_the_triangle(length):
    """Two waypoints ``length`` apart along d: the slowest joint's triangle 2 √(L |d_j| / a).

    Held out: from 10⁻⁵ to 10⁻⁷ rad, TOPP-RA in the normalized s ∈ [0, 1] had ṡ² ~ (v / L)²
    ≥ 10¹⁰ and found "no feasible time parametrization".
    """
    d = np.array([0.3, -0.5, 0.2])
    W = np.array([np.zeros(3), length * d])
    timed = retime(W, v_max=1.0, a_max=2.0, dt=1e-6)
    assert timed.duration == pytest.approx(2.0 * np.sqrt(length * 0.5 / 2.0), rel=0.01)
    _within_limits(timed, np.ones(3), np.full(3, 2.0))
    np.testing.assert_array_equal(timed.q[-1], W[-1])


@pytest.mark.parametrize("limited", [False, True])
def test_solver_wrapper_made_once_is_toppras_own_parametrization(monkeypatch, limited):
    """The TOPPRA retime builds (Seidel wrapper made directly) is toppra's own ṡ, bit for bit, unsearched.

    toppra's own ``TOPPRA`` on the same constraints and grid (it chooses "seidel" for linear
    constraints) is the reference; then ``available_solvers`` (three failing imports per
    solve) is made to raise, and retime still solves. With position limits touching the path
    the constraints include the speed cap, the local acceleration limits and the left-side copies.
    """
    import importlib

    import toppra.algorithm as algo
    import toppra.solverwrapper

    module = importlib.import_module("planner.timing.retime")  # (planner.timing.retime: the function)

    W = np.cumsum(np.random.default_rng(11).normal(scale=0.3, size=(8, 7)), axis=0)
    v, a = np.linspace(1.0, 3.0, 7), np.full(7, 10.0)
    limits = (W.min(axis=0), W.max(axis=0)) if limited else None
    path = module._geometric_path(W, limits)
    m = len(path.grid)
    constraints = module._limits(v, a, np.full(m, 4.0), np.linspace(0.8, 1.0, m) if limited else None)
    chord = module._Chord(path.spline)
    gridpoints = path.grid * chord.scale
    gridpoints[-1] = chord.scale
    if limited:
        assert path.spline.jumps.size  # the left-side copies are in the problem
        left = module._left_side_class()
        constraints = constraints + [left(c) for c in constraints if not getattr(c, "velocity_only", False)]
    ours = module._toppra_class()(constraints, chord, gridpoints).rest_to_rest()
    theirs = algo.TOPPRA(constraints, chord, gridpoints=gridpoints).compute_parameterization(0.0, 0.0)[1]
    assert ours is not None and np.array_equal(ours, theirs)
    # where toppra finds no parametrization (ṡ² ≤ −1 at one gridpoint), neither does ours
    empty = module._limits(v, a, np.where(np.arange(m) == m // 2, -1.0, 4.0))
    assert algo.TOPPRA(empty, chord, gridpoints=gridpoints).compute_parameterization(0.0, 0.0)[1] is None
    assert module._toppra_class()(empty, chord, gridpoints).rest_to_rest() is None

    def no_search(*args, **kwargs):
        raise AssertionError("toppra searched for solvers")

    monkeypatch.setattr(toppra.solverwrapper, "available_solvers", no_search)
    timed = retime(
        W,
        v_max=v,
        a_max=a,
        j_max=5000.0,
        lower=limits[0] if limited else None,
        upper=limits[1] if limited else None,
    )
    assert timed.info["solves"] >= 1
