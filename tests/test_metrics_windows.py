"""The metrics' windows (esoservo.runs.metrics): one rule, t >= T, for `after = T` and
`last = L` (t >= t_end - L), in the array metrics, the streamed ones and the spec's verdict,
checked with a sample exactly on each window's edge and the edge moved by a hair both ways;
names derived from the windows; a window the run does not fill named as such; the tables."""
import math

import numpy as np
import pytest

from esoservo.runs.metrics import (GAIN, INPUT, ERROR, TRUE_ERROR, MetricsSink, definitions,
                                   error_names, markdown_table, metric_units, tracking_metrics,
                                   window_notes, window_start)
from esoservo.runs.spec import Spec

T = np.array([0.0, 1.0, 2.0, 3.0, 4.0])      # s
E = np.array([9.0, 5.0, 3.0, -1.0, 0.5])      # rad: |e| at t = 2 is the largest from t = 2 on
U = np.array([100.0, -100.0, 1.0, 2.0, 0.0])  # V: steps from t = 2 on: 1, 2
HAIR = 1e-12                                   # s


def test_window_start_is_the_first_sample_at_or_after_the_edge():
    assert window_start(T, 2.0) == 2
    assert window_start(T, 2.0 - HAIR) == 2 and window_start(T, 2.0 + HAIR) == 3
    assert window_start(T, -1.0) == 0 and window_start(T, 4.0 + HAIR) == 5


@pytest.mark.parametrize("after,max_after,rms_after,du_after", [
    (2.0, 3.0, math.sqrt((9 + 1 + 0.25) / 3), 1.5),          # the edge sample belongs to it
    (2.0 - HAIR, 3.0, math.sqrt((9 + 1 + 0.25) / 3), 1.5),   # a hair before: the same samples
    (2.0 + HAIR, 1.0, math.sqrt((1 + 0.25) / 2), 2.0),       # a hair after: t = 3 on
])
def test_after_window_both_sides_of_its_edge(after, max_after, rms_after, du_after):
    m = tracking_metrics(T, E, U, after=after, last=10.0)
    names = error_names("z1", after, 10.0)
    assert m[names["max_after"]] == max_after
    assert m[names["rms_after"]] == pytest.approx(rms_after, rel=1e-15)
    assert m[f"mean_abs_du_after_{after:g}s"] == du_after
    assert m["max_abs_z1"] == 9.0 and m["mean_abs_du"] == pytest.approx((200 + 101 + 1 + 2) / 4)
    # the spec's verdict reads the same window: its max error is the metric's
    v = Spec(settling_time=after, max_error=10.0, max_chatter=10.0).verdict(T, E, U)
    assert [b.value for b in v.bounds] == [max_after, du_after]


@pytest.mark.parametrize("last,expected", [
    (2.0, 3.0),              # t >= 4 - 2 = 2: the edge sample in
    (2.0 + HAIR, 3.0),
    (2.0 - HAIR, 1.0),       # t >= 2 + hair: t = 3 on
])
def test_last_window_both_sides_of_its_edge(last, expected):
    m = tracking_metrics(T, E, U, after=0.0, last=last)
    assert m[error_names("z1", 0.0, last)["max_last"]] == expected


def stream(t, columns, cuts, spec=None):
    names = ["time", *columns]
    sink = MetricsSink(spec)
    sink.open(names, ["f"] * len(names))
    data = np.column_stack([t, *columns.values()])
    start = 0
    for end in [*cuts, len(t)]:
        sink.write(data[start:end])
        start = end
    return sink


@pytest.mark.parametrize("cuts", [[], [1], [2], [3], [1, 2, 3, 4], [4]])
@pytest.mark.parametrize("after", [2.0, 2.0 + HAIR])
def test_streamed_windows_equal_the_array_ones_for_any_block_cut(cuts, after):
    spec = {"error": [ERROR], "input": INPUT, "after": after, "last": 2.0}
    sink = stream(T, {ERROR: E, INPUT: U, GAIN: np.zeros(5)}, cuts, spec)
    expected = tracking_metrics(T, E, U, np.zeros(5), after=after, last=2.0)
    got = sink.metrics()
    assert got.keys() == expected.keys()
    for key in expected:
        assert got[key] == pytest.approx(expected[key], rel=1e-15), key


def test_names_and_units_come_from_the_windows():
    spec = {"error": ["reference.x1d", "plant.theta_true"], "input": "controller.u",
            "after": 2.0, "last": 0.5}
    m = tracking_metrics(T, E, U, after=2.0, last=0.5, true_error=E)
    for key in ("max_abs_true_error_after_2s", "max_abs_true_error_last_0.5s",
                "rms_z1_after_2s", "max_abs_z1_after_2s", "mean_abs_du_after_2s"):
        assert key in m
    units = metric_units(spec, {"reference.x1d": "rad", "plant.theta_true": "rad",
                                "controller.u": "V"}.get)
    assert set(units) == set(m) - {"final_beta_hat"}
    assert units["max_abs_z1_after_2s"] == "rad" and units["mean_abs_du_after_2s"] == "V"
    assert definitions(spec)["max_abs_true_error_after_2s"][1] == "max |x1d - theta_true| for t >= 2 s"


def test_a_window_the_run_does_not_fill_is_named():
    t = np.linspace(0.0, 4.0, 401)
    sink = stream(t, {ERROR: np.sin(t), INPUT: np.cos(t), GAIN: 0 * t,
                      TRUE_ERROR[0]: np.sin(t), TRUE_ERROR[1]: 0 * t}, [100])
    notes = sink.windows()
    # last 10 s of a 4 s run: the whole run, and said so
    assert "longer than the run, 0 .. 4 s" in notes["max_abs_z1_last_10s"]
    assert "longer than the run" in notes["max_abs_true_error_last_10s"]
    assert sink.metrics()["max_abs_z1_last_10s"] == pytest.approx(1.0, abs=1e-4)
    # after 5 s in a 4 s run: no value, and said so
    for key in ("max_abs_z1_after_5s", "rms_z1_after_5s", "max_abs_true_error_after_5s",
                "mean_abs_du_after_5s"):
        assert "no value" in notes[key] and math.isnan(sink.metrics()[key])
    # a run exactly as long as the window fills it; one sample on the edge is a value
    assert window_notes(None, 0.0, 10.0, 1, False) == {
        "mean_abs_du_after_5s": "no value: one sample with t >= 5 s, no step of u (the run ends at 10 s)"}
    assert window_notes(None, 0.0, 10.0, 2, True) == {}
    assert "max_abs_z1_last_10s" in window_notes(None, 0.0, 9.99, 2, False)


def test_the_table_has_no_wall_time_escapes_bars_and_writes_no_unit_1():
    m = tracking_metrics(T, E, U, np.ones(5), true_error=E)
    text = markdown_table({"a|b": {**m, "wall_time": 12.5}}, {"a|b": "ofceso"})
    head, rule, row = text.strip().splitlines()
    assert "wall" not in head and "12.5" not in row
    assert row.startswith("| a\\|b |") and "max \\|z1\\| [rad]" in head
    cells = [c for c in head.split(" | ")]
    assert len(cells) == rule.count("|---") == len(definitions()) + 1
    from esoservo.runs.metrics import cell_text, heading
    assert heading("alpha", "1") == "alpha" and heading("alpha", "") == "alpha"
    assert heading("w0", "rad/s") == "w0 [rad/s]" and cell_text("a|b\nc") == "a\\|b c"
