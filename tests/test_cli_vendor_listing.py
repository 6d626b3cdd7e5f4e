"""The shipped vendor_motor_* scenarios name FMUs esoservo does not ship: `esoservo scenarios`
lists each with where they come from, and a run without them says so on its "FMU file not
found" lines. And "studies", not "studys"."""
import os
import subprocess
import sys

import pytest

from conftest import REPO
from esoservo.base import paths
from esoservo.cosim import ConfigurationError
from esoservo.runs import workspace

VENDOR = sorted(p.stem for p in paths.SCENARIOS.glob("vendor_motor_*.toml"))


def test_the_listing_names_where_the_vendor_fmus_come_from_and_only_for_them(tmp_path):
    done = subprocess.run([sys.executable, "-m", "esoservo.cli", "scenarios"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(VENDOR) == 3
    for i, line in enumerate(lines):
        name = line.split()[0] if line.startswith("  ") and line.strip() else None
        if name in VENDOR:
            after = lines[i + 1]
            assert "emachine_model.fmu" in after and "edrive_mass.fmu" in after
            assert "not shipped" in after and "docs/vendor_motor.md" in after
        elif name is not None and not line.startswith("  " + " " * 28):
            assert "not shipped" not in lines[i + 1], (line, lines[i + 1])
    assert sum("not shipped" in line for line in lines) == len(VENDOR)
    assert (REPO / "docs" / "vendor_motor.md").is_file()


def test_needs_not_shipped_reads_the_scenarios_own_fmu_paths():
    assert workspace.needs_not_shipped(paths.SCENARIOS / "case1_pid.toml") == []
    for name in VENDOR:
        notes = workspace.needs_not_shipped(paths.SCENARIOS / f"{name}.toml")
        assert len(notes) == 1 and "docs/vendor_motor.md" in notes[0]


@pytest.mark.parametrize("name", VENDOR)
def test_a_missing_vendor_fmu_says_where_it_comes_from(tmp_path, name):
    # a copy whose ../../../shared/... points into an empty folder (nothing there)
    folder = tmp_path / "a" / "b" / "c"
    folder.mkdir(parents=True)
    for p in paths.SCENARIOS.glob("vendor_motor_*"):
        (folder / p.name).write_bytes(p.read_bytes())
    with pytest.raises(ConfigurationError) as error:
        workspace.load(folder / f"{name}.toml", fmus=tmp_path / "fmus")
    lines = str(error.value).splitlines()
    missing = [line for line in lines if "FMU file not found" in line]
    vendor = [line for line in missing if "/dymola-dcmotor/" in line]
    assert {line.split("FMU file not found: ")[1].split(";")[0].rsplit("/", 1)[1]
            for line in vendor} == {"emachine_model.fmu", "edrive_mass.fmu"}
    for line in vendor:
        assert "not shipped with esoservo" in line and "docs/vendor_motor.md" in line
        assert "esoservo scenarios --copy" in line
    # our own FMUs are not the vendor's: their lines stay as they are
    assert all("not shipped" not in line for line in missing if line not in vendor)


def test_the_missing_file_line_says_studies():
    assert "the shipped studies (by name" in workspace.missing_line("nothing", "study")
    assert "the shipped scenarios (by name" in workspace.missing_line("nothing", "scenario")
