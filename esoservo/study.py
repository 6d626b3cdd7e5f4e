"""Parameter studies of any scenario: grids and Monte Carlo, run on Dask, nothing lost.

A study file (TOML, paths relative to it):

    description = "Sample time"
    scenario = "../case1_ofceso.toml"     # the base scenario, relative to this file
    combine = "product"      # full factorial (default) or "zip" (all factors of one length)
    timeout = 600            # s of wall time per point (default: none)
    [set]                    # overrides of every point, like `esoservo run --set`
    "simulation.stop_time" = 10.0
    [random]                 # for random factors: one Monte Carlo sample = one draw of each
    samples = 500
    seed = 1
    [[factor]]
    name = "Ts"              # the column name (unit = "..." to name its unit; default: the variable's)
                             # `key = "controller.Ts"`, or several keys set to the same value:
    keys = ["controller.Ts", "simulation.step_size", "simulation.output_interval"]
    values = [1e-4, 2e-4]    # or linspace = {start, stop, count}, logspace = {start, stop, count}
                             # (start/stop are values, not exponents), or one random law:
                             # uniform = {low, high}, normal = {mean, std}, lognormal = {median, sigma}
    [[factor]]
    name = "law"             # a factor of whole override sets, one table per level
    [factor.levels.baseline]
    "controller.law" = 0
    [metrics]
    scenario = true          # the metrics of metrics.json (esoservo/metrics.py), without wall time;
                             # the true-error ones (rms_true_error_after_5s, ...) where the base
                             # scenario has reference.x1d and plant.theta_true
    signals = { "plant.omega" = ["final", "max_abs", "rms"] }    # also: max, min, mean, rms_after_5s
                             # a signal may be a difference: "reference.x1d - plant.theta_true"
    [diverge]                # max |signal| beyond which a run counts as diverged
    "controller.z1" = 1.0
    [trace]                  # optional: a down-sampled trace per run, in runs/<key>.json
    signals = ["controller.z1"]
    points = 200
    [figures]
    metrics = ["rms_z1_after_5s"]
    [spec]                   # optional: upper limits drawn in the figures; summary.md gives the
    rms_z1_after_5s = 1e-5   # fraction of points within them with a 95 % Wilson interval

    design = "sobol"         # optional: the random factors' design: "monte_carlo" (default: joint
                             # draws), "sobol" (Saltelli: N (2D + 2) rows for D random factors,
                             # samples = N a power of 2; Sobol' S1 and ST with 95 % intervals) or
                             # "morris" (samples = N trajectories of D + 1 points, uniform factors,
                             # [random] levels = 4); indices by SALib in sensitivity.json and
                             # summary.md, a bar chart per figure metric (esoservo/study_sensitivity.py)

Random factors are drawn together (`samples` joint draws, each factor from its own
stream seeded by (seed, factor index)) and enter the product as one factor; under "zip"
every factor needs `samples` values. Every mistake of the file is reported at once, one
StudyError line each, before any point runs. Each finished point is stored at once as DIR/runs/<key>.json (key: a hash of
the FMUs' GUIDs, the base scenario's text and the point's overrides); a rerun skips them,
and moves a stored file it cannot use (not JSON, the wrong shape) to DIR/runs-aside/ and runs
its point again. The number of points is known before any is made: more than --max-points
(default 10^6) is refused. One study at a time per DIR (the lock of `esoservo run`).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import socket
import sys
import threading
import time
import tomllib
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from esoservo.cosim import ConfigurationError, CosimError
from esoservo.cosim.errors import closest_names
from esoservo.base import tempdirs
from esoservo.base.files import atomic_write
from esoservo.cosim.values import coerce, settable, value_class
from esoservo.cosim.settings import SIMULATION_KEYS
from esoservo.study_sensitivity import design_matrix as design_matrix_of
from esoservo.study_sensitivity import design_rows as design_rows_of
from esoservo.metrics import ERROR, GAIN, INPUT, METRICS, TRUE_ERROR, TRUE_METRICS, result_metrics

STATS = ("final", "max", "min", "max_abs", "mean", "rms", "rms_after_5s")
SCENARIO_METRICS = [k for k in METRICS if k != "wall_time"]   # wall time is a column of its own
STATUSES = ("ok", "diverged", "failed", "timeout", "lost")
RERUN = ("timeout", "lost")      # statuses a rerun tries again; the others are results
CONNECT_TIMEOUT = 10.0           # s to wait for a scheduler to answer
MAX_POINTS = 10**6               # a study of more points is refused unless --max-points says so
DESIGNS = ("monte_carlo", "sobol", "morris")   # how the random factors are sampled
_TOP = {"description", "scenario", "combine", "design", "timeout", "set", "random", "factor",
        "metrics", "diverge", "trace", "figures", "spec"}
_FACTOR = {"name", "key", "keys", "values", "linspace", "logspace", "uniform", "normal",
           "lognormal", "levels", "unit"}
_RANDOM = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}
_GRID = {"linspace": ("start", "stop", "count"), "logspace": ("start", "stop", "count")}


def scenario_metric_names(true_error: bool) -> list:
    """The scenario metrics a study collects: SCENARIO_METRICS, without TRUE_METRICS when the
    system lacks TRUE_ERROR's variables."""
    return [k for k in SCENARIO_METRICS if true_error or k not in TRUE_METRICS]


class StudyError(ConfigurationError):
    """A study file or its input is wrong: one line per mistake, naming the file, the key and
    what is accepted."""


class _Mistake(Exception):
    """Ends one check of load_study after its mistake was noted."""


@dataclass
class Factor:
    name: str
    keys: list            # override keys set together (grid / random), [] for levels
    values: list          # grid: values; levels: level names; random: draws
    kind: str             # "grid", "levels" or "random"
    levels: dict = field(default_factory=dict)   # level name -> {key: value}
    unit: str = ""
    law: tuple | None = None   # random: ("uniform" | "normal" | "lognormal", [two parameters])


@dataclass
class Point:
    index: int
    values: dict          # factor name -> value (level name for level factors)
    overrides: dict       # "inst.var" / "simulation.key" -> text, as `esoservo run --set`
    key: str = ""


