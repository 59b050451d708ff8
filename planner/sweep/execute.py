"""Running the cases: a local process pool, or a Dask cluster.

:func:`run_case` is the work function: a module-level function of one picklable
:class:`~planner.sweep.cases.Case`, which loads the problem in the worker (once per
process: the arm, its compiled derivatives — built or loaded from ``$PLANNER_CACHE_DIR``
by :mod:`planner._native`, safe under concurrency — and its solvers are reused by the
next cases), applies the case's overrides and target, runs the row group and returns its
rows. It never raises for a failed case: a :class:`~planner.errors.PlannerError` (or any
other exception of the computation) becomes rows with ``status = "failed"`` and the
error. Nothing in a case is random and nothing depends on the process that runs it, so a
case's rows are the same on any worker.

A row group runs as :func:`planner.problems.run` would run it with every controller:

* a VITE controller: its rollout and metrics;
* ``humanlike``: lasting ``optimizer.duration``, else the reference controller's rollout
  duration (:func:`~planner.sweep.cases.reference_name`);
* ``optimal``: ``planner.problems.run`` with the reference controller and the baseline
  (the optimum is seeded with its rollout, as in a full run): the ``optimal`` and
  ``optimal-retimed`` rows.

Every row's gap is then computed as the runner computes it
(:func:`planner.metrics.optimality_gap` with the problem's knots and joint weight:
its own optimum of the same duration). A gap that fails (the optimizer's
:class:`~planner.errors.NotConverged`, ...) makes the row ``failed`` with the gap's
error, its other metrics kept.

The rows' ``path_deviation_mm`` and ``duration_ratio`` of a full run (which compare rows
with each other) are not in a sweep's table.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import multiprocessing
import os
import select
import signal
import threading
import time
import warnings

from planner.errors import InvalidInput, PlannerError, SolverError

__all__ = ["run_case", "local_results", "dask_results"]

_PROBLEMS: dict = {}  # (path, digest) → Problem, per process


def _problem(path: str, digest: str):
    key = (path, digest)
    if key not in _PROBLEMS:
        from planner.sweep.check import load_problem, problem_digest

        if problem_digest(path) != digest:
            raise InvalidInput(f"{path}: the problem file changed since the sweep started")
        _PROBLEMS[key] = load_problem(path)[0]
    return _PROBLEMS[key]


def _same_versions(case) -> None:
    """Refuse a case built with another version of the toolkit or of its numerical libraries.

    Its rows would not be the ones its id names. (The sources themselves are in the id,
    :func:`planner.sweep.cases.code_digest`, but are not compared here: a development tree
    edited while a sweep runs would stop it.)
    """
    from planner.sweep.cases import versions

    if case.versions != versions():
        raise InvalidInput(
            f"this worker ({os.uname().nodename}) runs other versions ({versions()}) than the "
            f"process that built the sweep ({case.versions}): install the same versions everywhere"
        )


def _case_problem(case):
    """Return the problem of ``case``: its overrides applied, its target set.

    Switches are dropped (the drawn target is the final target), perturbations kept.
    """
    from planner.sweep.cases import apply

    p = apply(_problem(case.problem, case.digest), case.overrides)
    return dataclasses.replace(p, target=case.target.value, switches=[], expect={})


def _gap(traj, problem) -> float:
    from planner import metrics

    w = problem.optimizer["joint_weight"]
    return metrics.optimality_gap(
        traj, problem.arm, knots=problem.optimizer["knots"], **({} if w is None else {"joint_weight": w})
    ).gap


def _group_rows(case, problem) -> dict:
    """{row name: Row} of the case's group, their metrics without the gap."""
    from planner import problems
    from planner.sweep.cases import OPTIMAL, reference_name

    if case.group == OPTIMAL:
        ref = reference_name(problem)
        res = problems.run(problem, controllers=[ref] if ref else None, baseline=True, gaps=False)
        return {n: res.rows[n] for n in case.rows}
    ctrl = next(c for c in problem.controllers if c.name == case.group)
    if ctrl.kind == "humanlike" and problem.optimizer["duration"] is None:
        ref = reference_name(problem)
        if ref is None:
            raise InvalidInput(f"{problem.path}: a 'humanlike' row needs optimizer.duration or a VITE row")
        duration = (
            problems.run(problem, controllers=[ref], baseline=False, gaps=False).rows[ref].traj.duration
        )
        problem = dataclasses.replace(problem, optimizer={**problem.optimizer, "duration": duration})
    return problems.run(problem, controllers=[ctrl.name], baseline=False, gaps=False).rows


