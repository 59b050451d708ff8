"""planner.collision.attached.attach: a held object as a body of the arm, checked against truths here.

* **containment**: points sampled on and inside the object's exact shape (a cylinder, written
  here from its radius, length and pose) lie inside the union of its proxy spheres;
* **placement**: the object's body follows the hand: its shape placed by Pinocchio's joint
  frame (``oMi``) equals the hand pose times its hand-frame pose, at random configurations;
* **distances**: the model's exact distance of the held object to a box, against coal's
  distance of the same primitives placed by forward kinematics here;
* **pairs**: no pair object–hand (the bodies on the last joint) is checked, every other link is.
"""

from __future__ import annotations

import functools

import coal
import numpy as np
import pinocchio as pin
import pytest
from test_planning import panda

from planner.collision import CollisionModel, Scene, Shape
from planner.collision.attached import attach
from planner.errors import InvalidInput

#: A can in the hand frame: 12 cm long, radius 3 cm, its axis along the hand's x, 10 cm out.
CAN = np.eye(4)
CAN[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
CAN[:3, 3] = [0.0, 0.0, 0.10]


@functools.cache
def held():
    return attach(panda(), [Shape("cylinder", (0.03, 0.12), CAN, "can")], name="can")


def _cylinder_points(rng, n: int) -> np.ndarray:
    """Points (n, 3) on the surface and inside of the can, in the hand frame."""
    r = 0.03 * np.sqrt(rng.uniform(0.0, 1.0, n))
    r[: n // 2] = 0.03  # half on the side wall
    phi = rng.uniform(0.0, 2 * np.pi, n)
    z = rng.uniform(-0.06, 0.06, n)
    z[: n // 8] = 0.06  # and some on the caps' rims
    local = np.c_[r * np.cos(phi), r * np.sin(phi), z]
    return local @ CAN[:3, :3].T + CAN[:3, 3]


def test_the_proxy_spheres_contain_the_object():
    arm = held()
    g = arm.geometry
    index = len(g.bodies) - 1
    mine = g.proxy.body == index
    assert g.bodies[index].joint == arm.n and mine.sum() >= 1
    P = _cylinder_points(np.random.default_rng(0), 20_000)
    # body frame = joint n's frame: the hand frame is at tip_placement there
    inside = P @ arm.tip_placement[:3, :3].T + arm.tip_placement[:3, 3]
    C, R = g.proxy.centers[mine], g.proxy.radii[mine]
    d = np.linalg.norm(inside[:, None, :] - C[None], axis=2) - R[None]
    assert np.all(d.min(axis=1) <= 1e-9)
    # the arm's own spheres are kept as they were
    np.testing.assert_array_equal(g.proxy.radii[~mine], panda().geometry.proxy.radii)


def test_the_object_moves_with_the_hand():
    arm = held()
    model = arm.model
    data = model.createData()
    body = arm.geometry.bodies[-1]
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(arm.lower, arm.upper)
        pin.forwardKinematics(model, data, q)
        frame = data.oMi[arm.n].homogeneous
        np.testing.assert_allclose(frame @ body.shapes[0].pose, arm.fk(q) @ CAN, atol=1e-12)


def test_the_exact_distance_of_the_held_object_is_coals():
    arm = held()
    box = np.eye(4)
    box[:3, 3] = [0.55, 0.0, 0.35]
    scene = Scene.from_table(
        {"box": [{"name": "block", "size": [0.1, 0.3, 0.3], "position": box[:3, 3].tolist()}]}
    )
    model = CollisionModel(arm, scene)
    pair = next(k for k, p in enumerate(model.pairs) if set(p.names) == {"can", "block"})
    rng = np.random.default_rng(2)
    checked = 0
    for _ in range(40):
        q = np.clip(arm.lower + rng.uniform(0.2, 0.8, arm.n) * (arm.upper - arm.lower), arm.lower, arm.upper)
        T = arm.fk(q) @ CAN
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        want = coal.distance(
            coal.Cylinder(0.03, 0.12),
            coal.Transform3s(T[:3, :3], T[:3, 3]),
            coal.Box(0.1, 0.3, 0.3),
            coal.Transform3s(np.eye(3), box[:3, 3]),
            req,
            res,
        )
        got = model.pair_lower_bounds(q, threshold=np.inf)[pair]
        if want > 0:
            assert got == pytest.approx(want, abs=1e-5)  # two GJK runs
            checked += 1
    assert checked >= 10


def test_the_hand_is_not_checked_against_the_object_and_the_other_links_are():
    arm = held()
    model = CollisionModel(arm, None)
    hand = {b.name for b in arm.geometry.bodies if b.joint == arm.n and b.name != "can"}
    with_can = [set(p.names) - {"can"} for p in model.pairs if "can" in p.names]
    partners = set().union(*with_can)
    assert hand and not partners & hand
    links = {b.name for b in arm.geometry.bodies if b.shapes and b.joint < arm.n - 1}
    assert links <= partners | {b for b in links if frozenset((b, "can")) in arm.geometry.disabled}
    assert "panda_link5" in partners


def test_attach_refuses_bad_input():
    arm = panda()
    shape = Shape("sphere", (0.02,), np.eye(4), "s")
    with pytest.raises(InvalidInput, match="already has a body"):
        attach(arm, [shape], name="panda_hand")
    with pytest.raises(InvalidInput, match="Shape objects"):
        attach(arm, [], name="x")
    with pytest.raises(InvalidInput, match="no arm bodies"):
        attach(arm, [shape], name="x", allowed=["nope"])
