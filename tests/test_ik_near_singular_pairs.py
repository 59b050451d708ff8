"""NearIK where both pairs of SRS axes align with the elbow bent (θ2 ≈ θ6 ≈ 0, θ4 away from 0).

The arms are pybullet's iiwa 14 written with 6 and 8 decimals (:mod:`test_ik_near_rounded`'s
``rounded`` fixture, no offsets). At θ2 = θ6 = 0 the ideal arm's solutions of a pose are a
family (θ1 + θ3 and θ5 + θ7 fixed, besides the arm angle), the real arm's are near it with
σ_min(J) ~ 1e-7: there the local solve from q_ref can beat the ideal arm's nearest, and the
one-dimensional descent creeps along the solutions. The truths: the arm's own Pinocchio FK, q
itself (a solution within the limits) and the numeric IK's answers from q_ref and from q, each
descended toward q_ref (:meth:`Polisher.descend` and :meth:`Polisher.descend_flat`) and
checked (pose to 1e-12, limits).
"""

import math

import numpy as np
from conftest import derandomized
from hypothesis import example, given
from hypothesis import strategies as st
from test_ik_near_rounded import pose_error, rounded  # noqa: F401 (the fixture)

import planner as pl


def multistart(arm, ik, T, q, q_ref, starts) -> tuple[float, str]:
    """Return (the least ‖x − q_ref‖ over q and the numeric IK's descended answers, the start that found it).

    The numeric IK (closed_form=False, tol 1e-12) from q_ref, q and each of ``starts`` (n, 7);
    each answer is descended toward q_ref by the two descents, three rounds, a step kept where
    it is nearer and passes NearIK's check (FK to 1e-12 within the limits): solutions found
    without NearIK's seeds. The start is "q", "q_ref" or "random i".
    """
    best, where = float(np.linalg.norm(q - q_ref)), "q"
    for name, start in [("q_ref", q_ref), ("q", q)] + [(f"random {i}", s) for i, s in enumerate(starts)]:
        try:
            y = pl.ik.solve_numeric(arm, T, start, closed_form=False, tol=1e-12)
        except pl.errors.PlannerError:
            continue
        for _ in range(3):
            for step in (ik._polisher.descend, ik._polisher.descend_flat):
                x = step(T, y, q_ref, tol=5e-13)
                if np.linalg.norm(x - q_ref) < np.linalg.norm(y - q_ref) and ik._passes(T, x[None])[0]:
                    y = x
        if pose_error(arm, y, T) <= 1e-12 and np.all(y >= arm.lower) and np.all(y <= arm.upper):
            if float(np.linalg.norm(y - q_ref)) < best:
                best, where = float(np.linalg.norm(y - q_ref)), name
    return best, where


def independent_best(arm, ik, T, q, q_ref) -> float:
    """The least ‖x − q_ref‖ over q and the numeric IK's answers from q_ref and q (:func:`multistart`)."""
    return multistart(arm, ik, T, q, q_ref, [])[0]


def check(arm, ik, q, q_ref) -> None:
    """nearest(fk(q), q_ref) is in the limits, on the pose (1e-12), no farther than the independent best."""
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= arm.lower) and np.all(s <= arm.upper) and pose_error(arm, s, T) <= 1e-12
    best = independent_best(arm, ik, T, q, q_ref)
    assert np.linalg.norm(s - q_ref) <= best + 1e-9, (q.tolist(), q_ref.tolist())


