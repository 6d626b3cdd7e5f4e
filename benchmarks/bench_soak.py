"""Soak: many short co-simulation runs in ONE process, memory and memory maps per run.

Sweeps run thousands of runs per worker process. This runs the three-FMU loop
(Trajectory + ESOController + DCMotor, case 1, OFCESO) `--runs` times for `--steps`
macro steps each and prints, every `--every` runs, the resident set size
(VmRSS of /proc/self/status, MiB) and the number of memory maps (lines of
/proc/self/maps), and at the end the growth per run measured after a warm-up
(the first `--every` runs) against the last report: a flat process shows ~0 kB
and ~0 maps per run.

    python benchmarks/bench_soak.py [--runs 10000] [--every 1000] [--steps 10]
                                    [--fmus DIR] [--python-only] [--fmi3] [--quick]

--fmus: a folder with DCMotor.fmu, ESOController.fmu, Trajectory.fmu (with --fmi3:
the names esoservo.build.python_fmi3 gives them) (default: FMI 2 with the native forwarding
wrapper unless --python-only, or FMI 3 with --fmi3, those of ./fmus, built there unless
current, copied into a temporary folder; --python-only's are built there).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from esoservo.cosim import System, simulate

MODELS = ("Trajectory", "ESOController", "DCMotor")
TS = 2e-4   # s, the controller's sample time = the base step


def rss_kib() -> int:
    """Resident set size of this process in KiB (Linux /proc)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def map_count() -> int:
    """Number of memory maps of this process (Linux /proc)."""
    with open("/proc/self/maps") as maps:
        return sum(1 for _ in maps)


def loop_system(fmus: dict[str, Path]) -> System:
    system = System()
    system.add("reference", fmus["Trajectory"], parameters={"shape": 0})
    system.add("plant", fmus["DCMotor"], parameters={"f_const": 1.0})
    system.add("controller", fmus["ESOController"], parameters={"law": 2, "Ts": TS})
    for name in ("x1d", "dx1d", "ddx1d"):
        system.connect(f"reference.{name}", f"controller.{name}")
    system.connect("plant.theta", "controller.theta_meas")
    system.connect("controller.u", "plant.u")
    return system


def one_run(system: System, steps: int) -> float:
    result = simulate(system, stop_time=steps * TS, step_size=TS, progress=False,
                      order=["reference", "plant", "controller"],
                      record=["plant.theta_true", "controller.u"])
    return float(result["plant.theta_true"][-1])


def build(folder: Path, native: bool, fmi3: bool = False) -> dict[str, Path]:
    """The three FMUs in `folder`: as shipped (./fmus's, built there unless current, copied in),
    or without the wrapper (built here: never shipped, so never kept)."""
    from esoservo.registry import fmu_file_name
    if native or fmi3:
        from _our_fmus import current_fmus
        version = 3 if fmi3 else 2
        current_fmus(folder, versions=(version,), kinds=("python",))
        return {model: folder / fmu_file_name(model, version) for model in MODELS}
    from esoservo.build.python_fmi2 import build_fmu
    return {model: build_fmu(model, folder, native=False) for model in MODELS}


def soak(fmus: dict[str, Path], runs: int, every: int, steps: int, out=sys.stdout) -> list[tuple]:
    """Run the loop `runs` times; returns [(runs done, RSS KiB, maps, seconds)] every `every` runs."""
    system = loop_system(fmus)
    first = one_run(system, steps)
    print(f"theta_true at the end of every run: {first!r} rad", file=out)
    reports = [(1, rss_kib(), map_count(), 0.0)]
    print(f"{'runs':>7} {'RSS MiB':>9} {'maps':>6} {'s/run':>8}", file=out)
    print(f"{1:7d} {reports[0][1] / 1024:9.1f} {reports[0][2]:6d} {'':>8}", file=out, flush=True)
    t0 = time.perf_counter()
    last = t0
    for k in range(2, runs + 1):
        theta = one_run(system, steps)
        if theta != first:
            raise AssertionError(f"run {k} gave theta_true = {theta!r}, run 1 gave {first!r}")
        if k % every == 0 or k == runs:
            now = time.perf_counter()
            reports.append((k, rss_kib(), map_count(), now - t0))
            done = k - reports[-2][0]
            print(f"{k:7d} {reports[-1][1] / 1024:9.1f} {reports[-1][2]:6d} "
                  f"{(now - last) / done:8.4f}", file=out, flush=True)
            last = now
    return reports


def growth(reports: list[tuple]) -> tuple[float, float]:
    """(KiB per run, maps per run) from the second report (after warm-up) to the last."""
    (k0, rss0, maps0, _), (k1, rss1, maps1, _) = reports[1], reports[-1]
    runs = max(k1 - k0, 1)
    return (rss1 - rss0) / runs, (maps1 - maps0) / runs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--every", type=int, default=1_000)
    parser.add_argument("--steps", type=int, default=10, help="macro steps per run")
    parser.add_argument("--fmus", type=Path, help="folder with the three FMUs")
    parser.add_argument("--python-only", action="store_true",
                        help="build without the native forwarding wrapper")
    parser.add_argument("--fmi3", action="store_true", help="build the FMI 3.0 FMUs")
    parser.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py runs it): short runs, one round: 200 runs")
    args = parser.parse_args(argv)
    if args.quick:
        args.runs, args.every = 200, 50
    if args.runs < 2 or args.every < 1 or args.steps < 1:
        parser.error("--runs >= 2, --every >= 1 and --steps >= 1 are accepted")
    with tempfile.TemporaryDirectory(prefix="bench-soak-") as tmp:
        if args.fmus:
            if args.fmi3:
                from esoservo.build.python_fmi3 import fmu3_path
                fmus = {m: fmu3_path(m, args.fmus) for m in MODELS}
            else:
                fmus = {m: args.fmus / f"{m}.fmu" for m in MODELS}
            missing = [str(p) for p in fmus.values() if not p.is_file()]
            if missing:
                parser.error(f"not found: {', '.join(missing)}")
        else:
            fmus = build(Path(tmp), native=not args.python_only, fmi3=args.fmi3)
        print(f"{args.runs} runs of {args.steps} steps of the case 1 loop in process {os.getpid()}")
        reports = soak(fmus, args.runs, args.every, args.steps)
    per_run_kib, per_run_maps = growth(reports)
    print(f"growth after the first {reports[1][0]} runs: {per_run_kib:+.3f} KiB/run, "
          f"{per_run_maps:+.4f} maps/run; {reports[-1][3] / (reports[-1][0] - 1) * 1e3:.2f} ms/run")
    print(f"ratio RSS at the end / after the warm-up = {reports[-1][1] / reports[1][1]:.4f}   "
          "(target: 1.0, a flat process)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
