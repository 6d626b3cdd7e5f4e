"""The Trajectory FMU's variables and how they map onto esoservo.trajectory_fmu.trajectory (no FMI here)."""
from __future__ import annotations

import math

from ..fmi_layer.variables import Variable as V
from ..servo.paper import TS
from .trajectory import SHAPES, TrajectorySettings

MODEL_NAME = "Trajectory"
DESCRIPTION = "Reference trajectory with analytic velocity and acceleration"
DEFAULT_STEP = TS   # s, the paper's sample time

VARIABLES = (
    V("x1d", "output", 0.0, "rad", "reference position"),
    V("dx1d", "output", 0.0, "rad/s", "reference velocity"),
    V("ddx1d", "output", 0.0, "rad/s2", "reference acceleration"),
    V("shape", "parameter", 0, "",
      "0 = the paper's atan(sin t)*(1 - exp(-0.01 t^3)), 1 = amplitude*sin(omega t), "
      "2 = quintic point-to-point move", type="Integer", minimum=0, maximum=2),
    V("amplitude", "parameter", 1.0, "rad", "amplitude of the sine (shape 1)"),
    V("omega", "parameter", 1.0, "rad/s", "angular frequency of the sine (shape 1)"),
    V("x_start", "parameter", 0.0, "rad", "start position of the move (shape 2)"),
    V("x_end", "parameter", 1.0, "rad", "end position of the move (shape 2)"),
    V("t_start", "parameter", 0.0, "s", "start time of the move (shape 2)"),
    V("duration", "parameter", 1.0, "s", "duration of the move (shape 2)", minimum=0.0),
)


class _Clock:
    """The settings and the time the outputs belong to."""

    def __init__(self, settings: TrajectorySettings, t: float):
        self.settings, self.t = settings, t


def check(v) -> list[str]:
    """What the table does not say (the shape's declared range and finite Reals are checked
    by the C layer first, for every build)."""
    return settings(v).check()


def settings(v) -> TrajectorySettings:
    return TrajectorySettings(SHAPES[v.shape], v.amplitude, v.omega, v.x_start, v.x_end,
                              v.t_start, v.duration)


def create(v) -> _Clock:
    return _Clock(settings(v), getattr(v, "start_time", 0.0))


def internal_steps(v, dt: float) -> tuple[float, None]:
    """The outputs are analytic in t: one evaluation per step, whatever dt."""
    return 1.0, None


def advance(clock: _Clock, v, t: float, dt: float) -> str | None:
    # dt is finite and > 0: the layer's step rule (rules.step_problem) refuses any other first
    clock.t = t + dt
    return None


def outputs(clock: _Clock) -> dict:
    x, dx, ddx = clock.settings(clock.t)
    return {"x1d": x, "dx1d": dx, "ddx1d": ddx}


# the clock's field in a saved FMU state (fmi_layer/saved_state.py); the settings are made
# again from the restored parameters by create()
SAVED = (("t", "f64"),)


def save(clock: _Clock) -> list:
    return [clock.t]


def load(clock: _Clock, fields) -> None:
    (clock.t,) = fields


# ---- ModelStructure (esoservo/build/structure.py): what each output depends on ---------------
# The outputs are functions of time and the parameters only, no input: in Step Mode on no known
# (time is one in Model Exchange only), at initialization on the start time and the parameters
# (the shape chooses which; all are listed).
_PARAMETERS = tuple(var.name for var in VARIABLES if var.causality == "parameter")
DEPENDENCIES = {"x1d": ("time",), "dx1d": ("time",), "ddx1d": ("time",)}
INITIAL_DEPENDENCIES = {name: ("time", *_PARAMETERS) for name in DEPENDENCIES}


# ---- Model Exchange (docs: me-design; the C twins are c/trajectory_model.c's model_me_*) --------
# no states, no events: the outputs are functions of the time the host sets
STATES = ()


def me_states(clock: _Clock) -> list[float]:
    return []


def me_set_states(clock: _Clock, x) -> None:
    pass


def me_evaluate(clock: _Clock, v, t: float) -> tuple[dict, list]:
    clock.t = t
    return outputs(clock), []


def me_event(clock: _Clock, v, t: float) -> tuple[float, str | None]:
    return math.inf, None
