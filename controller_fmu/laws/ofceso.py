"""OFCESO, the proposed controller of Deng et al. 2015 (18)-(21): the extended state observer's
velocity and disturbance estimates with an adaptive robust gain beta_hat:

    u = (m/kf)*[x1d'' - xh3 + bh*sgn(mu) + z1 - zf - (alpha+3)*g] + (B/kf)*xh2 + (l1/kf)*S(xh2) + (l3/kf)*P(xh2)
    bh(t) = bh(0) + gamma*(|mu(t)| - |mu(0)|) + gamma * integral_0^t |mu| dtau     (21)
"""
from __future__ import annotations

from ...servo.paper import GAINS
from .law import Gain, Law, model_compensation, sgn

GAINS_OF_OFCESO = (
    Gain("gamma", "1/s", GAINS["gamma"], "adaptation gain gamma of beta_hat", minimum=0.0),
    Gain("beta_hat0", "rad/s2", GAINS["beta_hat0"], "initial beta_hat"),
    # beyond the paper (0 = off, the paper's law (21)): robust adaptation of beta_hat
    Gain("beta_leakage", "1/s", 0.0,
         "leakage (sigma-modification) of beta_hat's adaptation, pulling it back to beta_hat0 "
         "(0 = off, the paper's law; below 1/Ts)", minimum=0.0),
    Gain("beta_dead_zone", "rad", 0.0,
         "|mu| below this does not raise beta_hat (0 = off, the paper's law)", minimum=0.0),
)


def output(c, y, z1, mu, gf, ref, first) -> float:
    g, n = c.g, c.nominal
    a = g.alpha
    if not first:
        c.int_abs_mu += adaptation_increment(c, mu)
    c.beta_hat = g.beta_hat0 + g.gamma * (abs(mu) - c.abs_mu0) + g.gamma * c.int_abs_mu
    xh2 = c.eso.xh2
    return (n.m / n.kf) * (ref.ddx1d - c.eso.xh3 + c.beta_hat * sgn(mu) + z1 - c.zf
                           - (a + 3.0) * gf) + model_compensation(xh2, n)


def adaptation_increment(c, mu: float) -> float:
    """The sample's increment of int_abs_mu [rad.s], the integral in (21).

    The paper's law integrates |mu| (trapezoid rule), so beta_hat only grows while any
    error is left, without bound under sensor quantization or noise. Two options bound
    it (both 0 = off, the paper's law bit for bit):
    - dead zone d [rad]: the integrand is max(|mu| - d, 0);
    - leakage sigma [1/s] (sigma-modification): d(beta_hat)/dt gains the term
      -sigma*(beta_hat - beta_hat0), folded into the integral as
      -(sigma/gamma)*(beta_hat - beta_hat0) (forward Euler on the previous sample's
      beta_hat), so that a constant |mu| = c settles beta_hat at beta_hat0 + gamma*c/sigma.
    """
    g, Ts = c.g, c.Ts
    before, now = abs(c.mu), abs(mu)
    if g.beta_dead_zone > 0.0:
        before, now = max(before - g.beta_dead_zone, 0.0), max(now - g.beta_dead_zone, 0.0)
    increment = 0.5 * Ts * (before + now)      # trapezoid rule
    if g.beta_leakage > 0.0 and g.gamma > 0.0:
        increment -= Ts * (g.beta_leakage / g.gamma) * (c.beta_hat - g.beta_hat0)
    return increment


LAW = Law("OFCESO", "extended state observer based output feedback with an adaptive robust gain "
          "(Deng et al., CCC 2015)", GAINS_OF_OFCESO, ("alpha", "w0"), output,
          robust_gain="adaptive", in_paper=True)
