"""An independent verifier of MotionBenchMaker answers written as ROS 2 JointTrajectory JSON.

Used by the tests and by ``benchmarks/mbm.py``; it shares no code with ``planner`` (neither
``planner.collision`` nor its readers): the arm comes from the URDF through Pinocchio's own
parser (``buildModelFromUrdf``, ``buildGeomFromUrdf`` with the collision meshes), the SRDF's
disabled pairs are removed by Pinocchio (``removeCollisionPairs``), the scene file and the
request are read with PyYAML, and every scene object is added as a coal primitive (box,
cylinder, sphere) at its pose.

What a trajectory must meet (the first failure is reported):

- the message: ``joint_names`` the arm's joints; ``points`` with ``positions``,
  ``velocities``, ``accelerations`` of n entries, ``time_from_start`` {sec, nanosec}
  strictly increasing from 0, at most 10 ms apart;
- it starts at the request's start state and ends at its goal (1e-6 rad), at rest (1e-6
  rad/s; the accelerations at the ends are not checked: a TOPP-RA timing brakes to a stop);
- **the motion a controller executes**: a ``joint_trajectory_controller`` given positions,
  velocities and accelerations interpolates each interval by the quintic Hermite polynomial
  matching them at both ends. That motion is resampled at most ``dt`` = 1 ms apart (every
  point included) and, at every sample:

  - the position limits of the URDF (within ``tol`` 1e-9 rad), the velocity limits of the
    URDF and the acceleration limits given (within a ratio of 1 + 1e-9);
  - no contact on the exact model: ``pinocchio.computeCollisions`` over the arm's self pairs
    (SRDF's and the scene's allowed pairs removed) and the arm against every scene object.

The contacts are found by ``computeCollisions`` through Pinocchio's broadphase (an AABB tree
over the same pairs). The clearance reported is the smallest exact distance
(``computeDistances``) at ``DISTANCE_POINTS`` of the points, evenly spread (a sample of the
motion, not a bound: mesh distances cost ~0.1 s per configuration).
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import yaml

#: [s] Largest spacing of the resampled motion.
DT = 1e-3
#: [s] Largest spacing of the written points (plus a nanosecond of rounding).
MAX_SPACING = 0.01 + 1e-9
#: Points (evenly spread, the ends included) at which the exact distance is computed.
DISTANCE_POINTS = 25
#: Tolerances: positions [rad] to the limits, rate ratios, end states [rad, rad/s, rad/s²].
POSITION_TOL = 1e-9
RATIO_TOL = 1e-9
END_TOL = 1e-6


# -- the scene and the request, read with PyYAML ------------------------------------------


def _rotation(quat) -> np.ndarray:
    x, y, z, w = (float(v) for v in quat)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _vector(value, keys) -> list[float]:
    if isinstance(value, dict):
        return [float(value[k]) for k in keys]
    return [float(v) for v in value]


def read_scene(path: str) -> tuple[list[tuple[str, str, list[float], np.ndarray]], set[frozenset]]:
    """Return the scene's primitives (object id, type, MoveIt dimensions, pose 4×4) and allowed pairs."""
    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    shapes = []
    for obj in (data.get("world") or {}).get("collision_objects") or []:
        base = np.eye(4)
        if obj.get("pose"):
            base[:3, :3] = _rotation(_vector(obj["pose"]["orientation"], "xyzw"))
            base[:3, 3] = _vector(obj["pose"]["position"], "xyz")
        for prim, pose in zip(obj.get("primitives") or [], obj.get("primitive_poses") or [], strict=True):
            T = np.eye(4)
            T[:3, :3] = _rotation(_vector(pose["orientation"], "xyzw"))
            T[:3, 3] = _vector(pose["position"], "xyz")
            kind = prim["type"]
            kind = {1: "box", 2: "sphere", 3: "cylinder"}.get(kind, str(kind).lower())
            shapes.append((str(obj["id"]), kind, [float(d) for d in prim["dimensions"]], base @ T))
    allowed: set[frozenset] = set()
    acm = data.get("allowed_collision_matrix") or {}
    names = acm.get("entry_names") or []
    for i, row in enumerate(acm.get("entry_values") or []):
        values = row["enabled"] if isinstance(row, dict) else row
        for j, v in enumerate(values):
            if v and i != j:
                allowed.add(frozenset((names[i], names[j])))
    return shapes, allowed


