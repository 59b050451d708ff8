"""CollisionModel.pair_distances: one clipped proxy distance and Jacobian row per exact pair.

Independent truths: the sphere-level rows of ``signed_distances`` (the minimum over each exact
pair's proxy pairs, clipped, must come out bit for bit, so the kernel's broad phase may skip only
rows that cannot count: that is its soundness test), its argmin row for J, central differences of
the pair distances themselves, and the NumPy reference for the compiled kernel.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_collision_distance import (
    SCENARIOS,
    _mixed_scene,
    configurations,
    model,
    panda,
    relative_errors,
    spherized,
    with_proxy,
)

from planner.collision import distance
from planner.collision.model import CollisionModel
from planner.errors import InvalidInput


def _expected(cm: CollisionModel, q: np.ndarray, far: float):
    """The clipped minimum, first argmin and its row, from every sphere-level row of signed_distances."""
    d_all, J_all = cm.signed_distances(q)
    d = np.full(len(cm.pairs), far)
    idx = np.full(len(cm.pairs), -1)
    J = np.zeros((len(cm.pairs), cm.arm.n))
    for e, pair in enumerate(cm.pairs):
        rows = d_all[pair.proxy]
        i = pair.proxy.start + int(np.argmin(rows))
        if rows.min() < far:
            d[e], idx[e], J[e] = rows.min(), i, J_all[i]
    return d, idx, J


def _near_contact(cm: CollisionModel, count: int, seed: int) -> np.ndarray:
    """Configurations where some pair is within 2 cm or penetrating (the broad phase's hard cases)."""
    Q = configurations(cm.arm, 40 * count, seed)
    near = [q for q in Q if cm.pair_distances(q)[0].min() < 0.02]
    return np.array(near[:count])


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pair_distances_are_the_clipped_minima_of_the_proxy_rows(scenario):
    cm = model(scenario, "own")
    Q = np.vstack([configurations(cm.arm, 25, 3), _near_contact(cm, 10, 4)])
    for far in (distance.FAR, np.inf, 0.05):
        for q in Q:
            d, J, idx = cm.pair_distances(q, far=far, return_index=True)
            de, ie, Je = _expected(cm, q, far)
            np.testing.assert_array_equal(d, de)  # the skipped rows could not count
            np.testing.assert_array_equal(idx, ie)
            np.testing.assert_allclose(J, Je, rtol=0, atol=1e-13)
            assert J.shape == (len(cm.pairs), cm.arm.n) and J.flags.f_contiguous
    assert np.any(d < 0.0) or np.any(cm.pair_distances(Q[-1])[0] < 0.02)


def test_compiled_pair_distances_equal_the_numpy_reference():
    cm = CollisionModel(with_proxy(panda(), spherized()), _mixed_scene(), margin=0.01)
    kernel = cm.kernel
    if kernel.lib is None:
        pytest.skip("no C compiler: the kernel runs its NumPy reference")
    ref = distance.Kernel(kernel.layout, None)
    for q in configurations(cm.arm, 30, 11):
        for far in (distance.FAR, np.inf):
            d, J, i = kernel.pair_distances(q, far)
            dr, Jr, ir = ref.pair_distances(q, far)
            np.testing.assert_allclose(d, dr, rtol=0, atol=1e-13)
            np.testing.assert_allclose(J, Jr, rtol=0, atol=1e-13)
            np.testing.assert_array_equal(i, ir)
            dn, Jn, _ = kernel.pair_distances(q, far, jacobian=False)
            assert Jn is None
            np.testing.assert_array_equal(dn, d)


@pytest.mark.parametrize("scenario", SCENARIOS[::3])
def test_pair_jacobian_against_central_differences(scenario):
    cm = model(scenario, "own")
    h = 1e-6
    errors = []
    for q in np.vstack([configurations(cm.arm, 15, 21), _near_contact(cm, 5, 22)]):
        d, J, idx = cm.pair_distances(q, far=np.inf, return_index=True)
        d_all, _ = cm.signed_distances(q)
        fd = np.zeros_like(J)
        for j in range(cm.arm.n):
            e = np.zeros(cm.arm.n)
            e[j] = h
            fd[:, j] = (cm.pair_distances(q + e, far=np.inf)[0] - cm.pair_distances(q - e, far=np.inf)[0]) / (
                2 * h
            )
        # a row whose minimizer is unique by far more than the step moves any distance
        for e, pair in enumerate(cm.pairs):
            rows = np.sort(d_all[pair.proxy])
            if len(rows) < 2 or rows[1] - rows[0] > 1e-4:
                errors.append(relative_errors(J[e : e + 1], fd[e : e + 1])[0])
    errors = np.array(errors)
    assert len(errors) > 500
    assert np.median(errors) <= 1e-6 and np.quantile(errors, 0.99) <= 1e-4


def test_pair_rows_bound_the_one_sided_derivative_from_above():
    """d_e ≤ d_{i_e} everywhere with equality at q: d_e(q + t v) − d_e(q) ≤ t J_e v + O(t²)."""
    cm = model("box_panda", "own")
    rng = np.random.default_rng(31)
    for q in configurations(cm.arm, 20, 30):
        d0, J0 = cm.pair_distances(q, far=np.inf)
        v = rng.normal(size=cm.arm.n)
        v /= np.linalg.norm(v)
        for t in (1e-3, 1e-5):
            d1, _ = cm.pair_distances(q + t * v, far=np.inf)
            assert np.all(d1 - d0 <= t * (J0 @ v) + 20.0 * t * t)


def test_far_pairs_are_clipped_with_a_zero_row():
    cm = model("bookshelf_small_panda", "own")
    q = configurations(cm.arm, 1, 41)[0]
    d, J, idx = cm.pair_distances(q, return_index=True)
    clipped = d == distance.FAR
    assert clipped.any() and (~clipped).any()
    assert np.all(idx[clipped] == -1) and not J[clipped].any()
    assert np.all(d <= distance.FAR)


@pytest.mark.parametrize("far", [0.0, -0.1, np.nan, "0.3", -np.inf, 1e9])
def test_a_bad_clip_is_refused(far):
    cm = model("box_panda", "own")
    with pytest.raises(InvalidInput, match="far"):
        cm.pair_distances(np.zeros(7), far=far)


def test_a_bad_configuration_is_refused():
    cm = model("box_panda", "own")
    with pytest.raises(InvalidInput, match="q"):
        cm.pair_distances(np.full(7, np.nan))
    with pytest.raises(InvalidInput, match="q"):
        cm.pair_distances(np.zeros(6))
