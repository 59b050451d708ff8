"""The points of an exported trajectory: times in integer nanoseconds, states, proven deviation.

A ROS 2 ``builtin_interfaces/Duration`` counts integer nanoseconds, so every point time is
chosen as an integer number of nanoseconds n_k after the trajectory's first sample t_0, and
the point's state is the trajectory's own at t_0 + n_k · 10⁻⁹ s (:meth:`planner.Trajectory.at`;
the last point, at the duration rounded down to the nanosecond, takes the state at the end: every
point time is within the trajectory, so ``traj.at`` takes each read back).

* **as few points as needed** (``rate`` None): from each point, the next is put as late as
  the quintic between them (:mod:`planner.export.quintic`) stays within ``tol`` of the
  motion: doubling then bisecting the segment's length (to 1 µs or 0.1 %) on the deviation
  sampled densely (a lower bound, so a length it refuses is too long), then the length found
  proven by the exact bound of :func:`~planner.export.quintic.deviation` (shortened by 5 %
  while it is not). Greedy furthest reach: a segment is never shortened for a later one's
  sake;
* **uniform** (``rate`` f [Hz]): n_k = round(k · 10⁹ / f) for every k with n_k ≤ the
  duration, and the end appended when it is not on that grid.

Either way the bound of every segment is computed and kept (:attr:`QuinticPoints.deviation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner._checks import MAX_SAMPLES, check_instance, check_positive, check_size
from planner.errors import NotConverged
from planner.export.quintic import deviation, normalized_taylor
from planner.trajectory import Trajectory

__all__ = ["QuinticPoints", "points", "DEFAULT_TOL", "MIN_TOL", "MIN_RATE", "MAX_RATE"]

#: [rad] The default bound on |quintic − motion| of the fewest points.
DEFAULT_TOL = 1e-6
#: [rad] The smallest tolerance taken: the bound's own rounding is ≲ 10⁻¹⁴ rad.
MIN_TOL = 1e-9
#: [Hz] The lowest rate (a point every 11.6 days): its period in nanoseconds, 10¹⁵, is exact
#: in float64 and far inside int64 (a rate of 5e-324 Hz would make it infinite).
MIN_RATE = 1e-6
#: [Hz] The highest rate (one point per microsecond).
MAX_RATE = 1e6

_NS = 1_000_000_000
#: The length search stops when its bracket is within max(_RESOLUTION_NS, length / _RESOLUTION).
_RESOLUTION_NS = 1_000
_RESOLUTION = 1_000
#: A bracket is cut into this many parts per round of the length search.
_SPLIT = 8
#: Most times of the sampled deviation of one candidate segment.
_MAX_GRID = 100_000


@dataclass(frozen=True, eq=False)
class QuinticPoints:
    """Points of a trajectory and the proven deviation of the quintics between them.

    Attributes
    ----------
    ns : ndarray (K,) of int64
        Point times [ns] after the trajectory's first sample, increasing, from 0.
    t : ndarray (K,)
        The trajectory times they stand for [s]: t_0 + ns · 10⁻⁹, and for the last point (at
        the duration rounded down to the nanosecond) the trajectory's end t_{N−1} itself.
    q, qd, qdd : ndarray (K, n)
        The trajectory's state there [rad, rad/s, rad/s²] (:meth:`planner.Trajectory.at`).
    deviation : ndarray (K − 1, n)
        [rad] Proven max over each segment of |quintic − traj.at(t)| per joint (the quintic
        of :mod:`planner.export.quintic` over the segment's nanosecond duration).
    rate : float or None
        [Hz] The uniform rate asked for, or None (the fewest points within ``tol``).
    tol : float or None
        [rad] The bound asked of the fewest points (None for a rate).
    """

    ns: np.ndarray
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    deviation: np.ndarray
    rate: float | None
    tol: float | None

    def __post_init__(self) -> None:
        """Freeze the arrays."""
        for key in ("ns", "t", "q", "qd", "qdd", "deviation"):
            getattr(self, key).setflags(write=False)

    def __len__(self) -> int:
        """Return the number of points K."""
        return int(self.ns.shape[0])

    @property
    def max_deviation(self) -> float:
        """[rad] The proven max |quintic − traj.at(t)| over the whole motion and every joint."""
        return float(self.deviation.max()) if self.deviation.size else 0.0

    def time_from_start(self) -> list[dict[str, int]]:
        """Return each point's ``builtin_interfaces/Duration``: {sec, nanosec}, 0 ≤ nanosec < 10⁹."""
        return [{"sec": int(n) // _NS, "nanosec": int(n) % _NS} for n in self.ns]


class _Motion:
    """A trajectory's motion seen from nanosecond times: states and segment bounds.

    The motion p = ``traj.polynomial`` is evaluated here from its public data (breaks, Taylor
    coefficients, origins) with the same Horner steps as :meth:`PiecewisePolynomial.__call__`
    (so the same numbers, bit for bit), without its checks: every time asked is within p by
    construction (:meth:`times`).
    """

    def __init__(self, traj: Trajectory):
        self.traj, self.p = traj, traj.polynomial
        self.t0 = float(traj.t[0])
        self.end_ns = int(math.floor(traj.duration * _NS))  # ≤ the duration: t_0 + ns 10⁻⁹ within it

    def times(self, ns: np.ndarray) -> np.ndarray:
        """Return t_0 + ns · 10⁻⁹ [s], clipped to the trajectory's end, and the end itself for its ns."""
        ns = np.asarray(ns)
        end = float(self.traj.t[-1])
        return np.where(ns == self.end_ns, end, np.minimum(self.t0 + ns.astype(float) / _NS, end))

    def evaluate(self, t: np.ndarray, orders: int) -> np.ndarray:
        """Return p^{(ν)}(t) for ν = 0 … orders − 1: (orders, M, n), t (M,) within p's breaks."""
        p = self.p
        k = np.minimum(np.maximum(np.searchsorted(p.breaks, t, side="right") - 1, 0), p.pieces - 1)
        s = (t - p.origins[k])[:, None]
        a = p.taylor[:, k]  # (d + 1, M, n)
        out = np.empty((orders,) + a.shape[1:])
        for nu in range(orders):
            if nu > p.degree:
                out[nu] = 0.0
                continue
            r = a[-1] + 0.0 * s
            for i in range(p.degree - 1, nu - 1, -1):
                r = a[i] + r * s / (i - nu + 1)
            out[nu] = r
        return out

    def states(self, ns: np.ndarray) -> np.ndarray:
        """Return (q, q̇, q̈) (3, K, n) at the times of ns (:meth:`planner.Trajectory.at`'s numbers)."""
        return self.evaluate(self.times(ns), 3)

    def bounds(self, ns: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Return the proven deviation (K − 1, n) of the quintics between the points ns."""
        durations = np.diff(np.asarray(ns, dtype=np.int64)).astype(float) / _NS
        return deviation(self.p, self.times(ns), durations, states)

    def sampled(self, a: int, lengths: np.ndarray) -> np.ndarray:
        """Max |H − p| on a grid of each quintic from a to a + lengths [ns]: lower bounds (C,).

        A candidate's grid has 4 times per piece of p it spans, at least 32, at most
        :data:`_MAX_GRID`; p is evaluated on the candidates' grids ``MAX_SAMPLES`` times at a
        time. Held out: a 60 s motion of 60,001 samples (a retimed 1 kHz stream) put 216,252
        grid times into one call of ``p``, and its export was refused ("t [s]: expected at
        most 200000 rows").
        """
        ends = a + np.asarray(lengths, dtype=np.int64)
        times = self.times(np.append(a, ends))
        start, stop = times[0], times[1:]
        pieces = (
            np.searchsorted(self.p.breaks, stop) - np.searchsorted(self.p.breaks, start, side="right") + 1
        )
        count = np.clip(4 * pieces, 32, _MAX_GRID)
        owner = np.repeat(np.arange(ends.shape[0]), count)
        first = np.cumsum(count) - count
        fraction = (np.arange(owner.shape[0]) - first[owner]) / (count[owner] - 1)
        t = np.minimum(start + (stop - start)[owner] * fraction, self.p.end)
        states = self.evaluate(times, 3)  # (3, C + 1, n)
        initial = np.broadcast_to(states[:, :1], (3, ends.shape[0], self.p.n))
        T = (ends - a) / _NS
        B = normalized_taylor(T, initial, states[:, 1:])[:, owner]  # (6, M, n)
        s = ((t - start) / T[owner])[:, None]
        value = B[5] / 120.0
        for i in range(4, -1, -1):
            value = B[i] / math.factorial(i) + value * s
        motion = np.concatenate(
            [self.evaluate(t[i : i + MAX_SAMPLES], 1)[0] for i in range(0, t.shape[0], MAX_SAMPLES)]
        )
        worst = np.max(np.abs(value - motion), axis=1)
        out = np.zeros(ends.shape[0])
        np.maximum.at(out, owner, worst)
        return out

    def proven(self, a: int, b: int) -> float:
        """Return the proven deviation of the one quintic from a to b [ns] (:func:`deviation`)."""
        ns = np.array([a, b], dtype=np.int64)
        return float(self.bounds(ns, self.states(ns)).max())

    def longest(self, a: int, guess: int, tol: float) -> int:
        """Return the longest segment length [ns] from a within tol (≥ 1 ns; module docstring).

        The sampled deviation (a lower bound: a length it refuses is refused) of candidates
        guess · 2^j / 4 (j = 0 … 5, and on) brackets the length, then rounds of
        :data:`_SPLIT` − 1 candidates across the bracket narrow it; the length found is then
        proven by the exact bound, shortened by 5 % while that bound exceeds tol.
        """
        rest = self.end_ns - a
        good, bad, base = 0, rest + 1, max(1, min(guess, rest) // 4)
        while bad > rest and good < rest:
            lengths = np.unique(np.minimum(base * 2 ** np.arange(6, dtype=np.int64), rest))
            lengths = lengths[lengths > good]
            good, bad = _bracket(good, bad, lengths, self.sampled(a, lengths) <= tol)
            base *= 2**6
        while bad <= rest and bad - good > max(_RESOLUTION_NS, good // _RESOLUTION, 1):
            lengths = np.unique(good + (bad - good) * np.arange(1, _SPLIT) // _SPLIT)
            lengths = lengths[(lengths > good) & (lengths < bad)]
            good, bad = _bracket(good, bad, lengths, self.sampled(a, lengths) <= tol)
        good = max(good, 1)
        while self.proven(a, a + good) > tol:
            if good == 1:
                raise NotConverged(
                    f"the quintic between points 1 ns apart at t = {self.t0 + a / _NS:.9g} s strays "
                    f"more than tol = {tol:.3g} rad from the motion: is it continuous there?",
                    status="not_reproduced",
                    solver="export",
                )
            good = max(1, (good * 19) // 20)
        return good


def _bracket(good: int, bad: int, lengths: np.ndarray, ok: np.ndarray) -> tuple[int, int]:
    """Narrow (good, bad) by increasing candidate lengths and whether each fits (up to the first misfit)."""
    failing = np.flatnonzero(~ok)
    if failing.size:
        bad = int(lengths[failing[0]])
        lengths = lengths[: failing[0]]
    return (int(lengths[-1]) if lengths.size else good), bad


def points(traj: Trajectory, *, rate=None, tol=DEFAULT_TOL) -> QuinticPoints:
    """Choose the points of ``traj`` for a controller that interpolates with quintics.

    Without ``rate``, as few points as needed for max_t |H(t) − q(t)| ≤ tol on every joint,
    H the controller's quintic between consecutive points (:mod:`planner.export.quintic`) and
    q(t) = ``traj.at(t)``; with ``rate``, uniform points (module docstring). The deviation of
    every segment is proven and kept either way.

    Parameters
    ----------
    traj : Trajectory
        The motion (its :attr:`~planner.Trajectory.polynomial`).
    rate : float, optional
        Uniform point rate f [Hz], :data:`MIN_RATE` ≤ f ≤ :data:`MAX_RATE`; duration · f + 2 ≤
        ``MAX_SAMPLES``.
    tol : float
        [rad] The bound of the fewest points, in [:data:`MIN_TOL`, 1] (ignored with ``rate``).

    Returns
    -------
    QuinticPoints

    Raises
    ------
    InvalidInput
        Not a Trajectory, a rate or tol out of range, too many points.
    NotConverged
        The motion cannot be followed within tol even by points 1 ns apart (a jump).
    """
    check_instance(traj, "traj", Trajectory, "a planner.Trajectory")
    motion = _Motion(traj)
    if rate is not None:
        rate = check_positive(rate, "rate [Hz]", min=MIN_RATE, max=MAX_RATE)
        check_size(
            traj.duration * rate + 2, f"points (duration {traj.duration:g} s at {rate:g} Hz)", cap=MAX_SAMPLES
        )
        grid = np.rint(np.arange(int(np.floor(traj.duration * rate)) + 2) * (_NS / rate)).astype(np.int64)
        grid = grid[grid <= motion.end_ns]
        ns = grid if grid[-1] == motion.end_ns else np.append(grid, motion.end_ns)
        tol = None
    else:
        tol = check_positive(tol, "tol [rad]", min=MIN_TOL, max=1.0)
        ns = _fewest(motion, tol)
    states = motion.states(ns)
    bound = motion.bounds(ns, states) if len(ns) > 1 else np.zeros((0, traj.n))
    return QuinticPoints(ns, motion.times(ns), states[0], states[1], states[2], bound, rate, tol)


def _fewest(motion: _Motion, tol: float) -> np.ndarray:
    """Return the point times [ns] of the greedy furthest reach (module docstring)."""
    if motion.end_ns == 0:
        return np.zeros(1, dtype=np.int64)
    out, a = [0], 0
    guess = max(1, motion.end_ns // 16)
    while a < motion.end_ns:
        check_size(len(out) + 1, "points within tol", cap=MAX_SAMPLES)
        step = motion.longest(a, guess, tol)
        a += step
        out.append(a)
        guess = step
    return np.array(out, dtype=np.int64)
