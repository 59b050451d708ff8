"""PandaIK next to its limits: q2, q4, q6 within 1e-12 … 1e-3 of a limit (issue 18, family 2).

There a feasible q7 window can be narrower than the scan's cells (two limits reached within
1e-5 rad of q7, next to a ψ event where the joints turn at tens of rad per rad). For a seed q
with some of q2, q4, q6 that close to a limit, and maybe q1, q3, q5, q7 too (Hypothesis across
the ranges and the distances 1e-12 … 1e-3, on either side), and q_ref = q + noise (0.01 … 2 rad
per joint) clipped to the limits, on example-robot-data's Panda and on its text as pybullet
writes it (rounded constants, q4's upper limit 0):

- q's own q7 lies in ``intervals(T)``, and ``solve_batch`` has a solution there (q is one);
  (on the rounded text, see :func:`check_near_limits`, the intervals only);
- ``nearest(T, q_ref)`` reproduces T (Pinocchio's forward kinematics), is within the limits,
  and is no farther from q_ref than q nor than any solution of a dense scan of q7 (every
  branch at 4001 evenly spaced q7, each solution checked in ``solve_batch``), to 1e-9 rad
  (more on the rounded text: :func:`check_near_limits`).

The strategy found, beyond the windows of test_ik_nearest_global's PANDA_OPEN: an interval of
5e-11 rad round q's own q7 (q3, q5 within 1e-9 of their lower limits) that the hidden-window
search, stopping at 1e-10 rad, stepped over, and two grid points 4e-16 rad apart that made
nearest's local-minimum test a rounding (a 1.4e-4 farther answer).
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import robot_urdf
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import planner as pl
from planner.ik import PandaIK

NEAR = (1, 3, 5)  # q2, q4, q6 (one at least next to a limit)
OTHERS = (0, 2, 4, 6)  # q1, q3, q5, q7 (each may be)
FAST = settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
SLOW = settings(
    max_examples=400,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


def _pybullet(text: str) -> str:
    """The URDF text as pybullet writes it: long decimals to 11 places, q4's upper limit 0."""
    old = 'lower="-3.0718" upper="-0.0698"'
    assert text.count(old) == 1
    text = text.replace(old, 'lower="-3.0718" upper="0.0"')
    return re.sub(r"-?\d+\.\d{12,}", lambda m: f"{float(m.group()):.11f}", text)


@pytest.fixture(scope="module", params=["erd_link8", "erd_hand", "pybullet_link8"])
def panda(request, tmp_path_factory):
    path = robot_urdf("panda_description/urdf/panda.urdf")
    if request.param.startswith("pybullet"):
        text = _pybullet(Path(path).read_text())
        path = str(tmp_path_factory.mktemp("panda") / "pybullet.urdf")
        Path(path).write_text(text)
        arm = pl.robots.from_urdf(path, tip="panda_link8")
        assert arm.upper[3] == 0.0
    else:
        arm = pl.robots.from_urdf(path, tip="panda_hand" if request.param.endswith("hand") else "panda_link8")
    return PandaIK(arm), request.param.startswith("pybullet")


@st.composite
def near_limit_seeds(draw):
    """Draw (u, side, gap, noise): each joint free or ``gap`` [rad] inside one of its limits.

    u ∈ [0.01, 0.99]⁷ the position in each range; side (7,) ∈ {0, −1, +1} (free, near the
    lower, near the upper limit; one of q2, q4, q6 at least not free), gap (7,) =
    10^[−12, −3]; noise (7,) [rad] at one of 0.01, 0.05, 0.3, 2.
    """
    u = draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7))
    near = draw(st.lists(st.sampled_from([0, -1, 1]), min_size=3, max_size=3).filter(any))
    others = draw(st.lists(st.sampled_from([0, 0, -1, 1]), min_size=4, max_size=4))
    side = np.zeros(7, dtype=int)
    side[list(NEAR)], side[list(OTHERS)] = near, others
    gap = draw(st.lists(st.floats(-12.0, -3.0), min_size=7, max_size=7))
    scale = draw(st.sampled_from((0.01, 0.05, 0.3, 2.0)))
    noise = draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7))
    return np.array(u), side, 10.0 ** np.array(gap), scale * np.array(noise)


