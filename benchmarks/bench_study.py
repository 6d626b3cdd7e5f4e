"""Throughput of `esoservo study`: runs per hour of the Monte Carlo study (studies/monte_carlo.toml,
shortened) with 1 and 2 Dask workers, measured side by side in this run, and where a run's
time goes.

Prints:
  * runs per hour in this process (--workers 0), on a LocalCluster of 1 and of 2 worker
    processes, and with FMPy's parameter-variation recipe (dask.bag on the multiprocessing
    scheduler, 2 processes, same run function); the ratio 2 workers / 1 worker (target >= 1.8);
  * the per-run overhead against a run of --seconds simulated seconds: load_scenario, the part of
    simulate outside the stepping loop (instantiate, initialize, free), metrics, and scheduling +
    storing (the client's time per point minus the workers' time), as % of the loop (target < 5 %);
  * instantiate + free against fmi2Reset on a live instance (what a reused FMU would cost).

    python benchmarks/bench_study.py [--seconds 1] [--points 24] [--repeat 1] [--native] [--quick]

The clusters are started before the clock starts and each worker runs one point first, so
start-up and the first load of the FMUs are not counted (a study runs thousands of points).
"""
from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from esoservo.base.paths import STUDIES
from esoservo.study import connect, load_study, run_point
from _our_fmus import current_fmus   # benchmarks/: the script's folder

STUDY = STUDIES / "monte_carlo.toml"


def throughput(study, points, workers, run=run_point):
    """Runs per hour over `points` on a fresh LocalCluster of `workers` (0: in this process),
    and the rows; run(scenario, overrides, spec) runs a point (each worker warms up with
    run_point, so its FMUs are loaded before the clock starts)."""
    spec, scenario = study.spec(), str(study.scenario)
    if workers == 0:
        run_point(scenario, points[0].overrides, spec)       # warm: the FMUs loaded once
        t0 = time.perf_counter()
        rows = [run(scenario, p.overrides, spec) for p in points]
        return 3600 * len(points) / (time.perf_counter() - t0), rows
    from distributed import wait
    client, cluster = connect(workers=workers)
    try:
        warm = [client.submit(run_point, scenario, points[0].overrides, spec, pure=False,
                              workers=[w]) for w in client.scheduler_info()["workers"]]
        wait(warm)
        t0 = time.perf_counter()
        futures = [client.submit(run, scenario, p.overrides, spec, pure=False) for p in points]
        rows = client.gather(futures)
        return 3600 * len(points) / (time.perf_counter() - t0), rows
    finally:
        client.close()
        cluster.close()


def _bag_run(args):
    return run_point(*args)


def fmpy_recipe(study, points, workers=2):
    """FMPy's parameter_variation example: dask.bag mapped on the multiprocessing scheduler."""
    import dask.bag as db
    spec, scenario = study.spec(), str(study.scenario)
    t0 = time.perf_counter()
    rows = db.from_sequence([(scenario, p.overrides, spec) for p in points],
                            npartitions=len(points)).map(_bag_run).compute(
        scheduler="processes", num_workers=workers)
    return 3600 * len(points) / (time.perf_counter() - t0), rows


def overhead(study, point, repeats=5):
    """CPU seconds per run outside the stepping loop, by part, in this process (CPU time, not
    wall time: the machine is shared). The part of simulate outside the loop is the CPU time of
    a run of one step; the loop is the CPU time of the whole run minus that."""
    from esoservo.cosim import run_scenario
    from esoservo.study import load_point_scenario, measure_point
    spec = study.spec()
    one_step = dict(point.overrides)
    step = load_point_scenario(study.scenario, point.overrides, study.native, spec.get("fmus")).settings["step_size"]
    one_step["simulation.stop_time"] = repr(step)
    one_step["simulation.output_interval"] = repr(step)
    run_point(str(study.scenario), point.overrides, spec)
    cpu = time.process_time
    load, setup, measure, whole = [], [], [], []
    for _ in range(repeats):
        t0 = cpu()
        scenario = load_point_scenario(study.scenario, point.overrides, study.native, spec.get("fmus"))
        t1 = cpu()
        result = run_scenario(scenario, progress=False)
        t2 = cpu()
        measure_point(result, spec)
        t3 = cpu()
        short = load_point_scenario(study.scenario, one_step, study.native, spec.get("fmus"))
        t4 = cpu()
        run_scenario(short, progress=False)
        t5 = cpu()
        load.append(t1 - t0)
        whole.append(t2 - t1)
        measure.append(t3 - t2)
        setup.append(t5 - t4)
    parts = {k: statistics.median(v) for k, v in
             (("load_scenario", load), ("simulate outside the loop", setup), ("metrics", measure))}
    parts["loop"] = statistics.median(whole) - parts["simulate outside the loop"]
    return parts


