"""Our FMUs are rebuilt only when what they are built from changed (esoservo/build/stamp.py):
the stamp beside each FMU, the digest's sources, and the one place `esoservo build`, `reproduce`
and the builds on first use ask."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO
from esoservo import registry
from esoservo.base import paths
from esoservo.build import stamp
from esoservo.cli import main


def _edited(monkeypatch, target: Path):
    """Every read of `target` by the digest sees an edited file (the file itself is untouched)."""
    real = Path.read_bytes
    target = target.resolve()
    monkeypatch.setattr(Path, "read_bytes",
                        lambda self: real(self) + b"\n/* edited */\n" if self == target else real(self))


def test_the_digest_covers_the_models_python_c_layer_and_builder_files():
    for name, model in registry.MODELS.items():
        files = set(stamp._files(name))
        expected = {registry.c_source(entry).resolve() for entry in model.c_sources}
        expected |= {p.resolve() for package in model.packages
                     for p in paths.package_folder(package).rglob("*.py")
                     if "__pycache__" not in p.parts}
        expected |= {p.resolve() for p in paths.FMI_LAYER_C.iterdir() if p.is_file()}
        expected |= {p.resolve() for p in (REPO / "esoservo" / "build").glob("*.py")
                     if p.name != "stamp.py"}     # it decides; it writes nothing into an FMU
        expected |= {(REPO / "esoservo" / "registry.py").resolve(),
                     (REPO / "esoservo" / "base" / "cc.py").resolve()}
        assert expected <= files, sorted(map(str, expected - files))[:5]
        assert (paths.package_folder(model.package) / "interface.py").resolve() in files


@pytest.mark.parametrize("path", [
    lambda: registry.c_source(registry.model("Trajectory").c_sources[0]),          # its C port
    lambda: paths.package_folder("trajectory_fmu") / "interface.py",               # its Python
    lambda: paths.FMI_LAYER_C / "fmi2.c",                                          # the C layer
    lambda: REPO / "esoservo" / "build" / "native.py",                             # a builder
])
def test_an_edit_of_any_source_changes_the_digest_and_nothing_else_does(monkeypatch, path):
    before = stamp.sources_digest("Trajectory", 2, "native")
    assert stamp.sources_digest("Trajectory", 2, "native") == before          # deterministic
    assert stamp.sources_digest("Trajectory", 3, "native") != before          # per FMI version
    assert stamp.sources_digest("Trajectory", 2, "python") != before          # per kind
    _edited(monkeypatch, path())
    assert stamp.sources_digest("Trajectory", 2, "native") != before


def test_built_once_then_kept_until_a_source_changes(tmp_path, monkeypatch):
    fmu = stamp.fmu_path("Trajectory", 2, "native", tmp_path)
    assert fmu == tmp_path / "native" / "Trajectory.fmu"
    assert stamp.state(fmu, "native") == "missing"
    assert stamp.build(fmu, "native") == (fmu, True)
    written = json.loads(stamp.stamp_path(fmu).read_text())
    assert written["sources"] == stamp.sources_digest("Trajectory", 2, "native")
    assert stamp.state(fmu, "native") == "current"
    mtime = fmu.stat().st_mtime_ns
    assert stamp.build(fmu, "native") == (fmu, False)
    assert fmu.stat().st_mtime_ns == mtime                                     # not touched
    assert stamp.build(fmu, "native", force=True) == (fmu, True)
    _edited(monkeypatch, registry.c_source("trajectory_fmu/trajectory.c"))
    assert stamp.state(fmu, "native") == "stale"
    assert stamp.on_use(fmu, "native", announce=None) == "stale"               # rebuilt on use
    assert stamp.state(fmu, "native") == "current"


def test_a_file_the_stamp_does_not_describe_is_left_alone_on_use_and_rebuilt_by_build(tmp_path):
    fmu = stamp.fmu_path("Trajectory", 2, "native", tmp_path)
    stamp.build(fmu, "native")
    fmu.write_bytes(fmu.read_bytes() + b"\0")    # e.g. somebody's own build under our name
    assert stamp.state(fmu, "native") == "unstamped"
    said = []
    assert stamp.on_use(fmu, "native", announce=said.append) is None and said == []
    assert stamp.build(fmu, "native") == (fmu, True)
    assert stamp.state(fmu, "native") == "current"


def test_a_missing_fmu_is_built_on_use_with_a_line():
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        fmu = Path(tmp) / "Trajectory.fmu"
        said = []
        assert stamp.on_use(fmu, "python", announce=said.append) == "missing"
        assert said == [f"building {fmu} (first use; `esoservo build` builds them all)"]
        assert stamp.state(fmu, "python") == "current"


def test_esoservo_build_builds_once_then_says_up_to_date_and_force_rebuilds(tmp_path, monkeypatch,
                                                                          capsys):
    """The command's decisions, with a stand-in for the compilers (the real builds: above and
    test_esoservo_build_for_real)."""
    out = tmp_path / "fmus"
    built = []

    platforms_of = {}

    def compile_(fmu, kind, platforms):
        built.append(fmu)
        platforms_of[fmu] = platforms
        fmu.parent.mkdir(parents=True, exist_ok=True)
        fmu.write_bytes(f"{fmu.name} {len(built)}".encode())
        return fmu
    monkeypatch.setattr(stamp, "_compile", compile_)
    assert main(["build", "--fmi", "2", "--out", str(out)]) == 0
    assert sorted(built) == sorted([out / f"{m}.fmu" for m in registry.MODELS]
                                   + [out / "native" / f"{m}.fmu" for m in registry.MODELS])
    assert capsys.readouterr().out.count("built ") == 6
    built.clear()
    assert main(["build", "--fmi", "2", "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert built == [] and len(lines) == 6 and all(line.startswith("up to date ") for line in lines)
    assert main(["build", "--fmi", "2", "--out", str(out), "--force"]) == 0
    assert len(built) == 6
    # the platforms are part of what a native FMU is built from: another set rebuilds the native
    # ones only, and a run's use checks an FMU for the platforms its stamp lists
    from esoservo.base import cc
    found = tuple(sorted(p.name for p in cc.available(cc.PLATFORMS.values())[0]))
    native = out / "native" / "DCMotor.fmu"
    assert platforms_of[native] == found and platforms_of[out / "DCMotor.fmu"] == ()
    built.clear()
    assert main(["build", "--fmi", "2", "--out", str(out), "--platforms", cc.host_platform().name]) == 0
    assert sorted(built) == sorted(out / "native" / f"{m}.fmu" for m in registry.MODELS) or found == (
        cc.host_platform().name,)
    assert platforms_of[native] == (cc.host_platform().name,)
    assert stamp.state(native, "native") == "current"
    if len(found) > 1:
        assert stamp.state(native, "native", found) == "stale"


@pytest.mark.slow   # the six real FMI 2 builds, about 20-40 s
def test_esoservo_build_for_real_then_up_to_date(tmp_path):
    out = tmp_path / "fmus"

    def build():
        done = subprocess.run([sys.executable, "-m", "esoservo.cli", "build", "--fmi", "2", "--out",
                               str(out)], cwd=REPO, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        return done.stdout
    assert build().count("built ") == 6
    for model in registry.MODELS:
        assert stamp.state(out / f"{model}.fmu", "python") == "current"
        assert stamp.state(out / "native" / f"{model}.fmu", "native") == "current"
    assert build().count("up to date ") == 6
