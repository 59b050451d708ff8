"""The clearance certificate against an analytic model whose exact distances are closed forms.

The arm: three revolute joints (and a variant with a prismatic one) whose bodies are spheres;
the scene: spheres and rotated boxes. Exact distances are closed forms (sphere–sphere:
‖c₁ − c₂‖ − r₁ − r₂; sphere–box: the distance of the centre to the box, by clamping in the box
frame, minus the radius; negative inside), computed on frames from Pinocchio for the model the
certificate calls and from a NumPy FK written here for the 10 kHz resampling (checked against
each other). Truths: the dense resampling of ``trajectory.at(t)``, refined by a bounded scalar
minimization around its smallest sample; finite differences of point positions for the
displacement weights.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

import planner as pl
from planner.collision import ArmGeometry, Body, Shape
from planner.collision.certificate import Certificate, certify, displacement_weights
from planner.polynomial import KnotStates
from planner.robots.arm import Arm
from planner.robots.chains import model_from_axes


class Pair(NamedTuple):
    kind: str
    a: int
    b: int
    names: tuple[str, str]


def _frames_pin(arm: Arm, q: np.ndarray, model=None, data=None) -> np.ndarray:
    """Joint frame poses (n + 1, 4, 4), frame 0 the base, from Pinocchio."""
    if model is None:
        model = arm.model
        data = model.createData()
    pin.forwardKinematics(model, data, q)
    return np.array([data.oMi[j].homogeneous for j in range(model.njoints)])


def _frames_np(arm: Arm, Q: np.ndarray) -> np.ndarray:
    """The same for many configurations (M, n + 1, 4, 4), written out (Rodrigues / translation)."""
    M = Q.shape[0]
    T = np.broadcast_to(np.eye(4), (M, 4, 4)).copy()
    out = [T.copy()]
    for j, joint in enumerate(arm.joints):
        u = joint.axis
        motion = np.broadcast_to(np.eye(4), (M, 4, 4)).copy()
        if joint.revolute:
            K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
            s, c = np.sin(Q[:, j])[:, None, None], np.cos(Q[:, j])[:, None, None]
            motion[:, :3, :3] = np.eye(3) + s * K + (1 - c) * (K @ K)
        else:
            motion[:, :3, 3] = Q[:, j, None] * u
        T = T @ joint.placement @ motion
        out.append(T.copy())
    return np.stack(out, axis=1)


def _sphere_box(center: np.ndarray, radius: float, box: Shape) -> np.ndarray:
    """Signed distance (M,) of spheres (M, 3) of one radius to a box (negative inside)."""
    R, t = box.pose[:3, :3], box.pose[:3, 3]
    local = (center - t) @ R
    half = 0.5 * np.array(box.dims)
    outside = np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=1)
    inside = np.minimum(np.max(np.abs(local) - half, axis=1), 0.0)
    return outside + inside - radius


class AnalyticModel:
    """The certificate's model interface with exact closed-form distances (spheres, boxes)."""

    def __init__(self, arm: Arm, objects: list[Shape], *, margin: float = 0.0):
        geometry = arm.geometry
        self.arm = arm
        self._pin = arm.model
        self._data = self._pin.createData()
        self.objects, self.margin = objects, margin
        bodies = geometry.bodies
        pairs = [
            Pair("world", a, o, (body.name, obj.name))
            for a, body in enumerate(bodies)
            if body.shapes
            for o, obj in enumerate(objects)
        ]
        pairs += [Pair("self", a, b, (bodies[a].name, bodies[b].name)) for a, b in geometry.self_pairs()]
        self.pairs = tuple(pairs)

    def _spheres(self, frames: np.ndarray, body: int) -> list[tuple[np.ndarray, float]]:
        """World centres (M, 3) and radius of each sphere of a body, frames (M, n + 1, 4, 4)."""
        b = self.arm.geometry.bodies[body]
        T = frames[:, b.joint]
        return [((T @ s.pose[:, 3])[:, :3], s.dims[0]) for s in b.shapes]

    def distances(self, frames: np.ndarray) -> np.ndarray:
        """Exact distances (M, E) of every pair at frames (M, n + 1, 4, 4)."""
        out = np.empty((frames.shape[0], len(self.pairs)))
        for e, pair in enumerate(self.pairs):
            spheres = self._spheres(frames, pair.a)
            if pair.kind == "world":
                obj = self.objects[pair.b]
                if obj.kind == "box":
                    d = [_sphere_box(c, r, obj) for c, r in spheres]
                else:
                    d = [np.linalg.norm(c - obj.pose[:3, 3], axis=1) - r - obj.dims[0] for c, r in spheres]
            else:
                other = self._spheres(frames, pair.b)
                d = [np.linalg.norm(c - c2, axis=1) - r - r2 for c, r in spheres for c2, r2 in other]
            out[:, e] = np.min(d, axis=0)
        return out

    def pair_lower_bounds(self, q, *, threshold=None):
        return self.distances(_frames_pin(self.arm, np.asarray(q), self._pin, self._data)[None])[0]

    def clearance(self, Q: np.ndarray) -> np.ndarray:
        """Exact clearance (M,) at configurations (M, n), by the NumPy FK."""
        return self.distances(_frames_np(self.arm, Q)).min(axis=1)


