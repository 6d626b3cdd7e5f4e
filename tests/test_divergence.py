"""The divergence guard (esoservo.cosim.guard) on a loop that is not ours: a probe integrator
x' = k*u fed back with u = x, so x_n = x0*(1 + k*h)^n exactly (explicit Euler).

* [limits] "p.x" = [-100, 100]: the run stops at the first recorded row outside, with
  status "diverged", the variable, value and time named, the rows up to it kept.
* A value that overflows to inf stops the run as diverged (recorded or only connected).
* When an FMU then refuses the infinite value (Discard), the divergence is named as
  the cause, not the FMU's refusal.
"""
from __future__ import annotations

import json
import math

import pytest

from esoservo.cosim import System, simulate
from esoservo.cosim.errors import CosimError, DivergedError
from esoservo.cosim.scenario import load_scenario, run_scenario
from probes import build_probes

H = 0.1


@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    return build_probes(tmp_path_factory.mktemp("probes"))


def loop(probes, k, x0=1.0):
    s = System()
    s.add("p", probes["integrator"], parameters={"k": k, "x0": x0})
    s.connect("p.x", "p.u")
    return s


def test_leaving_the_limits_stops_the_run_as_diverged(probes):
    k = 10.0                                    # x_n = 2^n
    n_out = next(n for n in range(100) if (1 + k * H) ** n > 100.0)     # 7: x = 128
    with pytest.raises(DivergedError) as e:
        simulate(loop(probes, k), 5.0, H, record=["p.x"], limits={"p.x": (-100.0, 100.0)},
                 progress=False)
    err = e.value
    assert err.variable == "p.x" and err.value == 128.0 and err.bounds == (-100.0, 100.0)
    assert err.time == pytest.approx(n_out * H)
    assert str(err) == "diverged: p.x = 128 left its limits [-100, 100] at t = 0.7 s"
    r = err.result
    assert r["p.x"].tolist() == [2.0 ** n for n in range(n_out + 1)]    # up to the offending row
    assert r.metadata["status"] == "diverged" and r.metadata["completed"] is False
    assert r.metadata["limits"] == {"p.x": [-100.0, 100.0]}


def test_a_limited_variable_is_recorded_and_a_stable_run_completes(probes):
    r = simulate(loop(probes, -1.0), 2.0, H, limits={"p.x": (0.0, 1.0)}, progress=False)
    assert r.names == ["p.x"] and r.metadata["status"] == "completed"
    assert r["p.x"].tolist() == pytest.approx([0.9 ** n for n in range(21)])


def test_overflow_to_inf_is_diverged_recorded_or_connected(probes, monkeypatch):
    # x1 = 1 + 1e300*0.1 = 1e299, x2 = inf; the step from 0.2 then gets u = inf and the
    # probe refuses it (Discard): the report names the divergence, not the refusal
    with pytest.raises(DivergedError) as e:
        simulate(loop(probes, 1e300), 1.0, H, record=["p.x"], progress=False)
    assert e.value.variable == "p.x" and e.value.value == math.inf
    assert e.value.time == pytest.approx(0.2)
    assert str(e.value) == "diverged: p.x became inf at t = 0.2 s"
    assert isinstance(e.value.__cause__, CosimError) and "Discard" in str(e.value.__cause__)
    assert e.value.result["p.x"][-1] == math.inf and len(e.value.result) == 3
    # not recorded, only connected: found in the connected outputs when the FMU refuses
    with pytest.raises(DivergedError) as e:
        simulate(loop(probes, 1e300), 1.0, H, progress=False)
    assert e.value.variable == "p.x" and e.value.time == pytest.approx(0.2)
    # or at the check after each chunk of steps (here: every step)
    import esoservo.cosim.master as master
    monkeypatch.setattr(master, "_CHUNK", 1)
    s = System()
    s.add("p", probes["integrator"], parameters={"k": 1e300, "u": 1e10})   # x1 = inf
    s.add("q", probes["signal_probe"])       # takes inf without complaint
    s.connect("p.x", "q.u_c")
    with pytest.raises(DivergedError) as e:
        simulate(s, 1.0, H, progress=False)
    assert e.value.variable == "p.x" and e.value.time == pytest.approx(0.1)
    assert e.value.__cause__ is None


