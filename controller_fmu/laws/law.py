"""What a control law of the ESOController declares: its gains (name, unit, default, bounds,
description) and its output, with the helpers the laws share. No law is named here."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ...servo.model import MotorParameters, friction_torque


@dataclass(frozen=True)
class Gain:
    """One gain: an FMU parameter of the same name, a field of Gains and of the C Gains."""
    name: str
    unit: str                       # SI (esoservo.fmi_layer.variables.UNITS)
    default: float
    description: str
    minimum: float | None = None    # declared in the variable table and checked (value >= minimum)
    maximum: float | None = None    # the same, value <= maximum
    positive: bool = False          # must also be > 0 (a divisor): checked, not declarable in FMI


@dataclass(frozen=True)
class Law:
    """A control law: the FMU parameter `law` is its index in laws.LAWS."""
    name: str                       # as the FMU's description, scenarios and reports write it
    summary: str                    # one line: what it is, after whom
    gains: tuple                    # Gain: the gains it declares
    reads: tuple                    # names of the shared gains (laws.sampled.SHARED_GAINS) it reads
    # output(controller, y, z1, mu, g_filter, ref, first) -> u [V] before saturation; sets
    # controller.beta_hat (the C port: <key>_output in controller_fmu/c/<key>.c)
    output: Callable
    robust_gain: str | None = None  # what the beta_hat output shows: "adaptive", "fixed" or None (0)
    # observe(controller): its own observer update over Ts (the C port: <key>_observe); None:
    # the extended state observer of eso.py
    observe: Callable | None = None
    in_paper: bool = False          # one of Deng et al.'s three (the paper's runs and figures)

    @property
    def key(self) -> str:
        """The lower-case name: --law, run names (case1_<key>), C file and function names."""
        return self.name.lower()

    @property
    def gain_names(self) -> tuple:
        return self.reads + tuple(g.name for g in self.gains)

    def __str__(self) -> str:
        return self.name


def sgn(x: float) -> float:
    return (x > 0.0) - (x < 0.0)


def model_compensation(v: float, n: MotorParameters) -> float:
    """(B/kf)*v + (l1/kf)*S(v) + (l3/kf)*P(v), in V: the voltage that cancels the losses at v."""
    return (n.B * v + friction_torque(v, n)) / n.kf
