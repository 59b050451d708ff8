"""retime on families of held-out paths: limits by finite differences of the samples, every waypoint passed.

The paths a reviewer tries: random waypoints, random walks (a turn at every knot), collinear
paths with repeated waypoints, near-duplicate waypoints (offsets 10⁻⁹ to 10⁻⁵ rad), tiny moves;
per-joint limits over two decades. Independent truths: the finite differences of the samples
(not the sampler's q̇, q̈), the distance of each waypoint to the samples, and the lower bound
of any rest-to-rest motion through the waypoints (each joint's travel V_j: T ≥ V_j / v_j and
T ≥ 2 √(V_j / a_j) on each monotone stretch, so on the largest one).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.timing import retime


def _path(kind: int, K: int, n: int, rng: np.random.Generator) -> np.ndarray:
    if kind == 0:  # random waypoints
        return rng.uniform(-1.0, 1.0, (K, n))
    if kind == 1:  # a random walk: the path turns at every knot
        return np.cumsum(rng.normal(scale=0.05, size=(K, n)), axis=0)
    if kind == 2:  # collinear, with repeated waypoints (and back and forth along the line)
        u = np.concatenate([[0.0], rng.choice([0.0, 0.2, 0.5, 0.5, 1.0], K - 2), [1.0]])
        return np.outer(u, rng.uniform(-1.0, 1.0, n))
    if kind == 3:  # each waypoint followed by a near-duplicate
        W0 = rng.uniform(-1.0, 1.0, ((K + 1) // 2, n))
        W = np.repeat(W0, 2, axis=0)[:K]
        W[1::2] += 10.0 ** rng.uniform(-9, -5) * rng.normal(size=W[1::2].shape)
        return W
    return 10.0 ** rng.uniform(-8, -3) * np.cumsum(rng.normal(size=(K, n)), axis=0)  # a tiny move


def _monotone_stretches(x: np.ndarray) -> np.ndarray:
    """The lengths of the monotone stretches of the sequence x (its travel between reversals)."""
    d = np.diff(x)
    d = d[d != 0.0]
    if d.size == 0:
        return np.zeros(1)
    cuts = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1])) + 1
    return np.array([np.sum(np.abs(part)) for part in np.split(d, cuts)])


def _check(seed: int, kind: int, K: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    W = _path(kind, K, n, rng)
    v_max, a_max = 10.0 ** rng.uniform(-0.5, 1.0, n), 10.0 ** rng.uniform(-0.5, 1.5, n)
    length = float(np.sum(np.linalg.norm(np.diff(W, axis=0), axis=1)))
    if length <= 1e-11:
        return
    dt = 1e-3 if length > 1e-4 else 1e-6
    timed = retime(W, v_max=v_max, a_max=a_max, dt=dt)
    h = np.diff(timed.t)
    qd = np.diff(timed.q, axis=0) / h[:, None]
    qdd = np.diff(qd, axis=0) / h[1:, None]
    assert np.all(np.max(np.abs(qd), axis=0) <= 1.005 * v_max)
    assert np.all(np.max(np.abs(qdd), axis=0) <= 1.01 * a_max)
    np.testing.assert_array_equal(timed.q[0], W[0])
    np.testing.assert_array_equal(timed.q[-1], W[-1])
    # every waypoint within one step of travel of a sample (a dropped near-duplicate: 1e-6 of the path)
    step = float(np.max(np.linalg.norm(np.diff(timed.q, axis=0), axis=1)))
    for w in W:
        assert np.min(np.linalg.norm(timed.q - w, axis=1)) <= step + 1e-6 * length
    # no faster than any rest-to-rest motion through the waypoints allows
    bound = max(
        max(
            np.sum(np.abs(np.diff(W[:, j]))) / v_max[j],
            2.0 * np.sqrt(np.max(_monotone_stretches(W[:, j])) / a_max[j]),
        )
        for j in range(n)
    )
    assert timed.duration >= 0.999 * bound - 2 * dt


_CASES = dict(
    seed=st.integers(0, 2**32 - 1),
    kind=st.integers(0, 4),
    K=st.sampled_from([2, 3, 5, 10, 30]),
    n=st.integers(1, 7),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**_CASES)
def test_retime_family(seed, kind, K, n):
    _check(seed, kind, K, n)


@pytest.mark.slow
@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**_CASES)
def test_retime_family_many(seed, kind, K, n):
    _check(seed, kind, K, n)
