"""The FMI 3.0 Co-Simulation build (esoservo.build.python_fmi3, esoservo.fmi_layer.slave3) against the
FMI standard (fmpy's validation), against the FMI 2.0 build of the same tables and
physics, and against the plain Python loop; with FMI 2 and FMI 3 FMUs loaded into
this one process together."""
from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from esoservo.registry import MODELS as REGISTRY
from esoservo.build.python_fmi3 import build_fmu3
from esoservo.verify.plain_loop import run_plain_loop
from esoservo.fmi_layer.variables import UNITS
from esoservo.trajectory_fmu.trajectory import TrajectorySettings

MODELS = tuple(REGISTRY)
DISCARD, ERROR = 2, 3


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """{(model, 2 | 3): path}: every FMU built once as shipped (the C layer in front of
    pythonfmu / pythonfmu3), FMI 2 and FMI 3 in separate folders."""
    from conftest import python_fmu    # built once per session (conftest)
    fmi2 = tmp_path_factory.mktemp("fmi2")
    fmi3 = tmp_path_factory.mktemp("fmi3")
    return {(model, v): python_fmu(model, v, folder) for model in MODELS for v, folder in ((2, fmi2), (3, fmi3))}


def _wrapped(path) -> bool:
    from conftest import has_wrapper
    return has_wrapper(path)


def _table(model):
    return importlib.import_module(REGISTRY[model].interface).VARIABLES


class Instance:
    """One instance of an FMU through fmpy's low-level API, FMI 2 or 3, by variable name."""

    def __init__(self, path, name="instance"):
        self.md = read_model_description(path)
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages = []   # (status, message) logged by the FMU
        cls = FMU3Slave if self.version == 3 else FMU2Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=extract(path), instanceName=name,
                       modelIdentifier=self.md.coSimulation.modelIdentifier)
        if self.version == 3:
            def log(env, status, category, message):
                self.messages.append((status, message.decode()))
            self.fmu.instantiate(logMessage=log)
        else:
            self.fmu.instantiate()

    def init(self, start=0.0, **values):
        if self.version == 3:
            self.fmu.enterInitializationMode(startTime=start)
        else:
            self.fmu.setupExperiment(startTime=start)
            self.fmu.enterInitializationMode()
        self.set(**values)
        self.fmu.exitInitializationMode()

    def set(self, **values):
        for name, value in values.items():
            kind = self.types[name]
            if kind in ("Float64", "Real"):
                (self.fmu.setFloat64 if self.version == 3 else self.fmu.setReal)(
                    [self.vr[name]], [float(value)])
            elif kind in ("Int32", "Integer"):
                (self.fmu.setInt32 if self.version == 3 else self.fmu.setInteger)(
                    [self.vr[name]], [int(value)])
            else:
                self.fmu.setBoolean([self.vr[name]], [bool(value)])

    def get(self, *names):
        get = self.fmu.getFloat64 if self.version == 3 else self.fmu.getReal
        values = get([self.vr[n] for n in names])
        return values[0] if len(names) == 1 else values

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


# ---- the slave ------------------------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_slave3_has_every_attribute_the_shared_fmi2_methods_use(model):
    """Both versions run esoservo.fmi_layer.table_logic's code: each must hold the table state it uses."""
    from esoservo.fmi_layer.slave import TableSlave
    from esoservo.fmi_layer.slave3 import TableSlave3
    from esoservo.fmi_layer.table_logic import TableLogic

    interface = importlib.import_module(REGISTRY[model].interface)

    class Bare:
        INTERFACE, DEFAULTS = interface, {}

    shared = Bare()
    TableLogic._init_table_state(shared)
    fmi2 = type("Two", (TableSlave,), {"INTERFACE": interface})(instance_name="two")
    fmi3 = type("Three", (TableSlave3,), {"INTERFACE": interface})(instance_name="three")
    for name in vars(shared):
        if name == "_read_reals":   # getters: compare what they read
            for causality, read in shared._read_reals.items():
                assert fmi3._read_reals[causality](fmi3) == fmi2._read_reals[causality](fmi2) \
                    == read(shared), causality
            assert set(fmi3._read_reals) == set(fmi2._read_reals) == set(shared._read_reals)
            continue
        assert getattr(fmi3, name) == getattr(fmi2, name) == getattr(shared, name), name


