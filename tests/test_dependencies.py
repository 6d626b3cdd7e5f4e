"""<ModelStructure>'s dependencies (esoservo/build/structure.py) against what the FMUs do.

For each of our FMUs, FMI 2.0 and 3.0, Python and native builds: each input is set in turn to
another value, (a) in Initialization Mode, before exitInitializationMode, and (b) in Step Mode,
between two doSteps; the outputs that move are compared with the dependencies the FMU's
modelDescription declares (InitialUnknowns for (a), Outputs for (b)). An output that moves
without being declared is a defect (an importer would not know of the feedthrough); a declared
dependency that never moves is too coarse (an importer would see an algebraic loop that is not
there): both fail, each named. Each parameter is set to another value before initialization
too: an undeclared move fails (whether a declared parameter moves an output depends on the
point, so "too coarse" is not judged for them). Once a modelDescription offers Model Exchange,
each input, state and time is changed in Continuous-Time Mode and Outputs / Derivatives are
judged the same way (the probe is checked on Reference-FMUs' VanDerPol in
tests/test_external_importers.py).

The controller is measured under every law (its declarations hold for all: a dependency that
some law has is declared), the plant and the trajectory at their defaults.

Also: the declarations are checked against the tables when the description is made (a name the
table does not have is refused with one line), and a small table of our own with STATES gives
the Model Exchange lists (Derivatives / ContinuousStateDerivative, the states among the initial
unknowns). fmpy's validate_fmu is clean for every build.
"""
from __future__ import annotations

import types
from xml.etree import ElementTree as ET

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import Instance, Instance3, all_native_fmus
from esoservo.build import ctables, description, structure
from esoservo.build.native import native_path
from esoservo.controller_fmu.laws import LAWS
from esoservo.fmi_layer.variables import Variable as V
from esoservo.registry import MODELS

# the inputs' values in every run (away from zero, so that no product with them vanishes, and
# below the saturation of u), and the change each is given: a measurable step, not a limit case
BASE = {"theta_meas": 0.3, "x1d": 0.5, "dx1d": 0.7, "ddx1d": 1.1, "u": 2.0, "tau_ext": 0.01}
DELTA = 0.125
STEPS_BEFORE = 3          # doSteps of the default step before an input is set in Step Mode


@pytest.fixture(scope="module")
def native_builds(tmp_path_factory):
    folder = tmp_path_factory.mktemp("native")
    all_native_fmus(folder)    # built once per session (conftest)
    return folder


@pytest.fixture(scope="module")
def builds(fmus, fmus3, native_builds):
    """{(model, fmi_version, build): path}, build "python" or "native"."""
    out = {}
    for model in MODELS:
        out[model, 2, "python"] = fmus[model]
        out[model, 3, "python"] = fmus3[model]
        for version in (2, 3):
            out[model, version, "native"] = native_path(model, version, native_builds)
    return out


def _open(path, version):
    return (Instance3 if version == 3 else Instance)(path)


def _declared(md):
    """({output: inputs in Step Mode}, {initial unknown: inputs at initialization}) as the
    modelDescription says (names; None where no dependencies attribute: all knowns). A
    description that is for Model Exchange too also names states and time, and lists states
    and derivatives among the initial unknowns: what a Co-Simulation run measures is the
    outputs' dependence on the inputs and parameters."""
    def names(unknowns):
        return {u.variable.name: (None if u.dependencies is None else
                                  {v.name for v in u.dependencies if v.causality in ("input", "parameter")})
                for u in unknowns if u.variable.causality == "output"}
    return names(md.outputs), names(md.initialUnknowns)


def _outputs_after_initialization(path, version, md, parameters, inputs):
    """Every output's value (a) read in Initialization Mode after the inputs were set and (b)
    after exitInitializationMode."""
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    fmu = _open(path, version)
    try:
        fmu.set(**parameters)
        if version == 2:
            fmu.fmu.setupExperiment(startTime=0.0)
            fmu.fmu.enterInitializationMode()
        else:
            fmu.fmu.enterInitializationMode(startTime=0.0)
        fmu.set(**inputs)
        during = dict(zip(outputs, fmu.get(*outputs)))
        fmu.fmu.exitInitializationMode()
        after = dict(zip(outputs, fmu.get(*outputs)))
        return during, after
    finally:
        fmu.free()


