"""Whether a joint-limit bound is determined by the active ones, against exact rational rank.

:meth:`planner.trajopt.hand_newton._Bounds.determined` tells the step QP and the line search
that a Bézier point's row is a combination of the held points' rows of its joint (it would
make the KKT system singular). The truth here: Gaussian elimination over fractions of the
same points' coefficients (rank of the held rows against rank with the point's row added),
written independently of the module's integer elimination. The held sets are drawn across
the family: chains of consecutive knots (a segment at rest on a limit, where an SVD test
with a 1e-10 tolerance answered "no" because the chain's smallest singular value was
1.9e-7), P1/P2 pairs, scattered points, free and fixed ends.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.trajopt.hand_newton import Spline, _Bounds
from planner.trajopt.transcription import Layout


def _bounds(knots: int, end_free: bool, n: int = 2) -> _Bounds:
    spline = Spline(Layout(n, knots), end_free=end_free)
    points = 3 * (knots - 1) + 1
    return _Bounds(spline, -np.ones((points, n)), np.ones((points, n)))


def _rank(rows: list[list[Fraction]]) -> int:
    """Rank by Gaussian elimination over the rationals."""
    rows = [list(r) for r in rows]
    rank = 0
    for col in range(len(rows[0]) if rows else 0):
        pivot = next((i for i in range(rank, len(rows)) if rows[i][col] != 0), None)
        if pivot is None:
            continue
        rows[rank], rows[pivot] = rows[pivot], rows[rank]
        for i in range(len(rows)):
            if i != rank and rows[i][col] != 0:
                factor = rows[i][col] / rows[rank][col]
                rows[i] = [a - factor * b for a, b in zip(rows[i], rows[rank], strict=True)]
        rank += 1
    return rank


def _truth(bounds: _Bounds, held: list[int], p: int) -> bool:
    """Whether point p's coefficients lie in the span of the held points' (exactly)."""
    if not held:
        return False
    sixths = [[Fraction(round(6 * x)) for x in bounds.coefficient_matrix[q]] for q in held]
    row = [Fraction(round(6 * x)) for x in bounds.coefficient_matrix[p]]
    return _rank(sixths) == _rank(sixths + [row])


def _asked(bounds: _Bounds, held: list[int], p: int, joint: int = 1) -> bool:
    bounds.active = [(q, joint, 1) for q in held] + [(q, 0, -1) for q in held[:2]]  # another joint's too
    return bounds.determined(p, joint)


def test_a_chain_of_held_knots_determines_the_points_between():
    """The held-out case: knots 102 … 141 and a P1/P2 pair held; P1, P2 of interval 33 determined."""
    bounds = _bounds(50, end_free=True, n=7)
    held = [46, *range(102, 133, 3), 133, 134, 135, 138, 141]
    for p in (95, 97, 98, 100, 101):
        assert _truth(bounds, held, p) == _asked(bounds, held, p)
    assert _asked(bounds, held, 101)


@settings(max_examples=60, deadline=None)
@given(
    knots=st.integers(5, 30),
    end_free=st.booleans(),
    data=st.data(),
)
def test_determined_is_the_exact_span(knots, end_free, data):
    bounds = _bounds(knots, end_free)
    movable = [int(p) for p in np.flatnonzero(bounds.movable)]
    kind = data.draw(st.sampled_from(["chain", "scattered", "pairs"]))
    if kind == "chain":
        start = data.draw(st.integers(0, len(movable) - 1))
        length = data.draw(st.integers(1, len(movable) - start))
        step = data.draw(st.sampled_from([1, 3]))
        held = movable[start : start + length : step]
    elif kind == "pairs":
        intervals = data.draw(st.lists(st.integers(0, knots - 2), max_size=6, unique=True))
        held = [p for k in intervals for p in (3 * k + 1, 3 * k + 2) if p in movable]
    else:
        held = data.draw(st.lists(st.sampled_from(movable), max_size=12, unique=True))
    for p in movable:
        if p not in held:
            assert _asked(bounds, held, p) == _truth(bounds, held, p), (held, p)
