"""A model whose step raises must not crash the native hosts.

The FMU is built here on esoservo.fmi_layer.slave.TableSlave, with an interface whose
`advance` raises RuntimeError once t >= T_FAIL. TableSlave catches it, logs it
through the FMI logger (status Error) and fmi2DoStep returns fmi2Discard. The hosts
run in subprocesses: a negative return code (a signal, e.g. SIGSEGV) fails the test.

What the hosts do with the Discard: libcosim stops (simulate_until returns False at
the failing step); Ecos (ecospy and the ecos command line, 0.7.2) ignores it and goes
on to the stop time, and the instance keeps refusing to step (y stays at its value of
T_FAIL); Ecos does not show the FMU's log message.
"""
from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import pytest

from esoservo.base.cc import compiler

from engines import (REPO, ecos_column, native_tools_or_skip, probe_ssd, run_ecos_cli, run_ecospy,
                     run_libcosim)
from probes import build_table_probe

T_FAIL = 0.5   # s
H = 0.01       # s  (stop/step >= 10: ecos 0.7.2 dies of SIGFPE in its progress report below)

SCRIPT = '''"""RaisingProbe: y = 2*u + t, and advance raises from t >= T_FAIL on."""
from fmi_layer.slave import TableSlave
from fmi_layer.variables import Variable as V

T_FAIL = %r


class _Model:
    def __init__(self, v):
        self.t, self.y = 0.0, 2.0 * v.u


def check(v):
    return []


def create(v):
    return _Model(v)


def advance(model, v, t, dt):
    if t >= T_FAIL:
        raise RuntimeError("RaisingProbe: failure requested at t = %%g s" %% t)
    model.t = t + dt
    model.y = 2.0 * v.u + model.t
    return None


def outputs(model):
    return {"y": model.y}


class _Interface:
    VARIABLES = (V("u", "input", 1.0, "V", "input"),
                 V("y", "output", 0.0, "V", "2*u + t"))
    check = staticmethod(check)
    create = staticmethod(create)
    advance = staticmethod(advance)
    outputs = staticmethod(outputs)


class RaisingProbe(TableSlave):
    INTERFACE = _Interface
    description = "advance raises from t >= T_FAIL on"
''' % T_FAIL



@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    native_tools_or_skip()
    from esoservo.build import wrapper as native
    d = tmp_path_factory.mktemp("raising")
    script = d / "raising_probe.py"
    script.write_text(SCRIPT)
    fmu = build_table_probe(script, dest=d / "RaisingProbe.fmu")
    sys.modules.pop("raising_probe", None)
    native.make_native_loadable(fmu, compiler())
    ssp = d / "raising.ssp"
    with zipfile.ZipFile(ssp, "w") as z:
        z.writestr("SystemStructure.ssd", probe_ssd(
            "raising", [("probe", "RaisingProbe.fmu", {"u": ("Real", 3.0)})]))
        z.write(fmu, "resources/RaisingProbe.fmu")
    return {"dir": d, "fmu": fmu, "ssp": ssp}


def test_our_master_reports_the_failing_step(probe):
    from esoservo.cosim import CosimError, simulate
    from esoservo.cosim.ssp import load_ssp
    system, settings = load_ssp(probe["ssp"])
    with pytest.raises(CosimError) as err:
        simulate(system, 1.0, H, record=["probe.y"], progress=False)
    text = str(err.value)
    assert "fmi2DoStep" in text and "failure requested" in text, text
    partial = err.value.result
    assert partial.time[-1] == pytest.approx(T_FAIL)
    assert partial["probe.y"][-1] == pytest.approx(2 * 3.0 + T_FAIL)


def test_libcosim_stops_with_an_error_and_does_not_crash(probe):
    data, r = run_libcosim(probe["ssp"], H, 1.0, ["probe.y"], cwd=probe["dir"])
    assert r.returncode == 3, r.stdout[-2000:] + r.stderr[-2000:]   # simulate_until -> False
    assert data is not None and data["ok"] is False
    assert data["current_time_ns"] == round(T_FAIL * 1e9)
    assert data["series"]["probe.y"]["values"][-1] == pytest.approx(2 * 3.0 + T_FAIL)
    assert "failure requested" in r.stdout + r.stderr


def test_ecospy_carries_on_and_does_not_crash(probe):
    data, r = run_ecospy(probe["ssp"], H, 1.0, ["probe.y"], cwd=probe["dir"])
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert data["time"][-1] == pytest.approx(1.0)
    k = round(T_FAIL / H)
    assert data["probe.y"][k] == pytest.approx(2 * 3.0 + T_FAIL)
    assert data["probe.y"][-1] == data["probe.y"][k]      # no step went through after it
    # (Ecos does not show the FMU's log message: ecospy prints nothing of it)


def test_ecos_cli_carries_on_and_does_not_crash(probe, tmp_path):
    cols, r = run_ecos_cli(probe["ssp"], H, 1.0, tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    # it goes on past the failure; its accumulated time ends a row short of 1 s here
    assert cols["time"][-1] >= 1.0 - H - 1e-9
    y = ecos_column(cols, "probe.y")
    assert y[-1] == pytest.approx(2 * 3.0 + T_FAIL, abs=1e-6)
