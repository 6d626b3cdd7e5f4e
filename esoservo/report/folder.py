"""What an output folder holds, read back from the files the commands write (no run is made):

- a run (`esoservo run`; each case of `reproduce`; a run below a tune's folder): run.json and
  the result it names (result.csv or result.npy), metrics.json (metrics, units, windows,
  warnings, the spec verdict when the scenario has a [spec]);
- a tune: tuning.json (and tuning.md, its figures);
- a study: runs.csv and the stored points runs/<key>.json (overrides, status, metrics, trace).

A folder may hold several: a reproduce folder is a run per case, a tune's folder may hold the
runs of its scenario (`esoservo run DIR/scenario.toml --out DIR/run`).
"""
from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from esoservo.cosim.errors import ConfigurationError

RESULT_FILES = ("result.npy", "result.csv")   # a run's result, by `esoservo run` (run.json names it)


class ReportError(ConfigurationError):
    """A folder that holds no output of run, reproduce, tune or study, or a file of it that
    cannot be read: one line naming the folder or file and what is expected."""


def read_json(path: Path) -> dict:
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ReportError(f"{path}: cannot be read as JSON ({str(err).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ReportError(f"{path}: a JSON {type(doc).__name__}, not an object")
    return doc


def read_columns(path: Path) -> tuple[np.ndarray, dict]:
    """(time [s], {column: array}) of a run's result: result.npy (numpy's format) or
    result.csv (quoted header, one row per output time; read by numpy's C parser)."""
    path = Path(path)
    try:
        if path.suffix == ".npy":
            values = np.load(path)
            return (np.asarray(values["time"], dtype=float),
                    {n: values[n] for n in values.dtype.names if n != "time"})
        with open(path, newline="", encoding="utf-8") as f:
            header = next(csv.reader(f))
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    except (OSError, ValueError, StopIteration, KeyError) as err:
        raise ReportError(f"{path}: not a result of a run ({str(err).splitlines()[0] or 'empty'})") from None
    data = data.reshape(-1, len(header))
    columns = {name: np.ascontiguousarray(data[:, j]) for j, name in enumerate(header)}
    if "time" not in columns:
        raise ReportError(f"{path}: no time column; its columns: {', '.join(header[:8])}")
    return columns.pop("time"), columns


def stored_verdict(*docs):
    """The spec verdict a run stored (esoservo.runs.spec.Verdict.to_dict(), under "spec" in
    metrics.json or run.json) as a Verdict, or None when the run has none."""
    from esoservo.runs.spec import BOUNDS, Bound, Spec, Verdict
    for doc in docs:
        for key in ("spec", "verdict"):
            stored = doc.get(key) if isinstance(doc, dict) else None
            if not (isinstance(stored, dict) and isinstance(stored.get("bounds"), dict)
                    and isinstance(stored.get("spec"), dict)):
                continue
            spec = Spec.from_table(stored["spec"])
            bounds = [Bound(name, BOUNDS[name][1].format(T=f"{spec.settling_time:g}"),
                            b.get("unit", BOUNDS[name][0]), _number(b.get("value")),
                            float(b["limit"]), bool(b["met"]))
                      for name, b in stored["bounds"].items() if name in BOUNDS]
            return Verdict(spec, bounds, stored.get("empty_window"))
    return None


def _number(value) -> float:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else float("nan")


@dataclass
class RunFiles:
    """One run's output folder, read back."""
    out: Path
    metadata: dict                 # run.json
    result_file: Path
    time: np.ndarray               # s
    columns: dict                  # recorded name -> array
    units: dict                    # column -> unit ("time": "s"; "" where none is declared)
    metrics: dict                  # metric -> value (NaN where metrics.json has null)
    metric_units: dict
    warnings: list
    verdict: object                # esoservo.runs.spec.Verdict or None
    windows: dict                  # metric -> what its window covers instead (a short run)

    @property
    def description(self) -> str:
        return str(self.metadata.get("description") or "")


def is_run(folder: Path) -> bool:
    return (folder / "run.json").is_file() and any((folder / n).is_file() for n in RESULT_FILES)


def read_run(out) -> RunFiles:
    """The run in folder `out` (run.json, its result, metrics.json)."""
    from esoservo.runs.figures import column_units
    out = Path(out)
    metadata = read_json(out / "run.json")
    named = metadata.get("files") if isinstance(metadata.get("files"), dict) else {}
    name = next((n for n in RESULT_FILES if n in named), None) or \
        next((n for n in RESULT_FILES if (out / n).is_file()), RESULT_FILES[-1])
    time, columns = read_columns(out / name)
    found = column_units(out / name)
    units = {"time": "s", **{n: found.get(n, "") for n in columns}}
    doc = read_json(out / "metrics.json") if (out / "metrics.json").is_file() else {}
    stored = dict(doc.get("metrics") or {})
    warnings = [str(w) for w in stored.pop("warnings", []) or []]
    metrics = {k: (float("nan") if v is None else v) for k, v in stored.items()}
    return RunFiles(out, metadata, out / name, time, columns, units, metrics,
                    dict(doc.get("units") or {}), warnings, stored_verdict(doc, metadata),
                    dict(doc.get("windows") or {}))


@dataclass
class StudyFiles:
    """A study's output folder: runs.csv's rows and the stored points they name."""
    out: Path
    factors: list                  # [(name, unit)] in runs.csv's order
    metrics: list                  # [(name, unit)]
    rows: list                     # one dict per point: "point", "key", factor values, "status", ...
    records: dict                  # key -> the stored point (runs/<key>.json), where readable
    summary: str                   # summary.md ("" if absent)

    def link(self, key: str) -> str:
        """The stored point's file, relative to the folder (the report's link to the run)."""
        return f"runs/{key}.json"


_HEADING = re.compile(r"^(.*) \[(.*)\]$")


def _name_unit(heading: str) -> tuple[str, str]:
    m = _HEADING.match(heading)
    return (m.group(1), m.group(2)) if m else (heading, "")


def read_study(out) -> StudyFiles:
    """runs.csv: point, key, the factors, status, reason, the metrics, wall time, worker."""
    out = Path(out)
    path = out / "runs.csv"
    try:
        with open(path, newline="", encoding="utf-8") as f:
            table = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ReportError(f"{path}: cannot be read ({err})") from None
    if not table or not {"point", "key", "status", "reason"} <= set(table[0]):
        raise ReportError(f"{path}: not a study's table (needs the columns point, key, "
                          "status, reason)")
    header = table[0]
    first, status = header.index("key") + 1, header.index("status")
    reason = header.index("reason")
    factor_cols = header[first:status]
    tail = [h for h in header[reason + 1:] if _name_unit(h)[0] not in ("wall_time", "worker")]
    rows = []
    for line in table[1:]:
        if len(line) != len(header):
            continue
        cells = dict(zip(header, line))
        row = {"point": int(cells["point"]), "key": cells["key"], "status": cells["status"],
               "reason": cells["reason"]}
        row.update({_name_unit(h)[0]: _cell(cells[h]) for h in factor_cols + tail})
        rows.append(row)
    numeric = [h for h in tail if any(isinstance(r[_name_unit(h)[0]], float) for r in rows)]
    records = {}
    for row in rows:
        rec_path = out / "runs" / f"{row['key']}.json"
        if row["key"] not in records and rec_path.is_file():
            try:
                records[row["key"]] = json.loads(rec_path.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError):
                pass   # the table has its numbers; only its trace and overrides are missing
    summary = (out / "summary.md").read_text(encoding="utf-8") if (out / "summary.md").is_file() else ""
    return StudyFiles(out, [_name_unit(h) for h in factor_cols], [_name_unit(h) for h in numeric],
                      rows, records, summary)


def _cell(text: str):
    """A runs.csv cell: a number as a float (nan stays nan), else the text (a level's name)."""
    try:
        return float(text)
    except ValueError:
        return text


@dataclass
class TuneFiles:
    out: Path
    doc: dict                      # tuning.json
    markdown: str                  # tuning.md
    images: list = field(default_factory=list)   # the figures it wrote (PNG paths)


def read_tune(out) -> TuneFiles:
    out = Path(out)
    doc = read_json(out / "tuning.json")
    markdown = (out / "tuning.md").read_text(encoding="utf-8") if (out / "tuning.md").is_file() else ""
    images = [out / n for n in doc.get("figures", []) if isinstance(n, str)
              and n.lower().endswith(".png") and (out / n).is_file()]
    return TuneFiles(out, doc, markdown, images)


@dataclass
class Contents:
    """Everything a folder holds that the report shows."""
    folder: Path
    runs: dict = field(default_factory=dict)    # name ("" for the folder itself) -> RunFiles
    tune: TuneFiles | None = None
    study: StudyFiles | None = None
    command: str = ""              # what wrote it: run, reproduce, tune or study


def read_folder(folder) -> Contents:
    """What `folder` holds; ReportError when it holds nothing a report shows."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ReportError(f"{folder}: not a folder; give the output folder of esoservo run, "
                          "reproduce, tune or study")
    found = Contents(folder)
    if (folder / "tuning.json").is_file():
        found.tune, found.command = read_tune(folder), "tune"
    if (folder / "runs.csv").is_file():
        found.study, found.command = read_study(folder), "study"
    if is_run(folder):
        found.runs[""] = read_run(folder)
        found.command = found.command or "run"
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        if is_run(sub):
            found.runs[sub.name] = read_run(sub)
    if not found.command and found.runs:
        top = read_json(folder / "run.json") if (folder / "run.json").is_file() else {}
        found.command = str(top.get("command") or "runs")
    if not found.command:
        raise ReportError(f"{folder}: holds no output of esoservo run, reproduce, tune or study "
                          f"(expected run.json with {' or '.join(RESULT_FILES)}, tuning.json or "
                          "runs.csv, or subfolders with a run)")
    return found
