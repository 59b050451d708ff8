"""Task problems: sequences of via points (``[[via]]``) and pick-and-place (``[pick_place]``).

The truths are written here: the pick-and-place's via points from the pick and place poses
(the offsets along the hand's approach axis), the knot grid from the stop times, the grasped
object's pose in the hand frame from the scene's, and the runner's rows by forward kinematics of
their own motion at the via times.
"""

from __future__ import annotations

import dataclasses
import textwrap

import numpy as np
import pytest
from test_regression import result as shipped_result

import planner as pl
from planner.errors import ProblemFileError
from planner.problems.tasks import aligned_knots

ARMAR = """name = "t"
[robot]
kind = "armar7"
params = { l_s = 0.10, l_u = 0.30, l_f = 0.28, l_h = 0.12 }
[start]
q_deg = [0.0, 45.0, -90.0, 60.0, 90.0, 0.0, 0.0]
"""
Q_PICK = np.radians([10.0, 40.0, -80.0, 70.0, 80.0, 10.0, 5.0])
Q_PLACE = np.radians([-15.0, 50.0, -95.0, 55.0, 95.0, -5.0, 10.0])


def write(tmp_path, text: str) -> str:
    path = tmp_path / "p.toml"
    path.write_text(textwrap.dedent(text))
    return str(path)


def pose_rows(T: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{x:.17g}" for x in row) + "]" for row in T) + "]"


@pytest.fixture(scope="module")
def armar(tmp_path_factory):
    """A reach on the same ARMAR arm as ``ARMAR`` (for its ``arm``)."""
    path = tmp_path_factory.mktemp("armar") / "reach.toml"
    path.write_text(ARMAR + "[target]\nposition = [0.35, 0.2, -0.3]\n")
    return pl.problems.load(str(path))


CAN = '[pick_place.object]\nkind = "cylinder"\nradius = 0.03\nlength = 0.12\nposition = [0.0, 0.0, 0.1]\n'


def pick_place_file(tmp_path, arm, extra: str = "", *, durations="[2.0, 2.0, 1.0]", obj=CAN) -> str:
    """A pick-and-place on ARMAR from FK of Q_PICK to FK of Q_PLACE; ``extra``: top-level tables."""
    key, table = (obj, "") if obj.startswith("object") else ("", obj)
    return write(
        tmp_path,
        ARMAR
        + extra
        + f"""[pick_place]
durations = {durations}
approach = 0.08
retreat = 0.05
axis = "-y"
{key}
[pick_place.pick]
pose = {pose_rows(arm.fk(Q_PICK))}
[pick_place.place]
pose = {pose_rows(arm.fk(Q_PLACE))}
{table}
[optimizer]
knots = 20
cost = "joint"
""",
    )


def test_aligned_knots_is_the_first_grid_with_the_times_on_knots():
    """Against a brute-force search over K with exact rational arithmetic (times in tenths)."""
    from fractions import Fraction

    for duration, times in ((5.0, [2.0, 4.5]), (3.0, [0.8, 1.6]), (6.0, [1.5]), (2.0, [0.3, 1.7])):
        T = Fraction(str(duration))
        ts = [Fraction(str(t)) for t in times]
        truth = next(K for K in range(20, 1001) if all((t * (K - 1) / T).denominator == 1 for t in ts))
        assert aligned_knots(20, duration, times) == truth
    assert aligned_knots(20, 1.0, [1 / np.pi]) is None