@dataclass
class Study:
    path: Path
    description: str
    scenario: Path
    fixed: dict           # [set] + command-line overrides: key -> value
    factors: list
    combine: str
    timeout: float | None
    scenario_metrics: bool
    signal_stats: dict    # signal -> [stat, ...]
    diverge: dict         # signal -> limit
    trace: dict | None    # {"signals": [...], "points": n}
    figure_metrics: list
    native: bool = False  # our FMUs' Python-free builds (fmus/native/) in place of the Python ones
    fmus: str | None = None   # the folder of our FMUs for a shipped scenario (esoservo.workspace)
    design: str = "monte_carlo"   # how the random factors are sampled (DESIGNS)
    seed: int = 0
    samples: int | None = None    # [random] samples: draws, or Sobol base samples / Morris trajectories
    morris_levels: int = 4
    spec_limits: dict = field(default_factory=dict)   # metric -> upper limit ([spec])
    true_error: bool = False   # the system has TRUE_ERROR's variables: TRUE_METRICS are collected
    nominal: dict = field(default_factory=dict)   # factor name -> the base scenario's value
    points: list = field(default_factory=list)
    units: dict = field(default_factory=dict)    # column -> unit
    guids: dict = field(default_factory=dict)    # instance -> GUID

    @property
    def metric_names(self):
        names = scenario_metric_names(self.true_error) if self.scenario_metrics else []
        return names + [f"{s}({sig})" for sig, stats in self.signal_stats.items() for s in stats]

    def spec(self):
        """What a worker needs besides the scenario and the overrides (plain data)."""
        return {"scenario_metrics": self.scenario_metrics, "true_error": self.true_error,
                "signal_stats": self.signal_stats,
                "diverge": self.diverge, "trace": self.trace, "timeout": self.timeout,
                "native": self.native, "fmus": self.fmus}


# --- reading and checking a study file ------------------------------------------------------