def _base_row(case, name: str) -> dict:
    from planner.sweep.store import METRICS

    t = case.target
    row = {
        "case_id": case.id,
        "problem": os.path.splitext(os.path.basename(case.problem))[0],
        "target_index": t.index,
        "x": t.position[0],
        "y": t.position[1],
        "z": t.position[2],
        "q": list(t.q),
        **{f"param.{k}": float(v) for k, v in case.overrides},
        "group": case.group,
        "controller": name,
        "kind": None,
        "status": "failed",
        "error": None,
    }
    row.update(dict.fromkeys(METRICS))
    return row


def _error(exc: BaseException) -> str:
    """``"<Type>: <message on one line>"`` (``"internal <Type>: ..."`` for a bug)."""
    message = " ".join(str(exc).split()) or type(exc).__name__
    text = f"{type(exc).__name__}: {message}"
    return text if isinstance(exc, PlannerError) else "internal " + text


def _rows(case) -> list[dict]:
    from planner.sweep.store import METRICS

    try:
        problem = _case_problem(case)
        computed = _group_rows(case, problem)
    except Exception as exc:  # a failed case is rows with its error, never a failed sweep
        error = _error(exc)
        rows = [_base_row(case, n) for n in case.rows]
        for row in rows:
            row["error"] = error
        return rows
    out = []
    for name in case.rows:
        row = _base_row(case, name)
        r = computed[name]
        row["kind"], row["status"] = r.kind, "ok"
        try:
            r.metrics["gap"] = _gap(r.traj, problem)
        except PlannerError as exc:  # the row's other metrics stand; its gap is the failure
            row["status"], row["error"] = "failed", "gap: " + _error(exc)
        for key in METRICS:
            value = r.metrics.get(key)
            row[key] = None if value is None else (value if isinstance(value, (bool, int)) else float(value))
        out.append(row)
    return out


def run_case(case) -> tuple[list[dict], dict]:
    """Run ``case``: its rows and a timing record {case_id, seconds, worker}.

    The timing is the only wall-clock value; it goes to the timing log, not the table.
    Library output is silenced; warnings are ignored. Raises
    :class:`~planner.errors.InvalidInput` (not a row: the sweep stops) when this process
    runs other versions of the toolkit or its libraries than the one that built the case
    (:func:`planner.sweep.cases.versions`).
    """
    from planner._silence import silenced

    _same_versions(case)
    start = time.perf_counter()
    with silenced(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rows = _rows(case)
    seconds = time.perf_counter() - start
    return rows, {"case_id": case.id, "seconds": seconds, "worker": f"{os.uname().nodename}:{os.getpid()}"}


def _worker_init(parent: int) -> None:
    """Pool initializer: the stop signals are the parent's to handle, and the worker ends with it.

    SIGINT, SIGTERM and SIGHUP are ignored (a terminal's Ctrl-C or hangup, or a
    ``kill`` of the whole process group, reaches the workers too: the parent ends them,
    :func:`_stop`); a daemon thread ends the worker when the process ``parent`` ends,
    even by SIGKILL (else the worker, and through it the forkserver and the resource
    tracker, would wait for work forever).
    """
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    threading.Thread(target=_exit_with, args=(parent,), name="planner-parent-watch", daemon=True).start()


def _running(pid: int) -> bool:
    """Whether the process ``pid`` exists and has not ended (a zombie has)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return True


def _exit_with(parent: int) -> None:
    """Wait until the process ``parent`` ends, then end this process at once (``os._exit``)."""
    try:
        fd = os.pidfd_open(parent)  # Linux ≥ 5.3: readable when the process ends
    except ProcessLookupError:
        os._exit(1)
    except (AttributeError, OSError):
        while _running(parent):
            time.sleep(0.5)
    else:
        select.select([fd], [], [])
    os._exit(1)


def _context():
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    _start_helpers(context)
    return context


def _start_helpers(context) -> None:
    """Start multiprocessing's resource tracker (and the forkserver) with SIGHUP blocked in them.

    The tracker ignores SIGINT and SIGTERM but not SIGHUP, which a closing terminal sends to
    its whole foreground process group: it died there, and the pool's cleanup relaunched it,
    which printed "resource_tracker: process died unexpectedly" and a KeyError traceback per
    semaphore. A blocked signal stays blocked across fork and exec, so the helpers started
    here never see one; they end when this process does (their pipes close). In this process
    the mask is restored at once: a SIGHUP that came meanwhile is delivered then.
    """
    from multiprocessing import forkserver, resource_tracker

    hangup = getattr(signal, "SIGHUP", None)
    if hangup is None or not hasattr(signal, "pthread_sigmask"):
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {hangup})
    try:
        resource_tracker.ensure_running()
        if context.get_start_method() == "forkserver":
            forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def _stop(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel the queued cases and end the pool's worker processes (those we started).

    SIGKILL: a worker ignores SIGTERM (:func:`_worker_init`) and its case in flight is
    discarded anyway.
    """
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.kill()
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout=5)


