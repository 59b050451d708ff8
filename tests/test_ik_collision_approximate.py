"""``intervals(T, collision=…)`` is marked approximate exactly where the limits-only intervals are.

The free intervals are computed inside the limits-only intervals of the closed form
(:mod:`planner.ik.collision_free`). Where those are not proved (an
:class:`~planner.ik.near.ApproximateIntervals`: the SRS closed form next to aligned axes or the
stretched elbow, the Panda's at the elbow's continuum), the free ones are not either. Before
(main at 4eb5cbe) they came back as a plain list, which reads as proved.

Truths here: the limits-only marking of the same solver and pose (``ik.intervals(T)``), and, in a
scene whose one object is 2 m from every link (nothing collides), each free interval lies inside
the limits-only ones.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from conftest import robot_urdf
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner.collision import CollisionModel, Scene, SceneObject, Shape
from planner.ik.panda import PandaIK


def _far_scene() -> Scene:
    pose = np.eye(4)
    pose[:3, 3] = [2.0, 2.0, 2.0]
    return Scene([SceneObject("ball", (Shape.sphere(0.05, pose=pose),))])


@functools.cache
def _iiwa():
    arm = pl.robots.iiwa7()
    return pl.ik.SrsIK(arm), CollisionModel(arm, _far_scene())


@pytest.fixture(scope="module")
def panda_q4_zero(tmp_path_factory):
    """example-robot-data's Panda with q4's upper limit 0 (pybullet's), its meshes found by path."""
    urdf = Path(robot_urdf("panda_description/urdf/panda.urdf"))
    robots = urdf.parents[2]
    text = urdf.read_text().replace("package://example-robot-data/robots/", f"{robots}/")
    old = 'lower="-3.0718" upper="-0.0698"'
    assert text.count(old) == 1
    path = tmp_path_factory.mktemp("panda_q4_zero") / "panda.urdf"
    path.write_text(text.replace(old, 'lower="-3.0718" upper="0.0"'))
    arm = pl.robots.from_urdf(str(path), tip="panda_link8")
    return PandaIK(arm), CollisionModel(arm, _far_scene())


def _inside(ivs, outer, slack: float = 1e-9) -> bool:
    return all(any(a - slack <= lo and hi <= b + slack for a, b in outer) for lo, hi in ivs)


def check_marking(ik, cm, T, *, branch=None) -> bool:
    """Assert the free intervals' marking is the limits-only one's; return whether approximate."""
    limits = ik.intervals(T, branch=branch)
    free = ik.intervals(T, branch=branch, collision=cm)
    approximate = bool(getattr(limits, "approximate", False))
    assert bool(getattr(free, "approximate", False)) == approximate
    if approximate:
        assert "not proved" in free.source and limits.source in free.source
    else:
        assert type(free) is list
    assert _inside(free, limits)
    return approximate


def test_srs_next_to_aligned_axes_is_marked_and_a_regular_pose_is_not():
    ik, cm = _iiwa()
    q = np.array([0.3, 0.8, -0.4, 1.2, 0.5, -0.9, 0.2])
    assert not check_marking(ik, cm, ik.arm.fk(q))
    q[5] = 1e-7  # θ6: the wrist's axes 5 and 7 aligned to 1e-7 rad
    assert check_marking(ik, cm, ik.arm.fk(q))
    assert check_marking(ik, cm, ik.arm.fk(q), branch=ik.arm_angle(q)[1])


@pytest.mark.parametrize("q4", [0.0, -1.0])
def test_panda_at_the_elbow_continuum_is_marked(panda_q4_zero, q4):
    ik, cm = panda_q4_zero
    q = ik.lower + 0.5 * (ik.upper - ik.lower)
    q[3] = q4
    assert check_marking(ik, cm, ik.arm.fk(q)) == (q4 == 0.0)


@pytest.mark.slow
@settings(deadline=None, max_examples=8, derandomize=True)
@given(
    u=st.lists(st.floats(0.05, 0.95), min_size=7, max_size=7),
    joint=st.sampled_from([1, 3, 5]),
    offset=st.sampled_from([0.0, 1e-12, -1e-9, 1e-6, 0.3]),
)
def test_srs_marking_across_singular_families(u, joint, offset):
    """θ2, θ4 or θ6 at or within 1e-12 … 1e-6 of its singular value 0, or 0.3 away (the others ≥ 0.05)."""
    ik, cm = _iiwa()
    q = ik.arm.lower + np.array(u) * (ik.arm.upper - ik.arm.lower)
    for j in (1, 3, 5):
        q[j] = offset if j == joint else np.copysign(max(abs(q[j]), 0.05), q[j])
    check_marking(ik, cm, ik.arm.fk(q))
