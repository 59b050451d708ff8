"""Bad scene files: each is one ProblemFileError line, and nothing else.

No other exception, no traceback, no output, no hang, bounded memory: the YAML bomb and the
file of 10⁶ objects are read in a child process under an address-space limit (RLIMIT_AS).
Mutated MotionBenchMaker scenes (Hypothesis) load or raise ProblemFileError, never anything
else.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner as pl
from planner.cli import main
from planner.collision import Scene
from planner.collision.yaml_safe import read_yaml
from planner.errors import ProblemFileError

DATA = Path(__file__).parent / "data" / "mbm" / "panda"
ROOT = Path(__file__).parent.parent
MEMORY_LIMIT = 1 << 30  # 1 GiB of address space: the interpreter with planner imported uses ~0.4

BASE = """\
fixed_frame_transforms:
  - {child_frame_id: world, transform: {translation: [0, 0, 0], rotation: [0, 0, 0, 1]}}
allowed_collision_matrix:
  entry_names: [panda_link0, table]
  entry_values: [[false, true], [true, false]]
world:
  collision_objects:
    - id: table
      primitives:
        - type: box
          dimensions: [1.0, 0.8, 0.04]
      primitive_poses:
        - position: [0.5, 0.0, -0.02]
          orientation: [0, 0, 0, 1]
    - id: can
      primitives: [{type: cylinder, dimensions: [0.14, 0.03]}]
      primitive_poses: [{position: [0.4, 0.1, 0.07], orientation: [0, 0, 0, 1]}]
"""
TABLE = "world.collision_objects[0]"
PRIM = f"{TABLE}.primitives[0]"
POSE = f"{TABLE}.primitive_poses[0]"
MESH = """
    - id: rock
      meshes: [{vertices: VERTICES, triangles: [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, TRI]]}]
      mesh_poses: [{position: [0, 0, 0], orientation: [0, 0, 0, 1]}]
