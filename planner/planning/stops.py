"""Motions through stops: via points where the arm rests, each leg planned alone, then joined.

A motion through via points v_1 … v_k with a stop at each (q̇ = q̈ = 0 there) is k + 1
rest-to-rest legs: leg i from v_i to v_{i+1} (v_0 the start, v_{k+1} the goal), each a
uniform C² piecewise cubic of K_i knots over its own shortest duration T_i, interval
h_i = T_i / (K_i − 1) (:mod:`planner.planning.pipeline`). A via point is a configuration
(n,), or a hand pose (4, 4) whose configuration the leg's goal IK chooses
(:mod:`planner.planning.goals`), as for a pose goal. A via point without a stop, or with a
given time, is refused (the leg times come from the limits; a pass-through would need the
legs optimized together).

The legs are joined into one uniform cubic of step h (what a
:class:`~planner.trajectory.Trajectory` keeps): leg i is **slowed** by the factor
σ_i = m_i h / h_i ≥ 1 with m_i = ⌈h_i / h⌉, and each of its intervals cut into m_i (the cubic
of an interval is unchanged by the cut: its knot states are sampled at the cut points, its
jerk repeated). Slowing is a time scaling q_i(t / σ_i): the same path (so the same
clearance), velocity / σ, acceleration / σ², jerk / σ³ (so within the same limits), still at
rest at both ends. h is chosen among h_i / m (m = 1, 2, …) for the shortest total duration
Σ_i m_i (K_i − 1) h with at most :data:`MAX_JOINED_KNOTS` knots (the fewest knots among those
within :data:`DURATION_SLACK` of it).
"""

from __future__ import annotations

import numpy as np

from planner._checks import show
from planner.errors import InvalidInput
from planner.trajopt.transcription import Solution

__all__ = ["DURATION_SLACK", "MAX_JOINED_KNOTS", "common_step", "join", "stop_targets"]

#: Most knots of a joined motion (its cubic is kept with the trajectory and saved with it).
MAX_JOINED_KNOTS = 2_000

#: Relative excess over the shortest joined duration accepted for fewer knots.
DURATION_SLACK = 0.01


def stop_targets(arm, via) -> list[np.ndarray]:
    """Return the targets of via points with a stop: configurations (n,) [rad] or hand poses (4, 4).

    ``via``: a list of :class:`planner.trajopt.Via` with ``stop=True`` and no time (``t=None``),
    of kind ``"q"`` (n joints, within the limits) or ``"pose"``; their tolerances are met
    exactly (the leg ends on the point). Raises InvalidInput for anything else, saying why.
    """
    from planner.trajopt.via import MAX_VIAS, Via

    if via is None:
        return []
    if isinstance(via, (Via, str)) or not isinstance(via, (list, tuple)):
        raise InvalidInput(f"via must be a list of planner.trajopt.Via, got {show(via)}")
    if len(via) > MAX_VIAS:
        raise InvalidInput(f"via: at most {MAX_VIAS} via points, got {len(via)}")
    out = []
    for i, v in enumerate(via):
        if not isinstance(v, Via):
            raise InvalidInput(f"via[{i}] must be a planner.trajopt.Via, got {show(v)}")
        if not v.stop:
            raise InvalidInput(
                f"via[{i}]: planner.plan takes via points with a stop only (Via(..., stop=True)): each "
                "leg between stops is planned and certified alone; a pass-through point is not supported"
            )
        if v.t is not None:
            raise InvalidInput(
                f"via[{i}]: planner.plan times every leg by the rate limits; give t=None (got t = {v.t:g} s)"
            )
        if v.kind == "position":
            raise InvalidInput(
                f"via[{i}]: planner.plan takes a configuration or a hand pose (4, 4) as a via point, "
                "not a hand position (its goal IK needs an orientation)"
            )
        if v.kind == "q":
            if v.value.shape != (arm.n,):
                raise InvalidInput(f"via[{i}]: a configuration of {arm.n} joints, got shape {v.value.shape}")
            out.append(arm.check_q(v.value, f"via[{i}] configuration"))
        else:
            out.append(np.array(v.value, dtype=float))
    return out


def common_step(steps, intervals, *, cap: int = MAX_JOINED_KNOTS) -> float:
    """Return the joined grid's step h [s] for legs of steps h_i [s] and K_i − 1 intervals (module docstring).

    ``steps`` (L,) > 0, ``intervals`` (L,) ≥ 1. InvalidInput when even the coarsest candidate
    (h = max h_i) needs more than ``cap`` knots.
    """
    h_i = np.asarray(steps, dtype=float)
    k_i = np.asarray(intervals, dtype=int)
    best: list[tuple[float, int, float]] = []
    for h0 in h_i:
        for m in range(1, cap + 1):
            h = h0 / m
            counts = np.ceil(h_i / h * (1.0 - 1e-12)).astype(int)
            knots = int(np.sum(counts * k_i)) + 1
            if knots > cap:
                break
            best.append((float(np.sum(counts * k_i) * h), knots, h))
    if not best:
        raise InvalidInput(
            f"the legs' grids cannot be joined within {cap} knots (steps {h_i.tolist()} s, intervals "
            f"{k_i.tolist()})"
        )
    shortest = min(b[0] for b in best)
    within = [b for b in best if b[0] <= shortest * (1.0 + DURATION_SLACK)]
    return min(within, key=lambda b: (b[1], b[0]))[2]


def join(legs: list[Solution]) -> tuple[Solution, list[Solution], np.ndarray]:
    """Join rest-to-rest legs into one uniform cubic (module docstring).

    Returns (joined, slowed, first): the joined :class:`Solution` (N knots over Σ T_i' [s]),
    each leg slowed by its σ_i (:class:`Solution` (K_i, n) over T_i' = σ_i T_i), and the index
    of each leg's first knot in the joined grid (L + 1,; the last entry N − 1). Consecutive
    legs must meet: leg i + 1 starts where leg i ends, both at rest.
    """
    steps = [leg.duration / (leg.q.shape[0] - 1) for leg in legs]
    intervals = [leg.q.shape[0] - 1 for leg in legs]
    h = common_step(steps, intervals)
    slowed, parts = [], []
    first = [0]
    for leg, h_leg, k in zip(legs, steps, intervals, strict=True):
        m = int(np.ceil(h_leg / h * (1.0 - 1e-12)))
        sigma = m * h / h_leg
        T = m * k * h
        s = Solution(leg.q.copy(), leg.qd / sigma, leg.qdd / sigma**2, leg.jerk / sigma**3, T)
        slowed.append(s)
        q, qd, qdd, _ = s.sample(np.linspace(0.0, T, m * k + 1))
        q[0], q[-1] = s.q[0], s.q[-1]  # the ends exactly: the legs meet there, at rest
        qd[[0, -1]], qdd[[0, -1]] = 0.0, 0.0
        parts.append((q, qd, qdd, np.repeat(s.jerk, m, axis=0)))
        first.append(first[-1] + m * k)
    q = np.vstack([parts[0][0]] + [p[0][1:] for p in parts[1:]])
    qd = np.vstack([parts[0][1]] + [p[1][1:] for p in parts[1:]])
    qdd = np.vstack([parts[0][2]] + [p[2][1:] for p in parts[1:]])
    jerk = np.vstack([p[3] for p in parts])
    joined = Solution(q, qd, qdd, jerk, h * first[-1])
    return joined, slowed, np.array(first)
