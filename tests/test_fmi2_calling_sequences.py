"""Our three FMI 2 FMUs, as shipped (pythonfmu + the C state-machine wrapper), driven through
fmpy's FMU2Slave along the calling sequences of FMI 2.0 (section 4.2.4).

Allowed sequences succeed with the right results. Forbidden ones return fmi2Error, log one
line that names the function or the variable and the rule (the text of esoservo.fmi_layer.rules),
and change nothing: the values read back are the old ones, and the model goes on computing
exactly what it computes without the refused call. The forbidden calls are derived from
rules.FMI2_CS: every function in every reachable state where it is not allowed.
"""
from __future__ import annotations

import ctypes
import math
import shutil
import zipfile
from ctypes import byref, c_double, c_int, c_uint, c_void_p

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2FMUstate

from conftest import MODELS
from conftest import FMI2_DISCARD, FMI2_ERROR, FMI2_OK, Instance, has_wrapper
from esoservo.fmi_layer import rules
from esoservo.fmi_layer.rules import ERROR, INITIALIZATION, INSTANTIATED, STEP, TERMINATED
from esoservo.base import paths

TS = 2e-4              # s, the controller's default sample time and our step
REACHABLE = (INSTANTIATED, INITIALIZATION, STEP, TERMINATED, ERROR)


@pytest.fixture(scope="module")
def shipped(fmus):
    if not all(has_wrapper(p) for p in fmus.values()):
        pytest.skip("no gcc: the FMUs were built without the C wrapper")
    return fmus


@pytest.fixture(scope="module")
def unzipped(shipped, tmp_path_factory):
    """One extraction per FMU, shared by the instances of this module."""
    out = {}
    for model, path in shipped.items():
        d = tmp_path_factory.mktemp(model)
        zipfile.ZipFile(path).extractall(d)
        out[model] = d
    return out


@pytest.fixture
def open_fmu(shipped, unzipped):
    opened = []

    def make(model="ESOController", name=None, **kwargs):
        inst = Instance(shipped[model], name=name, unzipdir=unzipped[model], **kwargs)
        opened.append(inst)
        return inst

    yield make
    for inst in reversed(opened):
        inst.free()


def status(call, *args):
    """The FMI status of `call` (an FMU2Slave method) without raising."""
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return FMI2_OK


def vr(inst, name):
    return inst.vars[name].valueReference


def new_lines(inst, since):
    return [text for _, _, text in inst.messages[since:]]


# ---- the controller's reference run --------------------------------------------------------
X1D = 1.0            # rad, a reference step
N_STEPS = 5


def reference_u(open_fmu):
    """u after each of N_STEPS steps of TS, with x1d = X1D set before initialization."""
    inst = open_fmu()
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(x1d=X1D)
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    u = []
    for _ in range(N_STEPS):
        assert inst.step(TS) == FMI2_OK
        u.append(inst.get("u"))
    assert len(set(u)) > 1, "the reference run must move, or 'unchanged' proves nothing"
    inst.free()
    return u


# how to bring an instance into each state, and how to finish the run from there
def drive(inst, state):
    if state == INSTANTIATED:
        return
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(x1d=X1D)
    inst.fmu.enterInitializationMode()
    if state == INITIALIZATION:
        return
    inst.fmu.exitInitializationMode()
    assert inst.step(TS) == FMI2_OK and inst.step(TS) == FMI2_OK
    if state == STEP:
        return
    if state == TERMINATED:
        inst.fmu.terminate()
        return
    assert inst.step(math.nan) == FMI2_ERROR      # ERROR: an illegal doStep argument
    del inst.messages[:]


def finish(inst, state):
    """u after each remaining step of the reference run, from `state`."""
    if state == INSTANTIATED:
        drive(inst, INITIALIZATION)
    if state in (INSTANTIATED, INITIALIZATION):
        inst.fmu.exitInitializationMode()
    done = 0 if state in (INSTANTIATED, INITIALIZATION) else 2
    u = []
    for _ in range(N_STEPS - done):
        assert inst.step(TS) == FMI2_OK, inst.errors()
        u.append(inst.get("u"))
    return u


READABLE = ("u", "xhat1", "xhat2", "xhat3", "z1", "x1d", "Ts", "kp")