def _text(value):
    """An override's text, read back exactly by load_scenario (repr of a float round-trips)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return ",".join(str(v) for v in value)
    return str(value)


def _number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def load_point_scenario(path, overrides, native, fmus):
    """The scenario with our FMUs taken from `fmus` (see esoservo.workspace); the native builds
    and the FMUs missing there are built by the first load, in this process, not in the workers."""
    from esoservo import workspace
    return workspace.load(path, overrides, native=native, fmus=fmus)


def load_study(path, overrides=None, native=False, fmus=None, max_points=MAX_POINTS) -> Study:
    """Read, expand and check a study; `overrides` ({key: text}, e.g. from --set) go on top of
    its [set] table; native: run our FMUs' native builds; fmus: the folder of our FMUs for a
    shipped scenario (default ./fmus); a study of more than `max_points` points is refused
    before any is made. Raises StudyError (one line per mistake, every mistake of the file at
    once) before anything runs."""
    from esoservo.base import paths
    path = Path(path)
    fmus = str(paths.fmu_dir(fmus))   # absolute: the workers may run elsewhere
    errors = []

    def fail(where, what):
        """Note a mistake and leave the check it was found in (see `checking`)."""
        line = f"{path}: {where}: {what}"
        if line not in errors:
            errors.append(line)
        raise _Mistake

    @contextmanager
    def checking():
        """One independent check: its first mistake is noted, the next checks still run."""
        try:
            yield
        except _Mistake:
            pass

    def stop_if_wrong():
        if errors:
            raise StudyError("\n".join(errors))

    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"{path}: study file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise StudyError(f"{path}: not valid TOML: {e}") from None
    for k in doc:
        with checking():
            if k not in _TOP:
                fail("(top level)", f"unknown key '{k}'; accepted: {', '.join(sorted(_TOP))}"
                     + closest_names(k, _TOP))
    scenario = None
    with checking():
        if not isinstance(doc.get("scenario"), str):
            fail("scenario", "missing: the base scenario file, relative to the study file")
        scenario = (path.parent / doc["scenario"]).resolve()
        if not scenario.is_file():
            fail("scenario", f"file not found: {scenario}")
    combine = doc.get("combine", "product")
    with checking():
        if combine not in ("product", "zip"):
            fail("combine", f"unknown {combine!r}; accepted: product, zip")
    design = doc.get("design", "monte_carlo")
    with checking():
        if design not in DESIGNS:
            fail("design", f"unknown {design!r}; accepted: {', '.join(DESIGNS)}")
        if design != "monte_carlo" and combine != "product":
            fail("design", f"{design} needs combine = \"product\" (its points are its own design)")
    timeout = doc.get("timeout")
    with checking():
        if timeout is not None and not (_number(timeout) and timeout > 0):
            fail("timeout", f"needs a number of seconds > 0, got {timeout!r}")

    fixed = doc.get("set", {})
    with checking():
        if not isinstance(fixed, dict):
            fail("set", "must be a table of \"instance.variable\" = value")
    fixed = dict(fixed) if isinstance(fixed, dict) else {}
    fixed.update(overrides or {})
    if scenario is None or not scenario.is_file():
        stop_if_wrong()   # without the base scenario nothing else can be checked

    # the base scenario with the fixed overrides: checks them and gives the model descriptions
    try:
        base = load_point_scenario(scenario, {k: _text(v) for k, v in fixed.items()}, native, fmus)
    except ConfigurationError as e:
        raise StudyError("\n".join(errors + [f"{path}: scenario: {e}"])) from None
    system = base.system

    def variable(key, where):
        """(unit, python class, the FMU variable or None for a simulation.* key) of an
        override key; fails for unknown ones."""
        if key.startswith("simulation."):
            k = key.split(".", 1)[1]
            if k not in SIMULATION_KEYS:
                fail(where, f"unknown key {key}; accepted: "
                     + ", ".join("simulation." + s for s in sorted(SIMULATION_KEYS))
                     + closest_names(k, SIMULATION_KEYS, "simulation."))
            kind = SIMULATION_KEYS[k]
            unit = "s" if kind is float else ""
            return unit, {float: "float", str: "str", list: "list"}[kind], None
        try:
            spec, var = system.variable(key)   # an unknown name: the closest ones suggested
        except ConfigurationError as e:
            fail(where, str(e))
        if not settable(var):
            fail(where, f"{key} cannot be set (causality {var.causality}, variability "
                 f"{var.variability}); accepted: parameters, inputs, start values")
        unit = var.unit or (var.declaredType.unit if var.declaredType is not None else "") or ""
        return unit, value_class(var.type), var

    def check_value(key, value, where):
        unit, cls, var = variable(key, where)
        if var is not None:
            # the rule of every value given to an FMU variable (its FMI type's range and its
            # declared min/max), plus the study's own: a number must be finite
            if cls == "float" and not (_number(value) and math.isfinite(value)):
                fail(where, f"{key} needs a finite number, got {type(value).__name__} {value!r}")
            try:
                checked = coerce(var, value, key)
            except ConfigurationError as e:
                fail(where, str(e))
            # a whole number given to a Real stays as written: the points' keys stay those
            # of earlier runs of the study
            return value if cls == "float" else checked
        if cls == "float":
            ok = _number(value) and math.isfinite(value)
            need = "a finite number"
        elif cls == "list":
            ok = isinstance(value, list) and all(isinstance(x, str) for x in value)
            need = "a list of strings"
        else:
            ok = isinstance(value, str)
            need = "a string"
        if not ok:
            fail(where, f"{key} needs {need}, got {type(value).__name__} {value!r}")
        return value

    for key, value in list(fixed.items()):
        with checking():
            if not isinstance(value, str):   # text from --set was checked by load_scenario above
                fixed[key] = check_value(key, value, f"set.{key}")

    # random settings
    rnd = doc.get("random", {})
    random_ok = True
    with checking():
        random_ok = False
        if not isinstance(rnd, dict) or set(rnd) - {"samples", "seed", "levels"}:
            fail("random", "must be a table with samples = N, seed = N (and levels = N for morris)")
        random_ok = True
    rnd = rnd if isinstance(rnd, dict) else {}
    samples, seed = rnd.get("samples"), rnd.get("seed", 0)
    morris_levels = rnd.get("levels", 4)

    def check_random():
        """The [random] numbers (checked where a random factor needs them)."""
        if not random_ok:
            raise _Mistake
        if samples is None:
            fail("random", "a random factor needs [random] samples = N (and seed = N)")
        if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
            fail("random.samples", f"needs an integer >= 1, got {samples!r}")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            fail("random.seed", f"needs an integer >= 0, got {seed!r}")
        if design == "sobol" and samples & (samples - 1):
            fail("random.samples", f"sobol needs a power of 2 (Saltelli sampling keeps the "
                 f"Sobol' sequence's balance only then), got {samples}")
        if design == "morris" and not (isinstance(morris_levels, int) and morris_levels >= 2
                                       and morris_levels % 2 == 0):
            fail("random.levels", f"morris needs an even number of grid levels >= 2, "
                 f"got {morris_levels!r}")
        if samples > max_points:
            fail("random.samples", f"{samples:,} samples are over the limit of {max_points:,} "
                 "points; --max-points N raises it")

    # factors: sizes first (nothing is expanded before the study's size is known)
    raw = doc.get("factor", [])
    with checking():
        if not isinstance(raw, list) or not raw:
            fail("factor", "needs at least one [[factor]] table")
    raw = raw if isinstance(raw, list) else []
    factors, owner = [], {k: "[set]" for k in fixed}
    broken = False   # a factor with a mistake: the study's size is unknown
    for i, t in enumerate(raw):
        f = None
        with checking():
            f = _read_factor(i, t, factors, fail, check_value, variable, check_random,
                             samples, seed, max_points, design)
            for key in f.keys + sorted({k for table in f.levels.values() for k in table}):
                if key in owner:
                    fail(f"factor {f.name!r}", f"{key} is set by {owner[key]} too; "
                         "each key has one source")
                owner[key] = f"factor {f.name!r}"
            factors.append(f)
        broken = broken or f is None or f not in factors
    with checking():
        if design != "monte_carlo":
            rand = [f for f in factors if f.kind == "random"]
            if len(rand) < 2 and not broken:
                fail("design", f"{design} needs at least two random factors, got {len(rand)}")
            grids = [f.name for f in factors if f.kind == "grid"]
            if grids:
                fail("design", f"{design} varies the random factors; make {grids} levels "
                     "(each level is analysed on its own) or random factors")

    # metrics, divergence, trace, figures
    m = doc.get("metrics", {})
    scenario_metrics, signal_stats, units = True, {}, {}
    with checking():
        if not isinstance(m, dict) or set(m) - {"scenario", "signals"}:
            fail("metrics", "must be a table with scenario = true/false and signals = {...}")
        scenario_metrics = m.get("scenario", True)
        if not isinstance(scenario_metrics, bool):
            fail("metrics.scenario", f"needs true or false, got {scenario_metrics!r}")
    with checking():
        signal_stats = m.get("signals", {}) if isinstance(m, dict) else {}
        if not isinstance(signal_stats, dict):
            signal_stats = {}
            fail("metrics.signals", "must be a table: \"instance.variable\" = [\"final\", \"max\", \"rms\"]")
    for sig, stats in list(signal_stats.items()):
        with checking():
            if not isinstance(stats, list) or not stats or any(s not in STATS for s in stats):
                del signal_stats[sig]   # not collected: no metric names from it
                fail(f"metrics.signals.{sig}", f"needs a list of {', '.join(STATS)}; got {stats!r}")
            try:
                units.update({f"{s}({sig})": _signal_unit(system, sig, f"metrics.signals.{sig}", fail)
                              for s in stats})
            except _Mistake:
                del signal_stats[sig]
                raise
    diverge = doc.get("diverge", {ERROR: 1.0} if ERROR in _all_names(system) else {})
    with checking():
        if not isinstance(diverge, dict):
            diverge = {}
            fail("diverge", "must be a table: \"instance.variable\" = limit")
    for sig, limit in diverge.items():
        with checking():
            _signal_unit(system, sig, f"diverge.{sig}", fail)
            if not (_number(limit) and limit > 0):
                fail(f"diverge.{sig}", f"needs a limit > 0, got {limit!r}")
    trace = doc.get("trace")
    with checking():
        if trace is not None:
            if (not isinstance(trace, dict) or set(trace) - {"signals", "points"}
                    or not isinstance(trace.get("signals"), list) or not trace["signals"]):
                trace = None
                fail("trace", "must be a table with signals = [\"instance.variable\", ...] and points = N")
            for sig in trace["signals"]:
                _signal_unit(system, sig, "trace.signals", fail)
            pts = trace.get("points", 200)
            if not isinstance(pts, int) or isinstance(pts, bool) or pts < 2:
                fail("trace.points", f"needs an integer >= 2, got {pts!r}")
            trace = {"signals": list(trace["signals"]), "points": pts}
    study = Study(path, doc.get("description", ""), scenario, fixed, factors, combine, timeout,
                  scenario_metrics, dict(signal_stats), dict(diverge),
                  trace if isinstance(trace, dict) else None, [], design=design,
                  seed=seed if isinstance(seed, int) else 0, morris_levels=morris_levels,
                  samples=samples if isinstance(samples, int) else None,
                  true_error=all(name in _all_names(system) for name in TRUE_ERROR))
    if scenario_metrics is True:
        units.update({k: METRICS[k][0] for k in scenario_metric_names(study.true_error)})
    study.units = units
    figs = doc.get("figures", {})
    with checking():
        if not isinstance(figs, dict) or set(figs) - {"metrics"}:
            fail("figures", "must be a table with metrics = [\"...\"]")
        fm = figs.get("metrics", study.metric_names[:1])
        unknown = [x for x in fm if x not in study.metric_names]
        if unknown:
            fail("figures.metrics", f"unknown {unknown}; the study collects {study.metric_names}"
                 + closest_names(unknown[0], study.metric_names))
        study.figure_metrics = list(fm)
    limits = doc.get("spec", {})
    with checking():
        if not isinstance(limits, dict):
            limits = {}
            fail("spec", "must be a table of metric = upper limit, e.g. rms_z1_after_5s = 1e-5")
    for name, limit in limits.items():
        with checking():
            if name not in study.metric_names:
                fail(f"spec.{name}", f"unknown metric; the study collects {study.metric_names}"
                     + closest_names(name, study.metric_names))
            if not (_number(limit) and math.isfinite(limit)):
                fail(f"spec.{name}", f"needs a finite number (the metric's upper limit), got {limit!r}")
            study.spec_limits[name] = float(limit)

    # what the runs must record: the scenario's record plus what metrics, limits, traces read
    needed = [part for sig in [*signal_stats, *diverge, *(study.trace["signals"] if study.trace else [])]
              for part in signal_parts(sig)]
    if scenario_metrics:
        needed += [ERROR, INPUT] + ([GAIN] if GAIN in _all_names(system) else []) + (
            list(TRUE_ERROR) if study.true_error else [])
    record = list(base.settings.get("record", []))
    extra = [s for s in dict.fromkeys(needed) if s not in record]
    with checking():
        if extra:
            if "simulation.record" in owner and owner["simulation.record"] != "[set]":
                fail("metrics", f"{extra} must be recorded, but simulation.record is a factor")
            study.fixed["simulation.record"] = record + extra
    if broken:
        stop_if_wrong()
    with checking():   # the size, before anything is expanded
        total = study_size(study)
        if total > max_points:
            fail("(study)", f"{total:,} points ({_size_text(study)}) are over the limit of "
                 f"{max_points:,}; --max-points N raises it")
    stop_if_wrong()
    if design != "monte_carlo":   # the design's columns, checked as any other values
        for f, column in zip([f for f in factors if f.kind == "random"], design_matrix(study).T):
            with checking():
                values = [float(v) for v in column]
                for key in f.keys:
                    values = [check_value(key, v, f"factor {f.name!r}") for v in values]
                f.values = values
        stop_if_wrong()

    study.points = _expand(study, fail)
    with checking():
        _check_points(study, fail)
    stop_if_wrong()
    study.guids = {n: s.model_description.guid for n, s in system.instances.items()}
    study.native, study.fmus = native, fmus
    for f in factors:
        if f.keys:
            study.nominal[f.name] = _nominal(base, f.keys[0])
    content = scenario_content(load_point_scenario(scenario, {}, native, fmus))
    for p in study.points:
        p.key = point_key(study.guids, content, p.overrides)
    return study


def _read_factor(i, t, factors, fail, check_value, variable, check_random, samples, seed,
                 max_points, design):
    """One [[factor]] table as a Factor (its size checked before its values are made)."""
    where = f"factor[{i}]"
    if not isinstance(t, dict):
        fail(where, "must be a table")
    for k in t:
        if k not in _FACTOR:
            fail(where, f"unknown key '{k}'; accepted: {', '.join(sorted(_FACTOR))}"
                 + closest_names(k, _FACTOR))
    name = t.get("name")
    if not isinstance(name, str) or not name:
        fail(f"{where}.name", "missing: the factor's column name")
    where = f"factor {name!r}"
    if any(f.name == name for f in factors):
        fail(where, "a factor of this name exists already")
    sources = [k for k in ("values", "levels", *_GRID, *_RANDOM) if k in t]
    if len(sources) != 1:
        fail(where, "needs exactly one of values, linspace, logspace, uniform, normal, "
             f"lognormal, levels; got {sources or 'none'}")
    source = sources[0]
    if source == "levels":
        levels = t["levels"]
        if "key" in t or "keys" in t:
            fail(where, "a factor of levels names its keys in each level, not in key/keys")
        if not isinstance(levels, dict) or not levels:
            fail(f"{where}.levels", "needs at least one [factor.levels.NAME] table")
        if len(levels) > max_points:
            fail(f"{where}.levels", f"{len(levels):,} levels are over the limit of "
                 f"{max_points:,} points; --max-points N raises it")
        checked = {}
        for level, table in levels.items():
            if not isinstance(table, dict) or not table:
                fail(f"{where}.levels.{level}", "must be a table of \"instance.variable\" = value")
            checked[level] = {key: check_value(key, value, f"{where}.levels.{level}")
                              for key, value in table.items()}
        return Factor(name, [], list(checked), "levels", checked)
    keys = t.get("keys", [t["key"]] if "key" in t else None)
    if (not isinstance(keys, list) or not keys
            or not all(isinstance(k, str) for k in keys) or ("key" in t and "keys" in t)):
        fail(where, "needs key = \"instance.variable\" or keys = [\"...\", ...]")
    law = None
    if source == "values":
        values = t["values"]
        if not isinstance(values, list) or not values:
            fail(f"{where}.values", "empty: needs a list of at least one value")
        kind = "grid"
    elif source in _GRID:
        values = _grid(source, t[source], f"{where}.{source}", fail, max_points)
        kind = "grid"
    else:
        check_random()
        law = (source, _law(source, t[source], f"{where}.{source}", fail))
        if design == "morris" and source != "uniform":
            fail(f"{where}.{source}", "morris needs uniform factors (its grid reaches the "
                 "ends of each range)")
        values = (_draw(source, law[1], samples, (seed, i)) if design == "monte_carlo"
                  else [])   # a sensitivity design's columns are made with all its factors
        kind = "random"
    for key in keys:
        values = [check_value(key, v, where) for v in values]
    unit = t.get("unit") or variable(keys[0], where)[0]
    return Factor(name, list(keys), list(values), kind, unit=unit, law=law)


def _nominal(scenario, key):
    """The value of an override key in the (base) scenario itself, as a float, or None."""
    if key.startswith("simulation."):
        value = scenario.settings.get(key.split(".", 1)[1])
    else:
        spec, var = scenario.system.variable(key)
        value = spec.parameters.get(var.name, var.start)
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _all_names(system):
    return {f"{n}.{v.name}" for n, s in system.instances.items()
            for v in s.model_description.modelVariables}


def signal_parts(sig):
    """A signal is a recorded variable "inst.var" or the difference "inst.a - inst.b"."""
    return [x.strip() for x in sig.split(" - ")] if " - " in sig else [sig]


def signal_values(result, sig):
    a, *b = signal_parts(sig)
    x = np.asarray(result[a], dtype=float)
    return x - np.asarray(result[b[0]], dtype=float) if b else x


def _signal_unit(system, sig, where, fail):
    units = []
    parts = signal_parts(sig)
    if len(parts) > 2:
        fail(where, f"{sig!r}: a signal is \"inst.var\" or a difference \"inst.a - inst.b\"")
    for part in parts:
        try:
            _, var = system.variable(part)
        except ConfigurationError as e:
            fail(where, str(e))
        if value_class(var.type) == "str":
            fail(where, f"{part} is a String; only numbers are accepted")
        units.append(var.unit or (var.declaredType.unit if var.declaredType is not None else "") or "")
    if len(set(units)) > 1:
        fail(where, f"{sig!r}: the two signals have different units {units}")
    return units[0]


def _params(table, names, where, fail):
    if not isinstance(table, dict) or set(table) != set(names):
        fail(where, f"needs exactly {{{', '.join(names)}}}, got {table!r}")
    for n in names:
        if not (_number(table[n]) and math.isfinite(table[n])):
            fail(f"{where}.{n}", f"needs a finite number, got {table[n]!r}")
    return [table[n] for n in names]


def _grid(kind, table, where, fail, max_points):
    start, stop, count = _params(table, _GRID[kind], where, fail)
    if not isinstance(count, int) or count < 1:
        fail(f"{where}.count", f"empty range: needs an integer count >= 1, got {count!r}")
    if count > max_points:
        fail(f"{where}.count", f"{count:,} values are over the limit of {max_points:,} points; "
             "--max-points N raises it")
    if kind == "logspace":
        if not (start > 0 and stop > 0):
            fail(where, f"logspace needs start and stop > 0 (values, not exponents), got {start}, {stop}")
        return [float(x) for x in np.geomspace(start, stop, count)]
    return [float(x) for x in np.linspace(start, stop, count)]


def _law(kind, table, where, fail):
    """The two parameters of a random law, checked."""
    a, b = _params(table, _RANDOM[kind], where, fail)
    if kind == "uniform" and not a < b:
        fail(where, f"empty range: needs low < high, got {a}, {b}")
    if kind == "normal" and not b > 0:
        fail(where, f"needs std > 0, got {b}")
    if kind == "lognormal" and not (a > 0 and b > 0):
        fail(where, f"needs median > 0 and sigma > 0 (of ln x), got {a}, {b}")
    return [a, b]


def _draw(kind, params, n, seed):
    a, b = params
    rng = np.random.default_rng(list(seed))
    if kind == "uniform":
        x = rng.uniform(a, b, n)
    elif kind == "normal":
        x = rng.normal(a, b, n)
    else:
        x = rng.lognormal(math.log(a), b, n)
    return [float(v) for v in x]


def design_rows(study) -> int:
    """The number of rows (joint draws) of the random factors' design (1 without any)."""
    d = sum(f.kind == "random" for f in study.factors)
    return design_rows_of(study.design, d, study.samples) if d else 1


