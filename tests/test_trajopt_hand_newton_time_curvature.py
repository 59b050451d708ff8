"""The step's curvature in the free via times (planner.trajopt.hand_newton._convex_in_time).

Truth, dense and written here: the step's model ½dᵀHd + dᵀH_cs d_s + ½d_sᵀH_ss d_s on the
rows A d + A_s d_s = 0, restricted to a null-space basis Z of [A A_s] (numpy's SVD): its
reduced Hessian ZᵀMZ is positive definite exactly where the returned H_ss is the given one
(the same array), and positive definite with the corrected H_ss; the correction is
symmetric, positive semidefinite, and moves only the times' block.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import cholesky_banded

from planner.trajopt.hand_newton import _convex_in_time, _solve


def _banded_spd(rng, size: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """A random banded SPD matrix H (dense) and LAPACK's lower band storage of its Cholesky factor."""
    L = np.tril(np.triu(rng.normal(size=(size, size)), -(width - 1)))
    np.fill_diagonal(L, 1.0 + np.abs(np.diag(L)))
    H = L @ L.T
    ab = np.zeros((width * 2 - 1, size))
    for d in range(2 * width - 1):
        ab[d, : size - d] = np.diag(H, -d)
    return H, cholesky_banded(ab, lower=True)


def _reduced(H, H_cs, H_ss, A, A_s) -> np.ndarray:
    """ZᵀMZ: the model's Hessian M on the null space of [A A_s]."""
    M = np.block([[H, H_cs], [H_cs.T, H_ss]])
    _, sv, Vt = np.linalg.svd(np.hstack([A, A_s]))
    Z = Vt[int(np.sum(sv > 1e-10 * sv[0])) :].T
    return Z.T @ M @ Z


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(1, 8),
    m_s=st.integers(1, 5),
    curvature=st.sampled_from([-1e3, -10.0, -1.0, 0.0, 1.0, 1e3]),
)
def test_the_times_curvature_is_made_convex_on_the_rows(seed, m, m_s, curvature):
    rng = np.random.default_rng(seed)
    size = 24
    H, factor = _banded_spd(rng, size, 5)
    A, A_s = rng.normal(size=(m, size)), rng.normal(size=(m, m_s))
    H_cs = rng.normal(size=(size, m_s))
    Q = rng.normal(size=(m_s, m_s))
    H_ss = curvature * (Q @ Q.T) + rng.normal(size=(m_s, m_s)) * 0.1
    H_ss = 0.5 * (H_ss + H_ss.T)
    before = np.linalg.eigvalsh(_reduced(H, H_cs, H_ss, A, A_s))
    out = _convex_in_time(A, A_s, H_cs, H_ss, _solve(factor, A.T), _solve(factor, H_cs))
    after = np.linalg.eigvalsh(_reduced(H, H_cs, out, A, A_s))
    if before[0] > 1e-6 * np.max(np.abs(before)):
        assert out is H_ss  # a convex step's model is not touched
    elif before[0] < -1e-6 * np.max(np.abs(before)):
        assert out is not H_ss
    assert after[0] > 0.0, (before, after)
    change = out - H_ss
    np.testing.assert_allclose(change, change.T, atol=1e-9 * max(1.0, np.abs(change).max()))
    assert np.linalg.eigvalsh(0.5 * (change + change.T))[0] >= -1e-9 * max(1.0, np.abs(change).max())


def test_dependent_rows_are_left_to_the_qp():
    """Two equal rows (A H⁻¹Aᵀ singular): H_ss is returned as given."""
    rng = np.random.default_rng(3)
    _, factor = _banded_spd(rng, 16, 4)
    a = rng.normal(size=16)
    A, A_s = np.vstack([a, a]), np.zeros((2, 2))
    H_ss = -np.eye(2)
    H_cs = rng.normal(size=(16, 2))
    assert _convex_in_time(A, A_s, H_cs, H_ss, _solve(factor, A.T), _solve(factor, H_cs)) is H_ss
