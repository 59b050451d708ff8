"""Via points of a minimum-jerk motion: configurations or hand poses it passes through.

A via point is a configuration q_v (n,), a hand position p_v (3,) or a hand pose T_v (4, 4),
reached at a time t_v ∈ (0, T) that is given or free (optimized), within a tolerance:

    |q_j(t_v) − q_v,j| ≤ tol                 configuration, every joint j [rad]
    ‖p(q(t_v)) − p_v‖ ≤ tol                  hand position [m]
    ∠(R_vᵀ R(q(t_v))) ≤ rot_tol              hand orientation [rad] (a pose), as
                                             tr(R_vᵀ R) ≥ 1 + 2 cos(rot_tol)

A tolerance of 0 is an equality (the orientation then as vee(R_vᵀR − RᵀR_v)/2 = 0 with
tr(R_vᵀR) ≥ 0, as :mod:`planner.trajopt.nlp` writes a pose target). ``stop=True`` also holds
the arm at rest there: q̇(t_v) = q̈(t_v) = 0. The continuous optimum's jerk jumps at a stop;
the transcription's jerk is constant per interval, so a stop between two knots shares one
interval's jerk on both sides and is only O(h) from the continuous optimum near it (measured:
3e-4 rad at 161 knots over 2 s), while a stop on a knot (t = k T / (K − 1)) keeps the O(h²)
accuracy of the rest (1e-5 rad there): place stops on knots (the problem runner does).

On the uniform knot grid of :mod:`planner.trajopt.transcription` (s = t / T, K knots,
h_s = 1 / (K − 1)) a via at s_v lies on interval k = ⌊s_v / h_s⌋ (the last one for s_v near 1),
at τ = s_v − k h_s, where the cubic is exact and linear in the knot variables:

    q(s_v)   = q_k + τ q'_k + τ²/2 q''_k + τ³/6 u_k
    q'(s_v)  = q'_k + τ q''_k + τ²/2 u_k
    q''(s_v) = q''_k + τ u_k                                     (:func:`weights`)

So a via at a given time is a constraint on the cubic at that exact time, not a knot: the
grid stays uniform and the result keeps its C² piecewise cubic
(:class:`~planner.polynomial.KnotStates`). Configuration and rest rows are linear (the QP
of :mod:`planner.trajopt.qp`, or linear rows of IPOPT); hand rows are nonlinear, on a
configuration variable z_v = q(s_v) of the NLP (:mod:`planner.trajopt.nlp`). With the joint
cost, the motion through given z_v is the QP's closed form, so hand rows reduce to a small
NLP over the z_v (:mod:`planner.trajopt.reduced`).

Free times, by a nested search over the via times. The optimal normalized cost V(s) of the
motion with the via times s fixed is differentiable in s (envelope theorem, L = f + λᵀg):

    ∂V/∂s_v = Σ_j λ⁰_vj q'_j(s_v) + λ¹_vj q''_j(s_v) + λ²_vj q'''_j(s_v)

with λ⁰, λ¹, λ² the multipliers of the via's rows on q(s_v), q'(s_v), q''(s_v) (the
derivative of each row in s is the next derivative of the cubic), so every solve gives V
and its exact gradient. Except at the knots for a stop: its row on q''(s_v) has the
derivative q'''(s_v) = u_k, the jerk of the interval, which jumps at every knot, so V has a
kink there, its one-sided derivatives those of the two intervals (measured: −1.3e7 and
+7.4e7 at a knot where the joint QP's search through three stops of the iiwa 14 at its
reach ended); the minimum over a stop's time is often at such a kink. The search holds such
a time on the knot and proves the kink minimum by the one-sided derivatives. Its solves are
bounded by :func:`budget`, r (⌈log₂(1 / xtol)⌉ + 3) for r free times to the resolution
xtol; beyond it the search raises NotConverged naming the via points whose times it
searched. What it returns is stationary (every free time's last step below xtol, or a held
time's one-sided derivatives of opposite signs), never the best of an unfinished search.
The search (:func:`search`) runs on unconstrained variables that
keep the order of the list and a gap of :data:`MIN_GAP` (softmax weights of the gaps
between given times): Newton's method where the solve also gives the Hessian of V in the
times (the joint cost: :meth:`planner.trajopt.reduced.ReducedCost.hessian` through fixed
configurations, :func:`planner.trajopt.reduced.time_hessian` through hand via points, the
configurations' response included), else BFGS. 5 free via points take 5–6 solves with
Newton's step against 15–20 with BFGS's (benchmarks/trajopt.md, "Via points", with
Nelder–Mead over the same times for comparison).
The time as a variable of the transcription NLP was not chosen: it makes even the joint cost
nonconvex (the times multiply the knot states). On the uniform grid the via times enter only
the via rows, through the cubic at s_v, which is C² in s_v across knots: the hand cost's
Newton method (:mod:`planner.trajopt.hand_newton`) takes them as variables of its KKT system,
one run instead of a search.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner._checks import (
    MAX_DURATION,
    MAX_LENGTH,
    MAX_MAGNITUDE,
    as_pose,
    as_vector,
    check_flag,
    check_number,
    check_positive,
    show,
)
from planner.errors import InvalidInput, NotConverged, SolverError

__all__ = [
    "LIMIT_CLEARANCE",
    "MAX_VIAS",
    "MIN_GAP",
    "VIA_SLACK",
    "Via",
    "aimed",
    "budget",
    "checked_vias",
    "locate",
    "search",
    "weights",
]

#: Most via points of one motion (each adds rows, and its kind and tolerance form a new NLP).
MAX_VIAS = 32

#: [rad, m, rad/s, rad/s²] How far beyond its tolerance a returned via may be: the solvers meet
#: equality rows to ≲ 1e-9 (IPOPT's tolerance), far inside this; beyond it the solve is refused.
VIA_SLACK = 1e-6

#: Largest move of any time (normalized) of the first trial of a Newton step in :func:`search`.
NEWTON_STEP = 0.1

#: Smallest normalized gap (t_{v+1} − t_v) / T the free-time search keeps between successive
#: via points, and between a free via point and the ends.
MIN_GAP = 1e-3

#: [rad] How far inside the joint limits the solvers aim a configuration via point whose tolerance
#: is below it (:func:`aimed`): the transcription's limits are moved inward by
#: ``transcription.LIMIT_MARGIN`` = 1e-9 rad, so a joint on its limit, or within that margin of it,
#: is out of their reach, and one just at the margin makes the row a combination of the interval's
#: Bézier-point bounds (degenerate: the joint-cost QP's solver failed and IPOPT stopped with an
#: error in its step, on via configurations 1e-9 rad from a limit). Half of :data:`VIA_SLACK`, so
#: the via point is still met within its tolerance and the slack.
LIMIT_CLEARANCE = VIA_SLACK / 2

_KINDS = ("q", "position", "pose")


@dataclass(frozen=True, eq=False)
class Via:
    """A point the motion passes through (module docstring for the constraint).

    Build it with :meth:`joint` or :meth:`hand`; :func:`planner.trajopt.min_jerk` checks it
    against the arm and the duration.

    Attributes
    ----------
    kind : str
        ``"q"`` (a configuration), ``"position"`` or ``"pose"`` (of the hand).
    value : ndarray
        q_v (n,) [rad], p_v (3,) [m] or T_v (4, 4), read-only.
    t : float or None
        The time [s], in (0, T); None: free, optimized by :func:`planner.trajopt.min_jerk`.
    tol : float
        Joint tolerance [rad] (every joint) or position tolerance [m], ≥ 0.
    rot_tol : float
        Orientation tolerance [rad] of a pose, in [0, π); 0 for the other kinds.
    stop : bool
        At rest there (q̇ = q̈ = 0).
    """

    kind: str
    value: np.ndarray
    t: float | None = None
    tol: float = 0.0
    rot_tol: float = 0.0
    stop: bool = False

    def __post_init__(self) -> None:
        """Check every field (InvalidInput otherwise) and freeze the value."""
        if not (isinstance(self.kind, str) and self.kind in _KINDS):
            raise InvalidInput(f"Via.kind must be one of {list(_KINDS)}, got {show(self.kind)}")
        if self.kind == "q":
            value = np.asarray(self.value, dtype=float) if _numeric(self.value) else self.value
            value = as_vector(value, int(np.size(value)), "via configuration [rad]", bound=MAX_MAGNITUDE)
            if value.size < 1:
                raise InvalidInput("via configuration [rad]: expected at least one joint")
        elif self.kind == "position":
            value = as_vector(self.value, 3, "via hand position [m]", bound=MAX_LENGTH)
        else:
            value = as_pose(self.value, "via hand pose", bound=MAX_LENGTH)
        value = np.array(value, dtype=float)
        value.setflags(write=False)
        object.__setattr__(self, "value", value)
        if self.t is not None:
            object.__setattr__(self, "t", check_positive(self.t, "via time t [s]", max=MAX_DURATION))
        unit = "[rad]" if self.kind == "q" else "[m]"
        object.__setattr__(self, "tol", check_number(self.tol, f"via tol {unit}", min=0.0, max=MAX_LENGTH))
        rot = check_number(self.rot_tol, "via rot_tol [rad]", min=0.0, max=np.pi)
        if rot >= np.pi:
            raise InvalidInput(f"via rot_tol [rad] must be < π (π leaves the orientation free), got {rot:g}")
        if rot > 0 and self.kind != "pose":
            raise InvalidInput("via rot_tol [rad] applies to a hand pose only (a (4, 4) target)")
        object.__setattr__(self, "rot_tol", rot)
        object.__setattr__(self, "stop", check_flag(self.stop, "via stop"))

    @classmethod
    def joint(cls, q, *, t: float | None = None, tol: float = 0.0, stop: bool = False) -> Via:
        """Return a configuration via point: |q_j(t) − q_j| ≤ tol [rad] for every joint j."""
        return cls("q", q, t, tol, 0.0, stop)

    @classmethod
    def hand(
        cls, target, *, t: float | None = None, tol: float = 0.0, rot_tol: float = 0.0, stop: bool = False
    ) -> Via:
        """Return a hand via point: a position (3,) [m] within ``tol`` [m], or a pose (4, 4).

        A pose also within ``rot_tol`` [rad] in orientation.
        """
        shape = np.shape(target) if _numeric(target) else None
        kind = "pose" if shape == (4, 4) else "position"
        return cls(kind, target, t, tol, rot_tol, stop)

    @property
    def hand_kind(self) -> bool:
        """Whether the via constrains the hand (nonlinear rows), not the configuration."""
        return self.kind != "q"

    def signature(self) -> tuple:
        """Return what the NLP's rows depend on: (kind, stop, position equality, orientation equality)."""
        return (self.kind, self.stop, self.tol == 0.0, self.rot_tol == 0.0)

    def describe(self) -> str:
        """One line naming the via point (for messages)."""
        what = {"q": "configuration", "position": "hand position", "pose": "hand pose"}[self.kind]
        when = "free time" if self.t is None else f"t = {self.t:g} s"
        return f"{what} via point ({when})"


