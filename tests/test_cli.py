"""The esoservo command line: scenario mistakes give one clear line, no traceback, non-zero exit;
a run writes its result, metadata and metrics."""
import json
import subprocess
import sys

import pytest

from conftest import FMUS, SCENARIOS
from conftest import REPO as ROOT
from conftest import python_fmus

CASE = SCENARIOS / "case1_ofceso.toml"


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def esoservo(*args, cwd=ROOT):
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)
    return done.returncode, done.stdout, done.stderr


def one_line_error(stderr):
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr
    assert len(lines) == 1, stderr
    return lines[0]


def test_run_writes_result_metadata_and_metrics(tmp_path):
    rc, out, err = esoservo("run", CASE, "--set", "simulation.stop_time=0.2", "--set", "plant.m=0.025",
                            "--out", tmp_path, "--no-progress")
    assert rc == 0, err
    header = (tmp_path / "result.csv").read_text().splitlines()[0]
    assert header.startswith('"time","reference.x1d"')
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["instances"]["plant"]["parameters"]["m"] == 0.025
    assert run["stop_time"] == 0.2 and run["completed"]
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["units"]["max_abs_z1"] == "rad"
    assert 0 < metrics["metrics"]["max_abs_z1"] < 1e-2


def _scenario_with(tmp_path, old, new):
    text = CASE.read_text().replace("../fmus/", str(FMUS) + "/")
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("old,new,expected", [
    ('fmu = "../fmus/DCMotor.fmu"', 'fmu = "../fmus/NoSuchMotor.fmu"', "NoSuchMotor.fmu"),
    ('from = "plant.theta"', 'from = "plant.angle"', "angle"),
    ("law = 2", 'law = "fast"', "law"),
    ("step_size = 2e-4", "step_size = 3e-4", "step_size"),
])
def test_scenario_mistakes_give_one_line_and_exit_2(tmp_path, old, new, expected):
    old = old.replace("../fmus/", str(FMUS) + "/")
    new = new.replace("../fmus/", str(FMUS) + "/")
    rc, _, err = esoservo("run", _scenario_with(tmp_path, old, new), "--out", tmp_path / "out")
    assert rc == 2
    assert expected in one_line_error(err)


@pytest.mark.parametrize("override,expected", [
    ("plant.mass=3", "mass"),
    ("controller.law=abc", "law"),
    ("nodot", "instance.variable=value"),
    ("ghost.m=1", "ghost"),
])
def test_bad_overrides_give_one_line_and_exit_2(tmp_path, override, expected):
    rc, _, err = esoservo("run", CASE, "--set", override, "--out", tmp_path)
    assert rc == 2
    assert expected in one_line_error(err)


def test_missing_scenario_file(tmp_path):
    rc, _, err = esoservo("run", tmp_path / "nothing.toml")
    assert rc == 2 and "does not exist" in one_line_error(err)


def test_a_failing_fmu_stops_the_run_keeps_the_results_and_exits_1(tmp_path, monkeypatch, capsys):
    # the controller refuses a communication step that is not a whole number of samples;
    # `esoservo run` refuses it before the run (esoservo/runs/guards.py, exit 2), so the guard
    # is switched off here to see the FMU's own refusal mid-run handled
    from esoservo.cli import main
    from esoservo.runs import guards
    args = ["run", str(CASE), "--set", "simulation.stop_time=0.01", "--set", "controller.Ts=3e-4",
            "--out", str(tmp_path), "--no-progress"]
    assert main(args) == 2 and "step_multiple" in capsys.readouterr().err
    monkeypatch.setattr(guards, "step_problems", lambda scenario: [])
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 1
    assert "controller" in err and "fmi2DoStep" in err and "Ts" in err and "Traceback" not in err
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["completed"] is False
    assert (tmp_path / "result.csv").read_text().count("\n") >= 2   # header and t = 0


def test_plot_writes_a_png(tmp_path):
    rc, _, err = esoservo("run", CASE, "--set", "simulation.stop_time=0.05", "--out", tmp_path,
                          "--no-progress")
    assert rc == 0, err
    rc, out, err = esoservo("plot", tmp_path / "result.csv", "controller.z1", "-o", tmp_path / "z1.png")
    assert rc == 0, err
    assert (tmp_path / "z1.png").read_bytes()[:4] == b"\x89PNG"
    rc, _, err = esoservo("plot", tmp_path / "result.csv", "controller.nothing")
    assert rc == 2 and "controller.nothing" in one_line_error(err)


def test_an_internal_error_is_not_reported_as_bad_input(tmp_path, monkeypatch):
    """Only our own error types (UsageError, cosim's ConfigurationError) mean exit 2; a
    ValueError from a bug propagates (a traceback, exit 1), never 'esoservo: error: ...'."""
    import esoservo.cosim.ssp_export
    from esoservo.cli import main

    def broken(*args, **kwargs):
        raise ValueError("a bug, not the user's mistake")
    monkeypatch.setattr(esoservo.cosim.ssp_export, "export_ssp", broken)
    with pytest.raises(ValueError, match="a bug"):
        main(["export-ssp", str(CASE), "-o", str(tmp_path / "x.ssp")])


def test_every_command_has_its_handler_in_the_table(monkeypatch):
    """cli.py is the parsers and the table {command: handler}: each parsed command has one
    entry, and each entry names a function that exists in its room."""
    import argparse
    from esoservo import cli
    seen = {}

    def capture(self, argv=None, namespace=None):
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                seen.update(action.choices)
        raise SystemExit(0)
    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert set(seen) == set(cli.COMMANDS)
    for command in cli.COMMANDS:
        assert callable(cli._handler(command)), command


def test_build_without_a_c_compiler_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    """Every build has the C FMI layer (the rules' one applier): without a compiler `esoservo
    build` builds nothing (no pythonfmu library alone) and says so in one line naming what it
    looked for."""
    from esoservo import cli
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(empty))
    out = tmp_path / "fmus"
    assert cli.main(["build", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(word in err[0] for word in ("$CC", "gcc", "cc")), err
    assert not any(out.glob("**/*.fmu"))
