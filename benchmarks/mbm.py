"""MotionBenchMaker Panda problems: planner.plan against Drake KTO and OMPL RRT-Connect + TOPP-RA.

The same problems (``tests/data/mbm/panda/problems``, the first ``--per-scenario`` of each of the
7 scenarios), in the same run, one process (one core), every answer written as a ROS 2
JointTrajectory JSON (points ≤ 10 ms apart) and checked by the same independent verifier
(``tests/verify_mbm.py``: quintic Hermite between the points at 1 ms, Pinocchio + coal on the
URDF's meshes, the joint limits, the URDF's velocity limits and the Panda's acceleration limits):

- **ours**: ``planner.planning.mbm.run`` (``planner.plan``, velocity limits of the URDF,
  acceleration limits ``PANDA_A_MAX``);
- **ompl**: OMPL 2 RRT-Connect on the exact meshes (the verifier's own model as the validity
  checker, state validity resolution 0.5 % of the space's extent), ``simplifySolution``, then
  TOPP-RA (toppra 0.6) through the simplified waypoints (a cubic spline over the path
  parameter) under the same velocity and acceleration limits;
- **kto-line**, **kto-ours**: Drake's KinematicTrajectoryOptimization (a B-spline of 12 control
  points, order 4; duration and path length costs; position, velocity and acceleration bounds;
  rest at both ends) with MinimumDistanceLowerBoundConstraint (1 mm) at 25 path parameters,
  solved by ``pydrake.solvers.Solve`` (SNOPT in the wheel, ``KTO_MAJOR_ITERATIONS`` major
  iterations and the problem's time limit for each solve), seeded with the straight line in
  joint space (first solved without the obstacles, Drake's recipe) or with the path of our
  answer.

Planning time: the wall time of the method's call (ours: ``planner.plan`` with its collision
model's construction; OMPL: RRT-Connect + simplification + TOPP-RA; KTO: building the program
and solving it; the plant and scene loading are not counted). Squared jerk ∫ ‖q⃛‖² dt of the
executed (quintic) motion, compared at equal motion time: J scales as T⁻⁵ under a uniform
time scaling, so each answer's J is rescaled to our duration on the same problem,
J·(T/T_ours)⁵.

Run: ``python benchmarks/mbm.py [--per-scenario N] [--time-limit S] [--methods ours,ompl,...]``
(from the repository root); writes ``benchmarks/mbm.md``'s tables to stdout and the answers
under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import verify_mbm as verify  # noqa: E402

DATA = ROOT / "tests" / "data" / "mbm" / "panda"
URDF, SRDF, SPHERES = DATA / "panda.urdf", DATA / "panda.srdf", DATA / "panda_spherized.urdf"
PROBLEMS = DATA / "problems"
#: Franka Panda joint acceleration limits [rad/s²] (datasheet).
PANDA_A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
METHODS = ("ours", "ompl", "kto-line", "kto-ours")
#: SNOPT's major iterations per KTO solve (its "Time limit" option was not honoured in a trial:
#: a solve ran 132 s with a 20 s limit); SNOPT's default is 1000.
KTO_MAJOR_ITERATIONS = 150
#: TOPP-RA's grid over the path parameter (its limits hold at the grid points only).
TOPPRA_GRIDPOINTS = 1000


def _message(names, times, q, qd, qdd, planner: dict) -> dict:
    pts = []
    for k, t in enumerate(times):
        ns = int(round(t * 1e9))
        pts.append(
            {
                "positions": q[k].tolist(),
                "velocities": qd[k].tolist(),
                "accelerations": qdd[k].tolist(),
                "effort": [],
                "time_from_start": {"sec": ns // 10**9, "nanosec": ns % 10**9},
            }
        )
    return {"joint_names": list(names), "points": pts, "planner": planner}


def _grid(T: float) -> np.ndarray:
    return np.linspace(0.0, T, max(2, int(np.ceil(T / 0.0099)) + 1))


def _subset(src: Path, per: int) -> Path:
    """Copy the first ``per`` problems of each scenario into a temporary folder."""
    dst = Path(tempfile.mkdtemp(prefix="mbm-bench-"))
    for scenario in sorted(p.name for p in src.iterdir() if p.is_dir()):
        (dst / scenario).mkdir()
        requests = sorted(f for f in os.listdir(src / scenario) if re.fullmatch(r"request\d+\.yaml", f))
        for r in requests[:per]:
            number = r[len("request") : -len(".yaml")]
            for kind in ("request", "scene"):
                shutil.copy(src / scenario / f"{kind}{number}.yaml", dst / scenario)
    return dst


def _problems(folder: Path):
    for scenario in sorted(p.name for p in folder.iterdir() if p.is_dir()):
        for r in sorted(os.listdir(folder / scenario)):
            m = re.fullmatch(r"request(\d+)\.yaml", r)
            if m:
                yield scenario, m.group(1)


# -- OMPL RRT-Connect + simplification + TOPP-RA ---------------------------------------------


def ompl_plan(exact, names, q0, qg, *, time_limit: float, scale: float = 1.0):
    """Return (times, q, qd, qdd) of RRT-Connect + simplify + TOPP-RA, or raise RuntimeError."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    n = len(names)
    cols = exact.coordinates(names)
    lower, upper = exact.lower[cols], exact.upper[cols]
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for j in range(n):
        bounds.setLow(j, float(lower[j]))
        bounds.setHigh(j, float(upper[j]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    buf = np.zeros((1, n))

    def valid(state) -> bool:
        buf[0] = [state[j] for j in range(n)]
        return not exact.collides(exact.full(buf, cols)[0])

    ss.setStateValidityChecker(valid)
    ss.getSpaceInformation().setStateValidityCheckingResolution(0.005)
    start, goal = space.allocState(), space.allocState()
    for j in range(n):
        start[j], goal[j] = float(q0[j]), float(qg[j])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    if not ss.solve(time_limit) or not ss.haveExactSolutionPath():
        raise RuntimeError("RRT-Connect found no path within the time limit")
    ss.simplifySolution()
    path = ss.getSolutionPath()
    way = np.array([[path.getState(i)[j] for j in range(n)] for i in range(path.getStateCount())])
    keep = np.r_[True, np.linalg.norm(np.diff(way, axis=0), axis=1) > 1e-9]
    way = way[keep]
    if len(way) < 2:
        way = np.vstack([q0, qg])
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(way, axis=0), axis=1))]
    s /= s[-1]
    v, a = scale * exact.velocity[cols], scale * PANDA_A_MAX
    spline = ta.SplineInterpolator(s, way)
    cons = [
        constraint.JointVelocityConstraint(np.vstack([-v, v]).T),
        constraint.JointAccelerationConstraint(np.vstack([-a, a]).T),
    ]
    grid = np.linspace(0.0, 1.0, TOPPRA_GRIDPOINTS)
    instance = algo.TOPPRA(cons, spline, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    jt = instance.compute_trajectory(0.0, 0.0)
    if jt is None:
        raise RuntimeError("TOPP-RA found no parametrization")
    T = float(jt.duration)
    t = _grid(T)
    return t, jt(t), jt(t, 1), jt(t, 2)


# -- Drake KinematicTrajectoryOptimization ----------------------------------------------------


class DrakeScene:
    """The Panda (meshes of the URDF) and one scene's primitives in a Drake MultibodyPlant."""

    def __init__(self, scene_path: str, workdir: str):
        from pydrake.geometry import Box, CollisionFilterDeclaration, Cylinder, GeometrySet, Sphere
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
        from pydrake.systems.framework import DiagramBuilder

        text = URDF.read_text()
        text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
        text = text.replace("package://meshes/", f"{DATA / 'meshes'}/")
        urdf = os.path.join(workdir, "panda_collision.urdf")
        with open(urdf, "w", encoding="utf-8") as fh:
            fh.write(text)
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        Parser(plant).AddModels(urdf)
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0"))
        shapes, _ = verify.read_scene(scene_path)
        for k, (name, kind, dims, T) in enumerate(shapes):
            shape = {
                "box": lambda d: Box(*d),
                "cylinder": lambda d: Cylinder(d[1], d[0]),
                "sphere": lambda d: Sphere(d[0]),
            }[kind](dims)
            X = RigidTransform(RotationMatrix(T[:3, :3]), T[:3, 3])
            plant.RegisterCollisionGeometry(
                plant.world_body(), X, shape, f"{name}_{k}", CoulombFriction(0.9, 0.8)
            )
        plant.Finalize()
        manager = scene_graph.collision_filter_manager()
        for a, b in re.findall(r'<disable_collisions link1="([^"]+)" link2="([^"]+)"', SRDF.read_text()):
            ga = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(a))
            gb = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(b))
            if ga and gb:
                manager.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(ga), GeometrySet(gb)))
        self.plant = plant
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.names = [
            plant.get_joint(j).name()
            for j in plant.GetJointIndices()
            if plant.get_joint(j).num_positions() == 1
        ]


