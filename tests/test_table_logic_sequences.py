"""Our Python builds (pythonfmu / pythonfmu3 behind the one C FMI layer) along FMI calling
sequences, through fmpy, FMI 2.0 and FMI 3.0 with the same code: the C layer is the one applier
of esoservo.fmi_layer.rules in front of the Python side (esoservo.fmi_layer.table_logic, which
re-checks nothing). The layer's own sequences in depth are tests/test_fmi2_calling_sequences.py
and test_fmi3_calling_sequences.py.

Forbidden calls and writes log one line with status Error naming the function or the
variable and the rule of esoservo.fmi_layer.rules, return Error (FMI 2.0.4 2.1.3, FMI 3.0.2
2.2.3: fmi2Error / fmi3Error) and change nothing (values read back and the model's later
results are those of an instance that never got the call).
"""
from __future__ import annotations

import math

import pytest
from esoservo import registry
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave

from conftest import Instance as Fmi2Instance
from esoservo.fmi_layer import rules

TS = 2e-4                      # s
OK, DISCARD, ERROR = 0, 2, 3
VERSIONS = (2, 3)
MODELS = tuple(registry.MODELS)


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """{(model, version): FMU path}: FMI 2 and FMI 3 Python builds, as shipped (the C layer in front)."""
    from conftest import python_fmu    # built once per session (conftest)
    two, three = tmp_path_factory.mktemp("fmi2-python"), tmp_path_factory.mktemp("fmi3")
    return {(model, v): python_fmu(model, v, folder) for model in MODELS for v, folder in ((2, two), (3, three))}


class Fmi3Instance:
    """An FMI 3 instance through fmpy with the interface of conftest.Instance."""

    def __init__(self, path, name):
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = []
        self.name = name
        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)

        def log(env, status, category, message):
            self.messages.append(({0: "OK", 1: "Warning", 2: "Discard", 3: "Error"}.get(status, str(status)),
                                  "", message.decode("utf-8", "replace")))
        self.fmu.instantiate(logMessage=log)
        self.time = 0.0

    def set(self, **values):
        for name, value in values.items():
            var = self.vars[name]
            if var.type == "Float64":
                self.fmu.setFloat64([var.valueReference], [float(value)])
            elif var.type == "Int32":
                self.fmu.setInt32([var.valueReference], [int(value)])
            else:
                self.fmu.setBoolean([var.valueReference], [bool(value)])

    def get(self, *names):
        out = []
        for name in names:
            var = self.vars[name]
            get = {"Float64": self.fmu.getFloat64, "Int32": self.fmu.getInt32}.get(
                var.type, self.fmu.getBoolean)
            out.append(get([var.valueReference])[0])
        return out[0] if len(names) == 1 else out

    def initialize(self, start_time=0.0, **values):
        self.set(**values)
        self.fmu.enterInitializationMode(startTime=start_time)
        self.fmu.exitInitializationMode()
        self.time = start_time
        return self

    def step(self, h, t=None):
        t = self.time if t is None else t
        try:
            self.fmu.doStep(t, h)
        except FMICallException as exc:
            return exc.status
        self.time = t + h
        return OK

    def errors(self):
        return [text for status, _, text in self.messages if status in ("Error", "Discard")]

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture
def open_fmu(builds):
    opened = []

    def make(model, version, name=None):
        name = name or f"{model.lower()}{version}_{len(opened)}"
        inst = (Fmi3Instance(builds[model, version], name) if version == 3
                else Fmi2Instance(builds[model, version], name=name))
        inst.version = version
        opened.append(inst)
        return inst

    yield make
    for inst in reversed(opened):
        try:
            inst.free()
        except Exception:
            pass


def lines_since(inst, n, status="Error"):
    return [text for s, _, text in inst.messages[n:] if s == status]


def status_of(call, *args, **kwargs):
    """The FMI status of a call fmpy makes (it raises on Error)."""
    try:
        call(*args, **kwargs)
    except FMICallException as exc:
        return exc.status
    return OK


def raw_set(inst, type_name, refs, values):
    """setReal/setFloat64/... with raw value references; returns the status."""
    fmu = inst.fmu
    call = {(2, "Real"): "setReal", (3, "Real"): "setFloat64", (2, "Integer"): "setInteger",
            (3, "Integer"): "setInt32"}[inst.version, type_name]
    try:
        getattr(fmu, call)(refs, values)
    except FMICallException as exc:
        return exc.status
    return OK


