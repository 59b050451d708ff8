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

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import derandomized, robot_urdf
from hypothesis import given
from hypothesis import strategies as st

import planner as pl
from planner.ik.panda import PandaIK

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
