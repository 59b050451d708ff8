"""SrsIK: the closed-form IK of SRS arms in the arm angle.

Checked against Pinocchio's FK, the joint limits, the configuration a pose came from and dense scans
of ψ.
"""

import math

import numpy as np
import pytest
from conftest import rtb_urdf
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner.errors import InvalidInput, Unreachable
from planner.ik.srs import SrsIK, describe, recognize
from planner.robots.arm import Arm
from planner.robots.chains import model_from_axes

IIWA = "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
# the rtb-data URDF puts axes 2-3 0.43624 mm off axis 1 (undone at joint 4): not exactly SRS


@pytest.fixture(scope="module")
def iiwa_nominal():
    """The KUKA iiwa 14 with its nominal (exactly SRS) geometry."""
    return pl.robots.iiwa14()


def other_srs() -> Arm:
    """An SRS arm unlike the iiwa: shoulder axes z, x, z, elbow x, wrist z, y, x.

    Other lengths, a tip off the last axis, narrow asymmetric limits.
    """
    z, x, y = np.eye(3)[2], np.eye(3)[0], np.eye(3)[1]
    joints = [
        ("j1", [0.0, 0.0, 0.2], z),
        ("j2", [0.0, 0.0, 0.1], x),
        ("j3", [0.0, 0.0, 0.0], z),
        ("j4", [0.0, 0.03, 0.33], x),
        ("j5", [0.0, -0.03, 0.0], z),
        ("j6", [0.0, 0.0, 0.27], y),
        ("j7", [0.0, 0.0, 0.0], x),
    ]
    lower = np.array([-2.5, -1.9, -2.0, -0.3, -2.8, -1.7, -2.9])
    upper = np.array([2.9, 1.6, 2.6, 2.6, 2.2, 1.9, 2.4])
    model = model_from_axes(joints, lower, upper, tip_offset=np.array([0.02, 0.01, 0.09]))
    return Arm(model, "hand", name="srs_test")


@pytest.fixture(scope="module", params=["iiwa", "iiwa7", "other"])
def case(request, iiwa_nominal):
    arm = {"iiwa": iiwa_nominal, "iiwa7": pl.robots.iiwa7(), "other": other_srs()}[request.param]
    return arm, SrsIK(arm)


def pose_error(arm, q, T) -> float:
    F = arm.fk(q)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def in_limits(arm, q) -> bool:
    return bool(np.all(q >= arm.lower) and np.all(q <= arm.upper))


@st.composite
def configurations(draw):
    """Unit-interval samples per joint; some pinned at a limit, some near θ2, θ4, θ6 = 0."""
    u = [draw(st.floats(0.0, 1.0)) for _ in range(7)]
    pins = draw(st.lists(st.sampled_from(["lo", "hi", "zero", "free"]), min_size=7, max_size=7))
    return u, pins


def realize(arm, draw_):
    u, pins = draw_
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    for j, pin_ in enumerate(pins):
        if pin_ == "lo":
            q[j] = arm.lower[j]
        elif pin_ == "hi":
            q[j] = arm.upper[j]
        elif pin_ == "zero" and j in (1, 5) and arm.lower[j] <= 0 <= arm.upper[j]:
            q[j] = 1e-4 * (u[j] - 0.5)  # near singular, yet θ1, θ3 (θ5, θ7) well defined
        elif pin_ == "zero" and j == 3 and arm.lower[j] <= 0 <= arm.upper[j]:
            q[j] = 0.0  # the elbow stretched (near it: see test_near_stretched_elbow_at_limits)
    return q


def test_recognize_iiwa_and_the_other_arm(iiwa_nominal):
    p = recognize(iiwa_nominal)
    assert p is not None
    assert p.upper_arm == pytest.approx(0.42, abs=1e-12) and p.forearm == pytest.approx(0.40, abs=1e-12)
    np.testing.assert_allclose(p.shoulder, [0, 0, 0.36], atol=1e-12)
    np.testing.assert_allclose(p.wrist, [0, 0, 1.18], atol=1e-12)
    q = recognize(other_srs())
    assert q is not None and q.upper_arm == pytest.approx(math.hypot(0.33, 0.03))


