"""Scenario files (esoservo/cosim/scenario.py) pinned where mutation testing
(benchmarks/mutation.py) found them loose: each mistake's exact line (the file, the key, what is
wrong, what is accepted: the one-line rule of bad input), every mistake of a file at once and
nothing reported twice, `extends` (tables merged key by key, paths of a base made absolute, the
chain's limits), an SSP included, and run_scenario's files (the result and run.json, complete or
not) against what the format documents (the module's docstring, README "Scenario files").
In process and fast: our FMUs are built once per test session (test_mutants_loader.our_fmus)."""
import csv
import json
import os

import numpy as np
import pytest

from conftest import SCENARIOS
from esoservo.cosim import CosimError, ConfigurationError, ScenarioError, load_scenario
from esoservo.cosim import scenario as sc
from esoservo.cosim.outdir import OutputError
from test_mutants_loader import our_fmus

CASE1 = (SCENARIOS / "case1_ofceso.toml").read_text()
TOP = "connections, description, extends, instances, limits, metrics, signals, simulation, spec, ssp"
INSTANCE = "fmu, interface, max_step, parameters, relative_tolerance, step_multiple"


@pytest.fixture(scope="module")
def ours(request):
    return our_fmus(request)


@pytest.fixture
def case1(ours):
    """The paper's case 1 with our FMUs by absolute paths."""
    return CASE1.replace("../fmus/", f"{ours}/")


@pytest.fixture
def motor(ours):
    """The motor alone, fed 1 V by an inline signal: 10 steps of 1 ms."""
    return (f'[simulation]\nstop_time = 0.01\nstep_size = 1e-3\nrecord = ["plant.omega", "plant.u"]\n'
            f'[signals.volt]\ntime = [0.0, 1.0]\nv = [1.0, 1.0]\n[instances.plant]\nfmu = "{ours}/DCMotor.fmu"\n'
            '[[connections]]\nfrom = "volt.v"\nto = "plant.u"\n')


def mistakes(path, *args, **kw):
    """The lines of the ScenarioError, each without its "<file>: " (checked to be there)."""
    with pytest.raises(ScenarioError) as e:
        load_scenario(path, *args, **kw)
    lines = str(e.value).split("\n")
    assert all(line.startswith(f"{path}: ") for line in lines), lines
    assert len(set(lines)) == len(lines), lines    # nothing said twice
    return [line[len(f"{path}: "):] for line in lines]


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ---- keys and tables ------------------------------------------------------------------------------
def test_unknown_keys_with_the_accepted_and_the_closest(tmp_path, case1):
    text = 'descriptio = "x"\nzzz = 1\n' + case1.replace("start_time = 0.0", "start_tim = 0.0").replace(
        '[instances.plant]\n', '[instances.plant]\nfmuu = 1\n').replace(
        'from = "plant.theta"', 'from = "plant.theta"\nfactr = 2.0')
    assert mistakes(write(tmp_path, text)) == [
        f"(top level): unknown key 'descriptio'; accepted: {TOP}; did you mean description?",
        "simulation: unknown key 'start_tim'; accepted: algorithm, order, output_interval, record, start_time, "
        "step_size, stop_time; did you mean start_time, stop_time?",
        f"instances.plant: unknown key 'fmuu'; accepted: {INSTANCE}; did you mean fmu?",
        "connections[3]: unknown key 'factr'; accepted: factor, from, offset, to; did you mean factor?"]
    # (one line per table: its first unknown key)
    # a long key is cut: the line stays short
    long = "k" * 50
    assert mistakes(write(tmp_path, f"{long} = 1\n" + case1)) == [
        f"(top level): unknown key '{'k' * 30}...(50 characters)'; accepted: {TOP}"]


def test_tables_of_the_wrong_type(tmp_path, case1):
    head, rest = case1.split("[simulation]", 1)
    text = head + "signals = 3\nlimits = 3\nspec = 3\n[simulation]" + rest
    assert mistakes(write(tmp_path, text)) == [
        "signals: must be tables [signals.NAME]",
        'limits: must be a table "instance.variable" = [low, high]',
        "spec: must be a table [spec]"]
    assert mistakes(write(tmp_path, "simulation = 3\ninstances = 3\nconnections = 3\n")) == [
        "simulation: must be a table [simulation]",
        'instances: needs at least one [instances.NAME] table with fmu = "..."',
        "connections: must be an array of tables [[connections]]",
        "simulation.stop_time: missing (a number, seconds)", "simulation.step_size: missing (a number, seconds)"]
    lines = mistakes(write(tmp_path, '[simulation]\nstop_time = 1.0\nstep_size = 0.1\n'))
    assert lines == ['instances: needs at least one [instances.NAME] table with fmu = "..."']
    lines = mistakes(write(tmp_path, '[simulation]\nstop_time = 1.0\nstep_size = 0.1\n[instances]\n'))
    assert lines == ['instances: needs at least one [instances.NAME] table with fmu = "..."']


