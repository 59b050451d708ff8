"""The arm's exact collision geometry read by from_urdf: bodies, placements, meshes, SRDF, bad files.

Truths: Pinocchio's own URDF geometry parser (buildGeomFromUrdf + updateGeometryPlacements on the
unreduced model) for where every shape is; coal's loader on single-part files (and on each part of
a multi-part OBJ written out separately) for the triangles; scipy's hull for convexity.
"""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import robot_urdf, rtb_urdf

import planner as pl
from planner.collision.geometry import load_geometry, mesh_is_convex, read_mesh

MBM = Path(__file__).parent / "data" / "mbm" / "panda"
URDF, SRDF, SPHERES = MBM / "panda.urdf", MBM / "panda.srdf", MBM / "panda_spherized.urdf"
ERD_PANDA = "panda_description/urdf/panda.urdf"


def _joint_frames(arm, q):
    """T_j(q) for j = 0 … n from the arm's placements and axes (Rodrigues), independently of Pinocchio."""
    frames = [np.eye(4)]
    for joint, qj in zip(arm.joints, q, strict=True):
        R = np.eye(4)
        u = joint.axis
        K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        R[:3, :3] = np.eye(3) + np.sin(qj) * K + (1 - np.cos(qj)) * K @ K
        frames.append(frames[-1] @ joint.placement @ R)
    return frames


def _coal_triangles(path):
    with pl._silence.silenced():
        m = coal.MeshLoader().load(str(path), np.ones(3))
    V = np.array(m.vertices())
    F = np.array([[m.tri_indices(i)[k] for k in range(3)] for i in range(m.num_tris)])
    return V, F


def _same_triangles(a, b, tol=1e-7):
    """True when the triangle lists a = (V, F) and b match one to one, vertex by vertex within tol [m].

    assimp reads single precision, so coordinates differ by ~1e-9 m: triangles are matched as
    9-vectors (their vertices ordered along a fixed generic direction) by nearest neighbour.
    """
    from scipy.spatial import cKDTree

    u = np.array([0.5773, 0.3127, 0.7541])

    def keys(V, F):
        P = np.asarray(V)[np.asarray(F)]  # (F, 3, 3)
        order = np.argsort(P @ u, axis=1)
        return np.take_along_axis(P, order[:, :, None], axis=1).reshape(-1, 9)

    A, B = keys(*a), keys(*b)
    if len(A) != len(B):
        return False
    d, i = cKDTree(B).query(A)
    return bool(np.all(d <= tol) and len(set(i.tolist())) == len(B))


def _bodies_only(arm, urdf):
    """The arm's bodies without the proxy (placements are checked here, the proxy in test_collision_proxy)."""
    return load_geometry(arm.model, urdf, proxy=False)


def _matches_pinocchio(arm, urdf, package_dirs, extra_q, rng, geometry=None):
    """Every shape of the arm's geometry sits where Pinocchio's geometry model puts it, at random q."""
    full = pin.buildModelFromUrdf(str(urdf))
    with pl._silence.silenced():
        gm = pin.buildGeomFromUrdf(full, str(urdf), pin.GeometryType.COLLISION, package_dirs=package_dirs)
    data, gdata = full.createData(), gm.createData()
    geometry = arm.geometry if geometry is None else geometry
    ours = {s.name: (b, s) for b in geometry.bodies for s in b.shapes}
    assert len(ours) == len(gm.geometryObjects)
    for q in rng.uniform(arm.lower, arm.upper, (5, arm.n)):
        pin.updateGeometryPlacements(full, data, gm, gdata, np.concatenate([q, extra_q]))
        frames = _joint_frames(arm, q)
        for k, obj in enumerate(gm.geometryObjects):
            link, index = obj.name.rsplit("_", 1)
            body, shape = ours[f"{link}/collision[{index}]"]
            np.testing.assert_allclose(frames[body.joint] @ shape.pose, gdata.oMg[k].homogeneous, atol=1e-12)
    return gm


