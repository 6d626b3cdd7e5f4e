"""The shipped scenarios and studies are found by name from any folder; the FMUs they name come
from the user's ./fmus (built there on first use), never from the package; `esoservo scenarios`
lists and copies them; no default output lands in the package."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO
from esoservo.base import paths
from esoservo.runs import workspace


def esoservo(*args, cwd):
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))
    return done.returncode, done.stdout, done.stderr


def test_a_shipped_file_is_found_by_its_name_and_a_users_file_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shipped = paths.SCENARIOS / "case1_pid.toml"
    for name in ("case1_pid", "case1_pid.toml", "scenarios/case1_pid.toml"):
        assert workspace.find(Path(name), "scenario") == shipped, name
    assert workspace.find(Path("studies/sensor.toml"), "study") == paths.STUDIES / "sensor.toml"
    # a path into another folder is the user's own, even when the name is shipped
    assert workspace.find(Path("elsewhere/case1_pid.toml"), "scenario") == Path("elsewhere/case1_pid.toml")
    assert workspace.find(Path("no_such"), "scenario") == Path("no_such")
    mine = tmp_path / "scenarios" / "case1_pid.toml"
    mine.parent.mkdir()
    mine.write_text("# mine\n")
    assert workspace.find(Path("scenarios/case1_pid.toml"), "scenario") == Path("scenarios/case1_pid.toml")


def test_fmus_named_by_shipped_files_come_from_the_fmu_folder(tmp_path):
    inside = str(paths.SCENARIOS.parent / "fmus" / "native" / "Somebody.fmu")
    assert workspace.locate_fmu(inside, str(tmp_path)) == str(tmp_path / "native" / "Somebody.fmu")
    other = str(tmp_path / "vendor" / "X.fmu")
    assert workspace.locate_fmu(other, str(tmp_path / "fmus")) == other   # not ours: untouched
    assert not (tmp_path / "native").exists()   # nothing built for a name that is not ours


def test_a_missing_fmu_of_ours_is_built_on_first_use_and_said(tmp_path, capsys):
    fmus = tmp_path / "fmus"
    scenario = workspace.load(paths.SCENARIOS / "case1_ofceso.toml", fmus=fmus)
    said = capsys.readouterr().err
    for model in ("DCMotor", "ESOController", "Trajectory"):
        assert (fmus / f"{model}.fmu").is_file()
        assert f"building {fmus / (model + '.fmu')} (first use" in said
    assert {Path(s.fmu_path).parent for s in scenario.system.instances.values()} == {fmus}
    workspace.load(paths.SCENARIOS / "case1_ofceso.toml", fmus=fmus)
    assert "building" not in capsys.readouterr().err   # built once


def test_a_missing_scenario_names_the_shipped_ones_in_one_line(tmp_path):
    rc, out, err = esoservo("run", "case9_nothing", cwd=tmp_path)
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "case9_nothing" in lines[0] and "case1_ofceso" in lines[0] and "--copy" in lines[0]
    assert not (tmp_path / "out").exists() and not (tmp_path / "fmus").exists()


def test_scenarios_lists_and_copies_keeping_the_users_files(tmp_path):
    rc, out, err = esoservo("scenarios", cwd=tmp_path)
    assert rc == 0, err
    for path in workspace.shipped("scenario") + workspace.shipped("study"):
        assert path.stem in out
    assert "Case 1, PID" in out   # the descriptions
    (tmp_path / "w" / "scenarios").mkdir(parents=True)
    (tmp_path / "w" / "scenarios" / "case1_pid.toml").write_text("# edited\n")
    rc, out, err = esoservo("scenarios", "--copy", tmp_path / "w", cwd=tmp_path)
    assert rc == 0, err
    assert (tmp_path / "w" / "scenarios" / "case1_pid.toml").read_text() == "# edited\n"
    assert "kept" in out and "case1_pid.toml" in out
    copied = workspace.shipped_data()
    assert {r.parts[0] for _, r in copied} == {"scenarios"} and len(copied) > 15
    assert {p.suffix for p, _ in copied} == {".toml", ".csv"}
    for path, relative in copied:
        if path.name != "case1_pid.toml":
            assert (tmp_path / "w" / relative).read_bytes() == path.read_bytes()
    assert (tmp_path / "w" / "scenarios" / "studies" / "monte_carlo.toml").is_file()
    assert not list((tmp_path / "w").rglob("*.py"))


def test_defaults_are_the_current_folder_never_the_package(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert paths.fmu_dir() == tmp_path / "fmus"
    assert paths.out_dir("paper") == tmp_path / "out" / "paper"
    from esoservo.build.native import native_path
    from esoservo.build.python_fmi3 import fmu3_path
    assert native_path("DCMotor") == tmp_path / "fmus" / "native" / "DCMotor.fmu"
    assert fmu3_path("DCMotor") == tmp_path / "fmus" / "DCMotor_fmi3.fmu"


@pytest.mark.parametrize("module", ["servo", "plant_fmu", "controller_fmu", "trajectory_fmu",
                                    "fmi_layer"])
def test_code_an_fmu_carries_imports_esoservo_only_relatively(module, tmp_path):
    from esoservo.build.python import write_bundle
    files = {f"{module}/{p.name}": p.read_text() for p in paths.package_folder(module).glob("*.py")}
    write_bundle(tmp_path, "bundle", files, "")    # refuses an absolute import
    with pytest.raises(ValueError, match="imports esoservo absolutely"):
        write_bundle(tmp_path, "bundle2", {"x/y.py": "from esoservo.servo import model\n"}, "")
