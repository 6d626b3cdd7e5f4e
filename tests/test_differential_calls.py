"""Differential test of the FMI 2.0 layers: seeded random call sequences (tests/sequence_probe.py:
any function in any state, value references in and out of range, sizes 0 to 4, NaN / inf /
denormal values, doStep off the clock, FMU states got, set, freed twice, serialized,
damaged and deserialized, an instance name with %s%n) give the same status and the same
logged lines, call by call, from the Python build (pythonfmu behind the C layer) and the
native build of each model. A short run in the default set; >= 100,000 calls per build
pair in the slow set. The FMI 3.0 twin: test_differential_calls3.py."""
from pathlib import Path

import pytest

from conftest import MODELS
from differential import compare, unzipped_pairs

PROBE = Path(__file__).resolve().parent / "sequence_probe.py"


@pytest.fixture(scope="module")
def pairs(fmus, tmp_path_factory):
    return unzipped_pairs(fmus, MODELS, 2, tmp_path_factory.mktemp("differential"))


def _compare(pairs, model, seeds, n, only_finite=False):
    return len(compare(PROBE, pairs[model], model, 2, seeds, n, "finite" if only_finite else ""))


@pytest.mark.parametrize("model", MODELS)
def test_random_call_sequences_answer_alike(pairs, model):
    assert _compare(pairs, model, seeds=(1, 2), n=600, only_finite=False) > 1000


def test_trajectory_huge_steps_answer_alike(pairs):
    """A step of 1e300 s overflows t**3: the Python physics gives inf as the C build does
    (esoservo.servo.ieee), both builds then refuse the non-finite outputs with the same line."""
    _compare(pairs, "Trajectory", seeds=(1,), n=600)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_a_hundred_thousand_random_calls_answer_alike(pairs, model):
    assert _compare(pairs, model, seeds=range(100, 110), n=10_300, only_finite=False) >= 100_000
