"""The feasible arm angles of an SRS arm under all joint limits, in closed form.

Every joint angle of branch b is a function of ψ through the value triples of
:mod:`planner.ik.srs.arm_angle` (V(ψ) = α sin ψ + β cos ψ + γ):

* tangent type (θ1, θ3, θ5, θ7): θ = atan2(N(ψ), D(ψ)), so θ = β exactly where
  N cos β − D sin β = 0 (the sign GC cancels);
* cosine type (θ2, θ6): θ = φ + GC·acos U(ψ), so θ = β exactly where U = cos(β − φ);
* θ4 does not depend on ψ.

Each is one equation A sin ψ + B cos ψ + C = 0 with the roots ψ = atan2(A, B) ± acos(−C/ρ),
ρ = √(A² + B²) (a double root where |C| = ρ, within 1e-12 ρ). The roots of all joints at
both limits, for one elbow sign, cut (−π, π] into cells on which no joint crosses a limit
and no tangent-type angle jumps (N = D = 0 solves every such equation), so feasibility
is constant on a cell: one evaluation at its middle decides it, one at each root decides
the root itself (an isolated feasible root is a zero-width interval). The intervals of a
branch are the maximal chains of feasible cells and roots. Joint angles are wrapped into
[lo − 1e-10, lo − 1e-10 + 2π) (the wrap cut is the root θ = lo). An interval that
crosses ψ = ±π is reported as two, one ending at π and one starting at −π.

Near the stretched elbow, where the pose fixes θ4 (and with it the other joints) only to
δ4 (``ArmAngleForm.setup``), the limits of the pose are widened by its τ = ``ps.tau``
(lo − τ, hi + τ for the roots, the wrap cut and the test): a joint on its limit is not
lost to θ4's uncertainty. Away from there τ ≈ 1e-14 rad. The roots are taken at
lo − τ − CUT_SLACK (hi + τ + CUT_SLACK) and the cells tested to that tolerance, so that every
interval end is within LIMIT_TOL of the limits with CUT_SLACK to spare.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LIMIT_TOL", "limit_roots", "feasible_cells", "assemble"]

LIMIT_TOL = 1e-10  # rad: a joint this close outside its limit counts as within (and is clipped)
# rad: the cuts sit this far outside the limits (plus τ) and a cell counts as feasible when its
# middle is within that (half LIMIT_TOL): a feasible cell then stays within the cut, so its end
# points are within LIMIT_TOL with half of it to spare. With the cuts at the limits and the test
# at LIMIT_TOL, a cell whose middle was within LIMIT_TOL could end where a joint was beyond it
# (θ5 1.8e-10 below its limit at the interval's end, 3e-8 past its true end)
CUT_SLACK = 0.5 * LIMIT_TOL
_TANGENT = ((0, 0, 1), (2, 3, 4), (4, 5, 6), (6, 8, 9))  # (joint, N value, D value)
_COSINE = ((1, 2, 0), (5, 7, 1))  # (joint, U value, which φ)


def _sinusoid_roots(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Roots ψ ∈ (−π, π] of A sin ψ + B cos ψ + C = 0 for arrays (k,): (2k,), NaN where none."""
    rho = np.hypot(A, B)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = -C / rho
    ok = (rho > 1e-300) & (np.abs(r) <= 1.0 + 1e-12)
    half = np.arccos(np.clip(r, -1.0, 1.0))
    delta = np.arctan2(A, B)
    roots = np.concatenate([delta + half, delta - half])
    roots = np.where(np.concatenate([ok, ok]), roots, np.nan)
    return np.mod(roots + math.pi, 2.0 * math.pi) - math.pi


def limit_roots(values: np.ndarray, phi: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Return all ψ where a joint of one elbow sign is at a limit.

    All ψ where a joint of one elbow sign is at a limit: ``values`` (10, 3) → roots (48,)
    (NaN where an equation has none).
    """
    A, B, C = [], [], []
    for j, kn, kd in _TANGENT:
        for beta in (lower[j], upper[j]):
            cb, sb = math.cos(beta), math.sin(beta)
            e = values[kn] * cb - values[kd] * sb
            A.append(e[0])
            B.append(e[1])
            C.append(e[2])
    for j, ku, t in _COSINE:
        for beta in (lower[j], upper[j]):
            e = values[ku]
            A.append(e[0])
            B.append(e[1])
            C.append(e[2] - math.cos(beta - phi[t]))
    return _sinusoid_roots(np.array(A), np.array(B), np.array(C))


def feasible_cells(form, ps, lower: np.ndarray, upper: np.ndarray):
    """Return the cut points of (−π, π] and their feasibility for pose 0 of ``ps``.

    Returns
    -------
    points : (P,) sorted cut points, −π and π included
    at_points : (P, 8) bool, every joint within its limits (± LIMIT_TOL + 1.05 τ) at the point
    in_cells : (P − 1, 8) bool, the same to ± CUT_SLACK + 1.05 τ at the middle of each cell
        (the cuts are the roots of every joint at its limits ± (CUT_SLACK + τ))
    angles : (P, 8, 7) the joint angles at the points
    """
    cut = float(ps.tau[0]) + CUT_SLACK
    roots = [limit_roots(ps.values[0, i4], form.phi, lower - cut, upper + cut) for i4 in (0, 1)]
    pts = np.concatenate([np.concatenate(roots), [-math.pi, math.pi]])
    pts = np.unique(pts[np.isfinite(pts)])
    keep = np.concatenate([[True], np.diff(pts) > 1e-15])
    pts = pts[keep]
    pts[-1] = math.pi
    mids = 0.5 * (pts[:-1] + pts[1:])
    q = form.angles(ps, np.concatenate([pts, mids])[None], lower=lower, upper=upper)[0]
    P = pts.size
    at = form.within(ps, q[None, :P], lower=lower, upper=upper)[0]  # NaN → False
    cells = form.within(ps, q[None, P:], lower=lower + CUT_SLACK, upper=upper - CUT_SLACK)[0]
    return pts, at, cells, q[:P]


def assemble(points: np.ndarray, at_points: np.ndarray, in_cells: np.ndarray) -> list[list[tuple]]:
    """Return, per branch, the feasible ψ intervals.

    Per branch, the maximal chains point–cell–point… of feasible cells and points:
    8 lists of (lo, hi) [rad], sorted; (ψ, ψ) for an isolated feasible point.
    """
    P = points.size
    out = []
    for b in range(at_points.shape[1]):
        fc = in_cells[:, b]
        closure = at_points[:, b].copy()
        closure[:-1] |= fc
        closure[1:] |= fc
        ivs, i = [], 0
        while i < P:
            if not closure[i]:
                i += 1
                continue
            j = i
            while j < P - 1 and fc[j]:
                j += 1
            ivs.append((float(points[i]), float(points[j])))
            i = j + 1
        out.append(ivs)
    return out
