"""Seeded random FMI 2.0 call sequences on one FMU binary, as a careless or hostile host
makes them: any function in any state, value references in and out of range, sizes 0 to
4, NULL where FMI allows it and where not (for the sizes and pointers our layers must
check), NaN / inf / denormal values, doStep times off the clock, FMU states got, set,
freed twice, serialized, damaged and deserialized. Run in its own process:

    python sequence_probe.py <unzipped FMU dir> <model identifier> <guid> <seed> <calls> [finite]

("finite": no step longer than 1 s)

prints one JSON list, per call [function, status, [logged lines]]: the answers that
must be the same in the Python and the native build of the model."""
from __future__ import annotations

import ctypes
import json
import random
import sys
from ctypes import POINTER, byref, c_char, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

# in-range values and hostile ones: huge (overflowing t**3, exp, sin's argument, a quantized
# position), tiny and subnormal (a step of 1e-300 s, h_internal = 1e-300 s), non-finite
REALS = (0.0, 1.0, -2.5, 2e-4, 1e-310, 5e-324, -0.0, float("nan"), float("inf"), -float("inf"),
         1e300, 7.0, 1e308, -1e308, 1.7e308, 1e-300, 4096.0, -1e8)
STEPS = (2e-4, 4e-4, 3e-4, 0.0, -1e-3, float("nan"), 1e300, 1e-12, 5e-324, 1e-300, 1.7e308)
STARTS = (0.0, 0.0, 1.0, 10.0, -1e8, 1e300, 5e-324, -1.7e308, float("nan"))   # setupExperiment's start time