def refused_step_status(inst):
    """What a refused doStep returns: Error (FMI 2 and FMI 3 alike, the C layer's)."""
    return ERROR


def func(inst, name):
    return f"fmi{inst.version}{name}"


# ---- writes -----------------------------------------------------------------------------------
@pytest.mark.parametrize("version", VERSIONS)
def test_fixed_parameter_after_initialization_is_refused_and_the_model_keeps_the_old(
        open_fmu, version):
    # the reference first: fmpy's FMI 2 logger proxy sends every message to the logger
    # of the instance made last
    ref = open_fmu("ESOController", version).initialize(law=0, kp=100.0, x1d=0.2)
    c = open_fmu("ESOController", version).initialize(law=0, kp=100.0, x1d=0.2)
    n = len(c.messages)
    assert status_of(c.set, kp=1.0) == ERROR
    lines = lines_since(c, n)
    assert lines == [rules.SET_REFUSED.format(
        instance=c.name, name="kp", causality="parameter", variability="fixed", state="step",
        rule=rules.write_rule("parameter", "fixed", "step"))]
    assert c.get("kp") == 100.0
    for _ in range(3):
        assert c.step(TS) == OK and ref.step(TS) == OK
    assert c.get("u") == ref.get("u") != 0.0
    # PID: u = kp*z1 + ki*integral, so the old kp is what the model still uses
    assert c.get("u") == pytest.approx(100.0 * 0.2 + 500.0 * 4 * TS * 0.2, rel=1e-12)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_call_with_one_refused_write_writes_nothing(open_fmu, version):
    c = open_fmu("ESOController", version).initialize()
    vr = c.vars
    n = len(c.messages)
    status = raw_set(c, "Real", [vr["theta_meas"].valueReference, vr["Ts"].valueReference],
                     [0.5, 1e-3])
    assert status == ERROR                          # refused whole (FMI: Error)
    assert len(lines_since(c, n)) == 1 and "cannot set Ts" in lines_since(c, n)[0]
    assert c.get("theta_meas", "Ts") == [0.0, TS]   # the allowed input was not written either


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("state", ["instantiated", "initialization", "step"])
def test_outputs_are_never_set(open_fmu, version, state):
    p = open_fmu("DCMotor", version)
    if state != "instantiated":
        if version == 2:
            p.fmu.setupExperiment(startTime=0.0)
            p.fmu.enterInitializationMode()
        else:
            p.fmu.enterInitializationMode(startTime=0.0)
    if state == "step":
        p.fmu.exitInitializationMode()
    n = len(p.messages)
    assert status_of(p.set, omega=5.0) == ERROR
    assert lines_since(p, n) == [rules.SET_REFUSED.format(
        instance=p.name, name="omega", causality="output", variability="continuous",
        state=state, rule=rules.NEVER_SET["output"])]
    if state != "instantiated":
        assert p.get("omega") == 0.0


@pytest.mark.parametrize("version", VERSIONS)
def test_inputs_and_fixed_parameters_are_written_where_fmi_allows(open_fmu, version):
    c = open_fmu("ESOController", version)
    c.set(law=0, kp=10.0)                           # instantiated
    if version == 2:
        c.fmu.setupExperiment(startTime=0.0)
        c.fmu.enterInitializationMode()
    else:
        c.fmu.enterInitializationMode(startTime=0.0)
    c.set(kp=20.0, x1d=0.1)                         # initialization
    c.fmu.exitInitializationMode()
    assert c.errors() == []
    assert c.get("u") == pytest.approx(20.0 * 0.1 + 500.0 * TS * 0.1, rel=1e-12)
    c.set(x1d=0.3)                                  # step: inputs only
    assert c.step(TS) == OK and c.errors() == []
    assert c.get("z1") == 0.3


