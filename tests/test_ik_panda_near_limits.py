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

On pybullet's text, next to its continua (q4 within 1e-12 … 1e-6 of 0, the elbow's; q2 within
1e-6 of 0, the shoulder's; each and both at once), ``nearest`` is checked against q, a numeric
solve and the dense scan to 1e-9 rad (:func:`check_continuum`); with three joints within
1e-12 … 1e-10 of their limits, q's own q7 is in the intervals and q among the solutions
there (:func:`check_own_q7`: the rows corrected onto the real arm).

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
from conftest import dense_min, derandomized, robot_urdf
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

import planner as pl
from planner.errors import NotConverged
from planner.ik import PandaIK

NEAR = (1, 3, 5)  # q2, q4, q6 (one at least next to a limit)
OTHERS = (0, 2, 4, 6)  # q1, q3, q5, q7 (each may be)
FAST = derandomized(15)
SLOW = derandomized(400)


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
    assert d <= dense_min(ik, T, q_ref, ik.lower[6], ik.upper[6], 4001) + tol, (q.tolist(), q_ref.tolist())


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


def _pybullet_ik(tmp_path) -> PandaIK:
    path = tmp_path / "pybullet.urdf"
    path.write_text(_pybullet(Path(robot_urdf("panda_description/urdf/panda.urdf")).read_text()))
    return PandaIK(pl.robots.from_urdf(str(path), tip="panda_link8"))


def test_shoulder_and_elbow_continuum(tmp_path):
    """On pybullet's text, q1 = q2 = q3 = q7 = 0, q4 = −1e-5: nearest(T, q) is q (to 1e-10).

    Both continua at once (z3 = z1, and joint 5's axis 1e-5 from the shoulder): the closed
    form at q7 = 0 was 1.7e-5 off in q5 there (nearest answered 1.7e-5 from q); the local
    solve from q_ref (:mod:`planner.ik.panda.continuum`) polishes it.
    """
    ik = _pybullet_ik(tmp_path)
    q = np.array([0.0, 0.0, 0.0, -1e-5, ik.lower[4] + 0.25 * (ik.upper[4] - ik.lower[4]), 0.925, 0.0])
    assert np.linalg.norm(ik.nearest(ik.arm.fk(q), q) - q) <= 1e-10


def test_elbow_continuum_next_to_a_limit(tmp_path):
    """On pybullet's text, q4 = −1e-10, q5 1e-3 inside its upper limit, q_ref = q − 0.01 in q3.

    q is 0.01 from q_ref; nearest answered 0.077 (on the continuum the arm plane is free,
    and the search over it, PandaIK._free_nearest, missed the plane of q).
    """
    ik = _pybullet_ik(tmp_path)
    q = ik.lower + 0.5 * (ik.upper - ik.lower)
    q[1], q[3], q[4] = ik.lower[1] + 0.75 * (ik.upper[1] - ik.lower[1]), -1e-10, ik.upper[4] - 1e-3
    q_ref = q - 0.01 * np.eye(7)[2]
    assert np.linalg.norm(ik.nearest(ik.arm.fk(q), q_ref) - q_ref) <= np.linalg.norm(q - q_ref) + 1e-10


