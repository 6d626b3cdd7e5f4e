"""The FMI 3.0 Python builds (pythonfmu3) by the names the CLI, tests and benchmarks call:
esoservo.build.python's one Python builder at fmi_version=3, written as <Model>_fmi3.fmu."""
from __future__ import annotations

from pathlib import Path

from esoservo.build.python import build_all_python, build_python_fmu, python_fmu_path


def fmu3_path(model: str, dest_dir: Path | None = None) -> Path:
    return python_fmu_path(model, 3, dest_dir)


def build_fmu3(model: str, dest_dir: Path | None = None, defaults: dict | None = None,
               native: bool = True) -> Path:
    """Build one of our FMUs as FMI 3.0 CS into dest_dir (default ./fmus)/<model>_fmi3.fmu."""
    return build_python_fmu(model, 3, dest_dir, defaults, native)


def build_all3(dest_dir: Path | None = None, native: bool = True) -> list[Path]:
    return build_all_python(3, dest_dir, native)
