"""SrsIK: every solution of a hand pose of an SRS arm, parameterized by the arm angle ψ.

The interface is the one of :class:`planner.ik.ArmarIK` with ψ in place of θ1 and
eight branches (GC2, GC4, GC6) = (±1, ±1, ±1) in place of σ (see
:mod:`planner.ik.srs.arm_angle` for the closed form, :mod:`planner.ik.srs.intervals`
for the feasible set).
"""

from __future__ import annotations

import math

import numpy as np

from planner._checks import (
    MAX_DT,
    MAX_MAGNITUDE,
    MAX_PER_INTERVAL,
    MIN_DT,
    MIN_TOL,
    as_matrix,
    as_pose,
    as_vector,
    check_count,
    check_margin,
    check_number,
    check_positive,
)
from planner.errors import InvalidInput, PlannerError, SolverError, Unreachable
from planner.ik.interval_sets import merge_intervals
from planner.ik.polish import Polisher
from planner.ik.srs import corner, exact, family, lines, search
from planner.ik.srs.arm_angle import BRANCHES, TAU_MARGIN, ArmAngleForm, rotation
from planner.ik.srs.intervals import LIMIT_TOL, assemble, feasible_cells
from planner.ik.srs.native import compiled_for
from planner.ik.srs.structure import describe, recognize
from planner.ik.verification import verified_rows
from planner.trajectory import Trajectory

__all__ = ["SOLUTION_TOL", "SrsIK"]

_NO_CANDIDATE = (
    "nearest: no candidate on the feasible arm-angle intervals is within the joint limits "
    "(inconsistent intervals); please report this pose"
)
#: m and rad: a solution of T is a q within the limits whose FK reproduces T to this
#: (max(‖Δp‖, max |ΔR_ij|)): solve_numeric's smallest tol (MIN_TOL) and NearIK's POSE_TOL
SOLUTION_TOL = MIN_TOL
_FK_TOL = 1e-9  # m and rad: every answer reproduces its pose this closely (nearest's: see SOLUTION_TOL) ...
_DEFECT_GAIN = 4.0  # ... plus this many times the pose's defect max |RᵀR − I| (per metre / radian)
_BATCH_CHUNK = 4096
# follow: a sample continues the previous one when it moves the joints by at most
_STEP_FACTOR = 5.0  # this many times the path's own first-order step δ ...
_STEP_FLOOR = 0.01  # ... plus this many rad
_MIN_FRACTION = 2.0**-12  # a sub-step of the pose segment this small that still jumps is a jump
_CANDIDATES = 64  # nearest tries at most this many candidates, nearest first, until one passes
_DESCENT_TOL = 1e-13  # m and rad: ‖e‖ of the solutions the descent of nearest moves along
_MOVED = 1e-9  # rad: a descent that moves a joint farther than this re-reads the arm angle
_SINGULAR_BAND = 1e-2  # nearest descends on the arm's FK where _singularity(q) is below this ...
_EXACT = 1e-14  # ... and everywhere on an arm whose misfit (SrsParams.misfit) exceeds this
_STARTS = 12  # the most candidates _multistart descends from
_FAMILY_TOL = 1e-12  # m and rad: ‖e‖ an aligned family's member must be polished to
_SEED_REACH = 1e-2  # rad (weighted norm): _with_families polishes seeds at most this farther than the answer
_CORNER_ZOOMED = 4  # _with_corner zooms the nearest this many rows over (θ4, s) jointly
_ELBOW_SAMPLES = 6  # _with_corner also scans θ4 = stretched ± band · 10^-k, k < this ...
_ELBOW_DECADE = 0.1  # ... (the ratio of consecutive samples)
_CORNER_SETTLED = 4  # _with_corner settles at most this many of its nearest rows that fail the check
_REF_PATIENCE = 20  # _multistart's Newton from q_ref: iterations without halving the error before it stops
_SETTLE_PATIENCE = 200  # _settled's last Newton from a seed: iterations without halving the error
_LINE_SAMPLES = 16  # _with_lines seeds from the closed form's rows at this many ψ over the circle ...
_LINE_SETTLED = 8  # ... and settles at most this many of its nearest seeds
_BOUND_SEEDS = 4  # _with_bounds finishes at most this many candidates with joints held on their bounds
_BAND_TOL = 0.5 * SOLUTION_TOL  # m: _in_band's largest wrist shift (half of it: the polish's margin)
_HALF_TOL = 0.5 * SOLUTION_TOL  # m and rad: _exact_rows polishes rows the check's FK puts above this
_BAND_SHIFTS = np.array([-1.0, -0.5, -0.25, 0.25, 0.5, 1.0])  # _in_band's wrist shifts, in _BAND_TOL
_BAND_GAP = 1e-9  # 1 − |K/ρ4| at or below this (|θ4 − stretched| ≲ 4.5e-5 on the iiwa): _in_band searches
_WEIGHT_FLOOR = 1e-9  # relative: _band_step raises weights below this times the largest to it
_BAND_SCAN = 20001  # _band_search: ψ samples of its scan over [−π, π] (every branch) ...
_BAND_STARTS = 4  # ... the nearest this many rows in the limits, each this far apart (max |Δθ|) ...
_BAND_APART = 0.05  # ... [rad], and the answer, descended along the band
_BAND_ITERS = 200  # the most steps of the numeric descent (numeric_lm) of _band_search
_BAND_EDGE = 0.9 * SOLUTION_TOL  # m and rad: ‖e‖ of _band_search's last descent (a solution's, with a margin)


