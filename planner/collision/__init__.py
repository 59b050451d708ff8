"""Collision geometry of arms and scenes, signed distances, and clearance certificates.

One arm, two geometric views: the **exact** one (the URDF's meshes and primitives, through
Pinocchio and coal) gives every verdict ("free", "certified"); the **proxy** (spheres proved to
contain the exact shapes) guides optimization with smooth signed distances and their exact
gradients. This package sits beside :mod:`planner.robots` and imports none of ``ik``,
``control`` or ``trajopt``: they call down into it.
"""

from planner.collision.attached import attach, supports
from planner.collision.bodies import ArmGeometry, Body, SphereProxy
from planner.collision.certificate import Certificate, certify
from planner.collision.cover import Protrusion, protrusion, prove_cover
from planner.collision.geometry import GeometrySource, load_geometry, mesh_is_convex, read_mesh
from planner.collision.model import CollisionModel, ExactPair, ProxyPair
from planner.collision.pieces import Piece, tessellate
from planner.collision.proxy import fit_proxy
from planner.collision.scene import Scene, SceneObject
from planner.collision.shapes import Shape

__all__ = [
    "Shape",
    "Body",
    "SphereProxy",
    "ArmGeometry",
    "attach",
    "supports",
    "GeometrySource",
    "load_geometry",
    "read_mesh",
    "mesh_is_convex",
    "fit_proxy",
    "prove_cover",
    "protrusion",
    "Protrusion",
    "Piece",
    "tessellate",
    "Scene",
    "SceneObject",
    "CollisionModel",
    "ExactPair",
    "ProxyPair",
    "Certificate",
    "certify",
]
