"""Properties of every ArmarIK entry point on poses T = fk(q) of in-limit configurations q.

The configurations have joints exactly at their limits (θ4 = 0 is the stretched arm), several at
once, and inside: the answer reproduces T (Pinocchio FK), stays within the limits, ``nearest`` is no
farther from q_ref than q (and matches a dense independent scan), the compiled and Python paths
agree, and nothing says unreachable. Seeded (derandomized) and bounded.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

import planner as pl
from planner.ik.armar.closed_form import branch_scalar, solve_arrays, wrist_center

ARM = pl.robots.armar7()
LO, HI = ARM.lower, ARM.upper
COMPILED = pl.ik.ArmarIK(ARM)
PYTHON = pl.ik.ArmarIK(ARM, compiled=False)
SETTINGS = dict(derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FK_TOL = 1e-9


def fk_error(q, T) -> float:
    F = ARM.fk(q)
    return max(np.linalg.norm(F[:3, 3] - T[:3, 3]), np.abs(F[:3, :3] - T[:3, :3]).max())


def check_solution(q, T):
    assert fk_error(q, T) <= FK_TOL
    assert np.all(q >= LO) and np.all(q <= HI)


@st.composite
def configurations(draw, *, family=None):
    """Configurations q within the limits, of one ``family``; None draws the family too.

    ``family`` is "stretched" (θ4 = 0), "limits" (1–3 joints exactly at a limit, θ4 = 0 among them
    or not) or "interior".
    """
    family = family or draw(st.sampled_from(["stretched", "limits", "interior"]))
    # a joint not put at a limit is at least 0.1 % of its range inside (θ4 ≥ 2.5 mrad: not
    # within rounding of the stretched arm, whose dense check below differs)
    u = np.array(draw(st.lists(st.floats(0.001, 0.999), min_size=7, max_size=7)))
    q = LO + u * (HI - LO)
    if family == "stretched":
        q[3] = LO[3]
    elif family == "limits":
        joints = draw(st.lists(st.integers(0, 6), min_size=1, max_size=3, unique=True))
        for j in joints:
            q[j] = HI[j] if draw(st.booleans()) else LO[j]
    return q


def references():
    return st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7).map(lambda u: LO + np.array(u) * (HI - LO))


def distance(q, q_ref, w=None) -> float:
    w = np.ones(7) if w is None else w
    return float(np.sqrt(np.sum(w * (q - q_ref) ** 2)))


@settings(max_examples=200, **SETTINGS)
@given(q=configurations(), q_ref=references())
def test_every_entry_point_reproduces_the_pose(q, q_ref):
    T = ARM.fk(q)
    answers = {}
    for name, ik in (("compiled", COMPILED), ("python", PYTHON)):
        ivs = ik.intervals(T)
        # q[0] belongs to the feasible set (an isolated point or an interval end within rounding)
        assert min(max(lo - q[0], q[0] - hi, 0.0) for lo, hi in ivs) <= 1e-7
        for lo, hi in ivs:
            for t in (lo, 0.5 * (lo + hi), hi):
                sols = ik.solve(T, t)
                assert len(sols) >= 1
                for s in sols:
                    check_solution(s, T)
        every = ik.solve_all(T, per_interval=3)
        assert len(every)
        for s in every:
            check_solution(s, T)
        near = ik.nearest(T, q_ref)
        check_solution(near, T)
        assert distance(near, q_ref) <= distance(q, q_ref) + 1e-6
        human = ik.humanlike(T)
        check_solution(human, T)
        ends = np.array([t for iv in ivs for t in iv] + [q[0]])
        Q, ok = ik.solve_batch(np.broadcast_to(T, (len(ends), 4, 4)), ends)
        assert ok[:-1].any(axis=1).all()  # every interval end has a solution
        for s in Q[ok]:
            check_solution(s, T)
        answers[name] = (ivs, near, human)
    (iv_c, near_c, human_c), (iv_p, near_p, human_p) = answers["compiled"], answers["python"]
    assert len(iv_c) == len(iv_p)
    np.testing.assert_allclose(np.array(iv_c), np.array(iv_p), atol=1e-7)
    assert abs(distance(near_c, q_ref) - distance(near_p, q_ref)) <= 1e-6
    w = np.array([1.0, 1, 1, 1, 0, 0, 0])
    m = np.zeros(7)
    m[:4] = COMPILED.humanlike_posture(T).q_model
    assert abs(distance(human_c, m, w) - distance(human_p, m, w)) <= 1e-6


def dense_nearest(T, q, q_ref) -> tuple[float, np.ndarray]:
    """The nearest solution to q_ref by an independent dense scan, refined: (distance, q).

    Stretched arm (θ4 = 0): θ1, θ2, θ6, θ7 and θ3 + θ5 are those of q (Table I: A3 A4 A5
    depends on θ3 + θ5 only at θ4 = 0); θ3 is scanned over its range. Otherwise both
    branches of the closed form on 200,001 θ1 values, the best cells refined by a bounded
    scalar minimization; only in-limit points count.
    """
    if q[3] == LO[3]:
        a, b = LO[2], HI[2]
        for _ in range(3):  # the best of 200,001 θ3, then of 20,001 around it, twice
            t = np.linspace(a, b, 200001 if a == LO[2] else 20001)
            th5 = LO[4] - 1e-12 + np.mod(q[2] + q[4] - t - LO[4] + 1e-12, 2 * np.pi)  # into θ5's turn
            Q = np.tile(q, (t.size, 1))
            Q[:, 2], Q[:, 4] = t, th5
            Q = np.clip(Q[th5 <= HI[4] + 1e-12], LO, HI)
            d = np.linalg.norm(Q - q_ref, axis=1)
            k = int(np.argmin(d))
            a, b = max(Q[k, 2] - 2 * (t[1] - t[0]), LO[2]), min(Q[k, 2] + 2 * (t[1] - t[0]), HI[2])
        return float(d[k]), Q[k]
    w = wrist_center(T, ARM.dh.lengths["l_h"])
    lengths = tuple(ARM.dh.lengths[k] for k in ("l_s", "l_u", "l_f"))
    th = np.linspace(LO[0], HI[0], 200001)
    Q, exists, inlim = solve_arrays(lengths, LO, HI, w, T[:3, :3], th, clip=False)
    ok = exists & inlim.all(axis=-1)
    d = np.where(ok, np.linalg.norm(Q - q_ref, axis=-1), np.inf)
    best, best_q = np.inf, None
    for s in (0, 1):
        for i in np.argsort(d[:, s])[:3]:
            if not np.isfinite(d[i, s]):
                continue
            a, b = th[max(i - 1, 0)], th[min(i + 1, th.size - 1)]

            def f(t, s=s):
                x = branch_scalar(lengths, list(LO), list(w), T[:3, :3].tolist(), t, s)
                if x is None or np.any(np.array(x) < LO - 1e-10) or np.any(np.array(x) > HI + 1e-10):
                    return 1e9  # infeasible (finite: the bounded search does arithmetic on it)
                return np.linalg.norm(np.array(x) - q_ref)

            r = minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
            for t, v in ((r.x, r.fun), (th[i], d[i, s])):
                if v < min(best, 1e9):
                    x = branch_scalar(lengths, list(LO), list(w), T[:3, :3].tolist(), t, s)
                    best, best_q = v, np.array(x)
    return best, best_q


@settings(max_examples=25, **SETTINGS)
@given(q=configurations(), q_ref=references())
def test_nearest_matches_a_dense_scan(q, q_ref):
    T = ARM.fk(q)
    d_dense, q_dense = dense_nearest(T, q, q_ref)
    if distance(q, q_ref) < d_dense:  # q itself: an isolated point (two limits crossing) escapes a scan
        d_dense, q_dense = distance(q, q_ref), q
    for ik in (COMPILED, PYTHON):
        near = ik.nearest(T, q_ref)
        # never worse than any scanned solution, and the same minimum (up to the scan's resolution)
        assert distance(near, q_ref) <= d_dense + 1e-9
        assert distance(near, q_ref) >= d_dense - 1e-6
        if d_dense - distance(near, q_ref) < 1e-9:
            np.testing.assert_allclose(near, q_dense, atol=1e-6)


@settings(max_examples=15, **SETTINGS)
@given(
    q=configurations(),
    step=st.lists(st.floats(-0.02, 0.02), min_size=7, max_size=7),
    humanlike=st.booleans(),
)
def test_follow_a_short_path_riding_the_same_limits(q, step, humanlike):
    # the joints that q has at a limit stay there along the path (θ4 = 0: stretched all along)
    at = (q == LO) | (q == HI)
    qs = np.clip(q + np.linspace(0.0, 1.0, 5)[:, None] * np.where(at, 0.0, step), LO, HI)
    Ts = ARM.fk_batch(qs)
    for ik in (COMPILED, PYTHON):
        traj = ik.follow(Ts, humanlike=humanlike)
        for qi, T in zip(traj.q, Ts, strict=True):
            check_solution(qi, T)


# the issue's example (compiled path, the default): nearest returned a hand 0.148 m away
ISSUE_Q = np.array([0.8769477693405898, 0.29255250136915945, 0.06367209104850868, 0.0, 0.6760289371872846,
                    0.4726629306032164, 0.488403460905924])  # fmt: skip
ISSUE_REF = np.array([0.19371526892013935, -0.040779842284160095, 0.15483041761152094, 0.022400631063352713,
                      0.36782934729616695, 0.5363584513278019, -0.7708327362223953])  # fmt: skip


@pytest.mark.parametrize("ik", [COMPILED, PYTHON], ids=["compiled", "python"])
def test_the_issue_example(ik):
    T = ARM.fk(ISSUE_Q)
    near = ik.nearest(T, ISSUE_REF)
    check_solution(near, T)
    # the stretched arm: θ1, θ2, θ6, θ7 and θ3 + θ5 are q's; the nearest split of θ3 + θ5 is
    # the closed-form minimum of (θ3 − r3)² + (Σ − θ3 − r5)²: θ3 = (r3 + Σ − r5) / 2
    total = ISSUE_Q[2] + ISSUE_Q[4]
    t = 0.5 * (ISSUE_REF[2] + total - ISSUE_REF[4])
    expect = ISSUE_Q.copy()
    expect[2], expect[4] = t, total - t
    np.testing.assert_allclose(near, expect, atol=1e-9)
    assert ik.intervals(T) == [(near[0], near[0])]
    check_solution(ik.humanlike(T), T)
    for s in ik.solve_all(T):
        check_solution(s, T)


# θ3 = ±90° puts the wrist in the vertical plane of θ1 (θ1 = ψ): with θ2 at ±90° (the upper arm
# vertical) or θ4 at 145° there, that limit's event is a double root c = cos(θ1 − ψ) = 1, which
# came out as 1 + ε, dropped the point and said "unreachable"
@pytest.mark.parametrize(
    "fixed",
    [{1: LO[1], 2: HI[2]}, {1: HI[1], 2: HI[2]}, {1: LO[1], 2: -np.pi / 2}, {3: HI[3], 2: HI[2]}],
    ids=["theta2=-90,theta3=90", "theta2=90,theta3=90", "theta2=-90,theta3=-90", "theta4=145,theta3=90"],
)
@pytest.mark.parametrize("ik", [COMPILED, PYTHON], ids=["compiled", "python"])
def test_a_limit_event_at_a_double_root(ik, fixed):
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.uniform(LO + 0.01, HI - 0.01)
        for j, v in fixed.items():
            q[j] = v
        T = ARM.fk(q)
        q_ref = rng.uniform(LO, HI)
        near = ik.nearest(T, q_ref)
        check_solution(near, T)
        assert distance(near, q_ref) <= distance(q, q_ref) + 1e-6
        check_solution(ik.humanlike(T), T)
        assert min(max(lo - q[0], q[0] - hi, 0.0) for lo, hi in ik.intervals(T)) <= 1e-7


@pytest.mark.parametrize("ik", [COMPILED, PYTHON], ids=["compiled", "python"])
def test_the_double_root_example(ik):
    # θ2 = −90°, θ3 = 90°: θ2 touches its limit from outside at the single θ1 = ψ = q[0]
    q = np.array([1.0824641990561106, -np.pi / 2, np.pi / 2, 0.33400036569312064, 0.2762835963838069,
                  -0.5707315855859351, 0.773201842426325])  # fmt: skip
    q_ref = np.array([1.163398516305317, -0.9768536870237808, -1.3383644811453852, 1.8134410303038793,
                      4.771873227597974, 0.6742917081124487, -0.4124287166780948])  # fmt: skip
    T = ARM.fk(q)
    near = ik.nearest(T, q_ref)
    check_solution(near, T)
    # q is the only exact solution, but θ2 exceeds −90° by ~1.5e-2 (θ1 − ψ)² only: the θ1 within
    # 2E of ψ (E = √(2 |δc|) = 3.8e-6, the double root's rounding: its probe at ψ − E, the end
    # moved by E from there) have solutions within the limits' tolerance too (θ2 8.6e-13 past
    # −90° at the end), nearer q_ref: the answer lies among them
    assert distance(near, q_ref) <= distance(q, q_ref) + 1e-9
    assert abs(near[0] - q[0]) <= 7.7e-6 and np.abs(near - q).max() <= 1e-5
    check_solution(ik.humanlike(T), T)
    for s in ik.solve_all(T):
        check_solution(s, T)
