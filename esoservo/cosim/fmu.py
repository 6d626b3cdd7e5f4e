"""One co-simulation FMU instance over fmpy (FMI 2.0 and FMI 3.0 Co-Simulation).

Every FMI call goes through the raw ctypes functions that fmpy loaded, so that
we check each returned status ourselves and raise a `CosimError` naming the
instance, the call, the simulation time and the FMU's last log messages.
`Instance.port()` hands out precomputed, allocation-free call objects for the
master's hot loop.

Each distinct FMU (by content: SHA-256 of the file, remembered per path, size,
mtime and inode) is extracted and its shared library loaded once per process and
reused by later Instances, which only instantiate (and free) their own FMI
instance on it. A library is lent to one live Instance at a time; several live
instances of one FMU (one run with two plants, or runs in parallel threads) get
one extraction each, as before, so an FMU that keeps global state is not shared.
Why not unload: the libraries of our pythonfmu FMUs cannot be unloaded (Python
lives in them; the forwarding wrapper is linked -z nodelete), so freeing them per
run left each run's copy mapped from its deleted folder: ~1 MB and ~40 maps per run,
until mmap failed after ~1,550 runs.

An FMU made by pythonfmu / pythonfmu3 is moreover not freed at `Instance.close()`
but reset (fmi2Reset / fmi3Reset: pythonfmu builds a new Python object, a complete
reset) and parked on its library for the next Instance of the same name: pythonfmu
0.7.0's fmi2Instantiate compiles the model script anew each time and keeps what it
made (~6 KiB per instantiation, which no unloading can return); its reset does not.
Measured with the DCMotor FMU on one loaded library (2,000 runs of setup,
initialization, one step, terminate; this machine):

    FMI 2  instantiate + free  0.47-0.60 ms  +6.2 KiB/run    reset  0.23-0.31 ms  flat
    FMI 3  instantiate + free  0.81 ms       +0.9 KiB/run    reset  0.37 ms       +0.1 KiB/run

Reset is twice as fast and the only flat one, so it is used where it is needed; other
FMUs are instantiated anew on their kept library (a vendor FMU's reset is not trusted
to be complete). The whole (benchmarks/bench_soak.py, 10-step runs of the case 1 loop,
10,000 runs in one process): before +994 KiB and +42 maps per run, 57 ms per run;
after +0.1 KiB and 0 maps per run (FMI 2 as shipped; FMI 3: 0 and 0), ~3 ms per run.

Extraction folders are `esoservo.cosim.tempdirs` folders (`$TMPDIR/cosim-fmu-<pid>-*`), removed
at exit, and those of dead processes by `tempdirs.remove_leftovers()` (run once per
process at the first extraction); `release_all()` removes the idle ones now.
"""

import atexit
import ctypes
import hashlib
import os
import threading
from collections import deque
from collections.abc import Callable
from ctypes import byref, c_bool, c_char_p, c_double, c_float, c_int, c_size_t, c_uint, c_void_p
from functools import partial
from typing import NamedTuple

import fmpy
from fmpy.model_description import read_model_description

from . import fmpy_adapter, tempdirs
from .errors import ConfigurationError, CosimError, fmt_time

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
    if env in _log_sinks:
        sink = _log_sinks[env]
        if sink is not None:   # None: a parked instance (resetting) says something
            sink.append(_format_log(status, category, message))
    else:  # an FMU that is not ours (e.g. fmpy.simulate_fmu in the same process)
        print(_format_log(status, category, message))


def _fmi3_logger(env, status, category, message):
    sink = _log_sinks.get(env)
    if sink is not None:
        sink.append(_format_log(status, category, message))


_FMI3_CALLBACKS = None


def _fmi3_callbacks():
    """The FMI 3 log and intermediate-update callbacks, one of each per process: the
    instance environment (the number of the instance's log sink) routes the messages."""
    global _FMI3_CALLBACKS
    if _FMI3_CALLBACKS is None:
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3LogMessageCallback
        _FMI3_CALLBACKS = (fmi3LogMessageCallback(_fmi3_logger), fmi3IntermediateUpdateCallback())
    return _FMI3_CALLBACKS


