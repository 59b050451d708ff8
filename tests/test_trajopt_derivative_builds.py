"""The trajectory optimizer's compiled derivatives: AVX2-encoded where the CPU runs it, the same bits.

:func:`planner.trajopt.nlp._cflags` adds :data:`planner._native.AVX2_FLAGS` (``-mavx2
-ffp-contract=off``) to the derivatives' flags where :func:`planner._native.cpu_runs_avx2`
says the CPU runs AVX2. The claim is that the values do not change: no fused multiply-add, no
reordering, only another encoding of the same IEEE operations. The truth here is the baseline
build of the same generated C, evaluated on the same inputs, compared bit for bit; and the CPU
check against the collision kernel's own compiled probe (``__builtin_cpu_supports("avx2")``).
"""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

import planner as pl
from planner._native import AVX2_FLAGS, compile_library, cpu_runs_avx2
from planner.collision import distance
from planner.trajopt import nlp

needs_compiler = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler"
)


@needs_compiler
def test_flags_follow_the_cpu():
    """AVX2's flags exactly where the compiler's ``__builtin_cpu_supports("avx2")`` says the CPU runs it.

    The probe is the collision kernel's (compiled C), independent of NumPy's table that
    :func:`planner._native.cpu_runs_avx2` reads.
    """
    generic = distance.builds()["generic"]
    if generic is None:
        pytest.skip("the collision kernel (which carries the probe) is not built here")
    avx2 = bool(generic.cd_cpu_avx2())
    assert cpu_runs_avx2() == avx2
    flags = nlp._cflags().split()
    assert flags[: len(nlp._CFLAGS.split())] == nlp._CFLAGS.split()
    assert all(flag in flags for flag in AVX2_FLAGS.split()) == avx2


@needs_compiler
def test_avx2_build_gives_the_baseline_bits(tmp_path):
    """HOAP-2's interval cost, its gradient and Hessian from both builds: equal bit for bit."""
    if not cpu_runs_avx2():
        pytest.skip("this CPU does not run AVX2: only the baseline build is used here")
    import casadi as ca

    arm = pl.robots.hoap2()
    cost, hess = nlp._interval_functions(arm)
    name = "hand_jerk_builds_test"
    generator = ca.CodeGenerator(f"{name}.c")
    for fn in (cost, hess, cost.jacobian()):
        generator.add(fn)
    generator.generate(str(tmp_path) + os.sep)
    source = os.path.join(tmp_path, f"{name}.c")
    builds = []
    for flags in (nlp._CFLAGS, f"{nlp._CFLAGS} {AVX2_FLAGS}"):
        library = compile_library(source, name, flags=flags)
        assert library is not None
        builds.append([ca.external(fn.name(), library) for fn in (cost, hess, cost.jacobian())])
    rng = np.random.default_rng(7)
    for _ in range(50):
        inputs = {
            fn_name: [rng.uniform(-2.0, 2.0, fn.sparsity_in(i).shape) for i in range(fn.n_in())]
            for fn_name, fn in (("cost", cost), ("hess", hess), ("jac", cost.jacobian()))
        }
        for k, key in enumerate(("cost", "hess", "jac")):
            base = [np.array(out) for out in _outputs(builds[0][k], inputs[key])]
            wide = [np.array(out) for out in _outputs(builds[1][k], inputs[key])]
            for a, b in zip(base, wide, strict=True):
                assert np.all(np.isfinite(a))
                assert a.tobytes() == b.tobytes()


def _outputs(fn, args) -> list:
    """Return fn's outputs at args as dense arrays."""
    out = fn.call([np.asarray(a, dtype=float) for a in args])
    return [np.asarray(o.full() if hasattr(o, "full") else o) for o in out]