# ---- the model descriptions -------------------------------------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_fmi3_fmu_passes_fmpy_validation(fmus, model):
    assert validate_fmu(str(fmus[model, 3])) == []


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_model_description_is_the_table(fmus, model):
    md3 = read_model_description(fmus[model, 3])
    md2 = read_model_description(fmus[model, 2])
    interface = importlib.import_module(REGISTRY[model].interface)
    table = interface.VARIABLES
    assert md3.fmiVersion == "3.0" and md3.modelName == model
    assert md3.description == interface.DESCRIPTION
    assert md3.coSimulation.canHandleVariableCommunicationStepSize
    assert md3.coSimulation.canGetAndSetFMUstate and md3.coSimulation.canSerializeFMUstate
    assert float(md3.defaultExperiment.stepSize) == interface.DEFAULT_STEP
    by_name = {v.name: v for v in md3.modelVariables}
    assert [v.name for v in md3.modelVariables] == [v.name for v in table] + ["time"]
    assert by_name["time"].causality == "independent" and by_name["time"].unit == "s"
    vr2 = {v.name: v.valueReference for v in md2.modelVariables}
    fmi3_type = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    for var in table:
        v = by_name[var.name]
        assert v.valueReference == vr2[var.name]      # same numbering as the FMI 2 build
        assert (v.type, v.causality, v.variability, v.description) == \
            (fmi3_type[var.type], var.causality, var.fmi_variability, var.description)
        if var.type == "Real":
            assert v.unit == var.unit
        if var.causality in ("parameter", "input"):
            start = {"Real": float, "Integer": int}.get(var.type)
            if start:
                assert start(v.start) == var.start
            else:
                assert v.start in ("true", "false", True, False)
        if var.minimum is not None:
            assert float(v.min) == var.minimum
        if var.maximum is not None:
            assert float(v.max) == var.maximum
    units = {u.name: u.baseUnit for u in md3.unitDefinitions}
    for var in table:
        if var.type == "Real":
            base = units[var.unit]
            expected = UNITS[var.unit]
            for key in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                assert getattr(base, key) == expected.get(key, 0), (var.unit, key)
    outputs = [v.name for v in table if v.causality == "output"]
    assert [u.variable.name for u in md3.outputs] == outputs
    # FMI 3.0.2 section 2.4.8: the outputs, and with Model Exchange the continuous states and
    # their derivatives (ours are all computed at initialization), in the table's order
    me = {name for pair in getattr(interface, "STATES", ()) for name in pair} if md3.modelExchange else set()
    assert [u.variable.name for u in md3.initialUnknowns] == [v.name for v in table if v.name in set(outputs) | me]


def test_fmi3_start_values_round_trip_every_double(tmp_path):
    third = 1 / 3      # 16 significant digits, pythonfmu3's own format, lose its last bit
    fmu = build_fmu3("DCMotor", tmp_path, defaults={"m": third})
    start = {v.name: v.start for v in read_model_description(fmu).modelVariables}
    assert float(start["m"]) == third
    inst = Instance(fmu)
    try:
        inst.init()
        assert inst.get("m") == third
    finally:
        inst.free()


# ---- same results as the FMI 2 build ------------------------------------------------------
def _both(fmus, model, **kwargs):
    return (simulate_fmu(str(fmus[model, 2]), **kwargs),
            simulate_fmu(str(fmus[model, 3]), **kwargs))


@pytest.mark.parametrize("start_values", [
    {}, {"shape": 1, "amplitude": 0.5, "omega": 3.0},
    {"shape": 2, "x_start": 0.2, "x_end": -1.0, "t_start": 0.3, "duration": 0.9}])
def test_trajectory_outputs_equal_the_fmi2_build(fmus, start_values):
    r2, r3 = _both(fmus, "Trajectory", stop_time=1.5, output_interval=0.01,
                   start_values=start_values)
    assert len(r3) == 151
    for name in ("time", "x1d", "dx1d", "ddx1d"):
        np.testing.assert_array_equal(r3[name], r2[name])
    assert np.ptp(r3["x1d"]) > 0.02


