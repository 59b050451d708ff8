"""The built-in arms' capsule bodies (planner.robots.capsules) and their covering spheres.

Truths: points sampled in each capsule (in the volume and on the surface) lie in its spheres;
the spheres' boundary points are within the stated protrusion of the capsule (distance to the
axis segment, closed form); the model's verdicts agree with capsule distances computed here from
the joint frames (segment–segment distance, Ericson's clamping, minus both radii); the proxy
clearance never exceeds the exact one.
"""

from __future__ import annotations

import pickle

import numpy as np
import pinocchio as pin
import pytest

import planner as pl
from planner.collision.model import CollisionModel
from planner.collision.shapes import Shape
from planner.errors import InvalidInput
from planner.robots.capsules import PROTRUSION, CapsuleGeometry, capsule_between, covering_spheres

BUILT_IN = {
    "armar7": pl.robots.armar7,
    "hoap2": pl.robots.hoap2,
    "iiwa7": pl.robots.iiwa7,
    "iiwa14": pl.robots.iiwa14,
}


def _segment_point_distance(p, a, b):
    d = b - a
    t = np.clip(((p - a) @ d) / (d @ d), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * d), axis=-1)


def _segment_distance(p1, q1, p2, q2) -> float:
    """Distance between segments [p1, q1] and [p2, q2] (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    c, b = d1 @ r, d1 @ d2
    denom = a * e - b * b
    s = np.clip((b * f - c * e) / denom, 0.0, 1.0) if denom > 1e-14 else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, np.clip(-c / a, 0.0, 1.0)
    elif t > 1.0:
        t, s = 1.0, np.clip((b - c) / a, 0.0, 1.0)
    return float(np.linalg.norm((p1 + s * d1) - (p2 + t * d2)))


def _axis(shape: Shape, T: np.ndarray):
    """The capsule's axis ends in the base frame, for its joint frame's pose T."""
    h = 0.5 * shape.dims[1]
    P = T @ shape.pose
    return P[:3, 3] - h * P[:3, 2], P[:3, 3] + h * P[:3, 2]


def _capsule_clearance(arm, cm: CollisionModel, q) -> float:
    """The smallest distance of the model's self pairs, from the joint frames (pinocchio) here."""
    model = arm.model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    bodies = arm.geometry.bodies
    best = np.inf
    for pair in cm.pairs:
        A, B = bodies[pair.a], bodies[pair.b]
        (sa,), (sb,) = A.shapes, B.shapes
        a0, a1 = _axis(sa, data.oMi[A.joint].homogeneous)
        b0, b1 = _axis(sb, data.oMi[B.joint].homogeneous)
        best = min(best, _segment_distance(a0, a1, b0, b1) - sa.dims[0] - sb.dims[0])
    return best


