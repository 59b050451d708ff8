"""Fuzz of the trajectory optimizer and the retiming: hostile arguments, only PlannerError.

Hypothesis draws argument sets for :func:`planner.trajopt.min_jerk` (every keyword) and
:func:`planner.timing.retime` (path, v_max, a_max, lower, upper, dt, arm) that mix
valid values (HOAP-2, 4 joints, a few knots: small solves) with hostile ones: wrong
shapes, NaN/inf, extreme finite values (±1e308, 1e300, 5e-324, -0.0), 10**400, bool,
str, None, ndarray subclasses (np.matrix, a subclass of the fuzz's own, masked arrays
with and without a masked entry, a memmap), object arrays, huge counts, empty arrays,
paths of 1 or 1 000 000 waypoints, lists of mixed types. Each call runs with warnings
turned into errors. An example passes when

* the call raises a :class:`planner.PlannerError` with a message, or
* it returns a :class:`planner.Trajectory` that is finite, starts (and for a fixed end
  ends) where asked, stays within the joint limits — for ``min_jerk`` at every time,
  from the extrema of each interval's cubic found independently (``numpy.roots`` of its
  derivative), for ``retime`` at every sample — and within the rate limits given, as
  documented: for ``min_jerk`` q̈ at every sample, q̇ at the knots and q⃛ on every
  interval (to 10⁻⁶ relative: the solvers' residuals), for ``retime`` q̇ and q̈ at the
  samples to 0.5 %.

Anything else (another exception, a warning, a rejected result, a MemoryError, a call
longer than :data:`CALL_SECONDS`) is a failure, counted by its signature (entry point,
exception type, innermost ``planner`` frame). The fuzz runs in a child process under
``RLIMIT_AS`` = 3 GiB, so an unbounded allocation is a MemoryError there and not a
swapping machine; the child must also write nothing but its result (no solver output
leaks). Seeded (``derandomize=True``), a fixed number of examples per entry point.
``python tests/test_fuzz_trajopt.py`` runs it directly and prints the signatures.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import traceback
import warnings
from decimal import Decimal
from fractions import Fraction

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import planner as pl
from planner import _checks

MEMORY_LIMIT = 3 * 2**30  # bytes of address space of the fuzz process
CALL_SECONDS = 20.0  # a single call longer than this is a failure
EXAMPLES = {"min_jerk": 260, "retime": 200}
REL = 1e-6  # min_jerk's rate limits hold to this relative tolerance (the solvers' residuals)

NAN, INF = float("nan"), float("inf")
with warnings.catch_warnings():  # NumPy's PendingDeprecationWarning of np.matrix itself
    warnings.simplefilter("ignore", PendingDeprecationWarning)
    MATRIX = np.matrix([[1.0]])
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
    True,
    False,
    np.bool_(True),
    "x",
    "1.0",
    b"1",
    None,
    1j,
    [],
    [1.0],
    {},
    object(),
    np.array(1.0),
    MATRIX,
    1e308,
    -1e308,
    np.float64(-1e308),
    np.ma.masked,
    np.ma.masked_array(1.0, mask=False),
    np.float64(NAN),
    np.float32(3e38),
    np.int64(2**62),
    Decimal("1.0"),
    Fraction(1, 2),
]
BAD_ENTRIES = [NAN, INF, -INF, 1e300, -1e300, 5e-324, 10**400, "a", None, True, 1j, [1.0], Decimal("1")]
#: Extreme finite entries (each a valid float).
EXTREME_ENTRIES = [1e308, -1e308, 1e300, 5e-324, -5e-324, -0.0, 2.2250738585072014e-308]


class Subclass(np.ndarray):
    """An ndarray subclass of the fuzz's own (it adds nothing: any code must treat it as an array)."""


WORK = tempfile.mkdtemp(prefix="planner-fuzz-trajopt-")
_MEMMAPS = [0]


def memmap_of(v: np.ndarray) -> np.ndarray:
    """``v`` as a read-write np.memmap backed by a file of the fuzz's folder (v itself when empty)."""
    if v.size == 0:
        return v
    _MEMMAPS[0] += 1
    m = np.memmap(os.path.join(WORK, f"memmap{_MEMMAPS[0]}.dat"), dtype=float, mode="w+", shape=v.shape)
    m[...] = v
    return m


