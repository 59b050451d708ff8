"""The ``planner`` command: list, run, compare and sweep reaching problems; plan, export, view; demo.

    planner list
    planner run PROBLEM [--controller NAME ...] [--out DIR]
    planner compare [PROBLEM ...] [--out DIR] [--json] [--check]
    planner sweep PROBLEM [--samples N] [--seed S] [--param KEY=V1,V2,...]
                  [--workers K | --scheduler ADDRESS] [--out DIR] [--plots] [--check]
    planner plan PROBLEM [--out DIR] [--dt S]
    planner mbm DIR --robot URDF --srdf SRDF [--spheres URDF] [--out DIR] [--workers N]
                [--time-limit S] [--tip LINK] [--seed S] [--margin M] [--a-max A] [--j-max J]
    planner export TRAJ OUT [--rate HZ] [--tol RAD] [--joint-names A,B,...]
    planner view TRAJ --robot URDF --tip LINK [--scene SCENE] --html OUT [--fps F] [--no-visual]
    planner demo
    planner --version

PROBLEM is a problem file (``.toml``) or the name of a shipped problem. ``compare``
without a problem runs the whole shipped suite; a problem whose URDF is in a data package
that is not installed (the ``robots`` extra) is skipped with one line, and ``list`` marks
it. The output folder is checked before any work; the files are written into a hidden
staging folder inside it and moved into place together at the end
(:class:`planner._atomic.OutputSet`), so a failure, Ctrl-C, SIGTERM or SIGHUP leaves the
previous output as it was, never a mix, and the staging folder of a killed run is removed
by the next one (``sweep`` instead writes its rows in chunks as it goes, resumes from
them and holds its folder against a second sweep: :mod:`planner.sweep.store`). Names that
become file names are plain identifiers, and every path written is proven to stay under
``--out``. The libraries' own output (solver banners, warnings) is kept off the terminal;
errors print one line on stderr. Exit code 2 for bad input (malformed problem file,
unreachable target, bad option or ``--out``, a folder another sweep holds), 1 for a failed
solve or write (or, with ``--check``, an unmet expectation), 128 + the signal's number
when stopped by a signal, as a shell reports it: 130 (SIGINT, Ctrl-C), 143 (SIGTERM),
129 (SIGHUP).
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m planner.cli: the stop signals handled before anything loads
    from planner._entry import install as _install_stop_handlers
    from planner._threads import default_one_blas_thread as _one_blas_thread

    _install_stop_handlers()
    _one_blas_thread()

import argparse  # noqa: E402 (after the stop handlers of python -m planner.cli)
import contextlib
import io
import json
import os
import signal
import sys
import time
import warnings

import numpy as np

from planner import _stop
from planner._entry import STOP_SIGNALS, interrupted_line
from planner.errors import InvalidInput, PlannerError, ProblemFileError, Unreachable


class Progress:
    """A one-line progress bar on stderr: ``[#####-----]  12/40  12.3 s  problem: row``.

    Drawn only when stderr is a terminal (or when ``enabled`` forces it).
    """

    def __init__(self, total: int, *, enabled: bool | None = None, stream=None, width: int = 28):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total, self.done, self.width = max(total, 1), 0, width
        self.start = time.perf_counter()
        self.prefix = ""

    def __call__(self, label: str) -> None:
        """Draw the bar at the current count with ``label`` (the step starting now); count the step.

        A stop signal that a library swallowed stops the command here (:func:`planner._stop.check`).
        """
        _stop.check()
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
        """Clear the bar's line."""
        if self.enabled:
            self.stream.write("\r" + " " * 110 + "\r")
            self.stream.flush()


_ROBOTS_EXTRA = "pip install 'reach-planner[robots]'"


def _list(args, term) -> tuple[int, str]:
    """Every shipped problem; one that needs a data package not installed here says so."""
    from planner import problems

    missing = problems.suite.missing_packages()
    rows: list[tuple[str, str, str, str, str, str | None]] = []
    for name in problems.shipped():
        if name in missing:
            raw = problems.suite.read_table(name)
            kind = "follow" if "follow" in raw else "task" if "via" in raw or "pick_place" in raw else "reach"
            names = [str(c.get("name", "?")) for c in raw.get("controller", []) if isinstance(c, dict)]
            note = f"needs: {missing[name]} ({_ROBOTS_EXTRA})"
            rows.append((name, "urdf", kind, _controllers(names), str(raw.get("description", "")), note))
            continue
        p = problems.load(name)
        kind = "follow" if p.follow_poses is not None else "task" if p.task is not None else "reach"
        ctrls = _controllers([c.name for c in p.controllers])
        rows.append((name, p.arm.name, kind, ctrls, p.description, None))
    width = max(len(r[0]) for r in rows)
    lines = []
    for name, arm, kind, ctrls, desc, needs in rows:
        lines.append(f"{name:<{width}}  {arm:<7} {kind:<6} {desc}")
        lines.append(f"{'':<{width}}  controllers: {ctrls}")
        if needs:
            lines.append(f"{'':<{width}}  {needs}")
    verb = "needs" if len(missing) == 1 else "need"
    extra = f"; {len(missing)} {verb} a data package not installed here" if missing else ""
    lines.append(f"\n{len(rows)} problems in {problems.shipped_dir()}{extra}")
    return 0, "\n".join(lines)


def _controllers(names: list[str]) -> str:
    """Return the ``controllers:`` entry of ``planner list``: the names, or what a task problem runs."""
    return ", ".join(names) if names else "none (a minimum-jerk task: the optimum through its via points)"


@contextlib.contextmanager
def _solved(names, term, *, controllers=None, progress_flag=None):
    """Load every problem (a name, a file or a loaded problem), then run each, with a progress bar.

    One step per solver run, one for writing the files; the bar is cleared however the
    block ends.
    """
    from planner import problems

    loaded = [n if isinstance(n, problems.Problem) else problems.load(n) for n in names]
    total = sum(problems.work_units(p, controllers) for p in loaded) + 1
    bar = Progress(total, enabled=progress_flag, stream=term)
    try:
        results = []
        for p in loaded:
            bar.prefix = f"{p.name}: "
            results.append(problems.run(p, controllers=controllers, progress=bar))
        bar.prefix = ""
        bar("writing files")
        yield results
    finally:
        bar.close()


def _write_text(path: str, text: str) -> None:
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)


