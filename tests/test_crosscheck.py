"""FMI cross-check artefacts (esoservo/verify/crosscheck.py): generated into a tmp dir, each FMU
simulated with fmpy as the cross-check does (simulate_fmu with the _in.csv and the
_ref.opt options, output_interval = StepSize as the communication step) and checked
against the reference computed from the plain physics modules."""
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv, read_ref_opt_file

from esoservo.verify import crosscheck as cc


@pytest.fixture(scope="module")
def root(fmus, tmp_path_factory):
    root = tmp_path_factory.mktemp("crosscheck")
    cc.generate(root, fmus)
    return root


@pytest.fixture(scope="module")
def results(root):
    return {m: cc.simulate_case(cc.fmu_folder(root, m), m) for m in cc.MODELS}


@pytest.mark.parametrize("model", cc.MODELS)
def test_folder_has_the_cross_check_files(root, model):
    folder = cc.fmu_folder(root, model)
    # fmus/<FMI version>/<type>/<platform>/<tool>/<tool version>/<model>/
    assert folder.relative_to(root).parts[:3] == ("fmus", "2.0", "cs")
    names = {p.name for p in folder.iterdir()}
    expected = {f"{model}.fmu", f"{model}_ref.csv", f"{model}_ref.opt", "ReadMe.md"}
    md = read_model_description(str(folder / f"{model}.fmu"), validate=True)
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    if inputs:
        expected.add(f"{model}_in.csv")
    assert expected <= names, names
    opts = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    assert set(opts) == {"StartTime", "StopTime", "StepSize", "RelTol", "OutputInterval"}
    assert opts["OutputInterval"] == opts["StepSize"]
    # the reference holds every output, on the StepSize grid, under the repository's size rules
    ref = read_csv(str(folder / f"{model}_ref.csv"))
    assert list(ref.dtype.names) == ["time"] + outputs
    n = round((opts["StopTime"] - opts["StartTime"]) / opts["StepSize"])
    np.testing.assert_allclose(ref["time"], opts["StartTime"] + np.arange(n + 1) * opts["StepSize"])
    assert ref.size <= 1001 and (folder / f"{model}_ref.csv").stat().st_size < 1e6
    if inputs:
        inp = read_csv(str(folder / f"{model}_in.csv"))
        assert list(inp.dtype.names) == ["time"] + inputs
        assert np.all(np.diff(inp["time"]) >= 0)
        # every input event (a time listed twice) lies on the communication grid
        events = inp["time"][1:][np.diff(inp["time"]) == 0]
        k = events / opts["StepSize"]
        np.testing.assert_allclose(k, np.round(k), atol=1e-9)


def test_fmpy_vendor_repo_validation_finds_no_problem(root):
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
    for model in cc.MODELS:
        assert validate_test_fmu(str(cc.fmu_folder(root, model))) == [], model


@pytest.mark.parametrize("model", cc.MODELS)
def test_fmpy_result_passes_the_cross_check_validation(root, results, model):
    pytest.importorskip("scipy.ndimage", reason="fmpy.cross_check.validate_result needs scipy")
    assert cc.validate_case(cc.fmu_folder(root, model), results[model], model) is None


@pytest.mark.parametrize("model", cc.MODELS)
def test_fmpy_result_equals_the_plain_modules(root, results, model):
    """Stricter than the cross-check's 10 % band: the two paths agree to round-off."""
    ref = read_csv(str(cc.fmu_folder(root, model) / f"{model}_ref.csv"))
    for name, dev in cc.max_deviation(results[model], ref).items():
        scale = max(1.0, float(np.max(np.abs(ref[name]))))
        assert dev <= 1e-12 * scale, (name, dev)


def test_validation_rejects_a_wrong_result(root, results):
    """The check has teeth: the plant with 30 % more torque per volt fails it."""
    pytest.importorskip("scipy.ndimage", reason="fmpy.cross_check.validate_result needs scipy")
    from esoservo.plant_fmu.motor import DCMotor, Disturbance
    from esoservo.servo.model import MotorParameters
    folder = cc.fmu_folder(root, "DCMotor")
    ref = read_csv(str(folder / "DCMotor_ref.csv"))
    inputs = cc.CASES["DCMotor"].inputs(ref["time"])
    motor = DCMotor(MotorParameters(kf=6.5), Disturbance())
    wrong = ref.copy()
    for k in range(1, len(ref)):
        t0, t1 = ref["time"][k - 1], ref["time"][k]
        motor.advance(t0, t1 - t0, cc.value_at(inputs["u"], t0), cc.value_at(inputs["tau_ext"], t0))
        wrong["theta"][k] = motor.theta_meas
    assert cc.validate_case(folder, wrong, "DCMotor") is not None
    # and a result that stops early is rejected too
    assert "ends at" in cc.validate_case(folder, results["DCMotor"][:100], "DCMotor")


def test_run_writes_the_results_tree(root, tmp_path):
    pytest.importorskip("scipy.ndimage", reason="fmpy.cross_check.validate_result needs scipy")
    import shutil
    shutil.copytree(root / "fmus", tmp_path / "fmus")
    outcome = cc.run(tmp_path, models=("Trajectory",))
    assert outcome == {"Trajectory": None}
    out = cc.result_folder(tmp_path, "Trajectory")
    assert (out / "passed").is_file() and not (out / "failed").exists()
    assert read_csv(str(out / "Trajectory_out.csv")).size == 501


def test_the_models_are_the_registrys_each_with_its_case():
    from esoservo import registry
    assert cc.MODELS == tuple(registry.MODELS)
    assert set(cc.CASES) == set(registry.MODELS)
