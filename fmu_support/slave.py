"""The FMI 2.0 state machine, written once for all our pythonfmu slaves.

A model subclasses `TableSlave` and names its interface module, which holds
the variable table and four functions that know nothing of FMI:
`check(values) -> [problem]`, `create(values) -> model`,
`advance(model, values, t, dt) -> problem or None`, `outputs(model) -> {name: value}`;
`values` is any object with one attribute per variable.

Why everything here is guarded: after a Python exception inside an FMU call,
pythonfmu frees the Python instance and the host's next call can crash the
host. So no call from the host may raise. Problems are logged through the FMI
logger (status Error, naming the variable and what is accepted) and the next
`fmi2DoStep` returns `fmi2Discard`, the only non-OK status pythonfmu can return
without destroying the instance.
"""
from __future__ import annotations

import copy
import math
import pickle
import traceback

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAST = {"Real": float, "Integer": int, "Boolean": bool}


class TableSlave(Fmi2Slave):
    INTERFACE = None            # the model's interface module
    DEFAULTS: dict = {}         # start values overridden at build time

    def __init__(self, **kwargs):
        self.VARIABLES = self.INTERFACE.VARIABLES
        super().__init__(**kwargs)
        self.model = None
        self.problem = None     # why the instance cannot step, once something failed
        self.in_initialization = False
        self.start_time = 0.0   # s
        # the Real variables of each causality, looked up once: checked at every step
        self._reals = {c: tuple(v for v in self.VARIABLES if v.causality == c and v.type == "Real")
                       for c in ("parameter", "input", "output", "local")}
        for var in self.VARIABLES:
            setattr(self, var.name, _CAST[var.type](self.DEFAULTS.get(var.name, var.start)))
            self.register_variable(_TYPES[var.type](
                var.name,
                causality=getattr(Fmi2Causality, var.causality),
                variability=getattr(Fmi2Variability, var.fmi_variability),
                description=var.description,
            ))

    # ---- hooks: the model's interface module does the work --------------------
    def check_parameters(self) -> list[str]:
        return self.INTERFACE.check(self)

    def create_model(self):
        return self.INTERFACE.create(self)

    def advance(self, t: float, dt: float) -> str | None:
        return self.INTERFACE.advance(self.model, self, t, dt)

    def publish(self) -> None:
        for name, value in self.INTERFACE.outputs(self.model).items():
            setattr(self, name, value)

    # ---- the state machine -----------------------------------------------------
    def _fail(self, message: str) -> None:
        self.problem = message
        self.log(message, Fmi2Status.error)

    def _check_finite(self, causality: str) -> str | None:
        for var in self._reals[causality]:
            value = getattr(self, var.name)
            if not math.isfinite(value):
                return (f"{causality} {var.name} = {value} [{var.unit}] is not finite; "
                        f"a finite real number is accepted")
        return None

    def _build(self) -> bool:
        """(Re)build the model from parameters and inputs; False if they are unusable."""
        try:  # never let anything reach pythonfmu, the interface's own checks included
            problems = self.check_parameters()
            for causality in ("parameter", "input"):
                bad = self._check_finite(causality)
                if bad:
                    problems.append(bad)
            if problems:
                self._fail(f"{self.instance_name}: cannot initialize: " + "; ".join(problems))
                return False
            self.model = self.create_model()
            self.publish()
        except Exception as exc:
            self._fail(f"{self.instance_name}: initialization failed: {exc!r}")
            return False
        self.problem = None
        return True

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = start_time

    def enter_initialization_mode(self):
        self.in_initialization = True

    def exit_initialization_mode(self):
        self.in_initialization = False
        self._build()

    def do_step(self, current_time, step_size):
        try:
            if self.model is None or self.problem:
                self.log(f"{self.instance_name}: cannot step at t = {current_time} s: "
                         f"{self.problem or 'not initialized'}", Fmi2Status.error)
                return False
            bad = self._check_finite("input")
            if bad:
                self.log(f"{self.instance_name}: at t = {current_time} s: {bad}", Fmi2Status.error)
                return False
            problem = self.advance(current_time, step_size)
            if problem:
                self.log(f"{self.instance_name}: at t = {current_time} s: {problem}", Fmi2Status.error)
                return False
            self.publish()
            bad = self._check_finite("output")
            if bad:
                self._fail(f"{self.instance_name}: at t = {current_time + step_size} s: {bad}")
                return False
            return True
        except Exception:
            self._fail(f"{self.instance_name}: step at t = {current_time} s raised:\n"
                       + traceback.format_exc(limit=4))
            return False

    # Outputs asked for during initialization are computed from what is set now.
    def get_real(self, vrs):
        try:
            if self.in_initialization:
                self._build_quietly()
            return super().get_real(vrs)
        except Exception as exc:
            self.log(f"{self.instance_name}: fmi2GetReal failed: {exc!r}", Fmi2Status.error)
            return [0.0] * len(vrs)

    def _build_quietly(self):
        try:
            if not self.check_parameters() and not self._check_finite("parameter") \
                    and not self._check_finite("input"):
                self.model = self.create_model()
                self.publish()
        except Exception:
            pass  # reported at exitInitializationMode

    def get_integer(self, vrs):
        return self._guard(super().get_integer, "fmi2GetInteger", vrs, [0] * len(vrs))

    def get_boolean(self, vrs):
        return self._guard(super().get_boolean, "fmi2GetBoolean", vrs, [False] * len(vrs))

    def get_string(self, vrs):
        return self._guard(super().get_string, "fmi2GetString", vrs, [""] * len(vrs))

    def set_real(self, vrs, values):
        self._guard(super().set_real, "fmi2SetReal", vrs, None, values)

    def set_integer(self, vrs, values):
        self._guard(super().set_integer, "fmi2SetInteger", vrs, None, values)

    def set_boolean(self, vrs, values):
        self._guard(super().set_boolean, "fmi2SetBoolean", vrs, None, values)

    def set_string(self, vrs, values):
        self._guard(super().set_string, "fmi2SetString", vrs, None, values)

    def _guard(self, call, name, vrs, fallback, *args):
        try:
            return call(vrs, *args)
        except Exception as exc:
            self.log(f"{self.instance_name}: {name} failed for value references {list(vrs)}: {exc!r}",
                     Fmi2Status.error)
            return fallback

    # ---- FMU state: every variable and the whole physics object ------------------
    def _get_fmu_state(self):
        try:
            return copy.deepcopy({
                "variables": {v.name: getattr(self, v.name) for v in self.VARIABLES},
                "model": self.model, "problem": self.problem,
                "in_initialization": self.in_initialization, "start_time": self.start_time,
            })
        except Exception as exc:
            self.log(f"{self.instance_name}: fmi2GetFMUstate failed: {exc!r}", Fmi2Status.error)
            return {}

    def _set_fmu_state(self, state):
        try:
            state = copy.deepcopy(state)   # the same state may be restored again later
            for name, value in state["variables"].items():
                setattr(self, name, value)
            self.model = state["model"]
            self.problem = state["problem"]
            self.in_initialization = state["in_initialization"]
            self.start_time = state["start_time"]
        except Exception as exc:
            self._fail(f"{self.instance_name}: fmi2SetFMUstate got an unusable state: {exc!r}")

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return pickle.dumps(state)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        return pickle.loads(state)
