"""Optimality gap of a trajectory: how much more hand jerk it has than the optimum.

    gap = J(traj) / J(opt) − 1,    J = ∫ ‖x⃛‖² dt  (planner.metrics.squared_jerk, space="hand")

where opt solves the same problem (DESIGN.md): the same start q(0), the same final hand
position p(q(T)), the same duration T, the same joint limits, at rest at both ends —
the hand-cost :func:`~planner.trajopt.min_jerk` (IPOPT) seeded with ``traj`` itself.
Both J are computed by the same metric on the same sample times: opt is the exact
piecewise cubic of the transcription evaluated at ``traj.t``, so the finite-difference
rule and the rest padding treat both alike. gap ≥ 0 up to the solver tolerance and the
transcription's discretization (the joint regularization w raises J(opt) by at most
w ∫‖q⃛‖² dt). A weaker w lets the null-space motion grow until the Gauss rule of the
hand cost is fooled; the gap checks that the optimum's metric agrees with the
transcription's own value within 10 % and raises NotConverged otherwise.
"""

from __future__ import annotations

from planner.errors import InvalidInput, NotConverged
from planner.metrics import squared_jerk
from planner.trajectory import Trajectory

__all__ = ["optimality_gap"]


def optimality_gap(
    traj: Trajectory, arm, *, knots: int = 50, joint_weight: float = 1e-4, return_optimum=False
):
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
    return_optimum : bool
        Also return the optimum, sampled at ``traj.t``, as a Trajectory.

    Returns
    -------
    float, or (float, Trajectory) with ``return_optimum=True``.

    Raises
    ------
    InvalidInput
        A trajectory of another arm, too short, or whose hand does not move.
    SolverError
        The optimizer failed (see :func:`planner.trajopt.min_jerk`).
    """
    from planner.trajopt.min_jerk import solve

    if not isinstance(traj, Trajectory):
        raise InvalidInput(f"traj must be a planner.Trajectory, got {type(traj).__name__}")
    if traj.n != arm.n or len(traj) < 4:
        raise InvalidInput(f"traj must have {arm.n} joints (this arm) and at least 4 samples")
    if traj.x is None:
        traj = Trajectory(traj.t, traj.q, qd=traj.qd, qdd=traj.qdd, arm=arm, info=traj.info)
    J_traj = squared_jerk(traj, space="hand")
    q_end = traj.q[-1]
    sol, info = solve(
        arm,
        traj.q[0],
        target=arm.position(q_end),
        duration=traj.duration,
        knots=knots,
        cost="hand",
        seed=traj,
        joint_weight=joint_weight,
    )
    q, qd, qdd, _ = sol.sample(traj.t - traj.t[0])
    opt = Trajectory(traj.t, q, qd=qd, qdd=qdd, arm=arm, info=info)
    J_opt = squared_jerk(opt, space="hand")
    if J_opt <= 0:
        raise InvalidInput("the optimal hand jerk is zero: the hand does not move, the gap is undefined")
    if abs(J_opt / info["hand_jerk"] - 1.0) > 0.1:
        raise NotConverged(
            f"the optimum's hand jerk on traj's samples ({J_opt:.4g}) disagrees with the "
            f"transcription's Gauss rule ({info['hand_jerk']:.4g}): the knots are too coarse "
            "for this motion; use more knots or a larger joint_weight",
            status="quadrature_mismatch",
            solver="ipopt",
        )
    gap = J_traj / J_opt - 1.0
    return (gap, opt) if return_optimum else gap
