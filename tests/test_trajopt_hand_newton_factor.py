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
