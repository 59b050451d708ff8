"""SrsIK.nearest where three or four odd axes lie on one line, with joints of the line on limits.

At θ2 aligned and θ4 at the elbow angle that turns axis 5 onto axis 3's line (the stretched
elbow of the iiwa; θ4 = 0 on test_ik_srs's other SRS arm, 0.2 rad from its stretched elbow),
axes 1, 3, 5 share a line; likewise 3, 5, 7 with θ6 aligned, and all four. The pose then
fixes only Σ σ_j θ_j over the line's joints: a plane of solutions. The truths, written here:
q itself (the line's fixed joints at θ* or 1e-12 … 1e-6 off it) and, on the family, the plane
sampled densely in the test (a grid over all but one of the line's
angles, the last from the sum, every 2π shift, the other joints q's), each sample checked
by forward kinematics: nearest is no farther from q_ref than any of them.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_ik_srs import other_srs
from test_ik_srs_rounded import assert_no_farther_than_q, in_limits, pose_error, slack

import planner as pl
from planner.ik.srs import SrsIK

_ARMS: dict = {}


def _arm(name):
    if name not in _ARMS:
        arm = pl.robots.iiwa14() if name == "iiwa" else other_srs()
        _ARMS[name] = (arm, SrsIK(arm))
    return _ARMS[name]


def _gap(arm, q, joints) -> float:
    """The largest distance (rad, m) of the axis lines of ``joints`` at q from the first one's."""
    T = np.eye(4)
    lines = []
    for joint, angle in zip(arm.joints, q, strict=True):
        T = T @ joint.placement
        axis = T[:3, :3] @ (np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis))
        lines.append((axis, T[:3, 3].copy()))
        c, s = math.cos(angle), math.sin(angle)
        a = np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        turn = np.eye(4)
        turn[:3, :3] = np.eye(3) + s * K + (1 - c) * K @ K
        T = T @ turn
    u, p = lines[joints[0]]
    return max(
        max(
            float(np.linalg.norm(np.cross(lines[j][0], u))),
            float(np.linalg.norm(np.cross(lines[j][1] - p, u))),
        )
        for j in joints
    )


# θ* (θ2, θ4, θ6) putting the line's axes on one line: θ2 aligned (axes 1, 3: z, ·, z on both
# arms), θ6 aligned (the iiwa's z, y, z at 0; other_srs's z, y, x at −π/2: R_y(−π/2) x = z) and θ4
# = 0 (axis 5 turned onto axis 3: the iiwa's stretched elbow; other_srs's elbow offsets ±0.03 m
# cancel there, its stretched elbow is at −0.20); checked by test_line_configurations
_STARS = {
    ("other", (0, 2, 4)): (0.0, 0.0, 0.5),
    ("other", (2, 4, 6)): (0.5, 0.0, -math.pi / 2),
    ("iiwa", (0, 2, 4)): (0.0, 0.0, 0.5),
    ("iiwa", (2, 4, 6)): (0.5, 0.0, 0.0),
}


def _star(name, joints) -> np.ndarray:
    q = np.zeros(7)
    q[[1, 3, 5]] = _STARS[(name, joints)]
    return q


def _plane_best(arm, q, q_ref, joints, n=61):
    """The sample nearest q_ref of the plane Σ σ_j θ_j = s of q (σ from the line's axis senses).

    A grid of n points per angle over all but the last of ``joints``, the last from the sum
    (every 2π shift inside its limits), the other joints q's; returns (distance, sample).
    """
    T = np.eye(4)
    axes = []
    for joint, angle in zip(arm.joints, q, strict=True):
        T = T @ joint.placement
        axes.append(T[:3, :3] @ (np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis)))
        a = np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis)
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        turn = np.eye(4)
        turn[:3, :3] = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
        T = T @ turn
    sig = np.sign([axes[j] @ axes[joints[0]] for j in joints])
    s = float(sig @ q[list(joints)])
    lo, hi = arm.lower, arm.upper
    grids = np.meshgrid(*[np.linspace(lo[j], hi[j], n) for j in joints[:-1]], indexing="ij")
    G = np.stack([g.ravel() for g in grids], 1)
    last = joints[-1]
    best = (math.inf, None)
    for m in range(-3, 4):
        x = sig[-1] * (s + 2 * math.pi * m - G @ sig[:-1])
        ok = (x >= lo[last]) & (x <= hi[last])
        if not ok.any():
            continue
        Q = np.tile(q, (int(ok.sum()), 1))
        Q[:, list(joints[:-1])] = G[ok]
        Q[:, last] = x[ok]
        d = np.linalg.norm(Q - q_ref, axis=1)
        k = int(np.argmin(d))
        if d[k] < best[0]:
            best = (float(d[k]), Q[k])
    return best