def _moved(a, b):
    return {name for name in a if a[name] != b[name]}


def measure_initialization(path, version, md, parameters=None):
    """{input: outputs that move when it is set to another value in Initialization Mode}, as
    read in Initialization Mode, and as read after exitInitializationMode."""
    parameters = parameters or {}
    inputs = {v.name: BASE[v.name] for v in md.modelVariables if v.causality == "input"}
    base_during, base_after = _outputs_after_initialization(path, version, md, parameters, inputs)
    during, after = {}, {}
    for name in inputs:
        d, a = _outputs_after_initialization(path, version, md, parameters,
                                             {**inputs, name: inputs[name] + DELTA})
        during[name], after[name] = _moved(base_during, d), _moved(base_after, a)
    return during, after


def perturbed(variable):
    """Another valid value of a parameter: a Boolean flipped, an Integer one up (one down at its
    maximum; an encoder's 1000 counts), a Real 10 % up (0.01 from 0; 10 % down at its maximum)."""
    if variable.type == "Boolean":
        return not variable.start
    start = float(variable.start)
    if variable.type in ("Integer", "Int32"):
        if variable.name == "encoder_counts":
            return 1000
        up = int(start) + 1
        return up if variable.max is None or up <= float(variable.max) else int(start) - 1
    value = start * 1.1 if start != 0.0 else 0.01
    return value if variable.max is None or value <= float(variable.max) else start * 0.9


def measure_initialization_parameters(path, version, md, parameters=None):
    """{parameter: outputs that move (after exitInitializationMode) when it is set to another
    value before initialization}."""
    parameters = parameters or {}
    inputs = {v.name: BASE[v.name] for v in md.modelVariables if v.causality == "input"}
    _, base = _outputs_after_initialization(path, version, md, parameters, inputs)
    moved = {}
    for v in md.modelVariables:
        if v.causality == "parameter" and v.name not in parameters:
            _, after = _outputs_after_initialization(path, version, md,
                                                     {**parameters, v.name: perturbed(v)}, inputs)
            moved[v.name] = _moved(base, after)
    return moved


def measure_step_mode(path, version, md, parameters=None):
    """{input: outputs that move when it is set to another value between two doSteps}, and
    {input: outputs that move by the next doStep} (the input does reach the model)."""
    parameters = parameters or {}
    inputs = {v.name: BASE[v.name] for v in md.modelVariables if v.causality == "input"}
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    h = float(md.defaultExperiment.stepSize)
    now, later = {}, {}
    for name in inputs:
        runs = []
        for value in (inputs[name], inputs[name] + DELTA):
            fmu = _open(path, version)
            try:
                fmu.initialize(**parameters, **inputs)
                for k in range(STEPS_BEFORE):
                    assert fmu.step(h, t=k * h) == 0, fmu.errors()
                fmu.set(**{name: value})
                set_now = dict(zip(outputs, fmu.get(*outputs)))
                assert fmu.step(h, t=STEPS_BEFORE * h) == 0, fmu.errors()
                runs.append((set_now, dict(zip(outputs, fmu.get(*outputs)))))
            finally:
                fmu.free()
        (now_a, later_a), (now_b, later_b) = runs
        now[name], later[name] = _moved(now_a, now_b), _moved(later_a, later_b)
    return now, later


def _compare(measured, declared, what):
    """The defects: an output that moved without a declaration, a declared dependency that
    never moved (declared: {output: inputs}; measured: {input: outputs that moved})."""
    problems = []
    for output, inputs in declared.items():
        if inputs is None:
            problems.append(f"{what}: {output} has no dependencies attribute (depends on all)")
            continue
        moved_by = {i for i, outs in measured.items() if output in outs}
        for i in sorted(moved_by - inputs):
            problems.append(f"{what}: {output} moves when {i} is set, not declared (defect)")
        for i in sorted((inputs & set(measured)) - moved_by):
            problems.append(f"{what}: {output} declared to depend on {i}, never moves (too coarse)")
    return problems


