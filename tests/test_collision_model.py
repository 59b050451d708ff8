"""CollisionModel: exact verdicts against an independent Pinocchio + coal check, and the proxy's bounds.

The independent check is built from the URDF itself (``pin.buildGeomFromUrdf`` for the
collision objects, their joints and placements, every pair, the SRDF's pairs removed, the
scene's shapes as coal primitives made in the tests) and asked ``computeCollisions`` /
``computeDistances``: none of CollisionModel's code (its geometry loader, its coal geometries,
its pair list, its screens): :class:`independent.Independent`, shared with the planning tests.
"""

from __future__ import annotations

import functools

import coal
import numpy as np
import pinocchio as pin
import pytest
from independent import Independent
from test_collision_distance import (
    SCENARIOS,
    _chain_arm,
    _offset,
    configurations,
    model,
    panda,
    scene,
    spherized,
    with_proxy,
)

import planner as pl
from planner.collision import Body, Scene, SceneObject, Shape, SphereProxy, distance
from planner.collision.model import CollisionModel
from planner.errors import InvalidInput, PlannerError

# -- the independent check (tests/independent.py) -----------------------------------------------


@functools.cache
def independent(scenario: str) -> Independent:
    return Independent(panda().model, scene(scenario))


def test_the_scenes_allow_exactly_the_srdf_pairs():
    """So removing the SRDF's pairs in the independent check is the whole of the ACM."""
    arm = panda()
    names = {b.name for b in arm.geometry.bodies}
    for scenario in SCENARIOS:
        allowed = {frozenset(p) for p in scene(scenario).allowed}
        assert {p for p in allowed if p <= names} == {p for p in arm.geometry.disabled if p <= names}


# -- in_collision -------------------------------------------------------------------------------


def _check_agreement(scenario: str, count: int, seed: int, proxy: str) -> None:
    cm = model(scenario, proxy)
    truth = independent(scenario)
    Q = configurations(cm.arm, count, seed)
    mine = cm.in_collision_batch(Q)
    want = np.array([truth.in_collision(q) for q in Q])
    bad = np.flatnonzero(mine != want)
    assert bad.size == 0, (scenario, bad[:5], Q[bad[:2]])
    assert 0.05 < want.mean() < 0.95  # both verdicts are exercised


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("proxy", ["own", "covering"])
def test_in_collision_agrees_with_pinocchio_and_coal_on_the_meshes(scenario, proxy):
    _check_agreement(scenario, 1000 if proxy == "own" else 150, 21, proxy)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_in_collision_agrees_with_pinocchio_and_coal_on_the_meshes_10000(scenario):
    _check_agreement(scenario, 10_000, 22, "own")


def test_batch_single_and_python_kernel_agree():
    cm = model("cage_panda", "covering", 0.01)
    Q = configurations(cm.arm, 200, 23)
    batch = cm.in_collision_batch(Q)
    assert [cm.in_collision(q) for q in Q] == batch.tolist()
    slow = CollisionModel(cm.arm, cm.scene, margin=cm.margin)
    slow.kernel = distance.Kernel(cm.kernel.layout, None)
    assert slow.in_collision_batch(Q[:40]).tolist() == batch[:40].tolist()
    assert cm.in_collision_batch(np.zeros((0, 7))).shape == (0,)


def test_a_model_pickles_as_its_arm_scene_and_margin():
    import pickle

    cm = model("box_panda", "spherized", 0.01)
    other = pickle.loads(pickle.dumps(cm))
    assert other.margin == 0.01 and len(other.pairs) == len(cm.pairs)
    for q in configurations(cm.arm, 5, 29):
        for a, b in zip(cm.proxy_distances(q), other.proxy_distances(q), strict=True):
            np.testing.assert_array_equal(a, b)
        assert cm.in_collision(q) == other.in_collision(q)


def test_margin_means_exact_distance_below_it():
    """in_collision with margin m is clearance < m (configurations spread around contact)."""
    m = 0.03
    cm = model("table_pick_panda", "covering", m)
    truth = independent("table_pick_panda")
    Q = configurations(cm.arm, 100, 24)
    near = 0
    for q in Q:
        c = truth.clearance(q)
        if abs(c - m) < 1e-5:
            continue  # within coal's tolerances of the threshold
        assert cm.in_collision(q) == (c < m), (q, c)
        near += 0 < c < m
    assert near > 2


# -- clearance, lower bounds, the proxy's conservativeness ---------------------------------------