def test_each_instance_mistake(tmp_path, case1, ours):
    cases = [
        (case1.replace('[instances.plant]\nfmu = "' + f"{ours}/DCMotor.fmu" + '"', "[instances]\nplant = 3")
         .replace("[instances.plant.parameters]\nf_const = 1.0", ""), "instances.plant: must be a table"),
        (case1.replace(f'fmu = "{ours}/DCMotor.fmu"', "fmu = 3"),
         "instances.plant.fmu: missing: path of the FMU file, relative to the scenario file"),
        (case1.replace(f'fmu = "{ours}/DCMotor.fmu"', ""),
         "instances.plant.fmu: missing: path of the FMU file, relative to the scenario file"),
        (case1.replace(f"{ours}/DCMotor.fmu", "nowhere/DCMotor.fmu"),
         f"instances.plant.fmu: FMU file not found: {tmp_path / 'nowhere' / 'DCMotor.fmu'}"),
        (case1.replace("[instances.plant.parameters]\nf_const = 1.0", 'interface = 3'),
         "instances.plant.interface: needs \"cs\" or \"me\", got 3"),
        (case1.replace("[instances.plant.parameters]\nf_const = 1.0", 'interface = "xx"'),
         "instances.plant: instance 'plant': interface 'xx' is not one of 'cs', 'me'; its FMU offers "
         "CoSimulation and ModelExchange"),
        (case1.replace("[instances.plant.parameters]\nf_const = 1.0", 'step_multiple = 0'),
         None),
        (case1.replace("[instances.plant.parameters]\nf_const = 1.0", 'max_step = -1.0'),
         "instances.plant: instance 'plant': max_step = -1.0; accepted: a number of seconds > 0"),
        (case1.replace("[instances.plant.parameters]\nf_const = 1.0", 'relative_tolerance = 1.0'),
         "instances.plant: instance 'plant': relative_tolerance = 1.0; accepted: a number in (0, 1)"),
    ]
    for text, line in cases:
        lines = mistakes(write(tmp_path, text))
        if line is None:
            assert len(lines) == 1 and lines[0].startswith("instances.plant: "), lines
        else:
            assert lines == [line], text
    # the parameters: each wrong one is a line
    text = case1.replace("f_const = 1.0", 'f_const = "a"\nmass = 1.0\nm = 0.03')
    lines = mistakes(write(tmp_path, text))
    assert lines[0] == "instances.plant.parameters.f_const: plant.f_const: Real variable needs a number (float or " \
                       "int), got str 'a'"
    assert lines[1].startswith("instances.plant.parameters.mass: plant.mass: unknown variable; settable variables")
    assert len(lines) == 2
    head, rest = case1.split("[instances.plant.parameters]\nf_const = 1.0", 1)
    assert mistakes(write(tmp_path, head + "parameters = 3" + rest)) == [
        "instances.plant.parameters: must be a table of variable = value"]


def test_an_instance_and_its_settings(tmp_path, case1, ours):
    s = load_scenario(write(tmp_path, case1.replace(
        "[instances.plant.parameters]", 'step_multiple = 2\ninterface = "me"\nrelative_tolerance = 1e-6\n'
                                        "max_step = 1e-4\n[instances.plant.parameters]")))
    plant = s.system.instances["plant"]
    assert (plant.step_multiple, plant.interface, plant.relative_tolerance, plant.max_step) == (2, "me", 1e-6, 1e-4)
    assert plant.parameters == {"f_const": 1.0} and plant.fmu_path == f"{ours}/DCMotor.fmu"
    other = s.system.instances["controller"]
    assert (other.step_multiple, other.interface, other.relative_tolerance, other.max_step) == (1, "cs", None, None)
    assert list(s.system.instances) == ["reference", "plant", "controller"]
    # an FMU path is relative to the scenario's folder
    (tmp_path / "sub").mkdir()
    os.symlink(f"{ours}/DCMotor.fmu", tmp_path / "DCMotor.fmu")
    s = load_scenario(write(tmp_path, case1.replace(f"{ours}/DCMotor.fmu", "../DCMotor.fmu"), "sub/s.toml"))
    assert s.system.instances["plant"].fmu_path == str(tmp_path / "DCMotor.fmu")


def test_locate_fmu_maps_each_resolved_path(tmp_path, case1, ours):
    asked = []

    def locate(path):
        asked.append(path)
        return path.replace("/elsewhere/", f"{ours}/")
    s = load_scenario(write(tmp_path, case1.replace(f"{ours}/", "/elsewhere/")), locate_fmu=locate)
    assert asked == ["/elsewhere/Trajectory.fmu", "/elsewhere/DCMotor.fmu", "/elsewhere/ESOController.fmu"]
    assert s.system.instances["plant"].fmu_path == f"{ours}/DCMotor.fmu"
    assert mistakes(write(tmp_path, case1), locate_fmu=lambda p: p + "x")[0] == \
        f"instances.reference.fmu: FMU file not found: {ours}/Trajectory.fmux"


