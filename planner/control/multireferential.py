"""Hersch & Billard's multi-referential reaching controller (Sec. III).

Two VITE attractors run in parallel, one on the joint angles θ (n,) and one on the hand
location x (m,), and each step their proposals are projected onto the arm (eq. 10):

1. θ_T = argmin_{θ ∈ Θ_T} ‖θ − θ_t‖ (eq. 5), computed when the target is set or
   switched (not every step): :func:`planner.ik.solve_numeric`, which is
   :meth:`planner.ik.ArmarIK.nearest` for a pose target on ARMAR;
2. joint VITE (eqs 6–7):  θ̇^d = θ̇_t + α(−θ̇_t + G β(θ_T − θ_t)),  θ^d = θ_t + θ̇^d;
3. hand VITE (eqs 8–9):   ẋ^d = ẋ_t + α(−ẋ_t + G β(x_T − x_t)),    x^d = x_t + ẋ^d;
4. projection: eq. 11 in closed form (:mod:`planner.control.projection`) or the QP
   with hard joint bounds (:mod:`planner.control.qp`), weights by mode
   (:mod:`planner.control.weights`, eq. 12 for ``hybrid-jla``);
5. θ̇_{t+1} = θ_{t+1} − θ_t, ẋ_{t+1} = x_{t+1} − x_t (per-step differences, as in the paper).

A hand target is a position (3,) [m] (m = 3, as in the paper) or a pose (4, 4)
(m = 6): the orientation rows of x − x_T are the SO(3) log, log₃(R_T R_tᵀ) [rad, base
frame], ẋ's orientation rows are log₃(R_t R_{t−1}ᵀ), and J is the full (6, n) Jacobian.
Orientation rows of W^x are w_x · ``rot_length``² (1 rad counts as ``rot_length`` m).

Joint limits. The closed-form projection knows nothing of them: a step that would
cross a limit is saturated at the limit (as the joint of a real arm stops there), and
the step is counted as a *limit hit* — the velocity discontinuity of the paper's
Fig. 7. The QP projection keeps θ_min ≤ θ_{t+1} ≤ θ_max as hard bounds (a tiny solver
excess, ≤ 1e-9 rad, is also clipped; it is recorded as ``max_qp_excess``).

Time. α, β are per step; a step lasts ``dt`` seconds. Sample k is at t = k·dt;
``qd`` = θ̇/dt [rad/s] and ``qdd`` = (θ̇_k − θ̇_{k−1})/dt² [rad/s²]. Sample 0 is q0 at rest.
The same VITEs in seconds are r̈ = a(−ṙ + G b(r_T − r)) with a = α/dt, b = β/dt [1/s]
(:mod:`planner.control.vite`): ``alpha_rate=a, beta_rate=b`` instead of α, β sets
α = a·dt, β = b·dt, so that refining ``dt`` keeps the motion (to first order in dt).

Collision rows. With ``collision=cm`` (a :class:`~planner.collision.model.CollisionModel`
of the arm) and ``projection="qp"``, the QP also holds, for each proxy pair within the
influence distance d_i, Faverjon & Tournassoud's velocity damper v*(d) = −ξ (d − d_s)/(d_i − d)
linearized through the pair's exact Jacobian and engaged at the acceleration level,
J_p Δθ ≥ min(0, (1 − λdt) J_p θ̇_t + λdt · v*(d_p) dt) (:mod:`planner.control.damper`: the
velocity stays continuous as dt → 0; capped at 0 so that Δθ = 0 always satisfies the rows and
the bounds). Each step is proven free on the exact model over the straight segment to the next
sample before it is taken (a travel bound on the proxy pairs, coal's distances where the
proxy cannot decide); a step that is not proven is halved, and after
:data:`~planner.control.damper.HALVINGS` halvings, or when the QP has no verified answer, the
rollout stops at that sample (status "stopped", ``info["collision"]["stop_reason"]``): it
never steps into a contact. The closed-form projection cannot hold rows and refuses
``collision``.

GO signal. G = 1 with ``go="step"`` (default): the paper's eq. 3, which starts from rest
with a step in acceleration (an impulse of jerk: the discrete hand ∫‖x⃛‖² dt grows like
1/dt). ``go="smooth"`` gates both VITEs, joint and hand, by the same
G(t) = :func:`planner.control.vite.go_signal` (G(0) = Ġ(0) = 0, G = 1 from ``go_time``
seconds on; step k uses G(k·dt)), so that their proposals stay coherent for the
projection: the acceleration starts at 0 and the jerk stays bounded. Target switches
*continue* the gate (G is a function of the time since the start of the reach):
restarting it would drop G from 1 to 0 and step the acceleration by −a·b·(r_T − r), the
very onset the gate removes, and stall a reach in progress; a switch still steps the
acceleration by a·G·b·Δr_T, as in the paper's Fig. 9. Perturbations do not touch it.

Events. ``switches``: (step, new target): from that sample on, the VITEs chase the new
target (θ_T recomputed from the current θ); the velocity state is kept, so velocities
stay continuous (VITE is second order). ``perturbations``: (step, Δq): the arm is
displaced by Δq [rad] at that sample (then clipped into the limits); the controller's
velocity state is kept (qd at that sample excludes the kick, so it stays continuous).

Stop rule. ``steps`` is the maximum; with ``stop=True`` (default) the rollout ends at
the first sample, after the last event, where ‖x − x_T‖ ≤ ``stop_tol`` [m] (and, for
a pose, the rotation error ≤ ``rot_tol`` [rad]) and the arm is at rest,
max_i |q̇_i| ≤ ``rest_tol`` [rad/s]. ``info["converged"]`` and
``info["converged_step"]``/``info["converged_time"]`` record it. The arm still moves
there (at a hand speed v ≤ a few mm/s): :func:`planner.metrics.squared_jerk`'s rest
padding charges that stop ≈ 2v²/dt³, which, once ``go="smooth"`` has removed the onset
impulse, is the part of the hand jerk that grows as dt shrinks; with ``stop=False`` and a
horizon long enough for the attractor to settle it vanishes.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pinocchio as pin

from planner._checks import (
    MAX_DT,
    MAX_LENGTH,
    MAX_MAGNITUDE,
    MAX_RATE,
    MAX_STEPS,
    MAX_WEIGHT,
    MIN_DT,
    MIN_LENGTH,
    MIN_RATE,
    MIN_TOL,
    MIN_WEIGHT,
    as_pose,
    as_vector,
    check_count,
    check_flag,
    check_positive,
    show,
)
from planner._silence import silenced
from planner.control.damper import HALVINGS, Damper, check_damper, pair_keys, sphere_weights
from planner.control.projection import _closed_form_step
from planner.control.qp import DEFAULT_SOLVER, _qp_problem, check_solver, make_qp
from planner.control.qp_rows import ROW_SOLVERS, RowsQP
from planner.control.vite import _go_signal, check_gains, check_go, gains_from_rates
from planner.control.weights import MODES
from planner.errors import InvalidInput, SolverError, Unreachable
from planner.results import ReachInfo
from planner.robots.arm import Arm
from planner.trajectory import Trajectory

__all__ = ["MultiReferential", "PROJECTIONS"]

PROJECTIONS = ("closed-form", "qp")
_HIT_TOL = 1e-9  # rad: a saturation larger than this is a limit hit
# QP only: eq. 12's ratio floored at 1e-4·γ so that W^θ = w_x/ratio stays finite (reached
# within ~0.3 % of the range from a limit); at 1e-6·γ OSQP stalls on the conditioning.
_JLA_FLOOR = 1e-4


def _weight(value, name: str) -> float | None:
    """Check a weight or weight ratio in [MIN_WEIGHT, MAX_WEIGHT], or None (the default)."""
    return None if value is None else check_positive(value, name, min=MIN_WEIGHT, max=MAX_WEIGHT)


def _reach_bound(arm: Arm) -> float:
    """Return an upper bound [m] on ‖p(q)‖ over the joint range.

    The link offsets plus the
    largest travel of each prismatic joint.
    """
    travel = sum(
        max(abs(lo), abs(hi))
        for j, lo, hi in zip(arm.joints, arm.lower, arm.upper, strict=True)
        if not j.revolute
    )
    return _reach_scale(arm) + float(travel)


def _reach_scale(arm: Arm) -> float:
    """Sum of the link offsets [m]: an upper bound on the arm's reach."""
    return float(
        sum(np.linalg.norm(j.placement[:3, 3]) for j in arm.joints) + np.linalg.norm(arm.tip_placement[:3, 3])
    )