# on pybullet's text, found by the strategy: (u, side, gap, noise) and what nearest answered
# before the local solve next to the limits (q itself at distance 0)
FOUND_ROUNDED = {
    "q6_q7_at_upper": (
        [0.5, 0.75, 0.25, 0.8515625, 0.75, 0.5, 0.5], [0, 0, 0, 0, 0, 1, 1],
        [1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-10, 1e-11], [0.0] * 7,
    ),  # 0.353
    "q2_zero_q6_q7_at_upper": (
        [0.5, 0.5, 0.25, 0.8515625, 0.75, 0.5, 0.5], [0, 0, 0, 0, 0, 1, 1],
        [1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-10, 1e-11], [0.0] * 7,
    ),  # 0.354
    "q2_q5_at_limits": (
        [0.5, 0.5, 0.375, 0.8485975, 0.5, 0.5, 0.5], [0, 1, 0, 0, -1, 0, 0],
        [1e-3, 1e-10, 1e-3, 1e-3, 1e-11, 1e-3, 1e-3], [0.0] * 7,
    ),  # 5.82
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(FOUND_ROUNDED))
def test_found_on_the_rounded_text(tmp_path, name):
    """nearest(T, q) is q (to 1e-10) at the cases of FOUND_ROUNDED: the local solve next to the limits."""
    ik = _pybullet_ik(tmp_path)
    q = seed_configuration(ik, *(np.array(x, dtype=float) for x in FOUND_ROUNDED[name][:3]))
    assert np.linalg.norm(ik.nearest(ik.arm.fk(q), q) - q) <= 1e-10


def test_q2_q3_at_lower_limits_next_to_the_elbow_continuum(tmp_path):
    """The answer of nearest is no farther from q_ref than q (to 1e-6, the tolerance at q4 = −1e-5).

    On pybullet's text, q2 and q3 1e-7 and 1e-6 inside their lower limits, q4 = −1e-5 (next to
    the elbow's continuum), q_ref = q + 1 rad in q3: the feasible window round q's q7 is
    1.8e-7 rad wide, and q3, q5 turn by 0.08 rad across it. It lay in a cell between two of
    the elbow event's tan-spaced points over which q3 and q5 turned by 0.84 rad (the points
    are merged after the subdivision), where the hidden-window test's chord rates put its span
    past the window: nearest answered 1.568 against q's 1.0. The cells next to the continua's
    points are now subdivided once they are merged (:func:`planner.ik.panda.intervals.scan`).
    """
    ik = _pybullet_ik(tmp_path)
    u = np.array([0.5, 0.5, 0.5, 0.5, 0.828125, 0.125, 0.6171875])
    q = seed_configuration(
        ik, u, np.array([0, -1, -1, 1, 0, 0, 0]), np.array([1e-3, 1e-7, 1e-6, 1e-5, 1e-3, 1e-3, 1e-3])
    )
    q_ref = np.clip(q + np.eye(7)[2], ik.lower, ik.upper)
    assert np.linalg.norm(ik.nearest(ik.arm.fk(q), q_ref) - q_ref) <= np.linalg.norm(q - q_ref) + 1e-6


@st.composite
def lower_limits_by_the_elbow_seeds(draw):
    """Draw (u (7,), low (7,), gap (7,), q4, step): the class of the case above.

    q2 and q3 ``gap`` = 10^[−8, −5] rad inside their lower limits and maybe one of q1, q5, q6
    too (low 1, else 0), q4 = −10^[−7, −4] (next to the elbow's continuum on pybullet's text),
    the other joints at u ∈ [0.05, 0.95] of their ranges; q_ref = q + step in q3, step ∈ [0.3,
    1] rad (into its range). Seeded samples of this family (300, the kernel before the cells
    round the continua's points were subdivided): nearest farther than q or than a window's
    own search on 4, none after.
    """
    u = np.array(draw(st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7)))
    low = np.zeros(7, dtype=int)
    low[[1, 2]] = 1
    extra = draw(st.sampled_from([None, 0, 4, 5]))
    if extra is not None:
        low[extra] = 1
    gap = 10.0 ** np.array(draw(st.lists(st.floats(-8.0, -5.0), min_size=7, max_size=7)))
    q4 = -(10.0 ** draw(st.floats(-7.0, -4.0)))
    return u, low, gap, q4, draw(st.floats(0.3, 1.0))


