"""numeric_lm.box_lm_step where its active set cycles: the same δ as the rounds run out, fewer solves.

A variable with lb = ub (a joint that Polisher.finish holds) whose gradient points into its
(empty) box is released, blocks at once and is held again: the rounds repeat until their budget
(4n + 4) is spent. The reference below is the active-set loop without the shortcut, run to that
budget; box_lm_step must return its δ bit for bit and solve fewer sub-problems.
"""

import numpy as np
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st

from planner.ik import numeric_lm


def reference(J, e, lam, lb, ub):
    """The active-set rounds of box_lm_step without the cycle shortcut: (δ, sub-problems solved)."""
    n = J.shape[1]
    solves = 1
    x = numeric_lm._damped_lstsq(J, e, lam)
    held = (x > ub) | (x < lb)
    dq = np.clip(x, lb, ub)
    if not held.any():
        return dq, solves
    for _ in range(4 * n + 4):
        free = ~held
        r = e - J[:, held] @ dq[held]
        target = dq.copy()
        if free.any():
            target[free] = numeric_lm._damped_lstsq(J[:, free], r, lam)
            solves += 1
        p = target - dq
        t, block = 1.0, -1
        for i in np.flatnonzero(free):
            if p[i] > 0.0 and dq[i] + p[i] > ub[i]:
                s = (ub[i] - dq[i]) / p[i]
            elif p[i] < 0.0 and dq[i] + p[i] < lb[i]:
                s = (lb[i] - dq[i]) / p[i]
            else:
                continue
            if s < t:
                t, block = s, int(i)
        if block >= 0:
            dq = dq + t * p
            dq[block] = ub[block] if p[block] > 0.0 else lb[block]
            held[block] = True
            continue
        dq = target
        g = J.T @ (J @ dq - e) + lam * dq
        worst, release = 0.0, -1
        for i in np.flatnonzero(held):
            v = g[i] if dq[i] >= ub[i] else -g[i]
            if v > worst:
                worst, release = v, int(i)
        if release < 0:
            break
        held[release] = False
    return dq, solves


@st.composite
def boxes(draw):
    """Draw (J (6, 7), e, λ, lb, ub): some variables fixed (lb = ub = 0), the others' boxes small."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    J = rng.normal(size=(6, 7)) @ np.diag(10.0 ** rng.uniform(-1, 1, 7))
    if draw(st.booleans()):  # two columns nearly equal (aligned axes: J nearly rank-deficient)
        J[:, 2] = J[:, 0] + 1e-9 * rng.normal(size=6)
    e = rng.normal(size=6) * 10.0 ** draw(st.sampled_from([-12, -6, 0]))
    lam = draw(st.sampled_from([1e-30, 1e-12, 1e-6, 1e-2]))
    fixed = np.zeros(7, dtype=bool)
    fixed[draw(st.lists(st.integers(0, 6), min_size=1, max_size=4, unique=True))] = True
    scale = float(np.abs(np.linalg.lstsq(J, e, rcond=None)[0]).max())
    lb = np.where(fixed, 0.0, -rng.uniform(0.0, 0.5, 7) * scale)
    ub = np.where(fixed, 0.0, rng.uniform(0.0, 0.5, 7) * scale)
    return J, e, lam, lb, ub


@derandomized(200)
@given(case=boxes())
def test_box_step_with_fixed_variables_is_the_full_rounds_delta(case):
    J, e, lam, lb, ub = case
    want, _ = reference(J, e, lam, lb, ub)
    np.testing.assert_array_equal(numeric_lm.box_lm_step(J, e, lam, lb, ub), want)


def test_cycling_box_steps_solve_fewer_sub_problems(monkeypatch):
    """On draws that cycle (the reference spends its whole budget), at most 8 sub-problems of 33."""
    rng = np.random.default_rng(7)
    solved = [0]
    plain = numeric_lm._damped_lstsq

    def counted(*args):
        solved[0] += 1
        return plain(*args)

    cycled = 0
    for _ in range(400):
        J = rng.normal(size=(6, 7))
        e = rng.normal(size=6)
        fixed = rng.random(7) < 0.4
        lb = np.where(fixed, 0.0, -rng.uniform(0.0, 0.2, 7))
        ub = np.where(fixed, 0.0, rng.uniform(0.0, 0.2, 7))
        want, solves = reference(J, e, 1e-30, lb, ub)
        if solves < 4 * 7 + 5:
            continue
        cycled += 1
        solved[0] = 0
        monkeypatch.setattr(numeric_lm, "_damped_lstsq", counted)
        got = numeric_lm.box_lm_step(J, e, 1e-30, lb, ub)
        monkeypatch.setattr(numeric_lm, "_damped_lstsq", plain)
        np.testing.assert_array_equal(got, want)
        assert solved[0] <= 8
    assert cycled >= 20
