"""Benchmark of the collision-free nearest IK (``PandaIK.nearest(T, q_ref, collision=cm)``).

For every MotionBenchMaker Panda problem in ``tests/data/mbm/panda/problems`` (7 scenarios ×
20): T = fk(goal configuration) (so a free solution exists), q_ref = the problem's start,
cm = the exact model of the arm in the problem's scene (margin 0). A result counts as a success
when it is returned (no exception), within the joint limits, reproduces T to 1e-9 (position
[m] and every rotation entry) and the exact model calls it free (``cm.in_collision`` False).

The peer, in the same run: what the planner did before (``solve_all(T, per_interval=24)``, the
free rows by ``in_collision_batch``, the nearest of them to q_ref). Both are timed per call
(perf_counter and time.thread_time; medians). The machine is shared: its load average is
printed before and after.

    python benchmarks/ik_collision.py [--repeat N] [--scenarios a,b,...]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import planner as pl
from planner.collision import Scene
from planner.collision.model import CollisionModel
from planner.collision.yaml_safe import read_yaml
from planner.errors import PlannerError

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


def _problem(arm, scenario: str, k: int):
    """(scene, start, goal) of problem k of ``scenario``."""
    folder = DATA / "problems" / f"{scenario}_panda"
    scene = Scene.from_moveit(folder / f"scene{k:04d}.yaml")
    req = read_yaml(folder / f"request{k:04d}.yaml")
    js = req["start_state"]["joint_state"]
    start = np.array([js["position"][js["name"].index(n)] for n in arm.joint_names])
    goal = {c["joint_name"]: c["position"] for c in req["goal_constraints"][0]["joint_constraints"]}
    return scene, start, np.array([goal[n] for n in arm.joint_names])


def _ok(arm, cm, q, T) -> bool:
    F = arm.fk(q)
    err = max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))
    return bool(err <= 1e-9 and arm.within_limits(q) and not cm.in_collision(q))


def _peer(ik, cm, T, q_ref):
    Q = ik.solve_all(T, per_interval=24)
    F = Q[~cm.in_collision_batch(Q)]
    if not len(F):
        raise pl.errors.Unreachable("no free sample")
    return F[int(np.argmin(np.linalg.norm(F - q_ref, axis=1)))]


def _timed(fn, repeat: int):
    wall, cpu, out = [], [], None
    for _ in range(repeat):
        w, c = time.perf_counter(), time.thread_time()
        out = fn()
        cpu.append(time.thread_time() - c)
        wall.append(time.perf_counter() - w)
    return out, min(wall), min(cpu)


def main() -> None:
    """Run the benchmark and print a Markdown summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="calls per problem (the fastest counts)")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    args = ap.parse_args()
    load0 = os.getloadavg()
    arm = pl.robots.from_urdf(
        DATA / "panda.urdf", tip="panda_hand", srdf=DATA / "panda.srdf", spheres=DATA / "panda_spherized.urdf"
    )
    ik = pl.ik.PandaIK(arm)
    rows = []
    for scenario in args.scenarios.split(","):
        for k in range(1, 21):
            scene, start, goal = _problem(arm, scenario, k)
            cm = CollisionModel(arm, scene)
            T = arm.fk(goal)
            cm.in_collision(goal)  # build the model's caches outside the timings
            limits_free = not cm.in_collision(ik.nearest(T, start))
            try:
                q, wall, cpu = _timed(lambda: ik.nearest(T, start, collision=cm), args.repeat)  # noqa: B023
                ok = _ok(arm, cm, q, T)
                dist = float(np.linalg.norm(q - start))
            except PlannerError as exc:
                ok, wall, cpu, dist = False, float("nan"), float("nan"), float("nan")
                print(f"{scenario} {k}: {type(exc).__name__}: {exc}")
            try:
                qp, pwall, pcpu = _timed(lambda: _peer(ik, cm, T, start), args.repeat)  # noqa: B023
                pdist = float(np.linalg.norm(qp - start))
            except PlannerError:
                pwall, pcpu, pdist = float("nan"), float("nan"), float("nan")
            rows.append((scenario, ok, limits_free, wall, cpu, pwall, pcpu, dist, pdist))
    load1 = os.getloadavg()
    print(
        "| scenario | problems | free, in limits, pose ≤ 1e-9 | limits-only nearest collides | "
        "nearest CPU [ms] | peer CPU [ms] | ratio | nearer than the peer's |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for scenario in args.scenarios.split(","):
        r = [x for x in rows if x[0] == scenario]
        cpu = np.nanmedian([x[4] for x in r]) * 1e3
        pcpu = np.nanmedian([x[6] for x in r]) * 1e3
        nearer = sum(1 for x in r if x[7] <= x[8] + 1e-12)
        print(
            f"| {scenario} | {len(r)} | {sum(x[1] for x in r)} | {sum(not x[2] for x in r)} | {cpu:.2f} | "
            f"{pcpu:.2f} | {pcpu / cpu:.1f}× | {nearer}/{len(r)} |"
        )
    ok = sum(x[1] for x in rows)
    cpu = np.nanmedian([x[4] for x in rows]) * 1e3
    wall = np.nanmedian([x[3] for x in rows]) * 1e3
    collide = [x for x in rows if not x[2]]
    print(
        f"\nAll: {ok}/{len(rows)} successes; median CPU {cpu:.2f} ms, wall {wall:.2f} ms; "
        f"peer median CPU {np.nanmedian([x[6] for x in rows]) * 1e3:.2f} ms, wall "
        f"{np.nanmedian([x[5] for x in rows]) * 1e3:.2f} ms."
    )
    if collide:
        print(
            f"Where the limits-only nearest collides ({len(collide)}): median CPU "
            f"{np.nanmedian([x[4] for x in collide]) * 1e3:.2f} ms, max "
            f"{np.nanmax([x[4] for x in collide]) * 1e3:.2f} ms."
        )
    print(f"Load average {load0[0]:.2f} before, {load1[0]:.2f} after.")


if __name__ == "__main__":
    main()
