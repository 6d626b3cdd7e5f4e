"""Where a study's results live: each point's identity (a hash of the FMUs' GUIDs, the base
scenario's content and the point's overrides), its record DIR/runs/<key>.json (stored at once,
read back by a rerun, moved to DIR/runs-aside/ when it cannot be used), and the table runs.csv."""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

from esoservo.base.files import atomic_write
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
    return ""


def _move_aside(out: Path, path: Path, why: str, log):
    """A stored point that cannot be used goes to DIR/runs-aside/ (kept for a look), once."""
    aside = out / "runs-aside"
    aside.mkdir(exist_ok=True)
    target = aside / path.name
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
        if study.trace and not (rec.get("trace") and all(
                s in rec["trace"] for s in study.trace["signals"])):
            return None
    return rec


def store_record(out: Path, study: Study, point: Point, row: dict) -> dict:
    rec = dict(row, key=point.key, overrides=point.overrides, guids=study.guids,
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
        "wall_time [s]", "worker"]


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
                   + [f"{rec.get('wall_time_s', float('nan')):.3f}", rec.get("worker", "")])
    path = out / "runs.csv"
    atomic_write(path, buf.getvalue().encode())
    return path


def _cell(x):
    return repr(x) if isinstance(x, float) else str(x)
