"""Every check of the C core and the saved-state decoder at its limit, from both sides, in the
native builds compiled with -fsanitize=address,undefined (an off-by-one that reads past a
table is a report, not luck):

* value references: the last one of each type accepted by its getter and setter, the next
  one (the table's length) and the largest unsigned refused with the "unknown value
  reference" line (FMI 2 and 3, Real/Float64, Integer/Int32, Boolean);
* the saved state's layout version: the current one accepted, version - 1 and + 1 refused
  with saved_state.OTHER_LAYOUT's line;
* the machine state of a saved state: a real state of every restorable machine state
  accepted and restored into a fresh instance, which is then in that machine state (the
  calls allowed there succeed, the others are refused); indices -1 and len(RESTORABLE)
  refused with BAD_STATE's line;
* the noise generator: the index 624 of a freshly seeded generator (the next draw refills the
  words) restores and continues bit for bit, and its draws are CPython's random.gauss; index
  0 accepted, -1 and 625 refused with BAD_GENERATOR's line;
* a non-finite value (NaN, +inf, -inf) in each Real input refused at exitInitializationMode
  (Error naming the input) and at doStep (Discard naming the input), a finite one accepted.

Each build runs in a subprocess (this file as its own probe, `python test_boundaries_c.py
FMU VERSION`), with the sanitizer runtime preloaded; the test asserts on what it reports.
DCMotor and ESOController (every type, the generator) in FMI 2 and 3 are in the default set,
Trajectory in the slow one."""
from __future__ import annotations

import json
import math
import os
import random
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path
from conftest import native_fmu

TESTS = Path(__file__).resolve().parent
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g")
NOISE = {"noise_std": 0.01, "noise_seed": 7}


