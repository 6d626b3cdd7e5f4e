"""DC motor with Coulomb + Stribeck friction (Deng et al. 2015, eqs. 1-4).

    m*y'' = kf*u - B*y' - Ff(y') - f(t) - tau_ext
    Ff(v) = l1*tanh(l2*v) + l3*(tanh(l4*v) - tanh(l5*v))

Plain Python, no FMI. Integrated by classic RK4 with a fixed internal step; a
communication interval that is not a multiple of it ends with one shorter
sub-step, so any interval is integrated exactly on its own end point.

Near zero velocity the Coulomb term makes the motor stiff (slope l1*l2/m =
3500 1/s), hence the 20 us step. Away from it, where tanh(l2*omega) is flat,
an interval is integrated with the longer h_smooth step (default 100 us): the
closed loops then stay within 1e-10 rad of a 10 us RK4, at a third of the cost.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass

from ..servo import ieee
from ..servo.model import MotorParameters, friction_torque

TWO_PI = 2.0 * math.pi
# |l2*omega| beyond which tanh(l2*omega) is 1 to double precision (1 - tanh(20) = 8e-18)
SMOOTH_COULOMB = 20.0


@dataclass
class Disturbance:
    """f(t) = f_const + f_amp*sin(f_omega*t + f_phase), in N.m."""

    f_const: float = 0.0   # N.m
    f_amp: float = 0.0     # N.m
    f_omega: float = 0.0   # rad/s
    f_phase: float = 0.0   # rad

    def __call__(self, t: float) -> float:
        if self.f_amp == 0.0:
            return self.f_const
        return self.f_const + self.f_amp * ieee.sin(self.f_omega * t + self.f_phase)   # as C's


@dataclass
class Sensor:
    """Position sensor: additive Gaussian noise, then encoder quantization."""

    noise_std: float = 0.0        # rad, 0 = off
    noise_seed: int = 0
    counts_per_rev: int = 0       # encoder counts per revolution, 0 = off

    def __post_init__(self):
        self.rng = random.Random(self.noise_seed)

    def read(self, theta: float) -> float:
        if self.noise_std > 0.0:
            theta += self.rng.gauss(0.0, self.noise_std)
        if self.counts_per_rev > 0:
            q = TWO_PI / self.counts_per_rev
            theta = ieee.floor(theta / q + 0.5) * q   # a float as C's: any position, even nan
        return theta


class DCMotor:
    """The plant's state and its integration over communication intervals."""

    def __init__(self, params: MotorParameters | None = None, disturbance: Disturbance | None = None,
                 sensor: Sensor | None = None, theta0: float = 0.0, omega0: float = 0.0,
                 h_internal: float = 20e-6, h_smooth: float = 1e-4):
        self.p = params or MotorParameters()
        self.disturbance = disturbance or Disturbance()
        self.sensor = sensor or Sensor()
        if not (h_internal > 0.0 and math.isfinite(h_internal)):
            raise ValueError(f"h_internal = {h_internal} must be a finite step > 0 s")
        self.h_internal = h_internal
        self.h_smooth = h_smooth     # s, step where the friction is smooth (0 = always h_internal)
        self.time = 0.0
        self.theta = theta0
        self.omega = omega0
        self.theta_meas = self.sensor.read(theta0)

    def advance(self, t: float, dt: float, u: float, tau_ext: float = 0.0) -> None:
        """Integrate from t to t+dt with u [V] and tau_ext [N.m] held; then read the sensor."""
        if self.h_smooth > self.h_internal and abs(self.omega) * self.p.l2 > SMOOTH_COULOMB:
            # Away from zero velocity the Coulomb term is flat and the motor is only as stiff
            # as B/m: take the longer steps, unless the velocity came near zero meanwhile.
            start = self.theta, self.omega
            self._integrate(t, dt, u, tau_ext, self.h_smooth)
            if not (self.omega * start[1] > 0.0 and abs(self.omega) * self.p.l2 > SMOOTH_COULOMB):
                self.theta, self.omega = start
                self._integrate(t, dt, u, tau_ext, self.h_internal)
        else:
            self._integrate(t, dt, u, tau_ext, self.h_internal)
        self.time = t + dt
        self.theta_meas = self.sensor.read(self.theta)

    def _integrate(self, t: float, dt: float, u: float, tau_ext: float, h: float) -> None:
        """Classic RK4 over [t, t+dt] in steps of h, the last one shorter if need be."""
        n_full = int(dt / h * (1.0 + 1e-12))
        rest = dt - n_full * h
        if rest <= 1e-12 * dt:       # dt is a multiple of the step up to rounding
            rest = 0.0
        # Written out with locals: this is the hot loop of every simulation.
        p, dist, tanh = self.p, self.disturbance, math.tanh
        l1, l2, l3, l4, l5, B = p.l1, p.l2, p.l3, p.l4, p.l5, p.B
        inv_m = 1.0 / p.m
        drive = p.kf * u - tau_ext
        constant = dist.f_amp == 0.0
        f0 = fh = f1 = dist.f_const
        x, v = self.theta, self.omega
        for i in range(n_full + (rest > 0.0)):
            hk = h if i < n_full else rest
            tk = t + i * h
            half = 0.5 * hk
            if not constant:
                f0, fh, f1 = dist(tk), dist(tk + half), dist(tk + hk)
            k1 = (drive - B * v - l1 * tanh(l2 * v) - l3 * (tanh(l4 * v) - tanh(l5 * v)) - f0) * inv_m
            v2 = v + half * k1
            k2 = (drive - B * v2 - l1 * tanh(l2 * v2) - l3 * (tanh(l4 * v2) - tanh(l5 * v2)) - fh) * inv_m
            v3 = v + half * k2
            k3 = (drive - B * v3 - l1 * tanh(l2 * v3) - l3 * (tanh(l4 * v3) - tanh(l5 * v3)) - fh) * inv_m
            v4 = v + hk * k3
            k4 = (drive - B * v4 - l1 * tanh(l2 * v4) - l3 * (tanh(l4 * v4) - tanh(l5 * v4)) - f1) * inv_m
            x += hk / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v += hk / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.theta, self.omega = x, v

    @property
    def tau_friction(self) -> float:
        return friction_torque(self.omega, self.p)
