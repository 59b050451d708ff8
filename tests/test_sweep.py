"""planner.sweep: targets, case ids, rows against a full run of the problem, failures as rows.

Also the [sweep] quantile checks, the CLI, and an interrupted sweep resumed to the same table
(SIGINT, SIGTERM, SIGHUP and SIGKILL), with no process left behind; stale temporary files removed;
one sweep at a time in a folder.
"""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import process_group
import pyarrow.parquet as pq
import pytest
from conftest import HOAP2_REACH

import planner as pl
from planner import cli
from planner.sweep import cases, check, execute, prepare, targets
from planner.sweep import run as sweep

# HOAP-2 (4 joints), two controllers, a short horizon and a coarse optimum: cheap cases.
TINY = (
    """
name = "tiny"
"""
    + HOAP2_REACH
    + """[vite]
alpha = 0.08
beta = 0.03
dt = 0.02
steps = 120
[[controller]]
name = "hybrid"
[[controller]]
name = "hybrid-jla"
[limits]
v_max = 3.0
a_max = 20.0
[optimizer]
knots = 12
reference = "hybrid-jla"
"""
)


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return str(path)


SAMPLES = 8  # the interrupted sweep's targets


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted sweep of TINY (1 worker) and its problem file."""
    folder = tmp_path_factory.mktemp("reference")
    path = folder / "tiny.toml"
    path.write_text(TINY)
    return str(path), sweep(str(path), out=folder / "out", samples=SAMPLES, workers=1).table


def _keys(table):
    return list(zip(table.column("case_id").to_pylist(), table.column("controller").to_pylist(), strict=True))


# -- targets ----------------------------------------------------------------------------
def test_targets_are_forward_kinematics_of_in_limit_configurations():
    arm = pl.robots.hoap2()
    q0 = np.radians([10.0, 15.0, 0.0, 30.0])
    drawn = targets.draw(arm, q0, 50, seed=3, min_distance=0.05)
    start = arm.position(q0)
    for t in drawn:
        q = np.array(t.q)
        assert np.all(q >= arm.lower) and np.all(q <= arm.upper)
        np.testing.assert_allclose(t.position, pl.robots.hoap2().fk(q)[:3, 3], atol=1e-12)
        assert np.linalg.norm(np.array(t.position) - start) >= 0.05
    assert [t.index for t in drawn] == list(range(50))
    # seeded: the same seed gives the same targets, more samples extend them
    again = targets.draw(arm, q0, 60, seed=3, min_distance=0.05)
    assert again[:50] == drawn
    assert targets.draw(arm, q0, 50, seed=4, min_distance=0.05) != drawn
    # uniform over the joint box: every joint's samples spread over its range
    Q = np.array([t.q for t in targets.draw(arm, q0, 400, seed=0)])
    frac = (Q - arm.lower) / (arm.upper - arm.lower)
    assert np.all(frac.min(axis=0) < 0.05) and np.all(frac.max(axis=0) > 0.95)


def test_case_ids_are_content_hashes(tiny):
    prob, _, _, _, _, grid = prepare(tiny, samples=3, seed=0, params={"vite.gamma": [0.5, 1.0]})
    assert len(grid) == 3 * 2 * 3  # targets × gamma values × (2 controllers + optimum)
    assert len({c.id for c in grid}) == len(grid)
    # the same cases whatever the order of the swept values
    other = prepare(tiny, samples=3, seed=0, params={"vite.gamma": [1.0, 0.5]})[5]
    assert {c.id for c in other} == {c.id for c in grid}
    # the id follows the content: another target, gain or file gives another id
    c = grid[0]
    moved = dataclasses.replace(c.target, position=(c.target.position[0] + 1e-12, *c.target.position[1:]))
    assert cases.case_id(c.digest, c.overrides, moved, c.group, c.code) != c.id
    assert cases.case_id(c.digest, (("vite.gamma", 0.7),), c.target, c.group, c.code) != c.id
    assert cases.case_id("0" * 64, c.overrides, c.target, c.group, c.code) != c.id
    assert cases.case_id(c.digest, c.overrides, c.target, c.group, "0" * 24) != c.id  # other code
    assert cases.case_id(c.digest, c.overrides, c.target, c.group, c.code) == c.id
    assert c.code == cases.code_digest()
    # a worker with other library versions refuses the case (no row: its id would be wrong)
    assert "casadi=" in c.versions and c.versions == cases.versions()
    with pytest.raises(pl.InvalidInput, match="other versions"):
        execute.run_case(dataclasses.replace(c, versions=c.versions.replace("casadi=", "casadi=0")))
    optimal = [x for x in grid if x.group == "optimal"][0]
    assert optimal.rows == ("optimal", "optimal-retimed")


@pytest.mark.parametrize(
    "param, message",
    [
        ("vite.nope=1", "unknown parameter"),
        ("vite.gamma", "expected KEY=V1"),
        ("vite.gamma=1,x", "not a number"),
        ("vite.steps=10.5", "not an integer"),
        ("vite.gamma=1,1", "given twice"),
        ("vite.alpha=3", "controller"),
    ],
)
def test_bad_params_are_refused_before_work(tiny, param, message):
    with pytest.raises(pl.InvalidInput, match=message):
        prepare(tiny, samples=2, params=[param])


HUGE = [  # (arguments, message): each refused at once, before a target is drawn
    (["--samples", "1000000000"], "3,000,000,000 cases, beyond the cap"),
    (["--samples", "400000"], "1,200,000 cases, beyond the cap"),  # just over: 4e5 × 3 row groups
    (["--samples", "40000", "--param", "vite.gamma=1,2,3,4,5,6,7,8,9,10"], "1,200,000 cases"),
    (["--samples", "1", "--workers", "100000"], "--workers 100000: more than 4 per core"),
    (["--samples", "1", "--seed", str(2**63)], f"≤ {2**63 - 1}"),
]


@pytest.mark.parametrize(("args", "message"), HUGE, ids=[" ".join(a) for a, _ in HUGE])
def test_a_sweep_too_large_is_refused_at_once_and_writes_nothing(tiny, tmp_path, capsys, args, message):
    """Targets × combinations × row groups over MAX_CASES, a pool of 10⁵ processes, a seed past int64.

    Found held out: ``--samples 1000000000`` drew targets for minutes (about 0.35 kB each, a third
    of a terabyte in the end), ``--workers 100000`` started a process per queued case, and a seed
    of 2⁶³ was taken where every other seed of the toolkit stops at 2⁶³ − 1. The message gives the
    count, which is known before a target is drawn.
    """
    out = tmp_path / "o"
    assert cli.main(["sweep", tiny, *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("planner: error: ") and message in err[0], err
    assert not out.exists()


def test_a_pool_is_never_larger_than_its_cases(monkeypatch):
    """``--workers 8`` for 2 cases starts 2 processes; the default is every core, as documented."""
    from planner import sweep as sweep_package

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert sweep_package._local_workers(8, 2) == 2
    assert sweep_package._local_workers(None, 100) == 2
    assert sweep_package._local_workers(3, 100) == 3
    with pytest.raises(pl.InvalidInput, match="more than 4 per core"):
        sweep_package._local_workers(9, 100)


# -- rows -------------------------------------------------------------------------------
def test_rows_equal_a_full_run_of_the_problem_on_the_same_target(tiny):
    """Each case's rows (computed group by group) carry the metrics that planner.problems.run gives.

    The same metrics for the same target with every controller and the baseline, gaps included.
    """
    prob, _, _, _, _, grid = prepare(tiny, samples=2, seed=5, params={"vite.gamma": [0.6]})
    first = grid[0].target
    by_row = {}
    for case in (c for c in grid if c.target == first):
        rows, timing = execute.run_case(case)
        assert timing["case_id"] == case.id and timing["seconds"] > 0
        by_row.update({r["controller"]: r for r in rows})
    p = cases.apply(prob, (("vite.gamma", 0.6),))
    full = pl.problems.run(dataclasses.replace(p, target=np.array(first.position), expect={}))
    assert set(by_row) == set(full.rows)
    for name, row in full.rows.items():
        got = by_row[name]
        assert got["status"] == "ok", got["error"]
        for key in ("converged", "duration", "jerk", "ldlj", "sparc", "gap", "limit_margin", "limit_hits"):
            want = row.metrics[key]
            assert got[key] == pytest.approx(want, rel=1e-9, abs=1e-12), (name, key)
        assert (got["x"], got["y"], got["z"]) == first.position
    # the target really is the hand's goal: the optimum ends there
    np.testing.assert_allclose(full.rows["optimal"].traj.x[-1], first.position, atol=1e-6)


def test_a_failed_case_is_a_row_with_its_error(tiny, monkeypatch):
    grid = prepare(tiny, samples=1, seed=0)[5]

    def fails(case, problem):
        raise pl.SolverError("IPOPT gave up (test)")

    monkeypatch.setattr(execute, "_group_rows", fails)
    rows, _ = execute.run_case(next(c for c in grid if c.group == "optimal"))
    assert [r["controller"] for r in rows] == ["optimal", "optimal-retimed"]
    for r in rows:
        assert r["status"] == "failed" and r["error"] == "SolverError: IPOPT gave up (test)"
        assert r["gap"] is None and r["x"] == grid[0].target.position[0]


# -- the [sweep] table and --check ------------------------------------------------------
def _with_sweep(tiny, expect: str) -> str:
    path = tiny.replace(".toml", "_sweep.toml")
    text = open(tiny).read() + "\n[sweep]\nsamples = 3\nseed = 2\n[sweep.params]\nvite.gamma = [0.5, 1.0]\n"
    with open(path, "w") as fh:
        fh.write(text + expect)
    return path


def test_a_sweep_table_loads_the_same_problem(tiny):
    path = _with_sweep(tiny, "[sweep.expect.hybrid]\nmedian = 1.0\n")
    loaded = pl.problems.load(path)  # the problem loader accepts [sweep] and leaves it to the sweep's
    prob, spec = check.load_problem(path)
    plain = pl.problems.load(tiny)
    assert loaded.controllers == plain.controllers
    assert prob.path == path and prob.name == plain.name
    np.testing.assert_array_equal(prob.q0, plain.q0)
    assert prob.controllers == plain.controllers and prob.optimizer == plain.optimizer
    assert (spec.samples, spec.seed, spec.params) == (3, 2, {"vite.gamma": (0.5, 1.0)})
    assert spec.expect["hybrid"]["quantiles"] == {0.5: 1.0}
    assert not [f for f in os.listdir(os.path.dirname(path)) if f.startswith(".")]  # nothing written


@pytest.mark.parametrize(
    "expect, message",
    [
        ("[sweep.expect.nope]\nmedian = 1.0\n", "no such row"),
        ("[sweep.expect.hybrid]\np100 = 1.0\n", "unknown key"),
        ("[sweep.expect.hybrid]\nmedian = 1.0\np50 = 2.0\n", "twice"),
        ("[sweep.expect.hybrid]\nrtol = -1\n", "≥ 0"),
    ],
)
def test_bad_sweep_tables_are_refused(tiny, expect, message):
    with pytest.raises(pl.InvalidInput, match=message):
        prepare(_with_sweep(tiny, expect))


def test_check_holds_a_sweep_to_its_quantiles(tiny, tmp_path, capsys):
    """The quantiles are NumPy's of the table's gaps: expectations at the measured values pass.

    Ones 30 % off fail (exit 1 with --check).
    """
    path = _with_sweep(tiny, "")
    res = sweep(path, out=tmp_path / "a", workers=1)
    assert res.samples == 3 and res.seed == 2 and res.table.num_rows == 3 * 2 * 4
    gaps = {}
    for r in res.table.to_pylist():
        if r["status"] == "ok":
            gaps.setdefault(r["controller"], []).append(r["gap"])
    med, p90 = float(np.median(gaps["hybrid-jla"])), float(np.percentile(gaps["hybrid-jla"], 90))
    good = _with_sweep(tiny, f"[sweep.expect.hybrid-jla]\nmedian = {med!r}\np90 = {p90!r}\nrtol = 0.01\n")
    assert cli.main(["sweep", good, "--out", str(tmp_path / "a"), "--check"]) == 0
    out = capsys.readouterr()
    assert "every [sweep.expect] quantile is met" in out.out and "0 cases computed" in out.out
    bad = _with_sweep(tiny, f"[sweep.expect.hybrid-jla]\nmedian = {1.3 * med!r}\nrtol = 0.1\natol = 0\n")
    assert cli.main(["sweep", bad, "--out", str(tmp_path / "a"), "--check"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("planner: 1 sweep expectation(s) not met: tiny/hybrid-jla: gap median")
    assert len(err.splitlines()) == 1


def test_cli_errors_are_one_line_before_work(tiny, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli.main(["sweep", tiny, "--out", str(blocker / "x")]) == 2
    assert cli.main(["sweep", tiny, "--out", str(tmp_path / "o"), "--param", "vite.gamma=a"]) == 2
    assert cli.main(["sweep", tiny, "--out", str(tmp_path / "o"), "--check"]) == 2  # no [sweep.expect]
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("planner: error: ") for line in err)
    assert not os.path.exists(tmp_path / "o")  # a refused sweep writes nothing, not even chunks/
    with pytest.raises(SystemExit) as exc:
        cli.main(["sweep", tiny, "--workers", "2", "--scheduler", "tcp://x:1"])
    assert exc.value.code == 2


# -- interrupted and resumed ------------------------------------------------------------
def _start(tiny, out, samples):
    cmd = [sys.executable, "-m", "planner.cli", "sweep", tiny, "--samples", str(samples)]
    cmd += ["--workers", "1", "--chunk-rows", "3", "--out", str(out)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def _wait_for_chunks(out, proc, count):
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        chunks = os.listdir(out / "chunks") if (out / "chunks").is_dir() else []
        if len([c for c in chunks if c.endswith(".parquet") and not c.startswith(".")]) >= count:
            return
        time.sleep(0.05)
    raise AssertionError("the sweep wrote no chunks in time")


def _stop(proc, sig, *, group: bool = False):
    """Send ``sig`` to the sweep (or its whole process group); return (exit code, processes left)."""
    try:
        (os.killpg if group else os.kill)(proc.pid, sig)
        code = proc.wait(timeout=30)
        left = process_group.wait_until_gone(proc.pid) if os.path.isdir("/proc") else []
    finally:  # a safety net: nothing of the sweep's session survives the test
        process_group.kill_group(proc.pid)
        proc.wait(timeout=30)
    return code, left


def _said(proc, sig) -> bool:
    """The sweep printed the one line of an interrupt by ``sig`` and nothing else on stderr."""
    name = "" if sig == signal.SIGINT else f" ({signal.Signals(sig).name})"
    return proc.stderr.read().decode().strip() == f"planner: interrupted{name}"


def _temporary(out) -> list[str]:
    folders = [out, out / "chunks"]
    return [f for d in folders if d.is_dir() for f in os.listdir(d) if f.startswith(".tmp-")]


@pytest.mark.parametrize(
    "sig",
    # SIGINT takes the road SIGTERM takes (the handler raises SIGINT in turn): slow-only
    [pytest.param(signal.SIGINT, marks=pytest.mark.slow), signal.SIGTERM, signal.SIGKILL],
    ids=lambda s: s.name,
)
def test_an_interrupted_sweep_resumes_to_the_same_table(reference, tmp_path, sig):
    """Stopped after two chunks of three rows, then run again: only the missing cases are computed.

    SIGINT (Ctrl-C) and SIGTERM (``kill``): exit 128 + the signal's number and one line. SIGKILL:
    no chance to flush. After each, no process of the sweep's group is left (its forkserver, pool
    worker and resource tracker end with it, within seconds), and the rerun's table equals the
    uninterrupted one, no row twice.
    """
    tiny, reference = reference
    samples = SAMPLES
    out = tmp_path / "run"
    proc = _start(tiny, out, samples)
    try:
        _wait_for_chunks(out, proc, 2)
    finally:
        code, left = _stop(proc, sig)
    assert left == [], f"left behind by the sweep: {left}"
    if sig == signal.SIGKILL:
        assert code == -signal.SIGKILL
    else:
        assert code == 128 + sig and _said(proc, sig)
        assert _temporary(out) == []
    assert not (out / "sweep.parquet").exists()
    from planner.sweep.store import Store

    done = Store(out, {}).done()
    total = samples * 3
    assert 0 < len(done) < total
    resumed = sweep(tiny, out=out, samples=samples, workers=1)
    assert resumed.computed == total - len(done) and resumed.reused == len(done)
    assert resumed.table.equals(reference)
    assert len(set(_keys(resumed.table))) == resumed.table.num_rows  # no row twice
    assert pq.read_table(out / "sweep.parquet").equals(reference)
    assert not (out / "chunks").exists()  # every chunk is in the table now


@pytest.mark.parametrize(
    ("sig", "group"),
    [(signal.SIGHUP, False), (signal.SIGHUP, True), (signal.SIGTERM, True)],
    ids=["SIGHUP", "SIGHUP-to-the-group", "SIGTERM-to-the-group"],
)
def test_hangup_and_group_sigterm_leave_no_process_and_no_temporary_file(tiny, tmp_path, sig, group):
    """SIGHUP (to the sweep, or to its group: a closing terminal), SIGTERM to the group (systemd).

    The workers ignore both and the sweep ends them: exit 128 + the signal's number, one line, no
    process of the group left, no temporary file, the finished cases on disk. A SIGHUP to the group
    killed multiprocessing's resource tracker (it ignores only SIGINT and SIGTERM), and the
    pool's cleanup relaunched it: a warning and KeyError tracebacks on stderr (held-out run,
    2 of 4 tries); it is now started with SIGHUP blocked.
    """
    out = tmp_path / "run"
    proc = _start(tiny, out, SAMPLES)
    try:
        _wait_for_chunks(out, proc, 1)
    finally:
        code, left = _stop(proc, sig, group=group)
    assert left == [], f"left behind by the sweep: {left}"
    assert code == 128 + sig and _said(proc, sig)
    assert _temporary(out) == []
    from planner.sweep.store import Store

    assert len(Store(out, {}).done()) > 0


def test_a_killed_sweeps_temporary_files_are_removed_by_the_next(tiny, tmp_path):
    """The half-written chunk and table a SIGKILL leaves (``.tmp-*``) go; other files stay."""
    out = tmp_path / "run"
    (out / "chunks").mkdir(parents=True)
    left = [out / "chunks" / ".tmp-a1b2c3.parquet", out / ".tmp-d4e5f6.parquet"]
    for path in left:
        path.write_bytes(b"PAR1 half a file")
    (out / "notes.txt").write_text("not the sweep's\n")
    result = sweep(tiny, out=out, samples=1, workers=1)
    assert result.computed == 3 and not any(p.exists() for p in left)
    assert sorted(os.listdir(out)) == [".planner-sweep.lock", "notes.txt", "sweep.parquet", "timings.jsonl"]


HOLD = """
import sys
from planner._atomic import FolderLock
lock = FolderLock.acquire(sys.argv[1])
print("held" if lock else "busy", flush=True)
sys.stdin.read()
"""


def test_a_folder_another_sweep_holds_is_refused_at_once(tiny, tmp_path, capsys):
    """While another process holds the folder's lock: one line naming it, exit 2, nothing written."""
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out / ".planner-sweep.lock")],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        assert cli.main(["sweep", tiny, "--samples", "1", "--workers", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and f"another sweep (pid {holder.pid}) is writing into this folder" in err[0]
        assert sorted(os.listdir(out)) == [".planner-sweep.lock"]
        with pytest.raises(pl.InvalidInput, match="another sweep"):
            sweep(tiny, out=out, samples=1, workers=1)
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    assert sweep(tiny, out=out, samples=1, workers=1).computed == 3  # released with its process


def test_two_sweeps_into_one_folder_compute_each_case_once(reference, tmp_path):
    """Started together: one computes, the other is refused (or, if it came late, reuses every case).

    Either way every case is computed once: one timing line per case, none twice, and the table
    is the uninterrupted one.
    """
    tiny, reference = reference
    out = tmp_path / "run"
    procs = [_start(tiny, out, SAMPLES) for _ in range(2)]
    try:
        results = [(p.wait(timeout=300), p.stdout.read().decode(), p.stderr.read().decode()) for p in procs]
    finally:
        for p in procs:
            process_group.kill_group(p.pid)
            p.wait(timeout=30)
    codes = sorted(code for code, _, _ in results)
    refused = [err for code, _, err in results if code != 0]
    assert codes in ([0, 0], [0, 2]), results
    if refused:
        assert len(refused[0].splitlines()) == 1 and "another sweep (pid " in refused[0]
    else:  # the second one started after the first had finished
        assert any(f"(0 cases computed, {SAMPLES * 3} reused" in o for _, o, _ in results), results
    ids = [json.loads(line)["case_id"] for line in (out / "timings.jsonl").read_text().splitlines()]
    assert len(ids) == len(set(ids)) == SAMPLES * 3
    assert pq.read_table(out / "sweep.parquet").equals(reference)
