"""`esoservo run` answers "is my spec met?": a scenario's [spec] (kept unread by the master,
checked by esoservo.runs.spec before the run), the verdict with each bound's value, limit and
margin on stderr and in metrics.json, stdout the metrics JSON only; --stop-time; the default
output folder; did-you-mean on every key; the progress bar driven by the master's observers."""
import json
import os

import numpy as np
import pytest

from conftest import FMUS, SCENARIOS
from conftest import python_fmus
from esoservo.cli import main
from esoservo.cosim import load_scenario, read_csv
from esoservo.cosim.errors import ScenarioError
from esoservo.runs.run import out_name
from esoservo.runs.spec import Spec

CASE = SCENARIOS / "case1_ofceso.toml"
STOP = "simulation.stop_time=0.3"


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def scenario(tmp_path, extra, name="spec.toml"):
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'extends = "{CASE}"\n{extra}')
    return path


SPEC = "[spec]\nsettling_time = 0.1\nmax_error = {max_error}\nmax_chatter = 0.5\nmax_voltage = 12.0\n"


def run(capsys, *args):
    rc = main(["run", *map(str, args), "--no-progress"])
    out, err = capsys.readouterr()
    return rc, out, err


def test_the_verdict_is_printed_stored_and_the_same_as_from_the_rows(tmp_path, capsys):
    out = tmp_path / "out"
    rc, stdout, err = run(capsys, scenario(tmp_path, SPEC.format(max_error=1.0)), "--set", STOP,
                          "--out", out)
    assert rc == 0, err
    doc = json.loads(stdout)                 # stdout is the metrics JSON and nothing else
    assert doc == json.loads((out / "metrics.json").read_text())
    verdict = doc["spec"]
    assert verdict["met"] is True and verdict["spec"]["settling_time"] == 0.1
    # the streamed verdict equals the one of the rows, and numpy's on the window t >= 0.1 s
    r = read_csv(out / "result.csv")
    e = r["reference.x1d"] - r["plant.theta_true"]
    assert verdict["bounds"]["max_error"]["value"] == np.abs(e[r.time >= 0.1]).max()
    rows = Spec(0.1, 1.0, 0.5, 12.0).result_verdict(r)
    assert {b.key: b.value for b in rows.bounds} == pytest.approx(
        {k: b["value"] for k, b in verdict["bounds"].items()}, rel=1e-12)
    assert verdict["bounds"]["max_error"]["margin"] == pytest.approx(
        1.0 - verdict["bounds"]["max_error"]["value"])
    assert "esoservo: spec met" in err and "max_error: met: max |x1d - theta_true| for t >= 0.1 s" in err
    assert "margin +" in err and "wall time" in err and "wall" not in stdout
    # the same run against a bound it misses: MISSED with a negative margin, still exit 0
    rc, stdout, err = run(capsys, scenario(tmp_path, SPEC.format(max_error=1e-9), "miss.toml"),
                          "--set", STOP, "--out", tmp_path / "miss")
    assert rc == 0 and json.loads(stdout)["spec"]["met"] is False
    assert "esoservo: spec MISSED" in err and "max_error: MISSED" in err and "margin -" in err


@pytest.mark.parametrize("extra,expected", [
    ("[spec]\nsettling_time = 0.1\nmax_eror = 1e-3\n",
     "spec.max_eror: unknown key; accepted: settling_time, max_error, max_chatter, max_voltage; "
     "did you mean max_error"),
    ("[spec]\nsettling_time = -1.0\nmax_error = 1e-3\n", "spec.settling_time = -1.0: accepted: "),
    ("spec = 3\n", "spec: must be a table [spec]"),
])
def test_a_bad_spec_is_one_line_and_exit_2_before_the_run(tmp_path, capsys, extra, expected):
    out = tmp_path / "out"
    rc, stdout, err = run(capsys, scenario(tmp_path, extra), "--out", out)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and expected in lines[0], err
    assert stdout == "" and not out.exists()


@pytest.mark.parametrize("args,extra,expected", [
    (["--set", "simulation.stoptime=2"], "", "did you mean simulation.stop_time"),
    (["--set", "plnt.m=0.02"], "", "did you mean plant?"),
    ([], "[simulation]\nstoptime = 2.0\n", "unknown key 'stoptime'; accepted: "),
    ([], "[simulation]\nstoptime = 2.0\n", "did you mean stop_time"),
    ([], "[metric]\nerror = \"controller.z1\"\n", "did you mean metrics?"),
    ([], "[metrics]\nerror = \"controller.z1\"\naftr = 2.0\n", "did you mean after?"),
    ([], "[metrics]\nerror = \"controller.z1\"\nlast = 0.0\n", "metrics.last: needs a finite number of seconds > 0"),
    ([], "[[connections]]\nfrom = \"plant.theta\"\ntoo = \"controller.theta_meas\"\n", "did you mean to?"),
])
def test_every_key_has_did_you_mean(tmp_path, capsys, args, extra, expected):
    rc, _, err = run(capsys, scenario(tmp_path, extra), *args, "--out", tmp_path / "out")
    assert rc == 2 and expected in err and "Traceback" not in err, err


