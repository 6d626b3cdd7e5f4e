"""Each fact has one home: the paper's values in servo/paper.py reach the FMUs' tables,
the built model descriptions and the scenarios; scenarios extend each other; the
controller FMU carries no plant code."""
import math
import zipfile

import pytest
from fmpy import read_model_description

from esoservo.cosim import ScenarioError, load_scenario
from esoservo.runs.reproduce import PAPER_RUNS
from esoservo.servo import paper
from esoservo.servo.model import PARAMETERS, MotorParameters


def _starts(fmu):
    return {v.name: v.start for v in read_model_description(str(fmu)).modelVariables}


def test_built_fmus_default_to_the_papers_values(fmus):
    plant, controller = _starts(fmus["DCMotor"]), _starts(fmus["ESOController"])
    for name, value in paper.PLANT.items():
        assert float(plant[name]) == value
        assert float(controller[name + "_nom"]) == value
    for name, value in paper.GAINS.items():
        assert float(controller[name]) == value
    assert float(controller["Ts"]) == paper.TS
    for model in ("DCMotor", "ESOController", "Trajectory"):
        step = read_model_description(str(fmus[model])).defaultExperiment.stepSize
        assert float(step) == paper.TS


def test_both_tables_name_and_unit_the_model_parameters_alike():
    from esoservo.controller_fmu.interface import NOMINAL, VARIABLES as CONTROLLER
    from esoservo.plant_fmu.interface import VARIABLES as PLANT
    plant = {v.name: v for v in PLANT}
    controller = {v.name: v for v in CONTROLLER}
    for p in PARAMETERS:
        assert plant[p.name].unit == controller[p.name + NOMINAL].unit == p.unit
        assert p.description in plant[p.name].description
        assert p.description in controller[p.name + NOMINAL].description


def test_parameter_problems_name_the_variable_value_and_unit():
    problems = MotorParameters(m=0.0, B=-1.0).check(suffix="_nom")
    assert problems == ["m_nom = 0.0 kg.m2 must be > 0", "B_nom = -1.0 N.m.s/rad must be >= 0"]
    assert MotorParameters(l2=math.nan).check() == ["l2 = nan s/rad is not finite"]
    assert MotorParameters().check() == []


def test_the_controller_fmu_carries_no_plant_code(fmus):
    with zipfile.ZipFile(fmus["ESOController"]) as z:
        names = z.namelist()
    assert any("/controller_fmu/laws/__init__.py" in n for n in names)
    assert any("/servo/model.py" in n for n in names)
    assert not [n for n in names if "plant_fmu" in n]


# ---- the paper's scenarios: five of them extend case1_ofceso.toml -----------------------
EXPECTED = {   # (law, plant disturbance, DOFC beta, stop time) of each paper run
    "case1_pid": (0, paper.DISTURBANCE[1], paper.BETA_BY_CASE[1], paper.HORIZON[1]),
    "case1_dofc": (1, paper.DISTURBANCE[1], paper.BETA_BY_CASE[1], paper.HORIZON[1]),
    "case1_ofceso": (2, paper.DISTURBANCE[1], paper.BETA_BY_CASE[1], paper.HORIZON[1]),
    "case2_pid": (0, paper.DISTURBANCE[2], paper.BETA_BY_CASE[1], paper.HORIZON[2]),
    "case2_dofc": (1, paper.DISTURBANCE[2], paper.BETA_BY_CASE[2], paper.HORIZON[2]),
    "case2_ofceso": (2, paper.DISTURBANCE[2], paper.BETA_BY_CASE[1], paper.HORIZON[2]),
}


@pytest.mark.parametrize("run", PAPER_RUNS)
def test_paper_scenarios_resolve_to_the_papers_cases(scenario_dir, run):
    law, disturbance, beta, horizon = EXPECTED[run]
    scenario = load_scenario(scenario_dir / f"{run}.toml")
    plant = scenario.system.instances["plant"].parameters
    controller = scenario.system.instances["controller"].parameters
    assert controller["law"] == law
    assert controller.get("beta", paper.GAINS["beta"]) == beta
    for name in ("f_const", "f_amp", "f_omega"):
        assert plant.get(name, 0.0) == disturbance.get(name, 0.0), name
    assert scenario.settings["stop_time"] == horizon
    assert scenario.settings["step_size"] == paper.TS
    assert len(scenario.system.connections) == 5


def _write(folder, name, text):
    path = folder / name
    path.write_text(text)
    return path


def test_extends_merges_tables_and_replaces_arrays(fmus, tmp_path):
    base_dir = tmp_path / "base"
    base_dir.mkdir()
    _write(base_dir, "base.toml", '''
description = "base"
[simulation]
stop_time = 1.0
step_size = 0.1
record = ["ref.x1d", "ref.dx1d"]
[instances.ref]
fmu = "../fmu.fmu"
[instances.ref.parameters]
shape = 1
amplitude = 2.0
''')
    (tmp_path / "fmu.fmu").write_bytes(fmus["Trajectory"].read_bytes())
    child = _write(tmp_path, "child.toml", '''
extends = "base/base.toml"
[simulation]
stop_time = 2.0
record = ["ref.x1d"]
[instances.ref.parameters]
amplitude = 3.0
''')
    s = load_scenario(child)
    assert s.description == "base"
    assert s.settings["stop_time"] == 2.0 and s.settings["step_size"] == 0.1
    assert s.settings["record"] == ["ref.x1d"]                     # arrays replace
    assert s.system.instances["ref"].parameters == {"shape": 1, "amplitude": 3.0}  # tables merge
    # the base's FMU path is relative to the base's own folder
    assert s.system.instances["ref"].fmu_path == str(tmp_path / "fmu.fmu")


def test_extends_refuses_a_cycle_a_missing_base_and_a_non_string(tmp_path):
    _write(tmp_path, "a.toml", 'extends = "b.toml"\n')
    _write(tmp_path, "b.toml", 'extends = "a.toml"\n')
    with pytest.raises(ScenarioError, match="leads back to a file of the chain"):
        load_scenario(tmp_path / "a.toml")
    _write(tmp_path, "c.toml", 'extends = "missing.toml"\n')
    with pytest.raises(ScenarioError, match="missing.toml: scenario file not found"):
        load_scenario(tmp_path / "c.toml")
    _write(tmp_path, "d.toml", 'extends = 3\n')
    with pytest.raises(ScenarioError, match="extends: needs the path of a scenario file"):
        load_scenario(tmp_path / "d.toml")
