"""The sphere proxy: it contains every exact shape (proved by the fit; checked here by dense sampling).

Truths written in this file, independent of the fit's own subdivision proof:

* containment: 100 000+ random points per body on the exact surfaces (random barycentric points on
  the mesh triangles; the primitives sampled from their own equations: box faces, cylinder side and
  caps, sphere and capsule surfaces) and inside the solids, each within some sphere of its body;
* the self-contact check at the MotionBenchMaker starts and goals computes the sphere distances from
  the arm's joint placements and axes directly (Rodrigues), not through the toolkit's FK;
* the bounded primitives' tessellations are checked against their primitive's equations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import robot_urdf, rtb_urdf

import planner as pl
from planner.collision import cover, pieces
from planner.collision import proxy as P
from planner.collision.shapes import Shape

MBM = Path(__file__).parent / "data" / "mbm" / "panda"
URDF, SRDF, SPHERES = MBM / "panda.urdf", MBM / "panda.srdf", MBM / "panda_spherized.urdf"
PER_BODY = 100_000


# -- independent samplers --------------------------------------------------------------------------


def _on_triangles(V, F, n, rng):
    T = V[F]
    area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    k = rng.choice(len(F), n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return T[k, 0] + u[:, None] * (T[k, 1] - T[k, 0]) + v[:, None] * (T[k, 2] - T[k, 0])


def _unit(n, rng):
    x = rng.normal(size=(n, 3))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def _primitive_points(shape, n, rng):
    """Points on the surface (first half) and inside (second half) of a primitive, in its frame."""
    m = n // 2
    if shape.kind == "box":
        h = 0.5 * np.array(shape.dims)
        inner = rng.uniform(-h, h, (m, 3))
        surf = rng.uniform(-h, h, (m, 3))
        axis = rng.integers(0, 3, m)
        surf[np.arange(m), axis] = h[axis] * rng.choice([-1.0, 1.0], m)
    elif shape.kind == "sphere":
        r = shape.dims[0]
        surf = r * _unit(m, rng)
        inner = r * rng.random((m, 1)) ** (1 / 3) * _unit(m, rng)
    else:
        r, length = shape.dims
        a = rng.uniform(0, 2 * np.pi, m)
        z = rng.uniform(-length / 2, length / 2, m)
        surf = np.column_stack([r * np.cos(a), r * np.sin(a), z])
        rho = r * np.sqrt(rng.random(m))
        inner = np.column_stack([rho * np.cos(a), rho * np.sin(a), z])
        if shape.kind == "cylinder":  # a third of the surface points on the caps
            cap = rng.random(m) < 1 / 3
            surf[cap, :2] = inner[cap, :2]
            surf[cap, 2] = rng.choice([-length / 2, length / 2], cap.sum())
        else:  # capsule: a third on the two hemispheres
            cap = rng.random(m) < 1 / 3
            d = _unit(cap.sum(), rng)
            end = np.sign(d[:, 2]) * length / 2
            surf[cap] = r * d + np.column_stack([np.zeros((cap.sum(), 2)), end])
    return np.concatenate([surf, inner])


def _shape_points(shape, n, rng):
    """Points of a shape in its owner's frame: on it and, for closed shapes, inside it."""
    if shape.kind == "mesh":
        V, F = shape.vertices, shape.faces
        pts = _on_triangles(V, F, n, rng)
        if shape.convex:  # inside too: on segments from the vertex mean to the surface
            o = V.mean(axis=0)
            t = rng.random((n // 2, 1)) ** (1 / 3)
            pts = np.concatenate([pts[: n // 2], o + t * (pts[n // 2 :] - o)])
    else:
        pts = _primitive_points(shape, n, rng)
    return pts @ shape.pose[:3, :3].T + shape.pose[:3, 3]


def _outside(geometry, rng, per_body=PER_BODY):
    """For each body, the points of its shapes that no sphere of its proxy contains."""
    proxy = geometry.proxy
    bad = {}
    for i, body in enumerate(geometry.bodies):
        C, R = proxy.centers[proxy.body == i], proxy.radii[proxy.body == i]
        per_shape = max(per_body // len(body.shapes), 20_000)
        pts = np.concatenate([_shape_points(s, per_shape, rng) for s in body.shapes])
        gap = np.full(len(pts), np.inf)
        for c, r in zip(C, R, strict=True):
            np.minimum(gap, np.linalg.norm(pts - c, axis=1) - r, out=gap)
        bad[body.name] = int(np.sum(gap > 0))
    return bad


# -- the arms ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fitted():
    return pl.robots.from_urdf(URDF, tip="panda_hand", srdf=SRDF)


@pytest.fixture(scope="module")
def seeded():
    return pl.robots.from_urdf(URDF, tip="panda_hand", srdf=SRDF, spheres=SPHERES)


def test_fitted_panda_proxy_contains_every_mesh(fitted):
    g = fitted.geometry
    assert g.proxy.source == "fitted" and len(g.proxy) <= P.BUDGET
    assert set(g.proxy.body.tolist()) == set(range(len(g.bodies)))
    assert _outside(g, np.random.default_rng(11)) == {b.name: 0 for b in g.bodies}


def test_given_spheres_are_checked_kept_and_completed(seeded):
    """The 59 MBM spheres do not contain the meshes; the proxy keeps them (first, grown) and contains them."""
    g = seeded.geometry
    proxy = g.proxy
    assert proxy.source == "spheres"
    from planner.collision.geometry import read_sphere_model

    rows = read_sphere_model(SPHERES, [b.name for b in g.bodies] + ["panda_link8", "panda_grasptarget"])
    raw_outside = {}
    rng = np.random.default_rng(5)
    for i, body in enumerate(g.bodies):
        mine = np.flatnonzero(proxy.body == i)
        k = len(rows[body.name])
        assert len(mine) >= k
        first = mine[:k]
        frame = _link_frame(seeded, body.name)
        centers = rows[body.name][:, :3] @ frame[:3, :3].T + frame[:3, 3]
        np.testing.assert_allclose(proxy.centers[first], centers, atol=1e-12)  # kept, in order
        assert np.all(proxy.radii[first] >= rows[body.name][:, 3] - 1e-15)  # only grown
        np.testing.assert_allclose(
            proxy.radii[first] - proxy.inflation[first], rows[body.name][:, 3], atol=1e-12
        )
        pts = np.concatenate([_shape_points(s, 20_000, rng) for s in body.shapes])
        gap = np.min(np.linalg.norm(pts[:, None] - centers[None], axis=2) - rows[body.name][:, 3], axis=1)
        raw_outside[body.name] = float(gap.max())
    assert max(raw_outside.values()) > 0.03  # the file's spheres miss parts of the meshes by centimetres
    assert _outside(g, np.random.default_rng(12)) == {b.name: 0 for b in g.bodies}


def _link_frame(arm, link):
    import pinocchio as pin

    m = arm.model
    return m.frames[m.getFrameId(link, pin.FrameType.BODY)].placement.homogeneous


def _mini(tmp_path, collisions):
    body = "".join(f"<collision>{c}</collision>" for c in collisions)
    path = tmp_path / "mini.urdf"
    path.write_text(
        f"""<robot name="mini"><link name="base"/>
  <link name="arm">{body}</link><link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="fixed"><parent link="arm"/><child link="tool"/><origin xyz="0 0 0.3"/></joint>
</robot>"""
    )
    return path


def test_primitives_are_contained(tmp_path):
    path = _mini(
        tmp_path,
        [
            '<origin xyz="0.05 0 0.1" rpy="0.3 0.2 0.1"/><geometry><box size="0.08 0.05 0.12"/></geometry>',
            '<origin xyz="-0.05 0.02 0.05" rpy="1.2 0 0.4"/>'
            '<geometry><cylinder radius="0.03" length="0.1"/></geometry>',
            '<origin xyz="0 0.08 0.2"/><geometry><sphere radius="0.025"/></geometry>',
            '<origin xyz="0 -0.06 0.15" rpy="0 1.0 0"/>'
            '<geometry><capsule radius="0.02" length="0.09"/></geometry>',
        ],
    )
    arm = pl.robots.from_urdf(path, tip="tool")
    g = arm.geometry
    assert [s.kind for s in g.bodies[0].shapes] == ["box", "cylinder", "sphere", "capsule"]
    assert _outside(g, np.random.default_rng(3), per_body=200_000) == {"arm": 0}


@pytest.mark.parametrize(
    "kind, dims", [("cylinder", (0.04, 0.2)), ("sphere", (0.05,)), ("capsule", (0.03, 0.1))]
)
def test_tessellations_are_circumscribed_and_close(kind, dims):
    """Every point of the primitive is inside the polyhedron; the polyhedron is within the tolerance of it."""
    shape = Shape(kind, dims, np.eye(4))
    polyhedra = pieces.tessellate(shape)
    rng = np.random.default_rng(4)
    pts = _primitive_points(shape, 10_000, rng)
    inside_any = np.zeros(len(pts), dtype=bool)
    reach = 0.0
    for piece in polyhedra:
        T = piece.triangles()
        n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        off = np.einsum("ij,ij->i", n, T[:, 0])
        inside_any |= np.all(pts @ n.T <= off + 1e-12, axis=1)
        # how far the polyhedron's vertices (its farthest points) are outside the primitive
        reach = max(reach, float(_primitive_gap(shape, piece.vertices).max()))
    assert inside_any.all()
    assert reach <= pieces.TESSELLATION_TOL * 1.001


def _primitive_gap(shape, V):
    """Distance of points V outside the primitive (0 inside)."""
    if shape.kind == "sphere":
        return np.maximum(np.linalg.norm(V, axis=1) - shape.dims[0], 0)
    r, length = shape.dims
    z = V[:, 2]
    if shape.kind == "cylinder":
        radial = np.maximum(np.hypot(V[:, 0], V[:, 1]) - r, 0)
        axial = np.maximum(np.abs(z) - length / 2, 0)
        return np.hypot(radial, axial)
    zc = np.clip(z, -length / 2, length / 2)
    return np.maximum(np.linalg.norm(V - np.column_stack([0 * z, 0 * z, zc]), axis=1) - r, 0)


def test_the_proof_grows_a_sphere_that_misses_a_corner():
    """A sphere that misses a box's corner by 1 mm is grown just enough (checked on the corner itself)."""
    box = Shape.box(0.1, 0.1, 0.1)
    solid = pieces.tessellate(box)[0]
    corner = 0.05 * np.sqrt(3)
    C = np.zeros((1, 3))
    grown = cover.prove_cover(solid.simplices(), C, np.array([corner - 1e-3]))
    assert corner <= grown[0] <= corner + 1e-6
    untouched = cover.prove_cover(solid.simplices(), C, np.array([corner + 1e-3]))
    assert untouched[0] == corner + 1e-3


def test_fit_is_deterministic_and_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path / "cache"))
    box = Shape.box(0.1, 0.05, 0.3)
    from planner.collision.bodies import Body

    bodies = (Body("b", 1, (box,)),)
    a = P.fit_proxy(bodies, budget=20)
    files = sorted(p.name for p in (tmp_path / "cache").iterdir())
    assert len(files) == 2 and files[1] == files[0] + ".sha256"
    b = P.fit_proxy(bodies, budget=20)  # from the cache, proved again
    c = P.fit_proxy(bodies, budget=20, cache=False)  # fitted again
    for x in (b, c):
        np.testing.assert_array_equal(x.centers, a.centers)
        np.testing.assert_array_equal(x.radii, a.radii)
    # a tampered cache file is not used: its record no longer matches, so the fit runs again
    path = tmp_path / "cache" / files[0]
    data = dict(np.load(path))
    data["radii"] = data["radii"] * 0.5
    np.savez(path, **data)
    d = P.fit_proxy(bodies, budget=20)
    np.testing.assert_array_equal(d.radii, a.radii)


def test_protrusion_is_reported_and_bounded(fitted):
    g = fitted.geometry
    report = cover.protrusion(g.bodies, g.proxy, points=2000)
    assert set(report.per_body) == {b.name for b in g.bodies}
    assert 0 < report.median <= report.maximum
    # each fitted sphere reaches at most its δ (≤ the ladder's top) plus its inflation beyond the body
    assert report.maximum <= max(P.LADDER) + float(g.proxy.inflation.max()) + 1e-3


# -- self and world contact at the MotionBenchMaker starts and goals ------------------------------


def _joint_frames(arm, Q):
    """T_j(q) for j = 0 … n, (M, n + 1, 4, 4), from the arm's placements and axes (Rodrigues)."""
    M = Q.shape[0]
    out = np.zeros((M, arm.n + 1, 4, 4))
    T = np.broadcast_to(np.eye(4), (M, 4, 4)).copy()
    out[:, 0] = T
    for j, joint in enumerate(arm.joints):
        u = joint.axis
        K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        R = np.zeros((M, 4, 4))
        R[:, 3, 3] = 1
        s, c = np.sin(Q[:, j])[:, None, None], np.cos(Q[:, j])[:, None, None]
        R[:, :3, :3] = np.eye(3) + s * K + (1 - c) * K @ K
        T = T @ joint.placement @ R
        out[:, j + 1] = T
    return out


def _quat(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _scene_distance(points, scene):
    """Distance (N,) from points to the nearest scene solid (negative inside) [m]."""
    best = np.full(len(points), np.inf)
    for obj in scene["world"]["collision_objects"]:
        for prim, pose in zip(obj["primitives"], obj["primitive_poses"], strict=True):
            R, t = _quat(pose["orientation"]), np.array(pose["position"])
            p = (points - t) @ R
            d = prim["dimensions"]
            if prim["type"] == "box":
                q = np.abs(p) - 0.5 * np.array(d)
                dist = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
            elif prim["type"] == "cylinder":  # MoveIt: [height, radius]
                q = np.column_stack([np.hypot(p[:, 0], p[:, 1]) - d[1], np.abs(p[:, 2]) - d[0] / 2])
                dist = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
            elif prim["type"] == "sphere":
                dist = np.linalg.norm(p, axis=1) - d[0]
            else:
                raise AssertionError(prim["type"])
            np.minimum(best, dist, out=best)
    return best


def _mbm_problems():
    for scenario in sorted((MBM / "problems").iterdir()):
        for scene in sorted(scenario.glob("scene*.yaml")):
            request = yaml.safe_load(scene.with_name(scene.name.replace("scene", "request")).read_text())
            start = request["start_state"]["joint_state"]["position"][:7]
            goal = [c["position"] for c in request["goal_constraints"][0]["joint_constraints"]][:7]
            yield scenario.name, yaml.safe_load(scene.read_text()), np.array(start), np.array(goal)


def contact_counts(arm):
    """Count proxy contacts at the 280 MBM starts and goals: (#self < 0, #world < 0, {pair: largest d})."""
    g = arm.geometry
    proxy = g.proxy
    pairs = g.self_pairs()
    n_self = n_world = 0
    pair_max = {p: -np.inf for p in pairs}
    for _, scene, start, goal in _mbm_problems():
        Q = np.stack([start, goal])
        frames = _joint_frames(arm, Q)
        joints = np.array([g.bodies[b].joint for b in proxy.body])
        F = frames[:, joints]  # (2, S, 4, 4)
        W = np.einsum("mkij,kj->mki", F[..., :3, :3], proxy.centers) + F[..., :3, 3]
        for m in range(2):
            world = _scene_distance(W[m], scene) - proxy.radii
            n_world += bool(world.min() < 0)
            worst = np.inf
            for a, b in pairs:
                ia, ib = proxy.body == a, proxy.body == b
                d = (
                    np.linalg.norm(W[m][ia][:, None] - W[m][ib][None], axis=2)
                    - proxy.radii[ia][:, None]
                    - proxy.radii[ib][None]
                )
                pair_max[a, b] = max(pair_max[a, b], float(d.min()))
                worst = min(worst, float(d.min()))
            n_self += worst < 0
    return n_self, n_world, pair_max


@pytest.mark.parametrize("which", ["fitted", pytest.param("seeded", marks=pytest.mark.slow)])
def test_no_self_pair_is_always_in_contact(which, request):
    arm = request.getfixturevalue(which)
    n_self, n_world, pair_max = contact_counts(arm)
    names = arm.geometry.bodies
    stuck = [(names[a].name, names[b].name) for (a, b), d in pair_max.items() if d <= 0]
    assert stuck == []  # every enabled pair is apart at some MBM start or goal
    print(f"{which}: proxy self contact at {n_self}/280, world contact at {n_world}/280")


@pytest.mark.slow
@pytest.mark.parametrize(
    "which",
    ["erd_panda", "ur5", "iiwa14"],
)
def test_fitted_proxies_of_other_arms_contain_their_meshes(which):
    if which == "erd_panda":
        arm = pl.robots.from_urdf(robot_urdf("panda_description/urdf/panda.urdf"), tip="panda_hand")
    elif which == "ur5":
        arm = pl.robots.from_urdf(robot_urdf("ur_description/urdf/ur5_robot.urdf"), tip="tool0")
    else:
        arm = pl.robots.from_urdf(
            rtb_urdf("xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"), tip="tool0"
        )
    g = arm.geometry
    assert _outside(g, np.random.default_rng(7)) == {b.name: 0 for b in g.bodies}


# -- proxy clearance against coal's exact mesh distances -------------------------------------------


def _bvh(shape):
    import coal

    V = shape.vertices @ shape.pose[:3, :3].T + shape.pose[:3, 3]
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(shape.faces), len(V))
    m.addVertices(np.ascontiguousarray(V))
    m.addTriangles(np.ascontiguousarray(shape.faces))
    m.endModel()
    return m


def test_proxy_clearance_never_exceeds_the_exact_one(fitted):
    """Proxy distance ≤ coal's exact mesh distance, with 0 exceptions (spheres 5 mm smaller: some).

    Random configurations and boxes: per body and box, and per enabled self pair, the distance of
    the spheres is at most coal's distance between the exact meshes (0 when they overlap).
    """
    import coal

    g = fitted.geometry
    proxy = g.proxy
    meshes = [[_bvh(s) for s in b.shapes] for b in g.bodies]
    rng = np.random.default_rng(21)
    req, res = coal.DistanceRequest(), coal.DistanceResult()

    def exact(a, Ta, b, Tb):
        res.clear()
        return max(coal.distance(a, Ta, b, Tb, req, res), 0.0)

    checked = exceptions = smaller = 0
    for q in rng.uniform(fitted.lower, fitted.upper, (60, fitted.n)):
        frames = _joint_frames(fitted, q[None])[0]
        tf = [coal.Transform3s(frames[b.joint][:3, :3], frames[b.joint][:3, 3]) for b in g.bodies]
        world = np.einsum(
            "kij,kj->ki", frames[[g.bodies[i].joint for i in proxy.body], :3, :3], proxy.centers
        )
        world += frames[[g.bodies[i].joint for i in proxy.body], :3, 3]
        for _ in range(3):
            half = rng.uniform(0.01, 0.1, 3)
            R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
            t = rng.uniform([-0.6, -0.6, -0.1], [0.6, 0.6, 1.0])
            box, Tbox = coal.Box(*(2 * half)), coal.Transform3s(R, t)
            p = np.abs((world - t) @ R) - half
            sphere_d = np.linalg.norm(np.maximum(p, 0), axis=1) + np.minimum(p.max(axis=1), 0) - proxy.radii
            for i in range(len(g.bodies)):
                d_proxy = sphere_d[proxy.body == i].min()
                d_exact = min(exact(m, tf[i], box, Tbox) for m in meshes[i])
                checked += 1
                exceptions += d_proxy > d_exact + 1e-9
                smaller += d_proxy + 0.005 > d_exact + 1e-9
        for a, b in g.self_pairs():
            ia, ib = proxy.body == a, proxy.body == b
            d = np.linalg.norm(world[ia][:, None] - world[ib][None], axis=2)
            d_proxy = (d - proxy.radii[ia][:, None] - proxy.radii[ib][None]).min()
            d_exact = min(exact(ma, tf[a], mb, tf[b]) for ma in meshes[a] for mb in meshes[b])
            checked += 1
            exceptions += d_proxy > d_exact + 1e-9
    assert checked == 60 * (3 * len(g.bodies) + len(g.self_pairs()))
    assert exceptions == 0
    assert smaller > 0  # the check can fail: a proxy 5 mm thinner is caught