class _Target:
    """A validated hand target: position p (3,) and, for a pose, rotation R (3, 3)."""

    def __init__(self, value, name: str, arm: Arm):
        if isinstance(value, (str, bytes)):
            raise InvalidInput(f"{name} must be a hand position (3,) or pose (4, 4), got a string")
        try:
            shape = np.shape(value)
        except (TypeError, ValueError):
            shape = None
        if shape == (4, 4):
            T = as_pose(value, name, bound=MAX_MAGNITUDE)
            self.pose, self.p, self.R, self.raw = True, T[:3, 3].copy(), T[:3, :3].copy(), T
        elif shape == (3,):
            self.pose, self.p, self.R = False, as_vector(value, 3, name, bound=MAX_MAGNITUDE), None
            self.raw = self.p
        else:
            raise InvalidInput(f"{name} must be a hand position (3,) [m] or a pose (4, 4), got shape {shape}")
        distance, bound = float(np.linalg.norm(self.p)), _reach_bound(arm)
        if distance > bound:
            raise Unreachable(
                f"{name} {np.round(self.p, 4).tolist()} m is out of reach of {arm.name} (distance "
                f"{distance:.3f} m from the base > {bound:.3f} m, the sum of its link offsets)"
            )

    def error_at(self, T: np.ndarray) -> tuple[float, float]:
        """(‖p_T − p‖ [m], rotation angle of R_T Rᵀ [rad], 0 for a position) at the pose T."""
        dp = float(np.linalg.norm(self.p - T[:3, 3]))
        return dp, (float(np.linalg.norm(pin.log3(self.R @ T[:3, :3].T))) if self.pose else 0.0)

    def tolist(self):
        return self.raw.tolist()


