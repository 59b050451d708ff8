"""The sphere proxy of an arm's bodies: fitted (or completed from given spheres), proved to contain them.

Everything is in each body's joint frame; the pieces are :mod:`planner.collision.pieces`, the
proof and the protrusion measure :mod:`planner.collision.cover`.

* **Fitted spheres.** A candidate sphere is centred at a point c inside the body, with radius
  ρ(c) + δ where ρ(c) is the distance from c to the nearest triangle (of a solid piece holding
  c): the ball of radius ρ(c) lies in the body, so the candidate reaches at most δ beyond it.
  Candidates are voxels near the medial axis (the ridge of the interior's distance transform,
  then interior voxels), moved uphill in ρ. A greedy set cover picks candidates until every
  surface sample (a grid on the triangles, finer than :data:`SPACING`) is inside one by
  :data:`MARGIN`; each is then shrunk to the samples only it covers. δ is chosen per body from
  :data:`LADDER`, the least Σ area · δ within a sphere budget (:data:`BUDGET`). Then the proof
  runs, growing a sphere where needed (:func:`planner.collision.cover.prove_cover`).
* **Given spheres** (a spherized URDF): kept, first and in order; the samples more than
  :data:`SEED_GAP` outside them are covered by fitted spheres added to the body; samples outside
  by less grow the sphere needing the least growth; then the proof runs.
* **Cache.** A fit takes seconds (a fitted Panda: ~5 s of CPU), so its result is kept in the
  planner cache folder, keyed by a hash of the bodies, the options and this module's source, and
  proved again (without growing anything) when read back.

Everything is deterministic: the sample grids are regular, and the one random choice (a subset of
the interior candidates) uses a seeded generator.
"""

from __future__ import annotations

import hashlib

import numpy as np

from planner._checks import check_count, check_positive
from planner.collision.bodies import Body, SphereProxy
from planner.collision.cover import FLOOR, SLACK, distances, prove_cover
from planner.collision.pieces import (
    TESSELLATION_TOL,
    Piece,
    TriangleSet,
    grid_points,
    tessellate,
    winding_numbers,
)
from planner.errors import InvalidInput

__all__ = ["fit_proxy", "LADDER", "BUDGET", "SEED_GAP", "MARGIN", "SPACING", "CANDIDATES"]

#: The protrusions δ [m] a fitted body may get (:func:`fit_proxy` picks one per body).
LADDER = (3e-3, 4e-3, 6e-3, 8e-3, 12e-3, 16e-3, 24e-3, 32e-3, 48e-3)
#: Default most spheres of a fitted proxy.
BUDGET = 128
#: A given sphere model is completed by fitted spheres where the shapes stick out of it by more
#: than SEED_GAP [m]; where by less, its nearest sphere grows (growing a given sphere by more,
#: e.g. the Panda's 59 by up to 8 mm, leaves the link5–link7 pair in contact in every pose).
SEED_GAP = 2e-3
#: Margin [m] by which the greedy cover puts every sample inside a sphere.
MARGIN = 5e-4
#: Sample spacing [m] of the surface grid the greedy cover uses (at most a tenth of the body's size).
SPACING = 8e-3
#: Most interior candidate centres per body.
CANDIDATES = 1200
#: Most surface samples of one body (a larger body gets a coarser grid).
MAX_SAMPLES_BODY = 15_000
#: Samples per block when samples are their own candidates (bounds the memory of the cover).
BLOCK = 2000