def local_results(cases, workers: int, *, window: int | None = None):
    """Yield ``(case, run_case(case))`` as cases finish on a pool of ``workers`` processes.

    The pool starts with forkserver, else spawn (no solver state is forked), with at most
    ``window`` cases queued (default 4 per worker). A worker that dies (killed, out of
    memory) breaks the pool: the cases in flight are lost (not recorded, so a rerun
    computes them) and :class:`~planner.errors.SolverError` is raised once the others have
    been yielded.
    """
    window = window or 4 * workers
    todo = iter(cases)
    pool = cf.ProcessPoolExecutor(
        max_workers=workers, mp_context=_context(), initializer=_worker_init, initargs=(os.getpid(),)
    )
    pending: dict = {}
    lost = 0
    try:
        while True:
            while len(pending) < window:
                case = next(todo, None)
                if case is None:
                    break
                pending[pool.submit(run_case, case)] = case
            if not pending:
                break
            finished, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                case = pending.pop(fut)
                try:
                    result = fut.result()
                except cf.process.BrokenProcessPool:
                    lost += 1 + len(pending)
                    pending.clear()
                    break
                yield case, result
            if lost:
                break
    finally:
        _stop(pool)
    if lost:
        raise SolverError(
            f"a worker process died: {lost} cases in flight were lost (the finished ones are saved; "
            "run the same command again to compute the rest)"
        )


def dask_results(cases, client, *, window: int | None = None):
    """Yield ``(case, run_case(case))`` as cases finish on the Dask cluster of ``client``.

    ``client`` is a :class:`dask.distributed.Client`; at most ``window`` cases are
    submitted at a time (default 4 per worker thread, at least 16). Dask reschedules the
    cases of a lost worker; a case that kills workers repeatedly (``KilledWorker``) is not
    recorded, and :class:`~planner.errors.SolverError` is raised at the end.
    """
    from dask.distributed import as_completed

    threads = sum(client.nthreads().values()) or 1
    window = window or max(16, 4 * threads)
    todo = iter(cases)
    live, lost = {}, []  # key → (case, future) of the submitted cases not yet yielded

    def submit():
        case = next(todo, None)
        if case is None:
            return None
        fut = client.submit(run_case, case, key=f"planner-sweep-{case.id}", pure=False)
        live[fut.key] = (case, fut)
        return fut

    stream = as_completed([f for f in (submit() for _ in range(window)) if f is not None])
    try:
        for fut in stream:
            case, _ = live.pop(fut.key)
            try:
                result = fut.result()
            except InvalidInput:  # a worker with other versions: stop (every case would be refused)
                raise
            except Exception as exc:  # scheduling failure (KilledWorker, lost data), not the case's
                lost.append(f"{case.id}: {type(exc).__name__}: {' '.join(str(exc).split())}")
                result = None
            fut.release()
            nxt = submit()
            if nxt is not None:
                stream.add(nxt)
            if result is not None:
                yield case, result
    finally:
        for _, fut in live.values():
            with contextlib.suppress(Exception):
                fut.cancel()
    if lost:
        raise SolverError(
            f"{len(lost)} cases failed on the cluster (workers lost: {lost[0]} ...); the finished ones are "
            "saved: run the same command again to compute the rest"
        )
