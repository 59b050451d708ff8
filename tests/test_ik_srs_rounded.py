"""SrsIK on SRS URDFs written with rounded constants, near the singular q2, q4, q6 = 0.

The URDFs are written here as pybullet's ``kuka_iiwa/model.urdf`` writes the iiwa 14: every
joint turns about its own z axis and the frames are turned by ``rpy`` angles of ±π/2 and π,
written with a given number of decimals (pybullet: 11, so π/2 = 1.57079632679), and the
limits likewise. The truths: the arm's own Pinocchio FK (the configuration a pose came from
is a known solution), the nominal iiwa 14 (:func:`planner.robots.iiwa14`), a dense scan of
the arm angle over all branches, and the numeric IK without the closed form.
"""

import importlib
import math
import pathlib
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_ik_srs import other_srs

import planner as pl
from planner.errors import NotConverged, SolverError, Unreachable
from planner.ik import numeric_lm, solve_numeric
from planner.ik.srs import SrsIK, recognize
from planner.ik.srs.solver import SOLUTION_TOL

#: joint placements of pybullet's iiwa 14: (rpy as multiples (r, p, y) of π/2, xyz [m])
_PYBULLET_JOINTS = [
    ((0, 0, 0), "0 0 0.1575"),
    ((1, 0, 2), "0 0 0.2025"),
    ((1, 0, 2), "0 0.2045 0"),
    ((1, 0, 0), "0 0 0.2155"),
    ((-1, 2, 0), "0 0.1845 0"),
    ((1, 0, 0), "0 0 0.2155"),
    ((-1, 2, 0), "0 0.081 0"),
]
_LIMITS_DEG = (170, 120, 170, 120, 170, 120, 175)
_TIP = "0 0 0.045"  # to the flange (tool0), 0.126 m past the wrist with the 0.081 above


def _num(x: float, digits: int | None) -> str:
    return repr(float(x)) if digits is None else repr(round(float(x), digits))


def iiwa_urdf(digits: int | None, offsets: np.ndarray | None = None) -> str:
    """The URDF text of the iiwa 14 in pybullet's form, π-constants rounded to ``digits`` decimals.

    ``offsets`` (7, 3) [m], when given, are added to each joint's origin xyz.
    """
    out = ['<?xml version="1.0"?>', '<robot name="lbr_iiwa">', '<link name="lbr_iiwa_link_0"/>']
    for i, ((r, p, y), xyz) in enumerate(_PYBULLET_JOINTS):
        rpy = " ".join(_num(k * math.pi / 2, digits) for k in (r, p, y))
        if offsets is not None:
            xyz = " ".join(repr(float(v)) for v in np.array(xyz.split(), dtype=float) + offsets[i])
        lim = _num(math.radians(_LIMITS_DEG[i]), digits)
        out += [
            f'<link name="lbr_iiwa_link_{i + 1}"/>',
            f'<joint name="lbr_iiwa_joint_{i + 1}" type="revolute">'
            f'<parent link="lbr_iiwa_link_{i}"/><child link="lbr_iiwa_link_{i + 1}"/>'
            f'<origin rpy="{rpy}" xyz="{xyz}"/><axis xyz="0 0 1"/>'
            f'<limit effort="300" lower="-{lim}" upper="{lim}" velocity="10"/></joint>',
        ]
    out += [
        '<link name="tool0"/>',
        '<joint name="tool0_joint" type="fixed"><parent link="lbr_iiwa_link_7"/><child link="tool0"/>'
        f'<origin rpy="0 0 0" xyz="{_TIP}"/></joint>',
        "</robot>",
    ]
    return "\n".join(out)


_ARMS: dict = {}


@pytest.fixture(scope="module")
def rounded(tmp_path_factory):
    """rounded(digits) → (arm, SrsIK) of the URDF written with that many decimals (None: full)."""
    folder = tmp_path_factory.mktemp("rounded_urdfs")

    def make(digits):
        if digits not in _ARMS:
            path = folder / f"iiwa_{digits}.urdf"
            path.write_text(iiwa_urdf(digits))
            arm = pl.robots.from_urdf(str(path), tip="tool0")
            _ARMS[digits] = (arm, SrsIK(arm))
        return _ARMS[digits]

    return make


def pose_error(arm, q, T) -> float:
    F = arm.fk(q)
    return max(float(np.linalg.norm(F[:3, 3] - T[:3, 3])), float(np.abs(F[:3, :3] - T[:3, :3]).max()))


def in_limits(arm, q) -> bool:
    return bool(np.all(q >= arm.lower) and np.all(q <= arm.upper))


#: the elbow's curvature c [m] of |W − S| = l_u + l_f − c θ4² near the stretched elbow
_ELBOW_C = 0.42 * 0.40 / (2 * (0.42 + 0.40))


def slack(arm, q, T) -> float:
    """How far the pose T, reproduced by q to e = pose_error, lets a solution's distance move [rad].

    Near the stretched elbow the pose fixes θ4 only to √(e / c); near aligned axes 1, 3
    (5, 7) it fixes θ1 − θ3 (θ5 − θ7) only to ~e / |sin θ2| (|sin θ6|).
    """
    e = max(pose_error(arm, q, T), 1e-16)
    sines = max(min(abs(math.sin(q[1])), abs(math.sin(q[5]))), 1e-12)
    return math.sqrt(e / _ELBOW_C) + e / sines


@pytest.mark.parametrize("digits", [None, 16, 13, 11, 10])
def test_the_written_urdf_is_the_iiwa_14(rounded, digits):
    """The rounded URDF is the nominal iiwa 14 to its rounding, and SrsIK takes it as an SRS arm."""
    arm, ik = rounded(digits)
    nominal = pl.robots.iiwa14()
    Q = np.random.default_rng(2).uniform(arm.lower, arm.upper, size=(50, 7))
    worst = max(float(np.abs(arm.fk(q) - nominal.fk(q)).max()) for q in Q)
    assert worst <= (1e-14 if digits in (None, 16) else 60 * 10.0**-digits)
    np.testing.assert_allclose(arm.upper, nominal.upper, atol=10.0**-10)
    params = recognize(arm)
    assert params is not None and params.misfit <= 1e-9
    # the reach margin bounds how far the rounded axes let |W − S| leave the elbow's range
    assert params.reach_margin >= 2 * params.gaps.sum()


