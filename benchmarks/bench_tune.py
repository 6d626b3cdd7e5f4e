"""esoservo tune on the example motor of docs/your_motor.md (issue 15): its wall time, with the
native builds, against the 60 s target; and the time of one verification-length run of the
tuned scenario in the same process, as the baseline the ratio is printed against.

    python benchmarks/bench_tune.py [--counts 4096]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = REPO / "tests" / "data" / "motor_example.toml"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--counts", type=int, default=0, help="encoder counts per revolution (0: none)")
    args = parser.parse_args(argv)
    from esoservo.tune.command import tune
    from esoservo.tune.scenario import ensure_fmus, run
    with tempfile.TemporaryDirectory() as tmp:
        motor = Path(tmp) / "motor.toml"
        text = EXAMPLE.read_text()
        if args.counts:
            text += f"[sensor]\ncounts_per_rev = {args.counts}\n"
        motor.write_text(text)
        fmus = ensure_fmus(Path(tmp) / "fmus")
        run_once = None
        start = time.perf_counter()
        code = tune(motor, Path(tmp) / "out", fmu_dir=fmus, log=lambda text: None)
        seconds = time.perf_counter() - start
        if code == 0:
            start = time.perf_counter()
            run(Path(tmp) / "out" / "scenario.toml")
            run_once = time.perf_counter() - start
    print(f"tune, example motor, {args.counts or 'no'} encoder counts: {seconds:.1f} s "
          f"(target < 60 s), exit {code}")
    if run_once:
        print(f"one verification run: {run_once:.2f} s; tune / run = {seconds / run_once:.1f}")
    return 0 if code == 0 and seconds < 60.0 else 1


if __name__ == "__main__":
    sys.exit(main())
