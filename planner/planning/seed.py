"""The global seed: a proven-free joint-space polyline from the start to one of the goals.

RRT-Connect (Kuffner & LaValle 2000) between a tree rooted at the start and one tree rooted
at every goal configuration, then shortcut. Every edge of both trees is proven free by
:class:`~planner.planning.segments.Segments` (conservative advancement on the exact model's
pair bounds, not a resolution), and so is every shortcut, so the returned polyline is free at
every point, not only at its vertices.

* **extend** (tree T toward a target x): from T's nearest node q (Euclidean in the joints), the
  point q + min(1, ε / ‖x − q‖) (x − q) — or, where the screen meets an obstacle on the way,
  half of the part before it — is added when its clearance bound is at least the margin plus
  ``state_clearance`` (or keeps half of q's excess, when q is tighter) and the segment from q
  is free; ``connect`` extends toward x until it is reached or an extension fails.
* **loop**: a direct segment start → goal is tried first, nearest goal first; then each
  iteration draws x uniformly in the joint limits, extends one tree toward it and connects the
  other to the new node, and the trees swap roles.
* **shortcut**: a greedy pass keeps, from each kept vertex, the farthest later vertex it can see;
  then ``shortcuts`` random attempts join two points drawn uniformly along the polyline's
  length (a point inside an edge splits it: its halves are parts of a proven segment).

Deterministic for a given ``rng`` state: the result depends only on the draws and the model,
not on time. The time limit is a last stop (:class:`~planner.errors.NotConverged`), as is the
iteration budget.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from planner.errors import NotConverged
from planner.planning.segments import Segments

__all__ = ["SeedPath", "seed_path", "shortcut"]


@dataclass(frozen=True)
class SeedPath:
    """A proven-free polyline and how it was found.

    Attributes
    ----------
    vertices : ndarray (V, n)
        [rad] From the start to a goal configuration, V ≥ 2, after shortcutting.
    goal : int
        Index of the goal configuration it ends at.
    iterations : int
        RRT-Connect iterations (0: the direct segment was free).
    nodes : int
        Nodes of both trees at the end.
    raw_vertices : int
        Vertices of the tree path before shortcutting.
    lazy : bool
        Whether the path came from the lazy search (edges screened while searching, the path's
        proven after); False: the direct segment or the search proving every edge.
    """

    vertices: np.ndarray
    goal: int
    iterations: int
    nodes: int
    raw_vertices: int
    lazy: bool


class _Tree:
    """A tree of configurations with their bounds ℓ (E,) and parent links (−1 at a root)."""

    def __init__(self, roots: np.ndarray, bounds: list[np.ndarray]):
        k, n = roots.shape
        cap = max(64, 4 * k)
        self.Q = np.empty((cap, n))
        self.L = np.empty((cap, bounds[0].shape[0]))
        self.parent = np.full(cap, -1, dtype=np.int64)
        self.size = 0
        for q, ell in zip(roots, bounds, strict=True):
            self.add(q, ell, -1)

    def add(self, q: np.ndarray, ell: np.ndarray, parent: int) -> int:
        if self.size == self.Q.shape[0]:
            grow = self.Q.shape[0]
            self.Q = np.concatenate([self.Q, np.empty_like(self.Q[:grow])])
            self.L = np.concatenate([self.L, np.empty_like(self.L[:grow])])
            self.parent = np.concatenate([self.parent, np.full(grow, -1, dtype=np.int64)])
        i = self.size
        self.Q[i], self.L[i], self.parent[i] = q, ell, parent
        self.size += 1
        return i

    def nearest(self, q: np.ndarray) -> int:
        diff = self.Q[: self.size] - q
        return int(np.argmin(np.einsum("ij,ij->i", diff, diff)))

    def branch(self, i: int) -> list[int]:
        """Return the node indices from node i up to its root."""
        out = [i]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return out


_TRAPPED, _ADVANCED, _REACHED = 0, 1, 2


class _Search:
    """One RRT-Connect search (the state shared by extend and connect).

    ``lazy``: an edge is only screened (:meth:`Segments.screened`; at ``screen_margin``, a
    larger margin, from nodes clear of it), and the path found is proven afterwards;
    else every edge is proven as it is added. Either way a new node's
    clearance bound must be ≥ the segments' target plus ``state_clearance``, or at least its
    parent's (a tree may grow out of a tight start or goal, never into a tighter place).
    """

    def __init__(
        self,
        segments: Segments,
        step: float,
        state_clearance: float,
        *,
        lazy: bool,
        screen_margin: float | None = None,
    ):
        self.segments = segments
        self.step = step
        self.floor = segments.target + state_clearance
        self.target = segments.target
        self.lazy = lazy
        self.screen_margin = np.inf if screen_margin is None else float(screen_margin)

    def extend(self, tree: _Tree, x: np.ndarray) -> tuple[int, int]:
        """Extend ``tree`` toward x: (status, index of the new node or −1)."""
        i = tree.nearest(x)
        q = tree.Q[i]
        d = x - q
        dist = float(np.sqrt(d @ d))
        if dist == 0.0:
            return _REACHED, i
        reached = dist <= self.step
        new = x.copy() if reached else q + (self.step / dist) * d
        seg = self.segments
        wide = float(np.min(tree.L[i])) >= self.screen_margin
        s = seg.reach(q, new, margin=self.screen_margin if wide else None)
        if s < 1.0:  # blocked: keep what the screen passed, half of it when the step is long
            if s == 0.0:
                return _TRAPPED, -1
            new, reached = q + 0.5 * s * (new - q), False
        ell = seg.bounds(new)
        tight = self.target + 0.5 * (float(np.min(tree.L[i])) - self.target)
        if ell.size and float(ell.min()) < min(self.floor, tight):
            return _TRAPPED, -1
        if not self.lazy and not seg.free(q, new, bounds_a=tree.L[i], screen=False):
            return _TRAPPED, -1
        j = tree.add(new, ell, i)
        return (_REACHED if reached else _ADVANCED), j

    def connect(self, tree: _Tree, x: np.ndarray) -> tuple[int, int]:
        """Extend ``tree`` toward x until it is reached or trapped: (status, last node)."""
        last = -1
        while True:
            status, j = self.extend(tree, x)
            if status == _TRAPPED:
                return status, last
            last = j
            if status == _REACHED:
                return status, j


def seed_path(
    segments: Segments,
    start: np.ndarray,
    goals: np.ndarray,
    *,
    rng: np.random.Generator,
    step: float,
    max_iterations: int,
    shortcuts: int,
    state_clearance: float = 0.005,
    deadline: float | None = None,
    screen_margin: float | None = None,
) -> SeedPath:
    """Return a proven-free, shortcut polyline from ``start`` (n,) to one of ``goals`` (k, n).

    Parameters
    ----------
    segments : Segments
        The sound segment test of the collision model.
    start, goals : arrays
        [rad] Free configurations (checked by the caller), goals nearest to the start first.
    rng : numpy.random.Generator
        The only source of randomness.
    step : float
        [rad] RRT-Connect's extension length ε (Euclidean in the joints).
    max_iterations : int
        Iteration budget; exhausted → NotConverged.
    shortcuts : int
        Random shortcut attempts after the greedy pass.
    state_clearance : float
        [m] A new tree node's clearance bound must be ≥ the margin + this.
    deadline : float, optional
        ``time.perf_counter()`` value after which the search stops (NotConverged): a last stop.
    screen_margin : float, optional
        [m] The lazy search's screen margin (:meth:`Segments.hits`), larger than the model's
        so that the edges it passes are likely to be proven (default: the model's).

    Raises
    ------
    NotConverged
        The budget or the deadline ran out; the message gives the iterations and tree sizes.
    """
    start_bounds = segments.bounds(start)
    goal_bounds = [segments.bounds(g) for g in goals]
    for k, g in enumerate(goals):
        if segments.free(start, g, bounds_a=start_bounds):
            return SeedPath(np.stack([start, g]), k, 0, 1 + len(goals), 2, False)
    count = 0
    for lazy in (True, False):
        search = _Search(
            segments, step, state_clearance, lazy=lazy, screen_margin=screen_margin if lazy else None
        )
        found = _rrt_connect(
            search, start, start_bounds, goals, goal_bounds, rng, max_iterations - count, deadline
        )
        raw, goal, iterations, nodes = found
        count += iterations
        proven = _proven(segments, raw)
        if proven is not None:
            vertices = shortcut(segments, proven, rng=rng, attempts=shortcuts)
            return SeedPath(vertices, goal, count, nodes, raw.shape[0], lazy)
    raise NotConverged(  # pragma: no cover - the proven search returns proven edges
        "the seed search found no proven-free path", status="unproven", solver="rrt-connect"
    )


def _proven(segments: Segments, path: np.ndarray, *, depth: int = 3) -> np.ndarray | None:
    """Return ``path`` with every edge proven free, edges that fail split at their middle.

    An edge whose proof fails is halved (its midpoint must be screened free) and each half
    proven, down to ``depth`` halvings; None when some edge cannot be proven so.
    """
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        pieces = _prove(segments, a, b, depth)
        if pieces is None:
            return None
        out += pieces
    return np.array(out)


def _prove(segments: Segments, a: np.ndarray, b: np.ndarray, depth: int) -> list[np.ndarray] | None:
    """Return the vertices after a of a proven a → b (b last), halving where the proof fails; or None."""
    if segments.free(a, b, screen=False):
        return [b]
    if depth == 0:
        return None
    m = 0.5 * (a + b)
    if not segments.screened(a, m):
        return None
    first = _prove(segments, a, m, depth - 1)
    second = None if first is None else _prove(segments, m, b, depth - 1)
    return None if first is None or second is None else first + second


def _rrt_connect(search: _Search, start, start_bounds, goals, goal_bounds, rng, budget: int, deadline):
    """Run RRT-Connect: return (path (V, n), goal index, iterations, nodes), or raise NotConverged."""
    arm = search.segments.model.arm
    lower, upper = arm.lower, arm.upper
    a = _Tree(start[None, :], [start_bounds])
    b = _Tree(np.asarray(goals, dtype=float), goal_bounds)
    trees = [a, b]
    for it in range(1, budget + 1):
        if deadline is not None and time.perf_counter() > deadline:
            raise NotConverged(
                f"the seed search (RRT-Connect) reached the time limit after {it - 1} iterations "
                f"(trees of {a.size} and {b.size} nodes) without joining start and goal",
                status="time_limit",
                solver="rrt-connect",
            )
        x = rng.uniform(lower, upper)
        grow, other = trees[(it - 1) % 2], trees[it % 2]
        status, j = search.extend(grow, x)
        if status == _TRAPPED:
            continue
        status, m = search.connect(other, grow.Q[j])
        if status != _REACHED:
            continue
        start_side, goal_side = (
            (grow.branch(j), other.branch(m)) if grow is a else (other.branch(m), grow.branch(j))
        )
        raw = np.concatenate([a.Q[start_side[::-1]], b.Q[goal_side[1:]]])
        return raw, int(goal_side[-1]), it, a.size + b.size
    raise NotConverged(
        f"the seed search (RRT-Connect) used its iteration budget ({budget} iterations; trees of "
        f"{a.size} and {b.size} nodes) without joining start and goal; raise max_iterations or "
        "check that the goal is reachable",
        status="max_iterations",
        solver="rrt-connect",
    )


def shortcut(segments: Segments, path: np.ndarray, *, rng: np.random.Generator, attempts: int) -> np.ndarray:
    """Return a shorter proven-free polyline with the same ends (module docstring).

    ``path`` (V, n) must be proven free edge by edge; every new edge is proven by ``segments``.
    """
    path = np.asarray(path, dtype=float)
    kept = [0]
    i, last = 0, path.shape[0] - 1
    while i < last:
        j = last
        while j > i + 1 and not segments.free(path[i], path[j]):
            j -= 1
        kept.append(j)
        i = j
    out = path[kept]
    for _ in range(attempts):
        if out.shape[0] < 3:
            break
        lengths = np.linalg.norm(np.diff(out, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        u, v = np.sort(rng.uniform(0.0, cum[-1], 2))
        ka = min(int(np.searchsorted(cum, u, side="right")) - 1, len(lengths) - 1)
        kb = min(int(np.searchsorted(cum, v, side="right")) - 1, len(lengths) - 1)
        if kb <= ka:
            continue
        pa = out[ka] + (u - cum[ka]) / lengths[ka] * (out[ka + 1] - out[ka]) if lengths[ka] > 0 else out[ka]
        pb = out[kb] + (v - cum[kb]) / lengths[kb] * (out[kb + 1] - out[kb]) if lengths[kb] > 0 else out[kb]
        before = (u - cum[ka]) + float(np.sum(lengths[ka + 1 : kb])) + (v - cum[kb])
        if np.linalg.norm(pb - pa) >= before * (1.0 - 1e-9):
            continue
        if segments.free(pa, pb):
            out = np.concatenate([out[: ka + 1], pa[None], pb[None], out[kb + 1 :]])
    return _drop_repeats(out)


def _drop_repeats(path: np.ndarray) -> np.ndarray:
    """Remove vertices equal to the one before (zero-length edges)."""
    keep = np.r_[True, np.any(np.diff(path, axis=0) != 0.0, axis=1)]
    return path[keep]
