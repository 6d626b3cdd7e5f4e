"""A study answers "is my spec met, and in how much of the factor range?": the verdict of
esoservo.runs.spec for each run (beside its metrics, in runs.csv), the scenario's [metrics] as
`esoservo run` names them, counts of points and distinct runs in one wording, the fraction
meeting the spec per design checked against hand-computed cases (a second implementation of the
Saltelli base rows, Wilson's interval from a published table), and Ctrl-C on a local Dask
cluster stopping with one line."""
import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from esoservo import study as st
from esoservo.study.coverage import coverage, coverage_text, wilson
from esoservo.study.store import counts, counts_text, repeats_text, spec_met
from conftest import FMUS, SCENARIOS
from conftest import REPO as ROOT
from conftest import python_fmus

CASE1 = SCENARIOS / "case1_ofceso.toml"


@pytest.fixture(scope="module", autouse=True)
def paper_fmus():
    return python_fmus(FMUS)   # built once per session (conftest)


def write_study(tmp_path, body, name="s.toml", scenario=CASE1):
    path = tmp_path / name
    path.write_text(f'scenario = "{scenario}"\n' + body)
    return path


def quiet(*_):
    pass


def rows(out):
    with open(out / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


# --- the fraction by hand ----------------------------------------------------------------------

def test_wilson_interval_of_7_of_10_by_hand():
    # p = 0.7, z = 1.959964: centre (0.7 + z^2/20) / (1 + z^2/10) = 0.644492, half-width
    # z sqrt(0.021 + z^2/400) / (1 + z^2/10) = 0.247715
    lo, hi = wilson(7, 10)
    assert lo == pytest.approx(0.396777, abs=2e-6) and hi == pytest.approx(0.892207, abs=2e-6)
    assert all(math.isnan(x) for x in wilson(0, 0))   # no runs, no interval


def _rec(status, met=None):
    rec = {"status": status, "metrics": {}, "overrides": {}}
    if met is not None:
        rec["spec"] = {"met": met, "bounds": {}, "empty_window": None, "spec": {}}
    return rec


def test_coverage_counts_each_distinct_run_once_and_leaves_out_runs_without_a_result():
    # 13 points of a Monte Carlo: 7 met, 2 missed, 1 diverged (a miss), 1 timeout (no
    # result), 1 not run, and the 13th repeats the first point's run (counted once)
    statuses = [("ok", True)] * 7 + [("ok", False)] * 2 + [("diverged", None), ("timeout", None)]
    points = [SimpleNamespace(key=f"k{i}", row=i) for i in range(12)] + [SimpleNamespace(key="k0", row=12)]
    records = {f"k{i}": _rec(*s) for i, s in enumerate(statuses)}
    study = SimpleNamespace(design="monte_carlo", factors=[SimpleNamespace(kind="random")],
                            points=points, morris_levels=4)
    c = coverage(study, records, {p.key: "" for p in points}, spec_met)[""]
    assert (c["met"], c["runs"], c["no_result"], c["not_run"]) == (7, 10, 1, 1)
    assert (c["low"], c["high"]) == wilson(7, 10)
    assert coverage_text(c) == ("7 of 10 runs: 70.0 % (95 % interval 39.7 .. 89.2 %); left out: "
                                "1 without a result (timeout, lost), 1 not run yet")
    # a grid is no random sample: the fraction without an interval
    study.factors = [SimpleNamespace(kind="grid")]
    grid = coverage(study, records, {p.key: "" for p in points}, spec_met)[""]
    assert grid["fraction"] == 0.7 and math.isnan(grid["low"])
    assert "interval" not in coverage_text(grid)


def _fake_verdict(spec, met, value):
    limit = spec["run_spec"]["max_error"]
    return {"met": bool(met), "empty_window": None, "spec": spec["run_spec"],
            "bounds": {"max_error": {"value": value, "limit": limit, "margin": limit - value,
                                     "unit": "rad", "met": bool(met)}}}


# the spec is met where the stand-in factors x, y (plant.B, plant.kf, each uniform on [1, 2])
# have x + y - 2 below a level's threshold c <= 1: a probability known exactly, c^2 / 2
THRESHOLD = {"easy": 0.8, "hard": 0.6}


def fake_run(scenario, overrides, spec):
    x, y, level = (float(overrides[k]) for k in ("plant.B", "plant.kf", "plant.f_amp"))
    met = x + y - 2.0 < THRESHOLD["hard" if level else "easy"]
    return {"status": "ok", "reason": "", "metrics": {"final(plant.omega)": x}, "trace": None,
            "wall_time_s": 0.0, "worker": "test", "spec": _fake_verdict(spec, met, x + y - 2.0)}


FAKE = """
[metrics]
scenario = false
signals = { "plant.omega" = ["final"] }
[spec]
settling_time = 0.5
max_error = 1e-3
[[factor]]
name = "x"
key = "plant.B"
uniform = { low = 1.0, high = 2.0 }
[[factor]]
name = "y"
key = "plant.kf"
uniform = { low = 1.0, high = 2.0 }
[[factor]]
name = "load"
[factor.levels.easy]
"plant.f_amp" = 0.0
[factor.levels.hard]
"plant.f_amp" = 1.0
"""


def test_sobol_fraction_counts_the_base_rows_as_a_second_implementation_finds_them(tmp_path, monkeypatch):
    from scipy.stats import qmc
    n, seed = 16, 7
    s = st.load_study(write_study(tmp_path, f'design = "sobol"\n[random]\nsamples = {n}\nseed = {seed}\n' + FAKE))
    assert len(s.points) == 2 * n * 6 and len({p.key for p in s.points}) == 2 * n * 4
    monkeypatch.setattr(st.runner, "run_point", fake_run)
    out = tmp_path / "out"
    records = st.run_study(s, out, workers=0, progress=False, log=quiet)
    # Saltelli's base matrices A and B: the scrambled Sobol' sequence of 2D dimensions that
    # SALib draws (its first D columns A, its last D columns B), x = 1 + u
    base = qmc.Sobol(d=4, scramble=True, seed=seed).random(n)
    sum_ab = np.concatenate([base[:, 0] + base[:, 1], base[:, 2] + base[:, 3]])   # x + y - 2
    from esoservo.study.report import spec_coverage
    got = spec_coverage(s, records)
    for level, threshold in THRESHOLD.items():
        k = int(np.sum(sum_ab < threshold))
        c = got[level]
        assert (c["met"], c["runs"], c["counted"]) == (k, 2 * n, "base rows (A, B)"), level
        assert (c["low"], c["high"]) == wilson(k, 2 * n)
    summary = (out / "summary.md").read_text()
    assert f"{2 * n * 6} points = {2 * n * 4} distinct runs: {2 * n * 4} ok." in summary
    assert "AB_1 and BA_2, AB_2 and BA_1 coincide" in summary
    assert f"| easy | {got['easy']['met']} / {2 * n} |" in summary
    assert "base rows A and B" in summary


def test_monte_carlo_fraction_is_the_share_of_draws_and_its_interval_holds_the_truth(tmp_path, monkeypatch):
    s = st.load_study(write_study(tmp_path, '[random]\nsamples = 400\nseed = 3\n' + FAKE))
    monkeypatch.setattr(st.runner, "run_point", fake_run)
    records = st.run_study(s, tmp_path / "out", workers=0, progress=False, log=quiet)
    from esoservo.study.report import spec_coverage
    got = spec_coverage(s, records)
    for level, threshold in THRESHOLD.items():
        mine = [p for p in s.points if p.values["load"] == level]
        k = sum(p.values["x"] + p.values["y"] - 2.0 < threshold for p in mine)   # from the draws
        c = got[level]
        assert (c["met"], c["runs"]) == (k, 400) and c["fraction"] == k / 400
        truth = threshold ** 2 / 2              # P(x + y - 2 < c) for x, y ~ U(1, 2), c <= 1
        assert c["low"] < truth < c["high"], (level, c)


def test_counts_say_points_and_distinct_runs_in_one_wording():
    study = SimpleNamespace(points=[SimpleNamespace(key=k) for k in "aabcd"],
                            factors=[SimpleNamespace(kind="random")] * 2, design="sobol",
                            morris_levels=4)
    c = counts(study, {"a": _rec("ok"), "b": _rec("diverged")})
    assert counts_text(study, c) == "3 of 5 points = 2 of 4 distinct runs: 1 ok, 1 diverged"
    assert repeats_text(study, c).startswith("1 of the 5 points repeat another point's overrides "
                                             "(Saltelli's design of 2 factors")
    whole = counts(study, {k: _rec("ok") for k in "abcd"})
    assert counts_text(study, whole) == "5 points = 4 distinct runs: 4 ok"
    study.points = study.points[1:]
    assert counts_text(study, counts(study, {k: _rec("ok") for k in "abcd"})) == "4 points: 4 ok"


# --- real runs ---------------------------------------------------------------------------------

GRID = """
description = "w0 grid"
[set]
"simulation.stop_time" = 1.0
[[factor]]
name = "w0"
key = "controller.w0"
values = [300.0, 600.0, 1200.0]
[spec]
settling_time = 0.5     # s
max_error = 2e-3        # rad
max_chatter = 0.1       # V
"""


def test_each_run_has_the_spec_verdict_that_its_single_run_gives(tmp_path, monkeypatch, capsys):
    from esoservo.cli import main
    from esoservo.cosim import read_csv
    from esoservo.runs.run import run_one
    path = write_study(tmp_path, GRID)
    out = tmp_path / "out"
    monkeypatch.setenv("ESOSERVO_PROGRESS", "1")    # the bar, as on a terminal
    assert main(["study", str(path), "--out", str(out), "--workers", "0"]) == 0
    std = capsys.readouterr()
    assert "study: 100%" in std.err and "3/3" in std.err
    table = rows(out)
    assert [r["spec met"] for r in table] == ["false", "true", "true"]
    # the first point run alone: its max |x1d - theta_true| for t >= 0.5 s, by numpy
    s = st.load_study(path)
    p = s.points[0]
    run_one(CASE1, tmp_path / "single", {k: v for k, v in p.overrides.items()
                                         if k != "simulation.record"}, progress=False)
    r = read_csv(tmp_path / "single" / "result.csv")
    window = r.time >= 0.5
    by_hand = float(np.max(np.abs(r["reference.x1d"] - r["plant.theta_true"])[window]))
    chatter = float(np.mean(np.abs(np.diff(r["controller.u"][window]))))
    rec = json.loads((out / "runs" / f"{p.key}.json").read_text())
    bound = rec["spec"]["bounds"]["max_error"]
    assert bound["value"] == pytest.approx(by_hand, rel=1e-12) and by_hand > 2e-3
    assert bound["margin"] == pytest.approx(2e-3 - by_hand, rel=1e-12) and not bound["met"]
    assert rec["spec"]["bounds"]["max_chatter"]["value"] == pytest.approx(chatter, rel=1e-9)
    assert float(table[0]["max_error [rad]"]) == bound["value"]
    assert float(table[0]["max_error margin [rad]"]) == bound["margin"]
    # the answer: 2 of the grid's 3 points, no interval (a grid is no sample)
    assert std.out.splitlines()[-2:] == ["3 points: 3 ok", "spec met in 2 of 3 runs: 66.7 %"]
    summary = (out / "summary.md").read_text()
    assert "## Spec: settling_time = 0.5 s, max_error = 0.002 rad, max_chatter = 0.1 V" in summary
    assert "| all | 2 / 3 | 0.667 | - |  |" in summary and "a grid is no random sample" in summary
    assert "| all | 2 / 3 | 3 / 3 |" in summary       # max_error binds, chatter holds everywhere
    # the default figure: the spec's first bound against the factor, its values in numbers
    assert (out / "fig_spec.max_error.png").exists()
    assert f"| 300 | {by_hand:.3g} |" in summary.split("## spec.max_error [rad]")[1]
    furthest = summary.split("Furthest from the spec")[1].splitlines()[4]
    assert furthest == f"| 0 | ok | {(2e-3 - by_hand) / 2e-3:+.1%} | w0 = 300 rad/s |"
    # another spec: the stored runs are measured again, not reused with the old verdict
    path.write_text(path.read_text().replace("max_error = 2e-3", "max_error = 5e-3"))
    assert main(["study", str(path), "--out", str(out), "--workers", "0"]) == 0
    std = capsys.readouterr()
    assert "3 runs to make" in std.err and "spec met in 3 of 3 runs: 100.0 %" in std.out
    assert [r["spec met"] for r in rows(out)] == ["true"] * 3


def test_a_study_uses_the_scenarios_metrics_as_run_does(tmp_path):
    from esoservo.runs.run import run_one
    text = CASE1.read_text().replace("../fmus/", str(FMUS) + "/")
    scenario = tmp_path / "mine.toml"
    scenario.write_text(text + '\n[metrics]\nerror = ["reference.x1d", "plant.theta_true"]\n'
                        'input = "controller.u"\nafter = 0.5\n')
    s = st.load_study(write_study(tmp_path, GRID.replace("300.0, 600.0, 1200.0", "600.0"),
                                  scenario=scenario))
    out = tmp_path / "out"
    rec = st.run_study(s, out, workers=0, progress=False, log=quiet)[s.points[0].key]
    single = run_one(scenario, tmp_path / "single", {"controller.w0": "600.0",
                                                     "simulation.stop_time": "1.0"}, progress=False)
    names = set(single) - {"wall_time", "warnings"}
    # run's streaming MetricsSink does not sample beta_hat under a [metrics] table, while
    # result_metrics (and metric_units) keep final_beta_hat: esoservo/runs/metrics.py's to settle
    assert "rms_z1_after_0.5s" in names and set(rec["metrics"]) - {"final_beta_hat"} == names
    for k in names:
        assert rec["metrics"][k] == single[k] or (math.isnan(single[k]) and math.isnan(rec["metrics"][k])), k
    # z1 here is the true error: its max after 0.5 s is the spec's max_error value
    assert "rms_z1_after_0.5s [rad]" in rows(out)[0]


def test_the_scenarios_spec_is_read_with_what_it_extends(tmp_path):
    """The study takes the base scenario's [spec] from the loader's Scenario.tables: the table
    as the loader merged it over what the file extends."""
    from esoservo.cosim.scenario import scenario_document
    from esoservo.runs.spec import Spec
    from esoservo.runs.spec import scenario_spec   # what the study's loader calls
    (tmp_path / "base.toml").write_text("[spec]\nsettling_time = 2.0\nmax_error = 2e-3\n")
    (tmp_path / "mine.toml").write_text('extends = "base.toml"\n[spec]\nmax_voltage = 12.0\n')

    def loaded(name):   # what load_scenario keeps of a file's application tables
        return SimpleNamespace(path=tmp_path / name, tables={k: v for k, v in scenario_document(tmp_path / name).items()
                                       if k == "spec"})
    assert scenario_spec(loaded("mine.toml")) == Spec(settling_time=2.0, max_error=2e-3, max_voltage=12.0)
    assert scenario_spec(loaded("base.toml")).max_voltage is None
    (tmp_path / "none.toml").write_text("description = 'no spec'\n")
    assert scenario_spec(loaded("none.toml")) is None
    assert scenario_spec(SimpleNamespace(path="x.ssp")) is None     # an SSP: no tables


@pytest.mark.parametrize("body,expected", [
    ("[spec]\nsettling_time = 0.5\n", "spec.max_error: missing"),
    ("[spec]\nsettling_time = 0.5\nmax_error = -1.0\n", "spec.max_error = -1.0: accepted: a finite number > 0"),
])
def test_a_wrong_run_spec_in_a_study_is_one_line(tmp_path, body, expected):
    path = write_study(tmp_path, GRID.split("[spec]")[0] + body)
    with pytest.raises(st.StudyError) as e:
        st.load_study(path)
    assert len(str(e.value).splitlines()) == 1 and expected in str(e.value), str(e.value)


def test_measure_point_on_a_hand_made_result():
    from esoservo.study.measure import measure_point
    t = np.linspace(0.0, 10.0, 1001)              # t = 5.0 is a sample: where windows differ
    x1d = np.sin(t)
    theta = x1d - np.where(t >= 2.0, 1e-3, 0.1) * np.cos(t)   # error 1e-3 |cos t| from 2 s
    u = np.where(np.arange(len(t)) % 2, 0.5, -0.5)            # chatter |du| = 1 V every step
    cols = {"reference.x1d": x1d, "plant.theta_true": theta, "controller.u": u,
            "controller.z1": x1d - theta, "controller.beta_hat": np.zeros_like(t)}
    result = type("R", (), {"time": t, "names": list(cols), "metadata": {},
                            "__getitem__": lambda self, k: cols[k], "__len__": lambda self: len(t)})()
    spec = {"scenario_metrics": ["rms_z1_after_5s"], "metrics_definition": None,
            "signal_stats": {"controller.z1": ["rms_after_5s"]}, "trace": None,
            "run_spec": {"settling_time": 2.0, "max_error": 1e-3, "max_chatter": 0.5},
            "spec_input": "controller.u"}
    metrics, _, verdict = measure_point(result, spec)
    # the study's statistic and the scenario metric: one window rule, one number
    assert metrics["rms_after_5s(controller.z1)"] == metrics["rms_z1_after_5s"]
    bounds = verdict["bounds"]
    assert bounds["max_error"]["value"] == pytest.approx(1e-3 * np.abs(np.cos(t[t >= 2.0])).max(), rel=1e-12)
    assert bounds["max_error"]["met"] and bounds["max_chatter"]["value"] == 1.0
    assert not bounds["max_chatter"]["met"] and verdict["met"] is False


# --- Ctrl-C on a cluster -----------------------------------------------------------------------

def test_local_cluster_workers_ignore_sigint_also_after_a_restart(monkeypatch):
    from multiprocessing import popen_spawn_posix
    from esoservo.study.cluster import connect
    at_spawn = []   # the client process's SIGINT handler as each worker process is spawned
    launch = popen_spawn_posix.Popen._launch

    def watched(self, process_obj):
        at_spawn.append(signal.getsignal(signal.SIGINT))
        return launch(self, process_obj)
    monkeypatch.setattr(popen_spawn_posix.Popen, "_launch", watched)
    before = signal.getsignal(signal.SIGINT)
    client, cluster = connect(workers=1)
    try:
        assert signal.getsignal(signal.SIGINT) is before       # the client's own: unchanged
        assert at_spawn == [signal.SIG_IGN]                    # inherited from the start
        ignored = lambda: signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        assert list(client.run(ignored).values()) == [True]
        client.restart()                                       # a new worker process, spawned
        assert at_spawn[1:] == [before]                        # with the client's handler: the
        assert list(client.run(ignored).values()) == [True]    # preload ignores SIGINT there
    finally:
        client.close()
        cluster.close()


# a worker still inside a run after Ctrl-C once logged a heartbeat traceback when the scheduler
# went away before it (1 run in 4): cluster.dask_setup keeps the workers' logs off the terminal
def test_ctrl_c_on_a_local_cluster_is_one_line_and_keeps_the_stored_runs(tmp_path):
    body = GRID.replace("300.0, 600.0, 1200.0", "300.0, 400.0, 500.0, 600.0, 800.0, 1000.0, 1200.0, 1500.0")
    path = write_study(tmp_path, body.replace('"simulation.stop_time" = 1.0', '"simulation.stop_time" = 3.0'))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "esoservo.cli", "study", str(path), "--out", str(out), "--workers", "2"]
    # a session of its own: SIGINT to the whole process group, as a terminal's Ctrl-C sends it
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while not list((out / "runs").glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    lines = err.strip().splitlines()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(lines) == 3, err
    assert lines[0].endswith(f"8 points -> {out}") and lines[1] == "8 runs to make"
    stored = list((out / "runs").glob("*.json"))
    assert lines[2] == (f"esoservo: study interrupted; {len(stored)} distinct runs are stored in "
                        f"{out / 'runs'}, the same command runs the rest")
    assert 1 <= len(stored) < 8 and len(rows(out)) == len(stored)
    assert all(json.loads(p.read_text())["status"] == "ok" for p in stored)


# --- names and units ---------------------------------------------------------------------------

@pytest.mark.parametrize("body,expected", [
    ("[random]\nsample = 4\n", "random: unknown key 'sample'; accepted: levels, samples, seed; did you mean samples?"),
    ("[metrics]\nsignal = {}\n", "metrics: unknown key 'signal'; accepted: scenario, signals; did you mean signals?"),
    ('[metrics]\nsignals = { "plant.omega" = ["max_ab"] }\n', "; did you mean max_abs, max?"),
    ('[trace]\nsignals = ["controller.z1"]\npoint = 5\n', "trace: unknown key 'point'; accepted: points, signals; did you mean points?"),
    ('[figures]\nmetric = ["max_abs_z1"]\n', "figures: unknown key 'metric'; accepted: metrics; did you mean metrics?"),
    ("[spec]\nsettling_time = 0.5\nmax_eror = 2e-3\n", "; did you mean max_error"),
])
def test_every_key_of_a_study_table_gets_a_did_you_mean(tmp_path, body, expected):
    path = write_study(tmp_path, GRID.split("[spec]")[0] + body)
    with pytest.raises(st.StudyError) as e:
        st.load_study(path)
    assert expected in str(e.value), str(e.value)


def test_a_dimensionless_factor_has_no_unit_1_in_its_labels(tmp_path):
    s = st.load_study(write_study(tmp_path, '[[factor]]\nname = "alpha"\nkey = "controller.alpha"\nvalues = [100.0]\n'))
    assert s.factors[0].unit == "" and "alpha" in st.store.csv_columns(s)
    assert not any("[1]" in c for c in st.store.csv_columns(s))
