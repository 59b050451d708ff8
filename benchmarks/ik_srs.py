"""SrsIK on the KUKA iiwa 14 (nominal SRS geometry): the issue-14 checks and timings.

    python benchmarks/ik_srs.py [--poses 10000] [--scans 100] [--out benchmarks/ik_srs.md]

For random in-limit q (seeded) and random in-limit q_ref: nearest(fk(q), q_ref) must
succeed, reproduce the pose (Pinocchio FK) to 1e-9, stay in the limits and be no farther
from q_ref than q. The intervals of ``--scans`` poses are checked against 100,001 ψ per
branch. Timings: median wall time per call (time.perf_counter), the machine's load
average noted. The rtb-data URDF puts axes 2-3 0.436 mm off axis 1 (not exactly SRS);
the nominal model removes that offset (KUKA's d-parameters 0.36, 0.42, 0.40, 0.126).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import re
import tempfile
import time
import warnings

import numpy as np

import planner as pl
from planner.ik.srs import SrsIK

IIWA = "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
OFFSETS = (('xyz="-0.00043624 0 0.36"', 'xyz="0 0 0.36"'), ('xyz="0.00043624 0 0.42"', 'xyz="0 0 0.42"'))
LM_TOL = 1e-5  # ik_LM: success when ‖e‖ < this (the TRAC-IK protocol of benchmarks/ik_numeric.py)


def nominal_iiwa14_urdf() -> str:
    """Path of the rtb-data iiwa 14 URDF with the shoulder offset removed (a temporary file)."""
    dist = importlib.metadata.distribution("rtb-data")
    text = open(os.fspath(dist.locate_file(f"rtbdata/{IIWA}"))).read()
    for old, new in OFFSETS:
        text = text.replace(old, new)
    path = os.path.join(tempfile.mkdtemp(), "iiwa14_nominal.urdf")
    with open(path, "w") as f:
        f.write(text)
    return path


def nominal_iiwa14():
    return pl.robots.from_urdf(nominal_iiwa14_urdf(), tip="tool0")


def rtb_solver(path: str, arm):
    """The ik_LM of ``roboticstoolbox`` on the ETS of the same URDF (meshes dropped).

    It is checked to have the same FK; None when roboticstoolbox is not installed (it is not a
    dependency).
    """
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return None, ""
    with open(path, encoding="utf-8") as fh:
        text = re.sub(r"<(visual|collision)\b.*?</\1>", "", fh.read(), flags=re.S)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as tmp:
        tmp.write(text)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # Robot.URDF
            ets = rtb.Robot.URDF(tmp.name).ets(end="tool0")
    finally:
        os.unlink(tmp.name)
    Q = np.random.default_rng(0).uniform(arm.lower, arm.upper, (100, 7))
    gap = max(float(np.abs(ets.fkine(q).A - arm.fk(q)).max()) for q in Q)
    assert gap < 1e-9, f"roboticstoolbox and planner FK differ by {gap:.3g}"

    def ik_lm(T, seed):
        """ik_LM's answer when it reports success and Pinocchio's FK and the limits agree."""
        sol = ets.ik_LM(T, q0=seed, tol=0.5 * LM_TOL * LM_TOL)
        if not sol.success or not arm.within_limits(sol.q):
            return None
        F = arm.fk(sol.q)
        ok = np.linalg.norm(F[:3, 3] - T[:3, 3]) <= LM_TOL and np.abs(F[:3, :3] - T[:3, :3]).max() <= LM_TOL
        return sol.q if ok else None

    return ik_lm, rtb.__version__


def median_us(fn, args_list) -> float:
    times = []
    for args in args_list:
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=10000)
    ap.add_argument("--scans", type=int, default=100)
    ap.add_argument("--reference", type=int, default=300, help="poses where C nearest is compared with NumPy")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "ik_srs.md"))
    args = ap.parse_args()
    path = nominal_iiwa14_urdf()
    arm = pl.robots.from_urdf(path, tip="tool0")
    ik = SrsIK(arm)
    compiled = ik._native is not None
    ik_lm, rtb_version = rtb_solver(path, arm)
    rng = np.random.default_rng(2024)
    n = args.poses
    Q = rng.uniform(arm.lower, arm.upper, size=(n, 7))
    R = rng.uniform(arm.lower, arm.upper, size=(n, 7))
    load0 = os.getloadavg()
    counts = dict(success=0, pose=0, limits=0, no_farther=0)
    lm = dict(success=0, times=[], no_farther=0)
    worst_err, times = 0.0, []
    ik.nearest(arm.fk(Q[0]), R[0])  # warm-up (the compiled library is loaded)
    if ik_lm is not None:
        ik_lm(arm.fk(Q[0]), R[0])
    for i, (q, q_ref) in enumerate(zip(Q, R, strict=True)):
        T = arm.fk(q)
        if ik_lm is not None and i % 2:  # alternate which solver goes first
            lm_q = time_lm(ik_lm, T, q_ref, lm)
        t0 = time.perf_counter()
        try:
            qn = ik.nearest(T, q_ref)
        except pl.errors.PlannerError:
            times.append(time.perf_counter() - t0)
            continue
        times.append(time.perf_counter() - t0)
        if ik_lm is not None and not i % 2:
            lm_q = time_lm(ik_lm, T, q_ref, lm)
        if ik_lm is not None and lm_q is not None:
            ahead = np.linalg.norm(qn - q_ref) - np.linalg.norm(lm_q - q_ref)  # > 0: ik_LM is closer
            lm["no_farther"] += ahead <= 1e-9
            lm["ahead"] = max(lm.get("ahead", 0.0), float(ahead))
        counts["success"] += 1
        F = arm.fk(qn)
        err = max(np.linalg.norm(F[:3, 3] - T[:3, 3]), np.abs(F[:3, :3] - T[:3, :3]).max())
        worst_err = max(worst_err, float(err))
        counts["pose"] += err <= 1e-9
        counts["limits"] += bool(np.all(qn >= arm.lower) and np.all(qn <= arm.upper))
        counts["no_farther"] += np.linalg.norm(qn - q_ref) <= np.linalg.norm(q - q_ref) + 1e-9
    t_nearest = 1e6 * float(np.median(times))
    m = min(500, n)
    sub = [(arm.fk(q), float(p)) for q, p in zip(Q[:m], rng.uniform(-np.pi, np.pi, m), strict=True)]
    t_solve = median_us(ik.solve, sub)
    t_same = median_us(ik.solve, [(sub[0][0], p) for _, p in sub])
    t_int = median_us(ik.intervals, [(T,) for T, _ in sub])
    Ts = np.array([T for T, _ in sub])
    t0 = time.perf_counter()
    ik.solve_batch(Ts, np.array([p for _, p in sub]))
    t_batch = 1e6 * (time.perf_counter() - t0) / len(sub)
    # the compiled nearest against the NumPy reference
    py = SrsIK(arm)
    py._native = None
    k = min(args.reference, n)
    gaps = [
        abs(np.linalg.norm(ik.nearest(arm.fk(q), r) - r) - np.linalg.norm(py.nearest(arm.fk(q), r) - r))
        for q, r in zip(Q[:k], R[:k], strict=True)
    ]
    t_py = median_us(py.nearest, [(arm.fk(q), r) for q, r in zip(Q[:50], R[:50], strict=True)])
    # intervals against a dense scan of ψ
    psi = np.linspace(-np.pi, np.pi, 100001)
    mismatch = 0
    for q in Q[: args.scans]:
        T = arm.fk(q)
        qs = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0]
        feas = np.all((qs >= ik.lower) & (qs <= ik.upper), axis=-1)
        for b, ivs in enumerate(ik.branch_intervals(T)):
            inside = np.zeros(psi.size, dtype=bool)
            near = np.zeros(psi.size, dtype=bool)
            for lo, hi in ivs:
                inside |= (psi >= lo) & (psi <= hi)
                near |= (np.abs(psi - lo) < 1e-6) | (np.abs(psi - hi) < 1e-6)
            mismatch += int((inside[~near] != feas[~near, b]).sum())
    load1 = os.getloadavg()
    path_note = "compiled C (planner/ik/srs/srs_search.c)" if compiled else "NumPy (no compiled library)"
    lines = [
        "# SrsIK on the KUKA iiwa 14 (nominal SRS geometry)",
        "",
        f"`python benchmarks/ik_srs.py --poses {n}` ({path_note}). The rtb-data URDF's",
        "0.436 mm shoulder offset is removed (it is not exactly SRS; `analytic()` gives it NearIK, "
        "benchmarks/ik_near.md).",
        "",
        f"- {n} random in-limit q, random in-limit q_ref: `nearest(fk(q), q_ref)` succeeded "
        f"{counts['success']}/{n}; pose ≤ 1e-9: {counts['pose']}/{n} (worst {worst_err:.2e}); "
        f"in limits: {counts['limits']}/{n}; no farther than q: {counts['no_farther']}/{n}",
        f"- intervals vs a dense scan (100,001 ψ × 8 branches, {args.scans} poses; points within "
        f"1e-6 rad of an end excluded): {mismatch} mismatching samples",
        f"- compiled nearest vs the NumPy reference on {k} of the poses: largest difference of "
        f"‖q − q_ref‖ {max(gaps):.1e}",
        "",
        "| call | median [µs] | target [µs] |",
        "| --- | ---: | ---: |",
        f"| nearest | {t_nearest:.0f} | 300 |",
        f"| solve (a new pose each call) | {t_solve:.1f} | 15 |",
        f"| solve (the same pose, coefficients reused) | {t_same:.1f} | |",
        f"| intervals | {t_int:.1f} | |",
        f"| solve_batch (per pose, {m} poses) | {t_batch:.1f} | |",
        f"| nearest, NumPy reference (50 poses) | {t_py:.0f} | |",
    ]
    if ik_lm is not None:
        lines += [
            f"| ik_LM (seed q_ref, ‖e‖ < 1e-5) | {1e6 * float(np.median(lm['times'])):.0f} | |",
            "",
            f"ik_LM (roboticstoolbox {rtb_version}, same poses, same run, order alternating) returns one "
            f"solution near its seed, not the nearest of all: it succeeded {lm['success']}/{n} "
            f"(Pinocchio FK within 1e-5, within the limits); nearest was no farther from q_ref than "
            f"ik_LM's answer on {lm['no_farther']}/{lm['success']} of those (ik_LM at most "
            f"{lm.get('ahead', 0.0):.1e} rad closer on the others: its answers miss the pose by up to 1e-5).",
        ]
    else:
        lines += ["", "ik_LM not run (roboticstoolbox is not installed in this environment)."]
    lines += [
        "",
        f"Machine: 2 cores, shared with other jobs; load average {load0[0]:.2f} before, "
        f"{load1[0]:.2f} after.",
        "",
    ]
    with open(args.out, "w") as f:
        f.write("\n".join(lines))
    print("\n".join(lines))


def time_lm(ik_lm, T, seed, acc):
    """ik_LM on (T, seed), timed into acc; its answer (None when it failed)."""
    t0 = time.perf_counter()
    q = ik_lm(T, seed)
    acc["times"].append(time.perf_counter() - t0)
    acc["success"] += q is not None
    return q


if __name__ == "__main__":
    main()
