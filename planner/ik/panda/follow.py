"""Joint trajectories of the Panda from hand pose paths, with branch continuity.

Sample i is the exact solution nearest to sample i − 1,

    q_i = argmin_q ‖q − q_{i−1}‖²   subject to  K(q) = T_i, limits     (PandaIK.nearest),

which continues the previous branch and q7 when the step is small. It is accepted when
‖q_i − q_{i−1}‖ ≤ r = 5 δ + 0.01 rad, δ = ‖J(q_{i−1})⁺ e‖ the least joint step that moves
the hand from T_{i−1} to T_i to first order (e = (Δp [m], log(R_i R_{i−1}ᵀ) [rad]); J the
6×7 Jacobian, world-aligned). Otherwise the pose segment T_{i−1} → T_i (position linear,
rotation geodesic) is tracked in 2, 4, …, 256 sub-steps with the same rule; a tracked
sequence that passes is continuous (a fast but connected move, e.g. near a singularity)
and gives q_i. When none passes, the limits cut the curve of solutions: sample i jumps to
the global nearest, recorded in ``info["jumps"]``.
"""

from __future__ import annotations

import math

import numpy as np

from planner._checks import MAX_DT, MAX_MAGNITUDE, MIN_DT, as_matrix, as_pose, check_positive
from planner.errors import InvalidInput, SolverError, Unreachable
from planner.trajectory import Trajectory

__all__ = ["follow"]

_STEP_FACTOR = 5.0
_STEP_FLOOR = 0.01  # rad
_MAX_SUBSTEPS = 256


def follow(ik, Ts, *, q0=None, dt: float = 0.01) -> Trajectory:
    """Exact, continuous joint trajectory for hand poses Ts (N, 4, 4).

    Parameters
    ----------
    ik : PandaIK
    Ts : array (N, 4, 4)
        Hand poses in the base frame, one per sample, entries within ±MAX_MAGNITUDE (1e6 m).
    q0 : array (7,), optional
        Sample 0 is the solution of T_0 nearest to it (default: mid-range).
    dt : float
        Sample period [s]: the trajectory's t = i·dt, within [MIN_DT, MAX_DT] = [1e-6, 10].

    Returns
    -------
    Trajectory
        q (N, 7) exact at every sample; ``info["jumps"]`` lists the samples where no solution
        continues the previous one (index, joint step [rad], q7 and branch before and after);
        ``extras["branch"]`` (N, 1) is each sample's branch and ``extras["q7"]`` its q7.

    Raises
    ------
    Unreachable
        With ``index`` = the first sample that has no solution within the limits.
    """
    Ts = as_matrix(Ts, (-1, 4, 4), "Ts", bound=MAX_MAGNITUDE)
    if Ts.shape[0] < 1:
        raise InvalidInput("Ts must hold at least one pose, shape (N, 4, 4) with N ≥ 1")
    dt = check_positive(dt, "dt [s]", min=MIN_DT, max=MAX_DT)
    poses = [as_pose(Ts[i], f"Ts[{i}]") for i in range(Ts.shape[0])]
    n = len(poses)
    ref = 0.5 * (ik.lower + ik.upper) if q0 is None else ik.arm.check_q(q0, "q0")
    q = np.empty((n, 7))
    branch = np.empty((n, 1))
    jumps = []
    for i, T in enumerate(poses):
        try:
            if i == 0:
                q[0], b, _, _ = ik._nearest(T, ref, np.ones(7))
                branch[0, 0] = b
                continue
            cand, b, t, _ = ik._nearest(T, q[i - 1], np.ones(7))
        except Unreachable as exc:
            raise Unreachable(f"hand pose {i} of the trajectory: {exc}", index=i) from None
        if np.linalg.norm(cand - q[i - 1]) <= _radius(ik, q[i - 1], poses[i - 1], T):
            q[i], branch[i, 0] = cand, b
            continue
        tracked = _track(ik, q[i - 1], poses[i - 1], T)
        if tracked is not None:
            q[i], branch[i, 0] = tracked
            continue
        jumps.append(
            {
                "index": i,
                "step": float(np.linalg.norm(cand - q[i - 1])),
                "q7_before": float(q[i - 1, 6]),
                "q7_after": float(cand[6]),
                "branch_before": int(branch[i - 1, 0]),
                "branch_after": int(b),
                "reason": "no solution continues the previous sample: the joint limits cut its curve",
            }
        )
        q[i], branch[i, 0] = cand, b
    ok = ik._passes(np.array(poses), q[:, None])[:, 0]
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise SolverError(
            f"follow: sample {i}, q = {np.round(q[i], 12).tolist()}, fails its check (forward "
            "kinematics misses the pose, or a joint is outside its limits); it is not returned"
        )
    info = {"method": "PandaIK.follow", "jumps": jumps}
    extras = {"branch": branch, "q7": q[:, 6:7].copy()}
    return Trajectory(np.arange(n) * dt, q, arm=ik.arm, info=info, extras=extras)


def _track(ik, q_prev, T_a, T_b):
    """(q, branch) at T_b reached from q_prev at T_a by sub-steps each within its radius, or None."""
    rv = _log_rotation(T_b[:3, :3] @ T_a[:3, :3].T)
    k = 2
    while k <= _MAX_SUBSTEPS:
        q_c, T_c, b, ok = q_prev, T_a, None, True
        for j in range(1, k + 1):
            u = j / k
            T_n = T_b if j == k else _interpolate(T_a, T_b, rv, u)
            try:
                q_n, b, _, _ = ik._nearest(T_n, q_c, np.ones(7))
            except Unreachable:
                ok = False
                break
            if np.linalg.norm(q_n - q_c) > _radius(ik, q_c, T_c, T_n):
                ok = False
                break
            q_c, T_c = q_n, T_n
        if ok:
            return q_c, b
        k *= 4
    return None


def _radius(ik, q, T_a, T_b) -> float:
    """Return the radius r = 5 ‖J(q)⁺ e‖ + 0.01 rad for the pose step T_a → T_b."""
    e = np.empty(6)
    e[:3] = T_b[:3, 3] - T_a[:3, 3]
    e[3:] = _log_rotation(T_b[:3, :3] @ T_a[:3, :3].T)
    J = ik.arm.jacobian(q)
    step = np.linalg.lstsq(J, e, rcond=None)[0]
    return _STEP_FACTOR * float(np.linalg.norm(step)) + _STEP_FLOOR


def _interpolate(T_a, T_b, rv, u: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _exp_rotation(u * rv) @ T_a[:3, :3]
    T[:3, 3] = T_a[:3, 3] + u * (T_b[:3, 3] - T_a[:3, 3])
    return T


def _log_rotation(R) -> np.ndarray:
    """Rotation vector ω (3,) [rad], R = exp([ω]×), |ω| ≤ π."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def _exp_rotation(w) -> np.ndarray:
    """R = exp([ω]×) (3, 3) (Rodrigues)."""
    phi = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if phi < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + (math.sin(phi) / phi) * K + ((1.0 - math.cos(phi)) / phi**2) * (K @ K)