def kto_plan(
    ds: DrakeScene,
    q0,
    qg,
    *,
    time_limit: float,
    scale: float = 1.0,
    seed_path=None,
    control_points: int = 12,
    samples: int = 25,
):
    """Return (times, q, qd, qdd) of KTO with MinimumDistanceLowerBoundConstraint, or raise RuntimeError."""
    from pydrake.multibody.inverse_kinematics import MinimumDistanceLowerBoundConstraint
    from pydrake.planning import KinematicTrajectoryOptimization
    from pydrake.solvers import SnoptSolver, Solve, SolverOptions
    from pydrake.trajectories import BsplineTrajectory

    plant = ds.plant
    n = plant.num_positions()
    options = SolverOptions()
    options.SetOption(SnoptSolver.id(), "Time limit", float(time_limit))
    options.SetOption(SnoptSolver.id(), "Major iterations limit", KTO_MAJOR_ITERATIONS)
    trajopt = KinematicTrajectoryOptimization(n, control_points, spline_order=4)
    prog = trajopt.get_mutable_prog()
    trajopt.AddDurationCost(1.0)
    trajopt.AddPathLengthCost(1.0)
    trajopt.AddPositionBounds(plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits())
    v, a = scale * plant.GetVelocityUpperLimits(), scale * PANDA_A_MAX
    trajopt.AddVelocityBounds(-v, v)
    trajopt.AddAccelerationBounds(-a, a)
    trajopt.AddDurationConstraint(0.05, 20.0)
    trajopt.AddPathPositionConstraint(q0, q0, 0)
    trajopt.AddPathPositionConstraint(qg, qg, 1)
    zero = np.zeros(n)
    trajopt.AddPathVelocityConstraint(zero, zero, 0)
    trajopt.AddPathVelocityConstraint(zero, zero, 1)
    if seed_path is None:
        # Drake's tutorial recipe: solve without obstacles from the straight line, then add them
        guess = np.linspace(q0, qg, control_points)
        trajopt.SetInitialGuess(BsplineTrajectory(trajopt.basis(), [g.reshape(n, 1) for g in guess]))
        first = Solve(prog, solver_options=options)
        if first.is_success():
            trajopt.SetInitialGuess(trajopt.ReconstructTrajectory(first))
    else:
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(seed_path, axis=0), axis=1))]
        arc /= arc[-1]
        u = np.linspace(0, 1, control_points)
        guess = np.stack([np.interp(u, arc, seed_path[:, j]) for j in range(n)], axis=1)
        trajopt.SetInitialGuess(BsplineTrajectory(trajopt.basis(), [g.reshape(n, 1) for g in guess]))
    collision = MinimumDistanceLowerBoundConstraint(plant, 0.001, ds.plant_context, None, 0.01)
    for s in np.linspace(0, 1, samples):
        trajopt.AddPathPositionConstraint(collision, s)
    result = Solve(prog, solver_options=options)
    if not result.is_success():
        raise RuntimeError(f"KTO: {result.get_solver_id().name()} returned {result.get_solution_result()}")
    traj = trajopt.ReconstructTrajectory(result)
    T = float(traj.end_time() - traj.start_time())
    t = _grid(T)
    q = np.stack([traj.value(traj.start_time() + x).ravel() for x in t])
    qd = np.stack([traj.EvalDerivative(traj.start_time() + x, 1).ravel() for x in t])
    qdd = np.stack([traj.EvalDerivative(traj.start_time() + x, 2).ravel() for x in t])
    return t, q, qd, qdd


