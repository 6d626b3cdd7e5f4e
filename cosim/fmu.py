"""One co-simulation FMU instance over fmpy (FMI 2.0 and FMI 3.0 Co-Simulation).

Every FMI call goes through the raw ctypes functions that fmpy loaded, so that
we check each returned status ourselves and raise a `CosimError` naming the
instance, the call, the simulation time and the FMU's last log messages.
`Instance.port()` hands out precomputed, allocation-free call objects for the
master's hot loop.
"""

import ctypes
import shutil
import tempfile
from collections import deque
from ctypes import byref, c_bool, c_char_p, c_double, c_float, c_int, c_size_t, c_uint, c_void_p
from functools import partial

import fmpy
from fmpy.model_description import read_model_description

from .errors import ConfigurationError, CosimError

STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]

# FMI type name -> (ctypes element type, name used in fmiXGet<name>/fmiXSet<name>)
_TYPES2 = {
    "Real": (c_double, "Real"),
    "Integer": (c_int, "Integer"),
    "Enumeration": (c_int, "Integer"),
    "Boolean": (c_int, "Boolean"),  # fmi2Boolean is an int
    "String": (c_char_p, "String"),
}
_TYPES3 = {
    "Float64": (c_double, "Float64"),
    "Float32": (c_float, "Float32"),
    "Int8": (ctypes.c_int8, "Int8"),
    "UInt8": (ctypes.c_uint8, "UInt8"),
    "Int16": (ctypes.c_int16, "Int16"),
    "UInt16": (ctypes.c_uint16, "UInt16"),
    "Int32": (ctypes.c_int32, "Int32"),
    "UInt32": (ctypes.c_uint32, "UInt32"),
    "Int64": (ctypes.c_int64, "Int64"),
    "UInt64": (ctypes.c_uint64, "UInt64"),
    "Enumeration": (ctypes.c_int64, "Int64"),
    "Boolean": (c_bool, "Boolean"),
    "String": (c_char_p, "String"),
}

# Python value class of each FMI type: connections need equal classes.
_FLOAT = {"Real", "Float64", "Float32"}
_BOOL = {"Boolean"}
_STR = {"String"}


def value_class(fmi_type):
    """'float', 'int', 'bool' or 'str' for an FMI 2/3 type name."""
    if fmi_type in _FLOAT:
        return "float"
    if fmi_type in _BOOL:
        return "bool"
    if fmi_type in _STR:
        return "str"
    return "int"


_ACCEPTED = {"float": "a number (float or int)", "int": "an integer",
             "bool": "a boolean (true/false)", "str": "a string"}

# the values each FMI integer type holds (FMI 2.0 Integer and Enumeration: fmi2Integer,
# 32-bit; FMI 3.0 by name). An FMI 3 Enumeration is an Int64 but is given the 32-bit
# range too: a variable does not say its FMI version, and no enumeration needs more.
_INT_RANGES = {
    "Integer": (-2**31, 2**31 - 1), "Enumeration": (-2**31, 2**31 - 1),
    "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1),
    "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
    "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1),
}


def accepted_range(variable):
    """(low, high) a number given to `variable` must lie in: its FMI type's range (integers)
    narrowed by the min/max its model description declares; None where unbounded."""
    cls = value_class(variable.type)
    if cls not in ("int", "float"):
        return None, None
    convert = int if cls == "int" else float
    low, high = _INT_RANGES.get(variable.type, (None, None)) if cls == "int" else (None, None)
    for attr, pick in (("min", max), ("max", min)):
        text = getattr(variable, attr, None)
        if text is None or text == "":
            continue
        try:
            bound = convert(float(text)) if cls == "int" else convert(text)
        except (TypeError, ValueError, OverflowError):
            continue   # an unreadable bound is fmpy's validation's business, not ours
        current = low if attr == "min" else high
        bound = bound if current is None else pick(current, bound)
        if attr == "min":
            low = bound
        else:
            high = bound
    return low, high


def _range_text(low, high):
    if low is not None and high is not None:
        return f"[{low}, {high}]"
    return f">= {low}" if low is not None else f"<= {high}"


