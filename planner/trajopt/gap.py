"""Optimality gap of a trajectory: how much more hand jerk it has than the optimum.

    gap = J(traj) / J(opt) − 1,    J = ∫₀ᵀ ‖x⃛‖² dt  (planner.metrics.squared_jerk, space="hand")

where opt solves the same problem: the same start q(0), the same final hand position
p(q(T)), the same duration T, the same joint limits, at rest at both ends — the
hand-cost :func:`~planner.trajopt.min_jerk` (IPOPT) seeded with ``traj`` itself (from
the default guess when the seeded solve fails). Both J
are computed by the same rule on the same sample times: opt is the exact piecewise
cubic of the transcription evaluated at ``traj.t``.

The rule (``pad_rest="start"`` of :func:`~planner.metrics.squared_jerk`):

* the start is padded with rest: both motions start at rest, and a controller that
  starts abruptly (the step GO signal of Hersch & Billard's eq. 3) pays for its step in
  acceleration, ≈ (Δẍ)²/dt, which grows as dt shrinks;
* the end is integrated up to the last sample and not padded: a rollout ended by the
  stop rule still moves at a hand speed v (≤ a few mm/s, joint speeds ≤ ``rest_tol``),
  and rest padding would charge that cut ≈ 2v²/dt³, a property of the sampling, not of
  the controller. What this leaves out is bringing the hand from v to rest: done
  smoothly over τ seconds it costs at least 12 v²/τ³ per axis (a cubic velocity
  profile, 12 ‖v‖²/τ³ in all: 2.4e-3 m²/s⁵ for v = 5 mm/s, τ = 0.5 s, against J ≈ 10 m²/s⁵ for a HOAP-2
  reach), and the optimum, which must be at rest at T, pays about that more than a
  motion allowed to end at v. For a motion at rest at both ends the rule agrees with
  full padding to first order in dt;
* a perturbation (``traj.info["perturbations"]``, [[step, Δq], …] of a
  :class:`~planner.control.MultiReferential` rollout) is a displacement, not motion: the
  hand step into each kicked sample is replaced by its extrapolation from the two steps
  before (``jumps=`` of squared_jerk), so the kick itself is excluded and the motion
  before and after it, the controller's recovery included, is measured. The optimum is
  the undisturbed one (start q(0), the rollout's final hand position and duration).

gap ≥ 0 up to the solver tolerance and the transcription's discretization (the joint
regularization w raises J(opt) by at most w ∫‖q⃛‖² dt). A weaker w lets the null-space
motion grow until the Gauss rule of the hand cost is fooled; the gap checks that the
optimum's metric agrees with the transcription's own value within 10 % and raises
NotConverged otherwise.
"""

from __future__ import annotations

import dataclasses

from planner._checks import (
    MAX_DURATION,
    MAX_KNOTS,
    MAX_WEIGHT,
    MIN_DURATION,
    MIN_WEIGHT,
    check_count,
    check_instance,
    check_positive,
)
from planner._jerk import squared_jerk
from planner.errors import InvalidInput, NotConverged, SolverError
from planner.results import GapResult
from planner.robots.arm import Arm
from planner.trajectory import Trajectory

__all__ = ["optimality_gap", "kick_samples"]


def kick_samples(traj: Trajectory) -> list[int]:
    """Return the sample indices of the perturbations recorded in ``traj.info["perturbations"]``.

    ([[step, Δq], …]; the arm is displaced between samples step − 1 and step), [] if none.
    """
    kicks = check_instance(traj, "traj", Trajectory, "a planner.Trajectory").info.get("perturbations") or []
    try:
        return [int(step) for step, _ in kicks]
    except (TypeError, ValueError, OverflowError):
        raise InvalidInput("traj.info['perturbations'] must be [[step, dq], ...]") from None


def _optimum(traj: Trajectory, arm, *, knots: int, joint_weight: float):
    """Solve for the optimum's (Solution, OptimumInfo): IPOPT seeded with ``traj``.

    When that solve
    fails (a seed pressed against a joint limit or carrying a kick can start IPOPT where it
    finds no feasible point), once more from the default guess (the IK posture of the end
    position and the joint quintic to it), ``seeded=False``.
    """
    from planner.trajopt.min_jerk import solve

    problem = {
        "target": arm.position(traj.q[-1]),
        "duration": traj.duration,
        "knots": knots,
        "cost": "hand",
        "joint_weight": joint_weight,
    }
    try:
        sol, info = solve(arm, traj.q[0], seed=traj, **problem)
        seeded = True
    except SolverError:
        sol, info = solve(arm, traj.q[0], seed=None, **problem)
        seeded = False
    return sol, dataclasses.replace(info, seeded=seeded)


