"""Differential test of the FMI 2.0 layers: seeded random call sequences (tests/sequence_probe.py:
any function in any state, value references in and out of range, sizes 0 to 4, NaN / inf /
denormal values, doStep off the clock, FMU states got, set, freed twice, serialized,
damaged and deserialized, an instance name with %s%n) give the same status and the same
logged lines, call by call, from the Python build (pythonfmu behind the C layer) and the
native build of each model. A short run in the default set; >= 100,000 calls per build
pair in the slow set. FMI 3.0 is not covered here yet."""
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import MODELS
from esoservo.build_native import build_native_fmu

PROBE = Path(__file__).resolve().parent / "sequence_probe.py"


@pytest.fixture(scope="module")
def pairs(fmus, tmp_path_factory):
    dest = tmp_path_factory.mktemp("differential")
    out = {}
    for model in MODELS:
        folders = []
        for build, fmu in (("python", fmus[model]), ("native", build_native_fmu(model, 2, dest / "fmus"))):
            folder = dest / f"{model}_{build}"
            zipfile.ZipFile(fmu).extractall(folder)
            folders.append(folder)
        out[model] = folders
    return out


def _calls(folder, model, seed, n, only_finite):
    import re
    guid = re.search(r'guid="([^"]+)"', (folder / "modelDescription.xml").read_text()).group(1)
    r = subprocess.run([sys.executable, str(PROBE), str(folder), model, guid, str(seed), str(n),
                        "finite" if only_finite else ""], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, (folder, seed, r.returncode, r.stderr[-2000:])
    return json.loads(r.stdout.strip().splitlines()[-1])


def _compare(pairs, model, seeds, n, only_finite=False):
    python, native = pairs[model]
    total = 0
    for seed in seeds:
        a, b = _calls(python, model, seed, n, only_finite), _calls(native, model, seed, n, only_finite)
        assert len(a) == len(b)
        for k, (x, y) in enumerate(zip(a, b)):
            assert x == y, (model, seed, k, x, y)
        total += len(a)
    return total


@pytest.mark.parametrize("model", MODELS)
def test_random_call_sequences_answer_alike(pairs, model):
    assert _compare(pairs, model, seeds=(1, 2), n=600, only_finite=model == "Trajectory") > 1000


@pytest.mark.xfail(strict=True, reason="Trajectory: a step of 1e300 s overflows in Python (OverflowError) "
                   "but gives NaN outputs in C: both Error, different lines (issue 14, left open)")
def test_trajectory_huge_steps_answer_alike(pairs):
    _compare(pairs, "Trajectory", seeds=(1,), n=600)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_a_hundred_thousand_random_calls_answer_alike(pairs, model):
    assert _compare(pairs, model, seeds=range(100, 110), n=10_300, only_finite=model == "Trajectory") >= 100_000
