"""Comparison tables: rows of (problem, controller) × metrics, as Markdown, CSV and JSON.

Columns (see :mod:`planner.problems.runner` for the definitions): converged, time to
converge [s], straightness [–], hand squared jerk [m²/s⁵], normalized jerk [–], limit
margin [deg] (< 0: violated), limit hits (steps saturated at a limit by the closed-form
projection), optimality gap J/J* − 1 [–].
"""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np

__all__ = ["COLUMNS", "records", "markdown", "csv_text", "json_report", "json_text"]

# (key, header, unit/format)
COLUMNS = [
    ("converged", "converged", None),
    ("time", "time [s]", ".2f"),
    ("straightness", "straightness", ".3f"),
    ("jerk", "hand jerk [m²/s⁵]", ".3g"),
    ("normalized_jerk", "normalized jerk", ".3g"),
    ("limit_margin_deg", "limit margin [deg]", ".2f"),
    ("limit_hits", "limit hits", "d"),
    ("gap", "optimality gap", ".3f"),
]


def _clean(value):
    if isinstance(value, (np.floating, np.integer)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def records(results) -> list[dict]:
    """One flat dict per (problem, row): ``problem``, ``controller``, ``kind`` and every
    metric (plus ``limit_margin_deg``), JSON-ready (``None`` where undefined)."""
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


def markdown(results) -> str:
    """A Markdown table per problem, with the expectation failures under each."""
    parts = []
    for res in results:
        p = res.problem
        parts.append(f"### {p.name}: {p.description}".rstrip(": "))
        parts.append("")
        parts.append("| controller | " + " | ".join(h for _, h, _ in COLUMNS) + " |")
        parts.append("|---|" + "---:|" * len(COLUMNS))
        for rec in records([res]):
            cells = [_cell(rec.get(k), f) for k, _, f in COLUMNS]
            parts.append(f"| {rec['controller']} | " + " | ".join(cells) + " |")
        parts.append("")
        if res.failures:
            parts += [f"- FAIL {msg}" for msg in res.failures] + [""]
        elif p.expect:
            parts += ["expectations: all met", ""]
    return "\n".join(parts)


def csv_text(results) -> str:
    """All rows of all problems as one CSV table (header line first)."""
    recs = records(results)
    keys = ["problem", "controller", "kind"] + [k for k, _, _ in COLUMNS]
    extra = sorted({k for r in recs for k in r} - set(keys))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys + extra, lineterminator="\n")
    writer.writeheader()
    for r in recs:
        writer.writerow({k: "" if r.get(k) is None else r.get(k) for k in keys + extra})
    return buf.getvalue()


def json_report(results) -> dict:
    """``{"problems": {name: {"file", "description", "robot", "rows": {row: metrics},
    "baseline": "optimal", "gaps": {row: gap}, "expect": {...}, "failures": [...]}},
    "passed": bool}``."""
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
    return {"problems": problems, "passed": all(not r.failures for r in results)}


def json_text(results) -> str:
    """:func:`json_report` as indented JSON text."""
    return json.dumps(json_report(results), indent=2, ensure_ascii=False)