# -- the run ---------------------------------------------------------------------------------


def _verify(message, exact, start, goal):
    return verify.verify_message(message, exact, start, goal, a_max=PANDA_A_MAX)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-scenario", type=int, default=20)
    ap.add_argument("--time-limit", type=float, default=30.0)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--out", default=None, help="folder for the answers (default: a temporary one)")
    ap.add_argument(
        "--peer-scale",
        type=float,
        default=0.98,
        help="the peers plan to this fraction of the velocity and acceleration limits (default 0.98)",
    )
    ap.add_argument("--report", metavar="RECORDS", help="only print the tables of a saved records.json")
    args = ap.parse_args(argv)
    if args.report:
        saved = json.loads(Path(args.report).read_text())
        rows = {m: {tuple(k.split("/")): r for k, r in recs.items()} for m, recs in saved["rows"].items()}
        print(_report(rows, list(rows), saved["load"][0], saved["load"][1], saved["elapsed"], saved["args"]))
        return 0
    methods = args.methods.split(",")
    src = _subset(PROBLEMS, args.per_scenario)
    out = Path(args.out or tempfile.mkdtemp(prefix="mbm-answers-"))
    rows: dict = {m: {} for m in methods}  # method → {(scenario, number): record}
    start_load = os.getloadavg()
    clock = time.perf_counter()
    if "ours" in methods:
        from planner.planning import mbm

        res = mbm.run(
            src,
            robot=URDF,
            srdf=SRDF,
            spheres=SPHERES,
            out=out / "ours",
            a_max=PANDA_A_MAX,
            time_limit=args.time_limit,
        )
        for r in res.records:
            key = (r["scenario"], r["name"])
            path = out / "ours" / r["scenario"] / f"{r['name']}.json"
            rows["ours"][key] = {"time": r["planning_time_s"], "message": json.loads(path.read_text())}
    work = tempfile.mkdtemp(prefix="mbm-drake-")
    for scenario, number in _problems(src):
        key = (scenario, number)
        scene = str(src / scenario / f"scene{number}.yaml")
        exact = verify.ExactModel(str(URDF), str(SRDF), scene)
        start, goal = verify.read_request(str(src / scenario / f"request{number}.yaml"))
        names = [j for j in exact.joint_names]
        q0 = np.array([start[j] for j in names])
        qg = np.array([goal[j] for j in names])
        if "ompl" in methods:
            tick = time.perf_counter()
            try:
                t, q, qd, qdd = ompl_plan(
                    exact, names, q0, qg, time_limit=args.time_limit, scale=args.peer_scale
                )
                msg = _message(names, t, q, qd, qdd, {"status": "solved"})
            except RuntimeError as exc:
                msg = {
                    "joint_names": names,
                    "points": [],
                    "planner": {"status": "failed", "reason": str(exc)},
                }
            rows["ompl"][key] = {"time": time.perf_counter() - tick, "message": msg}
        kto = [m for m in methods if m.startswith("kto")]
        if kto:
            ds = DrakeScene(scene, work)
            for m in kto:
                seed = None
                if m == "kto-ours":
                    ours = rows.get("ours", {}).get(key)
                    if ours is None or not ours["message"]["points"]:
                        rows[m][key] = {
                            "time": None,
                            "message": {"points": [], "planner": {"status": "no seed"}},
                        }
                        continue
                    seed = np.array([p["positions"] for p in ours["message"]["points"]])
                tick = time.perf_counter()
                try:
                    t, q, qd, qdd = kto_plan(
                        ds, q0, qg, seed_path=seed, time_limit=args.time_limit, scale=args.peer_scale
                    )
                    msg = _message(ds.names, t, q, qd, qdd, {"status": "solved"})
                except RuntimeError as exc:
                    msg = {
                        "joint_names": ds.names,
                        "points": [],
                        "planner": {"status": "failed", "reason": str(exc)},
                    }
                rows[m][key] = {"time": time.perf_counter() - tick, "message": msg}
        for m in methods:
            rec = rows[m].get(key)
            if rec is None:
                continue
            msg = rec["message"]
            if msg.get("points") and msg["planner"]["status"] == "solved":
                v = _verify(msg, exact, start, goal)
                rec.update(
                    verified=v.ok,
                    failure=v.failure,
                    T=v.duration,
                    J=v.squared_jerk,
                    contact=v.contact,
                    limits=v.limit_violations > 0,
                    ratios=[v.velocity_ratio, v.acceleration_ratio],
                )
            else:
                rec.update(verified=False, failure=msg["planner"].get("reason"), T=None, J=None)
            print(
                f"{m:9s} {scenario}/{number}: {rec['verified']} {rec['time']} {rec['failure']}",
                file=sys.stderr,
                flush=True,
            )
    elapsed = time.perf_counter() - clock
    for m in methods:
        for r in rows[m].values():
            r["answered"] = bool(r["message"].get("points"))
    saved = {
        "rows": {
            m: {f"{k[0]}/{k[1]}": {x: y for x, y in r.items() if x != "message"} for k, r in rows[m].items()}
            for m in methods
        },
        "load": [start_load, os.getloadavg()],
        "elapsed": elapsed,
        "args": {
            "per_scenario": args.per_scenario,
            "time_limit": args.time_limit,
            "peer_scale": args.peer_scale,
        },
    }
    (out / "records.json").write_text(json.dumps(saved, indent=1))
    print(_report(rows, methods, start_load, os.getloadavg(), elapsed, saved["args"]))
    return 0