def _arm(prismatic: bool = False) -> tuple[Arm, ArmGeometry]:
    """(arm, its geometry): joints z, y, y (or z, prismatic x, y), sphere bodies on frames 0 … 3."""
    if prismatic:
        model = pin.Model()
        parent = model.addJoint(0, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0, 0, 0.2])), "j1")
        parent = model.addJoint(
            parent,
            pin.JointModelPX(),
            pin.SE3(np.eye(3), np.array([0, 0, 0.1])),
            "j2",
            np.ones(1),
            np.ones(1),
            np.array([-0.1]),
            np.array([0.3]),
        )
        parent = model.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.3, 0, 0])), "j3")
        model.lowerPositionLimit = np.array([-3.0, -0.1, -3.0])
        model.upperPositionLimit = np.array([3.0, 0.3, 3.0])
        model.addFrame(
            pin.Frame("tip", parent, 0, pin.SE3(np.eye(3), np.array([0.3, 0, 0])), pin.FrameType.OP_FRAME)
        )
    else:
        z, y = np.array([0.0, 0, 1]), np.array([0.0, 1, 0])
        joints = [
            ("j1", np.array([0, 0, 0.2]), z),
            ("j2", np.array([0, 0, 0.1]), y),
            ("j3", np.array([0.4, 0, 0]), y),
        ]
        model = model_from_axes(joints, np.full(3, -3.0), np.full(3, 3.0), tip_offset=np.array([0.3, 0, 0]))

    def at(*xyz):
        T = np.eye(4)
        T[:3, 3] = xyz
        return T

    bodies = (
        Body("base", 0, (Shape.sphere(0.08, pose=at(0, 0, 0.05)),)),
        Body("shoulder", 1, (Shape.sphere(0.05, pose=at(0, 0, 0.05)),)),
        Body("upper", 2, tuple(Shape.sphere(0.05, pose=at(x, 0, 0)) for x in (0.1, 0.2, 0.3))),
        Body("fore", 3, tuple(Shape.sphere(0.04, pose=at(x, 0.01, 0)) for x in (0.1, 0.2, 0.3))),
    )
    disabled = {frozenset(p) for p in (("base", "shoulder"), ("shoulder", "upper"), ("upper", "fore"))}
    geometry = ArmGeometry(bodies, frozenset(disabled))
    return Arm(model, "tip" if prismatic else "hand", name="test3", geometry=geometry), geometry


def _box(rng, center, size) -> Shape:
    R = pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, center
    return Shape.box(*size, pose=T, name=f"box{rng.integers(1000)}")


