"""solve_numeric: any arm, position or pose targets, limits, nearest to q0 (eq. 5 of Hersch & Billard)."""

import numpy as np
import pytest

import planner as pl


def _kkt_residual(arm, q, q0, *, pose):
    """‖P_N (q − q0)‖ over the joints off their limits: ~0 at a KKT point.

    At a KKT point of min ½‖q − q0‖² s.t. K(q) = target the free part of q − q0 lies in the row
    space of J.
    """
    J = arm.jacobian(q)
    J = J if pose else J[:3]
    free = (q > arm.lower + 1e-9) & (q < arm.upper - 1e-9)
    # bound multipliers take the rest: only free joints must satisfy (q − q0)_F = J_Fᵀ λ
    g = (q - q0)[free]
    JF = J[:, free]
    lam, *_ = np.linalg.lstsq(JF.T, g, rcond=None)
    return np.linalg.norm(g - JF.T @ lam)


@pytest.mark.parametrize("name", ["hoap2", "armar7"])
def test_round_trip_and_nearest(name):
    arm = getattr(pl.robots, name)()
    rng = np.random.default_rng(20)
    for i in range(40):
        q_true = rng.uniform(arm.lower, arm.upper)
        pose = i % 2 == 1
        target = arm.fk(q_true) if pose else arm.position(q_true)
        q0 = np.clip(q_true + rng.normal(scale=0.2, size=arm.n), arm.lower, arm.upper)
        q = pl.ik.solve_numeric(arm, target, q0, closed_form=False)
        assert arm.within_limits(q)
        if pose:
            assert np.max(np.abs(arm.fk(q) - target)) < 1e-9
        else:
            assert np.linalg.norm(arm.position(q) - target) < 1e-10
        # q_true is a solution: the nearest one can only be nearer
        assert np.linalg.norm(q - q0) <= np.linalg.norm(q_true - q0) + 1e-9
        if not (pose and arm.n < 6):  # redundant: stationarity of eq. 5
            assert _kkt_residual(arm, q, q0, pose=pose) < 1e-6


def test_matches_closed_form_nearest_on_armar_poses():
    arm = pl.robots.armar7()
    ik = pl.ik.ArmarIK(arm)
    rng = np.random.default_rng(21)
    for _ in range(20):
        q_true = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q_true)
        q0 = np.clip(q_true + rng.normal(scale=0.1, size=7), arm.lower, arm.upper)
        exact = ik.nearest(T, q0)
        q = pl.ik.solve_numeric(arm, T, q0, closed_form=False)
        # the closed form is the global minimum: the numeric one is never nearer
        assert np.linalg.norm(q - q0) >= np.linalg.norm(exact - q0) - 1e-9
        # and from a nearby q0 it finds that same minimum
        assert np.linalg.norm(q - q0) <= np.linalg.norm(exact - q0) + 1e-6
        # the default uses the closed form for ARMAR poses
        np.testing.assert_allclose(pl.ik.solve_numeric(arm, T, q0), exact, atol=1e-12)


def test_urdf_like_arm_position():
    arm = pl.robots.hoap2(l_u=0.12, l_f=0.15)
    rng = np.random.default_rng(22)
    q_true = rng.uniform(arm.lower, arm.upper)
    q = pl.ik.solve_numeric(arm, arm.position(q_true), np.zeros(4))
    assert np.linalg.norm(arm.position(q) - arm.position(q_true)) < 1e-10
    assert arm.within_limits(q)