class MultiReferential:
    """The multi-referential VITE controller for any :class:`~planner.robots.Arm`.

    Parameters
    ----------
    arm : Arm
    mode : {"cartesian", "joint", "hybrid", "hybrid-jla"}
        Weights of the projection (see :mod:`planner.control.weights`).
    alpha, beta : float, optional
        VITE gains per step (eq. 3, 6–9); 0 < α ≤ 1, 0 < β < 1; default the paper's
        0.08 and 0.03.
    alpha_rate, beta_rate : float, optional
        The same gains as rates per second, a = α/dt and b = β/dt [1/s] (the paper's
        gains are 8 and 3 /s at dt = 0.01 s); give both, and not ``alpha``/``beta``.
    dt : float
        Duration of a step [s] (0.01 s).
    go : {"step", "smooth"}
        GO signal gating both VITEs (module docstring); "step" is the paper's.
    go_time : float, optional
        Rise time [s] of ``go="smooth"``: G goes from 0 to 1 in ``go_time`` (default
        0.5 s, ≈ a quarter of the paper's reach); refused with ``go="step"``.
    gamma : float, optional
        Maximum of eq. 12's ratio w^x/w^θ [rad²/m²]; default 10/L², L the sum of the
        arm's link offsets (≈ 190 for HOAP-2, 16 for ARMAR).
    w_x : float
        Hand weight [1/m²] (W^x = w_x I; orientation rows w_x·rot_length²).
    w_theta : float, optional
        Joint weight of ``hybrid`` [1/rad²]; default w_x/γ (eq. 12 at mid-range).
        Only the ratio w_x/w_θ matters.
    damping : float
        λ [m/rad] of ``cartesian`` mode: W^θ = w_x λ² I with θ^d = θ_t (damped least
        squares); 1e-3 bends a step by ~λ²/σ² relative (σ a singular value of J, m/rad).
    rot_length : float
        Length [m] that one radian of orientation error counts as (pose targets).
    projection : {"closed-form", "qp"}
    solver : str
        qpsolvers solver name for ``projection="qp"`` (default DAQP, a dense active-set
        solver, exact on these small QPs); "osqp", "daqp" and "quadprog" have fast native
        paths (``qp_fast=True``), others go through qpsolvers. Every answer is verified
        (bounds, KKT residual) and falls back to DAQP, then to an exact box active-set
        method, when it fails: ``info["qp_fallbacks"]`` counts those steps.
    qp_fast : bool
        Use the native warm-started path when there is one.
    velocity_bound : "arm", float, array (n,) or None
        |q̇_i| ≤ v̄_i [rad/s or m/s]. Default ``"arm"``: the arm's own velocity limits
        (``arm.v_max``, e.g. a URDF's) when it has them, else no bound; None: no bound.
        With ``projection="qp"`` they are hard bounds of the QP (θ_t ± v̄ dt); with the
        closed form (and in joint mode) a step that would exceed them is scaled down as a
        whole, s = min(1, min_i v̄_i dt / |Δθ_i|), which keeps its direction, so the hand
        still moves along the projected VITE direction, only slower.
    stop_tol, rot_tol, rest_tol : float
        Stop rule: hand within ``stop_tol`` [m] (1 mm) and ``rot_tol`` [rad] of the
        target, max |q̇| ≤ ``rest_tol`` [rad/s].
    collision : planner.collision.CollisionModel, optional
        Obstacles (and the arm's own body): the QP gets the velocity-damper rows of
        :mod:`planner.control.damper` beside its bounds, and every step is proven free on
        the exact model before it is taken (module docstring, "Collision rows"). Needs
        ``projection="qp"`` and a solver of :data:`planner.control.qp_rows.ROW_SOLVERS`
        ("daqp", "quadprog"): the closed-form projection has no inequality rows and is refused.
    xi : float, optional
        ξ [m/s], the approach speed allowed halfway between ``d_safe`` and ``d_influence`` (default
        :data:`~planner.control.damper.DEFAULT_XI` = 0.3 m/s).
    d_influence : float, optional
        d_i [m]: proxy pairs closer than this get a row (default 0.08 m).
    d_safe : float, optional
        d_s [m], 0 ≤ d_s < d_i: the proxy distance the damper approaches and does not cross
        (default 0.01 m).
    rows_per_pair : int, optional
        Rows kept per exact pair, its nearest proxy pairs (default 3).
    """

    def __init__(
        self,
        arm: Arm,
        mode: str = "hybrid-jla",
        *,
        alpha: float | None = None,
        beta: float | None = None,
        alpha_rate: float | None = None,
        beta_rate: float | None = None,
        dt: float = 0.01,
        go: str = "step",
        go_time: float | None = None,
        gamma: float | None = None,
        w_x: float = 1.0,
        w_theta: float | None = None,
        damping: float = 1e-3,
        rot_length: float = 0.1,
        projection: str = "closed-form",
        solver: str = DEFAULT_SOLVER,
        qp_fast: bool = True,
        velocity_bound="arm",
        stop_tol: float = 1e-3,
        rot_tol: float = 1e-3,
        rest_tol: float = 1e-2,
        collision=None,
        xi: float | None = None,
        d_influence: float | None = None,
        d_safe: float | None = None,
        rows_per_pair: int | None = None,
    ):
        if not isinstance(arm, Arm):
            raise InvalidInput(
                f"arm must be a planner Arm (e.g. planner.robots.hoap2()), got {type(arm).__name__}"
            )
        if not isinstance(mode, str) or mode not in MODES:
            raise InvalidInput(f"unknown mode {mode!r}: choose one of {list(MODES)}")
        if not isinstance(projection, str) or projection not in PROJECTIONS:
            raise InvalidInput(f"unknown projection {projection!r}: choose one of {list(PROJECTIONS)}")
        self.arm = arm
        self.mode = mode
        self.dt = check_positive(dt, "dt [s]", min=MIN_DT, max=MAX_DT)
        self.alpha, self.beta = self._gains(alpha, beta, alpha_rate, beta_rate)
        self.go, self.go_time = check_go(go, go_time)
        self.gamma = _weight(gamma, "gamma") or 10.0 / max(_reach_scale(arm), MIN_LENGTH) ** 2
        self.w_x = check_positive(w_x, "w_x", min=MIN_WEIGHT, max=MAX_WEIGHT)
        self.w_theta = _weight(w_theta, "w_theta") or self.w_x / self.gamma
        self.damping = check_positive(damping, "damping [m/rad]", min=MIN_LENGTH, max=MAX_LENGTH)
        self.rot_length = check_positive(rot_length, "rot_length [m]", min=MIN_LENGTH, max=MAX_LENGTH)
        self.projection = projection
        solver = check_solver(solver)  # validated now, not mid-rollout
        self.solver = solver if projection == "qp" else None
        self.qp_fast = check_flag(qp_fast, "qp_fast")
        if projection == "qp":
            make_qp(solver, arm.n, fast=self.qp_fast)
        if isinstance(velocity_bound, str) and velocity_bound == "arm":
            velocity_bound = arm.v_max
        self.velocity_bound = None if velocity_bound is None else self._velocity_bound(velocity_bound)
        self.stop_tol = check_positive(stop_tol, "stop_tol [m]", min=MIN_TOL, max=MAX_LENGTH)
        self.rot_tol = check_positive(rot_tol, "rot_tol [rad]", min=MIN_TOL, max=math.pi)
        self.rest_tol = check_positive(rest_tol, "rest_tol [rad/s]", min=MIN_TOL, max=MAX_RATE)
        self.collision = self._collision(collision, (xi, d_influence, d_safe, rows_per_pair))

    def _collision(self, model, options):
        """Check ``collision`` and the damper options; set (ξ, d_i, d_s, rows per pair)."""
        names = ("xi", "d_influence", "d_safe", "rows_per_pair")
        if model is None:
            given = [name for name, value in zip(names, options, strict=True) if value is not None]
            if given:
                raise InvalidInput(f"{', '.join(given)}: damper options apply with collision=CollisionModel")
            self.damper_options = None
            return None
        from planner.collision.model import CollisionModel

        if not isinstance(model, CollisionModel):
            raise InvalidInput(f"collision must be a planner.collision.CollisionModel, got {show(model)}")
        if model.arm is not self.arm:
            raise InvalidInput("collision: the CollisionModel must be of this controller's arm")
        if self.projection != "qp":
            raise InvalidInput(
                "collision rows need projection='qp': the closed-form projection (eq. 11) has no "
                "inequality rows, so it cannot keep the arm off obstacles"
            )
        if self.solver not in ROW_SOLVERS:
            raise InvalidInput(
                f"solver {self.solver!r} cannot take collision rows: choose one of {list(ROW_SOLVERS)}"
            )
        self.damper_options = check_damper(*options)
        self._weights: tuple | None = None
        return model

    def _new_damper(self) -> Damper:
        """Return a new :class:`~planner.control.damper.Damper` for one rollout (weights computed once)."""
        from planner.collision.certificate import displacement_weights

        model, arm = self.collision, self.arm
        if self._weights is None:
            W = displacement_weights(model, arm.lower, arm.upper)
            self._weights = (sphere_weights(arm), pair_keys(model), W)
        assert self.damper_options is not None
        xi, d_i, d_s, rows = self.damper_options
        return Damper(
            model, xi=xi, d_influence=d_i, d_safe=d_s, rows_per_pair=rows, dt=self.dt, weights=self._weights
        )

    def _velocity_bound(self, value) -> np.ndarray:
        """v̄ (n,) [rad/s] from a number or (n,), each in [MIN_RATE, MAX_RATE]; QP only."""
        name = "velocity_bound [rad/s]"
        if np.ndim(value) == 0 and not isinstance(value, np.ndarray):
            vb = np.full(self.arm.n, check_positive(value, name, min=MIN_RATE, max=MAX_RATE))
        else:
            vb = as_vector(value, self.arm.n, name)
            for v in vb:
                check_positive(v, name, min=MIN_RATE, max=MAX_RATE)
        return vb

    def _gains(self, alpha, beta, alpha_rate, beta_rate) -> tuple[float, float]:
        """Per-step (α, β): given, the paper's defaults, or α = a·dt, β = b·dt."""
        if alpha_rate is None and beta_rate is None:
            return check_gains(0.08 if alpha is None else alpha, 0.03 if beta is None else beta)
        if alpha_rate is None or beta_rate is None:
            raise InvalidInput("give both alpha_rate and beta_rate [1/s], or neither")
        if alpha is not None or beta is not None:
            raise InvalidInput(
                "give the gains either per step (alpha, beta) or per second (alpha_rate, beta_rate), not both"
            )
        return gains_from_rates(alpha_rate, beta_rate, self.dt)

    def _gates(self, steps: int) -> np.ndarray | None:
        """G(k·dt) for the steps k = 0 … steps − 1, or None for the step GO signal."""
        if self.go_time is None:  # go="step" (check_go gives it no rise time)
            return None
        return _go_signal(np.arange(steps) * self.dt, self.go_time)

    def __repr__(self) -> str:
        """Show the arm's name, the mode and the projection."""
        return f"MultiReferential({self.arm.name!r}, mode={self.mode!r}, projection={self.projection!r})"

    # -- θ_T (eq. 5) -------------------------------------------------------------------
    def target_configuration(self, target, q) -> np.ndarray:
        """θ_T of eq. 5: the in-limit configuration reaching ``target`` nearest to q (n,).

        Raises :class:`planner.Unreachable` when no such configuration exists.
        """
        from planner.ik import solve_numeric

        tgt = target if isinstance(target, _Target) else _Target(target, "target", self.arm)
        return solve_numeric(self.arm, tgt.raw, self.arm.check_q(q))

    # -- weights ----------------------------------------------------------------------
    def _hand_weights(self, m: int) -> np.ndarray:
        w = np.full(m, self.w_x)
        w[3:] *= self.rot_length**2
        return w

    # -- the rollout -------------------------------------------------------------------
    def reach(
        self,
        q0,
        target,
        *,
        steps: int = 600,
        switches=None,
        perturbations=None,
        stop: bool = True,
        timing: bool = False,
    ):
        """Roll the controller out from q0 at rest towards ``target``.

        Parameters
        ----------
        q0 : array (n,)
            Start configuration [rad], within the joint limits.
        target : array (3,) or (4, 4)
            Hand position [m] or pose in the base frame.
        steps : int
            Maximum number of steps (the trajectory has at most steps + 1 samples).
        switches : list of (step, target), optional
            Target switches (Fig. 9); steps strictly increasing in [1, steps), targets of
            the same kind (position or pose) as ``target``.
        perturbations : list of (step, Δq (n,)), optional
            Joint displacements applied at those samples.
        stop : bool
            End at convergence (the stop rule in the module docstring).
        timing : bool
            Record the wall time of each control step (FK, Jacobian, VITEs, projection)
            in ``extras["step_time"]`` [s] (sample k: the step that produced it; 0 at
            sample 0).

        Returns
        -------
        Trajectory
            t (N,), q, qd, qdd (N, n), x (N, 3); ``extras["jla_ratio"]`` (N, n): eq. 12's
            w^x/w^θ_i at each sample (``hybrid-jla``); ``result``: a
            :class:`~planner.results.ReachInfo` (status "converged" or "max_steps",
            iterations = the steps taken), ``info`` its dict view: mode, projection, solver,
            gains (alpha, beta per step; alpha_rate, beta_rate per second), go, go_time,
            converged / converged_step / converged_time, final_error, limit_hits
            (steps with a saturated joint), limit_hit_joints, max_qp_excess,
            qp_inaccurate_steps (OSQP "solved inaccurate" steps), theta_targets,
            switches, perturbations. With collision rows: status "stopped" when no step
            could be taken safely, and ``collision``: ξ, d_influence, d_safe, rows_per_pair,
            margin [m], proxy_pairs, exact_pairs, active_steps (steps with a row),
            max_rows, evaluations (proxy pairs evaluated), exact_checks (exact pair
            distances measured), min_proxy_distance [m], min_clearance_bound [m] (a
            proven lower bound on the exact clearance over the straight segments between
            the samples, capped at d_influence), halvings, stopped, stop_reason,
            qp_row_fallbacks.

        Raises
        ------
        InvalidInput
            Bad q0 (shape, NaN, outside the limits), target, steps or events.
        Unreachable
            A target has no in-limit configuration (eq. 5).
        InfeasibleProblem
            With collision rows: q0 is in collision on the exact model.
        SolverError
            The QP solver failed at some step (without collision rows; with them the
            rollout stops instead).
        """
        arm = self.arm
        q0 = arm.check_q(q0, "q0")
        if not arm.within_limits(q0):  # exactly: q0 is the first sample, which must be inside
            raise InvalidInput(
                f"q0 is outside the joint limits of {arm.name}: clip it into [lower, upper] first"
            )
        steps = check_count(steps, "steps", cap=MAX_STEPS)
        stop, timing = check_flag(stop, "stop"), check_flag(timing, "timing")
        first = _Target(target, "target", arm)
        events = self._events(first, steps, switches, perturbations)
        if stop and not (events[0] or events[1]):
            self._check_moves(q0, first)
        with silenced():  # once around the loop: the solvers' native code may print
            return self._rollout(q0, first, steps, events, stop, timing)

    def _check_moves(self, q0: np.ndarray, target: _Target) -> None:
        """Refuse a target the stop rule holds for at the start: nothing to reach."""
        dp, dr = target.error_at(self.arm._fk(q0))
        if dp <= self.stop_tol and dr <= self.rot_tol:
            raise InvalidInput(
                f"target: the hand is already there at the start (distance {dp * 1e3:.3g} mm ≤ "
                f"stop_tol = {self.stop_tol * 1e3:g} mm): nothing to reach"
            )

    def _events(self, first: _Target, steps: int, switches, perturbations):
        """Validate the events: ({step: _Target}, {step: Δq (n,)})."""
        out: tuple[dict, dict] = ({}, {})
        for label, items, table in (("switches", switches, out[0]), ("perturbations", perturbations, out[1])):
            if items is None:
                continue
            if isinstance(items, (str, bytes, dict, np.ndarray)):
                raise InvalidInput(f"{label} must be a list of (step, value) pairs, got {show(items)}")
            try:
                items = [tuple(item) for item in itertools.islice(items, steps)]
            except TypeError:
                raise InvalidInput(f"{label} must be a list of (step, value) pairs") from None
            last = 0
            for i, item in enumerate(items):
                if len(item) != 2:
                    raise InvalidInput(f"{label}[{i}] must be a (step, value) pair, got {len(item)} items")
                k, value = item
                if last + 1 > steps - 1:
                    raise InvalidInput(
                        f"{label}[{i}] step: no step is left after {last} in [1, steps={steps})"
                    )
                last = check_count(
                    k, f"{label}[{i}] step (increasing, in [1, steps={steps}))", min=last + 1, cap=steps - 1
                )
                if label == "perturbations":
                    table[last] = self._kick(value, i)
                    continue
                tgt = _Target(value, f"switches[{i}] target", self.arm)
                if tgt.pose != first.pose:
                    kind = "pose (4, 4)" if first.pose else "position (3,)"
                    raise InvalidInput(f"switches[{i}] target must be a {kind} like the first target")
                table[last] = tgt
        return out

    def _kick(self, value, i: int) -> np.ndarray:
        """Check a joint displacement Δq (n,) [rad], no larger than each joint's range."""
        name = f"perturbations[{i}] Δq"
        dq = as_vector(value, self.arm.n, name, bound=MAX_MAGNITUDE)
        span = self.arm.upper - self.arm.lower
        if np.any(np.abs(dq) > span):
            j = int(np.argmax(np.abs(dq) > span))
            raise InvalidInput(
                f"{name}: joint {j}: a kick of {dq[j]:g} rad is larger than the joint's range {span[j]:g} rad"
            )
        return dq

    def _rollout(self, q0: np.ndarray, target: _Target, steps: int, events, stop: bool, timing: bool):
        run = _Rollout(self, q0, target, steps, events, timing=timing)
        run.run(stop)
        return run.trajectory()


