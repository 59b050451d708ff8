"""VITE with velocity-damper collision rows: the rows, the QP with rows, the step proofs, the rollouts.

Truths, each independent of the code under test:

* the exact model resampled between the samples (``in_collision_batch`` on 10 points of every
  straight segment) and coal's clearance (``CollisionModel.clearance``) for "no contact";
* central differences of the proxy distances for the rows' Jacobians, and the damper's formula
  evaluated here on every proxy pair;
* an active-set enumeration written here (every subset of active constraints, its equality QP,
  the KKT signs) for the QP with rows;
* dense sampling along segments for the travel bound on the proxy distances.
"""

from __future__ import annotations

import itertools
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner as pl
from planner.collision import Scene, Shape
from planner.collision.model import CollisionModel
from planner.collision.scene import SceneObject
from planner.control import MultiReferential
from planner.control.damper import BRAKE_RATE, Damper, check_damper, displacements, pair_keys, sphere_weights
from planner.control.qp_rows import RowsQP
from planner.errors import InfeasibleProblem, InvalidInput

DATA = Path(__file__).parent / "data" / "mbm" / "panda"
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # the MBM requests' start
#: bookshelf_small scene 1: the goal configuration of its request 1 (in a shelf)
SHELF_GOAL = np.array([1.4890493, -0.1466711, -2.8849747, -2.1745568, 2.7099228, 2.3532096, 1.0619640])
#: a free configuration with the hand between the boards, proxy pairs within d_s = 1 cm (measured)
NEAR_SHELF = np.array([0.5989, -0.7286, -1.6749, -2.0649, -1.6299, 1.622, 0.785])


@cache
def _panda():
    return pl.robots.from_urdf(
        DATA / "panda.urdf", tip="panda_hand", srdf=DATA / "panda.srdf", spheres=DATA / "panda_spherized.urdf"
    )


@cache
def _shelf() -> CollisionModel:
    scene = Scene.from_moveit(DATA / "problems" / "bookshelf_small_panda" / "scene0001.yaml")
    return CollisionModel(_panda(), scene)


def _segments(Q: np.ndarray, points: int = 10) -> np.ndarray:
    """Every sample of Q (N, n) and ``points`` − 1 points inside each straight segment between them."""
    s = np.arange(points)[:, None, None] / points
    inner = Q[:-1][None] + s * np.diff(Q, axis=0)[None]
    return np.vstack([inner.reshape(-1, Q.shape[1]), Q[-1:]])


def _contacts(cm: CollisionModel, traj, points: int = 10) -> int:
    return int(np.count_nonzero(cm.in_collision_batch(_segments(traj.q, points))))


# -- options ----------------------------------------------------------------------------------------
def test_the_closed_form_and_row_less_solvers_refuse_collision_rows():
    arm, cm = _panda(), _shelf()
    with pytest.raises(InvalidInput, match="closed-form"):
        MultiReferential(arm, "hybrid-jla", collision=cm)
    with pytest.raises(InvalidInput, match="cannot take collision rows"):
        MultiReferential(arm, "hybrid-jla", projection="qp", solver="osqp", collision=cm)
    with pytest.raises(InvalidInput, match="apply with collision"):
        MultiReferential(arm, "hybrid-jla", projection="qp", xi=0.2)
    with pytest.raises(InvalidInput, match="CollisionModel"):
        MultiReferential(arm, "hybrid-jla", projection="qp", collision="shelf")
    with pytest.raises(InvalidInput, match="this controller's arm"):
        MultiReferential(arm.with_limits(), "hybrid-jla", projection="qp", collision=cm)
    for bad in ({"d_safe": 0.1, "d_influence": 0.05}, {"xi": -1.0}, {"xi": np.nan}, {"rows_per_pair": 0}):
        with pytest.raises(InvalidInput):
            MultiReferential(arm, "hybrid-jla", projection="qp", collision=cm, **bad)


