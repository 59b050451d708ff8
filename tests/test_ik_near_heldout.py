"""NearIK.nearest at aligned axes: poses of held-out runs where it was farther than a multistart truth.

The truth is found without NearIK's seeds: the numeric IK (``solve_numeric``, closed_form=False)
from q_ref, from q and from 8 seeded random configurations within the limits, each answer
descended toward q_ref by the polisher's two descents (:meth:`Polisher.descend` and
:meth:`Polisher.descend_flat`, three rounds, a step kept where it is nearer and passes NearIK's
check: FK to 1e-12 within the limits). ``nearest`` must be in the limits, reproduce the pose to
1e-12 and be no farther from q_ref than that truth (+1e-9 rad).
"""

import numpy as np
from conftest import derandomized
from hypothesis import given
from hypothesis import strategies as st
from test_ik_near_rounded import pose_error, rounded  # noqa: F401 (the fixture)
from test_ik_near_singular_pairs import both_pairs, multistart, pair_case

import planner as pl
from planner.ik import analytic


def multistart_best(arm, ik, T, q, q_ref, *, starts: int = 8, seed: int = 0) -> float:
    """Return the least ‖x − q_ref‖ over q and the numeric IK's descended answers (module docstring)."""
    randoms = np.random.default_rng(seed).uniform(arm.lower, arm.upper, (starts, 7))
    return multistart(arm, ik, T, q, q_ref, randoms)[0]


def check(arm, ik, q, q_ref) -> None:
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper) and pose_error(arm, s, T) <= 1e-12
    best = multistart_best(arm, ik, T, q, q_ref)
    assert np.linalg.norm(s - q_ref) <= best + 1e-9, (float(np.linalg.norm(s - q_ref)), best)


def test_numeric_answer_descended_over_its_flat_set(iiwa14):
    """The rtb iiwa 14 at the aligned corner (held-out seed 626262, pose 2; θ2 = θ4 = −1e-12, θ6 = −1e-10).

    nearest answered 5.0937 (odd joints on their limits): the three nearest distinct answers,
    5.09, 5.23 and 5.66, were flat-descended and stayed; the numeric IK's answer from q_ref
    (5.974, 4th by distance) was not, and its flat solution set leads to 4.6933 (so do those
    of every random start's answer).
    """
    ik = analytic(iiwa14)
    q = np.array([-2.4245473753142166, -1e-12, -2.9668, -1e-12, 2.7227935761821502, -1e-10,
                  -2.1892124562442135])  # fmt: skip
    q_ref = np.array([2.313834178109822, -1.4802709559494194, 2.587191057006523, -0.25996658769503256,
                      -1.987881409748143, 0.7724908015092247, -1.5300950372222772])  # fmt: skip
    check(iiwa14, ik, q, q_ref)


def test_answer_moved_across_its_tolerance_band(rounded):  # noqa: F811
    """6-decimal iiwa, θ2 ≈ θ6 ≈ 0 with the elbow bent (held-out seed 626262, pose 72; θ5 on its limit).

    σ_min(J) = 4.6e-8 (2.4e-8 σ_max): nearest's descents stopped at 0.0115357503, another
    descent's (from a random start) at 0.0115357343, 1.4e-8 rad away along θ1 − θ3, both
    reproducing T to 4.7e-13; the band's nearest point (Polisher.descend_band) is nearer still.
    """
    arm, ik = rounded(6, 0.0, 0)
    q = np.array([2.151186344967984, 1e-10, 2.3161829018164894, 0.872164752802618, -2.96706, -0.0,
                  0.8820412408776113])  # fmt: skip
    q_ref = np.array([2.1463763914604974, -0.0029053497875854146, 2.3242454583239756, 0.8710385783043907,
                      -2.96706, 0.005950588124503897, 0.8818776928108141])  # fmt: skip
    check(arm, ik, q, q_ref)


def test_descent_stop_on_the_rtb_iiwa_at_the_shoulder_pair(iiwa14):
    """The rtb iiwa 14, θ2 = 1e-12, θ6 = −1e-8, θ4 = −1.1 (held-out seed 626262, pose 65; θ3 on its limit).

    nearest's descent stopped 5.5e-9 farther than the multistart truth's (σ_min(J) = 1.1e-4
    σ_max): the band's step along J's null space went on, 1.7e-8 nearer than the truth.
    """
    ik = analytic(iiwa14)
    q = np.array([0.26988024115121423, 1e-12, -2.9668, -1.0956420612137152, -0.6465586206536256, -1e-08,
                  2.3252183167347056])  # fmt: skip
    q_ref = np.array([0.24908678115874905, 0.05641440631922314, -2.9668, -1.2799027284433604,
                      -0.816921809887203, 0.22877340740058155, 2.3849237762102047])  # fmt: skip
    check(iiwa14, ik, q, q_ref)


