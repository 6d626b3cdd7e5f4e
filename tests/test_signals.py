"""Signal tables as sources (esoservo.cosim.signals), checked against fmpy's own interpolation.

* The table's values equal fmpy.simulation.Input.interpolate (fmpy's co-simulation
  call: after_event=True) at times on, between, before and after the break points,
  jumps (repeated times) included: a second implementation of the same rule.
* A probe FMU (not ours) driven by a table in our master gives what fmpy.simulate_fmu
  gives with `input=` the same CSV: "linear" for its continuous input, "previous" for
  its discrete one (fmpy picks the mode from the input's variability; we from the table).
* fmpy.ssp on a system input: the FMU sees the table one step late (documented rule).
"""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

from esoservo.cosim import System, simulate
from esoservo.cosim.errors import ConfigurationError, ScenarioError
from esoservo.cosim.scenario import load_scenario, run_scenario
from esoservo.cosim.signals import SignalTable, read_signal_csv
from probes import build_probes

H = 0.1
# break points on grid points (fmpy.simulate_fmu splits steps at input events off the grid)
CSV = "time,w\n0.0,1.0\n0.3,2.0\n0.5,2.0\n0.5,-1.0\n0.8,3.0\n1.2,3.0\n"


@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    return build_probes(tmp_path_factory.mktemp("probes"))


def fmpy_interp(times, values, t, discrete):
    from fmpy.simulation import Input
    v, _ = Input.interpolate(time=t, t=np.asarray(times, float),
                             table=np.asarray([values], float), discrete=discrete, after_event=True)
    return float(np.asarray(v).ravel()[0])


@pytest.mark.parametrize("interpolation", ["linear", "previous"])
def test_table_equals_fmpy_interpolation_everywhere(interpolation):
    times = [0.05, 0.3, 0.3, 0.3, 0.71, 1.0, 1.0, 2.5]
    values = [1.0, 2.0, 5.0, -1.0, 4.0, 4.0, 0.0, 7.5]
    table = SignalTable.from_columns("t", times, {"w": values}, interpolation)
    f = table.evaluator()
    probes_t = ([-1.0, 0.0, 0.05, 0.1, 0.3, 0.3 * (1 + 1e-12), 0.3 * (1 - 1e-12), 0.299, 0.301,
                 0.5, 0.71, 0.9999999999999, 1.0, 1.0000001, 2.0, 2.5, 3.0, 1e9]
                + list(np.linspace(-0.5, 3.0, 301)))
    discrete = interpolation == "previous"
    for t in probes_t:
        assert f(t)[0] == pytest.approx(fmpy_interp(times, values, t, discrete), abs=1e-12), t
    # the rules in words: hold outside; at a jump, the value after it
    assert f(-1.0) == [1.0] and f(10.0) == [7.5]
    assert f(0.3) == [-1.0] and f(1.0) == [0.0]
    if discrete:
        assert f(0.29) == [1.0] and f(0.9) == [4.0]
    else:
        assert f(0.175) == [pytest.approx(1.5)] and f(0.9) == [4.0]


def test_probe_driven_by_a_table_equals_fmpy_simulate_fmu(probes, tmp_path):
    from fmpy import simulate_fmu
    path = tmp_path / "w.csv"
    path.write_text(CSV)
    s = System()
    s.add_signal("lin", read_signal_csv(path, "linear"))
    s.add_signal("prev", read_signal_csv(path, "previous"))
    s.add("probe", probes["signal_probe"])
    s.connect("lin.w", "probe.u_c")
    s.connect("prev.w", "probe.u_d")
    names = ["probe.y_c", "probe.y_d", "probe.x", "lin.w", "prev.w"]
    ours = {alg: simulate(s, 1.5, H, record=names, algorithm=alg, progress=False)
            for alg in ("gauss-seidel", "jacobi")}
    rows = [tuple(float(x) for x in line.split(",")) for line in CSV.split()[1:]]
    signals = np.array([(t, w, w) for t, w in rows], dtype=[("time", float), ("u_c", float),
                                                              ("u_d", float)])
    ref = simulate_fmu(probes["signal_probe"], stop_time=1.5, output_interval=H, input=signals,
                       output=["y_c", "y_d", "x"])
    assert len(ref) == 16
    for r in ours.values():
        assert r.time == pytest.approx(ref["time"], abs=1e-12)
        # the FMU's inputs during its step from t_k hold the table at t_k, as fmpy sets them
        assert r["probe.y_c"] == pytest.approx(ref["y_c"], abs=1e-12)
        assert r["probe.y_d"] == pytest.approx(ref["y_d"], abs=1e-12)
        assert r["probe.x"] == pytest.approx(ref["x"], abs=1e-12)
    r = ours["gauss-seidel"]
    # the signal columns are the table at the row's time
    f_lin = read_signal_csv(path, "linear").evaluator()
    assert r["lin.w"].tolist() == [f_lin(t)[0] for t in r.time]
    # and the probe's recorded input, set at the step's start, lags them by one row
    assert r["probe.y_c"][1:].tolist() == r["lin.w"][:-1].tolist()
    assert r["prev.w"].tolist() == [1, 1, 1, 2, 2, -1, -1, -1, 3, 3, 3, 3, 3, 3, 3, 3]
    assert r.metadata["signals"]["lin"]["interpolation"] == "linear"
    assert r.metadata["signals"]["prev"]["columns"] == ["w"]