def test_pick_place_becomes_five_via_points_along_the_approach_axis(tmp_path, armar):
    arm = armar.arm
    p = pl.problems.load(pick_place_file(tmp_path, arm))
    task, P, L = p.task, arm.fk(Q_PICK), arm.fk(Q_PLACE)
    a_p, a_l = -P[:3, 1], -L[:3, 1]  # the hand's -y axis in the base frame
    expected = [
        (P, P[:3, 3] - 0.08 * a_p, None, False),
        (P, P[:3, 3], 2.0, True),
        (P, P[:3, 3] - 0.05 * a_p, None, False),
        (L, L[:3, 3] - 0.08 * a_l, None, False),
        (L, L[:3, 3], 4.0, True),
    ]
    assert task.kind == "pick_place" and len(task.via) == 5
    for v, (pose, position, t, stop) in zip(task.via, expected, strict=True):
        assert v.kind == "pose" and v.t == t and v.stop is stop and v.tol == 0.0
        np.testing.assert_allclose(v.value[:3, 3], position, atol=1e-12)
        np.testing.assert_allclose(v.value[:3, :3], pose[:3, :3], atol=1e-12)
    np.testing.assert_allclose(task.via[1].value, P, atol=1e-12)
    np.testing.assert_allclose(task.via[4].value, L, atol=1e-12)
    np.testing.assert_allclose(task.target[:3, 3], L[:3, 3] - 0.05 * a_l, atol=1e-12)
    np.testing.assert_allclose(task.target[:3, :3], L[:3, :3], atol=1e-12)
    assert task.duration == 5.0 and p.target is task.target
    # 2 s and 4 s on knots of a 5 s grid: (K - 1) a multiple of 5, the first ≥ 20 is 21
    assert task.knots == 21
    g = task.grasp
    assert (g.t_pick, g.t_place, g.from_scene, g.name) == (2.0, 4.0, False, "grasped")
    (shape,) = g.shapes
    assert shape.kind == "cylinder"
    np.testing.assert_allclose(shape.pose[:3, 3], [0.0, 0.0, 0.1])


def test_a_scene_object_is_grasped_in_the_hand_frame(tmp_path, armar):
    """The can's pose in the hand frame, composed with the pick pose, is its pose in the scene."""
    arm = armar.arm
    P = arm.fk(Q_PICK)
    can = P[:3, 3] + 0.1 * P[:3, 2]
    scene = f"""[scene]
[[scene.cylinder]]
name = "can"
radius = 0.03
length = 0.12
position = [{can[0]:.17g}, {can[1]:.17g}, {can[2]:.17g}]
rpy_deg = [0, 0, 30]
"""
    p = pl.problems.load(pick_place_file(tmp_path, arm, scene, obj='object = "can"'))
    g = p.task.grasp
    assert g.from_scene and g.name == "can"
    world = next(o for o in p.scene.objects if o.name == "can").shapes[0].pose
    np.testing.assert_allclose(P @ g.shapes[0].pose, world, atol=1e-12)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    np.testing.assert_allclose(world[:3, :3], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-12)


@pytest.fixture(scope="module")
def sequence():
    """The shipped sequence's run (shared with the regression test's, run once per session)."""
    result = shipped_result("armar_sequence")
    return result.problem, result


def test_shipped_sequence_passes_its_points(sequence):
    """By FK of the row's own motion: the given times exact, the stop at rest, the free one within 5 mm."""
    problem, result = sequence
    traj, arm = result.rows["optimal"].traj, problem.arm
    points = [np.array(v.value) for v in problem.task.via]
    times = [rec["t"] for rec in traj.info["via"]]
    assert times[:2] == [0.8, 1.6] and 0.0 < times[2] < 3.0 and traj.info["via"][2]["free"]
    q, qd, qdd = traj.at(np.array(times))
    miss = [float(np.linalg.norm(arm.fk(qi)[:3, 3] - p)) for qi, p in zip(q, points, strict=True)]
    assert miss[0] <= 1e-7 and miss[1] <= 1e-7 and miss[2] <= 0.005 + 1e-7
    assert np.max(np.abs(qd[1])) <= 1e-7 and np.max(np.abs(qdd[1])) <= 1e-6
    assert result.rows["optimal"].metrics["via_error_max"] == pytest.approx(max(miss), abs=1e-9)
    np.testing.assert_allclose(arm.fk(traj.q[-1])[:3, 3], problem.task.target, atol=1e-7)
    assert list(result.rows) == ["optimal"] and result.failures == []
    assert result.rows["optimal"].metrics["collision_checked"] is None


