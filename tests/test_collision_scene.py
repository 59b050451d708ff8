"""planner.collision.Scene: MoveIt PlanningScene files, [scene] tables, bounds, editing.

Truths independent of the reader: the text of the MotionBenchMaker files (object and type
counts by regular expression), PyYAML's own loader for the values, a quaternion → matrix
conversion by Rodrigues' formula written here (and SciPy's), OBJ vertex lines parsed here,
dense samples of each solid for the bounds, point membership for the capsule's union.
"""

from __future__ import annotations

import math
import pickle
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

import planner as pl
from planner.collision import Scene, SceneObject, Shape
from planner.errors import InvalidInput, ProblemFileError

DATA = Path(__file__).parent / "data" / "mbm" / "panda"
SCENES = sorted((DATA / "problems").glob("*/scene*.yaml"))
MESH = DATA / "meshes" / "collision" / "link0.obj"


def rodrigues(q) -> np.ndarray:
    """R of the quaternion [x, y, z, w] by R = I + sin θ K + (1 − cos θ) K², θ = 2 atan2(|v|, w)."""
    q = np.asarray(q, float) / np.linalg.norm(q)
    v, w = q[:3], q[3]
    s = np.linalg.norm(v)
    if s == 0:
        return np.eye(3)
    theta = 2 * math.atan2(s, w)
    k = v / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K


def pose(position, q) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rodrigues(q), position
    return T


