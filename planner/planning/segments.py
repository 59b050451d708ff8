"""Sound checks of straight joint-space segments, by conservative advancement.

A segment q(s) = a + s (b − a), s ∈ [0, 1], is called free when the exact clearance of every
pair stays ≥ the model's margin m at every s, proven, not sampled:

* at a point s the model gives ℓ_e(s) = ℓ_e(q(s)), a proven lower bound on the distance of exact
  pair e (:meth:`CollisionModel.pair_lower_bounds`: the proxy's, or coal's where the proxy is
  below ``threshold``);
* between s and t every point of the pair's moving body moves at most r_e |t − s| with
  r_e = Σ_j W[e, j] |b_j − a_j| [m] (:func:`planner.collision.certificate.displacement_weights`
  over the joint limits: W[e, j] bounds the distance of the body's points from joint j's axis),
  and the distance is 1-Lipschitz in that motion, so on a window [s, t] of length Δ

      d_e ≥ max(ℓ_e(s), ℓ_e(t)) − r_e Δ   and   d_e ≥ (ℓ_e(s) + ℓ_e(t) − r_e Δ) / 2

  (the second from both ends: the two cones meet at the middle);
* the walk from s tries the window Δ = :data:`REACH` · min_e (ℓ_e(s) − m) / r_e, which the
  two-sided bound accepts when the clearance does not fall on the way; when it does not accept,
  it takes the one-sided window Δ = :data:`STEP_FRACTION` · min_e (ℓ_e(s) − m) / r_e, on which
  every pair keeps at least (1 − f) of its excess. A bound below the margin, a window below
  :data:`MIN_STEP`, or more than ``max_steps`` evaluations, and the segment is refused
  (conservatively: a refused segment may be free).

The **screen** (:meth:`Segments.screened`) tests evenly spaced points, the end included, at most
``resolution`` [rad] apart in every joint, with the compiled proxy screen and the exact check
where it is undecided (:meth:`Segments.hits`; the first :data:`FIRST_SCREEN` points in one
batch, the rest in a second when they pass): not a proof, but most segments that hit an
obstacle stop there, before the walk.
"""

from __future__ import annotations

import importlib

import numpy as np

__all__ = ["Segments", "STEP_FRACTION", "REACH", "MIN_STEP", "FIRST_SCREEN"]

#: Share of the excess over the margin a one-sided window may use up (any value < 1 is sound).
STEP_FRACTION = 0.9

#: The two-sided window tried first, in units of the one-sided reach (ℓ − m) / r.
REACH = 1.8

#: Screen points of a segment checked before the others (the segment's start side).
FIRST_SCREEN = 3

#: The shortest window (a fraction of the segment) the walk takes before it refuses.
MIN_STEP = 1e-6


