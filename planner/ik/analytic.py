"""``analytic(arm)``: the closed-form IK of an arm whose kinematic structure is recognized.

The structure is read from the joint axes and placements (never from names), in order:

1. ARMAR-like (:func:`recognize_armar`): the arm of Asfour & Dillmann (Table I) with any
   link lengths — axis 1 at l_s from the spherical shoulder of axes 2, 3, the elbow axis 4
   at l_u, the wrist of axes 5–7 at l_f, the hand l_h beyond it →
   :class:`planner.ik.ArmarIK`;
2. Panda-like (``planner.ik.panda.recognize``, when that module is installed) →
   :class:`planner.ik.panda.PandaIK`;
3. SRS (:func:`planner.ik.srs.recognize`: spherical shoulder, elbow, spherical wrist, e.g.
   the KUKA iiwa) → :class:`planner.ik.srs.SrsIK`;

4. an arm within 1e-3 (m, rad) of one of these structures — e.g. rtb-data's iiwa 14, whose
   axes 2–3 sit 0.436 mm off axis 1 — → :class:`planner.ik.near.NearIK`: the closed form of
   the nearest ideal arm as the seed, every answer polished on the arm to 1e-12 (intervals
   marked approximate; see :mod:`planner.ik.near` for the tolerance and why);

else :class:`~planner.errors.InvalidInput` saying what each test found. Every solver has
``intervals``, ``solve``, ``solve_all``, ``nearest``, ``solve_batch`` and ``follow``.
"""

from __future__ import annotations

import importlib
import weakref

import numpy as np

from planner.errors import InvalidInput
from planner.ik.srs.structure import TOL, _line_gap, joint_lines
from planner.ik.srs.structure import describe as describe_srs
from planner.ik.srs.structure import recognize as recognize_srs

__all__ = ["analytic", "closed_form_of", "recognize_armar", "structure_of"]


def _meet(om, p, i, j) -> np.ndarray:
    return _line_gap(p[i], om[i], p[j], om[j])[1]


def _armar_lengths(arm) -> tuple[dict | None, str]:
    """Read the ARMAR lengths from the joint lines at q = 0, and '' — or None and why not."""
    joints = getattr(arm, "joints", None)
    if joints is None or len(joints) != 7 or not all(j.revolute for j in joints):
        return None, "not 7 revolute joints"
    om, p, M, _ = joint_lines(arm)
    S, E, W = _meet(om, p, 1, 2), _meet(om, p, 3, 4), _meet(om, p, 5, 6)
    off = S - p[0]
    l_s = float(np.linalg.norm(off - (off @ om[0]) * om[0]))
    lengths = {
        "l_s": l_s,
        "l_u": float(np.linalg.norm(E - S)),
        "l_f": float(np.linalg.norm(W - E)),
        "l_h": float(np.linalg.norm(M[:3, 3] - W)),
    }
    if min(lengths.values()) < 1e-6:
        return None, f"a zero link length ({', '.join(f'{k} = {v:.3g} m' for k, v in lengths.items())})"
    return lengths, ""


def recognize_armar(arm) -> dict | None:
    """Return the ARMAR link lengths of ``arm``, or None.

    The ARMAR link lengths {l_s, l_u, l_f, l_h} [m] when ``arm`` has the kinematics of
    ``planner.robots.armar7(**lengths)`` — every joint axis line at q = 0, the tip pose at
    q = 0 and the joint limits equal within 1e-9 m / rad — else None.
    """
    return _armar_match(arm)[0]