def _format_log(status, category, message):
    label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
    cat = category.decode("utf-8", "replace") if category else ""
    msg = message.decode("utf-8", "replace") if message else ""
    return f"[{label}] {cat}: {msg}" if cat else f"[{label}] {msg}"


_FMI2_LOGGER = None
_FMI2_MEMORY = None


def _fmi2_callbacks(env):
    global _FMI2_LOGGER, _FMI2_MEMORY
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    if _FMI2_LOGGER is None:   # one C callback of each kind per process, for every instance
        _FMI2_LOGGER = fmi2CallbackLoggerTYPE(_fmi2_logger)
        _FMI2_MEMORY = (fmi2CallbackAllocateMemoryTYPE(fmpy.calloc),
                        fmi2CallbackFreeMemoryTYPE(fmpy.free))
    cb = fmi2CallbackFunctions()
    cb.logger = _FMI2_LOGGER
    cb.allocateMemory, cb.freeMemory = _FMI2_MEMORY
    cb.componentEnvironment = env
    fmpy_adapter.logger_proxy()(byref(cb))  # the native proxy formats the variadic message
    return cb


# --- FMUs extracted and loaded once per process ----------------------------------------

# FMUs whose instances are reset and kept instead of freed (see the module docstring),
# by the start of their generationTool
REUSE_BY_RESET = ("PythonFMU",)


class _Parked:
    """An FMI instance kept after a successful reset, with what must outlive it."""

    def __init__(self, c, env, keep):
        self.c, self.env, self.keep = c, env, keep


class _Library:
    """One extraction of one FMU with its shared library loaded (fmpy's FMU2Slave /
    FMU3Slave object: its raw functions are called with each instance's own pointer),
    and the instances parked on it by name."""

    def __init__(self, key, path, md):
        self.key = key
        self.dir = tempdirs.make("fmu")
        try:
            fmpy.extract(path, unzipdir=self.dir)
            self.fmu = fmpy_adapter.load_library(md, self.dir)
        except BaseException:
            tempdirs.remove(self.dir)
            raise
        self.fmi3 = md.fmiVersion.startswith("3")
        self.in_use = False
        self.retired = False     # its folder is gone: never lent again
        self.parked = {}         # instance name -> _Parked

    def free_parked(self):
        functions = fmpy_adapter.functions(self.fmu)
        free = functions["fmi3FreeInstance" if self.fmi3 else "fmi2FreeInstance"]
        for name, parked in list(self.parked.items()):
            del self.parked[name]
            try:
                free(parked.c)
            except Exception:
                pass
            _log_sinks.pop(parked.env, None)


_POOL = {}           # key -> [_Library]
# held while a library is loaded: fmpy's loader changes the process's working directory
# for a moment (os.chdir to the binaries folder), which would make a relative path that
# another thread resolves meanwhile point elsewhere; Instance makes its path absolute
# under it, and only a first extraction per FMU copy ever takes it for long
_LOAD_LOCK = threading.RLock()
_DIGESTS = {}        # (path, size, mtime_ns, inode, device) -> SHA-256 of the file
_POOL_LOCK = threading.Lock()
_LEFTOVERS_REMOVED = []


def _content_key(path, md):
    st = os.stat(path)
    stamp = (os.path.realpath(path), st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev)
    digest = _DIGESTS.get(stamp)
    if digest is None:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        digest = _DIGESTS[stamp] = h.hexdigest()
    return digest, md.fmiVersion, md.coSimulation.modelIdentifier


_DESCRIPTIONS = {}   # (path, size, mtime_ns, inode, device) -> fmpy ModelDescription


def cached_model_description(path):
    """fmpy's read_model_description(path), read once per file version and process (the
    key is the file's real path, size, mtime and inode: a rebuilt FMU is read again).
    The object is shared: callers must not change it."""
    st = os.stat(path)
    stamp = (os.path.realpath(path), st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev)
    md = _DESCRIPTIONS.get(stamp)
    if md is None:
        md = _DESCRIPTIONS[stamp] = read_model_description(os.fspath(path))
    return md


