"""Joint trajectories from hand trajectories (Asfour & Dillmann, Section V and Fig. 8).

For hand poses T_0 … T_{N−1} (an object trajectory), sample i gets the exact solution

    q_i = argmin_q ‖q − q_{i−1}‖² + μ Σ_{j≤4} (q_j − h_{i,j})²    subject to  K(q) = T_i, limits,

with h_i the Soechting & Flanders posture of T_i (μ = ``pull``, 0 when
``humanlike=False``), searched within the θ1 interval (of one branch σ) that continues
the one the previous sample lies in: continuity, and a slow drift towards the
human-like posture. The sum of the two squares is one weighted distance to the blend
c = (q_{i−1} + μ h_i) / (1 + μ) with weights 1 + μ (joints 1–4) and 1 (joints 5–7), so
each sample is one :meth:`ArmarIK.nearest`-type 1-D minimization.

Continuation is decided by the solution, not by θ1 alone (a sample riding a
joint limit sits at an interval end, which moves with the pose, and the two branches
meet at the reach boundary). The path's own step from (q, T_a) to T_b is

    δ = min ‖Δq‖  subject to  J(q) Δq = e,  lower ≤ q + Δq ≤ upper    [rad],
    e = (p_b − p_a [m], log(R_b R_aᵀ) [rad]),

the least joint step that moves the hand from T_a to T_b to first order within the
limits (J the 6×7 Jacobian, linear rows first, world-aligned; see :func:`_own_step`).

* If θ1_{i−1} lies in an interval of branch σ_{i−1} at T_i and the solution there at
  θ1 = θ1_{i−1} is within r = 5 min(δ, 0.01 rad) + 0.01 rad of q_{i−1}, that interval
  continues (it is connected; a larger δ is no first-order estimate). The distance
  matters: where θ2 = ±90° ends an interval, the solution at fixed θ1 can move by
  radians (θ3, θ5) on the other side.
* Otherwise the solution is tracked along the pose segment T_{i−1} → T_i (position
  linear, rotation geodesic) in sub-steps, shortened until δ ≤ 0.01 rad (or to 2⁻⁶ of
  the sample step, where J is near-singular and δ ∝ 1/σ_min): a sub-step from
  the tracked q_c continues with a solution on branch σ_c, else on the other branch,
  within r = 5 δ + 0.01 rad of q_c (|Δθ1| ≤ ‖Δq‖: only intervals meeting
  |θ1 − θ1_c| ≤ r can hold one). A branch change there is the reach boundary, where
  the two branches coincide: no jump. The interval holding the tracked solution at T_i
  continues. The 0.01 rad admits the √-fast start of a ride along a limit where two
  limits meet (the step over a fraction h of the pose step grows like √h there, not
  like δ ∝ h).
* The sample is the nearest to c on the continued interval; where that lands on a point
  at which the two branches meet (the reach boundary), the curve of solutions goes on
  along the other branch's interval through the point, and the nearer of the two minima
  is taken (a branch change, no jump).
* A sub-step of 2⁻¹⁶ of the sample step that still finds no such solution means none
  is near the previous one — the limits cut the path of the redundancy — and the
  sample jumps to the solution nearest to c over every interval and branch, recorded
  in ``info["jumps"]``. A discontinuity smaller than r (≤ 0.06 rad) counts as a step.
"""

from __future__ import annotations

import numpy as np

from planner._checks import MAX_DT, MAX_WEIGHT, MIN_DT, as_matrix, check_flag, check_number, check_positive
from planner.errors import InvalidInput, SolverError, Unreachable
from planner.ik.tracking import _exp_rotation, _log_rotation, _own_step
from planner.trajectory import Trajectory

__all__ = ["follow", "HUMANLIKE_WEIGHTS"]

