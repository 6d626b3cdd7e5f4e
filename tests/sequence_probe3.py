"""Seeded random FMI 3.0 call sequences on one FMU binary, as a careless or hostile host
makes them: any FMI 3.0 function (Co-Simulation, and the Model Exchange, clock, event,
derivative functions our FMUs refuse) in any state, value references in and out of range,
sizes 0 to huge, nValues that do not match, NULL where FMI allows it and where not, NaN /
inf / denormal / huge / tiny values (parameters, inputs, start times, step sizes), doStep times off the clock, strings with `%`, second instances with
hostile instantiation arguments, FMU states got, set, freed twice, serialized, damaged and
deserialized. The twin of sequence_probe.py (FMI 2.0). Run in its own process:

    python sequence_probe3.py <unzipped FMU dir> <model identifier> <token> <seed> <calls> [flags]

flags, comma-separated: "finite": no step longer than 1 s; "start": startTime other than 0 (pythonfmu3
drops it: the C layer answers `time` and hands startTime to the Python slave, so that outputs read in
Initialization Mode are those of startTime; tests/test_fmi3_fmus.py)

prints one JSON list, per call [function, status, [logged lines]]: the answers that must be
the same in the Python and the native FMI 3.0 build of the model."""
from __future__ import annotations

import ctypes
import json
import random
import sys
from ctypes import (CFUNCTYPE, POINTER, byref, c_bool, c_char, c_char_p, c_double, c_int, c_int32,
                    c_size_t, c_uint32, c_void_p)
from pathlib import Path

# in-range values and hostile ones: huge (overflowing t**3, exp, sin's argument, a quantized
# position), tiny and subnormal (a step of 1e-300 s, h_internal = 1e-300 s), non-finite
REALS = (0.0, 1.0, -2.5, 2e-4, 1e-310, 5e-324, -0.0, float("nan"), float("inf"), -float("inf"),
         1e300, 7.0, 1e308, -1e308, 1.7e308, 1e-300, 4096.0, -1e8)
INTS = (0, 1, -1, 2, 3, 4096, 2**31 - 1, -2**31)
STEPS = (2e-4, 4e-4, 3e-4, 0.0, -1e-3, float("nan"), float("inf"), 1e300, 1e-12, 5e-324, 1e-300, 1.7e308)
HUGE = (2**31, 2**62, 2**64 - 1)      # sizes no host array has: a bad reference comes first
STRINGS = (b"", b"%s%n%x", b"abc", "\u00e9".encode(), b"\xff\xfe")
NAMES = (None, b"", b"   ", b"%s%n%p", b"\xff\xfe", b"x" * 100_000, b"second")
LOGGER = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)

# functions our FMUs refuse whatever the state, by argument kinds after the instance:
# vr = value references (4), n = a count, p = a writable buffer, d = a double, b = a bool,
# u = one value reference
REFUSED = {
    "fmi3EnterEventMode": "", "fmi3EnterStepMode": "", "fmi3EnterConfigurationMode": "",
    "fmi3ExitConfigurationMode": "", "fmi3EvaluateDiscreteStates": "",
    "fmi3UpdateDiscreteStates": "pppppp", "fmi3EnterContinuousTimeMode": "",
    "fmi3CompletedIntegratorStep": "bpp", "fmi3SetTime": "d", "fmi3SetContinuousStates": "pn",
    "fmi3GetContinuousStateDerivatives": "pn", "fmi3GetEventIndicators": "pn",
    "fmi3GetContinuousStates": "pn", "fmi3GetNominalsOfContinuousStates": "pn",
    "fmi3GetNumberOfEventIndicators": "p", "fmi3GetNumberOfContinuousStates": "p",
    "fmi3GetNumberOfVariableDependencies": "up", "fmi3GetVariableDependencies": "uppppn",
    "fmi3GetDirectionalDerivative": "vrnvrnpnpn", "fmi3GetAdjointDerivative": "vrnvrnpnpn",
    "fmi3GetOutputDerivatives": "vrnpnp", "fmi3GetIntervalDecimal": "vrnpp",
    "fmi3GetIntervalFraction": "vrnppp", "fmi3GetShiftDecimal": "vrnp",
    "fmi3GetShiftFraction": "vrnpp", "fmi3SetIntervalDecimal": "vrnp",
    "fmi3SetIntervalFraction": "vrnpp", "fmi3SetShiftDecimal": "vrnp",
    "fmi3SetShiftFraction": "vrnpp", "fmi3ActivateModelPartition": "ud",
}
# the types of which our FMUs have no variable
EMPTY_TYPES = ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64")


