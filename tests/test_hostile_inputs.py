"""Hostile or careless input to `esoservo`: one line, exit 2, before any work, nothing
overwritten; an internal bug is not dressed up as bad input.

Each case is a real command line run (a subprocess) on our FMUs or on archives made from
them: FMUs without a binary for this platform or with absolute / backslash / symlink /
outside entries, extreme simulation times, long or odd instance names, deeply nested and
duplicate-name SSDs, a zip bomb, export-ssp onto its own inputs.
"""
import os
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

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
                          capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    return done.returncode, done.stdout, done.stderr


def refused(*args):
    """Run; assert exit 2 with exactly one stderr line, no traceback, no run; the line."""
    rc, out, err = esoservo(*args)
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2 and "Traceback" not in err and len(lines) == 1, (rc, err)
    assert "rows x" not in out
    return lines[0]


def scenario(tmp_path, text_edit=lambda t: t, fmus=None):
    """case 1 with absolute FMU paths (optionally replaced), edited by text_edit."""
    text = CASE.read_text().replace("../fmus/", str(FMUS) + "/")
    for name, path in (fmus or {}).items():
        text = text.replace(str(FMUS / name), str(path))
    path = tmp_path / "scenario.toml"
    path.write_text(text_edit(text))
    return path


def rewrite_fmu(src, dest, drop=(), add=()):
    """A copy of an FMU without the entries `drop` (prefixes) and with `add` (ZipInfo, data)."""
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in z.infolist():
            if not any(info.filename.startswith(p) for p in drop):
                out.writestr(info, z.read(info))
        for info, data in add:
            out.writestr(info, data)
    return dest


def link_entry(name, target):
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, target


@pytest.mark.parametrize("case,expected", [
    ("no binary for this platform", "no binary for this platform (binaries/linux64/DCMotor.so)"),
    ("absolute entry", "absolute or backslash path"),
    ("backslash entry", "absolute or backslash path"),
    ("symlink entry", "symbolic link"),
    ("outside entry", "points outside"),
    ("not a zip", "not a readable zip archive"),
])
def test_hostile_fmu_archives(tmp_path, case, expected):
    motor = FMUS / "DCMotor.fmu"
    bad = tmp_path / "DCMotor.fmu"
    if case == "no binary for this platform":
        rewrite_fmu(motor, bad, drop=("binaries/linux64/",))
    elif case == "absolute entry":
        rewrite_fmu(motor, bad, add=[(zipfile.ZipInfo("/etc/esoservo_owned"), b"x")])
    elif case == "backslash entry":
        rewrite_fmu(motor, bad, add=[(zipfile.ZipInfo("resources\\..\\..\\x"), b"x")])
    elif case == "symlink entry":
        rewrite_fmu(motor, bad, add=[link_entry("resources/passwd", b"/etc/passwd")])
    elif case == "outside entry":
        rewrite_fmu(motor, bad, add=[(zipfile.ZipInfo("resources/../../x"), b"x")])
    else:
        bad.write_bytes(b"PK\x03\x04 but nothing else")
    line = refused("run", scenario(tmp_path, fmus={"DCMotor.fmu": bad}), "--out",
                   tmp_path / "out", "--no-progress")
    assert expected in line and "plant" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("overrides,expected", [
    (["simulation.start_time=-1e308"], "2**53 steps"),
    (["simulation.stop_time=1e308"], "2**53 steps"),
    (["simulation.stop_time=inf"], "finite"),
    (["simulation.step_size=nan"], "finite"),
    (["simulation.step_size=5e-324"], "2**53 steps"),
    (["simulation.output_interval=-1"], "output_interval"),
    (["simulation.start_time=1e12", "simulation.stop_time=1000000000001"], "resolution"),
    (["simulation.stop_time=" + "9" * 5000], "stop_time"),
    (["plant.J=" + "1" * 5000], "plant.J"),
    (["simulation.record=plant.nothing"], "plant.nothing"),
    (["simulation.order=plant"], "order"),
    (["simulation.algorithm=\x01"], "algorithm"),
    (["nodot=1"], "instance.variable"),
])
def test_hostile_settings_are_one_line(tmp_path, overrides, expected):
    sets = [a for o in overrides for a in ("--set", o)]
    line = refused("run", CASE, *sets, "--out", tmp_path / "out", "--no-progress")
    assert expected in line
    assert len(line) < 600
    assert not (tmp_path / "out").exists()


