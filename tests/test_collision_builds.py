"""The kernel's builds (generic x86-64, AVX2, and plain C) give the same results bit for bit.

The loader takes the AVX2 build of ``distance.c`` where the CPU runs it; its results must be
those of the generic build exactly. So must those of the plain C path, the one a CPU without
SSE2 (not x86) compiles: here it is built with ``__SSE2__`` undefined, which selects it on
this machine. Compared: d, J and the minimizers of ``signed_distances`` (random
configurations and a motion, which takes the warm-start path; clipped and not), every proxy
row of ``proxy_distances`` and the ``in_collision`` screen. The truth is the other build's
output on the same inputs (two libraries compiled from one source with different flags).

The AVX2 build evaluates the boxes and cylinders of a body's world pairs in lanes (four
objects per register); scenes of boxes only, cylinders only, both, and both with allowed pairs
that leave gaps in a body's objects (so a run's solids are not consecutive) check those rows
against the minima of every ``proxy_distances`` row, bit for bit, with whichever build loads.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from test_collision_distance import (
    _mixed_scene,
    _random_pose,
    configurations,
    model,
    panda,
    spherized,
    with_proxy,
)
from test_collision_signed_distances import _check_minima

from planner._native import compile_library
from planner.collision import Scene, SceneObject, Shape, distance
from planner.collision.model import CollisionModel

BUILDS = ("avx2", "plain")


def _both(other: str):
    """The generic build and ``other``: "avx2" (the loader's), or "plain" (C without SSE2 intrinsics)."""
    found = distance.builds()
    if found["generic"] is None:
        pytest.skip("no C compiler and no packaged kernel: the kernel runs its NumPy reference")
    if other == "avx2":
        if found["avx2"] is None:
            pytest.skip(
                "this CPU does not run AVX2 (or the AVX2 build failed): only the generic build runs here"
            )
        return found["generic"], found["avx2"]
    path = compile_library(distance.SOURCE, "distance_plain", flags=f"{distance._FLAGS} -U__SSE2__")
    if path is None:
        pytest.skip("the plain C build needs a C compiler")
    return found["generic"], distance._typed(ctypes.CDLL(path))


def _motion(arm, count: int, seed: int) -> np.ndarray:
    """Return about count configurations along straight segments, steps ≤ 0.05 rad (the warm-start path)."""
    rng = np.random.default_rng(seed)
    ends = rng.uniform(arm.lower, arm.upper, size=(count // 50 + 1, arm.n))
    t = np.linspace(0.0, 1.0, 50, endpoint=False)[:, None]
    return np.vstack([a + t * (b - a) for a, b in zip(ends[:-1], ends[1:], strict=True)])


def _same(cm: CollisionModel, Q: np.ndarray, fars, other: str) -> None:
    generic, built = _both(other)
    assert generic.cd_built_avx2() == 0 and built.cd_built_avx2() == (other == "avx2")
    layout = cm.kernel.layout
    for far in fars:
        a, b = distance.Kernel(layout, generic), distance.Kernel(layout, built)
        for q in Q:
            da, Ja, ia = a.exact_distances(q, far, index=True)
            db, Jb, ib = b.exact_distances(q, far, index=True)
            assert da.tobytes() == db.tobytes()  # bit for bit (signed zeros and NaNs included)
            assert Ja.tobytes() == Jb.tobytes()
            np.testing.assert_array_equal(ia, ib)


@pytest.mark.parametrize("other", BUILDS)
def test_build_equals_the_generic_build_on_a_shelf(other):
    cm = model("bookshelf_thin_panda", "own")
    _same(cm, configurations(cm.arm, 1000, 21), (np.inf,), other)
    _same(cm, configurations(cm.arm, 200, 22), (0.3,), other)
    _same(cm, _motion(cm.arm, 500, 23), (np.inf, 0.05), other)


@pytest.mark.parametrize("other", BUILDS)
def test_build_equals_the_generic_build_on_every_solid_kind(other):
    cm = CollisionModel(with_proxy(panda(), spherized()), _mixed_scene(), margin=0.01)
    Q = configurations(cm.arm, 300, 24)
    _same(cm, Q, (np.inf, 0.3), other)
    generic, built = _both(other)
    a, b = distance.Kernel(cm.kernel.layout, generic), distance.Kernel(cm.kernel.layout, built)
    for q in Q[:50]:
        (da, Ja), (db, Jb) = a.distances(q), b.distances(q)
        assert da.tobytes() == db.tobytes() and Ja.tobytes() == Jb.tobytes()
        assert np.array_equal(a.minima(q), b.minima(q))
    np.testing.assert_array_equal(a.screen_batch(Q, 0.01), b.screen_batch(Q, 0.01))


def test_the_loader_takes_the_avx2_build_where_the_cpu_runs_it():
    found = distance.builds()
    lib = distance.library()
    if found["generic"] is None:
        assert lib is None
        return
    if found["generic"].cd_cpu_avx2():
        assert lib is found["avx2"] and lib.cd_built_avx2() == 1
    else:
        assert found["avx2"] is None and lib is found["generic"] and lib.cd_built_avx2() == 0


def _lane_scene(kinds: str, seed: int, *, gaps: bool) -> Scene:
    """Ten boxes and/or cylinders about the Panda (some through it), optionally with allowed pairs."""
    rng = np.random.default_rng(seed)
    objects = []
    for i in range(10):
        T = _random_pose(rng)
        T[:3, 3] = rng.uniform([-0.6, -0.6, 0.0], [0.6, 0.6, 1.0])
        kind = kinds[i % len(kinds)]
        size = rng.uniform(0.02, 0.4, 3)
        shape = Shape.box(*size, pose=T) if kind == "b" else Shape.cylinder(size[0] / 2, size[1], pose=T)
        objects.append(SceneObject(f"o{i}", (shape,)))
    links = [b.name for b in panda().geometry.bodies]
    allowed = [(links[j], f"o{i}") for j in range(0, len(links), 2) for i in (2, 3, 7)] if gaps else []
    return Scene(objects, allowed=allowed)


@pytest.mark.parametrize(("kinds", "gaps"), [("b", False), ("c", False), ("bcc", False), ("bc", True)])
def test_rows_of_boxes_and_cylinders_side_by_side_are_the_proxy_minima(kinds, gaps):
    cm = CollisionModel(panda(), _lane_scene(kinds, 31 + len(kinds), gaps=gaps))
    world = {}
    for pair in cm.pairs:
        if pair.kind == "world":
            world.setdefault(pair.a, []).append(pair.b)
    # with gaps some body's objects skip one (its run's solids are not consecutive)
    assert gaps == any(np.any(np.diff(objs) > 1) for objs in world.values())
    Q = configurations(cm.arm, 25, 41)
    near = [q for q in configurations(cm.arm, 400, 42) if cm.signed_distances(q)[0].min() < 0.0]
    assert len(near) >= 5  # penetrating configurations: the inside branches
    _check_minima(cm, np.vstack([Q, near[:10]]))