@pytest.mark.parametrize("version", VERSIONS)
def test_unknown_and_mistyped_value_references(open_fmu, version):
    c = open_fmu("ESOController", version).initialize()
    reals = sorted(v.valueReference for v in c.md.modelVariables
                   if v.type in ("Real", "Float64"))
    n = len(c.messages)
    assert raw_set(c, "Real", [c.vars["theta_meas"].valueReference, 999], [0.5, 1.0]) == ERROR
    lines = lines_since(c, n)
    assert len(lines) == 1 and "unknown value reference 999" in lines[0], lines
    assert c.get("theta_meas") == 0.0
    n = len(c.messages)
    law = c.vars["law"].valueReference
    assert raw_set(c, "Real", [law], [1.0]) == ERROR     # law is an Integer: not a Real's reference
    lines = lines_since(c, n)
    assert len(lines) == 1 and f"unknown value reference {law}; this FMU's " in lines[0], lines
    assert c.get("law") == 2
    assert max(reals) < 999


# ---- calls in the wrong state -------------------------------------------------------------------
@pytest.mark.parametrize("version", VERSIONS)
def test_do_step_after_terminate_is_refused(open_fmu, version):
    t = open_fmu("Trajectory", version).initialize()
    assert t.step(TS) == OK
    t.fmu.terminate()
    n = len(t.messages)
    x = t.get("x1d")
    assert t.step(TS) == refused_step_status(t)
    assert lines_since(t, n) == [rules.CALL_REFUSED.format(
        instance=t.name, function=func(t, 'DoStep'), state="terminated",
        allowed="step")]
    assert t.get("x1d") == x


@pytest.mark.parametrize("version", VERSIONS)
def test_initialization_calls_out_of_order_are_refused(open_fmu, version):
    c = open_fmu("ESOController", version).initialize()
    n = len(c.messages)
    assert status_of(c.fmu.exitInitializationMode) == ERROR                  # already in step
    if version == 2:
        assert status_of(c.fmu.enterInitializationMode) == ERROR
    else:
        assert status_of(c.fmu.enterInitializationMode, startTime=0.0) == ERROR
    lines = lines_since(c, n)
    assert lines == [
        rules.CALL_REFUSED.format(instance=c.name, function=func(c, "ExitInitializationMode"),
                                  state="step", allowed="initialization"),
        rules.CALL_REFUSED.format(instance=c.name, function=func(c, "EnterInitializationMode"),
                                  state="step", allowed="instantiated")]
    assert c.step(TS) == OK                         # nothing changed: it still steps


@pytest.mark.parametrize("version", VERSIONS)
def test_step_before_initialization_is_refused(open_fmu, version):
    p = open_fmu("DCMotor", version)
    n = len(p.messages)
    assert p.step(TS) == refused_step_status(p)
    assert "is not allowed in state instantiated" in lines_since(p, n)[0]


# ---- doStep arguments -----------------------------------------------------------------------------
@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("t, h, words", [
    (TS, math.nan, "communicationStepSize = nan"), (TS, math.inf, "communicationStepSize = inf"),
    (TS, -TS, "communicationStepSize = -0.0002"), (TS, 0.0, "communicationStepSize = 0.0"),
    (math.nan, TS, "currentCommunicationPoint = nan"),
    (0.1, TS, "is not where the previous step ended"),
    (0.0, TS, "is not where the previous step ended")])
def test_illegal_do_step_arguments_give_error_and_state_error(open_fmu, version, t, h, words):
    """(FMI 3: the first step's time cannot be checked, pythonfmu3 drops startTime; so each
    case comes after one good step.)"""
    p = open_fmu("DCMotor", version).initialize(u=1.0)
    assert p.step(TS) == OK
    before = p.get("theta_true", "omega")
    n = len(p.messages)
    assert p.step(h, t) == refused_step_status(p)
    lines = lines_since(p, n)
    assert len(lines) == 1 and words in lines[0], lines
    assert "Traceback" not in lines[0] and "\n" not in lines[0]
    assert p.get("theta_true", "omega") == before
    assert p.step(TS, TS) == refused_step_status(p)   # the instance is in state error
    assert "is not allowed in state error" in p.messages[-1][2]


@pytest.mark.parametrize("version", VERSIONS)
def test_accumulated_time_rounding_is_accepted(open_fmu, version):
    t = open_fmu("Trajectory", version).initialize()
    time = 0.0
    for _ in range(1000):   # 0.1 is not a binary fraction: the sum drifts from k*0.1
        assert t.step(0.1, time) == OK
        time += 0.1
    assert time != 100.0 and t.errors() == []


