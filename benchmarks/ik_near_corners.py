"""NearIK.nearest at corners of the box next to singular configurations: this tree against another.

    python benchmarks/ik_near_corners.py --against OTHER_TREE [--poses 120] [--seed 181818] [--out FILE]

Run it with this tree first on the path (``PYTHONPATH=<tree>``). The arms: pybullet's iiwa 14
written with 6 and 8 decimals (tests/test_ik_srs_rounded.py's ``iiwa_urdf``: NearIK). The poses
(tests/test_ik_srs_exact.py's two families, alternately): T = fk(q) with one or two of θ2, θ4,
θ6 within 1e-12 … 1e-6 of 0 (either sign, log-uniform) and either every other joint on a limit
("corners") or two to four odd joints on limits, the rest uniform with the even ones at least
0.05 rad from 0 ("limits"); q_ref a corner of the box or uniform in it, alike. A miss: the
answer farther from q_ref than q or than ``solve_numeric(closed_form=False, tol=1e-12)``'s
(+1e-9), or an answer that is no solution (1e-12 by Pinocchio FK, within the limits), or an error.

Each pose is solved by this tree and by OTHER in turn (the order alternating), each in its own
process (OTHER's a worker, :mod:`interleave`), timed by thread CPU time around ``nearest`` only.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np
from ik_near_heldout import pose_error, rounded_iiwas
from interleave import Other, machine, start

HERE = os.path.dirname(os.path.abspath(__file__))
_ARMS: dict = {}


def arm_ik(digits: int):
    """Return (arm, analytic(arm)) of pybullet's iiwa 14 written with ``digits`` decimals (cached)."""
    if digits not in _ARMS:
        from planner.ik import analytic

        arm = rounded_iiwas((digits,))[digits]
        _ARMS[digits] = (arm, analytic(arm))
    return _ARMS[digits]


def draw(rng: np.random.Generator, kind: str, arm) -> tuple[np.ndarray, np.ndarray]:
    """Return (q, q_ref) (7,) each of one pose of the family ``kind`` (module docstring)."""
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    if kind == "corners":
        u = rng.choice([0.0, 1.0], 7)
    else:
        u = rng.uniform(0.0, 1.0, 7)
        for j in rng.choice([0, 2, 4, 6], size=rng.integers(2, 5), replace=False):
            u[j] = rng.choice([0.0, 1.0])
    q = lo + u * (hi - lo)
    if kind == "limits":
        for j in (1, 3, 5):
            q[j] = math.copysign(max(abs(q[j]), 0.05), q[j])
    for j in rng.choice([1, 3, 5], size=rng.integers(1, 3), replace=False):
        q[j] = float(rng.choice([-1.0, 1.0])) * 10.0 ** -rng.uniform(6.0, 12.0)
    u_ref = rng.choice([0.0, 1.0], 7) if rng.uniform() < 0.5 else rng.uniform(0.0, 1.0, 7)
    return q, lo + u_ref * (hi - lo)


def one_call(digits: int, q: list, q_ref: list) -> dict:
    """Solve fk(q) from q_ref by this process's planner: distance, verified, CPU [s] (thread time)."""
    from planner.errors import PlannerError

    arm, ik = arm_ik(digits)
    q, q_ref = np.array(q), np.array(q_ref)
    T = arm.fk(q)
    c0 = time.thread_time()
    try:
        s = ik.nearest(T, q_ref)
    except PlannerError as e:
        return dict(cpu=time.thread_time() - c0, dist=None, ok=False, error=type(e).__name__)
    cpu = time.thread_time() - c0
    ok = pose_error(arm, s, T) <= 1e-12 and bool(np.all(s >= arm.lower) and np.all(s <= arm.upper))
    return dict(cpu=cpu, dist=float(np.linalg.norm(s - q_ref)), ok=ok, error=None)


def worker() -> None:
    """Answer one JSON request per line on stdin (digits, q, q_ref) with :func:`one_call`."""
    for line in sys.stdin:
        r = json.loads(line)
        print(json.dumps(one_call(r["digits"], r["q"], r["q_ref"])), flush=True)


