"""Speed of the native (C) builds against the Python builds, side by side in one run.

The paper's three-FMU loop (Trajectory + ESOController + DCMotor, case 1, OFCESO),
microseconds per macro step of 0.2 ms (the best of --repeats rounds, interleaved: this
machine's speed changes by up to two times within minutes) for:
  * our master (cosim) with the Python builds and with the native builds;
  * the plain Python loop of the physics modules (esoservo.verify.plain_loop), the baseline;
  * a minimal C host (tests/c/loop_host.c) over the native builds: the floor of any
    host's per-step cost, i.e. what the FMUs themselves take;
  * libcosim (libcosimpy) and Ecos (ecospy) on the SSP exported by `esoservo export-ssp`,
    with the native builds and with the Python builds (each in its own process; the time
    of the stepping only, loading and initialization excluded);
then the ratios the targets are about (master+native / C host <= 1.5, master+native /
plain <= 1.0; engine with Python builds / engine with native builds >= 20), and case 2
OFCESO (500,000 steps) with the native builds end to end (load, run, every step written,
metrics): as CSV (target <= 2.5 s), as .npy (<= 1.5 s), recording nothing (<= 1.0 s), each
against the C host's 500,000 steps of case 2 (the FMUs alone: no host runs case 2 faster)
and the master's former Python loop and Python CSV formatter measured in the same run
(tests/loop_oracle.py, CsvSink.write_rows), in this process (wall and CPU seconds, and where
they go: the stepping, the sinks, the rest) and as the command `esoservo run
scenarios/case2_ofceso.toml --native` in a new process (its imports included). The load
average is printed with them: other processes share the cores. It runs in a temporary project,
our FMUs copied into it from ./fmus (built there unless current: benchmarks/_our_fmus.py).

    python benchmarks/bench_native.py [--seconds 10] [--engine-seconds 1] [--no-case2] [--no-engines]
                                      [--repeats 3] [--quick]
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from esoservo.base import paths
from esoservo.controller_fmu.laws import Gains
from esoservo.cosim import run_scenario
from esoservo.cosim.result import CsvSink
from esoservo.runs.workspace import load as load_scenario   # shipped scenarios, our FMUs in ./fmus
from esoservo.build.native import native_path
from esoservo.runs.native_counterparts import use_native
from esoservo.runs.metrics import MetricsSink
from esoservo.verify.plain_loop import run_plain_loop
from esoservo.cosim.ssp_export import export_ssp
from esoservo.plant_fmu.motor import Disturbance
from _our_fmus import current_fmus   # benchmarks/: the script's folder

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from loop_oracle import python_loop  # noqa: E402  (the master's former loop, the baseline)

PROJECT = Path(tempfile.mkdtemp(prefix="bench-native-"))
SCENARIOS, FMUS = PROJECT / "scenarios", PROJECT / "fmus"
SCENARIO = SCENARIOS / "case1_ofceso.toml"
TS = 2e-4

LIBCOSIM = textwrap.dedent("""
    import sys, time
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(sys.argv[1], step_size=int(sys.argv[2]))
    ex.step()                      # initialization and the first step: not timed
    t0 = time.perf_counter()
    ok = ex.simulate_until(int(sys.argv[3]))
    print("SECONDS", time.perf_counter() - t0, ok)
""")

ECOS = textwrap.dedent("""
    import sys, time
    from ecospy import EcosSimulation
    sim = EcosSimulation(step_size=float(sys.argv[2]), ssp_path=sys.argv[1])
    sim.init(parameter_set="initialValues")
    sim.step()                     # the first step: not timed
    t0 = time.perf_counter()
    sim.step_until(float(sys.argv[3]))
    print("SECONDS", time.perf_counter() - t0, sim.get_time())
    sim.terminate()