def test_stop_time_option(tmp_path, capsys):
    out = tmp_path / "out"
    rc, stdout, err = run(capsys, CASE, "--stop-time", "0.1", "--out", out)
    assert rc == 0, err
    assert json.loads((out / "run.json").read_text())["stop_time"] == 0.1
    assert "max_abs_z1_after_5s" in json.loads(stdout)["windows"]   # a 0.1 s run: named
    rc, _, err = run(capsys, CASE, "--stop-time", "0.1", "--set", "simulation.stop_time=0.2",
                     "--out", out)
    assert rc == 2 and "--stop-time 0.1 and --set simulation.stop_time=0.2" in err


@pytest.mark.parametrize("path,name", [
    ("out/tune/motor_a/scenario.toml", "motor_a"),
    ("out/tune/motor_a/best_attempt.toml", "motor_a_best_attempt"),
    ("scenarios/case1_pid.toml", "case1_pid"),
    ("plant_system/SystemStructure.ssd", "plant_system"),
    ("scenario_b.toml", "scenario_b"),
])
def test_the_output_folder_is_named_after_the_scenario(path, name):
    assert out_name(path) == name


def test_run_without_out_writes_into_the_folder_of_its_name(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.symlink(FMUS, tmp_path / "fmus")           # our FMUs, not built again here
    path = scenario(tmp_path / "tune" / "motor_a", "", "scenario.toml")
    rc, _, err = run(capsys, path, "--set", "simulation.stop_time=0.05")
    assert rc == 0, err
    assert (tmp_path / "out" / "motor_a" / "result.csv").is_file()


def test_the_master_keeps_spec_unread_for_the_application(tmp_path):
    sc = load_scenario(scenario(tmp_path, SPEC.format(max_error=2e-3)))
    assert sc.tables == {"spec": {"settling_time": 0.1, "max_error": 2e-3, "max_chatter": 0.5,
                                  "max_voltage": 12.0}}
    assert load_scenario(CASE).tables == {}
    with pytest.raises(ScenarioError, match=r"spec: must be a table \[spec\]"):
        load_scenario(scenario(tmp_path, "spec = [1, 2]\n", "bad.toml"))
    sc = load_scenario(scenario(tmp_path, "[metrics]\nerror = \"controller.z1\"\nafter = 2\nlast = 3\n",
                                "windows.toml"))
    assert sc.metrics == {"error": ["controller.z1"], "input": None, "after": 2.0, "last": 3.0}


class Bar:
    """A stand-in for esoservo.base.progress's bar: what the observer told it."""
    made = []

    def __init__(self, total=None, desc="", unit=""):
        self.total, self.desc, self.n, self.postfix, self.closed = total, desc, 0, "", False
        Bar.made.append(self)

    def update(self, n=1):
        self.n += n

    def set_postfix_str(self, s="", refresh=True):
        self.postfix = s

    def close(self):
        self.closed = True


def test_the_progress_bar_follows_the_master_chunk_by_chunk(tmp_path, monkeypatch):
    from esoservo.base import progress
    from esoservo.runs.run import run_report
    monkeypatch.setattr(progress, "progress", Bar)
    Bar.made.clear()
    run_report(CASE, tmp_path / "a", {"simulation.stop_time": "2.4"})   # 12,000 steps of 0.2 ms
    bar, = Bar.made
    assert bar.total == bar.n == 12_000 and bar.closed and bar.postfix == "t = 2.4 s"
    assert bar.desc == "run case1_ofceso.toml"
    run_report(CASE, tmp_path / "b", {"simulation.stop_time": "2.4"}, progress=False)
    run_report(CASE, tmp_path / "c", {"simulation.stop_time": "1.0"})     # 5,000 steps: too short
    assert len(Bar.made) == 1


def test_the_master_does_not_know_tqdm():
    from esoservo import cosim
    folder = os.path.dirname(cosim.__file__)
    for name in os.listdir(folder):
        if name.endswith(".py"):
            with open(os.path.join(folder, name), encoding="utf-8") as f:
                assert "tqdm" not in f.read(), name


def test_a_spec_the_system_cannot_be_judged_by_is_one_line():
    from esoservo.cosim import ConfigurationError
    from esoservo.runs.commandline import UsageError
    from esoservo.runs.run import _check_spec_columns

    class System:   # a loop with a true position but no controller.u
        def variable(self, ref):
            if ref == "controller.u":
                raise ConfigurationError(f"unknown variable '{ref}'")

    class Scenario:
        path, system = "loop.toml", System()

    _check_spec_columns(Scenario, Spec(1.0, 1e-3))            # max_error alone: judged
    with pytest.raises(UsageError, match=r"^loop.toml: \[spec\] bounds max_chatter's input "
                                         r"controller.u; this system has no controller.u$"):
        _check_spec_columns(Scenario, Spec(1.0, 1e-3, max_chatter=0.1))


def test_a_bad_spec_is_refused_before_any_fmu_is_built(tmp_path, capsys, monkeypatch):
    from esoservo.runs import workspace
    monkeypatch.chdir(tmp_path)         # no ./fmus here: a load would build our FMUs first
    monkeypatch.setattr(workspace, "_build_first_use", lambda *a: pytest.fail("built an FMU"))
    path = tmp_path / "bad.toml"
    path.write_text(CASE.read_text().replace('fmu = "../fmus/', 'fmu = "fmus/')
                    + "[spec]\nsettling_time = 1.0\nmax_error = 0.0\n")
    rc, _, err = run(capsys, path)
    assert rc == 2 and "bad.toml: spec.max_error = 0.0: accepted: a finite number > 0 (rad)" in err
    assert not (tmp_path / "fmus").exists() and not (tmp_path / "out").exists()
