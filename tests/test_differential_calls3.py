"""Differential test of the FMI 3.0 builds: seeded random call sequences (tests/sequence_probe3.py:
any FMI 3.0 function in any state, the Model Exchange / clock / event / derivative functions we
refuse, value references in and out of range, sizes 0 to 2**64-1, NULL where FMI allows it,
NaN / inf / denormal values, doStep off the clock, strings and instance names with %, second
instances with hostile instantiation arguments, FMU states got, set, freed twice, serialized,
damaged and deserialized) give the same status and the same logged lines, call by call, from
the Python FMI 3.0 build (pythonfmu3 behind the C forwarding layer, as `esoservo build` ships
it) and the native FMI 3.0 build of each model. The twin of test_differential_calls.py (FMI 2.0).
A short run in the default set; >= 100,000 calls per build pair in the slow set.

Found by it and removed by the one C layer (build/wrapper.py's layer_files, merge of
branch fmi): NULL value-reference / value arrays with nvr > 0 (the native build crashed), NULL
output pointers, FMU states, sizes and categories, nValues != nValueReferences, huge counts
of Boolean get/set, and numbers in lines written as shortest %g instead of Python's repr
('1e+01' for 10.0); then (issue 14) `time` in Initialization Mode of the Python build (0.0
instead of startTime: the layer answers it now) and the 1e300 s step (an OverflowError in the
Python physics against inf in C: esoservo.servo.ieee gives inf); then (issue 27, the slow
run) the Trajectory's outputs read in Initialization Mode at a startTime other than 0 (the
Python build's were those of t = 0: the layer hands startTime to the Python slave now)."""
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
    return ("start",)   # start times other than 0; every model takes the 1e300 s steps too


@pytest.mark.parametrize("model", MODELS)
def test_random_fmi3_call_sequences_answer_alike(pairs3, model):
    calls = _compare(pairs3, model, seeds=(1, 2), n=600, flags=_flags(model))
    answered = Counter((name, status) for name, status, _ in calls)
    # the sequences reach what matters, so that agreeing is no accident of refusing everything
    assert len(calls) > 1000
    assert answered["fmi3DoStep", 0] > 50 and answered["fmi3SetFMUState", 0] > 5
    assert answered["fmi3GetFloat64", 0] > 5 and answered["fmi3DeserializeFMUState", 0] > 0
    assert answered["fmi3DoStep", 3] > 5 and answered["fmi3InstantiateCoSimulation", None] > 5


# ---- former divergences (issue 14), kept as tests of their own ---------------------------------
@pytest.mark.parametrize("model", MODELS)
def test_time_is_the_start_time_in_initialization_mode(pairs3, model):
    """pythonfmu3 0.3.4 drops startTime; the C layer in front of it answers `time` until the
    first step, as the native build does (FMI 3.0: time = startTime in Initialization Mode)."""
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


def test_trajectory_huge_steps_answer_alike_fmi3(pairs3):
    """As in FMI 2.0; and `time` after the refused step is where it ended in both builds."""
    _compare(pairs3, "Trajectory", seeds=(1, 2), n=1500)


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_a_hundred_thousand_random_fmi3_calls_answer_alike(pairs3, model):
    assert len(_compare(pairs3, model, seeds=range(100, 110), n=10_300, flags=_flags(model))) >= 100_000