def _armar_match(arm) -> tuple[dict | None, str]:
    from planner.robots import armar7

    lengths, why = _armar_lengths(arm)
    if lengths is None:
        return None, why
    try:
        ref = armar7(**lengths)
    except InvalidInput as err:
        return None, f"link lengths outside armar7's range ({err})"
    om, p, M, _ = joint_lines(arm)
    om_r, p_r, M_r, _ = joint_lines(ref)
    for j in range(7):
        gap = _line_gap(p[j], om[j], p_r[j], om_r[j])[0]
        if float(np.abs(om[j] - om_r[j]).max()) > TOL or gap > TOL:
            return None, f"joint {j + 1}'s axis differs from the ARMAR arm's with these lengths"
    if float(np.abs(M - M_r).max()) > TOL:
        return None, "the tip pose at q = 0 differs from the ARMAR arm's"
    if max(np.abs(arm.lower - ref.lower).max(), np.abs(arm.upper - ref.upper).max()) > TOL:
        return None, "ARMAR's kinematics but not its joint limits (ArmarIK supports Table I's ranges)"
    return lengths, ""


def _panda():
    """planner.ik.panda, or None when it is not installed."""
    try:
        return importlib.import_module("planner.ik.panda")
    except ImportError:
        return None


def _panda_why(panda, arm) -> str:
    structure = getattr(panda, "structure", None)
    describe = getattr(structure, "describe", None)
    text = describe(arm) if describe is not None else None
    return text or "planner.ik.panda.recognize finds no Panda structure"


def structure_of(arm) -> str:
    """Return the structure :func:`analytic` recognizes; else InvalidInput.

    'armar', 'panda' or 'srs' (exact), or 'near-armar', 'near-panda', 'near-srs' (within
    1e-3 of it, :func:`planner.ik.near.nearest_ideal`).
    """
    armar, why_armar = _armar_match(arm)
    if armar is not None:
        return "armar"
    panda = _panda()
    if panda is not None and panda.recognize(arm) is not None:
        return "panda"
    if recognize_srs(arm) is not None:
        return "srs"
    from planner.ik.near import nearest_ideal

    near, why_near = nearest_ideal(arm)
    if near is not None:
        return f"near-{near.kind}"
    n = getattr(arm, "n", None)
    parts = [
        f"not ARMAR-like: {why_armar}",
        f"not Panda-like: {_panda_why(panda, arm)}"
        if panda is not None
        else "Panda-like not checked (planner.ik.panda is not installed)",
        f"not SRS: {describe_srs(arm)}",
        f"not near one: {why_near}",
    ]
    raise InvalidInput(
        f"no closed-form IK for {arm!r} ({n} joints): " + "; ".join(parts) + ". Use planner.ik.solve_numeric"
    )


def analytic(arm):
    """Return the closed-form IK solver of ``arm``: ArmarIK, PandaIK or SrsIK by its structure.

    For an arm within 1e-3 (m, rad) of one of them, a :class:`planner.ik.near.NearIK` (that
    structure's closed form of the nearest ideal arm, answers polished on ``arm`` to 1e-12,
    intervals approximate). Raises :class:`InvalidInput` naming the structure found when
    none matches.
    """
    kind = structure_of(arm)
    if kind.startswith("near-"):
        from planner.ik.near import NearIK

        return NearIK(arm)
    if kind == "armar":
        from planner.ik.armar import ArmarIK
        from planner.robots import armar7

        if getattr(arm, "name", None) == "armar7" and getattr(arm, "dh", None) is not None:
            return ArmarIK(arm)
        return ArmarIK(armar7(**recognize_armar(arm)))
    if kind == "panda":
        return _panda().PandaIK(arm)
    from planner.ik.srs import SrsIK

    return SrsIK(arm)


_SOLVERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # arm → solver or None


def closed_form_of(arm):
    """Return :func:`analytic` of ``arm``, or None, cached per arm.

    :func:`analytic` of ``arm``, or None where its structure has no closed form; built
    once per arm (arms are immutable, so the answer cannot go stale).
    """
    try:
        return _SOLVERS[arm]
    except (KeyError, TypeError):
        pass
    try:
        solver = analytic(arm)
    except InvalidInput:
        solver = None
    try:
        _SOLVERS[arm] = solver
    except TypeError:  # not weak-referenceable: not cached
        pass
    return solver
