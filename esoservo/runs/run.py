"""One run of a scenario with our FMUs: result.csv streamed, then metrics.json (the scenario's
metrics, units, definition, the guards' warnings) and run.json, in the output folder."""
from __future__ import annotations

from pathlib import Path

from esoservo.runs.commandline import UsageError


def run_one(scenario_path, out_dir, overrides=None, progress=None, announce=None,
            signals=None, native=False, fmus=None, result_file="result.csv", sinks=()) -> dict:
    """One co-simulation: streams result.csv, then writes metrics.json and run.json (last)
    into out_dir; memory stays flat for any run length (the rows are not kept).
    signals: {name: CSV file} (--signal), see esoservo.cosim.load_scenario.
    native: our FMUs' Python-free builds (fmus/native/) wherever the scenario names one.
    fmus: the folder of our FMUs for a shipped scenario (default ./fmus; see esoservo.runs.workspace).
    result_file: result.csv, or result.npy (NumPy; esoservo.cosim.result.RESULT_FORMATS).
    sinks: more receivers of the recorded blocks (esoservo.cosim.simulate), e.g. a progress."""
    from esoservo.cosim import run_scenario
    from esoservo.runs import workspace
    from esoservo.cosim.scenario import check_output, output_size_of
    from esoservo.runs.metrics import MetricsSink

    out_dir = Path(out_dir)
    scenario = workspace.load(scenario_path, overrides, signals=signals, native=native, fmus=fmus)
    from esoservo.runs.guards import GuardSink, step_problems
    problems = step_problems(scenario)       # our controller's Ts against the step
    if problems:
        raise UsageError("\n".join(f"{scenario.path}: {line}" for line in problems))
    check_output(scenario, out_dir)          # refuse a bad --out before anything runs
    if announce is not None:
        rows, cols, csv_bytes, _ = output_size_of(scenario)
        announce(f"{scenario.path}: {rows:,} rows x {cols} columns, about "
                 f"{csv_bytes / 1e6:,.1f} MB of CSV into {out_dir}")
    sink = MetricsSink(scenario.metrics)
    guard = GuardSink(scenario)
    metrics = {}

    def metrics_file(result):
        metrics.update(sink.metrics(result.metadata.get("wall_time_s", float("nan"))))
        warnings = guard.warnings()
        if warnings:
            metrics["warnings"] = warnings
        return {"metrics.json": metrics_json(metrics, result, scenario, sink.windows())}

    run_scenario(scenario, out_dir=out_dir, progress=progress, keep=False, sinks=[sink, guard, *sinks],
                 extra_files=metrics_file, result_file=result_file)
    return metrics


def metrics_json(metrics: dict, result, scenario=None, windows=None) -> bytes:
    from esoservo.cosim import ConfigurationError
    from esoservo.cosim.outdir import json_bytes
    from esoservo.runs.metrics import DEFAULT_SPEC, metric_units
    spec = getattr(scenario, "metrics", None)

    def unit_of(ref):
        if scenario is None:
            return None
        try:
            _, var = scenario.system.variable(ref)
        except ConfigurationError:   # a name the metrics spec has but this system lacks
            return None
        return var.unit or getattr(getattr(var, "declaredType", None), "unit", None)

    doc = {"metrics": metrics,
           "units": metric_units(spec, unit_of, true_error="max_abs_true_error" in metrics),
           "definition": spec or DEFAULT_SPEC,
           "completed": bool(result.metadata.get("completed", True))}
    if windows:   # a run shorter than a metric's window: what the metric covers instead
        doc["windows"] = windows
    return json_bytes(doc)
