"""Speed of the native (C) builds against the Python builds, side by side in one run.

The paper's three-FMU loop (Trajectory + ESOController + DCMotor, case 1, OFCESO),
microseconds per macro step of 0.2 ms for:
  * our master (cosim) with the Python builds and with the native builds;
  * the plain Python loop of the physics modules (esoservo.plain_loop), the baseline;
  * a minimal C host (native/tests/loop_host.c) over the native builds: the floor of any
    host's per-step cost, i.e. what the FMUs themselves take;
  * libcosim (libcosimpy) and Ecos (ecospy) on the SSP exported by `esoservo export-ssp`,
    with the native builds and with the Python builds (each in its own process; the time
    of the stepping only, loading and initialization excluded);
then the ratios the targets are about (master+native / plain <= 1.0; engine with Python
builds / engine with native builds >= 20), and case 2 OFCESO (500,000 steps) with the
native builds in our master (target < 4 s).

    python benchmarks/bench_native.py [--seconds 2] [--engine-seconds 1] [--no-case2]
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from esoservo.controller_fmu.laws import Gains
from esoservo.cosim import run_scenario
from esoservo.workspace import load as load_scenario   # shipped scenarios, our FMUs in ./fmus
from esoservo.build import build_all
from esoservo.build_native import build_all_native, use_native
from esoservo.cli import SCENARIO_DIR
from esoservo.plain_loop import run_plain_loop
from esoservo.cosim.ssp_export import export_ssp
from esoservo.plant_fmu.motor import Disturbance

SCENARIO = SCENARIO_DIR / "case1_ofceso.toml"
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


def master(seconds: float, native: bool) -> float:
    scenario = load_scenario(SCENARIO, {"simulation.stop_time": repr(seconds)})
    if native:
        use_native(scenario)
    return run_scenario(scenario, progress=False).metadata["us_per_step"]


def plain(seconds: float) -> float:
    t0 = time.perf_counter()
    run_plain_loop("OFCESO", seconds, gains=Gains(beta=55.0), disturbance=Disturbance(f_const=1.0))
    return (time.perf_counter() - t0) / (seconds / TS) * 1e6


def c_host(seconds: float) -> float | None:
    """us per step of the three native FMUs driven by a C loop (no Python at all)."""
    from fmpy import extract, read_model_description
    from esoservo.build_native import NATIVE, NativeBuildError, compile_executable, native_path
    with tempfile.TemporaryDirectory() as tmp:
        try:
            exe = compile_executable([NATIVE / "tests" / "loop_host.c"], Path(tmp) / "loop_host", libs=("-ldl",))
        except NativeBuildError as missing:
            print(f"    (C host: {missing})")
            return None
        args, vrs = [], {}
        for model in ("Trajectory", "DCMotor", "ESOController"):
            folder = extract(str(native_path(model)), unzipdir=str(Path(tmp) / model))
            md = read_model_description(folder)
            vrs[model] = {v.name: v.valueReference for v in md.modelVariables}
            args += [folder, md.guid] + ([str(vrs[model]["f_const"]), "1.0"] if model == "DCMotor" else [])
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
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated time for our master (s)")
    parser.add_argument("--engine-seconds", type=float, default=1.0,
                        help="simulated time for libcosim / Ecos with the Python builds (s); "
                             "the native builds get 10 times as much")
    parser.add_argument("--no-case2", action="store_true")
    args = parser.parse_args()
    build_all()
    build_all_native(versions=(2,))

    for native in (False, True):       # warm-up: imports, FMU extraction and loading, caches
        master(0.1, native)
    plain(0.1)
    n = round(args.seconds / TS)
    print(f"case 1 OFCESO, three FMUs, macro step {TS * 1e3} ms; our master {n} steps")
    us = {"master, Python builds": master(args.seconds, False),
          "master, native builds": master(args.seconds, True),
          "plain Python loop": plain(args.seconds),
          "C host, native builds": c_host(args.seconds)}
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
            us[f"{label}, Python builds"] = engine(script, ssp_py, args.engine_seconds, fmt, pin)
            us[f"{label}, native builds"] = engine(script, ssp_native, 10 * args.engine_seconds, fmt,
                                                   pin)
    for label, value in us.items():
        print(f"  {label:40s}: " + ("   n/a" if value is None else f"{value:8.2f} us/step"))
    base = us["plain Python loop"]
    print(f"  master+native / plain loop     = {us['master, native builds'] / base:6.2f}   (target <= 1.0)")
    print(f"  master+Python / master+native  = {us['master, Python builds'] / us['master, native builds']:6.2f}")
    for label in ("libcosim", "libcosim on one core", "Ecos"):
        a, b = us[f"{label}, Python builds"], us[f"{label}, native builds"]
        if a and b:
            print(f"  {label + ' Python / native':36s}= {a / b:6.1f}   (target >= 20)")
    if not args.no_case2:
        scenario = use_native(load_scenario(SCENARIO_DIR / "case2_ofceso.toml"))
        t0 = time.perf_counter()
        result = run_scenario(scenario, progress=False)
        print(f"case 2 OFCESO, native, 500,000 steps in our master: {time.perf_counter() - t0:.2f} s wall "
              f"({result.metadata['us_per_step']:.2f} us/step; target < 4 s)")
    print(json.dumps({k: v for k, v in us.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
