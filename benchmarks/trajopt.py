"""Benchmark of planner.trajopt and planner.timing against peers, in one run.

    python benchmarks/trajopt.py [--repeat 5] [--knots 50] [--seed 0]

Prints a Markdown report. The problem: the 7-DOF ARMAR arm, a hand-position reach of
11 cm from a mid-workspace configuration in T = 1 s, joint limits, rest at both ends.

* ``min_jerk(cost="joint")``: the per-joint active-set QPs (final configuration from
  the numeric IK, which is timed separately), with and without an active v_max;
* ``min_jerk(cost="hand")``: IPOPT with the exact, block-assembled Hessian (compiled
  derivatives; the first run on a machine also compiles them, ~10 s, cached on disk).
  *build* is the one-off CasADi construction of the cached solver; *cold* starts from
  the joint quintic to the IK goal; *warm* is a 1 cm displaced target seeded with the
  previous optimum (whose multipliers IPOPT reuses); warm again with an inactive and an
  active velocity bound (the velocity midpoint rows); also at
  20 knots (its hand path is within 6e-5 m of the 50-knot one, its hand jerk 1.2 % higher);
* ``retime``: TOPP-RA on 10 random waypoints (7 joints), with the limit check on the
  returned samples;
* the joint position limits: a HOAP-2 rollout resting on a limit retimed within them, and
  a hand-cost optimum pressing on one (its exact limit margin);
* Drake's ``KinematicTrajectoryOptimization`` (B-spline, SNOPT) on the same reach, with
  acceleration bounds and with jerk bounds, when ``pydrake`` imports;
* ruckig (time-optimal, jerk-limited) for a rest-to-rest joint move, next to min_jerk's
  joint QP on the same move at 1.2× ruckig's duration, when ``ruckig`` imports.

Times are medians of ``--repeat`` wall-clock runs on whatever machine runs this (the
report says how many cores it saw). Solver times exclude Python set-up where the solver
reports its own; "call" times are the whole public call.

``--via`` measures instead via points (issue 22): ARMAR, T = 2 s from Q0 to QG through 5
via points (configurations near the straight joint path, their hand positions, or their hand
poses moved 1 cm and 0.2 rad with tolerances 5 mm and 0.1 rad, which bind), at given times
(k T / 6) or free; the joint-cost QP, hand points with the joint cost (the reduced problem on
the via configurations, and the whole transcription NLP it replaces, in the same run), the
hand cost; and Drake's ``KinematicTrajectoryOptimization`` through the same 5 hand positions
at the same times (path-energy cost), when ``pydrake`` imports. The first call of each case
(the NLP built or loaded) is not timed; it is reported apart. Medians of the wall-clock call
and of its CPU time (``time.thread_time``: less inflated by other processes on a shared
machine).

``--via --only TEXT --seeds S`` runs the Newton cases whose label contains TEXT over the via
sets of seeds 0 … S − 1 (the same generator): per case how many seeds Newton answered, its CPU
median, IPOPT's on the whole NLP (per seed, in the same run) and what a declined run added;
then Drake's row on seed 0's hand positions.

``--first-call`` measures instead the first hand-cost ``min_jerk`` of a fresh process (the
same ARMAR reach, 50 knots), each run a new Python process timed from inside (imports and
arm apart), alternating: with the built NLP in the cache folder (deserialized), with a fresh
folder holding only the compiled derivatives (the NLP built, then stored), the code of
``--before PATH`` (another checkout of planner, when given), and Drake's ``KinematicTrajectoryOptimization``
first solve (its whole program built and solved, when ``pydrake`` imports); and the second,
warm, call of each process. Wall-clock medians, with the processes' CPU time
(``time.process_time``: all threads, less inflated on a shared machine) and the calling
thread's (``time.thread_time``) beside: more CPU than the calling thread's is other threads'
work (BLAS, OpenMP) during the call. Each tree's NLP entries and ``.pyc`` files are made by one
untimed process first, with ``PYTHONDONTWRITEBYTECODE`` unset in the children: a user's Python
writes them once, and a stale ``.pyc`` otherwise costs every child the modules' compilation.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

import planner as pl
from planner.errors import PlannerError
from planner.metrics import squared_jerk
from planner.trajopt import Via, min_jerk

Q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
DX = np.array([0.08, -0.05, 0.06])
T = 1.0


def _median(values) -> float:
    return float(np.median(values))


def _timed(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return _median(times), out


def bench_joint(arm, target, knots, repeat):
    rows = []
    q_goal = pl.ik.solve_numeric(arm, target, Q0)
    t_ik, _ = _timed(lambda: pl.ik.solve_numeric(arm, target, Q0), repeat)
    rows.append(("numeric IK of the goal (solve_numeric)", f"{1e3 * t_ik:.2f}", "", "seed of both costs"))
    for label, vmax in (("inactive", None), ("v_max active", 0.8 * 1.875 * np.max(np.abs(q_goal - Q0)) / T)):
        runs = [
            min_jerk(arm, Q0, q_goal=q_goal, duration=T, knots=knots, cost="joint", v_max=vmax)
            for _ in range(repeat)
        ]
        t_call, _ = _timed(
            lambda vmax=vmax: min_jerk(
                arm, Q0, q_goal=q_goal, duration=T, knots=knots, cost="joint", v_max=vmax
            ),
            repeat,
        )
        solve = _median([r.info["solve_time"] for r in runs])
        rows.append(
            (
                f"min_jerk joint cost, QP ({runs[0].info['solver']}), bounds {label}",
                f"{1e3 * solve:.2f}",
                f"{1e3 * t_call:.2f}",
                f"cost {runs[0].info['cost']:.4g} rad²/s⁵",
            )
        )
    nlp = [
        min_jerk(arm, Q0, q_goal=q_goal, duration=T, knots=knots, cost="joint", solver="ipopt")
        for _ in range(repeat + 1)
    ][1:]
    diff = np.max(
        np.abs(nlp[0].q - min_jerk(arm, Q0, q_goal=q_goal, duration=T, knots=knots, cost="joint").q)
    )
    rows.append(
        (
            "min_jerk joint cost, IPOPT (same problem)",
            f"{1e3 * _median([r.info['solve_time'] for r in nlp]):.2f}",
            "",
            f"{nlp[0].info['iterations']} iterations, max |Δq| vs QP {diff:.1e} rad",
        )
    )
    return rows, q_goal


def bench_hand(arm, target, knots, repeat):
    rows = []
    start = time.perf_counter()
    first = min_jerk(arm, Q0, target=target, duration=T, knots=knots, cost="hand")
    first_call = time.perf_counter() - start
    rows.append(
        (
            f"min_jerk hand cost, {knots} knots: build (once per arm, knots, target kind)",
            f"{1e3 * first.info['build_time']:.0f}",
            f"{1e3 * first_call:.0f}",
            "CasADi graph + per-interval exact Hessian",
        )
    )
    cold = [min_jerk(arm, Q0, target=target, duration=T, knots=knots, cost="hand") for _ in range(repeat)]
    rows.append(
        (
            f"min_jerk hand cost, {knots} knots, IPOPT cold (IK quintic guess)",
            f"{1e3 * _median([r.info['solve_time'] for r in cold]):.0f}",
            "",
            f"{cold[0].info['iterations']} iterations, hand jerk {cold[0].info['hand_jerk']:.4g} m²/s⁵, "
            f"{cold[0].info['derivatives']} derivatives",
        )
    )
    moved = target + np.array([0.0, 0.0, 0.01])
    warm = [
        min_jerk(arm, Q0, target=moved, duration=T, knots=knots, cost="hand", seed=first)
        for _ in range(repeat)
    ]
    rows.append(
        (
            f"min_jerk hand cost, {knots} knots, IPOPT warm (1 cm moved target, seeded)",
            f"{1e3 * _median([r.info['solve_time'] for r in warm]):.0f}",
            "",
            f"{warm[0].info['iterations']} iterations, warm-started multipliers: "
            f"{warm[0].info['warm_start']}",
        )
    )
    if knots == 50:
        rows += bench_hand_velocity(arm, target, moved, knots, repeat)
    return rows


def bench_hand_velocity(arm, target, moved, knots, repeat):
    """The warm hand-cost solve with a velocity bound (ARMAR has no v_max of its own).

    The bound is 2× the unbounded optimum's peak speed (inactive: the guess stays under 0.9 v_max,
    no midpoint rows) and 0.8× (active: the warm guess presses on it, the rows are imposed from the
    start).
    """
    free = min_jerk(arm, Q0, target=target, duration=T, knots=knots, cost="hand", dt=1e-4)
    peak = float(np.max(np.abs(free.qd)))
    rows = []
    for label, v_max in (("inactive", 2.0 * peak), ("active", 0.8 * peak)):
        first = min_jerk(arm, Q0, target=target, duration=T, knots=knots, cost="hand", v_max=v_max)
        warm = [
            min_jerk(arm, Q0, target=moved, duration=T, knots=knots, cost="hand", seed=first, v_max=v_max)
            for _ in range(repeat)
        ]
        info = warm[0].info
        rows.append(
            (
                f"min_jerk hand cost, {knots} knots, IPOPT warm, v_max {label} ({v_max:.3g} rad/s)",
                f"{1e3 * _median([r.info['solve_time'] for r in warm]):.0f}",
                "",
                f"{info['iterations']} iterations in {info['solves']} solve(s), midpoint rows "
                f"{info['velocity_midpoints']}, max |q̇|/v_max {info['velocity_ratio']:.10f} (exact)",
            )
        )
    return rows


def bench_retime(rng, repeat):
    W = np.cumsum(rng.normal(scale=0.3, size=(10, 7)), axis=0)
    v_max, a_max = np.full(7, 1.0), np.full(7, 3.0)
    pl.timing.retime(W, v_max=v_max, a_max=a_max)  # import and first-call overhead
    t_call, timed = _timed(lambda: pl.timing.retime(W, v_max=v_max, a_max=a_max), repeat)
    info = timed.info
    viol = max(info["velocity_ratio"], info["acceleration_ratio"]) - 1.0
    return [
        (
            "retime (TOPP-RA), 10 waypoints × 7 joints, dt = 1 ms",
            f"{1e3 * t_call:.2f}",
            "",
            f"T = {info['duration']:.3f} s, {info['solves']} TOPP-RA solve(s) on "
            f"{info['gridpoints']} points, "
            f"time dilation {info['time_dilation']:.4f}, worst limit use "
            f"{100 * (1 + viol):.2f} % (violation {'none' if viol <= 0.005 else f'{100 * viol:.2f} %'})",
        )
    ]


def bench_limits(repeat):
    """The limit-touching cases of HOAP-2 behind the neck (problems/hoap2_behind_neck.toml).

    Its cartesian rollout resting on the elbow limit retimed within the arm's limits, and the
    hand-cost optimum whose elbow presses on the limit (the Bézier re-solve).
    """
    from scipy.interpolate import CubicSpline

    from planner.control import MultiReferential

    arm = pl.robots.hoap2()
    q0, target = np.radians([60.0, 40.0, 60.0, 90.0]), np.array([-0.01, 0.072, 0.12])
    roll = MultiReferential(arm, "cartesian", dt=0.01).reach(q0, target, steps=800)
    Q = roll.q
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    ss /= ss[-1]
    dense = CubicSpline(ss, Q)(np.linspace(0.0, 1.0, 200_001))
    overshoot = max(np.max(dense - arm.upper), np.max(arm.lower - dense))
    pl.timing.retime(roll, v_max=3.0, a_max=20.0, arm=arm)
    t_call, timed = _timed(lambda: pl.timing.retime(roll, v_max=3.0, a_max=20.0, arm=arm), repeat)
    info = timed.info
    opt = min_jerk(arm, q0, target=target, duration=1.68, knots=30, cost="hand")
    runs = [min_jerk(arm, q0, target=target, duration=1.68, knots=30, cost="hand") for _ in range(repeat)]
    return [
        (
            f"retime, HOAP-2 cartesian rollout resting on the elbow limit ({len(Q)} waypoints), arm limits",
            f"{1e3 * t_call:.2f}",
            "",
            f"T = {info['duration']:.4f} s, {info['limited_pieces']} pieces limited, samples' excess "
            f"{info['position_excess']:.1e} rad (the plain spline leaves the limits by {overshoot:.1e} rad)",
        ),
        (
            "min_jerk hand cost, HOAP-2 behind the neck, 30 knots (elbow on its limit)",
            f"{1e3 * _median([r.info['solve_time'] for r in runs]):.0f}",
            "",
            f"interval limits: {opt.info['interval_limits']}, "
            f"limit margin {opt.info['limit_margin']:.1e} rad (exact, every time)",
        ),
    ]


def _urdf(arm) -> str:
    """A URDF of the arm's kinematic chain (the same joint placements and axes)."""
    import pinocchio as pin

    def origin(M):
        xyz = " ".join(f"{v:.17g}" for v in M[:3, 3])
        rpy = " ".join(f"{v:.17g}" for v in pin.rpy.matrixToRpy(M[:3, :3]))
        return f'<origin xyz="{xyz}" rpy="{rpy}"/>'

    inertia = '<inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/>'
    inertial = f'<inertial><mass value="1"/>{inertia}</inertial>'
    parts = ['<robot name="arm">', f'<link name="base">{inertial}</link>']
    parent = "base"
    for j, joint in enumerate(arm.joints):
        axis = " ".join(f"{v:.17g}" for v in joint.axis)
        parts.append(f'<link name="link{j}">{inertial}</link>')
        parts.append(
            f'<joint name="{arm.joint_names[j]}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{j}"/>{origin(joint.placement)}<axis xyz="{axis}"/>'
            f'<limit lower="{arm.lower[j]:.17g}" upper="{arm.upper[j]:.17g}" effort="1" velocity="10"/>'
            "</joint>"
        )
        parent = f"link{j}"
    parts.append(f'<link name="tcp">{inertial}</link>')
    parts.append(
        f'<joint name="tcp_fixed" type="fixed"><parent link="{parent}"/><child link="tcp"/>'
        f"{origin(arm.tip_placement)}</joint>"
    )
    parts.append("</robot>")
    return "\n".join(parts)


