"""The constants of theta1_search.c equal those of the Python implementation it mirrors."""

import math
import os
import re

import numpy as np
import pytest

from planner.ik.armar import closed_form, intervals
from planner.ik.armar import solver as armar

_C = os.path.join(os.path.dirname(closed_form.__file__), "theta1_search.c")


def _c_defines() -> dict:
    """#define NAME value and `static const double/int NAME[...] = ...;` of the C file, evaluated."""
    text = open(_C, encoding="utf-8").read()
    values = {}
    for name, expr in re.findall(r"^#define (\w+) ([^/\n]+)", text, flags=re.M):
        values[name] = expr.strip()
    for name, expr in re.findall(
        r"^static const (?:double|int) (\w+)(?:\[\d+\])? = ([^;]+);", text, flags=re.M
    ):
        values[name] = expr.strip().replace("{", "[").replace("}", "]")
    env: dict = {}
    out = {}
    for name, expr in values.items():  # in file order: later definitions may use earlier ones
        out[name] = env[name] = eval(expr, {}, env)  # noqa: S307 - the project's own constants
    return out


C = _c_defines()

PAIRS = [
    ("LIMIT_TOL", closed_form.LIMIT_TOL),
    ("COND_GAIN", closed_form.COND_GAIN),
    ("SNAP_GAIN", closed_form.SNAP_GAIN),
    ("COND_CAP", closed_form.COND_CAP),
    ("BAND_SPAN", closed_form.BAND_SPAN),
    ("BAND_POSE", closed_form.BAND_POSE),
    ("REACH_GAIN", closed_form.REACH_GAIN),
    ("KEEP", closed_form._KEEP),
    ("WRAP_SLACK", closed_form._WRAP_SLACK),
    ("ULP", closed_form._ULP),
    ("EPS", closed_form._EPS),
    ("SECTIONS", intervals._SECTIONS),
    ("BRACKET_TOL", intervals._BRACKET_TOL),
    ("DOUBLE_ROOT", intervals._DOUBLE_ROOT),
    ("DOUBLE_PROBES", intervals._DOUBLE_PROBES),
    ("END_SLACK", intervals._END_SLACK),
    ("MAX_ITER", intervals._MAX_ITER),
    ("MAX_ROUNDS", intervals._MAX_ROUNDS),
    ("SMOOTH", intervals._SMOOTH),
    ("SUBDIV_MAX", intervals._SUBDIV_MAX),
    ("SUBDIV_ROUNDS", intervals._SUBDIV_ROUNDS),
    ("MIXED_SPLIT", intervals._MIXED_SPLIT),
    ("FD_STEP", armar._FD_STEP),
    ("NEWTON_ITERS", armar._NEWTON_ITERS),
    ("SAME_TOL", armar._SAME_TOL),
    ("PROBE_LEVELS", armar._PROBE_LEVELS),
    ("REACH_PROBE", armar._REACH_PROBE),
    ("EDGE_GAP", armar._EDGE_GAP),
    ("TWO_PI", closed_form._TWO_PI),
    ("SCANNED", closed_form._SCANNED),
    ("CLOSED", intervals._CLOSED),
    ("EVENT_ULPS", intervals._EVENT_ULPS),
    ("PROBE_FIRST", intervals._PROBE_FIRST),
    ("PI", math.pi),
    ("ALL", list(range(7))),
]


@pytest.mark.parametrize("c_name,python_value", PAIRS, ids=[p[0] for p in PAIRS])
def test_c_constant_equals_python(c_name, python_value):
    assert c_name in C, f"{c_name} is no longer defined in theta1_search.c"
    np.testing.assert_array_equal(np.asarray(C[c_name]), np.asarray(python_value))


def test_every_c_constant_is_compared():
    unchecked = set(C) - {name for name, _ in PAIRS} - {"PI", "ALL"}
    assert not unchecked, (
        f"constants of theta1_search.c without a Python counterpart in this test: {unchecked}"
    )
