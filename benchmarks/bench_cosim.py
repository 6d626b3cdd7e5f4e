"""Speed of the three-FMU loop (Trajectory + ESOController + DCMotor, case 1, OFCESO).

Prints, measured side by side in this run on the same FMUs:
  * microseconds per macro step of our master (cosim), of fmpy.ssp's simulate_ssp,
    and of the plain Python loop of the physics modules (esoservo.verify.plain_loop);
  * the ratios that the targets are about (ours / fmpy.ssp <= 0.5, ours / plain <= 2);
  * the cost of the divergence guard: our master with and without its checks (best of 3,
    interleaved);
  * optionally (--full) the wall time of case 2's 500,000 steps;
  * memory: the peak traced by tracemalloc during our master's loop for two run
    lengths; equal peaks mean the loop does not allocate per step.

    python benchmarks/bench_cosim.py [--seconds 2] [--full] [--quick]
"""
from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from pathlib import Path

from esoservo.cosim import run_scenario
from esoservo.runs.workspace import load as load_scenario   # shipped scenarios, our FMUs in ./fmus
from esoservo.base.paths import SCENARIOS as SCENARIO_DIR
from esoservo.verify.plain_loop import paper_case, run_plain_loop
from _our_fmus import current_fmus   # noqa: E402  (benchmarks/: the script's folder)
from esoservo.servo.paper import TS

SCENARIO = SCENARIO_DIR / "case1_ofceso.toml"


def ours(seconds: float, record: bool = True, algorithm: str = "gauss-seidel"):
    overrides = {"simulation.stop_time": repr(seconds), "simulation.algorithm": algorithm}
    if not record:   # two rows only: nothing preallocated in proportion to the run
        overrides["simulation.record"] = "plant.theta"
        overrides["simulation.output_interval"] = repr(seconds)
    result = run_scenario(load_scenario(SCENARIO, overrides), progress=False)
    return result.metadata["us_per_step"], result


def plain(seconds: float) -> float:
    t0 = time.perf_counter()
    run_plain_loop("OFCESO", seconds, **paper_case(1))
    return (time.perf_counter() - t0) / (seconds / TS) * 1e6


def fmpy_ssp(seconds: float) -> float | None:
    try:
        from fmpy.ssp.simulation import simulate_ssp
        from esoservo.cosim.ssp_export import export_ssp
    except ImportError as missing:
        print(f"  fmpy.ssp: skipped ({missing})")
        return None
    with tempfile.TemporaryDirectory() as tmp:
        ssp = Path(tmp) / "loop.ssp"
        export_ssp(load_scenario(SCENARIO), ssp)
        t0 = time.perf_counter()
        simulate_ssp(str(ssp), stop_time=seconds, step_size=TS)
        return (time.perf_counter() - t0) / (seconds / TS) * 1e6


def guard_cost(seconds: float, repeat: int = 3):
    """(us/step with the divergence guard and a [limits] entry, us/step with the guard's
    checks switched off), best of `repeat` interleaved runs of the recording loop."""
    import esoservo.cosim.guard as guard
    scenario = load_scenario(SCENARIO, {"simulation.stop_time": repr(seconds)})
    scenario.settings["limits"] = {"plant.theta": (-100.0, 100.0)}
    check, scan = guard.Guard.check, guard.Guard.scan
    on, off = [], []
    try:
        for _ in range(repeat):
            guard.Guard.check, guard.Guard.scan = check, scan
            on.append(run_scenario(scenario, progress=False).metadata["us_per_step"])
            guard.Guard.check = lambda self, rec, t: None
            guard.Guard.scan = lambda self, rec: None
            off.append(run_scenario(scenario, progress=False).metadata["us_per_step"])
    finally:
        guard.Guard.check, guard.Guard.scan = check, scan
    return min(on), min(off)


def peak_during_loop(seconds: float) -> int:
    tracemalloc.start()
    tracemalloc.reset_peak()
    ours(seconds, record=False)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated time per measurement (s)")
    parser.add_argument("--full", action="store_true", help="also time case 2's 500,000 steps")
    parser.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py runs it): short runs, one round")
    args = parser.parse_args()
    if args.quick:
        args.seconds, args.full = 0.2, False
    current_fmus(kinds=("python",))   # ./fmus: built there unless current (benchmarks/_our_fmus.py)

    n = int(round(args.seconds / TS))
    print(f"three-FMU loop, case 1 OFCESO, {n} macro steps of {TS * 1e3} ms")
    us_ours, _ = ours(args.seconds)
    us_ours_bare, _ = ours(args.seconds, record=False)
    us_plain = plain(args.seconds)
    us_ssp = fmpy_ssp(args.seconds)
    print(f"  ours (recording 9 variables every step): {us_ours:8.1f} us/step")
    print(f"  ours (recording start and end only)    : {us_ours_bare:8.1f} us/step")
    print(f"  plain Python loop of the physics       : {us_plain:8.1f} us/step")
    if us_ssp is not None:
        print(f"  fmpy.ssp.simulate_ssp                  : {us_ssp:8.1f} us/step")
        print(f"  ours / fmpy.ssp  = {us_ours / us_ssp:5.2f}   (target <= 0.5)")
    print(f"  ours / plain     = {us_ours / us_plain:5.2f}   (target <= 2)")
    print(f"  case 2 (500,000 steps) at this rate: {us_ours * 5e5 / 1e6:.1f} s (target < 20 s)")
    with_guard, without = guard_cost(args.seconds, repeat=1 if args.quick else 3)
    print(f"  divergence guard (+ a limit on plant.theta): {with_guard:.1f} us/step, its checks "
          f"off: {without:.1f} us/step, ratio {with_guard / without:5.3f}")

    peak_during_loop(args.seconds / 4)    # warm-up: imports, FMU loading, caches
    short, long_ = peak_during_loop(args.seconds / 4), peak_during_loop(args.seconds)
    print(f"memory: peak traced during the loop, {n // 4} steps: {short / 1024:.0f} KiB, "
          f"{n} steps: {long_ / 1024:.0f} KiB (growth {(long_ - short) / max(n - n // 4, 1):.2f} B/step)")

    if args.full:
        t0 = time.perf_counter()
        result = run_scenario(load_scenario(SCENARIO_DIR / "case2_ofceso.toml"), progress=False)
        print(f"case 2 OFCESO, 500,000 steps: {time.perf_counter() - t0:.1f} s wall, "
              f"{result.metadata['us_per_step']:.1f} us/step")


if __name__ == "__main__":
    main()
