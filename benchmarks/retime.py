"""Jerk-limited retiming (issue 22, item 2) against TOPP-RA alone and ruckig, on the FR3's limits.

    python benchmarks/retime.py [--paths 100] [--waypoints 5 10 20] [--out benchmarks/retime.md]
    python benchmarks/retime.py --against OTHER_TREE [--jerk 5000] [--paths 100]

With ``--against``, this tree's ``retime`` and another checkout's (run in a worker process
of its own, ``PYTHONPATH=OTHER_TREE``) are called alternately on each of the same paths,
the order swapped from path to path, each timed in its own process (CPU: time.thread_time);
printed: their CPU medians (max) with and without ``j_max``, and the durations' ratios.

Random 7-joint paths (seeded walks of N(0, 0.3 rad) steps through ``--waypoints`` points),
the FR3's limits: its rectangular velocity limits [2, 1, 1.5, 1.25, 3, 1.5, 3] rad/s,
10 rad/s² and 5,000 rad/s³ on every joint, a 1 kHz controller. For each path, in the same
run and order:

* **TOPP-RA alone**: ``retime(path, v_max, a_max)``, no jerk limit; its duration, and the
  jerk its stream has as the controller sees it (backward differences of the samples);
* **ruckig** (the free version, state to state): one time-optimal jerk-limited motion per
  segment between consecutive waypoints, at rest at each (phase-synchronized: along the
  straight segment), the durations summed. Its free version computes trajectories through
  intermediate waypoints only by sending the problem to its maker's cloud service (ruckig's
  documentation: intermediate waypoints need Ruckig Pro or the cloud API, the default of the
  PyPI build); this machine has no network beyond the package registries, so that mode is
  not run here;
* **ours**: ``retime(path, v_max, a_max, j_max=5000)``.

Durations are compared with TOPP-RA's (same path, same velocity and acceleration limits).
Each stream is run through a transcription of libfranka's joint-position rate limiter
(``franka::limitRate``, src/rate_limiting.cpp) with the same limits: the largest change it
makes to a command. Times: process CPU time and wall time per call (time.process_time,
time.perf_counter), medians; the machine's load average before and after.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from interleave import Other, machine, start

from planner.timing import retime
from planner.trajectory import Trajectory

FR3_V = np.array([2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0])
FR3_A = np.full(7, 10.0)
FR3_J = np.full(7, 5000.0)
DT = 1e-3


def controller_jerk(q: np.ndarray, dt: float) -> np.ndarray:
    """Backward third differences of the samples q (N, n), the robot at rest before: (N, n) [rad/s³]."""
    padded = np.vstack([q[:1]] * 3 + [q])
    return np.diff(padded, n=3, axis=0) / dt**3


def limiter_change(q: np.ndarray, dt: float) -> float:
    """Largest |q_limited − q| [rad] libfranka's joint-position rate limiter makes to the stream q."""
    v_max, a_max, j_max = FR3_V, FR3_A, FR3_J
    q_last, v_last, a_last = q[0].copy(), np.zeros(7), np.zeros(7)
    worst = 0.0
    for command in q:
        v = (command - q_last) / dt
        jerk = np.clip(((v - v_last) / dt - a_last) / dt, -j_max, j_max)
        a = a_last + jerk * dt
        a = np.minimum(a, np.minimum(j_max / a_max * (v_max - v_last), a_max))
        a = np.maximum(a, np.maximum(j_max / a_max * (-v_max - v_last), -a_max))
        v = v_last + a * dt
        limited = q_last + v * dt
        worst = max(worst, float(np.max(np.abs(limited - command))))
        q_last, v_last, a_last = limited, v, a
    return worst


def ruckig_segments(W: np.ndarray):
    """Sum of ruckig's rest-to-rest durations [s] over the segments of W, and the CPU and wall time [s]."""
    from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

    c0, t0 = time.process_time(), time.perf_counter()
    otg, traj, total = Ruckig(7), Trajectory(7), 0.0
    for a, b in zip(W[:-1], W[1:], strict=True):
        inp = InputParameter(7)
        inp.current_position, inp.target_position = list(a), list(b)
        inp.current_velocity = inp.current_acceleration = [0.0] * 7
        inp.target_velocity = inp.target_acceleration = [0.0] * 7
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(FR3_V), list(FR3_A), list(FR3_J)
        inp.synchronization = Synchronization.Phase
        result = otg.calculate(inp, traj)
        assert result in (Result.Working, Result.Finished), result
        total += traj.duration
    return total, time.process_time() - c0, time.perf_counter() - t0


def timed(f):
    c0, t0 = time.process_time(), time.perf_counter()
    value = f()
    return value, time.process_time() - c0, time.perf_counter() - t0


