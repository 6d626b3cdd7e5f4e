"""Native (non-Python) FMI hosts run pythonfmu FMUs made loadable by
esoservo.build.wrapper.make_native_loadable (a forwarding wrapper as <id>.so, pythonfmu's
library unmodified next to it), and Python hosts still do.

Hosts: (a) a small C host compiled here that dlopens the FMU with RTLD_LOCAL,
(b) Ecos' C++ command-line host `ecos` (pip ecospy; needs Debian's libtbb12),
(c) libcosimpy (libcosim, steps FMUs on worker threads). Every host runs in a
subprocess so that a crash shows up as a signal, not as a dead pytest.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from esoservo.base.cc import compiler

from engines import clean_env, ecos_exe_or_skip, probe_ssd, read_ecos_csv
from probes import build_table_probe

from esoservo.build import wrapper as native

DATA = Path(__file__).resolve().parent / "data"   # the probe model and the C host, as files

MODEL_SOURCE = (DATA / "native_probe_gain.py").read_text()

# The same probe without numpy, like our own FMUs, whose physics uses math only.
PLAIN_SOURCE = (MODEL_SOURCE.replace("import numpy as np\n", "")
                .replace("float(np.multiply(self.k, self.u))", "self.k * self.u")
                .replace("NativeProbeGain", "NativeProbePlain"))
assert "numpy" not in PLAIN_SOURCE.split("class")[0]

# The probe again, on our TableSlave (as our FMUs are), numpy included, the variables in
# the order the C host expects: k=0, mode=1, u=2, y=3.
TABLE_SOURCE = '''"""NativeProbeTable: y = k*u on esoservo.fmi_layer.slave.TableSlave, with numpy."""
import numpy as np
from fmi_layer.slave import TableSlave
from fmi_layer.variables import Variable as V


class _Model:
    y = 0.0


class _Interface:
    VARIABLES = (V("k", "parameter", 2.0, "1", "gain"),
                 V("mode", "parameter", 0, "", "0 ok, 1 discard, 2 raise", type="Integer"),
                 V("u", "input", 0.0, "1", "input"),
                 V("y", "output", 0.0, "1", "k*u"))

    @staticmethod
    def check(v):
        return []

    @staticmethod
    def create(v):
        return _Model()

    @staticmethod
    def advance(model, v, t, dt):
        if v.mode == 1 and t > 0.25:
            return "discard requested"
        if v.mode == 2 and t > 0.25:
            raise RuntimeError("probe failure requested")
        model.y = float(np.multiply(v.k, v.u))

    @staticmethod
    def outputs(model):
        return {"y": model.y}


class NativeProbeTable(TableSlave):
    INTERFACE = _Interface
'''

HOST_SOURCE = (DATA / "native_host.c").read_text()

TIMEOUT = 60


def _tools_or_skip():
    if not (native.find_tool("gcc") or native.find_tool("cc")):
        pytest.skip("no C compiler (gcc) on this machine")
    if not native.find_tool("readelf"):
        pytest.skip("readelf (binutils) not installed")


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    _tools_or_skip()
    from pythonfmu import FmuBuilder
    d = tmp_path_factory.mktemp("native")
    script = d / "native_probe_gain.py"
    script.write_text(MODEL_SOURCE)
    raw = Path(FmuBuilder.build_FMU(script, dest=d / "raw"))
    sys.modules.pop("native_probe_gain", None)
    fmu = d / "NativeProbeGain.fmu"
    shutil.copy(raw, fmu)
    native.make_native_loadable(fmu, compiler())
    unpacked = d / "unpacked"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(unpacked)
    guid = _guid(unpacked / "modelDescription.xml")
    return {"dir": d, "raw": raw, "fmu": fmu, "unpacked": unpacked, "guid": guid}


def _wrapped_probe(folder: Path, module: str, source: str, table_slave=False) -> dict:
    """Build the probe `source` (script `module`.py) into folder, make it native-loadable, unpack it."""
    from pythonfmu import FmuBuilder
    folder.mkdir()
    script = folder / f"{module}.py"
    script.write_text(source)
    fmu = (build_table_probe(script, dest=folder) if table_slave
           else Path(FmuBuilder.build_FMU(script, dest=folder)))
    sys.modules.pop(module, None)
    native.make_native_loadable(fmu, compiler())
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(folder / "unpacked")
    return {"unpacked": folder / "unpacked", "guid": _guid(folder / "unpacked" / "modelDescription.xml")}


@pytest.fixture(scope="module")
def table_probe(work):
    """The numpy probe on our TableSlave."""
    return _wrapped_probe(work["dir"] / "table", "native_probe_table", TABLE_SOURCE,
                          table_slave=True)


@pytest.fixture(scope="module")
def plain_probe(work):
    """The numpy-free probe."""
    return _wrapped_probe(work["dir"] / "plain", "native_probe_plain", PLAIN_SOURCE)


def _guid(md: Path) -> str:
    from xml.etree import ElementTree
    return ElementTree.parse(md).getroot().get("guid")


@pytest.fixture(scope="module")
def c_host(work):
    src = work["dir"] / "native_host.c"
    src.write_text(HOST_SOURCE)
    exe = work["dir"] / "native_host"
    from esoservo.base import cc
    return cc.compile_c([src], exe, shared=False, libs=["-ldl", "-lpthread"])


def _run(cmd, cwd=None, env=None):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env or clean_env(),
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode >= 0, (f"host killed by {signal.Signals(-r.returncode).name}\n"
                               f"stdout:\n{r.stdout}\nstderr:\n{r.stderr}")
    return r


def _ys(out: str) -> list[float]:
    return [float(line.split("y=")[1]) for line in out.splitlines() if line.startswith("t=")]


# ---------------------------------------------------------------- the post-processing

def test_wrapper_forwards_to_unmodified_original(work):
    info = native.native_info(work["fmu"])
    mid = info["model_identifier"]
    assert f"binaries/linux64/{native.original_name(mid)}" in info["files"]
    # no libpython anywhere: Python hosts keep their own, native hosts get it at run time
    assert not any(n.startswith("libpython") for n in info["needed"] + info["original_needed"])
    with zipfile.ZipFile(work["raw"]) as a, zipfile.ZipFile(work["fmu"]) as b:
        assert a.read(f"binaries/linux64/{mid}.so") == b.read(f"binaries/linux64/{native.original_name(mid)}")


def test_wrapper_exports_every_fmi2_function(work):
    nm = native.find_tool("nm")
    if not nm:
        pytest.skip("nm (binutils) not installed")
    out = subprocess.run([nm, "-D", "--defined-only", work["unpacked"] / "binaries/linux64/NativeProbeGain.so"],
                         capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines()}
    original = subprocess.run([nm, "-D", "--defined-only",
                               work["unpacked"] / "binaries/linux64/NativeProbeGain_pythonfmu.so"],
                              capture_output=True, text=True, check=True).stdout
    fmi2 = {line.split()[-1] for line in original.splitlines() if line.split()[-1].startswith("fmi2")}
    assert len(fmi2) == 34 and fmi2 <= exported
    assert "finalizePythonInterpreter" in exported     # fmi_layer/slave.py looks it up


def test_idempotent_and_windows_untouched(work, tmp_path):
    again = tmp_path / "again.fmu"
    shutil.copy(work["fmu"], again)
    native.make_native_loadable(again, compiler())
    assert hashlib.sha256(again.read_bytes()).digest() == hashlib.sha256(work["fmu"].read_bytes()).digest()
    with zipfile.ZipFile(work["raw"]) as a, zipfile.ZipFile(work["fmu"]) as b:
        assert a.read("binaries/win64/NativeProbeGain.dll") == b.read("binaries/win64/NativeProbeGain.dll")
        untouched = [n for n in a.namelist() if n != "binaries/linux64/NativeProbeGain.so"]
        assert all(a.read(n) == b.read(n) for n in untouched)
        assert set(b.namelist()) == set(a.namelist()) | {"binaries/linux64/NativeProbeGain_pythonfmu.so"}


def test_missing_compiler_raises_clear_error(work, tmp_path, monkeypatch):
    from esoservo.base import cc
    copy = tmp_path / "x.fmu"
    shutil.copy(work["raw"], copy)
    with pytest.raises(native.NativeToolMissing, match="gcc"):
        native.make_native_loadable(copy, None)
    monkeypatch.setenv("CC", "no-such-compiler-here")
    with pytest.raises(cc.CompilerError, match="CC is 'no-such-compiler-here'"):
        cc.compiler()
    assert zipfile.ZipFile(copy).read("binaries/linux64/NativeProbeGain.so") == \
        zipfile.ZipFile(work["raw"]).read("binaries/linux64/NativeProbeGain.so")   # untouched


# ---------------------------------------------------------------- (a) C host, RTLD_LOCAL

def _c(c_host, work, k, mode, steps, *extra, env=None):
    return _run([c_host, work["unpacked"], "NativeProbeGain", work["guid"], k, mode, steps, *extra], env=env)


def test_c_host_rtld_local_worker_thread(c_host, work):
    r = _c(c_host, work, 3, 0, 4, "thread")
    assert r.returncode == 0, r.stdout + r.stderr
    assert _ys(r.stdout) == [3.0, 6.0, 9.0, 12.0]      # y = k*u, u = 1 + step


def test_c_host_rtld_local_main_thread(c_host, plain_probe):
    # a model without numpy (as ours are), called from the host's main thread; run a few
    # times because the failure below shows at process exit
    for _ in range(3):
        r = _run([c_host, plain_probe["unpacked"], "NativeProbePlain", plain_probe["guid"], 3, 0, 4])
        assert r.returncode == 0, r.stdout + r.stderr
        assert _ys(r.stdout) == [3.0, 6.0, 9.0, 12.0]


def test_c_host_main_thread_with_numpy_in_a_table_slave(c_host, table_probe):
    # TableSlave registers pythonfmu's state reset as an exit handler too (through the
    # wrapper's finalizePythonInterpreter forwarder): running it twice is harmless
    for _ in range(3):
        r = _run([c_host, table_probe["unpacked"], "NativeProbeTable", table_probe["guid"], 3, 0, 4])
        assert r.returncode == 0, r.stdout + r.stderr
        assert _ys(r.stdout) == [3.0, 6.0, 9.0, 12.0]


def test_c_host_main_thread_with_numpy_in_the_model(c_host, work):
    # a raw pythonfmu model: pythonfmu 0.7.0 resets its already destroyed static Python-state
    # pointer from an ELF destructor at exit (heap corruption, an abort with numpy loaded);
    # the wrapper registers that reset as an exit handler, which runs before the destruction
    for _ in range(5):
        r = _run([c_host, work["unpacked"], "NativeProbeGain", work["guid"], 3, 0, 4])
        assert _ys(r.stdout) == [3.0, 6.0, 9.0, 12.0]
        assert r.returncode == 0, r.stdout + r.stderr


def test_c_host_standard_library_is_not_shadowed_by_a_site_folder(c_host, work, tmp_path):
    # a folder the embedded Python searches (a venv's site-packages, extra_pythonpath) holding a
    # module named like one of the standard library's (the old `typing` backport that
    # universalmutator's comby installs crashed every native host): the standard library's wins
    shadow = tmp_path / "shadowing site"
    shadow.mkdir()
    (shadow / "typing.py").write_text("raise ImportError('the shadowing typing.py was imported')\n")
    fmu = tmp_path / "NativeProbeGain.fmu"
    shutil.copy(work["raw"], fmu)
    native.make_native_loadable(fmu, compiler(), extra_pythonpath=[shadow])
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path / "unpacked")
    r = _run([c_host, tmp_path / "unpacked", "NativeProbeGain", work["guid"], 3, 0, 4])
    assert r.returncode == 0 and "shadowing" not in r.stdout + r.stderr, r.stdout + r.stderr
    assert _ys(r.stdout) == [3.0, 6.0, 9.0, 12.0]


@pytest.mark.parametrize("mode,expected", [(1, "status fmi2DoStep 2"),   # False -> fmi2Discard
                                           (2, "status fmi2DoStep 4")])  # raise -> fmi2Fatal
def test_c_host_failing_step_is_reported(c_host, work, mode, expected):
    r = _c(c_host, work, 3, mode, 6, "thread")
    assert r.returncode == 3, r.stdout + r.stderr
    assert expected in r.stdout
    assert _ys(r.stdout) == [3.0, 6.0, 9.0]          # steps before t > 0.25 went through
    if mode == 2:
        assert "probe failure requested" in r.stdout   # the Python exception reaches the FMI logger


@pytest.mark.parametrize("thread", ["thread", "main"])
def test_c_host_calls_after_a_python_exception_are_refused(c_host, work, thread):
    # pythonfmu has released the Python instance when it returns fmi2Fatal; a call after
    # that must not reach it, and fmi2FreeInstance must not free it a second time
    env = clean_env()
    env["NATIVE_HOST_TERMINATE_ON_ERROR"] = "1"
    r = _c(c_host, work, 3, 2, 6, thread, env=env)
    assert r.returncode == 3, r.stdout + r.stderr
    assert "status fmi2DoStep 4" in r.stdout and "late fmi2Terminate 3" in r.stdout
    assert ("fmi2Terminate refused: this instance returned fmi2Fatal from fmi2DoStep" in r.stdout)
    assert "exit 3" in r.stdout


@pytest.mark.parametrize("name", ["100%s%n%s", "Prüfung \"ω\" 'a b'"])
def test_c_host_odd_folder_and_instance_name(c_host, work, tmp_path, name):
    # a native host that formats the FMU's messages (printf-style, as FMI 2.0 allows) and
    # an extraction folder with spaces and non-ASCII letters, in its URI unencoded
    folder = tmp_path / "tëst dir ü"
    shutil.copytree(work["unpacked"], folder)
    env = clean_env()
    env["NATIVE_HOST_INSTANCE_NAME"] = name
    r = _run([c_host, folder, "NativeProbeGain", work["guid"], 3, 0, 4], env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert _ys(r.stdout) == [3.0, 6.0, 9.0, 12.0]
    env["NATIVE_HOST_TERMINATE_ON_ERROR"] = "1"             # a logged line carrying the name
    r = _run([c_host, folder, "NativeProbeGain", work["guid"], 3, 2, 6], env=env)
    assert r.returncode == 3, r.stdout + r.stderr
    assert f"{name}: fmi2Terminate refused: this instance returned fmi2Fatal" in r.stdout


def test_c_host_missing_libpython_fails_cleanly(c_host, work, tmp_path):
    """An importing machine without the libpython the FMU needs: our message, no crash."""
    import dataclasses
    broken = tmp_path / "broken.fmu"
    shutil.copy(work["raw"], broken)
    facts = dataclasses.replace(native.python_facts(), version="3.99", libpython_soname="libpython3.99.so.1.0",
                                libpython_path=str(tmp_path / "gone/libpython3.99.so.1.0"))
    native.make_native_loadable(broken, compiler(), facts=facts)
    with zipfile.ZipFile(broken) as zf:
        zf.extractall(tmp_path / "broken")
    r = _run([c_host, tmp_path / "broken", "NativeProbeGain", work["guid"], 3, 0, 2, "thread"])
    assert r.returncode == 2 and "instantiate failed" in r.stdout, r.stdout + r.stderr
    log = [line for line in r.stdout.splitlines() if line.startswith("log [logStatusError] status=3:")]
    assert len(log) == 1, r.stdout
    assert "needs Python 3.99's shared library libpython3.99.so.1.0, which was not found" in log[0]
    assert "apt-get install libpython3.99" in log[0] and "LD_LIBRARY_PATH" in log[0]
    assert "PYTHONHOME" in log[0]


def _moved_libpython_fmu(work, tmp_path):
    """The probe as built on a machine whose libpython is not where this one's is."""
    import dataclasses
    fmu = tmp_path / "moved.fmu"
    shutil.copy(work["raw"], fmu)
    facts = native.python_facts()
    native.make_native_loadable(fmu, compiler(), facts=dataclasses.replace(
        facts, libpython_path=str(tmp_path / "elsewhere" / facts.libpython_soname)))
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path / "moved")
    return tmp_path / "moved"


