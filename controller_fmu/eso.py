"""Extended state observer (Deng et al. 2015, eqs. 5-6), forward Euler at Ts.

    xh1' = xh2 + 3*w0*(y - xh1)
    xh2' = (kf/m)*u - phi(xh2) + xh3 + 3*w0^2*(y - xh1)
    xh3' = w0^3*(y - xh1)

Forward Euler over the sample time, driven by the sample y_k and the held
u_k, is deliberate: integrating "more accurately" while y is held biases the
estimates at the sample instants (see control-law.md).
"""
from __future__ import annotations

from ..servo.model import MotorParameters, friction_torque


def phi(v: float, nominal: MotorParameters) -> float:
    """(B/m)*v + (l1/m)*S(v) + (l3/m)*P(v), in rad/s2: the nominal model's loss."""
    return (nominal.B * v + friction_torque(v, nominal)) / nominal.m


class ExtendedStateObserver:
    def __init__(self, w0: float, nominal: MotorParameters, Ts: float,
                 xh1: float = 0.0, xh2: float = 0.0, xh3: float = 0.0):
        self.w0 = w0
        self.nominal = nominal
        self.Ts = Ts
        self.xh1, self.xh2, self.xh3 = xh1, xh2, xh3   # rad, rad/s, rad/s2

    def update(self, y: float, u: float) -> None:
        """One forward-Euler step of length Ts from the sample y [rad] with u [V] held."""
        w0, n = self.w0, self.nominal
        e = y - self.xh1
        d1 = self.xh2 + 3.0 * w0 * e
        d2 = (n.kf / n.m) * u - phi(self.xh2, n) + self.xh3 + 3.0 * w0 * w0 * e
        d3 = w0 * w0 * w0 * e
        self.xh1 += self.Ts * d1
        self.xh2 += self.Ts * d2
        self.xh3 += self.Ts * d3