def check_windows(ik, q, q_ref) -> None:
    """Check nearest(fk(q), q_ref) against q, the intervals' windows searched alone and a dense scan.

    q's own q7 lies in ``intervals(T)`` (where q's joints are farther from their limits than
    the closed form's error there, 1e-11/|q4| on the rounded text); the answer reproduces T
    (Pinocchio's FK, 1e-9), is within the limits, and is no farther from q_ref than q, than
    the nearest solution within each interval narrower than 1e-3 rad found by the search
    restricted to it (its grid 200 cells across the interval: ``PandaIK._window_nearest``),
    nor than any solution of the dense q7 scan (4001 points), to max(1e-8, 1e-11/|q4|) rad (at
    most 1e-5: the closed form's error next to the elbow's continuum on the rounded text,
    :func:`check_near_limits`).
    """
    T = ik.arm.fk(q)
    tol = min(max(1e-8, 1e-11 / max(abs(q[3]), 1e-12)), 1e-5)
    ivs = ik.intervals(T)
    inside = np.delete(np.minimum(q - ik.lower, ik.upper - q), 3).min()
    if inside >= 1e-11 / abs(q[3]):
        assert any(lo - 1e-9 <= q[6] <= hi + 1e-9 for lo, hi in ivs), ("own q7 left out", q.tolist(), ivs)
    s = ik.nearest(T, q_ref)
    F = ik.arm.fk(s)
    assert np.linalg.norm(F[:3, 3] - T[:3, 3]) <= 1e-9 and np.abs(F[:3, :3] - T[:3, :3]).max() <= 1e-9
    assert np.all(s >= ik.lower) and np.all(s <= ik.upper)
    d = float(np.linalg.norm(s - q_ref))
    assert d <= float(np.linalg.norm(q - q_ref)) + tol, ("farther than q", q.tolist(), q_ref.tolist())
    for lo, hi in ivs:
        if hi - lo < 1e-3:
            w = ik._window_nearest(T, q_ref, None, (lo, hi), 200)
            assert w is None or d <= float(np.linalg.norm(w - q_ref)) + tol, ("window", lo, hi, q.tolist())
    assert d <= dense_min(ik, T, q_ref, ik.lower[6], ik.upper[6], 4001) + tol, (q.tolist(), q_ref.tolist())


@settings(FAST, max_examples=40)
@given(case=lower_limits_by_the_elbow_seeds())
def test_lower_limits_next_to_the_elbow_continuum(pybullet_ik, case):
    """On pybullet's text, q2 and q3 (maybe q1, q5 or q6) on their lower limits, q4 −1e-7 … −1e-4.

    :func:`check_windows` (the class of test_q2_q3_at_lower_limits_next_to_the_elbow_continuum).
    """
    u, low, gap, q4, step = case
    ik = pybullet_ik
    q = seed_configuration(ik, u, -low, gap)
    q[3] = q4
    check_windows(ik, q, np.clip(q + step * np.eye(7)[2], ik.lower, ik.upper))


@pytest.mark.slow
@SLOW
@given(case=lower_limits_by_the_elbow_seeds())
def test_lower_limits_next_to_the_elbow_continuum_many(pybullet_ik, case):
    test_lower_limits_next_to_the_elbow_continuum.hypothesis.inner_test(pybullet_ik, case)


def test_own_q7_with_q2_and_q5_at_limits(tmp_path):
    """On pybullet's text, FOUND_ROUNDED["q2_q5_at_limits"]: q's own q7 = 0 is in the intervals.

    q2 1e-10 inside its upper limit, q5 1e-11 inside its lower: the closed form of the ideal
    arm put q5 3.7e-10 over its limit at q7 = 0, so ``intervals`` was [(−0.10130, −0.10114)]
    and ``solve(T, 0)`` empty; the row corrected onto the real arm (:mod:`.correction`) is q.
    """
    ik = _pybullet_ik(tmp_path)
    q = seed_configuration(ik, *(np.array(x, dtype=float) for x in FOUND_ROUNDED["q2_q5_at_limits"][:3]))
    check_own_q7(ik, q, reference=True)