def test_fmpy_ssp_feeds_a_system_input_one_step_late(probes, tmp_path):
    """The documented difference: fmpy.ssp sets a system input at t_k but copies it to the
    component only after the components stepped, so the component's step from t_k uses
    the value of t_(k-1) (0.0 for the first step); its rows carry the step's start time."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.simulation import Input
    ssd = SSD_WITH_INPUT.replace("PROBE", "resources/probe.fmu")
    ssp = tmp_path / "input.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(probes["signal_probe"], "resources/probe.fmu")
    csv = tmp_path / "w.csv"
    csv.write_text(CSV)
    table = read_signal_csv(csv, "linear")
    f = table.evaluator()
    scenario = load_scenario(ssp, {"simulation.stop_time": "1.5", "simulation.step_size": "0.1"},
                             signals={"w": str(csv)})
    ours = run_scenario(scenario, progress=False)
    t = np.asarray(table.time)
    tab = np.asarray([table.columns["w"]])
    theirs = simulate_ssp(str(ssp), stop_time=1.5, step_size=H,
                          input={"w": lambda time: float(Input.interpolate(time, t, tab, after_event=True)[0][0])})
    n = len(theirs)
    assert n == 15
    grid = np.arange(16) * H
    u_ours = np.array([f(x)[0] for x in grid[:-1]])          # probe's input in step k
    u_fmpy = np.concatenate([[0.0], u_ours[:-1]])              # one step late
    x_ours = np.concatenate([[0.0], np.cumsum(u_ours) * H])
    x_fmpy = np.cumsum(u_fmpy) * H                             # row k: after the step from t_k
    assert ours["probe.x"] == pytest.approx(x_ours, abs=1e-12)
    assert theirs["probe.x"] == pytest.approx(x_fmpy, abs=1e-12)
    assert theirs["time"] == pytest.approx(grid[:-1], abs=1e-12)
    assert not np.allclose(theirs["probe.x"], ours["probe.x"][1:])


SSD_WITH_INPUT = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="with_input"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssd:System name="with_input">
    <ssd:Connectors>
      <ssd:Connector name="w" kind="input"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="probe" source="PROBE">
        <ssd:Connectors>
          <ssd:Connector name="u_c" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="x" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startConnector="w" endElement="probe" endConnector="u_c"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def test_unbound_system_input_is_one_line_naming_it(probes, tmp_path):
    ssp = tmp_path / "input.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", SSD_WITH_INPUT.replace("PROBE", "resources/probe.fmu"))
        z.write(probes["signal_probe"], "resources/probe.fmu")
    with pytest.raises(ScenarioError) as e:
        load_scenario(ssp)
    msg = str(e.value)
    assert "\n" not in msg
    assert "system input w (Real) feeding probe.u_c is bound to nothing" in msg
    assert "--signal w=FILE.csv" in msg
    other = tmp_path / "other.csv"
    other.write_text("time,v\n0,1\n")
    with pytest.raises(ScenarioError, match="bound to nothing"):
        load_scenario(ssp, {"simulation.stop_time": "1", "simulation.step_size": "0.1"},
                      signals={"other": str(other)})


SCENARIO = """
description = "a probe driven by two tables"
[simulation]
stop_time = 1.0
step_size = 0.1
record = ["probe.y_c", "probe.y_d", "setpoint.w", "steps.U"]