def test_a_start_in_contact_is_refused():
    arm = _panda()
    hand = arm.position(READY)
    scene = Scene([SceneObject("block", (Shape.box(0.1, 0.1, 0.1, pose=_at(hand)),))])
    cm = CollisionModel(arm, scene)
    assert cm.in_collision(READY)
    ctrl = MultiReferential(arm, "hybrid-jla", projection="qp", collision=cm)
    with pytest.raises(InfeasibleProblem, match="q0 is in collision"):
        ctrl.reach(READY, hand + [0.0, 0.0, 0.1])


def _at(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _moving(cm) -> np.ndarray:
    """The proxy pairs whose distance can change (a joint moves one sphere relative to the other)."""
    return displacements(sphere_weights(cm.arm), np.ones(cm.arm.n)).ravel()[pair_keys(cm)] > 0


# -- the rows ---------------------------------------------------------------------------------------
def _damper_rhs(d, Jv, *, xi=0.3, d_i=0.08, d_s=0.01, dt=0.01):
    """The rows' right-hand side written out: min(0, (1 − λdt) J θ̇ + λdt · v*(d) dt).

    v*(d) = −ξ u/(1 − u|u|³), u = (d − d_s)/(d_i − d_s).
    """
    lam = min(1.0, BRAKE_RATE * dt)
    u = (d - d_s) / (d_i - d_s)
    return np.minimum(0.0, (1 - lam) * Jv - lam * xi * dt * u / (1 - u * np.abs(u) ** 3))


WIDE = np.full(7, 10.0)  # a box that implies no row


def test_rows_are_the_linearized_damper_of_the_near_pairs_and_keep_zero_feasible():
    """At a configuration near the shelf: every near proxy pair's damper row, J by central differences."""
    arm, cm = _panda(), _shelf()
    q = NEAR_SHELF
    assert not cm.in_collision(q)
    xi, d_i, d_s, per_pair = check_damper(0.3, 0.08, 0.01, 10_000)  # no per-pair cut: every near pair
    damper = Damper(cm, xi=xi, d_influence=d_i, d_safe=d_s, rows_per_pair=per_pair, dt=0.01)
    damper.start(q)
    A, b = damper.rows(q, np.zeros(arm.n), -WIDE, WIDE)
    d, J = cm.proxy_distances(q)
    moving = _moving(cm)
    near = np.flatnonzero((d < d_i) & moving)
    expected = _damper_rhs(d[near], 0.0)
    # rows the box implies (a J of zeros, or b → −∞ at d_i) are left out
    live = expected > -np.abs(J[near]) @ WIDE
    near, expected = near[live], expected[live]
    assert near.size >= 5 and b.size == near.size
    order = np.argsort(b)
    np.testing.assert_allclose(np.sort(b), np.sort(expected), rtol=1e-12, atol=1e-15)
    assert np.all(b <= 0.0)  # Δθ = 0 satisfies every row
    assert np.any(d[near] < d_s) and np.any(b == 0.0)  # the cap where the proxy is within d_s
    h = 1e-6
    fd = np.empty((near.size, arm.n))
    for j in range(arm.n):
        e = np.zeros(arm.n)
        e[j] = h
        fd[:, j] = (cm.proxy_distances(q + e)[0][near] - cm.proxy_distances(q - e)[0][near]) / (2 * h)
    rows_by_b = A[order]
    fd_by_b = fd[np.argsort(expected)]
    np.testing.assert_allclose(rows_by_b, fd_by_b, atol=1e-6)


def test_the_rows_bound_the_change_of_the_approach_speed_and_drop_what_the_box_implies():
    """With a last step θ̇: b = (1 − λdt) J θ̇ + λdt v*(d) dt (capped); rows the box implies are left out.

    A pair just inside d_i (v* → −∞ there) gets no binding row however fast it approaches.
    """
    arm, cm = _panda(), _shelf()
    q = NEAR_SHELF
    rng = np.random.default_rng(5)
    v = rng.normal(scale=0.01, size=arm.n)  # [rad per step]
    damper = Damper(cm, xi=0.3, d_influence=0.08, d_safe=0.01, rows_per_pair=10_000, dt=0.0025)  # λdt = 1/4
    damper.start(q)
    d, J = cm.proxy_distances(q)
    near = np.flatnonzero((d < 0.08) & _moving(cm))
    want = _damper_rhs(d[near], J[near] @ v, dt=0.0025)
    assert np.count_nonzero(want != _damper_rhs(d[near], 0.0, dt=0.0025)) > near.size // 2  # θ̇ counts
    _, b = damper.rows(q, v, -WIDE, WIDE)
    wide = want > -np.abs(J[near]) @ WIDE
    np.testing.assert_allclose(np.sort(b), np.sort(want[wide]), rtol=1e-10, atol=1e-15)
    box = np.full(arm.n, 0.004)
    floor = np.minimum(J[near] * -box, J[near] * box).sum(axis=1)
    A, b = damper.rows(q, v, -box, box)
    kept = want > floor
    assert 0 < kept.sum() < near.size
    np.testing.assert_allclose(np.sort(b), np.sort(want[kept]), rtol=1e-10, atol=1e-15)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=arm.n))) * box
    for row, rhs in zip(J[near][~kept], want[~kept], strict=True):  # the box implies the dropped rows
        assert (corners @ row).min() >= rhs - 1e-15
    edge = _damper_rhs(np.array([0.08 - 1e-9]), np.array([-0.01]))  # 1 m/s approach at d_i − 1 nm: no bound
    assert edge[0] < -1e2


