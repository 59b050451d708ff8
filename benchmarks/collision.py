"""CollisionModel on the MotionBenchMaker Panda: timings against Pinocchio + coal, pink and pyroboplan.

    python benchmarks/collision.py [--configs 1000] [--batch 10000] [--passes 3] [--out FILE.md]

For the first scene of each of the 7 scenarios (tests/data/mbm), the same seeded random in-limit
configurations go through every method, in the same run:

* ours: ``signed_distances`` (d and J of every exact pair, unclipped, the default; and with
  ``far=0.3``), with the arm's own proxy (fitted to the meshes) and with the proxy
  ``from_urdf(..., spheres=panda_spherized.urdf)`` builds (the 59 given spheres checked, grown and
  completed until they contain the meshes: conservative too), ``proxy_distances`` (d and J of
  every proxy pair),
  ``in_collision``, ``in_collision_batch`` (configurations per second), ``clearance`` and
  ``pair_lower_bounds``;
* Pinocchio + coal on the same exact pairs: ``computeDistances`` with the meshes as BVHs and with
  each mesh's convex hull (``coal.Convex``), and ``computeCollisions`` (stop at the first
  contact) on the meshes, the check ``in_collision`` answers;
* pyroboplan 1.3 (``calculate_collision_vector_and_jacobians`` after ``computeDistances``, every
  pair) and pink 4.4 (``Configuration.update`` + ``SelfCollisionBarrier`` value and Jacobian of
  every pair) on the mesh model, where they are installed (bench-only peers: ``pip install
  --no-deps pin-pink pyroboplan``).

Times are medians of per-call CPU times, the least over the passes (time.thread_time_ns: what
the call cost its core; the wall clock's medians are reported beside them), one core; the
machine's load average is written before and after. The run also checks that ``in_collision`` agrees with the
mesh ``computeCollisions`` on every configuration.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

import planner as pl
from planner._silence import silenced
from planner.collision import CollisionModel, Scene

MBM = Path(__file__).resolve().parent.parent / "tests" / "data" / "mbm" / "panda"


def panda(proxy: str):
    """The MBM Panda with its own fitted proxy (``own``) or the proxy built from panda_spherized.urdf.

    ``given``: ``from_urdf(..., spheres=panda_spherized.urdf)``, the 59 given spheres checked
    against the meshes, grown where the meshes stick out by at most SEED_GAP and completed by
    fitted spheres where by more, then proved to contain them (conservative, like ``own``).
    """
    spheres = MBM / "panda_spherized.urdf" if proxy == "given" else None
    return pl.robots.from_urdf(MBM / "panda.urdf", tip="panda_hand", srdf=MBM / "panda.srdf", spheres=spheres)


def _bvh(shape):
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(shape.faces), len(shape.vertices))
    bvh.addVertices(np.asarray(shape.vertices))
    bvh.addTriangles(np.asarray(shape.faces))
    bvh.endModel()
    return bvh


def _hull(shape):
    from scipy.spatial import ConvexHull

    hull = ConvexHull(shape.vertices)
    points, triangles = coal.StdVec_Vec3s(), coal.StdVec_Triangle()
    for v in hull.points:
        points.append(v)
    for a, b, c in hull.simplices:
        triangles.append(coal.Triangle(int(a), int(b), int(c)))
    return coal.Convex(points, triangles)


def _primitive(shape):
    d = shape.dims
    return {"box": coal.Box, "sphere": coal.Sphere, "cylinder": coal.Cylinder, "capsule": coal.Capsule}[
        shape.kind
    ](*d)


def peer_model(cm: CollisionModel, meshes: str):
    """A Pinocchio GeometryModel of cm's exact pairs, the arm's meshes as BVHs or convex hulls.

    The arm's objects come from buildGeomFromUrdf (their parent frames, which pyroboplan and
    pink read), their geometry replaced by the model's meshes (coal's own loader mis-joins the
    vertices of the multi-part link6.obj).
    """
    arm = cm.arm
    model = arm.model
    with silenced():
        g = pin.buildGeomFromUrdf(model, str(MBM / "panda.urdf"), pin.COLLISION, package_dirs=[str(MBM)])
    by_name = {}
    for body in arm.geometry.bodies:
        (shape,) = body.shapes
        by_name[body.name] = shape
    for obj in g.geometryObjects:
        shape = by_name[obj.name.rsplit("_", 1)[0]]
        obj.geometry = _bvh(shape) if meshes == "bvh" else _hull(shape)
        obj.placement = pin.SE3(shape.pose)
    index = {b.name: i for i, b in enumerate(arm.geometry.bodies)}
    world = []
    for o in cm.scene.objects:
        ids = []
        for k, s in enumerate(o.shapes):
            ids.append(
                g.addGeometryObject(pin.GeometryObject(f"{o.name}/{k}", 0, 0, pin.SE3(s.pose), _primitive(s)))
            )
        world.append(ids)
    for pair in cm.pairs:
        a = index[pair.names[0]]
        if pair.kind == "world":
            for j in world[pair.b]:
                g.addCollisionPair(pin.CollisionPair(a, j))
        else:
            g.addCollisionPair(pin.CollisionPair(a, index[pair.names[1]]))
    return model, model.createData(), g, pin.GeometryData(g)


#: What each measure for the 20 µs target bought (the text of benchmarks/collision.md's list).
MEASURES = [
    "What each measure for the 20 µs target bought (issue 19; the figures in this list are from "
    "the runs that made them, paired on the same machine within minutes, with their load):",
    "",
    "- One row per exact pair (`signed_distances`: E = 98 to 252 rows) instead of one per proxy "
    "pair (`proxy_distances`: P = 3,405 to 5,197 rows, every row of J written): the two columns.",
    "- Supporting-plane bounds instead of the 1-Lipschitz bound per sphere: φ_k is convex, so "
    "φ_k(c_s) ≥ φ_k(C) + ∇φ_k(C)·(c_s − C) with C the centre of the ball holding the body's "
    "spheres; for self pairs the separable bound α_s − β_t. Unclipped, 1.22 proxy rows are "
    "evaluated per world pair (bookshelf_thin, 200 random configurations). The per-pair call "
    "against main's `pair_distances` (the 7 scenarios, 1000 configurations, load 4): unclipped "
    "42-88 µs before, 26-53 µs after; far=0.3 22-30 µs before, 13-21 µs after.",
    "- The minimizer's normal kept, each sphere's point Jacobian computed once per call for "
    "the J rows, and a self pair's second plane along its first evaluated pair: the C loop's "
    "median over the scenarios, unclipped with J, 72 to 64 thousand TSC ticks (2.45 GHz; load 3).",
    "- One ctypes argument (a struct of pointers set once) instead of nine: 2.0 to 0.6 µs per call.",
    "- Starting from the last call's minimizers when q is within 0.2 rad of the last call's (the "
    "minimizer's own supporting plane bounds the other rows): along a motion the C loop's median, "
    "unclipped with J, 56-58 to 38-39 thousand TSC ticks; random configurations unchanged (paired "
    "runs, load 4).",
    "- A self pair's surviving sphere rows computed whole (vectorized) before the comparisons: "
    "about 5 % (5 of 6 paired runs, load 4).",
    "- Tried and not kept: φ of one point through the branch-free vectorized loop (5 to 10 % "
    "slower); the ball test without gradients before the plane bounds (no change).",
    "- Where the unclipped time goes (perf cpu-clock samples, bookshelf_thin): spread over the "
    "work of each world pair (φ and ∇φ at the ball centre, the plane bounds of the body's 6 to "
    "19 spheres, the candidate's φ, the Jacobian row), about 300 TSC ticks per world pair; the "
    "21-object shelf has 231 world pairs. Unclipped within 20 µs there needs the world pairs "
    "evaluated in SIMD across objects (not done). Pruning `proxy_pairs` over the joint box "
    "(not done): no sound bound drops more than about 15 % of the rows (docs/collision.md).",
    "- Instruction counts (valgrind callgrind, bookshelf_thin, 1000 random configurations, the "
    "compiled kernel only): about 289 thousand instructions per call, 1,150 per exact pair; "
    "against about 110 thousand cycles (45 µs at 2.45 GHz) that is 2.6 instructions per cycle, "
    "so the time follows the instruction count and 20 µs needs about 2.3 times fewer. Per call: "
    "the world pairs' own lines (world_minimum) 92 thousand (the plane bounds of the body's "
    "spheres 29, the search for their least 21), `point_distance` 46 (twice per world pair: at "
    "the ball centre, at the first row), the 21 self pairs 37, the Jacobian rows 33, the 3 × 3 "
    "rotations of centres and normals 37, the candidate rows' transforms 10, the rest of "
    "the per-pair loop 16, the kinematics 9.",
    "- Tried and not kept (paired runs, load 2.3 to 3.5): skipping the second pass when the "
    "next least bound is above the first row's distance, and one fused pass for the bounds, "
    "their least and the next least (the per-pair loop's own instructions, without the "
    "candidate rows and the kinematics, 231.0 million per 1000 calls before, 230.8 "
    "and 231.4 million after: no change); one reciprocal instead of three to five divisions "
    "per φ gradient, and `-march=native -ffp-contract=off` (AVX2, no FMA contraction): the "
    "kernel's median on bookshelf_thin 44.6 to 47.0 µs before against 45.4 to 46.7 µs after, "
    "no change beyond the noise; the least of the bounds as a vectorized min reduction "
    "(`#pragma omp simd`, `-fopenmp-simd`): 46.2 to 50.8 µs before against 48.1 to 65.0 µs "
    "after (load 3.3 to 4). What remains is per-pair work that vectorizes only across "
    "pairs: the world pairs of one body against all objects of one kind at once.",
    "- A body's world pairs side by side (`world_run`): φ_k and ∇φ_k at the body's ball centre "
    "per object (scalar), then one loop over the body's spheres that bounds all its objects at "
    "once, two objects per SSE2 register (each object's least bound and its sphere; the bounds "
    "are stored and then counted against each object's least distance, so only objects with a "
    "second candidate are scanned); and the minimizers' Jacobian rows as U_j·(c × g) + V_j·g "
    "from the joints' screws (U_j, V_j) = (u_j, o_j × u_j), two rows per register, one routine "
    "for every row (so a row is the same on every path; it differs from `proxy_distances`' "
    "gᵀ J_c by at most 4.4e-16 on 1,200 random configurations of 4 scenarios, the tests allow "
    "1e-13). d and the minimizer index are bit for bit as before. Instruction counts "
    "(callgrind, the compiled call only, 1000 random configurations, unclipped with J): "
    "bookshelf_thin 337 to 279 thousand per call, table_pick 221 to 188 thousand. Tried and "
    "not kept: the same loop left to GCC's vectorizer (311 thousand on bookshelf_thin: its "
    "least/argmin state went through memory, 26 instructions per sphere-object bound), and a "
    "second SSE2 pass with the supporting plane at the evaluated sphere's centre instead of "
    "the rescan (314 thousand). Its benchmark run (load 4.2, five sessions on two cores) is "
    "within the noise of the quiet run before it (code it did not change, in_collision and the "
    "batch, moved by 1 to 90 %): the instruction counts are the comparison.",
    "- Where the unclipped time goes now (bookshelf_thin, 279 thousand instructions per call; "
    "callgrind's line attribution, approximate): the sphere-object bounds and their count about "
    "60 (2,688 bounds), the rescan of objects with a second candidate about 9 (the plane at the "
    "ball centre is loose near a box's edges and corners, so many objects have one), the 21 "
    "self pairs about 30 (the separable bound, then whole rows of square roots), the Jacobian "
    "rows about 45 (61 before the screw form: the same runs without J), the 3 × 3 rotations of "
    "centres and normals about 30, φ at the ball centres and at the candidates about 30, the "
    "per-object bookkeeping and the kinematics the rest. 20 µs there needs about 130 thousand: "
    "each of these halved, not one removed.",
    "- The second proxy is now the given sphere model made conservative (`from_urdf(..., "
    "spheres=panda_spherized.urdf)`: 187 spheres, against the 59 taken as they are before, which "
    "do not contain the meshes): more spheres, about 2.5 times the self sphere pairs of the own "
    "proxy. Its instruction counts before this session's measures (the driver of "
    "`benchmarks/collision_driver.py --keep` under callgrind, `--toggle-collect=cd_signed_distances`, "
    "1000 random configurations, unclipped with J): 181 to 336 thousand per call, median "
    "235 (own proxy: 139 to 279, median 189).",
    "- The supporting-plane bounds in single precision, four objects per SSE2 register (x86-64's "
    "baseline), each counted as its value less a margin 2⁻²⁰ (|a_k| + ‖g_k‖₁ c_max + r_max) that "
    "bounds its seven roundings (the proof is in `plane_margin`'s comment): they only choose the "
    "rows evaluated in double precision, so d, J and the minimizers stay bit for bit (checked on "
    "the 7 scenarios, both proxies, random configurations and motions). Instructions: "
    "bookshelf_thin 279 to 271 thousand (own), table_pick 235 to 224 (given). With a `nextafterf` "
    "call per object to round the thresholds up, the compiled call's CPU time rose by 4 to 10 % "
    "(paired runs of the C driver, load 9 to 17); with a rounding up by arithmetic (`up32`) it is "
    "within 1 % of before: the float conversions eat what the wider registers save.",
    "- Self pairs: the projections α_s, β_t fused with their least and greatest (`project`, two "
    "spheres per SSE2 register), and a row's candidates filtered on ‖v‖² ≤ τ|τ| (τ = d* + r_s + "
    "r_t + slack) without square roots, in single precision, four columns per SSE register, with "
    "the rounding margin proved in the comment; `self_row` then decides in double precision (bit "
    "for bit). The filter without square roots first raised the instruction count by 2 % and "
    "lowered the time (the square root's throughput, not its count, was the cost). Together "
    "(with `up32`): given proxy, table_pick 224 to 213 thousand instructions, bookshelf_thin 319 "
    "to 307; the "
    "compiled call's CPU time 0.93 to 0.94 times main's with the given proxy and 0.98 to 1.0 "
    "times with the own proxy (paired C-driver runs, 4 and 3 scenarios, load 8 to 13). Only the "
    "rows of a block without a minimizer get their Jacobian inputs zeroed (2 thousand).",
    "- A box's φ and gradient in straight-line code (the same operations and tie rules, bit for "
    "bit): own bookshelf_thin 266 to 262 thousand, given table_pick 213 to 208; CPU time 0.96 to "
    "0.985 times (paired, load 13).",
    "- In Python, the kernel sets the clip field of its ctypes argument only when it changes and "
    "copies J in its own (column-major) order instead of forcing one: no change measurable (the "
    "Python layer, `signed_distances` less the bare ctypes call, 3.8 and 5.9 µs on main against "
    "3.9 and 5.9 µs, two paired runs, given proxy, table_pick, load 12).",
    "- Tried and not kept: packing the columns of a self pair that can attain the minimum "
    "(min α − β_t ≤ d*: it prunes almost none, 279.8 against 278.8 thousand); testing a rescan "
    "candidate also against the supporting plane at the evaluated sphere (no fewer rows "
    "evaluated: 267.7 against 264.2 thousand); `-fno-trapping-math` (no change). Measured, not "
    "done: `-mavx2` (no FMA: results bit for bit on 2,000 configurations) cuts 16 % of the "
    "instructions (given bookshelf_thin 316 to 268 thousand) and about 8 % of the time; it needs "
    "a runtime dispatch and a scalar fallback.",
    "- The instruction counts now (callgrind as above): own proxy 132 to 262 thousand per call, "
    "median 175 (main: 189); given proxy 163 to 302, median 208 (main: 235). Of bookshelf_thin's "
    "262 thousand (own), about 185 are the 231 world pairs (per pair: φ and ∇φ at the ball centre "
    "and at the candidate with their 3 × 3 rotations about 300, the single-precision bounds and "
    "their count about 110, the rescans and bookkeeping the rest), 35 the 21 self pairs, 8 the "
    "kinematics and 14 the zeroing of J (callgrind counts `rep stosb` byte by byte: a few hundred "
    "cycles).",
    "- All of it against main, paired (`benchmarks/collision_driver.py --other`: a C driver calling "
    "the compiled `cd_signed_distances` on the same 1000 configurations, main's kernel and this "
    "one alternately, five rounds, median of the ratios; load 12, seven sessions on two "
    "cores): own proxy 0.92 to 0.98 times main's CPU "
    "time (median 0.95), given proxy 0.88 to 0.93 (median 0.91; the compiled call's median over "
    "the scenarios 26.6 to 23.7 µs). The benchmark run above was made at the same load (about "
    "12): its figures are above those of the quiet run before (load 0.1 to 2: own proxy median "
    "26.3 µs then, 28.1 now), so only paired runs compare. At this load the compiled call costs "
    "about 0.11 µs per thousand instructions and the Python layer 4 to 6 µs, so 20 µs with the "
    "given proxy needs about 130 thousand instructions per call, 40 % fewer than now: the world "
    "pairs evaluated across objects in SIMD, or AVX2 behind a dispatch.",
    "- AVX2 behind a dispatch (issue 19): the kernel is also built with `-mavx2 "
    "-ffp-contract=off` (no fused multiply-add, so the same IEEE operations in the same order) "
    "and that build is taken where the CPU runs AVX2 (`cd_cpu_avx2`), the generic x86-64 build "
    "elsewhere; tests/test_collision_builds.py compares the two bit for bit (d, J, minimizers, "
    "every proxy row, the screen). In the AVX2 build the single-precision plane bounds and their "
    "counts take eight objects per register, the boxes' and cylinders' φ and ∇φ of a body's world "
    "pairs four objects per register (branch-free, bit for bit world_row's), the self filter "
    "eight columns and the Jacobian rows four rows per register; in both builds J is written once "
    "instead of zeroed first, the sphere centres are placed one frame at a time in a vectorized "
    "loop, and the Python layer sets the ctypes fields only when they change. Each step was "
    "checked bit for bit against the kernel before it (d, J, minimizers and every proxy row, "
    "16,800 calls: the 7 scenarios, both proxies, random configurations and motions, unclipped "
    "and far = 0.3, both builds). Instructions per call (callgrind, the compiled call, AVX2 "
    "build, 1000 random configurations, unclipped with J): own proxy 103 to 186 thousand, median "
    "128 (main's generic build: 175); given proxy 122 to 210, median 149 (main: 208); this "
    "source's generic build takes 25 to 38 % more (box, table_pick and bookshelf_thin, both "
    "proxies). Paired against main (the C driver, this kernel's AVX2 build against main's generic "
    "build alternately, five rounds, median of the ratios; load 14.7): own proxy 0.80 to 0.90 "
    "times main's CPU time (the compiled call's median over the scenarios 16.2 to 13.3 µs), given "
    "proxy 0.79 to 0.88 (19.8 to 16.1 µs). The Python layer (`signed_distances` less the bare "
    "ctypes call with q copied in) is 1.5 to 2 µs (box and table_pick, load 10); dropping the "
    "ctypes argument types or calling through `PyDLL` would save 0.06 to 0.09 µs a call (not "
    "done).",
    "- End to end, paired (`signed_distances` from Python, 1000 random configurations per "
    "scenario, the least of 3 passes; this branch and main alternately, three rounds, within one "
    "minute, load 15): median over the scenarios 11.1 against 13.7 µs with the own proxy (ratio "
    "0.80 to 0.88, median 0.81), 12.5 against 15.5 µs with the given proxy (0.79 to 0.87, median "
    "0.81). Main's own figures there are far below those of its table (28.1 and 31.6 µs at load "
    "12.9): this shared machine's speed varies with the other jobs by more than the load average "
    "shows, so the paired ratios, not two tables, compare versions.",
    "- Tried and not kept (paired runs and callgrind as above): `project` four spheres per AVX2 "
    "register (1.5 to 4.5 % slower: a body has 6 to 19 spheres a side, and the lanes' reduction "
    "costs more than it saves; load 5 to 8); skipping four self rows at once where all four "
    "bounds are above the least (more instructions: given table_pick 149.7 to 150.5 thousand).",
    "",
]


WALL: dict[str, list[float]] = {}  # the wall-clock medians, for the record beside the CPU ones


PASSES = [3]  # timing passes over the configurations (--passes)


def median_us(fn, Q, label: str = "") -> float:
    """Median CPU time of one call [µs] (time.thread_time_ns), the least over PASSES passes.

    On a shared machine a pass can be slowed throughout by the other jobs (caches, the other
    core's load): the least of the passes' medians is the figure; the wall-clock median (of
    the same pass) is kept too.
    """
    best = (np.inf, np.inf)
    for _ in range(PASSES[0]):
        cpu, wall = [], []
        for q in Q:
            w0, c0 = time.perf_counter_ns(), time.thread_time_ns()
            fn(q)
            cpu.append(time.thread_time_ns() - c0)
            wall.append(time.perf_counter_ns() - w0)
        best = min(best, (float(np.median(cpu)), float(np.median(wall))))
    if label:
        WALL.setdefault(label, []).append(1e-3 * best[1])
    return 1e-3 * best[0]


def pyroboplan_fn(model, data, g, gd):
    try:
        from pyroboplan.core.utils import calculate_collision_vector_and_jacobians
    except ImportError:
        return None

    def run(q):
        pin.computeDistances(model, data, g, gd, q)
        pin.framesForwardKinematics(model, data, q)
        return [
            calculate_collision_vector_and_jacobians(model, g, data, gd, k, q)
            for k in range(len(g.collisionPairs))
        ]

    return run


def pink_fn(model, data, g, gd):
    try:
        import pink
        from pink.barriers import SelfCollisionBarrier
    except ImportError:
        return None
    configuration = pink.Configuration(model, data, pin.neutral(model), collision_model=g, collision_data=gd)
    barrier = SelfCollisionBarrier(n_collision_pairs=len(g.collisionPairs))

    def run(q):
        configuration.update(q)
        return barrier.compute_barrier(configuration), barrier.compute_jacobian(configuration)

    return run


def bench(scenario: str, configs: int, batch: int, seed: int) -> dict:
    sc = Scene.from_moveit(MBM / "problems" / scenario / "scene0001.yaml")
    cm = CollisionModel(panda("own"), sc)
    cs = CollisionModel(panda("given"), sc)
    rng = np.random.default_rng(seed)
    Q = rng.uniform(cm.arm.lower, cm.arm.upper, size=(configs, 7))
    QB = rng.uniform(cm.arm.lower, cm.arm.upper, size=(batch, 7))
    row = {"scenario": scenario, "objects": len(sc.objects), "exact pairs": len(cm.pairs)}
    row["spheres"] = f"{len(cm.arm.geometry.proxy)} ({cm.arm.geometry.proxy.source})"
    row["P own"], row["P given"] = len(cm.proxy_pairs), len(cs.proxy_pairs)
    grown = 1e3 * cs.arm.geometry.proxy.inflation
    row["given spheres"] = len(grown)
    row["given inflation"] = f"median {np.median(grown):.2f} mm, at most {np.max(grown):.2f} mm"

    for m in (cm, cs):  # warm up (first calls load libraries)
        m.signed_distances(Q[0])
        m.proxy_distances(Q[0])
        m.in_collision(Q[0])
    row["sd own"] = median_us(cm.signed_distances, Q, "sd own")
    row["sd given"] = median_us(cs.signed_distances, Q, "sd given")
    row["far own"] = median_us(lambda q: cm.signed_distances(q, far=0.3), Q, "far own")
    row["far given"] = median_us(lambda q: cs.signed_distances(q, far=0.3), Q, "far given")
    ends = rng.uniform(cm.arm.lower, cm.arm.upper, size=(11, 7))  # a motion: 10 segments, 100 steps each
    motion = np.vstack(
        [
            a + np.linspace(0, 1, 100, endpoint=False)[:, None] * (b - a)
            for a, b in zip(ends[:-1], ends[1:], strict=True)
        ]
    )
    row["motion own"] = median_us(cm.signed_distances, motion, "motion own")
    row["pd own"] = median_us(cm.proxy_distances, Q, "pd own")
    row["pd given"] = median_us(cs.proxy_distances, Q, "pd given")
    row["clipped"] = float(np.mean([np.mean(cm.signed_distances(q, far=0.3)[0] >= 0.3) for q in Q[:200]]))
    row["in_collision"] = median_us(cm.in_collision, Q, "in_collision")
    w0, c0 = time.perf_counter(), time.thread_time()
    verdicts = cm.in_collision_batch(QB)
    row["batch /s"] = batch / (time.thread_time() - c0)
    WALL.setdefault("batch /s", []).append(batch / (time.perf_counter() - w0))
    row["clearance"] = median_us(cm.clearance, Q)
    row["lower bounds"] = median_us(cm.pair_lower_bounds, Q)
    bvh = peer_model(cm, "bvh")
    hull = peer_model(cm, "hull")
    model, data, g, gd = bvh
    few = Q[: max(50, configs // 10)]  # the slow peers: a tenth of the configurations
    row["coal dist meshes"] = median_us(lambda q: pin.computeDistances(*bvh, q), few)
    row["coal dist hulls"] = median_us(lambda q: pin.computeDistances(*hull, q), Q)
    row["coal collide meshes"] = median_us(lambda q: pin.computeCollisions(*bvh, q, True), Q)
    truth = np.array([pin.computeCollisions(model, data, g, gd, q, True) for q in QB[:2000]])
    row["agree"] = f"{int(np.sum(truth == verdicts[:2000]))}/{len(truth)}"
    row["in collision"] = float(np.mean(verdicts))
    for name, make in (("pyroboplan", pyroboplan_fn), ("pink", pink_fn)):
        fn = make(model, data, g, gd)
        row[name] = None if fn is None else median_us(fn, few)
    return row


def ratio(value, ours) -> str:
    """Return the peer's time and its ratio to ours, or that it is not installed."""
    return "not installed" if value is None else f"{value:.0f} ({value / ours:.1f}×)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=1000)
    parser.add_argument("--batch", type=int, default=10000)
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    PASSES[0] = max(1, args.passes)
    load_before = os.getloadavg()
    scenarios = sorted(p.name for p in (MBM / "problems").iterdir())
    rows = [bench(s, args.configs, args.batch, 1 + i) for i, s in enumerate(scenarios)]
    load_after = os.getloadavg()
    lines = [
        "# CollisionModel on the MotionBenchMaker Panda",
        "",
        f"`python benchmarks/collision.py --configs {args.configs} --batch {args.batch} "
        f"--passes {PASSES[0]}`: the first scene of "
        "each scenario, the same seeded random in-limit configurations for every method, one process, "
        "one core. "
        f"Times are medians per call of the CPU time the call took on its core [µs], the least over "
        f"{PASSES[0]} passes over the configurations (time.thread_time: "
        "on this shared machine the wall clock also counts the time other jobs held the core; its medians "
        "are given below the tables); `batch` is configurations per second of `in_collision_batch` "
        "(CPU time). "
        f"The arm's own proxy: {rows[0]['spheres']} spheres; `given`: {rows[0]['given spheres']} spheres, "
        "the proxy `from_urdf(..., spheres=panda_spherized.urdf)` builds: the 59 spheres of "
        "panda_spherized.urdf, checked against the meshes, grown where they stick out by at most "
        "2 mm and completed by fitted spheres where by more, proved to contain the meshes "
        f"(radii grown by {rows[0]['given inflation']}; the protrusion beyond the meshes is in "
        "benchmarks/proxy.md). Both proxies are conservative. The slow peers (mesh `computeDistances`, "
        "pyroboplan, pink) "
        f"ran on the first {max(50, args.configs // 10)} configurations.",
        "",
        "| scenario | objects | exact pairs | proxy pairs (own / given) | signed_distances own "
        "| signed_distances given | along a motion own | far=0.3 own | far=0.3 given | clipped "
        "| proxy_distances own "
        "| proxy_distances given | in_collision | batch [1/s] | clearance | pair_lower_bounds "
        "| in collision | agrees with coal |",
        "| --- " + "| ---: " * 17 + "|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['objects']} | {r['exact pairs']} | {r['P own']} / {r['P given']} | "
            f"{r['sd own']:.1f} | {r['sd given']:.1f} | {r['motion own']:.1f} | "
            f"{r['far own']:.1f} | {r['far given']:.1f} | "
            f"{100 * r['clipped']:.0f} % | {r['pd own']:.1f} | {r['pd given']:.1f} | "
            f"{r['in_collision']:.1f} | {r['batch /s']:,.0f} | "
            f"{r['clearance']:.0f} | {r['lower bounds']:.0f} | {100 * r['in collision']:.0f} % | "
            f"{r['agree']} |"
        )
    lines += [
        "",
        "Peers on the same exact pairs and configurations (Pinocchio 4.1 + coal 3.0; medians per call [µs]; "
        "ratio = peer / ours: `computeDistances` against `clearance`, `computeCollisions` against "
        "`in_collision`, the distance-and-Jacobian codes (one d and J per collision pair) against "
        "`signed_distances` (one d and J per exact pair, unclipped, own proxy):",
        "",
        "| scenario | computeDistances meshes | computeDistances hulls | computeCollisions meshes "
        "| pyroboplan d + J | pink d + J |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        cells = [
            ratio(r["coal dist meshes"], r["clearance"]),
            ratio(r["coal dist hulls"], r["clearance"]),
            ratio(r["coal collide meshes"], r["in_collision"]),
            ratio(r["pyroboplan"], r["sd own"]),
            ratio(r["pink"], r["sd own"]),
        ]
        lines.append(f"| {r['scenario']} | " + " | ".join(cells) + " |")
    keys = (
        "sd own",
        "sd given",
        "motion own",
        "far own",
        "far given",
        "pd own",
        "pd given",
        "in_collision",
        "batch /s",
    )
    med = {k: float(np.median([r[k] for r in rows])) for k in keys}
    worst = {k: float(np.max([r[k] for r in rows])) for k in ("sd own", "sd given", "motion own", "far own")}
    wall = {k: float(np.median(v)) for k, v in WALL.items()}
    lines += [
        "",
        f"Medians over the scenarios: signed_distances {med['sd own']:.1f} µs unclipped (own proxy; "
        f"slowest scenario {worst['sd own']:.1f}), {med['sd given']:.1f} µs (given proxy; slowest "
        f"{worst['sd given']:.1f}; target ≤ 20), "
        f"{med['motion own']:.1f} µs along a motion (own proxy; slowest {worst['motion own']:.1f}); "
        f"with far=0.3 {med['far own']:.1f} µs (own proxy; slowest {worst['far own']:.1f}), "
        f"{med['far given']:.1f} µs (given proxy); proxy_distances {med['pd own']:.1f} µs (own proxy), "
        f"{med['pd given']:.1f} µs (given proxy); in_collision {med['in_collision']:.1f} µs (target ≤ 100); "
        f"batch {med['batch /s']:,.0f} configurations/s (target ≥ 50,000). Wall clock, same runs: "
        f"signed_distances {wall['sd own']:.1f} µs, {wall['sd given']:.1f} µs; far=0.3 "
        f"{wall['far own']:.1f} µs, {wall['far given']:.1f} µs; proxy_distances {wall['pd own']:.1f} µs, "
        f"{wall['pd given']:.1f} µs; in_collision {wall['in_collision']:.1f} µs, "
        f"{wall['batch /s']:,.0f} configurations/s. `clipped`: the share of exact pairs at the 0.3 m "
        "clip (200 configurations). `along a motion`: 1000 configurations on 10 straight segments "
        "between random configurations (steps of at most 0.06 rad: each call starts from the last "
        "call's minimizers).",
        "",
        *MEASURES,
        f"Machine: {os.cpu_count()} cores, shared with other jobs; load average {load_before[0]:.2f} before, "
        f"{load_after[0]:.2f} after.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