def run(paths: int, waypoints: int, seed: int):
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(paths):
        W = np.cumsum(rng.normal(scale=0.3, size=(waypoints, 7)), axis=0)
        topp, topp_cpu, topp_wall = timed(lambda W=W: retime(W, v_max=FR3_V, a_max=FR3_A))
        ours, ours_cpu, ours_wall = timed(lambda W=W: retime(W, v_max=FR3_V, a_max=FR3_A, j_max=FR3_J))
        ruck, ruck_cpu, ruck_wall = ruckig_segments(W)
        # the part of our time that is the Trajectory's own check of the cubic it is given
        _, check_cpu, _ = timed(
            lambda ours=ours: Trajectory(ours.t, ours.q, qd=ours.qd, qdd=ours.qdd, cubic=ours.cubic)
        )
        topp_dt = float(topp.t[1] - topp.t[0])
        rows.append(
            dict(
                topp=topp.duration,
                ours=ours.duration,
                ruckig=ruck,
                topp_jerk=float(np.max(np.abs(controller_jerk(topp.q, topp_dt)) / FR3_J)),
                ours_jerk=float(np.max(np.abs(controller_jerk(ours.q, DT)) / FR3_J)),
                topp_limiter=limiter_change(topp.q, topp_dt),
                ours_limiter=limiter_change(ours.q, DT),
                topp_cpu=topp_cpu,
                topp_wall=topp_wall,
                ours_cpu=ours_cpu,
                ours_wall=ours_wall,
                check_cpu=check_cpu,
                ruckig_cpu=ruck_cpu,
                ruckig_wall=ruck_wall,
                solves=ours.info["solves"],
                rounds=ours.info["rounds"],
            )
        )
    return {key: np.array([r[key] for r in rows]) for key in rows[0]}


def walks(paths: int, waypoints: int, seed: int) -> list[np.ndarray]:
    """The benchmark's random walks: ``paths`` of ``waypoints`` 7-joint waypoints, N(0, 0.3 rad) steps."""
    rng = np.random.default_rng(seed)
    return [np.cumsum(rng.normal(scale=0.3, size=(waypoints, 7)), axis=0) for _ in range(paths)]


def one_call(W: np.ndarray, jerk: float | None) -> dict:
    """Retime W with the FR3's v, a (and j_max = jerk): CPU [s] (thread time), duration [s], solves."""
    c0 = time.thread_time()
    timed = retime(W, v_max=FR3_V, a_max=FR3_A, j_max=None if jerk is None else np.full(7, jerk))
    return dict(cpu=time.thread_time() - c0, duration=timed.duration, solves=timed.info["solves"])


def worker() -> None:
    """Answer one JSON request per line on stdin (waypoints, seed, path index, jerk) with :func:`one_call`."""
    import json
    import sys

    cache: dict = {}
    for line in sys.stdin:
        request = json.loads(line)
        key = (request["paths"], request["waypoints"], request["seed"])
        if key not in cache:
            cache[key] = walks(*key)
        print(json.dumps(one_call(cache[key][request["index"]], request["jerk"])), flush=True)