def test_unreachable_and_errors():
    arm = pl.robots.hoap2()
    with pytest.raises(pl.Unreachable, match="out of reach"):
        pl.ik.solve_numeric(arm, [1.0, 0.0, 0.0], np.zeros(4), restarts=3)
    # a hand position across the torso: only reachable with the abduction SAA below −5°
    free = pl.robots.hoap2(lower_deg=(-179,) * 4, upper_deg=(179,) * 4)
    target = free.position([0.0, -1.2, 0.0, 0.5])
    # independent certificate: on a 30⁴ grid of the limits every node is ≥ d from the target, and
    # ‖∂p/∂q_j‖ ≤ l_u + l_f (shoulder joints), ≤ l_f (elbow), so no in-limit q comes nearer than
    # d − Σ_j L_j h_j / 2 > 0
    grid = [np.linspace(arm.lower[j], arm.upper[j], 30) for j in range(4)]
    G = np.stack(np.meshgrid(*grid, indexing="ij"), -1).reshape(-1, 4)
    d = min(
        np.linalg.norm(arm.fk_batch(G[i : i + 100000])[:, :3, 3] - target, axis=1).min()
        for i in range(0, len(G), 100000)
    )
    h = (arm.upper - arm.lower) / 29
    assert d - (0.23 * (h[0] + h[1] + h[2]) + 0.13 * h[3]) / 2 > 0
    with pytest.raises(pl.Unreachable, match="SAA.*reachable only outside the joint limits"):
        pl.ik.solve_numeric(arm, target, np.zeros(4))
    with pytest.raises(pl.InvalidInput, match="target"):
        pl.ik.solve_numeric(arm, [1.0, 0.0], np.zeros(4))
    with pytest.raises(pl.InvalidInput, match="target"):
        pl.ik.solve_numeric(arm, "here", np.zeros(4))
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(pl.InvalidInput, match="rigid"):
        pl.ik.solve_numeric(arm, T, np.zeros(4))
    with pytest.raises(pl.InvalidInput, match="q0"):
        pl.ik.solve_numeric(arm, [0.0, 0.0, -0.2], np.zeros(3))
    with pytest.raises(pl.InvalidInput, match="tol"):
        pl.ik.solve_numeric(arm, [0.0, 0.0, -0.2], np.zeros(4), tol=0.0)
    with pytest.raises(pl.InvalidInput, match="max_iter"):
        pl.ik.solve_numeric(arm, [0.0, 0.0, -0.2], np.zeros(4), max_iter=0)
    with pytest.raises(pl.InvalidInput, match="finite"):
        pl.ik.solve_numeric(arm, [np.nan, 0.0, -0.2], np.zeros(4))


# -- the box-constrained LM step, the projected iteration, the nearest option, C = Python --

from planner.ik import numeric_lm  # noqa: E402


def _box_kkt(J, e, lam, lb, ub, dq):
    """Largest violation of the KKT conditions of min ½‖J δ − e‖² + ½λ‖δ‖² on lb ≤ δ ≤ ub.

    Feasibility, g_i = 0 off the bounds, g_i ≥ 0 at a lower bound, g_i ≤ 0 at an upper one.
    """
    g = J.T @ (J @ dq - e) + lam * dq
    at_lo, at_hi = np.isclose(dq, lb, atol=1e-12), np.isclose(dq, ub, atol=1e-12)
    free = ~(at_lo | at_hi)
    return max(
        float(np.max(lb - dq, initial=0.0)),
        float(np.max(dq - ub, initial=0.0)),
        float(np.max(np.abs(g[free]), initial=0.0)),
        float(np.max(-g[at_lo], initial=0.0)),
        float(np.max(g[at_hi], initial=0.0)),
    )


def test_box_step_is_the_bound_constrained_minimizer():
    rng = np.random.default_rng(40)
    lib = numeric_lm.compiled()
    for _ in range(300):
        m, n = rng.choice([3, 6]), int(rng.integers(3, 9))
        J = rng.normal(size=(m, n))
        e = rng.normal(size=m)
        lam = 10.0 ** rng.uniform(-8, 0)
        lb, ub = -rng.uniform(0.0, 0.5, n), rng.uniform(0.0, 0.5, n)
        dq = numeric_lm.box_lm_step(J, e, lam, lb, ub)
        scale = 1.0 + np.abs(J.T @ e).max()
        assert _box_kkt(J, e, lam, lb, ub, dq) < 1e-9 * scale
        # no feasible point of a random sample does better (the objective is convex)
        others = rng.uniform(lb, ub, (200, n))
        values = 0.5 * np.sum((others @ J.T - e) ** 2, axis=1) + 0.5 * lam * np.sum(others**2, axis=1)
        assert 0.5 * np.sum((J @ dq - e) ** 2) + 0.5 * lam * dq @ dq <= values.min() + 1e-12
        if lib is not None:
            np.testing.assert_allclose(
                numeric_lm.box_lm_step_compiled(lib, J, e, lam, lb, ub), dq, atol=1e-10
            )


def test_projected_iteration_stays_within_limits(panda):
    """Every iterate of the bounded reach is within the limits.

    They are recorded through the Python path's error evaluation.
    """
    chain = numeric_lm.Chain(panda)
    seen = []
    evaluate = chain.error_jacobian

    def recording(q, p, R):
        seen.append(np.array(q))
        return evaluate(q, p, R)

    chain.error_jacobian = recording
    rng = np.random.default_rng(41)
    for _ in range(10):
        T = panda.fk(rng.uniform(panda.lower, panda.upper))
        numeric_lm.reach(
            chain,
            rng.uniform(panda.lower, panda.upper),
            T[:3, 3],
            T[:3, :3],
            panda.lower,
            panda.upper,
            tol=1e-10,
            patience=20,
        )
    Q = np.array(seen)
    assert len(Q) > 50
    assert np.all(Q >= panda.lower) and np.all(Q <= panda.upper)
    assert np.any(np.isclose(Q, panda.lower) | np.isclose(Q, panda.upper))  # the bounds were active


