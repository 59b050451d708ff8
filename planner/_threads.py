"""One BLAS thread unless the user chose otherwise: the ``planner`` command and the test suite.

The toolkit's dense algebra is small: 3×3 rotations, 7×7 Jacobians, Schur complements and
Cholesky factors of at most a few hundred rows. For such sizes a second BLAS thread costs more
than it gives, and on a machine whose cores are busy it is far worse: the thread that waits
spins for its time slice. Measured on a 2-core machine at load 10 (NumPy 2.4 and SciPy
1.17 with the OpenBLAS 0.3 that their wheels ship; ``benchmarks/threads.md``):
``scipy.linalg.expm`` of a 3×3 matrix took 26 ms with the default two threads against 12 µs
with one, the Cholesky factor of a 300×300 matrix 160 ms against 0.38 ms, one test file
28.7 s against 6.0 s; the toolkit's whole IK and ``min_jerk`` calls stayed within ±20 %.

The runtimes read their thread count once, when NumPy first loads them, so
:func:`default_one_blas_thread` must run before ``import numpy``: the ``planner`` entry point
(:mod:`planner._entry`) and ``tests/conftest.py`` call it first. Library code that calls
small dense algebra in a loop, for a user who imported NumPy with the default count, limits
the loaded libraries for the call instead (:func:`one_blas_thread`). A user who sets any of
:data:`THREAD_VARIABLES` keeps their choice for all of them. Parallel work (``planner sweep``)
runs in processes, which inherit the setting.
"""

import contextlib
import os
from collections.abc import Iterator, MutableMapping

#: The environment variables by which OpenBLAS, OpenMP, MKL and BLIS take their thread count.
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")


def default_one_blas_thread(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Set every one of :data:`THREAD_VARIABLES` to ``"1"`` when none of them is set.

    Returns whether it set them (False: the user set at least one, and all are left as they are).
    """
    if any(name in environ for name in THREAD_VARIABLES):
        return False
    for name in THREAD_VARIABLES:
        environ[name] = "1"
    return True


_CONTROLLER: list = []  # threadpoolctl's controller, made at the first use (it lists the loaded libraries)


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Limit the BLAS libraries loaded in the process to one thread within the block (threadpoolctl).

    The libraries are listed once, at the first use; the previous counts come back after the block.
    """
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    with _CONTROLLER[0].limit(limits=1, user_api="blas"):
        yield