def _numeric(value) -> bool:
    """Whether ``value`` is a numeric array-like (not a string, mapping or object)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        return False
    return arr.dtype.kind in "biuf"


def checked_vias(via, arm, duration: float) -> tuple[Via, ...]:
    """Check the via points of a motion of ``arm`` over [0, ``duration``] (InvalidInput otherwise).

    ``via``: None, or a list of at most :data:`MAX_VIAS` :class:`Via`, in the order the motion
    passes them. A configuration has n joints and lies within the limits (10⁻⁹ rad); given
    times lie in (0, T), at least :data:`MIN_GAP` T from the ends and from each other, and
    increase along the list (a free via point takes a time between its neighbours').
    """
    if via is None:
        return ()
    if isinstance(via, Via) or not isinstance(via, Sequence) or isinstance(via, str):
        raise InvalidInput(f"via must be a list of planner.trajopt.Via, got {show(via)}")
    if len(via) > MAX_VIAS:
        raise InvalidInput(f"via: at most {MAX_VIAS} via points, got {len(via)}")
    out, last = [], 0.0
    for i, v in enumerate(via):
        if not isinstance(v, Via):
            raise InvalidInput(f"via[{i}] must be a planner.trajopt.Via, got {show(v)}")
        if v.kind == "q":
            if v.value.shape != (arm.n,):
                raise InvalidInput(f"via[{i}]: a configuration of {arm.n} joints, got shape {v.value.shape}")
            if not arm.within_limits(v.value, tol=1e-9):
                raise InvalidInput(f"via[{i}]: the configuration is outside the joint limits of {arm.name}")
        if v.t is not None:
            s = v.t / duration
            if not (MIN_GAP <= s - last and s <= 1.0 - MIN_GAP):
                raise InvalidInput(
                    f"via[{i}]: time t = {v.t:g} s must lie in (0, T = {duration:g} s), after the "
                    f"previous given time and at least {MIN_GAP:g} T from it and from the ends"
                )
            last = s
        out.append(v)
    free_runs = _free_gaps(out, duration)
    if free_runs:
        raise InvalidInput(free_runs)
    return tuple(out)


def aimed(vias: Sequence[Via], lower: np.ndarray, upper: np.ndarray) -> tuple[Via, ...]:
    """Return the via points the solvers aim at: ``vias`` with configurations kept off the limits.

    A configuration via point of tolerance below :data:`LIMIT_CLEARANCE` has every joint
    clipped to [lower + LIMIT_CLEARANCE, upper − LIMIT_CLEARANCE] (n,) [rad] (moved by at most
    that, and its 1e-9 rad beyond a limit that :func:`checked_vias` accepts); the others are
    returned as they are. A motion through the aimed point within its tolerance passes the asked
    one within the tolerance + LIMIT_CLEARANCE < tolerance + :data:`VIA_SLACK`.
    """
    out = []
    for v in vias:
        if v.kind == "q" and v.tol < LIMIT_CLEARANCE:
            value = np.clip(v.value, lower + LIMIT_CLEARANCE, upper - LIMIT_CLEARANCE)
            if not np.array_equal(value, v.value):
                v = Via(v.kind, value, v.t, v.tol, v.rot_tol, v.stop)
        out.append(v)
    return tuple(out)


def _free_gaps(vias: list[Via], duration: float) -> str:
    """Return a message when free via points cannot fit between their given neighbours, else ''."""
    times = [0.0] + [np.nan if v.t is None else v.t / duration for v in vias] + [1.0]
    last, count = 0.0, 0
    for s in times[1:]:
        if np.isnan(s):
            count += 1
            continue
        if s - last < (count + 1) * MIN_GAP:
            return f"via: {count} free via points do not fit between the given times {last:g} T and {s:g} T"
        last, count = s, 0
    return ""


def locate(s: float, intervals: int) -> tuple[int, float]:
    """Return (k, τ): the interval k of normalized time s ∈ [0, 1] and τ = s − k h_s.

    h_s = 1 / N for N = ``intervals``; k = ⌊s N⌋, the last interval for s = 1.
    """
    k = min(int(np.floor(s * intervals)), intervals - 1)
    return k, s - k / intervals


def weights(tau: float, order: int) -> np.ndarray:
    """Return the weights (4,) of (q_k, q'_k, q''_k, u_k) in the derivative ``order`` of the cubic at τ.

    order 0: (1, τ, τ²/2, τ³/6); 1: (0, 1, τ, τ²/2); 2: (0, 0, 1, τ); 3: (0, 0, 0, 1).
    """
    full = np.array([1.0, tau, tau**2 / 2.0, tau**3 / 6.0])
    out = np.zeros(4)
    out[order:] = full[: 4 - order]
    return out


def spread_times(
    vias: Sequence[Via], points: np.ndarray, duration: float, *, floors: np.ndarray | None = None
) -> np.ndarray:
    """Return the normalized times (m,) to start the search from: given ones, free ones spread.

    ``points`` (m + 2, d): the start, every via point and the end in one space (hand positions
    or configurations). Between two given times (or an end), the free via points are placed
    in proportion to the chord lengths between successive points (uniformly when they are 0),
    at least :data:`MIN_GAP` apart. ``floors`` (m + 1,), normalized: the smallest gap between
    points i and i + 1 (a free via point kept off a stop), each capped at its run's uniform
    gap (T_b − T_a) / (b − a); the other gaps of the run shrink in proportion to make room.
    """
    m = len(vias)
    times = np.full(m + 2, np.nan)
    times[0], times[-1] = 0.0, 1.0
    for i, v in enumerate(vias):
        if v.t is not None:
            times[i + 1] = v.t / duration
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    anchors = [i for i in range(m + 2) if not np.isnan(times[i])]
    for a, b in zip(anchors[:-1], anchors[1:], strict=True):
        if b - a < 2:
            continue
        lengths = chords[a:b]
        share = lengths / lengths.sum() if lengths.sum() > 0 else np.full(b - a, 1.0 / (b - a))
        share = np.maximum(share, 2 * MIN_GAP)
        share /= share.sum()
        if floors is not None:
            span = times[b] - times[a]
            share = _raised(share, np.clip(floors[a:b] / span, 2 * MIN_GAP, 1.0 / (b - a)))
        times[a + 1 : b] = times[a] + (times[b] - times[a]) * np.cumsum(share)[:-1]
    return times[1:-1]


def _raised(share: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Return ``share`` (sum 1) with every entry at least ``floor`` (sum ≤ 1), the rest scaled down.

    Water filling: an entry below its floor is set to it, the free entries are scaled to fill
    the remainder, until none is below its floor (at most ``share.size`` rounds).
    """
    share, fixed = share.copy(), np.zeros(share.size, dtype=bool)
    while (low := ~fixed & (share < floor)).any():
        fixed |= low
        share[fixed] = floor[fixed]
        rest = ~fixed
        if rest.any():
            share[rest] *= (1.0 - share[fixed].sum()) / share[rest].sum()
    return share / share.sum()


class _Gaps:
    """The free via times as unconstrained variables: softmax weights of the gaps between anchors.

    Along the list, a run of r free via points between two anchors A < B (given times, or
    the ends 0 and 1) has r + 1 gaps g_i = MIN_GAP + c w_i, c = B − A − (r + 1) MIN_GAP,
    w = softmax(z_0, …, z_{r−1}, 0): every z ∈ R^r keeps the order and the gaps, and the
    times are s_j = A + Σ_{i≤j} g_i.
    """

    def __init__(self, s0: np.ndarray, free: np.ndarray):
        self.s0 = np.asarray(s0, dtype=float)
        times = np.r_[0.0, self.s0, 1.0]
        mask = np.r_[False, free, False]
        self.runs: list[tuple[float, float, np.ndarray]] = []
        i = 1
        while i < times.size - 1:
            if not mask[i]:
                i += 1
                continue
            j = i
            while mask[j]:
                j += 1
            self.runs.append((times[i - 1], times[j], np.arange(i - 1, j - 1)))
            i = j

    def start(self) -> np.ndarray:
        """Return z of the start times s0 (their gaps must exceed MIN_GAP)."""
        out = []
        for A, B, idx in self.runs:
            gaps = np.diff(np.r_[A, self.s0[idx], B])
            w = (gaps - MIN_GAP) / (B - A - gaps.size * MIN_GAP)
            out.append(np.log(w[:-1]) - np.log(w[-1]))
        return np.concatenate(out)

    def times(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the times s (m,) of z and their Jacobian ∂s/∂z (m, len(z))."""
        s = self.s0.copy()
        J = np.zeros((s.size, z.size))
        col = 0
        for A, B, idx in self.runs:
            r = idx.size
            e = np.exp(np.r_[z[col : col + r], 0.0] - max(0.0, float(np.max(z[col : col + r]))))
            w = e / e.sum()
            c = B - A - (r + 1) * MIN_GAP
            s[idx] = A + np.cumsum(MIN_GAP + c * w)[:-1]
            dg = c * (np.diag(w) - np.outer(w, w))[:, :r]  # ∂g_i/∂z_l
            J[idx, col : col + r] = np.cumsum(dg, axis=0)[:-1]
            col += r
        return s, J


def budget(free: int, xtol: float) -> int:
    """Return the most solves [count] a search over ``free`` free times to resolution ``xtol`` takes.

    r (⌈log₂(1 / xtol)⌉ + 3) for r = ``free``: bisecting one time alone on the sign of its
    exact derivative halves its bracket (0, 1) per solve, ⌈log₂(1 / xtol)⌉ solves to xtol
    (normalized), and the r times one after another r of those; + 3 per time for a time held
    on a knot (:func:`search`): its left-hand derivative and V on the two neighbouring knots.
    Newton's and BFGS's steps converge faster than bisection (quadratically, superlinearly)
    where V is smooth: a search that has not converged within this is not converging, and is
    stopped. r = 5 at xtol = 1e-8 (IPOPT's searches): 150 solves; at 1e-10 (the QP's): 185.
    """
    return free * (int(np.ceil(np.log2(1.0 / xtol))) + 3)


class _Kink(Exception):
    """A kink minimum of V bracketed along one time: hold it on the knot (:func:`search`)."""

    def __init__(self, s: np.ndarray, found: np.ndarray, via: int, knot: int):
        super().__init__(via, knot)
        self.s, self.found, self.via, self.knot = s, found, via, knot


def on_knot(j: int, intervals: int, *, side: int = 1) -> float:
    """Return the normalized time of knot ``j`` on interval j (``side`` 1) or j − 1 (−1), by :func:`locate`.

    j / N itself when its rounding lands on that side, else the next float toward it: the
    right-hand value (interval j, τ = 0) or the left-hand one (interval j − 1, τ = h_s) of the
    cubic's third derivative there.
    """
    if not 0 < j < intervals:  # (knots 0 and N are the motion's ends: no time is held there)
        raise ValueError(f"on_knot: knot {j} is not an inner knot of {intervals} intervals")
    s = j / intervals
    if side > 0:
        while locate(s, intervals)[0] < j:
            s = float(np.nextafter(s, 2.0))
    else:
        while locate(s, intervals)[0] >= j:
            s = float(np.nextafter(s, -1.0))
    return s


def search(
    evaluate: Callable[[np.ndarray], tuple],
    s0: np.ndarray,
    free: np.ndarray,
    *,
    step: float = 0.05,
    xtol: float = 1e-10,
    max_evaluations: int | None = None,
    model=None,
    best: dict | None = None,
    kinks: np.ndarray | None = None,
    intervals: int | None = None,
) -> tuple[np.ndarray, int]:
    """Minimize V(s) over the free via times: Newton or BFGS on the gap variables of :class:`_Gaps`.

    ``evaluate(s)`` returns (V, ∂V/∂s (m,)), or (V, ∂V/∂s, ∂²V/∂s² (m, m) or None), at
    normalized times s (m,) and raises a :class:`~planner.errors.SolverError` where no motion
    exists; ``s0`` the start (given times at their values, free ones at least MIN_GAP from
    every neighbour), ``free`` (m,) the mask of free times. With a Hessian C_s whose image
    C = Jᵀ C_s J in the gap variables z (J = ∂s/∂z; exact at a stationary point, where the
    mapping's curvature term Σ ∂V/∂s_i ∇²s_i vanishes) is positive definite, the step is
    Newton's −C⁻¹ ∇_z V, its first trial moving no time by more than :data:`NEWTON_STEP`;
    otherwise BFGS's, its first trial (from the gradient) moving none by more than ``step``.
    A backtracking (Armijo) line search; a failed solve counts as no decrease; near the optimum
    a Newton step that halves the gradient and leaves V within 1e-10 of itself (the solves'
    own error) is taken too. Stops when the step moves every time by less than ``xtol``
    (normalized). ``model`` (m, m): the Hessian in s of a related cost (the hand cost's
    search gets the joint cost's at its optimum) whose inverse, mapped to z and scaled to V
    at the first update (Shanno), starts BFGS instead of the identity. ``best``: a dict that
    keeps {"V", "s"} of the least V solved so far (what a failed search found: a guess).

    ``kinks`` (m,): the times whose V has a kink at every knot of the ``intervals`` uniform
    intervals (a stop: its acceleration row's derivative in s is the cubic's jerk, constant
    per interval, so ∂V/∂s_v jumps there; the module docstring). A smooth step cannot
    converge to a minimum at such a kink: it steps across it and back (the iiwa 14 through
    three stops at its reach, tests/via_edge.py ``edge_case("iiwa14", 0, "reach", times="free",
    stop=True)``, the joint QP's search: 200 solves, its gradient 4e7–1.3e8 on alternate
    sides of three knots to the end). So when a solve on one side of knot j finds V falling
    toward it (∂V/∂s_v < 0 on interval j − 1 and > 0 on interval j), that time is held on the
    knot and the others searched again; at the end each held time's one-sided derivatives
    (one more solve, every held time on its left side) must show the kink minimum,
    ∂⁻V/∂s_v ≤ 0 ≤ ∂⁺V/∂s_v, else it is released (not to be held on that knot again) and
    the search goes on. What is returned is thus stationary in every direction: the step
    test for the others, the one-sided signs for the held ones. Each knot of a time is held
    at most once, so the holds end. A proved hold then tries the two neighbouring knots of
    each held time (one solve each): on one of less V the search goes on from there (through
    a configuration at a joint limit V has a valley at every knot, and the first one met
    need not be the least: the Panda, via_edge.joint_case("panda", 66, 1e-9, stop=True,
    times="free"), cost 51170 → 40499, main's fallback of :func:`~planner.trajopt.min_jerk`
    44683). V falls at every such move, so none repeats.

    Returns (s, distinct solves).

    Raises
    ------
    NotConverged
        The start cannot be solved; no trial of a line search solves down to a step of
        ``xtol``; or more than ``max_evaluations`` solves (default :func:`budget` of the free
        times and ``xtol``). Status "via_search", naming the via points whose times were
        searched (the free ones not held on a knot).
    """
    free = np.asarray(free, dtype=bool)
    kinks = free & (np.zeros_like(free) if kinks is None else np.asarray(kinks, dtype=bool))
    limit = budget(int(free.sum()), xtol) if max_evaluations is None else max_evaluations
    memo: dict[bytes, tuple] = {}
    searched = free.copy()  # the times the running descent moves (the free ones not held)

    def solve(s):
        key = np.asarray(s, dtype=float).tobytes()
        if key not in memo:
            if len(memo) >= limit:
                names = ", ".join(f"via[{i}]" for i in np.flatnonzero(searched))
                raise NotConverged(
                    f"the free times of {names} did not converge in {limit} solves (the budget of "
                    f"{int(free.sum())} free times to {xtol:g}, planner.trajopt.via.budget)",
                    status="via_search",
                    solver="bfgs",
                )
            try:
                out = evaluate(s)
            except SolverError as exc:  # a failed solve counts, and is not tried again
                memo[key] = exc
                raise
            memo[key] = out
            if best is not None and float(out[0]) < best.get("V", np.inf):
                best.update(V=float(out[0]), s=np.array(s))
        out = memo[key]
        if isinstance(out, SolverError):
            raise out
        return out

    def solved(s) -> bool:
        """Whether the motion at s solves (a solver's error: no, the budget's: raised)."""
        try:
            solve(s)
        except NotConverged as exc:
            if exc.status == "via_search":
                raise
            return False
        except SolverError:
            return False
        return True

    s = np.array(s0, dtype=float)
    # a time with a kink that starts on a knot (a search's answer, its guess here) starts held there
    held = np.zeros_like(free)
    if intervals is not None:
        held = kinks & (np.abs(s * intervals - np.round(s * intervals)) <= 1e-9)
        for v in np.flatnonzero(held):
            s[v] = on_knot(int(np.round(s[v] * intervals)), intervals)
    refused: set = set()
    first = True  # the first descent starts where main's did (s0 through the gap variables)
    while True:
        try:
            searched[:] = free & ~held
            if searched.any():  # every free time held on a knot (one free stop): nothing to descend
                s = _descend(
                    solve, s, searched, step, xtol, model, kinks & ~held, intervals, refused, again=not first
                )
            first = False
        except _Kink as kink:
            first = False
            refused.add((kink.via, kink.knot))
            s = kink.found  # the search goes on from where it found the kink (its solves are kept) ...
            if solved(kink.s):  # ... or from the knot
                s, held[kink.via] = kink.s, True
            continue
        if not held.any():
            return s, len(memo)
        assert intervals is not None  # a time is held on a knot only with them
        left = s.copy()
        for v in np.flatnonzero(held):
            left[v] = on_knot(locate(float(s[v]), intervals)[0], intervals, side=-1)
        released = held.copy()
        if solved(left):
            right_rate, left_rate = np.asarray(solve(s)[1]), np.asarray(solve(left)[1])
            released &= ~((left_rate <= 0.0) & (right_rate >= 0.0))
        if released.any():
            held &= ~released
            continue
        lower = _lower_knot(solve, solved, s, held, intervals)
        if lower is None:
            return s, len(memo)
        s = lower  # a held time on a neighbouring knot of less V: the others searched again from there


def _spaced(s: np.ndarray) -> bool:
    """Whether the normalized times s (sorted) are more than MIN_GAP from each other and the ends."""
    return bool(np.min(np.diff(np.r_[0.0, s, 1.0])) > MIN_GAP)


def _lower_knot(solve, solved, s: np.ndarray, held: np.ndarray, intervals: int) -> np.ndarray | None:
    """Return s with one held time moved to a neighbouring knot where V is lower, or None.

    Knots j ± 1 of each held time in turn (one solve each, the other times as they are; a
    neighbour closer than MIN_GAP to another time or an end skipped): the first of less V.
    """
    V = float(solve(s)[0])
    for v in np.flatnonzero(held):
        j = locate(float(s[v]), intervals)[0]
        for k in (j - 1, j + 1):
            if not 0 < k < intervals:
                continue
            trial = s.copy()
            trial[v] = on_knot(k, intervals)
            if not _spaced(trial):
                continue
            if solved(trial) and float(solve(trial)[0]) < V:
                return trial
    return None


def _descend(solve, s0, free, step, xtol, model, kinks, intervals, refused, *, again: bool) -> np.ndarray:
    """Run :func:`search`'s Newton/BFGS iteration over the times ``free`` from ``s0``; return s.

    Raises :class:`_Kink` when a solve brackets a kink minimum of a time of ``kinks`` at a knot
    not in ``refused`` ((via, knot) pairs). ``again``: a descent after another, which starts
    at s0 itself (solved already), not at its image through the gap variables (a rounding
    away, a new solve).
    """
    gaps = _Gaps(s0, free)

    def value(z, exact=None):
        s, J = gaps.times(z)
        s = s if exact is None else exact  # the start as given (its solve kept), not its rounding
        out = solve(s)
        rate = np.asarray(out[1], dtype=float)
        g = J.T @ rate
        curvature = None if len(out) < 3 or out[2] is None else J.T @ np.asarray(out[2], dtype=float) @ J
        return float(out[0]), g, s, J, curvature, rate

    def newton_direction(g, curvature):
        """−C⁻¹ g for a positive definite curvature C (Cholesky), else None."""
        if curvature is None:
            return None
        try:
            L = np.linalg.cholesky(curvature)
        except np.linalg.LinAlgError:
            return None
        return -np.linalg.solve(L.T, np.linalg.solve(L, g))

    def kink(s, rate, s_new, rate_new) -> None:
        """Raise _Kink when s and s_new lie on the two sides of a knot where V falls toward it."""
        for v in np.flatnonzero(kinks):
            (a, ra), (b, rb) = sorted(
                [
                    (locate(float(s[v]), intervals)[0], rate[v]),
                    (locate(float(s_new[v]), intervals)[0], rate_new[v]),
                ]
            )
            if b - a != 1 or not (ra < 0.0 < rb) or (v, b) in refused:
                continue
            at_knot = s.copy()
            at_knot[v] = on_knot(b, intervals)
            if _spaced(at_knot):
                raise _Kink(at_knot, s, int(v), b)

    z = gaps.start()
    V, g, s, J, C, rate = value(z, np.array(s0, dtype=float) if again else None)
    H = None  # inverse Hessian approximation in z
    rescale = False  # H is the model's inverse, to be scaled to V at the first update
    if model is not None:
        start = newton_direction(np.eye(z.size), J.T @ np.asarray(model, dtype=float) @ J)
        if start is not None:
            H, rescale = -start, True
    while True:
        d = newton_direction(g, C)
        newton = d is not None
        if not newton:
            d = -g if H is None else -H @ g
            if g @ d >= 0:  # not a descent direction (a poor update): restart from the gradient
                H, d, rescale = None, -g, False
        move = float(np.max(np.abs(J @ d))) if d.size else 0.0
        if move <= xtol:
            return s
        alpha = min(1.0, step / move) if (H is None or rescale) and not newton else 1.0
        if newton:
            alpha = min(1.0, NEWTON_STEP / move)
        any_solved = False  # whether any trial of this line search solved
        while True:
            if alpha * move <= xtol and any_solved:
                return s
            if alpha * move <= xtol:
                raise NotConverged(
                    f"no motion solves along the step of the free times of {_named(J @ d, xtol)} "
                    f"down to {xtol:g} (normalized)",
                    status="via_search",
                    solver="bfgs",
                )
            try:
                trial = value(z + alpha * d)
            except NotConverged as exc:
                if exc.status == "via_search":
                    raise
                trial = None
            except SolverError:
                trial = None
            if trial is not None:
                any_solved = True
                kink(s, rate, trial[2], trial[5])
            if trial is not None and trial[0] <= V + 1e-4 * alpha * (g @ d):
                break
            # near the optimum V changes less than its own error (the solves meet their rows
            # to ~1e-12, times the multipliers): a Newton step that shrinks the gradient and
            # leaves V within that error is taken
            if (
                newton
                and trial is not None
                and trial[0] <= V + 1e-10 * abs(V)
                and np.linalg.norm(trial[1]) <= 0.5 * np.linalg.norm(g)
            ):
                break
            alpha *= 0.5
        V_new, g_new, s_new, J_new, C_new, rate_new = trial
        dz, dg = alpha * d, g_new - g
        curvature = float(dz @ dg)
        if curvature > 1e-12 * float(np.linalg.norm(dz) * np.linalg.norm(dg)):
            if H is None:
                H = np.eye(z.size) * curvature / float(dg @ dg)
            elif rescale:  # Shanno's scaling of the model's inverse Hessian to this V
                H, rescale = H * curvature / float(dg @ H @ dg), False
            rho = 1.0 / curvature
            E = np.eye(z.size) - rho * np.outer(dz, dg)
            H = E @ H @ E.T + rho * np.outer(dz, dz)
        done = float(np.max(np.abs(s_new - s))) <= xtol
        z, V, g, s, J, C, rate = z + dz, V_new, g_new, s_new, J_new, C_new, rate_new
        if done:
            return s


def _named(move: np.ndarray, xtol: float) -> str:
    """Return "via[i], via[j]" for the times whose ``move`` (m,) exceeds ``xtol``."""
    return ", ".join(f"via[{i}]" for i in np.flatnonzero(np.abs(move) > xtol))
