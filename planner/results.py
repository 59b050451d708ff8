"""Typed records of how a trajectory was made: one frozen dataclass per producer.

Every producer that returns a :class:`~planner.Trajectory` describes its run with one of
these (``traj.result``), and ``traj.info`` is the same record as a dict of JSON data (its
*dict view*, :meth:`Result.as_info`), so that ``traj.info["limit_hits"]`` and
``traj.result.limit_hits`` are the same number, and a saved trajectory's record is JSON.

======================  ============================================  ==========================
record                  producer                                      ``status``
======================  ============================================  ==========================
:class:`ReachInfo`      :meth:`planner.control.MultiReferential.reach` "converged" / "max_steps"
:class:`OptimumInfo`    :func:`planner.trajopt.min_jerk`               the solver's ("solved", …)
:class:`RetimeInfo`     :func:`planner.timing.retime`                  "solved"
:class:`PlanInfo`       :func:`planner.plan`                           "optimized" / "fallback"
======================  ============================================  ==========================

The records live in one module, not beside their producers, so that
:meth:`planner.Trajectory.load` rebuilds the typed record of a saved file (by the dict
view's ``"result_type"`` key) without importing the producers (IPOPT, pinocchio, TOPP-RA).

Common fields: ``status``, ``iterations`` (solver iterations, None when the solver does not
report them, e.g. some QP backends; a reach's control steps, a retime's TOPP-RA solves) and
``solver`` (None for a closed-form reach), and the property
``timings`` {name: seconds} of the record's measured ``*_time`` fields. :class:`GapResult`
is the return value of :func:`planner.trajopt.optimality_gap`, not a trajectory record.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["GapResult", "OptimumInfo", "PlanInfo", "ReachInfo", "Result", "RetimeInfo", "result_from_info"]

#: The dict view's key naming the record's class.
TYPE_KEY = "result_type"


def _optional():
    """Declare a field absent from the dict view while None (the producer did not record it)."""
    return field(default=None, metadata={"omit_none": True})


def _timing():
    """Declare a measured wall time [s] (listed by :attr:`Result.timings`)."""
    return field(default=0.0, metadata={"timing": True})


@dataclass(frozen=True, kw_only=True)
class Result:
    """Fields common to every producer's record."""

    status: str
    iterations: int | None
    solver: str | None

    @property
    def timings(self) -> dict[str, float]:
        """{field name: wall time [s]} of the record's measured times (``solve_time``, …)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.metadata.get("timing")}

    def as_info(self) -> dict[str, Any]:
        """Return the dict view: ``{"result_type": class name, field: value, …}``.

        Without the
        optional fields left at None (as the producers' earlier ``info`` dicts).
        """
        out: dict[str, Any] = {TYPE_KEY: type(self).__name__}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None and f.metadata.get("omit_none"):
                continue
            out[f.name] = value
        return out

    @classmethod
    def from_info(cls, info: Mapping) -> Result:
        """Build the record of a dict view (extra keys ignored).

        TypeError when a required field is missing.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in info.items() if k in names})


@dataclass(frozen=True, kw_only=True)
class ReachInfo(Result):
    """A :class:`~planner.control.MultiReferential` reach (Hersch & Billard, Sec. III).

    ``status`` is "converged" (the stop rule held at ``converged_step``) or "max_steps",
    ``iterations`` the control steps taken (samples − 1), ``solver`` the QP solver (None for
    the closed-form projection). Gains α, β per step and their rates α/dt, β/dt [1/s];
    ``final_error`` [m] the hand's distance to the last target; ``limit_hits`` the steps
    that saturated a joint, ``limit_hit_joints`` their names; ``max_qp_excess`` [rad];
    ``theta_targets`` the configurations θ_T of eq. 5 (one per target);
    ``switches`` [[step, target]], ``perturbations`` [[step, Δq]]. With collision rows
    (``collision=``) ``status`` may also be "stopped" (no step could be taken safely), and
    ``collision`` holds the damper's record (:meth:`~planner.control.MultiReferential.reach`).
    """

    controller: str
    arm: str
    mode: str
    projection: str
    qp_backend: str | None
    alpha: float
    beta: float
    alpha_rate: float
    beta_rate: float
    go: str
    go_time: float | None
    dt: float
    gamma: float
    w_x: float
    w_theta: float
    damping: float
    target_kind: str
    target: list
    max_steps: int
    stop_tol: float
    rest_tol: float
    rot_tol: float
    converged: bool
    converged_step: int | None
    converged_time: float | None
    final_error: float
    limit_hits: int
    limit_hit_joints: list
    max_qp_excess: float
    qp_fallbacks: int
    velocity_bound: list | None
    qp_inaccurate_steps: int
    theta_targets: list
    switches: list
    perturbations: list
    collision: dict | None = _optional()