def test_the_rows_keep_the_nearest_pairs_of_each_exact_pair():
    _arm, cm = _panda(), _shelf()
    q = NEAR_SHELF
    damper = Damper(cm, xi=0.3, d_influence=0.08, d_safe=0.01, rows_per_pair=2, dt=0.01)
    damper.start(q)
    A, b = damper.rows(q, np.zeros(7), -WIDE, WIDE)
    d, J = cm.proxy_distances(q)
    exact = np.array([p.pair for p in cm.proxy_pairs])
    moving = _moving(cm)
    rhs = np.full(d.size, -np.inf)
    rhs[d < 0.08] = _damper_rhs(d[d < 0.08], 0.0)
    live = (d < 0.08) & moving & (rhs > -np.abs(J) @ WIDE)  # rows the box does not imply
    want = []
    for e in np.unique(exact[live]):
        mine = np.flatnonzero((exact == e) & live)
        want += list(mine[np.argsort(d[mine])][:2])
    expected = rhs[want]
    np.testing.assert_allclose(np.sort(b), np.sort(expected), rtol=1e-12, atol=1e-15)


def test_the_travel_bound_holds_along_segments():
    """|d_p(θ + sΔθ) − d_p(θ)| ≤ D_p(s|Δθ|) for every proxy pair, on 100 seeded segments, densely."""
    arm, cm = _panda(), _shelf()
    R, key = sphere_weights(arm), pair_keys(cm)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(100):
        q = rng.uniform(arm.lower, arm.upper)
        dq = rng.normal(size=arm.n) * rng.uniform(0.01, 0.5)
        d0 = cm.proxy_distances(q)[0]
        for s in np.linspace(0.1, 1.0, 10):
            bound = displacements(R, s * np.abs(dq)).ravel()[key]
            change = np.abs(cm.proxy_distances(q + s * dq)[0] - d0)
            assert np.all(change[bound == 0] < 1e-12)
            worst = max(worst, float(np.max(change[bound > 0] / bound[bound > 0])))
    assert worst <= 1.0


