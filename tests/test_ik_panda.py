"""PandaIK: the Panda's closed form at fixed q7, its exact q7 intervals, nearest, follow.

Truths used: Pinocchio forward kinematics (``arm.fk``) of every answer, the joint limits,
the configuration q a pose was made from (nearest(fk(q), q_ref) is no farther from q_ref
than q), and dense scans of q7 whose every point is checked by forward kinematics.
"""

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot_urdf
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner.errors import InvalidInput, Unreachable
from planner.ik.panda import PandaIK, recognize
from planner.robots.arm import Arm

TIPS = ("panda_link8", "panda_hand", "panda_hand_tcp")
PHI4 = math.atan2(0.316 * -0.0825 - 0.0825 * 0.384, 0.0825 * -0.0825 + 0.316 * 0.384)  # stretched elbow


def _urdf():
    return robot_urdf("panda_description/urdf/panda.urdf")


@pytest.fixture(scope="module", params=TIPS)
def tip_ik(request):
    return PandaIK(pl.robots.from_urdf(_urdf(), tip=request.param))


@pytest.fixture(scope="module")
def hand_ik(panda):
    return PandaIK(panda)


def _pose_error(arm, q, T):
    F = arm.fk(q)
    return max(np.linalg.norm(F[:3, 3] - T[:3, 3]), np.abs(F[:3, :3] - T[:3, :3]).max())


def _check_answer(ik, q, T):
    assert _pose_error(ik.arm, q, T) <= 1e-9
    assert np.all(q >= ik.lower) and np.all(q <= ik.upper)


def _dense_feasible(ik, T, n=4001):
    """q7 grid (n,) and (n,) any-branch feasibility, every solution checked by FK in solve_batch."""
    t = np.linspace(ik.lower[6], ik.upper[6], n)
    q, ok = ik.solve_batch(np.broadcast_to(T, (n, 4, 4)), t)
    for i in np.flatnonzero(ok.any(axis=1))[::997]:  # and spot-checked by Pinocchio
        _check_answer(ik, q[i, np.flatnonzero(ok[i])[0]], T)
    return t, q, ok


# -- structure ------------------------------------------------------------------------------
def test_recognize_reads_the_published_dh_table_for_every_tip():
    tips = [(0.0, 0.107), (-math.pi / 4, 0.107), (-math.pi / 4, 0.2104)]
    for tip, (phi, d_t) in zip(TIPS, tips, strict=True):
        p = recognize(pl.robots.from_urdf(_urdf(), tip=tip))
        assert p is not None, tip
        dh = [p.d3, p.a4, p.a5, p.d5, p.a7]
        np.testing.assert_allclose(dh, [0.316, 0.0825, -0.0825, 0.384, 0.088], atol=1e-12)
        assert p.tip_angle == pytest.approx(phi, abs=1e-12) and p.tip_offset == pytest.approx(d_t, abs=1e-12)
        np.testing.assert_allclose(p.base[:3, 3], [0.0, 0.0, 0.333], atol=1e-12)


def _with_tip(arm, placement):
    model = pin.Model(arm.model)
    model.addFrame(pin.Frame("extra_tip", model.njoints - 1, 0, pin.SE3(placement), pin.FrameType.OP_FRAME))
    return Arm(model, "extra_tip", name="panda")


def test_a_tip_along_the_flange_axis_is_accepted_and_solved(panda):
    M = np.eye(4)
    M[:3, :3] = pin.utils.rotate("z", 0.3)
    M[2, 3] = 0.25
    arm = _with_tip(panda, M)
    ik = PandaIK(arm)
    assert ik.params.tip_angle == pytest.approx(0.3) and ik.params.tip_offset == pytest.approx(0.25)
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.5, 0.6])
    T = arm.fk(q)
    s = ik.nearest(T, q)
    _check_answer(ik, s, T)
    assert np.linalg.norm(s - q) <= 1e-9


@pytest.mark.parametrize("offset", [(0.01, 0, 0.1), (0, 0, 0.1, "tilt")])
def test_a_tip_off_the_flange_axis_is_refused(panda, offset):
    M = np.eye(4)
    M[:3, 3] = offset[:3]
    if len(offset) > 3:
        M[:3, :3] = pin.utils.rotate("x", 0.2)
    arm = _with_tip(panda, M)
    assert recognize(arm) is None
    with pytest.raises(InvalidInput, match="tip frame"):
        PandaIK(arm)


