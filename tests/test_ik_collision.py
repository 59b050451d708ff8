"""Collision-free redundancy of the closed forms (planner.ik.collision_free, planner.ik.self_motion).

Truths:

* the free intervals against a dense scan of the redundancy parameter on the exact model
  (``solve_batch`` at every scanned value, ``CollisionModel.in_collision_batch`` on each branch):
  every scanned sample strictly inside a returned interval is free (the proved claim), and every
  free scanned sample lies within ``tol`` of a returned interval or of an undecided stretch,
  unless its run of free samples is narrower than ``step`` (the stated sampling limit) or its
  exact clearance is within ``GRAZING`` of the margin (where the proof stops short of a contact);
* the self-motion bound: dense samples of a branch over each certified cell lie in the cell's
  ball, and the Lipschitz constant of G is never exceeded by random pairs of configurations;
* nearest with a model: free, in limits, the pose reproduced (FK), equal to the limits-only
  nearest when that one is free, and no farther from q_ref than the dense scan's nearest free
  sample plus the scan's own spacing allowance.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_ik_srs_rounded import iiwa_urdf

import planner as pl
from planner.collision import Scene, Shape
from planner.collision.model import CollisionModel
from planner.collision.scene import SceneObject
from planner.collision.yaml_safe import read_yaml
from planner.errors import InvalidInput, Unreachable
from planner.ik import collision_free as cf
from planner.ik.self_motion import SelfMotion, tube

MBM = Path(__file__).parent / "data" / "mbm" / "panda"
#: A free interval may stop short of a grazing contact: where the clearance is below the margin
#: plus about ‖W‖·‖v‖·tol the proof's balls cannot close (docs/closed_forms.md) [m].
GRAZING = 1e-3


@functools.cache
def panda():
    return pl.robots.from_urdf(
        MBM / "panda.urdf", tip="panda_hand", srdf=MBM / "panda.srdf", spheres=MBM / "panda_spherized.urdf"
    )


@functools.cache
def problem(scenario: str, k: int):
    """(model, start, goal) of a MotionBenchMaker problem."""
    arm = panda()
    folder = MBM / "problems" / f"{scenario}_panda"
    req = read_yaml(folder / f"request{k:04d}.yaml")
    js = req["start_state"]["joint_state"]
    start = np.array([js["position"][js["name"].index(n)] for n in arm.joint_names])
    goal = {c["joint_name"]: c["position"] for c in req["goal_constraints"][0]["joint_constraints"]}
    cm = CollisionModel(arm, Scene.from_moveit(folder / f"scene{k:04d}.yaml"))
    return cm, start, np.array([goal[n] for n in arm.joint_names])


def _pose_error(arm, q, T) -> float:
    F = arm.fk(q)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def _scan(ik, T, cm, lo, hi, n):
    """Scanned parameters t (n,), and per branch (n, B) whether the exact model finds t free."""
    t = np.linspace(lo, hi, n)
    q, ok = ik.solve_batch(np.broadcast_to(T, (n, 4, 4)).copy(), t)
    free = np.zeros(ok.shape, dtype=bool)
    for b in range(ok.shape[1]):
        if ok[:, b].any():
            free[ok[:, b], b] = ~cm.in_collision_batch(q[ok[:, b], b])
    return t, free, q


def _inside(t, ivs, slack):
    out = np.zeros(t.size, dtype=bool)
    for lo, hi in ivs:
        out |= (t >= lo - slack) & (t <= hi + slack)
    return out


def _runs(mask):
    """(start, stop) index pairs of the runs of True in mask."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2], edges[1::2], strict=True))


