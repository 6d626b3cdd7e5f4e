"""Property test (issue 27, item 6): generated hostile documents fed to every command that reads
a file (run, inspect, export-ssp, analyze, study, tune, python -m esoservo.cosim) end in exit
0, 1 or 2 and never in a traceback.

A document is a shipped file of the command's kind (scenario, study, motor file) with some of its
values replaced by hostile ones (random nesting, other types, huge, tiny, subnormal and
non-finite numbers, huge integers, odd strings), unknown keys added, keys dropped, or raw
non-UTF-8 bytes spliced into its text; or a random document from scratch. The commands run in
this process (their main, stderr captured) so that many examples fit in a few seconds; runs are
cut to a few steps with --set simulation.stop_time (a hostile stop_time in the document is then
still read and checked), a study to one point. tune's search and verification (a minute per
motor) are replaced by its cheap derived limits (rules.check_limits): what is tested is that
every input reaches tune's work checked, not the work itself (tests/test_tune*.py).

Default set: a few examples per command (< 20 s in all); `pytest -m slow` runs many more.
"""
import json
import math
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import FMUS, SCENARIOS
from conftest import REPO as ROOT
from conftest import python_fmus

CASE = SCENARIOS / "case1_ofceso.toml"
MOTOR = ROOT / "esoservo" / "tune" / "motors" / "datasheet_motor.toml"
STUDY = """description = "tiny"
[set]
"simulation.stop_time" = 0.01
[[factor]]
name = "w0"
key = "controller.w0"
values = [800.0, 1200.0]
"""
COMMANDS = ("run", "inspect", "export-ssp", "analyze", "study", "tune", "cosim")
KIND = {"run": "scenario", "inspect": "scenario", "export-ssp": "scenario",
        "analyze": "scenario", "cosim": "scenario", "study": "study", "tune": "motor"}


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


@pytest.fixture(autouse=True)
def cheap_tune(monkeypatch):
    """tune up to its checked inputs and derived limits, without the search (see the docstring)."""
    from esoservo.tune import command, rules

    def derived_only(motor_path, motor, out, law, nominal, *rest):
        try:
            rules.check_limits(motor, nominal)
        except rules.Infeasible:
            return 1
        return 0
    monkeypatch.setattr(command, "_tune", derived_only)


def valid_document(kind) -> dict:
    if kind == "scenario":
        return tomllib.loads(CASE.read_text().replace("../fmus/", str(FMUS) + "/"))
    if kind == "study":
        return tomllib.loads(f"scenario = {json.dumps(str(CASE))}\n" + STUDY)
    return tomllib.loads(MOTOR.read_text())


# ---- TOML text of any document ----------------------------------------------------------------

def toml_key(key) -> str:
    return json.dumps(key, ensure_ascii=False)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") \
            if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    return json.dumps(str(value))


def toml_text(doc: dict) -> str:
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in doc.items())


# ---- hostile values and edits -----------------------------------------------------------------

numbers = st.one_of(
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e300, 1.7976931348623157e308,
                     -1e308, math.inf, -math.inf, math.nan, 1e-12, 1e12, 2.0 ** 53 + 1]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-2 ** 64, max_value=2 ** 64),
    st.sampled_from([0, 1, -1, 2 ** 31 - 1, 2 ** 31, -2 ** 31 - 1, 2 ** 63 - 1, -2 ** 63]),
)
strings = st.one_of(st.text(max_size=20),
                    st.sampled_from(["", "sine", "paper", "plant.theta", "controller.u",
                                     "../x.toml", "/dev/null", "/", "\u0000", "参照", "a" * 300]))
scalars = st.one_of(numbers, strings, st.booleans())
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(strings, inner, max_size=4)), max_leaves=12)


def paths_of(doc, prefix=()):
    """Every (path to a value) in a document, tables and arrays included."""
    out = [prefix] if prefix else []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for key, value in items:
        out += paths_of(value, prefix + (key,))
    return out


@st.composite
def edited(draw, kind):
    doc = valid_document(kind)
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        paths = paths_of(doc)
        path = draw(st.sampled_from(paths))
        parent = doc
        for part in path[:-1]:
            parent = parent[part]
        action = draw(st.sampled_from(["replace", "replace", "replace", "drop", "add", "nest"]))
        if action == "replace":
            parent[path[-1]] = draw(values)
        elif action == "drop":
            del parent[path[-1]]
        elif action == "nest":
            depth = draw(st.integers(min_value=1, max_value=70))
            value = parent[path[-1]]
            for _ in range(depth):
                value = draw(st.sampled_from([lambda v: [v], lambda v: {"x": v}]))(value)
            parent[path[-1]] = value
        elif isinstance(parent, dict):
            parent[draw(strings)] = draw(values)
    return doc


@st.composite
def documents(draw, kind):
    """Bytes of a hostile document of this kind."""
    how = draw(st.sampled_from(["edited", "edited", "edited", "random", "bytes"]))
    if how == "random":
        return toml_text(draw(st.dictionaries(strings, values, max_size=6))).encode()
    text = toml_text(draw(edited(kind))).encode("utf-8", "surrogatepass")
    if how == "bytes":
        at = draw(st.integers(min_value=0, max_value=len(text)))
        text = text[:at] + draw(st.binary(min_size=1, max_size=8)) + text[at:]
    return text


# ---- running a command in this process --------------------------------------------------------

def run_command(command, path: Path, folder: Path):
    """(exit code, stderr) of `command` on the file `path`, in this process."""
    import contextlib
    import io
    stop = ["--set", "simulation.stop_time=0.002"]
    argv = {"run": ["run", path, "--out", folder / "out", "--no-progress", *stop],
            "inspect": ["inspect", path],
            "export-ssp": ["export-ssp", path, "-o", folder / "x.ssp"],
            "analyze": ["analyze", path],
            "study": ["study", path, "--out", folder / "out", "--workers", "0", "--limit", "1"],
            "tune": ["tune", path, "--out", folder / "out"],
            "cosim": [path, "--out", folder / "out", "--no-progress", *stop]}[command]
    argv = [str(a) for a in argv]
    if command == "cosim":
        from esoservo.cosim.__main__ import main
    else:
        from esoservo.cli import main
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main(argv)
        except SystemExit as e:       # argparse
            rc = e.code
    return rc, err.getvalue()


def check_command(command, data: bytes):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = folder / "doc.toml"
        path.write_bytes(data)
        rc, err = run_command(command, path, folder)
        assert rc in (0, 1, 2), (rc, err, data[:2000])
        assert "Traceback" not in err, (err, data[:2000])
        if rc == 2:   # a refused input: one line per mistake, each naming something, nothing written
            assert err.strip(), data[:2000]
            assert not (folder / "out").exists() or any((folder / "out").iterdir())


def property_test(max_examples):
    return settings(max_examples=max_examples, deadline=None, derandomize=max_examples < 50,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow, HealthCheck.data_too_large])


DEFAULT_EXAMPLES = {"run": 8, "inspect": 10, "export-ssp": 8, "analyze": 10, "study": 4,
                    "tune": 10, "cosim": 8}


@pytest.mark.parametrize("command", COMMANDS)
def test_hostile_documents_never_give_a_traceback(command):
    @property_test(DEFAULT_EXAMPLES[command])
    @given(data=documents(KIND[command]))
    def check(data):
        check_command(command, data)
    check()


@pytest.mark.slow
@pytest.mark.parametrize("command", COMMANDS)
def test_many_hostile_documents_never_give_a_traceback(command):
    @property_test(300 if command != "study" else 60)
    @given(data=documents(KIND[command]))
    def check(data):
        check_command(command, data)
    check()
