"""Every native FMU carries a binary for each platform of esoservo.base.cc.PLATFORMS (Linux
x86_64, Windows x86_64, Linux aarch64), and each binary is run, not only inspected: our own
FMI host (tests/c/platform_host.c, one source for dlopen and LoadLibrary, FMI 2.0 and 3.0)
is cross-compiled beside it and run on its platform (natively, under wine, under
qemu-aarch64), and what it prints is compared with the linux64 run's.

Bit for bit, or within a bound: the aarch64 binaries use glibc's libm like Linux x86_64 and
agree bit for bit (every printed step, every output). The Windows DLL takes tanh from msvcrt.dll
(wine's under wine; on Windows, Microsoft's) and sin, cos, exp, log, pow from mingw-w64's static
libmingwex, whose last bit differs from glibc's for some arguments (tanh(0.3) is 1 ulp apart).
Measured under wine, as the largest difference of an output over a run relative to that
output's largest magnitude (every output, every step): DCMotor at u = 2 V for 1 s 9.6e-17 (one
ulp of tau_friction at a few steps; theta_true equal); the closed loop with a sine reference,
noise and encoder for 0.5 s 9.3e-13 (in the ESO's disturbance estimate xhat3: the ulps are
amplified at each velocity reversal, where the friction's tanh(l2 omega), l2 = 700 s/rad, is
steep; it grows with the horizon: 2.8e-12 after 2 s); its 0.25 s continuation from a state
saved on linux64 1.4e-13, and from one saved under wine and continued on linux64 5.5e-13.
Tested: BOUND (the issue's 1e-12) on these runs. Statuses and every logged line are the same
bytes everywhere.

Each test skips with the reason when a platform's cross compiler or emulator is missing
(.ci/run installs them); the untrusted-input runs (names, values, states) are in the slow set.
"""
import os
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from esoservo import registry
from esoservo.base import cc
from esoservo.build.native import binary_name, build_all_native, native_path

HOST = Path(__file__).resolve().parent / "c" / "platform_host.c"
H = 2e-4                 # s, the communication step
MOTOR_STEPS = 5000       # 1 s
LOOP_STEPS = 2500        # 0.5 s
BOUND = 1e-12   # relative to the output's largest magnitude over the run (the docstring: measured)
MODELS = ("Trajectory", "DCMotor", "ESOController")   # the host's order
# what the host reads and writes of each model, by name (the value references come from the FMU)
OUTPUTS = {"Trajectory": ("x1d", "dx1d", "ddx1d"),
           "DCMotor": ("theta", "omega", "theta_true", "tau_friction"),
           "ESOController": ("u", "xhat1", "xhat2", "xhat3", "beta_hat", "z1", "mu")}
INPUTS = {"Trajectory": (), "DCMotor": ("u",), "ESOController": ("theta_meas", "x1d", "dx1d", "ddx1d")}
# a loop where every part matters: a sine reference, the noise generator and the encoder
SETTINGS = {"Trajectory": {"shape": 1, "amplitude": 0.5, "omega": 6.0},
            "DCMotor": {"noise_std": 2e-5, "noise_seed": 7, "encoder_counts": 100000},
            "ESOController": {}}
# untrusted values, each alone at initialization (a Real parameter, an Integer, a bound)
HOSTILE = {"Trajectory": {"amplitude": (float("nan"), float("inf")), "shape": (-1, 2 ** 31 - 1),
                          "duration": (-1.0, 0.0)},
           "DCMotor": {"m": (float("nan"), -1.0, -0.30000000000000004, 0.0, 1e308),   # 17 digits in a line
                       "noise_seed": (-2 ** 31,), "h_internal": (1e-300,),
                       "encoder_counts": (-5,)},
           "ESOController": {"Ts": (0.0, float("-inf")), "law": (-1, 99), "alpha": (float("nan"),),
                             "saturate": (2,), "u_min": (13.0,)}}


@pytest.fixture(scope="module")
def natives(tmp_path_factory):
    """Every native FMU with a binary for each platform whose compiler is installed."""
    folder = tmp_path_factory.mktemp("platforms")
    build_all_native(folder, (2, 3), list(cc.PLATFORMS), say=lambda line: None)
    return folder


def _platform(name):
    target = cc.platform(name)
    if not target.compiler():
        pytest.skip(f"{target.triple}-gcc not installed (apt-get install {target.package})")
    if target.runner and shutil.which(target.runner[0]) is None:
        pytest.skip(f"{target.runner[0]} not installed (apt-get install {target.emulator_package})")
    return target


