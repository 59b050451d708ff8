"""Unit quaternions [x, y, z, w] (ROS's order) to rotation matrices and back.

A scene file gives orientations as quaternions q = (x, y, z, w) = (sin(θ/2) u, cos(θ/2)), a
rotation by θ about the unit axis u. Written by hand or rounded, q is rarely of norm 1 to
the last digit, so :func:`rotation` accepts a norm within ``1 ± QUATERNION_TOL`` and
normalizes; a zero or far-from-unit quaternion is a mistake in the file, not a rotation,
and is refused.
"""

from __future__ import annotations

import numpy as np

from planner._checks import as_vector
from planner.errors import InvalidInput

__all__ = ["rotation", "quaternion", "QUATERNION_TOL"]

#: Accepted deviation of ‖q‖ from 1 (a quaternion written with four decimals is within 1e-4).
QUATERNION_TOL = 1e-3


def rotation(q, name: str = "quaternion", *, tol: float = QUATERNION_TOL) -> np.ndarray:
    """Return the rotation matrix (3, 3) of the quaternion q = [x, y, z, w], ‖q‖ within 1 ± tol.

    With q normalized, R = I + 2w [v]ₓ + 2 [v]ₓ², v = (x, y, z), i.e.

        R = [[1 − 2(y² + z²), 2(xy − zw),     2(xz + yw)],
             [2(xy + zw),     1 − 2(x² + z²), 2(yz − xw)],
             [2(xz − yw),     2(yz + xw),     1 − 2(x² + y²)]].

    Raises :class:`~planner.errors.InvalidInput` naming ``name`` for a non-finite q or one
    whose norm is not within 1 ± tol.
    """
    q = as_vector(q, 4, name, bound=2.0)
    norm = float(np.linalg.norm(q))
    if not abs(norm - 1.0) <= tol:
        raise InvalidInput(
            f"{name}: expected a unit quaternion [x, y, z, w] (norm within 1 ± {tol:g}), got norm {norm:.6g}"
        )
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion(R) -> np.ndarray:
    """Return the unit quaternion [x, y, z, w] (4,), w ≥ 0, of the rotation matrix R (3, 3).

    Shepperd's method: of 4w², 4x², 4y², 4z² (1 + tr R, 1 + 2R₀₀ − tr R, ...) the largest is
    taken as the pivot, so the division is by a number ≥ 1 and the result is accurate to
    rounding for every rotation; then q is made w ≥ 0 (q and −q are the same rotation).
    """
    R = np.asarray(R, dtype=float)
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    pivots = (1 + trace, 1 + 2 * R[0, 0] - trace, 1 + 2 * R[1, 1] - trace, 1 + 2 * R[2, 2] - trace)
    k = int(np.argmax(pivots))
    s = 2.0 * np.sqrt(pivots[k])  # = 4 |q_k|
    if k == 0:
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    elif k == 1:
        q = [s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif k == 2:
        q = [(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s]
    out = np.array(q) / np.linalg.norm(q)
    return -out if out[3] < 0 else out