def test_rows_next_to_a_limit_are_corrected_onto_the_rounded_arm(tmp_path):
    """On pybullet's text the rows within 1e-6 of a limit reproduce the pose on the real arm.

    FOUND_ROUNDED["q2_q5_at_limits"] at its own q7: q's branch has |M_b| < BAND, so its row is
    corrected (:mod:`planner.ik.panda.correction`); by Pinocchio's forward kinematics it
    reproduces T to 1e-14 (the ideal arm's row: 5.5e-12, 7.5e-10 rad off q), is q to 1e-12, and the
    compiled and NumPy evaluations agree to 1e-12. example-robot-data's Panda is on the ideal
    structure (no correction); pybullet's is not.
    """
    from planner.ik.panda.closed_form import flange
    from planner.ik.panda.intervals import evaluate

    ik = _pybullet_ik(tmp_path)
    assert ik.params.chain is not None
    exact = PandaIK(pl.robots.from_urdf(robot_urdf("panda_description/urdf/panda.urdf"), tip="panda_link8"))
    assert exact.params.chain is None
    q = seed_configuration(ik, *(np.array(x, dtype=float) for x in FOUND_ROUNDED["q2_q5_at_limits"][:3]))
    T = ik.arm.fk(q)
    R7, P7 = flange(ik.params, T)
    rows, M = evaluate(ik.params, R7, P7, np.array([q[6]]))
    b = int(np.argmin(np.abs(rows[0] - q).max(axis=1)))
    assert 0.0 <= M[0, b] < 1e-6 and np.abs(rows[0, b] - q).max() <= 1e-12
    F = ik.arm.fk(rows[0, b])
    assert np.abs(F[:3] - T[:3]).max() <= 1e-14
    if ik.compiled:  # (PLANNER_COMPILE=0: the NumPy path only)
        crows, cM = ik._c.evaluate(R7, P7, np.array([q[6]]))
        assert np.abs(crows[0, b] - rows[0, b]).max() <= 1e-12 and abs(cM[0, b] - M[0, b]) <= 1e-12


@st.composite
def rounded_limit_seeds(draw):
    """Draw (u (7,), side (7,), gap (7,)): three of q1 … q6 within 10^[−12, −10] rad of a limit.

    u ∈ [0.02, 0.98]⁷ the position in each range (see :func:`seed_configuration`), side ±1 for
    the joints next to a limit (0 for the others), gap [rad] their distance inside it. Seeds
    next to the continua (|sin q2| < 1e-3, |q4| < 1e-2) are left out: there the closed form
    is ill-conditioned and :func:`check_continuum` holds.
    """
    u = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    joints = draw(st.lists(st.integers(0, 5), min_size=3, max_size=3, unique=True))
    side = np.zeros(7, dtype=int)
    side[joints] = draw(st.lists(st.sampled_from([-1, 1]), min_size=len(joints), max_size=len(joints)))
    gap = 10.0 ** np.array(draw(st.lists(st.floats(-12.0, -10.0), min_size=7, max_size=7)))
    return u, side, gap


@settings(FAST, max_examples=150)
@given(case=rounded_limit_seeds())
def test_own_q7_next_to_limits_on_the_rounded_text(pybullet_ik, case):
    """On pybullet's text, three joints within 1e-12 … 1e-10 of their limits: q's own q7 is feasible.

    The ideal arm's rows are ~1e-10 off the real arm's there (rounded constants), more than
    such a joint's distance to its limit (before the correction, 1 in 20 of these seeds lost q
    at its own q7): :func:`check_own_q7`, compiled and NumPy.
    """
    ik = pybullet_ik
    q = seed_configuration(ik, *case)
    assume(abs(math.sin(q[1])) >= 1e-3 and abs(q[3]) >= 1e-2)
    check_own_q7(ik, q)


@pytest.mark.slow
@SLOW
@given(case=rounded_limit_seeds())
def test_own_q7_next_to_limits_on_the_rounded_text_many(pybullet_ik, case):
    """:func:`test_own_q7_next_to_limits_on_the_rounded_text` with the NumPy reference's intervals too."""
    q = seed_configuration(pybullet_ik, *case)
    assume(abs(math.sin(q[1])) >= 1e-3 and abs(q[3]) >= 1e-2)
    check_own_q7(pybullet_ik, q, reference=True)


