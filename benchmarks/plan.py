"""Benchmark of ``planner.plan`` on the MotionBenchMaker Panda problems (tests/data/mbm).

    python benchmarks/plan.py [--problems 1-20] [--scenarios box,cage] [--baseline DIR] [--out FILE]
    python benchmarks/plan.py --summarize FILE [FILE ...]

Each problem (scene, start, goal configuration; the Panda's URDF velocity limits and Franka's
published acceleration limits) is planned by ``planner.plan`` with its defaults and
``time_limit=600`` (the default 60-s wall-clock stop is a last resort that a loaded machine
reaches without being slower on the CPU). Per problem: the status, the process CPU time
(``time.process_time``; the machine is shared, so the wall time is given beside it) and the
stages' wall times from ``PlanInfo`` (goal, seed search, optimizer, certificate).

``--baseline DIR``: a copy of another revision of the toolkit (e.g. ``git archive main``
unpacked); each scenario is then planned by both trees, one after the other, each in its own
process (``PYTHONPATH``), so that the two are measured in the same run under the same load,
and the report gives the ratios of their medians.

Prints a Markdown section for benchmarks/plan.md; ``--out`` also writes the rows as JSON lines,
which ``--summarize`` reads back (several runs' files together) to print the same tables.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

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
#: Franka's published acceleration limits of the Panda [rad/s²].
A_MAX = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]


def _worker(problems: list[tuple[str, int]]) -> None:
    """Plan each problem with the toolkit on the import path; one JSON line each on stdout."""
    import planner as pl
    from planner.collision import Scene
    from planner.collision.yaml_safe import read_yaml

    arm = pl.robots.from_urdf(
        DATA / "panda.urdf", tip="panda_hand", srdf=DATA / "panda.srdf", spheres=DATA / "panda_spherized.urdf"
    )
    for scenario, index in problems:
        folder = DATA / "problems" / f"{scenario}_panda"
        scene = Scene.from_moveit(folder / f"scene{index:04d}.yaml")
        req = read_yaml(folder / f"request{index:04d}.yaml")
        js = req["start_state"]["joint_state"]
        start = np.array([js["position"][js["name"].index(n)] for n in arm.joint_names])
        goal_of = {c["joint_name"]: c["position"] for c in req["goal_constraints"][0]["joint_constraints"]}
        goal = np.array([goal_of[n] for n in arm.joint_names])
        wall, cpu = time.perf_counter(), time.process_time()
        row: dict = {"scenario": scenario, "index": index}
        try:
            r = pl.plan(arm, scene, start, goal, a_max=np.array(A_MAX), time_limit=600.0).result
            row.update(
                status=r.status,
                goal=r.goal_time,
                seed=r.seed_time,
                optimize=r.optimize_time,
                certify=r.certify_time,
                iterations=r.seed_iterations,
                cost=r.cost,
                duration=r.duration,
                limits_ok=bool(max(x or 0.0 for x in (r.velocity_ratio, r.acceleration_ratio)) <= 1.0),
            )
        except pl.PlannerError as exc:
            row.update(status="failed", reason=f"{type(exc).__name__}: {exc}"[:200])
        row.update(cpu=time.process_time() - cpu, wall=time.perf_counter() - wall)
        print(json.dumps(row), flush=True)


def _run(tree: Path, problems: list[tuple[str, int]]) -> list[dict]:
    """Plan ``problems`` with the toolkit of ``tree`` in a child process; its rows."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    spec = ",".join(f"{s}:{i}" for s, i in problems)
    out = subprocess.run(
        [sys.executable, __file__, "--worker", spec], env=env, capture_output=True, text=True, check=True
    )
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def _range(text: str) -> list[int]:
    low, _, high = text.partition("-")
    return list(range(int(low), int(high or low) + 1))


