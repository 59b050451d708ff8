"""Via rows on their own interval (given times) against the one-hot rows every time shares.

Truth: the one-hot NLP (one NLP for every time, its rows over every interval) solved by IPOPT
from the same start with the same parameters and bounds; and the structure of the rows'
Jacobian (the sparse rows touch the via's interval only).
"""

import sys

import numpy as np
import pytest
from test_trajopt_via import Q0, QG, T, via_points

from planner.trajopt import Via
from planner.trajopt.nlp import hand_nlp
from planner.trajopt.transcription import bounds, quintic_guess
from planner.trajopt.via import locate

MIN_JERK = sys.modules["planner.trajopt.min_jerk"]


@pytest.mark.parametrize("kind", ["position", "q"])
def test_rows_on_their_interval_solve_as_the_one_hot_rows(arm, kind):
    vias, times = via_points(3, seed=41)
    via = [
        Via.hand(arm.position(v), t=t) if kind == "position" else Via.joint(v, t=t)
        for v, t in zip(vias, times, strict=True)
    ]
    target = arm.position(QG)
    pb = MIN_JERK._problem(arm, Q0, target, None, T, 16, "hand", None, None, None, None, "ipopt", 1e-2, via)
    layout, s = pb.layout, times / T
    lb, ub = bounds(layout, arm, Q0, None, T, None, None, None)
    x0, lb, ub = MIN_JERK._with_via_configurations(pb, quintic_guess(layout, Q0, QG), lb, ub, s)
    plain = tuple(v.signature() for v in via)
    located = tuple((*sig, locate(float(si), layout.intervals)[0]) for sig, si in zip(plain, s, strict=True))
    out = {}
    for name, signature in (("one-hot", plain), ("own interval", located)):
        nlp, _ = hand_nlp(arm, layout, "hand", "position", vias=signature)
        p = np.r_[nlp.parameters(1e-2, target), nlp.via_parameters(via, s)]
        x, _, record = nlp.solve(lb, ub, p, x0, via=nlp.via_bounds(via))
        out[name] = (x, nlp.evaluate(x, p)[0], nlp)
    (x_dense, f_dense, dense), (x_sparse, f_sparse, sparse) = out["one-hot"], out["own interval"]
    assert f_sparse == pytest.approx(f_dense, rel=1e-9)
    np.testing.assert_allclose(x_sparse, x_dense, atol=1e-7)
    # the via rows' Jacobian: every interval's 4n variables per joint against one interval's
    import casadi as ca

    def via_nonzeros(nlp):
        x, p = ca.MX.sym("x", nlp.size), ca.MX.sym("p", nlp.n_p)
        rows = slice(nlp._via[0][0][1].start, nlp.lbg.size)
        return ca.jacobian(nlp.oracle(x, p)[1][rows], x).nnz()

    assert via_nonzeros(sparse) < via_nonzeros(dense) / 4


def test_a_time_off_the_rows_interval_is_refused(arm):
    vias, times = via_points(1, seed=42)
    via = [Via.hand(arm.position(vias[0]), t=times[0])]
    pb = MIN_JERK._problem(arm, Q0, None, QG, T, 16, "hand", None, None, None, None, "ipopt", 1e-2, via)
    k = locate(times[0] / T, pb.layout.intervals)[0]
    nlp, _ = hand_nlp(arm, pb.layout, "hand", "q", vias=((*via[0].signature(), k),))
    with pytest.raises(ValueError, match="interval"):
        nlp.via_parameters(via, [(k + 1.5) / pb.layout.intervals])


def test_varying_given_times_build_at_most_two_nlps(tmp_path, monkeypatch):
    """Rows on their interval while the times repeat; once they vary, the one-hot NLP for all.

    A fresh arm (its own process cache) and cache folder: the first set of intervals builds
    its NLP, the same set again reuses it, a second set builds the one-hot NLP, and every
    later set uses that one (the folder keeps them across processes, as the process cache).
    """
    import planner as pl
    from planner.trajopt.nlp import _CACHE, via_layout
    from planner.trajopt.transcription import Layout

    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path))
    arm = pl.robots.armar7()
    layout = Layout(arm.n, 10)
    plain = (("position", False, True, True),)

    def choose(k):
        vias, _ = via_layout(
            arm, layout, "joint", "q", hull=False, velocity=False, plain=plain, located=((*plain[0], k),)
        )
        hand_nlp(arm, layout, "joint", "q", vias=vias)
        return vias

    assert choose(3) == ((*plain[0], 3),)
    assert choose(3) == ((*plain[0], 3),)
    assert choose(5) == plain
    assert choose(7) == plain
    assert len(_CACHE[arm]) == 2
    # a later process (an empty process cache) finds both in the folder
    _CACHE.pop(arm)
    assert choose(3) == ((*plain[0], 3),) and choose(6) == plain and len(_CACHE[arm]) == 2