@dataclass(frozen=True, kw_only=True)
class OptimumInfo(Result):
    """A :func:`~planner.trajopt.min_jerk` optimum.

    The transcription of
    :mod:`planner.trajopt.transcription`; the fields are documented there (Returns).

    ``status`` and ``iterations`` are the solver's (IPOPT: summed over its ``solves``);
    ``cost`` the minimized objective [rad²/s⁵ or m²/s⁵]; ``limit_margin`` [rad] and the
    ``*_ratio`` fields exact over all times (None for a bound not given). The optional
    fields are absent from the dict view when the solve did not produce them: IPOPT only
    (``derivatives``, ``warm_start``, ``constraint_multipliers``, ``solves``,
    ``interval_limits``, ``joint_weight``), the hand cost (``hand_jerk``), a hand target
    (``target_error``), a feasible seed (``seed_cost``), a QP's IK end (``q_goal_from``),
    an optimality gap's optimum (``seeded``: whether the solve from the rollout worked),
    via points (``via``: each one's achieved time and errors; ``via_solves``: the solves of
    the free-time search, 1 when every time is given), the QP's ``kkt_joints`` (the joints
    whose QP no inequality constrained: solved as its equality-constrained KKT system), and
    Newton's ``kkt_residual`` (the hand cost through via points, solver "newton": the
    stationarity ‖∇f + Aᵀλ‖∞ / max(1, ‖∇f‖∞) of its answer, :mod:`planner.trajopt.hand_newton`).
    """

    cost_kind: str
    knots: int
    duration: float
    target_kind: str
    velocity_midpoints: bool
    solve_time: float = _timing()
    build_time: float = _timing()
    limit_margin: float
    velocity_ratio: float | None
    acceleration_ratio: float | None
    jerk_ratio: float | None
    cost: float
    joint_jerk: float
    multipliers: dict
    solves: int | None = _optional()
    derivatives: str | None = _optional()
    warm_start: bool | None = _optional()
    constraint_multipliers: list | None = _optional()
    interval_limits: str | None = _optional()
    joint_weight: float | None = _optional()
    hand_jerk: float | None = _optional()
    seed_cost: float | None = _optional()
    q_goal_from: str | None = _optional()
    target_error: float | None = _optional()
    seeded: bool | None = _optional()
    via: list | None = _optional()
    via_solves: int | None = _optional()
    kkt_joints: int | None = _optional()
    kkt_residual: float | None = _optional()


@dataclass(frozen=True, kw_only=True)
class RetimeInfo(Result):
    """A :func:`~planner.timing.retime` timing (TOPP-RA).

    ``iterations`` = ``solves`` (one
    TOPP-RA solve per grid refinement), ``rounds`` the verifications on the samples; the
    other fields as documented there (Returns).
    """

    duration: float
    peak_jerk: float
    velocity_ratio: float
    acceleration_ratio: float
    solves: int
    rounds: int
    time_dilation: float
    gridpoints: int
    limited_pieces: int
    position_excess: float | None
    jerk_ratio: float | None = _optional()
    smoothing_width: float | None = _optional()
    spline_position_excess: float | None = _optional()
    solve_time: float = _timing()