def main(folder, identifier, token, seed, calls, flags=""):
    flags = set(flags.split(",")) - {""}
    only_finite = "finite" in flags
    other_starts = "start" in flags
    lib = ctypes.CDLL(str(Path(folder) / "binaries" / "x86_64-linux" / f"{identifier}.so"))
    lines: list = []

    @LOGGER
    def logger(env, status, category, message):
        text = (message or b"(NULL)").decode("utf-8", "backslashreplace")
        lines.append(f"{status} " + text.replace(token, "<this FMU's token>"))

    f = lib
    f.fmi3InstantiateCoSimulation.restype = c_void_p
    f.fmi3InstantiateCoSimulation.argtypes = [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_bool, c_bool,
                                              c_void_p, c_size_t, c_void_p, LOGGER, c_void_p]
    f.fmi3FreeInstance.argtypes = [c_void_p]
    f.fmi3SetDebugLogging.argtypes = [c_void_p, c_bool, c_size_t, c_void_p]
    f.fmi3EnterInitializationMode.argtypes = [c_void_p, c_bool, c_double, c_double, c_bool, c_double]
    for name in ("fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset"):
        getattr(f, name).argtypes = [c_void_p]
    f.fmi3DoStep.argtypes = [c_void_p, c_double, c_double, c_bool, c_void_p, c_void_p, c_void_p, c_void_p]
    for t in ("Float64", "Int32", "Boolean", "String") + EMPTY_TYPES:
        getattr(f, f"fmi3Get{t}").argtypes = [c_void_p, c_void_p, c_size_t, c_void_p, c_size_t]
        getattr(f, f"fmi3Set{t}").argtypes = [c_void_p, c_void_p, c_size_t, c_void_p, c_size_t]
    f.fmi3GetBinary.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p, c_void_p, c_size_t]
    f.fmi3SetBinary.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p, c_void_p, c_size_t]
    f.fmi3GetClock.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p]
    f.fmi3SetClock.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p]
    f.fmi3GetFMUState.argtypes = [c_void_p, c_void_p]
    f.fmi3SetFMUState.argtypes = [c_void_p, c_void_p]
    f.fmi3FreeFMUState.argtypes = [c_void_p, c_void_p]
    f.fmi3SerializedFMUStateSize.argtypes = [c_void_p, c_void_p, c_void_p]
    f.fmi3SerializeFMUState.argtypes = [c_void_p, c_void_p, c_void_p, c_size_t]
    f.fmi3DeserializeFMUState.argtypes = [c_void_p, c_void_p, c_size_t, c_void_p]
    kinds = {"vr": c_void_p, "n": c_size_t, "p": c_void_p, "d": c_double, "b": c_bool, "u": c_uint32}
    for name, spec in REFUSED.items():
        getattr(f, name).argtypes = [c_void_p] + [kinds[k] for k in _split(spec)]

    steps = tuple(h for h in STEPS if not (only_finite and h > 1.0))
    rng = random.Random(int(seed))
    resources = (str(Path(folder) / "resources") + "/").encode()
    inst = f.fmi3InstantiateCoSimulation(b"host%s%n", token.encode(), resources, False, True, False, False,
                                         None, 0, None, logger, None)
    assert inst, lines
    n_vars, time_vr, by_type = _variables(folder)
    n_vars += 2   # and two references past the end
    t = 0.0
    states: list = []      # live FMU state pointers (host side)
    blobs: list = []       # serialized states
    out = []
    keep = []              # buffers alive until the next call

    def ref(n, huge=False, kind=None):
        """(pointer to n value references, or NULL) for a call with count n: mostly of the
        variables of `kind`, some of any type, some past the end."""
        if rng.random() < 0.05:
            return None
        count = 4 if huge else max(n, 1)

        def one():
            x = rng.random()
            if x < 0.6 and by_type.get(kind):
                return rng.choice(by_type[kind])
            return rng.randrange(n_vars) if x < 0.85 else rng.choice((999, 2**31, 2**32 - 1))
        refs = [one() for _ in range(count)]
        if huge:
            refs[0] = rng.choice((999, 2**32 - 1))
        array = (c_uint32 * count)(*refs)
        keep.append(array)
        return ctypes.addressof(array)

    def values(kind, n, huge=False):
        count = 4 if huge else max(n, 1)
        if rng.random() < 0.05:
            return None, None
        if kind == "Float64":
            array = (c_double * count)(*[rng.choice(REALS) for _ in range(count)])
        elif kind == "Int32":
            array = (c_int32 * count)(*[rng.choice(INTS) for _ in range(count)])
        elif kind == "Boolean":
            array = (c_bool * count)(*[rng.random() < 0.5 for _ in range(count)])
        elif kind == "String":
            array = (c_char_p * count)(*[rng.choice(STRINGS) for _ in range(count)])
        else:
            array = (c_char * (8 * count))()
        keep.append(array)
        return array, ctypes.addressof(array)

    def buffer():
        array = (c_char * 256)()
        keep.append(array)
        return ctypes.addressof(array)

    phase = "instantiated"   # the host's guess, to steer most calls towards deep states
    sensible = {"instantiated": "enter", "initialization": "exit", "step": "step", "error": "reset",
                "terminated": "reset"}
    for k in range(int(calls)):
        # each call's choices from its own generator: a drift changes no later call's arguments
        rng = random.Random(f"{seed}:{k}")
        del lines[:]
        del keep[:]
        if rng.random() < 0.5:
            op = sensible.get(phase, "reset")
        else:
            op = rng.choice(("enter", "exit", "step", "step", "get", "get", "set", "set", "terminate",
                             "reset", "logging", "empty", "refused", "getstate", "setstate", "freestate",
                             "serialize", "deserialize", "instantiate", "null"))
        steer = op == sensible.get(phase)
        status = None
        if op == "enter":
            start = 0.0 if steer else rng.choice((0.0, 0.0, float("nan"), float("inf"))
                                                 + ((1.0, -1.0, 10.0, -1e8, 1e300, 5e-324, -1.7e308) if other_starts else ()))
            stop_defined = rng.random() < 0.3
            stop = rng.choice((10.0, 0.5, start, -5.0, float("nan"), float("inf")))
            tolerance_defined = rng.random() < 0.2
            name = "fmi3EnterInitializationMode"
            status = f.fmi3EnterInitializationMode(inst, tolerance_defined, rng.choice((1e-6, -1.0, float("nan"))),
                                                   start, stop_defined, stop)
            if status == 0:
                t = start
        elif op == "exit":
            name, status = "fmi3ExitInitializationMode", f.fmi3ExitInitializationMode(inst)
        elif op == "terminate":
            name, status = "fmi3Terminate", f.fmi3Terminate(inst)
        elif op == "reset":
            name, status = "fmi3Reset", f.fmi3Reset(inst)
            if status == 0:
                t = 0.0
        elif op == "step":
            h = 2e-4 if steer and rng.random() < 0.8 else rng.choice(steps)
            at = t if (steer or rng.random() < 0.9) else rng.choice((t + 1.0, float("nan"), t - 2e-4))
            outs = [c_bool(True), c_bool(False), c_bool(True), c_double(-7.0)]
            pointers = [byref(x) if rng.random() < 0.97 else None for x in outs]
            name = "fmi3DoStep"
            status = f.fmi3DoStep(inst, at, h, rng.random() < 0.5, *pointers)
            if status in (0, 1, 2):
                lines.append("flags " + " ".join(repr(x.value) if p is not None else "-"
                                                 for x, p in zip(outs, pointers)))
            if status == 0:
                t = at + h
        elif op in ("get", "set"):
            kind = rng.choice(("Float64", "Float64", "Int32", "Boolean", "String"))
            huge = rng.random() < 0.04
            n = rng.choice(HUGE) if huge else rng.choice((0, 1, 1, 1, 2, 4))
            n_values = n if rng.random() < 0.93 else rng.choice((0, n + 1, max(n - 1, 0)))
            refs = ref(n, huge, kind)
            array, pointer = values(kind, n, huge)
            name = f"fmi3{op.capitalize()}{kind}"
            _trace(name, refs is None, n, pointer is None, n_values)
            status = getattr(f, name)(inst, refs, n, pointer, n_values)
            if op == "get" and status == 0 and n and array is not None:
                shown = [array[k] for k in range(min(n, len(array)))]
                if kind == "String":
                    shown = [(s or b"(NULL)").decode("utf-8", "backslashreplace") for s in shown]
                lines.append("values " + " ".join(repr(v) for v in shown))
        elif op == "logging":
            n = rng.choice((0, 0, 1, 2))
            categories = (c_char_p * 2)(b"logStatusError", b"%s%n")
            pointer = ctypes.addressof(categories) if rng.random() < 0.9 else None
            name = "fmi3SetDebugLogging"
            status = f.fmi3SetDebugLogging(inst, rng.random() < 0.7, n, pointer)
        elif op == "empty":
            kind = rng.choice(EMPTY_TYPES + ("Binary", "Clock"))
            what = rng.choice(("Get", "Set"))
            n = rng.choice((0, 0, 1, 2))
            refs = ref(n)
            name = f"fmi3{what}{kind}"
            if kind == "Binary":
                status = getattr(f, name)(inst, refs, n, buffer(), buffer(), n)
            elif kind == "Clock":
                status = getattr(f, name)(inst, refs, n, buffer())
            else:
                status = getattr(f, name)(inst, refs, n, buffer(), n)
        elif op == "refused":
            name = rng.choice(sorted(REFUSED))
            args = []
            for k in _split(REFUSED[name]):
                args.append({"vr": lambda: ref(1), "n": lambda: rng.choice((0, 1, 2)), "p": buffer,
                             "d": lambda: rng.choice(REALS), "b": lambda: rng.random() < 0.5,
                             "u": lambda: rng.choice((0, 3, 999))}[k]())
            status = getattr(f, name)(inst, *args)
        elif op == "instantiate":
            name = "fmi3InstantiateCoSimulation"
            other_name = rng.choice(NAMES)
            other_token = rng.choice((token.encode(), token.encode(), b"{bad}", None, b""))
            event_mode = rng.random() < 0.2
            n_required = rng.choice((0, 0, 1, 3))
            required = (c_uint32 * 3)(0, 1, 999) if rng.random() < 0.5 else None
            other = f.fmi3InstantiateCoSimulation(other_name, other_token, resources, False, True, event_mode,
                                                  False, ctypes.addressof(required) if required else None,
                                                  n_required, None, logger, None)
            lines.append("instance" if other else "NULL")
            if other:
                f.fmi3FreeInstance(other)
        elif op == "null":
            name = rng.choice(("fmi3DoStep", "fmi3ExitInitializationMode", "fmi3GetFloat64", "fmi3Terminate",
                               "fmi3Reset", "fmi3GetFMUState", "fmi3SetDebugLogging"))
            no = None
            if name == "fmi3DoStep":
                status = f.fmi3DoStep(no, 0.0, 2e-4, False, None, None, None, None)
            elif name == "fmi3GetFloat64":
                status = f.fmi3GetFloat64(no, ref(1), 1, buffer(), 1)
            elif name == "fmi3GetFMUState":
                status = f.fmi3GetFMUState(no, buffer())
            elif name == "fmi3SetDebugLogging":
                status = f.fmi3SetDebugLogging(no, True, 0, None)
            else:
                status = getattr(f, name)(no)
            name += "(NULL instance)"
        elif op == "getstate":
            s = c_void_p()
            name = "fmi3GetFMUState"
            if rng.random() < 0.05:
                status = f.fmi3GetFMUState(inst, None)
            else:
                if states and rng.random() < 0.3:
                    s = c_void_p(rng.choice(states))   # FMI 3: an existing state is overwritten
                status = f.fmi3GetFMUState(inst, byref(s))
                if status == 0 and s.value not in states:
                    states.append(s.value)
        elif op == "setstate":
            name = "fmi3SetFMUState"
            if not states or rng.random() < 0.05:
                status = f.fmi3SetFMUState(inst, None)
            else:
                status = f.fmi3SetFMUState(inst, rng.choice(states))
                lines.append("restored")   # the host's clock is unknown now: re-read below
                t = None
        elif op == "freestate":
            name = "fmi3FreeFMUState"
            if rng.random() < 0.05:
                status = f.fmi3FreeFMUState(inst, None)
            else:
                s = c_void_p(states.pop(rng.randrange(len(states))) if states and rng.random() < 0.9 else None)
                status = f.fmi3FreeFMUState(inst, byref(s))
                lines.append(f"left {'NULL' if s.value is None else 'set'}")
        elif op == "serialize":
            name = "fmi3SerializeFMUState"
            size = c_size_t()
            s = rng.choice(states) if states and rng.random() < 0.95 else None
            status = f.fmi3SerializedFMUStateSize(inst, s, byref(size) if rng.random() < 0.97 else None)
            lines.append(f"size: status {status}")
            if status == 0:
                n = size.value if rng.random() < 0.9 else max(size.value - 1, 0)
                buffer_ = ctypes.create_string_buffer(max(n, 1))
                status = f.fmi3SerializeFMUState(inst, s, buffer_, n)
                if status == 0:
                    blobs.append(buffer_.raw[:n])
                    lines.append(f"{n} bytes")
        else:
            name = "fmi3DeserializeFMUState"
            data = bytearray(rng.choice(blobs)) if blobs else bytearray(b"ESO")
            if data and rng.random() < 0.5:
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            if rng.random() < 0.1:
                data = data[:rng.randrange(len(data) + 1)]
            buffer_ = ctypes.create_string_buffer(bytes(data), max(len(data), 1))
            s = c_void_p()
            status = f.fmi3DeserializeFMUState(inst, buffer_ if rng.random() < 0.97 else None, len(data),
                                               byref(s) if rng.random() < 0.97 else None)
            if status == 0 and s.value:
                states.append(s.value)
        if t is None:   # after a restore: where the FMU's clock is, from a zero step's lastSuccessfulTime
            t = _clock(f, inst, time_vr)
            lines.append(f"clock {t!r}")
        out.append([name, status, list(lines)])
        if status is not None and status >= 3:
            phase = "error"
        elif status == 0:
            phase = {"fmi3EnterInitializationMode": "initialization", "fmi3ExitInitializationMode": "step",
                     "fmi3Reset": "instantiated", "fmi3Terminate": "terminated",
                     "fmi3SetFMUState": "unknown"}.get(name, phase)
    f.fmi3FreeInstance(inst)
    print(json.dumps(out))


