"""Jerk-limited retiming (issue 22, item 2): the 1 kHz stream as a controller sees it.

Every check is made here, independently of the planner's own numbers:

* the controller's view: backward differences of the samples, the robot at rest before the
  first (v, a, j computed in this file, the way libfranka's rate limiter differentiates);
* libfranka's joint-position rate limiter (``franka::limitRate``, src/rate_limiting.cpp),
  transcribed below as a plain per-sample loop, must return every command unchanged;
* the continuous motion between samples: the trajectory's exact cubic, sampled 16 times a
  step here and differentiated by its own coefficients;
* the path: each sample lies on the not-a-knot spline through the waypoints (scipy, built
  here), which passes through every waypoint;
* the duration against the acceleration-only TOPP-RA retiming of the same path (≤ 1.10),
  and against closed-form time-optimal jerk-limited profiles of one joint.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from planner.errors import InfeasibleProblem, InvalidInput
from planner.timing import retime

DT = 1e-3
FR3_V = np.array([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0])  # FR3 "rectangular" velocity limits [rad/s]
FR3_A, FR3_J = 10.0, 5000.0  # FR3 acceleration [rad/s²] and jerk [rad/s³] limits, every joint
LIMIT = 1.0 + 1e-9  # the stated tolerance: every limit holds to (1 + 1e-9) of it


def controller_view(q, dt):
    """v_k, a_k, j_k and v_{k−1} (N + 1, n) of the samples, the robot at rest before them."""
    q = np.asarray(q)
    before = np.vstack([q[:1]] * 3 + [q])
    v = (before[1:] - before[:-1]) / dt
    a = (v[1:] - v[:-1]) / dt
    j = (a[1:] - a[:-1]) / dt
    return v[2:], a[1:], j, v[1:-1]


def rate_limited(q, v_max, a_max, j_max, dt):
    """Apply libfranka's joint-position rate limiter to the stream q (N + 1, n), sample by sample.

    For each command, against the last commanded position, velocity and acceleration
    (the robot at rest at q_0 before): v = (q_c − q_last)/dt, jerk = ((v − v_last)/dt −
    a_last)/dt clamped to ±J, a = a_last + jerk dt clamped to [max(−A, (J/A)(−V − v_last)),
    min(A, (J/A)(V − v_last))], v = v_last + a dt, q = q_last + v dt.
    """
    out = np.empty_like(q)
    q_last, v_last, a_last = q[0].copy(), np.zeros(q.shape[1]), np.zeros(q.shape[1])
    for k in range(len(q)):
        v = (q[k] - q_last) / dt
        jerk = np.clip(((v - v_last) / dt - a_last) / dt, -j_max, j_max)
        a = a_last + jerk * dt
        a = np.minimum(a, np.minimum((j_max / a_max) * (v_max - v_last), a_max))
        a = np.maximum(a, np.maximum((j_max / a_max) * (-v_max - v_last), -a_max))
        v = v_last + a * dt
        out[k] = q_last + v * dt
        v_last, a_last, q_last = v, a, out[k]
    return out


def between_samples(traj, points=16):
    """q̇, q̈, q⃛ of the trajectory's exact cubic at ``points`` times inside every step, and q."""
    p = traj.polynomial
    t = (traj.t[:-1, None] + (traj.t[1] - traj.t[0]) * np.linspace(0.0, 1.0, points)).ravel()
    t = np.minimum(t, traj.t[-1])
    chunks = [t[i : i + 100_000] for i in range(0, len(t), 100_000)]
    return tuple(np.concatenate([p(c, nu) for c in chunks]) for nu in range(4))