class Runner:
    """The host compiled for one platform, run there on the extracted FMUs of one FMI version."""

    def __init__(self, target, natives, version, work):
        self.target, self.version, self.work = target, version, work
        work.mkdir(parents=True, exist_ok=True)
        self.exe = cc.compile_c([HOST], work / f"platform_host{'.exe' if target.system == 'windows' else ''}",
                                shared=False, target=target, libs=["-ldl"] if target.system == "linux" else [])
        from fmpy import read_model_description
        self.models = {}
        for model in MODELS:
            fmu = native_path(model, version, natives)
            with zipfile.ZipFile(fmu) as z:
                binary = binary_name(model, version, target)
                (work / Path(binary).name).write_bytes(z.read(binary))
            md = read_model_description(str(fmu))
            self.models[model] = {v.name: v for v in md.modelVariables}, md.guid

    def _settings(self, model, values):
        variables = self.models[model][0]
        letter = {"Real": "r", "Float64": "r", "Integer": "i", "Int32": "i", "Boolean": "b"}
        return ",".join(f"{letter[variables[n].type]}{variables[n].valueReference}={value!r}"
                        for n, value in values) or "-"

    def argv(self, mode, steps, file1="-", file2="-", settings=None):
        args = [str(self.version), ".", self.target.suffix, mode, str(steps), repr(H), file1, file2]
        for model in MODELS:
            variables, token = self.models[model]
            chosen = (settings or {}).get(model, SETTINGS[model])
            pairs = [(n, v) for n, vs in chosen.items() for v in (vs if isinstance(vs, tuple) else (vs,))]
            args += [token, self._settings(model, pairs),
                     ",".join(str(variables[n].valueReference) for n in OUTPUTS[model]) or "-",
                     ",".join(str(variables[n].valueReference) for n in INPUTS[model]) or "-"]
        return args

    def run(self, mode, steps, *files, settings=None, timeout=120) -> str:
        # into files, not pipes: wine's services, started by a first run, would inherit the
        # pipes and hold them open after the run (seen: runs of 3 s and hangs)
        out, err = self.work / "stdout.txt", self.work / "stderr.txt"
        with open(out, "wb") as stdout, open(err, "wb") as stderr:
            done = subprocess.run([*self.target.runner, str(self.exe), *self.argv(mode, steps, *files, settings=settings)],
                                  cwd=self.work, stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr,
                                  timeout=timeout, env=_wine(self.work.parent) if self.target.system == "windows" else None)
        assert done.returncode == 0, (self.target.name, mode, done.returncode, err.read_text(errors="replace")[-2000:])
        return out.read_bytes().decode("utf-8", errors="surrogateescape")


def _wine(folder):
    """The environment of our wine runs: a prefix of our own, quiet, without Mono and Gecko."""
    return dict(os.environ, WINEPREFIX=str(folder / "wineprefix"), WINEDEBUG="-all",
                WINEDLLOVERRIDES="mscoree,mshtml=")


