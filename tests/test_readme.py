"""The README's Python example runs as printed, and its results are right."""

from __future__ import annotations

import pathlib
import re

import numpy as np
import pytest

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


NUMBER = r"-?\d[\d,]*(?:\.\d+)?(?:e[+-]?\d+)?"


def _close(a: float, b: float) -> bool:
    """Equal to the last digit printed: a relative 1 %, or 0.011 absolute (the two-decimal columns).

    Or both within 1e-9 of 0 (rounding noise, such as the optimum's own gap), so that another
    platform's last digit is not a failure.
    """
    return abs(a - b) <= max(0.011, 0.01 * abs(b)) or (abs(a) < 1e-9 and abs(b) < 1e-9)


def _quoted(readme: str, figure: str) -> bool:
    """Whether the README holds ``figure`` (a phrase or a table): the same words, numbers that agree.

    Whitespace and line breaks do not count; each number may differ in its last digit (:func:`_close`).
    """
    flat, want = " ".join(readme.split()), " ".join(figure.split())
    numbers = [float(x.replace(",", "")) for x in re.findall(NUMBER, want)]
    words = re.split(NUMBER, want)
    pattern = "".join(re.escape(w) + (f"({NUMBER})" if i < len(numbers) else "") for i, w in enumerate(words))
    for match in re.finditer(pattern, flat):
        got = [float(x.replace(",", "")) for x in match.groups()]
        if all(_close(a, b) for a, b in zip(got, numbers, strict=True)):
            return True
    return False


@pytest.mark.slow
def test_the_readme_quotes_a_compare_run(tmp_path):
    """``planner compare`` on the shipped suite, then every figure the README says comes from that run.

    The figures: docs/readme_figures.py (the behind-the-neck table, Fig. 5's convergence and
    straightness, Figs 6–8's limit hits and jerks, the step and smooth gaps).
    """
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "readme_figures", README.parent / "docs" / "readme_figures.py"
    )
    figures = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(figures)
    report = figures.run_suite(str(tmp_path / "out"))
    readme = README.read_text(encoding="utf-8")
    wrong = {name: text for name, text in figures.figures(report).items() if not _quoted(readme, text)}
    assert not wrong, wrong