def main(folder, identifier, guid, seed, calls, only_finite=""):
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.logging import addLoggerProxy
    lib = ctypes.CDLL(str(Path(folder) / "binaries" / "linux64" / f"{identifier}.so"))
    lines: list = []

    def logger(env, name, status, category, message):
        lines.append(message.decode("utf-8", "backslashreplace"))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    addLoggerProxy(byref(callbacks))
    f = lib
    f.fmi2Instantiate.restype = c_void_p
    f.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]
    for name in ("fmi2SetupExperiment",):
        getattr(f, name).argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
    for name in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset"):
        getattr(f, name).argtypes = [c_void_p]
    f.fmi2FreeInstance.argtypes = [c_void_p]
    f.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
    for t in ("Real", "Integer", "Boolean"):
        getattr(f, f"fmi2Get{t}").argtypes = [c_void_p, POINTER(c_uint), c_size_t, c_void_p]
        getattr(f, f"fmi2Set{t}").argtypes = [c_void_p, POINTER(c_uint), c_size_t, c_void_p]
    for name in ("fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus"):
        getattr(f, name).argtypes = [c_void_p, c_int, c_void_p]
    f.fmi2GetFMUstate.argtypes = [c_void_p, POINTER(c_void_p)]
    f.fmi2SetFMUstate.argtypes = [c_void_p, c_void_p]
    f.fmi2FreeFMUstate.argtypes = [c_void_p, POINTER(c_void_p)]
    f.fmi2SerializedFMUstateSize.argtypes = [c_void_p, c_void_p, POINTER(c_size_t)]
    f.fmi2SerializeFMUstate.argtypes = [c_void_p, c_void_p, POINTER(c_char), c_size_t]
    f.fmi2DeSerializeFMUstate.argtypes = [c_void_p, POINTER(c_char), c_size_t, POINTER(c_void_p)]

    steps = tuple(h for h in STEPS if not (only_finite and h > 1.0))
    rng = random.Random(int(seed))
    resources = (Path(folder) / "resources").as_uri().encode()
    inst = f.fmi2Instantiate(b"host%s%n", 1, guid.encode(), resources, ctypes.addressof(callbacks), 0, 1)
    assert inst, lines
    n_vars = 40
    t = 0.0
    states: list = []      # live FMU state pointers (host side)
    blobs: list = []       # serialized states
    out = []

    def vrs(n):
        return (c_uint * max(n, 1))(*[rng.choice((rng.randrange(n_vars), rng.randrange(n_vars), 999, 2**32 - 1))
                                      for _ in range(max(n, 1))])

    def value_arrays(kind, n):
        if kind == "Real":
            return (c_double * max(n, 1))(*[rng.choice(REALS) for _ in range(max(n, 1))])
        return (c_int * max(n, 1))(*[rng.choice((0, 1, -1, 3, 4096, 2**31 - 1, -2**31)) for _ in range(max(n, 1))])

    phase = "instantiated"   # the host's guess, to steer most calls towards deep states
    sensible = {"instantiated": "setup", "setup": "enter", "initialization": "exit", "step": "step",
                "error": "reset"}
    for _ in range(int(calls)):
        del lines[:]
        if rng.random() < 0.55:
            op = sensible.get(phase, "reset")
        else:
            op = rng.choice(("setup", "enter", "exit", "step", "step", "get", "get", "set", "set",
                             "terminate", "reset", "status", "getstate", "setstate", "freestate",
                             "serialize", "deserialize"))
        steer = op == sensible.get(phase)
        status = None
        if op == "setup":
            start = 0.0 if steer else rng.choice(STARTS)
            status = f.fmi2SetupExperiment(inst, 0, 0.0, start, 0, 0.0)
            name = "fmi2SetupExperiment"
            if status == 0:
                t = start
        elif op == "enter":
            name, status = "fmi2EnterInitializationMode", f.fmi2EnterInitializationMode(inst)
        elif op == "exit":
            name, status = "fmi2ExitInitializationMode", f.fmi2ExitInitializationMode(inst)
        elif op == "terminate":
            name, status = "fmi2Terminate", f.fmi2Terminate(inst)
        elif op == "reset":
            name, status = "fmi2Reset", f.fmi2Reset(inst)
            if status == 0:
                t = 0.0
        elif op == "step":
            h = 2e-4 if steer and rng.random() < 0.8 else rng.choice(steps)
            at = t if (steer or rng.random() < 0.9) else rng.choice((t + 1.0, float("nan")))
            name, status = "fmi2DoStep", f.fmi2DoStep(inst, at, h, 1)
            if status == 0:
                t = at + h
        elif op in ("get", "set"):
            kind = rng.choice(("Real", "Real", "Integer", "Boolean"))
            n = rng.choice((0, 1, 1, 2, 4))
            refs, values = vrs(n), value_arrays(kind, n)
            name = f"fmi2{op.capitalize()}{kind}"
            status = getattr(f, name)(inst, refs, n, values)
            if op == "get" and status == 0 and n:
                lines.append("values " + " ".join(repr(v) for v in values[:n]))
        elif op == "status":
            name = rng.choice(("fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus"))
            kind = rng.choice((0, 1, 2, 3))
            value = (c_double if name == "fmi2GetRealStatus" else c_int)()
            status = getattr(f, name)(inst, kind, byref(value))
            if status == 0:
                lines.append(f"value {value.value!r}")
        elif op == "getstate":
            s = c_void_p()
            name, status = "fmi2GetFMUstate", f.fmi2GetFMUstate(inst, byref(s))
            if status == 0:
                states.append(s.value)
        elif op == "setstate":
            name = "fmi2SetFMUstate"
            if not states:
                continue
            status = f.fmi2SetFMUstate(inst, rng.choice(states))
            lines.append("restored")   # the host's clock is unknown now: re-read below
            t = None
        elif op == "freestate":
            name = "fmi2FreeFMUstate"
            if not states:
                continue
            s = c_void_p(states.pop(rng.randrange(len(states))) if rng.random() < 0.9 else None)
            status = f.fmi2FreeFMUstate(inst, byref(s))
        elif op == "serialize":
            name = "fmi2SerializeFMUstate"
            if not states:
                continue
            size = c_size_t()
            s = rng.choice(states)
            status = f.fmi2SerializedFMUstateSize(inst, s, byref(size))
            if status == 0:
                n = size.value if rng.random() < 0.9 else max(size.value - 1, 0)
                buffer = ctypes.create_string_buffer(max(n, 1))
                status = f.fmi2SerializeFMUstate(inst, s, buffer, n)
                if status == 0:
                    blobs.append(buffer.raw[:n])
                    lines.append(f"{n} bytes")
        else:
            name = "fmi2DeSerializeFMUstate"
            if not blobs:
                continue
            data = bytearray(rng.choice(blobs))
            if data and rng.random() < 0.5:
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            buffer = ctypes.create_string_buffer(bytes(data), max(len(data), 1))
            s = c_void_p()
            status = f.fmi2DeSerializeFMUstate(inst, buffer, len(data), byref(s))
            if status == 0:
                states.append(s.value)
        if t is None:   # after a restore: where the FMU's clock is (fmi2LastSuccessfulTime)
            value = c_double()
            t = value.value if f.fmi2GetRealStatus(inst, 2, byref(value)) == 0 else 0.0
            lines.append(f"clock {t!r}")
        out.append([name, status, list(lines)])
        if status is not None and status >= 3:
            phase = "error"
        elif status == 0:
            phase = {"fmi2SetupExperiment": "setup", "fmi2EnterInitializationMode": "initialization",
                     "fmi2ExitInitializationMode": "step", "fmi2Reset": "instantiated",
                     "fmi2Terminate": "terminated", "fmi2SetFMUstate": "unknown"}.get(name, phase)
    f.fmi2FreeInstance(inst)
    print(json.dumps(out))


if __name__ == "__main__":
    main(*sys.argv[1:])