class SrsIK:
    """Closed-form inverse kinematics of an SRS arm.

    For KUKA iiwa 7/14 and any arm whose joint axes make a spherical shoulder, an elbow
    and a spherical wrist (see :func:`planner.ik.srs.recognize`).

    Parameters
    ----------
    arm : Arm
        Other arms raise :class:`InvalidInput` saying what their structure is.

    Attributes
    ----------
    band : bool
        Whether ``nearest`` also searches the band of solutions (pose error ≤ SOLUTION_TOL)
        around its answer near singular poses (docs/closed_forms.md, "What counts as a
        solution"). True, except on NearIK's ideal arm (named ``"<arm>-ideal"``), whose
        answers seed another arm's search.

    Notes
    -----
    The redundancy parameter is the arm angle ψ ∈ [−π, π] [rad] (Shimizu et al. 2008):
    the rotation of the shoulder about the shoulder–wrist axis, ψ = 0 at the reference
    posture θ3 = 0. Branch b (0…7) is ``BRANCHES[b]`` = (GC2, GC4, GC6), the signs of the
    shoulder, elbow and wrist. Angles in radians, lengths in metres, poses (4, 4) in the
    arm's base frame; every returned configuration is within the limits and reproduces
    its pose by forward kinematics to 1e-9; every answer of ``nearest`` and ``follow``, every
    row that needed a polish, and on an arm SRS only to a misfit every row of ``solve``,
    ``solve_all`` and ``solve_batch``, is a solution: :data:`SOLUTION_TOL` = 1e-12 by
    Pinocchio FK (docs/closed_forms.md, "What counts as a solution").

    The search runs compiled (:mod:`planner.ik.srs.native`, ``srs_search.c``) when the C
    library is available, else in NumPy (the same candidates; the tests hold the two
    together). The limits ``lower``, ``upper`` are read-only: for other limits build an
    SrsIK of ``arm.with_limits(...)``.
    """

    branches = BRANCHES

    def __init__(self, arm):
        params = recognize(arm)
        if params is None:
            raise InvalidInput(f"SrsIK needs an SRS arm, got {arm!r}: {describe(arm)}")
        self.arm = arm
        self.params = params
        self.form = ArmAngleForm(params)
        self.lower = params.lower.copy()
        self.upper = params.upper.copy()
        self._place_R = params.placements[:, :3, :3].copy()
        self._place_t = params.placements[:, :3, 3].copy()
        reach = float(np.abs(params.points).sum() + np.abs(params.home[:3, 3]).sum() + 1.0)
        self._tol_gain = (_DEFECT_GAIN * reach, _DEFECT_GAIN)
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        self._native = compiled_for(self.form, params, (_FK_TOL, *self._tol_gain))
        self._polisher = Polisher(arm)
        self._chains = family.chains(arm, self.form, self.lower, self.upper)
        # the corner search's aligned (θ2, θ6): the chains', else every (φ + {0, π}) pair
        self._corner_mus = {(float(c.q[1]), float(c.q[5])) for c in self._chains} or {
            (float(_wrap_pi(self.form.phi[0] + a)), float(_wrap_pi(self.form.phi[1] + b)))
            for a in (0.0, math.pi)
            for b in (0.0, math.pi)
        }
        # three or four odd axes on one line away from the chains (lines.py): their families
        self._lines = lines.lines(arm, self.form, self.lower, self.upper, skip=[c.q for c in self._chains])
        self._inexact = params.misfit > _EXACT
        # nearest searches the band of solutions around its answer (_in_band, _band_step); not
        # for NearIK's ideal arm (planner.ik.near names it "<arm>-ideal"), whose answers are
        # seeds for another arm, where the exact set's nearest is the better seed
        self.band = not arm.name.endswith("-ideal")
        self._near = (math.inf, math.inf)  # set by _closed_nearest
        self._inner: dict[float, SrsIK] = {}  # margin → this arm's solver with shrunk limits (nearest)
        lo, hi = 2.0 * (self.form._K0 - self.form._rho4), 2.0 * (self.form._K0 + self.form._rho4)
        self._reach = (math.sqrt(max(lo, 0.0)), math.sqrt(max(hi, 0.0)))  # |W − S| range [m]

    def __repr__(self) -> str:
        """Return the arm's name and its upper arm and forearm lengths [m]."""
        p = self.params
        return f"SrsIK({self.arm.name!r}, upper_arm={p.upper_arm:.6g}, forearm={p.forearm:.6g})"

    # -- inputs ---------------------------------------------------------------------
    def _pose(self, T, name: str = "T") -> np.ndarray:
        """Return the pose T (4, 4) as floats, its translation within ±MAX_MAGNITUDE [m].

        With the compiled path a float64 (4, 4) array with its translation within the bound
        (:func:`_plain_pose`) is passed on as it is (the C checks it is rigid and the caller
        then calls :meth:`_refuse`). The bound (1e6 m, as every coordinate of the toolkit)
        keeps every square of the closed form finite; farther poses raise InvalidInput.
        """
        if _plain_pose(T) and (self._native is not None or not _not_rigid(T[None])[0]):
            return T
        return as_pose(T, name, bound=MAX_MAGNITUDE)

    @staticmethod
    def _refuse(T, name: str = "T"):
        """Raise the InvalidInput of a pose the compiled path found not rigid."""
        as_pose(T, name, bound=MAX_MAGNITUDE)
        raise InvalidInput(
            f"{name} is not a rigid transform (orthonormal rotation, det +1, last row 0 0 0 1)"
        )

    # -- one arm angle ----------------------------------------------------------------
    def solve(self, T, psi) -> np.ndarray:
        """Return the solutions at arm angle ψ within the limits: (k, 7), k ≤ 8, in branch order.

        Where the elbow is stretched (θ4 at the reach boundary) the two elbow signs give the
        same rows. A ψ at which the pose is out of reach or only reachable outside the
        limits gives k = 0 (use :meth:`intervals`).
        """
        nat = self._native
        if nat is not None and _plain_pose(T):
            if type(psi) is not float:
                psi = check_number(psi, "psi [rad]")
            if psi - psi == 0.0:  # finite
                k, rows = nat.solve(T, psi)
                if k >= 0:
                    return self._exact_rows(T, rows[:k].copy()) if self._inexact else rows[:k].copy()
                if k == -2:  # a clipped row misses the pose: polished by the NumPy path
                    return self._solve_py(T, psi)
                self._refuse(T)  # k == -1
        T = self._pose(T)
        psi = check_number(psi, "psi [rad]")
        if self._native is not None:  # T given as another kind of array or a nested list
            return self.solve(np.array(T, dtype=np.float64), psi)
        return self._solve_py(T, psi)

    def _solve_py(self, T: np.ndarray, psi: float) -> np.ndarray:
        """:meth:`solve` in NumPy, rows that miss the pose after clipping polished."""
        q, ok, strict = self._solve_rows(T[None], np.array([[psi]]))
        return self._repaired(T, q[0, 0][ok[0, 0]], strict[0, 0][ok[0, 0]], "solve", final=True)

    def _solve_rows(self, Ts: np.ndarray, psi: np.ndarray):
        """All branches at ψ (N, P): q (N, P, 8, 7) clipped, in-limit flags (N, P, 8).

        In limit as ``ArmAngleForm.within`` counts it (LIMIT_TOL + the pose's widening near
        the stretched elbow and, on a misfit arm, near aligned axes); the third array says
        which rows are within LIMIT_TOL alone.
        """
        ps = self.form.setup(Ts)
        q = self.form.angles(ps, psi, lower=self.lower, upper=self.upper)
        ok = self.form.within(ps, q, lower=self.lower, upper=self.upper)
        strict = np.all((q >= self.lower - LIMIT_TOL) & (q <= self.upper + LIMIT_TOL), axis=-1)
        return np.clip(q, self.lower, self.upper), ok, strict

    def solve_batch(self, Ts, psis) -> tuple[np.ndarray, np.ndarray]:
        """Vectorized :meth:`solve`: Ts (N, 4, 4), ψs (N,) → q (N, 8, 7), ok (N, 8).

        ``q[i, b]`` is branch b for pose i at ψs[i]; ``ok[i, b]`` says it exists, is within
        the limits and reproduces the pose (forward kinematics); where not ok, q is NaN.
        """
        Ts = as_matrix(Ts, (-1, 4, 4), "Ts", bound=MAX_MAGNITUDE)
        psi = as_vector(psis, Ts.shape[0], "psis")
        bad = _not_rigid(Ts)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidInput(
                f"Ts[{i}] is not a rigid transform ({int(bad.sum())} of {Ts.shape[0]} are not): "
                "the rotation block must be orthonormal with det +1 and the last row (0, 0, 0, 1)"
            )
        if self._native is not None:
            q, ok = self._native.solve_batch(Ts, psi)
            return self._exact_batch(Ts, q, ok) if self._inexact else (q, ok)
        n = Ts.shape[0]
        q = np.empty((n, 8, 7))
        ok = np.empty((n, 8), dtype=bool)
        for i in range(0, n, _BATCH_CHUNK):
            sl = slice(i, i + _BATCH_CHUNK)
            qc, okc, _ = self._solve_rows(Ts[sl], psi[sl, None])
            q[sl], ok[sl] = qc[:, 0], okc[:, 0]
        ok &= self._passes(Ts, q)
        q[~ok] = np.nan
        return self._exact_batch(Ts, q, ok) if self._inexact else (q, ok)

    def _exact_batch(self, Ts: np.ndarray, q: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`solve_batch`'s q (N, 8, 7), ok (N, 8), every ok row made a solution (:meth:`_exact_rows`).

        A row that no polish makes one is marked not ok (NaN).
        """
        for i in np.flatnonzero(ok.any(axis=1)):
            b = np.flatnonzero(ok[i])
            q[i, b], kept = self._made_exact(Ts[i], q[i, b])
            ok[i, b[~kept]], q[i, b[~kept]] = False, np.nan
        return q, ok

    # -- the arm angle of a configuration -------------------------------------------
    def arm_angle(self, q) -> tuple[float, int]:
        """Return the arm angle and branch of configuration q.

        (ψ, b): the arm angle [rad] and branch of configuration q (7,), such that
        ``solve(fk(q), ψ)`` holds q on branch b (up to the limits' wrap).
        """
        q = self.arm.check_q(q)
        om = self.params.omega
        T = self._fk(q[None])[0]
        ps = self.form.setup(T[None])
        R03 = rotation(om[0], q[0]) @ rotation(om[1], q[1]) @ rotation(om[2], q[2])
        i4 = int(np.argmin(np.abs(_wrap_pi(ps.theta4[0] - q[3]))))
        A, B, C = ps.shoulder[0, i4]
        # R03 = A sin ψ + B cos ψ + C: project on A and B (A, B orthogonal, |A|² = |B|² = 2)
        psi = math.atan2(float((A * (R03 - C)).sum()), float((B * (R03 - C)).sum()))
        g2 = 1 if math.sin(q[1] - self.form.phi[0]) >= 0 else -1
        g6 = 1 if math.sin(q[5] - self.form.phi[1]) >= 0 else -1
        return psi, BRANCHES.index((g2, 1 if i4 == 0 else -1, g6))

    # -- the whole redundancy -------------------------------------------------------
    def branch_intervals(self, T) -> list[list[tuple[float, float]]]:
        """Return, per branch, the feasible ψ intervals under all seven limits.

        Per branch b (``BRANCHES[b]``), the feasible ψ intervals [(lo, hi), ...] under
        all seven limits (closed form, :mod:`planner.ik.srs.intervals`).
        """
        T = self._pose(T)
        if self._native is not None:
            per = self._native.branch_intervals(T)
            if per is None:
                self._refuse(T)
            return per
        return self._branch_intervals_py(T)

    def _branch_intervals_py(self, T: np.ndarray) -> list[list[tuple[float, float]]]:
        """:meth:`branch_intervals` in NumPy (the reference of the compiled path)."""
        ps = self.form.setup(T[None])
        if not ps.exists[0]:
            return [[] for _ in BRANCHES]
        pts, at, cells, _ = feasible_cells(self.form, ps, self.lower, self.upper)
        return assemble(pts, at, cells)

    def intervals(
        self, T, *, branch: int | None = None, collision=None, **options
    ) -> list[tuple[float, float]]:
        """Feasible arm angles [(lo, hi), ...] (rad, sorted, within [−π, π]) under all limits.

        ``branch`` = 0…7 gives that branch's intervals only; the default is their union
        (ψ with at least one solution). An empty list: unreachable within the limits.

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), only the
        parameters whose solution is also collision-free on the exact model (clearance ≥ its
        margin): :func:`planner.ik.collision_free.intervals` (``options`` go to it).
        """
        if collision is not None:
            from planner.ik.collision_free import intervals

            return intervals(self, T, collision, branch=branch, **options)
        per = self.branch_intervals(T)
        if branch is None:
            return self._marked(T, merge_intervals([iv for ivs in per for iv in ivs]))
        if isinstance(branch, bool) or not isinstance(branch, (int, np.integer)) or not 0 <= branch < 8:
            raise InvalidInput(f"branch must be an index 0..7 of SrsIK.branches (or None), got {branch!r}")
        return self._marked(T, list(per[int(branch)]))

    def _marked(self, T, ivs: list) -> list:
        """Return ivs, as :class:`~planner.ik.near.ApproximateIntervals` where they are not proved.

        On an arm SRS only to a misfit (the ideal arm's intervals), and where the pose is
        within FAMILY_GAP (1e-6) of aligned axes (1 − |U| at an extreme) or of the stretched or
        folded elbow (1 − |K/ρ4|): there a ψ can resolve a solution only to its rounding, and a
        configuration's own ψ fell outside its branch's intervals (4 of 360 held-out poses,
        all both aligned and stretched). ``source`` says which.
        """
        from planner.ik.near import ApproximateIntervals  # here: planner.ik.near imports this package

        T = self._pose(T)
        ps = self.form.setup(T[None])
        aligned = min(x[1] for x in search.extremes(ps.values[0])) <= search.FAMILY_GAP
        stretched = 1.0 - abs(float(ps.reach[0])) <= search.FAMILY_GAP
        if not (self._inexact or aligned or stretched):
            return ivs
        out = ApproximateIntervals(ivs)
        out.source = (
            f"ideal SRS arm (misfit {self.params.misfit:.1e})"
            if self._inexact
            else "closed form near a singular configuration (aligned axes or stretched elbow)"
        )
        return out

    def solve_all(self, T, *, per_interval: int = 9, collision=None) -> np.ndarray:
        """Feasible solutions spread over every interval of every branch: (m, 7).

        ``per_interval`` (1 … MAX_PER_INTERVAL = 10 000) evenly spaced ψ per interval and
        branch, both ends included. Raises :class:`Unreachable` when the pose has no solution
        within the limits.

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), the
        same over the collision-free intervals, every row checked on the exact model
        (:func:`planner.ik.collision_free.solve_all`).
        """
        count = check_count(per_interval, "per_interval", min=1, cap=MAX_PER_INTERVAL)
        if collision is not None:
            from planner.ik.collision_free import solve_all

            return solve_all(self, T, collision, per_interval=count)
        T = self._pose(T)
        per = self.branch_intervals(T)
        out, exact = [], []
        for b, ivs in enumerate(per):
            for lo, hi in ivs:
                psi = np.linspace(lo, hi, count) if hi > lo else np.array([lo])
                q, ok, strict = self._solve_rows(T[None], psi[None])
                out.append(q[0, ok[0, :, b], b])
                exact.append(strict[0, ok[0, :, b], b])
        if not out:
            raise self._unreachable(T)
        sols = np.concatenate(out)
        if not len(sols):
            raise SolverError(
                "solve_all: the feasible arm-angle intervals hold no solution at the sampled ψ "
                "(inconsistent intervals); please report this pose"
            )
        sols = self._repaired(T, sols, np.concatenate(exact), "solve_all", final=True)
        if not len(sols):
            raise SolverError(
                "solve_all: no sampled solution of the widened limits near the stretched elbow "
                "could be polished onto the pose within the limits; please report this pose"
            )
        return sols

    # -- choices in the redundancy ---------------------------------------------------
    def nearest(self, T, q_ref, *, weights=None, margin: float = 0.0, collision=None) -> np.ndarray:
        """Return the solution (7,) nearest to q_ref.

        The solution minimizes Σ_j w_j (θ_j − q_ref_j)² over every
        branch and feasible ψ interval (weights w ≥ 0, default 1).

        Method (:mod:`planner.ik.srs.search`): the distance on a grid of 65 ψ (refined
        where a triple's outer axes come close to aligned) inside the exact intervals, a
        safeguarded Newton iteration on d/dψ (analytic first and second derivatives) from
        every local minimum, bracketed by its neighbours, the interval ends, and where the
        axes align (θ2 or θ6 = 0) the nearest member of the family θ1 + θ3 (θ5 + θ7) fixed,
        in closed form; where they come within 1 − |cos θ2| ≤ 1e-6 of aligned, that member
        built in joint space and polished onto the pose on the arm's FK (:mod:`planner.ik.srs.family`).
        Near the stretched elbow with both triples aligned (the four odd axes on one line, the
        pose fixing only θ1 + θ3 + θ5 + θ7) also the members of that family nearest q_ref,
        settled on the FK; a candidate that fails its check even polished gives way to the
        next, and when none passes, to those members and the local solve from q_ref.
        The answer is a solution (SOLUTION_TOL = 1e-12 by Pinocchio FK, within the limits):
        where the search's answer misses that and Newton within the limits stalls, the
        nearest solution found from it, from q_ref, by the numeric IK or from the search's
        next candidates (:meth:`_exact`). Raises :class:`Unreachable` when the pose has no
        solution within the limits, :class:`SolverError` when no candidate passes its check
        or none is made a solution.

        ``margin`` [rad] ≥ 0 keeps every joint at least that far inside its limits: the same
        search on the arm with every range shrunk by ``margin`` at both ends (:meth:`_shrunk`);
        when no solution keeps that margin, the nearest within the full limits is returned.

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), the
        nearest solution that is also collision-free on the exact model
        (:func:`planner.ik.collision_free.nearest`): this one when it is free.
        """
        if collision is not None:
            from planner.ik.collision_free import nearest

            extra = {"margin": margin} if margin else {}
            return nearest(self, T, q_ref, collision, weights=weights, **extra)
        T = self._pose(T)
        ref = self.arm.check_q(q_ref, "q_ref")
        w = np.ones(7) if weights is None else as_vector(weights, 7, "weights")
        if np.any(w < 0):
            raise InvalidInput(f"weights must be ≥ 0, got {w.tolist()}")
        if type(margin) not in (int, float) or margin != 0:  # anything but a plain 0: checked
            try:
                return self._shrunk(margin).nearest(T, ref, weights=w)
            except Unreachable:
                pass  # no solution keeps the margin: the nearest within the full limits
        q, _, _ = self._nearest(T, ref, w)
        return self._to_solution(T, q, ref, w)

    def _shrunk(self, margin) -> SrsIK:
        """Return the solver of this arm with every joint range shrunk by ``margin`` rad at both ends.

        ``SrsIK(arm.with_limits(lower + m, upper − m))``, built once per margin: its answers
        are its own checked solutions, so they keep the margin.
        """
        m = check_margin(margin, self.lower, self.upper)
        if m not in self._inner:
            self._inner[m] = SrsIK(self.arm.with_limits(lower=self.lower + m, upper=self.upper - m))
        return self._inner[m]

    def _to_solution(self, T, q, ref, w) -> np.ndarray:
        """Return nearest's answer from the search's q (7,): a solution, within SOLUTION_TOL.

        q itself when it reproduces T to SOLUTION_TOL by Pinocchio FK (every answer of an exact
        SRS arm away from singular configurations, ~1e-15); else :meth:`_exact`. Raises
        :class:`SolverError` (as when no candidate of the search passes its check) when no
        solution is found from q, from q_ref or by the numeric IK: an answer above
        SOLUTION_TOL is never returned.
        """
        p = self._exact(T, q, ref, w)
        if p is None:
            err = float(self._polisher.pose_error(T, q)[0])
            raise SolverError(
                f"nearest: the closed form's answer reproduces the pose to {err:.2g} only, and no "
                f"solution within {SOLUTION_TOL:g} (m, rad) was found from it, from q_ref or by the "
                "numeric IK; please report this pose"
            )
        return p

    def _exact(self, T, q, ref, w) -> np.ndarray | None:
        """Return q, or the nearest solution found from it when q misses T by more than SOLUTION_TOL.

        The search's answers pass :meth:`_passes` (1e-9); some (a joint clipped onto its
        limit after the pose's widening, rows of a misfit arm's ideal closed form, the closed
        form's rounding near aligned axes) reproduce T only to 1e-12 … 1e-9 by Pinocchio FK
        (28 of 400 of test_ik_srs_rounded's near-singular draws). Such a q is not a solution:
        Newton within the limits (:meth:`Polisher.polish`) moves it by about its pose error over
        σ_min(J); where that stalls above SOLUTION_TOL (joints on their limits with the
        branch's own solution just outside them), the nearest of the solutions found from it
        and from q_ref (:func:`planner.ik.srs.exact.nearest_exact`). None when there is none.
        On NearIK's ideal arm (``band`` False) whose answers are seeds, q polished, else q.
        """
        if self._polisher.pose_error(T, q)[0] <= SOLUTION_TOL:
            return q
        p, _ = self._polisher.polish(T, q)
        if self._solves(T, p):
            return p
        if not self.band:
            return q
        return exact.nearest_exact(
            self._polisher,
            T,
            q,
            ref,
            w,
            rows=self._ranked_rows(T, ref, w),
            solves=lambda x: self._solves(T, x),
            tol=SOLUTION_TOL,
        )

    def _ranked_rows(self, T, ref, w) -> np.ndarray:
        """(k, 7): the NumPy search's in-limit candidates, nearest first, at most :data:`_CANDIDATES`."""
        ps = self.form.setup(T[None])
        if not ps.exists[0]:
            return np.zeros((0, 7))
        pts, at, cells, _ = feasible_cells(self.form, ps, self.lower, self.upper)
        per = assemble(pts, at, cells)
        found = search.nearest(self.form, ps, self.lower, self.upper, per, ref, w, ranked=True)
        return np.array([q for *_, q in found[:_CANDIDATES]]).reshape(-1, 7)

    def _nearest(self, T, ref, w, *, window=None):
        """(q, b, ψ) of :meth:`nearest`; ``window`` = (lo, hi) restricts ψ (and skips the descent).

        The closed form's answer, then on the arm's own forward kinematics: where the answer
        is within 1e-2 of a singular configuration, or always on an arm that is SRS only to
        a misfit (SrsParams.misfit > 1e-14), the descent along the solutions of
        :meth:`_refined`; on such an arm, where the pose comes within ~1e-3 rad of aligned
        axes (the closed form's ranking of candidates is then unreliable by the misfit over
        the distance to the singularity), the descent from each of the best distinct
        candidates, the nearest result kept (:meth:`_multistart`). Then, nearer ref when they
        pass, the candidates of the families, lines, bounds (near singular poses; the bounds
        also always on a misfit arm), corner and chains searches below.
        """
        try:
            first = self._closed_nearest(T, ref, w, window=window)
        except SolverError as failed:  # no candidate passes its check: the seeds of _rescued
            if window is not None:
                raise
            return self._rescued(T, ref, w, failed)
        if window is not None:
            return first
        found = self._descended(T, ref, w, first)
        if self._near[0] <= search.FAMILY_GAP:
            found = self._with_families(T, ref, w, found)
        if self._lines and self._near[0] <= search.REFINE_GAP:  # a triple within ~0.1 rad of aligned
            found = self._with_lines(T, ref, w, found)
        if min(self._near) <= search.FAMILY_GAP or self._inexact:
            found = self._with_bounds(T, ref, w, found)
        if self._near[1] <= search.FAMILY_GAP:
            if self._near[0] <= search.FAMILY_GAP:  # and a triple near aligned: the corner
                found = self._with_corner(T, ref, w, found)
            if self._chains:
                found = self._with_chains(T, ref, w, found)
        if not self.band:
            return found
        found = self._in_band(T, ref, w, found)
        if self._inexact or self._singularity(found[0]) < _SINGULAR_BAND:
            found = self._band_descent(T, ref, w, self._band_step(T, ref, w, found))
        if self._near[1] <= _BAND_GAP:
            found = self._band_search(T, ref, w, found)
        return found

    def _band_search(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, a solution descended from other starts in the band.

        Within the stretched elbow's band (1 − |K/ρ4| ≤ :data:`_BAND_GAP`) the solutions with
        ‖e‖ ≤ SOLUTION_TOL form a set wider than the exact one (:meth:`_in_band`), not connected
        along one curve: with joints on their limits the descents from ``found`` stop at a KKT
        point of their own piece (seen on iiwa 14 URDFs of 9, 10, 12 decimals and full precision,
        θ4 = ±1e-6, most joints on limits: 1.1e-5 … 0.14 rad farther than the descent from
        another start). The starts: ``found``; the :data:`_BAND_STARTS` nearest distinct rows in
        the limits of a scan of :data:`_BAND_SCAN` arm angles (every branch); each of those
        re-split along the elbow's pair (axes 3 and 5 coincide at the stretched elbow: only
        θ3 + σ θ5 is fixed, :meth:`_elbow_splits`); the local solve from ref (Levenberg–Marquardt
        within the limits, :meth:`Polisher.polish`) and, where that reaches 1e-9, the numeric IK
        from ref (solve_numeric, no restarts). Each start as it is, polished
        (:meth:`Polisher.polish`) and that descended by :meth:`Polisher.descend` (tol
        :data:`_BAND_TOL`), and with equal weights each of the three descended by the numeric
        IK (:meth:`planner.ik.numeric_lm.Search.nearest`, tol _BAND_TOL): the nearest that is a
        solution (:meth:`_solves`), then descended the same two ways within :data:`_BAND_EDGE`
        (0.9 SOLUTION_TOL: the band's nearest lies on its edge, and a descent within ½ SOLUTION_TOL
        stopped 3e-9 … 3e-8 rad short of the numeric IK's answers at 2.6e-13 … 5e-13), replaces
        ``found`` when nearer ref. Cost: nearest's median in the band 9 → 130-140 ms (300 poses,
        load ~1.5), only there (|θ4 − stretched| ≲ 4.5e-5 rad on the iiwa).
        """
        from planner.ik import numeric_lm
        from planner.ik.numeric import solve_numeric

        ps = self.form.setup(T[None])
        if not ps.exists[0]:
            return found
        psi = np.linspace(-math.pi, math.pi, _BAND_SCAN)
        Q = self.form.angles(ps, psi[None], lower=self.lower, upper=self.upper)[0].reshape(-1, 7)
        Q = Q[np.all((Q >= self.lower) & (Q <= self.upper), axis=1)]
        q0 = self._exact(T, found[0], ref, w)
        q0 = found[0] if q0 is None else q0
        seeds = [q0]
        for j in np.argsort((w * (Q - ref) ** 2).sum(-1)):
            if len(seeds) > _BAND_STARTS:
                break
            if all(float(np.abs(Q[j] - x).max()) > _BAND_APART for x in seeds):
                seeds.append(Q[j])
        seeds += [y for x in list(seeds) for y in self._elbow_splits(x, ref, w)]
        p, err = self._polisher.polish(T, np.clip(ref, self.lower, self.upper), patience=_REF_PATIENCE)
        if err <= _FK_TOL:  # the local solve from ref; and so the numeric IK's from ref (not its
            seeds.append(p)  # proof of an Unreachable, a branch-and-bound: p reaches T, it can only fail)
            try:
                seeds.append(
                    solve_numeric(
                        self.arm, T, ref, closed_form=False, tol=SOLUTION_TOL, restarts=0, certify=False
                    )
                )
            except PlannerError:
                pass
        uniform = bool(np.all(w == w[0]) and w[0] > 0.0)
        lm = numeric_lm.Search(numeric_lm.chain_of(self.arm), np.ascontiguousarray(T), numeric_lm.compiled())
        kept, best = None, float(w @ (q0 - ref) ** 2)
        if q0 is not found[0] and self._solves(T, q0):
            kept = q0

        def offer(tries, tol):
            """Keep the nearest solution among ``tries`` and (equal weights) their numeric descents."""
            nonlocal kept, best
            if uniform:
                tries += [lm.nearest(x.copy(), ref, tol=tol, max_iter=_BAND_ITERS) for x in tries]
            for x in tries:
                d = float(w @ (x - ref) ** 2)
                if d < best and self._solves(T, x):
                    kept, best = x, d

        for seed in seeds:
            p, _ = self._polisher.polish(T, seed)
            offer([seed, p, self._polisher.descend(T, p, ref, weights=w, tol=_BAND_TOL)], _BAND_TOL)
        # the last steps to the band's edge: the nearest start descended within _BAND_EDGE
        start = q0 if kept is None else kept
        offer([start, self._polisher.descend(T, start, ref, weights=w, tol=_BAND_EDGE)], _BAND_EDGE)
        return self._replacing(found, kept)

    def _elbow_splits(self, q, ref, w) -> list[np.ndarray]:
        """Return q (7,) re-split along the elbow's pair: θ3 + σ θ5 kept, the split moved.

        At the stretched elbow axes 3 and 5 coincide (σ = ±1 their relative sense, from the
        Jacobian's angular columns), s = θ3 + σ θ5: the splits with θ3 or θ5 on either bound
        and the weighted nearest to ref within both joints' limits
        (:func:`planner.ik.srs.search.family_member`, as for an aligned triple's family; where
        none is within them, the unconstrained one), θ5 = σ (s − θ3), each wrapped and clipped
        into the limits. Seeds, not solutions: 5 rows (7,).
        """
        J = self.arm.jacobian(np.clip(q, self.lower, self.upper))[3:]
        sense = float(np.sign(J[:, 2] @ J[:, 4])) or 1.0
        s = float(q[2] + sense * q[4])
        wf = np.maximum(w, _WEIGHT_FLOOR * max(float(w.max()), 1e-300))
        nearest = search.family_member(self.lower, self.upper, ref, wf, 2, 4, sense, s)
        if math.isnan(nearest):
            nearest = (wf[2] * ref[2] + wf[4] * (s - sense * ref[4])) / (wf[2] + wf[4])
        x3 = [self.lower[2], self.upper[2], nearest]
        x3 += [s - sense * b for b in (self.lower[4], self.upper[4])]
        out = []
        for a in x3:
            y = np.array(q, dtype=float)
            y[2] = family._into(float(a), self.lower[2], self.upper[2])
            y[4] = family._into(sense * (s - y[2]), self.lower[4], self.upper[4])
            out.append(y)
        return out

    def _in_band(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, the nearest solution of the elbow's band.

        A solution of T is any q within the limits whose pose error is ≤ :data:`SOLUTION_TOL`
        (1e-12), not only the exact set e = 0. Near the stretched (folded) elbow that set is
        wide: |W − S| = l_u + l_f − c θ4² (c ≈ 0.1 m on the iiwa 14) fixes θ4 only to
        θ4² ∈ θ4*² ± tol / c (θ4* the exact one: θ4 ∈ [0, 3.3e-6] when θ4* ≲ 1e-6), and the
        elbow's circle, and θ3 and θ5 with it, turns by O(1) across that band, while the
        in-limit arc of each circle depends on its radius ~θ4: with joints on their limits
        the exact solutions' nearest was seen 0.11 rad farther from ref than a point of the
        band (test_numeric_in_the_elbow_band). A pose T_δ, T with its wrist moved by δ along
        S → W (|W − S| changed by δ, the rotation kept), has the exact solutions of θ4² =
        θ4*² − δ / c, each a solution of T to |δ| (its position off by δ, its rotation exact).
        Where 1 − |K/ρ4| ≤ :data:`_BAND_GAP`, the closed form's nearest of T_δ for each δ of
        :data:`_BAND_SHIFTS` × :data:`_BAND_TOL` (polished onto T_δ when it misses it by
        more than 1e-13), when it passes :meth:`_passes` for T (SOLUTION_TOL, within the
        limits), replaces ``found`` when nearer ref in the weighted norm.
        """
        if not self._near[1] <= _BAND_GAP:
            return found
        best = float(w @ (found[0] - ref) ** 2)
        G = T @ self.form.Minv
        w_s = G[:3, :3] @ self.form.W0 + G[:3, 3] - self.form.S  # W − S [m]
        u = w_s / np.linalg.norm(w_s)
        kept, near = None, self._near
        for delta in _BAND_SHIFTS * _BAND_TOL:
            shifted = T.copy()
            shifted[:3, 3] += delta * u
            try:
                p = self._closed_nearest(shifted, ref, w)[0]
            except PlannerError:  # T_δ beyond reach, or no candidate of it passes
                continue
            if not self._polisher.pose_error(shifted, p)[0] <= _DESCENT_TOL:
                p, _ = self._polisher.polish(shifted, p)
            d = float(w @ (p - ref) ** 2)
            if d < best and self._solves(T, p):
                kept, best = p, d
        self._near = near  # T's, not the last T_δ's
        return self._replacing(found, kept)

    def _solves(self, T, p) -> bool:
        """Whether p (7,) is a solution of T: within the limits, Pinocchio FK within SOLUTION_TOL.

        (Which implies :meth:`_passes`, whose FK agrees with Pinocchio's to ~1e-15.)
        """
        if not bool(np.all((p >= self.lower) & (p <= self.upper))):
            return False
        return bool(self._polisher.pose_error(T, p)[0] <= SOLUTION_TOL)

    def _band_step(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, its step to the band's nearest point (first order).

        Near a singular configuration J (6, 7) has a small singular value σ (aligned axes at
        |sin θ2| = ε: σ ~ ε times the lever; the stretched elbow: σ ~ θ4), and the solutions
        within SOLUTION_TOL reach ~tol / σ along its direction. To first order, e(q + δ) =
        e(q) − J δ, the band's nearest point to ref is q + δ with δ = argmin Σ w_j (q_j + δ_j −
        r_j)² s.t. ‖J δ‖ ≤ τ: with A = J W^{−½} = U S Vᵀ (V (7, 7), S padded with the null
        direction's 0) and c = Vᵀ W^{½} (q − r), W^{½} δ = −V (c_i / (1 + μ s_i²)), μ ≥ 0 the
        root of ‖J δ(μ)‖ = τ (monotone: bisection on log μ). τ = ¼ SOLUTION_TOL − ‖e(q)‖,
        quartered up to three times until q + δ, clipped into the limits, is a solution
        (:meth:`_solves`) nearer ref. Weights below 1e-9 of the largest are raised to it.
        """
        q = found[0]
        err0 = float(self._polisher.pose_error(T, q)[0])
        tau = 0.25 * SOLUTION_TOL - err0
        if not tau > 0.0:
            return found
        wf = np.maximum(w, _WEIGHT_FLOOR * max(float(w.max()), 1e-300))
        half = np.sqrt(wf)
        J = self.arm.jacobian(q)  # of e = (Δp, log₃(R* Rᵀ)): ∂e/∂q = −J
        _, sv, Vt = np.linalg.svd(J / half, full_matrices=True)
        s = np.zeros(7)
        s[: sv.size] = sv
        c = Vt @ (half * (q - ref))
        best = float(w @ (q - ref) ** 2)

        def excess(log_mu: float, tau: float) -> float:  # ‖J δ(μ)‖² − τ², decreasing in μ
            return float(np.sum((s * c / (1.0 + math.exp(log_mu) * s * s)) ** 2)) - tau * tau

        for _ in range(4):
            lo, hi = -60.0, 120.0  # log μ
            if excess(hi, tau) > 0.0:
                return found
            if excess(lo, tau) <= 0.0:
                hi = lo
            for _ in range(80 if hi > lo else 0):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if excess(mid, tau) > 0.0 else (lo, mid)
            mu = math.exp(hi)
            p = np.clip(q - (Vt.T @ (c / (1.0 + mu * s * s))) / half, self.lower, self.upper)
            if float(w @ (p - ref) ** 2) < best and self._solves(T, p):
                return self._replacing(found, p)
            tau *= 0.25
        return found

    def _band_descent(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, its descent along the band's solutions.

        :meth:`Polisher.descend` from ``found`` along the solutions with ‖e‖ ≤ :data:`_BAND_TOL`
        (½ SOLUTION_TOL, the tolerance solve_numeric's own descent keeps at tol = SOLUTION_TOL),
        kept when it is a solution (:meth:`_solves`) nearer ref. The wrist shifts of
        :meth:`_in_band` move along S → W only and the first-order step of :meth:`_band_step`
        stops at ¼ SOLUTION_TOL: the band's nearest point lies farther along (seen: 5.1e-9 rad
        nearer, θ4 = −1e-6 with θ1, θ3, θ5, θ7 on their lower limits, test_ik_srs_rounded).
        Where the pose is near an aligned triple and the stretched elbow at once (both of
        SrsIK._near ≤ FAMILY_GAP: three odd axes near one line, a singular root) the damped
        restoration of that descent can stall; there it is continued with the undamped one
        (``singular=True``; seen: 1.3e-3 rad nearer, θ4 = 1.7e-11, θ6 = 3e-9, θ1 on its
        limit, joint origins moved by ≤ 5e-10 m). The nearest that is a solution is kept. It
        starts from ``found`` as nearest would answer it (:meth:`_exact`: polished when it
        misses T by more than SOLUTION_TOL), and compares with that: an answer at 9.8e-10 of
        pose error, polished, was 2.1e-9 farther than the descent from it (9-decimal URDF,
        θ4 = −5.8e-10, θ6 = 3.3e-10).
        """
        q = self._exact(T, found[0], ref, w)
        q = found[0] if q is None else q
        p = self._polisher.descend(T, q, ref, weights=w, tol=_BAND_TOL)
        tries = [p]
        if max(self._near) <= search.FAMILY_GAP:
            tries.append(self._polisher.descend(T, p, ref, weights=w, tol=_BAND_TOL, singular=True))
        kept, best = (None if q is found[0] else q), float(w @ (q - ref) ** 2)
        for x in tries:
            d = float(w @ (x - ref) ** 2)
            if d < best and self._solves(T, x):
                kept, best = x, d
        return self._replacing(found, kept)

    def _with_corner(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, the nearest of the corner search.

        Near the stretched elbow the arm angle ψ resolves the outer angles poorly where a
        triple is near aligned; :func:`planner.ik.srs.corner.nearest` searches the same
        solutions by the shoulder sum s = θ1 + σ θ3 instead (exact rows, every elbow angle
        the pose allows: θ4 ± τ), per aligned (θ2, θ6) pair of the chains, plus a coarse scan
        (:func:`planner.ik.srs.corner.sampled`) at θ4 = stretched ± band · 10^-k
        (k < :data:`_ELBOW_SAMPLES`), the nearest rows of all zoomed over (θ4, s). A triple
        aligned only to the misfit of a rounded arm (|ε| above FREE_EPS) also gives its free
        pair's member nearest ref (``seed_eps`` = SEED_EPS), a solution to 2|ε| only. Rows are
        checked by :meth:`_passes`; the nearest :data:`_CORNER_SETTLED` that fail it are settled
        on the FK (:meth:`_settled`); the nearest that passes replaces ``found`` when nearer in
        the weighted norm (``found`` None: any that passes).
        """
        ps = self.form.setup(T[None])
        if not ps.exists[0]:
            return found
        best = math.inf if found is None else float(w @ (found[0] - ref) ** 2)
        band = TAU_MARGIN * float(ps.tau[0])
        rows = []
        # the elbow angles: the closed form's, and unsnapped (1 − |K/ρ4| ≤ 1e-14 is taken as
        # stretched there; the pose still tells the elbow's bend apart from 0 above rounding)
        half = math.acos(min(max(float(ps.reach[0]), -1.0), 1.0))
        delta = self.form._delta4
        elbows = {float(_wrap_pi(x)) for x in (*ps.theta4[0].tolist(), delta + half, delta - half)}
        # and across the band around the stretched elbow, log-spaced (a coarse scan, zoomed by
        # refine): a joint on its limit can make the near solutions exist only at some θ4
        # other than the closed form's within it
        stretched = float(_wrap_pi(delta + math.pi))
        band_elbows = [
            stretched + g * band * _ELBOW_DECADE**k for g in (-1.0, 1.0) for k in range(_ELBOW_SAMPLES)
        ]
        # a triple aligned only to a rounded arm's misfit (|ε| > FREE_EPS): its free rows as seeds
        eps = corner.SEED_EPS
        for mu in self._corner_mus:
            form = corner.Corner(self.form, mu)
            zeros: list = []
            for theta4 in sorted(elbows):
                rows += corner.nearest(
                    form,
                    T,
                    theta4,
                    self.lower,
                    self.upper,
                    ref,
                    w,
                    tol=LIMIT_TOL,
                    band=band,
                    zeros=zeros,
                    seed_eps=eps,
                )
            rows += list(
                corner.sampled(
                    form, T, band_elbows, self.lower, self.upper, ref, w, tol=LIMIT_TOL, seed_eps=eps
                )
            )
            done = sorted(elbows)
            for theta4 in zeros:  # the elbow angles where a triple aligns exactly: scanned too
                if min(abs(theta4 - x) for x in done) > 1e-3 * abs(theta4) + 1e-15:
                    done.append(theta4)
                    rows += corner.nearest(
                        form, T, theta4, self.lower, self.upper, ref, w, tol=LIMIT_TOL, band=0.0, seed_eps=eps
                    )
            if rows:
                R = np.array(rows)
                near = R[np.argsort((w * (R - ref) ** 2).sum(-1))[:_CORNER_ZOOMED]]
                rows += corner.refine(
                    form, T, near, self.lower, self.upper, ref, w, tol=LIMIT_TOL, band=band, seed_eps=eps
                )
        if not rows:
            return found
        Q = np.array(rows)
        d = (w * (Q - ref) ** 2).sum(-1)
        passes = self._passes(T[None], Q[None])[0]
        kept = None
        for j in np.argsort(np.where(passes, np.inf, d))[:_CORNER_SETTLED]:  # the seeds (free rows)
            if passes[j] or not d[j] < best:
                break
            p = self._settled(T, Q[j], ref, w)
            if p is not None and float(w @ (p - ref) ** 2) < best:
                kept, best = p, float(w @ (p - ref) ** 2)
        d[~passes] = np.inf
        k = int(np.argmin(d))
        if d[k] < best:
            kept = Q[k]
        return self._replacing(found, kept)

    def _replacing(self, found, kept):
        """(q, b, ψ) of ``kept`` (7,), with its branch and arm angle; ``found`` where kept is None."""
        if kept is None:
            return found
        psi, b = self.arm_angle(kept)
        return kept, b, psi

    def _with_lines(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, a solution settled from a line family's member.

        For every line of :func:`planner.ik.srs.lines.lines` (three or four odd axes on one
        line) whose family the pose is near (:func:`planner.ik.srs.lines.near`), the seeds of
        :func:`planner.ik.srs.lines.seeds` from the closed form's rows at :data:`_LINE_SAMPLES`
        arm angles over the circle (every branch) and ``found``; the nearest
        :data:`_LINE_SETTLED` seeds nearer ref than ``found`` are settled on the arm's FK
        (:meth:`_settled`), the nearest that passes replacing ``found``.
        """
        near = lines.near(self._lines, self.form, T)
        if not near:
            return found
        ps = self.form.setup(T[None])
        if not ps.exists[0]:
            return found
        psi = -math.pi + (2.0 * math.pi / _LINE_SAMPLES) * np.arange(_LINE_SAMPLES)
        rows = self.form.angles(ps, psi[None], lower=self.lower, upper=self.upper)[0].reshape(-1, 7)
        rows = np.concatenate([rows, found[0][None]])
        made = [lines.seeds(line, rows, self.lower, self.upper, ref, w) for line in near]
        S = np.concatenate([m[0] for m in made])
        H = np.concatenate([m[1] for m in made])
        return self._held_nearest(T, ref, w, found, S, H, _LINE_SETTLED)

    def _with_bounds(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, a candidate finished with its joints on their bounds.

        Near a singular configuration the closed form's rows are within the limits only to
        the pose's widening (τ near the stretched elbow): a row a joint of which is beyond its
        bound by that much misses the pose once clipped, and the Newton polish within the box
        stalls there. Where the solutions meet a bound (a corner of the box: one or more
        joints on their limits) the limit itself is the candidate: the joints on or beyond
        their bounds held there, the others solved by :meth:`Polisher.finish` (Gauss–Newton),
        the result settled by :meth:`_settled` (which keeps it only when it passes). The
        candidates: the rows at the ends of the feasible arm-angle intervals (where a joint
        meets its bound), nearer ref than ``found``, nearest first, at most
        :data:`_BOUND_SEEDS` of them. On an arm that is SRS only to a misfit this runs at every
        pose: the ideal arm's rows at a corner of two limits can lie beyond both (seen: 8.6e-10
        at q's arm angle, 5.4e-8 at the interval's end, misfit 1.3e-10), leaving the search no
        candidate near it.
        """
        ps = self.form.setup(T[None])
        if not ps.exists[0]:
            return found
        ends = [(b, x) for b, ivs in enumerate(self.branch_intervals(T)) for iv in ivs for x in iv]
        if not ends:
            return found
        at = self.form.angles(ps, np.array([[x for _, x in ends]]), lower=self.lower, upper=self.upper)[0]
        Q = at[np.arange(len(ends)), [b for b, _ in ends]]
        H = (Q <= self.lower) | (Q >= self.upper)
        use = H.any(axis=1) & np.isfinite(Q).all(axis=1)
        return self._held_nearest(T, ref, w, found, Q[use], H[use], _BOUND_SEEDS)

    def _held_nearest(self, T, ref, w, found, S, H, most: int):
        """(q, b, ψ): ``found`` or, when nearer ref, the nearest of the seeds S (M, 7) settled.

        The seeds nearer ref than ``found`` in the weighted norm, nearest first, at most
        ``most`` of them: each with its joints H (M, 7) bool held (a bound, an aligned middle
        angle) solved by :meth:`Polisher.finish` first, then :meth:`_settled`; the nearest
        that passes replaces ``found``.
        """
        best = float(w @ (found[0] - ref) ** 2)
        kept = None
        d = (w * (S - ref) ** 2).sum(-1)
        for j in np.argsort(d)[:most]:
            if not d[j] < best:
                break
            seed = S[j]
            if H[j].any():
                seed, _ = self._polisher.finish(T, seed, held=H[j])
            p = self._settled(T, seed, ref, w)
            if p is not None and float(w @ (p - ref) ** 2) < best:
                kept, best = p, float(w @ (p - ref) ** 2)
        return self._replacing(found, kept)

    def _settled(self, T, seed, ref, w) -> np.ndarray | None:
        """Return ``seed`` polished onto T (Newton, else Gauss–Newton) and descended toward ref, or None.

        :meth:`Polisher.polish`, and where it stalls above 1e-12 (at a singular root)
        :meth:`Polisher.finish`; then :meth:`Polisher.descend` along the solutions no less
        exact; None unless the result passes :meth:`_passes`.
        """
        p, err = self._polisher.polish(T, seed)
        if not err <= _FAMILY_TOL:
            p, err = self._polisher.finish(T, p)
        if not err <= _FAMILY_TOL:
            p, err = self._polisher.polish(T, seed, patience=_SETTLE_PATIENCE)
        if not err <= _FAMILY_TOL:
            return None
        d = self._polisher.descend(T, p, ref, weights=w, tol=max(_DESCENT_TOL, 1.001 * err))
        p = d if self._passes(T[None], d[None, None])[0, 0] else p
        return p if self._passes(T[None], p[None, None])[0, 0] else None

    def _with_chains(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, a solution settled from a chain family's member.

        Near the stretched elbow with both triples aligned the pose fixes only the sum of the
        odd angles (:func:`planner.ik.srs.family.chain_members`): the ψ parameterization
        resolves that family to its rounding only. Each member nearest ref is settled on the
        arm's FK (:meth:`_settled`); the nearest one that passes replaces ``found`` when nearer
        in the weighted norm (``found`` None: any that passes). Where some member is near the
        pose, ref itself (clipped into the limits) is settled likewise, as one more seed. Each
        member is also settled after Gauss–Newton with θ2 and θ6 held aligned (θ4 free): where
        both pairs are exactly aligned but θ4 is off stretched (−1e-8) the pose is on the pair
        families, not the chain's, and the member, left at ~1e-9 by Newton, reaches them so.
        """
        best = math.inf if found is None else float(w @ (found[0] - ref) ** 2)
        kept = None
        seeds = [family.chain_members(chain, T, self.lower, self.upper, ref, w) for chain in self._chains]
        if any(len(s) for s in seeds):  # the pose is near a chain family: also the local solve from ref
            seeds.append(np.clip(ref, self.lower, self.upper)[None])
        for members in seeds:
            for seed in members:
                tries = [seed]
                held = self._aligned_middles(seed)
                if held.any():  # and with θ2, θ6 held aligned: the pair families off the chain's θ4
                    tries.append(self._polisher.finish(T, seed, held=held)[0])
                for x in tries:
                    p = self._settled(T, x, ref, w)
                    if p is not None and float(w @ (p - ref) ** 2) < best:
                        kept, best = p, float(w @ (p - ref) ** 2)
        return self._replacing(found, kept)

    def _rescued(self, T, ref, w, failed: SolverError):
        """(q, b, ψ) when every closed-form candidate failed its check; else raise ``failed``.

        The nearest of: the chain families' members (:meth:`_with_chains`) and the numeric
        solve from ref (:meth:`_settled` of ref clipped into the limits). Where the pose is
        exactly singular the closed form's candidates may miss it by more than 1e-9 (e.g.
        θ2, θ6 = 0 with the elbow stretched to 1e-7); an answer found here passes the same check.
        """
        found = None
        if self._chains:
            if self._near[0] <= search.FAMILY_GAP:  # a triple near aligned too: the corner search
                found = self._with_corner(T, ref, w, None)
            found = self._with_chains(T, ref, w, found)
        p = self._settled(T, np.clip(ref, self.lower, self.upper), ref, w)
        if p is not None and (found is None or float(w @ (p - ref) ** 2) < float(w @ (found[0] - ref) ** 2)):
            psi, b = self.arm_angle(p)
            found = (p, b, psi)
        if found is None:
            raise failed
        return found

    def _descended(self, T, ref, w, first):
        """(q, b, ψ): the closed form's answer ``first`` descended on the FK as :meth:`_nearest` says."""
        q, b, psi = first
        if self._inexact:
            if self._near[0] <= search.FAMILY_GAP:
                return self._multistart(T, ref, w, first)
        elif self._singularity(q) >= _SINGULAR_BAND:
            return first
        p = self._refined(T, q, ref, w)
        if p is None:
            return first
        if float(np.abs(p - q).max()) > _MOVED:
            psi, b = self.arm_angle(p)
        return p, b, psi

    def _with_families(self, T, ref, w, found):
        """(q, b, ψ): ``found`` or, when nearer ref, a solution polished from an aligned family's member.

        The seeds of :func:`planner.ik.srs.family.members` (the member nearest ref of every
        family θ_i + σ θ_k = s the pose comes within FAMILY_GAP of) are each polished by
        Newton on the arm's own FK (:meth:`Polisher.polish`), where that stalls finished by
        Gauss–Newton (:meth:`Polisher.finish`), and where that stalls too (a near family, ε =
        |sin(θ_mid − φ)| ~1e-7: the solutions sweep it over ~ε of arm angle) and the seed is
        nearer ref than ``found``, finished with the aligned middle angles held at the seed's,
        then freed; each kept only when ‖e‖ ≤ 1e-12
        and :meth:`_passes` holds (within the limits, the pose reproduced); the nearest kept
        one, descended by :meth:`_refined`, replaces ``found`` when nearer in the weighted norm.
        Seeds farther from ref than ``found`` by more than :data:`_SEED_REACH` are not polished.
        """
        q, b, psi = found
        best = float(w @ (q - ref) ** 2)
        seeds = family.members(self.form, self.form.setup(T[None]), self.lower, self.upper, ref, w)
        # a seed is O(|sin θ_mid|) ≤ ~1e-3 rad from the solution it polishes onto: one farther
        # from ref than the answer by more than _SEED_REACH is not polished
        reach = (math.sqrt(best) + _SEED_REACH) ** 2
        d_seed = (w * (seeds - ref) ** 2).sum(-1)
        polished = []
        for seed, d_j in zip(seeds[d_seed < reach], d_seed[d_seed < reach], strict=True):
            p, err = self._polisher.polish(T, seed)
            if not err <= _FAMILY_TOL:  # stalled at a singular root (three axes on a line)
                p, err = self._polisher.finish(T, p)
            if not err <= _FAMILY_TOL and d_j < best:  # stalled on the near family: held, then freed
                p, err = self._polisher.finish(T, seed, held=self._aligned_middles(seed))
                p, err = self._polisher.finish(T, p)
            if err <= _FAMILY_TOL:
                polished.append(p)
        if not polished:
            return found
        P = np.array(polished)
        d = (w * (P - ref) ** 2).sum(-1)
        d[~self._passes(T[None], P[None])[0]] = np.inf
        if not d.min() < best:
            return found
        q = P[int(np.argmin(d))]
        p = self._refined(T, q, ref, w)
        q = q if p is None else p
        psi, b = self.arm_angle(q)
        return q, b, psi

    def _aligned_middles(self, q: np.ndarray) -> np.ndarray:
        """Return (7,) bool: θ2 and/or θ6 where q's triple is aligned to |sin(θ_mid − φ)| ≤ ALIGNED_SIN."""
        held = np.zeros(7, dtype=bool)
        for t, j in enumerate((1, 5)):
            held[j] = abs(math.sin(q[j] - self.form.phi[t])) <= family.ALIGNED_SIN
        return held

    def _refined(self, T, q, ref, w) -> np.ndarray | None:
        """Return q polished and descended toward ref on the arm's FK, or None when that is no nearer.

        Newton within the limits (:meth:`Polisher.polish`), then the descent along the
        solutions no less exact than that (:meth:`Polisher.descend`; within the limits a
        misfit arm's answer near a singularity may not polish below 1e-13); the result must
        pass :meth:`_passes` and be nearer ref in the weighted norm than q.
        """
        p, err = self._polisher.polish(T, q)
        p = self._polisher.descend(T, p, ref, weights=w, tol=max(_DESCENT_TOL, 1.001 * err))
        if not float(w @ (p - ref) ** 2) < float(w @ (q - ref) ** 2):
            return None
        if not self._passes(T[None], p[None, None])[0, 0]:
            return None
        return p

    def _multistart(self, T, ref, w, first):
        """(q, b, ψ): the nearest of the descents from the best distinct candidates of the search.

        At most :data:`_STARTS` candidates of the NumPy search (ranked by distance, one per
        branch and arm angle to 1e-6 rad), each refined by :meth:`_refined`, and the local
        numeric solve from ref (Newton within the limits, then the descent); ``first`` is the
        closed form's answer (kept when nothing nearer passes).
        """
        best_q, best_b, best_psi = first
        p = self._refined(T, best_q, ref, w)
        if p is not None:
            best_q = p
        best = float(w @ (best_q - ref) ** 2)
        ps = self.form.setup(T[None])
        pts, at, cells, _ = feasible_cells(self.form, ps, self.lower, self.upper)
        per = assemble(pts, at, cells)
        tried: set = set()
        moved = False
        # and the local numeric solve from ref itself (Levenberg–Marquardt within the limits)
        p, err = self._polisher.polish(T, np.clip(ref, self.lower, self.upper), patience=_REF_PATIENCE)
        if err <= _FK_TOL:
            p = self._polisher.descend(T, p, ref, weights=w, tol=max(_DESCENT_TOL, 1.001 * err))
            if self._passes(T[None], p[None, None])[0, 0] and float(w @ (p - ref) ** 2) < best:
                best_q, best, moved = p, float(w @ (p - ref) ** 2), True
        for _value, b, psi, q in search.nearest(
            self.form, ps, self.lower, self.upper, per, ref, w, ranked=True
        ):
            key = (b, round(psi, 6))
            if key in tried:
                continue
            tried.add(key)
            if len(tried) > _STARTS:
                break
            p = self._refined(T, np.clip(q, self.lower, self.upper), ref, w)
            if p is not None and float(w @ (p - ref) ** 2) < best:
                best_q, best, moved = p, float(w @ (p - ref) ** 2), True
        if moved or float(np.abs(best_q - first[0]).max()) > _MOVED:
            best_psi, best_b = self.arm_angle(best_q)
        return best_q, best_b, best_psi

    def _singularity(self, q: np.ndarray) -> float:
        """min(|sin(θ2 − φ_s)|, |sin(θ6 − φ_w)|, |sin(θ4 − δ4)|): 0 at a singular configuration.

        θ2 − φ_s = 0 or π aligns axes 1 and 3, θ6 − φ_w axes 5 and 7, θ4 − δ4 = 0 or π
        stretches or folds the elbow.
        """
        phi = self.form.phi
        return min(
            abs(math.sin(q[1] - phi[0])),
            abs(math.sin(q[5] - phi[1])),
            abs(math.sin(q[3] - self.form._delta4)),
        )

    def _closed_nearest(self, T, ref, w, *, window=None):
        """(q, b, ψ) of the closed form's search (before the descent of :meth:`_nearest`).

        Sets ``self._near`` = (least aligned gap 1 − |U| of the pose's extremes, 1 − |K/ρ4|).
        """
        if self._native is not None:
            code, q, b, psi = self._native.nearest(T, ref, w, window)
            self._near = self._native.near_singular
            if code == 1:
                return q, b, psi
            if code == -2:  # the clipped answer misses the pose: polished, else the next candidate
                fixed = self._repaired(T, q[None], np.zeros(1, dtype=bool), "nearest")
                if len(fixed):
                    return fixed[0], b, psi
                return self._nearest_py(T, ref, w, window=window)
            if code == 0:
                raise self._unreachable(T)
            if code == -3:
                raise SolverError(_NO_CANDIDATE)
            self._refuse(T)  # code -1
        return self._nearest_py(T, ref, w, window=window)

    def _nearest_py(self, T, ref, w, *, window=None):
        """:meth:`_closed_nearest` in NumPy (the reference of the compiled path)."""
        ps = self.form.setup(T[None])
        if not ps.exists[0]:
            raise self._unreachable(T)
        self._near = (
            min(x[1] for x in search.extremes(ps.values[0])),
            1.0 - abs(float(ps.reach[0])),
        )
        pts, at, cells, _ = feasible_cells(self.form, ps, self.lower, self.upper)
        per = assemble(pts, at, cells)
        if window is not None:
            lo_w, hi_w = window
            per = [[(max(a, lo_w), min(b, hi_w)) for a, b in ivs if a <= hi_w and b >= lo_w] for ivs in per]
        if not any(per):
            raise self._unreachable(T)
        found = search.nearest(self.form, ps, self.lower, self.upper, per, ref, w, window=window, ranked=True)
        failed = None
        for _value, b, psi, q in found[:_CANDIDATES]:
            # a candidate that fails its check even polished: the next one (the first strictly
            # in-limit failure is raised when none passes: the caller's _rescued tries more)
            strict = bool(np.all((q >= self.lower - LIMIT_TOL) & (q <= self.upper + LIMIT_TOL)))
            try:
                fixed = self._repaired(
                    T, np.clip(q, self.lower, self.upper)[None], np.array([strict]), "nearest"
                )
            except SolverError as err:
                failed = failed or err
                continue
            if len(fixed):
                return fixed[0], int(b), float(psi)
        raise failed or SolverError(_NO_CANDIDATE)

    def follow(self, Ts, *, q0=None, dt: float = 0.01, collision=None) -> Trajectory:
        """Joint trajectory (N, 7) following hand poses Ts (N, 4, 4), exact at every sample.

        Sample i is at t = i·dt [s], dt within [MIN_DT, MAX_DT] = [1e-6, 10].

        Sample 0 is the solution nearest to q0 (default: mid-range). Sample i is the
        solution nearest to sample i − 1; when it moves the joints by more than
        r = 5 δ + 0.01 rad (δ the least first-order joint step of the pose step, as in
        :mod:`planner.ik.tracking`), the pose segment is tracked in halved sub-steps (pose
        linear in position, geodesic in rotation); a sub-step of 2⁻¹² of the sample step
        that still moves by more than r is a jump, recorded in ``info["jumps"]``
        (index, joint step [rad]). ``extras["psi"]`` and ``extras["branch"]`` (N, 1) give
        every sample's arm angle and branch. Raises :class:`Unreachable` (with ``index``).

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), every
        sample that collides becomes the free solution nearest to the previous one and the path
        is followed again from there (:func:`planner.ik.collision_free.follow`).
        """
        if collision is not None:
            from planner.ik.collision_free import follow as free_follow

            return free_follow(self, Ts, collision, q0=q0, dt=dt)
        from planner.ik.tracking import _exp_rotation, _log_rotation, _own_step

        Ts = as_matrix(Ts, (-1, 4, 4), "Ts", bound=MAX_MAGNITUDE)
        if Ts.shape[0] < 1:
            raise InvalidInput("Ts must hold at least one pose, shape (N, 4, 4) with N ≥ 1")
        dt = check_positive(dt, "dt [s]", min=MIN_DT, max=MAX_DT)
        bad = _not_rigid(Ts)
        if bad.any():
            raise InvalidInput(f"Ts[{int(np.flatnonzero(bad)[0])}] is not a rigid transform")
        poses = [np.array(Ts[i], dtype=np.float64) for i in range(Ts.shape[0])]
        ones = np.ones(7)
        ref = 0.5 * (self.lower + self.upper) if q0 is None else self.arm.check_q(q0, "q0")
        n = len(poses)
        q = np.empty((n, 7))
        psi = np.empty((n, 1))
        branch = np.empty((n, 1))
        jumps = []

        def reach(T, q_near, i):
            try:
                x, b, t = self._nearest(T, q_near, ones)
            except Unreachable as err:
                raise Unreachable(f"hand pose {i} of the trajectory: {err}", index=i) from None
            q_x = self._to_solution(T, x, q_near, ones)  # a solution, as nearest answers
            return (x, b, t) if q_x is x else self._replacing((x, b, t), q_x)

        q[0], b0, t0 = reach(poses[0], ref, 0)
        psi[0], branch[0] = t0, b0
        for i in range(1, n):
            Ta, Tb = poses[i - 1], poses[i]
            rv = _log_rotation(Tb[:3, :3] @ Ta[:3, :3].T)
            u, h, q_c, T_c = 0.0, 1.0, q[i - 1], Ta
            jumped = None
            while u < 1.0:
                h = min(h, 1.0 - u)
                if u + h >= 1.0:
                    T_n = Tb
                else:
                    T_n = np.eye(4)
                    T_n[:3, :3] = _exp_rotation((u + h) * rv) @ Ta[:3, :3]
                    T_n[:3, 3] = Ta[:3, 3] + (u + h) * (Tb[:3, 3] - Ta[:3, 3])
                q_n, b_n, t_n = reach(T_n, q_c, i)
                step = float(np.linalg.norm(q_n - q_c))
                if step > _STEP_FLOOR and step > _STEP_FACTOR * _own_step(self, q_c, T_c, T_n) + _STEP_FLOOR:
                    if h > _MIN_FRACTION:
                        h *= 0.5
                        continue
                    jumped = step
                q_c, T_c, u = q_n, T_n, u + h
                h *= 2.0
            q[i], psi[i], branch[i] = q_c, t_n, b_n
            if jumped is not None:
                jumps.append({"index": i, "step": jumped, "reason": "no solution near the previous sample"})
        ok = self._passes(np.array(poses), q[:, None])[:, 0]
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise SolverError(
                f"follow: sample {i}, q = {np.round(q[i], 12).tolist()}, fails its check (forward "
                "kinematics or limits); it is not returned. Please report these poses (a bug of the IK)"
            )
        info = {"method": "SrsIK.follow", "jumps": jumps}
        extras = {"psi": psi, "branch": branch}
        return Trajectory(np.arange(n) * float(dt), q, arm=self.arm, info=info, extras=extras)

    # -- verification ---------------------------------------------------------------
    def _fk(self, Q: np.ndarray) -> np.ndarray:
        """Return the tip poses (M, 4, 4) of Q (M, 7).

        The product of the model's joint placements and
        axis rotations (NaN rows give NaN).
        """
        M = Q.shape[0]
        R = np.broadcast_to(np.eye(3), (M, 3, 3))
        t = np.zeros((M, 3))
        axes = self.params.axes
        for j in range(7):
            t = t + R @ self._place_t[j]
            R = R @ self._place_R[j] @ rotation(axes[j], Q[:, j])
        tip = self.params.tip
        out = np.zeros((M, 4, 4))
        out[:, :3, 3] = t + R @ tip[:3, 3]
        out[:, :3, :3] = R @ tip[:3, :3]
        out[:, 3, 3] = 1.0
        return out

    def _passes(self, Ts: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Check solutions Q of poses Ts: within the limits and reproducing the poses.

        (N, k) True where Q[i, j] (Q (N, k, 7)) is within the limits and its forward
        kinematics reproduces Ts[i]: position ≤ 1e-9 m + gain·d, rotation entries ≤ 1e-9 + 4d,
        d = max |RᵀR − I| of Ts[i].
        """
        N, k = Q.shape[:2]
        fk = self._fk if self._native is None else self._native.fk
        F = fk(np.where(np.isfinite(Q), Q, 0.0).reshape(-1, 7)).reshape(N, k, 4, 4)
        pos = np.linalg.norm(F[..., :3, 3] - Ts[:, None, :3, 3], axis=-1)
        rot = np.abs(F[..., :3, :3] - Ts[:, None, :3, :3]).max(axis=(-2, -1))
        R = Ts[:, :3, :3]
        defect = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))[:, None]
        gain_p, gain_r = self._tol_gain
        within = ((Q >= self.lower) & (Q <= self.upper)).all(axis=-1)
        return within & (pos <= _FK_TOL + gain_p * defect) & (rot <= _FK_TOL + gain_r * defect)

    def _repaired(
        self, T: np.ndarray, Q: np.ndarray, strict: np.ndarray, what: str, *, final: bool = False
    ) -> np.ndarray:
        """Return the rows Q (k, 7) that pass :meth:`_passes`, a failing row polished first.

        A row that still fails after the polish is dropped when it came from the widened
        limits only (``strict`` False: not a solution within the limits after all), on
        NearIK's ideal arm (``band`` False: its poses are another arm's, which it may reach
        within its limits only approximately; seen at θ2 = θ4 = −1e-8 on pybullet's 6-decimal
        iiwa 14, rows at 2.7e-8 after the polish) or on an arm SRS only to a misfit (the ideal
        row's real counterpart next to a double singularity can lie beyond a limit the row is
        on: seen on the 11-decimal iiwa 14 at θ2 = 2e-8, θ4 = 9e-7 with q1 and q7 on limits,
        1.3e-7 m off after the polish), else :meth:`_verified` raises SolverError for it.
        ``final`` (rows returned as they are: solve, solve_all): a polished row must be a
        solution (:meth:`_finished`), dropped when it passes :meth:`_passes` but misses
        SOLUTION_TOL; on an arm SRS only to a misfit every row is made one
        (:meth:`_exact_rows`). nearest's candidates are not final: its answer is made a
        solution by :meth:`_to_solution`, which searches further where one stalls.
        """
        ok = self._passes(T[None], Q[None])[0]
        if not ok.all():
            keep = []
            for q, good, inside in zip(Q, ok, strict, strict=True):
                if not good:
                    p, _ = self._polisher.polish(T, q)
                    x = self._finished(T, p) if final else None
                    if x is None:
                        if not self._passes(T[None], p[None, None])[0, 0]:
                            if inside and self.band and not self._inexact:
                                self._verified(T, p, what)  # raises SolverError, saying why
                            continue
                        if final:  # within 1e-9 but not a solution
                            continue
                    q = p if x is None else x
                keep.append(q)
            Q = np.array(keep).reshape(-1, 7)
        return self._exact_rows(T, Q) if final and self._inexact else Q

    def _finished(self, T: np.ndarray, p: np.ndarray) -> np.ndarray | None:
        """Return the row p (7,), polished by Newton within the limits, as a solution, or None.

        p itself where it is one (:meth:`_solves`), or where the polish stalled above
        SOLUTION_TOL the undamped Gauss–Newton of :meth:`Polisher.finish` from it.
        """
        if self._solves(T, p):
            return p
        p, _ = self._polisher.finish(T, p)
        return p if self._solves(T, p) else None

    def _exact_rows(self, T: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Return the rows of Q (k, 7) (within the limits, passing :meth:`_passes`) made solutions."""
        out, keep = self._made_exact(T, Q)
        return out[keep]

    def _made_exact(self, T: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (rows, kept (k,) bool): Q (k, 7)'s rows made solutions, kept where one was reached.

        On an arm SRS only to a misfit (``_inexact``) the ideal closed form's rows reproduce T
        to about the misfit times the arm's size (5e-12 … 1e-11 on pybullet's 11-decimal iiwa
        14): each row whose error by the check's FK (:meth:`_errors`) exceeds ½ SOLUTION_TOL
        is polished by Newton within the limits, and checked again; one still above it is
        finished by :meth:`_finished` (Pinocchio's check) and not kept where that reaches no
        solution. The order is kept.
        """
        out, keep = Q.copy(), np.ones(len(Q), dtype=bool)
        if not len(Q):
            return out, keep
        fix = np.flatnonzero(self._errors(T, Q) > _HALF_TOL)
        for i in fix:
            out[i] = self._polisher.polish(T, Q[i])[0]
        if len(fix):
            for i in fix[self._errors(T, out[fix]) > _HALF_TOL]:
                p = self._finished(T, out[i])
                keep[i] = p is not None
                if p is not None:
                    out[i] = p
        return out, keep

    def _errors(self, T: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """(k,) max(‖Δp‖ [m], max |ΔR_ij|) of the rows Q (k, 7) by the check's FK (the arm's placements)."""
        F = (self._fk if self._native is None else self._native.fk)(Q)
        pos = np.linalg.norm(F[:, :3, 3] - T[:3, 3], axis=-1)
        return np.maximum(pos, np.abs(F[:, :3, :3] - T[:3, :3]).max(axis=(-2, -1)))

    def _verified(self, T: np.ndarray, Q: np.ndarray, what: str) -> np.ndarray:
        """Return Q unchanged when every row passes :meth:`_passes` for pose T, else raise SolverError."""
        return verified_rows(what, T, Q, self._passes, lambda q: self._fk(q[None])[0])

    # -- failures -------------------------------------------------------------------
    def _unreachable(self, T) -> Unreachable:
        """Return the Unreachable of pose T, ``proved`` True when it is out of reach (by the margin)."""
        err = Unreachable(self.why_unreachable(T))
        exists = bool(self.form.setup(np.asarray(T, dtype=float)[None]).exists[0])
        err.proved = not exists  # type: ignore[attr-defined]
        return err

    def why_unreachable(self, T) -> str:
        """Explain in a sentence why T has no solution: out of reach, or which joint limits."""
        T = as_pose(T, bound=MAX_MAGNITUDE)
        ps = self.form.setup(T[None])
        G = T @ self.form.Minv
        W = G[:3, :3] @ self.form.W0 + G[:3, 3]
        dist = float(np.linalg.norm(W - self.form.S))
        if not ps.exists[0]:
            lo, hi = self._reach
            side, excess = ("farther", dist - hi) if dist > hi else ("nearer", lo - dist)
            return (
                f"hand pose out of reach: its wrist centre {np.round(W, 4).tolist()} m is {dist:.6g} m "
                f"from the shoulder, {excess:.3g} m {side} than the elbow allows ([{lo:.6g}, {hi:.6g}] m, "
                f"proved with the arm's reach margin {self.params.reach_margin:.3g} m); move the target "
                + ("closer" if dist > hi else "away")
            )
        pts, at, cells, q = feasible_cells(self.form, ps, self.lower, self.upper)
        mids = self.form.angles(ps, (0.5 * (pts[:-1] + pts[1:]))[None], lower=self.lower, upper=self.upper)[0]
        allq = np.concatenate([q, mids])  # (M, 8, 7)
        tol = LIMIT_TOL + TAU_MARGIN * float(ps.tau[0])
        within = (allq >= self.lower - tol) & (allq <= self.upper + tol)
        names = self.arm.joint_names
        never = [names[j] for j in range(7) if not within[..., j].any()]
        if never:
            detail = ", ".join(never)
            extra = ""
            if names[3] in never:
                t4 = np.degrees(_wrap_pi(ps.theta4[0]))
                extra = f" (the elbow needs {names[3]} = ±{abs(t4[0]):.2f}°)"
            return (
                f"hand pose reachable only outside the joint limits: {detail} is outside its range "
                f"for every arm angle and branch{extra}"
            )
        return (
            "hand pose reachable only outside the joint limits: every joint is within its range "
            "for some arm angle, but no arm angle and branch keeps all seven within their ranges together"
        )


def _wrap_pi(x):
    return np.mod(np.asarray(x) + math.pi, 2.0 * math.pi) - math.pi


def _plain_pose(T) -> bool:
    """Whether T is a float64 ndarray (4, 4) with its translation within ±MAX_MAGNITUDE [m] (NaN: no)."""
    if type(T) is not np.ndarray or T.shape != (4, 4) or T.dtype != np.float64:
        return False
    # T.item(k): the flat entry k as a Python float (no view, no list): T[0, 3], T[1, 3], T[2, 3]
    return (
        abs(T.item(3)) <= MAX_MAGNITUDE
        and abs(T.item(7)) <= MAX_MAGNITUDE
        and abs(T.item(11)) <= MAX_MAGNITUDE
    )


def _not_rigid(Ts: np.ndarray) -> np.ndarray:
    """(N,) True where Ts[i] is not a rigid transform (tolerance as planner._checks.as_pose).

    A rotation entry beyond ±(1 + 1e-6) (or not finite) is refused before RᵀR is formed, so
    that no product of extreme finite entries overflows.
    """
    R = Ts[:, :3, :3]
    bad = ~np.isfinite(Ts).all(axis=(-2, -1))
    with np.errstate(invalid="ignore"):
        bad |= ~(np.abs(R).max(axis=(-2, -1)) <= 1.0 + 1e-6)
    R = np.where(bad[:, None, None], 0.0, R)
    gram = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    with np.errstate(invalid="ignore"):
        bad |= ~(gram <= 1e-6) | ~(np.linalg.det(R) > 0)
        bad |= ~(np.abs(Ts[:, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) <= 1e-6)
    return bad
