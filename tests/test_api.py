"""The Python API (esoservo.api, esoservo.run): what `esoservo run` prints and writes, with
numbers in and numpy arrays out; bad input one ValueError line naming the thing at fault; the
README's example executed; `import esoservo` loads neither numpy nor fmpy."""
from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import esoservo
from esoservo import api
from esoservo.cli import main
from esoservo.cosim import read_csv

REPO = Path(__file__).resolve().parent.parent
EXAMPLE_STUDY = REPO / "examples" / "observer_gain.toml"
MOTOR = Path(__file__).parent / "data" / "motor_example.toml"


@pytest.fixture
def workspace(scenario_dir, monkeypatch):
    """The tests' project folder (scenarios/ beside fmus/, conftest) as the current folder:
    shipped scenarios by name take our FMUs from its fmus/ (native builds in fmus/native/)."""
    monkeypatch.chdir(scenario_dir.parent)
    return scenario_dir.parent


def _printed_json(text: str) -> dict:
    """The JSON object `esoservo run` printed (stdout may hold other lines around it)."""
    return json.loads(text[text.index("{"):text.rindex("}") + 1])


def test_import_esoservo_loads_neither_numpy_nor_fmpy_and_run_is_lazy():
    code = ("import sys, esoservo; before = {m for m in ('numpy', 'fmpy', 'esoservo.api') if m in sys.modules}; "
            "f = esoservo.run; import esoservo.tune, esoservo.study; "
            "print(sorted(before), f is esoservo.api.run, callable(f), "
            "esoservo.tune.__name__, esoservo.study.__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=REPO).stdout.split()
    assert out == ["[]", "True", "True", "esoservo.tune", "esoservo.study"]
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        esoservo.nothing


def test_overrides_keep_numbers_exact_and_say_what_is_accepted():
    text = api.overrides_text({"plant.m": 2e-3, "a.b": 0.1 + 0.2, "a.n": 3, "a.t": True,
                               "a.f": np.float64(1 / 3), "a.i": np.int64(7), "a.s": "0.5"})
    assert text == {"plant.m": "0.002", "a.b": "0.30000000000000004", "a.n": "3", "a.t": "true",
                    "a.f": repr(1 / 3), "a.i": "7", "a.s": "0.5"}
    assert float(text["a.b"]) == 0.1 + 0.2 and float(text["a.f"]) == 1 / 3   # no digit lost
    for bad, words in (([("plant.m", 1)], "accepted: a dict"), ({"m": 1}, "key 'm'"),
                       ({"plant.m": [1]}, "set['plant.m'] = [1]: accepted: a number"),
                       ({"plant.m": None}, "None")):
        with pytest.raises(api.InputError, match=re.escape(words)) as err:
            api.overrides_text(bad)
        assert "\n" not in str(err.value) and isinstance(err.value, ValueError)


def test_run_by_name_with_numbers_equals_the_command_line(workspace, capsys):
    """esoservo.run("case1_ofceso", set={number}) = `esoservo run case1_ofceso --set text`:
    the same metrics as printed, the same columns as result.csv, the number set exactly."""
    assert main(["run", "case1_ofceso", "--native", "--set", "plant.m=0.0021",
                 "--set", "simulation.stop_time=0.6", "--out", "out/cli", "--no-progress"]) == 0
    printed = _printed_json(capsys.readouterr().out)
    printed = printed.get("metrics", printed)
    result = esoservo.run("case1_ofceso", set={"plant.m": 2.1e-3}, stop_time=0.6, out="out/api")
    assert result.out == Path("out/api") and result.completed
    assert result.metadata["instances"]["plant"]["parameters"]["m"] == 2.1e-3
    assert result.metadata["stop_time"] == 0.6
    cli = read_csv(workspace / "out" / "cli" / "result.csv")   # the master's own reader
    assert result.names == cli.names and len(result) == len(cli) == 3001
    np.testing.assert_array_equal(result.time, cli.time)
    for name in cli.names:
        np.testing.assert_array_equal(result[name], cli[name])
        assert result[name].dtype == np.float64 and result[name].shape == (3001,)
    ours = {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in result.metrics.items()}
    ours.pop("wall_time", None), printed.pop("wall_time", None)   # this machine's, not a result
    assert result.warnings == printed.pop("warnings", [])
    assert ours == printed
    # the metric from the arrays, independently: max |x1d - theta_true| over the run
    assert result.metrics["max_abs_true_error"] == np.max(np.abs(result["reference.x1d"] - result["plant.theta_true"]))
    assert result.units["time"] == "s" and result.units["controller.u"] == "V"
    assert result.units["plant.omega"] == "rad/s" and result.metric_units["max_abs_z1"] == "rad"
    assert result.spec is None                  # case 1 has no [spec]
    assert "max_abs_z1_last_10s" in result.windows   # a 0.6 s run does not fill the 10 s window
    frame = result.to_pandas()
    assert list(frame.columns) == ["time"] + cli.names and frame.attrs["units"]["controller.u"] == "V"
    np.testing.assert_array_equal(frame["controller.z1"].to_numpy(), cli["controller.z1"])
    assert "3001 rows x 9 columns, completed" in repr(result)
    with pytest.raises(KeyError, match="did you mean 'controller.u'|did you mean controller.u"):
        result["controller.uu"]


def test_to_pandas_without_pandas_is_one_clear_line(workspace, monkeypatch):
    result = esoservo.run("case1_ofceso", stop_time=0.01, out="out/nopandas")
    monkeypatch.setitem(sys.modules, "pandas", None)   # import pandas fails as if not installed
    with pytest.raises(ImportError) as err:
        result.to_pandas()
    assert str(err.value) == ("RunResult.to_pandas() needs pandas (pip install pandas); without "
                              "it, result.time and result[name] are numpy arrays")


@pytest.mark.parametrize("call, words", [
    (lambda: api.run("case1_ofcseo"), "scenario file case1_ofcseo does not exist; the shipped "
                                     "scenarios"),
    (lambda: api.run("case1_ofcseo"), "did you mean case1_ofceso"),
    (lambda: api.run(3), "scenario = 3: accepted: the path of a scenario file"),
    (lambda: api.run("case1_ofceso", stop_time=-1.0), "stop_time = -1.0: accepted: a number > 0 (s)"),
    (lambda: api.run("case1_ofceso", stop_time=True), "stop_time = True"),
    (lambda: api.run("case1_ofceso", stop_time=1.0, set={"simulation.stop_time": 2}),
     "stop_time = 1.0 and set[\"simulation.stop_time\"] = 2: give one of them"),
    (lambda: api.run("case1_ofceso", set={"plant.mm": 1.0}, out="out/bad"), "did you mean plant.m?"),
    (lambda: api.run("case1_ofceso", set={"plant.m": "heavy"}, out="out/bad"), "override plant.m"),
    (lambda: api.run("case1_ofceso", signals=["U.csv"]), "signals = ['U.csv']: accepted: a dict"),
    (lambda: api.tune(MOTOR, law="fuzzy"), "law 'fuzzy' is not one of"),
    (lambda: api.tune(MOTOR, workers=-1), "workers = -1: accepted: a whole number >= 0"),
    (lambda: api.tune(42), "motor = 42: accepted: the path of a motor file or a dict"),
    (lambda: api.tune({"motor": 1.9}), "motor['motor'] = '1.9': accepted: a table"),
    (lambda: api.tune({"motor": {"resistance": [1.9]}}), "motor['motor']['resistance']"),
    (lambda: api.tune("no_such_motor.toml"), "no_such_motor.toml: motor file not found"),
    (lambda: api.study("sensr"), "did you mean sensor"),
    (lambda: api.study("sensor", limit=0), "limit = 0: accepted: a whole number >= 1"),
    (lambda: api.study("sensor", set={"plant.noise": 1.0}), "plant.noise"),
])
def test_bad_input_is_one_value_error_line_naming_it(workspace, call, words):
    with pytest.raises(ValueError) as err:
        call()
    text = str(err.value)
    assert words in text and "\n" not in text, text
    assert not (workspace / "out" / "bad").exists()   # refused before anything ran


def test_a_motor_dict_is_written_as_the_motor_file_it_means(tmp_path):
    """api.tune's dict -> out/motor.toml: TOML reads it back to the same dict (numbers exact),
    and the motor file reader sees the same motor as in the file the dict came from."""
    from esoservo.api.motor import motor_path
    from esoservo.tune.motorfile import read_motor_file
    doc = tomllib.loads(MOTOR.read_text())
    doc["motor"]["torque_constant"] = 0.1 + 0.2     # a float with 17 digits
    doc["reference"]["shape"] = 'sine'
    path = motor_path(doc, tmp_path, api.InputError)
    assert path == tmp_path / "motor.toml"
    assert tomllib.loads(path.read_text()) == doc
    original = read_motor_file(MOTOR)
    written = read_motor_file(path)
    assert written.torque_constant == 0.1 + 0.2
    assert {k: v for k, v in vars(written).items() if k not in ("path", "torque_constant")} == \
        {k: v for k, v in vars(original).items() if k not in ("path", "torque_constant")}
    # a non-finite number is written as TOML's nan/inf, which the reader names as not finite
    doc["motor"]["resistance"] = float("inf")
    with pytest.raises(ValueError, match=r"\[motor\] resistance = inf Ohm: must be finite"):
        read_motor_file(motor_path(doc, tmp_path, api.InputError))


def test_study_rows_are_runs_csv_and_a_second_call_runs_nothing(workspace, tmp_path):
    study = tmp_path / "observer_gain.toml"   # the example, its scenario the tests' copy
    study.write_text(EXAMPLE_STUDY.read_text().replace('"../scenarios/', f'"{workspace}/scenarios/'))
    first = api.study(study, out=tmp_path / "out", limit=3, log=None)
    assert first.counts == {"ok": 3} and len(first.rows) == 3
    with open(tmp_path / "out" / "runs.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [r["point"] for r in first.rows] == [int(r["point"]) for r in table] == [0, 1, 2]
    for row, line in zip(first.rows, table):
        assert row["alpha"] == float(line["alpha"])   # a dimensionless column: no "[1]" and row["law"] == line["law"]
        assert row["max_abs_true_error"] == float(line["max_abs_true_error [rad]"])
        rec = json.loads((tmp_path / "out" / "runs" / f"{line['key']}.json").read_text())
        assert rec["overrides"]["controller.alpha"] == repr(row["alpha"])
    frame = first.to_pandas()
    assert list(frame["law"]) == ["DOFC", "OFCESO", "DOFC"] and frame.attrs["units"]["alpha"] == ""   # dimensionless: no unit
    stored = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "out" / "runs").iterdir()}
    again = api.study(study, out=tmp_path / "out", limit=3, log=None)
    assert again.rows == first.rows or all(
        a.keys() == b.keys() for a, b in zip(again.rows, first.rows))
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "out" / "runs").iterdir()} == stored