_SMALL = st.tuples(st.sampled_from([-1.0, 1.0]), st.floats(6.0, 12.0)).map(lambda t: t[0] * 10.0 ** -t[1])


@st.composite
def line_cases(draw):
    """(arm, line joints, q fractions, joints of the line on limits and sides, q_ref rule, ref, offsets).

    ``offsets`` (2,): the fixed joints' (aligned middle angle, θ4) distances from θ*, each 0 or
    ±[1e-12, 1e-6]: the pose near the family, where its solutions are a curve close to the plane.
    """
    name = draw(st.sampled_from(["other", "iiwa"]))
    joints = draw(st.sampled_from([(0, 2, 4), (2, 4, 6)]))
    u = draw(st.lists(st.floats(0.01, 0.99), min_size=7, max_size=7))
    on = draw(st.lists(st.sampled_from(list(joints)), max_size=2, unique=True))
    sides = draw(st.lists(st.booleans(), min_size=2, max_size=2))
    rule = draw(st.sampled_from(["uniform", "near", "limits"]))
    ref = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    offsets = draw(st.lists(st.one_of(st.just(0.0), _SMALL), min_size=2, max_size=2))
    return name, joints, u, list(zip(on, sides, strict=False)), rule, ref, offsets


def _check(case):
    name, joints, u, limits, rule, ref, offsets = case
    arm, ik = _arm(name)
    lower, upper = arm.lower, arm.upper
    star = _star(name, joints)
    q = lower + np.array(u) * (upper - lower)
    fixed = [1, 3] if joints[0] == 0 else [3, 5]
    q[fixed] = star[fixed] + (np.array(offsets) if fixed[0] == 1 else np.array(offsets[::-1]))
    for j, high in limits:
        q[j] = upper[j] if high else lower[j]
    r = lower + np.array(ref) * (upper - lower)
    if rule == "near":
        r = np.clip(q + 0.6 * (np.array(ref) - 0.5), lower, upper)
    elif rule == "limits":
        r = np.where(np.array(ref) < 0.5, lower, upper)
    T = arm.fk(q)
    qn = ik.nearest(T, r)
    assert pose_error(arm, qn, T) <= 1e-9 and in_limits(arm, qn)
    dn = float(np.linalg.norm(qn - r))
    allow = slack(arm, qn, T) + 1e-9
    assert dn <= np.linalg.norm(q - r) + allow
    if offsets == [0.0, 0.0]:  # on the family: the plane is made of solutions
        d_plane, sample = _plane_best(arm, q, r, joints)
        assert pose_error(arm, sample, T) <= 1e-9
        assert dn <= d_plane + allow


def test_line_configurations():
    """The θ* of the test put the line's axes on one line (from the arm's own placements), not near θ4 = 0."""
    for name, joints in _STARS:
        arm, _ = _arm(name)
        star = _star(name, joints)
        assert _gap(arm, star, joints) <= 1e-12
        off = star.copy()
        off[3] = 1e-3
        assert _gap(arm, off, joints) >= 1e-4
    _, ik = _arm("other")
    assert abs(math.remainder(ik.form._delta4 + math.pi, 2 * math.pi)) > 0.19  # stretched elsewhere


@settings(derandomize=True, deadline=None, max_examples=8)
@given(line_cases())
def test_nearest_on_line_families(case):
    """Three odd axes on one line, 0–2 of them on limits: nearest ≤ q and ≤ every plane sample."""
    _check(case)


@pytest.mark.slow
@settings(derandomize=True, deadline=None, max_examples=200)
@given(line_cases())
def test_nearest_on_line_families_slow(case):
    """The same family, 200 draws."""
    _check(case)


def test_pair_family_off_the_line():
    """θ2 exactly aligned, θ4 = −1e-8 off other_srs's line θ4* = 0: the pose is in the θ1 + θ3 family.

    Found by test_nearest_on_line_families: the closed form's rows there carry θ2 ~1e-8 of
    rounding and reproduce the pose to 2.7e-9 only; nearest answered 0.913 from q_ref with
    q at 0.794. The line's seeds with θ2 held at 0 finish onto the family through q.
    """
    arm, ik = _arm("other")
    q = np.array([0.875, 0.0, 0.3, -1e-8, -0.3, 0.1, -0.25])
    q_ref = np.array([0.575, -0.3, 0.0, -0.3, 0.0, -0.2, -0.55])
    assert_no_farther_than_q(arm, ik, q, q_ref)