def _check_conservative(scenario: str, count: int, seed: int) -> None:
    truth = independent(scenario)
    for proxy in ("own", "covering"):
        cm = model(scenario, proxy)
        for q in configurations(cm.arm, count, seed):
            exact = truth.clearance(q)
            proxy_clearance = cm.proxy_distances(q)[0].min()
            assert proxy_clearance <= max(exact, 0.0) + 1e-9, (proxy, q, proxy_clearance, exact)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_proxy_clearance_never_exceeds_the_exact_clearance(scenario):
    """The least proxy distance is ≤ the independent exact clearance, 0 exceptions (own and covering)."""
    _check_conservative(scenario, 30, 25)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_proxy_clearance_never_exceeds_the_exact_clearance_1000(scenario):
    _check_conservative(scenario, 1000, 28)


def test_the_spherized_urdf_is_not_conservative():
    """The check above has teeth: the 59 spheres of the spherized URDF miss the meshes somewhere."""
    cm = model("box_panda", "spherized")
    truth = independent("box_panda")
    excess = [cm.proxy_distances(q)[0].min() - truth.clearance(q) for q in configurations(cm.arm, 60, 26)]
    assert max(excess) > 1e-3


def _pair_distance(cm: CollisionModel, e: int, q) -> float:
    """The distance (0 in contact) of exact pair e, by coal on the pair's own shapes, brute force."""
    arm = cm.arm
    data = arm.model.createData()
    pin.forwardKinematics(arm.model, data, q)
    pair = cm.pairs[e]
    bodies = arm.geometry.bodies

    def placed(body):
        M = data.oMi[body.joint].homogeneous if body.joint else np.eye(4)
        return [(s, M @ s.pose) for s in body.shapes]

    from planner.collision.exact import coal_geometry

    left = placed(bodies[pair.a])
    right = (
        placed(bodies[pair.b])
        if pair.kind == "self"
        else [(s, s.pose) for s in cm.scene.objects[pair.b].shapes]
    )
    best = np.inf
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-10  # relative: the distance to ~1e-10 of itself
    for sa, Ta in left:
        for sb, Tb in right:
            T1, T2 = coal.Transform3s(Ta[:3, :3], Ta[:3, 3]), coal.Transform3s(Tb[:3, :3], Tb[:3, 3])
            ga, gb = coal_geometry(sa), coal_geometry(sb)
            if coal.collide(ga, T1, gb, T2, coal.CollisionRequest(), coal.CollisionResult()):
                return 0.0
            best = min(best, coal.distance(ga, T1, gb, T2, req, coal.DistanceResult()))
    return best


def test_pair_lower_bounds_and_clearance_against_brute_force():
    cm = model("bookshelf_tall_panda", "covering", 0.02)
    rng_q = configurations(cm.arm, 6, 27)
    exact_seen = 0
    for q in rng_q:
        low = cm.pair_lower_bounds(q)
        proxy_min = cm.kernel.minima(q)
        truth = np.array([_pair_distance(cm, e, q) for e in range(len(cm.pairs))])
        assert np.all(low <= truth + 1e-12)
        far = proxy_min >= cm.margin
        np.testing.assert_array_equal(low[far], proxy_min[far])  # enough: the proxy's own bound
        free = ~far & (truth > 0)
        np.testing.assert_allclose(low[free], truth[free], atol=2e-6)  # else coal's, minus its tolerance
        exact_seen += int(free.sum())
        c = cm.clearance(q)
        if truth.min() > 0:
            assert c == pytest.approx(truth.min(), abs=1e-9)
        else:
            assert c <= 0
    assert exact_seen > 0
    assert cm.pair_lower_bounds(rng_q[0], threshold=np.inf) == pytest.approx(
        [_pair_distance(cm, e, rng_q[0]) for e in range(len(cm.pairs))], abs=2e-6
    )


def test_an_obstacle_inside_a_link_is_a_contact_though_the_spheres_miss_it():
    """A box link whose spheres cover its surface but not its middle, and a small ball in the middle."""
    side = 0.2
    link = Body("block", 3, (Shape.box(side, side, side),))
    # one sphere beyond the centre of each face, reaching the face's corners: the surface is
    # covered, the middle (farther than 0.2 − 0.173 from every sphere) is not
    normals = np.vstack([np.eye(3), -np.eye(3)])
    centres = normals * (side / 2 + 0.1)
    radius = np.sqrt(0.1**2 + 2 * (side / 2) ** 2)
    proxy = SphereProxy(np.zeros(6, dtype=int), centres, np.full(6, radius), np.zeros(6))
    arm = _chain_arm([link], proxy)
    middle = np.array([0.0, 0.0, 0.7])  # frame 3's origin at q = 0
    ball = Scene([SceneObject("pebble", (Shape.sphere(0.01, pose=_offset(np.eye(4), middle)),))])
    cm = CollisionModel(arm, ball)
    q = np.zeros(3)
    assert cm.proxy_distances(q)[0].min() > 0.01  # the proxy alone would call it free
    assert cm.in_collision(q)
    assert cm.clearance(q) <= 0
    assert cm.pair_lower_bounds(q)[0] <= 0
    q_away = np.array([0.0, 1.5, 0.0])  # joint 2 swings the block 0.4 m away
    assert not cm.in_collision(q_away) and cm.clearance(q_away) > 0.2