def check_against_scan(ik, T, cm, found, *, n: int = 20_000) -> int:
    """Assert the dense-scan truths of the module docstring; return the free samples scanned."""
    ends = [x for ivs in found.limits for iv in ivs for x in iv]
    if not ends:
        return 0
    t, free, Q = _scan(ik, T, cm, min(ends), max(ends), n)
    spacing = t[1] - t[0] if n > 1 else 0.0
    for b in range(free.shape[1]):
        strict = np.zeros(t.size, dtype=bool)
        for lo, hi in found.branches[b]:
            strict |= (t > lo + 1e-12) & (t < hi - 1e-12)
        wrong = t[strict & ~free[:, b]]
        assert wrong.size == 0, f"branch {b}: parameters {wrong[:5]} of a proved free interval collide"
        covered = _inside(t, found.branches[b], found.tol) | _inside(t, found.unproven[b], found.tol)
        missed = free[:, b] & ~covered
        for i, j in _runs(missed):
            run = [r for r in _runs(free[:, b]) if r[0] <= i < r[1]][0]
            width = (run[1] - run[0]) * spacing
            if width < found.step:
                continue  # a free window the sampling of colliding stretches may skip
            grazing = max(cm.clearance(Q[m, b]) for m in range(i, j))
            assert grazing <= cm.margin + GRAZING, (
                f"branch {b}: free parameters {t[i]:.9f} … {t[j - 1]:.9f} (a free run {width:.4g} rad "
                f"wide, clearance up to {grazing:.3g} m) lie in no free interval {found.branches[b]} "
                "nor undecided stretch"
            )
    return int(free.sum())


# -- the Panda in MotionBenchMaker scenes -----------------------------------------------------


@pytest.mark.parametrize(
    ("scenario", "k"), [pytest.param("bookshelf_small", 1, marks=pytest.mark.slow), ("box", 3)]
)
def test_panda_free_intervals_against_a_dense_scan(scenario, k):
    cm, _, goal = problem(scenario, k)
    ik = pl.ik.PandaIK(cm.arm)
    T = cm.arm.fk(goal)
    found = cf.free_intervals(ik, T, cm)
    assert check_against_scan(ik, T, cm, found) > 0
    # the goal's own q7 is free: a returned interval holds it (its branch is the goal's)
    assert any(lo - found.tol <= goal[6] <= hi + found.tol for lo, hi in found.union())
    assert ik.intervals(T, collision=cm) == found.union()


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["bookshelf_small", "bookshelf_thin", "cage", "table_under_pick"])
@pytest.mark.parametrize("k", [2, 5])
def test_panda_free_intervals_against_a_dense_scan_more(scenario, k):
    cm, _, goal = problem(scenario, k)
    ik = pl.ik.PandaIK(cm.arm)
    T = cm.arm.fk(goal)
    assert check_against_scan(ik, T, cm, cf.free_intervals(ik, T, cm)) > 0


def _parameter_range(ik, T):
    ends = [x for ivs in cf._Family(ik, T).limits for iv in ivs for x in iv]
    return min(ends), max(ends)


def _check_nearest(ik, cm, T, q_ref, q, *, n: int = 20_000):
    """The answer is free, in limits, reproduces T; no scanned free sample is nearer (up to the scan)."""
    arm = cm.arm
    assert _pose_error(arm, q, T) <= 1e-9
    assert arm.within_limits(q)
    assert not cm.in_collision(q)
    q0 = ik.nearest(T, q_ref)
    if not cm.in_collision(q0):
        np.testing.assert_array_equal(q, q0)
        return
    _, free, Q = _scan(ik, T, cm, *_parameter_range(ik, T), n)
    d = np.linalg.norm(np.where(free[..., None], Q, np.nan) - q_ref, axis=-1)
    spacing = np.nanmax(np.linalg.norm(np.diff(Q, axis=0), axis=-1))
    assert np.linalg.norm(q - q_ref) <= float(np.nanmin(d)) + spacing + 1e-9


@pytest.mark.parametrize(("scenario", "k"), [("box", 1), ("table_pick", 4)])
def test_panda_nearest_with_collision(scenario, k):
    cm, start, goal = problem(scenario, k)
    ik = pl.ik.PandaIK(cm.arm)
    T = cm.arm.fk(goal)
    q = ik.nearest(T, start, collision=cm)
    _check_nearest(ik, cm, T, start, q)