def test_dcmotor_with_constant_u_gives_the_fmi2_theta(fmus):
    start = {"u": 1.2, "f_amp": 1.0, "f_omega": 50.0, "f_const": 0.05, "encoder_counts": 4096}
    r2, r3 = _both(fmus, "DCMotor", stop_time=0.05, output_interval=2e-4, start_values=start)
    assert len(r3) == 251
    for name in ("theta", "omega", "theta_true", "tau_friction"):
        assert np.max(np.abs(r3[name] - r2[name])) <= 1e-12, name
    np.testing.assert_array_equal(r3["theta_true"], r2["theta_true"])   # in fact bit-identical
    assert r3["theta_true"][-1] > 0.01


def test_esocontroller_with_the_same_inputs_gives_the_same_u(fmus):
    t = np.arange(0.0, 0.02 + 1e-12, 2e-4)
    signal = np.zeros(len(t), dtype=[("time", float), ("theta_meas", float), ("x1d", float),
                                     ("dx1d", float), ("ddx1d", float)])
    signal["time"] = t
    signal["x1d"] = np.sin(10 * t)
    signal["dx1d"] = 10 * np.cos(10 * t)
    signal["ddx1d"] = -100 * np.sin(10 * t)
    signal["theta_meas"] = 0.8 * np.sin(10 * t - 0.1)
    for law in (0, 1, 2):
        r2, r3 = _both(fmus, "ESOController", stop_time=0.02, output_interval=2e-4,
                       input=signal, start_values={"law": law})
        for name in ("u", "xhat1", "xhat2", "xhat3", "beta_hat", "z1", "mu"):
            np.testing.assert_array_equal(r3[name], r2[name], err_msg=f"law {law}: {name}")
        assert np.ptp(r3["u"]) > 0.1


# ---- failures: a status, a message, and the process goes on -----------------------------
@pytest.mark.parametrize("build", [3])
@pytest.mark.parametrize("values, says", [({"m": -1.0}, "m = -1.0 kg.m2 must be >= 0.0 kg.m2"),   # declared min
                                          ({"m": 0.0}, "m = 0.0 kg.m2 must be > 0"),   # the model's own
                                          ({"B": math.nan}, "parameter B = nan [N.m.s/rad] is not finite"),
                                          ({"h_internal": 0.0}, "h_internal = 0.0 s must be")])
def test_bad_parameter_gives_error_and_a_message(fmus, values, says, build):
    """One Error line at exitInitializationMode, which returns fmi3Error (the C layer); every
    later doStep is refused with the rules' line."""
    from esoservo.fmi_layer import rules
    inst = Instance(fmus["DCMotor", build])
    wrapped = _wrapped(fmus["DCMotor", build])
    try:
        if wrapped:
            with pytest.raises(FMICallException) as refused:
                inst.init(**values)
            assert refused.value.status == ERROR
        else:
            inst.init(**values)
        init_lines = [msg for status, msg in inst.messages if status == ERROR]
        assert len(init_lines) == 1 and "cannot initialize" in init_lines[0] \
            and says in init_lines[0], inst.messages
        for _ in range(2):                      # stays refused, and nothing crashes
            with pytest.raises(FMICallException) as failed:
                inst.step(0.0, 2e-4)
            assert failed.value.status == ERROR
            if wrapped:
                assert inst.messages[-1][1] == rules.call_refusal("instance", "fmi3DoStep", rules.ERROR, 3)
            else:
                assert "fmi3DoStep(t = 0.0 s) is not allowed in state error" in inst.messages[-1][1]
                assert says in inst.messages[-1][1]
    finally:
        inst.free() if not wrapped else inst.fmu.freeInstance()


@pytest.mark.parametrize("build", [3])
def test_bad_controller_parameter_and_wrong_step_size(fmus, build):
    bad = Instance(fmus["ESOController", build], "bad")
    good = Instance(fmus["ESOController", build], "good")
    try:
        if _wrapped(fmus["ESOController", build]):
            with pytest.raises(FMICallException) as refused:
                bad.init(law=7)
            assert refused.value.status == ERROR
        else:
            bad.init(law=7)
        assert any("law = 7" in msg for _, msg in bad.messages), bad.messages
        with pytest.raises(FMICallException) as failed:
            bad.step(0.0, 2e-4)
        assert failed.value.status == ERROR
        good.init(x1d=0.1)
        with pytest.raises(FMICallException) as failed:
            good.step(0.0, 3e-4)                # not a whole number of samples of Ts
        assert failed.value.status == DISCARD
        assert "whole number of samples" in good.messages[-1][1]
        good.step(0.0, 4e-4)                    # the instance is still usable
        assert math.isfinite(good.get("u")) and good.get("u") != 0.0
    finally:
        bad.fmu.freeInstance()
        good.free()