def _true_minimum(model: AnalyticModel, traj: pl.Trajectory, rate: float = 1e4):
    """(dense minimum at `rate` Hz, that refined by a bounded scalar search, its samples (M,))."""
    t = np.linspace(traj.t[0], traj.t[-1], max(int(traj.duration * rate), 1) + 1)
    clearance = model.clearance(traj.at(t)[0])
    k = int(np.argmin(clearance))
    lo, hi = t[max(k - 1, 0)], t[min(k + 1, len(t) - 1)]
    refined = clearance[k]
    if hi > lo:
        res = minimize_scalar(
            lambda s: model.clearance(traj.at(np.array([s]))[0])[0],
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-10},
        )
        refined = min(refined, float(res.fun))
    return float(clearance.min()), refined, clearance


def test_the_two_forward_kinematics_agree():
    rng = np.random.default_rng(0)
    for prismatic in (False, True):
        arm, _ = _arm(prismatic)
        Q = rng.uniform(arm.lower, arm.upper, (20, 3))
        np.testing.assert_allclose(_frames_np(arm, Q), np.array([_frames_pin(arm, q) for q in Q]), atol=1e-12)


@pytest.mark.parametrize("prismatic", [False, True])
def test_displacement_weights_bound_every_point_speed(prismatic):
    """|∂p/∂q_j| of each pair's moving points (seen from the other side) ≤ W[e, j], by central differences.

    Sphere centres and points on the sphere surfaces (the solid's farthest points), at random
    configurations within the box the weights are given.
    """
    arm, geometry = _arm(prismatic)
    model = AnalyticModel(arm, [Shape.sphere(0.1, pose=np.eye(4), name="ball")])
    rng = np.random.default_rng(1)
    low, high = arm.lower.copy(), arm.upper.copy()
    W = displacement_weights(model, low, high)
    dirs = rng.normal(size=(12, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    h, worst = 1e-6, 0.0
    for q in rng.uniform(low, high, (60, 3)):
        for j in range(3):
            dq = np.zeros(3)
            dq[j] = h
            F = _frames_np(arm, np.stack([q + dq, q - dq]))
            for e, pair in enumerate(model.pairs):
                moving = (
                    pair.a
                    if pair.kind == "world"
                    else max(pair.a, pair.b, key=lambda i: geometry.bodies[i].joint)
                )
                fixed = (
                    None
                    if pair.kind == "world"
                    else min(pair.a, pair.b, key=lambda i: geometry.bodies[i].joint)
                )
                body = geometry.bodies[moving]
                for s in body.shapes:
                    local = s.pose[:3, 3] + s.dims[0] * np.vstack([np.zeros(3), dirs])
                    P = np.c_[local, np.ones(len(local))].T
                    world = [F[k, body.joint] @ P for k in range(2)]
                    if fixed is not None:  # seen from the other body's frame
                        m = geometry.bodies[fixed].joint
                        world = [np.linalg.inv(F[k, m]) @ world[k] for k in range(2)]
                    speed = np.linalg.norm(world[0][:3] - world[1][:3], axis=0) / (2 * h)
                    worst = max(worst, float(np.max(speed / np.maximum(W[e, j], 1e-300) - 1.0)))
                    assert np.all(speed <= W[e, j] * (1 + 1e-6) + 1e-9), (e, j, speed.max(), W[e, j])
    assert worst > -0.5  # the bound is not loose by more than 2× at its tightest point


def _sampled_motion(rng, arm, duration, samples):
    t = np.linspace(0.0, duration, samples)
    q = np.cumsum(rng.normal(scale=0.6, size=(samples, arm.n)), axis=0) * 0.5 + rng.uniform(-1, 1, arm.n)
    return pl.Trajectory(t, np.clip(q, arm.lower, arm.upper))


def _cubic_motion(rng, arm, duration, knots):
    """A rest-to-rest knot-state cubic: random jerks integrated exactly, kept by the Trajectory."""
    h = duration / (knots - 1)
    n = arm.n
    u = rng.normal(scale=20.0, size=(knots - 1, n))
    q, v, a = [rng.uniform(-1, 1, n)], [np.zeros(n)], [np.zeros(n)]
    for k in range(knots - 1):
        q.append(q[-1] + h * v[-1] + h**2 / 2 * a[-1] + h**3 / 6 * u[k])
        v.append(v[-1] + h * a[-1] + h**2 / 2 * u[k])
        a.append(a[-1] + h * u[k])
    states = KnotStates(np.array(q), np.array(v), np.array(a), u, duration)
    return pl.Trajectory(states.times, states.q, qd=states.qd, qdd=states.qdd, cubic=states)


def _scene(rng, count):
    objects = []
    for i in range(count):
        center = rng.uniform([-0.7, -0.7, -0.2], [0.7, 0.7, 0.8])
        if rng.random() < 0.5:
            objects.append(_box(rng, center, rng.uniform(0.01, 0.3, 3)))
        else:
            objects.append(Shape.sphere(rng.uniform(0.02, 0.15), pose=_at(center), name=f"ball{i}"))
    return objects


def _at(p):
    T = np.eye(4)
    T[:3, 3] = p
    return T


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.sampled_from([0.0, 0.01]), st.booleans())
def test_ok_means_no_contact_at_10_khz_and_the_bound_is_never_above_the_minimum(
    seed, cubic, margin, prismatic
):
    """The must-show property: for motions certify calls ok, no contact in a 10 kHz resampling.

    For every motion: min_clearance ≤ the true minimum (dense, refined), and within tol (+ the
    sampling error) of it; a refusal names a time where the dense resampling comes within the
    margin, or where the bound could not be carried.
    """
    rng = np.random.default_rng(seed)
    arm, geometry = _arm(prismatic)
    model = AnalyticModel(arm, _scene(rng, int(rng.integers(1, 4))), margin=margin)
    traj = _cubic_motion(rng, arm, 1.0, 6) if cubic else _sampled_motion(rng, arm, 1.0, 6)
    cert = certify(model, traj, tol=2e-3)
    dense, refined, clearance = _true_minimum(model, traj)
    assert cert.min_clearance <= max(refined, 0.0) + 1e-12  # the clearance is unsigned: 0 in contact
    # tight: within tol of the minimum, less the 10 kHz sampling error (the fastest point's
    # speed, bounded by the weights, over half a step; 2× for the speed between the samples)
    t = np.linspace(traj.t[0], traj.t[-1], len(clearance))
    low, high = traj.polynomial.ranges()
    W = displacement_weights(model, low.min(axis=0), high.max(axis=0))
    speed = float(np.max(np.abs(traj.at(t)[1]) @ W.T))
    if cert.min_clearance > 0:  # a bound ≤ 0 (contact not excluded) ends the sweep: no tightness
        assert cert.min_clearance >= dense - cert.tol - 2 * speed * 0.5e-4
    if cert.ok:
        assert np.all(clearance >= margin), float(clearance.min())
        assert cert.t_fail is None and cert.reason == ""
    else:
        assert cert.t_fail is not None and cert.reason
    _check_windows(cert, traj)


def _check_windows(cert: Certificate, traj: pl.Trajectory) -> None:
    w = cert.windows
    assert w[0, 0] == traj.t[0]
    assert w[-1, 1] == traj.t[-1] or cert.min_clearance <= 0  # to the end, or stopped at a bound ≤ 0
    np.testing.assert_array_equal(w[1:, 0], w[:-1, 1])  # contiguous
    assert np.all(w[:, 1] >= w[:, 0])
    assert cert.min_clearance == cert.window_bounds.min()


def test_a_box_thinner_than_a_sample_step_is_refused():
    """Joint 1 swings the arm 2 rad in 1 s, sampled every 0.25 s; a 4 mm plate stands between samples.

    Every sample is clear of it by centimetres (checked), the motion passes through it
    (the 10 kHz resampling shows the contact), and the certificate refuses before the contact.
    """
    arm, geometry = _arm()
    angle = 0.75  # a radial plate 0.35 … 0.75 m out, between the samples at θ1 = 0.5 and 1.0
    center = [0.55 * np.cos(angle), 0.55 * np.sin(angle), 0.3]
    plate = Shape.box(0.4, 0.004, 0.3, pose=_rotz(_at(center), angle), name="plate")
    model = AnalyticModel(arm, [plate], margin=0.0)
    t = np.linspace(0.0, 1.0, 5)
    q = np.column_stack([-1.0 + 2.0 * t, np.full(5, 0.0), np.full(5, 0.0)])
    traj = pl.Trajectory(t, q)
    samples = model.clearance(traj.q)
    assert samples.min() > 0.02  # a check at the samples sees nothing
    _, refined, clearance = _true_minimum(model, traj)
    assert refined < 0  # the motion goes through the plate
    t_dense = np.linspace(0, 1, len(clearance))
    first_contact = t_dense[np.argmax(clearance < 0)]
    cert = certify(model, traj)
    assert not cert.ok
    assert cert.t_fail is not None and cert.t_fail <= first_contact
    assert "plate" in cert.reason
    assert cert.min_clearance <= 0.0


def _rotz(T, angle):
    c, s = np.cos(angle), np.sin(angle)
    R = np.eye(4)
    R[:2, :2] = [[c, -s], [s, c]]
    out = T.copy()
    out[:3, :3] = R[:3, :3] @ T[:3, :3]
    return out


def test_min_clearance_of_a_closed_form_pass():
    """One swing of joint 1 past a ball: each sphere circles the z axis, its distance is closed form.

    A sphere at planar radius ρ and phase φ (at q = 0) is at angle θ + φ; its distance to a ball
    at planar radius ρ_b and angle β (same height) is minimal at θ = β − φ (clipped to the swing):
    ‖ρ e(θ + φ) − b‖ − r − r_b. The pairs that joint 1 does not change (bodies on the axis, the
    self pairs: the whole arm turns) are constants, read at q = 0.
    """
    arm, geometry = _arm()
    ball_center = np.array([0.6, 0.55, 0.3])
    model = AnalyticModel(arm, [Shape.sphere(0.05, pose=_at(ball_center), name="ball")], margin=0.0)
    t = np.linspace(0.0, 1.0, 3)
    traj = pl.Trajectory(t, np.column_stack([-0.5 + 1.5 * t, np.zeros(3), np.zeros(3)]))  # a line in θ1
    moving = []  # (planar position at q = 0, radius): the upper and fore spheres
    for name, origin in (("upper", np.zeros(2)), ("fore", np.array([0.4, 0.0]))):
        for s in geometry.bodies[geometry.body_index(name)].shapes:
            moving.append((origin + s.pose[:2, 3], s.dims[0]))
    best = np.inf
    for p, r in moving:
        phi = np.arctan2(p[1], p[0])
        theta = np.clip(np.arctan2(ball_center[1], ball_center[0]) - phi, -0.5, 1.0)
        c = np.hypot(*p) * np.array([np.cos(theta + phi), np.sin(theta + phi)])
        best = min(best, float(np.hypot(*(c - ball_center[:2]))) - r - 0.05)
    fixed = [
        e
        for e, pair in enumerate(model.pairs)
        if pair.kind == "self" or pair.names[0] in ("base", "shoulder")
    ]
    best = min(best, float(model.distances(_frames_np(arm, traj.q[:1]))[0, fixed].min()))
    _, refined, _ = _true_minimum(model, traj)
    assert refined == pytest.approx(best, abs=1e-9)
    cert = certify(model, traj, tol=1e-4)
    assert cert.ok
    assert best - 1e-4 - 1e-9 <= cert.min_clearance <= best
    assert model.pairs[cert.pair].names == ("fore", "ball")


def test_edge_cases():
    arm, geometry = _arm()
    ball = Shape.sphere(0.05, pose=_at([0.5, 0.0, 0.3]), name="ball")
    model = AnalyticModel(arm, [ball], margin=0.0)
    # starting in contact: refused at the start
    inside = pl.Trajectory([0.0, 1.0], [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    cert = certify(model, inside)
    assert not cert.ok and cert.t_fail == 0.0 and "below the margin" in cert.reason
    # one configuration: one window, the bound is the model's there
    still = pl.Trajectory([2.0], [[2.0, 0.0, 0.0]])
    cert = certify(model, still)
    assert cert.ok and cert.windows.shape == (1, 2) and cert.evaluations == 1
    assert cert.min_clearance == pytest.approx(model.clearance(still.q)[0], abs=1e-12)
    # the evaluation cap: refused where it stopped, nothing claimed
    moving = pl.Trajectory([0.0, 1.0], [[2.0, 0.0, 0.0], [1.5, 0.0, 0.0]])
    assert certify(model, moving).ok
    cert = certify(model, moving, max_evaluations=1)
    assert not cert.ok and cert.min_clearance == -np.inf and "cap of 1" in cert.reason
    assert cert.t_fail == 0.0 and cert.evaluations == 1
    # no pairs: nothing to prove
    bare = Arm(arm.model, arm.tip, geometry=ArmGeometry((Body("base", 0, ()),)))
    empty = AnalyticModel(bare, [])
    cert = certify(empty, moving)
    assert cert.ok and cert.min_clearance == np.inf and cert.evaluations == 0


def test_pairs_near_the_margin_are_asked_for_exactly():
    """The model is asked with threshold = margin + exact_within (its cheap bounds above it)."""
    arm, _ = _arm()
    seen = []

    class Recording(AnalyticModel):
        def pair_lower_bounds(self, q, *, threshold=None):
            seen.append(threshold)
            return super().pair_lower_bounds(q)

    model = Recording(arm, [Shape.sphere(0.05, pose=_at([0.5, 0.0, 0.3]), name="ball")], margin=0.005)
    certify(model, pl.Trajectory([0.0, 1.0], [[2.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), exact_within=0.03)
    assert seen and set(seen) == {0.005 + 0.03}


def test_a_grazing_motion_is_refused():
    """The tip sphere's circle touches the ball tangentially at the margin: nothing provable."""
    arm, geometry = _arm()
    # fore sphere at (0.7, 0.01, 0.3) circles z on ρ = hypot(0.7, 0.01); the ball touches that circle
    rho = np.hypot(0.7, 0.01)
    margin = 0.01
    ball = Shape.sphere(0.05, pose=_at([rho + 0.04 + 0.05 + margin, 0.0, 0.3]), name="ball")
    model = AnalyticModel(arm, [ball], margin=margin)
    traj = pl.Trajectory([0.0, 1.0], [[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])
    cert = certify(model, traj, max_evaluations=20_000)
    assert not cert.ok
    theta_touch = -np.arctan2(0.01, 0.7)
    t_touch = (theta_touch + 0.3) / 0.6
    assert cert.t_fail is not None and cert.t_fail <= t_touch
    assert cert.min_clearance <= margin + 1e-12


def test_bad_input():
    arm, geometry = _arm()
    model = AnalyticModel(arm, [Shape.sphere(0.05, pose=_at([0.5, 0.0, 0.3]), name="ball")])
    traj = pl.Trajectory([0.0, 1.0], [[2.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    with pytest.raises(pl.InvalidInput, match="^model: expected a planner.collision.CollisionModel"):
        certify(object(), traj)
    with pytest.raises(pl.InvalidInput, match="^trajectory: expected a planner.Trajectory"):
        certify(model, traj.q)
    with pytest.raises(pl.InvalidInput, match="^trajectory: expected 3 joints"):
        certify(model, pl.Trajectory([0.0, 1.0], [[0.0], [1.0]]))
    for bad in (0.0, -1.0, float("nan"), 1e3):
        with pytest.raises(pl.InvalidInput, match=r"^tol \[m\]"):
            certify(model, traj, tol=bad)
    with pytest.raises(pl.InvalidInput, match="^max_evaluations"):
        certify(model, traj, max_evaluations=0)
    with pytest.raises(pl.InvalidInput, match=r"^exact_within \[m\]"):
        certify(model, traj, exact_within=-0.01)

    class Broken(AnalyticModel):
        def pair_lower_bounds(self, q, *, threshold=None):
            return np.full(len(self.pairs), np.nan)

    with pytest.raises(pl.SolverError, match="pair_lower_bounds at t = 0 s"):
        certify(Broken(arm, model.objects), traj)
