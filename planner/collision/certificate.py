"""The clearance certificate: a proven lower bound on the exact clearance over a whole motion.

Conservative advancement on the exact motion ``trajectory.at(t)`` (its
:attr:`~planner.Trajectory.polynomial` q(t)), not on its samples (``docs/collision.md``,
"Certificate", gives the proof):

* **displacement.** Between times a < t, a point x of a body B on the frame of joint m moves
  at most δ_B(a, t) = Σ_{j ≤ m} R_{j,B} TV_j(a, t): its velocity is Σ_j ∂p/∂q_j q̇_j, with
  |∂p/∂q_j| = the point's distance from joint j's axis ≤ R_{j,B} for a revolute joint and 1 for
  a prismatic one, and TV_j(a, t) = ∫_a^t |q̇_j| is exact (the polynomial's total variation).
  R_{j,B} (:func:`displacement_weights`) bounds that distance over every configuration of the
  motion: the offset of joint j + 1 off joint j's axis, the lengths of the later offsets, the
  strokes of the prismatic joints between, and B's extent about its frame;
* **world pairs.** The distance between B and a fixed object is 1-Lipschitz in the
  displacement of B's points, so d(t) ≥ ℓ(a) − δ_B(a, t), ℓ(a) a proven lower bound at q(a)
  (:meth:`CollisionModel.pair_lower_bounds`); from the window's other end, d(t) ≥ ℓ(b) −
  δ_B(t, b); both together give, with U = δ_B(a, b) = δ_B(a, t) + δ_B(t, b),
  d ≥ max((ℓ(a) + ℓ(b) − U) / 2, max(ℓ(a), ℓ(b)) − U) on all of [a, b];
* **self pairs.** Bodies A, B on frames m_A < m_B: seen in A's frame (the distance is invariant
  under moving both rigidly), A is fixed and B moves only with joints m_A + 1 … m_B, so the
  same bound holds with the sum over those joints alone.

The sweep steps from t_0: at each window start a it evaluates ℓ(a), and takes as the window end
the latest b whose one-sided bound stays above a target (the margin, or the start's clearance
bound less max(tol, half its excess over the margin)), bisecting on the exact total variation.
Then it splits the windows with the smallest bounds until the reported minimum is within
``tol`` of the smallest clearance bound evaluated. It refuses (``ok`` False, ``t_fail`` the first
time not proven) where a bound falls below the margin or cannot be pushed past a window of
:data:`MIN_WINDOW`, and beyond ``max_evaluations``; what it did not prove it never reports.
"""

from __future__ import annotations

import heapq
import math
import weakref
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from planner._checks import (
    MAX_LENGTH,
    MIN_TOL,
    as_vector,
    check_count,
    check_instance,
    check_number,
    check_positive,
)
from planner.collision.bodies import ArmGeometry
from planner.errors import InvalidInput, SolverError

__all__ = ["Certificate", "certify", "displacement_weights", "MIN_WINDOW", "MAX_EVALUATIONS"]

#: [s] The shortest window the sweep takes before the margin: a bound that cannot be carried
#: this far has come within (point speed × MIN_WINDOW) of the margin (a micrometre at 1 m/s),
#: and the motion is refused there; a motion that grazes the margin is refused so.
MIN_WINDOW = 1e-6

#: The most evaluations of ``pair_lower_bounds`` one certificate may be allowed.
MAX_EVALUATIONS = 10_000_000

#: TV as used: (V(b) − V(a)) (1 + _TV_REL) + _TV_ABS (1 + V_total) per joint, above the rounding
#: of the variation's partial sums.
_TV_REL = 1e-9
_TV_ABS = 1e-12

#: Past a failure the windows may lose this many tol (the verdict is made; the refinement then
#: brings the smallest bound within tol of the smallest evaluated).
_AFTER_FAILURE = 10.0

#: Grid of the total variation for the window search: this many cells over the motion, plus
#: the polynomial's breaks.
_GRID = 4096