class _Projection:
    """Eq. 10 for one rollout: the step Δθ = θ_{t+1} − θ_t from the VITE proposals.

    By the closed form (eq. 11, then scaled into |Δθ_i| ≤ v̄_i dt) or by the QP (hard joint and
    velocity bounds), with the weights of the controller's mode (eq. 12 for ``hybrid-jla``).
    """

    def __init__(self, ctrl: MultiReferential, m: int):
        arm, mode, n = ctrl.arm, ctrl.mode, ctrl.arm.n
        self.mode, self.w_x, self.gamma = mode, ctrl.w_x, ctrl.gamma
        self.jla = mode == "hybrid-jla"
        self.lower, self.upper = arm.lower, arm.upper
        wx = ctrl._hand_weights(m)
        self.wx_inv = 1.0 / wx
        self.r_fixed: np.ndarray | None
        if mode == "cartesian":
            self.r_fixed = np.full(n, 1.0 / (ctrl.w_x * ctrl.damping**2))
        elif mode == "hybrid":
            self.r_fixed = np.full(n, 1.0 / ctrl.w_theta)
        else:
            self.r_fixed = None
        # ctrl.solver is None unless projection="qp"
        self.qp = None if ctrl.solver is None else make_qp(ctrl.solver, n, fast=ctrl.qp_fast)
        self.vstep = None if ctrl.velocity_bound is None else ctrl.velocity_bound * ctrl.dt
        self.zeros_n = np.zeros(n)
        self.damper: Damper | None = None
        self.rows_qp: RowsQP | None = None
        if ctrl.collision is not None:
            self.damper = ctrl._new_damper()
            self.rows_qp = RowsQP(str(ctrl.solver), n)
        if self.qp is not None:
            self.wx_qp = np.zeros(m) if mode == "joint" else wx
            self.P_buf, self.c_buf = np.empty((n, n)), np.empty(n)
            self.lb_buf, self.ub_buf = np.empty(n), np.empty(n)
            self.wth_qp = None if self.r_fixed is None else 1.0 / self.r_fixed  # eq. 12's: per step
            if mode == "joint":
                self.wth_qp = np.ones(n)

    def step(
        self, J: np.ndarray, e: np.ndarray, d: np.ndarray, theta: np.ndarray, ratio, *, velocity=None
    ) -> np.ndarray:
        """Return Δθ (n,) of eq. 10.

        For the hand proposal e (m,), the joint proposal d (n,), the Jacobian J
        (m, n) at θ and eq. 12's ratios (n,) (``hybrid-jla``; else None); ``velocity`` (n,): the
        last step θ̇_t, which the collision rows need.
        """
        if self.qp is None:
            return self._closed_form(J, e, d, ratio)
        return self._qp_step(self.qp, J, e, d, theta, ratio, velocity)

    def _closed_form(self, J, e, d, ratio) -> np.ndarray:
        if self.mode == "joint":
            step = d
        else:  # the fixed weights, or eq. 12's for hybrid-jla (r_fixed None)
            r = ratio * (1.0 / self.w_x) if self.r_fixed is None else self.r_fixed
            joint = self.zeros_n if self.mode == "cartesian" else d
            step = _closed_form_step(J, e, joint, r, self.wx_inv)
        if self.vstep is not None:  # scale the whole step into |Δθ_i| ≤ v̄_i dt
            excess = np.max(np.abs(step) / self.vstep)
            if excess > 1.0:
                step = step * (1.0 / excess)
        return step

    def _qp_step(self, qp, J, e, d, theta, ratio, velocity) -> np.ndarray:
        if self.jla:
            self.wth_qp = self.w_x / np.maximum(ratio, _JLA_FLOOR * self.gamma)
        joint = self.zeros_n if self.mode == "cartesian" else d
        P, c = _qp_problem(J, e, joint, self.wth_qp, self.wx_qp, out_P=self.P_buf, out_c=self.c_buf)
        lb = np.subtract(self.lower, theta, out=self.lb_buf)  # the rollout's buffers (the QPs
        ub = np.subtract(self.upper, theta, out=self.ub_buf)  # keep their addresses)
        if self.vstep is not None:
            np.maximum(lb, -self.vstep, out=lb)
            np.minimum(ub, self.vstep, out=ub)
        if self.damper is not None:
            A, b = self.damper.rows(theta, velocity, lb, ub)
            if b.size and self.rows_qp is not None:
                return self.rows_qp.solve(P, c, lb, ub, A, b)
        return qp._step(P, c, lb, ub)


