"""Closed-form IK for arms near a known structure: the nearest ideal arm's closed form, polished.

Users' URDFs are rarely exact: rtb-data's iiwa 14 puts axes 2–3 0.436 mm off axis 1, other
files write π/2 as 1.5708. Such an arm is not ARMAR-like, Panda-like or SRS within the
exact recognizers' 1e-9, but it is within :data:`NEAR_TOL` of one. :func:`nearest_ideal`
builds the **nearest ideal arm** — the same joints, limits and home pose, with its joint
axis lines moved onto the structure — and :class:`NearIK` uses that arm's closed form as
the seed of a Newton polish on the real arm (:class:`planner.ik.polish.Polisher`).

Arms are compared by their joint axis lines at q = 0 (ω_j, p_j) and home pose M, which fix
the forward kinematics T(q) = e^{ξ1 θ1} ⋯ e^{ξ7 θ7} M (product of exponentials): the
**deviation** is the largest of the angles ∠(ω_j, ω'_j) [rad], the distances of each
line's point from the other line [m], and the home poses' position and rotation differences.

The ideal arms:

* SRS — S, the point nearest (least squares) to axes 1–3, W0 likewise for axes 5–7; ω1 and
  ω3 made perpendicular to ω2 (ω5, ω7 to ω6) by Gram–Schmidt; axes 1–3 through S, 5–7
  through W0; joint 4 and M unchanged;
* ARMAR — ``planner.robots.armar7`` with the link lengths read from the lines (the limits
  must be Table I's);
* Panda — every joint placement projected onto the modified-DH form Rx(α_j) Tx(a_j)
  Tz(d_j) of :mod:`planner.ik.panda.structure` (the exact α_j, the zero entries zeroed), the
  axes onto z, the tip onto Rz(φ) Tz(d_t), the base placement's rotation orthonormalized.

**The tolerance, and why 1 mm / 1 mrad.** A deviation δ moves the hand of a fixed q by at
most ~Σ_j (δ r_j + δ) ≲ 10 δ for an arm of a metre (r_j the distance of the hand from axis
j), so the ideal arm's solution of a pose misses it on the real arm by η ≲ 10 δ, and the
real solution lies about ‖J⁺‖ η from the seed (J the 6 × 7 Jacobian). Newton's method
(holding the redundancy parameter where it is a joint angle, a square 6 × 6 system) converges
quadratically from there when Kantorovich's condition h = β² L η ≤ ½ holds (β = ‖J⁻¹‖,
L ≲ 2 m the Lipschitz constant of J for such an arm): for δ = 1e-3, η ≲ 1e-2 and the basin
is guaranteed where σ_min(J) ≳ 0.2, i.e. away from singular configurations. Nearer them,
and for larger deviations, Newton usually still converges (its true basin is far wider than
Kantorovich's bound) but nothing guarantees it: every answer is therefore checked instead
(pose error ≤ 1e-12 by the real arm's own forward kinematics, joints within the limits),
and a seed whose polish fails falls back on the numeric IK. At 1 mm the closed form still
seeds nearly every pose in its basin (benchmarks/ik_near.md: the rtb-data iiwa); arms
farther from every structure get the numeric IK (:func:`planner.ik.solve_numeric`).

Intervals are the ideal arm's (:class:`ApproximateIntervals`, ``approximate`` True): the
real arm's feasible set differs from them by about the solutions' motion ‖J⁺‖ η, near the
interval ends; they are those of the ideal arm with its ranges widened by min(32 δ, 0.05) (a
real solution with joints on their limits can have its ideal counterpart only beyond them),
each widened by max(1e-9, 100 δ) at both ends (within the joint's limits, or [−π, π] for the arm angle),
so that a narrow interval (the Panda with q4 next to a limit of 0) still holds the real arm's
parameters (:meth:`NearIK.intervals`). A pose at the
stretched elbow can lie just beyond the ideal arm's reach and within the real one's
(pybullet's iiwa with π/2 written to 6 decimals: 6.5e-9 m beyond): within 4 δ of it, the
intervals are those of the pose moved just within the ideal reach.

Near aligned axes of an SRS arm (elbow stretched with θ2 = 0, θ6 = 0 or both: the aligned
corner) the ideal arm's solutions are a 2- or 3-dimensional affine family, the real arm's a
curve near it, and full Newton's basin there is only ~1e-4 rad on an arm 1e-4 m off its
structure. ``nearest`` then also solves the reduced problem of :mod:`planner.ik.aligned`
(the well-conditioned joints eliminated, Gauss–Newton on the family coordinates, which
converges from O(1) rad away) from seeds on each family (q_ref projected onto it, a few
drawn members, and the landings of a lattice over the whole family, which visit every
curve: :func:`planner.ik.aligned.landings`), slides the nearest few along their curves to
the nearest point to q_ref, and lets them compete with the other seeds. Where a curve ends
on a joint limit the end is solved with the joints on their bounds held, and so is every
face and corner of the box that one or two of a family's joints on bounds make
(:func:`planner.ik.aligned.bound_cases`). Some poses there lie at a maximum of the real
arm's reach over the family (the curve shrinks to a point or a short arc): the reduced
iteration then stops ~1e-11 short at other maxima, and a farther solution (or, with none
found, NotConverged saying so, not a proof of unreachability) is returned. The numeric IK
from q_ref stops at such points too (1.5e-12 … 6e-12 short, the error along the stretched
arm and orthogonal to the range of J, σ_min ~ 1e-12): not solutions, so not accepted — the
1e-12 is no rounding floor (the FK of a hand ~1.3 m out is exact to ~1e-16).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from planner._checks import as_matrix, as_pose, as_vector, check_count
from planner.errors import InvalidInput, NotConverged, SolverError, Unreachable
from planner.ik.aligned import (
    aligned_sets,
    bound_cases,
    family_seeds,
    flips,
    landings,
    pair_landings,
    reduced_solve,
    slide,
    split,
)
from planner.ik.interval_sets import merge_intervals
from planner.ik.polish import Polisher
from planner.ik.srs import family
from planner.ik.srs.search import family_member
from planner.ik.srs.structure import joint_lines
from planner.robots.arm import Arm
from planner.trajectory import Trajectory

__all__ = ["NEAR_TOL", "POSE_TOL", "ApproximateIntervals", "NearIK", "NearStructure", "nearest_ideal"]

NEAR_TOL = 1e-3  # m and rad: the largest deviation from a structure analytic() accepts
POSE_TOL = 1e-12  # m and rad: every answer of NearIK reproduces its pose this closely ...
_DEFECT_GAIN = 4.0  # ... plus this many times the pose's defect max |RᵀR − I| (per metre / radian)
_SAME = 1e-9  # rad: polished rows this close are one answer
_POLISHED_PER_INTERVAL = 1_000  # solve_all: ψ (θ1, q7) per interval, each row then polished
_POLISHED_TOL = 0.5 * POSE_TOL  # ‖e‖ [m, rad] a polished seed must reach before its descent
_SINGULAR = 1e-2  # _singularity below this: nearest also tries the local solve from q_ref
_REF_PATIENCE = 20  # its Newton iterations without halving the error before it stops
_GRID = 24  # values of the redundancy parameter that seed nearest when its first seed is doubtful
_POLISHED = 24  # ... of whose solutions the nearest are polished until this many reach the pose
_STARTS = 8  # ... and of those the nearest this many descended
_BENDS = 6  # elbow angles across the stretched elbow's band that seed it there
_WIDEN_GAIN = 32.0  # the widened ideal arm's ranges: this times the deviation more at each end ...
_WIDEN_CAP = 0.05  # rad ... up to this
_FOLD_STEP = 1e-9  # rad: solve also asks the ideal arm this far beside t (at least) ...
_FOLD_GAIN = 100.0  # ... or this times the deviation, for the rows of a fold (_across_fold)
_FEASIBLE_REACH = 1e-6  # rad: with no ideal row at or beside t, the nearest feasible t this far ...
_FEASIBLE_GAIN = 1000.0  # ... or this times the deviation seeds solve (_nearest_feasible)
_FOLD_SAME = 1e-4  # rad: a row beside t this close to one at t is that one
_SPLIT_SLACK = 1e-6  # rad: a re-split's q_a + q_b this far from the row's (clipped into both ranges)
_BRANCH_SAME = 0.1  # rad: an unchecked branch this near an answer (its pairs by their sums) is that one's
_PANDA_PAIRS = ((0, 1, 2), (2, 3, 4))  # (a, m, b): the Panda's axes a and b coincide where q_m = 0
_SRS_PAIRS = ((0, 1, 2), (2, 3, 4), (4, 5, 6))  # (a, m, b): an SRS arm's axes a and b coincide where θ_m = 0
_SPLITS_TRIED = 12  # at most this many splits of an aligned pair finished for nearest (_split_roots)
_NUMERIC_TOL = 1e-10  # the numeric IK's first tol (its default), before POSE_TOL (_numeric)
_STALLED = 1e-6  # ‖e‖ [m, rad] below which a local solve from q_ref that stalls is finished undamped
_ALIGNED = 1e-2  # m, rad: the largest pose error of an aligned-corner seed tried (_aligned_seeds)
_PIN = 0.3  # rad: an aligned-corner seed's odd joints this near a limit are also tried on it (_pinned)
_ON_BOUND = 1e-9  # rad: a joint this near its bound is on it (what settle could gain there is less)
_REACH_GAIN = 4.0  # intervals: a pose this times the deviation [m] beyond the ideal reach is pulled in
_SCATTER = 128  # seeds per sum of the aligned corner's family (_scattered)
_SETTLE_NEAR = 1e-3  # rad: an answer with a joint this near a bound (not on it) is settled (_settled)
_REDUCED_SCATTER = 4  # members drawn per turn of an aligned family, besides q_ref's projection (_reduced)
_ALIGNED_BAND = 1e-2  # rad: even joints this near 0 (or within the stretched elbow's band) align axes
_REDUCED_MORE = 16  # ... and where none of those is solved, this many
_REDUCED_PIN = 1e-2  # rad: a seed's joint this near a bound is also tried on it, held (_family_solutions)
_REDUCED_SLIDES = 3  # ... of whose solutions the nearest this many (distinct) are slid along their curves
_BOUND_SCATTER = 2  # members per turn drawn with family joints on bounds, besides ref's (_bound_solutions)
_LATTICE = (0.25, 0.4)  # rad: the landings' lattice spacing with one triple aligned, at the corner (_landed)
_LANDED = 6  # at most this many distinct landings are solved (_landed) ...
_LANDED_TRIED = 16  # ... of at most this many tried
_PAIR_SEEDS = 4  # at most this many members of the pair families seed the reduced iteration (_pair_members)
_FLAT_STARTS = 3  # the nearest this many distinct answers are descended over flat sets (_flattened)
_FLAT_ROUNDS = 4  # rounds of the flat descent and the descent from the aligned answer (_flattened) ...
_SHEET = 1e-9  # relative: J's 6th singular value below this times its 1st: more than a curve (_sheet)
_FLAT_MORE = 16  # ... and for the nearest of those next to a bound, while each round brings it nearer
_PAIR_SCREEN = 1e-2  # rad: _pair_extremes sets up the pose only where θ2 or θ6 can come this near 0


def _apart(rows: np.ndarray, known: np.ndarray, tol: float) -> np.ndarray:
    """Return the rows (k, 7) farther than ``tol`` in some joint from every row of ``known`` (m, 7)."""
    if not len(rows) or not len(known):
        return rows
    gap = np.abs(rows[:, None, :] - known[None, :, :]).max(axis=2).min(axis=1)
    return rows[gap > tol]


def _turned(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Return q (7,), every angle at its 2π shift nearest [lower, upper] (not clipped) [rad]."""
    up = lower + np.mod(q - lower, 2.0 * math.pi)  # in [lower, lower + 2π)
    down = up - 2.0 * math.pi
    return np.where((up > upper) & (lower - down < up - upper), down, up)


def _plain(x, n: int) -> np.ndarray | None:
    """Return x when it is already a finite float64 ndarray of shape (n,), else None (to be checked)."""
    if type(x) is np.ndarray and x.shape == (n,) and x.dtype == np.float64 and np.isfinite(x).all():
        return x
    return None


def _pose(T) -> np.ndarray:
    """Return T (4, 4) as floats: a float64 ndarray as it is (the ideal solver checks it), else as_pose."""
    if type(T) is np.ndarray and T.shape == (4, 4) and T.dtype == np.float64:
        return T
    return as_pose(T)


def _dist(q: np.ndarray, ref: np.ndarray, w) -> float:
    d = q - ref
    return float(d @ d) if w is None else float(w @ (d * d))


class ApproximateIntervals(list):
    """A list of (lo, hi) intervals [rad] computed on the ideal arm, not proved for the real one.

    Attributes
    ----------
    approximate : bool
        Always True: the intervals are the nearest ideal arm's (:mod:`planner.ik.near`);
        the real arm's feasible set differs from them near their ends.
    source : str
        Where they come from (``"ideal arm, polished answers"``).
    """

    approximate = True
    source = "ideal arm, polished answers"


@dataclass(frozen=True)
class NearStructure:
    """The nearest ideal arm of a known structure, and how far the arm is from it.

    Attributes
    ----------
    kind : str
        ``"armar"``, ``"panda"`` or ``"srs"``.
    ideal : Arm
        The ideal arm: the same joints, limits and home pose, its axis lines on the structure.
    deviation : float
        The largest difference of the axis lines and home poses (module docstring) [m, rad].
    """

    kind: str
    ideal: Arm
    deviation: float


# -- comparing and building arms -----------------------------------------------------------
def deviation(arm, other) -> float:
    """Return how far two 7R arms' axis lines and home poses differ [m and rad] (module docstring)."""
    om, p, M, _ = joint_lines(arm)
    om2, p2, M2, _ = joint_lines(other)
    worst = 0.0
    for j in range(len(om)):
        worst = max(worst, math.atan2(float(np.linalg.norm(np.cross(om[j], om2[j]))), float(om[j] @ om2[j])))
        for a, u, b in ((p[j], om2[j], p2[j]), (p2[j], om[j], p[j])):
            off = a - b
            worst = max(worst, float(np.linalg.norm(off - (off @ u) * u)))
    worst = max(worst, float(np.linalg.norm(M[:3, 3] - M2[:3, 3])))
    cos = (float(np.trace(M[:3, :3].T @ M2[:3, :3])) - 1.0) / 2.0
    return max(worst, math.acos(min(max(cos, -1.0), 1.0)))


def _orthonormal(R: np.ndarray) -> np.ndarray:
    """Return the rotation nearest R (3, 3) (polar decomposition)."""
    U, _, Vt = np.linalg.svd(R)
    out = U @ Vt
    if np.linalg.det(out) < 0:
        U[:, -1] *= -1.0
        out = U @ Vt
    return out


