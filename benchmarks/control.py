"""Step time of the multi-referential VITE controller on ARMAR, against pink.

Run:  python benchmarks/control.py [--rollouts 20] [--steps 600]    (needs the bench extra)

Workload: ARMAR (7 DOF), hand-position targets; half the reaches in the workspace
centre, half starting with two joints 0.02 rad inside a limit and pressing on them
(see ``problems``), so that bounds are active on many steps; every rollout runs all
``--steps`` (no early stop). "at a bound" counts the samples with a joint within
1e-9 rad of a limit.

Measured, all in this one run on this machine:

* **controller step**: FK + Jacobian + both VITEs + projection + saturation, timed
  step by step inside ``MultiReferential.reach(..., timing=True)``; median and mean
  over all steps (≥ 10⁴).
* **projection alone**: each step's projection problem rebuilt from the rollout and
  solved again by itself, timed call by call; median over all steps (≥ 10⁴).
* **pink step**: ``Configuration.update`` + ``solve_ik`` (one ``FrameTask`` on the
  hand position, ``ConfigurationLimit``) + integration, timed step by step; median
  over all steps. Its gain (0.03 per step) gives reaches of a similar length;
  ``safety_break=False``, else pink raises at its first step outside the limits.
* **bound violation**: max over all steps of max(q − q_max, q_min − q, 0) [rad] of the
  solver's own result (before the controller's saturation, ``info["max_qp_excess"]``);
  the closed form has no bounds and saturates at the limits instead: its column counts
  the saturated steps.

Prints a Markdown table (copied to benchmarks/control.md).
"""

from __future__ import annotations

import argparse
import logging
import platform
import time
import warnings

import numpy as np
import pinocchio as pin

import planner as pl
from planner.control import MultiReferential, closed_form_step, jla_ratio, make_qp, qp_problem
from planner.control.multireferential import _JLA_FLOOR

CENTRE = np.radians([10, 30, -60, 60, 100, 0, 0])


def problems(arm, count: int, seed: int = 0):
    """(q0, hand target) pairs. Even ones: from CENTRE to FK of a configuration within
    ±0.5 rad of it. Odd ones: start with two joints 0.02 rad inside a limit and a goal
    with those joints pushed 0.3 rad further (clipped to the limit): the reach presses
    on the bounds."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        if k % 2 == 0:
            q0 = CENTRE.copy()
            goal = np.clip(CENTRE + rng.uniform(-0.5, 0.5, arm.n), arm.lower, arm.upper)
        else:
            q0 = np.clip(CENTRE + rng.uniform(-0.3, 0.3, arm.n), arm.lower, arm.upper)
            joints = rng.choice([0, 1, 3, 5, 6], 2, replace=False)
            signs = rng.choice([-1.0, 1.0], 2)
            for j, sign in zip(joints, signs, strict=True):
                q0[j] = arm.upper[j] - 0.02 if sign > 0 else arm.lower[j] + 0.02
            goal = q0 + rng.uniform(-0.5, 0.5, arm.n)
            goal[joints] = q0[joints] + 0.3 * signs
            goal = np.clip(goal, arm.lower, arm.upper)
        out.append((q0, arm.position(goal)))
    return out


def at_bound(arm, Q) -> int:
    """Samples of Q (N, n) with some joint within 1e-9 rad of a limit."""
    return int(np.sum(np.any((Q - arm.lower <= 1e-9) | (arm.upper - Q <= 1e-9), axis=1)))


def run_controller(arm, cases, steps, **options):
    """Rollouts with per-step timing; returns the controller, all step times [s], trajectories."""
    ctrl = MultiReferential(arm, **options)
    times, trajs = [], []
    for q0, goal in cases:
        traj = ctrl.reach(q0, goal, steps=steps, stop=False, timing=True)
        times.append(traj.extras["step_time"][1:])
        trajs.append(traj)
    return ctrl, np.concatenate(times), trajs


def replay_problems(arm, ctrl, traj, goal):
    """Each step's projection data (J, e, d, weights, bounds) rebuilt from the samples."""
    a, b, dt = ctrl.alpha, ctrl.beta, ctrl.dt
    theta_T = np.array(traj.info["theta_targets"][0])
    for k in range(1, len(traj) - 1):
        theta, v = traj.q[k], traj.qd[k] * dt
        xdot = traj.x[k] - traj.x[k - 1]
        e = xdot + a * (b * (goal - traj.x[k]) - xdot)
        d = v + a * (b * (theta_T - theta) - v)
        J = arm.jacobian(theta)[:3]
        ratio = jla_ratio(theta, arm.lower, arm.upper, ctrl.gamma)
        yield J, e, d, ratio, arm.lower - theta, arm.upper - theta


def time_projection(arm, ctrl, trajs, cases, solver):
    """Median time [s] of the projection alone, per call, and its worst bound excess."""
    qp = None if solver is None else make_qp(solver, arm.n)
    wx = np.full(3, ctrl.w_x)
    times, excess = [], 0.0
    for traj, (_, goal) in zip(trajs, cases, strict=True):
        for J, e, d, ratio, lb, ub in replay_problems(arm, ctrl, traj, goal):
            t0 = time.perf_counter()
            if qp is None:
                step = closed_form_step(J, e, d, ratio / ctrl.w_x, 1.0 / wx)
            else:
                P, c = qp_problem(J, e, d, ctrl.w_x / np.maximum(ratio, _JLA_FLOOR * ctrl.gamma), wx)
                step = qp.solve(P, c, lb, ub)
            times.append(time.perf_counter() - t0)
            if qp is not None:
                excess = max(excess, float(np.max(step - ub)), float(np.max(lb - step)))
    return float(np.median(times)), excess, len(times)