def test_mbm_panda_bodies_sit_where_pinocchio_puts_them():
    arm = pl.robots.from_urdf(URDF, tip="panda_hand", srdf=SRDF)
    gm = _matches_pinocchio(arm, URDF, [str(MBM)], [], np.random.default_rng(0))
    names = [b.name for b in arm.geometry.bodies]
    assert names == [f"panda_link{i}" for i in range(8)] + [
        "panda_hand",
        "panda_leftfinger",
        "panda_rightfinger",
    ]
    assert [b.joint for b in arm.geometry.bodies] == [0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7]
    # coal reads the single-part meshes as we do (same triangles, same vertices)
    for b in arm.geometry.bodies:
        if b.name == "panda_link6":
            continue
        path = (
            MBM
            / "meshes"
            / "collision"
            / f"{b.name.replace('panda_', '').replace('left', '').replace('right', '')}.obj"
        )
        s = b.shapes[0]
        assert _same_triangles(_coal_triangles(path), (s.vertices, s.faces))
    assert len(gm.geometryObjects) == 11


def test_multi_part_obj_is_read_whole(tmp_path):
    """link6.obj has 17 parts: coal 3.0 joins them wrongly; ours equals coal's reading of each part alone."""
    src = MBM / "meshes" / "collision" / "link6.obj"
    V, F = read_mesh(src)
    lines = src.read_text().splitlines()
    vertices = [ln for ln in lines if ln.startswith("v ")]
    parts, current = [], None
    for ln in lines:
        if ln.startswith("usemtl"):
            current = []
            parts.append(current)
        elif ln.startswith("f ") and current is not None:
            current.append(ln)
    pieces = []
    for k, faces in enumerate(parts):
        path = tmp_path / f"part{k}.obj"
        path.write_text("\n".join(vertices + faces) + "\n")
        Vk, Fk = _coal_triangles(path)
        pieces.append(Vk[Fk])
    expected = np.concatenate(pieces)
    assert len(parts) == 17 and len(expected) == 1308
    flat = (expected.reshape(-1, 3), np.arange(3 * len(expected)).reshape(-1, 3))
    assert _same_triangles((V, F), flat)
    # coal's loader on the whole file gets most triangles wrong: why OBJ files never go through it
    assert not _same_triangles(_coal_triangles(src), flat, tol=1e-3)


def test_convexity_of_the_panda_meshes():
    meshes = {p.stem: read_mesh(p) for p in sorted((MBM / "meshes" / "collision").glob("*.obj"))}
    convex = {name: mesh_is_convex(V, F) for name, (V, F) in meshes.items()}
    assert convex == {name: name != "link6" for name in meshes}
    # a dent deeper than the tolerance makes a convex mesh non-convex: push one vertex inwards
    V, F = meshes["link1"]
    centroid = V.mean(axis=0)
    dented = V.copy()
    dented[0] += 0.004 * (centroid - V[0]) / np.linalg.norm(centroid - V[0])
    assert not mesh_is_convex(dented, F)
    assert not mesh_is_convex(V, F[:-1])  # open: an edge in one triangle only


def test_srdf_pairs_and_self_pairs():
    arm = pl.robots.from_urdf(URDF, tip="panda_hand", srdf=SRDF)
    g = arm.geometry
    assert len(g.disabled) == 34  # the SRDF's 34 disable_collisions entries
    pairs = {frozenset((g.bodies[i].name, g.bodies[j].name)) for i, j in g.self_pairs()}
    assert len(pairs) == 21 and frozenset(("panda_link5", "panda_link7")) in pairs
    assert frozenset(("panda_link6", "panda_link7")) not in pairs  # disabled: adjacent
    assert frozenset(("panda_link7", "panda_hand")) not in pairs  # same joint frame


def test_example_robot_data_panda_fingers_on_the_last_joint():
    """The prismatic finger joints are locked by buildReducedModel: the fingers' boxes ride on joint 7."""
    urdf = robot_urdf(ERD_PANDA)
    arm = pl.robots.from_urdf(urdf, tip="panda_hand")
    share = str(Path(urdf).parents[4])
    g = _bodies_only(arm, urdf)
    _matches_pinocchio(arm, urdf, [share], [0.0, 0.0], np.random.default_rng(1), g)
    fingers = [b for b in g.bodies if "finger" in b.name]
    assert [b.joint for b in fingers] == [7, 7] and all(len(b.shapes) == 4 for b in fingers)
    assert all(s.kind == "box" for b in fingers for s in b.shapes)