def test_nan_input_gives_discard_and_a_message_then_recovers(fmus):
    inst = Instance(fmus["DCMotor", 3])
    ref = Instance(fmus["DCMotor", 3], "reference")
    try:
        inst.init()
        ref.init()
        inst.set(u=1.0)
        ref.set(u=1.0)
        inst.step(0.0, 2e-4)
        ref.step(0.0, 2e-4)
        inst.set(u=math.nan)
        with pytest.raises(FMICallException) as failed:
            inst.step(2e-4, 2e-4)
        assert failed.value.status == DISCARD
        status, msg = inst.messages[-1]
        assert status == DISCARD and "input u = nan [V] is not finite" in msg
        inst.set(u=1.0)
        inst.step(2e-4, 2e-4)                   # a discarded step left the state alone
        ref.step(2e-4, 2e-4)
        assert inst.get("theta_true") == ref.get("theta_true") > 0.0
    finally:
        inst.free()
        ref.free()


@pytest.mark.parametrize("build", [3])
def test_setting_the_independent_variable_is_refused_not_fatal(fmus, build):
    inst = Instance(fmus["Trajectory", build])
    try:
        inst.init()
        if _wrapped(fmus["Trajectory", build]):     # the wrapper: fmi3Error
            with pytest.raises(FMICallException) as refused:
                inst.fmu.setFloat64([inst.vr["time"]], [5.0])
            assert refused.value.status == ERROR
        else:                                       # pythonfmu3 alone: fmi3OK with the line
            inst.fmu.setFloat64([inst.vr["time"]], [5.0])
        assert "independent variable" in inst.messages[-1][1]
        inst.step(0.0, 0.5)
        assert inst.get("time") == 0.5
    finally:
        inst.free()


# ---- FMU state ------------------------------------------------------------------------------
def test_fmu_state_get_set_and_serialize(fmus):
    inst = Instance(fmus["DCMotor", 3])
    try:
        inst.init(f_amp=1.0, f_omega=50.0)
        inst.set(u=2.0)
        for k in range(5):
            inst.step(k * 2e-4, 2e-4)
        state = inst.fmu.getFMUState()
        blob = inst.fmu.serializeFMUState(state)
        for k in range(5, 10):
            inst.step(k * 2e-4, 2e-4)
        after = inst.get("theta_true", "omega", "time")
        inst.fmu.setFMUState(state)
        assert inst.get("time") == pytest.approx(1e-3)
        for k in range(5, 10):
            inst.step(k * 2e-4, 2e-4)
        assert inst.get("theta_true", "omega", "time") == after
        restored = inst.fmu.deserializeFMUState(blob)
        inst.fmu.setFMUState(restored)
        for k in range(5, 10):
            inst.step(k * 2e-4, 2e-4)
        assert inst.get("theta_true", "omega", "time") == after
        inst.fmu.freeFMUState(state)
        inst.fmu.freeFMUState(restored)
    finally:
        inst.free()


# ---- FMI 2 and FMI 3 together in one process -------------------------------------------------
def _closed_loop(traj, ctrl, plant, Ts, n):
    """Gauss-Seidel, plant first: the sampled loop of esoservo.verify.plain_loop (delayed=False)."""
    traj.init(shape=1, amplitude=1.0, omega=10.0)
    plant.init()
    ctrl.init(theta_meas=plant.get("theta"), **dict(zip(
        ("x1d", "dx1d", "ddx1d"), traj.get("x1d", "dx1d", "ddx1d"))), Ts=Ts)
    u = [ctrl.get("u")]
    theta = [plant.get("theta_true")]
    for k in range(n):
        t = k * Ts
        plant.set(u=u[-1])
        plant.step(t, Ts)
        traj.step(t, Ts)
        ctrl.set(theta_meas=plant.get("theta"),
                 **dict(zip(("x1d", "dx1d", "ddx1d"), traj.get("x1d", "dx1d", "ddx1d"))))
        ctrl.step(t, Ts)
        u.append(ctrl.get("u"))
        theta.append(plant.get("theta_true"))
    return np.array(u), np.array(theta)


