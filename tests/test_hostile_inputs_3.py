"""Hostile input, round 3 (issue 27, item 4): every case ends in exit 2 and one line naming
the key, the value and what is accepted, never a traceback, and leaves no --out behind.

Most cases call the command line's main in this process (the checks come before any work);
the archive cases and python -m esoservo.cosim run a child process, as a user would.
"""
import json
import math
import socket
import struct
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import FMUS, SCENARIOS
from conftest import REPO as ROOT
from conftest import python_fmus

CASE = SCENARIOS / "case1_ofceso.toml"
MOTOR = ROOT / "esoservo" / "tune" / "motors" / "datasheet_motor.toml"
DEEP = 50_000


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def main_of(command):
    if command == "cosim":
        from esoservo.cosim.__main__ import main
        return main
    from esoservo.cli import main
    return lambda argv: main([command, *argv])


def call(capsys, command, *argv):
    """(exit code, stderr lines) of one command run in this process."""
    try:
        rc = main_of(command)([str(a) for a in argv])
    except SystemExit as stop:     # argparse
        rc = stop.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return rc, [line for line in err.splitlines() if line.strip()]


def refused(capsys, command, *argv):
    rc, lines = call(capsys, command, *argv)
    assert rc == 2 and len(lines) == 1, (rc, lines)
    return lines[0]