def test_panda_limits_only_nearest_collides_and_the_free_one_is_found():
    """bookshelf_small 2: the limits-only nearest of the goal pose collides (checked here)."""
    cm, start, goal = problem("bookshelf_small", 2)
    ik = pl.ik.PandaIK(cm.arm)
    T = cm.arm.fk(goal)
    assert cm.in_collision(ik.nearest(T, start))
    q = ik.nearest(T, start, collision=cm)
    _check_nearest(ik, cm, T, start, q)


def test_panda_solve_all_with_collision_rows_are_free():
    cm, _, goal = problem("box", 3)
    ik = pl.ik.PandaIK(cm.arm)
    T = cm.arm.fk(goal)
    Q = ik.solve_all(T, per_interval=5, collision=cm)
    assert len(Q) >= 5
    assert not cm.in_collision_batch(Q).any()
    assert max(_pose_error(cm.arm, q, T) for q in Q) <= 1e-9
    assert all(cm.arm.within_limits(q) for q in Q)


# -- a ball at the elbow of the limits-only nearest: ARMAR, the Panda, the iiwa (SRS) ---------


def _solver(which):
    if which == "armar":
        arm = armar()
        return arm, pl.ik.ArmarIK(arm)
    if which == "srs":
        arm = pl.robots.iiwa7()
        return arm, pl.ik.SrsIK(arm)
    return panda(), pl.ik.PandaIK(panda())


@pytest.mark.parametrize("which", ["armar", "panda", "srs"])
@pytest.mark.parametrize(
    "seed", [1, pytest.param(2, marks=pytest.mark.slow), pytest.param(3, marks=pytest.mark.slow)]
)
def test_nearest_around_a_ball_at_the_elbow(which, seed):
    """The limits-only nearest's elbow (joint 4's origin) inside a 4 cm ball: it collides."""
    arm, ik = _solver(which)
    rng = np.random.default_rng(seed)
    q_ref = rng.uniform(arm.lower, arm.upper) * 0.8
    T = arm.fk(q_ref)
    q0 = ik.nearest(T, q_ref)
    data = arm._model.createData()
    pin.forwardKinematics(arm._model, data, q0)
    pose = np.eye(4)
    pose[:3, 3] = data.oMi[4].translation
    cm = CollisionModel(arm, Scene([SceneObject("ball", (Shape.sphere(0.04, pose=pose),))]))
    assert cm.in_collision(q0)
    try:
        q = ik.nearest(T, q_ref, collision=cm)
    except Unreachable:  # then the scan finds no free run as wide as the search's grid
        _, free, _ = _scan(ik, T, cm, *_parameter_range(ik, T), 20_000)
        spacing = (lambda lo, hi: (hi - lo) / 19_999)(*_parameter_range(ik, T))
        widest = max(
            ((j - i) * spacing for b in range(free.shape[1]) for i, j in _runs(free[:, b])), default=0.0
        )
        assert widest < cf.NEAREST_STEP
        return
    _check_nearest(ik, cm, T, q_ref, q)


# -- random scenes near the arm: ARMAR and the Panda --------------------------------------------


def _boxes_near(arm, q, rng, count):
    """``count`` boxes of 4–12 cm centred 8–20 cm from random joint origins of the arm at q."""
    data = arm._model.createData()
    pin.forwardKinematics(arm._model, data, q)
    objects = []
    for i in range(count):
        j = int(rng.integers(3, arm.n))
        centre = data.oMi[j].translation + rng.uniform(0.08, 0.2) * _unit(rng.normal(size=3))
        pose = np.eye(4)
        pose[:3, 3] = centre
        objects.append(SceneObject(f"box{i}", (Shape.box(*rng.uniform(0.04, 0.12, size=3), pose=pose),)))
    return Scene(objects)


def _unit(v):
    return v / np.linalg.norm(v)


@functools.cache
def armar():
    return pl.robots.armar7()


