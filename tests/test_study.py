"""esoservo study: expanding study files, one-line input errors before any run, rows that agree
with single runs, stored points skipped on rerun, failures as rows, and the same rows in-process,
on a local Dask cluster and on a scheduler + two workers started as separate processes."""
import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from esoservo import study as st
from conftest import FMUS, SCENARIOS, STUDIES
from conftest import REPO as ROOT
from conftest import python_fmus

CASE1 = SCENARIOS / "case1_ofceso.toml"
SHIPPED = sorted(STUDIES.glob("*.toml"))   # copies, beside the copied scenarios


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def write_study(tmp_path, body, name="s.toml"):
    path = tmp_path / name
    path.write_text(f'scenario = "{CASE1}"\n' + body)
    return path


TINY = """
description = "tiny"
[set]
"simulation.stop_time" = 0.2
[[factor]]
name = "w0"
key = "controller.w0"
values = [500.0, 1000.0]
[[factor]]
name = "law"
[factor.levels.PID]
"controller.law" = 0
[factor.levels.OFCESO]
"controller.law" = 2
[metrics]
signals = { "plant.omega" = ["final", "max_abs", "rms"] }
[trace]
signals = ["controller.z1"]
points = 11
"""


def quiet(*_):
    pass


def rows(out):
    with open(out / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


def numbers_only(table):
    """The rows without what differs between runs by nature (wall time, worker)."""
    return [{k: v for k, v in r.items() if k not in ("wall_time [s]", "worker")} for r in table]


# --- expanding ------------------------------------------------------------------------------

def test_product_of_a_grid_and_levels_in_order(tmp_path):
    s = st.load_study(write_study(tmp_path, TINY))
    assert [(p.values["w0"], p.values["law"]) for p in s.points] == [
        (500.0, "PID"), (500.0, "OFCESO"), (1000.0, "PID"), (1000.0, "OFCESO")]
    p = s.points[1]
    assert p.overrides["controller.w0"] == "500.0" and p.overrides["controller.law"] == "2"
    assert p.overrides["simulation.stop_time"] == "0.2"
    assert len({p.key for p in s.points}) == 4


def test_linspace_logspace_zip_and_tied_keys(tmp_path):
    s = st.load_study(write_study(tmp_path, """
combine = "zip"
[[factor]]
name = "Ts"
keys = ["controller.Ts", "simulation.step_size", "simulation.output_interval"]
logspace = { start = 1e-4, stop = 4e-4, count = 3 }
[[factor]]
name = "m"
key = "plant.m"
linspace = { start = 0.01, stop = 0.03, count = 3 }
"""))
    assert [p.values["Ts"] for p in s.points] == pytest.approx([1e-4, 2e-4, 4e-4], rel=1e-12)
    assert [p.values["m"] for p in s.points] == pytest.approx([0.01, 0.02, 0.03], rel=1e-12)
    p = s.points[2]
    assert p.overrides["controller.Ts"] == p.overrides["simulation.step_size"] == \
        p.overrides["simulation.output_interval"] == repr(p.values["Ts"])
    assert float(p.overrides["plant.m"]) == p.values["m"]   # the text reads back exactly


def test_random_factors_are_seeded_joint_draws_within_their_laws(tmp_path):
    body = """
[random]
samples = 400
seed = 7
[[factor]]
name = "m"
key = "plant.m"
uniform = { low = 0.016, high = 0.024 }
[[factor]]
name = "B"
key = "plant.B"
normal = { mean = 10.0, std = 0.5 }
[[factor]]
name = "l1"
key = "plant.l1"
lognormal = { median = 0.1, sigma = 0.1 }
[[factor]]
name = "law"
[factor.levels.PID]
"controller.law" = 0
[factor.levels.OFCESO]
"controller.law" = 2
"""
    a = st.load_study(write_study(tmp_path, body))
    b = st.load_study(write_study(tmp_path, body, "again.toml"))
    assert len(a.points) == 800
    assert [p.overrides for p in a.points] == [p.overrides for p in b.points]
    m = np.array([p.values["m"] for p in a.points[::2]])
    B = np.array([p.values["B"] for p in a.points[::2]])
    l1 = np.array([p.values["l1"] for p in a.points[::2]])
    assert m.min() >= 0.016 and m.max() <= 0.024
    assert abs(B.mean() - 10.0) < 4 * 0.5 / 20 and abs(B.std() - 0.5) < 0.1
    assert abs(np.median(np.log(l1)) - math.log(0.1)) < 0.03
    # one draw is shared by the levels: each sample runs under every law
    assert a.points[0].values["m"] == a.points[1].values["m"]
    assert a.points[0].values["law"] == "PID" and a.points[1].values["law"] == "OFCESO"
    assert np.corrcoef(m, B)[0, 1] < 0.2   # separate streams


@pytest.mark.parametrize("study", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_the_shipped_studies_load(study):
    s = st.load_study(study)
    assert len(s.points) >= 9 and s.figure_metrics


# --- bad input: one line, exit 2, nothing run --------------------------------------------------

BAD = [
    ('[[factor]]\nname = "x"\nkey = "plant.mass"\nvalues = [1.0]\n', "plant.mass"),
    ('[[factor]]\nname = "x"\nkey = "controller.w0"\nvalues = []\n', "empty"),
    ('[[factor]]\nname = "x"\nkey = "controller.w0"\nlinspace = { start = 1.0, stop = 2.0, count = 0 }\n',
     "empty range"),
    ('[[factor]]\nname = "x"\nkey = "plant.m"\nvalues = [0.02, "heavy"]\n', "needs a finite number"),
    ('[[factor]]\nname = "x"\nkey = "controller.law"\nvalues = [0, 1.5]\n', "needs an integer"),
    ('[[factor]]\nname = "x"\nkey = "plant.m"\nvalues = [-0.02]\n', "outside the accepted range"),
    ('[[factor]]\nname = "x"\nkey = "simulation.stop_tim"\nvalues = [1.0]\n', "simulation.stop_time"),
    ('[[factor]]\nname = "x"\nkey = "plant.theta"\nvalues = [1.0]\n', "cannot be set"),
    ('[random]\nsamples = 5\n[[factor]]\nname = "x"\nkey = "plant.m"\nuniform = { low = 0.03, high = 0.01 }\n',
     "low < high"),
    ('[[factor]]\nname = "Ts"\nkey = "simulation.step_size"\nvalues = [3e-4]\n', "multiple"),
    ('[[factor]]\nname = "x"\nkey = "plant.m"\nvalues = [0.02]\n[metrics]\nsignals = { "plant.speed" = ["rms"] }\n',
     "plant.speed"),
]


@pytest.mark.parametrize("body,expected", BAD, ids=[e for _, e in BAD])
def test_mistakes_are_one_line_before_any_point_runs(tmp_path, body, expected):
    path = write_study(tmp_path, body)
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", "study", str(path), "--out", str(out),
                           "--workers", "0"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    lines = [x for x in done.stderr.splitlines() if x.strip()]
    assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert expected in lines[0] and str(path) in lines[0]
    assert not out.exists()


def test_a_scheduler_that_does_not_answer_is_one_line(tmp_path, monkeypatch, capsys):
    from esoservo.cli import main
    monkeypatch.setattr(st.cluster, "CONNECT_TIMEOUT", 1.0)
    port = free_port()   # nobody listens there
    rc = main(["study", str(write_study(tmp_path, TINY)), "--out", str(tmp_path / "out"),
               "--scheduler", f"tcp://127.0.0.1:{port}"])
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    assert rc == 2 and len(err) == 1 and f"127.0.0.1:{port}" in err[0] and "1 s" in err[0]
    assert not (tmp_path / "out").exists()


# --- rows ---------------------------------------------------------------------------------------

def test_rows_equal_single_runs_and_the_signal_statistics(tmp_path):
    from esoservo.cosim import read_csv
    from esoservo.runs.run import run_one
    s = st.load_study(write_study(tmp_path, TINY))
    out = tmp_path / "out"
    records = st.run_study(s, out, workers=0, progress=False, log=quiet)
    table = rows(out)
    assert [r["status"] for r in table] == ["ok"] * 4
    assert "rms_z1_after_5s [rad]" in table[0] and "rms(plant.omega) [rad/s]" in table[0]
    p = s.points[3]
    single = run_one(CASE1, tmp_path / "single", {k: v for k, v in p.overrides.items()
                                                  if k != "simulation.record"}, progress=False)
    rec = records[p.key]
    # the same metric names as `esoservo run`, each with the same value
    assert set(s.scenario_units) == set(single) - {"wall_time", "warnings"}
    for k in s.scenario_units:
        assert rec["metrics"][k] == single[k] or (math.isnan(single[k]) and math.isnan(rec["metrics"][k])), k
    omega = read_csv(tmp_path / "single" / "result.csv")["plant.omega"]
    assert rec["metrics"]["final(plant.omega)"] == omega[-1]
    assert rec["metrics"]["max_abs(plant.omega)"] == np.abs(omega).max()
    assert rec["metrics"]["rms(plant.omega)"] == pytest.approx(np.sqrt(np.mean(omega ** 2)), rel=1e-14)
    z1 = read_csv(tmp_path / "single" / "result.csv")["controller.z1"]
    assert len(rec["trace"]["time"]) == 11 and rec["trace"]["controller.z1"][-1] == z1[-1]
    assert rec["trace"]["time"][0] == 0.0 and rec["trace"]["time"][-1] == pytest.approx(0.2)
    assert sorted(p.name for p in out.glob("fig_*.png")) == ["fig_max_abs_z1.png"]
    summary = (out / "summary.md").read_text()
    pid, ofceso = (records[q.key]["metrics"]["max_abs_z1"] for q in s.points[2:])
    assert f"| 1000 | {pid:.3g} | {ofceso:.3g} |" in summary   # the table of the figure, in numbers


def test_rerun_skips_stored_points_and_limit_runs_the_first(tmp_path, monkeypatch):
    s = st.load_study(write_study(tmp_path, TINY))
    out = tmp_path / "out"
    st.run_study(s, out, workers=0, progress=False, log=quiet, limit=2)
    assert [r["point"] for r in rows(out)] == ["0", "1"]
    first = {p.name: p.read_text() for p in (out / "runs").iterdir()}
    assert len(first) == 2 and not list((out / "runs").glob(".*tmp"))
    ran = []
    real = st.run_point
    monkeypatch.setattr(st.runner, "run_point", lambda *a: ran.append(a[1]) or real(*a))
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    assert ran == [s.points[2].overrides, s.points[3].overrides]
    assert {p.name: p.read_text() for p in (out / "runs").iterdir() if p.name in first} == first
    assert [r["point"] for r in rows(out)] == ["0", "1", "2", "3"]
    ran.clear()
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    assert ran == []


def test_failing_diverging_and_timed_out_points_are_rows(tmp_path):
    s = st.load_study(write_study(tmp_path, """
timeout = 0.5
combine = "zip"
[[factor]]
name = "Ts"
key = "controller.Ts"
values = [2e-4, 3e-4, 2e-4, 2e-4]
[[factor]]
name = "w0"
key = "controller.w0"
values = [1000.0, 1000.0, 20000.0, 1000.0]
[[factor]]
name = "T"
key = "simulation.stop_time"
values = [0.2, 0.2, 0.4, 20.0]
"""))
    out = tmp_path / "out"
    st.run_study(s, out, workers=0, progress=False, log=quiet)
    table = rows(out)
    assert [r["status"] for r in table] == ["ok", "failed", "diverged", "timeout"]
    assert "not a whole number of samples" in table[1]["reason"]
    assert "|controller.z1|" in table[2]["reason"]
    assert "0.5 s" in table[3]["reason"] and float(table[3]["wall_time [s]"]) < 5
    assert all("\n" not in r["reason"] for r in table)
    # a timed-out point is tried again on the next run, the others are results
    assert st.load_record(out, s, s.points[3]) is None
    assert st.load_record(out, s, s.points[1])["status"] == "failed"


# --- the same rows everywhere ---------------------------------------------------------------

def free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def dask_cli(*args, log):
    exe = Path(sys.executable).with_name("dask")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen(cmd + list(args), stdout=log, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)


def test_same_rows_in_process_on_a_local_cluster_and_on_an_external_one(tmp_path):
    from distributed import Client
    s = st.load_study(write_study(tmp_path, TINY))
    st.run_study(s, tmp_path / "inproc", workers=0, progress=False, log=quiet)
    st.run_study(s, tmp_path / "local", workers=2, progress=False, log=quiet)
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    with open(tmp_path / "dask.log", "w") as log:
        try:
            procs.append(dask_cli("scheduler", "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard", log=log))
            for i in range(2):
                procs.append(dask_cli("worker", address, "--nthreads", "1", "--nworkers", "1",
                                      "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{i}",
                                      "--local-directory", str(tmp_path / f"w{i}"), log=log))
            with Client(address, timeout=30) as client:
                client.wait_for_workers(2, timeout=30)
            st.run_study(s, tmp_path / "remote", scheduler=address, progress=False, log=quiet)
        finally:
            for p in procs:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
            for p in procs:
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
    base = rows(tmp_path / "inproc")
    assert [r["status"] for r in base] == ["ok"] * 4
    assert numbers_only(rows(tmp_path / "local")) == numbers_only(base)
    remote = rows(tmp_path / "remote")
    assert numbers_only(remote) == numbers_only(base)
    me = f"{socket.gethostname()}:{os.getpid()}"
    assert {r["worker"] for r in base} == {me}
    assert me not in {r["worker"] for r in remote}
    for a, b in zip(sorted((tmp_path / "inproc" / "runs").iterdir()),
                    sorted((tmp_path / "remote" / "runs").iterdir())):
        ra, rb = json.loads(a.read_text()), json.loads(b.read_text())
        assert a.name == b.name and ra["trace"] == rb["trace"] and ra["metrics"] == rb["metrics"]


def test_ctrl_c_keeps_the_finished_points_and_a_rerun_does_the_rest(tmp_path):
    path = write_study(tmp_path, TINY.replace('"simulation.stop_time" = 0.2', '"simulation.stop_time" = 4.0'))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "esoservo.cli", "study", str(path), "--out", str(out), "--workers", "0"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list((out / "runs").glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    stored = {p.name: p.read_text() for p in (out / "runs").glob("*.json")}
    assert 1 <= len(stored) < 4
    assert not [p for p in (out / "runs").iterdir() if p.suffix != ".json"]
    assert len(rows(out)) == len(stored)
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{len(stored)} stored before" in done.stderr
    assert {p.name: p.read_text() for p in (out / "runs").glob("*.json") if p.name in stored} == stored
    assert [r["status"] for r in rows(out)] == ["ok"] * 4


def test_the_key_follows_the_fmus_the_scenario_and_the_overrides(tmp_path):
    s = st.load_study(write_study(tmp_path, TINY))
    keys = [p.key for p in s.points]
    text = CASE1.read_text().replace("../fmus/", str(FMUS) + "/")
    (tmp_path / "commented.toml").write_text("# a comment changes nothing\n" + text)
    assert "f_const = 1.0" in text
    (tmp_path / "changed.toml").write_text(text.replace("f_const = 1.0", "f_const = 0.5"))
    same = st.load_study(_with_scenario(tmp_path, "commented.toml"))
    other = st.load_study(_with_scenario(tmp_path, "changed.toml"))
    assert [p.key for p in same.points] == keys
    assert not set(p.key for p in other.points) & set(keys)
    guids = dict(s.guids, plant="another build")
    assert st.point_key(guids, "x", {}) != st.point_key(s.guids, "x", {})


def _with_scenario(tmp_path, name):
    path = tmp_path / f"study_{name}"
    path.write_text(f'scenario = "{name}"\n' + TINY)
    return path


def test_native_builds_give_the_same_rows(tmp_path):
    from esoservo.build.native import NativeBuildError
    python = st.load_study(write_study(tmp_path, TINY))
    try:
        native = st.load_study(write_study(tmp_path, TINY), native=True)
    except NativeBuildError as e:
        pytest.skip(f"no native builds here: {e}")
    assert set(native.guids.values()).isdisjoint(python.guids.values())   # other FMUs, other keys
    st.run_study(python, tmp_path / "py", workers=0, progress=False, log=quiet)
    st.run_study(native, tmp_path / "native", workers=0, progress=False, log=quiet)
    strip = lambda table: [{k: v for k, v in r.items() if k != "key"} for r in numbers_only(table)]
    assert strip(rows(tmp_path / "native")) == strip(rows(tmp_path / "py"))
