"""The points of an exported trajectory: times in integer nanoseconds, states, proven deviation.

A ROS 2 ``builtin_interfaces/Duration`` counts integer nanoseconds, so every point time is
chosen as an integer number of nanoseconds n_k after the trajectory's first sample t_0, and
the point's state is the trajectory's own at t_0 + n_k · 10⁻⁹ s (:meth:`planner.Trajectory.at`).
The last point is at the duration rounded down to the nanosecond: every point time is within the
trajectory, so ``traj.at`` takes each read back. When the duration is a whole number of
nanoseconds (to its float rounding) that is the end, and the point takes the end state bit for
bit; otherwise the point takes the motion's state at its own time, up to 1 ns before the end
(the end state there would be |q̇| · 1 ns off the motion the quintic is proven against).

* **as few points as needed** (``rate`` None): from each point, the next is put as late as
  the quintic between them (:mod:`planner.export.quintic`) stays within ``tol`` of the
  motion (:class:`_Search`). Candidate lengths are decided on the exact bound's terms
  (:func:`~planner.export.quintic.decide`: attained values and Bernstein upper bounds on the
  stretches between p's breaks, the exact range only where they leave it open), 5 to 13 a
  round: a geometric bracket about the last segment's length, then candidates about the
  length where the error, interpolated as a power of the length, reaches tol, until the
  bracket is within 1 µs or 0.1 %. Greedy furthest reach: a segment is never shortened for a
  later one's sake. After the first :data:`_PROBE` points, a long rest is cut evenly into
  chains of about :data:`_PER_CHAIN` points with a point at each cut (at most one point more
  per cut), whose searches run in lockstep: each round decides the candidates of all chains
  in one call (:func:`_run`). The bound of all segments is computed again at the end and
  checked against tol;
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
from planner.export.quintic import decide, deviation, taylor_at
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
#: Points found from the start alone before the rest is cut into chains.
_PROBE = 8
#: Points a chain is planned to take at least (so that its cut, at most one point more, costs
#: at most 1 / _PER_CHAIN of the count), and the most chains.
_PER_CHAIN = 100
_MAX_CHAINS = 32
#: Offsets of the candidates about the predicted length, in the bracket's widths.
_SPREAD = (-0.5, -0.3, -0.18, -0.1, -0.06, -0.035, 0.0, 0.035, 0.06, 0.1, 0.18, 0.3, 0.5)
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
        The trajectory times they stand for [s]: t_0 + ns · 10⁻⁹ (≤ t_{N−1}); for the last point
        (at the duration rounded down to the nanosecond), the end t_{N−1} itself when the
        duration is a whole number of nanoseconds.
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
        # the duration on the ns grid (to its float rounding): the last point is the end itself;
        # else it is the motion at t_0 + end_ns · 10⁻⁹, up to 1 ns before the end (the end state
        # there would put the quintic |q̇| · (1 ns) off the motion: 3·10⁻⁸ rad at 30 rad/s)
        self.at_end = float(self.end_ns) == traj.duration * _NS
        self.tol = self.theta = 0.0  # [rad] the fewest points' tol, and tol − _MARGIN (set by _fewest)
        self.break_ns = np.rint((self.p.breaks - self.t0) * _NS).astype(np.int64)  # p's breaks [ns]
        p = self.p  # the Taylor coefficients of each piece at its left break (S, n, d + 1)
        self.left = np.moveaxis(taylor_at(p.taylor, (p.breaks[:-1] - p.origins)[:, None], p.degree), 0, -1)

    def times(self, ns: np.ndarray) -> np.ndarray:
        """Return t_0 + ns · 10⁻⁹ [s], clipped to the end (the end itself for end_ns on the grid)."""
        ns = np.asarray(ns)
        end = float(self.traj.t[-1])
        snap = (ns == self.end_ns) & self.at_end
        return np.where(snap, end, np.minimum(self.t0 + ns.astype(float) / _NS, end))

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

    def decide(self, chains: list[_Chain]) -> None:
        """Decide the candidates of every chain's search at once and hand each its answers.

        One :func:`~planner.export.quintic.decide` call for chains whose (candidate, stretch)
        pairs add up to at most :data:`_CHUNK`; a chain with more alone, its candidates in
        increasing prefixes, none after a prefix with a misfit.
        """
        sizes = [len(c.search.lengths) for c in chains]
        owner = np.repeat(np.arange(len(chains)), sizes)
        starts = self.times(np.array([c.a for c in chains], dtype=np.int64))
        ends = self.times(
            np.concatenate([c.a + np.asarray(c.search.lengths, dtype=np.int64) for c in chains])
        )
        spans = (
            np.searchsorted(self.p.breaks, ends, side="left")
            - np.searchsorted(self.p.breaks, starts, side="right")[owner]
        )  # p's breaks inside each candidate segment
        heads = np.cumsum(sizes) - sizes
        costs = (np.maximum.reduceat(spans, heads) + 1) * sizes
        batch: list[_Chain] = []
        size = 0
        for i, chain in enumerate(chains):
            if costs[i] > _CHUNK:
                self._alone(chain, spans[heads[i] : heads[i] + sizes[i]])
                continue
            if batch and size + costs[i] > _CHUNK:
                self._together(batch)
                batch, size = [], 0
            batch.append(chain)
            size += int(costs[i])
        if batch:
            self._together(batch)

    def _together(self, chains: list[_Chain]) -> None:
        """Decide the candidates of chains in one call; each chain's search gets its answers."""
        lengths = [np.asarray(c.search.lengths, dtype=np.int64) for c in chains]
        owner = np.repeat(np.arange(len(chains)), [x.shape[0] for x in lengths])
        ends = np.concatenate([c.a + x for c, x in zip(chains, lengths, strict=True)])
        status, estimate = self._decide(chains, owner, ends)
        first = 0
        for chain, x in zip(chains, lengths, strict=True):
            chain.search.update(status[first : first + x.shape[0]], estimate[first : first + x.shape[0]])
            first += x.shape[0]

    def _alone(self, chain: _Chain, spans: np.ndarray) -> None:
        """Decide one chain's many candidates in increasing prefixes of at most :data:`_CHUNK` pairs."""
        lengths = np.asarray(chain.search.lengths, dtype=np.int64)
        status = np.full(lengths.shape[0], -1)
        estimate = np.full(lengths.shape[0], np.inf)
        i = 0
        while i < lengths.shape[0]:
            j = i + 1
            while j < lengths.shape[0] and (max(int(spans[j]), 0) + 1) * (j + 1 - i) <= _CHUNK:
                j += 1
            owner = np.zeros(j - i, dtype=np.int64)
            status[i:j], estimate[i:j] = self._decide([chain], owner, chain.a + lengths[i:j])
            if np.any(status[i:j] == 0):
                break
            i = j
        chain.search.update(status, estimate)

    def _decide(self, chains: list[_Chain], owner: np.ndarray, ends_ns: np.ndarray):
        """Return :func:`~planner.export.quintic.decide` of candidates ending at ends_ns [ns]."""
        starts_ns = np.array([c.a for c in chains], dtype=np.int64)
        ends = self.times(ends_ns)
        return decide(
            self.p,
            self.left,
            self.times(starts_ns),
            np.stack([c.here for c in chains]),
            np.concatenate([c.first for c in chains], axis=1),
            owner,
            ends,
            (ends_ns - starts_ns[owner]) / _NS,
            self.evaluate(ends, 3),
            self.theta,
        )

    def begin(self, chains: list[_Chain]) -> None:
        """Start a search at each chain's point: its state and p's Taylor coefficients there."""
        t = self.times(np.array([c.a for c in chains], dtype=np.int64))
        states = self.evaluate(t, 3)
        k = self.p.piece_of(t)
        here = taylor_at(
            self.p.taylor[:, k], (t - self.p.origins[k])[:, None], self.p.degree
        )  # (d + 1, K, n)
        for i, chain in enumerate(chains):
            chain.first, chain.here = states[:, i : i + 1], here[:, i].T
            chain.search = _Search(
                chain.a,
                chain.stop - chain.a,
                chain.guess,
                breaks=self.break_ns,
                where=float(t[i]),
                tol=self.tol,
            )


