"""Tracking metrics of one run, from recorded columns.

Our scenarios name the controller instance `controller`; its outputs z1 [rad]
(tracking error), u [V] and beta_hat [rad/s2] are what the metrics read by default.
Any other loop names its own in the scenario's [metrics] table (esoservo.cosim.scenario_tables):
error = "pi.e" or a pair ["setpoint.w", "mass.wA"] (error = first - second),
input = "pi.u", after = 5.0 (s) and last = 10.0 (s), the two windows. The metric names keep
"z1" for the error and "u" for the input; their units are the recorded variables' units.

The windows: ONE rule, t >= T (the sample at exactly T belongs to the window; window_start).
`after = T`: the samples with t >= T (max_abs_z1_after_Ts, rms_z1_after_Ts,
mean_abs_du_after_Ts); `last = L`: the samples with t >= t_end - L (max_abs_z1_last_Ls). The
names are derived from the windows (after = 2 gives max_abs_z1_after_2s). A window the run does
not fill is named as such (window_notes): a `last` longer than the run covers the whole run, an
`after` the run does not reach has no value.

By default z1 is the controller's error on the MEASURED position (noise and encoder included).
The true-position error x1d - theta_true (reference.x1d - plant.theta_true, rad) gets metrics
of its own (e.g. max_abs_true_error_after_5s) in every run that has those two variables,
whatever [metrics] says; the others are kept.

The wall time is not a metric (it depends on the machine): run.json has it (wall_time_s).
"""
from __future__ import annotations

import math

import numpy as np

from esoservo.controller_fmu.laws import LAWS
from esoservo.cosim.scenario_tables import METRICS_WINDOWS

ERROR, INPUT, GAIN = "controller.z1", "controller.u", "controller.beta_hat"
# the true tracking error x1d - theta_true: our reference's and our plant's true position
TRUE_ERROR = ("reference.x1d", "plant.theta_true")
# s, the default windows ([metrics] after, last): t >= AFTER and the last LAST seconds
AFTER, LAST = METRICS_WINDOWS["after"], METRICS_WINDOWS["last"]
DEFAULT_SPEC = {"error": [ERROR], "input": INPUT, "after": AFTER, "last": LAST}
# an error signal's name in the metric names: its words in the descriptions
_LABELS = {"z1": "z1", "true_error": "x1d - theta_true"}


def window_start(time, start) -> int:
    """The one window rule of the metrics and the spec: a window from `start` [s] holds the
    samples with t >= start. The index of its first sample in the non-decreasing `time`
    (len(time) when the window is empty)."""
    return int(np.searchsorted(time, start, side="left"))


def _ours(spec) -> bool:
    return spec is None or spec is DEFAULT_SPEC


def _windows(spec) -> tuple[float, float]:
    spec = spec or DEFAULT_SPEC
    return float(spec.get("after", AFTER)), float(spec.get("last", LAST))


def _seconds(x) -> str:
    return f"{float(x):g}s"


def error_names(name: str, after: float = AFTER, last: float = LAST) -> dict:
    """{figure: metric name} of the error `name` ("z1", "true_error") for the windows."""
    return {"max": f"max_abs_{name}", "max_after": f"max_abs_{name}_after_{_seconds(after)}",
            "max_last": f"max_abs_{name}_last_{_seconds(last)}",
            "rms_after": f"rms_{name}_after_{_seconds(after)}"}


def input_names(after: float = AFTER) -> dict:
    return {"u_min": "u_min", "u_max": "u_max", "mean_abs_du": "mean_abs_du",
            "mean_abs_du_after": f"mean_abs_du_after_{_seconds(after)}"}


def rms_key(after, name="z1") -> str:
    """The name of the RMS metric of the error `name` ("z1", "true_error") for a window
    starting at `after` seconds."""
    return error_names(name, after)["rms_after"]


