"""`esoservo reproduce` records what the figures need and no more, with the metrics of a full
recording, and builds no FMU whose sources did not change."""
import json

import numpy as np
import pytest

from conftest import SCENARIOS
from esoservo.build import stamp
from esoservo.runs.figures import PAPER_COLUMNS
from esoservo.runs.reproduce import PAPER_RUNS, RESULT_FILE, reproduce
from esoservo.runs.run import run_one

STOP = "0.5"   # s


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    fmus = SCENARIOS.parent / "fmus"     # the FMUs the scenarios beside them name
    stamp.build_all(fmus, versions=(2,), kinds=("python",))
    out = tmp_path_factory.mktemp("paper")
    import contextlib
    import io
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        metrics = reproduce(out, {"simulation.stop_time": STOP}, jobs=2, scenario_dir=SCENARIOS)
    return out, metrics, said.getvalue()


def test_no_fmu_is_rebuilt_when_its_sources_did_not_change(paper):
    _, _, said = paper
    lines = said.splitlines()
    assert sum(line.startswith("up to date ") for line in lines) == 3, said
    assert not any(line.startswith("built ") for line in lines), said


def test_a_line_per_finished_case(paper):
    _, metrics, said = paper
    for name in PAPER_RUNS:
        assert f"{name}: max|z1| = {metrics[name]['max_abs_z1']:.3g} rad" in said


def test_each_case_records_only_the_figures_columns_as_npy(paper):
    out, _, _ = paper
    rows = round(float(STOP) / 2e-4) + 1         # every sample of Ts = 0.2 ms, both ends
    for name in PAPER_RUNS:
        values = np.load(out / name / RESULT_FILE)
        assert values.dtype.names == ("time", *PAPER_COLUMNS)
        assert len(values) == rows
        assert (out / name / RESULT_FILE).stat().st_size == 4096 + rows * 8 * (1 + len(PAPER_COLUMNS))
        assert not (out / name / "result.csv").exists()
        run = json.loads((out / name / "run.json").read_text())
        assert run["completed"] and RESULT_FILE in run["files"]


def test_the_metrics_are_those_of_a_run_that_records_everything(paper, tmp_path):
    """The metrics stream from every macro step (runs/metrics.MetricsSink), not from what is
    recorded: the scenario's own ten columns as CSV give the same numbers."""
    _, metrics, _ = paper
    for name in ("case1_dofc", "case2_ofceso"):
        full = run_one(SCENARIOS / f"{name}.toml", tmp_path / name, {"simulation.stop_time": STOP},
                       progress=False)
        assert len(np.genfromtxt(tmp_path / name / "result.csv", delimiter=",", max_rows=1,
                                 dtype=str)) == 10
        mine = metrics[name]
        assert set(full) == set(mine)
        for key in full:       # to the last bit; NaN (a window past the run's end) as NaN
            if key != "wall_time":
                assert np.array_equal(full[key], mine[key], equal_nan=True), (name, key)
        assert full["mean_abs_du"] > 0     # the chattering metric: every sample counts


@pytest.mark.parametrize("bar", ["1", pytest.param(None, marks=pytest.mark.slow)])
def test_a_bar_on_a_terminal_only_and_a_line_per_case_either_way(tmp_path, bar):
    """ESOSERVO_PROGRESS=1 stands for a terminal (base/progress.py); without it, in a pipe, no
    bar is drawn (slow: base/progress's own tests hold the rule); the case lines on stdout are
    whole in both."""
    import os
    import subprocess
    import sys
    from conftest import REPO
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("ESOSERVO_PROGRESS", None)
    if bar:
        env["ESOSERVO_PROGRESS"] = bar
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", "reproduce", "--scenarios",
                           str(SCENARIOS), "--out", str(tmp_path / "p"), "--stop-time", "1",
                           "--jobs", "2"], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    case_lines = [line for line in done.stdout.splitlines() if line.startswith("case")]
    assert sorted(line.split(":")[0] for line in case_lines) == sorted(PAPER_RUNS)
    assert all(" rad, done after " in line for line in case_lines)
    if bar:
        # in simulated seconds: six cases of 1 s; tqdm redraws at most every 0.1 s and a bar
        # that leaves no trace is cleared at its end, so the last count drawn may be below 6
        import re
        drawn = [int(k) for k in re.findall(r"reproduce \(simulated\):.*?\| (\d+)/6 \[", done.stderr)]
        assert drawn and max(drawn) > 0, done.stderr
    else:
        assert "reproduce" not in done.stderr and "6/6" not in done.stderr, done.stderr


def test_the_bar_counts_simulated_seconds_as_the_cases_run(tmp_path, monkeypatch):
    """Within a case too (each block of recorded rows moves it), up to the six cases' horizon
    (one process: every block is seen, not only those of a poll)."""
    from esoservo.base import progress as progress_module

    class Bar:
        def __init__(self, total=None, **kwargs):
            self.total, self.updates = total, []

        def __enter__(self):
            bars.append(self)
            return self

        def __exit__(self, *exc):
            return False

        def update(self, n=1):
            self.updates.append(n)
    bars = []
    monkeypatch.setattr(progress_module, "progress", Bar)
    reproduce(tmp_path / "p", {"simulation.stop_time": "2"}, jobs=1, scenario_dir=SCENARIOS)
    bar, = bars
    assert bar.total == 12                     # 6 cases x 2 s
    assert sum(bar.updates) == 12 and all(n >= 0 for n in bar.updates)
    assert sum(1 for n in bar.updates if n) > 6   # moved inside the cases, not only at their ends


def test_the_size_it_writes_is_said_before_the_cases_run(paper):
    out, _, said = paper
    line, = [line for line in said.splitlines() if line.startswith("reproduce: ")]
    rows = sum(len(np.load(out / name / RESULT_FILE)) for name in PAPER_RUNS)
    size = sum((out / name / RESULT_FILE).stat().st_size for name in PAPER_RUNS)
    assert line == (f"reproduce: 6 cases, {rows:,} rows, about {size / 1e6:,.0f} MB of "
                    f"{RESULT_FILE} into {out}")
    assert said.index(line) < said.index("case1_pid: ")
