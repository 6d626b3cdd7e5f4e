"""The scenario tables beyond instances and connections: [signals.NAME], [limits], [metrics].

    [signals.setpoint]
    csv = "w_ref.csv"            # relative to the scenario; first column time [s]
    interpolation = "linear"     # or "previous"
    units = { w_ref = "rad/s" }  # optional, per column
    [signals.step]               # or inline columns of equal length
    time = [0.0, 1.0, 1.0, 5.0]
    U = [0.0, 0.0, 12.0, 12.0]

    [limits]
    "plant.theta" = [-100.0, 100.0]

    [metrics]                    # names only: cosim records them; esoservo computes metrics
    error = "controller.z1"      # or ["reference.x1d", "plant.theta"]: first - second
    input = "controller.u"
    after = 5.0                  # s: the window t >= after (max, RMS, chattering after it)
    last = 10.0                  # s: the window t >= t_end - last (max over the last seconds)

Each reader reports through `fail(key, what)` of the scenario loader.
"""
from __future__ import annotations

import math
import os

from .errors import ConfigurationError, closest_names
from .signals import INTERPOLATIONS, SignalTable, read_signal_csv

_SIGNAL_KEYS = {"csv", "interpolation", "units"}
METRICS_KEYS = {"error", "input", "after", "last"}
METRICS_WINDOWS = {"after": 5.0, "last": 10.0}   # s, each window's default (esoservo.runs.metrics)


def signal_table(name, table, base, fail, csv_override=None):
    """A SignalTable from one [signals.NAME] table (csv_override: a file given on the
    command line, relative to the current folder, replacing the table's data)."""
    where = f"signals.{name}"
    if not isinstance(table, dict):
        fail(where, "must be a table with csv = \"FILE.csv\" or time = [...] and columns")
    interpolation = table.get("interpolation", "linear")
    if interpolation not in INTERPOLATIONS:
        fail(f"{where}.interpolation", f"unknown {interpolation!r}; accepted: "
             + ", ".join(INTERPOLATIONS))
    units = table.get("units", {})
    if not isinstance(units, dict) or not all(isinstance(u, str) for u in units.values()):
        fail(f"{where}.units", "must be a table column = \"unit\"")
    # table contents: a ConfigurationError of one line per problem, each naming `where`
    if csv_override is not None:
        result = read_signal_csv(csv_override, interpolation, where, units)
    elif "csv" in table:
        extra = sorted(set(table) - _SIGNAL_KEYS)
        if extra:
            fail(where, f"unknown key(s) {', '.join(extra)} beside csv; accepted: "
                 + ", ".join(sorted(_SIGNAL_KEYS)) + closest_names(extra[0], _SIGNAL_KEYS))
        if not isinstance(table["csv"], str):
            fail(f"{where}.csv", "must be the path of a CSV file, relative to the scenario")
        result = read_signal_csv(os.path.join(base, table["csv"]), interpolation, where, units)
    else:
        if "time" not in table:
            fail(where, "needs csv = \"FILE.csv\" or an inline time = [...] with columns")
        columns = {k: v for k, v in table.items() if k not in _SIGNAL_KEYS | {"time"}}
        result = SignalTable.from_columns(where, table["time"], columns, interpolation,
                                          units=units)
    unknown = sorted(set(units) - set(result.columns))
    if unknown:
        fail(f"{where}.units", f"no column {', '.join(unknown)}; columns: "
             + ", ".join(result.columns))
    return result


def read_metrics(doc, system, fail):
    """{"error": [ref] or [ref, ref], "input": ref or None, "after": s, "last": s} or None."""
    table = doc.get("metrics")
    if table is None:
        return None
    if not isinstance(table, dict):
        fail("metrics", f"must be a table with {', '.join(sorted(METRICS_KEYS))}")
    for k in table:
        if k not in METRICS_KEYS:
            fail("metrics", f"unknown key '{k}'; accepted: {', '.join(sorted(METRICS_KEYS))}"
                 + closest_names(k, METRICS_KEYS))
    error = table.get("error")
    if isinstance(error, str):
        error = [error]
    if (not isinstance(error, list) or len(error) not in (1, 2)
            or not all(isinstance(x, str) for x in error)):
        fail("metrics.error", "needs \"instance.variable\" or a pair [\"a.x\", \"b.y\"] "
             "(error = first - second)")
    inp = table.get("input")
    if inp is not None and not isinstance(inp, str):
        fail("metrics.input", "needs \"instance.variable\"")
    windows = {}
    for key, default in METRICS_WINDOWS.items():
        value = table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or (key == "last" and value <= 0):
            fail(f"metrics.{key}", f"needs a finite number of seconds"
                 f"{' > 0' if key == 'last' else ''}, got {value!r}")
        windows[key] = float(value)
    for key, ref in [("error", r) for r in error] + ([("input", inp)] if inp else []):
        try:
            _, var = system.variable(ref)
        except ConfigurationError as e:
            fail(f"metrics.{key}", str(e))
        if var.type not in ("Real", "Float64", "Float32", "Integer", "Int32"):
            fail(f"metrics.{key}", f"{ref} is {var.type}; a number is needed")
    return {"error": list(error), "input": inp, **windows}