""")


def master(seconds: float, native: bool, loop=contextlib.nullcontext) -> float:
    scenario = load_scenario(SCENARIO, {"simulation.stop_time": repr(seconds)})
    if native:
        use_native(scenario)
    with loop():
        return run_scenario(scenario, progress=False).metadata["us_per_step"]


@contextlib.contextmanager
def python_csv():
    """CsvSink.write as it was: the rows formatted by Python (write_rows)."""
    saved = CsvSink.write
    CsvSink.write = lambda self, block: self.write_rows(block.tolist())
    try:
        yield
    finally:
        CsvSink.write = saved


def case2(out: Path, result_file="result.csv", record=True):
    """`esoservo run scenarios/case2_ofceso.toml --native` in-process: load, 500,000 steps,
    every step written, metrics.json and run.json. (wall s, CPU s, the loop's s (stepping,
    guard, metrics), the result file's s (formatting, writing))."""
    t0, c0 = time.perf_counter(), time.process_time()
    scenario = use_native(load_scenario(SCENARIOS / "case2_ofceso.toml"))
    if not record:
        scenario.settings["record"] = []
    sink = MetricsSink(scenario.metrics)
    result = run_scenario(scenario, out_dir=out, progress=False, keep=False, sinks=[sink],
                          result_file=result_file,
                          extra_files=lambda r: {"metrics.json": repr(sink.metrics()).encode()})
    m = result.metadata
    return (time.perf_counter() - t0, time.process_time() - c0,
            m["us_per_step"] * m["completed_steps"] * 1e-6, m["output_time_s"])


def case2_command(out: Path) -> float:
    """Wall seconds of the command `esoservo run scenarios/case2_ofceso.toml --native` in a
    new process, from the project folder (imports, load, run, result.csv, metrics)."""
    command = Path(sys.executable).with_name("esoservo")
    t0 = time.perf_counter()
    r = subprocess.run([str(command), "run", "scenarios/case2_ofceso.toml", "--native",
                        "--no-progress", "--out", str(out)], cwd=PROJECT, capture_output=True,
                       text=True, timeout=1800)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"esoservo run failed: {r.stderr.strip()[-300:]}")
    return wall


def plain(seconds: float) -> float:
    t0 = time.perf_counter()
    run_plain_loop("OFCESO", seconds, gains=Gains(beta=55.0), disturbance=Disturbance(f_const=1.0))
    return (time.perf_counter() - t0) / (seconds / TS) * 1e6


CASE1_PLANT = {"f_const": 1.0}                    # N.m: case 1's disturbance
CASE2_PLANT = {"f_amp": 1.0, "f_omega": 1.0}     # N.m, rad/s: case 2's f(t) = sin t


def c_host(seconds: float, plant=CASE1_PLANT) -> float | None:
    """us per step of the three native FMUs driven by a C loop (no Python at all), with the
    DCMotor parameters `plant` {name: value} set."""
    from fmpy import extract, read_model_description
    from esoservo.base.cc import CompilerError, compile_c
    with tempfile.TemporaryDirectory() as tmp:
        try:
            exe = compile_c([Path(__file__).resolve().parent.parent / "tests" / "c" / "loop_host.c"],
                            Path(tmp) / "loop_host", shared=False, libs=("-ldl",))
        except CompilerError as missing:
            print(f"    (C host: {missing})")
            return None
        args, vrs = [], {}
        for model in ("Trajectory", "DCMotor", "ESOController"):
            folder = extract(str(native_path(model, 2, FMUS / "native")), unzipdir=str(Path(tmp) / model))
            md = read_model_description(folder)
            vrs[model] = {v.name: v.valueReference for v in md.modelVariables}
            if model == "DCMotor":
                extra = [",".join(str(vrs[model][k]) for k in plant), ",".join(map(repr, plant.values()))]
            else:
                extra = []
            args += [folder, md.guid] + extra
        t, p, c = vrs["Trajectory"], vrs["DCMotor"], vrs["ESOController"]
        args += [str(t["x1d"]), str(t["dx1d"]), str(t["ddx1d"]), str(p["u"]), str(p["theta"]),
                 str(c["theta_meas"]), str(c["x1d"]), str(c["dx1d"]), str(c["ddx1d"]), str(c["u"]), "-"]
        r = subprocess.run([str(exe), str(round(seconds / TS)), repr(TS), *args], capture_output=True,
                           text=True, timeout=600)
        line = [x for x in r.stdout.splitlines() if x.startswith("US_PER_STEP ")]
        if r.returncode != 0 or not line:
            print(f"    (C host failed: {r.stderr.strip()[-300:]})")
            return None
        return float(line[0].split()[1])


