"""Output that is never half-written, stale or shared, and runs that stop cleanly on signals.

Real `esoservo` processes: SIGINT / SIGTERM while the run streams result.csv, SIGKILL and
the next run, two runs into one --out, bad --out folders, a reused --out, and `plot`
refusing a CSV that its run.json does not vouch for.
"""
import glob
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy
import pytest

from esoservo.cosim import read_csv
from conftest import FMUS, SCENARIOS
from conftest import REPO as ROOT
from conftest import python_fmus

CASE = SCENARIOS / "case1_ofceso.toml"
LONG = "simulation.stop_time=40"      # 200,000 steps: some seconds, longer than any test waits


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def environment(tmp_path):
    tmp = tmp_path / "tmpdir"
    tmp.mkdir(exist_ok=True)
    return dict(os.environ, TMPDIR=str(tmp), PYTHONPATH=str(ROOT)), tmp


def start(tmp_path, out, *args):
    env, _ = environment(tmp_path)
    return subprocess.Popen([sys.executable, "-m", "esoservo.cli", "run", str(CASE), "--out",
                             str(out), "--no-progress", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def esoservo(tmp_path, *args):
    env, _ = environment(tmp_path)
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", *map(str, args)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=300)
    return done.returncode, done.stdout, done.stderr


def one_line(stderr):
    """The one line of an error; `esoservo run`'s announcement of the run's size (info, on
    stderr too: stdout is the metrics JSON only) aside."""
    lines = [line for line in stderr.splitlines() if line.strip() and " rows x " not in line]
    assert "Traceback" not in stderr and len(lines) == 1, stderr
    return lines[0]


def wait_for_rows(out, min_bytes=300_000, timeout=60):
    """Wait until the run is writing result.csv (its temporary file has grown)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        parts = glob.glob(str(out / ".result.csv.*.part"))
        if parts and os.path.getsize(parts[0]) >= min_bytes:
            return parts[0]
        time.sleep(0.02)
    raise AssertionError(f"no growing result.csv part in {out}")


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_the_csv_write_keeps_a_consistent_partial_result(tmp_path, signum, code):
    out = tmp_path / "out"
    run = start(tmp_path, out, "--set", LONG)
    wait_for_rows(out)
    run.send_signal(signum)
    stdout, stderr = run.communicate(timeout=60)
    assert run.returncode == code, stderr
    line = one_line(stderr)
    assert line.startswith("esoservo: interrupted at t = ") and signal.Signals(signum).name in line
    t_stop = float(line.split("t = ")[1].split(" s")[0])

    # what is there is complete, named, and checks out; nothing temporary is left
    assert sorted(os.listdir(out)) == ["metrics.json", "result.csv", "run.json"]
    run_json = json.loads((out / "run.json").read_text())
    assert run_json["completed"] is False and "interrupted at t" in run_json["error"]
    entry = run_json["files"]["result.csv"]
    result = read_csv(out / "result.csv")
    assert len(result) == entry["rows"] == run_json["recorded_rows"] > 1
    assert entry["sha256"] == sha256(out / "result.csv") and entry["complete"] is False
    assert result.time[-1] == pytest.approx(t_stop, abs=1e-12)     # the stop is the last row
    assert result.time[-1] < 40.0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and metrics["metrics"]["max_abs_z1"] > 0
    assert os.listdir(environment(tmp_path)[1]) == []               # no extraction folders

    # plot refuses the partial result unless asked
    rc, _, err = esoservo(tmp_path, "plot", out / "result.csv", "-o", tmp_path / "p.png")
    assert rc == 2 and "partial" in one_line(err)
    rc, _, err = esoservo(tmp_path, "plot", out / "result.csv", "controller.z1", "--partial",
                          "-o", tmp_path / "p.png")
    assert rc == 0, err


def test_signal_during_an_atomic_write_leaves_no_file(tmp_path):
    """Result.to_csv of a large in-memory result, SIGTERM while it writes: no target, no .part."""
    target = tmp_path / "big.csv"
    script = f"""
import sys, numpy as np
from esoservo.cosim import Result, interrupt
interrupt.install()
values = np.zeros(3_000_000, dtype=[("time", float), ("x", float), ("n", np.int64)])
values["x"] = np.random.default_rng(1).random(len(values))
print("writing", flush=True)
try:
    Result(values).to_csv({str(target)!r})
except interrupt.Interrupted as stop:
    sys.exit(stop.exit_code)
"""
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert proc.stdout.readline().strip() == "writing"
    end = time.monotonic() + 60
    while not glob.glob(str(tmp_path / ".big.csv.*.part")) and time.monotonic() < end:
        time.sleep(0.01)
    time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143
    assert os.listdir(tmp_path) == []


def test_after_sigkill_the_next_run_takes_over_and_removes_the_leftovers(tmp_path):
    out = tmp_path / "out"
    run = start(tmp_path, out, "--set", LONG)
    part = wait_for_rows(out)
    run.kill()
    run.wait(timeout=30)
    assert os.path.exists(part) and (out / ".esoservo.lock").exists()   # left behind
    _, tmp = environment(tmp_path)
    killed = [n for n in os.listdir(tmp) if n.startswith(f"cosim-fmu-{run.pid}-")]
    assert killed                                  # the killed run's real extraction folders
    dead_folder = tmp / f"cosim-ssp-{run.pid}-abcd1234"     # as esoservo.base.tempdirs names them
    dead_folder.mkdir()
    live_folder = tmp / f"cosim-fmu-{os.getpid()}-abcd1234"
    live_folder.mkdir()

    rc, _, err = esoservo(tmp_path, "run", CASE, "--out", out, "--no-progress",
                          "--set", "simulation.stop_time=0.2")
    assert rc == 0, err
    assert sorted(os.listdir(out)) == ["metrics.json", "result.csv", "run.json"]
    assert json.loads((out / "run.json").read_text())["completed"] is True
    assert not dead_folder.exists() and live_folder.exists()
    assert [n for n in os.listdir(tmp) if f"-{run.pid}-" in n] == []


def test_a_folder_in_use_by_a_live_run_is_refused(tmp_path):
    out = tmp_path / "out"
    run = start(tmp_path, out, "--set", LONG)
    try:
        wait_for_rows(out, min_bytes=1)
        rc, _, err = esoservo(tmp_path, "run", CASE, "--out", out, "--no-progress",
                              "--set", "simulation.stop_time=0.2")
        assert rc == 2
        assert f"in use by another run (pid {run.pid})" in one_line(err)
    finally:
        run.send_signal(signal.SIGTERM)
        run.communicate(timeout=60)
    assert run.returncode == 143     # the first run was not disturbed by the refused one
    assert json.loads((out / "run.json").read_text())["files"]["result.csv"]["rows"] > 1


def read_only_folder(tmp_path):
    if os.geteuid() != 0:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
        return folder
    if os.path.isdir("/sys") and not os.access("/sys", os.W_OK) or _refuses("/sys"):
        return Path("/sys")       # root may write anywhere but here
    pytest.skip("running as root and no read-only folder to test with")


def _refuses(folder):
    try:
        os.close(os.open(os.path.join(folder, ".esoservo-test"), os.O_CREAT | os.O_WRONLY))
    except OSError:
        return True
    os.unlink(os.path.join(folder, ".esoservo-test"))
    return False


@pytest.mark.parametrize("kind", ["file", "under a file", "read-only", "result.csv a folder"])
def test_a_bad_out_folder_is_refused_before_any_work(tmp_path, kind):
    a_file = tmp_path / "a_file"
    a_file.write_text("mine\n")
    out = {"file": a_file, "under a file": a_file / "sub" / "out",
           "read-only": None, "result.csv a folder": tmp_path / "out"}[kind]
    if kind == "read-only":
        out = read_only_folder(tmp_path) / "out"
    if kind == "result.csv a folder":
        (out / "result.csv").mkdir(parents=True)
    t0 = time.monotonic()
    rc, stdout, err = esoservo(tmp_path, "run", CASE, "--out", out, "--no-progress")
    line = one_line(err)
    assert rc == 2 and str(out) in line
    assert {"file": "is a file", "under a file": "is a file", "read-only": "not writable",
            "result.csv a folder": "result.csv in it is a folder"}[kind] in line
    assert "rows x" not in err             # refused before the run was even announced
    assert a_file.read_text() == "mine\n"
    assert time.monotonic() - t0 < 30      # the 50 s scenario did not run


def test_a_reused_out_folder_keeps_nothing_of_the_previous_run(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old_figure.png").write_bytes(b"old")
    (out / "notes.txt").write_text("the user's own file")
    (out / "metrics.json").write_text('{"completed": true}')
    (out / "result.csv").write_text('"time"\n0.0\n')
    (out / "run.json").write_text(json.dumps({"completed": True, "files": {
        "result.csv": {}, "metrics.json": {}, "old_figure.png": {}, "../outside.txt": {}}}))
    (tmp_path / "outside.txt").write_text("not in the folder")
    # a run that fails at its first step: its own, partial files only (the controller refuses
    # a step of 0.2 ms with Ts = 0.3 ms; the pre-run guard that refuses it first is switched off,
    # in process: esoservo/runs/guards.py)
    from esoservo.cli import main
    from esoservo.runs import guards
    monkeypatch.setattr(guards, "step_problems", lambda scenario: [])
    rc = main(["run", str(CASE), "--out", str(out), "--no-progress",
               "--set", "simulation.stop_time=0.01", "--set", "controller.Ts=3e-4"])
    assert rc == 1
    assert sorted(os.listdir(out)) == ["metrics.json", "notes.txt", "result.csv", "run.json"]
    run_json = json.loads((out / "run.json").read_text())
    assert run_json["completed"] is False
    assert set(run_json["files"]) == {"result.csv", "metrics.json"}
    assert json.loads((out / "metrics.json").read_text())["completed"] is False
    assert read_csv(out / "result.csv").time.tolist() == [0.0]
    assert (tmp_path / "outside.txt").exists()


def test_plot_refuses_a_truncated_csv(tmp_path):
    out = tmp_path / "out"
    rc, _, err = esoservo(tmp_path, "run", CASE, "--out", out, "--no-progress",
                          "--set", "simulation.stop_time=0.05")
    assert rc == 0, err
    data = (out / "result.csv").read_bytes()
    (out / "result.csv").write_bytes(data[: len(data) // 2])
    rc, _, err = esoservo(tmp_path, "plot", out / "result.csv", "-o", tmp_path / "p.png")
    assert rc == 2 and "checksum" in one_line(err)
    assert not (tmp_path / "p.png").exists()


@pytest.mark.slow
def test_sigterm_to_reproduce_stops_its_workers_cleanly(tmp_path):
    """The parent passes the signal on; each worker writes its partial result; nothing
    temporary is left anywhere."""
    out = tmp_path / "paper"
    env, tmp = environment(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "esoservo.cli", "reproduce", "--scenarios", str(SCENARIOS), "--out", str(out),
                             "--stop-time", "20", "--jobs", "2"], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    end = time.monotonic() + 120
    while time.monotonic() < end:
        parts = glob.glob(str(out / "*" / ".result.npy.*.part"))   # reproduce records .npy
        if parts and os.path.getsize(parts[0]) > 100_000:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "interrupted" in err and "Traceback" not in err
    left = [p for p in glob.glob(str(out / "**" / "*"), recursive=True) + glob.glob(
        str(out / "**" / ".*"), recursive=True) if p.endswith((".part", ".esoservo.lock"))]
    assert left == []
    assert os.listdir(tmp) == []
    written = glob.glob(str(out / "*" / "run.json"))
    assert written                                   # the running cases kept their rows
    for run_json in written:
        doc = json.loads(Path(run_json).read_text())
        npy_file = Path(run_json).with_name("result.npy")
        assert doc["files"]["result.npy"]["sha256"] == sha256(npy_file)
        assert len(numpy.load(npy_file)) == doc["files"]["result.npy"]["rows"]
    assert not (out / "run.json").exists()           # the paper's set is not complete


def test_python_m_cosim_stops_cleanly_on_sigterm_too(tmp_path):
    out = tmp_path / "out"
    env, tmp = environment(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "esoservo.cosim", str(CASE), "--out", str(out),
                             "--set", LONG, "--no-progress"], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    wait_for_rows(out, min_bytes=50_000)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    assert one_line(stderr).startswith("interrupted at t = ")
    assert "rows x 10 columns" in stdout          # the size, said before the run
    run_json = json.loads((out / "run.json").read_text())
    assert run_json["completed"] is False
    assert run_json["files"]["result.csv"]["sha256"] == sha256(out / "result.csv")
    assert sorted(os.listdir(out)) == ["result.csv", "run.json"] and os.listdir(tmp) == []