def _short(value):
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def coerce(variable, value, where):
    """Check a Python value against the variable's FMI type and declared min/max;
    return it converted.

    `where` names the variable in the error, e.g. "plant.m". Every value a scenario,
    a --set override or an SSP parameter binding gives passes through here.
    """
    cls = value_class(variable.type)
    given = value
    ok = False
    if cls == "float":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok:
            try:
                value = float(value)
            except OverflowError:
                raise ConfigurationError(
                    f"{where}: {variable.type} variable needs a number of double range "
                    f"(|x| <= 1.8e308), got {_short(value)}") from None
    elif cls == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
        if isinstance(value, float) and value.is_integer():
            ok, value = True, int(value)
    elif cls == "bool":
        ok = isinstance(value, bool) or (isinstance(value, int) and value in (0, 1))
        value = bool(value) if ok else value
    else:
        ok = isinstance(value, str)
    if not ok:
        accepted = _ACCEPTED[cls]
        if cls == "int":
            accepted += " in " + _range_text(*accepted_range(variable))
        raise ConfigurationError(
            f"{where}: {variable.type} variable needs {accepted}, "
            f"got {type(value).__name__} {_short(value)}")
    low, high = accepted_range(variable)
    if (low is not None and not value >= low) or (high is not None and not value <= high):
        declared = " (its type and declared min/max)" if cls == "int" else " (its declared min/max)"
        raise ConfigurationError(
            f"{where}: {_short(given)} is outside the accepted range{declared} of this "
            f"{variable.type} variable: {_range_text(low, high)}")
    return value


def parse_value(variable, text, where):
    """Convert a command-line string to the variable's FMI type (checked by coerce)."""
    cls = value_class(variable.type)
    try:
        if cls == "float":
            value = float(text)
        elif cls == "int":
            value = int(text)
        elif cls == "bool":
            low = text.strip().lower()
            if low in ("1", "true", "yes", "on"):
                value = True
            elif low in ("0", "false", "no", "off"):
                value = False
            else:
                raise ValueError(text)
        else:
            value = text
    except ValueError:
        accepted = _ACCEPTED[cls]
        if cls == "int":
            accepted += " in " + _range_text(*accepted_range(variable))
        raise ConfigurationError(
            f"{where}: {variable.type} variable needs {accepted}, got {_short(text)}") from None
    return coerce(variable, value, where)


def settable(variable):
    """Whether a parameter/start value may be set on this variable before initialization."""
    if variable.variability == "constant":
        return False
    if variable.causality in ("parameter", "input"):
        return True
    return variable.initial in ("exact", "approx") and variable.causality not in (
        "calculatedParameter", "independent", "output")


# --- logging --------------------------------------------------------------------------
# fmpy's native logger proxy (it formats the variadic message) forwards to ONE static
# Python logger, so we route FMI 2 messages by componentEnvironment to their instance.
_log_sinks = {}
_next_env = [1]


def _fmi2_logger(env, instance_name, status, category, message):
    sink = _log_sinks.get(env)
    text = _format_log(status, category, message)
    if sink is not None:
        sink.append(text)
    else:  # an FMU that is not ours (e.g. fmpy.simulate_fmu in the same process)
        print(text)


def _format_log(status, category, message):
    label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
    cat = category.decode("utf-8", "replace") if category else ""
    msg = message.decode("utf-8", "replace") if message else ""
    return f"[{label}] {cat}: {msg}" if cat else f"[{label}] {msg}"


_FMI2_LOGGER = None
_add_proxy = None


def _own_logger_proxy():
    """addLoggerProxy from a private copy of fmpy's logging library.

    The proxy keeps one static target logger per loaded library; with our own copy,
    other code in the process that uses fmpy's proxy neither steals nor gets our messages.
    """
    global _add_proxy
    if _add_proxy is None:
        import os
        from fmpy.logging import logging as shared
        try:
            import atexit
            folder = tempfile.mkdtemp(prefix="cosim_logging_")
            atexit.register(shutil.rmtree, folder, True)
            copy = os.path.join(folder, os.path.basename(shared._name))
            shutil.copyfile(shared._name, copy)
            fn = ctypes.cdll.LoadLibrary(copy).addLoggerProxy
        except OSError:  # fall back to the shared proxy
            fn = shared.addLoggerProxy
        fn.argtypes, fn.restype = [c_void_p], None
        _add_proxy = fn
    return _add_proxy


