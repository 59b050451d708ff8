"""The ρ ladder of Newton's Hessian factorization (planner.trajopt.hand_newton._factor).

Truth: a dense assembly written here of H + ρ AᵀA from random interval blocks and row windows,
and its eigenvalues (numpy's symmetric eigensolver, not a Cholesky): the ladder returns the
first ρ of 0 (or the last step's ρ), then ρ₀ 100ʲ (j < 6), at which that matrix is positive
definite, its factor reproduces the matrix, and it raises LinAlgError where none is.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import LinAlgError

from planner.trajopt.hand_newton import Spline, _factor, _Rows
from planner.trajopt.transcription import Layout


def _dense(spline: Spline, blocks: np.ndarray) -> np.ndarray:
    """Σ_k S_kᵀ block_k S_k in the variables (S_k: C[k : k + 4] of the variables, through E)."""
    N, n = blocks.shape[0], blocks.shape[2]
    out = np.zeros((spline.P * n, spline.P * n))
    for k in range(N):
        S = np.kron(spline.E[k : k + 4], np.eye(n))  # (4n, P n)
        out += S.T @ blocks[k].reshape(4 * n, 4 * n) @ S
    return out


def _from_band(ab: np.ndarray) -> np.ndarray:
    """The lower Cholesky factor L (dense) of LAPACK's lower band storage."""
    width, size = ab.shape
    L = np.zeros((size, size))
    for d in range(width):
        idx = np.arange(size - d)
        L[idx + d, idx] = ab[d, : size - d]
    return L


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([None, -1.0, 0.5, 2.0, 3.5]),
    st.booleans(),
    st.sampled_from([0.0, 1e-3]),
    st.booleans(),
)
def test_the_ladder_returns_the_first_positive_definite_rho(seed, exponent, indefinite, last, probe):
    """H = G − c AᵀA, G positive definite: H + ρAᵀA is definite from about ρ = c.

    c = 10^exponent × the blocks' ratio, between the ladder's rungs (H itself without an
    exponent); with ``indefinite`` also −40 I on one interval, which no ρ may make definite.
    """
    rng = np.random.default_rng(seed)
    n, layout = 2, Layout(2, 9)
    spline = Spline(layout, end_free=True)
    N = layout.intervals
    M = rng.normal(size=(N, 4 * n, 4 * n))
    G = np.einsum("kij,klj->kil", M, M) + 1e-2 * np.eye(4 * n)  # positive definite per interval
    rows, outer = [], np.zeros_like(G)
    for k in rng.choice(N, size=3, replace=False):
        window = rng.normal(size=(n, 4, n))
        rows.append(_Rows(np.zeros(n), spline.gather(window, int(k)), np.zeros(n), int(k), window))
        outer[k] += window.reshape(n, 4 * n).T @ window.reshape(n, 4 * n)
    c = 0.0 if exponent is None else 10.0**exponent * np.abs(G).max() / np.abs(outer).max()
    blocks = G - c * outer
    if indefinite:
        blocks[rng.integers(N)] -= 40.0 * np.eye(4 * n)
    blocks = blocks.reshape(N, 4, n, 4, n)
    H = _dense(spline, blocks)
    A = np.vstack([r.A for r in rows])
    penalty = A.T @ A
    smallest = 1e-8 * np.max(np.abs(np.diag(H))) / np.max(np.diag(penalty))
    start = last or smallest
    ladder = ([] if last else [0.0]) + [start * 100.0**j for j in range(6)]
    if probe:  # the caller's probe follows a Gauss–Newton step, where ρ is 0
        ladder = [0.0] + [smallest * 100.0**j for j in range(6)]
    lowest = [float(np.linalg.eigvalsh(H + rho * penalty)[0]) for rho in ladder]
    scale = np.abs(H).max() + ladder[-1] * np.abs(penalty).max()
    if min(abs(x) for x in lowest) < 1e-9 * scale:
        return  # at the boundary of definiteness: rounding decides, no truth here
    definite = [rho for rho, x in zip(ladder, lowest, strict=True) if x > 0]
    top_fails = probe and lowest[-1] < 0
    rho_in = 0.0 if probe else last
    if not definite or top_fails:
        with pytest.raises(LinAlgError):
            _factor(spline, blocks, rows, rho_in, probe=probe)
        return
    ab, rho = _factor(spline, blocks, rows, rho_in, probe=probe)
    assert rho == pytest.approx(definite[0], rel=1e-12)
    L = _from_band(ab)
    np.testing.assert_allclose(L @ L.T, H + rho * penalty, atol=1e-9 * scale)