def design_matrix(study):
    """The random factors' values of a sensitivity design, one row per joint draw."""
    return design_matrix_of(study.design, [f for f in study.factors if f.kind == "random"],
                            study.samples, study.seed, study.morris_levels)


def study_size(study) -> int:
    """The number of points, from the factors' sizes (nothing expanded)."""
    sizes = [len(f.values) for f in study.factors if f.kind != "random"]
    if any(f.kind == "random" for f in study.factors):
        sizes.append(design_rows(study))
    return max(sizes) if study.combine == "zip" else math.prod(sizes)


def _size_text(study):
    parts = [f"{f.name}: {len(f.values):,}" for f in study.factors if f.kind != "random"]
    rand = [f.name for f in study.factors if f.kind == "random"]
    if rand:
        parts.append(f"{', '.join(rand)}: {design_rows(study):,} {study.design} rows")
    return (" with " if study.combine == "zip" else " x ").join(parts)


def _expand(study, fail):
    """The points, in order: full factorial (last factor fastest) or zipped."""
    rand = [f for f in study.factors if f.kind == "random"]
    if study.combine == "zip":
        lengths = {f.name: len(f.values) for f in study.factors}
        if len(set(lengths.values())) > 1:
            fail("combine", f"zip needs factors of one length; got {lengths}")
        combos = [dict(zip((f.name for f in study.factors), vals))
                  for vals in zip(*(f.values for f in study.factors))]
    else:
        # the random factors form one axis (joint draws), at the place of the first of them
        axes, seen = [], False
        for f in study.factors:
            if f.kind == "random":
                if not seen:
                    n = len(f.values)
                    axes.append([{g.name: g.values[j] for g in rand} for j in range(n)])
                    seen = True
            else:
                axes.append([{f.name: v} for v in f.values])
        combos = [dict(kv for part in parts for kv in part.items())
                  for parts in itertools.product(*axes)]
    points = []
    for i, values in enumerate(combos):
        over = {k: _text(v) for k, v in study.fixed.items()}
        for f in study.factors:
            v = values[f.name]
            if f.kind == "levels":
                over.update({k: _text(x) for k, x in f.levels[v].items()})
            else:
                over.update({k: _text(v) for k in f.keys})
        points.append(Point(i, {f.name: values[f.name] for f in study.factors}, over))
    return points


