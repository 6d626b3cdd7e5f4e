"""esoservo.cosim.settings: one rule for each run setting, whichever way it comes in (a TOML
scenario, an SSP, a --set override, a call of simulate), checked at load time."""
from __future__ import annotations

import pytest

from esoservo.cosim import ConfigurationError, ScenarioError, simulate
from esoservo.cosim.scenario import load_scenario
from esoservo.cosim.settings import ALGORITHMS, algorithm_name
from esoservo.cosim.ssp_export import export_ssp

SHORT = {"simulation.stop_time": "0.01"}


def test_the_algorithm_names_are_the_masters():
    assert ALGORITHMS == ("gauss-seidel", "jacobi")
    assert algorithm_name(" Jacobi ") == "jacobi" and algorithm_name("GAUSS-SEIDEL") == "gauss-seidel"
    for bad in ("gauss_seidel", "newton", "", None, 1):
        with pytest.raises(ConfigurationError, match="unknown algorithm .*; accepted: gauss-seidel, jacobi$"):
            algorithm_name(bad)


def test_toml_ssp_and_simulate_apply_the_same_algorithm_rule(scenario_dir, tmp_path):
    case1 = scenario_dir / "case1_ofceso.toml"
    sc = load_scenario(case1, {**SHORT, "simulation.algorithm": "Jacobi"})
    assert sc.settings["algorithm"] == "jacobi"        # normalized at load
    ssp = export_ssp(sc, tmp_path / "case1.ssp")
    assert load_scenario(ssp).settings["algorithm"] == "jacobi"
    for path in (case1, ssp):
        with pytest.raises(ScenarioError) as e:
            load_scenario(path, {**SHORT, "simulation.algorithm": "gauss_seidel"})
        assert str(e.value) == (f"{path}: simulation.algorithm: unknown algorithm 'gauss_seidel'; "
                                "accepted: gauss-seidel, jacobi")
    with pytest.raises(ConfigurationError, match="unknown algorithm 'gauss_seidel'"):
        simulate(sc.system, 0.01, 2e-4, algorithm="gauss_seidel", progress=False)


def test_an_ssp_reports_every_mistake_at_once_as_a_toml_does(scenario_dir, tmp_path):
    sc = load_scenario(scenario_dir / "case1_ofceso.toml", SHORT)
    ssp = export_ssp(sc, tmp_path / "case1.ssp")
    bad = {"simulation.algorithm": "newton", "simulation.order": "plant,controller",
           "plant.no_such": "1", "simulation.record": "plant.theta,plant.theta",
           "simulation.stop_time": "0.00101"}
    with pytest.raises(ScenarioError) as e:
        load_scenario(ssp, bad)
    lines = e.value.problems
    keys = [line.split(": ")[1] for line in lines]
    assert sorted(keys) == sorted(["override plant.no_such", "simulation", "simulation.order",
                                   "simulation.algorithm", "simulation.record"]), lines
    assert all(line.startswith(f"{ssp}: ") for line in lines)
    with pytest.raises(ScenarioError) as toml:
        load_scenario(scenario_dir / "case1_ofceso.toml", bad)
    assert sorted(k.split(": ", 1)[1] for k in toml.value.problems) == \
        sorted(k.split(": ", 1)[1] for k in lines)   # the same lines, the file apart


def test_a_step_multiple_that_does_not_divide_the_run_is_refused_at_load(scenario_dir, tmp_path):
    import os
    path = tmp_path / "multiple_that_does_not_divide.toml"
    base = os.path.relpath(scenario_dir / "case1_ofceso.toml", tmp_path)
    path.write_text(f'extends = "{base}"\n[simulation]\nstop_time = 0.001\n'
                    '[instances.controller]\nstep_multiple = 3\n', encoding="utf-8")
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert str(e.value) == (f"{path}: instances.controller.step_multiple: step_multiple 3 does "
                            "not divide the 5 base steps")