@derandomized(8)
@given(case=both_pairs())
def test_descend_band_keeps_a_solution_no_farther(rounded, case):  # noqa: F811
    """Polisher.descend_band from q (a solution) at both pairs: FK to its tol, in the limits, no farther.

    The arm's own Pinocchio FK decides (not the compiled chain the step uses), against q itself.
    """
    arm, ik = rounded(case[0], 0.0, 0)
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q, q_ref = pair_case(arm, case)
    T = arm.fk(q)
    p = ik._polisher.descend_band(T, q, q_ref, tol=5e-13)
    assert np.all(p >= lo) and np.all(p <= hi)
    assert pose_error(arm, p, T) <= max(5e-13, pose_error(arm, q, T))
    assert np.linalg.norm(p - q_ref) <= np.linalg.norm(q - q_ref)


def converged(arm, ik, T, start, q_ref, *, rounds: int = 40) -> float:
    """Return ‖x − q_ref‖ of the numeric IK's answer from start, descended until a round gains nothing.

    A round is :meth:`Polisher.descend_flat` then :meth:`Polisher.descend`, each step kept where
    it is nearer and passes NearIK's check (FK to 1e-12 within the limits), as in
    :func:`multistart`, but until it stops (the multistart's three rounds stop short where the
    descents creep).
    """
    y = pl.ik.solve_numeric(arm, T, start, closed_form=False, tol=1e-12)
    for _ in range(rounds):
        before = float(np.linalg.norm(y - q_ref))
        for step in (ik._polisher.descend_flat, ik._polisher.descend):
            x = step(T, y, q_ref, tol=5e-13)
            if np.linalg.norm(x - q_ref) < np.linalg.norm(y - q_ref) and ik._passes(T, x[None])[0]:
                y = x
        if not float(np.linalg.norm(y - q_ref)) < before:
            break
    assert np.all(y >= arm.lower) and np.all(y <= arm.upper) and pose_error(arm, y, T) <= 1e-12
    return float(np.linalg.norm(y - q_ref))


def test_flat_descent_creeping_to_a_bound_goes_on(iiwa14):
    """The rtb iiwa 14, shoulder triple aligned (θ2 = −1e-10, θ4 = 0), θ5 on its limit (held-out 959595/77).

    nearest answered 0.0141557255: the flat descent's four rounds each still gained 1e-6 … 1e-5
    rad, and the descent from q goes on to 0.0141390022 in eight (θ5 on its bound), which
    the multistart's three rounds did not reach either (0.0141556227).
    """
    ik = analytic(iiwa14)
    q = np.array([-1.517234508394769, -1e-10, 1.4573400471427114, -0.0, -2.9668, -1.8261309195369513,
                  -2.132095388277213])  # fmt: skip
    q_ref = np.array([-1.5197456019245015, 0.004087447535075799, 1.4501216002603212, -0.008445151524363308,
                      -2.9668, -1.8214460310765426, -2.126344491263928])  # fmt: skip
    T = iiwa14.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= iiwa14.lower) and np.all(s <= iiwa14.upper) and pose_error(iiwa14, s, T) <= 1e-12
    assert np.linalg.norm(s - q_ref) <= converged(iiwa14, ik, T, q, q_ref) + 1e-9


def test_nearest_reduced_solution_flattened_without_the_slide(rounded):  # noqa: F811
    """6-decimal iiwa at the aligned corner (θ2 = 1e-8, θ4 = θ6 = 1e-6; held-out 959595, pose 9).

    nearest answered 2.7584, the multistart 2.7325 (from the run's random start 4, below): the
    nearest reduced solution (2.9932 from q_ref), slid along its curve, ended in a farther basin
    (2.9656, flattened 2.9646), while the solutions there are numerically a sheet (σ₆(J) ~ 7e-13
    σ₁), over which the flat descent from the same point reaches 2.6948.
    """
    arm, ik = rounded(6, 0.0, 0)
    q = np.array([-2.522990177609057, 1e-08, 0.0450739833051661, 1e-06, 1.6519040201481854, 1e-06,
                  0.4578205019224497])  # fmt: skip
    q_ref = np.array([-1.1797229363442183, -0.6994245757558835, -2.260837987982497, -0.6931651884851222,
                      -0.6844395506087251, 1.2301471957643768, 1.6314383520192766])  # fmt: skip
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper) and pose_error(arm, s, T) <= 1e-12
    start = np.array([-0.6925577148936224, 0.8841845262304933, -1.1854902742839954, -0.2944105786476412,
                      0.8744407011905744, -0.8106050837276695, 0.4129154286423713])  # fmt: skip
    assert np.linalg.norm(s - q_ref) <= multistart(arm, ik, T, q, q_ref, start[None])[0] + 1e-9