def test_scenario_limits_and_cli_exit_status(probes, tmp_path, capsys):
    from esoservo.cli import main
    path = tmp_path / "loop.toml"
    path.write_text(f"""
[simulation]
stop_time = 5.0
step_size = 0.1
record = ["p.u"]
[limits]
"p.x" = [-100.0, 100.0]
[instances.p]
fmu = "{probes['integrator']}"
[instances.p.parameters]
k = 10.0
[[connections]]
from = "p.x"
to = "p.u"
""")
    sc = load_scenario(path)
    assert sc.settings["limits"] == {"p.x": (-100.0, 100.0)}
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 1
    announced, err = capsys.readouterr().err.splitlines()   # the run's size (info), the error
    assert "rows x" in announced and "p.x = 128 left its limits [-100, 100] at t = 0.7 s" in err
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "diverged" and meta["completed"] is False
    assert (out / "result.csv").read_text().count("\n") == 9        # header + 8 rows
    bad = path.read_text().replace("[-100.0, 100.0]", "[100.0, -100.0]")
    path.write_text(bad)
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 2
    assert "loop.toml: limits: p.x needs [low, high] with low <= high" in capsys.readouterr().err
    path.write_text(bad.replace('"p.x" = [100.0, -100.0]', '"p.y" = [0, 1]\n"p.x" = "wide"'))
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 2, err
    assert "loop.toml: limits: unknown variable 'p.y'" in err[0]
    assert "loop.toml: limits: p.x needs [low, high] with low <= high, got 'wide'" in err[1]


def test_times_in_messages_are_written_as_a_user_writes_them(tmp_path):
    """3 * 0.1 is 0.30000000000000004 in binary; messages say 0.3."""
    from test_cosim_master import build_all
    fmus = build_all(tmp_path)
    s = System()
    s.add("ramp", fmus["ramp"], parameters={"fail_at": 0.25})
    with pytest.raises(CosimError) as e:
        simulate(s, 1.0, H, record=["ramp.y"], progress=False)
    assert e.value.time == 3 * H and 3 * H != 0.3
    assert "fmi2DoStep returned Discard at t = 0.3 s" in str(e.value)
    from esoservo.cosim import TickGrid
    from esoservo.cosim.errors import ConfigurationError
    with pytest.raises(ConfigurationError, match=r"stop_time - start_time = 0.2 s is not an integer "
                       r"multiple of step_size = 0.3 s \(0.666667 steps\)"):
        TickGrid(0.1, 0.30000000000000004, 0.3)


def test_streamed_rows_end_at_the_offending_row(probes, tmp_path, monkeypatch):
    """Streaming (keep=False, as the command line runs): the guard checks each block before
    the CSV gets it, so the file ends at the offending row even when it lies in a block
    that is written before the next chunk check."""
    import esoservo.cosim.master as master
    from esoservo.cosim import read_csv, recorder
    monkeypatch.setattr(master, "_CHUNK", 100_000)     # no chunk check before the block flush
    k, h = 1.5, 1e-3
    n_out = next(n for n in range(10_000) if (1 + k * h) ** n > 100.0)
    assert 0 < n_out < recorder.Recorder.BLOCK_ROWS < 2 * n_out
    path = tmp_path / "loop.toml"
    path.write_text(f"""
[simulation]
stop_time = 10.0
step_size = {h}
[limits]
"p.x" = [-100.0, 100.0]
[instances.p]
fmu = "{probes['integrator']}"
[instances.p.parameters]
k = {k}
[[connections]]
from = "p.x"
to = "p.u"
""")
    with pytest.raises(DivergedError) as e:
        run_scenario(load_scenario(path), out_dir=tmp_path / "out", progress=False, keep=False)
    assert e.value.time == pytest.approx(n_out * h)
    r = read_csv(tmp_path / "out" / "result.csv")
    assert len(r) == n_out + 1 and r["p.x"][-1] > 100.0 >= r["p.x"][-2]
    assert json.loads((tmp_path / "out" / "run.json").read_text())["status"] == "diverged"