@dataclass(frozen=True, eq=False)
class Certificate:
    """The verdict of :func:`certify` and what it rests on.

    Attributes
    ----------
    ok : bool
        True when the exact clearance is proven ≥ ``margin`` at every time of the motion.
    min_clearance : float
        [m] A proven lower bound on the exact clearance (the smallest distance between the
        shapes of the model's exact pairs, 0 where they touch or overlap) over the whole
        continuous motion ``trajectory.at(t)``, t ∈ [t_0, t_{N−1}]. A value ≤ 0 says that
        contact is not excluded: the sweep stops there (the clearance is never below 0, so
        nothing lower needs proving). −inf when the sweep stopped at the evaluation cap before
        the end; +inf without pairs.
    t_fail : float or None
        [s] The first time at which the bound fails (below the margin, or not carried past
        it); None when ok.
    margin : float
        [m] The required clearance (the model's).
    tol : float
        [m] The accuracy asked of ``min_clearance``: it is within tol of the smallest clearance
        bound evaluated at a time of the motion (unless the cap stopped the refinement).
    evaluations : int
        Calls of ``pair_lower_bounds``.
    windows : ndarray (W, 2)
        [s] The windows [a, b], in time order, contiguous from t_0 to t_{N−1} (or to where the
        sweep stopped: the cap, or a bound ≤ 0).
    window_bounds : ndarray (W,)
        [m] The proven lower bound on the clearance over each window.
    pair : int or None
        Index in ``model.pairs`` of the pair whose bound is ``min_clearance``.
    reason : str
        Why it refuses ("" when ok): where, which pair, and the numbers.
    """

    ok: bool
    min_clearance: float
    t_fail: float | None
    margin: float
    tol: float
    evaluations: int
    windows: np.ndarray = field(repr=False)
    window_bounds: np.ndarray = field(repr=False)
    pair: int | None
    reason: str

    def __post_init__(self) -> None:
        """Freeze the arrays."""
        for key in ("windows", "window_bounds"):
            value = np.array(getattr(self, key), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, key, value)


def displacement_weights(model, q_low, q_high) -> np.ndarray:
    """Return W (E, n): how fast any point of each exact pair moves relative to the other side.

    For pair e and joint j, W[e, j] [m/rad or m/m] bounds |∂p/∂q_j| of every point p of the
    pair's moving body, seen from the other side, at every configuration with q_low ≤ q ≤
    q_high, so that the points move at most Σ_j W[e, j] TV_j(a, b) between times a and b:

    * revolute j: R_{j,B} = |P_j o_{j+1}| + Σ_{i=j+2}^{m} |o_i| + Σ_{prismatic i ∈ (j, m]}
      max|q_i| + max_{x ∈ B} |x| (for j < m; for j = m, max_{x ∈ B} |P_j x|), with o_i the
      offset of joint i's placement, P_j = I − u_j u_jᵀ the projection off joint j's axis, x
      in B's frame (a mesh's vertices, a primitive's centre plus its bounding radius);
    * prismatic j: 1;
    * world pair (body B on frame m, an object): joints 1 … m; self pair (A, B on frames
      m_A < m_B): joints m_A + 1 … m_B, R of the body on the later frame; 0 elsewhere.

    Parameters
    ----------
    model : CollisionModel
        Its ``arm`` (joints, ``geometry``) and ``pairs``.
    q_low, q_high : array (n,)
        The box [rad or m] the motion stays in (the polynomial's exact range).
    """
    arm, geometry, pairs = _parts(model)
    n = arm.n
    low = as_vector(q_low, n, "q_low", bound=None)
    high = as_vector(q_high, n, "q_high", bound=None)
    stroke = np.maximum(np.abs(low), np.abs(high))
    R = _reach(arm, geometry, stroke)  # (bodies, n)
    frame = [b.joint for b in geometry.bodies]
    W = np.zeros((len(pairs), n))
    for e, pair in enumerate(pairs):
        if pair.kind == "world":
            W[e, : frame[pair.a]] = R[pair.a, : frame[pair.a]]
        else:
            first, last = sorted((pair.a, pair.b), key=lambda i: frame[i])
            W[e, frame[first] : frame[last]] = R[last, frame[first] : frame[last]]
    return W


def _parts(model):
    """(arm, geometry, pairs) of a model, InvalidInput when it is not a CollisionModel."""
    arm = getattr(model, "arm", None)
    geometry = getattr(arm, "geometry", None)
    pairs = getattr(model, "pairs", None)
    if not isinstance(geometry, ArmGeometry) or pairs is None or not hasattr(model, "pair_lower_bounds"):
        raise InvalidInput(
            f"model: expected a planner.collision.CollisionModel (an arm with geometry, pairs and "
            f"pair_lower_bounds), got a {type(model).__name__}"
        )
    for pair in pairs:
        if getattr(pair, "kind", None) not in ("world", "self"):
            raise InvalidInput(f"model.pairs: expected records of kind 'world' or 'self', got {pair!r}")
    return arm, geometry, tuple(pairs)


