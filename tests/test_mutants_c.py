"""Boundaries of the C layer (fmu_core.c, fmu_states.c, physics_backend.c) that the mutation
runs of universalmutator found unpinned (benchmarks/mutation.py c ..., ALL_C), each asserted
against the FMI rule or rules.py's line for it (the one home of every message: the Python
builds format the same templates), in the session's native builds (conftest.native_fmu):

* the FMI 2 status queries: what each provided kind answers after an OK and a Discarded
  doStep, a kind that is not provided (Discard and rules.STATUS_KIND_NOT_PROVIDED), a NULL
  value pointer (Error and rules.NULL_ARGUMENT);
* FMI 3 nValues != nValueReferences: Error with rules.N_VALUES, nothing read or written;
* NULL value references or values (n = 1): rules.REFS_OR_VALUES_NULL, the instance named first;
* the Model Exchange event functions with NULL results: Error and rules.NULL_ARGUMENT naming
  the argument.
"""
from __future__ import annotations

import math
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_size_t, c_uint, c_void_p

import pytest
from fmpy.fmi1 import FMICallException

from conftest import Instance, Instance3, native_fmu
from esoservo.fmi_layer import rules

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


@pytest.fixture(scope="module")
def natives(tmp_path_factory):
    folder = tmp_path_factory.mktemp("native_mutants")
    return {v: native_fmu("DCMotor", v, folder) for v in (2, 3)}   # built once per session


@pytest.fixture
def opened():
    instances = []
    yield instances
    for instance in reversed(instances):
        instance.free()


def _cs(natives, opened, version, name):
    instance = (Instance if version == 2 else Instance3)(natives[version], name=name)
    opened.append(instance)
    return instance


def _raw(instance, function, *args):
    return getattr(instance.fmu.dll, function)(c_void_p(instance.fmu.component), *args)


def _new_lines(instance, before):
    return [text for status, _, text in instance.messages[before:] if status in ("Error", "Discard", "Fatal")]


# ---- FMI 2 status queries (rules.STATUS_KINDS) -------------------------------------------------
def test_the_fmi2_status_queries_answer_the_last_step(natives, opened):
    inst = _cs(natives, opened, 2, "queries")
    inst.initialize()
    assert inst.step(1e-3) == OK
    status, real, boolean = c_int(-1), c_double(math.nan), c_int(-1)
    assert _raw(inst, "fmi2GetStatus", c_int(0), byref(status)) == OK and status.value == OK
    assert _raw(inst, "fmi2GetRealStatus", c_int(2), byref(real)) == OK and real.value == 1e-3
    assert _raw(inst, "fmi2GetBooleanStatus", c_int(3), byref(boolean)) == OK and boolean.value == 0
    # a Discarded step (a non-finite input): DoStepStatus Discard, Terminated true, the time kept
    inst.set(u=math.nan)
    assert inst.step(1e-3) == DISCARD
    assert _raw(inst, "fmi2GetStatus", c_int(0), byref(status)) == OK and status.value == DISCARD
    assert _raw(inst, "fmi2GetBooleanStatus", c_int(3), byref(boolean)) == OK and boolean.value == 1
    assert _raw(inst, "fmi2GetRealStatus", c_int(2), byref(real)) == OK and real.value == 1e-3
    provided = ", ".join(f"{k} ({f})" for f, k in rules.STATUS_KINDS.items())
    for function, kind, value in (("fmi2GetStatus", 1, c_int()), ("fmi2GetRealStatus", 0, c_double()),
                                  ("fmi2GetBooleanStatus", 0, c_int()), ("fmi2GetIntegerStatus", 0, c_int())):
        before = len(inst.messages)
        assert _raw(inst, function, c_int(kind), byref(value)) == DISCARD, function
        assert _new_lines(inst, before) == [rules.STATUS_KIND_NOT_PROVIDED.format(
            instance=inst.name, function=function, kind=kind, provided=provided)]
    before = len(inst.messages)
    assert _raw(inst, "fmi2GetStatus", c_int(0), None) == ERROR
    assert _new_lines(inst, before) == [rules.NULL_ARGUMENT.format(instance=inst.name, function="fmi2GetStatus",
                                                                   argument="value")]


# ---- value references and counts ------------------------------------------------------------------
def test_fmi3_n_values_must_be_the_number_of_value_references(natives, opened):
    inst = _cs(natives, opened, 3, "counts")
    inst.initialize()
    vr = inst.vars["theta"].valueReference
    refs, values = (c_uint * 1)(vr), (c_double * 2)(-7.0, -7.0)
    for given in (0, 2):
        for function in ("fmi3GetFloat64", "fmi3SetFloat64"):
            before = len(inst.messages)
            assert _raw(inst, function, refs, c_size_t(1), values, c_size_t(given)) == ERROR, (function, given)
            assert _new_lines(inst, before) == [rules.N_VALUES.format(instance=inst.name, function=function,
                                                                      n_values=given, n=1)]
            assert list(values) == [-7.0, -7.0]   # nothing read
    assert _raw(inst, "fmi3GetFloat64", refs, c_size_t(1), values, c_size_t(1)) == OK
    assert values[0] == inst.get("theta") != -7.0


@pytest.mark.parametrize("version", (2, 3))
def test_null_references_or_values_are_one_line_naming_the_instance_and_function(natives, opened, version):
    inst = _cs(natives, opened, version, f"nulls{version}")
    inst.initialize()
    real = "Real" if version == 2 else "Float64"
    vr = (c_uint * 1)(inst.vars["theta"].valueReference)
    values = (c_double * 1)()
    tail = () if version == 2 else (c_size_t(1),)
    for function in (f"fmi{version}Get{real}", f"fmi{version}Set{real}"):
        for refs, vals in ((None, values), (vr, None)):
            before = len(inst.messages)
            assert _raw(inst, function, refs, c_size_t(1), vals, *tail) == ERROR
            assert _new_lines(inst, before) == [rules.REFS_OR_VALUES_NULL.format(instance=inst.name,
                                                                                 function=function, n=1)]


# ---- Model Exchange: NULL results of the event functions -------------------------------------------
@pytest.mark.parametrize("version", (2, 3))
def test_me_event_functions_with_null_results_are_one_line(natives, opened, version):
    from test_model_exchange import ME2, ME3
    completed, update = f"fmi{version}CompletedIntegratorStep", ("fmi2NewDiscreteStates", "fmi3UpdateDiscreteStates")[
        version - 2]
    flag = c_int if version == 2 else c_bool
    cases = [(completed, "enterEventMode", (flag(1), None, byref(flag()))),
             (completed, "terminateSimulation", (flag(1), byref(flag()), None))]
    if version == 2:
        cases.append((update, "eventInfo", (None,)))
    for k, (function, argument, args) in enumerate(cases):
        inst = (ME2 if version == 2 else ME3)(natives[version], f"me_nulls{version}_{k}")
        opened.append(inst)
        inst.initialize()
        if function == completed:   # continuous-time mode, where it is allowed
            inst.update()
            inst.fmu.enterContinuousTimeMode()
        before = len(inst.messages)
        assert inst.raw(function, *args) == ERROR, argument
        assert _new_lines(inst, before) == [rules.NULL_ARGUMENT.format(instance=inst.name, function=function,
                                                                       argument=argument)]
