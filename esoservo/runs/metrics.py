"""Tracking metrics of one run, from recorded columns.

Our scenarios name the controller instance `controller`; its outputs z1 [rad]
(tracking error), u [V] and beta_hat [rad/s2] are what the metrics read by default.
Any other loop names its own in the scenario's [metrics] table (esoservo.cosim.scenario_tables):
error = "pi.e" or a pair ["setpoint.w", "mass.wA"] (error = first - second),
input = "pi.u", after = 5.0 (s, start of the RMS window). The metric names keep "z1"
for the error and "u" for the input; their units are the recorded variables' units.

By default z1 is the controller's error on the MEASURED position (noise and encoder included).
The true-position error x1d - theta_true (reference.x1d - plant.theta_true, rad) gets metrics
of its own (TRUE_METRICS, e.g. rms_true_error_after_5s) in every run that has those two
variables, whatever [metrics] says; the others are kept.
"""
from __future__ import annotations

import numpy as np

from esoservo.controller_fmu.laws import LAWS

ERROR, INPUT, GAIN = "controller.z1", "controller.u", "controller.beta_hat"
# the true tracking error x1d - theta_true: our reference's and our plant's true position
TRUE_ERROR = ("reference.x1d", "plant.theta_true")

# name: (unit, description) of every metric, in table order
METRICS = {
    "max_abs_z1": ("rad", "max |z1|"),
    "max_abs_z1_last_10s": ("rad", "max |z1| over the last 10 s"),
    "rms_z1_after_5s": ("rad", "RMS of z1 after 5 s"),
    "u_min": ("V", "min u"),
    "u_max": ("V", "max u"),
    "mean_abs_du": ("V", "mean |u_k - u_(k-1)| (chattering)"),
    "final_beta_hat": ("rad/s2", "final beta_hat"),
    "max_abs_true_error": ("rad", "max |x1d - theta_true|"),
    "max_abs_true_error_last_10s": ("rad", "max |x1d - theta_true| over the last 10 s"),
    "rms_true_error_after_5s": ("rad", "RMS of x1d - theta_true after 5 s"),
    "wall_time": ("s", "wall time"),
}
# the metrics of the true-position error (TRUE_ERROR): present only where a run has its columns
TRUE_METRICS = ("max_abs_true_error", "max_abs_true_error_last_10s", "rms_true_error_after_5s")
WINDOW = 10.0   # s, the window of the *_last_10s metrics


def _error_metrics(time, error, after, name):
    """max |e|, max |e| over the last WINDOW s and the RMS of e after `after` s, named for
    `name` ("z1" or "true_error")."""
    nan = float("nan")
    abs_error = np.abs(error)
    if np.all(time[1:] >= time[:-1]):
        # a time grid (every result of the master): the windows are slices, no masks or copies;
        # the same elements in the same order, so the same numbers
        last = abs_error[np.searchsorted(time, time[-1] - WINDOW, side="left"):]
        settled = error[np.searchsorted(time, after, side="right"):]
    else:
        last = abs_error[time >= time[-1] - WINDOW]
        settled = error[time > after]
    return {f"max_abs_{name}": float(np.max(abs_error)),
            f"max_abs_{name}_last_10s": float(np.max(last)),
            rms_key(after, name): float(np.sqrt(np.mean(settled * settled))) if len(settled) else nan}


def tracking_metrics(time, z1, u, beta_hat=None, wall_time=float("nan"), after=5.0,
                     true_error=None) -> dict:
    """The metrics of METRICS from arrays sampled on one time grid (seconds); u may be
    None (no input metrics); the RMS window starts after `after` seconds; true_error
    (x1d - theta_true, rad), if given, adds TRUE_METRICS."""
    time, z1 = (np.asarray(a, dtype=float) for a in (time, z1))
    if len(time) < 2:
        raise ValueError("metrics need at least two recorded points")
    nan = float("nan")
    u = None if u is None else np.asarray(u, dtype=float)
    out = _error_metrics(time, z1, after, "z1")
    out.update({
        "u_min": nan if u is None else float(np.min(u)),
        "u_max": nan if u is None else float(np.max(u)),
        "mean_abs_du": nan if u is None else float(np.mean(np.abs(np.diff(u)))),
        "final_beta_hat": float(beta_hat[-1]) if beta_hat is not None else float("nan"),
    })
    if true_error is not None:
        out.update(_error_metrics(time, np.asarray(true_error, dtype=float), after, "true_error"))
    out["wall_time"] = float(wall_time)
    return out


DEFAULT_SPEC = {"error": [ERROR], "input": INPUT, "after": 5.0}