class _Chain:
    """Points from ``a`` on, up to ``stop`` [ns]: the greedy furthest reach of one stretch of the motion."""

    def __init__(self, a: int, stop: int, guess: int):
        self.a, self.stop, self.guess, self.out = a, stop, guess, [a]
        self.search: _Search
        self.first: np.ndarray
        self.here: np.ndarray
        self.searching = False


class _Search:
    """The length search from one point (module docstring): a bracket good < bad [ns] and the next candidates.

    ``lengths`` (increasing) are to be decided; :meth:`update` takes the answers, keeps the
    furthest fit as good and the first misfit after it as bad, and sets the next ``lengths``
    (with the two breaks of p nearest to the predicted length inside the bracket, ``breaks``
    [ns] from the trajectory's start, a the point's), or ``result`` when good is the rest or
    bad − good ≤ max(1 µs, 0.1 % of good).
    """

    def __init__(self, a: int, rest: int, guess: int, *, breaks: np.ndarray, where: float, tol: float):
        self.a, self.rest, self.breaks, self.where, self.tol = a, rest, breaks, where, tol
        self.good, self.bad, self.e_good, self.e_bad = 0, rest + 1, 0.0, math.inf
        self.result: int | None = None
        self.lengths = self._inside([guess * 2.0 ** (j / 2) for j in range(-3, 4)])

    def _inside(self, values) -> list[int]:
        """Return the distinct integer lengths in [1, rest] strictly between good and bad, increasing."""
        kept = sorted({min(max(int(round(v)), 1), self.rest) for v in values})
        kept = [v for v in kept if self.good < v < self.bad]
        return kept or [(self.good + self.bad) // 2]

    def update(self, status: np.ndarray, estimate: np.ndarray) -> None:
        """Take the answers for ``lengths``: 1 fit, 0 misfit, −1 not decided (:func:`decide`)."""
        answers, sizes = status.tolist(), estimate.tolist()
        fits = [i for i, v in enumerate(answers) if v == 1]
        after = fits[-1] + 1 if fits else 0
        if fits:
            self.good, self.e_good = self.lengths[fits[-1]], sizes[fits[-1]]
        misfits = [i for i in range(after, len(answers)) if answers[i] == 0]
        if misfits:
            self.bad, self.e_bad = self.lengths[misfits[0]], sizes[misfits[0]]
        good, bad = self.good, self.bad
        if good == self.rest or (good > 0 and bad - good <= max(_RESOLUTION_NS, good // _RESOLUTION)):
            self.result = good
        elif bad == 1:
            raise NotConverged(
                f"the quintic between points 1 ns apart at t = {self.where:.9g} s strays "
                f"more than tol = {self.tol:.3g} rad from the motion: is it continuous there?",
                status="not_reproduced",
                solver="export",
            )
        else:
            self.lengths = self._inside(self._next())

    def _next(self) -> list[float]:
        """Return the next candidates: about L* where e(L*) = tol, e taken as a power of the length.

        Its exponent from the bracket's two estimates (6 without both: a quintic's error
        order); all fit so far: from good on; none: below bad.
        """
        good, bad, e_good, e_bad, tol = self.good, self.bad, self.e_good, self.e_bad, self.tol
        if bad > self.rest:  # all fit so far: extend from good
            factor = min(max((tol / e_good) ** (1 / 6), 1.1), 64.0) if e_good > 0 else 64.0
            return [good * factor * 2.0 ** (j / 2) for j in range(-2, 5)]
        if good == 0:  # none fits: shrink from bad
            factor = (
                min(max((tol / e_bad) ** (1 / 6), 1 / 64), 0.9)
                if math.isfinite(e_bad) and e_bad > 0
                else 1 / 8
            )
            return [bad * factor * 2.0 ** (j / 2) for j in range(-4, 3)]
        slope = math.log(e_bad / e_good) / math.log(bad / good) if 0 < e_good < e_bad < math.inf else 6.0
        slope = slope if slope > 0.5 else 6.0
        target = good * (tol / e_good) ** (1 / slope) if e_good > 0 else 0.5 * (good + bad)
        target = min(max(target, good), bad)
        fine = max(_RESOLUTION_NS, good // _RESOLUTION)
        # p's breaks nearest to L* inside the bracket: a segment that ends on one may be exact
        inside = self.breaks[
            np.searchsorted(self.breaks, self.a + good + 1) : np.searchsorted(self.breaks, self.a + bad)
        ]
        nearest = inside[np.argsort(np.abs(inside - (self.a + target)))[:2]] - self.a
        if bad - good > 30 * fine:  # a wide bracket: 13 candidates about L*, the nearest 1/28 of it apart
            return [target + (bad - good) * x for x in _SPREAD] + nearest.tolist()
        cluster = [target + fine * j for j in range(-2, 3)] + [good + (bad - good) * j / 3 for j in (1, 2)]
        return cluster + nearest.tolist()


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
    """Return the point times [ns] of the greedy furthest reach (module docstring).

    The first :data:`_PROBE` points from the start alone; then, when the rest would take more
    than 2 · :data:`_PER_CHAIN` points at their mean length, the rest is cut evenly into up to
    :data:`_MAX_CHAINS` stretches with a point at each cut, whose greedy reaches run together
    (each round decides all their candidates at once): at most one point more per cut.
    """
    if motion.end_ns == 0:
        return np.zeros(1, dtype=np.int64)
    motion.tol, motion.theta = tol, tol - _MARGIN
    head = _Chain(0, motion.end_ns, max(1, motion.end_ns // 16))
    _run(motion, [head], limit=_PROBE)
    chains = [head]
    if head.a < motion.end_ns:
        mean = head.a / (len(head.out) - 1)
        count = int(min(max((motion.end_ns - head.a) / mean / _PER_CHAIN, 1), _MAX_CHAINS))
        cuts = [head.a + (motion.end_ns - head.a) * i // count for i in range(count + 1)]
        head.stop = cuts[1]
        chains += [_Chain(cuts[i], cuts[i + 1], head.guess) for i in range(1, count)]
        _run(motion, chains, limit=None)
    out = [n for chain in chains for n in chain.out[1:]]
    return np.array([0, *out], dtype=np.int64)


def _run(motion: _Motion, chains: list[_Chain], *, limit: int | None) -> None:
    """Advance the chains' greedy reaches to their stops (or ``limit`` points each), rounds in lockstep."""
    active = [c for c in chains if c.a < c.stop]
    while active:
        fresh = [c for c in active if not c.searching]
        if fresh:
            motion.begin(fresh)
            for c in fresh:
                c.searching = True
        motion.decide(active)
        for c in active:
            if c.search.result is not None:
                c.a += c.search.result
                c.guess = c.search.result
                c.out.append(c.a)
                c.searching = False
                check_size(sum(len(x.out) for x in chains), "points within tol", cap=MAX_SAMPLES)
        active = [c for c in active if c.a < c.stop and (limit is None or len(c.out) <= limit)]
