"""Tests of the generic co-simulation master (cosim) on tiny pythonfmu FMUs.

The FMUs are built into a temp dir once per session. Each script has its own
module name: pythonfmu FMUs whose scripts share a module name run the first one's
code in one process. Failures are signalled by returning False from do_step (an
exception inside a pythonfmu call destroys the instance).
"""

import csv
import os
import time
import json
import math
import pathlib

import numpy as np
import pytest

from esoservo import cosim
from esoservo.cosim import (ConfigurationError, CosimError, Result, ScenarioError, System, TickGrid,
                   load_scenario, read_csv, run_scenario, simulate)
from esoservo.cosim.fmu import Instance

RAMP = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer, Boolean, String
from pythonfmu.enums import Fmi2Status


class CosimTestRamp(Fmi2Slave):
    """y = slope*time; n = steps done; odd = n is odd; fails (Discard) once time >= fail_at."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.slope = 1.0
        self.fail_at = 1e300
        self.label = "ramp"
        self.t = 0.0
        self.n = 0
        self.odd = False
        self.register_variable(Real("slope", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(String("label", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.slope * self.t))
        self.register_variable(Integer("n", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("odd", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = start_time

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at:
            self.log(f"failing on purpose at t={current_time}", status=Fmi2Status.error)
            return False
        self.t = current_time + step_size
        self.n += 1
        self.odd = self.n % 2 == 1
        return True
'''

INTEGRATOR = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real, Integer, Boolean


class CosimTestIntegrator(Fmi2Slave):
    """x' = u by explicit Euler over each communication step; passes k_in and b_in through."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 0.0
        self.u = 0.0
        self.x = 0.0
        self.k_in = 0
        self.b_in = False
        self.steps = 0
        self.last_t = -1.0
        self.last_h = 0.0
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Integer("k_in", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("k_out", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: self.k_in))
        self.register_variable(Boolean("b_in", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("b_out", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: self.b_in))
        self.register_variable(Integer("steps", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Real("last_t", causality=Fmi2Causality.output))
        self.register_variable(Real("last_h", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x += self.u * step_size
        self.steps += 1
        self.last_t = current_time
        self.last_h = step_size
        return True
'''

GAIN = '''
from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Real


class CosimTestGain(Fmi2Slave):
    """y = k*u with direct feedthrough (y is computed when read)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.k * self.u))

    def do_step(self, current_time, step_size):
        return True
'''

SCRIPTS = {"ramp": ("cosim_test_ramp", RAMP),
           "integrator": ("cosim_test_integrator", INTEGRATOR),
           "gain": ("cosim_test_gain", GAIN)}


def build_all(folder):
    """Build every test FMU into `folder`; returns {key: path of the .fmu}."""
    from pythonfmu.builder import FmuBuilder
    folder = pathlib.Path(folder)
    out = {}
    for key, (module, text) in SCRIPTS.items():
        script = folder / f"{module}.py"
        script.write_text(text)
        out[key] = str(FmuBuilder.build_FMU(script, dest=folder))
    return out


@pytest.fixture(scope="session")
def cosim_fmus(tmp_path_factory):
    return build_all(tmp_path_factory.mktemp("cosim_fmus"))


def ramp_integrator(fmus, **ramp_params):
    s = System()
    s.add("ramp", fmus["ramp"], parameters=ramp_params)
    s.add("integ", fmus["integrator"])
    s.connect("ramp.y", "integ.u")
    return s


# --- tick grid (no FMUs) ----------------------------------------------------------------

def test_tick_grid_500k_steps_end_exactly_on_stop_time():
    g = TickGrid(0.0, 100.0, 2e-4, output_interval=1e-3)
    assert g.n_steps == 500_000
    assert g.time(g.n_steps) == 100.0
    assert g.record_every == 5
    ticks = g.record_ticks()
    assert len(ticks) == 100_001 and ticks[-1] == 500_000
    # no accumulated error: each time comes from its integer tick
    assert g.time(250_000) == 250_000 * 2e-4
    acc = 0.0
    for _ in range(500_000):
        acc += 2e-4
    assert acc != 100.0  # what a float accumulator would have given


def test_tick_grid_nonzero_start_and_last_partial_output_interval():
    g = TickGrid(1.0, 2.0, 0.1, output_interval=0.3)
    assert g.n_steps == 10 and g.time(10) == 2.0 and g.time(0) == 1.0
    assert g.record_ticks() == [0, 3, 6, 9, 10]


@pytest.mark.parametrize("args, words", [
    ((0.0, 1.0, 3e-4, None), "integer multiple"),
    ((0.0, 1.0, 0.0, None), "step_size must be > 0"),
    ((0.0, 1.0, -1e-3, None), "step_size must be > 0"),
    ((0.0, 1.0, 1e-3, 1.5e-3), "output_interval"),
    ((1.0, 1.0, 1e-3, None), "greater than start_time"),
])
def test_tick_grid_impossible_steps(args, words):
    with pytest.raises(ConfigurationError, match=words):
        TickGrid(*args)


# --- algorithms ---------------------------------------------------------------------------

H = 0.25  # dyadic step: all expected values below are exact in binary floating point
N = 8


def test_gauss_seidel_and_jacobi_differ_by_exactly_one_step(cosim_fmus):
    s = ramp_integrator(cosim_fmus)
    gs = simulate(s, N * H, H, record=["ramp.y", "integ.x"])
    ja = simulate(s, N * H, H, record=["ramp.y", "integ.x"], algorithm="jacobi")
    j = np.arange(N + 1)
    assert gs.time.tolist() == (j * H).tolist()
    assert gs["ramp.y"].tolist() == (j * H).tolist()
    # Gauss-Seidel: the integrator sees y(t_{k+1}); Jacobi: y(t_k)
    assert gs["integ.x"].tolist() == (H * H * j * (j + 1) / 2).tolist()
    assert ja["integ.x"].tolist() == (H * H * (j - 1) * j / 2).tolist()
    assert ja["integ.x"][1:].tolist() == gs["integ.x"][:-1].tolist()
    assert gs.metadata["algorithm"] == "gauss-seidel" and ja.metadata["algorithm"] == "jacobi"


def test_gauss_seidel_order_consumer_first_equals_jacobi(cosim_fmus):
    s = ramp_integrator(cosim_fmus)
    gs = simulate(s, N * H, H, record=["integ.x"], order=["integ", "ramp"])
    ja = simulate(s, N * H, H, record=["integ.x"], algorithm="jacobi")
    assert gs["integ.x"].tolist() == ja["integ.x"].tolist()
    assert gs.metadata["order"] == ["integ", "ramp"]


def test_multi_rate_slow_instance_steps_every_second_base_step(cosim_fmus):
    s = System()
    s.add("ramp", cosim_fmus["ramp"])
    s.add("integ", cosim_fmus["integrator"], step_multiple=2)
    s.connect("ramp.y", "integ.u")
    r = simulate(s, N * H, H, record=["ramp.n", "integ.steps", "integ.last_t",
                                      "integ.last_h", "integ.x"])
    j = np.arange(N + 1)
    assert r["ramp.n"].tolist() == j.tolist()
    # integ steps at ticks 0, 2, 4, 6 over 2H; its outputs appear when its step ends
    assert r["integ.steps"].tolist() == (j // 2).tolist()
    assert r["integ.last_h"][2:].tolist() == [2 * H] * (N - 1)
    expect_last_t = [-1.0, -1.0] + [H * (2 * (i // 2) - 2) for i in range(2, N + 1)]
    assert r["integ.last_t"].tolist() == expect_last_t
    # x += u*2H with u = y(t_{k+1}) set at its step start (ramp already stepped: Gauss-Seidel),
    # i.e. the steps at ticks 0, 2, 4 use u = H, 3H, 5H
    expect_x = [0.0, 0.0] + [sum(2 * H * (2 * m + 1) * H for m in range(i // 2))
                             for i in range(2, N + 1)]
    assert r["integ.x"].tolist() == expect_x


def test_multi_rate_jacobi_slow_instance_sees_outputs_of_its_step_start(cosim_fmus):
    s = System()
    s.add("ramp", cosim_fmus["ramp"])
    s.add("integ", cosim_fmus["integrator"], step_multiple=2)
    s.connect("ramp.y", "integ.u")
    r = simulate(s, N * H, H, record=["integ.x", "integ.steps"], algorithm="jacobi")
    # steps at ticks 0, 2, 4, 6 use u = y(t_k) = 0, 2H, 4H, 6H over 2H
    expect_x = [0.0, 0.0] + [sum(2 * H * (2 * m) * H for m in range(i // 2))
                             for i in range(2, N + 1)]
    assert r["integ.x"].tolist() == expect_x
    assert r["integ.steps"].tolist() == [i // 2 for i in range(N + 1)]


def test_multi_rate_step_multiple_must_divide_the_run(cosim_fmus):
    s = System()
    s.add("ramp", cosim_fmus["ramp"], step_multiple=3)
    with pytest.raises(ConfigurationError, match="step_multiple 3 does not divide"):
        simulate(s, N * H, H)


def test_initialization_propagates_through_a_chain_added_backwards(cosim_fmus):
    # integ <- gain <- ramp, added in reverse so each pass moves values one link
    s = System()
    s.add("integ", cosim_fmus["integrator"])
    s.add("gain", cosim_fmus["gain"], parameters={"k": 3.0})
    s.add("ramp", cosim_fmus["ramp"], parameters={"slope": 2.0})
    s.connect("ramp.y", "gain.u")
    s.connect("gain.y", "integ.u")
    r = simulate(s, 2.0, H, start_time=1.0, record=["integ.u", "gain.y", "integ.x"])
    assert r.time[0] == 1.0 and r.time[-1] == 2.0
    assert r["integ.u"][0] == 6.0 and r["gain.y"][0] == 6.0
    # integ steps first (order of adding) and so sees 3*2*t_k
    assert r["integ.x"][1] == 6.0 * H
    assert r.metadata["init_converged"] and r.metadata["init_passes"] >= 2


def test_integer_and_boolean_connections_and_dtypes(cosim_fmus):
    s = ramp_integrator(cosim_fmus)
    s.connect("ramp.n", "integ.k_in")
    s.connect("ramp.odd", "integ.b_in")
    r = simulate(s, N * H, H, record=["integ.k_out", "integ.b_out"])
    assert r.values.dtype["integ.k_out"] == np.int64
    assert r.values.dtype["integ.b_out"] == np.bool_
    assert r["integ.k_out"].tolist() == list(range(N + 1))
    assert r["integ.b_out"].tolist() == [i % 2 == 1 for i in range(N + 1)]


def test_connection_factor_and_offset(cosim_fmus):
    s = System()
    s.add("ramp", cosim_fmus["ramp"])
    s.add("gain", cosim_fmus["gain"])
    s.connect("ramp.y", "gain.u", factor=-2.0, offset=0.5)
    r = simulate(s, N * H, H, record=["gain.u"])
    assert r["gain.u"].tolist() == (-2.0 * np.arange(N + 1) * H + 0.5).tolist()


def test_unconnected_inputs_keep_start_values_and_parameters_apply(cosim_fmus):
    s = System()
    s.add("integ", cosim_fmus["integrator"], parameters={"x0": 1.5, "u": 2.0})
    r = simulate(s, 1.0, H, record=["integ.x", "integ.u"])
    assert r["integ.u"].tolist() == [2.0] * 5
    assert r["integ.x"].tolist() == [1.5 + 2.0 * H * i for i in range(5)]
    assert r.metadata["instances"]["integ"]["parameters"] == {"x0": 1.5, "u": 2.0}


def test_output_interval_records_on_the_interval_and_at_the_end(cosim_fmus):
    s = ramp_integrator(cosim_fmus)
    r = simulate(s, 2.0, H, record=["ramp.n"], output_interval=3 * H)
    assert r.time.tolist() == [0.0, 0.75, 1.5, 2.0]
    assert r["ramp.n"].tolist() == [0, 3, 6, 8]


# --- configuration errors -----------------------------------------------------------------

def test_connection_errors_say_what_exists(cosim_fmus):
    s = System()
    s.add("ramp", cosim_fmus["ramp"])
    s.add("integ", cosim_fmus["integrator"])
    s.add("gain", cosim_fmus["gain"])
    with pytest.raises(ConfigurationError, match=r"unknown instance 'nope'.*\[ramp, integ, gain\]"):
        s.connect("nope.y", "integ.u")
    with pytest.raises(ConfigurationError) as e:
        s.connect("ramp.yy", "integ.u")
    assert "unknown variable 'ramp.yy'" in str(e.value) and "outputs [y, n, odd]" in str(e.value)
    with pytest.raises(ConfigurationError, match="inputs \\[u, k_in, b_in\\]"):
        s.connect("ramp.y", "integ.uu")
    with pytest.raises(ConfigurationError, match="output-to-output"):
        s.connect("ramp.y", "gain.y")
    with pytest.raises(ConfigurationError, match="input-to-input"):
        s.connect("gain.u", "integ.u")
    with pytest.raises(ConfigurationError, match="type mismatch.*Integer.*Real"):
        s.connect("ramp.n", "integ.u")
    with pytest.raises(ConfigurationError, match="factor/offset need Real"):
        s.connect("ramp.n", "integ.k_in", factor=2.0)
    with pytest.raises(ConfigurationError, match="instance.variable"):
        s.connect("ramp", "integ.u")
    s.connect("ramp.y", "integ.u")
    with pytest.raises(ConfigurationError, match="already connected to ramp.y"):
        s.connect("gain.y", "integ.u")


def test_parameter_errors_name_variable_and_accepted_type(cosim_fmus):
    s = System()
    with pytest.raises(ConfigurationError, match=r"ramp.slope: Real variable needs a number.*str 'fast'"):
        s.add("ramp", cosim_fmus["ramp"], parameters={"slope": "fast"})
    s = System()
    with pytest.raises(ConfigurationError, match=r"ramp.label: String variable needs a string"):
        s.add("ramp", cosim_fmus["ramp"], parameters={"label": 3})
    with pytest.raises(ConfigurationError, match=r"ramp.slop: unknown variable; settable .*slope"):
        System().add("ramp", cosim_fmus["ramp"], parameters={"slop": 1.0})
    with pytest.raises(ConfigurationError, match="ramp.y: cannot be set"):
        System().add("ramp", cosim_fmus["ramp"], parameters={"y": 1.0})
    with pytest.raises(ConfigurationError, match="FMU file not found"):
        System().add("x", "/nonexistent/model.fmu")
    with pytest.raises(ConfigurationError, match=r"contains '\.'; accepted: letters, digits"):
        System().add("a.b", cosim_fmus["ramp"])
    s = System()
    s.add("ramp", cosim_fmus["ramp"], parameters={"label": "hello", "slope": 2})
    assert s.instances["ramp"].parameters == {"label": "hello", "slope": 2.0}


def test_simulate_setting_errors(cosim_fmus):
    s = ramp_integrator(cosim_fmus)
    with pytest.raises(ConfigurationError, match="unknown algorithm"):
        simulate(s, 1.0, H, algorithm="newton")
    with pytest.raises(ConfigurationError, match=r"missing \['integ'\]"):
        simulate(s, 1.0, H, order=["ramp"])
    with pytest.raises(ConfigurationError, match=r"unknown \['x'\]"):
        simulate(s, 1.0, H, order=["ramp", "integ", "x"])
    with pytest.raises(ConfigurationError, match="unknown variable 'integ.z'"):
        simulate(s, 1.0, H, record=["integ.z"])
    with pytest.raises(ConfigurationError, match="integer multiple"):
        simulate(s, 1.0, 0.3)
    with pytest.raises(ConfigurationError, match="String"):
        simulate(s, 1.0, H, record=["ramp.label"])


# --- failures -----------------------------------------------------------------------------

def test_failure_keeps_partial_result_and_explains(cosim_fmus):
    s = ramp_integrator(cosim_fmus, fail_at=0.45)
    with pytest.raises(CosimError) as e:
        simulate(s, 1.0, 0.1, record=["ramp.y", "integ.x"])
    err = e.value
    assert err.instance == "ramp" and err.call == "fmi2DoStep"
    assert err.time == pytest.approx(0.5)
    assert any("failing on purpose" in m for m in err.log)
    msg = str(err)
    assert "ramp" in msg and "fmi2DoStep" in msg and "Discard" in msg and "failing on purpose" in msg
    r = err.result
    assert isinstance(r, Result) and not r.completed
    assert r.time.tolist() == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert r["ramp.y"][-1] == pytest.approx(0.5)
    assert r.metadata["completed"] is False and "fmi2DoStep" in r.metadata["error"]
    assert r.metadata["completed_steps"] == 5
    # every instance was freed: the same FMUs run again in this process
    ok = simulate(ramp_integrator(cosim_fmus), 1.0, 0.1, record=["integ.x"])
    assert ok.completed and len(ok) == 11


def test_keyboard_interrupt_keeps_partial_result(cosim_fmus, monkeypatch):
    import esoservo.cosim.master as master
    from esoservo.cosim import observers
    monkeypatch.setattr(master, "_CHUNK", 4)
    calls = []

    def interrupt(self, k, t, done=False):
        calls.append(k)
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(observers.Progress, "update", interrupt)
    with pytest.raises(KeyboardInterrupt) as e:
        simulate(ramp_integrator(cosim_fmus), 100 * H, H, record=["ramp.n"])
    r = e.value.result
    assert r["ramp.n"].tolist() == list(range(9)) and not r.completed
    assert "KeyboardInterrupt" in r.metadata["error"]


def test_instance_get_set_state_and_errors(cosim_fmus):
    with Instance("integ", cosim_fmus["integrator"]) as inst:
        inst.instantiate()
        inst.setup(0.0, 1.0)
        inst.apply({"x0": 1.0})
        inst.enter_initialization()
        inst.exit_initialization()
        inst.set("u", 2.0)
        inst.do_step(0.0, 0.5)
        state = inst.get_state()
        inst.do_step(0.5, 0.5)
        assert inst.get("x") == 3.0
        inst.set_state(state)
        assert inst.get("x") == 2.0
        inst.free_state(state)
        inst.set("k_in", 7)
        inst.set("b_in", True)
        assert inst.get("k_out") == 7 and inst.get("b_out") is True
        with pytest.raises(ConfigurationError, match="unknown variable 'nope'"):
            inst.get("nope")
        inst.terminate()


# --- results ------------------------------------------------------------------------------

def test_csv_round_trip_full_precision(cosim_fmus, tmp_path):
    s = ramp_integrator(cosim_fmus, slope=1 / 3)
    s.connect("ramp.n", "integ.k_in")
    r = simulate(s, 1.0, 0.1, record=["ramp.y", "integ.x", "integ.k_out"])
    path = tmp_path / "result.csv"
    r.to_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0] == '"time","ramp.y","integ.x","integ.k_out"'
    assert lines[1].split(",")[0] == "0.0"
    back = read_csv(path)
    assert back.names == r.names
    for name in ["time"] + r.names:
        assert back[name].tolist() == r[name].tolist()  # bit-exact
    assert back.values.dtype["integ.k_out"] == np.int64
    with open(path, newline="") as f:
        assert next(csv.reader(f)) == ["time", "ramp.y", "integ.x", "integ.k_out"]


def test_metadata_json(cosim_fmus, tmp_path):
    r = simulate(ramp_integrator(cosim_fmus, slope=2.0), 1.0, H, record=["integ.x"],
                 metadata={"note": "x"})
    r.write_json(tmp_path / "run.json")
    m = json.loads((tmp_path / "run.json").read_text())
    ramp = m["instances"]["ramp"]
    assert ramp["fmi_version"] == "2.0" and ramp["guid"] and ramp["fmu"].endswith(".fmu")
    assert ramp["parameters"] == {"slope": 2.0}
    assert m["step_size"] == H and m["stop_time"] == 1.0 and m["algorithm"] == "gauss-seidel"
    assert m["order"] == ["ramp", "integ"] and m["completed"] is True and m["error"] is None
    assert m["wall_time_s"] > 0 and m["us_per_step"] > 0 and m["note"] == "x"
    assert m["connections"] == [{"from": "ramp.y", "to": "integ.u", "factor": 1.0, "offset": 0.0}]
    with pytest.raises(KeyError, match="not recorded"):
        r["ramp.y"]


# --- scenarios ----------------------------------------------------------------------------

SCENARIO = """
description = "ramp into integrator"
[simulation]
start_time = 0.0
stop_time = 2.0
step_size = 0.25
algorithm = "gauss-seidel"
order = ["ramp", "integ"]
output_interval = 0.5
record = ["ramp.y", "integ.x"]

[instances.ramp]
fmu = "fmus/RAMP"
[instances.ramp.parameters]
slope = 2

[instances.integ]
fmu = "fmus/INTEG"
step_multiple = 1

[[connections]]
from = "ramp.y"
to = "integ.u"
factor = 0.5
"""


@pytest.fixture
def scenario_file(cosim_fmus, tmp_path):
    fmu_dir = tmp_path / "fmus"
    fmu_dir.mkdir()
    for key in ("ramp", "integrator"):
        (fmu_dir / pathlib.Path(cosim_fmus[key]).name).write_bytes(
            pathlib.Path(cosim_fmus[key]).read_bytes())
    text = (SCENARIO.replace("RAMP", pathlib.Path(cosim_fmus["ramp"]).name)
            .replace("INTEG", pathlib.Path(cosim_fmus["integrator"]).name))
    path = tmp_path / "scen" / "case.toml"
    path.parent.mkdir()
    path.write_text(text.replace('"fmus/', '"../fmus/'))
    return path


def test_scenario_load_and_run_writes_outputs(scenario_file, tmp_path):
    sc = load_scenario(scenario_file)
    assert sc.description == "ramp into integrator"
    assert sc.settings["record"] == ["ramp.y", "integ.x"]
    out = tmp_path / "out"
    r = run_scenario(sc, out_dir=out, progress=False)
    j = np.arange(9)
    # u = 0.5 * 2 t_{k+1}, so x = H^2 j(j+1)/2 at the 0.5 s output points
    assert r.time.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert r["integ.x"].tolist() == (H * H * j * (j + 1) / 2)[::2].tolist()
    back = read_csv(out / "result.csv")
    assert back["integ.x"].tolist() == r["integ.x"].tolist()
    meta = json.loads((out / "run.json").read_text())
    assert meta["description"] == "ramp into integrator" and meta["completed"]


def test_scenario_overrides_are_converted(scenario_file):
    sc = load_scenario(scenario_file, overrides={"ramp.slope": "4", "simulation.stop_time": "1.0",
                                                  "simulation.algorithm": "jacobi",
                                                  "ramp.label": "abc"})
    assert sc.system.instances["ramp"].parameters == {"slope": 4.0, "label": "abc"}
    assert sc.settings["stop_time"] == 1.0 and sc.settings["algorithm"] == "jacobi"
    r = run_scenario(sc, progress=False)
    assert r.time[-1] == 1.0 and r.metadata["algorithm"] == "jacobi"


def test_scenario_failure_writes_partial_outputs(scenario_file, tmp_path):
    sc = load_scenario(scenario_file, overrides={"ramp.fail_at": "0.9"})
    out = tmp_path / "failed"
    with pytest.raises(CosimError):
        run_scenario(sc, out_dir=out, progress=False)
    back = read_csv(out / "result.csv")
    assert back.time.tolist() == [0.0, 0.5, 1.0]  # the step from t=1.0 failed
    meta = json.loads((out / "run.json").read_text())
    assert meta["completed"] is False and "Discard" in meta["error"]


@pytest.mark.parametrize("edit, words", [
    (("fmus/INTEG", "fmus/Missing.fmu"), r"instances.integ.fmu: FMU file not found"),
    (('to = "integ.u"', 'to = "integ.w"'), r"connections\[0\]: unknown variable 'integ.w'.*inputs \[u"),
    (("slope = 2", 'slope = "steep"'), r"instances.ramp.parameters.slope: .*Real variable needs a number"),
    (("step_size = 0.25", "step_size = 0.3"), r"simulation: .*integer multiple"),
    (("output_interval = 0.5", "output_intervall = 0.5"),
     r"simulation: unknown key 'output_intervall'; accepted: .*output_interval"),
    (("step_multiple = 1", "step_multiple = 1\nsolver = 2"), r"instances.integ: unknown key 'solver'"),
    (("factor = 0.5", "factor = 0.5\ngain = 1"), r"connections\[0\]: unknown key 'gain'"),
    (('record = ["ramp.y", "integ.x"]', 'record = ["ramp.q"]'), r"simulation.record: unknown variable"),
    (('order = ["ramp", "integ"]', 'order = ["ramp"]'), r"simulation.order: .*missing"),
])
def test_scenario_errors_are_one_clear_line(scenario_file, edit, words):
    text = scenario_file.read_text()
    old, new = edit
    if old.startswith("fmus/"):
        old = "fmus/" + [x for x in text.split('"') if x.endswith("Integrator.fmu")][0].split("/")[-1]
    assert old in text
    scenario_file.write_text(text.replace(old, new))
    with pytest.raises(ScenarioError, match=words) as e:
        load_scenario(scenario_file)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(scenario_file))


@pytest.mark.parametrize("over, words", [
    ({"ramp.slope": "steep"}, r"override ramp.slope: .*Real variable needs a number.*got 'steep'"),
    ({"ramp.nope": "1"}, r"override ramp.nope: unknown variable"),
    ({"simulation.stop": "1"}, r"override simulation.stop: unknown key"),
    ({"simulation.step_size": "0.3"}, r"integer multiple"),
])
def test_scenario_override_errors(scenario_file, over, words):
    with pytest.raises(ScenarioError, match=words) as e:
        load_scenario(scenario_file, overrides=over)
    assert "\n" not in str(e.value)


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario(tmp_path / "none.toml")


# --- FMI 3.0 (pythonfmu3, when installed) ---------------------------------------------------

RAMP3 = '''
from pythonfmu3 import Fmi3Slave
from pythonfmu3.enums import Fmi3Causality, Fmi3Variability, Fmi3Status
from pythonfmu3.variables import Float64, Int32


class CosimTestRamp3(Fmi3Slave):
    """FMI 3 twin of CosimTestRamp: y = time after each step, n = steps; fails at fail_at."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.y = 0.0
        self.n = 0
        self.fail_at = 1e300
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("fail_at", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.tunable))
        self.register_variable(Float64("y", causality=Fmi3Causality.output))
        self.register_variable(Int32("n", causality=Fmi3Causality.output,
                                     variability=Fmi3Variability.discrete))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at:
            self.log("ramp3 failing on purpose", status=Fmi3Status.error)
            return False
        self.y = current_time + step_size
        self.n += 1
        return True
'''

INTEGRATOR3 = '''
from pythonfmu3 import Fmi3Slave
from pythonfmu3.enums import Fmi3Causality, Fmi3Variability
from pythonfmu3.variables import Float64, Int32


class CosimTestIntegrator3(Fmi3Slave):
    """FMI 3 twin of CosimTestIntegrator: x += u*h; k_out = k_in."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.u = 0.0
        self.x = 0.0
        self.k_in = 0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("u", causality=Fmi3Causality.input))
        self.register_variable(Float64("x", causality=Fmi3Causality.output))
        self.register_variable(Int32("k_in", causality=Fmi3Causality.input,
                                     variability=Fmi3Variability.discrete))
        self.register_variable(Int32("k_out", causality=Fmi3Causality.output,
                                     variability=Fmi3Variability.discrete,
                                     getter=lambda: self.k_in))

    def do_step(self, current_time, step_size):
        self.x += self.u * step_size
        return True
'''


@pytest.fixture(scope="session")
def cosim_fmus3(tmp_path_factory):
    pytest.importorskip("pythonfmu3", reason="pythonfmu3 not installed: no FMI 3.0 test FMUs")
    from pythonfmu3.builder import FmuBuilder
    folder = tmp_path_factory.mktemp("cosim_fmus3")
    out = {}
    for key, module, text in (("ramp3", "cosim_test_ramp3", RAMP3),
                              ("integrator3", "cosim_test_integrator3", INTEGRATOR3)):
        script = folder / f"{module}.py"
        script.write_text(text)
        out[key] = str(FmuBuilder.build_FMU(script, dest=folder))
    return out


def test_fmi3_and_fmi2_instances_in_one_system(cosim_fmus, cosim_fmus3):
    s = System()
    s.add("ramp3", cosim_fmus3["ramp3"])
    s.add("integ3", cosim_fmus3["integrator3"])
    s.add("ramp2", cosim_fmus["ramp"])
    s.add("integ2", cosim_fmus["integrator"])
    s.connect("ramp2.y", "integ3.u")     # FMI 2 Real -> FMI 3 Float64
    s.connect("ramp3.y", "integ2.u")     # FMI 3 Float64 -> FMI 2 Real
    s.connect("ramp2.n", "integ3.k_in")  # Integer -> Int32
    r = simulate(s, N * H, H, record=["integ3.x", "integ2.x", "integ3.k_out", "ramp3.n"],
                 order=["ramp3", "ramp2", "integ3", "integ2"])
    j = np.arange(N + 1)
    expect = (H * H * j * (j + 1) / 2).tolist()
    assert r["integ3.x"].tolist() == expect and r["integ2.x"].tolist() == expect
    assert r["integ3.k_out"].tolist() == j.tolist() and r["ramp3.n"].tolist() == j.tolist()
    assert r.metadata["instances"]["ramp3"]["fmi_version"].startswith("3")


def test_fmi3_failure_keeps_partial_result(cosim_fmus3):
    s = System()
    s.add("ramp3", cosim_fmus3["ramp3"], parameters={"fail_at": 0.6})
    with pytest.raises(CosimError) as e:
        simulate(s, N * H, H, record=["ramp3.y"])
    assert e.value.instance == "ramp3" and e.value.call == "fmi3DoStep"
    assert e.value.time == 0.75
    assert any("ramp3 failing on purpose" in m for m in e.value.log)
    assert e.value.result["ramp3.y"].tolist() == [0.0, 0.25, 0.5, 0.75]


def test_progress_bar_goes_to_stderr_only_when_asked(cosim_fmus, capsys):
    s = ramp_integrator(cosim_fmus)
    simulate(s, 1.0, H, progress=True)
    err = capsys.readouterr().err
    assert "cosim [" in err and "100.0%" in err
    simulate(s, 1.0, H)  # auto: stderr is not a TTY under pytest
    simulate(s, 1.0, H, progress=False)
    assert capsys.readouterr().err == ""


def test_command_line_runs_a_scenario(scenario_file, tmp_path, capsys):
    from esoservo.cosim.__main__ import main
    out = tmp_path / "cli"
    assert main([str(scenario_file), "--out", str(out), "--set", "ramp.slope=4",
                 "--set", "simulation.stop_time=1.0", "--no-progress"]) == 0
    assert "us per macro step" in capsys.readouterr().out
    r = read_csv(out / "result.csv")
    assert r.time[-1] == 1.0
    assert json.loads((out / "run.json").read_text())["instances"]["ramp"]["parameters"] == {"slope": 4.0}
    assert main([str(scenario_file), "--set", "ramp.slope=steep"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "ramp.slope" in err
    assert main([str(scenario_file), "--set", "ramp.fail_at=0.5", "--out", str(out)]) == 1
    assert read_csv(out / "result.csv").time.tolist() == [0.0, 0.5]


def test_two_instances_of_one_fmu_are_independent(cosim_fmus):
    s = System()
    s.add("ramp", cosim_fmus["ramp"])
    s.add("a", cosim_fmus["integrator"], parameters={"x0": 1.0})
    s.add("b", cosim_fmus["integrator"], parameters={"x0": 3.0})
    s.connect("ramp.y", "a.u")
    s.connect("ramp.y", "b.u", factor=2.0)
    r = simulate(s, N * H, H, record=["a.x", "b.x"])
    j = np.arange(N + 1)
    ramp_int = H * H * j * (j + 1) / 2
    assert r["a.x"].tolist() == (1.0 + ramp_int).tolist()
    assert r["b.x"].tolist() == (3.0 + 2 * ramp_int).tolist()


# --- streaming, signals, limits (cosim.interrupt, sinks, keep) -------------------------------

class _Blocks:
    """A sink that keeps copies of the blocks it is given, and can act on the n-th one."""

    def __init__(self, on_block=None):
        self.blocks, self.on_block = [], on_block

    def open(self, columns, kinds):
        self.columns, self.kinds = columns, kinds

    def write(self, block):
        self.blocks.append(block.copy())
        if self.on_block:
            self.on_block(len(self.blocks))


def test_streamed_csv_equals_the_in_memory_result_and_keep_false_keeps_no_rows(cosim_fmus, tmp_path,
                                                                             monkeypatch):
    from esoservo.cosim import recorder
    monkeypatch.setattr(recorder.Recorder, "BLOCK_ROWS", 7)     # many blocks, a partial last one
    record = ["ramp.y", "ramp.n", "ramp.odd", "integ.x"]
    full = simulate(ramp_integrator(cosim_fmus, slope=0.3), 100 * H, H, record=record)
    full.to_csv(tmp_path / "memory.csv")
    sink = cosim.result.CsvSink(tmp_path / "streamed.csv")
    blocks = _Blocks()
    flat = simulate(ramp_integrator(cosim_fmus, slope=0.3), 100 * H, H, record=record,
                    sinks=[sink, blocks], keep=False)
    info = sink.finish()
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "memory.csv").read_bytes()
    assert info["rows"] == 101 and len(flat) == 0 and flat.metadata["recorded_rows"] == 101
    assert [len(b) for b in blocks.blocks] == [7] * 14 + [3]
    assert blocks.kinds == ["f", "f", "i", "b", "f"]
    assert np.concatenate(blocks.blocks)[:, 2].tolist() == full["ramp.n"].tolist()
    assert sorted(os.listdir(tmp_path)) == ["memory.csv", "streamed.csv"]   # no .part left


def test_a_signal_stops_the_run_between_chunks_and_the_handlers_come_back(cosim_fmus, monkeypatch):
    import signal
    import esoservo.cosim.master as master
    from esoservo.cosim import recorder
    monkeypatch.setattr(master, "_CHUNK", 10)
    monkeypatch.setattr(recorder.Recorder, "BLOCK_ROWS", 5)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    # the signal arrives in the middle of a chunk (while rows are handed out, rows 11..15)
    sink = _Blocks(lambda n: n == 3 and os.kill(os.getpid(), signal.SIGTERM))
    with pytest.raises(cosim.Interrupted) as e:
        simulate(ramp_integrator(cosim_fmus), 100 * H, H, record=["ramp.n"], sinks=[sink])
    stop = e.value
    assert stop.signum == signal.SIGTERM and stop.exit_code == 143
    assert stop.time == pytest.approx(20 * H)          # the end of that chunk, not inside it
    assert "interrupted at t = " in str(stop)
    r = stop.result
    assert r["ramp.n"].tolist() == list(range(21)) and not r.completed
    assert r.metadata["completed_steps"] == 20
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    assert cosim.interrupt.pending() is None
    again = simulate(ramp_integrator(cosim_fmus), 10 * H, H, record=["ramp.n"])
    assert again.completed    # the signal did not outlive its run


def test_time_limit_stops_with_the_partial_result(cosim_fmus, monkeypatch):
    import esoservo.cosim.master as master
    from esoservo.cosim import recorder
    monkeypatch.setattr(master, "_CHUNK", 10)
    slow = _Blocks(lambda n: time.sleep(0.05))
    monkeypatch.setattr(recorder.Recorder, "BLOCK_ROWS", 1)
    with pytest.raises(cosim.TimeLimitExceeded) as e:
        simulate(ramp_integrator(cosim_fmus), 1000 * H, H, record=["ramp.n"], sinks=[slow],
                 time_limit=0.2)
    r = e.value.result
    assert 1 < len(r) < 1001 and not r.completed and "time limit" in r.metadata["error"]
    assert r["ramp.n"][-1] == len(r) - 1
    with pytest.raises(ConfigurationError, match="time_limit"):
        simulate(ramp_integrator(cosim_fmus), 10 * H, H, time_limit=-1)


@pytest.mark.parametrize("args,words", [
    ((-1e308, 1.0, 1e-3), "2**53 steps"),
    ((0.0, 1e308, 1e-3), "2**53 steps"),
    ((1e12, 1e12 + 1.0, 1e-6), "resolution"),
    ((0.0, 1e6, 1e-12), "2**53 steps"),
])
def test_tick_grid_refuses_what_a_double_cannot_count(args, words):
    with pytest.raises(ConfigurationError, match=words.replace("*", r"\*")) as e:
        TickGrid(*args)
    assert "\n" not in str(e.value)


def test_a_recording_that_cannot_fit_in_memory_is_refused_before_loading(cosim_fmus, monkeypatch):
    import esoservo.cosim.master as master
    from esoservo.cosim import recorder
    monkeypatch.setattr(recorder, "available_memory", lambda: 10_000_000)   # 10 MB
    loaded = []
    monkeypatch.setattr(master.Instance, "instantiate", lambda self: loaded.append(self))
    with pytest.raises(ConfigurationError, match=r"1,000,001 rows x 2 columns.*32 MB.*10 MB"):
        simulate(ramp_integrator(cosim_fmus), 1e6 * H, H, record=["ramp.n"])
    assert loaded == []
    rows, cols, csv_bytes, memory = recorder.output_size(TickGrid(0, 1e6 * H, H), ["f", "i"])
    assert (rows, cols, memory) == (1_000_001, 2, 32_000_032)