def random_boxes_against_a_dense_scan(arm, ik, seed, count, **options):
    """Boxes near the arm at a random pose's solution: the scan truths, and nearest's answer."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(arm.lower, arm.upper)
    T = arm.fk(q)
    cm = CollisionModel(arm, _boxes_near(arm, q, rng, count))
    found = cf.free_intervals(ik, T, cm, **options)
    check_against_scan(ik, T, cm, found, n=4000)
    if found.union():  # a free solution exists: nearest finds one (or a free run is narrow)
        q_free = ik.nearest(T, q, collision=cm)
        assert not cm.in_collision(q_free) and _pose_error(arm, q_free, T) <= 1e-9


FEW = settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MANY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SCENES = {"seed": st.integers(0, 2**32 - 1), "count": st.integers(1, 3)}


@FEW
@given(**SCENES)
def test_random_boxes_armar(seed, count):
    random_boxes_against_a_dense_scan(armar(), pl.ik.ArmarIK(armar()), seed, count, tol=1e-4, step=0.05)


# seed 1: a free run that reached into an undecided stretch was cut at the stretch's start,
# 5e-3 rad short of the free run's collision end (the cells deferred after the last collision
# were left blocked instead of evaluated from the right)
@settings(FEW, max_examples=2)
@given(**SCENES)
@example(seed=1, count=1)
def test_random_boxes_panda(seed, count):
    random_boxes_against_a_dense_scan(panda(), pl.ik.PandaIK(panda()), seed, count, tol=1e-4, step=0.05)


@pytest.mark.slow
@MANY
@given(**SCENES)
def test_random_boxes_armar_many(seed, count):
    random_boxes_against_a_dense_scan(armar(), pl.ik.ArmarIK(armar()), seed, count)


@pytest.mark.slow
@MANY
@given(**SCENES)
def test_random_boxes_panda_many(seed, count):
    random_boxes_against_a_dense_scan(panda(), pl.ik.PandaIK(panda()), seed, count)


# -- the self-motion bound --------------------------------------------------------------------


def _branch_of(ik, T, b):
    def evaluate(t):
        t = np.asarray(t, dtype=float)
        q, ok = ik.solve_batch(np.broadcast_to(T, (t.size, 4, 4)).copy(), t)
        return np.where(ok[:, b, None], q[:, b], np.nan)

    return evaluate


@pytest.mark.parametrize("which", ["panda", "armar", "srs"])
def test_self_motion_balls_hold_dense_samples(which):
    rng = np.random.default_rng(7)
    if which == "panda":
        arm = panda()
        ik = pl.ik.PandaIK(arm)
    elif which == "armar":
        arm = armar()
        ik = pl.ik.ArmarIK(arm)
    else:
        arm = pl.robots.iiwa7()
        ik = pl.ik.SrsIK(arm)
    checked = 0
    for _ in range(20):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)
        fam = cf._Family(ik, T)
        motion = fam.motion
        for b in range(fam.n_branches):
            for lo, hi in fam.limits[b]:
                if hi - lo < 1e-3:
                    continue
                ev = _branch_of(ik, T, b)
                cells = tube(ev, motion, lo, min(hi, lo + 0.3), max_step=0.05, min_step=1e-6, max_cells=2000)
                for k in np.flatnonzero(cells.proved)[:10]:
                    s = np.linspace(cells.t[k], cells.t[k + 1], 50)
                    Q = ev(s)
                    dist = np.linalg.norm(Q - cells.center[k], axis=1)
                    assert np.nanmax(dist) <= cells.radius[k] + 1e-12
                    checked += 1
        if checked > 30:
            break
    assert checked > 15


@pytest.mark.parametrize("theta4", [0.0, 1e-7, 1e-5])
def test_a_tube_singular_all_along_is_not_halved(theta4):
    """The general G on the iiwa 7 with the elbow (nearly) stretched: σ_min(G) ~ θ4 all along.

    Every first-round cell's both ends certify less than min_step (h_max = σ̄ / (4 L_G ‖v̄‖) at
    the samples), so the tube evaluates its first samples only and leaves every cell unproved:
    before, it halved them down to min_step (14-15 s of CPU for the collision= intervals, which
    now take the split bound on exact SRS arms: test_split_bound_proves_the_stretched_elbow).
    """
    arm = pl.robots.iiwa7()
    ik = pl.ik.SrsIK(arm)
    T = arm.fk(np.array([0.3, 0.8, -0.4, theta4, 0.5, -0.9, 0.2]))
    fam = cf._Family(ik, T)
    motion = SelfMotion.of_arm_angle(arm, fam.motion.axis)
    b = next(b for b in range(fam.n_branches) if fam.limits[b])
    lo, hi = fam.limits[b][0]
    calls = []
    branch = _branch_of(ik, T, b)

    def ev(t):
        calls.append(np.size(t))
        return branch(t)

    cells = tube(ev, motion, lo, hi, max_step=0.01, min_step=1e-6, max_cells=20_000)
    assert len(calls) == 1 and not cells.proved.any()
    Q = cells.q[np.all(np.isfinite(cells.q), axis=1)]
    assert len(Q) > 100
    sigma, v = motion.speeds(Q)  # the reason: h_max below min_step at every sample
    with np.errstate(invalid="ignore", divide="ignore"):
        h_max = np.where(sigma > 0, sigma / (4.0 * motion.lipschitz * np.linalg.norm(v, axis=1)), 0.0)
    assert np.all(np.nan_to_num(h_max) < 1e-6)


# -- the split bound of an SRS arm's arm angle: G̃ = diag(J_s, J_w) -------------------------


@pytest.fixture(scope="module")
def srs_arms(tmp_path_factory):
    """The iiwa 7 (exact) and pybullet's iiwa 14 text at full precision (misfit 2.2e-16: rpy's π/2)."""
    path = tmp_path_factory.mktemp("split") / "iiwa14_pybullet.urdf"
    path.write_text(iiwa_urdf(None))
    arms = {"iiwa7": pl.robots.iiwa7(), "pybullet": pl.robots.from_urdf(str(path), tip="tool0")}
    return {k: (arm, pl.ik.SrsIK(arm)) for k, arm in arms.items()}


def _stretched_pose(arm, u, theta4):
    """A configuration from fractions u (7,) of the ranges, |θ2|, |θ6| ≥ 0.1, θ4 given."""
    q = arm.lower + np.asarray(u) * (arm.upper - arm.lower)
    for j in (1, 5):
        q[j] = math.copysign(max(abs(q[j]), 0.1), q[j])
    q[3] = theta4
    return q


STRETCH = st.sampled_from([0.0, 1e-9, -1e-7, 1e-5, -1e-3, 3e-3, 1e-2, 0.3])
FRACTIONS = st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7)


def test_split_lipschitz_constant_holds_on_random_pairs():
    """‖G̃(q) − G̃(q')‖₂ ≤ L_G̃ ‖q − q'‖ on random pairs, G̃ from Pinocchio's joint Jacobian."""
    arm = pl.robots.iiwa7()
    motion = SelfMotion.of_srs_arm_angle(arm, np.array([0.0, 0.0, 1.0]))
    rng = np.random.default_rng(5)
    Q1 = rng.uniform(arm.lower, arm.upper, size=(400, 7))
    Q2 = Q1 + rng.normal(scale=rng.choice([1e-3, 0.3, 1.0], size=(400, 1)), size=Q1.shape)

    def G(q):
        pin.computeJointJacobians(arm._model, arm.data, q)
        W = pin.getJointJacobian(arm._model, arm.data, 7, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[3:]
        out = np.zeros((6, 6))
        out[:3, :3], out[3:, 3:] = W[:, :3], W[:, 4:]
        return out

    ratio = [np.linalg.norm(G(a) - G(b), ord=2) / np.linalg.norm(a - b) for a, b in zip(Q1, Q2, strict=True)]
    assert max(ratio) <= motion.lipschitz == pytest.approx(math.sqrt(18.0))
    assert max(ratio) > 0.3 * motion.lipschitz  # not vacuous


@settings(max_examples=12, deadline=None, derandomize=True)
@given(which=st.sampled_from(["iiwa7", "pybullet"]), u=FRACTIONS, theta4=STRETCH)
def test_split_speed_is_the_branch_derivative(srs_arms, which, u, theta4):
    """v̄ of G̃ against central differences of the closed form's branch, θ4 from 0 to 0.3.

    And the general G's v̄ where G is not singular (the same q'); at the stretched elbow only
    G̃ has one.
    """
    arm, ik = srs_arms[which]
    T = arm.fk(_stretched_pose(arm, u, theta4))
    fam = cf._Family(ik, T)
    assert fam.motion.split
    general = SelfMotion.of_arm_angle(arm, fam.motion.axis)
    checked = 0
    for b in range(fam.n_branches):
        for lo, hi in fam.limits[b]:
            if hi - lo < 0.02:
                continue
            t = np.linspace(lo + 0.005, hi - 0.005, 6)
            ev = _branch_of(ik, T, b)
            d = 1e-6
            fd = (ev(t + d) - ev(t - d)) / (2 * d)
            sigma, v = fam.motion.speeds(ev(t))
            ok = np.isfinite(fd).all(axis=1) & (sigma > 1e-3)
            assert np.abs(v[ok] - fd[ok]).max(initial=0.0) <= 1e-6 * (1.0 + np.abs(fd[ok]).max(initial=0.0))
            s_g, v_g = general.speeds(ev(t))
            good = ok & (s_g > 1e-3)
            assert np.abs(v_g[good] - v[good]).max(initial=0.0) <= 1e-8
            checked += int(ok.sum())
    assert checked > 0


@settings(max_examples=6, deadline=None, derandomize=True)
@given(which=st.sampled_from(["iiwa7", "iiwa14"]), u=FRACTIONS, theta4=STRETCH)
def test_split_bound_proves_the_stretched_elbow(which, u, theta4):
    """With a ball at the elbow, θ4 from 0 to 0.3: the free intervals against a dense scan.

    Nearly all of the parameter is decided (free or colliding) and each proved ball holds the
    branch's dense samples. With the general G at |θ4| ≤ 3e-3 all of it was undecided (and the
    call took 9-23 s of CPU near 1e-3).
    """
    arm = pl.robots.iiwa7() if which == "iiwa7" else pl.robots.iiwa14()
    ik = pl.ik.SrsIK(arm)
    q = _stretched_pose(arm, u, theta4)
    T = arm.fk(q)
    data = arm._model.createData()
    pin.forwardKinematics(arm._model, data, q)
    pose = np.eye(4)
    pose[:3, 3] = data.oMi[4].translation + 0.12 * _unit(np.array([u[0] - 0.5, u[1] - 0.5, 1.0]))
    cm = CollisionModel(arm, Scene([SceneObject("ball", (Shape.sphere(0.05, pose=pose),))]))
    found = cf.free_intervals(ik, T, cm)
    check_against_scan(ik, T, cm, found, n=4000)
    span = sum(hi - lo for ivs in found.limits for lo, hi in ivs)
    undecided = sum(hi - lo for ivs in found.unproven for lo, hi in ivs)
    assert span > 0.1 and undecided <= 1e-3 * span, (span, undecided, found.unproven)
    fam = cf._Family(ik, T)
    for b in range(fam.n_branches):
        for lo, hi in fam.limits[b][:1]:
            ev = _branch_of(ik, T, b)
            cells = tube(ev, fam.motion, lo, min(hi, lo + 0.2), max_step=0.05, min_step=1e-6, max_cells=2000)
            for k in np.flatnonzero(cells.proved)[:: max(1, cells.proved.sum() // 8)]:
                Q = ev(np.linspace(cells.t[k], cells.t[k + 1], 40))
                dist = np.linalg.norm(Q - cells.center[k], axis=1)
                assert np.nanmax(dist) <= cells.radius[k] + 1e-12


@pytest.mark.parametrize("which", ["armar", "srs"])
def test_lipschitz_constant_of_g_holds_on_random_pairs(which):
    rng = np.random.default_rng(3)
    arm = armar() if which == "armar" else pl.robots.iiwa7()
    motion = (
        SelfMotion.of_joint(arm, 0)
        if which == "armar"
        else SelfMotion.of_arm_angle(arm, _unit(rng.normal(size=3)))
    )
    Q1 = rng.uniform(arm.lower, arm.upper, size=(300, 7))
    Q2 = Q1 + rng.normal(scale=0.3, size=Q1.shape)

    def G(Q):
        out = np.zeros((len(Q), 7, 7))
        for k, q in enumerate(Q):
            pin.computeJointJacobians(arm._model, arm.data, q)
            J = pin.getJointJacobian(arm._model, arm.data, 7, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            out[k, :6] = J
            if motion.joint is not None:
                out[k, 6, motion.joint] = 1.0
            else:
                out[k, 6, :3] = motion.axis @ J[3:, :3]
        return out

    ratio = np.linalg.norm(G(Q1) - G(Q2), ord=2, axis=(1, 2)) / np.linalg.norm(Q1 - Q2, axis=1)
    assert ratio.max() <= motion.lipschitz
    assert ratio.max() > 0.05 * motion.lipschitz  # the bound is not vacuous


# -- bad input ----------------------------------------------------------------------------------


def test_collision_argument_is_checked():
    cm, start, goal = problem("box", 1)
    ik = pl.ik.PandaIK(cm.arm)
    T = cm.arm.fk(goal)
    with pytest.raises(InvalidInput, match="CollisionModel"):
        ik.nearest(T, start, collision="scene")
    other = CollisionModel(armar(), Scene())
    with pytest.raises(InvalidInput, match="not the solver's arm"):
        ik.intervals(T, collision=other)
    with pytest.raises(InvalidInput, match="branch"):
        ik.intervals(T, collision=cm, branch=9)
    with pytest.raises(InvalidInput, match="tol"):
        cf.free_intervals(ik, T, cm, tol=math.nan)


# -- follow and the planner's goal step --------------------------------------------------------


def test_panda_follow_with_collision_replaces_the_colliding_samples():
    """bookshelf_small 2: the path starts where the limits-only nearest collides."""
    cm, start, goal = problem("bookshelf_small", 2)
    arm = cm.arm
    ik = pl.ik.PandaIK(arm)
    Ts = np.repeat(arm.fk(goal)[None], 8, axis=0)
    Ts[:, 2, 3] += np.linspace(0.0, 0.007, 8)  # 1 mm steps up
    plain = ik.follow(Ts, q0=start)
    assert cm.in_collision_batch(plain.q).any()
    traj = ik.follow(Ts, q0=start, collision=cm)
    assert not cm.in_collision_batch(traj.q).any()
    assert max(_pose_error(arm, q, T) for q, T in zip(traj.q, Ts, strict=True)) <= 1e-9
    assert all(arm.within_limits(q) for q in traj.q)
    assert traj.info["collision"]["replaced"]


def test_planning_pose_goal_starts_from_the_free_nearest():
    from planner.planning.goals import goal_configurations

    cm, start, goal = problem("bookshelf_small", 2)
    arm = cm.arm
    T = arm.fk(goal)
    goals, source, _ = goal_configurations(cm, start, T)
    assert source == "closed-form"
    assert not cm.in_collision_batch(goals).any()
    assert _pose_error(arm, goals[0], T) <= 1e-9
    # nearer than every free sample of the limits intervals (what the planner used alone before)
    Q = pl.ik.PandaIK(arm).solve_all(T, per_interval=24)
    F = Q[~cm.in_collision_batch(Q)]
    assert np.linalg.norm(goals[0] - start) <= np.min(np.linalg.norm(F - start, axis=1)) + 1e-12
