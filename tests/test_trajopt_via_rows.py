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
