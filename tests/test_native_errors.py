"""Error reporting of the native FMUs: the statuses of the contract (COMMON.md,
fmi_layer/rules.py) and the messages of the Python builds, whose texts come from the
same interface modules (check(), advance()) and rules.py's formats - derived here from
them, not retyped. Also FMU states (get/set, serialize), freed instances and logging."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from conftest import FMI2_DISCARD, FMI2_ERROR, FMI2_OK, Instance
from esoservo.controller_fmu import interface as controller_interface
from esoservo.fmi_layer import rules
from esoservo.plant_fmu import interface as plant_interface
from esoservo.trajectory_fmu import interface as trajectory_interface
from conftest import native_fmu


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    folder = tmp_path_factory.mktemp("native_errors")
    return {m: native_fmu(m, 2, folder) for m in ("DCMotor", "ESOController", "Trajectory")}


@pytest.fixture
def open_native(native):
    opened = []

    def open_fmu(model, name=None):
        instance = Instance(native[model], name=name)
        opened.append(instance)
        return instance

    yield open_fmu
    for instance in reversed(opened):
        instance.free()


def _values(interface, **overrides):
    return SimpleNamespace(**{v.name: overrides.get(v.name, v.start) for v in interface.VARIABLES})


def _table_problems(interface, values):
    """What the table declares, checked by the C layer before the model's own check(): every
    Real parameter finite, every declared min / max (FMI: min <= value <= max), in table order."""
    out = []
    for v in interface.VARIABLES:
        if v.causality not in ("parameter", "input"):
            continue
        x = getattr(values, v.name)
        unit = f" {v.unit}" if v.unit else ""
        text = repr(float(x)) if v.type == "Real" else str(int(x))
        if v.type == "Real" and not math.isfinite(x):
            out.append(f"{v.causality} {v.name} = {text} [{v.unit}] is not finite; a finite real number is accepted")
        elif v.minimum is not None and x < v.minimum:
            bound = repr(float(v.minimum)) if v.type == "Real" else str(int(v.minimum))
            out.append(f"{v.name} = {text}{unit} must be >= {bound}{unit}")
        elif v.maximum is not None and x > v.maximum:
            bound = repr(float(v.maximum)) if v.type == "Real" else str(int(v.maximum))
            out.append(f"{v.name} = {text}{unit} must be <= {bound}{unit}")
    return out


def _names_its_unit(interface, problem):
    """The contract: 'h_internal = -1e-05 s must be ...' gives the value with its unit."""
    name, _, rest = problem.partition(" = ")
    var = {v.name: v for v in interface.VARIABLES}.get(name)
    return var is None or not var.unit or rest.split(" ", 1)[1].startswith(var.unit + " ")


def _exit_initialization(instance):
    try:
        instance.fmu.exitInitializationMode()
    except FMICallException as exc:
        return exc.status
    return FMI2_OK


@pytest.mark.parametrize("model,interface,bad,n_lines", [
    ("DCMotor", plant_interface, dict(m=0.0, l2=-700.0, h_internal=-1e-5, encoder_counts=-3), 3),
    ("DCMotor", plant_interface, dict(kf=math.nan, h_smooth=math.inf, noise_std=-0.1), 3),
    ("ESOController", controller_interface, dict(law=5, Ts=0.0, m_nom=-0.02, gamma=-1.0), 3),
    ("ESOController", controller_interface, dict(saturate=True, u_min=3.0, u_max=1.0), 1),
    # values the table accepts and the model's own check refuses: one line each, no more
    ("DCMotor", plant_interface, dict(m=0.0), 1),
    ("DCMotor", plant_interface, dict(m=0.0, kf=0.0, h_internal=0.0), 3),
    ("ESOController", controller_interface, dict(m_nom=0.0, kf_nom=0.0), 2),
    ("ESOController", controller_interface, dict(Ts=1e-3, beta_leakage=1000.0), 1),   # beta_leakage*Ts = 1
    ("ESOController", controller_interface, dict(Ts=0.0), 1),   # its minimum, not a sample time
    ("Trajectory", trajectory_interface, dict(shape=2, duration=0.0), 1),
    # the armature circuit: R, kt > 0 with L > 0; both steps beyond RK4's bound 2.785*L/R = 2.785e-4 s
    ("DCMotor", plant_interface, dict(L=1e-3, R=0.0, kt=0.0), 2),
    ("DCMotor", plant_interface, dict(L=1e-3, R=10.0, kt=0.05, h_internal=1e-3, h_smooth=5e-4), 2),
    ("DCMotor", plant_interface, dict(L=1e-3, R=10.0, kt=0.05, h_internal=1e-5, h_smooth=5e-4), 1),
])
def test_bad_parameters_one_error_line_each_at_exit_initialization(open_native, model, interface, bad, n_lines):
    inst = open_native(model, name="bad")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(**bad)
    inst.fmu.enterInitializationMode()
    assert _exit_initialization(inst) == FMI2_ERROR
    values = _values(interface, **bad)
    problems = _table_problems(interface, values) or interface.check(values)
    assert problems and all(_names_its_unit(interface, p) for p in problems), problems
    expected = [f"bad: cannot initialize: {p}" for p in problems]
    errors = [text for status, _, text in inst.messages if status == "Error"]
    # what the table declares (every build's C layer), else the model's own check
    assert errors == expected
    assert len(errors) == n_lines   # one line per value at fault, counted here by hand
    # state error: doStep is refused with the contract's line, getters still work
    assert inst.step(2e-4) == FMI2_ERROR
    assert inst.messages[-1][2] == rules.call_refusal("bad", "fmi2DoStep", "error", 2)
    inst.get(inst.outputs()[0])


@pytest.mark.parametrize("model,values", [
    ("ESOController", dict(Ts=1e-3, beta_leakage=999.0)),    # beta_leakage*Ts = 0.999 < 1 (1000.0: refused above)
    ("ESOController", dict(Ts=0.1, beta_leakage=2.0)),       # the product, not the difference, is bounded
    ("Trajectory", dict(shape=1, duration=0.0)),             # a duration matters to shape 2 only
    ("DCMotor", dict(L=0.0, R=0.0, kt=0.0)),                 # R, kt matter with a circuit only
    ("ESOController", dict(saturate=True, u_min=-1.0, u_max=1.0)),
])
def test_values_next_to_the_models_own_bounds_are_accepted(open_native, model, values):
    inst = open_native(model, name="near")
    inst.initialize(**values)
    assert inst.step(0.1) == FMI2_OK and not inst.errors()


@pytest.mark.parametrize("past", [False, True])
def test_the_armature_steps_bound_is_accepted_and_the_next_double_refused(open_native, past):
    values = _values(plant_interface, L=1e-3, R=10.0, kt=0.05)
    bound = plant_interface.armature(values).step_bound()      # the Python physics' bound
    h = math.nextafter(bound, math.inf) if past else bound
    inst = open_native("DCMotor", name="rk4")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(L=1e-3, R=10.0, kt=0.05, h_internal=h, h_smooth=0.0)
    inst.fmu.enterInitializationMode()
    expected = plant_interface.check(_values(plant_interface, L=1e-3, R=10.0, kt=0.05, h_internal=h, h_smooth=0.0))
    assert len(expected) == past     # the Python check refuses exactly the step past the bound
    assert _exit_initialization(inst) == (FMI2_ERROR if past else FMI2_OK)
    assert inst.errors() == [f"rk4: cannot initialize: {p}" for p in expected]


def test_non_finite_input_is_discard_and_changes_nothing(open_native):
    a = open_native("DCMotor", name="a")
    a.initialize(u=1.0)
    a.set(u=math.nan)
    assert a.step(2e-4) == FMI2_DISCARD
    assert a.errors()[-1] == ("a: fmi2DoStep at t = 0.0 s: input u = nan [V] is not finite; "
                              "a finite real number is accepted")
    a.set(u=1.0)
    b = open_native("DCMotor", name="b")    # (fmpy's logger proxy serves the newest instance)
    b.initialize(u=1.0)
    for inst in (a, b):
        assert inst.step(2e-4) == FMI2_OK
    assert a.get("theta_true", "omega") == b.get("theta_true", "omega") != [0.0, 0.0]


def test_step_not_a_whole_number_of_samples_is_discard(open_native):
    inst = open_native("ESOController", name="ctl")
    inst.initialize(x1d=0.1)
    u0 = inst.get("u")
    assert inst.step(3e-4) == FMI2_DISCARD
    problem = controller_interface.advance(
        controller_interface.create(_values(controller_interface, x1d=0.1)), _values(controller_interface),
        0.0, 3e-4)
    assert inst.errors()[-1] == f"ctl: fmi2DoStep at t = 0.0 s: {problem}"
    assert inst.get("u") == u0
    assert inst.step(4e-4) == FMI2_OK and inst.get("u") != u0


def test_a_step_where_the_tolerance_cannot_tell_samples_apart_is_discard(open_native):
    # the grid's tolerance is 1e-9 relative to max(|t|, Ts): at t = 1e6 s it is 1e-3 s, and with
    # Ts = 1e-3 s (2*tolerance >= Ts) no instant is a sample; at 1e5 s (2e-4 s < Ts) they are
    Ts = 1e-3
    far, near = open_native("ESOController", name="far"), open_native("ESOController", name="near")
    far.initialize(start_time=1e6, Ts=Ts)
    near.initialize(start_time=1e5, Ts=Ts)
    assert far.step(Ts) == FMI2_DISCARD and near.step(Ts) == FMI2_OK
    values = _values(controller_interface, Ts=Ts)
    values.start_time = 1e6
    problem = controller_interface.advance(controller_interface.create(values), values, 1e6, Ts)
    assert problem and far.errors()[-1] == f"far: fmi2DoStep at t = 1000000.0 s: {problem}"


@pytest.mark.parametrize("x1d,limit", [(1.0, "u_max"), (-1.0, "u_min")])
def test_saturation_holds_u_at_the_limit_it_reaches(open_native, x1d, limit):
    limits = dict(u_min=-0.004, u_max=0.003)   # V: |u| is about 0.016 V at the first samples unsaturated
    inst = open_native("ESOController", name="sat")
    inst.initialize(saturate=True, x1d=x1d, **limits)    # a large error: u far beyond either limit
    for _ in range(3):
        assert inst.step(2e-4) == FMI2_OK
        assert inst.get("u") == limits[limit]


def test_more_than_max_internal_steps_is_discard(open_native):
    inst = open_native("DCMotor", name="big")
    inst.initialize()
    assert inst.step(rules.MAX_INTERNAL_STEPS * 2e-5) == FMI2_DISCARD      # 20 s at h = 20 us, + h_smooth
    assert "more than the 1000000 allowed in one call" in inst.errors()[-1]
    assert inst.step(2e-4) == FMI2_OK


def test_illegal_step_arguments_are_error(open_native):
    inst = open_native("Trajectory", name="traj")
    inst.initialize()
    assert inst.step(2e-4) == FMI2_OK
    assert inst.step(2e-4, t=0.5) == FMI2_ERROR          # not where the last step ended
    assert inst.errors()[-1] == f"traj: fmi2DoStep(0.5, 0.0002) is illegal: {rules.step_problem(0.5, 2e-4, 2e-4)}"
    assert inst.step(2e-4, t=0.0002) == FMI2_ERROR        # state error now
    assert inst.errors()[-1] == rules.call_refusal("traj", "fmi2DoStep", "error", 2)


@pytest.mark.parametrize("t,h", [(math.nan, 2e-4), (0.0, 0.0), (0.0, -1e-3), (0.0, math.inf)])
def test_non_finite_or_non_positive_step_arguments_are_error(open_native, t, h):
    inst = open_native("DCMotor", name="args")
    inst.initialize()
    assert inst.step(h, t=t) == FMI2_ERROR
    assert inst.errors()[-1] == f"args: fmi2DoStep({t!r}, {h!r}) is illegal: {rules.step_problem(t, h, 0.0)}"


def test_refused_writes_and_unknown_references_change_nothing(open_native):
    inst = open_native("ESOController", name="ctl")
    inst.initialize()
    alpha = inst.vars["alpha"]
    with pytest.raises(FMICallException) as refused:
        inst.fmu.setReal([inst.vars["theta_meas"].valueReference, alpha.valueReference], [0.5, 1.0])
    assert refused.value.status == FMI2_ERROR
    assert inst.errors()[-1] == rules.set_refusal("ctl", next(v for v in controller_interface.VARIABLES
                                                              if v.name == "alpha"), "step")
    assert inst.get("theta_meas", "alpha") == [0.0, 100.0]     # the input was not written either
    with pytest.raises(FMICallException):
        inst.fmu.getReal([999])
    assert "unknown value reference 999" in inst.errors()[-1]
    with pytest.raises(FMICallException):
        inst.fmu.getInteger([inst.vars["alpha"].valueReference])   # a Real, asked as Integer


def test_errors_are_logged_with_logging_off(open_native):
    inst = open_native("ESOController", name="quiet")
    inst.fmu.setDebugLogging(False, [])
    inst.initialize()
    assert inst.step(1e-4) == FMI2_DISCARD
    assert inst.errors()


def test_fmu_state_get_set_and_serialize_replay_exactly(open_native):
    inst = open_native("DCMotor", name="state")
    inst.initialize(u=2.0, noise_std=1e-3, noise_seed=3, f_amp=1.0, f_omega=1.0)
    for _ in range(10):
        inst.step(2e-4)
    state = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(state)
    first = []
    for _ in range(50):
        inst.step(2e-4)
        first.append(inst.get("theta", "omega"))
    inst.fmu.setFMUstate(state)
    inst.time = 10 * 2e-4
    again = []
    for _ in range(50):
        inst.step(2e-4)
        again.append(inst.get("theta", "omega"))
    assert again == first                       # the noise generator is in the state too
    restored = inst.fmu.deSerializeFMUstate(blob)
    inst.fmu.setFMUstate(restored)
    inst.time = 10 * 2e-4
    inst.step(2e-4)
    assert inst.get("theta", "omega") == first[0]
    with pytest.raises(FMICallException):
        inst.fmu.deSerializeFMUstate(bytes(len(blob)))
    inst.fmu.freeFMUstate(state)
    inst.fmu.freeFMUstate(restored)


def test_freed_instance_is_not_touched(native):
    inst = Instance(native["Trajectory"], name="gone")
    inst.initialize()
    inst.fmu.terminate()
    inst.alive = False
    # the FMI functions themselves (fmpy's freeInstance also unloads the library)
    inst.fmu.fmi2FreeInstance(inst.fmu.component)
    inst.fmu.fmi2FreeInstance(inst.fmu.component)     # twice: harmless
    with pytest.raises(FMICallException) as after:
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=2e-4)
    assert after.value.status == FMI2_ERROR
    inst.fmu.freeLibrary()


WRONG_GUID = """
import sys
from fmpy import extract
from fmpy.fmi2 import FMU2Slave
fmu = FMU2Slave(guid="{wrong}", unzipDirectory=extract(sys.argv[1]), modelIdentifier="DCMotor",
                instanceName="x")