def _stats(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["status"] != "failed"]
    cpu = np.array([r["cpu"] for r in rows])
    out = {
        "n": len(rows),
        "solved": len(ok),
        "optimized": sum(r["status"] == "optimized" for r in rows),
        "limits": sum(not r.get("limits_ok", True) for r in ok),
        "cpu_median": float(np.median(cpu)),
        "cpu_p95": float(np.percentile(cpu, 95)),
        "cpu_max": float(cpu.max()),
        "wall_median": float(np.median([r["wall"] for r in rows])),
    }
    for stage in ("goal", "seed", "optimize", "certify"):
        out[stage] = float(np.median([r[stage] for r in ok])) if ok else float("nan")
    return out


def _report(rows: dict[str, list[dict]], scenarios: list[str]) -> None:
    """Print the Markdown tables of the rows of each tree ("this", and "baseline" if any)."""
    load = os.getloadavg()[0]
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, load average {load:.1f} at the end.\n")
    print(
        "| tree | problems | solved (optimized) | limit violations | CPU median [s] | CPU p95 [s] "
        "| CPU max [s] | wall median [s] | goal / seed / optimize / certify, wall medians [s] |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    stats = {name: _stats(r) for name, r in rows.items()}
    for name, s in stats.items():
        print(
            f"| {name} | {s['n']} | {s['solved']} ({s['optimized']}) | {s['limits']} | {s['cpu_median']:.2f} "
            f"| {s['cpu_p95']:.2f} | {s['cpu_max']:.2f} | {s['wall_median']:.2f} | {s['goal']:.2f} / "
            f"{s['seed']:.2f} / {s['optimize']:.2f} / {s['certify']:.2f} |"
        )
    if "baseline" in stats:  # on the problems both trees planned
        both = {(r["scenario"], r["index"]) for r in rows["baseline"]}
        a = _stats([r for r in rows["this"] if (r["scenario"], r["index"]) in both])
        b = stats["baseline"]
        print(
            f"\nRatios this / baseline on the same {b['n']} problems: CPU median "
            f"{a['cpu_median'] / b['cpu_median']:.2f}, CPU p95 {a['cpu_p95'] / b['cpu_p95']:.2f}."
        )
    extra = " baseline: CPU median [s] |" if "baseline" in stats else ""
    print("\n| scenario | this: CPU median [s] | this: max [s] |" + extra)
    print("|---|---:|---:|" + ("---:|" if "baseline" in stats else ""))
    for scenario in scenarios:
        mine = [r["cpu"] for r in rows["this"] if r["scenario"] == scenario]
        line = f"| {scenario} | {np.median(mine):.2f} | {max(mine):.2f} |"
        if "baseline" in stats:
            base = [r["cpu"] for r in rows["baseline"] if r["scenario"] == scenario]
            line += f" {np.median(base):.2f} |" if base else " – |"
        print(line)


def main() -> None:
    """Run the benchmark (module docstring) and print its Markdown section."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", default="1-20", help="problem indices, e.g. 1-20 or 3")
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--baseline", type=Path, help="another checkout of the toolkit, measured alongside")
    parser.add_argument("--out", type=Path, help="also write the rows as JSON lines")
    parser.add_argument("--summarize", type=Path, nargs="+", help="only print the tables of --out files")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.summarize:
        rows: dict[str, list[dict]] = {}
        for path in args.summarize:
            for line in path.read_text(encoding="utf-8").splitlines():
                row = json.loads(line)
                rows.setdefault(row.pop("tree"), []).append(row)
        _report(rows, [s for s in args.scenarios.split(",") if any(r["scenario"] == s for r in rows["this"])])
        return
    if args.worker:
        _worker([(s, int(i)) for s, _, i in (p.partition(":") for p in args.worker.split(","))])
        return
    here = Path(__file__).resolve().parent.parent
    trees = {"this": here} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
    rows = {name: [] for name in trees}
    for scenario in args.scenarios.split(","):
        for name, tree in trees.items():  # one process per tree and scenario
            for row in _run(tree, [(scenario, index) for index in _range(args.problems)]):
                rows[name].append(row)
                if args.out:
                    with open(args.out, "a", encoding="utf-8") as fh:
                        fh.write(json.dumps({"tree": name, **row}) + "\n")
    _report(rows, args.scenarios.split(","))


if __name__ == "__main__":
    main()
