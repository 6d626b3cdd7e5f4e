"""LADRC, linear active disturbance rejection control (Z. Gao, "Scaling and bandwidth-
parameterization based controller tuning", ACC 2003): a linear extended state observer that
knows nothing of the motor but its input gain b0, and a PD law on its estimates.

Observer (third order, error e = y - z1, all three error poles at -w0):

    z1' = z2 + 3*w0*e,   z2' = z3 + b0*u + 3*w0^2*e,   z3' = w0^3*e

z3 estimates the total disturbance: everything of y'' but b0*u (viscous and Coulomb friction,
load, model error). Discretized as eso.py's observer is (forward Euler over Ts, driven by the
previous sample and the held u), in the observer's states xh1..xh3 (outputs xhat1..xhat3 and
the saved FMU state carry them). Law, with the controller bandwidth wc (both poles at -wc):

    u = (kp*(x1d - z1) + kd*(x1d' - z2) + x1d'' - z3) / b0,   kp = wc^2, kd = 2*wc

Gains: w0 rad/s (shared with the other observer), b0 rad/(V.s2) (kf/m of the motor: y'' per
volt), wc rad/s.
"""
from __future__ import annotations

from ...servo.paper import PLANT
from .law import Gain, Law

GAINS_OF_LADRC = (
    Gain("b0", "rad/(V.s2)", PLANT["kf"] / PLANT["m"],
         "input gain b0 of the linear observer, y'' per volt (the motor's kf/m)",
         minimum=0.0, positive=True),
    Gain("wc", "rad/s", 200.0, "controller bandwidth wc: kp = wc^2, kd = 2*wc",
         minimum=0.0),
)


def observe(c) -> None:
    """One forward-Euler step of the linear observer over Ts, from the previous sample c.y [rad]
    with the held c.u [V]."""
    eso, g, Ts = c.eso, c.g, c.Ts
    w0 = g.w0
    e = c.y - eso.xh1
    d1 = eso.xh2 + 3.0 * w0 * e
    d2 = eso.xh3 + g.b0 * c.u + 3.0 * w0 * w0 * e
    d3 = w0 * w0 * w0 * e
    eso.xh1 += Ts * d1
    eso.xh2 += Ts * d2
    eso.xh3 += Ts * d3


def output(c, y, z1, mu, gf, ref, first) -> float:
    g, eso = c.g, c.eso
    c.beta_hat = 0.0
    kp, kd = g.wc * g.wc, 2.0 * g.wc
    return (kp * (ref.x1d - eso.xh1) + kd * (ref.dx1d - eso.xh2) + ref.ddx1d - eso.xh3) / g.b0


LAW = Law("LADRC", "linear active disturbance rejection control (Gao, ACC 2003)", GAINS_OF_LADRC,
          ("w0",), output, observe=observe)
