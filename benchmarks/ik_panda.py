"""Benchmark of planner.ik.panda.PandaIK on example-robot-data's panda.urdf, every tip.

Per tip (``panda_link8``, ``panda_hand``, ``panda_hand_tcp``), N random in-limit q and
independent random in-limit q_ref (seeded):

* ``nearest(fk(q), q_ref)`` must succeed, reproduce the pose (Pinocchio FK, ``arm.fk``) to
  1e-9 (position [m] and every rotation entry), stay within the limits, and be no farther
  from q_ref than q (+1e-9); timed with the random q_ref and with a near one
  (q + N(0, 0.05²) per joint, clipped), wall-clock and thread CPU time;
* ``solve(fk(q), q[6])`` must contain q (to 1e-8) and every row must reproduce the pose;
* the intervals of a subset are checked against a dense scan of q7 (every solution of the
  scan checked by forward kinematics in ``solve_batch``): a scan point whose feasibility
  disagrees with the intervals and is farther than 1e-9 rad from every interval end counts;
* on a smaller subset the compiled search is compared with the NumPy reference
  (``PandaIK.reference()``): per-branch interval ends and nearest distances;
* when roboticstoolbox-python is importable (run this script with the separate benchmark
  venv, e.g. ``bench-venv/bin/python``), its ``ik_LM`` (C++ Levenberg–Marquardt, joint
  limits on, seeded at q_ref) solves the same poses: one IK solution per pose, not the
  nearest of all solutions, on an ETS built from the same joint placements.

* with ``--interleaved N``: the three tips' ``nearest`` (random q_ref) and ``ik_LM`` timed in
  turn, N poses each (their own per tip: the same flange pose twice in a row would find the
  branch predictor trained on it), so that a drift of the machine's load reads as no tip's
  cost (thread CPU time);

* with ``--calls N``: only N ``nearest`` calls (panda_link8, random q_ref, the seed's poses),
  nothing timed or printed: run under ``valgrind --tool=callgrind`` and divide ``ffi_call``'s
  inclusive instruction count by N for the instructions per call (no load dependence);

* with ``--singular N``: on example-robot-data's URDF, the same text with pybullet's rounded
  constants (π/2 written 1.57079632679, long decimals to 11 places) and that with q4's upper
  limit 0, N seeds per singular family (q2 = 0, q4 at the stretched elbow, q4 = 0 where joint
  5's axis passes through the shoulder, q6 = 0; the singular joint at its value or within
  1e-12 … 1e-6 of it, the others uniform 1 % inside their limits): failures of solve (an
  error), intervals (the seed's q7 left out) and nearest (an error or farther than the seed).

Timings are medians of single calls (perf_counter and thread_time; the machine is shared:
its load average is printed).

    python benchmarks/ik_panda.py [--poses N] [--dense N] [--dense-points N] [--reference N]
                                  [--singular N] [--interleaved N] [--calls N]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import re
import tempfile
import time
from pathlib import Path

import numpy as np

import planner as pl
from planner.ik.panda import PandaIK
from planner.ik.panda.closed_form import constants

TIPS = ("panda_link8", "panda_hand", "panda_hand_tcp")


def _urdf() -> str:
    dist = importlib.metadata.distribution("example-robot-data")
    rel = "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
    return os.fspath(dist.locate_file(rel))


def _pose_error(arm, q, T) -> float:
    F = arm.fk(q)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def _dense_check(ik, T, n: int) -> int:
    """Dense-scan points whose per-branch feasibility disagrees with the intervals (> 1e-9 from an end)."""
    t = np.linspace(ik.lower[6], ik.upper[6], n)
    per = [ik.intervals(T, branch=b) for b in range(8)]
    bad = 0
    for k in range(0, n, 20000):
        tk = t[k : k + 20000]
        _, ok = ik.solve_batch(np.broadcast_to(T, (tk.size, 4, 4)), tk)
        for b in range(8):
            inside = np.zeros(tk.size, dtype=bool)
            for lo, hi in per[b]:
                inside |= (tk >= lo) & (tk <= hi)
            off = np.flatnonzero(inside != ok[:, b])
            if off.size:
                ends = np.array([x for iv in per[b] for x in iv] or [np.inf])
                bad += int((np.min(np.abs(tk[off, None] - ends[None]), axis=1) > 1e-9).sum())
    return bad


def _reference_check(ik, ref, T, q_ref) -> tuple[float, float]:
    """(largest per-branch interval-end difference [rad], nearest distance difference) C vs NumPy."""
    worst = 0.0
    per_ref = ref.scan(T).branch_intervals  # the NumPy scan (what ref.intervals reads)
    for b in range(8):
        c, r = ik.intervals(T, branch=b), per_ref[b]
        if len(c) != len(r):
            return np.inf, np.inf
        if c:
            worst = max(worst, float(np.abs(np.array(c) - np.array(r)).max()))
    d = abs(np.linalg.norm(ik.nearest(T, q_ref) - q_ref) - np.linalg.norm(ref.nearest(T, q_ref) - q_ref))
    return worst, float(d)


def _rtb_solver(arm):
    """ik_LM of roboticstoolbox-python on an ETS of the arm's joint placements, or None."""
    try:
        from roboticstoolbox import ET, ETS
    except ImportError:
        return None
    ets = ETS()
    for j, joint in enumerate(arm.joints):
        ets *= ET.SE3(np.asarray(joint.placement))
        ets *= ET.Rz(qlim=np.array([arm.lower[j], arm.upper[j]]))
    ets *= ET.SE3(np.asarray(arm.tip_placement))
    q = np.random.default_rng(0).uniform(arm.lower, arm.upper)
    gap = float(np.abs(ets.fkine(q).A - arm.fk(q)).max())

    def solve(T, q0):
        sol = ets.ik_LM(T, q0=q0, ilimit=30, slimit=100, tol=1e-12, joint_limits=True)
        return np.asarray(sol.q, dtype=float), bool(sol.success)

    return solve, gap


