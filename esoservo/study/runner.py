"""Running a study: one point in a worker (plain data in, plain data out, never raises: a failure
is a status and a one-line reason), and the points without a stored result on Dask (or in this
process), each stored as it finishes, with a progress bar on a terminal (esoservo.base.progress); then
runs.csv, figures, summary."""
from __future__ import annotations

import math
import os
import socket
import sys
import time
from pathlib import Path

from esoservo.base import tempdirs
from esoservo.base.progress import progress as progress_bar
from esoservo.cosim import CosimError
from esoservo.study import cluster as cluster_of
from esoservo.study.loader import load_point_scenario
from esoservo.study.measure import beyond, measure_point
from esoservo.study.spec import Study
from esoservo.study.store import counts, counts_text, load_record, store_record, write_table


def _reason(err):
    """One line: the master's message and the FMU's last log message (its why)."""
    text = str(err).split("\n")[0]
    if getattr(err, "log", None):
        text += " -- " + err.log[-1].strip().split("\n")[0]
    return text


def _windowed(metric):
    """A metric over a time window (rms_z1_after_5s, ..._last_10s): NaN when the run ends
    before its window, which is no divergence."""
    return "_after_" in metric or "_last_" in metric


def worker_name():
    return f"{socket.gethostname()}:{os.getpid()}"


def run_point(scenario_path: str, overrides: dict, spec: dict) -> dict:
    """Run one point; never raises (a failure is a status and a one-line reason).

    Returns {"status", "reason", "metrics", "trace", "wall_time_s", "worker"}, for an ok run
    of a study with a run spec "spec" (esoservo.runs.spec.Verdict.to_dict(): met, each bound's
    value, limit and margin) and, for a completed run, "loop_time_s" (the master's stepping
    loop; the rest is per-run overhead).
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
            out["metrics"], out["trace"], verdict = measure_point(result, spec)
        except (KeyError, ValueError) as e:
            out.update(status="failed", reason=f"metrics: {e}".split("\n")[0])
        else:
            bad = [k for k, v in out["metrics"].items() if not math.isfinite(v)
                   and not (math.isnan(v) and _windowed(k))]   # NaN there: a window the run does not reach
            if bad:
                out.update(status="diverged", reason=f"non-finite {bad[0]}")
            elif verdict is not None:
                out["spec"] = verdict
    out["wall_time_s"] = time.perf_counter() - t0
    meta = result.metadata if result is not None else {}
    if meta.get("us_per_step") and meta.get("completed_steps"):   # the stepping loop alone
        out["loop_time_s"] = meta["us_per_step"] * meta["completed_steps"] * 1e-6
    return out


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
    log_err = (lambda text: print(text, file=sys.stderr)) if progress else (lambda text: None)
    log_err(f"{len(todo)} runs to make" + (f", {len(records)} stored before" if records else ""))
    spec, scenario = study.spec(), str(study.scenario)
    bar = progress_bar(total=len(todo), desc="study", unit="run") if progress else None
    not_ok = 0

    def finished(point, row):
        nonlocal not_ok
        records[point.key] = store_record(out, study, point, row)
        if bar:
            not_ok += row["status"] != "ok"
            bar.update(1)
            if not_ok:
                bar.set_postfix_str(f"{not_ok} not ok")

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
            bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        table = write_table(out, study, records)
        log(f"wrote {table} (a row per point: {counts_text(study, counts(study, records))})")
    from esoservo.study.report import study_figures, write_summary
    for path in study_figures(study, records, out, formats) + [write_summary(study, records, out)]:
        log(f"wrote {path}")
    return records
