"""Tracking metrics of one run, from recorded columns.

Our scenarios name the controller instance `controller`; its outputs z1 [rad]
(tracking error), u [V] and beta_hat [rad/s2] are what the metrics read by default.
Any other loop names its own in the scenario's [metrics] table (esoservo.cosim.scenario_tables):
error = "pi.e" or a pair ["setpoint.w", "mass.wA"] (error = first - second),
input = "pi.u", after = 5.0 (s, start of the RMS window). The metric names keep "z1"
for the error and "u" for the input; their units are the recorded variables' units.
"""
from __future__ import annotations

import numpy as np

ERROR, INPUT, GAIN = "controller.z1", "controller.u", "controller.beta_hat"

# name: (unit, description) of every metric, in table order
METRICS = {
    "max_abs_z1": ("rad", "max |z1|"),
    "max_abs_z1_last_10s": ("rad", "max |z1| over the last 10 s"),
    "rms_z1_after_5s": ("rad", "RMS of z1 after 5 s"),
    "u_min": ("V", "min u"),
    "u_max": ("V", "max u"),
    "mean_abs_du": ("V", "mean |u_k - u_(k-1)| (chattering)"),
    "final_beta_hat": ("rad/s2", "final beta_hat"),
    "wall_time": ("s", "wall time"),
}


def tracking_metrics(time, z1, u, beta_hat=None, wall_time=float("nan"), after=5.0) -> dict:
    """The metrics of METRICS from arrays sampled on one time grid (seconds); u may be
    None (no input metrics); the RMS window starts after `after` seconds."""
    time, z1 = (np.asarray(a, dtype=float) for a in (time, z1))
    if len(time) < 2:
        raise ValueError("metrics need at least two recorded points")
    last = time >= time[-1] - 10.0
    settled = time > after
    nan = float("nan")
    u = None if u is None else np.asarray(u, dtype=float)
    return {
        "max_abs_z1": float(np.max(np.abs(z1))),
        "max_abs_z1_last_10s": float(np.max(np.abs(z1[last]))),
        rms_key(after): float(np.sqrt(np.mean(z1[settled] ** 2))) if settled.any() else nan,
        "u_min": nan if u is None else float(np.min(u)),
        "u_max": nan if u is None else float(np.max(u)),
        "mean_abs_du": nan if u is None else float(np.mean(np.abs(np.diff(u)))),
        "final_beta_hat": float(beta_hat[-1]) if beta_hat is not None else float("nan"),
        "wall_time": float(wall_time),
    }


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
    m = tracking_metrics(result.time, error, inp, gain,
                         result.metadata.get("wall_time_s", float("nan")), after=after)
    if spec is not DEFAULT_SPEC and gain is None:   # another loop: no beta_hat to report
        m.pop("final_beta_hat")
    return m


def metric_units(spec=None, unit_of=lambda ref: None) -> dict:
    """{metric: unit}; unit_of(ref) gives a recorded variable's unit (None: not declared),
    our defaults otherwise (the error's unit for the error metrics, the input's for u)."""
    spec = spec or DEFAULT_SPEC
    err_unit = unit_of(spec["error"][0]) or (METRICS["max_abs_z1"][0] if spec is DEFAULT_SPEC else "")
    in_unit = (unit_of(spec["input"]) if spec.get("input") else None) or \
        (METRICS["u_min"][0] if spec is DEFAULT_SPEC else "")
    units = {}
    for key, (unit, _) in METRICS.items():
        if key.startswith(("max_abs_z1", "rms_z1")):
            unit = err_unit
        elif key in ("u_min", "u_max", "mean_abs_du"):
            unit = in_unit
        units[rms_key(spec.get("after", 5.0)) if key == "rms_z1_after_5s" else key] = unit
    if spec is not DEFAULT_SPEC and unit_of(GAIN) is None:
        units.pop("final_beta_hat")
    return units


def rms_key(after) -> str:
    """The name of the RMS metric for a window starting at `after` seconds."""
    return f"rms_z1_after_{float(after):g}s"


# how each law of our controller uses beta_hat (interface.py: adaptive in OFCESO, the fixed
# beta in DOFC, 0 in PID): the table writes "-" where a metric does not apply
LAW_CELLS = {"pid": {"final_beta_hat": lambda v: "-"},
             "dofc": {"final_beta_hat": lambda v: f"{v:.3g} (fixed)"}}


def _cell_text(text):
    """A Markdown table cell: a | in it would end the cell."""
    return text.replace("|", "\\|")


