"""SSP in and out: esoservo.cosim.ssp.load_ssp and esoservo.cosim.ssp_export.

* Dymola's DC motor SystemStructure.ssd (a nested SuT system, system connectors, its
  own parameter sets, no DefaultExperiment) runs in our master and settles at the
  hand-computed speed and current (formula of tests/test_cosim_dymola.py, with the
  SSD's parameters: U = 12 V, M_load = -0.5 N.m, R = 0.5 Ohm, k = 0.1 N.m/A, d = 0.001).
* LinearTransformation on a connection is applied (also along a path through a
  system connector), in our master and, for our export, in libcosim and Ecos.
* Export -> import gives back the scenario: instances, parameters, connections with
  factor/offset, run settings; inline parameter sets and .ssv files.
"""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

from esoservo.cosim import simulate
from esoservo.cosim.errors import ConfigurationError, ScenarioError
from esoservo.cosim.scenario import load_scenario, run_scenario
from esoservo.cosim.ssp import load_ssp
from esoservo.cosim.ssp_export import export_ssp
from test_cosim_dymola import dymola_dir

U, M_LOAD, R, K, D, J = 12.0, -0.5, 0.5, 0.1, 0.001, 0.002


def steady(u=U, load=M_LOAD):
    """Speed and current where J w' = k I + M_load - d w = 0 and U = R I + k w."""
    w = (K * u / R + load) / (D + K * K / R)
    return w, (u - K * w) / R


@pytest.fixture(scope="module")
def dymola():
    d = dymola_dir()
    if d is None or not (d / "SystemStructure.ssd").is_file():
        pytest.skip("Dymola DC motor SSD not found: set ESOSERVO_VENDOR_FMUS or provide "
                    "<repo>/../shared/vendor-fmus/dymola-dcmotor")
    return d


def test_dymola_ssd_runs_at_the_hand_computed_steady_state(dymola):
    system, settings = load_ssp(dymola / "SystemStructure.ssd")
    assert list(system.instances) == ["edrive_mass", "emachine_model", "stimuli_model"]
    assert system.instances["emachine_model"].parameters["resistor.R"] == R
    assert system.instances["stimuli_model"].parameters["MLoad.k"] == M_LOAD
    wiring = {(c.src, c.dst) for c in system.connections}
    assert wiring == {("stimuli_model.U", "emachine_model.U"), ("emachine_model.M", "edrive_mass.M_A"),
                      ("edrive_mass.wA", "emachine_model.w"), ("edrive_mass.phiA", "emachine_model.phi"),
                      ("stimuli_model.M_load", "edrive_mass.M_B")}   # through SuT's connectors
    assert "stop_time" not in settings
    # tau = J/(d + k^2/R) = 0.095 s: 2 s is 21 tau
    r = simulate(system, 2.0, 1e-3, record=settings["record"], progress=False)
    w, i = steady()
    assert r["edrive_mass.wA"][-1] == pytest.approx(w, rel=1e-6)       # 90.476 rad/s
    assert r["emachine_model.I"][-1] == pytest.approx(i, rel=1e-6)     # 5.905 A
    assert r["emachine_model.M"][-1] == pytest.approx(K * i, rel=1e-6)


def test_linear_transformations_are_applied_along_nested_paths(dymola, tmp_path):
    # U: stimuli -> SuT.U (top level, scaled) -> emachine.U (inside SuT): U' = 0.5*12 + 2 = 8 V
    # M_load: stimuli -> SuT.M_load, factor -1: the load brakes instead of driving
    ssd = (dymola / "SystemStructure.ssd").read_text()
    ssd = ssd.replace(
        '<ssd:Connection startElement="stimuli_model" startConnector="U" endElement="SuT" '
        'endConnector="U" suppressUnitConversion="false" description=""/>',
        '<ssd:Connection startElement="stimuli_model" startConnector="U" endElement="SuT" '
        'endConnector="U"><ssc:LinearTransformation factor="0.5" offset="2.0"/></ssd:Connection>')
    ssd = ssd.replace(
        '<ssd:Connection startElement="stimuli_model" startConnector="M_load" endElement="SuT" '
        'endConnector="M_load" suppressUnitConversion="false" description=""/>',
        '<ssd:Connection startElement="stimuli_model" startConnector="M_load" endElement="SuT" '
        'endConnector="M_load"><ssc:LinearTransformation factor="-1"/></ssd:Connection>')
    assert ssd.count("LinearTransformation") == 2
    (tmp_path / "SystemStructure.ssd").write_text(ssd)
    for fmu in dymola.glob("*.fmu"):
        (tmp_path / fmu.name).symlink_to(fmu)
    system, _ = load_ssp(tmp_path / "SystemStructure.ssd")
    conns = {(c.src, c.dst): (c.factor, c.offset) for c in system.connections}
    assert conns[("stimuli_model.U", "emachine_model.U")] == (0.5, 2.0)
    assert conns[("stimuli_model.M_load", "edrive_mass.M_B")] == (-1.0, 0.0)
    r = simulate(system, 2.0, 1e-3, record=["edrive_mass.wA", "emachine_model.I"], progress=False)
    w, i = steady(u=8.0, load=+0.5)
    assert r["edrive_mass.wA"][-1] == pytest.approx(w, rel=1e-6)       # 14.29 rad/s
    assert r["emachine_model.I"][-1] == pytest.approx(i, rel=1e-6)