def _median_us(times) -> float:
    return 1e6 * float(np.median(times)) if len(times) else float("nan")


def run_tip(tip: str, args) -> dict:
    arm = pl.robots.from_urdf(_urdf(), tip=tip)
    ik = PandaIK(arm)
    rng = np.random.default_rng(args.seed)
    Q = rng.uniform(arm.lower, arm.upper, (args.poses, 7))
    R = rng.uniform(arm.lower, arm.upper, (args.poses, 7))
    Ts = arm.fk_batch(Q)
    load0 = os.getloadavg()
    fails = {"error": 0, "pose": 0, "limits": 0, "farther": 0}
    t_near, c_near, t_solve, t_iv = [], [], [], []
    solve_bad = 0
    for q, r, T in zip(Q, R, Ts, strict=True):
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            s = ik.nearest(T, r)
        except pl.PlannerError:
            fails["error"] += 1
            continue
        c_near.append(time.thread_time() - c0)
        t_near.append(time.perf_counter() - t0)
        fails["pose"] += _pose_error(arm, s, T) > 1e-9
        fails["limits"] += bool(np.any(s < arm.lower) or np.any(s > arm.upper))
        fails["farther"] += np.linalg.norm(s - r) > np.linalg.norm(q - r) + 1e-9
    near = np.clip(Q + rng.normal(0.0, 0.05, Q.shape), arm.lower, arm.upper)
    t_close, near_bad = [], 0
    for q, r, T in zip(Q[: args.timing], near[: args.timing], Ts[: args.timing], strict=True):
        t0 = time.perf_counter()
        s = ik.nearest(T, r)
        t_close.append(time.perf_counter() - t0)
        near_bad += np.linalg.norm(s - r) > np.linalg.norm(q - r) + 1e-9 or _pose_error(arm, s, T) > 1e-9
    for q, T in zip(Q[: args.timing], Ts[: args.timing], strict=True):
        t0 = time.perf_counter()
        rows = ik.solve(T, q[6])
        t_solve.append(time.perf_counter() - t0)
        contains = len(rows) and np.min(np.abs(rows - q).max(axis=1)) <= 1e-8
        solve_bad += not (contains and all(_pose_error(arm, x, T) <= 1e-9 for x in rows))
        t0 = time.perf_counter()
        ik.intervals(T)
        t_iv.append(time.perf_counter() - t0)
    dense_bad = sum(_dense_check(ik, T, args.dense_points) for T in Ts[: args.dense])
    ref = ik.reference()
    ref_iv, ref_d = 0.0, 0.0
    for T, r in zip(Ts[: args.reference], R[: args.reference], strict=True):
        a, b = _reference_check(ik, ref, T, r)
        ref_iv, ref_d = max(ref_iv, a), max(ref_d, b)
    out = {
        "tip": tip,
        "compiled": ik.compiled,
        "n": args.poses,
        "ok": args.poses - sum(fails.values()),
        "fails": fails,
        "nearest_us": _median_us(t_near),
        "nearest_cpu_us": _median_us(c_near),
        "near_us": _median_us(t_close),
        "near_bad": int(near_bad),
        "solve_us": _median_us(t_solve),
        "intervals_us": _median_us(t_iv),
        "solve_bad": solve_bad,
        "dense_bad": dense_bad,
        "ref_iv": ref_iv,
        "ref_d": ref_d,
        "load": (load0, os.getloadavg()),
    }
    lm = _rtb_solver(arm)
    if lm is not None:
        solve, gap = lm
        t_lm, good, not_farther = [], 0, 0
        for q, r, T in zip(Q, R, Ts, strict=True):
            t0 = time.perf_counter()
            s, success = solve(T, r)
            t_lm.append(time.perf_counter() - t0)
            if (
                success
                and _pose_error(arm, s, T) <= 1e-9
                and np.all(s >= arm.lower)
                and np.all(s <= arm.upper)
            ):
                good += 1
                not_farther += np.linalg.norm(s - r) <= np.linalg.norm(q - r) + 1e-9
        out["lm"] = {"us": _median_us(t_lm), "good": good, "not_farther": int(not_farther), "fk_gap": gap}
    return out


