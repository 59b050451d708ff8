"""CollisionModel.signed_distances: one proxy signed distance and Jacobian row per exact pair.

Independent truths: the rows of ``proxy_distances`` (every proxy pair, no pruning): the minimum
over each exact pair's proxy pairs, clipped, must come out bit for bit and its first argmin must
be the returned index, so the kernel's bounds may skip only rows that cannot attain the minimum
(the soundness test, on all 7 MotionBenchMaker scenarios with the arm's own conservative proxy,
on a scene of every solid kind, and on random small scenes); central differences of the per-pair
distances themselves (penetrating pairs included); Pinocchio's frame placements for the row at
coincident sphere centres; the min rule at a tie (the one-sided derivative of a minimum); and
the NumPy reference for the compiled kernel.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_collision_distance import (
    SCENARIOS,
    _chain_arm,
    _mixed_scene,
    _offset,
    _random_pose,
    configurations,
    model,
    panda,
    relative_errors,
    spherized,
    with_proxy,
)

import planner as pl
from planner.collision import ArmGeometry, Body, Scene, SceneObject, Shape, SphereProxy, distance
from planner.collision.model import CollisionModel
from planner.errors import InvalidInput

FARS = (np.inf, 0.3, 0.05)


def _expected(cm: CollisionModel, q: np.ndarray, far: float):
    """The clipped minimum, first argmin and its row, from every row of proxy_distances."""
    d_all, J_all = cm.proxy_distances(q)
    d = np.full(len(cm.pairs), far)
    idx = np.full(len(cm.pairs), -1)
    J = np.zeros((len(cm.pairs), cm.arm.n))
    for e, pair in enumerate(cm.pairs):
        rows = d_all[pair.proxy]
        i = pair.proxy.start + int(np.argmin(rows))
        if rows.min() < far:
            d[e], idx[e], J[e] = rows.min(), i, J_all[i]
    return d, idx, J


def _check_minima(cm: CollisionModel, Q: np.ndarray) -> None:
    for far in FARS:
        for q in Q:
            d, J, idx = cm.signed_distances(q, far=far, return_index=True)
            de, ie, Je = _expected(cm, q, far)
            np.testing.assert_array_equal(d, de)  # the skipped rows could not attain it
            np.testing.assert_array_equal(idx, ie)
            np.testing.assert_allclose(J, Je, rtol=0, atol=1e-13)
            assert J.shape == (len(cm.pairs), cm.arm.n) and J.flags.f_contiguous


def _near_contact(cm: CollisionModel, count: int, seed: int) -> np.ndarray:
    """Configurations where some pair is within 2 cm or penetrating (the bounds' hard cases)."""
    Q = configurations(cm.arm, 40 * count, seed)
    near = [q for q in Q if cm.signed_distances(q, far=0.3)[0].min() < 0.02]
    return np.array(near[:count])


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_signed_distances_are_the_minima_of_the_proxy_rows(scenario):
    cm = model(scenario, "own")
    Q = np.vstack([configurations(cm.arm, 20, 3), _near_contact(cm, 8, 4)])
    _check_minima(cm, Q)
    assert min(cm.signed_distances(q)[0].min() for q in Q) < 0.0  # penetrating pairs among them


def _motion(arm, count: int, seed: int, step: float = 0.02) -> np.ndarray:
    """Configurations along a random walk of small steps (the kernel starts from the last minimizers)."""
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(arm.lower, arm.upper)
    steps = rng.uniform(-step, step, size=(count, arm.n))
    return np.clip(q0 + np.cumsum(steps, axis=0), arm.lower, arm.upper)


@pytest.mark.parametrize("scenario", SCENARIOS[1::3])
def test_signed_distances_along_a_motion_are_the_minima_of_the_proxy_rows(scenario):
    """Steps of ≤ 0.02 rad: every call starts from the last call's minimizers, still exact."""
    cm = model(scenario, "own")
    _check_minima(cm, _motion(cm.arm, 40, 6))
    _check_minima(cm, np.vstack([_near_contact(cm, 1, 7)[0] + 0.003 * k for k in range(10)]))


def test_the_result_does_not_depend_on_the_previous_call():
    cm = model("cage_panda", "own")
    q = _near_contact(cm, 1, 8)[0]
    first = cm.signed_distances(q, return_index=True)
    for before in (q + 0.05, q - 0.1, configurations(cm.arm, 1, 9)[0], q):
        cm.signed_distances(before)
        for a, b in zip(cm.signed_distances(q, return_index=True), first, strict=True):
            np.testing.assert_array_equal(a, b)


@functools.cache
def _given_arm() -> pl.robots.Arm:
    mbm = Path(__file__).parent / "data" / "mbm" / "panda"
    return pl.robots.from_urdf(
        mbm / "panda.urdf", tip="panda_hand", srdf=mbm / "panda.srdf", spheres=mbm / "panda_spherized.urdf"
    )


def test_signed_distances_with_the_given_sphere_model():
    """The proxy from_urdf builds from panda_spherized.urdf (187 spheres: the self pairs' filter)."""
    cm = CollisionModel(_given_arm(), model("bookshelf_thin_panda", "own").scene)
    _check_minima(cm, np.vstack([configurations(cm.arm, 8, 21), _near_contact(cm, 4, 22)]))
    _check_minima(cm, _motion(cm.arm, 10, 23))


def test_signed_distances_with_objects_far_from_the_base():
    """Objects 60 to 90 m away beside near ones: the single-precision bounds' margin grows with them."""
    arm = with_proxy(panda(), spherized())
    near = model("box_panda", "own").scene.objects
    far = [
        SceneObject(f"far{k}", (Shape.box(2.0, 3.0, 1.0, pose=_offset(_random_pose(rng), centre)),))
        for k, (rng, centre) in enumerate(
            (np.random.default_rng(k), c)
            for k, c in enumerate(([60.0, 0, 0], [0, -75.0, 2.0], [50.0, 50.0, 40.0]))
        )
    ]
    cm = CollisionModel(arm, Scene([*near, *far]))
    _check_minima(cm, configurations(cm.arm, 12, 24))


def test_a_self_tie_returns_the_first_row():
    """Body 3's two spheres mirror each other about body 1's sphere: the self pair ties exactly."""
    bodies = [Body("b1", 1, (Shape.sphere(0.05),)), Body("b3", 3, (Shape.sphere(0.05),))]
    centres = [[0.25, 0.0, 0.0], [0.125, 0.0, -0.25], [0.375, 0.0, -0.25]]
    proxy = SphereProxy(np.array([0, 1, 1]), np.array(centres), np.array([0.03, 0.02, 0.02]), np.zeros(3))
    cm = CollisionModel(_chain_arm(bodies, proxy), None)
    q0 = np.zeros(3)
    d_all, _ = cm.proxy_distances(q0)
    assert d_all[0] == d_all[1]  # an exact tie
    d, _, idx = cm.signed_distances(q0, return_index=True)
    assert idx[0] == 0 and d[0] == d_all[0]
    _check_minima(cm, np.vstack([q0, configurations(cm.arm, 20, 25)]))


def test_signed_distances_on_every_solid_kind():
    """Boxes, spheres, cylinders, capsules, a convex and a non-convex mesh, a two-shape object."""
    cm = CollisionModel(with_proxy(panda(), spherized()), _mixed_scene())
    _check_minima(cm, configurations(cm.arm, 25, 5))
    _check_minima(cm, _motion(cm.arm, 25, 5))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_signed_distances_on_random_scenes(seed):
    """Random spheres on a 3-joint chain against random objects of one to three shapes."""
    rng = np.random.default_rng(seed)
    bodies = [Body(f"b{j}", j, (Shape.sphere(0.05),)) for j in (1, 2, 3)]
    count = rng.integers(1, 6, size=3)
    body = np.repeat(np.arange(3), count)
    proxy = SphereProxy(
        body,
        rng.uniform(-0.15, 0.15, (len(body), 3)),
        rng.uniform(0.01, 0.08, len(body)),
        np.zeros(len(body)),
    )
    arm = _chain_arm(bodies, proxy)
    kinds = [
        lambda p: Shape.box(*rng.uniform(0.05, 0.4, 3), pose=p),
        lambda p: Shape.sphere(rng.uniform(0.02, 0.2), pose=p),
        lambda p: Shape.cylinder(rng.uniform(0.02, 0.2), rng.uniform(0.05, 0.5), pose=p),
        lambda p: Shape.capsule(rng.uniform(0.02, 0.2), rng.uniform(0.05, 0.5), pose=p),
    ]
    objects = []
    for o in range(int(rng.integers(1, 4))):
        shapes = []
        for _ in range(int(rng.integers(1, 4))):
            pose = _offset(_random_pose(rng), rng.uniform(-0.6, 0.6, 3) + [0, 0, 0.5])
            shapes.append(kinds[int(rng.integers(len(kinds)))](pose))
        objects.append(SceneObject(f"o{o}", tuple(shapes)))
    cm = CollisionModel(arm, Scene(objects))
    _check_minima(cm, configurations(arm, 8, seed % 1000))
    _check_minima(cm, _motion(arm, 8, seed % 1000, step=0.05))


def _prismatic_chain_arm(bodies, proxy) -> pl.robots.Arm:
    """A chain z-revolute, x-prismatic (±0.3 m), y-revolute, 0.3 m apart, with the given bodies."""
    model = pin.Model()
    parent = 0
    for name, joint in (("j1", pin.JointModelRZ()), ("j2", pin.JointModelPX()), ("j3", pin.JointModelRY())):
        offset = np.array([0.0, 0.0, 0.1 if parent == 0 else 0.3])
        parent = model.addJoint(parent, joint, pin.SE3(np.eye(3), offset), name)
        model.appendBodyToJoint(parent, pin.Inertia(1.0, np.zeros(3), np.eye(3)), pin.SE3.Identity())
    model.lowerPositionLimit = np.array([-np.pi, -0.3, -np.pi])
    model.upperPositionLimit = np.array([np.pi, 0.3, np.pi])
    model.addFrame(
        pin.Frame("hand", parent, 0, pin.SE3(np.eye(3), np.array([0, 0, 0.2])), pin.FrameType.OP_FRAME)
    )
    return pl.robots.Arm(
        model, "hand", name="slider", geometry=ArmGeometry(tuple(bodies), frozenset(), proxy)
    )


def test_signed_distances_with_a_prismatic_joint():
    """The row of a prismatic joint (gᵀ u_j, the screw (0, u_j)) against proxy_distances' gᵀ J_c."""
    rng = np.random.default_rng(12)
    bodies = [Body(f"b{j}", j, (Shape.sphere(0.05),)) for j in (1, 2, 3)]
    body = np.repeat(np.arange(3), 3)
    proxy = SphereProxy(body, rng.uniform(-0.15, 0.15, (9, 3)), rng.uniform(0.01, 0.08, 9), np.zeros(9))
    arm = _prismatic_chain_arm(bodies, proxy)
    assert [j.revolute for j in arm.joints] == [True, False, True]
    objects = [
        SceneObject(
            f"o{k}", (Shape.box(0.1, 0.2, 0.3, pose=_offset(_random_pose(rng), [0.4 * k - 0.4, 0.3, 0.5])),)
        )
        for k in range(3)
    ]
    cm = CollisionModel(arm, Scene(objects))
    _check_minima(cm, configurations(arm, 12, 13))
    _check_minima(cm, _motion(arm, 8, 14, step=0.05))
    assert np.any(cm.signed_distances(configurations(arm, 1, 15)[0])[1][:, 1] != 0.0)  # the slider's column


def test_compiled_signed_distances_equal_the_numpy_reference():
    cm = CollisionModel(with_proxy(panda(), spherized()), _mixed_scene(), margin=0.01)
    kernel = cm.kernel
    if kernel.lib is None:
        pytest.skip("no C compiler: the kernel runs its NumPy reference")
    ref = distance.Kernel(kernel.layout, None)
    rows = np.array([3, 0, len(cm.pairs) - 1, 3], dtype=np.int32)
    for q in configurations(cm.arm, 30, 11):
        for far in (0.3, np.inf):
            d, J, i = kernel.pair_distances(q, far)
            dr, Jr, ir = ref.pair_distances(q, far)
            np.testing.assert_allclose(d, dr, rtol=0, atol=1e-13)
            np.testing.assert_allclose(J, Jr, rtol=0, atol=1e-13)
            np.testing.assert_array_equal(i, ir)
            dn, Jn, _ = kernel.pair_distances(q, far, jacobian=False)
            assert Jn is None
            np.testing.assert_array_equal(dn, d)
            ds, Js, is_ = kernel.exact_distances(q, far, rows, index=True)
            dsr, Jsr, isr = ref.exact_distances(q, far, rows, index=True)
            np.testing.assert_array_equal(ds, d[rows])
            np.testing.assert_array_equal(Js, J[rows])
            np.testing.assert_array_equal(is_, i[rows])
            np.testing.assert_allclose(dsr, ds, rtol=0, atol=1e-13)
            np.testing.assert_allclose(Jsr, Js, rtol=0, atol=1e-13)
            np.testing.assert_array_equal(isr, is_)


@pytest.mark.parametrize("scenario", SCENARIOS[::3])
def test_pair_jacobian_against_central_differences(scenario):
    """The issue's gradient must-show on the per-pair rows, penetrating pairs counted apart."""
    cm = model(scenario, "own")
    h = 1e-6
    errors, inside = [], []
    for q in np.vstack([configurations(cm.arm, 15, 21), _near_contact(cm, 8, 22)]):
        d, J = cm.signed_distances(q)
        d_all, _ = cm.proxy_distances(q)
        fd = np.zeros_like(J)
        for j in range(cm.arm.n):
            e = np.zeros(cm.arm.n)
            e[j] = h
            fd[:, j] = (cm.signed_distances(q + e)[0] - cm.signed_distances(q - e)[0]) / (2 * h)
        # a row whose minimizer is unique by far more than the step moves any distance
        for e, pair in enumerate(cm.pairs):
            rows = np.sort(d_all[pair.proxy])
            if len(rows) < 2 or rows[1] - rows[0] > 1e-4:
                errors.append(relative_errors(J[e : e + 1], fd[e : e + 1])[0])
                inside.append(d[e] < 0.0)
    errors, inside = np.array(errors), np.array(inside)
    assert len(errors) > 500 and inside.sum() >= 3
    assert np.median(errors) <= 1e-6 and np.quantile(errors, 0.99) <= 1e-4
    assert np.median(errors[inside]) <= 1e-6 and np.max(errors[inside]) <= 1e-4


def _centres(arm, proxy, q):
    """The sphere centres (S, 3) in the base frame, from Pinocchio's joint placements."""
    model, data = arm.model, arm.model.createData()
    pin.forwardKinematics(model, data, q)
    joints = [arm.geometry.bodies[b].joint for b in proxy.body]
    return np.array([data.oMi[j].act(c) for j, c in zip(joints, proxy.centers, strict=True)])


@pytest.mark.parametrize("extra", [False, True])
def test_coincident_centres_give_the_documented_row(extra):
    """Spheres of bodies 1 and 3 meet at q0 (the witness points coincide): the row is e_zᵀ ΔJ_c.

    With ``extra``, each body has a second sphere far from the other body, so the pair's
    minimum runs over four proxy pairs; without, the two bodies' bounding balls coincide too.
    """
    bodies = [Body("b1", 1, (Shape.sphere(0.05),)), Body("b3", 3, (Shape.sphere(0.05),))]
    centres = [[0.2, 0.0, 0.3], [0.2, 0.0, -0.3]]  # both (0.2, 0, 0.4) in the base frame at q0 = 0
    body, radii = [0, 1], [0.05, 0.04]
    if extra:
        centres += [[-0.1, 0.0, -0.05], [0.0, 0.0, 0.3]]
        body += [0, 1]
        radii += [0.02, 0.02]
    proxy = SphereProxy(np.array(body), np.array(centres), np.array(radii), np.zeros(len(body)))
    arm = _chain_arm(bodies, proxy)
    cm = CollisionModel(arm, None)
    q0 = np.zeros(3)
    (e,) = [k for k, p in enumerate(cm.pairs) if p.kind == "self"]
    d, J, idx = cm.signed_distances(q0, return_index=True)
    assert d[e] == pytest.approx(-0.09, abs=1e-15)
    pair = cm.proxy_pairs[idx[e]]
    assert (pair.a, pair.b) == (0, 1)
    h = 1e-7
    dJ = np.column_stack(
        [
            (_centres(arm, proxy, q0 + h * v)[0] - _centres(arm, proxy, q0 + h * v)[1])
            - (_centres(arm, proxy, q0 - h * v)[0] - _centres(arm, proxy, q0 - h * v)[1])
            for v in np.eye(3)
        ]
    ) / (2 * h)
    np.testing.assert_allclose(J[e], dJ[2], atol=1e-8)
    # the minimizer stays the same near q0, where its d = ‖Δc‖ − r is convex in Δc: the row is
    # a one-sided derivative from below along every direction
    for v in np.random.default_rng(13).normal(size=(100, 3)):
        t = 1e-6
        assert cm.signed_distances(q0 + t * v)[0][e] - d[e] >= t * J[e] @ v - 1e-13


def test_a_penetrating_sphere_has_the_row_of_the_nearest_face():
    """A sphere centre inside a box, nearest its −z face: d and J against central differences."""
    bodies = [Body("b3", 3, (Shape.sphere(0.05),))]
    proxy = SphereProxy(
        np.array([0, 0]), np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.25]]), np.array([0.05, 0.03]), np.zeros(2)
    )
    arm = _chain_arm(bodies, proxy)
    box = Shape.box(0.6, 0.4, 0.2, pose=_offset(np.eye(4), [0.05, 0.02, 0.7 + 0.07]))
    cm = CollisionModel(arm, Scene([SceneObject("box", (box,))]))
    q0 = np.array([0.02, -0.01, 0.03])
    d, J, idx = cm.signed_distances(q0, return_index=True)
    c = _centres(arm, proxy, q0)[0]
    assert d[0] == pytest.approx(-(c[2] - (0.77 - 0.1)) - 0.05, abs=1e-12)  # 3 cm inside, less r
    assert cm.proxy_pairs[idx[0]].a == 0
    h = 1e-7
    fd = [
        (cm.signed_distances(q0 + h * v)[0][0] - cm.signed_distances(q0 - h * v)[0][0]) / (2 * h)
        for v in np.eye(3)
    ]
    np.testing.assert_allclose(J[0], fd, atol=1e-7)


