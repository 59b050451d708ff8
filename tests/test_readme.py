"""The README's Python example runs as printed, and its results are right."""

from __future__ import annotations

import pathlib
import re

import numpy as np

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs_and_is_right():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert blocks, "the README has no Python example"
    ns: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), ns)
    arm, T, q, ik = ns["arm"], ns["T"], ns["q"], ns["ik"]
    np.testing.assert_allclose(arm.fk(ik.nearest(T, q + 0.05)), T, atol=1e-10)
    np.testing.assert_allclose(arm.fk(ik.humanlike(T)), T, atol=1e-10)
    assert ns["traj"].info["converged"]
    np.testing.assert_allclose(ns["opt"].x[-1], ns["target"], atol=1e-6)
    assert np.all(np.abs(ns["timed"].qd) <= 2.0 * 1.005)
    jerk, gap = ns["jerk"], ns["gap"]
    assert jerk > 0 and gap > -1e-3