@st.composite
def near_singular(draw):
    """(digits, q as unit-interval fractions, the singular joint, its offset, q_ref fractions)."""
    digits = draw(st.sampled_from([None, 13, 12, 11, 10]))
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    joint = draw(st.sampled_from([1, 3, 5]))
    offset = draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** -draw(st.floats(6.0, 12.0))
    ref = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    return digits, u, joint, offset, ref


@settings(derandomize=True, deadline=None, max_examples=20)
@given(near_singular())
def test_closed_form_agrees_with_numeric_near_singular(rounded, case):
    """Within 1e-12 … 1e-6 of q2, q4 or q6 = 0 on rounded URDFs (:func:`_agrees_near_singular`)."""
    _agrees_near_singular(rounded, case)


@pytest.mark.slow
@settings(derandomize=True, deadline=None, max_examples=400)
@given(near_singular())
def test_closed_form_agrees_with_numeric_near_singular_400(rounded, case):
    """The same over 400 examples."""
    _agrees_near_singular(rounded, case)


def test_numeric_in_the_elbow_band(rounded):
    """Found by the 400-example run: nominal URDF, θ4 = 1e-6, θ1, θ3, θ7 on their lower limits.

    A strict xfail before. solve_numeric (closed_form=False, tol 1e-12) answers 2.7715 from
    q_ref at θ4 = 2.35e-6, reproducing the pose to 4.6e-13: a solution by the toolkit's
    definition (pose error ≤ SOLUTION_TOL = 1e-12, solve_numeric's smallest tol). nearest
    answered 2.8327 at θ4 = 1.03e-6 (exact to 5e-15). The exact solutions (θ4* = 1.0007e-6)
    come no nearer than ~2.88: with θ1 and θ7 on their limits the in-limit arc of the elbow's
    circle (radius ~θ4) shrinks as θ4 does, and |W − S| = l_u + l_f − c θ4² lets the band of
    solutions reach θ4 ∈ [0, 3.3e-6]. nearest now also searches that band (SrsIK._in_band:
    the closed form of the pose with its wrist moved by |δ| ≤ 5e-13 along S → W, each answer
    a solution of the pose to |δ|): 2.7713.
    """
    _agrees_near_singular(
        rounded, (None, [0.0, 0.25, 0.0, 0.0, 0.25, 0.25, 0.0], 3, 1e-06, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    )


#: drawn by test_closed_form_agrees_with_numeric_near_singular only in some runs (digits, q and
#: q_ref fractions, joint, offset as near_singular draws them): nominal URDF, θ4 = −1e-6 with θ1,
#: θ3, θ5, θ7 on their lower limits, q_ref on limits
ELBOW_BAND_CASE = (
    None, [0.0, 0.8125, 0.0, 0.0, 0.0, 0.9375, 0.0], 3, -1e-06, [0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
)  # fmt: skip


def test_band_descent_reaches_the_numeric_answer(rounded):
    """The answer of nearest is no farther from q_ref than solve_numeric's here (it was 5.1e-9 farther).

    Hypothesis draws this case only when some modules of planner are loaded (it draws some
    values from the constants of the local modules in sys.modules: planner.ik.near and 8 others,
    loaded by tests/test_ik_near*.py before it), so the family test failed in one file order and
    passed in another; nearest itself gave the same answer in both. The wrist shifts of
    SrsIK._in_band answered 2.25208091067 at a pose error of 5.0e-13, solve_numeric
    (closed_form=False, tol 1e-12) 2.25208090558 at 4.9e-13: the band's nearest point is not
    along S → W only. nearest now ends with a descent along the band (SrsIK._band_descent).
    """
    _agrees_near_singular(rounded, ELBOW_BAND_CASE)


#: held-out (seed 181818): the full-precision URDF with its joint origins moved by these (7, 3) [m]
SINGULAR_ROOT_OFFSETS = [
    [8.085e-11, 3.422e-10, 3.857e-10], [-2.795e-10, 4.247e-10, 2.071e-10],
    [1.111e-10, 4.588e-10, -2.609e-10], [-1.829e-10, 2.783e-10, 1.015e-10],
    [5.9e-11, -3.296e-10, -9.683e-11], [-2.007e-10, -9.312e-11, -4.524e-10],
    [1.745e-10, -3.048e-10, 3.786e-10],
]  # fmt: skip


def test_band_descent_at_a_singular_root(tmp_path):
    """θ4 = 1.7e-11 and θ6 = 3e-9 (axes 3, 5, 7 near one line), θ1 on its limit, origins moved ≤ 5e-10 m.

    nearest answered 2.3207126 from q_ref, 3.9e-5 farther than solve_numeric (closed_form=False,
    tol 1e-12: 2.3206742, found from a random restart): the band's descent stalled at the
    singular root (damped restoration). With the undamped one continuing it: 2.3200783, a
    solution to 5.5e-15.
    """
    path = tmp_path / "iiwa_moved.urdf"
    path.write_text(iiwa_urdf(None, np.array(SINGULAR_ROOT_OFFSETS)))
    arm = pl.robots.from_urdf(str(path), tip="tool0")
    q = np.clip(
        [-2.9670597283903604, -1.1456416037546033, 0.5633530870388959, 1.6633536577763334e-11,
         2.448826846528279, 3.0098806634545986e-09, -0.5915023813248261],
        arm.lower, arm.upper,
    )  # fmt: skip
    q_ref = np.array([-1.2938380223392412, -0.3452039463025851, -1.8880645163988317, -0.6276507275257195,
                      -1.231792889686266, -0.8870043126882461, 0.0787913994674807])  # fmt: skip
    T = arm.fk(q)
    qn = SrsIK(arm).nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    qm = solve_numeric(arm, T, q_ref, closed_form=False, tol=1e-12)
    assert pose_error(arm, qm, T) <= SOLUTION_TOL
    dn = float(np.linalg.norm(qn - q_ref))
    assert dn <= np.linalg.norm(q - q_ref) + 1e-9 and dn <= np.linalg.norm(qm - q_ref) + 1e-9


def test_band_descent_from_the_polished_answer(rounded):
    """Held-out (seed 181818): 9 decimals, θ4 = −5.8e-10, θ6 = 3.3e-10 (stretched and aligned).

    Before its last polish the answer reproduced the pose to 9.8e-10 only, 2.7023734654 from
    q_ref; the band's descent from it was farther than that, so it was not kept, and the
    polish then gave 2.7023734747: 2.1e-9 farther than solve_numeric (closed_form=False, tol
    1e-12: 2.7023734726) and than the numeric descent from q. The descent now starts from the
    polished answer: 2.7023734726.
    """
    arm, ik = rounded(9)
    q = np.clip(
        [0.6775541295501779, 0.7674253490653529, -1.8902258850061693, -5.799603884507817e-10,
         0.11704373423309722, 3.2582513092832026e-10, 0.7558648384427067],
        arm.lower, arm.upper,
    )  # fmt: skip
    q_ref = np.array([0.18950930759382212, -0.9249220023747433, -2.9274545805990013, 0.3496690683361079,
                      2.554404235867198, -1.867616304837095, -1.9734936255193394])  # fmt: skip
    T = arm.fk(q)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    qm = solve_numeric(arm, T, q_ref, closed_form=False, tol=1e-12)
    search = numeric_lm.Search(numeric_lm.chain_of(arm), np.ascontiguousarray(T), numeric_lm.compiled())
    qd = search.nearest(q.copy(), q_ref, tol=5e-13, max_iter=200)  # the numeric descent from q
    assert pose_error(arm, qm, T) <= SOLUTION_TOL and pose_error(arm, qd, T) <= SOLUTION_TOL
    dn = float(np.linalg.norm(qn - q_ref))
    assert dn <= min(np.linalg.norm(qm - q_ref), np.linalg.norm(qd - q_ref)) + 1e-9


#: found by the 400-example family with 9-decimal URDFs drawn too and nearest compared with the
#: numeric IK's descent toward q_ref from q (numeric_lm, 5e-13): θ4 = ±1e-6, most joints on
#: their limits. nearest was farther (a strict xfail until SrsIK._band_search):
#: 9 decimals: than q by 1.1e-5 (4.0567280 vs 4.0567169); 10: than the dense ψ scan by 0.14 (its
#: row, at the other elbow sign, descended along the band: 6.0671714 vs 6.2075837); 12: by
#: 5.5e-9 (4.6908004576 vs 4.6908004521); nominal: by 3.3e-8 (4.9125664683 vs 4.9125664349).
#: Now 4.0567164569, 6.0670455499, 4.6908004091, 4.9125664349 (the band's other starts)
KNOWN_MISSES = {
    "9_than_q": (9, [0.0, 0.0, 0.0, 0.0, 0.25, 0.25, 0.0], 3, -1e-06, [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
    "10_than_scan": (10, [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0], 3, -1e-06, [0.0] * 7),
    "12_than_numeric": (12, [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0], 3, 1e-06, [0.0] * 7),
    "nominal_than_descent": (
        None,
        [0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0],
        3,
        -1e-06,
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ),
}


@pytest.mark.parametrize("name", sorted(KNOWN_MISSES))
def test_known_misses_in_the_elbow_band(rounded, name):
    """nearest(fk(q), q_ref) no farther than q, the ψ scan, solve_numeric and the numeric descent from q."""
    arm, ik = rounded(KNOWN_MISSES[name][0])
    T, q_ref = _case_pose(arm, KNOWN_MISSES[name])
    q = arm.lower + np.array(KNOWN_MISSES[name][1]) * (arm.upper - arm.lower)
    q[3] = KNOWN_MISSES[name][3]
    q[[1, 5]] = [math.copysign(max(abs(x), 0.05), x) for x in q[[1, 5]]]
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    dn = float(np.linalg.norm(qn - q_ref))
    psi = np.linspace(-np.pi, np.pi, 20001)
    Q = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0].reshape(-1, 7)
    Q = Q[np.all((Q >= arm.lower) & (Q <= arm.upper), axis=1)]
    search = numeric_lm.Search(numeric_lm.chain_of(arm), np.ascontiguousarray(T), numeric_lm.compiled())
    starts = [q] + ([Q[np.argmin(np.linalg.norm(Q - q_ref, axis=1))]] if len(Q) else [])  # the scan's best
    peers = [q, solve_numeric(arm, T, q_ref, closed_form=False, tol=1e-12)]
    peers += [search.nearest(x.copy(), q_ref, tol=5e-13, max_iter=200) for x in starts]
    for p in peers:
        if pose_error(arm, p, T) <= SOLUTION_TOL and in_limits(arm, p):
            assert dn <= np.linalg.norm(p - q_ref) + 1e-9


@st.composite
def elbow_band(draw):
    """(digits, q fractions, θ4, q_ref fractions): joints on their limits, θ4 within 1e-9 … 1e-6 of 0.

    q's fractions of each range from {0, ¼, ½, ¾, 1} (θ2 and θ6 then at least 0.05 rad from 0),
    q_ref's on a limit or within 2 % of one.
    """
    digits = draw(st.sampled_from([None, 12, 10, 9]))
    u = draw(st.lists(st.sampled_from([0.0, 1.0, 0.25, 0.5, 0.75]), min_size=7, max_size=7))
    theta4 = draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** -draw(st.floats(6.0, 9.0))
    edge = st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 0.02), st.floats(0.98, 1.0))
    ref = draw(st.lists(edge, min_size=7, max_size=7))
    return digits, u, theta4, ref


def _elbow_split(arm, q, q_ref) -> np.ndarray:
    """Return q with θ3, θ5 re-split nearest q_ref along θ3 + σ θ5 (σ from axes 3 and 5 at q), clipped."""
    J = arm.jacobian(q)[3:]
    sense = float(np.sign(J[:, 2] @ J[:, 4])) or 1.0
    total = q[2] + sense * q[4]
    y = q.copy()
    y[2] = np.clip(0.5 * (q_ref[2] + total - sense * q_ref[4]), arm.lower[2], arm.upper[2])
    y[4] = np.clip(sense * (total - y[2]), arm.lower[4], arm.upper[4])
    return y


@settings(derandomize=True, deadline=None, max_examples=30)
@given(elbow_band())
def test_nearest_is_the_best_in_the_elbow_band(rounded, case):
    """Around KNOWN_MISSES: nearest within 1e-9 of the best of independent solutions (each FK-verified).

    The solutions: q; the best row in the limits of a dense ψ scan (20001, every branch); the
    numeric IK (solve_numeric, closed_form=False, tol 1e-12) from q_ref, q and q re-split along
    the elbow's pair (:func:`_elbow_split`); the numeric descent (numeric_lm, 5e-13) from each.
    Kept where the Pinocchio FK reproduces the pose to SOLUTION_TOL within the limits.
    """
    digits, u, theta4, ref = case
    arm, ik = rounded(digits)
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    q[3] = theta4
    q[[1, 5]] = [math.copysign(max(abs(x), 0.05), x) for x in q[[1, 5]]]
    q_ref = arm.lower + np.array(ref) * (arm.upper - arm.lower)
    T = arm.fk(q)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    psi = np.linspace(-np.pi, np.pi, 20001)
    Q = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0].reshape(-1, 7)
    Q = Q[np.all((Q >= arm.lower) & (Q <= arm.upper), axis=1)]
    starts = [q, _elbow_split(arm, q, q_ref)]
    starts += [Q[np.argmin(np.linalg.norm(Q - q_ref, axis=1))]] if len(Q) else []
    for x in (q_ref, q, starts[1]):
        try:
            starts.append(solve_numeric(arm, T, x, closed_form=False, tol=1e-12))
        except NotConverged:
            pass
    search = numeric_lm.Search(numeric_lm.chain_of(arm), np.ascontiguousarray(T), numeric_lm.compiled())
    peers = starts + [search.nearest(np.array(x, float), q_ref, tol=5e-13, max_iter=200) for x in starts]
    good = [p for p in peers if pose_error(arm, p, T) <= SOLUTION_TOL and in_limits(arm, p)]
    assert good  # q at least
    best = min(float(np.linalg.norm(p - q_ref)) for p in good)
    assert float(np.linalg.norm(qn - q_ref)) <= best + 1e-9, (q.tolist(), q_ref.tolist())