def bench_drake(arm, target, q_goal, repeat, *, bounds=("acceleration", "jerk")):
    try:
        from pydrake.all import (
            KinematicTrajectoryOptimization,
            MultibodyPlant,
            Parser,
            PositionConstraint,
            Solve,
        )
    except ImportError:
        return [("Drake KinematicTrajectoryOptimization", "—", "", "pydrake not installed")]
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(_urdf(arm), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, Q0)
    drake_x = plant.CalcRelativeTransform(
        context, plant.world_frame(), plant.GetFrameByName("tcp")
    ).translation()
    check = float(np.linalg.norm(drake_x - arm.position(Q0)))
    n = arm.n
    v_max, a_max, j_max = np.full(n, 2.0), np.full(n, 10.0), np.full(n, 100.0)
    rows = []
    for label in bounds:
        times, ok, err = [], True, 0.0
        for _ in range(repeat):
            start = time.perf_counter()
            trajopt = KinematicTrajectoryOptimization(n, 10)
            prog = trajopt.get_mutable_prog()
            trajopt.AddDurationConstraint(T, T)
            trajopt.AddPathEnergyCost(1.0)
            trajopt.AddPositionBounds(arm.lower, arm.upper)
            trajopt.AddVelocityBounds(-v_max, v_max)
            if label == "acceleration":
                trajopt.AddAccelerationBounds(-a_max, a_max)
            else:
                trajopt.AddJerkBounds(-j_max, j_max)
            trajopt.AddPathPositionConstraint(Q0, Q0, 0)
            reach = PositionConstraint(
                plant, plant.world_frame(), target, target, plant.GetFrameByName("tcp"), np.zeros(3), context
            )
            trajopt.AddPathPositionConstraint(reach, 1)
            trajopt.AddPathVelocityConstraint(np.zeros(n), np.zeros(n), 0)
            trajopt.AddPathVelocityConstraint(np.zeros(n), np.zeros(n), 1)
            guess = np.linspace(Q0, q_goal, 10).T
            from pydrake.all import BsplineTrajectory

            trajopt.SetInitialGuess(BsplineTrajectory(trajopt.basis(), list(guess.T.reshape(10, n, 1))))
            result = Solve(prog)
            times.append(time.perf_counter() - start)
            ok = ok and result.is_success()
            traj = trajopt.ReconstructTrajectory(result)
            plant.SetPositions(context, traj.value(traj.end_time()).ravel())
            err = float(
                np.linalg.norm(
                    plant.CalcRelativeTransform(
                        context, plant.world_frame(), plant.GetFrameByName("tcp")
                    ).translation()
                    - target
                )
            )
        rows.append(
            (
                f"Drake KinematicTrajectoryOptimization, {label} bounds ({result.get_solver_id().name()})",
                f"{1e3 * _median(times):.0f}",
                "",
                f"success {ok}, 10 control points, end error {err:.1e} m (URDF FK check {check:.0e} m)",
            )
        )
    return rows


