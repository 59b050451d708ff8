"""VITE with velocity-damper collision rows: step time, contacts, limits, clearance.

Run:  python benchmarks/control_collision.py [--steps 10000] [--seed 7]

Workload: the Franka Panda of the MotionBenchMaker data copied into ``tests/data/mbm``
(URDF, SRDF, the spherized URDF completed to the fitted proxy) in the ``bookshelf_small``
scene 1 (boards and the shelf's sides: a cluttered scene), ``hybrid-jla`` mode, QP
projection on DAQP, the smooth GO signal, from the MBM requests' start. One rollout of
``--steps`` samples without early stop, a new random hand target every 250 steps (FK of a
uniform in-limit configuration whose hand lies in the shelf's box, so that many targets are
behind a board or inside a compartment).

Rows, all in this one run on this machine:

* **QP + collision rows** (``MultiReferential(..., projection="qp", collision=cm)``): each
  step = FK + Jacobian + both VITEs + the damper rows (the proxy pairs the travel bound
  cannot clear, evaluated with their exact Jacobians) + the QP with rows and bounds + the
  proof of the step on the exact model (``timing=True``: the controller's own per-step
  clock);
* **QP without rows**, the same targets: the same controller blind to the obstacles (the
  cost of the rows is the difference);
* **pink** 4.4 (where pin-pink installs): ``Configuration.update`` + ``solve_ik`` (a
  ``FrameTask`` on the hand position, gain 0.03 per step as in benchmarks/control.py,
  ``ConfigurationLimit``, DAQP through qpsolvers) with ``SelfCollisionBarrier`` over the
  same exact pairs (the Pinocchio GeometryModel of benchmarks/collision.py: the arm's meshes
  as convex hulls, the scene's primitives on the world frame, the pairs of the model; pink's
  barrier is for smooth convex shapes) + integration, timed step by step;
* **mink** (where it installs): ``solve_ik`` (the same ``FrameTask``, ``ConfigurationLimit``,
  ``VelocityLimit`` at the arm's limits, DAQP) with ``CollisionAvoidanceLimit`` over the same
  exact pairs (d_min = d_s = 1 cm, detection distance = d_i = 8 cm), on MuJoCo's import of the
  same URDF (its collision meshes, which MuJoCo collides as convex hulls) with the scene's
  primitives added as world geoms + ``integrate_inplace``, timed step by step. (MuJoCo
  Menagerie's Panda is not used: the ``mujoco-menagerie`` package downloads its models from
  GitHub at first use, which this offline machine cannot; the same URDF also keeps the arms
  identical.)

Per row: the median CPU time of a step (``time.thread_time``; for our controller a second,
identical rollout whose step clock reads it: less inflated by other jobs than the wall clock),
the step time median / mean / 90th percentile [µs] (wall clock), the mean CPU time per step
(``time.thread_time`` over the whole rollout, sample recording included), the steps taken, **steps in
contact** (the exact model, ``CollisionModel.in_collision_batch``, at 10 points of every
straight segment between samples: 10 × steps configurations), **limit violations** (samples
beyond a position limit or a velocity limit), the smallest exact clearance measured at the
samples (``CollisionModel.clearance``, every 10th sample), the targets reached (the hand
within 1 mm of the target at some sample before the next switch), the damper record (steps with a
row, proxy-pair evaluations per step, exact distances measured) and the status.

Second table: where the time of a step with rows goes, from a second rollout with the same
targets whose ``Damper.rows`` (the rows), ``RowsQP.solve`` (the QP with rows, verified) and
``Damper.admit`` (the proof of the step) are wrapped by a timer: median and mean per call,
calls, and the median CPU time of a call (``time.thread_time``: less inflated by other jobs; the
wrapping adds ~1 µs per call).

Prints Markdown tables (copied to benchmarks/control_collision.md).
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import platform
import time
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

import planner as pl
from planner.collision import Scene
from planner.collision.model import CollisionModel
from planner.control import MultiReferential, multireferential
from planner.control.damper import Damper
from planner.control.qp_rows import RowsQP

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "mbm" / "panda"
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # the MBM requests' start
EVERY = 250  # steps between target switches


def _panda():
    return pl.robots.from_urdf(
        DATA / "panda.urdf", tip="panda_hand", srdf=DATA / "panda.srdf", spheres=DATA / "panda_spherized.urdf"
    )


def _targets(arm, steps: int, seed: int) -> list[np.ndarray]:
    """Hand positions of uniform in-limit configurations whose hand is in the shelf's box."""
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while len(out) < steps // EVERY + 1:
        p = arm.position(rng.uniform(arm.lower, arm.upper))
        if 0.0 < p[0] < 1.0 and -1.2 < p[1] < -0.4 and 0.15 < p[2] < 0.65:
            out.append(p)
    return out