def _run(args, term) -> tuple[int, str]:
    from planner import plots, report

    with _output(args.out) as out:
        with _solved([args.problem], term, controllers=args.controller, progress_flag=args.progress) as res:
            (result,) = res
            name = result.problem.name
            count = 0
            for row_name, row in result.rows.items():
                for ext in (".csv", ".npz"):
                    row.traj.save(out.path(f"{name}/{row_name}{ext}"))
                    count += 1
            text = json.dumps(report.json_report([result]), indent=2, ensure_ascii=False)
            _write_text(out.path(f"{name}/metrics.json"), text)
            count += 1 + len(plots.problem_figures(result, os.path.dirname(out.path(f"{name}/metrics.json"))))
        out.commit([name])
    folder = os.path.join(args.out, name)
    return 0, f"{report.markdown([result])}\nwrote {count} files to {folder}"


def _plan(args, term) -> tuple[int, str]:
    """``planner plan``: solve a plan problem; write <name>.npz and <name>.csv; one summary line."""
    from planner.planning import plan
    from planner.planning.problem import is_plan_problem, load_plan
    from planner.problems.suite import resolve

    path = resolve(args.problem)  # a file, or a shipped problem's name
    if not is_plan_problem(path):
        raise ProblemFileError(
            f"{path}: a reaching problem (no [goal] table): `planner run` or `planner compare` "
            "solves it; `planner plan` needs a [goal] (problems/README.md, plan problems)",
            path=path,
        )
    problem = load_plan(path)
    with _output(args.out) as out:
        traj = plan(problem.arm, problem.scene, problem.start, problem.goal, dt=args.dt, **problem.options)
        files = [f"{problem.name}.npz", f"{problem.name}.csv"]
        for name in files:
            traj.save(out.path(name))
        out.commit(files)
    r = traj.result
    text = (
        f"{problem.name}: {r.status}, motion {r.duration:.3f} s, joint jerk {r.cost:.4g} rad²/s⁵, "
        f"certified clearance ≥ {1e3 * r.min_clearance:.2f} mm, planned in {r.planning_time:.2f} s; "
        f"wrote {len(files)} files to {args.out}"
    )
    return 0, text


def _runnable(names: list[str] | None) -> tuple[list, dict[str, str]]:
    """Load the problems to compare, skipping those whose data package is not installed.

    ``names`` (None or empty: the shipped suite) → (the loaded problems, {skipped name:
    why}). A problem is skipped when its URDF is in a data package that is not installed
    (``robot.package``); when every one given is, the first one's error is raised.
    """
    from planner import problems
    from planner.problems.files import MissingDataPackage

    loaded, skipped, first = [], {}, None
    for name in names or problems.shipped():
        try:
            loaded.append(problems.load(name))
        except MissingDataPackage as exc:
            first = first or exc
            package = exc.package or "a data package"
            skipped[name] = f"needs the data package {package} ({_ROBOTS_EXTRA})"
    if not loaded and first is not None:
        raise first
    return loaded, skipped