def _case_pose(arm, case):
    """(T, q_ref) of a near_singular case on arm."""
    _, u, joint, offset, ref = case
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    for j in (1, 3, 5):
        q[j] = offset if j == joint else math.copysign(max(abs(q[j]), 0.05), q[j])
    return arm.fk(q), arm.lower + np.array(ref) * (arm.upper - arm.lower)


_FRESH = """
import sys, tempfile, pathlib
sys.path.insert(0, {tests!r})
import numpy as np
import planner as pl
from planner.ik.srs import SrsIK
from test_ik_srs_rounded import ELBOW_BAND_CASE, _case_pose, iiwa_urdf
path = pathlib.Path(tempfile.mkdtemp()) / "iiwa.urdf"
path.write_text(iiwa_urdf(None))
arm = pl.robots.from_urdf(str(path), tip="tool0")
T, q_ref = _case_pose(arm, ELBOW_BAND_CASE)
print(SrsIK(arm).nearest(T, q_ref).tobytes().hex())
"""


def test_nearest_does_not_depend_on_earlier_calls(rounded):
    """The same nearest call in a fresh process, first in this one, and after 40 other calls: bit for bit.

    The other calls: near-singular poses of the family test on the same SrsIK and on SrsIKs
    of other roundings (the compiled search, the polisher and the numeric chain are per arm).
    """
    arm, ik = rounded(None)
    T, q_ref = _case_pose(arm, ELBOW_BAND_CASE)
    first = ik.nearest(T, q_ref)
    rng = np.random.default_rng(5)
    for k in range(40):
        digits = (None, 13, 11, 10)[k % 4]
        other, other_ik = rounded(digits)
        offset = 10.0 ** -rng.uniform(6, 12)
        case = (digits, rng.uniform(size=7), 1 + 2 * (k % 3), offset, rng.uniform(size=7))
        other_ik.nearest(*_case_pose(other, case))
    again = ik.nearest(T, q_ref)
    code = _FRESH.format(tests=str(pathlib.Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    fresh = np.frombuffer(bytes.fromhex(out.stdout.strip()), dtype=np.float64)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, fresh)


#: held-out poses (seed 515151, not in the tests' draws) where nearest's answer lies in the band
#: of solutions: (name, q, q_ref)
BAND_CASES = {
    # θ2 = −5.7e-12 (aligned), θ6 = −π/2 + 1e-9 on test_ik_srs's other SRS arm
    "other_aligned": (
        [1.5014475514629515, -5.680999291990923e-12, 0.2186963496466574, 2.211060465137577,
         -1.9572254496588144, -1.570796325657569, 0.7365383262483656],
        [1.4469728097848265, -1.8496535725994432, -0.8902462775011226, 2.0087184965488785,
         0.7703387739137586, -0.7703490943398168, -1.7723841886620786],
    ),
    # θ4 = 1.4e-7 (stretched), θ6 = −3e-10 on the nominal iiwa
    "iiwa_stretched": (
        [-2.9670597283903604, 1.2416802141684915, 1.0049536569636857, 1.3632304607151087e-07,
         1.244152480364881, -3.029035946422253e-10, 3.0543261909900767],
        [-1.1971370025029957, -1.6401347418090497, -2.4184645522619226, -0.48170213010999285,
         0.6942996768972263, -1.4599792390571873, -0.43144190634051904],
    ),
}  # fmt: skip

_ODD_PAIRS = [(i, k) for i in (0, 2, 4, 6) for k in (0, 2, 4, 6) if i < k]


def split_seeds(arm, rows, q_ref, T, *, passes: int = 3, keep: float = 1e-6) -> np.ndarray:
    """The rows (M, 7) and the rows moved along the odd axes that are aligned, toward q_ref.

    Where two odd axes i, k lie on one line (θ2, θ4 or θ6 at 0 on the iiwa) only θ_i + σ θ_k
    is fixed by the pose: each pass moves every row to the split (θ_i + t, θ_k − σ t), σ = ±1,
    nearest q_ref within the limits, kept where the row still reproduces T to ``keep``
    (Pinocchio FK). Three aligned axes (θ3 + θ5 + θ7 fixed) are reached by repeated passes.
    """
    out, S = [rows], rows.copy()
    for _ in range(passes):
        for i, k in _ODD_PAIRS:
            for sigma in (1.0, -1.0):
                t = 0.5 * ((q_ref[i] - S[:, i]) - sigma * (q_ref[k] - S[:, k]))
                lo_k, hi_k = (S[:, k] - arm.upper[k], S[:, k] - arm.lower[k])
                if sigma < 0:
                    lo_k, hi_k = arm.lower[k] - S[:, k], arm.upper[k] - S[:, k]
                lo = np.maximum(arm.lower[i] - S[:, i], lo_k)
                t = np.clip(t, lo, np.maximum(lo, np.minimum(arm.upper[i] - S[:, i], hi_k)))
                M = S.copy()
                M[:, i] += t
                M[:, k] -= sigma * t
                F = arm.fk_batch(M)
                e = np.maximum(
                    np.linalg.norm(F[:, :3, 3] - T[:3, 3], axis=1),
                    np.abs(F[:, :3, :3] - T[:3, :3]).max(axis=(1, 2)),
                )
                S[e <= keep] = M[e <= keep]
        out.append(S.copy())
    return np.concatenate(out)


def gauss_newton(arm, T, q, *, iters: int = 30) -> np.ndarray:
    """Return q moved onto T by minimum-norm Gauss–Newton steps (pinv of the Pinocchio Jacobian).

    e = (p* − p, log₃(R* Rᵀ)), δ = J⁺ e (rcond 1e-12), each step clipped into the limits: at a
    singular q the step does not move along the null directions, so q lands on the solutions
    next to the seed (solve_numeric's damped search was seen to land 1.1 rad farther).
    """
    q = np.clip(q, arm.lower, arm.upper)
    for _ in range(iters):
        if pose_error(arm, q, T) <= 1e-14:
            break
        F = arm.fk(q)
        e = np.concatenate([T[:3, 3] - F[:3, 3], pin.log3(T[:3, :3] @ F[:3, :3].T)])
        q = np.clip(q + np.linalg.pinv(arm.jacobian(q), rcond=1e-12) @ e, arm.lower, arm.upper)
    return q


def band_truth(arm, ik, T, q_ref, *, samples: int = 2001, polished: int = 30) -> tuple[float, float]:
    """(exact, band): two independent estimates of the distance of the solutions of T nearest q_ref.

    ``exact``: the ideal closed form's rows on ``samples`` arm angles over every branch, with
    their aligned splits (:func:`split_seeds`), the ``polished`` nearest q_ref moved onto T by
    :func:`gauss_newton` to 1e-13 (Pinocchio FK): the nearest of them. ``band``: from each of
    those, the numeric IK's descent toward q_ref along the solutions (planner.ik.numeric_lm,
    ‖e‖ ≤ 5e-13, as solve_numeric(tol=1e-12)), kept when a solution (1e-12, in the limits).
    """
    psi = np.linspace(-np.pi, np.pi, samples)
    Q = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0].reshape(-1, 7)
    S = split_seeds(arm, Q[np.isfinite(Q).all(axis=1)], q_ref, T)
    S = S[np.all((S >= arm.lower) & (S <= arm.upper), axis=1)]
    search = numeric_lm.Search(numeric_lm.chain_of(arm), np.ascontiguousarray(T), numeric_lm.compiled())
    exact, band = math.inf, math.inf
    for j in np.argsort(np.linalg.norm(S - q_ref, axis=1))[:polished]:
        p = gauss_newton(arm, T, S[j])
        if not pose_error(arm, p, T) <= 1e-13:
            continue
        exact = min(exact, float(np.linalg.norm(p - q_ref)))
        b = search.nearest(p, q_ref, tol=5e-13, max_iter=200)
        if pose_error(arm, b, T) <= SOLUTION_TOL and in_limits(arm, b):
            band = min(band, float(np.linalg.norm(b - q_ref)))
    return exact, band


