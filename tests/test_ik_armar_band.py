"""ArmarIK next to the fold and the stretched elbow at once: δ's band (issue 18).

With θ4 ∈ [1e-5, 1e-2] and θ3 within δ / β of 0 or ±π (β ≈ l_f θ4 / ‖w − S‖ the half-angle of
the elbow's cone, so that θ2 = γ ± δ with δ ∈ [1e-8, 1e-2]), θ3 or θ5 within 1e-12 … 1e-6 of a
limit, and θ1, θ6, θ7 often on one, the pose fixes θ3 and θ5 at q's θ1 only to about
ε / (sin δ sin θ4): every δ' of a band around the computed δ closes the chain to rounding.
q is within the limits and T = fk(q), so q is a solution of T:

- the members of that band (:func:`planner.ik.armar.closed_form.pose_band`) reproduce T by
  forward kinematics to its bound BAND_POSE (plus the closed form's own error);
- ``nearest(T, q)`` is q to 1e-9 + 2e-15 / sin²θ4, on the compiled and the NumPy path;
- q's θ1 is in ``intervals(T)``, to 1e-12 rad where sin θ4 ≥ 1.2e-4 (below, θ3's and θ5's
  tolerance is capped at COND_CAP while their error grows as ε / sin²θ4, and an end next to
  their limit moves with it: to the accuracy below);
- the compiled and the NumPy intervals agree (the two perform the same operations);
- :func:`~planner.ik.armar.closed_form.clip_to_limits` keeps the pose when θ3 + θ5 is just
  outside its range (the clip used to move θ5 alone by θ3's error: a 3e-10 m miss);
- ``nearest(T, q_ref)`` next to a reach end where the branches meet is no farther from q_ref
  than q and than a dense scan of θ1 (the 1-D search returned the end, where the distance is
  flat to rounding, for the interior minimum 1.4e-3 rad nearer).

Below θ4 = 1e-4 (``BELOW``, held-out draws) q's θ1 was outside the intervals by 6e-12 … 5e-10,
or had no solution: the band's member and its margin at the limits scatter by ~1e-10 from one
θ1 to the next, and the solve took a member merely within LIMIT_TOL where the scan asks
−LIMIT_TOL / 2 (members within −LIMIT_TOL / 4 now come first), or the linear model's θ5 and θ6
ranges missed each other by its own error (its last pass takes the middle at LIMIT_TOL / 2).
"""

import math

import numpy as np
import pytest
from conftest import dense_min, derandomized
from hypothesis import given
from hypothesis import strategies as st

import planner as pl
from planner.ik.armar import closed_form as cf

ARM = pl.robots.armar7()
LO, HI = np.asarray(ARM.lower, float), np.asarray(ARM.upper, float)
LENGTHS = (0.1, 0.3, 0.28)
L_H = 0.12


@st.composite
def next_to_fold(draw):
    """Draw q (7,) within the limits next to the fold and the stretched elbow (see the module)."""
    u = np.array(draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7)))
    q = LO + u * (HI - LO)
    q[3] = 10.0 ** draw(st.floats(-5.0, -2.0))
    beta = LENGTHS[2] * q[3] / (LENGTHS[1] + LENGTHS[2])
    top = math.log10(min(1e-2, 0.9 * beta))
    a = math.asin(min(1.0, 10.0 ** draw(st.floats(-8.0, top)) / beta))
    turns = [x for x in (a, math.pi - a, -a, -math.pi + a, -math.pi - a) if LO[2] <= x <= HI[2]]
    q[2] = draw(st.sampled_from(turns))
    gap = 10.0 ** draw(st.floats(-12.0, -6.0))
    for j in draw(st.sampled_from([(4,), (2,), (2, 4)])):  # θ3, θ5 or both next to a limit
        q[j] = LO[j] + gap if draw(st.booleans()) else HI[j] - gap
    for j in (0, 5, 6):  # on a limit, or not
        q[j] = draw(st.sampled_from([LO[j], HI[j], q[j], q[j], q[j]]))
    return q


def accuracy(q) -> float:
    """Return 1e-9 + 2e-15 / sin²θ4 [rad]: the closed form's accuracy next to the stretched elbow."""
    return 1e-9 + 2e-15 / math.sin(q[3]) ** 2


def pose_error(q, T) -> float:
    """Return the largest position [m] or rotation-entry error of fk(q) against T."""
    F = ARM.fk(np.asarray(q))
    return float(max(np.abs(F[:3, 3] - T[:3, 3]).max(), np.abs(F[:3, :3] - T[:3, :3]).max()))


@pytest.fixture(scope="module", params=[True, False], ids=["compiled", "numpy"])
def solver(request):
    return pl.ik.ArmarIK(ARM, compiled=request.param)


@derandomized(25)
@given(q=next_to_fold())
def test_band_members_reproduce_the_pose(q):
    T = ARM.fk(q)
    w, R, lo = cf.wrist_center(T, L_H).tolist(), T[:3, :3].tolist(), LO.tolist()
    elbow = cf._elbow(LENGTHS, w, q[0])
    assert elbow is not None
    d_lo, d_hi = cf.pose_band(LENGTHS, elbow)
    assert d_lo <= elbow[8] <= d_hi
    for s in (0, 1):
        for d in np.linspace(d_lo, d_hi, 7).tolist():
            th2, th3, th5, th6, th7 = cf._forearm_and_wrist(LENGTHS, w, R, elbow, s, lo, None, d)
            x = [q[0], th2, th3, elbow[6], th5, th6, th7]
            assert pose_error(x, T) <= 2.0 * cf.BAND_POSE, (q.tolist(), s, d)


