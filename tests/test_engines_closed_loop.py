"""The paper's closed loop (Trajectory + ESOController OFCESO + DCMotor, case 1) exported
by `esoservo export-ssp` and run unchanged in libcosim (libcosimpy), Ecos (ecospy) and
the `ecos` command line, against our master in Jacobi mode: 2 s, 10,000 steps of 2e-4 s.

How the three line up (all three are Jacobi: every instance steps from the outputs at
t_k; in ours the controller sees plant.theta one sample late, and so does the plant
the controller's u):

* libcosim: its time-series observer records after each step, from step 1 (t_1) on; its
  value at step k is our recorded row k, for outputs *and* inputs (both record the
  input that the step ending at t_k used). No offset. Time is integer nanoseconds, so
  the trajectory is evaluated at exactly our t_k: agreement to round-off (~1e-16).
* Ecos (ecospy): get_real after init gives t_0, after each step() t_k; outputs equal
  ours at the same k. Ecos transfers the outputs to the connected inputs right after
  each step, so an input read at t_k is the value the *next* step uses: Ecos's input at
  row k equals our input at row k+1 (checked below on controller.theta_meas and
  plant.u). Ecos accumulates time (t_n = 1.9999999999998124 after 10,000 steps of
  2e-4), so the trajectory is evaluated off our t_k by ~1e-13 s: agreement ~1e-14 rad.
* the ecos command line writes its CSV with 6 decimals ("%f"): it is compared at that
  printed precision (half a unit of the 6th decimal), the structural checks are the
  same as for ecospy.
"""
from __future__ import annotations

import numpy as np
import pytest

from esoservo.cosim.scenario import run_scenario
from engines import (case1_scenario, ecos_column, native_fmus, run_ecos_cli, run_ecospy,
                     run_libcosim)
from esoservo.cosim.ssp_export import export_ssp

H, T = 2e-4, 2.0
N = round(T / H)
NAMES = ["plant.theta_true", "plant.u", "controller.u", "controller.theta_meas"]
TOL = 1e-9   # rad


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    d = tmp_path_factory.mktemp("engines")
    fmus = native_fmus(d / "fmus")
    scenario = case1_scenario(fmus, d, stop_time=T, algorithm="jacobi", record=NAMES)
    ours = run_scenario(scenario, progress=False)
    assert ours.completed and len(ours) == N + 1
    ssp = export_ssp(scenario, d / "case1.ssp")
    ssv = export_ssp(scenario, d / "case1_ssv.ssp", parameter_files=True)
    return {"dir": d, "ours": ours, "ssp": ssp, "ssv": ssv, "scenario": scenario}


def _moves(ours):
    """The comparison means something: the motor turns (x1d(2 s) = 0.057 rad: the paper's
    reference starts slowly) and the controller acts."""
    theta = ours["plant.theta_true"]
    assert np.max(np.abs(theta)) > 0.03 and np.max(np.abs(ours["controller.u"])) > 0.1


@pytest.mark.parametrize("which", ["ssp", "ssv"])
def test_libcosim_equals_our_jacobi(case, which):
    data, r = run_libcosim(case[which], H, T, NAMES, cwd=case["dir"])
    assert r.returncode == 0 and data and data["ok"], r.stdout[-2000:] + r.stderr[-2000:]
    assert data["current_time_ns"] == round(T * 1e9)
    ours = case["ours"]
    _moves(ours)
    for name in NAMES:
        s = data["series"][name]
        assert s["steps"][0] == 1 and s["steps"][-1] == N and len(s["values"]) == N
        diff = np.abs(np.array(s["values"]) - ours[name][1:])
        assert diff.max() < TOL, f"{name}: max |libcosim - ours| = {diff.max():.3g}"
    print(f"\nlibcosim vs ours: max |d theta_true| = "
          f"{np.max(np.abs(np.array(data['series']['plant.theta_true']['values']) - ours['plant.theta_true'][1:])):.3g} rad")


def test_ecospy_equals_our_jacobi(case):
    data, r = run_ecospy(case["ssp"], H, T, NAMES, cwd=case["dir"])
    assert r.returncode == 0 and data, r.stdout[-2000:] + r.stderr[-2000:]
    ours = case["ours"]
    _moves(ours)
    assert len(data["time"]) == N + 1
    assert data["time"][-1] == pytest.approx(T, abs=1e-9)      # accumulated, not exact
    for name in ("plant.theta_true", "controller.u"):           # outputs: same row
        diff = np.abs(np.array(data[name]) - ours[name])
        assert diff.max() < TOL, f"{name}: max |ecos - ours| = {diff.max():.3g}"
    for name in ("controller.theta_meas", "plant.u"):           # inputs: Ecos's row k = our row k+1
        diff = np.abs(np.array(data[name][:-1]) - ours[name][1:])
        assert diff.max() < TOL, f"{name}: max |ecos[k] - ours[k+1]| = {diff.max():.3g}"
        # and the offset is real: unshifted they differ
        assert np.max(np.abs(np.array(data[name]) - ours[name])) > 1e3 * TOL
    print(f"\necospy vs ours: max |d theta_true| = "
          f"{np.max(np.abs(np.array(data['plant.theta_true']) - ours['plant.theta_true'])):.3g} rad")


def test_ecos_cli_equals_our_jacobi_at_csv_precision(case):
    cols, r = run_ecos_cli(case["ssp"], H, T, case["dir"], extra=["--noParallel"])
    assert r.returncode == 0 and cols, r.stdout[-2000:] + r.stderr[-2000:]
    ours = case["ours"]
    assert len(cols["time"]) == N + 1 and cols["time"][-1] == pytest.approx(T, abs=1e-9)
    half_digit = 0.5e-6 + 1e-12
    theta = np.array(ecos_column(cols, "plant.theta_true"))
    assert np.max(np.abs(theta - ours["plant.theta_true"])) <= half_digit
    meas = np.array(ecos_column(cols, "controller.theta_meas"))
    assert np.max(np.abs(meas[:-1] - ours["controller.theta_meas"][1:])) <= half_digit
    # the parameter set was applied: the OFCESO law and the 1 N.m disturbance
    assert ecos_column(cols, "controller.law")[0] == 2
    assert ecos_column(cols, "plant.f_const")[0] == 1.0


def test_our_master_runs_the_export_unchanged(case):
    """`esoservo run X.ssp`: the same run as the TOML scenario, bit for bit."""
    from esoservo.cosim.scenario import load_scenario
    for which in ("ssp", "ssv"):
        back = load_scenario(case[which])
        assert back.settings["algorithm"] == "jacobi" and back.settings["stop_time"] == T
        r = run_scenario(back, progress=False)
        for name in NAMES:
            assert np.array_equal(r[name], case["ours"][name]), name