def test_a_broken_instance_is_reported_once(tmp_path, case1, ours):
    """What refers to an instance that could not be added is not checked (its mistake is
    reported already), nor, once one failed, a name of no known instance."""
    text = case1.replace(f"{ours}/DCMotor.fmu", f"{ours}/Nope.fmu") + (
        '[[connections]]\nfrom = "plant.nothing"\nto = "ghost.u"\n[limits]\n"plant.theta" = [0.0]\n'
        '"ghost.x" = [0.0]\n[metrics]\nerror = "plant.nothing"\n')
    assert mistakes(write(tmp_path, text)) == [f"instances.plant.fmu: FMU file not found: {ours}/Nope.fmu"]
    # without a broken instance, those are all mistakes
    text = case1 + ('[[connections]]\nfrom = "plant.nothing"\nto = "ghost.u"\n[limits]\n"plant.theta" = [0.0]\n'
                    '[metrics]\nerror = "plant.nothing"\n')
    lines = mistakes(write(tmp_path, text))
    assert [line.split(":")[0] for line in lines] == ["connections[5]", "limits", "metrics.error"], lines


# ---- connections, limits, metrics, [spec] ----------------------------------------------------------
def test_connections(tmp_path, case1):
    s = load_scenario(write(tmp_path, case1))
    assert [(c.src, c.dst, c.factor, c.offset) for c in s.system.connections][3:] == [
        ("plant.theta", "controller.theta_meas", 1.0, 0.0), ("controller.u", "plant.u", 1.0, 0.0)]
    s = load_scenario(write(tmp_path, case1.replace('to = "plant.u"', 'to = "plant.u"\nfactor = 2.5\noffset = -1.0')))
    c = s.system.connections[-1]
    assert (c.factor, c.offset) == (2.5, -1.0)
    cases = [("connections = [1]\n", "connections[0]: must be a table with from/to"),
             ('[[connections]]\nto = "plant.u"\n', 'connections[0].from: missing: "instance.variable"'),
             ('[[connections]]\nfrom = "plant.theta"\nto = 3\n', 'connections[0].to: missing: "instance.variable"')]
    base = case1.split("[[connections]]")[0]
    for extra, line in cases:
        text = extra + base if not extra.startswith("[[") else base + extra
        assert mistakes(write(tmp_path, text)) == [line], text
    line = mistakes(write(tmp_path, base + '[[connections]]\nfrom = "plant.u"\nto = "controller.x1d"\n'))
    assert line == ["connections[0]: connection plant.u -> controller.x1d: plant.u is input, not an output "
                    "(input-to-input); " + line[0].split("(input-to-input); ")[1]]


def test_limits_and_metrics_go_into_the_settings(tmp_path, case1):
    s = load_scenario(write(tmp_path, case1))
    assert "limits" not in s.settings and s.metrics is None and s.tables == {}
    assert s.description == "Case 1, OFCESO"
    s = load_scenario(write(tmp_path, case1 + '[limits]\n"plant.omega" = [-10.0, 10.0]\n'
                                               '[metrics]\nerror = ["reference.x1d", "plant.theta"]\ninput = "plant.u"\n'
                                               '[spec]\nmax_error = 1.0\n'))
    assert s.settings["limits"] == {"plant.omega": (-10.0, 10.0)}
    assert s.metrics == {"error": ["reference.x1d", "plant.theta"], "input": "plant.u", "after": 5.0, "last": 10.0}
    # the metrics' variables are recorded, once each, after the scenario's own record
    record = s.settings["record"]
    assert record[:9] == ["reference.x1d", "reference.dx1d", "plant.theta", "plant.theta_true", "plant.omega",
                          "controller.u", "controller.z1", "controller.beta_hat", "controller.xhat3"]
    assert record[9:] == ["plant.u"]
    assert s.tables == {"spec": {"max_error": 1.0}}
    # without a record in [simulation]: the metrics' ones only
    text = case1.split("record = [")[0] + case1.split('"controller.xhat3",\n]\n')[1]
    s = load_scenario(write(tmp_path, text + '[metrics]\nerror = "plant.theta"\n'))
    assert s.settings["record"] == ["plant.theta"]
    s = load_scenario(write(tmp_path, text))
    assert "record" not in s.settings


def test_overrides(tmp_path, case1):
    s = load_scenario(write(tmp_path, case1), {"plant.m": "0.03", "simulation.stop_time": "2"})
    assert s.system.instances["plant"].parameters["m"] == 0.03 and s.settings["stop_time"] == 2.0
    lines = mistakes(write(tmp_path, case1), {"plant.mass": "1", "simulation.step_size": "3e-4"})
    assert len(lines) == 2 and lines[0].startswith("override plant.mass: unknown variable 'plant.mass'; ")
    assert lines[1] == ("simulation: stop_time - start_time = 50 s is not an integer multiple of step_size = "
                        "0.0003 s (166667 steps); choose a step that divides it")


