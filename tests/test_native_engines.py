"""The native FMUs in native hosts with no Python library reachable: libcosim (libcosimpy)
and the `ecos` command run the SSP that `esoservo export-ssp` writes of the paper's case 1
with the native builds, and agree with our Jacobi master to 1e-12 (rad, V)."""
import os
from pathlib import Path

import numpy as np
import pytest

from cosim import load_scenario, run_scenario
from esoservo.build_native import build_all_native, use_native
from esoservo.cli import SCENARIO_DIR
from cosim.ssp_export import export_ssp
from tests.engines import ecos_column, run_ecos_cli, run_ecospy, run_libcosim

H, T = 2e-4, 0.5
NAMES = ("plant.theta_true", "controller.u")


@pytest.fixture(scope="module")
def native_ssp(tmp_path_factory):
    build_all_native(versions=(2,))
    folder = tmp_path_factory.mktemp("native_ssp")
    scenario = use_native(load_scenario(SCENARIO_DIR / "case1_ofceso.toml",
                                        {"simulation.stop_time": repr(T), "simulation.algorithm": "jacobi"}))
    ssp = export_ssp(scenario, folder / "case1_native.ssp")
    ours = run_scenario(scenario, progress=False)
    return Path(ssp), ours


def _python_free_env(monkeypatch):
    """No libpython on any library path, no Python variables: the hosts cannot load one."""
    for name in ("PYTHONHOME", "PYTHONPATH", "LD_PRELOAD"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("LD_LIBRARY_PATH", "/nonexistent")


def test_libcosim_runs_the_native_ssp_like_our_jacobi_master(native_ssp, monkeypatch):
    ssp, ours = native_ssp
    _python_free_env(monkeypatch)
    data, r = run_libcosim(ssp, H, T, list(NAMES), cwd=ssp.parent)
    assert data is not None and data["ok"], r.stderr[-2000:]
    for name in NAMES:
        values = np.array(data["series"][name]["values"])
        expected = np.asarray(ours[name])[1:len(values) + 1]
        assert len(values) >= round(T / H) - 1
        assert np.max(np.abs(values - expected)) <= 1e-12, name


def test_ecospy_runs_the_native_ssp_like_our_jacobi_master(native_ssp, monkeypatch):
    ssp, ours = native_ssp
    _python_free_env(monkeypatch)
    data, r = run_ecospy(ssp, H, T, list(NAMES), cwd=ssp.parent)
    assert data is not None, r.stderr[-2000:]
    for name in NAMES:
        values, expected = np.array(data[name]), np.asarray(ours[name])
        assert len(values) == len(expected)
        assert np.max(np.abs(values - expected)) <= 1e-12, name


def test_ecos_command_runs_the_native_ssp(native_ssp, monkeypatch, tmp_path):
    """The `ecos` command (a native process; its CSV has 6 decimals: within 5e-7)."""
    ssp, ours = native_ssp
    _python_free_env(monkeypatch)
    cols, r = run_ecos_cli(ssp, H, T, tmp_path)
    assert cols is not None, r.stderr[-2000:]
    for name in NAMES:
        values = np.array(ecos_column(cols, name))
        expected = np.asarray(ours[name])
        n = min(len(values), len(expected))
        assert n >= round(T / H)
        assert np.all(np.abs(values[:n] - expected[:n]) <= 5.0001e-7), name