def check_own_q7(ik, q, *, reference: bool = False) -> None:
    """Check q's own q7 in ``intervals(fk(q))`` and q among ``solve(fk(q), q7)`` (to 1e-8 rad).

    Compiled and by the NumPy reference's ``solve``; with ``reference`` also the reference's
    intervals, which must equal the compiled ones (ends to 1e-9 rad).
    """
    T = ik.arm.fk(q)
    ivs = ik.intervals(T)
    assert any(lo - 1e-9 <= q[6] <= hi + 1e-9 for lo, hi in ivs), ("own q7 left out", q.tolist(), ivs)
    for solver in (ik, ik.reference()):
        rows = solver.solve(T, q[6])
        assert rows.size and np.abs(rows - q).max(axis=1).min() <= 1e-8, ("q not solved", q.tolist(), rows)
    if reference:
        ref = ik.reference().intervals(T)
        assert any(lo - 1e-9 <= q[6] <= hi + 1e-9 for lo, hi in ref), ("own q7 left out", q.tolist(), ref)
        a, b = np.array(ivs), np.array(ref)
        assert a.shape == b.shape and np.abs(a - b).max() <= 1e-9, (ivs, ref)


@st.composite
def continuum_seeds(draw):
    """Draw (u (7,), q2 or None, q4 or None, noise (7,)) for one continuum on pybullet's text.

    Either the elbow's, q4 = −10^[−12, −6] (the continuum is q4 = 0, its upper limit) with
    |q2| ≥ 0.17; or the shoulder's, q2 = ±10^[−12, −6] or exactly 0, with q4 ≤ −0.15 (u the
    position in each range, in [0.05, 0.95]); the noise 0 or at 0.01, 0.05, 0.3 rad per joint.
    Both at once: :func:`both_continua_seeds`.
    """
    u = np.array(draw(st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7)))
    q2 = q4 = None
    if draw(st.booleans()):
        q4 = -(10.0 ** draw(st.floats(-12.0, -6.0)))
        u[1] = draw(st.sampled_from([0.05, 0.55])) + draw(st.floats(0.0, 0.4))
    else:
        q2 = draw(st.sampled_from([-1.0, 0.0, 1.0])) * 10.0 ** draw(st.floats(-12.0, -6.0))
    scale = draw(st.sampled_from((0.0, 0.01, 0.05, 0.3)))
    noise = scale * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)))
    return u, q2, q4, noise


@pytest.fixture(scope="module")
def pybullet_ik(tmp_path_factory):
    return _pybullet_ik(tmp_path_factory.mktemp("pybullet"))


@settings(FAST, max_examples=40)
@given(case=continuum_seeds())
def test_nearest_at_the_continua_on_the_rounded_text(pybullet_ik, case):
    """At q4 within 1e-12 … 1e-6 of the elbow's continuum (and q2 within 1e-6 of 0, or free).

    nearest(T, q_ref) reproduces T by Pinocchio's FK, is within the limits, and is no
    farther from q_ref (to 1e-9 rad) than q, than a numeric solve from q_ref
    (``solve_numeric``, closed_form=False, to 1e-12: at both continua at once the
    distance gained grows like the square root of the pose error allowed, 5e-5 rad at
    1e-10), nor than any solution of the dense q7 scan.
    """
    ik = pybullet_ik
    u, q2, q4, noise = case
    q = ik.lower + u * (ik.upper - ik.lower)
    q[1] = q[1] if q2 is None else q2
    q[3] = q[3] if q4 is None else q4
    check_continuum(ik, q, np.clip(q + noise, ik.lower, ik.upper))


@pytest.mark.slow
@SLOW
@given(case=continuum_seeds())
def test_nearest_at_the_continua_on_the_rounded_text_many(pybullet_ik, case):
    test_nearest_at_the_continua_on_the_rounded_text.hypothesis.inner_test(pybullet_ik, case)