def run_calls(n: int, seed: int) -> None:
    """N nearest calls (panda_link8, random q and q_ref) for an instruction count under callgrind."""
    arm = pl.robots.from_urdf(_urdf(), tip=TIPS[0])
    ik = PandaIK(arm)
    rng = np.random.default_rng(seed)
    Q = rng.uniform(arm.lower, arm.upper, (n, 7))
    R = rng.uniform(arm.lower, arm.upper, (n, 7))
    for T, r in zip(arm.fk_batch(Q), R, strict=True):
        ik.nearest(T, r)


def run_interleaved(n: int, seed: int) -> dict:
    """Median thread CPU time [µs] of nearest (random q_ref) and ik_LM per tip, timed in turn per pose."""
    arms = {tip: pl.robots.from_urdf(_urdf(), tip=tip) for tip in TIPS}
    iks = {tip: PandaIK(arm) for tip, arm in arms.items()}
    lms = {tip: _rtb_solver(arm) for tip, arm in arms.items()}
    rng = np.random.default_rng(seed)
    arm0 = arms[TIPS[0]]
    # poses of their own per tip: the tips' flange poses of one q are the same, so a second tip
    # on them would retrace the first's branches with the branch predictor trained (11-25 %
    # faster, benchmarks/ik_panda.md, run of branch pan7)
    Q = {tip: rng.uniform(arm0.lower, arm0.upper, (n, 7)) for tip in TIPS}
    R = {tip: rng.uniform(arm0.lower, arm0.upper, (n, 7)) for tip in TIPS}
    Ts = {tip: arm.fk_batch(Q[tip]) for tip, arm in arms.items()}
    near: dict[str, list[float]] = {tip: [] for tip in TIPS}
    lm: dict[str, list[float]] = {tip: [] for tip in TIPS}
    load0 = os.getloadavg()
    for i in range(n):
        for tip in TIPS:
            c0 = time.thread_time()
            iks[tip].nearest(Ts[tip][i], R[tip][i])
            near[tip].append(time.thread_time() - c0)
            solver = lms[tip]
            if solver is not None:
                c0 = time.thread_time()
                solver[0](Ts[tip][i], R[tip][i])
                lm[tip].append(time.thread_time() - c0)
    return {
        "nearest": {tip: _median_us(v) for tip, v in near.items()},
        "lm": {tip: _median_us(v) for tip, v in lm.items()},
        "load": (load0, os.getloadavg()),
    }


def _variants(folder: Path) -> dict[str, PandaIK]:
    """PandaIK on example-robot-data's Panda URDF and on its text as pybullet writes it (tip panda_link8)."""
    text = Path(_urdf()).read_text()
    rounded = re.sub(r"-?\d+\.\d{12,}", lambda m: f"{float(m.group()):.11f}", text)
    zero = 'lower="-3.0718" upper="0.0"'
    out = {}
    for name, body in (
        ("example-robot-data", text),
        ("rounded", rounded),
        ("rounded, q4 upper 0", rounded.replace('lower="-3.0718" upper="-0.0698"', zero)),
    ):
        path = folder / (re.sub(r"\W+", "_", name) + ".urdf")
        path.write_text(body)
        out[name] = PandaIK(pl.robots.from_urdf(str(path), tip="panda_link8"))
    return out


def _singular_family(ik, j: int, value: float, n: int, seed: int) -> dict:
    """Failures on n seeds with joint j at (or within 1e-12 … 1e-6 of) its singular value."""
    rng = np.random.default_rng(seed)
    fails = {"solve": 0, "intervals": 0, "nearest": 0}
    for _ in range(n):
        q = ik.lower + rng.uniform(0.01, 0.99, 7) * (ik.upper - ik.lower)
        off = 0.0 if rng.random() < 0.3 else rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-12, -6)
        q[j] = min(max(value + off, ik.lower[j]), ik.upper[j])
        r = rng.uniform(ik.lower, ik.upper)
        T = ik.arm.fk(q)
        try:
            ik.solve(T, q[6])
        except pl.PlannerError:
            fails["solve"] += 1
        ivs = ik.intervals(T)
        fails["intervals"] += not any(lo - 1e-9 <= q[6] <= hi + 1e-9 for lo, hi in ivs)
        try:
            s = ik.nearest(T, r)
            fails["nearest"] += float(np.sum((s - r) ** 2)) > float(np.sum((q - r) ** 2)) + 1e-9
        except pl.PlannerError:
            fails["nearest"] += 1
    return fails


