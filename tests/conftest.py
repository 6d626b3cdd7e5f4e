"""Shared fixtures: our three FMUs built once per session, the vendor FMUs folder,
and a thin helper over fmpy's low-level FMU2Slave that captures the FMU's log.

Fixtures
    fmus            {"DCMotor": Path, "ESOController": Path, "Trajectory": Path}, built
                    once per session (python_fmu) as `esoservo build` ships them: with the
                    C layer (the one C FMI layer, fmi_layer/c, over python_backend.c) in front
    scenario_dir    a session tmp copy of scenarios/ beside a fmus/ folder holding the
                    FMI 2 and FMI 3 builds, so tests never build into the repository
    fmu_factory     open_fmu(path, name=..., start={...}) -> Instance (see below);
                    every instance still alive at the end of the test is freed
    vendor_fmus     Path of the vendor FMUs folder; skips the test when there is none
    fmus3           {"DCMotor": Path, ...}: the FMI 3 builds as `esoservo build` ships them,
                    with the C wrapper (the same layer, FMI 3) when gcc exists
Helpers (importable as `from conftest import ...`)
    vendor_fmus_dir()  the folder or None;  VENDOR_ENV  the environment variable
    native_fmu(model, version, dest)   the native build, copied into dest (built once per
                       session and sources digest); all_native_fmus(dest, versions) every one
    python_fmu(model, version, dest)   the same for the Python builds as shipped (the C layer
                       in front); python_fmus(dest, version) every model, as build_all writes them
    Instance           one FMU instance with set/get by name and captured messages
    Instance3          the same over fmpy's FMU3Slave (FMI 3.0)
"""
from __future__ import annotations

import atexit
import itertools
import os
import shutil
import tempfile
import weakref
from ctypes import byref
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy import calloc, free

from esoservo.base import paths
from esoservo import registry

REPO = Path(__file__).resolve().parent.parent
MODELS = tuple(registry.MODELS)   # our FMUs (esoservo.registry)
VENDOR_ENV = "ESOSERVO_VENDOR_FMUS"

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
FMI2_OK, FMI2_WARNING, FMI2_DISCARD, FMI2_ERROR = 0, 1, 2, 3


# ---- vendor FMUs -----------------------------------------------------------------------
def vendor_fmus_dir() -> Path | None:
    """The third-party FMUs folder: $ESOSERVO_VENDOR_FMUS, else <repo>/../shared/vendor-fmus."""
    env = os.environ.get(VENDOR_ENV)
    if env:
        return Path(env) if Path(env).is_dir() else None
    default = REPO.parent / "shared" / "vendor-fmus"
    return default if default.is_dir() else None


@pytest.fixture(scope="session")
def vendor_fmus() -> Path:
    folder = vendor_fmus_dir()
    if folder is None:
        env = os.environ.get(VENDOR_ENV)
        where = (f"{VENDOR_ENV}={env} is not a folder" if env else
                 f"neither {VENDOR_ENV} is set nor {REPO.parent / 'shared' / 'vendor-fmus'} exists")
        pytest.skip(f"vendor FMUs not available: {where}")
    return folder


# ---- native builds, once per session -------------------------------------------------------
# Most tests need a native FMU, not a build: each module building its own six cost minutes of
# the default set. The cache is keyed by the C sources the builder would compile (a test that
# changes them gets a fresh build); the tests of the builder itself (reproducible, LTO,
# platforms, concurrent builds) call esoservo.build.native directly.
_NATIVE_BUILDS: dict = {}
_CACHE: list = []   # the one folder of the session's builds (made on first use)


def _cache_dir() -> Path:
    if not _CACHE:
        _CACHE.append(Path(tempfile.mkdtemp(prefix="esoservo-build-cache-")))
        atexit.register(shutil.rmtree, _CACHE[0], True)
    return _CACHE[0]


def native_fmu(model: str, version: int, dest_dir) -> Path:
    """The native FMU of `model` for FMI `version` (this machine's binary), copied into
    dest_dir under the builder's file name."""
    import hashlib
    from esoservo.build import native
    files = native.native_sources(model, version)
    digest = hashlib.sha256(repr(sorted(files.items())).encode()).hexdigest()
    key = (model, version, digest)
    if key not in _NATIVE_BUILDS:
        _NATIVE_BUILDS[key] = native.build_native_fmu(model, version, _cache_dir() / digest[:16])
    built = _NATIVE_BUILDS[key]
    dest = Path(dest_dir)
    dest.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copy2(built, dest / built.name))


def all_native_fmus(dest_dir, versions=(2, 3)) -> list[Path]:
    """native_fmu of every model and version, as build_all_native writes them."""
    return [native_fmu(m, v, dest_dir) for v in versions for m, spec in registry.MODELS.items()
            if v in spec.fmi_versions]


