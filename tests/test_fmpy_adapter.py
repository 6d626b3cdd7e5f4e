"""The fmpy internals esoservo.cosim.fmpy_adapter relies on are there, with the shape it expects.

When an fmpy version changes one of them, this test names it (rather than a run failing
somewhere inside esoservo.cosim.fmu). The argument counts are the FMI standards' signatures.
"""
from __future__ import annotations

import ctypes
import os
import re
import tomllib
from pathlib import Path

import fmpy
import pytest
from fmpy.model_description import read_model_description

from esoservo.cosim import fmpy_adapter

REPO = Path(__file__).resolve().parent.parent

# the FMI functions esoservo.cosim.fmu calls, with their number of arguments in the standard
FMI2 = {"fmi2Instantiate": 7, "fmi2SetDebugLogging": 4, "fmi2SetupExperiment": 6,
        "fmi2EnterInitializationMode": 1, "fmi2ExitInitializationMode": 1, "fmi2DoStep": 4,
        "fmi2Terminate": 1, "fmi2Reset": 1, "fmi2FreeInstance": 1, "fmi2GetReal": 4,
        "fmi2SetReal": 4, "fmi2GetInteger": 4, "fmi2SetInteger": 4, "fmi2GetBoolean": 4,
        "fmi2SetBoolean": 4, "fmi2GetString": 4, "fmi2SetString": 4, "fmi2GetFMUstate": 2,
        "fmi2SetFMUstate": 2, "fmi2FreeFMUstate": 2}
FMI3 = {"fmi3InstantiateCoSimulation": 12, "fmi3SetDebugLogging": 4,
        "fmi3EnterInitializationMode": 6, "fmi3ExitInitializationMode": 1, "fmi3DoStep": 8,
        "fmi3Terminate": 1, "fmi3Reset": 1, "fmi3FreeInstance": 1, "fmi3GetFloat64": 5,
        "fmi3SetFloat64": 5, "fmi3GetInt32": 5, "fmi3SetInt32": 5, "fmi3GetBoolean": 5,
        "fmi3SetBoolean": 5, "fmi3GetFMUState": 2, "fmi3SetFMUState": 2, "fmi3FreeFMUState": 2}


def _version(text):
    return tuple(int(x) for x in re.findall(r"\d+", text)[:3])


def test_the_installed_fmpy_is_in_the_range_pyproject_allows():
    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    (spec,) = [d for d in deps if d.startswith("fmpy")]
    assert spec == "fmpy>=0.3.20,<0.4"
    assert (0, 3, 20) <= _version(fmpy.__version__) < (0, 4)
    assert _version(fmpy_adapter.TESTED) == (0, 3, 32)


@pytest.fixture(scope="module", params=[2, 3])
def slave(request, fmus, scenario_dir, tmp_path_factory):
    """fmpy's slave object for our DCMotor FMU (FMI 2, FMI 3), its library loaded."""
    path = fmus["DCMotor"] if request.param == 2 else scenario_dir.parent / "fmus" / "DCMotor_fmi3.fmu"
    md = read_model_description(os.fspath(path))
    folder = tmp_path_factory.mktemp(f"adapter{request.param}")
    fmpy.extract(os.fspath(path), unzipdir=os.fspath(folder))
    return request.param, fmpy_adapter.load_library(md, os.fspath(folder))


def test_the_slave_has_its_fmi_functions_typed_by_fmpy(slave):
    version, s = slave
    expected = FMI2 if version == 2 else FMI3
    functions = fmpy_adapter.functions(s)
    assert isinstance(functions, dict)
    for name, n_args in expected.items():
        assert name in functions, f"fmpy's slave._functions has no {name}"
        f = functions[name]
        assert callable(f) and isinstance(f, ctypes._CFuncPtr), name
        assert len(f.argtypes) == n_args, f"{name}: fmpy types {len(f.argtypes)} arguments"


def test_untyped_functions_come_fresh_from_the_library(slave):
    version, s = slave
    assert isinstance(s.dll, ctypes.CDLL), "fmpy's slave.dll is no ctypes CDLL"
    name = f"fmi{version}DoStep"
    f = fmpy_adapter.untyped_function(s, name)
    assert f is not fmpy_adapter.functions(s)[name] and f.argtypes is None
    assert f.restype is ctypes.c_int
    assert ctypes.cast(f, ctypes.c_void_p).value == ctypes.cast(
        fmpy_adapter.functions(s)[name], ctypes.c_void_p).value   # the same C function


def test_the_slave_takes_the_instance_pointer(slave):
    _, s = slave
    assert hasattr(s, "component"), "fmpy's slave has no `component` attribute"
    before = s.component
    fmpy_adapter.set_instance(s, 1234)
    assert s.component == 1234
    s.component = before


def test_fmpys_logging_library_can_be_copied_and_has_the_proxy():
    from fmpy.logging import logging as shared
    assert isinstance(shared, ctypes.CDLL)
    assert os.path.isfile(shared._name), "fmpy.logging.logging._name is not its library's file"
    assert hasattr(shared, "addLoggerProxy")
    proxy = fmpy_adapter.logger_proxy()
    assert proxy.argtypes == [ctypes.c_void_p] and proxy.restype is None
    assert proxy is fmpy_adapter.logger_proxy()            # loaded once per process


def test_the_documented_fmpy_names_cosim_uses_are_there():
    from fmpy import fmi2, fmi3
    for module, names in ((fmpy, ("extract", "calloc", "free")),
                          (fmi2, ("FMU2Slave", "fmi2CallbackFunctions", "fmi2CallbackLoggerTYPE",
                                  "fmi2CallbackAllocateMemoryTYPE", "fmi2CallbackFreeMemoryTYPE")),
                          (fmi3, ("FMU3Slave", "fmi3InstanceEnvironment", "fmi3ValueReference",
                                  "fmi3LogMessageCallback", "fmi3IntermediateUpdateCallback"))):
        missing = [n for n in names if not hasattr(module, n)]
        assert not missing, f"{module.__name__} has no {missing}"
    fields = {name for name, _ in fmi2.fmi2CallbackFunctions._fields_}
    assert {"logger", "allocateMemory", "freeMemory", "componentEnvironment"} <= fields