def result_metrics(result, spec=None) -> dict:
    """Metrics of a co-simulation result: by default of controller.z1 and controller.u;
    `spec` (a scenario's [metrics]: {"error": [ref] or [ref, ref], "input": ref or None,
    "after": s}) names the error (first - second) and the input of any other loop."""
    spec = spec or DEFAULT_SPEC
    names = list(spec["error"]) + ([spec["input"]] if spec.get("input") else [])
    missing = [name for name in names if name not in result.names]
    if missing:
        raise KeyError(f"metrics need the recorded columns {missing}; recorded: {list(result.names)}")
    error = result[spec["error"][0]].astype(float)
    if len(spec["error"]) == 2:
        error = error - result[spec["error"][1]]
    after = float(spec.get("after", 5.0))
    inp = result[spec["input"]] if spec.get("input") else None
    gain = result[GAIN] if GAIN in result.names else None
    true_error = (np.asarray(result[TRUE_ERROR[0]], dtype=float) - result[TRUE_ERROR[1]]
                  if all(n in result.names for n in TRUE_ERROR) else None)
    m = tracking_metrics(result.time, error, inp, gain,
                         result.metadata.get("wall_time_s", float("nan")), after=after,
                         true_error=true_error)
    if spec is not DEFAULT_SPEC and gain is None:   # another loop: no beta_hat to report
        m.pop("final_beta_hat")
    return m


def metric_units(spec=None, unit_of=lambda ref: None, true_error=True) -> dict:
    """{metric: unit}; unit_of(ref) gives a recorded variable's unit (None: not declared),
    our defaults otherwise (the error's unit for the error metrics, the input's for u).
    true_error: the run has TRUE_ERROR's columns (TRUE_METRICS are listed)."""
    spec = spec or DEFAULT_SPEC
    err_unit = unit_of(spec["error"][0]) or (METRICS["max_abs_z1"][0] if spec is DEFAULT_SPEC else "")
    in_unit = (unit_of(spec["input"]) if spec.get("input") else None) or \
        (METRICS["u_min"][0] if spec is DEFAULT_SPEC else "")
    after = spec.get("after", 5.0)
    units = {}
    for key, (unit, _) in METRICS.items():
        if key in TRUE_METRICS:
            if true_error:
                units[rms_key(after, "true_error") if key.startswith("rms_") else key] = \
                    unit_of(TRUE_ERROR[1]) or unit
            continue
        if key.startswith(("max_abs_z1", "rms_z1")):
            unit = err_unit
        elif key in ("u_min", "u_max", "mean_abs_du"):
            unit = in_unit
        units[rms_key(after) if key == "rms_z1_after_5s" else key] = unit
    if spec is not DEFAULT_SPEC and unit_of(GAIN) is None:
        units.pop("final_beta_hat")
    return units


def rms_key(after, name="z1") -> str:
    """The name of the RMS metric of the error `name` ("z1", "true_error") for a window
    starting at `after` seconds."""
    return f"rms_{name}_after_{float(after):g}s"


# how each law of our controller uses beta_hat (its Law.robust_gain: adaptive, fixed, or none,
# when beta_hat is 0): the table writes "-" where a metric does not apply
_ROBUST_CELLS = {None: {"final_beta_hat": lambda v: "-"},
                 "fixed": {"final_beta_hat": lambda v: f"{v:.3g} (fixed)"}, "adaptive": {}}
LAW_CELLS = {law.key: _ROBUST_CELLS[law.robust_gain] for law in LAWS}


def _cell_text(text):
    """A Markdown table cell: a | in it would end the cell."""
    return text.replace("|", "\\|")


