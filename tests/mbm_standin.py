"""A stand-in for ``planner.plan`` in the MotionBenchMaker runner's tests (not a planner).

The straight line from start to goal, timed as four equal pieces of constant jerk ±J per
joint (rest to rest, zero acceleration at both ends): s(t) rises 0 → 1 with peak speed 2/T
and peak acceleration 8/T², so T = max_j max(2 |Δ_j| / v_j, √(8 |Δ_j| / a_j)). It refuses
(NotConverged) a line that meets an obstacle at any of its samples 1 ms apart, which is most
MotionBenchMaker problems; its ``min_clearance`` is the smallest sampled clearance (not a
proven bound: this is only the runner's test double).
"""

from __future__ import annotations

import numpy as np

from planner.collision.model import CollisionModel
from planner.errors import InfeasibleProblem, NotConverged
from planner.polynomial import KnotStates
from planner.trajectory import Trajectory


def straight_plan(arm, scene, start, goal, *, time_limit=60.0, seed=0, margin=0.0, a_max=None, j_max=None):
    """Return the straight-line motion of the module docstring, or raise as ``planner.plan`` would."""
    model = CollisionModel(arm, scene, margin=margin)
    for name, q in (("start", start), ("goal", goal)):
        if model.in_collision(q):
            raise InfeasibleProblem(f"the {name} configuration is in collision", status="in_collision")
    delta = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
    T = float(np.max(2 * np.abs(delta) / arm.v_max))
    if a_max is not None:
        T = max(T, float(np.max(np.sqrt(8 * np.abs(delta) / np.asarray(a_max)))))
    T = max(T, 1e-2)
    tau = T / 4
    J = 1.0 / (2 * tau**3)
    s = np.array([0.0, 1 / 12, 0.5, 11 / 12, 1.0])  # J τ³/6, J τ³, ... for J = 1/(2τ³)
    sd = np.array([0.0, J * tau**2 / 2, J * tau**2, J * tau**2 / 2, 0.0])
    sdd = np.array([0.0, J * tau, 0.0, -J * tau, 0.0])
    sj = np.array([J, -J, -J, J])
    knots = KnotStates(
        q=start + s[:, None] * delta,
        qd=sd[:, None] * delta,
        qdd=sdd[:, None] * delta,
        jerk=sj[:, None] * delta,
        duration=T,
    )
    t = knots.times
    traj = Trajectory(t, knots.q, qd=knots.qd, qdd=knots.qdd, cubic=knots)
    times = np.linspace(0.0, T, int(np.ceil(T / 1e-3)) + 1)
    q = traj.at(times)[0]
    hits = model.in_collision_batch(q)
    if np.any(hits):
        k = int(np.flatnonzero(hits)[0])
        raise NotConverged(f"the straight line meets an obstacle at t = {times[k]:.3f} s", status="collides")
    clearance = min(model.clearance(x) for x in q[:: max(1, len(q) // 50)])
    return Trajectory(
        t,
        knots.q,
        qd=knots.qd,
        qdd=knots.qdd,
        cubic=knots,
        info={"status": "straight", "min_clearance": clearance},
    )
