"""Cost of the state-machine wrappers (the C FMI layer fmi_layer/c over python_backend.c,
FMI 2 and FMI 3) per macro step.

Builds ESOController twice per FMI version, with the wrapper (as `esoservo build` ships it)
and without (pythonfmu's / pythonfmu3's library alone, a build on a machine without gcc), and
times, in one process, `--steps` macro steps of set(theta_meas) + doStep(TS) + get(u) through
fmpy's FMU2Slave / FMU3Slave on each, interleaved `--repeat` times, best of each. Prints
microseconds per macro step and the ratio wrapper / original alone (1.0 = no cost; the work
is in Python).

    python benchmarks/bench_wrapper.py [--steps 5000] [--repeat 5] [--fmi 2 3] [--quick]
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from esoservo.build.python_fmi2 import build_fmu
from esoservo.build.python_fmi3 import build_fmu3

TS = 2e-4   # s, the controller's default sample time


def per_step(path: Path, steps: int) -> float:
    """Seconds per macro step (set + doStep + get) of one fresh instance of `path`."""
    md = read_model_description(str(path))
    folder = extract(str(path))
    three = md.fmiVersion.startswith("3")
    fmu = (FMU3Slave if three else FMU2Slave)(guid=md.guid, unzipDirectory=folder,
                                               modelIdentifier=md.coSimulation.modelIdentifier,
                                               instanceName="bench")
    try:
        fmu.instantiate()
        if three:
            fmu.enterInitializationMode(startTime=0.0)
        else:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        refs = {v.name: v.valueReference for v in md.modelVariables}
        theta, u = [refs["theta_meas"]], [refs["u"]]
        set_real = fmu.setFloat64 if three else fmu.setReal
        get_real = fmu.getFloat64 if three else fmu.getReal
        t = 0.0
        start = time.perf_counter()
        for k in range(steps):
            set_real(theta, [1e-3 * k])
            fmu.doStep(t, TS)
            t += TS
            get_real(u)
        elapsed = time.perf_counter() - start
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return elapsed / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--fmi", type=int, nargs="+", choices=(2, 3), default=[2, 3])
    parser.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py runs it): short runs, one round: 500 steps")
    args = parser.parse_args()
    if args.quick:
        args.steps, args.repeat = 500, 1
    build = {2: build_fmu, 3: build_fmu3}
    with tempfile.TemporaryDirectory(prefix="bench_wrapper_") as tmp:
        builds = {}
        for version in args.fmi:
            alone = "pythonfmu" if version == 2 else "pythonfmu3"
            builds[f"FMI {version} wrapper"] = build[version](
                "ESOController", Path(tmp) / f"wrapped{version}", native=True)
            builds[f"FMI {version} {alone} alone"] = build[version](
                "ESOController", Path(tmp) / f"plain{version}", native=False)
        best = {name: float("inf") for name in builds}
        for _ in range(args.repeat):
            for name, path in builds.items():
                best[name] = min(best[name], per_step(path, args.steps))
    for name, seconds in best.items():
        print(f"{name:26s} {seconds * 1e6:8.1f} us per macro step (set + doStep + get)")
    names = list(best)
    for wrapped, alone in zip(names[::2], names[1::2]):
        print(f"ratio {wrapped} / {alone}: {best[wrapped] / best[alone]:.3f} "
              f"({(best[wrapped] - best[alone]) * 1e6 / 3:+.2f} us per call)")


if __name__ == "__main__":
    main()