def definitions(spec=None, true_error: bool = True, gain: bool = True) -> dict:
    """{metric: (kind, description)} in table order, for a [metrics] `spec` (None: ours).
    kind: "error", "input", "gain" or "true" (which variable's unit it has).
    true_error: the run has TRUE_ERROR's columns; gain: it reports final_beta_hat."""
    after, last = _windows(spec)
    out = {}

    def errors(name, kind):
        label = _LABELS[name]
        words = {"max": f"max |{label}|", "max_after": f"max |{label}| for t >= {after:g} s",
                 "max_last": f"max |{label}| over the last {last:g} s",
                 "rms_after": f"RMS of {label} for t >= {after:g} s"}
        for figure, key in error_names(name, after, last).items():
            out[key] = (kind, words[figure])

    errors("z1", "error")
    words = {"u_min": "min u", "u_max": "max u",
             "mean_abs_du": "mean |u_k - u_(k-1)| (chattering)",
             "mean_abs_du_after": f"mean |u_k - u_(k-1)| for t >= {after:g} s"}
    for figure, key in input_names(after).items():
        out[key] = ("input", words[figure])
    if gain:
        out["final_beta_hat"] = ("gain", "final beta_hat")
    if true_error:
        errors("true_error", "true")
    return out


_DEFAULT_UNITS = {"error": "rad", "input": "V", "gain": "rad/s2", "true": "rad"}
# name: (unit, description) of every metric of our loop with the default windows, in table order
METRICS = {k: (_DEFAULT_UNITS[kind], text) for k, (kind, text) in definitions().items()}
# the metrics of the true-position error (TRUE_ERROR): present only where a run has its columns
TRUE_METRICS = tuple(k for k, (kind, _) in definitions().items() if kind == "true")


def error_figures(time, error, after=AFTER, last=LAST) -> dict:
    """max |e|, max |e| and the RMS of e for t >= after, max |e| for t >= t_end - last, and
    n_after (the samples with t >= after), from arrays on one non-decreasing time grid [s]."""
    abs_error = np.abs(error)
    settled = error[window_start(time, after):]
    recent = abs_error[window_start(time, time[-1] - last):]   # never empty: t_end is in it
    nan = float("nan")
    return {"max": float(np.max(abs_error)),
            "max_after": float(np.max(np.abs(settled))) if len(settled) else nan,
            "max_last": float(np.max(recent)),
            "rms_after": float(np.sqrt(np.mean(settled * settled))) if len(settled) else nan,
            "n_after": len(settled)}


def input_figures(time, u, after=AFTER) -> dict:
    """min u, max u, mean |u_k - u_(k-1)| over the run and over the pairs with both samples
    at t >= after."""
    du = np.abs(np.diff(u))
    du_after = du[window_start(time, after):]    # du[j] = |u[j+1] - u[j]|: both in iff j >= start
    nan = float("nan")
    return {"u_min": float(np.min(u)), "u_max": float(np.max(u)),
            "mean_abs_du": float(np.mean(du)),
            "mean_abs_du_after": float(np.mean(du_after)) if len(du_after) else nan}


def _named(figures, names) -> dict:
    return {names[k]: v for k, v in figures.items() if k in names}


def _check_time(time):
    if len(time) < 2:
        raise ValueError("metrics need at least two recorded points")
    if not np.all(time[1:] >= time[:-1]):
        raise ValueError("metrics need a non-decreasing time column")


def tracking_metrics(time, z1, u, beta_hat=None, after=AFTER, true_error=None,
                     last=LAST) -> dict:
    """The metrics of `definitions` from arrays sampled on one non-decreasing time grid
    [s]; u may be None (no input metrics: NaN); true_error (x1d - theta_true, rad), if given,
    adds the true-error metrics."""
    time, z1 = (np.asarray(a, dtype=float) for a in (time, z1))
    _check_time(time)
    nan = float("nan")
    out = _named(error_figures(time, z1, after, last), error_names("z1", after, last))
    names = input_names(after)
    if u is None:
        out.update(dict.fromkeys(names.values(), nan))
    else:
        out.update(_named(input_figures(time, np.asarray(u, dtype=float), after), names))
    out["final_beta_hat"] = float(beta_hat[-1]) if beta_hat is not None else nan
    if true_error is not None:
        out.update(_named(error_figures(time, np.asarray(true_error, dtype=float), after, last),
                          error_names("true_error", after, last)))
    return out