def test_unit_conversion_between_connectors(dymola, tmp_path):
    """Connectors in mV and V: the value is converted on each link (here back and forth)."""
    ssd = (dymola / "SystemStructure.ssd").read_text()
    # SuT's U connector declared in mV: 12 V from stimuli arrive as 12000 mV at SuT, and
    # SuT.U (mV) -> emachine.U (V) converts back: no change in the physics
    ssd = ssd.replace('<ssd:Connector name="U" kind="input">\n                        <ssc:Real unit="V"/>',
                      '<ssd:Connector name="U" kind="input">\n                        <ssc:Real unit="mV"/>')
    ssd = ssd.replace('<ssc:Unit name="V">', '<ssc:Unit name="mV"><ssc:BaseUnit kg="1" m="2" s="-3" '
                      'A="-1" K="0" mol="0" cd="0" rad="0" factor="0.001" offset="0.0"/></ssc:Unit>'
                      '<ssc:Unit name="V">', 1)
    assert 'unit="mV"' in ssd
    (tmp_path / "SystemStructure.ssd").write_text(ssd)
    for fmu in dymola.glob("*.fmu"):
        (tmp_path / fmu.name).symlink_to(fmu)
    system, _ = load_ssp(tmp_path / "SystemStructure.ssd")
    conns = {(c.src, c.dst): (c.factor, c.offset) for c in system.connections}
    assert conns[("stimuli_model.U", "emachine_model.U")] == pytest.approx((1.0, 0.0))


# ---- export ------------------------------------------------------------------------------
@pytest.fixture
def case1(fmus, tmp_path):
    from engines import case1_scenario
    sc = case1_scenario(fmus, tmp_path, stop_time=0.1, algorithm="gauss-seidel")
    # a scaled connection, so the transformation has something to carry
    sc.system.connections = [c for c in sc.system.connections if c.dst != "controller.x1d"]
    sc.system.connect("reference.x1d", "controller.x1d", factor=0.5, offset=0.01)
    return sc


@pytest.mark.parametrize("ssv", [False, True])
def test_export_then_import_gives_the_scenario_back(case1, tmp_path, ssv):
    path = export_ssp(case1, tmp_path / "case1.ssp", parameter_files=ssv)
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        ssd = z.read("SystemStructure.ssd").decode()
    assert {"SystemStructure.ssd", "resources/Trajectory.fmu", "resources/DCMotor.fmu",
            "resources/ESOController.fmu"} <= names
    assert ("resources/controller.ssv" in names) == ssv
    assert "<ssc:LinearTransformation factor=\"0.5\" offset=\"0.01\"" in ssd
    assert 'baseStepSize="0.0002"' in ssd and 'stopTime="0.1"' in ssd
    back = load_scenario(path)
    assert list(back.system.instances) == ["reference", "plant", "controller"]
    for n, spec in case1.system.instances.items():
        assert back.system.instances[n].parameters == spec.parameters
    key = lambda c: (c.src, c.dst, c.factor, c.offset)   # noqa: E731
    assert sorted(map(key, back.system.connections)) == sorted(map(key, case1.system.connections))
    for k in ("stop_time", "step_size", "algorithm", "order", "output_interval", "record"):
        assert back.settings[k] == case1.settings[k], k
    a = run_scenario(case1, progress=False)
    b = run_scenario(back, progress=False)
    assert np.array_equal(a["plant.theta_true"], b["plant.theta_true"])


