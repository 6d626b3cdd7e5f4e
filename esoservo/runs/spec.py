"""A run's spec and its verdict: the one home of "is my spec met?" for run, tune and study.

A scenario may carry it as a table (tune writes it from the motor file's [spec]):

    [spec]
    settling_time = 2.0      # s: the bounds hold for t >= settling_time
    max_error = 2e-3         # rad: max |x1d - theta_true| (the TRUE position) for t >= settling_time
    max_chatter = 0.1        # V: mean |u_k - u_(k-1)| over the samples with t >= settling_time (optional)
    max_voltage = 12.0       # V: max |u| over the whole run stays below it (optional; touching it
                             #    is saturation, a miss)

Every window here is t >= T (the sample at exactly T belongs to it). A window that holds fewer
than two samples (the run ends before settling_time) is named as such, never met.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# name: (unit, what is bounded); the order is the table's
BOUNDS = {
    "max_error": ("rad", "max |x1d - theta_true| for t >= {T} s"),
    "max_chatter": ("V", "mean |u_k - u_(k-1)| for t >= {T} s"),
    "max_voltage": ("V", "max |u| over the run (below the limit)"),
}
KEYS = ("settling_time",) + tuple(BOUNDS)
SATURATION = 1e-12   # 1: |u| >= limit * (1 - SATURATION) counts as touching the limit


class SpecError(ValueError):
    """A [spec] table that cannot be read: one line naming the key, the value and what is accepted."""


@dataclass(frozen=True)
class Spec:
    settling_time: float                 # s
    max_error: float                     # rad
    max_chatter: float | None = None     # V
    max_voltage: float | None = None     # V

    @classmethod
    def from_table(cls, table, where: str = "spec") -> "Spec":
        """The spec of a TOML table; SpecError (one line) on an unknown key, a missing
        required key or a value that is not a finite number > 0."""
        if not isinstance(table, dict):
            raise SpecError(f"{where}: must be a table with {', '.join(KEYS)}")
        for key in table:
            if key not in KEYS:
                raise SpecError(f"{where}.{key}: unknown key; accepted: {', '.join(KEYS)}")
        values = {}
        for key in KEYS:
            if key not in table:
                if key in ("settling_time", "max_error"):
                    raise SpecError(f"{where}.{key}: missing; a number > 0 is needed "
                                    f"({_unit(key)})")
                continue
            value = table[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise SpecError(f"{where}.{key} = {value!r}: accepted: a finite number > 0 "
                                f"({_unit(key)})")
            values[key] = float(value)
        return cls(**values)

    def to_table(self) -> dict:
        return {k: getattr(self, k) for k in KEYS if getattr(self, k) is not None}

    def toml_lines(self) -> list[str]:
        """The [spec] table as TOML lines, each value with its unit."""
        lines = ["[spec]"]
        for key, value in self.to_table().items():
            lines.append(f"{key} = {value!r}   # {_unit(key)}")
        return lines

    def verdict(self, time, true_error, u=None) -> "Verdict":
        """The verdict of one run from its columns on one time grid: time [s], the true
        position error x1d - theta_true [rad] and the input u [V] (None: no input bounds)."""
        time = np.asarray(time, dtype=float)
        err = np.abs(np.asarray(true_error, dtype=float))
        u = None if u is None else np.asarray(u, dtype=float)
        window = time >= self.settling_time
        n = int(np.count_nonzero(window))
        end = float(time[-1]) if len(time) else float("nan")
        results = []
        for key, (unit, what) in BOUNDS.items():
            limit = getattr(self, key)
            if limit is None or (key != "max_error" and u is None):
                continue
            if key == "max_voltage":
                value = float(np.max(np.abs(u))) if len(u) else float("nan")
                met = bool(np.all(np.isfinite(u)) and value < limit * (1 - SATURATION))
            elif n < 2:
                value, met = float("nan"), False
            elif key == "max_error":
                e = err[window]
                value = float(np.max(e)) if np.all(np.isfinite(e)) else float("inf")
                met = value <= limit
            else:
                du = np.abs(np.diff(u[window]))
                value = float(np.mean(du)) if np.all(np.isfinite(du)) else float("inf")
                met = value <= limit
            results.append(Bound(key, what.format(T=f"{self.settling_time:g}"), unit, value, limit, met))
        empty = None if n >= 2 else (f"the window t >= {self.settling_time:g} s holds {n} sample(s): "
                                     f"the run ends at {end:g} s")
        return Verdict(self, results, empty)

    def result_verdict(self, result, error=("reference.x1d", "plant.theta_true"),
                       input="controller.u") -> "Verdict":
        """The verdict of a co-simulation result (or a read result.csv): the true error is
        error[0] - error[1], the input `input` (None or absent: no input bounds)."""
        missing = [n for n in error if n not in result.names]
        if missing:
            raise KeyError(f"the spec needs the recorded columns {missing}; recorded: {list(result.names)}")
        e = np.asarray(result[error[0]], dtype=float) - np.asarray(result[error[1]], dtype=float)
        u = result[input] if input and input in result.names else None
        return self.verdict(result.time, e, u)


@dataclass(frozen=True)
class Bound:
    key: str          # a key of BOUNDS
    what: str         # what is bounded, in words
    unit: str
    value: float
    limit: float
    met: bool

    @property
    def margin(self) -> float:
        """limit - value, in the bound's unit (> 0: room left; NaN: not measured)."""
        return self.limit - self.value

    def line(self) -> str:
        word = "met" if self.met else "MISSED"
        if math.isnan(self.value):
            return f"{self.key}: {word}: {self.what}: not measured"
        return (f"{self.key}: {word}: {self.what} = {self.value:.4g} {self.unit} "
                f"(bound {self.limit:.4g} {self.unit}, margin {self.margin:+.3g} {self.unit}, "
                f"{self.margin / self.limit:+.1%})")


@dataclass(frozen=True)
class Verdict:
    spec: Spec
    bounds: list[Bound] = field(default_factory=list)
    empty_window: str | None = None     # why the window is empty, or None

    @property
    def met(self) -> bool:
        return self.empty_window is None and all(b.met for b in self.bounds)

    def lines(self) -> list[str]:
        head = "spec met" if self.met else "spec MISSED"
        out = [head + (f" ({self.empty_window})" if self.empty_window else "")]
        return out + ["  " + b.line() for b in self.bounds]

    def to_dict(self) -> dict:
        """For run.json / metrics JSON: the verdict and each bound's value, limit, margin."""
        return {"met": self.met, "empty_window": self.empty_window,
                "spec": self.spec.to_table(),
                "bounds": {b.key: {"value": b.value, "limit": b.limit, "margin": b.margin,
                                   "unit": b.unit, "met": b.met} for b in self.bounds}}


def _unit(key: str) -> str:
    return "s" if key == "settling_time" else BOUNDS[key][0]