def _compare(args, term) -> tuple[int, str]:
    from planner import plots, report

    with _output(args.out) as out:
        loaded, skipped = _runnable(args.problems)
        with _solved(loaded, term, progress_flag=args.progress) as results:
            md = report.markdown(results)
            files = {
                "report.md": "# planner compare\n\n" + md,
                "report.csv": report.csv_text(results),
                "report.json": report.json_text(results),
            }
            for name, text in files.items():
                _write_text(out.path(name), text)
            figures = []
            if not args.no_plots:
                for res in results:
                    figures += plots.problem_figures(res, os.path.dirname(out.path("plots/x")))
        out.commit([*files, "plots"])
    notes = [f"skipped {name}: {why}" for name, why in skipped.items()]
    if args.json:  # stdout is the JSON; the skipped problems are said on stderr
        text = files["report.json"]
        for note in notes:
            print(f"planner: {note}", file=term, flush=True)
    else:
        text = f"{md}\nwrote report.md, report.csv, report.json and {len(figures)} plots to {args.out}"
        text += "".join(f"\n{note}" for note in notes)
    failed = [msg for res in results for msg in res.failures]
    if failed and args.check:
        raise _Unmet(f"{len(failed)} expectation(s) not met: {failed[0]}", text)
    return 0, text


class _SweepBar:
    """A sweep's progress bar: ``[#####-----]  120/400 cases  3 failed  41.2 s  ETA 96 s``.

    Drawn on the terminal (when it is one, or when ``enabled`` forces it).
    """

    def __init__(self, stream, *, enabled: bool | None = None, width: int = 28):
        self.stream, self.width = stream, width
        self.enabled = stream.isatty() if enabled is None else enabled
        self.start = time.perf_counter()
        self.first: int | None = None  # cases done at the first call (already on disk)

    def __call__(self, done: int, total: int, failed: int) -> None:
        _stop.check()  # a stop signal that a library swallowed (planner._stop)
        if not self.enabled:
            return
        if self.first is None:
            self.first = done  # cases already on disk: not part of the rate
        elapsed = time.perf_counter() - self.start
        rate = (done - self.first) / elapsed if elapsed > 0 else 0.0
        eta = f"ETA {(total - done) / rate:.0f} s" if rate > 0 else "ETA -"
        bar = "#" * int(round(self.width * done / max(total, 1)))
        line = f"\r[{bar:<{self.width}}] {done}/{total} cases  {failed} failed  {elapsed:.1f} s  {eta}"
        self.stream.write(line[:110].ljust(110))
        self.stream.flush()

    def close(self) -> None:
        """Clear the bar's line."""
        if self.enabled:
            self.stream.write("\r" + " " * 110 + "\r")
            self.stream.flush()


def _sweep_summary(result) -> str:
    """Per row name: cases, failed, converged, gap median and 90th percentile."""
    cols = result.table.select(["controller", "status", "converged", "gap"]).to_pydict()
    names = []
    for n in cols["controller"]:
        if n not in names:
            names.append(n)
    lines = ["| row | cases | failed | converged | gap median | gap p90 |", "|---|---|---|---|---|---|"]
    for n in sorted(names, key=lambda n: (n.startswith("optimal"), n)):
        idx = [i for i, c in enumerate(cols["controller"]) if c == n]
        gaps = np.array(
            [cols["gap"][i] for i in idx if cols["status"][i] == "ok" and cols["gap"][i] is not None]
        )
        failed = sum(cols["status"][i] != "ok" for i in idx)
        conv = sum(bool(cols["converged"][i]) for i in idx)
        q = (f"{np.median(gaps):.4g} | {np.quantile(gaps, 0.9):.4g}") if len(gaps) else "- | -"
        lines.append(f"| {n} | {len(idx)} | {failed} | {conv} | {q} |")
    return "\n".join(lines)


