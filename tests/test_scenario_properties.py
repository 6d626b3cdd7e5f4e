"""Property-based tests (hypothesis) of the scenario loader and the --set parser: any text
as a scenario file (TOML or SSD), any edit of a valid scenario, any --set string gives a
Scenario or one ScenarioError (our error type, one line per mistake), never another exception."""
import string
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from esoservo.cosim import Scenario, ScenarioError, load_scenario
from conftest import FMUS, SCENARIOS
from conftest import python_fmus
from esoservo.runs.commandline import UsageError, parse_overrides

CASE = SCENARIOS / "case1_ofceso.toml"
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def valid_text():
    return CASE.read_text().replace("../fmus/", str(FMUS) + "/")


def load_or_refuse(path, overrides=None):
    """load_scenario's outcome; fails the test on any exception but one ScenarioError
    (one line per problem found, each naming the file)."""
    try:
        result = load_scenario(path, overrides)
    except ScenarioError as e:
        lines = str(e).split("\n")
        assert all(line.startswith(f"{path}: ") for line in lines), str(e)
        assert len(set(lines)) == len(lines), str(e)
        assert "Traceback" not in str(e)
        return e
    assert isinstance(result, Scenario)
    return result


toml_values = st.one_of(
    st.integers(min_value=-2**80, max_value=2**80).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(lambda x: repr(x).replace("inf", "inf")),
    st.sampled_from(["nan", "inf", "-inf", "true", "false", "[]", "{}", '""', "1e400",
                     "-1e308", "5e-324", "0", "-0.0", "[1, 2]", '["plant.theta"]',
                     '"../fmus/DCMotor.fmu"', '"/dev/null"', '"/"', '"\\u0000"',
                     "1979-05-27T07:32:00Z", '{ fmu = "x" }']),
    st.text(max_size=30).map(lambda s: '"' + s.replace("\\", "\\\\").replace('"', '\\"')
                             .replace("\n", "\\n") + '"'),
)
keys = st.one_of(
    st.sampled_from(["start_time", "stop_time", "step_size", "output_interval", "algorithm",
                     "order", "record", "fmu", "step_multiple", "parameters", "law", "Ts",
                     "m", "J", "shape", "from", "to", "factor", "offset", "seed"]),
    st.text(alphabet=string.ascii_letters + "_-", min_size=1, max_size=12),
)


@SETTINGS
@given(text=st.text(max_size=400))
def test_any_text_as_a_toml_scenario(tmp_path, text):
    path = tmp_path / "any.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    load_or_refuse(path)


@SETTINGS
@given(data=st.binary(max_size=300))
def test_any_bytes_as_a_toml_scenario(tmp_path, data):
    path = tmp_path / "bytes.toml"
    path.write_bytes(data)
    load_or_refuse(path)


@SETTINGS
@given(text=st.text(max_size=400))
def test_any_text_as_an_ssd(tmp_path, text):
    path = tmp_path / "any.ssd"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    load_or_refuse(path)


@SETTINGS
@given(line=st.integers(min_value=0, max_value=60), key=keys, value=toml_values,
       mode=st.sampled_from(["replace", "insert"]))
def test_any_edit_of_a_valid_scenario(tmp_path, line, key, value, mode):
    lines = valid_text().splitlines()
    line %= len(lines)
    edit = f"{key} = {value}"
    if mode == "replace":
        lines[line] = edit
    else:
        lines.insert(line, edit)
    path = tmp_path / "edited.toml"
    path.write_text("\n".join(lines) + "\n")
    load_or_refuse(path)


@SETTINGS
@given(pairs=st.lists(st.one_of(
    st.text(max_size=60),
    st.builds(lambda k, v: f"{k}={v}",
              st.sampled_from(["simulation.stop_time", "simulation.start_time",
                               "simulation.step_size", "simulation.output_interval",
                               "simulation.record", "simulation.order", "simulation.algorithm",
                               "plant.m", "plant.J", "controller.law", "controller.Ts",
                               "plant.noise_seed", "reference.shape", "plant.theta",
                               "controller.u", "simulation.nothing", "nothing.x", "plant."]),
              st.one_of(st.text(max_size=30), toml_values))), max_size=4))
def test_any_set_strings(tmp_path, pairs):
    path = tmp_path / "case.toml"
    if not path.exists():
        path.write_text(valid_text())
    try:
        overrides = parse_overrides(pairs)
    except UsageError as e:
        assert "\n" not in str(e)
        return
    load_or_refuse(path, overrides)


def test_the_valid_scenario_loads(tmp_path):
    """The strategies above start from a scenario that loads (else they test nothing)."""
    path = tmp_path / "valid.toml"
    path.write_text(valid_text())
    assert isinstance(load_or_refuse(path), Scenario)


@pytest.fixture(scope="module")
def valid_ssd(tmp_path_factory):
    """case 1 exported and unpacked: a SystemStructure.ssd with its FMUs beside it."""
    import zipfile
    from esoservo.cosim.ssp_export import export_ssp
    folder = tmp_path_factory.mktemp("ssd")
    export_ssp(CASE, folder / "case1.ssp")
    with zipfile.ZipFile(folder / "case1.ssp") as z:
        z.extractall(folder / "unpacked")
    return folder / "unpacked" / "SystemStructure.ssd"


@SETTINGS
@given(which=st.integers(min_value=0, max_value=10_000),
       value=st.one_of(st.text(max_size=20), toml_values))
def test_any_attribute_edit_of_a_valid_ssd(valid_ssd, which, value):
    """Replace the value of one attribute of the SSD by anything."""
    import re
    from xml.sax.saxutils import quoteattr
    text = valid_ssd.read_text()
    attributes = list(re.finditer(r'="([^"]*)"', text))
    m = attributes[which % len(attributes)]
    edited = valid_ssd.with_name("edited.ssd")
    try:
        edited.write_text(text[:m.start()] + "=" + quoteattr(value) + text[m.end():])
        load_or_refuse(edited)
    finally:
        edited.unlink()