def test_displacements_are_the_suffix_sums():
    R = np.random.default_rng(0).random((5, 4))
    size = np.array([0.1, 0.2, 0.3, 0.4])
    D = displacements(R, size)
    for k in range(5):
        np.testing.assert_allclose(D[:, k], (R[:, k:] * size[k:]).sum(axis=1))


# -- the QP with rows --------------------------------------------------------------------------------
def _enumerated(P, c, lb, ub, A, b):
    """The minimizer by enumeration of active sets (n ≤ 3): the one KKT point of the strictly convex QP."""
    n = c.size
    C = np.vstack([np.eye(n), -np.eye(n), A])  # C x ≥ r
    r = np.concatenate([lb, -ub, b])
    best = None
    for k in range(n + 1):
        for active in itertools.combinations(range(C.shape[0]), k):
            Ca = C[list(active)]
            K = np.block([[P, -Ca.T], [Ca, np.zeros((k, k))]])
            try:
                sol = np.linalg.solve(K, np.concatenate([-c, r[list(active)]]))
            except np.linalg.LinAlgError:
                continue
            x, mu = sol[:n], sol[n:]
            if np.all(C @ x >= r - 1e-9) and np.all(mu >= -1e-9):
                f = 0.5 * x @ P @ x + c @ x
                if best is None or f < best[1]:
                    best = (x, f)
    assert best is not None
    return best[0]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.integers(2, 3), st.integers(1, 4), st.sampled_from(["daqp", "quadprog"]))
def test_the_qp_with_rows_is_the_enumerated_minimizer(seed, n, R, solver):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    P = M @ M.T + 0.1 * np.eye(n)
    c = rng.normal(size=n)
    lb, ub = -rng.uniform(0.01, 1.0, n), rng.uniform(0.01, 1.0, n)
    A = rng.normal(size=(R, n))
    b = -rng.uniform(0.0, 0.5, R) * (rng.random(R) < 0.7)  # ≤ 0: x = 0 feasible, some rows through 0
    x = RowsQP(solver, n).solve(P, c, lb, ub, A, b)
    truth = _enumerated(P, c, lb, ub, A / np.linalg.norm(A, axis=1)[:, None], b / np.linalg.norm(A, axis=1))
    np.testing.assert_allclose(x, truth, atol=1e-7)
    assert np.all(A @ x >= b - 1e-9 * np.linalg.norm(A, axis=1)) and np.all((lb <= x) & (x <= ub))


# -- rollouts ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def shelf_reaches():
    """The reach into the shelf of bookshelf_small/1 without and with collision rows (cartesian)."""
    arm, cm = _panda(), _shelf()
    target = arm.position(SHELF_GOAL)
    out = {}
    for rows in (False, True):
        ctrl = MultiReferential(
            arm, "cartesian", projection="qp", go="smooth", collision=cm if rows else None
        )
        out[rows] = ctrl.reach(READY, target, steps=800)
    return out


def test_the_reach_without_rows_hits_the_shelf_and_with_rows_it_does_not(shelf_reaches):
    cm = _shelf()
    free, guarded = shelf_reaches[False], shelf_reaches[True]
    assert np.count_nonzero(cm.in_collision_batch(free.q)) > 10
    assert _contacts(cm, guarded) == 0
    assert guarded.info["converged"] and guarded.info["collision"]["active_steps"] > 0
    assert min(cm.clearance(q) for q in guarded.q[::5]) > 0.0


def test_the_proven_clearance_bound_is_below_the_sampled_clearance(shelf_reaches):
    cm, traj = _shelf(), shelf_reaches[True]
    bound = traj.info["collision"]["min_clearance_bound"]
    sampled = min(cm.clearance(q) for q in _segments(traj.q, 4))
    assert 0.0 < bound <= sampled


def test_rollouts_with_rows_stay_within_the_limits(shelf_reaches):
    arm, traj = _panda(), shelf_reaches[True]
    assert np.all(traj.q >= arm.lower) and np.all(traj.q <= arm.upper)
    assert np.all(np.abs(traj.qd) <= arm.v_max * (1 + 1e-9))
    assert traj.info["limit_hits"] == 0