def run_singular(n: int, seed: int) -> list[tuple[str, str, dict]]:
    """The singular families on each URDF variant: failure counts of solve, intervals, nearest."""
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name, ik in _variants(Path(folder)).items():
            families = {"q2 = 0": (1, 0.0), "q4 stretched": (3, constants(ik.params)[2]), "q6 = 0": (5, 0.0)}
            if ik.upper[3] >= 0.0:
                families = {"q4 = 0 (axis 5 through the shoulder)": (3, 0.0), **families}
            for fam, (j, value) in families.items():
                rows.append((name, fam, _singular_family(ik, j, value, n, seed)))
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=10_000, help="random poses per tip")
    parser.add_argument("--timing", type=int, default=2_000, help="poses timed for solve and intervals")
    parser.add_argument("--dense", type=int, default=200, help="poses whose intervals meet a dense scan")
    parser.add_argument("--dense-points", type=int, default=100_001, help="q7 values of the dense scan")
    parser.add_argument("--reference", type=int, default=50, help="poses compared with the NumPy reference")
    parser.add_argument("--singular", type=int, default=200, help="seeds per singular family and URDF")
    parser.add_argument("--interleaved", type=int, default=0, help="poses timed with the tips in turn")
    parser.add_argument("--calls", type=int, default=0, help="only this many nearest calls (for callgrind)")
    parser.add_argument("--seed", type=int, default=2026)
    args = parser.parse_args(argv)
    if args.calls:
        run_calls(args.calls, args.seed)
        return
    print(f"{os.cpu_count()} cores, shared; seed {args.seed}")
    for tip in TIPS:
        r = run_tip(tip, args)
        (l0, l1) = r["load"]
        fails = {k: int(v) for k, v in r["fails"].items()}
        print(
            f"{tip} (compiled: {r['compiled']}; load average {l0[0]:.2f} at start, {l1[0]:.2f} at end):\n"
            f"  nearest ok {r['ok']}/{r['n']} (failures {fails}); median nearest, random q_ref "
            f"{r['nearest_us']:.0f} us (thread CPU {r['nearest_cpu_us']:.0f} us), near q_ref "
            f"{r['near_us']:.0f} us ({r['near_bad']} farther than q or off the pose)\n"
            f"  solve at q[6] ({args.timing} poses): median {r['solve_us']:.1f} us, {r['solve_bad']} "
            f"without q or with a row off the pose; median intervals {r['intervals_us']:.0f} us\n"
            f"  intervals vs dense scan ({args.dense_points} q7 x 8 branches) on {args.dense} poses: "
            f"{r['dense_bad']} disagreeing points\n"
            f"  compiled vs NumPy reference on {args.reference} poses: interval ends differ by <= "
            f"{r['ref_iv']:.2e} rad, nearest distances by <= {r['ref_d']:.2e}"
        )
        if "lm" in r:
            lm = r["lm"]
            print(
                f"  rtb ik_LM (seeded at q_ref, one solution per pose; its FK differs from Pinocchio's by "
                f"{lm['fk_gap']:.1e}): median {lm['us']:.0f} us, {lm['good']}/{r['n']} within 1e-9 and the "
                f"limits, {lm['not_farther']} of those no farther from q_ref than q"
            )
        else:
            print("  rtb ik_LM: roboticstoolbox-python not importable in this interpreter")
    if args.interleaved:
        r = run_interleaved(args.interleaved, args.seed)
        (l0, l1) = r["load"]
        print(
            f"tips in turn on {args.interleaved} poses (thread CPU time, median; load average {l0[0]:.2f} "
            f"at start, {l1[0]:.2f} at end):"
        )
        for tip in TIPS:
            print(f"  {tip:15s} nearest {r['nearest'][tip]:.0f} us   rtb ik_LM {r['lm'][tip]:.0f} us")
    if args.singular:
        load0 = os.getloadavg()[0]
        print(f"singular families ({args.singular} seeds each; load average {load0:.2f}):")
        for name, fam, fails in run_singular(args.singular, args.seed):
            print(f"  {name:22s} {fam:38s} failures {fails}")


if __name__ == "__main__":
    main()
