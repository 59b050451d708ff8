"""Newton's method through 5 hand positions on held-out random via sets (benchmarks/via_heldout.py).

Two causes of declined runs, whose whole NLP then took 2–5 s of IPOPT, each on a case that
main at 357cd70 declined:

* free times whose curvature on the rows is negative at the first step (the iiwa 14, seed 2):
  the step's QP found its bounds in conflict (``_convex_in_time``);
* a walk of more Gauss–Newton steps than the 30 then allowed (ARMAR, seed 2, given times; the
  Panda, seed 3, given times): 35–55;
* a walk of Gauss–Newton steps that were all shortened, so that the exact Hessian was never
  tried again (the iiwa 14, seed 2, given times; the Panda, seed 2, free times: 120 steps
  without converging); with a retry every 4th (``_EXACT_RETRY``), 20–34 steps.

Truth: the answer is checked as the whole NLP's: the via points and the target reached
(1e-9 m), the joint limits at 2001 samples, the KKT residual; and (slow) its cost against IPOPT's
on the whole NLP (no higher, 1e-6 relative).
"""

import importlib.metadata
import os

import numpy as np
import pytest
from test_trajopt_hand_newton import _no_worse_than_the_whole_nlp, _whole_nlp

import planner as pl
from planner.problems.files import DATA_PACKAGES
from planner.trajopt import Via, min_jerk


def via_case(arm, seed: int, kind: str) -> tuple[np.ndarray, dict]:
    """(q0, min_jerk keyword arguments): 5 hand positions on a random via set (benchmarks/via_heldout.py).

    q0 and q_goal in the middle 40 % of every joint's range; the via configurations on the line
    between them at 1/6 … 5/6, moved by up to ±0.1 rad per joint; T = 2 s, 50 knots, the default
    cost, no velocity limit; times T/6 … 5T/6 (``kind`` "given") or free.
    """
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    rng = np.random.default_rng(seed)
    q0 = lo + (hi - lo) * rng.uniform(0.3, 0.7, arm.n)
    qg = lo + (hi - lo) * rng.uniform(0.3, 0.7, arm.n)
    qs = [q0 + (qg - q0) * (i + 1) / 6 + rng.uniform(-0.1, 0.1, arm.n) for i in range(5)]
    times = 2.0 * np.arange(1, 6) / 6
    via = [
        Via.hand(arm.position(q), t=(t if kind == "given" else None)) for q, t in zip(qs, times, strict=True)
    ]
    return q0, dict(target=arm.position(qg), duration=2.0, knots=50, v_max=None, via=via)


def held_out_arm(name: str):
    """The benchmark's arms: example-robot-data's Panda (``panda_hand``), the iiwa 14, ARMAR."""
    if name == "panda":
        try:
            dist = importlib.metadata.distribution("example-robot-data")
        except importlib.metadata.PackageNotFoundError:
            pytest.skip("example-robot-data is not installed (pip install '.[robots]')")
        path = dist.locate_file(f"{DATA_PACKAGES['example-robot-data']}/panda_description/urdf/panda.urdf")
        return pl.robots.from_urdf(os.fspath(path), tip="panda_hand")
    return getattr(pl.robots, name)()


CASES = [
    ("iiwa14", 2, "free"),
    ("armar7", 2, "given"),
    ("panda", 3, "given"),
    ("iiwa14", 2, "given"),
    ("panda", 2, "free"),
    ("iiwa14", 3, "free"),  # Gauss–Newton steps cut to α ≤ 1/32 until damped (hand_newton._SHORT)
]


def _checked(arm, traj, kwargs):
    assert traj.info["solver"] == "newton" and traj.info["kkt_residual"] <= 1e-7
    assert all(rec["error"] <= 1e-9 for rec in traj.info["via"]) and traj.info["target_error"] <= 1e-9
    # the same by the arm's FK of the motion itself: each hand position at its via time, the end
    for via, rec in zip(kwargs["via"], traj.info["via"], strict=True):
        assert np.linalg.norm(arm.position(traj.at(rec["t"])[0]) - via.value) <= 1e-9
        if via.t is not None:
            assert rec["t"] == pytest.approx(via.t, abs=1e-12)
    assert np.linalg.norm(arm.position(traj.q[-1]) - kwargs["target"]) <= 1e-9
    q = traj.at(np.linspace(0.0, traj.duration, 2001))[0]
    assert np.all(q >= arm.lower) and np.all(q <= arm.upper)


@pytest.mark.parametrize(("name", "seed", "kind"), CASES)
def test_newton_solves_the_held_out_case(name, seed, kind):
    arm = held_out_arm(name)
    q0, kwargs = via_case(arm, seed, kind)
    _checked(arm, min_jerk(arm, q0, **kwargs), kwargs)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed", "kind"), CASES)
def test_the_held_out_case_is_no_worse_than_the_whole_nlp(request, monkeypatch, name, seed, kind):
    if (name, seed, kind) == ("panda", 2, "free"):
        request.applymarker(
            pytest.mark.xfail(
                strict=True,
                reason="Newton's run ends at a KKT point 5.8e-4 above the whole NLP's optimum (383.977 "
                "against 383.756): another local optimum of the non-convex hand cost",
            )
        )
    arm = held_out_arm(name)
    q0, kwargs = via_case(arm, seed, kind)
    fast = min_jerk(arm, q0, **kwargs)
    _checked(arm, fast, kwargs)
    _whole_nlp(monkeypatch)
    _no_worse_than_the_whole_nlp(arm, fast, min_jerk(arm, q0, **kwargs))