@pytest.mark.parametrize("name", ["hoap2", "armar7"])
def test_nearest_option(name):
    """nearest=True is at least as near q0 as nearest=False from the same seed.

    Both reach the target within the limits.
    """
    arm = getattr(pl.robots, name)()
    rng = np.random.default_rng(42)
    closer = 0
    for i in range(20):
        q_true = rng.uniform(arm.lower, arm.upper)
        target = arm.position(q_true) if i % 2 else arm.fk(q_true)
        q0 = rng.uniform(arm.lower, arm.upper)
        q_any = pl.ik.solve_numeric(arm, target, q0, nearest=False, closed_form=False, seed=i)
        q_near = pl.ik.solve_numeric(arm, target, q0, nearest=True, closed_form=False, seed=i)
        for q in (q_any, q_near):
            assert arm.within_limits(q)
            reached = arm.fk(q) if np.shape(target) == (4, 4) else arm.position(q)
            assert np.max(np.abs(reached - target)) < 1e-9
        # the descent first restores the solution to ‖e‖ ~ 1e-14, which may move it by
        # ~‖e‖/σ_min(J) (up to 1e-10 / σ_min): nearer up to that, and then only nearer
        assert np.linalg.norm(q_near - q0) <= np.linalg.norm(q_any - q0) + 1e-8
        closer += np.linalg.norm(q_near - q0) < np.linalg.norm(q_any - q0) - 1e-6
    assert closer >= 5  # the option does something


@pytest.mark.skipif(numeric_lm.compiled() is None, reason="no C compiler")
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_compiled_matches_python(name, request):
    """The C kernels and the NumPy reference: the same error and Jacobian (against Pinocchio).

    The same reach and nearest results from the same starts.
    """
    arm = request.getfixturevalue(name)
    chain = numeric_lm.chain_of(arm)
    lib = numeric_lm.compiled()
    rng = np.random.default_rng(43)
    same = 0
    for i in range(20):
        T = arm.fk(rng.uniform(arm.lower, arm.upper))
        target = T if i % 2 else T[:3, 3].copy()
        fast, ref = numeric_lm.Search(chain, target, lib), numeric_lm.Search(chain, target, None)
        q = rng.uniform(arm.lower, arm.upper)
        for a, b in zip(fast.error_jacobian(q), ref.error_jacobian(q), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)
        qa, ea = fast.reach(q, tol=1e-10, patience=20)
        qb, eb = ref.reach(q, tol=1e-10, patience=20)
        if abs(ea - eb) < 1e-9 and np.abs(qa - qb).max() < 1e-7:
            same += 1
            if ea <= 1e-10:
                q0 = rng.uniform(arm.lower, arm.upper)
                na = fast.nearest(qa, q0, tol=1e-10, max_iter=200)
                nb = ref.nearest(qb, q0, tol=1e-10, max_iter=200)
                assert abs(np.linalg.norm(na - q0) - np.linalg.norm(nb - q0)) < 1e-6
    assert same >= 18  # rounding may send a rare iteration elsewhere, not a pattern


def _unconstrained(J, e, lam):
    """Argmin ½‖J δ − e‖² + ½λ‖δ‖², from the normal equations (independent of the solver's QR)."""
    return np.linalg.solve(J.T @ J + lam * np.eye(J.shape[1]), J.T @ e)


def test_box_step_releases_what_the_clipped_start_holds_wrongly():
    """The box step starts from the unconstrained minimizer clipped into the box.

    Where that clipped set is not the optimal active set (a clipped variable ends inside the
    box, or one inside ends on a bound), the result still satisfies the box problem's KKT
    conditions; the family below has such cases, so the release path is exercised.
    """
    rng = np.random.default_rng(44)
    lib = numeric_lm.compiled()
    changed = 0
    for _ in range(400):
        m, n = rng.choice([3, 6]), int(rng.integers(4, 8))
        J = rng.normal(size=(m, n)) @ np.diag(10.0 ** rng.uniform(-1, 1, n))  # uneven columns
        e = rng.normal(size=m)
        lam = 10.0 ** rng.uniform(-6, -1)
        lb, ub = -rng.uniform(0.01, 0.3, n), rng.uniform(0.01, 0.3, n)
        x = _unconstrained(J, e, lam)
        clipped = (x < lb) | (x > ub)
        dq = numeric_lm.box_lm_step(J, e, lam, lb, ub)
        scale = 1.0 + np.abs(J.T @ e).max()
        assert _box_kkt(J, e, lam, lb, ub, dq) < 1e-9 * scale
        active = np.isclose(dq, lb, atol=1e-12) | np.isclose(dq, ub, atol=1e-12)
        changed += bool(np.any(active != clipped))
        if lib is not None:
            np.testing.assert_allclose(
                numeric_lm.box_lm_step_compiled(lib, J, e, lam, lb, ub), dq, atol=1e-10
            )
    assert changed >= 20


