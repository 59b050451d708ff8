"""Benchmark of the clearance certificate (planner.collision.certify) on the Panda in MBM scenes.

    python benchmarks/certify.py [--repeat 3] [--motions 3] [--seed 0]

Prints a Markdown section for benchmarks/collision.md. For each of the seven
MotionBenchMaker scenarios (tests/data/mbm, the first three problems), 2-s joint motions from
the problem's start configuration: ``min_jerk`` rest-to-rest cubics (joint cost, 20 knots) to
goals drawn within ±0.6 rad of the start, kept when a 1 kHz resampling of ``at(t)`` on the
exact model finds no contact (``in_collision_batch``). On each motion:

* ``certify`` (margin 0, tol 1 mm, exact_within 2 cm): the whole call, its evaluations of
  ``pair_lower_bounds``, and its ``min_clearance`` against the smallest exact clearance of a
  1 kHz resampling (``clearance``): how far below it the proven bound is;
* the peers' way, in the same run: a sampled check, which proves nothing between its samples —
  Pinocchio + coal ``computeCollisions`` on the URDF's meshes (the SRDF's pairs removed, the
  scene's objects added, its allowed pairs left out; first contact stops) at 100 Hz, and this
  toolkit's exact ``in_collision_batch`` at 100 Hz and 1 kHz.

Times are medians of ``--repeat`` wall-clock runs (the report gives the load average).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import time
from pathlib import Path

import numpy as np

import planner as pl
from planner.collision.model import CollisionModel
from planner.trajopt import min_jerk

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "mbm" / "panda"
SCENARIOS = (
    "bookshelf_small",
    "bookshelf_tall",
    "bookshelf_thin",
    "box",
    "cage",
    "table_pick",
    "table_under_pick",
)


def _start(path: Path) -> np.ndarray:
    """The start configuration (7,) of a MotionPlanRequest file (its first 7 joint positions)."""
    text = path.read_text(encoding="utf-8")
    found = re.search(r"position: \[([^\]]*)\]", text)
    if found is None:
        raise SystemExit(f"{path}: no start position")
    return np.array([float(x) for x in found.group(1).split(",")[:7]])


def _timed(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), out


class _PinocchioCoal:
    """The peer: Pinocchio's GeometryModel of the URDF's collision meshes plus the scene, coal pairs."""

    def __init__(self, scene):
        import coal
        import pinocchio as pin

        self.pin = pin
        urdf, srdf = str(DATA / "panda.urdf"), str(DATA / "panda.srdf")
        self.model = pin.buildModelFromUrdf(urdf)
        geom = pin.buildGeomFromUrdf(self.model, urdf, pin.COLLISION, package_dirs=[str(DATA)])
        arm = list(range(geom.ngeoms))
        geom.addAllCollisionPairs()
        pin.removeCollisionPairs(self.model, geom, srdf)
        link = {i: self.model.frames[geom.geometryObjects[i].parentFrame].name for i in arm}
        for obj in scene:
            for k, shape in enumerate(obj.shapes):
                solid = {
                    "box": lambda d: coal.Box(*d),
                    "sphere": lambda d: coal.Sphere(d[0]),
                    "cylinder": lambda d: coal.Cylinder(d[0], d[1]),
                }[shape.kind](shape.dims)
                placement = pin.SE3(shape.pose[:3, :3].copy(), shape.pose[:3, 3].copy())
                g = geom.addGeometryObject(pin.GeometryObject(f"{obj.name}/{k}", 0, placement, solid))
                for i in arm:
                    if not scene.is_allowed(link[i], obj.name):
                        geom.addCollisionPair(pin.CollisionPair(i, g))
        self.geom, self.data, self.gdata = geom, self.model.createData(), geom.createData()

    def any_contact(self, Q: np.ndarray) -> bool:
        """True at the first configuration of Q (M, 7) in contact (first contact stops each)."""
        pin = self.pin
        for q in Q:
            if pin.computeCollisions(self.model, self.data, self.geom, self.gdata, q, True):
                return True
        return False


def _motions(arm, cm, q0, rng, count: int):
    """Up to ``count`` free 2-s motions from q0 (1 kHz resampling on the exact model)."""
    out, tries = [], 0
    while len(out) < count and tries < 20 * count:
        tries += 1
        goal = np.clip(q0 + rng.uniform(-0.6, 0.6, 7), arm.lower + 0.01, arm.upper - 0.01)
        traj = min_jerk(arm, q0, q_goal=goal, duration=2.0, knots=20, cost="joint")
        if not cm.in_collision_batch(traj.at(np.linspace(0.0, 2.0, 2001))[0]).any():
            out.append(traj)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--motions", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    arm = pl.robots.from_urdf(
        DATA / "panda.urdf", tip="panda_hand", srdf=DATA / "panda.srdf", spheres=DATA / "panda_spherized.urdf"
    )
    rows, totals = [], {"certify": [], "evals": [], "peer": [], "s100": [], "s1k": [], "gap": []}
    for name in SCENARIOS:
        folder = DATA / "problems" / f"{name}_panda"
        stats = {key: [] for key in totals}
        oks = count = 0
        for k in range(1, 4):
            scene = pl.collision.Scene.from_moveit(folder / f"scene{k:04d}.yaml")
            cm, peer = CollisionModel(arm, scene), _PinocchioCoal(scene)
            for traj in _motions(arm, cm, _start(folder / f"request{k:04d}.yaml"), rng, args.motions):
                t_cert, cert = _timed(lambda traj=traj, cm=cm: cm.certify(traj), args.repeat)
                Q100 = traj.at(np.linspace(0.0, 2.0, 201))[0]
                Q1k = traj.at(np.linspace(0.0, 2.0, 2001))[0]
                t_peer, hit = _timed(lambda Q=Q100, peer=peer: peer.any_contact(Q), args.repeat)
                if hit:
                    raise SystemExit(f"{name} {k}: the peer finds a contact on a motion found free")
                t100, _ = _timed(lambda Q=Q100, cm=cm: cm.in_collision_batch(Q), args.repeat)
                t1k, _ = _timed(lambda Q=Q1k, cm=cm: cm.in_collision_batch(Q), args.repeat)
                dense = min(cm.clearance(q) for q in Q1k)
                count += 1
                oks += cert.ok
                for key, value in (
                    ("certify", t_cert),
                    ("evals", cert.evaluations),
                    ("peer", t_peer),
                    ("s100", t100),
                    ("s1k", t1k),
                    ("gap", dense - cert.min_clearance),
                ):
                    stats[key].append(value)
                    totals[key].append(value)
        if count:
            rows.append((name, count, oks, {key: float(np.median(v)) for key, v in stats.items()}))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, load average {load:.1f} at the end.\n")
    print(
        "| scenario | motions | certified | certify [ms] | evaluations | Pinocchio + coal, 100 Hz [ms] | "
        "in_collision_batch 100 Hz / 1 kHz [ms] | certify / peer | 1 kHz min − min_clearance [mm] |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, count, oks, m in [*rows, ("**all**", len(totals["certify"]), sum(r[2] for r in rows), None)]:
        m = m or {key: float(np.median(v)) for key, v in totals.items()}
        print(
            f"| {name} | {count} | {oks} | {1e3 * m['certify']:.1f} | {m['evals']:.0f} | "
            f"{1e3 * m['peer']:.1f} | {1e3 * m['s100']:.2f} / {1e3 * m['s1k']:.1f} | "
            f"{m['certify'] / m['peer']:.2f} | {1e3 * m['gap']:.2f} |"
        )


if __name__ == "__main__":
    main()