def bench_ruckig(arm, q_goal, knots, repeat):
    try:
        from ruckig import InputParameter, Result, Ruckig, Trajectory
    except ImportError:
        return [("ruckig", "—", "", "ruckig not installed")]
    n = arm.n
    v_max, a_max, j_max = 1.0, 4.0, 40.0
    otg, inp = Ruckig(n), InputParameter(n)
    inp.current_position, inp.target_position = Q0.tolist(), q_goal.tolist()
    for key in ("current_velocity", "current_acceleration", "target_velocity", "target_acceleration"):
        setattr(inp, key, [0.0] * n)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_max] * n, [a_max] * n, [j_max] * n
    out = Trajectory(n)

    def calc():
        if otg.calculate(inp, out) not in (Result.Working, Result.Finished):
            raise RuntimeError("ruckig failed")
        return out

    t_calc, traj = _timed(calc, repeat)
    D = traj.duration
    ts = np.linspace(0.0, D, int(round(D / 1e-3)) + 1)
    q = np.array([traj.at_time(t)[0] for t in ts])
    J_ruckig = squared_jerk(pl.Trajectory(ts, q), space="joint")
    runs = [
        min_jerk(
            arm,
            Q0,
            q_goal=q_goal,
            duration=1.2 * D,
            knots=knots,
            cost="joint",
            v_max=v_max,
            a_max=a_max,
            j_max=j_max,
        )
        for _ in range(repeat)
    ]
    dense = min_jerk(
        arm,
        Q0,
        q_goal=q_goal,
        duration=1.2 * D,
        knots=knots,
        cost="joint",
        v_max=v_max,
        a_max=a_max,
        j_max=j_max,
        dt=1e-3,
    )
    return [
        (
            "ruckig, rest-to-rest joint move (time-optimal, jerk-limited)",
            f"{1e3 * t_calc:.3f}",
            "",
            f"T = {D:.3f} s, ∫‖q⃛‖² = {J_ruckig:.4g} rad²/s⁵",
        ),
        (
            "min_jerk joint QP, same move and bounds, T = 1.2 × ruckig's",
            f"{1e3 * _median([r.info['solve_time'] for r in runs]):.2f}",
            "",
            f"∫‖q⃛‖² = {squared_jerk(dense, space='joint'):.4g} rad²/s⁵",
        ),
    ]