def test_a_sequence_of_configurations_with_a_scene_calls_the_hook(tmp_path, monkeypatch):
    """Configuration via points (the QP); with a [scene] the hook's motion becomes the planned row."""
    from planner.problems import tasks

    path = write(
        tmp_path,
        ARMAR
        + """[[via]]
q_deg = [5.0, 40.0, -85.0, 65.0, 85.0, 5.0, 0.0]
t = 1.0
[[via]]
q_deg = [10.0, 35.0, -80.0, 70.0, 80.0, 10.0, 5.0]
tol = 0.01
[target]
position = [0.35, 0.20, -0.30]
[optimizer]
knots = 21
cost = "joint"
duration = 2.0
[scene]
[[scene.sphere]]
name = "ball"
radius = 0.05
position = [1.0, 1.0, 1.0]
""",
    )
    p = pl.problems.load(path)
    res = pl.problems.run(p)
    assert list(res.rows) == ["optimal"] and res.rows["optimal"].metrics["collision_checked"] is False
    traj = res.rows["optimal"].traj
    t = [rec["t"] for rec in traj.info["via"]]
    q = traj.at(np.array(t))[0]
    err = [float(np.max(np.abs(qi - v.value))) for qi, v in zip(q, p.task.via, strict=True)]
    assert err[0] <= 1e-8 and err[1] <= 0.01 + 1e-8
    assert res.rows["optimal"].metrics["via_error_max"] == pytest.approx(max(err), abs=1e-12)
    seen = {}

    def hook(problem, task, motion):
        seen["args"] = (problem, task, motion)
        return motion

    monkeypatch.setattr(tasks, "plan_task", hook)
    res = pl.problems.run(p)
    assert seen["args"][1] is p.task and list(res.rows) == ["optimal", "planned"]
    assert res.rows["planned"].metrics["collision_checked"] is True


def test_shipped_pick_place_grasps_and_releases_at_rest():
    res = shipped_result("panda_pick_place")  # skipped without example-robot-data
    problem = res.problem
    traj, arm, g = res.rows["optimal"].traj, problem.arm, problem.task.grasp
    for t, T in ((g.t_pick, g.pick), (g.t_place, g.place)):
        q, qd, qdd = traj.at(np.array([t]))
        H = arm.fk(q[0])
        assert np.linalg.norm(H[:3, 3] - T[:3, 3]) <= 1e-7
        assert np.linalg.norm(H[:3, :3] - T[:3, :3]) <= 1e-7
        assert np.max(np.abs(qd)) <= 1e-7 and np.max(np.abs(qdd)) <= 1e-6
    assert g.from_scene and g.name == "Can1" and "Can1" in problem.scene.names
    assert res.failures == [] and res.rows["optimal"].metrics["collision_checked"] is True  # the planned row


@pytest.mark.parametrize(
    ("extra", "key", "phrase"),
    [
        ("[[via]]\nposition = [0.3, 0.2, -0.3]\n", "via", "not both"),
        ("[target]\nposition = [0.3, 0.2, -0.3]\n", "target", "derives its final target"),
        ('[[controller]]\nname = "joint"\n', "controller", "compares the optimizer only"),
    ],
)
def test_pick_place_mistakes_name_the_key(tmp_path, armar, extra, key, phrase):
    with pytest.raises(ProblemFileError, match=phrase) as info:
        pl.problems.load(pick_place_file(tmp_path, armar.arm, extra))
    assert info.value.key == key


def test_pick_place_bad_values(tmp_path, armar):
    arm = armar.arm
    with pytest.raises(ProblemFileError, match="no scene object 'can'"):
        pl.problems.load(pick_place_file(tmp_path, arm, obj='object = "can"'))
    with pytest.raises(ProblemFileError, match="common step") as info:
        pl.problems.load(pick_place_file(tmp_path, arm, durations="[1.2345678, 2.3456789, 1.0]"))
    assert info.value.key == "optimizer.knots"
    text = open(pick_place_file(tmp_path, arm)).read()
    head, tail = text.split("[pick_place.place]\npose = ")
    position_only = head + "[pick_place.place]\nposition = [0.3, 0.2, -0.3]\n" + tail.split("\n", 1)[1]
    with pytest.raises(ProblemFileError, match="the place is a hand pose") as info:
        pl.problems.load(write(tmp_path, position_only))
    assert info.value.key == "pick_place.place.position"


