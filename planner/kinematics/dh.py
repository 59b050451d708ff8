"""Standard Denavit–Hartenberg tables and their forward kinematics.

Asfour & Dillmann eq. 1 (standard DH):

    A_i(θ_i) = Rz(θ_i + offset_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)

and eq. 2, T_tcp(θ) = A_1 A_2 … A_n. Lengths in metres, angles in radians.
This module is an independent implementation, written from the equation, that the
tests hold the Pinocchio model against.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class DHTable:
    """A standard DH table: arrays of shape (n,) for a, alpha, d, offset, lower, upper.

    ``lengths`` keeps the named link lengths the table was made from (e.g. ``l_s``).
    """

    a: np.ndarray
    alpha: np.ndarray
    d: np.ndarray
    offset: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    lengths: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.a)


def dh_matrix(theta, d, a, alpha) -> np.ndarray:
    """Eq. 1: A = Rz(θ) Tz(d) Tx(a) Rx(α), vectorized over θ of shape (...,) → (..., 4, 4)."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    A = np.zeros(theta.shape + (4, 4))
    A[..., 0, 0] = ct
    A[..., 0, 1] = -ca * st
    A[..., 0, 2] = sa * st
    A[..., 0, 3] = a * ct
    A[..., 1, 0] = st
    A[..., 1, 1] = ca * ct
    A[..., 1, 2] = -sa * ct
    A[..., 1, 3] = a * st
    A[..., 2, 1] = sa
    A[..., 2, 2] = ca
    A[..., 2, 3] = d
    A[..., 3, 3] = 1.0
    return A


def dh_fk(table: DHTable, q, *, upto: int | None = None) -> np.ndarray:
    """Product A_1 … A_k of eq. 2 (k = ``upto`` or n), vectorized: q (..., n) → (..., 4, 4)."""
    q = np.asarray(q, dtype=float)
    k = table.n if upto is None else upto
    T = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
    for i in range(k):
        T = T @ dh_matrix(q[..., i] + table.offset[i], table.d[i], table.a[i], table.alpha[i])
    return T
