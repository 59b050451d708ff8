"""The validation layer (planner._checks): each rule accepts what it documents, refuses the rest.

The rest is refused with InvalidInput naming the argument, and the public functions and the problem
loader give the same message for the same value.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner import _checks as c


@pytest.mark.parametrize("bad", [True, "3", None, [1.0], math.nan, math.inf, -math.inf, 10**400, 1 + 2j])
def test_check_number_refuses_non_finite_and_non_numbers(bad):
    with pytest.raises(pl.InvalidInput, match=r"^speed: expected a finite number"):
        c.check_number(bad, "speed")


def test_check_number_bounds_are_inclusive():
    assert c.check_number(np.float32(2.5), "x", min=2.5, max=2.5) == 2.5
    assert type(c.check_number(np.int64(3), "x")) is float
    for value in (2.4999, 2.5001):
        with pytest.raises(pl.InvalidInput, match="≥ 2.5 and ≤ 2.5"):
            c.check_number(value, "x", min=2.5, max=2.5)


def test_check_positive_and_its_range():
    assert c.check_positive(5e-324, "h") == 5e-324  # positive, finite: no range asked
    for bad in (0.0, -0.0, -1.0, 5e-324, 11.0):
        with pytest.raises(pl.InvalidInput, match=r"^dt: expected a number ≥ 1e-06 and ≤ 10, got "):
            c.check_positive(bad, "dt", min=c.MIN_DT, max=c.MAX_DT)
    with pytest.raises(pl.InvalidInput, match="a number > 0"):
        c.check_positive(0, "h")


def test_check_count():
    assert c.check_count(np.int32(7), "k", cap=7) == 7
    for bad in (0, 8, 7.0, True, "7", 10**400):
        with pytest.raises(pl.InvalidInput, match=r"^k: expected an integer ≥ 1 and ≤ 7"):
            c.check_count(bad, "k", cap=7)


def test_check_size_and_samples_refuse_beyond_the_cap():
    assert c.check_size(100, "n", cap=100) == 100
    assert c.check_samples(2.0, "T", dt=0.01) == 201
    for n in (101, math.inf, math.nan, 10**400):
        with pytest.raises(pl.InvalidInput, match="beyond the cap of 100"):
            c.check_size(n, "n", cap=100)
    with pytest.raises(pl.InvalidInput, match="beyond the cap of 200000"):
        c.check_samples(1e300, "T", dt=5e-324)


@pytest.mark.parametrize("good", ["a", "hybrid-jla", "hoap2_central_reach", "x.1+2", "A" * 64])
def test_as_name_accepts_plain_identifiers(good):
    assert c.as_name(good) == good


@pytest.mark.parametrize(
    "bad",
    ["", ".", "..", "../x", "a/b", "a\\b", "a\nb", "a|b", "a\x00b", " a", "-a", ".hidden", "é", "A" * 65, 3],
)
def test_as_name_refuses_anything_that_is_not_a_plain_file_name(bad):
    with pytest.raises(pl.InvalidInput, match="^row: expected a name of 1 to 64 characters"):
        c.as_name(bad, "row")


@settings(derandomize=True, deadline=None, max_examples=200)
@given(st.text(max_size=80))
def test_an_accepted_name_is_a_single_path_component(text):
    try:
        name = c.as_name(text)
    except pl.InvalidInput:
        return
    import os

    assert os.path.basename(name) == name and name not in (".", "..") and name.isprintable()
    assert os.path.normpath(os.path.join("out", name)).startswith("out" + os.sep)


@pytest.mark.parametrize(
    "bad",
    [["1", 2, 3], [True, 0, 0], [10**400, 0, 0], [[1], 2, 3], [1 + 1j, 0, 0], "abc", {"a": 1}, [None, 0, 0]],
)
def test_as_vector_refuses_non_numeric_content(bad):
    with pytest.raises(pl.InvalidInput, match="^q: expected a numeric array of shape"):
        c.as_vector(bad, 3, "q")


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_as_vector_shape_and_finiteness():
    np.testing.assert_array_equal(c.as_vector(np.arange(3), 3), [0.0, 1.0, 2.0])
    with pytest.raises(pl.InvalidInput, match=r"must have shape \(3,\), got shape \(1, 3\)"):
        c.as_vector(np.matrix([1.0, 2.0, 3.0]), 3)
    with pytest.raises(pl.InvalidInput, match="finite"):
        c.as_vector([0.0, np.nan, 0.0], 3)


def test_as_matrix_names_each_free_axis_with_its_own_letter():
    """A (−1, −1) shape reads "(N, M)": "(N, N)" asked for a square matrix that was never meant."""
    with pytest.raises(pl.InvalidInput, match=r"^P must have shape \(N, M\), got shape \(6,\)$"):
        c.as_matrix(np.zeros(6), (-1, -1), "P")
    with pytest.raises(pl.InvalidInput, match=r"shape \(N, 3\), got shape \(2, 4\)"):
        c.as_matrix(np.zeros((2, 4)), (-1, 3), "x")
    with pytest.raises(pl.InvalidInput, match=r"shape \(N,\), got shape \(2, 2\)"):
        c.as_matrix(np.zeros((2, 2)), (-1,), "v")
    np.testing.assert_array_equal(c.as_matrix([[1, 2, 3]], (-1, -1), "P"), [[1.0, 2.0, 3.0]])


@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_as_pose_matrix_and_extreme_values():
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [0.1, 0.2, 0.3]
    out = c.as_pose(np.matrix(T))
    assert type(out) is np.ndarray and out.shape == (4, 4)
    np.testing.assert_array_equal(out, T)
    huge = np.diag([1e300, 1e300, 1.0, 1.0])
    with np.errstate(all="raise"):  # refused before any product can overflow
        with pytest.raises(pl.InvalidInput, match="not a rigid transform"):
            c.as_pose(huge)
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(pl.InvalidInput, match="not a rigid transform"):
        c.as_pose(mirror)


def test_as_target_and_as_limits():
    np.testing.assert_array_equal(c.as_target([1, 2, 3]), [1.0, 2.0, 3.0])
    assert c.as_target(np.eye(4)).shape == (4, 4)
    with pytest.raises(pl.InvalidInput, match=r"hand position \(3,\) \[m\] or a pose \(4, 4\)"):
        c.as_target([1, 2])
    lo, hi = c.as_limits([0, 0], [1, 2], 2)
    np.testing.assert_array_equal(hi, [1.0, 2.0])
    with pytest.raises(pl.InvalidInput, match="joint 1 has 2 ≥ 2"):
        c.as_limits([0, 2], [1, 2], 2)


def test_show_never_prints_a_whole_value():
    assert c.show("x" * 1000) == "a string of 1000 characters"
    assert c.show(10**400) == "an integer of 401 digits"
    assert c.show([0] * 10**5) == "a list of 100000"
    assert "\x00" not in c.show("a\x00b")


def test_robots_use_the_same_rules():
    with pytest.raises(
        pl.InvalidInput, match=r"^l_u \[m\]: expected a number ≥ 1e-06 and ≤ 100, got 1e\+300"
    ):
        pl.robots.armar7(l_u=1e300)
    with pytest.raises(
        pl.InvalidInput, match=r"^l_f \[m\]: expected a number .*got an integer of 401 digits"
    ):
        pl.robots.hoap2(l_f=10**400)
    with pytest.raises(pl.InvalidInput, match=r"hoap2 limits \[deg\] \(lower\): expected a numeric array"):
        pl.robots.hoap2(lower_deg=["a", 0, 0, 0])
    with pytest.raises(pl.InvalidInput, match="within ±360°"):
        pl.robots.hoap2(lower_deg=[-400, 0, 0, 0])


def test_loader_and_api_give_the_same_message(tmp_path):
    """l_u = 1e300 in a file: the file's message is the factory's, behind the file and key."""
    path = tmp_path / "p.toml"
    path.write_text(
        textwrap.dedent(
            """
            [robot]
            kind = "armar7"
            params = { l_u = 1e300 }
            [start]
            q_deg = [0, 0, 0, 0, 0, 0, 0]
            [target]
            position = [0.3, 0.2, -0.3]
            """
        )
    )
    with pytest.raises(pl.InvalidInput) as api:
        pl.robots.armar7(l_u=1e300)
    with pytest.raises(pl.ProblemFileError) as loaded:
        pl.problems.load(str(path))
    assert str(loaded.value) == f"{path}: key 'robot.params': {api.value}"
    # a count: the loader's rule is check_count with the documented cap
    path.write_text(path.read_text().replace("params = { l_u = 1e300 }", "") + "[vite]\nsteps = 1000000000\n")
    with pytest.raises(pl.ProblemFileError) as loaded:
        pl.problems.load(str(path))
    with pytest.raises(pl.InvalidInput) as api:
        c.check_count(1000000000, f"{path}: key 'vite.steps'", min=10, cap=c.MAX_STEPS)
    assert str(loaded.value) == str(api.value) and loaded.value.key == "vite.steps"


def test_metrics_check_their_inputs():
    arm = pl.robots.hoap2()
    q = np.linspace(np.radians([10, 15, 0, 30]), np.radians([40, 20, 10, 60]), 50)
    traj = pl.Trajectory(np.arange(50) * 0.01, q, arm=arm)
    with pytest.raises(
        pl.InvalidInput, match=r"^traj: expected a planner.Trajectory, got an array of shape \(50, 4\)"
    ):
        pl.metrics.squared_jerk(q)
    with pytest.raises(pl.InvalidInput, match="an arm of 4 joints"):
        pl.metrics.limit_margin(traj, pl.robots.armar7())
    with pytest.raises(pl.InvalidInput, match="^tol: expected a number ≥ 1e-12"):
        pl.metrics.time_to_converge(traj, traj.x[-1], tol=-1.0)
    with pytest.raises(pl.InvalidInput, match="^target: expected a numeric array"):
        pl.metrics.time_to_converge(traj, ["a", 0, 0])
    # a pose target: its position is the goal (the hand's last sample: converged at the end)
    T = arm.fk(q[-1])
    assert pl.metrics.time_to_converge(traj, T, tol=1e-9) == pytest.approx(traj.t[-1])


def test_output_paths_are_proven_inside_the_folder(tmp_path):
    from planner._atomic import inside

    assert inside(tmp_path, "a/b.png") == str((tmp_path / "a" / "b.png").resolve())
    (tmp_path / "link").symlink_to("/")
    for bad in ("../x.png", "/etc/x", "a/../../x", "link/etc/passwd", "", "."):
        with pytest.raises(pl.InvalidInput, match="not inside the output folder"):
            inside(tmp_path, bad)


def test_as_times_and_as_batch():
    np.testing.assert_array_equal(c.as_times([0.0, 1e-6, 1.0]), [0.0, 1e-6, 1.0])
    assert c.as_times(np.arange(5) * 1e-6 + 7.0).shape == (5,)  # k·dt rounded at t ≈ 7 s
    for bad, match in [
        ([], "at least one sample time"),
        ([0.0, 0.0], "got a step of 0 s"),
        ([0.0, 5e-7], "got a step of 5e-07 s"),
        ([0.0, 2e6], r"within ±1e\+06"),
        ([0.0, math.nan], "finite"),
        (np.zeros((2, 1)), "must have shape"),
    ]:
        with pytest.raises(pl.InvalidInput, match=f"^t: .*{match}|^t .*{match}"):
            c.as_times(bad)
    assert c.as_batch(0.5, (), "theta").shape == ()
    assert c.as_batch(np.zeros((2, 3, 7)), (7,), "q").shape == (2, 3, 7)
    with pytest.raises(pl.InvalidInput, match=r"^q must have shape \(\.\.\., 7\), got shape \(2, 6\)"):
        c.as_batch(np.zeros((2, 6)), (7,), "q")
    with pytest.raises(pl.InvalidInput, match="^q: expected at most 1000000 items of shape"):
        c.as_batch(np.broadcast_to(np.zeros(7), (10**6 + 1, 7)), (7,), "q")
    with pytest.raises(pl.InvalidInput, match=r"^theta: expected entries within ±1"):
        c.as_batch([0.0, 2.0], (), "theta", bound=1.0)


def test_kinematics_and_chains_check_their_arguments():
    from planner.kinematics import DHTable, dh_fk, dh_matrix
    from planner.robots.chains import model_from_axes, model_from_dh

    table = pl.robots.armar7_dh()
    with pytest.raises(pl.InvalidInput, match=r"^DHTable.d \[m\]: expected entries within ±100"):
        DHTable(
            **{k: getattr(table, k) for k in ("a", "alpha", "offset", "lower", "upper")}, d=np.full(7, 1e300)
        )
    with pytest.raises(pl.InvalidInput, match=r"^DHTable limits \[rad\]: expected lower < upper"):
        DHTable(table.a, table.alpha, table.d, table.offset, table.upper, table.lower)
    with pytest.raises(pl.InvalidInput, match=r"^d \[m\]: expected a finite number ≥ -100 and ≤ 100"):
        dh_matrix(0.1, 1e300, 0.0, 0.0)
    with pytest.raises(pl.InvalidInput, match=r"^theta \[rad\]: expected a numeric array"):
        dh_matrix("0.1", 0.0, 0.0, 0.0)
    with pytest.raises(pl.InvalidInput, match="^table: expected a planner.kinematics.DHTable"):
        dh_fk(None, np.zeros(7))
    with pytest.raises(pl.InvalidInput, match=r"^upto: expected an integer ≥ 0 and ≤ 7"):
        dh_fk(table, np.zeros(7), upto=8)
    with pytest.raises(pl.InvalidInput, match="^names: expected a list of 7 joint names"):
        model_from_dh(table, names=["a"] * 6)
    with pytest.raises(pl.InvalidInput, match="^names and tip: expected distinct names"):
        model_from_dh(table, names=["j"] * 7)
    joints = [("a", np.zeros(3), np.array([0.0, 0.0, 1.0])), ("b", np.zeros(3), np.array([0.0, 0.0, 2.0]))]
    with pytest.raises(pl.InvalidInput, match=r"^joints\[1\] axis: expected a unit vector .*got length 2"):
        model_from_axes(joints, [-1.0, -1.0], [1.0, 1.0], tip_offset=np.zeros(3))
    with pytest.raises(pl.InvalidInput, match=r"^tip_offset \[m\]: expected entries within ±100"):
        model_from_axes(joints[:1], [-1.0], [1.0], tip_offset=[1e300, 0, 0])


def test_optimality_gap_checks_its_arguments_before_solving():
    hoap = pl.robots.hoap2()
    q = np.linspace(np.radians([10, 15, 0, 30]), np.radians([40, 20, 10, 60]), 50)
    traj = pl.Trajectory(np.arange(50) * 0.01, q, arm=hoap)
    for kwargs, match in [
        ({"arm": "hoap2"}, "^arm: expected a planner.robots.Arm, got 'hoap2'"),
        ({"knots": 10**400}, r"^knots: expected an integer ≥ 4 and ≤ 1000"),
        ({"joint_weight": 0.0}, r"^joint_weight \[m²/rad²\]: expected a number ≥ 1e-09"),
    ]:
        with pytest.raises(pl.InvalidInput, match=match):
            pl.metrics.optimality_gap(traj, **({"arm": hoap} | kwargs))