def write(tmp_path, text: str, name: str = "scene.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def same_scene(a: Scene, b: Scene, tol: float = 1e-14) -> None:
    assert a.names == b.names and a.allowed == b.allowed
    for oa, ob in zip(a, b, strict=True):
        assert len(oa.shapes) == len(ob.shapes)
        for sa, sb in zip(oa.shapes, ob.shapes, strict=True):
            assert sa.kind == sb.kind and sa.dims == sb.dims
            np.testing.assert_allclose(sa.pose, sb.pose, atol=tol, rtol=0)
            if sa.kind == "mesh":
                np.testing.assert_array_equal(sa.vertices, sb.vertices)
                np.testing.assert_array_equal(sa.faces, sb.faces)


# -- MotionBenchMaker files -------------------------------------------------------------------


def test_every_mbm_scene_loads_with_the_objects_and_types_its_text_lists():
    assert len(SCENES) == 140
    for path in SCENES:
        text = path.read_text()
        scene = Scene.from_moveit(path)
        ids = re.findall(r"^\s*(?:- )?id: (\S+)$", text, re.M)
        assert list(scene.names) == ids, path
        for kind in ("box", "cylinder"):
            listed = len(re.findall(rf"^\s*(?:- )?type: {kind}$", text, re.M))
            assert sum(s.kind == kind for s in scene.shapes) == listed, (path, kind)
        assert len(scene.shapes) == len(re.findall(r"^\s*(?:- )?type: ", text, re.M))


@pytest.mark.parametrize("index", [0, 45, 77, 139])
def test_shape_poses_and_dimensions_follow_the_file(index):
    """Poses: Rodrigues' formula and SciPy (x, y, z, w order) on PyYAML's values; cylinders (r, h)."""
    path = SCENES[index]
    raw = yaml.safe_load(path.read_text())["world"]["collision_objects"]
    scene = Scene.from_moveit(path)
    for obj, entry in zip(scene, raw, strict=True):
        assert obj.name == entry["id"]
        for shape, prim, p in zip(obj.shapes, entry["primitives"], entry["primitive_poses"], strict=True):
            want = pose(p["position"], p["orientation"])
            np.testing.assert_allclose(shape.pose, want, atol=1e-13, rtol=0)
            scipy_R = Rotation.from_quat(p["orientation"]).as_matrix()
            np.testing.assert_allclose(shape.pose[:3, :3], scipy_R, atol=1e-13, rtol=0)
            dims = prim["dimensions"]
            if prim["type"] == "cylinder":
                assert shape.dims == (dims[1], dims[0])  # MoveIt [height, radius]
            else:
                assert shape.dims == tuple(dims)


def test_a_moveit_cylinder_stands_as_tall_as_its_height():
    """box_panda/scene0001's Can1: [0.14, 0.03] turned about z only: 0.14 m tall, 0.06 m across."""
    scene = Scene.from_moveit(DATA / "problems" / "box_panda" / "scene0001.yaml")
    can = scene["Can1"].shapes[0]
    assert can.kind == "cylinder" and can.dims == (0.03, 0.14)
    lo, hi = Scene([SceneObject("Can1", can)]).bounds()
    assert hi[2] - lo[2] == pytest.approx(0.14, abs=1e-15)
    assert hi[:2] - lo[:2] == pytest.approx([0.06, 0.06], abs=1e-15)


def test_allowed_pairs_are_the_true_entries_of_the_matrix():
    for path in SCENES[::20]:
        acm = yaml.safe_load(path.read_text())["allowed_collision_matrix"]
        names, rows = acm["entry_names"], acm["entry_values"]
        want = {
            tuple(sorted((names[i], names[j])))
            for i in range(len(names))
            for j in range(len(names))
            if i != j and rows[i][j]
        }
        scene = Scene.from_moveit(path)
        assert scene.allowed == want
    assert scene.is_allowed("panda_link1", "panda_link0") and scene.is_allowed("panda_link0", "panda_link1")
    assert not scene.is_allowed("panda_link0", "panda_link5")


@pytest.mark.parametrize("index", [0, 30, 100])
def test_mbm_scenes_round_trip_through_to_moveit(tmp_path, index):
    scene = Scene.from_moveit(SCENES[index])
    scene.to_moveit(tmp_path / "out.yaml")
    same_scene(Scene.from_moveit(tmp_path / "out.yaml"), scene)


def test_every_kind_round_trips_at_random_poses(tmp_path):
    rng = np.random.default_rng(7)
    V = rng.uniform(-0.1, 0.1, (30, 3))
    F = rng.integers(0, 30, (40, 3))

    def T():
        out = np.eye(4)
        out[:3, :3] = Rotation.from_quat(rng.normal(size=4)).as_matrix()
        out[:3, 3] = rng.uniform(-2, 2, 3)
        return out

    scene = Scene(
        [
            SceneObject("crate", [Shape.box(0.3, 0.2, 0.1, pose=T()), Shape.sphere(0.05, pose=T())]),
            SceneObject("pipe", Shape.cylinder(0.02, 1.5, pose=T())),
            SceneObject("rock", Shape.mesh(V, F, pose=T())),
        ],
        allowed=[("crate", "pipe"), ("rock", "panda_link0")],
    )
    scene.to_moveit(tmp_path / "s.yaml", frame="panda_link0")
    same_scene(Scene.from_moveit(tmp_path / "s.yaml"), scene, tol=1e-15)
    text = (tmp_path / "s.yaml").read_text()
    assert "frame_id: panda_link0" in text and "type: cylinder" in text


def test_a_capsule_is_written_as_its_cylinder_and_end_spheres(tmp_path):
    """Membership of 20,000 points: within r of the axis segment ⇔ in the written union."""
    T = pose([0.3, -0.2, 0.5], [0.3, -0.1, 0.4, 0.86])
    r, length = 0.07, 0.4
    Scene([SceneObject("arm_pad", Shape.capsule(r, length, pose=T))]).to_moveit(tmp_path / "c.yaml")
    back = Scene.from_moveit(tmp_path / "c.yaml")["arm_pad"].shapes
    assert sorted(s.kind for s in back) == ["cylinder", "sphere", "sphere"]
    rng = np.random.default_rng(3)
    local = rng.uniform(-1, 1, (20_000, 3)) * [0.1, 0.1, 0.3]  # the capsule's frame
    P = local @ T[:3, :3].T + T[:3, 3]
    z = np.clip(local[:, 2], -length / 2, length / 2)
    in_capsule = np.linalg.norm(local - np.c_[np.zeros((len(P), 2)), z], axis=1) <= r

    def inside(s: Shape) -> np.ndarray:
        q = (P - s.pose[:3, 3]) @ s.pose[:3, :3]
        if s.kind == "sphere":
            return np.linalg.norm(q, axis=1) <= s.dims[0]
        return (np.hypot(q[:, 0], q[:, 1]) <= s.dims[0]) & (np.abs(q[:, 2]) <= s.dims[1] / 2)

    union = np.any([inside(s) for s in back], axis=0)
    near = np.abs(np.linalg.norm(local - np.c_[np.zeros((len(P), 2)), z], axis=1) - r) < 1e-9
    assert np.array_equal(in_capsule[~near], union[~near])
    assert 4_000 < in_capsule.sum() < 16_000  # both sides sampled


def test_ros_message_style_reads_the_same_as_the_flow_lists(tmp_path):
    """The MBM file rewritten as ROS messages: {x, y, z(, w)} mappings, type constants, {enabled: [...]}."""
    path = SCENES[5]
    data = yaml.safe_load(path.read_text())
    for obj in data["world"]["collision_objects"]:
        obj["header"] = {"frame_id": "world", "stamp": {"sec": 0, "nanosec": 0}}
        obj["operation"] = 0
        for prim in obj["primitives"]:
            prim["type"] = {"box": 1, "sphere": 2, "cylinder": 3}[prim["type"]]
        for p in obj["primitive_poses"]:
            p["position"] = dict(zip("xyz", p["position"], strict=True))
            p["orientation"] = dict(zip("xyzw", p["orientation"], strict=True))
    acm = data["allowed_collision_matrix"]
    acm["entry_values"] = [{"enabled": row} for row in acm["entry_values"]]
    acm["default_entry_names"], acm["default_entry_values"] = ["panda_hand"], [False]
    (tmp_path / "ros.yaml").write_text(yaml.safe_dump(data, default_flow_style=False))
    same_scene(Scene.from_moveit(tmp_path / "ros.yaml"), Scene.from_moveit(path), tol=0)


def test_the_object_pose_carries_its_primitive_and_mesh_poses(tmp_path):
    path = write(
        tmp_path,
        """
        world:
          collision_objects:
            - id: shelf
              pose: {position: [1.0, 0.5, 0.2], orientation: [0, 0, 0.3826834323650898, 0.9238795325112867]}
              primitives: [{type: box, dimensions: [0.4, 0.3, 0.02]}, {type: sphere, dimensions: [0.1]}]
              primitive_poses:
                - {position: [0.1, 0, 0.3], orientation: [0.2588190451025208, 0, 0, 0.9659258262890683]}
                - {position: [0, 0.2, 0], orientation: [0, 0, 0, 1]}
              meshes:
                - vertices: [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], {x: 0, y: 0, z: 0.1}]
                  triangles: [{vertex_indices: [0, 2, 1]}, {vertex_indices: [0, 1, 3]}, [0, 3, 2], [1, 2, 3]]
              mesh_poses: [{position: [0, 0, 1e-1], orientation: [0, 0, 0, 1]}]
        """,
    )
    shelf = Scene.from_moveit(path)["shelf"]
    P = pose([1.0, 0.5, 0.2], [0, 0, math.sin(math.pi / 8), math.cos(math.pi / 8)])
    want = [
        P @ pose([0.1, 0, 0.3], [math.sin(math.pi / 12), 0, 0, math.cos(math.pi / 12)]),
        P @ pose([0, 0.2, 0], [0, 0, 0, 1]),
        P @ pose([0, 0, 0.1], [0, 0, 0, 1]),
    ]
    assert [s.kind for s in shelf.shapes] == ["box", "sphere", "mesh"]
    for s, T in zip(shelf.shapes, want, strict=True):
        np.testing.assert_allclose(s.pose, T, atol=1e-15)
    np.testing.assert_array_equal(shelf.shapes[2].faces[1], [0, 1, 3])


OBJECT = """
fixed_frame_transforms:
  - {child_frame_id: table_frame, transform: {translation: [0, 0, 0], rotation: [0, 0, 0, 1]}}
  - {child_frame_id: tilted, transform: {translation: [0, 0, 1], rotation: [0, 0, 0, 1]}}
world:
  collision_objects:
    - id: block
      header: {frame_id: FRAME}
      primitives: [{type: box, dimensions: [0.1, 0.1, 0.1]}]
      primitive_poses: [{position: [0.5, 0, 0], orientation: [0, 0, 0, 1]}]
"""


@pytest.mark.parametrize("frame", ["world", "/world", "''", "table_frame"])
def test_base_frames_and_identity_fixed_frames_are_accepted(tmp_path, frame):
    scene = Scene.from_moveit(write(tmp_path, OBJECT.replace("FRAME", frame)))
    np.testing.assert_array_equal(scene["block"].shapes[0].pose[:3, 3], [0.5, 0, 0])


@pytest.mark.parametrize(
    ("frame", "why"), [("panda_link0", "not the base frame"), ("tilted", "not the identity")]
)
def test_other_frames_are_refused_by_name(tmp_path, frame, why):
    path = write(tmp_path, OBJECT.replace("FRAME", frame))
    with pytest.raises(ProblemFileError) as err:
        Scene.from_moveit(path)
    msg = str(err.value)
    assert f"world.collision_objects[0].header.frame_id: frame '{frame}'" in msg and why in msg
    if frame == "panda_link0":
        assert len(Scene.from_moveit(path, base_frames=["panda_link0"])) == 1


# -- the Scene record -------------------------------------------------------------------------


def surface_samples(s: Shape, rng, n: int = 40_000) -> np.ndarray:
    """Points on the shape's surface in the owner's frame (dense, independent of the bounds)."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if s.kind == "box":
        h = 0.5 * np.asarray(s.dims)
        corners = h * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
        local = np.vstack([u / np.max(np.abs(u) / h, axis=1, keepdims=True), corners])  # faces, corners
    elif s.kind == "sphere":
        local = s.dims[0] * u
    elif s.kind == "mesh":
        local = s.vertices
    else:
        r, half = s.dims[0], s.dims[1] / 2
        phi = rng.uniform(0, 2 * np.pi, n)
        z = rng.uniform(-half, half, n)
        ring = np.c_[r * np.cos(phi), r * np.sin(phi), z]
        if s.kind == "cylinder":
            rim = np.c_[r * np.cos(phi), r * np.sin(phi), np.where(z > 0, half, -half)]
            local = np.vstack([ring, rim])
        else:
            cap = r * u + np.c_[np.zeros((n, 2)), np.where(u[:, 2] > 0, half, -half)]
            local = np.vstack([ring, cap])
    return local @ s.pose[:3, :3].T + s.pose[:3, 3]


def test_bounds_are_the_tight_box_of_dense_surface_samples():
    rng = np.random.default_rng(11)
    for trial in range(12):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(rng.normal(size=4)).as_matrix()
        T[:3, 3] = rng.uniform(-1, 1, 3)
        shape = [
            Shape.box(0.4, 0.1, 0.25, pose=T),
            Shape.sphere(0.2, pose=T),
            Shape.cylinder(0.05, 0.6, pose=T),
            Shape.capsule(0.08, 0.3, pose=T),
            Shape.mesh(rng.uniform(-0.2, 0.2, (50, 3)), rng.integers(0, 50, (60, 3)), pose=T),
        ][trial % 5]
        lo, hi = Scene([SceneObject("s", shape)]).bounds()
        P = surface_samples(shape, rng)
        assert np.all(P >= lo - 1e-12) and np.all(P <= hi + 1e-12), shape.kind
        size = hi - lo
        assert np.all(P.min(axis=0) - lo <= 0.01 * size) and np.all(hi - P.max(axis=0) <= 0.01 * size), (
            shape.kind
        )
    scene = Scene.from_moveit(SCENES[0])
    lo, hi = scene.bounds()
    each = [Scene([SceneObject("s", s)]).bounds() for s in scene.shapes]
    np.testing.assert_array_equal(lo, np.min([b[0] for b in each], axis=0))
    np.testing.assert_array_equal(hi, np.max([b[1] for b in each], axis=0))


def test_editing_returns_new_scenes_and_the_record_is_frozen():
    scene = Scene.from_moveit(SCENES[0])
    n = len(scene)
    ball = Shape.sphere(0.1, pose=pose([0, 0, 1], [0, 0, 0, 1]))
    more = scene.with_object("ball", ball)
    assert len(more) == n + 1 and "ball" in more and "ball" not in scene
    assert more["ball"].shapes == (ball,) and more.allowed == scene.allowed
    with pytest.raises(InvalidInput, match="already an object named 'ball'"):
        more.with_object("ball", ball)
    moved = more.with_object("ball", Shape.sphere(0.2), replace=True)
    assert moved.names == more.names and moved["ball"].shapes[0].dims == (0.2,)
    less = more.without(scene.names[0])
    assert less.names == more.names[1:]
    with pytest.raises(InvalidInput, match="no object named 'nothing'"):
        scene.without("nothing")
    with pytest.raises(InvalidInput, match="no object named"):
        scene["nothing"]
    assert [o.name for o in scene] == list(scene.names) and len(scene.shapes) == n
    with pytest.raises(AttributeError):
        scene.objects = ()  # type: ignore[misc]
    with pytest.raises(ValueError):
        scene.shapes[0].pose[0, 3] = 1.0
    assert repr(scene) == "Scene(7 objects, 7 shapes: box 4, cylinder 3; 34 allowed pairs)"
    same_scene(pickle.loads(pickle.dumps(scene)), scene, tol=0)


def test_the_constructor_checks_names_shapes_and_pairs():
    box = Shape.box(1, 1, 1)
    assert Scene({"a": box, "b": [box, box]}).names == ("a", "b")
    with pytest.raises(InvalidInput, match="two objects are named 'a'"):
        Scene([SceneObject("a", box), SceneObject("a", box)])
    with pytest.raises(InvalidInput, match="expected 1 to"):
        SceneObject("a", [])
    with pytest.raises(InvalidInput, match="must be planner.collision.Shape"):
        SceneObject("a", ["box"])
    with pytest.raises(InvalidInput, match="two different names"):
        Scene(allowed=[("a", "a")])
    with pytest.raises(InvalidInput, match="a pair of two names"):
        Scene(allowed=["ab"])
    with pytest.raises(InvalidInput, match="empty scene has no bounds"):
        Scene().bounds()
    assert Scene(allowed=[("b", "a")]).allowed == {("a", "b")}


# -- [scene] tables ----------------------------------------------------------------------------


def obj_vertices(path: Path) -> np.ndarray:
    return np.array(
        [[float(x) for x in ln.split()[1:4]] for ln in path.read_text().splitlines() if ln.startswith("v ")]
    )


def test_a_scene_table_builds_every_kind(tmp_path):
    import shutil

    shutil.copy(MESH, tmp_path / "link0.obj")
    shutil.copy(SCENES[0], tmp_path / "mbm.yaml")
    data = {
        "moveit": "mbm.yaml",
        "allowed": [["table", "panda_link0"]],
        "box": [
            {"name": "table", "size": [1.0, 0.8, 0.04], "position": [0.5, 0, -0.02], "rpy_deg": [0, 0, 90]}
        ],
        "sphere": [{"name": "ball", "radius": 0.1, "position": [0, 0, 1]}],
        "cylinder": [
            {
                "name": "post",
                "radius": 0.02,
                "length": 1,
                "position": [1, 1, 0.5],
                "quaternion": [0, 0, 0.7071068, 0.7071068],
            }
        ],
        "capsule": [{"name": "pad", "radius": 0.05, "length": 0.2, "position": [0, 1, 0]}],
        "mesh": [{"name": "base", "file": "link0.obj", "scale": [2, 1, 0.5], "position": [0, 0, -1]}],
    }
    scene = Scene.from_table(data, path=tmp_path / "problem.toml")
    mbm = Scene.from_moveit(SCENES[0])
    assert scene.names == (*mbm.names, "table", "ball", "post", "pad", "base")
    assert scene.allowed == mbm.allowed | {("panda_link0", "table")}
    table, post = scene["table"].shapes[0], scene["post"].shapes[0]
    np.testing.assert_allclose(table.pose[:3, :3], post.pose[:3, :3], atol=1e-7)  # 90° about z, two ways
    np.testing.assert_allclose(table.pose[:3, :3], rodrigues([0, 0, 1, 1]), atol=1e-15)
    assert post.dims == (0.02, 1.0) and scene["pad"].shapes[0].kind == "capsule"
    mesh = scene["base"].shapes[0]
    v = obj_vertices(MESH) * [2, 1, 0.5]
    np.testing.assert_allclose(mesh.vertices.min(axis=0), v.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(mesh.vertices.max(axis=0), v.max(axis=0), atol=1e-6)
    assert mesh.pose[2, 3] == -1 and len(mesh.faces) > 100


def test_a_problem_file_gains_its_scene(tmp_path):
    from conftest import HOAP2_REACH

    plain = write(tmp_path, 'name = "reach"\n' + HOAP2_REACH, "reach.toml")
    assert pl.problems.load(str(plain)).scene is None
    text = (
        'name = "reach"\n'
        + HOAP2_REACH
        + '[[scene.box]]\nname = "wall"\nsize = [0.1, 1, 1]\nposition = [0.3, 0, 0]\n'
    )
    problem = pl.problems.load(str(write(tmp_path, text, "walled.toml")))
    assert problem.scene.names == ("wall",) and problem.scene["wall"].shapes[0].dims == (0.1, 1.0, 1.0)
    bad = write(tmp_path, text.replace("[0.1, 1, 1]", "[0.1, -1, 1]"), "bad.toml")
    with pytest.raises(ProblemFileError) as err:
        pl.problems.load(str(bad))
    assert str(err.value).startswith(f"{bad}: key 'scene.box[0].size': expected a number")
    assert err.value.key == "scene.box[0].size"


def test_a_table_passes_base_frames_to_its_moveit_file(tmp_path):
    (tmp_path / "s.yaml").write_text(textwrap.dedent(OBJECT.replace("FRAME", "panda_link0")))
    with pytest.raises(ProblemFileError, match="frame 'panda_link0'"):
        Scene.from_table({"moveit": "s.yaml"}, path=tmp_path / "p.toml")
    scene = Scene.from_table({"moveit": "s.yaml", "base_frames": ["panda_link0"]}, path=tmp_path / "p.toml")
    assert scene.names == ("block",)
    with pytest.raises(
        ProblemFileError, match="key 'scene.base_frames': base_frames applies to the 'moveit'"
    ):
        Scene.from_table({"base_frames": ["world"]}, path=tmp_path / "p.toml")


# -- the YAML reader ---------------------------------------------------------------------------


def test_the_yaml_reader_gives_pyyaml_s_data_for_every_mbm_scene():
    from planner.collision.yaml_safe import read_yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # PyYAML's own composer and constructor
    for path in SCENES:
        assert read_yaml(path) == yaml.load(path.read_text(), Loader=loader), path


def test_the_yaml_reader_counts_aliases_at_their_expanded_size(tmp_path):
    """{a: [1, 2, 3], b: [*a, *a]}: 1 mapping + 2 keys + 4 + (1 + 2 × 4) = 16 nodes."""
    from planner.collision.yaml_safe import read_yaml

    path = write(tmp_path, "a: &x [1, 2, 3]\nb: [*x, *x]\n")
    data = read_yaml(path, max_nodes=16)
    assert data == {"a": [1, 2, 3], "b": [[1, 2, 3], [1, 2, 3]]} and data["b"][0] is data["a"]
    with pytest.raises(ProblemFileError, match=r"b\[1\] \(line 2\): more than 15 YAML nodes"):
        read_yaml(path, max_nodes=15)


def test_the_yaml_reader_reads_yaml_1_2_exponents_as_numbers(tmp_path):
    from planner.collision.yaml_safe import read_yaml

    path = write(tmp_path, "a: [1e-3, 2E5, -1.5e+2, '1e-3', 1_000, 0x10, 2001-12-14, yes]\n")
    assert read_yaml(path) == {"a": [0.001, 200000.0, -150.0, "1e-3", 1000, 16, "2001-12-14", True]}