def test_signals_given_on_the_command_line(tmp_path, motor):
    path = write(tmp_path, motor)
    (tmp_path / "v.csv").write_text("time,v\n0,2\n1,2\n")
    s = load_scenario(path, signals={"volt": str(tmp_path / "v.csv")})
    assert s.system.signals["volt"].table.columns == {"v": [2.0, 2.0]}
    assert mistakes(path, signals={"nope": "x.csv", "volt": str(tmp_path / "v.csv")}) == [
        "--signal nope: the scenario has no [signals.nope]; its signals: volt"]
    text = motor.replace('[signals.volt]\ntime = [0.0, 1.0]\nv = [1.0, 1.0]\n', "").replace(
        '[[connections]]\nfrom = "volt.v"\nto = "plant.u"\n', "")
    assert mistakes(write(tmp_path, text), signals={"nope": "x.csv"}) == [
        "--signal nope: the scenario has no [signals.nope]; its signals: none"]
    # a broken signal table: what refers to it is not checked again
    lines = mistakes(write(tmp_path, motor.replace("v = [1.0, 1.0]", "v = [1.0]")))
    assert lines == ["signals.volt: column v has 1 values, time has 2"]


# ---- extends --------------------------------------------------------------------------------------
def test_extends_merges_tables_key_by_key(tmp_path, case1, ours):
    (tmp_path / "base").mkdir()
    os.symlink(f"{ours}/DCMotor.fmu", tmp_path / "base" / "DCMotor.fmu")
    (tmp_path / "base" / "w.csv").write_text("time,w\n0,1\n1,1\n")
    write(tmp_path, case1.replace(f"{ours}/DCMotor.fmu", "DCMotor.fmu")
          + '[signals.load]\ncsv = "w.csv"\n', "base/case.toml")
    s = load_scenario(write(tmp_path, 'extends = "base/case.toml"\ndescription = "child"\n[simulation]\n'
                                      'stop_time = 1.0\nrecord = ["plant.omega"]\n[instances.plant.parameters]\nm = 0.03\n'))
    assert s.description == "child" and s.settings["stop_time"] == 1.0 and s.settings["step_size"] == 2e-4
    assert s.settings["record"] == ["plant.omega"]                                  # arrays replace
    assert s.system.instances["plant"].parameters == {"f_const": 1.0, "m": 0.03}     # tables merge
    assert s.system.instances["plant"].fmu_path == str(tmp_path / "base" / "DCMotor.fmu")
    assert s.system.signals["load"].table.columns == {"w": [1.0, 1.0]}
    doc = sc.scenario_document(tmp_path / "s.toml")
    assert doc["instances"]["plant"]["fmu"] == str(tmp_path / "base" / "DCMotor.fmu")
    assert doc["signals"]["load"]["csv"] == str(tmp_path / "base" / "w.csv")
    assert "extends" not in doc and doc["description"] == "child"
    # an ssp path of a base is made absolute too
    write(tmp_path, 'ssp = "x.ssd"\n', "base/ssp.toml")
    write(tmp_path, 'extends = "base/ssp.toml"\n', "child.toml")
    assert sc.scenario_document(tmp_path / "child.toml")["ssp"] == str(tmp_path / "base" / "x.ssd")
    write(tmp_path, 'ssp = 3\n[instances.a]\nfmu = 3\n[signals.b]\ncsv = 3\n[signals.c]\ntime = [0.0]\n',
          "base/odd.toml")
    write(tmp_path, 'extends = "base/odd.toml"\n', "odd.toml")
    doc = sc.scenario_document(tmp_path / "odd.toml")
    assert doc == {"ssp": 3, "instances": {"a": {"fmu": 3}}, "signals": {"b": {"csv": 3}, "c": {"time": [0.0]}}}
    write(tmp_path, 'instances = 3\nsignals = 3\n', "base/odd2.toml")
    write(tmp_path, 'extends = "base/odd2.toml"\n', "odd2.toml")
    assert sc.scenario_document(tmp_path / "odd2.toml") == {"instances": 3, "signals": 3}
    write(tmp_path, '[instances]\na = 3\n[signals]\nb = 3\n', "base/odd3.toml")
    write(tmp_path, 'extends = "base/odd3.toml"\n', "odd3.toml")
    assert sc.scenario_document(tmp_path / "odd3.toml") == {"instances": {"a": 3}, "signals": {"b": 3}}


def test_merged():
    base = {"a": {"x": 1, "y": {"p": 1, "q": 2}}, "b": [1, 2], "c": 1}
    over = {"a": {"y": {"q": 3}, "z": 4}, "b": [3], "d": {"k": 1}, "c": {"n": 1}}
    assert sc._merged(base, over) == {"a": {"x": 1, "y": {"p": 1, "q": 3}, "z": 4}, "b": [3], "c": {"n": 1},
                                      "d": {"k": 1}}
    assert base == {"a": {"x": 1, "y": {"p": 1, "q": 2}}, "b": [1, 2], "c": 1}    # unchanged
    assert sc._merged({"a": 1}, {"a": {"b": 2}}) == {"a": {"b": 2}}