@pytest.mark.parametrize("name", sorted(BAND_CASES))
def test_nearest_in_the_band_of_solutions(rounded, name):
    """The answer of nearest is a solution, nearer q_ref than the scan's, no farther than the band's.

    The truth, :func:`band_truth`: a dense scan of the exact solutions (ψ on every branch, the
    aligned splits, each polished on the arm's FK) and the numeric descents along the band
    from them. nearest is a solution (SOLUTION_TOL by Pinocchio FK, in the limits), nearer q_ref
    than every solution of the scan (the band reaches nearer than the exact set: here by
    ~1e-3 and ~7e-3 rad), and no farther than the nearest of the descents + 1e-9 rad (the
    answers of the closed form's exact set, 2.3117 and 2.3922, were 7.6e-4 and 1.1e-3 farther;
    the band's wrist shifts and first-order step without the descent, 2.31141 on
    other_aligned, 4.7e-4 farther).
    """
    q, q_ref = BAND_CASES[name]
    if name.startswith("other"):
        arm = other_srs()
        ik = SrsIK(arm)
    else:
        arm, ik = rounded(None)
    q, q_ref = np.array(q), np.array(q_ref)
    T = arm.fk(q)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    exact, band = band_truth(arm, ik, T, q_ref)
    dn = float(np.linalg.norm(qn - q_ref))
    assert math.isfinite(band) and dn < exact
    assert dn <= band + 1e-9