def test_other_arms_are_refused(ur5):
    assert recognize(pl.robots.armar7()) is None
    with pytest.raises(InvalidInput, match="Panda"):
        PandaIK(ur5)


# -- one q7 ------------------------------------------------------------------------------------
def test_solve_at_q7_contains_q_and_every_row_reproduces_the_pose(tip_ik):
    rng = np.random.default_rng(11)
    arm = tip_ik.arm
    counts = []
    for q in rng.uniform(arm.lower, arm.upper, (60, 7)):
        T = arm.fk(q)
        rows = tip_ik.solve(T, q[6])
        assert rows.shape[1] == 7 and 1 <= len(rows) <= 8
        assert np.min(np.abs(rows - q).max(axis=1)) <= 1e-8
        for r in rows:
            _check_answer(tip_ik, r, T)
            assert r[6] == q[6]
        counts.append(len(rows))
    assert max(counts) > 4  # near the stretched elbow both elbow branches are within q4's limits


def test_solve_batch_agrees_with_solve(hand_ik):
    rng = np.random.default_rng(12)
    arm = hand_ik.arm
    Q = rng.uniform(arm.lower, arm.upper, (30, 7))
    Ts = arm.fk_batch(Q)
    t = Q[:, 6] + rng.normal(0.0, 0.2, 30)
    q, ok = hand_ik.solve_batch(Ts, t)
    assert q.shape == (30, 8, 7) and ok.shape == (30, 8)
    for i in range(30):
        rows = hand_ik.solve(Ts[i], t[i])
        assert len(rows) == ok[i].sum()
        for r in q[i, ok[i]]:
            _check_answer(hand_ik, r, Ts[i])
        assert np.isnan(q[i, ~ok[i]]).all()


# -- intervals ----------------------------------------------------------------------------------
def test_intervals_match_a_dense_scan_checked_by_forward_kinematics(tip_ik):
    rng = np.random.default_rng(13)
    arm = tip_ik.arm
    for q in rng.uniform(arm.lower, arm.upper, (3, 7)):
        T = arm.fk(q)
        ivs = tip_ik.intervals(T)
        t, _, ok = _dense_feasible(tip_ik, T)
        feas = ok.any(axis=1)
        inside = np.zeros(t.size, dtype=bool)
        for lo, hi in ivs:
            inside |= (t >= lo) & (t <= hi)
        ends = np.array([x for iv in ivs for x in iv])
        off = np.flatnonzero(inside != feas)
        if off.size:
            assert np.min(np.abs(t[off, None] - ends[None]), axis=1).max() <= 1e-9
        assert any(lo - 1e-12 <= q[6] <= hi + 1e-12 for lo, hi in ivs)
        for lo, hi in ivs:  # the ends themselves are feasible
            assert len(tip_ik.solve(T, lo)) and len(tip_ik.solve(T, hi))


def test_stretched_elbow_at_the_wrist_circle_extreme_is_an_isolated_point(hand_ik):
    # q4 = φ4 (the elbow triangle closed) and q5 = 0 (S→W ⟂ z6: d|W|²/dq7 = 0): |W(q7)|² touches
    # the reach limit at q7 = q[6] only
    q = np.array([0.4, 0.3, -0.2, PHI4, 0.0, 1.2, 0.5])
    T = hand_ik.arm.fk(q)
    ivs = hand_ik.intervals(T)
    hit = [iv for iv in ivs if iv[0] - 1e-7 <= q[6] <= iv[1] + 1e-7]
    # |x| ≤ 1 + 1e-12 (rounding) widens the point to ~±2e-6 rad, where the pose is met to ~1e-12 m
    assert len(hit) == 1 and hit[0][1] - hit[0][0] <= 1e-5
    s = hand_ik.nearest(T, q)
    _check_answer(hand_ik, s, T)
    assert np.linalg.norm(s - q) <= 1e-6
    t, _, ok = _dense_feasible(hand_ik, T)
    assert not ok[np.abs(t - q[6]) > 1e-5].any()  # feasible nowhere else on the dense grid


