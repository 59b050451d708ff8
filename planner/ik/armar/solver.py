"""ArmarIK: every solution of a hand pose of the ARMAR arm, its redundancy, and choices in it.

The arm (Asfour & Dillmann, Table I) has 7 joints for a 6-DOF hand pose; the redundancy
is parameterized by θ1 itself with a branch sign σ = ±1 (ERRATA, "a better redundancy
parameter"): fixing θ1 fixes the shoulder point S = l_s(c1, s1, 0), the rest is a
spherical shoulder, an elbow and a spherical wrist with at most two solutions (see
:mod:`planner.ik.armar.closed_form`). The feasible set of θ1 under the joint limits is a union
of intervals (:mod:`planner.ik.armar.intervals`), and choices in it are 1-D problems.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from planner._checks import (
    MAX_MAGNITUDE,
    MAX_SAMPLES,
    as_matrix,
    as_pose,
    as_vector,
    check_count,
    check_flag,
    check_margin,
    check_number,
    fmt,
    fmt_vector,
)
from planner.errors import InvalidInput, SolverError, Unreachable
from planner.ik.armar.closed_form import (
    LIMIT_TOL,
    StretchedFamily,
    branch_scalar,
    clip_to_limits,
    solve_arrays,
    solve_scalar,
    stretch_gap,
    stretch_tol,
    stretched_family,
    within_limits,
    wrist_center,
)
from planner.ik.armar.elbow_height import elbow_height_intervals, solve_elbow_height
from planner.ik.armar.follow import HUMANLIKE_WEIGHTS, follow
from planner.ik.armar.humanlike import HumanlikePosture, posture_from_wrist
from planner.ik.armar.intervals import N_SCAN, Scan, scan_theta1
from planner.ik.armar.native import search_for
from planner.ik.interval_sets import merge_intervals
from planner.ik.verification import verified_rows
from planner.kinematics.dh import dh_fk

__all__ = ["ArmarIK"]

_FD_STEP = 1e-7  # rad, finite-difference step of the 1-D Newton refinement in nearest()
_NEWTON_ITERS = 30
_REACH_PROBE = 1e-10  # rad beyond an interval end: no branch there makes it a reach end (_edge_cells)
_EDGE_GAP = 1e-9  # rad: an interval's edge cell reaches the first grid point farther than this from its end
_SAME_TOL = 1e-9  # rad: q_ref closer than this to the solution at θ1 = q_ref[0] is that solution
_ORTHO_TOL = 1e-6  # as planner._checks.as_pose
_PROBE_LEVELS = 7  # θ1 ± 0.03·2^i, i < 7, probed for a first distance bound when θ1 = q_ref[0] has none
_BATCH_CHUNK = 8192  # poses per vectorized pass in solve_batch
_FK_TOL = 1e-9  # m and rad: every answer reproduces its pose this closely by forward kinematics ...
_FEW = 4  # answers checked by the arm's Pinocchio FK one by one (more: the vectorized DH product)
_DEFECT_GAIN = 4.0  # ... plus this many times the pose's own defect (max |RᵀR − I|) per metre / radian


class ArmarIK:
    """Closed-form inverse kinematics of an arm made by :func:`planner.robots.armar7`.

    Parameters
    ----------
    arm : Arm
        An ARMAR arm (any link lengths). Other arms raise :class:`InvalidInput` (use
        :func:`planner.ik.solve_numeric` for them).
    compiled : bool
        Run the θ1 scan and the nearest search compiled to C (:mod:`planner.ik.armar.native`;
        built once per machine by the system compiler, ~0.5 s) when a compiler is available
        and ``PLANNER_COMPILE`` is not 0; ``False`` keeps the Python implementation (same
        results to ~1e-12 rad; 10–17× slower for intervals and nearest, 2× for solve, see
        benchmarks/ik.md). ``self.compiled`` says which one runs.

    Notes
    -----
    Angles in radians, lengths in metres, poses (4, 4) in the arm's base frame. Joint
    angles are wrapped into the joint ranges (θ3 ∈ [−230°, 90°] and θ5 ∈ [0°, 350°] span
    more than a half-turn), and every returned configuration is within the limits.
    Every answer is checked before it is returned (:meth:`_verified`; ``solve_batch``
    clears ``ok`` instead): within the limits, and its forward kinematics (the DH product,
    eqs 1–2) within 1e-9 m and 1e-9 per rotation entry of the pose (plus a multiple of the
    pose's own departure from a rotation); a failure raises :class:`SolverError`.
    A pose whose wrist is within rounding (τ = 128 ulps of l_s + l_u + l_f) of the
    stretched distance l_u + l_f from S(ψ) is the stretched arm (θ4 = 0), a case of its own:
    θ1 = ψ only, both branches coincide, θ3 and θ5 turn about one axis and only θ3 + θ5 is
    fixed (see :func:`planner.ik.armar.closed_form.stretched_family`).
    """

    def __init__(self, arm, *, compiled: bool = True):
        dh = getattr(arm, "dh", None)
        lengths = getattr(dh, "lengths", None) or {}
        if getattr(arm, "name", None) != "armar7" or not {"l_s", "l_u", "l_f", "l_h"} <= set(lengths):
            raise InvalidInput(
                f"ArmarIK needs an arm made by planner.robots.armar7(...), got {arm!r}; "
                "use planner.ik.solve_numeric for other arms"
            )
        self.arm = arm
        self.l_s, self.l_u, self.l_f, self.l_h = (float(lengths[k]) for k in ("l_s", "l_u", "l_f", "l_h"))
        self.lengths = (self.l_s, self.l_u, self.l_f)
        self.lower = np.array(arm.lower, dtype=float)
        self.upper = np.array(arm.upper, dtype=float)
        self._lower_list = self.lower.tolist()
        self._upper_list = self.upper.tolist()
        self._dh = arm.dh
        self._dh_rows = np.ascontiguousarray([arm.dh.a, arm.dh.alpha, arm.dh.d, arm.dh.offset], dtype=float)
        self._stretch_tol = stretch_tol(self.lengths)
        reach = self.l_s + self.l_u + self.l_f + self.l_h
        self._tol_gain = (_DEFECT_GAIN * reach, _DEFECT_GAIN)  # position, rotation
        self._native = self._search(self.lower, self.upper) if compiled else None
        self.compiled = self._native is not None
        self._inner: dict[float, ArmarIK] = {}  # margin → this solver with shrunk limits (see nearest)

    def _search(self, lower, upper):
        """Return the compiled search for these limits, with the answer check of :meth:`_passes`, or None."""
        native = search_for(self.l_h, self.lengths, lower, upper)
        return None if native is None else native.set_check(self._dh_rows, (_FK_TOL, *self._tol_gain))

    def __getstate__(self) -> dict:
        """Return the state to pickle: without the loaded library and the cache of shrunk solvers."""
        # pickled without the loaded library: the receiving process builds its own (or, without
        # a compiler there, keeps the Python implementation)
        state: dict = dict(self.__dict__, _native=None, _inner={})
        return state

    def __setstate__(self, state: dict) -> None:
        """Restore the pickled state and, for a compiled solver, build this process's search."""
        self.__dict__.update(state)
        if self.compiled:
            self._native = self._search(self.lower, self.upper)
            self.compiled = self._native is not None

    def __repr__(self) -> str:
        """Return the constructor call with the four link lengths l_s, l_u, l_f, l_h [m]."""
        return f"ArmarIK(l_s={self.l_s}, l_u={self.l_u}, l_f={self.l_f}, l_h={self.l_h})"

    # -- inputs ---------------------------------------------------------------------
    def _pose(self, T, name: str = "T") -> np.ndarray:
        """Validate the pose (4, 4): a fast scalar check for a plain float array, as_pose otherwise.

        The translation is within ±MAX_MAGNITUDE [m] (as every coordinate of the toolkit), so
        that no square or product of the closed forms overflows.
        """
        if type(T) is np.ndarray and T.shape == (4, 4) and T.dtype == np.float64:
            (r0, r1, r2, last) = T.tolist()
            if (
                all(math.isfinite(v) for row in (r0, r1, r2, last) for v in row)
                and last == [0, 0, 0, 1]
                and max(abs(r0[3]), abs(r1[3]), abs(r2[3])) <= MAX_MAGNITUDE
            ):
                a, b, c = r0[:3], r1[:3], r2[:3]
                gram = (
                    _dot(a, a) - 1.0,
                    _dot(b, b) - 1.0,
                    _dot(c, c) - 1.0,
                    _dot(a, b),
                    _dot(a, c),
                    _dot(b, c),
                )
                det = (
                    a[0] * (b[1] * c[2] - b[2] * c[1])
                    - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0])
                )
                if max(abs(g) for g in gram) <= _ORTHO_TOL and det > 0:
                    return T
        return as_pose(T, name, bound=MAX_MAGNITUDE)

    def _wrist(self, T: np.ndarray) -> np.ndarray:
        return wrist_center(T, self.l_h)

    # -- one θ1 ---------------------------------------------------------------------
    def solve(self, T, theta1) -> np.ndarray:
        """Return the solutions at θ1 within the limits: array (k, 7), k ∈ {0, 1, 2}.

        Row order: branch σ = +1 first (θ2 = atan2(B, A) + acos(·)), then σ = −1. A θ1
        outside θ1's limits, or at which the pose is out of reach or only reachable
        outside the limits, gives k = 0 (use :meth:`intervals` to find feasible θ1).
        """
        T = self._pose(T)
        th1 = check_number(theta1, "theta1 [rad]")
        if self._native is not None:  # the stretched-arm test and the check run in C (same check)
            found = self._native.solve_checked(T, th1, self._stretch_tol)
            if found is None:
                return self._solve_stretched(T, th1)
            return found[0] if found[1] else self._verified(T, found[0], "solve")
        rows = T[:3].tolist()
        w = [rows[i][3] - self.l_h * rows[i][0] for i in range(3)]
        if abs(stretch_gap(self.lengths, w)[0]) <= self._stretch_tol:
            return self._solve_stretched(T, th1)
        return self._verified(T, self._solve_regular(T, th1), "solve")

    def _solve_regular(self, T, th1: float) -> np.ndarray:
        """Evaluate the closed form at θ1 (compiled or Python), unverified: (k, 7)."""
        if self._native is not None:
            return self._native.solve(T, th1)
        rows = T[:3].tolist()
        R = [r[:3] for r in rows]
        w = [rows[i][3] - self.l_h * rows[i][0] for i in range(3)]
        sols = solve_scalar(self.lengths, self._lower_list, self._upper_list, w, R, th1)
        return np.array(sols, dtype=float).reshape(len(sols), 7)

    def _solve_stretched(self, T, th1: float) -> np.ndarray:
        """:meth:`solve` for a pose within rounding of the stretched arm.

        The pose is within rounding of the stretched arm when |g| ≤ τ (see
        :func:`planner.ik.armar.closed_form.stretch_gap`): the stretched member at θ1 (both
        branches, which coincide), else the closed-form rows at θ1, each kept only where it
        reproduces the pose. Near that singular pose the closed form at θ1 ≠ ψ can close
        the chain only within rounding: a row that misses the pose is no solution there.
        """
        fam = stretched_family(
            self.lengths, self._lower_list, self._upper_list, self._wrist(T), T[:3, :3].tolist(), th1
        )
        if fam is not None:
            q = np.array([fam.canonical()] * 2)
            if self._passes(T[None], q[None])[0].all():
                return q
        rows = self._solve_regular(T, th1)
        return rows[self._passes(T[None], rows[None])[0]] if len(rows) else rows

    def solve_batch(self, Ts, theta1s) -> tuple[np.ndarray, np.ndarray]:
        """Vectorized :meth:`solve`: Ts (N, 4, 4), θ1s (N,) → q (N, 2, 7), ok (N, 2).

        ``q[i, s]`` is branch s (0: σ = +1, 1: σ = −1) for pose i at θ1s[i]; ``ok[i, s]``
        says it exists and is within the limits; where not ok, q is NaN.
        """
        Ts = as_matrix(Ts, (-1, 4, 4), "Ts", bound=MAX_MAGNITUDE)
        th = as_vector(theta1s, Ts.shape[0], "theta1s")
        n = Ts.shape[0]
        q = np.empty((n, 2, 7))
        ok = np.empty((n, 2), dtype=np.uint8)  # 2: a stretched-arm pose, solved below
        bad = np.empty(n, dtype=bool)
        for i in range(0, n, _BATCH_CHUNK):  # chunks that stay in cache (benchmarks/ik.md)
            sl = slice(i, i + _BATCH_CHUNK)
            Tc = Ts[sl]
            bad[sl] = _not_rigid(Tc)
            if self._native is not None:  # checked in C (the check of _passes); NaN where not ok
                self._native.solve_batch_checked(Tc, th[sl], self._stretch_tol, q[sl], ok[sl])
                continue
            w = self._wrist(Tc)
            qc, exists, inlim = solve_arrays(self.lengths, self.lower, self.upper, w, Tc[:, :3, :3], th[sl])
            okc = exists & inlim.all(axis=-1)
            okc &= self._passes(Tc, np.where(okc[..., None], qc, np.nan))  # FK of every answer
            dr = np.sqrt(w[:, 0] * w[:, 0] + w[:, 1] * w[:, 1]) - self.l_s
            gap = np.sqrt(dr * dr + w[:, 2] * w[:, 2]) - (self.l_u + self.l_f)
            ok[sl] = np.where(np.abs(gap[:, None]) <= self._stretch_tol, 2, okc)
            q[sl] = np.where(okc[..., None], qc, np.nan)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidInput(
                f"Ts[{i}] is not a rigid transform ({int(bad.sum())} of {n} are not): "
                "the rotation block must be orthonormal with det +1 and the last row (0, 0, 0, 1)"
            )
        # poses within rounding of the stretched arm: solve() there (few; rare), checked there
        for i in np.flatnonzero(ok[:, 0] == 2).tolist():
            rows = self._solve_stretched(Ts[i], float(th[i]))
            ok[i], q[i] = 0, np.nan
            q[i, : len(rows)], ok[i, : len(rows)] = rows, 1
        return q, ok.view(bool)

    # -- the whole redundancy -------------------------------------------------------
    def scan(self, T, *, window=None) -> Scan:
        """Return the θ1 grid of both branches and the refined per-branch intervals (see intervals).

        ``window`` = (lo, hi) scans θ1 ∈ [lo, hi] only.
        """
        T = self._pose(T)
        w = self._wrist(T)
        gap, psi = stretch_gap(self.lengths, w)
        if abs(gap) <= self._stretch_tol:
            return self._stretched_scan(T, psi, window)
        if self._native is not None:
            return Scan(*self._native.scan(T, window, n_scan=N_SCAN))
        return scan_theta1(self.lengths, self.lower, self.upper, w, T[:3, :3], window=window)

    def _stretched_scan(self, T, psi: float, window) -> Scan:
        """Return the scan of a stretched-arm pose: θ1 = ψ only.

        The interval [ψ, ψ] on both branches (empty outside ``window`` or when no stretched
        member is within the limits).
        """
        fam = stretched_family(
            self.lengths, self._lower_list, self._upper_list, self._wrist(T), T[:3, :3].tolist(), psi
        )
        if fam is not None and window is not None and not (window[0] <= fam.theta1 <= window[1]):
            fam = None
        if fam is None:
            q = np.full((1, 2, 7), np.nan)
            return Scan(np.array([psi]), q, np.zeros((1, 2), dtype=bool), ([], []))
        q = self._verified(T, np.array([fam.canonical()] * 2), "scan")
        t = fam.theta1
        return Scan(np.array([t]), q[None], np.ones((1, 2), dtype=bool), ([(t, t)], [(t, t)]), family=fam)

    def intervals(
        self, T, *, branch: int | None = None, collision=None, **options
    ) -> list[tuple[float, float]]:
        """Feasible θ1 intervals [(lo, hi), ...] (rad, sorted) under all seven limits.

        ``branch`` = +1 or −1 gives the intervals of that branch σ only; the default is
        their union (θ1 values with at least one solution). An empty list means the
        pose is unreachable within the limits. Method: :mod:`planner.ik.armar.intervals`
        (closed forms for reach, θ4 and θ2, scan + multi-section for θ3, θ5, θ6, θ7).

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), only the
        parameters whose solution is also collision-free on the exact model (clearance ≥ its
        margin): :func:`planner.ik.collision_free.intervals` (``options`` go to it).
        """
        if collision is not None:
            from planner.ik.collision_free import intervals

            return intervals(self, T, collision, branch=branch, **options)
        sc = self.scan(T)
        if branch is None:
            return sc.intervals()
        if branch not in (1, -1):
            raise InvalidInput(f"branch must be +1 or -1 (or None for both), got {branch!r}")
        return list(sc.branch_intervals[0 if branch == 1 else 1])

    def solve_all(self, T, *, per_interval: int = 9, collision=None) -> np.ndarray:
        """Feasible solutions spread over every interval of both branches: (m, 7).

        ``per_interval`` evenly spaced θ1 per interval and branch, both ends included.
        Raises :class:`Unreachable` when the pose has no solution within the limits.

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), the
        same over the collision-free intervals, every row checked on the exact model
        (:func:`planner.ik.collision_free.solve_all`).
        """
        if collision is not None:
            from planner.ik.collision_free import solve_all

            return solve_all(self, T, collision, per_interval=per_interval)
        per = check_count(per_interval, "per_interval", min=1, cap=MAX_SAMPLES)
        T = self._pose(T)
        sc = self.scan(T)
        self._require(sc, T)
        if sc.family is not None:  # the stretched arm: spread over its θ3 (θ3 + θ5 fixed)
            return self._verified(T, sc.family.spread(per), "solve_all")
        out = []
        for s, ivs in enumerate(sc.branch_intervals):
            for lo, hi in ivs:
                th = np.linspace(lo, hi, per) if hi > lo else np.array([lo])
                q, exists, inlim = solve_arrays(
                    self.lengths, self.lower, self.upper, self._wrist(T), T[:3, :3], th
                )
                ok = exists[:, s] & inlim[:, s].all(axis=-1)
                out.append(q[ok, s])
        sols = np.concatenate(out, axis=0)
        if not len(sols):
            raise SolverError(
                f"solve_all: the θ1 intervals {sc.intervals()} hold no solution within the limits "
                "at the sampled θ1 (inconsistent scan); please report this pose"
            )
        return self._verified(T, sols, "solve_all")

    def nearest(self, T, q_ref, *, weights=None, margin: float = 0.0, collision=None) -> np.ndarray:
        """Return the feasible solution nearest to q_ref, shape (7,).

        argmin Σ_j w_j (q_j − q_ref,j)² (eq. 5 of Hersch & Billard for w = 1).

        Exact 1-D minimization over every interval and branch: the candidates are the
        interval ends and every local minimum of the distance on the scan grid, each
        refined by safeguarded Newton iterations (finite-difference derivatives of the
        closed form, bracketed by the neighbouring grid points) to ~1e-12 rad in θ1.
        When θ1 = q_ref[0] has a solution (else the nearest of θ1 = q_ref[0] ± 0.03·2^i,
        i < 7, that has one), its distance U bounds the minimum and
        D ≥ w_1 (θ1 − q_ref,1)² confines the search to |θ1 − q_ref,1| ≤ √(U / w_1), and that
        feasible θ1 joins the scan grid (with several joints on their limits the feasible set
        around it can be narrower than the grid resolves).
        Next to a reach end q(θ1) is √-singular, and the interval's cell there is searched in
        u = √|θ1 − end|; at the end itself the two branches meet (θ3 ∈ {0, π}) and the member
        of the rounding band of δ nearest to q_ref is taken
        (:func:`planner.ik.armar.closed_form.fold_member`), so ``nearest(fk(q), q)`` returns
        q there too. Near the stretched arm (θ4 → 0) dq/dθ1 is unbounded and the distance is exact
        only to ~1e-8. At the stretched arm itself (the wrist within rounding of l_u + l_f
        from S(ψ), θ4 = 0) θ1 = ψ is the only feasible value and only θ3 + θ5 is fixed:
        the minimum over that family is closed-form
        (:class:`planner.ik.armar.closed_form.StretchedFamily`), so
        ``nearest(fk(q), q)`` returns q there too. Raises :class:`Unreachable` when there
        is no solution; the answer is checked by forward kinematics (:meth:`_verified`).

        ``margin`` [rad] ≥ 0 keeps every joint at least that far inside its limits: the
        same search with every range shrunk by ``margin`` at both ends; when no solution
        keeps that margin, the nearest within the full limits is returned.

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), the
        nearest solution that is also collision-free on the exact model
        (:func:`planner.ik.collision_free.nearest`): this one when it is free.
        """
        if collision is not None:
            from planner.ik.collision_free import nearest

            extra = {"margin": margin} if margin else {}
            return nearest(self, T, q_ref, collision, weights=weights, **extra)
        T = self._pose(T)
        q_ref = self.arm.check_q(q_ref, "q_ref")
        wts = np.ones(7) if weights is None else as_vector(weights, 7, "weights")
        if np.any(wts < 0) or not np.any(wts > 0):
            raise InvalidInput("weights must be ≥ 0 with at least one > 0")
        if type(margin) not in (int, float) or margin != 0:  # anything but a plain 0: checked
            inner = self._shrunk(margin)
            try:
                return inner.nearest(T, q_ref, weights=wts)
            except Unreachable:
                pass  # no solution keeps the margin: the nearest within the full limits
        return self._verified(T, self._nearest(T, q_ref, wts), "nearest")

    def _nearest(self, T, q_ref, wts) -> np.ndarray:
        """:meth:`nearest` within the full limits, unverified."""
        w = self._wrist(T)
        gap, psi = stretch_gap(self.lengths, w)
        if abs(gap) <= self._stretch_tol:  # the stretched arm: the closed form on its θ3/θ5 family
            fam = stretched_family(
                self.lengths, self._lower_list, self._upper_list, w, T[:3, :3].tolist(), psi
            )
            if fam is None:
                raise Unreachable(self.why_unreachable(T))
            return np.array(fam.nearest(q_ref.tolist(), wts.tolist())[0])
        if self._native is not None:
            found = self._native.nearest(T, q_ref, wts, n_scan=N_SCAN)
            if found is None:
                raise Unreachable(self.why_unreachable(T))
            return found[0]
        # q_ref itself solves T within the limits: it is the nearest (distance 0); at a fold of the
        # branches the solutions at θ1 = q_ref[0] are the members nearest to q_ref
        rows = T[:3].tolist()
        w_l = [rows[i][3] - self.l_h * rows[i][0] for i in range(3)]
        sols = solve_scalar(
            self.lengths, self._lower_list, self._upper_list, w_l, [r[:3] for r in rows], float(q_ref[0]),
            q_ref=q_ref.tolist(), weights=wts.tolist(),
        )  # fmt: skip
        at_ref = self._verified(T, np.array(sols, dtype=float).reshape(len(sols), 7), "nearest")
        dev = np.abs(at_ref - q_ref).max(axis=1, initial=0.0) if len(at_ref) else np.empty(0)
        if len(at_ref) and dev.min() <= _SAME_TOL:
            return at_ref[int(np.argmin(dev))]
        # the solutions at θ1 = q_ref[0] bound the minimum, D* ≤ U; and D ≥ w_1 (θ1 − q_ref,1)²
        # keeps the minimizer within |θ1 − q_ref,1| ≤ √(U / w_1): only that window is scanned
        window = None
        if not len(at_ref) and wts[0] > 0:
            at_ref = self._probe(T, q_ref[0])
        known = float(at_ref[0, 0]) if len(at_ref) else None  # a feasible θ1: on the grid
        if len(at_ref) and wts[0] > 0:
            bound = float(np.min((((at_ref - q_ref) ** 2) * wts).sum(axis=1)))
            r = math.sqrt(bound / wts[0]) * (1 + 1e-9) + 1e-12
            window = (q_ref[0] - r, q_ref[0] + r)
        sc = scan_theta1(
            self.lengths, self.lower, self.upper, self._wrist(T), T[:3, :3], window=window, known=known
        )
        if window is not None and not (sc.branch_intervals[0] or sc.branch_intervals[1]):
            # the solution at q_ref[0] sat on a limit: scan everything
            sc = scan_theta1(self.lengths, self.lower, self.upper, self._wrist(T), T[:3, :3], known=known)
        self._require(sc, T)
        return self._nearest_in(sc, T, q_ref, wts)[0]

    def _shrunk(self, margin) -> ArmarIK:
        """Return this solver with every joint range shrunk by ``margin`` rad at both ends (cached)."""
        m = check_margin(margin, self.lower, self.upper)
        if m not in self._inner:
            inner = object.__new__(ArmarIK)
            inner.__dict__.update(self.__dict__)
            inner.lower, inner.upper = self.lower + m, self.upper - m
            inner._lower_list, inner._upper_list = inner.lower.tolist(), inner.upper.tolist()
            inner._native = self._search(inner.lower, inner.upper) if self.compiled else None
            inner._inner = {}
            self._inner[m] = inner
        return self._inner[m]

    def _probe(self, T, theta1: float) -> np.ndarray:
        """Return feasible solutions (k, 7) at the nearest of θ1 ± 0.03·2^i rad (i = 0…6) that has any.

        Any feasible solution bounds the distance minimum, so it is only a cheap start.
        """
        for i in range(_PROBE_LEVELS):
            d = 0.03 * 2.0**i
            sols = [q for t in (theta1 - d, theta1 + d) for q in self.solve(T, t)]
            if sols:
                return np.array(sols)
        return np.empty((0, 7))

    def _nearest_in(self, sc: Scan, T, q_ref, wts, *, restrict=None) -> tuple[np.ndarray, int, float]:
        """Minimize D(θ1) = Σ w_j (q_j(θ1) − q_ref,j)² over the intervals of ``sc``.

        ``restrict`` = (s, lo, hi) keeps branch s and its intervals meeting [lo, hi] only.
        Candidates: every interval end, every grid local minimum of D, the first and last
        cell of every interval, and the whole of an interval with no grid point inside,
        each searched (by :func:`_newton_min`) when it could beat the best value found (its
        value minus twice its rise to the neighbours — the most a smooth minimum can hide
        within a cell — is below it). Returns (q, branch index s, θ1).
        """
        if sc.family is not None:  # the stretched arm: one θ1, both branches coincide
            return _family_nearest(sc.family, q_ref, wts, restrict)
        dist = self._distance(T, q_ref, wts)
        d_grid = np.where(sc.ok, (((sc.q - q_ref) ** 2) * wts).sum(axis=-1), np.inf)
        results: list[tuple[float, float, int, np.ndarray]] = []  # (D, θ1, s, q)
        interior = []  # (D_grid, excursion bound, s, t0, a, b, lo, hi, reach end or nan)
        upper_bound = math.inf
        for s, ivs in enumerate(sc.branch_intervals):
            if restrict is not None:
                ivs = [iv for iv in ivs if s == restrict[0] and iv[0] <= restrict[2] and iv[1] >= restrict[1]]
            if not ivs:
                continue
            end_vals = _interval_ends(ivs, s, dist, results)
            interior += _edge_cells(sc.theta, ivs, s, dist, end_vals)
            grid_best, minima = _grid_minima(sc.theta, d_grid[:, s], ivs, s)
            upper_bound = min(upper_bound, grid_best)
            interior += minima
        if not results and not interior:
            raise Unreachable("no feasible θ1 interval is left on this branch")
        _search_cells(interior, results, upper_bound, dist)
        return self._best_within_limits(results, sc)

    def _distance(self, T, q_ref, wts):
        """Return the function (θ1, s) ↦ (D, q) of the distance to q_ref on branch s.

        D(θ1, s) = Σ w_j (q_j − q_ref,j)² and q (a list) of branch s at θ1 for the pose T,
        or (nan, None) where branch s has no solution there.
        """
        w, R = self._wrist(T), T[:3, :3]
        wl, Rl, lo_l, hi_l = w.tolist(), R.tolist(), self._lower_list, self._upper_list
        qr, wt = q_ref.tolist(), wts.tolist()

        def dist(th, s):
            q = branch_scalar(self.lengths, lo_l, wl, Rl, th, s, upper=hi_l, q_ref=qr, weights=wt)
            if q is None:
                return math.nan, None
            return sum(c * (x - r) ** 2 for c, x, r in zip(wt, q, qr, strict=True)), q

        return dist

    def _best_within_limits(self, results, sc: Scan) -> tuple[np.ndarray, int, float]:
        """Return the candidate (D, θ1, s, q) of least D among those within the joint limits.

        Within the joint limits to LIMIT_TOL; returned as (q clipped into the limits, s, θ1);
        SolverError when there is none.
        """
        lo_l, hi_l = self._lower_list, self._upper_list
        feasible = [r for r in results if within_limits(r[3], lo_l, hi_l)]
        if not feasible:
            raise SolverError(
                "nearest: no candidate on the feasible θ1 intervals "
                f"{merge_intervals(sc.branch_intervals[0] + sc.branch_intervals[1])} is within the "
                "joint limits (inconsistent scan); please report this pose"
            )
        val, t, s, q = min(feasible, key=lambda r: r[0])
        return np.array(clip_to_limits(q, lo_l, hi_l)), int(s), float(t)

    # -- the paper's elbow-height route (cross-check) ---------------------------------
    def elbow_height_intervals(self, T) -> list[tuple[float, float]]:
        """Return the feasible elbow heights z_e [(lo, hi), ...] [m] (eq. 13 completed; limits ignored)."""
        T = self._pose(T)
        return elbow_height_intervals(self.lengths, self._wrist(T))

    def solve_elbow_height(self, T, z_e, *, within_limits: bool = True) -> np.ndarray:
        """Return the paper's solutions (k, 7), k ≤ 2, at elbow height z_e [m] (eqs 5–25 corrected)."""
        z = check_number(z_e, "z_e [m]", min=-MAX_MAGNITUDE, max=MAX_MAGNITUDE)
        return solve_elbow_height(self, T, z, within_limits=check_flag(within_limits, "within_limits"))

    # -- human-like postures and trajectories ----------------------------------------
    def humanlike_posture(self, T) -> HumanlikePosture:
        """Return the Soechting & Flanders posture of T's wrist (eqs 26–30, see planner.ik.armar.humanlike).

        ``q_model`` has θ3 wrapped into its joint range; it is not clipped to the limits.
        """
        T = self._pose(T)
        p = posture_from_wrist(self._wrist(T), l_s=self.l_s, l_u=self.l_u, l_f=self.l_f)
        q = p.q_model.copy()
        q[2] = self.lower[2] - LIMIT_TOL + (q[2] - self.lower[2] + LIMIT_TOL) % (2 * math.pi)
        return replace(p, q_model=q)

    def humanlike(self, T, *, margin: float = 0.0) -> np.ndarray:
        """Asfour & Dillmann, Section IV: the exact solution (7,) nearest to the human-like posture.

        The posture θ1…θ4 of :meth:`humanlike_posture` misses the hand pose; the result
        is the feasible solution minimizing Σ_{j≤4} (θ_j − θ_j^model)² over every
        interval and branch (θ5…θ7 follow from the pose). The paper instead moves the
        elbow height iteratively until the limits hold; the exact intervals make that
        search unnecessary. That nearest solution can sit on a joint limit (an interval
        end); ``margin`` [rad] keeps every joint that far inside its limits where the
        pose allows it (see :meth:`nearest`). Raises :class:`Unreachable` when the pose
        has no solution.
        """
        T = self._pose(T)
        if float(np.linalg.norm(self._wrist(T))) > self.l_s + self.l_u + self.l_f + 1e-9:
            # beyond every shoulder point's reach: proved unreachable before the posture
            # model (linear in the distance) is evaluated far outside its range
            raise Unreachable(self.why_unreachable(T))
        q_ref = np.zeros(7)
        q_ref[:4] = self.humanlike_posture(T).q_model
        return self.nearest(T, q_ref, weights=HUMANLIKE_WEIGHTS, margin=margin)

    def follow(
        self, Ts, *, q0=None, humanlike: bool = True, pull: float = 0.1, dt: float = 0.01, collision=None
    ):
        """Joint trajectory for hand poses Ts (N, 4, 4): see :func:`planner.ik.armar.follow.follow`.

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), every
        sample that collides becomes the free solution nearest to the previous one and the path
        is followed again from there (:func:`planner.ik.collision_free.follow`).
        """
        if collision is not None:
            from planner.ik.collision_free import follow as free_follow

            return free_follow(self, Ts, collision, q0=q0, dt=dt, humanlike=humanlike, pull=pull)
        return follow(self, Ts, q0=q0, humanlike=humanlike, pull=pull, dt=dt)

    # -- verification ---------------------------------------------------------------
    def _passes(self, Ts: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Return (N, k) True where Q[i, j] is within the joint limits and reproduces Ts[i].

        Q (N, k, 7), NaN rows fail. True where Q[i, j] is within the joint limits
        and its forward kinematics (the DH product of eq. 2; the arm's Pinocchio model for
        at most 4 answers on the Python path) reproduces Ts[i] (N, 4, 4):
        position error ≤ 1e-9 m + 4 (l_s + l_u + l_f + l_h)·d, every rotation entry within
        1e-9 + 4·d, with d = max |RᵀR − I| the pose's own defect (0 for a rotation).
        """
        gain_p, gain_r = self._tol_gain
        if self._native is not None:
            return self._native.verify(Ts, Q)
        Q = np.asarray(Q, dtype=float)
        X = np.where(np.isfinite(Q), Q, 0.0)
        if Q.shape[0] * Q.shape[1] <= _FEW:  # a few answers: the arm's own (Pinocchio) FK, row by row
            F = np.array([[self.arm._fk(x) for x in row] for row in X]).reshape(Q.shape[:2] + (4, 4))
        else:
            F = _dh_product(self._dh_rows, X)
        pos = np.linalg.norm(F[..., :3, 3] - Ts[:, None, :3, 3], axis=-1)
        rot = np.abs(F[..., :3, :3] - Ts[:, None, :3, :3]).max(axis=(-2, -1))
        R = Ts[:, :3, :3]
        defect = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))[:, None]
        within = ((Q >= self.lower) & (Q <= self.upper)).all(axis=-1)  # False for NaN
        return within & (pos <= _FK_TOL + gain_p * defect) & (rot <= _FK_TOL + gain_r * defect)

    def _verified(self, T: np.ndarray, Q: np.ndarray, what: str) -> np.ndarray:
        """Return Q ((k, 7) or (7,)) unchanged when every row passes :meth:`_passes` for pose T (4, 4).

        Else raise :class:`SolverError`. Every public answer goes through here before it is
        returned.
        """
        return verified_rows(what, T, Q, self._passes, lambda q: dh_fk(self._dh, q))

    # -- failures -------------------------------------------------------------------
    def _require(self, sc: Scan, T: np.ndarray) -> None:
        if not (sc.branch_intervals[0] or sc.branch_intervals[1]):
            raise Unreachable(self.why_unreachable(T))

    def why_unreachable(self, T) -> str:
        """Return a sentence saying why T has no solution: out of reach, or which joint limits."""
        T = self._pose(T)
        w, R = self._wrist(T), T[:3, :3]
        gap, psi = stretch_gap(self.lengths, w)
        if abs(gap) <= self._stretch_tol:
            return self._why_not_stretched(T, psi)
        th = np.linspace(-np.pi, np.pi, 3601)
        q, exists, inlim = solve_arrays(self.lengths, self.lower, self.upper, w, R, th, clip=False)
        if not exists.any():
            ls, lu, lf = self.lengths
            return (
                f"hand pose out of reach: its wrist centre w = p − l_h·n = {fmt_vector(w)} m "
                f"is at {fmt(np.linalg.norm(w))} m from the base; no shoulder angle θ1 puts it within "
                f"[|l_u − l_f|, l_u + l_f] = [{abs(lu - lf):.3f}, {lu + lf:.3f}] m of the shoulder point "
                "with the elbow on its circle; move the target closer"
            )
        # violation (rad) of every joint for every existing solution, θ1 on the full circle
        viol = np.maximum(self.lower - q, 0.0) + np.maximum(q - self.upper, 0.0)
        viol = np.where(inlim, 0.0, viol)
        total = np.where(exists, viol.sum(axis=-1), np.inf)
        i, s = np.unravel_index(int(np.argmin(total)), total.shape)
        names = self.arm.joint_names
        parts = [
            f"{names[j]} by {np.degrees(viol[i, s, j]):.2f}°" for j in range(7) if viol[i, s, j] > LIMIT_TOL
        ]
        always = [names[j] for j in range(7) if np.all(~inlim[..., j] | ~exists)]
        tail = f"; {', '.join(always)} is outside its range for every solution" if always else ""
        return (
            "hand pose reachable only outside the joint limits: the least-violating solution "
            f"(θ1 = {np.degrees(th[i]):.2f}°, branch σ = {1 if s == 0 else -1}) exceeds "
            + ", ".join(parts)
            + tail
        )

    def _why_not_stretched(self, T, psi: float) -> str:
        """why_unreachable for a wrist at the stretched distance: which joint leaves its range."""
        names, lo, hi = self.arm.joint_names, self._lower_list, self._upper_list
        head = (
            "hand pose reachable only with the arm stretched (θ4 = 0: its wrist centre is at "
            f"l_u + l_f from the shoulder point) at θ1 = {math.degrees(psi):.2f}°"
        )
        free = [-4.0] * 7, [4.0] * 7  # every angle within a turn: the family without limits
        fam = stretched_family(self.lengths, *free, self._wrist(T), T[:3, :3].tolist(), psi)
        if fam is None:  # every angle within a turn keeps θ1, θ2, θ6, θ7 and a split of θ3 + θ5
            raise SolverError(f"why_unreachable: no stretched-arm solution at θ1 = {psi!r}, even unlimited")
        wrapped = lambda x, j: lo[j] + (x - lo[j]) % (2 * math.pi)  # noqa: E731 - into the range's turn
        fixed = {0: psi, 1: wrapped(fam.theta2, 1), 5: fam.theta6, 6: fam.theta7}
        tol = LIMIT_TOL
        outside = [j for j, x in fixed.items() if not lo[j] - tol <= x <= hi[j] + tol]
        out = [f"{names[j]} = {math.degrees(fixed[j]):.2f}°" for j in outside]
        if out:
            return f"{head}, where {', '.join(out)} is outside its range"
        return (
            f"{head}, where only {names[2]} + {names[4]} = {math.degrees(fam.total):.2f}° (mod 360°) is "
            "fixed and no split keeps both within their ranges"
        )


def _dh_product(rows: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Evaluate eqs 1–2 for many configurations: the top three rows (..., 3, 4) of A_1 ⋯ A_7.

    At Q (..., 7), A_i = Rz(θ_i + offset_i) Tz(d_i) Tx(a_i) Rx(α_i), ``rows`` (4, 7) = a, α, d, offset;
    the product kept as 12 arrays (the same as planner.kinematics.dh_fk, without its stacked
    4 × 4 matrix products).
    """
    a, alpha, d, offset = rows
    one, zero = np.ones(Q.shape[:-1]), np.zeros(Q.shape[:-1])
    M = [[one, zero, zero, zero], [zero, one, zero, zero], [zero, zero, one, zero]]
    for i in range(7):
        th = Q[..., i] + offset[i]
        ct, st, ca, sa = np.cos(th), np.sin(th), math.cos(alpha[i]), math.sin(alpha[i])
        A = [[ct, -ca * st, sa * st, a[i] * ct], [st, ca * ct, -sa * ct, a[i] * st], [0.0, sa, ca, d[i]]]
        M = [
            [m[0] * A[0][c] + m[1] * A[1][c] + m[2] * A[2][c] + (m[3] if c == 3 else 0.0) for c in range(4)]
            for m in M
        ]
    return np.stack([np.stack(r, axis=-1) for r in M], axis=-2)


def _not_rigid(Ts: np.ndarray) -> np.ndarray:
    """Return (N,) True where Ts[i] is not a rigid transform (tolerance as planner._checks.as_pose)."""
    c0, c1, c2 = Ts[:, :3, 0], Ts[:, :3, 1], Ts[:, :3, 2]

    def dot(a, b):
        return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]

    bad = np.abs(dot(c0, c0) - 1) > _ORTHO_TOL
    bad |= np.abs(dot(c1, c1) - 1) > _ORTHO_TOL
    bad |= np.abs(dot(c2, c2) - 1) > _ORTHO_TOL
    bad |= np.abs(dot(c0, c1)) > _ORTHO_TOL
    bad |= np.abs(dot(c0, c2)) > _ORTHO_TOL
    bad |= np.abs(dot(c1, c2)) > _ORTHO_TOL
    det = (
        c0[:, 0] * (c1[:, 1] * c2[:, 2] - c1[:, 2] * c2[:, 1])
        - c0[:, 1] * (c1[:, 0] * c2[:, 2] - c1[:, 2] * c2[:, 0])
        + c0[:, 2] * (c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0])
    )
    bad |= det <= 0
    bad |= np.abs(Ts[:, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > _ORTHO_TOL
    return bad


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _family_nearest(family: StretchedFamily, q_ref, wts, restrict) -> tuple[np.ndarray, int, float]:
    """:meth:`ArmarIK._nearest_in` for the stretched arm (a scan's ``family``).

    Its one θ1, the family's nearest member, on branch 0 (or the restricted one).
    """
    t = family.theta1
    if restrict is not None and not restrict[1] <= t <= restrict[2]:
        raise Unreachable("no feasible θ1 interval is left on this branch")
    q = np.array(family.nearest(q_ref.tolist(), wts.tolist())[0])
    return q, (0 if restrict is None else int(restrict[0])), t


def _interval_ends(ivs, s: int, dist, results: list) -> dict:
    """Append the ends of the intervals ``ivs`` of branch s that have a solution to ``results``.

    Each end as (D, θ1, s, q); returns {θ1: D} of those ends.
    """
    end_vals = {}
    for lo, hi in ivs:
        for t in (lo, hi) if hi > lo else (lo,):
            val, q = dist(t, s)
            if q is not None:
                results.append((val, t, s, q))
                end_vals[t] = val
    return end_vals


def _edge_cells(theta: np.ndarray, ivs, s: int, dist, end_vals: dict) -> list:
    """Return the first and last grid cell of every interval as cells to search.

    A cell runs from the end to the first grid point more than ``_EDGE_GAP`` inside; the
    whole interval when no grid point lies inside; (D, bound, s, t0, a, b, lo, hi, e) with
    bound = min D − 2 |ΔD| over the cell's two ends: next to a reach boundary D is √-steep and its
    minimum can sit inside that cell, closer to the end than the grid. e is the cell's end
    where the branch stops ``_REACH_PROBE`` rad beyond it (a reach event, searched in
    u = √|θ1 − e| by :func:`_search_cells`), else nan.
    """
    cells = []
    for lo, hi in ivs:
        inner = theta[(theta > lo) & (theta < hi)]
        if lo not in end_vals or hi not in end_vals or hi <= lo:
            continue
        reach = [e for e, out in ((lo, -1.0), (hi, 1.0)) if math.isnan(dist(e + out * _REACH_PROBE, s)[0])]
        if not inner.size:  # an interval within one grid cell: search all of it
            d_lo, d_hi = end_vals[lo], end_vals[hi]
            bound = min(d_lo, d_hi) - 2.0 * abs(d_hi - d_lo)
            e = reach[0] if reach else math.nan
            cells.append((min(d_lo, d_hi), bound, s, 0.5 * (lo + hi), lo, hi, lo, hi, e))
            continue
        # the first (last) grid point beyond _EDGE_GAP of the end: the breakpoints of events that
        # meet at a reach end (θ2 on its limit there) crowd within rounding of it
        far_lo, far_hi = inner[inner > lo + _EDGE_GAP], inner[inner < hi - _EDGE_GAP]
        nxt_lo, nxt_hi = (far_lo[0] if far_lo.size else hi), (far_hi[-1] if far_hi.size else lo)
        for end, nxt in ((lo, nxt_lo), (hi, nxt_hi)):
            d_end, d_nxt = end_vals[end], dist(float(nxt), s)[0]
            if math.isfinite(d_nxt):
                a_, b_ = min(end, nxt), max(end, nxt)
                bound = min(d_end, d_nxt) - 2.0 * abs(d_nxt - d_end)
                e = end if end in reach else math.nan
                cells.append((min(d_end, d_nxt), bound, s, 0.5 * (a_ + b_), a_, b_, lo, hi, e))
    return cells


def _grid_minima(theta: np.ndarray, d: np.ndarray, ivs, s: int) -> tuple[float, list]:
    """Return the least D on the grid inside ``ivs`` and the grid's local minima of D as cells.

    Returns (least D over the grid points inside ``ivs``, the grid's local minima of D strictly
    inside an interval as cells to search): each minimum's cell spans its two neighbours,
    starts at the vertex of the parabola through the three values, and has bound
    D − 2 · (its largest rise to a neighbour). ``d`` (grid,) is D of branch s (inf where
    the branch has no solution).
    """
    inf = np.array([np.inf])
    ends = np.array(ivs)
    k_all = np.searchsorted(ends[:, 0], theta, side="right") - 1
    allowed = (k_all >= 0) & (theta <= ends[np.maximum(k_all, 0), 1]) & np.isfinite(d)
    best = float(d[allowed].min()) if allowed.any() else math.inf
    loc = allowed & (d <= np.concatenate([inf, d[:-1]])) & (d <= np.concatenate([d[1:], inf]))
    cells = []
    for i in np.flatnonzero(loc[1:-1]) + 1:
        lo, hi = ivs[int(k_all[i])]
        if not lo < theta[i] < hi:
            continue
        t_l, t_m, t_r = theta[i - 1], theta[i], theta[i + 1]
        d_l, d_m, d_r = d[i - 1], d[i], d[i + 1]
        rise = max((x - d_m for x in (d_l, d_r) if np.isfinite(x)), default=0.0)
        t0 = t_m
        if np.isfinite(d_l) and np.isfinite(d_r):  # vertex of the parabola through the three
            den = (t_m - t_l) * (d_m - d_r) - (t_m - t_r) * (d_m - d_l)
            if den != 0.0:
                num = (t_m - t_l) ** 2 * (d_m - d_r) - (t_m - t_r) ** 2 * (d_m - d_l)
                t0 = min(max(t_m - 0.5 * num / den, t_l), t_r)
        cell = (float(d_m), float(d_m - 2.0 * rise), s, t0, max(lo, t_l), min(hi, t_r), lo, hi, math.nan)
        cells.append(cell)
    return best, cells


def _search_cells(cells: list, results: list, upper_bound: float, dist) -> None:
    """Search the cells (D, bound, s, t0, a, b, lo, hi, e) in order of D.

    Each cell by :func:`_newton_min` (in u = √|θ1 − e| next to a reach end e, see
    :func:`_edge_cells`), skipping a cell whose bound exceeds the best D found so far (the
    grid's, the candidates' in ``results``); appends each minimum found to ``results``.
    """
    upper_bound = min([upper_bound] + [r[0] for r in results])
    for _, bound, s, t0, a, b, lo, hi, e in sorted(cells, key=lambda c: c[:8]):
        if bound > upper_bound:
            continue
        if math.isnan(e):
            t = _newton_min(lambda th, s=s: dist(th, s)[0], t0, a, b, lo, hi)
        else:  # next to a reach event q is √-singular in θ1 and smooth in u = √|θ1 − e|
            sgn, top = (1.0 if e == a else -1.0), math.sqrt(b - a)
            u = _newton_min(lambda x, s=s, e=e, g=sgn: dist(e + g * x * x, s)[0], math.sqrt(abs(t0 - e)),
                            0.0, top, 0.0, top)  # fmt: skip
            t = min(max(e + sgn * u * u, a), b)
        val, q = dist(t, s)
        if q is not None:
            results.append((val, t, s, q))
            upper_bound = min(upper_bound, val)


def _newton_min(D, t: float, a: float, b: float, lo: float, hi: float) -> float:
    """Safeguarded Newton for min D(θ) on the bracket [a, b] inside the interval [lo, hi].

    D' and D'' by central differences (step ``_FD_STEP``, smaller near the interval ends
    where the closed form can be √-singular); the bracket shrinks on the sign of D', and
    a Newton step leaving it, or a non-convex D, is replaced by bisection. Stops when
    the step is below 1e-12 rad. When a step is rejected, or from the third iteration on,
    and D' < 0 (> 0) at θ while the far bracket end is still the original one, D falling
    into that end (D(end) < D(end ∓ h), and D(end) ≤ D(θ)) returns the end at once: on the
    single-minimum bracket the shrinking already assumes, the minimum is there, and bisection
    (or Newton next to a √-singular end) would only creep to it in ~30 steps. (D(end) ≤ D(θ)
    matters at a fold of the branches, where D is flat to rounding within ~1e-12 rad of the end
    and the first comparison alone is a coin toss.)
    """
    a0, b0 = a, b
    checked = set()
    for it in range(_NEWTON_ITERS):
        h = max(min(_FD_STEP, 0.1 * (t - lo), 0.1 * (hi - t)), 1e-12)
        dm, d0, dp = D(t - h), D(t), D(t + h)
        d1 = (dp - dm) / (2.0 * h)
        d2 = (dp - 2.0 * d0 + dm) / (h * h)
        if d1 > 0:
            b = t
        elif d1 < 0:
            a = t
        new = t - d1 / d2 if (d2 > 0 and math.isfinite(d1)) else 0.5 * (a + b)
        if not a < new < b or it >= 2:
            # descending towards an untouched bracket end: if D still falls into that end,
            # bisection (or Newton next to a √-singular end) would only creep to it in ~30
            # steps; return it at once
            end = b0 if (d1 < 0 and b == b0) else a0 if (d1 > 0 and a == a0) else None
            if end is not None and end not in checked:
                checked.add(end)
                e = max(min(_FD_STEP, 0.1 * (b - a)), 1e-12)
                inner = end - e if end == b0 else end + e
                d_end = D(end)
                if d_end < D(inner) and d_end <= d0:
                    return end
        if not a < new < b:
            new = 0.5 * (a + b)
        if abs(new - t) < 1e-12 or b - a < 1e-12:
            return new
        t = new
    return t