def test_fmi2_and_fmi3_fmus_together_in_one_process(fmus):
    Ts, n = 2e-4, 250
    mixed = (Instance(fmus["Trajectory", 3], "traj3"), Instance(fmus["ESOController", 3], "ctrl3"),
             Instance(fmus["DCMotor", 2], "plant2"))
    other = (Instance(fmus["Trajectory", 2], "traj2"), Instance(fmus["ESOController", 2], "ctrl2"),
             Instance(fmus["DCMotor", 3], "plant3"))
    try:
        u_a, theta_a = _closed_loop(*mixed, Ts, n)
        u_b, theta_b = _closed_loop(*other, Ts, n)
    finally:
        for inst in mixed + other:
            inst.free()
    np.testing.assert_array_equal(u_a, u_b)
    np.testing.assert_array_equal(theta_a, theta_b)
    # the plain loop reads the trajectory at k*Ts, the FMU at (k-1)*Ts + Ts: round-off apart
    plain = run_plain_loop("OFCESO", n * Ts, Ts, trajectory=TrajectorySettings("sine", 1.0, 10.0))
    np.testing.assert_allclose(u_a, plain["u"], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(theta_a, plain["theta_true"], rtol=1e-9, atol=1e-15)
    assert np.max(np.abs(plain["theta_true"])) > 0.1 and np.max(np.abs(u_a)) > 0.1


def test_trajectory_initial_outputs_at_a_nonzero_start_time(fmus):
    """pythonfmu3 0.3.4 drops fmi3EnterInitializationMode's startTime; the C layer hands it to
    the slave, so the first row (read in Initialization Mode) is the sine at startTime too."""
    r2, r3 = _both(fmus, "Trajectory", start_time=1.0, stop_time=1.5, output_interval=0.25,
                   start_values={"shape": 1})
    np.testing.assert_array_equal(r3["x1d"], r2["x1d"])
    np.testing.assert_array_equal(r3["dx1d"], r2["dx1d"])
    assert r3["x1d"][0] == math.sin(1.0) and r3["dx1d"][0] == math.cos(1.0)


@pytest.mark.parametrize("start_time", [-1.0, 10.0, 0.0])
def test_initialization_outputs_follow_start_time_in_every_fmi3_instance(fmus, start_time, tmp_path):
    """Found by the 100,000-call differential run: at startTime -1 the paper's reference read
    in Initialization Mode was x1d(0) = 0.0 from the Python build, x1d(-1) from the native one.
    Two instances of one FMU entered at different start times each get their own."""
    from conftest import Instance3
    from esoservo.trajectory_fmu.trajectory import paper
    folder = extract(str(fmus["Trajectory", 3]), unzipdir=str(tmp_path / "unzipped"))
    a, b = Instance3(folder, unzipdir=folder, name="a"), Instance3(folder, unzipdir=folder, name="b")
    try:
        vr = a.vars["x1d"].valueReference
        a.fmu.enterInitializationMode(startTime=start_time)
        b.fmu.enterInitializationMode(startTime=start_time + 2.0)
        seen = a.fmu.getFloat64([vr])[0], b.fmu.getFloat64([vr])[0]
    finally:
        a.free()
        b.free()
    expected = paper(start_time)[0], paper(start_time + 2.0)[0]   # the default shape: the paper's
    assert seen == expected and expected[0] != expected[1]


def test_fmi3_loaded_first_then_fmi2_in_a_fresh_process(fmus):
    """No build in that process: each FMU's own bundled code is all that runs, and the
    pythonfmu copy that the FMI 3 FMU brings is the one the FMI 2 FMU then finds."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent("""
        import sys
        import numpy as np
        from fmpy import simulate_fmu
        paths = sys.argv[1:]
        runs = [simulate_fmu(p, stop_time=0.01, output_interval=2e-4,
                             start_values={"u": 1.0}) for p in paths]
        assert "pythonfmu" in sys.modules and "resources" in sys.modules["pythonfmu"].__file__
        np.testing.assert_array_equal(runs[0]["theta_true"], runs[1]["theta_true"])
        assert runs[0]["theta_true"][-1] > 1e-3
        print("ok", sys.modules["pythonfmu"].__file__)
    """)
    done = subprocess.run([sys.executable, "-c", script, str(fmus["DCMotor", 3]),
                           str(fmus["DCMotor", 2])], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.startswith("ok")
