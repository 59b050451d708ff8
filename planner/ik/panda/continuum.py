"""The Panda's nearest solution next to its continua, by a certified local solve.

Two continua: the shoulder's (q2 = 0: z3 = z1, only q1 + q3 is determined) and, on an arm
whose q4 reaches it, the elbow's (joint 5's axis through the shoulder: at q4 = q4* every arm
plane ψ holds, ``PandaParams.elbow_singular``). Next to them the closed form is
ill-conditioned (the arm plane is determined only to ~ε / |q4 − q4*|, the split of q1 + q3
to ~ε / |sin q2|): on a URDF written with rounded constants the ideal arm's closed form is
then up to 1e-5 rad off, and a joint next to its limit can be computed over it, which drops
the branch. There the nearest solution to q_ref,

    q* = argmin Σ w_j (q_j − q_ref,j)²   s.t.   T(q) = T*,   lower ≤ q ≤ upper,

is also sought locally on the arm's own kinematics (:class:`planner.ik.polish.Polisher`):

* from q_ref clipped into the limits: Newton onto T(q) = T* (a near q_ref reaches the
  family of q_ref's arm plane and split), then the descent along the solutions to the
  locally nearest one;
* from the closed form's answer: the same polish and descent (its accuracy to 1e-12).

On the shoulder's continuum (|sin q2| < SINGULAR_SPLIT) the descent leaves the split of
q1 + q3 where it stalls (the two columns of J are equal there: the split is free to first
order, and nothing pulls it to q_ref): each result is re-split nearest to q_ref (PandaIK's
``_split``, kept where it passes the check) and descended again. Both at once (q2 = 0 and q4
next to q4*: the axes of joints 1, 3 and 5 nearly on one line), a pose error τ buys a
distance ~τ / |q4 − q4*| along the nearly free turn q1 + q3 against q5: the descents stop at
‖e‖ ≤ :data:`DESCENT_TOL` = 1e-12, the tightest tolerance of ``solve_numeric``, so that the
two answer the same problem.

**The aligned arm.** On an arm whose elbow continuum is at sin q4* = 0 with the wrist centre on
joint 3's axis there (pybullet's Panda: q4* = 0, a4 + a5 = 0), at q2 = 0 and q4 = q4* the axes
of joints 1, 3 and 5 are one line through S and W* = (0, 0, d3 + a5 sin q4* + d5 cos q4*)
(shoulder frame): the pose depends on q1 + q3 + q5 only, and the solutions at that q7 are a
plane of (q1, q3, q5). Next to it (q2, q4 − q4* ~ 1e-6) the closed form picks an arbitrary
member at every q7 and the descents stall on the nearly flat family. When the circle of
wrist centres W(q7) = P7 − a7 (cos q7 x7 − sin q7 y7) passes within :data:`NEAR_ALIGNED` of W*,
a third start is taken on the aligned set: q_ref with q2 = 0, q4 = q4* and q7 the q7* of the
circle's nearest point to W*,

    |W(q7) − W*|² = |v|² + a7² − 2 a7 (cos q7 v·x7 − sin q7 v·y7),   v = P7 − W*,
    q7* = atan2(−v·y7, v·x7),

and the same start with q4 held :data:`_OFF_ALIGNED` off q4* inside its limits and polished
over the other joints (at q4 = q4* the pose leaves q5 free to first order, off it it fixes q5;
q2 = 0 and q4 = q4* on its limit attract the free polish with q5 wrong, ‖e‖ ~ 1e-9), each
polished onto T (Gauss–Newton where the damped polish stalls at the singular root; on it, q2 = 0
and q4 = q4* on a limit, both can stall at ‖e‖ ~ 1e-9: a seed within :data:`_ALIGNED_SEED` is
kept, descended and checked like the others, and its rows are polished to 5e-13 again). Off the
aligned set by (q2, q4 − q4*) only a part of that plane stays free to the pose's precision
(q1 + q3 when |q2| is the smaller, q3 + q5 when |q4 − q4*| is), so next to the aligned set
every start's polished row gives three more: its (q1, q3, q5), (q1, q3) and (q3, q5) moved
along their sum to the point nearest to q_ref within the limits (the weighted projection
x_j = clip(q_ref,j + λ / w_j), λ by bisection on the sum), each polished again and descended.
Where both continua meet a limit (q2 = 0, q4 within 1e-7 of q4* = its upper limit 0) those
polishes can stall short of 5e-13 (q4 pinned on the limit at the singular root) and the closed
form's feasible q7 is a window ~1e-7 rad wide, inside one scan cell, along which (q1, q3, q5)
turn by radians per nanoradian: the closed-form search of ``nearest`` is then also run in the
q7 window round q7* (:meth:`ContinuumRefiner.aligned_window`) on a grid of
:data:`_WINDOW_CELLS` cells across it; its checked answer is a candidate and a start.

Each result is a candidate only when it passes the solver's answer check (within the
limits, T(q) reproduces T* by forward kinematics): the nearest of the candidates and the
closed form's answer is returned. It runs when q_ref or the answer has |sin q2| <
:data:`NEAR_SHOULDER` or |q4 − q4*| < :data:`NEAR_CONTINUUM`, or is next to the stretched elbow
(|q4 − φ4| < :data:`NEAR_STRETCHED`: there the elbow triangle closes, the pose fixes mostly the
turn of q3 against q5 only to ~τ / |q4 − φ4| for a pose error τ, and the closed form's row at a
solution's own q7 was seen 1.4–3.9e-6 rad from it with |q4 − φ4| = 3e-8 … 1.2e-7, both
reproducing the pose to 2e-13), or q_ref has a joint within
:data:`NEAR_LIMIT` of a limit, or (an aligned arm) T is next to the aligned set; elsewhere
nothing here runs.
"""