def against(other: str, paths: int, waypoint_counts: list[int], seed: int, jerk: float) -> str:
    """Interleave this tree's retime with ``other``'s on the same paths; return the report (markdown)."""
    theirs = Other(__file__, other)
    load_before, started = start()
    warm = dict(paths=1, waypoints=10, seed=0, index=0, jerk=jerk)
    theirs(warm)
    one_call(walks(1, 10, 0)[0], jerk)  # imports and first-use builds out of the timings
    lines = [
        f"`python benchmarks/retime.py --against OTHER --jerk {jerk:g} --paths {paths}`: this tree and"
        f" OTHER alternately on each path (J = {jerk:g} rad/s³, A / J = {1e3 * FR3_A[0] / jerk:.3g} ms),"
        " CPU per call.",
        "",
        "| waypoints | jerk-limited CPU [ms], other → this, median (max) | ratio of medians |"
        " TOPP-RA alone CPU [ms], other → this | jerk-limited duration this / other, median (min, max) |"
        " TOPP-RA alone, this / other, median (min, max) |"
        " jerk-limited / TOPP-RA alone, other → this, median (max) |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for k in waypoint_counts:
        rows = {"ours": [], "theirs": []}
        for i, W in enumerate(walks(paths, k, seed + k)):
            for jerk_i in (jerk, None):
                request = dict(paths=paths, waypoints=k, seed=seed + k, index=i, jerk=jerk_i)
                pair = [lambda W=W, j=jerk_i: one_call(W, j), lambda r=request: theirs(r)]
                first, second = pair if i % 2 == 0 else pair[::-1]
                a, b = first(), second()
                ours, other_ = (a, b) if i % 2 == 0 else (b, a)
                rows["ours"].append((jerk_i is None, ours))
                rows["theirs"].append((jerk_i is None, other_))

        def column(who, alone, key, rows=rows):
            return np.array([r[key] for flag, r in rows[who] if flag == alone])

        med = np.median
        cj, cj_o = 1e3 * column("ours", False, "cpu"), 1e3 * column("theirs", False, "cpu")
        ct, ct_o = 1e3 * column("ours", True, "cpu"), 1e3 * column("theirs", True, "cpu")
        dj = column("ours", False, "duration") / column("theirs", False, "duration")
        dt_ = column("ours", True, "duration") / column("theirs", True, "duration")
        rj = column("ours", False, "duration") / column("ours", True, "duration")
        rj_o = column("theirs", False, "duration") / column("theirs", True, "duration")
        lines.append(
            f"| {k} | {med(cj_o):.1f} ({cj_o.max():.1f}) → {med(cj):.1f} ({cj.max():.1f}) |"
            f" {med(cj) / med(cj_o):.2f} |"
            f" {med(ct_o):.1f} → {med(ct):.1f} | {med(dj):.4f} ({dj.min():.4f}, {dj.max():.4f}) |"
            f" {med(dt_):.4f} ({dt_.min():.4f}, {dt_.max():.4f}) |"
            f" {med(rj_o):.4f} ({rj_o.max():.4f}) → {med(rj):.4f} ({rj.max():.4f}) |"
        )
    theirs.close()
    lines += ["", machine(load_before, started)]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=100)
    parser.add_argument("--waypoints", type=int, nargs="+", default=[5, 10, 20])
    parser.add_argument("--seed", type=int, default=22)
    parser.add_argument("--out", default=None)
    parser.add_argument("--against", default=None, help="another checkout to interleave with")
    parser.add_argument("--jerk", type=float, default=float(FR3_J[0]), help="j_max [rad/s³] with --against")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker()
        return
    if args.against:
        print(against(args.against, args.paths, args.waypoints, args.seed, args.jerk))
        return
    import ruckig

    load_before, started = start()
    W = np.cumsum(np.random.default_rng(0).normal(scale=0.3, size=(10, 7)), axis=0)
    retime(W, v_max=FR3_V, a_max=FR3_A, j_max=FR3_J)  # imports and first-use builds out of the timings
    results = {k: run(args.paths, k, args.seed + k) for k in args.waypoints}

    med = np.median
    lines = [
        "# Jerk-limited retiming: TOPP-RA alone, ruckig state to state, ours",
        "",
        f"`python benchmarks/retime.py --paths {args.paths} --waypoints {' '.join(map(str, args.waypoints))}`"
        f" (ruckig {ruckig.__version__}, free version). FR3 limits: v = [2, 1, 1.5, 1.25, 3, 1.5, 3] rad/s,"
        " a = 10 rad/s², j = 5,000 rad/s³ on every joint; 1 kHz. Random 7-joint walks (steps N(0, 0.3 rad)).",
        "",
        "| waypoints | paths | ours / TOPP-RA duration, median (max) | ruckig segments / TOPP-RA, median |"
        " TOPP-RA's max jerk / J, median (max) | ours: max jerk / J (max) | libfranka limiter change,"
        " TOPP-RA median [rad] | ours, max [rad] |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for k, r in results.items():
        ratio, ruck = r["ours"] / r["topp"], r["ruckig"] / r["topp"]
        lines.append(
            f"| {k} | {len(ratio)} | {med(ratio):.4f} ({ratio.max():.4f}) | {med(ruck):.3f} |"
            f" {med(r['topp_jerk']):.1f} ({r['topp_jerk'].max():.1f}) | {r['ours_jerk'].max():.4f} |"
            f" {med(r['topp_limiter']):.2e} | {r['ours_limiter'].max():.1e} |"
        )
    lines += [
        "",
        "| waypoints | ours CPU [ms] | ours wall [ms] | of ours: Trajectory's cubic check, CPU [ms] |"
        " TOPP-RA CPU [ms] | TOPP-RA wall [ms] | ours / TOPP-RA CPU | ruckig segments CPU [ms] |"
        " TOPP-RA solves (ours), mean | verification rounds, mean |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for k, r in results.items():
        lines.append(
            f"| {k} | {1e3 * med(r['ours_cpu']):.1f} | {1e3 * med(r['ours_wall']):.1f} |"
            f" {1e3 * med(r['check_cpu']):.1f} |"
            f" {1e3 * med(r['topp_cpu']):.1f} | {1e3 * med(r['topp_wall']):.1f} |"
            f" {med(r['ours_cpu'] / r['topp_cpu']):.2f} | {1e3 * med(r['ruckig_cpu']):.2f} |"
            f" {r['solves'].mean():.2f} | {r['rounds'].mean():.2f} |"
        )
    lines += [
        "",
        "Medians over the paths; times per call. ruckig through intermediate waypoints is not"
        " measured: its free version sends that problem to its maker's cloud service (ruckig's"
        " documentation), and it is not run here, offline.",
        "",
        machine(load_before, started),
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)


if __name__ == "__main__":
    main()