def test_known_miss_answer_not_a_solution(rounded):
    """Found by the 400-example run: nominal URDF, θ2 = −1e-6, θ1, θ3, θ4, θ6, θ7 on their lower limits.

    A strict xfail before: nearest answered 4.0604676 from q_ref, reproducing the pose to 3.7e-11
    only (its check is 1e-9): Newton within the limits stalls there (the branch's exact solution
    lies 5e-11 rad beyond the θ6 limit), and SrsIK kept the answer (28 of 400 near-singular
    draws so, up to 2.3e-10). Now such an answer is not returned (SrsIK._exact): the answer
    is a solution (4.0604696 away), no farther than solve_numeric's (tol 1e-12).
    """
    arm, ik = rounded(None)
    q = arm.lower + np.array([0.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0]) * (arm.upper - arm.lower)
    q[1] = -1e-6
    q[3] = math.copysign(max(abs(q[3]), 0.05), q[3])
    q[5] = math.copysign(max(abs(q[5]), 0.05), q[5])
    T = arm.fk(q)
    q_ref = arm.lower + np.array([0.0, 0.0, 0.5, 1.0, 0.0, 1.0, 0.0]) * (arm.upper - arm.lower)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    qm = solve_numeric(arm, T, q_ref, closed_form=False, tol=1e-12)
    assert pose_error(arm, qm, T) <= SOLUTION_TOL
    dn = float(np.linalg.norm(qn - q_ref))
    assert dn <= float(np.linalg.norm(qm - q_ref)) + 1e-9