CASES = [(m, v, b) for m in MODELS for v in (2, 3) for b in ("python", "native")]


def _parameter_sets(model):
    """The parameter sets a model is measured under: every law for the controller."""
    if model == "ESOController":
        return [{"law": k} for k in range(len(LAWS))]
    return [{}]


@pytest.mark.parametrize("model,version,build", CASES)
def test_step_mode_dependencies_are_what_the_fmu_does(builds, model, version, build):
    path = builds[model, version, build]
    md = read_model_description(str(path))
    outputs, _ = _declared(md)
    problems, reach = [], set()
    for parameters in _parameter_sets(model):
        now, later = measure_step_mode(path, version, md, parameters)
        problems += _compare(now, outputs, f"{model} FMI {version} {build} {parameters} step mode")
        reach |= {i for i, outs in later.items() if outs}
    # each input reaches an output by the next doStep, under some law: the probe's change is
    # seen (PID reads no dx1d)
    assert reach == {v.name for v in md.modelVariables if v.causality == "input"}
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("model,version,build", CASES)
def test_initial_dependencies_on_the_inputs_are_what_the_fmu_does(builds, model, version, build):
    """Exactly: an undeclared move is a defect, a declared input that moves under no law is too
    coarse."""
    path = builds[model, version, build]
    md = read_model_description(str(path))
    _, initial = _declared(md)
    problems, union = [], {}
    for parameters in _parameter_sets(model):
        during, after = measure_initialization(path, version, md, parameters)
        # read in Initialization Mode the outputs are those at its end: FMI's initial unknowns
        assert during == after, (model, parameters, during, after)
        for i, outs in after.items():
            union.setdefault(i, set()).update(outs)
        problems += [p for p in _compare(after, initial, f"{model} FMI {version} {build} {parameters}")
                     if "(defect)" in p]
    # every declared input dependency moves under some law
    problems += [p for p in _compare(union, initial, f"{model} FMI {version} {build} all laws")
                 if "(too coarse)" in p]
    assert not problems, "\n".join(problems)


# the sweep over every parameter under every law: the native FMI 2.0 build in the default set,
# the others (the same writer, the same layer, Python = native) in the slow one
@pytest.mark.parametrize("model,version,build", [
    pytest.param(*c, marks=[] if c[1:] == (2, "native") else [pytest.mark.slow]) for c in CASES])
def test_no_parameter_moves_an_undeclared_initial_unknown(builds, model, version, build):
    """Whether a declared parameter moves an output depends on the point (sin(0) = 0 hides the
    sine's amplitude at t = 0, Ff(0) = 0 the friction's): only undeclared moves are checked."""
    path = builds[model, version, build]
    md = read_model_description(str(path))
    _, initial = _declared(md)
    problems = []
    for parameters in _parameter_sets(model):
        moved = measure_initialization_parameters(path, version, md, parameters)
        problems += [p for p in _compare(moved, initial, f"{model} FMI {version} {build} {parameters}")
                     if "(defect)" in p]
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("model,version,build", CASES)
def test_every_build_validates(builds, model, version, build):
    assert validate_fmu(str(builds[model, version, build])) == []


def test_the_controllers_initial_dependencies_as_measured():
    """The declaration in words (an independent statement of the measurement under every law):
    u_0 takes all four inputs (theta_meas and x1d through z1, the reference's derivatives as
    feedforward), z1 = x1d - theta_meas and mu = z1 + zf (zf = 0); the observer starts from its
    own state, beta_hat from the law's gain; in Step Mode nothing depends on an input."""
    from esoservo.controller_fmu import interface
    inputs = {v.name for v in interface.VARIABLES if v.causality == "input"}
    assert {k: set(v) & inputs for k, v in interface.INITIAL_DEPENDENCIES.items() if set(v) & inputs} == {
        "u": {"theta_meas", "x1d", "dx1d", "ddx1d"}, "z1": {"theta_meas", "x1d"},
        "mu": {"theta_meas", "x1d"}}
    assert not any(interface.INITIAL_DEPENDENCIES[x] for x in ("xhat1", "xhat2", "xhat3"))
    assert not any(interface.DEPENDENCIES.values())


