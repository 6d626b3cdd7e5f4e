"""Reference trajectories with analytic first and second derivatives.

Each function returns (x1d [rad], dx1d [rad/s], ddx1d [rad/s2]) at time t [s]. The math is
esoservo.servo.ieee's (C's libm results where CPython's math raises), as in the C port.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import atan

from ..servo.ieee import cos, divide, exp, power, sin

SHAPES = ("paper", "sine", "point_to_point")   # FMU parameter `shape`: 0, 1, 2


def paper(t: float) -> tuple[float, float, float]:
    """x1d = atan(sin t) * (1 - exp(-0.01 t^3)), the paper's trajectory."""
    s, c = sin(t), cos(t)
    a = atan(s)
    da = c / (1.0 + s * s)
    dda = -s * (3.0 - s * s) / power(1.0 + s * s, 2.0)
    e = exp(-0.01 * power(t, 3.0))
    w = 1.0 - e                       # the smooth start-up window
    dw = 0.03 * t * t * e
    ddw = (0.06 * t - 0.0009 * power(t, 4.0)) * e
    return a * w, da * w + a * dw, dda * w + 2.0 * da * dw + a * ddw


def sine(t: float, amplitude: float, omega: float) -> tuple[float, float, float]:
    """x1d = amplitude * sin(omega t)."""
    s, c = sin(omega * t), cos(omega * t)
    return amplitude * s, amplitude * omega * c, -amplitude * omega * omega * s


def point_to_point(t: float, x_start: float, x_end: float, t_start: float,
                   duration: float) -> tuple[float, float, float]:
    """Quintic rest-to-rest move from x_start to x_end over [t_start, t_start + duration]."""
    if t <= t_start:
        return x_start, 0.0, 0.0
    if t >= t_start + duration:
        return x_end, 0.0, 0.0
    r = (t - t_start) / duration
    h = x_end - x_start
    s = power(r, 3.0) * (10.0 - 15.0 * r + 6.0 * r * r)
    ds = 30.0 * r * r * power(1.0 - r, 2.0) / duration
    dds = divide(60.0 * r * (1.0 - r) * (1.0 - 2.0 * r), power(duration, 2.0))   # duration**2 may underflow
    return x_start + h * s, h * ds, h * dds


@dataclass
class TrajectorySettings:
    shape: str = "paper"
    amplitude: float = 1.0     # rad (sine)
    omega: float = 1.0         # rad/s (sine)
    x_start: float = 0.0       # rad (point to point)
    x_end: float = 1.0         # rad (point to point)
    t_start: float = 0.0       # s (point to point)
    duration: float = 1.0      # s (point to point)

    def check(self) -> list[str]:
        problems = []
        if self.shape not in SHAPES:
            problems.append(f"shape {self.shape!r} is not one of {SHAPES}")
        if self.shape == "point_to_point" and not self.duration > 0.0:
            problems.append(f"duration = {self.duration} s must be > 0 s")
        return problems

    def __call__(self, t: float) -> tuple[float, float, float]:
        if self.shape == "paper":
            return paper(t)
        if self.shape == "sine":
            return sine(t, self.amplitude, self.omega)
        return point_to_point(t, self.x_start, self.x_end, self.t_start, self.duration)
