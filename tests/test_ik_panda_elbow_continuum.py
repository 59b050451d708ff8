"""PandaIK.intervals at the elbow's continuum: q4 at or within 1e-12 … 1e-6 below pybullet's upper limit 0.

At q4 = 0 joint 5's axis passes through the shoulder and, where also z6 ⟂ Ŵ, every arm plane
holds: over a q7 band of ~2e-9 rad round that point the closed form takes, per point, the plane
of the largest margin, a choice among near-ties that turns the joints by radians between points
1e-12 rad apart. The subdivision read those turns as bends and split the band 16-fold per round:
on example-robot-data's Panda with q4's upper limit 0, q4 = 0 and the other joints 1 % above
their lower limits, ``intervals`` evaluated the branches at 176,162 q7 values (7.9 s compiled;
the NumPy reference did not finish in 10 minutes), 25,266 on 24 seeded poses of this family.

The family (Hypothesis): that arm and pybullet's text of it (long decimals to 11 places), q4 = 0
or −10^[−12, −6], the other joints at 1 or 2 % of their ranges from a limit or anywhere within
1 … 99 %. Truths: q itself (its own q7 lies in the intervals), a dense scan of q7 (4001 values
over the range and 201 within 1e-6 of q's own, every branch by ``solve_batch``): a feasible q7
there whose row Pinocchio's forward kinematics confirms (1e-9, within the limits) lies in the
intervals; and every q7 sampled in a returned interval (its ends and 15 between) has a solution
that reproduces T by Pinocchio's forward kinematics within the limits. The work is bounded by
the compiled search's evaluation counter, and the NumPy reference's (``Scan.evaluations``) on
the pose above, never by a timing. The band's cells are not searched for windows, so where the
scan meets it (always at q4 = 0: ψ exists there only on the continuum) the intervals are marked
approximate.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import derandomized, robot_urdf
from hypothesis import assume, example, given
from hypothesis import strategies as st

import planner as pl
from planner.ik.panda import PandaIK
from planner.ik.panda import closed_form as cf

_FK_TOL = 1e-9
_EVALUATIONS = 4000  # compiled, per intervals call: at most 1,725 on the seeded family (25,266 before)
_REFERENCE_EVALUATIONS = 8000  # NumPy, the pose of the module docstring: 5,535


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    text = Path(robot_urdf("panda_description/urdf/panda.urdf")).read_text()
    old = 'lower="-3.0718" upper="-0.0698"'
    assert text.count(old) == 1
    text = text.replace(old, 'lower="-3.0718" upper="0.0"')
    folder = tmp_path_factory.mktemp("panda_q4_zero")
    out = {}
    for name, body in (
        ("exact", text),
        ("pybullet", re.sub(r"-?\d+\.\d{12,}", lambda m: f"{float(m.group()):.11f}", text)),
    ):
        path = folder / f"{name}.urdf"
        path.write_text(body)
        ik = PandaIK(pl.robots.from_urdf(str(path), tip="panda_link8"))
        assert ik.upper[3] == 0.0 and ik.params.elbow_singular
        out[name] = ik
    return out


def _is_answer(ik, q, T) -> bool:
    F = ik.arm.fk(q)
    err = max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))
    return err <= _FK_TOL and bool(np.all(q >= ik.lower) and np.all(q <= ik.upper))


def _inside(x: float, ivs, tol: float = 1e-9) -> bool:
    return any(lo - tol <= x <= hi + tol for lo, hi in ivs)


def _check_intervals(ik, q, ivs) -> None:
    """The intervals of T = fk(q) against q, the dense scan and samples inside them (module docstring)."""
    T = ik.arm.fk(q)
    assert _inside(q[6], ivs), ("own q7 left out", q.tolist(), ivs)
    t = np.concatenate([np.linspace(ik.lower[6], ik.upper[6], 4001), q[6] + np.linspace(-1e-6, 1e-6, 201)])
    t = t[(t >= ik.lower[6]) & (t <= ik.upper[6])]
    Q, ok = ik.solve_batch(np.repeat(T[None], t.size, axis=0), t)
    for i in np.flatnonzero(ok.any(axis=1)):
        if not _inside(t[i], ivs):
            found = [r for r in Q[i][ok[i]] if _is_answer(ik, r, T)]
            assert not found, ("feasible q7 left out", q.tolist(), t[i])
    for lo, hi in ivs:
        for x in np.linspace(lo, hi, 17):
            rows = ik.solve(T, x)
            assert len(rows) and all(_is_answer(ik, r, T) for r in rows), ("no answer inside", q.tolist(), x)


@derandomized(40)
@given(
    name=st.sampled_from(["exact", "pybullet"]),
    u=st.lists(st.sampled_from([0.01, 0.02, 0.98, 0.99]) | st.floats(0.01, 0.99), min_size=7, max_size=7),
    q4=st.just(0.0) | st.floats(-12.0, -6.0).map(lambda e: -(10.0**e)),
)
def test_intervals_at_the_elbow_continuum_bounded_and_checked(arms, name, u, q4):
    ik = arms[name]
    if not ik.compiled:
        pytest.skip("the evaluation counter is the compiled search's (PLANNER_COMPILE=0 or no compiler)")
    q = ik.lower + np.array(u) * (ik.upper - ik.lower)
    q[3] = q4
    T = ik.arm.fk(q)
    before = ik._c.evaluations()
    ivs = ik.intervals(T)
    work = ik._c.evaluations() - before
    assert work <= _EVALUATIONS, (work, q.tolist())
    _check_intervals(ik, q, ivs)
    if q4 == 0.0:
        assert getattr(ivs, "approximate", False), q.tolist()


def test_the_reference_at_the_elbow_continuum_is_bounded_and_agrees(arms):
    """The module docstring's pose by the NumPy reference: its work is counted, its intervals checked.

    With the compiled search too, the two agree (ends to 1e-9 rad).
    """
    ik = arms["exact"]
    q = ik.lower + 0.01 * (ik.upper - ik.lower)
    q[3] = 0.0
    T = ik.arm.fk(q)
    sc = ik.reference().scan(T)
    assert sc.evaluations <= _REFERENCE_EVALUATIONS, sc.evaluations
    assert sc.approximate
    ivs = sc.intervals()
    _check_intervals(ik, q, ivs)
    if ik.compiled:
        before = ik._c.evaluations()
        compiled = ik.intervals(T)
        assert ik._c.evaluations() - before <= _EVALUATIONS
        assert compiled.approximate and "continuum" in compiled.source
        a, b = np.array(compiled), np.array(ivs)
        assert a.shape == b.shape and np.abs(a - b).max() <= 1e-9, (compiled, ivs)


def _dense_planes_min(ik, R7, P7, t: float, b: int, q_ref) -> float:
    """Return min D over 10,001 arm planes ψ of branch b's flip at q7 = t, each row split as nearest does.

    The truth of ``PandaIK._free_nearest``: a row whose |sin q2| < SINGULAR_SPLIT has q1 + q3
    split nearest to q_ref (``split_shoulders``, held to a dense scan of the splits below), a
    row outside the limits (beyond LIMIT_TOL) does not count, the rest are clipped.
    """
    p = ik.params
    rows = cf.free_plane_rows(p, R7, P7, t, b // 4, np.linspace(-np.pi, np.pi, 10001))[:, b % 2]
    i = np.flatnonzero(np.abs(np.sin(rows[:, 1])) < cf.SINGULAR_SPLIT)
    q1, q3, fits = cf.split_shoulders(p, rows[i, 0] + rows[i, 2], q_ref)
    rows[i[fits], 0], rows[i[fits], 2] = q1[fits], q3[fits]
    inside = (cf.joint_margins(p, rows) + cf.LIMIT_TOL >= 0).all(axis=1)
    d = ((np.clip(rows, ik.lower, ik.upper) - q_ref) ** 2).sum(axis=1)
    return float(d[inside].min()) if inside.any() else np.inf


@derandomized(10)
@given(
    name=st.sampled_from(["exact", "pybullet"]),
    u=st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7),
    q2=st.just(0.0) | st.builds(lambda s, e: s * 10.0**e, st.sampled_from([-1.0, 1.0]), st.floats(-12, -7)),
    noise=st.lists(st.floats(-0.05, 0.05), min_size=7, max_size=7),
)
def test_free_plane_nearest_at_both_continua_is_the_dense_planes_nearest(arms, name, u, q2, noise):
    """q2 within 1e-7 of 0 and q4 = 0: the NumPy search's free-plane rows at q's own q7.

    At both continua the rows of the nearest arm planes have a singular shoulder; their q1 + q3
    must be split nearest to q_ref before D is compared (as ``q7_search.c``'s ``free_dist``
    does): the NumPy search split a copy of the rows (the split was lost). Every row found is
    checked against the dense ψ scan (its D no larger, to 1e-9) and Pinocchio's forward kinematics.
    """
    ik = arms[name].reference()
    q = ik.lower + np.array(u) * (ik.upper - ik.lower)
    q[1], q[3] = q2, 0.0
    T = ik.arm.fk(q)
    q_ref = np.clip(q + np.array(noise), ik.lower, ik.upper)
    R7, P7 = cf.flange(ik.params, T)
    t = np.array([q[6]])
    checked = 0
    for b in range(8):
        g = cf.elbow_g(ik.params, R7, P7, t, b // 4)[1]
        if not np.hypot(g[0, 0], g[0, 1]) < cf.ELBOW_CONTINUUM:
            continue
        rows, ok = ik._free_nearest(T, R7, P7, t, b, q_ref, np.ones(7))
        truth = _dense_planes_min(ik, R7, P7, float(t[0]), b, q_ref)
        if ok[0]:
            d = float(np.sum((rows[0] - q_ref) ** 2))
            assert d <= truth + 1e-9, (b, d, truth, q.tolist(), q_ref.tolist())
            assert _is_answer(ik, rows[0], T), (b, q.tolist())
            checked += 1
    assume(checked)


@derandomized(60)
@given(
    totals=st.lists(st.floats(-12.0, 12.0), min_size=1, max_size=20),
    ref=st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7),
    w=st.tuples(st.floats(0.0, 4.0), st.floats(0.0, 4.0)),
)
def test_split_shoulders_is_the_nearest_split_of_each_total(arms, totals, ref, w):
    """split_shoulders (many totals at once) against a dense scan of the splits and split_shoulder.

    Truth: for q1 + q3 ≡ total (mod 2π) within both limits, the least w1 (q1 − r1)² + w3 (q3 − r3)²
    over 2,001 q1 on each line's segment; the result is within the limits, keeps the total, is
    no farther (to 1e-12), and equals the one-total split_shoulder.
    """
    p = arms["exact"].params
    weights = np.array([w[0], 1.0, w[1], 1.0, 1.0, 1.0, 1.0])
    q_ref = np.array(ref)
    q1, q3, fits = cf.split_shoulders(p, np.array(totals), q_ref, weights)
    w1, w3 = (w[0], w[1]) if w[0] + w[1] > 0 else (1.0, 1.0)
    for total, a1, a3, fit in zip(totals, q1, q3, fits, strict=True):
        one = cf.split_shoulder(p, total, q_ref, weights)
        assert fit == (one is not None)
        best = np.inf
        for k in range(-3, 4):
            t = total + 2.0 * np.pi * k
            lo, hi = max(p.lower[0], t - p.upper[2]), min(p.upper[0], t - p.lower[2])
            if lo <= hi:
                x = np.linspace(lo, hi, 2001)
                best = min(best, float(np.min(w1 * (x - ref[0]) ** 2 + w3 * (t - x - ref[2]) ** 2)))
        assert fit == np.isfinite(best)
        if fit:
            assert (a1, a3) == one
            assert p.lower[0] <= a1 <= p.upper[0] and p.lower[2] <= a3 <= p.upper[2]
            assert abs(math.remainder(a1 + a3 - total, 2.0 * np.pi)) <= 1e-12
            assert w1 * (a1 - ref[0]) ** 2 + w3 * (a3 - ref[2]) ** 2 <= best + 1e-12


@derandomized(10)
@given(
    u=st.lists(st.sampled_from([0.005, 0.995]) | st.floats(0.01, 0.99), min_size=7, max_size=7),
    q4=st.floats(-12.0, -6.0).map(lambda e: -(10.0**e)),
)
@example(
    u=[0.995, 0.5345399999613429, 0.8496131524892203, 0.09766910906325425, 0.7713298812002247, 0.995,
       0.24358292183081934],
    q4=-5.898367420110658e-10,
)  # fmt: skip
def test_solve_at_the_seeds_q7_next_to_the_elbow_continuum(arms, u, q4):
    """On pybullet's text, q4 within 1e-12 … 1e-6 below its limit 0: q's own q7 holds solutions.

    q is a solution at its own q7, so ``solve(T, q7)`` has rows there (each reproducing T by
    Pinocchio's forward kinematics within the limits) and q7 lies in ``intervals(T)``, compiled
    and NumPy; compiled, the intervals also against the dense q7 scan (:func:`_check_intervals`).
    The example (a seeded draw, q1 and q6 at 0.5 % of their ranges from a limit) had, at q's own
    q7, |w4y Ŵ·z6| = 1.8719e-10 m against |w4x |h|| = 1.8639e-10 m (the ideal arm at the rounded
    arm's pose, q4 = −5.9e-10: a 0/0): cos ψ = 1.0043, no arm plane, ``solve`` empty and q7
    2.6e-12 rad past its interval's end, though the plane at cos ψ = 1 reproduces T to 3.7e-12.
    An arm plane now exists to |w4y Ŵ·z6| ≤ |w4x |h|| + PLANE_TOL (1e-11 m).
    """
    ik = arms["pybullet"]
    q = ik.lower + np.array(u) * (ik.upper - ik.lower)
    q[3] = q4
    T = ik.arm.fk(q)
    for solver in (ik, ik.reference()):
        rows = solver.solve(T, q[6])
        assert len(rows), ("no row at q's own q7", solver.compiled, q.tolist())
        assert all(_is_answer(ik, r, T) for r in rows), q.tolist()
        assert _inside(q[6], solver.intervals(T), tol=0.0), (solver.compiled, q.tolist())
    _check_intervals(ik, q, ik.intervals(T))
