"""Parameter studies of any scenario: grids and Monte Carlo, run on Dask, nothing lost.

A study file (TOML, paths relative to it):

    description = "Sample time"
    scenario = "../scenarios/case1_ofceso.toml"     # the base scenario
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
    [factor.levels.PID]
    "controller.law" = 0
    [metrics]
    scenario = true          # the metrics of metrics.json (esoservo/metrics.py), without wall time
    signals = { "plant.omega" = ["final", "max_abs", "rms"] }    # also: max, min, mean, rms_after_5s
                             # a signal may be a difference: "reference.x1d - plant.theta_true"
    [diverge]                # max |signal| beyond which a run counts as diverged
    "controller.z1" = 1.0
    [trace]                  # optional: a down-sampled trace per run, in runs/<key>.json
    signals = ["controller.z1"]
    points = 200
    [figures]
    metrics = ["rms_z1_after_5s"]

Random factors are drawn together (`samples` joint draws, each factor from its own
stream seeded by (seed, factor index)) and enter the product as one factor; under "zip"
every factor needs `samples` values. Every mistake is one StudyError line before any
point runs. Each finished point is stored at once as DIR/runs/<key>.json (key: a hash of
the FMUs' GUIDs, the base scenario's text and the point's overrides); a rerun skips them.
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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from esoservo.cosim import ConfigurationError, CosimError, load_scenario
from esoservo.cosim.fmu import settable, value_class
from esoservo.cosim.settings import SIMULATION_KEYS
from esoservo.metrics import ERROR, GAIN, INPUT, METRICS, result_metrics

STATS = ("final", "max", "min", "max_abs", "mean", "rms", "rms_after_5s")
SCENARIO_METRICS = [k for k in METRICS if k != "wall_time"]   # wall time is a column of its own
STATUSES = ("ok", "diverged", "failed", "timeout", "lost")
RERUN = ("timeout", "lost")      # statuses a rerun tries again; the others are results
CONNECT_TIMEOUT = 10.0           # s to wait for a scheduler to answer
_TOP = {"description", "scenario", "combine", "timeout", "set", "random", "factor",
        "metrics", "diverge", "trace", "figures"}
_FACTOR = {"name", "key", "keys", "values", "linspace", "logspace", "uniform", "normal",
           "lognormal", "levels", "unit"}
_RANDOM = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}
_GRID = {"linspace": ("start", "stop", "count"), "logspace": ("start", "stop", "count")}


class StudyError(ConfigurationError):
    """A study file or its input is wrong: one line naming the file, the key and what is accepted."""


@dataclass
class Factor:
    name: str
    keys: list            # override keys set together (grid / random), [] for levels
    values: list          # grid: values; levels: level names; random: draws
    kind: str             # "grid", "levels" or "random"
    levels: dict = field(default_factory=dict)   # level name -> {key: value}
    unit: str = ""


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
    points: list = field(default_factory=list)
    units: dict = field(default_factory=dict)    # column -> unit
    guids: dict = field(default_factory=dict)    # instance -> GUID

    @property
    def metric_names(self):
        names = list(SCENARIO_METRICS) if self.scenario_metrics else []
        return names + [f"{s}({sig})" for sig, stats in self.signal_stats.items() for s in stats]

    def spec(self):
        """What a worker needs besides the scenario and the overrides (plain data)."""
        return {"scenario_metrics": self.scenario_metrics, "signal_stats": self.signal_stats,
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


def _load(path, overrides, native, fmus):
    """The scenario with our FMUs taken from `fmus` (see esoservo.workspace); the native builds
    and the FMUs missing there are built by the first load, in this process, not in the workers."""
    from esoservo import workspace
    return workspace.load(path, overrides, native=native, fmus=fmus)


def load_study(path, overrides=None, native=False, fmus=None) -> Study:
    """Read, expand and check a study; `overrides` ({key: text}, e.g. from --set) go on top of
    its [set] table; native: run our FMUs' native builds; fmus: the folder of our FMUs for a
    shipped scenario (default ./fmus). Raises StudyError (one line) before anything runs."""
    from esoservo import workspace
    path = Path(path)
    fmus = str(workspace.fmu_dir(fmus))   # absolute: the workers may run elsewhere

    def fail(where, what):
        raise StudyError(f"{path}: {where}: {what}")

    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"{path}: study file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise StudyError(f"{path}: not valid TOML: {e}") from None
    for k in doc:
        if k not in _TOP:
            fail("(top level)", f"unknown key '{k}'; accepted: {', '.join(sorted(_TOP))}")
    if not isinstance(doc.get("scenario"), str):
        fail("scenario", "missing: the base scenario file, relative to the study file")
    scenario = (path.parent / doc["scenario"]).resolve()
    if not scenario.is_file():
        fail("scenario", f"file not found: {scenario}")
    combine = doc.get("combine", "product")
    if combine not in ("product", "zip"):
        fail("combine", f"unknown {combine!r}; accepted: product, zip")
    timeout = doc.get("timeout")
    if timeout is not None and not (_number(timeout) and timeout > 0):
        fail("timeout", f"needs a number of seconds > 0, got {timeout!r}")

    fixed = doc.get("set", {})
    if not isinstance(fixed, dict):
        fail("set", "must be a table of \"instance.variable\" = value")
    fixed = dict(fixed)
    fixed.update(overrides or {})

    # the base scenario with the fixed overrides: checks them and gives the model descriptions
    try:
        base = _load(scenario, {k: _text(v) for k, v in fixed.items()}, native, fmus)
    except ConfigurationError as e:
        raise StudyError(f"{path}: scenario: {e}") from None
    system = base.system

    def variable(key, where):
        """(unit, python class, min, max) of an override key; fails for unknown ones."""
        if key.startswith("simulation."):
            k = key.split(".", 1)[1]
            if k not in SIMULATION_KEYS:
                fail(where, f"unknown key {key}; accepted: "
                     + ", ".join("simulation." + s for s in sorted(SIMULATION_KEYS)))
            kind = SIMULATION_KEYS[k]
            unit = "s" if kind is float else ""
            return unit, {float: "float", str: "str", list: "list"}[kind], None, None
        try:
            spec, var = system.variable(key)
        except ConfigurationError as e:
            fail(where, str(e))
        if not settable(var):
            fail(where, f"{key} cannot be set (causality {var.causality}, variability "
                 f"{var.variability}); accepted: parameters, inputs, start values")
        unit = var.unit or (var.declaredType.unit if var.declaredType is not None else "") or ""
        lo = None if var.min is None else float(var.min)
        hi = None if var.max is None else float(var.max)
        return unit, value_class(var.type), lo, hi

    def check_value(key, value, where):
        unit, cls, lo, hi = variable(key, where)
        if cls == "float":
            ok = _number(value) and math.isfinite(value)
            need = "a finite number"
        elif cls == "int":
            ok = isinstance(value, int) and not isinstance(value, bool) or (
                isinstance(value, float) and value.is_integer())
            need = "an integer"
        elif cls == "bool":
            ok = isinstance(value, bool)
            need = "true or false"
        elif cls == "list":
            ok = isinstance(value, list) and all(isinstance(x, str) for x in value)
            need = "a list of strings"
        else:
            ok = isinstance(value, str)
            need = "a string"
        if not ok:
            fail(where, f"{key} needs {need}, got {type(value).__name__} {value!r}")
        if cls == "int" and not -2**31 <= value < 2**31:
            fail(where, f"{key} = {value!r} does not fit a 32-bit integer")
        if lo is not None and value < lo or hi is not None and value > hi:
            fail(where, f"{key} = {value!r} {unit} is outside the variable's range "
                 f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]")
        return int(value) if cls == "int" else value

    for key, value in fixed.items():
        if not isinstance(value, str):   # text from --set was checked by load_scenario above
            fixed[key] = check_value(key, value, f"set.{key}")

    # random settings
    rnd = doc.get("random", {})
    if not isinstance(rnd, dict) or set(rnd) - {"samples", "seed"}:
        fail("random", "must be a table with samples = N and seed = N")
    samples, seed = rnd.get("samples"), rnd.get("seed", 0)

    # factors
    raw = doc.get("factor", [])
    if not isinstance(raw, list) or not raw:
        fail("factor", "needs at least one [[factor]] table")
    factors, owner = [], {k: "[set]" for k in fixed}
    for i, t in enumerate(raw):
        where = f"factor[{i}]"
        if not isinstance(t, dict):
            fail(where, "must be a table")
        for k in t:
            if k not in _FACTOR:
                fail(where, f"unknown key '{k}'; accepted: {', '.join(sorted(_FACTOR))}")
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
            for level, table in levels.items():
                if not isinstance(table, dict) or not table:
                    fail(f"{where}.levels.{level}", "must be a table of \"instance.variable\" = value")
                levels[level] = {key: check_value(key, value, f"{where}.levels.{level}")
                                 for key, value in table.items()}
            keys = sorted({k for table in levels.values() for k in table})
            f = Factor(name, [], list(levels), "levels", dict(levels))
        else:
            keys = t.get("keys", [t["key"]] if "key" in t else None)
            if (not isinstance(keys, list) or not keys
                    or not all(isinstance(k, str) for k in keys) or ("key" in t and "keys" in t)):
                fail(where, "needs key = \"instance.variable\" or keys = [\"...\", ...]")
            if source == "values":
                values = t["values"]
                if not isinstance(values, list) or not values:
                    fail(f"{where}.values", "empty: needs a list of at least one value")
                kind = "grid"
            elif source in _GRID:
                values = _grid(source, t[source], f"{where}.{source}", fail)
                kind = "grid"
            else:
                if samples is None:
                    fail(where, "a random factor needs [random] samples = N (and seed = N)")
                if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
                    fail("random.samples", f"needs an integer >= 1, got {samples!r}")
                if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
                    fail("random.seed", f"needs an integer >= 0, got {seed!r}")
                values = _draw(source, t[source], samples, (seed, i), f"{where}.{source}", fail)
                kind = "random"
            for key in keys:
                values = [check_value(key, v, where) for v in values]
            f = Factor(name, list(keys), list(values), kind)
        for key in keys:
            if key in owner:
                fail(where, f"{key} is set by {owner[key]} too; each key has one source")
            owner[key] = f"factor {name!r}"
        f.unit = t.get("unit") or (variable(f.keys[0], where)[0] if f.keys else "")
        factors.append(f)

    # metrics, divergence, trace, figures
    m = doc.get("metrics", {})
    if not isinstance(m, dict) or set(m) - {"scenario", "signals"}:
        fail("metrics", "must be a table with scenario = true/false and signals = {...}")
    scenario_metrics = m.get("scenario", True)
    if not isinstance(scenario_metrics, bool):
        fail("metrics.scenario", f"needs true or false, got {scenario_metrics!r}")
    signal_stats = m.get("signals", {})
    if not isinstance(signal_stats, dict):
        fail("metrics.signals", "must be a table: \"instance.variable\" = [\"final\", \"max\", \"rms\"]")
    units = {}
    for sig, stats in signal_stats.items():
        if not isinstance(stats, list) or not stats or any(s not in STATS for s in stats):
            fail(f"metrics.signals.{sig}", f"needs a list of {', '.join(STATS)}; got {stats!r}")
        units.update({f"{s}({sig})": _signal_unit(system, sig, f"metrics.signals.{sig}", fail)
                      for s in stats})
    diverge = doc.get("diverge", {ERROR: 1.0} if ERROR in _all_names(system) else {})
    if not isinstance(diverge, dict):
        fail("diverge", "must be a table: \"instance.variable\" = limit")
    for sig, limit in diverge.items():
        _signal_unit(system, sig, f"diverge.{sig}", fail)
        if not (_number(limit) and limit > 0):
            fail(f"diverge.{sig}", f"needs a limit > 0, got {limit!r}")
    trace = doc.get("trace")
    if trace is not None:
        if (not isinstance(trace, dict) or set(trace) - {"signals", "points"}
                or not isinstance(trace.get("signals"), list) or not trace["signals"]):
            fail("trace", "must be a table with signals = [\"instance.variable\", ...] and points = N")
        for sig in trace["signals"]:
            _signal_unit(system, sig, "trace.signals", fail)
        pts = trace.get("points", 200)
        if not isinstance(pts, int) or isinstance(pts, bool) or pts < 2:
            fail("trace.points", f"needs an integer >= 2, got {pts!r}")
        trace = {"signals": list(trace["signals"]), "points": pts}
    study = Study(path, doc.get("description", ""), scenario, fixed, factors, combine, timeout,
                  scenario_metrics, dict(signal_stats), dict(diverge), trace, [])
    if scenario_metrics:
        units.update({k: METRICS[k][0] for k in SCENARIO_METRICS})
    study.units = units
    figs = doc.get("figures", {})
    if not isinstance(figs, dict) or set(figs) - {"metrics"}:
        fail("figures", "must be a table with metrics = [\"...\"]")
    fm = figs.get("metrics", study.metric_names[:1])
    unknown = [x for x in fm if x not in study.metric_names]
    if unknown:
        fail("figures.metrics", f"unknown {unknown}; the study collects {study.metric_names}")
    study.figure_metrics = list(fm)

    # what the runs must record: the scenario's record plus what metrics, limits, traces read
    needed = [part for sig in [*signal_stats, *diverge, *(trace["signals"] if trace else [])]
              for part in signal_parts(sig)]
    if scenario_metrics:
        needed += [ERROR, INPUT] + ([GAIN] if GAIN in _all_names(system) else [])
    record = list(base.settings.get("record", []))
    extra = [s for s in dict.fromkeys(needed) if s not in record]
    if extra:
        if "simulation.record" in owner and owner["simulation.record"] != "[set]":
            fail("metrics", f"{extra} must be recorded, but simulation.record is a factor")
        study.fixed["simulation.record"] = record + extra

    study.points = _expand(study, fail)
    _check_points(study, fail)
    study.guids = {n: s.model_description.guid for n, s in system.instances.items()}
    study.native, study.fmus = native, fmus
    content = scenario_content(_load(scenario, {}, native, fmus))
    for p in study.points:
        p.key = point_key(study.guids, content, p.overrides)
    return study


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


def _grid(kind, table, where, fail):
    start, stop, count = _params(table, _GRID[kind], where, fail)
    if not isinstance(count, int) or count < 1:
        fail(f"{where}.count", f"empty range: needs an integer count >= 1, got {count!r}")
    if kind == "logspace":
        if not (start > 0 and stop > 0):
            fail(where, f"logspace needs start and stop > 0 (values, not exponents), got {start}, {stop}")
        return [float(x) for x in np.geomspace(start, stop, count)]
    return [float(x) for x in np.linspace(start, stop, count)]


def _draw(kind, table, n, seed, where, fail):
    a, b = _params(table, _RANDOM[kind], where, fail)
    rng = np.random.default_rng(list(seed))
    if kind == "uniform":
        if not a < b:
            fail(where, f"empty range: needs low < high, got {a}, {b}")
        x = rng.uniform(a, b, n)
    elif kind == "normal":
        if not b > 0:
            fail(where, f"needs std > 0, got {b}")
        x = rng.normal(a, b, n)
    else:
        if not (a > 0 and b > 0):
            fail(where, f"needs median > 0 and sigma > 0 (of ln x), got {a}, {b}")
        x = rng.lognormal(math.log(a), b, n)
    return [float(v) for v in x]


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
            _load(study.scenario, dict(p.overrides), study.native, study.fmus)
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


def _measure(result, spec):
    metrics = {}
    if spec["scenario_metrics"]:
        m = result_metrics(result)
        metrics.update({k: m[k] for k in SCENARIO_METRICS})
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
            bad = ~np.isfinite(x) | (np.abs(x) > limit)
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
        scenario = _load(scenario_path, overrides, spec.get("native", False), spec.get("fmus"))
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
            out["metrics"], out["trace"] = _measure(result, spec)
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

def write_atomic(path: Path, text: str):
    """Write a whole file or nothing: a temporary name in the same folder, then os.replace."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with open(tmp, "w", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _record_path(out: Path, key: str) -> Path:
    return out / "runs" / f"{key}.json"