def test_a_tie_returns_the_first_row_and_bounds_the_one_sided_derivative():
    """Two spheres equally far above a box: i_e is the first; d_e(q + t v) − d_e(q) ≤ t J_e v + O(t²)."""
    bodies = [Body("b3", 3, (Shape.sphere(0.05),))]
    proxy = SphereProxy(
        np.array([0, 0]), np.array([[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]]), np.full(2, 0.04), np.zeros(2)
    )
    arm = _chain_arm(bodies, proxy)
    box = Shape.box(1.0, 1.0, 0.2, pose=_offset(np.eye(4), [0.0, 0.0, 0.4]))  # its top face at z = 0.5
    cm = CollisionModel(arm, Scene([SceneObject("box", (box,))]))
    q0 = np.zeros(3)
    d_all, J_all = cm.proxy_distances(q0)
    assert d_all[0] == d_all[1] == pytest.approx(0.7 - 0.5 - 0.04, abs=1e-15)  # an exact tie
    assert np.linalg.norm(J_all[0] - J_all[1]) > 0.1  # with different rows
    d, J, idx = cm.signed_distances(q0, return_index=True)
    assert idx[0] == 0 and d[0] == d_all[0]
    np.testing.assert_array_equal(J[0], J_all[0])
    for v in np.random.default_rng(5).normal(size=(50, 3)):
        for t in (1e-3, 1e-5):
            moved = cm.signed_distances(q0 + t * v)[0][0]
            assert moved - d[0] <= t * J[0] @ v + 10.0 * t * t
            assert moved - d[0] == pytest.approx(t * min(J_all @ v), abs=10.0 * t * t)


