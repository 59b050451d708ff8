"""Seeded targets over an arm's reachable workspace.

A target is the forward kinematics of a joint configuration drawn uniformly from the
joint-limit box:

    q ~ U([lower, upper])  (n,),   target = FK(q)  (a (3,) hand position [m], or the
    (4, 4) hand pose when the problem's target is a pose).

Every target drawn this way is reachable within the joint limits by construction (q is a
witness). The distribution is uniform over the *configuration* box, not over the
workspace volume: regions reached by many configurations (the middle of the workspace)
are denser than its boundary. Targets closer than ``min_distance`` to the start hand
position are rejected and redrawn (a reach that starts at its goal has no motion to
compare); the first ``samples`` accepted draws are kept, so the targets of a seed are a
prefix of the targets of the same seed with more samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner._checks import MAX_SEED
from planner.errors import InvalidInput

__all__ = ["Target", "draw", "MIN_DISTANCE", "MAX_DRAWS_PER_TARGET"]

MIN_DISTANCE = 0.01  # m: a target at least 1 cm from the start hand position
MAX_DRAWS_PER_TARGET = 1000  # rejection draws allowed per accepted target


@dataclass(frozen=True)
class Target:
    """One drawn target.

    Its index in the draw, the witness configuration ``q`` (n,) [rad], the hand position
    ``position`` (3,) [m] and, for a pose problem, ``pose`` (4, 4) (else ``None``).
    """

    index: int
    q: tuple
    position: tuple
    pose: tuple | None

    @property
    def value(self) -> np.ndarray:
        """The target given to the controllers: the pose (4, 4) or the position (3,)."""
        return np.array(self.pose) if self.pose is not None else np.array(self.position)


def draw(arm, q0, samples: int, *, seed: int, pose: bool = False, min_distance: float = MIN_DISTANCE):
    """Draw ``samples`` targets of ``arm`` with ``numpy.random.default_rng(seed)``.

    Parameters
    ----------
    arm : Arm
        The arm (its ``lower``, ``upper`` (n,) [rad] and forward kinematics).
    q0 : (n,) array
        The start configuration [rad]; targets within ``min_distance`` [m] of its hand
        position are redrawn.
    samples : int
        Number of targets (≥ 1).
    seed : int
        Seed of the generator (0 ≤ seed ≤ 2⁶³ − 1).
    pose : bool
        Return hand poses (4, 4) as the targets (else hand positions (3,)).

    Returns
    -------
    list of :class:`Target`, in draw order.
    """
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise InvalidInput(f"samples must be an integer ≥ 1, got {samples!r}")
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
        raise InvalidInput(f"seed must be an integer ≥ 0 and ≤ {MAX_SEED}, got {seed!r}")
    rng = np.random.default_rng(seed)
    start = arm.position(np.asarray(q0, dtype=float))
    out: list[Target] = []
    draws = 0
    while len(out) < samples:
        draws += 1
        if draws > MAX_DRAWS_PER_TARGET * samples:
            raise InvalidInput(
                f"only {len(out)} of {samples} targets found at least {min_distance} m from the start "
                f"hand position after {draws - 1} draws: the arm's workspace is too small for that distance"
            )
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)
        p = T[:3, 3]
        if np.linalg.norm(p - start) < min_distance:
            continue
        out.append(
            Target(
                index=len(out),
                q=tuple(float(v) for v in q),
                position=tuple(float(v) for v in p),
                pose=tuple(tuple(float(v) for v in row) for row in T) if pose else None,
            )
        )
    return out
