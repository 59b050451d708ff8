"""solve_numeric against roboticstoolbox's ``ik_LM`` on the TRAC-IK protocol.

Per arm: N poses T_i = FK(q_i) of uniform random in-limit q_i, one uniform random in-limit
seed s_i per pose; every solver gets (T_i, s_i) in the same run, the order of the solvers
rotated from pose to pose (the machine is shared: alternating spreads its noise evenly).
Success: position error ≤ 1e-5 m and rotation angle ≤ 1e-5 rad (checked here by
Pinocchio's FK, not by the solver) and lower ≤ q ≤ upper.

Solvers:
* ``numeric`` — ``planner.ik.solve_numeric(arm, T, s, tol=1e-5, nearest=False,
  closed_form=False)``: the numeric solver, any solution,
* ``numeric nearest`` — the same with ``nearest=True`` (the default: a KKT point of
  min ‖q − s‖ on the solutions),
* ``default`` — ``solve_numeric(arm, T, s, tol=1e-5)``: what a user gets, the closed form's
  global nearest solution on an arm that has one (the Panda: ``PandaIK.nearest``), else
  the numeric nearest,
* ``ik_LM`` — roboticstoolbox's C++ Levenberg–Marquardt (method "chan", 30 iterations per
  search, 100 searches, joint_limits=True) on the ETS of the same URDF (visual and collision
  elements dropped, which the kinematics do not use) to the same tip link, with
  tol = 5e-11 on its E = ½‖e‖² (so ‖e‖ < 1e-5, the protocol's threshold).

Run it in a separate environment (roboticstoolbox is not a dependency of the toolkit)::

    python -m venv bench-venv
    bench-venv/bin/pip install -e . roboticstoolbox-python example-robot-data
    bench-venv/bin/python benchmarks/ik_numeric.py --poses 10000
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import re
import tempfile
import time

import numpy as np
import pinocchio as pin

import planner as pl

ARMS = {
    "Panda": ("example-robot-data", "panda_description/urdf/panda.urdf", "panda_hand"),
    "iiwa 14": ("rtb-data", "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf", "tool0"),
    "UR5": ("example-robot-data", "ur_description/urdf/ur5_robot.urdf", "tool0"),
}
TOL = 1e-5


def urdf_path(package: str, relative: str) -> str:
    dist = importlib.metadata.distribution(package)
    prefix = "cmeel.prefix/share/example-robot-data/robots" if package == "example-robot-data" else "rtbdata"
    return os.fspath(dist.locate_file(f"{prefix}/{relative}"))


def rtb_ets(path: str, tip: str):
    """The ETS of ``roboticstoolbox`` from the URDF root to ``tip`` (meshes dropped)."""
    import roboticstoolbox as rtb

    with open(path, encoding="utf-8") as fh:
        text = re.sub(r"<(visual|collision)\b.*?</\1>", "", fh.read(), flags=re.S)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as tmp:
        tmp.write(text)
    try:
        robot = rtb.Robot.URDF(tmp.name)
    finally:
        os.unlink(tmp.name)
    return robot.ets(end=tip)


def reached(arm, q, T) -> bool:
    """The protocol's success test, by Pinocchio's FK."""
    if q is None or not arm.within_limits(q):
        return False
    F = arm.fk(q)
    return bool(
        np.linalg.norm(F[:3, 3] - T[:3, 3]) <= TOL
        and np.linalg.norm(pin.log3(T[:3, :3] @ F[:3, :3].T)) <= TOL
    )


def run_arm(label: str, n_poses: int, seed: int) -> dict:
    package, relative, tip = ARMS[label]
    path = urdf_path(package, relative)
    arm = pl.robots.from_urdf(path, tip=tip)
    ets = rtb_ets(path, tip)
    rng = np.random.default_rng(seed)
    # both kinematic models agree before anything is timed
    Q = rng.uniform(arm.lower, arm.upper, (200, arm.n))
    fk_gap = max(float(np.abs(ets.fkine(q).A - arm.fk(q)).max()) for q in Q)
    assert fk_gap < 1e-9, f"{label}: roboticstoolbox and planner FK differ by {fk_gap:.3g}"
    assert np.allclose(ets.qlim, [arm.lower, arm.upper]), f"{label}: joint limits differ"

    def numeric(T, s):
        try:
            return pl.ik.solve_numeric(arm, T, s, tol=TOL, nearest=False, closed_form=False)
        except pl.errors.PlannerError:
            return None

    def numeric_nearest(T, s):
        try:
            return pl.ik.solve_numeric(arm, T, s, tol=TOL, closed_form=False)
        except pl.errors.PlannerError:
            return None

    def default(T, s):
        try:
            return pl.ik.solve_numeric(arm, T, s, tol=TOL)
        except pl.errors.PlannerError:
            return None

    def ik_lm(T, s):
        sol = ets.ik_LM(T, q0=s, tol=0.5 * TOL * TOL)
        return sol.q if sol.success else None

    solvers = {"numeric": numeric, "numeric nearest": numeric_nearest, "default": default, "ik_LM": ik_lm}
    poses = rng.uniform(arm.lower, arm.upper, (n_poses, arm.n))
    seeds = rng.uniform(arm.lower, arm.upper, (n_poses, arm.n))
    for f in solvers.values():  # warm-up (compilation, caches)
        f(arm.fk(poses[0]), seeds[0])
    times = {name: np.empty(n_poses) for name in solvers}
    ok = {name: np.zeros(n_poses, dtype=bool) for name in solvers}
    dist = {name: np.full(n_poses, np.nan) for name in solvers}
    names = list(solvers)
    for i in range(n_poses):
        T = arm.fk(poses[i])
        for k in range(len(names)):
            name = names[(i + k) % len(names)]
            t0 = time.perf_counter()
            q = solvers[name](T, seeds[i])
            times[name][i] = time.perf_counter() - t0
            ok[name][i] = reached(arm, q, T)
            if ok[name][i]:
                dist[name][i] = np.linalg.norm(q - seeds[i])
    return {"label": label, "n": n_poses, "fk_gap": fk_gap, "times": times, "ok": ok, "dist": dist}


def report(results: list[dict]) -> str:
    lines = [
        "| arm | solver | success | median [ms] | p90 [ms] | median / ik_LM's | median ‖q − seed‖ [rad] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        ref = np.median(r["times"]["ik_LM"])
        for name, t in r["times"].items():
            ok = r["ok"][name]
            lines.append(
                f"| {r['label']} | {name} | {ok.sum()}/{r['n']} ({100 * ok.mean():.2f} %) "
                f"| {1e3 * np.median(t):.3f} | {1e3 * np.percentile(t, 90):.3f} | {np.median(t) / ref:.2f} "
                f"| {np.nanmedian(r['dist'][name]):.3f} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=10000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--arms", nargs="*", default=list(ARMS))
    args = parser.parse_args()
    import roboticstoolbox as rtb

    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, "
        f"numpy {np.__version__}, pinocchio {pin.__version__}, roboticstoolbox {rtb.__version__}, "
        f"load average {os.getloadavg()[0]:.1f} at start"
    )
    results = [run_arm(label, args.poses, args.seed) for label in args.arms]
    print(
        f"load average {os.getloadavg()[0]:.1f} at end; FK gaps "
        + ", ".join(f"{r['label']} {r['fk_gap']:.1e}" for r in results)
    )
    print(report(results))


if __name__ == "__main__":
    main()
