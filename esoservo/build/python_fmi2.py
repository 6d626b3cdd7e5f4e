"""The FMI 2.0 Python builds (pythonfmu) by the names the CLI, tests and benchmarks call:
esoservo.build.python's one Python builder at fmi_version=2."""
from __future__ import annotations

from pathlib import Path

from esoservo.build.python import build_all_python, build_python_fmu


def build_fmu(model: str, dest_dir: Path | None = None, defaults: dict | None = None,
              native: bool = True) -> Path:
    """Build one of our FMUs as FMI 2.0 CS into dest_dir (default ./fmus)/<model>.fmu."""
    return build_python_fmu(model, 2, dest_dir, defaults, native)


def build_all(dest_dir: Path | None = None, native: bool = True) -> list[Path]:
    return build_all_python(2, dest_dir, native)