def test_a_step_that_is_not_proven_is_halved_then_the_rollout_stops(monkeypatch):
    """Without rows (patched out) the QP drives the hand into the shelf: the proofs refuse it."""
    arm, cm = _panda(), _shelf()
    monkeypatch.setattr(Damper, "rows", lambda self, *args: (np.zeros((0, arm.n)), np.zeros(0)))
    ctrl = MultiReferential(arm, "cartesian", projection="qp", go="smooth", collision=cm)
    traj = ctrl.reach(READY, arm.position(SHELF_GOAL), steps=800)
    record = traj.info["collision"]
    assert traj.info["status"] == "stopped" and not traj.info["converged"]
    assert record["stopped"] and "proven free" in record["stop_reason"] and record["halvings"] >= 4
    assert record["exact_checks"] > 0
    assert _contacts(cm, traj) == 0


def test_a_perturbation_into_contact_stops_the_rollout():
    """A kick lands the hand in a block: the rollout stops at that sample and says why."""
    arm = _panda()
    kick = np.array([0.0, 0.4, 0.0, 0.4, 0.0, 0.0, 0.0])
    block = Shape.box(0.1, 0.1, 0.1, pose=_at(arm.position(READY + kick)))
    cm = CollisionModel(arm, Scene([SceneObject("block", (block,))]))
    ctrl = MultiReferential(arm, "hybrid-jla", projection="qp", collision=cm)
    traj = ctrl.reach(READY, arm.position(READY) + [0.1, 0.1, 0.0], steps=300, perturbations=[(5, kick)])
    assert traj.info["status"] == "stopped" and len(traj) == 6
    assert cm.in_collision(traj.q[-1]) and not np.any(cm.in_collision_batch(_segments(traj.q[:-1])))
    assert "perturbation at step 5" in traj.info["collision"]["stop_reason"]


def _cluttered(steps: int, seed: int):
    """Reaches in the shelf: a new random target every 250 steps, many of them behind boards."""
    arm, cm = _panda(), _shelf()
    rng = np.random.default_rng(seed)
    targets = []
    while len(targets) < steps // 250 + 1:
        q = rng.uniform(arm.lower, arm.upper)
        p = arm.position(q)
        if 0.0 < p[0] < 1.0 and -1.2 < p[1] < -0.4 and 0.15 < p[2] < 0.65:
            targets.append(p)
    ctrl = MultiReferential(arm, "hybrid-jla", projection="qp", go="smooth", collision=cm)
    switches = [(250 * k, targets[k]) for k in range(1, len(targets) - 1) if 250 * k < steps]
    return ctrl.reach(READY, targets[0], steps=steps, switches=switches, stop=False)


def test_1000_cluttered_steps_without_contact_or_limit_violation():
    arm, cm = _panda(), _shelf()
    traj = _cluttered(1000, seed=5)
    assert len(traj) == 1001 or traj.info["status"] == "stopped"
    assert _contacts(cm, traj) == 0
    assert np.all(traj.q >= arm.lower) and np.all(traj.q <= arm.upper)
    assert np.all(np.abs(traj.qd) <= arm.v_max * (1 + 1e-9))
    assert traj.info["collision"]["active_steps"] > 100


@pytest.mark.slow
def test_10000_cluttered_steps_without_contact_or_limit_violation():
    """The issue's must-show: 10,000 steps, the exact model at 10 points of every segment."""
    arm, cm = _panda(), _shelf()
    traj = _cluttered(10_000, seed=7)
    assert len(traj) == 10_001, traj.info["collision"]["stop_reason"]
    assert _contacts(cm, traj) == 0
    assert np.all(traj.q >= arm.lower) and np.all(traj.q <= arm.upper)
    assert np.all(np.abs(traj.qd) <= arm.v_max * (1 + 1e-9))