def result_metrics(result, spec=None) -> dict:
    """Metrics of a co-simulation result: by default of controller.z1 and controller.u;
    `spec` (a scenario's [metrics]: {"error": [ref] or [ref, ref], "input": ref or None,
    "after": s, "last": s}) names the error (first - second) and the input of any other loop."""
    spec = spec or DEFAULT_SPEC
    names = list(spec["error"]) + ([spec["input"]] if spec.get("input") else [])
    missing = [name for name in names if name not in result.names]
    if missing:
        raise KeyError(f"metrics need the recorded columns {missing}; recorded: {list(result.names)}")
    error = result[spec["error"][0]].astype(float)
    if len(spec["error"]) == 2:
        error = error - result[spec["error"][1]]
    after, last = _windows(spec)
    inp = result[spec["input"]] if spec.get("input") else None
    gain = result[GAIN] if GAIN in result.names else None
    true_error = (np.asarray(result[TRUE_ERROR[0]], dtype=float) - result[TRUE_ERROR[1]]
                  if all(n in result.names for n in TRUE_ERROR) else None)
    m = tracking_metrics(result.time, error, inp, gain, after=after, true_error=true_error,
                         last=last)
    if not _ours(spec) and gain is None:   # another loop: no beta_hat to report
        m.pop("final_beta_hat")
    return m


def metric_units(spec=None, unit_of=lambda ref: None, true_error=True) -> dict:
    """{metric: unit}; unit_of(ref) gives a recorded variable's unit (None: not declared),
    our defaults otherwise (the error's unit for the error metrics, the input's for u).
    true_error: the run has TRUE_ERROR's columns (their metrics are listed)."""
    ours = _ours(spec)
    spec = spec or DEFAULT_SPEC
    units = {"error": unit_of(spec["error"][0]),
             "input": unit_of(spec["input"]) if spec.get("input") else None,
             "gain": unit_of(GAIN), "true": unit_of(TRUE_ERROR[1])}
    gain = ours or units["gain"] is not None
    return {key: units[kind] or (_DEFAULT_UNITS[kind] if ours or kind == "true" else "")
            for key, (kind, _) in definitions(spec, true_error, gain).items()}


def window_notes(spec, start: float, end: float, n_after: int, true_error: bool) -> dict:
    """{metric: note} for the windowed metrics whose window a run from `start` to `end` [s]
    does not fill: a `last` window longer than the run (its metrics cover the whole run),
    an `after` window with no sample (no value) or one (no mean |du|). n_after: the samples
    with t >= after. Empty for a run that fills every window."""
    after, last = _windows(spec)
    names = [error_names("z1", after, last)] + \
        ([error_names("true_error", after, last)] if true_error else [])
    du_after = input_names(after)["mean_abs_du_after"]
    notes = {}
    if end - start < last * (1 - 1e-9):   # the run is shorter than the window (to rounding)
        for n in names:
            notes[n["max_last"]] = (f"the last {last:g} s is longer than the run, "
                                    f"{start:g} .. {end:g} s: the value is the whole run's")
    if n_after == 0:
        empty = f"no value: no sample with t >= {after:g} s (the run ends at {end:g} s)"
        for key in [n[figure] for n in names for figure in ("max_after", "rms_after")] + [du_after]:
            notes[key] = empty
    elif n_after == 1:
        notes[du_after] = (f"no value: one sample with t >= {after:g} s, no step of u "
                           f"(the run ends at {end:g} s)")
    return notes


# how each law of our controller uses beta_hat (its Law.robust_gain: adaptive, fixed, or none,
# when beta_hat is 0): the table writes "-" where a metric does not apply
_ROBUST_CELLS = {None: {"final_beta_hat": lambda v: "-"},
                 "fixed": {"final_beta_hat": lambda v: f"{v:.3g} (fixed)"}, "adaptive": {}}
LAW_CELLS = {law.key: _ROBUST_CELLS[law.robust_gain] for law in LAWS}


def cell_text(text) -> str:
    """A Markdown table cell: a | in it would end the cell, a line break the row."""
    return str(text).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def unit_text(unit) -> str:
    """A unit as written after a value or a heading: "" for none or dimensionless ("1")."""
    return "" if unit in (None, "", "1") else str(unit)


def heading(text, unit) -> str:
    """A column heading with its unit in brackets, none for a dimensionless one."""
    unit = unit_text(unit)
    return f"{text} [{unit}]" if unit else str(text)