def load_record(out: Path, study: Study, point: Point):
    """The stored result of a point, if it is complete for this study's metrics and trace."""
    path = _record_path(out, point.key)
    try:
        rec = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    if rec.get("status") in RERUN or rec.get("overrides") != point.overrides:
        return None
    if rec.get("status") == "ok":
        if any(m not in rec.get("metrics", {}) for m in study.metric_names):
            return None
        if study.trace and not (rec.get("trace") and all(
                s in rec["trace"] for s in study.trace["signals"])):
            return None
    return rec


def store_record(out: Path, study: Study, point: Point, row: dict) -> dict:
    rec = dict(row, key=point.key, overrides=point.overrides, guids=study.guids,
               scenario=str(study.scenario), stored=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    write_atomic(_record_path(out, point.key), json.dumps(rec, indent=1) + "\n")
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
    write_atomic(path, buf.getvalue())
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
    `workers` processes (default: one per core) with one thread each. Returns (client, cluster)."""
    import logging
    from distributed import Client, LocalCluster
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    if scheduler:
        try:
            return Client(scheduler, timeout=timeout), None
        except (OSError, TimeoutError) as e:
            raise StudyError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                             f"{timeout:g} s ({type(e).__name__}); start one with "
                             "`dask scheduler` and give its tcp://HOST:PORT") from None
    import dask
    n = workers or os.cpu_count() or 1
    # the workers' statistical profiler samples every thread's stack every 10 ms, which costs a
    # pure-Python stepping loop a good part of its time; nobody reads those profiles here
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_study(study: Study, out, scheduler=None, workers=None, limit=None, progress=True,
              log=print) -> dict:
    """Run the points of `study` that have no stored result; write runs.csv and figures.

    workers=0: in this process, without Dask. Returns {key: record} of the points covered.
    """
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    points = study.points if limit is None else study.points[:limit]
    records, todo = {}, {}
    for p in points:
        rec = load_record(out, study, p)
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
            for fut in as_completed(futures):
                p = futures[fut]
                try:
                    row = fut.result()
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
    for path in study_figures(study, records, out) + [write_summary(study, records, out)]:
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
    from esoservo.build_native import NativeBuildError
    try:
        study = load_study(args.study, overrides, native=args.native)
    except NativeBuildError as e:   # --native without a compiler, ...
        raise StudyError(f"--native: {str(e).splitlines()[0]}") from None
    if args.scheduler:   # a scheduler that does not answer is an input error: check it now
        connect(args.scheduler)[0].close()
    from esoservo import workspace
    out = args.out or workspace.out_dir("studies", args.study.stem)
    print(f"{study.path}: {len(study.points)} points"
          + (f", running the first {args.limit}" if args.limit else "")
          + f" -> {out}", file=sys.stderr)
    try:
        records = run_study(study, out, scheduler=args.scheduler, workers=args.workers,
                            limit=args.limit)
    except KeyboardInterrupt:
        stored = len(list((out / "runs").glob("*.json")))
        print(f"esoservo: study interrupted; {stored} points are stored in {out / 'runs'}, "
              "the same command runs the rest", file=sys.stderr)
        return 130
    counts = {s: sum(r["status"] == s for r in records.values()) for s in STATUSES}
    print(", ".join(f"{n} {s}" for s, n in counts.items() if n))
    return 0 if counts["ok"] + counts["diverged"] + counts["failed"] == len(records) else exit_failed
