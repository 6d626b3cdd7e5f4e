"""Tracking metrics of one run, from recorded columns.

Our scenarios name the controller instance `controller`; its outputs z1 [rad]
(tracking error), u [V] and beta_hat [rad/s2] are what the metrics read.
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


def tracking_metrics(time, z1, u, beta_hat=None, wall_time=float("nan")) -> dict:
    """The metrics of METRICS from arrays sampled on one time grid (seconds)."""
    time, z1, u = (np.asarray(a, dtype=float) for a in (time, z1, u))
    if len(time) < 2:
        raise ValueError("metrics need at least two recorded points")
    last = time >= time[-1] - 10.0
    settled = time > 5.0
    return {
        "max_abs_z1": float(np.max(np.abs(z1))),
        "max_abs_z1_last_10s": float(np.max(np.abs(z1[last]))),
        "rms_z1_after_5s": float(np.sqrt(np.mean(z1[settled] ** 2))) if settled.any() else float("nan"),
        "u_min": float(np.min(u)),
        "u_max": float(np.max(u)),
        "mean_abs_du": float(np.mean(np.abs(np.diff(u)))),
        "final_beta_hat": float(beta_hat[-1]) if beta_hat is not None else float("nan"),
        "wall_time": float(wall_time),
    }


def result_metrics(result) -> dict:
    """Metrics of a co-simulation result that recorded controller.z1 and controller.u."""
    missing = [name for name in (ERROR, INPUT) if name not in result.names]
    if missing:
        raise KeyError(f"metrics need the recorded columns {missing}; recorded: {list(result.names)}")
    gain = result[GAIN] if GAIN in result.names else None
    return tracking_metrics(result.time, result[ERROR], result[INPUT], gain,
                            result.metadata.get("wall_time_s", float("nan")))


def markdown_table(rows: dict[str, dict]) -> str:
    """A Markdown table: one row per run name, one column per metric with its unit."""
    head = "| run | " + " | ".join(f"{d} [{u}]" for u, d in METRICS.values()) + " |"
    rule = "|---" * (len(METRICS) + 1) + "|"
    lines = [head, rule]
    for name, m in rows.items():
        cells = [f"{m[k]:.3g}" if k != "wall_time" else f"{m[k]:.1f}" for k in METRICS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
