"""analytic() on the roboticstoolbox iiwa 14 (rtb-data, 0.436 mm shoulder offset): checks, timings.

    python benchmarks/ik_near.py [--poses 10000] [--seeds 2000] [--out benchmarks/ik_near.md]

The arm is rtb-data's ``lbr_iiwa_14_r820.urdf`` (tip ``tool0``) as it is: not exactly SRS,
so ``analytic(arm)`` returns a :class:`planner.ik.near.NearIK` (the nearest ideal SRS arm's
closed form, polished on this arm). For random in-limit q (seeded) and random in-limit
q_ref: ``nearest(fk(q), q_ref)`` must succeed, reproduce the pose by this arm's Pinocchio FK
to 1e-12 (position [m] and every rotation entry), stay in the limits, and be no farther from
q_ref than q. In the same run, order alternating: the numeric IK this arm had before
(``solve_numeric(..., closed_form=False)``, its default tolerance 1e-10) and roboticstoolbox's
``ik_LM`` (‖e‖ < 1e-5; not a dependency: skipped when it is not installed). On the first
``--seeds`` poses: how far the ideal arm's answer misses the pose on this arm (the Newton
polish's starting residual) and how far the polish and descent move it.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

import planner as pl
from planner.ik import analytic
from planner.ik.near import NearIK

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ik_srs import IIWA, rtb_solver, time_lm  # noqa: E402  (the ik_LM wrapper of benchmarks/ik_srs.py)


def rtb_iiwa_path() -> str:
    import importlib.metadata

    dist = importlib.metadata.distribution("rtb-data")
    return os.fspath(dist.locate_file(f"rtbdata/{IIWA}"))


def pose_error(arm, q, T) -> float:
    F = arm.fk(q)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=10000)
    ap.add_argument("--seeds", type=int, default=2000)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "ik_near.md"))
    args = ap.parse_args()
    path = rtb_iiwa_path()
    arm = pl.robots.from_urdf(path, tip="tool0")
    ik = analytic(arm)
    assert isinstance(ik, NearIK), f"analytic() returned {ik!r}"
    ik_lm, rtb_version = rtb_solver(path, arm)
    fallbacks = {"numeric": 0}
    numeric = ik._numeric

    def counted(*a, **k):
        fallbacks["numeric"] += 1
        return numeric(*a, **k)

    ik._numeric = counted
    rng = np.random.default_rng(2026)
    n = args.poses
    Q = rng.uniform(arm.lower, arm.upper, size=(n, 7))
    R = rng.uniform(arm.lower, arm.upper, size=(n, 7))
    load0 = os.getloadavg()
    counts = dict(success=0, pose=0, limits=0, no_farther=0)
    num = dict(success=0, times=[], no_farther=0)
    lm = dict(success=0, times=[], no_farther=0)
    worst_err, worst_farther, times = 0.0, 0.0, []
    failures: list[str] = []
    ik.nearest(arm.fk(Q[0]), R[0])  # warm-up (compiled libraries loaded)
    pl.ik.solve_numeric(arm, arm.fk(Q[0]), R[0], closed_form=False)

    def run_numeric(T, q_ref):
        t0 = time.perf_counter()
        try:
            qm = pl.ik.solve_numeric(arm, T, q_ref, closed_form=False)
        except pl.errors.PlannerError:
            qm = None
        num["times"].append(time.perf_counter() - t0)
        num["success"] += qm is not None
        return qm

    for i, (q, q_ref) in enumerate(zip(Q, R, strict=True)):
        T = arm.fk(q)
        others = []
        if i % 2:
            others = [run_numeric(T, q_ref), time_lm(ik_lm, T, q_ref, lm) if ik_lm else None]
        t0 = time.perf_counter()
        try:
            qn = ik.nearest(T, q_ref)
        except pl.errors.PlannerError as err:
            times.append(time.perf_counter() - t0)
            failures.append(f"{type(err).__name__}: {err}"[:200])
            continue
        times.append(time.perf_counter() - t0)
        if not i % 2:
            others = [run_numeric(T, q_ref), time_lm(ik_lm, T, q_ref, lm) if ik_lm else None]
        dn = float(np.linalg.norm(qn - q_ref))
        for acc, other in zip((num, lm), others, strict=True):
            if other is not None:
                ahead = dn - float(np.linalg.norm(other - q_ref))  # > 0: the other answer is closer
                acc["no_farther"] += ahead <= 1e-9
                if ahead > 1e-9:  # still closer once polished onto the pose (1e-12)? a solution NearIK missed
                    exact, err = ik._polisher.polish(T, other)
                    missed = dn - float(np.linalg.norm(exact - q_ref))
                    if err <= 1e-12 and missed > 1e-9:
                        acc["missed"] = acc.get("missed", 0) + 1
                        acc["ahead"] = max(acc.get("ahead", 0.0), missed)
        counts["success"] += 1
        err = pose_error(arm, qn, T)
        worst_err = max(worst_err, err)
        counts["pose"] += err <= 1e-12
        counts["limits"] += bool(np.all(qn >= arm.lower) and np.all(qn <= arm.upper))
        farther = dn - float(np.linalg.norm(q - q_ref))
        worst_farther = max(worst_farther, farther)
        counts["no_farther"] += farther <= 1e-9
    load1 = os.getloadavg()
    # the seeds: the ideal arm's nearest, on this arm, before the polish
    residual, motion = [], []
    for q, q_ref in zip(Q[: args.seeds], R[: args.seeds], strict=True):
        T = arm.fk(q)
        try:
            seed = ik.ideal.nearest(T, q_ref)
        except pl.errors.PlannerError:
            continue
        residual.append(pose_error(arm, seed, T))
        polished, err = ik._polisher.polish(T, seed)  # Newton alone, from the seed
        if err <= 1e-12:
            motion.append(float(np.abs(polished - seed).max()))
    residual_a, motion_a = np.array(residual), np.array(motion)
    med = 1e6 * float(np.median(times))
    lines = [
        "# analytic() on the roboticstoolbox iiwa 14 (rtb-data, 0.436 mm shoulder offset)",
        "",
        f"`python benchmarks/ik_near.py --poses {n}`: `analytic(arm)` = {ik!r} (the nearest ideal SRS arm's "
        "closed form, every answer polished on this arm; planner/ik/near.py).",
        "",
        f"- {n} random in-limit q, random in-limit q_ref: `nearest(fk(q), q_ref)` succeeded "
        f"{counts['success']}/{n}; pose ≤ 1e-12 by this arm's Pinocchio FK: {counts['pose']}/{n} "
        f"(worst {worst_err:.2e}); in limits: {counts['limits']}/{n}; no farther from q_ref than q "
        f"(+1e-9): {counts['no_farther']}/{n} (worst {worst_farther:.1e} rad farther)",
        f"- calls that ran the numeric IK (a fallback where no seed passed, or competing where the answer "
        f"was doubtful: near a singular configuration or the stretched elbow): "
        f"{fallbacks['numeric']}",
        f"- the seeds ({residual_a.size} poses): the ideal arm's nearest misses the pose on this arm by "
        f"{np.median(residual_a):.2e} median, {residual_a.max():.2e} at most (position m / rotation entry); "
        f"Newton alone ({motion_a.size} converged to 1e-12) moves it by {np.median(motion_a):.2e} rad "
        f"median, {np.percentile(motion_a, 99):.2e} at the 99th percentile, {motion_a.max():.2e} at most "
        "(largest joint change)",
    ]
    if failures:
        lines += ["- failures:"] + [f"  - {f}" for f in failures[:10]]
    lines += [
        "",
        "| call (same poses, same run, order alternating) | median [µs] | succeeded | nearest no farther |",
        "| --- | ---: | ---: | ---: |",
        f"| NearIK.nearest (analytic(arm)) | {med:.0f} | {counts['success']}/{n} | |",
        "| solve_numeric(closed_form=False) (what the arm had) | "
        f"{1e6 * float(np.median(num['times'])):.0f} | {num['success']}/{n} | "
        f"{num['no_farther']}/{num['success']} |",
    ]
    if ik_lm is not None:
        lines.append(
            f"| ik_LM, roboticstoolbox {rtb_version} (seed q_ref, ‖e‖ < 1e-5) | "
            f"{1e6 * float(np.median(lm['times'])):.0f} | {lm['success']}/{n} | "
            f"{lm['no_farther']}/{lm['success']} |"
        )
    else:
        lines.append("| ik_LM | not run (roboticstoolbox is not installed) | | |")
    lines += [
        "",
        f"Ratios of medians: NearIK / numeric {med / (1e6 * float(np.median(num['times']))):.2f}"
        + (f", NearIK / ik_LM {med / (1e6 * float(np.median(lm['times']))):.2f}" if ik_lm is not None else "")
        + ". The numeric IK and ik_LM return a solution near their seed q_ref (a local answer), "
        "NearIK the polished nearest of the ideal arm's global one. Where their answer was closer to "
        "q_ref it was polished onto the pose (Newton on this arm to 1e-12) and compared again: still "
        f"closer, i.e. a solution NearIK's seeds missed, on {num.get('missed', 0)} poses (numeric IK, by "
        f"at most {num.get('ahead', 0.0):.1e} rad) and {lm.get('missed', 0)} (ik_LM, at most "
        f"{lm.get('ahead', 0.0):.1e} rad); the other closer answers owed it to their pose tolerance "
        "(near singular configurations a tolerance lets joints move far: docs/closed_forms.md). "
        "NearIK's nearest is not proved global.",
        "",
        f"Machine: 2 cores, shared with other jobs; load average {load0[0]:.2f} before, "
        f"{load1[0]:.2f} after.",
        "",
    ]
    with open(args.out, "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
