"""PID on the tracking error e = z1, the paper's baseline: u = kp*e + ki*integral(e) + kd*e',
the integral Ts*sum(e), e' the difference (e_k - e_(k-1))/Ts, optionally filtered."""
from __future__ import annotations

from ...servo.paper import GAINS
from .law import Gain, Law

GAINS_OF_PID = (
    Gain("kp", "V/rad", GAINS["kp"], "proportional gain"),
    Gain("ki", "V/(rad.s)", GAINS["ki"], "integral gain"),
    Gain("kd", "V.s/rad", GAINS["kd"], "derivative gain"),
    Gain("Tf", "s", GAINS["Tf"], "derivative filter time constant (0 = plain difference)",
         minimum=0.0),
)


def output(c, y, z1, mu, gf, ref, first) -> float:
    g, Ts = c.g, c.Ts
    c.beta_hat = 0.0
    c.integral += Ts * z1
    if not first:
        difference = (z1 - c.z1) / Ts
        # first-order filter, backward Euler; Tf = 0 gives the plain difference
        c.derivative = (g.Tf * c.derivative + Ts * difference) / (g.Tf + Ts)
    return g.kp * z1 + g.ki * c.integral + g.kd * c.derivative


LAW = Law("PID", "PID on the tracking error", GAINS_OF_PID, (), output, in_paper=True)
