"""Newton's step of the free-time search: the time Hessians and their use (planner.trajopt).

Truths: central finite differences of the exact gradients in the times (the reduced cost's at
held configurations, and the reduced optimum's from IPOPT cold solves at the shifted times),
finite differences of those solves' configurations for the tangent dZ*/ds, and a convex
function with a known minimizer for the search itself.
"""

import numpy as np
import pytest
from test_trajopt_via import Q0, QG, T, via_points
from test_trajopt_via_reduced import _toleranced_poses

from planner.trajopt import Via
from planner.trajopt.reduced import ReducedCost, reduced_nlp, time_hessian
from planner.trajopt.transcription import Layout
from planner.trajopt.via import search


@pytest.mark.parametrize("stops", [(False, False, False, False), (False, True, False, True)])
def test_held_hessian_matches_finite_differences(stops):
    vias, times = via_points(4, seed=31)
    layout = Layout(7, 40)
    Y = np.vstack([Q0, *vias, QG])
    s = times / T
    free = np.array([True, True, False, True])
    H = ReducedCost(layout, stops, s).hessian(Y, free)
    fd = np.zeros((4, 4))
    for i in np.flatnonzero(free):
        e = np.zeros(4)
        e[i] = 1e-6
        up, down = (ReducedCost(layout, stops, s + d * e).gradient(Y) for d in (1.0, -1.0))
        fd[:, i] = (up - down) / 2e-6
    fd = np.where(np.outer(free, free), (fd + fd.T) / 2, 0.0)
    assert np.max(np.abs(H - fd)) <= 1e-6 * np.max(np.abs(fd))
    assert np.all(H[2] == 0.0) and np.all(H[:, 2] == 0.0)  # the given time


def _reduced_optimum(arm, nlp, via, layout, s, start):
    """IPOPT's cold solve of the reduced NLP at s: (Z, Y, record with the KKT matrix)."""
    end = np.r_[0.0, np.zeros(3), np.eye(3).ravel()]
    M = ReducedCost(layout, [False] * len(via), s).M
    Z, _, rec = nlp.solve(M, Q0, via, end, start, q_goal=QG, kkt=True)
    assert rec["status"] != "newton"
    return Z, np.vstack([Q0, Z.T]), rec


@pytest.mark.parametrize("toleranced", [False, True])
def test_time_hessian_and_tangent_match_finite_differences_of_the_optimum(arm, toleranced):
    """d²V*/ds² and dZ*/ds against central differences of IPOPT's optima at s ± δ.

    V*'s gradient at each shifted optimum is the envelope gradient (the reduced cost's at the
    optimal configurations), so its differences are the total second derivative, the
    configurations' response included (which the held Hessian alone misses).
    """
    vias, times = via_points(3, seed=32)
    via = _toleranced_poses(arm, vias) if toleranced else [Via.hand(arm.position(v)) for v in vias]
    nlp, _ = reduced_nlp(arm, tuple(v.signature() for v in via), "q")
    layout = Layout(arm.n, 30)
    s, free = times / T, np.ones(3, dtype=bool)
    start = np.column_stack([*vias, QG])
    Z, Y, rec = _reduced_optimum(arm, nlp, via, layout, s, start)
    H, tangent = time_hessian(layout, [False] * 3, s, Y, rec["kkt"], free)
    held = ReducedCost(layout, [False] * 3, s).hessian(Y, free)
    delta = 1e-4
    fd, fd_tangent = np.zeros((3, 3)), np.zeros((tangent.shape[0], 3))
    for i in range(3):
        e = np.zeros(3)
        e[i] = delta
        Zu, Yu, _ = _reduced_optimum(arm, nlp, via, layout, s + e, Z)
        Zd, Yd, _ = _reduced_optimum(arm, nlp, via, layout, s - e, Z)
        up = ReducedCost(layout, [False] * 3, s + e).gradient(Yu)
        down = ReducedCost(layout, [False] * 3, s - e).gradient(Yd)
        fd[:, i] = (up - down) / (2 * delta)
        fd_tangent[:, i] = (Zu.ravel(order="F") - Zd.ravel(order="F")) / (2 * delta)
    scale = np.max(np.abs(fd))
    assert np.max(np.abs(H - (fd + fd.T) / 2)) <= 1e-4 * scale
    assert np.max(np.abs(held - fd)) >= 1e-2 * scale  # the configurations' response matters
    np.testing.assert_allclose(tangent, fd_tangent, atol=1e-4 * np.max(np.abs(fd_tangent)))
    assert np.all(np.linalg.eigvalsh(H) > 0)  # a strict minimum in the times here


def _convex(center, A):
    """V(s) = ½ (s − c)ᵀ A (s − c) + Σ (s − c)⁴ with its gradient and Hessian (a known minimizer c)."""

    def value(s):
        d = s - center
        return 0.5 * d @ A @ d + np.sum(d**4), A @ d + 4 * d**3, A + np.diag(12 * d**2)

    return value


def test_search_with_a_hessian_takes_newton_steps_to_the_minimizer():
    rng = np.random.default_rng(33)
    center = np.array([0.2, 0.45, 0.5, 0.7])
    B = rng.normal(size=(4, 4))
    A = B @ B.T + 4 * np.eye(4)
    free = np.array([True, True, False, True])
    center[2] = 0.5
    s0 = np.array([0.1, 0.3, 0.5, 0.9])
    value = _convex(center, A)
    newton, count_newton = search(value, s0, free, xtol=1e-10)
    bfgs, count_bfgs = search(lambda s: value(s)[:2], s0, free, xtol=1e-10)
    for s in (newton, bfgs):
        assert s[2] == 0.5
    # the minimizer over the free times with s_2 held at 0.5 (= c_2): c itself
    np.testing.assert_allclose(newton, center, atol=1e-8)
    np.testing.assert_allclose(bfgs, center, atol=1e-7)
    assert count_newton < count_bfgs


def test_search_with_an_indefinite_hessian_falls_back_to_bfgs():
    """A wrong (negative definite) Hessian is not used: the search still ends at the minimizer."""
    center = np.array([0.3, 0.6])
    A = np.array([[3.0, 1.0], [1.0, 2.0]])
    value = _convex(center, A)
    s, _ = search(lambda s: (*value(s)[:2], -np.eye(2)), np.array([0.2, 0.8]), np.ones(2, bool), xtol=1e-10)
    np.testing.assert_allclose(s, center, atol=1e-7)


def test_a_model_hessian_starts_bfgs_and_keeps_the_minimizer():
    """BFGS from a related cost's Hessian ends at the same minimizer in fewer solves.

    The model: a tenth of the true Hessian plus a diagonal perturbation; the identity for comparison.
    """
    rng = np.random.default_rng(34)
    center = np.array([0.15, 0.4, 0.55, 0.8])
    B = rng.normal(size=(4, 4))
    A = B @ B.T + np.eye(4)
    value = _convex(center, A)
    model = 0.1 * (A + 0.05 * np.trace(A) * np.diag(rng.uniform(0, 1, 4)))
    s0, free = np.array([0.1, 0.3, 0.6, 0.9]), np.ones(4, dtype=bool)
    plain, count_plain = search(lambda s: value(s)[:2], s0, free, xtol=1e-10)
    started, count_started = search(lambda s: value(s)[:2], s0, free, xtol=1e-10, model=model)
    for s in (plain, started):
        np.testing.assert_allclose(s, center, atol=1e-7)
    assert count_started < count_plain
    bad, _ = search(lambda s: value(s)[:2], s0, free, xtol=1e-10, model=-np.eye(4))  # not used
    np.testing.assert_allclose(bad, center, atol=1e-7)
