"""Cost of the FMI 2 state-machine wrapper (fmu_support/native_wrapper.c) per macro step.

Builds ESOController twice, with the wrapper (as `esoservo build` ships it) and without
(pythonfmu's library alone, a build on a machine without gcc), and times, in one process,
`--steps` macro steps of setReal(theta_meas) + doStep(TS) + getReal(u) through fmpy's
FMU2Slave on each, interleaved `--repeat` times, best of each. Prints microseconds per macro
step and the ratio wrapper / pythonfmu alone (1.0 = no cost; the work is in Python).

    python benchmarks/bench_wrapper.py [--steps 5000] [--repeat 5]
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from esoservo.build import build_fmu

TS = 2e-4   # s, the controller's default sample time


def per_step(path: Path, steps: int) -> float:
    """Seconds per macro step (set + doStep + get) of one fresh instance of `path`."""
    md = read_model_description(str(path))
    folder = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        refs = {v.name: v.valueReference for v in md.modelVariables}
        theta, u = [refs["theta_meas"]], [refs["u"]]
        t = 0.0
        start = time.perf_counter()
        for k in range(steps):
            fmu.setReal(theta, [1e-3 * k])
            fmu.doStep(t, TS)
            t += TS
            fmu.getReal(u)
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
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_wrapper_") as tmp:
        builds = {"wrapper": build_fmu("ESOController", Path(tmp) / "wrapped", native=True),
                  "pythonfmu alone": build_fmu("ESOController", Path(tmp) / "plain", native=False)}
        best = {name: float("inf") for name in builds}
        for _ in range(args.repeat):
            for name, path in builds.items():
                best[name] = min(best[name], per_step(path, args.steps))
    for name, seconds in best.items():
        print(f"{name:16s} {seconds * 1e6:8.1f} us per macro step (setReal + doStep + getReal)")
    print(f"ratio wrapper / pythonfmu alone: {best['wrapper'] / best['pythonfmu alone']:.3f}")


if __name__ == "__main__":
    main()