def nearest_is_q(solver, q) -> None:
    T = ARM.fk(q)
    s = solver.nearest(T, q)
    assert pose_error(s, T) < 1e-9
    assert np.all(s >= LO) and np.all(s <= HI)
    assert np.linalg.norm(s - q) <= accuracy(q), (q.tolist(), (s - q).tolist())


@derandomized(12)
@given(q=next_to_fold())
def test_nearest_is_q_next_to_the_fold(solver, q):
    nearest_is_q(solver, q)


@pytest.mark.slow
@derandomized(300)
@given(q=next_to_fold())
def test_nearest_is_q_next_to_the_fold_many(solver, q):
    nearest_is_q(solver, q)


@derandomized(6)
@given(q=next_to_fold())
def test_compiled_and_numpy_intervals_agree(q):
    T = ARM.fk(q)
    for branch in (1, -1):
        fast, slow = (pl.ik.ArmarIK(ARM, compiled=c).intervals(T, branch=branch) for c in (True, False))
        assert len(fast) == len(slow), (q.tolist(), fast, slow)
        assert np.allclose(fast, slow, rtol=0.0, atol=1e-12), (q.tolist(), fast, slow)


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_clip_keeps_the_pose_when_the_sum_is_outside(side):
    """θ3 + θ5 1e-12 beyond [l3 + l5, u3 + u5], θ3 2.6e-9 inside and θ5 as far outside: both on the limits."""
    q = np.array([0.3, 0.2, 0.0, 1e-3, 0.0, 0.1, -0.2])
    lim = LO if side < 0 else HI
    q[2] = lim[2] - side * 2.6e-9
    q[4] = lim[4] + side * (2.6e-9 + 1e-12)
    x = cf.clip_to_limits(q.tolist(), LO.tolist(), HI.tolist())
    assert x[2] == lim[2] and x[4] == lim[4]
    F, G = ARM.fk(q), ARM.fk(np.array(x))
    assert np.abs(F[:3, 3] - G[:3, 3]).max() <= 1e-11 and np.abs(F[:3, :3] - G[:3, :3]).max() <= 1e-11
    y = q[None, None].copy()
    cf._clip_arrays(y, LO, HI)
    assert y[0, 0].tolist() == x


# q next to a reach end of branch σ = −1 (θ3 0.013 from −π, θ4 = 1e-3, θ7 1e-4 inside its upper
# limit) and q_ref = q + noise (clipped): the minimum of the distance lies 5e-8 rad inside the end
END_Q = [0.38428530528178784, -1.2617484219593738, -3.128592236515356, 0.001, 3.311494668918678,
         0.34241545129410333, 0.7852981633974483]  # fmt: skip
END_REF = [0.4317371208031645, -1.2502009486635948, -3.163526035559543, 0.0, 3.2803005791717634,
           0.37506805553980377, 0.750697596583475]  # fmt: skip


def test_nearest_next_to_a_reach_end(solver):
    q, q_ref = np.array(END_Q), np.array(END_REF)
    T = ARM.fk(q)
    s = solver.nearest(T, q_ref)
    assert pose_error(s, T) < 1e-9 and np.all(s >= LO) and np.all(s <= HI)
    d = float(np.linalg.norm(s - q_ref))
    assert d <= float(np.linalg.norm(q - q_ref)) + accuracy(q)
    assert d <= dense_min(solver, T, q_ref, LO[0], HI[0], 4001) + accuracy(q)


# held-out draws of next_to_fold with θ4 < 1e-4 where q's θ1 was not found feasible
BELOW = {
    # 4.7e-10 past the interval's end: θ6 on its limit moves by ±1e-10 with the member chosen
    "past_end": [1.2023336046853732, 1.1900968043605777, -3.145860581028755, 2.7996966354389136e-05,
                 8.763679151008508e-07, 0.7853981633974483, 0.3797850266876288],
    # no member within the limits found at q's θ1 (the linear model's θ5 and θ6 ranges miss by 9e-11)
    "no_member": [1.2181187289683053, -0.8152316371044991, -0.03329414879120051, 1.2245331365080952e-05,
                  6.1086523582902545, 0.7853981633974483, 0.04462032673497329],
    # 6e-12 past the interval's end
    "end_6e-12": [-1.1790059131430295, -0.2546854887659422, -3.22568158333721, 4.367105659745007e-05,
                  6.108652381978696, 0.7853981633974483, 0.7853981633974483],
}  # fmt: skip


def theta1_in_intervals(solver, q, slack: float) -> None:
    ivs = solver.intervals(ARM.fk(q))
    assert any(lo - slack <= q[0] <= hi + slack for lo, hi in ivs), (q.tolist(), ivs)


def end_slack(q) -> float:
    """Return the intervals' accuracy at q [rad]: 1e-12, or :func:`accuracy` where sin θ4 < 1.2e-4."""
    return 1e-12 if math.sin(q[3]) >= 1.2e-4 else accuracy(q)


@pytest.mark.parametrize("name", sorted(BELOW))
def test_theta1_in_intervals_below_1e_4(solver, name):
    theta1_in_intervals(solver, np.array(BELOW[name]), 1e-12)


@derandomized(12)
@given(q=next_to_fold())
def test_theta1_in_intervals_next_to_the_fold(solver, q):
    theta1_in_intervals(solver, q, end_slack(q))


@pytest.mark.slow
@derandomized(300)
@given(q=next_to_fold())
def test_theta1_in_intervals_next_to_the_fold_many(solver, q):
    theta1_in_intervals(solver, q, end_slack(q))
