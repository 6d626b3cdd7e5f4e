"""Many runs in one process keep memory and memory maps flat, and the FMUs' temporary
folders go at exit, also when the temporary folder has spaces and non-ASCII letters.

Each soak runs benchmarks/bench_soak.py in a fresh process (nothing else loaded there),
reading its reports of RSS and /proc/self/maps lines. Before esoservo.cosim.fmu kept one
extraction per FMU a run added ~1 MB and ~40 maps (mmap failed after ~1,550 runs)."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from esoservo import registry

REPO = Path(__file__).resolve().parent.parent
BENCH = REPO / "benchmarks" / "bench_soak.py"
REPORT = re.compile(r"^\s*(\d+)\s+([\d.]+)\s+(\d+)", re.M)
MODELS = tuple(registry.MODELS)

pytestmark = [pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs Linux /proc"),
              pytest.mark.slow]   # thousands of runs in one process: `pytest -m slow`


def soak(fmus_dir, runs, every, extra=(), env=None):
    done = subprocess.run([sys.executable, str(BENCH), "--runs", str(runs), "--every", str(every),
                           "--fmus", str(fmus_dir), *extra],
                          capture_output=True, text=True, timeout=900, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO), **(env or {})})
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    reports = [(int(k), float(mib) * 1024, int(maps)) for k, mib, maps in REPORT.findall(done.stdout)]
    assert reports[-1][0] == runs, done.stdout
    return reports, done


def assert_flat(reports, kib_per_run):
    """After the first report past warm-up: no map added, RSS within kib_per_run per run."""
    (k0, rss0, maps0), (k1, rss1, _) = reports[1], reports[-1]
    assert all(abs(maps - maps0) <= 2 for _, _, maps in reports[1:]), reports
    assert (rss1 - rss0) / (k1 - k0) < kib_per_run, reports


@pytest.fixture(scope="module")
def fmi3_dir(tmp_path_factory):
    from esoservo.build.python_fmi3 import build_fmu3
    folder = tmp_path_factory.mktemp("fmi3-soak")
    for model in MODELS:
        build_fmu3(model, folder)
    return folder


def test_2000_runs_in_one_process_keep_memory_and_maps_flat(fmus):
    """The FMUs as shipped (FMI 2, with the C wrapper where gcc exists). A leak of the old
    size (~990 KiB and 42 maps per run) fails both; the bound is 1 KiB per run."""
    reports, _ = soak(fmus["DCMotor"].parent, 2000, 500)
    assert_flat(reports, kib_per_run=1.0)


def test_1600_runs_of_the_fmi3_builds_keep_memory_and_maps_flat(fmi3_dir):
    """pythonfmu3's process grows ~3 MB over its first ~800 runs (measured: 400 -> 800 runs
    +0.5 MB), then stays flat: so the growth is measured from run 800 on."""
    reports, _ = soak(fmi3_dir, 1600, 800, extra=["--fmi3"])
    assert_flat(reports, kib_per_run=1.0)


def test_runs_from_a_temporary_folder_with_spaces_and_non_ascii_letters(fmus, fmi3_dir, tmp_path):
    """Extraction into '$TMPDIR' = '.../tmp dir ü ø' (FMI 2: percent-encoded resource URI;
    FMI 3: the native path), same results as from a plain folder, nothing left at exit."""
    odd = tmp_path / "tmp dir ü ø"
    odd.mkdir()
    plain = tmp_path / "plain"
    plain.mkdir()
    for folder, extra in ((fmus["DCMotor"].parent, []), (fmi3_dir, ["--fmi3"])):
        _, normal = soak(folder, 20, 10, extra, env={"TMPDIR": str(plain)})
        _, unusual = soak(folder, 20, 10, extra, env={"TMPDIR": str(odd)})
        theta = re.compile(r"theta_true at the end of every run: (\S+) rad")
        assert theta.search(unusual.stdout).group(1) == theta.search(normal.stdout).group(1)
        assert float(theta.search(normal.stdout).group(1)) != 0.0
        assert "Error" not in unusual.stderr, unusual.stderr
        assert os.listdir(odd) == [] and os.listdir(plain) == []   # removed at exit


def test_one_extraction_per_fmu_is_reused_across_runs(fmus, tmp_path):
    script = f"""