@settings(max_examples=30, deadline=None)
@given(
    st.integers(0, 2**32 - 1), st.sampled_from([0, 2]), st.lists(st.integers(-4, 30), min_size=1, max_size=12)
)
def test_the_working_set_keeps_the_schur_complement_of_its_rows(seed, m_s, changes):
    """The step QP's working set (``_WorkingSet``) after bounds join and leave, against a dense assembly.

    Truth: H dense from its interval blocks, X = H⁻¹Aᵀ by numpy's dense solve of the rows A
    (the via rows, then the working bounds' Bézier-point rows assembled here from
    ``_BEZIER``), K = [[H_ss − H_csᵀH⁻¹H_cs, −H_csᵀX], [·ᵀ, −A X]] (no time column on the
    rows here), and the system's step against the dense KKT matrix's solve. ``changes``: a
    non-negative value adds that bound of the unheld ones (in order), a negative one removes
    the working bound of index −1 − value (when there).
    """
    from types import SimpleNamespace

    from planner.trajopt.hand_newton import _BEZIER, _Bounds, _WorkingSet

    rng = np.random.default_rng(seed)
    n, layout = 2, Layout(2, 17)  # 28 variables: the rows (≤ 17) stay independent
    spline = Spline(layout, end_free=True)
    N, P = layout.intervals, spline.P
    M = rng.normal(size=(N, 4 * n, 4 * n))
    blocks = (np.einsum("kij,klj->kil", M, M) + 1e-1 * np.eye(4 * n)).reshape(N, 4, n, 4, n)
    H = _dense(spline, blocks)
    factor = np.linalg.cholesky(H)  # its band, as cholesky_banded's lower storage
    ab = np.zeros((4 * n, P * n))
    for d in range(4 * n):
        ab[d, : P * n - d] = np.diagonal(factor, -d)
    A_via = rng.normal(size=(3, P * n))
    H_cs, A_s = rng.normal(size=(P * n, m_s)), rng.normal(size=(3, m_s))
    H_ss = H_cs.T @ np.linalg.solve(H, H_cs) + np.eye(m_s)  # the times' Schur block positive definite
    bounds = _Bounds(spline, np.full((3 * N + 1, n), -1.0), np.ones((3 * N + 1, n)))
    candidates = [(int(p), j) for p in np.nonzero(bounds.movable)[0][::4] for j in range(n)]
    bounds.active = [(p, j, 1) for p, j in candidates[:2]]  # held at the start
    pb = SimpleNamespace(bounds=bounds, n=n)
    work = _WorkingSet(pb, ab, A_via, A_s, (H_cs, H_ss))
    for change in changes:
        if change >= 0:
            held = {(p, j) for p, j, _ in bounds.active}
            free = [c for c in candidates if c not in held and not bounds.determined(*c)]  # as the QP picks
            p, j = free[change % len(free)]
            work.add((p, j, -1))
        elif -1 - change < len(bounds.active):
            work.remove(-1 - change)
    np.testing.assert_array_equal(work.unheld, bounds.unheld())  # the mask kept with the set
    rows = []
    for p, j, _ in bounds.active:  # b_pj = Σ_a coef_a c_{k+a, j} over the variable control points
        row = np.zeros(P * n)
        for a, coefficient in enumerate(_BEZIER[p % 3] if p < 3 * N else [0.0, 1.0, 4.0, 1.0]):
            block = spline.slots[bounds.k[p], a]
            if block >= 0:
                row[block * n + j] += coefficient if p < 3 * N else coefficient / 6.0
        rows.append(row)
    A = np.vstack([A_via, *rows])
    X = np.linalg.solve(H, A.T)
    K12 = np.vstack([A_s, np.zeros((len(rows), m_s))]).T - H_cs.T @ X
    K = np.block([[H_ss - H_cs.T @ np.linalg.solve(H, H_cs), K12], [K12.T, -A @ X]])
    scale = max(1.0, float(np.max(np.abs(K))))
    np.testing.assert_allclose(work.K, K, rtol=0.0, atol=1e-9 * scale)
    kkt = work.system()
    np.testing.assert_allclose(kkt.A, A, rtol=0.0, atol=1e-15)
    np.testing.assert_allclose(kkt.X, X, rtol=0.0, atol=1e-9 * max(1.0, float(np.max(np.abs(X)))))
    # a step against the dense KKT system [H H_cs Aᵀ; H_csᵀ H_ss A_sᵀ; A A_s 0]
    r_c, r_s, r_g = rng.normal(size=P * n), rng.normal(size=m_s), rng.normal(size=A.shape[0])
    A_s_all = np.vstack([A_s, np.zeros((len(rows), m_s))])
    dense = np.block(
        [
            [H, H_cs, A.T],
            [H_cs.T, H_ss, A_s_all.T],
            [A, A_s_all, np.zeros((A.shape[0], A.shape[0]))],
        ]
    )
    truth = np.linalg.solve(dense, -np.r_[r_c, r_s, r_g])
    d_c, d_s, lam = kkt.step(r_c, r_s, r_g)
    scale = max(1.0, float(np.max(np.abs(truth))))
    np.testing.assert_allclose(np.r_[d_c, d_s, lam], truth, rtol=0.0, atol=1e-7 * scale)


