"""Exact solutions from an answer that the Newton polish leaves short of SOLUTION_TOL.

A *solution* of a pose T is a q within the limits whose forward kinematics reproduces T to
``SOLUTION_TOL`` = 1e-12 (max(‖Δp‖ [m], max |ΔR_ij|), :mod:`planner.ik.srs.solver`). The
closed form's answer near a singular configuration, or on an arm that is SRS only to a
misfit, can reproduce T to 1e-12 … 1e-9 only, and Newton within the limits
(:meth:`planner.ik.polish.Polisher.polish`, damped) can stall there: seen on the nominal iiwa
14 URDF with θ2 = −1e-6 and five joints on their limits, an answer at 3.7e-11 whose exact
solution on its branch lies 5e-11 rad beyond the θ6 limit. Such an answer is not returned;
:func:`nearest_exact` looks for the nearest solution to q_ref from it instead:

* the starts: the answer polished (damped Newton), that finished by undamped Gauss–Newton
  within the box (:meth:`Polisher.finish`: it moves the free joints along the self-motion
  away from the bound, 1.3e-15 in the case above), the same with the joints on a bound held
  there (an active set: the free joints solve the pose, overdetermined but consistent at a
  corner of the box), and the local solve from q_ref (Newton from q_ref clipped into the
  limits, then finished);
* every start that is a solution descended toward q_ref along the solutions with
  ‖e‖ ≤ 1e-13 (:meth:`Polisher.descend`, a KKT point of the nearest problem on its piece);
* the numeric IK from q_ref (:func:`planner.ik.solve_numeric`, ``closed_form=False``,
  tol = SOLUTION_TOL: its reach from q_ref and random starts, then its own descent).

The nearest of those that is a solution (checked by the caller's ``solves``, Pinocchio FK
and the limits) is the answer; None when none is (the caller raises). This runs only for an
answer that misses SOLUTION_TOL (the exact arm's closed-form answers are exact to ~1e-15
and never reach it).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner.errors import PlannerError
from planner.ik.numeric import solve_numeric

__all__ = ["DESCENT_TOL", "nearest_exact"]

DESCENT_TOL = 1e-13  # m and rad: ‖e‖ of the solutions the descents move along
_REF_PATIENCE = 20  # the local solve from q_ref: Newton iterations without halving ‖e‖ before it stops
_ON_BOUND = 1e-12  # rad: a joint this near its bound is on it (held in the active-set start)


def nearest_exact(
    polisher,
    T: np.ndarray,
    q: np.ndarray,
    q_ref: np.ndarray,
    w: np.ndarray,
    *,
    rows: np.ndarray,
    solves: Callable[[np.ndarray], bool],
    tol: float,
) -> np.ndarray | None:
    """Return the nearest to q_ref of the solutions found from q (module docstring), or None.

    q (7,) within the limits, q_ref (7,), w (7,) ≥ 0 the weights of Σ w_j (q_j − r_j)²;
    ``rows`` (k, 7): the search's other candidates, nearest first; ``solves(x)`` says whether
    x is a solution (pose error ≤ ``tol`` [m, rad], within the limits).
    """
    lower, upper = polisher.lower, polisher.upper

    def dist(x):
        return float(w @ (x - q_ref) ** 2)

    found: list = []

    def offer(x) -> None:
        """Keep x, and its descent toward q_ref, where they are solutions."""
        if solves(x):
            found.append(x)
            d = polisher.descend(T, x, q_ref, weights=w, tol=DESCENT_TOL)
            if solves(d):
                found.append(d)

    for x in _starts(polisher, T, q) + polisher.into_limits(T, q, tol=DESCENT_TOL):
        offer(x)
    r, _ = polisher.polish(T, np.clip(q_ref, lower, upper), patience=_REF_PATIENCE)
    offer(r)
    offer(polisher.finish(T, r)[0])
    try:
        x = solve_numeric(polisher.arm, T, q_ref, closed_form=False, tol=tol, certify=False)
    except PlannerError:  # no numeric answer either (NotConverged proves nothing)
        pass
    else:
        if solves(x):
            found.append(x)
    # the next candidates, nearest first, while one might still be nearer than the best found
    for row in rows:
        if found and not dist(row) < min(dist(x) for x in found):
            break
        for x in _starts(polisher, T, np.clip(row, lower, upper)):
            if solves(x):
                offer(x)
                break
    if not found:
        return None
    return min(found, key=dist)


def _starts(polisher, T: np.ndarray, q: np.ndarray) -> list[np.ndarray]:
    """Return q (7,), polished (Newton), finished (Gauss–Newton), finished with its bound joints held."""
    lower, upper = polisher.lower, polisher.upper
    p, _ = polisher.polish(T, q)
    out = [q, p, polisher.finish(T, p)[0]]
    on = (np.abs(q - lower) <= _ON_BOUND) | (np.abs(q - upper) <= _ON_BOUND)
    if on.any():  # the active set: the joints on their bounds held there
        out.append(polisher.finish(T, q, held=on)[0])
    return out