def _agrees_near_singular(rounded, case):
    """Within 1e-12 … 1e-6 of q2, q4 or q6 = 0 on rounded URDFs: no Unreachable, the global nearest.

    The pose comes from a configuration (a known solution): intervals are not empty; nearest
    is a solution (SOLUTION_TOL by Pinocchio FK, within the limits), is no farther from q_ref than
    that solution, than the best solution of a dense ψ scan of all branches, or than the numeric IK's
    answer from q_ref (tol 1e-12: a solution by the definition, so no allowance for its pose
    error); from the solution itself it returns that solution; solve_numeric hands the pose
    to the closed form.
    """
    digits, u, joint, offset, ref = case
    arm, ik = rounded(digits)
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    for j in (1, 3, 5):  # the other two at least 0.05 rad from singular (several at once: see below)
        q[j] = offset if j == joint else math.copysign(max(abs(q[j]), 0.05), q[j])
    T = arm.fk(q)
    q_ref = arm.lower + np.array(ref) * (arm.upper - arm.lower)
    assert ik.intervals(T), "a pose reached by an in-limit configuration has feasible arm angles"
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    dn = float(np.linalg.norm(qn - q_ref))
    assert dn <= np.linalg.norm(q - q_ref) + 1e-9
    # the dense scan: every branch on 20001 arm angles, each row checked by the arm's FK
    psi = np.linspace(-np.pi, np.pi, 20001)
    Q = ik.form.angles(ik.form.setup(T[None]), psi[None], lower=ik.lower, upper=ik.upper)[0].reshape(-1, 7)
    Q = Q[np.all((Q >= arm.lower) & (Q <= arm.upper), axis=1)]
    d = np.linalg.norm(Q - q_ref, axis=1)
    best = Q[np.argsort(d)[:20]]
    F = arm.fk_batch(best)
    good = (np.linalg.norm(F[:, :3, 3] - T[:3, 3], axis=1) <= SOLUTION_TOL) & (
        np.abs(F[:, :3, :3] - T[:3, :3]).max(axis=(1, 2)) <= SOLUTION_TOL
    )
    if good.any():
        assert dn <= np.linalg.norm(best[good] - q_ref, axis=1).min() + 1e-9
    try:
        qm = solve_numeric(arm, T, q_ref, closed_form=False, tol=1e-12)
    except NotConverged:  # no numeric answer to compare with (its own answer check never refuses)
        pass
    else:
        assert pose_error(arm, qm, T) <= SOLUTION_TOL
        assert dn <= np.linalg.norm(qm - q_ref) + 1e-9
    assert np.linalg.norm(ik.nearest(T, q) - q) <= 1e-8
    np.testing.assert_array_equal(solve_numeric(arm, T, q_ref), qn)


def near_stretched_check(rounded, digits, poses: int) -> None:
    """The issue's case: |q4| ≤ 1e-6 on pybullet's rounding (was Unreachable on up to 48 of 200).

    ``poses`` random poses of one seeded sequence (the first ``poses`` of it): nearest,
    intervals, solve_all and solve_numeric each answer, verified.
    """
    arm, ik = rounded(digits)
    rng = np.random.default_rng(18)
    for _ in range(poses):
        q = rng.uniform(arm.lower, arm.upper)
        q[3] = rng.uniform(-1e-6, 1e-6)
        T = arm.fk(q)
        q_ref = rng.uniform(arm.lower, arm.upper)
        qn = ik.nearest(T, q_ref)
        assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
        assert ik.intervals(T)
        assert len(ik.solve_all(T, per_interval=2))
        np.testing.assert_array_equal(solve_numeric(arm, T, q_ref), qn)  # lost 35 of 200 to Unreachable


@pytest.mark.parametrize("digits", [11, None])
def test_near_stretched_poses_are_never_unreachable(rounded, digits):
    """20 poses of the sequence (~0.5 s each inside the elbow's band, where nearest searches it)."""
    near_stretched_check(rounded, digits, 20)


