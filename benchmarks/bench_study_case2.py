"""`esoservo study` of 500 runs of case 2 at its full horizon (100 s, 500,000 macro steps a
run) with the native builds on a local Dask cluster of 2 workers: wall time and runs per
hour, against the master's former Python loop (tests/loop_oracle.py, the loop of the issue's
"today") measured in the same run on the same cluster.

The runs are the first --runs points of studies/monte_carlo.toml (plant parameters drawn
within +-20 %, the three laws in turn), in a temporary project (our FMUs copied into it from
./fmus, built there unless current: benchmarks/_our_fmus.py). Prints:
  * `esoservo study` end to end (run_study: cluster start, the runs, runs.csv, figures,
    summary) for --runs points: wall seconds, runs per hour (target: 500 runs < 3 min), and
    the runs' stepping alone (their loop_time_s: the FMUs and the master's loop) divided by
    the workers, the floor of that wall time whatever the study machinery does;
  * the throughput of warm workers (the cluster started and each worker's FMUs loaded
    before the clock starts) with this master and with the former loop on --baseline-runs
    points, and their ratio;
  * the load average: other processes share the 2 cores.

    python benchmarks/bench_study_case2.py [--runs 500] [--baseline-runs 8] [--workers 2] [--quick]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from esoservo.base import paths
from esoservo.study import load_study, run_point, run_study

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_study import throughput  # noqa: E402  (warm workers, runs per hour)
from _our_fmus import current_fmus  # noqa: E402  (./fmus's, built there unless current)

TESTS = str(Path(__file__).resolve().parent.parent / "tests")
PROJECT = Path(tempfile.mkdtemp(prefix="bench-study-case2-"))
FMUS = PROJECT / "fmus"


def former_run_point(tests, scenario, overrides, spec):
    """run_point with the master's former Python loop (in the worker process)."""
    sys.path.insert(0, tests)
    from loop_oracle import python_loop
    with python_loop():
        return run_point(scenario, overrides, spec)


def former(scenario, overrides, spec):
    return former_run_point(TESTS, scenario, overrides, spec)


def same_metrics(a: dict, b: dict) -> bool:
    """Metric for metric the same number; NaN (a window the run does not reach: a short run's
    metrics after 5 s) the same as NaN, which == is not."""
    return a.keys() == b.keys() and all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=500, help="points of the study to run (default 500)")
    ap.add_argument("--baseline-runs", type=int, default=8,
                    help="points run with the former Python loop (default 8)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py runs it): short runs, one round: 4 runs of 0.2 s")
    args = ap.parse_args()
    if args.quick:
        args.runs, args.baseline_runs = 4, 1
    shutil.copytree(paths.SCENARIOS, PROJECT / "scenarios")
    current_fmus(FMUS)
    study = load_study(PROJECT / "scenarios" / "studies" / "monte_carlo.toml",
                       {"simulation.stop_time": "0.2"} if args.quick else None, native=True, fmus=FMUS)
    points = study.points[:args.runs]
    load0 = os.getloadavg()[0]
    print(f"{study.path.name}: {len(points)} runs of case 2, 100 s (500,000 steps) each, native "
          f"builds, LocalCluster of {args.workers} workers; load average {load0:.1f} on "
          f"{os.cpu_count()} cores at the start")

    t0 = time.perf_counter()
    records = run_study(study, PROJECT / "out", workers=args.workers, limit=args.runs,
                        progress=False, log=lambda text: None)
    wall = time.perf_counter() - t0
    bad = sum(r["status"] != "ok" for r in records.values())
    print(f"  esoservo study end to end: {wall:7.1f} s for {len(records)} runs "
          f"({3600 * len(records) / wall:7.0f} runs/h; {wall * 500 / len(records) / 60:.2f} min "
          f"for 500, target < 3 min)" + (f"; {bad} not ok" if bad else ""))
    # where the workers' time went: the stepping loop (the FMUs and the master's C loop) is
    # the floor of any study of these runs on this many cores; the rest is per run
    stepping = sum(r.get("loop_time_s", 0.0) for r in records.values())
    worker = sum(r.get("wall_time_s", 0.0) for r in records.values())
    print(f"  of the workers' time: the stepping {stepping:7.1f} s (on {args.workers} workers at "
          f"least {stepping / args.workers:6.1f} s, {stepping / len(records):.3f} s a run), the "
          f"rest of run_point {(worker - stepping) / len(records):.3f} s a run; end to end / "
          f"stepping on {args.workers} workers = {wall / (stepping / args.workers):.2f}")

    rate, rows = throughput(study, points[:4 * max(args.baseline_runs, args.workers)],
                            args.workers)
    before, before_rows = throughput(study, points[:args.baseline_runs], args.workers, former)
    same = all(same_metrics(a["metrics"], b["metrics"]) for a, b in zip(rows, before_rows))
    print(f"  warm workers, this master       : {rate:7.0f} runs/h")
    print(f"  warm workers, former Python loop: {before:7.0f} runs/h "
          f"({args.baseline_runs} runs; the same metrics: {same})")
    print(f"  this / former = {rate / before:5.2f}")
    print(f"  load average (1 min) at the end: {os.getloadavg()[0]:.1f}")
    shutil.rmtree(PROJECT, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
