"""Recorded results: a numpy structured array plus run metadata."""

import csv
import json

import numpy as np


class Result:
    """Recorded values: `values` is a structured array with field "time" first.

    result["plant.theta"] -> numpy array; result.time; result.names (recorded names);
    result.metadata: dict (FMUs, parameters, settings, wall time, completed, error).
    """

    def __init__(self, values, metadata=None):
        self.values = values
        self.metadata = dict(metadata or {})

    @property
    def time(self):
        return self.values["time"]

    @property
    def names(self):
        return [n for n in self.values.dtype.names if n != "time"]

    @property
    def completed(self):
        return bool(self.metadata.get("completed", False))

    def __getitem__(self, name):
        try:
            return self.values[name]
        except (ValueError, KeyError):
            raise KeyError(f"'{name}' was not recorded; recorded: {self.names}") from None

    def __contains__(self, name):
        return name in self.values.dtype.names

    def __len__(self):
        return len(self.values)

    def __repr__(self):
        state = "completed" if self.completed else "partial"
        return f"<Result {len(self)} rows x {len(self.names)} variables, {state}>"

    def to_csv(self, path):
        """FMI cross-check style CSV: quoted header starting with "time", full precision."""
        cols = self.values.dtype.names
        kinds = [self.values.dtype[c].kind for c in cols]
        with open(path, "w", newline="") as f:
            f.write(",".join('"' + c.replace('"', '""') + '"' for c in cols) + "\n")
            for row in self.values.tolist():
                f.write(",".join(_fmt(x, k) for x, k in zip(row, kinds)) + "\n")

    def write_json(self, path):
        """Write the metadata as JSON."""
        with open(path, "w") as f:
            json.dump(self.metadata, f, indent=2, default=_json_default)
            f.write("\n")


def _fmt(x, kind):
    if kind == "f":
        return repr(float(x))  # shortest text that reads back to the same double
    if kind == "b":
        return "1" if x else "0"
    return str(int(x))


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


def read_csv(path):
    """Read a CSV written by `Result.to_csv` (or any cross-check style CSV) into a Result.

    Columns whose every entry is an integer literal become int64, the rest float64.
    """
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty CSV file")
    header, body = rows[0], [r for r in rows[1:] if r]
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise ValueError(f"{path}: row {i + 2} has {len(r)} columns, the header has {len(header)}")
    columns = list(zip(*body)) if body else [()] * len(header)
    fields, data = [], []
    for name, col in zip(header, columns):
        if name != "time" and col and all(_is_int(x) for x in col):
            fields.append((name, np.int64))
            data.append(np.array([int(x) for x in col], dtype=np.int64))
        else:
            fields.append((name, np.float64))
            data.append(np.array([float(x) for x in col], dtype=np.float64))
    values = np.zeros(len(body), dtype=fields)
    for (name, _), d in zip(fields, data):
        values[name] = d
    return Result(values, {"source": str(path)})


def _is_int(text):
    t = text.strip()
    if t[:1] in "+-":
        t = t[1:]
    return t.isdigit()