def chord_spline(W):
    """The not-a-knot spline through the waypoints on normalized chord length (the path)."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(W, axis=0), axis=1) > 0])
    W = W[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
    return CubicSpline(s / s[-1], W), W


def path_distance(q, W):
    """Largest distance [rad] of the samples q (M, n) to the spline path through W.

    Each sample's nearest point: the nearest of 4,001 dense points, then Newton's method
    on d/ds |q(s) − q_k|² / 2 = (q(s) − q_k) · q'(s) = 0 (eight steps, clipped to [0, 1]).
    """
    spline, W = chord_spline(W)
    dense = np.linspace(0.0, 1.0, 4001)
    points = spline(dense)
    s = np.empty(len(q))
    for i in range(0, len(q), 500):  # the nearest dense point, in blocks
        block = q[i : i + 500]
        s[i : i + 500] = dense[np.argmin(np.linalg.norm(block[:, None, :] - points[None], axis=2), axis=1)]
    for _ in range(8):
        r, d1, d2 = spline(s) - q, spline(s, 1), spline(s, 2)
        f, df = np.sum(r * d1, axis=1), np.sum(d1 * d1 + r * d2, axis=1)
        s = np.clip(s - np.where(df > 0, f / df, 0.0), 0.0, 1.0)
    return float(np.max(np.linalg.norm(spline(s) - q, axis=1)))


def check_stream(traj, W, v_max, a_max, j_max, *, lower=None, upper=None, dt=DT):
    """Assert every limit on the stream and between samples; return the worst ratios seen."""
    q, t = traj.q, traj.t
    n = q.shape[1]
    v_max, a_max, j_max = (np.broadcast_to(np.asarray(x, dtype=float), (n,)) for x in (v_max, a_max, j_max))
    # exactly dt apart, starting at 0
    assert np.array_equal(t, np.arange(len(t)) * dt)
    # from the start to the goal, at rest at the end as the controller sees it
    np.testing.assert_array_equal(q[0], W[0])
    np.testing.assert_array_equal(q[-3:], np.broadcast_to(W[-1], (3, n)))
    v, a, j, v_prev = controller_view(q, dt)
    assert np.all(np.abs(v) <= v_max * LIMIT)
    assert np.all(np.abs(a) <= a_max * LIMIT)
    assert np.all(np.abs(j) <= j_max * LIMIT)
    # libfranka's acceleration band, then its limiter itself: nothing changes
    rate = j_max / a_max
    assert np.all(a <= np.minimum(rate * (v_max - v_prev), a_max) + 1e-9 * a_max)
    assert np.all(a >= np.maximum(rate * (-v_max - v_prev), -a_max) - 1e-9 * a_max)
    limited = rate_limited(q, v_max, a_max, j_max, dt)
    assert np.max(np.abs(limited - q)) <= 1e-12 * (1.0 + np.max(np.abs(q)))
    # the exact motion between the samples
    qc, qdc, qddc, qdddc = between_samples(traj)
    assert np.all(np.abs(qdc) <= v_max * LIMIT)
    assert np.all(np.abs(qddc) <= a_max * LIMIT)
    assert np.all(np.abs(qdddc) <= j_max * LIMIT)
    if lower is not None:
        assert np.all(q >= lower - 1e-12) and np.all(q <= upper + 1e-12)
        # between them the cubic may leave a limit the path touches by its interpolation error
        between = max(np.max(qc - upper), np.max(lower - qc), 0.0)
        assert between <= traj.info["spline_position_excess"] + 1e-15 <= 1e-6
    return max(np.max(np.abs(v) / v_max), np.max(np.abs(a) / a_max)), np.max(np.abs(j) / j_max)


def random_case(rng):
    """A random path and limits: 2–20 waypoints of 1–7 joints, walks, near-collinear, hairpins, repeats.

    The limits: V ∈ [0.5, 3] rad/s, A = V · [2, 10] s⁻¹, J = A · [250, 1000] s⁻¹ per joint,
    or the FR3's; the path's largest joint travel is scaled into [0.3, 3] rad so that the
    motion lasts far longer than the jerk ramps A/J (≤ 4 ms) and the 1 kHz step.
    """
    n = int(rng.integers(1, 8))
    K = int(rng.integers(2, 21))
    kind = str(rng.choice(["walk", "collinear", "hairpin", "repeat", "zigzag"]))
    W = np.cumsum(rng.normal(size=(K, n)), axis=0)
    if kind == "collinear":
        d = rng.normal(size=n)
        W = np.outer(np.sort(rng.uniform(0.0, 1.0, K)), d) + rng.normal(scale=1e-3, size=(K, n))
    elif kind == "hairpin":
        K = max(K, 3)
        d = rng.normal(size=n)
        h = 1.0 - np.abs(np.linspace(-1.0, 1.0, K))  # out and back along d
        W = np.outer(h, d) + rng.normal(scale=float(rng.choice([0.0, 1e-4, 1e-2])), size=(K, n))
    elif kind == "repeat":
        W = W[np.sort(rng.integers(0, K, size=K))]
    elif kind == "zigzag":
        W = W + np.outer((-1.0) ** np.arange(K), rng.normal(scale=0.3, size=n))
    W = W - W[0]
    travel = np.max(np.sum(np.abs(np.diff(W, axis=0)), axis=0))
    if travel == 0.0:
        W = np.vstack([W[:1], W[:1] + rng.normal(size=n)])
        travel = np.max(np.abs(W[1] - W[0]))
    W = W * (rng.uniform(0.3, 3.0) / travel) + rng.uniform(-1.0, 1.0, n)
    if rng.uniform() < 0.2 and n == 7:
        v, a, j = FR3_V, np.full(7, FR3_A), np.full(7, FR3_J)
    else:
        v = rng.uniform(0.5, 3.0, n)
        a = v * rng.uniform(2.0, 10.0, n)
        j = a * rng.uniform(250.0, 1000.0, n)
    lower = upper = None
    if rng.uniform() < 0.2:  # position limits, some waypoints on them
        margin = float(rng.choice([0.0, 0.01]))
        lower, upper = W.min(axis=0) - margin, W.max(axis=0) + margin
    return kind, W, v, a, j, lower, upper


def run_family(seed, count):
    """Retime ``count`` random cases; assert the limits, and the ratio on C² paths; return the ratios.

    A path limited to the position limits (``limited_pieces`` > 0) is only C¹ at the ends
    of its limited pieces: its joint acceleration steps there at any speed, which a jerk
    limit allows only slowly, so the ratio to TOPP-RA (which passes with the step) is not
    asserted on those; their limits are. TOPP-RA alone finds no timing of some of them:
    where every joint turns at the same waypoint (all slopes limited to 0: a cusp of the
    path), its grid refinement does not reduce the predicted overshoot and the refined grid
    ends ill-conditioned (InfeasibleProblem); the jerk-limited retiming is checked there too.
    """
    rng = np.random.default_rng(seed)
    ratios = []
    for _ in range(count):
        kind, W, v, a, j, lower, upper = random_case(rng)
        timed = retime(W, v_max=v, a_max=a, j_max=j, lower=lower, upper=upper)
        check_stream(timed, W, v, a, j, lower=lower, upper=upper)
        try:
            reference = retime(W, v_max=v, a_max=a, lower=lower, upper=upper)
        except InfeasibleProblem:  # TOPP-RA alone, on a path with a cusp at a limited knot
            assert lower is not None and timed.info["limited_pieces"] > 0
            continue
        ratio = timed.duration / reference.duration
        if timed.info["limited_pieces"] == 0:
            assert ratio <= 1.10, (kind, W.shape, ratio)
            ratios.append(ratio)
    return np.array(ratios)


def test_random_paths_keep_every_limit_and_stay_near_the_optimum():
    ratios = run_family(seed=2201, count=45)
    assert np.median(ratios) < 1.05


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1, 11))
def test_random_paths_many(seed):
    run_family(seed=seed, count=100)  # 10 × 100 = 1,000 paths


def test_fr3_ten_waypoints_libfranka_changes_nothing():
    rng = np.random.default_rng(5)
    W = np.cumsum(rng.normal(scale=0.3, size=(10, 7)), axis=0)
    reference = retime(W, v_max=FR3_V, a_max=FR3_A)
    timed = retime(W, v_max=FR3_V, a_max=FR3_A, j_max=FR3_J)
    check_stream(timed, W, FR3_V, FR3_A, FR3_J)
    assert timed.duration <= 1.10 * reference.duration
    assert path_distance(timed.q, W) < 1e-9  # every sample on the path through the waypoints
    # TOPP-RA alone: its stream breaks the jerk limit, and libfranka's limiter changes it
    _, _, j, _ = controller_view(reference.q, reference.t[1] - reference.t[0])
    assert np.max(np.abs(j)) > FR3_J


def test_passes_through_every_waypoint():
    """The samples follow the path through all waypoints: each waypoint within one step of travel."""
    W = np.array([[0.0, 0.0], [0.5, 0.4], [0.1, 0.9], [0.6, 1.0]])
    timed = retime(W, v_max=1.0, a_max=5.0, j_max=2000.0)
    check_stream(timed, W, 1.0, 5.0, 2000.0)
    assert path_distance(timed.q, W) < 1e-9
    step = np.max(np.linalg.norm(np.diff(timed.q, axis=0), axis=1))
    for w in W:
        assert np.min(np.linalg.norm(timed.q - w, axis=1)) <= step


@pytest.mark.parametrize(
    ("L", "V", "A", "J"),
    [
        (1.0, 1.0, 10.0, 5000.0),  # cruise reached
        (0.05, 3.0, 10.0, 5000.0),  # acceleration-limited triangle
        (2.0, 0.5, 2.0, 100.0),  # long jerk ramps (A/J = 20 ms)
    ],
)
def test_one_joint_against_the_closed_form_optimum(L, V, A, J):
    """One joint, rest to rest: the time-optimal jerk-limited profile in closed form.

    With ramps τ = A/J (when A reaches its limit): the acceleration phase lasts
    T_a = V/A + A/J if the cruise is reached (L ≥ V (V/A + A/J)), and the duration is
    T = L/V + V/A + A/J; otherwise the bang-bang-with-ramps triangle T = A/J + √((A/J)² + 4L/A)
    (when L ≥ 2A³/J²). The stream may not be faster, and is within 3 % + 10 ms of it.
    """
    tau = A / J
    if L >= V * (V / A + tau):
        optimum = L / V + V / A + tau
    else:
        assert L >= 2 * A**3 / J**2
        optimum = tau + np.sqrt(tau**2 + 4 * L / A)
    W = np.array([[0.0], [L]])
    timed = retime(W, v_max=V, a_max=A, j_max=J)
    check_stream(timed, W, V, A, J)
    assert optimum - 1e-9 <= timed.duration <= optimum * 1.03 + 0.010


def test_a_coarse_step_and_a_fine_step():
    W = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.5], [0.8, 0.1, 0.2]])
    for dt in (1e-4, 4e-3):
        timed = retime(W, v_max=1.5, a_max=8.0, j_max=3000.0, dt=dt)
        check_stream(timed, W, 1.5, 8.0, 3000.0, dt=dt)


def test_record_and_reload(tmp_path):
    W = np.array([[0.0, 0.0], [0.4, 0.3], [0.9, -0.2]])
    timed = retime(W, v_max=1.0, a_max=6.0, j_max=3000.0)
    info = timed.info
    assert info["result_type"] == "RetimeInfo" and info["status"] == "solved"
    v, a, j, _ = controller_view(timed.q, DT)
    assert info["jerk_ratio"] >= np.max(np.abs(j)) / 3000.0 - 1e-12
    assert info["jerk_ratio"] <= 1.0 and info["velocity_ratio"] <= 1.0 and info["acceleration_ratio"] <= 1.0
    assert info["smoothing_width"] == pytest.approx(2 * 6.0 / 3000.0, rel=0.05)
    assert info["duration"] == timed.duration
    path = tmp_path / "jerk.npz"
    timed.save(path)
    loaded = type(timed).load(path)
    np.testing.assert_array_equal(loaded.q, timed.q)
    np.testing.assert_allclose(loaded.at(0.0123)[0], timed.at(0.0123)[0], rtol=0, atol=1e-12)


def test_without_jerk_limit_unchanged():
    """Without j_max the retiming is TOPP-RA's as before: no jerk fields, the step T / round(T / dt)."""
    W = np.array([[0.0], [1.0]])
    timed = retime(W, v_max=1.0, a_max=2.0)
    assert "jerk_ratio" not in timed.info and "smoothing_width" not in timed.info
    assert timed.info["duration"] == pytest.approx(1.5, rel=0.01)