def _ratio(r, i: int) -> float | None:
    ratios = r.get("ratios") or []
    return ratios[i] if len(ratios) > i and ratios[i] is not None else None


def _report(rows, methods, load0, load1, elapsed, args: dict) -> str:
    keys = sorted({k for m in methods for k in rows[m]})
    lines = [
        f"Run: {len(keys)} problems ({args['per_scenario']} per scenario), time limit "
        f"{args['time_limit']:g} s, peers planned to {args['peer_scale']:g} × the rate limits, "
        f"{elapsed:.0f} s in all; load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the "
        "end (2 cores).",
        "",
        "| method | verified | answered | contact-free | within limits | planning median [s] "
        "| p95 [s] | motion T median [s] | peak v/v_max median | peak a/a_max median |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in methods:
        recs = [rows[m][k] for k in keys if k in rows[m]]
        ok = [r for r in recs if r["verified"]]
        answered = [r for r in recs if r.get("answered")]
        free = sum(not r.get("contact", True) for r in answered)
        within = sum(not r.get("limits", True) for r in answered)
        times = np.array([r["time"] for r in recs if r["time"] is not None])
        T = np.array([r["T"] for r in ok])
        vr = np.array([x for x in (_ratio(r, 0) for r in answered) if x is not None])
        ar = np.array([x for x in (_ratio(r, 1) for r in answered) if x is not None])
        cells = [
            f"{len(ok)}/{len(recs)}",
            str(len(answered)),
            str(free),
            str(within),
            *(
                f"{f(x):.3g}" if x.size else "-"
                for f, x in ((np.median, times), (_p95, times), (np.median, T))
            ),
            *(f"{np.median(x):.4g}" if x.size else "-" for x in (vr, ar)),
        ]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Squared jerk at equal motion time: each answer's J rescaled to our duration on the same "
        "problem, J·(T/T_ours)⁵ (a uniform time scaling, which changes the rates but not the "
        "path), as a ratio to ours (> 1: ours is smoother); on the problems where ours is "
        "verified and the peer's answer is contact-free (its rate limits aside), and on those "
        "both verified.",
        "",
        "| peer | ours verified, peer contact-free | median J_peer/J_ours | ours lower on "
        "| both verified | median J_peer/J_ours | peer only verified | ours only verified |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m in methods:
        if m == "ours":
            continue
        free, both, peer_only, ours_only = [], [], 0, 0
        for k in keys:
            a, b = rows["ours"].get(k), rows[m].get(k)
            if a is None or b is None:
                continue
            ratio = None
            if a["verified"] and b.get("answered") and b.get("contact") is False:
                ratio = b["J"] * (b["T"] / a["T"]) ** 5 / a["J"]
                free.append(ratio)
            if a["verified"] and b["verified"]:
                both.append(ratio)
            elif b["verified"]:
                peer_only += 1
            elif a["verified"]:
                ours_only += 1
        f, g = np.array(free), np.array(both, dtype=float)
        lines.append(
            f"| {m} | {f.size} | {f'{np.median(f):.3g}' if f.size else '-'} | "
            f"{f'{np.mean(f > 1):.0%}' if f.size else '-'} | {g.size} | "
            f"{f'{np.median(g):.3g}' if g.size else '-'} | {peer_only} | {ours_only} |"
        )
    lines += ["", "Failures:", ""]
    for m in methods:
        for k in keys:
            r = rows[m].get(k)
            if r is not None and not r["verified"]:
                lines.append(f"- {m} {k[0]}/{k[1]}: {r['failure']}")
    return "\n".join(lines)


def _p95(x: np.ndarray) -> float:
    return float(np.quantile(x, 0.95))


if __name__ == "__main__":
    sys.exit(main())