@pytest.mark.parametrize(
    "which, tip, bodies",
    [("ur5", "tool0", 8), ("iiwa14", "tool0", 8)],
)
def test_ur5_and_iiwa14_stl_meshes(which, tip, bodies):
    if which == "ur5":
        urdf = robot_urdf("ur_description/urdf/ur5_robot.urdf")
        dirs = [str(Path(urdf).parents[4])]
    else:
        urdf = rtb_urdf("xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf")
        dirs = None
    arm = pl.robots.from_urdf(urdf, tip=tip)
    g = _bodies_only(arm, urdf)
    assert len(g.bodies) == bodies
    if dirs is not None:  # iiwa's package:// names a package that is not installed: pinocchio cannot
        _matches_pinocchio(arm, urdf, dirs, [], np.random.default_rng(2), g)
    assert all(s.kind == "mesh" for b in g.bodies for s in b.shapes if b.name != "ee_link")


def test_geometry_is_lazy_kept_and_survives_pickling_and_with_limits(tmp_path):
    folder = tmp_path / "panda"
    shutil.copytree(MBM, folder, ignore=shutil.ignore_patterns("problems"))
    arm = pl.robots.from_urdf(folder / "panda.urdf", tip="panda_hand")
    assert "_geometry" not in arm.__dict__  # not read yet
    g = arm.geometry
    assert arm.geometry is g
    assert arm.with_limits(lower=arm.lower + 0.1).geometry is g
    with pytest.raises(AttributeError, match="immutable|can't set|has no setter"):
        arm.geometry = None
    again = pickle.loads(pickle.dumps(arm))
    assert [b.name for b in again.geometry.bodies] == [b.name for b in g.bodies]
    # an arm without collision elements has none, and works as before (the built-in arms have
    # capsules: their model alone has none)
    plain = pl.robots.Arm(pl.robots.hoap2().model, "hand")
    assert plain.geometry is None


def test_missing_meshes_fail_only_when_the_geometry_is_needed(tmp_path):
    shutil.copy(URDF, tmp_path / "panda.urdf")
    arm = pl.robots.from_urdf(tmp_path / "panda.urdf", tip="panda_hand")  # kinematics only: fine
    assert arm.fk(np.zeros(7)).shape == (4, 4)
    with pytest.raises(pl.InvalidInput, match=r"package://meshes/collision/link0.obj.*not found"):
        _ = arm.geometry
    with pytest.raises(pl.InvalidInput, match="link0.obj"):
        pl.robots.from_urdf(tmp_path / "panda.urdf", tip="panda_hand", srdf=SRDF)