# q7 gaps and windows that dense scans of the benchmark found missed by earlier versions: q1 dips
# 2e-4 rad below its lower limit for 0.01 rad of q7 (a shallow dip between grid points); at a
# near-singular shoulder (q2 ≈ −0.006) q1 and q3 whip by π, q1 crossing its limits for 2e-5 rad;
# a 0.014 rad window right after an elbow event (x = 1, where the angles move as √); a 5e-4 rad
# window after the arm planes merge (cos ψ = ±1) in the first cell of the grid; a 0.034 rad
# window between unevenly spaced grid points
_GAPS = [
    (
        [-0.33331337748576884, -0.3336091573811468, 1.2528924773352759, -0.9053102289033248]
        + [-0.8624154473706476, 3.350010265407353, -0.5043611948425757],
        5,
        (-0.37, -0.33),
    ),
    (
        [1.3419053785955017, -0.25738303488391967, 1.3850965960565866, -1.2853890620053319]
        + [-1.2632794303638992, 0.6514901213585614, -1.7358126647733032],
        7,
        (-1.69175, -1.69155),
    ),
    (
        [-0.23756911805023462, -1.5849019307789654, -1.8367988772139427, -0.5444294575767206]
        + [0.06884811901093668, 3.319393751714813, 2.0704163797374746],
        0,
        (1.88, 1.92),
    ),
    (
        [-0.5472200637208489, -0.5156740147985177, 0.8366017657151064, -0.1802811754678899]
        + [1.0923482615174365, 0.0432117278917412, -2.7181668540591413],
        0,
        (-2.8973, -2.88),
    ),
    (
        [2.459006894234093, 0.5734520329320545, -0.05012553239186923, -0.4922377812274261]
        + [2.6050452874851087, 2.0979093947032017, 1.697779904666557],
        1,
        (1.73, 1.80),
    ),
]


@pytest.mark.parametrize("q, branch, window", _GAPS)
def test_intervals_find_narrow_gaps_and_windows(hand_ik, q, branch, window):
    from planner.ik.panda.closed_form import LIMIT_TOL, branches, flange

    T = hand_ik.arm.fk(np.array(q))
    R7, P7 = flange(hand_ik.params, T)
    t = np.linspace(*window, 20001)
    Q, m_reach, m_psi = branches(hand_ik.params, R7, P7, t)
    Qb = Q[:, branch]
    feasible = (m_reach[:, branch] >= 0) & (m_psi[:, branch] >= 0)
    feasible &= np.all((Qb >= hand_ik.lower - LIMIT_TOL) & (Qb <= hand_ik.upper + LIMIT_TOL), axis=1)
    assert feasible.any() and not feasible.all()  # the window holds a change of feasibility
    for i in np.flatnonzero(feasible)[::2000]:
        _check_answer(hand_ik, np.clip(Qb[i], hand_ik.lower, hand_ik.upper), T)
    for ik in (hand_ik, hand_ik.reference()):
        ivs = ik.intervals(T, branch=branch)
        inside = np.zeros(t.size, dtype=bool)
        for lo, hi in ivs:
            inside |= (t >= lo) & (t <= hi)
        off = np.flatnonzero(inside != feasible)
        ends = np.array([x for iv in ivs for x in iv])
        assert not off.size or np.min(np.abs(t[off, None] - ends[None]), axis=1).max() <= 1e-9


# -- nearest ------------------------------------------------------------------------------------
def _check_nearest(ik, q, q_ref, *, dense=False):
    T = ik.arm.fk(q)
    s = ik.nearest(T, q_ref)
    _check_answer(ik, s, T)
    d = np.linalg.norm(s - q_ref)
    assert d <= np.linalg.norm(q - q_ref) + 1e-9
    if dense:
        _, Q, ok = _dense_feasible(ik, T)
        best = np.sqrt(np.min(np.where(ok, ((Q - q_ref) ** 2).sum(axis=-1), np.inf)))
        assert d <= best + 1e-9
    return s


def test_nearest_random_poses_every_tip(tip_ik):
    rng = np.random.default_rng(14)
    arm = tip_ik.arm
    Q = rng.uniform(arm.lower, arm.upper, (12, 7))
    R = rng.uniform(arm.lower, arm.upper, (12, 7))
    for k, (q, r) in enumerate(zip(Q, R, strict=True)):
        _check_nearest(tip_ik, q, r, dense=k < 2)
        assert np.linalg.norm(_check_nearest(tip_ik, q, q) - q) <= 1e-9


_LIM_LO = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
_LIM_HI = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])