def markdown_table(rows: dict[str, dict], laws: dict | None = None) -> str:
    """A Markdown table: one row per run name, one column per metric with its unit.
    laws: {run name: a law's key (controller_fmu.laws.LAWS)}, for the metrics that do not apply to a law
    ("-"); a metric that is NaN or missing (no input recorded, ...) is "-" too."""
    head = "| run | " + " | ".join(_cell_text(f"{d} [{u}]") for u, d in METRICS.values()) + " |"
    rule = "|---" * (len(METRICS) + 1) + "|"
    lines = [head, rule]
    for name, m in rows.items():
        special = LAW_CELLS.get((laws or {}).get(name), {})
        cells = []
        for k in METRICS:
            v = m.get(k, float("nan"))
            if not isinstance(v, (int, float)) or not np.isfinite(v):
                cells.append("-")
            elif k in special:
                cells.append(special[k](v))
            else:
                cells.append(f"{v:.3g}" if k != "wall_time" else f"{v:.1f}")
        lines.append(f"| {_cell_text(name)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


class _ErrorStream:
    """max |e|, the RMS after `after` s and the last WINDOW s of |e| of one error signal, from
    blocks as they stream."""

    def __init__(self, after):
        self.after = after
        self.max_abs = 0.0
        self.nan = False            # numpy's max says NaN; Python's max does not
        self.sum_sq_after, self.n_after = 0.0, 0
        self.recent = []            # [(time, |e|)] blocks covering the last WINDOW seconds

    def write(self, t, e):
        e = np.abs(e)
        self.max_abs = max(self.max_abs, float(np.max(e)))
        self.nan = self.nan or bool(np.isnan(e).any())
        settled = t > self.after
        if settled.any():
            self.sum_sq_after += float(np.sum(e[settled] ** 2))
            self.n_after += int(settled.sum())
        self.recent.append((t.copy(), e))
        last = float(t[-1])
        while len(self.recent) > 1 and self.recent[0][0][-1] < last - WINDOW:
            self.recent.pop(0)

    def metrics(self, name):
        t = np.concatenate([b[0] for b in self.recent])
        e = np.concatenate([b[1] for b in self.recent])
        nan = float("nan")
        return {f"max_abs_{name}": nan if self.nan else self.max_abs,
                f"max_abs_{name}_last_10s": float(np.max(e[t >= t[-1] - WINDOW])),
                rms_key(self.after, name): (float(np.sqrt(self.sum_sq_after / self.n_after))
                                            if self.n_after else nan)}


class MetricsSink:
    """The metrics of `tracking_metrics`, computed from the blocks of every macro step as
    they stream (a `samples` sink of esoservo.cosim.simulate: every sample even when the
    output interval is coarser or nothing is recorded): memory is one block plus the last
    10 s of z1, whatever the run length. `spec` as for result_metrics (default: our controller's z1 and u).
    `metrics(wall_time)` gives the dict, or {"note": ...} when the run did not record the
    columns or has fewer than two rows."""

    WINDOW = WINDOW

    def __init__(self, spec=None):
        self.spec = spec = spec or DEFAULT_SPEC
        # what it reads, at every macro step whatever the output interval (simulate's
        # `samples` sinks); the master gives those the system has
        self.samples = list(spec["error"]) + ([spec["input"]] if spec.get("input") else [])
        if spec is DEFAULT_SPEC:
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
        self.after = float(spec.get("after", 5.0))
        self.b = columns.index(GAIN) if GAIN in columns else None
        self.true = ([columns.index(name) for name in TRUE_ERROR]
                     if all(name in columns for name in TRUE_ERROR) else None)
        self.first_time = None
        self.rows = 0
        self.z1 = _ErrorStream(self.after)
        self.true_error = _ErrorStream(self.after) if self.true else None
        self.u_min, self.u_max = float("inf"), float("-inf")
        self.sum_abs_du, self.last_u = 0.0, None
        self.final_beta_hat = float("nan")
        self.u_nan = False   # numpy's max/min say NaN; Python's max/min do not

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
        if self.u is not None:
            u = block[:, self.u]
            self.u_nan = self.u_nan or bool(np.isnan(u).any())
            self.u_min = min(self.u_min, float(np.min(u)))
            self.u_max = max(self.u_max, float(np.max(u)))
            if self.last_u is not None:
                self.sum_abs_du += abs(float(u[0]) - self.last_u)
            self.sum_abs_du += float(np.sum(np.abs(np.diff(u))))
            self.last_u = float(u[-1])
        if self.b is not None:
            self.final_beta_hat = float(block[-1, self.b])

    def metrics(self, wall_time=float("nan")) -> dict:
        if self.missing:
            hint = ("; name them in a [metrics] table (error = ..., input = ...)"
                    if self.spec is DEFAULT_SPEC else "")
            return {"note": f"metrics need the recorded columns {self.missing}; recorded: "
                            f"{self.columns[1:]}{hint}"}
        if self.rows < 2:
            return {"note": "metrics need at least two recorded points"}
        nan = float("nan")
        no_u = self.u is None or self.u_nan
        out = self.z1.metrics("z1")
        out.update({
            "u_min": nan if no_u else self.u_min,
            "u_max": nan if no_u else self.u_max,
            "mean_abs_du": nan if self.u is None else self.sum_abs_du / (self.rows - 1),
            "final_beta_hat": self.final_beta_hat,
        })
        if self.true_error is not None:
            out.update(self.true_error.metrics("true_error"))
        out["wall_time"] = float(wall_time)
        if self.spec is not DEFAULT_SPEC and self.b is None:
            out.pop("final_beta_hat")
        return out

    def windows(self) -> dict:
        """{metric: note} for the windowed metrics whose window the run does not fill: the
        span they cover instead (s). Empty for a run longer than the windows."""
        if self.missing or self.rows < 2:
            return {}
        start, end = self.first_time, self.last_time
        names = ["z1"] + (["true_error"] if self.true_error is not None else [])
        notes = {}
        for name in names:
            if end - start < self.WINDOW:
                notes[f"max_abs_{name}_last_10s"] = (f"the whole run, {start:g} .. {end:g} s: it is "
                                                     f"shorter than {self.WINDOW:g} s")
            if end <= self.after:
                notes[rms_key(self.after, name)] = (f"no value: the run ends at {end:g} s, "
                                                    f"not after {self.after:g} s")
        return notes