#: A fresh process: import planner, then the first and the second hand-cost min_jerk (JSON out).
_FIRST_CALL = """
import json, time
start = time.perf_counter()
import numpy as np
import planner as pl
from planner.trajopt import Via, min_jerk
imported = time.perf_counter() - start
arm = pl.robots.armar7()
q0 = np.array([0.2, 0.3, -0.5, 1.2, 1.0, 0.1, 0.0])
target = arm.position(q0) + np.array([0.08, -0.05, 0.06])
calls = []
for _ in range(2):
    start, cpu, thread = time.perf_counter(), time.process_time(), time.thread_time()
    opt = min_jerk(arm, q0, target=target, duration=1.0, knots=50, cost="hand")
    calls.append((time.perf_counter() - start, opt.info["build_time"], time.process_time() - cpu,
                  time.thread_time() - thread))
print(json.dumps({"import": imported, "calls": calls, "hand_jerk": opt.info["hand_jerk"],
                  "derivatives": opt.info["derivatives"], "package": pl.__file__}))
"""

#: A fresh process: Drake's KinematicTrajectoryOptimization of the same reach, solved twice.
_DRAKE_FIRST = """
import json, sys, time
start = time.perf_counter()
import numpy as np
sys.path.insert(0, {here!r})
import trajopt as bench
import planner as pl
imported = time.perf_counter() - start
arm = pl.robots.armar7()
target = arm.position(bench.Q0) + bench.DX
q_goal = pl.ik.solve_numeric(arm, target, bench.Q0)
calls = []
for _ in range(2):
    start, cpu = time.perf_counter(), time.process_time()
    bench.bench_drake(arm, target, q_goal, 1, bounds=("jerk",))
    calls.append((time.perf_counter() - start, 0.0, time.process_time() - cpu))
print(json.dumps({{"import": imported, "calls": calls}}))
"""


def _child(code: str, env: dict, cwd: str) -> dict:
    """Run ``code`` in a fresh Python (from ``cwd``: not the checkout's folder, whose planner would win)."""
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=900, cwd=cwd
    )
    if done.returncode != 0:
        raise RuntimeError(done.stderr)
    return json.loads(done.stdout.splitlines()[-1])