def _mini_urdf(collision: str, *, links=("base", "tool")) -> str:
    return f"""<robot name="mini">
  <link name="{links[0]}"><collision>{collision}</collision></link>
  <link name="{links[1]}"/>
  <joint name="j1" type="revolute"><parent link="{links[0]}"/><child link="{links[1]}"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


@pytest.mark.parametrize(
    "collision, message",
    [
        ('<geometry><cone radius="0.1" length="0.2"/></geometry>', "unknown collision geometry <cone>"),
        ('<geometry><box size="0.1 -0.2 0.1"/></geometry>', "box dimension 1"),
        ('<geometry><sphere radius="nan"/></geometry>', "sphere dimension 0"),
        ('<geometry><cylinder radius="0.1"/></geometry>', "needs a 'length'"),
        ('<geometry><box size="0.1 0.2"/></geometry>', "expected 3 numbers"),
        ('<origin xyz="0 nan 0"/><geometry><box size="0.1 0.1 0.1"/></geometry>', "finite"),
        ('<geometry><mesh filename="package://nowhere/m.stl"/></geometry>', "not found"),
        ("", "has no <geometry>"),
    ],
)
def test_bad_collision_elements(tmp_path, collision, message):
    path = tmp_path / "mini.urdf"
    path.write_text(_mini_urdf(collision))
    arm = pl.robots.from_urdf(path, tip="tool")
    with pytest.raises(pl.InvalidInput, match=message):
        _ = arm.geometry


def test_primitives_are_read_with_their_origin(tmp_path):
    path = tmp_path / "mini.urdf"
    path.write_text(
        _mini_urdf(
            '<origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/>'
            '<geometry><cylinder radius="0.05" length="0.2"/></geometry>'
        )
    )
    body = _bodies_only(pl.robots.from_urdf(path, tip="tool"), path).bodies[0]
    shape = body.shapes[0]
    assert body.joint == 0 and shape.kind == "cylinder" and shape.dims == (0.05, 0.2)
    np.testing.assert_allclose(shape.pose[:3, :3], pin.rpy.rpyToMatrix(0.3, -0.2, 0.1), atol=1e-15)
    np.testing.assert_allclose(shape.pose[:3, 3], [0.1, 0.2, 0.3])


def test_bad_srdf_files(tmp_path):
    bomb = tmp_path / "bomb.srdf"
    bomb.write_text(
        '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">]>'
        '<robot name="panda"><disable_collisions link1="&b;" link2="panda_link1"/></robot>'
    )
    with pytest.raises(pl.InvalidInput, match="DOCTYPE and ENTITY declarations are refused"):
        pl.robots.from_urdf(URDF, tip="panda_hand", srdf=bomb)
    unknown = tmp_path / "unknown.srdf"
    unknown.write_text('<robot name="p"><disable_collisions link1="panda_link1" link2="panda_lnk2"/></robot>')
    with pytest.raises(pl.InvalidInput, match=r"links the URDF does not have: \['panda_lnk2'\]"):
        pl.robots.from_urdf(URDF, tip="panda_hand", srdf=unknown)
    broken = tmp_path / "broken.srdf"
    broken.write_text('<robot name="p"><disable_collisions link1="panda_link1"')
    with pytest.raises(pl.InvalidInput, match="not well-formed"):
        pl.robots.from_urdf(URDF, tip="panda_hand", srdf=broken)
    with pytest.raises(pl.InvalidInput, match="SRDF file not found"):
        pl.robots.from_urdf(URDF, tip="panda_hand", srdf=tmp_path / "none.srdf")


def test_spherized_urdf_that_does_not_match(tmp_path):
    text = SPHERES.read_text()
    renamed = tmp_path / "renamed.urdf"
    renamed.write_text(text.replace('"panda_link3"', '"panda_link3b"'))
    with pytest.raises(pl.InvalidInput, match="panda_link3b.*not a link of the URDF"):
        pl.robots.from_urdf(URDF, tip="panda_hand", spheres=renamed)
    moved = tmp_path / "moved.urdf"
    moved.write_text(text.replace('xyz="0 -0.316 0"', 'xyz="0 -0.3 0"'))
    with pytest.raises(pl.InvalidInput, match="not where the URDF puts it"):
        pl.robots.from_urdf(URDF, tip="panda_hand", spheres=moved)
    meshes = tmp_path / "meshes.urdf"
    meshes.write_text(text.replace('<sphere radius="0.08"></sphere>', '<box size="0.1 0.1 0.1"/>', 1))
    with pytest.raises(pl.InvalidInput, match="only <sphere>"):
        pl.robots.from_urdf(URDF, tip="panda_hand", spheres=meshes)


def test_coal_loader_defect_is_refused():
    """A multi-part DAE that coal joins wrongly (vertices no triangle uses) is refused, not used."""
    urdf = rtb_urdf("xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf")
    dae = Path(urdf).parents[1] / "meshes" / "lbr_iiwa_14_r820" / "visual" / "link_6.dae"
    with pytest.raises(pl.InvalidInput, match="link_6.dae: coal's loader left .* vertices unused"):
        read_mesh(dae)


def test_with_geometry_replaces_the_geometry():
    import dataclasses

    from planner.collision import ArmGeometry, Body, Shape

    arm = pl.robots.hoap2()
    body = Body("box", arm.n, (Shape.box(0.1, 0.1, 0.1),))
    g = ArmGeometry((body,), source="test")
    assert arm.geometry is not None and arm.geometry.source == "hoap2 (built-in capsules)"
    other = arm.with_geometry(g)
    assert other.geometry is g and arm.geometry.source == "hoap2 (built-in capsules)"
    np.testing.assert_array_equal(other.fk(np.zeros(arm.n)), arm.fk(np.zeros(arm.n)))
    assert other.with_geometry(None).geometry is None
    assert other.with_geometry(dataclasses.replace(g, source="again")).geometry.source == "again"
    with pytest.raises(pl.InvalidInput, match="expected an ArmGeometry"):
        arm.with_geometry("panda.urdf")
    with pytest.raises(pl.InvalidInput, match="beyond the arm's 4 joints"):
        arm.with_geometry(ArmGeometry((Body("far", arm.n + 1, (Shape.box(0.1, 0.1, 0.1),)),)))


def test_oversized_binary_stl_is_refused_before_loading(tmp_path):
    big = tmp_path / "big.stl"
    big.write_bytes(b"\0" * 80 + (10**8).to_bytes(4, "little") + b"\0" * 50)
    with pytest.raises(pl.InvalidInput, match="announces 100000000 triangles"):
        read_mesh(big)
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"garbage")
    with pytest.raises(pl.InvalidInput, match="cannot be read"):
        read_mesh(empty)