def _segments(Q: np.ndarray, points: int = 10) -> np.ndarray:
    """Every sample of Q (N, n) and ``points`` − 1 points inside each straight segment."""
    s = np.arange(points)[:, None, None] / points
    inner = Q[:-1][None] + s * np.diff(Q, axis=0)[None]
    return np.vstack([inner.reshape(-1, Q.shape[1]), Q[-1:]])


def _outcome(arm, cm, traj_q: np.ndarray, traj_qd: np.ndarray, targets, steps: int) -> dict:
    """Contacts (exact, resampled), limit violations, min clearance, targets reached."""
    contacts = np.asarray(cm.in_collision_batch(_segments(traj_q))).reshape(-1)
    inner = contacts[:-1].reshape(10, -1)  # [point, segment]
    position = np.any((traj_q < arm.lower) | (traj_q > arm.upper), axis=1)
    velocity = np.any(np.abs(traj_qd) > arm.v_max * (1 + 1e-9), axis=1)
    hand = np.array([arm.position(q) for q in traj_q])
    reached = 0
    for k in range(len(targets)):
        window = hand[EVERY * k : min(EVERY * (k + 1), steps) + 1]
        if len(window) and np.min(np.linalg.norm(window - targets[k], axis=1)) <= 1e-3:
            reached += 1
    return {
        "contact": int(np.count_nonzero(inner.any(axis=0))) + int(contacts[-1]),
        "limits": int(np.count_nonzero(position | velocity)),
        "clearance": min(cm.clearance(q) for q in traj_q[::10]),
        "reached": f"{reached}/{sum(EVERY * k < steps for k in range(len(targets)))}",
    }


def _run(arm, cm, targets, steps: int, rows: bool, *, cpu_clock: bool = True) -> dict:
    ctrl = MultiReferential(
        arm, "hybrid-jla", projection="qp", solver="daqp", go="smooth", collision=cm if rows else None
    )
    switches = [(EVERY * k, targets[k]) for k in range(1, len(targets)) if EVERY * k < steps]
    clock = time.thread_time()
    traj = ctrl.reach(READY, targets[0], steps=steps, switches=switches, stop=False, timing=True)
    cpu = (time.thread_time() - clock) / max(len(traj) - 1, 1) * 1e6
    step = traj.extras["step_time"][1:] * 1e6
    again = traj
    if cpu_clock:
        multireferential.time = SimpleNamespace(perf_counter=time.thread_time)  # the step clock on CPU
        try:
            again = ctrl.reach(READY, targets[0], steps=steps, switches=switches, stop=False, timing=True)
        finally:
            multireferential.time = time
    record = traj.info.get("collision") or {}
    return {
        "row": "QP (daqp) + collision rows" if rows else "QP (daqp), no rows",
        "cpu_median": float(np.median(again.extras["step_time"][1:])) * 1e6,
        "median": float(np.median(step)),
        "mean": float(np.mean(step)),
        "p90": float(np.percentile(step, 90)),
        "steps": len(traj) - 1,
        **_outcome(arm, cm, traj.q, traj.qd, targets, steps),
        "active": record.get("active_steps"),
        "evaluations": None if not record else record["evaluations"] / max(len(traj) - 1, 1),
        "exact": record.get("exact_checks"),
        "status": traj.info["status"],
        "cpu": cpu,
    }