def _check_points(study, fail):
    """Each distinct set of simulation overrides loads (step multiples, record names ...)."""
    seen = set()
    for p in study.points:
        sim = tuple(sorted((k, v) for k, v in p.overrides.items() if k.startswith("simulation.")))
        if sim in seen:
            continue
        seen.add(sim)
        try:
            load_point_scenario(study.scenario, dict(p.overrides), study.native, study.fmus)
        except ConfigurationError as e:
            fail(f"point {p.index} ({_describe(p)})", str(e))


def _describe(p):
    return ", ".join(f"{k}={v!r}" for k, v in p.values.items())


def scenario_content(scenario) -> str:
    """The base scenario as loaded (so a file it extends counts, comments do not): instances
    with their parameters, connections and run settings, as canonical JSON."""
    system = scenario.system
    return json.dumps({
        "instances": [[n, spec.step_multiple, sorted(spec.parameters.items())]
                      for n, spec in system.instances.items()],
        "connections": [[c.src, c.dst, c.factor, c.offset] for c in system.connections],
        "settings": sorted(scenario.settings.items())}, sort_keys=True, default=str)


def point_key(guids: dict, scenario: str, overrides: dict) -> str:
    """The identity of one run: the FMUs (by GUID), the base scenario's content and the
    point's overrides."""
    doc = json.dumps({"guids": sorted(guids.items()),
                      "scenario": hashlib.sha256(scenario.encode()).hexdigest(),
                      "overrides": sorted(overrides.items())}, sort_keys=True)
    return hashlib.sha256(doc.encode()).hexdigest()[:20]


