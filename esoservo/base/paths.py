"""Where things are: what the package ships (read-only, inside the installed package) and
where a user's work goes by default (the current folder). Imports nothing of ours.

In a checkout the shipped folders are the repository's top-level ones (plant_fmu/,
controller_fmu/, trajectory_fmu/, scenarios/), mapped into the one import name esoservo by
pyproject.toml's package-dir; in a wheel they lie inside esoservo/. Either way a subpackage's
folder is found by import (package_folder), never as a path below esoservo/.
"""
from __future__ import annotations

import importlib.util
from importlib.resources import files
from pathlib import Path


def package_folder(package: str) -> Path:
    """The folder of our subpackage esoservo.<package> (`cosim`, `plant_fmu`, `scenarios`, ...).
    The package is installed as plain files (wheels are unzipped, editable installs map
    folders), so its resources are paths: the C compiler and the TOML loader need real files."""
    spec = importlib.util.find_spec(f"esoservo.{package}")
    if spec is None or not spec.submodule_search_locations:
        raise ValueError(f"esoservo.{package} is not a package of esoservo")
    return Path(spec.submodule_search_locations[0])


PACKAGE = Path(str(files("esoservo")))   # esoservo/ itself: the master, builds, tools
SCENARIOS = package_folder("scenarios")  # the paper's scenarios and the vendor-motor examples
STUDIES = SCENARIOS / "studies"          # the shipped robustness studies
FMI_LAYER_C = PACKAGE / "fmi_layer" / "c"   # the one C FMI layer of every compiled build


def fmu_dir(folder=None) -> Path:
    """The folder of our built FMUs: `folder` if given, else ./fmus of the current folder."""
    return Path(folder).absolute() if folder is not None else Path.cwd() / "fmus"


def out_dir(*parts) -> Path:
    """Default output folder: ./out/<parts> of the current folder."""
    return Path.cwd().joinpath("out", *parts)