def test_the_chain_of_extends(tmp_path):
    for toml, value in (("3", 3), ('""', ""), ('"  "', "  ")):
        path = write(tmp_path, f"extends = {toml}\n")
        with pytest.raises(ScenarioError) as e:
            load_scenario(path)
        assert str(e.value) == f"{path}: extends: needs the path of a scenario file, relative to this one, " \
                               f"got {value!r}"
    path = write(tmp_path, 'extends = "none.toml"\n')
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert str(e.value) == f"{tmp_path / 'none.toml'}: scenario file not found"
    write(tmp_path, 'extends = "b.toml"\n', "a.toml")
    write(tmp_path, 'extends = "a.toml"\n', "b.toml")
    with pytest.raises(ScenarioError) as e:
        load_scenario(tmp_path / "a.toml")
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    assert str(e.value) == f"{b}: extends: a.toml leads back to a file of the chain {a} -> {b} -> {a}"
    path = write(tmp_path, 'extends = "s.toml"\n')
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert str(e.value) == f"{path}: extends: s.toml leads back to a file of the chain {path} -> {path}"
    # a chain of 16 extends (17 files) is read, one of 17 is refused where the 17th extends
    for i in range(18):
        write(tmp_path, f'extends = "c{i + 1}.toml"\n' if i < 17 else 'description = "end"\n', f"c{i}.toml")
    assert sc.scenario_document(tmp_path / "c1.toml") == {"description": "end"}
    with pytest.raises(ScenarioError) as e:
        sc.scenario_document(tmp_path / "c0.toml")
    assert str(e.value) == f"{tmp_path / 'c16.toml'}: extends: more than 16 files in the chain"
    assert sc.MAX_EXTENDS == 16
    path = write(tmp_path, "x = [")
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert str(e.value).startswith(f"{path}: ") and "\n" not in str(e.value)


# ---- SSP ------------------------------------------------------------------------------------------
SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="motor"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssd:System name="motor">
    <ssd:Connectors>
      <ssd:Connector name="v" kind="input"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="plant" source="FMU">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="omega" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startConnector="v" endElement="plant" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""
SIM = '[simulation]\nstop_time = 0.01\nstep_size = 1e-3\n'
UNBOUND = ("ssp: system input v (Real) feeding plant.u is bound to nothing; bind it to a table: --signal "
           'v=FILE.csv (columns time,v) or a scenario with ssp = "..." and a [signals.NAME] that has a column v')


def test_a_scenario_includes_an_ssp(tmp_path, ours):
    (tmp_path / "motor.ssd").write_text(SSD.replace("FMU", f"{ours}/DCMotor.fmu"))
    s = load_scenario(write(tmp_path, 'ssp = "motor.ssd"\n' + SIM + 'record = ["plant.omega"]\n'
                                      '[signals.volt]\ntime = [0.0, 1.0]\nv = [1.0, 1.0]\n'))
    assert list(s.system.instances) == ["plant"] and [(c.src, c.dst) for c in s.system.connections] == [
        ("volt.v", "plant.u")]
    assert s.settings == {"record": ["plant.omega"], "stop_time": 0.01, "step_size": 1e-3}
    # the table as a --signal file (not named in the scenario: bound by its column's name)
    (tmp_path / "v.csv").write_text("time,v\n0,2\n1,2\n")
    path = write(tmp_path, 'ssp = "motor.ssd"\n' + SIM)
    assert [(c.src, c.dst) for c in load_scenario(path, signals={"volt": str(tmp_path / "v.csv")})
            .system.connections] == [("volt.v", "plant.u")]
    assert mistakes(path) == [UNBOUND]
    assert mistakes(path, signals={"volt": str(tmp_path / "no.csv")}) == [
        f"--signal volt: signal file not found: {tmp_path / 'no.csv'}", UNBOUND]
    assert mistakes(write(tmp_path, 'ssp = "motor.ssd"\n' + SIM + '[signals.volt]\ntime = [0.0]\nw = [1.0, 2.0]\n')) \
        == ["signals.volt: column w has 2 values, time has 1", UNBOUND]
    assert mistakes(write(tmp_path, "ssp = 3\n" + SIM)) == [
        "ssp: must be the path of an .ssp, .ssd or a folder, relative to the scenario"]
    # an SSP that does not load: what refers to its instances is not checked
    assert mistakes(write(tmp_path, 'ssp = "none.ssd"\n' + SIM + '[[connections]]\nfrom = "plant.omega"\n'
                                    'to = "x.u"\n[limits]\n"plant.omega" = [0.0]\n')) == [
        f"ssp: {tmp_path / 'none.ssd'}: SSP file not found"]
    # an .ssd or .ssp (any case) given as the scenario itself is read as an SSP
    (tmp_path / "plain.SSD").write_text(SSD.replace("FMU", f"{ours}/DCMotor.fmu"))
    with pytest.raises(ScenarioError) as e:
        load_scenario(tmp_path / "plain.SSD")
    assert "v (Real) feeding plant.u is bound to nothing" in str(e.value)


