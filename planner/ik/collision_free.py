"""Collision-free redundancy of the closed forms: free intervals, and choices in them (``collision=``).

For a hand pose T, a closed form (:class:`~planner.ik.ArmarIK`, :class:`~planner.ik.PandaIK`,
:class:`~planner.ik.SrsIK`) gives branches q_b(t) of solutions along a scalar redundancy
parameter t (θ1, q7, the arm angle ψ), each continuous on its intervals within the joint limits.
With a :class:`~planner.collision.CollisionModel` ``cm``, the **free intervals** of branch b are
the parameters t whose configuration is within the limits and collision-free on the exact model
(every exact pair's distance ≥ ``cm.margin``).

**What is proved.** Every parameter of a returned interval is free:

* the branch's configurations over each cell [t_k, t_{k+1}] lie in a ball ‖q − c_k‖₂ ≤ r_k about
  a configuration c_k of the branch (:mod:`planner.ik.self_motion`: a bound on dq/dt from the
  closed form's derivative, G q' = e₇, and a Lipschitz constant of G);
* at a configuration c the model gives a proven lower bound ℓ_e(c) on every exact pair's
  distance (:meth:`~planner.collision.CollisionModel.pair_lower_bounds`: the proxy where it is
  far, coal's distance less its tolerance where it is near), and every point of the pair's
  moving body moves by at most Σ_j W_ej |Δq_j| ≤ ‖W_e‖₂ ‖Δq‖₂ between c and c + Δq
  (:func:`planner.collision.certificate.displacement_weights`, the certificate's bound on a
  straight joint motion). So every configuration within ρ(c) = min_e (ℓ_e(c) − margin) / ‖W_e‖
  of c is free, and a cell is free when ‖c_k − c‖ + r_k ≤ ρ(c) for an evaluated c.

The free intervals lie inside the closed form's limits-only intervals; where those are not proved
(the solver returns them as :class:`~planner.ik.near.ApproximateIntervals`: a pose next to a
singular configuration, the Panda's elbow continuum), the proof above holds for the parameters
the limits-only intervals hold, no further, and :func:`intervals` marks its answer approximate
too (:attr:`FreeIntervals.approximate` says why).

**What is a tolerance.** Cells are halved until proved or narrower than ``tol`` [rad of t]: each
end of a returned interval that is not an end of the limits' interval lies within ``tol`` of a
parameter where the proof failed: the exact model finds a collision there, or its proven lower
bound is below the margin, or ρ stays below the ball's radius (a grazing contact: the
clearance is within about ‖W‖·‖v‖·tol of the margin, and the interval may stop short of the
contact by tol times the bounds' conservativeness, ‖W‖·‖v‖ / |d clearance / dt|; seen: 3e-5
rad at tol = 1e-6 with 1e-5 m of clearance), or a stretch left undecided (listed in
:attr:`FreeIntervals.unproven`: a singular or discontinuous stretch of the branch where the
speed bound fails, or the evaluation cap). A stretch found in collision is sampled every
``step`` [rad] only: a free window narrower than ``step`` between two colliding samples is not
found.

**Choices.** :func:`nearest` returns the free solution nearest to a reference: the limits-only
nearest when it is free (then it is the optimum over the free set too); otherwise the free
samples of a grid of spacing ``NEAREST_STEP`` over every branch (checked on the exact model in
order of distance) that can still beat the best, each refined along its branch to the boundary
of its free region or to the distance's local minimum. :func:`solve_all` spreads solutions
over the free intervals; :func:`follow` is the solver's own ``follow`` with every sample that
collides replaced by the free solution nearest to the previous sample, and the path continued
from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner._checks import MAX_SAMPLES, as_pose, check_count, check_positive
from planner.errors import InvalidInput, SolverError, Unreachable
from planner.ik.interval_sets import merge_intervals
from planner.ik.self_motion import SelfMotion, radius, step_limit, tube

__all__ = [
    "FreeIntervals",
    "free_intervals",
    "intervals",
    "nearest",
    "solve_all",
    "follow",
    "TOL",
    "STEP",
    "NEAREST_STEP",
    "EXACT_WITHIN",
]

#: Up to this axes' misfit [m, rad] an SRS arm's arm angle takes the bound without the task
#: rows (:meth:`SelfMotion.of_srs_arm_angle`): a URDF written at full precision has 2.2e-16 (its
#: rpy's π/2), and the branch's departure from the ideal structure, ~misfit · h / σ̄ over a cell,
#: stays far below the radius's 1e-12 allowance; beyond it, the general G.
SPLIT_MISFIT = 1e-14
#: Boundary tolerance [rad of the parameter] of :func:`free_intervals`.
TOL = 1e-6
#: A stretch found in collision is sampled this finely [rad]; also the widest tube cell.
STEP = 0.01
#: Grid spacing [rad] of :func:`nearest`'s search when the limits-only nearest collides.
NEAREST_STEP = 0.05
#: Pairs within this much of the margin are measured exactly (coal) for the lower bounds [m].
EXACT_WITHIN = 0.02
#: Most clearance evaluations of one :func:`free_intervals` call (the rest is left undecided).
MAX_EVALUATIONS = 100_000
#: Most tube cells per limits interval.
MAX_CELLS = 20_000
#: Proved free balls kept for reuse by :class:`_Clearance`.
_BALLS = 8
#: Points per round of :func:`nearest`'s refinement searches.
_SECTIONS = 8
#: Bisection tolerance [rad] of :func:`nearest`'s refinement to a free boundary.
NEAREST_TOL = 1e-6


# -- the solvers as families of branches -------------------------------------------------------


class _Family:
    """One solver's branches for a pose: their limits intervals and configurations at t."""

    def __init__(self, ik, T: np.ndarray):
        from planner.ik.armar import ArmarIK
        from planner.ik.panda import PandaIK
        from planner.ik.panda.solver import _marked as panda_marked
        from planner.ik.srs import SrsIK

        self.ik, self.T = ik, T
        arm = ik.arm
        self.approximate = ""  # why the limits' intervals are not proved ("": they are)
        if isinstance(ik, PandaIK):
            self.kind, self.n_branches, self.symbol = "panda", 8, "q7"
            self.motion = _joint_motion(ik, 6)
            per, approximate = ik._scan_intervals(T)
            self.limits = [list(ivs) for ivs in per]
            if approximate:
                self.approximate = _why_approximate(panda_marked([]))
        elif isinstance(ik, ArmarIK):
            self.kind, self.n_branches, self.symbol = "armar", 2, "θ1"
            self.motion = _joint_motion(ik, 0)
            self.limits = [list(ivs) for ivs in ik.scan(T).branch_intervals]
        elif isinstance(ik, SrsIK):
            self.kind, self.n_branches, self.symbol = "srs", 8, "ψ"
            form = ik.form
            G = T @ form.Minv
            w = G[:3, :3] @ form.W0 + G[:3, 3] - form.S
            norm = float(np.linalg.norm(w))
            u = w / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
            # SRS to rounding: the bound without the task rows (sharp at the stretched elbow)
            exact = ik.params.misfit <= SPLIT_MISFIT and norm > 0
            self.motion = SelfMotion.of_srs_arm_angle(arm, u) if exact else SelfMotion.of_arm_angle(arm, u)
            self.limits = [list(ivs) for ivs in ik.branch_intervals(T)]
            self.approximate = _why_approximate(ik._marked(T, []))
        else:
            raise InvalidInput(
                f"collision=: expected an ArmarIK, PandaIK or SrsIK, got a {type(ik).__name__} "
                "(NearIK and the numeric IK have no free intervals)"
            )

    def configs(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return q (m, branches, 7) and ok (m, branches) at parameters t (m,) (NaN where not ok)."""
        t = np.ascontiguousarray(t, dtype=float)
        if not t.size:
            return np.empty((0, self.n_branches, 7)), np.empty((0, self.n_branches), dtype=bool)
        q, ok = self.ik.solve_batch(np.broadcast_to(self.T, (t.size, 4, 4)).copy(), t)
        q = np.where(ok[..., None], q, np.nan)
        return q, ok

    def branch(self, b: int):
        """Return evaluate(t (m,)) -> Q (m, 7) of branch b (NaN where it has no solution)."""

        def evaluate(t):
            return self.configs(np.asarray(t, dtype=float))[0][:, b]

        return evaluate


def _why_approximate(ivs) -> str:
    """Return why a solver's limits intervals ``ivs`` are not proved (their ``source``), or "" if they are."""
    return str(ivs.source) if getattr(ivs, "approximate", False) else ""


def _joint_motion(ik, joint: int) -> SelfMotion:
    """Return the (cached) speed bound of a solver whose parameter is a joint."""
    cached = ik.__dict__.get("_self_motion")
    if cached is None:
        cached = SelfMotion.of_joint(ik.arm, joint)
        ik.__dict__["_self_motion"] = cached
    return cached


def _branch_index(ik, branch) -> int:
    """Return the 0-based branch index of the user's ``branch`` (ARMAR: +1 / −1; others 0 … 7)."""
    from planner.ik.armar import ArmarIK

    if isinstance(ik, ArmarIK):
        if branch not in (1, -1) or isinstance(branch, bool):
            raise InvalidInput(f"branch must be +1 or -1 (or None for both), got {branch!r}")
        return 0 if branch == 1 else 1
    if isinstance(branch, bool) or not isinstance(branch, (int, np.integer)) or not 0 <= branch < 8:
        raise InvalidInput(f"branch must be an integer in 0…7 (or None for all), got {branch!r}")
    return int(branch)


def _check_model(ik, collision):
    """Check that ``collision`` is a CollisionModel of the solver's arm."""
    from planner.collision.model import CollisionModel

    if not isinstance(collision, CollisionModel):
        raise InvalidInput(
            f"collision: expected a planner.collision.CollisionModel, got a {type(collision).__name__}"
        )
    if collision.arm is not ik.arm and (
        collision.arm.n != ik.arm.n
        or not all(
            np.array_equal(a.placement, b.placement) and np.array_equal(a.axis, b.axis)
            for a, b in zip(collision.arm.joints, ik.arm.joints, strict=True)
        )
        or not np.array_equal(collision.arm.tip_placement, ik.arm.tip_placement)
    ):
        raise InvalidInput(f"collision: the model's arm {collision.arm!r} is not the solver's arm {ik.arm!r}")
    return collision


# -- the clearance ball -------------------------------------------------------------------------


class _Clearance:
    """ρ(c) = min_e (ℓ_e(c) − margin) / ‖W_e‖: every q within ρ of c is free (module notes).

    For a world pair whose body hangs on frame m, ‖W_e‖ is the smaller of the forward bound
    (joints 1 … m move the body, the base fixed: :func:`displacement_weights`) and the backward
    one: on a branch the hand pose is fixed, so the body moves only with joints m + 1 … n, about
    their axes, by at most Σ_{j>m} R'_j |Δq_j| with R'_j = max_{x∈B} |x| + Σ_{i=m+1}^{j} |t_i|
    (x in frame m, t_i the joint placements' offsets): the bodies near the hand hardly move.
    """

    def __init__(self, cm, *, exact_within: float, max_evaluations: int):
        from planner.collision.certificate import displacement_weights

        arm = cm.arm
        W = displacement_weights(cm, arm.lower, arm.upper)
        back = np.linalg.norm(_backward_weights(cm), axis=1)
        self.cm = cm
        self.norms = np.minimum(np.linalg.norm(W, axis=1), back)
        self.moving = self.norms > 0
        self.threshold = cm.margin + exact_within
        self.evaluations = 0
        self.max_evaluations = max_evaluations
        self.centres = np.zeros((_BALLS, arm.n))  # the last few proved free balls (a ring)
        self.radii = np.full(_BALLS, -math.inf)
        self.next = 0

    def exhausted(self) -> bool:
        return self.evaluations >= self.max_evaluations

    def covered(self, c: np.ndarray, r: float) -> bool:
        """Whether the ball (c, r) lies in a ball already proved free."""
        d = self.centres - c
        return bool(np.any(np.sqrt(np.einsum("ij,ij->i", d, d)) + r <= self.radii))

    def rho(self, c: np.ndarray) -> float:
        """Evaluate ρ(c) [rad]; −inf when some pair is below the margin at c."""
        self.evaluations += 1
        low = self.cm.pair_lower_bounds(c, threshold=self.threshold) - self.cm.margin
        if np.any(low[~self.moving] < 0):
            return -math.inf
        if not self.moving.any():
            return math.inf
        rho = float(np.min(low[self.moving] / self.norms[self.moving]))
        if rho > 0:
            self.centres[self.next], self.radii[self.next] = c, rho
            self.next = (self.next + 1) % _BALLS
        return rho


def _backward_weights(cm) -> np.ndarray:
    """W' (E, n): R'_j of :class:`_Clearance` for world pairs (j > m), +inf rows for self pairs."""
    arm = cm.arm
    n = arm.n
    offsets = np.array([float(np.linalg.norm(j.placement[:3, 3])) for j in arm.joints])
    bodies = arm.geometry.bodies
    out = np.zeros((len(cm.pairs), n))
    for e, pair in enumerate(cm.pairs):
        if pair.kind != "world":
            out[e] = np.inf
            continue
        body = bodies[pair.a]
        m = body.joint
        extent = max(_extent(s) for s in body.shapes)
        for j in range(m + 1, n + 1):  # 1-based joints after the body's frame
            out[e, j - 1] = extent + float(offsets[m:j].sum())
    return out


def _extent(shape) -> float:
    """Return max |x| [m] over the solid of ``shape``, x in its owner's frame."""
    R, t = shape.pose[:3, :3], shape.pose[:3, 3]
    if shape.kind == "mesh":
        return float(np.max(np.linalg.norm(shape.vertices @ R.T + t, axis=1)))
    return float(np.linalg.norm(t)) + shape.bounding_radius()


# -- free intervals -----------------------------------------------------------------------------


@dataclass(frozen=True)
class FreeIntervals:
    """The collision-free intervals of every branch of one pose (see the module notes).

    Attributes
    ----------
    branches : tuple of lists of (lo, hi)
        Per branch (the solver's order: ARMAR σ = +1, −1; Panda and SRS 0 … 7), the free
        intervals of the parameter [rad], sorted; (a, a) is an isolated free parameter.
    limits : tuple of lists of (lo, hi)
        Per branch, the intervals within the joint limits (``intervals(T, branch=…)``).
    unproven : tuple of lists of (lo, hi)
        Per branch, stretches within the limits left undecided (a singular or discontinuous
        stretch of the branch, a grazing contact, or the evaluation cap).
    tol, step, margin : float
        The boundary tolerance [rad], the sampling of stretches in collision [rad], the model's
        margin [m].
    evaluations : int
        Clearance evaluations (``pair_lower_bounds`` calls) made.
    symbol : str
        The parameter's name (θ1, q7, ψ).
    approximate : str
        Why the limits' intervals, and so these, are not proved (the solver's
        :class:`~planner.ik.near.ApproximateIntervals` ``source``: a pose next to a singular
        configuration, an arm known only to a misfit), or "" where they are.
    """

    branches: tuple
    limits: tuple
    unproven: tuple
    tol: float
    step: float
    margin: float
    evaluations: int
    symbol: str = "t"
    approximate: str = ""

    def union(self) -> list[tuple[float, float]]:
        """Return the parameters free on at least one branch: [(lo, hi), ...] sorted."""
        return merge_intervals([iv for ivs in self.branches for iv in ivs])


def free_intervals(
    ik,
    T,
    collision,
    *,
    tol: float = TOL,
    step: float = STEP,
    exact_within: float = EXACT_WITHIN,
    max_evaluations: int = MAX_EVALUATIONS,
) -> FreeIntervals:
    """Return the free intervals of every branch of pose T (4, 4) with their proof's record.

    Parameters
    ----------
    ik : ArmarIK, PandaIK or SrsIK
    T : array (4, 4)
        The hand pose in the arm's base frame.
    collision : CollisionModel
        The arm (the solver's) in its scene; its ``margin`` [m] is the clearance required.
    tol : float
        Boundary tolerance [rad of the parameter], 1e-10 ≤ tol ≤ 0.1.
    step : float
        Sampling [rad] of stretches found in collision (a free window narrower than it between
        two colliding samples is not found), tol ≤ step ≤ 0.5; also the widest tube cell.
    exact_within : float
        Pairs whose proxy distance is within this of the margin [m] are measured exactly.
    max_evaluations : int
        Cap on clearance evaluations; beyond it the rest is left undecided (``unproven``).

    Returns
    -------
    FreeIntervals
    """
    cm = _check_model(ik, collision)
    T = as_pose(T, "T")
    tol = check_positive(tol, "tol [rad]", min=1e-10, max=0.1)
    step = check_positive(step, "step [rad]", min=tol, max=0.5)
    exact_within = check_positive(exact_within, "exact_within [m]", min=0.0, max=1.0)
    max_evaluations = check_count(max_evaluations, "max_evaluations", cap=10_000_000)
    fam = _Family(ik, T)
    clear = _Clearance(cm, exact_within=exact_within, max_evaluations=max_evaluations)
    free: list[list[tuple[float, float]]] = []
    unproven: list[list[tuple[float, float]]] = []
    for b in range(fam.n_branches):
        f_b: list[tuple[float, float]] = []
        u_b: list[tuple[float, float]] = []
        for lo, hi in fam.limits[b]:
            f, u = _interval_free(fam, b, float(lo), float(hi), clear, tol=tol, step=step)
            f_b += f
            u_b += u
        free.append(merge_intervals(f_b))
        unproven.append(merge_intervals(u_b))
    return FreeIntervals(
        tuple(free),
        tuple(list(ivs) for ivs in fam.limits),
        tuple(unproven),
        tol,
        step,
        cm.margin,
        clear.evaluations,
        fam.symbol,
        fam.approximate,
    )


def _interval_free(fam: _Family, b: int, lo: float, hi: float, clear: _Clearance, *, tol: float, step: float):
    """Free and undecided stretches of branch b on its limits interval [lo, hi]."""
    evaluate = fam.branch(b)
    cm = clear.cm
    if hi - lo <= tol:  # an isolated (or tiny) feasible interval: the point at its middle
        t = 0.5 * (lo + hi)
        q = evaluate(np.array([t]))[0]
        if np.all(np.isfinite(q)) and not cm.in_collision(q):
            return [(t, t)], []
        return [], ([] if not np.all(np.isfinite(q)) or cm.in_collision(q) else [(lo, hi)])
    cells = tube(evaluate, fam.motion, lo, hi, max_step=step, min_step=tol, max_cells=MAX_CELLS)
    sweep = _Sweep(fam, evaluate, clear, tol=tol, step=step)
    proved = cells.proved
    for k in range(cells.t.size - 1):
        a, c = float(cells.t[k]), float(cells.t[k + 1])
        if not proved[k]:
            sweep.unproven(a, c)
            continue
        centre = cells.center[k]
        t_c = c if cells.at[k] else a
        sweep.cell(a, c, cells.q[k], cells.q[k + 1], centre, t_c, float(cells.radius[k]))
    return sweep.result()


class _Sweep:
    """Left-to-right classification of one interval's cells: free, blocked, undecided.

    Leaves are [a, b, status, q_a, q_b] in order; ``status`` is "free" (proved), "blocked" (a
    sample collides; not proved free), "boundary" (narrower than tol, not proved) or
    "unproven" (the speed bound fails: singular or discontinuous). After a blocked sample the
    cells within ``step`` of it are deferred (not evaluated) and left blocked unless a free
    sample follows: then they are evaluated from the right until one is not free, whose
    boundary is then located to tol.
    """

    def __init__(self, fam: _Family, evaluate, clear: _Clearance, *, tol: float, step: float):
        self.fam, self.evaluate, self.clear = fam, evaluate, clear
        self.tol, self.step = tol, step
        self.leaves: list[list] = []
        self.last_blocked = -math.inf
        self.pending: list[tuple] = []  # deferred cells: (a, b, q_a, q_b, centre, t_c, r)

    def _emit(self, a, b, status, q_a=None, q_b=None) -> None:
        self.leaves.append([a, b, status, q_a, q_b])

    def _status(self, centre: np.ndarray, r: float) -> str:
        """Return free (proved), blocked (not free at the centre), refine (free centre, ball too small)."""
        clear = self.clear
        if clear.covered(centre, r):
            return "free"
        if clear.exhausted():
            return "unproven"
        rho = clear.rho(centre)
        if rho >= r:
            return "free"
        if rho < 0:  # below the margin at the centre, or within coal's tolerance of it
            return "blocked"
        return "refine"

    def _last_free(self) -> bool:
        return bool(self.leaves) and self.leaves[-1][2] == "free"

    def _flush(self) -> None:
        for a, b, q_a, q_b, *_ in self.pending:
            self._emit(a, b, "blocked", q_a, q_b)
        self.pending = []

    def unproven(self, a: float, b: float) -> None:
        """Record a cell the speed bound does not prove.

        What lies before it may be free up to it, as before a free sample: the deferred cells
        are evaluated from the right (or the last blocked cell's boundary located) first.
        """
        if self.pending:
            self._backtrack()
        else:
            self._reopen()
        self._emit(a, b, "unproven")

    def cell(self, a, b, q_a, q_b, centre, t_c, r) -> None:
        """Classify one tube cell (and its sub-cells where needed)."""
        if not self.clear.covered(centre, r) and t_c - self.last_blocked < self.step:
            self.pending.append((a, b, q_a, q_b, centre, t_c, r))
            return
        status = self._status(centre, r)
        if status in ("free", "refine"):  # the centre is free: what lies before it may be too
            if self.pending:
                self._backtrack()
            else:
                self._reopen()
            if status == "free":
                self._emit(a, b, "free")
            else:
                self._resolve(a, b, q_a, q_b, left_free=self._last_free(), right_free=False)
            return
        self._flush()
        if status == "blocked":
            self.last_blocked = t_c
            if self.leaves and self.leaves[-1][2] in ("free", "boundary"):  # a free stretch may end inside
                self._resolve(a, b, q_a, q_b, left_free=True, right_free=False)
            else:
                self._emit(a, b, "blocked", q_a, q_b)
        else:
            self._emit(a, b, status)

    def _reopen(self) -> None:
        """Locate the boundary of the last blocked cell towards a free cell that follows it."""
        if self.leaves and self.leaves[-1][2] == "blocked" and self.leaves[-1][3] is not None:
            a, b, _, q_a, q_b = self.leaves.pop()
            self._resolve(a, b, q_a, q_b, left_free=self._last_free(), right_free=True)

    def _captured(self, fn, *args, **kw) -> list:
        """Return the leaves ``fn`` emits instead of appending them."""
        saved, self.leaves = self.leaves, []
        try:
            fn(*args, **kw)
            return self.leaves
        finally:
            self.leaves = saved

    def _backtrack(self) -> None:
        """After a free sample: the deferred cells from the right until one is blocked."""
        cells, self.pending = self.pending, []
        right: list[list] = []  # the leaves of the cells evaluated, right to left
        k = len(cells) - 1
        while k >= 0:
            a, b, q_a, q_b, centre, _, r = cells[k]
            status = self._status(centre, r)
            if status == "free":
                right.append([[a, b, "free", None, None]])
            elif status == "refine":
                right.append(self._captured(self._resolve, a, b, q_a, q_b, left_free=False, right_free=True))
            else:
                break
            k -= 1
        for a, b, q_a, q_b, *_ in cells[: max(k, 0)]:
            self._emit(a, b, "blocked", q_a, q_b)
        if k >= 0:
            a, b, q_a, q_b, *_ = cells[k]
            if status == "blocked":
                self._resolve(a, b, q_a, q_b, left_free=self._last_free(), right_free=True)
            else:
                self._emit(a, b, status)
        else:
            self._reopen()
        for leaves in right[::-1]:
            self.leaves += leaves

    def _resolve(self, a, b, q_a, q_b, *, left_free: bool, right_free: bool) -> None:
        """Halve [a, b] until its parts are proved free, or are narrower than tol."""
        if b - a <= self.tol or self.clear.exhausted():
            self._emit(a, b, "boundary")
            return
        m = 0.5 * (a + b)
        q_m = self.evaluate(np.array([m]))[0]
        if not np.all(np.isfinite(q_m)):
            self._emit(a, b, "unproven")
            return
        halves = []
        for lo, hi, ql, qh in ((a, m, q_a, q_m), (m, b, q_m, q_b)):
            ball = _ball(self.fam.motion, lo, hi, ql, qh)
            halves.append((lo, hi, ql, qh, "unproven" if ball is None else self._status(*ball)))
        (_, _, _, _, ls), (_, _, _, _, rs) = halves
        opens = ("free", "refine")  # a half whose centre is free
        outer = ((left_free, rs in opens), (ls in opens, right_free))
        for (lo, hi, ql, qh, s), (free_left, free_right) in zip(halves, outer, strict=True):
            near_free = free_left or free_right
            if s == "refine" or s == "unproven" or (s == "blocked" and near_free):
                self._resolve(lo, hi, ql, qh, left_free=free_left, right_free=free_right)
            else:
                self._emit(lo, hi, s, ql, qh)

    def result(self):
        """(free intervals, undecided stretches) of the interval."""
        self._flush()
        free = [(a, b) for a, b, s, *_ in self.leaves if s == "free"]
        unproven = [(a, b) for a, b, s, *_ in self.leaves if s == "unproven"]
        return free, unproven


def _ball(motion: SelfMotion, a: float, b: float, q_a: np.ndarray, q_b: np.ndarray):
    """(centre, radius) of the cell [a, b] from the better end, or None when neither end proves it."""
    if not (np.all(np.isfinite(q_a)) and np.all(np.isfinite(q_b))):
        return None
    S, V = motion.speeds(np.vstack([q_a, q_b]))
    h = b - a
    gap = float(np.linalg.norm(q_b - q_a))
    best = None
    for q, s, v in ((q_a, S[0], V[0]), (q_b, S[1], V[1])):
        speed = float(np.linalg.norm(v))
        if not (s > 0 and math.isfinite(speed) and h <= float(step_limit(s, speed, motion.lipschitz))):
            continue
        r = float(radius(h, s, speed, motion.lipschitz))
        if gap <= r and (best is None or r < best[1]):
            best = (q, r)
    return best


def intervals(ik, T, collision, *, branch=None, **options) -> list[tuple[float, float]]:
    """Return the free parameters of pose T [(lo, hi), ...] (sorted): all branches', or ``branch``'s.

    ``branch`` is +1 / −1 for ARMAR, 0 … 7 for the Panda and SRS arms; ``options`` go to
    :func:`free_intervals`.
    """
    index = None if branch is None else _branch_index(ik, branch)
    found = free_intervals(ik, T, collision, **options)
    ivs = found.union() if index is None else list(found.branches[index])
    if not found.approximate:
        return ivs
    from planner.ik.near import ApproximateIntervals

    out = ApproximateIntervals(ivs)
    out.source = f"free within limits intervals that are not proved: {found.approximate}"
    return out


def solve_all(ik, T, collision, *, per_interval: int = 9, **options) -> np.ndarray:
    """Free solutions spread over every free interval of every branch: (m, 7).

    ``per_interval`` evenly spaced parameters per interval and branch, both ends included;
    each checked again on the exact model. Raises :class:`Unreachable` when no solution within
    the limits is free.
    """
    per = check_count(per_interval, "per_interval", min=1, cap=MAX_SAMPLES)
    T = as_pose(T, "T")
    found = free_intervals(ik, T, collision, **options)
    fam = _Family(ik, T)
    out = []
    for b, ivs in enumerate(found.branches):
        for lo, hi in ivs:
            t = np.linspace(lo, hi, per) if hi > lo else np.array([lo])
            q, ok = fam.configs(t)
            out.append(q[ok[:, b], b])
    Q = np.concatenate(out) if out else np.empty((0, 7))
    if not len(Q):
        if not any(found.limits):
            raise Unreachable(ik.why_unreachable(T))
        raise Unreachable(
            f"every solution of the pose within the limits collides (or is undecided) at margin "
            f"{found.margin:g} m: no free {found.symbol}"
        )
    Q = ik._verified(T, Q, "solve_all")
    hits = collision.in_collision_batch(Q)
    if hits.any():
        raise SolverError(
            f"solve_all: q = {np.round(Q[int(np.flatnonzero(hits)[0])], 12).tolist()} of a proved "
            "free interval collides on the exact model (inconsistent bounds); please report this pose"
        )
    return Q


# -- the nearest free solution ------------------------------------------------------------------


def _distance(Q: np.ndarray, q_ref: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.sum(w * (Q - q_ref) ** 2, axis=-1)


def nearest(
    ik, T, q_ref, collision, *, weights=None, step: float = NEAREST_STEP, tol: float = NEAREST_TOL, **kw
):
    """Return the free solution (7,) nearest to q_ref: argmin Σ w_j (q_j − q_ref,j)² over the free set.

    The limits-only nearest (``ik.nearest(T, q_ref, weights=…, **kw)``) when it is free: the
    optimum. Otherwise the grid of spacing ``step`` [rad] over every branch's limits intervals
    (their ends included), checked on the exact model in order of distance; a free sample is
    refined along its branch to ``tol`` [rad]: by bisection towards a nearer neighbour (which
    collides: the boundary of its free region), or by golden section on its two cells when it
    is a local minimum of the distance. Every free sample whose distance d = √D less twice its
    cells' chord (the farthest grid neighbour's distance from it) is below the best refined d
    is refined too, so a nearer boundary on the other side of a colliding stretch is found.
    The answer is optimal to the grid: a free stretch narrower than ``step`` between colliding
    samples is not seen. Raises :class:`Unreachable` when every sample collides.
    """
    cm = _check_model(ik, collision)
    T = as_pose(T, "T")
    step = check_positive(step, "step [rad]", min=1e-4, max=1.0)
    tol = check_positive(tol, "tol [rad]", min=1e-12, max=step)
    q0 = ik.nearest(T, q_ref, weights=weights, **kw)
    if not cm.in_collision(q0):
        return q0
    q_ref = ik.arm.check_q(q_ref, "q_ref")
    w = np.ones(7) if weights is None else np.asarray(weights, dtype=float)
    inner = ik._shrunk(kw["margin"]) if kw.get("margin") else ik
    fam = _Family(inner, T)
    grid = []  # per limits interval: (branch, lo, hi, grid spacing, t)
    for b, ivs in enumerate(fam.limits):
        for lo, hi in ivs:
            k = max(1, math.ceil((hi - lo) / step))
            grid.append((b, lo, hi, (hi - lo) / k, np.linspace(lo, hi, k + 1)))
    if not grid:
        raise Unreachable(ik.why_unreachable(T))
    ts = np.unique(np.concatenate([g[4] for g in grid]))
    Q, OK = fam.configs(ts)
    dist, rows = [], []
    cand = []  # (D, interval, m, gap): gap = the farthest grid neighbour's distance, in √D units
    for g, (b, _, _, _, t) in enumerate(grid):
        i = np.searchsorted(ts, t)
        D = np.where(OK[i, b], _distance(np.nan_to_num(Q[i, b]), q_ref, w), math.inf)
        chord = np.sqrt(_distance(Q[i[1:], b], Q[i[:-1], b], w))
        gap = np.fmax(np.concatenate([chord, [0.0]]), np.concatenate([[0.0], chord]))
        dist.append(D)
        rows.append(Q[i, b])
        cand += [(float(D[m]), g, m, float(gap[m])) for m in range(t.size) if OK[i[m], b]]
    cand.sort(key=lambda c: c[0])
    widest = max((c[3] for c in cand), default=0.0)
    hit: dict[tuple[int, int], bool] = {}
    best, best_d = None, math.inf
    for k in range(0, len(cand), 8):
        chunk = cand[k : k + 8]
        if math.sqrt(chunk[0][0]) - 2.0 * widest > best_d:
            break  # no farther free sample's cells can hold a nearer solution
        verdicts = cm.in_collision_batch(np.array([rows[g][m] for _, g, m, _ in chunk]))
        hit.update({(g, m): bool(v) for (_, g, m, _), v in zip(chunk, verdicts, strict=True)})
        for D_c, g, m, gap in chunk:
            if hit[(g, m)] or math.sqrt(D_c) - 2.0 * gap > best_d:
                continue
            if any(
                not hit.get((g, n), True) and dist[g][n] < D_c
                for n in (m - 1, m + 1)
                if 0 <= n < dist[g].size
            ):
                continue  # a nearer free neighbour: its refinement covers this cell
            b, lo, hi, h, t = grid[g]
            q_c = _refine(fam.branch(b), cm, float(t[m]), lo, hi, h, q_ref, w, tol=tol)
            d_c = math.sqrt(float(_distance(q_c, q_ref, w)))
            if d_c < best_d:
                best, best_d = q_c, d_c
    if best is None:
        raise Unreachable(
            f"every solution of the pose on a {step:g}-rad grid of {fam.symbol} collides at margin "
            f"{cm.margin:g} m (the limits-only nearest too)"
        )
    q = ik._verified(T, best, "nearest")
    if cm.in_collision(q):
        raise SolverError(
            "nearest: the refined free solution collides (inconsistent checks); please report this pose"
        )
    return q


def _refine(evaluate, cm, t0: float, lo: float, hi: float, h: float, q_ref, w, *, tol: float) -> np.ndarray:
    """Refine the free grid sample t0 (spacing h on [lo, hi]) along its branch (see :func:`nearest`).

    Both searches evaluate ``_SECTIONS`` points of their bracket at once: towards a nearer
    neighbour that collides, the first colliding point from the free side bounds the new
    bracket; at a local minimum of D on the grid, the bracket shrinks to the least point's
    neighbours (D unimodal there).
    """

    def at(t: np.ndarray):
        Q = evaluate(t)
        return Q, np.where(np.isfinite(Q).all(axis=1), _distance(np.nan_to_num(Q), q_ref, w), math.inf)

    Q0, D0 = at(np.array([t0]))
    q_best, D_best = Q0[0], float(D0[0])
    near = np.array([t for t in (t0 - h, t0 + h) if h > 0 and lo - 1e-15 <= t <= hi + 1e-15])
    if not near.size:
        return q_best
    lower = [float(t) for t, D in zip(near, at(near)[1], strict=True) if D < D_best]
    if not lower:  # a local minimum of the distance on the grid
        a, c = min(float(near.min()), t0), max(float(near.max()), t0)
        while c - a > tol:
            t = np.linspace(a, c, _SECTIONS + 2)
            i = int(np.argmin(at(t)[1]))
            a, c = float(t[max(i - 1, 0)]), float(t[min(i + 1, t.size - 1)])
        Q, D = at(np.array([0.5 * (a + c)]))
        if D[0] < D_best:
            if not cm.in_collision(Q[0]):
                return Q[0]
            lower = [0.5 * (a + c)]
    for t_in in lower:  # towards a nearer point that collides: the boundary of the free region
        good, bad = t0, t_in
        while abs(bad - good) > tol:
            t = np.linspace(good, bad, _SECTIONS + 2)[1:-1]
            Q, D = at(t)
            blocked = np.ones(t.size, dtype=bool)
            ok = np.isfinite(D)
            if ok.any():
                blocked[ok] = cm.in_collision_batch(Q[ok])
            j = int(np.argmax(blocked)) if blocked.any() else t.size
            if j > 0:
                good = float(t[j - 1])
                i = int(np.argmin(D[:j]))
                if D[i] < D_best:
                    q_best, D_best = Q[i], float(D[i])
            if j < t.size:
                bad = float(t[j])
    return q_best


# -- following a pose path ----------------------------------------------------------------------


def follow(ik, Ts, collision, *, q0=None, dt: float = 0.01, **options):
    """Joint trajectory for hand poses Ts (N, 4, 4) whose every sample is free.

    The solver's own ``follow`` (``ik.follow(Ts, q0=q0, dt=dt, **options)``); where a sample
    collides, it becomes the free solution nearest to the previous sample (:func:`nearest`), and
    the path is followed again from there. ``info["collision"]`` records the replaced samples;
    a replaced sample farther than 0.1 rad from the previous one is also a jump in
    ``info["jumps"]``. Raises :class:`Unreachable` (with ``index``) where a pose has no free
    solution.
    """
    from planner.ik.tracking import _own_step

    cm = _check_model(ik, collision)
    Ts = np.asarray(Ts, dtype=float)
    traj = ik.follow(Ts, q0=q0, dt=dt, **options)
    q = np.array(traj.q)
    replaced = []
    start = 0
    jumps = list(traj.info.get("jumps", []))
    for _ in range(q.shape[0] + 1):
        hits = cm.in_collision_batch(q[start:])
        if not hits.any():
            break
        i = start + int(np.flatnonzero(hits)[0])
        ref = q[i - 1] if i > 0 else (q[0] if q0 is None else ik.arm.check_q(q0, "q0"))
        try:
            q_i = nearest(ik, Ts[i], ref, collision)
        except Unreachable as exc:
            raise Unreachable(f"hand pose {i} of the trajectory: {exc}", index=i) from None
        step_size = float(np.linalg.norm(q_i - ref)) if i > 0 else 0.0
        replaced.append({"index": i, "step": step_size})
        if i > 0 and step_size > 5.0 * _own_step(ik, ref, Ts[i - 1], Ts[i]) + 0.1:
            jumps.append({"index": i, "step": step_size, "reason": "the continued solution collides"})
        q[i] = q_i
        if i + 1 < q.shape[0]:
            rest = ik.follow(Ts[i:], q0=q_i, dt=dt, **options)
            q[i + 1 :] = rest.q[1:]
            jumps = [j for j in jumps if j["index"] <= i] + [
                {**j, "index": j["index"] + i} for j in rest.info.get("jumps", []) if j["index"] > 0
            ]
        start = i + 1
    from planner.trajectory import Trajectory

    info = dict(traj.info)
    info["jumps"] = jumps
    info["collision"] = {"margin": cm.margin, "replaced": replaced}
    return Trajectory(np.asarray(traj.t), q, arm=ik.arm, info=info)
