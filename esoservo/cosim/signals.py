"""Signal sources: tables of (time, value) rows that act as instances with outputs only.

    table = read_signal_csv("w_ref.csv")                 # first column time [s], one output per column
    table = SignalTable.from_columns("setpoint", [0, 1, 2], {"w_ref": [0, 10, 10]})
    system.add_signal("setpoint", table)                 # then connect "setpoint.w_ref" -> ...

Interpolation follows fmpy.simulation.Input.interpolate as fmpy's co-simulation loop calls
it (after_event=True), so a table gives the values fmpy's `simulate_fmu(input=...)` would:

* "linear": between rows, linear in time; at a time equal (math.isclose, rel. 1e-9) to a
  time that appears twice (a jump), the value after the jump.
* "previous" (zero-order hold): the value of the last row whose time is <= t (isclose
  counts as reached), so a row's value holds from its own time on.
* Before the first time and after the last: the first and the last values (held), for
  both. (fmpy's one quirk is kept too: at exactly the first time, a jump there gives the
  value before the jump.) This is fmpy 0.3's rule (checked against the installed fmpy in
  tests/test_signals.py); older fmpy versions extrapolated linearly outside the table.

In the master a signal is evaluated at each communication point: an FMU stepping from
t_k sees the value at t_k (what fmpy.simulate_fmu applies before doStep(t_k)), in both
Gauss-Seidel and Jacobi; the recorded signal column at t_k is its value at t_k.
Columns are Real; a table's time must not decrease (equal times make a jump).
"""
from __future__ import annotations

import csv
import ctypes
import math
import os
from bisect import bisect_left
from dataclasses import dataclass, field

from fmpy.model_description import ModelVariable

from .errors import ConfigurationError, fmt_time
from .instance import Port

INTERPOLATIONS = ("linear", "previous")


def _isclose(a, b):
    return math.isclose(a, b)   # fmpy's test for "at a break point": relative 1e-9


@dataclass
class SignalTable:
    """Time [s] and named Real columns of equal length, checked (see `problems`)."""
    time: list
    columns: dict                      # name -> list of floats
    interpolation: str = "linear"
    source: str = "inline"             # the CSV file, or "inline"
    units: dict = field(default_factory=dict)

    @classmethod
    def from_columns(cls, where, time, columns, interpolation="linear", source="inline",
                     units=None):
        """A table from lists; every problem is a ConfigurationError line naming `where`."""
        problems = table_problems(where, time, columns, interpolation)
        if problems:
            raise ConfigurationError("\n".join(problems))
        return cls([float(t) for t in time], {k: [float(x) for x in v] for k, v in columns.items()},
                   interpolation, source, dict(units or {}))

    def values_at(self, t):
        """[value of each column at time t], in column order."""
        return self.evaluator()(t)

    def evaluator(self):
        """A fast f(t) -> list of column values, for the master's loop."""
        times = self.time
        rows = [list(r) for r in zip(*self.columns.values())]
        n = len(times)
        first, last = rows[0], rows[-1]
        if n < 2:
            return lambda t: list(first)
        if self.interpolation == "previous":
            def previous(t):
                i0 = bisect_left(times, t)
                if i0 == 0:
                    return list(first)
                if i0 == n:
                    return list(last)
                i = i0 - 1
                while i + 1 < n and (times[i + 1] < t or _isclose(t, times[i + 1])):
                    i += 1
                return list(rows[i])
            return previous

        def linear(t):
            i0 = bisect_left(times, t)
            if i0 == 0:
                return list(first)
            if i0 == n:
                return list(last)
            if _isclose(t, times[i0]) and i0 < n - 1 and _isclose(times[i0], times[i0 + 1]):
                while i0 < n - 1 and _isclose(times[i0], times[i0 + 1]):
                    i0 += 1          # a jump at t: the value after it
                return list(rows[i0])
            t0, t1 = times[i0 - 1], times[i0]
            w0 = (t1 - t) / (t1 - t0)
            w1 = 1 - w0
            return [w0 * a + w1 * b for a, b in zip(rows[i0 - 1], rows[i0])]
        return linear


def table_problems(where, time, columns, interpolation):
    """One line per problem of a table (empty list: fine)."""
    out = []
    if interpolation not in INTERPOLATIONS:
        out.append(f"{where}: interpolation {interpolation!r} is unknown; accepted: "
                   + ", ".join(INTERPOLATIONS))
    if not columns:
        out.append(f"{where}: no value columns; give at least one besides time")
    for name in columns:
        if not isinstance(name, str) or not name or "." in name:
            out.append(f"{where}: column name {name!r} must be a non-empty name without '.'")
    for name, values in [("time", time)] + list(columns.items()):
        if not isinstance(values, (list, tuple)):
            out.append(f"{where}: {name} must be a list of numbers")
            continue
        bad = [(i, x) for i, x in enumerate(values)
               if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)]
        if bad:
            i, x = bad[0]
            more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
            out.append(f"{where}: {name}[{i}] = {x!r} is not a finite number{more}")
    if out:
        return out
    if not time:
        return [f"{where}: the table has no rows"]
    for name, values in columns.items():
        if len(values) != len(time):
            out.append(f"{where}: column {name} has {len(values)} values, time has {len(time)}")
    back = [i for i in range(1, len(time)) if time[i] < time[i - 1]]
    if back:
        i = back[0]
        out.append(f"{where}: times are not sorted: time[{i}] = {fmt_time(time[i])} s comes "
                   f"after time[{i - 1}] = {fmt_time(time[i - 1])} s (equal times make a jump; "
                   "decreasing ones are refused)")
    return out


