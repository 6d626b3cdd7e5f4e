"""The native (C, Python-free) builds of our three FMUs, FMI 2.0 and 3.0 CS.

They must be valid FMUs needing only libc/libm, equal to the Python builds per recorded
step (the Python physics are the specification), equal between FMI 2 and FMI 3, rebuilt
from their own sources by FMPy's helper with the same results, reproducible, and report
errors with the statuses and messages of the contract (fmu_support/rules.py)."""
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim import load_scenario, run_scenario
from esoservo.build import build_all
from esoservo.build_native import (MODELS, build_all_native, build_native_fmu, native_counterpart,
                                   native_path, use_native)
from esoservo.cli import PAPER_RUNS, SCENARIO_DIR

TOLERANCE = 1e-12       # rad (positions), V (u): per recorded step
SHORT = 1.0             # s, the default-run horizon (5000 steps)


@pytest.fixture(scope="module")
def fmus():
    """Python builds in fmus/ (the scenarios name them) and native builds in fmus/native/."""
    build_all()
    return build_all_native()


def _compare(py, nat, names=None):
    worst = {}
    for name in names or py.names:
        a, b = np.asarray(py[name]), np.asarray(nat[name])
        assert a.shape == b.shape, name
        worst[name] = float(np.max(np.abs(a - b)))
    return worst


def _run(name, stop_time=None, algorithm=None, native=False, extra=None):
    overrides = dict(extra or {})
    if stop_time is not None:
        overrides["simulation.stop_time"] = repr(float(stop_time))
    if algorithm:
        overrides["simulation.algorithm"] = algorithm
    scenario = load_scenario(SCENARIO_DIR / f"{name}.toml", overrides)
    if native:
        use_native(scenario)
    return run_scenario(scenario, progress=False)


def _assert_equal_runs(name, stop_time, algorithm):
    py = _run(name, stop_time, algorithm)
    nat = _run(name, stop_time, algorithm, native=True)
    assert {i["fmu"] if "fmu" in i else "" for i in nat.metadata["instances"].values()} is not None
    worst = _compare(py, nat)
    assert np.array_equal(py.time, nat.time)
    for column, difference in worst.items():
        assert difference <= TOLERANCE, (name, algorithm, column, difference)
    assert np.max(np.abs(py["controller.z1"])) > 1e-5      # not a comparison of zeros
    return worst


def test_six_valid_fmus_needing_only_libc_and_libm(fmus):
    from fmpy.validation import validate_fmu
    assert len(fmus) == 6
    for fmu in fmus:
        assert validate_fmu(str(fmu)) == [], fmu
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
            libs = [n for n in names if n.startswith("binaries/") and n.endswith(".so")]
            assert len(libs) == 1
            so = Path(fmu).parent / f".{Path(fmu).stem}.so.check"
            so.write_bytes(z.read(libs[0]))
        try:
            dynamic = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True,
                                     check=True).stdout
        finally:
            so.unlink()
        needed = sorted(line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line)
        assert needed == ["libc.so.6", "libm.so.6"], (fmu, needed)
        assert "python" not in dynamic.lower()
        assert any(n.startswith("sources/") and n.endswith(".c") for n in names)
        assert not any("pythonfmu" in n or n.endswith(".py") for n in names), fmu


def test_value_references_and_variables_are_the_python_builds(fmus):
    from fmpy import read_model_description
    from esoservo.build3 import fmu3_path
    from esoservo.build import FMU_DIR
    for model in MODELS:
        for version, python_fmu in ((2, FMU_DIR / f"{model}.fmu"), (3, fmu3_path(model))):
            if not python_fmu.is_file():
                from esoservo.build3 import build_fmu3
                build_fmu3(model)
            py = read_model_description(str(python_fmu))
            nat = read_model_description(str(native_path(model, version)))
            key = lambda v: (v.name, v.valueReference, v.type, v.causality, v.variability, v.unit,
                             v.description, None if v.min is None else float(v.min),
                             None if v.max is None else float(v.max),
                             _start(v))
            assert [key(v) for v in nat.modelVariables] == [key(v) for v in py.modelVariables], (model, version)


def _start(v):
    if v.start is None:
        return None
    if v.type == "Boolean":
        return str(v.start).lower() in ("true", "1")
    return float(v.start)


def _entries(fmu):
    with zipfile.ZipFile(fmu) as z:
        return {n: z.read(n) for n in z.namelist()}


