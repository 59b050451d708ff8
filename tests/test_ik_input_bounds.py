"""The IK entry points refuse what they cannot compute on, with a message, before any arithmetic.

solve_numeric's target and seed go through the validation layer (``planner._checks``), its
counts are integers in range (``MAX_ITERATIONS``, ``MAX_RESTARTS``, ``MAX_SEED``), its flags
bools; SrsIK and PandaIK bound a pose's translation by ``MAX_MAGNITUDE`` (1e6 m),
``per_interval`` by ``MAX_PER_INTERVAL`` and ``follow``'s dt by ``MIN_DT`` and ``MAX_DT``;
ArmarIK's and PandaIK's ``nearest`` take a real margin only (no bool, array or 400-digit
integer), ArmarIK.follow checks dt, pull and humanlike.
Every call runs with NumPy warnings turned into errors (an overflow on the way to a refusal
is a failure). Accepted inputs are checked against forward kinematics; a pose between the
arm's reach and the bound is refused as Unreachable, the truth being the arm's length
summed in the test from its joint placements.
"""

import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner import _checks
from planner.ik.srs import solver as srs_solver

HOAP = pl.robots.hoap2()
IIWA = pl.robots.iiwa14()
SRS = pl.ik.analytic(IIWA)
Q_IIWA = np.array([0.3, -0.5, 0.2, -1.2, 0.4, 0.8, -0.3])
T_IIWA = IIWA.fk(Q_IIWA)
BEYOND = st.floats(min_value=1.0000001e6, max_value=1.7e308)  # translations past the bound [m]


def _strict(call, *args, **kwargs):
    """Call with every NumPy warning an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return call(*args, **kwargs)


def _moved(T: np.ndarray, x: float) -> np.ndarray:
    T = T.copy()
    T[0, 3] = x
    return T


def _length(arm) -> float:
    """Σ ‖joint placement translations‖ + ‖tip offset‖ [m]: a revolute arm's hand is never farther out."""
    return sum(float(np.linalg.norm(j.placement[:3, 3])) for j in arm.joints) + float(
        np.linalg.norm(arm.tip_placement[:3, 3])
    )


# -- solve_numeric ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"restarts": 10**12}, r"restarts: expected an integer ≥ 0 and ≤ 10000, got 1000000000000"),
        (
            {"restarts": 10**400},
            r"restarts: expected an integer ≥ 0 and ≤ 10000, got an integer of 401 digits",
        ),
        ({"restarts": 2.0}, r"restarts: expected an integer ≥ 0 and ≤ 10000, got 2\.0"),
        ({"restarts": True}, r"restarts: expected an integer"),
        ({"max_iter": 0}, r"max_iter: expected an integer ≥ 1 and ≤ 10000, got 0"),
        ({"max_iter": np.array([3])}, r"max_iter: expected an integer ≥ 1 and ≤ 10000, got an array"),
        ({"seed": -1}, r"seed: expected an integer ≥ 0"),
        ({"seed": "0"}, r"seed: expected an integer ≥ 0 .*, got '0'"),
        ({"tol": 1e-13}, r"tol: expected a number ≥ 1e-12, got 1e-13"),
        ({"tol": float("nan")}, r"tol: expected a number ≥ 1e-12, got nan"),
        ({"nearest": 1}, r"nearest: expected True or False, got 1"),
        ({"closed_form": np.array([True])}, r"closed_form: expected True or False, got an array"),
    ],
)
def test_solve_numeric_refuses_bad_options(kwargs, message):
    with pytest.raises(pl.InvalidInput, match=message):
        _strict(pl.ik.solve_numeric, HOAP, HOAP.position(np.full(4, 0.2)), np.zeros(4), **kwargs)


@pytest.mark.parametrize(
    ("q0", "message"),
    [
        (
            np.array([0.1, 0.2, 1j, 0.0, 0.0, 0.0, 0.0], dtype=object),
            r"q0: expected a numeric array of shape \(7,\)",
        ),
        (np.array([0.1, 0.2, 0.3]), r"q0 must have shape \(7,\), got shape \(3,\)"),
        (np.full(7, 1e300), r"q0: expected entries within ±1e\+06, got one of magnitude 1e\+300"),
        (np.full(7, np.nan), r"q0 must be finite"),
    ],
)
def test_solve_numeric_refuses_bad_seeds(q0, message):
    for closed_form in (True, False):
        with pytest.raises(pl.InvalidInput, match=message):
            _strict(pl.ik.solve_numeric, IIWA, T_IIWA, q0, closed_form=closed_form)


