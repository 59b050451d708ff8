"""Comparison tables: rows of (problem, controller) × metrics, as Markdown, CSV and JSON.

Columns (see :mod:`planner.problems.runner` for the definitions): converged, jerk gap
J/J* − 1 against the minimum-jerk optimum of the same reach [–], LDLJ [–] (nearer 0 is
smoother), SPARC [–] (nearer −1 is smoother), path deviation from the optimum's hand path
[mm], duration ratio to the time-optimal retimed optimum [–], time to converge [s],
straightness [–], limit margin [deg] (< 0: violated), limit hits (steps saturated at a
limit by the closed-form projection). The CSV and JSON also hold the hand squared jerk
[m²/s⁵], the normalized jerk and every other metric of the rows.
"""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np

__all__ = ["COLUMNS", "records", "table", "markdown", "csv_text", "json_report", "json_text"]

# (key, header, unit/format)
COLUMNS = [
    ("converged", "converged", None),
    ("gap", "jerk gap", ".3g"),
    ("ldlj", "LDLJ", ".2f"),
    ("sparc", "SPARC", ".3f"),
    ("path_deviation_mm", "path dev. [mm]", ".1f"),
    ("duration_ratio", "duration ratio", ".2f"),
    ("time", "time [s]", ".2f"),
    ("straightness", "straightness", ".3f"),
    ("limit_margin_deg", "limit margin [deg]", ".2f"),
    ("limit_hits", "limit hits", "d"),
]
# in the CSV after COLUMNS (and in the JSON), not in the Markdown table
EXTRA_COLUMNS = ["jerk", "normalized_jerk", "duration"]