def read_request(path: str) -> tuple[dict[str, float], dict[str, float]]:
    """Return {joint: value} of a MotionPlanRequest's start state and of its joint goal."""
    with open(path, encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    js = data["start_state"]["joint_state"]
    start = {str(n): float(v) for n, v in zip(js["name"], js["position"], strict=True)}
    goal = {
        str(c["joint_name"]): float(c["position"]) for c in data["goal_constraints"][0]["joint_constraints"]
    }
    return start, goal


# -- the exact model -------------------------------------------------------------------------


class ExactModel:
    """The arm's collision meshes (Pinocchio + coal from the URDF) against a scene's primitives.

    ``package://`` mesh paths are resolved in the URDF's folder and in ``package_dirs``.
    """

    def __init__(self, urdf: str, srdf: str, scene: str | None = None, *, package_dirs=()):
        import coal
        import pinocchio as pin

        self.pin = pin
        self.model = pin.buildModelFromUrdf(urdf)
        self.geom = pin.buildGeomFromUrdf(
            self.model,
            urdf,
            pin.GeometryType.COLLISION,
            package_dirs=[os.path.dirname(os.path.abspath(urdf)), *package_dirs],
        )
        robot = list(range(len(self.geom.geometryObjects)))
        self.geom.addAllCollisionPairs()
        pin.removeCollisionPairs(self.model, self.geom, srdf)
        link = {i: self.model.frames[self.geom.geometryObjects[i].parentFrame].name for i in robot}
        shapes, allowed = read_scene(scene) if scene else ([], set())
        for pair in list(self.geom.collisionPairs):
            if frozenset((link[pair.first], link[pair.second])) in allowed:
                self.geom.removeCollisionPair(pair)
        for k, (name, kind, dims, T) in enumerate(shapes):
            if kind == "box":
                shape = coal.Box(*dims)
            elif kind == "cylinder":
                shape = coal.Cylinder(dims[1], dims[0])  # MoveIt [height, radius]
            elif kind == "sphere":
                shape = coal.Sphere(dims[0])
            else:
                raise ValueError(f"{scene}: primitive {kind!r} not handled by the verifier")
            placement = pin.SE3(T[:3, :3], T[:3, 3])
            obj = pin.GeometryObject(f"scene_{k}_{name}", 0, 0, placement, shape)
            g = self.geom.addGeometryObject(obj)
            for i in robot:
                if frozenset((link[i], name)) not in allowed:
                    self.geom.addCollisionPair(pin.CollisionPair(i, g))
        self.data = self.model.createData()
        self.gdata = pin.GeometryData(self.geom)
        # the broadphase (AABB tree) skips the pairs whose boxes are apart; it checks the same
        # active pairs of the geometry model as the plain loop
        self.broadphase = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
            self.model, self.geom, self.gdata
        )
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.velocity = self.model.velocityLimit.copy()
        self.joint_names = [
            self.model.names[j] for j in range(1, self.model.njoints) if self.model.nqs[j] == 1
        ]
        self.pairs = len(self.geom.collisionPairs)

    def coordinates(self, names) -> np.ndarray:
        """Return the model coordinate (index into q) of each joint in ``names`` (KeyError if unknown).

        The model's other joints (a Panda's fingers, where a trajectory leaves them out) stay
        at 0, as the planner locks them.
        """
        index = {self.model.names[j]: self.model.idx_qs[j] for j in range(1, self.model.njoints)}
        return np.array([index[n] for n in names], dtype=int)

    def full(self, Q: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """Return model configurations (M, nq): Q's columns at ``columns``, every other coordinate 0."""
        out = np.zeros((Q.shape[0], self.model.nq))
        out[:, columns] = Q
        return out

    def collides(self, q: np.ndarray) -> bool:
        """Return whether any checked pair is in contact at the model configuration q."""
        return bool(self.pin.computeCollisions(self.model, self.data, self.broadphase, q, True))

    def first_contact(self, q: np.ndarray) -> str:
        """Return the names of the pair in contact at q (after :meth:`collides` found one)."""
        self.pin.computeCollisions(self.model, self.data, self.geom, self.gdata, q, False)
        for k, res in enumerate(self.gdata.collisionResults):
            if res.isCollision():
                p = self.geom.collisionPairs[k]
                names = self.geom.geometryObjects[p.first].name, self.geom.geometryObjects[p.second].name
                return " and ".join(names)
        return "?"

    def distance(self, q: np.ndarray) -> float:
        """Return the smallest exact distance over the checked pairs at q [m] (≤ 0 in contact)."""
        self.pin.computeDistances(self.model, self.data, self.geom, self.gdata, q)
        return float(min(r.min_distance for r in self.gdata.distanceResults))


# -- the executed motion: quintic Hermite between points -----------------------------------


def quintic_coefficients(h, p0, v0, a0, p1, v1, a1) -> np.ndarray:
    """Return c (6, ...) of p(s) = Σ c_i s^i on [0, h] matching p, p', p'' at both ends."""
    d = p1 - p0 - v0 * h - 0.5 * a0 * h**2
    e = v1 - v0 - a0 * h
    f = a1 - a0
    c3 = (10 * d - 4 * e * h + 0.5 * f * h**2) / h**3
    c4 = (-15 * d + 7 * e * h - f * h**2) / h**4
    c5 = (6 * d - 3 * e * h + 0.5 * f * h**2) / h**5
    return np.stack([p0, v0, 0.5 * a0, c3, c4, c5])


def resample(t, Q, V, A, dt: float = DT):
    """Return the quintic Hermite motion of points (t (N,), Q, V, A (N, n)) at ≤ dt spacing.

    (times (M,), q, qd, qdd (M, n)), every point's time among the samples.
    """
    times, qs, vs, accs = [], [], [], []
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        m = max(1, int(np.ceil(h / dt - 1e-9)))
        s = np.linspace(0.0, h, m + 1)[:-1, None]
        c = quintic_coefficients(h, Q[k], V[k], A[k], Q[k + 1], V[k + 1], A[k + 1])
        times.append(t[k] + s[:, 0])
        qs.append(sum(c[i] * s**i for i in range(6)))
        vs.append(sum(i * c[i] * s ** (i - 1) for i in range(1, 6)))
        accs.append(sum(i * (i - 1) * c[i] * s ** (i - 2) for i in range(2, 6)))
    times.append(t[-1:])
    qs.append(Q[-1:])
    vs.append(V[-1:])
    accs.append(A[-1:])
    return np.concatenate(times), np.concatenate(qs), np.concatenate(vs), np.concatenate(accs)


def squared_jerk(t, Q, V, A) -> float:
    """Return ∫ ‖q⃛‖² dt [rad²/s⁵] of the quintic Hermite motion through the points (exact)."""
    nodes, weights = np.polynomial.legendre.leggauss(3)  # exact for the degree-4 integrand
    total = 0.0
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        c = quintic_coefficients(h, Q[k], V[k], A[k], Q[k + 1], V[k + 1], A[k + 1])
        for x, w in zip(nodes, weights, strict=True):
            s = 0.5 * h * (x + 1)
            j = 6 * c[3] + 24 * c[4] * s + 60 * c[5] * s**2
            total += 0.5 * h * w * float(j @ j)
    return total


# -- the verdict ----------------------------------------------------------------------------


@dataclasses.dataclass
class Verdict:
    """The verifier's answer: ``ok``, or the first ``failure``; measures of the motion.

    ``limit_violations`` counts the samples outside a limit; ``contact`` whether any sample is in
    contact (both are looked for in full; ``failure`` is the earliest).
    """

    ok: bool
    failure: str | None = None
    samples: int = 0
    duration: float = 0.0
    min_distance: float | None = None
    velocity_ratio: float = 0.0
    acceleration_ratio: float | None = None
    squared_jerk: float | None = None
    path_length: float | None = None
    limit_violations: int = 0
    contact: bool = False


def points_of(message: dict) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (joint names, t (N,), Q, V, A (N, n)) of a JointTrajectory message as JSON data."""
    names = [str(n) for n in message["joint_names"]]
    pts = message["points"]
    t = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in pts])
    Q, V, A = (
        np.array([p[key] for p in pts], dtype=float) for key in ("positions", "velocities", "accelerations")
    )
    return names, t, Q, V, A


def verify_message(
    message: dict, exact: ExactModel, start: dict, goal: dict, *, a_max=None, dt: float = DT
) -> Verdict:
    """Check one JointTrajectory (JSON data) against the exact model, the limits, the request."""
    names, t, Q, V, A = points_of(message)
    n = len(names)
    if len(set(names)) != n or not set(names) <= set(exact.joint_names):
        return Verdict(False, f"joint_names {names} are not distinct joints of the arm {exact.joint_names}")
    if len(t) < 2 or Q.shape != (len(t), n) or V.shape != Q.shape or A.shape != Q.shape:
        return Verdict(False, f"points: expected ≥ 2 points of {n} positions, velocities, accelerations")
    steps = np.diff(t)
    if t[0] != 0.0 or np.any(steps <= 0) or np.max(steps) > MAX_SPACING:
        return Verdict(
            False, f"time_from_start: not increasing from 0 by ≤ 10 ms (largest step {np.max(steps):.6g} s)"
        )
    columns = exact.coordinates(names)
    missing = [j for j in names if j not in start or j not in goal]
    if missing:
        return Verdict(False, f"the request has no start or goal for {missing}")
    q0 = np.array([start[j] for j in names])
    qg = np.array([goal[j] for j in names])
    ends = {
        "start position": np.max(np.abs(Q[0] - q0)),
        "goal position": np.max(np.abs(Q[-1] - qg)),
        "start velocity": np.max(np.abs(V[0])),
        "end velocity": np.max(np.abs(V[-1])),
    }
    for what, err in ends.items():
        if not err <= END_TOL:
            return Verdict(False, f"the {what} is {err:.3g} off")
    ts, qs, vs, accs = resample(t, Q, V, A, dt)
    verdict = Verdict(True, samples=len(ts), duration=float(t[-1]))
    verdict.squared_jerk = squared_jerk(t, Q, V, A)
    verdict.path_length = float(np.sum(np.linalg.norm(np.diff(qs, axis=0), axis=1)))
    below = qs < exact.lower[columns] - POSITION_TOL
    above = qs > exact.upper[columns] + POSITION_TOL
    vratio = np.abs(vs) / exact.velocity[columns]
    verdict.velocity_ratio = float(np.max(vratio))
    over = vratio > 1 + RATIO_TOL
    if a_max is not None:
        aratio = np.abs(accs) / np.broadcast_to(np.asarray(a_max, dtype=float), (n,))
        verdict.acceleration_ratio = float(np.max(aratio))
        over |= aratio > 1 + RATIO_TOL
    bad = below | above | over
    verdict.limit_violations = int(np.count_nonzero(np.any(bad, axis=1)))
    failures = []
    if verdict.limit_violations:
        k, j = np.argwhere(bad)[0]
        what = "position" if below[k, j] or above[k, j] else "velocity or acceleration"
        failures.append((ts[k], f"{names[j]} leaves its {what} limit at t = {ts[k]:.4f} s"))
    configurations = exact.full(qs, columns)
    for k in range(len(ts)):
        if exact.collides(configurations[k]):
            failures.append(
                (ts[k], f"contact at t = {ts[k]:.4f} s: {exact.first_contact(configurations[k])}")
            )
            verdict.contact = True
            break
    sample = np.unique(np.linspace(0, len(t) - 1, DISTANCE_POINTS).round().astype(int))
    verdict.min_distance = min(exact.distance(q) for q in exact.full(Q[sample], columns))
    if failures:
        verdict.ok = False
        verdict.failure = min(failures)[1]
    return verdict


def verify_file(path, problem_dir, exact: ExactModel, *, a_max=None, dt: float = DT) -> Verdict:
    """Verify ``OUT/<scenario>/NNNN.json`` against ``problem_dir/<scenario>/requestNNNN.yaml``.

    ``exact`` must be the model of the same scene (:class:`ExactModel`). A file whose
    ``planner.status`` is not "solved" is a failure with its reason.
    """
    with open(path, encoding="utf-8") as fh:
        message = json.load(fh)
    status = message["planner"]["status"]
    if status != "solved":
        return Verdict(False, f"not solved: {status}: {message['planner'].get('reason')}")
    scenario = os.path.basename(os.path.dirname(os.path.abspath(path)))
    number = os.path.splitext(os.path.basename(path))[0]
    start, goal = read_request(os.path.join(problem_dir, scenario, f"request{number}.yaml"))
    return verify_message(message, exact, start, goal, a_max=a_max, dt=dt)