def test_known_miss_local_solve_at_both_pairs(rounded):  # noqa: F811
    """srs3's held-out pose (6 decimals; θ2 = −6.8e-10, θ6 = 7.4e-11, θ4 = −0.84).

    nearest answered 2.6422 from q_ref, the numeric IK from q_ref (descended) 2.6417: the local
    solve from q_ref had beaten the ideal arm's nearest (2.837) and was returned without the
    descent over its near-flat solutions, nor the other seeds' competition.
    """
    arm, ik = rounded(6, 0.0, 0)
    q = np.array([-0.9423635902821443, -6.79569127781618e-10, 2.1313691801465806, -0.8402957329949601,
                  0.4530533766680871, 7.44025523419733e-11, 0.4811933368969443])  # fmt: skip
    q_ref = np.array([2.2384809635003284, 1.354287508666137, -0.3889207814340594, -1.0820160381977688,
                      0.8756207036033223, 0.37043640062994854, 2.5630781113390877])  # fmt: skip
    check(arm, ik, q, q_ref)


@st.composite
def both_pairs(draw):
    """Draw (digits, q fractions, θ2, θ4 side and size, θ6, edges, q_ref fractions)."""
    digits = draw(st.sampled_from([6, 8]))
    u = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    small = [draw(st.sampled_from([-1.0, 1.0])) * draw(st.sampled_from([0.0, 1e-12, 1e-10, 1e-8, 1e-6]))
             for _ in range(2)]  # fmt: skip
    bend = draw(st.sampled_from([-1.0, 1.0])) * draw(st.floats(0.05, 2.0))
    edge = np.zeros(7, dtype=int)
    for j in draw(st.lists(st.sampled_from([0, 2, 4, 6]), max_size=2, unique=True)):
        edge[j] = draw(st.sampled_from([-1, 1]))
    u_ref = np.array(draw(st.lists(st.floats(0.02, 0.98), min_size=7, max_size=7)))
    return digits, u, small, bend, edge, u_ref


def pair_case(arm, case) -> tuple[np.ndarray, np.ndarray]:
    """(q, q_ref) of a :func:`both_pairs` draw on ``arm``.

    q on its limits where ``edge`` says so, else at the fractions u of its ranges; θ2 and θ6
    the draw's small values, θ4 bent by ``bend`` (within its upper limit); q_ref at u_ref.
    """
    _, u, small, bend, edge, u_ref = case
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = np.where(edge < 0, lo, np.where(edge > 0, hi, lo + u * (hi - lo)))
    q[1], q[3], q[5] = small[0], math.copysign(min(abs(bend), hi[3]), bend), small[1]
    return q, lo + u_ref * (hi - lo)


@derandomized(6)
@given(case=both_pairs())
def test_nearest_at_both_pairs_aligned(rounded, case):  # noqa: F811
    """Across the family: nearest no farther than q, nor the numeric IK's descended answers.

    q_ref within its limits (0.02 … 0.98 of each range, as :mod:`test_ik_near_aligned` draws
    it); with q_ref on every lower limit NearIK keeps the ideal arm's nearest, away from the
    families (:func:`test_known_miss_ideal_closed_form_at_both_pairs`).
    """
    arm, ik = rounded(case[0], 0.0, 0)
    check(arm, ik, *pair_case(arm, case))


def test_known_miss_ideal_closed_form_at_both_pairs(rounded):  # noqa: F811
    """Found by test_nearest_at_both_pairs_aligned with q_ref drawn on the limits (6 decimals).

    θ2 = θ6 = 0, θ4 = −1, q_ref = the lower limits: nearest answered 5.107 (the norm ‖s − q_ref‖),
    the ideal arm's (and the widened arm's) closed-form nearest, where q is at 3.566 and its
    descent 3.5019106014. The ideal arm's closed form is right for its own arm here: a ψ scan
    (20001 samples and log-spaced windows to 1e-14 around the extremes of both triples) and
    solve_numeric on the ideal arm from 33 starts (q, q_ref, the family member nearest q_ref, 30
    random), each descended, find nothing nearer than 5.107. On this arm axes 1 and 3 at θ2 = 0
    are 3.5e-7 rad apart and axes 5 and 7 6.5e-7 (about x, which θ6 cannot take up), so the pose
    is ~6e-7 off the ideal arm's families: its solutions near them fix both splits, and none is
    near q (0.84 rad at the nearest). (SrsIK on the nominal iiwa 14 answers 3.471 for ITS fk(q),
    an exact family; for this T, 5.107 too.) The miss is NearIK's: its ideal seed is away from the
    singular configuration, so NearIK._doubtful let it stand without the pair families' seeds.
    With _doubtful also true where the ideal arm's pose is within FAMILY_GAP of an aligned family
    (NearIK._pair_extremes) NearIK answered 3.5019106036, still 2.2e-9 farther than the descent
    from q, both inside the 5e-13 tolerance band across the self-motion; moved across it
    (NearIK._banded), 3.5019105377.
    """
    arm, ik = rounded(6, 0.0, 0)
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = lo + np.array([0.0625, 0.5, 0.0625, 0.5, 0.0625, 0.5, 0.25]) * (hi - lo)
    q[1], q[3], q[5] = 0.0, -1.0, 0.0
    check(arm, ik, q, lo.copy())