@pytest.fixture(scope="module")
def runners(natives, tmp_path_factory):
    """runners(platform name, FMI version) -> Runner, compiled once."""
    made = {}
    work = tmp_path_factory.mktemp("hosts")
    wine = _wine(work)

    def get(name, version):
        if (name, version) not in made:
            made[name, version] = Runner(_platform(name), natives, version, work / f"{name}-{version}")
            if name == "x86_64-windows" and not (work / "wineprefix").is_dir():
                # the prefix made once, and one wineserver for the module's runs (detached: no
                # pipes to hold); a run then takes 0.2 s, not 3
                quiet = dict(stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                subprocess.run(["wineserver", "-p"], env=wine, **quiet)
                subprocess.run(["wine", "wineboot", "--init"], env=wine, timeout=300, **quiet)
        return made[name, version]
    yield get
    if (work / "wineprefix").is_dir():
        subprocess.run(["wineserver", "-k"], env=wine, capture_output=True)   # our prefix's only


def _numbers(text):
    """{(label, step): array of the printed values} of the host's number lines."""
    out = {}
    for line in text.splitlines():
        words = line.split()
        if words and words[0] in MODELS:
            out[words[0], int(words[1])] = np.array([float(w) for w in words[2:]])
    return out


def _relative_difference(reference, other):
    """The largest difference of each output over a run, relative to that output's largest
    magnitude (one number for the run)."""
    assert reference.keys() == other.keys() and reference
    worst = 0.0
    for label in {k[0] for k in reference}:
        a = np.array([reference[k] for k in sorted(reference) if k[0] == label])
        b = np.array([other[k] for k in sorted(other) if k[0] == label])
        scale = np.maximum(np.max(np.abs(a), axis=0), np.finfo(float).tiny)
        worst = max(worst, float(np.max(np.abs(a - b) / scale)))
    return worst


OTHERS = ("x86_64-windows", "aarch64-linux")
VERSIONS = (2, 3)


@pytest.mark.parametrize("version", VERSIONS)
def test_the_linux64_host_is_an_fmi_host_like_fmpy(runners, natives, version):
    """The host itself is checked against FMPy: DCMotor at u = 2 V for 1 s, the same numbers."""
    from fmpy import simulate_fmu
    host = _numbers(runners("x86_64-linux", version).run("motor", MOTOR_STEPS))
    inputs = np.array([(0.0, 2.0), (1.0, 2.0)], dtype=[("time", float), ("u", float)])
    fmpy_run = simulate_fmu(str(native_path("DCMotor", version, natives)), stop_time=1.0, step_size=H,
                            output_interval=H, input=inputs, output=list(OUTPUTS["DCMotor"]),
                            start_values=SETTINGS["DCMotor"])
    for (label, k), values in host.items():
        row = fmpy_run[int(np.argmin(np.abs(fmpy_run["time"] - k * H)))]
        assert row["time"] == pytest.approx(k * H, abs=1e-12)
        assert list(values[1:]) == [row[n] for n in OUTPUTS["DCMotor"]], (label, k)
    assert host["DCMotor", MOTOR_STEPS][3] > 0.1            # theta_true (rad): it turned


def _compare(reference, other, name, bound):
    """Bit for bit on aarch64 (the same text); within `bound` elsewhere; the difference."""
    difference = _relative_difference(_numbers(reference), _numbers(other))
    if name == "aarch64-linux":
        assert other == reference, (name, difference)
    assert difference <= bound, (name, difference)
    return difference


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", OTHERS)
def test_dcmotor_at_2V_for_1s_agrees_with_linux64(runners, name, version):
    reference = runners("x86_64-linux", version).run("motor", MOTOR_STEPS)
    other = runners(name, version).run("motor", MOTOR_STEPS)
    _compare(reference, other, name, BOUND)
    theta = {p: _numbers(t)["DCMotor", MOTOR_STEPS][3] for p, t in (("linux64", reference), (name, other))}
    assert abs(theta[name] - theta["linux64"]) <= 1e-12 * abs(theta["linux64"]), theta   # the issue's


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", OTHERS)
def test_the_closed_loop_of_the_three_agrees_with_linux64(runners, name, version):
    reference = runners("x86_64-linux", version).run("loop", LOOP_STEPS)
    difference = _compare(reference, runners(name, version).run("loop", LOOP_STEPS), name, BOUND)
    if name == "x86_64-windows":
        assert difference > 0.0      # as the docstring says: not bit for bit (else say so there)
    u = np.array([v[1] for (label, _), v in _numbers(reference).items() if label == "ESOController"])
    assert np.max(np.abs(u)) > 0.1                            # V: the controller worked


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", OTHERS)
def test_a_state_saved_on_linux64_continues_alike_on_the_other_platforms(runners, name, version):
    """linux64 runs the loop, serializes the three FMU states and runs on; the other platform
    restores those bytes into fresh instances and runs on: the same continuation. And a state
    the other platform saved continues on linux64 as there."""
    linux, other = runners("x86_64-linux", version), runners(name, version)
    continued = linux.run("save", LOOP_STEPS // 2, "states.bin").split("saved\n", 1)[1]
    shutil.copy(linux.work / "states.bin", other.work / "states.bin")
    restored = other.run("restore", LOOP_STEPS // 2, "states.bin").split("saved\n", 1)[1]
    _compare(continued, restored, name, BOUND)
    theirs = other.run("save", LOOP_STEPS // 2, "mine.bin").split("saved\n", 1)[1]
    shutil.copy(other.work / "mine.bin", linux.work / "theirs.bin")
    back = linux.run("restore", LOOP_STEPS // 2, "theirs.bin").split("saved\n", 1)[1]
    _compare(theirs, back, name, BOUND)


# ---- what each binary needs and exports -----------------------------------------------------
def _pe(path):
    text = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(path)], capture_output=True, text=True,
                          check=True).stdout
    imports = {line.split(":", 1)[1].strip().lower() for line in text.splitlines() if "DLL Name:" in line}
    table = text.split("[Ordinal/Name Pointer] Table", 1)[-1].split("\n\n", 1)[0]
    return {line.split()[-1] for line in table.splitlines()[1:] if line.strip()}, imports


def _elf(path):
    dynamic = subprocess.run(["readelf", "-d", "-W", str(path)], capture_output=True, text=True, check=True).stdout
    needed = {line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line}
    symbols = subprocess.run(["readelf", "--dyn-syms", "-W", str(path)], capture_output=True, text=True,
                             check=True).stdout
    exports = {w[-1] for w in map(str.split, symbols.splitlines())
               if len(w) >= 8 and w[4] == "GLOBAL" and w[6] != "UND" and w[3] == "FUNC"}
    return exports, needed


@pytest.mark.parametrize("name", list(cc.PLATFORMS))
def test_each_binary_needs_only_the_c_runtime_and_exports_only_fmi(natives, tmp_path, name):
    from esoservo.fmi_layer import rules
    target = cc.platform(name)
    if not target.compiler():
        pytest.skip(f"{target.triple}-gcc not installed (apt-get install {target.package})")
    if target.system == "windows" and shutil.which("x86_64-w64-mingw32-objdump") is None:
        pytest.skip("x86_64-w64-mingw32-objdump not installed (apt-get install binutils-mingw-w64-x86-64)")
    for model, spec in registry.MODELS.items():
        for version in spec.fmi_versions:
            binary = tmp_path / f"{model}{version}{target.suffix}"
            with zipfile.ZipFile(native_path(model, version, natives)) as z:
                binary.write_bytes(z.read(binary_name(model, version, target)))
            exports, needs = (_pe if target.system == "windows" else _elf)(binary)
            assert set(rules.CALLS[version]) <= exports, sorted(set(rules.CALLS[version]) - exports)
            assert all(e.startswith(f"fmi{version}") for e in exports), sorted(exports)
            if target.system == "windows":   # no libgcc_s / libwinpthread DLL: the C runtime only
                assert needs <= {"kernel32.dll", "msvcrt.dll"} or all(
                    n == "kernel32.dll" or n.startswith("api-ms-win-crt") for n in needs), needs
            else:
                assert needs == {"libc.so.6", "libm.so.6"}, (name, needs)


def test_every_fmu_is_valid_with_a_folder_per_platform(natives):
    """fmpy validate is clean, and the binaries are exactly the platforms built, each in the
    folder of its FMI version and with the model identifier's name."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu
    built = [p for p in cc.PLATFORMS.values() if p.compiler()]
    for model, spec in registry.MODELS.items():
        for version in spec.fmi_versions:
            fmu = native_path(model, version, natives)
            assert validate_fmu(str(fmu)) == [], fmu
            identifier = read_model_description(str(fmu)).coSimulation.modelIdentifier
            with zipfile.ZipFile(fmu) as z:
                binaries = {n for n in z.namelist() if n.startswith("binaries/")}
            assert binaries == {binary_name(identifier, version, p) for p in built}, (fmu, sorted(binaries))
    folders = {v: {p.folder(v) for p in cc.PLATFORMS.values()} for v in VERSIONS}
    assert folders == {2: {"linux64", "win64", "aarch64-linux"},
                       3: {"x86_64-linux", "x86_64-windows", "aarch64-linux"}}


def test_a_build_without_a_cross_compiler_names_its_package(tmp_path, monkeypatch):
    """The FMU is still written, for the platforms that could be built."""
    which = shutil.which
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None if "mingw" in name else which(name, *a, **k))
    lines = []
    (fmu,) = [f for f in build_all_native(tmp_path / "out", (2,), ["win64", "linux64"], say=lines.append)
              if f.name == "Trajectory.fmu"]
    assert lines == ["no x86_64-windows binaries: x86_64-w64-mingw32-gcc not found "
                     "(Debian/Ubuntu: apt-get install gcc-mingw-w64-x86-64)"]
    with zipfile.ZipFile(fmu) as z:
        assert [n for n in z.namelist() if n.startswith("binaries/")] == ["binaries/linux64/Trajectory.so"]


def test_an_unknown_platform_is_one_line_listing_the_accepted(capsys):
    from esoservo.cli import main
    with pytest.raises(SystemExit) as exit_:
        main(["build", "--platforms", "linux64,amiga"])
    assert exit_.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.endswith("unknown platform 'amiga'; accepted: x86_64-linux or linux64, "
                          "x86_64-windows or win64, aarch64-linux"), error


# ---- untrusted input on every platform (slow) --------------------------------------------------
def _hostile(runner, model):
    return runner.run(f"hostile-{model}", 1, settings={**SETTINGS, model: HOSTILE[model]})


@pytest.mark.slow
@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", OTHERS)
def test_untrusted_names_and_values_are_answered_alike_on_every_platform(runners, name, version):
    for model in MODELS:
        reference = _hostile(runners("x86_64-linux", version), model)
        # refused where they must be, each with its line: the unusable names (NULL, empty,
        # blank, not UTF-8 twice), values at initialization, bad inputs, illegal steps
        assert reference.count(" -> NULL\n") == 5, reference
        assert reference.count("exit initialization -> 3\n") >= 2, reference
        assert reference.count("step 2\n") == 3 * len(INPUTS[model]), reference
        assert reference.count("\nstep 3\n") == 5, reference
        assert reference.count(" logStatusError: ") >= 13, reference
        assert _hostile(runners(name, version), model) == reference, (name, model)


@pytest.mark.slow
@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", OTHERS)
def test_damaged_states_are_refused_alike_on_every_platform(runners, name, version):
    """test_saved_states' mutations of a real state (every 29th byte flipped or cut, fields
    changed with the checksum made right): Error, the instance unchanged, the same lines."""
    from test_saved_states import _mutations
    linux, other = runners("x86_64-linux", version), runners(name, version)
    linux.run("save", 50, "real.bin")
    data = (linux.work / "real.bin").read_bytes()
    states, at = {}, 0
    for model in MODELS:
        (size,) = struct.unpack_from("<I", data, at)
        states[model] = data[at + 4:at + 4 + size]
        at += 4 + size
    for model in MODELS:
        mutations = _mutations(states[model], model, every=29)
        blob = b"".join(struct.pack("<I", len(m)) + m for m in mutations)
        for runner in (linux, other):
            (runner.work / "mutations.bin").write_bytes(blob)
        reference = _answers(linux.run(f"mutate-{model}", 50, "-", "mutations.bin"))
        answers = [line for line in reference if line.startswith("mutation ")]
        assert len(answers) == len(mutations)
        assert all(line.endswith("-> 3, unchanged 1") for line in answers), reference[-20:]
        assert _answers(other.run(f"mutate-{model}", 50, "-", "mutations.bin")) == reference, (name, model)


def _answers(text):
    """The host's lines but its numbers (those of the loop before: within BOUND on Windows, not equal)."""
    return [line for line in text.splitlines() if line.split(" ", 1)[0] not in MODELS]


@pytest.mark.parametrize("version, kept", [(2, "linux64"), (3, "x86_64-linux")])
def test_the_python_builds_keep_only_the_binary_behind_our_c_layer(tmp_path, version, kept):
    """pythonfmu's own Windows (or other) libraries would apply none of our rules: left out;
    Windows and aarch64 hosts take the native builds."""
    from esoservo.build.wrapper import without_windows_binary
    fmu = tmp_path / "X.fmu"
    others = ["binaries/win64/X.dll", "binaries/x86_64-windows/X.dll", "binaries/darwin64/X.dylib",
              "binaries/aarch64-linux/X.so", "binaries/linux64/X.so" if version == 3 else "binaries/x86_64-linux/X.so"]
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", f'<fmiModelDescription fmiVersion="{version}.0"/>')
        for name in [f"binaries/{kept}/X.so", f"binaries/{kept}/X_pythonfmu.so", "resources/x.txt", *others]:
            z.writestr(name, b"x")
    without_windows_binary(fmu)
    with zipfile.ZipFile(fmu) as z:
        assert sorted(z.namelist()) == sorted(["modelDescription.xml", f"binaries/{kept}/X.so",
                                               f"binaries/{kept}/X_pythonfmu.so", "resources/x.txt"])


@pytest.mark.parametrize("given, asked", [([], list(cc.PLATFORMS)), (["--platforms", "win64,aarch64-linux"],
                                                                     ["x86_64-windows", "aarch64-linux"])])
def test_esoservo_build_asks_for_every_platform_unless_told(tmp_path, monkeypatch, given, asked):
    """The command's wiring, through the build stamps (esoservo/build/stamp.py) to each native
    FMU's builder (the builds themselves are stood in for: tested above), every compiler taken
    as installed."""
    from esoservo.build import stamp
    from esoservo.cli import main
    seen = {}

    def compile_(fmu, kind, platforms):
        seen[fmu] = platforms
        fmu.parent.mkdir(parents=True, exist_ok=True)
        fmu.write_bytes(fmu.name.encode())
        return fmu
    monkeypatch.setattr(stamp, "_compile", compile_)
    monkeypatch.setattr(cc, "available", lambda platforms: (list(platforms), []))
    assert main(["build", "--out", str(tmp_path), "--fmi", "2", *given]) in (0, None)
    native = {f: p for f, p in seen.items() if f.parent.name == "native"}
    assert len(native) == 3 and set(native.values()) == {tuple(sorted(asked))}
    assert [p for f, p in seen.items() if f not in native] == [(), (), ()]   # the Python builds
