"""fmi2GetFMUstate / fmi2SetFMUstate and (de)serialization: stepping again from a
restored state repeats the outputs bit for bit, including the plant's sensor noise."""
import math

import pytest

from conftest import FMI2_OK

TS = 2e-4
N = 40

# model -> (parameters, inputs at step k)
CASES = {
    "DCMotor": ({"noise_std": 1e-3, "noise_seed": 7, "encoder_counts": 0},
                lambda k: {"u": 2.0 * math.sin(0.3 * k), "tau_ext": 0.01 * k}),
    "DCMotor-encoder": ({"noise_std": 1e-3, "noise_seed": 3, "encoder_counts": 4096},
                        lambda k: {"u": 3.0}),
    "ESOController": ({"law": 2},
                      lambda k: {"theta_meas": 0.001 * k, "x1d": 0.002 * k + 0.01,
                                 "dx1d": 0.1, "ddx1d": math.cos(k)}),
    "ESOController-DOFC": ({"law": 1},
                           lambda k: {"theta_meas": -0.001 * k, "x1d": 0.01, "dx1d": 0.0, "ddx1d": 0.0}),
    "ESOController-PID-filtered": ({"law": 0, "Tf": 1e-3},
                                   lambda k: {"theta_meas": 0.001 * k * k, "x1d": 0.05}),
    "Trajectory": ({}, lambda k: {}),
}


def model_of(case):
    return case.split("-")[0]


def run(inst, k0, n, inputs):
    out = []
    for k in range(k0, k0 + n):
        inst.set(**inputs(k))
        assert inst.step(TS, k * TS) == FMI2_OK, inst.errors()
        out.append(tuple(inst.get(*inst.outputs())))
    return out


def started(fmus, fmu_factory, case):
    params, inputs = CASES[case]
    inst = fmu_factory(fmus[model_of(case)]).initialize(**params)
    run(inst, 0, 10, inputs)                     # somewhere inside the run, not at its start
    return inst, inputs


@pytest.mark.parametrize("case", CASES)
def test_get_and_set_state_repeats_the_run_bit_for_bit(fmus, fmu_factory, case):
    inst, inputs = started(fmus, fmu_factory, case)
    state = inst.fmu.getFMUstate()
    first = run(inst, 10, N, inputs)
    inst.fmu.setFMUstate(state)
    second = run(inst, 10, N, inputs)
    assert second == first
    inst.fmu.setFMUstate(state)                  # the same state restored a second time
    assert run(inst, 10, N, inputs) == first
    inst.fmu.freeFMUstate(state)
    if case.startswith("DCMotor"):               # the noise is on: measurements differ from truth
        names = inst.outputs()
        theta, true = names.index("theta"), names.index("theta_true")
        assert any(row[theta] != row[true] for row in first)
        assert len({row[theta] - row[true] for row in first}) > N // 2


@pytest.mark.parametrize("case", CASES)
def test_serialized_state_restores_this_and_a_new_instance(fmus, fmu_factory, case):
    inst, inputs = started(fmus, fmu_factory, case)
    state = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    assert isinstance(blob, bytes) and len(blob) > 0
    first = run(inst, 10, N, inputs)

    restored = inst.fmu.deSerializeFMUstate(blob)
    inst.fmu.setFMUstate(restored)
    inst.fmu.freeFMUstate(restored)
    assert run(inst, 10, N, inputs) == first

    params, _ = CASES[case]
    other = fmu_factory(fmus[model_of(case)]).initialize(**params)
    state = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(state)
    other.fmu.freeFMUstate(state)
    assert run(other, 10, N, inputs) == first


def test_state_restores_parameters_and_inputs_too(fmus, fmu_factory):
    c = fmu_factory(fmus["ESOController"]).initialize(law=0, theta_meas=0.0, x1d=0.1)
    state = c.fmu.getFMUstate()
    u0 = c.get("u")
    c.set(x1d=0.7)
    assert c.step(TS, 0.0) == FMI2_OK
    assert c.get("u") != u0
    c.fmu.setFMUstate(state)
    assert c.get("x1d", "u") == [0.1, u0]
    c.fmu.freeFMUstate(state)


def test_state_of_a_failed_instance_keeps_it_failed(fmus, fmu_factory):
    """A state taken after refused parameters (exitInitializationMode returned Error, the
    instance is in state error) restores the failed instance, not a working model."""
    from fmpy.fmi1 import FMICallException
    from conftest import FMI2_ERROR
    bad = fmu_factory(fmus["DCMotor"])
    with pytest.raises(FMICallException) as refused:
        bad.initialize(m=0.0)
    assert refused.value.status == FMI2_ERROR
    state = bad.fmu.getFMUstate()             # allowed in state error
    assert bad.step(TS) == FMI2_ERROR
    bad.fmu.setFMUstate(state)
    assert bad.step(TS) == FMI2_ERROR
    assert "fmi2DoStep is not allowed in state error" in bad.errors()[-1]
    bad.fmu.freeFMUstate(state)
