"""The one C layer is safe when different instances are used from different threads (FMI's
rule): each native model's sources compiled with -fsanitize=thread together with a host of 8
threads (tests/c/thread_host.c) that make, step, read, write and free instances and get, set,
serialize, deserialize and free FMU states at once, some left for fmi2FreeInstance to free.
Every call returns OK and ThreadSanitizer reports nothing. (Before the registries' lock,
freeing one instance read the owner of FMU states that other threads were making or freeing:
17 reports in this run.) A short run in the default set, a long one in the slow set; skipped
with the reason where the compiler has no ThreadSanitizer."""
import os
import re
import subprocess
from pathlib import Path

import pytest

from conftest import MODELS
from esoservo.base.cc import CompilerError, compile_c
from esoservo.build.native import c_files, native_sources

HOST = Path(__file__).resolve().parent / "c" / "thread_host.c"
TSAN = ("-fsanitize=thread", "-g", "-O1", "-pthread")
THREADS = 8


def _host(model, tmp_path) -> tuple[Path, str]:
    """The thread host linked with the model's native sources under ThreadSanitizer, and the token."""
    files = native_sources(model, 2)
    src = tmp_path / "src"
    src.mkdir()
    for name, text in files.items():
        (src / name).write_text(text)
    try:
        exe = compile_c([*c_files(files), HOST], tmp_path / "thread_host", shared=False, include=["."],
                        cwd=src, extra=TSAN)
    except CompilerError as exc:
        pytest.skip(f"the compiler cannot build with -fsanitize=thread: {str(exc)[-300:]}")
    token = re.search(r'#define MODEL_TOKEN "([^"]+)"', files["model_values.h"]).group(1)
    return exe, token


def _run(model, tmp_path, rounds):
    exe, token = _host(model, tmp_path)
    r = subprocess.run([str(exe), token, str(THREADS), str(rounds)], capture_output=True, text=True,
                       timeout=1200, env=dict(os.environ, TSAN_OPTIONS="halt_on_error=0 exitcode=66"))
    if "FATAL: ThreadSanitizer" in r.stderr and "WARNING: ThreadSanitizer" not in r.stderr:
        pytest.skip(f"ThreadSanitizer cannot run here: {r.stderr.strip().splitlines()[0]}")
    reports = r.stderr.count("WARNING: ThreadSanitizer")
    assert r.returncode == 0 and reports == 0, (model, r.returncode, reports, r.stderr[-3000:])
    assert f"{THREADS} threads x {rounds} rounds: every call OK" in r.stdout


@pytest.mark.parametrize("model", MODELS)
def test_instances_in_eight_threads_have_no_data_race(model, tmp_path):
    _run(model, tmp_path, rounds=40)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_instances_in_eight_threads_for_long_have_no_data_race(model, tmp_path):
    _run(model, tmp_path, rounds=3000)
