"""The Panda's nearest solution next to its continua, by a certified local solve.

Two continua: the shoulder's (q2 = 0: z3 = z1, only q1 + q3 is determined) and, on an arm
whose q4 reaches it, the elbow's (joint 5's axis through the shoulder: at q4 = q4* every arm
plane ψ holds, ``PandaParams.elbow_singular``). Next to them the closed form is
ill-conditioned (the arm plane is determined only to ~ε / |q4 − q4*|, the split of q1 + q3
to ~ε / |sin q2|): on a URDF written with rounded constants the ideal arm's closed form is
then up to 1e-5 rad off, and a joint next to its limit can be computed over it, which drops
the branch. There the nearest solution to q_ref,

    q* = argmin Σ w_j (q_j − q_ref,j)²   s.t.   T(q) = T*,   lower ≤ q ≤ upper,

is also sought locally on the arm's own kinematics (:class:`planner.ik.polish.Polisher`):

* from q_ref clipped into the limits: Newton onto T(q) = T* (a near q_ref reaches the
  family of q_ref's arm plane and split), then the descent along the solutions to the
  locally nearest one;
* from the closed form's answer: the same polish and descent (its accuracy to 1e-12).

On the shoulder's continuum (|sin q2| < SINGULAR_SPLIT) the descent leaves the split of
q1 + q3 where it stalls (the two columns of J are equal there: the split is free to first
order, and nothing pulls it to q_ref): each result is re-split nearest to q_ref (PandaIK's
``_split``, kept where it passes the check) and descended again. Both at once (q2 = 0 and q4
next to q4*: the axes of joints 1, 3 and 5 nearly on one line), a pose error τ buys a
distance ~τ / |q4 − q4*| along the nearly free turn q1 + q3 against q5: the descents stop at
‖e‖ ≤ :data:`DESCENT_TOL` = 1e-12, the tightest tolerance of ``solve_numeric``, so that the
two answer the same problem.

Each result is a candidate only when it passes the solver's answer check (within the
limits, T(q) reproduces T* by forward kinematics): the nearest of the candidates and the
closed form's answer is returned. It runs when q_ref or the answer has |sin q2| <
:data:`NEAR_SHOULDER` or |q4 − q4*| < :data:`NEAR_CONTINUUM`, or q_ref has a joint within
:data:`NEAR_LIMIT` of a limit; elsewhere nothing here runs.
"""

from __future__ import annotations

import math
from operator import sub

import numpy as np

from planner.ik.panda.closed_form import SINGULAR_SPLIT
from planner.ik.polish import Polisher

__all__ = ["DESCENT_TOL", "NEAR_CONTINUUM", "NEAR_LIMIT", "NEAR_SHOULDER", "ContinuumRefiner"]

NEAR_CONTINUUM = 1e-2  # rad: |q4 − q4*| of q_ref or of the answer below this: the local solve runs
NEAR_SHOULDER = 1e-3  # |sin q2| of q_ref or of the answer below this: the local solve runs
NEAR_LIMIT = 1e-6  # rad: a joint of q_ref or of the answer this close to a limit: the local solve runs
_POLISHED_TOL = 5e-13  # ‖e‖ [m, rad] a polished start must reach before its descent (< DESCENT_TOL)
DESCENT_TOL = 1e-12  # ‖e‖ [m, rad] the descent keeps (planner.ik.solve_numeric's tightest tol)
_PATIENCE = 20  # Newton iterations without halving ‖e‖ before a polish stops (slow at a singularity)