def _arm_from(arm, placements, axes, tip: np.ndarray) -> Arm:
    """Build an Arm with these placements (7, 4, 4), axes (7, 3) and tip placement (4, 4).

    The joint names, limits, tip frame name and v_max are ``arm``'s.
    """
    model = pin.Model()
    parent = 0
    for j in range(arm.n):
        parent = model.addJoint(
            parent,
            pin.JointModelRevoluteUnaligned(np.asarray(axes[j], dtype=float)),
            pin.SE3(_orthonormal(placements[j][:3, :3]), np.asarray(placements[j][:3, 3], dtype=float)),
            arm.joint_names[j],
            np.zeros(1),
            np.full(1, 1e3),
            np.array([arm.lower[j]]),
            np.array([arm.upper[j]]),
        )
    frame = pin.Frame(
        arm.tip, parent, 0, pin.SE3(_orthonormal(tip[:3, :3]), tip[:3, 3].copy()), pin.FrameType.OP_FRAME
    )
    model.addFrame(frame)
    return Arm(model, arm.tip, name=f"{arm.name}-ideal", v_max=arm.v_max)


def _from_lines(arm, omega: np.ndarray, points: np.ndarray, home: np.ndarray) -> Arm:
    """Build the Arm whose joint axis lines at q = 0 are (omega, points) (7, 3), home pose ``home``.

    Every joint frame keeps the base orientation at q = 0 (placements are translations).
    """
    placements = np.repeat(np.eye(4)[None], arm.n, 0)
    prev = np.zeros(3)
    for j in range(arm.n):
        placements[j, :3, 3] = points[j] - prev
        prev = points[j]
    tip = home.copy()
    tip[:3, 3] = home[:3, 3] - prev
    return _arm_from(arm, placements, omega / np.linalg.norm(omega, axis=1, keepdims=True), tip)


def _least_squares_point(omega: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Return the point (3,) nearest the lines (points[i], omega[i]) in the sum of squared distances."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for u, p in zip(omega, points, strict=True):
        P = np.eye(3) - np.outer(u, u)
        A += P
        b += P @ p
    return np.linalg.lstsq(A, b, rcond=None)[0]


def _gram(u: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    v = u - (u @ pivot) * pivot
    return v / np.linalg.norm(v)


def ideal_srs(arm) -> Arm:
    """Return the nearest ideal SRS arm of a 7R arm (module docstring)."""
    om, p, M, _ = joint_lines(arm)
    S = _least_squares_point(om[0:3], p[0:3])
    W0 = _least_squares_point(om[4:7], p[4:7])
    omega = om.copy()
    for a, pivot, c in ((0, 1, 2), (4, 5, 6)):
        omega[a] = _gram(om[a], om[pivot])
        omega[c] = _gram(om[c], om[pivot])
    points = p.copy()
    points[0:3] = S
    points[4:7] = W0
    return _from_lines(arm, omega, points, M)


def ideal_armar(arm) -> Arm | None:
    """Return ``armar7`` with the link lengths read from the arm's lines, or None (no such lengths)."""
    from planner.ik.analytic import _armar_lengths
    from planner.robots import armar7

    lengths, _ = _armar_lengths(arm)
    if lengths is None:
        return None
    try:
        ideal = armar7(**lengths)
    except InvalidInput:
        return None
    if max(np.abs(arm.lower - ideal.lower).max(), np.abs(arm.upper - ideal.upper).max()) > 1e-9:
        return None  # ArmarIK supports Table I's ranges only
    return ideal


def _rot_x(alpha: float) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0.0, 0.0, 0.0], [0.0, c, -s, 0.0], [0.0, s, c, 0.0], [0.0, 0.0, 0.0, 1.0]])


def ideal_panda(arm) -> Arm | None:
    """Return the arm's joint placements projected onto the Panda's modified-DH form, or None.

    None when the arm has no joint axes near its frames' z axes or placements near that
    form's rotations (module docstring).
    """
    from planner.ik.panda import structure as panda

    joints = arm.joints
    z = np.array([0.0, 0.0, 1.0])
    if any(not j.revolute or np.abs(np.asarray(j.axis) - z).max() > NEAR_TOL for j in joints):
        return None
    placements = [np.array(joints[0].placement, dtype=float)]
    for j in range(1, 7):
        alpha = panda._ALPHA[j - 1]
        M = np.asarray(joints[j].placement, dtype=float)
        if np.abs(M[:3, :3] - _rot_x(alpha)[:3, :3]).max() > NEAR_TOL:
            return None
        t = M[:3, 3]
        a = 0.0 if panda._ZERO_A[j - 1] else float(t[0])
        d = 0.0 if panda._ZERO_D[j - 1] else float(-math.sin(alpha) * t[1] + math.cos(alpha) * t[2])
        X = _rot_x(alpha)
        X[:3, 3] = [a, -d * math.sin(alpha), d * math.cos(alpha)]
        placements.append(X)
    tip = np.asarray(arm.tip_placement, dtype=float)
    phi = math.atan2(tip[1, 0], tip[0, 0])
    c, s = math.cos(phi), math.sin(phi)
    ideal_tip = np.eye(4)
    ideal_tip[:2, :2] = [[c, -s], [s, c]]
    ideal_tip[2, 3] = tip[2, 3]
    return _arm_from(arm, placements, [z] * 7, ideal_tip)


def nearest_ideal(arm) -> tuple[NearStructure | None, str]:
    """Return the known structure nearest ``arm`` when within :data:`NEAR_TOL`, and '' — or None and why not.

    Tried in the order of :func:`planner.ik.analytic` (ARMAR, Panda, SRS); each ideal arm
    must be recognized exactly by its structure's recognizer.
    """
    joints = getattr(arm, "joints", None)
    if joints is None or len(joints) != 7 or not all(j.revolute for j in joints):
        return None, "not 7 revolute joints"
    from planner.ik.analytic import _armar_match, _panda
    from planner.ik.srs.structure import recognize as recognize_srs

    found = []
    armar = ideal_armar(arm)
    if armar is not None and _armar_match(armar)[0] is not None:
        found.append(("armar", armar))
    panda_module = _panda()
    if panda_module is not None:
        panda = ideal_panda(arm)
        if panda is not None and panda_module.recognize(panda) is not None:
            found.append(("panda", panda))
    srs = ideal_srs(arm)
    if recognize_srs(srs) is not None:
        found.append(("srs", srs))
    near = [(deviation(arm, ideal), kind, ideal) for kind, ideal in found]
    within = [x for x in near if x[0] <= NEAR_TOL]
    if not within:
        if not near:
            return None, "no ideal ARMAR, Panda or SRS arm can be built from its axes"
        dev, kind, _ = min(near, key=lambda x: x[0])
        return None, f"the nearest structure, {kind}, is {dev:.3g} (m, rad) away, beyond {NEAR_TOL:g}"
    dev, kind, ideal = within[0]
    return NearStructure(kind, ideal, dev), ""


