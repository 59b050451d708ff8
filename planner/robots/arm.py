"""The serial arm: one Pinocchio model, read three ways.

* numeric FK and Jacobians through Pinocchio (the source of truth);
* a vectorized NumPy FK over many configurations (``fk_batch``);
* a CasADi expression of the same chain (``fk_symbolic``), generated from the model's
  joint placements and axes, since the PyPI build of Pinocchio has no
  ``pinocchio.casadi``.

All three walk the same list of joints: for joint j with placement M_j (relative to
its parent joint) and unit axis u_j,

    T(q) = Π_j  M_j · Rot(u_j, q_j)      (revolute)   or   M_j · Trans(u_j q_j) (prismatic)

followed by the tip frame's placement. Angles in radians, lengths in metres, poses
are 4×4 homogeneous matrices in the base frame.

An Arm is immutable: its limits and placements are read-only arrays, and ``model``
hands out a copy of the Pinocchio model, so results cached per arm (the optimizer's
compiled problems, the IK's parameters) can never go stale. :meth:`Arm.with_limits`
returns a new arm with other limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from planner._checks import (
    MAX_BATCH,
    MAX_JOINTS,
    MAX_LENGTH,
    MAX_MAGNITUDE,
    as_label,
    as_limits,
    as_matrix,
    as_vector,
    check_number,
)
from planner.errors import InvalidInput
from planner.kinematics.dh import DHTable

if TYPE_CHECKING:
    from planner.collision.bodies import ArmGeometry
    from planner.collision.geometry import GeometrySource
    from planner.robots.capsules import CapsuleGeometry

__all__ = ["Arm", "JointAxis"]


@dataclass(frozen=True)
class JointAxis:
    """One joint of the chain.

    ``placement`` (4, 4) relative to the previous joint, unit ``axis`` (3,) in the joint
    frame, ``revolute`` (else prismatic).
    """

    placement: np.ndarray
    axis: np.ndarray
    revolute: bool


_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def frame_id(model: pin.Model, name: str) -> int | None:
    """Return the index of the frame ``name`` of ``model``, or None when it has none of that name.

    A URDF may name a link and a joint alike (the SO-100's ``gripper``: the link and the jaw's
    joint), which gives two frames of one name, and Pinocchio's ``getFrameId(name)`` then raises
    a ValueError; the link's (BODY) frame is taken then, else the first of them.
    """
    ids = [i for i, frame in enumerate(model.frames) if frame.name == name]
    if len(ids) > 1:
        bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
        ids = bodies or ids
    return ids[0] if ids else None


def _frozen(a: np.ndarray) -> np.ndarray:
    """Return a read-only float copy of ``a``."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _joint_axis(jmodel) -> tuple[np.ndarray, bool]:
    name = jmodel.shortname()
    for kind, revolute in (("JointModelR", True), ("JointModelP", False)):
        if name in (kind + "X", kind + "Y", kind + "Z"):
            return _AXES[name[-1]], revolute
    if name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.asarray(jmodel.extract().axis, dtype=float).ravel()
        if not (np.all(np.isfinite(axis)) and abs(np.linalg.norm(axis) - 1.0) <= 1e-9):
            raise InvalidInput(f"joint axis: expected a unit vector, got {axis.tolist()}")
        return axis, name == "JointModelRevoluteUnaligned"
    raise InvalidInput(
        f"joint type {name} is not supported: an Arm is a chain of 1-DOF revolute or "
        "prismatic joints (planner.robots.from_urdf loads continuous joints as revolute ones)"
    )


