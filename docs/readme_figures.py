"""Print the figures the README quotes from a ``planner compare`` run of the shipped suite.

    python docs/readme_figures.py REPORT.json   # the report.json of `planner compare --out DIR`
    python docs/readme_figures.py               # runs `planner compare` on the suite first (minutes)

Each figure is computed from the report's rows, never typed in: the README's table (HOAP-2
reaching behind its neck), the convergence and straightness on the central reaches
(Hersch & Billard Fig. 5), the limit hits and hand jerks behind the neck (Figs 6–8), and the
jerk gaps of the step and smooth GO signals on the single-target reaches. The slow test
``tests/test_readme.py::test_the_readme_quotes_a_compare_run`` runs the suite and checks that
the README says what this prints.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile

TABLE_PROBLEM = "hoap2_behind_neck"
CENTRAL = {"HOAP-2": "hoap2_central_reach", "ARMAR": "armar_central_reach"}


def _rows(report: dict, problem: str) -> list[dict]:
    """Return the rows of ``problem`` in the report's order, each with its ``controller`` name."""
    return [{"controller": name, **row} for name, row in report["problems"][problem]["rows"].items()]


def _span(values, fmt: str) -> str:
    lo, hi = format(min(values), fmt), format(max(values), fmt)
    return lo if lo == hi else f"{lo}–{hi}"


def _sci(x: float) -> str:
    """2013.5 → "2.0e3" (the README's short form of a hand jerk [m²/s⁵])."""
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def single_target_reaches(report: dict) -> list[str]:
    """Return the report's plain single-target reaches.

    One target, no kick (no switch, no perturbation), no obstacles and no via points (the gap
    among obstacles is another matter: docs/control_collision.md).
    """
    from planner import problems

    out = []
    for name, entry in report["problems"].items():
        p = problems.load(entry["file"])
        plain = p.scene is None and p.task is None
        if plain and p.follow_poses is None and not p.switches and not p.perturbations:
            out.append(name)
    return out


def figures(report: dict) -> dict[str, str]:
    """Return {name: the README's text of that figure}, computed from the ``planner compare`` report."""
    from planner import report as tables

    out = {"table": "\n".join(tables.table(_rows(report, TABLE_PROBLEM)))}
    converged = all(r["converged"] for p in CENTRAL.values() for r in _rows(report, p))
    out["fig5 convergence"] = (
        "every mode converges on the central reaches" if converged else "a mode does not converge"
    )
    hybrid = {
        arm: [r for r in _rows(report, p) if r["controller"].startswith("hybrid")]
        for arm, p in CENTRAL.items()
    }
    spans = [f"{_span([r['straightness'] for r in rows], '.3f')} on {arm}" for arm, rows in hybrid.items()]
    out["fig5 straightness"] = "straightness " + " and ".join(spans)
    neck = {r["controller"]: r for r in _rows(report, TABLE_PROBLEM)}
    out["figs6-8 limit hits"] = (
        f"({neck['cartesian']['limit_hits']} and {neck['hybrid']['limit_hits']} saturated steps)"
    )
    out["figs6-8 jerk"] = f"({_sci(neck['hybrid-jla']['jerk'])} against {_sci(neck['joint']['jerk'])} m²/s⁵)"
    smooth, step = [], []
    for name in single_target_reaches(report):
        for r in _rows(report, name):
            if r["kind"] == "vite" and not r["limit_hits"] and r["gap"] is not None:
                (smooth if r["controller"].endswith("-smooth") else step).append(r["gap"])
    out["onset gaps"] = (
        f"the `-smooth` gaps are {_span(smooth, ',.0f')} against {_span(step, ',.0f')} for the step"
    )
    return out


def run_suite(folder: str) -> dict:
    """Run ``planner compare`` on the shipped suite into ``folder`` (no plots); return its report."""
    from planner import cli

    code = cli.main(["compare", "--out", folder, "--no-plots"])
    if code != 0:
        raise SystemExit(f"planner compare exited with {code}")
    with open(os.path.join(folder, "report.json"), encoding="utf-8") as fh:
        return json.load(fh)


def main(argv: list[str]) -> None:
    """Print every figure (the report given, else a new run of the suite)."""
    if argv:
        with open(argv[0], encoding="utf-8") as fh:
            report = json.load(fh)
    else:
        with tempfile.TemporaryDirectory() as folder:
            report = run_suite(folder)
    for name, text in figures(report).items():
        print(f"## {name}\n{text}\n")


if __name__ == "__main__":
    main(sys.argv[1:])