def _acquire(path, md, name):
    """(library, parked instance or None): a loaded library of this FMU that no live
    Instance uses (extracted if need be), preferring one with an instance parked under
    `name`, which is handed over too."""
    key = _content_key(path, md)
    with _POOL_LOCK:
        if not _LEFTOVERS_REMOVED:
            _LEFTOVERS_REMOVED.append(True)
            tempdirs.remove_leftovers()   # folders of dead processes (after a SIGKILL)
        idle = [lib for lib in _POOL.get(key, ()) if not lib.in_use and not lib.retired]
        for lib in sorted(idle, key=lambda lib: name not in lib.parked):
            lib.in_use = True
            return lib, lib.parked.pop(name, None)
    with _LOAD_LOCK:                      # not the pool's lock: extraction takes a while
        lib = _Library(key, path, md)
    lib.in_use = True
    with _POOL_LOCK:
        _POOL.setdefault(key, []).append(lib)
    return lib, None


def _release(lib):
    with _POOL_LOCK:
        lib.in_use = False
        if lib.retired:
            _retire(lib)


def _retire(lib):
    """Free its parked instances, remove the folder of an idle library and forget it
    (its code stays mapped)."""
    lib.retired = True
    if not lib.in_use:
        lib.free_parked()
        tempdirs.remove(lib.dir)
        libs = _POOL.get(lib.key, [])
        if lib in libs:
            libs.remove(lib)


def release_all():
    """Free the parked instances and remove the extraction folders of all FMUs loaded by
    this process; the next Instance extracts again. Libraries in use by a live Instance go
    when it is closed. The loaded code itself stays mapped (our pythonfmu libraries cannot
    be unloaded). Runs at exit (before esoservo.cosim.tempdirs removes what is left)."""
    with _POOL_LOCK:
        for libs in list(_POOL.values()):
            for lib in list(libs):
                _retire(lib)


atexit.register(release_all)   # after tempdirs' own handler was registered: runs before it


def loaded_libraries():
    """How many FMU extractions this process holds, and how many are in use: (total, in use)."""
    with _POOL_LOCK:
        libs = [lib for libs in _POOL.values() for lib in libs]
        return len(libs), sum(lib.in_use for lib in libs)


# --- one instance --------------------------------------------------------------------

class Port(NamedTuple):
    """Allocation-free access to some variables of one FMI type of one instance."""
    get: Callable[[], int]     # reads the variables into `values`; returns the FMI status
    set: Callable[[], int]     # writes `values` to the variables; returns the FMI status
    values: object             # the ctypes array (a list for a signal table)
    get_name: str              # the FMI function names, for error messages
    set_name: str
    indices: list              # port position -> position in the variables given to port()
    native: tuple = None       # (get address, set address, instance, value references, n,
    #                            FMI 3?): the same calls for the native loop (esoservo.cosim.loop)