def _extent(shape, projector: np.ndarray) -> float:
    """Return max |P x| over the solid of ``shape`` (x in its owner's frame), P a projector (3, 3)."""
    R, t = shape.pose[:3, :3], shape.pose[:3, 3]
    if shape.kind == "mesh":  # |P x| is convex: its maximum over the hull is at a vertex
        return float(np.max(np.linalg.norm((shape.vertices @ R.T + t) @ projector.T, axis=1)))
    return float(np.linalg.norm(projector @ t)) + shape.bounding_radius()


def _reach(arm, geometry: ArmGeometry, stroke: np.ndarray) -> np.ndarray:
    """R (bodies, n): R[B, j − 1] = R_{j,B} of :func:`displacement_weights` for j ≤ m_B, else 0.

    The part that depends on the geometry alone is computed once per arm (cached while the
    arm lives); the prismatic strokes (n,) [m] are added to it.
    """
    key = (id(geometry), stroke.shape[0])
    cached = _REACH.get(arm)
    if cached is None or cached[0] != key:
        cached = (key, *_static_reach(arm, geometry))
        _REACH[arm] = cached
    _, fixed, strokes = cached
    return fixed + strokes @ stroke


def _static_reach(arm, geometry: ArmGeometry) -> tuple[np.ndarray, np.ndarray]:
    """(R without the prismatic strokes (bodies, n), which strokes add to each entry (bodies, n, n))."""
    n = arm.n
    offsets = np.array([np.linalg.norm(joint.placement[:3, 3]) for joint in arm.joints])
    prismatic = np.array([not joint.revolute for joint in arm.joints])
    R, strokes = np.zeros((len(geometry.bodies), n)), np.zeros((len(geometry.bodies), n, n))
    eye = np.eye(3)
    for B, body in enumerate(geometry.bodies):
        m = body.joint
        if m > n:
            raise InvalidInput(f"body {body.name!r} is on frame {m}, beyond the arm's {n} joints")
        if not body.shapes:
            continue
        extent = max(_extent(s, eye) for s in body.shapes)
        for j in range(1, m + 1):
            joint = arm.joints[j - 1]
            if not joint.revolute:
                R[B, j - 1] = 1.0
                continue
            P = eye - np.outer(joint.axis, joint.axis)
            if j == m:
                R[B, j - 1] = max(_extent(s, P) for s in body.shapes)
                continue
            o_next = arm.joints[j].placement[:3, 3]
            R[B, j - 1] = float(np.linalg.norm(P @ o_next)) + float(np.sum(offsets[j + 1 : m])) + extent
            strokes[B, j - 1, j:m] = prismatic[j:m]  # the prismatic joints j + 1 … m (1-based)
    return R, strokes


