"""retime validates its arguments and bounds its output before the work (issue 11)."""

import importlib

import numpy as np
import pytest

import planner as pl
from planner import _checks
from planner.timing import retime


def test_a_far_path_is_refused_before_toppra(monkeypatch):
    """The issue's example: 5e5 rad of travel at 2 rad/s is ≥ 2.5e5 s, 2.5e8 samples every 1 ms.

    Refused from the lower bound on the duration, without running TOPP-RA.
    """

    def no_solve(*args, **kwargs):
        raise AssertionError("TOPP-RA ran")

    monkeypatch.setattr(importlib.import_module("planner.timing.retime"), "_solve_once", no_solve)
    with pytest.raises(pl.InvalidInput, match=r"2\.5e\+08 samples, beyond the cap of 200000"):
        retime(np.array([[0.0] * 7, [0.5] * 7]) * 1e6, v_max=2.0, a_max=10.0)


def test_the_sample_count_is_checked_after_toppra_before_sampling():
    """An L-shaped path: the travel bound passes the sample cap, the solved duration does not.

    The bound from the joints' travel (T ≥ 2 s at v = a = 1) passes the cap at dt = 2 s / 150 000;
    the solved duration (3.x s: the corner is slower than either joint alone) does not, and is
    refused before the samples are made.
    """
    W = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    with pytest.raises(pl.InvalidInput, match=r"retimed path \(duration 3\.\d+ s .*beyond the cap of 200000"):
        retime(W, v_max=1.0, a_max=1.0, dt=2.0 / 150_000)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"a_max": None}, "a_max"),
        ({"v_max": "x"}, "v_max"),
        ({"v_max": 10**400}, "v_max"),
        ({"v_max": True}, "v_max"),
        ({"v_max": [1.0, 2.0]}, "v_max"),
        ({"a_max": 1e300}, "a_max"),
        ({"dt": 1e-9}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"lower": float("nan")}, "lower"),
        ({"upper": "x"}, "upper"),
        ({"arm": "hoap2"}, "arm"),
    ],
)
def test_each_bad_argument_is_named(kwargs, name):
    W = np.array([[0.0, 0.0, 0.0, 0.0], [0.5, 0.2, 0.1, 0.4]])
    with pytest.raises(pl.InvalidInput, match=rf"^{name}\b"):
        retime(W, **({"v_max": 1.0, "a_max": 2.0} | kwargs))


@pytest.mark.parametrize(
    "path",
    [
        np.zeros((1, 4)),
        np.zeros((2, 0)),
        np.zeros((_checks.MAX_PATH_POINTS + 1, 2)),
        [[0.0, "a"], [1.0, 2.0]],
    ],
)
def test_bad_paths_are_refused(path):
    with pytest.raises(pl.InvalidInput, match=r"^path"):
        retime(path, v_max=1.0, a_max=2.0)


def test_a_single_configuration_is_named_as_such():
    """One configuration (n,) for a path: it was told to have shape "(N, N)"."""
    for row in (np.zeros(6), [0.0] * 6):
        with pytest.raises(pl.InvalidInput, match=r"waypoints \(K, n\).*one row of shape \(6,\).*np.stack"):
            retime(row, v_max=1.0, a_max=1.0, j_max=100.0)
