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
  the argument;
* the controller's step of N samples: the N samples of N steps of Ts, bit for bit;
* DCMotor's di_dt output: the circuit's equation at the step's end (0 without a circuit).
"""
from __future__ import annotations

import math
from ctypes import byref, cast, c_bool, c_double, c_int, c_size_t, c_ubyte, c_uint, c_void_p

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


# ---- saved FMU states (fmu_states.c): the bytes are saved_state.py's layout ------------------------
_STATE_CALLS = {2: ("getFMUstate", "setFMUstate", "serializeFMUstate", "deSerializeFMUstate", "freeFMUstate"),
                3: ("getFMUState", "setFMUState", "serializeFMUState", "deserializeFMUState", "freeFMUState")}


def _saved(inst, version):
    get, _, serialize, _, free = _STATE_CALLS[version]
    state = getattr(inst.fmu, get)()
    data = bytes(getattr(inst.fmu, serialize)(state))
    getattr(inst.fmu, free)(state)
    return data


def _states_of_every_machine_state(natives, opened, version):
    """{machine state: serialized state} of DCMotor Co-Simulation (with noise: the generator saved)
    and Model Exchange (event and continuous-time mode)."""
    from test_model_exchange import ME2, ME3
    out = {}
    inst = _cs(natives, opened, version, f"machine{version}")
    inst.set(noise_std=0.01, noise_seed=7)
    out["instantiated"] = _saved(inst, version)
    if version == 2:
        inst.fmu.setupExperiment(startTime=0.25)
        inst.fmu.enterInitializationMode()
    else:
        inst.fmu.enterInitializationMode(startTime=0.25)
    out["initialization"] = _saved(inst, version)
    inst.fmu.exitInitializationMode()
    inst.time = 0.25
    assert inst.step(1e-3) == OK
    out["step"] = _saved(inst, version)
    inst.fmu.terminate()
    out["terminated"] = _saved(inst, version)
    inst = _cs(natives, opened, version, f"machine_error{version}")
    inst.initialize()
    assert inst.step(-1.0) == ERROR
    out["error"] = _saved(inst, version)
    me = (ME2 if version == 2 else ME3)(natives[version], f"machine_me{version}")
    opened.append(me)
    me.initialize(start_time=0.5)
    out["eventMode"] = _saved(me, version)
    me.update()
    me.fmu.enterContinuousTimeMode()
    me.fmu.setTime(0.75)
    out["continuousTimeMode"] = _saved(me, version)
    return out


@pytest.mark.parametrize("version", (2, 3))
def test_serialized_states_are_the_layout_of_saved_state_and_restore_to_the_same_bytes(natives, opened, version):
    """Every header field as saved_state.encode (the Python builds' writer) makes it from the
    decoded content: the machine state, flags, start time, step end (0 when not known), size and
    checksum; and a state deserialized into a fresh instance serializes to the same bytes."""
    import importlib
    from esoservo.fmi_layer import saved_state
    interface = importlib.import_module("esoservo.plant_fmu.interface")
    from test_model_exchange import ME2, ME3
    expected_state = {"instantiated": rules.INSTANTIATED, "initialization": rules.INITIALIZATION,
                      "step": rules.STEP, "terminated": rules.TERMINATED, "error": rules.ERROR,
                      "eventMode": rules.EVENT, "continuousTimeMode": rules.CONTINUOUS}
    for name, data in _states_of_every_machine_state(natives, opened, version).items():
        content = saved_state.decode(data, interface.VARIABLES, interface.SAVED)
        assert content["state"] == expected_state[name], name
        assert content["t_end"] == {"instantiated": None, "initialization": 0.25, "step": 0.251,
                                    "terminated": 0.251, "eventMode": 0.5,
                                    "continuousTimeMode": 0.75}.get(name, content["t_end"]), (name, content)
        assert content["start_time"] == {"initialization": 0.25, "step": 0.25, "terminated": 0.25, "eventMode": 0.5,
                                         "continuousTimeMode": 0.5}.get(name, 0.0), (name, content["start_time"])
        assert (content["fields"] is None) == (name in ("instantiated", "initialization")), name
        remade = saved_state.encode(interface.MODEL_NAME, interface.VARIABLES, interface.SAVED, version,
                                    content["state"], content["start_time"], content["t_end"],
                                    content["values"], content["fields"], content["next_event"])
        assert remade == data, name
        me = name in ("eventMode", "continuousTimeMode")
        fresh = ((ME2 if version == 2 else ME3)(natives[version], f"again_{name}{version}") if me
                 else _cs(natives, opened, version, f"again_{name}{version}"))
        if me:
            opened.append(fresh)
        _, set_state, serialize, deserialize, free = _STATE_CALLS[version]
        state = getattr(fresh.fmu, deserialize)(data)
        assert bytes(getattr(fresh.fmu, serialize)(state)) == data, name
        getattr(fresh.fmu, set_state)(state)
        getattr(fresh.fmu, free)(state)
        assert _saved(fresh, version) == data, name


@pytest.mark.parametrize("version", (2, 3))
def test_a_state_of_the_other_interface_is_refused_both_ways_with_one_line(natives, opened, version):
    from esoservo.fmi_layer import saved_state
    from test_model_exchange import ME2, ME3
    get, set_state, serialize, deserialize, free = _STATE_CALLS[version]
    me = (ME2 if version == 2 else ME3)(natives[version], f"me_side{version}")
    opened.append(me)
    me.initialize()
    # the same loaded binary (one registry of FMU states): an in-memory state is its pointer
    cs = (Instance if version == 2 else Instance3)(natives[version], name=f"cs_side{version}", unzipdir=me.unzipdir)
    opened.append(cs)
    cs.initialize()
    names = {False: "Co-Simulation", True: "Model Exchange"}
    for ours, theirs, is_me in ((cs, me, False), (me, cs, True)):
        state = getattr(theirs.fmu, get)()
        data = bytes(getattr(theirs.fmu, serialize)(state))
        why = saved_state.OTHER_INTERFACE.format(theirs=names[not is_me], ours=names[is_me])
        for function, call in ((set_state, lambda: getattr(ours.fmu, set_state)(state)),
                               (deserialize, lambda: getattr(ours.fmu, deserialize)(data))):
            before = len(ours.messages)
            with pytest.raises(FMICallException) as refused:
                call()
            assert refused.value.status == ERROR, function
            fn = f"fmi{version}{function[0].upper()}{function[1:]}"
            assert _new_lines(ours, before) == [rules.STATE_REFUSED.format(instance=ours.name, function=fn,
                                                                           why=why)], function
        getattr(theirs.fmu, free)(state)


@pytest.mark.parametrize("version", (2, 3))
def test_null_fmu_state_arguments_are_one_line(natives, opened, version):
    inst = _cs(natives, opened, version, f"null_state{version}")
    inst.initialize()
    argument = "FMUstate" if version == 2 else "FMUState"
    get = f"fmi{version}Get{argument}"
    deserialize = "fmi2DeSerializeFMUstate" if version == 2 else "fmi3DeserializeFMUState"
    data = _saved(inst, version)
    buffer = (c_ubyte * len(data)).from_buffer_copy(data)
    as_bytes = cast(buffer, getattr(inst.fmu.dll, deserialize).argtypes[1])   # fmi2Byte* / fmi3Byte*
    for function, args in ((get, (None,)), (deserialize, (as_bytes, c_size_t(len(data)), None))):
        before = len(inst.messages)
        assert _raw(inst, function, *args) == ERROR, function
        assert _new_lines(inst, before) == [rules.NULL_ARGUMENT.format(instance=inst.name, function=function,
                                                                       argument=argument)]


def _default_step_problem(interface, **values):
    """The Python builds' line for a default step that needs too many internal steps
    (table_logic._model_problems: rules.DEFAULT_STEP_TOO_LONG from the interface's count)."""
    from types import SimpleNamespace
    v = SimpleNamespace(**{var.name: values.get(var.name, var.start) for var in interface.VARIABLES})
    count, parameter = interface.internal_steps(v, interface.DEFAULT_STEP)
    unit = next(var.unit for var in interface.VARIABLES if var.name == parameter)
    value = getattr(v, parameter)
    return rules.DEFAULT_STEP_TOO_LONG.format(parameter=parameter, value=repr(value), unit=unit,
                                              step_size=repr(interface.DEFAULT_STEP), count=count,
                                              limit=rules.MAX_INTERNAL_STEPS,
                                              shortest=value * count / rules.MAX_INTERNAL_STEPS)


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("bad", [{"m": -1.0, "kf": -2.0}, {"h_internal": 1e-12}, {"L": 0.01, "R": 0.0, "kt": 0.0}],
                         ids=["table", "model", "model_two"])
def test_restored_parameters_are_checked_as_exit_initialization_checks_them(natives, opened, version, bad):
    """A checksum-valid state of a stepping motor with parameters the table refuses (two below
    their minimum: the layer's check) or the model refuses (a default step of 10^9 internal
    steps: the backend's): Error, one line naming every problem, the problems
    exitInitializationMode gives for them (there: the Python builds' line), the instance
    unchanged."""
    import importlib
    from esoservo.fmi_layer import saved_state
    interface = importlib.import_module("esoservo.plant_fmu.interface")
    reference = _cs(natives, opened, version, f"reference{version}")
    with pytest.raises(FMICallException):
        reference.initialize(**bad)
    prefix = rules.CANNOT_INITIALIZE.format(instance=reference.name, problem="")
    problems = [line[len(prefix):] for line in reference.errors() if line.startswith(prefix)]
    assert len(problems) == min(len(bad), 2), reference.errors()
    if "h_internal" in bad:
        assert problems == [_default_step_problem(interface, **bad)]
    inst = _cs(natives, opened, version, f"restored{version}")
    inst.initialize()
    assert inst.step(1e-3) == OK
    content = saved_state.decode(_saved(inst, version), interface.VARIABLES, interface.SAVED)
    values = [bad.get(v.name, x) for v, x in zip(interface.VARIABLES, content["values"])]
    data = saved_state.encode(interface.MODEL_NAME, interface.VARIABLES, interface.SAVED, version, content["state"],
                              content["start_time"], content["t_end"], values, content["fields"])
    deserialize = _STATE_CALLS[version][3]
    before = len(inst.messages)
    with pytest.raises(FMICallException):
        getattr(inst.fmu, deserialize)(data)
    fn = f"fmi{version}{deserialize[0].upper()}{deserialize[1:]}"
    assert _new_lines(inst, before) == [rules.STATE_REFUSED.format(
        instance=inst.name, function=fn, why=rules.PARAMETERS_REFUSED.format(problems="; ".join(problems)))]
    assert inst.step(1e-3) == OK   # the instance unchanged


def test_the_last_fmu_state_the_registry_holds_is_accepted_and_the_next_refused(natives, opened):
    """FMU states are made until one is refused (the registry's capacity: thousands): that get
    and a deserialize are Error with rules.TOO_MANY_STATES naming the capacity, the instance
    unchanged; freeing one makes room for exactly one."""
    inst = _cs(natives, opened, 2, "many_states")
    inst.initialize()
    data = _saved(inst, 2)
    states = []
    while len(states) < 100_000:
        before = len(inst.messages)
        try:
            states.append(inst.fmu.getFMUstate())
        except FMICallException:
            break
    limit = len(states)
    assert limit >= 1000
    line = rules.TOO_MANY_STATES.format(instance=inst.name, limit=limit)
    assert _new_lines(inst, before) == [line]
    before = len(inst.messages)
    with pytest.raises(FMICallException):
        inst.fmu.deSerializeFMUstate(data)
    assert _new_lines(inst, before) == [line]
    assert inst.step(1e-3) == OK
    inst.fmu.freeFMUstate(states.pop())
    states.append(inst.fmu.deSerializeFMUstate(data))
    with pytest.raises(FMICallException):
        inst.fmu.getFMUstate()
    inst.fmu.setFMUstate(states[-1])
    for state in states:
        inst.fmu.freeFMUstate(state)
    assert inst.step(1e-3, t=0.0) == OK   # back where the state was saved


# ---- more of the layer's arguments (fmu_core.c) ---------------------------------------------------
@pytest.mark.parametrize("version", (2, 3))
def test_calls_with_no_variables_of_their_type_and_null_categories(natives, opened, version):
    """String (FMI 2) / Int64 (FMI 3): n = 0 is nothing to do (OK), one reference is unknown
    (rules.UNKNOWN_VR, "none"); setDebugLogging with n = 1 and NULL categories: Error,
    rules.CATEGORIES_NULL; a refused experiment: rules.EXPERIMENT_REFUSED with its values."""
    inst = _cs(natives, opened, version, f"none{version}")
    inst.initialize()
    vr = (c_uint * 1)(0)
    function, tail, type_name = ("fmi2GetString", (), "String") if version == 2 else \
        ("fmi3GetInt64", (c_size_t(1),), "Int64")
    values = cast((c_double * 1)(), getattr(inst.fmu.dll, function).argtypes[3])
    before = len(inst.messages)
    assert _raw(inst, function, vr, c_size_t(0), values, *((c_size_t(0),) if version == 3 else ())) == OK
    assert _new_lines(inst, before) == []
    assert _raw(inst, function, vr, c_size_t(1), values, *tail) == ERROR
    assert _new_lines(inst, before) == [rules.UNKNOWN_VR.format(instance=inst.name, function=function, vr=0,
                                                                type=type_name, known="none")]
    inst = _cs(natives, opened, version, f"categories{version}")
    function = f"fmi{version}SetDebugLogging"
    before = len(inst.messages)
    assert _raw(inst, function, c_int(1), c_size_t(1), None) == ERROR
    assert _new_lines(inst, before) == [rules.CATEGORIES_NULL.format(instance=inst.name, function=function, n=1)]
    inst = _cs(natives, opened, version, f"experiment{version}")
    before = len(inst.messages)
    with pytest.raises(FMICallException):
        if version == 2:
            inst.fmu.setupExperiment(startTime=1.5, stopTime=0.5)
        else:
            inst.fmu.enterInitializationMode(startTime=1.5, stopTime=0.5)
    function = "fmi2SetupExperiment" if version == 2 else "fmi3EnterInitializationMode"
    assert _new_lines(inst, before) == [rules.EXPERIMENT_REFUSED.format(instance=inst.name, function=function,
                                                                        start=1.5, stop=0.5)]


def test_instance_names_get_rules_lines_from_the_native_builds(natives, tmp_path):
    """test_host_names' probe (NULL, empty, blank, not UTF-8, overlong, printf formats, huge)
    on the native FMI 2 build alone (the four builds: test_host_names, with the Python ones)."""
    from test_host_names import CASES, _expected, _probe
    version, got = _probe(natives[2], tmp_path / "names")
    for case in CASES:
        made, lines = _expected(case, version)
        assert got[case]["instance"] is made, case
        assert [(line[1], line[3]) for line in got[case]["lines"]] == [(s, t) for _, s, t in lines], case


def test_a_model_without_inputs_initializes_and_steps(tmp_path):
    """Trajectory (no inputs: the layer's arrays of inputs are empty) through init and steps,
    its outputs the sine's at each communication point."""
    inst = Instance(native_fmu("Trajectory", 2, tmp_path))
    try:
        inst.initialize(shape=1, amplitude=2.0, omega=3.0)
        for k in range(3):
            assert inst.step(0.1) == OK
            t = 0.1 * (k + 1)
            assert inst.get("x1d") == pytest.approx(2.0 * math.sin(3.0 * t), rel=1e-12, abs=1e-15)
        assert inst.errors() == []
    finally:
        inst.free()


@pytest.mark.parametrize("version", (2, 3))
def test_me_inputs_are_checked_at_each_evaluation_and_time_may_go_back(natives, opened, tmp_path, version):
    """A non-finite input in continuous-time mode: the derivatives are Error with the line of
    a failed step naming the input (rules.STEP_FAILED, NOT_FINITE). The outputs at a time do not
    depend on the times set before (setTime back to an earlier time evaluates again)."""
    from test_model_exchange import ME2, ME3
    kind = ME2 if version == 2 else ME3
    me = kind(natives[version], f"me_inputs{version}")
    opened.append(me)
    me.initialize()
    me.update()
    me.fmu.enterContinuousTimeMode()
    me.fmu.setTime(0.125)
    me.derivatives()
    me.set(u=math.nan)
    before = len(me.messages)
    with pytest.raises(FMICallException):
        me.derivatives()
    problem = rules.NOT_FINITE.format(causality="input", name="u", value="nan", unit="V")
    assert _new_lines(me, before) == [rules.STEP_FAILED.format(instance=me.name, time=0.125, problem=problem)]
    trajectory = native_fmu("Trajectory", version, tmp_path / f"t{version}")
    values = {}
    for order in ((0.7, 0.3), (0.3,)):
        me = kind(trajectory, f"time_back{version}_{len(order)}")
        opened.append(me)
        me.initialize(shape=1, amplitude=1.0, omega=2.0)
        me.update()
        me.fmu.enterContinuousTimeMode()
        for t in order:
            me.fmu.setTime(t)
            values.setdefault(t, []).append(me.get("x1d"))
    assert values[0.3][0] == values[0.3][1] == pytest.approx(math.sin(0.6), rel=1e-12)
    assert values[0.7][0] == pytest.approx(math.sin(1.4), rel=1e-12)


@pytest.mark.parametrize("version", (2, 3))
def test_me_arrays_of_the_wrong_size_are_one_line(natives, opened, version):
    """getContinuousStates with nx + 1 and getEventIndicators with ni = 1 (there are none):
    Error, rules.ARRAY_SIZE, for each function in a fresh instance."""
    from test_model_exchange import ME2, ME3
    kind = ME2 if version == 2 else ME3
    argument = "nx" if version == 2 else "nContinuousStates"
    cases = [(f"fmi{version}GetContinuousStates", argument, "states"),
             ("fmi2GetEventIndicators" if version == 2 else "fmi3GetEventIndicators",
              "ni" if version == 2 else "nEventIndicators", "indicators")]
    for function, name, what in cases:
        me = kind(natives[version], f"arrays{version}_{what}")
        opened.append(me)
        me.initialize()
        given = me.nx + 1 if what == "states" else 1
        array = (c_double * (given + 1))()
        before = len(me.messages)
        assert me.raw(function, array, c_size_t(given)) == ERROR, function
        lines = _new_lines(me, before)
        if what == "states":
            states = [d.variable.derivative.name for d in me.md.derivatives]   # the states in their order
            states_text = f"continuous states ({', '.join(states)})"
            expected = rules.ARRAY_SIZE.format(instance=me.name, function=function, argument=name, given=given,
                                               expected=me.nx, what=states_text)
        else:
            expected = rules.ARRAY_SIZE.format(instance=me.name, function=function, argument=name, given=1,
                                               expected=0, what="event indicators")
        assert lines == [expected], (function, lines)


def test_fmi3_booleans_are_one_byte_each(tmp_path):
    """fmi3Boolean is C's bool (one byte): getBoolean of the same reference twice fills both
    entries, setBoolean reads each entry (ESOController's saturate)."""
    inst = Instance3(native_fmu("ESOController", 3, tmp_path))
    try:
        vr = (c_uint * 2)(*[inst.vars["saturate"].valueReference] * 2)
        inst.fmu.enterInitializationMode(startTime=0.0)   # where parameters are set and read
        for value in (True, False, True):
            values = (c_bool * 2)(value, value)
            assert _raw(inst, "fmi3SetBoolean", vr, c_size_t(2), values, c_size_t(2)) == OK
            out = (c_bool * 2)(not value, not value)
            assert _raw(inst, "fmi3GetBoolean", vr, c_size_t(2), out, c_size_t(2)) == OK
            assert list(out) == [value, value]
    finally:
        inst.free()


# ---- the motor (plant_fmu/c/dcmotor.c) ------------------------------------------------------------
@pytest.mark.parametrize("inductance", [1e-4, 0.05, 2.0])
def test_the_initial_current_is_i0_whenever_there_is_a_circuit(natives, opened, inductance):
    """plant_fmu/interface.py: i0 is the initial armature current, read when L > 0 (any
    inductance); i = 0 without a circuit (L = 0) whatever i0."""
    for L, expected in ((inductance, 0.5), (0.0, 0.0)):
        inst = _cs(natives, opened, 2, f"circuit_{inductance}_{L}")
        inst.initialize(L=L, i0=0.5, R=1.0, kt=0.1, h_internal=1e-5)
        assert inst.get("i") == expected, (L, inst.errors())


@pytest.mark.parametrize("version", (2, 3))
def test_me_values_after_initialization_are_checked_at_the_first_read(natives, opened, version):
    """A motor started at omega0 = 1e308 (finite, accepted at exitInitializationMode): its
    derivative der(omega) overflows to -inf; the first getDerivatives after initialization is
    Error with the line naming it (rules.STEP_FAILED, NOT_FINITE), not an infinite result."""
    from test_model_exchange import ME2, ME3
    me = (ME2 if version == 2 else ME3)(natives[version], f"me_overflow{version}")
    opened.append(me)
    me.initialize(omega0=1e308, B=10.0)
    before = len(me.messages)
    with pytest.raises(FMICallException):
        me.derivatives()
    lines = _new_lines(me, before)
    der = next(v for v in me.md.modelVariables if v.derivative is not None and v.derivative.name == "omega")
    problem = rules.NOT_FINITE.format(causality=der.causality, name=der.name, value="-inf", unit=der.unit or "")
    assert lines == [rules.STEP_FAILED.format(instance=me.name, time=0.0, problem=problem)], lines


@pytest.mark.parametrize("version", (2, 3))
def test_a_step_of_n_samples_is_n_samples(tmp_path, version):
    """ESOController: one communication step of 4*Ts takes the four samples that four steps of Ts
    take (the controller's inputs held over the step), bit for bit; and not one sample only."""
    fmu = native_fmu("ESOController", version, tmp_path)
    inputs = dict(theta_meas=0.01, x1d=0.3, dx1d=0.2, ddx1d=-0.1)
    opened = [(Instance if version == 2 else Instance3)(fmu, name=name) for name in ("long", "short", "one")]
    try:
        long, short, one = opened
        for inst in opened:
            inst.initialize(**inputs)
        names = long.outputs()
        Ts = long.get("Ts")
        assert long.step(4 * Ts) == OK and one.step(Ts) == OK
        for k in range(4):
            assert short.step(Ts, t=k * Ts) == OK
        assert long.get(*names) == short.get(*names)
        assert long.get(*names) != one.get(*names)     # four samples are not one
        assert long.errors() == short.errors() == []
    finally:
        for inst in reversed(opened):
            inst.free()


@pytest.mark.parametrize("inductance", [0.0, 2e-3])
def test_di_dt_is_the_circuits_equation_after_a_step(natives, opened, inductance):
    """DCMotor's output di_dt after a step: L di/dt = u - R i - kt omega at the step's end (the
    outputs i, omega and the held input u), 0 without a circuit (L = 0)."""
    inst = _cs(natives, opened, 2, "circuit")
    R, kt, u = 1.5, 0.05, 2.0
    inst.initialize(L=inductance, R=R, kt=kt, i0=0.3, u=u)
    for _ in range(3):
        assert inst.step(1e-3) == OK
    i, omega, di_dt = inst.get("i", "omega", "di_dt")
    assert omega != 0.0
    if inductance:
        assert i != 0.3 and di_dt == pytest.approx((u - R * i - kt * omega) / inductance, rel=1e-12)
    else:
        assert (i, di_dt) == (0.0, 0.0)