@pytest.mark.slow
@pytest.mark.parametrize("digits", [11, None])
def test_near_stretched_poses_are_never_unreachable_100(rounded, digits):
    near_stretched_check(rounded, digits, 100)


def stretched_pose(arm, ik, excess: float) -> np.ndarray:
    """A pose whose wrist centre is ``excess`` [m] beyond the stretched elbow's reach (or within it, < 0)."""
    q = np.array([0.3, 0.7, -0.4, 0.0, 0.5, -0.6, 0.2])
    T = arm.fk(q)
    S = ik.params.shoulder
    G = T @ ik.form.Minv
    W = G[:3, :3] @ ik.params.wrist + G[:3, 3]
    u = (W - S) / np.linalg.norm(W - S)
    T = T.copy()
    T[:3, 3] += (ik._reach[1] + excess - np.linalg.norm(W - S)) * u
    return T


@pytest.mark.parametrize("digits", [11, None])
def test_unreachable_means_proved(rounded, digits):
    """Beyond the reach margin: Unreachable, and the numeric IK finds nothing either; inside it: an answer.

    The margin ε (SrsParams.reach_margin) bounds how far |W − S| of a reachable pose can leave
    the elbow's range; a wrist centre 10 ε + 1 nm beyond is refused with a message that says so,
    and solve_numeric without the closed form (tolerance 0.1 nm) finds no solution there either
    (its own proof or NotConverged); ε/2 beyond, exactly at the reach or just within it gives a
    verified answer or SolverError, never Unreachable.
    """
    arm, ik = rounded(digits)
    eps = ik.params.reach_margin
    far = stretched_pose(arm, ik, 10 * eps + 1e-9)
    with pytest.raises(Unreachable, match="proved with the arm's reach margin"):
        ik.nearest(far, np.zeros(7))
    assert ik.intervals(far) == []
    with pytest.raises((Unreachable, SolverError)):
        solve_numeric(arm, far, np.zeros(7), closed_form=False)
    for excess in (0.5 * eps, 0.0, -1e-13):
        T = stretched_pose(arm, ik, excess)
        try:
            qn = ik.nearest(T, np.zeros(7))
        except SolverError:
            continue
        assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)


class _Refusing:
    """A stand-in closed form whose nearest raises Unreachable (with or without a proof)."""

    def __init__(self, proved: bool):
        self.proved = proved

    def nearest(self, T, q_ref):
        err = Unreachable("stand-in: no solution")
        if self.proved:
            err.proved = True
        raise err


@pytest.mark.parametrize("proved", [False, True])
def test_solve_numeric_passes_on_only_a_proved_unreachable(rounded, monkeypatch, proved):
    """A closed form's Unreachable without a proof is checked by the numeric search; a proved one stands."""
    analytic_module = importlib.import_module("planner.ik.analytic")  # (planner.ik.analytic: the function)
    arm, _ = rounded(11)
    monkeypatch.setattr(analytic_module, "closed_form_of", lambda arm: _Refusing(proved))
    q = np.array([0.3, -0.5, 0.4, 1e-7, 0.2, 0.6, -0.1])
    T = arm.fk(q)
    if proved:
        with pytest.raises(Unreachable, match="stand-in"):
            solve_numeric(arm, T, q + 0.1)
        return
    qn = solve_numeric(arm, T, q + 0.1)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    far = T.copy()
    far[:3, 3] *= 3.0  # out of reach: the search finds nothing, and the closed form's verdict stands
    with pytest.raises(Unreachable):
        solve_numeric(arm, far, q)


@st.composite
def stretched_and_aligned(draw):
    """(digits, q fractions, q2, q4, q6, q_ref fractions): θ2, θ6 at or within 1e-7 of 0, θ4 within 1e-6.

    The four odd axes then lie on one line to 1e-6: the pose fixes only θ1 + θ3 + θ5 + θ7.
    """
    digits = draw(st.sampled_from([None, 13, 11]))
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))

    def small(lo: float, hi: float) -> float:
        if draw(st.booleans()):
            return 0.0
        return draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** -draw(st.floats(lo, hi))

    ref = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    return digits, u, small(7.0, 12.0), small(6.0, 12.0) or 1e-7, small(7.0, 12.0), ref


@settings(derandomize=True, deadline=None, max_examples=8)
@given(stretched_and_aligned())
def test_stretched_and_aligned_poses_get_a_verified_nearest(rounded, case):
    """θ2, θ6 = 0 (or within 1e-7) with the elbow stretched to 1e-6: a verified answer, never SolverError.

    Such a pose raised SolverError ("the closed-form answer fails its check") for most q_ref:
    every ψ candidate missed it by 1e-9 … 1e-7. The answer reproduces the pose, is within the
    limits and is no farther from q_ref than the configuration the pose came from (a known
    solution), up to how far the answer's own pose error lets it move (:func:`slack`).
    """
    digits, u, q2, q4, q6, ref = case
    arm, ik = rounded(digits)
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    q[[1, 3, 5]] = q2, q4, q6
    T = arm.fk(q)
    q_ref = arm.lower + np.array(ref) * (arm.upper - arm.lower)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(q - q_ref) + slack(arm, qn, T) + 1e-9


