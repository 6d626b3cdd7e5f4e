"""A bare host for one FMU binary, driven by ctypes as an importing tool drives it: the
instance name and every other argument are whatever the test passes (NULL included).
Run as a script in its own process (a crash is the test's finding, not pytest's):

    python host_probe.py <unzipped FMU dir> <fmi version> <model identifier> <token> <case>...

prints one JSON list: per case {"instance": bool, "lines": [[name, status, category, text]]}
where name is the instance name the logger was given (FMI 2; None for FMI 3), lines hold
every logged line (formatted as fmpy's logger proxy formats it), bytes shown as
UTF-8 with backslash escapes."""
from __future__ import annotations

import ctypes
import json
import sys
from ctypes import CFUNCTYPE, POINTER, c_bool, c_char_p, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

NAMES = {
    "null": None,
    "empty": b"",
    "blank": b" \t",
    "percent": b"%s%n%x.%p%%",
    "not_utf8": b"ab\xff\xfe",
    "overlong": b"\xc0\xaf",
    "huge": b"n" * (1 << 20),
    "plain": b"controller",
}


def text(raw) -> str | None:
    return None if raw is None else raw.decode("utf-8", "backslashreplace")


def probe(folder: Path, version: int, identifier: str, token: str, cases) -> list:
    platform = "linux64" if version == 2 else "x86_64-linux"
    lib = ctypes.CDLL(str(folder / "binaries" / platform / f"{identifier}.so"))
    lines: list = []
    results = []
    resources = (folder / "resources").as_uri().encode()
    if version == 2:
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.logging import addLoggerProxy

        def logger(env, name, status, category, message):
            lines.append([text(name), status, text(category), text(message)])
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        addLoggerProxy(ctypes.byref(callbacks))   # formats "%s", message as fmpy does
        lib.fmi2Instantiate.restype = c_void_p
        lib.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]
        lib.fmi2ExitInitializationMode.argtypes = [c_void_p]
        lib.fmi2FreeInstance.argtypes = [c_void_p]
        for case in cases:
            del lines[:]
            inst = lib.fmi2Instantiate(NAMES[case], 1, token.encode(), resources,
                                       ctypes.addressof(callbacks), 0, 1)
            if inst:   # a refused call: a line that carries the instance name
                lib.fmi2ExitInitializationMode(inst)
                lib.fmi2FreeInstance(inst)
            results.append({"instance": bool(inst), "lines": [list(line) for line in lines]})
    else:
        LOG = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)

        def log(env, status, category, message):
            lines.append([None, status, text(category), text(message)])
        log_c = LOG(log)
        lib.fmi3InstantiateCoSimulation.restype = c_void_p
        lib.fmi3InstantiateCoSimulation.argtypes = [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_bool,
                                                    c_bool, POINTER(c_uint), c_size_t, c_void_p, LOG,
                                                    c_void_p]
        lib.fmi3ExitInitializationMode.argtypes = [c_void_p]
        lib.fmi3FreeInstance.argtypes = [c_void_p]
        for case in cases:
            del lines[:]
            inst = lib.fmi3InstantiateCoSimulation(NAMES[case], token.encode(),
                                                   str(folder / "resources").encode(), False, True,
                                                   False, False, None, 0, None, log_c, None)
            if inst:
                lib.fmi3ExitInitializationMode(inst)
                lib.fmi3FreeInstance(inst)
            results.append({"instance": bool(inst), "lines": [list(line) for line in lines]})
    return results


if __name__ == "__main__":
    folder, version, identifier, token, *cases = sys.argv[1:]
    print(json.dumps(probe(Path(folder), int(version), identifier, token, cases)))
