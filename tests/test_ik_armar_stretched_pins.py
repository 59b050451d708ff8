"""ArmarIK next to the stretched elbow (θ4 = 1e-4 … 1e-3): the pinned failures of issue 18.

Each configuration q (θ3 or θ5 on or next to a limit, θ1 often on one) is within the limits,
so T = fk(q) is reachable and q is one of its solutions: ``nearest(T, q)`` must not raise and
must reproduce the pose within the accuracy 1e-9 + 2e-15 / sin²θ4 of q (the tolerance of
tests/test_ik_nearest_global.py), and q's θ1 must lie in its own branch's intervals. Both the
compiled and the NumPy path are checked.

θ2 = γ ± δ is known to ~ε / sin δ from the position, and θ3, θ5 (atan2 of numbers of size
sin θ4) divide that error by sin θ4: where δ is small but not at the fold they came out past
their widened tolerance (``Unreachable``) or farther from q than its accuracy. With θ2 on a
limit (``NEAREST``, failing on main) θ2 is now taken on it (``snapped_delta``) and θ3, θ5 are
exact. With θ2 inside its range (``OPEN``) every δ' of a band around the computed δ closes
the chain to rounding while θ3, θ5 turn across it: the band is searched for the member within
the limits nearest q (:func:`~planner.ik.armar.closed_form.fold_member`). For ``OWN_BRANCH`` a
steep θ5-limit end lay ~3e-12 past q's θ1 (a one-point interval next to the θ2 event's double
root, whose rounding bound was taken as 0): it is now √(2 |δc|), and the θ1 within it join the
breakpoints, so the interval reaches q's side.
"""

import math

import numpy as np
import pytest

import planner as pl

ARM = pl.robots.armar7()
LO, HI = np.asarray(ARM.lower, float), np.asarray(ARM.upper, float)
H = math.pi / 2
Q4 = math.pi / 4

# q's θ1 in its own branch's intervals (θ2 1e-12 inside its limit, θ3 1e-8 inside, θ5 on its limit)
OWN_BRANCH = [0.0, -H + 1e-12, H - 1e-8, 1e-4, 0.0, -Q4, 0.0]
# nearest(fk(q), q) is q: θ1 on its upper or lower limit, θ2, θ5, θ6, θ7 on their lower limits
NEAREST = {
    "unreachable": [H, -H, LO[2] + 0.72265625 * (HI[2] - LO[2]), 1e-3, 0.0, -Q4, -Q4],
    "far": [-H, -H, LO[2] + 0.734375 * (HI[2] - LO[2]), 1e-3, 0.0, -Q4, -Q4],
    "arm6": [H, -H, 0.0218166, 1e-3, 0.0, -Q4, -Q4],
}
# θ2 inside its range (so not taken on a limit): θ3, θ5 ε / (sin δ sin θ4) off at the computed δ
OPEN = {
    "solver_error": [-H, 0.0, LO[2], 5e-4, 0.0, -Q4, -Q4],
    "unreachable_theta2_inside": [H, 0.0, LO[2] + 0.71993885 * (HI[2] - LO[2]), 5e-4, 0.0, -Q4, -Q4],
    "far_theta2_inside": [-H, 0.0, LO[2] + 0.734375 * (HI[2] - LO[2]), 1e-3, 0.0, -Q4, -Q4],
}


@pytest.fixture(scope="module", params=[True, False], ids=["compiled", "numpy"])
def solver(request):
    return pl.ik.ArmarIK(ARM, compiled=request.param)


def accuracy(q) -> float:
    """Return 1e-9 + 2e-15 / sin²θ4 [rad]: the closed form's accuracy next to the stretched elbow."""
    return 1e-9 + 2e-15 / math.sin(q[3]) ** 2


def test_own_branch_holds_q(solver):
    q = np.array(OWN_BRANCH)
    assert np.all(q >= LO) and np.all(q <= HI)
    T = ARM.fk(q)
    Q, ok = solver.solve_batch(T[None], [q[0]])
    own = [s for s in (0, 1) if ok[0, s] and np.abs(Q[0, s] - q).max() <= 2.6e-6]
    assert own, Q[0].tolist()
    ivs = [iv for s in own for iv in solver.intervals(T, branch=1 - 2 * s)]
    assert any(lo - 1e-12 <= q[0] <= hi + 1e-12 for lo, hi in ivs), ivs


def nearest_is_q(solver, q) -> None:
    assert np.all(q >= LO) and np.all(q <= HI)
    T = ARM.fk(q)
    s = solver.nearest(T, q)
    F = ARM.fk(s)
    assert np.abs(F[:3, 3] - T[:3, 3]).max() < 1e-9 and np.abs(F[:3, :3] - T[:3, :3]).max() < 1e-9
    assert np.linalg.norm(s - q) <= accuracy(q), (s - q).tolist()


@pytest.mark.parametrize("name", sorted(NEAREST))
def test_nearest_is_q(solver, name):
    nearest_is_q(solver, np.array(NEAREST[name]))


@pytest.mark.parametrize("name", sorted(OPEN))
def test_nearest_is_q_open(solver, name):
    nearest_is_q(solver, np.array(OPEN[name]))
