"""The hand cost by Newton's method with joint limits active (planner.trajopt.hand_newton's active set).

Where the optimum rests on a joint limit (the hand cost is flat along the self-motion and the
elbow drifts to it: common at the default joint weight w = 1e-4), Newton's system holds the
active Bézier-point bounds as equality rows. Truth: the whole transcription NLP solved by IPOPT
(the path Newton replaces, bounds and all): the same cost (1e-6 relative), the same motion, and
the motion within 1e-6 rad of a limit, as IPOPT's (its bounds are on the Bézier points: the
cubic comes within ~5e-8 rad).
"""

import sys

import numpy as np
import pytest
from test_trajopt_hand_newton import Q0, QG, T, arm  # noqa: F401 (the ARMAR fixture)

from planner.trajopt import Via, min_jerk

# ruff: noqa: F811 (`arm`, the fixture imported above, is every function's first argument)

MIN_JERK = sys.modules["planner.trajopt.min_jerk"]


def _hand_vias(arm, m: int, seed: int, given: bool) -> list[Via]:
    """Return m hand positions of configurations near the path Q0 → QG (±0.1 rad), at T i/(m + 1) if given."""
    rng = np.random.default_rng(seed)
    qs = [Q0 + (QG - Q0) * (i + 1) / (m + 1) + rng.uniform(-0.1, 0.1, Q0.size) for i in range(m)]
    times = T * np.arange(1, m + 1) / (m + 1)
    return [Via.hand(arm.position(q), t=t if given else None) for q, t in zip(qs, times, strict=True)]


def _limit_distance(arm, traj) -> float:
    """Return min over dense samples and joints of the distance [rad] to a joint limit."""
    q = traj.at(np.linspace(0.0, T, 2001))[0]
    return float(np.min(np.minimum(q - arm.lower, arm.upper - q)))


def _against_the_whole_nlp(arm, monkeypatch, kwargs):
    fast = min_jerk(arm, Q0, **kwargs)
    assert fast.info["solver"] == "newton" and fast.info["kkt_residual"] <= 1e-7
    with monkeypatch.context() as patch:
        patch.setattr(MIN_JERK, "_solve_newton", lambda *args, **kw: None)
        whole = min_jerk(arm, Q0, **kwargs)
    assert whole.info["solver"] == "ipopt"
    # the case is one with a limit active: the whole NLP's optimum rests on it (IPOPT's tolerance)
    assert _limit_distance(arm, whole) <= 1e-6
    # Newton's on it too (a Bézier point on its bound: the cubic within 1e-7 of the limit)
    assert 0.0 <= _limit_distance(arm, fast) <= 1e-6
    assert fast.info["cost"] == pytest.approx(whole.info["cost"], rel=1e-6)
    np.testing.assert_allclose(fast.q, whole.q, atol=1e-4)
    got = np.array([rec["t"] for rec in fast.info["via"]])
    np.testing.assert_allclose(got, [rec["t"] for rec in whole.info["via"]], atol=1e-5)
    for rec in fast.info["via"]:
        assert rec["error"] <= 1e-9
    assert fast.info["target_error"] <= 1e-9
    return fast, whole


def test_a_limit_active_at_a_large_weight_equals_the_whole_nlp(arm, monkeypatch):
    """Seed 31 at 20 knots, w = 1e-2: the optimum rests on a joint limit (formerly declined)."""
    via = _hand_vias(arm, 3, seed=31, given=True)
    kwargs = dict(
        target=arm.position(QG), duration=T, knots=20, cost="hand", joint_weight=1e-2, v_max=None, via=via
    )
    _against_the_whole_nlp(arm, monkeypatch, kwargs)


def test_five_hand_positions_at_the_default_weight_equal_the_whole_nlp(arm, monkeypatch):
    """The benchmark's case: 5 hand positions at given times, w = 1e-4, 50 knots; a limit active."""
    via = _hand_vias(arm, 5, seed=0, given=True)
    kwargs = dict(target=arm.position(QG), duration=T, knots=50, cost="hand", v_max=None, via=via)
    fast, _ = _against_the_whole_nlp(arm, monkeypatch, kwargs)
    # the active knot bound's multiplier: nonzero, of the sign of the limit its knot is on
    lam = np.array(fast.info["multipliers"]["q"])
    assert np.any(lam != 0.0)
    for k, j in zip(*np.nonzero(lam), strict=True):
        q = fast.q[k, j]
        upper = arm.upper[j] - q <= 1e-8
        assert upper or q - arm.lower[j] <= 1e-8
        assert (lam[k, j] > 0) == upper


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 31, 32])
@pytest.mark.parametrize("given", [True, False])
def test_the_limit_family_equals_the_whole_nlp_or_declines(arm, monkeypatch, seed, given):
    """Hand positions at w = 1e-4: Newton's answer has the whole NLP's cost or below; else IPOPT's."""
    via = _hand_vias(arm, 5, seed=seed, given=given)
    kwargs = dict(target=arm.position(QG), duration=T, knots=50, cost="hand", v_max=None, via=via)
    fast = min_jerk(arm, Q0, **kwargs)
    with monkeypatch.context() as patch:
        patch.setattr(MIN_JERK, "_solve_newton", lambda *args, **kw: None)
        whole = min_jerk(arm, Q0, **kwargs)
    assert fast.info["cost"] <= whole.info["cost"] * (1 + 1e-6)  # or a lower local optimum, feasible:
    assert _limit_distance(arm, fast) >= 0.0 and all(rec["error"] <= 1e-9 for rec in fast.info["via"])
    if fast.info["solver"] == "newton":
        assert fast.info["kkt_residual"] <= 1e-7 and _limit_distance(arm, fast) >= 0.0
