"""The spec verdict (esoservo.runs.spec) against hand-computed values: the window t >= T
includes its edge sample, saturation is a miss, an empty window is named, bad tables one line."""
import math

import numpy as np
import pytest

from esoservo.runs.spec import Spec, SpecError


def test_window_includes_its_edge_sample_and_excludes_the_one_before():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    e = np.array([9.0, 5.0, 3.0, -1.0, 0.5])       # |e| at t = 2 is the max of the window
    v = Spec(settling_time=2.0, max_error=3.0).verdict(t, e)
    assert v.bounds[0].value == 3.0 and v.met
    v = Spec(settling_time=2.0, max_error=2.999).verdict(t, e)
    assert not v.met and v.bounds[0].margin == pytest.approx(-0.001)
    # just after the edge sample: the window starts at t = 3
    assert Spec(settling_time=2.0 + 1e-12, max_error=1.0).verdict(t, e).bounds[0].value == 1.0


def test_chatter_is_the_mean_step_of_u_inside_the_window():
    t = np.arange(6.0)
    u = np.array([100.0, -100.0, 1.0, 2.0, 0.0, 1.0])  # window t >= 2: steps 1, 2, 1
    v = Spec(settling_time=2.0, max_error=1.0, max_chatter=4 / 3).verdict(t, np.zeros(6), u)
    chatter = v.bounds[1]
    assert chatter.key == "max_chatter" and chatter.value == pytest.approx(4 / 3) and chatter.met
    assert not Spec(settling_time=2.0, max_error=1.0, max_chatter=1.3).verdict(t, np.zeros(6), u).met


def test_touching_the_voltage_limit_is_a_miss_and_the_whole_run_counts():
    t = np.arange(4.0)
    u = np.array([12.0, 0.0, 0.0, 0.0])            # before the settling time, still counted
    v = Spec(settling_time=1.0, max_error=1.0, max_voltage=12.0).verdict(t, np.zeros(4), u)
    assert v.bounds[-1].value == 12.0 and not v.met
    assert Spec(settling_time=1.0, max_error=1.0, max_voltage=12.001).verdict(t, np.zeros(4), u).met


def test_a_window_longer_than_the_run_is_named_and_not_met():
    t = np.linspace(0, 1, 11)
    v = Spec(settling_time=1.5, max_error=1.0).verdict(t, np.zeros(11))
    assert not v.met and "ends at 1 s" in v.empty_window and "not measured" in v.lines()[1]


def test_non_finite_error_is_a_miss():
    t = np.arange(4.0)
    v = Spec(settling_time=0.0, max_error=1.0).verdict(t, [0, 0, math.nan, 0])
    assert not v.met and v.bounds[0].value == math.inf


@pytest.mark.parametrize("table, fault", [
    ({"max_error": 1.0}, "spec.settling_time: missing"),
    ({"settling_time": 1.0, "max_error": 0.0}, "spec.max_error = 0.0"),
    ({"settling_time": math.inf, "max_error": 1.0}, "spec.settling_time = inf"),
    ({"settling_time": 1.0, "max_error": 1.0, "max_eror": 1.0}, "spec.max_eror: unknown key"),
    ({"settling_time": True, "max_error": 1.0}, "spec.settling_time = True"),
])
def test_bad_tables_give_one_line_naming_the_key(table, fault):
    with pytest.raises(SpecError) as e:
        Spec.from_table(table)
    assert str(e.value).startswith(fault) and "\n" not in str(e.value)


def test_table_round_trip():
    s = Spec(settling_time=2.0, max_error=2e-3, max_chatter=0.1)
    assert Spec.from_table(s.to_table()) == s
    import tomllib
    assert Spec.from_table(tomllib.loads("\n".join(s.toml_lines()))["spec"]) == s


@pytest.mark.parametrize("cuts", [[], [2], [3], [1, 2, 3, 4]])
def test_the_streamed_verdict_is_the_one_of_the_arrays(cuts):
    from esoservo.runs.spec import INPUT, TRUE_ERROR, SpecSink
    t = np.arange(6.0)
    e = np.array([9.0, 5.0, 3.0, -1.0, 0.5, 0.25])
    u = np.array([100.0, -100.0, 1.0, 2.0, 0.0, 1.0])
    spec = Spec(settling_time=2.0, max_error=3.0, max_chatter=4 / 3, max_voltage=101.0)
    sink = SpecSink(spec)
    columns = ["time", *sink.samples]
    assert sink.samples == [*TRUE_ERROR, INPUT]
    sink.open(columns, ["f"] * len(columns))
    data = np.column_stack([t, e, np.zeros(6), u])      # x1d = e, theta_true = 0
    start = 0
    for end in [*cuts, 6]:
        sink.write(data[start:end])
        start = end
    streamed, arrays = sink.verdict(), spec.verdict(t, e, u)
    assert streamed.met and arrays.met
    assert [(b.key, b.value) for b in streamed.bounds] == [(b.key, b.value) for b in arrays.bounds]
    assert [b.value for b in arrays.bounds] == [3.0, pytest.approx(4 / 3), 100.0]


def test_a_run_without_the_true_error_has_no_streamed_verdict():
    from esoservo.runs.spec import SpecSink
    sink = SpecSink(Spec(settling_time=1.0, max_error=1.0))
    sink.open(["time", "controller.u"], ["f", "f"])
    assert sink.verdict() is None and sink.missing == ["reference.x1d", "plant.theta_true"]


def test_did_you_mean_for_a_misspelt_key():
    with pytest.raises(SpecError, match="did you mean max_voltage"):
        Spec.from_table({"settling_time": 1.0, "max_error": 1.0, "max_votage": 12.0})


def test_the_streamed_verdict_keeps_one_block_whatever_the_run_length():
    from esoservo.runs.spec import SpecSink
    sink = SpecSink(Spec(settling_time=1.0, max_error=1.0))
    columns = ["time", *sink.samples]
    sink.open(columns, ["f"] * len(columns))
    for k in range(50):   # 50 blocks of 100 samples, 1 ms apart
        t = (k * 100 + np.arange(100)) * 1e-3
        sink.write(np.column_stack([t, np.sin(t), np.zeros(100), np.cos(t)]))
    assert len(sink.metrics.z1.recent) == 1
    assert sink.verdict().bounds[0].value == pytest.approx(1.0, abs=1e-6)
