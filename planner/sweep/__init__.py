"""Sweeps of a problem over its arm's reachable workspace, into one Parquet table.

Every controller and the optimum on many seeded targets, for every combination of
swept parameters, on the local cores or a Dask cluster.

>>> import planner.sweep
>>> res = planner.sweep.run("hoap2_central_reach", samples=200, seed=0,
...                    params={"vite.gamma": [0.5, 1.0, 2.0]}, out="sweep-out")
>>> res.table                       # pyarrow.Table, also in sweep-out/sweep.parquet
>>> from dask.distributed import Client, LocalCluster
>>> res = planner.sweep.run("hoap2_central_reach", samples=200, client=Client(LocalCluster()),
...                    out="sweep-out")   # the same rows

A Dask cluster on several machines: ``dask scheduler`` on one (it prints its address,
``tcp://host:8786``), ``dask worker tcp://host:8786 --nworkers 4 --nthreads 1`` on each
machine with this package installed (the same version; the problem file's path must be
readable there, e.g. on a shared file system, as must ``$PLANNER_CACHE_DIR`` or each
worker's own cache, where the compiled derivatives of the arm are built or loaded), then
``planner sweep PROBLEM --scheduler tcp://host:8786 --out DIR`` on any machine that reaches
the scheduler (the table is written there). On one machine, ``LocalCluster(n_workers=k,
threads_per_worker=1)`` does the same. One thread per worker process: a case silences the
solvers' output process-wide, so cases in threads of one process run one at a time.

Modules: :mod:`.targets` (the seeded targets), :mod:`.cases` (the grid and case ids),
:mod:`.execute` (the work function, local pool, Dask), :mod:`.store` (chunks, resume,
the table), :mod:`.plots`, :mod:`.check` (the ``[sweep]`` expectations of a problem file).

Deterministic and resumable: the table holds no wall-clock value (timings go to
``DIR/timings.jsonl``), its rows are sorted by case id, and a case's rows do not depend
on the worker that computed them; a sweep run again in the same ``DIR`` with the same
arguments computes only the cases that have no rows there yet.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from planner.errors import InvalidInput
from planner.sweep import cases as _cases
from planner.sweep.check import SweepSpec, load_problem
from planner.sweep.targets import MIN_DISTANCE, draw

if TYPE_CHECKING:
    import pyarrow as pa

    from planner.problems.files import Problem

__all__ = ["run", "SweepResult", "DEFAULT_SAMPLES", "DEFAULT_SEED", "MAX_CASES", "MAX_WORKERS_PER_CORE"]

DEFAULT_SAMPLES = 100
DEFAULT_SEED = 0
#: Cases of one sweep at most (targets × parameter combinations × row groups), refused before a
#: target is drawn: their grid alone holds about 0.35 kB per case (a million: 0.35 GB, minutes to
#: draw and hash on one core).
MAX_CASES = 1_000_000
#: Local worker processes at most per core (each imports Pinocchio and CasADi, ~150 MB).
MAX_WORKERS_PER_CORE = 4
CHUNK_ROWS = 64  # rows per chunk at most ...
FLUSH_SECONDS = 2.0  # ... or whatever finished in this many seconds


@dataclass
class SweepResult:
    """A finished sweep and where it was written.

    Its ``table`` (pyarrow), the file ``path`` of ``sweep.parquet``, the ``problem``, its
    ``spec`` (the ``[sweep]`` table), the resolved ``samples``, ``seed`` and ``params``,
    and how many cases were ``computed`` now and ``reused`` from an earlier run.
    """

    table: pa.Table
    path: str
    problem: Problem
    spec: SweepSpec
    samples: int
    seed: int
    params: dict
    computed: int = 0
    reused: int = 0
    failed_rows: int = field(default=0)

    def check(self) -> list[str]:
        """List the problem's ``[sweep.expect]`` quantiles this sweep does not meet."""
        from planner.sweep.check import check

        return check(self.table, self.spec, name=self.problem.name)