# ---- the declarations against the tables, and Model Exchange's lists ----------------------
def _interface(**names):
    table = (V("a", "input", 0.0, "V", "an input"), V("b", "input", 0.0, "V", "another"),
             V("x", "output", 0.0, "rad", "a state"), V("dx", "local", 0.0, "rad/s", "der(x)"),
             V("y", "output", 0.0, "rad", "an output"), V("k", "parameter", 1.0, "1", "a gain"))
    declared = dict(VARIABLES=table, STATES=(("x", "dx"),),
                    DEPENDENCIES={"x": ("x",), "y": ("x", "a"), "dx": ("x", "b", "time")},
                    INITIAL_DEPENDENCIES={"x": (), "y": ("a", "time"), "dx": ("b", "k")})
    declared.update(names)
    return types.SimpleNamespace(**{k: v for k, v in declared.items() if v is not None})


def _structure(interface, version, model_exchange):
    rows = ctables.rows(interface.VARIABLES, version)
    root = ET.Element("fmiModelDescription")
    return structure.model_structure(root, "Small", interface, rows, version, model_exchange), rows


def test_model_exchange_lists_fmi2():
    s, rows = _structure(_interface(), 2, model_exchange=True)
    name = {str(i): r.name for i, r in enumerate(rows, start=1)}
    got = [(group.tag, name[u.get("index")], [name[i] for i in u.get("dependencies").split()],
            u.get("dependenciesKind").split()) for group in s for u in group]
    assert got == [
        ("Outputs", "x", ["x"], ["dependent"]),
        ("Outputs", "y", ["a", "x"], ["dependent"] * 2),
        ("Derivatives", "dx", ["b", "x"], ["dependent"] * 2),   # FMI 2.0 has no time variable
        ("InitialUnknowns", "x", [], []),
        ("InitialUnknowns", "dx", ["b", "k"], ["dependent"] * 2),
        ("InitialUnknowns", "y", ["a"], ["dependent"])]                   # no time in FMI 2.0


def test_model_exchange_lists_fmi3():
    s, rows = _structure(_interface(), 3, model_exchange=True)
    name = {str(r.vr): r.name for r in rows}
    got = [(u.tag, name[u.get("valueReference")], [name[i] for i in u.get("dependencies").split()])
           for u in s]
    assert got == [("Output", "x", ["x"]), ("Output", "y", ["a", "x"]),
                   ("ContinuousStateDerivative", "dx", ["b", "x", "time"]),
                   ("InitialUnknown", "x", []), ("InitialUnknown", "dx", ["b", "k"]),
                   ("InitialUnknown", "y", ["a", "time"])]


@pytest.mark.parametrize("version", (2, 3))
def test_co_simulation_only_knows_the_inputs(version):
    """Without Model Exchange no states are declared: the outputs' state dependencies are left
    out, and no derivative is listed."""
    s, rows = _structure(_interface(), version, model_exchange=False)
    if version == 2:
        name = {str(i): r.name for i, r in enumerate(rows, start=1)}
        got = [(group.tag, name[u.get("index")], u.get("dependencies")) for group in s for u in group]
        a = str(1 + [r.name for r in rows].index("a"))
        assert got == [("Outputs", "x", ""), ("Outputs", "y", a),
                       ("InitialUnknowns", "x", ""), ("InitialUnknowns", "y", a)]
    else:
        name = {str(r.vr): r.name for r in rows}
        a, time = (next(r.vr for r in rows if r.name == n) for n in ("a", "time"))
        got = [(u.tag, name[u.get("valueReference")], u.get("dependencies")) for u in s]
        assert got == [("Output", "x", ""), ("Output", "y", str(a)),   # time: not in Step Mode
                       ("InitialUnknown", "x", ""), ("InitialUnknown", "y", f"{min(a, time)} {max(a, time)}")]