def seed_configuration(ik, u, side, gap) -> np.ndarray:
    """Return q at fraction u of each range, or q_j ``gap``_j inside the limit ``side``_j names."""
    lo, hi = ik.lower, ik.upper
    q = lo + u * (hi - lo)
    q = np.where(side < 0, lo + gap, q)
    return np.where(side > 0, hi - gap, q)


def dense_min(ik, T, q_ref, n: int = 4001) -> float:
    """Return min |x − q_ref| over every verified solution x at n evenly spaced q7 in the limits."""
    t = np.linspace(ik.lower[6], ik.upper[6], n)
    Q, ok = ik.solve_batch(np.broadcast_to(T, (n, 4, 4)), t)
    return float(np.linalg.norm(Q[ok] - q_ref, axis=1).min()) if ok.any() else math.inf


def open_family(ik, case) -> bool:
    """Say whether the seed is in the open family (the strict xfails below), left out of the property.

    On an arm whose q4 reaches 0: q4 within 1e-6 of the elbow's continuum, or within 1e-3
    with the shoulder singular (q2 within 1e-6 of 0) too.
    """
    q = seed_configuration(ik, *case[:3])
    return bool(ik.upper[3] == 0.0 and (abs(q[3]) < 1e-6 or (abs(q[1]) < 1e-6 and abs(q[3]) < 1e-3)))


def check_near_limits(panda, case) -> None:
    """Check intervals and nearest at the seed of ``case``; ``panda`` = (PandaIK, rounded URDF?).

    On the rounded text the closed form is that of its ideal arm (5e-12 rad from the real one).
    At q2 = 0 exactly (the singular shoulder, where q1 and q3 are ill-conditioned) that error
    reaches 1.3e-9 rad in q1 and q3 and can move a joint 1e-8 from its limit by 1e-10 over
    it, and next to q4 = 0 (the elbow's continuum on that arm, where the arm plane is
    ill-conditioned) 3e-8 at q4 = −1e-4: there the distances are held to max(1e-8,
    1e-11/|q4|) rad, at most 1e-5, and q's own q7 to the intervals only.
    """
    ik, rounded = panda
    u, side, gap, noise = case
    arm = ik.arm
    q = seed_configuration(ik, u, side, gap)
    tol = min(max(1e-8, 1e-11 / max(abs(q[3]), 1e-12)), 1e-5) if rounded else 1e-9
    q_ref = np.clip(q + noise, ik.lower, ik.upper)
    T = arm.fk(q)
    # q is a solution at its own q7: some branch there is feasible, and q7 is in the intervals
    assert rounded or ik.solve_batch(T[None], [q[6]])[1].any(), ("no solution at q's own q7", q.tolist())
    ivs = ik.intervals(T)
    assert any(lo - 1e-9 <= q[6] <= hi + 1e-9 for lo, hi in ivs), ("own q7 left out", q.tolist(), ivs)
    s = ik.nearest(T, q_ref)
    F = arm.fk(s)
    assert np.linalg.norm(F[:3, 3] - T[:3, 3]) <= 1e-9 and np.abs(F[:3, :3] - T[:3, :3]).max() <= 1e-9
    assert np.all(s >= ik.lower) and np.all(s <= ik.upper)
    d = float(np.linalg.norm(s - q_ref))
    assert d <= float(np.linalg.norm(q - q_ref)) + tol, (q.tolist(), q_ref.tolist())
    assert d <= dense_min(ik, T, q_ref) + tol, (q.tolist(), q_ref.tolist())