def test_the_rtb_iiwa_urdf_is_not_exactly_srs():
    arm = pl.robots.from_urdf(rtb_urdf(IIWA), tip="tool0")
    assert recognize(arm) is None
    assert "axes 1-3 do not meet in a point (shoulder offset 0.00043624 m)" in describe(arm)
    with pytest.raises(InvalidInput, match="shoulder offset"):
        SrsIK(arm)


def test_not_srs_arms_are_refused(ur5):
    with pytest.raises(InvalidInput, match="6 joints"):
        SrsIK(ur5)
    with pytest.raises(InvalidInput, match="shoulder offset 0.1 m"):
        SrsIK(pl.robots.armar7())  # axis 1 is l_s = 0.1 m from the shoulder of axes 2, 3


@settings(derandomize=True, deadline=None, max_examples=40)
@given(configurations(), st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
def test_round_trip_and_nearest(case, draw_q, u_ref):
    arm, ik = case
    q = realize(arm, draw_q)
    T = arm.fk(q)  # Pinocchio: the independent truth
    psi, b = ik.arm_angle(q)
    rows = ik.solve(T, psi)
    assert len(rows)
    regular = np.abs(np.sin(q[[1, 3, 5]])).min() > 1e-3
    if regular:  # near θ2, θ4 or θ6 = 0, q (and its branch) is known only to ~1e-14/|sin|
        assert np.abs(rows - q).max(axis=1).min() <= 1e-8
    for r in rows:
        assert pose_error(arm, r, T) <= 1e-9 and in_limits(arm, r)
    ivs = ik.intervals(T, branch=b if regular else None)
    assert any(lo - 1e-9 <= psi <= hi + 1e-9 for lo, hi in ivs)
    q_ref = arm.lower + np.array(u_ref) * (arm.upper - arm.lower)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(q - q_ref) + 1e-6


def dense_feasible(ik, T, n=20001):
    """In-limit flags (n, 8) of every branch on a dense ψ grid.

    From the closed form's joint angles checked against the limits directly.
    """
    psi = np.linspace(-np.pi, np.pi, n)
    ps = ik.form.setup(T[None])
    q = ik.form.angles(ps, psi[None], lower=ik.lower, upper=ik.upper)[0]
    return psi, np.all((q >= ik.lower) & (q <= ik.upper), axis=-1)


def test_intervals_match_a_dense_scan(case):
    arm, ik = case
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(10):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)
        psi, feas = dense_feasible(ik, T)
        per = ik.branch_intervals(T)
        for b in range(8):
            inside = np.zeros(psi.size, dtype=bool)
            near_end = np.zeros(psi.size, dtype=bool)
            for lo, hi in per[b]:
                inside |= (psi >= lo) & (psi <= hi)
                near_end |= (np.abs(psi - lo) < 1e-6) | (np.abs(psi - hi) < 1e-6)
            assert np.array_equal(inside[~near_end], feas[~near_end, b])
            for lo, hi in per[b]:  # every end is a limit (or ±π), and its solution is feasible
                for end in (lo, hi):
                    rows = ik.form.angles(
                        ik.form.setup(T[None]), np.array([[end]]), lower=ik.lower, upper=ik.upper
                    )[0, 0, b]
                    margin = np.minimum(rows - arm.lower, arm.upper - rows)
                    assert margin.min() >= -1e-10
                    assert abs(abs(end) - np.pi) < 1e-12 or margin.min() <= 1e-9
            checked += len(per[b])
    assert checked > 20


