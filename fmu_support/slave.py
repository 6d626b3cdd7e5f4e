"""The FMI 2.0 state machine, written once for all our pythonfmu slaves.

A model subclasses `TableSlave` and names its interface module (see
`fmu_support.table_logic`, which holds all that does not depend on the FMI
version). What is here is what FMI 2.0 / pythonfmu does its own way: the
variable types and enums, Fmi2Status, the FMI 2 getter/setter names, and
doStep's bool: a step that is not OK returns `fmi2Discard`, the only non-OK
status pythonfmu can return without destroying the instance.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import sys
from pathlib import Path

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real

from fmu_support.table_logic import OK, TableLogic

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}

# pythonfmu 0.7.0's library keeps its Python state in a static shared_ptr, which the C
# runtime destroys at process exit, and then resets that shared_ptr again from an ELF
# destructor (finalizePythonInterpreter): a write to freed memory (valgrind shows it),
# seen as intermittent "corrupted double-linked list" aborts at exit, in Python hosts
# and native hosts alike. Registering finalizePythonInterpreter as an exit handler once
# an instance exists makes it run before that static's destructor (exit handlers run
# last in, first out), so both later steps find an empty pointer. The library stays mapped
# until exit (its C++ unique symbols make glibc keep it loaded), so the call is safe.
_EXIT_RESET_REGISTERED: set[str] = set()


def _reset_pythonfmu_state_at_exit(resources, model_identifier: str) -> None:
    if not resources or not sys.platform.startswith("linux"):
        return
    library = Path(resources).parent / "binaries" / "linux64" / f"{model_identifier}.so"
    if str(library) in _EXIT_RESET_REGISTERED or not library.is_file():
        return   # registered already, or not running from an FMU (the build)
    reset = ctypes.CDLL(str(library)).finalizePythonInterpreter
    # libc exports no atexit() (it is linked statically into programs); __cxa_atexit
    # with no DSO handle is the same registration. The argument is ignored.
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    if libc.__cxa_atexit(ctypes.cast(reset, ctypes.c_void_p), None, None) != 0:
        raise OSError("__cxa_atexit refused the registration")
    _EXIT_RESET_REGISTERED.add(str(library))


class TableSlave(TableLogic, Fmi2Slave):
    _GET_STATE, _SET_STATE = "fmi2GetFMUstate", "fmi2SetFMUstate"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._init_table_state()
        for var in self.VARIABLES:
            self.register_variable(_TYPES[var.type](
                var.name,
                causality=getattr(Fmi2Causality, var.causality),
                variability=getattr(Fmi2Variability, var.fmi_variability),
                description=var.description,
            ))
        self._real_names = {vr: var.name for vr, var in self.vars.items() if isinstance(var, Real)}
        try:
            _reset_pythonfmu_state_at_exit(self.resources, type(self).__name__)
        except Exception as exc:   # the FMU still works; only the exit-time risk remains
            self.log(f"{self.instance_name}: could not register pythonfmu's state reset "
                     f"at exit: {exc!r}", Fmi2Status.warning)

    def _log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    # pythonfmu's C++ passes start_time only
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = start_time

    def do_step(self, current_time, step_size):
        return self._step(current_time, step_size) == OK

    # Real get/set are on every macro step's path: straight attribute access by value
    # reference (pythonfmu numbers variables in registration order, i.e. table order);
    # anything unusual goes through pythonfmu's own checks, which raise, and is logged.
    def get_real(self, vrs):
        try:
            if self.in_initialization:   # outputs follow what is set now
                self._build_quietly()
            names = self._real_names
            return [getattr(self, names[vr]) for vr in vrs]
        except KeyError:
            return self._guard(super().get_real, "fmi2GetReal", vrs, [0.0] * len(vrs))
        except Exception as exc:
            self._log_error(f"{self.instance_name}: fmi2GetReal failed: {exc!r}")
            return [0.0] * len(vrs)

    def set_real(self, vrs, values):
        try:
            names = self._real_names
            for vr, value in zip(vrs, values):
                setattr(self, names[vr], value)
        except Exception:
            self._guard(super().set_real, "fmi2SetReal", vrs, None, values)

    def get_integer(self, vrs):
        return self._guard(super().get_integer, "fmi2GetInteger", vrs, [0] * len(vrs))

    def get_boolean(self, vrs):
        return self._guard(super().get_boolean, "fmi2GetBoolean", vrs, [False] * len(vrs))

    def get_string(self, vrs):
        return self._guard(super().get_string, "fmi2GetString", vrs, [""] * len(vrs))

    def set_integer(self, vrs, values):
        self._guard(super().set_integer, "fmi2SetInteger", vrs, None, values)

    def set_boolean(self, vrs, values):
        self._guard(super().set_boolean, "fmi2SetBoolean", vrs, None, values)

    def set_string(self, vrs, values):
        self._guard(super().set_string, "fmi2SetString", vrs, None, values)