[signals.setpoint]
csv = "w.csv"
interpolation = "linear"
units = { w = "rad/s" }

[signals.steps]
interpolation = "previous"
time = [0.0, 0.5, 0.5]
U = [0.0, 0.0, 12.0]

[instances.probe]
fmu = "PROBE"

[[connections]]
from = "setpoint.w"
to = "probe.u_c"
[[connections]]
from = "steps.U"
to = "probe.u_d"
factor = 0.5
"""


@pytest.fixture
def scenario(probes, tmp_path):
    (tmp_path / "w.csv").write_text(CSV)
    path = tmp_path / "case.toml"
    path.write_text(SCENARIO.replace("PROBE", probes["signal_probe"]))
    return path


def test_scenario_with_csv_and_inline_signals(scenario, tmp_path):
    sc = load_scenario(scenario)
    assert list(sc.system.signals) == ["setpoint", "steps"]
    assert sc.system.signals["setpoint"].variables["w"].unit == "rad/s"
    r = run_scenario(sc, out_dir=tmp_path / "out", progress=False)
    assert r["steps.U"].tolist() == [0.0] * 5 + [12.0] * 6
    assert r["probe.y_d"].tolist() == [0.0] * 6 + [6.0] * 5      # one row later, scaled
    assert r["setpoint.w"][3] == 2.0 and r["setpoint.w"][5] == -1.0
    # --signal replaces a declared table's data
    (tmp_path / "w2.csv").write_text("time,w\n0,7\n")
    r2 = run_scenario(load_scenario(scenario, signals={"setpoint": str(tmp_path / "w2.csv")}),
                      progress=False)
    assert r2["setpoint.w"].tolist() == [7.0] * 11
    with pytest.raises(ScenarioError, match=r"--signal nope: the scenario has no \[signals.nope\]"):
        load_scenario(scenario, signals={"nope": str(tmp_path / "w2.csv")})


@pytest.mark.parametrize("csv, words", [
    ("time,w\n0,1\n1,2\n0.5,3\n", r"times are not sorted: time\[2\] = 0.5 s comes after time\[1\] = 1 s"),
    ("time,w\n0,1\n1,abc\n", r"line 3, column w: 'abc' is not a finite number"),
    ("time,w\n0,1\n1,nan\n", r"line 3, column w: 'nan' is not a finite number"),
    ("time,w\n0,1\n1\n", r"line 3: 1 cells, the header has 2"),
    ("time\n0\n", r"the header has 1 column"),
    ("time,w,w\n0,1,2\n", r"column names repeated: w"),
    ("", r"is empty"),
])
def test_bad_tables_are_one_line_each(scenario, csv, words):
    (scenario.parent / "w.csv").write_text(csv)
    with pytest.raises(ScenarioError, match=words) as e:
        load_scenario(scenario)
    assert "\n" not in str(e.value) and str(e.value).startswith(str(scenario) + ": signals.setpoint")


def test_several_scenario_mistakes_are_reported_at_once(scenario):
    text = scenario.read_text()
    text = text.replace('from = "setpoint.w"', 'from = "setpoint.ww"')      # missing column
    text = text.replace("U = [0.0, 0.0, 12.0]", "U = [0.0, 12.0]")           # length
    text = text.replace('"steps.U"]', '"steps.U", "probe.nope"]')            # record
    text = text.replace("[instances.probe]", "[instances.steps]\nfmu = \"PROBE2\"\n[instances.probe]")
    text = text.replace("step_size = 0.1", "step_size = 0.3")
    scenario.write_text(text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(scenario)
    lines = str(e.value).split("\n")
    assert all(line.startswith(str(scenario) + ": ") for line in lines), lines
    joined = "\n".join(lines)
    assert "signals.steps: column U has 2 values, time has 3" in joined
    assert "connections[0]: unknown variable 'setpoint.ww'" in joined and "outputs [w]" in joined
    assert "simulation.record: unknown variable 'probe.nope'" in joined
    assert "instances.steps" in joined            # FMU file not found (and a name clash)
    assert "simulation: " in joined and "integer multiple" in joined
    assert len(lines) == 5, lines


def test_signal_name_clash_with_an_instance(probes):
    s = System()
    s.add("probe", probes["signal_probe"])
    with pytest.raises(ConfigurationError, match="signal 'probe': an instance has that name"):
        s.add_signal("probe", SignalTable.from_columns("t", [0.0], {"w": [1.0]}))
    s.add_signal("w", SignalTable.from_columns("t", [0.0], {"w": [1.0]}))
    with pytest.raises(ConfigurationError, match="instance 'w': a signal has that name"):
        s.add("w", probes["signal_probe"])
    with pytest.raises(ConfigurationError, match="not an input"):
        s.connect("probe.y_c", "w.w")
    with pytest.raises(ConfigurationError, match="nothing to set"):
        s.set_parameter("w", "w", 1.0)


def test_a_scenario_includes_an_ssp_and_binds_its_system_input(probes, tmp_path):
    """ssp = "..." brings the SSP's instances, connections and settings; the scenario's
    signal with a column named like the system input binds it; more instances, signals,
    connections and settings may be added beside."""
    ssp = tmp_path / "input.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", SSD_WITH_INPUT.replace("PROBE", "resources/probe.fmu"))
        z.write(probes["signal_probe"], "resources/probe.fmu")
    (tmp_path / "w.csv").write_text(CSV)
    path = tmp_path / "with_ssp.toml"
    path.write_text(f"""
