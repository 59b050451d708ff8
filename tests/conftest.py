"""Shared fixtures: the ARMAR arm of Table I, its closed-form IK, and real robots' URDFs.

A module may override the ARMAR fixtures. The URDFs come from the ``example-robot-data`` package
(the ``robots`` extra).
"""

import importlib.metadata
import math
import os
import signal

from planner._threads import default_one_blas_thread

default_one_blas_thread()  # before NumPy loads its BLAS: one thread, as the command takes


import numpy as np
import pytest
from hypothesis import HealthCheck, settings

import planner as pl


def _import_every_module() -> None:
    """Import every module of ``planner`` (not the compiled kernels, loaded by ctypes).

    Hypothesis draws some values from the constants of the local modules in ``sys.modules``, so
    without this a test's cases depended on which test files ran before it (a case of
    tests/test_ik_srs_rounded.py was drawn only after tests/test_ik_near*.py). With every module
    loaded first, each test draws the same cases alone, in any order, and in the whole suite.
    """
    import importlib
    import pkgutil

    for info in pkgutil.walk_packages(pl.__path__, "planner."):
        spec = info.module_finder.find_spec(info.name, None)
        if spec is not None and spec.origin is not None and spec.origin.endswith(".py"):
            importlib.import_module(info.name)


_import_every_module()

# The property tests draw the same cases on every run, as a regression suite should (a red run
# is a change of the code, not of the draw); PLANNER_HYPOTHESIS=explore draws new cases.
settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile("explore" if os.environ.get("PLANNER_HYPOTHESIS") == "explore" else "repeatable")


def pytest_collection_finish(session) -> None:
    """Start the collected modules' early work: each module's ``start_early()``, once.

    A module whose test waits on a child process (the API fuzz, ~40 s) starts it here, so that
    it runs on the machine's other core beside the tests before it; ``stop_early()`` ends it
    at the session's end (:func:`pytest_sessionfinish`). Not in a pytest-xdist worker: each
    worker collects every test, and only the one that runs it should start the work.
    """
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    for module in {id(m): m for m in (getattr(item, "module", None) for item in session.items) if m}.values():
        start = getattr(module, "start_early", None)
        if callable(start):
            start()
            _EARLY.append(module)


def pytest_sessionfinish(session, exitstatus) -> None:
    """End the early work that no test waited for (:func:`pytest_collection_finish`)."""
    while _EARLY:
        _EARLY.pop().stop_early()


_EARLY: list = []

#: The arm, start and target of a small HOAP-2 hand-position reach (4 joints): the sections
#: that the tests' own problem files share (each adds its name, [vite], controllers, ...).
HOAP2_REACH = """[robot]
kind = "hoap2"
[start]
q_deg = [10.0, 15.0, 0.0, 30.0]
[target]
position = [0.14, 0.03, -0.03]
"""

#: The Franka Panda's "ready" posture, used as the start of reaches on it.
PANDA_READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


@pytest.fixture(autouse=True, scope="session")
def _sigint_not_ignored():
    """Give the test process Python's own SIGINT handler where it starts with SIGINT ignored.

    A test run started as a background job of a non-interactive shell (``cmd &`` in a script,
    as a CI step may be) inherits SIGINT ignored (POSIX: SigIgn 0x6 here), and Python then
    installs no handler of its own: in such a run (two workers, 2270 tests) the signal tests'
    own SIGINTs were lost (``signal.raise_signal`` did nothing: a zip member's close was not
    interrupted) and a child they started inherited the ignored SIGINT (an IPOPT solve that
    was to be interrupted ran to the test's 300 s timeout). Each test process (the xdist
    workers too) runs as an interactive ``python -m pytest`` would.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield


def derandomized(examples: int) -> settings:
    """Return the Hypothesis settings of the property tests over the IK families.

    ``examples`` cases, the same ones on every run (derandomized), no deadline, function-scoped
    fixtures allowed (they hold arms that do not change between examples).
    """
    return settings(
        max_examples=examples,
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
    )


def dense_min(ik, T, q_ref, lo: float, hi: float, n: int) -> float:
    """Return min ‖x − q_ref‖ over the verified solutions x of T at n parameter values.

    The values are evenly spaced in [lo, hi] (the redundancy parameter of ``ik.solve_batch``);
    inf when none of them has a solution.
    """
    q, ok = ik.solve_batch(np.repeat(np.asarray(T)[None], n, axis=0), np.linspace(lo, hi, n))
    return float(np.linalg.norm(q[ok] - q_ref, axis=1).min()) if ok.any() else math.inf


def _data_file(package: str, relative: str) -> str:
    """Path of a file of the data ``package`` (planner.problems.files.DATA_PACKAGES), or skip.

    The packages are wheels of data without a Python module: their files are found through
    their installed metadata, as the problem loader finds them.
    """
    from planner.problems.files import DATA_PACKAGES

    try:
        dist = importlib.metadata.distribution(package)
    except importlib.metadata.PackageNotFoundError:
        pytest.skip(f"{package} is not installed (pip install '.[robots]')")
    path = os.fspath(dist.locate_file(f"{DATA_PACKAGES[package]}/{relative}"))
    if not os.path.isfile(path):
        pytest.skip(f"{package} {dist.version} has no {relative}")
    return path


def robot_urdf(relative: str) -> str:
    """Path of a URDF of example-robot-data (``robots/<relative>``), or skip the test.

    e.g. ``robot_urdf("panda_description/urdf/panda.urdf")``.
    """
    return _data_file("example-robot-data", relative)


def rtb_urdf(relative: str) -> str:
    """Path of a URDF of rtb-data (``rtbdata/<relative>``), or skip the test."""
    return _data_file("rtb-data", relative)


def load_shipped(name: str):
    """``planner.problems.load(name)``, or skip the test when the problem's URDF is not installed.

    The test is skipped when the URDF is in a data package that is not installed (the ``robots``
    extra).
    """
    from planner.problems.files import MissingDataPackage

    try:
        return pl.problems.load(name)
    except MissingDataPackage as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def arm():
    return pl.robots.armar7()


@pytest.fixture(scope="module")
def ik(arm):
    return pl.ik.ArmarIK(arm)


@pytest.fixture(scope="module")
def panda():
    """The Franka Panda (example-robot-data's panda.urdf), tip ``panda_hand``."""
    return pl.robots.from_urdf(robot_urdf("panda_description/urdf/panda.urdf"), tip="panda_hand")


@pytest.fixture(scope="module")
def ur5():
    """The UR5 (example-robot-data's ur5_robot.urdf), tip ``tool0``."""
    return pl.robots.from_urdf(robot_urdf("ur_description/urdf/ur5_robot.urdf"), tip="tool0")


@pytest.fixture(scope="module")
def z1():
    """The Unitree Z1 (example-robot-data's z1.urdf), tip ``link06``."""
    return pl.robots.from_urdf(robot_urdf("z1_description/urdf/z1.urdf"), tip="link06")


@pytest.fixture(scope="module")
def iiwa14():
    """The KUKA LBR iiwa 14 R820 (rtb-data's lbr_iiwa_14_r820.urdf), tip ``tool0``."""
    path = rtb_urdf("xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf")
    return pl.robots.from_urdf(path, tip="tool0")