def _params(params) -> dict:
    """Validate the swept parameters: {key: values} (as ``--param KEY=V1,...`` is).

    ``params`` may also be a list of ``"KEY=V1,V2"`` strings.
    """
    if params is None:
        return {}
    items = params.items() if isinstance(params, dict) else [_cases.parse_param(p) for p in params]
    out = {}
    for key, values in items:
        if key in out:
            raise InvalidInput(f"--param {key}: given twice")
        if isinstance(values, (str, int, float)):
            values = [values]
        out[key] = _cases.parse_param(f"{key}={','.join(str(v) for v in values)}")[1]
    return out


def prepare(problem, *, samples=None, seed=None, params=None, min_distance: float = MIN_DISTANCE):
    """Load the problem and build the case grid (no work).

    Returns (problem, spec, samples, seed, params, cases). Defaults come from the file's
    ``[sweep]`` table, else :data:`DEFAULT_SAMPLES`, :data:`DEFAULT_SEED` and no swept
    parameter.
    """
    from planner.sweep.check import problem_digest

    path = getattr(problem, "path", problem)
    prob, spec = load_problem(path)
    if prob.follow_poses is not None:
        raise InvalidInput(f"{prob.path}: a sweep draws reach targets; a [follow] problem has none")
    samples = spec.samples if samples is None and spec.samples else samples or DEFAULT_SAMPLES
    seed = spec.seed if seed is None and spec.seed is not None else (DEFAULT_SEED if seed is None else seed)
    params = _params(params) if params else dict(spec.params)
    _check_cases(samples, params, len(_cases.groups(prob)))
    names = {n for _, rows in _cases.groups(prob) for n in rows}
    for row in spec.expect:
        if row not in names:
            raise InvalidInput(
                f"{prob.path}: key 'sweep.expect.{row}': no such row; rows: {', '.join(sorted(names))}"
            )
    pose = prob.target is not None and prob.target.shape == (4, 4)
    targets = draw(prob.arm, prob.q0, samples, seed=seed, pose=pose, min_distance=min_distance)
    grid = _cases.grid(prob, problem_digest(prob.path), targets, params)
    return prob, spec, samples, seed, params, grid


def _check_cases(samples, params: dict, groups: int) -> None:
    """Refuse a grid of more than :data:`MAX_CASES` cases, before anything is drawn or allocated.

    cases = samples × Π_k |values_k| × groups (the row groups: one per controller, one for the
    optimum).
    """
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise InvalidInput(f"samples must be an integer ≥ 1, got {samples!r}")
    combinations = math.prod(len(values) for values in params.values())
    cases = samples * combinations * groups
    if cases > MAX_CASES:
        raise InvalidInput(
            f"--samples {samples}: {samples} targets × {combinations} parameter combinations × {groups} "
            f"row groups make {cases:,} cases, beyond the cap of {MAX_CASES:,} per sweep"
        )


def _local_workers(workers: int | None, cases: int) -> int:
    """Return the local pool's size: ``workers`` (default: every core), at most one per case.

    Beyond :data:`MAX_WORKERS_PER_CORE` per core: InvalidInput (processes that only compete for
    the cores and the memory).
    """
    cores = os.cpu_count() or 1
    if workers is not None and workers > MAX_WORKERS_PER_CORE * cores:
        raise InvalidInput(
            f"--workers {workers}: more than {MAX_WORKERS_PER_CORE} per core ({cores} cores here); "
            "a Dask cluster (--scheduler) runs on more machines"
        )
    return max(1, min(workers or cores, cases))


def _results(todo, *, workers, scheduler, client):
    from planner.sweep import execute

    if client is not None:
        return execute.dask_results(todo, client)
    if scheduler is not None:
        return _on_scheduler(todo, scheduler)
    return execute.local_results(todo, _local_workers(workers, len(todo)))


def _on_scheduler(todo, address: str):
    """Run the cases on the Dask scheduler at ``address`` (a client opened for them)."""
    from dask.distributed import Client

    from planner.sweep import execute

    logging.getLogger("distributed").setLevel(logging.ERROR)
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InvalidInput(f"--scheduler {address}: cannot connect: {exc}") from None
    with client:
        yield from execute.dask_results(todo, client)