def snapshot(inst, state):
    if state == INSTANTIATED:   # FMI 2.0 allows no getter before initialization mode
        return None
    return inst.get(*READABLE), inst.get("law"), inst.get("saturate")


# each FMI 2 CS function, called with valid arguments on the controller
def calls(inst):
    f, c = inst.fmu, inst.fmu.component
    real = (c_uint * 1)(vr(inst, "x1d"))
    integer = (c_uint * 1)(vr(inst, "law"))
    boolean = (c_uint * 1)(vr(inst, "saturate"))
    out_r, out_i = (c_double * 1)(), (c_int * 1)()
    in_r, in_i = (c_double * 1)(X1D), (c_int * 1)(2)
    no_vr = (c_uint * 1)()
    strings = (ctypes.c_char_p * 1)()
    state = fmi2FMUstate()
    size = ctypes.c_size_t()
    kind = c_int(0)
    return {
        "fmi2SetDebugLogging": lambda: f.fmi2SetDebugLogging(c, 1, 0, None),
        "fmi2SetupExperiment": lambda: f.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
        "fmi2EnterInitializationMode": lambda: f.fmi2EnterInitializationMode(c),
        "fmi2ExitInitializationMode": lambda: f.fmi2ExitInitializationMode(c),
        "fmi2Terminate": lambda: f.fmi2Terminate(c),
        "fmi2Reset": lambda: f.fmi2Reset(c),
        "fmi2GetReal": lambda: f.fmi2GetReal(c, real, 1, out_r),
        "fmi2GetInteger": lambda: f.fmi2GetInteger(c, integer, 1, out_i),
        "fmi2GetBoolean": lambda: f.fmi2GetBoolean(c, boolean, 1, out_i),
        "fmi2GetString": lambda: f.fmi2GetString(c, no_vr, 0, strings),
        "fmi2SetReal": lambda: f.fmi2SetReal(c, real, 1, in_r),
        "fmi2SetInteger": lambda: f.fmi2SetInteger(c, integer, 1, in_i),
        "fmi2SetBoolean": lambda: f.fmi2SetBoolean(c, boolean, 1, (c_int * 1)(0)),
        "fmi2SetString": lambda: f.fmi2SetString(c, no_vr, 0, strings),
        "fmi2GetFMUstate": lambda: f.fmi2GetFMUstate(c, byref(state)),
        "fmi2SetFMUstate": lambda: f.fmi2SetFMUstate(c, state),
        "fmi2FreeFMUstate": lambda: f.fmi2FreeFMUstate(c, byref(state)),
        "fmi2SerializedFMUstateSize": lambda: f.fmi2SerializedFMUstateSize(c, state, byref(size)),
        "fmi2SerializeFMUstate": lambda: f.fmi2SerializeFMUstate(c, state, None, 0),
        "fmi2DeSerializeFMUstate": lambda: f.fmi2DeSerializeFMUstate(c, None, 0, byref(state)),
        "fmi2GetDirectionalDerivative": lambda: f.fmi2GetDirectionalDerivative(
            c, no_vr, 0, no_vr, 0, out_r, out_r),
        "fmi2SetRealInputDerivatives": lambda: f.fmi2SetRealInputDerivatives(c, no_vr, 0, in_i, in_r),
        "fmi2GetRealOutputDerivatives": lambda: f.fmi2GetRealOutputDerivatives(c, no_vr, 0, in_i, out_r),
        "fmi2DoStep": lambda: f.fmi2DoStep(c, inst.time, TS, 1),
        "fmi2CancelStep": lambda: f.fmi2CancelStep(c),
        "fmi2GetStatus": lambda: f.fmi2GetStatus(c, kind, byref(c_int())),
        "fmi2GetRealStatus": lambda: f.fmi2GetRealStatus(c, kind, byref(c_double())),
        "fmi2GetIntegerStatus": lambda: f.fmi2GetIntegerStatus(c, kind, byref(c_int())),
        "fmi2GetBooleanStatus": lambda: f.fmi2GetBooleanStatus(c, kind, byref(c_int())),
        "fmi2GetStringStatus": lambda: f.fmi2GetStringStatus(c, kind, byref(ctypes.c_char_p())),
    }


FORBIDDEN = [(fn, state) for fn, allowed in rules.FMI2_CS.items() for state in REACHABLE
             if state not in allowed]


