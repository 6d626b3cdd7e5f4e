"""The FMI 3.0 Co-Simulation twin of `fmu_support.slave.TableSlave`, over pythonfmu3.

The same interface modules drive it (`check`, `create`, `advance`, `outputs`
and the VARIABLES table), and every piece of the state machine that knows
nothing of the FMI version is *taken* from TableSlave rather than copied:
the hooks, the finite checks, the (re)build with its error reporting, the
guarded doStep, the FMU state and its serialization. What is here is only
what FMI 3 / pythonfmu3 does differently:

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

from fmu_support.slave import TableSlave
from fmu_support.variables import UNITS

_TYPES = {"Real": Float64, "Integer": Int32, "Boolean": Boolean}
_CAST = {"Real": float, "Integer": int, "Boolean": bool}
TIME = "time"   # the FMI 3.0 independent variable


class TableSlave3(Fmi3Slave):
    INTERFACE = None            # the model's interface module
    DEFAULTS: dict = {}         # start values overridden at build time

    def __init__(self, **kwargs):
        self.VARIABLES = self.INTERFACE.VARIABLES
        super().__init__(**kwargs)
        self.description = self.INTERFACE.DESCRIPTION
        self.model = None
        self.problem = None     # why the instance cannot step, once something failed
        self.in_initialization = False
        self.start_time = 0.0   # s
        self.time = 0.0         # s, the independent variable
        self._stepped = False   # has a doStep been asked for yet (fixes start_time)
        # what TableSlave.__init__ gives the shared methods besides the above
        # (tests/test_fmi3_fmus.py checks that nothing is missing)
        self._reals = {c: tuple(v for v in self.VARIABLES if v.causality == c and v.type == "Real")
                       for c in ("parameter", "input", "output", "local")}
        if any(var.name == TIME for var in self.VARIABLES):
            raise ValueError(f"{self.INTERFACE.__name__}: the name {TIME!r} is the FMI 3 "
                             f"independent variable")
        self.register_units([Unit(unit, **UNITS[unit]) for unit in sorted(
            {var.unit for var in self.VARIABLES if var.type == "Real"} | {"s"})])
        self.default_experiment = DefaultExperiment(start_time=0.0,
                                                    step_size=self.INTERFACE.DEFAULT_STEP)
        for var in self.VARIABLES:
            setattr(self, var.name, _CAST[var.type](self.DEFAULTS.get(var.name, var.start)))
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

    # ---- shared with the FMI 2 slave: hooks, checks, build, step, state ----------
    check_parameters = TableSlave.check_parameters
    create_model = TableSlave.create_model
    advance = TableSlave.advance
    publish = TableSlave.publish
    _fail = TableSlave._fail
    _check_finite = TableSlave._check_finite
    _build = TableSlave._build
    _build_quietly = TableSlave._build_quietly
    _guard = TableSlave._guard
    _fmi2_do_step = TableSlave.do_step
    _fmi2_get_fmu_state = TableSlave._get_fmu_state
    _fmi2_set_fmu_state = TableSlave._set_fmu_state
    _fmu_state_to_bytes = staticmethod(TableSlave._fmu_state_to_bytes)   # pickle, not JSON
    _fmu_state_from_bytes = staticmethod(TableSlave._fmu_state_from_bytes)

    def log(self, msg, status=Fmi3Status.ok, category=None, debug=False):
        """The shared code logs with pythonfmu's Fmi2Status; same numbers, FMI 3 names."""
        try:
            super().log(msg, Fmi3Status(int(status)), category, debug)
        except Exception:
            pass

    # ---- the state machine -----------------------------------------------------
    def setup_experiment(self, start_time, *args, **kwargs):
        # not called by pythonfmu3 0.3.4; kept for a release that passes startTime on
        try:
            self.start_time = self.time = float(start_time)
        except Exception:
            pass

    def enter_initialization_mode(self):
        self.in_initialization = True

    def exit_initialization_mode(self):
        self.in_initialization = False
        try:
            self._build()
        except Exception as exc:  # check() raising: never let it reach pythonfmu3
            self._fail(f"{self.instance_name}: initialization failed: {exc!r}")

    def do_step(self, current_time, step_size):
        try:
            if not self._stepped:
                self._stepped = True
                self.start_time = current_time
            ok = self._fmi2_do_step(current_time, step_size)
            if ok:
                self.time = current_time + step_size
                return Fmi3StepResult(status=Fmi3Status.ok)
            return Fmi3StepResult(status=Fmi3Status.error if self.problem else Fmi3Status.discard)
        except Exception:
            return Fmi3StepResult(status=Fmi3Status.error)

    def terminate(self):
        pass

    # Outputs asked for during initialization are computed from what is set now.
    def get_float64(self, vrs):
        try:
            if self.in_initialization:
                self._build_quietly()
            return super().get_float64(vrs)
        except Exception as exc:
            self.log(f"{self.instance_name}: fmi3GetFloat64 failed for value references "
                     f"{list(vrs)}: {exc!r}", Fmi3Status.error)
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

    # ---- FMU state: the FMI 2 slave's, plus the FMI 3 bookkeeping ------------------
    def _get_fmu_state(self):
        state = self._fmi2_get_fmu_state()
        if state:
            state["fmi3"] = {"time": self.time, "stepped": self._stepped}
        return state

    def _set_fmu_state(self, state):
        self._fmi2_set_fmu_state(state)
        try:
            self.time = state["fmi3"]["time"]
            self._stepped = state["fmi3"]["stepped"]
        except Exception as exc:
            self._fail(f"{self.instance_name}: fmi3SetFMUState got an unusable state: {exc!r}")