def _trace(*what):
    """With ESOSERVO_PROBE_TRACE set, each call's arguments to stderr before it is made (which one crashed)."""
    import os
    if os.environ.get("ESOSERVO_PROBE_TRACE"):
        print(*what, file=sys.stderr, flush=True)


def _clock(f, inst, time_vr) -> float:
    """The FMU's time after a restore: its independent variable `time`."""
    value = c_double()
    refs = (c_uint32 * 1)(time_vr)
    return value.value if f.fmi3GetFloat64(inst, refs, 1, byref(value), 1) == 0 else 0.0


def _variables(folder) -> tuple[int, int, dict]:
    """(number of variables, value reference of `time`, {type: value references}) from the
    FMU's modelDescription.xml."""
    from xml.etree import ElementTree
    variables = ElementTree.parse(Path(folder) / "modelDescription.xml").getroot().find("ModelVariables")
    time_vr = next(int(v.get("valueReference")) for v in variables if v.get("name") == "time")
    by_type: dict = {}
    for v in variables:
        by_type.setdefault(v.tag, []).append(int(v.get("valueReference")))
    return len(variables), time_vr, by_type


def _split(spec: str) -> list:
    """'vrnp' -> ['vr', 'n', 'p']."""
    out, k = [], 0
    while k < len(spec):
        if spec.startswith("vr", k):
            out.append("vr")
            k += 2
        else:
            out.append(spec[k])
            k += 1
    return out


if __name__ == "__main__":
    main(*sys.argv[1:])
