"""Guards of `esoservo run` with our ESOController (esoservo/runs/guards.py): the step against
the controller's Ts before the run (exit 2, naming step_size and step_multiple),
step_multiple settable by --set, and the warnings metrics.json carries."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from esoservo.cli import main
from esoservo.controller_fmu.laws import Gains
from esoservo.cosim import read_csv
from esoservo.tune import scenario as sc
from esoservo.tune.motorfile import read_motor_file
from esoservo.tune.nominal import nominal_model

EXAMPLE = Path(__file__).parent / "data" / "motor_example.toml"


def written(tmp_path, fmus, gains=Gains(alpha=300, w0=1000), stop=0.5, **motor_changes) -> Path:
    motor = dataclasses.replace(read_motor_file(EXAMPLE), **motor_changes)
    nominal, _ = nominal_model(motor)
    path = tmp_path / "s.toml"
    path.write_text(sc.scenario_text(motor, nominal, "OFCESO", gains, 2e-4, fmus["DCMotor"].parent,
                                     tmp_path, stop_time=stop))
    return path


def test_a_step_that_is_not_a_whole_number_of_samples_is_refused_before_the_run(
        tmp_path, fmus, capsys):
    path = written(tmp_path, fmus)
    out = tmp_path / "out"
    assert main(["run", str(path), "--set", "controller.Ts=1e-3", "--out", str(out), "--native"]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1
    assert "simulation.step_size" in err[0] and "step_multiple = 5" in err[0] and "Ts = 0.001 s" in err[0]
    assert "rows x" not in captured.out          # refused before the size was announced
    assert not (out / "result.csv").exists()


def test_step_multiple_set_from_the_command_line(tmp_path, fmus, capsys):
    path = written(tmp_path, fmus)
    out = tmp_path / "out"
    assert main(["run", str(path), "--set", "controller.Ts=1e-3", "--set", "controller.step_multiple=5",
                 "--out", str(out), "--native", "--no-progress"]) == 0
    u = read_csv(out / "result.csv")["controller.u"]
    changes = np.nonzero(np.diff(u))[0] + 1
    assert len(changes) > 10 and np.all(changes % 5 == 0)     # u moves once every 5 base steps
    assert main(["run", str(path), "--set", "controller.step_multiple=0", "--out", str(out)]) == 2
    assert "controller.step_multiple" in capsys.readouterr().err


@pytest.mark.parametrize("gains,changes,expected,absent", [
    (Gains(alpha=1000, w0=2000), {"counts_per_rev": 4096}, "chatters", "limit"),
    (Gains(alpha=300, w0=1000), {"voltage_limit": 0.5}, "at its limit", "chatters"),
    (Gains(alpha=300, w0=1000, gamma=2000.0), {"counts_per_rev": 1024}, "still growing", "at its limit"),
])
def test_warnings_in_metrics_json(tmp_path, fmus, capsys, gains, changes, expected, absent):
    path = written(tmp_path, fmus, gains=gains, stop=1.0, **changes)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--native", "--no-progress"]) == 0
    warnings = json.loads((out / "metrics.json").read_text())["metrics"].get("warnings", [])
    assert any(expected in w for w in warnings), warnings
    assert not any(absent in w for w in warnings), warnings


def test_no_warning_for_the_tuned_example(tmp_path, fmus):
    path = written(tmp_path, fmus, gains=Gains(alpha=1000, w0=2000), stop=4.0)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--native", "--no-progress"]) == 0
    assert "warnings" not in json.loads((out / "metrics.json").read_text())["metrics"]
