"""NearIK.nearest at aligned axes against a multistart truth: how often it is farther, on fresh seeds.

    python benchmarks/ik_near_heldout.py [--poses 90] [--seed 848484] [--out FILE.json]

Run it with the tree to measure first on the path (``PYTHONPATH=<tree>``). The arms, in turn:
pybullet's iiwa 14 written with 6 and 8 decimals (tests/test_ik_srs_rounded.py's ``iiwa_urdf``)
and rtb-data's iiwa 14 (``lbr_iiwa_14_r820.urdf``, tip ``tool0``, 0.44 mm off SRS). The poses:
T = fk(q) with θ4 and θ2 (shoulder triple aligned), θ6 (wrist), both (the corner) within 0 … 1e-6
of 0, or θ2 and θ6 there with the elbow bent (|θ4| in 0.05 … 2: both pairs); up to two odd
joints on limits; q_ref anywhere, or 0.01 / 0.3 rad from q (tests/test_ik_near_aligned.py's
family, plus test_ik_near_singular_pairs.py's). The truth, found without NearIK's seeds: the
numeric IK from q_ref, q and 8 random configurations, each answer descended by the polisher's
two descents (three rounds, a step kept where nearer and reproducing T to 1e-12 in the limits).
A miss: ``nearest`` farther from q_ref than the truth by more than 1e-9 rad, or no verified answer.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SMALL = (0.0, 1e-12, 1e-10, 1e-8, 1e-6)  # |θ| of the aligning joints [rad], as the tests draw them
RTB_IIWA = "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"


def rounded_iiwas(digits=(6, 8)) -> dict:
    """Return {d: arm}: pybullet's iiwa 14 written with d decimals (test_ik_srs_rounded.iiwa_urdf)."""
    import planner as pl

    sys.path.insert(0, os.path.join(HERE, os.pardir, "tests"))
    from test_ik_srs_rounded import iiwa_urdf

    folder = tempfile.mkdtemp()
    out = {}
    for d in digits:
        path = os.path.join(folder, f"iiwa_{d}.urdf")
        with open(path, "w") as f:
            f.write(iiwa_urdf(d))
        out[d] = pl.robots.from_urdf(path, tip="tool0")
    return out


def arms() -> dict:
    """Return {6, 8, "rtb"}: (arm, analytic(arm))."""
    import planner as pl
    from planner.ik import analytic
    from planner.problems.files import DATA_PACKAGES

    out = rounded_iiwas()
    dist = importlib.metadata.distribution("rtb-data")
    out["rtb"] = pl.robots.from_urdf(
        os.fspath(dist.locate_file(f"{DATA_PACKAGES['rtb-data']}/{RTB_IIWA}")), tip="tool0"
    )
    return {k: (a, analytic(a)) for k, a in out.items()}


def draw(rng: np.random.Generator, arm):
    """Return (kind, q, q_ref, starts (8, 7)) of one pose (module docstring)."""
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = lo + rng.uniform(0.02, 0.98, 7) * (hi - lo)
    kind = ("corner", "shoulder", "wrist", "pairs")[rng.integers(4)]
    edge = np.zeros(7, dtype=int)
    for j in rng.choice([0, 2, 4, 6], size=rng.integers(3), replace=False):
        edge[j] = rng.choice([-1, 1])
    q = np.where(edge < 0, lo, np.where(edge > 0, hi, q))
    for j in {"corner": [1, 3, 5], "shoulder": [1, 3], "wrist": [3, 5], "pairs": [1, 5]}[kind]:
        q[j] = float(rng.choice([-1.0, 1.0])) * SMALL[rng.integers(5)]
    if kind == "pairs":
        q[3] = float(rng.choice([-1.0, 1.0])) * min(rng.uniform(0.05, 2.0), hi[3])
    u_ref = rng.uniform(0.02, 0.98, 7)
    noise = (None, 0.01, 0.3)[rng.integers(3)]
    q_ref = lo + u_ref * (hi - lo) if noise is None else np.clip(q + noise * (2.0 * u_ref - 1.0), lo, hi)
    return kind, q, q_ref, rng.uniform(lo, hi, (8, 7))


def pose_error(arm, s, T) -> float:
    F = arm.fk(s)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def truth(arm, ik, T, q, q_ref, starts) -> tuple[float, str]:
    """Return (the least ‖x − q_ref‖ over q and the descended numeric answers, which start found it).

    tests/test_ik_near_singular_pairs.py's ``multistart``, the tests' truth.
    """
    sys.path.insert(0, os.path.join(HERE, os.pardir, "tests"))
    from test_ik_near_singular_pairs import multistart

    return multistart(arm, ik, T, q, q_ref, starts)


def main() -> None:
    import planner as pl

    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=90)
    ap.add_argument("--seed", type=int, default=848484)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    every = arms()
    rng = np.random.default_rng(args.seed)
    rows = []
    load0 = os.getloadavg()
    for i in range(args.poses):
        key = (6, 8, "rtb")[i % 3]
        arm, ik = every[key]
        kind, q, q_ref, starts = draw(rng, arm)
        T = arm.fk(q)
        t0 = time.thread_time()
        try:
            s = ik.nearest(T, q_ref)
        except pl.errors.PlannerError as e:
            s, error = None, type(e).__name__
        else:
            error = None
        cpu = time.thread_time() - t0
        best, where = truth(arm, ik, T, q, q_ref, starts)
        ok = s is not None and pose_error(arm, s, T) <= 1e-12
        ok = ok and bool(np.all(s >= arm.lower) & np.all(s <= arm.upper))
        d = None if s is None else float(np.linalg.norm(s - q_ref))
        miss = not ok or d > best + 1e-9
        row = {"i": i, "arm": str(key), "kind": kind, "cpu": cpu, "dist": d, "truth": best, "where": where}
        rows.append(dict(row, ok=ok, error=error, miss=miss, q=q.tolist(), q_ref=q_ref.tolist()))
        if miss:
            print(f"miss {i} ({key}, {kind}): {d} against {best} ({where})", flush=True)
    cpu = 1e3 * np.array([r["cpu"] for r in rows])
    per = ", ".join(f"{k}: {sum(r['miss'] for r in rows if r['arm'] == str(k))}" for k in every)
    print(
        f"planner at {pl.__file__}; seed {args.seed}, {len(rows)} poses: "
        f"{sum(r['miss'] for r in rows)} misses ({per}), {sum(r['ok'] for r in rows)} verified; CPU per "
        f"call mean {cpu.mean():.0f} ms, median {np.median(cpu):.0f}, p99 {np.percentile(cpu, 99):.0f}; "
        f"load {load0[0]:.2f} before, {os.getloadavg()[0]:.2f} after"
    )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f)


if __name__ == "__main__":
    main()