def _pink(arm, cm, targets, steps: int) -> dict | None:
    """Run pink's FrameTask + ConfigurationLimit + SelfCollisionBarrier over the exact pairs."""
    try:
        import pink
        from pink.barriers import SelfCollisionBarrier
        from pink.limits import ConfigurationLimit
        from pink.tasks import FrameTask
    except ImportError:
        return None
    spec = importlib.util.spec_from_file_location("bench_collision", Path(__file__).parent / "collision.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    model, data, g, gd = module.peer_model(cm, "hull")
    barrier = SelfCollisionBarrier(n_collision_pairs=len(g.collisionPairs), d_min=0.01)
    limits = [ConfigurationLimit(model)]
    task = FrameTask(arm.tip, position_cost=1.0, orientation_cost=0.0, gain=0.03)
    q, dt = READY.copy(), 0.01
    configuration = pink.Configuration(model, data, q, collision_model=g, collision_data=gd)
    Q, V, times = [q.copy()], [np.zeros(arm.n)], []
    cpu = time.thread_time()
    cpus = []
    for k in range(steps):
        if k % EVERY == 0:
            task.set_target(pin.SE3(np.eye(3), targets[k // EVERY]))
        t0, c0 = time.perf_counter(), time.thread_time()
        configuration.update(q)
        v = pink.solve_ik(
            configuration, [task], dt, solver="daqp", limits=limits, barriers=[barrier], safety_break=False
        )
        q = pin.integrate(model, q, v * dt)
        cpus.append(time.thread_time() - c0)
        times.append(time.perf_counter() - t0)
        Q.append(q.copy())
        V.append(v)
    return _peer_row("pink SelfCollisionBarrier (daqp)", arm, cm, targets, cpu, cpus, times, Q, V)


def _peer_row(name, arm, cm, targets, cpu0, cpus, times, Q, V) -> dict:
    """The table row of a peer's rollout: step times [µs] (CPU from ``cpu0``), outcome."""
    steps = len(times)
    step = np.array(times) * 1e6
    return {
        "row": name,
        "cpu_median": float(np.median(cpus)) * 1e6,
        "median": float(np.median(step)),
        "mean": float(np.mean(step)),
        "p90": float(np.percentile(step, 90)),
        "cpu": (time.thread_time() - cpu0) / steps * 1e6,
        "steps": steps,
        **_outcome(arm, cm, np.array(Q), np.array(V), targets, steps),
        "active": None,
        "evaluations": None,
        "exact": None,
        "status": "",
    }


def _mujoco_model(cm):
    """The MBM Panda URDF in MuJoCo (collision meshes, convex as MuJoCo collides them) with the scene.

    Returns (model, geom pairs of the exact pairs: (arm body's geoms, object's or body's geoms)).
    """
    import mujoco

    urdf = (DATA / "panda.urdf").read_text()
    urdf = urdf.replace("package://meshes", str(DATA / "meshes"))
    options = '<mujoco><compiler discardvisual="true" fusestatic="false" strippath="false"/></mujoco>'
    head = urdf.index(">", urdf.index("<robot")) + 1
    spec = mujoco.MjSpec.from_string(urdf[:head] + options + urdf[head:])
    objects = []
    for k, obj in enumerate(cm.scene.objects):
        names = []
        for j, shape in enumerate(obj.shapes):
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, np.ascontiguousarray(shape.pose[:3, :3]).ravel())
            if shape.kind == "box":
                kind, size = mujoco.mjtGeom.mjGEOM_BOX, 0.5 * np.asarray(shape.dims)
            elif shape.kind == "cylinder":
                kind, size = mujoco.mjtGeom.mjGEOM_CYLINDER, [shape.dims[0], 0.5 * shape.dims[1], 0.0]
            else:
                raise ValueError(f"no MuJoCo geom for a {shape.kind} here")
            name = f"object{k}_{j}"
            spec.worldbody.add_geom(name=name, type=kind, size=size, pos=shape.pose[:3, 3], quat=quat)
            names.append(name)
        objects.append(names)
    model = spec.compile()
    body, geom = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
    body_geoms: dict[str, list[int]] = {}
    for g in range(model.ngeom):
        body_geoms.setdefault(mujoco.mj_id2name(model, body, model.geom_bodyid[g]), []).append(g)
    objects = [[mujoco.mj_name2id(model, geom, name) for name in names] for names in objects]
    pairs = []
    for pair in cm.pairs:
        side_b = objects[pair.b] if pair.kind == "world" else body_geoms[pair.names[1]]
        pairs.append((body_geoms[pair.names[0]], side_b))
    return model, pairs


def _mink(arm, cm, targets, steps: int) -> dict | None:
    """Run mink's FrameTask + ConfigurationLimit + CollisionAvoidanceLimit over the exact pairs."""
    try:
        import mink
    except ImportError:
        return None
    model, pairs = _mujoco_model(cm)
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict(zip(arm.joint_names, arm.v_max, strict=True))),
        mink.CollisionAvoidanceLimit(
            model, pairs, minimum_distance_from_collisions=0.01, collision_detection_distance=0.08
        ),
    ]
    task = mink.FrameTask("panda_hand", "body", position_cost=1.0, orientation_cost=0.0, gain=0.03)
    configuration = mink.Configuration(model, READY.copy())
    dt = 0.01
    Q, V, times = [READY.copy()], [np.zeros(arm.n)], []
    cpu, cpus = time.thread_time(), []
    for k in range(steps):
        if k % EVERY == 0:
            task.set_target(mink.SE3.from_translation(targets[k // EVERY]))
        t0, c0 = time.perf_counter(), time.thread_time()
        v = mink.solve_ik(configuration, [task], dt, solver="daqp", limits=limits)
        configuration.integrate_inplace(v, dt)
        cpus.append(time.thread_time() - c0)
        times.append(time.perf_counter() - t0)
        Q.append(configuration.q.copy())
        V.append(v)
    return _peer_row("mink CollisionAvoidanceLimit (daqp)", arm, cm, targets, cpu, cpus, times, Q, V)


def _breakdown(arm, cm, targets, steps: int) -> dict:
    """Median and mean wall time, median CPU time [µs] and calls of the rows, the QP and the proof."""
    spent: dict[str, list[float]] = {"Damper.rows": [], "RowsQP.solve": [], "Damper.admit": []}
    cpu: dict[str, list[float]] = {name: [] for name in spent}
    originals = {"Damper.rows": Damper.rows, "RowsQP.solve": RowsQP.solve, "Damper.admit": Damper.admit}

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.thread_time()
            out = fn(*args, **kwargs)
            cpu[name].append(time.thread_time() - c0)
            spent[name].append(time.perf_counter() - t0)
            return out

        return wrapper

    Damper.rows = timed("Damper.rows", Damper.rows)  # type: ignore[method-assign]
    RowsQP.solve = timed("RowsQP.solve", RowsQP.solve)  # type: ignore[method-assign]
    Damper.admit = timed("Damper.admit", Damper.admit)  # type: ignore[method-assign]
    try:
        _run(arm, cm, targets, steps, True, cpu_clock=False)
    finally:
        Damper.rows, RowsQP.solve, Damper.admit = originals.values()  # type: ignore[method-assign]
    return {
        k: (np.median(v) * 1e6, np.mean(v) * 1e6, np.median(cpu[k]) * 1e6, len(v))
        for k, v in spent.items()
        if v
    }


def main() -> None:
    """Run the workload and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--pink-steps", type=int, default=1000, help="pink's rollout (~65 ms a step)")
    args = parser.parse_args()
    arm = _panda()
    cm = CollisionModel(
        arm, Scene.from_moveit(DATA / "problems" / "bookshelf_small_panda" / "scene0001.yaml")
    )
    targets = _targets(arm, args.steps, args.seed)
    cm.in_collision(READY)  # compile and warm the kernels outside the timed runs
    rows = [_run(arm, cm, targets, args.steps, rows) for rows in (True, False)]
    warnings.simplefilter("ignore")  # qpsolvers' notes inside pink
    logging.disable(logging.WARNING)  # pink logs each configuration outside the limits
    peer = _pink(arm, cm, targets, min(args.pink_steps, args.steps))
    if peer is None:
        print("pin-pink is not installed: no pink row\n")
    else:
        rows.append(peer)
    peer = _mink(arm, cm, targets, args.steps)
    if peer is None:
        print("mink is not installed: no mink row\n")
    else:
        rows.append(peer)
    print(
        f"Panda, bookshelf_small scene 1 ({len(cm.proxy_pairs)} proxy pairs, {len(cm.pairs)} exact "
        f"pairs), hybrid-jla, {args.steps} steps, a target every {EVERY}; {platform.machine()}, "
        f"Python {platform.python_version()}\n"
    )
    print(
        "| controller | step CPU median [µs] | step median [µs] | step mean [µs] | step p90 [µs] "
        "| CPU / step [µs] | steps "
        "| steps in contact (exact, 10 points per segment) | limit violations | min exact clearance [m] "
        "| targets reached | steps with a row | pair evaluations / step | exact distances | status |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in rows:
        evals = "" if r["evaluations"] is None else f"{r['evaluations']:.0f}"
        print(
            f"| {r['row']} | {r['cpu_median']:.1f} | {r['median']:.1f} | {r['mean']:.1f} | {r['p90']:.1f} "
            f"| {r['cpu']:.1f} "
            f"| {r['steps']} | {r['contact']} | {r['limits']} | {r['clearance']:.4f} | {r['reached']} "
            f"| {r['active'] or ''} | {evals} | {r['exact'] if r['exact'] is not None else ''} "
            f"| {r['status']} |"
        )
    ratio, cpu_ratio = rows[0]["median"] / rows[1]["median"], rows[0]["cpu_median"] / rows[1]["cpu_median"]
    print(f"\nmedian ratio rows / no rows: {ratio:.2f} (CPU medians: {cpu_ratio:.2f})\n")
    print("| part of a step with rows | median [µs] | mean [µs] | CPU median [µs] | calls |")
    print("|---|---:|---:|---:|---:|")
    for name, (median, mean, cpu, calls) in _breakdown(arm, cm, targets, args.steps).items():
        print(f"| {name} | {median:.1f} | {mean:.1f} | {cpu:.1f} | {calls} |")


if __name__ == "__main__":
    main()