class ContinuumRefiner:
    """The local solve of the nearest problem next to the continua (module docstring).

    Parameters
    ----------
    arm : Arm
        The arm (its forward kinematics is the truth).
    lower, upper : ndarray (7,)
        The limits [rad] the answers keep (the solver's, maybe shrunk by a margin).
    elbow : tuple of float
        The q4 values [rad] of the elbow's continuum (``PandaParams.elbow_singular``).
    passes : callable
        The solver's answer check: (Ts (N, 4, 4), Q (N, k, 7)) → (N, k) bool.
    split : callable
        The solver's re-split of singular shoulders: (rows (k, 7), q_ref, T, wts) → rows
        (PandaIK._split: q1 + q3 split nearest to q_ref where |sin q2| < SINGULAR_SPLIT and
        the split row passes the check).
    """

    def __init__(self, arm, lower: np.ndarray, upper: np.ndarray, elbow: tuple[float, ...], passes, split):
        self._elbow = tuple(float(e) for e in elbow)
        self.lower, self.upper = lower, upper
        self._lower, self._upper = lower.tolist(), upper.tolist()  # Python floats for runs()
        self._passes = passes
        self._split = split
        self._arm = arm
        self._polisher: Polisher | None = None  # built at the first local solve

    def runs(self, q_ref: np.ndarray, q: np.ndarray) -> bool:
        """Return whether the local solve runs for q_ref (7,) and the answer q (7,).

        When q_ref or q is next to a continuum (|sin q2| < :data:`NEAR_SHOULDER`, |q4 − q4*| <
        :data:`NEAR_CONTINUUM`) or q_ref has a joint within :data:`NEAR_LIMIT` of a limit (not
        the answer: a nearest answer often rests on a limit). In Python floats: it runs on
        every call of ``nearest``.
        """
        r = q_ref.tolist()
        a1, a3 = q.item(1), q.item(3)
        if abs(math.sin(r[1])) < NEAR_SHOULDER or abs(math.sin(a1)) < NEAR_SHOULDER:
            return True
        if self._elbow and any(min(abs(r[3] - e), abs(a3 - e)) < NEAR_CONTINUUM for e in self._elbow):
            return True
        return min(min(map(sub, r, self._lower)), min(map(sub, self._upper, r))) < NEAR_LIMIT

    def nearest(self, T: np.ndarray, q_ref: np.ndarray, q: np.ndarray, wts) -> np.ndarray:
        """Return the nearest to q_ref of q (a checked answer) and the local solves' results.

        T (4, 4) the pose, q_ref (7,), q (7,) [rad], wts (7,) or None (all 1). A local
        result replaces q only when it passes the answer check and is strictly nearer.
        """
        w = np.ones(7) if wts is None else wts
        best, best_d = q, float(np.sum(w * (q - q_ref) ** 2))
        for start in (np.clip(q_ref, self.lower, self.upper), q):
            r = self._local(T, start, q_ref, wts)
            if r is not None:
                d = float(np.sum(w * (r - q_ref) ** 2))
                if d < best_d:
                    best, best_d = r, d
        return best

    def _local(self, T: np.ndarray, start: np.ndarray, q_ref: np.ndarray, wts) -> np.ndarray | None:
        """Return Newton from start onto T, descended toward q_ref, when it passes the check; else None.

        A result on the shoulder's continuum is re-split nearest to q_ref and descended again
        (module docstring).
        """
        if self._polisher is None:
            self._polisher = Polisher(self._arm.with_limits(lower=self.lower, upper=self.upper))
        r, err = self._polisher.polish(T, start, patience=_PATIENCE)
        if not err <= _POLISHED_TOL:
            return None
        r = self._descend(T, r, q_ref, wts)
        if abs(math.sin(r[1])) < SINGULAR_SPLIT:
            r = self._descend(T, self._split(r[None].copy(), q_ref, T, wts)[0], q_ref, wts)
        return r if self._passes(T[None], r[None, None])[0, 0] else None

    def _descend(self, T: np.ndarray, r: np.ndarray, q_ref: np.ndarray, wts) -> np.ndarray:
        """Return the descent from the solution r toward q_ref (to ‖e‖ ≤ DESCENT_TOL), clipped."""
        assert self._polisher is not None  # built by _local
        r = self._polisher.descend(T, r, q_ref, weights=wts, tol=DESCENT_TOL)
        return np.clip(r, self.lower, self.upper)