HUMANLIKE_WEIGHTS = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
# a continuation may move the joints up to this many times the path's own step δ ...
_STEP_FACTOR = 5.0
# ... plus this many rad (√-fast starts of a limit ride; repeated poses, where δ = 0)
_STEP_FLOOR = 0.01
_MAX_OWN_STEP = 0.01  # rad: a tracked pose step is shortened until its δ is at most this ...
_CAP_FRACTION = 2.0**-6  # ... or it is this fraction of the sample step (δ ∝ 1/σ_min near singular J)
_MIN_FRACTION = 2.0**-16  # a tracked pose step this small that finds no solution is a jump
_WITNESS_SAMPLES = 33  # θ1 samples per interval part near θ1_c tried for a witness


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
        μ above, within [0, MAX_WEIGHT] = [0, 1e9].
    dt : float
        Sample period [s]: the trajectory's t = i·dt, within [MIN_DT, MAX_DT] = [1e-6, 10].

    Returns
    -------
    Trajectory
        q (N, 7) exact at every sample; ``info["jumps"]`` lists the samples where no
        solution near the previous one is left (the rule in the module docstring) and
        the trajectory leaves its θ1 interval: index, θ1 before and after, σ before and
        after, the joint step [rad] and the reason; ``extras["sigma"]`` (N, 1) is the branch of
        every sample and, with ``humanlike``, ``extras["wrist_miss"]`` (N, 1) the model's
        wrist miss [m].

    Raises
    ------
    Unreachable
        With ``index`` = the first sample that has no solution within the limits.
    """
    Ts = as_matrix(Ts, (-1, 4, 4), "Ts")
    if Ts.shape[0] < 1:
        raise InvalidInput("Ts must hold at least one pose, shape (N, 4, 4) with N ≥ 1")
    dt = check_positive(dt, "dt [s]", min=MIN_DT, max=MAX_DT)
    pull = check_number(pull, "pull", min=0.0, max=MAX_WEIGHT)
    mu = pull if check_flag(humanlike, "humanlike") else 0.0
    n = Ts.shape[0]
    poses = [ik._pose(Ts[i], f"Ts[{i}]") for i in range(n)]
    q = np.empty((n, 7))
    sigma = np.empty((n, 1))
    miss = np.empty((n, 1))
    jumps = []
    wts = np.ones(7) + mu * HUMANLIKE_WEIGHTS
    s_prev, th_prev = 0, np.nan  # the branch and θ1 of the previous sample (set at sample 0)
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
            restrict = _continuation(ik, sc, T, poses[i - 1], q[i - 1], s_prev, th_prev)
            if restrict is not None:
                found = ik._nearest_in(sc, T, ref, wts, restrict=restrict)
                q[i], s_new, th_new = _across_reach_boundary(ik, sc, T, ref, wts, *found)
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
                        "reason": "no solution near the previous sample: its feasible theta1 interval closed",
                    }
                )
            s_prev, th_prev = s_new, th_new
        sigma[i, 0] = 1.0 if s_prev == 0 else -1.0
    ok = ik._passes(np.array(poses), q[:, None])[:, 0]  # forward kinematics of every sample
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise SolverError(
            f"follow: sample {i} of the trajectory, q = {np.round(q[i], 12).tolist()}, fails its check "
            "(forward kinematics misses the pose, or a joint is outside its limits); it is not "
            "returned. Please report these poses (a bug of the IK)"
        )
    extras = {"sigma": sigma}
    if humanlike:
        extras["wrist_miss"] = miss
    info = {"method": "ArmarIK.follow", "humanlike": bool(humanlike), "pull": mu, "jumps": jumps}
    return Trajectory(np.arange(n) * dt, q, arm=ik.arm, info=info, extras=extras)


def _continuation(ik, sc, T, T_prev, q_prev, s_prev: int, th_prev: float):
    """Return the interval that continues the previous sample's, or None.

    The ``restrict`` = (s, lo, hi) of the interval of pose T (its scan ``sc``) that
    continues the previous sample's, or None when the solution cannot be tracked there
    (rule in the module docstring).
    """
    if any(lo <= th_prev <= hi for lo, hi in sc.branch_intervals[s_prev]):
        q_fix, ok = ik.solve_batch(T[None], [th_prev])
        if ok[0, s_prev]:
            step = np.linalg.norm(q_fix[0, s_prev] - q_prev) - _STEP_FLOOR  # ≤ 0: no δ needed
            if step <= 0.0 or step <= _STEP_FACTOR * min(_own_step(ik, q_prev, T_prev, T), _MAX_OWN_STEP):
                return s_prev, th_prev, th_prev
    rv = _log_rotation(T[:3, :3] @ T_prev[:3, :3].T)
    u, h, grow = 0.0, 1.0, True
    q_c, s_c, th_c, T_c = q_prev, s_prev, th_prev, T_prev
    while u < 1.0:
        h = min(h, 1.0 - u)
        if u + h >= 1.0:
            T_n = T
        else:
            T_n = np.eye(4)
            T_n[:3, :3] = _exp_rotation((u + h) * rv) @ T_prev[:3, :3]
            T_n[:3, 3] = T_prev[:3, 3] + (u + h) * (T[:3, 3] - T_prev[:3, 3])
        delta = _own_step(ik, q_c, T_c, T_n)
        if delta > _MAX_OWN_STEP and h > _CAP_FRACTION:  # δ ∝ h to first order: aim at 0.8 of the cap
            h = max(h * 0.8 * _MAX_OWN_STEP / delta, _CAP_FRACTION)
            continue
        r = _STEP_FACTOR * delta + _STEP_FLOOR
        # only intervals within r of θ1_c can hold a witness: a window scan suffices
        sc_n = sc if T_n is T else ik.scan(T_n, window=(th_c - r, th_c + r))
        found = _witness(ik, sc_n, T_n, q_c, s_c, th_c, r)
        if found is None:
            if h <= _MIN_FRACTION:
                return None
            h, grow = 0.5 * h, False
            continue
        (q_c, s_c, th_c), T_c = found, T_n
        u += h
        # h doubles after a success, but not right after a failure: a closing interval is
        # then approached in a few sub-steps per halving
        if grow and delta < 0.5 * _MAX_OWN_STEP:
            h *= 2.0
        grow = True
    return s_c, th_c, th_c


def _across_reach_boundary(ik, sc, T, ref, wts, q, s: int, th: float):
    """Continue along the other branch where the nearest solution is on the reach boundary.

    (q, s, θ1): where the nearest solution on the continued interval sits at a point where
    the two branches meet (the reach boundary, δ = 0 in θ2 = γ ± δ: both give the same q),
    the curve of solutions goes on along the other branch; the nearest to ``ref`` (weights
    ``wts``) over that branch's interval through the point, if nearer, else (q, s, θ1).
    """
    other = 1 - s
    if not any(lo - 1e-9 <= th <= hi + 1e-9 for lo, hi in sc.branch_intervals[other]):
        return q, s, th
    q_o, ok = ik.solve_batch(T[None], [th])
    if not ok[0, other] or np.max(np.abs(q_o[0, other] - q)) > 1e-6:
        return q, s, th
    cand = ik._nearest_in(sc, T, ref, wts, restrict=(other, th, th))
    return cand if np.sum(wts * (cand[0] - ref) ** 2) < np.sum(wts * (q - ref) ** 2) else (q, s, th)


def _witness(ik, sc, T, q_c, s_c: int, th_c: float, r: float):
    """Return a solution of T near q_c, or None.

    (q, s, θ1): a solution of T within r [rad] of q_c (branch index s_c, θ1 = th_c), on
    branch s_c if there is one, else on the other branch; None when there is none.

    Within each branch: the closest of 33 evenly spaced θ1 per interval part meeting
    |θ1 − θ1_c| ≤ r (one vectorized closed-form pass), else the exact nearest by
    ``_nearest_in``.
    """
    for s in (s_c, 1 - s_c):
        parts = [
            (max(lo, th_c - r), min(hi, th_c + r))
            for lo, hi in sc.branch_intervals[s]
            if lo <= th_c + r and hi >= th_c - r
        ]
        if not parts:
            continue
        th = np.concatenate([np.linspace(a, b, _WITNESS_SAMPLES) for a, b in parts])
        qs, ok = ik.solve_batch(np.broadcast_to(T, (th.size, 4, 4)), th)
        d = np.where(ok[:, s], np.linalg.norm(qs[:, s] - q_c, axis=1), np.inf)
        k = int(np.argmin(d))
        if d[k] <= r:
            return qs[k, s], s, float(th[k])
        found = ik._nearest_in(sc, T, q_c, np.ones(7), restrict=(s, th_c - r, th_c + r))
        if np.linalg.norm(found[0] - q_c) <= r:
            return found
    return None
