"""Systems that are not ours, end to end: a vendor motor driven by a voltage table
(scenarios/vendor_motor_voltage_table.toml, the README's example), the Dymola SSD with
its voltage made a system input bound by --signal, metrics of a loop whose controller
is a probe PI, and `esoservo inspect` on a vendor FMU and on scenarios.

Steady states by hand (tests/test_cosim_dymola.py): w = (k*U/R + M_B)/(d + k^2/R),
I = (U - k*w)/R; with the scenario's k = 0.1 N.m/A, R = 1 Ohm, d = 1e-3 N.m.s/rad,
J = 5e-4 kg.m2 (tau = 45 ms) and M_B = -0.05 N.m.
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from esoservo.cosim.scenario import load_scenario
from conftest import REPO as ROOT
from esoservo.cli import main
from esoservo.runs.metrics import result_metrics
from probes import build_probes
from esoservo.base import paths

K, R, D, M_B = 0.1, 1.0, 1e-3, -0.05


def steady(u, k=K, load=M_B):
    w = (k * u / R + load) / (D + k * k / R)
    return w, (u - k * w) / R


@pytest.fixture(scope="module")
def dymola(vendor_fmus):
    for d in (vendor_fmus / "dymola-dcmotor", vendor_fmus):
        if (d / "emachine_model.fmu").is_file():
            return d
    pytest.skip(f"no emachine_model.fmu in {vendor_fmus}")


@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    return build_probes(tmp_path_factory.mktemp("probes"))


def localized(name, dymola, folder):
    """scenarios/<name> copied with its CSVs, vendor FMU paths pointed at `dymola`."""
    text = (paths.SCENARIOS / name).read_text()
    text, n = re.subn(r'"\.\./\.\./\.\./shared/vendor-fmus/dymola-dcmotor/', f'"{dymola.as_posix()}/', text)
    assert n >= 2
    for csv in re.findall(r'csv\s*=\s*"([^"]+)"', text):
        (folder / csv).write_text((paths.SCENARIOS / csv).read_text())
    path = folder / name
    path.write_text(text)
    return path


def test_the_readme_table_driven_vendor_motor(dymola, tmp_path, capsys, monkeypatch):
    path = localized("vendor_motor_voltage_table.toml", dymola, tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(path), "--no-progress"]) == 0       # writes under the current folder
    out = tmp_path / "out" / "vendor_motor_voltage_table"
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "completed" and meta["signals"]["supply"]["units"] == {"U": "V"}
    from esoservo.cosim import read_csv
    r = read_csv(out / "result.csv")
    at = {round(t, 6): i for i, t in enumerate(r.time)}
    # the table: 0 V to 0.5 s, ramp to 12 V at 1 s, 12 V to the jump at 2.5 s, then 6 V
    assert r["supply.U"][at[0.75]] == pytest.approx(6.0)
    assert r["supply.U"][at[2.499]] == 12.0 and r["supply.U"][at[2.5]] == 6.0
    for t, u in ((0.5, 0.0), (2.5, 12.0), (4.0, 6.0)):   # 11+ time constants (45 ms) after each change
        w, i = steady(u)
        assert r["mass.wA"][at[t]] == pytest.approx(w, rel=1e-4)
        assert r["emachine.I"][at[t]] == pytest.approx(i, rel=1e-4)
    # the same system built by hand, with the CSV read by numpy's own interpolation
    csv = np.loadtxt(paths.SCENARIOS / "vendor_motor_voltage.csv", delimiter=",", skiprows=1)
    mid = r.time[(r.time > 0.5) & (r.time < 1.0)]
    assert r["supply.U"][(r.time > 0.5) & (r.time < 1.0)] == pytest.approx(
        np.interp(mid, csv[:, 0], csv[:, 1]), abs=1e-12)


def test_a_wrong_sign_ends_as_diverged_with_the_vendor_motor(dymola, tmp_path, capsys):
    path = localized("vendor_motor_voltage_table.toml", dymola, tmp_path)
    # positive speed feedback into the voltage: the motor runs away
    text = path.read_text().replace('from = "supply.U"\nto = "emachine.U"',
                                    'from = "mass.wA"\nto = "emachine.U"\nfactor = 1.0')
    path.write_text(text.replace('record = ["supply.U", ', 'record = ['))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 1
    announced, err = capsys.readouterr().err.strip().splitlines()   # the run's size, the error
    assert "rows x" in announced and re.search(r"diverged: mass.wA = [\d.e+-]+ left its limits "
                                         r"\[-1000, 1000\] at t = [\d.]+ s", err), err
    assert json.loads((tmp_path / "o" / "run.json").read_text())["status"] == "diverged"


def test_metrics_of_a_loop_whose_controller_is_a_probe_pi(dymola, probes, tmp_path):
    """A speed loop: table w_ref -> probe PI -> vendor motor; [metrics] names the error as
    the pair (w_ref, mass.wA) and the input pi.u; checked against numpy on the columns."""
    path = tmp_path / "speed.toml"
    (tmp_path / "w_ref.csv").write_text("time,w_ref\n0,0\n0.2,0\n0.2,50\n1.0,50\n1.5,80\n3,80\n")
    path.write_text(f"""