class Arm:
    """A serial arm backed by a Pinocchio model.

    Parameters
    ----------
    model : pinocchio.Model
        A serial chain: joint j's parent is joint j − 1, every joint has one DOF.
    tip : str
        Name of the frame whose pose is the hand pose.
    name : str, optional
        Human-readable name (``"armar7"``, ``"hoap2"``, the URDF's robot name).
    dh : DHTable, optional
        The DH table the model was built from, when there is one.
    v_max : float or array (n,), optional
        Joint velocity limits [rad/s or m/s], e.g. a URDF's ``velocity`` attributes
        (:func:`planner.robots.from_urdf` passes them). None: the arm states none. The
        controllers, the optimizer and the retiming use them as their default velocity
        bound.
    geometry : ArmGeometry, GeometrySource or CapsuleGeometry, optional
        The arm's collision geometry, or where to read it on first use of
        :attr:`geometry` (:func:`planner.robots.from_urdf` passes a
        :class:`~planner.collision.geometry.GeometrySource`, the built-in arms a
        :class:`~planner.robots.capsules.CapsuleGeometry`). None: the arm has none.

    Attributes
    ----------
    n : int
        Number of joints.
    lower, upper : ndarray (n,), read-only
        Joint position limits [rad or m].
    v_max : ndarray (n,), read-only, or None
        Joint velocity limits [rad/s or m/s] when the arm has them.
    joint_names : tuple of str
    geometry : ArmGeometry or None
        Collision geometry (bodies, disabled pairs, sphere proxy), read on first access and
        kept; None for an arm without any.
    """

    def __init__(
        self,
        model: pin.Model,
        tip: str,
        *,
        name: str = "arm",
        dh: DHTable | None = None,
        v_max=None,
        geometry: ArmGeometry | GeometrySource | CapsuleGeometry | None = None,
    ):
        if not isinstance(model, pin.Model):
            raise InvalidInput(f"model: expected a pinocchio.Model, got a {type(model).__name__}")
        tip = as_label(tip, "tip")
        name = as_label(name, "name")
        if dh is not None and not isinstance(dh, DHTable):
            raise InvalidInput(f"dh: expected a DHTable or None, got a {type(dh).__name__}")
        if not 1 <= model.njoints - 1 <= MAX_JOINTS:
            raise InvalidInput(f"an Arm has 1 to {MAX_JOINTS} joints, this model has {model.njoints - 1}")
        if frame_id(model, tip) is None:
            frames = [f.name for f in model.frames]
            raise InvalidInput(f"tip frame {tip!r} is not in the model; frames: {frames}")
        if model.nq != model.nv or model.nq != model.njoints - 1:
            raise InvalidInput(
                f"an Arm needs one DOF per joint (nq={model.nq}, nv={model.nv}, joints={model.njoints - 1})"
            )
        joints = []
        for j in range(1, model.njoints):
            if model.parents[j] != j - 1:
                raise InvalidInput(
                    f"joint {model.names[j]!r} does not follow the previous one: not a serial chain"
                )
            axis, revolute = _joint_axis(model.joints[j])
            placement = _frozen(_placement(model.jointPlacements[j], model.names[j]))
            joints.append(JointAxis(placement, _frozen(axis), revolute))
        self._model = pin.Model(model)  # a private copy: the caller's model may change later
        self.data = self._model.createData()
        self.name = name
        self.tip = tip
        self.dh = dh
        self.frame_id = frame_id(model, tip)
        frame = model.frames[self.frame_id]
        if frame.parentJoint != model.njoints - 1:
            raise InvalidInput(f"tip frame {tip!r} is not attached after the last joint of the chain")
        self.tip_placement = _frozen(_placement(frame.placement, tip))
        self.joints = tuple(joints)
        self.n = model.nq
        lower, upper = as_limits(
            np.array(model.lowerPositionLimit, dtype=float),
            np.array(model.upperPositionLimit, dtype=float),
            self.n,
            f"joint limits of {name}",
            bound=MAX_MAGNITUDE,
        )
        self.lower, self.upper = _frozen(lower), _frozen(upper)
        self.v_max = None if v_max is None else _frozen(_velocity_limits(v_max, self.n))
        self.joint_names = tuple(model.names[j] for j in range(1, model.njoints))
        self._geometry_source = _geometry_argument(geometry, self.n)

    def __repr__(self) -> str:
        """Return ``Arm('<name>', n=<joints>, tip='<tip frame>')``."""
        return f"Arm({self.name!r}, n={self.n}, tip={self.tip!r})"

    def __setattr__(self, key: str, value: object) -> None:
        """Set an attribute once (in the constructor); an Arm is immutable afterwards."""
        if key in self.__dict__:
            raise AttributeError(f"an Arm is immutable: {key!r} cannot be changed (see Arm.with_limits)")
        object.__setattr__(self, key, value)

    @property
    def geometry(self) -> ArmGeometry | None:
        """The collision geometry (ArmGeometry), or None when the arm has none.

        Read from its source on first access (meshes loaded, proxy fitted) and kept.
        """
        if "_geometry" not in self.__dict__:
            source = self._geometry_source
            loaded = source if source is None or not hasattr(source, "load") else source.load(self._model)
            # kept once (a concurrent first access keeps the first): the Arm stays immutable
            self.__dict__.setdefault("_geometry", loaded)
        return self.__dict__["_geometry"]

    def exact_geometry(self):
        """Return the collision geometry's exact shapes (an ArmGeometry or None), the proxy not needed.

        The geometry already read (:attr:`geometry`) when it has been; else it is read from its
        URDF without fitting the sphere proxy (which takes seconds to minutes on some arms'
        meshes) and not kept: for drawing the shapes (:mod:`planner.view`), not for distances.
        """
        if "_geometry" in self.__dict__:
            return self.__dict__["_geometry"]
        source = self._geometry_source
        if source is None or not hasattr(source, "load"):
            return source
        from planner.collision.geometry import GeometrySource

        if not isinstance(source, GeometrySource):  # e.g. capsules: no proxy to leave out
            return source.load(self._model)
        return source.load(self._model, proxy=False)

    @property
    def geometry_urdf(self) -> str | None:
        """The URDF file the collision geometry is (or is to be) read from, without reading it; or None."""
        if "_geometry" in self.__dict__:
            return getattr(self.__dict__["_geometry"], "source", None) or None
        return getattr(self._geometry_source, "urdf", None)

    @property
    def model(self) -> pin.Model:
        """A copy of the Pinocchio model (the arm's own stays unchanged)."""
        return pin.Model(self._model)

    def with_limits(self, *, lower=None, upper=None, v_max=...) -> Arm:
        """Return a new arm with other joint limits (None keeps the current ones).

        ``lower``, ``upper`` (n,) [rad or m]; ``v_max`` (n,) or a number [rad/s or m/s],
        or None for no velocity limits (omitted: kept).
        """
        lower = self.lower if lower is None else as_vector(lower, self.n, "lower", bound=MAX_MAGNITUDE)
        upper = self.upper if upper is None else as_vector(upper, self.n, "upper", bound=MAX_MAGNITUDE)
        lower, upper = as_limits(lower, upper, self.n, "limits", bound=MAX_MAGNITUDE)
        model = pin.Model(self._model)
        model.lowerPositionLimit = np.array(lower)
        model.upperPositionLimit = np.array(upper)
        return Arm(
            model,
            self.tip,
            name=self.name,
            dh=self.dh,
            v_max=self.v_max if v_max is ... else v_max,
            geometry=self.__dict__.get("_geometry", self._geometry_source),
        )

    def with_geometry(self, geometry: ArmGeometry | None) -> Arm:
        """Return the same arm with another collision geometry (e.g. a proxy fitted otherwise).

        ``geometry``: an :class:`~planner.collision.ArmGeometry` whose bodies are on joints 0 … n,
        or None for none. e.g. ``arm.with_geometry(dataclasses.replace(arm.geometry,
        proxy=fit_proxy(arm.geometry.bodies, budget=256)))``.
        """
        from planner.collision.bodies import ArmGeometry

        if geometry is not None and not isinstance(geometry, ArmGeometry):
            raise InvalidInput(f"geometry: expected an ArmGeometry or None, got a {type(geometry).__name__}")
        return Arm(
            pin.Model(self._model), self.tip, name=self.name, dh=self.dh, v_max=self.v_max, geometry=geometry
        )

    # -- numeric (Pinocchio) -------------------------------------------------------
    def check_q(self, q, name: str = "q") -> np.ndarray:
        """Validate a configuration: shape (n,), finite, numeric, within ±MAX_MAGNITUDE [rad or m].

        The bound is :data:`~planner._checks.MAX_MAGNITUDE`; raises InvalidInput.
        """
        return as_vector(q, self.n, as_label(name, "name"), bound=MAX_MAGNITUDE)

    def fk(self, q) -> np.ndarray:
        """Tip pose T(q), shape (4, 4), in the base frame."""
        return self._fk(self.check_q(q))

    def position(self, q) -> np.ndarray:
        """Tip position p(q) [m], shape (3,)."""
        return self._fk(self.check_q(q))[:3, 3].copy()

    def jacobian(self, q) -> np.ndarray:
        """Compute the tip Jacobian (6, n): rows 0–2 linear velocity, 3–5 angular.

        Base-aligned (Pinocchio LOCAL_WORLD_ALIGNED), so ṗ = J[:3] q̇ and ω = J[3:] q̇.
        """
        return self._jacobian(self.check_q(q))

    def _fk(self, q: np.ndarray) -> np.ndarray:
        """Unchecked FK for hot loops (q already validated)."""
        pin.forwardKinematics(self._model, self.data, q)
        return pin.updateFramePlacement(self._model, self.data, self.frame_id).homogeneous

    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        """Unchecked Jacobian for hot loops (q already validated)."""
        return pin.computeFrameJacobian(
            self._model, self.data, q, self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )

    def within_limits(self, q, *, tol: float = 0.0) -> bool:
        """Return True when lower − tol ≤ q ≤ upper + tol for every joint (tol ≥ 0 [rad or m])."""
        q = self.check_q(q)
        tol = check_number(tol, "tol", min=0.0, max=MAX_MAGNITUDE)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # -- vectorized NumPy ----------------------------------------------------------
    def fk_batch(self, Q) -> np.ndarray:
        """Compute tip poses for many configurations: Q (N, n) → (N, 4, 4), vectorized NumPy.

        N ≤ :data:`~planner._checks.MAX_BATCH` (refused before anything is allocated).
        """
        Q = as_matrix(Q, (-1, self.n), "Q", bound=MAX_MAGNITUDE, cap=MAX_BATCH)
        T = np.broadcast_to(np.eye(4), (Q.shape[0], 4, 4)).copy()
        for j, joint in enumerate(self.joints):
            T = T @ joint.placement
            T = T @ _motion_batch(joint, Q[:, j])
        return T @ self.tip_placement

    # -- symbolic (CasADi) ---------------------------------------------------------
    def fk_symbolic(self, q):
        """Return the same chain as a CasADi 4×4 expression of q.

        q is SX or MX, n × 1; or numbers (n,), checked like :meth:`check_q`, giving a DM.
        """
        import casadi as ca

        if not isinstance(q, (ca.SX, ca.MX, ca.DM)):
            q = ca.DM(self.check_q(q))
        if q.numel() != self.n:
            raise InvalidInput(f"q must have {self.n} elements, got {q.numel()}")
        T = ca.DM.eye(4)
        for j, joint in enumerate(self.joints):
            T = ca.mtimes(T, ca.DM(joint.placement))
            T = ca.mtimes(T, _motion_symbolic(joint, q[j]))
        return ca.mtimes(T, ca.DM(self.tip_placement))