# ---- running --------------------------------------------------------------------------------------
def test_a_run_in_memory(tmp_path, motor):
    path = write(tmp_path, motor)
    r = sc.run_scenario(str(path), progress=False)
    assert r.metadata["scenario"] == str(path) and r.metadata["description"] == ""
    assert r.metadata["completed"] is True and r.metadata["stop_time"] == 0.01
    assert len(r["time"]) == 11 and r["time"][-1] == pytest.approx(0.01) and r["plant.u"].tolist() == [1.0] * 11
    # the motor from rest under 1 V: it speeds up, never beyond kf u / B = 0.5 rad/s
    omega = r["plant.omega"]
    assert omega[0] == 0.0 and np.all(np.diff(omega) > 0) and omega[-1] < 0.5
    s = load_scenario(path)
    settings = dict(s.settings)
    opened = []

    class Sink:
        def open(self, columns, kinds):
            opened.append(columns)

        def write(self, *a, **k):
            pass

        def close(self, *a, **k):
            pass
    again = sc.run_scenario(s, progress=False, keep=False, sinks=[Sink()])
    assert s.settings == settings       # the scenario's settings are not used up
    assert again.metadata["completed"] is True and opened == [["time", "plant.omega", "plant.u"]]
    with pytest.raises(CosimError) as e:
        sc.run_scenario(s, progress=False, time_limit=1e-9)
    assert "time limit of 1e-09 s" in str(e.value)


def test_a_run_into_a_folder(tmp_path, motor):
    s = load_scenario(write(tmp_path, motor))
    out = tmp_path / "out"
    r = sc.run_scenario(s, out, progress=False, extra_files=lambda result: {"n.txt": str(len(result["time"])).encode()})
    assert sorted(os.listdir(out)) == ["n.txt", "result.csv", "run.json"]
    assert (out / "n.txt").read_text() == "11"
    with open(out / "result.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time", "plant.omega", "plant.u"] and len(rows) == 12
    assert [float(x[1]) for x in rows[1:]] == r["plant.omega"].tolist()
    meta = json.loads((out / "run.json").read_text())
    assert meta["completed"] is True and meta["files"]["result.csv"]["rows"] == 11
    assert meta["files"]["result.csv"]["complete"] is True and meta["scenario"] == s.path
    # another result format by its name; a name of no format is refused before anything is made
    sc.run_scenario(s, tmp_path / "npy", progress=False, result_file="result.npy")
    assert sorted(os.listdir(tmp_path / "npy")) == ["result.npy", "run.json"]
    assert np.load(tmp_path / "npy" / "result.npy")["plant.omega"].tolist() == r["plant.omega"].tolist()
    with pytest.raises(ConfigurationError) as e:
        sc.run_scenario(s, tmp_path / "txt", progress=False, result_file="result.txt")
    assert "unknown format .txt" in str(e.value) and not (tmp_path / "txt").exists()