def test_allowed_pairs_are_left_out_and_pairs_are_grouped():
    sc = scene("box_panda")
    cm = model("box_panda", "spherized")
    bodies = cm.arm.geometry.bodies
    assert len(cm.pairs) == len(bodies) * len(sc.objects) + len(cm.arm.geometry.self_pairs())
    start = 0
    for e, pair in enumerate(cm.pairs):
        assert pair.proxy.start == start and len(pair.proxy) > 0
        for i in pair.proxy:
            pp = cm.proxy_pairs[i]
            assert pp.pair == e and pp.kind == pair.kind
            assert cm.arm.geometry.proxy.body[pp.a] == pair.a
        start = pair.proxy.stop
    assert start == len(cm.proxy_pairs)
    fewer = CollisionModel(cm.arm, Scene(sc.objects, allowed=[*sc.allowed, ("panda_link0", "base")]))
    assert ("panda_link0", "base") not in {p.names for p in fewer.pairs}
    assert len(fewer.pairs) == len(cm.pairs) - 1
    assert "98 exact pairs" in repr(cm)


# -- bad input -----------------------------------------------------------------------------------


def _one_line(excinfo) -> None:
    assert "\n" not in str(excinfo.value) and str(excinfo.value)


def test_bad_input_is_one_line():
    cm = model("box_panda", "spherized")
    with pytest.raises(InvalidInput) as e:
        CollisionModel(pl.robots.armar7().with_geometry(None), None)
    _one_line(e)
    assert "no collision geometry" in str(e.value)
    cases = [
        lambda: cm.in_collision(np.zeros(6)),
        lambda: cm.in_collision(np.full(7, np.nan)),
        lambda: cm.in_collision([0, 0, 0, 0, 0, 0, np.inf]),
        lambda: cm.in_collision("q"),
        lambda: cm.proxy_distances(np.zeros((7, 1))),
        lambda: cm.proxy_distances(np.zeros(7), pairs=[len(cm.proxy_pairs)]),
        lambda: cm.proxy_distances(np.zeros(7), pairs=[0.5]),
        lambda: cm.clearance(np.array([np.nan] * 7)),
        lambda: cm.pair_lower_bounds(np.zeros(7), threshold=np.nan),
        lambda: cm.in_collision_batch(np.zeros((3, 6))),
        lambda: cm.in_collision_batch(np.array([[np.nan] * 7])),
        lambda: CollisionModel(cm.arm, None, margin=-0.1),
        lambda: CollisionModel(cm.arm, None, margin=np.nan),
        lambda: CollisionModel(cm.arm, "scene.yaml"),
        lambda: Scene([SceneObject("x", (Shape.box(1, 1, 1, pose=np.full((4, 4), np.nan)),))]),
    ]
    for case in cases:
        with pytest.raises(InvalidInput) as e:
            case()
        _one_line(e)
    with pytest.raises(PlannerError):
        cm.proxy_distances(np.full(7, 1e7))
    d, J = cm.proxy_distances([0.0] * 7, pairs=[3, 1])
    assert d.shape == (2,) and J.shape == (2, 7)


def test_a_body_without_spheres_is_refused():
    arm = panda()
    proxy = arm.geometry.proxy
    keep = proxy.body != 3
    partial = SphereProxy(proxy.body[keep], proxy.centers[keep], proxy.radii[keep], proxy.inflation[keep])
    with pytest.raises(InvalidInput, match="no proxy sphere"):
        CollisionModel(with_proxy(arm, partial), None)


def test_too_many_proxy_pairs_are_refused_before_building():
    """59 spheres × 20,000 objects = 1.18 million proxy pairs: refused, before the kernel is laid out."""
    pebble = Shape.sphere(0.01, pose=_offset(np.eye(4), [2.0, 0.0, 0.0]))
    grid = [SceneObject(f"b{i}", (pebble,)) for i in range(20_000)]
    with pytest.raises(InvalidInput, match="proxy pairs") as e:
        CollisionModel(with_proxy(panda(), spherized()), Scene(grid))
    _one_line(e)