def test_a_run_too_large_for_the_disk_is_refused_before_it_starts(tmp_path):
    line = refused("run", CASE, "--set", "simulation.stop_time=1e9", "--out", tmp_path / "out",
                   "--no-progress")
    assert "MB" in line and "free" in line


@pytest.mark.parametrize("name,expected", [
    ("p" * 5000, "too long"),
    ("my plant", "contains ' '"),
    ("pl\\u00fcnt/../x", "contains './'"),
    ("", "non-empty"),
])
def test_instance_names_outside_the_format_are_refused(tmp_path, name, expected):
    path = scenario(tmp_path, lambda t: t.replace("[instances.plant]", f'[instances."{name}"]')
                    .replace("[instances.plant.parameters]", f'[instances."{name}".parameters]'))
    line = refused("run", path, "--out", tmp_path / "out")
    assert expected in line and len(line) < 400


def test_a_non_ascii_instance_name_is_accepted(tmp_path):
    def rename(t):
        for old, new in (("[instances.plant.parameters]", '[instances."pl\u00fcnt".parameters]'),
                         ("[instances.plant]", '[instances."pl\u00fcnt"]'),
                         ('"plant.', '"pl\u00fcnt.'), ('"plant"', '"pl\u00fcnt"')):
            assert old in t
            t = t.replace(old, new)
        return t
    path = scenario(tmp_path, rename)
    rc, _, err = esoservo("run", path, "--set", "simulation.stop_time=0.01", "--out",
                          tmp_path / "out", "--no-progress")
    assert rc == 0, err
    assert '"pl\u00fcnt.theta"' in (tmp_path / "out" / "result.csv").read_text().splitlines()[0]


# ---- SSP archives ------------------------------------------------------------------------
def exported(tmp_path):
    ssp = tmp_path / "case1.ssp"
    rc, _, err = esoservo("export-ssp", CASE, "-o", ssp)
    assert rc == 0, err
    return ssp


def rewrite_ssd(ssp, dest, change):
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in z.infolist():
            data = z.read(info)
            if info.filename == "SystemStructure.ssd":
                data = change(data.decode()).encode()
            out.writestr(info, data)
    return dest


def test_duplicate_component_names_are_refused(tmp_path):
    ssp = rewrite_ssd(exported(tmp_path), tmp_path / "dup.ssp",
                      lambda t: t.replace('name="controller"', 'name="plant"'))
    line = refused("run", ssp, "--out", tmp_path / "out")
    assert "two elements are named 'plant'" in line


def test_a_deeply_nested_ssd_is_refused(tmp_path):
    depth = 5000

    def nest(text):
        head, rest = text.split("<ssd:Elements>", 1)
        inner = "".join(f'<ssd:System name="s{i}"><ssd:Elements>' for i in range(depth))
        outer = "</ssd:Elements></ssd:System>" * depth
        elements, tail = rest.split("</ssd:Elements>", 1)
        return head + "<ssd:Elements>" + inner + elements + outer + "</ssd:Elements>" + tail
    ssp = rewrite_ssd(exported(tmp_path), tmp_path / "deep.ssp", nest)
    line = refused("run", ssp, "--out", tmp_path / "out")
    assert "nested more than 50 deep" in line and len(line) < 400


@pytest.mark.parametrize("change,expected", [
    (lambda t: t.replace('factor="1.0"', 'factor="lots"', 1), "factor"),
    (lambda t: t.replace('stopTime="50.0"', 'stopTime="1e999"'), "stopTime"),
    (lambda t: t.replace('baseStepSize="0.0002"', 'baseStepSize="-0.0002"')
     .replace('step_size="0.0002"', 'step_size="-0.0002"'), "step_size"),
    (lambda t: t.replace('<ssd:Elements>', '<ssd:Elements><ssd:Component name="x" '
                         'source="/etc/passwd"/>'), "/etc/passwd"),
])
def test_hostile_ssd_values_are_one_line(tmp_path, change, expected):
    ssp = rewrite_ssd(exported(tmp_path), tmp_path / "bad.ssp", change)
    assert expected in refused("run", ssp, "--out", tmp_path / "out")