def test_the_working_set_grows_its_rows_as_bounds_join(monkeypatch):
    """A working set started with room for 1 bound holds 12 joins as one with room for every bound.

    Truth: the same joins into a working set with the room (``_ROOM``) for every bound: its
    rows A, H⁻¹Aᵀ and K, to the bit (the same products), and the growth kept the rows in order.
    """
    from types import SimpleNamespace

    import planner.trajopt.hand_newton as hn

    rng = np.random.default_rng(7)
    n, layout = 2, Layout(2, 17)
    spline = Spline(layout, end_free=True)
    N, P = layout.intervals, spline.P
    M = rng.normal(size=(N, 4 * n, 4 * n))
    blocks = (np.einsum("kij,klj->kil", M, M) + 1e-1 * np.eye(4 * n)).reshape(N, 4, n, 4, n)
    factor = np.linalg.cholesky(_dense(spline, blocks))
    ab = np.zeros((4 * n, P * n))
    for d in range(4 * n):
        ab[d, : P * n - d] = np.diagonal(factor, -d)
    A_via = rng.normal(size=(3, P * n))
    H_time = np.zeros((P * n, 0)), np.zeros((0, 0))
    lo, hi = np.full((3 * N + 1, n), -1.0), np.ones((3 * N + 1, n))
    candidates = [(int(p), 0) for p in np.nonzero(hn._Bounds(spline, lo, hi).movable)[0][::4]]
    sets = []
    for room in (1, lo.size):
        monkeypatch.setattr(hn, "_ROOM", room)
        bounds = hn._Bounds(spline, lo, hi)
        work = hn._WorkingSet(SimpleNamespace(bounds=bounds, n=n), ab, A_via, np.zeros((3, 0)), H_time)
        for p, j in candidates[:12]:
            if not bounds.determined(p, j):
                work.add((p, j, 1))
        sets.append((work, list(bounds.active)))
    (grown, active), (roomy, active_roomy) = sets
    assert active == active_roomy and len(active) > 1
    assert len(grown.A) < len(roomy.A)  # the first grew (twice the room at each fill), the second did not
    np.testing.assert_array_equal(grown.A[: grown.m], roomy.A[: roomy.m])
    np.testing.assert_array_equal(grown.XT[: grown.m], roomy.XT[: roomy.m])
    np.testing.assert_array_equal(grown.K, roomy.K)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.integers(1, 6), st.booleans())
def test_the_sparse_band_is_the_band_of_the_zero_padded_blocks(seed, end_free, count, signed_zeros):
    """Spline.sparse_band of a few intervals' blocks is Spline.band of all N, zero elsewhere.

    To the bit (also with −0 entries, which the full band sums as zeros), and the dense assembly's.
    """
    rng = np.random.default_rng(seed)
    n, layout = 3, Layout(3, 10)
    spline = Spline(layout, end_free=end_free)
    N = layout.intervals
    chosen = sorted(int(k) for k in rng.choice(N, size=min(count, N), replace=False))
    blocks = {k: rng.normal(size=(4, n, 4, n)) for k in chosen}
    if signed_zeros:
        for block in blocks.values():
            block[rng.random(block.shape) < 0.3] = -0.0
    full = np.zeros((N, 4, n, 4, n))
    for k, block in blocks.items():
        full[k] = block
    sparse = spline.sparse_band(blocks)
    assert np.array_equal(sparse, spline.band(full))
    assert not np.any(np.signbit(sparse) & (sparse == 0.0))  # no −0: the sums of the band
    dense = _dense(spline, full)
    size = spline.P * n
    for d in range(4 * n):
        idx = np.arange(size - d)
        np.testing.assert_allclose(sparse[d, : size - d], dense[idx + d, idx], rtol=1e-12, atol=1e-12)