def test_c_host_finds_libpython_on_ld_library_path(c_host, work, tmp_path):
    facts = native.python_facts()
    env = clean_env()
    env["LD_LIBRARY_PATH"] = str(Path(facts.libpython_path).parent)
    env["PYTHONFMU_NATIVE_VERBOSE"] = "1"
    r = _run([c_host, _moved_libpython_fmu(work, tmp_path), "NativeProbeGain", work["guid"], 3, 0, 2,
              "thread"], env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert _ys(r.stdout) == [3.0, 6.0]
    assert f"loaded {facts.libpython_path} globally" in r.stderr, r.stderr


def test_c_host_finds_the_systems_libpython(c_host, work, tmp_path):
    soname = native.python_facts().libpython_soname
    cache = subprocess.run(["/sbin/ldconfig", "-p"], capture_output=True, text=True).stdout
    system = [line.split("=>")[-1].strip() for line in cache.splitlines() if line.strip().startswith(soname + " ")]
    if not system:
        pytest.skip(f"no {soname} known to ldconfig")
    env = clean_env()
    env["PYTHONFMU_NATIVE_VERBOSE"] = "1"
    r = _run([c_host, _moved_libpython_fmu(work, tmp_path), "NativeProbeGain", work["guid"], 3, 0, 2,
              "thread"], env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert _ys(r.stdout) == [3.0, 6.0]
    assert f"loaded {system[0]} globally; PYTHONHOME left unset" in r.stderr, r.stderr


def test_ecos_cli_missing_libpython_does_not_crash(work, tmp_path):
    import dataclasses
    exe = ecos_exe_or_skip()
    broken = tmp_path / "NativeProbeGain.fmu"
    shutil.copy(work["raw"], broken)
    native.make_native_loadable(broken, compiler(), facts=dataclasses.replace(
        native.python_facts(), version="3.99", libpython_soname="libpython3.99.so.1.0",
        libpython_path=str(tmp_path / "gone/libpython3.99.so.1.0")))
    r = _run([exe, "simulate", "--path", broken, "--stepSize", "0.1", "--stopTime", "1", "--noParallel"],
             cwd=tmp_path)
    # ecos 0.7.2 shows no FMU log and goes on with the missing instance; stderr says why
    assert "pythonfmu-native: this FMU runs Python code and needs Python 3.99's shared library" in r.stderr


def test_c_host_missing_stdlib_fails_cleanly(c_host, work, tmp_path):
    """PYTHONHOME pointing nowhere: Python could not start; refused with our message."""
    env = clean_env()
    env["PYTHONHOME"] = str(tmp_path / "no-python-here")
    r = _c(c_host, work, 3, 0, 2, "thread", env=env)
    assert r.returncode == 2 and "instantiate failed" in r.stdout, r.stdout + r.stderr
    assert f"PYTHONHOME={tmp_path / 'no-python-here'} has no standard library of Python" in r.stdout


def test_c_host_stdlib_missing_behind_the_wrappers_back(c_host, work, tmp_path):
    """A PYTHONHOME with lib/python3.X/os.py but nothing else: CPython itself aborts,
    with its reason printed (Py_Initialize cannot fail softly); never a SIGSEGV."""
    home = tmp_path / "fake-home"
    ver = native.python_facts().version
    (home / "lib" / f"python{ver}").mkdir(parents=True)
    (home / "lib" / f"python{ver}" / "os.py").write_text("")
    env = clean_env()
    env["PYTHONHOME"] = str(home)
    r = subprocess.run([str(c_host), str(work["unpacked"]), "NativeProbeGain", work["guid"], "3", "0", "2",
                        "thread"], env=env, capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode != -signal.SIGSEGV
    assert r.returncode == 0 or "Fatal Python error" in r.stderr, r.stdout + r.stderr


# ---------------------------------------------------------------- the Python host still works

def test_fmpy_still_runs_patched_fmu(work):
    code = textwrap.dedent(f"""
        from fmpy import simulate_fmu
        r = simulate_fmu({str(work["fmu"])!r}, stop_time=0.5, output_interval=0.1,
                         start_values={{"k": 3.0, "u": 2.0}})
        print("Y", r["y"][-1])
        with open("/proc/self/maps") as f:
            print("LIBPYTHON", len({{line.split()[-1] for line in f if "libpython" in line}}))
    """)
    r = _run([sys.executable, "-c", code])
    assert r.returncode == 0, r.stderr
    assert "Y 6.0" in r.stdout
    assert "LIBPYTHON 1" in r.stdout or "LIBPYTHON 0" in r.stdout   # the host's own, nothing added
    assert "pythonfmu-native" not in r.stderr   # Python host: the wrapper stays quiet


@pytest.fixture(scope="session")
def static_python(tmp_path_factory):
    """A venv with fmpy on Debian's python3.11, which is linked statically (no libpython). When
    this run's Python is a 3.11 too, the venv sees this run's fmpy (its site-packages folders
    after the venv's own, by a .pth file: the same ABI for their compiled modules) instead of
    pip installing the same files again (10-17 s of the default set)."""
    exe = Path("/usr/bin/python3.11")
    if not exe.is_file():
        pytest.skip("no /usr/bin/python3.11 (Debian's statically linked Python)")
    ldd = subprocess.run(["ldd", str(exe)], capture_output=True, text=True).stdout
    if "libpython" in ldd:
        pytest.skip(f"{exe} links libpython: not the static case")
    venv = tmp_path_factory.mktemp("static_python_venv")
    py = venv / "bin/python"
    ours = [p for p in sys.path if Path(p).name == "site-packages"]
    share = sys.version_info[:2] == (3, 11) and ours
    try:
        subprocess.run([exe, "-m", "venv", *(["--without-pip"] if share else []), venv], check=True,
                       capture_output=True, timeout=120)
        if share:
            own = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                 check=True, capture_output=True, text=True, timeout=60).stdout.strip()
            Path(own, "fmpy_of_this_run.pth").write_text("".join(f"{p}\n" for p in ours))
        else:
            subprocess.run([py, "-m", "pip", "install", "-q", "fmpy"], check=True, capture_output=True,
                           timeout=300)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as e:
        pytest.skip(f"cannot make a venv with fmpy on {exe}: {e}")
    return py


def test_static_python_host_runs_wrapped_fmu_without_a_second_libpython(work, static_python):
    code = textwrap.dedent(f"""
        from fmpy import simulate_fmu
        r = simulate_fmu({str(work["fmu"])!r}, stop_time=0.5, output_interval=0.1,
                         start_values={{"k": 3.0, "u": 2.0}})
        print("Y", r["y"][-1])
        with open("/proc/self/maps") as f:   # (fmpy has removed the extracted files: " (deleted)")
            libs = {{line.split(None, 5)[-1].strip() for line in f if ".so" in line}}
        print("FMU", any("NativeProbeGain_pythonfmu.so" in p for p in libs))
        print("LIBPYTHON", sorted(p for p in libs if "libpython" in p))
    """)
    r = _run([static_python, "-c", code])
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Y 6.0" in r.stdout
    assert "FMU True" in r.stdout                 # the original was loaded in this process
    assert "LIBPYTHON []" in r.stdout, r.stdout   # ... against the executable's own Python


# ---------------------------------------------------------------- (b) Ecos' ecos command line



def _ssp(work, mode: int) -> Path:
    """Two instances of the probe FMU: g1.y = 3*2 = 6 feeds g2.u, g2.y = 0.5*6 = 3."""
    path = work["dir"] / f"probe_mode{mode}.ssp"
    if not path.exists():
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("SystemStructure.ssd", probe_ssd("probe", [
                ("g1", "NativeProbeGain.fmu", {"k": ("Real", 3.0), "u": ("Real", 2.0),
                                               "mode": ("Integer", mode)}),
                ("g2", "NativeProbeGain.fmu", {"k": ("Real", 0.5)})], [("g1", "g2")]))
            z.write(work["fmu"], "resources/NativeProbeGain.fmu")
    return path


def test_ecos_cli_runs_ssp(work, tmp_path):
    exe = ecos_exe_or_skip()
    r = _run([exe, "simulate", "--path", _ssp(work, 0), "--stepSize", "0.1", "--stopTime", "1",
              "--parameterSet", "initialValues"], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    cols = read_ecos_csv(tmp_path / "probe_mode0.csv")
    assert cols["time"][-1] == pytest.approx(1.0)
    assert cols["g1::y[REAL]"][-1] == pytest.approx(6.0)
    assert cols["g2::y[REAL]"][-1] == pytest.approx(3.0)


def test_ecos_cli_runs_single_fmu(work, tmp_path):
    exe = ecos_exe_or_skip()
    # (ecos 0.7.2 dies of SIGFPE in its progress report when stopTime/stepSize < 10)
    r = _run([exe, "simulate", "--path", work["fmu"], "--stepSize", "0.1", "--stopTime", "1",
              "--noParallel"], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    cols = read_ecos_csv(tmp_path / "NativeProbeGain.csv")
    assert cols["instance::k[REAL]"][0] == 2.0 and len(cols["time"]) == 11


def test_ecos_cli_step_returning_false_does_not_crash(work, tmp_path):
    exe = ecos_exe_or_skip()
    r = _run([exe, "simulate", "--path", _ssp(work, 1), "--stepSize", "0.1", "--stopTime", "1",
              "--parameterSet", "initialValues"], cwd=tmp_path)
    # ecos 0.7.2 ignores fmi2Discard from fmi2DoStep: it goes on to stopTime, exit code 0.
    assert r.returncode == 0, r.stdout + r.stderr
    assert read_ecos_csv(tmp_path / "probe_mode1.csv")["time"][-1] == pytest.approx(1.0)


def test_ecos_cli_raising_step_does_not_crash(work, tmp_path):
    # pythonfmu returns fmi2Fatal after the exception and has already released the Python
    # instance; the wrapper refuses the host's later calls and does not forward the free.
    exe = ecos_exe_or_skip()
    r = _run([exe, "simulate", "--path", _ssp(work, 2), "--stepSize", "0.1", "--stopTime", "1",
              "--parameterSet", "initialValues"], cwd=tmp_path)
    # ecos 0.7.2 ignores the status of fmi2DoStep (and does not show FMU log messages)
    assert r.returncode == 0, r.stdout + r.stderr
    cols = read_ecos_csv(tmp_path / "probe_mode2.csv")
    assert cols["time"][-1] == pytest.approx(1.0)
    assert cols["g1::y[REAL]"][1] == pytest.approx(6.0)   # stepped before t > 0.25


# ---------------------------------------------------------------- (c) libcosimpy

LIBCOSIM_SCRIPT = textwrap.dedent("""
    import sys
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    kind, path, mode = sys.argv[1], sys.argv[2], int(sys.argv[3])
    if kind == "ssp":
        ex = CosimExecution.from_ssp_file(path, step_size=int(0.1e9))
    else:
        ex = CosimExecution.from_step_size(step_size=int(0.1e9))
        i = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="g1"))
        ex.real_initial_value(i, 0, 3.0)      # k
        ex.real_initial_value(i, 2, 2.0)      # u
        ex.integer_initial_value(i, 1, mode)  # mode
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    last = CosimObserver.create_last_value()
    ex.add_observer(last)
    ok = ex.simulate_until(int(1e9))
    print("OK", ok, "T", ex.status().current_time)
    for name, i in sorted(index.items()):
        print("Y", name, last.last_real_values(i, [3])[0])
    sys.exit(0 if ok else 3)
""")


def _libcosim(work, kind, path, mode):
    if importlib.util.find_spec("libcosimpy") is None:
        pytest.skip("libcosimpy not installed (pip install libcosimpy)")
    return _run([sys.executable, "-c", LIBCOSIM_SCRIPT, kind, path, mode], cwd=work["dir"])


def test_libcosim_runs_fmu(work):
    r = _libcosim(work, "fmu", work["fmu"], 0)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Y g1 6.0" in r.stdout and "T 1000000000" in r.stdout


def test_libcosim_runs_ssp(work):
    r = _libcosim(work, "ssp", _ssp(work, 0), 0)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Y g1 6.0" in r.stdout and "Y g2 3.0" in r.stdout


@pytest.mark.parametrize("mode", [1, 2])
def test_libcosim_failing_step_does_not_crash(work, mode):
    r = _libcosim(work, "fmu", work["fmu"], mode)
    assert r.returncode == 3, r.stdout + r.stderr
    assert "OK False" in r.stdout and "T 300000000" in r.stdout
    if mode == 2:
        assert "probe failure requested" in r.stdout + r.stderr
