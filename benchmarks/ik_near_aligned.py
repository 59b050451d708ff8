"""NearIK.nearest at aligned axes on rounded iiwa 14 URDFs: the time's tail, two source trees alternating.

    python benchmarks/ik_near_aligned.py [--poses 60] [--seed 1818] [--against TREE] [--out FILE]

The arms are pybullet's iiwa 14 written with 6 and 8 decimals (tests/test_ik_srs_rounded.py's
``iiwa_urdf``, no offsets): ``analytic(arm)`` is a :class:`planner.ik.near.NearIK`. The poses are
the family of tests/test_ik_near_aligned.py (``aligned_poses``), drawn here by a seeded NumPy
generator: T = fk(q) with θ4 and θ2 (shoulder triple aligned), θ6 (wrist) or both (the aligned
corner) within 0 … 1e-6 of 0, up to two odd joints on limits, q_ref anywhere or 0.01 / 0.3 rad
from q. Each pose is answered by this checkout and, with ``--against``, by another source tree
(e.g. an export of an earlier commit), each in its own worker process, the two alternating
pose by pose (which goes first alternates too), so that both see the same load. The figures
are CPU seconds of the call (``time.thread_time``); each answer is checked (pose ≤ 1e-12 by the
arm's Pinocchio FK, in the limits) and the two trees' distances from q_ref compared.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SMALL = (0.0, 1e-12, 1e-10, 1e-8, 1e-6)  # |θ| of the aligning joints [rad], as the tests draw them


def draw(rng: np.random.Generator):
    """Return (digits, fractions u, small joints, edges, q_ref fractions, noise) of one pose."""
    digits = (6, 8)[rng.integers(2)]
    u = rng.uniform(0.02, 0.98, 7)
    kind = ("corner", "shoulder", "wrist")[rng.integers(3)]
    joints = {"corner": [1, 3, 5], "shoulder": [1, 3], "wrist": [3, 5]}[kind]
    small = {j: float(rng.choice([-1.0, 1.0])) * SMALL[rng.integers(5)] for j in joints}
    edge = np.zeros(7, dtype=int)
    for j in rng.choice([0, 2, 4, 6], size=rng.integers(3), replace=False):
        edge[j] = rng.choice([-1, 1])
    u_ref = rng.uniform(0.02, 0.98, 7)
    noise = (None, 0.01, 0.3)[rng.integers(3)]
    return digits, u, small, edge, u_ref, noise


def configuration(arm, u, small, edge, u_ref, noise):
    """Return (q, q_ref) as tests/test_ik_near_aligned.py's ``configurations``."""
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = np.where(edge < 0, lo, np.where(edge > 0, hi, lo + u * (hi - lo)))
    for j, v in small.items():
        q[j] = v
    if noise is None:
        return q, lo + u_ref * (hi - lo)
    return q, np.clip(q + noise * (2.0 * u_ref - 1.0), lo, hi)


def worker(seed: int) -> None:
    """Answer pose indices read from stdin, one JSON line each: CPU seconds, distance, verified."""
    from ik_near_heldout import rounded_iiwas

    import planner as pl
    from planner.ik import analytic

    arms = {digits: (arm, analytic(arm)) for digits, arm in rounded_iiwas().items()}
    rng = np.random.default_rng(seed)
    cases: list = []
    print(json.dumps({"ready": pl.__file__}), flush=True)
    for line in sys.stdin:
        i = int(line)
        while len(cases) <= i:
            cases.append(draw(rng))
        digits, *rest = cases[i]
        arm, ik = arms[digits]
        q, q_ref = configuration(arm, *rest)
        T = arm.fk(q)
        t0 = time.thread_time()
        try:
            s = ik.nearest(T, q_ref)
        except pl.errors.PlannerError as e:
            out = {"cpu": time.thread_time() - t0, "dist": None, "ok": False, "error": type(e).__name__}
        else:
            cpu = time.thread_time() - t0
            F = arm.fk(s)
            err = max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))
            ok = err <= 1e-12 and bool(np.all(s >= arm.lower) and np.all(s <= arm.upper))
            out = {"cpu": cpu, "dist": float(np.linalg.norm(s - q_ref)), "ok": ok,
                   "q": float(np.linalg.norm(q - q_ref))}  # fmt: skip
        print(json.dumps(out), flush=True)


def start(tree: str, seed: int) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=tree)
    p = subprocess.Popen(
        [sys.executable, os.path.abspath(__file__), "--worker", "--seed", str(seed)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    ready = json.loads(p.stdout.readline())
    print(f"worker {tree}: planner at {ready['ready']}", file=sys.stderr)
    return p


def ask(p: subprocess.Popen, i: int) -> dict:
    p.stdin.write(f"{i}\n")
    p.stdin.flush()
    return json.loads(p.stdout.readline())


def tail(cpu: list[float]) -> str:
    t = 1e3 * np.array(cpu)
    return f"{t.mean():.0f} | {np.median(t):.0f} | {np.percentile(t, 99):.0f} | {t.max():.0f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=60)
    ap.add_argument("--seed", type=int, default=1818)
    ap.add_argument("--against", default=None, help="another source tree (its planner/ is imported)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--worker", action="store_true")
    args = ap.parse_args()
    if args.worker:
        worker(args.seed)
        return
    trees = {"this checkout": os.path.dirname(HERE)}
    if args.against:
        trees = {"against": os.path.abspath(args.against), **trees}
    procs = {name: start(tree, args.seed) for name, tree in trees.items()}
    load0 = os.getloadavg()
    results: dict = {name: [] for name in trees}
    names = list(trees)
    for i in range(args.poses):
        for name in names if i % 2 == 0 else names[::-1]:
            results[name].append(ask(procs[name], i))
    load1 = os.getloadavg()
    for p in procs.values():
        p.stdin.close()
        p.wait()
    lines = [
        f"`python benchmarks/ik_near_aligned.py --poses {args.poses} --seed {args.seed}"
        + (" --against <tree>`" if args.against else "`"),
        "",
        "| tree | poses | verified | mean [ms] | median | p99 | max | no farther than q (+1e-8) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, res in results.items():
        verified = sum(r["ok"] for r in res)
        near = sum(r["ok"] and r["dist"] <= r["q"] + 1e-8 for r in res)
        lines.append(f"| {name} | {len(res)} | {verified} | {tail([r['cpu'] for r in res])} | {near} |")
    if len(names) == 2:
        a, b = results[names[0]], results[names[1]]
        both = [(x, y) for x, y in zip(a, b, strict=True) if x["ok"] and y["ok"]]
        nearer = sum(y["dist"] < x["dist"] - 1e-9 for x, y in both)
        farther = sum(y["dist"] > x["dist"] + 1e-9 for x, y in both)
        worst = max((y["dist"] - x["dist"] for x, y in both), default=-math.inf)
        lines += [
            "",
            f"This checkout against the other tree, both verified on {len(both)} poses: nearer q_ref on "
            f"{nearer}, farther on {farther} (by at most {max(worst, 0.0):.1e} rad), the same (1e-9) on "
            f"{len(both) - nearer - farther}. CPU per call (time.thread_time), ms.",
        ]
    lines += ["", f"Load average {load0[0]:.2f} before, {load1[0]:.2f} after (2 cores, shared)."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
