"""The ``planner`` command: list, run and compare reaching problems.

    planner list
    planner run PROBLEM [--controller NAME ...] [--out DIR]
    planner compare [PROBLEM ...] [--out DIR] [--json] [--check]
    planner demo

PROBLEM is a problem file (``.toml``) or the name of a shipped problem. ``compare``
without a problem runs the whole shipped suite. Results are computed first and written
afterwards, each file atomically (temporary file, then rename), so a failure leaves no
half-written file. Errors print one line on stderr; the exit code is 2 for bad input
(malformed problem file, unreachable target, bad option), 1 for a failed solve (or, with
``--check``, for an unmet expectation).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from planner.errors import InvalidInput, PlannerError, Unreachable


class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal (or when
    ``enabled`` forces it): ``[#####-----]  12/40  12.3 s  problem: row``."""

    def __init__(self, total: int, *, enabled: bool | None = None, stream=None, width: int = 28):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total, self.done, self.width = max(total, 1), 0, width
        self.start = time.perf_counter()
        self.prefix = ""

    def __call__(self, label: str) -> None:
        if self.enabled:
            frac = min(self.done / self.total, 1.0)
            bar = "#" * int(round(frac * self.width))
            elapsed = time.perf_counter() - self.start
            line = (
                f"\r[{bar:<{self.width}}] {self.done:>3}/{self.total}  {elapsed:6.1f} s  {self.prefix}{label}"
            )
            self.stream.write(line[:110].ljust(110))
            self.stream.flush()
        self.done += 1

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\r" + " " * 110 + "\r")
            self.stream.flush()


def _list(args) -> int:
    from planner import problems

    rows = []
    for name in problems.shipped():
        p = problems.load(name)
        kind = "follow" if p.follow_poses is not None else "reach"
        rows.append((name, p.arm.name, kind, ", ".join(c.name for c in p.controllers), p.description))
    width = max(len(r[0]) for r in rows)
    for name, arm, kind, ctrls, desc in rows:
        print(f"{name:<{width}}  {arm:<7} {kind:<6} {desc}")
        print(f"{'':<{width}}  controllers: {ctrls}")
    print(f"\n{len(rows)} problems in {problems.shipped_dir()}")
    return 0


def _run_all(names, *, controllers=None, progress_flag=None):
    from planner import problems

    loaded = [problems.load(n) for n in names]
    total = sum(problems.work_units(p, controllers) for p in loaded)
    bar = Progress(total, enabled=progress_flag)
    results = []
    try:
        for p in loaded:
            bar.prefix = f"{p.name}: "
            results.append(problems.run(p, controllers=controllers, progress=bar))
    finally:
        bar.close()
    return results


def _write_text(path: str, text: str) -> None:
    from planner._atomic import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)


def _run(args) -> int:
    from planner import plots, report

    (result,) = _run_all([args.problem], controllers=args.controller, progress_flag=args.progress)
    folder = os.path.join(args.out, result.problem.name)
    written = []
    for name, row in result.rows.items():
        for ext in (".csv", ".npz"):
            path = os.path.join(folder, f"{name}{ext}")
            row.traj.save(path)
            written.append(path)
    metrics_path = os.path.join(folder, "metrics.json")
    _write_text(metrics_path, json.dumps(report.json_report([result]), indent=2, ensure_ascii=False))
    written.append(metrics_path)
    written += plots.problem_figures(result, folder)
    print(report.markdown([result]))
    print(f"wrote {len(written)} files to {folder}")
    return 0


def _compare(args) -> int:
    from planner import plots, problems, report

    names = args.problems or problems.shipped()
    results = _run_all(names, progress_flag=args.progress)
    md = report.markdown(results)
    files = {
        "report.md": "# planner compare\n\n" + md,
        "report.csv": report.csv_text(results),
        "report.json": report.json_text(results),
    }
    for name, text in files.items():
        _write_text(os.path.join(args.out, name), text)
    figures = []
    if not args.no_plots:
        for res in results:
            figures += plots.problem_figures(res, os.path.join(args.out, "plots"))
    if args.json:
        print(files["report.json"])
    else:
        print(md)
        print(f"wrote report.md, report.csv, report.json and {len(figures)} plots to {args.out}")
    failed = [msg for res in results for msg in res.failures]
    if failed and args.check:
        print(f"planner: {len(failed)} expectation(s) not met: {failed[0]}", file=sys.stderr)
        return 1
    return 0


def _demo(args) -> int:
    import planner as pl

    np.set_printoptions(precision=4, suppress=True)
    for arm in (pl.robots.armar7(), pl.robots.hoap2()):
        q = 0.5 * (arm.lower + arm.upper)
        print(f"{arm!r}: joints {arm.joint_names}")
        print(f"  lower [deg] {np.degrees(arm.lower)}")
        print(f"  upper [deg] {np.degrees(arm.upper)}")
        print(f"  q = mid-range {q}")
        print(f"  fk(q) =\n{arm.fk(q)}")
        print(f"  jacobian(q) =\n{arm.jacobian(q)}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors on one line (exit code 2)."""

    def error(self, message):
        self.exit(2, f"planner: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="planner",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="list the shipped problems")
    p.set_defaults(func=_list)

    progress = _Parser(add_help=False)
    progress.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar on stderr (default: when stderr is a terminal)",
    )

    p = sub.add_parser(
        "run", parents=[progress], help="run one problem; write trajectories, metrics and plots"
    )
    p.add_argument("problem", help="a problem file (.toml) or a shipped problem's name")
    p.add_argument(
        "--controller", action="append", metavar="NAME", help="run only this controller (repeatable)"
    )
    p.add_argument("--out", default="planner-report", help="output folder (default: planner-report)")
    p.set_defaults(func=_run)

    p = sub.add_parser(
        "compare", parents=[progress], help="every controller, the optimal baseline and its retimed version"
    )
    p.add_argument("problems", nargs="*", help="problem files or names (default: the shipped suite)")
    p.add_argument("--out", default="planner-report", help="output folder (default: planner-report)")
    p.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    p.add_argument("--no-plots", action="store_true", help="write the tables only")
    p.add_argument("--check", action="store_true", help="exit 1 when a problem's expectations are not met")
    p.set_defaults(func=_compare)

    p = sub.add_parser("demo", help="print the ARMAR and HOAP-2 arms with an FK/Jacobian example")
    p.set_defaults(func=_demo)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv=None) -> int:
    """Entry point; returns the exit code (0 ok, 1 failed solve, 2 bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (InvalidInput, Unreachable) as exc:
        print(f"planner: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except PlannerError as exc:
        print(f"planner: solve failed: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # stdout closed early (e.g. `planner list | head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as exc:
        print(f"planner: error: cannot write output: {_one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("planner: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