def test_solve_numeric_refuses_malformed_targets():
    ragged = np.empty((4, 4), dtype=object)
    ragged[:] = 0.0
    ragged[0, 0] = [1.0, 2.0]
    for target, message in [
        (ragged, r"target: expected a numeric array of shape \(3,\) or \(4, 4\)"),
        ([0.1, 10**400, 0.0], r"target: expected a numeric array of shape \(3,\) or \(4, 4\)"),
        ([0.1, "a", 0.0], r"target: expected a numeric array"),
        (
            np.zeros((2, 3)),
            r"target must be a hand position \(3,\) \[m\] or a pose \(4, 4\), got shape \(2, 3\)",
        ),
    ]:
        with pytest.raises(pl.InvalidInput, match=message):
            _strict(pl.ik.solve_numeric, HOAP, target, np.zeros(4))


@settings(max_examples=20, deadline=None)
@given(x=BEYOND, sign=st.sampled_from([1.0, -1.0]), closed_form=st.booleans())
def test_solve_numeric_refuses_targets_beyond_the_bound(x, sign, closed_form):
    with pytest.raises(pl.InvalidInput, match=r"target \(position\): expected entries within ±1e\+06"):
        _strict(pl.ik.solve_numeric, IIWA, _moved(T_IIWA, sign * x), Q_IIWA, closed_form=closed_form)
    with pytest.raises(pl.InvalidInput, match=r"target: expected entries within ±1e\+06"):
        _strict(pl.ik.solve_numeric, HOAP, np.array([sign * x, 0.0, 0.0]), np.zeros(4))


@settings(max_examples=20, deadline=None)
@given(x=st.floats(min_value=10.0, max_value=_checks.MAX_MAGNITUDE))
def test_solve_numeric_targets_within_the_bound_but_out_of_reach_are_unreachable(x):
    assert all(j.revolute for j in HOAP.joints) and _length(HOAP) < 1.0  # so x ≥ 10 m is out of reach
    with pytest.raises(pl.Unreachable, match="out of reach"):
        _strict(pl.ik.solve_numeric, HOAP, np.array([x, 0.0, 0.0]), np.zeros(4))
    assert all(j.revolute for j in IIWA.joints) and _length(IIWA) < 2.0
    with pytest.raises(pl.Unreachable, match="out of reach") as info:
        _strict(pl.ik.solve_numeric, IIWA, _moved(T_IIWA, x), Q_IIWA)
    assert getattr(info.value, "proved", True)


