"""Build step for the hand-written C kernels (everything else is in pyproject.toml).

The searches of the closed-form IKs (``planner/ik/armar/theta1_search.c``,
``planner/ik/panda/q7_search.c``, ``planner/ik/srs/srs_search.c``), the bounded
Levenberg–Marquardt of the numeric IK (``planner/ik/numeric_lm.c``) and the proxy distances of
the collision model (``planner/collision/distance.c``) and the collision rows of the controller
(``planner/control/damper_kernel.c``) and the banded solves of the hand-cost Newton run
(``planner/trajopt/band_solve.c``) are built into the package as plain
shared libraries (``_<name>*.so`` beside the source, loaded
with ctypes by :func:`planner._native.load_library`), so a wheel carries them and a
machine without a C compiler at run time still runs the compiled paths. Each library also gets
``<name>_source_sha256()`` (``planner/_build_hash.c``), the SHA-256 of the source it was
built from: the loader compares it with the installed source and ignores a library built
from another version of it. The extensions are optional: where no compiler is available at
build time the install still succeeds, and the toolkit compiles them at first use, or runs
their Python implementations (with a warning).
"""

import hashlib
import platform

from setuptools import Extension, setup

# Each kernel with its compiler flags (the ones its loader compiles with at first use), as one
# string that is split on white space like the loader's.
KERNELS = {
    "planner/ik/armar/theta1_search.c": "-O2",
    "planner/ik/panda/q7_search.c": "-O2",
    "planner/ik/srs/srs_search.c": "-O2",
    "planner/ik/numeric_lm.c": "-O2",
    "planner/collision/distance.c": "-O3",
    "planner/control/damper_kernel.c": "-O2",
    "planner/trajopt/band_solve.c": "-O3 -ffp-contract=off",
}


# Kernels built a second time, under another name, for x86-64 CPUs with AVX2: the loader takes
# that build where the CPU runs it (planner/collision/distance.py, builds); flags as its loader's.
AVX2_BUILDS = {
    "planner/collision/distance.c": ("distance_avx2", "-O3 -mavx2 -ffp-contract=off"),
    "planner/trajopt/band_solve.c": ("band_solve_avx2", "-O3 -mavx2 -ffp-contract=off"),
}


def kernel(source: str, flags: str, name: str | None = None) -> Extension:
    folder, file = source.rsplit("/", 1)
    name = name or file[: -len(".c")]
    with open(source, "rb") as fh:
        digest = hashlib.sha256(fh.read()).hexdigest()
    return Extension(
        f"{folder.replace('/', '.')}._{name}",
        sources=[source, "planner/_build_hash.c"],
        extra_compile_args=[*flags.split(), "-fno-math-errno"],
        define_macros=[
            ("PLANNER_SOURCE_SHA256", f'"{digest}"'),
            ("PLANNER_HASH_FUNCTION", f"{name}_source_sha256"),
        ],
        optional=True,
    )


extensions = [kernel(source, flags) for source, flags in KERNELS.items()]
if platform.machine().lower() in ("x86_64", "amd64"):
    extensions += [kernel(source, flags, name) for source, (name, flags) in AVX2_BUILDS.items()]
setup(ext_modules=extensions)