def _sweep(args, term) -> tuple[int, str]:
    from planner import sweep
    from planner.sweep import plots as sweep_plots
    from planner.sweep.check import load_problem
    from planner.sweep.store import check_out, holding

    check_out(args.out)
    if args.check:
        _, spec = load_problem(args.problem)
        if not spec.expect:
            raise InvalidInput(
                f"{args.problem}: --check needs a [sweep.expect.<row>] table in the problem file"
            )
    bar = _SweepBar(term, enabled=args.progress)
    with holding(args.out):  # the folder stays this sweep's while its plots are written
        try:
            result = sweep.run(
                args.problem,
                out=args.out,
                samples=args.samples,
                seed=args.seed,
                params=args.param,
                workers=args.workers,
                scheduler=args.scheduler,
                progress=bar,
                chunk_rows=args.chunk_rows,
            )
        finally:
            bar.close()
        written = None
        if args.plots:
            written = sweep_plots.figures(
                result.table, os.path.join(args.out, "plots"), params=list(result.params)
            )
    lines = [
        f"# planner sweep {result.problem.name}: {result.samples} targets (seed {result.seed})"
        + "".join(f", {k} in {list(v)}" for k, v in result.params.items()),
        "",
        _sweep_summary(result),
        "",
        f"wrote {result.table.num_rows} rows to {result.path} ({result.computed} cases computed, "
        f"{result.reused} reused, {result.failed_rows} failed rows)",
    ]
    if written is not None:
        lines.append(f"wrote {len(written)} plots to {os.path.join(args.out, 'plots')}")
    text = "\n".join(lines)
    if args.check:
        failed = result.check()
        if failed:
            raise _Unmet(
                f"{len(failed)} sweep expectation(s) not met: {failed[0]}", text + "\n" + "\n".join(failed)
            )
        text += "\nevery [sweep.expect] quantile is met"
    return 0, text


def _mbm(args, term) -> tuple[int, str]:
    """Plan a MotionBenchMaker folder (:func:`planner.planning.mbm.run`); print its summary."""
    from planner.planning import mbm

    bar = _SweepBar(term, enabled=args.progress)
    try:
        result = mbm.run(
            args.dir,
            robot=args.robot,
            srdf=args.srdf,
            spheres=args.spheres,
            out=args.out,
            tip=args.tip,
            workers=args.workers,
            time_limit=args.time_limit,
            seed=args.seed,
            margin=args.margin,
            a_max=args.a_max,
            j_max=args.j_max,
            progress=bar,
        )
    finally:
        bar.close()
    from planner.planning.summary import markdown

    return 0, f"{markdown(result.summary)}\nwrote {len(result.files)} files to {args.out}"


