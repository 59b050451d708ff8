"""The compiled ``cd_signed_distances`` alone: paired CPU times of two versions of distance.c.

    python benchmarks/collision_driver.py [--other OLD/distance.c] [--proxy own|given]
                                          [--avx2] [--rounds 5] [--keep DIR]

For the first scene of each of the 7 scenarios (tests/data/mbm), the model's kernel inputs and
1000 seeded random in-limit configurations (and 1000 along a motion) are written to a file;
``collision_driver.c`` is compiled against this tree's ``planner/collision/distance.c`` (and,
with ``--other``, against another version of it) with the kernel's flags (``--avx2``: those of
its AVX2 build, the one the loader takes where the CPU runs AVX2), and each driver prints the
median CPU time of one call [µs] (no Python in the loop). With ``--other`` the two run
alternately ``--rounds`` times and the median of the per-round ratios (this / other) is printed.
``--keep DIR`` keeps the files, e.g. for instruction counts::

    valgrind --tool=callgrind --toggle-collect=cd_signed_distances DIR/driver DIR/MODEL.bin run
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import planner as pl
from planner.collision import CollisionModel, Scene
from planner.collision.distance import _FLAGS, AVX2_FLAGS, _Model

HERE = Path(__file__).resolve().parent
MBM = HERE.parent / "tests" / "data" / "mbm" / "panda"


def write_model(cm: CollisionModel, path: Path, seed: int) -> None:
    """Write the kernel's Model arrays (field by field) and the configurations for the driver."""
    layout = cm.kernel.layout
    rng = np.random.default_rng(seed)
    Q = rng.uniform(cm.arm.lower, cm.arm.upper, size=(1000, cm.arm.n))
    ends = rng.uniform(cm.arm.lower, cm.arm.upper, size=(11, cm.arm.n))
    t = np.linspace(0, 1, 100, endpoint=False)[:, None]
    motion = np.vstack([a + t * (b - a) for a, b in zip(ends[:-1], ends[1:], strict=True)])
    with open(path, "wb") as fh:
        for name, kind in _Model._fields_:
            if kind is _Model._i:
                fh.write(struct.pack("<q", int(getattr(layout.struct, name))))
            else:
                data = np.ascontiguousarray(getattr(layout, name)).tobytes()
                fh.write(struct.pack("<q", len(data)) + data)
        for block in (Q, motion):
            data = np.ascontiguousarray(block, dtype=float).tobytes()
            fh.write(struct.pack("<q", len(data)) + data)
        fh.write(struct.pack("<qq", len(Q), len(motion)))


def build(kernel: Path, out: Path, avx2: bool) -> Path:
    """Compile collision_driver.c against the distance.c ``kernel`` (with the AVX2 flags if ``avx2``)."""
    flags = [
        f for f in (_FLAGS + (" " + AVX2_FLAGS if avx2 else "")).split() if f not in ("-fPIC", "-shared")
    ]
    subprocess.run(
        [
            "cc",
            *flags,
            f'-DDISTANCE_C="{kernel.resolve()}"',
            str(HERE / "collision_driver.c"),
            "-o",
            str(out),
            "-lm",
        ],
        check=True,
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other", type=Path, default=None, help="another distance.c to pair with")
    parser.add_argument("--proxy", choices=("own", "given"), default="own")
    parser.add_argument("--avx2", action="store_true", help="the kernel's AVX2 build")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--keep", type=Path, default=None)
    args = parser.parse_args()
    folder = args.keep or Path(tempfile.mkdtemp())
    folder.mkdir(parents=True, exist_ok=True)
    spheres = MBM / "panda_spherized.urdf" if args.proxy == "given" else None
    arm = pl.robots.from_urdf(MBM / "panda.urdf", tip="panda_hand", srdf=MBM / "panda.srdf", spheres=spheres)
    this = build(HERE.parent / "planner" / "collision" / "distance.c", folder / "driver", args.avx2)
    other = build(args.other, folder / "other", args.avx2) if args.other else None
    kind = "AVX2" if args.avx2 else "generic"
    print(f"load average {os.getloadavg()[0]:.2f}; {args.proxy} proxy; {kind} build; median CPU µs per call")
    for i, scenario in enumerate(sorted(p.name for p in (MBM / "problems").iterdir())):
        cm = CollisionModel(arm, Scene.from_moveit(MBM / "problems" / scenario / "scene0001.yaml"))
        path = folder / f"{args.proxy}.{scenario}.bin"
        write_model(cm, path, 1 + i)
        times: dict[str, list[float]] = {"this": [], "other": []}
        for _ in range(args.rounds):
            for name, exe in (("this", this), ("other", other)):
                if exe is not None:
                    run = subprocess.run(
                        [str(exe), str(path), "time", "rand", "inf", "1"], capture_output=True, text=True
                    )
                    times[name].append(float(run.stdout))
        line = f"{scenario:24s} this {np.median(times['this']):7.2f}"
        if other is not None:
            ratio = np.median(np.array(times["this"]) / np.array(times["other"]))
            line += f"  other {np.median(times['other']):7.2f}  ratio {ratio:.3f}"
        print(line)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
