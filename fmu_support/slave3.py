"""The FMI 3.0 Co-Simulation twin of `fmu_support.slave.TableSlave`, over pythonfmu3.

The same interface modules drive it, and the version-free half of the state
machine is `fmu_support.table_logic.TableLogic`, shared with the FMI 2 slave;
nothing here imports pythonfmu. What is here is what FMI 3 / pythonfmu3 does
differently:

* types and names: Float64 / Int32 / Boolean, `get_float64`, `set_int32`, ...;
* the `independent` variable `time` that FMI 3.0 requires, registered after
  the table so that the table's value references are those of the FMI 2 build;
* units (UnitDefinitions with BaseUnit exponents from `variables.UNITS`) and
  the DefaultExperiment, which pythonfmu3 writes itself;
* doStep returns an `Fmi3StepResult`: Discard when this step cannot be taken
  (non-finite input, step size the model refuses) and Error when the instance
  can no longer step (unusable parameters, non-finite outputs, an exception);
* pythonfmu3 0.3.4 never calls `setup_experiment` (its fmi3EnterInitializationMode
  drops startTime), so the start time is taken from the first doStep.

As with pythonfmu, a Python exception that reaches pythonfmu3's C++ makes it
free the Python instance and return Fatal, and the host's next call on that
instance can crash the host. So no method the C++ calls may raise.
"""
from __future__ import annotations

import math

from pythonfmu3 import DefaultExperiment, Fmi3Slave, Unit
from pythonfmu3.enums import Fmi3Causality, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.variables import Boolean, Float64, Int32

from fmu_support.table_logic import DISCARD, ERROR, OK, TableLogic
from fmu_support.variables import UNITS

_TYPES = {"Real": Float64, "Integer": Int32, "Boolean": Boolean}
_STATUS = {OK: Fmi3Status.ok, DISCARD: Fmi3Status.discard, ERROR: Fmi3Status.error}
TIME = "time"   # the FMI 3.0 independent variable


class TableSlave3(TableLogic, Fmi3Slave):
    _GET_STATE, _SET_STATE = "fmi3GetFMUState", "fmi3SetFMUState"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_table_state()
        self.description = self.INTERFACE.DESCRIPTION
        self.time = 0.0         # s, the independent variable
        self._stepped = False   # has a doStep been asked for yet (fixes start_time)
        if any(var.name == TIME for var in self.VARIABLES):
            raise ValueError(f"{self.INTERFACE.__name__}: the name {TIME!r} is the FMI 3 "
                             f"independent variable")
        self.register_units([Unit(unit, **UNITS[unit]) for unit in sorted(
            {var.unit for var in self.VARIABLES if var.type == "Real"} | {"s"})])
        self.default_experiment = DefaultExperiment(start_time=0.0,
                                                    step_size=self.INTERFACE.DEFAULT_STEP)
        for var in self.VARIABLES:
            extra = {"unit": var.unit} if var.type == "Real" else {}
            self.register_variable(_TYPES[var.type](
                var.name,
                causality=getattr(Fmi3Causality, var.causality),
                variability=getattr(Fmi3Variability, var.fmi_variability),
                description=var.description,
                **extra,
            ))
        self.register_variable(Float64(
            TIME, causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous,
            description="simulation time", unit="s"))

    def _log_error(self, message: str) -> None:
        try:
            self.log(message, Fmi3Status.error)
        except Exception:
            pass

    def setup_experiment(self, start_time, *args, **kwargs):
        # not called by pythonfmu3 0.3.4; kept for a release that passes startTime on
        try:
            self.start_time = self.time = float(start_time)
        except Exception:
            pass

    def do_step(self, current_time, step_size):
        try:
            if not self._stepped:
                self._stepped = True
                self.start_time = current_time
            outcome = self._step(current_time, step_size)
            if outcome == OK:
                self.time = current_time + step_size
            return Fmi3StepResult(status=_STATUS[outcome])
        except Exception:
            return Fmi3StepResult(status=Fmi3Status.error)

    # Outputs asked for during initialization are computed from what is set now.
    def get_float64(self, vrs):
        try:
            if self.in_initialization:
                self._build_quietly()
            return super().get_float64(vrs)
        except Exception as exc:
            self._log_error(f"{self.instance_name}: fmi3GetFloat64 failed for value references "
                            f"{list(vrs)}: {exc!r}")
            return [math.nan] * len(vrs)

    def get_int32(self, vrs):
        return self._guard(super().get_int32, "fmi3GetInt32", vrs, [0] * len(vrs))

    def get_boolean(self, vrs):
        return self._guard(super().get_boolean, "fmi3GetBoolean", vrs, [False] * len(vrs))

    def get_string(self, vrs):
        return self._guard(super().get_string, "fmi3GetString", vrs, [""] * len(vrs))

    def set_float64(self, vrs, values):
        self._guard(self._set_checked(super().set_float64), "fmi3SetFloat64", vrs, None, values)

    def set_int32(self, vrs, values):
        self._guard(self._set_checked(super().set_int32), "fmi3SetInt32", vrs, None, values)

    def set_boolean(self, vrs, values):
        self._guard(self._set_checked(super().set_boolean), "fmi3SetBoolean", vrs, None, values)

    def set_string(self, vrs, values):
        self._guard(super().set_string, "fmi3SetString", vrs, None, values)

    def _set_checked(self, setter):
        """The independent variable is not for the host to set (FMI 3.0, 2.4.7.4)."""
        def call(vrs, values):
            for vr in vrs:
                if self.vars[vr].name == TIME:
                    raise ValueError(f"{TIME} is the independent variable; it cannot be set")
            return setter(vrs, values)
        return call

    # ---- FMU state: the shared one, plus the FMI 3 bookkeeping ------------------------
    def _state(self):
        return {**super()._state(), "fmi3": {"time": self.time, "stepped": self._stepped}}

    def _restore(self, state):
        super()._restore(state)
        self.time = state["fmi3"]["time"]
        self._stepped = state["fmi3"]["stepped"]