HOAP = pl.robots.hoap2()
LO, HI = HOAP.lower, HOAP.upper
N_JOINTS = HOAP.n
RNG = np.random.default_rng(11)
HUGE_PATH = RNG.uniform(LO, HI, size=(1_000_000, N_JOINTS))  # 32 MB: refused before any work


OMIT = object()  # a keyword left out of the call


def bad_scalars() -> st.SearchStrategy:
    """A hostile scalar, or any float (NaN, ±inf, subnormal, huge)."""
    return st.one_of(st.sampled_from(BAD_SCALARS), st.floats())


@st.composite
def hostile(draw, valid):
    """``valid`` (an array) mutated: a bad entry, a wrong shape, container or dtype."""
    v = np.array(valid, dtype=float)
    kind = draw(
        st.sampled_from(
            [
                "entry",
                "list",
                "shape",
                "matrix",
                "object",
                "dtype",
                "mixed",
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
    if kind == "extreme":
        out = v.copy()
        out.flat[draw(st.integers(0, v.size - 1))] = draw(st.sampled_from(EXTREME_ENTRIES))
        return out
    if kind in ("entry", "list"):
        i = draw(st.integers(0, v.size - 1))
        out = v.astype(object)
        out.flat[i] = draw(st.sampled_from(BAD_ENTRIES))
        return out.tolist() if kind == "list" else out
    if kind == "shape":
        options = [v[..., :-1], v[None], v[..., None], np.concatenate([v.ravel()] * 2), v.ravel()]
        return draw(st.sampled_from(options + ([v.T] if v.ndim == 2 else [])))
    if kind == "matrix":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PendingDeprecationWarning)
            return np.matrix(v)
    if kind == "object":
        return v.astype(object)
    if kind == "dtype":
        return draw(st.sampled_from([v.astype(bool), v.astype(complex), v.astype(str), v.astype(np.float32)]))
    if kind == "mixed":
        return [1.0, "a", None, 2]
    if kind == "empty":
        return draw(st.sampled_from([np.zeros(0), np.zeros((0, N_JOINTS)), []]))
    return draw(st.sampled_from(BAD_SCALARS))


def in_box(lo, hi, *, margin: float = 0.0) -> st.SearchStrategy:
    """Arrays lo − margin·span ≤ a ≤ hi + margin·span (lo, hi of the same shape)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    u = st.lists(st.floats(-margin, 1.0 + margin), min_size=lo.size, max_size=lo.size)
    return u.map(lambda s: lo + np.reshape(s, lo.shape) * (hi - lo))


def rate_limits(lo: float, hi: float) -> tuple[st.SearchStrategy, st.SearchStrategy]:
    """(valid, hostile) strategies of an optional rate limit.

    Valid ones are in [lo, hi], a scalar or per joint, or none.
    """
    per_joint = in_box(np.full(N_JOINTS, lo), np.full(N_JOINTS, hi))
    valid = st.one_of(st.just(OMIT), st.just(None), st.floats(lo, hi), per_joint)
    return valid, st.one_of(bad_scalars(), per_joint.flatmap(hostile))


@st.composite
def arguments(draw, valid: dict, bad: dict) -> dict:
    """Keyword arguments: every one valid (from ``valid``, OMIT leaves it out), or some hostile.

    One, or several, are hostile (from ``bad``): one hostile value at a time shows which rule
    refuses it, all valid ones reach the solvers.
    """
    mode = draw(st.sampled_from(["valid", "valid", "one", "one", "one", "many"]))
    keys = sorted(bad)
    if mode == "valid":
        chosen = set()
    elif mode == "one":
        chosen = {draw(st.sampled_from(keys))}
    else:
        chosen = set(draw(st.lists(st.sampled_from(keys), min_size=2, max_size=len(keys))))
    drawn = {key: draw(bad[key] if key in chosen else valid[key]) for key in valid}
    return {key: value for key, value in drawn.items() if value is not OMIT}


# -- min_jerk ---------------------------------------------------------------------------
def _trajectory(*args, **kwargs):
    """A Trajectory, or None where the class itself refuses these values."""
    try:
        return pl.Trajectory(*args, **kwargs)
    except pl.PlannerError:
        return None


def _seed_trajectories():
    """Seeds: two valid ones first, then hostile ones (those the Trajectory class accepts)."""
    q0, q1 = (LO + HI) / 2, LO + 0.7 * (HI - LO)
    joint = pl.trajopt.min_jerk(HOAP, q0, q_goal=q1, duration=1.0, knots=6, cost="joint")
    t, rest, line = np.linspace(0.0, 1.0, 5), np.zeros((5, N_JOINTS)), np.linspace(q0, q1, 5)
    hostile_seeds = [
        _trajectory(t, line[:, :3]),  # 3 joints
        _trajectory(t[:1], q0[None]),  # one sample
        _trajectory(t, np.full((5, N_JOINTS), 1e300)),  # values beyond any joint range
        _trajectory(t, np.full((5, N_JOINTS), 1e6), qd=rest + 1e6, qdd=rest + 1e6),
        _trajectory(t * 1e300, line, qd=rest, qdd=rest),  # a duration beyond float's squares
        _trajectory(t * 1e-300, line, qd=rest, qdd=rest),  # a vanishing duration
        "seed",
        line,
        1.0,
    ]
    return [joint, _trajectory(t, line)] + [seed for seed in hostile_seeds if seed is not None]


SEEDS = _seed_trajectories()
SOLVERS = ["qp", "ipopt", "daqp", "quadprog", "osqp"]
WRONG_CHOICES = ["", "nope", "HAND", "hand ", None, 1, True, ["hand"], b"hand", np.str_("joint")]


@st.composite
def min_jerk_calls(draw):
    """(args, kwargs) of a min_jerk call: arm, q0 and the keywords."""
    q0 = draw(in_box(LO, HI))
    q_near = draw(in_box(LO, HI))
    q1 = q0 + draw(st.floats(0.0, 1.0)) * (q_near - q0)
    pose = HOAP.fk(q1)
    targets = [pose[:3, 3], pose, HOAP.fk(q0)[:3, 3], pose[:3, 3] + 10.0]  # + at the start, far
    goal = draw(st.sampled_from(["target"] * 3 + ["q_goal"] * 3 + ["both", "neither"]))
    cost = draw(st.sampled_from([OMIT, "hand", "joint", "joint", np.str_("joint")]))
    solvers = [OMIT, None, "ipopt"] + (SOLVERS if cost in ("joint",) else [])
    v_max, a_max, j_max = rate_limits(0.3, 20.0), rate_limits(1.0, 50.0), rate_limits(10.0, 300.0)
    valid = {
        "arm": st.just(HOAP),
        "q0": st.just(q0),
        "target": st.sampled_from(targets) if goal in ("target", "both") else st.just(OMIT),
        "q_goal": st.sampled_from([q1, q1, q0]) if goal in ("q_goal", "both") else st.just(OMIT),
        "duration": st.sampled_from([0.6, 1.0, 1.0, 2.0, _checks.MIN_DURATION, _checks.MAX_DURATION]),
        # always given: the default 50 knots would make every valid hand-cost solve a large one
        "knots": st.sampled_from([4, 5, 6, np.int64(6)]),
        "cost": st.just(cost),
        "v_max": v_max[0],
        "a_max": a_max[0],
        "j_max": j_max[0],
        "seed": st.sampled_from([OMIT, None, SEEDS[0], SEEDS[1]]),
        "solver": st.sampled_from(solvers),
        "joint_weight": st.sampled_from([OMIT, 1e-4, 1e-2, _checks.MIN_WEIGHT, _checks.MAX_WEIGHT]),
        "dt": st.sampled_from([OMIT, None, None, 0.01, 0.05]),
    }
    bad = {
        "arm": st.sampled_from([None, "hoap2", HOAP.model, 1]),
        "q0": st.one_of(hostile(q0), in_box(LO, HI, margin=0.2)),
        "target": st.sampled_from(targets).flatmap(hostile),
        "q_goal": st.one_of(hostile(q1), in_box(LO, HI, margin=0.2)),
        "duration": bad_scalars(),
        "knots": st.one_of(
            st.sampled_from(
                [3, _checks.MAX_KNOTS + 1, 1_000_000, 10**400, 6.0, True, -1, np.uint64(2**64 - 1)]
            ),
            st.sampled_from(BAD_SCALARS),
        ),
        "cost": st.sampled_from(WRONG_CHOICES),
        "v_max": v_max[1],
        "a_max": a_max[1],
        "j_max": j_max[1],
        "seed": st.sampled_from(SEEDS[2:]),
        "solver": st.sampled_from(WRONG_CHOICES),
        "joint_weight": bad_scalars(),
        "dt": st.one_of(bad_scalars(), st.sampled_from([1e-9, _checks.MIN_DT, 1e-300])),
    }
    kwargs = draw(arguments(valid, bad))
    kwargs.setdefault("duration", 1.0)  # required keywords: never left out
    return (kwargs.pop("arm", HOAP), kwargs.pop("q0", q0)), kwargs


def _limits_of(arm, ends):
    """The joint limits, reaching out to the fixed ends (accepted within 1e-9 rad outside)."""
    return np.minimum.reduce([arm.lower, *ends]), np.maximum.reduce([arm.upper, *ends])


def _cubic_extrema(q, v, a, j, h):
    """Min and max over τ ∈ [0, h] of q + vτ + aτ²/2 + jτ³/6 (scalars), from numpy.roots of its derivative.

    Independent of the library's cubic_range.
    """
    taus = [0.0, h] + [r.real for r in np.roots([j / 2, a, v]) if abs(r.imag) < 1e-12 and 0 < r.real < h]
    values = [q + t * (v + t * (a / 2 + t * j / 6)) for t in taus]
    return min(values), max(values)


def check_trajectory(traj):
    assert isinstance(traj, pl.Trajectory), f"returned a {type(traj).__name__}"
    assert len(traj) >= 2 and np.all(np.diff(traj.t) > 0), "t not increasing"
    for key in ("t", "q", "qd", "qdd", "x"):
        assert getattr(traj, key) is None or np.all(np.isfinite(getattr(traj, key))), f"non-finite {key}"
    json.dumps(traj.info)


def _rate(kwargs, key):
    value = kwargs.get(key)
    return None if value is None else np.broadcast_to(np.asarray(value, dtype=float), (N_JOINTS,))


def check_min_jerk(traj, args, kwargs):
    check_trajectory(traj)
    arm, q0 = args
    q0 = np.asarray(q0, dtype=float)
    np.testing.assert_allclose(traj.q[0], q0, atol=1e-12, rtol=0)
    np.testing.assert_allclose(traj.t[[0, -1]], [0.0, float(kwargs["duration"])], rtol=1e-12)
    ends = [q0]
    if kwargs.get("q_goal") is not None:
        ends.append(np.asarray(kwargs["q_goal"], dtype=float))
        np.testing.assert_allclose(traj.q[-1], ends[-1], atol=1e-9, rtol=0)
    else:
        target = np.asarray(kwargs["target"], dtype=float)
        goal = target if target.shape == (3,) else target[:3, 3]
        assert np.linalg.norm(HOAP.position(traj.q[-1]) - goal) < 1e-6, "target not reached"
    lower, upper = _limits_of(arm, ends)
    assert np.all(traj.q >= lower) and np.all(traj.q <= upper), "a sample outside the limits"
    v_max, a_max, j_max = (_rate(kwargs, k) for k in ("v_max", "a_max", "j_max"))
    # q̈ is piecewise linear: its knot bounds hold at every sample; v_max holds at the knots
    # (documented; q̇ may exceed it between them, see the knot check below)
    if a_max is not None:
        assert np.all(np.abs(traj.qdd) <= a_max * (1 + REL)), "a sample beyond a_max"
    if kwargs.get("dt") is None:  # the knots: the exact cubic between them
        jerk, h = traj.extras["jerk"], traj.t[1] - traj.t[0]
        if v_max is not None:
            assert np.all(np.abs(traj.qd) <= v_max * (1 + REL)), "a knot beyond v_max"
        if j_max is not None:
            assert np.all(np.abs(jerk) <= j_max * (1 + REL)), "jerk beyond j_max"
        N = len(traj) - 1
        for k in range(N):
            # the last interval as the library evaluates it: about its end state, backwards
            base, sign = (k, 1.0) if k < N - 1 else (N, -1.0)
            for i in range(N_JOINTS):
                q, v, a, j = traj.q[base, i], sign * traj.qd[base, i], traj.qdd[base, i], sign * jerk[k, i]
                low, high = _cubic_extrema(q, v, a, j, h)
                assert lower[i] <= low and high <= upper[i], f"interval {k} leaves the limits of joint {i}"


def call_min_jerk(args, kwargs):
    return pl.trajopt.min_jerk(*args, **kwargs)


# -- retime -----------------------------------------------------------------------------
@st.composite
def retime_calls(draw):
    """(args, kwargs) of a retime call: the path and the keywords."""
    K = draw(st.integers(2, 8))
    W = draw(in_box(np.tile(LO, (K, 1)), np.tile(HI, (K, 1))))
    special = [
        W[:1],  # one waypoint
        np.repeat(W[:1], 3, axis=0),  # a path that does not move
        HUGE_PATH,  # 1 000 000 waypoints
        np.array([[0.0] * N_JOINTS, [0.5] * N_JOINTS]) * 1e6,
        np.array([[0.0] * N_JOINTS, [0.5] * N_JOINTS]) * 1e300,
        np.array([[0.0], [1.0]]),  # one joint
        np.zeros((2, 0)),
        np.zeros((2, 200)),
        SEEDS[3],  # a Trajectory of one sample
        [[0.1] * N_JOINTS, [0.2, "a", None, 0.3]],
    ]
    per_joint = in_box(np.full(N_JOINTS, 0.5), np.full(N_JOINTS, 10.0))
    valid = {
        "path": st.sampled_from([W, W, W.tolist(), SEEDS[0]]),
        "v_max": st.one_of(st.floats(0.5, 3.0), per_joint),
        "a_max": st.one_of(st.floats(2.0, 10.0), per_joint),
        "lower": st.sampled_from([OMIT, None, LO, -INF, float(np.min(LO))]),
        "upper": st.sampled_from([OMIT, None, HI, INF, float(np.max(HI))]),
        "dt": st.sampled_from([OMIT, 1e-2, 5e-3]),
        "arm": st.sampled_from([OMIT, None, HOAP]),
    }
    bad = {
        "path": st.one_of(st.sampled_from(special), hostile(W)),
        "v_max": st.one_of(bad_scalars(), per_joint.flatmap(hostile)),
        "a_max": st.one_of(bad_scalars(), per_joint.flatmap(hostile)),
        "lower": st.one_of(st.sampled_from([0.0, 10.0, 1e300, NAN]), hostile(LO)),
        "upper": st.one_of(st.sampled_from([0.0, -10.0, -1e300, NAN]), hostile(HI)),
        "dt": st.one_of(bad_scalars(), st.sampled_from([1e-9, _checks.MIN_DT, _checks.MAX_DT])),
        "arm": st.sampled_from(["hoap2", HOAP.model, 1]),
    }
    kwargs = draw(arguments(valid, bad))
    kwargs.setdefault("v_max", 2.0)  # required keywords: never left out
    kwargs.setdefault("a_max", 5.0)
    return (kwargs.pop("path", W),), kwargs


def check_retime(traj, args, kwargs):
    check_trajectory(traj)
    (path,) = args
    W = path.q if isinstance(path, pl.Trajectory) else np.asarray(path, dtype=float)
    n = W.shape[1]
    assert traj.t[0] == 0.0 and len(traj) <= _checks.MAX_SAMPLES
    np.testing.assert_allclose(traj.q[[0, -1]], W[[0, -1]], atol=1e-9, rtol=0)
    v_max = np.broadcast_to(np.asarray(kwargs["v_max"], dtype=float), (n,))
    a_max = np.broadcast_to(np.asarray(kwargs["a_max"], dtype=float), (n,))
    assert np.all(np.abs(traj.qd) <= v_max * 1.005), "a sample beyond v_max"
    assert np.all(np.abs(traj.qdd) <= a_max * 1.005), "a sample beyond a_max"
    arm = kwargs.get("arm")
    lower, upper = kwargs.get("lower"), kwargs.get("upper")
    lo = np.broadcast_to(
        np.asarray(lower if lower is not None else (arm.lower if arm else -INF), float), (n,)
    )
    hi = np.broadcast_to(np.asarray(upper if upper is not None else (arm.upper if arm else INF), float), (n,))
    assert np.all(traj.q >= lo - 1e-12) and np.all(traj.q <= hi + 1e-12), (
        "a sample outside the position limits"
    )


def call_retime(args, kwargs):
    return pl.timing.retime(*args, **kwargs)


ENTRIES = {
    "min_jerk": (min_jerk_calls(), call_min_jerk, check_min_jerk),
    "retime": (retime_calls(), call_retime, check_retime),
}


# -- the fuzz ---------------------------------------------------------------------------
class CallTimeout(Exception):
    pass


def _on_alarm(signum, frame):
    raise CallTimeout(f"a call took longer than {CALL_SECONDS:g} s")


def signature(entry: str, exc: BaseException) -> str:
    """Entry point, exception type and the innermost frame in ``planner`` (else the last)."""
    frames = traceback.extract_tb(exc.__traceback__)
    inside = [f for f in frames if f"{os.sep}planner{os.sep}" in f.filename] or frames[-1:]
    where = f"{os.path.relpath(inside[-1].filename)}:{inside[-1].lineno}" if inside else "?"
    return f"{entry}: {type(exc).__name__} at {where}"


def _short(value) -> str:
    text = repr(value) if not isinstance(value, np.ndarray) else f"array{value.shape}:{value.dtype}"
    return text if len(text) <= 80 else text[:77] + "..."


def describe(args, kwargs) -> str:
    return "(" + ", ".join([_short(a) for a in args] + [f"{k}={_short(v)}" for k, v in kwargs.items()]) + ")"


def attempt(entry: str, args, kwargs):
    """None when the call kept the promise, else (signature, description)."""
    _, call, check = ENTRIES[entry]
    signal.setitimer(signal.ITIMER_REAL, CALL_SECONDS)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                result = call(args, kwargs)
            except pl.PlannerError as exc:
                if not str(exc).strip():
                    return f"{entry}: {type(exc).__name__} without a message", describe(args, kwargs)
                return None
            check(result, args, kwargs)
    except BaseException as exc:  # noqa: BLE001 - the fuzz records every failure
        if isinstance(exc, KeyboardInterrupt):
            raise
        text = " ".join(str(exc).split())[:200]
        return signature(entry, exc), f"{type(exc).__name__}: {text} <- {describe(args, kwargs)}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    return None


def fuzz(entries) -> dict[str, str]:
    """{failure signature: one example} (seeded, fixed example counts)."""
    failures: dict[str, str] = {}
    signal.signal(signal.SIGALRM, _on_alarm)
    for entry in entries:
        _runner(entry, failures)()
    return failures


def _runner(entry: str, failures: dict):
    """The seeded Hypothesis test of one entry point, recording into ``failures``."""

    @settings(
        derandomize=True,
        deadline=None,
        max_examples=EXAMPLES[entry],
        database=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @given(ENTRIES[entry][0])
    def run(drawn):
        outcome = attempt(entry, *drawn)
        if outcome is not None:
            failures.setdefault(*outcome)

    return run


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def test_trajopt_and_timing_fuzz_raise_only_planner_errors():
    """Both entry points in a child process under RLIMIT_AS = 3 GiB: no failure signature.

    Nothing is written to stdout or stderr but the result.
    """
    proc = subprocess.run(
        [sys.executable, os.path.abspath(__file__), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=_limit_memory,
        cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stderr == "", f"output leaked to stderr: {proc.stderr[-3000:]}"
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, f"output leaked to stdout: {proc.stdout[-3000:]}"
    failures = json.loads(lines[0])
    assert failures == {}, "\n".join(f"{k}\n    {v}" for k, v in failures.items())


if __name__ == "__main__":
    chosen = [a for a in sys.argv[1:] if not a.startswith("--")] or list(ENTRIES)
    found = fuzz(chosen)
    if "--json" in sys.argv:
        print(json.dumps(found), flush=True)
        os._exit(0)  # no interpreter teardown: only what the calls wrote reaches stderr
    else:
        for sig, example in sorted(found.items()):
            print(sig, "\n    ", example)
        print(f"{len(found)} distinct failure signatures")
