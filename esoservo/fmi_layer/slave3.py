"""The FMI 3.0 Co-Simulation twin of `esoservo.fmi_layer.slave.TableSlave`, over pythonfmu3.

The same interface modules drive it, and the version-free half of the state
machine is `esoservo.fmi_layer.table_logic.TableLogic`, shared with the FMI 2 slave;
nothing here imports pythonfmu. What is here is what FMI 3 / pythonfmu3 does
differently:

* types and names: Float64 / Int32 / Boolean, `get_float64`, `set_int32`, ...;
* the `independent` variable `time` that FMI 3.0 requires, registered after
  the table so that the table's value references are those of the FMI 2 build;
* units (UnitDefinitions with BaseUnit exponents from `variables.UNITS`) and
  the DefaultExperiment, which pythonfmu3 writes itself;
* doStep returns an `Fmi3StepResult`: Discard when this step cannot be taken
  (non-finite input, step size the model refuses) and Error when the call is
  illegal or the instance can no longer step (refused call, illegal arguments,
  unusable parameters, non-finite outputs, an exception);
* pythonfmu3 0.3.4 never calls `setup_experiment` (its fmi3EnterInitializationMode
  drops startTime): the C layer (below) hands startTime to the slave's class
  (`hand_start_time`) just before it forwards the call, holding the GIL across both, and
  `enter_initialization_mode` takes it, so that outputs read in Initialization Mode are those
  of startTime, as in the FMI 2.0 and the native builds; the layer also keeps startTime and
  refuses a first doStep that does not start there;
* the limit of pythonfmu3 0.3.4 (its C++ read in PySlaveInstance.cpp and cppfmu's
  fmi_functions.cpp): every call but doStep is `void` towards Python and returns
  fmi3OK, or fmi3Fatal after a Python exception (having freed the Python instance).
  Every FMI 3 build therefore has the C FMI layer in front of pythonfmu3's library (the one
  C FMI layer, fmi_layer/c/fmi3.c over python_backend.c, that of the FMI 2 builds and the
  native ones; see NATIVE.md): it applies rules.FMI3_CS, the value references, may_set and
  the table's checks itself before forwarding and returns fmi3Error with the rules' line,
  and an Error line logged here during a call (refused parameters at
  fmi3ExitInitializationMode, a failed step) makes that call return fmi3Error. `esoservo
  build` needs a C compiler: there is no build of pythonfmu3's library alone.

As with pythonfmu, a Python exception that reaches pythonfmu3's C++ makes it
free the Python instance and return Fatal; the wrapper then refuses every later
call, but without it the host's next call on that instance can crash the host.
So no method the C++ calls may raise.
"""
from __future__ import annotations

from pythonfmu3 import DefaultExperiment, Fmi3Slave, Unit
from pythonfmu3.enums import Fmi3Causality, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.variables import Boolean, Float64, Int32

from .exit_reset import reset_state_at_exit
from .model_exchange import ModelExchangeEntry
from .table_logic import (DISCARD, ERROR, LOG_DISCARD, LOG_ERROR, LOG_WARNING, OK,
                                     TableLogic)
from .variables import UNITS

# the startTime the C layer hands over for the fmi3EnterInitializationMode it forwards next
_HANDED_START_TIME: list[float] = []

_TYPES = {"Real": Float64, "Integer": Int32, "Boolean": Boolean}
_STATUS = {OK: Fmi3Status.ok, DISCARD: Fmi3Status.discard, ERROR: Fmi3Status.error}
TIME = "time"   # the FMI 3.0 independent variable


class TableSlave3(TableLogic, ModelExchangeEntry, Fmi3Slave):
    FMI_VERSION = 3
    _FUNCTION = {
        "setup_experiment": "fmi3EnterInitializationMode",   # FMI 3 has no setupExperiment
        "enter_initialization_mode": "fmi3EnterInitializationMode",
        "exit_initialization_mode": "fmi3ExitInitializationMode",
        "do_step": "fmi3DoStep", "terminate": "fmi3Terminate",
        "get_fmu_state": "fmi3GetFMUState", "set_fmu_state": "fmi3SetFMUState",
        "deserialize_fmu_state": "fmi3DeserializeFMUState",
        "types": {t: (f"fmi3Get{t}", f"fmi3Set{t}")
                  for t in ("Float64", "Int32", "Boolean", "String")},
    }
    _LEVEL = {LOG_ERROR: Fmi3Status.error, LOG_DISCARD: Fmi3Status.discard,
              LOG_WARNING: Fmi3Status.warning}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_table_state()
        self.description = self.INTERFACE.DESCRIPTION
        self.time = 0.0         # s, the independent variable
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
        self._init_access()
        try:   # pythonfmu3 has pythonfmu's exit-time double reset too (esoservo.fmi_layer.exit_reset)
            reset_state_at_exit(self.resources, "x86_64-linux", type(self).__name__)
        except Exception as exc:   # the FMU still works; only the exit-time risk remains
            self._log(f"{self.instance_name}: could not register pythonfmu3's state reset "
                      f"at exit: {exc!r}", LOG_WARNING)

    def _fmi_type(self, var) -> str:
        return type(var).__name__   # pythonfmu3's Float64, Int32, Boolean, String

    def _log(self, message: str, level: str = LOG_ERROR) -> None:
        try:
            self.log(message, self._LEVEL[level])
        except Exception:
            pass

    @classmethod
    def hand_start_time(cls, start_time):
        """fmi3EnterInitializationMode's startTime [s], from the C layer just before it forwards
        that call to pythonfmu3 (which drops it), the GIL held across both."""
        _HANDED_START_TIME[:] = [start_time]

    def enter_initialization_mode(self):
        if _HANDED_START_TIME:
            self.setup_experiment(_HANDED_START_TIME.pop())
        super().enter_initialization_mode()

    def setup_experiment(self, start_time, *args, **kwargs):
        # from enter_initialization_mode (pythonfmu3 0.3.4 calls it never)
        super().setup_experiment(start_time)
        self.time = self.start_time

    def do_step(self, current_time, step_size):
        try:
            if self.t_end is None and self.fmi_state == "step":
                self.start_time = current_time   # the first step fixes the start time
            outcome = self._step(current_time, step_size)
            if outcome == OK:   # `time` moves with a step that succeeded, as in the C layer
                self.time = current_time + step_size
            return Fmi3StepResult(status=_STATUS[outcome])
        except Exception:
            return Fmi3StepResult(status=Fmi3Status.error)

    def get_float64(self, vrs):
        return self._get_values("Float64", vrs, float("nan"))

    def get_int32(self, vrs):
        return self._get_values("Int32", vrs, 0)

    def get_boolean(self, vrs):
        return self._get_values("Boolean", vrs, False)

    def get_string(self, vrs):
        return self._get_values("String", vrs, "")

    def set_float64(self, vrs, values):
        self._set_values("Float64", vrs, values)

    def set_int32(self, vrs, values):
        self._set_values("Int32", vrs, values)

    def set_boolean(self, vrs, values):
        self._set_values("Boolean", vrs, values)

    def set_string(self, vrs, values):
        self._set_values("String", vrs, values)

    # ---- FMU state: the shared one, plus the independent variable ---------------------
    def _restore(self, content):
        super()._restore(content)
        self.time = self.start_time if self.t_end is None else self.t_end