# both continua at once (q2 = 0, q4 = −1e-6), q_ref off q by 0.01 in some joints (found by the
# strategy): nearest's distance to q_ref was 0.014141459 against the numeric solve's
# 0.014141293 (the descent stopped at a pose error of 5e-13, the numeric solve at 1e-12), and
# 0.017366 against q's 0.017321 (the descent left q1 + q3 split 1.8e-3 apart); q4 = −1.7e-7
# with 0.3 rad of noise (a seeded sample, not the strategy): the closed form's feasible q7 there
# is a window 1e-7 wide inside one scan cell and the aligned starts' polishes stall at q4 = 0,
# its limit: nearest answered 1.2317 against q's 0.5914 (now the search in the aligned window)
BOTH_CONTINUA = {
    "q5_q7_off": ([0.0, 0.0, 0.0, -1e-6, -1.44865, 1.8675, 0.0], [0, 0, 0, 0, 0.01, 0, 0.01]),
    "q2_q5_q7_off": ([0.0, 0.0, 0.0, -1e-6, -1.44865, 1.8675, 0.0], [0, 0.01, 0, 0, 0.01, 0, 0.01]),
    "window_of_1e-7": (
        [-0.5958688646591277, 0.0, 0.13880142837684684, -1.6928718516780438e-07, 2.136434385223247,
         0.7159269380964233, -0.3229836055499429],
        [-0.29768809516, 0.23710004094, -0.19339624243, -0.05282965412, 0.21827249445, -0.2954561201,
         0.17261380461],
    ),
}  # fmt: skip


@st.composite
def both_continua_seeds(draw):
    """Draw (u (7,), q2, q4, noise (7,)): both continua at once on pybullet's text.

    q2 = ±10^[−12, −6] or exactly 0 and q4 = −10^[−12, −6] (the axes of joints 1, 3 and 5
    within that of one line), u ∈ [0.05, 0.95]⁷ the position of the other joints in their
    ranges, the noise 0 or at 0.01, 0.05, 0.3 rad per joint.
    """
    u = np.array(draw(st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7)))
    q2 = draw(st.sampled_from([-1.0, 0.0, 1.0])) * 10.0 ** draw(st.floats(-12.0, -6.0))
    q4 = -(10.0 ** draw(st.floats(-12.0, -6.0)))
    scale = draw(st.sampled_from((0.0, 0.01, 0.05, 0.3)))
    noise = scale * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7)))
    return u, q2, q4, noise


@settings(FAST, max_examples=30)
@given(case=both_continua_seeds())
def test_nearest_at_both_continua_on_the_rounded_text(pybullet_ik, case):
    """Both continua at once, q_ref = q + noise: :func:`check_continuum`.

    The closed form picks an arbitrary member of the nearly free family of (q1, q3, q5)
    there; the local solve's aligned start and free sums (:mod:`planner.ik.panda.continuum`)
    find q's (before them nearest answered up to 0.96 rad farther than q on 1 in 10).
    """
    ik = pybullet_ik
    u, q2, q4, noise = case
    q = ik.lower + u * (ik.upper - ik.lower)
    q[1], q[3] = q2, q4
    check_continuum(ik, q, np.clip(q + noise, ik.lower, ik.upper))