@st.composite
def _configurations(draw):
    """Draw a configuration q within the limits.

    Joints are often on a limit, and often q2 = 0 (singular shoulder), q4 = φ4 (stretched
    elbow), q6 near 0.
    """
    q = []
    for j in range(7):
        kind = draw(st.sampled_from(["free", "free", "lo", "hi", "special"]))
        lo, hi = _LIM_LO[j], _LIM_HI[j]
        if kind == "lo":
            q.append(lo)
        elif kind == "hi":
            q.append(hi)
        elif kind == "special" and j in (1, 3, 5):
            q.append({1: 0.0, 3: PHI4, 5: 1e-7}[j])
        else:
            q.append(draw(st.floats(lo, hi, allow_nan=False)))
    return np.array(q)


@settings(derandomize=True, deadline=None, max_examples=40)
@given(q=_configurations(), r=st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7))
def test_nearest_at_limits_and_singularities(hand_ik, q, r):
    q_ref = np.clip(q + 0.5 * np.array(r), _LIM_LO, _LIM_HI)
    _check_nearest(hand_ik, q, q_ref)
    s = _check_nearest(hand_ik, q, q)
    assert np.linalg.norm(s - q) <= 1e-8


@pytest.mark.parametrize("q5", [1.5, 0.0])
def test_nearest_singular_shoulder_at_the_q7_limit_corner(hand_ik, q5):
    """q1, q4, q6, q7 at limits and q2 = 0: the feasible q7 set is a sliver at q7's lower limit.

    Found by the Hypothesis run above. The interval end q7 = lower must be compared with its
    singular shoulder re-split (q1 + q3 nearest to q_ref), else the unsplit end looks far and
    another, farther (or unverifiable) candidate wins.
    """
    q = np.array([-2.8973, 0.0, 0.0, -3.0718, q5, -0.0175, -2.8973])
    q_ref = q + 0.5 * np.eye(7)[6]
    s_c = _check_nearest(_compiled(hand_ik), q, q_ref)
    s_r = _check_nearest(hand_ik.reference(), q, q_ref)
    assert np.abs(s_c - s_r).max() <= 1e-8


def test_solve_all_spreads_over_the_intervals(hand_ik):
    q = np.array([0.2, 0.4, -0.3, -1.8, 0.5, 1.9, -0.4])
    T = hand_ik.arm.fk(q)
    Q = hand_ik.solve_all(T, per_interval=5)
    for s in Q:
        _check_answer(hand_ik, s, T)
    ivs = hand_ik.intervals(T)
    assert all(any(lo - 1e-12 <= s[6] <= hi + 1e-12 for lo, hi in ivs) for s in Q)
    assert Q[:, 6].min() == pytest.approx(ivs[0][0]) and Q[:, 6].max() == pytest.approx(ivs[-1][1])


# -- follow ----------------------------------------------------------------------------------------
def test_follow_a_joint_space_path_is_continuous(hand_ik):
    arm = hand_ik.arm
    s = np.linspace(0.0, 1.0, 60)[:, None]
    qa = np.array([0.1, -0.6, 0.2, -2.2, 0.1, 1.6, 0.7])
    qb = np.array([0.9, 0.2, -0.4, -1.2, -0.6, 2.2, -0.8])
    Ts = arm.fk_batch(qa + s * (qb - qa))
    traj = hand_ik.follow(Ts, q0=qa)
    assert traj.info["jumps"] == []
    for T, q in zip(Ts, traj.q, strict=True):
        _check_answer(hand_ik, q, T)
    assert np.linalg.norm(traj.q[0] - qa) <= 1e-9
    assert np.abs(np.diff(traj.q, axis=0)).max() <= 0.1  # the joint path's own step is ≤ 0.027


# -- failures ----------------------------------------------------------------------------------------
def test_unreachable_and_invalid_input(hand_ik):
    T = np.eye(4)
    T[:3, 3] = [2.0, 0.0, 0.5]
    with pytest.raises(Unreachable, match="out of reach"):
        hand_ik.nearest(T, np.zeros(7))
    assert hand_ik.intervals(T) == [] and hand_ik.solve(T, 0.0).shape == (0, 7)
    with pytest.raises(InvalidInput):
        hand_ik.solve(np.ones((4, 4)), 0.0)
    with pytest.raises(InvalidInput):
        hand_ik.solve(hand_ik.arm.fk(np.zeros(7)), float("nan"))
    with pytest.raises(InvalidInput):
        hand_ik.nearest(hand_ik.arm.fk(np.zeros(7)), np.zeros(6))


