"""Differential test of the FMI 3.0 builds: seeded random call sequences (tests/sequence_probe3.py:
any FMI 3.0 function in any state, the Model Exchange / clock / event / derivative functions we
refuse, value references in and out of range, sizes 0 to 2**64-1, NULL where FMI allows it,
NaN / inf / denormal values, doStep off the clock, strings and instance names with %, second
instances with hostile instantiation arguments, FMU states got, set, freed twice, serialized,
damaged and deserialized) give the same status and the same logged lines, call by call, from
the Python FMI 3.0 build (pythonfmu3 behind the C forwarding layer, as `esoservo build` ships
it) and the native FMI 3.0 build of each model. The twin of test_differential_calls.py (FMI 2.0).
A short run in the default set; >= 100,000 calls per build pair in the slow set.

Found by it and removed by the one C layer (fmu_support/native.py's layer_files, merge of
branch fmi): NULL value-reference / value arrays with nvr > 0 (the native build crashed), NULL
output pointers, FMU states, sizes and categories, nValues != nValueReferences, huge counts
of Boolean get/set, and numbers in lines written as shortest %g instead of Python's repr
('1e+01' for 10.0). Not fixed yet, each a strict xfail below naming the call, what each build
answers and which one is wrong; the random runs leave those inputs out (the probe's flags)."""
from collections import Counter
from pathlib import Path

import pytest

from conftest import MODELS
from differential import compare, unzipped_pairs

PROBE = Path(__file__).resolve().parent / "sequence_probe3.py"


@pytest.fixture(scope="module")
def pairs3(fmus3, tmp_path_factory):
    return unzipped_pairs(fmus3, MODELS, 3, tmp_path_factory.mktemp("differential3"))


def _compare(pairs3, model, seeds, n, flags=()):
    return compare(PROBE, pairs3[model], model, 3, seeds, n, ",".join(flags))


def _flags(model):
    return ("finite",) if model == "Trajectory" else ()   # the 1e300 s step: xfail below


@pytest.mark.parametrize("model", MODELS)
def test_random_fmi3_call_sequences_answer_alike(pairs3, model):
    calls = _compare(pairs3, model, seeds=(1, 2), n=600, flags=_flags(model))
    answered = Counter((name, status) for name, status, _ in calls)
    # the sequences reach what matters, so that agreeing is no accident of refusing everything
    assert len(calls) > 1000
    assert answered["fmi3DoStep", 0] > 50 and answered["fmi3SetFMUState", 0] > 5
    assert answered["fmi3GetFloat64", 0] > 5 and answered["fmi3DeserializeFMUState", 0] > 0
    assert answered["fmi3DoStep", 3] > 5 and answered["fmi3InstantiateCoSimulation", None] > 5


# ---- known divergences (issue 14), each a strict xfail: it fails the day the builds agree --------
START_TIME = ("startTime 1.0: the independent variable `time` reads 0.0 in the Python build from "
              "fmi3EnterInitializationMode until the first fmi3DoStep (pythonfmu3 0.3.4 drops startTime, so "
              "slave3.py cannot know it), 1.0 in the native build (right: time = startTime in Initialization "
              "Mode); seen by fmi3GetFloat64(time) and after fmi3SetFMUState of a state got there "
              "(the probe's flag 'start')")


@pytest.mark.xfail(strict=True, reason=START_TIME)
@pytest.mark.parametrize("model", MODELS)
def test_time_is_the_start_time_in_initialization_mode(pairs3, model):
    from conftest import Instance3
    seen = {}
    for build, folder in zip(("python", "native"), pairs3[model]):
        instance = Instance3(folder, unzipdir=str(folder), name="i")   # fmpy reads the unzipped folder
        vr = instance.vars["time"].valueReference
        instance.fmu.enterInitializationMode(startTime=1.0)
        during = instance.fmu.getFloat64([vr])[0]
        instance.fmu.exitInitializationMode()
        seen[build] = (during, instance.fmu.getFloat64([vr])[0])
        instance.free()
    assert seen["python"] == seen["native"] == (1.0, 1.0), seen


@pytest.mark.xfail(strict=True, reason="Trajectory: a step of 1e300 s overflows in Python (OverflowError) "
                   "but gives NaN outputs in C: both fmi3Error, different lines (as in FMI 2.0)")
def test_trajectory_huge_steps_answer_alike_fmi3(pairs3):
    _compare(pairs3, "Trajectory", seeds=(1, 2), n=1500)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_a_hundred_thousand_random_fmi3_calls_answer_alike(pairs3, model):
    assert len(_compare(pairs3, model, seeds=range(100, 110), n=10_300, flags=_flags(model))) >= 100_000
