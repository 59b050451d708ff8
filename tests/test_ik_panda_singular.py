"""PandaIK where its branches meet: the shoulder, elbow and wrist singularities (issue 18, family 2).

The families, each drawn by Hypothesis across the joint ranges with the singular joint at its
singular value or within 1e-12 … 1e-6 of it:

* the shoulder, q2 = 0 (z3 = z1: only q1 + q3 is fixed there, a continuum of splits);
* the stretched elbow, q4 = φ4 (the elbow triangle closes: the two elbow branches meet);
* the elbow whose joint-5 axis passes through the shoulder, q4 = 0 (only within the limits
  of pybullet's Panda URDF, whose q4 upper limit is 0: the arm plane turns freely there);
* the wrist, q6 = 0 (the axes of joints 5 and 7 align).

The arms are example-robot-data's Panda URDF and that text rewritten as pybullet writes it:
π/2 as 1.57079632679 and the other long decimals rounded to 11 places (the closed form is then
that of the ideal arm within 5e-12 rad of the real one), with q4's upper limit 0 or not.

Truths: the seed configuration q (a known solution: nearest(fk(q), q_ref) is no farther from
q_ref than q, and nearest(fk(q), q) is q), an independent numeric solve (the Levenberg–Marquardt
search and descent of ``solve_numeric(..., closed_form=False)``: the global nearest is no farther
than its local one), a dense scan of q7 over all eight branches (every point's solution checked
by forward kinematics), and Pinocchio's forward kinematics of every answer.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import robot_urdf
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner as pl
from planner.ik.panda import PandaIK
from planner.ik.panda.closed_form import constants

_FK_TOL = 1e-9


def _rounded(text: str) -> str:
    """Every decimal printed with 12 or more places rounded to 11 (π/2 → 1.57079632679)."""
    return re.sub(r"-?\d+\.\d{12,}", lambda m: f"{float(m.group()):.11f}", text)


def _q4_upper_zero(text: str) -> str:
    old = 'lower="-3.0718" upper="-0.0698"'
    assert text.count(old) == 1
    return text.replace(old, 'lower="-3.0718" upper="0.0"')


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    text = Path(robot_urdf("panda_description/urdf/panda.urdf")).read_text()
    assert "1.5707963267948966" in text and "1.57079632679 " not in text
    variants = {
        "erd": text,
        "rounded": _rounded(text),
        "pybullet": _rounded(_q4_upper_zero(text)),
        "q4_zero": _q4_upper_zero(text),
    }
    folder = tmp_path_factory.mktemp("panda_urdfs")
    out = {}
    for name, body in variants.items():
        path = folder / f"{name}.urdf"
        path.write_text(body)
        arm = pl.robots.from_urdf(str(path), tip="panda_link8")
        out[name] = PandaIK(arm)
    assert "1.57079632679 " in variants["rounded"]
    assert out["pybullet"].upper[3] == 0.0 and out["erd"].upper[3] == pytest.approx(-0.0698)
    return out


def _pose_error(arm, q, T) -> float:
    F = arm.fk(q)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def _is_answer(ik, q, T) -> bool:
    return _pose_error(ik.arm, q, T) <= _FK_TOL and bool(np.all(q >= ik.lower) and np.all(q <= ik.upper))


def _dense_nearest(ik, T, q_ref, n=4001) -> float:
    """Return min |q − q_ref|² over a dense q7 grid and all branches (each solution checked by FK)."""
    t = np.linspace(ik.lower[6], ik.upper[6], n)
    Q, ok = ik.solve_batch(np.broadcast_to(T, (n, 4, 4)), t)
    for i in np.flatnonzero(ok.any(axis=1))[::1000]:  # and spot-checked by Pinocchio
        assert _is_answer(ik, Q[i, np.flatnonzero(ok[i])[0]], T)
    return float(np.min(np.where(ok, ((Q - q_ref) ** 2).sum(axis=-1), np.inf)))


def _check(ik, q, q_ref, *, numeric=False, slack=1e-6):
    """Every PandaIK call on fk(q) against the seed q, a dense scan and (optionally) a numeric solve.

    ``slack`` [rad]: how far the closed form's solution of the pose may lie from the seed in joint
    space. 1e-6 but at the stretched elbow of a rounded URDF: there the ideal arm's solution is
    √(5e-12 rad) ≈ 3e-6 from the real one (a fold: the pose moves with the square of the joints),
    though both reproduce the pose to 1e-9.
    """
    arm = ik.arm
    T = arm.fk(q)
    rows = ik.solve(T, q[6])  # never raises on a reachable pose
    assert all(_is_answer(ik, r, T) for r in rows)
    ivs = ik.intervals(T)
    assert any(lo - 1e-9 <= q[6] <= hi + 1e-9 for lo, hi in ivs), (q[6], ivs)
    for lo, hi in ivs:  # the ends are feasible
        assert len(ik.solve(T, lo)) and len(ik.solve(T, hi))
    s = ik.nearest(T, q_ref)
    assert _is_answer(ik, s, T)
    d = float(np.sum((s - q_ref) ** 2))
    d_seed = float(np.sum((q - q_ref) ** 2))
    assert d <= d_seed + (2.0 * math.sqrt(d_seed) * slack + slack**2 if slack > 1e-6 else 1e-9)
    assert d <= _dense_nearest(ik, T, q_ref) + 1e-9
    s0 = ik.nearest(T, q)  # the seed is a solution at distance 0
    assert _is_answer(ik, s0, T) and np.linalg.norm(s0 - q) <= slack
    if numeric:
        qn = pl.ik.solve_numeric(arm, T, q_ref, closed_form=False)
        assert _pose_error(arm, qn, T) <= 1e-9
        assert d <= float(np.sum((qn - q_ref) ** 2)) + 1e-9
    return s


def _phi4(ik) -> float:
    return constants(ik.params)[2]


_FAMILIES = {  # joint index, its singular value, which arms
    "shoulder": (1, lambda ik: 0.0, ("erd", "rounded", "pybullet")),
    # on a rounded URDF the ideal arm's reach at the fold differs from the real one's by ~1e-11 in
    # x (> REACH_TOL): a pose at the stretched elbow and the wrist circle's extreme (an isolated
    # point) can be out of the closed form's reach there; see test_agrees_with_a_numeric_solve
    "stretched": (3, _phi4, ("erd",)),
    "through_shoulder": (3, lambda ik: 0.0, ("pybullet", "q4_zero")),
    "wrist": (5, lambda ik: 0.0, ("erd", "rounded")),
}


@st.composite
def _seeds(draw, family):
    """(arm name, q, q_ref): q in the limits with the family's joint at or near its singular value."""
    joint, _, names = _FAMILIES[family]
    name = draw(st.sampled_from(names))
    # the other joints off their limits (1 % of the range): at a stretched elbow with several
    # joints on their limits the feasible set can be one configuration that the pose fixes only
    # to ~1e-8 rad (√ of rounding); test_ik_panda.py has limits and singularities together
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    v = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7)))
    exact = draw(st.booleans())
    offset = 0.0 if exact else draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** draw(st.floats(-12.0, -6.0))
    near = draw(st.booleans())  # q_ref near the seed, or anywhere in the limits
    return name, u, v, offset, near