def test_every_function_is_exercised(open_fmu):
    assert set(calls(open_fmu())) | {"fmi2FreeInstance"} == set(rules.FMI2_CS)
    assert len(FORBIDDEN) > 40


@pytest.mark.parametrize("function, state", FORBIDDEN, ids=[f"{f}-{s}" for f, s in FORBIDDEN])
def test_forbidden_call_is_refused_and_changes_nothing(open_fmu, function, state):
    expected_u = reference_u(open_fmu)
    inst = open_fmu()
    drive(inst, state)
    before = snapshot(inst, state)
    since = len(inst.messages)
    assert status(calls(inst)[function]) == FMI2_ERROR
    assert new_lines(inst, since) == [rules.call_refusal(inst.name, function, state)]
    assert snapshot(inst, state) == before
    if state in (TERMINATED, ERROR):   # nothing more to compute: the refusal left the state
        assert status(inst.fmu.fmi2DoStep, inst.fmu.component, inst.time, TS, 1) == FMI2_ERROR
        assert new_lines(inst, since)[-1] == rules.call_refusal(inst.name, "fmi2DoStep", state)
    else:
        done = {INSTANTIATED: 0, INITIALIZATION: 0, STEP: 2}[state]
        assert finish(inst, state) == expected_u[done:]


# ---- allowed sequences -----------------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_the_whole_allowed_sequence(open_fmu, model):
    inst = open_fmu(model)
    f = inst.fmu
    params = [v for v in inst.md.modelVariables if v.causality == "parameter" and v.type == "Real"]
    inputs = [v for v in inst.md.modelVariables if v.causality == "input"]
    outputs = inst.outputs()
    f.setDebugLogging(True, [])
    f.setupExperiment(startTime=0.5)
    inst.set(**{p.name: float(p.start) for p in params})        # instantiated: parameters, inputs
    inst.set(**{i.name: 0.0 for i in inputs})
    f.enterInitializationMode()
    inst.set(**{p.name: float(p.start) for p in params})        # initialization: still allowed
    inst.get(*outputs)
    f.exitInitializationMode()
    inst.time = 0.5
    for _ in range(3):
        inst.set(**{i.name: 0.1 for i in inputs})              # step: inputs
        assert inst.step(TS) == FMI2_OK
    first = inst.get(*outputs)
    saved, t_saved = f.getFMUstate(), inst.time
    blob = f.serializeFMUstate(saved)
    for _ in range(3):
        assert inst.step(TS) == FMI2_OK
    later = inst.get(*outputs)
    f.setFMUstate(saved)                                        # roll back 3 steps ...
    assert inst.get(*outputs) == first
    inst.time = t_saved
    for _ in range(3):
        assert inst.step(TS) == FMI2_OK
    assert inst.get(*outputs) == later                          # ... and repeat them exactly
    restored = f.deSerializeFMUstate(blob)
    f.setFMUstate(restored)
    assert inst.get(*outputs) == first
    f.freeFMUstate(restored)
    f.freeFMUstate(saved)
    f.terminate()
    assert inst.get(*outputs) == first                          # terminated: getters allowed
    f.reset()                                                   # reset: as new
    inst.initialize()
    assert inst.step(TS) == FMI2_OK
    assert inst.errors() == []


def test_fmu_state_restores_where_the_last_step_ended(open_fmu):
    """doStep's currentCommunicationPoint is checked against the end of the last step, and a
    restored FMU state restores that too (a master that rolls back steps again from there)."""
    inst = open_fmu()
    inst.initialize()
    inst.step(TS)
    saved = inst.fmu.getFMUstate()
    inst.step(TS)
    inst.step(TS)
    inst.fmu.setFMUstate(saved)
    assert inst.step(TS, t=3 * TS) == FMI2_ERROR                 # where it was before the rollback
    assert "is not where the previous step ended" in inst.errors()[-1]
    inst.fmu.reset()
    inst.initialize()
    inst.step(TS)
    saved = inst.fmu.getFMUstate()
    inst.step(TS)
    inst.fmu.setFMUstate(saved)
    assert inst.step(TS, t=TS) == FMI2_OK
    inst.fmu.freeFMUstate(saved)