try:
    fmu.instantiate()
except Exception as exc:
    print("REFUSED", exc)
"""


def test_wrong_guid_gives_null_with_a_logged_line(native):
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-c", WRONG_GUID, str(native["DCMotor"])], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "REFUSED" in r.stdout
    assert "x: fmi2Instantiate: GUID {wrong} is not this FMU's {" in r.stdout + r.stderr


def test_fmi3_build_has_the_same_statuses_and_messages(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback
    fmu_path = native_fmu("ESOController", 3, tmp_path)
    unzipped = extract(str(fmu_path))
    md = read_model_description(unzipped)
    messages = []

    def log(env, status, category, message):
        messages.append((status, message.decode()))

    logger = fmi3LogMessageCallback(log)
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="ESOController",
                    instanceName="ctl3")
    fmu.instantiate(loggingOn=False, logMessage=logger)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    with pytest.raises(FMICallException) as discard:
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=3e-4)
    assert discard.value.status == FMI2_DISCARD      # fmi3Discard has the same number
    problem = controller_interface.advance(
        controller_interface.create(_values(controller_interface)), _values(controller_interface), 0.0, 3e-4)
    assert messages[-1] == (FMI2_DISCARD, f"ctl3: fmi3DoStep at t = 0.0 s: {problem}")
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=4e-4)
    assert fmu.getFloat64([vr["time"]]) == [4e-4]
    with pytest.raises(FMICallException):
        fmu.setFloat64([vr["time"]], [1.0])
    assert messages[-1][1] == rules.SET_REFUSED.format(
        instance="ctl3", name="time", causality="independent", variability="continuous", state="step",
        rule=rules.write_rule("independent", "continuous", "step"))
    fmu.reset()
    fmu.setInt32([vr["law"]], [7])
    fmu.enterInitializationMode(startTime=0.0)
    with pytest.raises(FMICallException) as error:
        fmu.exitInitializationMode()
    assert error.value.status == FMI2_ERROR
    assert messages[-1] == (FMI2_ERROR, "ctl3: cannot initialize: law = 7 must be <= 3")   # the declared maximum
    fmu.freeInstance()


def test_freed_or_foreign_fmu_states_are_refused_not_read(open_native):
    from ctypes import byref, c_void_p, create_string_buffer
    inst = open_native("DCMotor", name="st")
    inst.initialize(u=1.0)
    state = inst.fmu.getFMUstate()
    stale = c_void_p(state.value)
    inst.fmu.freeFMUstate(state)
    for call, args in (("fmi2SetFMUstate", (stale,)), ("fmi2FreeFMUstate", (byref(stale),)),
                       ("fmi2SetFMUstate", (c_void_p(1234),))):
        with pytest.raises(FMICallException) as refused:
            getattr(inst.fmu, call)(inst.fmu.component, *args)
        assert refused.value.status == FMI2_ERROR
        assert "is not an FMU state of this FMU (from fmi2GetFMUstate or fmi2DeSerializeFMUstate, not freed)" \
            in inst.errors()[-1]
    foreign = create_string_buffer(64)     # a blob passed where a state belongs
    with pytest.raises(FMICallException):
        inst.fmu.fmi2SetFMUstate(inst.fmu.component, foreign)
    assert inst.step(2e-4) == FMI2_OK                    # the instance is unharmed


# ---- every declared bound, checked once by the C layer of every build -------------------------------
def _bounds():
    """(model, variable, value just past its declared bound, the bound's side) of every model."""
    from esoservo import registry
    import importlib
    out = []
    for model, spec in registry.MODELS.items():
        for v in importlib.import_module(spec.interface).VARIABLES:
            for side, bound in (("min", v.minimum), ("max", v.maximum)):
                if bound is None or v.causality != "parameter":
                    continue
                step = 1 if v.type == "Integer" else max(abs(bound), 1.0) * 1e-3
                out.append((model, v, bound - step if side == "min" else bound + step, side))
    return out


@pytest.mark.parametrize("model, var, value, side", _bounds(),
                         ids=[f"{m}-{v.name}-{s}" for m, v, _, s in _bounds()])
def test_every_declared_bound_is_refused_alike_by_the_python_and_native_builds(
        open_native, fmus, model, var, value, side):
    """FMI 2.0.4 2.2.7: a variable's min/max bound the values the FMU accepts. The bound is
    written once, in the model's VARIABLES (its modelDescription.xml's min / max); the C layer
    of every build refuses a value past it at exitInitializationMode with the one line."""
    unit = f" {var.unit}" if var.unit else ""
    text = repr(float(value)) if var.type == "Real" else str(int(value))
    bound = var.minimum if side == "min" else var.maximum
    bound_text = repr(float(bound)) if var.type == "Real" else str(int(bound))
    expected = f"cannot initialize: {var.name} = {text}{unit} must be {'>=' if side == 'min' else '<='} {bound_text}{unit}"
    # one after the other: fmpy's FMI 2 logger goes to the instance made last
    for make in (lambda: open_native(model, name="c"), lambda: Instance(fmus[model], name="py")):
        inst = make()
        try:
            inst.fmu.setupExperiment(startTime=0.0)
            inst.set(**{var.name: value})
            inst.fmu.enterInitializationMode()
            assert _exit_initialization(inst) == FMI2_ERROR
            assert [t for s, _, t in inst.messages if s == "Error"] == [f"{inst.name}: {expected}"]
        finally:
            if inst.name == "py":
                inst.free()
