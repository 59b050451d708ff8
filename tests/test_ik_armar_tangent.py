"""ArmarIK with a joint exactly on its limit at generic poses: windows next to a feasible cell end.

q is drawn within the limits (every joint at u ∈ [0.01, 0.99] of its range), then one of θ2, θ3,
θ5, θ6, θ7 is put on its lower or upper limit (or 1e-12 inside), and in two draws of three a
second joint (θ1 too) 1e-12 … 1e-7 from a limit. T = fk(q), so q is a solution of T on its
branch σ (the one ``solve_batch`` at q's θ1 gives back as q). With the second joint crossing its
own limit next to q's θ1 with the opposite slope, the feasible θ1 of that branch is a window of
~1e-10 rad around q's θ1 only (the smallest margin peaks at ~0 there), which can lie in a grid
cell whose other end is feasible: the window search took only cells whose two ends agree, and
missed it (``TANGENT`` in tests/test_ik_armar_fold.py). Checked on the compiled and the NumPy
path, against forward kinematics and a dense scan of θ1 as the independent truth:

- ``solve_batch`` at q's θ1 gives q back on one branch (to 1e-11 + 1e-12 / sin²θ4);
- q's θ1 is in that branch's ``intervals(T, branch=σ)`` (to 1e-12 rad);
- ``nearest(T, q)`` is q (to the same accuracy);
- ``nearest(T, q_ref)`` for q_ref = q + noise reproduces T within the limits, no farther from
  q_ref than q and than the nearest of the solutions at 4001 evenly spaced θ1 (``solve_batch``);
- the two paths give the same intervals and nearest answers (to 1e-9).

Those generic draws rarely put the window in such a cell (0 of 2,400 held-out draws failed on
the old code); ``near_tangent`` draws around ``TANGENT`` (θ7 on its limit, θ6 1e-10 … 1e-7 from
its own, θ3 next to the fold so that a reach event shares the cell), where the old code lost
q's θ1 in 5 of 100 held-out draws. The default run draws a few examples; ``-m slow`` many more.
"""

import math

import numpy as np
import pytest
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from test_ik_armar_fold import TANGENT, fold_check, in_intervals, self_tol

import planner as pl

ARM = pl.robots.armar7()
LO, HI = np.asarray(ARM.lower, float), np.asarray(ARM.upper, float)
ON_LIMIT = [1, 2, 4, 5, 6]  # θ2, θ3, θ5, θ6, θ7
FAST = derandomized(12)
SLOW = derandomized(120)


@st.composite
def on_a_limit(draw, j: int):
    """Draw (q, noise): joint j on a limit (or 1e-12 inside), in two draws of three another near one.

    The other joints at u ∈ [0.01, 0.99] of their ranges; the second joint (any but j)
    10^x rad from a limit, x ∈ [−12, −7]; noise (7,) [rad] the offset of q_ref.
    """
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    q = LO + u * (HI - LO)
    gap = draw(st.sampled_from([0.0, 1e-12]))
    q[j] = LO[j] + gap if draw(st.booleans()) else HI[j] - gap
    if draw(st.integers(0, 2)):
        k = draw(st.sampled_from([x for x in [0, *ON_LIMIT] if x != j]))
        gap = 10.0 ** draw(st.floats(-12.0, -7.0))
        q[k] = LO[k] + gap if draw(st.booleans()) else HI[k] - gap
    scale = draw(st.sampled_from([0.0, 0.01, 0.3]))
    noise = scale * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)))
    return q, noise


@st.composite
def near_tangent(draw):
    """Draw (q, noise) around ``TANGENT`` (tests/test_ik_armar_fold.py), θ7 on its upper limit.

    θ1, θ2, θ4, θ5 moved by up to 0.1 rad, θ3 0.005 … 0.05 from −π (a reach event a cell or less
    from q's θ1), θ6 10^x above its lower limit (x ∈ [−10, −7]); noise (7,) [rad] as above.
    """
    q = np.array(TANGENT)
    q[[0, 1, 3, 4]] += np.array(draw(st.lists(st.floats(-0.1, 0.1), min_size=4, max_size=4)))
    q[2] = -math.pi - 10.0 ** draw(st.floats(-2.3, -1.3))
    q[5] = LO[5] + 10.0 ** draw(st.floats(-10.0, -7.0))
    q = np.clip(q, LO, HI)
    q[6] = HI[6]
    scale = draw(st.sampled_from([0.0, 0.01]))
    noise = scale * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)))
    return q, noise


def tangent_check(arm, ik, numpy_ik, q, noise) -> None:
    """Check that q's branch holds q's θ1 on both paths, then the fold family's checks (``fold_check``)."""
    T = arm.fk(q)
    Q, ok = ik.solve_batch(T[None], [q[0]])
    dev = np.where(ok[0], np.abs(Q[0] - q).max(axis=1), np.inf)
    b = int(np.argmin(dev))
    assert dev[b] <= self_tol(q), (q.tolist(), dev.tolist())
    for solver in (ik, numpy_ik):
        ivs = solver.intervals(T, branch=1 if b == 0 else -1)
        assert in_intervals(q[0], ivs), (solver.compiled, q.tolist(), ivs)
    fold_check(arm, ik, numpy_ik, q, noise)


@pytest.fixture(scope="module")
def numpy_ik(arm):
    """ArmarIK on its NumPy path (the compiled θ1 search not used)."""
    return pl.ik.ArmarIK(arm, compiled=False)


FAMILIES = {f"theta{j + 1}": lambda j=j: on_a_limit(j) for j in ON_LIMIT} | {"near": near_tangent}


# the slow run's near draw that failed before (shrunk): TANGENT with θ3 10^−1.5 from −π and θ6 1e-7
# above its limit; on branch σ = +1 q's θ1 is a 2.3e-9 rad window, missing from its intervals
NEAR_FIXED = [-0.42802311741218335, 0.08280878231374511, -3.173215430191477, 1.6635914175819548,
              4.71975912689199, -0.7853980633974483, 0.7853981633974483]  # fmt: skip


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_near_tangent_fixed(arm, ik, numpy_ik, noise):
    tangent_check(arm, ik, numpy_ik, np.array(NEAR_FIXED), noise * np.sin(np.arange(1.0, 8.0)))


@pytest.mark.parametrize("family", sorted(FAMILIES))
@FAST
@given(data=st.data())
def test_tangent_family(arm, ik, numpy_ik, family, data):
    tangent_check(arm, ik, numpy_ik, *data.draw(FAMILIES[family]()))


@pytest.mark.slow
@pytest.mark.parametrize("family", sorted(FAMILIES))
@SLOW
@given(data=st.data())
def test_tangent_family_many(arm, ik, numpy_ik, family, data):
    tangent_check(arm, ik, numpy_ik, *data.draw(FAMILIES[family]()))
