"""The planner's screens and evaluations against independent truths.

* ``Segments.hits`` at a larger proxy margin: what it refuses is closer than that margin and
  what it passes is free at the model's margin, on this file's own Pinocchio + coal check of the
  URDF meshes (tests/test_planning.py's ``Independent``);
* ``Segments.reach`` (the first points screened before the rest) against the first contact of
  one batch of every screen point, written here;
* ``ClearanceQP.proxy_distances`` (no Jacobians) against the distances of the model's
  ``proxy_distances``, and the Jacobians the optimizer keeps against finite differences.
"""

from __future__ import annotations

import numpy as np
from test_planning import independent, panda, request

from planner.collision.model import CollisionModel
from planner.planning.optimize import ClearanceQP
from planner.planning.segments import FIRST_SCREEN, Segments


def _near_configurations(model: CollisionModel, start: np.ndarray, count: int, seed: int) -> np.ndarray:
    """Configurations about the start (±1.2 rad), clipped to the limits."""
    arm = model.arm
    rng = np.random.default_rng(seed)
    return np.clip(start + rng.uniform(-1.2, 1.2, (count, arm.n)), arm.lower, arm.upper)


def test_hits_at_a_larger_margin_refuses_only_closer_and_passes_only_free():
    scene, start, _ = request("bookshelf_small", 2)
    model = CollisionModel(panda(), scene)
    seg = Segments(model)
    check = independent(scene)
    Q = _near_configurations(model, start, 60, seed=4)
    wide = 0.01
    hit = seg.hits(Q, margin=wide)
    assert hit.any() and (~hit).any()  # both verdicts occur
    for q, h in zip(Q, hit, strict=True):
        if h:  # refused: some pair closer than the screen's margin (coal's tolerance aside)
            assert check.closer_than(q, wide + 1e-6)
        else:  # passed: free at the model's margin
            assert not check.closer_than(q, model.margin)
    # at the model's own margin it is the model's exact check
    np.testing.assert_array_equal(seg.hits(Q), model.in_collision_batch(Q))


def test_reach_is_the_point_before_the_first_contact_of_all_screen_points():
    scene, start, _ = request("box", 1)
    model = CollisionModel(panda(), scene)
    seg = Segments(model)
    rng = np.random.default_rng(8)
    arm = model.arm
    seen = set()
    A = _near_configurations(model, start, 40, seed=9)
    for a in A[~model.in_collision_batch(A)]:
        b = np.clip(a + rng.uniform(-1.5, 1.5, arm.n), arm.lower, arm.upper)
        count = max(1, int(np.ceil(np.max(np.abs(b - a)) / seg.resolution)))
        s = np.linspace(0.0, 1.0, count + 1)[1:]
        contact = np.flatnonzero(model.in_collision_batch(a + s[:, None] * (b - a)))
        expected = 1.0 if contact.size == 0 else (0.0 if contact[0] == 0 else s[contact[0] - 1])
        assert seg.reach(a, b) == expected
        seen.add("free" if contact.size == 0 else ("first" if contact[0] < FIRST_SCREEN else "later"))
    assert seen == {"free", "first", "later"}  # each branch of the staged screen was taken


def test_proxy_distances_and_the_kept_jacobians():
    scene, start, goal = request("box", 1)
    model = CollisionModel(panda(), scene)
    K = 8
    qp = ClearanceQP(model, K, start, goal, clearance=0.005)
    rng = np.random.default_rng(2)
    U = rng.normal(0.0, 5.0, (K - 1, model.arm.n))
    Qs = qp.positions(U)
    d = qp.proxy_distances(Qs)
    for m in (0, len(Qs) // 2, len(Qs) - 1):
        np.testing.assert_array_equal(d[m], model.proxy_distances(Qs[m])[0])
    qp.required(d)
    _, d_kept, J_kept = qp._candidates(U)
    kept = qp._cand
    assert kept is not None and 0 < kept.size < d.shape[1]
    np.testing.assert_array_equal(d_kept, d[:, kept])
    # the Jacobians of the kept pairs: central differences of the distances at one sample
    m, eps = 3, 1e-6
    fd = np.stack(
        [
            (qp.proxy_distances(Qs[m : m + 1] + eps * e)[0] - qp.proxy_distances(Qs[m : m + 1] - eps * e)[0])
            / (2 * eps)
            for e in np.eye(model.arm.n)
        ],
        axis=1,
    )[kept]
    smooth = np.abs(d_kept[m]) > 1e-3
    np.testing.assert_allclose(J_kept[m][smooth], fd[smooth], atol=1e-5)
