"""A 12-target sweep gives the same table with 1 and 2 local worker processes and on a Dask LocalCluster.

The cluster has two worker processes, each building or loading the arm's compiled derivatives
itself.
"""

import json
import os

import pyarrow.parquet as pq
import pytest
from test_sweep import TINY

from planner.sweep import run as sweep

distributed = pytest.importorskip("dask.distributed")


# TINY with one controller (hybrid-jla): 12 targets × 2 cases
ONE_CONTROLLER = TINY.replace('[[controller]]\nname = "hybrid"\n', "")


@pytest.mark.slow  # ~36 s (a Dask LocalCluster of two processes): outside the default suite's budget
def test_the_same_table_with_1_and_2_workers_and_on_dask(tmp_path):
    problem = tmp_path / "tiny.toml"
    problem.write_text(ONE_CONTROLLER)
    params = {"vite.gamma": [0.5]}
    one = sweep(str(problem), out=tmp_path / "one", samples=12, seed=7, params=params, workers=1)
    two = sweep(str(problem), out=tmp_path / "two", samples=12, seed=7, params=params, workers=2)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        on_dask = sweep(str(problem), out=tmp_path / "dask", samples=12, seed=7, params=params, client=client)
    assert one.table.num_rows == 12 * 3  # hybrid-jla, optimal, optimal-retimed per target
    assert one.failed_rows < one.table.num_rows // 4
    assert set(one.table.column("controller").to_pylist()) == {"hybrid-jla", "optimal", "optimal-retimed"}
    assert one.table.equals(two.table)
    assert one.table.equals(on_dask.table)
    assert pq.read_table(tmp_path / "dask" / "sweep.parquet").equals(one.table)
    # the rows were computed by the cluster's processes, not this one
    log = (tmp_path / "dask" / "timings.jsonl").read_text().splitlines()
    pids = {json.loads(line)["worker"].rsplit(":", 1)[1] for line in log}
    assert len(log) == 12 * 2 and str(os.getpid()) not in pids and len(pids) == 2