def _clean(value):
    if isinstance(value, (np.floating, np.integer)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def records(results) -> list[dict]:
    """Return one flat dict per (problem, row).

    ``problem``, ``controller``, ``kind`` and every
    metric (plus ``limit_margin_deg``), JSON-ready (``None`` where undefined).
    """
    out = []
    for res in results:
        for row in res.rows.values():
            rec = {"problem": res.problem.name, "controller": row.name, "kind": row.kind}
            rec.update({k: _clean(v) for k, v in row.metrics.items()})
            rec["limit_margin_deg"] = float(np.degrees(row.metrics["limit_margin"]))
            out.append(rec)
    return out


def _cell(value, fmt) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    return format(value, fmt)


# (key, label, sense): the measures the controllers are ranked by in the report
RANKINGS = [("gap", "jerk gap", "min"), ("ldlj", "LDLJ", "max"), ("sparc", "SPARC", "max")]

LEGEND = """How to read the columns (docs/definitions.md has the full definitions):

- jerk gap: hand ∫‖x⃛‖² dt over that of the minimum-jerk motion with the same start, end and
  duration, minus 1 (0: optimal). With the paper's step GO signal it is dominated by the
  onset and grows as 1/dt; compare the `-smooth` rows (smooth GO signal) for the motion itself.
- LDLJ: log dimensionless jerk −ln(T⁵/L² ∫‖x⃛‖² dt); nearer 0 is smoother, −6.58 is the
  straight minimum-jerk reach. SPARC: arc length of the speed spectrum; nearer −1 is smoother.
- path dev.: how far [mm] the hand strays from the optimum's hand path (timing aside).
- duration ratio: the row's duration over the time-optimal retimed optimum's (1: as fast as
  the joint velocity and acceleration limits allow)."""


def _ranking(res) -> list[str]:
    """``by <measure>: a, b, …`` lines (best first) over the controller rows."""
    recs = [r for r in records([res]) if r["kind"] not in ("optimal", "retimed")]
    out = []
    for key, label, sense in RANKINGS:
        have = [r for r in recs if r.get(key) is not None]
        if len(have) < 2:
            continue
        have.sort(key=lambda r: r[key], reverse=sense == "max")
        out.append(f"- by {label}: " + ", ".join(r["controller"] for r in have))
    return ["smoothest first:", *out, ""] if out else []


def table(recs) -> list[str]:
    """Return the Markdown table of one problem's rows: header, rule, one line per row.

    ``recs``: dicts with ``controller`` and the :data:`COLUMNS` keys (:func:`records` of one
    problem, or the rows of :func:`json_report` with their names put back).
    """
    lines = [
        "| controller | " + " | ".join(h for _, h, _ in COLUMNS) + " |",
        "|---|" + "---:|" * len(COLUMNS),
    ]
    for rec in recs:
        cells = [_cell(rec.get(k), f) for k, _, f in COLUMNS]
        lines.append(f"| {rec['controller']} | " + " | ".join(cells) + " |")
    return lines


# (key, header, format): the table of a problem with a [scene] (planner.problems.runner)
OBSTACLE_COLUMNS = [
    ("success", "success", None),
    ("contact", "contact", None),
    ("min_clearance_mm", "min clearance [mm]", ".1f"),
    ("proven_clearance_mm", "proven clearance [mm]", ".1f"),
    ("time", "time [s]", ".2f"),
]


def _obstacles(res) -> list[str]:
    """Lines: success, contact and clearances of each row among obstacles; the rows not run."""
    rows = [row for row in res.rows.values() if "success" in row.metrics]
    lines = []
    if rows:
        lines += [
            "| controller | " + " | ".join(h for _, h, _ in OBSTACLE_COLUMNS) + " |",
            "|---|" + "---:|" * len(OBSTACLE_COLUMNS),
        ]
        for row in rows:
            m = dict(row.metrics)
            for key in ("min_clearance", "proven_clearance"):
                m[f"{key}_mm"] = None if m.get(key) is None else 1e3 * m[key]
            cells = [_cell(_clean(m.get(k)), f) for k, _, f in OBSTACLE_COLUMNS]
            cells[1] = "CONTACT" if m.get("contact") else "none"
            lines.append(f"| {row.name} | " + " | ".join(cells) + " |")
        lines.append("")
    skipped = getattr(res, "skipped", None) or {}
    lines += [f"- not run: {name}: {why}" for name, why in skipped.items()]
    return lines + ([""] if skipped else [])


def markdown(results, *, legend: bool = True) -> str:
    """Render a Markdown table per problem.

    The controllers ranked by each smoothness measure
    and the expectation failures under each, and (``legend``) how to read the columns.
    """
    parts = []
    for res in results:
        p = res.problem
        parts.append(f"### {p.name}: {p.description}".rstrip(": "))
        parts.append("")
        parts += table(records([res]))
        parts.append("")
        parts += _ranking(res)
        parts += _obstacles(res)
        if res.failures:
            parts += [f"- FAIL {msg}" for msg in res.failures] + [""]
        elif p.expect:
            parts += ["expectations: all met", ""]
    if legend and results:
        parts += [LEGEND, ""]
    return "\n".join(parts)


def csv_text(results) -> str:
    """All rows of all problems as one CSV table (header line first)."""
    recs = records(results)
    keys = ["problem", "controller", "kind"] + [k for k, _, _ in COLUMNS] + EXTRA_COLUMNS
    extra = sorted({k for r in recs for k in r} - set(keys))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys + extra, lineterminator="\n")
    writer.writeheader()
    for r in recs:
        writer.writerow({k: "" if r.get(k) is None else r.get(k) for k in keys + extra})
    return buf.getvalue()


def json_report(results) -> dict:
    """Return the JSON report of ``results``.

    ``{"problems": {name: {"file", "description", "robot", "rows": {row: metrics},
    "baseline": "optimal", "gaps": {row: gap}, "expect": {...}, "failures": [...]}},
    "passed": bool}``; with a ``[scene]`` also ``"not_run": {row: why}``.
    """
    problems = {}
    for res in results:
        p = res.problem
        rows = {}
        for rec in records([res]):
            rows[rec.pop("controller")] = {k: v for k, v in rec.items() if k != "problem"}
        problems[p.name] = {
            "file": p.path,
            "description": p.description,
            "robot": {k: (v if not isinstance(v, np.ndarray) else v.tolist()) for k, v in p.robot.items()},
            "rows": rows,
            "baseline": "optimal" if "optimal" in rows else None,
            "gaps": {name: r.get("gap") for name, r in rows.items()},
            "expect": p.expect,
            "failures": list(res.failures),
        }
        if getattr(res, "skipped", None):  # a problem with a [scene]: the rows not run, and why
            problems[p.name]["not_run"] = dict(res.skipped)
    return {"problems": problems, "passed": all(not r.failures for r in results)}


def json_text(results) -> str:
    """:func:`json_report` as indented JSON text."""
    return json.dumps(json_report(results), indent=2, ensure_ascii=False)
