"""The compiled loops of the collision rows (planner/control/damper_kernel.c) against truths written here.

* the travel scan's candidates against the brute-force rule a_p = acc1[key_p] ≥ due_p over every
  pair, over many steps and commits (the kernel skips whole key groups: this checks it never
  skips a due pair), with ties and pairs that never move;
* the rows' per-exact-pair selection against a sort written here (ties included);
* the QP's unit rows and KKT check against the NumPy check, on answers broken on purpose;
* a rollout in the shelf with the compiled loops and with the NumPy loops: the same proofs,
  rows and evaluations.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.control import damper, qp_rows
from planner.control.row_loops import RowLoops, library
from tests.test_control_collision import _cluttered, _enumerated, _shelf

LIB = library()
needs_kernel = pytest.mark.skipif(LIB is None, reason="no C compiler: the NumPy loops are the only ones")


def _loops(rng, S=6, n=4, P=60, per_pair=2, margin=0.0):
    """Random loops: S spheres, P pairs over the S·(n + 1) keys, exact pairs in runs."""
    R = rng.uniform(0.0, 1.0, (S, n)) * (rng.random((S, n)) < 0.8)
    key = rng.integers(0, S * (n + 1), P)
    exact_of = np.sort(rng.integers(0, 8, P))
    acc, due = np.zeros(S * (n + 1)), rng.uniform(0.0, 0.05, P)
    due[rng.random(P) < 0.1] = np.inf  # pairs that never move
    rule = (0.08, 0.01, 1.0 / 0.07, 0.003, 0.0, per_pair)
    return RowLoops(R, key, exact_of, acc, due, LIB, rule=rule, margin=margin)


@needs_kernel
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1))
def test_the_scan_finds_every_due_pair_over_steps_and_commits(seed):
    rng = np.random.default_rng(seed)
    loops = _loops(rng)
    n = loops.n
    theta = rng.uniform(-1.0, 1.0, n)
    for _ in range(30):
        step = rng.normal(scale=0.01, size=n) * (rng.random(n) < 0.7)
        m = loops.scan(theta, step)
        D = np.zeros((loops.S, n + 1))
        for k in range(n):
            D[:, k] = (loops.R[:, k:] * np.abs(step[k:])).sum(axis=1)
        np.testing.assert_allclose(loops.D, D.ravel(), rtol=1e-14, atol=1e-300)
        acc1 = loops.acc + loops.D  # the kernel's D (an ulp apart from the sum here) for exact ties
        truth = np.flatnonzero(acc1[loops.key] >= loops.due)
        np.testing.assert_array_equal(loops.cand[:m], truth)
        np.testing.assert_array_equal(loops.a1[:m], acc1[loops.key[truth]])
        np.testing.assert_array_equal(loops.U[:m], loops.D[loops.key[truth]])
        np.testing.assert_array_equal(loops.q1, theta + step)
        d1 = rng.uniform(0.0, 0.1, m)
        if rng.random() < 0.2:  # a tie on purpose: the next scan's bound lands exactly on due
            d1[:] = loops.rule[0]
        loops.commit(d1, np.zeros((m, n), order="F"))
        np.testing.assert_array_equal(loops.due[truth], acc1[loops.key[truth]] + d1 - loops.rule[0])
        np.testing.assert_array_equal(loops.acc, acc1)
        theta = theta + step


@needs_kernel
def test_the_segment_bound_and_its_commit_match_the_rule():
    """The bound max((ℓ⁰ + d¹ − U)/2, max(ℓ⁰, d¹) − U), ℓ⁰ = due + d_i + U − a1; taken iff > margin."""
    rng = np.random.default_rng(4)
    for margin in (0.0, 0.02, 1.0):
        loops = _loops(rng, margin=margin)
        m = loops.scan(np.zeros(loops.n), rng.normal(scale=0.05, size=loops.n))
        cand, a1, U = loops.cand[:m].copy(), loops.a1[:m].copy(), loops.U[:m].copy()
        due0 = loops.due.copy()
        d1 = rng.uniform(-0.01, 0.1, m)
        least, nearest, taken = loops.segment(d1, np.zeros((m, loops.n), order="F"))
        lo = due0[cand] + 0.08 + U - a1
        seg = np.maximum(0.5 * (lo + d1 - U), np.maximum(lo, d1) - U)
        np.testing.assert_allclose(loops.seg[:m], seg, rtol=1e-15, atol=1e-18)
        assert least == pytest.approx(seg.min(), abs=1e-18) and nearest == d1.min()
        assert taken == (seg.min() > margin)
        changed = not np.array_equal(loops.due, due0)
        assert changed == taken  # the kernel commits only a proven step


def _nearest_per_group(d, exact, live, per_pair):
    """The live rows kept: of each exact pair, its per_pair smallest d (ties: the first), in order."""
    kept = []
    for e in np.unique(exact[live]):
        mine = [i for i in np.flatnonzero(live) if exact[i] == e]
        kept += sorted(mine, key=lambda i: (d[i], i))[:per_pair]
    return np.array(sorted(kept), dtype=int)


@needs_kernel
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.integers(1, 4))
def test_the_rows_keep_the_nearest_of_each_exact_pair_with_ties(seed, per_pair):
    rng = np.random.default_rng(seed)
    loops = _loops(rng, per_pair=per_pair)
    m = 40
    idx = np.sort(rng.choice(loops.key.size, m, replace=False)).astype(np.int32)
    d = rng.choice([0.005, 0.02, 0.05, 0.09], m)  # few values: many ties; 0.09 ≥ d_i
    J = np.asfortranarray(rng.normal(size=(m, loops.n)))
    loops.set_current(idx, d, J)
    A, b = loops.rows(np.zeros(loops.n), -np.full(loops.n, 10.0), np.full(loops.n, 10.0))
    live = d < 0.08  # a wide box: no row is implied by it
    u = (d - 0.01) / 0.07
    rhs = np.minimum(0.0, -0.003 * u / (1 - u * np.abs(u) ** 3))
    live &= rhs > -np.abs(J) @ np.full(loops.n, 10.0)
    want = _nearest_per_group(d, loops.exact_of[idx], live, per_pair)
    np.testing.assert_allclose(b, rhs[want], rtol=1e-13)
    np.testing.assert_array_equal(A, J[want])


@needs_kernel
@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 6))
def test_the_compiled_kkt_check_is_the_numpy_one(seed, broken):
    """On a verified answer and on answers broken each way, both checks give the same verdict."""
    rng = np.random.default_rng(seed)
    n, R = 4, 3
    M = rng.normal(size=(n, n))
    P = M @ M.T + 0.1 * np.eye(n)
    c = rng.normal(size=n)
    lb, ub = -rng.uniform(0.01, 1.0, n), rng.uniform(0.01, 1.0, n)
    A = rng.normal(size=(R, n))
    b = -rng.uniform(0.0, 0.5, R)
    qp = qp_rows.RowsQP("daqp", n)
    x = qp.solve(P, c, lb, ub, A, b)
    UA, Ub = qp._A[:R].copy(), qp._lower[n : n + R].copy()  # the kernel's unit rows, kept for its check
    np.testing.assert_allclose(np.column_stack([UA, Ub]), np.column_stack(qp_rows._unit(A, b)), rtol=1e-14)
    lam = np.asarray(qp_rows._daqp(P, c, lb, ub, UA, Ub, *_bounds(lb, ub, Ub))[1], dtype=float)
    x, lam = x.copy(), lam.copy()
    if broken == 1:
        x[0] = ub[0] + 1e-6
    elif broken == 2:
        x = x - 1e-3 * UA[0]
    elif broken == 3:
        lam[0] = 1.0 if x[0] < ub[0] - 1e-6 else -1.0
    elif broken == 4:
        lam[n] = 1e-3
    elif broken == 5:
        c = c + 1e-3
    elif broken == 6:
        x[1] = np.nan
    qp._bind(P, c, lb, ub)  # the compiled check reads the QP's data from the kernel's struct
    code, values = qp._check(P, c, x, lb, ub, UA, Ub, lam)
    ref_code, ref_values = qp_rows._kkt(P, c, x, lb, ub, UA, Ub, lam)
    assert code == ref_code and (broken == 0) == (code == 0)
    np.testing.assert_allclose(
        values[: 1 + (code != 1)], ref_values[: 1 + (code != 1)], rtol=1e-9, atol=1e-12
    )


def _bounds(lb, ub, b):
    n = lb.size
    return (
        np.concatenate([ub, np.full(b.size, 1e30)]),
        np.concatenate([lb, b]),
        np.zeros(n + b.size, np.int32),
    )


@needs_kernel
@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_a_null_row_is_left_out_and_the_others_scaled(seed):
    """A row of norm < 1e-12 (b ≤ 0: every x satisfies it) is dropped; the answer is the enumerated one."""
    rng = np.random.default_rng(seed)
    n = 3
    M = rng.normal(size=(n, n))
    P, c = M @ M.T + 0.1 * np.eye(n), rng.normal(size=n)
    lb, ub = -rng.uniform(0.01, 1.0, n), rng.uniform(0.01, 1.0, n)
    A = rng.normal(size=(3, n)) * rng.uniform(0.1, 10.0, (3, 1))
    A[1] = 1e-13 * rng.normal(size=n)
    b = -rng.uniform(0.0, 0.3, 3) * np.array([1.0, 1.0, 0.0])
    x = qp_rows.RowsQP("daqp", n).solve(P, c, lb, ub, A, b)
    kept = A[[0, 2]] / np.linalg.norm(A[[0, 2]], axis=1)[:, None]
    truth = _enumerated(P, c, lb, ub, kept, b[[0, 2]] / np.linalg.norm(A[[0, 2]], axis=1))
    np.testing.assert_allclose(x, truth, atol=1e-7)


def test_the_compiled_and_numpy_loops_take_the_same_rollout(monkeypatch):
    """300 cluttered steps: the same proofs, rows and evaluations with either loops."""
    if LIB is None:
        pytest.skip("no C compiler")
    compiled = _cluttered(300, seed=11)
    monkeypatch.setattr(damper, "library", lambda: None)
    monkeypatch.setattr(qp_rows, "library", lambda: None)
    numpy = _cluttered(300, seed=11)
    a, b = compiled.info["collision"], numpy.info["collision"]
    for key in ("evaluations", "exact_checks", "active_steps", "max_rows", "halvings"):
        assert a[key] == b[key], key
    assert a["evaluations"] > 0 and a["active_steps"] > 0
    # the matrix products of the rows' tests round differently: the paths agree to rounding
    np.testing.assert_allclose(compiled.q, numpy.q, atol=1e-9)
    assert len(compiled) == 301 and not np.any(_shelf().in_collision_batch(compiled.q))
