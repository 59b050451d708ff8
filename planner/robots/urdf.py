"""Any serial arm from a URDF file, through Pinocchio's parser.

A URDF ``continuous`` joint (an unbounded revolute joint) is parsed by Pinocchio as a
``JointModelRUBX/Y/Z`` (or ``RevoluteUnboundedUnaligned``) with two configuration
coordinates (cos q, sin q) and one velocity. An :class:`~planner.robots.Arm` has one
coordinate per joint, so :func:`from_urdf` rebuilds the model with each such joint
replaced by a bounded revolute joint of the same axis and placement, with the range
``continuous_range`` (default [−π, π]): the joint angle q maps to the original
coordinates (cos q, sin q), so the FK and Jacobians are those of the URDF.

Collision geometry (:mod:`planner.collision.geometry`): the arm remembers its URDF (and the
``srdf=`` and ``spheres=`` files) and reads the links' collision shapes the first time
``arm.geometry`` is used, fitting the sphere proxy then, so that the many callers who only need
the kinematics never pay for meshes. Passing ``srdf=`` or ``spheres=`` asks for the geometry,
so it is read (and checked) at once.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from planner._checks import MAX_MAGNITUDE, as_label, as_path, as_vector, check_number, file_problem
from planner._silence import silenced
from planner.collision.geometry import GeometrySource, locked_configuration, read_xml
from planner.errors import InvalidInput
from planner.robots.arm import Arm, frame_id

__all__ = ["from_urdf"]

#: Default range [rad] of a continuous joint: the shortest closed interval on which
#: every angle of the joint, hence every orientation about its axis, is attained.
CONTINUOUS_RANGE = (-np.pi, np.pi)

_BOUNDED = {
    "JointModelRUBX": pin.JointModelRX,
    "JointModelRUBY": pin.JointModelRY,
    "JointModelRUBZ": pin.JointModelRZ,
}


def _bounded_joint(jmodel):
    """Return the bounded revolute joint model with the axis of an unbounded one, else None."""
    name = jmodel.shortname()
    if name in _BOUNDED:
        return _BOUNDED[name]()
    if name == "JointModelRevoluteUnboundedUnaligned":
        # its axis is not exposed in Python: read it from the motion subspace S = (0, u)
        data = jmodel.createData()
        jmodel.calc(data, np.array([1.0, 0.0]))  # (cos q, sin q) at q = 0
        return pin.JointModelRevoluteUnaligned(np.asarray(data.S, dtype=float).ravel()[3:6].copy())
    return None


def _with_bounded_revolutes(model: pin.Model, lo: float, hi: float) -> pin.Model:
    """Copy of ``model`` with every unbounded revolute joint made revolute on [lo, hi].

    Joints keep their parent, placement, name, inertia, effort and velocity limits,
    friction, damping and armature; frames are copied in order, so every frame keeps its
    index, parent joint, parent frame and placement.
    """
    new = pin.Model()
    new.name = model.name
    for j in range(1, model.njoints):
        old = model.joints[j]
        bounded = _bounded_joint(old)
        jmodel = bounded if bounded is not None else old
        iq, iv, nq, nv = old.idx_q, old.idx_v, old.nq, old.nv
        if bounded is not None:
            q_lo, q_hi = np.array([lo]), np.array([hi])
        else:
            q_lo = model.lowerPositionLimit[iq : iq + nq].copy()
            q_hi = model.upperPositionLimit[iq : iq + nq].copy()
        v = slice(iv, iv + nv)
        new_id = new.addJoint(
            int(model.parents[j]),
            jmodel,
            model.jointPlacements[j],
            model.names[j],
            model.lowerEffortLimit[v].copy(),
            model.upperEffortLimit[v].copy(),
            model.lowerVelocityLimit[v].copy(),
            model.upperVelocityLimit[v].copy(),
            q_lo,
            q_hi,
            model.lowerDryFrictionLimit[v].copy(),
            model.upperDryFrictionLimit[v].copy(),
            model.damping[v].copy(),
        )
        new.inertias[new_id] = model.inertias[j]
        iv_new = new.joints[new_id].idx_v
        new.armature[iv_new : iv_new + nv] = model.armature[v]
    for f in list(model.frames)[1:]:  # frame 0 is "universe", already in the new model
        frame = pin.Frame(f.name, f.parentJoint, f.parentFrame, f.placement, f.type, f.inertia)
        new.addFrame(frame, False)  # the joints' inertias already include the bodies
    return new


#: Largest URDF file read [bytes]: a robot description is a few hundred kB.
MAX_URDF_BYTES = 50_000_000


def _check_range(continuous_range) -> tuple[float, float]:
    lo, hi = as_vector(continuous_range, 2, "continuous_range (lo, hi) [rad]", bound=MAX_MAGNITUDE)
    lo, hi = float(lo), float(hi)
    if not hi - lo >= 2 * np.pi - 1e-12:
        raise InvalidInput(
            f"continuous_range must be finite with hi − lo ≥ 2π (so that every angle of a "
            f"continuous joint is reachable), got ({lo!r}, {hi!r})"
        )
    return lo, hi


def from_urdf(
    path,
    *,
    tip: str,
    base: str | None = None,
    locked=None,
    srdf=None,
    spheres=None,
    continuous_range=CONTINUOUS_RANGE,
) -> Arm:
    """Load the chain from the URDF root (or frame ``base``) to frame ``tip``; joint limits from the URDF.

    Joints not on the path to ``tip``, and with ``base`` the joints from the root to it, are
    locked (``pin.buildReducedModel``): at the value ``locked`` gives them, else at zero. Hand
    poses stay in the URDF root's frame (the locked joints' motion is folded into the first
    arm joint's placement), as MoveIt's planning frame is the model's root.
    Position limits come from the URDF's ``<limit lower upper>``, the arm's ``v_max`` from
    its ``velocity`` attributes (None when a joint on the chain has none, or 0).

    Parameters
    ----------
    path : str or os.PathLike
        The URDF file.
    tip : str
        Name of the frame (link or joint) whose pose is the hand pose (a link and a joint of
        the same name: the link).
    base : str, optional
        Name of a frame on the path from the root to ``tip`` where the arm starts: the joints
        up to it (e.g. a mobile base's or a torso's: PR2's ``torso_lift_link``, TIAGo's
        ``torso_lift_link``) are locked, as a MoveIt planning group's chain from its
        ``base_link`` does. Default: the root (every joint on the path is an arm joint).
    locked : mapping of str to float, optional
        Values [rad or m] of locked joints by URDF joint name (joints off the chain, or before
        ``base``); each within its URDF limits. A continuous joint takes its angle. Locked
        joints not named stay at zero.
    srdf : str or os.PathLike, optional
        The arm's SRDF: its ``disable_collisions`` pairs are never checked.
    spheres : str or os.PathLike, optional
        A spherized URDF of the same arm: its spheres seed the collision proxy (checked and
        grown until they contain the exact shapes). Without it the proxy is fitted.
    continuous_range : (float, float)
        Range [rad] given to every ``continuous`` joint on the chain, which is loaded as
        a revolute joint q ∈ [lo, hi]. Default [−π, π], the shortest range on which every
        angle is reached; a wider one (e.g. (−2π, 2π)) lets motions cross ±π. Needs
        hi − lo ≥ 2π.

    Raises
    ------
    InvalidInput
        Missing or malformed file, unknown tip or base frame, a base not on the path to the
        tip, a tip without a joint after the base, a ``locked`` name that is not a locked
        1-DoF joint or a value outside its limits,
        a joint without finite limits, a bad ``continuous_range``, a joint type an
        :class:`Arm` does not support; with ``srdf`` or ``spheres``, anything
        :func:`planner.collision.geometry.load_geometry` refuses (missing meshes, malformed
        or mismatched files). Without them, those errors come on first use of
        ``arm.geometry``.
    """
    lo, hi = _check_range(continuous_range)
    path = as_path(path, "path")
    tip = as_label(tip, "tip")
    if (why := file_problem(path, "URDF")) is not None:
        raise InvalidInput(why)
    if os.path.getsize(path) > MAX_URDF_BYTES:
        raise InvalidInput(f"{path}: larger than {MAX_URDF_BYTES} bytes: not a robot description")
    try:
        with silenced():
            model = pin.buildModelFromUrdf(path)
    except (RuntimeError, ValueError) as exc:
        raise InvalidInput(f"cannot parse URDF {path}: {exc}") from None
    tip_id = frame_id(model, tip)
    if tip_id is None:
        names = sorted({f.name for f in model.frames if f.name != "universe"})
        raise InvalidInput(f"tip frame {tip!r} not found in {path}; frames: {names}")
    tip_joint = model.frames[tip_id].parentJoint
    if tip_joint == 0:
        raise InvalidInput(
            f"tip frame {tip!r} of {path} is fixed to the root: there is no joint between the "
            "base and it; choose a frame after the arm's joints"
        )
    upstream = _upstream(model, base, tip, tip_joint, path)
    support = set(model.supports[tip_joint]) - upstream
    mimics = _mimics(path, model, support, tip)
    support -= {model.getJointId(name) for name in mimics}  # each follows a locked joint: locked
    fixed = [j for j in range(1, model.njoints) if j not in support]
    values = _mimic_values(model, mimics, _locked_values(model, fixed, locked, path), path)
    if fixed:
        configuration = locked_configuration(model, values)
        _unshadow(model, fixed)
        model = pin.buildReducedModel(model, fixed, configuration)
    if any(_bounded_joint(model.joints[j]) is not None for j in range(1, model.njoints)):
        model = _with_bounded_revolutes(model, lo, hi)
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
        raise InvalidInput(f"{path}: every joint on the chain to {tip!r} needs finite limits lower < upper")
    name = model.name if model.name and model.name.isprintable() else os.path.basename(path)
    source = GeometrySource.of(path, srdf=srdf, spheres=spheres, locked=values)
    arm = Arm(model, tip, name=name[:256] or "urdf", v_max=_velocity_limits(model), geometry=source)
    if srdf is not None or spheres is not None:
        arm.geometry  # noqa: B018 - read now: the files were given to be used, so check them now
    return arm


def _unshadow(model: pin.Model, joints: list[int]) -> None:
    """Rename, in place, the joints to be locked that share their name with a link: ``<name> (joint)``.

    ``pin.buildReducedModel`` looks a locked joint's frame up by its name alone and raises a
    ValueError where a link has that name too (the SO-100's ``gripper``: the hand link and the
    jaw's joint). The locked joint is then only a fixed frame of the arm, under the new name.
    """
    links = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    for j in joints:
        name = model.names[j]
        if name not in links:
            continue
        for i, frame in enumerate(model.frames):
            if frame.type == pin.FrameType.JOINT and frame.name == name:
                frame.name = f"{name} (joint)"
                model.frames[i] = frame
        model.names[j] = f"{name} (joint)"


def _mimics(path, model: pin.Model, support: set[int], tip: str) -> dict[str, tuple[str, float, float]]:
    """Return the URDF's ``<mimic>`` joints: name → (the joint it follows, multiplier, offset).

    Pinocchio's model makes every mimic joint a joint of its own. A joint that follows another is
    not one the arm can move on its own: one on the chain (a Panda's ``panda_finger_joint2``
    before ``panda_rightfinger``) whose leader is locked is locked with it; one that follows an
    arm joint, on the chain or not, is refused (an Arm's joints are independent; the joint
    that follows would stay where it was locked while its leader moved).
    """
    arm = {model.names[j] for j in support}
    out = {}
    for joint in read_xml(os.fspath(path), "URDF").findall("joint"):
        mimic = joint.find("mimic")
        name = joint.get("name")
        if mimic is None or name is None or not model.existJointName(name):
            continue
        leader = mimic.get("joint", "")
        try:
            multiplier, offset = float(mimic.get("multiplier", 1.0)), float(mimic.get("offset", 0.0))
        except ValueError:
            multiplier = offset = float("nan")
        if not (np.isfinite(multiplier) and np.isfinite(offset)):
            raise InvalidInput(f"{path}: joint {name!r}: its <mimic> multiplier and offset must be finite")
        if leader in arm:
            raise InvalidInput(
                f"{path}: joint {name!r} follows {leader!r} (<mimic>), a joint of the arm to {tip!r}: "
                "an Arm's joints move independently; choose a tip before "
                f"{leader!r}, or make {name!r} a fixed joint"
            )
        out[name] = (leader, multiplier, offset)
    return out


def _mimic_values(model: pin.Model, mimics, values: dict[str, float], path) -> dict[str, float]:
    """Return the locked values with each mimic joint at multiplier · (its leader's value) + offset.

    A value given for a mimic joint must be that one (the leader's value is its own locked
    value, 0 when not given).
    """
    out = dict(values)
    for name, (leader, multiplier, offset) in mimics.items():
        value = multiplier * values.get(leader, 0.0) + offset
        if name in values and abs(values[name] - value) > 1e-12:
            raise InvalidInput(
                f"locked[{name!r}] = {values[name]:g}, but {name!r} follows {leader!r} in {path}: "
                f"{multiplier:g} · {values.get(leader, 0.0):g} + {offset:g} = {value:g}; "
                f"lock {leader!r} instead"
            )
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 1:
            lo, hi = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
            if not lo - 1e-12 <= value <= hi + 1e-12:
                raise InvalidInput(
                    f"{name!r} follows {leader!r} in {path} to {value:g}, outside its limits [{lo:g}, {hi:g}]"
                )
        if value != 0.0 or name in values:
            out[name] = value
    return out


def _upstream(model: pin.Model, base: str | None, tip: str, tip_joint: int, path) -> set[int]:
    """Return the joints from the root to frame ``base`` (its parent joint included): locked."""
    if base is None:
        return set()
    base = as_label(base, "base")
    base_id = frame_id(model, base)
    if base_id is None:
        names = sorted({f.name for f in model.frames if f.name != "universe"})
        raise InvalidInput(f"base frame {base!r} not found in {path}; frames: {names}")
    base_joint = model.frames[base_id].parentJoint
    if base_joint not in model.supports[tip_joint]:
        raise InvalidInput(
            f"base frame {base!r} of {path} is not on the path from the root to the tip {tip!r}: "
            "choose a link between them"
        )
    if base_joint == tip_joint:
        raise InvalidInput(
            f"base frame {base!r} of {path} moves with the tip {tip!r}: there is no joint between "
            "them; choose a link before the arm's first joint"
        )
    return set(model.supports[base_joint]) - {0}


def _locked_values(model: pin.Model, fixed: list[int], locked, path) -> dict[str, float]:
    """Return ``locked`` checked: names of 1-DoF joints of ``fixed`` → values within their limits.

    A continuous joint (two coordinates in the URDF's model, (cos q, sin q)) takes any angle.
    """
    if locked is None:
        return {}
    if not isinstance(locked, Mapping):
        raise InvalidInput(f"locked must map joint names to values, got {type(locked).__name__}")
    names = {model.names[j]: j for j in fixed}
    if len(locked) > len(names):
        raise InvalidInput(f"locked names {len(locked)} joints; {path} locks {len(names)}: {sorted(names)}")
    out = {}
    for name, value in locked.items():
        name = as_label(name, "a locked joint's name")
        if name not in names:
            what = "an arm joint" if model.existJointName(name) else "not a joint of the URDF"
            raise InvalidInput(f"locked joint {name!r} of {path} is {what}; locked joints: {sorted(names)}")
        value = check_number(value, f"locked[{name!r}]", min=-MAX_MAGNITUDE, max=MAX_MAGNITUDE)
        joint = model.joints[names[name]]
        if joint.nq == 2 and _bounded_joint(joint) is not None:
            out[name] = value
            continue
        if joint.nq != 1:
            raise InvalidInput(
                f"locked joint {name!r} of {path} has {joint.nq} coordinates: give only 1-DoF joints"
            )
        lo, hi = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
        if not lo <= value <= hi:
            raise InvalidInput(
                f"locked[{name!r}] = {value:g} is outside the joint's limits [{lo:g}, {hi:g}] in {path}"
            )
        out[name] = value
    return out


def _velocity_limits(model: pin.Model) -> np.ndarray | None:
    """Return the URDF's joint ``velocity`` limits [rad/s or m/s].

    None when a joint on the chain has none (URDF writes 0 for "not given").
    """
    v = np.array(model.velocityLimit, dtype=float)
    return v if np.all(np.isfinite(v) & (v > 0.0)) else None