class Instance:
    """One FMU instance. Use as a context manager: it always frees what it made.

    Instance(name, fmu_path, *, model_description=None, log_size=20, logging_on=False)

    logging_on=False still asks for the FMI status categories (logStatusWarning ...
    logStatusFatal) where the FMU declares them, so errors are explained in the log.
    """

    def __init__(self, name, fmu_path, *, model_description=None, log_size=20,
                 logging_on=False):
        self.name = name
        with _LOAD_LOCK:   # not while another thread loads a library (fmpy changes the cwd)
            self.path = os.path.abspath(os.fspath(fmu_path))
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
        self._lib = None          # the _Library lent to this instance
        self._c = None            # component / instance pointer (int)
        self._dir = None
        self._state = "new"       # new, instantiated, initializing, stepping, terminated, failed
        self._failed = False
        self._fatal = False       # a call returned Fatal: only freeInstance is left
        self._env = None
        self._keep = []           # ctypes objects that must outlive the instance

    # -- lifetime ------------------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def instantiate(self):
        """Create the instance on a loaded library of the FMU (extracted and loaded once
        per process, see the module docstring)."""
        try:
            self._lib, parked = _acquire(self.path, self.md, self.name)
        except OSError as e:
            raise ConfigurationError(f"instance '{self.name}': cannot extract or load "
                                     f"{self.path}: {e}") from None
        self._dir = self._lib.dir
        self._fmu = self._lib.fmu
        self._f = fmpy_adapter.functions(self._fmu)  # raw ctypes functions; we check statuses
        if parked is not None:
            self._adopt(parked)
        elif self.fmi3:
            self._instantiate3()
        else:
            self._instantiate2()
        self._state = "instantiated"

    def _reusable(self):
        tool = self.md.generationTool or ""
        return tool.startswith(REUSE_BY_RESET)

    def _adopt(self, parked):
        """Take over an instance that was reset and parked (see the module docstring)."""
        self._c = parked.c
        fmpy_adapter.set_instance(self._fmu, parked.c)
        self._env, self._keep = parked.env, parked.keep
        _log_sinks[self._env] = self.log
        p = "fmi3" if self.fmi3 else "fmi2"
        quiet = self._quiet_categories()
        cats = (c_char_p * len(quiet))(*[q.encode() for q in quiet])
        on = self.logging_on or bool(quiet)
        self._check(p + "SetDebugLogging",
                    self._f[p + "SetDebugLogging"](self._c, on, len(quiet), cats))
        if self.fmi3:
            self._step_outputs()

    def _new_env(self):
        with _POOL_LOCK:
            self._env = _next_env[0]
            _next_env[0] += 1
        _log_sinks[self._env] = self.log

    def _instantiate2(self):
        import pathlib
        self._new_env()
        cb = _fmi2_callbacks(self._env)
        self._keep.append(cb)
        uri = pathlib.Path(self._dir, "resources").as_uri()
        quiet = self._quiet_categories()
        c = self._f["fmi2Instantiate"](self.name.encode(), 1, self.md.guid.encode(),
                                       uri.encode(), byref(cb), 0,
                                       int(self.logging_on or bool(quiet)))
        if not c:
            raise self.fail("fmi2Instantiate", None, "returned NULL")
        self._c = c
        fmpy_adapter.set_instance(self._fmu, c)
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
        from fmpy.fmi3 import fmi3InstanceEnvironment, fmi3ValueReference
        lm, iu = _fmi3_callbacks()
        self._new_env()
        req = (fmi3ValueReference * 0)()
        self._keep += [req]
        res = os.path.join(self._dir, "resources") + os.path.sep
        quiet = self._quiet_categories()
        c = self._f["fmi3InstantiateCoSimulation"](
            self.name.encode(), self.md.guid.encode(), res.encode(), False,
            bool(self.logging_on or quiet), False, False, req, 0,
            fmi3InstanceEnvironment(self._env), lm, iu)
        if not c:
            raise self.fail("fmi3InstantiateCoSimulation", None, "returned NULL")
        self._c = c
        fmpy_adapter.set_instance(self._fmu, c)
        if quiet:
            cats = (c_char_p * len(quiet))(*[q.encode() for q in quiet])
            self._check("fmi3SetDebugLogging",
                        self._f["fmi3SetDebugLogging"](c, True, len(quiet), cats))
        self._step_outputs()

    def _step_outputs(self):
        """doStep's output arguments, allocated once per Instance."""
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
                raise self.fail("fmi3DoStep", st, "FMU requested to terminate the simulation")
        else:
            self._check("fmi2DoStep", self._f["fmi2DoStep"](self._c, time, step_size, 1))
        self.time = time + step_size

    def terminate(self, time=None):
        """fmiXTerminate (time: the simulation time reached, for an error message)."""
        if time is not None:
            self.time = time
        p = "fmi3" if self.fmi3 else "fmi2"
        st = self._f[p + "Terminate"](self._c)
        self._state = "terminated"
        self._check(p + "Terminate", st)

    def close(self):
        """Terminate if that is still allowed, then free the instance; the library goes
        back to the pool.

        After an Error or Fatal status only freeInstance is called, as FMI requires.
        Never raises: cleanup must not hide the error that caused it.
        """
        if self._fmu is None:
            self._cleanup_dir()
            return
        p = "fmi3" if self.fmi3 else "fmi2"
        parked = None
        try:
            if self._state in ("initializing", "stepping") and not self._failed:
                try:
                    if self._f[p + "Terminate"](self._c) >= 4:
                        self._fatal = True   # then only freeInstance
                except Exception:
                    pass
            # reset is allowed after Error too, not after Fatal
            if self._c and not self._fatal and self._reusable() \
                    and self._f[p + "Reset"](self._c) <= 1:
                parked = _Parked(self._c, self._env, self._keep)
            elif self._c:  # FMI allows freeInstance after any status
                self._f[p + "FreeInstance"](self._c)
        except Exception:
            pass
        self._fmu = None
        self._c = None
        self._state = "freed"
        if parked is None:
            _log_sinks.pop(self._env, None)
        else:
            _log_sinks[self._env] = None   # messages of a parked instance are dropped
            with _POOL_LOCK:
                self._lib.parked[self.name] = parked
        self._keep = []
        self._cleanup_dir()

    def _cleanup_dir(self):
        self._dir = None
        lib, self._lib = self._lib, None
        if lib is not None:
            _release(lib)

    # -- errors ----------------------------------------------------------------------

    def _check(self, call, status):
        if status > 1:
            raise self.fail(call, status)

    def fail(self, call, status, what=None, time=None):
        """The CosimError for `call` having returned `status` (at simulation `time`, when
        given: it becomes the instance's last known time), to raise. Status 5 is the
        FMI 3 stepper's "the FMU asked to terminate" (see stepper). After Error, Fatal or
        that, the instance is marked failed: close() then only frees it."""
        if time is not None:
            self.time = time
        if status == 5 and self.fmi3 and what is None:
            what = "asked to terminate the simulation"
        if status is not None and status >= 3:
            # after Error/Fatal we must not terminate; Fatal allows only freeInstance
            self._failed = True
            self._fatal = self._fatal or status == 4
        if what is None:
            what = "returned " + (STATUS[status] if 0 <= status < len(STATUS) else str(status))
        t = "" if self.time is None else f" at t = {fmt_time(self.time)} s"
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
        native = (ctypes.cast(get, c_void_p).value, ctypes.cast(set_, c_void_p).value,
                  self._c, vr, n, self.fmi3)
        return (partial(get, *args), partial(set_, *args), values,
                f"{p}Get{call}", f"{p}Set{call}", native)

    def _untyped(self, name):
        """A fresh function object (not fmpy's) without argtypes, for pre-converted args."""
        return fmpy_adapter.untyped_function(self._fmu, name)

    def set(self, name, value):
        """Set one variable by name (value already of the right Python type)."""
        v = self.variable(name)
        _, setter, values, _, sname, _ = self._group([v])
        values[0] = value.encode() if isinstance(value, str) else value
        self._check(sname, setter())

    def get(self, name):
        v = self.variable(name)
        getter, _, values, gname, _, _ = self._group([v])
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
        """Precomputed access to a fixed list of variables: one Port per FMI type among them
        (see Port)."""
        by_type = {}
        for i, v in enumerate(variables):
            by_type.setdefault(self.types[v.type][1], []).append(i)
        ports = []
        for idx in by_type.values():
            get, set_, values, get_name, set_name, native = self._group([variables[i] for i in idx])
            ports.append(Port(get, set_, values, get_name, set_name, idx, native))
        return ports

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

    def native_stepper(self):
        """What stepper() calls, for the native loop: (FMI version, doStep address,
        instance, addresses of the FMI 3 doStep outputs or None)."""
        f = self._f["fmi3DoStep" if self.fmi3 else "fmi2DoStep"]
        outs = (tuple(ctypes.addressof(x) for x in (self._ev, self._term, self._early, self._last))
                if self.fmi3 else None)
        return 3 if self.fmi3 else 2, ctypes.cast(f, c_void_p).value, self._c, outs
