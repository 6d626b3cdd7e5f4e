"""Saved FMU states across builds, driven by fmpy in its own process (one build per process):

    python state_probe.py <fmu> <model> save <out file>     run, save a state midway, run on
    python state_probe.py <fmu> <model> load <state file>   restore that state, run on
    python state_probe.py <fmu> <model> mutate <state file> <mutations file>
    python state_probe.py <fmu> <model> answers <state file> <mutations file>

prints JSON: the serialized bytes (hex) and the outputs after the continued run (as hex of
the doubles, so bit for bit), or per mutation the status, the lines and whether the
instance still answers as before; `answers` adds, for a buffer accepted, what the restored
instance answers next (a step from where the state says the last step ended: its status,
lines and outputs), for the differential test of tests/test_state_meaning.py."""
from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import Instance, Instance3   # noqa: E402
from fmpy.fmi1 import FMICallException   # noqa: E402

CONTROLLER_INPUTS = {"theta_meas": 0.01, "x1d": 0.2, "dx1d": 0.1, "ddx1d": 0.0}
SETTINGS = {   # a run where every part of the state matters (noise generator, observer, clock)
    "DCMotor": ({"noise_std": 1e-3, "noise_seed": 7, "encoder_counts": 4096}, {"u": 2.0}),
    "ESOController": ({}, CONTROLLER_INPUTS),
    "Trajectory": ({"shape": 1}, {}),
}
# "ESOController:<law key>": the controller running that law (controller_fmu.laws.LAWS)
from esoservo.controller_fmu.laws import LAWS   # noqa: E402
SETTINGS.update({f"ESOController:{law.key}": ({"law": k}, CONTROLLER_INPUTS) for k, law in enumerate(LAWS)})
H = 2e-4
STEPS = 25


def bits(values):
    return [struct.pack("<d", v).hex() for v in values]


def open_instance(path):
    from fmpy import read_model_description
    md = read_model_description(path)
    return (Instance if md.fmiVersion.startswith("2") else Instance3)(path, name="s")


def run_on(inst, model, steps):
    _, inputs = SETTINGS[model]
    outputs = [v.name for v in inst.md.modelVariables if v.causality == "output"]
    got = []
    for _ in range(steps):
        inst.set(**inputs)
        inst.step(H)
        got += inst.get(*outputs)
    return bits(got)


def serialize(inst):
    f = inst.fmu
    if hasattr(f, "serializeFMUstate"):
        s = f.getFMUstate()
        data = f.serializeFMUstate(s)
        f.freeFMUstate(s)
    else:
        s = f.getFMUState()
        data = f.serializeFMUState(s)
        f.freeFMUState(s)
    return bytes(data)


def restore(inst, data):
    f = inst.fmu
    if hasattr(f, "deSerializeFMUstate"):
        s = f.deSerializeFMUstate(data)
        f.setFMUstate(s)
        f.freeFMUstate(s)
    else:
        s = f.deserializeFMUState(data)
        f.setFMUState(s)
        f.freeFMUState(s)


def try_restore(inst, data):
    """Deserialize (and set, if accepted): the status and the new lines."""
    n = len(inst.messages)
    try:
        restore(inst, data)
        status = 0
    except FMICallException as exc:
        status = exc.status
    return status, [m[2] for m in inst.messages[n:]]


def main(path, model, action, state_file, mutations_file=None):
    parameters, _ = SETTINGS[model]
    inst = open_instance(path)
    inst.initialize(**parameters)
    if action == "save":
        run_on(inst, model, STEPS)
        data = serialize(inst)
        Path(state_file).write_bytes(data)
        print(json.dumps({"state": data.hex(), "outputs": run_on(inst, model, STEPS)}))
        return
    data = Path(state_file).read_bytes()
    if action == "load":
        restore(inst, data)
        for _ in range(STEPS):   # the host's clock, as the saving run advanced it
            inst.time += H
        print(json.dumps({"state": serialize(inst).hex(), "outputs": run_on(inst, model, STEPS)}))
        return
    if action == "answers":
        print(json.dumps(answers(inst, model, json.loads(Path(mutations_file).read_text()))))
        return
    # mutate: every buffer is refused (or accepted as a valid state); the instance keeps its state
    run_on(inst, model, 3)
    before = serialize(inst)
    results = []
    for hex_buffer in json.loads(Path(mutations_file).read_text()):
        status, lines = try_restore(inst, bytes.fromhex(hex_buffer))
        unchanged = serialize(inst) == before
        if status == 0:           # accepted after all: it must also step (under the sanitizers
            inst.step(H)          # too); then back to the state before, for the next one
            restore(inst, before)
        results.append([status, lines, unchanged])
    print(json.dumps(results))


def step_answer(inst, model, data):
    """After `data` was accepted: one step from where it says the last step ended (flag 1),
    else from its start time: [status, lines, outputs as hex of the doubles]."""
    flags, = struct.unpack_from("<I", data, 64)
    start, t_end = struct.unpack_from("<dd", data, 68)
    inst.time = t_end if flags & 1 else start
    n = len(inst.messages)
    _, inputs = SETTINGS[model]
    try:
        inst.set(**inputs)
    except FMICallException:
        pass
    status = inst.step(H)
    outputs = [v.name for v in inst.md.modelVariables if v.causality == "output"]
    try:
        got = bits(inst.get(*outputs))
    except FMICallException as exc:
        got = f"get refused: {exc.status}"
    return [status, [m[2] for m in inst.messages[n:]], got]


def answers(inst, model, buffers):
    """Per buffer: [status, lines, unchanged, after]; after: step_answer when accepted, else None.
    The instance goes back to the state before each buffer (deserialized from its own bytes)."""
    run_on(inst, model, 3)
    before, time = serialize(inst), inst.time
    results = []
    for hex_buffer in buffers:
        data = bytes.fromhex(hex_buffer)
        status, lines = try_restore(inst, data)
        unchanged = serialize(inst) == before
        after = step_answer(inst, model, data) if status <= 1 else None
        if status <= 1 or not unchanged:
            try:
                restore(inst, before)
            except FMICallException:   # an instance in state error after that step: a new one
                inst.free()
                inst = open_instance(inst.path)
                inst.initialize(**SETTINGS[model][0])
                run_on(inst, model, 3)
            inst.time = time
        results.append([status, lines, unchanged, after])
    return results


if __name__ == "__main__":
    main(*sys.argv[1:])