def test_no_solution_whatever_the_compiled_search_buffer_held(hand_ik, monkeypatch):
    """A pose out of reach is Unreachable even when the search's output buffer held NaN.

    The compiled search writes nothing on "no solution"; its branch was read from the
    uninitialized buffer all the same, and NaN there (memory freed by an earlier array) made
    ``int()`` raise ValueError (seen in 1 of 2 runs of a pick-and-place test). Every float
    ``np.empty`` here is NaN-filled.
    """
    empty = np.empty

    def nan_filled(shape, dtype=float, order="C", **kwargs):
        out = empty(shape, dtype=dtype, order=order, **kwargs)
        if out.dtype.kind == "f":
            out.fill(np.nan)
        return out

    monkeypatch.setattr(np, "empty", nan_filled)
    T = np.eye(4)
    T[:3, 3] = [2.0, 0.0, 0.5]
    with pytest.raises(Unreachable, match="out of reach"):
        hand_ik.nearest(T, np.zeros(7))
    with pytest.raises(Unreachable):
        hand_ik.nearest(T, np.full(7, 0.1), weights=np.ones(7))


# -- the compiled search against the NumPy reference -------------------------------------------
def _compiled(ik):
    if not ik.compiled:
        pytest.skip("no C compiler (or PLANNER_COMPILE=0): only the NumPy path runs")
    return ik


def test_compiled_closed_form_equals_the_numpy_reference(hand_ik):
    from planner.ik.panda.closed_form import flange
    from planner.ik.panda.intervals import evaluate

    ik = _compiled(hand_ik)
    rng = np.random.default_rng(15)
    arm = ik.arm
    Ts = arm.fk_batch(rng.uniform(arm.lower, arm.upper, (200, 7)))
    R7, P7 = flange(ik.params, Ts)
    t = rng.uniform(-3.0, 3.0, 200)
    q_np, M_np = evaluate(ik.params, R7, P7, t)
    q_c, M_c = ik._c.evaluate(R7, P7, t)
    assert np.array_equal(M_np >= 0, M_c >= 0)
    fin = np.isfinite(M_np)
    assert np.array_equal(fin, np.isfinite(M_c))
    assert (np.abs(M_np[fin] - M_c[fin]) / np.maximum(1.0, np.abs(M_np[fin]))).max() <= 1e-12
    ok = M_np >= 0  # where a branch is feasible its angles agree
    assert np.abs(q_np[ok] - q_c[ok]).max() <= 1e-12


def _reference_family(arm, rng, n):
    """Return pairs (q, tolerance of the nearest distances) to compare against the reference.

    The q are n random in-limit q, q at the singular shoulder, at q6 ≈ 0, with every joint
    on a limit (1e-10), and at the stretched elbow with W at its farthest (1e-8: its feasible
    set is a point widened by REACH_TOL, whose ends are zeros of a flat M_b, fixed only to
    ~1e-10 rad by rounding, and q moves as √ of q7 there).
    """
    out = [(q, 1e-10) for q in rng.uniform(arm.lower, arm.upper, (n, 7))]
    out.append((np.array([0.7, 0.0, -0.4, -1.5, 0.3, 1.4, -0.6]), 1e-10))
    out.append((np.array([-1.0, 0.8, 0.9, -2.0, 1.1, 1e-7, 0.2]), 1e-10))
    out.append((np.where(rng.random(7) < 0.5, arm.lower, arm.upper), 1e-10))
    out.append((np.array([0.4, 0.3, -0.2, PHI4, 0.0, 1.2, 0.5]), 1e-8))
    return out


