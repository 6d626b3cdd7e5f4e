"""esoservo tune on the example motor of docs/your_motor.md (issue 15): its wall time, with the
native builds, against the 60 s target; and the time of one verification-length run of the
tuned scenario in the same process, as the baseline the ratio is printed against. The load
average (1 min) is printed before and after: on 2 shared cores it decides the wall time.

    python benchmarks/bench_tune.py [--counts 4096] [--law ofceso|dofc|pid] [--cluster] [--quick]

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
EXAMPLE = REPO / "tests" / "data" / "motor_example.toml"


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
    parser.add_argument("--counts", type=int, default=0, help="encoder counts per revolution (0: none)")
    parser.add_argument("--law", choices=("ofceso", "dofc", "pid"), default="ofceso")
    parser.add_argument("--cluster", action="store_true", help="measure the Dask rule's figures too")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="workers of the measured cluster (default: one per core)")
    parser.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py "
                        "runs it): the tune and its run, no cluster, no 60 s target")
    args = parser.parse_args(argv)
    if args.quick:
        args.cluster = False
    from esoservo.tune.command import tune
    from esoservo.tune.motorfile import read_motor_file
    from esoservo.tune.scenario import ensure_fmus, run
    print(f"before: {_load()} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        motor = Path(tmp) / "motor.toml"
        text = EXAMPLE.read_text()
        if args.counts:
            text += f"[sensor]\ncounts_per_rev = {args.counts}\n"
        motor.write_text(text)
        fmus = ensure_fmus(Path(tmp) / "fmus")
        run_once = None
        start = time.perf_counter()
        code = tune(motor, Path(tmp) / "out", law=args.law, fmu_dir=fmus, log=lambda text: None)
        seconds = time.perf_counter() - start
        scenario = Path(tmp) / "out" / ("scenario.toml" if code == 0 else "best_attempt.toml")
        if scenario.is_file():
            start = time.perf_counter()
            run(scenario)
            run_once = time.perf_counter() - start
        print(f"tune --law {args.law}, example motor, {args.counts or 'no'} encoder counts: "
              f"{seconds:.1f} s (target < 60 s), exit {code}; after: {_load()}")
        if run_once:
            print(f"one run of {scenario.name}: {run_once:.2f} s; tune / run = {seconds / run_once:.1f}")
        if args.cluster and scenario.is_file():
            measure_cluster(scenario, read_motor_file(motor), args.workers)
    met_expected = code == 0 or args.law == "dofc"     # DOFC cannot meet 2 mrad here (exit 1)
    return 0 if (seconds < 60.0 or args.quick) and met_expected else 1


if __name__ == "__main__":
    sys.exit(main())
