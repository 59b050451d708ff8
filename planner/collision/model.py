"""CollisionModel: an arm's exact and proxy geometry against a scene, at configurations q.

One model, two views of the same pairs (see ``docs/collision.md``, "Distances"):

* the **exact pairs** (:attr:`CollisionModel.pairs`): every body with shapes against every scene
  object, and the arm's self pairs (:meth:`ArmGeometry.self_pairs`, the SRDF's disabled pairs
  left out), minus the pairs the scene allows (MoveIt's allowed collision matrix). They decide
  every verdict: :meth:`~CollisionModel.in_collision`, :meth:`~CollisionModel.clearance`,
  :meth:`~CollisionModel.pair_lower_bounds`;
* the **proxy pairs** (:attr:`CollisionModel.proxy_pairs`): for each exact pair, every sphere of
  its body against every shape of the object (or every sphere of the other body): smooth signed
  distances with their exact Jacobians (:meth:`~CollisionModel.proxy_distances`, one row per
  proxy pair). :meth:`~CollisionModel.signed_distances` gives one row per exact pair: the least
  of its proxy distances and the minimizer's Jacobian row (optionally clipped at ``far``).

Because the proxy spheres contain the exact shapes, a proxy distance never exceeds the exact
distance of its pair where it is positive: an exact pair whose proxy minimum is ≥ the margin is
free without asking the exact model. That is the broadphase of :meth:`in_collision`, with
a second screen that proves contacts (a witness point of one side, a vertex or a corner, inside
the other side's solid by more than the margin) and a third, a separation certificate found by
GJK on the shapes' support functions (:func:`planner.collision.distance.gjk`): only the
pairs none of them decides go to coal, nearest first, stopping at the first contact.
"""

from __future__ import annotations

from typing import NamedTuple, NoReturn

import numpy as np

from planner._checks import (
    MAX_BATCH,
    MAX_LENGTH,
    MAX_MAGNITUDE,
    as_matrix,
    as_vector,
    check_number,
    check_positive,
    show,
)
from planner._silence import silenced
from planner.collision import distance
from planner.collision.bodies import ArmGeometry
from planner.collision.exact import DISTANCE_TOL, ExactModel
from planner.errors import InvalidInput

__all__ = ["CollisionModel", "ExactPair", "ProxyPair", "MAX_PROXY_PAIRS"]

#: Most proxy pairs of one model: the Jacobian of all of them is P × n doubles (56 MB for
#: 10⁶ pairs and 7 joints). A scene that needs more is refused before anything is built.
MAX_PROXY_PAIRS = 1_000_000

_FLOAT64 = np.dtype(np.float64)  # native float64 (a dtype of another byte order is another object)
_STRIDE = (8,)  # the strides of a contiguous float64 vector


class ExactPair(NamedTuple):
    """One exact pair: ``kind`` "world" (body ``a``, scene object ``b``) or "self" (bodies a, b).

    ``names`` are the body's and the object's (or the two bodies') names; ``proxy`` the range
    of its proxy pairs in :attr:`CollisionModel.proxy_pairs`.
    """

    kind: str
    a: int
    b: int
    names: tuple[str, str]
    proxy: range


class ProxyPair(NamedTuple):
    """One proxy pair: ``kind`` "world" (sphere ``a``, scene object ``b``, its shape ``shape``).

    Or ``kind`` "self" (spheres ``a`` and ``b``, ``shape`` = 0); ``pair`` is the index of its
    exact pair. Sphere indices are those of ``arm.geometry.proxy``.
    """

    kind: str
    a: int
    b: int
    shape: int
    pair: int


def _world(scene) -> tuple[list[tuple[str, tuple]], frozenset]:
    """Return the scene's objects as (name, shapes) and its allowed pairs of names (empty for None)."""
    if scene is None:
        return [], frozenset()
    try:
        objects = [(str(o.name), tuple(o.shapes)) for o in scene.objects]
        allowed = frozenset(frozenset(p) for p in scene.allowed)
    except (AttributeError, TypeError):
        raise InvalidInput(
            f"scene: expected a planner.collision.Scene (or None for an empty world), got {show(scene)}"
        ) from None
    return objects, allowed


