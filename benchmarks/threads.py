"""One BLAS thread against the runtime's default, on the toolkit's own calls.

    python benchmarks/threads.py [--rounds 6] [--repeat 20] [--out benchmarks/threads.md]

``planner`` and the test suite take one BLAS thread unless the user set a count
(:mod:`planner._threads`). This measures why. The runtimes read the count once, when NumPy
loads them, and switching it inside a process leaves the other thread spinning, so each
measurement is a fresh Python process: ``--rounds`` pairs, alternating, one with
``OPENBLAS_NUM_THREADS=1`` (and the other variables) and one with none of them set (the
runtime's default, one thread per core). Each process runs every call ``--repeat`` times and
reports its wall-clock and CPU (``time.process_time``: all threads' time) medians; the report
gives the median over the processes and the ratio of the default's wall time to one thread's.

The calls: three dense kernels at the toolkit's sizes (``scipy.linalg.expm`` of a 3×3 matrix,
as the tests' rotation matrices; the Cholesky factor of a 300×300 matrix, as a banded Newton
system; a 7×7 SVD, as an IK step), then whole calls: ``solve_numeric`` on the ARMAR arm, the
joint-cost and the hand-cost ``min_jerk`` (IPOPT) of the trajopt benchmark's reach. Last, the
wall time of one test file that uses ``expm`` (tests/test_robots.py), run by pytest in each
setting (its conftest sets nothing when a variable is already set, so the variables are passed
explicitly: ``=1`` against ``=`` the core count).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_info

import planner as pl
from planner._threads import THREAD_VARIABLES
from planner.ik import solve_numeric
from planner.trajopt import min_jerk

Q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
DX = np.array([0.08, -0.05, 0.06])


def calls():
    """Return (name, zero-argument function) pairs, each run many times."""
    rng = np.random.default_rng(0)
    A3 = rng.standard_normal((3, 3))
    M = rng.standard_normal((300, 300))
    S = M @ M.T + 300 * np.eye(300)
    B7 = rng.standard_normal((7, 7))
    arm = pl.robots.armar7()
    target = arm.fk(Q0)[:3, 3] + DX
    q_goal = solve_numeric(arm, target, Q0)
    T = arm.fk(q_goal)
    min_jerk(arm, Q0, target=target, duration=1.0, knots=50, cost="hand")  # builds and caches the NLP
    return [
        ("scipy.linalg.expm, 3×3", lambda: scipy.linalg.expm(A3)),
        ("numpy.linalg.cholesky, 300×300", lambda: np.linalg.cholesky(S)),
        ("numpy.linalg.svd, 7×7", lambda: np.linalg.svd(B7)),
        ("solve_numeric, ARMAR pose", lambda: solve_numeric(arm, T, Q0)),
        (
            "min_jerk cost='joint', 50 knots",
            lambda: min_jerk(arm, Q0, q_goal=q_goal, duration=1.0, knots=50, cost="joint"),
        ),
        (
            "min_jerk cost='hand' (IPOPT), 50 knots",
            lambda: min_jerk(arm, Q0, target=target, duration=1.0, knots=50, cost="hand"),
        ),
    ]


def child(repeat: int) -> None:
    """Print {call: [median wall s, median CPU s]} as JSON, each call run ``repeat`` times."""
    out = {}
    for name, fn in calls():
        fn()
        times = []
        for _ in range(repeat):
            w, c = time.perf_counter(), time.process_time()
            fn()
            times.append((time.perf_counter() - w, time.process_time() - c))
        out[name] = [float(x) for x in np.median(np.array(times), axis=0)]
    print(json.dumps(out))


def run_child(env: dict[str, str], repeat: int) -> dict[str, list[float]]:
    command = [sys.executable, os.path.abspath(__file__), "--child", "--repeat", str(repeat)]
    done = subprocess.run(command, capture_output=True, text=True, env=env, check=True)
    return json.loads(done.stdout.splitlines()[-1])


def run_pytest(env: dict[str, str]) -> float:
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    start = time.perf_counter()
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_robots.py"]
    subprocess.run(command, capture_output=True, env=env, check=True, cwd=root)
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "threads.md"))
    args = ap.parse_args()
    if args.child:
        child(args.repeat)
        return
    cores = os.cpu_count() or 1
    default_env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    one_env = default_env | dict.fromkeys(THREAD_VARIABLES, "1")
    settings = {"one": one_env, "default": default_env}
    load = os.getloadavg()[0]
    runs: dict[str, list[dict[str, list[float]]]] = {"one": [], "default": []}
    tests: dict[str, list[float]] = {"one": [], "default": []}
    for _ in range(args.rounds):
        for key, env in settings.items():
            runs[key].append(run_child(env, args.repeat))
    for _ in range(max(2, args.rounds // 2)):
        tests["one"].append(run_pytest(one_env))
        tests["default"].append(run_pytest(default_env | dict.fromkeys(THREAD_VARIABLES, str(cores))))
    rows = []
    for name in runs["one"][0]:
        (w1, c1), (wd, cd) = (np.median([r[name] for r in runs[k]], axis=0) for k in ("one", "default"))
        rows.append(
            f"| {name} | {w1 * 1e3:.3f} | {wd * 1e3:.3f} | {wd / w1:.1f} | {c1 * 1e3:.3f} | {cd * 1e3:.3f} |"
        )
    t1, td = (float(np.median(tests[k])) for k in ("one", "default"))
    blas = ", ".join(
        f"{i['internal_api']} {i['version']}" for i in threadpool_info() if i["user_api"] == "blas"
    )
    text = "\n".join(
        [
            "# One BLAS thread against the runtime's default",
            "",
            f"`python benchmarks/threads.py --rounds {args.rounds} --repeat {args.repeat}`: {args.rounds} "
            f"processes in each setting, alternating; each runs every call {args.repeat} times; medians "
            f"over the processes of each process's median. BLAS: {blas}; NumPy {np.__version__}, "
            f"SciPy {scipy.__version__}. The default is {cores} threads (one per core).",
            "",
            "| call | wall, 1 thread [ms] | wall, default [ms] | ratio | CPU, 1 thread [ms] "
            "| CPU, default [ms] |",
            "| --- | ---: | ---: | ---: | ---: | ---: |",
            *rows,
            f"| pytest tests/test_robots.py (whole process) | {t1 * 1e3:.0f} | {td * 1e3:.0f} "
            f"| {td / t1:.1f} | | |",
            "",
            f"Machine: {cores} cores, shared with other jobs; load average {load:.1f} before, "
            f"{os.getloadavg()[0]:.1f} after. The ratio is the default's wall time over one thread's.",
            "",
        ]
    )
    with open(args.out, "w") as f:
        f.write(text)
    print(text)


if __name__ == "__main__":
    main()