@pytest.mark.parametrize("change,says", [
    ({"DEPENDENCIES": {"x": ("x",), "y": ("nope",), "dx": ()}}, "Small: DEPENDENCIES['y'] names 'nope', not a variable of its table"),
    ({"DEPENDENCIES": {"x": (), "y": ("k",), "dx": ()}}, "Small: DEPENDENCIES['y'] names 'k', which is not a known"),
    ({"DEPENDENCIES": {"x": (), "dx": ()}}, "Small: DEPENDENCIES has no entry for 'y'"),
    ({"DEPENDENCIES": {"x": (), "y": (), "dx": (), "a": ()}}, "Small: DEPENDENCIES has 'a', which is not one of its unknowns"),
    ({"DEPENDENCIES": {"x": (), "y": "a", "dx": ()}}, "must be a tuple of names"),
    ({"INITIAL_DEPENDENCIES": {"x": (), "y": ("a",), "dx": ("zz",)}}, "Small: INITIAL_DEPENDENCIES['dx'] names 'zz'"),
    ({"INITIAL_DEPENDENCIES": {"x": (), "y": ("x",), "dx": ()}},
     "Small: INITIAL_DEPENDENCIES['y'] names 'x', which is not a known (inputs / parameters / time)"),
    ({"INITIAL_DEPENDENCIES": None}, "Small: interface.py declares no INITIAL_DEPENDENCIES"),
    ({"STATES": (("x", "ddx"),)}, "Small: STATES names 'ddx', not a variable of its table"),
])
def test_a_declaration_that_does_not_fit_the_table_is_refused_in_one_line(change, says):
    with pytest.raises(structure.DeclarationError) as refused:
        _structure(_interface(**change), 2, model_exchange=True)
    assert says in str(refused.value) and "\n" not in str(refused.value)


@pytest.mark.parametrize("model", MODELS)
def test_our_descriptions_name_every_output_with_dependencies(model):
    for version in (2, 3):
        xml = ET.fromstring(description.model_description(model, version, "t", generation_tool="t"))
        unknowns = list(xml.find("ModelStructure").iter())[1:]
        assert unknowns and all(u.get("dependencies") is not None and u.get("dependenciesKind") is not None
                                for u in unknowns if u.tag in ("Unknown", "Output", "InitialUnknown"))