def bench_first_call(repeat: int, before: str | None) -> list:
    """First and second hand-cost min_jerk of fresh processes (see the module docstring)."""
    from planner.trajopt.nlp import hand_nlp
    from planner.trajopt.transcription import Layout

    arm = pl.robots.armar7()
    nlp, _ = hand_nlp(arm, Layout(arm.n, 50), "hand", "position")  # the entry (and library) exist
    libraries = getattr(nlp, "libraries", [])
    here = os.path.dirname(os.path.abspath(__file__))
    base = dict(os.environ)
    base.pop("PYTHONDONTWRITEBYTECODE", None)
    root = os.path.dirname(here)
    base["PYTHONPATH"] = os.pathsep.join(filter(None, [root, base.get("PYTHONPATH")]))
    cases = {"NLP cache hit (deserialized)": None, "NLP cache miss (built, then stored)": "fresh"}
    trees = [base]
    if before:
        cases["the code of --before"] = "before"
        path = os.pathsep.join(filter(None, [before, os.environ.get("PYTHONPATH")]))
        trees.append(dict(base, PYTHONPATH=path))
    for env in trees:
        with tempfile.TemporaryDirectory() as cwd:
            _child(_FIRST_CALL, env, cwd)  # untimed: the tree's NLP entry and .pyc files exist
    if _has_drake():
        cases["Drake KinematicTrajectoryOptimization (jerk bounds)"] = "drake"
    results: dict = {name: [] for name in cases}
    for _ in range(repeat):
        for name, kind in cases.items():
            env = dict(base)
            with tempfile.TemporaryDirectory() as fresh:
                if kind == "fresh":
                    os.chmod(fresh, 0o700)
                    for library in libraries:
                        for path in (library, library + ".sha256"):
                            shutil.copy2(path, os.path.join(fresh, os.path.basename(path)))
                    env["PLANNER_CACHE_DIR"] = fresh
                elif kind == "before":
                    env["PYTHONPATH"] = os.pathsep.join(filter(None, [before, os.environ.get("PYTHONPATH")]))
                code = _DRAKE_FIRST.format(here=here) if kind == "drake" else _FIRST_CALL
                results[name].append(_child(code, env, fresh))
    rows = []
    for name, runs in results.items():
        first = [r["calls"][0][0] for r in runs]
        second = [r["calls"][1][0] for r in runs]
        build = [r["calls"][0][1] for r in runs]
        cpu = [1e3 * _median([r["calls"][i][2] for r in runs]) for i in (0, 1)]
        note = f"{len(runs)} processes; CPU time {cpu[0]:.0f} / {cpu[1]:.0f} ms"
        if len(runs[0]["calls"][0]) > 3:
            own = [1e3 * _median([r["calls"][i][3] for r in runs]) for i in (0, 1)]
            note += f" (calling thread {own[0]:.0f} / {own[1]:.0f} ms)"
        note += f"; import {1e3 * _median([r['import'] for r in runs]):.0f} ms"
        if "package" in runs[0]:
            note += f", planner from {os.path.dirname(os.path.dirname(runs[0]['package']))}"
        if "hand_jerk" in runs[0]:
            note += f", hand jerk {runs[0]['hand_jerk']:.4g} m²/s⁵, {runs[0]['derivatives']} derivatives"
            note += f", of the first call: build/load {1e3 * _median(build):.0f} ms"
        times = (f"{1e3 * _median(first):.0f}", f"{1e3 * _median(second):.0f}")
        rows.append((f"first call: {name}", *times, note))
    return rows


QG = np.array([0.5, 0.1, -0.8, 0.9, 1.5, -0.1, 0.2])