def test_a_failed_run_keeps_its_partial_result(tmp_path, motor):
    s = load_scenario(write(tmp_path, motor + '[limits]\n"plant.omega" = [-0.3, 0.3]\n'))
    out = tmp_path / "out"
    with pytest.raises(CosimError) as e:
        sc.run_scenario(s, out, progress=False, extra_files=lambda result: {"n.txt": b"x"})
    assert "diverged" in str(e.value)
    meta = json.loads((out / "run.json").read_text())
    assert meta["completed"] is False and meta["status"] == "diverged"
    assert meta["files"]["result.csv"]["complete"] is False and meta["files"]["n.txt"]["complete"] is False
    with open(out / "result.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert len(rows) == 4 and float(rows[-1][1]) > 0.3     # up to the step that left the limits
    # a run that fails before its result file opens: no empty folder left behind that it made,
    # and a folder that existed stays
    class Refusing:
        def open(self, columns, kinds):
            raise RuntimeError("refused")

    for name, existed in (("never", False), ("kept", True)):
        if existed:
            (tmp_path / name).mkdir()
        with pytest.raises(RuntimeError, match="refused"):
            sc.run_scenario(s, tmp_path / name, progress=False, sinks=[Refusing()])
        assert (tmp_path / name).exists() is existed
        assert not existed or os.listdir(tmp_path / name) == []


def test_the_size_of_a_run(tmp_path, motor):
    s = load_scenario(write(tmp_path, motor))
    rows, columns, csv_bytes, memory = sc.output_size_of(s)
    assert (rows, columns) == (11, 3) and memory == 11 * 3 * 8 * 2 and csv_bytes > 0
    s = load_scenario(write(tmp_path, motor.replace("stop_time = 0.01", "stop_time = 0.1")))
    assert sc.output_size_of(s)[:2] == (101, 3)
    assert sc.check_output(s, tmp_path / "new").path == str(tmp_path / "new")
    (tmp_path / "taken" / "result.csv").mkdir(parents=True)
    with pytest.raises(OutputError, match="result.csv in it is a folder"):
        sc.check_output(s, tmp_path / "taken")
    # the disk's room for the CSV the run would write, checked before it starts
    huge = load_scenario(write(tmp_path, motor.replace("stop_time = 0.01", "stop_time = 1e12")))
    with pytest.raises(OutputError, match="the run would write about"):
        sc.check_output(huge, tmp_path / "huge")
    assert sc.output_size_of(huge)[0] == 10 ** 15 + 1


# ---- more of the same, each pinning a rule the first mutation run found loose ---------------------
def test_a_wrong_setting_and_a_wrong_signal_table_are_lines(tmp_path, motor):
    assert mistakes(write(tmp_path, motor.replace("stop_time = 0.01", 'stop_time = "x"'))) == [
        "simulation.stop_time: needs a number, got str 'x'", "simulation.stop_time: missing (a number, seconds)"]
    assert mistakes(write(tmp_path, motor.replace("v = [1.0, 1.0]", 'v = [1.0, 1.0]\ninterpolation = "cubic"'))) == [
        "signals.volt.interpolation: unknown 'cubic'; accepted: linear, previous"]
    # two signals: both named when a --signal names neither
    two = motor.replace("[instances.plant]", '[signals.load]\ntime = [0.0]\nw = [0.0]\n[instances.plant]')
    assert mistakes(write(tmp_path, two), signals={"nope": "x.csv"}) == [
        "--signal nope: the scenario has no [signals.nope]; its signals: volt, load"]


def test_an_unknown_instance_is_reported_beside_signals_and_an_ssp(tmp_path, motor, ours):
    """Once the signals (or the included SSP) loaded, a name of no instance is a mistake again."""
    ghost = '[[connections]]\nfrom = "ghost.y"\nto = "plant.tau_ext"\n'
    line = mistakes(write(tmp_path, motor + ghost))
    assert len(line) == 1 and line[0].startswith("connections[1]: ") and "ghost" in line[0]
    (tmp_path / "motor.ssd").write_text(SSD.replace("FMU", f"{ours}/DCMotor.fmu"))
    line = mistakes(write(tmp_path, 'ssp = "motor.ssd"\n' + SIM + '[signals.volt]\ntime = [0.0, 1.0]\nv = [1.0, 1.0]\n'
                          + ghost.replace("connections[1]", "connections[0]")))
    assert len(line) == 1 and line[0].startswith("connections[0]: ") and "ghost" in line[0]


def test_the_signals_of_an_included_ssp(tmp_path, ours):
    """Its [signals.NAME] tables are read as any scenario's: a csv relative to the scenario, a
    --signal file replacing a table's data, each mistake a line."""
    (tmp_path / "motor.ssd").write_text(SSD.replace("FMU", f"{ours}/DCMotor.fmu"))
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "v.csv").write_text("time,v\n0,3\n1,3\n")
    path = write(tmp_path, 'ssp = "motor.ssd"\n' + SIM + '[signals.volt]\ncsv = "sub/v.csv"\n')
    assert load_scenario(path).system.signals["volt"].table.columns == {"v": [3.0, 3.0]}
    (tmp_path / "other.csv").write_text("time,v\n0,4\n1,4\n")
    s = load_scenario(path, signals={"volt": str(tmp_path / "other.csv")})
    assert s.system.signals["volt"].table.columns == {"v": [4.0, 4.0]}
    lines = mistakes(write(tmp_path, 'ssp = "motor.ssd"\n' + SIM + '[signals.volt]\ncsv = "sub/v.csv"\n'
                                     'interpolation = "cubic"\n'))
    assert lines == ["signals.volt.interpolation: unknown 'cubic'; accepted: linear, previous", UNBOUND]


def test_progress_keep_and_an_interruption_reach_the_run(tmp_path, motor, capsys):
    s = load_scenario(write(tmp_path, motor))
    sc.run_scenario(s, progress=True)
    assert "100.0%" in capsys.readouterr().err
    sc.run_scenario(s, tmp_path / "bar", progress=True)
    assert "100.0%" in capsys.readouterr().err
    sc.run_scenario(s, progress=False)
    assert capsys.readouterr().err == ""
    # keep=False: no rows in memory, the file has them all
    r = sc.run_scenario(s, tmp_path / "flat", progress=False, keep=False)
    assert len(r["time"]) == 0 and r.metadata["recorded_rows"] == 11
    assert len((tmp_path / "flat" / "result.csv").read_text().splitlines()) == 12
    assert len(sc.run_scenario(s, progress=False, keep=False)["time"]) == 0
    # a signal while the files are written: Interrupted at the end, at the run's stop time
    import signal

    def extra(result):
        os.kill(os.getpid(), signal.SIGINT)
        return {"x.txt": b"1"}
    # Python's own SIGINT handler, as in a terminal (a process started in the background by a
    # shell inherits SIGINT ignored, a handler of the caller's own that the run leaves alone)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt) as e:
            sc.run_scenario(s, tmp_path / "sig", progress=False, extra_files=extra)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert e.value.time == 0.01 and sorted(os.listdir(tmp_path / "sig")) == ["result.csv", "run.json", "x.txt"]


def test_a_keyboard_interrupt_without_a_result(tmp_path, motor):
    """A KeyboardInterrupt raised inside the run carries no partial result: the result file is
    dropped, the folder this run made removed, the interrupt raised as it came."""
    s = load_scenario(write(tmp_path, motor))

    class Interrupting:
        def open(self, columns, kinds):
            pass

        def write(self, block):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as e:
        sc.run_scenario(s, tmp_path / "ki", progress=False, sinks=[Interrupting()])
    assert type(e.value) is KeyboardInterrupt and not (tmp_path / "ki").exists()


