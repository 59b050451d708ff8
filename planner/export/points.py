"""The points of an exported trajectory: times in integer nanoseconds, states, proven deviation.

A ROS 2 ``builtin_interfaces/Duration`` counts integer nanoseconds, so every point time is
chosen as an integer number of nanoseconds n_k after the trajectory's first sample t_0, and
the point's state is the trajectory's own at t_0 + n_k · 10⁻⁹ s (:meth:`planner.Trajectory.at`;
the last point, at the duration rounded down to the nanosecond, takes the state at the end: every
point time is within the trajectory, so ``traj.at`` takes each read back).

* **as few points as needed** (``rate`` None): from each point, the next is put as late as
  the quintic between them (:mod:`planner.export.quintic`) stays within ``tol`` of the
  motion. Every candidate length is decided exactly
  (:func:`~planner.export.quintic.from_one_start`: attained values and Bernstein upper bounds
  on the stretches between p's breaks, the exact range only where they leave it open), many
  per round: a geometric bracket about the last segment's length, then candidates about the
  length where the error, interpolated as a power of the length, reaches tol, until the
  bracket is within 1 µs or 0.1 %. Greedy furthest reach: a segment is never shortened for a
  later one's sake; the bound of the points is computed again at the end and checked;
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
from planner.export.quintic import deviation, from_one_start, taylor_at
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
#: (candidate, stretch of p) pairs decided at once by the length search.
_CHUNK = 20_000
#: Offsets of the candidates about the predicted length, in the bracket's widths.
_SPREAD = np.array([-0.5, -0.3, -0.18, -0.1, -0.06, -0.035, 0.0, 0.035, 0.06, 0.1, 0.18, 0.3, 0.5])
#: [rad] A candidate fits when its exact bound is ≤ tol − _MARGIN: the points' bound, computed
#: again for all segments at once by :func:`deviation` (its own rounding, ≲ 10⁻¹⁵ rad apart for
#: joint values of a few radians), then stays ≤ tol.
_MARGIN = 1e-13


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
        p = self.p  # the Taylor coefficients of each piece at its left break (S, n, d + 1)
        self.left = np.moveaxis(taylor_at(p.taylor, (p.breaks[:-1] - p.origins)[:, None], p.degree), 0, -1)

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

    def within(
        self, a: int, here: np.ndarray, start: np.ndarray, lengths: np.ndarray, tol: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Whether each quintic from a to a + lengths [ns] (increasing) is within tol; a size of its error.

        Exact (:func:`~planner.export.quintic.from_one_start`), on the candidates in order, at
        most about :data:`_CHUNK` (candidate, stretch) pairs at a time and none after a chunk
        with a misfit (the search takes the lengths up to the first misfit). Returns (fits (C,)
        of bool, estimate (C,) [rad]); candidates not evaluated are misfits of estimate inf.
        """
        times = self.times(np.append(a, a + lengths))
        ends = times[1:]
        spans = np.searchsorted(self.p.breaks, ends, side="left") - np.searchsorted(
            self.p.breaks, times[0], side="right"
        )
        fits = np.zeros(lengths.shape[0], dtype=bool)
        estimate = np.full(lengths.shape[0], np.inf)
        i = 0
        while i < lengths.shape[0]:
            j = i + 1
            while j < lengths.shape[0] and (max(spans[j], 0) + 1) * (j + 1 - i) <= _CHUNK:
                j += 1
            fits[i:j], estimate[i:j] = from_one_start(
                self.p,
                self.left,
                times[0],
                here,
                start,
                ends[i:j],
                lengths[i:j] / _NS,
                self.evaluate(ends[i:j], 3),
                tol,
            )
            if not np.all(fits[i:j]):
                break
            i = j
        return fits, estimate

    def longest(self, a: int, guess: int, tol: float) -> int:
        """Return the longest segment length [ns] from a within tol (≥ 1 ns; module docstring).

        Each round decides candidate lengths exactly (:meth:`within`) and keeps the last fit
        before the first misfit (good) and that misfit (bad). The first round: guess · 2^(j/2),
        j = −4 … 4; then a cluster about the length where the error, interpolated as a power of
        the length between good and bad (the 6th by default: a quintic's error order), reaches
        tol, and the bracket's quarters; until good is the end or bad − good ≤ max(1 µs, 0.1 %).
        """
        rest = self.end_ns - a
        start = self.states(np.array([a]))
        t = float(self.times(np.array([a]))[0])
        k = int(self.p.piece_of(t))  # p's Taylor coefficients at a (n, d + 1)
        here = taylor_at(self.p.taylor[:, [k]], np.array([[t - self.p.origins[k]]]), self.p.degree)[:, 0].T
        good, bad, e_good, e_bad = 0, rest + 1, 0.0, np.inf
        lengths = np.rint(guess * 2.0 ** (np.arange(-3, 4) / 2)).astype(np.int64)
        while True:
            lengths = np.unique(np.clip(lengths, 1, rest))
            lengths = lengths[(lengths > good) & (lengths < bad)]
            if lengths.size:
                fits, estimate = self.within(a, here, start, lengths, tol - _MARGIN)
                failing = np.flatnonzero(~fits)
                last = failing[0] if failing.size else lengths.shape[0]
                if failing.size:
                    bad, e_bad = int(lengths[last]), float(estimate[last])
                if last:
                    good, e_good = int(lengths[last - 1]), float(estimate[last - 1])
            if good == rest or (good > 0 and bad - good <= max(_RESOLUTION_NS, good // _RESOLUTION)):
                return good
            if bad == 1:
                raise NotConverged(
                    f"the quintic between points 1 ns apart at t = {self.t0 + a / _NS:.9g} s strays "
                    f"more than tol = {tol:.3g} rad from the motion: is it continuous there?",
                    status="not_reproduced",
                    solver="export",
                )
            lengths = _candidates(good, bad, e_good, e_bad, rest, tol)


def _candidates(good: int, bad: int, e_good: float, e_bad: float, rest: int, tol: float) -> np.ndarray:
    """Return the next candidate lengths [ns] of :meth:`_Motion.longest` from its bracket (good, bad).

    The error e(L) taken as a power of the length: its exponent from the bracket's two
    estimates, 6 without both; the candidates are about L* where e(L*) = tol.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if bad > rest:  # all fit so far: extend from good
            factor = np.clip((tol / e_good) ** (1 / 6), 1.1, 64.0) if e_good > 0 else 64.0
            return np.rint(good * factor * 2.0 ** (np.arange(-2, 5) / 2)).astype(np.int64)
        if good == 0:  # none fits: shrink from bad
            factor = np.clip((tol / e_bad) ** (1 / 6), 1 / 64, 0.9) if np.isfinite(e_bad) else 1 / 8
            return np.rint(bad * factor * 2.0 ** (np.arange(-4, 3) / 2)).astype(np.int64)
        slope = math.log(e_bad / e_good) / math.log(bad / good) if 0 < e_good < e_bad < np.inf else 6.0
        slope = slope if np.isfinite(slope) and slope > 0.5 else 6.0
        target = good * (tol / e_good) ** (1 / slope) if e_good > 0 else 0.5 * (good + bad)
    target = min(max(target, good), bad)
    fine = max(_RESOLUTION_NS, good // _RESOLUTION)
    if bad - good > 30 * fine:  # a wide bracket: 13 candidates about L*, the nearest 1/28 of it apart
        return np.rint(target + (bad - good) * _SPREAD).astype(np.int64)
    cluster = np.rint(target + fine * np.arange(-2, 3)).astype(np.int64)
    return np.concatenate([cluster, good + (bad - good) * np.arange(1, 3) // 3])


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
    if tol is not None and bound.size and not bound.max() <= tol:
        k = int(np.argmax(bound.max(axis=1)))
        raise NotConverged(
            f"the proven deviation of segment {k} is {bound[k].max():.6g} rad, above tol = {tol:.3g} rad",
            status="not_reproduced",
            solver="export",
        )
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
