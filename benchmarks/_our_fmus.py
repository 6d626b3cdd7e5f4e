"""Our FMUs for the benchmarks (a helper, not a benchmark: tests/test_benchmarks.py runs every
benchmarks/*.py but those whose name starts with "_").

current_fmus() takes them from ./fmus when they are current and builds them there otherwise
(esoservo.build.stamp, the one place that decides to build or to keep, as `esoservo build`
does): the benchmarks measure runs, not builds, and several benchmarks run in one folder (the
test runs them all in one) build them once instead of once each (2 s an FMU). A benchmark that
works in a temporary project gets them copied into its fmus/ folder, with their stamps.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from esoservo.base import paths
from esoservo.build import stamp


def current_fmus(into: Path | None = None, versions=(2,), kinds=stamp.KINDS) -> Path:
    """The folder of our FMUs of `versions` and `kinds` (the Python builds in it, the native
    ones in its native/, as `esoservo build` writes them): ./fmus, each built there unless
    current; or, given `into`, a copy of them there. Returns that folder."""
    folder = paths.fmu_dir()
    built = stamp.build_all(folder, versions=versions, kinds=kinds)
    if into is None:
        return folder
    into = Path(into)
    for fmu, _ in built:
        target = into / fmu.relative_to(folder)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(fmu, target)
        shutil.copy2(stamp.stamp_path(fmu), stamp.stamp_path(target))
    return into