def _fmi2_callbacks(env):
    global _FMI2_LOGGER
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    if _FMI2_LOGGER is None:
        _FMI2_LOGGER = fmi2CallbackLoggerTYPE(_fmi2_logger)
    cb = fmi2CallbackFunctions()
    cb.logger = _FMI2_LOGGER
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    cb.componentEnvironment = env
    _own_logger_proxy()(byref(cb))  # the native proxy formats the variadic message
    return cb


# --- one instance --------------------------------------------------------------------

class Instance:
    """One FMU instance. Use as a context manager: it always frees what it made.

    Instance(name, fmu_path, *, model_description=None, log_size=20, logging_on=False)

    logging_on=False still asks for the FMI status categories (logStatusWarning ...
    logStatusFatal) where the FMU declares them, so errors are explained in the log.
    """

    def __init__(self, name, fmu_path, *, model_description=None, log_size=20,
                 logging_on=False):
        self.name = name
        self.path = str(fmu_path)
        self.md = model_description or read_model_description(self.path)
        if self.md.coSimulation is None:
            raise ConfigurationError(f"{name}: {self.path} has no Co-Simulation interface")
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.types = _TYPES3 if self.fmi3 else _TYPES2
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.log = deque(maxlen=log_size)
        self.logging_on = logging_on
        self.time = None          # last known simulation time, for error messages
        self._fmu = None
        self._c = None            # component / instance pointer (int)
        self._dir = None
        self._state = "new"       # new, instantiated, initializing, stepping, terminated, failed
        self._failed = False
        self._env = None
        self._keep = []           # ctypes objects that must outlive the instance

    # -- lifetime ------------------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def instantiate(self):
        """Extract the FMU, load its library and create the instance."""
        self._dir = tempfile.mkdtemp(prefix=f"cosim_{self.name}_")
        fmpy.extract(self.path, unzipdir=self._dir)
        cs = self.md.coSimulation
        kw = dict(guid=self.md.guid, unzipDirectory=self._dir,
                  modelIdentifier=cs.modelIdentifier, instanceName=self.name)
        if self.fmi3:
            from fmpy.fmi3 import FMU3Slave
            self._fmu = FMU3Slave(**kw)
        else:
            from fmpy.fmi2 import FMU2Slave
            self._fmu = FMU2Slave(**kw)
        self._f = self._fmu._functions  # raw ctypes functions; we check statuses
        if self.fmi3:
            self._instantiate3()
        else:
            self._instantiate2()
        self._state = "instantiated"

    def _instantiate2(self):
        import pathlib
        self._env = _next_env[0]
        _next_env[0] += 1
        _log_sinks[self._env] = self.log
        cb = _fmi2_callbacks(self._env)
        self._keep.append(cb)
        uri = pathlib.Path(self._dir, "resources").as_uri()
        quiet = self._quiet_categories()
        c = self._f["fmi2Instantiate"](self.name.encode(), 1, self.md.guid.encode(),
                                       uri.encode(), byref(cb), 0,
                                       int(self.logging_on or bool(quiet)))
        if not c:
            raise self._error("fmi2Instantiate", None, "returned NULL")
        self._c = self._fmu.component = c
        if quiet:  # only the status categories, so errors reach the log without debug noise
            cats = (c_char_p * len(quiet))(*[q.encode() for q in quiet])
            self._check("fmi2SetDebugLogging",
                        self._f["fmi2SetDebugLogging"](c, 1, len(quiet), cats))

    def _quiet_categories(self):
        """Standard status log categories the FMU declares, when logging_on is False."""
        if self.logging_on:
            return []
        names = [c.name for c in self.md.logCategories]
        return [n for n in names if n in ("logStatusWarning", "logStatusDiscard",
                                          "logStatusError", "logStatusFatal")]

    def _instantiate3(self):
        import os
        from fmpy.fmi3 import (fmi3InstanceEnvironment, fmi3IntermediateUpdateCallback,
                               fmi3LogMessageCallback, fmi3ValueReference)
        log = self.log

        def logger(env, status, category, message):
            log.append(_format_log(status, category, message))

        lm = fmi3LogMessageCallback(logger)
        iu = fmi3IntermediateUpdateCallback()
        req = (fmi3ValueReference * 0)()
        self._keep += [lm, iu, req]
        res = os.path.join(self._dir, "resources") + os.path.sep
        quiet = self._quiet_categories()
        c = self._f["fmi3InstantiateCoSimulation"](
            self.name.encode(), self.md.guid.encode(), res.encode(), False,
            bool(self.logging_on or quiet), False, False, req, 0, fmi3InstanceEnvironment(), lm, iu)
        if not c:
            raise self._error("fmi3InstantiateCoSimulation", None, "returned NULL")
        self._c = self._fmu.component = c
        if quiet:
            cats = (c_char_p * len(quiet))(*[q.encode() for q in quiet])
            self._check("fmi3SetDebugLogging",
                        self._f["fmi3SetDebugLogging"](c, True, len(quiet), cats))
        # doStep's output arguments, allocated once
        self._ev, self._term, self._early, self._last = c_bool(), c_bool(), c_bool(), c_double()
        self._step_refs = (byref(self._ev), byref(self._term), byref(self._early),
                           byref(self._last))

    def setup(self, start_time=0.0, stop_time=None, tolerance=None):
        """FMI 2 setupExperiment; FMI 3 keeps the values for enterInitializationMode."""
        self.time = start_time
        self._setup = (tolerance, start_time, stop_time)
        if not self.fmi3:
            self._check("fmi2SetupExperiment", self._f["fmi2SetupExperiment"](
                self._c, tolerance is not None, tolerance or 0.0, start_time,
                stop_time is not None, stop_time or 0.0))

    def enter_initialization(self):
        if self.fmi3:
            tol, start, stop = self._setup
            self._check("fmi3EnterInitializationMode", self._f["fmi3EnterInitializationMode"](
                self._c, tol is not None, tol or 0.0, start, stop is not None, stop or 0.0))
        else:
            self._check("fmi2EnterInitializationMode",
                        self._f["fmi2EnterInitializationMode"](self._c))
        self._state = "initializing"

    def exit_initialization(self):
        p = "fmi3" if self.fmi3 else "fmi2"
        self._check(p + "ExitInitializationMode", self._f[p + "ExitInitializationMode"](self._c))
        self._state = "stepping"

    def do_step(self, time, step_size):
        """One communication step from `time` (slow path; the master uses port())."""
        self.time = time
        if self.fmi3:
            st = self._f["fmi3DoStep"](self._c, time, step_size, True, *self._step_refs)
            self._check("fmi3DoStep", st)
            if self._term.value:
                raise self._error("fmi3DoStep", st, "FMU requested to terminate the simulation")
        else:
            self._check("fmi2DoStep", self._f["fmi2DoStep"](self._c, time, step_size, 1))
        self.time = time + step_size

    def terminate(self):
        p = "fmi3" if self.fmi3 else "fmi2"
        st = self._f[p + "Terminate"](self._c)
        self._state = "terminated"
        self._check(p + "Terminate", st)

    def close(self):
        """Terminate if that is still allowed, then free the instance and library.

        After an Error or Fatal status only freeInstance is called, as FMI requires.
        Never raises: cleanup must not hide the error that caused it.
        """
        if self._fmu is None:
            self._cleanup_dir()
            return
        p = "fmi3" if self.fmi3 else "fmi2"
        try:
            if self._state in ("initializing", "stepping") and not self._failed:
                try:
                    self._f[p + "Terminate"](self._c)
                except Exception:
                    pass
            if self._c:  # FMI allows freeInstance after any status
                self._f[p + "FreeInstance"](self._c)
        except Exception:
            pass
        try:
            self._fmu.freeLibrary()
        except Exception:
            pass
        self._fmu = None
        self._c = None
        self._state = "freed"
        _log_sinks.pop(self._env, None)
        self._cleanup_dir()

    def _cleanup_dir(self):
        if self._dir:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

    # -- errors ----------------------------------------------------------------------

    def _check(self, call, status):
        if status > 1:
            raise self._error(call, status)

    def _error(self, call, status, what=None):
        if status is not None and status >= 3:
            # after Error/Fatal we must not terminate; Fatal allows only freeInstance
            self._failed = True
        if what is None:
            what = "returned " + (STATUS[status] if 0 <= status < len(STATUS) else str(status))
        t = "" if self.time is None else f" at t={self.time!r} s"
        return CosimError(f"instance '{self.name}': {call} {what}{t}",
                          instance=self.name, call=call, time=self.time,
                          status=status, log=list(self.log))

    # -- variables by name ------------------------------------------------------------

    def variable(self, name):
        try:
            return self.variables[name]
        except KeyError:
            raise ConfigurationError(f"{self.name}: unknown variable '{name}'") from None

    def _group(self, variables):
        """ctypes arrays and raw get/set functions for variables of one FMI type."""
        ctype, call = self.types[variables[0].type]
        n = len(variables)
        vr = (c_uint * n)(*[v.valueReference for v in variables])
        values = (ctype * n)()
        p = "fmi3" if self.fmi3 else "fmi2"
        get, set_ = self._untyped(f"{p}Get{call}"), self._untyped(f"{p}Set{call}")
        # arguments converted once: a call then costs about half of fmpy's typed call
        args = (c_void_p(self._c), vr, c_size_t(n), values) + ((c_size_t(n),) if self.fmi3 else ())
        return (partial(get, *args), partial(set_, *args), values,
                f"{p}Get{call}", f"{p}Set{call}")

    def _untyped(self, name):
        """A fresh function object (not fmpy's) without argtypes, for pre-converted args."""
        f = self._fmu.dll[name]
        f.restype = c_int
        return f

    def set(self, name, value):
        """Set one variable by name (value already of the right Python type)."""
        v = self.variable(name)
        _, setter, values, _, sname = self._group([v])
        values[0] = value.encode() if isinstance(value, str) else value
        self._check(sname, setter())

    def get(self, name):
        v = self.variable(name)
        getter, _, values, gname, _ = self._group([v])
        self._check(gname, getter())
        x = values[0]
        cls = value_class(v.type)
        if cls == "str":
            return x.decode() if x else ""
        return bool(x) if cls == "bool" else x

    def apply(self, values):
        """Set parameters / start values from a {name: value} dict."""
        for name, value in values.items():
            self.set(name, value)

    # -- FMU state --------------------------------------------------------------------

    def get_state(self):
        p, s = ("fmi3", "FMUState") if self.fmi3 else ("fmi2", "FMUstate")
        state = c_void_p()
        self._check(f"{p}Get{s}", self._f[f"{p}Get{s}"](self._c, byref(state)))
        return state

    def set_state(self, state):
        p, s = ("fmi3", "FMUState") if self.fmi3 else ("fmi2", "FMUstate")
        self._check(f"{p}Set{s}", self._f[f"{p}Set{s}"](self._c, state))

    def free_state(self, state):
        p, s = ("fmi3", "FMUState") if self.fmi3 else ("fmi2", "FMUstate")
        self._check(f"{p}Free{s}", self._f[f"{p}Free{s}"](self._c, byref(state)))

    # -- hot loop ---------------------------------------------------------------------

    def port(self, variables):
        """Precomputed access to a fixed list of variables, grouped by FMI type.

        Returns a list of groups (getter, setter, values, get_name, set_name, indices):
        getter()/setter() are argument-free partials of the raw FMI functions that
        read into / write from the ctypes array `values`; `indices` maps each group
        position back to the position in `variables`.
        """
        by_type = {}
        for i, v in enumerate(variables):
            by_type.setdefault(self.types[v.type][1], []).append(i)
        groups = []
        for idx in by_type.values():
            g = self._group([variables[i] for i in idx])
            groups.append(g + (idx,))
        return groups

    def stepper(self):
        """An allocation-free step(time, step_size, 1) -> status for the master loop.

        Status 5 from an FMI 3 FMU means it asked to terminate the simulation.
        """
        if self.fmi3:
            f, c, refs, term = self._f["fmi3DoStep"], self._c, self._step_refs, self._term

            def step3(t, h, _no_set_prior):
                st = f(c, t, h, True, *refs)
                return 5 if (st <= 1 and term.value) else st  # 5: terminate requested
            return step3
        return partial(self._f["fmi2DoStep"], self._c)