def _aligned_axis(arm) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Return (u (3,), s (4,), M0 (4, 4), p (3,)) when the odd joints' axes lie on one line at q = 0.

    The line (p, u) is axis 1's; s_j = ω_j · u = ±1 (j = 1, 3, 5, 7), M0 the home pose; "on one
    line" within :data:`NEAR_TOL` (angles [rad] and the points' distances from axis 1 [m]).
    None otherwise.
    """
    om, p, M, _ = joint_lines(arm)
    u = om[0]
    sense = np.array([float(np.sign(om[j] @ u)) for j in (0, 2, 4, 6)])
    for j in (2, 4, 6):
        off = p[j] - p[0]
        if np.linalg.norm(np.cross(om[j], u)) > NEAR_TOL or np.linalg.norm(off - (off @ u) * u) > NEAR_TOL:
            return None
    return u, sense, M, p[0]


# -- the solver ------------------------------------------------------------------------------
class NearIK:
    """Closed-form IK of an arm near a known structure: the ideal arm's answers, polished on the arm.

    Parameters
    ----------
    arm : Arm
        The real arm (its URDF's kinematics and limits).
    near : NearStructure, optional
        Its nearest ideal arm (default: :func:`nearest_ideal`; InvalidInput when none is
        within :data:`NEAR_TOL`).

    Attributes
    ----------
    ideal : ArmarIK, PandaIK or SrsIK
        The closed form of the ideal arm (the seeds).
    structure : str
        ``"armar"``, ``"panda"`` or ``"srs"``.
    deviation : float
        How far the arm is from the ideal one [m, rad] (:mod:`planner.ik.near`).
    approximate : bool
        True: intervals are the ideal arm's (:class:`ApproximateIntervals`).

    Notes
    -----
    Every configuration returned reproduces its pose by the real arm's forward kinematics
    (Pinocchio) to 1e-12 m and 1e-12 in each rotation entry (plus 4× the pose's own defect
    max |RᵀR − I|) and is within the limits. The redundancy parameter is the ideal solver's:
    θ1 (ARMAR) and q7 (Panda) are joint angles, held at the requested value while the other
    six are polished, so ``solve(T, t)`` returns the real arm's solutions at t; the SRS arm
    angle ψ is not a joint: ``solve(T, ψ)`` returns the real solutions nearest (in the
    minimum-norm Newton sense) to the ideal arm's at ψ.
    """

    approximate = True

    def __init__(self, arm, near: NearStructure | None = None):
        if near is None:
            near, why = nearest_ideal(arm)
            if near is None:
                raise InvalidInput(f"NearIK needs an arm within {NEAR_TOL:g} of a known structure: {why}")
        from planner.ik.analytic import analytic

        self.arm = arm
        self.structure = near.kind
        self.deviation = near.deviation
        self.ideal_arm = near.ideal
        self.ideal = analytic(near.ideal)
        self.lower = np.array(arm.lower, dtype=float)
        self.upper = np.array(arm.upper, dtype=float)
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        self._hold = {"armar": 0, "panda": 6, "srs": None}[near.kind]
        self._wider: dict = {}  # widening [rad] → the ideal solver widened by it, or None (_widened_by)
        self._polisher = Polisher(arm)
        self._axis = _aligned_axis(arm) if near.kind == "srs" else None
        self._reach_slack = _REACH_GAIN * near.deviation + 1e-12
        self._small = _ALIGNED_BAND if near.kind != "srs" else max(_ALIGNED_BAND, self._band())
        self._end_axes = tuple(joint_lines(near.ideal)[0][[0, 6]])  # axes 1 and 7 at q = 0 (unit)
        reach = float(sum(np.linalg.norm(j.placement[:3, 3]) for j in arm.joints))
        self._gain = (
            _DEFECT_GAIN * (reach + float(np.linalg.norm(arm.tip_placement[:3, 3])) + 1.0),
            _DEFECT_GAIN,
        )

    def __repr__(self) -> str:
        """Return the arm's name, its structure and deviation."""
        return f"NearIK({self.arm.name!r}, {self.structure}, deviation={self.deviation:.3g})"

    # -- checking and polishing --------------------------------------------------------------
    def _passes(self, T: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """(k,) True where the row of Q (k, 7) is within the limits and reproduces T to POSE_TOL."""
        R = T[:3, :3]
        defect = float(np.abs(R.T @ R - np.eye(3)).max())
        out = np.zeros(Q.shape[0], dtype=bool)
        for i, q in enumerate(Q):
            if not (np.all(np.isfinite(q)) and np.all(q >= self.lower) and np.all(q <= self.upper)):
                continue
            F = self.arm._fk(q)
            pos = float(np.linalg.norm(F[:3, 3] - T[:3, 3]))
            rot = float(np.abs(F[:3, :3] - R).max())
            out[i] = pos <= POSE_TOL + self._gain[0] * defect and rot <= POSE_TOL + self._gain[1] * defect
        return out

    def _polished(
        self, T: np.ndarray, Q: np.ndarray, *, hold: bool = True, thorough: bool = False
    ) -> np.ndarray:
        """Return the rows of Q (k, 7) polished on the arm that pass the check, distinct.

        With ``hold``, the parameter joint (θ1, q7) is held at its value. With ``thorough``, a
        row whose Newton polish stalls is finished and re-split (:meth:`_polish_row`: ``solve``);
        else Newton alone decides (``solve_all``'s many rows: the thorough polish made it ~15×
        slower at the Panda's shoulder, 12 ms → 111 ms median, for 8 % more rows).
        """
        out: list[np.ndarray] = []
        keys: list[float] = []  # θ_1 of the kept rows, sorted, with their indices in out:
        order: list[int] = []  # a row within _SAME of p has its θ_1 within _SAME of p's
        for q in np.atleast_2d(Q):
            if not np.all(np.isfinite(q)):
                continue
            if thorough:
                p, good = self._polish_row(T, q, hold=hold)
            else:
                p, _ = self._polisher.polish(T, q, hold=self._hold if hold else None)
                good = bool(self._passes(T, p[None])[0])
            if not good:
                continue
            lo, hi = bisect.bisect_left(keys, p[0] - _SAME), bisect.bisect_right(keys, p[0] + _SAME)
            if all(np.abs(p - out[order[i]]).max() > _SAME for i in range(lo, hi)):
                k = bisect.bisect_right(keys, p[0])
                keys.insert(k, float(p[0]))
                order.insert(k, len(out))
                out.append(p)
        return np.array(out).reshape(-1, 7)

    def _held_mask(self) -> np.ndarray | None:
        if self._hold is None:
            return None
        mask = np.zeros(7, dtype=bool)
        mask[self._hold] = True
        return mask

    def _polish_row(
        self, T: np.ndarray, q: np.ndarray, *, hold: bool = True, resplit: bool = True
    ) -> tuple[np.ndarray, bool]:
        """Return a row q (7,) polished on the arm and whether it passes the check.

        Newton first (the parameter joint held with ``hold``); where it stalls short of the
        pose, the undamped Gauss–Newton of :meth:`Polisher.finish` from there, the parameter
        still held. Near a singular configuration of the six other joints (the Panda's shoulder,
        q2 within ~1e-7 of 0 on an arm 1e-8 off its structure: σ_min(J) ~ |q2|) Newton's
        damping λ ≥ 1e-12 shrinks the step along the near-null direction by σ²/(σ² + λ) and the
        polish stops at ‖e‖ ~ 1e-9, though a solution lies one undamped step away. Where that
        fails too at the Panda's shoulder (or q4 = 0), the row re-split (:meth:`_resplit`), with
        ``resplit`` (its ~80 splits, each finished: ~0.2 s where none passes).
        """
        held = self._hold if hold else None
        p, err = self._polisher.polish(T, q, hold=held)
        if self._passes(T, p[None])[0]:
            return p, True
        if not err <= _STALLED:
            return p, False
        mask = self._held_mask() if hold else None
        p, _ = self._polisher.finish(T, p, held=mask)
        good = bool(self._passes(T, p[None])[0])
        if good or not resplit:
            return p, good
        root = self._resplit(T, q, mask)
        return (p, False) if root is None else (root, True)

    def _resplit(self, T: np.ndarray, q: np.ndarray, mask: np.ndarray | None) -> np.ndarray | None:
        """Return the Panda row q (7,) at an aligned pair re-split and finished, or None.

        The splits of :meth:`_splits`, nearest q's first, finished with the joints of ``mask``
        held (None: none): the first that passes. (With 6-decimal constants, δ = 6.5e-7, the
        circle breaks into several roots, e.g. 0.2 rad apart: this finds one of them, not all;
        :meth:`_split_roots` finds those it can.)
        """
        for x in self._splits(q):
            p, _ = self._polisher.finish(T, x, held=mask)
            if self._passes(T, p[None])[0]:
                return p
        return None

    def _splits(self, q: np.ndarray) -> list[np.ndarray]:
        """Return q (7,) with the sum of each aligned Panda pair near q's re-split, nearest q's first.

        With q2 within :data:`_ALIGNED_BAND` of 0 axes 1 and 3 coincide, with q4 there axes 3
        and 5 (a₄ = −a₅ = 0.0825 m: pybullet's Panda, whose q4 upper limit is 0): the ideal arm
        fixes only the pair's sum σ = q_a + q_b (modulo 2π: it returns one of σ, σ ± 2π);
        the real arm, its axes off by δ, isolated splits, where the error ~ δ |sin(q_a − q_a*)|
        along the splits is too flat for Gauss–Newton to cross. For each such pair
        (:data:`_PANDA_PAIRS`) the splits (q_a, σ' − q_a) for σ' in {σ, σ ± 2π} and q_a on a
        grid of :data:`_GRID` values over its range and where q_a or q_b is on a limit
        (clipped into both ranges). Empty for the other structures and away from such pairs.
        """
        if self.structure != "panda":
            return []
        return [
            x
            for a, mid, b in _PANDA_PAIRS
            if abs(math.sin(q[mid])) <= _ALIGNED_BAND
            for x in self._pair_splits(q, a, b)
        ]

    def _pair_splits(self, q: np.ndarray, a: int, b: int) -> list[np.ndarray]:
        """Return q (7,) with q_a + q_b re-split into both ranges, nearest q's first (:meth:`_splits`)."""
        lo, hi = self.lower, self.upper
        splits = []
        for total in q[a] + q[b] + np.array([0.0, -2.0 * math.pi, 2.0 * math.pi]):
            firsts = np.concatenate([np.linspace(lo[a], hi[a], _GRID), [total - hi[b], total - lo[b]]])
            for first in firsts:
                qa = min(max(first, lo[a]), hi[a])
                qb = min(max(total - qa, lo[b]), hi[b])
                if abs(qa + qb - total) <= _SPLIT_SLACK:  # (a sum at the corner of both limits: clipped)
                    splits.append((abs(qa - q[a]) + abs(total - q[a] - q[b]), qa, qb))
        out = []
        for _gap, qa, qb in sorted(splits):
            x = q.copy()
            x[a], x[b] = qa, qb
            out.append(x)
        return out

    def _split_roots(self, T: np.ndarray, q: np.ndarray, ref: np.ndarray, w) -> list[np.ndarray]:
        """Return the solutions finished from every split of q (:meth:`_splits`), descended toward ref.

        The real Panda's roots at an aligned pair are isolated points of the ideal arm's circle
        of splits, several of them (6 decimals: ~0.2 rad apart); the nearest to ref need not be
        the one the ideal arm's nearest polishes onto (on the 6-decimal Panda at q2 = 0 with q4
        on its limit that one was 9e-3 farther, 0.11 with 8 decimals). The splits nearest ref
        first, at most :data:`_SPLITS_TRIED` finished (each ~1 ms), until :data:`_STARTS`
        distinct roots (farther than :data:`_FOLD_SAME` from those before) are found; each is
        descended: those that pass the check.
        """
        roots: list[np.ndarray] = []
        for x in sorted(self._splits(q), key=lambda x: _dist(x, ref, w))[:_SPLITS_TRIED]:
            p, err = self._polisher.finish(T, x)
            if err <= _POLISHED_TOL and all(np.abs(p - r).max() > _FOLD_SAME for r in roots):
                roots.append(p)
                if len(roots) >= _STARTS:
                    break
        out = []
        for p in roots:
            p = self._polisher.descend(T, p, ref, weights=w, tol=0.1 * POSE_TOL)
            if self._passes(T, p[None])[0]:
                out.append(p)
        return out

    def _numeric(self, T: np.ndarray, q_ref: np.ndarray, weights, *, certify: bool = True) -> np.ndarray:
        """Return the numeric IK's answer from q_ref, polished and checked.

        The numeric IK at its default tol 1e-10, then, where that answer polishes onto no
        solution, at 1e-12 from q_ref alone (the retry is for q_ref's basin), and where that
        stops short, at 1e-12 with its restarts (a 6-decimal iiwa with the wrist triple aligned,
        θ4 = 1e-8, θ6 = 1e-6: the answer at 1e-10 stops 3.6e-11 short and the retry from q_ref
        fails, where a restart reaches the pose 2.9110 from q_ref, against nearest's 2.9476 from
        the aligned family's seeds; 0.6 ms): at the aligned corner
        the first stops ~5e-11 short where no finish reaches the pose (held-out 282828 pose 9),
        while asking every pose for 1e-12 lets it iterate on from points that do polish onto
        it, along the self-motion, to farther
        solutions (a 6-decimal iiwa with the shoulder triple aligned: 2.2218 → 2.2990 from
        q_ref). Where Newton's polish stalls on an answer (a singular root),
        :meth:`Polisher.finish` from it, and last from q_ref; NotConverged (saying why,
        :meth:`_not_converged`) when none passes the check or the numeric IK does not
        converge. Its Unreachable (a proof) passes on; without ``certify`` it does not try the
        proof (for a pose a solution of which is known, where the proof can only fail). The
        retry never tries it: the proof depends on the pose alone, and the first attempt's
        either failed or was not needed (its answer reached the pose to 1e-10).
        """
        from planner.ik.numeric import solve_numeric

        closest, failure = math.inf, None
        for tol, restarts, proof in (
            (_NUMERIC_TOL, 50, certify),
            (POSE_TOL, 0, False),
            (POSE_TOL, 50, False),
        ):  # (the second from q_ref only, the third with restarts where that fails)
            try:
                q = solve_numeric(
                    self.arm, T, q_ref, closed_form=False, tol=tol, restarts=restarts, certify=proof
                )
            except NotConverged as e:
                failure = e
                continue
            q = self._polisher.descend(T, q, q_ref, weights=weights, tol=0.1 * POSE_TOL)
            fixed = self._polished(T, q[None], hold=False)
            if len(fixed):
                return fixed[0]
            p, _ = self._polisher.finish(T, q)  # stalled at a singular root
            if self._passes(T, p[None])[0]:
                return p
            closest = min(closest, *self._polisher.pose_error(T, np.array([q, p])))
        if math.isinf(closest):
            raise self._not_converged(T, f"the numeric IK did not converge: {failure}") from failure
        p, _ = self._polisher.finish(T, np.clip(q_ref, self.lower, self.upper))
        if self._passes(T, p[None])[0]:
            return p
        closest = min(closest, float(self._polisher.pose_error(T, p[None])[0]))
        raise self._not_converged(T, f"the closest reached misses it by {closest:.1e} m/rad")

    def _not_converged(self, T: np.ndarray, detail: str) -> NotConverged:
        """Return the NotConverged of a pose no seed solved, saying why (at the aligned corner)."""
        corner = (
            ": the pose is at the aligned corner (elbow stretched, θ2 = θ6 = 0), where the real "
            "arm's solutions lie on short arcs at the border of its reach (each a basin of ~1e-4 "
            "rad on an arm 1e-4 off its structure) and elsewhere Newton stops short of the pose"
            if self._corner(T) is not None
            else ""
        )
        return NotConverged(
            f"NearIK: no configuration of {self.arm.name} reproducing this pose to 1e-12 was found "
            f"({detail}){corner}; not a proof that it is unreachable",
            status="not converged",
            solver="NearIK",
        )

    # -- the interface of the closed forms -----------------------------------------------------
    def solve(self, T, t) -> np.ndarray:
        """Return the real arm's solutions at redundancy parameter t: (k, 7).

        The ideal arm's rows at t, each polished (θ1 / q7 held at t; for the SRS arm angle,
        the minimum-norm Newton from the ideal row), kept when they pass the check; on the
        Panda with q4 near 0 also its unchecked branches, re-split (:meth:`_unchecked`).
        """
        T = _pose(T)
        rows = self.ideal.solve(T, t)
        rows = np.concatenate([rows, self._across_fold(T, t, rows)])
        out = self._polished(T, rows, thorough=True)
        wide = self._widened()
        if wide is not None:  # rows next to a limit whose ideal counterparts lie just beyond it
            try:
                more = np.clip(wide.solve(T, t), self.lower, self.upper)
            except (InvalidInput, SolverError):
                more = np.zeros((0, 7))
            more = _apart(more, rows, _SAME)  # those the ideal arm has too were polished already
            out = self._polished(T, np.concatenate([out, more]), thorough=True) if len(more) else out
        more = self._with_unchecked(T, float(t), out)
        return self._polished(T, np.concatenate([out, [p for _b, p in more]])) if more else out

    def _with_unchecked(self, T: np.ndarray, t: float, out: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Return (branch, row) polished from :meth:`_unchecked`'s seeds beside solve's ``out`` (k, 7) at t.

        Each seed polished and finished (:meth:`_polish_row` without its re-split); where neither
        ``out`` nor those give a row, each also re-split (the real arm's roots lie at isolated
        splits of the pair, which the seed's split need not reach; ~0.1 … 0.7 s per seed with none).
        """
        seeds: list[tuple[int, np.ndarray]] = []
        for b, x in self._unchecked(T[None], np.array([t]), [out])[0]:  # (ψ's two signs: often one row)
            if all(np.abs(x - y).max() > _SAME for _c, y in seeds):
                seeds.append((b, x))
        found: list[tuple[int, np.ndarray]] = []
        for resplit in (False, True):
            if found or (resplit and len(out)):
                break
            for b, x in seeds:
                p, good = self._polish_row(T, x, resplit=resplit)
                found += [(b, p)] if good else []
        return found

    def _unchecked(self, Ts: np.ndarray, ts: np.ndarray, known: list[np.ndarray]) -> list[list]:
        """Per pose, [(branch, seed)]: the ideal Panda's branches with q4 near 0, re-split into the limits.

        The ideal arm's eight branches at q7 = ts[i] unchecked (:func:`planner.ik.panda.closed_form.branches`:
        the arm plane clamped, limits not applied) where the triangle closes (m_reach ≥ 0) and q4
        lies within :data:`_ALIGNED_BAND` of 0 (axes 3 and 5 nearly coincide: pybullet's Panda,
        q4's upper limit 0; poses screened first by q4 from |W| alone): each aligned pair's sum
        (q3 + q5, and q1 + q3 where q2 is near 0 too) re-split into both ranges (the split nearest
        the row's, :meth:`_pair_splits`), the other angles at their 2π shift nearest the limits
        and clipped (none beyond them by more than :data:`_WIDEN_CAP`), q7 at ts[i]; those not
        within :data:`_BRANCH_SAME` of a row of ``known[i]`` (k, 7) (the pairs compared by their
        sums, modulo 2π). There the ideal arm's split is set by its own distance from alignment
        and the real arm's by its deviation δ (8 decimals, q4 = −1e-6: 0.021 rad apart), and the
        arm plane, cos ψ = −w4y (Ŵ·z6)/(w4x |h|) with w4x ~ q4 (joint 5's axis through the
        shoulder at q4 = 0), by a δ-sized numerator (6 decimals: |cos ψ| = 2.4, no plane): the
        ideal row lies beyond a pair joint's limit or does not exist where the real one is inside
        at q7 (every joint on its lower limit, q4 = −1e-6: solve was empty on both decimals).
        Empty lists for the other structures.
        """
        out: list[list] = [[] for _ in ts]
        if self.structure != "panda":
            return out
        from planner.ik.panda.closed_form import branches, constants, flange

        p, lo, hi = self.ideal.params, self.lower, self.upper
        R7, P7 = flange(p, Ts)
        # the screen (branches costs ~0.3 ms): q4 = φ4 ± acos((|W|² − K)/(2 R4)) at q7 = ts (step 3)
        K, R4, phi4 = constants(p)
        c7, s7 = np.cos(ts)[:, None], np.sin(ts)[:, None]
        W = P7 - p.a7 * (c7 * R7[:, :, 0] - s7 * R7[:, :, 1])
        bend = np.arccos(np.clip((np.einsum("ij,ij->i", W, W) - K) / (2.0 * R4), -1.0, 1.0))
        near = (np.abs(np.sin(phi4 + np.stack([bend, -bend], axis=1))) <= _ALIGNED_BAND).any(axis=1)
        if not near.any():
            return out
        screened = np.flatnonzero(near)
        Q, m_reach, _ = branches(p, R7[screened], P7[screened], ts[screened])
        rows = (m_reach >= 0.0) & (np.abs(np.sin(Q[..., 3])) <= _ALIGNED_BAND)
        for k, b in zip(*np.nonzero(rows), strict=True):
            i = int(screened[k])
            x = _turned(Q[k, b], lo, hi)
            y = np.clip(x, lo, hi)
            if np.abs(x - y).max() > _WIDEN_CAP:  # (the pair joints follow from their sums below)
                pairs = [(a, c) for a, m, c in _PANDA_PAIRS if abs(math.sin(x[m])) <= _ALIGNED_BAND]
                far = np.abs(x - y) > _WIDEN_CAP
                far[[j for pair in pairs for j in pair]] = False
                if far.any():
                    continue
            seed, sums = y.copy(), []
            for a, m, c in _PANDA_PAIRS:
                if abs(math.sin(x[m])) <= _ALIGNED_BAND:
                    z = seed.copy()
                    z[a], z[c] = x[a], x[c]
                    splits = self._pair_splits(z, a, c)
                    if not splits:
                        break
                    seed = splits[0]
                    sums.append((a, c, x[a] + x[c]))
            else:
                seed[6] = ts[i]
                if not self._represented(seed, sums, known[i]):
                    out[i].append((int(b), seed))
        return out

    @staticmethod
    def _represented(seed: np.ndarray, sums: list, rows: np.ndarray) -> bool:
        """Return whether a row of ``rows`` (k, 7) is within :data:`_BRANCH_SAME` of seed (pairs: sums)."""
        if not len(rows):
            return False
        keep = np.ones(7, dtype=bool)
        gap = np.zeros(len(rows))
        for a, c, total in sums:
            keep[[a, c]] = False
            turn = np.remainder(rows[:, a] + rows[:, c] - total + math.pi, 2.0 * math.pi) - math.pi
            gap = np.maximum(gap, np.abs(turn))
        gap = np.maximum(gap, np.abs(rows[:, keep] - seed[keep]).max(axis=1))
        return bool((gap <= _BRANCH_SAME).any())

    def _across_fold(self, T: np.ndarray, t, rows: np.ndarray) -> np.ndarray:
        """Return the ideal arm's rows just beside t that it has not at t, the parameter set to t: (k, 7).

        Where two branches meet (the Panda's shoulder: q2 = ±√(…) → 0), the real arm's
        pair of roots at t (q2 ~ 1e-7) can map onto the ideal arm just beyond the fold, where
        its closed form has no row at t but has both at t ± ε (ε = max(1e-9, 100 δ): on the
        8-decimal Panda the pair reappears 1e-9 from t). Those rows, with the parameter joint
        put back at t, seed the polish. Only where a side has more rows than t; none for the
        SRS arm angle (not a joint). With no row at t or beside it, those at the ideal arm's
        nearest feasible parameter (:meth:`_nearest_feasible`).
        """
        if self._hold is None:
            return np.zeros((0, 7))
        eps = self._fold_step()
        value = float(t)
        for side in (value - eps, value + eps):
            if not self.lower[self._hold] <= side <= self.upper[self._hold]:
                continue
            try:
                beside = self.ideal.solve(T, side)
            except (InvalidInput, SolverError):
                continue
            if len(beside) > len(rows):
                beside = np.array(beside, dtype=float)
                beside[:, self._hold] = value
                return _apart(beside, rows, _FOLD_SAME)
        return self._nearest_feasible(T, value) if not len(rows) else np.zeros((0, 7))

    def _fold_step(self) -> float:
        """Return ε [rad]: how far beside t solve asks the ideal arm for a fold's rows, max(1e-9, 100 δ)."""
        return max(_FOLD_STEP, _FOLD_GAIN * self.deviation)

    def _nearest_feasible(self, T: np.ndarray, t: float) -> np.ndarray:
        """Return the ideal arm's rows at its feasible parameters nearest t, the parameter set to t: (k, 7).

        Where the ideal arm has no row at or beside t (:meth:`_feasible_near`); else none.
        """
        rows: list[np.ndarray] = []
        for near in self._feasible_near(T, t):
            try:
                found = np.array(self.ideal.solve(T, near), dtype=float).reshape(-1, 7)
            except (InvalidInput, SolverError):
                continue
            found[:, self._hold] = t
            rows.append(_apart(found, np.concatenate(rows) if rows else found[:0], _FOLD_SAME))
        return np.concatenate(rows) if rows else np.zeros((0, 7))

    def _feasible_near(self, T: np.ndarray, t: float) -> list[float]:
        """Return the ideal arm's feasible parameters nearest t within r = max(1e-6, 1000 δ) of it.

        The nearest interval's part within r of t: its point nearest t, its midpoint and its
        far end ([] where no interval comes within r). E.g. on a Panda whose q4 upper limit is
        0, at q4 = 0 the ideal arm's feasible set near the real arm's q7 can be a 4e-10-wide
        interval 2e-10 from it; at q4 = −1.8e-8 (6 decimals) a 1.2e-7-wide one 1.3e-6 from it,
        whose near end has only the other shoulder branch's row (that branch's interval ends
        there, the seed's at the far end): the seed's branch only inside it.
        """
        try:
            ivs = self.ideal.intervals(T)
        except (InvalidInput, SolverError):
            return []
        reach = max(_FEASIBLE_REACH, _FEASIBLE_GAIN * self.deviation)
        parts = [(max(lo, t - reach), min(hi, t + reach)) for lo, hi in ivs]
        parts = [(lo, hi) for lo, hi in parts if lo <= hi]
        if not parts:
            return []
        lo, hi = min(parts, key=lambda iv: abs(min(max(t, iv[0]), iv[1]) - t))
        near = min(max(t, lo), hi)
        return list(dict.fromkeys([near, 0.5 * (lo + hi), lo if near == hi else hi]))

    def solve_batch(self, Ts, ts) -> tuple[np.ndarray, np.ndarray]:
        """Vectorized :meth:`solve`: Ts (N, 4, 4), ts (N,) → q (N, B, 7) (NaN where not ok), ok (N, B)."""
        Ts = as_matrix(Ts, (-1, 4, 4), "Ts")
        ts = as_vector(ts, Ts.shape[0], "ts")
        q, ok = self.ideal.solve_batch(Ts, ts)
        q, ok = np.array(q, dtype=float), np.array(ok, dtype=bool)
        for i, b in zip(*np.nonzero(ok), strict=True):
            p, good = self._polish_row(Ts[i], q[i, b])
            ok[i, b] = good
            q[i, b] = p if good else np.nan
        # the slots still empty, as solve fills them: the widened ideal arm's rows (next to a limit)
        # and the ideal arm's just beside t (across a fold, _across_fold), the parameter put at t
        sources = [] if ok.all() else [(self._widened(), ts)]
        if self._hold is not None and not ok.all():
            eps = self._fold_step()
            lo, hi = self.lower[self._hold], self.upper[self._hold]
            sources += [(self.ideal, np.clip(ts - eps, lo, hi)), (self.ideal, np.clip(ts + eps, lo, hi))]
        if self._hold is not None and not ok.any(axis=1).all():
            # with no slot at all: the ideal arm's nearest feasible parameter (as solve)
            empty = np.flatnonzero(~ok.any(axis=1))
            nears = {int(i): self._feasible_near(Ts[i], float(ts[i])) for i in empty}
            for k in range(max(map(len, nears.values()), default=0)):
                at = np.array(ts, dtype=float)
                for i, near in nears.items():
                    at[i] = near[k] if k < len(near) else ts[i]
                sources.append((self.ideal, at))
        for solver, at in sources:
            if solver is None or ok.all():
                continue
            qs, oks = solver.solve_batch(Ts, at)
            for i, b in zip(*np.nonzero(np.asarray(oks, dtype=bool) & ~ok), strict=True):
                x = np.clip(qs[i, b], self.lower, self.upper)
                if self._hold is not None:
                    x[self._hold] = ts[i]
                p, good = self._polish_row(Ts[i], x)
                if good:
                    ok[i, b], q[i, b] = True, p
        for i in np.flatnonzero(~ok.all(axis=1)):  # the Panda at an aligned pair: as solve
            for b, p in self._with_unchecked(Ts[i], float(ts[i]), q[i][ok[i]]):
                if not ok[i, b]:
                    ok[i, b], q[i, b] = True, p
        q[~ok] = np.nan
        return q, ok

    def intervals(self, T, *, branch: int | None = None) -> ApproximateIntervals:
        """Return the ideal arm's feasible parameter intervals, marked approximate.

        An :class:`ApproximateIntervals` of (lo, hi) [rad]. Where the ideal arm has none because
        T lies beyond its reach by at most :data:`_REACH_GAIN` times the deviation (an SRS pose
        at the stretched elbow, which the real arm's reach, its shoulder and wrist points off
        the ideal ones by up to ~2δ each, can still contain), those of T moved just within it
        (:meth:`_within_reach`); farther beyond, none.

        Where the parameter is a joint angle (θ1, q7), each interval is widened by the fold step
        ε = max(1e-9, 100 δ) at both ends (within the joint's limits, overlaps merged): the real
        arm's interval ends lie about ‖J⁺‖ η (η ≲ 10 δ) from the ideal arm's, which matters where
        an interval is narrower than that. On a Panda whose q4 upper limit is 0 (pybullet's),
        with q4 within 1e-6 of it, the ideal arm's interval near the seed's q7 was 1e-9 … 2e-6
        wide and left that q7 out by up to 7 δ (39 of 200 seeds with 6 decimals, 25 of 200
        with 8). There the intervals are the widened ideal arm's (:meth:`_widened`, every range
        min(32 δ, 0.05) longer at both ends: its feasible set contains the ideal arm's): a real
        solution with joints on their limits can have its ideal counterpart only beyond them
        (6 decimals, every joint on its lower limit, q4 = −1e-6: the ideal arm's interval there
        lies 5.7e-6 … 1.4e-5 below q7's lower limit, with q4 beyond its limit 0). The same holds
        for the SRS arm angle (its intervals widened by ε within [−π, π]): on pybullet's iiwa 14
        written with 6 / 8 decimals, with the elbow and two more joints on their limits, the ideal
        arm's intervals were empty for 30 / 37 of 100 poses and left out the pose's own arm angle
        for 37 / 46 (the elbow's counterpart lies beyond its limit); the widened arm's, none.
        """
        T = _pose(T)
        wide = self._widened()
        ivs = (self.ideal if wide is None else wide).intervals(T, branch=branch)
        pulled = None if ivs else self._within_reach(T, most=self._reach_slack)
        if pulled is not None:
            ivs = self.ideal.intervals(pulled, branch=branch)
        return ApproximateIntervals(self._padded(ivs))

    def _padded(self, ivs) -> list[tuple[float, float]]:
        """Return the intervals [(lo, hi)] widened by the fold step within the parameter's range.

        The range: the parameter joint's limits, or [−π, π] for the SRS arm angle. Overlapping
        ones merged, those beyond the range by more than the step dropped.
        """
        if not ivs:
            return list(ivs)
        eps = self._fold_step()
        bottom, top = (
            (-math.pi, math.pi) if self._hold is None else (self.lower[self._hold], self.upper[self._hold])
        )
        padded = ((float(max(lo - eps, bottom)), float(min(hi + eps, top))) for lo, hi in ivs)
        return merge_intervals(iv for iv in padded if iv[0] <= iv[1])

    def branch_intervals(self, T) -> list[ApproximateIntervals]:
        """Per branch, the widened ideal arm's intervals, padded, marked approximate (SRS arms only).

        As :meth:`intervals`; beyond the ideal arm's reach, those of T moved just within it.
        """
        per = getattr(self.ideal, "branch_intervals", None)
        if per is None:
            raise AttributeError(f"{type(self.ideal).__name__} has no branch_intervals")
        T = _pose(T)
        wide = self._widened()
        out = per(T) if wide is None else wide.branch_intervals(T)
        pulled = None if any(out) else self._within_reach(T, most=self._reach_slack)
        if pulled is not None:
            out = per(pulled)
        return [ApproximateIntervals(self._padded(ivs)) for ivs in out]

    def solve_all(self, T, *, per_interval: int = 9) -> np.ndarray:
        """Solutions spread over the ideal arm's intervals, each polished and checked: (m, 7).

        Where the ideal arm has no solution the numeric IK decides (its answer alone, or its
        Unreachable). ``per_interval`` is an integer 1 … 1 000 (each row is polished by Newton
        on the arm, ~0.1 ms: ~26 000 rows and a few seconds for an iiwa pose at the cap).
        """
        per_interval = check_count(per_interval, "per_interval", min=1, cap=_POLISHED_PER_INTERVAL)
        T = _pose(T)
        try:
            rows = self.ideal.solve_all(T, per_interval=per_interval)
        except (Unreachable, SolverError):
            return self._numeric(T, 0.5 * (self.lower + self.upper), None)[None]
        out = self._polished(T, rows)
        if not len(out):
            return self._numeric(T, rows[0], None)[None]
        return out

    def nearest(self, T, q_ref, *, weights=None, **options) -> np.ndarray:
        """Return the solution (7,) nearest to q_ref in Σ w_j (θ_j − r_j)² (weights w ≥ 0, default 1).

        The ideal arm's global nearest (``options`` as its solver takes them, e.g. ``margin``)
        and the widened ideal arm's (:meth:`_widened`: beyond a limit, clipped) polished on the
        arm, at the Panda's aligned pairs (q2 or q4 at 0) also the real roots of their splits
        (:meth:`_split_roots`), then the descent along the arm's own solutions to the locally
        nearest one (:meth:`planner.ik.polish.Polisher.descend`), against the local solve from
        q_ref (near a limit the ideal arm's nearest can lie in another region than the arm's:
        the nearer of the two is returned; where the local solve is nearer and itself near a
        singular configuration, or a first seed nearer than the answer polishes onto no solution,
        the other seeds below compete too). Where that fails the check
        (the ideal answer's counterpart lies outside the limits, or the ideal arm has none:
        near its reach, an SRS pose is moved just within it), or lies near a singular
        configuration or within the stretched elbow's band (:meth:`_doubtful`), more seeds
        compete: the ideal arm's solutions on a grid of its redundancy parameter and at its
        intervals' ends and middles (the nearest polished, the nearest of those descended), the
        local solve from q_ref, the SRS arm's candidates ranked on its ideal arm widened by the
        pose's bound on how far beyond the limits a real solution's counterpart can lie
        (:meth:`_ranked`, :meth:`_pose_widening`: at a corner of the box next to a singular
        configuration the real solution can be an isolated point), and at the aligned corner
        q_ref projected onto it (:meth:`_aligned_seeds`); the nearest that passes is returned.
        With none, the numeric IK decides (:class:`Unreachable` only with its proof, else
        NotConverged). At the aligned corner and with one triple aligned the reduced problem's
        solutions compete
        (:meth:`_reduced`); at the corner, with none found, the seeds are also spread over its
        family (:meth:`_scattered`) before the numeric IK, whose failure there raises
        NotConverged saying so; where some seed solved it, the numeric IK from q_ref competes
        on SRS arms (at aligned axes its local answer was nearer on 4 of 120 held-out poses).
        With θ2 or θ6 near 0 and the elbow bent, the pair families' members nearest q_ref
        and the landings of a lattice over each pair family compete (:meth:`_pair_members`,
        :meth:`_pair_landed`); the nearest three distinct answers, and the numeric
        IK's apart from them (it displaces none of the three), are each descended over flat
        solution sets (:meth:`_flattened`);
        the nearest is settled, descended within the solutions to 5e-13 (:meth:`_in_band`) and
        moved across its tolerance band (:meth:`_banded`).
        The answer is the real arm's locally nearest solution from the
        best seed, not proved its global nearest (benchmarks/ik_near.md counts how often the
        numeric IK's local answer was nearer).
        """
        T = _pose(T)
        plain = _plain(q_ref, 7)
        ref = self.arm.check_q(q_ref, "q_ref") if plain is None else plain
        w = None if weights is None else as_vector(weights, 7, "weights")
        if w is not None and np.any(w < 0):
            raise InvalidInput(f"weights must be ≥ 0, got {w.tolist()}")
        target = T
        # the widened ideal arm's nearest: where it lies beyond a limit (clipped, so not the ideal
        # arm's), the real arm's counterpart can be inside it (a joint on its limit) and nearer;
        # where it lies within the limits it is the ideal arm's nearest too (the ideal arm's
        # solutions are the widened arm's within the limits), and one closed form serves both
        # (without options: a margin or collision bodies would differ between the two arms)
        wide = None if options else self._widened()
        q_wide = None
        if wide is not None:
            try:
                q_wide = wide.nearest(T, ref, weights=w)
            except (Unreachable, SolverError):
                q_wide = None
        if q_wide is not None and np.all(q_wide >= self.lower) and np.all(q_wide <= self.upper):
            seed, wide_seed = q_wide, None
        else:
            seed, target = self._ideal_nearest(T, ref, w, options)
            wide_seed = None
            if seed is None or self._to_bounds(ref, w) < _dist(seed, ref, w):
                if wide is None:
                    wide_seed = self._wide_nearest(T, ref, w, options, beyond=seed is not None)
                elif q_wide is not None:  # beyond a limit
                    wide_seed = np.clip(q_wide, self.lower, self.upper)
        firsts = [x for x in (seed, wide_seed) if x is not None]
        if len(firsts) == 2 and np.abs(firsts[1] - firsts[0]).max() <= _SAME:
            firsts = firsts[:1]
        seed = firsts[0] if firsts else None
        refined = [(x, self._refine(T, x, ref, w)) for x in firsts]
        found = [p for _, p in refined if p is not None]
        for x in firsts:  # the Panda at an aligned pair: the real arm's roots of x's splits
            found += self._split_roots(T, x, ref, w)
        best = min(found, key=lambda x: _dist(x, ref, w)) if found else None
        # a seed nearer than best that polishes onto no solution (the widened arm's nearest beyond
        # a limit, clipped: the rtb iiwa with θ4 on its limit, θ2 = θ6 = 0): the real arm's
        # nearest may lie near the limit where the ideal arms have none, so more seeds compete
        lost = best is not None and any(
            p is None and _dist(x, ref, w) < _dist(best, ref, w) for x, p in refined
        )
        local = None
        if best is not None and not lost and not self._doubtful(T, best):
            # near a limit the ideal arm's nearest can lie in another region than the arm's:
            # the local solve from q_ref competes
            local = self._from_ref(T, ref, w)
            if local is None or _dist(local, ref, w) >= _dist(best, ref, w):
                return self._settled(T, best, ref, w)
            if not self._doubtful(T, local):
                return self._settled(T, local, ref, w)
            # nearer than the ideal arm's nearest, and near a singular configuration (θ2 = θ6 = 0
            # with the elbow bent, 6 decimals: 2.642 against the ideal arm's 2.837, and 2.327 after the
            # flat descent): the ideal arm's answer is doubtful there too, the other seeds compete
            best = local
        # the other seeds: the ideal arm's solutions on a grid of its redundancy parameter and at
        # its intervals' ends and middles (near the stretched elbow also at the poses of other
        # elbow angles), the nearest polished, the nearest of those descended
        found = [] if best is None else [best]  # (best: the nearest of the seeds' solutions)
        grid = self._grid()
        rows: list[np.ndarray] = []
        branches: list[np.ndarray] = []
        wide = self._widened()
        sources = [(self.ideal, pose) for pose in [target, *self._elbow_poses(T)]]
        sources += [] if wide is None else [(wide, T)]
        for solver, pose in sources:
            try:  # the grid, and every feasible interval's ends and middle (narrow ones included)
                ivs = solver.intervals(pose)
            except (InvalidInput, SolverError):
                continue
            ends = [x for lo, hi in ivs for x in (lo, 0.5 * (lo + hi), hi)]
            first = len(rows)
            for t in np.concatenate([grid, ends]):  # one pose at many parameters: coefficients reused
                try:
                    rows.append(solver.solve(pose, float(t)))
                except (InvalidInput, SolverError):
                    continue
            branches += list(rows[first]) if len(rows) > first else []  # every branch, at one t
        seeds = np.clip(np.concatenate(rows), self.lower, self.upper) if rows else np.zeros((0, 7))
        gap = (seeds - ref) ** 2
        seeds = seeds[np.argsort(gap.sum(1) if w is None else gap @ w)]
        polished = []
        for x in seeds:  # nearest first, until enough polish onto the pose (the ideal arm's
            # nearest rows may have no counterpart: beyond this arm's reach there, they stall)
            p, err = self._polish(T, x)
            if err <= _POLISHED_TOL:
                polished.append((_dist(p, ref, w), p, err))
                if len(polished) >= _POLISHED:
                    break
        polished.sort(key=lambda c: c[0])
        for _d, p, err in polished[:_STARTS]:
            p = self._polisher.descend(T, p, ref, weights=w, tol=max(0.1 * POSE_TOL, 1.001 * err))
            if self._passes(T, p[None])[0]:
                found.append(p)
        local = self._from_ref(T, ref, w) if local is None else local
        if local is not None:
            found.append(local)
        bar = min((_dist(x, ref, w) for x in found), default=math.inf)
        found += self._ranked(T, ref, w, bar=bar, floor=None if q_wide is None else _dist(q_wide, ref, w))
        for x in self._aligned_seeds(T, ref):  # the stretched corner, where the polish stalls
            on_limit = (x == self.lower) | (x == self.upper)
            starts = [self._polish(T, x), self._polisher.finish(T, x)]
            starts += [self._polisher.finish(T, x, held=on_limit)] if on_limit.any() else []
            # the corners of the box next to the seed: its odd joints within _PIN of a limit put
            # on it and held (the real arm's solutions there are isolated points, which the
            # corner family's seed, off by its joints' spread, does not polish onto)
            pinned, near = self._pinned(x)
            if near.any() and not np.array_equal(near, on_limit):
                starts.append(self._polisher.finish(T, pinned, held=near))
            for p, err in starts:
                if err <= _POLISHED_TOL:
                    p = self._polisher.descend(T, p, ref, weights=w, tol=max(0.1 * POSE_TOL, 1.001 * err))
                    p = self._polisher.descend(T, p, ref, weights=w, tol=_POLISHED_TOL, singular=True)
                    if self._passes(T, p[None])[0]:
                        found.append(p)
        members = [x for x in (seed, best) if x is not None] + found + self._aligned_seeds(T, ref)
        members += branches
        bar = min((_dist(x, ref, w) for x in found), default=math.inf)
        slid, sheets = self._reduced(T, ref, w, members, bar=bar)  # (sheets: flat-descended already)
        found += slid + self._pair_members(T, ref, w, members)
        found = found or sheets or self._scattered(T, ref, w)  # the last seeds, dear: only where none passed
        numeric = None
        if found and self.structure == "srs":  # at aligned axes the numeric IK from ref competes
            try:  # (T has verified solutions: no proof of unreachability to try)
                numeric = self._numeric(T, ref, w, certify=False)
            except (NotConverged, Unreachable):
                pass
            else:
                found.append(numeric)
        if found:
            # the nearest few distinct answers, each descended over its flat solution set (the
            # nearest before need not be the nearest after: 1.998 against 1.992 on a 6-decimal
            # iiwa with the wrist triple aligned), and the numeric IK's answer, wherever it ranks:
            # the one seed that is not the ideal arm's (on the rtb iiwa at the aligned corner its
            # flat set led from 5.974 to 4.693, the three nearest answers' from 5.09 to 5.09); it
            # displaces none of the three: the descents over a sheet stop where they first meet its
            # edge, so two starts 1e-4 apart can end 1e-3 apart (held-out 282828 pose 9: the local
            # solve's 0.3498 led to 0.34855, the numeric IK's 0.3498 to 0.34777)
            tops: list[np.ndarray] = []
            for x in sorted((x for x in found if x is not numeric), key=lambda x: _dist(x, ref, w)):
                if all(np.abs(x - t).max() > _FOLD_SAME for t in tops):
                    tops.append(x)
                    if len(tops) >= _FLAT_STARTS:
                        break
            if numeric is not None:
                tops.append(numeric)
            flat = [self._flattened(T, x, ref, w) for x in tops]
            best = min(flat + sheets, key=lambda x: _dist(x, ref, w))
            if self._near_bound(best):  # creeping toward an arc's end on a bound: more rounds
                best = self._flattened(T, best, ref, w, rounds=_FLAT_MORE)
            best = self._in_band(T, self._settled(T, best, ref, w, doubtful=True), ref, w)
            return self._banded(T, best, ref, w)
        return self._numeric(T, ref, w)

    def _flattened(
        self, T: np.ndarray, q: np.ndarray, ref: np.ndarray, w, *, rounds: int = _FLAT_ROUNDS
    ) -> np.ndarray:
        """Return q, or its descent over a flat solution set toward ref when that passes and is nearer.

        SRS arms near aligned axes (:func:`aligned_sets`) or a singular configuration
        (:meth:`_singularity` < 1e-2: θ2 = θ6 = 0 with the elbow bent, where the descent from the
        local solve stopped 0.32 rad short on a 6-decimal iiwa) only: there J can be rank-deficient
        (σ_min ~ 1e-18 σ_max at the 8-decimal iiwa's corner), the solutions near q more than a
        curve, and the one-dimensional descents stop 1e-6 … 2e-3 rad short. Up to ``rounds``
        rounds of :meth:`Polisher.descend_flat` then :meth:`Polisher.descend`, each kept when it
        passes the check (:meth:`_passes`) and is nearer, until a round brings q no nearer; and
        the same rounds with :meth:`Polisher.descend` first: the nearer of the two ends.
        :meth:`nearest` gives its nearest answer after :data:`_FLAT_ROUNDS`, where it lies next to
        a bound (:meth:`_near_bound`), up to :data:`_FLAT_MORE` more: at the stretched elbow's
        reach the solutions to 5e-13 are a sliver along which each round creeps toward the arc's
        end (the rtb iiwa, shoulder triple aligned, θ5 on its limit, held-out seed 959595 pose
        77: 1e-6 … 1e-5 rad of distance per round for 8 rounds, the 4th 1.7e-5 short of the end
        on θ5's bound, where :meth:`_settled` does not move it). Both orders: where the solutions
        to 5e-13 are a sheet at the edge of the reach, each step stops where it first meets the
        sheet's edge (‖e‖ at the tolerance, no restoration below it), where every later step is
        refused, so the order decides the end (held-out 282828 pose 9, from the numeric IK's
        answer 0.34978: 0.34909 with the flat step first, 0.34777 with the descent first;
        959595 pose 9: the answer 2.7592 with the descent first alone, where the multistart
        reaches 2.7325 and the flat step first 2.6948).
        """
        if self.structure != "srs":
            return q
        if not aligned_sets(q, self._small) and not self._singularity(T, q) < _SINGULAR:
            return q
        ends = []
        for order in (
            (self._polisher.descend_flat, self._polisher.descend),
            (self._polisher.descend, self._polisher.descend_flat),
        ):
            x = q
            for _ in range(rounds):
                start = _dist(x, ref, w)
                for step in order:
                    p = step(T, x, ref, weights=w, tol=_POLISHED_TOL)
                    if _dist(p, ref, w) < _dist(x, ref, w) and self._passes(T, p[None])[0]:
                        x = p
                if not _dist(x, ref, w) < start:
                    break
            ends.append(x)
        return min(ends, key=lambda x: _dist(x, ref, w))

    def _settled(
        self, T: np.ndarray, q: np.ndarray, ref: np.ndarray, w, *, doubtful: bool = False
    ) -> np.ndarray:
        """Return q, or its KKT Newton refinement (:meth:`Polisher.settle`) when that passes and is nearer.

        Where a joint lies within 1e-9 … 1e-3 rad of a bound, the descent's answer can stop
        short of the arc's end (~1e-7 … 1e-6 rad of distance), where its error is linear;
        elsewhere a stationary point's is quadratic (below 1e-15 rad), and q is returned as it
        is — unless ``doubtful`` and near a singular configuration (:meth:`_singularity` < 1e-2),
        where the descent stalls farther (6e-3 rad from the arc's end at the iiwa's aligned
        corner).
        """
        if not self._near_bound(q) and not (doubtful and self._singularity(T, q) < _SINGULAR):
            return q
        p = self._polisher.settle(T, q, ref, weights=w, tol=0.1 * POSE_TOL)
        if _dist(p, ref, w) < _dist(q, ref, w) and self._passes(T, p[None])[0]:
            return p
        return q

    def _near_bound(self, q: np.ndarray) -> bool:
        """Return whether a joint of q (7,) lies within :data:`_SETTLE_NEAR` of a bound, not on it."""
        gap = np.minimum(q - self.lower, self.upper - q)
        return bool(np.any((gap > _ON_BOUND) & (gap < _SETTLE_NEAR)))

    def _in_band(self, T: np.ndarray, q: np.ndarray, ref: np.ndarray, w) -> np.ndarray:
        """Return q, or its descent among the solutions to :data:`_POLISHED_TOL` where that passes, nearer.

        Where the exact solutions lie just beyond a limit (the elbow on its limit on a rounded
        iiwa, θ2 ≈ 0), those within the limits reproduce T to 5e-13 at best: the descents within
        1.001 ‖e‖ of a seed's error, or 0.1 POSE_TOL, cannot move there (8 decimals, θ2 = 1.6e-10,
        six joints on limits: 6.08626 from q_ref, where the descent within the band reaches
        6.08445 and the numeric IK stopped at 6.08445).
        """
        p = self._polisher.descend(T, q, ref, weights=w, tol=_POLISHED_TOL)
        if _dist(p, ref, w) < _dist(q, ref, w) and self._passes(T, p[None])[0]:
            return p
        return q

    def _banded(self, T: np.ndarray, q: np.ndarray, ref: np.ndarray, w) -> np.ndarray:
        """Return q, or q moved across its tolerance band toward ref when that passes and is nearer.

        SRS arms (the doubtful answers of :meth:`nearest` only): near aligned axes J has
        singular values ~1e-8 σ_max, and the solutions to :data:`_POLISHED_TOL` are a band
        ~1e-5 rad wide across the self-motion, where the descents stop wherever they stop
        (on a 6-decimal iiwa at θ2 ≈ θ6 ≈ 0, held-out seed 626262: 1.6e-8 farther than another
        descent's stop, 4.8e-7 nearer after :meth:`Polisher.descend_band`).
        """
        if self.structure != "srs":
            return q
        p = self._polisher.descend_band(T, q, ref, weights=w, tol=_POLISHED_TOL)
        if _dist(p, ref, w) < _dist(q, ref, w) and self._passes(T, p[None])[0]:
            return p
        return q

    def _pinned(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (x', near): x, its odd joints within :data:`_PIN` of a limit put on it; near (7,) bool."""
        lo_gap, hi_gap = x - self.lower, self.upper - x
        odd = np.arange(7) % 2 == 0
        near = odd & (np.minimum(lo_gap, hi_gap) <= _PIN)
        out = np.where(near & (lo_gap <= hi_gap), self.lower, np.where(near, self.upper, x))
        return out, near

    def _aligned_seeds(self, T: np.ndarray, ref: np.ndarray) -> list[np.ndarray]:
        """Return ref projected onto the aligned corner of T's solutions (SRS arms aligned at q = 0).

        When the odd joints' axes lie on one line u at q = 0 (the stretched elbow, both triples
        aligned: the iiwa), the configurations with θ2 = θ4 = θ6 = 0 turn the hand M0 = T(0)
        about u only, by Σ_j s_j θ_j (j odd, s_j = ±1 the axis' sense along u). For T within
        :data:`_ALIGNED` of such a turn by c, the seeds are the odd joints φ_j = s_j θ_j
        nearest ref's with Σ φ_j = c + 2πk (every k within the limits' range of the sum; φ_j =
        clip(s_j r_j + Δ), Δ by bisection), the even joints 0. The real arm's solutions lie
        ~its deviation from these, and its polish stalls there (a singular root:
        :meth:`Polisher.finish`). Empty for other poses and arms.
        """
        corner = self._corner(T)
        if corner is None:
            return []
        sense, lo, hi, goals = corner
        odd = np.arange(0, 7, 2)
        r = np.clip(sense * ref[odd], lo, hi)
        out = []
        for goal in goals:
            a, b = float((lo - r).min()), float((hi - r).max())  # Δ brackets the sum's root
            for _ in range(60):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if np.clip(r + mid, lo, hi).sum() < goal else (a, mid)
            x = np.zeros(7)
            x[odd] = sense * np.clip(r + 0.5 * (a + b), lo, hi)
            if self._polisher.pose_error(T, x[None])[0] <= _ALIGNED:
                out.append(x)
        return out

    def _corner(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[float]] | None:
        """Return (s, lo, hi, goals) when T is within :data:`_ALIGNED` of a turn of M0 about the line.

        s (4,) the odd axes' senses along u, [lo, hi] (4,) the ranges of φ_j = s_j θ_j [rad],
        goals the sums Σ φ_j = c + 2πk within them (:meth:`_aligned_seeds`); None for other
        poses and arms.
        """
        if self._axis is None:
            return None
        u, sense, M0, p0 = self._axis
        R = T[:3, :3] @ M0[:3, :3].T
        skew = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        c = math.atan2(float(u @ skew), 0.5 * (float(np.trace(R)) - 1.0))
        K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        turn = np.eye(3) + math.sin(c) * K + (1.0 - math.cos(c)) * (K @ K)  # Rodrigues: about u by c
        hand = turn @ (M0[:3, 3] - p0) + p0
        if max(float(np.abs(turn - R).max()), float(np.linalg.norm(hand - T[:3, 3]))) > _ALIGNED:
            return None  # T is no turn of M0 about the line: not at the corner
        odd = np.arange(0, 7, 2)
        lo = np.minimum(sense * self.lower[odd], sense * self.upper[odd])
        hi = np.maximum(sense * self.lower[odd], sense * self.upper[odd])
        # every turn c + 2πk the odd joints' sum reaches (four ranges of ~2.6π: |k| ≤ 2 on the iiwa)
        k_lo, k_hi = math.ceil((lo.sum() - c) / (2.0 * math.pi)), math.floor((hi.sum() - c) / (2.0 * math.pi))
        return sense, lo, hi, [c + 2.0 * math.pi * k for k in range(k_lo, k_hi + 1)]

    def _scattered(self, T: np.ndarray, ref: np.ndarray, w) -> list[np.ndarray]:
        """Return the solutions polished from seeds spread over the aligned corner's family, descended.

        At the corner (:meth:`_aligned_seeds`) the ideal arm's solutions are a 3-dimensional
        family (θ2 = θ4 = θ6 = 0, Σ φ_j = c + 2πk), the real arm's only a curve in it (where its
        tilted axes' residuals, ~the deviation, are met by the even joints) and, T being at
        the border of the reach, only the arcs of it where the real reach is at least |W − S|:
        elsewhere Newton stops at a local maximum of the reach, short of the pose by ~1e-11 m.
        The seeds are :data:`_SCATTER` points of each sum's slice of the box (a seeded, fixed
        sequence); those that polish onto T are descended toward ref. Empty off the corner.
        """
        corner = self._corner(T)
        if corner is None:
            return []
        sense, lo, hi, goals = corner
        rng = np.random.default_rng(_SCATTER)
        odd = np.arange(0, 7, 2)
        found = []
        for goal in goals:
            phi = rng.uniform(lo, hi, (_SCATTER, 4))
            phi[:, 3] = goal - phi[:, :3].sum(1)
            phi = phi[(phi[:, 3] >= lo[3]) & (phi[:, 3] <= hi[3])]
            for x in phi:
                seed = np.zeros(7)
                seed[odd] = sense * x
                p, err = self._polish(T, seed)
                if err > _POLISHED_TOL:
                    continue
                p = self._polisher.descend(T, p, ref, weights=w, tol=max(0.1 * POSE_TOL, 1.001 * err))
                p = self._polisher.descend(T, p, ref, weights=w, tol=_POLISHED_TOL, singular=True)
                if self._passes(T, p[None])[0]:
                    found.append(p)
        return found

    def _pair_members(self, T: np.ndarray, ref: np.ndarray, w, members: list[np.ndarray]) -> list[np.ndarray]:
        """Return the solutions from the pair families' members nearest ref (SRS arms, the elbow bent).

        With θ2 (θ6) of a member within ``self._small`` of 0 and the elbow bent (no
        :func:`aligned_sets`), axes 1 and 3 (5 and 7) nearly coincide, and with the elbow
        stretched (θ4 there, θ2 and θ6 not: no aligned triple) axes 3 and 5 (8 decimals,
        θ4 = 1e-10, the six other joints on limits: the real arm's nearest, 4.0085 from q_ref, is a
        re-split of θ3 + θ5 on the shoulder's other branch, which no other seed reached; 5.9766
        before): the ideal arm's solutions
        keep only θ_a + s θ_b (s = ±1 the axes' relative sense), and the real arm's are a curve
        near that family, σ_min(J) ~ 1e-7, where the descents creep. Each such pair's member
        nearest ref within both joints' limits, on the best 2π line of the sum
        (:func:`planner.ik.srs.search.family_member`: the weighted projection
        θ_a = (w_a r_a + w_b (c − s r_b)) / (w_a + w_b) clipped to the line's box; where no line
        meets both ranges, the member's own split), seeds the reduced iteration
        (:func:`reduced_solve`, F = the pairs' first joints), slid along its curve
        (:func:`slide`), descended, checked. At most :data:`_PAIR_SEEDS` distinct seeds, nearest
        ref first; then the landings over each distinct pair family (:meth:`_pair_landed`).
        Empty for other arms.
        """
        if self.structure != "srs":
            return []
        lo, hi = self.lower, self.upper
        wv = np.ones(7) if w is None else np.maximum(w, 1e-9 * max(float(w.max()), 1e-300))
        search = self._polisher._search(T)
        seeds: list[tuple[float, np.ndarray, np.ndarray]] = []
        families: dict = {}  # the distinct pair families: key → (member, pairs, senses)
        # with the elbow stretched also the members' other shoulder and wrist branches (their pair
        # sums re-split into the limits: the branch of the nearest)
        for x in (y for m in members for y in (flips(m) if abs(math.sin(m[3])) <= self._small else [m])):
            if aligned_sets(x, self._small):
                continue  # the elbow stretched: the triples' families (_reduced)
            pairs = [(a, b) for a, m, b in _SRS_PAIRS if abs(math.sin(x[m])) <= self._small]
            if not pairs:
                continue
            omega = search.error_jacobian(np.clip(x, lo, hi))[1][3:]
            F = np.zeros(7, dtype=bool)
            y = np.clip(x, lo, hi)
            senses = np.ones(7)
            key: list = [tuple(pairs)]
            for a, b in pairs:
                F[a] = True
                sense = float(np.sign(omega[:, a] @ omega[:, b])) or 1.0
                senses[b] = sense
                total = float(x[a] + sense * x[b])
                key.append(round(total % (2.0 * math.pi), 2))
                ya = family_member(lo, hi, ref, wv, a, b, sense, total)
                if not math.isnan(ya):  # (none within both ranges: x's own split, clipped)
                    y[a], y[b] = ya, family._into(sense * (total - ya), lo[b], hi[b])
            seeds.append((_dist(y, ref, w), y, F))
            rest = ~np.isin(np.arange(7), [j for a, b in pairs for j in (a, (a + b) // 2, b)])
            if (2, 4) not in pairs:  # (the elbow pair: its members only, not its lattice)
                families.setdefault(
                    (*key, *np.round(np.clip(x, lo, hi)[rest], 1)), (np.clip(x, lo, hi), pairs, senses)
                )
        seeds.sort(key=lambda c: c[0])
        out: list[np.ndarray] = []
        tried: list[np.ndarray] = []
        for _d, y, F in seeds:
            if len(tried) >= _PAIR_SEEDS:
                break
            if any(np.abs(y - t).max() <= _FOLD_SAME for t in tried):
                continue
            tried.append(y)
            p, err = reduced_solve(search, y, F, lo, hi, tol=0.1 * POSE_TOL)
            if err > _POLISHED_TOL:
                continue
            p = slide(search, p, ref, wv, F, lo, hi, tol=0.1 * POSE_TOL)
            p = self._polisher.descend(T, p, ref, weights=w, tol=_POLISHED_TOL, singular=True)
            if self._passes(T, p[None])[0]:
                out.append(p)
        return out + self._pair_landed(T, search, list(families.values()), ref, w, wv)

    def _pair_landed(self, T: np.ndarray, search, families: list, ref: np.ndarray, w, wv) -> list[np.ndarray]:
        """Return the solutions from the landings of the pair families (:func:`pair_landings`), slid.

        The drawn and projected members of :meth:`_pair_members` can all lie in the basins
        of farther arcs (held-out 515151 pose 70, 8 decimals, both pairs: 3.29376 from q_ref
        where a random start's descents reach 3.27513): the landings of a lattice (spacing
        :data:`_LATTICE`'s 0.25 rad, as one aligned triple's) over each family visit every
        arc. The nearest are solved as the triples' (:meth:`_solve_landings`), and of those
        the nearest :data:`_REDUCED_SLIDES` distinct ones slid along their curves, descended,
        checked (``families``: (member (7,) within the limits, pairs [(a, b)], senses (7,))).
        """
        lo, hi = self.lower, self.upper
        h = _LATTICE[0]
        landed = []
        for x, pairs, senses in families:
            groups = [np.isin(np.arange(7), pair) for pair in pairs]
            for z in pair_landings(search, x, pairs, senses, lo, hi, spacing=h):
                landed.append((_dist(z, ref, w), z, groups, h))
        solved = sorted(self._solve_landings(T, search, landed, ref, w), key=lambda c: c[0])
        return self._slid(T, search, solved, ref, w, wv)

    def _reduced(
        self, T: np.ndarray, ref: np.ndarray, w, members: list[np.ndarray], *, bar: float = math.inf
    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Return (slid, sheets): the reduced problem's solutions at aligned axes (:mod:`planner.ik.aligned`).

        For each distinct aligned family among ``members`` (configurations near T's solutions:
        the elbow stretched and θ2 or θ6 near 0, :func:`aligned_sets`), its seeds
        (:func:`family_seeds`: ref projected onto each turn of the family's sum, and
        :data:`_REDUCED_SCATTER` drawn members per turn) are solved by the reduced iteration,
        and so are the nearest landings of a lattice over each family (:meth:`_landed`) and its
        seeds with one or two family joints on bounds (:meth:`_bound_solutions`;
        ``bar`` the distance of the nearest solution known, which prunes them); the nearest are
        slid along the solution curve to the nearest to ref, descended, and kept when they pass
        the check (``slid``); where the solutions at one are numerically a sheet (:meth:`_sheet`),
        it is also flat-descended without the slide (:meth:`_flattened`; ``sheets``, which
        :meth:`nearest` lets compete without descending them again, so that they do not take the
        slid answers' places among the few it flat-descends). Empty for other poses and structures.
        """
        if self.structure != "srs":
            return [], []
        search = self._polisher._search(T)
        wv = np.ones(7) if w is None else np.maximum(w, 1e-9 * max(float(w.max()), 1e-300))
        rng = np.random.default_rng(_REDUCED_SCATTER)
        seen: set = set()
        families = []  # (member, A, senses) of each distinct aligned family
        for x, A in ((y, A) for m in members for y in flips(m) for A in aligned_sets(y, self._small)):
            out_of = np.maximum(self.lower - x, x - self.upper)[~A]
            if np.any(out_of > _WIDEN_CAP):  # its fixed joints beyond the limits: not a family here
                continue
            x = np.where(A, x, np.clip(x, self.lower, self.upper))  # (the widened ideal arm's, clipped)
            omega = search.error_jacobian(x)[1][3:]
            sense = np.sign(omega[:, int(np.flatnonzero(A)[0])] @ omega)
            rest = ~A & ~np.isin(np.arange(7), [1, 3, 5])
            key = (A.tobytes(), round(float(sense[A] @ x[A]) % (2.0 * math.pi), 2), *np.round(x[rest], 1))
            if key not in seen:
                seen.add(key)
                families.append((x, A, sense))
        solved = self._family_solutions(search, families, ref, w, _REDUCED_SCATTER, rng)
        if not solved:  # the real curves are short arcs here: more seeds
            solved = self._family_solutions(search, families, ref, w, _REDUCED_MORE, rng)
        solved += self._landed(T, search, families, ref, w)
        bar = min([bar] + [c[0] for c in solved])
        solved += self._bound_solutions(search, families, ref, w, rng, bar=bar)
        solved.sort(key=lambda c: c[0])
        sheets: list[np.ndarray] = []
        return self._slid(T, search, solved, ref, w, wv, sheets=sheets), sheets

    def _slid(self, T: np.ndarray, search, solved: list, ref: np.ndarray, w, wv, *, sheets=None) -> list:
        """Return the nearest :data:`_REDUCED_SLIDES` distinct of ``solved`` slid, descended, checked.

        ``solved``: (distance, q, F) sorted by distance, F the reduced iteration's free set (None:
        not slid, descended only). Each is slid along its solution curve (:func:`slide`),
        descended and kept where it passes the check; where ``sheets`` is a list, a solution at
        which the solutions are a sheet (:meth:`_sheet`) is also flat-descended into it (kept
        there where it passes).
        """
        out: list[np.ndarray] = []
        starts: list[np.ndarray] = []
        for _d, p, F in solved:
            if any(np.abs(p - o).max() <= 1e-6 for o in starts):
                continue
            starts.append(p)
            if sheets is not None and F is not None and self._sheet(search, p):
                flat = self._flattened(T, p, ref, w)
                sheets += [flat] if self._passes(T, flat[None])[0] else []
            if F is not None:
                p = slide(search, p, ref, wv, F, self.lower, self.upper, tol=0.1 * POSE_TOL)
            p = self._polisher.descend(T, p, ref, weights=w, tol=_POLISHED_TOL, singular=True)
            if self._passes(T, p[None])[0]:
                out.append(p)
            if len(starts) >= _REDUCED_SLIDES:
                break
        return out

    @staticmethod
    def _sheet(search, q: np.ndarray) -> bool:
        """Return whether the solutions near q (7,) are numerically more than a curve: σ₆(J) < 1e-9 σ₁(J).

        (:meth:`Polisher.descend_flat`'s rank.) At the aligned corner (σ₆ ~ 1e-13 σ₁ at the
        reduced solutions, 6 decimals) the slide along one curve of :meth:`_reduced` can end in
        a farther basin of the distance than the flat descent from the same point (held-out
        959595 pose 9: the nearest reduced solution, 2.9932 from q_ref, slid to 2.9656 and then
        flattened to 2.9646; flattened without the slide, 2.6948, where nearest had answered
        2.7584 and 30 multistarts found 2.7325; 171717 pose 79, 8 decimals, wrist triple aligned:
        the second nearest, 2.8437, to 2.6548 where nearest had answered 2.6572).
        """
        sv = np.linalg.svd(search.error_jacobian(q)[1], compute_uv=False)
        return bool(sv[-1] < _SHEET * sv[0])

    def _family_solutions(self, search, families, ref: np.ndarray, w, scatter: int, rng) -> list:
        """Return (distance, q, F or None) of the reduced solves from each family's seeds (:meth:`_reduced`).

        F the family coordinates of q's curve; None where q is an end of it (the seed's solve
        stalled with joints on their bounds, solved again with those held: an isolated point).
        """
        lo, hi = self.lower, self.upper
        solved = []
        for x, A, sense in families:
            for y in family_seeds(x, A, sense, ref, lo, hi, scatter=scatter, rng=rng):
                F = split(A, y, lo, hi)
                p, err = reduced_solve(search, y, F, lo, hi, tol=0.1 * POSE_TOL)
                curve: np.ndarray | None = F
                if err > _POLISHED_TOL:
                    # the curve leaves the box: its end there, the joints on (or, in the seed, next
                    # to) their bounds put on them and held (a family joint among them: another
                    # one dependent)
                    gap = np.minimum(y - lo, hi - y)
                    held = (p <= lo) | (p >= hi) | (gap <= _REDUCED_PIN)
                    start = np.where(held & (y - lo <= hi - y), lo, np.where(held, hi, p))
                    if held.any() and (A & ~held).sum() >= 2:
                        F = split(A & ~held, start, lo, hi)
                        p, err = reduced_solve(search, start, F, lo, hi, tol=0.1 * POSE_TOL, held=held)
                        curve = None
                if err <= _POLISHED_TOL:
                    solved.append((_dist(p, ref, w), p, curve))
        return solved

    def _landed(self, T: np.ndarray, search, families, ref: np.ndarray, w) -> list:
        """Return (distance, q, F) of the reduced solves from the nearest landings (:func:`landings`).

        The landings of every family (lattice spacing h = :data:`_LATTICE`: 0.25 rad with one
        triple aligned, 0.4 rad at the corner) sample each of its real solution curves at about
        h, so the nearest curve has a landing within ~2h of the nearest distance d₀ of all of
        them: those within √d₀ + 2h, each farther than h (in every joint) from those before,
        are solved, at most :data:`_LANDED` (of :data:`_LANDED_TRIED`); a solve that stops
        short within :data:`_STALLED` (at the corner's singular roots) is finished by
        undamped Gauss–Newton on the whole arm (:meth:`Polisher.finish`), and where that stops
        short too, by the numeric IK from there (:meth:`_numeric_finish`).
        """
        lo, hi = self.lower, self.upper
        landed = []
        for x, A, sense in families:
            h = _LATTICE[int(A.sum()) - 3]
            landed += [
                (_dist(z, ref, w), z, [A], h) for z in landings(search, x, A, sense, lo, hi, spacing=h)
            ]
        return self._solve_landings(T, search, landed, ref, w)

    def _solve_landings(self, T: np.ndarray, search, landed: list, ref: np.ndarray, w) -> list:
        """Return (distance, q, F) of the reduced solves from the nearest of ``landed`` (:meth:`_landed`).

        ``landed``: (distance, z (7,), groups, h), groups the families' sets of aligned joints
        (one set, or a pair per aligned pair: :meth:`_pair_landed`), F their union each without
        the joint farthest from its bounds (:func:`split`).
        """
        lo, hi = self.lower, self.upper
        landed.sort(key=lambda c: c[0])
        solved: list = []
        starts: list[np.ndarray] = []
        for d, z, groups, h in landed:
            if len(starts) >= _LANDED_TRIED or len(solved) >= _LANDED:
                break
            if solved and math.sqrt(d) > math.sqrt(solved[0][3]) + 2.0 * h:
                break
            if any(np.abs(z - o).max() <= h for o in starts):
                continue
            starts.append(z)
            F = np.logical_or.reduce([split(A, z, lo, hi) for A in groups])
            p, err = reduced_solve(search, z, F, lo, hi, tol=0.1 * POSE_TOL)
            if _POLISHED_TOL < err <= _STALLED:  # stopped short (a singular root): undamped Gauss–Newton
                p, err = self._polisher.finish(T, p)
            if _POLISHED_TOL < err <= _STALLED:  # still short: the numeric IK from there
                p, err = self._numeric_finish(search, T, p, err)
            if err <= _POLISHED_TOL:
                solved.append((_dist(p, ref, w), p, F, d))
        return [c[:3] for c in solved]

    def _numeric_finish(self, search, T: np.ndarray, p: np.ndarray, err: float) -> tuple[np.ndarray, float]:
        """Return (q, ‖e(q)‖): the numeric IK's answer (tol 1e-12) from p if nearer the pose, else (p, err).

        At the aligned corner, at poses near a maximum of the real arm's reach over the family,
        the reduced iteration and :meth:`Polisher.finish` stop 1e-12 … 1e-8 short of the pose
        (their Gauss–Newton steps along the near-null directions overshoot), where the
        Levenberg–Marquardt of :func:`planner.ik.solve_numeric` reaches ‖e‖ ≤ 5e-13 within
        ~1e-2 rad (held-out seed 404040 pose 42, 6 decimals: the 16 nearest landings all stopped
        4e-12 … 7e-8 short, the numeric IK from most of those stops reached the pose, the
        nearest 2.53 from q_ref, where nearest had answered 3.57). From p only (no
        restarts: their answers are no finish of p, and where p's fails they cost ~50 starts),
        and without the numeric IK's proof of unreachability where it fails (the pose was
        reached: the proof can only fail, ~0.4 s each, 5 of the 6 s of a slow call).
        """
        from planner.ik.numeric import solve_numeric

        try:
            q = solve_numeric(self.arm, T, p, closed_form=False, tol=POSE_TOL, restarts=0, certify=False)
        except (NotConverged, Unreachable):
            return p, err
        e = float(np.linalg.norm(search.error_jacobian(q)[0]))
        return (q, e) if e < err else (p, err)

    def _bound_solutions(self, search, families, ref: np.ndarray, w, rng, *, bar: float) -> list:
        """Return (distance, q, F or None) of the reduced solves with family joints held on bounds.

        For each family and each case of :func:`bound_cases` (one or two of its joints on a
        bound): seeds on the ideal family with those joints there (:func:`family_seeds` with
        ``at``; :data:`_BOUND_SCATTER` drawn members besides ref's projection where two or more
        stay free), solved by :func:`reduced_solve` with them held. One held: the end of a
        solution curve on that face of the box (F its curve's coordinates, to slide inward
        from); two: a corner of the box the curve passes through (F None: isolated). A case is
        skipped where the held joints alone are at least ``bar`` from ref (Σ_{j∈H} w_j (b_j −
        r_j)², a lower bound of its solutions' distance; ``bar`` lowered by each one found).
        """
        lo, hi = self.lower, self.upper
        wv = np.ones(7) if w is None else w
        solved = []
        for x, A, sense in families:
            for at in bound_cases(A, lo, hi):
                held = ~np.isnan(at)
                if float(wv[held] @ (at[held] - ref[held]) ** 2) >= bar:
                    continue
                free = A & ~held
                for y in family_seeds(x, A, sense, ref, lo, hi, scatter=_BOUND_SCATTER, rng=rng, at=at):
                    F = split(free, y, lo, hi)
                    p, err = reduced_solve(search, y, F, lo, hi, tol=0.1 * POSE_TOL, held=held)
                    if err <= _POLISHED_TOL:
                        curve = split(A, p, lo, hi) if held.sum() == 1 else None
                        solved.append((_dist(p, ref, w), p, curve))
                        bar = min(bar, solved[-1][0])
        return solved

    def _widened(self):
        """Return the ideal arm's closed form with its ranges widened, or None (built at first use).

        Each range grows by min(32 δ, 0.05) rad at both ends (δ the deviation; at most a quarter
        of what the range lacks of a full turn). The real arm's solutions next to a limit can
        have counterparts on the ideal arm only beyond it (the rtb-data iiwa's θ4 at 2.0940
        of 2.0942 needs 2.0968 on the ideal arm): those seed the polish, clipped into the limits.
        """
        return self._widened_by(self._pose_widening(None))

    def _widened_by(self, widening: float):
        """Return the ideal arm's closed form with its ranges ``widening`` [rad] longer at both ends, or None.

        (At most a quarter of what a range lacks of a full turn; None where the widened arm has no
        closed form.) Built once per widening.
        """
        if widening not in self._wider:
            from planner.ik.analytic import analytic

            room = np.maximum(2.0 * math.pi - (self.upper - self.lower), 0.0)
            widen = np.minimum(widening, 0.25 * room)
            try:
                arm = self.ideal_arm.with_limits(lower=self.lower - widen, upper=self.upper + widen)
                self._wider[widening] = analytic(arm)
            except InvalidInput:
                self._wider[widening] = None
        return self._wider[widening]

    def _pose_widening(self, T: np.ndarray | None) -> float:
        """Return how far beyond the limits T's real solutions can have their ideal counterparts [rad].

        The widened arm's min(32 δ, 0.05) (:meth:`_widened`), and within the stretched elbow's
        band (:meth:`_elbow_poses`) that band b = min(2 √(4δ/c), 0.5): there the real arm's
        solutions spread over elbow angles |θ4 − θ4*| ≲ b about the ideal arm's, where σ_min(J)
        ~ |sin θ4| and the counterpart of a real solution with joints on their limits moves
        with them, ~η/σ_min beyond the limits (6 decimals, θ4 = −1e-7, six joints on limits: the
        counterpart of the solution the pose came from is among the ranked candidates of the arm
        widened by 1e-3, not of the arm widened by 2e-5 or 1e-4). T None: the widened arm's.
        """
        widening = min(_WIDEN_GAIN * self.deviation, _WIDEN_CAP)
        if T is not None and self._elbow_poses(T):
            widening = max(widening, self._band())
        return widening

    def _ideal_nearest(
        self, T: np.ndarray, ref: np.ndarray, w, options
    ) -> tuple[np.ndarray | None, np.ndarray]:
        """Return (the ideal arm's nearest to ref or None, the pose it solved).

        Where the ideal arm has no solution of T (near its reach), of T moved just within it
        (:meth:`_within_reach`), else None with T.
        """
        try:
            return self.ideal.nearest(T, ref, weights=w, **options), T
        except (Unreachable, SolverError):
            pulled = self._within_reach(T)
        if pulled is None:
            return None, T
        try:
            return self.ideal.nearest(pulled, ref, weights=w, **options), pulled
        except (Unreachable, SolverError):
            return None, pulled

    def _to_bounds(self, ref: np.ndarray, w) -> float:
        """Return min_j w_j g_j², g_j ref's distance to the nearer bound of joint j [rad²].

        A configuration beyond a limit is at least this far from ref (in the distance of
        :meth:`nearest`): the widened ideal arm's nearest beyond a limit cannot beat a seed
        nearer than this.
        """
        gap = np.maximum(np.minimum(ref - self.lower, self.upper - ref), 0.0) ** 2  # (0 beyond a limit)
        return float(gap.min() if w is None else (w * gap).min())

    def _ranked(
        self, T: np.ndarray, ref: np.ndarray, w, *, bar: float, floor: float | None
    ) -> list[np.ndarray]:
        """Return the solutions refined from the widened ideal SRS arm's ranked candidates (:meth:`nearest`).

        The widened arm's feasible set holds the ideal counterparts of the real solutions that
        lie within its widening ω (:meth:`_widened`) of the limits, so a real solution x has a
        counterpart c with |c_j − x_j| ≲ ω and its distance √d(x) ≥ √d(c) − ω √(Σ w_j). Its
        search's candidates (the distance's local minima over every branch's feasible arm-angle
        intervals, nearest first, at most 64: ``SrsIK._ranked_rows``) are clipped into the limits
        and each refined on the arm (:meth:`_refine`: Newton, undamped Gauss–Newton with its
        joints on a limit held, the descent), until a candidate is farther than the nearest
        solution known (``bar``, lowered by each one found) by more than that slack (none where
        ``floor``, the distance of the widened arm's nearest (:meth:`_widened`, when the pose's
        widening is that arm's), is already beyond it: no candidate is nearer than that nearest;
        ~50 ms of NumPy search saved). At a corner
        of the box next to a singular configuration (8 decimals, θ2 = −1e-6, six joints on their
        limits) the real solution is an isolated point there, its counterpart the 10th candidate
        (the nearer nine lie beyond the limits on the widened arm and on the real one: none
        refines), which no seed of the grid, the intervals' ends or the local solves reaches.
        Empty for the other structures.
        """
        widening = self._pose_widening(T)
        wide = self._widened_by(widening)
        ranked = getattr(wide, "_ranked_rows", None)
        if ranked is None:
            return []
        wv = np.ones(7) if w is None else w
        slack = float(np.max(wide.upper - self.upper)) * math.sqrt(float(wv.sum()))
        if floor is not None and widening == self._pose_widening(None):
            if math.sqrt(floor) > math.sqrt(bar) + slack:
                return []
        rows = np.clip(ranked(T, ref, wv), self.lower, self.upper)
        out: list[np.ndarray] = []
        tried = np.zeros((0, 7))
        for x in rows:  # (nearest first)
            if math.sqrt(_dist(x, ref, w)) > math.sqrt(bar) + slack:
                break
            if not len(_apart(x[None], tried, _SAME)):
                continue
            tried = np.concatenate([tried, x[None]])
            p = self._refine(T, x, ref, w)
            if p is not None:
                out.append(p)
                bar = min(bar, _dist(p, ref, w))
        return out

    def _wide_nearest(
        self, T: np.ndarray, ref: np.ndarray, w, options, *, beyond: bool = False
    ) -> np.ndarray | None:
        """Return the widened ideal arm's nearest to ref, clipped into the limits, or None.

        With ``beyond``, None also where it lies within the limits (then it is the ideal arm's).
        """
        wide = self._widened()
        if wide is None:
            return None
        try:
            q = wide.nearest(T, ref, weights=w, **options)
        except (Unreachable, SolverError):
            return None
        if beyond and np.all(q >= self.lower) and np.all(q <= self.upper):
            return None
        return np.clip(q, self.lower, self.upper)

    def _grid(self) -> np.ndarray:
        """Return the redundancy parameter's grid of the fallback seeds (:data:`_GRID` values).

        The arm angle over [−π, π) (SRS), θ1 or q7 over its limits (ARMAR, Panda).
        """
        if self._hold is None:
            return np.linspace(-math.pi, math.pi, _GRID, endpoint=False)
        return np.linspace(self.lower[self._hold], self.upper[self._hold], _GRID)

    def _from_ref(self, T: np.ndarray, ref: np.ndarray, w) -> np.ndarray | None:
        """Return the local solve from ref (Newton within the limits, then the descent), or None.

        Where Newton stalls: undamped Gauss–Newton (:meth:`Polisher.finish`) from ref, then with
        ref's joints that are on a limit held there (a solution at a corner of the box).
        """
        start = np.clip(ref, self.lower, self.upper)
        r, err = self._polisher.polish(T, start, patience=_REF_PATIENCE)
        if _POLISHED_TOL < err <= _STALLED:  # stalled at a singular root: undamped Gauss–Newton from ref
            r, err = self._polisher.finish(T, start)
        on_limit = (start == self.lower) | (start == self.upper)
        if err > _POLISHED_TOL and on_limit.any():  # a corner of the box: ref's joints on limits held
            r, err = self._polisher.finish(T, start, held=on_limit)
        if err > _POLISHED_TOL:
            return None
        r = self._polisher.descend(T, r, ref, weights=w, tol=max(0.1 * POSE_TOL, 1.001 * err))
        return r if self._passes(T, r[None])[0] else None

    def _refine(self, T: np.ndarray, seed: np.ndarray, ref: np.ndarray, w) -> np.ndarray | None:
        """Return the seed polished (the parameter held, else free) and descended toward ref, or None.

        None when the result fails the check (:meth:`_passes`). Where the polish stalls, undamped
        Gauss–Newton from the seed itself, then with its joints on a limit held, then (the
        Panda) re-split (:meth:`_resplit`): at q2 = 0 with q4 on its limit, 6 decimals, Newton
        from the widened ideal arm's seed stops at 3e-10 where Gauss–Newton from the seed
        reaches the pose, and from the ideal arm's at 5e-12 where only another split of
        q1 + q3 does (q7 free: at the seed's own q7 the real arm has no solution).
        """
        p, err = self._polish(T, seed)
        on_limit = (seed == self.lower) | (seed == self.upper)
        for held in (None, on_limit) if on_limit.any() else (None,):
            if err <= _POLISHED_TOL:
                break
            p, err = min((p, err), self._polisher.finish(T, seed, held=held), key=lambda c: c[1])
        if err > _POLISHED_TOL:  # the Panda at an aligned pair: the seed re-split, every joint free
            root = self._resplit(T, seed, None)
            if root is None:
                return None
            p, err = root, float(self._polisher.pose_error(T, root[None])[0])
        p = self._polisher.descend(T, p, ref, weights=w, tol=max(0.1 * POSE_TOL, 1.001 * err))
        return p if self._passes(T, p[None])[0] else None

    def _polish(self, T: np.ndarray, seed: np.ndarray) -> tuple[np.ndarray, float]:
        """Return Newton's polish of seed on the arm, (q, ‖e‖).

        The parameter joint held first; free when that misses :data:`_POLISHED_TOL`; then, near a
        singular configuration where Newton slows down, with more patience.
        """
        p, err = self._polisher.polish(T, seed, hold=self._hold)
        if err > _POLISHED_TOL:  # outside the basin with the parameter held: free it
            p, err = self._polisher.polish(T, seed)
        if _POLISHED_TOL < err <= 1e-8:  # converging, slowly (near a singular configuration)
            p, err = self._polisher.polish(T, p, patience=_REF_PATIENCE)
        if _POLISHED_TOL < err <= 1e-8:  # stalled by the damping at a singular root
            p, err = self._polisher.finish(T, p)
        return p, err

    def _doubtful(self, T: np.ndarray, q: np.ndarray) -> bool:
        """Return whether the polished ideal answer q may not be the real arm's nearest.

        Near a singular configuration (:meth:`_singularity` < 1e-2), within the stretched
        elbow's band (:meth:`_elbow_poses`), or near aligned axes (:func:`aligned_sets`: the
        elbow and θ2 or θ6 within the band, where :meth:`_reduced` competes).
        """
        if self._singularity(T, q) < _SINGULAR or bool(self._elbow_poses(T)):
            return True
        return self.structure == "srs" and (
            bool(aligned_sets(q, self._small)) or self._aligned_pose(T) or bool(self._pair_extremes(T))
        )

    def _pair_extremes(self, T: np.ndarray) -> list[float]:
        """Return the ideal SRS arm's arm angles ψ where T's solutions have θ2 or θ6 near 0 (else []).

        (:meth:`_doubtful`: the pair families' members then compete, :meth:`_pair_members`.)

        The extremes of ψ ↦ U (:func:`planner.ik.srs.search.extremes`: cos of θ2 or θ6 from
        0) with 1 − |U| ≤ FAMILY_GAP (1e-6), where the ideal arm's closed form has an aligned
        pair's family (θ_a + s θ_b fixed) and the real arm's solutions, a deviation off it, a
        curve near that family with σ_min(J) ~ 1e-7: a nearest elsewhere is doubtful there.
        """
        if self.structure != "srs" or not self._pair_possible(T):
            return []
        from planner.ik.srs.search import FAMILY_GAP, extremes

        ps = self.ideal.form.setup(T[None])
        if not ps.exists[0]:
            return []
        return [px for px, gap, *_ in extremes(ps.values[0]) if gap <= FAMILY_GAP]

    def _aligned_pose(self, T: np.ndarray) -> bool:
        """Return whether T's solutions on the ideal SRS arm are near aligned axes (:func:`aligned_sets`).

        With W the wrist centre and S the shoulder point of the ideal arm, v = W − S: the elbow
        within b = ``self._small`` of stretched ((K0 − ½|v|²)/ρ4 ≤ −cos b) and v within b of
        axis 1 (θ2 near 0) or of axis 7 at the pose (θ6 near 0).
        """
        form = self.ideal.form
        G = T @ form.Minv
        v = G[:3, :3] @ form.W0 + G[:3, 3] - form.S
        d = float(np.linalg.norm(v))
        if not (d > 0.0 and (form._K0 - 0.5 * d * d) / form._rho4 <= -math.cos(self._small)):
            return False
        limit = d * math.sin(self._small)
        axis1, axis7 = self._end_axes
        return (
            min(
                float(np.linalg.norm(np.cross(v, axis1))),
                float(np.linalg.norm(np.cross(v, G[:3, :3] @ axis7))),
            )
            <= limit
        )

    def _pair_possible(self, T: np.ndarray) -> bool:
        """Return whether T's elbow circle (ideal SRS arm) comes within :data:`_PAIR_SCREEN` of θ2 or θ6 = 0.

        The cheap screen of :meth:`_pair_extremes` (its pose setup costs ~0.7 ms in NumPy).
        With d = |W − S| (W the wrist centre, S the shoulder point), the elbows lie on a circle
        about v = (W − S)/d: the upper arm at α from v, cos α = (l_u² + d² − l_f²)/(2 l_u d),
        the forearm at α' from −v, cos α' = (l_f² + d² − l_u²)/(2 l_f d). The least angle of
        the upper arm from the line of axis 1 (θ2 from 0) is min(|β − α|, |π − β − α|), β the
        angle of v from axis 1; likewise of the forearm from axis 7 at the pose (θ6).
        """
        form, par = self.ideal.form, self.ideal.params
        G = T @ form.Minv
        v = G[:3, :3] @ form.W0 + G[:3, 3] - form.S
        d = float(np.linalg.norm(v))
        if not d > 0.0:
            return True
        lu, lf = par.upper_arm, par.forearm
        axis1, axis7 = self._end_axes
        for length, other, axis in ((lu, lf, axis1), (lf, lu, -(G[:3, :3] @ axis7))):
            cos = (length * length + d * d - other * other) / (2.0 * length * d)
            alpha = math.acos(min(max(cos, -1.0), 1.0))
            beta = math.acos(min(max(float(axis @ v) / d, -1.0), 1.0))
            if min(abs(beta - alpha), abs(math.pi - beta - alpha)) <= _PAIR_SCREEN:
                return True
        return False

    def _singularity(self, T: np.ndarray, q: np.ndarray) -> float:
        """Return how near q is to a singular configuration: 0 at one.

        The SRS closed form's min |sin| of θ2, θ4, θ6 from their singular values
        (``SrsIK._singularity``), else σ_min of the arm's pose Jacobian.
        """
        measure = getattr(self.ideal, "_singularity", None)
        if measure is not None:
            return float(measure(q))
        return self._polisher.smallest_singular_value(T, q)

    def _elbow_poses(self, T: np.ndarray) -> list[np.ndarray]:
        """Return T with its wrist centre moved to the ideal SRS arm's reach at a few elbow angles.

        Near the stretched elbow an arm off SRS by δ does not keep θ4 along its self-motion
        (its shoulder point moves by up to ~2δ), so its solutions spread over elbow angles
        |θ4 − θ4*| ≲ b = 2 √(4δ/c) (c = l_u l_f / (2 (l_u + l_f)), θ4* stretched), which
        the ideal arm reaches only at other wrist distances: the hand moved along the
        shoulder–wrist line to the ideal reach at 5 elbow angles across that band, each a
        seed. Empty away from the band, and for the other structures.
        """
        if self.structure != "srs":
            return []
        form = self.ideal.form
        G = T @ form.Minv
        W = G[:3, :3] @ form.W0 + G[:3, 3]
        v = W - form.S
        d = float(np.linalg.norm(v))
        band = self._band()
        reach = (form._K0 - 0.5 * d * d) / form._rho4  # −1 at the stretched elbow
        if not (d > 0.0 and reach <= -math.cos(band)):
            return []
        out = []
        for bend in np.linspace(0.0, band, _BENDS):
            target = math.sqrt(max(2.0 * (form._K0 + form._rho4 * math.cos(bend)), 0.0)) - 1e-12
            pose = np.array(T, dtype=float)
            pose[:3, 3] += (target - d) * v / d
            out.append(pose)
        return out

    def _band(self) -> float:
        """Return the stretched elbow's band b = min(2 √(4δ/c), 0.5) [rad] (:meth:`_elbow_poses`; SRS)."""
        p = self.ideal.params
        c = p.upper_arm * p.forearm / (2.0 * (p.upper_arm + p.forearm))
        return min(2.0 * math.sqrt(4.0 * self.deviation / c), 0.5)

    def _within_reach(self, T: np.ndarray, *, most: float = math.inf) -> np.ndarray | None:
        """Return T moved just within the ideal SRS arm's reach (None: within it, or not SRS).

        Near the stretched elbow the ideal arm's reach differs from the real one's by up to
        the deviation: the hand is moved along the shoulder–wrist line until its wrist centre
        is 1e-12 inside the ideal elbow's range, so that the ideal arm's nearest seeds there.
        None also where that move would be longer than ``most`` [m].
        """
        if self.structure != "srs":
            return None
        form = self.ideal.form
        G = T @ form.Minv
        W = G[:3, :3] @ form.W0 + G[:3, 3]
        d = float(np.linalg.norm(W - form.S))
        lo, hi = self.ideal._reach
        target = min(max(d, lo + 1e-12), hi - 1e-12)
        if target == d or d == 0.0 or abs(target - d) > most:
            return None
        out = np.array(T, dtype=float)
        out[:3, 3] += (target - d) * (W - form.S) / d
        return out

    def follow(self, Ts, *, q0=None, dt: float = 0.01, **options) -> Trajectory:
        """Return the ideal arm's :meth:`follow` of Ts (N, 4, 4), every sample polished on the arm.

        ``info`` and ``extras`` are the ideal solver's (``info["polished"]`` True); a sample
        whose polish fails the check raises SolverError.
        """
        Ts = as_matrix(Ts, (-1, 4, 4), "Ts")
        traj = self.ideal.follow(Ts, q0=q0, dt=dt, **options)
        Q = np.array(traj.q, dtype=float)
        for i in range(Q.shape[0]):
            p, _ = self._polisher.polish(Ts[i], Q[i], hold=self._hold)
            if not self._passes(Ts[i], p[None])[0]:
                p, _ = self._polisher.polish(Ts[i], Q[i])
            if not self._passes(Ts[i], p[None])[0]:
                raise SolverError(
                    f"NearIK.follow: sample {i} does not polish onto its pose on {self.arm.name}; "
                    "please report these poses",
                    solver="NearIK",
                )
            Q[i] = p
        info = dict(traj.info, method=f"NearIK.follow ({self.structure}, polished)", polished=True)
        return Trajectory(traj.t, Q, arm=self.arm, info=info, extras=traj.extras)

    def arm_angle(self, q) -> tuple[float, int]:
        """Return the ideal arm's arm angle and branch of q (SRS arms only; approximate)."""
        angle = getattr(self.ideal, "arm_angle", None)
        if angle is None:
            raise AttributeError(f"{type(self.ideal).__name__} has no arm_angle")
        return angle(q)

    def why_unreachable(self, T) -> str:
        """Explain, from the ideal arm, why T has no solution (approximate for the real arm)."""
        return (
            f"(by the ideal {self.structure} arm, {self.deviation:.3g} from this one) "
            + self.ideal.why_unreachable(T)
        )