# ---- writes: may_set --------------------------------------------------------------------------
def test_fixed_parameter_after_initialization_is_refused_and_the_model_keeps_the_old(open_fmu):
    # PID, so that kp shows in u at once
    def run(set_after=None):
        inst = open_fmu()
        inst.initialize(law=0, x1d=X1D)
        since = len(inst.messages)
        if set_after:
            with pytest.raises(FMICallException) as refused:
                inst.set(**set_after)
            assert refused.value.status == FMI2_ERROR
        lines = new_lines(inst, since)
        u = []
        for _ in range(3):
            assert inst.step(TS) == FMI2_OK
            u.append(inst.get("u"))
        return inst, lines, u

    _, _, expected = run()
    for name, value in (("kp", 200.0), ("Ts", 4e-4), ("w0", 10.0)):
        inst, lines, u = run({name: value})
        var = next(v for v in inst.md.modelVariables if v.name == name)
        assert lines == [rules.set_refusal(inst.name, _table_var(name), STEP)]
        assert "a fixed parameter may be set only until initialization ends" in lines[0]
        assert inst.get(name) == float(var.start)                # reads back the old value
        assert u == expected                                     # and the model uses it


def _table_var(name):
    from esoservo.controller_fmu.interface import VARIABLES
    return next(v for v in VARIABLES if v.name == name)


@pytest.mark.parametrize("state", REACHABLE)
def test_outputs_are_never_set(open_fmu, state):
    inst = open_fmu()
    drive(inst, state)
    before = snapshot(inst, state)
    since = len(inst.messages)
    f, c = inst.fmu, inst.fmu.component
    assert status(f.fmi2SetReal, c, (c_uint * 1)(vr(inst, "u")), 1, (c_double * 1)(3.0)) == FMI2_ERROR
    expected = (rules.set_refusal(inst.name, _table_var("u"), state)
                if state in rules.FMI2_CS["fmi2SetReal"]
                else rules.call_refusal(inst.name, "fmi2SetReal", state))
    assert new_lines(inst, since) == [expected]
    assert snapshot(inst, state) == before


def test_a_call_with_one_refused_write_writes_nothing(open_fmu):
    inst = open_fmu()
    inst.initialize()
    f, c = inst.fmu, inst.fmu.component
    refs = (c_uint * 2)(vr(inst, "x1d"), vr(inst, "Ts"))
    assert status(f.fmi2SetReal, c, refs, 2, (c_double * 2)(0.7, 4e-4)) == FMI2_ERROR
    assert inst.get("x1d", "Ts") == [0.0, TS]                   # x1d, allowed, was not written either
    assert "cannot set Ts (parameter, fixed) in state step" in inst.errors()[-1]


def test_integer_and_boolean_parameters_after_initialization(open_fmu):
    inst = open_fmu()
    inst.initialize()
    with pytest.raises(FMICallException):
        inst.set(law=0)
    with pytest.raises(FMICallException):
        inst.set(saturate=True)
    assert inst.get("law") == 2 and not inst.get("saturate")
    assert [e.split(":", 1)[1].split(" in state")[0] for e in inst.errors()[-2:]] == [
        " cannot set law (parameter, fixed)", " cannot set saturate (parameter, fixed)"]


# ---- value references -------------------------------------------------------------------------
@pytest.mark.parametrize("call, ref", [("fmi2GetReal", 999), ("fmi2SetReal", 999),
                                        ("fmi2GetReal", "law"), ("fmi2GetInteger", "Ts"),
                                        ("fmi2SetBoolean", "kp"), ("fmi2GetBoolean", 10**6)])
def test_unknown_or_mistyped_value_reference(open_fmu, call, ref):
    inst = open_fmu()
    inst.initialize()
    number = ref if isinstance(ref, int) else vr(inst, ref)
    ctype = c_double if call.endswith("Real") else c_int
    values = (ctype * 1)()
    before = inst.get(*READABLE)
    assert status(getattr(inst.fmu, call), inst.fmu.component, (c_uint * 1)(number), 1, values) == FMI2_ERROR
    line = inst.errors()[-1]
    assert f"unknown value reference {number};" in line and call in line, line
    assert inst.get(*READABLE) == before
    assert inst.step(TS) == FMI2_OK                              # the refusal changed no state


