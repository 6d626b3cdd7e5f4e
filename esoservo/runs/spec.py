"""A run's spec and its verdict: the one home of "is my spec met?" for run, tune and study.

A scenario may carry it as a table (tune writes it from the motor file's [spec]):

    [spec]
    settling_time = 2.0      # s: the bounds hold for t >= settling_time
    max_error = 2e-3         # rad: max |x1d - theta_true| (the TRUE position) for t >= settling_time
    max_chatter = 0.1        # V: mean |u_k - u_(k-1)| over the samples with t >= settling_time (optional)
    max_voltage = 12.0       # V: max |u| over the whole run stays below it (optional; touching it
                             #    is saturation, a miss)

Every window here is t >= T (the sample at exactly T belongs to it): the figures judged are the
metrics' own (esoservo.runs.metrics: error_figures, input_figures, window_start), from arrays
(Spec.verdict) or streamed (SpecSink). A window that holds fewer than two samples (the run ends
before settling_time) is named as such, never met.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from esoservo.cosim.errors import ConfigurationError, closest_names
from esoservo.runs.metrics import (INPUT, TRUE_ERROR, MetricsSink, error_figures,
                                    input_figures)

# name: (unit, what is bounded); the order is the table's
BOUNDS = {
    "max_error": ("rad", "max |x1d - theta_true| for t >= {T} s"),
    "max_chatter": ("V", "mean |u_k - u_(k-1)| for t >= {T} s"),
    "max_voltage": ("V", "max |u| over the run (below the limit)"),
}
KEYS = ("settling_time",) + tuple(BOUNDS)
SATURATION = 1e-12   # 1: |u| >= limit * (1 - SATURATION) counts as touching the limit


class SpecError(ConfigurationError):
    """A [spec] table that cannot be read: one line naming the key, the value and what is
    accepted (a ConfigurationError, so a command reports it as bad input: exit 2)."""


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
                raise SpecError(f"{where}.{key}: unknown key; accepted: {', '.join(KEYS)}"
                                + closest_names(key, KEYS))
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
        """The verdict of one run from its columns on one non-decreasing time grid: time [s],
        the true position error x1d - theta_true [rad] and the input u [V] (None: no input
        bounds). The figures are the metrics' (esoservo.runs.metrics, the same window rule)."""
        time = np.asarray(time, dtype=float)
        if len(time) == 0:
            return self.judge(None, None, 0, float("nan"))
        error = error_figures(time, np.asarray(true_error, dtype=float), self.settling_time,
                              math.inf)
        inputs = None if u is None else input_figures(time, np.asarray(u, dtype=float),
                                                      self.settling_time)
        return self.judge(error, inputs, error["n_after"], float(time[-1]))

    def judge(self, error, inputs, n_window: int, end: float) -> "Verdict":
        """The verdict from a run's figures (esoservo.runs.metrics.error_figures of the true
        error and input_figures of u, both with after = settling_time; streamed or not):
        n_window samples with t >= settling_time, the run ending at `end` [s]."""
        results = []
        for key, (unit, what) in BOUNDS.items():
            limit = getattr(self, key)
            if limit is None or (key != "max_error" and inputs is None):
                continue
            if key == "max_voltage":
                peaks = [abs(inputs["u_min"]), abs(inputs["u_max"])]
                value = math.nan if any(math.isnan(p) for p in peaks) else max(peaks)
                met = math.isfinite(value) and value < limit * (1 - SATURATION)
            elif n_window < 2:
                value, met = float("nan"), False
            else:
                value = error["max_after"] if key == "max_error" else inputs["mean_abs_du_after"]
                value = value if math.isfinite(value) else math.inf   # a non-finite sample
                met = value <= limit
            results.append(Bound(key, what.format(T=f"{self.settling_time:g}"), unit, value,
                                 limit, bool(met)))
        empty = None if n_window >= 2 else (
            f"the window t >= {self.settling_time:g} s holds {n_window} sample(s): "
            f"the run ends at {end:g} s")
        return Verdict(self, results, empty)

    def result_verdict(self, result, error=TRUE_ERROR, input=INPUT) -> "Verdict":
        """The verdict of a co-simulation result (or a read result.csv): the true error is
        error[0] - error[1], the input `input` (None or absent: no input bounds)."""
        missing = [n for n in error if n not in result.names]
        if missing:
            raise KeyError(f"the spec needs the recorded columns {missing}; recorded: {list(result.names)}")
        e = np.asarray(result[error[0]], dtype=float) - np.asarray(result[error[1]], dtype=float)
        u = result[input] if input and input in result.names else None
        return self.verdict(result.time, e, u)


def scenario_spec(scenario) -> Spec | None:
    """The Spec of a loaded scenario's [spec] table (esoservo.cosim keeps it unread in
    scenario.tables), or None; SpecError (one line naming the file) when it is wrong."""
    table = getattr(scenario, "tables", {}).get("spec")
    return None if table is None else Spec.from_table(table, f"{scenario.path}: spec")


class SpecSink:
    """The verdict of a run streamed (a `samples` sink of esoservo.cosim.simulate, beside
    esoservo.runs.metrics.MetricsSink, whose streamed figures it judges): memory stays flat.
    verdict() after the run; None when the run lacks the true error's columns."""

    def __init__(self, spec: Spec, error=TRUE_ERROR, input=INPUT):
        self.spec, self.error, self.input = spec, tuple(error), input
        self.samples = list(self.error) + [input]   # the master gives those the system has
        self.metrics = None

    def open(self, columns, kinds):
        if not all(name in columns for name in self.error):
            self.missing = [name for name in self.error if name not in columns]
            return
        self.missing = []
        self.metrics = MetricsSink({"error": list(self.error),
                                    "input": self.input if self.input in columns else None,
                                    "after": self.spec.settling_time,
                                    "last": 0.0})   # no verdict reads it: keeps one block
        self.metrics.open(columns, kinds)

    def write(self, block):
        if self.metrics is not None:
            self.metrics.write(block)

    def verdict(self) -> "Verdict | None":
        if self.metrics is None:
            return None
        if self.metrics.rows == 0:
            return self.spec.judge(None, None, 0, float("nan"))
        f = self.metrics.figures()
        return self.spec.judge(f["error"], f["input"], f["error"]["n_after"], f["end"])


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
