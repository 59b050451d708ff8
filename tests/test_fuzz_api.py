"""API fuzz: every public entry point, hostile arguments, and the toolkit's promise.

For each row of :data:`TABLE` (an entry point and a Hypothesis strategy for its
arguments) the fuzz draws argument sets mixing valid values with hostile ones (wrong
shapes, NaN/inf, extreme finite values ±1e308, 1e300, 5e-324 and -0.0, 10**400, bool,
str, None, ndarray subclasses — np.matrix, a subclass of the fuzz's own, masked arrays
with and without a masked entry, a memmap —, object arrays, huge counts, empty arrays,
lists of mixed types, hostile files and paths) and calls the entry point with NumPy
warnings turned into errors. The rows cover the robots, the closed-form IK of ARMAR, of
the SRS arms and of the Panda, the numeric IK, the control, the metrics, the trajectories
and the kinematics. An example passes when

* the call raises a :class:`planner.PlannerError`, or
* it returns a result that the row's ``check`` accepts (finite numbers of the right
  shape, FK a rigid transform, a reach inside the arm's limits at every sample whose
  hand positions are the FK of its joint angles, a file that loads back equal, ...).

Anything else (another exception, a warning, a rejected result, a MemoryError, a call
longer than :data:`CALL_SECONDS`) is a failure, recorded by its signature (row,
exception type, the innermost ``planner`` frame). The fuzz runs in a child process under
``RLIMIT_AS`` = 3 GiB, so that an unbounded allocation is a MemoryError there, not a
swapping machine; it is seeded (``derandomize=True``) with a fixed number of examples
per row. ``python tests/test_fuzz_api.py [row-prefix ...]`` runs it directly and prints
the failure signatures.

To cover another module, add rows: ``Row(name, strategy, call, check)``, the strategy
drawing a :class:`Call` (positional and keyword arguments, see :func:`call_of`).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from decimal import Decimal
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import planner as pl
from planner import _checks
from planner.control import MultiReferential
from planner.robots.armar7 import ARMAR_JOINTS

MEMORY_LIMIT = 3 * 2**30  # bytes of address space of the fuzz process
CALL_SECONDS = 20.0  # a single call longer than this is a failure
EXAMPLES = 60  # examples per row (a row may ask for more or fewer)

# -- hostile values ---------------------------------------------------------------------
NAN, INF = float("nan"), float("inf")
#: Hostile scalars for a number or a count argument.
BAD_SCALARS = [
    NAN,
    INF,
    -INF,
    1e300,
    -1e300,
    5e-324,
    -5e-324,
    10**400,
    -(10**400),
    2**63,
    -0.0,
    0,
    -1,
    -1.5,
    True,
    False,
    np.bool_(True),
    "x",
    "",
    "0.1",
    b"1",
    None,
    1j,
    [],
    [0.1],
    (0.1,),
    {},
    object(),
    np.array(0.1),
    np.array([0.1]),
    "matrix",  # np.matrix([[0.1]]), made by _hostile_scalar
    1e308,
    -1e308,
    np.float64(1e308),
    np.ma.masked,
    np.ma.masked_array(0.1, mask=False),
    np.float64(NAN),
    np.float32(3e38),
    np.int64(2**62),
    Decimal("0.1"),
    Fraction(1, 10),
]
#: Hostile entries of an array.
BAD_ENTRIES = [NAN, INF, -INF, 1e300, -1e300, 5e-324, 10**400, "a", None, True, 1j, [1.0], Decimal("1")]
#: Extreme finite entries of an array (each a valid float).
EXTREME_ENTRIES = [1e308, -1e308, 1e300, 5e-324, -5e-324, -0.0, 2.2250738585072014e-308]


class Subclass(np.ndarray):
    """An ndarray subclass of the fuzz's own (it adds nothing: any code must treat it as an array)."""


_MEMMAPS = [0]


def memmap_of(v: np.ndarray) -> np.ndarray:
    """``v`` as a read-write np.memmap backed by a file of the fuzz's folder (v itself when empty)."""
    if v.size == 0:
        return v
    _MEMMAPS[0] += 1
    m = np.memmap(os.path.join(WORK, f"memmap{_MEMMAPS[0]}.dat"), dtype=float, mode="w+", shape=v.shape)
    m[...] = v
    return m


@dataclass(frozen=True)
class Arg:
    """An argument: a strategy of valid values and one of hostile values.

    :func:`call_of` corrupts 0, 1 or 2 of a call's arguments (a bare strategy is drawn as it is).
    """

    valid: st.SearchStrategy
    bad: st.SearchStrategy