def test_exported_linear_transformation_is_applied_by_libcosim_and_ecos(tmp_path):
    from engines import case1_scenario, native_fmus, run_ecospy, run_libcosim
    fmus = native_fmus(tmp_path / "fmus")
    sc = case1_scenario(fmus, tmp_path, stop_time=0.2, algorithm="jacobi",
                        record=["plant.theta_true", "controller.x1d"])
    sc.system.connections = [c for c in sc.system.connections if c.dst != "controller.x1d"]
    sc.system.connect("reference.x1d", "controller.x1d", factor=0.5, offset=0.01)
    ours = run_scenario(sc, progress=False)
    ssp = export_ssp(sc, tmp_path / "scaled.ssp")
    names = ["plant.theta_true"]
    lc, r = run_libcosim(ssp, 2e-4, 0.2, names, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert np.max(np.abs(np.array(lc["series"]["plant.theta_true"]["values"])
                         - ours["plant.theta_true"][1:])) < 1e-9
    ec, r = run_ecospy(ssp, 2e-4, 0.2, names, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert np.max(np.abs(np.array(ec["plant.theta_true"]) - ours["plant.theta_true"])) < 1e-9
    # and the transformation matters: without it the trajectory is another one
    plain = run_scenario(case1_scenario(fmus, tmp_path, stop_time=0.2, algorithm="jacobi",
                                        record=["plant.theta_true"]), progress=False)
    assert np.max(np.abs(plain["plant.theta_true"] - ours["plant.theta_true"])) > 1e-4


def test_cli_export_and_run(fmus, tmp_path, dymola):
    from engines import case1_scenario
    from esoservo.cli import main
    sc = case1_scenario(fmus, tmp_path, stop_time=0.02)
    out = tmp_path / "c.ssp"
    assert main(["export-ssp", sc.path, "-o", str(out), "--set", "simulation.stop_time=0.01"]) == 0
    assert main(["run", str(out), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    assert (tmp_path / "run" / "result.csv").is_file()
    ssd = str(dymola / "SystemStructure.ssd")
    assert main(["run", ssd, "--out", str(tmp_path / "d"), "--no-progress"]) == 2   # no stop time
    assert main(["run", ssd, "--out", str(tmp_path / "d"), "--no-progress",
                 "--set", "simulation.stop_time=0.1", "--set", "simulation.step_size=1e-3"]) == 0


def test_bad_ssp_files_are_one_line_errors(tmp_path):
    bad = tmp_path / "x.ssp"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("other.txt", "")
    with pytest.raises(ScenarioError, match="no SystemStructure.ssd"):
        load_scenario(bad)
    with pytest.raises(ConfigurationError, match="not found"):
        load_ssp(tmp_path / "missing.ssd")


def _fmu_unit_definitions(fmu_path):
    """{unit: (exponents kg..rad, factor, offset)} read from the FMU's modelDescription.xml
    with ElementTree (not fmpy, which the exporter reads them with)."""
    from xml.etree import ElementTree as ET
    with zipfile.ZipFile(fmu_path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    out = {}
    for unit in root.iter("Unit"):
        base = unit.find("BaseUnit")
        if base is not None:
            out[unit.get("name")] = (tuple(int(base.get(k, "0")) for k in
                                           ("kg", "m", "s", "A", "K", "mol", "cd", "rad")),
                                     float(base.get("factor", "1")), float(base.get("offset", "0")))
    return out


def test_exported_units_are_the_fmus_own_definitions(case1, tmp_path):
    import warnings
    from xml.etree import ElementTree as ET
    with warnings.catch_warnings():
        warnings.simplefilter("error")       # our FMUs define every unit they use
        path = export_ssp(case1, tmp_path / "case1.ssp")
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    ssc = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"
    written = {u.get("name"): (tuple(int(u.find(ssc + "BaseUnit").get(k)) for k in
                                     ("kg", "m", "s", "A", "K", "mol", "cd", "rad")),
                               float(u.find(ssc + "BaseUnit").get("factor")),
                               float(u.find(ssc + "BaseUnit").get("offset")))
               for u in root.iter(ssc + "Unit")}
    used = {e.get("unit") for e in root.iter(ssc + "Real") if e.get("unit")}
    assert used and set(written) == used          # each unit used is defined, no other
    defined = {}
    for spec in case1.system.instances.values():
        defined.update(_fmu_unit_definitions(spec.fmu_path))
    assert written == {u: defined[u] for u in used}
    assert written["V"] == ((1, 2, -3, -1, 0, 0, 0, 0), 1.0, 0.0)    # kg.m2/(s3.A)


def test_a_unit_no_fmu_defines_is_a_warning_and_two_definitions_an_error(case1):
    import copy
    import dataclasses
    from esoservo.cosim.ssp_export import ssd_document
    system = case1.system

    def with_units(name, change):
        md = copy.deepcopy(system.instances[name].model_description)   # the cached one stays
        change(md)
        system.instances = {**system.instances, name: dataclasses.replace(
            system.instances[name], model_description=md)}

    for name in system.instances:     # no FMU defines V any more
        with_units(name, lambda md: setattr(md, "unitDefinitions",
                                            [u for u in md.unitDefinitions if u.name != "V"]))
    with pytest.warns(UserWarning, match=r"unit 'V' \(plant\.u, controller\.u\) has no UnitDefinition"):
        tree, _, _ = ssd_document(system, case1.settings)
    ssd = _xml_text(tree)
    assert 'name="V"' not in ssd and 'unit="V"' in ssd    # on its connectors, not defined
    # "rad" defined as degrees by one FMU and as radians by the others: refused
    with_units("controller", lambda md: setattr(
        next(u for u in md.unitDefinitions if u.name == "rad").baseUnit, "factor", 0.0174532925))
    with pytest.raises(ConfigurationError, match="unit 'rad' is defined differently by the FMUs"):
        ssd_document(system, case1.settings)


def _xml_text(tree):
    from xml.etree import ElementTree as ET
    return ET.tostring(tree.getroot(), encoding="unicode")
