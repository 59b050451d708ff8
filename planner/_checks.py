"""Input validation shared by the public functions (never ``assert`` for user input)."""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput


def as_vector(value, n: int, name: str = "q") -> np.ndarray:
    """Return ``value`` as a finite float array of shape (n,), else raise InvalidInput."""
    arr = _as_float(value, name, f"({n},)")
    if arr.shape != (n,):
        raise InvalidInput(f"{name} must have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite, got {arr.tolist()}")
    return arr


def as_matrix(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    """Return ``value`` as a finite float array of the given shape (-1 = any length)."""
    arr = _as_float(value, name, str(shape))
    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape, strict=True)):
        want = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ")"
        raise InvalidInput(f"{name} must have shape {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite (it contains NaN or inf)")
    return arr


def as_pose(value, name: str = "T", *, tol: float = 1e-6) -> np.ndarray:
    """Return ``value`` as a (4, 4) rigid transform, else raise InvalidInput.

    The rotation block must satisfy ‖RᵀR − I‖∞ ≤ tol and det R > 0, the last row
    must be (0, 0, 0, 1).
    """
    T = as_matrix(value, (4, 4), name)
    R = T[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > tol or np.linalg.det(R) <= 0:
        raise InvalidInput(f"{name} is not a rigid transform: its rotation block is not orthonormal")
    if np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        raise InvalidInput(f"{name} is not a homogeneous transform: last row must be (0, 0, 0, 1)")
    return T


def _as_float(value, name: str, want: str) -> np.ndarray:
    if isinstance(value, (str, bytes)):
        raise InvalidInput(f"{name} must be a numeric array of shape {want}, got {type(value).__name__}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput(
            f"{name} must be a numeric array of shape {want}, got {type(value).__name__}"
        ) from None
    return arr
