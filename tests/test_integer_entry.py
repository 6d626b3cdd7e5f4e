"""Values outside what a variable holds are refused where they enter, in one line that
names the variable and the accepted range: the FMI type's range for integers (32-bit
for FMI 2 Integer / FMI 3 Int32) narrowed by the min/max the model description
declares, and the declared min/max of Reals. Every entry passes through
esoservo.cosim.values.coerce: scenario files, --set overrides (parse_value first), SSP parameter
bindings; so each entry is tested, the command line included."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from esoservo.cosim import ScenarioError, load_scenario
from esoservo.cosim.errors import ConfigurationError
from esoservo.cosim.values import accepted_range, coerce, parse_value
from esoservo.controller_fmu.laws import LAWS

LAW_RANGE = f"[0, {len(LAWS) - 1}]"   # the law parameter's declared bounds: one per law

INT32 = "[-2147483648, 2147483647]"
REPO = Path(__file__).resolve().parent.parent

SCENARIO = """
[simulation]
stop_time = 0.001
step_size = 2e-4
order = ["plant", "controller"]
record = ["plant.theta_true"]

[instances.plant]
fmu = "{plant}"
[instances.plant.parameters]
{plant_parameters}

[instances.controller]
fmu = "{controller}"
[instances.controller.parameters]
{controller_parameters}

[[connections]]
from = "plant.theta"
to = "controller.theta_meas"
[[connections]]
from = "controller.u"
to = "plant.u"
"""


def scenario(tmp_path, fmus, plant="", controller="", name="s.toml"):
    path = tmp_path / name
    path.write_text(SCENARIO.format(plant=fmus["DCMotor"].as_posix(),
                                    controller=fmus["ESOController"].as_posix(),
                                    plant_parameters=plant, controller_parameters=controller))
    return path


@pytest.fixture(scope="module")
def variables(fmus):
    return {model: {v.name: v for v in read_model_description(str(path)).modelVariables}
            for model, path in fmus.items()}


# ---- the checks themselves ------------------------------------------------------------------
def test_accepted_ranges_follow_type_and_declared_bounds(variables):
    assert accepted_range(variables["ESOController"]["law"]) == (0, len(LAWS) - 1)
    assert accepted_range(variables["DCMotor"]["noise_seed"]) == (-2**31, 2**31 - 1)
    assert accepted_range(variables["DCMotor"]["encoder_counts"]) == (0, 2**31 - 1)
    assert accepted_range(variables["DCMotor"]["m"]) == (0.0, None)
    assert accepted_range(variables["DCMotor"]["u"]) == (None, None)


@pytest.mark.parametrize("value", [2**31, -2**31 - 1, 4294967297, 10**30, 1e20, -1e20])
def test_integer_outside_32_bits_is_refused(variables, value):
    with pytest.raises(ConfigurationError) as err:
        coerce(variables["DCMotor"]["noise_seed"], value, "plant.noise_seed")
    text = str(err.value)
    assert text.startswith("plant.noise_seed: ") and INT32 in text and "\n" not in text


@pytest.mark.parametrize("value", [2**31 - 1, -2**31, 0, 7.0])
def test_integer_inside_32_bits_is_accepted_as_int(variables, value):
    got = coerce(variables["DCMotor"]["noise_seed"], value, "plant.noise_seed")
    assert got == value and type(got) is int


def test_huge_integer_for_a_real_is_one_line(variables):
    with pytest.raises(ConfigurationError) as err:
        coerce(variables["DCMotor"]["u"], 10**400, "plant.u")
    assert "double range" in str(err.value) and len(str(err.value)) < 200


@pytest.mark.parametrize("text", ["4294967297", "1e20", "2147483648", str(len(LAWS))])
def test_parse_value_refuses_integers_out_of_range(variables, text):
    with pytest.raises(ConfigurationError) as err:
        parse_value(variables["ESOController"]["law"], text, "controller.law")
    assert LAW_RANGE in str(err.value)


# ---- each entry -------------------------------------------------------------------------------
@pytest.mark.parametrize("controller, plant, words", [
    ("law = 4294967297", "", "controller.law: 4294967297 is outside the accepted range"),
    ("law = -1", "", LAW_RANGE),
    ("", "noise_seed = 1e20", INT32),
    ("", "noise_seed = 2147483648", INT32),
    ("", "encoder_counts = -1", "[0, 2147483647]"),
    ("", "m = -0.02", ">= 0.0"),
])
def test_scenario_file_values_out_of_range(tmp_path, fmus, controller, plant, words):
    path = scenario(tmp_path, fmus, plant=plant, controller=controller)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_scenario_file_values_in_range_load(tmp_path, fmus):
    path = scenario(tmp_path, fmus, plant="noise_seed = 2147483647\nencoder_counts = 4096",
                    controller="law = 1")
    sc = load_scenario(path)
    assert sc is not None


@pytest.mark.parametrize("key, text, words", [
    ("controller.law", "4294967297", LAW_RANGE), ("plant.noise_seed", "100000000000000000000", INT32),
    ("plant.noise_seed", "1e20", INT32)])
def test_set_override_out_of_range(tmp_path, fmus, key, text, words):
    path = scenario(tmp_path, fmus)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path, {key: text})
    assert key in str(err.value) and words in str(err.value)


def test_command_line_set_refuses_a_wrapping_law_with_one_line_and_exit_2(tmp_path, fmus):
    path = scenario(tmp_path, fmus)
    done = subprocess.run(
        [sys.executable, "-m", "esoservo.cli", "run", str(path), "--set",
         "controller.law=4294967297", "--out", str(tmp_path / "out"), "--no-progress"],
        capture_output=True, text=True, timeout=120, cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)})
    assert done.returncode == 2, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    assert "controller.law" in done.stderr and LAW_RANGE in done.stderr
    assert not (tmp_path / "out" / "result.csv").exists()


def test_ssp_parameter_binding_out_of_range(tmp_path, fmus):
    from esoservo.cosim.ssp import load_ssp
    from esoservo.cosim.ssp_export import export_ssp
    source = scenario(tmp_path, fmus, controller="law = 2")
    ssp = tmp_path / "s.ssp"
    export_ssp(source, ssp)
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                start = text.index('name="law"')
                at = text.index('value="2"', start)
                text = text[:at] + 'value="4294967297"' + text[at + len('value="2"'):]
                data = text.encode()
            zout.writestr(item, data)
    load_ssp(ssp)                                   # the exported one loads
    with pytest.raises((ConfigurationError, ScenarioError)) as err:
        load_ssp(bad)
    assert "law" in str(err.value) and LAW_RANGE in str(err.value)
