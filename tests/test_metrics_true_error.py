"""The true-position error x1d - theta_true has metrics of its own (max_abs_true_error,
max_abs_true_error_last_10s, rms_true_error_after_5s, rad) beside the measured-position ones,
in `esoservo run`'s metrics.json and in a study's rows: checked against numpy on the columns of
result.csv, with an encoder and sensor noise so that the two errors differ."""
import json

import numpy as np
import pytest

from esoservo import study as st
from esoservo.cosim import read_csv
from esoservo.runs.metrics import METRICS, TRUE_METRICS, markdown_table

# 12 s (longer than the 10 s window, so "last 10 s" is not the whole run), a coarse encoder and
# noise (theta_meas != theta_true); Ts = 0.5 ms keeps the Python builds quick
SENSOR = {"simulation.stop_time": "12", "controller.Ts": "5e-4", "simulation.step_size": "5e-4",
          "simulation.output_interval": "5e-4", "plant.encoder_counts": "4096",
          "plant.noise_std": "1e-5", "plant.noise_seed": "3"}


def window_metrics(t, e, after=5.0):
    """The three error metrics, computed directly on the rows."""
    return {"max_abs": np.max(np.abs(e)),
            "max_abs_last_10s": np.max(np.abs(e[t >= t[-1] - 10.0])),
            "rms_after": np.sqrt(np.mean(e[t >= after] ** 2))}


@pytest.fixture(scope="module")
def sensor_run(scenario_dir, tmp_path_factory):
    from esoservo.runs.run import run_one
    out = tmp_path_factory.mktemp("true_error") / "run"
    run_one(scenario_dir / "case1_ofceso.toml", out, SENSOR, progress=False)
    return json.loads((out / "metrics.json").read_text()), read_csv(out / "result.csv")


def test_run_metrics_have_the_true_error_besides_the_measured_one(sensor_run):
    doc, r = sensor_run
    m, t = doc["metrics"], r.time
    true = window_metrics(t, r["reference.x1d"] - r["plant.theta_true"])
    z1 = window_metrics(t, r["controller.z1"])
    assert len(t) == 24_001
    assert m["max_abs_true_error"] == pytest.approx(true["max_abs"], rel=1e-12)
    assert m["max_abs_true_error_last_10s"] == pytest.approx(true["max_abs_last_10s"], rel=1e-12)
    assert m["rms_true_error_after_5s"] == pytest.approx(true["rms_after"], rel=1e-12)
    # the measured-position metrics are still there, unchanged (z1 = x1d - theta_meas)
    assert m["max_abs_z1"] == pytest.approx(z1["max_abs"], rel=1e-12)
    assert m["max_abs_z1_last_10s"] == pytest.approx(z1["max_abs_last_10s"], rel=1e-12)
    assert m["rms_z1_after_5s"] == pytest.approx(z1["rms_after"], rel=1e-12)
    assert np.isfinite(m["final_beta_hat"]) and m["final_beta_hat"] == r["controller.beta_hat"][-1]
    # the encoder (1.5 mrad steps) makes them differ: not one number under two names
    assert m["rms_z1_after_5s"] > 1.5 * m["rms_true_error_after_5s"]
    assert true["max_abs_last_10s"] < true["max_abs"]
    assert {k: doc["units"][k] for k in TRUE_METRICS} == dict.fromkeys(TRUE_METRICS, "rad")


def test_the_metrics_table_has_the_true_error_columns(sensor_run):
    m = sensor_run[0]["metrics"]
    text = markdown_table({"case1_ofceso": m}, {"case1_ofceso": "ofceso"})
    head, _, row = (line.strip("| ").split(" | ") for line in text.strip().splitlines())
    cells = dict(zip(head, row))
    assert cells["RMS of x1d - theta_true for t >= 5 s [rad]"] == f"{m['rms_true_error_after_5s']:.3g}"
    assert cells["RMS of z1 for t >= 5 s [rad]"] == f"{m['rms_z1_after_5s']:.3g}"
    assert len(head) == len(METRICS) + 1


def test_a_study_row_has_the_true_error(tmp_path, sensor_run):
    from conftest import SCENARIOS
    doc, r = sensor_run
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "{SCENARIOS / "case1_ofceso.toml"}"\n[set]\n'
                    + "".join(f'"{k}" = {v}\n' for k, v in SENSOR.items() if k != "plant.noise_std")
                    + '[[factor]]\nname = "noise"\nkey = "plant.noise_std"\nvalues = [1e-5]\n')
    s = st.load_study(path)
    assert set(TRUE_METRICS) <= set(s.metric_names) and s.units["rms_true_error_after_5s"] == "rad"
    records = st.run_study(s, tmp_path / "out", workers=0, progress=False, log=lambda *_: None)
    got = records[s.points[0].key]["metrics"]
    for k in TRUE_METRICS + ("rms_z1_after_5s", "final_beta_hat"):
        assert got[k] == pytest.approx(doc["metrics"][k], rel=1e-12), k   # rows vs stream