def run_pink(arm, cases, steps, solver):
    import pink
    from pink.limits import ConfigurationLimit
    from pink.tasks import FrameTask

    model = arm.model
    data = model.createData()
    limits = [ConfigurationLimit(model)]
    times, violation, errors, bound = [], 0.0, [], 0
    for q0, goal in cases:
        task = FrameTask(arm.tip, position_cost=1.0, orientation_cost=0.0, gain=0.03)
        task.set_target(pin.SE3(np.eye(3), goal))
        q = q0.copy()
        configuration = pink.Configuration(model, data, q)
        for _ in range(steps):
            t0 = time.perf_counter()
            configuration.update(q)
            v = pink.solve_ik(configuration, [task], 0.01, solver=solver, limits=limits, safety_break=False)
            q = pin.integrate(model, q, v * 0.01)
            times.append(time.perf_counter() - t0)
            violation = max(violation, float(np.max(q - arm.upper)), float(np.max(arm.lower - q)), 0.0)
            bound += at_bound(arm, q[None])
        errors.append(float(np.linalg.norm(arm.position(q) - goal)))
    return (
        float(np.median(times)),
        float(np.mean(times)),
        violation,
        len(times),
        float(np.median(errors)),
        bound,
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rollouts", type=int, default=20)
    parser.add_argument("--steps", type=int, default=600)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")  # qpsolvers' sparse-conversion notes inside pink
    logging.disable(logging.WARNING)  # pink logs each configuration it finds outside the limits
    arm = pl.robots.armar7()
    cases = problems(arm, args.rollouts)
    rows = []
    configs = [
        ("hybrid-jla", "closed-form", None),
        ("hybrid-jla", "qp", "osqp"),
        ("hybrid-jla", "qp", "daqp"),
        ("hybrid-jla", "qp", "quadprog"),
        ("cartesian", "closed-form", None),
        ("cartesian", "qp", "osqp"),
        ("cartesian", "qp", "daqp"),
    ]
    for mode, projection, solver in configs:
        options = {"mode": mode, "projection": projection}
        if solver:
            options["solver"] = solver
        ctrl, step_times, trajs = run_controller(arm, cases, args.steps, **options)
        proj_time = proj_excess = None
        if mode == "hybrid-jla":
            proj_time, proj_excess, _ = time_projection(arm, ctrl, trajs, cases, solver)
        hits = sum(t.info["limit_hits"] for t in trajs)
        excess = max(t.info["max_qp_excess"] for t in trajs)
        err = float(np.median([t.info["final_error"] for t in trajs]))
        rows.append(
            {
                "name": f"VITE {mode}, {projection}" + (f" ({solver}, fast path)" if solver else ""),
                "step": float(np.median(step_times)),
                "mean": float(np.mean(step_times)),
                "proj": proj_time,
                "steps": args.steps * len(cases),
                "bounds": f"{max(excess, proj_excess or 0.0):.1e}" if solver else f"saturated {hits} steps",
                "error": err,
                "at_bound": sum(at_bound(arm, t.q) for t in trajs),
            }
        )
    ctrl, step_times, trajs = run_controller(
        arm, cases[: max(2, len(cases) // 4)], args.steps, mode="hybrid-jla", projection="qp", qp_fast=False
    )
    rows.append(
        {
            "name": "VITE hybrid-jla, qp (osqp through qpsolvers)",
            "step": float(np.median(step_times)),
            "mean": float(np.mean(step_times)),
            "proj": None,
            "steps": args.steps * len(trajs),
            "bounds": f"{max(t.info['max_qp_excess'] for t in trajs):.1e}",
            "error": float(np.median([t.info["final_error"] for t in trajs])),
            "at_bound": sum(at_bound(arm, t.q) for t in trajs),
        }
    )
    for solver in ("osqp", "daqp"):
        median, mean, violation, count, err, bound = run_pink(arm, cases, args.steps, solver)
        rows.append(
            {
                "name": f"pink FrameTask + ConfigurationLimit ({solver}, qpsolvers defaults)",
                "step": median,
                "mean": mean,
                "proj": None,
                "steps": count,
                "bounds": f"{violation:.1e}",
                "error": err,
                "at_bound": bound,
            }
        )
    pink_osqp = next(r["step"] for r in rows if r["name"].startswith("pink") and "osqp" in r["name"])

    machine = platform.processor() or platform.machine()
    print(
        f"ARMAR (7 DOF), {len(cases)} reaches × {args.steps} steps; {machine}, "
        f"Python {platform.python_version()}, pinocchio {pin.__version__}\n"
    )
    print(
        "| controller | step median [µs] | step mean [µs] | projection alone [µs] | steps | at a bound | "
        "bound violation [rad] | median final error [m] | pink+OSQP / this (medians) |"
    )
    print("|---|---:|---:|---:|---:|---:|---|---:|---:|")
    for r in rows:
        proj = "" if r["proj"] is None else f"{r['proj'] * 1e6:.1f}"
        print(
            f"| {r['name']} | {r['step'] * 1e6:.1f} | {r['mean'] * 1e6:.1f} | {proj} | {r['steps']} | "
            f"{r['at_bound']} | {r['bounds']} | {r['error']:.1e} | {pink_osqp / r['step']:.1f}× |"
        )


if __name__ == "__main__":
    main()