# ---- Python builds, once per session -------------------------------------------------------
# The same for the Python builds (pythonfmu, the C layer in front: 2 s each): two dozen modules
# each building their own three cost two minutes of the default set. Keyed by
# esoservo.build.stamp's sources digest (everything a build is made from); each use gets its own
# copy, put in place as a build puts it (atomically), so a test that changes its file changes no
# other test's. The tests of the builder itself (defaults, concurrent builds, stamps, no
# compiler) call esoservo.build.python directly.
_PYTHON_BUILDS: dict = {}


def python_fmu(model: str, version: int, dest_dir) -> Path:
    """The Python build of `model` for FMI `version` as `esoservo build` ships it, copied into
    dest_dir under the builder's file name (what build_fmu / build_fmu3 return)."""
    from esoservo.build import stamp
    from esoservo.build.python import build_python_fmu, install_fmu, python_fmu_path
    digest = stamp.sources_digest(model, version, "python")
    key = (model, version, digest)
    if key not in _PYTHON_BUILDS:
        _PYTHON_BUILDS[key] = build_python_fmu(model, version, _cache_dir() / f"python-{digest[:16]}")
    dest = python_fmu_path(model, version, dest_dir)
    dest.parent.mkdir(parents=True, exist_ok=True)
    return install_fmu(_PYTHON_BUILDS[key], dest)


def python_fmus(dest_dir, version: int = 2) -> list[Path]:
    """python_fmu of every model made for FMI `version`, as build_all / build_all3 write them."""
    return [python_fmu(model, version, dest_dir) for model, spec in registry.MODELS.items()
            if version in spec.fmi_versions]


# ---- our FMUs ----------------------------------------------------------------------------
@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("fmus")
    return {model: python_fmu(model, 2, dest) for model in MODELS}


@pytest.fixture(scope="session")
def fmus3(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("fmus3")
    return {model: python_fmu(model, 3, dest) for model in MODELS}


def has_wrapper(fmu_path) -> bool:
    """Does this FMU carry the C wrapper (pythonfmu's library beside it as <id>_pythonfmu.so,
    pythonfmu3's as <id>_pythonfmu3.so)?"""
    import zipfile
    with zipfile.ZipFile(fmu_path) as zf:
        return any(n.endswith(("_pythonfmu.so", "_pythonfmu3.so")) for n in zf.namelist())


_counter = itertools.count()


# fmpy's logger proxy (addLoggerProxy) keeps ONE static target logger per loaded copy of its
# library: the closure of the callbacks registered last. A closure per instance made every
# line go to the instance made last, and, once that one was freed and collected, the next line
# through the proxy called a freed closure (SIGSEGV in a later doStep that logs: issue 27,
# tests/test_failure_then_more.py). So one closure for the process, routing by
# componentEnvironment, over a private copy of the proxy (esoservo.cosim.fmpy_adapter).
_routes: dict = {}            # componentEnvironment number -> weakref to its callbacks (.owner)
_envs = itertools.count(1)


def _route_message(env, instance_name, status, category, message):
    ref = _routes.get(env)
    callbacks = ref() if ref is not None else None
    if callbacks is not None:
        callbacks.owner._record(status, category, message)


_ROUTER = fmi2CallbackLoggerTYPE(_route_message)
_MEMORY = (fmi2CallbackAllocateMemoryTYPE(calloc), fmi2CallbackFreeMemoryTYPE(free))


class Instance:
    """One Co-Simulation instance through fmpy's FMU2Slave, with every log message kept.

    `messages` is a list of (status name, category, text). FMI calls that return a
    non-OK status raise fmpy's FMICallException (its .status is the FMI status)."""

    def __init__(self, path, name=None, unzipdir=None, model_description=None):
        self.path = Path(path)
        self.md = model_description or read_model_description(str(path))
        self.unzipdir = unzipdir or extract(str(path))
        self._own_unzipdir = unzipdir is None
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        self.name = name or f"{self.md.modelName}_{next(_counter)}"
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=self.name)
        self.callbacks = self._callbacks()
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
        self.alive = True
        self.time = 0.0

    def _record(self, status, category, message):
        self.messages.append((STATUS[status] if 0 <= status < len(STATUS) else str(status),
                              (category or b"").decode("utf-8", "replace"),
                              (message or b"").decode("utf-8", "replace")))

    def _callbacks(self):
        """This instance's fmi2CallbackFunctions: the one routing logger of the process (see
        _route_message), componentEnvironment = this instance's number."""
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _ROUTER
        callbacks.allocateMemory = _MEMORY[0]
        callbacks.freeMemory = _MEMORY[1]
        self._env = next(_envs)
        callbacks.owner = self   # the lines go to this instance while its callbacks live
        _routes[self._env] = weakref.ref(callbacks)
        callbacks.componentEnvironment = self._env
        try:   # fmpy's proxy formats the variadic message in C (a private copy of it)
            from esoservo.cosim.fmpy_adapter import logger_proxy
            logger_proxy()(byref(callbacks))
        except Exception:   # without the proxy the message is the unformatted string
            pass
        return callbacks

    # ---- values by name ------------------------------------------------------------------
    def set(self, **values):
        for name, value in values.items():
            var = self.vars[name]
            vr = [var.valueReference]
            if var.type == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif var.type in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [int(value)])
            elif var.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def get(self, *names):
        out = []
        for name in names:
            var = self.vars[name]
            vr = [var.valueReference]
            if var.type == "Real":
                out.append(self.fmu.getReal(vr)[0])
            elif var.type in ("Integer", "Enumeration"):
                out.append(self.fmu.getInteger(vr)[0])
            elif var.type == "Boolean":
                out.append(self.fmu.getBoolean(vr)[0])
            else:
                out.append(self.fmu.getString(vr)[0])
        return out[0] if len(names) == 1 else out

    def outputs(self):
        return [v.name for v in self.md.modelVariables if v.causality == "output"]

    # ---- life cycle -----------------------------------------------------------------------
    def initialize(self, start_time=0.0, **values):
        self.fmu.setupExperiment(startTime=start_time)
        self.set(**values)             # parameters before initialization mode (fixed)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.time = start_time
        return self

    def step(self, h, t=None):
        """doStep(t, h), t defaulting to where the last step ended; returns the FMI
        status (0 OK, 2 Discard, ...) instead of raising."""
        t = self.time if t is None else t
        try:
            self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except FMICallException as exc:
            return exc.status
        self.time = t + h
        return FMI2_OK

    def errors(self):
        return [text for status, _, text in self.messages if status in ("Error", "Fatal", "Discard")]

    def free(self):
        if not self.alive:
            return
        self.alive = False
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()
        if self._own_unzipdir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)


