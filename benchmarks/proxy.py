"""Sphere proxy of the Panda (and other arms): what a sphere count costs and what it buys.

For the MotionBenchMaker Panda (tests/data/mbm/panda): the fitted proxy at several budgets and the
shipped 59-sphere model completed by the fit. Per row: spheres, fit time (no cache), protrusion
(median and maximum distance of the proxy's boundary to the exact meshes, planner.collision.proxy.
protrusion), the largest inflation the proof needed, the sphere pairs a distance kernel evaluates
(spheres × objects for a 10-object scene, Σ n_a·n_b over the SRDF's 21 enabled self pairs), and how
many of the 280 MBM starts and goals (collision-free on the meshes) have a proxy clearance < 0.

    python benchmarks/proxy.py [--budgets 64 128 256] [--others]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
import yaml

import planner as pl
from planner.collision import cover
from planner.collision import proxy as P
from planner.collision.geometry import load_geometry, read_sphere_model

ROOT = Path(__file__).resolve().parents[1]
MBM = ROOT / "tests" / "data" / "mbm" / "panda"


def _frames(arm, Q):
    """Joint frames T_j(q), (M, n + 1, 4, 4)."""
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
    best = np.full(len(points), np.inf)
    for obj in scene["world"]["collision_objects"]:
        for prim, pose in zip(obj["primitives"], obj["primitive_poses"], strict=True):
            R, t = _quat(pose["orientation"]), np.array(pose["position"])
            p = (points - t) @ R
            d = prim["dimensions"]
            if prim["type"] == "box":
                q = np.abs(p) - 0.5 * np.array(d)
            elif prim["type"] == "cylinder":
                q = np.column_stack([np.hypot(p[:, 0], p[:, 1]) - d[1], np.abs(p[:, 2]) - d[0] / 2])
            else:
                q = (np.linalg.norm(p, axis=1) - d[0])[:, None]
            np.minimum(
                best, np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0), out=best
            )
    return best


def _problems():
    for scenario in sorted((MBM / "problems").iterdir()):
        for scene in sorted(scenario.glob("scene*.yaml")):
            request = yaml.safe_load(scene.with_name(scene.name.replace("scene", "request")).read_text())
            start = request["start_state"]["joint_state"]["position"][:7]
            goal = [c["position"] for c in request["goal_constraints"][0]["joint_constraints"]][:7]
            yield yaml.safe_load(scene.read_text()), np.array([start, goal])


def contacts(arm, geometry, proxy):
    """(#self < 0, #world < 0) over the 280 MBM starts and goals."""
    pairs = geometry.self_pairs()
    joints = np.array([geometry.bodies[b].joint for b in proxy.body])
    n_self = n_world = 0
    for scene, Q in _problems():
        F = _frames(arm, Q)[:, joints]
        W = np.einsum("mkij,kj->mki", F[..., :3, :3], proxy.centers) + F[..., :3, 3]
        for m in range(2):
            n_world += bool((_scene_distance(W[m], scene) - proxy.radii).min() < 0)
            worst = np.inf
            for a, b in pairs:
                ia, ib = proxy.body == a, proxy.body == b
                d = np.linalg.norm(W[m][ia][:, None] - W[m][ib][None], axis=2)
                worst = min(worst, float((d - proxy.radii[ia][:, None] - proxy.radii[ib][None]).min()))
            n_self += worst < 0
    return n_self, n_world


def row(name, arm, geometry, *, budget=P.BUDGET, seeds=None, mbm=True):
    c0, w0 = time.process_time(), time.perf_counter()
    proxy = P.fit_proxy(geometry.bodies, spheres=seeds, budget=budget, cache=False)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    report = cover.protrusion(geometry.bodies, proxy, points=5000)
    self_pairs = sum(int((proxy.body == a).sum() * (proxy.body == b).sum()) for a, b in geometry.self_pairs())
    cells = [
        name,
        str(len(proxy)),
        f"{cpu:.1f} / {wall:.1f}",
        f"{1e3 * report.median:.1f}",
        f"{1e3 * report.maximum:.1f}",
        f"{1e3 * float(proxy.inflation.max()):.1f}",
        f"{10 * len(proxy)} + {self_pairs}",
    ]
    if mbm:
        n_self, n_world = contacts(arm, geometry, proxy)
        cells += [f"{n_self}/280", f"{n_world}/280"]
    else:
        cells += ["", ""]
    print("| " + " | ".join(cells) + " |", flush=True)
    return proxy, report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budgets", type=int, nargs="*", default=[64, 128, 256])
    parser.add_argument(
        "--others", action="store_true", help="also the example-robot-data Panda, UR5, iiwa 14"
    )
    args = parser.parse_args()
    print(
        f"{platform.machine()}, Python {platform.python_version()}, load average {os.getloadavg()[0]:.1f}\n"
    )
    print(
        "| proxy | spheres | fit CPU / wall [s] | protrusion median [mm] | protrusion max [mm] "
        "| largest inflation [mm] | sphere pairs (world + self) | self contact | world contact |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    urdf, srdf, spheres = MBM / "panda.urdf", MBM / "panda.srdf", MBM / "panda_spherized.urdf"
    arm = pl.robots.from_urdf(urdf, tip="panda_hand")
    model = arm.model
    geometry = load_geometry(model, urdf, srdf=srdf, proxy=False)
    for budget in args.budgets:
        row(f"MBM Panda, fitted, budget {budget}", arm, geometry, budget=budget)
    import pinocchio as pin

    rows = read_sphere_model(spheres, [f.name for f in model.frames])
    seeds = {}
    for i, b in enumerate(geometry.bodies):
        placement = model.frames[model.getFrameId(b.name, pin.FrameType.BODY)].placement
        c = rows[b.name][:, :3] @ np.asarray(placement.rotation).T + np.asarray(placement.translation)
        seeds[i] = np.column_stack([c, rows[b.name][:, 3]])
    raw = pl.collision.SphereProxy(
        np.concatenate([np.full(len(s), i) for i, s in seeds.items()]),
        np.concatenate([s[:, :3] for s in seeds.values()]),
        np.concatenate([s[:, 3] for s in seeds.values()]),
        np.zeros(sum(len(s) for s in seeds.values())),
        "spheres",
    )
    report = cover.protrusion(geometry.bodies, raw, points=5000)
    n_self, n_world = contacts(arm, geometry, raw)
    print(
        f"| MBM's 59 spheres as shipped (not conservative) | 59 | | {1e3 * report.median:.1f} "
        f"| {1e3 * report.maximum:.1f} | | 590 + … | {n_self}/280 | {n_world}/280 |"
    )
    row("MBM's 59 spheres, checked and completed (+ at most 128 fitted)", arm, geometry, seeds=seeds)
    if args.others:
        share = "cmeel.prefix/share/example-robot-data/robots"
        import importlib.metadata as md

        erd = md.distribution("example-robot-data").locate_file(share)
        rtb = md.distribution("rtb-data").locate_file("rtbdata")
        for name, path, tip in [
            ("example-robot-data Panda", f"{erd}/panda_description/urdf/panda.urdf", "panda_hand"),
            ("example-robot-data UR5", f"{erd}/ur_description/urdf/ur5_robot.urdf", "tool0"),
            (
                "rtb-data iiwa 14",
                f"{rtb}/xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf",
                "tool0",
            ),
        ]:
            other = pl.robots.from_urdf(path, tip=tip)
            g = load_geometry(other.model, path, proxy=False)
            row(f"{name}, fitted, budget 128", other, g, mbm=False)
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