def _matrix(v) -> np.matrix:
    """``np.matrix(v)`` without its PendingDeprecationWarning (the fuzz's own construction)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        return np.matrix(v)


BAD_SCALARS[BAD_SCALARS.index("matrix")] = _matrix([[0.1]])


def scalars(*valid) -> Arg:
    """A valid value (from ``valid``); hostile: a hostile scalar, any float or integer."""
    bad = st.one_of(st.sampled_from(BAD_SCALARS), st.floats(), st.integers(-(2**70), 2**70))
    return Arg(st.sampled_from(valid) if valid else bad, bad)


def counts(*valid, cap: int) -> Arg:
    """A count from ``valid``; hostile: the cap + 1, huge ones, and the hostile scalars."""
    edge = [cap + 1, 10**12, 10**400, -1, 0, 2.0, np.int64(cap + 1), np.uint64(2**64 - 1)]
    return Arg(st.sampled_from(valid), st.one_of(st.sampled_from(edge), scalars().bad))


def choices(*valid) -> Arg:
    """A name from ``valid``; hostile: a wrong one (case, type)."""
    wrong = ["", "nope", valid[0].upper(), valid[0] + " ", None, 1, True, [valid[0]], b"x", valid[0] + "\x00"]
    return Arg(st.sampled_from(valid), st.sampled_from(wrong))


def flags() -> Arg:
    return Arg(st.booleans(), st.sampled_from([None, "no", "", 0, 1, 2.0, [], np.array([True])]))


@st.composite
def hostile_arrays(draw, valid) -> object:
    """``valid`` (an array) mutated: a bad entry, a wrong shape, a wrong container or dtype."""
    v = np.array(valid, dtype=float)
    kind = draw(
        st.sampled_from(
            [
                "entry",
                "list-entry",
                "shape",
                "matrix",
                "object",
                "dtype",
                "mixed",
                "ragged",
                "empty",
                "scalar",
                "subclass",
                "masked",
                "memmap",
                "extreme",
            ]
        )
    )
    if kind == "subclass":
        return v.view(Subclass)
    if kind == "masked":
        mask = np.zeros(v.shape, dtype=bool)
        if v.size and draw(st.booleans()):
            mask.flat[draw(st.integers(0, v.size - 1))] = True
        return np.ma.masked_array(v, mask=mask)
    if kind == "memmap":
        return memmap_of(v)
    if kind == "extreme" and v.size:
        out = v.copy()
        out.flat[draw(st.integers(0, v.size - 1))] = draw(st.sampled_from(EXTREME_ENTRIES))
        return out
    if kind in ("entry", "list-entry") and v.size:
        i = draw(st.integers(0, v.size - 1))
        bad = draw(st.sampled_from(BAD_ENTRIES))
        if kind == "entry" and isinstance(bad, float):
            out = v.copy()
            out.flat[i] = bad
            return out
        out = v.astype(object)
        out.flat[i] = bad
        return out.tolist() if kind == "list-entry" else out
    if kind == "shape":
        options = [
            v[..., :-1] if v.ndim else v,
            v[None],
            v[..., None],
            v.ravel(),
            np.concatenate([v.ravel()] * 2),
        ]
        if v.ndim == 2:
            options.append(v.T)
        return draw(st.sampled_from(options))
    if kind == "matrix":
        return _matrix(v if v.ndim <= 2 else v.reshape(len(v), -1))
    if kind == "object":
        return v.astype(object)
    if kind == "dtype":
        return draw(st.sampled_from([v.astype(bool), v.astype(complex), v.astype(str), v.astype(np.float32)]))
    if kind == "mixed":
        return [1.0, "a", None, 2][: max(v.size, 2)]
    if kind == "ragged":
        return [[1.0, 2.0], [3.0]]
    if kind == "empty":
        return draw(st.sampled_from([np.zeros(0), np.zeros((0, max(v.shape[-1:], default=1))), []]))
    return draw(st.sampled_from(BAD_SCALARS))


def arrays(valid: st.SearchStrategy) -> Arg:
    """A valid array (drawn from ``valid``); hostile: a mutation of one."""
    return Arg(valid, valid.flatmap(hostile_arrays))


def in_box(lower, upper, *, margin: float = 0.0) -> st.SearchStrategy:
    """Arrays with lower − margin·span ≤ a ≤ upper + margin·span, as a float array."""
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    span = hi - lo
    u = st.lists(st.floats(-margin, 1.0 + margin), min_size=lo.size, max_size=lo.size)
    return u.map(
        lambda s: np.clip(lo + np.reshape(s, lo.shape) * span, lo - margin * span, hi + margin * span)
    )


# -- the calls ------------------------------------------------------------------------
@dataclass
class Call:
    """Positional and keyword arguments of one call."""

    args: tuple = ()
    kwargs: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        parts = [_short(a) for a in self.args] + [f"{k}={_short(v)}" for k, v in self.kwargs.items()]
        return "(" + ", ".join(parts) + ")"


def _short(value) -> str:
    text = repr(value) if not isinstance(value, np.ndarray) else f"array{value.shape}:{value.dtype}"
    return text if len(text) <= 80 else text[:77] + "..."


@st.composite
def call_of(draw, *args, **kwargs) -> Call:
    """A :class:`Call` with positional arguments ``args`` and optional keyword arguments ``kwargs``.

    Each keyword argument is given or omitted; each argument is an :class:`Arg` or a strategy: 0, 1
    or 2 of the given :class:`Arg` arguments are drawn hostile, the others valid.
    """
    present = [k for k in kwargs if draw(st.booleans())]
    slots = list(range(len(args))) + present
    n_bad = min(draw(st.sampled_from([0, 1, 1, 1, 2])), len(slots))
    bad = set(draw(st.permutations(slots))[:n_bad]) if slots else set()

    def value(key, arg):
        if isinstance(arg, Arg):
            return draw(arg.bad if key in bad else arg.valid)
        return draw(arg)

    return Call(tuple(value(i, a) for i, a in enumerate(args)), {k: value(k, kwargs[k]) for k in present})


@dataclass(frozen=True)
class Row:
    """One entry point: ``call(Call)`` calls it, ``check(result, Call)`` asserts on what it returned.

    ``check`` raises AssertionError to reject it.
    """

    name: str
    strategy: st.SearchStrategy
    call: Callable
    check: Callable = lambda result, c: None
    examples: int = EXAMPLES


def apply(fn: Callable) -> Callable:
    return lambda c: fn(*c.args, **c.kwargs)


# -- result checks --------------------------------------------------------------------
def finite(x, shape=None):
    x = np.asarray(x, dtype=float)
    assert np.all(np.isfinite(x)), "non-finite result"
    if shape is not None:
        assert x.shape == shape, f"shape {x.shape}, expected {shape}"
    return x


def rigid(T):
    T = finite(T, (4, 4))
    R = T[:3, :3]
    assert np.max(np.abs(R.T @ R - np.eye(3))) < 1e-9 and np.linalg.det(R) > 0, "FK is not a rotation"
    assert np.array_equal(T[3], [0, 0, 0, 1]), "FK last row"


def check_arm(arm, c):
    assert isinstance(arm, pl.robots.Arm)
    finite(arm.lower)
    finite(arm.upper)
    assert np.all(arm.lower < arm.upper)
    rigid(arm.fk((arm.lower + arm.upper) / 2))


def check_trajectory(traj, arm=None):
    assert isinstance(traj, pl.Trajectory)
    N = len(traj)
    finite(traj.t, (N,))
    assert np.all(np.diff(traj.t) > 0), "t not increasing"
    for key in ("q", "qd", "qdd"):
        finite(getattr(traj, key), (N, traj.n))
    if traj.x is not None:
        finite(traj.x, (N, 3))
    for value in traj.extras.values():
        finite(value)
    json.dumps(traj.info)
    if arm is not None:
        assert np.all(traj.q >= arm.lower) and np.all(traj.q <= arm.upper), "a sample outside the limits"
        assert np.max(np.abs(arm.fk_batch(traj.q)[:, :3, 3] - traj.x)) < 1e-9, "x is not the FK of q"


def check_reach(traj, c):
    ctrl = c.args[0]
    check_trajectory(traj, ctrl.arm)
    steps = c.kwargs.get("steps", 600)
    assert 1 <= len(traj) <= steps + 1
    # (q0 as the float array the call took it for: an object array of numbers is accepted)
    np.testing.assert_allclose(traj.q[0], np.asarray(c.args[1], dtype=float), atol=0, rtol=0)


def check_number(value, c):
    assert isinstance(value, float) and math.isfinite(value), f"metric {value!r}"


# -- fixtures of the fuzz (built once in the child process) --------------------------------
HOAP = pl.robots.hoap2()
ARMAR = pl.robots.armar7()
ARMS = [HOAP, ARMAR]
WORK = tempfile.mkdtemp(prefix="planner-fuzz-")

URDF = """<?xml version="1.0"?>
<robot name="fuzz">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0" rpy="0.2 0 0"/><axis xyz="0.6 0 0.8"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.1 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="fix" type="fixed"><parent link="l3"/><child link="tool"/><origin xyz="0.1 0.05 0"/></joint>
</robot>
"""
HOSTILE_URDFS = {
    "good.urdf": URDF,
    "nolimit.urdf": URDF.replace('<limit lower="-2" upper="2" effort="1" velocity="1"/>', ""),
    "nanlimit.urdf": URDF.replace('lower="-2"', 'lower="nan"'),
    "hugelimit.urdf": URDF.replace('upper="0.2"', 'upper="1e400"'),
    "crossed.urdf": URDF.replace('lower="0" upper="0.2"', 'lower="0.2" upper="0"'),
    "floating.urdf": URDF.replace('type="continuous"', 'type="floating"'),
    "planar.urdf": URDF.replace('type="continuous"', 'type="planar"'),
    "hugexyz.urdf": URDF.replace('xyz="0.3 0 0"', 'xyz="1e300 0 0"'),
    "nanaxis.urdf": URDF.replace('xyz="0.6 0 0.8"', 'xyz="nan 0 0.8"'),
    "zeroaxis.urdf": URDF.replace('xyz="0.6 0 0.8"', 'xyz="0 0 0"'),
    "truncated.urdf": URDF[: len(URDF) // 2],
    "empty.urdf": "",
    "garbage.urdf": "\x00\xff<robot",
    "notxml.urdf": "robot: yes",
    "norobot.urdf": "<?xml version='1.0'?><nothing/>",
}
for _name, _text in HOSTILE_URDFS.items():
    with open(os.path.join(WORK, _name), "w", encoding="utf-8", errors="surrogateescape") as _f:
        _f.write(_text)
os.makedirs(os.path.join(WORK, "folder.urdf"), exist_ok=True)
URDF_PATHS = [os.path.join(WORK, name) for name in HOSTILE_URDFS] + [
    os.path.join(WORK, "folder.urdf"),
    os.path.join(WORK, "missing.urdf"),
    "",
    "\x00",
    "a" * 5000,
    None,
    123,
    3.5,
    b"/nonexistent.urdf",
    ["good.urdf"],
]
URDF_TIPS = [
    "tool",
    "l3",
    "l2",
    "j3",
    "base",
    "universe",
    "nope",
    "",
    None,
    7,
    b"tool",
    "tool\x00",
    "t" * 10000,
]
URDF_ARM = pl.robots.from_urdf(os.path.join(WORK, "good.urdf"), tip="tool")
ALL_ARMS = ARMS + [URDF_ARM]


def _mid(arm):
    return (arm.lower + arm.upper) / 2


def _q_of(arm, margin=0.0):
    return arrays(in_box(arm.lower, arm.upper, margin=margin))


# -- robots ------------------------------------------------------------------------------
LENGTHS = (0.05, 0.1, 0.3, 1.0, _checks.MIN_LENGTH, _checks.MAX_LENGTH)
ROBOT_ROWS = [
    Row(
        "robots.armar7",
        call_of(**{k: scalars(*LENGTHS) for k in ("l_s", "l_u", "l_f", "l_h")}),
        apply(pl.robots.armar7),
        check_arm,
    ),
    Row(
        "robots.armar7_dh",
        call_of(**{k: scalars(*LENGTHS) for k in ("l_s", "l_u", "l_f", "l_h")}),
        apply(pl.robots.armar7_dh),
        lambda table, c: finite(np.concatenate([table.a, table.d, table.lower, table.upper])),
    ),
    Row(
        "robots.hoap2",
        call_of(
            l_u=scalars(*LENGTHS),
            l_f=scalars(*LENGTHS),
            lower_deg=arrays(st.just(np.array([-90.0, -5.0, -90.0, 0.0]))),
            upper_deg=arrays(st.just(np.array([150.0, 95.0, 90.0, 115.0]))),
        ),
        apply(pl.robots.hoap2),
        check_arm,
    ),
    Row(
        "robots.from_urdf",
        call_of(
            Arg(st.sampled_from(URDF_PATHS[:1]), st.sampled_from(URDF_PATHS[1:])),
            tip=Arg(st.sampled_from(URDF_TIPS[:4]), st.sampled_from(URDF_TIPS[4:])),
            base=Arg(st.sampled_from([None, "base", "l1"]), st.sampled_from(URDF_TIPS + ["l1\x00", 2.5])),
            locked=Arg(
                st.sampled_from([None, {}]),
                st.sampled_from(
                    [
                        {"j1": 0.5},
                        {"j2": NAN},
                        {"j3": 1e300},
                        {"fix": 0.0},
                        {"": 1.0},
                        {7: 1.0},
                        [("j1", 0.5)],
                        {"j1": "x"},
                        {"j1": None},
                        {"j" * 10000: 1.0},
                        "j1",
                        3.0,
                    ]
                ),
            ),
            continuous_range=Arg(
                st.sampled_from([(-np.pi, np.pi), (-7.0, 7.0), np.array([-4.0, 4.0])]),
                st.one_of(
                    st.sampled_from([(-1.0, 1.0), (0, 10**400), (NAN, 1.0), "ab", (1.0,), (-1e300, 1e300)]),
                    hostile_arrays(np.array([-4.0, 4.0])),
                ),
            ),
        ),
        lambda c: pl.robots.from_urdf(*c.args, **({"tip": "tool"} | c.kwargs)),
        check_arm,
        examples=80,
    ),
]
for _arm in ALL_ARMS:
    ROBOT_ROWS += [
        Row(f"Arm.fk[{_arm.name}]", call_of(_q_of(_arm, margin=2.0)), apply(_arm.fk), lambda T, c: rigid(T)),
        Row(
            f"Arm.position[{_arm.name}]",
            call_of(_q_of(_arm, margin=2.0)),
            apply(_arm.position),
            lambda p, c: finite(p, (3,)),
        ),
        Row(
            f"Arm.jacobian[{_arm.name}]",
            call_of(_q_of(_arm, margin=2.0)),
            apply(_arm.jacobian),
            lambda J, c, n=_arm.n: finite(J, (6, n)),
        ),
        Row(
            f"Arm.within_limits[{_arm.name}]",
            call_of(_q_of(_arm, margin=0.5), tol=scalars(0.0, 1e-9, 0.1)),
            apply(_arm.within_limits),
            lambda b, c: isinstance(b, bool) or (_ for _ in ()).throw(AssertionError("not a bool")),
        ),
        Row(
            f"Arm.fk_batch[{_arm.name}]",
            call_of(
                Arg(
                    st.integers(1, 5).flatmap(
                        lambda k, a=_arm: in_box(
                            np.tile(a.lower, (k, 1)), np.tile(a.upper, (k, 1)), margin=1.0
                        )
                    ),
                    st.one_of(
                        hostile_arrays(np.tile(_mid(_arm), (3, 1))),
                        st.sampled_from(
                            [
                                np.broadcast_to(_mid(_arm), (10**9, _arm.n)),
                                np.broadcast_to(_mid(_arm), (_checks.MAX_BATCH + 1, _arm.n)),
                                np.zeros((0, _arm.n)),
                            ]
                        ),
                    ),
                )
            ),
            apply(_arm.fk_batch),
            lambda T, c: [rigid(Ti) for Ti in np.asarray(T)[:3]] and finite(T),
            examples=40,
        ),
        Row(
            f"Arm.fk_symbolic[{_arm.name}]",
            call_of(_q_of(_arm, margin=2.0)),
            apply(_arm.fk_symbolic),
            lambda T, c: rigid(np.array(T)),
            examples=30,
        ),
    ]


# -- control ---------------------------------------------------------------------------
CONTROLLER_OPTIONS = {
    "alpha": scalars(0.08, 0.5, 1.0),
    "beta": scalars(0.03, 0.2),
    "alpha_rate": scalars(8.0, 50.0),
    "beta_rate": scalars(3.0, 10.0),
    "dt": scalars(0.01, 0.005, 0.02, _checks.MIN_DT, _checks.MAX_DT),
    "go": choices("step", "smooth"),
    "go_time": scalars(0.1, 0.5),
    "gamma": scalars(1.0, 20.0, 190.0),
    "w_x": scalars(1.0, 10.0),
    "w_theta": scalars(0.01, 1.0),
    "damping": scalars(1e-3, 1e-2),
    "rot_length": scalars(0.1, 1.0),
    "projection": choices("closed-form", "qp"),
    "solver": choices("daqp", "osqp", "quadprog"),
    "qp_fast": flags(),
    "velocity_bound": Arg(
        st.sampled_from([2.0, 5.0, _checks.MIN_RATE, _checks.MAX_RATE]),
        st.one_of(scalars().bad, hostile_arrays(np.full(4, 3.0)), st.just(np.full(4, 3.0))),
    ),
    "stop_tol": scalars(1e-3, 1e-2),
    "rot_tol": scalars(1e-3, 1e-2),
    "rest_tol": scalars(1e-2, 0.1),
}
MODES = choices("hybrid-jla", "hybrid", "cartesian", "joint")
ARM_ARGS = Arg(st.sampled_from(ALL_ARMS), st.sampled_from(["hoap2", None, 1, HOAP.model]))


def _controller(options: dict, arm=HOAP, mode="hybrid-jla"):
    """A controller of the valid options among ``options``, so that reach sees varied, valid controllers.

    It drops, one at a time, the ones the constructor refuses.
    """
    options = dict(options)
    for _ in range(len(options) + 1):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return MultiReferential(arm, mode, **options)
        except Exception as exc:  # noqa: BLE001 - the constructor's own row records failures
            bad = [k for k in options if k in str(exc)]
            if not bad:
                break
            options.pop(bad[0])
    return MultiReferential(arm, mode)


@st.composite
def reaches(draw, arm):
    """A :class:`Call` of ``MultiReferential.reach``: (controller, q0, target, options).

    The controller is of valid options (its hostile ones are the constructor's row).
    """
    mode = draw(st.sampled_from(["hybrid-jla", "hybrid", "cartesian", "joint"]))
    opts = draw(st.fixed_dictionaries({}, optional={k: a.valid for k, a in CONTROLLER_OPTIONS.items()}))
    ctrl = _controller(opts, arm, mode)
    q0 = draw(in_box(arm.lower, arm.upper))
    start = arm.fk(q0)
    w = draw(st.floats(0.05, 1.0))
    pose = draw(st.booleans())

    def target_near(q_near):
        T = arm.fk(q0 + w * (q_near - q0))
        return T if pose else T[:3, 3]

    targets = in_box(arm.lower, arm.upper).map(target_near)
    valid_target = draw(targets)
    steps = draw(st.sampled_from([5, 30, 60]))
    events = st.lists(st.integers(1, steps - 1), max_size=3, unique=True).map(sorted)
    kick = in_box(arm.lower - arm.upper, arm.upper - arm.lower).map(lambda dq: 0.5 * dq)
    bad_targets = st.one_of(
        st.sampled_from([start[:3, 3], start, valid_target[:3, 3] + 10.0 if pose else valid_target + 10.0]),
        hostile_arrays(valid_target),
    )
    call = draw(
        call_of(
            Arg(st.just(q0), st.one_of(hostile_arrays(q0), in_box(arm.lower, arm.upper, margin=0.2))),
            Arg(st.just(valid_target), bad_targets),
            steps=Arg(st.just(steps), counts(1, cap=_checks.MAX_STEPS).bad),
            switches=Arg(
                events.flatmap(lambda ks: st.tuples(*[st.tuples(st.just(k), targets) for k in ks]).map(list)),
                st.one_of(
                    st.lists(
                        st.tuples(st.integers(-1, 70), st.sampled_from([valid_target, start])), max_size=3
                    ),
                    st.sampled_from(
                        [
                            5,
                            "x",
                            [(1,)],
                            [(2, None)],
                            [(True, valid_target)],
                            [(10**400, valid_target)],
                            {3: 4},
                        ]
                    ),
                ),
            ),
            perturbations=Arg(
                events.flatmap(lambda ks: st.tuples(*[st.tuples(st.just(k), kick) for k in ks]).map(list)),
                st.one_of(
                    st.lists(
                        st.tuples(st.integers(-1, 70), kick.flatmap(hostile_arrays)), min_size=1, max_size=2
                    ),
                    st.sampled_from(
                        [
                            5,
                            [(3, np.full(arm.n, 1e300))],
                            [(3, np.full(arm.n, 10.0))],
                            [(3, [10**400] * arm.n)],
                        ]
                    ),
                ),
            ),
            stop=flags(),
            timing=flags(),
        )
    )
    return Call((ctrl, *call.args), call.kwargs)


def _target_configuration(c):
    ctrl, q, target = c.args
    return ctrl.target_configuration(target, q)


def _check_theta_target(theta, c):
    ctrl, _, target = c.args
    arm = ctrl.arm
    finite(theta, (arm.n,))
    assert np.all(theta >= arm.lower) and np.all(theta <= arm.upper), "θ_T outside the limits"
    T = np.asarray(target, dtype=float)
    p = T[:3, 3] if T.shape == (4, 4) else T
    assert np.linalg.norm(arm.position(theta) - p) < 1e-4, "θ_T does not reach the target"


def _vite_rollout(c):
    return pl.control.vite_rollout(*c.args, **c.kwargs)


R1 = st.just(np.array([0.0, 1.0]))
CONTROL_ROWS = [
    Row(
        "control.MultiReferential",
        call_of(ARM_ARGS, MODES, **CONTROLLER_OPTIONS),
        apply(MultiReferential),
        lambda ctrl, c: finite([ctrl.dt, ctrl.alpha, ctrl.beta, ctrl.gamma, ctrl.w_x, ctrl.w_theta]),
        examples=300,
    ),
    Row(
        "control.reach[hoap2]",
        reaches(HOAP),
        lambda c: c.args[0].reach(*c.args[1:], **c.kwargs),
        check_reach,
        150,
    ),
    Row(
        "control.reach[armar7]",
        reaches(ARMAR),
        lambda c: c.args[0].reach(*c.args[1:], **c.kwargs),
        check_reach,
        40,
    ),
    Row(
        "control.reach[urdf]",
        reaches(URDF_ARM),
        lambda c: c.args[0].reach(*c.args[1:], **c.kwargs),
        check_reach,
        40,
    ),
    Row(
        "control.target_configuration",
        reaches(HOAP).map(lambda c: Call((c.args[0], c.args[1], c.args[2]))),
        _target_configuration,
        _check_theta_target,
        examples=40,
    ),
    Row(
        "control.check_gains",
        call_of(scalars(0.08, 1.0), scalars(0.03, 0.5)),
        apply(pl.control.check_gains),
        lambda g, c: finite(g),
    ),
    Row(
        "control.gains_from_rates",
        call_of(scalars(8.0), scalars(3.0), scalars(0.01, 1e-6)),
        apply(pl.control.gains_from_rates),
        lambda g, c: finite(g),
    ),
    Row(
        "control.check_go",
        call_of(choices("step", "smooth"), Arg(st.sampled_from([None, 0.5]), scalars().bad)),
        apply(pl.control.check_go),
    ),
    Row(
        "control.go_signal",
        call_of(arrays(st.just(np.linspace(0, 1, 5))), scalars(0.5, 2.0)),
        apply(pl.control.go_signal),
        lambda G, c: (
            finite(G) is not None
            and np.all((G >= 0) & (G <= 1))
            or (_ for _ in ()).throw(AssertionError("G"))
        ),
    ),
    Row(
        "control.vite_step",
        call_of(
            arrays(R1),
            arrays(st.just(np.array([0.1, 0.0]))),
            arrays(R1),
            scalars(0.08),
            scalars(0.03),
            scalars(1.0, 0.5),
        ),
        apply(pl.control.vite_step),
        lambda out, c: [finite(x, (2,)) for x in out],
    ),
    Row(
        "control.vite_rollout",
        call_of(
            arrays(R1),
            arrays(st.just(np.array([1.0, -1.0]))),
            counts(1, 10, 100, cap=_checks.MAX_STEPS),
            alpha=scalars(0.08),
            beta=scalars(0.03),
            go=choices("step", "smooth"),
            go_time=scalars(5.0),
            dt=scalars(1.0, 0.01),
        ),
        _vite_rollout,
        lambda r, c: finite(r),
    ),
    Row(
        "control.analytic_response",
        call_of(
            arrays(st.just(np.arange(5.0))),
            arrays(R1),
            arrays(st.just(np.array([1.0, -1.0]))),
            alpha=scalars(0.08, 0.12),
            beta=scalars(0.03),
        ),
        apply(pl.control.analytic_response),
        lambda r, c: finite(r),
    ),
    Row(
        "control.jla_ratio",
        call_of(
            arrays(st.just(_mid(HOAP))),
            arrays(st.just(HOAP.lower)),
            arrays(st.just(HOAP.upper)),
            scalars(10.0),
        ),
        apply(pl.control.jla_ratio),
        lambda r, c: finite(r, (4,)),
    ),
]
_J = HOAP.jacobian(_mid(HOAP))[:3]
CONTROL_ROWS += [
    Row(
        "control.closed_form_step",
        call_of(
            arrays(st.just(_J)),
            arrays(st.just(np.array([0.01, 0.0, -0.01]))),
            arrays(st.just(np.full(4, 0.01))),
            arrays(st.just(np.ones(4))),
            arrays(st.just(np.ones(3))),
        ),
        apply(pl.control.closed_form_step),
        lambda s, c: finite(s, (4,)),
    ),
    Row(
        "control.qp_problem",
        call_of(
            arrays(st.just(_J)),
            arrays(st.just(np.array([0.01, 0.0, -0.01]))),
            arrays(st.just(np.full(4, 0.01))),
            arrays(st.just(np.ones(4))),
            arrays(st.just(np.ones(3))),
        ),
        apply(pl.control.qp_problem),
        lambda Pc, c: [finite(Pc[0], (4, 4)), finite(Pc[1], (4,))],
    ),
    Row(
        "control.make_qp",
        call_of(
            choices("daqp", "osqp", "quadprog"),
            counts(4, 7, cap=100),
            fast=st.sampled_from([True, False, "x"]),
        ),
        apply(pl.control.make_qp),
    ),
]
_P = _J.T @ _J + np.eye(4)
_QP_ARGS = (
    arrays(st.just(_P)),
    arrays(st.just(np.array([0.1, -0.2, 0.0, 0.3]))),
    arrays(st.just(np.full(4, -0.05))),
    arrays(st.just(np.full(4, 0.05))),
)


def _qp_solve(c):
    solver, *args = c.args
    return pl.control.make_qp(solver, 4).solve(*args)


def _check_qp(x, c):
    finite(x, (4,))
    lb, ub = np.asarray(c.args[-2], dtype=float), np.asarray(c.args[-1], dtype=float)
    assert np.all(x >= lb) and np.all(x <= ub), "QP answer outside the box"


CONTROL_ROWS += [
    Row(
        "control.qp.solve",
        call_of(st.sampled_from(["daqp", "osqp", "quadprog"]), *_QP_ARGS),
        _qp_solve,
        _check_qp,
    ),
    Row("control.qp.box_active_set", call_of(*_QP_ARGS), apply(pl.control.qp.box_active_set), _check_qp),
    Row(
        "control.qp.kkt_violation",
        call_of(_QP_ARGS[0], _QP_ARGS[1], arrays(st.just(np.zeros(4))), _QP_ARGS[2], _QP_ARGS[3]),
        apply(pl.control.qp.kkt_violation),
        lambda r, c: finite(r),
    ),
]


# -- trajectories and metrics ---------------------------------------------------------
def _reach_traj(arm, target_offset, **options):
    q0 = _mid(arm)
    return MultiReferential(arm, "hybrid-jla", **options).reach(
        q0, arm.position(q0) + target_offset, steps=200
    )


def _still_series(t, q, **kw):
    """A trajectory with given derivatives (no numerical differentiation of hostile t)."""
    q = np.asarray(q, dtype=float)
    return pl.Trajectory(t, q, qd=np.zeros_like(q), qdd=np.zeros_like(q), **kw)


TRAJS = {
    "reach": _reach_traj(HOAP, np.array([0.03, 0.02, 0.0])),
    "reach-smooth": _reach_traj(HOAP, np.array([0.0, 0.03, 0.02]), go="smooth"),
    "still": pl.Trajectory(np.arange(5) * 0.1, np.zeros((5, 4)), x=np.zeros((5, 3))),
    "one": pl.Trajectory([0.0], [[0.0] * 4], x=[[0.0] * 3]),
    "two": pl.Trajectory([0.0, 0.1], [[0.0] * 4, [0.1] * 4], x=[[0.0] * 3, [0.1] * 3]),
    "no-x": pl.Trajectory(np.arange(5) * 0.1, np.outer(np.arange(5), np.ones(4))),
    "uneven": pl.Trajectory([0.0, 0.1, 0.3, 0.35, 0.9], np.outer(np.arange(5.0) ** 2, np.ones(4)), arm=HOAP),
    # at the edges of what the constructor accepts (steps of 1e-300 s, t or x of 1e300
    # are its own row's refusals): the metrics must stay finite or refuse
    "min-dt": pl.Trajectory(np.arange(5) * _checks.MIN_DT, np.outer(np.arange(5), np.ones(4)), arm=HOAP),
    "huge-t": _still_series(
        np.linspace(-_checks.MAX_MAGNITUDE, _checks.MAX_MAGNITUDE, 5),
        np.outer(np.arange(5), np.ones(4)),
        arm=HOAP,
    ),
    "huge-x": _still_series(
        np.arange(5) * _checks.MIN_DT,
        np.zeros((5, 4)),
        x=np.outer([1, -1, 1, -1, 1], [_checks.MAX_MAGNITUDE] * 3),
    ),
    "tiny-x": _still_series(np.arange(5) * 0.1, np.zeros((5, 4)), x=np.outer(np.arange(5), [1e-300, 0, 0])),
    "denormal-x": _still_series(np.arange(5) * 0.1, np.zeros((5, 4)), x=np.outer(np.arange(5), [5e-324] * 3)),
    "uneven-steps": _still_series(
        np.cumsum([0.0, _checks.MIN_DT, _checks.MIN_DT, 1e5, _checks.MIN_DT]), np.zeros((5, 4)), arm=HOAP
    ),
    "long": pl.Trajectory(
        np.arange(3000) * 0.01, np.outer(np.sin(np.arange(3000) * 0.01), np.ones(4)), arm=HOAP
    ),
}
_ODD = ("still", "one", "min-dt", "huge-t", "huge-x", "tiny-x", "denormal-x", "uneven-steps")
TRAJ_ARGS = Arg(
    st.sampled_from([v for k, v in TRAJS.items() if k not in _ODD]),
    st.one_of(
        st.sampled_from([TRAJS[k] for k in _ODD]), st.sampled_from([None, "traj", np.zeros((5, 4)), 1.0])
    ),
)
SPACES = choices("hand", "joint")
PAD_REST = Arg(
    st.sampled_from([True, False, "start"]), st.sampled_from(["x", None, 1, "end", np.bool_(True)])
)


def _metric(name):
    return lambda c: getattr(pl.metrics, name)(*c.args, **c.kwargs)


METRIC_ROWS = [
    Row(
        "metrics.squared_jerk",
        call_of(TRAJ_ARGS, space=SPACES, pad_rest=PAD_REST),
        _metric("squared_jerk"),
        check_number,
    ),
    Row(
        "metrics.normalized_jerk", call_of(TRAJ_ARGS, space=SPACES), _metric("normalized_jerk"), check_number
    ),
    Row("metrics.path_length", call_of(TRAJ_ARGS, space=SPACES), _metric("path_length"), check_number),
    Row("metrics.straightness", call_of(TRAJ_ARGS), _metric("straightness"), check_number),
    Row(
        "metrics.ldlj",
        call_of(TRAJ_ARGS, space=SPACES, scale=choices("path", "peak-speed"), pad_rest=PAD_REST),
        _metric("ldlj"),
        check_number,
    ),
    Row(
        "metrics.sparc",
        call_of(
            TRAJ_ARGS,
            space=SPACES,
            fc=scalars(10.0, 20.0),
            amp_th=scalars(0.05, 0.5),
            pad_level=counts(0, 4, 8, cap=20),
        ),
        _metric("sparc"),
        check_number,
    ),
    Row(
        # argument checks only: the trajectory or the arm or an option is always hostile
        "metrics.optimality_gap",
        call_of(
            st.one_of(
                st.sampled_from([TRAJS["one"], TRAJS["still"], TRAJS["no-x"]]),
                st.sampled_from([None, "t", 1.0]),
            ),
            st.sampled_from([HOAP, None, "hoap2", 1, ARMAR]),
            knots=counts(0, 1, 2, cap=_checks.MAX_KNOTS),
            joint_weight=scalars(),
        ),
        lambda c: pl.metrics.optimality_gap(*c.args, **({"knots": 0} | c.kwargs)),
        check_number,
        examples=40,
    ),
]


@st.composite
def trajectory_args(draw):
    N = draw(st.integers(1, 6))
    n = draw(st.integers(1, 4))
    t = np.cumsum(draw(st.lists(st.floats(1e-3, 1.0), min_size=N, max_size=N)))
    q = np.array(draw(st.lists(st.floats(-3, 3), min_size=N * n, max_size=N * n))).reshape(N, n)
    odd_t = [t[::-1], np.zeros(N), t * 1e-300, t * 1e300, np.arange(N) * 5e-324, t + 1e300]
    return draw(
        call_of(
            Arg(st.just(t), st.one_of(hostile_arrays(t), st.sampled_from(odd_t))),
            Arg(st.just(q), st.one_of(hostile_arrays(q), st.just(q * 1e300), st.just(q + 1e300))),
            qd=arrays(st.just(np.zeros((N, n)))),
            qdd=arrays(st.just(np.zeros((N, n)))),
            x=Arg(
                st.just(np.zeros((N, 3))),
                st.one_of(hostile_arrays(np.zeros((N, 3))), st.just(np.full((N, 3), 1e300))),
            ),
            arm=Arg(st.sampled_from([HOAP, None] if n == 4 else [None]), st.sampled_from([HOAP, "hoap2", 1])),
            info=Arg(
                st.sampled_from([{"a": 1}, {}, None, {"a": [1, "b"]}]),
                st.sampled_from(
                    [{"a": NAN}, {1: 2}, {"a": object()}, [], "x", {"a": np.ones(2)}, {"a": 10**400}]
                ),
            ),
            extras=Arg(
                st.sampled_from([{"r": np.zeros((N, 2))}, {}, None]),
                st.sampled_from(
                    [{"r": np.zeros(N + 1)}, {"r": "x"}, {1: np.zeros(N)}, [], {"r": np.full((N, 1), NAN)}]
                ),
            ),
        )
    )


_SAVE_COUNTER = [0]


def _save_and_load(c):
    traj = pl.Trajectory(*c.args, **c.kwargs)
    _SAVE_COUNTER[0] += 1
    out = []
    for ext in (".npz", ".csv"):
        path = os.path.join(WORK, f"saved{_SAVE_COUNTER[0]}{ext}")
        traj.save(path)
        out.append(pl.Trajectory.load(path))
        os.remove(path)
    return traj, out


def _check_round_trip(result, c):
    traj, loaded = result
    check_trajectory(traj)
    for back in loaded:
        for key in ("t", "q", "qd", "qdd"):
            assert np.array_equal(getattr(back, key), getattr(traj, key)), f"{key} changed by save/load"
        assert (back.x is None) == (traj.x is None) and (traj.x is None or np.array_equal(back.x, traj.x))


def _hostile_files() -> list:
    """Trajectory files that are not (quite) planner trajectories."""
    paths = []

    def write(name, data: bytes):
        path = os.path.join(WORK, name)
        with open(path, "wb") as f:
            f.write(data)
        paths.append(path)

    good = os.path.join(WORK, "good.npz")
    TRAJS["reach"].save(good)
    TRAJS["reach"].save(os.path.join(WORK, "good.csv"))
    paths += [good, os.path.join(WORK, "good.csv")]
    raw = open(good, "rb").read()
    write("truncated.npz", raw[: len(raw) // 2])
    write("empty.npz", b"")
    write("empty.csv", b"")
    write("garbage.npz", os.urandom(256))
    write("garbage.csv", b"\xff\xfe\x00garbage\n")
    csv = open(os.path.join(WORK, "good.csv"), encoding="utf-8").read().splitlines()
    write("header-only.csv", ("\n".join(csv[:2]) + "\n").encode())
    write(
        "huge-number.csv",
        ("\n".join(csv[:2] + [csv[2].replace(csv[2].split(",")[1], "1e400", 1)]) + "\n").encode(),
    )
    write("nan.csv", ("\n".join(csv[:2] + [",".join(["nan"] * len(csv[1].split(",")))]) + "\n").encode())
    write("ragged.csv", ("\n".join(csv[:2] + ["0,1"]) + "\n").encode())
    write("bad-json.csv", ("# info: {nope\n" + "\n".join(csv[1:4]) + "\n").encode())
    write(
        "deep-json.csv",
        ("# info: " + "[" * 100000 + "]" * 100000 + "\n" + "\n".join(csv[1:4]) + "\n").encode(),
    )
    write("list-json.csv", ("# info: [1, 2]\n" + "\n".join(csv[1:4]) + "\n").encode())
    write("dup-names.csv", ("\n".join([csv[0], "t,t", "0,0"]) + "\n").encode())
    write("no-q.csv", ("\n".join([csv[0], "t", "0", "1"]) + "\n").encode())
    write("decreasing.csv", ("\n".join(csv[:2] + csv[3:1:-1]) + "\n").encode())
    for name, arrays_ in {
        "pickled.npz": {
            "t": np.array([None, 1], dtype=object),
            "q": np.zeros((2, 1)),
            "qd": np.zeros((2, 1)),
            "qdd": np.zeros((2, 1)),
            "info": np.array("{}"),
        },
        "missing.npz": {"t": np.zeros(2)},
        "bad-info.npz": {
            "t": np.arange(2.0),
            "q": np.zeros((2, 1)),
            "qd": np.zeros((2, 1)),
            "qdd": np.zeros((2, 1)),
            "info": np.array([1, 2]),
        },
        "strings.npz": {
            "t": np.array(["a", "b"]),
            "q": np.zeros((2, 1)),
            "qd": np.zeros((2, 1)),
            "qdd": np.zeros((2, 1)),
            "info": np.array("{}"),
        },
        "complex.npz": {
            "t": np.arange(2.0) + 1j,
            "q": np.zeros((2, 1)),
            "qd": np.zeros((2, 1)),
            "qdd": np.zeros((2, 1)),
            "info": np.array("{}"),
        },
        "3d.npz": {
            "t": np.arange(2.0),
            "q": np.zeros((2, 1, 1)),
            "qd": np.zeros((2, 1)),
            "qdd": np.zeros((2, 1)),
            "info": np.array("{}"),
        },
        "extra-bad.npz": {
            "t": np.arange(2.0),
            "q": np.zeros((2, 1)),
            "qd": np.zeros((2, 1)),
            "qdd": np.zeros((2, 1)),
            "info": np.array("{}"),
            "extra_r": np.zeros(5),
        },
    }.items():
        path = os.path.join(WORK, name)
        np.savez(path, allow_pickle=True, **arrays_) if name != "pickled.npz" else _savez_pickled(
            path, arrays_
        )
        paths.append(path)
    bomb = os.path.join(WORK, "bomb.npz")  # a small zip whose member claims a huge array
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as z:
        header = (
            b"\x93NUMPY\x01\x00"
            + b"v\x00"
            + b"{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000,), }".ljust(117)
            + b"\n"
        )
        z.writestr("t.npy", header + b"\x00" * 1000)
        for key in ("q", "qd", "qdd", "info"):
            z.writestr(f"{key}.npy", header)
    paths.append(bomb)
    os.makedirs(os.path.join(WORK, "dir.npz"), exist_ok=True)
    paths += [
        os.path.join(WORK, "dir.npz"),
        os.path.join(WORK, "missing.csv"),
        os.path.join(WORK, "x.txt"),
        "",
        "\x00.npz",
        None,
        1,
        b"x.npz",
        "a" * 5000 + ".npz",
    ]
    return paths


def _savez_pickled(path, arrays_):
    with zipfile.ZipFile(path, "w") as z:
        for key, value in arrays_.items():
            with z.open(f"{key}.npy", "w") as f:
                np.lib.format.write_array(f, value, allow_pickle=True)


LOAD_PATHS = _hostile_files()
SAVE_PATHS = [
    os.path.join(WORK, "out.npz"),
    os.path.join(WORK, "out.csv"),
    os.path.join(WORK, "out.txt"),
    os.path.join(WORK, "no-such-dir", "out.npz"),
    os.path.join(WORK, "dir.npz"),
    os.path.join(WORK, "good.urdf", "x.npz"),
    "",
    "\x00.npz",
    None,
    1,
    "a" * 5000 + ".npz",
]


def _check_loaded(traj, c):
    check_trajectory(traj)


TRAJECTORY_ROWS = [
    Row(
        "Trajectory",
        trajectory_args(),
        lambda c: pl.Trajectory(*c.args, **c.kwargs),
        lambda tr, c: check_trajectory(tr),
        150,
    ),
    Row("Trajectory.save+load", trajectory_args(), _save_and_load, _check_round_trip, 60),
    Row(
        "Trajectory.load", call_of(st.sampled_from(LOAD_PATHS)), apply(pl.Trajectory.load), _check_loaded, 80
    ),
    Row(
        "Trajectory.save",
        call_of(st.sampled_from(list(TRAJS.values())), st.sampled_from(SAVE_PATHS)),
        lambda c: c.args[0].save(c.args[1]),
        examples=60,
    ),
]


# -- kinematics and chains --------------------------------------------------------------
def _rot(axis: int, angle: float) -> np.ndarray:
    """The homogeneous rotation about coordinate axis ``axis`` (0 x, 2 z) [rad]."""
    c, s_ = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    T = np.eye(4)
    T[i, i], T[i, j], T[j, i], T[j, j] = c, -s_, s_, c
    return T


def _shift(axis: int, length: float) -> np.ndarray:
    T = np.eye(4)
    T[axis, 3] = length
    return T


def _check_dh_matrix(A, c):
    """Each A equals Rz(θ) Tz(d) Tx(a) Rx(α) composed from elementary transforms."""
    kw = {"theta": c.args[0], "d": c.args[1], "a": c.args[2], "alpha": c.args[3]}
    theta = np.asarray(kw["theta"], dtype=float)
    A = finite(A, theta.shape + (4, 4))
    for k, th in zip(np.ndindex(theta.shape), theta.flat, strict=True):
        truth = _rot(2, th) @ _shift(2, kw["d"]) @ _shift(0, kw["a"]) @ _rot(0, kw["alpha"])
        assert np.max(np.abs(A[k] - truth)) <= 1e-12 * (1 + abs(kw["a"]) + abs(kw["d"])), "A ≠ Rz Tz Tx Rx"
        rigid(A[k])


def _check_dh_fk(T, c):
    """The DH product of ARMAR's table equals the Pinocchio model's FK (upto = n)."""
    q = np.asarray(c.args[1], dtype=float)
    T = finite(T, q.shape[:-1] + (4, 4))
    upto = c.kwargs.get("upto")
    for k in list(np.ndindex(q.shape[:-1]))[:3]:
        rigid(T[k])
        if upto in (None, 7):
            assert np.max(np.abs(T[k] - ARMAR.fk(q[k]))) < 1e-9, "dh_fk ≠ the model's FK"
        if upto == 0:
            assert np.array_equal(T[k], np.eye(4))


def _pin_tip(model, q, tip):
    import pinocchio as pin

    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    return data.oMf[model.getFrameId(tip)].homogeneous


def _check_model_from_dh(model, c):
    table = c.args[0]
    assert model.nq == table.n
    q = (table.lower + table.upper) / 2
    tip = c.kwargs.get("tip", "tcp")
    assert np.max(np.abs(_pin_tip(model, q, tip) - pl.kinematics.dh_fk(table, q))) < 1e-9, "model ≠ DH"


def _check_model_from_axes(model, c):
    """At q = 0 every placement is a translation: the tip is the sum of the offsets."""
    joints, tip_offset = c.args[0], c.kwargs["tip_offset"]
    assert model.nq == len(joints)
    T = _pin_tip(model, np.zeros(len(joints)), c.kwargs.get("tip", "hand"))
    truth = np.sum([np.asarray(o, dtype=float) for _, o, _ in joints], axis=0) + np.asarray(tip_offset)
    rigid(T)
    assert np.max(np.abs(T[:3, 3] - truth)) < 1e-12 and np.max(np.abs(T[:3, :3] - np.eye(3))) < 1e-12


_DH = ARMAR.dh
_DH_COLUMNS = {k: getattr(_DH, k) for k in ("a", "alpha", "d", "offset", "lower", "upper")}
ARMAR_NAMES = list(ARMAR_JOINTS)
_HOAP_JOINTS = [
    ("SFE", np.zeros(3), np.array([0.0, -1.0, 0.0])),
    ("SAA", np.zeros(3), np.array([-1.0, 0.0, 0.0])),
    ("SHR", np.zeros(3), np.array([0.0, 0.0, 1.0])),
    ("EB", np.array([0.0, 0.0, -0.1]), np.array([0.0, -1.0, 0.0])),
]
_BAD_JOINTS = [
    [],
    "joints",
    None,
    _HOAP_JOINTS[:3] + [("EB", np.zeros(3))],
    _HOAP_JOINTS[:3] + [("EB", np.zeros(3), np.zeros(3))],
    _HOAP_JOINTS[:3] + [("EB", np.zeros(3), np.array([0.0, 0.0, 2.0]))],
    _HOAP_JOINTS[:3] + [("EB", np.array([1e300, 0, 0]), np.array([0.0, 0.0, 1.0]))],
    _HOAP_JOINTS[:3] + [("EB", np.zeros(3), [NAN, 0, 1])],
    _HOAP_JOINTS[:3] + [("SFE", np.zeros(3), np.array([0.0, 0.0, 1.0]))],
    _HOAP_JOINTS[:3] + [(None, np.zeros(3), np.array([0.0, 0.0, 1.0]))],
    _HOAP_JOINTS[:3] + [("universe", np.zeros(3), np.array([0.0, 0.0, 1.0]))],
    [("j", np.zeros(3), np.array([0.0, 0.0, 1.0]))] * 101,
]
_LIMITS4 = (np.array([-1.5, -0.1, -1.5, 0.0]), np.array([2.6, 1.6, 1.5, 2.0]))
_BAD_NAMES = [
    ARMAR_NAMES[:6],
    ["j"] * 7,
    "theta1234",
    None,
    [1, 2, 3, 4, 5, 6, 7],
    ARMAR_NAMES[:6] + ["universe"],
    ARMAR_NAMES[:6] + ["t\x00"],
    ARMAR_NAMES[:6] + ["t" * 10000],
]
KINEMATICS_ROWS = [
    Row(
        "kinematics.DHTable",
        call_of(**{k: arrays(st.just(v)) for k, v in _DH_COLUMNS.items()}, lengths=scalars({"l_s": 0.1}, {})),
        lambda c: pl.kinematics.DHTable(**(_DH_COLUMNS | c.kwargs)),
        lambda table, c: (
            [finite(getattr(table, k), (table.n,)) for k in _DH_COLUMNS]
            and (np.all(table.lower < table.upper) or (_ for _ in ()).throw(AssertionError("limits")))
        ),
    ),
    Row(
        "kinematics.dh_matrix",
        call_of(
            Arg(
                st.sampled_from([0.3, np.array([0.1, -0.5, 2.0]), np.zeros((2, 2)), -0.0]),
                st.one_of(
                    hostile_arrays(np.array([0.1, -0.5, 2.0])),
                    st.sampled_from([np.broadcast_to(0.1, (10**9,)), np.full(3, 1e300)]),
                ),
            ),
            scalars(0.0, 0.3, -0.1, _checks.MAX_LENGTH),
            scalars(0.0, 0.2, -_checks.MAX_LENGTH),
            scalars(0.0, math.pi / 2, -math.pi / 2, 3.0),
        ),
        apply(pl.kinematics.dh_matrix),
        _check_dh_matrix,
    ),
    Row(
        "kinematics.dh_fk",
        call_of(
            Arg(st.just(_DH), st.sampled_from([None, "armar7", ARMAR, _DH_COLUMNS, HOAP.dh])),
            Arg(
                st.one_of(
                    in_box(ARMAR.lower, ARMAR.upper, margin=1.0),
                    in_box(np.tile(ARMAR.lower, (3, 1)), np.tile(ARMAR.upper, (3, 1))),
                ),
                st.one_of(
                    hostile_arrays(_mid(ARMAR)),
                    st.sampled_from(
                        [
                            np.broadcast_to(_mid(ARMAR), (10**8, 7)),
                            np.broadcast_to(_mid(ARMAR), (_checks.MAX_BATCH + 1, 7)),
                            np.zeros((0, 7)),
                            np.zeros((2, 0, 7)),
                        ]
                    ),
                ),
            ),
            upto=counts(0, 3, 7, cap=7),
        ),
        apply(pl.kinematics.dh_fk),
        _check_dh_fk,
    ),
    Row(
        "robots.chains.model_from_dh",
        call_of(
            Arg(st.just(_DH), st.sampled_from([None, "dh", ARMAR, _DH_COLUMNS])),
            names=Arg(st.just(ARMAR_NAMES), st.sampled_from(_BAD_NAMES)),
            tip=Arg(st.sampled_from(["tcp", "hand", "tip.1"]), st.sampled_from(URDF_TIPS[5:] + ["theta1"])),
        ),
        lambda c: pl.robots.chains.model_from_dh(*c.args, **({"names": ARMAR_NAMES} | c.kwargs)),
        _check_model_from_dh,
        examples=40,
    ),
    Row(
        "robots.chains.model_from_axes",
        call_of(
            Arg(st.just(_HOAP_JOINTS), st.sampled_from(_BAD_JOINTS)),
            arrays(st.just(_LIMITS4[0])),
            arrays(st.just(_LIMITS4[1])),
            tip_offset=arrays(st.sampled_from([np.array([0.0, 0.0, -0.13]), np.zeros(3), [0.1, 0.2, 0.3]])),
            tip=Arg(st.sampled_from(["hand", "tool"]), st.sampled_from(URDF_TIPS[5:] + ["SFE"])),
        ),
        lambda c: pl.robots.chains.model_from_axes(*c.args, **({"tip_offset": np.zeros(3)} | c.kwargs)),
        lambda model, c: _check_model_from_axes(model, Call(c.args, {"tip_offset": np.zeros(3)} | c.kwargs)),
        examples=60,
    ),
]


# -- inverse kinematics -------------------------------------------------------------------
IIWA = pl.robots.iiwa14()
PANDA = pl.robots.from_urdf(Path(__file__).parent / "data" / "mbm" / "panda" / "panda.urdf", tip="panda_hand")
IK_SOLVERS = {
    "armar": (ARMAR, pl.ik.ArmarIK(ARMAR)),
    "srs": (IIWA, pl.ik.analytic(IIWA)),
    "panda": (PANDA, pl.ik.analytic(PANDA)),
}
_IK_RNG = np.random.default_rng(18)
FAR = (1e308, -1e308, 1e300, 1e7, _checks.MAX_MAGNITUDE, 5e-324, -0.0)  # translations of a pose


def _moved(T: np.ndarray, value: float, axis: int = 0) -> np.ndarray:
    T = T.copy()
    T[axis, 3] = value
    return T


def _ik_poses(arm, count: int = 6) -> list[np.ndarray]:
    """FK poses of random in-limit configurations (seeded)."""
    return [arm.fk(q) for q in _IK_RNG.uniform(arm.lower, arm.upper, size=(count, arm.n))]


def poses(arm) -> Arg:
    """A reachable pose; hostile: a mutated one (shape, entry, subclass, ...) or one moved far away."""
    valid = _ik_poses(arm)
    far = [_moved(valid[0], v, axis) for v in FAR for axis in (0, 2)]
    return Arg(
        st.sampled_from(valid),
        st.one_of(st.sampled_from(valid).flatmap(hostile_arrays), st.sampled_from(far)),
    )


def _given_pose(c) -> np.ndarray:
    """The pose the call was given, as a plain float array (a subclass's entries)."""
    return np.array(np.asarray(c.args[0]), dtype=float)


def _check_solutions(Q, c, arm) -> None:
    """Every row is within the limits and reproduces the pose it was asked for.

    To 1e-8 plus 10 times the pose's own defect max |RᵀR − I| (a float32 pose is rigid only to
    ~1e-7; the solvers accept a defect up to 1e-6, as planner._checks.as_pose does).
    """
    Q = finite(Q).reshape(-1, arm.n)
    T = _given_pose(c)
    defect = float(np.max(np.abs(T[:3, :3].T @ T[:3, :3] - np.eye(3))))
    for q in Q:
        inside = np.all(q >= arm.lower - 1e-12) and np.all(q <= arm.upper + 1e-12)
        assert inside, "a solution outside the limits"
        assert np.max(np.abs(arm.fk(q) - T)) < 1e-8 + 10 * defect, "a solution that misses the pose"


def _check_intervals(intervals, c) -> None:
    for lo, hi in intervals:
        assert math.isfinite(lo) and math.isfinite(hi) and lo <= hi, f"interval ({lo}, {hi})"


def _check_follow(traj, c, arm) -> None:
    check_trajectory(traj, arm)
    assert len(traj) >= 1


BRANCHES = Arg(st.sampled_from([0, 1, None]), st.sampled_from([2, -1, "0", 1.5, True, np.int64(3), [0]]))
IK_ROWS: list[Row] = []
for _kind, (_arm, _ik) in IK_SOLVERS.items():
    _P = poses(_arm)
    _ref = _q_of(_arm, margin=0.2)
    _path = [_arm.fk(q) for q in np.linspace(_mid(_arm), _mid(_arm) + 0.1, 4)]
    _path_arg = Arg(
        st.just(np.array(_path)),
        st.one_of(
            hostile_arrays(np.array(_path)),
            st.sampled_from(
                [np.array([_moved(T, 1e308) for T in _path]), np.array(_path[:1]), np.zeros((0, 4, 4))]
            ),
        ),
    )
    _param = "theta1" if _kind == "armar" else "psi"
    IK_ROWS += [
        Row(
            f"ik.{_kind}.solve",
            call_of(_P, scalars(0.0, 0.5, -1.0, math.pi, -0.0)),
            apply(_ik.solve),
            lambda Q, c, a=_arm: _check_solutions(Q, c, a),
        ),
        Row(
            f"ik.{_kind}.solve_batch",
            call_of(
                Arg(st.just(np.array(_ik_poses(_arm, 3))), hostile_arrays(np.array(_ik_poses(_arm, 3)))),
                Arg(st.just(np.array([0.0, 0.3, -0.4])), hostile_arrays(np.array([0.0, 0.3, -0.4]))),
            ),
            apply(_ik.solve_batch),
            lambda out, c: finite(np.nan_to_num(out[0], nan=0.0)) is not None,
            examples=40,
        ),
        Row(f"ik.{_kind}.intervals", call_of(_P, branch=BRANCHES), apply(_ik.intervals), _check_intervals),
        Row(
            f"ik.{_kind}.solve_all",
            call_of(_P, per_interval=counts(1, 3, 9, cap=1000)),
            apply(_ik.solve_all),
            lambda Q, c, a=_arm: _check_solutions(Q, c, a),
            examples=40,
        ),
        Row(
            f"ik.{_kind}.nearest",
            call_of(_P, _ref, weights=arrays(st.just(np.ones(_arm.n)))),
            apply(_ik.nearest),
            lambda q, c, a=_arm: _check_solutions(q, c, a),
        ),
        Row(
            f"ik.{_kind}.follow",
            call_of(_path_arg, q0=arrays(st.just(_mid(_arm))), dt=scalars(0.01, 0.05)),
            apply(_ik.follow),
            lambda tr, c, a=_arm: _check_follow(tr, c, a),
            examples=30,
        ),
        Row(f"ik.{_kind}.why_unreachable", call_of(_P), apply(_ik.why_unreachable), lambda t, c: str(t)),
    ]
_ARMAR_IK = IK_SOLVERS["armar"][1]
IK_ROWS += [
    Row(
        "ik.armar.humanlike",
        call_of(poses(ARMAR), margin=scalars(0.0, 0.05, 0.2)),
        apply(_ARMAR_IK.humanlike),
        lambda q, c: _check_solutions(q, c, ARMAR),
    ),
    Row(
        "ik.armar.humanlike_posture",
        call_of(poses(ARMAR)),
        apply(_ARMAR_IK.humanlike_posture),
        lambda p, c: finite(p.q_model) is not None,
    ),
    Row(
        "ik.armar.elbow_height_intervals",
        call_of(poses(ARMAR)),
        apply(_ARMAR_IK.elbow_height_intervals),
        _check_intervals,
    ),
    Row(
        "ik.armar.solve_elbow_height",
        call_of(poses(ARMAR), scalars(0.0, -0.2, 0.1), within_limits=flags()),
        apply(_ARMAR_IK.solve_elbow_height),
        lambda Q, c: finite(Q) is not None,
    ),
    Row(
        "ik.srs.arm_angle",
        call_of(_q_of(IIWA, margin=0.5)),
        apply(IK_SOLVERS["srs"][1].arm_angle),
        lambda out, c: finite(out[0]) is not None,
    ),
    *[
        Row(
            f"ik.solve_numeric[{_a.name}]",
            call_of(
                st.just(_a),
                Arg(
                    st.sampled_from([_a.position(_mid(_a) + 0.1), _a.fk(_mid(_a) + 0.1)]),
                    st.one_of(
                        hostile_arrays(_a.fk(_mid(_a) + 0.1)),
                        hostile_arrays(_a.position(_mid(_a) + 0.1)),
                        st.sampled_from([_moved(_a.fk(_mid(_a)), v) for v in FAR]),
                    ),
                ),
                _q_of(_a, margin=0.2),
                restarts=counts(0, 2, cap=1000),
                closed_form=flags(),
            ),
            lambda c: pl.ik.solve_numeric(*c.args, **({"restarts": 2} | c.kwargs)),
            lambda q, c: finite(q, (c.args[0].n,)) is not None,
            examples=40,
        )
        for _a in (HOAP, ARMAR, IIWA, PANDA)
    ],
]
TABLE: list[Row] = ROBOT_ROWS + CONTROL_ROWS + METRIC_ROWS + TRAJECTORY_ROWS + KINEMATICS_ROWS + IK_ROWS


# -- the fuzz --------------------------------------------------------------------------
class CallTimeout(Exception):
    pass


def _on_alarm(signum, frame):
    raise CallTimeout(f"a call took longer than {CALL_SECONDS:g} s")


def signature(row: Row, exc: BaseException) -> str:
    """Row, exception type and the innermost frame in ``planner`` (else the last frame)."""
    frames = traceback.extract_tb(exc.__traceback__)
    inside = [f for f in frames if f"{os.sep}planner{os.sep}" in f.filename] or frames[-1:]
    where = f"{os.path.relpath(inside[-1].filename)}:{inside[-1].lineno}" if inside else "?"
    return f"{row.name}: {type(exc).__name__} at {where}"


#: {row name: [results returned and accepted, PlannerErrors raised]} of the last fuzz
TALLY: dict[str, list[int]] = {}


def attempt(row: Row, c: Call) -> tuple[str, str] | None:
    """Run one call; None when it kept the promise, else (signature, description)."""
    tally = TALLY.setdefault(row.name, [0, 0])
    signal.setitimer(signal.ITIMER_REAL, CALL_SECONDS)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                result = row.call(c)
            except pl.PlannerError as exc:
                if not str(exc).strip():
                    return f"{row.name}: {type(exc).__name__} without a message", repr(c)
                tally[1] += 1
                return None
            row.check(result, c)
            tally[0] += 1
    except BaseException as exc:  # noqa: BLE001 - the fuzz records every failure
        if isinstance(exc, KeyboardInterrupt):
            raise
        text = " ".join(str(exc).split())[:200]
        return signature(row, exc), f"{type(exc).__name__}: {text} <- {c!r}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    return None


def fuzz(rows: list[Row], *, verbose: bool = False) -> dict[str, str]:
    """{failure signature: one example} over ``rows`` (seeded, fixed example counts)."""
    failures: dict[str, str] = {}
    signal.signal(signal.SIGALRM, _on_alarm)
    for row in rows:
        start = time.perf_counter()
        _fuzz_row(row, failures)
        if verbose:
            ok, refused = TALLY.get(row.name, [0, 0])
            seconds = time.perf_counter() - start
            print(f"{row.name}: {ok} results, {refused} PlannerErrors, {seconds:.2f} s", file=sys.stderr)
    return failures


def _fuzz_row(row: Row, failures: dict[str, str]) -> None:
    @settings(
        derandomize=True,
        deadline=None,
        max_examples=row.examples,
        database=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @given(row.strategy)
    def run(c):
        outcome = attempt(row, c)
        if outcome is not None:
            failures.setdefault(*outcome)

    run()


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


#: The fuzz's child process and its output files, once started (:func:`start_early`).
_CHILD: list = []


def start_early() -> None:
    """Start the whole table in a child process under RLIMIT_AS = 3 GiB (once).

    The suite's conftest calls this right after collection when the fuzz test is collected,
    so that the child (~40 s) runs on the machine's other core beside the tests before it;
    :func:`stop_early` ends it at the session's end if no test waited for it.
    """
    if _CHILD:
        return
    out, err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
    proc = subprocess.Popen(
        [sys.executable, os.path.abspath(__file__), "--json"],
        stdout=out,
        stderr=err,
        text=True,
        preexec_fn=_limit_memory,
        cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
    )
    _CHILD.extend([proc, out, err])


def stop_early() -> None:
    """Kill the child of :func:`start_early` if it still runs, and close its output files."""
    if _CHILD:
        proc, out, err = _CHILD
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        out.close()
        err.close()
        _CHILD.clear()


@pytest.fixture(scope="module")
def fuzz_failures() -> dict[str, str]:
    """The whole table's failures, {signature: example}, from the child of :func:`start_early`."""
    start_early()
    proc, out, err = _CHILD
    try:
        proc.wait(timeout=600)
    except subprocess.TimeoutExpired:
        stop_early()
        raise
    out.seek(0)
    err.seek(0)
    stdout, stderr = out.read(), err.read()
    stop_early()
    assert proc.returncode == 0, stderr[-3000:]
    return json.loads(stdout.strip().splitlines()[-1])


def _show(failures: dict[str, str]) -> str:
    return "\n".join(f"{k}\n    {v}" for k, v in sorted(failures.items()))


def test_api_fuzz_raises_only_planner_errors(fuzz_failures):
    """Every row: no failure signature at all."""
    assert fuzz_failures == {}, _show(fuzz_failures)


def test_the_table_covers_the_entry_points():
    names = {row.name.split("[")[0] for row in TABLE}
    for fn in ("armar7", "hoap2", "from_urdf"):
        assert f"robots.{fn}" in names
    for method in ("fk", "position", "jacobian", "fk_batch", "fk_symbolic", "within_limits"):
        assert f"Arm.{method}" in names
    for fn in pl.control.__all__:
        assert f"control.{fn}" in names or fn in ("MODES", "PROJECTIONS", "GO_SIGNALS"), fn
    for fn in ("squared_jerk", "normalized_jerk", "straightness", "optimality_gap", "ldlj", "sparc"):
        assert f"metrics.{fn}" in names
    assert {"Trajectory", "Trajectory.load", "Trajectory.save"} <= names
    for fn in pl.kinematics.__all__:
        assert f"kinematics.{fn}" in names, fn
    for fn in ("model_from_dh", "model_from_axes"):
        assert f"robots.chains.{fn}" in names
    for kind in ("armar", "srs", "panda"):
        for method in (
            "solve",
            "solve_batch",
            "intervals",
            "solve_all",
            "nearest",
            "follow",
            "why_unreachable",
        ):
            assert f"ik.{kind}.{method}" in names
    assert {"ik.armar.humanlike", "ik.armar.humanlike_posture", "ik.solve_numeric"} <= names


if __name__ == "__main__":
    prefixes = [a for a in sys.argv[1:] if not a.startswith("--")]
    chosen = [r for r in TABLE if not prefixes or any(r.name.startswith(p) for p in prefixes)]
    found = fuzz(chosen, verbose="--json" not in sys.argv)
    if "--json" in sys.argv:
        print(json.dumps(found))
    else:
        for sig, example in sorted(found.items()):
            print(sig, "\n    ", example)
        print(f"{len(found)} distinct failure signatures over {len(chosen)} rows")
