"""The proxy distances of planner.collision.distance: values, gradients, the kernel and its reference.

Independent truths: coal's signed distance between a ball and each solid (GJK/EPA, free and
penetrating), central differences of φ and of the proxy distances d(q), the subgradient
inequality of a convex function where φ is not differentiable, a second forward kinematics
(Pinocchio's) for the sphere centres, and the NumPy reference for the compiled kernel.

The helpers at the top (the MotionBenchMaker Panda, its scenes, the spherized and a provably
covering sphere proxy) are shared with tests/test_collision_model.py.
"""

from __future__ import annotations

import dataclasses
import functools
import xml.etree.ElementTree as ET
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

import planner as pl
from planner.collision import ArmGeometry, Body, Scene, SceneObject, Shape, SphereProxy, distance
from planner.collision.model import CollisionModel
from planner.robots.chains import model_from_axes

MBM = Path(__file__).parent / "data" / "mbm" / "panda"
SCENARIOS = sorted(p.name for p in (MBM / "problems").iterdir())


# -- shared inputs ------------------------------------------------------------------------------


@functools.cache
def panda() -> pl.robots.Arm:
    """The MotionBenchMaker Panda with its collision meshes and SRDF (geometry loaded)."""
    arm = pl.robots.from_urdf(MBM / "panda.urdf", tip="panda_hand", srdf=MBM / "panda.srdf")
    assert arm.geometry is not None
    return arm


def with_proxy(arm: pl.robots.Arm, proxy: SphereProxy) -> pl.robots.Arm:
    """The same arm with another sphere proxy."""
    geometry = dataclasses.replace(arm.geometry, proxy=proxy)
    return pl.robots.Arm(arm.model, arm.tip, name=arm.name, geometry=geometry)


@functools.cache
def spherized() -> SphereProxy:
    """The 59 spheres of panda_spherized.urdf, in the frames of the bodies' joints (not conservative)."""
    arm = panda()
    model = arm.model
    names = [b.name for b in arm.geometry.bodies]
    body, centres, radii = [], [], []
    for link in ET.parse(MBM / "panda_spherized.urdf").getroot().findall("link"):
        if link.get("name") not in names:
            continue
        frame = model.frames[model.getFrameId(link.get("name"))].placement.homogeneous
        for col in link.findall("collision"):
            sphere = col.find("geometry/sphere")
            if sphere is None:
                continue
            xyz = np.array([float(v) for v in col.find("origin").get("xyz").split()])
            body.append(names.index(link.get("name")))
            centres.append(frame[:3, :3] @ xyz + frame[:3, 3])
            radii.append(float(sphere.get("radius")))
    return SphereProxy(np.array(body), np.array(centres), np.array(radii), np.zeros(len(radii)), "spheres")


@functools.cache
def covering(per_body: int = 6) -> SphereProxy:
    """A proxy that holds every triangle of every mesh (so, every point of the surfaces).

    The triangles of each body are grouped (k-means on their centroids, seeded); a group's ball
    is centred in its vertices' bounding box and reaches its farthest vertex: a triangle whose
    three corners are in a ball is in it (a ball is convex).
    """
    rng = np.random.default_rng(0)
    body, centres, radii = [], [], []
    for i, b in enumerate(panda().geometry.bodies):
        for s in b.shapes:
            V = s.vertices @ s.pose[:3, :3].T + s.pose[:3, 3]
            F = s.faces
            mid = V[F].mean(axis=1)
            seeds = mid[rng.choice(len(F), per_body, replace=False)]
            for _ in range(20):
                label = np.argmin(((mid[:, None] - seeds[None]) ** 2).sum(-1), axis=1)
                seeds = np.array(
                    [mid[label == j].mean(0) if np.any(label == j) else seeds[j] for j in range(per_body)]
                )
            label = np.argmin(((mid[:, None] - seeds[None]) ** 2).sum(-1), axis=1)
            for j in range(per_body):
                pts = V[np.unique(F[label == j])]
                if len(pts):
                    c = 0.5 * (pts.min(0) + pts.max(0))
                    body.append(i)
                    centres.append(c)
                    radii.append(np.linalg.norm(pts - c, axis=1).max() * (1 + 1e-9) + 1e-9)
    return SphereProxy(np.array(body), np.array(centres), np.array(radii), np.zeros(len(radii)), "fitted")