# ---- instance life -----------------------------------------------------------------------------
def test_calls_after_free_and_a_second_free_are_harmless(open_fmu, capfd):
    inst = open_fmu()
    inst.initialize()
    f, c = inst.fmu, inst.fmu.component
    f.fmi2FreeInstance(c)
    inst.alive = False
    out = (c_double * 1)()
    assert status(f.fmi2GetReal, c, (c_uint * 1)(vr(inst, "u")), 1, out) == FMI2_ERROR
    assert status(f.fmi2DoStep, c, 0.0, TS, 1) == FMI2_ERROR
    f.fmi2FreeInstance(c)                                        # twice: ignored
    f.fmi2FreeInstance(c_void_p(12345))                         # never ours: ignored
    err = capfd.readouterr().err
    assert "fmi2GetReal" in err and "is not a live instance of this FMU" in err
    assert open_fmu().initialize().step(TS) == FMI2_OK          # the process goes on


def _raw_instantiate(path, unzipdir, guid=None, uri=None, name=b"raw", logging=1):
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="raw")
    messages = []
    helper = Instance.__new__(Instance)
    helper.messages = messages
    callbacks = Instance._callbacks(helper)
    uri = uri if uri is not None else (unzipdir / "resources").as_uri().encode()
    fmu.test_callbacks = callbacks          # the logger must live as long as the instance
    c = fmu._functions["fmi2Instantiate"](name, 1, (guid or md.guid).encode(), uri,
                                          byref(callbacks), 0, logging)
    return fmu, c, messages


def test_wrong_guid_is_refused(shipped, unzipped):
    for model in shipped:
        fmu, c, messages = _raw_instantiate(shipped[model], unzipped[model], guid="{not-this-one}")
        assert not c
        assert len(messages) == 1 and messages[0][0] == "Error"
        assert "GUID {not-this-one} is not this FMU's" in messages[0][2]
        fmu.freeLibrary()


