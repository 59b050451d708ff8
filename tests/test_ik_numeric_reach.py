"""solve_numeric proves a target beyond the arm's reach ball Unreachable (not NotConverged).

Arms without a closed form (example-robot-data's xArm 7 and Kinova Jaco 2 (6 joints), whose shoulders and
elbows are offset) had targets 1–5 % beyond their reach answered with NotConverged ("not proved
unreachable"): the only proofs were the sum of the link lengths (0.82 m on the xArm against a
reach of 0.772 m) and a branch and bound that does not close there. Independent truths: the
ball's soundness over dense random in-limit configurations (forward kinematics), and the
target's distance from the ball's centre.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import robot_urdf
from hypothesis import given, settings
from hypothesis import strategies as st

import planner as pl
from planner.errors import Unreachable
from planner.ik import solve_numeric
from planner.kinematics.reach import reach_bound

ARMS = {
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef"),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
}
_LOADED: dict = {}


def _arm(name: str):
    if name not in _LOADED:
        path, tip = ARMS[name]
        _LOADED[name] = pl.robots.from_urdf(robot_urdf(path), tip=tip)
    return _LOADED[name]


@pytest.mark.parametrize("name", sorted(ARMS))
def test_the_ball_holds_every_sampled_hand_position(name):
    """20,000 in-limit configurations: every hand within the radius, and the radius near the reach."""
    arm = _arm(name)
    bound = reach_bound(arm)
    Q = np.random.default_rng(7).uniform(arm.lower, arm.upper, (20_000, arm.n))
    distances = np.linalg.norm(arm.fk_batch(Q)[:, :3, 3] - bound.centre, axis=1)
    assert distances.max() <= bound.radius
    # tight: within 0.1 mm of a reached hand position (the Kinova's branch and bound spends its
    # budget 1.4e-5 m short of closing), far inside the sum of the link lengths
    assert bound.reached <= bound.radius <= bound.reached + bound.slack + 1e-4


@settings(derandomize=True, deadline=None, max_examples=12)
@given(
    name=st.sampled_from(sorted(ARMS)),
    direction=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
        lambda v: np.linalg.norm(v) > 0.1
    ),
    beyond=st.floats(1e-6, 0.08),
    pose=st.booleans(),
)
def test_a_target_beyond_the_reach_is_proved_unreachable(name, direction, beyond, pose):
    """A target (position or pose) ``beyond`` × radius past the ball: Unreachable, naming the proof."""
    arm = _arm(name)
    bound = reach_bound(arm)
    u = np.array(direction) / np.linalg.norm(direction)
    p = bound.centre + (1.0 + beyond) * bound.radius * u
    target = p
    if pose:
        target = np.eye(4)
        target[:3, 3] = p
    with pytest.raises(Unreachable, match=r"out of reach of .*(shoulder|first joint)"):
        solve_numeric(arm, target, np.zeros(arm.n), restarts=4)


@pytest.mark.parametrize("name", sorted(ARMS))
def test_a_target_within_the_reach_is_still_solved(name):
    """The hand positions of random in-limit configurations (reachable: a witness) are solved."""
    arm = _arm(name)
    rng = np.random.default_rng(3)
    for q in rng.uniform(arm.lower, arm.upper, (10, arm.n)):
        p = arm.fk(q)[:3, 3]
        x = solve_numeric(arm, p, np.zeros(arm.n))
        assert np.linalg.norm(arm.fk(x)[:3, 3] - p) <= 1e-9