def test_compiled_intervals_and_nearest_equal_the_numpy_reference(tip_ik):
    from planner.ik.panda.closed_form import flange
    from planner.ik.panda.intervals import evaluate

    ik = _compiled(tip_ik)
    ref = ik.reference()
    assert not ref.compiled
    rng = np.random.default_rng(16)
    arm = ik.arm
    for q, tol in _reference_family(arm, rng, 6):
        T = arm.fk(q)
        R7, P7 = flange(ik.params, T)
        per_ref = ref.scan(T).branch_intervals  # the NumPy scan (what ref.intervals reads)
        for b in range(8):
            c, r = ik.intervals(T, branch=b), per_ref[b]
            assert len(c) == len(r), (b, c, r)
            c, r = np.ravel(c), np.ravel(r)
            far = np.abs(c - r) > 1e-11
            # an end where M_b is flat to rounding (a tangency of the reach: the stretched elbow,
            # widened by REACH_TOL) is ill-conditioned; there both ends are zeros of M_b to 1e-14
            if far.any():
                M = evaluate(ik.params, R7, P7, np.concatenate([c[far], r[far]]))[1][:, b]
                assert np.abs(M).max() <= 1e-14, (b, c[far], r[far], M)
        for q_ref in (rng.uniform(arm.lower, arm.upper), q + rng.normal(0.0, 0.2, 7)):
            q_ref = np.clip(q_ref, arm.lower, arm.upper)
            s_c, s_r = ik.nearest(T, q_ref), ref.nearest(T, q_ref)
            assert abs(np.linalg.norm(s_c - q_ref) - np.linalg.norm(s_r - q_ref)) <= tol
        w = rng.uniform(0.2, 2.0, 7)
        s_c, s_r = ik.nearest(T, q_ref, weights=w), ref.nearest(T, q_ref, weights=w)
        assert abs(np.sum(w * (s_c - q_ref) ** 2) - np.sum(w * (s_r - q_ref) ** 2)) <= tol


def test_compiled_forward_kinematics_equals_pinocchio(tip_ik):
    ik = _compiled(tip_ik)
    rng = np.random.default_rng(17)
    Q = rng.uniform(ik.arm.lower - 1.0, ik.arm.upper + 1.0, (50, 7))
    F = ik._c.fk(Q)
    for q, f in zip(Q, F, strict=True):
        assert np.abs(f - ik.arm.fk(q)).max() <= 1e-12


def test_compiled_check_refuses_a_wrong_or_out_of_limit_answer(hand_ik):
    ik = _compiled(hand_ik)
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.5, 0.6])
    T = ik.arm.fk(q)
    moved = q.copy()
    moved[2] += 2e-9  # moves the hand by > 1e-9
    outside = q.copy()
    outside[3] = ik.upper[3] + 1e-6
    ok = ik._c.verify(T[None], np.stack([q, moved, outside, np.full(7, np.nan)])[None])[0]
    assert ok.tolist() == [True, False, False, False]
    # the pose check of solve's fast path refuses what as_pose refuses, with its message
    bad = T.copy()
    bad[0, 0] += 1e-3
    for call in (lambda T: ik.solve(T, 0.0), lambda T: ik.nearest(T, q), ik.intervals):
        with pytest.raises(InvalidInput, match="rigid"):
            call(bad)
    for q_ref in (np.full(7, np.nan), np.full(7, 2e6)):  # the fast path of nearest tests q_ref too
        with pytest.raises(InvalidInput, match="q_ref"):
            ik.nearest(T, q_ref)
    assert len(ik.solve(T.tolist(), q[6])) == len(ik.solve(T, q[6])) >= 1


# -- nearest with a margin to the limits ---------------------------------------------------------
def test_nearest_with_margin_keeps_the_joints_inside_when_the_pose_allows(hand_ik):
    rng = np.random.default_rng(18)
    arm = hand_ik.arm
    m = 0.1
    kept = 0
    for q in rng.uniform(arm.lower + 0.2, arm.upper - 0.2, (8, 7)):
        T = arm.fk(q)
        r = rng.uniform(arm.lower, arm.upper)
        s = hand_ik.nearest(T, r, margin=m)
        _check_answer(hand_ik, s, T)
        assert np.all(s >= arm.lower + m - 1e-12) and np.all(s <= arm.upper - m + 1e-12)
        # q itself keeps the margin (0.2 > 0.1), so the answer is no farther than q
        assert np.linalg.norm(s - r) <= np.linalg.norm(q - r) + 1e-9
        kept += 1
    assert kept == 8
    # a pose reachable only with a joint on its limit: the nearest within the full limits
    q = np.array([0.3, -0.5, 0.2, arm.upper[3], 0.4, 1.5, 0.6])
    T = arm.fk(q)
    s = hand_ik.nearest(T, q, margin=0.2)
    _check_answer(hand_ik, s, T)
    with pytest.raises(InvalidInput, match="margin"):
        hand_ik.nearest(T, q, margin=-0.1)
    with pytest.raises(InvalidInput, match="margin"):
        hand_ik.nearest(T, q, margin=2.0)
