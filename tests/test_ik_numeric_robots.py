"""solve_numeric on real arms (Panda, UR5, Unitree Z1): every reachable pose is solved within the limits.

Also near singularities; Unreachable only for targets proved out of reach, NotConverged (a different
error) when the search merely stops.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_READY
from scipy.optimize import minimize

import planner as pl
from planner.ik import numeric

#: The Panda configuration of issue 10 whose pose was called out of reach.
ISSUE_Q = np.array(
    [
        -0.9335112361884268,
        1.638119776613156,
        -2.3925118870612727,
        -0.44926189704541253,
        -0.03336243711250386,
        1.4704966155347163,
        -0.09601456079153436,
    ]
)


def _assert_solves(arm, target, q0, **options):
    q = pl.ik.solve_numeric(arm, target, q0, **options)
    assert arm.within_limits(q)
    reached = arm.fk(q) if np.shape(target) == (4, 4) else arm.position(q)
    assert np.max(np.abs(reached - target)) < 1e-9
    return q


def _sigma_min(arm, q):
    return np.linalg.svd(arm.jacobian(q), compute_uv=False)[-1]


@pytest.mark.parametrize("name, count", [("panda", 150), ("ur5", 150), ("z1", 150)])
def test_random_poses_are_solved(name, count, request):
    arm = request.getfixturevalue(name)
    rng = np.random.default_rng(31)
    for i in range(count):
        q_true = rng.uniform(arm.lower, arm.upper)
        target = arm.fk(q_true) if i % 3 else arm.position(q_true)
        _assert_solves(arm, target, rng.uniform(arm.lower, arm.upper))


def test_issue_pose_is_solved(panda):
    assert panda.within_limits(ISSUE_Q)
    assert _sigma_min(panda, ISSUE_Q) < 3e-3  # near a singularity
    T = panda.fk(ISSUE_Q)
    for q0 in (PANDA_READY, np.zeros(7), 0.5 * (panda.lower + panda.upper)):
        _assert_solves(panda, T, q0)


def _near_singular(arm, rng, count, *, offset):
    """Configurations at distance ``offset`` (rad, random direction) from local minima of σ_min(J).

    The minima are inside the limits (0.1 rad margin), found by L-BFGS-B from random starts.
    """
    lo, hi = arm.lower + 0.1, arm.upper - 0.1
    out = []
    for _ in range(count):
        res = minimize(
            lambda q: _sigma_min(arm, q),
            rng.uniform(lo, hi),
            method="L-BFGS-B",
            bounds=list(zip(lo, hi, strict=True)),
            options={"maxiter": 60},
        )
        step = rng.normal(size=arm.n)
        out.append(np.clip(res.x + offset * step / np.linalg.norm(step), arm.lower, arm.upper))
    return np.array(out)


@pytest.mark.parametrize("name", ["panda", "ur5", "z1"])
def test_near_singular_poses_are_solved(name, request):
    arm = request.getfixturevalue(name)
    rng = np.random.default_rng(32)
    Q = _near_singular(arm, rng, 12, offset=1e-3)
    sigmas = np.array([_sigma_min(arm, q) for q in Q])
    assert np.median(sigmas) < 2e-3  # the family is near singular indeed
    for q_true in Q:
        _assert_solves(arm, arm.fk(q_true), rng.uniform(arm.lower, arm.upper))


@pytest.mark.parametrize("joint, value", [(4, 0.0), (2, 0.0)], ids=["wrist-aligned", "stretched-elbow"])
def test_ur5_exactly_singular_poses_are_solved(ur5, joint, value):
    """UR5 with q5 = 0 (axes 4 and 6 parallel) or q3 = 0 (elbow stretched): rank-deficient J."""
    rng = np.random.default_rng(33)
    for _ in range(15):
        q_true = rng.uniform(ur5.lower, ur5.upper)
        q_true[joint] = value
        assert _sigma_min(ur5, q_true) < 1e-12
        _assert_solves(ur5, ur5.fk(q_true), rng.uniform(ur5.lower, ur5.upper))


def _chain_length(arm):
    """Σ of the distances between consecutive joint origins and from the last to the hand.

    Read from Pinocchio's world placements at a random configuration (they do not depend on q): an
    upper bound on ‖p(q) − o₁‖, computed without planner's kinematics.
    """
    q = np.random.default_rng(34).uniform(arm.lower, arm.upper)
    data = arm.model.createData()
    pin.framesForwardKinematics(arm.model, data, q)
    points = [data.oMi[j].translation for j in range(1, arm.model.njoints)]
    points.append(data.oMf[arm.model.getFrameId(arm.tip)].translation)
    return points[0], sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:], strict=True))


@pytest.mark.parametrize("name", ["panda", "ur5", "z1"])
def test_unreachable_only_when_proved(name, request):
    arm = request.getfixturevalue(name)
    origin, length = _chain_length(arm)
    rng = np.random.default_rng(35)
    # the bound holds: no sampled configuration comes farther
    P = arm.fk_batch(rng.uniform(arm.lower, arm.upper, (20000, arm.n)))[:, :3, 3]
    assert np.linalg.norm(P - origin, axis=1).max() <= length + 1e-12
    direction = rng.normal(size=3)
    far = origin + 2.0 * length * direction / np.linalg.norm(direction)
    q0 = rng.uniform(arm.lower, arm.upper)
    with pytest.raises(pl.Unreachable, match="out of reach.*sum of the link lengths"):
        pl.ik.solve_numeric(arm, far, q0)
    T = arm.fk(q0)
    T[:3, 3] = far
    with pytest.raises(pl.Unreachable, match="out of reach"):
        pl.ik.solve_numeric(arm, T, q0)
    # a reachable pose the search is too short for: NotConverged, never Unreachable
    target = arm.fk(rng.uniform(arm.lower, arm.upper))
    with pytest.raises(pl.errors.NotConverged, match="not proved unreachable") as info:
        pl.ik.solve_numeric(arm, target, q0, max_iter=1, restarts=0, closed_form=False)  # the numeric search
    assert not isinstance(info.value, pl.Unreachable)
    assert isinstance(info.value, pl.errors.SolverError)


def test_branch_and_bound_never_excludes_a_reachable_target():
    """Soundness of the certificate behind the "within the limits" Unreachable.

    On reachable targets of the HOAP-2 arm it runs out of budget instead of excluding them.
    """
    arm = pl.robots.hoap2()
    rng = np.random.default_rng(36)
    for i in range(4):
        q = rng.uniform(arm.lower, arm.upper)
        target = arm.fk(q) if i % 2 else arm.position(q)
        prob = numeric._Problem(arm, target)
        assert not numeric._certified_unreachable(prob, budget=20000)
    # and it does exclude a position 1.2× the chain length from the first joint
    origin, length = _chain_length(arm)
    beyond = origin + 1.2 * length * np.array([0.6, 0.0, -0.8])
    prob = numeric._Problem(arm, beyond)
    assert numeric._certified_unreachable(prob)


def test_certify_false_skips_the_proof():
    """certify=False: NotConverged where certify=True proves unreachability; a non-bool is refused.

    HOAP-2 with every range narrowed to ±0.1 rad and a target reached only with joint 1 at 1.5:
    within the chain's length, excluded by the branch-and-bound over the narrow box.
    """
    arm = pl.robots.hoap2()
    narrow = arm.with_limits(lower=np.full(arm.n, -0.1), upper=np.full(arm.n, 0.1))
    q = np.zeros(arm.n)
    q[0] = 1.5
    target = arm.position(q)
    with pytest.raises(pl.Unreachable, match="branch-and-bound"):
        pl.ik.solve_numeric(narrow, target, np.zeros(arm.n))
    with pytest.raises(pl.errors.NotConverged, match="not proved unreachable") as info:
        pl.ik.solve_numeric(narrow, target, np.zeros(arm.n), certify=False)
    assert not isinstance(info.value, pl.Unreachable)
    with pytest.raises(pl.errors.InvalidInput, match="certify"):
        pl.ik.solve_numeric(narrow, target, np.zeros(arm.n), certify="no")
