"""What the API's calls return: the files a command wrote, read back into objects with numpy
arrays, their units, metrics and spec verdicts (RunResult, TuneResult, StudyResult). A run's
folder is read by the report's reader (esoservo.report.folder), the one reader of them."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

PANDAS_MISSING = "{what}.to_pandas() needs pandas (pip install pandas); without it, {instead}"


def _json(path: Path) -> dict:
    return json.loads(Path(path).read_text(encoding="utf-8"))


def _pandas(what: str, instead: str):
    try:
        import pandas
    except ImportError:
        raise ImportError(PANDAS_MISSING.format(what=what, instead=instead)) from None
    return pandas


class RunResult:
    """One run, read back from its output folder (`out`): numpy arrays of every recorded
    column and their units, the metrics `esoservo run` prints, the spec verdict.

        result.time                 s, one entry per output row
        result["plant.theta"]       the column (result.columns: {name: array}, result.names)
        result.units                {column: unit} ("time": "s"; "" where the FMU declares none)
        result.metrics              {metric: value} as `esoservo run` prints them (NaN where
                                    it prints null); result.metric_units {metric: unit}
        result.warnings             the run's warnings (list of lines)
        result.spec                 the spec verdict (esoservo.runs.spec.Verdict: .met,
                                    .lines(), .to_dict()) when the scenario has a [spec], else None
        result.metadata             run.json (FMUs, parameters, settings, wall time, files)
        result.to_pandas()          a DataFrame: "time" and one column per recorded name
    """

    def __init__(self, out: Path, time, columns: dict, units: dict, metrics: dict,
                 metric_units: dict, warnings: list, spec, metadata: dict, windows: dict):
        self.out, self.time, self.columns = out, time, columns
        self.units, self.metrics, self.metric_units = units, metrics, metric_units
        self.warnings, self.spec, self.metadata, self.windows = warnings, spec, metadata, windows

    @classmethod
    def read(cls, out) -> "RunResult":
        """The run in folder `out`, read by the report's reader (esoservo.report.folder)."""
        from esoservo.report.folder import read_run
        run = read_run(out)
        return cls(run.out, run.time, run.columns, run.units, run.metrics, run.metric_units,
                   run.warnings, run.verdict, run.metadata, run.windows)

    @property
    def names(self) -> list[str]:
        """The recorded columns (without time), in the file's order."""
        return list(self.columns)

    @property
    def completed(self) -> bool:
        return bool(self.metadata.get("completed", False))

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.columns[name]
        except KeyError:
            from esoservo.cosim.errors import closest_names
            raise KeyError(f"{name!r} was not recorded; recorded: {', '.join(self.columns)}"
                           + closest_names(name, self.columns)) from None

    def __contains__(self, name) -> bool:
        return name == "time" or name in self.columns

    def __len__(self) -> int:
        return len(self.time)

    def __repr__(self) -> str:
        spec = "" if self.spec is None else (", spec met" if self.spec.met else ", spec MISSED")
        state = "completed" if self.completed else "partial"
        return (f"<RunResult {self.metadata.get('description') or self.out.name}: {len(self)} rows "
                f"x {len(self.columns)} columns, {state}{spec}; files in {self.out}>")

    def to_pandas(self):
        """A pandas DataFrame: "time" [s] and one column per recorded name; the units in
        frame.attrs["units"]. ImportError (one line) without pandas."""
        pandas = _pandas("RunResult", "result.time and result[name] are numpy arrays")
        frame = pandas.DataFrame({"time": self.time, **self.columns})
        frame.attrs["units"] = dict(self.units)
        return frame


