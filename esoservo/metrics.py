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


class MetricsSink:
    """The metrics of `tracking_metrics`, computed from the recorded blocks as they stream
    (a sink of cosim.simulate): memory is one block plus the last 10 s of z1, whatever the
    run length. `metrics(wall_time)` gives the dict, or {"note": ...} when the run did not
    record our controller's columns or has fewer than two rows."""

    WINDOW = 10.0   # s, as max_abs_z1_last_10s

    def open(self, columns, kinds):
        self.missing = [name for name in (ERROR, INPUT) if name not in columns]
        if self.missing:
            self.columns = list(columns)
            return
        self.z, self.u = columns.index(ERROR), columns.index(INPUT)
        self.b = columns.index(GAIN) if GAIN in columns else None
        self.rows = 0
        self.max_abs_z1 = 0.0
        self.sum_sq_after_5s, self.n_after_5s = 0.0, 0
        self.u_min, self.u_max = float("inf"), float("-inf")
        self.sum_abs_du, self.last_u = 0.0, None
        self.final_beta_hat = float("nan")
        self.recent = []            # [(time, |z1|)] blocks covering the last WINDOW seconds
        self.z_nan = self.u_nan = False   # numpy's max/min say NaN; Python's max/min do not

    def write(self, block):
        if self.missing or len(block) == 0:
            return
        t, z, u = block[:, 0], np.abs(block[:, self.z]), block[:, self.u]
        self.rows += len(block)
        self.max_abs_z1 = max(self.max_abs_z1, float(np.max(z)))
        self.z_nan = self.z_nan or bool(np.isnan(z).any())
        self.u_nan = self.u_nan or bool(np.isnan(u).any())
        settled = t > 5.0
        if settled.any():
            self.sum_sq_after_5s += float(np.sum(z[settled] ** 2))
            self.n_after_5s += int(settled.sum())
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
            return {"note": f"metrics need the recorded columns {self.missing}; recorded: "
                            f"{self.columns[1:]}"}
        if self.rows < 2:
            return {"note": "metrics need at least two recorded points"}
        t = np.concatenate([b[0] for b in self.recent])
        z = np.concatenate([b[1] for b in self.recent])
        nan = float("nan")
        return {
            "max_abs_z1": nan if self.z_nan else self.max_abs_z1,
            "max_abs_z1_last_10s": float(np.max(z[t >= t[-1] - self.WINDOW])),
            "rms_z1_after_5s": (float(np.sqrt(self.sum_sq_after_5s / self.n_after_5s))
                                if self.n_after_5s else nan),
            "u_min": nan if self.u_nan else self.u_min,
            "u_max": nan if self.u_nan else self.u_max,
            "mean_abs_du": self.sum_abs_du / (self.rows - 1),
            "final_beta_hat": self.final_beta_hat,
            "wall_time": float(wall_time),
        }