def read_signal_csv(path, interpolation="linear", where=None, units=None):
    """A SignalTable from a CSV file: a header row, first column time [s], then one column
    per output, named by its header. Every problem found is one line of the error."""
    path = os.fspath(path)
    where = where or path
    try:
        with open(path, newline="") as f:
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    except FileNotFoundError:
        raise ConfigurationError(f"{where}: signal file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigurationError(f"{where}: cannot read {path}: {e}") from None
    if not rows:
        raise ConfigurationError(f"{where}: {path} is empty; expected a header row "
                                 "(time, then one name per column) and rows of numbers")
    header = [h.strip() for h in rows[0]]
    problems = []
    if len(header) < 2:
        problems.append(f"{where}: {path}: the header has {len(header)} column(s); expected "
                        "time and at least one output column")
    dups = sorted({h for h in header[1:] if header[1:].count(h) > 1})
    if dups:
        problems.append(f"{where}: {path}: column names repeated: {', '.join(dups)}")
    data = [[] for _ in header]
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            problems.append(f"{where}: {path} line {line}: {len(row)} cells, the header has "
                            f"{len(header)}")
            continue
        for j, cell in enumerate(row):
            try:
                x = float(cell)
            except ValueError:
                x = None
            if x is None or not math.isfinite(x):
                problems.append(f"{where}: {path} line {line}, column {header[j] or j + 1}: "
                                f"{cell.strip()!r} is not a finite number")
            data[j].append(x)
        if len(problems) >= 20:
            problems.append(f"{where}: {path}: stopped after 20 problems")
            break
    if problems:
        raise ConfigurationError("\n".join(problems))
    columns = dict(zip(header[1:], data[1:]))
    return SignalTable.from_columns(f"{where}: {path}", data[0], columns, interpolation,
                                    source=os.path.abspath(path), units=units)


@dataclass
class SignalSpec:
    """What System.add_signal records: looks like an InstanceSpec with outputs only."""
    name: str
    table: SignalTable
    step_multiple: int = 1

    def __post_init__(self):
        self.variables = {
            c: ModelVariable(name=c, valueReference=i, type="Real", causality="output",
                             variability="continuous", unit=self.table.units.get(c),
                             description=f"signal table {os.path.basename(self.table.source)}, "
                                         f"{self.table.interpolation}")
            for i, c in enumerate(self.table.columns)}

    def names_with(self, causality):
        return list(self.variables) if causality == "output" else []

    def describe(self):
        return (f"{self.name} (signal, {os.path.basename(self.table.source)}) has outputs "
                f"[{', '.join(self.variables)}] and no inputs")

    def metadata(self):
        return {"source": self.table.source, "interpolation": self.table.interpolation,
                "columns": list(self.table.columns), "rows": len(self.table.time),
                "units": dict(self.table.units)}

    def instance(self):
        return SignalInstance(self)


class SignalInstance:
    """The master's view of a signal: the calls of esoservo.cosim.instance.Instance that its loop uses.

    Its "step" moves its clock to the next grid time; its getter writes the table's
    values at the clock into the published array. The master steps signals after every
    FMU of a macro step, so consumers see the value at the start of their step.
    """

    fmi3 = False
    step_call = "fmi2DoStep"   # as an FMI 2 FMU's; named in no error (a table cannot fail)

    def __init__(self, spec):
        self.name = spec.name
        self.spec = spec
        self.time = None
        self._at = spec.table.evaluator()
        self._clock = 0.0
        self.published = None   # (table column per published value, their array): port()

    def start(self, grid):
        """At the grid's start; each step then moves to the next grid time (exact ticks)."""
        self._grid, self._k = grid, 0
        self._clock = self.time = grid.time(0)

    def port(self, variables):
        names = list(self.spec.table.columns)
        idx = [names.index(v.name) for v in variables]
        values = (ctypes.c_double * len(variables))()
        at = self._at
        self.published = (idx, values)

        def get():
            row = at(self._clock)
            for j, i in enumerate(idx):
                values[j] = row[i]
            return 0

        return [Port(get, lambda: 0, values, "signal", "signal", list(range(len(variables))))]

    def values_at_ticks(self, k0, k1):
        """The published values at ticks k0 .. k1-1 (what its port's get gives when its
        clock is there), as rows: the table the native loop publishes from."""
        idx, _ = self.published
        at, time = self._at, self._grid.time
        out = []
        for k in range(k0, k1):
            row = at(time(k))
            out.extend([row[i] for i in idx])
        return out

    def moved_to(self, k):
        """Its clock at tick k (after the native loop stepped it there)."""
        self._k = k
        self._clock = self._grid.time(k)

    def stepper(self):
        def step(t, h, _no_set_prior):
            self._k += 1
            self._clock = self._grid.time(self._k)
            return 0
        return step

    def fail(self, call, status, what=None, time=None):   # never called: a table cannot fail
        raise AssertionError(f"signal {self.name}: {call}")
