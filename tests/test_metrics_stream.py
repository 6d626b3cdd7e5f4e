"""The streamed metrics (esoservo.runs.metrics.MetricsSink, what `esoservo run` writes without
keeping the rows) equal the array version (tracking_metrics) on the same data, for any
split into blocks; metrics.json is strict JSON (NaN and infinities as null)."""
import json

import numpy as np
import pytest

from esoservo.cosim.outdir import json_bytes
from esoservo.runs.metrics import ERROR, GAIN, INPUT, TRUE_ERROR, MetricsSink, tracking_metrics

COLUMNS = ["time", "plant.theta", ERROR, INPUT, GAIN, *TRUE_ERROR]


def table(rows, seed, h=2e-3):
    rng = np.random.default_rng(seed)
    data = np.zeros((rows, len(COLUMNS)))
    data[:, 0] = np.arange(rows) * h
    data[:, 1:] = rng.normal(size=(rows, len(COLUMNS) - 1))
    return data


def streamed(data, cuts):
    sink = MetricsSink()
    sink.open(COLUMNS, ["f"] * len(COLUMNS))
    start = 0
    for end in list(cuts) + [len(data)]:
        sink.write(data[start:end])
        start = end
    return sink.metrics()


@pytest.mark.parametrize("rows,seed,cuts", [
    (20_000, 1, range(4096, 20_000, 4096)),    # the recorder's block size, 40 s of 2 ms rows
    (20_000, 2, [1, 2, 3, 19_999]),            # blocks of one row at both ends
    (3_000, 3, []),                            # one block, shorter than the 10 s window
    (12_000, 4, range(7, 12_000, 997)),
])
def test_streamed_metrics_equal_the_array_metrics(rows, seed, cuts):
    data = table(rows, seed)
    expected = tracking_metrics(data[:, 0], data[:, 2], data[:, 3], data[:, 4],
                                true_error=data[:, 5] - data[:, 6])
    got = streamed(data, cuts)
    assert got.keys() == expected.keys() and "rms_true_error_after_5s" in got
    for key in expected:
        assert got[key] == pytest.approx(expected[key], rel=1e-12, abs=0), key


def test_nan_in_the_data_is_nan_in_the_metrics_and_null_in_the_file():
    data = table(5_000, 5)
    data[100, 2] = np.nan          # z1
    data[200, 3] = np.inf          # u
    got = streamed(data, [4096])
    expected = tracking_metrics(data[:, 0], data[:, 2], data[:, 3], data[:, 4])
    assert np.isnan(got["max_abs_z1"]) and np.isnan(expected["max_abs_z1"])
    assert got["u_max"] == expected["u_max"] == np.inf
    doc = json.loads(json_bytes({"metrics": got}))      # strict: json.loads takes no NaN here
    assert doc["metrics"]["max_abs_z1"] is None and doc["metrics"]["u_max"] is None
    assert doc["metrics"]["u_min"] == pytest.approx(expected["u_min"])
    assert b"NaN" not in json_bytes(got) and b"Infinity" not in json_bytes(got)


def test_runs_without_the_controller_columns_or_rows_get_a_note():
    sink = MetricsSink()
    sink.open(["time", "plant.theta"], ["f", "f"])
    sink.write(np.zeros((5, 2)))
    assert "controller.z1" in sink.metrics()["note"]
    sink = MetricsSink()
    sink.open(COLUMNS, ["f"] * len(COLUMNS))
    sink.write(table(1, 6))
    assert "two recorded points" in sink.metrics()["note"]