def reset_vs_instantiate(fmu_path, repeats=20):
    """Seconds per instantiate+free (what each run does) and per fmi2Reset of a live instance."""
    from esoservo.cosim.instance import Instance
    from fmpy.model_description import read_model_description
    md = read_model_description(str(fmu_path))
    t0 = time.perf_counter()
    for _ in range(repeats):
        inst = Instance("probe", fmu_path, model_description=md)
        inst.instantiate()
        inst.setup(0.0, 1.0)
        inst.close()
    fresh = (time.perf_counter() - t0) / repeats
    inst = Instance("probe", fmu_path, model_description=md)
    inst.instantiate()
    t0 = time.perf_counter()
    for _ in range(repeats):
        status = inst.calls.reset()
        assert status <= 1, f"{inst.calls.name('Reset')} returned {status}"
        inst.setup(0.0, 1.0)
    reset_time = (time.perf_counter() - t0) / repeats
    inst.close()
    return fresh, reset_time


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per run")
    ap.add_argument("--points", type=int, default=24, help="points per configuration")
    ap.add_argument("--native", action="store_true", help="our FMUs' native (C) builds")
    ap.add_argument("--repeat", type=int, default=1, help="measure each configuration N times, "
                    "interleaved, and keep the best (for a busy machine)")
    ap.add_argument("--quick", action="store_true", help="a run of seconds (tests/test_benchmarks.py runs it): short runs, one round: 4 points of 0.05 s")
    args = ap.parse_args()
    if args.quick:
        args.seconds, args.points, args.repeat = 0.05, 4, 1
    current_fmus(kinds=("python", "native") if args.native else ("python",))   # ./fmus, built unless current
    study = load_study(STUDY, {"simulation.stop_time": repr(args.seconds)}, native=args.native)
    points = study.points[:args.points]
    print(f"{STUDY.name}, first {len(points)} points, {args.seconds:g} s simulated per run "
          f"({'native' if args.native else 'Python'} FMUs)")

    parts = overhead(study, points[0])
    loop = parts["loop"]
    print(f"\nper-run CPU time in one process (median of 5), against the loop's {loop * 1e3:.1f} ms:")
    for name, sec in parts.items():
        if name != "loop":
            print(f"  {name:28s} {sec * 1e3:7.2f} ms  {100 * sec / loop:5.1f} %")

    rates = {}
    for workers in [0, 1, 2] * args.repeat:   # interleaved; the best of each (the machine is shared)
        rate, rows = throughput(study, points, workers)
        if rate <= rates.get(workers, 0.0):
            continue
        rates[workers] = rate
        bad = sum(r["status"] != "ok" for r in rows)
        worker_time = statistics.mean(r["wall_time_s"] for r in rows)
        per_point = 3600 / rate * max(workers, 1)
        print(f"  workers={workers}: {rate:8.0f} runs/h  (a run: {worker_time * 1e3:.1f} ms in the "
              f"worker, {per_point * 1e3:.1f} ms per point and worker; scheduling, storing and idle "
              f"{100 * (per_point - worker_time) / loop:+.1f} % of the loop)"
              + (f", {bad} not ok" if bad else ""))
    rate_bag, _ = fmpy_recipe(study, points)
    print(f"  fmpy recipe (dask.bag, processes=2): {rate_bag:8.0f} runs/h")
    print(f"  load average (1 min) now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          "(other processes share them)")
    print(f"\nratio 2 workers / 1 worker: {rates[2] / rates[1]:.2f}  (target >= 1.8)")
    print(f"ratio 2 workers / fmpy recipe: {rates[2] / rate_bag:.2f}")

    from esoservo.base.paths import fmu_dir
    folder = Path(study.spec().get("fmus") or fmu_dir())   # where the study's runs took our FMUs
    plant = folder / ("native/DCMotor.fmu" if args.native else "DCMotor.fmu")
    fresh, reset = reset_vs_instantiate(plant)
    print(f"\n{plant.name}: instantiate + free {fresh * 1e3:.2f} ms, fmi2Reset {reset * 1e3:.2f} ms "
          f"(per run, one of three FMUs)")


if __name__ == "__main__":
    main()
