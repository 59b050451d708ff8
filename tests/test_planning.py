"""planner.plan on MotionBenchMaker Panda problems, checked against truths built here.

* **collision**: an independent check made from the URDF (:class:`independent.Independent`:
  ``pin.buildGeomFromUrdf`` for the objects, their joints and placements; each mesh read again
  by the tests' OBJ reader into a coal BVH, as coal's assimp loader mis-joins the parts of
  link6.obj; every pair, the SRDF's removed; the scene's shapes as coal primitives) on ``at(t)``
  resampled densely, not the planner's certificate;
* **limits**: the exact ranges of the trajectory's own piecewise polynomial (its derivatives'
  roots, :class:`planner.polynomial.PiecewisePolynomial`) and finite differences of dense samples;
* **optimality**: without obstacles the plan is the transcription's optimum, which
  :func:`planner.trajopt.min_jerk` (per-joint convex QPs) computes independently;
* **poses**: forward kinematics of the last configuration.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from independent import Independent

import planner as pl
from planner.collision import Scene, Shape
from planner.collision.yaml_safe import read_yaml
from planner.errors import InfeasibleProblem, InvalidInput, NotConverged, Unreachable
from planner.results import PlanInfo

MBM = Path(__file__).parent / "data" / "mbm" / "panda"
PROBLEMS = MBM / "problems"
#: Franka's published acceleration limits of the Panda [rad/s²].
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])


@functools.cache
def panda():
    return pl.robots.from_urdf(
        MBM / "panda.urdf", tip="panda_hand", srdf=MBM / "panda.srdf", spheres=MBM / "panda_spherized.urdf"
    )


@functools.cache
def request(scenario: str, index: int) -> tuple[Scene, np.ndarray, np.ndarray]:
    """(scene, start, goal) of a MotionBenchMaker problem (fingers dropped)."""
    arm = panda()
    folder = PROBLEMS / f"{scenario}_panda"
    scene = Scene.from_moveit(folder / f"scene{index:04d}.yaml")
    req = read_yaml(folder / f"request{index:04d}.yaml")
    js = req["start_state"]["joint_state"]
    start = np.array([js["position"][js["name"].index(n)] for n in arm.joint_names])
    goal = {c["joint_name"]: c["position"] for c in req["goal_constraints"][0]["joint_constraints"]}
    return scene, start, np.array([goal[n] for n in arm.joint_names])


# -- the independent collision check --------------------------------------------------------------


_CHECKS: dict[int, tuple[Scene | None, Independent]] = {}


def independent(scene: Scene | None) -> Independent:
    """The Independent check of ``scene``, built once per scene object (the scenes are cached)."""
    if id(scene) not in _CHECKS:
        _CHECKS[id(scene)] = (
            scene,
            Independent(panda().model, scene),
        )  # the scene kept: its id stays its own
    return _CHECKS[id(scene)][1]


def verify(traj: pl.Trajectory, scene, *, dt: float = 0.002, every: int = 10) -> float:
    """Resample at(t) every dt: 0 on a contact at a sample, else the least clearance of each ``every``-th."""
    t = np.linspace(traj.t[0], traj.t[-1], int(np.ceil(traj.duration / dt)) + 1)
    check = independent(scene)
    Q = traj.at(t)[0]
    if any(check.closer_than(q, 0.0) for q in Q):
        return 0.0
    return min(check.clearance(q) for q in Q[::every])


# -- one solved problem, checked --------------------------------------------------------------------


@functools.cache
def box_plan() -> pl.Trajectory:
    scene, start, goal = request("box", 1)
    return pl.plan(panda(), scene, start, goal, a_max=A_MAX)


def test_mbm_box_problem_is_free_on_the_meshes_between_samples_and_the_bound_holds():
    traj = box_plan()
    scene, start, goal = request("box", 1)
    r = traj.result
    assert isinstance(r, PlanInfo)
    assert r.status == "optimized" and r.certificate["ok"]
    least = verify(traj, scene)
    assert least > 0.0
    # the certificate's bound is a lower bound of the true clearance (coal's tolerance aside)
    assert r.min_clearance <= least + 1e-6
    # rest to rest, from the start to the goal exactly
    q, qd, qdd = traj.at(np.array([traj.t[0], traj.t[-1]]))
    np.testing.assert_array_equal(q[0], start)
    np.testing.assert_allclose(q[1], goal, atol=1e-12)
    np.testing.assert_allclose(qd, 0.0, atol=1e-9)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-6)


def test_limits_hold_at_every_time_and_the_duration_is_the_shortest():
    traj = box_plan()
    arm = panda()
    p = traj.polynomial
    low, high = p.ranges(0)
    assert np.all(low.min(axis=0) >= arm.lower - 1e-12) and np.all(high.max(axis=0) <= arm.upper + 1e-12)
    v = np.maximum(*(np.abs(x) for x in p.ranges(1))).max(axis=0)
    a = np.maximum(*(np.abs(x) for x in p.ranges(2))).max(axis=0)
    ratio = max(float(np.max(v / arm.v_max)), float(np.max(a / A_MAX)))
    assert ratio <= 1.0
    assert ratio > 1.0 - 1e-6  # a limit is reached: no shorter duration keeps them
    # dense finite differences agree with the exact ranges
    t = np.linspace(traj.t[0], traj.t[-1], 20001)
    q = traj.at(t)[0]
    fd = np.diff(q, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(fd).max(axis=0) <= arm.v_max * (1 + 1e-6))


def test_same_seed_same_trajectory():
    scene, start, goal = request("box", 1)
    again = pl.plan(panda(), scene, start, goal, a_max=A_MAX)
    first = box_plan()
    np.testing.assert_array_equal(again.t, first.t)
    np.testing.assert_array_equal(again.q, first.q)
    assert again.result.seed_iterations == first.result.seed_iterations > 0


def test_without_obstacles_the_plan_is_the_transcriptions_optimum():
    arm = panda()
    start = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    goal = start + np.array([0.5, 0.2, -0.3, 0.4, 0.3, -0.2, 0.6])
    traj = pl.plan(arm, None, start, goal)
    r = traj.result
    assert r.status == "optimized" and r.seed_vertices == 2
    ref = pl.trajopt.min_jerk(
        arm, start, q_goal=goal, duration=r.duration, knots=r.knots, cost="joint", v_max=None, solver="qp"
    )
    assert r.cost == pytest.approx(ref.info["joint_jerk"], rel=1e-5)
    np.testing.assert_allclose(traj.q, ref.q, atol=1e-5)


def test_pose_goal_comes_from_the_closed_form_intervals():
    scene, start, goal = request("box", 2)
    arm = panda()
    T = arm.fk(goal)
    traj = pl.plan(arm, scene, start, T, a_max=A_MAX)
    r = traj.result
    assert r.goal_source == "closed-form" and r.goal_candidates > 1
    np.testing.assert_allclose(arm.fk(traj.q[-1]), T, atol=1e-9)
    assert verify(traj, scene, dt=0.005) > 0.0


def test_pose_goal_from_numeric_ik_where_there_is_no_closed_form(monkeypatch):
    import importlib

    from planner.planning import pipeline

    monkeypatch.setattr(importlib.import_module("planner.ik.analytic"), "closed_form_of", lambda arm: None)
    # fewer random starts of the numeric IK than the default 16 (the start's own solution and
    # a few others are enough to exercise the path)
    few = functools.partial(pipeline.goal_configurations, numeric_starts=4)
    monkeypatch.setattr(pipeline, "goal_configurations", few)
    scene, start, goal = request("box", 2)
    arm = panda()
    T = arm.fk(goal)
    traj = pl.plan(arm, scene, start, T, a_max=A_MAX)
    assert traj.result.goal_source == "numeric"
    np.testing.assert_allclose(arm.fk(traj.q[-1]), T, atol=1e-9)


def test_the_fallback_is_the_certified_seed_motion(monkeypatch):
    from planner.planning import optimize

    def fail(self, U0, **kw):
        raise NotConverged("forced failure", status="forced")

    monkeypatch.setattr(optimize.ClearanceQP, "solve", fail)
    scene, start, goal = request("box", 1)
    traj = pl.plan(panda(), scene, start, goal, a_max=A_MAX)
    r = traj.result
    assert r.status == "fallback" and "forced failure" in r.fallback_reason
    assert r.cost == pytest.approx(r.seed_cost)
    assert verify(traj, scene, dt=0.005) > 0.0
    # it stops at every vertex of the polyline: the path is the polyline
    p = traj.polynomial
    qd = p(np.asarray(p.breaks), 1)
    stops = np.flatnonzero(np.all(np.abs(qd) < 1e-9, axis=1))
    assert stops.size >= r.seed_vertices


# -- the stages ---------------------------------------------------------------------------------------


def test_unit_profile_rises_monotonically_from_rest_to_rest():
    from planner.planning.polyline import unit_profile
    from planner.trajopt.transcription import cubic_range, quadratic_range

    for m in range(3, 65):
        p, dp, ddp, u = unit_profile(m)
        low, _ = quadratic_range(dp[:-1], ddp[:-1], u, 1.0 / m)
        assert low.min() >= -1e-12
        lo, hi = cubic_range(p[:-1], dp[:-1], ddp[:-1], u, 1.0 / m)
        assert lo.min() >= -1e-12 and hi.max() <= 1 + 1e-12
        assert p[-1] == 1.0 and dp[-1] == 0.0 and ddp[-1] == 0.0


def test_polyline_motion_stays_on_its_edges():
    from planner.planning.polyline import allocate, polyline_states
    from planner.polynomial import KnotStates

    rng = np.random.default_rng(3)
    V = rng.uniform(-1, 1, (5, 3))
    counts = allocate(V, 24)
    Q, dQ, ddQ, U = polyline_states(V, counts)
    motion = KnotStates(Q, dQ, ddQ, U, 1.0)
    s = np.linspace(0, 1, 4001)
    q = motion.sample(s)[0]
    edges = np.repeat(np.arange(len(counts)), counts)
    for k, x in zip(np.minimum((s * counts.sum()).astype(int), counts.sum() - 1), q, strict=True):
        a, b = V[edges[k]], V[edges[k] + 1]
        w = np.clip((x - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        assert np.linalg.norm(a + w * (b - a) - x) < 1e-12


def test_shortest_duration_reaches_one_limit_exactly():
    from planner.planning.polyline import polyline_states
    from planner.planning.timing import shortest_duration
    from planner.trajopt.transcription import Layout, Solution

    rng = np.random.default_rng(5)
    V = rng.uniform(-1, 1, (4, 2))
    counts = np.array([5, 7, 6])
    states = polyline_states(V, counts)
    layout = Layout(2, int(counts.sum()) + 1)
    x = layout.stack(*states)
    v, a, j = np.array([1.0, 2.0]), np.array([3.0, 1.5]), np.array([50.0, 40.0])
    T = shortest_duration(layout, x, v_max=v, a_max=a, j_max=j, min_duration=1e-3)
    ratios = Solution.from_normalized(layout, x, T).rate_ratios(v, a, j)
    assert max(ratios.values()) <= 1.0 and max(ratios.values()) > 1 - 1e-7
    faster = Solution.from_normalized(layout, x, T * (1 - 1e-6)).rate_ratios(v, a, j)
    assert max(faster.values()) > 1.0
    with pytest.raises(InfeasibleProblem):
        shortest_duration(layout, x, min_duration=1e-3)


def test_a_plate_thinner_than_the_screen_step_is_found_by_the_segment_proof():
    from planner.collision.model import CollisionModel
    from planner.planning.segments import Segments

    arm = panda()
    a = np.array([-0.6, -0.3, 0.0, -2.0, 0.0, 1.7, 0.8])
    b = a.copy()
    b[0] = 0.6
    # a 2 mm plate in the hand's way, half-way
    mid = arm.fk((a + b) / 2)
    plate = Scene.from_table(
        {"box": [{"name": "plate", "size": [0.002, 0.3, 0.3], "position": list(mid[:3, 3])}]}
    )
    seg = Segments(CollisionModel(arm, plate))
    seg.resolution = 1.0  # the screen sees only the end: the proof must find the plate
    assert not seg.free(a, b)
    free = Segments(CollisionModel(arm, None))
    assert free.free(a, b)


def test_proven_segments_are_free_on_dense_resampling():
    from planner.collision.model import CollisionModel
    from planner.planning.segments import Segments

    scene, start, _ = request("bookshelf_small", 2)
    arm = panda()
    seg = Segments(CollisionModel(arm, scene))
    check = independent(scene)
    rng = np.random.default_rng(11)
    proven = 0
    for _ in range(12):
        b = np.clip(start + rng.normal(0, 0.6, arm.n), arm.lower, arm.upper)
        if seg.free(start, b):
            proven += 1
            assert not any(
                check.closer_than(start + s * (b - start), seg.target) for s in np.linspace(0, 1, 1000)
            )
    assert proven >= 2


# -- errors ----------------------------------------------------------------------------------------


def test_each_error_class():
    arm = panda()
    scene, start, goal = request("box", 1)
    hand = arm.fk(start)[:3, 3]
    around = scene.with_object("block", Shape.box(0.3, 0.3, 0.3).placed(_at(hand)))
    with pytest.raises(
        InfeasibleProblem, match=r"start configuration is in collision .* between \S+ and block"
    ):
        pl.plan(arm, around, start, goal)
    outside = goal.copy()
    outside[3] = 1.0
    with pytest.raises(InfeasibleProblem, match="outside the joint limits"):
        pl.plan(arm, scene, start, outside)
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    with pytest.raises(Unreachable, match="no inverse-kinematics solution"):
        pl.plan(arm, scene, start, far)
    target = arm.fk(goal)
    boxed = scene.with_object("cover", Shape.box(0.4, 0.4, 0.4).placed(_at(target[:3, 3])))
    with pytest.raises(Unreachable, match="in collision"):
        pl.plan(arm, boxed, start, target)
    shelf, s2, g2 = request("bookshelf_small", 2)
    with pytest.raises(NotConverged, match="iteration budget"):
        pl.plan(arm, shelf, s2, g2, max_iterations=1)
    with pytest.raises(InfeasibleProblem, match="nothing sets the duration"):
        pl.plan(arm, scene, start, goal, v_max=None)
    for bad in ({"start": np.full(7, np.nan)}, {"goal": np.zeros(3)}, {"margin": -1.0}, {"seed": -2}):
        kwargs = {"start": start, "goal": goal, **bad}
        with pytest.raises(InvalidInput):
            pl.plan(arm, scene, kwargs.pop("start"), kwargs.pop("goal"), **kwargs)


def _at(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


# -- the command --------------------------------------------------------------------------------------


def test_planner_plan_writes_the_trajectory_and_one_line(tmp_path, capsys):
    from planner.cli import main

    problem = Path(__file__).parent / "data" / "plan" / "box_0001.toml"
    code = main(["plan", str(problem), "--out", str(tmp_path)])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert out.out.count("\n") == 1 and "box_0001: optimized" in out.out
    traj = pl.Trajectory.load(tmp_path / "box_0001.npz")
    assert traj.result.certificate["ok"] and np.max(np.diff(traj.t)) <= 0.01 + 1e-12
    assert (tmp_path / "box_0001.csv").is_file()
    bad = tmp_path / "bad.toml"
    text = problem.read_text().replace('"../mbm/', f'"{problem.parent.parent}/mbm/')
    bad.write_text(text.replace("[plan]", "[plan]\nmargins = 1"))
    assert main(["plan", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plan.margins" in err


# -- the whole MotionBenchMaker set (slow) ----------------------------------------------------------

SCENARIOS = [p.name[: -len("_panda")] for p in sorted(PROBLEMS.iterdir()) if p.is_dir()]


@pytest.mark.slow
def test_the_140_mbm_problems_are_solved_and_verified_independently():
    """≥ 98 % planned; every returned motion is free on the meshes at 5 ms samples and within limits."""
    arm = panda()
    solved, failures = 0, []
    for scenario in SCENARIOS:
        for index in range(1, 21):
            scene, start, goal = request(scenario, index)
            try:  # the wall-clock stop raised: a loaded machine must not fail a plan the CPU finishes
                traj = pl.plan(arm, scene, start, goal, a_max=A_MAX, time_limit=600.0)
            except pl.PlannerError as exc:
                failures.append(f"{scenario} {index}: {type(exc).__name__}: {exc}")
                continue
            assert verify(traj, scene, dt=0.005, every=20) > 0.0, (scenario, index)
            p = traj.polynomial
            v = np.maximum(*(np.abs(x) for x in p.ranges(1))).max(axis=0)
            a = np.maximum(*(np.abs(x) for x in p.ranges(2))).max(axis=0)
            assert np.all(v <= arm.v_max) and np.all(a <= A_MAX), (scenario, index)
            solved += 1
    assert solved >= 0.98 * 20 * len(SCENARIOS), failures


def test_a_start_in_self_collision_names_the_pair_and_the_missing_srdf():
    """Without an SRDF the neighbour links of the MotionBenchMaker Panda touch at its start.

    The message names the pair whose exact distance is the clearance (the least of every
    pair's coal distance, computed here one by one) and says to give the SRDF.
    """
    arm = pl.robots.from_urdf(MBM / "panda.urdf", tip="panda_hand")
    start = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    model = pl.collision.CollisionModel(arm, Scene())
    clearance, pair = model.nearest_pair(start)
    model.exact.place(start)
    each = [model.exact.distance(e) for e in range(len(model.pairs))]
    assert clearance == min(each) == model.clearance(start) and pair == model.pairs[int(np.argmin(each))]
    with pytest.raises(InfeasibleProblem) as info:
        pl.plan(arm, Scene(), start, start + 0.1)
    text = str(info.value)
    assert f"between {pair.names[0]} and {pair.names[1]}" in text and "give the arm's SRDF" in text