def _medial_candidates(
    T: np.ndarray, tris: TriangleSet, rng: np.random.Generator, *, cells: int = 40
) -> np.ndarray:
    """Return candidate centres near the medial axis of the region the triangles T (m, 3, 3) enclose.

    A voxel grid: walls are the voxels a fine grid of points on the triangles falls into, the
    interior what a flood fill from outside does not reach; the ridge of the interior's distance
    transform (voxels at least as far from the walls as their 26 neighbours) approximates the
    medial axis. Up to :data:`CANDIDATES` ridge voxels (seeded choice) then climb the exact
    distance to the triangles (steps away from their nearest point, halved when they do not gain).
    Only a guess at good centres: containment is decided by the proof.
    """
    from scipy.ndimage import binary_fill_holes, distance_transform_edt, maximum_filter

    lo, hi = T.reshape(-1, 3).min(axis=0), T.reshape(-1, 3).max(axis=0)
    h = max(float(np.max(hi - lo)) / cells, 1e-5)
    origin = lo - 2 * h
    shape = tuple(int(x) for x in np.ceil((hi - lo) / h).astype(int) + 5)
    walls = np.zeros(shape, dtype=bool)
    idx = np.floor((grid_points(T, 0.5 * h, unique=False) - origin) / h).astype(int)
    walls[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    inside = binary_fill_holes(walls) & ~walls
    if not inside.any():
        return np.zeros((0, 3))
    edt = distance_transform_edt(inside)
    ridge = inside & (edt >= maximum_filter(edt, size=3) - 1e-9)
    picked: list[np.ndarray] = []
    for mask in (ridge, inside & ~ridge):  # the ridge first, then any interior voxel
        cells_ = np.argwhere(mask)
        room = CANDIDATES - int(sum(c.shape[0] for c in picked))
        if cells_.shape[0] > room:
            cells_ = cells_[np.sort(rng.choice(cells_.shape[0], room, replace=False))]
        picked.append(cells_)
    C = origin + (np.concatenate(picked) + 0.5) * h
    rho, near = tris.nearest(C)
    step = np.full(C.shape[0], 0.5 * h)
    for _ in range(6):
        away = C - near
        norm = np.linalg.norm(away, axis=1, keepdims=True)
        trial = C + step[:, None] * np.divide(away, norm, out=np.zeros_like(away), where=norm > 0)
        r_t, n_t = tris.nearest(trial)
        better = r_t > rho
        C[better], rho[better], near[better] = trial[better], r_t[better], n_t[better]
        step[~better] *= 0.5
    return C


# -- the fit -------------------------------------------------------------------------------


def _greedy_cover(covered_by: np.ndarray) -> list[int]:
    """Return the candidates that cover every coverable sample, picked greedily; ``covered_by`` (P, C).

    Each step takes the candidate (column) covering the most samples (rows) not yet covered.
    """
    open_ = covered_by.any(axis=1)
    gain = covered_by[open_].sum(axis=0)
    chosen = []
    while gain.size and gain.max() > 0:
        k = int(np.argmax(gain))
        chosen.append(k)
        newly = covered_by[:, k] & open_
        gain -= covered_by[newly].sum(axis=0)
        open_ &= ~newly
    return chosen


def _shrink(
    samples: np.ndarray, centers: np.ndarray, radii: np.ndarray, *, fixed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Shrink each sphere (largest first) to the samples only it covers (with MARGIN); drop it if none.

    The first ``fixed`` spheres are kept as they are (they only count as covering). Every sample
    covered before stays covered.
    """
    D = distances(samples, centers)  # (P, S)
    cover = D <= radii[None] - MARGIN
    count = cover.sum(axis=1)
    radii = radii.copy()
    keep = np.ones(len(radii), dtype=bool)
    for k in fixed + np.argsort(-radii[fixed:], kind="stable"):
        exclusive = cover[:, k] & (count == 1)
        count -= cover[:, k]
        if not exclusive.any():
            keep[k] = False
            cover[:, k] = False
            continue
        radii[k] = float(D[exclusive, k].max()) + MARGIN
        cover[:, k] = D[:, k] <= radii[k] - MARGIN
        count += cover[:, k]
    return centers[keep], radii[keep]


def _grow_to_cover(samples: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Grow radii until every sample is MARGIN inside a sphere, each time by the least growth.

    The sample farthest outside is taken first; it grows the sphere that needs the least growth.
    Returns the new radii.
    """
    radii = radii.copy()
    gap = distances(samples, centers) - radii[None] + MARGIN  # (P, S): > 0 where outside
    need = gap.min(axis=1)
    while True:
        worst = int(np.argmax(need))
        if need[worst] <= 0:
            return radii
        k = int(np.argmin(gap[worst]))
        grow = gap[worst, k]
        radii[k] += grow
        gap[:, k] -= grow
        np.minimum(need, gap[:, k], out=need)


class _BodyFit:
    """One body's samples and candidate spheres, from which covers at any δ are drawn.

    With ``seeds`` (k, 4) given spheres, the covers keep them first and add fitted spheres only for
    the samples more than :data:`SEED_GAP` outside them.
    """

    def __init__(self, pieces: list[Piece], rng: np.random.Generator, seeds: np.ndarray | None = None):
        self.pieces = pieces
        self.T = np.concatenate([p.triangles() for p in pieces])
        self.tris = TriangleSet(self.T)
        lo, hi = self.T.reshape(-1, 3).min(axis=0), self.T.reshape(-1, 3).max(axis=0)
        self.area = float(
            0.5
            * np.linalg.norm(np.cross(self.T[:, 1] - self.T[:, 0], self.T[:, 2] - self.T[:, 0]), axis=1).sum()
        )
        spacing = min(SPACING, 0.1 * float(np.max(hi - lo)))
        spacing = max(spacing, float(np.sqrt(0.7 * self.area / MAX_SAMPLES_BODY)))  # bounded memory
        self.samples = grid_points(self.T, spacing)
        self.candidates = _medial_candidates(self.T, self.tris, rng)
        self.rho = self._inner_radius(self.candidates)
        self.seeds = np.zeros((0, 4)) if seeds is None else np.asarray(seeds, dtype=float).reshape(-1, 4)
        self.targets = np.ones(self.samples.shape[0], dtype=bool)
        if self.seeds.shape[0]:
            outside = (distances(self.samples, self.seeds[:, :3]) - self.seeds[None, :, 3]).min(axis=1)
            self.targets = outside > SEED_GAP
        self.weight = self.area * float(self.targets.mean()) if self.targets.size else 0.0
        self.D = distances(self.samples[self.targets], self.candidates, np.float32)  # (P, C), to rank only

    def _inner_radius(self, C: np.ndarray) -> np.ndarray:
        """ρ(c): the radius of a ball about c inside the body (0 where none is known).

        For c inside a solid piece (winding number ≥ 1/2), its distance to that piece's
        triangles (the largest over such pieces); otherwise its distance to all the triangles.
        """
        rho = self.tris.nearest(C)[0]
        if len(self.pieces) > 1:
            for p in self.pieces:
                if p.center is None:
                    continue
                T = p.triangles()
                inside = winding_numbers(C, T) >= 0.5
                if inside.any():
                    rho[inside] = np.maximum(rho[inside], TriangleSet(T).nearest(C[inside])[0])
        return rho

    def cover(self, delta: float) -> tuple[np.ndarray, np.ndarray]:
        """Return spheres (centres (S, 3), radii (S,)): the given ones, then fitted ones at protrusion δ.

        The fitted ones cover every target sample with MARGIN: greedy over the candidates (radius
        ρ + δ), then over the samples left (themselves candidates), then shrunk (:func:`_shrink`).
        """
        centers, radii = self.seeds[:, :3], self.seeds[:, 3]
        if self.targets.any():
            reach = (self.rho + delta - MARGIN).astype(np.float32)
            covered_by = self.D <= reach[None]
            chosen = _greedy_cover(covered_by)
            centers = np.concatenate([centers, self.candidates[chosen]])
            radii = np.concatenate([radii, self.rho[chosen] + delta])
            left = ~covered_by[:, chosen].any(axis=1)
            if left.any():
                c_own, r_own = self._own_cover(self.samples[self.targets][left], delta)
                centers, radii = np.concatenate([centers, c_own]), np.concatenate([radii, r_own])
        targets = self.samples[self.targets]
        return _shrink(targets, centers, radii, fixed=self.seeds.shape[0])

    def _own_cover(self, S: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
        """Spheres centred at samples S (each its own candidate, radius ρ + δ) covering them all.

        Greedy within blocks of :data:`BLOCK` samples taken along their first principal axis,
        so that memory stays bounded.
        """
        r = self.tris.nearest(S)[0] + delta
        order = np.argsort(
            (S - S.mean(axis=0)) @ np.linalg.svd(S - S.mean(axis=0), full_matrices=False)[2][0]
        )
        centers, radii = [], []
        for b in range(0, S.shape[0], BLOCK):
            idx = order[b : b + BLOCK]
            own = _greedy_cover(distances(S[idx], S[idx]) <= (r[idx] - MARGIN)[None])
            centers.append(S[idx][own])
            radii.append(r[idx][own])
        return np.concatenate(centers), np.concatenate(radii)

    def prove(self, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Grow to cover the samples, then prove containment of every piece (:func:`prove_cover`)."""
        radii = _grow_to_cover(self.samples, centers, radii)
        for k in (3, 4):
            group = [s for s in (p.simplices() for p in self.pieces) if s.shape[1] == k]
            if group:
                radii = prove_cover(np.concatenate(group), centers, radii)
        return radii


def _allocate(fits: dict[int, _BodyFit], budget: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Choose each body's δ from :data:`LADDER`: least Σ area · δ within ``budget`` fitted spheres.

    The area of a body with given spheres counts in the proportion of its samples they miss.
    All bodies start at the largest δ; the step (one body to its next smaller δ) that buys the
    most area · Δδ per added sphere is taken while the total stays within the budget. Covers are
    computed only for the levels the search looks at.
    """
    top = len(LADDER) - 1
    options: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def option(i: int, level: int) -> tuple[np.ndarray, np.ndarray]:
        if (i, level) not in options:
            options[i, level] = fits[i].cover(LADDER[level])
        return options[i, level]

    def added(i: int, level: int) -> int:
        return len(option(i, level)[1]) - fits[i].seeds.shape[0]

    level = dict.fromkeys(fits, top)
    total = sum(added(i, top) for i in fits)
    while True:
        best, best_ratio = None, -1.0
        for i in fits:
            if level[i] == 0:
                continue
            extra = added(i, level[i] - 1) - added(i, level[i])
            if total + extra > budget:
                continue
            ratio = fits[i].weight * (LADDER[level[i]] - LADDER[level[i] - 1]) / max(extra, 0.5)
            if ratio > best_ratio:
                best, best_ratio = i, ratio
        if best is None:
            break
        total += added(best, level[best] - 1) - added(best, level[best])
        level[best] -= 1
    return {i: option(i, level[i]) for i in fits}


def fit_proxy(
    bodies: tuple[Body, ...],
    *,
    spheres=None,
    budget: int = BUDGET,
    delta: float | None = None,
    seed: int = 0,
    cache: bool = True,
) -> SphereProxy:
    """Return the sphere proxy of ``bodies``, proved to contain every shape (module notes).

    Parameters
    ----------
    bodies : tuple of Body
        The arm's bodies (shapes in their joint frames).
    spheres : dict of int to ndarray (k, 4), optional
        Given spheres per body index, rows x, y, z, r [m] in the body's joint frame (a
        spherized URDF): kept (first, in order), completed by fitted spheres where the shapes
        stick out of them by more than :data:`SEED_GAP`, grown where by less (the least
        growth). Bodies without an entry are fitted.
    budget : int
        Most fitted spheres in all (given ones not counted): each body's protrusion δ is
        chosen from :data:`LADDER` to minimize Σ area · δ within it (see :func:`_allocate`);
        when even the largest δ needs more, the largest is used. Default :data:`BUDGET`.
    delta : float, optional
        One protrusion δ [m] for the fitted spheres of every body instead (then ``budget`` is
        not used).
    seed : int
        Seed of the candidates' choice (the fit is deterministic for a given seed).
    cache : bool
        Keep the result in the planner cache folder, keyed by a hash of the bodies, the
        options and this module's source, and take it from there next time after proving
        again that it contains every piece (see :func:`_cached`). Default True.

    Raises
    ------
    InvalidInput
        Bad options.
    """
    budget = check_count(budget, "budget", cap=100_000)
    if delta is not None:
        delta = check_positive(delta, "delta [m]", min=2 * MARGIN, max=1.0)
    seed = check_count(seed, "seed", min=0, cap=2**32 - 1)
    spheres = {int(i): np.asarray(v, dtype=float).reshape(-1, 4) for i, v in (spheres or {}).items()}
    pieces = {i: [p for s in b.shapes for p in tessellate(s)] for i, b in enumerate(bodies)}
    pieces = {i: p for i, p in pieces.items() if p}
    source = "spheres" if spheres else "fitted"
    key = _fit_key(bodies, spheres, budget, delta, seed)
    if cache:
        found = _cached(key, pieces, source)
        if found is not None:
            return found
    fits = {i: _BodyFit(p, np.random.default_rng([seed, i]), spheres.get(i)) for i, p in pieces.items()}
    if delta is not None:
        chosen = {i: f.cover(delta) for i, f in fits.items()}
    else:
        chosen = _allocate(fits, budget)
    body_of, centers, radii, inflation = [], [], [], []
    for i in sorted(chosen):
        c, r0 = chosen[i]
        r = fits[i].prove(c, r0)
        body_of.append(np.full(len(r), i, dtype=np.int64))
        centers.append(c)
        radii.append(r)
        inflation.append(r - r0)
    if not body_of:
        proxy = SphereProxy(np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0), np.zeros(0), source)
    else:
        proxy = SphereProxy(
            np.concatenate(body_of),
            np.concatenate(centers),
            np.concatenate(radii),
            np.concatenate(inflation),
            source,
        )
    if cache:
        _store(key, proxy)
    return proxy


def _fit_key(bodies, spheres: dict, budget: int, delta: float | None, seed: int) -> str:
    """SHA-256 of everything the fit depends on: the fitting code's source, the options, the bodies."""
    from planner._native import file_digest
    from planner.collision import cover, pieces

    h = hashlib.sha256()
    for module in (__file__, cover.__file__, pieces.__file__):  # the code that decides the fit
        h.update(file_digest(str(module)).encode())
    h.update(
        repr((budget, delta, seed, LADDER, MARGIN, SPACING, FLOOR, TESSELLATION_TOL, CANDIDATES)).encode()
    )
    h.update(repr((SEED_GAP, SLACK, np.__version__)).encode())
    for i, b in enumerate(bodies):
        h.update(f"|{i}:{b.name}:{b.joint}:{len(b.shapes)}".encode())
        for s in b.shapes:
            h.update(f"{s.kind}{s.dims}".encode())
            h.update(np.ascontiguousarray(s.pose).tobytes())
            if s.vertices is not None and s.faces is not None:
                h.update(np.ascontiguousarray(s.vertices).tobytes())
                h.update(np.ascontiguousarray(s.faces).tobytes())
        if i in spheres:
            h.update(b"seeds")
            h.update(np.ascontiguousarray(spheres[i]).tobytes())
    return h.hexdigest()


def _cache_file(key: str) -> str | None:
    """Path of the cached fit for ``key``, or None when the cache folder fails its check."""
    import os

    from planner._native import cache_dir, cache_problem

    folder = cache_dir()
    if cache_problem(folder) is not None:
        return None
    return os.path.join(folder, f"proxy-{key[:32]}.npz")


def _cached(key: str, pieces: dict, source: str) -> SphereProxy | None:
    """Return the cached proxy for ``key`` if its file passes every check, else None.

    Checks: the folder is owner-only (:func:`planner._native.cache_problem`), the file is a
    regular file not writable by others whose SHA-256 matches its ``.sha256`` record, it loads
    without pickles, the arrays make a valid :class:`SphereProxy` of the same bodies, and
    :func:`prove_cover` proves again, without growing anything, that the spheres contain every
    piece. A file that fails is ignored (and overwritten by the next fit).
    """
    import os
    import stat

    from planner._native import file_digest

    path = _cache_file(key)
    if path is None or not os.path.isfile(path):
        return None
    try:
        st = os.lstat(path)
        with open(path + ".sha256", encoding="ascii") as fh:
            recorded = fh.read().strip()
        if not stat.S_ISREG(st.st_mode) or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return None
        if file_digest(path) != recorded:
            return None
        with np.load(path, allow_pickle=False) as data:
            proxy = SphereProxy(data["body"], data["centers"], data["radii"], data["inflation"], source)
    except (OSError, ValueError, KeyError, UnicodeDecodeError, InvalidInput):
        return None
    if set(np.unique(proxy.body).tolist()) != set(pieces):
        return None
    for i, body_pieces in pieces.items():
        mine = proxy.body == i
        C, R = proxy.centers[mine], proxy.radii[mine]
        for k in (3, 4):
            group = [s for s in (p.simplices() for p in body_pieces) if s.shape[1] == k]
            if group and not np.array_equal(prove_cover(np.concatenate(group), C, R), R):
                return None
    return proxy


def _store(key: str, proxy: SphereProxy) -> None:
    """Write ``proxy`` to the cache (atomically, with its SHA-256 record); failures are ignored."""
    import os

    from planner._atomic import atomic_path
    from planner._native import file_digest

    path = _cache_file(key)
    if path is None:
        return
    try:
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez(
                tmp, body=proxy.body, centers=proxy.centers, radii=proxy.radii, inflation=proxy.inflation
            )
            record = file_digest(tmp)
        os.chmod(path, 0o600)
        with atomic_path(path + ".sha256") as tmp_record:
            with open(tmp_record, "w", encoding="ascii") as fh:
                fh.write(record + "\n")
        os.chmod(path + ".sha256", 0o600)
    except OSError:
        return
