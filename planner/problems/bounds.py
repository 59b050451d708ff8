"""How long each segment of a task must last at the arm's velocity limits: a lower bound [s].

A segment is the motion between two points of given time (the start at 0, a via point with
``t``, the end at T), through the free via points between them. A motion that passes the
configurations c_0, c_1, …, c_m in that order within |q̇_j| ≤ v_max,j takes at least

    τ(c) = Σ_k max_j |c_k+1,j − c_k,j| / v_max,j    [s]

(joint j covers at least |Δc_j| between consecutive points). The segment lasts at least the
least τ over the IK solutions of its via poses, whatever the knots, the cost or the
acceleration (a task bounds none: a problem with a task has no ``[limits]``). The solution
sets are those of the arm's closed form (:func:`planner.ik.analytic`: every branch and
interval of the redundancy, ``solve_all``), sampled; the least τ over the samples is found by
dynamic programming over the chain, and the bound subtracts for each configuration of the
chain the sampling's resolution (half the largest distance, in the metric above, from a
sample of its set to the nearest other one: a solution between two samples of a smooth
solution curve is within it of one). A via point with a tolerance, a hand position or a
configuration with a tolerance constrains no configuration here and is left out (leaving a
point out only lowers the bound).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import PlannerError

__all__ = ["PER_INTERVAL", "SegmentBound", "segment_bounds"]

#: Redundancy samples per interval and branch of a pose's IK solution set (``solve_all``).
PER_INTERVAL = 100
_CHUNK = 256  # rows of a distance matrix computed at once


@dataclass(frozen=True)
class SegmentBound:
    """The lower bound of one segment.

    ``index`` 1, 2, … in time order; ``start``, ``end`` its given times [s]; ``bound`` [s]
    τ at ``configurations`` minus ``allowance`` (the sampling's resolution, module
    docstring); ``configurations`` (m + 1, n) [rad] the sampled chain of least τ, from the
    segment's first configuration to its last (the points left out are not in it).
    """

    index: int
    start: float
    end: float
    bound: float
    configurations: np.ndarray
    allowance: float

    @property
    def duration(self) -> float:
        """The segment's given duration [s]."""
        return self.end - self.start


def _metric(A: np.ndarray, B: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """Return max_j |A_i,j − B_k,j| / v_max,j for every pair: (len(A), len(B)) [s]."""
    out = np.empty((len(A), len(B)))
    for i in range(0, len(A), _CHUNK):
        out[i : i + _CHUNK] = np.max(np.abs(A[i : i + _CHUNK, None, :] - B[None, :, :]) / v_max, axis=2)
    return out


def _resolution(S: np.ndarray, v_max: np.ndarray) -> float:
    """Half the largest distance [s] from a sample of S to its nearest other sample (0 for one)."""
    if len(S) < 2:
        return 0.0
    D = _metric(S, S, v_max)
    np.fill_diagonal(D, np.inf)
    return 0.5 * float(np.max(np.min(D, axis=1)))


def _solution_set(solver, via) -> np.ndarray | None:
    """Return the sampled configurations (k, n) a via point allows, or None when it constrains none."""
    if via.tol > 0.0 or via.kind == "position" or (via.kind == "pose" and via.rot_tol > 0.0):
        return None
    if via.kind == "q":
        return np.asarray(via.value, dtype=float)[None]
    return np.asarray(solver.solve_all(via.value, per_interval=PER_INTERVAL), dtype=float)


def _least_chain(sets: list[np.ndarray], v_max: np.ndarray) -> tuple[float, np.ndarray]:
    """Return the least τ over one configuration per set, in order, and its chain (m + 1, n)."""
    cost = np.zeros(len(sets[0]))
    back = []
    for A, B in zip(sets[:-1], sets[1:], strict=True):
        total = cost[:, None] + _metric(A, B, v_max)
        back.append(np.argmin(total, axis=0))
        cost = total[back[-1], np.arange(len(B))]
    k = int(np.argmin(cost))
    chain = [sets[-1][k]]
    for S, came in zip(reversed(sets[:-1]), reversed(back), strict=True):
        k = int(came[k])
        chain.append(S[k])
    return float(np.min(cost)), np.array(chain[::-1])


def segment_bounds(problem, task) -> list[SegmentBound] | None:
    """Return the lower bound of every segment of ``task`` (module docstring), or None.

    ``problem``: its ``arm`` (with ``v_max``) and ``q0``; ``task``: a
    :class:`planner.problems.tasks.Task` (via points, target, duration). None when the arm
    has no velocity limits or no closed-form IK, or when an IK set cannot be sampled.
    """
    from planner.ik.analytic import closed_form_of

    arm = problem.arm
    solver = closed_form_of(arm)
    if arm.v_max is None or solver is None:
        return None
    v_max = np.asarray(arm.v_max, dtype=float)
    target = np.asarray(task.target, dtype=float)
    points: list[tuple[float | None, np.ndarray | None]] = [(0.0, np.asarray(problem.q0, dtype=float)[None])]
    try:
        for v in task.via:
            points.append((v.t, _solution_set(solver, v)))
        end = None if target.shape != (4, 4) else solver.solve_all(target, per_interval=PER_INTERVAL)
    except PlannerError:
        return None
    points.append((task.duration, None if end is None else np.asarray(end, dtype=float)))
    anchors = [i for i, (t, _) in enumerate(points) if t is not None]
    out = []
    for index, (a, b) in enumerate(zip(anchors[:-1], anchors[1:], strict=True), start=1):
        sets = [S for _, S in points[a : b + 1] if S is not None]
        if len(sets) < 2:
            continue
        tau, chain = _least_chain(sets, v_max)
        shares = [1.0 if k in (0, len(sets) - 1) else 2.0 for k in range(len(sets))]
        allowance = sum(w * _resolution(S, v_max) for w, S in zip(shares, sets, strict=True))
        start, stop = points[a][0], points[b][0]
        assert start is not None and stop is not None  # anchors have times
        out.append(SegmentBound(index, start, stop, max(tau - allowance, 0.0), chain, allowance))
    return out