def run(
    problem,
    *,
    out,
    samples: int | None = None,
    seed: int | None = None,
    params=None,
    workers: int | None = None,
    scheduler: str | None = None,
    client=None,
    progress=None,
    min_distance: float = MIN_DISTANCE,
    chunk_rows: int = CHUNK_ROWS,
    flush_seconds: float = FLUSH_SECONDS,
) -> SweepResult:
    """Run the sweep of ``problem`` into the folder ``out`` and return its :class:`SweepResult`.

    ``problem`` is a problem file or a shipped problem's name.

    ``samples`` targets drawn with ``seed`` (:func:`planner.sweep.targets.draw`),
    ``params`` {key: values} (or ``["KEY=V1,V2", ...]``) swept over every combination
    (:mod:`planner.sweep.cases`); every controller of the problem and the optimum run
    on each. Runs on a local pool of ``workers`` processes (default: every core), on the
    Dask scheduler at ``scheduler`` (``"tcp://host:8786"``), or with the
    :class:`dask.distributed.Client` ``client``. ``progress(done, total, failed)`` is
    called after each case (``failed``: cases with a failed row).

    Local workers are started with forkserver (else spawn), which imports the calling
    script's main module in each worker: a script calling this with local workers (or a
    LocalCluster) needs the ``if __name__ == "__main__":`` guard.

    The folder is checked writable before any work, and created and held only once the
    arguments are valid (a refused sweep writes nothing): one sweep at a time writes into
    ``out``, another one started there meanwhile is refused
    (:func:`planner.sweep.store.holding`). Finished cases are written in chunks of at
    least ``chunk_rows`` rows, or of whatever finished within ``flush_seconds``, and on an
    interruption (Ctrl-C, or SIGTERM / SIGHUP under the ``planner`` command) before it
    propagates; so a killed sweep loses the cases in flight and at most ``flush_seconds``
    of finished ones. Cases already in ``out`` are not computed again.

    Refused before any target is drawn (InvalidInput): more than :data:`MAX_CASES` cases
    (samples × parameter combinations × row groups), more than :data:`MAX_WORKERS_PER_CORE`
    local workers per core, a seed outside [0, 2⁶³ − 1]. The local pool has at most one
    process per case to compute.
    """
    from planner.sweep.store import Store, check_out, holding

    check_out(out)
    if scheduler is not None and client is not None:
        raise InvalidInput("give a Dask scheduler address or a client, not both")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise InvalidInput(f"--workers must be an integer ≥ 1, got {workers!r}")
    if scheduler is None and client is None:
        _local_workers(workers, 1)  # refused before any work
    prob, spec, samples, seed, params, grid = prepare(
        problem, samples=samples, seed=seed, params=params, min_distance=min_distance
    )
    with holding(out) as folder:
        store = Store(folder, params)
        done = store.done()
        todo = [c for c in grid if c.id not in done]
        total, finished, failed = len(grid), len(grid) - len(todo), 0
        report = progress or (lambda done, total, failed: None)
        report(finished, total, failed)
        try:
            if todo:
                results = _results(todo, workers=workers, scheduler=scheduler, client=client)
                with contextlib.closing(results):  # its workers end here, however the loop ends
                    for _case, (rows, timing) in results:
                        store.add(rows, timing)
                        finished += 1
                        failed += any(r["status"] != "ok" for r in rows)
                        if store.due(rows=chunk_rows, seconds=flush_seconds):
                            store.flush()
                        report(finished, total, failed)
        finally:
            store.flush()
        table = store.finish([c.id for c in grid])
    failed_rows = sum(s != "ok" for s in table.column("status").to_pylist())
    return SweepResult(
        table=table,
        path=store.table_path,
        problem=prob,
        spec=spec,
        samples=samples,
        seed=seed,
        params=params,
        computed=len(todo),
        reused=len(grid) - len(todo),
        failed_rows=failed_rows,
    )
