"""min_jerk through 5 hand positions on random via sets of three arms: which path solves, how fast.

    python benchmarks/via_heldout.py [--seeds 0 5] [--arms panda iiwa14 armar7] [--out FILE.jsonl]

Per arm (example-robot-data's Panda, tip ``panda_hand``; the nominal iiwa 14; ARMAR), seed and
kind of times (given: T/6 … 5T/6; free): q0 and q_goal drawn in the middle 40 % of every
joint's range, 5 via configurations on the straight line between them (at 1/6 … 5/6) moved by
up to ±0.1 rad per joint, their hand positions the via points; T = 2 s, 50 knots, the default
cost (hand, w = 1e-4), no velocity limit. For each case, ``min_jerk`` (Newton's method, or the
whole NLP by IPOPT where Newton declines) and the whole NLP alone (IPOPT from the joint-cost
optimum: ``_solve_newton`` declined): the path, the calling thread's CPU [s] and the cost.
One JSON line per case; a summary at the end (how many by Newton, the CPU medians, and how
far Newton's optimum is from IPOPT's where both solve: the hand cost is not convex and the
two may end at different local optima).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "tests"))

from test_trajopt_via_heldout import held_out_arm, via_case  # noqa: E402

import planner.trajopt.min_jerk  # noqa: F401,E402  (the module, not the function planner.trajopt exports)
from planner.trajopt import min_jerk  # noqa: E402


def arms(names) -> dict:
    """Return {name: arm} of the arms asked for (tests/test_trajopt_via_heldout.py's)."""
    return {name: held_out_arm(name) for name in names}


def _timed(arm, q0, kwargs) -> tuple[str, float, float]:
    start = time.thread_time()
    traj = min_jerk(arm, q0, **kwargs)
    return traj.info["solver"], time.thread_time() - start, float(traj.info["cost"])


def run(arm, q0, kwargs) -> dict:
    """Return {"min_jerk": (path, CPU, cost), "whole": (…)} of one case (the first call untimed)."""
    module = sys.modules["planner.trajopt.min_jerk"]
    out = {"min_jerk": _timed(arm, q0, kwargs)}
    original = module._solve_newton
    module._solve_newton = lambda *a, **k: None
    try:
        out["whole"] = out["min_jerk"] if out["min_jerk"][0] == "ipopt" else _timed(arm, q0, kwargs)
    finally:
        module._solve_newton = original
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs=2, default=(0, 5), metavar=("FIRST", "END"))
    parser.add_argument("--arms", nargs="+", default=["panda", "iiwa14", "armar7"])
    parser.add_argument("--out", help="also write the JSON lines here")
    args = parser.parse_args(argv)
    rows = []
    print(f"load {os.getloadavg()[0]:.1f}", flush=True)
    for name, arm in arms(args.arms).items():
        for seed in range(*args.seeds):
            for kind in ("given", "free"):
                q0, kwargs = via_case(arm, seed, kind)
                min_jerk(arm, q0, **kwargs)  # untimed: the functions built or loaded
                row = {"case": f"{name}:{seed}:{kind}", **run(arm, q0, kwargs)}
                rows.append(row)
                print(json.dumps(row), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)
    newton = [r for r in rows if r["min_jerk"][0] == "newton"]
    gaps = [r["min_jerk"][2] / r["whole"][2] - 1 for r in newton]
    medians = [
        np.median([r[k][1] for r in sel])
        for k, sel in (("min_jerk", rows), ("min_jerk", newton), ("whole", rows))
    ]
    print(
        f"load {os.getloadavg()[0]:.1f}; {len(newton)} of {len(rows)} by Newton; CPU medians [s]: min_jerk "
        f"{medians[0]:.3f}, Newton's runs {medians[1]:.3f}, the whole NLP {medians[2]:.3f}; Newton's cost / "
        f"IPOPT's − 1: {min(gaps):+.1e} … {max(gaps):+.1e} (above IPOPT's on {sum(g > 1e-6 for g in gaps)}, "
        f"below on {sum(g < -1e-6 for g in gaps)})"
    )


if __name__ == "__main__":
    main()