"""
MESH_V = "[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]"


def edit(old: str, new: str, text: str = BASE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def refused(path, capfd, *fragments: str) -> str:
    """The one-line message of reading ``path``, which must contain each fragment."""
    with pytest.raises(ProblemFileError) as err:
        Scene.from_moveit(path)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{path}: "), msg
    for fragment in fragments:
        assert fragment in msg, msg
    assert capfd.readouterr() == ("", "")
    return msg


CASES = {
    "unknown primitive": (
        edit("type: box", "type: pyramid"),
        f"{PRIM}.type",
        "expected box, sphere or cylinder",
    ),
    "unknown type constant": (edit("type: box", "type: 7"), f"{PRIM}.type", "got 7"),
    "cone": (edit("type: box", "type: cone"), f"{PRIM}.type", "a cone is not supported"),
    "negative dimension": (
        edit("[1.0, 0.8, 0.04]", "[1.0, -0.8, 0.04]"),
        f"{PRIM}.dimensions[1]",
        "got -0.8",
    ),
    "NaN dimension": (edit("[1.0, 0.8, 0.04]", "[1.0, .nan, 0.04]"), f"{PRIM}.dimensions[1]", "got nan"),
    "infinite dimension": (edit("[1.0, 0.8, 0.04]", "[1e400, 1, 1]"), f"{PRIM}.dimensions[0]", "got inf"),
    "zero dimension": (edit("[1.0, 0.8, 0.04]", "[1.0, 0, 0.04]"), f"{PRIM}.dimensions[1]", "got 0"),
    "boolean dimension": (edit("[1.0, 0.8, 0.04]", "[true, 1, 1]"), f"{PRIM}.dimensions[0]", "got True"),
    "huge integer": (edit("[1.0, 0.8, 0.04]", "[" + "9" * 5000 + ", 1, 1]"), f"{PRIM}.dimensions", "as int"),
    "two box dimensions": (
        edit("[1.0, 0.8, 0.04]", "[1.0, 0.8]"),
        f"{PRIM}.dimensions",
        "takes 3 dimensions",
    ),
    "NaN position": (edit("[0.5, 0.0, -0.02]", "[0.5, .nan, -0.02]"), f"{POSE}.position[1]", "finite"),
    "text position": (edit("[0.5, 0.0, -0.02]", "[0.5, zero, -0.02]"), f"{POSE}.position[1]", "'zero'"),
    "far position": (edit("[0.5, 0.0, -0.02]", "[500, 0, 0]"), f"{POSE}.position", "within ±100"),
    "zero quaternion": (
        edit("orientation: [0, 0, 0, 1]", "orientation: [0, 0, 0, 0]"),
        f"{POSE}.orientation",
        "norm 0",
    ),
    "long quaternion": (
        edit("orientation: [0, 0, 0, 1]", "orientation: [0, 0, 1, 1]"),
        f"{POSE}.orientation",
        "norm 1.41",
    ),
    "three-number quaternion": (
        edit("orientation: [0, 0, 0, 1]", "orientation: [0, 0, 1]"),
        f"{POSE}.orientation",
        "4 numbers",
    ),
    "missing orientation": (
        edit("          orientation: [0, 0, 0, 1]\n", ""),
        f"{POSE}.orientation",
        "missing",
    ),
    "missing id": (
        edit("    - id: can\n      primitives:", "    - primitives:"),
        "collision_objects[1].id",
        "missing",
    ),
    "duplicate id": (
        edit("id: can", "id: table"),
        "collision_objects[1].id",
        "already world.collision_objects[0]",
    ),
    "typo in a key": (
        edit("      primitive_poses:\n        -", "      primitve_poses:\n        -"),
        f"{TABLE}.primitve_poses",
        "unknown key",
    ),
    "unknown top-level key": ("scene_objects: []\n" + BASE, "scene_objects", "unknown key"),
    "poses missing": (
        edit(
            "primitive_poses: [{position: [0.4, 0.1, 0.07], orientation: [0, 0, 0, 1]}]",
            "primitive_poses: []",
        ),
        "collision_objects[1].primitive_poses",
        "one pose per item",
    ),
    "no shapes": (
        edit("primitives: [{type: cylinder, dimensions: [0.14, 0.03]}]", "primitives: []").replace(
            "primitive_poses: [{position: [0.4, 0.1, 0.07], orientation: [0, 0, 0, 1]}]",
            "primitive_poses: []",
        ),
        "collision_objects[1]",
        "no primitives and no meshes",
    ),
    "object not a mapping": (
        edit("    - id: can\n", "    - 42\n    - id: can\n"),
        "collision_objects[1]",
        "expected a mapping, got 42",
    ),
    "objects not a list": (
        BASE[: BASE.index("  collision_objects:")] + "  collision_objects: table\n",
        "world.collision_objects",
        "expected a list",
    ),
    "REMOVE": (
        edit("    - id: table\n", "    - id: table\n      operation: REMOVE\n"),
        f"{TABLE}.operation",
        "only ADD",
    ),
    "planes": (
        edit("    - id: table\n", "    - id: table\n      planes: [{coef: [0, 0, 1, 0]}]\n"),
        f"{TABLE}.planes",
        "planes are not supported",
    ),
    "other frame": (
        edit("    - id: table\n", "    - id: table\n      header: {frame_id: camera}\n"),
        f"{TABLE}.header.frame_id",
        "frame 'camera'",
    ),
    "moved virtual joint": (
        "robot_state: {multi_dof_joint_state: "
        "{transforms: [{translation: [1, 0, 0], rotation: [0, 0, 0, 1]}]}}\n" + BASE,
        "robot_state.multi_dof_joint_state.transforms[0]",
        "virtual joint",
    ),
    "attached object": (
        "robot_state: {attached_collision_objects: [{link_name: panda_hand}]}\n" + BASE,
        "robot_state.attached_collision_objects",
        "not supported",
    ),
    "link padding": (
        "link_padding: [{link_name: panda_hand, padding: 0.01}]\n" + BASE,
        "link_padding[0].padding",
        "only 0",
    ),
    "octomap": (
        edit("world:\n", "world:\n  octomap: {octomap: {data: [1, 2]}}\n"),
        "world.octomap.octomap",
        "not supported",
    ),
    "asymmetric matrix": (
        edit("[[false, true], [true, false]]", "[[false, true], [false, false]]"),
        "entry_values[0][1]",
        "not symmetric",
    ),
    "short matrix": (
        edit("[[false, true], [true, false]]", "[[false, true]]"),
        "allowed_collision_matrix.entry_values",
        "expected 2 rows",
    ),
    "non-boolean entry": (
        edit("[[false, true], [true, false]]", "[[false, 1], [1, false]]"),
        "entry_values[0][1]",
        "true or false",
    ),
    "default entries": (
        edit(
            "  entry_names:", "  default_entry_names: [table]\n  default_entry_values: [true]\n  entry_names:"
        ),
        "default_entry_values[0]",
        "only false",
    ),
    "mesh index out of range": (
        BASE + MESH.replace("VERTICES", MESH_V).replace("TRI", "4"),
        "collision_objects[2].meshes[0].triangles[3][2]",
        "vertex index 0 … 3",
    ),
    "mesh vertex of two numbers": (
        BASE + MESH.replace("VERTICES", MESH_V.replace("[0, 0, 1]]", "[0, 1]]")).replace("TRI", "3"),
        "meshes[0].vertices[3]",
        "3 numbers",
    ),
    "mesh of three vertices": (
        BASE
        + MESH.replace("VERTICES", MESH_V.replace(", [0, 0, 1]]", "]"))
        .replace("TRI", "0")
        .replace("[0, 1, 3], [0, 2, 3]", "[0, 1, 2], [0, 2, 1]"),
        "collision_objects[2].meshes[0]",
        "at least 4 vertices",
    ),
    "top level list": ("- 1\n- 2\n", "the top level", "expected a mapping"),
    "top level text": ("just some words\n", "the top level", "expected a mapping"),
    "empty file": ("", "the top level", "an empty file"),
    "null document": ("~\n", "the top level", "an empty file"),
    "python tag": (
        "!!python/object/apply:os.system ['echo pwned']\n",
        "the top level",
        "'!!python/object/apply:os.system' is not allowed",
    ),
    "binary tag": (edit("id: table", "id: !!binary dGFibGU="), f"{TABLE}.id", "'!!binary' is not allowed"),
    "set tag": (edit("id: table", "id: !!set {a, b}"), f"{TABLE}.id", "'!!set' is not allowed"),
    "syntax error": (edit("[1.0, 0.8, 0.04]", "[1.0, 0.8, 0.04"), "not valid YAML (line", ""),
    "duplicate key": (
        edit("    - id: table\n", "    - id: table\n      id: chair\n"),
        f"{TABLE}.id",
        "given twice",
    ),
    "recursive alias": ("world: &w {collision_objects: [*w]}\n", "world.collision_objects[0]", "recursive"),
    "undefined alias": ("world: {collision_objects: *nothing}\n", "world.collision_objects", "no anchor"),
    "deep nesting": ("world: " + "[" * 100 + "]" * 100 + "\n", "nested more than 64 levels", ""),
    "very deep nesting": (
        "world: " + "[" * 100_000 + "]" * 100_000 + "\n",
        "nest",
        "",
    ),  # libyaml's cap or ours
    "two documents": (BASE + "---\n" + BASE, "more than one YAML document", ""),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_scene_is_one_problem_file_error_line(tmp_path, capfd, case):
    text, key, phrase = CASES[case]
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    refused(path, capfd, key, phrase)


def test_the_base_of_the_bad_cases_is_a_good_scene(tmp_path):
    (tmp_path / "scene.yaml").write_text(BASE)
    scene = Scene.from_moveit(tmp_path / "scene.yaml")
    assert scene.names == ("table", "can") and scene.allowed == {("panda_link0", "table")}
    (tmp_path / "mesh.yaml").write_text(BASE + MESH.replace("VERTICES", MESH_V).replace("TRI", "3"))
    assert Scene.from_moveit(tmp_path / "mesh.yaml")["rock"].shapes[0].kind == "mesh"


def test_unreadable_files_are_one_line(tmp_path, capfd):
    refused(tmp_path / "absent.yaml", capfd, "cannot read")
    latin1 = b"world: {collision_objects: []}\nname: caf\xe9\n"
    (tmp_path / "latin1.yaml").write_bytes(latin1)
    refused(tmp_path / "latin1.yaml", capfd, f"not UTF-8 text (byte {latin1.index(0xE9)})")
    (tmp_path / "nul.yaml").write_bytes(b"name: a\x00b\n")
    refused(tmp_path / "nul.yaml", capfd, "not valid YAML", "control characters")
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(60_000_000)  # sparse: refused by its size before a byte is read
    refused(big, capfd, "60000000 bytes, more than the 50000000 read")
    with pytest.raises(ProblemFileError, match="more than 3 items in 'x'"):
        (tmp_path / "list.yaml").write_text("x: [1, 2, 3, 4]\n")
        read_yaml(tmp_path / "list.yaml", max_items=3)


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


CHILD = r"""
import sys
from planner.collision import Scene
from planner.errors import ProblemFileError