# --- one point (runs in a worker: plain data in, plain data out) ---------------------------------

def _stat(kind, x, t):
    if kind == "rms_after_5s":   # as the scenario metric rms_z1_after_5s (esoservo/metrics.py)
        x = x[t > 5.0]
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
    metrics = {}
    if spec["scenario_metrics"]:
        m = result_metrics(result)
        metrics.update({k: m[k] for k in scenario_metric_names(spec["true_error"])})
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
    return metrics, trace


def _beyond(result, limits):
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


def _reason(err):
    """One line: the master's message and the FMU's last log message (its why)."""
    text = str(err).split("\n")[0]
    if getattr(err, "log", None):
        text += " -- " + err.log[-1].strip().split("\n")[0]
    return text


def worker_name():
    return f"{socket.gethostname()}:{os.getpid()}"


def run_point(scenario_path: str, overrides: dict, spec: dict) -> dict:
    """Run one point; never raises (a failure is a status and a one-line reason).

    Returns {"status", "reason", "metrics", "trace", "wall_time_s", "worker"} and, for a
    completed run, "loop_time_s" (the master's stepping loop; the rest is per-run overhead).
    """
    from esoservo.cosim import TimeLimitExceeded, run_scenario
    t0 = time.perf_counter()
    out = {"status": "ok", "reason": "", "metrics": {}, "trace": None, "worker": worker_name()}
    result = None
    try:
        limit = spec.get("timeout")
        scenario = load_point_scenario(scenario_path, overrides, spec.get("native", False), spec.get("fmus"))
        result = run_scenario(scenario, progress=False,
                              time_limit=None if limit is None
                              else max(limit - (time.perf_counter() - t0), 1e-3))
    except TimeLimitExceeded as e:
        result = e.result
        reached = f" (stopped at t = {e.time:.6g} s)" if isinstance(e.time, float) else ""
        out.update(status="timeout", reason=f"no result within {spec['timeout']:g} s of wall time"
                   + reached)
    except CosimError as e:
        result = e.result
        out.update(status="failed", reason=_reason(e))
    except Exception as e:   # a point must never take the study down
        out.update(status="failed", reason=f"{type(e).__name__}: {e}".split("\n")[0])
    if result is not None and out["status"] in ("ok", "failed"):
        over = _beyond(result, spec["diverge"])
        if over is not None:
            out.update(status="diverged", reason=over if out["status"] == "ok"
                       else f"{over}; then {out['reason']}")
    if out["status"] == "ok":
        try:
            out["metrics"], out["trace"] = measure_point(result, spec)
        except (KeyError, ValueError) as e:
            out.update(status="failed", reason=f"metrics: {e}".split("\n")[0])
        else:
            bad = [k for k, v in out["metrics"].items() if not math.isfinite(v)
                   and "after_5s" not in k]   # NaN there: a run of 5 s or less
            if bad:
                out.update(status="diverged", reason=f"non-finite {bad[0]}")
    out["wall_time_s"] = time.perf_counter() - t0
    meta = result.metadata if result is not None else {}
    if meta.get("us_per_step") and meta.get("completed_steps"):   # the stepping loop alone
        out["loop_time_s"] = meta["us_per_step"] * meta["completed_steps"] * 1e-6
    return out


# --- storage ------------------------------------------------------------------------------

def _record_path(out: Path, key: str) -> Path:
    return out / "runs" / f"{key}.json"


def _record_problem(rec):
    """Why a parsed record cannot be used (its shape), or ''."""
    if not isinstance(rec, dict):
        return f"a JSON {type(rec).__name__}, not an object"
    if rec.get("status") not in STATUSES:
        return f"status {rec.get('status')!r} is none of {', '.join(STATUSES)}"
    if not isinstance(rec.get("overrides"), dict):
        return "no overrides object"
    if not isinstance(rec.get("metrics", {}), dict):
        return "metrics is not an object"
    if rec.get("metrics") and not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                      for v in rec["metrics"].values()):
        return "a metric that is not a number"
    if rec.get("trace") is not None and not isinstance(rec["trace"], dict):
        return "trace is not an object"
    return ""


def _move_aside(out: Path, path: Path, why: str, log):
    """A stored point that cannot be used goes to DIR/runs-aside/ (kept for a look), once."""
    aside = out / "runs-aside"
    aside.mkdir(exist_ok=True)
    target = aside / path.name
    os.replace(path, target)
    log(f"esoservo: {path}: {why}; moved to {target}, the point runs again")


