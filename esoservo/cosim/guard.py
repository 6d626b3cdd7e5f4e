"""Divergence guard: stop a run whose Reals become non-finite or leave their limits.

Checked once per chunk of macro steps (esoservo.cosim.master._CHUNK, through observers.GuardWatch), not per step, so it costs
nothing measurable in the loop:

* every recorded Real, on each row recorded since the last check (numpy, vectorized;
  also before each block goes to the sinks, so no streamed row escapes it): the first
  offending row names the variable, its value and the row's time exactly;
* every connected Real output that is not recorded, at the check (its current value);
* `limits` {"instance.variable": (low, high)}: a recorded value outside [low, high]
  (limited variables are always recorded: simulate adds them to `record`).

A violation raises DivergedError (a CosimError: the partial result is kept, up to and
including the offending row). When an FMU fails after the values already diverged
(e.g. it refuses an infinite input), the divergence is reported as the cause.
"""
from __future__ import annotations

import math

import numpy as np

from .errors import ConfigurationError, DivergedError, fmt_time
from .values import value_class


def check_limits(system, limits):
    """{ref: (low, high)} as floats; ConfigurationError naming the first bad entry."""
    out = {}
    for ref, bounds in dict(limits or {}).items():
        try:
            _, var = system.variable(ref)
        except ConfigurationError as e:
            raise ConfigurationError(f"limits: {e}") from None
        if value_class(var.type) not in ("float", "int"):
            raise ConfigurationError(f"limits: {ref} is {var.type}; only numbers can be bounded")
        ok = (isinstance(bounds, (list, tuple)) and len(bounds) == 2
              and all(isinstance(b, (int, float)) and not isinstance(b, bool) and not math.isnan(b)
                      for b in bounds))
        if not ok or bounds[0] > bounds[1]:
            raise ConfigurationError(f"limits: {ref} needs [low, high] with low <= high, "
                                     f"got {bounds!r}")
        out[ref] = (float(bounds[0]), float(bounds[1]))
    return out


class Guard:
    """Checks the recorder's new rows and the published connected Reals (see module doc)."""

    def __init__(self, system, record, limits, pub_pos):
        self.names = list(record)
        floats = []
        for j, ref in enumerate(record):
            _, var = system.variable(ref)
            if value_class(var.type) == "float":
                floats.append(j + 1)              # column in the recorder's table
        self.float_cols = np.array(floats, dtype=int)
        # the usual case, the Real columns side by side: a slice, checked without copying it first
        self.float_slice = (slice(int(floats[0]), int(floats[-1]) + 1)
                            if floats and list(floats) == list(range(floats[0], floats[-1] + 1)) else None)
        self.limits = [(record.index(ref) + 1, lo, hi, ref) for ref, (lo, hi) in limits.items()]
        self.unrecorded = []                      # (array, index, name) of connected Reals
        recorded = set(record)
        for c in system.connections:
            _, var = system.variable(c.src)
            if c.src not in recorded and value_class(var.type) == "float":
                inst, name = c.src.split(".", 1)
                arr, i = pub_pos[(inst, name)]
                if (arr, i, c.src) not in self.unrecorded:
                    self.unrecorded.append((arr, i, c.src))
        self.checked = 0                          # rows checked so far

    def scan(self, rec):
        """Raise DivergedError at the first offending row among the rows of the recorder's
        buffer not yet checked (rec.data[checked:fill]); the recorder then ends at that row."""
        found = self._scan(rec)
        if found is not None:
            raise found

    def _scan(self, rec):
        a, b = self.checked, rec.fill
        if b <= a:
            return None
        block = rec.data[a:b]
        first = None                              # (row, column, bounds) of the earliest
        if self.float_cols.size and not (self.float_slice is not None
                                         and np.isfinite(block[:, self.float_slice]).all()):
            bad = ~np.isfinite(block[:, self.float_cols])
            if bad.any():
                r, c = np.argwhere(bad)[0]
                first = (int(r), int(self.float_cols[c]), None)
        for col, lo, hi, ref in self.limits:
            out = (block[:, col] < lo) | (block[:, col] > hi)
            if out.any():
                r = int(np.argmax(out))
                if first is None or r < first[0]:
                    first = (r, col, (lo, hi))
        if first is None:
            self.checked = b
            return None
        r, col, bounds = first
        row = a + r
        t = float(rec.data[row, 0])
        found = _diverged(self.names[col - 1], float(rec.data[row, col]), t, bounds)
        # keep the rows up to and including the offending one
        rec.rows -= b - (row + 1)
        rec.fill = row + 1
        rec.last_tick = int(round((t - rec.grid.start_time) / rec.grid.step_size))
        self.checked = row + 1
        return found

    def find(self, rec, t_now=None):
        """The first violation in rows not yet checked (and, when t_now is given, in the
        connected outputs now), as a DivergedError; None when all is well."""
        found = self._scan(rec)
        if found is None and t_now is not None:
            for arr, i, name in self.unrecorded:
                x = arr[i]
                if not math.isfinite(x):
                    found = _diverged(name, x, t_now, None)
                    break
        return found

    def check(self, rec, t_now):
        found = self.find(rec, t_now)
        if found is not None:
            raise found


def _diverged(name, value, t, bounds):
    if bounds is None:
        what = f"{name} became {value!r}"
        reason = "non-finite"
    else:
        what = (f"{name} = {value:.6g} left its limits [{bounds[0]:.6g}, {bounds[1]:.6g}]")
        reason = "limits"
    err = DivergedError(f"diverged: {what} at t = {fmt_time(t)} s", time=t)
    err.variable, err.value, err.bounds, err.reason = name, value, bounds, reason
    return err