def truth(digits: int, q: np.ndarray, q_ref: np.ndarray) -> float:
    """Return min(‖q − q_ref‖, ‖numeric − q_ref‖): the tests' bound (module docstring)."""
    from planner.errors import NotConverged
    from planner.ik import solve_numeric

    arm, _ = arm_ik(digits)
    best = float(np.linalg.norm(q - q_ref))
    try:
        x = solve_numeric(arm, arm.fk(q), q_ref, closed_form=False, tol=1e-12)
    except NotConverged:
        return best
    return min(best, float(np.linalg.norm(x - q_ref)))


def against(other: str, poses: int, seed: int) -> str:
    """Interleave this tree's nearest with ``other``'s on the same poses; return the report (markdown)."""
    other_tree = Other(__file__, other)
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(poses):
        digits, kind = (6, 8)[i % 2], ("corners", "limits")[(i // 2) % 2]
        q, q_ref = draw(rng, kind, arm_ik(digits)[0])
        cases.append((digits, kind, q, q_ref))
    for digits in (6, 8):  # imports and first-use builds out of the timings
        req = dict(digits=digits, q=cases[0][2].tolist(), q_ref=cases[0][3].tolist())
        other_tree(req)
        one_call(**req)
    load_before, started = start()
    rows, misses = [], []
    for i, (digits, kind, q, q_ref) in enumerate(cases):
        req = dict(digits=digits, q=q.tolist(), q_ref=q_ref.tolist())
        got = {}
        for mine in (True, False) if i % 2 == 0 else (False, True):
            got[mine] = one_call(**req) if mine else other_tree(req)
        bound = truth(digits, q, q_ref)
        for r in got.values():
            r["miss"] = not r["ok"] or r["dist"] > bound + 1e-9
        rows.append((digits, kind, got[True], got[False]))
        if got[True]["miss"] or got[False]["miss"]:
            misses.append(
                f"- pose {i} ({digits} decimals, {kind}): this {got[True]['dist']}, other"
                f" {got[False]['dist']}, bound {bound:.9g}; q = {np.round(q, 12).tolist()},"
                f" q_ref = {np.round(q_ref, 12).tolist()}"
            )
    other_tree.close()
    lines = [
        f"`python benchmarks/ik_near_corners.py --against OTHER --poses {poses} --seed {seed}`:"
        " NearIK.nearest on pybullet's iiwa 14 written with 6 / 8 decimals, this tree and OTHER"
        " alternately on each pose, thread CPU per call.",
        "",
        "| family | poses | misses, other → this | CPU median [ms], other → this |"
        " CPU p99 [ms], other → this | this / other, median |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, pick in (("corners", "corners"), ("limits", "limits"), ("all", None)):
        sel = [r for r in rows if pick is None or r[1] == pick]
        c = 1e3 * np.array([r[2]["cpu"] for r in sel])
        co = 1e3 * np.array([r[3]["cpu"] for r in sel])
        lines.append(
            f"| {name} | {len(sel)} | {sum(r[3]['miss'] for r in sel)} → {sum(r[2]['miss'] for r in sel)} |"
            f" {np.median(co):.0f} → {np.median(c):.0f} |"
            f" {np.percentile(co, 99):.0f} → {np.percentile(c, 99):.0f} |"
            f" {np.median(c) / np.median(co):.2f} |"
        )
    lines += [
        "",
        "Poses either tree missed:" if misses else "No misses.",
        *misses,
        "",
        machine(load_before, started),
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", default=None, help="another checkout to interleave with")
    parser.add_argument("--poses", type=int, default=120)
    parser.add_argument("--seed", type=int, default=181818)
    parser.add_argument("--out", default=None, help="append the report to this file")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker()
        return
    if not args.against:
        parser.error("--against OTHER_TREE is required (the checkout to compare with)")
    report = against(args.against, args.poses, args.seed)
    print(report)
    if args.out:
        with open(args.out, "a", encoding="utf-8") as f:
            f.write(report + "\n")


if __name__ == "__main__":
    main()