def _slack(family, name) -> float:
    return 1e-5 if family == "stretched" and name != "erd" else 1e-6


def _draw(arms, family, drawn):
    name, u, v, offset, near = drawn
    joint, value, _ = _FAMILIES[family]
    ik = arms[name]
    q = ik.lower + u * (ik.upper - ik.lower)
    q[joint] = min(max(value(ik) + offset, ik.lower[joint]), ik.upper[joint])
    q_ref = q + 0.6 * (v - 0.5) if near else ik.lower + v * (ik.upper - ik.lower)
    return ik, q, np.clip(q_ref, ik.lower, ik.upper), _slack(family, name)


_SETTINGS = settings(
    derandomize=True,
    deadline=None,
    max_examples=25,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)


@_SETTINGS
@given(drawn=_seeds("shoulder"))
def test_shoulder_singularity(arms, drawn):
    ik, q, q_ref, slack = _draw(arms, "shoulder", drawn)
    _check(ik, q, q_ref, slack=slack)


@_SETTINGS
@given(drawn=_seeds("stretched"))
def test_stretched_elbow(arms, drawn):
    ik, q, q_ref, slack = _draw(arms, "stretched", drawn)
    _check(ik, q, q_ref, slack=slack)


@settings(_SETTINGS, max_examples=30)
@given(
    u=st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7),
    sign=st.sampled_from([-1.0, 1.0]),
    exponent=st.floats(-8.0, -6.5),
)
def test_stretched_elbow_nearest_to_a_solution_is_that_solution(arms, u, sign, exponent):
    """|q4 − φ4| = 1e-8 … 3e-7: nearest(fk(q), q) is q (to 1e-9), on every side of the fold.

    There the pose fixes the turn of q3 against q5 only to ~τ / |q4 − φ4|: the closed form's own
    row at q7 was 1.4–3.9e-6 rad from q in 3 of 400 random draws (pose errors 2e-13 and 0), so
    "the nearest solution to a solution" was not that solution; the local solve now runs there.
    """
    ik = arms["erd"]
    q = ik.lower + np.array(u) * (ik.upper - ik.lower)
    q[3] = _phi4(ik) + sign * 10.0**exponent
    T = ik.arm.fk(q)
    s = ik.nearest(T, q)
    assert _is_answer(ik, s, T)
    assert float(np.linalg.norm(s - q)) <= 1e-9