# -- the CasADi form -----------------------------------------------------------------------------


def test_casadi_function_values_jacobian_and_an_ipopt_solve():
    import casadi as ca

    sc = Scene([SceneObject("wall", (Shape.box(0.05, 1.0, 1.0, pose=_offset(np.eye(4), [0.45, 0.0, 0.5])),))])
    cm = CollisionModel(with_proxy(panda(), spherized()), sc)
    f = cm.casadi_function()
    q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    d, J = cm.proxy_distances(q0)
    np.testing.assert_allclose(np.asarray(f(q0)).ravel(), d)
    x = ca.MX.sym("q", 7)
    jac = ca.Function("proxy_jacobian", [x], [ca.jacobian(f(x), x)])
    np.testing.assert_allclose(np.asarray(jac(q0)), J)
    # reach toward the wall, keeping 2 cm of proxy clearance
    goal = np.array([0.0, 0.6, 0.0, -1.0, 0.0, 1.6, 0.8])
    world = [i for i, p in enumerate(cm.proxy_pairs) if p.kind == "world"]
    nlp = {"x": x, "f": ca.sumsqr(x - goal), "g": f(x)[world]}
    opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.print_level": 0, "print_time": False}
    from planner._silence import silenced

    with silenced():
        solver = ca.nlpsol("s", "ipopt", nlp, opts)
        sol = solver(x0=q0, lbg=0.02, ubg=np.inf, lbx=cm.arm.lower, ubx=cm.arm.upper)
    assert solver.stats()["success"]
    q = np.asarray(sol["x"]).ravel()
    dq = cm.proxy_distances(q, pairs=world)[0]
    assert dq.min() >= 0.02 - 1e-6
    assert dq.min() <= 0.02 + 1e-4  # the wall is in the way: the constraint is active
    assert np.linalg.norm(q - goal) > 0.05


def test_links_touching_within_micrometres_are_a_contact():
    """link5 and link7 meet at this q (an LP finds no plane separating their convex meshes).

    coal's absolute duality-gap GJK criterion called them 0.23 µm apart (143 µm with its
    tolerance at 1e-6); the exact model's relative criterion finds the contact.
    """
    from scipy.optimize import linprog

    q = np.array([-0.16138026047342358, -0.676327077413825, 2.9184124480564644, -2.7793900322572807,
                  -1.920871341085899, 0.07104441794244586, 0.5121437393217594])  # fmt: skip
    cm = model("bookshelf_thin_panda", "own")
    bodies = cm.arm.geometry.bodies
    data = cm.arm.model.createData()
    pin.forwardKinematics(cm.arm.model, data, q)

    def world(i):
        (s,) = bodies[i].shapes
        T = data.oMi[bodies[i].joint].homogeneous @ s.pose
        return s.vertices @ T[:3, :3].T + T[:3, 3]

    V5, V7 = world(5), world(7)
    # a plane n·x = b with V5 on one side and V7 on the other, by a margin t ≤ 1: t = 0 at best
    A = [[*(-v), 1.0, 1.0] for v in V5] + [[*v, -1.0, 1.0] for v in V7]
    lp = linprog(
        [0, 0, 0, 0, -1], A_ub=A, b_ub=np.zeros(len(A)), bounds=[(-1, 1)] * 3 + [(None, None), (None, 1)]
    )
    assert lp.status == 0 and -lp.fun < 1e-9
    assert cm.in_collision(q)
    (e,) = [i for i, p in enumerate(cm.pairs) if p.names == ("panda_link5", "panda_link7")]
    assert cm.pair_lower_bounds(q, threshold=np.inf)[e] <= 0.0


def test_the_screens_never_change_the_exact_verdict_with_meshes_in_the_world():
    """in_collision (proxy, witness points, GJK certificates, then coal) equals coal on every pair.

    The mixed scene has every primitive, a convex mesh and a non-convex one (a torus); margin 1 cm.
    """
    from test_collision_distance import _mixed_scene

    cm = CollisionModel(panda(), _mixed_scene(), margin=0.01)
    exact = cm.exact
    hits = 0
    for q in configurations(cm.arm, 200, 30):
        exact.place(q)
        want = any(exact.collides(e) for e in range(len(cm.pairs)))
        assert cm.in_collision(q) == want, q
        hits += want
    assert 20 < hits < 180
