"""Differential test of the FMI 3.0 builds: seeded random call sequences (tests/sequence_probe3.py:
any FMI 3.0 function in any state, the Model Exchange / clock / event / derivative functions we
refuse, value references in and out of range, sizes 0 to 2**64-1, NULL where FMI allows it,
NaN / inf / denormal values, doStep off the clock, strings and instance names with %, second
instances with hostile instantiation arguments, FMU states got, set, freed twice, serialized,
damaged and deserialized) give the same status and the same logged lines, call by call, from
the Python FMI 3.0 build (pythonfmu3 behind the C forwarding layer, as `esoservo build` ships
it) and the native FMI 3.0 build of each model. The twin of test_differential_calls.py (FMI 2.0).
A short run in the default set; >= 100,000 calls per build pair in the slow set.

The divergences it found and that are not fixed yet are each a strict xfail below, naming the
call, what each build answers and which one is wrong; the random runs above them leave those
inputs out (the probe's flags), so that they keep checking everything else."""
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
KNOWN = {
    "nullarrays": "a NULL value-reference (or value) array with nvr > 0, e.g. fmi3SetString(inst, NULL, 1, "
                  "values, 1): the native build dereferences it (SIGSEGV in native/src/fmi3.c no_variables "
                  "and fmu_core.c check_refs); the Python build's C layer answers fmi3Error with one line",
    "nullout": "NULL output pointers: fmi3DoStep's eventHandlingNeeded/terminateSimulation/earlyReturn/"
               "lastSuccessfulTime, fmi3GetFMUState(inst, NULL), fmi3SerializedFMUStateSize(inst, NULL state "
               "or NULL size), fmi3SetDebugLogging(categories NULL, nCategories > 0): the Python build answers "
               "fmi3Error with a line ('... must point to variables of the host', 'FMUState is NULL', 'NULL is "
               "not an FMU state', 'size is NULL', 'categories[] is NULL with nCategories = 2'); the native "
               "build answers fmi3OK (doStep, SetDebugLogging, SerializedFMUStateSize of NULL) or fmi3Error "
               "without a line (GetFMUState, NULL size)",
    "nvalues": "nValues != nValueReferences for our scalar variables: the Python build's C layer refuses "
               "(fmi3Error, 'nValues = 0, but the 1 value references name scalar variables (nValues must be "
               "1)'); the native build ignores nValues (fmi3OK, or its unknown-reference line)",
    "tens": "a refused fmi3EnterInitializationMode with stopTime = 10.0: the Python build's C layer writes "
            "'stopTime = 1e+01 s' (fmu_support/native_core.c core_shortest: the shortest %g, not Python's "
            "repr), the native build 'stopTime = 10.0 s' (py_repr, as rules.py formats); the same for any "
            "time of the doStep lines whose shortest %g has an exponent (10.0, 100.0, 1e5 ...)",
    "huge": "fmi3GetBoolean / fmi3SetBoolean with nvr = 2**62 and an unknown value reference first: the "
            "Python build answers fmi3Error 'unknown value reference 999; ...'; the native build's calloc of "
            "nvr ints fails first: fmi3Error without a line (native/src/fmi3.c fmi3GetBoolean; fmi3SetBoolean "
            "reads values[] up to nvr before any check)",
}
START_TIME = ("startTime 1.0: the independent variable `time` reads 0.0 in the Python build from "
              "fmi3EnterInitializationMode until the first fmi3DoStep (pythonfmu3 0.3.4 drops startTime, so "
              "slave3.py cannot know it), 1.0 in the native build (right: time = startTime in Initialization "
              "Mode); seen by fmi3GetFloat64(time) and after fmi3SetFMUState of a state got there "
              "(the probe's flag 'start')")


@pytest.mark.parametrize("flag", [pytest.param(flag, marks=pytest.mark.xfail(strict=True, reason=reason))
                                  for flag, reason in sorted(KNOWN.items())])
def test_known_fmi3_divergence(pairs3, flag):
    _compare(pairs3, "ESOController", seeds=(1, 2, 3), n=1500, flags=(flag,))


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