# ---- the probe (runs in the subprocess) -----------------------------------------------------
def _probe(fmu_path: str, version: int) -> dict:
    sys.path.insert(0, str(TESTS))
    from fmpy.fmi1 import FMICallException
    from conftest import Instance, Instance3
    from esoservo.fmi_layer import saved_state

    kind = Instance if version == 2 else Instance3
    types = {2: {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"},
             3: {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}}[version]
    names = {2: ("getFMUstate", "setFMUstate", "serializeFMUstate", "deSerializeFMUstate", "freeFMUstate"),
             3: ("getFMUState", "setFMUState", "serializeFMUState", "deserializeFMUState", "freeFMUState")}[version]
    get_state, set_state, serialize, deserialize, free_state = names
    report: dict = {}

    def call(inst, fn, *args):
        """(status name, the Error/Discard lines this call logged, its result)"""
        before = len(inst.messages)
        try:
            result = fn(*args)
            status = "OK"
        except FMICallException as exc:
            result, status = None, ("OK", "Warning", "Discard", "Error", "Fatal")[exc.status]
        return status, [m for s, _, m in inst.messages[before:] if s in ("Error", "Discard", "Fatal")], result

    def setup(inst, start=0.0):
        if version == 2:
            inst.fmu.setupExperiment(startTime=start)
            inst.fmu.enterInitializationMode()
        else:
            inst.fmu.enterInitializationMode(startTime=start)

    # value references: the table is 0 .. N-1
    inst = kind(fmu_path)
    setup(inst)   # initialization mode: every getter and the parameters' setters allowed
    variables = inst.md.modelVariables
    n = max(v.valueReference for v in variables) + 1
    assert sorted(v.valueReference for v in variables) == list(range(n))
    getters = {t: getattr(inst.fmu, "get" + types[t]) for t in types}
    setters = {t: getattr(inst.fmu, "set" + types[t]) for t in types}
    refs = {}
    for t, fmi_type in types.items():
        of_type = [v for v in variables if v.type == fmi_type]
        settable = [v for v in of_type if v.causality in ("parameter", "input")]
        entry = {"present": bool(of_type)}
        if of_type:
            last = max(of_type, key=lambda v: v.valueReference)
            entry["get_last"] = call(inst, getters[t], [last.valueReference])[:2]
        if settable:
            last_set = max(settable, key=lambda v: v.valueReference)
            value = getters[t]([last_set.valueReference])
            entry["set_last"] = call(inst, setters[t], [last_set.valueReference], value)[:2]
        dummy = {"Real": [0.0], "Integer": [0], "Boolean": [False]}[t]
        for label, vr in (("next", n), ("max", 2 ** 32 - 1)):
            entry[f"get_{label}"] = call(inst, getters[t], [vr])[:2]
            entry[f"set_{label}"] = call(inst, setters[t], [vr], dummy)[:2]
        refs[t] = entry
    report["n"] = n
    report["refs"] = refs
    # NULL arrays with n = 1, and a write the state refuses (an output in initialization mode,
    # a fixed parameter in step mode): Error, one line, the value unchanged
    raw = {2: ("fmi2GetReal", "fmi2SetReal"), 3: ("fmi3GetFloat64", "fmi3SetFloat64")}[version]
    for fn in raw:
        args = (inst.fmu.component, None, 1, None) if version == 2 else (inst.fmu.component, None, 1, None, 1)
        report[f"null_{fn}"] = call(inst, lambda: getattr(inst.fmu, fn)(*args))[:2]
    real = types["Real"]
    output = next(v for v in variables if v.type == real and v.causality == "output")
    parameter = next(v for v in variables if v.type == real and v.causality == "parameter"
                     and v.variability == "fixed")
    refused = {}
    before = inst.get(output.name)
    refused["output"] = [*call(inst, setters["Real"], [output.valueReference], [before + 1.0])[:2],
                         inst.get(output.name) == before, output.name]
    inst.free()
    inst = kind(fmu_path)
    inst.initialize()
    before = inst.get(parameter.name)
    refused["parameter"] = [*call(inst, getattr(inst.fmu, "set" + real), [parameter.valueReference],
                                  [before + 1.0])[:2],
                            inst.get(parameter.name) == before, parameter.name]
    inst.free()
    report["refused_writes"] = refused

    # non-finite values in each Real input and parameter
    reals = [v for v in variables if v.type == types["Real"] and v.causality in ("input", "parameter")
             and v.variability != "constant" and v.name != "time"]
    finite = {}
    for v in reals:
        for bad in ("nan", "inf", "-inf") if v.causality == "input" else ("nan",):
            inst = kind(fmu_path)
            setup(inst)
            inst.set(**{v.name: float(bad)})
            exit_init = call(inst, inst.fmu.exitInitializationMode)[:2]
            inst.free()
            entry = {"init": exit_init}
            if v.causality == "input":
                inst = kind(fmu_path)
                inst.initialize()
                ok = call(inst, inst.fmu.doStep, 0.0, 1e-3)[:2]
                inst.set(**{v.name: float(bad)})
                entry["step"] = call(inst, inst.fmu.doStep, 1e-3, 1e-3)[:2]
                entry["step_finite_before"] = ok
                inst.free()
            finite[f"{v.name}={bad}"] = entry
    report["non_finite"] = finite

    # the saved state: a real one of every restorable machine state
    model = inst.md.modelName
    start = NOISE if model == "DCMotor" else {}

    def saved(inst):
        status, lines, state = call(inst, getattr(inst.fmu, get_state))
        if status != "OK":
            return status, lines, None
        data = bytes(getattr(inst.fmu, serialize)(state))
        getattr(inst.fmu, free_state)(state)
        return status, lines, data

    natural = {}
    inst = kind(fmu_path)
    inst.set(**start)
    natural["instantiated"] = saved(inst)
    setup(inst)
    natural["initialization"] = saved(inst)
    inst.fmu.exitInitializationMode()
    natural["step"] = saved(inst)
    inst.fmu.terminate()
    natural["terminated"] = saved(inst)
    inst.free()
    inst = kind(fmu_path)
    inst.initialize(**start)
    call(inst, inst.fmu.doStep, 0.0, -1.0)   # a refused step size: the error state
    natural["error"] = saved(inst)
    inst.free()
    report["saved_in"] = {k: v[:2] for k, v in natural.items()}

    def restored(data):
        """status and lines of deserialize + set into a fresh instance, and the calls tried there"""
        inst = kind(fmu_path)
        status, lines, state = call(inst, getattr(inst.fmu, deserialize), data)
        out = {"deserialize": [status, lines]}
        if status == "OK":
            out["set"] = call(inst, getattr(inst.fmu, set_state), state)[:2]
            getattr(inst.fmu, free_state)(state)
        return inst, out

    machine = {}
    for name, (_, _, data) in natural.items():
        if data is None:
            continue
        for probe_call in ("doStep", "exitInitializationMode", "enterInitializationMode"):
            inst, out = restored(data)
            if out["deserialize"][0] == "OK":
                if probe_call == "doStep":
                    out[probe_call] = call(inst, inst.fmu.doStep, 0.0, 1e-3)[:2]
                elif probe_call == "exitInitializationMode":
                    out[probe_call] = call(inst, inst.fmu.exitInitializationMode)[:2]
                elif version == 2:
                    out[probe_call] = call(inst, inst.fmu.setupExperiment)[:2]
                    out[probe_call] = call(inst, inst.fmu.enterInitializationMode)[:2]
                else:
                    out[probe_call] = call(inst, inst.fmu.enterInitializationMode)[:2]
            inst.free()
            machine.setdefault(name, {}).update(out)
    report["machine"] = machine

    step_state = natural["step"][2]
    index_at = saved_state.HEADER.size

    def with_u32(data, offset, value):
        return saved_state.seal(data[:offset] + struct.pack("<i" if value < 0 else "<I", value)
                                + data[offset + 4:])

    versions = {}
    for v in (saved_state.LAYOUT_VERSION - 1, saved_state.LAYOUT_VERSION, saved_state.LAYOUT_VERSION + 1):
        inst, out = restored(with_u32(step_state, 8, v))
        inst.free()
        versions[v] = out["deserialize"]
    report["layout"] = versions
    states = {}
    for s in (-1, len(saved_state.RESTORABLE), len(saved_state.RESTORABLE) + 1):
        inst, out = restored(with_u32(step_state, 60, s))
        inst.free()
        states[s] = out["deserialize"]
    report["state_index"] = states

    if model == "DCMotor":   # the noise generator (the last SAVED field)
        import importlib
        interface = importlib.import_module("esoservo.plant_fmu.interface")
        for var in interface.VARIABLES:
            index_at += 8 if var.type == "Real" else 4
        for _, k in interface.SAVED:
            index_at += 8 if k == "f64" else 0
        index_at += 4 * saved_state.MT_WORDS   # the generator's index after its words
        # a real state whose generator is at index 624 (the next draw refills the words): init
        # and steps, every draw recorded (theta - theta_true: the noise)
        inst = kind(fmu_path)
        inst.initialize(**start)
        noise = [inst.get("theta") - inst.get("theta_true")]
        full = None
        for k in range(2000):
            data = saved(inst)[2]
            if struct.unpack_from("<i", data, index_at)[0] == saved_state.MT_WORDS:
                full = data, k
                break
            inst.fmu.doStep(1e-3 * k, 1e-3)
            noise.append(inst.get("theta") - inst.get("theta_true"))
        assert full is not None, "the generator never reached index 624"
        full, at = full
        for k in range(at, at + 6):
            inst.fmu.doStep(1e-3 * k, 1e-3)
            noise.append(inst.get("theta") - inst.get("theta_true"))
        inst.free()
        report["noise"], report["saved_after_draws"] = noise, at + 1
        generator = {}
        for index in (-1, 0, saved_state.MT_WORDS, saved_state.MT_WORDS + 1):
            inst, out = restored(with_u32(full, index_at, index))
            if out["deserialize"][0] == "OK":
                out["steps"] = [call(inst, inst.fmu.doStep, 1e-3 * k, 1e-3)[0] for k in range(at, at + 2)]
            inst.free()
            generator[index] = out["deserialize"]
        report["generator"] = generator
        # the restored copy continues as the original did
        inst, out = restored(full)
        restored_noise = []
        for k in range(at, at + 6):
            inst.fmu.doStep(1e-3 * k, 1e-3)
            restored_noise.append(inst.get("theta") - inst.get("theta_true"))
        inst.free()
        report["restored_noise"] = restored_noise
    return report


# ---- the tests --------------------------------------------------------------------------------
def _libasan():
    import pytest
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no gcc")
    lib = subprocess.run([gcc, "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(lib) or not os.path.exists(lib):
        pytest.skip("gcc has no AddressSanitizer runtime (libasan.so)")
    return lib


def _sanitized(model, version, folder: Path) -> Path:
    """The native FMU of `model` whose Linux binary is the sanitized build of the same sources."""
    import pytest
    from esoservo.base.cc import CompilerError, compile_c, host_platform
    from esoservo.build.native import c_files, native_sources
    fmu = native_fmu(model, version, folder / "plain")
    files = native_sources(model, version)
    src = folder / f"src{version}"
    src.mkdir(parents=True)
    for name, text in files.items():
        (src / name).write_text(text)
    binary = f"binaries/{host_platform().folder(version)}/{model}.so"
    try:
        compile_c(c_files(files), src / "model.so", include=["."], cwd=src, extra=SANITIZE)
    except CompilerError as exc:
        pytest.skip(f"gcc cannot build with the sanitizers: {str(exc)[-300:]}")
    sanitized = folder / f"{model}.fmu"
    with zipfile.ZipFile(fmu) as old, zipfile.ZipFile(sanitized, "w") as new:
        for item in old.infolist():
            new.writestr(item, (src / "model.so").read_bytes() if item.filename == binary else old.read(item))
    return sanitized


_REPORTS: dict = {}


def _report(model, version, tmp_path_factory):
    if (model, version) not in _REPORTS:
        libasan = _libasan()
        fmu = _sanitized(model, version, tmp_path_factory.mktemp(f"bounds_{model}{version}"))
        env = dict(os.environ, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0:abort_on_error=0",
                   UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
        r = subprocess.run([sys.executable, __file__, str(fmu), str(version)], capture_output=True, text=True,
                           timeout=600, env=env)
        sanitizer = [line for line in r.stderr.splitlines() if "runtime error" in line or "Sanitizer" in line]
        assert r.returncode == 0 and not sanitizer, (model, version, r.returncode, sanitizer[:5], r.stderr[-3000:])
        _REPORTS[model, version] = json.loads(r.stdout.strip().splitlines()[-1])
    return _REPORTS[model, version]


import pytest  # noqa: E402  (the probe above runs without pytest's collection)

MODELS = ("DCMotor", "ESOController", "Trajectory")
# the core's code is one for every model; Trajectory (no inputs, no generator) for FMI 3.0 in the
# slow set (its FMI 2.0 build stays: the sanitizer sees its model's own buffers, e.g. the outputs')
CASES = [pytest.param((m, v), id=f"{m}-fmi{v}", marks=[pytest.mark.slow] if (m, v) == ("Trajectory", 3) else [])
         for v in (2, 3) for m in MODELS]


@pytest.fixture(params=CASES, scope="module")
def report(request, tmp_path_factory):
    model, version = request.param
    return model, version, _report(model, version, tmp_path_factory)


def _one_line(lines, *parts):
    assert len(lines) == 1 and all(p in lines[0] for p in parts), (lines, parts)


def test_the_last_value_reference_of_each_type_is_accepted_and_the_next_refused(report):
    model, version, r = report
    n = r["n"]
    for t, entry in r["refs"].items():
        if entry["present"]:
            assert entry["get_last"] == ["OK", []], (t, entry)
        if "set_last" in entry:
            assert entry["set_last"] == ["OK", []], (t, entry)
        for label, vr in (("next", n), ("max", 2 ** 32 - 1)):
            for io in ("get", "set"):
                status, lines = entry[f"{io}_{label}"]
                assert status == "Error", (t, label, io, status)
                _one_line(lines, f"unknown value reference {vr}")
    assert any(e.get("set_last") for e in r["refs"].values())
    for fn in [k for k in r if k.startswith("null_")]:
        status, lines = r[fn]
        assert status == "Error", (fn, r[fn])
        _one_line(lines, "NULL")
    for what, (status, lines, unchanged, name) in r["refused_writes"].items():
        assert status == "Error" and unchanged, (what, status, lines)
        _one_line(lines, f"cannot set {name} (")


def test_a_non_finite_value_in_each_real_input_and_parameter_is_refused(report):
    model, version, r = report
    assert r["non_finite"], model
    for case, entry in r["non_finite"].items():
        name, bad = case.split("=")
        status, lines = entry["init"]
        assert status == "Error", (case, entry)
        assert lines and all(f" {name} = {bad} " in line for line in lines), (case, lines)
        if "step" in entry:
            assert entry["step_finite_before"] == ["OK", []], (case, entry)
            status, lines = entry["step"]
            assert status == "Discard", (case, entry)
            _one_line(lines, f"input {name} = {bad} ", "not finite")


def test_the_layout_version_and_its_neighbours(report):
    from esoservo.fmi_layer import saved_state
    model, version, r = report
    ours = saved_state.LAYOUT_VERSION
    assert r["layout"][str(ours)] == ["OK", []]
    for other in (ours - 1, ours + 1):
        status, lines = r["layout"][str(other)]
        assert status == "Error", (other, status)
        _one_line(lines, saved_state.OTHER_LAYOUT.format(version=other, ours=ours))


def test_the_machine_state_index_out_of_range_is_refused(report):
    from esoservo.fmi_layer import saved_state
    model, version, r = report
    for s, (status, lines) in r["state_index"].items():
        assert status == "Error", (s, status)
        _one_line(lines, saved_state.BAD_STATE.format(state=s, states="")[:-1].rstrip())


def test_a_state_of_every_restorable_machine_state_restores_that_machine_state(report):
    """Where a restored instance is decides which calls it may make: doStep only in step mode,
    exitInitializationMode only in initialization mode, (setup and) enterInitializationMode
    only in instantiated."""
    model, version, r = report
    allowed = {"step": "doStep", "initialization": "exitInitializationMode",
               "instantiated": "enterInitializationMode", "terminated": None, "error": None}
    for name, (status, lines) in r["saved_in"].items():
        assert status == "OK", (name, status, lines)
    for name, out in r["machine"].items():
        assert out["deserialize"] == ["OK", []] and out["set"] == ["OK", []], (name, out)
        for probe_call in ("doStep", "exitInitializationMode", "enterInitializationMode"):
            status, lines = out[probe_call]
            if probe_call == allowed[name]:
                assert status == "OK", (name, probe_call, out)
            else:
                assert status == "Error", (name, probe_call, out)
                _one_line(lines, f"is not allowed in state {name}")
    assert set(r["machine"]) == set(allowed)


def test_the_noise_generators_index_at_its_limits(report, tmp_path_factory):
    from esoservo.fmi_layer import saved_state
    model, version, r = report
    if model != "DCMotor":
        pytest.skip("only DCMotor has a noise generator")
    words = saved_state.MT_WORDS
    for index in (0, words):
        assert r["generator"][str(index)] == ["OK", []], (index, r["generator"])
    for index in (-1, words + 1):
        status, lines = r["generator"][str(index)]
        assert status == "Error", (index, status)
        _one_line(lines, f"generator index {index} (0..{words})")
    # the original's draws are CPython's random.gauss, the ones after index 624 included,
    # and the copy restored at index 624 draws the same
    rng = random.Random(NOISE["noise_seed"])
    expected = [rng.gauss(0.0, NOISE["noise_std"]) for _ in r["noise"]]
    assert r["noise"] == pytest.approx(expected, rel=1e-9, abs=1e-15)
    assert r["restored_noise"] == r["noise"][r["saved_after_draws"]:]


if __name__ == "__main__":
    print(json.dumps(_probe(sys.argv[1], int(sys.argv[2]))))
