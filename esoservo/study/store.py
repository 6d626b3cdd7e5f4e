"""Where a study's results live: each point's identity (a hash of the FMUs' GUIDs, the base
scenario's content and the point's overrides), its record DIR/runs/<key>.json (stored at once,
read back by a rerun, moved to DIR/runs-aside/ when it cannot be used), and the table runs.csv."""
from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

from esoservo.base.files import atomic_write
from esoservo.runs.spec import BOUNDS
from esoservo.study.spec import RERUN, STATUSES, Point, Study


def scenario_content(scenario) -> str:
    """The base scenario as loaded (so a file it extends counts, comments do not): instances
    with their parameters, connections and run settings, as canonical JSON."""
    system = scenario.system
    return json.dumps({
        "instances": [[n, spec.step_multiple, sorted(spec.parameters.items())]
                      for n, spec in system.instances.items()],
        "connections": [[c.src, c.dst, c.factor, c.offset] for c in system.connections],
        "settings": sorted(scenario.settings.items())}, sort_keys=True, default=str)


def point_key(guids: dict, scenario: str, overrides: dict) -> str:
    """The identity of one run: the FMUs (by GUID), the base scenario's content and the
    point's overrides."""
    doc = json.dumps({"guids": sorted(guids.items()),
                      "scenario": hashlib.sha256(scenario.encode()).hexdigest(),
                      "overrides": sorted(overrides.items())}, sort_keys=True)
    return hashlib.sha256(doc.encode()).hexdigest()[:20]


def _record_path(out: Path, key: str) -> Path:
    return out / "runs" / f"{key}.json"


def _record_problem(rec):
    """Why a parsed record cannot be used (its shape), or ''."""
    if not isinstance(rec, dict):
        return f"a JSON {type(rec).__name__}, not an object"
    if rec.get("status") not in STATUSES:
        return f"status {rec.get('status')!r} is none of {', '.join(STATUSES)}"
    if not isinstance(rec.get("overrides"), dict):
        return "no overrides object"
    if not isinstance(rec.get("metrics", {}), dict):
        return "metrics is not an object"
    if rec.get("metrics") and not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                      for v in rec["metrics"].values()):
        return "a metric that is not a number"
    if rec.get("trace") is not None and not isinstance(rec["trace"], dict):
        return "trace is not an object"
    verdict = rec.get("spec")
    if verdict is not None and not (isinstance(verdict, dict) and isinstance(verdict.get("met"), bool)
                                    and isinstance(verdict.get("bounds"), dict)):
        return "spec is not a verdict (met, bounds)"
    return ""


def _move_aside(out: Path, path: Path, why: str, log):
    """A stored point that cannot be used goes to DIR/runs-aside/ (kept for a look), once."""
    aside = out / "runs-aside"
    aside.mkdir(exist_ok=True)
    target = aside / path.name
    number = 1
    while target.is_dir() or (path.is_dir() and target.exists()):   # os.replace cannot overwrite those
        number += 1
        target = aside / f"{path.name}.{number}"
    os.replace(path, target)
    log(f"esoservo: {path}: {why}; moved to {target}, the point runs again")


def load_record(out: Path, study: Study, point: Point, log=None):
    """The stored result of a point, if it is complete for this study's metrics and trace.
    A file that cannot be read or has the wrong shape is moved aside, and the point runs again."""
    log = log or (lambda text: print(text, file=sys.stderr))
    path = _record_path(out, point.key)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return None
    except IsADirectoryError:    # would also stop the point's new result from being stored
        _move_aside(out, path, "a folder, not a stored point's file", log)
        return None
    except OSError as e:
        _move_aside(out, path, f"cannot be read ({e.strerror or type(e).__name__})", log)
        return None
    try:
        rec = json.loads(text.decode("utf-8"))
    except UnicodeDecodeError as e:
        _move_aside(out, path, f"not UTF-8 text ({e.reason} at byte {e.start})", log)
        return None
    except json.JSONDecodeError as e:
        _move_aside(out, path, f"not valid JSON ({e.msg} at line {e.lineno})", log)
        return None
    why = _record_problem(rec)
    if why:
        _move_aside(out, path, f"not a stored point ({why})", log)
        return None
    if rec["status"] in RERUN or rec["overrides"] != point.overrides:
        return None
    if rec["status"] == "ok":
        if any(m not in rec.get("metrics", {}) for m in study.metric_names):
            return None
        # measured otherwise (another [metrics] definition, another spec): measured again
        if rec.get("metrics_definition") != study.metrics_definition:
            return None
        if study.run_spec is not None and (rec.get("spec") or {}).get("spec") != study.run_spec.to_table():
            return None
        if study.trace and not (rec.get("trace") and all(
                s in rec["trace"] for s in study.trace["signals"])):
            return None
    return rec