@dataclass(frozen=True, kw_only=True)
class PlanInfo(Result):
    """A :func:`planner.plan` trajectory: how it was found, and the certificate it carries.

    ``status`` "optimized" (the clearance-constrained minimum-jerk optimum, certified) or
    "fallback" (the optimizer did not give a certified answer: the seed polyline, stopping at
    its vertices, timed and certified; ``fallback_reason`` says why); ``iterations`` the
    sequential QP's iterations (all rounds), ``solver`` "sqp-daqp".

    ``certificate`` is the :class:`planner.collision.Certificate` of the returned motion as JSON
    data: ``ok`` (always True: an uncertified motion is never returned), ``min_clearance`` [m]
    (a proven lower bound on the exact clearance over the whole motion), ``margin`` [m],
    ``tol`` [m], ``evaluations``, ``windows`` (their count), ``pair`` (the exact pair of the
    minimum, ``pair_names`` its names). ``min_clearance`` repeats it.

    ``margin`` [m] the exact clearance required; ``clearance`` [m] the proxy clearance above the
    margin asked of the optimizer at its samples. ``duration`` [s]; ``knots`` of the cubic;
    ``cost`` its joint squared jerk ∫ ‖q⃛‖² dt [rad²/s⁵] (the same cost as
    :func:`planner.trajopt.min_jerk`'s ``joint_jerk``) and ``seed_cost`` that of the polyline
    motion timed by the same rule; ``velocity_ratio``, ``acceleration_ratio``, ``jerk_ratio``
    the exact peak ratios (None for a limit not given), ``limit_margin`` [rad] the smallest
    distance to a joint limit at any time.

    The goal: ``goal_source`` ("configuration", "closed-form" or "numeric" IK),
    ``goal_candidates`` (IK solutions before the collision filter), ``goal`` the configuration
    reached [rad]. The seed: ``seed_iterations`` (RRT-Connect; 0 for a direct segment),
    ``seed_nodes``, ``seed_vertices`` (after shortcutting), ``seed_lazy``, ``seed_evaluations``
    (clearance-bound evaluations of the segment proofs). ``cuts``: the cutting-plane rounds
    (re-solves with rows added where a certificate failed); ``rng_seed`` the seed given.
    Timings [s]: ``goal_time``, ``seed_time``, ``optimize_time``, ``certify_time``,
    ``planning_time`` (all of it, the model's construction included).

    A plan through via points with a stop (``plan(..., via=...)``) adds ``legs``: per leg
    (start → via[0] → … → goal) its ``status``, ``start_time`` and ``end_time`` [s] on the
    joined motion, ``duration`` (slowed onto the joined grid) and ``shortest_duration`` [s],
    ``knots``, ``goal`` (the configuration reached [rad]), ``goal_source``, ``min_clearance``
    [m] (its certificate's) and ``cuts``; the other fields are then of the whole motion (counts
    and times summed over the legs; ``goal*`` the last leg's; ``certificate`` the leg of the
    least clearance, its ``leg`` index added, ``evaluations`` and ``windows`` summed).
    """

    fallback_reason: str | None
    margin: float
    clearance: float
    duration: float
    knots: int
    cost: float
    seed_cost: float
    velocity_ratio: float | None
    acceleration_ratio: float | None
    jerk_ratio: float | None
    limit_margin: float
    min_clearance: float
    certificate: dict
    goal_source: str
    goal_candidates: int
    goal: list
    seed_iterations: int
    seed_nodes: int
    seed_vertices: int
    seed_lazy: bool
    seed_evaluations: int
    cuts: int
    rng_seed: int
    goal_time: float = _timing()
    seed_time: float = _timing()
    optimize_time: float = _timing()
    certify_time: float = _timing()
    planning_time: float = _timing()
    legs: list | None = _optional()


_TYPES = {cls.__name__: cls for cls in (ReachInfo, OptimumInfo, RetimeInfo, PlanInfo)}


def result_from_info(info: Mapping) -> Result | None:
    """Return the typed record of a dict view, or None.

    The record when its ``"result_type"`` names a known record and
    it has its required fields, else None (a plain mapping: another producer's info).
    """
    name = info.get(TYPE_KEY)
    cls = _TYPES.get(name) if isinstance(name, str) else None
    if cls is None:
        return None
    try:
        return cls.from_info(info)
    except TypeError:
        return None


@dataclass(frozen=True, kw_only=True)
class GapResult:
    """The optimality gap of a trajectory (:mod:`planner.trajopt.gap`).

    Attributes
    ----------
    gap : float
        J_controller / J_optimal − 1.
    j_controller, j_optimal : float
        Hand squared jerk ∫‖x⃛‖² dt [m²/s⁵] of the trajectory and of the optimum, by the same
        rule on the same samples.
    optimum : Trajectory
        The optimum sampled at the trajectory's times (its piecewise cubic kept:
        ``optimum.at(t)`` is exact), ``optimum.result`` its :class:`OptimumInfo`.
    start_padding, end_padding : str
        The rule's choices: "rest" (the start padded with rest) and "none" (the end
        integrated up to the last sample, not padded).
    excluded_samples : list of int
        The kicked samples whose hand step was replaced by its extrapolation.
    seeded : bool
        Whether the optimum was solved from the trajectory (else from the default guess).
    knots : int
    joint_weight : float
        The transcription's knots and joint regularization w [m²/rad²].
    certificate : Certificate or None
        For a gap among obstacles (:func:`planner.trajopt.gap_collision.collision_gap`), the
        optimum's certificate of exact clearance over the whole motion; None without obstacles.
    """

    gap: float
    j_controller: float
    j_optimal: float
    optimum: Any
    start_padding: str
    end_padding: str
    excluded_samples: list
    seeded: bool
    knots: int
    joint_weight: float
    certificate: Any = None

    def __float__(self) -> float:
        """Return the gap J_controller / J_optimal − 1 as a float."""
        return float(self.gap)