def test_stretched_and_aligned_nearest_is_global_known_miss(rounded):
    """A held-out pose (θ2 = θ6 = 0, θ4 = 1.7e-7) where nearest returned a solution 2.62 from q_ref.

    The pose came from a configuration 2.34 from q_ref. The pose fixes θ4 only to ~2 % there
    (1 − |K/ρ4| = 1.5e-14 to a few ulp): at the closed form's θ4 no ψ aligns both triples, at q's
    θ4 (within that band) both are aligned at once and the two pairs θ1 + θ3, θ5 + θ7 are free.
    The truth, written here: the nearest members of both pair families, with q's other joints.
    """
    arm, ik = rounded(None)
    q = np.array(
        [
            -2.0038446611421388,
            0.0,
            -2.4295024219886185,
            1.7421783338739196e-07,
            1.1007849308476176,
            0.0,
            1.255623597085611,
        ]
    )
    q_ref = np.array(
        [
            -2.7285962768981573,
            -0.6524865461075231,
            -2.6249671648395307,
            1.06516214759147,
            0.9712175682847581,
            1.4920758116162736,
            2.315851473658366,
        ]
    )
    T = arm.fk(q)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(q - q_ref) + slack(arm, qn, T) + 1e-9
    member = q.copy()
    for i, k in ((0, 2), (4, 6)):  # each pair: x + y = q_i + q_k nearest (r_i, r_k), x = (r_i + s − r_k)/2
        s = q[i] + q[k]
        member[i] = 0.5 * (q_ref[i] + s - q_ref[k])
        member[k] = s - member[i]
    assert in_limits(arm, member) and pose_error(arm, member, T) <= 1e-14  # a solution: both pairs aligned
    assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(member - q_ref) + slack(arm, qn, T) + 1e-9


# found by cor6's NearIK family runs: the elbow stretched to 1e-8 with only the wrist triple
# aligned (θ6 = 0, θ2 ≠ 0; axes 3, 5, 7 on one line), θ1 and θ5 on their upper limits (9
# decimals) or θ7 on it (10): nearest answered 3.53 and 0.537 from q_ref where q is 0.525 and
# 0.521. The corner search (srs/corner.py) now takes the free wrist pair's member where ε' is
# only the misfit (7e-10, 2.5e-11 > FREE_EPS) and scans θ4 across the stretched band (θ1 on its
# limit: the near solutions exist only at θ4 ≠ the closed form's).
STRETCHED_WRIST_ALIGNED = {
    "9_decimals": (
        9,
        [2.967059728, 0.40159038534606983, -0.8302135941005466, 1e-08, 2.967059728, 0.0, -2.5018942978851637],
        [2.7496482557885553, 0.34939315165727564, -0.5915194716866199, 0.00939860617174672,
         2.6880610781438254, -0.12239302841798969, -2.776910526981931],
    ),
    "10_decimals": (
        10,
        [2.3023503459510652, -1.0011432920499619, -2.212518044174822, -1e-08, -0.08903088691499939, -0.0,
         3.054326191],
        [2.0493865765160395, -1.210361807148601, -2.332527784705043, 0.26438798491778726,
         -0.3505890995454902, 0.09046112237076129, 2.997327108330926],
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(STRETCHED_WRIST_ALIGNED))
def test_stretched_wrist_aligned(rounded, name):
    """nearest(fk(q), q_ref) is no farther from q_ref than q (q clipped into the rounded limits)."""
    digits, q, q_ref = STRETCHED_WRIST_ALIGNED[name]
    assert_no_farther_than_q(*rounded(digits), q, q_ref)


def assert_no_farther_than_q(arm, ik, q, q_ref) -> None:
    """nearest(fk(q), q_ref) reproduces the pose within the limits, no farther from q_ref than q.

    q is clipped into the arm's limits first (a rounded URDF's limits are rounded too); the
    allowance is :func:`slack` (how far the answer's own pose error lets it move) + 1e-9.
    """
    q = np.clip(np.array(q), arm.lower, arm.upper)
    q_ref = np.array(q_ref)
    T = arm.fk(q)
    qn = ik.nearest(T, q_ref)
    assert pose_error(arm, qn, T) <= SOLUTION_TOL and in_limits(arm, qn)
    assert np.linalg.norm(qn - q_ref) <= np.linalg.norm(q - q_ref) + slack(arm, qn, T) + 1e-9


@settings(derandomize=True, deadline=None, max_examples=30)
@given(near_singular())
def test_intervals_near_singular_are_marked_approximate(rounded, case):
    """intervals(T) carries ``approximate`` near a singular pose and on a rounded arm.

    Near singular (the case's joint within 1e-12 … 1e-6 of it) and on every rounded arm
    (SRS only to a misfit): ``approximate`` True, whichever branch.
    """
    digits, u, joint, offset, _ = case
    arm, ik = rounded(digits)
    q = arm.lower + np.array(u) * (arm.upper - arm.lower)
    for j in (1, 3, 5):
        q[j] = offset if j == joint else math.copysign(max(abs(q[j]), 0.05), q[j])
    T = arm.fk(q)
    assert ik.intervals(T).approximate
    assert ik.intervals(T, branch=ik.arm_angle(q)[1]).approximate


def test_intervals_away_from_singular_are_a_plain_list(rounded):
    """Nominal URDF, a pose whose self-motion stays ≥ 0.3 rad from aligned axes and the stretched elbow.

    Its intervals are proved (a plain list, no ``approximate``) and hold q's arm angle.
    """
    arm, ik = rounded(None)
    q = np.array([0.3, 0.8, -0.4, 1.2, 0.5, -0.9, 0.2])
    psi, b = ik.arm_angle(q)
    ivs = ik.intervals(arm.fk(q), branch=b)
    assert type(ivs) is list and any(lo <= psi <= hi for lo, hi in ivs)


def test_heldout_arm_angle_outside_its_intervals_is_marked(rounded):
    """A held-out pose, θ4 = 4.9e-12 and θ6 = 5.4e-11 (stretched and aligned): q's ψ outside its intervals.

    The branch's intervals end 0.25 rad before q's ψ = 0.5464: they are marked approximate.
    """
    arm, ik = rounded(None)
    q = np.array([2.687782704549134, -0.6806757283243141, 0.5463856660585091, 4.857113489108689e-12,
                  -2.693373455914155, 5.4276461784801434e-11, 2.565250639822481])  # fmt: skip
    T = arm.fk(q)
    psi, b = ik.arm_angle(q)
    ivs = ik.intervals(T, branch=b)
    assert not any(lo - 1e-9 <= psi <= hi + 1e-9 for lo, hi in ivs)
    assert ivs.approximate and "singular" in ivs.source