class TuneResult:
    """A tune, read back from its output folder (`out`): tuning.json as `doc`, and

        met        the verification run met the spec (exit code 0)
        exit_code  0 met, 1 not met (as `esoservo tune`)
        gains      {gain: value} of the final tuning (or of the best attempt when not met;
                   units in gain_units); Ts the sample time [s]
        scenario   scenario.toml (met), best_attempt.toml (not met, when one was written), or None
        verification  the verification run's numbers (tuning.json's), {} when not met
        markdown   tuning.md
    """

    def __init__(self, out: Path, exit_code: int, doc: dict, markdown: str):
        self.out, self.exit_code, self.doc, self.markdown = out, exit_code, doc, markdown

    @classmethod
    def read(cls, out, exit_code: int) -> "TuneResult":
        out = Path(out)
        return cls(out, exit_code, _json(out / "tuning.json"),
                   (out / "tuning.md").read_text(encoding="utf-8"))

    @property
    def met(self) -> bool:
        return bool(self.doc.get("spec", {}).get("met", False))

    @property
    def _chosen(self) -> dict:
        return self.doc.get("final") or self.doc.get("best_attempt") or {}

    @property
    def gains(self) -> dict:
        return dict(self._chosen.get("gains", {}))

    @property
    def gain_units(self) -> dict:
        return dict(self.doc.get("gain_units", {}))

    @property
    def Ts(self) -> float:
        return float(self._chosen.get("Ts_s", float("nan")))

    @property
    def verification(self) -> dict:
        return dict(self.doc.get("verification", {}))

    @property
    def scenario(self) -> Path | None:
        from esoservo.tune.command import BEST_ATTEMPT
        for name in ("scenario.toml", BEST_ATTEMPT):
            if (self.out / name).is_file():
                return self.out / name
        return None

    def __repr__(self) -> str:
        state = "spec met" if self.met else "spec NOT met"
        gains = ", ".join(f"{k} = {v:.4g}" for k, v in self.gains.items())
        return (f"<TuneResult {self.doc.get('law', '')}: {state}; {gains}, Ts = {self.Ts:g} s; "
                f"files in {self.out}>")


class StudyResult:
    """A study's points, as stored in its output folder (`out`):

        study      the Study (esoservo.study.spec: factors, points, units, metric_names)
        records    {point key: record} (DIR/runs/<key>.json: status, reason, metrics, overrides)
        rows       one dict per point with a record, in point order: "point", each factor's
                   value, "status", "reason", each metric (NaN where none)
        counts     {status: number of points}
        summary    summary.md; table: runs.csv
        to_pandas()  rows as a DataFrame (units in frame.attrs["units"])
    """

    def __init__(self, study, records: dict, out: Path):
        self.study, self.records, self.out = study, records, Path(out)

    @property
    def rows(self) -> list[dict]:
        out = []
        for p in self.study.points:
            rec = self.records.get(p.key)
            if rec is None:
                continue
            metrics = rec.get("metrics") or {}
            row = {"point": p.index, **{f.name: p.values[f.name] for f in self.study.factors},
                   "status": rec["status"], "reason": rec.get("reason", "")}
            row.update({m: _number(metrics.get(m)) for m in self.study.metric_names})
            out.append(row)
        return out

    @property
    def counts(self) -> dict:
        from esoservo.study.spec import STATUSES
        return {s: n for s in STATUSES
                if (n := sum(r["status"] == s for r in self.records.values()))}

    @property
    def table(self) -> Path:
        return self.out / "runs.csv"

    @property
    def summary(self) -> str:
        path = self.out / "summary.md"
        return path.read_text(encoding="utf-8") if path.is_file() else ""

    @property
    def units(self) -> dict:
        units = {f.name: f.unit for f in self.study.factors}
        units.update({m: self.study.units.get(m, "") for m in self.study.metric_names})
        return units

    def to_pandas(self):
        """rows as a pandas DataFrame (units in frame.attrs["units"]); ImportError (one
        line) without pandas."""
        pandas = _pandas("StudyResult", "result.rows is a list of dicts")
        frame = pandas.DataFrame(self.rows)
        frame.attrs["units"] = self.units
        return frame

    def __repr__(self) -> str:
        counts = ", ".join(f"{n} {s}" for s, n in self.counts.items())
        return (f"<StudyResult {self.study.description or self.study.path.name}: "
                f"{len(self.records)} of {len(self.study.points)} points ({counts}); files in {self.out}>")


def _number(value) -> float:
    return float("nan") if value is None or not isinstance(value, (int, float)) else float(value)


__all__ = ["RunResult", "TuneResult", "StudyResult"]