def test_a_wrong_result_name_is_found_before_the_folder(tmp_path, motor):
    s = load_scenario(write(tmp_path, motor))
    with pytest.raises(ConfigurationError, match="unknown format .txt"):
        sc.run_scenario(s, write(tmp_path, "x", "a_file"), progress=False, result_file="result.txt")


def test_the_size_of_a_run_by_the_kinds_of_its_columns(tmp_path, motor):
    from esoservo.cosim.recorder import output_size
    from esoservo.cosim.settings import grid_of
    s = load_scenario(write(tmp_path, motor.replace('record = ["plant.omega", "plant.u"]',
                                                   'record = ["plant.omega", "plant.noise_seed"]')))
    assert sc.output_size_of(s) == output_size(grid_of(s.settings), ["f", "f", "i"])
    assert sc.output_size_of(s)[2] == 11 * (20 + 20 + 12)     # an Integer column is narrower
    s = load_scenario(write(tmp_path, motor.replace('record = ["plant.omega", "plant.u"]\n', "")))
    assert sc.output_size_of(s)[:2] == (11, 1)                  # time only


def test_an_ssp_or_ssd_given_as_the_scenario(tmp_path, ours):
    """An .ssp or .ssd (any case) is read as an SSP, with the overrides and --signal files."""
    import zipfile
    (tmp_path / "v.csv").write_text("time,v\n0,2\n1,2\n")
    ssd = SSD.replace("FMU", "resources/DCMotor.fmu")
    with zipfile.ZipFile(tmp_path / "motor.SSP", "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(f"{ours}/DCMotor.fmu", "resources/DCMotor.fmu")
    for name in ("motor.SSP",):
        s = load_scenario(tmp_path / name, {"plant.m": "0.03", "simulation.stop_time": "0.5",
                                            "simulation.step_size": "0.1"},
                          signals={"volt": str(tmp_path / "v.csv")})
        assert s.system.instances["plant"].parameters["m"] == 0.03
        assert (s.settings["stop_time"], s.settings["step_size"]) == (0.5, 0.1)
        assert [(c.src, c.dst) for c in s.system.connections] == [("volt.v", "plant.u")]


def test_what_refers_to_a_broken_instance_is_skipped_and_nothing_else(tmp_path, case1, ours):
    broken = case1.replace(f"{ours}/DCMotor.fmu", f"{ours}/Nope.fmu")
    first = f"instances.plant.fmu: FMU file not found: {ours}/Nope.fmu"
    # an override, the [metrics] error (one or a pair) and input of the broken instance: not again
    assert mistakes(write(tmp_path, broken), {"plant.m": "x"}) == [first]
    assert mistakes(write(tmp_path, broken + '[metrics]\nerror = "controller.z1"\ninput = "plant.u"\n')) == [first]
    assert mistakes(write(tmp_path, broken + '[metrics]\nerror = ["reference.x1d", "plant.theta"]\n')) == [first]
    # what names only instances that loaded is checked as ever: a connection, a reference of
    # two dots (the instance is what comes before the first)
    lines = mistakes(write(tmp_path, broken + '[[connections]]\nfrom = "reference.x1d"\nto = "controller.nope"\n'
                                             '[[connections]]\nfrom = "reference.x.y"\nto = "controller.x1d"\n'))
    assert lines[0] == first and [line.split(":")[0] for line in lines[1:]] == ["connections[5]", "connections[6]"]
    assert "controller.nope" in lines[1] and "reference.x.y" in lines[2]


def test_the_disk_room_is_that_of_the_csv(tmp_path, motor, monkeypatch):
    """check_output compares the free space with the CSV's estimated size (1001 rows of 3
    columns: 60 characters a row; 48 bytes a row in memory)."""
    import shutil
    from collections import namedtuple
    s = load_scenario(write(tmp_path, motor.replace("stop_time = 0.01", "stop_time = 1.0")))
    assert sc.output_size_of(s)[2:] == (1001 * 60, 1001 * 48)
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10 ** 9, 0, 55_000))
    with pytest.raises(OutputError, match="the run would write about"):
        sc.check_output(s, tmp_path / "out")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10 ** 9, 0, 61_000))
    assert sc.check_output(s, tmp_path / "out").path == str(tmp_path / "out")


def test_an_instance_added_but_broken_by_its_settings_is_skipped_too(tmp_path, case1):
    """A wrong integrator setting fails the instance after its FMU was added: what refers to it
    (by its name before the first dot) is not checked again."""
    text = case1.replace("[instances.plant.parameters]", "max_step = -1.0\n[instances.plant.parameters]") + (
        '[[connections]]\nfrom = "plant.nope"\nto = "controller.x1d"\n'
        '[[connections]]\nfrom = "plant.a.b"\nto = "controller.x1d"\n')
    assert mistakes(write(tmp_path, text)) == [
        "instances.plant: instance 'plant': max_step = -1.0; accepted: a number of seconds > 0"]