def test_the_default_is_unclipped_and_a_clip_gives_zero_rows():
    cm = model("bookshelf_small_panda", "own")
    q = configurations(cm.arm, 1, 41)[0]
    d, J, idx = cm.signed_distances(q, return_index=True)
    de, ie, _ = _expected(cm, q, np.inf)
    np.testing.assert_array_equal(d, de)
    assert d.max() > 0.3 and np.all(idx >= 0)
    dc, Jc, ic = cm.signed_distances(q, far=0.3, return_index=True)
    clipped = dc == 0.3
    assert clipped.any() and (~clipped).any()
    assert np.all(ic[clipped] == -1) and not Jc[clipped].any()
    np.testing.assert_array_equal(dc[~clipped], d[~clipped])
    np.testing.assert_array_equal(Jc[~clipped], J[~clipped])


def test_a_subset_of_pairs_comes_in_its_order():
    cm = model("box_panda", "own")
    q = configurations(cm.arm, 1, 42)[0]
    d, J, idx = cm.signed_distances(q, return_index=True)
    rows = [len(cm.pairs) - 1, 0, 7, 7]
    ds, Js, ids = cm.signed_distances(q, pairs=rows, return_index=True)
    np.testing.assert_array_equal(ds, d[rows])
    np.testing.assert_array_equal(Js, J[rows])
    np.testing.assert_array_equal(ids, idx[rows])
    assert Js.flags.f_contiguous
    d0, J0 = cm.signed_distances(q, pairs=np.zeros(0, dtype=int))
    assert d0.shape == (0,) and J0.shape == (0, 7)
    np.testing.assert_array_equal(cm.signed_distances(q)[0], d)  # the full form after a subset


@pytest.mark.parametrize("far", [0.0, -0.1, np.nan, "0.3", -np.inf, 1e9])
def test_a_bad_clip_is_refused(far):
    cm = model("box_panda", "own")
    with pytest.raises(InvalidInput, match="far"):
        cm.signed_distances(np.zeros(7), far=far)


def test_bad_configurations_and_pairs_are_refused():
    cm = model("box_panda", "own")
    for q in (np.full(7, np.nan), np.zeros(6), np.full(7, 1e7)):
        with pytest.raises(InvalidInput, match="q"):
            cm.signed_distances(q)
    for pairs in ([len(cm.pairs)], [-1], [0.5], [[0, 1]]):
        with pytest.raises(InvalidInput, match="exact pair"):
            cm.signed_distances(np.zeros(7), pairs=pairs)