class CollisionModel:
    """Exact collision checks and proxy signed distances of an arm in a scene.

    Parameters
    ----------
    arm : planner.robots.Arm
        An arm with collision geometry (``arm.geometry``, an :class:`ArmGeometry` with a sphere
        proxy), e.g. from ``planner.robots.from_urdf(path, tip=..., srdf=..., spheres=...)``.
    scene : planner.collision.Scene or None
        The obstacles, posed in the arm's base frame [m], and the allowed pairs of names; None
        for an empty world (self-collision only).
    margin : float
        Required clearance [m], 0 ≤ margin ≤ MAX_LENGTH: :meth:`in_collision` is "an exact
        pair's distance < margin".

    Attributes
    ----------
    arm, scene, margin
        As given.
    pairs : tuple of ExactPair
        The exact pairs in a fixed order: world pairs (body-major, objects in scene order),
        then self pairs (in :meth:`ArmGeometry.self_pairs` order).
    proxy_pairs : tuple of ProxyPair
        The proxy pairs, grouped by exact pair in the same order: the rows of
        :meth:`proxy_distances`.
    kernel : planner.collision.distance.Kernel
        The compiled proxy distances (or their NumPy reference without a compiler).
    exact : planner.collision.exact.ExactModel
        The Pinocchio GeometryModel and coal pairs of the exact pairs.

    Raises
    ------
    InvalidInput
        An arm without geometry or proxy, a body with shapes but no proxy sphere, a scene of
        another type, a margin out of range, more than :data:`MAX_PROXY_PAIRS` proxy pairs, a
        world mesh without volume.

    Notes
    -----
    Not thread-safe: the model keeps one workspace; use one per thread. It pickles as its arm,
    scene and margin (rebuilt on the other side), so it can be sent to worker processes.
    """

    def __init__(self, arm, scene=None, *, margin: float = 0.0):
        geometry = getattr(arm, "geometry", None)
        if not isinstance(geometry, ArmGeometry):
            raise InvalidInput(
                "CollisionModel: the arm has no collision geometry (arm.geometry is None): load it "
                "with planner.robots.from_urdf(path, tip=..., srdf=..., spheres=...) from a URDF "
                "with <collision> elements"
            )
        proxy = geometry.proxy
        if proxy is None or len(proxy) == 0:
            raise InvalidInput(f"CollisionModel: the arm's geometry ({geometry.source}) has no sphere proxy")
        self.arm = arm
        self.scene = scene
        self.margin = check_number(margin, "margin [m]", min=0.0, max=MAX_LENGTH)
        objects, allowed = _world(scene)
        bodies = geometry.bodies
        spheres_of = [np.flatnonzero(proxy.body == i) for i in range(len(bodies))]
        for i, body in enumerate(bodies):
            if body.shapes and not len(spheres_of[i]):
                raise InvalidInput(
                    f"CollisionModel: body {body.name!r} has shapes but no proxy sphere: "
                    "the proxy would not contain it"
                )
        exact: list[tuple[str, int, int]] = []
        for a, body in enumerate(bodies):
            for o, (name, _) in enumerate(objects):
                if body.shapes and frozenset((body.name, name)) not in allowed:
                    exact.append(("world", a, o))
        for a, b in geometry.self_pairs():
            A, B = bodies[a], bodies[b]
            if A.shapes and B.shapes and frozenset((A.name, B.name)) not in allowed:
                exact.append(("self", a, b))
        count = sum(
            len(spheres_of[a]) * (len(objects[b][1]) if kind == "world" else len(spheres_of[b]))
            for kind, a, b in exact
        )
        if count > MAX_PROXY_PAIRS:
            raise InvalidInput(
                f"CollisionModel: this arm and scene make {count} proxy pairs, beyond the cap of "
                f"{MAX_PROXY_PAIRS}: split the scene or use fewer spheres"
            )
        self._build(bodies, proxy, objects, exact, spheres_of)

    def _build(self, bodies, proxy, objects, exact, spheres_of) -> None:
        """Lay out the kernel's arrays and the exact model.

        Solids: the world's shapes (frame 0), then the exact solids of the bodies in pairs.
        Clouds (witness points): one per body, then one per world shape. Tests of a world pair
        (A, o): A's points against o's exact solids (proof only: the proxy measures o's solid
        itself), o's points against A's exact solids (inner: the spheres cover A's surface, not
        its inside); of a self pair: each body's points against the other's exact solids (inner).
        """
        solids: list[distance.Solid] = []
        shape_solid: list[list[int]] = []
        world_cloud: list[list[int]] = []
        for _, shapes in objects:
            shape_solid.append([len(solids) + k for k in range(len(shapes))])
            world_cloud.append([len(bodies) + len(solids) + k for k in range(len(shapes))])
            solids += [distance.solid_of(s, 0) for s in shapes]
        clouds = [distance.cloud(body.shapes) for body in bodies]
        clouds += [distance.witness_points(s) for _, shapes in objects for s in shapes]
        cloud_joint = [b.joint for b in bodies] + [0] * (len(clouds) - len(bodies))
        body_solid: dict[int, list[int]] = {}
        supports = solids[:]  # the world's shapes, then every shape of the bodies in pairs
        body_support: dict[int, range] = {}
        for i in sorted({a for _, a, _ in exact} | {b for kind, _, b in exact if kind == "self"}):
            own = [distance.solid_of(s, bodies[i].joint) for s in bodies[i].shapes]
            body_support[i] = range(len(supports), len(supports) + len(own))
            supports += own
            exact_own = [s for s in own if s.exact]
            body_solid[i] = list(range(len(solids), len(solids) + len(exact_own)))
            solids += exact_own
        # the kernel numbers the spheres body by body: internal sphere i is proxy sphere order[i]
        order = np.argsort(proxy.body, kind="stable")
        first = np.searchsorted(proxy.body[order], np.arange(len(bodies) + 1))
        blocks: list[tuple[int, int, int, int, int]] = []
        proxy_pairs: list[ProxyPair] = []
        records: list[ExactPair] = []
        tests = []
        sides = []
        self._convex: list[bool] = []  # per exact pair: each side one convex solid
        for e, (kind, a, b) in enumerate(exact):
            one = body_support[a]
            other = range(shape_solid[b][0], shape_solid[b][-1] + 1) if kind == "world" else body_support[b]
            convex = len(one) == len(other) == 1 and supports[one[0]].exact and supports[other[0]].exact
            sides.append((one.start, one.stop, other.start, other.stop, int(convex)))
            self._convex.append(bool(convex))
            start = len(proxy_pairs)
            if kind == "world":
                k0 = shape_solid[b][0]
                blocks.append((0, first[a], first[a + 1], k0, k0 + len(shape_solid[b])))
                proxy_pairs += [
                    ProxyPair("world", int(s), b, k, e)
                    for s in spheres_of[a]
                    for k in range(len(shape_solid[b]))
                ]
                names = (bodies[a].name, objects[b][0])
                tests.append(
                    [(a, k, False) for k in shape_solid[b] if solids[k].exact]
                    + [(c, k, True) for c in world_cloud[b] for k in body_solid[a]]
                )
            else:
                blocks.append((1, first[a], first[a + 1], first[b], first[b + 1]))
                proxy_pairs += [
                    ProxyPair("self", int(s), int(t), 0, e) for s in spheres_of[a] for t in spheres_of[b]
                ]
                names = (bodies[a].name, bodies[b].name)
                tests.append([(a, k, True) for k in body_solid[b]] + [(b, k, True) for k in body_solid[a]])
            records.append(ExactPair(kind, a, b, names, range(start, len(proxy_pairs))))
        self.pairs = tuple(records)
        self.proxy_pairs = tuple(proxy_pairs)
        layout = distance.Layout(
            self.arm.joints,
            [bodies[i].joint for i in proxy.body[order]],
            proxy.centers[order],
            proxy.radii[order],
            solids,
            blocks,
            tests,
            cloud_joint,
            clouds,
            supports,
            sides,
        )
        self.kernel = distance.Kernel(layout, distance.library())
        self._shape = (self.arm.n,)
        self._callbacks: list = []
        self.exact = ExactModel(self.arm, bodies, objects, exact, margin=self.margin)

    def __reduce__(self):
        """Pickle as (arm, scene, margin): rebuilt on unpickling (the kernel holds raw pointers)."""
        return (_rebuild, (self.arm, self.scene, self.margin))

    def __repr__(self) -> str:
        """Return a one-line summary: the arm, the pair counts, the margin."""
        return (
            f"CollisionModel({self.arm.name!r}, {len(self.pairs)} exact pairs, "
            f"{len(self.proxy_pairs)} proxy pairs, margin={self.margin:g} m)"
        )

    # -- inputs ---------------------------------------------------------------------------------
    def _q(self, q) -> np.ndarray:
        """Return q as a float (n,) array; the kernel checks finiteness and bound (see _refuse)."""
        # the common case without a copy: a contiguous native float64 (n,) array (the checks
        # that cost least: the dtype object, the shape and the strides compared as they are)
        if type(q) is np.ndarray and q.dtype is _FLOAT64 and q.shape == self._shape and q.strides == _STRIDE:
            return q
        return as_vector(q, self.arm.n, "q", bound=MAX_MAGNITUDE)

    def _refuse(self, q: np.ndarray) -> NoReturn:
        """Raise the message of a q that the kernel refused (not finite, or beyond the bound)."""
        as_vector(q, self.arm.n, "q", bound=MAX_MAGNITUDE)
        raise InvalidInput(f"q: expected finite joint values within ±{MAX_MAGNITUDE:g}, got {q.tolist()}")

    @staticmethod
    def _index(pairs, count: int, what: str) -> np.ndarray:
        """Return ``pairs`` as an int32 array of indices 0 … count − 1 (of exact or proxy pairs)."""
        idx = np.asarray(pairs)
        if idx.ndim != 1 or not (idx.size == 0 or np.issubdtype(idx.dtype, np.integer)):
            raise InvalidInput(f"pairs: expected a 1-D array of {what} indices, got {show(pairs)}")
        if idx.size and (int(idx.min()) < 0 or int(idx.max()) >= count):
            raise InvalidInput(
                f"pairs: expected {what} indices 0 … {count - 1}, got {int(idx.min())} … {int(idx.max())}"
            )
        return np.ascontiguousarray(idx, dtype=np.int32)

    # -- exact ----------------------------------------------------------------------------------
    def _exact_contact(self, q: np.ndarray, cand: np.ndarray, low: np.ndarray) -> bool:
        """Check the candidate exact pairs with coal, nearest proxy first; stop at the first contact."""
        exact = self.exact
        with silenced():
            exact.place(q)
            return any(exact.collides(int(e)) for e in cand[np.argsort(low, kind="stable")])

    def _screened(self, q: np.ndarray) -> bool:
        res = self.kernel.screen(q, self.margin)
        if res is None:
            self._refuse(q)
        status, cand, low = res
        if status != 2:
            return status == 1
        return self._exact_contact(q, cand, low)

    def in_collision(self, q) -> bool:
        """Return whether some exact pair is closer than the margin at q (n,) [rad].

        Exact: the arm's shapes (meshes, primitives) against each other (self pairs) and the
        scene, the allowed pairs left out. The proxy clears the pairs it can, witness points prove
        contacts where they can, coal decides the rest.
        """
        return self._screened(self._q(q))

    def in_collision_batch(self, Q) -> np.ndarray:
        """Return :meth:`in_collision` of each row of Q (M, n) [rad]: a bool array (M,).

        M ≤ MAX_BATCH. The screens run in the compiled kernel over all rows; the rows they
        leave undecided go to coal one by one.
        """
        Q = as_matrix(Q, (-1, self.arm.n), "Q", bound=MAX_MAGNITUDE, cap=MAX_BATCH)
        status = self.kernel.screen_batch(Q, self.margin)
        out = status == 1
        undecided = np.flatnonzero(status == 2)
        if undecided.size:
            with silenced():  # once for the loop (the inner uses are a counter)
                for k in undecided:
                    out[k] = self._screened(np.ascontiguousarray(Q[k]))
        return out

    def clearance(self, q) -> float:
        """Return the exact clearance at q: min over :attr:`pairs` of coal's distance [m].

        Positive where the arm is free (the smallest distance between two shapes of an exact
        pair), ≤ 0 in contact (minus the penetration depth of a convex pair); +inf without pairs.
        Branch and bound on the proxy: a pair whose proxy minimum is ≥ the best exact distance so
        far cannot be nearer and is not computed.
        """
        return self.nearest_pair(q)[0]

    def nearest_pair(self, q) -> tuple[float, ExactPair | None]:
        """Return (:meth:`clearance` at q [m], the exact pair that attains it, or None without pairs)."""
        q = self._q(q)
        low = self.kernel.minima(q)
        if low is None:
            self._refuse(q)
        best, which = np.inf, None
        with silenced():
            self.exact.place(q)
            for e in np.argsort(low, kind="stable"):
                if low[e] >= best:
                    break
                d = self.exact.distance(int(e))
                if d < best:
                    best, which = d, self.pairs[int(e)]
        return float(best), which

    def pair_lower_bounds(self, q, *, threshold: float | None = None) -> np.ndarray:
        """Per exact pair, a proven lower bound ℓ_e(q) [m] on the distance between its shapes.

        ℓ_e is the pair's proxy minimum where that is ≥ ``threshold`` [m] (default the margin;
        ``inf``: never). Below it, the exact distance less its solver's tolerance: for two convex
        solids, the kernel's GJK bound (converged to 10⁻¹² relative, less 10⁻⁹ m); otherwise
        max(proxy minimum, GJK bound on the convex hulls, coal's distance − DISTANCE_TOL). The
        distance bounded is the unsigned one (0 when the shapes touch or overlap).

        Returns
        -------
        ndarray (E,)
            In the order of :attr:`pairs`.
        """
        q = self._q(q)
        if threshold is None:
            cut = self.margin
        elif isinstance(threshold, (int, float, np.floating)) and threshold == np.inf:
            cut = np.inf  # the exact distance of every pair
        else:
            cut = check_number(threshold, "threshold [m]", max=MAX_LENGTH)
        low = self.kernel.minima(q, cut)
        if low is None:
            self._refuse(q)
        need = [e for e in np.flatnonzero(low < cut) if not self._convex[e]]
        if need:
            with silenced():
                self.exact.place(q)
                for e in need:
                    low[e] = max(low[e], self.exact.distance(int(e)) - DISTANCE_TOL)
        return low

    # -- proxy ----------------------------------------------------------------------------------
    def signed_distances(
        self, q, *, far: float = np.inf, pairs=None, return_index: bool = False
    ) -> tuple[np.ndarray, ...]:
        """Per exact pair, its proxy signed distance d_e [m] and Jacobian row ∂d_e/∂q, at q (n,) [rad].

        d_e = min(far, min_i d_i) over the proxy pairs i of exact pair e (:attr:`pairs`, its
        ``proxy`` range; d_i the rows of :meth:`proxy_distances`): the least signed distance
        between the body's spheres and the object's solids (or the other body's spheres),
        negative where they overlap. Where it is positive it is a lower bound on the exact
        pair's distance (the spheres contain the shapes). Row e of J is the row of the
        minimizing proxy pair i_e, the first in :attr:`proxy_pairs` order on a tie, and 0 where
        d_e = far (the clip is constant there). Exact wherever the minimizer is unique and
        d_e < far. At a tie d_e is not differentiable: its one-sided derivative along δq is the
        least of the tied rows' ∂d_i/∂q · δq, never above the returned row's.

        One row per exact pair (E: 98 … 252 for the MotionBenchMaker Panda, against 3,405 …
        5,197 proxy pairs), as Drake's ``ComputeSignedDistancePairwiseClosestPoints`` and pink
        give one per collision pair. The kernel evaluates only the proxy pairs that can attain
        the minimum (bounds from the ball holding each side's spheres: the supporting plane of
        the convex φ at its centre, the distance between the balls; from the last call's
        minimizers when q is within 0.2 rad of the last call's), then the minimizer's row; the
        result is the same as the minimum over every row of :meth:`proxy_distances`, whatever
        the calls before.

        Parameters
        ----------
        q : array (n,)
        far : float
            The clip [m]: 0 < far ≤ MAX_LENGTH, or ``inf`` (the default: no clip, every pair's
            own distance and row, as the name promises). A finite ``far`` (like Drake's
            ``max_distance``) is faster: an exact pair whose balls are ≥ far apart costs one
            ball test and gets d_e = far, J row 0. Keep it above the margin an optimizer or
            damper acts on.
        pairs : array of int, optional
            Exact pair indices (into :attr:`pairs`); the rows come in this order.
        return_index : bool
            Also return i_e, int (E,) (or (len(pairs),)): the index in :attr:`proxy_pairs` of
            each minimizer (−1 where d_e = far, or for an exact pair without proxy pairs).

        Returns
        -------
        d : ndarray (E,) or (len(pairs),)
            In the order of :attr:`pairs` (or of ``pairs``) [m].
        J : ndarray (E, n) or (len(pairs), n)
            ∂d/∂q [m/rad]; column-major (Fortran order).
        index : ndarray of int
            Only with ``return_index``.
        """
        q = self._q(q)
        if not (type(far) is float and (far == np.inf or 0.0 < far <= MAX_LENGTH)):
            unclipped = isinstance(far, (int, float, np.floating)) and far == np.inf
            far = np.inf if unclipped else check_positive(far, "far [m]", max=MAX_LENGTH)
        idx = None if pairs is None else self._index(pairs, len(self.pairs), "exact pair")
        res = self.kernel.exact_distances(q, float(far), idx, index=bool(return_index))
        if res is None:
            self._refuse(q)
        return res if return_index else res[:2]

    def proxy_distances(self, q, *, pairs=None) -> tuple[np.ndarray, np.ndarray]:
        """Every proxy pair's signed distance d [m] and Jacobian J = ∂d/∂q at q (n,) [rad].

        World pair (sphere s, solid k): d = φ_k(c_s) − r_s; self pair: d = ‖c_s − c_t‖ − r_s − r_t
        (negative inside); J rows nᵀ J_c(s) and nᵀ (J_c(s) − J_c(t)), n the unit normal
        (:mod:`planner.collision.distance` gives the equations and the one-sided choices where d
        is not differentiable). The rows of :attr:`proxy_pairs`, P of them: what a smooth
        optimizer that keeps its own active set of sphere pairs needs (:meth:`signed_distances`
        gives the least of them per exact pair).

        Parameters
        ----------
        q : array (n,)
        pairs : array of int, optional
            Proxy pair indices (the optimizer's active set); the rows come in this order.

        Returns
        -------
        d : ndarray (P,) or (len(pairs),)
        J : ndarray (P, n) or (len(pairs), n)
            Column-major (Fortran order: the kernel writes each column of a block contiguously).
        """
        q = self._q(q)
        idx = None if pairs is None else self._index(pairs, len(self.proxy_pairs), "proxy pair")
        res = self.kernel.distances(q, idx)
        if res is None:
            self._refuse(q)
        return res

    def casadi_function(self, *, name: str = "proxy_distances"):
        """Return a ``casadi.Function`` d(q): (n, 1) → (P, 1), with its exact Jacobian (P, n).

        A ``casadi.Callback`` that calls :meth:`proxy_distances`; its Jacobian is a second
        callback returning J. Use it in an ``nlpsol`` built with MX; the second derivatives are
        not provided: IPOPT needs ``hessian_approximation = "limited-memory"``. The model keeps a
        reference to the callbacks (they must outlive the solver).
        """
        from planner._checks import as_name

        fn = _distance_callback(self, as_name(name, "name"))
        self._callbacks.append(fn)
        return fn

    def certify(self, trajectory, **options):
        """Certify a motion's clearance: :func:`planner.collision.certificate.certify` (self, ...).

        Returns a :class:`~planner.collision.certificate.Certificate`; ``options`` are those of
        ``certify`` (``tol``, ``exact_within``, ``max_evaluations``).
        """
        from planner.collision.certificate import certify

        return certify(self, trajectory, **options)


