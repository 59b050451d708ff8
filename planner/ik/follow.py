"""Joint trajectories from hand trajectories (Asfour & Dillmann, Section V and Fig. 8).

For hand poses T_0 … T_{N−1} (an object trajectory), sample i gets the exact solution

    q_i = argmin_q ‖q − q_{i−1}‖² + μ Σ_{j≤4} (q_j − h_{i,j})²    subject to  K(q) = T_i, limits,

with h_i the Soechting & Flanders posture of T_i (μ = ``pull``, 0 when
``humanlike=False``), searched on the branch σ and within the θ1 interval the previous
sample lies in: continuity, no branch flip, a slow drift towards the human-like posture.
The sum of the two squares is one weighted distance to the blend
c = (q_{i−1} + μ h_i) / (1 + μ) with weights 1 + μ (joints 1–4) and 1 (joints 5–7), so
each sample is one :meth:`ArmarIK.nearest`-type 1-D minimization. When the previous
interval has closed (the limits cut the path of the redundancy), the trajectory jumps
to the globally nearest solution and says so in ``info["jumps"]``.
"""

from __future__ import annotations

import numpy as np

from planner._checks import as_matrix
from planner.errors import InvalidInput, Unreachable
from planner.trajectory import Trajectory

__all__ = ["follow", "HUMANLIKE_WEIGHTS"]

HUMANLIKE_WEIGHTS = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
# rad: an interval of the same branch whose closest point is this near the previous θ1
# continues it (interval ends move with the pose); farther is a jump across a gap
_CONTINUE_GAP = 0.05


def follow(ik, Ts, *, q0=None, humanlike: bool = True, pull: float = 0.1, dt: float = 0.01) -> Trajectory:
    """Exact, continuous joint trajectory for hand poses Ts (N, 4, 4).

    Parameters
    ----------
    ik : ArmarIK
    Ts : array (N, 4, 4)
        Hand poses in the base frame, one per sample.
    q0 : array (7,), optional
        Configuration to start from: sample 0 is the solution of T_0 nearest to it.
        Default: the human-like solution of T_0 (or the one nearest mid-range when
        ``humanlike=False``).
    humanlike : bool
        Pull every sample towards the Soechting & Flanders posture with weight ``pull``.
    pull : float
        μ ≥ 0 above.
    dt : float
        Sample period [s]: the trajectory's t = i·dt.

    Returns
    -------
    Trajectory
        q (N, 7) exact at every sample; ``info["jumps"]`` lists the samples where the
        solution had to leave its θ1 interval or branch (index, θ1 before and after,
        σ before and after); ``extras["sigma"]`` (N, 1) is the branch of every sample
        and, with ``humanlike``, ``extras["wrist_miss"]`` (N, 1) the model's wrist miss [m].

    Raises
    ------
    Unreachable
        With ``index`` = the first sample that has no solution within the limits.
    """
    Ts = as_matrix(Ts, (-1, 4, 4), "Ts")
    if Ts.shape[0] < 1:
        raise InvalidInput("Ts must hold at least one pose, shape (N, 4, 4) with N ≥ 1")
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidInput(f"dt must be a positive time step in seconds, got {dt!r}")
    if not (np.isfinite(pull) and pull >= 0):
        raise InvalidInput(f"pull must be ≥ 0, got {pull!r}")
    mu = float(pull) if humanlike else 0.0
    n = Ts.shape[0]
    poses = [ik._pose(Ts[i], f"Ts[{i}]") for i in range(n)]
    q = np.empty((n, 7))
    sigma = np.empty((n, 1))
    miss = np.empty((n, 1))
    jumps = []
    wts = np.ones(7) + mu * HUMANLIKE_WEIGHTS
    s_prev = th_prev = None
    for i, T in enumerate(poses):
        sc = ik.scan(T)
        if not (sc.branch_intervals[0] or sc.branch_intervals[1]):
            raise Unreachable(f"hand pose {i} of the trajectory: {ik.why_unreachable(T)}", index=i)
        h = np.zeros(7)
        if humanlike:
            post = ik.humanlike_posture(T)
            h[:4] = post.q_model
            miss[i, 0] = post.wrist_miss
        if i == 0:
            if q0 is not None:
                ref, w0 = ik.arm.check_q(q0, "q0"), np.ones(7)
            elif humanlike:
                ref, w0 = h, HUMANLIKE_WEIGHTS
            else:
                ref, w0 = 0.5 * (ik.lower + ik.upper), np.ones(7)
            q[0], s_prev, th_prev = ik._nearest_in(sc, T, ref, w0)
        else:
            ref = (q[i - 1] + mu * HUMANLIKE_WEIGHTS * h) / wts
            ivs = sc.branch_intervals[s_prev]
            gaps = [max(iv[0] - th_prev, th_prev - iv[1], 0.0) for iv in ivs]
            if gaps and min(gaps) <= _CONTINUE_GAP:
                iv = ivs[int(np.argmin(gaps))]
                q[i], s_new, th_new = ik._nearest_in(sc, T, ref, wts, restrict=(s_prev, iv[0], iv[1]))
            else:
                q[i], s_new, th_new = ik._nearest_in(sc, T, ref, wts)
                jumps.append(
                    {
                        "index": i,
                        "theta1_before": th_prev,
                        "theta1_after": th_new,
                        "sigma_before": 1 if s_prev == 0 else -1,
                        "sigma_after": 1 if s_new == 0 else -1,
                        "step": float(np.linalg.norm(q[i] - q[i - 1])),
                        "reason": "the feasible theta1 interval of the previous sample closed",
                    }
                )
            s_prev, th_prev = s_new, th_new
        sigma[i, 0] = 1.0 if s_prev == 0 else -1.0
    extras = {"sigma": sigma}
    if humanlike:
        extras["wrist_miss"] = miss
    info = {"method": "ArmarIK.follow", "humanlike": bool(humanlike), "pull": mu, "jumps": jumps}
    return Trajectory(np.arange(n) * dt, q, arm=ik.arm, info=info, extras=extras)