ssp = "input.ssp"
[simulation]
stop_time = 1.0
step_size = 0.1
record = ["probe.x", "probe.y_d", "table.w"]
[signals.table]
csv = "w.csv"
[signals.hold]
interpolation = "previous"
time = [0.0, 0.5]
level = [1.0, 2.0]
[[connections]]
from = "hold.level"
to = "probe.u_d"
""")
    sc = load_scenario(path)
    wiring = {(c.src, c.dst) for c in sc.system.connections}
    assert wiring == {("table.w", "probe.u_c"), ("hold.level", "probe.u_d")}
    r = run_scenario(sc, progress=False)
    f = read_signal_csv(tmp_path / "w.csv").evaluator()
    x = np.concatenate([[0.0], np.cumsum([f(k * H)[0] for k in range(10)]) * H])
    assert r["probe.x"] == pytest.approx(x, abs=1e-12)
    assert r["probe.y_d"].tolist() == [1.0] * 6 + [2.0] * 5
    # without a signal for w: one line naming the system input
    path.write_text(path.read_text().replace('[signals.table]\ncsv = "w.csv"\n', "")
                    .replace(', "table.w"', ""))
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert "\n" not in str(e.value)
    assert "ssp: system input w (Real) feeding probe.u_c is bound to nothing" in str(e.value)


def test_export_ssp_refuses_signal_tables(scenario, tmp_path):
    from esoservo.cli import main
    assert main(["export-ssp", str(scenario), "-o", str(tmp_path / "x.ssp")]) == 2
    assert not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize("interpolation", ["linear", "previous"])
def test_any_sorted_table_equals_fmpy_interpolation(interpolation):
    """Property: for any table with sorted (possibly repeated) times and any query time,
    the value equals fmpy's Input.interpolate (after_event=True)."""
    from hypothesis import given, settings, strategies as st
    finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
    steps = st.lists(st.sampled_from([0.0, 0.0, 0.1, 0.25, 1.0, 3.0]), min_size=0, max_size=8)

    @settings(max_examples=200, deadline=None)
    @given(t0=st.floats(min_value=-10, max_value=10), steps=steps,
           values=st.lists(finite, min_size=9, max_size=9),
           queries=st.lists(st.floats(min_value=-20, max_value=40), min_size=1, max_size=10))
    def check(t0, steps, values, queries):
        times = [t0]
        for d in steps:
            times.append(times[-1] + d)
        vals = values[:len(times)]
        f = SignalTable.from_columns("t", times, {"w": vals}, interpolation).evaluator()
        for q in queries + times:
            expect = fmpy_interp(times, vals, q, interpolation == "previous")
            assert f(q)[0] == pytest.approx(expect, rel=1e-12, abs=1e-9), (times, vals, q)
    check()