def engine(script: str, ssp: Path, seconds: float, args, one_core: bool = False) -> float | None:
    """us per step of the steps after the first, or None (engine missing or failing).
    one_core: pinned to one core with taskset (libcosim's worker threads then share it)."""
    steps = round(seconds / TS)
    pin = ["taskset", "-c", "0"] if one_core and shutil.which("taskset") else []
    r = subprocess.run([*pin, sys.executable, "-c", script, str(ssp), *args(seconds)],
                       capture_output=True, text=True, timeout=1800)
    line = [x for x in r.stdout.splitlines() if x.startswith("SECONDS ")]
    if r.returncode != 0 or not line:
        print(f"    ({ssp.name}: failed: {r.stderr.strip()[-300:]})")
        return None
    return float(line[-1].split()[1]) / (steps - 1) * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="simulated time of case 1 (s; runs of tens of ms are noise on this machine)")
    parser.add_argument("--engine-seconds", type=float, default=1.0,
                        help="simulated time for libcosim / Ecos with the Python builds (s); "
                             "the native builds get 10 times as much")
    parser.add_argument("--no-case2", action="store_true")
    parser.add_argument("--no-engines", action="store_true")
    parser.add_argument("--repeats", type=int, default=3,
                        help="rounds of every measurement, interleaved; the best of each is shown")
    parser.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py runs it): short runs, one round; no engines, no case 2")
    args = parser.parse_args()
    if args.quick:
        args.seconds, args.repeats, args.no_case2, args.no_engines = 0.2, 1, True, True
    shutil.copytree(paths.SCENARIOS, SCENARIOS)
    current_fmus(FMUS)   # ./fmus's (built there unless current), copied into the project

    for native in (False, True):       # warm-up: imports, FMU extraction and loading, caches
        master(0.1, native)
        master(0.1, native, python_loop)
    plain(0.1)
    n = round(args.seconds / TS)
    print(f"case 1 OFCESO, three FMUs, macro step {TS * 1e3} ms, 9 variables recorded; "
          f"our master {n} steps")
    # this machine's speed changes by up to two times within minutes: every measurement runs
    # args.repeats times, interleaved round by round, and the best of each is shown
    kinds = {"master, Python builds": lambda: master(args.seconds, False),
             "master (former Python loop), Python builds": lambda: master(args.seconds, False, python_loop),
             "master, native builds": lambda: master(args.seconds, True),
             "master (former Python loop), native builds": lambda: master(args.seconds, True, python_loop),
             "plain Python loop": lambda: plain(args.seconds),
             "C host, native builds": lambda: c_host(args.seconds)}
    rounds = [{label: run() for label, run in kinds.items()} for _ in range(args.repeats)]
    us = {label: min((r[label] for r in rounds if r[label] is not None), default=None) for label in kinds}
    print(f"  (best of {args.repeats} interleaved rounds)")
    if not args.no_engines:
        engines(us, args.engine_seconds)
    for label, value in us.items():
        print(f"  {label:44s}: " + ("   n/a" if value is None else f"{value:8.2f} us/step"))
    native, host = us["master, native builds"], us["C host, native builds"]
    if host:
        print(f"  master+native / C host            = {native / host:6.2f}   (target <= 1.5)")
    print(f"  former loop / native loop, native = "
          f"{us['master (former Python loop), native builds'] / native:6.2f}")
    print(f"  former loop / native loop, Python = "
          f"{us['master (former Python loop), Python builds'] / us['master, Python builds']:6.2f}"
          "   (target >= 1: no slower)")
    print(f"  master+native / plain loop        = {native / us['plain Python loop']:6.2f}   (target <= 1.0)")
    print(f"  master+Python / master+native     = {us['master, Python builds'] / native:6.2f}")
    for label in ("libcosim", "libcosim on one core", "Ecos"):
        a, b = us.get(f"{label}, Python builds"), us.get(f"{label}, native builds")
        if a and b:
            print(f"  {label + ' Python / native':34s}= {a / b:6.1f}   (target >= 20)")
    if not args.no_case2:
        out = PROJECT / "out"
        print("case 2 OFCESO, native builds, 500,000 steps end to end (load, run, results, metrics), "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores:")
        with python_loop(), python_csv():
            before = case2(out / "former")[0]
        print(f"  former loop and CSV formatter : {before:6.2f} s wall")
        # this machine's speed changes by up to two times within minutes: each kind runs
        # args.repeats times, interleaved round by round, and the best of each is compared
        kinds = {"CSV": (lambda: case2(out / "csv"), 2.5),
                 ".npy": (lambda: case2(out / "npy", "result.npy"), 1.5),
                 "nothing recorded, metrics": (lambda: case2(out / "none", record=False), 1.0)}
        floors, best, walls = [], {}, []
        for _ in range(args.repeats):
            us_step = c_host(100.0, CASE2_PLANT)
            if us_step is not None:
                floors.append(us_step * 500_000 * 1e-6)
            for label, (run, _) in kinds.items():
                measured = run()
                if label not in best or measured[0] < best[label][0]:
                    best[label] = measured
            walls.append(case2_command(out / "command"))
        floor_s = min(floors) if floors else None
        if floor_s is not None:
            print(f"  the FMUs alone (C host)       : {floor_s:6.2f} s ({floor_s / 0.5:.2f} us per step): "
                  "the floor of every run below, whatever the host")
        print(f"  best of {args.repeats} interleaved rounds:")
        for label, (_, target) in kinds.items():
            wall, cpu, stepping, sinks = best[label]
            print(f"  {label:30s}: {wall:6.2f} s wall, former / this = {before / wall:5.2f}"
                  f"   (target <= {target} s, {9.2 / target:.1f}x the 9.2 s of the issue)")
            if floor_s:
                print(f"  {'':30s}  wall / the FMUs alone = {wall / floor_s:5.2f}, the loop / the FMUs "
                      f"alone = {stepping / floor_s:5.2f}")
            print(f"  {'':30s}  {cpu:6.2f} s CPU; of the wall: the loop (stepping, guard, metrics) "
                  f"{stepping:5.2f} s, the result file {sinks:5.2f} s, the rest (load, instantiate, "
                  f"close, fsync) {max(wall - stepping - sinks, 0.0):5.2f} s")
        same = (out / "former" / "result.csv").read_bytes() == (out / "csv" / "result.csv").read_bytes()
        print(f"  the command, in a new process : {min(walls):6.2f} s wall (best of {len(walls)}; "
              "target <= 2.5 s)")
        print(f"  the two CSVs are byte for byte the same: {same}; "
              f"load average now {os.getloadavg()[0]:.1f}")
    print(json.dumps({k: v for k, v in us.items()}))
    shutil.rmtree(PROJECT, ignore_errors=True)
    return 0


def engines(us, seconds):
    with tempfile.TemporaryDirectory() as tmp:
        ssp_py, ssp_native = Path(tmp) / "python.ssp", Path(tmp) / "native.ssp"
        export_ssp(load_scenario(SCENARIO), ssp_py)
        export_ssp(use_native(load_scenario(SCENARIO)), ssp_native)
        ns = lambda s: [str(round(TS * 1e9)), str(round(s * 1e9))]
        plain_s = lambda s: [repr(TS), repr(s)]
        # libcosim steps its FMUs on worker threads: on this 2-core machine handing each step
        # to another core costs ~50 us, so it is measured pinned to one core too
        for label, script, fmt, pin in (("libcosim", LIBCOSIM, ns, False),
                                        ("libcosim on one core", LIBCOSIM, ns, True),
                                        ("Ecos", ECOS, plain_s, False)):
            us[f"{label}, Python builds"] = engine(script, ssp_py, seconds, fmt, pin)
            us[f"{label}, native builds"] = engine(script, ssp_native, 10 * seconds, fmt, pin)


if __name__ == "__main__":
    sys.exit(main())