def _rates_option(text: str) -> list[float] | float:
    """Return an argparse value: one number (every joint) or a comma-separated list (one per joint)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number or comma-separated numbers, got {text!r}"
        ) from None
    return values[0] if len(values) == 1 else values


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value <= 1e4:
        raise argparse.ArgumentTypeError(f"expected seconds in (0, 10000], got {text!r}")
    return value


def _demo(args, term) -> tuple[int, str]:
    import planner as pl

    lines = []
    with np.printoptions(precision=4, suppress=True):
        for arm in (pl.robots.armar7(), pl.robots.hoap2()):
            q = 0.5 * (arm.lower + arm.upper)
            lines.append(f"{arm!r}: joints {arm.joint_names}")
            lines.append(f"  lower [deg] {np.degrees(arm.lower)}")
            lines.append(f"  upper [deg] {np.degrees(arm.upper)}")
            lines.append(f"  q = mid-range {q}")
            lines.append(f"  fk(q) =\n{arm.fk(q)}")
            lines.append(f"  jacobian(q) =\n{arm.jacobian(q)}")
    return 0, "\n".join(lines)


def _load_trajectory(path: str):
    """Read TRAJ (a saved Trajectory, .npz or .csv): InvalidInput (exit 2) when it is not one."""
    from planner.trajectory import Trajectory

    return Trajectory.load(path)


def _export(args, term) -> tuple[int, str]:
    from planner import export

    traj = _load_trajectory(args.traj)
    names = None if args.joint_names is None else args.joint_names.split(",")
    chosen = export.write(traj, args.out, joint_names=names, rate=args.rate, tol=args.tol)
    how = f"at {chosen.rate:g} Hz" if chosen.rate is not None else f"(the fewest within {chosen.tol:g} rad)"
    return 0, (
        f"wrote {args.out}: {len(chosen)} points {how} over {traj.duration:.6g} s; the controller's "
        f"quintic between them stays within {chosen.max_deviation:.3g} rad of the trajectory (proven)"
    )


def _view_scene(path: str, traj, arm):
    """Return (Scene or None, Grasp or None) of ``--scene``: a MoveIt YAML, or a problem file.

    A ``.toml`` file is a problem file (``problems/README.md``): its ``[scene]`` table, read as
    the problem loader reads it (a ``moveit`` file relative to the problem file), so that the
    output of ``planner run`` on a task with a scene can be viewed with that scene. A problem
    with ``[pick_place]`` is loaded as ``planner run`` loads it (:func:`planner.problems.load`:
    its task, its scene), and its grasped object is drawn carried (:func:`_view_grasp`).
    """
    from planner.collision import Scene

    if not path.lower().endswith(".toml"):
        return Scene.from_moveit(path), None
    from planner.problems.files import _read_toml

    data = _read_toml(path)
    if "pick_place" in data:
        from planner.problems import load

        problem = load(path)
        assert problem.task is not None and problem.task.grasp is not None  # [pick_place] read
        return problem.scene, _view_grasp(path, problem.task, traj, arm)
    if not isinstance(data.get("scene"), dict):
        raise ProblemFileError(
            f"{path}: key 'scene': --scene needs a [scene] table in this problem file", path=path, key="scene"
        )
    return Scene.from_table(data["scene"], path=path), None


def _view_grasp(path: str, task, traj, arm):
    """Return the task's Grasp at the trajectory's own times, checked against it (exit 2 if not its).

    The times are those of the task's grasp and release, or, where the trajectory records one
    time per via point (``info["via"]``, as ``planner run`` writes its rows: the ``planned``
    row reaches its via points at its own times), its times of those two points, as the
    runner's via error reads them. :func:`planner.view.frames.checked_grasp` then checks that
    the hand is at the pick and place poses at those times.
    """
    import dataclasses

    from planner.view.frames import checked_grasp

    grasp = task.grasp
    times = [v.t for v in task.via]
    recorded = traj.info.get("via")
    if isinstance(recorded, list) and len(recorded) == len(times):
        try:
            t_pick = float(recorded[times.index(grasp.t_pick)]["t"])
            t_place = float(recorded[times.index(grasp.t_place)]["t"])
        except (KeyError, TypeError, ValueError):
            raise InvalidInput(
                f"{path}: the trajectory's info['via'] records no time of each via point"
            ) from None
        grasp = dataclasses.replace(grasp, t_pick=t_pick, t_place=t_place)
    try:
        return checked_grasp(grasp, traj, arm)
    except InvalidInput as exc:
        raise ProblemFileError(
            f"{path}: key 'pick_place': not this trajectory's pick-and-place: {exc}",
            path=path,
            key="pick_place",
        ) from None


def _locked_value(text: str) -> tuple[str, float]:
    """Parse ``--locked JOINT=VALUE`` (the value a finite number [rad or m])."""
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = float("nan")
    if not sep or not name or not abs(number) < float("inf"):
        raise argparse.ArgumentTypeError(f"expected JOINT=VALUE with a finite number, got {text!r}")
    return name, number


def _view(args, term) -> tuple[int, str]:
    from planner import view
    from planner.robots import from_urdf

    traj = _load_trajectory(args.traj)
    arm = from_urdf(args.robot, tip=args.tip, base=args.base, locked=dict(args.locked or []))
    if args.scene is not None and os.path.exists(args.scene) and not os.path.isfile(args.scene):
        # a FIFO would block the reader for ever; a folder or a device is no scene either
        raise InvalidInput(
            f"--scene {args.scene}: not a regular file (a folder, a device, a FIFO or a socket)"
        )
    scene, grasp = (None, None) if args.scene is None else _view_scene(args.scene, traj, arm)
    page = view.write_html(
        traj, arm, args.html, scene=scene, grasp=grasp, urdf=args.robot, visual=args.visual, fps=args.fps
    )
    shown = (
        "no certificate" if page.min_clearance is None else f"min clearance {1e3 * page.min_clearance:.2f} mm"
    )
    return 0, (
        f"wrote {args.html}: {page.size / 1e6:.2f} MB, {page.frames} frames, {page.geometry} meshes, {shown}"
    )


class _Unmet(Exception):
    """``compare --check``: expectations not met (exit 1, after printing the report)."""

    def __init__(self, message: str, text: str):
        super().__init__(message)
        self.text = text


def _output(folder):
    """Open the output set under ``--out``.

    Created before any work; an unusable folder is bad input (exit 2).
    """
    from planner._atomic import OutputSet

    try:
        return OutputSet(folder)
    except OSError as exc:
        raise InvalidInput(f"--out {folder}: cannot write there: {exc.strerror or exc}") from None


def _int_at_least(minimum: int):
    """Return an argparse type: an integer ≥ ``minimum``, else a usage error."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer ≥ {minimum}, got {text!r}")
        return value

    return parse


