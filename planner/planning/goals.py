"""Goal configurations of a plan: a given configuration, or the free IK solutions of a hand pose.

* a configuration q_g (n,): refused (:class:`~planner.errors.InfeasibleProblem`) outside the
  joint limits or in collision on the exact model;
* a hand pose T (4, 4): where the arm has a closed-form IK (:func:`planner.ik.analytic`: ARMAR-,
  Panda- or SRS-like), the free solution nearest to the start
  (``nearest(T, start, collision=model)``: :func:`planner.ik.collision_free.nearest`), then
  its redundancy parameter sampled over every feasible interval of every branch
  (``solve_all(T, per_interval=...)``: evenly spaced, both ends included, all within the
  limits and reproducing T); else the numeric IK (:func:`planner.ik.solve_numeric`)
  from the start and from ``numeric_starts`` random in-limit configurations (seeded), distinct
  solutions kept. Of these, the configurations the exact model calls free are kept, nearest to
  the start first (Euclidean in the joints), at most ``count``; none →
  :class:`~planner.errors.Unreachable` saying how many solutions were found and that every one
  collides.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InfeasibleProblem, InvalidInput, NotConverged, Unreachable

__all__ = ["goal_configurations", "check_endpoint"]


def check_endpoint(model, q: np.ndarray, what: str) -> None:
    """Raise InfeasibleProblem when q (n,) is outside the limits or in collision (``what`` names it)."""
    arm = model.arm
    if not arm.within_limits(q, tol=1e-9):
        worst = int(np.argmax(np.maximum(arm.lower - q, q - arm.upper)))
        raise InfeasibleProblem(
            f"the {what} configuration is outside the joint limits: {arm.joint_names[worst]} = "
            f"{q[worst]:.6g} rad, limits [{arm.lower[worst]:.6g}, {arm.upper[worst]:.6g}]",
            status=f"{what}_outside_limits",
        )
    if model.in_collision(q):
        clearance, pair = model.nearest_pair(q)
        between = "" if pair is None else f" between {pair.names[0]} and {pair.names[1]}"
        unpaired = pair is not None and pair.kind == "self" and not arm.geometry.disabled
        hint = (
            "; no SRDF pair is disabled, so touching neighbour links collide: give the arm's SRDF"
            if unpaired
            else ""
        )
        raise InfeasibleProblem(
            f"the {what} configuration is in collision on the exact model (clearance "
            f"{clearance:.4g} m{between}, margin {model.margin:g} m){hint}",
            status=f"{what}_in_collision",
        )


def _ik_candidates(
    model, T: np.ndarray, start: np.ndarray, *, per_interval: int, numeric_starts: int, seed: int
):
    """IK solutions (m, n) of pose T and which solver gave them ("closed-form" or "numeric")."""
    from planner.ik import ArmarIK, PandaIK, SrsIK, solve_numeric
    from planner.ik.analytic import closed_form_of

    arm = model.arm
    solver = closed_form_of(arm)
    if solver is not None:
        try:
            spread = np.asarray(solver.solve_all(T, per_interval=per_interval), dtype=float)
        except Unreachable:
            return np.zeros((0, arm.n)), "closed-form"
        if solver.arm is not arm or not isinstance(solver, (ArmarIK, PandaIK, SrsIK)):
            return spread, "closed-form"  # NearIK, or a recognized ARMAR in another frame
        try:
            free = np.asarray(solver.nearest(T, start, collision=model), dtype=float)
        except Unreachable:  # no free sample on its grid: the spread's samples only
            return spread, "closed-form"
        return np.vstack([free[None, :], spread]), "closed-form"
    rng = np.random.default_rng(seed)
    starts = [start] + [rng.uniform(arm.lower, arm.upper) for _ in range(numeric_starts)]
    found: list[np.ndarray] = []
    for q0 in starts:
        try:
            q = np.asarray(
                solve_numeric(arm, T, q0, restarts=0, nearest=True, closed_form=False), dtype=float
            )
        except (NotConverged, Unreachable):
            continue
        if all(np.max(np.abs(q - other)) > 1e-6 for other in found):
            found.append(q)
    return (np.array(found) if found else np.zeros((0, arm.n))), "numeric"


def goal_configurations(
    model,
    start: np.ndarray,
    goal: np.ndarray,
    *,
    count: int = 8,
    per_interval: int = 24,
    numeric_starts: int = 16,
    seed: int = 0,
    what: str = "goal",
) -> tuple[np.ndarray, str, int]:
    """Return (goals (k, n), source, candidates): free goal configurations, nearest to ``start`` first.

    ``goal`` is a configuration (n,) or a hand pose (4, 4) (module docstring); ``source`` is
    "configuration", "closed-form" or "numeric", ``candidates`` the IK solutions found before
    the collision filter (1 for a configuration). ``what`` names the point in the messages
    ("goal", or a via point's "via[i]").

    Raises
    ------
    InfeasibleProblem
        A configuration goal outside the limits or in collision.
    Unreachable
        A pose with no IK solution within the limits, or none of them free.
    """
    arm = model.arm
    if goal.shape == (arm.n,):
        check_endpoint(model, goal, what)
        return goal[None, :].copy(), "configuration", 1
    if goal.shape != (4, 4):
        raise InvalidInput(
            f"{what}: expected a configuration ({arm.n},) or a hand pose (4, 4), got shape {goal.shape}"
        )
    Q, source = _ik_candidates(
        model, goal, start, per_interval=per_interval, numeric_starts=numeric_starts, seed=seed
    )
    if Q.shape[0] == 0:
        raise Unreachable(
            f"the {what} pose has no inverse-kinematics solution within the joint limits ({source} IK"
            + ("" if source == "closed-form" else f", from the start and {numeric_starts} random starts")
            + ")"
        )
    free = ~model.in_collision_batch(Q)
    if not np.any(free):
        raise Unreachable(
            f"every one of the {Q.shape[0]} inverse-kinematics solutions of the {what} pose ({source} IK) "
            f"is in collision on the exact model (margin {model.margin:g} m)"
        )
    F = Q[free]
    order = np.argsort(np.linalg.norm(F - start, axis=1), kind="stable")
    return F[order[:count]], source, int(Q.shape[0])