import sys
sys.path.insert(0, {str(REPO / 'benchmarks')!r})
import bench_soak as b
from pathlib import Path
from esoservo.cosim.fmu import loaded_libraries
fmus = {{m: Path({str(fmus['DCMotor'].parent)!r}) / f"{{m}}.fmu" for m in b.MODELS}}
system = b.loop_system(fmus)
first = b.one_run(system, 5)
for _ in range(30):
    assert b.one_run(system, 5) == first
print(loaded_libraries())
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO),
                                                      "TMPDIR": str(tmp_path)})
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip() == "(3, 0)"    # three FMUs, one extraction each, none in use
    assert os.listdir(tmp_path) == []


def test_model_description_cache_follows_the_file(fmus, tmp_path):
    import shutil
    from esoservo.cosim.fmu import cached_model_description
    copy = tmp_path / "DCMotor.fmu"
    shutil.copyfile(fmus["DCMotor"], copy)
    first = cached_model_description(copy)
    assert cached_model_description(copy) is first
    assert first.modelName == "DCMotor"
    shutil.copyfile(fmus["ESOController"], tmp_path / "new.fmu")
    os.replace(tmp_path / "new.fmu", copy)          # rebuilt in place: another file
    assert cached_model_description(copy).modelName == "ESOController"


def test_parallel_threads_with_relative_paths_get_their_own_copies(fmus, tmp_path):
    """Runs in threads (as in a Dask worker): each live instance has its own library copy,
    the results are those of a lone run, and relative FMU paths keep working although
    fmpy's loader changes the working directory for a moment."""
    script = f"""
import sys, threading
sys.path.insert(0, {str(REPO / 'benchmarks')!r})
import bench_soak as b
from pathlib import Path
from esoservo.cosim.fmu import loaded_libraries
fmus = {{m: Path(f"{{m}}.fmu") for m in b.MODELS}}      # relative to the cwd
first = b.one_run(b.loop_system(fmus), 10)
bad = []
def work():
    try:
        system = b.loop_system(fmus)
        for _ in range(15):
            r = b.one_run(system, 10)
            if r != first:
                bad.append(r)
    except Exception as e:
        bad.append(repr(e))
threads = [threading.Thread(target=work) for _ in range(4)]
for t in threads: t.start()
for t in threads: t.join()
print(bad, loaded_libraries())
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, cwd=fmus["DCMotor"].parent,
                          env={**os.environ, "PYTHONPATH": str(REPO), "TMPDIR": str(tmp_path)})
    assert done.returncode == 0, done.stderr[-3000:]
    bad, libs = done.stdout.strip().split(" (")
    assert bad == "[]", done.stdout
    total, in_use = (int(x) for x in libs.rstrip(")").split(", "))
    assert in_use == 0 and 3 < total <= 12, done.stdout   # at most one copy per thread and FMU


def test_an_instance_reset_after_a_failed_run_gives_a_fresh_run(fmus, tmp_path):
    """A run that fails (refused parameters: Error at exitInitializationMode; a step of
    too many samples: Discard) leaves its instances reset and parked; the next run with
    the same names reuses them and gets exactly the result of the first good run."""
    script = f"""
import sys
sys.path.insert(0, {str(REPO / 'benchmarks')!r})
import bench_soak as b
from pathlib import Path
from esoservo.cosim import CosimError, simulate
from esoservo.cosim.fmu import loaded_libraries
fmus = {{m: Path({str(fmus['DCMotor'].parent)!r}) / f"{{m}}.fmu" for m in b.MODELS}}
good = b.one_run(b.loop_system(fmus), 10)
bad = b.loop_system(fmus)
bad.set_parameter("controller", "m_nom", 0.0)
try:
    b.one_run(bad, 10)
    raise SystemExit("the run with m_nom = 0 did not fail")
except CosimError as e:
    assert "m_nom" in str(e) and "ExitInitializationMode" in str(e), str(e)
try:
    simulate(b.loop_system(fmus), stop_time=1e6, step_size=1e6, progress=False,
             record=["plant.theta_true"])
    raise SystemExit("the step of 5e9 samples did not fail")
except CosimError as e:
    assert "allowed in one call" in str(e), str(e)
assert b.one_run(b.loop_system(fmus), 10) == good
print(loaded_libraries())
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO),
                                                      "TMPDIR": str(tmp_path)})
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    assert done.stdout.strip() == "(3, 0)"
