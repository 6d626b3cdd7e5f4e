"""DOFC, Deng et al. 2015 (28): the filters' error dynamics with a fixed robust gain beta and
desired-trajectory compensation instead of the observer:

    u = (m/kf)*[x1d'' + beta*sgn(mu) + z1 - zf - (alpha+3)*g] + (B/kf)*x1d' + (l1/kf)*S(x1d') + (l3/kf)*P(x1d')
"""
from __future__ import annotations

from ...servo.paper import BETA_BY_CASE, GAINS
from .law import Gain, Law, model_compensation, sgn

GAINS_OF_DOFC = (
    Gain("beta", "rad/s2", GAINS["beta"],
         "fixed robust gain (paper: %g case 1, %g case 2)" % (BETA_BY_CASE[1], BETA_BY_CASE[2])),
)


def output(c, y, z1, mu, gf, ref, first) -> float:
    g, n = c.g, c.nominal
    a = g.alpha
    c.beta_hat = g.beta
    return (n.m / n.kf) * (ref.ddx1d + g.beta * sgn(mu) + z1 - c.zf - (a + 3.0) * gf) \
        + model_compensation(ref.dx1d, n)


LAW = Law("DOFC", "desired-trajectory compensation with a fixed robust gain (Deng et al., CCC 2015)",
          GAINS_OF_DOFC, ("alpha",), output, robust_gain="fixed", in_paper=True)