def store_record(out: Path, study: Study, point: Point, row: dict) -> dict:
    rec = dict(row, key=point.key, overrides=point.overrides, guids=study.guids,
               metrics_definition=study.metrics_definition,
               scenario=str(study.scenario), stored=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    # not durable: an fsync per point costs the client 10-30 ms per point (branch study,
    # 31caadc); a point lost to a power cut only runs again
    atomic_write(_record_path(out, point.key), (json.dumps(rec, indent=1) + "\n").encode(),
                 durable=False)
    return rec


def csv_columns(study: Study):
    factor_cols = [f"{f.name} [{f.unit}]" if f.unit else f.name for f in study.factors]
    metric_cols = [f"{m} [{study.units[m]}]" if study.units.get(m) else m
                   for m in study.metric_names]
    return ["point", "key"] + factor_cols + ["status", "reason"] + metric_cols + [
        col for key, unit in spec_bounds(study) for col in (f"{key} [{unit}]", f"{key} margin [{unit}]")
    ] + (["spec met"] if study.run_spec is not None else []) + ["wall_time [s]", "worker"]


SPEC_METRIC = "spec."   # a figure metric "spec.max_error": the verdict's value of that bound


def spec_metric_names(study: Study) -> list:
    """The figure metrics of the run spec's bounds: "spec.max_error", ... (their values)."""
    return [SPEC_METRIC + k for k, _ in spec_bounds(study)]


def metric_value(rec: dict, metric: str) -> float:
    """A record's value of a metric (or of a spec bound, "spec.max_error"); NaN where it has none."""
    if metric.startswith(SPEC_METRIC):
        bound = (rec.get("spec") or {}).get("bounds", {}).get(metric[len(SPEC_METRIC):])
        v = bound["value"] if bound else math.nan
    else:
        v = (rec.get("metrics") or {}).get(metric, math.nan)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def metric_limit(study: Study, metric: str):
    """The upper limit drawn for a figure metric: its [spec] limit, or its bound's; or None."""
    if metric.startswith(SPEC_METRIC) and study.run_spec is not None:
        return getattr(study.run_spec, metric[len(SPEC_METRIC):], None)
    return study.spec_limits.get(metric)


def spec_bounds(study: Study) -> list:
    """[(bound key, unit)] of the study's run spec, in esoservo.runs.spec.BOUNDS' order."""
    if study.run_spec is None:
        return []
    return [(k, unit) for k, (unit, _) in BOUNDS.items() if getattr(study.run_spec, k) is not None]


def _spec_cells(study: Study, rec: dict) -> list:
    """The verdict's cells of runs.csv: each bound's value and margin, then met (true/false;
    a run that is not ok has no verdict: empty cells)."""
    if study.run_spec is None:
        return []
    verdict = rec.get("spec")
    bounds = verdict["bounds"] if verdict else {}
    cells = [_cell(bounds[k][field]) if k in bounds else ""
             for k, _ in spec_bounds(study) for field in ("value", "margin")]
    met = spec_met(rec)
    return cells + ["" if met is None else "true" if met else "false"]


def spec_met(rec: dict):
    """Whether a run met the run spec: its verdict for an ok run, False for a run that
    diverged or failed (a result, and a miss), None for a run without a result (timeout,
    lost: run again by a rerun)."""
    if rec["status"] in RERUN:
        return None
    return bool(rec["status"] == "ok" and (rec.get("spec") or {}).get("met"))


def write_table(out: Path, study: Study, records: dict) -> Path:
    """DIR/runs.csv: one row per point that has a record, in point order (atomic)."""
    import csv
    import io
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(csv_columns(study))
    for p in study.points:
        rec = records.get(p.key)
        if rec is None:
            continue
        metrics = rec.get("metrics") or {}
        w.writerow([p.index, p.key] + [_cell(p.values[f.name]) for f in study.factors]
                   + [rec["status"], rec.get("reason", "")]
                   + [_cell(metrics.get(m, "")) for m in study.metric_names]
                   + _spec_cells(study, rec)
                   + [f"{rec.get('wall_time_s', float('nan')):.3f}", rec.get("worker", "")])
    path = out / "runs.csv"
    atomic_write(path, buf.getvalue().encode())
    return path


def _cell(x):
    return repr(x) if isinstance(x, float) else str(x)


def counts(study: Study, records: dict, points=None) -> dict:
    """How much of a study is covered, in points (the design's rows, a repeated one included)
    and in distinct runs (one per key: a repeated point is the same run, made and stored once):
    {"points", "runs" (of the points asked for: --limit's first N, else all), "points_done",
    "runs_done" (those with a record), "statuses" ({status: distinct runs})}."""
    points = study.points if points is None else points
    keys = {p.key for p in points}
    done = keys & set(records)
    return {"points": len(points), "runs": len(keys),
            "points_done": sum(p.key in records for p in points), "runs_done": len(done),
            "statuses": {s: n for s in STATUSES
                         if (n := sum(records[k]["status"] == s for k in done))}}


def counts_text(study: Study, c: dict) -> str:
    """The one wording of a study's size everywhere (the command's lines, summary.md):
    "384 points = 256 distinct runs: 250 ok, 6 diverged"; with points still to run,
    "100 of 384 points = 70 of 256 distinct runs: 70 ok"; the statuses count runs."""
    return size_text(c) + ": " + (", ".join(f"{n} {s}" for s, n in c["statuses"].items()) or "none run")


def size_text(c: dict) -> str:
    """"384 points = 256 distinct runs" (done of all where some are not done), or "24 points"
    where no point repeats another."""
    of = lambda done, n: f"{done}" if done == n else f"{done} of {n}"
    text = f"{of(c['points_done'], c['points'])} points"
    if c["runs"] != c["points"]:
        text += f" = {of(c['runs_done'], c['runs'])} distinct runs"
    return text


def repeats_text(study: Study, c: dict) -> str:
    """One sentence on repeated points ('' without any): why the design repeats them and how
    they count."""
    repeated = c["points"] - c["runs"]
    if not repeated:
        return ""
    d = sum(f.kind == "random" for f in study.factors)
    why = {"sobol": (f" (Saltelli's design of {d} factors: its rows AB_1 and BA_2, AB_2 and BA_1 "
                     "coincide)" if d == 2 else " (Saltelli's design)"),
           "morris": f" (Morris trajectories cross on their grid of {study.morris_levels} levels)"
           }.get(study.design, " (a factor lists a value twice)")
    return (f"{repeated} of the {c['points']} points repeat another point's overrides{why}: "
            "each distinct run is made and stored once, the statuses count runs, and the design "
            "(sensitivity indices, runs.csv's rows) keeps every point.")