def test_restart_blocks_are_the_seeds_draws_in_order(panda):
    """The restart table is default_rng(seed).uniform(lower, upper) drawn once per restart, in order.

    Across block boundaries, for a cached first block, and for a seed that is not an int.
    """
    chain = numeric_lm.Chain(panda)
    for seed, restarts in (
        (3, 5),
        (3, 5),
        (7, numeric_lm.RESTART_BLOCK),
        (9, 2 * numeric_lm.RESTART_BLOCK + 17),
    ):
        for _ in range(2):  # the second time from the cached first block
            rows = np.concatenate(list(numeric_lm.restart_blocks(chain, seed, restarts)))
            rng = np.random.default_rng(seed)
            expected = np.array([rng.uniform(panda.lower, panda.upper) for _ in range(restarts)])
            assert np.array_equal(rows, expected)
    seq = np.random.SeedSequence(5)
    rows = np.concatenate(list(numeric_lm.restart_blocks(chain, seq, 4)))
    assert np.array_equal(
        rows, np.random.default_rng(np.random.SeedSequence(5)).uniform(panda.lower, panda.upper, (4, 7))
    )
    assert list(numeric_lm.restart_blocks(chain, 0, 0)) == []


@pytest.mark.skipif(numeric_lm.compiled() is None, reason="no C compiler")
def test_compiled_search_matches_the_python_starts(panda):
    """The C loop over the starts (nlm_search) and numeric._search find the same solutions.

    Targets whose search from q0 fails are included (the restarts then run), position and
    pose targets; the Python loop runs the NumPy reference on the same starts.
    """
    from planner.ik import numeric

    chain = numeric_lm.chain_of(panda)
    lib = numeric_lm.compiled()
    rng = np.random.default_rng(45)
    same = restarted = 0
    for i in range(24):
        T = panda.fk(rng.uniform(panda.lower, panda.upper))
        target = T if i % 2 else T[:3, 3].copy()
        q0 = rng.uniform(panda.lower, panda.upper)
        fast = numeric_lm.Search(chain, target, lib)
        qa, ea, _ = fast.starts(q0, numeric_lm.restart_blocks(chain, i, 50), tol=1e-10, patience=20)
        draws = np.random.default_rng(i)
        ref = numeric_lm.Search(chain, target, None)
        qb, eb, _ = numeric._search(ref, panda, q0, lambda d=draws: d, tol=1e-10, patience=20, restarts=50)
        assert ea <= 1e-10 and eb <= 1e-10
        for q in (qa, qb):
            assert panda.within_limits(q)
        restarted += numeric_lm.Search(chain, target, lib).starts(q0, [], tol=1e-10, patience=20)[1] > 1e-10
        same += np.abs(qa - qb).max() < 1e-7
    assert restarted >= 3
    assert same >= 21  # rounding may send a rare iteration elsewhere, not a pattern


@pytest.mark.parametrize("compiled", [True, False], ids=["C", "Python"])
def test_nearest_phase_ends_at_a_kkt_point_on_the_panda(panda, compiled, monkeypatch):
    """Seeds far from the solutions (uniform in the limits): the descent ends at a KKT point of eq. 5.

    The KKT residual is computed here from Pinocchio's Jacobian, and the answer is never farther
    from q0 than the first solution found (nearest=False, same seed).
    """
    if compiled and numeric_lm.compiled() is None:
        pytest.skip("no C compiler")
    if not compiled:
        monkeypatch.setattr(numeric_lm, "compiled", lambda: None)
    rng = np.random.default_rng(46)
    moved = 0
    for i in range(16 if compiled else 6):
        T = panda.fk(rng.uniform(panda.lower, panda.upper))
        pose = i % 2 == 0
        target = T if pose else T[:3, 3].copy()
        q0 = rng.uniform(panda.lower, panda.upper)
        q_any = pl.ik.solve_numeric(panda, target, q0, nearest=False, closed_form=False, seed=i)
        q = pl.ik.solve_numeric(panda, target, q0, closed_form=False, seed=i)
        assert panda.within_limits(q)
        reached = panda.fk(q) if pose else panda.position(q)
        assert np.max(np.abs(reached - target)) < 1e-9
        assert np.linalg.norm(q - q0) <= np.linalg.norm(q_any - q0) + 1e-8
        assert _kkt_residual(panda, q, q0, pose=pose) < 1e-6
        moved += np.linalg.norm(q - q0) < np.linalg.norm(q_any - q0) - 1e-3
    assert moved >= 3
