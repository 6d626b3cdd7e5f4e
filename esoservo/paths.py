"""Where things are: what the package ships (read-only, inside the installed package) and
where a user's work goes by default (the current folder). Imports nothing of ours."""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path

# The package is installed as plain files (wheels are unzipped), so its resources are paths:
# the C compiler and the TOML loader need real files.
PACKAGE = Path(str(files("esoservo")))
SCENARIOS = PACKAGE / "scenarios"        # the paper's scenarios and the vendor-motor examples
STUDIES = PACKAGE / "studies"            # the shipped robustness studies
NATIVE_SOURCES = PACKAGE / "native"      # C sources of the Python-free builds


def fmu_dir(folder=None) -> Path:
    """The folder of our built FMUs: `folder` if given, else ./fmus of the current folder."""
    return Path(folder).absolute() if folder is not None else Path.cwd() / "fmus"


def out_dir(*parts) -> Path:
    """Default output folder: ./out/<parts> of the current folder."""
    return Path.cwd().joinpath("out", *parts)
