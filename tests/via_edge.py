"""Held-out via sets at the edges: via configurations at joint limits, hand points at the reach.

The held-out family of test_trajopt_via_heldout.py draws everything in the middle 40 % of
every joint's range; this one puts one to three of its 5 via points where the solvers meet
their edges (:func:`edge_case`):

* ``"limit"``: via configurations with 1–3 joints on a limit or 1e-9 … 1e-3 rad inside it;
* ``"reach"``: hand positions 1e-6 … 1e-3 m inside the arm's reach (the distance of a
  stretched arm's hand from its shoulder, :func:`reach`);
* ``"beyond"``: a hand position 1e-6 … 1e-3 m beyond that reach (no configuration reaches it);
* ``"outside"``: a hand pose of a configuration whose elbow is folded 0.1 … 0.3 rad past its
  limit, whose IK solutions are all outside the limits (:func:`outside_pose`).

Truths computed here, independently of the planner: the reach by a bounded maximization of the
hand's distance over the joints (several starts); the reach of a point and the absence of an
in-limit IK by bounded least squares from many starts (SciPy).
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.optimize import least_squares, minimize
from test_trajopt_via_heldout import held_out_arm

from planner.trajopt import Via

ARMS = ("panda", "iiwa14", "armar7")
KINDS = ("limit", "reach", "beyond", "outside")

#: Per arm: how many leading joints only turn the arm about its shoulder point (the distance of
#: the hand from it does not depend on them), and the index of the elbow joint.
_SHOULDER = {"panda": 2, "iiwa14": 2, "armar7": 1}
_ELBOW = {"panda": 3, "iiwa14": 3, "armar7": 3}


@functools.cache
def arm_of(name: str):
    """The arm (test_trajopt_via_heldout.held_out_arm's), cached."""
    return held_out_arm(name)


def shoulder(arm, name: str) -> np.ndarray:
    """The shoulder point (3,) [m]: where the first ``_SHOULDER`` joint axes meet (fixed by them).

    The Panda and the iiwa 14: the origin of joint 2's frame, on axes 1 and 2; ARMAR: the base
    origin, on θ1's axis (the DH frame 0).
    """
    if name == "armar7":
        return np.zeros(3)
    model = arm.model
    data = model.createData()
    import pinocchio as pin

    pin.forwardKinematics(model, data, np.zeros(model.nq))
    return np.array(data.oMi[2].translation)


@functools.cache
def reach(name: str) -> tuple[float, tuple[float, ...]]:
    """(r_max [m], a configuration reaching it): the largest in-limit distance of the hand from the shoulder.

    :func:`farthest` from :func:`shoulder`. The distance does not depend on the shoulder joints
    (they turn the arm about it).
    """
    arm = arm_of(name)
    return farthest(arm, shoulder(arm, name))


def farthest(arm, c: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """(max ‖p(q) − c‖ [m], its q) over the joint limits, as found: a lower bound of the true maximum.

    Bounded maximization (L-BFGS-B) from 40 random in-limit starts and the middle; the best
    kept.
    """
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    rng = np.random.default_rng(0)
    best = (-1.0, None)
    starts = [0.5 * (lo + hi), *(lo + (hi - lo) * rng.uniform(size=arm.n) for _ in range(40))]
    for q in starts:
        out = minimize(
            lambda x: -float(np.sum((arm.position(x) - c) ** 2)),
            q,
            jac=lambda x: -2.0 * (arm.jacobian(x)[:3].T @ (arm.position(x) - c)),
            bounds=list(zip(lo, hi, strict=True)),
            method="L-BFGS-B",
            options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 2000},
        )
        x = np.clip(out.x, lo, hi)
        r = float(np.linalg.norm(arm.position(x) - c))
        if r > best[0]:
            best = (r, tuple(x))
    return best


def stretched_toward(name: str, q: np.ndarray) -> np.ndarray:
    """A configuration at the reach with the shoulder joints of q (the arm points about where q does)."""
    _, q_star = reach(name)
    out = np.array(q_star)
    k = _SHOULDER[name]
    out[:k] = q[:k]
    return out


def ik_residual(
    arm, target, *, starts: int = 60, seed: int = 0, lower=None, upper=None
) -> tuple[float, np.ndarray]:
    """(smallest error, its configuration) of bounded least squares IK from ``starts`` random starts.

    Position target (3,): ‖p(q) − p‖ [m]; pose (4, 4): that plus the rotation's ‖R − R_t‖_F.
    Within [lower, upper] (the arm's limits by default).
    """
    lo = np.asarray(arm.lower if lower is None else lower, dtype=float)
    hi = np.asarray(arm.upper if upper is None else upper, dtype=float)
    rng = np.random.default_rng(seed)
    target = np.asarray(target, dtype=float)

    def error(x):
        if target.shape == (3,):
            return arm.position(x) - target
        T = arm.fk(x)
        return np.r_[T[:3, 3] - target[:3, 3], (T[:3, :3] - target[:3, :3]).ravel()]

    best = (np.inf, None)
    for _ in range(starts):
        out = least_squares(
            error,
            lo + (hi - lo) * rng.uniform(size=arm.n),
            bounds=(lo, hi),
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
        )
        e = float(np.linalg.norm(error(out.x)))
        if e < best[0]:
            best = (e, out.x)
        if e < 1e-10:
            break
    return best


def outside_pose(name: str, q: np.ndarray, past: float) -> np.ndarray:
    """The hand pose (4, 4) of q with its elbow folded ``past`` [rad] beyond the folding limit."""
    arm = arm_of(name)
    j = _ELBOW[name]
    x = np.array(q, dtype=float)
    # the folding limit: the one farther from the stretched elbow
    stretched = reach(name)[1][j]
    fold_upper = abs(arm.upper[j] - stretched) > abs(arm.lower[j] - stretched)
    x[j] = arm.upper[j] + past if fold_upper else arm.lower[j] - past
    return arm.fk(x)


def edge_case(name: str, seed: int, kind: str, *, times: str = "given", stop: bool = False, tol: float = 0.0):
    """(arm, q0, min_jerk keyword arguments, the indices of the edge via points, their offsets).

    The held-out family's case (q0, q_goal in the middle 40 % of every joint's range, 5 via
    configurations on the line between them moved by ±0.1 rad, hand positions, T = 2 s, 50
    knots, the default cost, no velocity limit, times T/6 … 5T/6 or free), with 1–3 via points
    (``"limit"``, ``"reach"``) or one (``"beyond"``, ``"outside"``) replaced by an edge one;
    ``stop`` and ``tol`` apply to those. ``"limit"``: a configuration via point with 1–3 joints
    set on a limit or 1e-9, 1e-6 or 1e-3 rad inside it; ``"reach"``: the hand position of a
    stretched arm pointing about where the via configuration does, moved 1e-6 … 1e-3 m toward
    the shoulder; ``"beyond"``: moved as far away from it; ``"outside"``: :func:`outside_pose`.
    """
    arm = arm_of(name)
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    rng = np.random.default_rng([seed, KINDS.index(kind), ARMS.index(name)])
    q0 = lo + (hi - lo) * rng.uniform(0.3, 0.7, arm.n)
    qg = lo + (hi - lo) * rng.uniform(0.3, 0.7, arm.n)
    qs = [q0 + (qg - q0) * (i + 1) / 6 + rng.uniform(-0.1, 0.1, arm.n) for i in range(5)]
    given = 2.0 * np.arange(1, 6) / 6
    t = [float(x) if times == "given" else None for x in given]
    via = [Via.hand(arm.position(q), t=ti) for q, ti in zip(qs, t, strict=True)]
    count = int(rng.integers(1, 4)) if kind in ("limit", "reach") else 1
    edges = sorted(int(i) for i in rng.choice(5, size=count, replace=False))
    offsets = []
    for i in edges:
        if kind == "limit":
            q = qs[i].copy()
            joints = rng.choice(arm.n, size=int(rng.integers(1, 4)), replace=False)
            delta = float(rng.choice([0.0, 1e-9, 1e-6, 1e-3]))
            for j in joints:
                q[j] = hi[j] - delta if rng.uniform() < 0.5 else lo[j] + delta
            via[i] = Via.joint(q, t=t[i], tol=tol, stop=stop)
            offsets.append(delta)
        elif kind in ("reach", "beyond"):
            c = shoulder(arm, name)
            p = arm.position(stretched_toward(name, qs[i]))
            r = float(np.linalg.norm(p - c))
            eps = float(10.0 ** rng.uniform(-6, -3))
            scale = (r - eps) / r if kind == "reach" else (reach(name)[0] + eps) / r
            via[i] = Via.hand(c + (p - c) * scale, t=t[i], tol=tol, stop=stop)
            offsets.append(eps)
        else:
            past = float(rng.uniform(0.1, 0.3))
            via[i] = Via.hand(outside_pose(name, qs[i], past), t=t[i], tol=tol, stop=stop)
            offsets.append(past)
    kwargs = dict(target=arm.position(qg), duration=2.0, knots=50, v_max=None, via=via)
    return arm, q0, kwargs, edges, offsets


def joint_case(name: str, seed: int, delta: float, *, stop: bool = False, times: str = "given"):
    """(arm, q0, min_jerk keyword arguments, edge indices): the joint cost through 5 configurations.

    :func:`edge_case`'s ``"limit"`` draw (its q0, the 1–3 via points with 1–3 joints at a limit),
    those joints set ``delta`` [rad] inside their limit, the other via points on the line from q0 to
    the middle of the ranges (the end, ``q_goal``), all configurations (tolerance 0); the edge ones
    with ``stop``; the joint cost (the QP), T = 2 s, 50 knots, no velocity limit.
    """
    arm, q0, kwargs, edges, _ = edge_case(name, seed, "limit")
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    qg = 0.5 * (lo + hi)
    via = []
    for i, v in enumerate(kwargs["via"]):
        t = 2.0 * (i + 1) / 6 if times == "given" else None
        if i in edges:
            q = np.array(v.value)
            at_hi, at_lo = hi - q < 2e-3, q - lo < 2e-3
            q[at_hi], q[at_lo] = hi[at_hi] - delta, lo[at_lo] + delta
            via.append(Via.joint(q, t=t, stop=stop))
        else:
            via.append(Via.joint(qg + (q0 - qg) * (1 - (i + 1) / 6), t=t))
    return arm, q0, dict(q_goal=qg, duration=2.0, knots=50, cost="joint", v_max=None, via=via), edges
