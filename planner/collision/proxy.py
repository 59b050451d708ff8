"""The sphere proxy of an arm's bodies (first version: one bounding sphere per body).

Each body gets one sphere about the centre of its shapes' bounding points, of the radius that
holds every shape (mesh vertices; a primitive's bounding ball). Conservative by construction,
loose; the fitted, proved-tight proxy replaces it.
"""

from __future__ import annotations

import numpy as np

from planner.collision.bodies import Body, SphereProxy

__all__ = ["fit_proxy"]


def _bounding_sphere(body: Body) -> tuple[np.ndarray, float]:
    """Return a centre (3,) and radius [m] of a ball holding every shape of ``body``."""
    points = []
    for s in body.shapes:
        if s.kind == "mesh":
            assert s.vertices is not None
            points.append(s.vertices @ s.pose[:3, :3].T + s.pose[:3, 3])
        else:
            points.append(s.pose[:3, 3][None])
    center = np.concatenate(points).mean(axis=0)
    radius = 0.0
    for s in body.shapes:
        if s.kind == "mesh":
            assert s.vertices is not None
            v = s.vertices @ s.pose[:3, :3].T + s.pose[:3, 3]
            radius = max(radius, float(np.max(np.linalg.norm(v - center, axis=1))))
        else:
            radius = max(radius, float(np.linalg.norm(s.pose[:3, 3] - center)) + s.bounding_radius())
    return center, radius * (1.0 + 1e-12) + 1e-9


def fit_proxy(bodies: tuple[Body, ...], *, spheres=None) -> SphereProxy:
    """Return a conservative sphere proxy of ``bodies`` (one bounding sphere per body for now).

    ``spheres`` ({body index: (k, 4) rows x, y, z, r in the body's joint frame}) is accepted
    and not yet used.
    """
    centers, radii = [], []
    for body in bodies:
        c, r = _bounding_sphere(body)
        centers.append(c)
        radii.append(r)
    n = len(bodies)
    return SphereProxy(
        np.arange(n, dtype=np.int64), np.array(centers).reshape(n, 3), np.array(radii), np.zeros(n), "fitted"
    )
