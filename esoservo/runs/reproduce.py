"""`esoservo reproduce`: build our FMUs whose sources changed (esoservo.build.stamp), run the
paper's six cases in parallel processes (each one run of runs/run.py, recording what the
figures need as result.npy), write the paper's figures, metrics.md and metrics.json.

Ctrl-C (SIGINT) or SIGTERM stops the running cases (each writes its partial result) and starts
no other: the parent tells the workers through an Event and a worker interrupted once starts
nothing more."""
from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from esoservo.base import paths
from esoservo.base.paths import SCENARIOS as SCENARIO_DIR
from esoservo.controller_fmu.laws import LAWS   # the one list of laws
from esoservo.runs import workspace
from esoservo.runs.commandline import release_fmus
from esoservo.runs.run import run_one

PAPER_RUNS = [f"case{c}_{law.key}" for c in (1, 2) for law in LAWS if law.in_paper]
# each case records what the figures read (figures.PAPER_COLUMNS, every sample) as NumPy:
# 40 bytes a row against about 170 for the scenarios' ten columns as CSV; the metrics come from
# every macro step as the run streams (runs/metrics.MetricsSink), whatever is recorded
RESULT_FILE = "result.npy"

_stop = [None]        # the pool's Event, set once the parent is interrupted
_stopped = [None]     # the signal that interrupted this worker: it starts no further case
_running = [False]    # a case is running in this worker
_reached = [None]     # the pool's shared array: the simulated time [s] each case has reached


class _Reached:
    """A sink of a case's recorded blocks (esoservo.cosim.simulate): report(the time reached, s)
    after each block, for the progress bar."""

    def __init__(self, report):
        self.report = report

    def open(self, columns, kinds):
        pass

    def write(self, block):
        if len(block):
            self.report(float(block[-1, 0]))


def _init_worker(stop, reached) -> None:
    """A pool worker: our SIGINT/SIGTERM handling (esoservo.cosim.interrupt) while a case runs;
    a signal between cases (waiting for the next one) only stops it from starting another."""
    from esoservo.cosim import interrupt
    interrupt.install()
    during_a_run = {s: signal.getsignal(s) for s in interrupt.SIGNALS}

    def on_signal(signum, frame):
        _stopped[0] = _stopped[0] or signum
        if _running[0]:
            during_a_run[signum](signum, frame)
    for s in interrupt.SIGNALS:
        signal.signal(s, on_signal)
    _stop[0], _reached[0] = stop, reached


def _reproduce_worker(args):
    """(name, metrics) of one case; (name, None) when the parent was interrupted before it began;
    Interrupted when this worker was (by a signal of its own while it waited)."""
    from esoservo.base import tempdirs
    from esoservo.cosim import Interrupted
    index, name, out_dir, overrides, native, scenario_dir, fmus = args
    if _stopped[0] is not None:
        raise Interrupted(_stopped[0])
    if _stop[0] is not None and _stop[0].is_set():
        return name, None    # the parent no longer reads results
    _running[0] = True
    try:
        sinks = () if _reached[0] is None else \
            [_Reached(lambda t, slots=_reached[0]: slots.__setitem__(index, t))]
        return name, run_one(Path(scenario_dir) / f"{name}.toml", Path(out_dir) / name, overrides,
                             progress=False, native=native, fmus=fmus, result_file=RESULT_FILE,
                             sinks=sinks)
    except KeyboardInterrupt as stop:   # esoservo's Interrupted too: no other case starts anywhere
        _stopped[0] = _stopped[0] or getattr(stop, "signum", signal.SIGINT)
        if _stop[0] is not None:
            _stop[0].set()
        raise
    finally:   # a pool's worker process ends without running atexit: clean up now
        _running[0] = False
        release_fmus()
        tempdirs.remove_all()


def _case_line(name: str, m: dict, seconds: float) -> str:
    return f"{name}: max|z1| = {m['max_abs_z1']:.3g} rad, done after {seconds:.0f} s"


class _Slots:
    """The in-process stand-in of the pool's shared array: setting a slot redraws the bar."""

    def __init__(self, reached, redraw):
        self.reached, self.redraw = reached, redraw

    def __setitem__(self, index, value):
        self.reached[index] = value
        self.redraw()


def _say(line: str) -> None:
    """A line on stdout that a progress bar on stderr (tqdm) leaves intact."""
    from tqdm import tqdm
    tqdm.write(line, file=sys.stdout)