@pytest.mark.parametrize("radius, length", [(0.05, 0.3), (0.13, 0.4), (0.01, 0.002), (0.02, 1.0)])
def test_covering_spheres_contain_the_capsule_and_stick_out_at_most_the_protrusion(radius, length):
    rng = np.random.default_rng(7)
    shape = capsule_between(rng.normal(size=3) * 0.2, rng.normal(size=3) * 0.2, radius)
    shape = Shape.capsule(radius, length, pose=shape.pose)
    C, R = covering_spheres(shape)
    a, b = _axis(shape, np.eye(4))
    # points of the capsule: uniform in a box around it, kept inside; and on its surface
    lo, hi = np.minimum(a, b) - radius, np.maximum(a, b) + radius
    P = rng.uniform(lo, hi, (40_000, 3))
    P = P[_segment_point_distance(P, a, b) <= radius]
    u = rng.normal(size=(20_000, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    z = (b - a) / np.linalg.norm(b - a)
    side = u - (u @ z)[:, None] * z  # the cylinder's side: unit vectors normal to the axis
    side /= np.linalg.norm(side, axis=1)[:, None]
    t = rng.uniform(0, 1, 20_000)[:, None]
    S = np.concatenate(
        [a + t * (b - a) + radius * side, a + radius * u[u @ z <= 0], b + radius * u[u @ z >= 0]]
    )
    assert np.allclose(_segment_point_distance(S, a, b), radius, atol=1e-12)  # on the surface
    for X in (P, S):
        inside = (np.linalg.norm(X[:, None] - C[None], axis=-1) <= R[None]).any(axis=1)
        assert inside.all()
    # and the radius is the least that does: 0.5 % smaller leaves surface points out
    assert not (np.linalg.norm(S[:, None] - C[None], axis=-1) <= 0.995 * R[None]).any(axis=1).all()
    # protrusion: every sphere boundary point is within PROTRUSION of the capsule
    B = (C[:, None] + R[:, None, None] * u[None, :4000]).reshape(-1, 3)
    assert np.max(_segment_point_distance(B, a, b) - radius) <= PROTRUSION + 1e-12


@pytest.mark.parametrize("name", sorted(BUILT_IN))
def test_built_in_arms_have_capsule_geometry_that_the_collision_model_checks(name):
    arm = BUILT_IN[name]()
    g = arm.geometry
    assert g is arm.geometry  # built once and kept
    assert all(s.kind == "capsule" for b in g.bodies for s in b.shapes)
    assert g.proxy is not None and np.all(g.proxy.inflation == 0)
    assert {b.joint for b in g.bodies} <= set(range(arm.n + 1))
    # every disabled pair is two bodies joined by joints only (no body on the joints between)
    joints = sorted(b.joint for b in g.bodies)
    for pair in g.disabled:
        a, b = sorted(g.bodies[g.body_index(x)].joint for x in pair)
        assert joints.index(b) == joints.index(a) + 1
    cm = CollisionModel(arm)
    rng = np.random.default_rng(11)
    Q = rng.uniform(arm.lower, arm.upper, (300, arm.n))
    verdicts = cm.in_collision_batch(Q)
    for q, hit in zip(Q, verdicts, strict=True):
        truth = _capsule_clearance(arm, cm, q)
        exact = cm.clearance(q)
        if abs(truth) > 1e-9:
            assert hit == (truth < 0.0)
        assert exact == pytest.approx(truth, abs=1e-6) or (truth <= 0 and exact <= 1e-6)
        d, _ = cm.proxy_distances(q)
        assert d.min() <= max(exact, 0.0) + 1e-9  # the proxy is conservative
        assert d.min() >= truth - 2 * PROTRUSION - 1e-9  # and tight: each side sticks out ≤ PROTRUSION


def test_shipped_starts_and_the_human_like_goal_are_free():
    armar, hoap = pl.robots.armar7(), pl.robots.hoap2()
    for arm, starts in (
        (armar, [(0, 45, -90, 60, 90, 0, 0), (-14.0, 8.1, -40.6, 62.0, 178.3, 11.9, 18.4)]),
        (hoap, [(10, 15, 0, 30), (60, 40, 60, 90), (0, -5, 0, 0)]),
    ):
        cm = CollisionModel(arm)
        for q in starts:
            assert cm.clearance(np.radians(q)) > 5e-3
    ik = pl.ik.ArmarIK(armar)
    T = armar.fk(np.radians([-14.0, 8.1, -40.6, 62.0, 178.3, 11.9, 18.4]))
    assert CollisionModel(armar).clearance(ik.humanlike(T)) > 0.05


def test_a_forearm_across_the_chest_meets_the_torso():
    arm = pl.robots.hoap2()
    cm = CollisionModel(arm)
    q = np.radians([0.0, 0.0, 90.0, 90.0])  # arm down, forearm turned inwards (+y) into the chest
    assert cm.in_collision(q)
    assert _capsule_clearance(arm, cm, q) < 0


def test_geometry_survives_pickling_and_new_limits():
    arm = pl.robots.armar7(l_u=0.25)
    again = pickle.loads(pickle.dumps(arm))
    assert [b.name for b in again.geometry.bodies] == [b.name for b in arm.geometry.bodies]
    narrow = arm.with_limits(upper=arm.upper - 0.1)
    assert narrow.geometry is arm.geometry
    assert arm.geometry.bodies[2].shapes[0].dims == pytest.approx((0.25 / 6, 0.25))


def test_bad_capsules_are_refused():
    with pytest.raises(InvalidInput, match="at least"):
        capsule_between((0, 0, 0), (0, 0, 0), 0.1)
    with pytest.raises(InvalidInput, match="capsule"):
        covering_spheres(Shape.box(0.1, 0.1, 0.1))
    with pytest.raises(InvalidInput, match="protrusion"):
        covering_spheres(capsule_between((0, 0, 0), (0, 0, 1), 0.1), protrusion=float("nan"))
    from planner.collision.bodies import Body

    def boxes():
        return (Body("b", 1, (Shape.box(0.1, 0.1, 0.1),)),), []

    def far():
        return (Body("b", 9, (capsule_between((0, 0, 0), (0, 0, 1), 0.1),)),), []

    with pytest.raises(InvalidInput, match="capsules only"):
        CapsuleGeometry(boxes).load()
    with pytest.raises(InvalidInput, match="beyond"):
        CapsuleGeometry(far).load(pl.robots.hoap2().model)