# ---- Model Exchange: Outputs and Derivatives in Continuous-Time Mode -------------------------
class _ModelExchange:
    """One ME instance through fmpy's FMU2Model / FMU3Model, brought to Continuous-Time Mode;
    inputs, states and time settable, outputs and derivatives readable by name."""

    def __init__(self, path, md, parameters):
        from ctypes import c_double
        from fmpy import extract
        from fmpy.fmi2 import FMU2Model
        from fmpy.fmi3 import FMU3Model
        self.md, self.version = md, int(md.fmiVersion[0])
        self.unzipdir = extract(str(path))
        cls = FMU3Model if self.version == 3 else FMU2Model
        self.fmu = cls(guid=md.guid, unzipDirectory=self.unzipdir,
                       modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
        self.fmu.instantiate()
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.nx = len(md.derivatives)
        self.states = [d.variable.derivative.name for d in md.derivatives]
        self.derivatives = [d.variable.name for d in md.derivatives]
        self.x = (c_double * max(self.nx, 1))()
        self.dx = (c_double * max(self.nx, 1))()
        inputs = {v.name: BASE.get(v.name, 0.5) for v in md.modelVariables
                  if v.causality == "input" and v.type in ("Real", "Float64")}
        if self.version == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self._set({**parameters, **inputs})
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
            while self.fmu.newDiscreteStates()[0]:
                pass
        else:
            self._set({**parameters, **inputs})
            self.fmu.enterInitializationMode(startTime=0.0)
            self.fmu.exitInitializationMode()
            while self.fmu.updateDiscreteStates()[0]:
                pass
        self.fmu.enterContinuousTimeMode()
        self.time, self.inputs = 0.0, inputs
        if self.nx:
            self.fmu.getContinuousStates(self.x, self.nx)

    def _set(self, values):
        for name, value in values.items():
            kind = self.types[name]
            if kind in ("Real", "Float64"):
                (self.fmu.setFloat64 if self.version == 3 else self.fmu.setReal)([self.vr[name]], [float(value)])
            elif kind in ("Integer", "Int32"):
                (self.fmu.setInt32 if self.version == 3 else self.fmu.setInteger)([self.vr[name]], [int(value)])
            else:
                self.fmu.setBoolean([self.vr[name]], [bool(value)])

    def read(self) -> dict:
        """The outputs and the derivatives, by name, at the inputs, states and time as set."""
        outputs = [v.name for v in self.md.modelVariables if v.causality == "output"
                   and v.type in ("Real", "Float64")]
        get = self.fmu.getFloat64 if self.version == 3 else self.fmu.getReal
        values = dict(zip(outputs, get([self.vr[n] for n in outputs]))) if outputs else {}
        if self.nx:
            (self.fmu.getContinuousStateDerivatives if self.version == 3 else self.fmu.getDerivatives)(self.dx, self.nx)
            values.update(zip(self.derivatives, list(self.dx)[:self.nx]))
        return values

    def moved_by_each_known(self) -> dict:
        """{known: unknowns that move when it alone is changed}; knowns: the inputs, the states,
        time (FMI 3.0, where it is a variable)."""
        from ctypes import c_double
        base, moved = self.read(), {}
        for name, value in self.inputs.items():
            self._set({name: value + DELTA})
            moved[name] = _moved(base, self.read())
            self._set({name: value})
        for i, name in enumerate(self.states):
            x = (c_double * self.nx)(*self.x[:self.nx])
            x[i] += DELTA
            self.fmu.setContinuousStates(x, self.nx)
            # a state that is itself an output: its own value is the known, not a dependency
            moved[name] = _moved(base, self.read()) - {name}
            self.fmu.setContinuousStates(self.x, self.nx)
        if "time" in self.vr:
            self.fmu.setTime(self.time + DELTA)
            moved["time"] = _moved(base, self.read())
            self.fmu.setTime(self.time)
        return moved

    def free(self):
        import shutil
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


def measure_model_exchange(path, md, parameters=None) -> dict:
    me = _ModelExchange(path, md, parameters or {})
    try:
        return me.moved_by_each_known()
    finally:
        me.free()


def _declared_model_exchange(md) -> dict:
    """{output or derivative: knowns declared} from Outputs and Derivatives, a state that is
    itself the output left out of its own list."""
    out = {}
    for u in list(md.outputs) + list(md.derivatives):
        deps = None if u.dependencies is None else {v.name for v in u.dependencies} - {u.variable.name}
        out[u.variable.name] = deps
    return out


def _me_parameter_sets(model):
    """The parameter sets of Model Exchange's measurement: the plant also with its circuit (i and
    di_dt move only with L > 0) and a disturbance that varies in time (f_amp > 0)."""
    if model == "DCMotor":
        return [{}, {"L": 1e-3, "R": 2.0, "kt": 0.05, "f_amp": 0.3, "f_omega": 20.0}]
    return _parameter_sets(model)


@pytest.mark.parametrize("model,version,build", CASES)
def test_model_exchange_dependencies_are_what_the_fmu_does(builds, model, version, build):
    """Once a modelDescription offers Model Exchange: in Continuous-Time Mode each input, each
    state and time (FMI 3.0) is changed in turn; the outputs and derivatives that move must be
    those declared (Outputs / Derivatives, ContinuousStateDerivative), no more, and every
    declared one must move under some law."""
    path = builds[model, version, build]
    md = read_model_description(str(path))
    if md.modelExchange is None:
        pytest.skip(f"{model} FMI {version} {build}: the modelDescription offers no ModelExchange (yet)")
    declared = _declared_model_exchange(md)
    problems, union = [], {}
    for parameters in _me_parameter_sets(model):
        moved = measure_model_exchange(path, md, parameters)
        for k, outs in moved.items():
            union.setdefault(k, set()).update(outs)
        problems += [p for p in _compare(moved, declared, f"{model} FMI {version} {build} {parameters} ME")
                     if "(defect)" in p]
    problems += [p for p in _compare(union, declared, f"{model} FMI {version} {build} ME all laws")
                 if "(too coarse)" in p]
    assert not problems, "\n".join(problems)