#: The geometry part of :func:`_reach` of each live arm.
_REACH: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def certify(
    model, trajectory, *, tol: float = 1e-3, exact_within: float = 0.02, max_evaluations: int = 100_000
) -> Certificate:
    """Prove the exact clearance of a motion ≥ the model's margin at every time, or refuse.

    Conservative advancement over ``trajectory.at(t)`` (module docstring; the proof in
    ``docs/collision.md``, "Certificate"): windows [a, b] covering [t_0, t_{N−1}], on each a
    proven lower bound min_e max((ℓ_e(a) + ℓ_e(b) − U_e) / 2, max(ℓ_e(a), ℓ_e(b)) − U_e) with
    ℓ_e = ``model.pair_lower_bounds(q, threshold=margin + exact_within)`` [m] and U_e = Σ_j W[e, j] TV_j(a, b)
    (:func:`displacement_weights`; TV exact, enlarged by a relative 10⁻⁹ for rounding).

    Parameters
    ----------
    model : CollisionModel
        The exact model: ``arm`` (n joints, ``geometry``), ``margin`` [m], ``pairs``,
        ``pair_lower_bounds(q, threshold=) -> (E,)`` (a pair whose cheap bound is below the
        threshold is measured exactly).
    trajectory : Trajectory
        n joints; its :attr:`~planner.Trajectory.polynomial` is the motion certified.
    tol : float
        [m] Accuracy of ``min_clearance`` (in [``MIN_TOL``, ``MAX_LENGTH``]): the windows
        near the smallest bound are split until it is within tol of the smallest clearance
        bound evaluated, and each window loses at most max(tol, half the start's excess over
        the margin).
    exact_within : float
        [m] Pairs whose cheap (proxy) bound is within this of the margin are measured on the
        exact geometry at every evaluation (in [0, ``MAX_LENGTH``]): a proxy bound that stays
        near the margin where the exact distance does not would stop the sweep.
    max_evaluations : int
        Cap on the calls of ``pair_lower_bounds`` (1 … ``MAX_EVALUATIONS``); reached before
        the end, the motion is refused there (``min_clearance`` −inf).

    Returns
    -------
    Certificate

    Raises
    ------
    InvalidInput
        Not a CollisionModel or a Trajectory, joints that differ, tol, exact_within or the cap
        out of range.
    SolverError
        ``pair_lower_bounds`` returned something other than E finite numbers.
    """
    # imported here: planner.trajectory imports the arms, and they import this package
    from planner.trajectory import Trajectory

    arm, _, pairs = _parts(model)
    check_instance(trajectory, "trajectory", Trajectory, "a planner.Trajectory")
    if trajectory.n != arm.n:
        raise InvalidInput(f"trajectory: expected {arm.n} joints (the model's arm), got {trajectory.n}")
    tol = check_positive(tol, "tol [m]", min=MIN_TOL, max=MAX_LENGTH)
    exact_within = check_number(exact_within, "exact_within [m]", min=0.0, max=MAX_LENGTH)
    cap = check_count(max_evaluations, "max_evaluations", min=1, cap=MAX_EVALUATIONS)
    margin = float(model.margin)
    p = trajectory.polynomial
    if not pairs:
        span = np.array([[p.start, p.end]])
        return Certificate(True, math.inf, None, margin, tol, 0, span, np.array([math.inf]), None, "")
    low, high = p.ranges()
    W = displacement_weights(model, low.min(axis=0), high.max(axis=0))
    return _Sweep(model, p, W, margin, tol, cap, threshold=margin + exact_within).run()


class _Window(NamedTuple):
    """One window [a, b] of the sweep: the bounds ℓ and variations V at its ends, its bound."""

    a: float
    b: float
    la: np.ndarray
    lb: np.ndarray
    Va: np.ndarray
    Vb: np.ndarray
    bound: float
    pair: int