def optimality_gap(traj: Trajectory, arm, *, knots: int = 50, joint_weight: float = 1e-4) -> GapResult:
    """J_traj / J_opt − 1 for the hand squared jerk (module docstring).

    Parameters
    ----------
    traj : Trajectory
        At least two samples; its hand positions x (or the arm's FK of q when absent).
    arm : Arm
        The arm that produced it.
    knots : int
        Knots of the optimizer's transcription.
    joint_weight : float
        Joint regularization w [m²/rad²] of the optimum's cost.

    Returns
    -------
    GapResult
        ``gap``, the two hand jerks ``j_controller`` and ``j_optimal`` [m²/s⁵], the
        ``optimum`` sampled at ``traj.t`` (a Trajectory keeping its exact cubic and its
        OptimumInfo), and the rule's choices: ``start_padding`` "rest", ``end_padding``
        "none", ``excluded_samples`` (the kicked samples), ``seeded``, ``knots``,
        ``joint_weight``. ``float(result)`` is the gap.

    Raises
    ------
    InvalidInput
        A trajectory of another arm, too short, or whose hand does not move.
    SolverError
        The optimizer failed (see :func:`planner.trajopt.min_jerk`).
    """
    knots = check_count(knots, "knots", min=4, cap=MAX_KNOTS)
    joint_weight = check_positive(joint_weight, "joint_weight [m²/rad²]", min=MIN_WEIGHT, max=MAX_WEIGHT)
    traj = controller_motion(traj, arm)
    check_positive(traj.duration, "traj (its duration [s])", min=MIN_DURATION, max=MAX_DURATION)
    sol, info = _optimum(traj, arm, knots=knots, joint_weight=joint_weight)
    q, qd, qdd, _ = sol.sample(traj.t - traj.t[0])
    opt = Trajectory(traj.t, q, qd=qd, qdd=qdd, arm=arm, info=info, cubic=sol)
    return gap_result(
        traj,
        opt,
        gauss=info.hand_jerk,
        solver="ipopt",
        seeded=info.seeded,
        knots=knots,
        joint_weight=joint_weight,
    )


def controller_motion(traj: Trajectory, arm) -> Trajectory:
    """Check that ``traj`` is a motion of ``arm`` with ≥ 4 samples; return it with its hand positions x.

    (x from the arm's FK of q when ``traj`` carries none.) Raises InvalidInput otherwise.
    """
    check_instance(traj, "traj", Trajectory, "a planner.Trajectory")
    check_instance(arm, "arm", Arm, "a planner.robots.Arm")
    if traj.n != arm.n or len(traj) < 4:
        raise InvalidInput(f"traj must have {arm.n} joints (this arm) and at least 4 samples")
    if traj.x is None:
        traj = Trajectory(traj.t, traj.q, qd=traj.qd, qdd=traj.qdd, arm=arm, info=traj.info)
    return traj


def gap_result(traj: Trajectory, opt: Trajectory, *, gauss: float, solver: str, **record) -> GapResult:
    """Return the gap of ``traj`` against the optimum ``opt`` (sampled at traj.t), by this module's rule.

    J_traj = ∫‖x⃛‖² dt of traj with rest padding at the start and its kicks excluded, J_opt the
    same of opt; gap = J_traj / J_opt − 1. ``gauss`` [m²/s⁵] is the optimizer's own value of J_opt
    (its transcription's quadrature): NotConverged when the two differ by more than 10 %
    (``solver`` names the optimizer in the error). ``record``: the remaining GapResult fields
    (seeded, knots, joint_weight, certificate).
    """
    kicks = kick_samples(traj)
    J_traj = squared_jerk(traj, space="hand", pad_rest="start", jumps=kicks)
    J_opt = squared_jerk(opt, space="hand", pad_rest="start")
    if J_opt <= 0:
        raise InvalidInput("the optimal hand jerk is zero: the hand does not move, the gap is undefined")
    if abs(J_opt / gauss - 1.0) > 0.1:
        raise NotConverged(
            f"the optimum's hand jerk on traj's samples ({J_opt:.4g}) disagrees with the "
            f"transcription's Gauss rule ({gauss:.4g}): the knots are too coarse "
            "for this motion; use more knots or a larger joint_weight",
            status="quadrature_mismatch",
            solver=solver,
        )
    return GapResult(
        gap=J_traj / J_opt - 1.0,
        j_controller=J_traj,
        j_optimal=J_opt,
        optimum=opt,
        start_padding="rest",
        end_padding="none",
        excluded_samples=kicks,
        **record,
    )