@pytest.mark.parametrize(
    ("body", "phrase"),
    [
        (
            "[[via]]\nposition = [0.3, 0.2, -0.3]\n[target]\nposition = [0.35, 0.2, -0.3]\n",
            "needs optimizer.duration",
        ),
        (
            "[[via]]\nposition = [0.3, 0.2, -0.3]\nq_deg = [0, 45, -90, 60, 90, 0, 0]\n[target]\n"
            "position = [0.35, 0.2, -0.3]\n[optimizer]\nduration = 2.0\n",
            "not both",
        ),
        (
            "[[via]]\nposition = [0.3, 0.2, -0.3]\nt = 3.0\n[target]\nposition = [0.35, 0.2, -0.3]\n"
            "[optimizer]\nduration = 2.0\n",
            "optimizer.duration = 2 s",
        ),
        (
            "[[via]]\nposition = [0.3, 0.2, -0.3]\nrot_tol_deg = 2.0\n[target]\n"
            "position = [0.35, 0.2, -0.3]\n[optimizer]\nduration = 2.0\n",
            "applies to a pose",
        ),
        (
            "[[via]]\nposition = [0.3, 0.2, -0.3]\nspeed = 1\n[target]\nposition = [0.35, 0.2, -0.3]\n"
            "[optimizer]\nduration = 2.0\n",
            "speed",
        ),
    ],
)
def test_sequence_mistakes_are_reported(tmp_path, body, phrase):
    with pytest.raises(ProblemFileError, match=phrase):
        pl.problems.load(write(tmp_path, ARMAR + body))


# -- the planned row: planner.plan through the stops, the can carried --------------------------------


class _Phase:
    """An independent collision check of the problem's Panda among world objects.

    Its URDF read by Pinocchio, its meshes by coal; ``objects`` [(name, shapes in the base
    frame)], ``held`` [(Shape, placement in joint 7's frame)] on joint 7, ``skip``: object
    names never checked against the links on joint 7 (the hand closing on them).
    """

    def __init__(self, problem, objects, held=(), skip=()):
        import pinocchio as pin
        from independent import primitive as _primitive

        self.pin = pin
        self.model = problem.arm.model
        self.data = self.model.createData()
        urdf = problem.arm.geometry.source
        share = urdf.split("/example-robot-data/robots/")[0]
        g = pin.buildGeomFromUrdf(self.model, urdf, pin.COLLISION, package_dirs=[share])
        links = len(g.geometryObjects)
        g.addAllCollisionPairs()
        srdf = urdf.replace("urdf/panda.urdf", "srdf/panda.srdf")
        with open(srdf) as fh:
            pin.removeCollisionPairsFromXML(self.model, g, fh.read())
        n = self.model.njoints - 1
        on_hand = [g.geometryObjects[i].parentJoint == n for i in range(links)]
        for name, shapes in objects:
            for k, s in enumerate(shapes):
                gid = g.addGeometryObject(
                    pin.GeometryObject(
                        f"{name}/{k}", 0, pin.SE3(s.pose[:3, :3], s.pose[:3, 3]), _primitive(s)
                    )
                )
                for i in range(links):
                    if not (on_hand[i] and name in skip):
                        g.addCollisionPair(pin.CollisionPair(i, gid))
        worlds = len(g.geometryObjects)
        for k, (s, M) in enumerate(held):
            gid = g.addGeometryObject(
                pin.GeometryObject(f"held/{k}", n, pin.SE3(M[:3, :3], M[:3, 3]), _primitive(s))
            )
            for i in range(worlds):
                if i >= links or not on_hand[i]:
                    g.addCollisionPair(pin.CollisionPair(i, gid))
        self.geometry, self.gdata = g, pin.GeometryData(g)

    def clearance(self, Q, *, every: int = 10) -> float:
        """0 on a contact at a row of Q, else the least distance of the pairs at every ``every``-th row."""
        pin, best = self.pin, np.inf
        for k, q in enumerate(Q):
            if pin.computeCollisions(self.model, self.data, self.geometry, self.gdata, q, True):
                return 0.0
            if k % every == 0:
                pin.computeDistances(self.model, self.data, self.geometry, self.gdata, q)
                best = min(best, min(r.min_distance for r in self.gdata.distanceResults))
        return best