def markdown_table(rows: dict[str, dict], laws: dict | None = None) -> str:
    """A Markdown table: one row per run name, one column per metric with its unit.
    laws: {run name: "pid" | "dofc" | "ofceso"}, for the metrics that do not apply to a law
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


class MetricsSink:
    """The metrics of `tracking_metrics`, computed from the blocks of every macro step as
    they stream (a `samples` sink of esoservo.cosim.simulate: every sample even when the
    output interval is coarser or nothing is recorded): memory is one block plus the last
    10 s of z1, whatever the run length. `spec` as for result_metrics (default: our controller's z1 and u).
    `metrics(wall_time)` gives the dict, or {"note": ...} when the run did not record the
    columns or has fewer than two rows."""

    WINDOW = 10.0   # s, as max_abs_z1_last_10s

    def __init__(self, spec=None):
        self.spec = spec = spec or DEFAULT_SPEC
        # what it reads, at every macro step whatever the output interval (simulate's
        # `samples` sinks); the master gives those the system has
        self.samples = list(spec["error"]) + ([spec["input"]] if spec.get("input") else [])
        if spec is DEFAULT_SPEC:
            self.samples.append(GAIN)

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
        self.first_time = None
        self.rows = 0
        self.max_abs_z1 = 0.0
        self.sum_sq_after, self.n_after = 0.0, 0
        self.u_min, self.u_max = float("inf"), float("-inf")
        self.sum_abs_du, self.last_u = 0.0, None
        self.final_beta_hat = float("nan")
        self.recent = []            # [(time, |z1|)] blocks covering the last WINDOW seconds
        self.z_nan = self.u_nan = False   # numpy's max/min say NaN; Python's max/min do not

    def write(self, block):
        if self.missing or len(block) == 0:
            return
        t = block[:, 0]
        if self.first_time is None:
            self.first_time = float(t[0])
        self.last_time = float(t[-1])
        z = block[:, self.z[0]] - block[:, self.z[1]] if len(self.z) == 2 else block[:, self.z[0]]
        z = np.abs(z)
        self.rows += len(block)
        self.max_abs_z1 = max(self.max_abs_z1, float(np.max(z)))
        self.z_nan = self.z_nan or bool(np.isnan(z).any())
        settled = t > self.after
        if settled.any():
            self.sum_sq_after += float(np.sum(z[settled] ** 2))
            self.n_after += int(settled.sum())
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
        self.recent.append((t.copy(), z.copy()))
        last = float(t[-1])
        while len(self.recent) > 1 and self.recent[0][0][-1] < last - self.WINDOW:
            self.recent.pop(0)

    def metrics(self, wall_time=float("nan")) -> dict:
        if self.missing:
            hint = ("; name them in a [metrics] table (error = ..., input = ...)"
                    if self.spec is DEFAULT_SPEC else "")
            return {"note": f"metrics need the recorded columns {self.missing}; recorded: "
                            f"{self.columns[1:]}{hint}"}
        if self.rows < 2:
            return {"note": "metrics need at least two recorded points"}
        t = np.concatenate([b[0] for b in self.recent])
        z = np.concatenate([b[1] for b in self.recent])
        nan = float("nan")
        no_u = self.u is None or self.u_nan
        out = {
            "max_abs_z1": nan if self.z_nan else self.max_abs_z1,
            "max_abs_z1_last_10s": float(np.max(z[t >= t[-1] - self.WINDOW])),
            rms_key(self.after): (float(np.sqrt(self.sum_sq_after / self.n_after))
                                  if self.n_after else nan),
            "u_min": nan if no_u else self.u_min,
            "u_max": nan if no_u else self.u_max,
            "mean_abs_du": nan if self.u is None else self.sum_abs_du / (self.rows - 1),
            "final_beta_hat": self.final_beta_hat,
            "wall_time": float(wall_time),
        }
        if self.spec is not DEFAULT_SPEC and self.b is None:
            out.pop("final_beta_hat")
        return out

    def windows(self) -> dict:
        """{metric: note} for the windowed metrics whose window the run does not fill: the
        span they cover instead (s). Empty for a run longer than the windows."""
        if self.missing or self.rows < 2:
            return {}
        start, end = self.first_time, self.last_time
        notes = {}
        if end - start < self.WINDOW:
            notes["max_abs_z1_last_10s"] = (f"the whole run, {start:g} .. {end:g} s: it is "
                                            f"shorter than {self.WINDOW:g} s")
        if end <= self.after:
            notes[rms_key(self.after)] = f"no value: the run ends at {end:g} s, not after {self.after:g} s"
        return notes