class _Rollout:
    """One reach of :meth:`MultiReferential.reach`.

    The controller state (θ, θ̇, ẋ, θ_T), the
    per-sample records and the counters of limit hits, stepped by :meth:`run`.
    """

    def __init__(self, ctrl: MultiReferential, q0, target: _Target, steps: int, events, *, timing):
        arm, n = ctrl.arm, ctrl.arm.n
        self.ctrl, self.arm, self.target, self.steps = ctrl, arm, target, steps
        self.model = arm.model  # one copy for the rollout (Arm.model copies on each access)
        self.switches, self.kicks = events
        self.pose = target.pose
        self.m = 6 if self.pose else 3
        self.last_event = max([0, *self.switches, *self.kicks])
        self.projection = _Projection(ctrl, self.m)
        self.gates = ctrl._gates(steps)
        # eq. 12 as ½γ − ½γ cos(2π (θ − θ_min)/(θ_max − θ_min)) (θ stays within the limits)
        self.half_gamma, self.phase = 0.5 * ctrl.gamma, 2.0 * np.pi / (arm.upper - arm.lower)
        self.stop2, self.rot2, self.rest = ctrl.stop_tol**2, ctrl.rot_tol**2, ctrl.rest_tol * ctrl.dt
        self.Q = np.empty((steps + 1, n))
        self.V = np.zeros((steps + 1, n))  # per-step velocity state θ̇
        self.X = np.empty((steps + 1, 3))
        self.ratios = np.zeros((steps + 1, n)) if self.projection.jla else None
        self.times = np.zeros(steps + 1) if timing else None
        self.theta, self.thetadot = q0.copy(), np.zeros(n)
        self.theta_T = ctrl.target_configuration(target, self.theta)
        self.theta_targets = [self.theta_T.tolist()]
        self.xdot_p, self.xdot_r = np.zeros(3), np.zeros(3)  # per-step hand velocity (position, rotation)
        # x_{t−1}, R_{t−1}, R_t (3,), (3, 3): written by sample 0 and its step before any read
        self.p_prev, self.R_prev, self.R = (
            np.full(3, np.nan),
            np.full((3, 3), np.nan),
            np.full((3, 3), np.nan),
        )
        self.xdot_known = True  # sample 0 is at rest
        self.hits, self.hit_joints, self.qp_excess = 0, np.zeros(n, dtype=bool), 0.0
        self.converged_step: int | None = None
        self.k = 0
        self.stop_reason = ""  # why a rollout with collision rows stopped early ("": it did not)
        self.halvings = 0

    def run(self, stop: bool) -> None:
        """Step from sample 0 until the stop rule holds (``stop``) or ``steps`` are done.

        With collision rows, also until a step cannot be taken safely (:meth:`_guarded_move`).
        The loop runs inside one :func:`~planner._silence.silenced` block, so that the native
        solves of each step are inner uses of it (a counter, not a redirection of the streams).
        """
        with silenced():
            self._steps(stop)

    def _steps(self, stop: bool) -> None:
        """Run the loop of :meth:`run`."""
        times, clock = self.times, time.perf_counter
        damper = self.projection.damper
        if damper is not None:
            damper.start(self.theta)
        k = 0
        while True:
            if times is not None:
                tick = clock()
            p, J = self._observe(k)
            if k in self.switches:
                self._switch(self.switches[k])
            err_p, err_r, ratio = self._errors(k, p)
            if self.converged_step is None and self._converged(k, err_p, err_r):
                self.converged_step = k
                if stop:
                    break
            if k == self.steps or self.stop_reason:
                break
            e, d = self._proposals(k, err_p, err_r)
            if damper is None:
                self._move(self.projection.step(J, e, d, self.theta, ratio))
            elif not self._guarded_move(k, J, e, d, ratio):
                break
            k += 1
            if times is not None:
                times[k] = clock() - tick
            self.p_prev, self.R_prev = p, self.R
            if k in self.kicks:
                before = self.theta
                self._displace(self.kicks[k])
                if damper is not None and not damper.displaced(self.theta - before, self.theta):
                    self.stop_reason = f"the perturbation at step {k} moved the arm into contact"
        self.k = k

    def _guarded_move(self, k: int, J, e, d, ratio) -> bool:
        """Take the projected step if it is proven free, else halve it; False: stopped at sample k.

        The step is the QP's (rows and bounds); one that the damper cannot prove free on the exact
        model is halved (still within the rows and bounds: they hold at 0) at most
        :data:`~planner.control.damper.HALVINGS` times. A QP without a verified answer, or a step
        never proven, stops the rollout at sample k (the arm stays there), and
        ``stop_reason`` says why.
        """
        damper = self.projection.damper
        assert damper is not None
        try:
            step = self.projection.step(J, e, d, self.theta, ratio, velocity=self.thetadot)
        except SolverError as exc:
            self.stop_reason = f"step {k}: {exc}"
            return False
        for _ in range(HALVINGS + 1):
            if damper.admit(self.theta, step):
                self._move(step)
                return True
            step = 0.5 * step
            self.halvings += 1
        self.stop_reason = f"step {k}: {damper.unproven}"
        return False

    def _observe(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Record sample k (θ, θ̇, hand position) and update the hand velocity ẋ from the last step.

        Returns (x_t (3,), J (m, n)).
        """
        arm = self.arm
        Jfull = pin.computeFrameJacobian(
            self.model, arm.data, self.theta, arm.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        M = arm.data.oMf[arm.frame_id]
        self.X[k] = M.translation
        p = self.X[k]
        self.Q[k] = self.theta
        self.V[k] = self.thetadot
        if self.pose:
            self.R = M.rotation.copy()
        if not self.xdot_known:
            self.xdot_p = p - self.p_prev
            if self.pose:
                self.xdot_r = pin.log3(self.R @ self.R_prev.T)
        self.xdot_known = False
        return p, Jfull[: self.m]

    def _switch(self, target: _Target) -> None:
        """Switch the target: θ_T of eq. 5 recomputed from the current θ."""
        self.target = target
        self.theta_T = self.ctrl.target_configuration(target, self.theta)
        self.theta_targets.append(self.theta_T.tolist())

    def _errors(self, k: int, p: np.ndarray):
        """Return the errors and eq. 12's ratios at sample k.

        (x_T − x_t (3,), the rotation error log₃(R_T R_tᵀ) (3,) or None, eq. 12's ratios
        (n,) at θ_t or None); the ratios are recorded for sample k.
        """
        err_p = self.target.p - p
        err_r = pin.log3(self.target.R @ self.R.T) if self.pose else None
        ratio = None
        if self.ratios is not None:  # hybrid-jla
            ratio = self.half_gamma - self.half_gamma * np.cos(self.phase * (self.theta - self.arm.lower))
            self.ratios[k] = ratio
        return err_p, err_r, ratio

    def _converged(self, k: int, err_p: np.ndarray, err_r) -> bool:
        """Evaluate the stop rule at sample k.

        After the last event, the hand within stop_tol (and
        rot_tol) of the target, the arm at rest (max |θ̇_i| ≤ rest_tol dt per step).
        """
        return bool(
            k >= self.last_event
            and err_p @ err_p <= self.stop2
            and (not self.pose or err_r @ err_r <= self.rot2)
            and np.abs(self.thetadot).max() <= self.rest
        )

    def _proposals(self, k: int, err_p: np.ndarray, err_r) -> tuple[np.ndarray, np.ndarray]:
        """Return the VITE proposals (e, d), both gated by G β.

        e = x^d_{t+1} − x_t = ẋ^d_{t+1} (eqs 8–9, (m,)) and
        d = θ^d_{t+1} − θ_t = θ̇^d_{t+1} (eqs 6–7, (n,)), both gated by G β.
        """
        alpha, beta = self.ctrl.alpha, self.ctrl.beta
        gbeta = beta if self.gates is None else self.gates[k] * beta  # G ≡ 1 for go="step"
        e = self.xdot_p + alpha * (gbeta * err_p - self.xdot_p)
        if self.pose:
            e = np.concatenate([e, self.xdot_r + alpha * (gbeta * err_r - self.xdot_r)])
        d = self.thetadot + alpha * (gbeta * (self.theta_T - self.theta) - self.thetadot)
        return e, d

    def _move(self, step: np.ndarray) -> None:
        """Step θ_{t+1} = θ_t + Δθ saturated at the joint limits, θ̇_{t+1} = θ_{t+1} − θ_t.

        A crossing by more than _HIT_TOL
        is a limit hit; the QP's smaller excess is recorded.
        """
        new = self.theta + step
        clipped = np.minimum(np.maximum(new, self.arm.lower), self.arm.upper)
        over = np.abs(clipped - new)  # how far the step crossed a limit [rad]
        worst = over.max()
        if worst > 0.0:
            if self.projection.qp is not None:
                self.qp_excess = max(self.qp_excess, float(worst))
            if worst > _HIT_TOL:
                self.hits += 1
                self.hit_joints |= over > _HIT_TOL
        self.thetadot = clipped - self.theta
        self.theta = clipped

    def _displace(self, dq: np.ndarray) -> None:
        """Displace the arm by Δq (then clipped into the limits): a perturbation.

        The velocity state (θ̇, ẋ) stays the controller's own.
        """
        M = self.arm._fk(self.theta)
        self.xdot_p = M[:3, 3] - self.p_prev
        if self.pose:
            self.xdot_r = pin.log3(M[:3, :3] @ self.R_prev.T)
        self.xdot_known = True
        self.theta = np.clip(self.theta + dq, self.arm.lower, self.arm.upper)

    def trajectory(self) -> Trajectory:
        """Return the samples 0 … k: qd = θ̇/dt, qdd = (θ̇_k − θ̇_{k−1})/dt², with the reach record."""
        N, dt = self.k + 1, self.ctrl.dt
        t = np.arange(N) * dt
        qd = self.V[:N] / dt
        qdd = np.zeros_like(qd)
        qdd[1:] = np.diff(qd, axis=0) / dt
        extras = {}
        if self.ratios is not None:
            extras["jla_ratio"] = self.ratios[:N]
        if self.times is not None:
            extras["step_time"] = self.times[:N]
        return Trajectory(t, self.Q[:N], qd=qd, qdd=qdd, x=self.X[:N], info=self._info(N), extras=extras)

    def _info(self, N: int) -> ReachInfo:
        """Return the record of the reach (:meth:`MultiReferential.reach`, Returns)."""
        ctrl, arm, qp = self.ctrl, self.arm, self.projection.qp
        dt, converged_step = ctrl.dt, self.converged_step
        switches, kicks = self.switches, self.kicks
        status = "max_steps" if converged_step is None else "converged"
        info = {
            "status": "stopped" if self.stop_reason else status,
            "iterations": N - 1,
            "controller": "MultiReferential",
            "arm": arm.name,
            "mode": ctrl.mode,
            "projection": ctrl.projection,
            "solver": None if qp is None else qp.name,
            "qp_backend": None if qp is None else type(qp).__name__,
            "alpha": ctrl.alpha,
            "beta": ctrl.beta,
            "alpha_rate": ctrl.alpha / dt,
            "beta_rate": ctrl.beta / dt,
            "go": ctrl.go,
            "go_time": ctrl.go_time,
            "dt": dt,
            "gamma": ctrl.gamma,
            "w_x": ctrl.w_x,
            "w_theta": ctrl.w_theta,
            "damping": ctrl.damping,
            "target_kind": "pose" if self.pose else "position",
            "target": self.target.tolist(),
            "max_steps": self.steps,
            "stop_tol": ctrl.stop_tol,
            "rest_tol": ctrl.rest_tol,
            "rot_tol": ctrl.rot_tol,
            "converged": converged_step is not None,
            "converged_step": converged_step,
            "converged_time": None if converged_step is None else converged_step * dt,
            "final_error": float(np.linalg.norm(self.target.p - self.X[N - 1])),
            "limit_hits": self.hits,
            "limit_hit_joints": [arm.joint_names[i] for i in np.flatnonzero(self.hit_joints)],
            "max_qp_excess": self.qp_excess,
            "qp_fallbacks": 0 if qp is None else int(getattr(qp, "fallbacks", 0)),
            "velocity_bound": None if ctrl.velocity_bound is None else ctrl.velocity_bound.tolist(),
            "qp_inaccurate_steps": getattr(qp, "inaccurate", 0),
            "theta_targets": self.theta_targets,
            "switches": [[int(s), switches[s].tolist()] for s in sorted(switches)],
            "perturbations": [[int(s), kicks[s].tolist()] for s in sorted(kicks)],
        }
        damper = self.projection.damper
        if damper is not None:
            info["collision"] = {
                **damper.record(),
                "halvings": self.halvings,
                "stopped": bool(self.stop_reason),
                "stop_reason": self.stop_reason,
                "qp_row_fallbacks": self.projection.rows_qp.fallbacks if self.projection.rows_qp else 0,
            }
        return ReachInfo(**info)