@pytest.mark.parametrize("j_max", [0.0, -1.0, np.nan, [1.0, 2.0], "fast", 1e7])
def test_bad_jerk_limit(j_max):
    with pytest.raises(InvalidInput, match="j_max"):
        retime(np.array([[0.0], [1.0]]), v_max=1.0, a_max=1.0, j_max=j_max)


def test_three_waypoints_turning_on_both_limits():
    """A path out and back that turns on its lower limit and ends on its upper one (no j_max).

    The spline through three waypoints leaves the limits on both pieces; both get limited
    slopes, and the last round of limiting must still be checked (it used to raise
    NotConverged after limiting the second piece). Within the limits to 1e-12 rad.
    """
    W = np.array(  # a hairpin of the random family (seed 2201), on its limits
        [
            [0.6168389869752722, 0.28325351992506165, 0.8752570785532492, -0.20833132428395595],
            [0.5424819782216658, 0.2263592879218301, 0.724429025903863, -0.7191787866109424],
            [0.6136328221248867, 0.27679804703292527, 0.87953388275505, -0.21861193624978886],
        ]
    )
    lower, upper = W.min(axis=0), W.max(axis=0)
    for j_max in (None, 2000.0):
        timed = retime(W, v_max=1.0, a_max=5.0, j_max=j_max, lower=lower, upper=upper)
        assert timed.info["limited_pieces"] == 2
        assert np.all(timed.q >= lower - 1e-12) and np.all(timed.q <= upper + 1e-12)


