"""One run of a scenario with our FMUs: result.csv streamed, then metrics.json (the scenario's
metrics, units, definition, the windows a short run does not fill, the spec's verdict, the
guards' warnings) and run.json (settings, wall time, files), in the output folder."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from esoservo.base import paths
from esoservo.cosim.observers import Observer
from esoservo.runs.commandline import UsageError

# file names that say what a file is, not which set-up: its folder names the set-up (tune writes
# out/tune/<motor>/scenario.toml and best_attempt.toml; an SSP folder has SystemStructure.ssd)
GENERIC_STEMS = ("scenario", "best_attempt", "SystemStructure")
MIN_PROGRESS_STEPS = 10_000   # a run of fewer macro steps draws no bar (it ends before one helps)


def out_name(scenario_path) -> str:
    """The folder name of a run of `scenario_path` under out/: the file's name without its
    suffix; for a generic name (GENERIC_STEMS), its folder's name (out/tune/X/scenario.toml ->
    X, best_attempt.toml -> X_best_attempt, X/SystemStructure.ssd -> X)."""
    path = Path(scenario_path)
    parent = path.absolute().parent.name
    if path.stem not in GENERIC_STEMS or not parent:
        return path.stem
    return parent if path.stem in ("scenario", "SystemStructure") else f"{parent}_{path.stem}"


def default_out(scenario_path) -> Path:
    """Where `esoservo run` writes without --out: ./out/<out_name>."""
    return paths.out_dir(out_name(scenario_path))


@dataclass
class RunReport:
    """What one run gave: the metrics, the document written as metrics.json (metrics, units,
    definition, windows, spec, completed), the spec's verdict (None: no [spec]) and the wall
    time [s] of this machine (run.json's wall_time_s; not a result)."""
    metrics: dict
    document: dict
    verdict: object
    wall_time: float
    out_dir: Path


class ProgressObserver(Observer):
    """A run's progress bar (esoservo.base.progress: tqdm on a terminal only), moved by the
    master between chunks of macro steps (esoservo.cosim.observers): the master itself knows
    nothing of tqdm."""

    def __init__(self, n_steps: int, desc: str):
        from esoservo.base.progress import progress
        self.bar = progress(total=n_steps, desc=desc, unit="step")
        self.done = 0

    def after_chunk(self, k, t):
        self.bar.update(k - self.done)
        self.done = k
        self.bar.set_postfix_str(f"t = {t:.6g} s", refresh=False)

    def finished(self, k, t):
        self.after_chunk(k, t)
        self.close()

    def close(self):
        self.bar.close()


def run_report(scenario_path, out_dir, overrides=None, progress=None, announce=None,
               signals=None, native=False, fmus=None, result_file="result.csv", sinks=()) -> RunReport:
    """One co-simulation: streams result.csv, then writes metrics.json and run.json (last)
    into out_dir; memory stays flat for any run length (the rows are not kept).
    progress: False draws no bar; otherwise a bar on a terminal for a long run.
    announce(text): told the run's size before it starts. signals: {name: CSV file}
    (--signal), see esoservo.cosim.load_scenario. native: our FMUs' Python-free builds
    (fmus/native/) wherever the scenario names one. fmus: the folder of our FMUs for a shipped
    scenario (default ./fmus; see esoservo.runs.workspace). result_file: result.csv, or
    result.npy (NumPy; esoservo.cosim.result.RESULT_FORMATS). sinks: more receivers of the
    recorded blocks (esoservo.cosim.simulate), e.g. reproduce's progress. A bad [spec] or a spec
    the system cannot be judged by is one line (UsageError / SpecError) before anything runs."""
    from esoservo.cosim import run_scenario
    from esoservo.cosim.outdir import json_bytes
    from esoservo.cosim.scenario import check_output, output_size_of, scenario_document
    from esoservo.cosim.settings import grid_of
    from esoservo.runs import workspace
    from esoservo.runs.guards import GuardSink, step_problems
    from esoservo.runs.metrics import MetricsSink
    from esoservo.runs.spec import Spec, SpecSink, scenario_spec

    out_dir = Path(out_dir)
    if str(scenario_path).lower().endswith(".toml"):   # a bad [spec]: before any FMU is built
        spec_table = scenario_document(scenario_path).get("spec")
        if isinstance(spec_table, dict):
            Spec.from_table(spec_table, f"{scenario_path}: spec")
    scenario = workspace.load(scenario_path, overrides, signals=signals, native=native, fmus=fmus)
    spec = scenario_spec(scenario)           # SpecError: one line, before the run
    if spec is not None:
        _check_spec_columns(scenario, spec)
    problems = step_problems(scenario)       # our controller's Ts against the step
    if problems:
        raise UsageError("\n".join(f"{scenario.path}: {line}" for line in problems))
    check_output(scenario, out_dir)          # refuse a bad --out before anything runs
    if announce is not None:
        rows, cols, csv_bytes, _ = output_size_of(scenario)
        announce(f"{scenario.path}: {rows:,} rows x {cols} columns, about "
                 f"{csv_bytes / 1e6:,.1f} MB of CSV into {out_dir}")
    sink = MetricsSink(scenario.metrics)
    spec_sink = SpecSink(spec) if spec is not None else None
    guard = GuardSink(scenario)
    n_steps = grid_of(scenario.settings).n_steps
    bar = (ProgressObserver(n_steps, f"run {Path(scenario.path).name}")
           if progress is not False and n_steps >= MIN_PROGRESS_STEPS else None)
    report = {}

    def metrics_file(result):
        metrics = sink.metrics()
        warnings = guard.warnings()
        if warnings:
            metrics["warnings"] = warnings
        verdict = spec_sink.verdict() if spec_sink is not None else None
        report.update(metrics=metrics, verdict=verdict, wall_time=result.metadata.get(
            "wall_time_s", float("nan")),
            document=metrics_document(metrics, result, scenario, sink.windows(), verdict))
        return {"metrics.json": json_bytes(report["document"])}

    sinks = [sink, guard] + ([spec_sink] if spec_sink is not None else []) + list(sinks)
    try:
        run_scenario(scenario, out_dir=out_dir, progress=False, keep=False, sinks=sinks,
                     extra_files=metrics_file, observers=[bar] if bar else [], result_file=result_file)
    finally:
        if bar is not None:
            bar.close()
    return RunReport(out_dir=out_dir, **report)


def _check_spec_columns(scenario, spec) -> None:
    """UsageError (one line) when the system lacks a variable the spec's bounds read: the true
    position error's two, and our controller's u for max_chatter / max_voltage."""
    from esoservo.cosim import ConfigurationError
    from esoservo.runs.spec import INPUT, TRUE_ERROR
    needed = {ref: f"the true position error {TRUE_ERROR[0]} - {TRUE_ERROR[1]}"
              for ref in TRUE_ERROR}
    for key in ("max_chatter", "max_voltage"):
        if getattr(spec, key) is not None:
            needed.setdefault(INPUT, f"{key}'s input {INPUT}")
    for ref, what in needed.items():
        try:
            scenario.system.variable(ref)
        except ConfigurationError:
            raise UsageError(f"{scenario.path}: [spec] bounds {what}; this system has no "
                             f"{ref}") from None


def run_one(scenario_path, out_dir, overrides=None, progress=None, announce=None,
            signals=None, native=False, fmus=None, result_file="result.csv", sinks=()) -> dict:
    """run_report's metrics, with the run's wall time (s, this machine's) as "wall_time" for
    progress lines (metrics.json and the metrics tables do not have it: run.json does)."""
    report = run_report(scenario_path, out_dir, overrides, progress, announce, signals,
                        native, fmus, result_file, sinks)
    return {**report.metrics, "wall_time": report.wall_time}


def metrics_document(metrics: dict, result, scenario=None, windows=None, verdict=None) -> dict:
    """The content of metrics.json: the metrics, their units and definition (the [metrics]
    table), the windows the run does not fill, the spec's verdict, whether it completed."""
    from esoservo.cosim import ConfigurationError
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

    units = metric_units(spec, unit_of, true_error="max_abs_true_error" in metrics)
    doc = {"metrics": metrics, "units": {k: u for k, u in units.items() if k in metrics},
           "definition": spec or DEFAULT_SPEC,
           "completed": bool(result.metadata.get("completed", True))}
    if windows:   # a run shorter than a metric's window: what the metric covers instead
        doc["windows"] = windows
    if verdict is not None:
        doc["spec"] = verdict.to_dict()
    return doc


def metrics_json(metrics: dict, result, scenario=None, windows=None, verdict=None) -> bytes:
    """metrics_document as strict JSON."""
    from esoservo.cosim.outdir import json_bytes
    return json_bytes(metrics_document(metrics, result, scenario, windows, verdict))