@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_state_brings_back_where_the_last_step_ended(open_fmu, version):
    p = open_fmu("DCMotor", version).initialize(u=1.0)
    p.step(TS)
    state = p.fmu.getFMUState() if version == 3 else p.fmu.getFMUstate()
    p.step(TS)
    p.step(TS)
    (p.fmu.setFMUState if version == 3 else p.fmu.setFMUstate)(state)
    assert p.step(TS, TS) == OK and p.errors() == []    # from where the saved state was


# ---- bounded work per call --------------------------------------------------------------------------
@pytest.mark.parametrize("version", VERSIONS)
def test_controller_step_of_too_many_samples_is_discarded_before_any_work(open_fmu, version):
    c = open_fmu("ESOController", version).initialize(x1d=0.1)
    u0 = c.get("u")
    n = len(c.messages)
    assert c.step(1e6) == DISCARD                    # 5e9 samples of Ts = 2e-4 s
    lines = lines_since(c, n, "Discard")
    assert len(lines) == 1, c.messages[n:]
    longest = rules.MAX_INTERNAL_STEPS * TS          # s
    assert "Ts = 0.0002 s" in lines[0] and f"0 < h <= {longest:.6g} s" in lines[0], lines
    assert c.get("u") == u0
    assert c.step(TS) == OK                         # state unchanged: it steps on
    assert c.step(longest) == OK                    # exactly MAX_INTERNAL_STEPS samples


@pytest.mark.parametrize("version", VERSIONS)
def test_plant_step_of_too_many_rk4_steps_is_discarded(open_fmu, version):
    p = open_fmu("DCMotor", version).initialize(u=1.0)
    n = len(p.messages)
    assert p.step(1e6) == DISCARD
    lines = lines_since(p, n, "Discard")
    # RK4 steps of h_internal = 20 us, plus the h_smooth = 100 us pass: per second of step
    per_second = 1 / 20e-6 + 1 / 1e-4
    assert "h_internal = 2e-05 s" in lines[0], lines
    assert f"0 < h <= {rules.MAX_INTERNAL_STEPS / per_second:.6g} s" in lines[0], lines
    assert p.get("theta_true") == 0.0 and p.step(TS) == OK


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("model, parameter, unit", [("ESOController", "Ts", "s"),
                                                    ("DCMotor", "h_internal", "s")])
def test_a_step_length_that_makes_the_default_step_unbounded_is_refused_at_initialization(
        open_fmu, version, model, parameter, unit):
    inst = open_fmu(model, version)
    assert status_of(inst.initialize, **{parameter: 1e-300}) == ERROR
    lines = [t for s, _, t in inst.messages if s == "Error"]
    assert len(lines) == 1 and "cannot initialize" in lines[0], inst.messages
    assert f"{parameter} = 1e-300 {unit}" in lines[0]
    assert f"accepted: {parameter} >= " in lines[0]
    assert inst.step(TS) == refused_step_status(inst)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_long_trajectory_step_is_one_evaluation(open_fmu, version):
    t = open_fmu("Trajectory", version).initialize(shape=1, amplitude=2.0, omega=1.0)
    assert t.step(1e6) == OK
    assert t.get("x1d") == pytest.approx(2.0 * math.sin(1e6), abs=1e-9)


# ---- one line per refused parameter, with its unit ------------------------------------------------------
@pytest.mark.parametrize("version", VERSIONS)
def test_each_refused_parameter_has_its_own_line(open_fmu, version):
    p = open_fmu("DCMotor", version)
    assert status_of(p.initialize, m=0.0, kf=-1.0, noise_std=-1.0) == ERROR
    lines = [t for s, _, t in p.messages if s == "Error"]
    # what the table declares first (kf, noise_std: minimum 0), each naming the variable, its
    # value and unit and the accepted range; m = 0 is within its declared minimum
    assert lines == [f"{p.name}: cannot initialize: kf = -1.0 N.m/V must be >= 0.0 N.m/V",
                     f"{p.name}: cannot initialize: noise_std = -1.0 rad must be >= 0.0 rad"], lines
    q = open_fmu("DCMotor", version)
    assert status_of(q.initialize, m=0.0) == ERROR
    lines = [t for s, _, t in q.messages if s == "Error"]
    # then the model's own check: m > 0 strictly (no declared bound says so)
    assert lines == [f"{q.name}: cannot initialize: m = 0.0 kg.m2 must be > 0"], lines
