"""The native FMI 2 builds and the Python FMI 2 builds (pythonfmu behind the C forwarding
wrapper, the builds `esoservo build` ships) answer the same calling sequences of error
cases with the same statuses and the same logged lines: bad parameters, a non-finite
input, a step that is not a whole number of Ts, too many internal steps, illegal doStep
arguments, refused writes, unknown and mistyped value references, calls out of order.
Each build runs in its own process (fmpy's logger proxy serves one library at a time)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import native_fmu


MODELS = ("DCMotor", "ESOController", "Trajectory")
TESTS = Path(__file__).resolve().parent

SEQUENCES = r'''
import json, math, sys
sys.path.insert(0, sys.argv[2])
from conftest import Instance
from fmpy.fmi1 import FMICallException
folder = sys.argv[1]
def call(f, *a, **k):
    try:
        f(*a, **k); return 0
    except FMICallException as e:
        return e.status
def seq(model, steps):
    inst = Instance(f"{folder}/{model}.fmu", name="i")
    result = []
    for s in steps:
        n = len(inst.messages)
        st = s(inst)
        result.append([st, [m[0] + ": " + m[2] for m in inst.messages[n:]]])
    return result
V = lambda inst, name: inst.vars[name].valueReference
cases = {
 "bad h_internal": ("DCMotor", [lambda i: call(i.fmu.setupExperiment, startTime=0.0), lambda i: call(i.set, h_internal=-1e-5, encoder_counts=-2),
                                 lambda i: call(i.fmu.enterInitializationMode), lambda i: call(i.fmu.exitInitializationMode),
                                 lambda i: i.step(2e-4)]),
 "tiny h_internal": ("DCMotor", [lambda i: call(i.fmu.setupExperiment, startTime=0.0), lambda i: call(i.set, h_internal=1e-12),
                                  lambda i: call(i.fmu.enterInitializationMode), lambda i: call(i.fmu.exitInitializationMode)]),
 "nan input": ("DCMotor", [lambda i: call(i.initialize, u=1.0), lambda i: call(i.set, u=math.nan), lambda i: i.step(2e-4)]),
 "huge step": ("DCMotor", [lambda i: call(i.initialize), lambda i: i.step(20.0)]),
 "controller steps": ("ESOController", [lambda i: call(i.initialize), lambda i: i.step(3e-4), lambda i: i.step(4e-4),
                                         lambda i: i.step(2e-4, t=0.5), lambda i: i.step(2e-4, t=4e-4)]),
 "bad law": ("ESOController", [lambda i: call(i.fmu.setupExperiment, startTime=0.0), lambda i: call(i.set, law=5, Ts=0.0),
                                lambda i: call(i.fmu.enterInitializationMode), lambda i: call(i.fmu.exitInitializationMode)]),
 "bad adaptation": ("ESOController", [lambda i: call(i.fmu.setupExperiment, startTime=0.0),
                                       lambda i: call(i.set, beta_leakage=5000.0, beta_dead_zone=-1e-3),
                                       lambda i: call(i.fmu.enterInitializationMode), lambda i: call(i.fmu.exitInitializationMode)]),
 "writes": ("ESOController", [lambda i: call(i.initialize),
                              lambda i: call(i.fmu.setReal, [V(i, "theta_meas"), V(i, "alpha")], [0.5, 1.0]),
                              lambda i: call(i.fmu.setReal, [V(i, "u")], [1.0]),
                              lambda i: call(i.fmu.getReal, [999]),
                              lambda i: call(i.fmu.getInteger, [V(i, "alpha")]),
                              lambda i: call(i.fmu.setInteger, [V(i, "law")], [1])]),
 "order": ("Trajectory", [lambda i: call(i.fmu.exitInitializationMode), lambda i: call(i.fmu.doStep, 0.0, 2e-4),
                          lambda i: call(i.fmu.getReal, [0]), lambda i: call(i.fmu.setupExperiment, startTime=0.0),
                          lambda i: call(i.fmu.enterInitializationMode), lambda i: call(i.fmu.terminate)]),
}
res = {k: seq(m, s) for k, (m, s) in cases.items()}
print(json.dumps(res))
'''


def _answers(folder):
    r = subprocess.run([sys.executable, "-c", SEQUENCES, str(folder), str(TESTS)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_same_statuses_and_messages_as_the_python_builds(tmp_path):
    from conftest import python_fmu    # built once per session (conftest)
    from esoservo.build import wrapper as native
    if not (native.find_tool("gcc") or native.find_tool("cc")):
        pytest.skip("no gcc: the Python builds would ship without the forwarding wrapper")
    python, natives = tmp_path / "python", tmp_path / "native"
    for model in MODELS:
        python_fmu(model, 2, python)
        native_fmu(model, 2, natives)
    expected, got = _answers(python), _answers(natives)
    assert sorted(got) == sorted(expected)
    compared = 0
    for case, calls in expected.items():
        for k, (want, have) in enumerate(zip(calls, got[case])):
            assert have == want, (case, k)
            compared += 1
    assert compared >= 30
