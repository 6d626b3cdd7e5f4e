"""The distribution as a user gets it: `python -m build` makes an sdist and, from it, a wheel;
both pass `twine check`; the wheel installs one top-level name, `esoservo`, and carries what the
commands need (C sources, scenarios, studies). Installed into a fresh venv and run from an
empty folder whose path has a space and a non-ASCII letter, with no checkout on sys.path:
`esoservo build`, `esoservo run` of a shipped scenario and `esoservo reproduce --stop-time 1`
work, give the checkout's metrics, and write nothing under the venv's site-packages.

Slow (about 3 minutes: a build, a venv, an install from pip's cache, the FMU builds)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tarfile
import venv
import zipfile
from pathlib import Path

import pytest

from esoservo.base import paths
from esoservo import registry
from layout import PACKAGES, folder_of

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.slow
STOP = 1.0   # s, the reproduce horizon compared with the checkout's


def _run(cmd, cwd, env=None, timeout=900):
    done = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, f"{cmd} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--outdir", out, REPO], cwd=out)
    wheel, = out.glob("esoservo-*.whl")
    sdist, = out.glob("esoservo-*.tar.gz")
    return {"wheel": wheel, "sdist": sdist}


def test_twine_check_passes_on_the_wheel_and_the_sdist(dist):
    done = _run([sys.executable, "-m", "twine", "check", "--strict", dist["wheel"], dist["sdist"]],
                cwd=dist["wheel"].parent)
    assert done.stdout.count("PASSED") == 2, done.stdout


def test_the_wheel_installs_esoservo_and_nothing_else_at_the_top_level(dist):
    with zipfile.ZipFile(dist["wheel"]) as wheel:
        names = wheel.namelist()
        metadata = wheel.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    top = {n.split("/")[0] for n in names}
    dist_info = {t for t in top if t.endswith(".dist-info")}
    assert len(dist_info) == 1 and top - dist_info == {"esoservo"}, sorted(top)
    # what the commands read at run time, beside the Python code
    shipped = {f"{package.replace('.', '/')}/{p.relative_to(folder_of(package)).as_posix()}"
               for package in PACKAGES for folder in [folder_of(package)]
               for p in folder.glob("*") if p.is_file() and p.suffix != ".pyc"}
    shipped |= {f"esoservo/{p.relative_to(paths.PACKAGE).as_posix()}"
                for p in paths.FMI_LAYER_C.rglob("*") if p.is_file()}
    shipped |= {f"esoservo/{m.package}/c/{p.name}" for m in registry.MODELS.values()
                for p in (paths.package_folder(m.package) / "c").iterdir()}
    assert shipped and shipped <= set(names), sorted(shipped - set(names))
    assert "esoservo/fmi_layer/c/python_backend.c" in names and "esoservo/fmi_layer/c/fmi2.c" in names
    # metadata a package index shows
    assert "License-Expression: MIT" in metadata and "Classifier: " in metadata
    assert "Description-Content-Type: text/markdown" in metadata
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)


def test_the_sdist_carries_the_sources_tests_need_not(dist):
    with tarfile.open(dist["sdist"]) as sdist:
        names = {n.split("/", 1)[1] for n in sdist.getnames() if "/" in n}
    for needed in ("pyproject.toml", "README.md", "LICENSE", "esoservo/fmi_layer/c/fmi3.c",
                   "scenarios/case1_ofceso.toml", "scenarios/studies/monte_carlo.toml",
                   "plant_fmu/c/dcmotor.c", "controller_fmu/interface.py"):
        assert needed in names, needed


def _site_packages(env_dir: Path) -> Path:
    purelib = sysconfig.get_path("purelib", vars={"base": str(env_dir), "platbase": str(env_dir)})
    return Path(purelib)


def _snapshot(folder: Path) -> dict[str, tuple]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*")}


def test_the_installed_wheel_works_from_an_empty_folder_with_the_checkouts_numbers(dist,
                                                                                   tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    _run([python, "-m", "pip", "install", "--quiet", dist["wheel"]], cwd=tmp_path)
    site = _site_packages(env_dir)
    before = _snapshot(site)
    assert (site / "esoservo").is_dir() and not (site / "cosim").exists() \
        and not (site / "servo").exists() and not (site / "fmus").exists()

    work = tmp_path / "wörk dir"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{env['PATH']}"
    # the installed package, not the checkout
    where = _run([python, "-c", "import esoservo; print(esoservo.__file__)"], cwd=work,
                 env=env).stdout.strip()
    assert Path(where).is_relative_to(site), where
    # every package the card's layout maps into esoservo imports from the wheel, from its folder there
    folders = _run([python, "-c", "import importlib, sys\n"
                    "for p in sys.argv[1:]: print(importlib.import_module(p).__path__[0])", *PACKAGES],
                   cwd=work, env=env).stdout.split("\n")[:len(PACKAGES)]
    assert [Path(f) for f in folders] == [site.joinpath(*p.split(".")) for p in PACKAGES], folders

    esoservo = env_dir / "bin" / "esoservo"
    _run([esoservo, "build"], cwd=work, env=env)
    for model in ("DCMotor", "ESOController", "Trajectory"):
        assert (work / "fmus" / f"{model}.fmu").is_file()
        assert (work / "fmus" / "native" / f"{model}.fmu").is_file()
    run = _run([esoservo, "run", "scenarios/case1_ofceso.toml", "--set",
                "simulation.stop_time=0.5", "--no-progress"], cwd=work, env=env)
    assert (work / "out" / "case1_ofceso" / "result.csv").is_file(), run.stdout
    _run([esoservo, "reproduce", "--stop-time", STOP, "--jobs", "1"], cwd=work, env=env)
    installed = json.loads((work / "out" / "paper" / "metrics.json").read_text())

    listed = _run([esoservo, "scenarios", "--copy", work / "mine"], cwd=work, env=env)
    assert (work / "mine" / "scenarios" / "case1_ofceso.toml").is_file(), listed.stdout
    assert (work / "mine" / "scenarios" / "studies" / "monte_carlo.toml").is_file()

    after = _snapshot(site)
    assert after == before, sorted(set(after.items()) ^ set(before.items()))[:10]

    # the same horizon from the checkout (this process's esoservo), into another folder
    checkout = _run([sys.executable, "-m", "esoservo.cli", "reproduce", "--stop-time", STOP,
                     "--jobs", "1", "--out", tmp_path / "checkout"], cwd=tmp_path,
                    env=dict(os.environ, PYTHONPATH=str(REPO)))
    expected = json.loads((tmp_path / "checkout" / "metrics.json").read_text())
    assert checkout.returncode == 0
    assert set(installed) == set(expected) == {f"case{c}_{law}" for c in (1, 2)
                                                for law in ("pid", "dofc", "ofceso")}
    for case, metrics in expected.items():
        timing = {k for k in metrics if "wall" in k}
        assert {k: v for k, v in installed[case].items() if k not in timing} == \
            {k: v for k, v in metrics.items() if k not in timing}, case
