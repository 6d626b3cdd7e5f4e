"""`esoservo reproduce`: build the FMUs, run the paper's six cases in parallel processes (each
one run of runs/run.py), write the paper's figures, metrics.md and metrics.json."""
from __future__ import annotations

import os
import signal
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from esoservo.base import paths
from esoservo.base.paths import SCENARIOS as SCENARIO_DIR
from esoservo.controller_fmu.laws import LAWS   # the one list of laws
from esoservo.runs import workspace
from esoservo.runs.commandline import release_fmus
from esoservo.runs.run import run_one

PAPER_RUNS = [f"case{c}_{law.key}" for c in (1, 2) for law in LAWS if law.in_paper]


def _reproduce_worker(args):
    from esoservo.base import tempdirs
    from esoservo.cosim import interrupt
    interrupt.install()   # a worker stops cleanly on SIGINT/SIGTERM too
    name, out_dir, overrides, native, scenario_dir, fmus = args
    try:
        return name, run_one(Path(scenario_dir) / f"{name}.toml", Path(out_dir) / name, overrides,
                             progress=False, native=native, fmus=fmus)
    finally:   # a pool's worker process ends without running atexit: clean up now
        release_fmus()
        tempdirs.remove_all()


def reproduce(out_dir: Path, overrides: dict | None = None, jobs: int = 2,
              build: bool = True, native: bool = False, scenario_dir: Path = SCENARIO_DIR,
              fmus: Path | None = None, formats=("png",)) -> dict:
    """Build the FMUs, run the paper's six cases (in parallel processes), write figures and metrics.md.

    scenario_dir: the folder of the paper's scenarios (default: the shipped ones). Our FMUs are
    built into `fmus` (default: ./fmus for the shipped scenarios, else the fmus/ folder beside
    scenario_dir, which its scenarios name as ../fmus/...)."""
    from esoservo.cosim import read_csv
    from esoservo.runs.figures import paper_figures
    from esoservo.runs.metrics import markdown_table

    from esoservo.cosim.outdir import OutputFolder
    from esoservo.cosim.outdir import json_bytes

    out_dir = Path(out_dir)
    with OutputFolder(out_dir) as folder:
        folder.begin()
        if fmus is not None or workspace.is_shipped(scenario_dir):
            fmu_dir = paths.fmu_dir(fmus)
        else:
            fmu_dir = Path(scenario_dir).absolute().parent / "fmus"
        if build:
            from esoservo.build.python_fmi2 import build_all
            for fmu in build_all(fmu_dir):
                print(f"built {fmu}")
            if native:
                from esoservo.build.native import build_all_native
                for fmu in build_all_native(fmu_dir / "native", versions=(2,)):
                    print(f"built {fmu}")
        work = [(name, str(out_dir), overrides or {}, native, str(scenario_dir), str(fmu_dir))
                for name in PAPER_RUNS]
        metrics = {}
        if jobs > 1:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                try:
                    for name, m in pool.map(_reproduce_worker, work):
                        metrics[name] = m
                        print(f"{name}: max|z1| = {m['max_abs_z1']:.3g} rad, wall {m['wall_time']:.1f} s")
                except KeyboardInterrupt:
                    # stop the workers too (SIGTERM: a worker that got Ctrl-C's SIGINT as
                    # well stops once, cleanly); each writes its partial result
                    for process in list(getattr(pool, "_processes", {}).values()):
                        try:
                            os.kill(process.pid, signal.SIGTERM)
                        except (OSError, AttributeError):
                            pass
                    pool.shutdown(wait=True, cancel_futures=True)
                    raise
        else:
            for item in work:
                name, m = _reproduce_worker(item)
                metrics[name] = m
                print(f"{name}: max|z1| = {m['max_abs_z1']:.3g} rad, wall {m['wall_time']:.1f} s")
        results = {name: read_csv(out_dir / name / "result.csv") for name in PAPER_RUNS}
        figures = paper_figures(results, out_dir, formats)
        table = ("# Metrics of the paper's six runs\n\nUnits: rad, V, rad/s2, s. z1 = x1d - theta "
                 "(the controller's tracking error); RMS after 5 s; chattering = mean |u_k - u_(k-1)| "
                 "over the samples; \"-\": does not apply (a law without a robust gain has no beta_hat; "
                 "a fixed one is marked so).\n\n" + markdown_table(metrics, {n: n.split("_", 1)[1] for n in metrics}))
        for f in figures:
            folder.add(Path(f).name)
        folder.write("metrics.md", table.encode())
        folder.write("metrics.json", json_bytes(metrics))
        for name in PAPER_RUNS:   # each case's own run.json names (and checks) its files
            folder.add(f"{name}/run.json")
        folder.finish({"command": "reproduce", "runs": PAPER_RUNS, "completed": True,
                       "overrides": overrides or {}})
    print(table)
    for f in figures:
        print(f"wrote {f}")
    return metrics
