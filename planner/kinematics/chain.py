"""The joint frames of a revolute chain for many configurations at once, in NumPy.

For configurations Q (N, n), joint j's frame before its own motion is
F_j = F_{j−1} · M_{j−1}(q_{j−1}) · P_j (P_j its placement, M its rotation about its axis by
Rodrigues' formula, I + sin q K + (1 − cos q) K²): its origin o_j and its axis u_j = R_j a_j
in the base frame, and the last joint's frame after its motion, from which the tip follows.
"""

from __future__ import annotations

import numpy as np

__all__ = ["revolute_frames"]


def revolute_frames(arm, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return (origins (N, n, 3), axes (N, n, 3), R (N, 3, 3), o (N, 3)) of the revolute ``arm`` at Q (N, n).

    ``origins`` and ``axes`` [m, unit] are the joints' in the base frame; (R, o) is the last
    joint's frame after its rotation (the tip is o + R t_tip). Every joint is taken as revolute.
    """
    N = Q.shape[0]
    R = np.broadcast_to(np.eye(3), (N, 3, 3)).copy()
    o = np.zeros((N, 3))
    axes, origins = np.empty((N, arm.n, 3)), np.empty((N, arm.n, 3))
    for j, joint in enumerate(arm.joints):
        o = o + R @ joint.placement[:3, 3]
        R = R @ joint.placement[:3, :3]
        u = np.asarray(joint.axis, dtype=float)
        axes[:, j], origins[:, j] = R @ u, o
        K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        c, s = np.cos(Q[:, j])[:, None, None], np.sin(Q[:, j])[:, None, None]
        R = R @ (np.eye(3) + s * K + (1.0 - c) * (K @ K))
    return origins, axes, R, o
