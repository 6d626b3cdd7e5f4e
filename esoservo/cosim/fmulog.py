"""The FMUs' log messages, routed to the instance that sent them.

Each Instance gets an environment number (FMI 2 componentEnvironment, FMI 3
instanceEnvironment) and a sink (its `log` deque); one C callback of each kind per process
serves every instance and appends "[Status] category: message" to the sink of the number
the FMU passes back. fmpy's native logger proxy (it formats FMI 2's variadic message in C)
forwards to ONE static Python logger, hence the routing by number.

A parked instance (esoservo.cosim.pool: reset and kept for reuse) keeps its number with no
sink: what it says while parked is dropped. Messages with a number we never gave (an FMU
that is not ours, e.g. fmpy.simulate_fmu in the same process) are printed.
"""

import itertools
from ctypes import byref

from . import fmpy_adapter

STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]

_sinks = {}                    # environment number -> deque, or None while parked
_numbers = itertools.count(1)  # next() is atomic under the GIL


def status_name(status):
    """'OK', 'Warning', ... for an FMI status code (the number itself if unknown)."""
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


def new_sink(sink):
    """A new environment number whose messages go to `sink` (a deque)."""
    env = next(_numbers)
    _sinks[env] = sink
    return env


def route(env, sink):
    """Messages of `env` go to `sink` from now on (None: dropped, for a parked instance)."""
    _sinks[env] = sink


def forget(env):
    """`env` is gone (its instance was freed)."""
    _sinks.pop(env, None)


def _format(status, category, message):
    cat = category.decode("utf-8", "replace") if category else ""
    msg = message.decode("utf-8", "replace") if message else ""
    return f"[{status_name(status)}] {cat}: {msg}" if cat else f"[{status_name(status)}] {msg}"


def _fmi2_logger(env, instance_name, status, category, message):
    if env in _sinks:
        sink = _sinks[env]
        if sink is not None:
            sink.append(_format(status, category, message))
    else:
        print(_format(status, category, message))


def _fmi3_logger(env, status, category, message):
    sink = _sinks.get(env)
    if sink is not None:
        sink.append(_format(status, category, message))


_FMI2_LOGGER = None
_FMI2_MEMORY = None
_FMI3_CALLBACKS = None


def fmi2_callbacks(env):
    """An fmi2CallbackFunctions for an instance with environment number `env` (keep it alive
    as long as the instance)."""
    global _FMI2_LOGGER, _FMI2_MEMORY
    import fmpy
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


def fmi3_callbacks():
    """(log message callback, intermediate update callback) of FMI 3, one of each per
    process: the instance environment (its number) routes the messages."""
    global _FMI3_CALLBACKS
    if _FMI3_CALLBACKS is None:
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3LogMessageCallback
        _FMI3_CALLBACKS = (fmi3LogMessageCallback(_fmi3_logger), fmi3IntermediateUpdateCallback())
    return _FMI3_CALLBACKS