[simulation]
stop_time = 3.0
step_size = 1e-3
order = ["pi", "emachine", "mass"]
record = ["mass.wA"]
[signals.setpoint]
csv = "w_ref.csv"
units = {{ w_ref = "rad/s" }}
[metrics]
error = ["setpoint.w_ref", "mass.wA"]
input = "pi.u"
after = 2.0
[instances.pi]
fmu = "{probes['pi']}"
[instances.pi.parameters]
kp = 0.5
ki = 5.0
[instances.emachine]
fmu = "{dymola / 'emachine_model.fmu'}"
[instances.emachine.parameters]
"emf.k" = 0.1
[instances.mass]
fmu = "{dymola / 'edrive_mass.fmu'}"
[instances.mass.parameters]
"inertia.J" = 5e-4
M_B = -0.05
[[connections]]
from = "setpoint.w_ref"
to = "pi.r"
[[connections]]
from = "mass.wA"
to = "pi.y"
[[connections]]
from = "pi.u"
to = "emachine.U"
[[connections]]
from = "emachine.M"
to = "mass.M_A"
[[connections]]
from = "mass.wA"
to = "emachine.w"
[[connections]]
from = "mass.phiA"
to = "emachine.phi"
""")
    sc = load_scenario(path)
    assert sc.metrics == {"error": ["setpoint.w_ref", "mass.wA"], "input": "pi.u", "after": 2.0,
                          "last": 10.0}
    assert sc.settings["record"] == ["mass.wA", "setpoint.w_ref", "pi.u"]   # added
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["metrics"]
    from esoservo.cosim import read_csv
    r = read_csv(out / "result.csv")
    e = r["setpoint.w_ref"] - r["mass.wA"]
    u = r["pi.u"]
    assert m["max_abs_z1"] == pytest.approx(np.abs(e).max())
    assert r.time[np.argmax(np.abs(e))] == pytest.approx(0.2)   # at the setpoint's jump
    i = int(np.argmax(np.abs(e)))
    assert abs(r["mass.wA"][i]) < 0.5 and m["max_abs_z1"] == 50.0 - r["mass.wA"][i]   # rotor near rest
    assert m["rms_z1_after_2s"] == pytest.approx(np.sqrt(np.mean(e[r.time >= 2.0] ** 2)))
    assert m["rms_z1_after_2s"] < 0.05            # PI: no steady error under a constant load
    assert m["u_min"] == pytest.approx(u.min()) and m["u_max"] == pytest.approx(u.max())
    assert m["mean_abs_du"] == pytest.approx(np.mean(np.abs(np.diff(u))))
    assert "final_beta_hat" not in m and "rms_z1_after_5s" not in m
    assert doc["units"]["max_abs_z1"] == "rad/s" and doc["units"]["rms_z1_after_2s"] == "rad/s"
    assert doc["definition"]["error"] == ["setpoint.w_ref", "mass.wA"]
    # the streamed metrics (the command line's) equal those of the whole result in memory
    again = result_metrics(r, sc.metrics)
    assert {k: v for k, v in again.items() if k != "wall_time"} == pytest.approx(
        {k: v for k, v in m.items() if k != "wall_time"}, rel=1e-12)
    # at the end, u holds the voltage of the steady state at 80 rad/s: U = (w(d + k^2/R) - M_B) R/k
    assert u[-1] == pytest.approx((80.0 * (D + K * K / R) - M_B) * R / K, rel=1e-3)


def test_dymola_ssd_voltage_as_a_system_input_bound_by_signal(dymola, tmp_path, capsys):
    """The Dymola SSD with the stimuli's voltage removed: U becomes a top-level input
    connector; unbound it is refused, bound by --signal U=FILE.csv it runs."""
    ssd = (dymola / "SystemStructure.ssd").read_text()
    ssd = ssd.replace('<ssd:Connection startElement="stimuli_model" startConnector="U" '
                      'endElement="SuT" endConnector="U" suppressUnitConversion="false" description=""/>',
                      '<ssd:Connection startConnector="U_in" endElement="SuT" endConnector="U"/>')
    ssd = ssd.replace('<ssd:Connectors>\n            <ssd:Connector name="M_mot"',
                      '<ssd:Connectors>\n            <ssd:Connector name="U_in" kind="input">'
                      '<ssc:Real unit="V"/></ssd:Connector>\n            <ssd:Connector name="M_mot"', 1)
    assert ssd.count("U_in") == 2
    (tmp_path / "SystemStructure.ssd").write_text(ssd)
    for fmu in dymola.glob("*.fmu"):
        (tmp_path / fmu.name).symlink_to(fmu)
    ssd_path = tmp_path / "SystemStructure.ssd"
    run = ["run", str(ssd_path), "--out", str(tmp_path / "o"), "--no-progress",
           "--set", "simulation.stop_time=2", "--set", "simulation.step_size=1e-3"]
    assert main(run) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "system input U_in (Real, V) feeding emachine_model.U is bound to nothing" in err
    assert main(["inspect", str(ssd_path)]) == 0      # inspect shows it, unbound
    out = capsys.readouterr().out
    assert "system inputs (1):\n    U_in -> emachine_model.U  (unbound: give --signal U_in=FILE.csv" in out
    assert "emachine_model.U = 0.0 V  (start value)" in out
    (tmp_path / "u.csv").write_text("time,U_in\n0,0\n1,0\n1,12\n")
    assert main(run + ["--signal", f"U={tmp_path / 'u.csv'}"]) == 0
    meta = json.loads((tmp_path / "o" / "run.json").read_text())
    assert {"from": "U.U_in", "to": "emachine_model.U", "factor": 1.0, "offset": 0.0} in meta["connections"]
    from esoservo.cosim import read_csv
    r = read_csv(tmp_path / "o" / "result.csv")
    # the SSD's parameters (R = 0.5, k = 0.1, M_load = -0.5): 12 V from t = 1 s, 21 tau by 2 s
    w = (0.1 * 12.0 / 0.5 - 0.5) / (0.001 + 0.01 / 0.5)
    assert r["edrive_mass.wA"][-1] == pytest.approx(w, rel=1e-4)
    assert main(run + ["--signal", f"V={tmp_path / 'u.csv'}"]) == 0   # binds by column name too
    (tmp_path / "v.csv").write_text("time,volts\n0,1\n")
    assert main(run + ["--signal", f"V={tmp_path / 'v.csv'}"]) == 2
    assert "bound to nothing" in capsys.readouterr().err
    assert main(run + ["--signal", f"U={tmp_path / 'u.csv'}", "--signal", f"V={tmp_path / 'v.csv'}"]) == 2
    assert "--signal V: binds no system input" in capsys.readouterr().err


def test_inspect_a_vendor_fmu(dymola, capsys):
    assert main(["inspect", str(dymola / "emachine_model.fmu")]) == 0
    out = capsys.readouterr().out
    assert "FMI version      2.0" in out and "Dymola" in out
    assert "linux64" in out and "win64" in out
    rows = {line.split()[0]: line.split() for line in out.splitlines()[10:] if line.strip()}
    assert rows["U"][:5] == ["U", "input", "continuous", "Real", "V"]
    assert rows["emf.k"][:6] == ["emf.k", "parameter", "tunable", "Real", "N.m/A", "0.01"]
    assert rows["I"][:5] == ["I", "output", "continuous", "Real", "A"]
    assert "Transformation coefficient" in out
    # every variable of the model description is listed once
    from fmpy import read_model_description
    md = read_model_description(str(dymola / "emachine_model.fmu"))
    assert f"variables ({len(md.modelVariables)})" in out
    assert all(v.name in rows for v in md.modelVariables)


def test_inspect_a_scenario_shows_the_wiring(dymola, probes, tmp_path, capsys):
    path = localized("vendor_motor_voltage_table.toml", dymola, tmp_path)
    text = path.read_text().replace('from = "emachine.M"\nto = "mass.M_A"',
                                    'from = "emachine.M"\nto = "mass.M_A"\nfactor = -2.0\noffset = 0.5')
    path.write_text(text.replace('[[connections]]\nfrom = "mass.phiA"\nto = "emachine.phi"\n', ""))
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "stop 4 s, step 0.001 s, gauss-seidel, order [emachine, mass]" in out
    assert "supply.U -> emachine.U\n" in out
    assert "emachine.M -> mass.M_A   (= -2.0 * src + 0.5)" in out
    assert "supply: " in out and "(linear, 6 rows, 0 .. 4 s): U [V]" in out
    assert "mass.M_B = -0.05 N.m  (set by the scenario)" in out
    assert "emachine.phi = 0.0 rad  (start value)" in out       # no longer connected
    assert "recorded (5): supply.U, mass.wA" in out and "limits: mass.wA in [-1000, 1000]" in out
    assert "emf.k = 0.1 N.m/A" in out
    # several mistakes: all reported, one line each, exit 2
    path.write_text(path.read_text().replace('"emf.k" = 0.1', '"emf.kk" = 0.1')
                    .replace('to = "mass.M_A"', 'to = "mass.M_AA"'))
    assert main(["inspect", str(path)]) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 2 and all(e.startswith("esoservo: error: ") for e in err)
    assert "emf.kk" in err[0] and "mass.M_AA" in err[1]


def test_inspect_an_ssd_without_run_settings(dymola, capsys):
    """An SSD needs no stop time or step to be looked at (running it does)."""
    assert main(["inspect", str(dymola / "SystemStructure.ssd")]) == 0
    out = capsys.readouterr().out
    assert "stop not given, step not given" in out
    assert "stimuli_model.U -> emachine_model.U" in out and "resistor.R = 0.5 Ohm" in out
    assert "unconnected inputs (0)" in out


def test_inspect_refuses_what_is_no_fmu_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"not a zip")
    assert main(["inspect", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "bad.fmu: not a readable zip archive" in err
    assert main(["inspect", str(tmp_path / "none.fmu")]) == 2
    assert "none.fmu: FMU file not found" in capsys.readouterr().err