def test_nearest_is_the_minimum_of_a_dense_scan(case):
    arm, ik = case
    rng = np.random.default_rng(3)
    for _ in range(6):
        q = rng.uniform(arm.lower, arm.upper)
        T = arm.fk(q)
        q_ref = rng.uniform(arm.lower, arm.upper)
        psi = np.linspace(-np.pi, np.pi, 50001)
        Q = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0]
        ok = np.all((Q >= ik.lower) & (Q <= ik.upper), axis=-1)
        d = np.where(ok, np.linalg.norm(Q - q_ref, axis=-1), np.inf)
        qn = ik.nearest(T, q_ref)
        assert np.linalg.norm(qn - q_ref) <= d.min() + 1e-9


def test_nearest_with_a_margin_is_the_minimum_of_a_dense_scan_inside_it(case):
    """nearest(margin=m) keeps every joint m inside its limits, no farther than a dense ψ scan of those.

    The scan: the closed form's rows on 50001 ψ of every branch, kept where every joint is
    within [lower + m, upper − m]. Where no row keeps the margin (a joint held on its limit),
    the nearest within the full limits is returned.
    """
    arm, ik = case
    m = 0.1
    rng = np.random.default_rng(31)
    psi = np.linspace(-np.pi, np.pi, 50001)
    for _ in range(6):
        q = rng.uniform(arm.lower + 2 * m, arm.upper - 2 * m)
        T = arm.fk(q)
        q_ref = rng.uniform(arm.lower, arm.upper)
        Q = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0]
        ok = np.all((Q >= ik.lower + m) & (Q <= ik.upper - m), axis=-1)
        d = np.where(ok, np.linalg.norm(Q - q_ref, axis=-1), np.inf)
        qn = ik.nearest(T, q_ref, margin=m)
        assert pose_error(arm, qn, T) <= 1e-9
        assert np.all(qn >= arm.lower + m - 1e-12) and np.all(qn <= arm.upper - m + 1e-12)
        assert np.linalg.norm(qn - q_ref) <= min(d.min(), np.linalg.norm(q - q_ref)) + 1e-9
    q = 0.5 * (arm.lower + arm.upper)
    q[3] = arm.upper[3]  # the elbow on its limit: no solution of this pose keeps the margin
    T = arm.fk(q)
    np.testing.assert_array_equal(ik.nearest(T, q, margin=m), ik.nearest(T, q))


def test_isolated_feasible_arm_angle_is_a_zero_width_interval(iiwa_nominal):
    arm = iiwa_nominal
    ik = SrsIK(arm)
    q = np.array([0.3, 0.8, -0.4, 1.1, 0.5, -0.9, 0.2])
    T = arm.fk(q)
    psi, b = ik.arm_angle(q)
    ps = ik.form.setup(T[None])
    # shrink θ1's range to the single value θ1(ψ): ψ is then feasible only where θ1 touches it
    lo, hi = ik.lower.copy(), ik.upper.copy()
    qs = ik.form.angles(ps, np.linspace(-np.pi, np.pi, 200001)[None], lower=lo, upper=hi)[0, :, b, 0]
    top = float(qs.max())
    lo[0], hi[0] = top - 1e-3, top
    per = SrsIK(arm.with_limits(lower=lo, upper=hi)).branch_intervals(T)[b]
    assert per, "the touching arm angle must be reported"
    widths = [h - l_ for l_, h in per]
    assert min(widths) < 1e-2
    lo[0], hi[0] = top - 2e-12, top - 1e-12  # just below the maximum: a zero-width interval, or two tiny ones
    for native in (True, False):
        ik = SrsIK(arm.with_limits(lower=lo, upper=hi))
        if not native:
            ik._native = None
        per = ik.branch_intervals(T)[b]
        assert per and all(h - l_ < 1e-4 for l_, h in per)