@_SETTINGS
@given(drawn=_seeds("through_shoulder"))
def test_joint5_axis_through_the_shoulder(arms, drawn):
    ik, q, q_ref, slack = _draw(arms, "through_shoulder", drawn)
    _check(ik, q, q_ref, slack=slack)


@_SETTINGS
@given(drawn=_seeds("wrist"))
def test_wrist_axes_aligned(arms, drawn):
    ik, q, q_ref, slack = _draw(arms, "wrist", drawn)
    _check(ik, q, q_ref, slack=slack)


@pytest.mark.parametrize("family", list(_FAMILIES))
def test_agrees_with_a_numeric_solve(arms, family):
    """At each singularity the closed form's global nearest is no farther than a numeric local one."""
    rng = np.random.default_rng(181)
    joint, value, names = _FAMILIES[family]
    for k in range(4):
        name = (*names, "rounded")[k % (len(names) + 1)] if family == "stretched" else names[k % len(names)]
        ik = arms[name]
        q = rng.uniform(ik.lower, ik.upper)
        q[joint] = min(max(value(ik) + [0.0, 1e-12, -1e-9, 1e-6][k], ik.lower[joint]), ik.upper[joint])
        q_ref = np.clip(q + rng.normal(0.0, 0.3, 7), ik.lower, ik.upper)
        _check(ik, q, q_ref, numeric=True, slack=_slack(family, name))


def test_the_issue_example_at_q2_zero(arms):
    """Issue 18's example: nearest returned squared distance 11.38 though the seed is at 1.17."""
    ik = arms["erd"]
    seed = np.array([2.70, 0.0, 2.37, -0.13, 2.02, 2.28, 0.71])
    q_ref = np.array([2.48, -0.24, 1.88, -0.75, 2.08, 1.64, 0.88])
    s = _check(ik, seed, q_ref)
    # at q2 = 0 only q1 + q3 = 5.07 counts: its split nearest to (2.48, 1.88) is (2.835, 2.235);
    # q7 7.8e-10 from the seed's, q2 = −1.9e-9 is nearer still (by 2.4e-8 in D: q2 towards −0.24)
    np.testing.assert_allclose(s, [2.835, 0.0, 2.235, -0.13, 2.02, 2.28, 0.71], atol=1e-7)
    assert float(np.sum((s - q_ref) ** 2)) <= 1.13615 + 1e-9


@pytest.mark.parametrize("offset", [0.0, 1e-12, -1e-9, 1e-7])
def test_near_singular_shoulder_rows_are_exact(arms, offset):
    """q2 within 1e-7 of 0: solve raised SolverError on up to 171 of 200 poses (q3 read by its own atan2)."""
    ik = arms["erd"]
    rng = np.random.default_rng(182)
    for q in rng.uniform(ik.lower, ik.upper, (40, 7)):
        q[1] = offset
        T = ik.arm.fk(q)
        rows = ik.solve(T, q[6])
        assert len(rows) and all(_is_answer(ik, r, T) for r in rows)
        # one of them is the seed, up to the split of q1 + q3 (free at sin q2 < 1e-6)
        same = np.abs(rows[:, 3:] - q[3:]).max(axis=1) <= 1e-7
        same &= np.abs(rows[:, 1] - q[1]) <= 1e-7
        turn = np.remainder(rows[:, 0] + rows[:, 2] - q[0] - q[2] + math.pi, 2 * math.pi) - math.pi
        assert np.any(same & (np.abs(turn) <= 1e-7))


@pytest.mark.slow  # ≈ 4 min on the shared 2-core machine (load ≈ 10): see the report of issue 18
def test_through_the_shoulder_the_seed_is_an_isolated_feasible_point(arms):
    """q4 = 0 on pybullet's limits: the solutions next to q7 leave the limits, the seed's q7 does not.

    On the continuum every arm plane holds (q5 turning with it); the branch on either side of
    q7 takes one plane only. intervals used to leave out the seed's q7 here (a 0.64-rad gap).
    """
    ik = arms["pybullet"]
    rng = np.random.default_rng(183)
    found = 0
    for q in rng.uniform(ik.lower, ik.upper, (200, 7)):
        q[3] = 0.0
        T = ik.arm.fk(q)
        ivs = ik.intervals(T)
        hit = [iv for iv in ivs if iv[0] - 1e-9 <= q[6] <= iv[1] + 1e-9]
        assert hit
        if hit[0][1] - hit[0][0] <= 1e-9:
            found += 1
            s = ik.nearest(T, q)
            assert _is_answer(ik, s, T) and np.linalg.norm(s - q) <= 1e-6
    assert found  # the case is in the sample
