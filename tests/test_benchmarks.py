"""Benchmarks cannot rot: every benchmarks/*.py answers --help and runs its short mode
(--quick, seconds) to the end, printing its ratios ("a / b = x" or "a / b: x"). A new
benchmark is covered by being in the folder; a file whose name starts with "_" is a helper the
benchmarks import (benchmarks/_our_fmus.py), not a benchmark."""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = sorted(p for p in (Path(__file__).resolve().parent.parent / "benchmarks").glob("*.py")
                    if not p.name.startswith("_"))
RATIO = re.compile(r" / [^=:\n]*[=:]\s*[-+]?(\d|nan|inf)")


def _run(path, *args, cwd, timeout):
    env = dict(os.environ, PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    return subprocess.run([sys.executable, str(path), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=env)


def test_the_folder_is_read():
    assert len(BENCHMARKS) >= 9 and {p.name for p in BENCHMARKS} >= {"bench_cosim.py", "bench_native.py"}


@pytest.mark.parametrize("path", BENCHMARKS, ids=lambda p: p.stem)
def test_help_names_the_short_mode(path, tmp_path):
    done = _run(path, "--help", cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "--quick" in done.stdout


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """One folder for all of them: what a benchmark builds into ./fmus stays there, and the next
    one finds it current (benchmarks/_our_fmus.py) and builds nothing."""
    return tmp_path_factory.mktemp("benchmarks")


@pytest.mark.parametrize("path", BENCHMARKS, ids=lambda p: p.stem)
def test_the_short_mode_runs_and_prints_its_ratios(path, folder):
    done = _run(path, "--quick", cwd=folder, timeout=600)
    assert done.returncode == 0, (done.stdout[-2000:], done.stderr[-3000:])
    assert RATIO.search(done.stdout), done.stdout[-3000:]