def test_solve_batch_matches_solve(case):
    arm, ik = case
    rng = np.random.default_rng(5)
    Q = rng.uniform(arm.lower, arm.upper, size=(20, 7))
    Ts = arm.fk_batch(Q)
    psis = rng.uniform(-np.pi, np.pi, 20)
    q, ok = ik.solve_batch(Ts, psis)
    assert q.shape == (20, 8, 7) and ok.shape == (20, 8)
    for i in range(20):
        rows = ik.solve(Ts[i], psis[i])
        np.testing.assert_allclose(q[i][ok[i]], rows, atol=1e-12)
        assert np.isnan(q[i][~ok[i]]).all()
        for r in rows:
            assert pose_error(arm, r, Ts[i]) <= 1e-9


def test_solve_all_rows_are_solutions(case):
    arm, ik = case
    T = arm.fk(0.4 * (arm.lower + arm.upper) + 0.1 * (arm.upper - arm.lower))
    sols = ik.solve_all(T, per_interval=5)
    assert len(sols) >= 5
    for r in sols:
        assert pose_error(arm, r, T) <= 1e-9 and in_limits(arm, r)


@pytest.mark.parametrize(
    "q",
    [
        [0.4, 0.7, -0.3, 0.0, 0.6, -0.5, 0.1],  # elbow stretched: θ4 = 0
        [0.4, 0.7, -0.3, 1.2, 0.6, 0.0, 0.1],  # θ6 = 0: wrist singular (only θ5 + θ7 fixed)
        [0.4, 0.0, -0.3, 1.2, 0.6, -0.5, 0.1],  # θ2 = 0: axes 1 and 3 aligned (only θ1 + θ3 fixed)
        [0.4, 0.0, -0.3, 1.2, 0.6, 0.0, 0.1],  # both
    ],
)
def test_singular_poses(iiwa_nominal, q):
    arm = iiwa_nominal
    ik = SrsIK(arm)
    q = np.array(q)
    T = arm.fk(q)
    assert ik.intervals(T)
    qn = ik.nearest(T, q + 0.05)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    assert np.linalg.norm(qn - q - 0.05) <= np.linalg.norm(0.05 * np.ones(7)) + 1e-6


def test_follow_a_smooth_path_without_jumps(iiwa_nominal):
    arm = iiwa_nominal
    ik = SrsIK(arm)
    s = np.linspace(0.0, 1.0, 21)
    Q = np.array([0.2, 0.5, 0.1, 1.2, -0.3, 0.8, 0.0]) + np.outer(s, [0.6, -0.3, 0.4, 0.5, 0.7, -0.6, 0.9])
    Ts = arm.fk_batch(Q)
    traj = ik.follow(Ts, q0=Q[0])
    assert traj.info["jumps"] == []
    assert np.abs(np.diff(traj.q, axis=0)).max() < 0.1
    for q, T in zip(traj.q, Ts, strict=True):
        assert pose_error(arm, q, T) <= 1e-9 and in_limits(arm, q)


def test_unreachable_and_invalid_input(iiwa_nominal):
    ik = SrsIK(iiwa_nominal)
    T = np.eye(4)
    T[:3, 3] = [2.0, 0.0, 0.5]
    with pytest.raises(Unreachable, match="out of reach"):
        ik.nearest(T, np.zeros(7))
    assert ik.intervals(T) == [] and len(ik.solve(T, 0.0)) == 0
    with pytest.raises(Unreachable):
        ik.solve_all(T)
    with pytest.raises(InvalidInput):
        ik.solve(np.ones((4, 4)), 0.0)
    with pytest.raises(InvalidInput):
        ik.solve(np.eye(4), float("nan"))
    with pytest.raises(InvalidInput):
        ik.intervals(np.eye(4), branch=8)
    with pytest.raises(InvalidInput):
        ik.solve_batch(np.ones((2, 4, 4)), [0.0, 0.0])


def _compiled(ik):
    if ik._native is None:
        pytest.skip("the compiled SrsIK search is not available (no C compiler or PLANNER_COMPILE=0)")
    return ik


def python_twin(arm) -> SrsIK:
    """An SrsIK of the same arm on the NumPy reference path."""
    ik = SrsIK(arm)
    ik._native = None
    return ik