@functools.cache
def scene(scenario: str, k: int = 1) -> Scene:
    return Scene.from_moveit(MBM / "problems" / scenario / f"scene{k:04d}.yaml")


@functools.cache
def model(scenario: str, proxy: str = "spherized", margin: float = 0.0) -> CollisionModel:
    """A CollisionModel of the Panda in a scene, with the spherized, covering or the arm's own proxy."""
    arm = panda()
    if proxy == "spherized":
        arm = with_proxy(arm, spherized())
    elif proxy == "covering":
        arm = with_proxy(arm, covering())
    return CollisionModel(arm, scene(scenario), margin=margin)


def configurations(arm, count: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(arm.lower, arm.upper, size=(count, arm.n))


def central_jacobian(cm: CollisionModel, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences (P, n) of the proxy distances at q."""
    cols = []
    for j in range(cm.arm.n):
        e = np.zeros(cm.arm.n)
        e[j] = h
        cols.append((cm.proxy_distances(q + e)[0] - cm.proxy_distances(q - e)[0]) / (2 * h))
    return np.column_stack(cols)


def relative_errors(J: np.ndarray, Jfd: np.ndarray) -> np.ndarray:
    """Per row ‖J − J_fd‖ / ‖J_fd‖ (the absolute error where the difference quotient is 0)."""
    scale = np.linalg.norm(Jfd, axis=1)
    err = np.linalg.norm(J - Jfd, axis=1)
    return np.where(scale > 0, err / np.where(scale > 0, scale, 1.0), err)


# -- φ of each solid against coal -------------------------------------------------------------


def _random_pose(rng) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(rng.normal(size=4)).as_matrix()
    T[:3, 3] = rng.uniform(-0.5, 0.5, 3)
    return T


def _convex_mesh(rng) -> Shape:
    from scipy.spatial import ConvexHull

    hull = ConvexHull(rng.normal(size=(40, 3)) * [0.1, 0.07, 0.05])
    used = np.unique(hull.simplices)
    remap = -np.ones(40, dtype=int)
    remap[used] = np.arange(len(used))
    faces = remap[hull.simplices]
    V = hull.points[used]
    # outward orientation for coal.Convex
    centre = V.mean(0)
    for f in faces:
        a, b, c = V[f]
        if np.dot(np.cross(b - a, c - a), a - centre) < 0:
            f[[1, 2]] = f[[2, 1]]
    return Shape.mesh(V, faces, pose=_random_pose(rng), name="hull", convex=True)


def _solids(rng):
    yield Shape.box(0.3, 0.2, 0.1, pose=_random_pose(rng))
    yield Shape.sphere(0.12, pose=_random_pose(rng))
    yield Shape.cylinder(0.08, 0.3, pose=_random_pose(rng))
    yield Shape.capsule(0.06, 0.25, pose=_random_pose(rng))
    yield _convex_mesh(rng)


def _phi(shape: Shape, points: np.ndarray):
    """φ and ∇φ of world points through distance.point_distances (the shape frame handled here)."""
    solid = distance.solid_of(shape, 0)
    R, t = shape.pose[:3, :3], shape.pose[:3, 3]
    phi, g = distance.point_distances(solid, (points - t) @ R)
    return phi, g @ R.T


def _prism(radius: float, length: float, sides: int = 1000):
    """A coal.Convex prism inscribed in the cylinder: within radius·(1 − cos(π/sides)) of it."""
    a = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    V = np.vstack([np.column_stack([ring, np.full(sides, z)]) for z in (-length / 2, length / 2)])
    tris = []
    for i in range(sides):
        j = (i + 1) % sides
        tris += [(i, j, sides + j), (i, sides + j, sides + i)]  # the side, outward
    lo, hi = 0, sides - 1  # the caps as zigzag strips (a fan gives one vertex too many neighbours)
    while hi - lo > 1:
        tris += [(lo, hi, lo + 1), (sides + lo, sides + lo + 1, sides + hi)]
        lo += 1
        if hi - lo > 1:
            tris += [(lo, hi, hi - 1), (sides + lo, sides + hi - 1, sides + hi)]
            hi -= 1
    points, triangles = coal.StdVec_Vec3s(), coal.StdVec_Triangle()
    for v in V:
        points.append(v)
    for t in tris:
        triangles.append(coal.Triangle(*map(int, t)))
    return coal.Convex(points, triangles)


def test_point_distances_equal_coal_signed_distances_free_and_penetrating():
    """φ(c) − r against coal's ball–solid signed distance (GJK outside, EPA inside).

    The cylinder is compared with a fine inscribed prism: coal's own sphere–cylinder routine,
    in penetration, measures through the side even where a cap is nearer (seen on coal 3.0.3:
    −0.058 instead of −0.054 for a centre 3.4 cm inside the cap and 3.8 cm inside the side).
    """
    from planner.collision.exact import coal_geometry

    rng = np.random.default_rng(1)
    r = 0.02
    ball = coal.Sphere(r)
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    req.gjk_tolerance = 1e-10
    req.epa_tolerance = 1e-10
    inside = 0
    for shape in _solids(rng):
        geom = _prism(*shape.dims) if shape.kind == "cylinder" else coal_geometry(shape)
        T2 = coal.Transform3s(shape.pose[:3, :3], shape.pose[:3, 3])
        pts = shape.pose[:3, 3] + rng.normal(scale=0.12, size=(300, 3))
        phi, _ = _phi(shape, pts)
        for p, f in zip(pts, phi, strict=True):
            res = coal.DistanceResult()
            d = coal.distance(ball, coal.Transform3s(np.eye(3), p), geom, T2, req, res)
            assert f - r == pytest.approx(d, abs=2e-6), (shape.kind, p)
        inside += int(np.sum(phi < 0))
    assert inside > 100  # the penetrating side was checked too


@pytest.mark.parametrize("kind", ["box", "sphere", "cylinder", "capsule", "mesh"])
def test_point_gradient_is_the_unit_normal_of_central_differences(kind):
    rng = np.random.default_rng(2)
    shape = next(s for s in _solids(rng) if s.kind == kind)
    pts = shape.pose[:3, 3] + rng.normal(scale=0.12, size=(400, 3))
    phi, g = _phi(shape, pts)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)
    h = 1e-7
    fd = np.column_stack(
        [(_phi(shape, pts + h * e)[0] - _phi(shape, pts - h * e)[0]) / (2 * h) for e in np.eye(3)]
    )
    err = np.linalg.norm(fd - g, axis=1)
    assert np.median(err) < 1e-6 and np.mean(err < 1e-5) > 0.97  # a few points straddle a kink within h


def _subgradient(shape: Shape, x: np.ndarray, rng) -> np.ndarray:
    """Check φ(x + v) ≥ φ(x) + g·v for 200 random small v (φ is convex); return g."""
    phi0, g = _phi(shape, x[None])
    v = rng.normal(scale=1e-3, size=(200, 3))
    phi, _ = _phi(shape, x + v)
    assert np.all(phi >= phi0[0] + v @ g[0] - 1e-13)
    return g[0]


def test_gradients_where_phi_has_a_kink_are_subgradients_and_the_documented_choice():
    rng = np.random.default_rng(3)
    eye = np.eye(4)
    box = Shape.box(0.4, 0.2, 0.2, pose=eye)
    # a medial plane inside (faces +y and +z equally near): the first axis among the nearest, y
    g = _subgradient(box, np.array([0.05, 0.05, 0.05]), rng)
    np.testing.assert_array_equal(g, [0.0, 1.0, 0.0])
    # the centre of a box: x, y, z faces at 0.2, 0.1, 0.1: y first, sign + at 0
    np.testing.assert_array_equal(_subgradient(box, np.zeros(3), rng), [0.0, 1.0, 0.0])
    # on an edge of the surface, and on a face (differentiable there: the face normal)
    _subgradient(box, np.array([0.0, 0.1, 0.1]), rng)
    np.testing.assert_allclose(_subgradient(box, np.array([0.05, 0.1, 0.02]), rng), [0, 1, 0])
    cyl = Shape.cylinder(0.1, 0.6, pose=eye)
    np.testing.assert_array_equal(_subgradient(cyl, np.array([0.0, 0.0, 0.1]), rng), [1.0, 0.0, 0.0])
    _subgradient(cyl, np.array([0.1, 0.0, 0.3]), rng)  # the rim
    sph = Shape.sphere(0.1, pose=eye)
    np.testing.assert_array_equal(_subgradient(sph, np.zeros(3), rng), [1.0, 0.0, 0.0])
    cap = Shape.capsule(0.05, 0.4, pose=eye)
    np.testing.assert_array_equal(_subgradient(cap, np.array([0.0, 0.0, 0.1]), rng), [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(_subgradient(cap, np.array([0.0, 0.0, 0.2]), rng), [1.0, 0.0, 0.0])
    hull = _convex_mesh(rng)
    _subgradient(hull, hull.pose[:3, 3], rng)  # inside, near its centre


def test_closest_point_on_triangles_satisfies_the_projection_inequality():
    """Cp is the projection of x on the triangle iff cp is in it and (x − cp)·(v − cp) ≤ 0 at its corners."""
    rng = np.random.default_rng(4)
    tri = rng.normal(size=(30, 3, 3))
    tri[0, 2] = tri[0, 0] + 1e-9 * rng.normal(size=3)  # and a nearly degenerate one
    x = rng.normal(size=(200, 3)) * 2
    x[:10] = tri[1].mean(0) + 1e-3 * rng.normal(size=(10, 3))  # near a face
    cp = distance._closest_on_triangles(x, tri)
    for t in range(len(tri)):
        a, b, c = tri[t]
        if t:  # (the barycentric coordinates of the degenerate one are ill-conditioned)
            M = np.column_stack([b - a, c - a])
            uv = np.linalg.lstsq(M, (cp[:, t] - a).T, rcond=None)[0]
            np.testing.assert_allclose(M @ uv, (cp[:, t] - a).T, atol=1e-9)  # in the plane
            assert np.all(uv > -1e-9) and np.all(uv.sum(0) < 1 + 1e-9)  # and in the triangle
        for v in tri[t]:
            assert np.all(np.einsum("ij,ij->i", x - cp[:, t], v - cp[:, t]) <= 1e-9)


# -- the kernel against its reference and against Pinocchio --------------------------------------


def _mixed_scene() -> Scene:
    """Every solid kind and both mesh kinds near the Panda."""
    rng = np.random.default_rng(6)
    ring = Shape.mesh(
        *_torus(0.12, 0.03),
        pose=np.array([[1, 0, 0, 0.3], [0, 1, 0, -0.3], [0, 0, 1, 0.5], [0, 0, 0, 1.0]]),
        name="torus",
    )
    hull = _convex_mesh(rng)
    hull = Shape.mesh(
        hull.vertices, hull.faces, pose=_offset(hull.pose, [0.4, 0.3, 0.4]), name="rock", convex=True
    )
    return Scene(
        [
            SceneObject("box", (Shape.box(0.3, 0.2, 0.1, pose=_offset(np.eye(4), [0.5, 0.0, 0.3])),)),
            SceneObject("ball", (Shape.sphere(0.1, pose=_offset(np.eye(4), [0.0, 0.5, 0.6])),)),
            SceneObject(
                "pole", (Shape.cylinder(0.05, 1.0, pose=_offset(_random_pose(rng), [-0.4, 0.2, 0.5])),)
            ),
            SceneObject(
                "bar", (Shape.capsule(0.04, 0.6, pose=_offset(_random_pose(rng), [0.2, -0.5, 0.7])),)
            ),
            SceneObject("torus", (ring,)),
            SceneObject("rock", (hull,)),
            SceneObject(
                "pair",
                (
                    Shape.box(0.1, 0.1, 0.1, pose=_offset(np.eye(4), [-0.3, -0.3, 0.9])),
                    Shape.sphere(0.05, pose=_offset(np.eye(4), [-0.3, -0.2, 0.9])),
                ),
            ),
        ]
    )


def _offset(T: np.ndarray, p) -> np.ndarray:
    T = np.array(T, dtype=float)
    T[:3, 3] = p
    return T


def _torus(R: float, r: float, m: int = 16, k: int = 8) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(
        np.linspace(0, 2 * np.pi, m, endpoint=False), np.linspace(0, 2 * np.pi, k, endpoint=False)
    )
    V = np.column_stack(
        [
            ((R + r * np.cos(v)) * np.cos(u)).ravel(),
            ((R + r * np.cos(v)) * np.sin(u)).ravel(),
            (r * np.sin(v)).ravel(),
        ]
    )
    idx = np.arange(m * k).reshape(k, m)
    F = []
    for i in range(k):
        for j in range(m):
            a, b, c, d = idx[i, j], idx[i, (j + 1) % m], idx[(i + 1) % k, j], idx[(i + 1) % k, (j + 1) % m]
            F += [[a, b, d], [a, d, c]]
    return V, np.array(F)


@pytest.fixture(scope="module")
def mixed() -> CollisionModel:
    return CollisionModel(with_proxy(panda(), spherized()), _mixed_scene(), margin=0.01)


def test_compiled_kernel_equals_the_numpy_reference(mixed):
    kernel = mixed.kernel
    if kernel.lib is None:
        pytest.skip("no C compiler: the kernel runs its NumPy reference")
    ref = distance.Kernel(kernel.layout, None)
    statuses = set()
    many = configurations(mixed.arm, 3000, 70)
    undecided = many[kernel.screen_batch(many, mixed.margin) == 2][:5]  # rare: on purpose
    for i, q in enumerate([*configurations(mixed.arm, 25, 7), *undecided]):
        d, J = kernel.distances(q)
        dr, Jr = ref.distances(q)
        np.testing.assert_allclose(d, dr, atol=1e-13)
        np.testing.assert_allclose(J, Jr, atol=1e-13)
        np.testing.assert_allclose(kernel.minima(q), ref.minima(q), atol=1e-13)
        if i < 4:  # with the GJK bounds below 5 cm (slow in NumPy)
            np.testing.assert_allclose(kernel.minima(q, 0.05), ref.minima(q, 0.05), atol=1e-12)
        s, c, _ = kernel.screen(q, mixed.margin)
        sr, cr, _ = ref.screen(q, mixed.margin)
        assert s == sr and (s != 2 or sorted(c) == sorted(cr))
        statuses.add(int(s))
        idx = np.array([5, 0, len(mixed.proxy_pairs) - 1, 5], dtype=np.int32)
        ds, Js = kernel.distances(q, idx)
        np.testing.assert_array_equal(ds, d[idx])
        np.testing.assert_array_equal(Js, J[idx])
    assert statuses == {0, 1, 2}
    Q = configurations(mixed.arm, 30, 8)
    np.testing.assert_array_equal(kernel.screen_batch(Q, 0.01), ref.screen_batch(Q, 0.01))


def test_sphere_centres_and_world_distances_against_pinocchio(mixed):
    """D of each world pair from Pinocchio's frame placements and coal's ball–solid distance."""
    from planner.collision.exact import coal_geometry

    arm = mixed.arm
    proxy = arm.geometry.proxy
    joints = [arm.geometry.bodies[b].joint for b in proxy.body]
    model = arm.model
    data = model.createData()
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    req.gjk_tolerance = req.epa_tolerance = 1e-10
    objects = mixed.scene.objects
    for q in configurations(arm, 5, 9):
        pin.forwardKinematics(model, data, q)
        centres = np.array([data.oMi[j].act(c) for j, c in zip(joints, proxy.centers, strict=True)])
        d, _ = mixed.proxy_distances(q)
        for i, pair in enumerate(mixed.proxy_pairs):
            if pair.kind == "self":
                want = (
                    np.linalg.norm(centres[pair.a] - centres[pair.b])
                    - proxy.radii[pair.a]
                    - proxy.radii[pair.b]
                )
                assert d[i] == pytest.approx(want, abs=1e-12)
                continue
            shape = objects[pair.b].shapes[pair.shape]
            if shape.kind == "mesh" and not shape.convex:
                continue  # its convex hull stands in: checked in the next test
            res = coal.DistanceResult()
            T2 = coal.Transform3s(shape.pose[:3, :3], shape.pose[:3, 3])
            want = coal.distance(
                coal.Sphere(proxy.radii[pair.a]),
                coal.Transform3s(np.eye(3), centres[pair.a]),
                coal_geometry(shape),
                T2,
                req,
                res,
            )
            assert d[i] == pytest.approx(want, abs=2e-6)


def test_a_non_convex_world_mesh_is_measured_through_its_convex_hull(mixed):
    """The torus: the proxy distance is never above the ball's distance to the mesh itself."""
    from planner.collision.exact import coal_geometry

    arm = mixed.arm
    proxy = arm.geometry.proxy
    joints = [arm.geometry.bodies[b].joint for b in proxy.body]
    model, data = arm.model, arm.model.createData()
    torus = next(o for o in mixed.scene.objects if o.name == "torus").shapes[0]
    T2 = coal.Transform3s(torus.pose[:3, :3], torus.pose[:3, 3])
    rows = [
        i
        for i, p in enumerate(mixed.proxy_pairs)
        if p.kind == "world" and mixed.scene.objects[p.b].name == "torus"
    ]
    below = 0
    for q in configurations(arm, 20, 10):
        pin.forwardKinematics(model, data, q)
        d, _ = mixed.proxy_distances(q)
        for i in rows:
            s = mixed.proxy_pairs[i].a
            c = data.oMi[joints[s]].act(proxy.centers[s])
            mesh_distance = coal.distance(
                coal.Sphere(proxy.radii[s]),
                coal.Transform3s(np.eye(3), c),
                coal_geometry(torus),
                T2,
                coal.DistanceRequest(),
                coal.DistanceResult(),
            )
            assert d[i] <= mesh_distance + 1e-9
            below += d[i] < mesh_distance - 1e-3
    assert below > 0  # the hull is a stand-in, not the mesh


# -- ∂d/∂q: the must-show ------------------------------------------------------------------------


def _gradient_errors(cm: CollisionModel, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Relative errors of every row at every q, and which rows are penetrating (d < 0)."""
    errors, inside = [], []
    for q in Q:
        d, J = cm.proxy_distances(q)
        errors.append(relative_errors(J, central_jacobian(cm, q)))
        inside.append(d < 0)
    return np.concatenate(errors), np.concatenate(inside)


def _check_gradients(scenario: str, count: int, seed: int) -> None:
    cm = model(scenario)
    err, inside = _gradient_errors(cm, configurations(cm.arm, count, seed))
    assert np.median(err) <= 1e-6, np.median(err)
    assert np.percentile(err, 99) <= 1e-4, np.percentile(err, 99)
    assert inside.sum() >= count // 2  # penetrating pairs are in the statistics, and on their own:
    assert np.median(err[inside]) <= 1e-6 and np.percentile(err[inside], 99) <= 1e-4


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_jacobian_against_central_differences(scenario):
    _check_gradients(scenario, 150, 11)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_jacobian_against_central_differences_10000(scenario):
    _check_gradients(scenario, 10_000, 12)


def _chain_arm(bodies, proxy) -> pl.robots.Arm:
    """A 3-joint arm (z, y, y axes, 0.3 m apart) with the given bodies and proxy."""
    model = model_from_axes(
        [("j1", [0, 0, 0.1], [0, 0, 1]), ("j2", [0, 0, 0.3], [0, 1, 0]), ("j3", [0, 0, 0.3], [0, 1, 0])],
        -np.pi * np.ones(3),
        np.pi * np.ones(3),
        tip_offset=[0, 0, 0.2],
    )
    return pl.robots.Arm(model, "hand", name="chain", geometry=ArmGeometry(tuple(bodies), frozenset(), proxy))


def test_coincident_sphere_centres_return_a_one_sided_derivative():
    """Two spheres of bodies 1 and 3 meet at q0; d = ‖c_a − c_b‖ − r is not differentiable there."""
    bodies = [Body("b1", 1, (Shape.sphere(0.05),)), Body("b3", 3, (Shape.sphere(0.05),))]
    # c_a at (0.2, 0, 0.3) in frame 1 and c_b at (0.2, 0, −0.3) in frame 3 are both (0.2, 0, 0.4)
    # in the base frame at q0 = 0 (frame 3 is 0.6 m above frame 1 there).
    proxy = SphereProxy(
        np.array([0, 1]), np.array([[0.2, 0.0, 0.3], [0.2, 0.0, -0.3]]), np.array([0.05, 0.04]), np.zeros(2)
    )
    arm = _chain_arm(bodies, proxy)
    cm = CollisionModel(arm, None)
    q0 = np.zeros(3)
    (row,) = [i for i, p in enumerate(cm.proxy_pairs) if p.kind == "self"]
    d0, J0 = cm.proxy_distances(q0)
    assert d0[row] == pytest.approx(-0.09, abs=1e-15)
    # J0 is e_zᵀ (J_c(a) − J_c(b)) (the documented normal), with the point Jacobians from Pinocchio
    model, data = arm.model, arm.model.createData()

    def centres(q):
        pin.forwardKinematics(model, data, q)
        return data.oMi[1].act(proxy.centers[0]), data.oMi[3].act(proxy.centers[1])

    h = 1e-7
    dJ = np.column_stack(
        [(np.subtract(*centres(q0 + h * e)) - np.subtract(*centres(q0 - h * e))) / (2 * h) for e in np.eye(3)]
    )
    np.testing.assert_allclose(J0[row], dJ[2], atol=1e-8)
    # a valid one-sided derivative: d(q0 + t v) − d(q0) ≥ t J v for every v (d is convex in the
    # centres' difference), with equality where the difference moves along +z
    rng = np.random.default_rng(13)
    for v in rng.normal(size=(100, 3)):
        t = 1e-6
        assert cm.proxy_distances(q0 + t * v)[0][row] - d0[row] >= t * J0[row] @ v - 1e-13
    v = np.linalg.lstsq(dJ, [0.0, 0.0, 1.0], rcond=None)[0]
    if np.linalg.norm(dJ @ v - [0, 0, 1]) < 1e-9:
        assert cm.proxy_distances(q0 + 1e-6 * v)[0][row] - d0[row] == pytest.approx(
            1e-6 * J0[row] @ v, rel=1e-6
        )


def test_sphere_centre_on_a_box_face_edge_and_inside_the_box():
    """A sphere of body 3 moved onto a face (differentiable), an edge and a medial plane (kinks)."""
    bodies = [Body("b3", 3, (Shape.sphere(0.05),))]
    # the sphere sits on frame 3's origin: (0, 0, 0.7) in the base frame at q = 0
    arm = _chain_arm(bodies, SphereProxy(np.array([0]), np.zeros((1, 3)), np.array([0.05]), np.zeros(1)))
    rng = np.random.default_rng(14)
    for where, box_centre, kink in (
        ("face", [0.0, 0.0, 0.7 + 0.1], False),  # the box's −z face through the centre
        ("edge", [0.1, 0.0, 0.7 + 0.1], True),  # its −x/−z edge through the centre
        ("inside", [0.0, 0.05, 0.7], True),  # inside, equally near the −y face and the ±z faces
    ):
        size = (0.2, 0.2, 0.2) if where != "inside" else (0.6, 0.3, 0.2)
        sc = Scene([SceneObject("box", (Shape.box(*size, pose=_offset(np.eye(4), box_centre)),))])
        cm = CollisionModel(arm, sc)
        q0 = np.zeros(3)
        d0, J0 = cm.proxy_distances(q0)
        if not kink:
            np.testing.assert_allclose(J0, central_jacobian(cm, q0, 1e-7), atol=1e-7)
        for v in rng.normal(size=(100, 3)):
            t = 1e-6
            assert cm.proxy_distances(q0 + t * v)[0][0] - d0[0] >= t * J0[0] @ v - 1e-12, where


# -- the separation certificate (GJK on the support functions) -----------------------------------


def _shape_of(kind: str, rng, pose) -> Shape:
    if kind == "mesh":
        m = _convex_mesh(rng)
        return Shape.mesh(m.vertices, m.faces, pose=pose, convex=True)
    return {
        "box": lambda: Shape.box(0.12, 0.08, 0.2, pose=pose),
        "sphere": lambda: Shape.sphere(0.07, pose=pose),
        "cylinder": lambda: Shape.cylinder(0.05, 0.25, pose=pose),
        "capsule": lambda: Shape.capsule(0.04, 0.2, pose=pose),
    }[kind]()


@pytest.mark.parametrize("kind", ["box", "sphere", "cylinder", "capsule", "mesh"])
def test_separation_is_proven_where_it_says_so_and_found_where_clear(kind):
    """gjk() against coal's distance: 0 only when d ≥ margin, 1 only when d < margin.

    A body of each kind on the chain's last joint against an object of each kind; the chain
    swings the body through, near and away from the object.
    """
    from planner.collision.exact import coal_geometry

    rng = np.random.default_rng(15)
    margin = 0.01
    tilt = _offset(_random_pose(rng), [0.05, 0.0, 0.1])
    body = Body("b3", 3, (_shape_of(kind, rng, tilt),))
    proxy = SphereProxy(np.array([0]), np.zeros((1, 3)), np.array([1.0]), np.zeros(1))  # never clears
    arm = _chain_arm([body], proxy)
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    req.gjk_tolerance = req.epa_tolerance = 1e-10
    found = clear = proven = contact = 0
    for other in ("box", "sphere", "cylinder", "capsule", "mesh"):
        obj = _shape_of(other, rng, _offset(_random_pose(rng), [0.3, 0.0, 0.6]))
        cm = CollisionModel(arm, Scene([SceneObject("o", (obj,))]), margin=margin)
        layout = cm.kernel.layout
        model, data = arm.model, arm.model.createData()
        for q in rng.uniform(-1.5, 1.5, size=(60, 3)):
            verdict, _ = distance.gjk(layout, distance._frames(layout, q), 0, margin)
            pin.forwardKinematics(model, data, q)
            T = data.oMi[3].homogeneous @ body.shapes[0].pose
            d = coal.distance(
                coal_geometry(body.shapes[0]),
                coal.Transform3s(T[:3, :3], T[:3, 3]),
                coal_geometry(obj),
                coal.Transform3s(obj.pose[:3, :3], obj.pose[:3, 3]),
                req,
                coal.DistanceResult(),
            )
            assert verdict != 0 or d >= margin - 1e-7, (kind, other, q, d)
            assert verdict != 1 or d < margin + 1e-7, (kind, other, q, d)
            if d > margin + 1e-3:
                clear += 1
                found += verdict == 0
            elif d < margin - 1e-3:
                contact += 1
                proven += verdict == 1
    assert found >= 0.98 * clear and proven >= 0.98 * contact and clear > 50 and contact > 10