_positive_int, _nonnegative_int = _int_at_least(1), _int_at_least(0)


def _positive_float(text: str) -> float:
    """Parse a finite number > 0 (an argparse type), else raise a usage error."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


_DESCRIPTION = """\
Plan and compare reaching motions of redundant arms: the bio-inspired controllers
(VITE, multi-referential) and the closed-form IK against the minimum-jerk optimum.
PROBLEM is a problem file (.toml) or the name of a shipped problem."""

_EPILOG = """\
Exit codes: 0 ok, 1 failed solve or write (or an unmet --check), 2 bad input,
128 + the signal's number when stopped: 130 (Ctrl-C), 143 (SIGTERM), 129 (SIGHUP).
'planner COMMAND --help' shows a command's options."""


def version() -> str:
    """Return the toolkit's version: the installed distribution's, else ``planner.__version__``."""
    import importlib.metadata

    try:
        return importlib.metadata.version("reach-planner")
    except importlib.metadata.PackageNotFoundError:
        import planner

        return planner.__version__


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors on one line (exit code 2)."""

    def error(self, message):
        self.exit(2, f"planner: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of the ``planner`` command and its subcommands."""
    parser = _Parser(
        prog="planner",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"planner {version()}")
    sub = parser.add_subparsers(dest="command", required=True, title="commands", metavar="COMMAND")

    p = sub.add_parser("list", help="list the shipped problems (and the data package each needs)")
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

    p = sub.add_parser(
        "sweep",
        parents=[progress],
        help="every controller and the optimum on many seeded targets; one Parquet table",
    )
    p.add_argument("problem", help="a problem file (.toml) or a shipped problem's name")
    p.add_argument("--samples", type=_positive_int, help="targets (default: [sweep].samples, else 100)")
    p.add_argument(
        "--seed", type=_nonnegative_int, help="seed of the targets (default: [sweep].seed, else 0)"
    )
    p.add_argument(
        "--param",
        action="append",
        metavar="KEY=V1,V2,...",
        help="sweep a parameter (repeatable; every combination), e.g. vite.gamma=0.5,1,2",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_positive_int,
        help="local worker processes (default: every core; at most 4 per core)",
    )
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask scheduler at tcp://host:port")
    p.add_argument("--out", default="planner-sweep", help="output folder (default: planner-sweep)")
    p.add_argument(
        "--chunk-rows", type=_positive_int, default=64, help="rows per chunk written as it goes (default 64)"
    )
    p.add_argument("--plots", action="store_true", help="write workspace maps and distributions")
    p.add_argument("--check", action="store_true", help="exit 1 when a [sweep.expect] quantile is not met")
    p.set_defaults(func=_sweep)

    p = sub.add_parser(
        "plan", help="plan a certified collision-free minimum-jerk motion (a problem file with [goal])"
    )
    p.add_argument("problem", help="a plan problem file (.toml): [robot], [start], [goal], [scene]")
    p.add_argument("--out", default="planner-plan", help="output folder (default: planner-plan)")
    p.add_argument(
        "--dt", type=float, default=0.01, help="sample step of the written files [s] (default 0.01)"
    )
    p.set_defaults(func=_plan)

    p = sub.add_parser(
        "mbm",
        parents=[progress],
        help="plan a MotionBenchMaker folder: ROS 2 JointTrajectory JSON per request, and a summary",
    )
    p.add_argument("dir", help="folder of <scenario>/sceneNNNN.yaml + requestNNNN.yaml")
    p.add_argument("--robot", required=True, metavar="URDF", help="the arm's URDF")
    p.add_argument("--srdf", required=True, metavar="SRDF", help="the arm's SRDF (pairs never checked)")
    p.add_argument("--spheres", metavar="URDF", help="a spherized URDF (default: a fitted proxy)")
    p.add_argument(
        "--tip", metavar="LINK", help="hand frame (default: the link after the last revolute joint)"
    )
    p.add_argument("--out", default="planner-mbm", help="output folder (default: planner-mbm)")
    p.add_argument("--workers", type=_positive_int, default=1, help="worker processes (default 1: one core)")
    p.add_argument(
        "--time-limit", type=_seconds, default=60.0, metavar="S", help="seconds per problem (default 60)"
    )
    p.add_argument("--seed", type=_nonnegative_int, default=0, help="the planner's seed (default 0)")
    p.add_argument("--margin", type=float, default=0.0, metavar="M", help="clearance [m] (default 0)")
    p.add_argument(
        "--a-max",
        type=_rates_option,
        metavar="A",
        help="acceleration limit(s) [rad/s²], e.g. 15 or 15,7.5,...",
    )
    p.add_argument("--j-max", type=_rates_option, metavar="J", help="jerk limit(s) [rad/s³]")
    p.set_defaults(func=_mbm)

    p = sub.add_parser(
        "export", help="write a saved trajectory for a robot: ROS 2 JointTrajectory (.yaml, .json) or .csv"
    )
    p.add_argument("traj", metavar="TRAJ", help="a saved trajectory (.npz or .csv)")
    p.add_argument("out", metavar="OUT", help="the file to write: .yaml, .json or .csv")
    p.add_argument(
        "--rate",
        type=_positive_float,
        metavar="HZ",
        help="uniform points at this rate (default: the fewest points for .yaml/.json, 1000 Hz for .csv)",
    )
    p.add_argument(
        "--tol",
        type=_positive_float,
        default=1e-6,
        metavar="RAD",
        help="bound of the fewest points (default 1e-6)",
    )
    p.add_argument("--joint-names", metavar="A,B,...", help="joint names (default: the trajectory's)")
    p.set_defaults(func=_export)

    p = sub.add_parser("view", help="write a self-contained 3-D view of a saved trajectory (one HTML file)")
    p.add_argument("traj", metavar="TRAJ", help="a saved trajectory (.npz or .csv)")
    p.add_argument("--robot", required=True, metavar="URDF", help="the arm's URDF")
    p.add_argument("--tip", required=True, metavar="LINK", help="the hand frame of the URDF")
    p.add_argument(
        "--base", metavar="LINK", help="the link the arm starts from (the joints before it locked)"
    )
    p.add_argument(
        "--locked",
        action="append",
        type=_locked_value,
        metavar="JOINT=VALUE",
        help="a locked joint's value [rad or m] (repeatable; the others at 0)",
    )
    p.add_argument(
        "--scene",
        metavar="SCENE",
        help="a MoveIt PlanningScene YAML, or a problem file (.toml) whose [scene] to draw "
        "(and, with [pick_place], its grasped object carried from the pick to the place)",
    )
    p.add_argument("--html", required=True, metavar="OUT", help="the page to write (.html)")
    p.add_argument(
        "--fps", type=_positive_float, default=60.0, help="frames per second of motion (default 60)"
    )
    p.add_argument(
        "--visual",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="draw the URDF's visual meshes where readable (default), else the collision ones",
    )
    p.set_defaults(func=_view)

    p = sub.add_parser("demo", help="print the ARMAR and HOAP-2 arms with an FK/Jacobian example")
    p.set_defaults(func=_demo)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class _Interrupts:
    """SIGINT, SIGTERM and SIGHUP handling for one command: each stops it as Ctrl-C does.

    SIGINT raises KeyboardInterrupt; SIGTERM (``kill``, systemd, SLURM, Kubernetes) and
    SIGHUP (the terminal closed) raise SIGINT in turn, so that they take the same road,
    including through an IPOPT solve, which turns an exception of its Python callback into
    a stopped solve and re-raises the interrupt only for SIGINT
    (:mod:`planner.trajopt.nlp`). Every ``finally`` then runs: the staging folder is
    removed, a sweep flushes its chunks and ends its workers. The first signal is
    remembered (:attr:`signum`), so that a solver that turns the interrupt into a failure
    status is still reported as an interrupt, with the exit code a shell gives for that
    signal, 128 + its number (130, 143, 129).
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.previous: dict = {}

    def _handler(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        _stop.request(signum)  # kept where a library swallows the KeyboardInterrupt (planner._stop)
        if signum != signal.SIGINT:
            signal.raise_signal(signal.SIGINT)
            return
        raise KeyboardInterrupt

    @property
    def seen(self) -> bool:
        """Whether a stop signal arrived."""
        return self.signum is not None

    def report(self) -> tuple[int, str, str]:
        """(exit code 128 + the signal's number, no output, the one line for stderr)."""
        signum = self.signum or signal.SIGINT
        return 128 + signum, "", interrupted_line(signum)

    def __enter__(self):
        _stop.clear()
        for signum in STOP_SIGNALS:
            try:
                self.previous[signum] = signal.signal(signum, self._handler)
            except ValueError:  # not the main thread: leave the handlers alone
                break
        return self

    def _remember(self, signum, frame):
        if self.signum is None:
            self.signum = signum

    def __exit__(self, *exc):
        """Put the previous handlers back; a stop signal meanwhile is remembered, not raised.

        A SIGTERM or SIGHUP whose SIGINT (raised by :meth:`_handler`) is still pending, or one
        that arrives now, is handled by :meth:`_remember` (``signal.signal`` runs the pending
        handlers), never by the restored handler: that SIGINT used to end the command with the
        SIGINT's line and 130 instead of its own (129, 143), or escape as a KeyboardInterrupt.
        """
        for signum in self.previous:
            signal.signal(signum, self._remember)
        for signum, previous in self.previous.items():
            signal.signal(signum, previous)
        _stop.clear()
        return False


def _terminal_stream():
    """Return a stream to the terminal's stderr that stays open while descriptors 1 and 2 are silenced.

    A duplicate of descriptor 2, or ``sys.stderr`` itself when it is not descriptor 2 (e.g.
    captured by a test).
    """
    try:
        if sys.stderr.fileno() == 2:
            return os.fdopen(os.dup(2), "w", encoding="utf-8", errors="replace")
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        pass
    return None


@contextlib.contextmanager
def _quiet():
    """Run the work with every library kept off the terminal.

    Descriptors 1 and 2 go to /dev/null (C libraries: CasADi, IPOPT, urdfdom); Python
    warnings are ignored.
    """
    from planner._silence import silenced

    with silenced(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _execute(args) -> tuple[int, str, str | None]:
    """Run the command quietly: (exit code, text for stdout, one line for stderr or None)."""
    dup = _terminal_stream()
    term = dup or sys.stderr
    interrupts = _Interrupts()
    try:
        with interrupts:
            try:
                with _quiet():
                    code, text = args.func(args, term)
                outcome: tuple[int, str, str | None] = (code, text, None)
            except KeyboardInterrupt:
                return interrupts.report()
            except _Unmet as exc:
                outcome = 1, exc.text, f"planner: {_one_line(exc)}"
            except Exception as exc:
                if interrupts.seen:  # a solver's failure status from the interrupt: an interrupt
                    return interrupts.report()
                outcome = _failure(exc)
    except KeyboardInterrupt:  # a signal as the handlers were put back (before __exit__ took it)
        return interrupts.report()
    finally:
        if dup is not None:
            dup.close()
    # a signal that arrived while the handlers were put back: the command was stopped
    return interrupts.report() if interrupts.seen else outcome


def _failure(exc: Exception) -> tuple[int, str, str]:
    """(exit code, no output, the one line for stderr) of a command that raised ``exc``."""
    if isinstance(exc, (InvalidInput, Unreachable)):
        return 2, "", f"planner: error: {_one_line(exc)}"
    if isinstance(exc, PlannerError):
        return 1, "", f"planner: solve failed: {type(exc).__name__}: {_one_line(exc)}"
    if isinstance(exc, MemoryError):
        return 1, "", "planner: error: out of memory (make the problem smaller)"
    if isinstance(exc, OSError):
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        reason = exc.strerror or _one_line(exc)
        return 1, "", f"planner: error: cannot write output{where}: {reason}"
    if os.environ.get("PLANNER_DEBUG") == "1":  # a bug: one line, not a traceback
        raise exc
    return (
        1,
        "",
        f"planner: internal error: {type(exc).__name__}: {_one_line(exc)}"
        " (please report it; PLANNER_DEBUG=1 shows the traceback)",
    )


def main(argv=None) -> int:
    """Run the ``planner`` command and return its exit code.

    Exit codes: 0 ok, 1 failed solve or write, 2 bad input, 128 + the signal's number when
    stopped by SIGINT (130), SIGTERM (143) or SIGHUP (129). Prints the command's output on
    stdout and at most one line on stderr (``compare --json`` adds one per skipped problem).
    """
    args = build_parser().parse_args(argv)
    code, text, line = _execute(args)
    try:
        if text:
            print(text)
            sys.stdout.flush()
    except BrokenPipeError:  # stdout closed early (e.g. `planner list | head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError:  # the terminal is gone (after SIGHUP): the exit code is all that is left
        return code
    if line is not None:
        with contextlib.suppress(OSError):
            print(line, file=sys.stderr)
    return code


if __name__ == "__main__":  # python -m planner.cli: the installed command's signal handling too
    from planner._entry import main as _protected

    sys.exit(_protected(main))
