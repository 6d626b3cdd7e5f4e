"""Bad parameters, non-finite inputs and unusable communication steps, as FMI 2.0 and our
contract (COMMON.md, fmi_layer/rules.py) want them:

* parameters the model refuses: fmi2ExitInitializationMode returns fmi2Error with one Error
  line per problem naming the variable; the instance is then in state error, where fmi2DoStep
  is refused (fmi2Error) until fmi2Reset;
* illegal doStep arguments (h <= 0, non-finite): fmi2Error, state error;
* a step the model cannot take (controller: h not N*Ts; a non-finite input): fmi2Discard with
  one line, the instance unchanged, the next good step works;
and the process lives on: the instance is freed and a new one works."""
import math
import re

import pytest
from fmpy.fmi1 import FMICallException

from conftest import MODELS
from conftest import FMI2_DISCARD, FMI2_ERROR, FMI2_OK

TS = 2e-4

BAD_PARAMETERS = [
    ("DCMotor", {"m": 0.0}, "m"),
    ("DCMotor", {"m": -0.02}, "m"),
    ("DCMotor", {"B": math.nan}, "B"),
    ("DCMotor", {"h_internal": 0.0}, "h_internal"),
    ("ESOController", {"Ts": 0.0}, "Ts"),
    ("ESOController", {"Ts": -2e-4}, "Ts"),
    ("ESOController", {"alpha": math.nan}, "alpha"),
    ("ESOController", {"m_nom": 0.0}, "m_nom"),
    ("ESOController", {"law": 7}, "law"),
    ("Trajectory", {"amplitude": math.nan}, "amplitude"),
    ("Trajectory", {"shape": 7}, "shape"),
]

GOOD_STEP = {"DCMotor": TS, "ESOController": TS, "Trajectory": TS}


def names(message: str, variable: str) -> bool:
    return re.search(rf"(?<![\w.]){re.escape(variable)}(?![\w])", message) is not None


def assert_fresh_instance_works(fmus, fmu_factory, model):
    fresh = fmu_factory(fmus[model])
    fresh.initialize()
    assert fresh.step(GOOD_STEP[model]) == FMI2_OK, fresh.errors()
    assert fresh.errors() == []
    fresh.free()


def refused_initialization(inst, **values):
    """initialize() with `values`; asserts fmi2ExitInitializationMode returned fmi2Error."""
    with pytest.raises(FMICallException) as refused:
        inst.initialize(**values)
    assert refused.value.function == "fmi2ExitInitializationMode"
    assert refused.value.status == FMI2_ERROR
    return inst


@pytest.mark.parametrize("model, values, variable", BAD_PARAMETERS,
                         ids=[f"{m}-{next(iter(v))}={next(iter(v.values()))}" for m, v, _ in BAD_PARAMETERS])
def test_bad_parameter_is_refused_with_its_name(fmus, fmu_factory, model, values, variable):
    bad = refused_initialization(fmu_factory(fmus[model]), **values)
    init_errors = bad.errors()
    assert init_errors, f"{model}: no Error logged at initialization for {values}"
    assert any(names(text, variable) for text in init_errors), init_errors
    assert [s for s, _, t in bad.messages if t in init_errors][0] == "Error"

    assert bad.step(GOOD_STEP[model]) == FMI2_ERROR          # state error: doStep refused
    assert "fmi2DoStep is not allowed in state error" in bad.errors()[-1]
    assert bad.step(GOOD_STEP[model]) == FMI2_ERROR          # stays refused
    bad.free()
    assert_fresh_instance_works(fmus, fmu_factory, model)


@pytest.mark.parametrize("model, variable, value", [
    ("DCMotor", "u", math.nan),
    ("DCMotor", "tau_ext", math.inf),
    ("ESOController", "theta_meas", math.nan),
    ("ESOController", "x1d", -math.inf),
    ("ESOController", "ddx1d", math.nan),
])
def test_non_finite_input_is_refused_with_its_name(fmus, fmu_factory, model, variable, value):
    inst = fmu_factory(fmus[model])
    inst.initialize()
    assert inst.step(TS) == FMI2_OK
    before = inst.get(*inst.outputs())
    inst.set(**{variable: value})
    assert inst.step(TS) == FMI2_DISCARD
    errors = inst.errors()
    assert errors and any(names(text, variable) for text in errors), errors
    assert inst.get(*inst.outputs()) == before              # the refused step changed nothing
    inst.set(**{variable: 0.0})                             # a finite input: it steps again
    assert inst.step(TS) == FMI2_OK
    inst.free()
    assert_fresh_instance_works(fmus, fmu_factory, model)


def test_non_finite_input_at_initialization_is_refused(fmus, fmu_factory):
    c = refused_initialization(fmu_factory(fmus["ESOController"]), theta_meas=math.nan)
    assert any(names(t, "theta_meas") for t in c.errors()), c.messages
    assert c.step(TS) == FMI2_ERROR


@pytest.mark.parametrize("h", [3e-4, 1e-4])
def test_controller_step_not_a_whole_number_of_samples_is_discarded(fmus, fmu_factory, h):
    c = fmu_factory(fmus["ESOController"])
    c.initialize(Ts=TS)
    u0 = c.get("u")
    assert c.step(h) == FMI2_DISCARD
    errors = c.errors()
    assert errors and any("Ts" in t and "communication step" in t for t in errors), errors
    assert c.get("u") == u0
    assert c.step(2 * TS) == FMI2_OK                        # N * Ts is fine afterwards
    assert c.step(5 * TS) == FMI2_OK
    assert c.errors() == errors


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("h", [0.0, -TS, math.nan, math.inf])
def test_illegal_communication_step_is_an_error(fmus, fmu_factory, model, h):
    inst = fmu_factory(fmus[model])
    inst.initialize()
    assert inst.step(h) == FMI2_ERROR
    assert inst.errors() and "communicationStepSize" in inst.errors()[-1]
    assert inst.step(TS) == FMI2_ERROR                      # state error now
    assert "not allowed in state error" in inst.errors()[-1]


def test_many_failures_in_one_process(fmus, fmu_factory):
    """Ten failed instances in a row, then a good one of each model."""
    for i in range(10):
        bad = refused_initialization(fmu_factory(fmus["DCMotor"]), m=-1.0 * i)
        assert bad.step(TS) == FMI2_ERROR
        bad.free()
    for model in fmus:
        assert_fresh_instance_works(fmus, fmu_factory, model)


def test_reset_after_a_refused_parameter_gives_a_working_instance(fmus, fmu_factory):
    """fmi2Reset (allowed in state error; pythonfmu makes a new Python object) clears the refusal."""
    c = refused_initialization(fmu_factory(fmus["ESOController"]), m_nom=0.0)
    assert c.step(TS) == FMI2_ERROR
    c.fmu.reset()
    c.initialize(law=0, x1d=0.2)
    assert c.step(TS, 0.0) == FMI2_OK
    assert c.get("u") == pytest.approx(100 * 0.2 + 500 * 2 * TS * 0.2, rel=1e-12)
