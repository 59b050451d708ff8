"""The fewest-points export (issue 22, item 1): points and CPU, this tree against another checkout.

    python benchmarks/export.py --against OTHER_TREE [--repeats 3] [--out benchmarks/export.md]

The motions are built once here and saved (``Trajectory.save``) into a temporary folder; this
tree's ``planner.export.points(traj)`` (``rate`` None, tol 1e-6 rad) and OTHER's (a worker
process with ``PYTHONPATH=OTHER_TREE``, loading the same files) are called alternately on
each, the order swapped from repeat to repeat, each timed in its own process (CPU:
time.thread_time). Printed per motion: its duration and samples, both trees' point counts and
proven max deviation, the CPU medians (max) over the repeats and their ratio; the machine's
load average before and after.

Motions (FR3 limits: v = [2, 1, 1.5, 1.25, 3, 1.5, 3] rad/s, a = 10 rad/s², j = 5000 rad/s³):

* ``min_jerk``: ARMAR-7's 1.2 s hand-space minimum-jerk reach (tests/test_export.py);
* ``plan``: the Panda in MotionBenchMaker's bookshelf_small scene 1 (``planner.plan``);
* ``retime4``: the Panda through 4 waypoints, TOPP-RA at dt = 10 ms (tests/test_export.py);
* ``fr3_10a``, ``fr3_10b``: jerk-limited retimings at 1 kHz of 10-waypoint walks (N(0, 0.3 rad)
  steps, seeds 1, 2);
* ``long40``: a jerk-limited retiming at 1 kHz through 40 random waypoints in the middle 40 %
  of the Panda's joint ranges (seed 11): 37.7 s, 37,689 samples;
* ``stream30``: a 30 s, 1 kHz stream of two sines (tests/test_export.py).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from interleave import Other, machine, start

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "mbm" / "panda"
FR3_V = np.array([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0])


def motions() -> dict:
    """Build the benchmark's trajectories (module docstring): name -> Trajectory."""
    import yaml

    import planner as pl

    out = {}
    arm = pl.robots.armar7()
    q0 = 0.5 * (arm.lower + arm.upper)
    target = arm.position(q0) + np.array([0.12, 0.06, -0.05])
    out["min_jerk"] = pl.trajopt.min_jerk(arm, q0, target=target, duration=1.2, cost="hand")
    panda = pl.robots.from_urdf(DATA / "panda.urdf", tip="panda_hand")
    problem = DATA / "problems" / "bookshelf_small_panda"
    scene = pl.collision.Scene.from_moveit(problem / "scene0001.yaml")
    request = yaml.safe_load((problem / "request0001.yaml").read_text())
    start = np.array(request["start_state"]["joint_state"]["position"][:7])
    goal = np.array([c["position"] for c in request["goal_constraints"][0]["joint_constraints"]])
    out["plan"] = pl.plan(panda, scene, start, goal)
    rng = np.random.default_rng(7)
    path = panda.lower + (panda.upper - panda.lower) * rng.uniform(0.3, 0.7, (4, panda.n))
    out["retime4"] = pl.timing.retime(path, v_max="arm", a_max=4.0, arm=panda, dt=0.01)
    for name, seed in (("fr3_10a", 1), ("fr3_10b", 2)):
        walk = np.cumsum(np.random.default_rng(seed).normal(0, 0.3, (10, 7)), axis=0)
        out[name] = pl.timing.retime(walk, v_max=FR3_V, a_max=10.0, j_max=5000.0, dt=1e-3)
    rng = np.random.default_rng(11)
    path = panda.lower + (panda.upper - panda.lower) * rng.uniform(0.3, 0.7, (40, 7))
    out["long40"] = pl.timing.retime(path, v_max=FR3_V, a_max=10.0, j_max=5000.0, dt=1e-3)
    t = np.linspace(0.0, 30.0, 30_001)
    out["stream30"] = pl.Trajectory(t, 0.5 * np.sin(0.2 * t)[:, None] * [1.0, -2.0])
    return out


def one_call(path: str) -> dict:
    """Load the trajectory at path and take its fewest points: CPU [s] (thread time), count, bound."""
    from planner import export
    from planner.trajectory import Trajectory

    traj = Trajectory.load(path)
    c0 = time.thread_time()
    chosen = export.points(traj)
    return dict(cpu=time.thread_time() - c0, points=len(chosen), bound=chosen.max_deviation)


def worker() -> None:
    """Answer one JSON request per line on stdin (a trajectory file) with :func:`one_call`."""
    for line in sys.stdin:
        print(json.dumps(one_call(json.loads(line)["path"])), flush=True)


def against(other: str, repeats: int) -> str:
    """Interleave this tree's export with ``other``'s on the same motions; return the report (markdown)."""
    folder = tempfile.mkdtemp(prefix="export-bench-")
    files, info = {}, {}
    for name, traj in motions().items():
        files[name] = os.path.join(folder, f"{name}.npz")
        traj.save(files[name])
        info[name] = (traj.duration, len(traj))
    other_tree = Other(__file__, other)

    def theirs(path: str) -> dict:
        return other_tree({"path": path})

    load_before, started = start()
    theirs(files["min_jerk"])
    one_call(files["min_jerk"])  # imports and first-use builds out of the timings
    lines = [
        f"`python benchmarks/export.py --against OTHER --repeats {repeats}`: `export.points(traj)` (the"
        " fewest points within 1e-6 rad), this tree and OTHER alternately on each motion, CPU per call.",
        "",
        "| motion | duration [s] | samples | points, other → this | proven max [rad], other → this |"
        " CPU [s], other → this, median (max) | this / other CPU |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, path in files.items():
        ours, other_ = [], []
        for r in range(repeats):
            for mine in (True, False) if r % 2 == 0 else (False, True):
                (ours if mine else other_).append(one_call(path) if mine else theirs(path))
        c, co = np.array([x["cpu"] for x in ours]), np.array([x["cpu"] for x in other_])
        duration, samples = info[name]
        lines.append(
            f"| {name} | {duration:.2f} | {samples} | {other_[0]['points']} → {ours[0]['points']} |"
            f" {other_[0]['bound']:.4g} → {ours[0]['bound']:.4g} |"
            f" {np.median(co):.3f} ({co.max():.3f}) → {np.median(c):.3f} ({c.max():.3f}) |"
            f" {np.median(c) / np.median(co):.3f} |"
        )
    other_tree.close()
    lines += ["", machine(load_before, started)]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", default=None, help="another checkout to interleave with")
    parser.add_argument("--repeats", type=int, default=3, help="calls per motion and tree")
    parser.add_argument("--out", default=None, help="append the report to this file")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker()
        return
    if not args.against:
        parser.error("--against OTHER_TREE is required (the checkout to compare with)")
    report = against(args.against, args.repeats)
    print(report)
    if args.out:
        with open(args.out, "a", encoding="utf-8") as f:
            f.write(report + "\n")


if __name__ == "__main__":
    main()
