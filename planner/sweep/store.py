"""The sweep's table on disk: Parquet chunks, resumed by case id, and the final table.

The chunks are written atomically while the sweep runs; the final table is assembled
from them.

Layout of the output folder ``DIR``:

* ``DIR/chunks/chunk-<hash>.parquet``: rows of finished cases, each chunk written to a
  temporary file and renamed into place (a reader never sees a partial chunk; ``<hash>``
  is a digest of the chunk's case ids); the folder exists while there are chunks;
* ``DIR/sweep.parquet``: the table of the whole grid, one row per (case, row name),
  sorted by case id then row name, written atomically when every case of the grid has
  its rows; the chunks it holds are then removed;
* ``DIR/timings.jsonl``: one JSON line per case computed (case id, seconds, worker), the
  only wall-clock record (it is not part of the table);
* ``DIR/.planner-sweep.lock``: the lock of the folder (:func:`holding`): one sweep at a
  time writes into ``DIR``; a second one is refused at once, with the first one's pid.

A case is *done* when its id is in ``sweep.parquet`` or in a chunk; a sweep run again
with the same arguments computes only the cases that are not. The temporary files a
killed sweep leaves (``.tmp-*``) are removed by the next sweep that holds the folder.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import os
import tempfile
import time
from collections.abc import Iterable, Iterator

import pyarrow as pa
import pyarrow.parquet as pq

from planner._atomic import FolderLock, atomic_path
from planner.errors import InvalidInput

__all__ = ["METRICS", "schema", "check_out", "holding", "Store", "LOCK"]

# metric columns and their types (planner.problems.runner's metrics of a row)
METRICS = {
    "converged": pa.bool_(),
    "time": pa.float64(),
    "duration": pa.float64(),
    "straightness": pa.float64(),
    "jerk": pa.float64(),
    "normalized_jerk": pa.float64(),
    "ldlj": pa.float64(),
    "sparc": pa.float64(),
    "gap": pa.float64(),
    "limit_margin": pa.float64(),
    "limit_hits": pa.int64(),
    "limit_violation": pa.bool_(),
    "final_error": pa.float64(),
}
TABLE = "sweep.parquet"
LOCK = ".planner-sweep.lock"
_LEFTOVERS = (".", "chunks", "plots")  # folders of DIR where a killed sweep may leave .tmp-* files
_HELD: dict[str, list] = {}  # folder → [its FolderLock, how many holders in this process]


def schema(param_keys: Iterable[str]) -> pa.Schema:
    """Return the columns of a sweep's table.

    The case (``case_id``, ``problem``, ``target_index``, target position ``x``, ``y``,
    ``z`` [m], the witness configuration ``q`` [rad], one ``param.<key>`` per swept
    parameter), the row (``group``, ``controller``, ``kind``), ``status`` ("ok" |
    "failed"), ``error`` (the failure's type and message, else null) and the
    :data:`METRICS`.
    """
    fields = [
        ("case_id", pa.string()),
        ("problem", pa.string()),
        ("target_index", pa.int64()),
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("z", pa.float64()),
        ("q", pa.list_(pa.float64())),
        *[(f"param.{k}", pa.float64()) for k in sorted(param_keys)],
        ("group", pa.string()),
        ("controller", pa.string()),
        ("kind", pa.string()),
        ("status", pa.string()),
        ("error", pa.string()),
        *METRICS.items(),
    ]
    return pa.schema(fields)


def check_out(folder) -> str:
    """Prove that a sweep can write into ``folder`` (created if missing) without creating anything.

    A probe folder is made and removed in ``folder``, or in its nearest existing parent
    when it does not exist yet. Else raises :class:`~planner.errors.InvalidInput`; returns
    the absolute path.
    """
    folder = os.path.abspath(os.fspath(folder))
    probe = folder
    while not os.path.lexists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise InvalidInput(f"--out {folder}: cannot write there: {probe} is not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".probe-", dir=probe))
    except OSError as exc:
        raise InvalidInput(f"--out {folder}: cannot write there: {exc.strerror or exc}") from None
    return folder


def _remove_leftovers(folder: str) -> None:
    """Remove the temporary files (``.tmp-*``) a killed sweep left in ``folder``."""
    for sub in _LEFTOVERS:
        for path in glob.glob(os.path.join(folder, sub, ".tmp-*")):
            with contextlib.suppress(OSError):
                os.remove(path)


@contextlib.contextmanager
def holding(folder) -> Iterator[str]:
    """Hold the sweep folder ``folder`` for this process while the block runs; yield its absolute path.

    The folder is created if missing and locked (:class:`planner._atomic.FolderLock` on
    :data:`LOCK`); re-entrant within one process. A folder another process holds raises
    :class:`~planner.errors.InvalidInput` at once (with its pid), before anything is
    written. Once held, the temporary files of a killed sweep are removed. A folder this
    call created is removed again when the block fails (a refused sweep leaves nothing).
    """
    folder = os.path.abspath(os.fspath(folder))
    key = os.path.realpath(folder)
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield folder
        finally:
            _HELD[key][1] -= 1
        return
    created = not os.path.isdir(folder)
    try:
        os.makedirs(folder, exist_ok=True)
        lock = FolderLock.acquire(os.path.join(folder, LOCK))
    except OSError as exc:
        raise InvalidInput(f"--out {folder}: cannot write there: {exc.strerror or exc}") from None
    if lock is None:
        pid = FolderLock.owner(os.path.join(folder, LOCK))
        who = f"another sweep (pid {pid})" if pid else "another sweep"
        raise InvalidInput(
            f"--out {folder}: {who} is writing into this folder; wait for it to end or give another --out"
        )
    _HELD[key] = [lock, 1]
    failed = True
    try:
        _remove_leftovers(folder)
        yield folder
        failed = False
    finally:
        del _HELD[key]
        with contextlib.suppress(OSError):
            if failed and created and os.listdir(folder) == [LOCK]:
                os.remove(lock.path)
                os.rmdir(folder)
        lock.release()


class Store:
    """The rows of one sweep in ``folder``, for the columns of :func:`schema`.

    ``folder``: an existing folder (held by :func:`holding` while rows are written);
    ``param_keys``: the swept keys.
    """

    def __init__(self, folder: str, param_keys: Iterable[str]) -> None:
        self.folder = os.path.abspath(os.fspath(folder))
        self.schema = schema(param_keys)
        self.pending: list[dict] = []
        self.timings: list[dict] = []
        self.last_flush = time.monotonic()

    @property
    def table_path(self) -> str:
        """Path of the final table ``sweep.parquet``."""
        return os.path.join(self.folder, TABLE)

    def _chunks(self) -> list[str]:
        return sorted(glob.glob(os.path.join(self.folder, "chunks", "chunk-*.parquet")))

    def _read(self, path: str) -> pa.Table | None:
        """Read the rows of one file in this sweep's columns.

        None: unreadable, or written with other columns (another sweep's).
        """
        try:
            t = pq.read_table(path)
        except (OSError, pa.ArrowException):
            return None
        if set(t.column_names) != set(self.schema.names):
            return None
        return t.select(self.schema.names).cast(self.schema)

    def done(self) -> set[str]:
        """Ids of the cases whose rows are on disk."""
        ids: set[str] = set()
        for path in [self.table_path, *self._chunks()]:
            if os.path.exists(path):
                t = self._read(path)
                if t is not None:
                    ids.update(t.column("case_id").to_pylist())
        return ids

    def add(self, rows: list[dict], timing: dict) -> None:
        """Queue the rows of one finished case (written by :meth:`flush`)."""
        self.pending.extend(rows)
        self.timings.append(timing)

    def due(self, *, rows: int, seconds: float) -> bool:
        """At least ``rows`` rows queued, or some queued for ``seconds``."""
        age = time.monotonic() - self.last_flush
        return len(self.pending) >= rows or (bool(self.pending) and age >= seconds)

    def flush(self) -> None:
        """Write the queued rows as one chunk (atomically) and their timings to the log."""
        self.last_flush = time.monotonic()
        if not self.pending:
            return
        table = pa.Table.from_pylist(self.pending, schema=self.schema)
        ids = sorted(set(table.column("case_id").to_pylist()))
        name = hashlib.sha256("\n".join(ids).encode()).hexdigest()[:20]
        with atomic_path(
            os.path.join(self.folder, "chunks", f"chunk-{name}.parquet"), suffix=".parquet"
        ) as tmp:
            pq.write_table(table, tmp)
        lines = "".join(json.dumps(t) + "\n" for t in self.timings).encode()
        fd = os.open(
            os.path.join(self.folder, "timings.jsonl"), os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644
        )
        try:  # whole lines in one write each time (a killed sweep leaves no half line)
            while lines:
                lines = lines[os.write(fd, lines) :]
        finally:
            os.close(fd)
        self.pending, self.timings = [], []

    def assemble(self, case_ids) -> pa.Table:
        """Return the table of the cases ``case_ids`` (each once), sorted by (case id, row name).

        Raises InvalidInput when some have no rows on disk.
        """
        wanted = set(case_ids)
        parts, seen = [], set()
        for path in [self.table_path, *self._chunks()]:
            if not os.path.exists(path):
                continue
            t = self._read(path)
            if t is None:
                continue
            keep = [i for i, c in enumerate(t.column("case_id").to_pylist()) if c in wanted and c not in seen]
            if keep:
                part = t.take(keep)
                parts.append(part)
                seen.update(part.column("case_id").to_pylist())
        missing = wanted - seen
        if missing:
            raise InvalidInput(f"{len(missing)} of {len(wanted)} cases have no rows in {self.folder}")
        table = pa.concat_tables(parts) if parts else self.schema.empty_table()
        return table.sort_by([("case_id", "ascending"), ("controller", "ascending")])

    def finish(self, case_ids) -> pa.Table:
        """Write ``sweep.parquet`` (atomically) with the cases ``case_ids``; return the table.

        The chunks whose cases are all in it are then removed (and ``chunks/`` when empty).
        """
        table = self.assemble(case_ids)
        with atomic_path(self.table_path, suffix=".parquet") as tmp:
            pq.write_table(table, tmp)
        wanted = set(case_ids)
        for path in self._chunks():
            t = self._read(path)
            if t is not None and set(t.column("case_id").to_pylist()) <= wanted:
                os.remove(path)
        with contextlib.suppress(OSError):
            os.rmdir(os.path.join(self.folder, "chunks"))
        return table