def _joint_frame(problem, q) -> np.ndarray:
    import pinocchio as pin

    model = problem.arm.model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    return data.oMi[model.njoints - 1].homogeneous


def test_shipped_pick_place_planned_row_stops_on_its_via_points():
    res = shipped_result("panda_pick_place")  # skipped without example-robot-data
    problem, task = res.problem, res.problem.task
    assert res.failures == [] and "planned" in res.rows
    traj = res.rows["planned"].traj
    info = traj.result
    assert info.certificate["ok"] and info.min_clearance > 0.0
    assert res.rows["planned"].metrics["collision_checked"] is True
    legs = info.legs
    assert len(legs) == len(task.via) + 1
    ends = np.array([leg["end_time"] for leg in legs])
    q, qd, qdd = traj.at(ends)[:3]
    for k, v in enumerate(task.via):  # every via point reached (FK), at rest
        np.testing.assert_allclose(problem.arm.fk(q[k]), v.value, atol=1e-9)
    np.testing.assert_allclose(problem.arm.fk(q[-1]), task.target, atol=1e-9)
    assert np.max(np.abs(qd)) <= 1e-9 and np.max(np.abs(qdd)) <= 1e-7
    assert [r["t"] for r in traj.info["via"]] == ends[:-1].tolist()


def test_shipped_pick_place_is_planned_collision_free_with_the_can_carried():
    """Coal on dense samples (5 ms; distances at every 10th), phase by phase."""
    res = shipped_result("panda_pick_place")  # skipped without example-robot-data
    problem, task = res.problem, res.problem.task
    traj = res.rows["planned"].traj
    info = traj.result
    legs = info.legs
    q = traj.at(np.array([leg["end_time"] for leg in legs]))[0]
    # the independent check, phase by phase: the can in the scene, carried, left at the place
    g = task.grasp
    times = [v.t for v in task.via]
    pick, place = times.index(g.t_pick), times.index(g.t_place)
    scene = problem.scene
    others = [(o.name, o.shapes) for o in scene.objects if o.name != g.name]
    can = scene[g.name].shapes
    grip = np.linalg.inv(_joint_frame(problem, q[pick]))  # the can in joint 7's frame, by Pinocchio
    held = [(s, grip @ s.pose) for s in can]
    release = _joint_frame(problem, q[place])
    left = [dataclasses.replace(s, pose=release @ M) for s, M in held]
    phases = {
        "reach": _Phase(problem, [*others, (g.name, can)]),
        "grasp": _Phase(problem, [*others, (g.name, can)], skip={g.name}),
        "carry": _Phase(problem, others, held=held),
        "release": _Phase(problem, [*others, (g.name, left)], skip={g.name}),
    }
    # the check sees contact: the obstacle-free optimum passes through the scene near 6.25 s
    assert phases["carry"].clearance(res.rows["optimal"].traj.at(np.array([6.25]))[0]) == 0.0
    for i, leg in enumerate(legs):
        kind = "reach" if i < pick else "grasp" if i == pick else "carry" if i <= place else "release"
        t = np.linspace(
            leg["start_time"],
            leg["end_time"],
            int(np.ceil((leg["end_time"] - leg["start_time"]) / 0.005)) + 1,
        )
        d = phases[kind].clearance(traj.at(t)[0])
        assert d > 0.0, f"leg {i} ({kind}) in contact on the independent check"
        assert d >= leg["min_clearance"] - info.certificate["tol"] - 1e-6, (i, d, leg["min_clearance"])
    # attach's placement of the can on joint 7 is the one Pinocchio gives at the grasp
    from planner.collision import attach

    body = attach(problem.arm, g.shapes, name=g.name).geometry.bodies[-1]
    np.testing.assert_allclose(body.shapes[0].pose, held[0][1], atol=1e-8)
