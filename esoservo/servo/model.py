"""The motor model's parameters and friction law (Deng et al. 2015, eqs. 1-4), no FMI.

    m*y'' = kf*u - B*y' - Ff(y') - f(t)
    Ff(v) = l1*tanh(l2*v) + l3*(tanh(l4*v) - tanh(l5*v))

The plant integrates it with its true parameters; the controller's ESO and
model compensation use it with nominal ones. `PARAMETERS` names, units and
describes each parameter once: both FMUs' variable tables are built from it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .paper import PLANT


@dataclass(frozen=True)
class Parameter:
    name: str
    unit: str
    description: str
    positive: bool = False   # must be > 0 (else >= 0)


PARAMETERS = (
    Parameter("m", "kg.m2", "load inertia", positive=True),
    Parameter("kf", "N.m/V", "torque per volt = kt/R (not the datasheet kt in N.m/A)", positive=True),
    Parameter("B", "N.m.s/rad", "viscous friction, including the back EMF kt^2/R"),
    Parameter("l1", "N.m", "Coulomb friction level"),
    Parameter("l2", "s/rad", "Coulomb friction shape"),
    Parameter("l3", "N.m", "Stribeck friction level"),
    Parameter("l4", "s/rad", "Stribeck friction shape (fast)"),
    Parameter("l5", "s/rad", "Stribeck friction shape (slow)"),
)


@dataclass
class MotorParameters:
    """A parameter set of the motor model (SI); the defaults are the paper's plant."""

    m: float = PLANT["m"]
    kf: float = PLANT["kf"]
    B: float = PLANT["B"]
    l1: float = PLANT["l1"]
    l2: float = PLANT["l2"]
    l3: float = PLANT["l3"]
    l4: float = PLANT["l4"]
    l5: float = PLANT["l5"]

    def check(self, suffix: str = "") -> list[str]:
        """Problems with these values, each naming the parameter (name + suffix, e.g.
        "m_nom"), its value and unit, and what is accepted."""
        problems = []
        for p in PARAMETERS:
            value = getattr(self, p.name)
            named = f"{p.name}{suffix} = {value} {p.unit}"
            if not math.isfinite(value):
                problems.append(f"{named} is not finite")
            elif p.positive and not value > 0.0:
                problems.append(f"{named} must be > 0")
            elif not value >= 0.0:
                problems.append(f"{named} must be >= 0")
        return problems


def friction_torque(v: float, p: MotorParameters) -> float:
    """Ff(v) in N.m: Coulomb + Stribeck friction at velocity v [rad/s]."""
    return p.l1 * math.tanh(p.l2 * v) + p.l3 * (math.tanh(p.l4 * v) - math.tanh(p.l5 * v))