def _rebuild(arm, scene, margin: float) -> CollisionModel:
    return CollisionModel(arm, scene, margin=margin)


def _distance_callback(model: CollisionModel, name: str):
    """Return the casadi.Callback d(q) of the model's proxy distances, with its Jacobian callback."""
    import casadi as ca

    n, P = model.arm.n, len(model.proxy_pairs)

    def values(arg) -> tuple[np.ndarray, np.ndarray]:
        q = np.ascontiguousarray(np.asarray(arg, dtype=float).ravel())
        return model.proxy_distances(q)

    class Jacobian(ca.Callback):
        def __init__(self, name: str, opts: dict):
            ca.Callback.__init__(self)
            self.construct(name, opts)

        def get_n_in(self):
            return 2  # q and the (unused) nominal output

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(n, 1) if i == 0 else ca.Sparsity.dense(P, 1)

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(P, n)

        def eval(self, arg):
            return [ca.DM(values(arg[0])[1])]

    class Distances(ca.Callback):
        def __init__(self, name: str):
            ca.Callback.__init__(self)
            self._jacobians: list = []
            self.construct(name, {})

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(n, 1)

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(P, 1)

        def eval(self, arg):
            return [ca.DM(values(arg[0])[0])]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            jac = Jacobian(name, opts)
            self._jacobians.append(jac)  # CasADi holds it by a raw pointer: keep it alive
            return jac

    return Distances(name)
