"""Trajectory metrics: jerk, normalized jerk, path length, straightness, limit margin.

Conventions (DESIGN.md):

* Squared jerk  J = ∫ ‖d³x/dt³‖² dt  of the hand position x(t) [m²/s⁵] (or of q(t) with
  ``space="joint"`` [rad²/s⁵]). Rule: the samples are put on a uniform grid of step h
  (cubic-spline resampling if the input is not uniform), padded with ``3`` copies of the
  first and last sample (the arm is at rest before and after: a rollout that starts or
  stops abruptly pays for it), then third differences
  j_k = (y_{k+3} − 3y_{k+2} + 3y_{k+1} − y_k) / h³ and J = h · Σ_k ‖j_k‖².
* Normalized jerk  √(½ · J · T⁵ / L²), T the duration, L the hand path length.
* Straightness  L / ‖x_N − x_0‖ (1 is a straight line).
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInput
from planner.trajectory import Trajectory

__all__ = [
    "squared_jerk",
    "normalized_jerk",
    "path_length",
    "straightness",
    "hand_path_G",
    "limit_margin",
    "time_to_converge",
    "velocity_jump",
    "path_deviation",
    "optimality_gap",
]

_PAD = 3


def _series(traj: Trajectory, space: str) -> np.ndarray:
    if space == "hand":
        if traj.x is None:
            raise InvalidInput("this trajectory has no hand positions x; build it with arm= or x=")
        return traj.x
    if space == "joint":
        return traj.q
    raise InvalidInput(f"space must be 'hand' or 'joint', got {space!r}")


def _uniform(traj: Trajectory, y: np.ndarray) -> tuple[np.ndarray, float]:
    """The samples on a uniform grid, and its step h [s]."""
    t = traj.t
    if len(t) < 2:
        raise InvalidInput("a metric over time needs at least two samples")
    steps = np.diff(t)
    h = float(np.median(steps))
    if np.max(np.abs(steps - h)) <= 1e-9 * max(h, 1.0):
        return y, h
    from scipy.interpolate import CubicSpline

    m = max(int(round((t[-1] - t[0]) / h)), 1)
    grid = np.linspace(t[0], t[-1], m + 1)
    return CubicSpline(t, y, axis=0, bc_type="clamped")(grid), (t[-1] - t[0]) / m


def squared_jerk(traj: Trajectory, *, space: str = "hand", pad_rest: bool = True) -> float:
    """J = ∫ ‖d³y/dt³‖² dt by third differences (see the module docstring for the rule).

    ``pad_rest=False`` skips the rest padding (jerk of the interior only).
    """
    y, h = _uniform(traj, _series(traj, space))
    if pad_rest:
        y = np.concatenate([np.repeat(y[:1], _PAD, axis=0), y, np.repeat(y[-1:], _PAD, axis=0)])
    if len(y) < 4:
        raise InvalidInput("squared jerk needs at least four samples")
    jerk = (y[3:] - 3.0 * y[2:-1] + 3.0 * y[1:-2] - y[:-3]) / h**3
    return float(h * np.sum(jerk**2))


def path_length(traj: Trajectory, *, space: str = "hand") -> float:
    """L = Σ_k ‖y_{k+1} − y_k‖ [m or rad]."""
    y = _series(traj, space)
    return float(np.sum(np.linalg.norm(np.diff(y, axis=0), axis=1)))


def normalized_jerk(traj: Trajectory, *, space: str = "hand") -> float:
    """√(½ · J · T⁵ / L²): dimensionless; a Flash–Hogan minimum-jerk reach gives √360 ≈ 19.0."""
    L = path_length(traj, space=space)
    if L <= 0:
        raise InvalidInput("normalized jerk is undefined for a trajectory that does not move")
    return float(np.sqrt(0.5 * squared_jerk(traj, space=space) * traj.duration**5 / L**2))


def straightness(traj: Trajectory) -> float:
    """Hand path length / straight-line distance from first to last sample (≥ 1)."""
    d = float(np.linalg.norm(_series(traj, "hand")[-1] - traj.x[0]))
    if d <= 0:
        raise InvalidInput("straightness is undefined when the hand ends where it started")
    return path_length(traj) / d


def hand_path_G(traj: Trajectory) -> float:
    """The paper's printed G = ∫_{x0}^{xT} ‖ẍ‖² dx (Hersch & Billard, Sec. V-B), taken
    literally: squared hand *acceleration* integrated along the *path*,
    G = Σ_k ‖ẍ_k‖² ‖x_{k+1} − x_k‖ [m³/s⁴], ẍ by central differences in time.

    The paper calls it squared jerk; :func:`squared_jerk` is the standard measure
    (ERRATA). Both are reported so the paper's Fig. 8 can be read either way.
    """
    x = _series(traj, "hand")
    xdd = np.gradient(np.gradient(x, traj.t, axis=0), traj.t, axis=0)
    ds = np.linalg.norm(np.diff(x, axis=0), axis=1)
    return float(np.sum(np.sum(xdd[:-1] ** 2, axis=1) * ds))


def limit_margin(traj: Trajectory, arm) -> float:
    """min over samples and joints of min(q − lower, upper − q) [rad]; < 0 is a violation."""
    return float(np.min(np.minimum(traj.q - arm.lower, arm.upper - traj.q)))


def time_to_converge(traj: Trajectory, target, *, tol: float = 1e-3) -> float | None:
    """First time [s] after which the hand stays within ``tol`` [m] of ``target`` (3,);
    ``None`` when it never does."""
    x = _series(traj, "hand")
    target = np.asarray(target, dtype=float).reshape(-1)[:3]
    inside = np.linalg.norm(x - target, axis=1) <= tol
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    k = 0 if outside.size == 0 else outside[-1] + 1
    return float(traj.t[k] - traj.t[0])


def velocity_jump(traj: Trajectory) -> float:
    """max_k max_i |q̇_{k+1,i} − q̇_{k,i}| [rad/s]: the largest change of a joint velocity
    between consecutive samples. A joint that runs into its limit (or a position jump)
    shows up as a spike; a continuous-velocity rollout gives about max |q̈|·h."""
    if len(traj) < 2:
        raise InvalidInput("a velocity jump needs at least two samples")
    return float(np.max(np.abs(np.diff(traj.qd, axis=0))))


def path_deviation(traj: Trajectory) -> float:
    """max_k distance of x_k from the straight line through x_0 and x_N, divided by
    ‖x_N − x_0‖ (0 for a straight hand path; straightness also counts overshoot)."""
    x = _series(traj, "hand")
    chord = x[-1] - x[0]
    d = float(np.linalg.norm(chord))
    if d <= 0:
        raise InvalidInput("path deviation is undefined when the hand ends where it started")
    rel = x - x[0]
    perp = rel - np.outer(rel @ chord / d**2, chord)
    return float(np.max(np.linalg.norm(perp, axis=1)) / d)


def optimality_gap(traj: Trajectory, arm, **options) -> float:
    """J_traj / J_optimal − 1 for the hand squared jerk (see :mod:`planner.trajopt.gap`)."""
    from planner.trajopt.gap import optimality_gap as _gap

    return _gap(traj, arm, **options)
