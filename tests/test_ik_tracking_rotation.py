"""The rotation log of planner.ik.tracking against Rodrigues' formula, near π as well (its scipy branch)."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from planner.ik.tracking import _exp_rotation, _log_rotation


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """exp([ω]×) by the matrix exponential's series, an independent truth (|ω| ≤ π)."""
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    R, term = np.eye(3), np.eye(3)
    for k in range(1, 40):
        term = term @ K / k
        R = R + term
    return R


@given(
    st.tuples(*[st.floats(-1.0, 1.0) for _ in range(3)]).filter(lambda a: np.linalg.norm(a) > 1e-3),
    st.one_of(st.floats(0.0, np.pi), st.floats(-12.0, -6.5).map(lambda e: np.pi - 10.0**e)),
)
def test_log_reproduces_the_rotation(axis, phi):
    a = np.array(axis) / np.linalg.norm(axis)
    R = _rodrigues(phi * a)
    w = _log_rotation(R)
    assert np.linalg.norm(w) <= np.pi + 1e-12
    np.testing.assert_allclose(_rodrigues(w), R, atol=1e-12)
    np.testing.assert_allclose(_exp_rotation(w), R, atol=1e-12)
