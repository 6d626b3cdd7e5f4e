"""Speed of a Sobol' study (issue 17's target): 4 factors (m, B, kf, l1 within +-20 %), N = 256
base samples -> 256 x (2 x 4 + 2) = 2,560 runs of 1 s, native builds, case 1 OFCESO, on a local
cluster of 2 workers: under 5 minutes, Saltelli sampling, storage and the analysis included.

Prints the study's wall time with the load average (the machine may be shared: the coordinator
reruns it idle); a baseline measured in the same run (the same runs' worth of run_point in this
process, from a sample of them, divided by the workers): the ratio study / baseline is what
scheduling, storing and the analysis cost on top of the runs; and where the study's time went:
starting the cluster and running the points (with the workers' busy time, the sum of the runs'
own wall times / workers) against writing runs.csv, the figures, the analysis and summary.md.
On a loaded machine the workers get less than a core each, so the ratio grows with the load;
the busy fraction says whether the workers were kept fed, and the CPU time the study used (this
process, the scheduler and the workers, from getrusage once the cluster is closed: the points'
share divided by the workers, plus the report's, which runs in this process alone) estimates
what the study takes on an idle machine, whatever the load.

    python benchmarks/bench_sobol.py [--samples 256] [--workers 2] [--seconds 1] [--python] [--quick]

It works in a temporary copy of the scenarios with our FMUs copied from ./fmus (built there
unless current: benchmarks/_our_fmus.py).
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import tempfile
import time
from pathlib import Path

TARGET_S = 300.0      # issue 17: N = 256, 4 factors, 2 workers, under 5 minutes

STUDY = """description = "bench: Sobol' of 4 plant parameters"
scenario = "../scenarios/case1_ofceso.toml"
design = "sobol"
[set]
"simulation.stop_time" = {seconds!r}
[random]
samples = {samples}
seed = 1
[[factor]]
name = "m"
key = "plant.m"
uniform = {{ low = 0.016, high = 0.024 }}
[[factor]]
name = "B"
key = "plant.B"
uniform = {{ low = 8.0, high = 12.0 }}
[[factor]]
name = "kf"
key = "plant.kf"
uniform = {{ low = 4.0, high = 6.0 }}
[[factor]]
name = "l1"
key = "plant.l1"
uniform = {{ low = 0.08, high = 0.12 }}
[metrics]
signals = {{ "reference.x1d - plant.theta_true" = ["rms", "max_abs"] }}
[figures]
metrics = ["rms(reference.x1d - plant.theta_true)", "max_abs_z1"]
"""


def main():
    from esoservo.base import paths
    from _our_fmus import current_fmus
    from esoservo.study import load_study, run_point, run_study

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=256, help="Sobol base samples N (a power of 2)")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes")
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated time per run (s)")
    ap.add_argument("--python", action="store_true", help="the Python builds, not the native ones")
    ap.add_argument("--baseline-runs", type=int, default=12, help="runs timed in this process")
    ap.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py runs it): short runs, one round: N = 2, 0.05 s runs")
    args = ap.parse_args()
    if args.quick:
        args.samples, args.seconds, args.baseline_runs, args.workers = 2, 0.05, 2, 1

    def cpu_seconds():   # this process and its finished children (the cluster's processes)
        return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                     resource.getrusage(resource.RUSAGE_CHILDREN)))

    work = Path(tempfile.mkdtemp(prefix="esoservo-bench-sobol-"))
    try:
        shutil.copytree(paths.SCENARIOS, work / "scenarios")
        (work / "studies").mkdir()
        current_fmus(work / "fmus", kinds=("python",) if args.python else ("python", "native"))   # ./fmus's, built unless current
        path = work / "studies" / "sobol.toml"
        path.write_text(STUDY.format(seconds=args.seconds, samples=args.samples))
        study = load_study(path, native=not args.python)
        n = len({p.key for p in study.points})
        print(f"{len(study.points)} points ({n} distinct runs of {args.seconds:g} s, "
              f"{'Python' if args.python else 'native'} builds), {args.workers} workers")

        spec, scenario = study.spec(), str(study.scenario)
        run_point(scenario, study.points[0].overrides, spec)          # warm: FMUs loaded once
        step = max(len(study.points) // args.baseline_runs, 1)
        times = []
        for p in study.points[::step][:args.baseline_runs]:
            t0 = time.perf_counter()
            run_point(scenario, p.overrides, spec)
            times.append(time.perf_counter() - t0)
        per_run = statistics.median(times)
        baseline = n * per_run / args.workers

        marks = {}

        def log(text):   # run_study logs runs.csv once the points are done and the cluster
            if "runs.csv" in text:   # closed (its processes reaped: in RUSAGE_CHILDREN), then the report
                marks["points"] = time.perf_counter()
                marks["points_cpu"] = cpu_seconds()

        load_before = os.getloadavg()
        cpu0 = cpu_seconds()
        t0 = time.perf_counter()
        records = run_study(study, work / "out", workers=args.workers, progress=False, log=log)
        wall = time.perf_counter() - t0
        cpu = cpu_seconds() - cpu0
        load_after = os.getloadavg()
        ok = sum(r["status"] == "ok" for r in records.values())
        points = marks.get("points", t0 + wall) - t0
        busy = sum(r.get("wall_time_s", 0.0) for r in records.values()) / args.workers
        print(f"run_point in this process: {per_run * 1e3:.0f} ms per run (median of {len(times)})")
        print(f"baseline (runs / workers): {baseline:.1f} s")
        print(f"study wall time:           {wall:.1f} s  ({ok} of {len(records)} ok)")
        print(f"  cluster + points:        {points:.1f} s (workers busy {busy:.1f} s each, "
              f"{busy / points:.0%}; {busy * args.workers / len(records) * 1e3:.0f} ms per run there)")
        print(f"  runs.csv, figures, analysis, summary: {wall - points:.1f} s")
        print(f"ratio study / baseline:    {wall / baseline:.2f}")
        points_cpu = marks.get("points_cpu", cpu0 + cpu) - cpu0
        idle = points_cpu / args.workers + (cpu - points_cpu)
        print(f"CPU time of the study:     {cpu:.1f} s in all its processes ({points_cpu:.1f} s cluster "
              f"+ points, {cpu - points_cpu:.1f} s report)")
        print(f"idle-machine estimate:     {idle:.1f} s (points' CPU / {args.workers} workers + report's)")
        print(f"load average (1, 5, 15 min): before {' '.join(f'{x:.1f}' for x in load_before)}, "
              f"after {' '.join(f'{x:.1f}' for x in load_after)} ({os.cpu_count()} cores)")
        if args.samples == 256 and args.seconds == 1.0 and args.workers == 2:
            print(f"target < {TARGET_S:.0f} s: {'met' if wall < TARGET_S else 'NOT met'} by the wall time; "
                  f"{'met' if idle < TARGET_S else 'NOT met'} by the idle-machine estimate "
                  f"(at most {cpu:.0f} s if nothing ran in parallel)")
        print((work / "out" / "summary.md").read_text().split("## Sensitivity", 1)[-1][:1500])
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