def test_compiled_matches_python(case):
    """C = NumPy: joint angles and intervals to 1e-11, nearest distances to 1e-10, solve rows.

    Also the C forward kinematics of the check against Pinocchio.
    """
    arm, ik = case
    ik = _compiled(ik)
    py = python_twin(arm)
    rng = np.random.default_rng(11)
    psi = np.linspace(-np.pi, np.pi, 41)
    for i in range(40):
        q = rng.uniform(arm.lower, arm.upper)
        if i % 4 == 1:
            q[1] = 1e-7 * rng.standard_normal()  # near θ2 = 0
        elif i % 4 == 2:
            q[5] = 0.0  # θ6 = 0
        T = arm.fk(q)
        qa = ik._native.angles(T, psi)
        qp = py.form.angles(py.form.setup(T[None]), psi[None], lower=py.lower, upper=py.upper)[0]
        # where a triple's outer axes are within 1e-3 of aligned its outer angles are known
        # only to ~1e-14/|sin| each: there the middle angles and the pose must agree
        regular = np.abs(np.sin(qp[..., [1, 5]] - ik.form.phi)).min(-1) > 1e-3
        np.testing.assert_allclose(qa[regular], qp[regular], atol=1e-11, rtol=0)
        np.testing.assert_allclose(qa[~regular][:, [1, 3, 5]], qp[~regular][:, [1, 3, 5]], atol=1e-11, rtol=0)
        F = ik._native.fk
        np.testing.assert_allclose(F(qa[~regular]), F(qp[~regular]), atol=1e-12, rtol=0)
        ic, ip = ik.branch_intervals(T), py.branch_intervals(T)
        for b in range(8):
            assert len(ic[b]) == len(ip[b])
            if ic[b]:
                np.testing.assert_allclose(ic[b], ip[b], atol=1e-11, rtol=0)
        p0 = float(rng.uniform(-np.pi, np.pi))
        sc, sp = ik.solve(T, p0), py.solve(T, p0)
        assert sc.shape == sp.shape
        np.testing.assert_allclose(F(sc), F(sp), atol=1e-12, rtol=0)
        if regular.all():
            np.testing.assert_allclose(sc, sp, atol=1e-11, rtol=0)
        q_ref = rng.uniform(arm.lower, arm.upper)
        w = rng.uniform(0.2, 2.0, 7) if i % 3 == 0 else np.ones(7)
        dc = np.sqrt(w @ (ik.nearest(T, q_ref, weights=w) - q_ref) ** 2)
        dp = np.sqrt(w @ (py.nearest(T, q_ref, weights=w) - q_ref) ** 2)
        # near θ2 = 0 / θ6 = 0 the outer angles themselves agree only to ~1e-14/|sin| (above)
        assert abs(dc - dp) <= (1e-10 if i % 4 in (0, 3) else 1e-8)
    Q = rng.uniform(arm.lower, arm.upper, size=(30, 7))
    np.testing.assert_allclose(ik._native.fk(Q), arm.fk_batch(Q), atol=1e-12, rtol=0)


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize(
    "q, pair",
    [
        ([0.4, 0.0, -0.3, 1.2, 0.6, -0.5, 0.1], (0, 2)),  # θ2 = 0: θ1 + θ3 fixed at the singular ψ
        ([0.4, 0.7, -0.3, 1.2, 0.6, 0.0, 0.1], (4, 6)),  # θ6 = 0: θ5 + θ7 fixed
        ([-1.1, 0.0, 2.0, -0.9, -2.5, 0.4, 2.6], (0, 2)),
    ],
)
def test_nearest_over_the_aligned_family(iiwa_nominal, q, pair, native):
    """At a singular pose nearest is no farther than dense samplings of the family and of ψ.

    It is no farther than the best member of a dense sampling of the family (each member checked by
    Pinocchio's FK) and of a dense ψ scan.
    """
    arm = iiwa_nominal
    ik = SrsIK(arm) if native else python_twin(arm)
    q = np.array(q)
    T = arm.fk(q)
    i, k = pair
    x = np.linspace(arm.lower[i], arm.upper[i], 3001)
    fam = np.repeat(q[None], x.size, 0)
    fam[:, i] = x
    fam[:, k] = q[i] + q[k] - x
    fam = fam[(fam[:, k] >= arm.lower[k]) & (fam[:, k] <= arm.upper[k])]
    for m in fam[::150]:
        assert pose_error(arm, m, T) <= 1e-9  # the family is exact
    psi = np.linspace(-np.pi, np.pi, 20001)
    Q = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0].reshape(-1, 7)
    Q = Q[np.all((Q >= ik.lower) & (Q <= ik.upper), axis=-1)]
    rng = np.random.default_rng(17)
    for _ in range(4 if native else 2):
        q_ref = rng.uniform(arm.lower, arm.upper)
        q_ref[[j for j in range(7) if j not in pair]] = q[[j for j in range(7) if j not in pair]]
        best = min(np.linalg.norm(fam - q_ref, axis=1).min(), np.linalg.norm(Q - q_ref, axis=1).min())
        qn = ik.nearest(T, q_ref)
        assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
        assert np.linalg.norm(qn - q_ref) <= best + 1e-9


