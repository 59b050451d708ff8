"""One BLAS thread by default in the ``planner`` command and the tests (planner._threads).

The truth is the runtime's own count, as threadpoolctl reads it from the loaded OpenBLAS, not
the environment variable the code sets.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from planner._threads import THREAD_VARIABLES, default_one_blas_thread, one_blas_thread

ROOT = Path(__file__).resolve().parent.parent

#: Runs the command's entry point (``planner --version``, which loads no NumPy), then loads NumPy
#: and prints the BLAS libraries' thread counts.
ENTRY_THEN_NUMPY = """
import json, sys, planner._entry as e
sys.argv = ["planner", "--version"]
try:
    e.main()
except SystemExit:
    pass
import numpy, threadpoolctl
info = threadpoolctl.threadpool_info()
print(json.dumps([i["num_threads"] for i in info if i["user_api"] == "blas"]))
"""


def _blas_threads(extra_env: dict[str, str]) -> list[int]:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    env |= {"PYTHONPATH": str(ROOT), **extra_env}
    run = subprocess.run(
        [sys.executable, "-c", ENTRY_THEN_NUMPY], capture_output=True, text=True, timeout=120, env=env
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.splitlines()[-1])


def test_every_variable_is_set_when_none_is():
    environ: dict[str, str] = {"PATH": "/bin"}
    assert default_one_blas_thread(environ)
    assert environ == {"PATH": "/bin", **dict.fromkeys(THREAD_VARIABLES, "1")}


@pytest.mark.parametrize("name", THREAD_VARIABLES)
def test_a_users_choice_of_any_variable_leaves_all_of_them(name):
    environ = {name: "3"}
    assert not default_one_blas_thread(environ)
    assert environ == {name: "3"}


def test_the_command_runs_numpy_on_one_blas_thread():
    counts = _blas_threads({})
    assert counts and all(n == 1 for n in counts), counts


def test_the_users_count_reaches_the_runtime():
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one CPU: a count of 2 cannot be told apart from the runtime's own cap")
    counts = _blas_threads({"OPENBLAS_NUM_THREADS": "2"})
    assert counts and all(n == 2 for n in counts), counts


def test_one_blas_thread_limits_the_loaded_libraries_within_the_block():
    import numpy as np
    from threadpoolctl import threadpool_info, threadpool_limits

    def counts():
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

    np.linalg.cholesky(np.eye(3))  # NumPy's BLAS loaded
    with threadpool_limits(2, user_api="blas"):  # conftest's count is 1: start from 2
        outside = counts()
        with one_blas_thread():
            inside = counts()
        after = counts()
    assert inside and all(n == 1 for n in inside), inside
    assert after == outside and any(n == 2 for n in outside), (outside, after)