def test_pair_members_stay_on_their_families(rounded, monkeypatch):  # noqa: F811
    """The pair families' seeds keep the member's θ_a + s θ_b (mod 2π) within both joints' limits.

    θ2 = θ6 = 0, θ4 = −1 (6 decimals), q_ref's θ1 and θ7 near their limits, so that the weighted
    projection onto the pairs' sums lies beyond them: each seed (captured where it enters the
    reduced iteration) must be on its member's family (the sum to 1e-12, mod 2π), within the
    limits, and no farther from q_ref on the pair's joints than the nearest member found by
    dense sampling of θ_a over its range (every 2π shift of θ_b within its range).
    """
    from planner.ik import near

    arm, ik = rounded(6, 0.0, 0)
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = lo + np.array([0.5, 0.5, 0.3, 0.5, 0.7, 0.5, 0.5]) * (hi - lo)
    q[1], q[3], q[5] = 0.0, -1.0, 0.0
    q_ref = lo + np.array([0.99, 0.5, 0.02, 0.4, 0.98, 0.55, 0.01]) * (hi - lo)
    T = arm.fk(q)
    seeds = []
    real = near.reduced_solve

    def capture(search, y, F, *args, **kwargs):
        seeds.append(np.array(y, dtype=float))
        return real(search, y, F, *args, **kwargs)

    monkeypatch.setattr(near, "reduced_solve", capture)
    monkeypatch.setattr(ik, "_pair_landed", lambda *args, **kwargs: [])  # (landings: off the family)
    ik._pair_members(T, q_ref, None, [q])
    assert seeds
    omega = pl.ik.numeric_lm.chain_of(arm).error_jacobian(q, T[:3, 3], T[:3, :3])[1][3:]
    grid = np.linspace(0.0, 1.0, 200001)
    for y in seeds:
        assert np.all(y >= lo) and np.all(y <= hi), y.tolist()
        for a, b in ((0, 2), (4, 6)):
            s = float(np.sign(omega[:, a] @ omega[:, b]))
            total = q[a] + s * q[b]
            off = (y[a] + s * y[b] - total + math.pi) % (2.0 * math.pi) - math.pi
            assert abs(off) <= 1e-12, (a, off)
            ta = lo[a] + grid * (hi[a] - lo[a])
            best = math.inf
            for m in range(-3, 4):
                tb = s * (total + 2.0 * math.pi * m - ta)
                ok = (tb >= lo[b]) & (tb <= hi[b])
                if ok.any():
                    best = min(best, float(((ta[ok] - q_ref[a]) ** 2 + (tb[ok] - q_ref[b]) ** 2).min()))
            got = (y[a] - q_ref[a]) ** 2 + (y[b] - q_ref[b]) ** 2
            assert got <= best + 1e-9, (a, got, best)