def child(*argv, module="esoservo.cli"):
    done = subprocess.run([sys.executable, "-m", module, *map(str, argv)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert "Traceback" not in done.stderr, done.stderr
    return done.returncode, [x for x in done.stderr.splitlines() if x.strip()], done.stdout


def case_file(tmp_path, edit=lambda t: t, name="scenario.toml"):
    path = tmp_path / name
    path.write_text(edit(CASE.read_text().replace("../fmus/", str(FMUS) + "/")))
    return path


def motor_file(tmp_path, section, key, value, drop=()):
    """The datasheet motor with [section] key = value (replaced or added), `drop` keys removed."""
    lines, current, done = [], None, False
    for line in MOTOR.read_text().splitlines():
        stripped = line.split("#")[0].strip()
        if stripped.startswith("["):
            current = stripped.strip("[]")
        name = stripped.split("=")[0].strip() if "=" in stripped else None
        if name in drop or (current == section and name == key):
            continue
        lines.append(line)
        if stripped == f"[{section}]" and not done:
            lines.append(f"{key} = {value}")
            done = True
    path = tmp_path / "motor.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


# ---- deep TOML: valid, but nested past what any reader recurses through ----------------------

def deep_array(name="x"):
    return f"{name} = " + "[" * DEEP + "]" * DEEP + "\n"


def deep_tables():
    return "[" + ".".join(["a"] * 200) + "]\nx = 1\n"


COMMANDS = [("run", ("--no-progress",)), ("inspect", ()), ("export-ssp", ("-o", "{tmp}/x.ssp")),
            ("analyze", ()), ("study", ("--workers", "0")), ("tune", ()), ("cosim", ())]


@pytest.mark.parametrize("command,extra", COMMANDS, ids=[c for c, _ in COMMANDS])
@pytest.mark.parametrize("body", [deep_array, deep_tables], ids=["arrays", "tables"])
def test_a_deeply_nested_toml_is_one_line_in_every_command(tmp_path, capsys, command, extra, body):
    path = tmp_path / "deep.toml"
    path.write_text(body())
    out = tmp_path / "out"
    argv = [path, *(a.format(tmp=tmp_path) for a in extra)]
    if command in ("run", "study", "tune", "cosim"):
        argv += ["--out", out]
    line = refused(capsys, command, *argv)
    assert str(path) in line and "nested deeper than 64 levels" in line and "at most 64" in line
    assert len(line) < 400
    assert not out.exists() and not (tmp_path / "x.ssp").exists()


def test_the_toml_reader_counts_depth_at_its_limit():
    from esoservo.base.tomlfile import MAX_DEPTH, TomlFileError, parse_toml
    # the document is level 1, each table under it one more: MAX_DEPTH levels pass, one more not
    ok = "[" + ".".join(["a"] * (MAX_DEPTH - 1)) + "]\n"
    assert parse_toml(ok)
    with pytest.raises(TomlFileError, match="nested deeper"):
        parse_toml("[" + ".".join(["a"] * MAX_DEPTH) + "]\n")
    with pytest.raises(TomlFileError, match="not UTF-8"):
        parse_toml(b"x = '\xff'")


# ---- tune: the values it derives, checked before any work and before --out exists -----------

TUNE_CASES = [
    ("spec", "settling_time", "1e7", (), "[spec] settling_time = 1e+07 s", "[0.002, 97.9] s"),
    ("reference", "frequency", "5e-324", (), "[reference] frequency = 4.94066e-324 Hz",
     "[0.02, 500] Hz"),
    ("drive", "sample_time", "5e-324", (), "[drive] sample_time = 4.94066e-324 s", "[1e-06, 1] s"),
    ("drive", "sample_time", "1e300", (), "[drive] sample_time = 1e+300 s", "[1e-06, 1] s"),
    ("motor", "resistance", "1e-300", (), "kf = 1.36e+298 N.m/V", "[1e-12, 1e+12] N.m/V"),
    ("motor", "rotor_inertia", "1e-300", ("inertia",), "m = 1e-300 kg.m2",
     "[1e-12, 1e+12] kg.m2"),
    ("sensor", "counts_per_rev", "2147483648", (), "[sensor] counts_per_rev = 2147483648",
     "to 2147483647 counts"),
    ("spec", "max_error", "5e-324", (), "[spec] max_error = 4.94066e-324 rad", "at least 1e-12 rad"),
    ("spec", "max_chatter", "5e-324", (), "[spec] max_chatter = 4.94066e-324 V", "at least 1e-12 V"),
]


@pytest.mark.parametrize("section,key,value,drop,named,accepted", TUNE_CASES,
                         ids=[f"{c[1]}={c[2]}" for c in TUNE_CASES])
def test_tune_refuses_what_it_cannot_derive_in_one_line(tmp_path, capsys, section, key, value,
                                                       drop, named, accepted):
    path = motor_file(tmp_path, section, key, value, drop)
    out = tmp_path / "out"
    start = time.perf_counter()
    line = refused(capsys, "tune", path, "--out", out)
    assert time.perf_counter() - start < 30   # before any work (1e7 s: a MemoryError at 60 s; imports)
    assert named in line and accepted in line and str(path) in line, line
    assert "trial_" not in line
    assert not out.exists()


def test_tune_limits_hold_at_their_edges(tmp_path):
    """Each derived limit from both sides: the last accepted value and the next refused."""
    from esoservo.tune import rules
    from esoservo.tune.motorfile import read_motor_file
    from esoservo.tune.nominal import nominal_model

    def problem(section, key, value, drop=()):
        motor = read_motor_file(motor_file(tmp_path, section, key, value, drop))
        return rules.check_inputs(motor, nominal_model(motor)[1])
    assert problem("sensor", "counts_per_rev", 2**31 - 1) == ""
    assert problem("sensor", "counts_per_rev", 2**31).startswith("[sensor] counts_per_rev")
    # sample_time within [1e-6, 1] s (with a settling time and period it can serve)
    assert problem("drive", "sample_time", "1.0000001").startswith("[drive] sample_time")
    assert not problem("drive", "sample_time", "1.0").startswith("[drive] sample_time")
    assert not problem("drive", "sample_time", "1e-6").startswith("[drive] sample_time")
    assert problem("drive", "sample_time", "9.99e-7").startswith("[drive] sample_time")
    # settling_time: at least 10 samples of the longest Ts tried (2e-4 s: 2e-3 s) ...
    assert problem("spec", "settling_time", "2e-3") == ""
    assert problem("spec", "settling_time", "1.99e-3").startswith("[spec] settling_time")
    # ... and the run (settling_time + 2 s at 1 Hz, + 0.1 s rounding) within 4e6 samples of
    # the shortest (2.5e-5 s: 100 s)
    assert problem("spec", "settling_time", "97.9") == ""
    assert problem("spec", "settling_time", "97.91").startswith("[spec] settling_time")
    # frequency: at least 10 samples per period of 2e-4 s (500 Hz) ...
    assert problem("reference", "frequency", "500") == ""
    assert problem("reference", "frequency", "500.001").startswith("[reference] frequency")
    assert not problem("spec", "max_error", "1e-12").startswith("[spec] max_error")
    assert problem("spec", "max_error", "9.9e-13").startswith("[spec] max_error")
    assert not problem("spec", "max_chatter", "1e-12").startswith("[spec] max_chatter")
    assert problem("spec", "max_chatter", "9.9e-13").startswith("[spec] max_chatter")
    # the nominal model: kf = kt/R within [1e-12, 1e12] N.m/V
    assert problem("motor", "resistance", repr(0.0136 / 1e12 * 1.0000001)) == ""
    assert "nominal model's kf" in problem("motor", "resistance", repr(0.0136 / 1e12 / 1.0000001))


def test_a_tune_that_fails_before_writing_leaves_no_out_folder(tmp_path, monkeypatch):
    from esoservo.tune import command
    out = tmp_path / "out"

    def broken(*a, **k):
        raise RuntimeError("broken on purpose")
    monkeypatch.setattr(command.rules, "check_limits", broken)
    with pytest.raises(RuntimeError):
        command.tune(MOTOR, out, log=lambda *_: None)
    assert not out.exists()
    out.mkdir()                              # a folder the user made stays
    with pytest.raises(RuntimeError):
        command.tune(MOTOR, out, log=lambda *_: None)
    assert out.is_dir()


# ---- analyze: zero, non-finite and out-of-range nominal values -------------------------------

@pytest.mark.parametrize("key,value,expected", [
    ("Ts", "0.0", "Ts = 0.0 s must be a finite sample time > 0 s"),
    ("m_nom", "0.0", "m_nom = 0.0 kg.m2 must be > 0"),
    ("w0", "1e300", "w0 = 1e+300 rad/s: accepted: a bandwidth <= pi/Ts = 15708 rad/s"),
    ("kf_nom", "1e-300", "kf_nom = 1e-300 N.m/V; accepted: a value in [1e-12, 1e+12] N.m/V"),
    ("B_nom", "1e300", "B_nom = 1e+300 N.m.s/rad; accepted: 0 or a value in [1e-12, 1e+12]"),
])
def test_analyze_refuses_values_it_cannot_analyse(tmp_path, capsys, key, value, expected):
    def edit(text):
        return text.replace("[instances.controller.parameters]\n",
                            f"[instances.controller.parameters]\n{key} = {value}\n")
    path = case_file(tmp_path, edit)
    line = refused(capsys, "analyze", path)
    assert expected in line and "controller" in line, line


def test_an_analysis_that_overflows_names_the_value_farthest_from_its_default(tmp_path, capsys):
    path = case_file(tmp_path, lambda t: t.replace(
        "[instances.controller.parameters]\n", "[instances.controller.parameters]\nalpha = 1e300\n"))
    line = refused(capsys, "analyze", path)
    assert "overflows double range" in line and "alpha = 1e+300" in line, line


def test_analyze_accepts_the_nyquist_bandwidth_itself(tmp_path, capsys):
    nyquist = math.pi / 2e-4
    for w0, ok in ((nyquist, True), (nyquist * (1 + 1e-9), False)):
        path = case_file(tmp_path, lambda t: t.replace(
            "[instances.controller.parameters]\n",
            f"[instances.controller.parameters]\nw0 = {w0!r}\n"))
        rc, lines = call(capsys, "analyze", path)
        assert (rc == 0) == ok, lines


# ---- non-finite values: refused by the loader for every Real ---------------------------------

@pytest.mark.parametrize("assignment", ["plant.f_const=nan", "plant.f_const=inf",
                                        "controller.gamma=inf", "controller.alpha=inf",
                                        "plant.f_const=-inf"])
def test_non_finite_values_are_refused_up_front(tmp_path, capsys, assignment):
    name, value = assignment.split("=")
    line = refused(capsys, "run", CASE, "--set", assignment, "--out", tmp_path / "out",
                   "--no-progress")
    assert f"{name}: {value} is not a finite number" in line and "accepted: a finite number" in line
    assert not (tmp_path / "out").exists()


def test_coerce_refuses_non_finite_reals_with_or_without_bounds():
    from esoservo.cosim.errors import ConfigurationError
    from esoservo.cosim.values import coerce
    free = SimpleNamespace(type="Real", min=None, max=None)
    bounded = SimpleNamespace(type="Float64", min="0", max="5")
    assert coerce(free, 1.7e308, "x") == 1.7e308 and coerce(free, -5e-324, "x") == -5e-324
    for var in (free, bounded):
        for bad in (math.inf, -math.inf, math.nan):
            with pytest.raises(ConfigurationError, match="not a finite number"):
                coerce(var, bad, "x")
    with pytest.raises(ConfigurationError, match=r"in \[0.0, 5.0\]"):
        coerce(bounded, math.nan, "x")


# ---- npy: names outside Latin-1 --------------------------------------------------------------

def test_npy_with_a_utf8_instance_name_reads_back_with_numpy(tmp_path):
    def rename(t):
        t = t.replace("[instances.controller.parameters]", '[instances."参照".parameters]')
        t = t.replace("[instances.controller]", '[instances."参照"]')
        return t.replace('"controller.', '"参照.').replace('"controller"', '"参照"')
    path = case_file(tmp_path, rename)
    out = tmp_path / "out"
    rc, lines, _ = child(path, "--out", out, "--format", "npy", "--no-progress", "--set",
                         "simulation.stop_time=0.01", module="esoservo.cosim")
    assert rc == 0, lines
    data = (out / "result.npy").read_bytes()
    assert data[:8] == b"\x93NUMPY\x03\x00"          # format 3.0: a UTF-8 header
    values = np.load(out / "result.npy")
    assert "参照.u" in values.dtype.names and len(values) == 51
    assert values["time"][-1] == pytest.approx(0.01)


def test_npy_header_is_version_1_for_latin1_names_and_3_otherwise(tmp_path):
    from esoservo.cosim.result import NpySink
    for names, version in ((["time", "plünt.x"], b"\x01\x00"), (["time", "参照.x"], b"\x03\x00")):
        path = tmp_path / "r.npy"
        sink = NpySink(path)
        sink.open(names, ["f", "f"])
        sink.write(np.array([[0.0, 1.5], [0.1, -2.5]]))
        sink.finish()
        raw = path.read_bytes()
        assert raw[6:8] == version
        values = np.load(path)
        assert list(values.dtype.names) == names and values[names[1]].tolist() == [1.5, -2.5]
        header_end = raw.index(b"\n") + 1
        assert header_end == NpySink.HEADER_BYTES and header_end % 64 == 0


# ---- FMU archives: lying sizes, bad CRCs, deep paths ------------------------------------------

def lying_fmu(src, dest, name="resources/big.bin", size=8 << 20, declared=1000):
    """A copy of `src` with an entry whose headers declare `declared` bytes but hold `size`."""
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in z.infolist():
            out.writestr(info, z.read(info))
        with out.open(name, "w", force_zip64=size >= 1 << 31) as entry:
            block = b"\0" * (1 << 20)
            for _ in range(size // len(block)):
                entry.write(block)
    data = bytearray(Path(dest).read_bytes())
    with zipfile.ZipFile(dest) as z:
        offset = z.getinfo(name).header_offset
    data[offset + 22:offset + 26] = struct.pack("<I", declared)     # local header
    i = data.find(b"PK\x01\x02")
    while i >= 0:                                                      # central directory
        length = struct.unpack("<H", data[i + 28:i + 30])[0]
        if data[i + 46:i + 46 + length] == name.encode():
            data[i + 24:i + 28] = struct.pack("<I", declared)
        i = data.find(b"PK\x01\x02", i + 4)
    Path(dest).write_bytes(bytes(data))
    return dest


def deep_fmu(src, dest, depth=2100):
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as out:
        for info in z.infolist():
            out.writestr(info, z.read(info))
        out.writestr("resources/" + "d/" * depth + "x", b"x")
    return dest


@pytest.mark.parametrize("make,expected", [
    (lying_fmu, "cannot be unpacked (Bad CRC-32"),
    (deep_fmu, "has a path of 2101 folders"),
])
def test_a_hostile_fmu_archive_is_one_line_before_the_run(tmp_path, make, expected):
    bad = make(FMUS / "DCMotor.fmu", tmp_path / "DCMotor.fmu")
    path = case_file(tmp_path, lambda t: t.replace(str(FMUS / "DCMotor.fmu"), str(bad)))
    out = tmp_path / "out"
    rc, lines, stdout = child("run", path, "--out", out, "--no-progress")
    assert rc == 2 and len(lines) == 1 and expected in lines[0] and str(bad) in lines[0], lines
    assert not out.exists()


@pytest.mark.slow
def test_an_fmu_entry_declaring_1000_bytes_and_holding_1_gib_is_one_line(tmp_path):
    bad = lying_fmu(FMUS / "DCMotor.fmu", tmp_path / "DCMotor.fmu", size=1 << 30)
    path = case_file(tmp_path, lambda t: t.replace(str(FMUS / "DCMotor.fmu"), str(bad)))
    rc, lines, _ = child("run", path, "--out", tmp_path / "out", "--no-progress")
    assert rc == 2 and len(lines) == 1 and "Bad CRC-32" in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_a_lying_fmu_inside_an_ssp_is_one_line(tmp_path):
    ssp = tmp_path / "case1.ssp"
    rc, lines, _ = child("export-ssp", CASE, "-o", ssp)
    assert rc == 0, lines
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(bad, "w") as out:
        for info in z.infolist():
            data = z.read(info)
            if info.filename.endswith("DCMotor.fmu"):
                (tmp_path / "in.fmu").write_bytes(data)
                data = lying_fmu(tmp_path / "in.fmu", tmp_path / "lie.fmu").read_bytes()
            out.writestr(info, data)
    rc, lines, _ = child("run", bad, "--out", tmp_path / "out", "--no-progress")
    assert rc == 2 and len(lines) == 1 and "Bad CRC-32" in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_extraction_counts_what_it_writes_and_checks_depth(tmp_path):
    """archive.extract (the master's FMU extraction) refuses the same archives on its own."""
    from esoservo.cosim import archive
    from esoservo.cosim.errors import ConfigurationError
    lie = lying_fmu(FMUS / "DCMotor.fmu", tmp_path / "lie.fmu")
    with pytest.raises(ConfigurationError, match="Bad CRC-32"):
        archive.extract(lie, tmp_path / "x", "FMU")
    ok = zipfile.ZipFile(tmp_path / "ok.zip", "w")
    ok.writestr("/".join(["d"] * archive.MAX_DEPTH) + "/x", b"x")       # 32 folders: accepted
    ok.close()
    archive.extract(tmp_path / "ok.zip", tmp_path / "ok", "FMU")
    deep = zipfile.ZipFile(tmp_path / "deep.zip", "w")
    deep.writestr("/".join(["d"] * (archive.MAX_DEPTH + 1)) + "/x", b"x")   # 33: refused
    deep.close()
    with pytest.raises(ConfigurationError, match="33 folders"):
        archive.extract(tmp_path / "deep.zip", tmp_path / "deep", "FMU")


# ---- studies: a stored point that is a folder, --max-points, a silent scheduler ---------------

def test_a_stored_point_that_is_a_folder_is_moved_aside(tmp_path, capsys):
    from esoservo import study as st
    from test_study import TINY, quiet, rows, write_study
    s = st.load_study(write_study(tmp_path, TINY))
    out = tmp_path / "out"
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    key = s.points[0].key
    record = out / "runs" / f"{key}.json"
    record.unlink()
    record.mkdir()
    (record / "inside").write_text("x")
    capsys.readouterr()
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    err = capsys.readouterr().err
    assert "a folder, not a stored point's file" in err and "runs again" in err
    assert record.is_file() and json.loads(record.read_text())["status"] == "ok"
    assert (out / "runs-aside" / f"{key}.json" / "inside").read_text() == "x"
    assert [r["status"] for r in rows(out)] == ["ok"] * len(s.points)


@pytest.mark.parametrize("value", ["0", "-1"])
def test_max_points_below_one_is_refused(tmp_path, capsys, value):
    from test_study import TINY, write_study
    line = refused(capsys, "study", write_study(tmp_path, TINY), "--max-points", value,
                   "--out", tmp_path / "out", "--workers", "0")
    assert f"--max-points {value}" in line and ">= 1" in line
    assert not (tmp_path / "out").exists()


@pytest.fixture
def silent_server():
    """A TCP server that accepts connections and never says a word."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    held, stop = [], threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                pass
    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join()
    for conn in held:
        conn.close()
    server.close()


def test_a_silent_scheduler_is_refused_within_10_s(tmp_path, capsys, silent_server):
    from test_study import TINY, write_study
    address = f"tcp://127.0.0.1:{silent_server}"
    start = time.perf_counter()
    line = refused(capsys, "study", write_study(tmp_path, TINY), "--scheduler", address,
                   "--out", tmp_path / "out")
    took = time.perf_counter() - start
    assert took < 10.0, took
    assert address in line and "accepted the connection but said nothing" in line
    assert not (tmp_path / "out").exists()


# ---- a reader that goes away ------------------------------------------------------------------

def test_a_closed_stdout_is_no_traceback():
    """`esoservo scenarios | head -1`: the pipe closes before the listing is written."""
    proc = subprocess.Popen([sys.executable, "-m", "esoservo.cli", "scenarios"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()       # before the child (still importing) writes a line
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert proc.returncode in (0, 1)