# a near-collinear path that needs one repair (a TOPP-RA re-solve under a lowered cap)
WIGGLY = np.array(
    [
        [0.0002, 0.0017], [-0.0335, -0.027], [-0.0575, -0.0719], [-0.08, -0.107],
        [-0.1093, -0.1549], [-0.1409, -0.1805], [-0.1679, -0.2225], [-0.1998, -0.2523],
        [-0.2188, -0.2952], [-0.2483, -0.3294], [-0.2788, -0.3665], [-0.3023, -0.4006],
    ]
)  # fmt: skip


def test_a_repaired_stream_is_verified_and_an_unrepaired_one_refused(monkeypatch):
    import importlib

    import planner.timing.jerk as jerk
    from planner.errors import NotConverged

    # on the first grid of 10 segments per waypoint (before retime5) this stream needs the
    # repair; on 20 it is within its limits at once
    monkeypatch.setattr(importlib.import_module("planner.timing.retime"), "_PER_WAYPOINT", 10)
    timed = retime(WIGGLY, v_max=1.0, a_max=8.0, j_max=3000.0)
    assert timed.info["rounds"] > 1 and timed.info["solves"] > 1
    check_stream(timed, WIGGLY, 1.0, 8.0, 3000.0)
    monkeypatch.setattr(jerk, "_CAP_ROUNDS", 0)
    monkeypatch.setattr(jerk, "_DILATIONS", 0)
    with pytest.raises(NotConverged, match="worst ratio 1.0"):
        retime(WIGGLY, v_max=1.0, a_max=8.0, j_max=3000.0)