# benchmarks/ik_near_heldout.py --seed 515151, pose 70: (digits, fractions of the ranges, θ2 and θ6, θ4, ...)
HELD_OUT_70 = (
    8,
    np.array([0.5948633544212008, 0.5000000000238732, 0.13334474374163957, 0.7878186691062377,
              0.7726685495728433, 0.49999999997612676, 0.4631488226323569]),
    [1e-10, -1e-10],
    1.2056120205292511,
    np.zeros(7, dtype=int),
    np.array([0.21497152692620194, 0.825832200240095, 0.12429813571028255, 0.9414891847923095,
              0.6984283741850448, 0.14148638607005853, 0.17070078433600133]),
)  # fmt: skip


@derandomized(8)
@given(case=both_pairs())
@example(case=HELD_OUT_70)
def test_nearest_at_both_pairs_against_random_starts(rounded, case):  # noqa: F811
    """Across the family, the held-out truth: nearest no farther than the multistart's best.

    The best of q and the numeric IK's descended answers from q_ref, q and 8 random starts
    (:func:`multistart`).

    The example is held-out 515151 pose 70 (θ2 = 1e-10, θ6 = −1e-10, θ4 = 1.2056): nearest
    answered 3.29376 from q_ref, the pair members' seeds (q_ref projected onto both pairs' sums,
    the members' own splits) all slid into a farther arc of the real solution curve, where the
    numeric IK from q_ref, descended, reaches 3.27516. With the landings of a lattice over the
    pair family (:func:`planner.ik.aligned.pair_landings`): 3.27406.
    """
    arm, ik = rounded(case[0], 0.0, 0)
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q, q_ref = pair_case(arm, case)
    T = arm.fk(q)
    s = ik.nearest(T, q_ref)
    assert np.all(s >= lo) and np.all(s <= hi) and pose_error(arm, s, T) <= 1e-12
    starts = np.random.default_rng(int(1e6 * case[1][0])).uniform(lo, hi, (8, 7))
    best, where = multistart(arm, ik, T, q, q_ref, starts)
    assert np.linalg.norm(s - q_ref) <= best + 1e-9, (q.tolist(), q_ref.tolist(), where)


def test_pair_landings_of_one_pair_are_the_triples_lattice_of_that_pair(rounded):  # noqa: F811
    """pair_landings over one pair (a, b) lands the points landings does for the set A = {a, b}.

    Both cover the family θ_a + s θ_b = c (θ_(a+b)/2 = 0) with the same lattice and land it with
    F = {a}; over both pairs the product of the two lattices, whose points the reduced iteration
    solves (F the pairs' first joints).
    """
    from planner.ik import aligned

    arm, ik = rounded(6, 0.0, 0)
    lo, hi = np.asarray(arm.lower, float), np.asarray(arm.upper, float)
    q = lo + np.array([0.3, 0.5, 0.6, 0.7, 0.4, 0.5, 0.8]) * (hi - lo)
    q[1], q[5] = 1e-9, 0.0
    search = ik._polisher._search(arm.fk(q))
    senses = np.ones(7)
    for a, b in ((0, 2), (4, 6)):
        A = np.isin(np.arange(7), [a, b])
        want = aligned.landings(search, q, A, senses, lo, hi, spacing=0.25)
        got = aligned.pair_landings(search, q, [(a, b)], senses, lo, hi, spacing=0.25)
        assert len(got) > 10
        np.testing.assert_array_equal(got, want)
    both = aligned.pair_landings(search, q, [(0, 2), (4, 6)], senses, lo, hi, spacing=0.25)
    assert len(both) > len(want) and np.all(both >= lo) and np.all(both <= hi)
    # the points seed reduced_solve (F = the pairs' first joints): most reach the pose
    F = np.isin(np.arange(7), [0, 4])
    reached = sum(aligned.reduced_solve(search, z, F, lo, hi, tol=1e-13)[1] <= 5e-13 for z in both[::25])
    assert reached >= 0.5 * len(both[::25])