def test_family_at_the_opposite_alignment():
    """θ2 = π (U = −1: θ1 − θ3 fixed) on an arm whose joint 2 reaches it."""
    arm = other_srs()
    lo, hi = arm.lower.copy(), arm.upper.copy()
    lo[1], hi[1] = -2.5, 3.3  # θ2 = π within, and one turn holds the range
    arm = arm.with_limits(lower=lo, upper=hi)
    q = np.array([0.5, np.pi, 0.3, 1.0, 0.4, 0.6, -0.2])
    T = arm.fk(q)
    fam = np.repeat(q[None], 2001, 0)
    fam[:, 0] = np.linspace(lo[0], hi[0], 2001)
    fam[:, 2] = fam[:, 0] - (q[0] - q[2])
    fam = fam[(fam[:, 2] >= lo[2]) & (fam[:, 2] <= hi[2])]
    for m in fam[::200]:
        assert pose_error(arm, m, T) <= 1e-9
    for native in (True, False):
        ik = SrsIK(arm) if native else python_twin(arm)
        q_ref = q.copy()
        q_ref[0], q_ref[2] = -1.0, 1.5
        qn = ik.nearest(T, q_ref)
        assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
        assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(fam - q_ref, axis=1).min() + 1e-9


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize("q4", [6.25e-6, 1e-7, -3e-9, 0.0])
def test_near_stretched_elbow_at_limits(iiwa_nominal, q4, native):
    """Six joints on their limits, the elbow within 1e-5 rad of stretched (was a strict xfail).

    There the pose fixes θ4 only to ~1e-16/|θ4| and every other joint moves with it, so the
    closed form's angles came out ~3e-10 outside the limits the configuration sits on, and
    the configuration was not found at its own arm angle. The limits are now widened by the
    pose's τ and the clipped answers polished: solve at the arm angle holds a row reproducing
    the pose within the limits, the intervals hold the arm angle, nearest returns q itself.
    """
    arm = iiwa_nominal
    ik = SrsIK(arm) if native else python_twin(arm)
    q = arm.lower.copy()
    q[3], q[5] = q4, arm.upper[5]
    T = arm.fk(q)
    psi, _ = ik.arm_angle(q)
    rows = ik.solve(T, psi)
    assert len(rows)
    for r in rows:
        assert pose_error(arm, r, T) <= 1e-9 and in_limits(arm, r)
    assert np.abs(rows - q).max(axis=1).min() <= 1e-6
    assert any(lo - 1e-9 <= psi <= hi + 1e-9 for lo, hi in ik.intervals(T))
    qn = ik.nearest(T, q)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    assert np.linalg.norm(qn - q) <= 1e-8
