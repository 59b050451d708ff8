"""The summary of a benchmark run: success, planning time and motion measures, per scenario.

Input: one record per problem (the ``planner`` objects :func:`planner.planning.mbm.run`
writes): ``scenario``, ``name``, ``status`` ("solved" or why not), ``reason``,
``planning_time_s``, ``motion_time_s``, ``squared_jerk`` [rad²/s⁵], ``path_length_rad``,
``min_clearance_m``. Output: one row per scenario and one for all (``"all"``):

- ``problems``, ``solved``, ``success`` = solved / problems;
- planning time [s] ``median``, ``p95``, ``max`` over the problems the planner ran (failures
  included, at the time they took; a request refused before planning has no time); p95 is
  the linear-interpolation quantile (``numpy.quantile``'s default);
- over the solved problems: motion time T [s], squared jerk ∫ ‖q⃛‖² dt [rad²/s⁵] and joint
  path length ∫ ‖q̇‖ dt [rad], medians; the certified minimum clearance [m], smallest and
  median.

Each failure is one line ``scenario/NNNN: status: reason``.
"""

from __future__ import annotations

import csv
import io

import numpy as np

__all__ = ["COLUMNS", "summarize", "markdown", "csv_text", "problems_csv", "PROBLEM_COLUMNS"]

#: Columns of a summary row, in order.
COLUMNS = (
    "scenario",
    "problems",
    "solved",
    "success",
    "planning_time_median_s",
    "planning_time_p95_s",
    "planning_time_max_s",
    "motion_time_median_s",
    "squared_jerk_median",
    "path_length_median_rad",
    "min_clearance_min_m",
    "min_clearance_median_m",
)
#: Columns of ``problems.csv``, in order.
PROBLEM_COLUMNS = (
    "scenario",
    "name",
    "status",
    "planning_time_s",
    "planning_cpu_s",
    "motion_time_s",
    "squared_jerk",
    "path_length_rad",
    "min_clearance_m",
    "plan_status",
    "reason",
)


def _values(records, key: str) -> np.ndarray:
    return np.array([float(r[key]) for r in records if r.get(key) is not None], dtype=float)


def _stat(x: np.ndarray, kind: str) -> float | None:
    if x.size == 0:
        return None
    if kind == "median":
        return float(np.median(x))
    if kind == "p95":
        return float(np.quantile(x, 0.95))
    return float(np.max(x) if kind == "max" else np.min(x))


def _row(name: str, records: list[dict]) -> dict:
    solved = [r for r in records if r["status"] == "solved"]
    times = _values(records, "planning_time_s")
    clear = _values(solved, "min_clearance_m")
    return {
        "scenario": name,
        "problems": len(records),
        "solved": len(solved),
        "success": len(solved) / len(records) if records else None,
        "planning_time_median_s": _stat(times, "median"),
        "planning_time_p95_s": _stat(times, "p95"),
        "planning_time_max_s": _stat(times, "max"),
        "motion_time_median_s": _stat(_values(solved, "motion_time_s"), "median"),
        "squared_jerk_median": _stat(_values(solved, "squared_jerk"), "median"),
        "path_length_median_rad": _stat(_values(solved, "path_length_rad"), "median"),
        "min_clearance_min_m": _stat(clear, "min"),
        "min_clearance_median_m": _stat(clear, "median"),
    }


def summarize(records) -> dict:
    """Return ``{"rows": [...], "failures": [...], "problems": records}``.

    ``rows``: one dict of :data:`COLUMNS` per scenario (in the order they first appear), then
    ``"all"``; ``failures``: ``"scenario/NNNN: status: reason"`` per unsolved problem.
    """
    records = list(records)
    scenarios: dict[str, list[dict]] = {}
    for r in records:
        scenarios.setdefault(r["scenario"], []).append(r)
    rows = [_row(name, rs) for name, rs in scenarios.items()]
    rows.append(_row("all", records))
    failures = [
        f"{r['scenario']}/{r['name']}: {r['status']}: {r.get('reason') or '-'}"
        for r in records
        if r["status"] != "solved"
    ]
    return {"rows": rows, "failures": failures, "problems": records}


def _cell(value, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def markdown(summary: dict) -> str:
    """Return the summary as Markdown: its table and one line per failure.

    Times [s], squared jerk [rad²/s⁵], path length [rad], clearance [mm].
    """
    head = (
        "| scenario | solved | success | plan median | plan p95 | plan max | motion T | sq. jerk "
        "| path length | min clearance | median clearance |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in summary["rows"]:
        success = "-" if r["success"] is None else f"{100 * r['success']:.1f} %"
        mm = [
            None if r[k] is None else 1000 * r[k] for k in ("min_clearance_min_m", "min_clearance_median_m")
        ]
        cells = [
            r["scenario"],
            f"{r['solved']}/{r['problems']}",
            success,
            *(_cell(r[k]) for k in ("planning_time_median_s", "planning_time_p95_s", "planning_time_max_s")),
            _cell(r["motion_time_median_s"]),
            _cell(r["squared_jerk_median"]),
            _cell(r["path_length_median_rad"]),
            *(_cell(v, 3) for v in mm),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "Planning times [s] over every problem planned (failures included); motion time [s], "
        "joint squared jerk [rad²/s⁵], joint path length [rad] (medians) and the certified "
        "minimum clearance [mm] over the solved ones."
    )
    failures = summary["failures"]
    if failures:
        lines += ["", f"{len(failures)} not solved:", ""]
        lines += [f"- {line}" for line in failures]
    return "\n".join(lines) + "\n"


def _csv(rows, columns) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if r.get(k) is None else r[k]) for k in columns})
    return buf.getvalue()


def csv_text(rows) -> str:
    """Return the summary rows as CSV (a header of :data:`COLUMNS`; an empty cell for no value)."""
    return _csv(rows, COLUMNS)


def problems_csv(records) -> str:
    """Return one CSV row per problem (:data:`PROBLEM_COLUMNS`)."""
    return _csv(records, PROBLEM_COLUMNS)