@pytest.fixture(scope="module")
def zip_bomb(tmp_path_factory):
    """An SSP whose ~1 MB holds a 1 GiB entry of zeros."""
    path = tmp_path_factory.mktemp("bomb") / "bomb.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        z.writestr("SystemStructure.ssd", "<ssd:SystemStructureDescription/>")
        with z.open("resources/big.fmu", "w", force_zip64=True) as f:
            block = bytes(1 << 20)
            for _ in range(1024):
                f.write(block)
    assert path.stat().st_size < 8 << 20
    return path


def test_a_zip_bomb_is_refused_without_unpacking(zip_bomb, tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", "run", str(zip_bomb), "--out",
                           str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp)), timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "resources/big.fmu" in done.stderr and "1,024 MiB" in done.stderr
    assert os.listdir(tmp) == []           # nothing was extracted (and nothing is left)


# ---- export-ssp -o -------------------------------------------------------------------------
@pytest.mark.parametrize("target", ["the scenario", "an FMU", "a folder", "under a file"])
def test_export_ssp_onto_its_own_inputs_or_a_folder_is_refused(tmp_path, target):
    path = scenario(tmp_path)
    own_fmu = tmp_path / "DCMotor.fmu"
    own_fmu.write_bytes((FMUS / "DCMotor.fmu").read_bytes())
    path.write_text(path.read_text().replace(str(FMUS / "DCMotor.fmu"), str(own_fmu)))
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    out = {"the scenario": path, "an FMU": own_fmu, "a folder": tmp_path,
           "under a file": a_file / "x.ssp"}[target]
    before = {p: p.read_bytes() for p in (path, own_fmu, a_file)}
    line = refused("export-ssp", path, "-o", out)
    assert str(a_file if target == "under a file" else out) in line
    assert {p: p.read_bytes() for p in before} == before
    assert [p for p in os.listdir(tmp_path) if p.endswith(".part")] == []


# ---- internal errors stay internal ----------------------------------------------------------
def test_an_internal_value_error_is_not_reported_as_bad_input(monkeypatch, tmp_path):
    """Only our own error types mean bad input (exit 2); a bug in our code must show."""
    from esoservo import cli
    from esoservo.runs import commands

    def broken(*args, **kwargs):
        raise ValueError("a bug in our code")
    monkeypatch.setattr(commands, "run_report", broken)
    with pytest.raises(ValueError, match="a bug in our code"):
        cli.main(["run", str(CASE), "--out", str(tmp_path / "out")])


@pytest.mark.parametrize("data,expected", [
    (b'"time","x"\n0.0,abc\n', "not a number"),
    (b'"time","x","x"\n0.0,1,2\n', "more than once"),
    (b'\xff\xfe\x00', "not UTF-8"),
    (b'"time","x"\n0.0\n', "row 2 has 1 columns"),
    (b"", "empty CSV"),
])
def test_plot_of_a_malformed_csv_is_one_line(tmp_path, data, expected):
    path = tmp_path / "given.csv"
    path.write_bytes(data)
    assert expected in refused("plot", path, "-o", tmp_path / "p.png")
    assert not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("command", ["build", "plot", "crosscheck"])
def test_output_paths_of_other_commands_under_a_file_are_one_line(tmp_path, command):
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    csv = tmp_path / "r.csv"
    csv.write_text('"time","x"\n0.0,1.0\n0.5,2.0\n')
    args = {"build": ["build", "--dest", a_file / "fmus"],
            "plot": ["plot", csv, "-o", a_file / "p.png"],
            "crosscheck": ["crosscheck", "--out", a_file / "cc"]}[command]
    assert "is a file" in refused(*args)
    assert a_file.read_text() == "mine"
