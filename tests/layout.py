"""Where our code lies in the checkout: esoservo/ and the top-level folders that pyproject.toml's
package-dir maps into it (plant_fmu/, controller_fmu/, trajectory_fmu/, scenarios/). The one home
of that mapping is pyproject.toml; the tests that scan our sources read it from here."""
from __future__ import annotations

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
_SETUPTOOLS = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
PACKAGES = tuple(_SETUPTOOLS["packages"])                 # every package the wheel installs
PACKAGE_DIR = {name: REPO / folder for name, folder in _SETUPTOOLS["package-dir"].items()}


def folder_of(package: str) -> Path:
    """The checkout folder of the package `package` (esoservo.x.y): a mapped root or a folder
    below one, else below esoservo/."""
    parts = package.split(".")
    for i in range(len(parts), 0, -1):
        root = ".".join(parts[:i])
        if root in PACKAGE_DIR:
            return PACKAGE_DIR[root].joinpath(*parts[i:])
    assert parts[0] == "esoservo", package
    return REPO.joinpath(*parts)


def roots() -> dict[str, Path]:
    """{package: folder} of esoservo itself and of every mapped root."""
    return {"esoservo": REPO / "esoservo", **PACKAGE_DIR}


def module_files() -> dict[str, Path]:
    """{module name: file} of every Python file of ours, named as it is imported."""
    found = {}
    for package, folder in roots().items():
        for path in folder.rglob("*.py"):
            parts = [*package.split("."), *path.relative_to(folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def source_files(suffixes) -> list[Path]:
    """Every file of ours with one of `suffixes` (".c", ".h", ...), in esoservo/ and the mapped roots."""
    return sorted({p for folder in roots().values() for p in folder.rglob("*") if p.suffix in suffixes})