from __future__ import annotations

import math
from operator import sub

import numpy as np

from planner.ik.panda.closed_form import SINGULAR_SPLIT, constants
from planner.ik.panda.structure import PandaParams
from planner.ik.polish import Polisher

__all__ = [
    "DESCENT_TOL",
    "NEAR_ALIGNED",
    "NEAR_CONTINUUM",
    "NEAR_LIMIT",
    "NEAR_SHOULDER",
    "NEAR_STRETCHED",
    "ContinuumRefiner",
]

NEAR_CONTINUUM = 1e-2  # rad: |q4 − q4*| of q_ref or of the answer below this: the local solve runs
NEAR_SHOULDER = 1e-3  # |sin q2| of q_ref or of the answer below this: the local solve runs
NEAR_STRETCHED = 1e-4  # rad: |q4 − φ4| of q_ref or of the answer below this: the local solve runs
NEAR_LIMIT = 1e-6  # rad: a joint of q_ref or of the answer this close to a limit: the local solve runs
_POLISHED_TOL = 5e-13  # ‖e‖ [m, rad] a polished start must reach before its descent (< DESCENT_TOL)
DESCENT_TOL = 1e-12  # ‖e‖ [m, rad] the descent keeps (planner.ik.solve_numeric's tightest tol)
NEAR_ALIGNED = 1e-3  # m: the wrist centres' circle this close to W*: the aligned start is taken
_ALIGNED_TOL = 1e-9  # |sin q4*| and |a4 + a5 cos q4* − d5 sin q4*| [m] below this: an aligned arm
_ALIGNED_SEED = 1e-6  # ‖e‖ [m, rad] an aligned start's polish must reach (a seed: polished again)
_OFF_ALIGNED = 1e-6  # rad: q4 held this far off q4* (inside the limits) in the second aligned start
_FREE_SUMS = ([0, 2, 4], [0, 2], [2, 4])  # the aligned set's free sums: both, the shoulder's, the elbow's
_PATIENCE = 20  # Newton iterations without halving ‖e‖ before a polish stops (slow at a singularity)
_WINDOW_GAPS = 16.0  # the aligned window: q7* ± (this many gaps g / |a7| + _WINDOW_MIN) (aligned_window)
_WINDOW_MIN = 1e-4  # rad: the aligned window's least half-width
_WINDOW_CELLS = 200  # the closed form's q7 search over the aligned window: this many grid cells


