"""Running a study: one point in a worker (plain data in, plain data out, never raises: a failure
is a status and a one-line reason), and the points without a stored result on Dask (or in this
process), each stored as it finishes, with a progress line; then runs.csv, figures, summary."""
from __future__ import annotations

import math
import os
import socket
import sys
import time
from pathlib import Path

from esoservo.base import tempdirs
from esoservo.cosim import CosimError
from esoservo.study import cluster as cluster_of
from esoservo.study.loader import load_point_scenario
from esoservo.study.measure import beyond, measure_point
from esoservo.study.spec import Study
from esoservo.study.store import load_record, store_record, write_table


def _reason(err):
    """One line: the master's message and the FMU's last log message (its why)."""
    text = str(err).split("\n")[0]
    if getattr(err, "log", None):
        text += " -- " + err.log[-1].strip().split("\n")[0]
    return text


def worker_name():
    return f"{socket.gethostname()}:{os.getpid()}"


def run_point(scenario_path: str, overrides: dict, spec: dict) -> dict:
    """Run one point; never raises (a failure is a status and a one-line reason).

    Returns {"status", "reason", "metrics", "trace", "wall_time_s", "worker"} and, for a
    completed run, "loop_time_s" (the master's stepping loop; the rest is per-run overhead).
    """
    from esoservo.cosim import TimeLimitExceeded, run_scenario
    t0 = time.perf_counter()
    out = {"status": "ok", "reason": "", "metrics": {}, "trace": None, "worker": worker_name()}
    result = None
    try:
        limit = spec.get("timeout")
        scenario = load_point_scenario(scenario_path, overrides, spec.get("native", False), spec.get("fmus"))
        result = run_scenario(scenario, progress=False,
                              time_limit=None if limit is None
                              else max(limit - (time.perf_counter() - t0), 1e-3))
    except TimeLimitExceeded as e:
        result = e.result
        reached = f" (stopped at t = {e.time:.6g} s)" if isinstance(e.time, float) else ""
        out.update(status="timeout", reason=f"no result within {spec['timeout']:g} s of wall time"
                   + reached)
    except CosimError as e:
        result = e.result
        out.update(status="failed", reason=_reason(e))
    except Exception as e:   # a point must never take the study down
        out.update(status="failed", reason=f"{type(e).__name__}: {e}".split("\n")[0])
    if result is not None and out["status"] in ("ok", "failed"):
        over = beyond(result, spec["diverge"])
        if over is not None:
            out.update(status="diverged", reason=over if out["status"] == "ok"
                       else f"{over}; then {out['reason']}")
    if out["status"] == "ok":
        try:
            out["metrics"], out["trace"] = measure_point(result, spec)
        except (KeyError, ValueError) as e:
            out.update(status="failed", reason=f"metrics: {e}".split("\n")[0])
        else:
            bad = [k for k, v in out["metrics"].items() if not math.isfinite(v)
                   and "after_5s" not in k]   # NaN there: a run of 5 s or less
            if bad:
                out.update(status="diverged", reason=f"non-finite {bad[0]}")
    out["wall_time_s"] = time.perf_counter() - t0
    meta = result.metadata if result is not None else {}
    if meta.get("us_per_step") and meta.get("completed_steps"):   # the stepping loop alone
        out["loop_time_s"] = meta["us_per_step"] * meta["completed_steps"] * 1e-6
    return out


class Progress:
    """One status line on stderr: points done, failed, time left."""

    def __init__(self, total, skipped, stream=sys.stderr):
        self.total, self.skipped, self.stream = total, skipped, stream
        self.done = self.failed = 0
        self.start = time.perf_counter()
        self.tty = stream.isatty()
        self.last = 0.0

    def update(self, status, final=False):
        if status is not None:
            self.done += 1
            self.failed += status != "ok"
        now = time.perf_counter()
        if not final and now - self.last < (0.2 if self.tty else 10.0):
            return
        self.last = now
        todo = self.total - self.skipped
        frac = self.done / todo if todo else 1.0
        left = (now - self.start) * (todo - self.done) / self.done if self.done else float("nan")
        bar = "#" * int(frac * 30) + "-" * (30 - int(frac * 30))
        text = (f"study [{bar}] {self.done}/{todo} done, {self.failed} not ok"
                + (f", {self.skipped} stored before" if self.skipped else "")
                + (f", {_duration(left)} left" if not final else
                   f", {_duration(now - self.start)}"))
        self.stream.write(("\r" + text + " ") if self.tty else text + "\n")
        if final and self.tty:
            self.stream.write("\n")
        self.stream.flush()


def _duration(s):
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def run_study(study: Study, out, scheduler=None, workers=None, limit=None, progress=True,
              log=print, formats=("png",)) -> dict:
    """Run the points of `study` that have no stored result; write runs.csv and figures.

    workers=0: in this process, without Dask. Returns {key: record} of the points covered.
    """
    from esoservo.cosim.outdir import OutputFolder
    out = Path(out)
    # one study at a time on a folder (a second one would run every point again): the lock
    # of `esoservo run`, held until the figures are written
    with OutputFolder(out, "--out") as folder:
        folder.begin()
        return _run_locked(study, out, scheduler, workers, limit, progress, log, formats)


def _run_locked(study, out, scheduler, workers, limit, progress, log, formats):
    (out / "runs").mkdir(parents=True, exist_ok=True)
    tempdirs.remove_leftovers(out / "runs")   # what stores killed in the middle left there
    points = study.points if limit is None else study.points[:limit]
    records, todo = {}, {}
    for p in points:
        rec = load_record(out, study, p, log=lambda text: print(text, file=sys.stderr))
        if rec is not None:
            records[p.key] = rec
        elif p.key not in todo:
            todo[p.key] = p
    bar = Progress(len(set(p.key for p in points)), len(records)) if progress else None
    spec, scenario = study.spec(), str(study.scenario)

    def finished(point, row):
        records[point.key] = store_record(out, study, point, row)
        if bar:
            bar.update(row["status"])

    client = cluster = None
    try:
        if todo and workers == 0:
            for p in todo.values():
                finished(p, run_point(scenario, p.overrides, spec))
        elif todo:
            from distributed import as_completed
            client, cluster = cluster_of.connect(scheduler, workers)
            futures = {}
            for p in todo.values():
                fut = client.submit(run_point, scenario, p.overrides, spec,
                                    key=f"esoservo-point-{p.key}", pure=False)
                futures[fut] = p
            # with_results: the results come in batches with the completions, not one
            # round trip to a worker per fut.result()
            for fut, result in as_completed(futures, with_results=True, raise_errors=False):
                p = futures[fut]
                try:
                    if fut.status != "finished":
                        fut.result()   # raises the task's error
                    row = result
                except Exception as e:   # the worker died or the task could not run
                    row = {"status": "lost", "reason": f"{type(e).__name__}: {e}".split("\n")[0],
                           "metrics": {}, "trace": None, "wall_time_s": float("nan"), "worker": ""}
                finished(p, row)
    finally:
        if bar:
            bar.update(None, final=True)
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        table = write_table(out, study, records)
        log(f"wrote {table} ({len(records)} of {len(study.points)} points)")
    from esoservo.study.report import study_figures, write_summary
    for path in study_figures(study, records, out, formats) + [write_summary(study, records, out)]:
        log(f"wrote {path}")
    return records
