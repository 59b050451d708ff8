"""Corrected trial points in the tail of Newton's run through hand positions.

(planner.trajopt.hand_newton._least_change, _CORRECTED_TAIL.)

Truths: the arm's own FK (``arm.position``) and a central-difference Jacobian for the one
least-change step (it reaches the hand positions to first order, its error quadratic in the
distance, its move normal to the self-motion); for the runs, the same run without the
correction (monkeypatched off): the same KKT point (cost to 1e-9 relative), every via point and
the target reached, the limits held at dense samples.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_trajopt_hand_newton import Q0, arm  # noqa: F401 (the ARMAR fixture)
from test_trajopt_hand_newton_start import _jacobian, _problem
from test_trajopt_via_heldout import held_out_arm, via_case

from planner.trajopt import Via, min_jerk
from planner.trajopt import hand_newton as HN

# ruff: noqa: F811 (`arm`, the fixture imported above, is the first argument)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), reach=st.floats(1e-3, 0.02))
def test_one_least_change_step_reaches_the_hand_positions_to_second_order(arm, seed, reach):
    """p(Q_i) − D_i = O(reach²) by the arm's FK, reached to first order, by the least move.

    A tenth of the reach leaves ~a hundredth of the error; J(R_i)(Q_i − R_i) = D_i − p(R_i) and
    Q_i − R_i in the row space of J(R_i).
    """
    rng = np.random.default_rng(seed)
    pb, spline = _problem(arm, 12, [Via.hand(arm.position(Q0), t=1.0)])
    R = Q0 + rng.uniform(-0.3, 0.3, (spline.layout.intervals + 3, arm.n))
    direction = rng.normal(size=(len(R), 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    P = np.array([arm.position(r) for r in R])
    errors = []
    for scale in (1.0, 0.1):
        D = P + scale * reach * direction
        Q = HN._least_change(pb, D, R)
        assert Q is not None
        errors.append(np.array([np.linalg.norm(arm.position(q) - d) for q, d in zip(Q, D, strict=True)]))
        for q, d, r, p in zip(Q, D, R, P, strict=True):
            J = _jacobian(arm, r)
            move = q - r
            np.testing.assert_allclose(J @ move, d - p, atol=1e-8)
            normal = J.T @ np.linalg.lstsq(J.T, move, rcond=None)[0]
            assert np.linalg.norm(move - normal) <= 1e-6 * max(1.0, np.linalg.norm(move))
    assert np.all(errors[0] <= 50.0 * reach**2)
    measurable = errors[0] > 1e-9
    assert np.all(errors[1][measurable] <= errors[0][measurable] / 30.0)


@pytest.mark.parametrize(("name", "seed", "kind"), [("panda", 9, "free"), ("armar7", 9, "free")])
def test_the_corrected_tail_reaches_the_same_optimum_in_fewer_steps(monkeypatch, name, seed, kind):
    """Held-out via sets where the tail's corrections shorten the run (42 → 24, 64 → 51 steps)."""
    arm = held_out_arm(name)
    q0, kwargs = via_case(arm, seed, kind)
    corrected = min_jerk(arm, q0, **kwargs)
    monkeypatch.setattr(HN, "_CORRECTED_TAIL", False)
    plain = min_jerk(arm, q0, **kwargs)
    for traj in (corrected, plain):
        assert traj.info["solver"] == "newton" and traj.info["kkt_residual"] <= 1e-7
        assert all(rec["error"] <= 1e-9 for rec in traj.info["via"]) and traj.info["target_error"] <= 1e-9
        for via, rec in zip(kwargs["via"], traj.info["via"], strict=True):
            assert np.linalg.norm(arm.position(traj.at(rec["t"])[0]) - via.value) <= 1e-9
        q = traj.at(np.linspace(0.0, traj.duration, 2001))[0]
        assert np.all(q >= arm.lower) and np.all(q <= arm.upper)
    assert corrected.info["cost"] == pytest.approx(plain.info["cost"], rel=1e-9)
    assert corrected.info["iterations"] < plain.info["iterations"]