class ContinuumRefiner:
    """The local solve of the nearest problem next to the continua (module docstring).

    Parameters
    ----------
    arm : Arm
        The arm (its forward kinematics is the truth).
    params : PandaParams
        Its parameters; their limits [rad] are the ones the answers keep (the solver's, maybe
        shrunk by a margin), their ``elbow_singular`` the q4* of the elbow's continuum.
    passes : callable
        The solver's answer check: (Ts (N, 4, 4), Q (N, k, 7)) → (N, k) bool.
    split : callable
        The solver's re-split of singular shoulders: (rows (k, 7), q_ref, T, wts) → rows
        (PandaIK._split: q1 + q3 split nearest to q_ref where |sin q2| < SINGULAR_SPLIT and
        the split row passes the check).
    window_nearest : callable
        The solver's closed-form search in a q7 window: (T, q_ref, wts, (lo, hi) [rad],
        cells) → the checked nearest solution (7,) with q7 in the window, the window cut into
        ``cells`` grid cells, or None (none there, or none passes the check).
    """

    def __init__(self, arm, params: PandaParams, passes, split, window_nearest):
        self._params = params
        self._elbow = tuple(float(e) for e in params.elbow_singular)
        self._stretched = float(constants(params)[2])  # φ4: the elbow triangle closes
        self.lower, self.upper = params.lower, params.upper
        self._lower, self._upper = self.lower.tolist(), self.upper.tolist()  # Python floats for runs()
        self._passes = passes
        self._split = split
        self._window_nearest = window_nearest
        self._arm = arm
        self._polisher: Polisher | None = None  # built at the first local solve
        p = params
        aligned = [
            e
            for e in self._elbow
            if abs(math.sin(e)) < _ALIGNED_TOL
            and abs(p.a4 + p.a5 * math.cos(e) - p.d5 * math.sin(e)) < _ALIGNED_TOL
        ]
        # (q4*, W*_z) of the aligned set, or None; W* in the base frame; the tip turn (cos φ, sin φ)
        self._aligned = None
        self._w_base, self._tip = (0.0, 0.0, 0.0), (math.cos(p.tip_angle), math.sin(p.tip_angle))
        if aligned:
            wz = p.d3 + p.a5 * math.sin(aligned[0]) + p.d5 * math.cos(aligned[0])
            self._aligned = (aligned[0], wz)
            w = p.base[:3, 3] + wz * p.base[:3, 2]
            self._w_base = (float(w[0]), float(w[1]), float(w[2]))

    def aligned_q7(self, T: np.ndarray) -> float | None:
        """Return q7* [rad] of the aligned set (module docstring) when T is within NEAR_ALIGNED of it.

        None when it is not, or the arm is not aligned. In the base frame and Python floats
        (the dot products of the module docstring do not depend on the frame; it runs on every
        call of ``nearest`` on an aligned arm).
        """
        point = self._aligned_point(T)
        return None if point is None else point[0]

    def aligned_window(self, T: np.ndarray) -> tuple[float, float] | None:
        """Return the q7 window (lo, hi) [rad] round q7* of :meth:`aligned_q7`, or None with it.

        The wrist centres W(q7) are a circle of radius |a7| passing within the gap g of W*:
        |W(q7) − W*|² ≈ g² + a7² (q7 − q7*)², so a solution whose wrist centre is within δ
        of W* has |q7 − q7*| ≲ √(δ² − g²) / |a7|. The window, q7* ± (:data:`_WINDOW_GAPS`
        g / |a7| + :data:`_WINDOW_MIN`), holds the solutions whose wrist centre is within
        16 gaps of W* or whose q2 moves it by up to 1e-4 |a7| (q2 turns W about the shoulder,
        |W − S| ≤ 0.7 m on the Panda: |q2| up to ~1e-5). Next to the aligned set the closed
        form's feasible q7 there can be 1e-7 rad wide (q4 within 1e-7 of q4* on its limit),
        narrower than the scan's cells.
        """
        point = self._aligned_point(T)
        if point is None:
            return None
        w = _WINDOW_GAPS * point[1] / abs(self._params.a7) + _WINDOW_MIN
        return point[0] - w, point[0] + w

    def _aligned_point(self, T: np.ndarray) -> tuple[float, float] | None:
        """Return (q7* [rad], g [m]) of the circle of wrist centres' nearest point to W*, or None.

        None when the arm is not aligned or g ≥ NEAR_ALIGNED (module docstring).
        """
        if self._aligned is None:
            return None
        (wx, wy, wz), (c, s), dt, a7 = self._w_base, self._tip, self._params.tip_offset, self._params.a7
        r0 = (T.item(0), T.item(4), T.item(8))
        r1 = (T.item(1), T.item(5), T.item(9))
        r2 = (T.item(2), T.item(6), T.item(10))
        v = (T.item(3) - dt * r2[0] - wx, T.item(7) - dt * r2[1] - wy, T.item(11) - dt * r2[2] - wz)
        a = sum(vi * (c * x - s * y) for vi, x, y in zip(v, r0, r1, strict=True))  # v · x7
        b = sum(vi * (s * x + c * y) for vi, x, y in zip(v, r0, r1, strict=True))  # v · y7
        gap2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + a7 * a7 - 2.0 * abs(a7) * math.hypot(a, b)
        if not gap2 < NEAR_ALIGNED**2:
            return None
        t = math.atan2(-b, a) if a7 > 0 else math.atan2(b, -a)
        return t, math.sqrt(max(gap2, 0.0))

    def runs(self, T: np.ndarray, q_ref: np.ndarray, q: np.ndarray) -> bool:
        """Return whether the local solve runs for the pose T, q_ref (7,) and the answer q (7,).

        When q_ref or q is next to a continuum (|sin q2| < :data:`NEAR_SHOULDER`, |q4 − q4*| <
        :data:`NEAR_CONTINUUM`) or to the stretched elbow (|q4 − φ4| < :data:`NEAR_STRETCHED`),
        or q_ref has a joint within :data:`NEAR_LIMIT` of a limit (not the answer: a nearest
        answer often rests on a limit), or T is next to the aligned set.
        In Python floats: it runs on every call of ``nearest``.
        """
        r = q_ref.tolist()
        a1, a3 = q.item(1), q.item(3)
        if abs(math.sin(r[1])) < NEAR_SHOULDER or abs(math.sin(a1)) < NEAR_SHOULDER:
            return True
        if self._elbow and any(min(abs(r[3] - e), abs(a3 - e)) < NEAR_CONTINUUM for e in self._elbow):
            return True
        if min(abs(r[3] - self._stretched), abs(a3 - self._stretched)) < NEAR_STRETCHED:
            return True
        if min(min(map(sub, r, self._lower)), min(map(sub, self._upper, r))) < NEAR_LIMIT:
            return True
        return self._aligned is not None and self.aligned_q7(T) is not None

    def nearest(self, T: np.ndarray, q_ref: np.ndarray, q: np.ndarray, wts) -> np.ndarray:
        """Return the nearest to q_ref of q (a checked answer) and the local solves' results.

        T (4, 4) the pose, q_ref (7,), q (7,) [rad], wts (7,) or None (all 1). A local
        result replaces q only when it passes the answer check and is strictly nearer.
        """
        w = np.ones(7) if wts is None else wts
        best, best_d = q, float(np.sum(w * (q - q_ref) ** 2))
        start = np.clip(q_ref, self.lower, self.upper)
        starts = [start, q]
        t = self.aligned_q7(T)
        if t is not None and self._aligned is not None:
            s = start.copy()
            s[1], s[3], s[6] = 0.0, self._aligned[0], t
            starts.append(np.clip(s, self.lower, self.upper))
            # q4 held _OFF_ALIGNED inside its limits first: off q4* the pose fixes q5
            e = self._aligned[0]
            s[3] = e - _OFF_ALIGNED if e - _OFF_ALIGNED >= self.lower[3] else e + _OFF_ALIGNED
            held = self._polisher_().polish(T, np.clip(s, self.lower, self.upper), hold=3, patience=_PATIENCE)
            starts.append(held[0])
            window = self.aligned_window(T)
            found = None if window is None else self._window_nearest(T, q_ref, wts, window, _WINDOW_CELLS)
            if found is not None:  # checked; its own descent may gain the last of the free turn
                d = float(np.sum(w * (found - q_ref) ** 2))
                if d < best_d:
                    best, best_d = found, d
                starts.append(found)
        for x in starts:
            for r in self._local(T, x, q_ref, wts, aligned=t is not None):
                d = float(np.sum(w * (r - q_ref) ** 2))
                if d < best_d:
                    best, best_d = r, d
        return best

    def _polisher_(self) -> Polisher:
        """Return the polisher of the arm within these limits (built at the first local solve)."""
        if self._polisher is None:
            self._polisher = Polisher(self._arm.with_limits(lower=self.lower, upper=self.upper))
        return self._polisher

    def _polished(self, T: np.ndarray, start: np.ndarray, tol: float = _POLISHED_TOL) -> np.ndarray | None:
        """Return Newton from start onto T (Gauss–Newton where it stalls) when ‖e‖ ≤ ``tol``, else None."""
        polisher = self._polisher_()
        r, err = polisher.polish(T, start, patience=_PATIENCE)
        if not err <= _POLISHED_TOL:
            r, err = polisher.finish(T, r)
        return r if err <= tol else None

    def _local(
        self, T: np.ndarray, start: np.ndarray, q_ref: np.ndarray, wts, *, aligned: bool = False
    ) -> list:
        """Return Newton from start onto T, descended toward q_ref, if it passes the check: [q] or [].

        With ``aligned`` the polished start (a seed, to ‖e‖ ≤ 1e-6) gives up to three more: its
        (q1, q3, q5), (q1, q3) or (q3, q5) moved along their free sum nearest to q_ref
        (:meth:`_sum_nearest`), each polished again and descended. A result on the shoulder's
        continuum is re-split nearest to q_ref and descended again (module docstring).
        """
        r = self._polished(T, start, _ALIGNED_SEED if aligned else _POLISHED_TOL)
        if r is None:
            return []
        rows: list[np.ndarray | None] = [r]
        if aligned:
            rows += [self._polished(T, self._sum_nearest(r, q_ref, wts, j)) for j in _FREE_SUMS]
        out = []
        for x in rows:
            if x is None:
                continue
            x = self._descend(T, x, q_ref, wts)
            if abs(math.sin(x[1])) < SINGULAR_SPLIT:
                x = self._descend(T, self._split(x[None].copy(), q_ref, T, wts)[0], q_ref, wts)
            if self._passes(T[None], x[None, None])[0, 0]:
                out.append(x)
        return out

    def _sum_nearest(self, r: np.ndarray, q_ref: np.ndarray, wts, joints: list[int]) -> np.ndarray:
        """Return r with r[joints] moved along Σ x_j ≡ Σ r_j (mod 2π) nearest to q_ref (limits kept).

        In the norm Σ w_j (x_j − q_ref,j)²: x_j = clip(q_ref,j + λ / w_j) with λ by bisection on
        the sum (monotone in λ), for each of the sums total + 2πk, k = −3 … 3, the nearest
        that the limits admit; r itself when none does.
        """
        j = list(joints)
        lo, hi, x0 = self.lower[j], self.upper[j], q_ref[j]
        w = np.ones(len(j)) if wts is None else np.maximum(np.asarray(wts, dtype=float)[j], 1e-12)
        total, best, out = float(r[j].sum()), math.inf, r
        for k in range(-3, 4):
            t = total + 2.0 * math.pi * k
            if not lo.sum() <= t <= hi.sum():
                continue
            a, b = -4.0 * math.pi * w.max(), 4.0 * math.pi * w.max()
            for _ in range(100):
                m = 0.5 * (a + b)
                a, b = (a, m) if np.clip(x0 + m / w, lo, hi).sum() > t else (m, b)
            x = np.clip(x0 + 0.5 * (a + b) / w, lo, hi)
            d = float(np.sum(w * (x - x0) ** 2))
            if d < best:
                best, out = d, r.copy()
                out[j] = x
        return out

    def _descend(self, T: np.ndarray, r: np.ndarray, q_ref: np.ndarray, wts) -> np.ndarray:
        """Return the descent from the solution r toward q_ref (to ‖e‖ ≤ DESCENT_TOL), clipped."""
        r = self._polisher_().descend(T, r, q_ref, weights=wts, tol=DESCENT_TOL)
        return np.clip(r, self.lower, self.upper)
