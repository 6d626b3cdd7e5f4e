"""Measuring one finished run: the scenario's metrics (esoservo/runs/metrics.py, with the
scenario's own [metrics] definition, as `esoservo run` computes them), the spec's verdict
(esoservo/runs/spec.py), the study's statistics of a signal (a recorded variable or the
difference of two), a down-sampled trace, and the first divergence limit a (partial) result
exceeds. Plain data in, plain data out (runs in a worker)."""
from __future__ import annotations

import math
import sys

import numpy as np

from esoservo.runs.metrics import metric_units, result_metrics, window_start
from esoservo.runs.spec import Spec

STATS = ("final", "max", "min", "max_abs", "mean", "rms", "rms_after_5s")
# not a metric of a study: wall time is a column of its own (runs.csv), machine-dependent
NOT_COLLECTED = ("wall_time",)


def scenario_metric_units(definition, unit_of, true_error: bool) -> dict:
    """{metric: unit} of the scenario metrics a study collects: those `esoservo run` writes
    for a scenario of this [metrics] `definition` (None: our controller's), without wall time;
    true_error: the system has TRUE_ERROR's variables (their metrics are collected)."""
    units = metric_units(definition, unit_of, true_error=true_error)
    return {k: u for k, u in units.items() if k not in NOT_COLLECTED}


def signal_parts(sig):
    """A signal is a recorded variable "inst.var" or the difference "inst.a - inst.b"."""
    return [x.strip() for x in sig.split(" - ")] if " - " in sig else [sig]


def signal_values(result, sig):
    a, *b = signal_parts(sig)
    x = np.asarray(result[a], dtype=float)
    return x - np.asarray(result[b[0]], dtype=float) if b else x


def _stat(kind, x, t):
    if kind == "rms_after_5s":   # as the scenario metric rms_z1_after_5s (esoservo/runs/metrics.py)
        x = x[window_start(t, 5.0):]   # t >= 5 s: the one window rule
        return float(np.sqrt(np.mean(x * x))) if len(x) else math.nan
    if kind == "final":
        return float(x[-1])
    if kind == "max":
        return float(np.max(x))
    if kind == "min":
        return float(np.min(x))
    if kind == "max_abs":
        return float(np.max(np.abs(x)))
    if kind == "mean":
        return float(np.mean(x))
    return float(np.sqrt(np.mean(x * x)))


def measure_point(result, spec):
    """(metrics, trace, verdict) of a finished run; spec: Study.spec() (plain data). The
    verdict is Verdict.to_dict() of the run's spec, or None without one."""
    metrics = {}
    if spec["scenario_metrics"]:
        m = result_metrics(result, spec["metrics_definition"])
        metrics.update({k: m[k] for k in spec["scenario_metrics"]})
    for sig, stats in spec["signal_stats"].items():
        for s in stats:
            metrics[f"{s}({sig})"] = _stat(s, signal_values(result, sig), result.time)
    trace = None
    if spec["trace"]:
        n = len(result)
        idx = np.unique(np.linspace(0, n - 1, min(spec["trace"]["points"], n)).round().astype(int))
        trace = {"time": result.time[idx].tolist()}
        trace.update({s: signal_values(result, s)[idx].tolist()
                      for s in spec["trace"]["signals"]})
    verdict = None
    if spec["run_spec"] is not None:
        verdict = Spec.from_table(spec["run_spec"]).result_verdict(
            result, input=spec["spec_input"]).to_dict()
    return metrics, trace, verdict


def beyond(result, limits):
    """The first limit that the (partial) result exceeds, as a reason, or None."""
    for sig, limit in limits.items():
        if all(part in result.names for part in signal_parts(sig)) and len(result):
            x = signal_values(result, sig)
            # one pass: NaN and +-inf fail the comparison too (a limit of inf: the largest double)
            bad = ~(np.abs(x) <= min(limit, sys.float_info.max))
            if bad.any():
                i = int(np.argmax(bad))
                return f"|{sig}| = {abs(x[i]):.3g} > {limit:g} at t = {result.time[i]:.6g} s"
    return None