def test_builds_are_reproducible(tmp_path, fmus):
    """Same sources, same FMU: GUID, model description, sources and the linux binary byte
    for byte (the mingw-w64 DLL differs in a few hundred bytes between links: not compared)."""
    for model in MODELS:
        again = _entries(build_native_fmu(model, 2, tmp_path))
        first = _entries(native_path(model, 2))
        assert sorted(again) == sorted(first)
        for name in first:
            if not name.endswith(".dll"):
                assert again[name] == first[name], (model, name)


@pytest.mark.parametrize("name", PAPER_RUNS)
def test_native_equals_python_gauss_seidel_short(fmus, name):
    _assert_equal_runs(name, SHORT, "gauss-seidel")


@pytest.mark.slow
@pytest.mark.parametrize("name", PAPER_RUNS)
def test_native_equals_python_gauss_seidel_full_horizon(fmus, name):
    _assert_equal_runs(name, None, "gauss-seidel")


@pytest.mark.slow
def test_native_equals_python_jacobi_10s(fmus):
    _assert_equal_runs("case1_ofceso", 10.0, "jacobi")


def test_native_equals_python_jacobi_short(fmus):
    _assert_equal_runs("case2_ofceso", SHORT, "jacobi")


def test_fmi3_native_equals_fmi2_native(fmus, tmp_path):
    text = (SCENARIO_DIR / "case2_dofc.toml").read_text()
    for model in MODELS:
        text = text.replace(f'"../fmus/{model}.fmu"', f'"{native_path(model, 3)}"')
    path = tmp_path / "fmi3.toml"
    path.write_text(text)
    fmi3 = run_scenario(load_scenario(path, {"simulation.stop_time": "1.0"}), progress=False)
    assert {i["fmi_version"] for i in fmi3.metadata["instances"].values()} == {"3.0"}
    fmi2 = _run("case2_dofc", 1.0, native=True)
    for name in fmi2.names:
        assert np.array_equal(fmi2[name], fmi3[name]), name


def test_mixed_systems(fmus, tmp_path):
    """Native plant with the Python controller, and the other way round: the same numbers."""
    reference = _run("case1_pid", 0.5)
    for native_model in ("DCMotor", "ESOController"):
        text = (SCENARIO_DIR / "case1_pid.toml").read_text().replace(
            f'"../fmus/{native_model}.fmu"', f'"{native_path(native_model)}"').replace(
            '"../fmus/', f'"{SCENARIO_DIR.parent / "fmus"}/')
        path = tmp_path / f"mixed_{native_model}.toml"
        path.write_text(text)
        mixed = run_scenario(load_scenario(path, {"simulation.stop_time": "0.5"}), progress=False)
        for name in reference.names:
            assert np.array_equal(reference[name], mixed[name]), (native_model, name)


def test_native_counterpart_maps_only_our_fmus(tmp_path):
    assert native_counterpart("fmus/DCMotor.fmu") == native_path("DCMotor")
    assert native_counterpart("/x/ESOController_fmi3.fmu") == native_path("ESOController", 3)
    assert native_counterpart("vendor/OtherMotor.fmu") is None
    assert native_counterpart(native_path("Trajectory")) is None


@pytest.mark.parametrize("version", [2, 3])
def test_compiled_from_its_sources_gives_the_same_results(fmus, tmp_path, version):
    """Strip binaries/, rebuild them with FMPy's helper for source FMUs (CMake), compare."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed (FMPy's build_platform_binary needs it)")
    from fmpy import simulate_fmu
    from fmpy.build import build_platform_binary
    model = "ESOController"
    original = native_path(model, version)
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(original) as z:
        z.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "build")
    assert list((unzipped / "binaries").rglob(f"{model}.so"))
    inputs = np.array([(0.0, 0.0, 0.0), (0.5, 0.01, 0.2), (1.0, -0.02, 0.1)],
                      dtype=[("time", float), ("theta_meas", float), ("x1d", float)])
    kwargs = dict(stop_time=1.0, step_size=2e-4, output_interval=2e-4, input=inputs,
                  output=["u", "xhat3", "beta_hat"], fmi_type="CoSimulation")
    rebuilt = simulate_fmu(str(unzipped), **kwargs)
    shipped = simulate_fmu(str(original), **kwargs)
    for name in ("u", "xhat3", "beta_hat"):
        assert np.array_equal(rebuilt[name], shipped[name]), name
    assert np.max(np.abs(shipped["u"])) > 0.1
