"""PandaIK: every solution of a Panda hand pose, its q7 redundancy, and choices in it.

Fixing q7 leaves a 6-joint problem with up to eight solutions (branches: elbow e, arm
plane ψ, shoulder flip s; :mod:`planner.ik.panda.closed_form`). The feasible set of q7
under all seven joint limits is a union of intervals per branch
(:mod:`planner.ik.panda.intervals`); the nearest solution to a reference is a 1-D
minimization over them, and a pose path is followed by continuing the previous solution.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from planner._checks import (
    MAX_MAGNITUDE,
    MAX_PER_INTERVAL,
    as_matrix,
    as_pose,
    as_vector,
    check_count,
    check_margin,
    check_number,
)
from planner.errors import InvalidInput, Unreachable
from planner.ik.interval_sets import merge_intervals
from planner.ik.panda import native
from planner.ik.panda.closed_form import (
    _FREE_GRID,
    _FREE_ITERS,
    ELBOW_CONTINUUM,
    LIMIT_TOL,
    N_BRANCHES,
    SINGULAR_SPLIT,
    branches,
    elbow_g,
    flange,
    free_plane_rows,
    joint_margins,
    shoulder_sum,
    split_shoulder,
    split_shoulders,
)
from planner.ik.panda.continuum import ContinuumRefiner
from planner.ik.panda.intervals import N_GRID, Scan, evaluate, scan
from planner.ik.panda.structure import PandaParams, describe, recognize
from planner.ik.verification import verified_rows

__all__ = ["PandaIK"]

_FK_TOL = 1e-9  # m and rad: every answer reproduces its pose this closely by forward kinematics ...
_DEFECT_GAIN = 4.0  # ... plus this many times the pose's own defect (max |RᵀR − I|) per metre / radian
_GOLDEN = 0.5 * (math.sqrt(5.0) - 1.0)
_GOLDEN_ITERS = 40
_POSE_TOL = 1e-6  # the rigid-transform test of planner._checks.as_pose


class PandaIK:
    """Closed-form inverse kinematics of a Franka Emika Panda (any tip along the flange axis).

    Parameters
    ----------
    arm : Arm
        An arm whose joint placements have the Panda structure (see
        :func:`planner.ik.panda.recognize`), e.g. ``from_urdf(panda.urdf, tip="panda_hand")``
        (also ``panda_link8``, ``panda_hand_tcp``). Other arms raise :class:`InvalidInput`.

    Notes
    -----
    The redundancy parameter is q7 [rad]. There are eight branches b = 4 i_e + 2 i_ψ + i_s
    (:mod:`planner.ik.panda.closed_form`); ``solve_batch`` returns them in that order.
    Every returned configuration is within the limits and reproduces the pose by forward
    kinematics (the product of the arm's joint placements) to 1e-9.

    The q7 search runs compiled (``q7_search.c``, :mod:`planner.ik.panda.native`) when its
    library is available (``compiled`` is True), else in NumPy (the reference: the same
    intervals and solutions).
    """

    n_branches = N_BRANCHES

    def __init__(self, arm):
        params = recognize(arm)
        if params is None:
            raise InvalidInput(
                f"PandaIK needs an arm with the Franka Panda's kinematic structure, got {arm!r}: "
                f"{describe(arm)}; use planner.ik.solve_numeric for other arms"
            )
        self._setup(arm, params, compiled=True)

    def _setup(self, arm, params: PandaParams, *, compiled: bool) -> None:
        self.arm = arm
        self.params = params
        self.lower, self.upper = params.lower.copy(), params.upper.copy()
        reach = params.d3 + abs(params.a4) + abs(params.a5) + params.d5 + params.a7 + abs(params.tip_offset)
        reach += float(np.linalg.norm(params.base[:3, 3]))
        self._tol_gain = (_DEFECT_GAIN * reach, _DEFECT_GAIN)
        self._c = native.search_for(params, arm, (_FK_TOL, *self._tol_gain)) if compiled else None
        self._inner: dict[float, PandaIK] = {}  # margin → this solver with shrunk limits (see nearest)
        self._refiner = ContinuumRefiner(arm, params, self._passes, self._split, self._window_nearest)

    @property
    def compiled(self) -> bool:
        """True when the q7 search runs compiled."""
        return self._c is not None

    def reference(self) -> PandaIK:
        """Return this solver on the NumPy path only (the reference the compiled search is held to)."""
        ref = object.__new__(PandaIK)
        ref._setup(self.arm, self.params, compiled=False)
        return ref

    def _evaluate(self, R7, P7, t):
        return evaluate(self.params, R7, P7, t) if self._c is None else self._c.evaluate(R7, P7, t)

    def __repr__(self) -> str:
        """Return ``PandaIK(d3=…, a4=…, a5=…, d5=…, a7=…, tip=(angle, offset))`` (its parameters)."""
        p = self.params
        tip = f"({p.tip_angle:.6g}, {p.tip_offset})"
        return f"PandaIK(d3={p.d3}, a4={p.a4}, a5={p.a5}, d5={p.d5}, a7={p.a7}, tip={tip})"

    # -- one q7 ---------------------------------------------------------------------
    def _at(self, T, t: float, ref=None) -> np.ndarray:
        """Return the feasible rows (k, 7) at q7 = t, clipped (unverified).

        Singular shoulders are split nearest to ``ref`` (:meth:`_split`).
        """
        if not self.lower[6] <= t <= self.upper[6]:
            return np.empty((0, 7))
        R7, P7 = flange(self.params, T)
        q, M = self._evaluate(R7, P7, np.array([t]))
        rows = q[0][M[0] >= 0]
        rows = np.clip(rows, self.lower, self.upper)
        return self._split(rows, ref, T)

    def _split(self, rows: np.ndarray, ref, T, wts=None) -> np.ndarray:
        """Re-split the singular shoulders of ``rows`` nearest to ``ref`` within the limits.

        At |sin q2| < 1e-6 only q1 + q3 is well determined (:func:`shoulder_sum`): re-split
        it nearest to ``ref`` (to (0, 0) without one) in the ``wts`` norm within the limits
        (:func:`split_shoulder`), kept where it still reproduces the pose T.
        """
        R7 = None
        for r in rows:
            if abs(math.sin(r[1])) < SINGULAR_SPLIT:
                R7 = flange(self.params, T)[0] if R7 is None else R7
                sp = split_shoulder(self.params, shoulder_sum(self.params, R7, r), ref, wts)
                if sp is not None:
                    new = r.copy()
                    new[0], new[2] = sp
                    if self._passes(T[None], new[None, None])[0, 0]:
                        r[:] = new
        return rows

    def solve(self, T, q7) -> np.ndarray:
        """Return the solutions at q7 within the limits: array (k, 7), k ≤ 8, in branch order.

        A q7 outside its limits, or at which the pose is out of reach or only reachable
        outside the limits, gives k = 0 (use :meth:`intervals` to find feasible q7). At a
        singular shoulder (q2 = 0: a continuum q1 + q3 = const) the split nearest to
        q1 = q3 = 0 is returned; on the elbow's continuum (joint 5's axis through the
        shoulder, every arm plane holding) the plane of the largest margin to the limits.
        """
        c = self._c
        if c is not None and _plain(T, (4, 4)):
            t = q7 if type(q7) is float and math.isfinite(q7) else check_number(q7, "q7 [rad]")
            k, rows = c.solve(T, t, _POSE_TOL)
            if k >= 0:
                return rows
            if k <= -3:
                return self._verified(T, rows, "solve")  # raises SolverError with the details
            as_pose(T, "T", bound=MAX_MAGNITUDE)  # k = −1: not a rigid transform; as_pose says why
        T = as_pose(T, "T", bound=MAX_MAGNITUDE)
        t = check_number(q7, "q7 [rad]")
        if c is not None:
            k, rows = c.solve(np.ascontiguousarray(T), t, -1.0)
            return rows if k >= 0 else self._verified(T, rows, "solve")
        rows = self._at(T, t)
        return self._verified(T, _unique(rows), "solve")

    def solve_batch(self, Ts, q7s) -> tuple[np.ndarray, np.ndarray]:
        """Vectorized :meth:`solve`: Ts (N, 4, 4), q7s (N,) → q (N, 8, 7), ok (N, 8).

        ``q[i, b]`` is branch b for pose i at q7s[i]; ``ok[i, b]`` says it exists, is within
        the limits and reproduces the pose; where not ok, q is NaN.
        """
        Ts = as_matrix(Ts, (-1, 4, 4), "Ts", bound=MAX_MAGNITUDE)
        t = as_vector(q7s, Ts.shape[0], "q7s")
        _check_rigid(Ts)
        if self._c is not None:
            return self._c.solve_batch(Ts, t)
        R7, P7 = flange(self.params, Ts)
        q, M = evaluate(self.params, R7, P7, t)
        ok = (M >= 0) & ((t >= self.lower[6]) & (t <= self.upper[6]))[:, None]
        q = np.clip(q, self.lower, self.upper)
        ok &= self._passes(Ts, q)
        q[~ok] = np.nan
        return q, ok

    # -- the whole redundancy -------------------------------------------------------
    def scan(self, T, *, window=None, n_grid: int = N_GRID) -> Scan:
        """Return the q7 grid of all branches and the refined per-branch intervals.

        The NumPy reference, :func:`planner.ik.panda.intervals.scan`.
        """
        T = as_pose(T, "T", bound=MAX_MAGNITUDE)
        R7, P7 = flange(self.params, T)
        return scan(self.params, R7, P7, window=window, n_grid=n_grid)

    def _branch_intervals(self, T) -> list[list[tuple[float, float]]]:
        """Return the eight branches' intervals of a validated pose T."""
        return self._scan_intervals(T)[0]

    def _scan_intervals(self, T) -> tuple[list[list[tuple[float, float]]], bool]:
        """Return the eight branches' intervals of a validated pose T and :attr:`Scan.approximate`."""
        if self._c is not None:
            out = self._c.scan(np.ascontiguousarray(T), float(self.lower[6]), float(self.upper[6]), N_GRID)
            assert out is not None  # T is not tested (pose_tol < 0)
            return out
        R7, P7 = flange(self.params, T)
        sc = scan(self.params, R7, P7)
        return sc.branch_intervals, sc.approximate

    def intervals(
        self, T, *, branch: int | None = None, collision=None, **options
    ) -> list[tuple[float, float]]:
        """Feasible q7 intervals [(lo, hi), ...] (rad, sorted) under all seven limits.

        ``branch`` ∈ 0…7 gives that branch's intervals; the default is their union. An
        empty list means the pose has no solution within the limits; (a, a) is an
        isolated feasible q7.

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), only the
        parameters whose solution is also collision-free on the exact model (clearance ≥ its
        margin): :func:`planner.ik.collision_free.intervals` (``options`` go to it).

        Next to the elbow's continuum (pybullet's q4 upper limit 0, at q4 = 0) the arm plane is
        chosen per q7 over a band of ~2e-9 rad, whose cells are not searched for windows
        (:mod:`.intervals`, "chosen rows"): the list is then an
        :class:`~planner.ik.near.ApproximateIntervals` (``approximate`` True). Every q7 inside
        an interval still has checked solutions.
        """
        if collision is not None:
            from planner.ik.collision_free import intervals

            return intervals(self, T, collision, branch=branch, **options)
        integer = isinstance(branch, (int, np.integer)) and not isinstance(branch, bool)
        if branch is not None and not (integer and 0 <= int(branch) < N_BRANCHES):
            raise InvalidInput(f"branch must be an integer in 0…7 (or None for all), got {branch!r}")
        out = None
        if self._c is not None and _plain(T, (4, 4)):  # C tests T as as_pose does
            out = self._c.scan(T, float(self.lower[6]), float(self.upper[6]), N_GRID, pose_tol=_POSE_TOL)
        if out is None:
            out = self._scan_intervals(as_pose(T, "T", bound=MAX_MAGNITUDE))
        per, approximate = out
        ivs = merge_intervals([iv for ivs in per for iv in ivs]) if branch is None else list(per[int(branch)])
        return _marked(ivs) if approximate else ivs

    def solve_all(self, T, *, per_interval: int = 9, collision=None) -> np.ndarray:
        """Feasible solutions spread over every interval of every branch: (m, 7).

        ``per_interval`` (1 … MAX_PER_INTERVAL = 10 000) evenly spaced q7 per interval and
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
        T = as_pose(T, "T", bound=MAX_MAGNITUDE)
        per = self._branch_intervals(T)
        if not any(per):
            raise Unreachable(self.why_unreachable(T))
        R7, P7 = flange(self.params, T)
        out = []
        for b, ivs in enumerate(per):
            for lo, hi in ivs:
                t = np.linspace(lo, hi, count) if hi > lo else np.array([lo])
                q, M = self._evaluate(R7, P7, t)
                out.append(q[M[:, b] >= 0, b])
        Q = self._split(np.clip(np.concatenate(out), self.lower, self.upper), None, T)
        return self._verified(T, Q, "solve_all")

    def nearest(self, T, q_ref, *, weights=None, margin: float = 0.0, collision=None) -> np.ndarray:
        """Return the feasible solution (7,) nearest to q_ref.

        It is argmin Σ w_j (q_j − q_ref,j)², global over every branch and interval as far as
        the q7 scan resolves them (a window narrower than the scan's cells and missed by its
        hidden-window test is not searched: see "What is proved" in
        :mod:`planner.ik.panda.intervals`).

        D_b(q7) = Σ w_j (q_b,j(q7) − q_ref,j)² is minimized over each branch's intervals:
        interval ends and every local minimum on the q7 grid, refined by golden-section
        search over its two grid cells (to ~1e-9 rad in q7), and the partial cell between an
        interval's end and its first (last) grid point when that point is not one (near a
        reach or limit event a branch can turn within a cell). The solutions at
        q7 = q_ref,7 bound the minimum, U, and D ≥ w_7 (q7 − q_ref,7)² confines the search to
        |q7 − q_ref,7| ≤ √(U / w_7). Raises :class:`Unreachable` when there is no solution.
        (Compiled, Brent's method replaces the golden sections, and a search whose bracket's
        cell lower bound of D exceeds the best distance found so far is skipped: see
        :mod:`planner.ik.panda.native`.) Next to the shoulder's or the elbow's continuum or to
        a limit (q_ref or the answer: |sin q2| < 1e-3, |q4 − q4*| < 1e-2; q_ref: a joint within
        1e-6 of a limit), where the closed form is ill-conditioned, a local solve on the arm's own
        kinematics from q_ref and from the answer also runs and a checked, nearer result
        replaces the answer (:mod:`planner.ik.panda.continuum`).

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
        c = self._c
        if (
            c is not None
            and weights is None
            and type(margin) is float
            and margin == 0.0
            and _plain(T, (4, 4))
            and _plain(q_ref, (7,))
        ):
            # one call: C tests T and q_ref as as_pose and check_q do (else they run and say why)
            status, q, _, _ = c.nearest(T, q_ref, None, N_GRID, pose_tol=_POSE_TOL, q_bound=MAX_MAGNITUDE)
            if status == 0:
                return self._continuum(T, q_ref, q, None)
            if status == 1:
                raise Unreachable(self.why_unreachable(T))
            if status == 3:  # no candidate passed the check: the NumPy search's, else SolverError
                return self._checked_nearest(T, q_ref, None)
        T = as_pose(T, "T", bound=MAX_MAGNITUDE)
        q_ref = self.arm.check_q(q_ref, "q_ref")
        wts = None if weights is None else as_vector(weights, 7, "weights")
        if wts is not None and (np.any(wts < 0) or not np.any(wts > 0)):
            raise InvalidInput("weights must be ≥ 0 with at least one > 0")
        if type(margin) not in (int, float) or margin != 0:  # anything but a plain 0: checked
            try:
                return self._shrunk(margin)._checked_nearest(T, q_ref, wts)
            except Unreachable:
                pass  # no solution keeps the margin: the nearest within the full limits
        return self._checked_nearest(T, q_ref, wts)

    def _checked_nearest(self, T, q_ref, wts) -> np.ndarray:
        """Return :meth:`_nearest`'s answer once it passes the answer check.

        When the compiled search's candidates all fail the check, the NumPy search's (its
        own candidates, nearest first) is returned if it passes; only when none does is
        :class:`SolverError` raised.
        """
        q, _, _, checked = self._nearest(T, q_ref, wts)
        if not checked and self._c is not None:
            q, _, _, checked = self.reference()._nearest(T, q_ref, wts)
        q = q if checked else self._verified(T, q, "nearest")
        return self._continuum(T, q_ref, q, wts)

    def _continuum(self, T, q_ref, q, wts) -> np.ndarray:
        """Return the checked answer q, or a nearer one of the local solve next to a continuum.

        Only when q_ref or q is next to the shoulder's or the elbow's continuum, or q_ref next
        to a limit (:class:`.continuum.ContinuumRefiner`: every result passes the answer check).
        """
        ref = self._refiner
        return ref.nearest(T, q_ref, q, wts) if ref.runs(T, q_ref, q) else q

    def _shrunk(self, margin) -> PandaIK:
        """Return this solver with every joint range shrunk by ``margin`` rad at both ends (cached)."""
        m = check_margin(margin, self.lower, self.upper)
        if m not in self._inner:
            p = dataclasses.replace(self.params, lower=self.lower + m, upper=self.upper - m)
            inner = object.__new__(PandaIK)
            inner._setup(self.arm, p, compiled=self._c is not None)
            self._inner[m] = inner
        return self._inner[m]

    def _window_nearest(self, T, q_ref, wts, window, cells: int) -> np.ndarray | None:
        """Return the checked nearest solution (7,) with q7 in ``window`` (lo, hi) [rad], or None.

        The search of :meth:`_nearest` restricted to the window, its grid ``cells`` cells
        across it (the scan's step is q7's range / n_grid); None when the window holds no
        feasible q7 or no candidate passes the answer check.
        """
        n_grid = math.ceil((self.upper[6] - self.lower[6]) * cells / (window[1] - window[0]))
        try:
            q, _, _, checked = self._nearest(T, q_ref, wts, restrict=window, n_grid=min(n_grid, 2**30))
        except Unreachable:
            return None
        return q if checked else None

    def _nearest(
        self, T, q_ref, wts, *, restrict=None, n_grid: int = N_GRID
    ) -> tuple[np.ndarray, int, float, bool]:
        """Return (q, branch, q7, checked) minimizing D over the intervals.

        ``restrict`` = (lo, hi): q7 window only; Unreachable when it holds no feasible q7.
        ``n_grid``: the scan's grid cells over q7's whole range.
        ``checked`` says q has passed the answer check: of the candidates (interval ends, grid
        points, refined minima) the nearest that passes it is returned, so a candidate that
        fails gives way to the next (compiled: of the eight nearest); when none passes, the
        nearest, unchecked.
        """
        if self._c is not None:
            T, q_ref = np.ascontiguousarray(T, dtype=float), np.ascontiguousarray(q_ref, dtype=float)
            status, q, b, t = self._c.nearest(T, q_ref, wts, n_grid, restrict)
            if status == 1:
                if restrict is not None:
                    raise Unreachable("no feasible q7 in the window")
                raise Unreachable(self.why_unreachable(T))
            return q, b, t, status == 0
        wts = np.ones(7) if wts is None else wts
        R7, P7 = flange(self.params, T)
        r7 = float(q_ref[6])
        cands = []  # (D, q7, branch, q)
        window = restrict
        t_ref = min(max(r7, self.lower[6]), self.upper[6])
        if restrict is None or restrict[0] <= t_ref <= restrict[1]:
            q0, M0 = evaluate(self.params, R7, P7, np.array([t_ref]))
            for b in np.flatnonzero(M0[0] >= 0):
                row = self._split(np.clip(q0[0, b][None], self.lower, self.upper), q_ref, T, wts)[0]
                cands.append((float(np.sum(wts * (row - q_ref) ** 2)), t_ref, int(b), row))
            if cands and wts[6] > 0:
                U = min(c[0] for c in cands)
                r = math.sqrt(U / wts[6]) * (1 + 1e-9) + 1e-12
                lo, hi = r7 - r, r7 + r
                if restrict is not None:
                    lo, hi = max(lo, restrict[0]), min(hi, restrict[1])
                window = (lo, hi)
        sc = scan(self.params, R7, P7, window=window, n_grid=n_grid)
        if not any(sc.branch_intervals) and not cands:
            if restrict is not None:
                raise Unreachable("no feasible q7 in the window")
            self._require(sc, T)
        # the interval ends (feasible by construction), then the grid
        for b, ivs in enumerate(sc.branch_intervals):
            t_end = np.array([x for iv in ivs for x in iv])
            if t_end.size:
                q_end, M_end = evaluate(self.params, R7, P7, t_end)
                for t_e, row, m in zip(t_end, q_end[:, b], M_end[:, b], strict=True):
                    if m >= 0:  # a singular shoulder split as the answer will be (an end at a limit)
                        row = self._split(np.clip(row, self.lower, self.upper)[None], q_ref, T, wts)[0]
                        cands.append((float(np.sum(wts * (row - q_ref) ** 2)), float(t_e), b, row))
        D = np.where(sc.ok, (wts * (sc.q - q_ref) ** 2).sum(axis=-1), np.inf)
        for b in range(N_BRANCHES):
            d = D[:, b]
            fin = np.flatnonzero(np.isfinite(d))
            if not fin.size:
                continue
            k = int(fin[np.argmin(d[fin])])
            cands.append((float(d[k]), float(sc.theta[k]), b, sc.q[k, b]))
            # a singular shoulder on the grid (a shoulder event) split as the answer will be
            for k in fin[np.abs(np.sin(sc.q[fin, b, 1])) < SINGULAR_SPLIT]:
                row = self._split(np.clip(sc.q[k, b], self.lower, self.upper)[None], q_ref, T, wts)[0]
                cands.append((float(np.sum(wts * (row - q_ref) ** 2)), float(sc.theta[k]), b, row))
            if self.params.elbow_singular:  # an elbow on its continuum: its arm plane nearest to q_ref
                live, g = elbow_g(self.params, R7, P7, sc.theta[fin], b // 4)
                on = fin[np.hypot(g[:, 0], g[:, 1]) < ELBOW_CONTINUUM]
                if on.size:
                    rows, ok = self._free_nearest(T, R7, P7, sc.theta[on], b, q_ref, wts)
                    for k, row in zip(on[ok], rows[ok], strict=True):
                        cands.append((float(np.sum(wts * (row - q_ref) ** 2)), float(sc.theta[k]), b, row))
        # local minima of D along each branch inside an interval, searched over their two
        # cells; a run's first (last) grid point that is not one, over the partial cell back to
        # (on to) the interval's end, where the branch may turn faster than the grid resolves
        starts, ends, brs = [], [], []
        inf = np.full((1, N_BRANCHES), np.inf)
        Dl = np.concatenate([inf, D[:-1]])
        Dr = np.concatenate([D[1:], inf])
        loc = np.isfinite(D) & (D <= Dl) & (D <= Dr)
        first = np.isfinite(D) & ~loc & ~np.isfinite(Dl)
        last = np.isfinite(D) & ~loc & ~np.isfinite(Dr)
        theta, top = sc.theta, sc.theta.size - 1
        for mask, side in ((loc, 0), (first, -1), (last, 1)):
            for i, b in zip(*np.nonzero(mask), strict=True):
                iv = next((iv for iv in sc.branch_intervals[b] if iv[0] <= theta[i] <= iv[1]), None)
                if iv is None or iv[1] <= iv[0]:
                    continue
                a = max(iv[0], theta[max(i - 1, 0)]) if side <= 0 else theta[i]
                c = min(iv[1], theta[min(i + 1, top)]) if side >= 0 else theta[i]
                if c > a:
                    starts.append(a)
                    ends.append(c)
                    brs.append(b)
        if starts:
            t, q = self._golden_min(R7, P7, np.array(starts), np.array(ends), np.array(brs), q_ref, wts)
            for k in range(t.size):
                if np.all(np.isfinite(q[k])):
                    cands.append((float(np.sum(wts * (q[k] - q_ref) ** 2)), float(t[k]), int(brs[k]), q[k]))
        if not cands:
            raise Unreachable(self.why_unreachable(T))
        ordered = sorted(cands, key=lambda c: c[0])
        for _, t, b, row in ordered:
            q = self._split(np.clip(np.array(row, dtype=float)[None], self.lower, self.upper), q_ref, T, wts)
            if self._passes(T[None], q[None])[0, 0]:
                return q[0], b, t, True
        _, t, b, row = ordered[0]
        q = self._split(np.clip(np.array(row, dtype=float)[None], self.lower, self.upper), q_ref, T, wts)
        return q[0], b, t, False

    def _free_nearest(self, T, R7, P7, t: np.ndarray, b: int, q_ref, wts) -> tuple[np.ndarray, np.ndarray]:
        """Return (rows (n, 7), ok (n,)): branch b's flip at each q7 = t (n,) on the elbow's continuum.

        At each q7, of the arm planes ψ (all hold there, :func:`.closed_form.free_plane_rows`)
        the one whose clipped row is within the limits and minimizes D: ``_FREE_GRID`` planes,
        then golden sections on the best one's two cells (every q7 searched together, each on
        its own); ``ok`` is False where no plane is within the limits or the row fails the
        answer check.
        """
        n = _FREE_GRID
        step = 2.0 * math.pi / n

        def dist(psi: np.ndarray):  # psi (n, k) → D (n, k), rows (n, k, 7)
            rows = free_plane_rows(self.params, R7, P7, t, b // 4, psi)[..., b % 2, :]
            sing = np.abs(np.sin(rows[..., 1])) < SINGULAR_SPLIT  # a singular shoulder too
            if sing.any():
                r = rows[sing]
                q1, q3, fits = split_shoulders(self.params, r[:, 0] + r[:, 2], q_ref, wts)
                r[fits, 0], r[fits, 2] = q1[fits], q3[fits]
                rows[sing] = r
            inside = (joint_margins(self.params, rows) + LIMIT_TOL >= 0).all(axis=-1)
            rows = np.clip(rows, self.lower, self.upper)
            return np.where(inside, (wts * (rows - q_ref) ** 2).sum(axis=-1), np.inf), rows

        d, _ = dist(np.broadcast_to(-math.pi + step * np.arange(n), (t.size, n)))
        k = np.argmin(d, axis=1)
        dk = d[np.arange(t.size), k]
        lo, hi = -math.pi + step * k - step, -math.pi + step * k + step
        for _ in range(_FREE_ITERS):
            x1, x2 = hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo)
            f = dist(np.stack([x1, x2], axis=1))[0]
            left = f[:, 0] <= f[:, 1]
            lo, hi = np.where(left, lo, x1), np.where(left, x2, hi)
        f, rows = (v[:, 0] for v in dist(0.5 * (lo + hi)[:, None]))
        back = ~(f <= dk)  # the refined plane no nearer than the grid's best: the grid's
        if back.any():
            f_k, rows_k = (v[:, 0] for v in dist((-math.pi + step * k)[:, None]))
            f, rows = np.where(back, f_k, f), np.where(back[:, None], rows_k, rows)
        ok = np.isfinite(dk) & np.isfinite(f) & self._passes(T[None], rows[None])[0]
        return rows, ok

    def _golden_min(self, R7, P7, a, b, br, q_ref, wts):
        """Golden-section minimization of D_br on [a, b] (vectorized over searches): (q7, q)."""
        idx = np.arange(a.size)

        def f(x):
            q, M = evaluate(self.params, R7, P7, x)
            qb = q[idx, br]
            d = (wts * (np.clip(qb, self.lower, self.upper) - q_ref) ** 2).sum(axis=-1)
            return np.where(M[idx, br] >= 0, d, np.inf), qb

        x1 = b - _GOLDEN * (b - a)
        x2 = a + _GOLDEN * (b - a)
        f1, f2 = f(x1)[0], f(x2)[0]
        for _ in range(_GOLDEN_ITERS):
            left = f1 <= f2
            b = np.where(left, x2, b)
            a = np.where(left, a, x1)
            x1, x2 = np.where(left, b - _GOLDEN * (b - a), x2), np.where(left, x1, a + _GOLDEN * (b - a))
            fn = f(np.where(left, x1, x2))[0]
            f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        t = np.where(f1 <= f2, x1, x2)
        val, q = f(t)
        q = np.where(np.isfinite(val)[:, None], q, np.nan)
        return t, q

    def follow(self, Ts, *, q0=None, dt: float = 0.01, collision=None):
        """Joint trajectory for hand poses Ts (N, 4, 4): see :func:`planner.ik.panda.follow.follow`.

        With ``collision`` (a :class:`~planner.collision.CollisionModel` of this arm), every
        sample that collides becomes the free solution nearest to the previous one and the path
        is followed again from there (:func:`planner.ik.collision_free.follow`).
        """
        if collision is not None:
            from planner.ik.collision_free import follow as free_follow

            return free_follow(self, Ts, collision, q0=q0, dt=dt)
        from planner.ik.panda.follow import follow

        return follow(self, Ts, q0=q0, dt=dt)

    # -- verification ---------------------------------------------------------------
    def _passes(self, Ts: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Return (N, k) True where Q[i, j] passes the answer check.

        True where Q[i, j] (Q (N, k, 7); NaN rows fail) is within the limits and its forward
        kinematics (the product of the arm's joint placements, ``arm.fk_batch``) reproduces
        Ts[i] (N, 4, 4): position ≤ 1e-9 m + 4·reach·d, every rotation entry ≤ 1e-9 + 4·d,
        d = max |RᵀR − I| the pose's own defect.
        """
        if self._c is not None:
            return self._c.verify(Ts, Q)
        N, k = Q.shape[:2]
        fin = np.isfinite(Q).all(axis=-1)
        F = self.arm.fk_batch(np.where(fin[..., None], Q, 0.0).reshape(-1, 7)).reshape(N, k, 4, 4)
        pos = np.linalg.norm(F[..., :3, 3] - Ts[:, None, :3, 3], axis=-1)
        rot = np.abs(F[..., :3, :3] - Ts[:, None, :3, :3]).max(axis=(-2, -1))
        R = Ts[:, :3, :3]
        defect = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))[:, None]
        gain_p, gain_r = self._tol_gain
        within = ((Q >= self.lower) & (Q <= self.upper)).all(axis=-1)
        return fin & within & (pos <= _FK_TOL + gain_p * defect) & (rot <= _FK_TOL + gain_r * defect)

    def _verified(self, T: np.ndarray, Q: np.ndarray, what: str) -> np.ndarray:
        """Q ((k, 7) or (7,)) unchanged when every row passes :meth:`_passes`, else SolverError."""
        return verified_rows(what, T, Q, self._passes, lambda q: self.arm.fk_batch(q[None])[0])

    # -- failures -------------------------------------------------------------------
    def _require(self, sc: Scan, T: np.ndarray) -> None:
        if not any(sc.branch_intervals):
            raise Unreachable(self.why_unreachable(T))

    def why_unreachable(self, T) -> str:
        """Return a sentence saying why T has no solution: out of reach, or which joint limits."""
        T = as_pose(T, "T", bound=MAX_MAGNITUDE)
        p = self.params
        R7, P7 = flange(p, T)
        t = np.linspace(p.lower[6], p.upper[6], 2001)
        q, mr, mp = branches(p, R7, P7, t)
        if not np.any(mr >= 0):
            return (
                "hand pose out of reach: for no q7 within its limits is the wrist centre (joints 5 and 6) "
                "at a distance from the shoulder that the elbow triangle can close; move the target closer"
            )
        if not np.any((mr >= 0) & (mp >= 0)):
            return (
                "hand pose out of reach: for no q7 can joint 6's axis be perpendicular to joint 5's "
                "(no arm plane fits the hand orientation); change the hand orientation"
            )
        exists = (mr >= 0) & (mp >= 0)
        viol = np.maximum(p.lower - q, 0.0) + np.maximum(q - p.upper, 0.0)
        total = np.where(exists, viol.sum(axis=-1), np.inf)
        i, b = np.unravel_index(int(np.argmin(total)), total.shape)
        names = self.arm.joint_names
        parts = [
            f"{names[j]} by {np.degrees(viol[i, b, j]):.2f}°" for j in range(7) if viol[i, b, j] > LIMIT_TOL
        ]
        return (
            "hand pose reachable only outside the joint limits: the least-violating solution "
            f"(q7 = {np.degrees(t[i]):.2f}°, branch {b}) exceeds " + ", ".join(parts)
        )


def _marked(ivs: list) -> list:
    """Return ivs as :class:`~planner.ik.near.ApproximateIntervals`: the scan met the elbow's continuum."""
    from planner.ik.near import ApproximateIntervals  # here: planner.ik.near imports this package

    out = ApproximateIntervals(ivs)
    out.source = "closed form at the elbow's continuum (q4 = 0): arm planes chosen per q7, cells not searched"
    return out


def _plain(x, shape: tuple[int, ...]) -> bool:
    """Return whether x is a C-contiguous float64 ndarray of this shape.

    The compiled fast paths take such an x as is. A pose (4, 4) must also have its
    translation within ±MAX_MAGNITUDE [m] (NaN: not plain), as ``as_pose(T, bound=...)``
    requires: the C tests the rest.
    """
    if type(x) is not np.ndarray or x.shape != shape or x.dtype != np.float64 or not x.flags.c_contiguous:
        return False
    if shape != (4, 4):
        return True
    # x.item(k): the flat entry k as a Python float (no view, no list): x[0, 3], x[1, 3], x[2, 3]
    return (
        abs(x.item(3)) <= MAX_MAGNITUDE
        and abs(x.item(7)) <= MAX_MAGNITUDE
        and abs(x.item(11)) <= MAX_MAGNITUDE
    )


def _unique(rows: np.ndarray) -> np.ndarray:
    """Rows (k, 7) without repeats (branches that meet: the stretched elbow, a flat arm plane)."""
    keep: list[np.ndarray] = []
    for r in rows:
        if not any(np.max(np.abs(r - s)) <= 1e-12 for s in keep):
            keep.append(r)
    return np.array(keep).reshape(-1, 7)


def _check_rigid(Ts: np.ndarray) -> None:
    R = Ts[:, :3, :3]
    gram = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    bad = (gram > 1e-6) | (np.linalg.det(R) <= 0) | (np.abs(Ts[:, 3] - [0, 0, 0, 1]).max(axis=1) > 1e-6)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidInput(
            f"Ts[{i}] is not a rigid transform ({int(bad.sum())} of {Ts.shape[0]} are not): "
            "the rotation block must be orthonormal with det +1 and the last row (0, 0, 0, 1)"
        )