class Instance3(Instance):
    """One FMI 3.0 Co-Simulation instance through fmpy's FMU3Slave, with the interface of
    Instance: messages (status name, category, text), set/get by name, initialize, step;
    what does not depend on the FMI version (outputs, step, errors, free) is Instance's."""

    def __init__(self, path, name=None, unzipdir=None, model_description=None):
        from fmpy.fmi3 import FMU3Slave
        self.path = Path(path)
        self.md = model_description or read_model_description(str(path))
        self.unzipdir = unzipdir or extract(str(path))
        self._own_unzipdir = unzipdir is None
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        self.name = name or f"{self.md.modelName}_{next(_counter)}"
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=str(self.unzipdir),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=self.name)

        def log(env, status, category, message):
            self._record(status, category, message)
        self.fmu.instantiate(loggingOn=True, logMessage=log)
        self.alive = True
        self.time = 0.0

    def set(self, **values):
        for name, value in values.items():
            var = self.vars[name]
            vr = [var.valueReference]
            if var.type == "Float64":
                self.fmu.setFloat64(vr, [float(value)])
            elif var.type == "Int32":
                self.fmu.setInt32(vr, [int(value)])
            elif var.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def get(self, *names):
        out = []
        for name in names:
            var = self.vars[name]
            get = {"Float64": self.fmu.getFloat64, "Int32": self.fmu.getInt32,
                   "Boolean": self.fmu.getBoolean}.get(var.type, self.fmu.getString)
            out.append(get([var.valueReference])[0])
        return out[0] if len(names) == 1 else out

    def initialize(self, start_time=0.0, **values):
        self.set(**values)             # parameters before initialization mode (fixed)
        self.fmu.enterInitializationMode(startTime=start_time)
        self.fmu.exitInitializationMode()
        self.time = start_time
        return self


@pytest.fixture
def fmu_factory():
    """open_fmu(path, name=None, unzipdir=None) -> Instance; frees what is left at teardown."""
    opened: list[Instance] = []

    def open_fmu(path, name=None, unzipdir=None):
        instance = Instance(path, name=name, unzipdir=unzipdir)
        opened.append(instance)
        return instance

    yield open_fmu
    for instance in reversed(opened):
        instance.free()


# A copy of the project's scenarios beside a temporary fmus/ folder, made when the tests
# start and removed at their end: tests build and run there, never in the repository.
PROJECT = Path(tempfile.mkdtemp(prefix="esoservo-tests-"))
SCENARIOS, FMUS = PROJECT / "scenarios", PROJECT / "fmus"
STUDIES = SCENARIOS / paths.STUDIES.relative_to(paths.SCENARIOS)
shutil.copytree(paths.SCENARIOS, SCENARIOS, ignore=shutil.ignore_patterns("__pycache__"))
FMUS.mkdir()
atexit.register(shutil.rmtree, PROJECT, True)


@pytest.fixture(scope="session")
def scenario_dir(fmus) -> Path:
    """SCENARIOS, with the FMI 2 builds of `fmus` and FMI 3 builds in FMUS beside it."""
    for path in fmus.values():
        shutil.copy2(path, FMUS / path.name)
    python_fmus(FMUS, 3)
    return SCENARIOS
