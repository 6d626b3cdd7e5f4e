"""Tracking metrics of one run, from recorded columns.

Our scenarios name the controller instance `controller`; its outputs z1 [rad]
(tracking error), u [V] and beta_hat [rad/s2] are what the metrics read by default.
Any other loop names its own in the scenario's [metrics] table (cosim.scenario_tables):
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
    gain = result[GAIN] if spec is DEFAULT_SPEC and GAIN in result.names else None
    m = tracking_metrics(result.time, error, inp, gain,
                         result.metadata.get("wall_time_s", float("nan")), after=after)
    if spec is not DEFAULT_SPEC:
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
    if spec is not DEFAULT_SPEC:
        units.pop("final_beta_hat")
    return units


def rms_key(after) -> str:
    """The name of the RMS metric for a window starting at `after` seconds."""
    return f"rms_z1_after_{float(after):g}s"


def markdown_table(rows: dict[str, dict]) -> str:
    """A Markdown table: one row per run name, one column per metric with its unit."""
    head = "| run | " + " | ".join(f"{d} [{u}]" for u, d in METRICS.values()) + " |"
    rule = "|---" * (len(METRICS) + 1) + "|"
    lines = [head, rule]
    for name, m in rows.items():
        cells = [f"{m[k]:.3g}" if k != "wall_time" else f"{m[k]:.1f}" for k in METRICS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