@settings(FAST, max_examples=60)
@given(case=both_continua_seeds())
@example(
    case=(
        np.array([0.8869797011693914, 0.19557783566702502, 0.3396394269430179, 0.39096484636660717,
                  0.415761134639971, 0.5229499385914824, 0.7885898115955893]),
        -9.694345849078172e-07, -3.401594606056007e-08, np.zeros(7),
    )
)  # fmt: skip
def test_aligned_window_holds_the_seeds_q7(pybullet_ik, case):
    """Both continua at once: q's own q7 lies in the aligned window of fk(q), well inside.

    The window (``ContinuumRefiner.aligned_window``) is where nearest also runs the closed-form
    search; the seed q is a solution there, so its q7 must be in it (within the middle half:
    the window's width is no knife-edge). The example (a seeded sample) was 1.45 half-widths
    out of the window as first written (q7* ± (4 g / |a7| + 1e-6)): q2 = −9.7e-7 moves the
    wrist centre off W* by more than the gap says.
    """
    ik = pybullet_ik
    u, q2, q4, _ = case
    q = ik.lower + u * (ik.upper - ik.lower)
    q[1], q[3] = q2, q4
    window = ik._refiner.aligned_window(ik.arm.fk(q))
    assert window is not None, q.tolist()
    lo, hi = window
    assert abs(q[6] - 0.5 * (lo + hi)) <= 0.25 * (hi - lo), (q.tolist(), window)


@pytest.mark.slow
@SLOW
@given(case=both_continua_seeds())
def test_nearest_at_both_continua_on_the_rounded_text_many(pybullet_ik, case):
    test_nearest_at_both_continua_on_the_rounded_text.hypothesis.inner_test(pybullet_ik, case)


@pytest.mark.parametrize("name", sorted(BOTH_CONTINUA))
def test_both_continua_with_noise(pybullet_ik, name):
    """On pybullet's text, q2 = 0 and q4 = −1e-6 at once, q_ref off q: :func:`check_continuum`.

    The local solve re-splits q1 + q3 nearest to q_ref and descends to the pose error of the
    numeric solve (:mod:`planner.ik.panda.continuum`).
    """
    q, noise = (np.array(x) for x in BOTH_CONTINUA[name])
    check_continuum(pybullet_ik, q, np.clip(q + noise, pybullet_ik.lower, pybullet_ik.upper))


def check_continuum(ik, q, q_ref) -> None:
    """Check nearest(fk(q), q_ref) against q, a numeric solve and the dense scan (1e-9 rad).

    The numeric solve (``solve_numeric`` from q_ref, 5 restarts) is left out where it does not
    converge (NotConverged: at both continua at once, where its Jacobian has two nearly equal
    columns).
    """
    T = ik.arm.fk(q)
    s = ik.nearest(T, q_ref)
    F = ik.arm.fk(s)
    assert np.linalg.norm(F[:3, 3] - T[:3, 3]) <= 1e-9 and np.abs(F[:3, :3] - T[:3, :3]).max() <= 1e-9
    assert np.all(s >= ik.lower) and np.all(s <= ik.upper)
    d = float(np.linalg.norm(s - q_ref))
    assert d <= float(np.linalg.norm(q - q_ref)) + 1e-9, (q.tolist(), q_ref.tolist(), d)
    try:  # at both continua at once the numeric solve from q_ref may not converge to 1e-12
        n = pl.ik.solve_numeric(ik.arm, T, q_ref, closed_form=False, tol=1e-12, restarts=5)
    except NotConverged:
        n = q
    assert d <= float(np.linalg.norm(n - q_ref)) + 1e-9, (q.tolist(), q_ref.tolist(), d)
    scan = dense_min(ik, T, q_ref, ik.lower[6], ik.upper[6], 4001)
    assert d <= scan + 1e-9, (q.tolist(), q_ref.tolist(), d)


@pytest.mark.parametrize("name", sorted(FOUND))
@pytest.mark.parametrize("tip", ["panda_link8", "panda_hand"])
def test_found_cases(name, tip):
    arm = pl.robots.from_urdf(robot_urdf("panda_description/urdf/panda.urdf"), tip=tip)
    check_near_limits((PandaIK(arm), False), tuple(np.array(x, dtype=float) for x in FOUND[name]))


@FAST
@given(case=near_limit_seeds())
def test_nearest_and_intervals_next_to_the_limits(panda, case):
    check_near_limits(panda, case)


@pytest.mark.slow
@SLOW
@given(case=near_limit_seeds())
def test_nearest_and_intervals_next_to_the_limits_many(panda, case):
    check_near_limits(panda, case)