def test_errors_reach_the_host_with_logging_off_and_debug_messages_do_not(shipped, unzipped):
    fmu, c, messages = _raw_instantiate(shipped["ESOController"], unzipped["ESOController"], logging=0)
    f = fmu._functions
    assert f["fmi2SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0) == FMI2_OK
    assert f["fmi2EnterInitializationMode"](c) == FMI2_OK
    assert f["fmi2ExitInitializationMode"](c) == FMI2_OK
    assert f["fmi2DoStep"](c, 0.0, 3e-4, 1) == FMI2_DISCARD      # the model's Discard
    assert f["fmi2DoStep"](c, 0.0, -1.0, 1) == FMI2_ERROR        # the wrapper's Error
    assert [s for s, _, _ in messages] == ["Discard", "Error"], messages
    f["fmi2FreeInstance"](c)
    fmu.freeLibrary()


# ---- doStep arguments ----------------------------------------------------------------------------
@pytest.mark.parametrize("t, h, word", [
    (math.nan, TS, "currentCommunicationPoint"), (math.inf, TS, "currentCommunicationPoint"),
    (0.0, math.nan, "communicationStepSize"), (0.0, -math.inf, "communicationStepSize"),
    (0.0, -TS, "communicationStepSize"), (0.0, 0.0, "communicationStepSize"),
    (5 * TS, TS, "is not where the previous step ended"),     # t jumps ahead
    (-TS, TS, "is not where the previous step ended"),        # t goes back
])
def test_illegal_do_step_arguments(open_fmu, t, h, word):
    inst = open_fmu()
    inst.initialize()
    before = inst.get(*READABLE)
    assert inst.step(h, t=t) == FMI2_ERROR
    assert word in inst.errors()[-1]
    assert inst.errors()[-1].endswith(" is illegal: " + rules.step_problem(t, h, 0.0))
    assert inst.get(*READABLE) == before
    assert inst.step(TS, t=0.0) == FMI2_ERROR                   # the instance is in state error
    assert inst.errors()[-1] == rules.call_refusal(inst.name, "fmi2DoStep", ERROR)


def test_do_step_accepts_the_rounding_of_an_accumulated_time(open_fmu):
    inst = open_fmu()
    inst.initialize()
    t = 0.0
    for _ in range(10):
        assert inst.step(TS, t=t) == FMI2_OK
        t += TS          # accumulated in floating point: not exactly k * TS
    assert inst.step(TS, t=10 * TS) == FMI2_OK


def test_bad_parameters_give_error_at_exit_initialization(open_fmu):
    inst = open_fmu()
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(Ts=-1.0, law=5)
    inst.fmu.enterInitializationMode()
    assert status(inst.fmu.exitInitializationMode) == FMI2_ERROR
    text = " ".join(inst.errors())
    assert "Ts" in text and "law" in text
    assert status(inst.fmu.fmi2DoStep, inst.fmu.component, 0.0, TS, 1) == FMI2_ERROR


# ---- paths and names ---------------------------------------------------------------------------
ODD_FOLDER = "tëst dir ü/with spaces"


@pytest.mark.parametrize("model", MODELS)
def test_runs_from_a_folder_with_spaces_and_non_ascii_letters(shipped, tmp_path, model):
    folder = tmp_path / ODD_FOLDER / model
    folder.mkdir(parents=True)
    zipfile.ZipFile(shipped[model]).extractall(folder)
    inst = Instance(shipped[model], unzipdir=folder)
    try:
        inst.initialize()
        assert inst.step(TS) == FMI2_OK
        assert inst.errors() == []
    finally:
        inst.free()


@pytest.mark.parametrize("form", ["file:///", "file://localhost/", "file:/", "plain", "encoded-all"])
def test_resource_location_forms(shipped, tmp_path, form):
    folder = tmp_path / ODD_FOLDER
    folder.mkdir(parents=True)
    zipfile.ZipFile(shipped["ESOController"]).extractall(folder)
    resources = str(folder / "resources")
    uri = {"file:///": (folder / "resources").as_uri(),
           "file://localhost/": "file://localhost" + (folder / "resources").as_uri()[7:],
           "file:/": "file:" + (folder / "resources").as_uri()[7:],
           "plain": resources,
           "encoded-all": "file:///" + "".join(f"%{b:02X}" for b in resources[1:].encode())}[form]
    fmu, c, messages = _raw_instantiate(shipped["ESOController"], folder, uri=uri.encode())
    assert c, messages
    f = fmu._functions
    assert f["fmi2SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0) == FMI2_OK
    assert f["fmi2EnterInitializationMode"](c) == FMI2_OK
    assert f["fmi2ExitInitializationMode"](c) == FMI2_OK
    assert f["fmi2DoStep"](c, 0.0, TS, 1) == FMI2_OK
    f["fmi2FreeInstance"](c)
    fmu.freeLibrary()


@pytest.mark.parametrize("damage, words", [
    ("no resources", "resources folder"),
    ("no slavemodule.txt", "slavemodule.txt"),
    ("no script", "the model script named by slavemodule.txt"),
    ("bad URI", "neither a file URI"),
    ("bad escape", "two hexadecimal digits"),
    ("other host", "names another host"),
])
def test_unusable_resource_location_is_refused_with_a_line(shipped, tmp_path, damage, words):
    folder = tmp_path / "x"
    zipfile.ZipFile(shipped["ESOController"]).extractall(folder)
    uri = (folder / "resources").as_uri()
    if damage == "no resources":
        shutil.rmtree(folder / "resources")
    elif damage == "no slavemodule.txt":
        (folder / "resources" / "slavemodule.txt").unlink()
    elif damage == "no script":
        module = (folder / "resources" / "slavemodule.txt").read_text().strip()
        (folder / "resources" / f"{module}.py").unlink()
    elif damage == "bad URI":
        uri = "http://example.org/resources"
    elif damage == "bad escape":
        uri += "%zz"
    elif damage == "other host":
        uri = "file://elsewhere" + uri[7:]
    fmu, c, messages = _raw_instantiate(shipped["ESOController"], folder, uri=uri.encode())
    assert not c
    assert len(messages) == 1 and messages[0][0] == "Error" and words in messages[0][2], messages
    fmu.freeLibrary()


ODD_NAMES = ["a'b", 'a"b', "ü-motor ω", "x" * 5000, "100%s%n%d", "back\\slash", "tab\there",
             "{curly}", "semi;colon"]


@pytest.mark.parametrize("name", ODD_NAMES, ids=range(len(ODD_NAMES)))
def test_odd_instance_names_work(open_fmu, name):
    inst = open_fmu(name=name)
    inst.initialize()
    assert inst.step(3e-4) == FMI2_DISCARD                     # a logged line carrying the name
    # (fmpy's logger proxy cuts messages at its buffer size: compare a prefix of long names)
    assert inst.errors() and inst.errors()[-1].startswith((name + ": ")[:500])
    assert inst.step(TS) == FMI2_OK


@pytest.mark.parametrize("name, words", [(b"", "non-empty"), (b"   ", "non-empty"),
                                         (b"caf\xe9", "not valid UTF-8")])
def test_unusable_instance_names_are_refused_with_a_line(shipped, unzipped, name, words):
    fmu, c, messages = _raw_instantiate(shipped["ESOController"], unzipped["ESOController"], name=name)
    assert not c
    assert len(messages) == 1 and words in messages[0][2], messages
    fmu.freeLibrary()


# ---- builds without gcc --------------------------------------------------------------------------
def test_a_build_without_gcc_is_refused_not_shipped_unwrapped(tmp_path, monkeypatch):
    """The C layer is the one applier of the rules: no compiler, no FMU (pythonfmu's library
    alone would refuse nothing)."""
    from esoservo.base.cc import CompilerError
    from esoservo.build.python_fmi2 import build_fmu
    monkeypatch.setenv("CC", "no-such-compiler-here")   # the one driver (base.cc) finds none
    with pytest.raises(CompilerError, match="no-such-compiler-here"):
        build_fmu("ESOController", tmp_path)
    assert not list(tmp_path.glob("**/*.fmu"))


def test_python_builds_ship_no_windows_library_without_the_layer(shipped):
    """pythonfmu's own win64 DLL has no C layer in front: the Python builds do not ship it
    (Windows hosts take the native builds)."""
    import zipfile
    for path in shipped.values():
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
        assert any(n.startswith("binaries/linux64/") for n in names), names
        assert not [n for n in names if n.startswith("binaries/win")], names


def test_a_scenario_runs_from_folders_with_spaces_and_non_ascii_letters(shipped, tmp_path):
    """The paper's scenario with our FMUs, the scenario, the output and TMPDIR (where the master
    extracts the FMUs) all under a folder with spaces and non-ASCII letters."""
    import os
    import subprocess
    import sys
    from conftest import REPO as ROOT
    odd = tmp_path / "Prüfung ω" / "a b"
    (odd / "fmus").mkdir(parents=True)
    (odd / "scenarios").mkdir()
    (odd / "tmp ü").mkdir()
    for model, path in shipped.items():
        shutil.copy(path, odd / "fmus" / f"{model}.fmu")
    scenario = odd / "scenarios" / "case 1 ü.toml"
    scenario.write_text((paths.SCENARIOS / "case1_ofceso.toml").read_text(encoding="utf-8"),
                        encoding="utf-8")
    env = dict(os.environ, TMPDIR=str(odd / "tmp ü"), PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", "run", str(scenario),
                           "--set", "simulation.stop_time=0.02", "--out", str(odd / "out ü"),
                           "--no-progress"], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = (odd / "out ü" / "result.csv").read_text().splitlines()
    assert len(rows) > 10 and rows[0].startswith('"time"')
    assert list((odd / "tmp ü").iterdir()) == []          # nothing left behind


def test_a_pointer_that_is_not_a_live_fmu_state_is_refused(open_fmu):
    """setFMUstate / freeFMUstate with a freed FMU state, or with the bytes of a serialized one
    (which start like one), are refused without touching them; the instance goes on."""
    inst = open_fmu()
    inst.initialize()
    f, c = inst.fmu, inst.fmu.component
    state = f.getFMUstate()
    blob = (ctypes.c_char * 200).from_buffer_copy(bytes(f.serializeFMUstate(state)[:200]).ljust(200, b"\0"))
    freed = c_void_p(state.value)
    f.freeFMUstate(state)                   # (sets fmpy's `state` to NULL; `freed` keeps the address)
    for bogus in (freed, ctypes.cast(blob, c_void_p)):
        assert status(f.fmi2SetFMUstate, c, bogus) == FMI2_ERROR
        assert "is not an FMU state of this FMU" in inst.errors()[-1]
    assert inst.step(TS) == FMI2_OK
