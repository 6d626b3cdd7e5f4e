"""esoservo tune on the datasheet motor of issue 25 (tests/data/datasheet_motor.toml: sample_time
left out, 4000 counts): the linear screening of the rules' whole grid (every sample time tune
may try) by the fast path and by the python-control path it replaced, measured in the same run
with the ratio printed (target: the fast screening well under 15 s); then the whole tune with
the native builds, against the 15 s target; and one verification-length run of the tuned
scenario, as the baseline of tune's wall time. The load average (1 min) is printed before and
after: on 2 shared cores it decides the wall time.

    python benchmarks/bench_tune.py [--motor FILE] [--counts N] [--law ofceso|dofc|pid|ladrc]
                                    [--cluster] [--quick]

--quick (tests/test_benchmarks.py runs it): the screening at the 0.2 ms grid only, both paths,
and the tune of datasheet_motor_ts.toml (sample_time 0.2 ms); no targets.

--cluster also measures what refine's rule for the local Dask cluster (esoservo/tune/refine.py,
use_cluster) assumes: the cluster's start-up with each worker's first run (CLUSTER_START_S) and
a warm run on a worker against one here (CLUSTER_RUN_FACTOR), with the native and the Python
builds, and prints from how many runs on the cluster would be faster.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DATASHEET = REPO / "tests" / "data" / "datasheet_motor.toml"
DATASHEET_TS = REPO / "tests" / "data" / "datasheet_motor_ts.toml"
TARGET_S = 15.0        # s, the bound for the screening and for the whole tune


def measure_screening(motor_path: Path, law: str, only_ts: float | None = None) -> tuple[float, float]:
    """(fast s, python-control s): the screening of every gain set of the rules' grid at the
    motor's sample times (only_ts: that one), both paths, after a warm-up of the fast one."""
    from esoservo.tune import rules
    from esoservo.tune.laws import tune_law
    from esoservo.tune.motorfile import read_motor_file
    from esoservo.tune.nominal import nominal_model
    motor = read_motor_file(motor_path)
    nominal, _ = nominal_model(motor)
    times = [only_ts] if only_ts else rules.sample_times(motor)
    grids = {Ts: list(tune_law(law).gain_sets(motor, nominal, Ts)) for Ts in times}
    rules.predict_many(law, grids[times[0]][:2], motor, nominal, times[0])     # imports, caches
    seconds = {}
    for fast in (True, False):
        start = time.perf_counter()
        for Ts, gains in grids.items():
            rules.predict_many(law, gains, motor, nominal, Ts, fast=fast)
        seconds[fast] = time.perf_counter() - start
    n = sum(map(len, grids.values()))
    print(f"screening of {n} gain sets ({', '.join(f'{Ts:g} s' for Ts in times)}): fast path "
          f"{seconds[True]:.2f} s, python-control path {seconds[False]:.2f} s; "
          f"python-control / fast = {seconds[False] / seconds[True]:.1f}")
    return seconds[True], seconds[False]


def _load() -> str:
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def measure_cluster(scenario: Path, motor, workers: int) -> None:
    """Start-up, first and warm runs on a local Dask cluster against runs here."""
    from esoservo.study import connect
    from esoservo.tune import refine
    for native in (True, False):
        label = "native" if native else "Python"
        refine.run_trial(str(scenario), motor, native)          # this process warm
        here = min(refine.run_trial(str(scenario), motor, native)[1] for _ in range(3))
        start = time.perf_counter()
        client, cluster = connect(workers=workers)
        try:
            client.gather([client.submit(refine.run_trial, str(scenario), motor, native, pure=False)
                           for _ in range(workers)])
            up = time.perf_counter() - start
            rounds = 3
            start = time.perf_counter()
            client.gather([client.submit(refine.run_trial, str(scenario), motor, native, pure=False)
                           for _ in range(rounds * workers)])
            per_round = (time.perf_counter() - start) / rounds
        finally:
            client.close()
            cluster.close()
        factor = per_round / here
        gain = here * (1.0 - factor / workers)              # s saved per run on the cluster
        breakeven = math.ceil(up / gain) if gain > 0 else math.inf
        print(f"{label} builds: one run here {here:.3f} s; cluster of {workers} up with each "
              f"worker's first run {up:.1f} s (refine assumes {refine.CLUSTER_START_S:g} s); a round "
              f"of {workers} warm runs there {per_round:.3f} s = {factor:.2f} x a run here "
              f"(refine assumes {refine.CLUSTER_RUN_FACTOR:g}); the cluster is faster from about "
              f"{breakeven} runs; {_load()}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--motor", type=Path, default=None,
                        help="the motor file (default: the datasheet motor of issue 25)")
    parser.add_argument("--counts", type=int, default=None,
                        help="encoder counts per revolution instead of the file's (0: none)")
    parser.add_argument("--law", choices=("ofceso", "dofc", "pid", "ladrc"), default="ofceso")
    parser.add_argument("--cluster", action="store_true", help="measure the Dask rule's figures too")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="workers of the measured cluster (default: one per core)")
    parser.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py "
                        "runs it): the 0.2 ms screening and the tune at 0.2 ms, no cluster, no targets")
    args = parser.parse_args(argv)
    if args.quick:
        args.cluster = False
    from esoservo.tune.command import tune
    from esoservo.tune.motorfile import read_motor_file
    from esoservo.tune.scenario import run
    from _our_fmus import current_fmus
    source = args.motor or (DATASHEET_TS if args.quick else DATASHEET)
    print(f"before: {_load()} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        motor = Path(tmp) / "motor.toml"
        text = source.read_text()
        if args.counts is not None:
            import re
            text = re.sub(r"(?m)^counts_per_rev = \d+", f"counts_per_rev = {args.counts}", text)
            if "counts_per_rev" not in text:
                text += f"[sensor]\ncounts_per_rev = {args.counts}\n"
        motor.write_text(text)
        law = args.law.upper()
        fast, _ = measure_screening(motor, law, 2e-4 if args.quick else None)
        fmus = current_fmus()     # ./fmus, built there unless current (kept for the next run)
        run_once = None
        start = time.perf_counter()
        code = tune(motor, Path(tmp) / "out", law=args.law, fmu_dir=fmus, log=lambda text: None,
                    stage=lambda text: None)
        seconds = time.perf_counter() - start
        scenario = Path(tmp) / "out" / ("scenario.toml" if code == 0 else "best_attempt.toml")
        if scenario.is_file():
            start = time.perf_counter()
            run(scenario)
            run_once = time.perf_counter() - start
        print(f"tune --law {args.law}, {source.name}, {read_motor_file(motor).counts_per_rev or 'no'} "
              f"encoder counts: {seconds:.1f} s (target < {TARGET_S:g} s), exit {code}; after: {_load()}")
        if run_once:
            print(f"one run of {scenario.name}: {run_once:.2f} s; tune / run = {seconds / run_once:.1f}")
        if args.cluster and scenario.is_file():
            measure_cluster(scenario, read_motor_file(motor), args.workers)
    met_expected = code == 0 or args.law == "dofc"     # DOFC cannot meet 2 mrad here (exit 1)
    in_time = args.quick or (seconds < TARGET_S and fast < TARGET_S)
    return 0 if in_time and met_expected else 1


if __name__ == "__main__":
    sys.exit(main())