def test_solve_numeric_accepts_integer_kinds_and_subclasses():
    """NumPy integers for the counts, np.matrix and int64 arrays for the target: a solution by FK."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)  # np.matrix's own
        matrix = np.asmatrix(T_IIWA)
    q = _strict(
        pl.ik.solve_numeric,
        IIWA,
        matrix,
        Q_IIWA.astype(np.float32),
        restarts=np.int64(3),
        max_iter=np.int32(20),
        seed=np.uint64(7),
        closed_form=np.bool_(False),
    )
    assert IIWA.within_limits(q)
    assert np.max(np.abs(IIWA.fk(q) - T_IIWA)) < 1e-9
    p = HOAP.position(np.full(4, 0.2))
    q = _strict(pl.ik.solve_numeric, HOAP, list(p), [0, 0, 0, 0])
    assert np.linalg.norm(HOAP.position(q) - p) < 1e-10


# -- SrsIK and PandaIK ----------------------------------------------------------------
PANDA = pl.robots.from_urdf(Path(__file__).parent / "data" / "mbm" / "panda" / "panda.urdf", tip="panda_hand")
Q_PANDA = np.array([0.2, -0.4, 0.1, -2.0, 0.3, 1.6, 0.5])
CLOSED = {  # the arm, its closed form, a configuration and its pose
    "srs": (IIWA, SRS, Q_IIWA, T_IIWA),
    "panda": (PANDA, pl.ik.analytic(PANDA), Q_PANDA, PANDA.fk(Q_PANDA)),
}


@pytest.mark.parametrize("kind", CLOSED)
@settings(max_examples=10, deadline=None)
@given(x=BEYOND, sign=st.sampled_from([1.0, -1.0]))
def test_closed_forms_refuse_poses_beyond_the_bound(kind, x, sign):
    _, ik, q, T0 = CLOSED[kind]
    T = _moved(T0, sign * x)
    message = r"T \(position\): expected entries within ±1e\+06, got one of magnitude"
    for call, args in [
        (ik.solve, (T, 0.0)),
        (ik.intervals, (T,)),
        (ik.solve_all, (T,)),
        (ik.nearest, (T, q)),
        (ik.why_unreachable, (T,)),
    ]:
        with pytest.raises(pl.InvalidInput, match=message):
            _strict(call, *args)
    with pytest.raises(pl.InvalidInput, match=r"Ts: expected entries within ±1e\+06"):
        _strict(ik.follow, np.array([T0, T]))
    with pytest.raises(pl.InvalidInput, match=r"Ts: expected entries within ±1e\+06"):
        _strict(ik.solve_batch, np.array([T0, T]), np.zeros(2))


@settings(max_examples=10, deadline=None)
@given(x=BEYOND)
def test_srs_branch_intervals_refuses_poses_beyond_the_bound(x):
    with pytest.raises(pl.InvalidInput, match=r"T \(position\): expected entries within ±1e\+06"):
        _strict(SRS.branch_intervals, _moved(T_IIWA, x))


@pytest.mark.parametrize("kind", CLOSED)
@settings(max_examples=10, deadline=None)
@given(x=st.floats(min_value=2.0, max_value=_checks.MAX_MAGNITUDE))
def test_poses_within_the_bound_but_out_of_reach_are_unreachable(kind, x):
    arm, ik, q, T0 = CLOSED[kind]
    assert all(j.revolute for j in arm.joints) and _length(arm) < 2.0  # so x ≥ 2 m is out of reach
    T = _moved(T0, x)
    with pytest.raises(pl.Unreachable, match="out of reach") as info:
        _strict(ik.nearest, T, q)
    assert getattr(info.value, "proved", True)
    assert _strict(ik.intervals, T) == []
    assert len(_strict(ik.solve, T, 0.3)) == 0
    assert "out of reach" in _strict(ik.why_unreachable, T)


@pytest.mark.parametrize("kind", CLOSED)
@pytest.mark.parametrize(
    "per_interval", [np.ones((1, 1)), 1e300, 10**12, 0, True, 3.0, "3", _checks.MAX_PER_INTERVAL + 1]
)
def test_solve_all_refuses_bad_counts(kind, per_interval):
    _, ik, _, T = CLOSED[kind]
    with pytest.raises(pl.InvalidInput, match=r"per_interval: expected an integer ≥ 1 and ≤ 10000, got"):
        _strict(ik.solve_all, T, per_interval=per_interval)


@pytest.mark.parametrize("kind", CLOSED)
def test_solve_all_accepts_numpy_counts(kind):
    arm, ik, _, T = CLOSED[kind]
    Q = _strict(ik.solve_all, T, per_interval=np.int64(3))
    assert len(Q) >= 3
    for q in Q:
        assert arm.within_limits(q)
        assert np.max(np.abs(arm.fk(q) - T)) < 1e-9


@pytest.mark.parametrize("kind", CLOSED)
@pytest.mark.parametrize(
    "dt", [pytest.param(10**400, id="10**400"), 0.0, -0.01, float("inf"), 11.0, True, "0.01"]
)
def test_follow_refuses_bad_steps(kind, dt):
    _, ik, _, T = CLOSED[kind]
    with pytest.raises(pl.InvalidInput, match=r"dt \[s\]: expected a number ≥ 1e-06 and ≤ 10, got"):
        _strict(ik.follow, np.array([T, T]), dt=dt)


def test_not_rigid_refuses_extreme_rotation_entries_without_overflow():
    Ts = np.array([T_IIWA] * 4)
    Ts[1, 0, 0] = 1e300
    Ts[2, 1, 2] = -1e308
    Ts[3, 2, 1] = np.nan
    assert _strict(srs_solver._not_rigid, Ts).tolist() == [False, True, True, True]


# -- ArmarIK, SrsIK and PandaIK: the margin of nearest, ArmarIK.follow's options ------------------
ARMAR = pl.robots.armar7()
ARMAR_IK = pl.ik.ArmarIK(ARMAR)
Q_ARMAR = np.array([0.2, 0.3, -0.2, 0.9, 0.1, 0.2, -0.1])
MARGINS = {  # the solver, a configuration and its pose
    "armar": (ARMAR, ARMAR_IK, Q_ARMAR, ARMAR.fk(Q_ARMAR)),
    "srs": CLOSED["srs"],
    "panda": CLOSED["panda"],
}


@pytest.mark.parametrize("kind", MARGINS)
@pytest.mark.parametrize(
    "margin",
    [pytest.param(-(10**400), id="-10**400"), 10**400, True, np.bool_(True), np.zeros(2), "0.1", -0.1, 5.0],
)
def test_nearest_refuses_bad_margins(kind, margin):
    _, ik, q, T = MARGINS[kind]
    with pytest.raises(pl.InvalidInput, match=r"margin must be an angle in \[0, [0-9.]+\) rad .*, got"):
        _strict(ik.nearest, T, q, margin=margin)


@pytest.mark.parametrize("kind", MARGINS)
def test_nearest_keeps_a_margin_given_as_a_numpy_number(kind):
    arm, ik, q, T = MARGINS[kind]
    s = _strict(ik.nearest, T, q, margin=np.float64(0.05))
    assert np.all(s >= arm.lower + 0.05 - 1e-12) and np.all(s <= arm.upper - 0.05 + 1e-12)
    assert np.max(np.abs(arm.fk(s) - T)) < 1e-9


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": pytest.param}, r"dt \[s\]: expected a number ≥ 1e-06 and ≤ 10, got a function"),
        ({"dt": 2**63}, r"dt \[s\]: expected a number ≥ 1e-06 and ≤ 10, got an integer of 19 digits"),
        ({"pull": {}}, r"pull: expected a finite number ≥ 0 and ≤ 1e\+09, got a table"),
        ({"pull": -1.0}, r"pull: expected a finite number ≥ 0 and ≤ 1e\+09, got -1\.0"),
        ({"humanlike": np.array([True, False])}, r"humanlike: expected True or False, got an array"),
    ],
)
def test_armar_follow_refuses_bad_options(kwargs, message):
    T = ARMAR.fk(Q_ARMAR)
    with pytest.raises(pl.InvalidInput, match=message):
        _strict(ARMAR_IK.follow, np.array([T, T]), **kwargs)


# -- NearIK (an arm near the SRS structure: roboticstoolbox's iiwa 14) ----------------------
@pytest.fixture(scope="module")
def near_iiwa():
    from conftest import rtb_urdf

    arm = pl.robots.from_urdf(
        rtb_urdf("xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"), tip="tool0"
    )
    return arm, pl.ik.analytic(arm)


def test_near_solve_all_rows_are_distinct_solutions_and_its_count_is_capped(near_iiwa):
    """Every row solves the pose by FK within the limits; no two within 1e-9 rad (checked pairwise here)."""
    arm, ik = near_iiwa
    T = arm.fk(Q_IIWA)
    Q = _strict(ik.solve_all, T, per_interval=40)
    assert len(Q) > 40
    for q in Q:
        assert arm.within_limits(q) and np.max(np.abs(arm.fk(q) - T)) < 1e-9
    gaps = np.abs(Q[:, None, :] - Q[None, :, :]).max(axis=2) + np.eye(len(Q))
    assert gaps.min() > 1e-9
    with pytest.raises(pl.InvalidInput, match=r"per_interval: expected an integer ≥ 1 and ≤ 1000, got 1001"):
        _strict(ik.solve_all, T, per_interval=1001)
