"""Any serial arm from a URDF file, through Pinocchio's parser."""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin

from planner.errors import InvalidInput
from planner.robots.arm import Arm


def from_urdf(path, *, tip: str) -> Arm:
    """Load the chain from the URDF root to frame ``tip``; joint limits from the URDF.

    Joints not on the path to ``tip`` are locked at zero (``pin.buildReducedModel``).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InvalidInput(f"URDF file not found: {path}")
    try:
        model = pin.buildModelFromUrdf(path)
    except (RuntimeError, ValueError) as exc:
        raise InvalidInput(f"cannot parse URDF {path}: {exc}") from None
    if not model.existFrame(tip):
        names = sorted({f.name for f in model.frames if f.name != "universe"})
        raise InvalidInput(f"tip frame {tip!r} not found in {path}; frames: {names}")
    support = set(model.supports[model.frames[model.getFrameId(tip)].parentJoint])
    locked = [j for j in range(1, model.njoints) if j not in support]
    if locked:
        model = pin.buildReducedModel(model, locked, pin.neutral(model))
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
        raise InvalidInput(f"{path}: every joint on the chain to {tip!r} needs finite limits lower < upper")
    return Arm(model, tip, name=model.name or os.path.basename(path))