folder = sys.argv[1]
laughs = 'lol: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
for k in range(1, 10):
    laughs += f"l{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]\n"
laughs += "world: {collision_objects: *a9}\n"  # 9^10 strings once expanded
open(f"{folder}/bomb.yaml", "w").write(laughs)
with open(f"{folder}/million.yaml", "w") as f:  # 10^6 objects, 17 MB
    f.write("world:\n  collision_objects:\n")
    for k in range(0, 1_000_000, 10_000):
        f.write("".join(f"    - {{id: o{i}}}\n" for i in range(k, k + 10_000)))
for name in ("bomb", "million"):
    try:
        Scene.from_moveit(f"{folder}/{name}.yaml")
        print(name, "LOADED")
    except ProblemFileError as exc:
        print(name, "REFUSED", exc)
"""


def test_a_yaml_bomb_and_a_million_objects_are_refused_in_bounded_memory():
    with tempfile.TemporaryDirectory() as folder:
        proc = subprocess.run(
            [sys.executable, "-c", CHILD, folder],
            capture_output=True,
            text=True,
            timeout=300,
            preexec_fn=_limit_memory,
            cwd=ROOT,
        )
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines())
    assert (
        lines["bomb"].startswith("REFUSED ")
        and "more than 5000000 YAML nodes (aliases expanded)" in lines["bomb"]
    )
    assert lines["million"].startswith("REFUSED ") and "collision_objects[100000]" in lines["million"]
    assert "more than 100000 items in 'collision_objects'" in lines["million"]


# -- mutated MotionBenchMaker scenes -----------------------------------------------------------

_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_BASES = [yaml.safe_load(p.read_text()) for p in sorted((DATA / "problems").glob("*/scene0003.yaml"))]
_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.floats(-2, 2)
    | st.text(max_size=12)
    | st.sampled_from(["box", "cylinder", "sphere", "cone", "ADD", "REMOVE", "world", "", "id"]),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


def _nodes(value, path=()):
    """Every (container path) in ``value``: the places a mutation may hit."""
    yield path
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _nodes(v, (*path, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _nodes(v, (*path, i))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_mbm_scenes_load_or_raise_one_problem_file_error(data):
    import copy

    doc = copy.deepcopy(data.draw(st.sampled_from(_BASES)))
    paths = [p for p in _nodes(doc) if p]
    path = data.draw(st.sampled_from(paths))
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    action = data.draw(st.sampled_from(["replace", "replace", "delete", "add key"]))
    if action == "replace":
        parent[path[-1]] = data.draw(_VALUES)
    elif action == "delete":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[data.draw(st.text(min_size=1, max_size=8))] = data.draw(_VALUES)
    with tempfile.TemporaryDirectory() as folder:
        file = os.path.join(folder, "scene.yaml")
        with open(file, "w") as f:
            yaml.dump(doc, f, Dumper=_DUMPER, default_flow_style=data.draw(st.booleans()))
        try:
            scene = Scene.from_moveit(file)
        except ProblemFileError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(file)
        else:
            assert isinstance(scene, Scene)


# -- [scene] tables and problem files ----------------------------------------------------------

PROBLEM = """\
name = "reach"
[robot]
kind = "hoap2"
[start]
q_deg = [10.0, 15.0, 0.0, 30.0]
[target]
position = [0.14, 0.03, -0.03]
"""


def _table_error(tmp_path, scene_toml: str, *, file: str = "p.toml") -> ProblemFileError:
    path = tmp_path / "p.toml"
    text = textwrap.dedent(scene_toml)
    path.write_text(PROBLEM + text if text.startswith("[") else text + PROBLEM)
    with pytest.raises(ProblemFileError) as err:
        pl.problems.load(str(path))
    assert "\n" not in str(err.value) and str(err.value).startswith(f"{tmp_path / file}: ")
    return err.value


TABLE_CASES = {
    "missing mesh file": (
        '[[scene.mesh]]\nname = "m"\nfile = "nowhere/part.stl"\nposition = [0, 0, 0]\n',
        "key 'scene.mesh[0].file'",
        "mesh file not found",
    ),
    "garbage mesh file": (
        '[[scene.mesh]]\nname = "m"\nfile = "junk.stl"\nposition = [0, 0, 0]\n',
        "key 'scene.mesh[0].file'",
        "junk.stl: cannot be read",
    ),
    "OBJ file without a mesh": (
        '[[scene.mesh]]\nname = "m"\nfile = "junk.obj"\nposition = [0, 0, 0]\n',
        "key 'scene.mesh[0].file'",
        "junk.obj: m: a mesh needs at least 4 vertices",
    ),
    "negative size": (
        '[[scene.box]]\nname = "b"\nsize = [1, -1, 1]\nposition = [0, 0, 0]\n',
        "'scene.box[0].size'",
        "got -1",
    ),
    "NaN radius": (
        '[[scene.sphere]]\nname = "s"\nradius = nan\nposition = [0, 0, 0]\n',
        "'scene.sphere[0].radius'",
        "got nan",
    ),
    "NaN position": (
        '[[scene.sphere]]\nname = "s"\nradius = 1\nposition = [0, nan, 0]\n',
        "'scene.sphere[0].position'",
        "",
    ),
    "zero quaternion": (
        '[[scene.cylinder]]\nname = "c"\nradius = 1\nlength = 1\nposition = [0, 0, 0]\n'
        "quaternion = [0, 0, 0, 0]\n",
        "'scene.cylinder[0].quaternion'",
        "norm 0",
    ),
    "rpy and quaternion": (
        '[[scene.capsule]]\nname = "c"\nradius = 1\nlength = 1\nposition = [0, 0, 0]\n'
        "rpy_deg = [0, 0, 0]\nquaternion = [0, 0, 0, 1]\n",
        "'scene.capsule[0].rpy_deg'",
        "not both",
    ),
    "unknown kind": ('[[scene.cone]]\nname = "c"\n', "'scene.cone'", "unknown key"),
    "unknown key": (
        '[[scene.box]]\nname = "b"\nsize = [1, 1, 1]\nposition = [0, 0, 0]\ncolour = "red"\n',
        "'scene.box[0].colour'",
        "unknown key",
    ),
    "missing name": (
        "[[scene.box]]\nsize = [1, 1, 1]\nposition = [0, 0, 0]\n",
        "'scene.box[0].name'",
        "missing",
    ),
    "same name twice": (
        '[[scene.box]]\nname = "b"\nsize = [1, 1, 1]\nposition = [0, 0, 0]\n'
        '[[scene.sphere]]\nname = "b"\nradius = 1\nposition = [0, 0, 0]\n',
        "'scene.sphere[0].name'",
        "already scene.box[0]'s",
    ),
    "missing MoveIt file": ('[scene]\nmoveit = "absent.yaml"\n', "'scene.moveit'", "not found"),
    "bad pair": ('[scene]\nallowed = [["a"]]\n', "'scene.allowed[0]'", "a pair of two different names"),
    "scene not a table": ("scene = 3\n", "'scene'", "expected a table"),
}


@pytest.mark.parametrize("case", list(TABLE_CASES))
def test_a_bad_scene_table_is_one_line_naming_its_key(tmp_path, capfd, case):
    (tmp_path / "junk.obj").write_text("this is not a mesh\n")
    (tmp_path / "junk.stl").write_text("solid nothing\nthis is not a mesh\n")
    toml, key, phrase = TABLE_CASES[case]
    msg = str(_table_error(tmp_path, toml))
    assert key in msg and phrase in msg, msg
    assert capfd.readouterr() == ("", "")


def test_a_moveit_file_named_by_a_table_reports_its_own_key_path(tmp_path):
    (tmp_path / "s.yaml").write_text(edit("type: box", "type: cone"))
    err = _table_error(tmp_path, '[scene]\nmoveit = "s.yaml"\n', file="s.yaml")
    assert str(err).startswith(f"{tmp_path / 's.yaml'}: {PRIM}.type: a cone is not supported")


def test_the_command_line_reports_a_bad_scene_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(PROBLEM + '[[scene.mesh]]\nname = "m"\nfile = "gone.stl"\nposition = [0, 0, 0]\n')
    assert main(["run", str(bad), "--out", str(tmp_path / "out")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1 and "'scene.mesh[0].file'" in err and "not found" in err
    assert not (tmp_path / "out").exists()


_GOOD_TABLE = {
    "allowed": [["table", "panda_link0"]],
    "box": [{"name": "table", "size": [1.0, 0.8, 0.04], "position": [0.5, 0, -0.02], "rpy_deg": [0, 0, 30]}],
    "sphere": [{"name": "ball", "radius": 0.1, "position": [0, 0, 1]}],
    "cylinder": [
        {"name": "post", "radius": 0.02, "length": 1, "position": [1, 1, 0.5], "quaternion": [0, 0, 0, 1]}
    ],
    "capsule": [{"name": "pad", "radius": 0.05, "length": 0.2, "position": [0, 1, 0]}],
}


def test_a_table_built_in_python_is_checked_as_toml_would_be():
    for data, key in (
        ({1: 2, "a": 3}, "scene.1"),
        ({"box": [{"name": "b", 2: 1, "x": 1}]}, "scene.box[0].2"),
    ):
        with pytest.raises(ProblemFileError, match=f"key '{re.escape(key)}': unknown key"):
            Scene.from_table(data, path="p.toml")
    with pytest.raises(ProblemFileError, match="key 'scene.moveit': expected a value"):
        Scene.from_table({"moveit": None}, path="p.toml")


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_mutated_scene_tables_load_or_raise_one_problem_file_error(data):
    import copy

    table = copy.deepcopy(_GOOD_TABLE)
    path = data.draw(st.sampled_from([p for p in _nodes(table) if p]))
    parent = table
    for k in path[:-1]:
        parent = parent[k]
    if data.draw(st.booleans()):
        parent[path[-1]] = data.draw(_VALUES)
    else:
        del parent[path[-1]]
    try:
        scene = Scene.from_table(table, path="problem.toml")
    except ProblemFileError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("problem.toml: key 'scene")
    else:
        assert isinstance(scene, Scene)