def test_numeric_answer_to_the_pose_competes_apart(rounded):  # noqa: F811
    """6-decimal iiwa at the aligned corner (θ2 = −1e-10, θ4 = 1e-6, θ6 = 0; held-out 282828, pose 9).

    nearest answered 0.348555, the numeric IK from q_ref (tol 1e-12), descended, 0.347959: inside
    nearest the numeric IK ran at its default tol 1e-10 and stopped 4.5e-11 short (no finish
    reached the pose from there); asked for 1e-12 it reached the pose 1e-4 from the local solve,
    displaced it among the answers flat-descended (0.3498 → 0.34855) and itself stopped at
    0.34909 (the flat step first, onto the sheet's edge).
    """
    arm, ik = rounded(6, 0.0, 0)
    q = np.array([-1.9970991802984006, -1e-10, 2.5560557668478916, 1e-06, 0.8190083350884532, 0.0,
                  2.8531815939147678])  # fmt: skip
    q_ref = np.array([-2.057948847061522, 0.12363897686720243, 2.818878129381061, -0.023977308447824256,
                      0.6967062574250056, 0.278774871559526, 2.686563579713501])  # fmt: skip
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper) and pose_error(arm, s, T) <= 1e-12
    assert np.linalg.norm(s - q_ref) <= multistart(arm, ik, T, q, q_ref, np.zeros((0, 7)))[0] + 1e-9


def test_stalled_landings_finished_by_the_numeric_ik(rounded):  # noqa: F811
    """6-decimal iiwa at the aligned corner, θ3 on its limit (held-out 404040, pose 42).

    The pose is near a maximum of the real arm's reach over the family: the reduced solves from
    the landings stopped 1e-12 … 1e-8 short, only one of 16 reached the pose (4.58 from q_ref),
    and nearest answered 3.5679; the numeric IK from the benchmark's random start 2 (below),
    descended, reached 2.9584, and from the stalled landings 2.53 … 2.97.
    """
    arm, ik = rounded(6, 0.0, 0)
    q = np.array([0.04304184947380607, -1e-10, 2.96706, 1e-12, -0.6150373568604217, 1e-06,
                  -1.3796324961995259])  # fmt: skip
    q_ref = np.array([2.2947661548498113, 1.0475517824711176, -0.9468556859931625, 1.0296136470889707,
                      -2.34707716470399, 0.7011504833710882, 0.7594297729429793])  # fmt: skip
    start = np.array([1.6979906126673567, -0.8222810591691623, -2.2049749046188936, -1.5137908546020662,
                      -0.006280001315133177, -0.2779956592164039, 0.6978092332569443])  # fmt: skip
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper) and pose_error(arm, s, T) <= 1e-12
    assert np.linalg.norm(s - q_ref) <= multistart(arm, ik, T, q, q_ref, start[None])[0] + 1e-9


@st.composite
def corner_poses(draw):
    """Draw (digits, q fractions, θ2, θ4, θ6, edges, q_ref fractions): the aligned corner, q_ref anywhere."""
    digits = draw(st.sampled_from([6, 8]))
    u = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    small = [draw(st.sampled_from([-1.0, 1.0])) * draw(st.sampled_from([0.0, 1e-12, 1e-10, 1e-8, 1e-6]))
             for _ in range(3)]  # fmt: skip
    edge = np.zeros(7, dtype=int)
    for j in draw(st.lists(st.sampled_from([0, 2, 4, 6]), max_size=2, unique=True)):
        edge[j] = draw(st.sampled_from([-1, 1]))
    u_ref = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    return digits, u, small, edge, u_ref


@derandomized(4)
@given(case=corner_poses())
def test_nearest_at_the_corner_against_the_multistart(rounded, case):  # noqa: F811
    """Across the aligned corner (θ2, θ4, θ6 within 0 … 1e-6 of 0): nearest no farther than the multistart.

    The truth of the module docstring with 4 random starts (seeded by the case).
    """
    digits, u, small, edge, u_ref = case
    arm, ik = rounded(digits, 0.0, 0)
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = np.where(edge < 0, lo, np.where(edge > 0, hi, lo + u * (hi - lo)))
    q[1], q[3], q[5] = small
    q_ref = lo + u_ref * (hi - lo)
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= lo) and np.all(s <= hi) and pose_error(arm, s, T) <= 1e-12
    best = multistart_best(arm, ik, T, q, q_ref, starts=4, seed=int(1e6 * u[0]))
    assert np.linalg.norm(s - q_ref) <= best + 1e-9, (q.tolist(), q_ref.tolist())