def _run_cases(work, jobs: int, times) -> dict:
    """{name: metrics} of the cases in `work`, `jobs` at a time; a line as each one ends and a
    progress bar on a terminal (esoservo.base.progress) in simulated seconds (times: each case's
    (start, stop) time, s). Ctrl-C / SIGTERM: the running cases stop (each writes its partial
    result), no other starts, and the interrupt is raised."""
    from concurrent.futures import FIRST_COMPLETED, wait

    from esoservo.base.progress import progress
    done = {}
    start = time.monotonic()
    shown = [0]      # simulated seconds the bar shows

    spans = [stop - begin for begin, stop in times]

    def show(bar, reached):   # reached: the time [s] each case got to (0: not begun)
        total = int(sum(max(0.0, min(t - begin, stop - begin)) if t else 0.0
                        for t, (begin, stop) in zip(reached, times)))   # whole seconds
        bar.update(total - shown[0])
        shown[0] = total
    with progress(total=int(sum(spans)), desc="reproduce (simulated)", unit="s") as bar:
        if jobs <= 1:
            _stop[0], _stopped[0], _reached[0] = None, None, None
            reached = [0.0] * len(work)
            for item in work:
                index = item[0]
                _reached[0] = _Slots(reached, lambda: show(bar, reached))
                try:
                    name, m = _reproduce_worker(item)
                finally:
                    _reached[0] = None
                done[name] = m
                reached[index] = times[index][1]
                show(bar, reached)
                _say(_case_line(name, m, time.monotonic() - start))
            return done
        context = multiprocessing.get_context()
        stop, reached = context.Event(), context.Array("d", len(work), lock=False)
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_init_worker,
                                 initargs=(stop, reached)) as pool:
            futures = {pool.submit(_reproduce_worker, item): item[0] for item in work}
            pending = set(futures)
            try:
                while pending:
                    finished, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                    for future in finished:
                        name, m = future.result()
                        done[name] = m
                        reached[futures[future]] = times[futures[future]][1]
                        _say(_case_line(name, m, time.monotonic() - start))
                    show(bar, list(reached))
            except KeyboardInterrupt:
                # first: no worker starts another case; then stop the running ones (SIGTERM: a
                # worker that got Ctrl-C's SIGINT as well stops once, cleanly); each writes its
                # partial result
                stop.set()
                for future in pending:
                    future.cancel()
                for process in list(getattr(pool, "_processes", {}).values()):
                    try:
                        os.kill(process.pid, signal.SIGTERM)
                    except (OSError, AttributeError):
                        pass
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    return done


def reproduce(out_dir: Path, overrides: dict | None = None, jobs: int = 2,
              build: bool = True, native: bool = False, scenario_dir: Path = SCENARIO_DIR,
              fmus: Path | None = None, formats=("png",)) -> dict:
    """Build the FMUs whose sources changed (esoservo.build.stamp), run the paper's six cases (in
    parallel processes), write figures, metrics.md and metrics.json.

    scenario_dir: the folder of the paper's scenarios (default: the shipped ones). Our FMUs are
    built into `fmus` (default: ./fmus for the shipped scenarios, else the fmus/ folder beside
    scenario_dir, which its scenarios name as ../fmus/...)."""
    from esoservo.runs.figures import PAPER_COLUMNS, paper_figures, read_result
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
            from esoservo.build import stamp
            stamp.build_all(fmu_dir, versions=(2,), kinds=("python", "native") if native else ("python",),
                            report=lambda fmu, built: print(stamp.report_line(fmu, built), flush=True))
        overrides = {"simulation.record": ", ".join(PAPER_COLUMNS), **(overrides or {})}
        work = [(index, name, str(out_dir), overrides, native, str(scenario_dir), str(fmu_dir))
                for index, name in enumerate(PAPER_RUNS)]
        plans = [_plan(Path(scenario_dir) / f"{name}.toml", overrides, fmu_dir) for name in PAPER_RUNS]
        print(f"reproduce: {len(PAPER_RUNS)} cases, {sum(p[2] for p in plans):,} rows, about "
              f"{sum(p[3] for p in plans) / 1e6:,.0f} MB of {RESULT_FILE} into {out_dir}", flush=True)
        done = _run_cases(work, jobs, [p[:2] for p in plans])
        metrics = {name: done[name] for name in PAPER_RUNS}
        results = {name: read_result(out_dir / name / RESULT_FILE) for name in PAPER_RUNS}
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
                       "overrides": overrides})
    print(table)
    for f in figures:
        print(f"wrote {f}")
    return metrics


def _plan(scenario_path, overrides, fmus) -> tuple[float, float, int, int]:
    """A case as it will run (overrides included): (start, stop) time [s], the rows it records
    and the bytes of its result.npy (a header, then 8 bytes a value)."""
    from esoservo.cosim.result import NpySink
    from esoservo.cosim.scenario import output_size_of
    scenario = workspace.load(scenario_path, overrides, fmus=fmus)
    rows, columns, _, _ = output_size_of(scenario)
    settings = scenario.settings
    return (float(settings.get("start_time", 0.0)), float(settings["stop_time"]), rows,
            NpySink.HEADER_BYTES + 8 * rows * columns)