def load_record(out: Path, study: Study, point: Point, log=None):
    """The stored result of a point, if it is complete for this study's metrics and trace.
    A file that cannot be read or has the wrong shape is moved aside, and the point runs again."""
    log = log or (lambda text: print(text, file=sys.stderr))
    path = _record_path(out, point.key)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return None
    try:
        rec = json.loads(text.decode("utf-8"))
    except UnicodeDecodeError as e:
        _move_aside(out, path, f"not UTF-8 text ({e.reason} at byte {e.start})", log)
        return None
    except json.JSONDecodeError as e:
        _move_aside(out, path, f"not valid JSON ({e.msg} at line {e.lineno})", log)
        return None
    why = _record_problem(rec)
    if why:
        _move_aside(out, path, f"not a stored point ({why})", log)
        return None
    if rec["status"] in RERUN or rec["overrides"] != point.overrides:
        return None
    if rec["status"] == "ok":
        if any(m not in rec.get("metrics", {}) for m in study.metric_names):
            return None
        if study.trace and not (rec.get("trace") and all(
                s in rec["trace"] for s in study.trace["signals"])):
            return None
    return rec


def store_record(out: Path, study: Study, point: Point, row: dict) -> dict:
    rec = dict(row, key=point.key, overrides=point.overrides, guids=study.guids,
               scenario=str(study.scenario), stored=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    # not durable: an fsync per point costs the client 10-30 ms per point (branch study,
    # 31caadc); a point lost to a power cut only runs again
    atomic_write(_record_path(out, point.key), (json.dumps(rec, indent=1) + "\n").encode(),
                 durable=False)
    return rec


def csv_columns(study: Study):
    factor_cols = [f"{f.name} [{f.unit}]" if f.unit else f.name for f in study.factors]
    metric_cols = [f"{m} [{study.units[m]}]" if study.units.get(m) else m
                   for m in study.metric_names]
    return ["point", "key"] + factor_cols + ["status", "reason"] + metric_cols + [
        "wall_time [s]", "worker"]


def write_table(out: Path, study: Study, records: dict) -> Path:
    """DIR/runs.csv: one row per point that has a record, in point order (atomic)."""
    import csv
    import io
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(csv_columns(study))
    for p in study.points:
        rec = records.get(p.key)
        if rec is None:
            continue
        metrics = rec.get("metrics") or {}
        w.writerow([p.index, p.key] + [_cell(p.values[f.name]) for f in study.factors]
                   + [rec["status"], rec.get("reason", "")]
                   + [_cell(metrics.get(m, "")) for m in study.metric_names]
                   + [f"{rec.get('wall_time_s', float('nan')):.3f}", rec.get("worker", "")])
    path = out / "runs.csv"
    atomic_write(path, buf.getvalue().encode())
    return path


def _cell(x):
    return repr(x) if isinstance(x, float) else str(x)


# --- running a study ------------------------------------------------------------------------

class Progress:
    """One status line on stderr: points done, failed, time left."""

    def __init__(self, total, skipped, stream=sys.stderr):
        self.total, self.skipped, self.stream = total, skipped, stream
        self.done = self.failed = 0
        self.start = time.perf_counter()
        self.tty = stream.isatty()
        self.last = 0.0

    def update(self, status, final=False):
        if status is not None:
            self.done += 1
            self.failed += status != "ok"
        now = time.perf_counter()
        if not final and now - self.last < (0.2 if self.tty else 10.0):
            return
        self.last = now
        todo = self.total - self.skipped
        frac = self.done / todo if todo else 1.0
        left = (now - self.start) * (todo - self.done) / self.done if self.done else float("nan")
        bar = "#" * int(frac * 30) + "-" * (30 - int(frac * 30))
        text = (f"study [{bar}] {self.done}/{todo} done, {self.failed} not ok"
                + (f", {self.skipped} stored before" if self.skipped else "")
                + (f", {_duration(left)} left" if not final else
                   f", {_duration(now - self.start)}"))
        self.stream.write(("\r" + text + " ") if self.tty else text + "\n")
        if final and self.tty:
            self.stream.write("\n")
        self.stream.flush()


def _duration(s):
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def connect(scheduler=None, workers=None, timeout=None):
    """A dask.distributed Client: to `scheduler` (an address) or to a new LocalCluster of
    `workers` processes (default: one per core) with one thread each. Returns (client, cluster).
    A scheduler that does not answer within `timeout` s (default CONNECT_TIMEOUT), or an
    address Dask does not accept, is a StudyError naming the address and what answered."""
    import logging
    from distributed import Client, LocalCluster
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    if scheduler:
        return _client_within(scheduler, timeout), None
    import dask
    n = workers or os.cpu_count() or 1
    # the workers' statistical profiler samples every thread's stack every 10 ms, which costs a
    # pure-Python stepping loop a good part of its time; nobody reads those profiles here
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def _client_within(address, timeout):
    """Client(address) or a StudyError within about `timeout` s: Dask's own timeout does not
    cover a server that accepts the connection and never speaks its protocol (an HTTP server
    waits for a request forever), so the attempt runs in a thread we stop waiting for."""
    from distributed import Client
    from distributed.comm import parse_address
    where = f"--scheduler {address}"
    try:
        scheme, _ = parse_address(address)
        from distributed.comm.registry import get_backend
        get_backend(scheme)
    except (ValueError, TypeError) as e:
        raise StudyError(f"{where}: not an address Dask accepts ({str(e).splitlines()[0]}); "
                         "give tcp://HOST:PORT (or tls://, ws://, wss://)") from None
    done = {}

    def attempt():
        try:
            done["client"] = Client(address, timeout=timeout)
        except BaseException as e:   # reported by the caller's thread
            done["error"] = e

    thread = threading.Thread(target=attempt, name="esoservo-connect", daemon=True)
    thread.start()
    thread.join(timeout + 1.0)
    if "client" in done:
        return done["client"]
    error = done.get("error")
    if error is not None and not isinstance(error, (OSError, TimeoutError)):
        raise StudyError(f"{where}: not an address Dask accepts ({type(error).__name__}: "
                         f"{str(error).splitlines()[0] if str(error) else ''}); give tcp://HOST:PORT") from None
    raise StudyError(f"{where}: no Dask scheduler answered within {timeout:g} s "
                     f"({_what_answers(address)}); start one with `dask scheduler` and give "
                     "its tcp://HOST:PORT") from None


def _what_answers(address, wait=2.0):
    """A few words on what listens at a scheduler's address (after Dask failed to talk to it)."""
    from distributed.comm import parse_address, parse_host_port
    try:
        _, location = parse_address(address)
        host, port = parse_host_port(location)
    except (ValueError, TypeError):
        return "no host:port in the address"
    try:
        sock = socket.create_connection((host, port), timeout=wait)
    except socket.timeout:
        return f"nothing accepted a connection to {host}:{port}"
    except OSError as e:
        return f"{host}:{port}: {e.strerror or type(e).__name__}"
    with sock:
        try:   # a Dask scheduler speaks first (its handshake); an HTTP server waits for a request
            first = sock.recv(64)
            return (f"{host}:{port} accepted and sent {len(first)} bytes, but no Dask handshake"
                    if first else f"{host}:{port} accepted and closed the connection")
        except socket.timeout:
            pass
        try:
            sock.sendall(b"HEAD / HTTP/1.0\r\n\r\n")
            reply = sock.recv(200).split(b"\r\n")[0].decode("latin-1")
        except OSError:
            reply = ""
    if reply.startswith("HTTP/"):
        return f"an HTTP server answered at {host}:{port} ({reply.strip()}), not a Dask scheduler"
    return f"{host}:{port} accepted the connection but said nothing"


def run_study(study: Study, out, scheduler=None, workers=None, limit=None, progress=True,
              log=print, formats=("png",)) -> dict:
    """Run the points of `study` that have no stored result; write runs.csv and figures.

    workers=0: in this process, without Dask. Returns {key: record} of the points covered.
    """
    from esoservo.cosim.outdir import OutputFolder
    out = Path(out)
    # one study at a time on a folder (a second one would run every point again): the lock
    # of `esoservo run`, held until the figures are written
    with OutputFolder(out, "--out") as folder:
        folder.begin()
        return _run_locked(study, out, scheduler, workers, limit, progress, log, formats)


def _run_locked(study, out, scheduler, workers, limit, progress, log, formats):
    (out / "runs").mkdir(parents=True, exist_ok=True)
    tempdirs.remove_leftovers(out / "runs")   # what stores killed in the middle left there
    points = study.points if limit is None else study.points[:limit]
    records, todo = {}, {}
    for p in points:
        rec = load_record(out, study, p, log=lambda text: print(text, file=sys.stderr))
        if rec is not None:
            records[p.key] = rec
        elif p.key not in todo:
            todo[p.key] = p
    bar = Progress(len(set(p.key for p in points)), len(records)) if progress else None
    spec, scenario = study.spec(), str(study.scenario)

    def finished(point, row):
        records[point.key] = store_record(out, study, point, row)
        if bar:
            bar.update(row["status"])

    client = cluster = None
    try:
        if todo and workers == 0:
            for p in todo.values():
                finished(p, run_point(scenario, p.overrides, spec))
        elif todo:
            from distributed import as_completed
            client, cluster = connect(scheduler, workers)
            futures = {}
            for p in todo.values():
                fut = client.submit(run_point, scenario, p.overrides, spec,
                                    key=f"esoservo-point-{p.key}", pure=False)
                futures[fut] = p
            # with_results: the results come in batches with the completions, not one
            # round trip to a worker per fut.result()
            for fut, result in as_completed(futures, with_results=True, raise_errors=False):
                p = futures[fut]
                try:
                    if fut.status != "finished":
                        fut.result()   # raises the task's error
                    row = result
                except Exception as e:   # the worker died or the task could not run
                    row = {"status": "lost", "reason": f"{type(e).__name__}: {e}".split("\n")[0],
                           "metrics": {}, "trace": None, "wall_time_s": float("nan"), "worker": ""}
                finished(p, row)
    finally:
        if bar:
            bar.update(None, final=True)
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        table = write_table(out, study, records)
        log(f"wrote {table} ({len(records)} of {len(study.points)} points)")
    from esoservo.study_report import study_figures, write_summary
    for path in study_figures(study, records, out, formats) + [write_summary(study, records, out)]:
        log(f"wrote {path}")
    return records


def main(args, overrides, exit_failed) -> int:
    """`esoservo study` (wired in esoservo/cli.py, which parses --set into `overrides` and
    gives its exit code for points left without a result): returns the exit code."""
    if args.workers is not None and args.workers < 0:
        raise StudyError(f"--workers {args.workers}: needs 0 (in this process) or more")
    if args.limit is not None and args.limit < 1:
        raise StudyError(f"--limit {args.limit}: needs 1 or more points")
    if args.scheduler and args.workers is not None:
        raise StudyError("--scheduler and --workers exclude each other: the cluster has its workers")
    max_points = getattr(args, "max_points", None) or MAX_POINTS
    if max_points < 1:
        raise StudyError(f"--max-points {max_points}: needs 1 or more")
    from esoservo.build_native import NativeBuildError
    try:
        study = load_study(args.study, overrides, native=args.native, max_points=max_points)
    except NativeBuildError as e:   # --native without a compiler, ...
        raise StudyError(f"--native: {str(e).splitlines()[0]}") from None
    if args.scheduler:   # a scheduler that does not answer is an input error: check it now
        connect(args.scheduler)[0].close()
    from esoservo.base import paths
    out = args.out or paths.out_dir("studies", args.study.stem)
    print(f"{study.path}: {len(study.points)} points"
          + (f", running the first {args.limit}" if args.limit else "")
          + f" -> {out}", file=sys.stderr)
    try:
        records = run_study(study, out, scheduler=args.scheduler, workers=args.workers,
                            limit=args.limit, formats=tuple(getattr(args, "format", None) or ("png",)))
    except KeyboardInterrupt:
        stored = len(list((out / "runs").glob("*.json")))
        print(f"esoservo: study interrupted; {stored} points are stored in {out / 'runs'}, "
              "the same command runs the rest", file=sys.stderr)
        return 130
    counts = {s: sum(r["status"] == s for r in records.values()) for s in STATUSES}
    print(", ".join(f"{n} {s}" for s, n in counts.items() if n))
    return 0 if counts["ok"] + counts["diverged"] + counts["failed"] == len(records) else exit_failed