def markdown_table(rows: dict[str, dict], laws: dict | None = None, spec=None) -> str:
    """A Markdown table: one row per run name, one column per metric of `spec` (a [metrics]
    table; None: ours) with its unit. laws: {run name: a law's key
    (controller_fmu.laws.LAWS)}, for the metrics that do not apply to a law ("-"); a metric
    that is NaN or missing (no input recorded, ...) is "-" too."""
    columns = {k: (_DEFAULT_UNITS[kind], text) for k, (kind, text) in definitions(spec).items()}
    head = "| run | " + " | ".join(cell_text(heading(d, u)) for u, d in columns.values()) + " |"
    rule = "|---" * (len(columns) + 1) + "|"
    lines = [head, rule]
    for name, m in rows.items():
        special = LAW_CELLS.get((laws or {}).get(name), {})
        cells = []
        for k in columns:
            v = m.get(k, float("nan"))
            if not isinstance(v, (int, float)) or not np.isfinite(v):
                cells.append("-")
            elif k in special:
                cells.append(cell_text(special[k](v)))
            else:
                cells.append(f"{v:.3g}")
        lines.append(f"| {cell_text(name)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


class _ErrorStream:
    """error_figures of one error signal, from blocks as they stream."""

    def __init__(self, after, last):
        self.after, self.last = after, last
        self.max_abs = self.max_after = 0.0
        self.nan = self.nan_after = False   # numpy's max says NaN; Python's max does not
        self.sum_sq_after, self.n_after = 0.0, 0
        self.recent = []            # [(time, |e|)] blocks covering the last `last` seconds

    def write(self, t, e):
        abs_e = np.abs(e)
        self.max_abs = max(self.max_abs, float(np.max(abs_e)))
        self.nan = self.nan or bool(np.isnan(abs_e).any())
        settled = e[window_start(t, self.after):]
        if len(settled):
            abs_settled = np.abs(settled)
            self.max_after = max(self.max_after, float(np.max(abs_settled)))
            self.nan_after = self.nan_after or bool(np.isnan(abs_settled).any())
            self.sum_sq_after += float(np.sum(settled * settled))
            self.n_after += len(settled)
        self.recent.append((t.copy(), abs_e))
        end = float(t[-1])
        while len(self.recent) > 1 and self.recent[1][0][0] <= end - self.last:
            self.recent.pop(0)      # the next block starts inside the window or before it

    def figures(self):
        t = np.concatenate([b[0] for b in self.recent])
        e = np.concatenate([b[1] for b in self.recent])
        nan = float("nan")
        return {"max": nan if self.nan else self.max_abs,
                "max_after": nan if self.nan_after or not self.n_after else self.max_after,
                "max_last": float(np.max(e[window_start(t, t[-1] - self.last):])),
                "rms_after": (math.sqrt(self.sum_sq_after / self.n_after)
                              if self.n_after else nan),
                "n_after": self.n_after}


class _InputStream:
    """input_figures of one input signal, from blocks as they stream."""

    def __init__(self, after):
        self.after = after
        self.u_min, self.u_max = float("inf"), float("-inf")
        self.nan = False            # numpy's max/min say NaN; Python's max/min do not
        self.sum_abs_du = self.sum_abs_du_after = 0.0
        self.n_du = self.n_du_after = 0
        self.last_u = self.last_t = None

    def write(self, t, u):
        self.nan = self.nan or bool(np.isnan(u).any())
        self.u_min = min(self.u_min, float(np.min(u)))
        self.u_max = max(self.u_max, float(np.max(u)))
        du = np.abs(np.diff(u))
        if self.last_u is not None:   # the pair across two blocks
            step = abs(float(u[0]) - self.last_u)
            self.sum_abs_du += step
            self.n_du += 1
            if self.last_t >= self.after:
                self.sum_abs_du_after += step
                self.n_du_after += 1
        self.sum_abs_du += float(np.sum(du))
        self.n_du += len(du)
        du_after = du[window_start(t, self.after):]
        self.sum_abs_du_after += float(np.sum(du_after))
        self.n_du_after += len(du_after)
        self.last_u, self.last_t = float(u[-1]), float(t[-1])

    def figures(self):
        nan = float("nan")
        return {"u_min": nan if self.nan else self.u_min,
                "u_max": nan if self.nan else self.u_max,
                "mean_abs_du": self.sum_abs_du / self.n_du if self.n_du else nan,
                "mean_abs_du_after": (self.sum_abs_du_after / self.n_du_after
                                      if self.n_du_after else nan)}


class MetricsSink:
    """The metrics of `tracking_metrics`, computed from the blocks of every macro step as
    they stream (a `samples` sink of esoservo.cosim.simulate: every sample even when the
    output interval is coarser or nothing is recorded): memory is one block plus the last
    `last` s of the errors, whatever the run length. `spec` as for result_metrics (default:
    our controller's z1 and u). `metrics()` gives the dict, or {"note": ...} when the run did
    not record the columns or has fewer than two rows; `windows()` the notes of the windows
    the run does not fill."""

    def __init__(self, spec=None):
        self.spec = spec = spec or DEFAULT_SPEC
        self.after, self.last = _windows(spec)
        # what it reads, at every macro step whatever the output interval (simulate's
        # `samples` sinks); the master gives those the system has
        self.samples = list(spec["error"]) + ([spec["input"]] if spec.get("input") else [])
        if _ours(spec):
            self.samples.append(GAIN)
        self.samples += [name for name in TRUE_ERROR if name not in self.samples]

    def open(self, columns, kinds):
        spec = self.spec
        names = list(spec["error"]) + ([spec["input"]] if spec.get("input") else [])
        self.missing = [name for name in names if name not in columns]
        if self.missing:
            self.columns = list(columns)
            return
        self.z = [columns.index(name) for name in spec["error"]]
        self.u = columns.index(spec["input"]) if spec.get("input") else None
        self.b = columns.index(GAIN) if GAIN in columns else None
        self.true = ([columns.index(name) for name in TRUE_ERROR]
                     if all(name in columns for name in TRUE_ERROR) else None)
        self.first_time = self.last_time = None
        self.rows = 0
        self.z1 = _ErrorStream(self.after, self.last)
        self.true_error = _ErrorStream(self.after, self.last) if self.true else None
        self.input = _InputStream(self.after) if self.u is not None else None
        self.final_beta_hat = float("nan")

    def write(self, block):
        if self.missing or len(block) == 0:
            return
        t = block[:, 0]
        if self.first_time is None:
            self.first_time = float(t[0])
        self.last_time = float(t[-1])
        self.rows += len(block)
        self.z1.write(t, block[:, self.z[0]] - block[:, self.z[1]] if len(self.z) == 2
                      else block[:, self.z[0]])
        if self.true_error is not None:
            self.true_error.write(t, block[:, self.true[0]] - block[:, self.true[1]])
        if self.input is not None:
            self.input.write(t, block[:, self.u])
        if self.b is not None:
            self.final_beta_hat = float(block[-1, self.b])

    def ready(self) -> bool:
        """The run recorded the columns and at least two rows."""
        return not self.missing and self.rows >= 2

    def figures(self) -> dict:
        """{"error": error_figures, "input": input_figures or None, "true": ... or None,
        "start", "end"} of the run so far (ready() must hold)."""
        return {"error": self.z1.figures(),
                "input": self.input.figures() if self.input is not None else None,
                "true": self.true_error.figures() if self.true_error is not None else None,
                "start": self.first_time, "end": self.last_time}

    def metrics(self) -> dict:
        if self.missing:
            hint = ("; name them in a [metrics] table (error = ..., input = ...)"
                    if _ours(self.spec) else "")
            return {"note": f"metrics need the recorded columns {self.missing}; recorded: "
                            f"{self.columns[1:]}{hint}"}
        if self.rows < 2:
            return {"note": "metrics need at least two recorded points"}
        after, last = self.after, self.last
        f = self.figures()
        out = _named(f["error"], error_names("z1", after, last))
        names = input_names(after)
        out.update(_named(f["input"], names) if f["input"] is not None
                   else dict.fromkeys(names.values(), float("nan")))
        out["final_beta_hat"] = self.final_beta_hat
        if f["true"] is not None:
            out.update(_named(f["true"], error_names("true_error", after, last)))
        if not _ours(self.spec) and self.b is None:
            out.pop("final_beta_hat")
        return out

    def windows(self) -> dict:
        """window_notes of this run (empty before two rows)."""
        if not self.ready():
            return {}
        return window_notes(self.spec, self.first_time, self.last_time, self.z1.n_after,
                            self.true_error is not None)
