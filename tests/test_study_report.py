"""The report parts: metrics.md parses back as a table with the numbers it was given ("-" where
a metric does not apply), windowed metrics say what a short run covers, the true-position error
keeps beta_hat, and the study summary's within-spec interval and Freedman-Diaconis bins."""
import math

import numpy as np
import pytest

from esoservo.runs.metrics import GAIN, METRICS, MetricsSink, markdown_table, result_metrics
from esoservo.study.coverage import wilson
from esoservo.study.report import fd_bins


def parse_markdown_table(text):
    """Rows of a GitHub Markdown table, cells split on | that are not escaped."""
    import re
    rows = []
    for line in text.strip().splitlines():
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        rows.append(cells)
    return rows


def sample(beta):
    return {"max_abs_z1": 3.8e-3, "max_abs_z1_last_10s": 3.4e-3, "rms_z1_after_5s": 2.6e-3,
            "u_min": -1.84, "u_max": 2.24, "mean_abs_du": 2.4e-4, "final_beta_hat": beta,
            "wall_time": 12.3}


def test_metrics_md_is_a_table_with_one_cell_per_metric():
    rows = {"case1_pid": sample(0.0), "case1_dofc": sample(55.0), "case1_ofceso": sample(0.008),
            "odd|name": dict(sample(1.0), u_min=float("nan"))}
    table = parse_markdown_table(markdown_table(rows, {"case1_pid": "pid", "case1_dofc": "dofc",
                                                       "case1_ofceso": "ofceso"}))
    head, rule, *body = table
    assert len(head) == len(METRICS) + 1 and all(len(r) == len(head) for r in body + [rule])
    assert head[1] == "max |z1| [rad]" and "mean |u_k - u_(k-1)| (chattering) [V]" in head
    assert set(rule) == {"---"}
    by_name = {r[0]: dict(zip(head[1:], r[1:])) for r in body}
    beta = "final beta_hat [rad/s2]"
    assert by_name["case1_pid"][beta] == "-"                  # PID has no beta_hat
    assert by_name["case1_dofc"][beta] == "55 (fixed)"
    assert float(by_name["case1_ofceso"][beta]) == 0.008
    assert by_name["odd|name"]["min u [V]"] == "-"            # NaN: no value
    assert float(by_name["case1_ofceso"]["max |z1| [rad]"]) == 3.8e-3


def sink_of(t, z, beta=True):
    cols = ["time", "controller.z1", "controller.u"] + ([GAIN] if beta else [])
    sink = MetricsSink()
    sink.open(cols, ["f"] * len(cols))
    data = np.column_stack([t, z, np.zeros_like(t)] + ([np.ones_like(t)] if beta else []))
    sink.write(data)
    return sink


def test_a_run_shorter_than_a_window_says_what_the_metric_covers():
    t = np.arange(0, 8.0 + 1e-9, 0.01)
    sink = sink_of(t, np.sin(t))
    notes = sink.windows()
    assert "0 .. 8 s" in notes["max_abs_z1_last_10s"] and "longer than the run" in notes["max_abs_z1_last_10s"]
    assert "rms_z1_after_5s" not in notes
    assert sink.metrics()["max_abs_z1_last_10s"] == pytest.approx(1.0, abs=1e-4)  # the whole run
    assert "rms_z1_after_5s" in sink_of(t[t < 4.0], np.sin(t[t < 4.0])).windows()
    long = np.arange(0, 30.0, 0.01)
    assert sink_of(long, np.sin(long)).windows() == {}


class Result:
    """The little of a cosim Result that result_metrics reads."""

    def __init__(self, columns):
        self.columns = columns
        self.names = list(columns)
        self.time = columns["time"]
        self.metadata = {}

    def __getitem__(self, name):
        return self.columns[name]


def test_the_true_error_as_the_metric_keeps_beta_hat():
    t = np.linspace(0, 12, 1201)
    r = Result({"time": t, "reference.x1d": np.sin(t), "plant.theta_true": 0.9 * np.sin(t),
                "controller.u": np.cos(t), GAIN: np.full_like(t, 0.25)})
    m = result_metrics(r, {"error": ["reference.x1d", "plant.theta_true"], "input": "controller.u",
                           "after": 5.0})
    assert m["final_beta_hat"] == 0.25
    assert m["max_abs_z1"] == pytest.approx(0.1 * np.abs(np.sin(t)).max())


def test_wilson_interval_and_freedman_diaconis_bins():
    # Wilson's interval for 8 of 10 (Agresti & Coull 1998, table of the score interval): 0.490 .. 0.943
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=5e-4) and hi == pytest.approx(0.9433, abs=5e-4)
    assert wilson(0, 20)[0] == 0.0 and wilson(20, 20)[1] == 1.0
    x = np.random.default_rng(1).normal(size=1000)
    edges = fd_bins(x)
    iqr = np.subtract(*np.percentile(x, [75, 25]))
    assert np.diff(edges)[0] == pytest.approx(2 * iqr / 1000 ** (1 / 3), rel=0.05)
    assert len(fd_bins(np.full(5, 2.0))) == 2        # one value: one bin
    logs = fd_bins(10 ** x, log=True)
    assert np.diff(np.log10(logs))[0] == pytest.approx(np.diff(edges)[0], rel=1e-6)


def test_table_headings_and_the_nominal_line_of_a_grid():
    from esoservo.study.report import _factor_text, _nearest
    assert [_factor_text(x) for x in (4096, 1048576.0, 0.0, 2.5e-4, "case1")] == \
        ["4096", "1048576", "0", "0.00025", "case1"]
    grid = [float(x) for x in np.geomspace(0.01, 0.04, 5)]   # 0.020000000000000004, not 0.02
    assert 0.02 not in grid and _nearest(grid, 0.02) == 2 and _nearest(grid, 0.025) is None
