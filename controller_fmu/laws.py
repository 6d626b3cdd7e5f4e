"""The sampled controllers of Deng et al. 2015: OFCESO (18)-(21), DOFC (28) and PID.

`SampledController.start(y0, ref0)` gives u_0 from the first sample;
`sample(y, ref)` first advances every internal state by Ts from the previous
sample (forward Euler, driven by the previous sample and the held u), then
computes the new u from the new sample. All signals SI: y [rad], u [V].
"""
from __future__ import annotations

from dataclasses import dataclass

from ..servo.model import MotorParameters, friction_torque
from ..servo.paper import GAINS
from .eso import ExtendedStateObserver

LAWS = ("PID", "DOFC", "OFCESO")   # FMU parameter `law`: 0, 1, 2


@dataclass
class Gains:
    """The laws' gains; the defaults are the paper's (esoservo.servo.paper.GAINS)."""
    alpha: float = GAINS["alpha"]           # filter gain, 1
    gamma: float = GAINS["gamma"]           # adaptation gain of beta_hat, 1/s
    w0: float = GAINS["w0"]                 # observer bandwidth, rad/s
    beta_hat0: float = GAINS["beta_hat0"]   # initial beta_hat, rad/s2
    beta: float = GAINS["beta"]             # DOFC's fixed robust gain, rad/s2
    kp: float = GAINS["kp"]                 # PID proportional gain, V/rad
    ki: float = GAINS["ki"]                 # PID integral gain, V/(rad.s)
    kd: float = GAINS["kd"]                 # PID derivative gain, V.s/rad
    Tf: float = GAINS["Tf"]                 # PID derivative filter time constant, s (0 = plain difference)
    # beyond the paper (0 = off, the paper's law (21)): robust adaptation of beta_hat
    beta_leakage: float = 0.0               # sigma-modification rate, 1/s: pulls beta_hat back to beta_hat0
    beta_dead_zone: float = 0.0             # rad: |mu| below this does not raise beta_hat


@dataclass
class Reference:
    x1d: float = 0.0         # rad
    dx1d: float = 0.0        # rad/s
    ddx1d: float = 0.0       # rad/s2


def sgn(x: float) -> float:
    return (x > 0.0) - (x < 0.0)


def model_compensation(v: float, n: MotorParameters) -> float:
    """(B/kf)*v + (l1/kf)*S(v) + (l3/kf)*P(v), in V: the voltage that cancels the losses at v."""
    return (n.B * v + friction_torque(v, n)) / n.kf


class SampledController:
    def __init__(self, law: str, gains: Gains, nominal: MotorParameters, Ts: float,
                 u_limits: tuple[float, float] | None = None):
        if law not in LAWS:
            raise ValueError(f"law {law!r} is not one of {LAWS}")
        self.law, self.g, self.nominal, self.Ts = law, gains, nominal, Ts
        self.u_limits = u_limits
        self.eso = ExtendedStateObserver(gains.w0, nominal, Ts)
        # filters (11)-(16)
        self.zf = 0.0            # rad
        self.p = 0.0             # rad
        # adaptation (21)
        self.abs_mu0 = 0.0
        self.int_abs_mu = 0.0    # rad.s
        # PID
        self.integral = 0.0      # rad.s
        self.derivative = 0.0    # rad/s
        # the previous sample, which drives the forward-Euler updates
        self.y = 0.0
        self.z1 = 0.0
        self.mu = 0.0
        self.g_filter = 0.0
        self.beta_hat = gains.beta_hat0
        self.u = 0.0

    # ---- sample instants ------------------------------------------------------------
    def start(self, y: float, ref: Reference) -> float:
        a = self.g.alpha
        z1 = ref.x1d - y
        self.p = (a + 1.0) * z1          # so that g(0) = 0
        self.zf = 0.0
        self.abs_mu0 = abs(z1 + self.zf)
        self.int_abs_mu = 0.0
        self.integral = 0.0
        self.derivative = 0.0
        return self._output(y, z1, ref, first=True)

    def sample(self, y: float, ref: Reference) -> float:
        Ts, a = self.Ts, self.g.alpha
        # advance the states from the previous sample (forward Euler over Ts)
        self.eso.update(self.y, self.u)
        z1_prev, zf_prev, p_prev = self.z1, self.zf, self.p
        self.zf = zf_prev + Ts * (-zf_prev + self.g_filter)
        self.p = p_prev + Ts * (-(a + 2.0) * p_prev + ((a + 1.0) * (a + 2.0) - a) * z1_prev - zf_prev)
        return self._output(y, ref.x1d - y, ref, first=False)

    def _output(self, y: float, z1: float, ref: Reference, first: bool) -> float:
        g, n, Ts = self.g, self.nominal, self.Ts
        a = g.alpha
        gf = self.p - (a + 1.0) * z1
        mu = z1 + self.zf
        if not first:
            self.int_abs_mu += self._adaptation_increment(mu)
        if self.law == "OFCESO":
            self.beta_hat = g.beta_hat0 + g.gamma * (abs(mu) - self.abs_mu0) + g.gamma * self.int_abs_mu
            xh2 = self.eso.xh2
            u = (n.m / n.kf) * (ref.ddx1d - self.eso.xh3 + self.beta_hat * sgn(mu) + z1 - self.zf
                                - (a + 3.0) * gf) + model_compensation(xh2, n)
        elif self.law == "DOFC":
            self.beta_hat = g.beta
            u = (n.m / n.kf) * (ref.ddx1d + g.beta * sgn(mu) + z1 - self.zf - (a + 3.0) * gf) \
                + model_compensation(ref.dx1d, n)
        else:  # PID on e = z1
            self.beta_hat = 0.0
            self.integral += Ts * z1
            if not first:
                difference = (z1 - self.z1) / Ts
                # first-order filter, backward Euler; Tf = 0 gives the plain difference
                self.derivative = (g.Tf * self.derivative + Ts * difference) / (g.Tf + Ts)
            u = g.kp * z1 + g.ki * self.integral + g.kd * self.derivative
        if self.u_limits is not None:
            u = min(max(u, self.u_limits[0]), self.u_limits[1])
        self.y, self.z1, self.mu, self.g_filter, self.u = y, z1, mu, gf, u
        return u

    def _adaptation_increment(self, mu: float) -> float:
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
        g, Ts = self.g, self.Ts
        before, now = abs(self.mu), abs(mu)
        if g.beta_dead_zone > 0.0:
            before, now = max(before - g.beta_dead_zone, 0.0), max(now - g.beta_dead_zone, 0.0)
        increment = 0.5 * Ts * (before + now)      # trapezoid rule
        if g.beta_leakage > 0.0 and g.gamma > 0.0 and self.law == "OFCESO":
            increment -= Ts * (g.beta_leakage / g.gamma) * (self.beta_hat - g.beta_hat0)
        return increment