# found by the strategy (u, side, gap, noise), each failing before its fix: a 5e-11 rad window
# round q's own q7 (nearest answered 0.969 away, not 0.01); two grid points 4e-16 apart
# (nearest answered 0.014177, the dense scan 0.014034)
FOUND = {
    "window_of_5e-11": (
        [0.75, 0.75, 0.5, 0.5, 0.5, 0.1875, 0.125], [0, 0, -1, 1, -1, 0, 0],
        [1e-3, 1e-3, 1e-9, 1e-3, 1e-10, 1e-3, 1e-3], [0, 0, 0, 0, 0, 0, 0.01],
    ),
    "grid_points_a_rounding_apart": (
        [0.5, 0.5, 0.6640625, 0.5, 0.5, 0.5, 0.5], [-1, -1, 0, 0, 0, 0, 0],
        [1e-3] * 7, [0, -0.01, 0, 0, -0.01, 0, -0.01],
    ),
}  # fmt: skip


@pytest.mark.xfail(strict=True, reason="open: q2 = 0 (shoulder) and q4 at the elbow's continuum at once")
def test_open_shoulder_and_elbow_continuum(tmp_path):
    """On pybullet's text, q1 = q2 = q3 = q7 = 0, q4 = −1e-5: nearest(T, q) is 1.7e-5 from q.

    q4's upper limit is 0 there. Both continua at once (z3 = z1, and joint 5's axis 1e-5 from
    the shoulder): the arm plane and the split of q1 + q3 are both ill-conditioned; the
    Hypothesis property leaves this family out (q2 within 1e-6 of 0 and q4 within 1e-3 of 0
    on that arm). The closed form at q7 = 0 exactly is 1.7e-5 off in q5 there, at
    q7 = −8e-12 within 2e-10: which of the two nearest evaluates depends on the grid (main's,
    with a pair of grid points under 1e-14 rad apart that this branch merges, reached the good
    one).
    """
    path = tmp_path / "pybullet.urdf"
    path.write_text(_pybullet(Path(robot_urdf("panda_description/urdf/panda.urdf")).read_text()))
    ik = PandaIK(pl.robots.from_urdf(str(path), tip="panda_link8"))
    q = np.array([0.0, 0.0, 0.0, -1e-5, ik.lower[4] + 0.25 * (ik.upper[4] - ik.lower[4]), 0.925, 0.0])
    assert np.linalg.norm(ik.nearest(ik.arm.fk(q), q) - q) <= 1e-8


@pytest.mark.xfail(strict=True, reason="open: q4 on the elbow's continuum, q5 near its limit")
def test_open_elbow_continuum_next_to_a_limit(tmp_path):
    """On pybullet's text, q4 = −1e-10, q5 1e-3 inside its upper limit, q_ref = q − 0.01 in q3.

    nearest answers 0.077 from q_ref, q itself is 0.01 away: on the continuum the arm plane
    is free and the search over it (PandaIK._free_nearest) misses the plane of q.
    """
    path = tmp_path / "pybullet.urdf"
    path.write_text(_pybullet(Path(robot_urdf("panda_description/urdf/panda.urdf")).read_text()))
    ik = PandaIK(pl.robots.from_urdf(str(path), tip="panda_link8"))
    q = ik.lower + 0.5 * (ik.upper - ik.lower)
    q[1], q[3], q[4] = ik.lower[1] + 0.75 * (ik.upper[1] - ik.lower[1]), -1e-10, ik.upper[4] - 1e-3
    q_ref = q - 0.01 * np.eye(7)[2]
    assert np.linalg.norm(ik.nearest(ik.arm.fk(q), q_ref) - q_ref) <= np.linalg.norm(q - q_ref) + 1e-8


@pytest.mark.parametrize("name", sorted(FOUND))
@pytest.mark.parametrize("tip", ["panda_link8", "panda_hand"])
def test_found_cases(name, tip):
    arm = pl.robots.from_urdf(robot_urdf("panda_description/urdf/panda.urdf"), tip=tip)
    check_near_limits((PandaIK(arm), False), tuple(np.array(x, dtype=float) for x in FOUND[name]))


@FAST
@given(case=near_limit_seeds())
def test_nearest_and_intervals_next_to_the_limits(panda, case):
    assume(not open_family(panda[0], case))
    check_near_limits(panda, case)


@pytest.mark.slow
@SLOW
@given(case=near_limit_seeds())
def test_nearest_and_intervals_next_to_the_limits_many(panda, case):
    assume(not open_family(panda[0], case))
    check_near_limits(panda, case)