def test_a_stored_spec_verdict_is_read_back_as_the_verdict(workspace):
    """A run whose metrics.json holds a verdict (Verdict.to_dict(), as `esoservo run` stores a
    scenario's [spec]) gives that Verdict, the same lines as the one it came from."""
    from esoservo.runs.spec import Spec
    result = esoservo.run("case1_ofceso", stop_time=0.4, out="out/spec")
    spec = Spec.from_table({"settling_time": 0.2, "max_error": 1e-3, "max_chatter": 1e-3,
                            "max_voltage": 12.0})
    verdict = spec.result_verdict(read_csv(result.out / "result.csv"))
    doc = json.loads((result.out / "metrics.json").read_text())
    doc["spec"] = verdict.to_dict()
    (result.out / "metrics.json").write_text(json.dumps(doc))
    again = type(result).read(result.out)
    assert again.spec is not None and again.spec.lines() == verdict.lines()
    assert again.spec.met == verdict.met and "spec" in repr(again)


def _readme_python_api_block() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text[text.index("\n## Python API"):]
    section = section[:section.index("\n## ", 1)]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "the README's Python API section has no ```python block"
    return blocks[0]


def test_the_readmes_python_api_example_runs(workspace, capsys):
    code = _readme_python_api_block()
    namespace = {}
    exec(compile(code, "README.md (Python API)", "exec"), namespace)
    result = namespace["result"]
    assert result.completed and result.metrics["max_abs_true_error"] > 0
    assert (result.out / "report.html").is_file()


def test_the_callers_matplotlib_backend_is_kept(workspace):
    """The commands draw with Agg (matplotlib.use("Agg") in their modules); a backend the caller
    chose (here svg, by MPLBACKEND; a notebook's inline one the same way) is in use after a call."""
    import os
    code = ("import matplotlib, matplotlib.pyplot as plt, esoservo; "
            "esoservo.run('case1_ofceso', stop_time=0.01, out='out/backend'); "
            "import esoservo.runs.figures; print(matplotlib.get_backend(), plt.get_backend())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=workspace, env={**os.environ, "MPLBACKEND": "svg"}).stdout.split()
    assert out == ["svg", "svg"]