class _Sweep:
    """The forward sweep and the refinement of :func:`certify` (the state of one certificate)."""

    def __init__(self, model, p, W: np.ndarray, margin: float, tol: float, cap: int, *, threshold: float):
        self.model, self.p, self.W, self.margin, self.tol, self.cap = model, p, W, margin, tol, cap
        self.threshold = threshold
        self.evaluations = 0
        self.grid = np.union1d(np.linspace(p.start, p.end, _GRID + 1), p.breaks)
        chunks = np.array_split(self.grid, -(-self.grid.size // 100_000))
        self.V = np.concatenate([p.variation(chunk) for chunk in chunks])  # (G, n)
        self.slack = _TV_ABS * (1.0 + self.V[-1])  # (n,)
        self._gallop = (1 << np.arange(int(self.grid.size).bit_length() + 1)) - 1  # 0, 1, 3, 7, …
        self.best = math.inf  # the smallest clearance bound evaluated at a time
        self.failed: float | None = None
        self.reason = ""

    # -- pieces ----------------------------------------------------------------------------
    def bounds(self, t: float, q: np.ndarray | None = None) -> np.ndarray:
        """ℓ(q(t)) (E,) from the model, checked (SolverError); q(t) when already evaluated."""
        self.evaluations += 1
        q = self.p(t) if q is None else q
        out = np.asarray(self.model.pair_lower_bounds(q, threshold=self.threshold))
        if out.shape != (self.W.shape[0],) or out.dtype.kind != "f" or not np.all(np.isfinite(out)):
            raise SolverError(
                f"model.pair_lower_bounds at t = {t:.9g} s: expected {self.W.shape[0]} finite "
                f"distances [m], got an array of {out.dtype} {out.shape}",
                solver="pair_lower_bounds",
            )
        self.best = min(self.best, float(out.min()))
        return out

    def drop(self, Va: np.ndarray, Vb: np.ndarray) -> np.ndarray:
        """U_e = Σ_j W[e, j] TV_j(a, b) (E,) with TV = V(b) − V(a), enlarged for rounding."""
        return self.W @ (np.maximum(Vb - Va, 0.0) * (1.0 + _TV_REL) + self.slack)

    def window(self, a, b, la, lb, Va, Vb) -> _Window:
        """Return the window [a, b] with its bound min_e max((ℓa + ℓb − U)/2, max(ℓa, ℓb) − U)."""
        U = self.drop(Va, Vb)
        both = np.maximum(0.5 * (la + lb - U), np.maximum(la, lb) - U)
        e = int(np.argmin(both))
        return _Window(a, b, la, lb, Va, Vb, float(both[e]), e)

    def fitting(self, Va: np.ndarray, budget: np.ndarray, Vc: np.ndarray) -> int:
        """Return how many leading rows of Vc (V at increasing times) keep every U_e ≤ budget_e."""
        U = (np.maximum(Vc - Va, 0.0) * (1.0 + _TV_REL) + self.slack) @ self.W.T  # (k, E)
        ok = np.all(U <= budget, axis=1)
        return ok.size if ok.all() else int(np.argmin(ok))

    def reach(self, a: float, Va: np.ndarray, budget: np.ndarray) -> tuple[float, np.ndarray]:
        """Return the latest b found with W TV(a, b) ≤ budget, and V(b); (a, V(a)) when none is.

        The test is monotone in b. Over the grid of V: the points 1, 2, 4, … cells after a,
        then 64 evenly spaced between the last that fits and the next, until adjacent; inside
        the first cell after a, 47 halvings of it and 16 equal steps, with the exact V.
        """
        grid, V = self.grid, self.V
        g, last = int(np.searchsorted(grid, a, side="right")), grid.size - 1
        if g > last:
            return a, Va
        idx = g + self._gallop[self._gallop <= last - g]
        if idx[-1] < last:
            idx = np.append(idx, last)
        k = self.fitting(Va, budget, V[idx])
        if k:
            lo, hi = int(idx[k - 1]), int(idx[k]) if k < idx.size else last + 1
            while hi - lo > 1:
                gap = hi - lo - 1  # the indices strictly between, 64 of them evenly at most
                mid = lo + 1 + (np.arange(min(gap, 64)) * gap) // min(gap, 64)
                kk = self.fitting(Va, budget, V[mid])
                lo, hi = (int(mid[kk - 1]) if kk else lo), (int(mid[kk]) if kk < mid.size else hi)
            return float(grid[lo]), V[lo]
        end = float(grid[g])
        times = a + (end - a) * 0.5 ** np.arange(47, 0, -1)
        times = times[times > a]
        Vt = self.p.variation(times) if times.size else V[:0]
        k = self.fitting(Va, budget, Vt)
        if k == 0:
            return a, Va
        found, Vfound = float(times[k - 1]), Vt[k - 1]
        steps = np.linspace(found, float(times[k]) if k < times.size else end, 18)[1:-1]
        steps = steps[steps > found]
        if steps.size:
            Vs = self.p.variation(steps)
            k = self.fitting(Va, budget, Vs)
            if k:
                return float(steps[k - 1]), Vs[k - 1]
        return found, Vfound

    def fail(self, t: float, why: str) -> None:
        """Record the first failure (time and reason)."""
        if self.failed is None:
            self.failed, self.reason = t, why

    def describe(self, e: int) -> str:
        """Name pair e for a message (its names when the model's records have them)."""
        pair = self.model.pairs[e]
        names = getattr(pair, "names", None)
        what = f"{names[0]!r} and {names[1]!r}" if names else f"{pair.kind} {pair.a}, {pair.b}"
        return f"pair {e} ({what})"

    # -- the sweep -------------------------------------------------------------------------
    def run(self) -> Certificate:
        """Sweep forward from t_0, refine the smallest windows, and make the certificate."""
        p, margin, tol = self.p, self.margin, self.tol
        a, la, Va = p.start, self.bounds(p.start), self.V[0]
        windows: list[_Window] = []
        lowest = math.inf  # the lowest window bound yet
        while True:
            c, worst = float(la.min()), int(np.argmin(la))
            if c < margin:
                self.fail(
                    a,
                    f"at t = {a:.9g} s the clearance bound of {self.describe(worst)} is {c:.6g} m, "
                    f"below the margin {margin:g} m",
                )
            if self.failed is not None and min(lowest, c) <= 0.0:  # contact is not excluded, and
                # the clearance (an unsigned distance) is never below 0: nothing lower to prove
                if c < lowest:
                    windows.append(self.window(a, a, la, la, Va, Va))
                return self.certificate(windows, stopped=False)
            if a >= p.end:
                if not windows:  # a motion of one time
                    windows.append(self.window(a, a, la, la, Va, Va))
                break
            if self.failed is None:  # keep above the margin, losing at most half the excess
                target = max(margin, c - max(tol, 0.5 * (c - margin)))
            else:  # past a failure: a bound only, coarser (10 tol), refined where lowest
                target = c - max(_AFTER_FAILURE * tol, 0.5 * (c - min(margin, lowest)))
            b, Vb = self.reach(a, Va, la - target)
            if b - a < MIN_WINDOW and b < p.end:
                self.fail(
                    a,
                    f"at t = {a:.9g} s the clearance bound of {self.describe(worst)}, {c:.6g} m, cannot be "
                    f"carried above the margin {margin:g} m past a window of {MIN_WINDOW:g} s",
                )
                b = min(a + MIN_WINDOW, p.end)  # beyond the proof: the bound of the window says what holds
                Vb = p.variation(b)
            if self.evaluations >= self.cap:
                why = f"stopped at the cap of {self.cap} evaluations at t = {a:.9g} s (nothing proven after)"
                self.reason = f"{self.reason}; {why}" if self.failed is not None else why
                self.failed = a if self.failed is None else self.failed
                return self.certificate(windows, stopped=True)
            lb = self.bounds(b)
            windows.append(self.window(a, b, la, lb, Va, Vb))
            lowest = min(lowest, windows[-1].bound)
            a, la, Va = b, lb, Vb
        return self.certificate(self.refine(windows), stopped=False)

    def refine(self, windows: list[_Window]) -> list[_Window]:
        """Split the windows of smallest bound at their middle until min bound ≥ best − tol (or the cap).

        Up to 64 windows a round (their middles evaluated together); a half keeps its parent's
        bound when its own is lower (both hold on it).
        """
        heap = [(w.bound, i, w) for i, w in enumerate(windows)]
        heapq.heapify(heap)
        done: list[_Window] = []
        count = len(heap)
        while heap and heap[0][0] < self.best - self.tol and self.evaluations < self.cap:
            batch: list[_Window] = []
            while (
                heap
                and heap[0][0] < self.best - self.tol
                and len(batch) < min(64, self.cap - self.evaluations)
            ):
                w = heapq.heappop(heap)[2]
                (batch if w.b - w.a >= 2 * MIN_WINDOW else done).append(w)
            if not batch:
                continue
            mids = np.array([0.5 * (w.a + w.b) for w in batch])
            Q, Vm = self.p(mids), self.p.variation(mids)
            for w, m, q, vm in zip(batch, mids, Q, Vm, strict=True):
                lm = self.bounds(float(m), q)
                for half in (
                    self.window(w.a, m, w.la, lm, w.Va, vm),
                    self.window(m, w.b, lm, w.lb, vm, w.Vb),
                ):
                    kept = half if half.bound >= w.bound else half._replace(bound=w.bound, pair=w.pair)
                    heapq.heappush(heap, (kept.bound, count, kept))
                    count += 1
        return done + [entry[2] for entry in heap]

    def certificate(self, windows: list[_Window], *, stopped: bool) -> Certificate:
        """Return the Certificate of the windows (sorted by time); −inf below a stopped sweep."""
        windows = sorted(windows, key=lambda w: w.a)
        values = np.array([w.bound for w in windows]) if windows else np.zeros(0)
        k = int(np.argmin(values)) if windows else None
        lowest = -math.inf if stopped or k is None else float(values[k])
        return Certificate(
            ok=self.failed is None,
            min_clearance=lowest,
            t_fail=self.failed,
            margin=self.margin,
            tol=self.tol,
            evaluations=self.evaluations,
            windows=np.array([[w.a, w.b] for w in windows]).reshape(-1, 2),
            window_bounds=values,
            pair=None if k is None else windows[k].pair,
            reason=self.reason,
        )