def test_a_long_motion_keeps_its_digits():
    """A 60 s motion: 61,000 samples of positions up to 30 rad, the jerk of their differences.

    Cruising at the velocity limit the controller's jerk is rounding noise only (the
    positions' rounding alone, ~1e-14 rad, is ~1e-4 rad/s³ in third differences at 1 kHz).
    """
    W = np.array([[0.0, 0.0], [30.0, -20.0]])
    timed = retime(W, v_max=0.5, a_max=5.0, j_max=2000.0)
    assert 60.0 < timed.duration < 62.0
    v, a, j, _ = controller_view(timed.q, DT)
    assert np.max(np.abs(v) / 0.5) <= LIMIT and np.max(np.abs(a) / 5.0) <= LIMIT
    assert np.max(np.abs(j) / 2000.0) <= LIMIT
    cruise = slice(len(j) // 4, 3 * len(j) // 4)
    assert np.max(np.abs(j[cruise])) < 1e-2
    np.testing.assert_array_equal(timed.q[-1], W[-1])


def test_trajectory_input_and_the_arm():
    import planner as pl

    arm = pl.robots.hoap2()
    q0, q1 = np.array([0.3, 0.2, 0.1, 0.8]), np.array([0.6, 0.1, 0.3, 1.2])
    path = pl.Trajectory(np.linspace(0, 1, 5), np.linspace(q0, q1, 5))
    timed = retime(path, v_max=1.0, a_max=4.0, j_max=1000.0, arm=arm)
    np.testing.assert_allclose(timed.x, arm.fk_batch(timed.q)[:, :3, 3])
    check_stream(timed, path.q, 1.0, 4.0, 1000.0, lower=arm.lower, upper=arm.upper)


def test_the_1khz_csv_is_the_stream_and_passes_the_limiter(tmp_path):
    """The CSV for a 1 kHz controller (planner.export.write, read back here) holds the stream itself.

    Its rows are the samples, 1 ms apart from 0; its positions are the samples to rounding,
    and as commands they keep every limit and pass libfranka's limiter unchanged.
    """
    import csv

    from planner import export

    rng = np.random.default_rng(7)
    W = np.cumsum(rng.normal(scale=0.3, size=(6, 7)), axis=0)
    timed = retime(W, v_max=FR3_V, a_max=FR3_A, j_max=FR3_J)
    export.write(timed, tmp_path / "fci.csv", rate=1000.0)
    with open(tmp_path / "fci.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))[1:]
    data = np.array(rows, dtype=float)
    assert len(data) == len(timed.t)
    np.testing.assert_allclose(data[:, 0], np.arange(len(data)) * DT, rtol=0, atol=1e-12)
    q = data[:, 1:8]
    assert np.max(np.abs(q - timed.q)) <= 1e-12
    v, a, j, _ = controller_view(q, DT)
    assert np.all(np.abs(v) <= FR3_V * LIMIT)
    assert np.all(np.abs(a) <= FR3_A * LIMIT) and np.all(np.abs(j) <= FR3_J * LIMIT)
    limited = rate_limited(q, FR3_V, np.full(7, FR3_A), np.full(7, FR3_J), DT)
    assert np.max(np.abs(limited - q)) <= 1e-12 * (1.0 + np.max(np.abs(q)))


@pytest.mark.parametrize("seed", [15, 61])
def test_a_band_far_below_the_acceleration_limit_is_met(seed):
    """Jerk limits far below the acceleration limits (A / J up to 2.4 s): libfranka's band binds.

    The band a_k ≤ (J / A)(V − v_{k−1}) is then ~0.3 rad/s² on a joint with A = 24 rad/s².
    Held out (two of 150 random walks, per-joint limits): an excess of 0.1 rad/s² over the band
    was measured relative to A (1.004), each repair dilated time by its square root, and after
    30 of them retime raised NotConverged (worst ratio 1.004). Now the stream keeps every limit.
    """
    rng = np.random.default_rng(seed)
    W = np.cumsum(rng.normal(scale=0.05, size=(10, 4)), axis=0)
    v_max = np.array([0.86, 0.94, 0.67, 4.24])
    a_max = np.array([2.14, 13.99, 24.2, 17.3])
    j_max = np.array([346.4, 11.04, 10.08, 22.03])
    timed = retime(W, v_max=v_max, a_max=a_max, j_max=j_max)
    check_stream(timed, W, v_max, a_max, j_max)