def _toleranced(arm, q) -> np.ndarray:
    """The hand pose of q moved 1 cm along x and turned 0.2 rad about its z axis."""
    F = arm.fk(q)
    F[:3, 3] += [0.01, 0.0, 0.0]
    c, s = np.cos(0.2), np.sin(0.2)
    F[:3, :3] = F[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return F


def _via_cases(arm, rng, knots: int):
    """(label, min_jerk keyword arguments, whole NLP too) of the --via cases: 5 via points over T = 2 s."""
    qs = [Q0 + (QG - Q0) * (i + 1) / 6 + rng.uniform(-0.1, 0.1, Q0.size) for i in range(5)]
    times = 2.0 * np.arange(1, 6) / 6
    common = dict(duration=2.0, knots=knots, v_max=None)
    joint = dict(common, q_goal=QG, cost="joint")
    hand = dict(common, target=arm.position(QG))
    positions = [arm.position(q) for q in qs]
    poses = [_toleranced(arm, q) for q in qs]
    given = [dict(t=t) for t in times]
    free = [{} for _ in times]
    hand_cost = dict(hand, cost="hand", joint_weight=1e-2)
    default = dict(hand, cost="hand")  # the default joint weight w = 1e-4
    return (
        [
            (
                "5 configurations, given times (joint QP)",
                dict(joint, via=[Via.joint(q, t=t) for q, t in zip(qs, times, strict=True)]),
                False,
            ),
            (
                "5 configurations, free times (joint QP + time search)",
                dict(joint, via=[Via.joint(q) for q in qs]),
                False,
            ),
            (
                "5 hand positions, given times, joint cost",
                dict(
                    hand, cost="joint", via=[Via.hand(p, **g) for p, g in zip(positions, given, strict=True)]
                ),
                "reduced",
            ),
            (
                "5 hand positions, free times, joint cost",
                dict(hand, cost="joint", via=[Via.hand(p) for p in positions]),
                "reduced",
            ),
            (
                "5 hand poses within 5 mm and 0.1 rad, given times, joint cost",
                dict(
                    hand,
                    cost="joint",
                    via=[Via.hand(P, tol=0.005, rot_tol=0.1, **g) for P, g in zip(poses, given, strict=True)],
                ),
                False,
            ),
            (
                "5 hand poses within 5 mm and 0.1 rad, free times, joint cost",
                dict(
                    hand,
                    cost="joint",
                    via=[Via.hand(P, tol=0.005, rot_tol=0.1, **g) for P, g in zip(poses, free, strict=True)],
                ),
                "reduced",
            ),
            (
                "5 hand positions, given times, hand cost",
                dict(hand_cost, via=[Via.hand(p, **g) for p, g in zip(positions, given, strict=True)]),
                "newton",
            ),
            (
                "5 hand positions, free times, hand cost",
                dict(hand_cost, via=[Via.hand(p) for p in positions]),
                "newton",
            ),
            (
                "5 configurations, given times, hand cost",
                dict(hand_cost, via=[Via.joint(q, t=t) for q, t in zip(qs, times, strict=True)]),
                "newton",
            ),
            (
                "5 configurations, given times, hand cost at the default weight",
                dict(default, via=[Via.joint(q, t=t) for q, t in zip(qs, times, strict=True)]),
                "newton",
            ),
            (
                "5 hand positions, given times, hand cost at the default weight",
                dict(default, via=[Via.hand(p, **g) for p, g in zip(positions, given, strict=True)]),
                "newton",
            ),
            (
                "5 hand positions, free times, hand cost at the default weight",
                dict(default, via=[Via.hand(p) for p in positions]),
                "newton",
            ),
        ],
        positions,
        times,
    )


@contextlib.contextmanager
def _whole_nlp(kind):
    """min_jerk without the reduced via problem ("reduced") or Newton's method ("newton").

    The whole transcription NLP by IPOPT, as before them (the hand cost: from the joint-cost
    optimum, with IPOPT's time search for free times).
    """
    module = sys.modules["planner.trajopt.min_jerk"]

    def declined(*args, **kwargs):
        raise module._NotReduced

    name, replacement = (
        ("_solve_reduced", declined) if kind == "reduced" else ("_solve_newton", lambda *a, **k: None)
    )
    original = getattr(module, name)
    setattr(module, name, replacement)
    try:
        yield
    finally:
        setattr(module, name, original)


def _via_row(arm, label: str, kwargs: dict, repeat: int, knots: int) -> tuple:
    """One --via row: solver time, call and CPU medians of ``repeat`` calls after an untimed first."""
    start = time.perf_counter()
    min_jerk(arm, Q0, **kwargs)  # the first call: NLP built or loaded
    first = time.perf_counter() - start
    calls, cpu, solves = [], [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.thread_time()
        traj = min_jerk(arm, Q0, **kwargs)
        cpu.append(time.thread_time() - start_cpu)
        calls.append(time.perf_counter() - start)
        solves.append(traj.info["solve_time"])
    info = traj.info
    miss = max(rec["error"] - rec["tol"] for rec in info["via"])
    ts = ", ".join(f"{rec['t']:.3f}" for rec in info["via"])
    path = (
        "reduced + KKT"
        if info.get("kkt_joints") == arm.n and any(rec["kind"] != "q" for rec in info["via"])
        else info["solver"]
    )
    if info.get("kkt_residual") is not None:
        path += f" (KKT residual {info['kkt_residual']:.1e})"
    return (
        f"`min_jerk` {label}, {knots} knots",
        f"{1e3 * _median(solves):.1f}",
        f"{1e3 * _median(calls):.1f}",
        f"{1e3 * _median(cpu):.1f}",
        f"{path}, {info.get('iterations')} iterations, {info.get('via_solves', 1)} solves, via error beyond "
        f"tol {max(miss, 0.0):.1e}, times {ts} s, cost {info['cost']:.6g}; first call {1e3 * first:.0f} ms",
    )


def bench_via(repeat: int, knots: int, only: str | None = None) -> list:
    """Rows of the --via benchmark (module docstring); with ``only``, the cases whose label contains it."""
    arm = pl.robots.armar7()
    cases, positions, times = _via_cases(arm, np.random.default_rng(0), knots)
    rows = []
    for label, kwargs, before in cases:
        if only is not None and only not in label:
            continue
        rows.append(_via_row(arm, label, kwargs, repeat, knots))
        if before:
            with _whole_nlp(before):
                rows.append(_via_row(arm, label + " — whole NLP (before)", kwargs, repeat, knots))
    if only is None:
        rows.append(_derivative_free(arm, cases[0][1], cases[1][1]))
        rows += bench_drake_via(arm, positions, times, repeat)
    return rows


def _cpu_median(arm, kwargs: dict, repeat: int) -> tuple[float, dict]:
    """Return (CPU median [s] of ``repeat`` calls after an untimed first, the last call's info)."""
    min_jerk(arm, Q0, **kwargs)
    cpu = []
    for _ in range(repeat):
        start = time.thread_time()
        traj = min_jerk(arm, Q0, **kwargs)
        cpu.append(time.thread_time() - start)
    return _median(cpu), traj.info


def bench_via_seeds(repeat: int, knots: int, seeds: int, only: str) -> tuple[list, list]:
    """The --via cases whose label contains ``only`` over the via sets of seeds 0 … seeds − 1.

    Per case and seed: the call's CPU median (Newton's path, declining to IPOPT where it
    does) and IPOPT's on the whole NLP (the path before Newton's method), ``repeat`` calls
    each after an untimed first. Returns (per-case summary rows, per-seed rows).
    """
    arm = pl.robots.armar7()
    per_case: dict[str, list] = {}
    detail = []
    for seed in range(seeds):
        cases, _, _ = _via_cases(arm, np.random.default_rng(seed), knots)
        for label, kwargs, before in cases:
            if only not in label or before != "newton":
                continue
            cpu, info = _cpu_median(arm, kwargs, repeat)
            try:
                with _whole_nlp("newton"):
                    cpu_ipopt, info_ipopt = _cpu_median(arm, kwargs, repeat)
            except PlannerError as error:  # IPOPT on the whole NLP fails: no reference for this seed
                cpu_ipopt, info_ipopt = float("nan"), {"failed": str(error).split(";")[0]}
            print(f"seed {seed}: {label}: {1e3 * cpu:.1f}, IPOPT {1e3 * cpu_ipopt:.1f} ms", file=sys.stderr)
            per_case.setdefault(label, []).append((seed, cpu, info, cpu_ipopt, info_ipopt))
            kkt = info.get("kkt_residual")
            failed = info_ipopt.get("failed")
            detail.append(
                (
                    label,
                    str(seed),
                    f"{info['solver']}, {info.get('iterations')} it."
                    + ("" if kkt is None else f", KKT {kkt:.1e}"),
                    f"{1e3 * cpu:.1f}",
                    "—" if failed else f"{1e3 * cpu_ipopt:.1f}",
                    failed or f"{info_ipopt.get('iterations')} it., {info_ipopt.get('via_solves', 1)} solves",
                    f"{info['cost']:.9g}",
                    "—" if failed else f"{(info['cost'] - info_ipopt['cost']) / info_ipopt['cost']:+.1e}",
                )
            )
    rows = []
    for label, runs in per_case.items():
        newton = [cpu for _, cpu, info, _, _ in runs if info["solver"] == "newton"]
        declined = [
            (cpu - cpu_ipopt, cpu_ipopt) for _, cpu, info, cpu_ipopt, _ in runs if info["solver"] != "newton"
        ]
        met = sum(cpu <= 0.1 for cpu in newton)
        overhead = (
            ", declined: " + ", ".join(f"{1e3 * d:+.0f} ms on IPOPT's {1e3 * c:.0f}" for d, c in declined)
            if declined
            else ""
        )
        rows.append(
            (
                label,
                f"{len(newton)} / {len(runs)}",
                f"{1e3 * _median(newton):.1f}" if newton else "—",
                f"{1e3 * _median([r[3] for r in runs if r[3] == r[3]]):.1f}",  # IPOPT's failures (NaN) out
                f"Newton ≤ 100 ms on {met} of {len(runs)} seeds{overhead}",
            )
        )
    return rows, detail


def _derivative_free(arm, given: dict, free: dict) -> tuple:
    """Nelder–Mead over the 5 configurations' times (each value a given-time QP) against the search.

    Counts the solves until the cost is within 1e-6 (relative) of the free-time search's optimum.
    """
    from scipy.optimize import minimize

    best = min_jerk(arm, Q0, **free)
    target = best.info["cost"] * (1 + 1e-6)
    vias = [v.value for v in given["via"]]
    count = {"solves": 0, "reached": None}

    def cost(t):
        count["solves"] += 1
        if np.any(np.diff(np.r_[0.0, t, 2.0]) <= 0.01):
            return np.inf
        via = [Via.joint(q, t=float(ti)) for q, ti in zip(vias, t, strict=True)]
        value = min_jerk(arm, Q0, **dict(given, via=via)).info["cost"]
        if value <= target and count["reached"] is None:
            count["reached"] = count["solves"]
        return value

    start = time.perf_counter()
    t0 = np.array([v.t for v in given["via"]])
    minimize(cost, t0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-9, "maxfev": 2000})
    elapsed = time.perf_counter() - start
    reached = count["reached"]
    return (
        "Nelder–Mead over the same 5 times (each a given-time QP), from the given times",
        "",
        f"{1e3 * elapsed:.0f}",
        "",
        f"{count['solves']} solves in all; within 1e-6 of the search's optimum after "
        f"{reached if reached is not None else 'never (in 2000)'} solves (the gradient search: "
        f"{best.info['via_solves']})",
    )


def bench_drake_via(arm, positions, times, repeat) -> list:
    """Drake's KinematicTrajectoryOptimization through the same hand positions at the same times."""
    try:
        from pydrake.all import (
            BsplineTrajectory,
            KinematicTrajectoryOptimization,
            MultibodyPlant,
            Parser,
            PositionConstraint,
            Solve,
        )
    except ImportError:
        return [
            ("Drake KinematicTrajectoryOptimization, 5 hand positions", "—", "", "", "pydrake not installed")
        ]
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(_urdf(arm), "urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    n, duration, points = arm.n, 2.0, 16
    goal = arm.position(QG)
    elapsed, cpu, ok, miss = [], [], True, 0.0
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.thread_time()
        trajopt = KinematicTrajectoryOptimization(n, points)
        prog = trajopt.get_mutable_prog()
        trajopt.AddDurationConstraint(duration, duration)
        trajopt.AddPathEnergyCost(1.0)
        trajopt.AddPositionBounds(arm.lower, arm.upper)
        trajopt.AddPathPositionConstraint(Q0, Q0, 0)
        tcp = plant.GetFrameByName("tcp")
        for p, t in [*zip(positions, times, strict=True), (goal, duration)]:
            c = PositionConstraint(plant, plant.world_frame(), p, p, tcp, np.zeros(3), context)
            trajopt.AddPathPositionConstraint(c, t / duration)
        trajopt.AddPathVelocityConstraint(np.zeros(n), np.zeros(n), 0)
        trajopt.AddPathVelocityConstraint(np.zeros(n), np.zeros(n), 1)
        guess = np.linspace(Q0, QG, points)
        trajopt.SetInitialGuess(BsplineTrajectory(trajopt.basis(), list(guess.reshape(points, n, 1))))
        result = Solve(prog)
        cpu.append(time.thread_time() - start_cpu)
        elapsed.append(time.perf_counter() - start)
        ok = ok and result.is_success()
        traj = trajopt.ReconstructTrajectory(result)
        errs = []
        for p, t in [*zip(positions, times, strict=True), (goal, duration)]:
            plant.SetPositions(context, traj.value(t).ravel())
            errs.append(
                np.linalg.norm(
                    plant.CalcRelativeTransform(context, plant.world_frame(), tcp).translation() - p
                )
            )
        miss = max(miss, float(max(errs)))
    return [
        (
            "Drake KinematicTrajectoryOptimization, 5 hand positions, given times "
            f"({result.get_solver_id().name()})",
            f"{1e3 * _median(elapsed):.0f}",
            "",
            f"{1e3 * _median(cpu):.0f}",
            f"success {ok}, {points} control points, path-energy cost, via error {miss:.1e} m",
        )
    ]


def _has_drake() -> bool:
    try:
        import pydrake.all  # noqa: F401
    except ImportError:
        return False
    return True


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--knots", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--first-call", action="store_true", help="the first-call benchmark only")
    parser.add_argument("--via", action="store_true", help="the via-point benchmark only")
    parser.add_argument("--only", help="with --via: only the cases whose label contains this text")
    parser.add_argument("--before", help="with --first-call: another checkout of planner to compare with")
    parser.add_argument(
        "--seeds",
        type=int,
        help="with --via --only TEXT: the Newton cases over the via sets of seeds 0 … SEEDS − 1",
    )
    args = parser.parse_args(argv)
    if args.via and args.seeds:
        load = os.getloadavg()[0]
        rows, detail = bench_via_seeds(args.repeat, args.knots, args.seeds, args.only or "")
        print(
            "| case (5 via points, 50 knots) | Newton answered | Newton CPU median [ms] "
            "| IPOPT CPU median [ms] | notes |"
        )
        print("|---|---:|---:|---:|---|")
        for row in rows:
            print("| " + " | ".join(row) + " |")
        print("\n| case | seed | path | CPU [ms] | IPOPT CPU [ms] | IPOPT | cost | cost vs IPOPT |")
        print("|---|---:|---|---:|---:|---|---:|---:|")
        for row in detail:
            print("| " + " | ".join(row) + " |")
        arm = pl.robots.armar7()
        _, positions, times = _via_cases(arm, np.random.default_rng(0), args.knots)
        print("\n| what | solver time [ms] | call [ms] | CPU [ms] | notes |\n|---|---:|---:|---:|---|")
        for row in bench_drake_via(arm, positions, times, args.repeat):
            print("| " + " | ".join(row) + " |")
        end = os.getloadavg()[0]
        print(f"\nload average {load:.1f} at the start, {end:.1f} at the end; {os.cpu_count()} cores")
        return
    if args.first_call:
        load = os.getloadavg()[0]
        rows = bench_first_call(args.repeat, args.before)
        print("| what | first call [ms] | second call [ms] | notes |")
        print("|---|---:|---:|---|")
        for row in rows:
            print("| " + " | ".join(row) + " |")
        end = os.getloadavg()[0]
        print(f"\nload average {load:.1f} at the start, {end:.1f} at the end; {os.cpu_count()} cores")
        return
    if args.via:
        load = os.getloadavg()[0]
        rows = bench_via(args.repeat, args.knots, args.only)
        print("| what | solver time [ms] | call [ms] | CPU [ms] | notes |")
        print("|---|---:|---:|---:|---|")
        for row in rows:
            print("| " + " | ".join(row) + " |")
        end = os.getloadavg()[0]
        print(f"\nload average {load:.1f} at the start, {end:.1f} at the end; {os.cpu_count()} cores")
        return
    rng = np.random.default_rng(args.seed)
    arm = pl.robots.armar7()
    target = arm.position(Q0) + DX
    rows, q_goal = bench_joint(arm, target, args.knots, args.repeat)
    for knots in sorted({args.knots, 20}, reverse=True):
        rows += bench_hand(arm, target, knots, args.repeat)
    rows += bench_retime(rng, max(args.repeat, 20))
    rows += bench_limits(args.repeat)
    rows += bench_drake(arm, target, q_goal, args.repeat)
    rows += bench_ruckig(arm, q_goal, args.knots, args.repeat)
    print("# planner.trajopt / planner.timing benchmark\n")
    print(
        f"ARMAR 7-DOF, hand-position reach of {100 * np.linalg.norm(DX):.1f} cm in T = {T} s, joint limits, "
        f"{args.knots} knots; median of {args.repeat} runs. Machine: {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}.\n"
    )
    print("| what | solver time [ms] | call [ms] | notes |")
    print("|---|---:|---:|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