class Segments:
    """Proven-free tests of straight segments for one collision model.

    Parameters
    ----------
    model : planner.collision.CollisionModel
        The exact model and its margin m [m].
    exact_within : float
        [m] Pairs whose proxy bound is below m + exact_within are measured on the exact
        geometry (``pair_lower_bounds(q, threshold=m + exact_within)``).
    resolution : float
        [rad] Largest joint motion between two points of the screen.
    max_steps : int
        Most bound evaluations of one segment's walk.

    Attributes
    ----------
    target : float
        [m] The clearance a free segment keeps (≥ the margin; default the margin): the walk's m.
    evaluations : int
        Bound evaluations so far.
    weights : ndarray (E, n)
        The displacement weights W over the joint limits.
    """

    def __init__(
        self, model, *, exact_within: float = 0.005, resolution: float = 0.04, max_steps: int = 2000
    ):
        # the certificate module (displacement_weights) lands separately: imported by name
        certificate = importlib.import_module("planner.collision.certificate")
        arm = model.arm
        self.model = model
        self.margin = float(model.margin)
        self.target = self.margin
        self.threshold = self.margin + float(exact_within)
        self.resolution = float(resolution)
        self.max_steps = int(max_steps)
        self.weights = certificate.displacement_weights(model, arm.lower, arm.upper)
        self.evaluations = 0

    def bounds(self, q: np.ndarray) -> np.ndarray:
        """Return ℓ(q) (E,) [m]: proven lower bounds on the exact pairs' distances at q (n,)."""
        self.evaluations += 1
        return self.model.pair_lower_bounds(q, threshold=self.threshold)

    def clearance_bound(self, q: np.ndarray) -> float:
        """Return min_e ℓ_e(q) [m] (+inf without pairs)."""
        ell = self.bounds(q)
        return float(ell.min()) if ell.size else float("inf")

    def rates(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Return r (E,) [m]: the most any point of each pair moves along a → b (module docstring)."""
        return self.weights @ np.abs(b - a)

    def screened(self, a: np.ndarray, b: np.ndarray, *, margin: float | None = None) -> bool:
        """Return False when some screen point of a → b, b included, is in collision (exact check).

        ``margin``: the proxy screen's margin [m] (default the model's; e.g. a larger one, so
        that what the screen passes is likely to be proven; :meth:`hits`).
        """
        return self.reach(a, b, margin=margin) == 1.0

    def reach(self, a: np.ndarray, b: np.ndarray, *, margin: float | None = None) -> float:
        """Return the largest screen point s ∈ {0, …, 1} of a → b before the first one in collision.

        1.0 when every screen point (b included) is free; 0.0 when the first is not.
        The points nearest to a are screened first (:data:`FIRST_SCREEN` of them): most blocked
        segments stop there, and the rest are screened only when they pass.
        """
        count = max(1, int(np.ceil(float(np.max(np.abs(b - a))) / self.resolution)))
        s = np.linspace(0.0, 1.0, count + 1)[1:]
        Q = a + s[:, None] * (b - a)
        hit = self.hits(Q[:FIRST_SCREEN], margin=margin)
        if not np.any(hit) and count > FIRST_SCREEN:
            hit = np.r_[hit, self.hits(Q[FIRST_SCREEN:], margin=margin)]
        if not np.any(hit):
            return 1.0
        k = int(np.argmax(hit))
        return 0.0 if k == 0 else float(s[k - 1])

    def hits(self, Q: np.ndarray, *, margin: float | None = None) -> np.ndarray:
        """Return the screen's verdicts (M,) bool of the configurations Q (M, n) [rad].

        The compiled proxy screen at ``margin`` [m] (default the model's margin m) decides the
        rows it can; the rows it leaves undecided are decided by the exact
        :meth:`CollisionModel.in_collision` (at m). With ``margin`` = m this is
        :meth:`CollisionModel.in_collision_batch`; with a larger one a row is refused where the
        proxy proves the exact distance below it (a screen, not a proof).
        """
        model = self.model
        Q = np.ascontiguousarray(Q, dtype=float)
        status = model.kernel.screen_batch(Q, self.margin if margin is None else float(margin))
        if np.any(status < 0):  # not finite or out of bound: the model's own message
            return model.in_collision_batch(Q)
        out = status == 1
        for k in np.flatnonzero(status == 2):
            out[k] = model.in_collision(Q[k])
        return out

    def free(
        self, a: np.ndarray, b: np.ndarray, *, bounds_a: np.ndarray | None = None, screen: bool = True
    ) -> bool:
        """Return whether the segment a → b (n,) is proven ≥ :attr:`target` at every point.

        ``bounds_a``: ℓ(a) when the caller has it (saves one evaluation); ``screen``: run the
        screen first.
        """
        if screen and not self.screened(a, b):
            return False
        ell = self.bounds(a) if bounds_a is None else bounds_a
        if ell.size == 0:
            return True
        delta = b - a
        rate = self.rates(a, b)
        moving = rate > 0
        if not np.any(moving):
            return bool(np.all(ell >= self.target))
        m, s = self.target, 0.0
        for _ in range(self.max_steps):
            excess = ell - m
            if np.any(excess < 0):
                return False
            reach = float(np.min(excess[moving] / rate[moving]))
            if s + STEP_FRACTION * reach >= 1.0:  # the one-sided bound covers the rest
                return True
            t = min(1.0, s + REACH * reach)
            ell_t = self.bounds(a + t * delta)
            if np.all(ell_t + ell - rate * (t - s) >= 2.0 * m):  # two-sided window [s, t]
                if t >= 1.0:
                    return True
                s, ell = t, ell_t
                continue
            step = STEP_FRACTION * reach
            if step < MIN_STEP:
                return False
            s += step
            ell = self.bounds(a + s * delta)
        return False
