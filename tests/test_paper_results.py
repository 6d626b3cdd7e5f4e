"""`esoservo reproduce` on the paper's full horizons (50 s and 100 s, about 3 minutes on
2 cores): the paper's qualitative results and the error bounds read off its figures
(../shared/design/control-law.md, 'What the paper shows')."""
import json

import numpy as np
import pytest

from conftest import SCENARIOS
from esoservo.runs.figures import read_result
from esoservo.runs.reproduce import PAPER_RUNS, RESULT_FILE, reproduce

pytestmark = pytest.mark.slow   # about 3 minutes on 2 cores: `pytest -m slow`


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    metrics = reproduce(out, jobs=2, scenario_dir=SCENARIOS)   # builds beside them, not in fmus/
    return out, metrics


def error(out, name):
    r = read_result(out / name / RESULT_FILE)
    return r.time, r["controller.z1"]


@pytest.mark.parametrize("case", [1, 2])
def test_ofceso_has_the_smallest_rms_error_and_pid_the_largest(paper, case):
    _, m = paper
    rms = {law: m[f"case{case}_{law}"]["rms_z1_after_5s"] for law in ("pid", "dofc", "ofceso")}
    assert rms["ofceso"] < rms["dofc"] < rms["pid"], rms


@pytest.mark.parametrize("case", [1, 2])
def test_the_readmes_claims_per_metric(paper, case):
    """README, "What it measures": OFCESO tracks best by the RMS after 5 s and the max over the
    last 10 s, DOFC has the smallest peak, PID is worst by every error metric."""
    _, m = paper
    laws = ("pid", "dofc", "ofceso")
    for metric in ("rms_z1_after_5s", "max_abs_z1_last_10s"):
        values = {law: m[f"case{case}_{law}"][metric] for law in laws}
        assert min(values, key=values.get) == "ofceso", (metric, values)
    peaks = {law: m[f"case{case}_{law}"]["max_abs_z1"] for law in laws}
    assert min(peaks, key=peaks.get) == "dofc", peaks
    for metric in ("rms_z1_after_5s", "max_abs_z1_last_10s", "max_abs_z1"):
        values = {law: m[f"case{case}_{law}"][metric] for law in laws}
        assert max(values, key=values.get) == "pid", (metric, values)


def test_ofceso_after_the_transient_is_100_times_better_than_pid_in_case_1(paper):
    _, m = paper
    assert m["case1_ofceso"]["max_abs_z1_last_10s"] * 100 <= m["case1_pid"]["max_abs_z1_last_10s"]


@pytest.mark.parametrize("case", [1, 2])
def test_dofc_chatters_50_times_more_than_ofceso(paper, case):
    _, m = paper
    assert m[f"case{case}_dofc"]["mean_abs_du"] >= 50 * m[f"case{case}_ofceso"]["mean_abs_du"]


# (run, lowest z1, highest z1) in rad, from the paper's figures 2-8
BOUNDS = [
    ("case1_pid", -5e-3, 5e-3),
    ("case2_pid", -5e-3, 5e-3),
    ("case1_dofc", -1e-4, 1e-3),     # the paper: "within about 0..1e-3"
    ("case2_dofc", -1e-3, 1e-3),
    ("case1_ofceso", -1e-3, 2e-3),
    ("case2_ofceso", -1e-3, 1e-3),
]


@pytest.mark.parametrize("name,low,high", BOUNDS)
def test_tracking_errors_stay_within_the_papers_figures(paper, name, low, high):
    out, _ = paper
    _, z1 = error(out, name)
    assert low <= z1.min() and z1.max() <= high, (z1.min(), z1.max())


def test_ofceso_error_is_near_zero_after_the_transient_in_case_1(paper):
    out, _ = paper
    t, z1 = error(out, "case1_ofceso")
    assert np.max(np.abs(z1[t > 20.0])) < 1e-5


def test_ofceso_error_decays_in_case_2_while_beta_hat_grows(paper):
    # With f = sin t the ESO lags the disturbance by about 3 f'/(m w0) = 0.15 rad/s2;
    # the error shrinks as beta_hat grows towards that residual.
    out, _ = paper
    r = read_result(out / "case2_ofceso" / RESULT_FILE)
    t, z1, bh = r.time, r["controller.z1"], r["controller.beta_hat"]
    early = np.max(np.abs(z1[(t > 10.0) & (t < 20.0)]))
    late = np.max(np.abs(z1[t > 90.0]))
    assert late < 0.5 * early
    assert bh[t >= 50.0][0] < bh[-1] and 0.05 < bh[-1] < 0.3


def test_beta_hat_of_case_1_settles(paper):
    out, _ = paper
    r = read_result(out / "case1_ofceso" / RESULT_FILE)
    bh = r["controller.beta_hat"]
    assert bh[-1] > 0.0
    assert abs(bh[-1] - bh[r.time >= 40.0][0]) < 0.01 * bh[-1]


def test_reproduce_writes_figures_metrics_and_every_run(paper):
    out, m = paper
    assert sorted(m) == sorted(PAPER_RUNS)
    assert len(list(out.glob("fig*.png"))) == 8
    table = (out / "metrics.md").read_text()
    assert all(name in table for name in PAPER_RUNS)
    for name in PAPER_RUNS:
        run = json.loads((out / name / "run.json").read_text())
        assert run["completed"] and run["instances"]["plant"]["guid"]