def _geometry_argument(geometry, n: int):
    """Check the ``geometry`` argument: None, an ArmGeometry on joints 0 … n, or a source to load."""
    from planner.collision.bodies import ArmGeometry
    from planner.collision.geometry import GeometrySource
    from planner.robots.capsules import CapsuleGeometry

    if geometry is None or isinstance(geometry, (GeometrySource, CapsuleGeometry)):
        return geometry
    if not isinstance(geometry, ArmGeometry):
        raise InvalidInput(
            "geometry: expected an ArmGeometry, a GeometrySource, a CapsuleGeometry or None, "
            f"got a {type(geometry).__name__}"
        )
    bad = [b.name for b in geometry.bodies if b.joint > n]
    if bad:
        raise InvalidInput(f"geometry: bodies {bad} are on a joint beyond the arm's {n} joints")
    return geometry


def _velocity_limits(value, n: int) -> np.ndarray:
    """v_max as (n,): a number or (n,), each finite and > 0 [rad/s or m/s]."""
    v = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 else value
    v = as_vector(v, n, "v_max", bound=MAX_MAGNITUDE)
    if not np.all(v > 0.0):
        raise InvalidInput(f"v_max: expected velocity limits > 0, got {v.tolist()}")
    return v


def _placement(M: pin.SE3, label: str) -> np.ndarray:
    """Return a joint or frame placement as (4, 4), its offset finite and ≤ MAX_LENGTH [m]."""
    T = np.array(M.homogeneous, dtype=float)
    offset = T[:3, 3]
    too_far = np.max(np.abs(offset)) > MAX_LENGTH or np.linalg.norm(offset) > MAX_LENGTH
    if not np.all(np.isfinite(T)) or too_far:
        raise InvalidInput(
            f"placement of {label!r}: expected a finite offset of at most {MAX_LENGTH:g} m, "
            f"got {T[:3, 3].tolist()}"
        )
    return T


def _motion_batch(joint: JointAxis, qj: np.ndarray) -> np.ndarray:
    """Joint motion for a vector of joint values: (N,) → (N, 4, 4) (Rodrigues)."""
    M = np.zeros((qj.shape[0], 4, 4))
    M[:, 3, 3] = 1.0
    u = joint.axis
    if joint.revolute:
        K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        s, c = np.sin(qj)[:, None, None], np.cos(qj)[:, None, None]
        M[:, :3, :3] = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    else:
        M[:, :3, :3] = np.eye(3)
        M[:, :3, 3] = qj[:, None] * u
    return M


def _motion_symbolic(joint: JointAxis, qj):
    import casadi as ca

    u = joint.axis
    M = type(qj).eye(4)  # SX, MX or DM, whichever q is
    if joint.revolute:
        K = ca.DM([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        R = ca.DM.eye(3) + ca.sin(qj) * K + (1.0 - ca.cos(qj)) * ca.mtimes(K, K)
        M[:3, :3] = R
    else:
        M[:3, 3] = qj * ca.DM(u)
    return M
