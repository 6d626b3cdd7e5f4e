"""Reading a study file: `load_study` checks every key against the base scenario's variables,
reports every mistake of the file at once (one StudyError line each) before anything runs,
knows the study's size before expanding it, and gives each point its key. The steps are the
methods of `_Loader`, in the order they run."""
from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path

from esoservo.base.tomlfile import TomlFileError, read_toml
from esoservo.cosim import ConfigurationError
from esoservo.cosim.errors import closest_names
from esoservo.cosim.settings import SIMULATION_KEYS
from esoservo.cosim.values import coerce, settable, value_class
from esoservo.runs.metrics import DEFAULT_SPEC, ERROR, GAIN, INPUT, TRUE_ERROR
from esoservo.runs.spec import KEYS as SPEC_KEYS
from esoservo.runs.spec import Spec, SpecError, scenario_spec
from esoservo.study.factors import (GRIDS, RANDOM_LAWS, design_matrix, draws, expand,
                                    grid_values, is_number, override_text, random_law,
                                    size_text, study_size)
from esoservo.study.measure import STATS, scenario_metric_units, signal_parts
from esoservo.study.spec import DESIGNS, MAX_POINTS, Factor, Study, StudyError
from esoservo.study.store import (SPEC_METRIC, point_key, scenario_content, spec_bounds,
                                  spec_metric_names)

_TOP = {"description", "scenario", "combine", "design", "timeout", "set", "random", "factor",
        "metrics", "diverge", "trace", "figures", "spec"}
_FACTOR = {"name", "key", "keys", "values", "linspace", "logspace", "uniform", "normal",
           "lognormal", "levels", "unit"}


class _Mistake(Exception):
    """Ends one check of load_study after its mistake was noted."""


def load_point_scenario(path, overrides, native, fmus):
    """The scenario with our FMUs taken from `fmus` (see esoservo.runs.workspace); the native
    builds and the FMUs missing there are built by the first load, in this process, not in the
    workers."""
    from esoservo.runs import workspace
    return workspace.load(path, overrides, native=native, fmus=fmus)


def load_study(path, overrides=None, native=False, fmus=None, max_points=MAX_POINTS) -> Study:
    """Read, expand and check a study; `overrides` ({key: text}, e.g. from --set) go on top of
    its [set] table; native: run our FMUs' native builds; fmus: the folder of our FMUs for a
    shipped scenario (default ./fmus); a study of more than `max_points` points is refused
    before any is made. Raises StudyError (one line per mistake, every mistake of the file at
    once) before anything runs."""
    from esoservo.base import paths
    if not isinstance(max_points, int) or isinstance(max_points, bool) or max_points < 1:
        raise StudyError(f"--max-points {max_points}: accepted: a whole number of points >= 1 "
                         f"(default {MAX_POINTS:,})")
    load = _Loader(Path(path), str(paths.fmu_dir(fmus)), native, max_points)  # fmus absolute: the workers may run elsewhere
    load.top_level()
    load.fixed_overrides(overrides)
    load.base_scenario()
    load.fixed_values()
    load.random_settings()
    load.factors()
    study = load.outputs()
    load.records(study)
    load.size(study)
    load.points(study)
    return study


class _Loader:
    """The steps of load_study over one study document. A step notes each mistake (`fail`) and
    leaves its check (`checking`); the next checks still run; `stop_if_wrong` raises them all."""

    def __init__(self, path, fmus, native, max_points):
        self.path, self.fmus, self.native, self.max_points = path, fmus, native, max_points
        self.errors = []
        try:
            self.doc = read_toml(path)
        except FileNotFoundError:
            raise StudyError(f"{path}: study file not found") from None
        except TomlFileError as e:
            raise StudyError(f"{path}: {e}") from None

    # --- noting mistakes ---

    def fail(self, where, what):
        """Note a mistake and leave the check it was found in (see `checking`)."""
        line = f"{self.path}: {where}: {what}"
        if line not in self.errors:
            self.errors.append(line)
        raise _Mistake

    @contextmanager
    def checking(self):
        """One independent check: its first mistake is noted, the next checks still run."""
        try:
            yield
        except _Mistake:
            pass

    def stop_if_wrong(self):
        if self.errors:
            raise StudyError("\n".join(self.errors))

    def known_keys(self, where, table, accepted):
        """Fails on the first key of a table that is not accepted, with the closest ones."""
        for k in table if isinstance(table, dict) else ():
            if k not in accepted:
                self.fail(where, f"unknown key '{k}'; accepted: {', '.join(sorted(accepted))}"
                          + closest_names(k, accepted))

    def table(self, key, default, mistake):
        """doc[key] (or `default`) if it is a table, else {} with the mistake noted."""
        value = self.doc.get(key, default)
        if not isinstance(value, dict):
            with self.checking():
                self.fail(key, mistake)
            return {}
        return value

    # --- the steps ---

    def top_level(self):
        """The top-level keys, the base scenario's file, combine, design, timeout."""
        doc, fail = self.doc, self.fail
        for k in doc:
            with self.checking():
                if k not in _TOP:
                    fail("(top level)", f"unknown key '{k}'; accepted: {', '.join(sorted(_TOP))}"
                         + closest_names(k, _TOP))
        self.scenario = None
        with self.checking():
            if not isinstance(doc.get("scenario"), str):
                fail("scenario", "missing: the base scenario file, relative to the study file")
            self.scenario = (self.path.parent / doc["scenario"]).resolve()
            if not self.scenario.is_file():
                fail("scenario", f"file not found: {self.scenario}")
        self.combine = combine = doc.get("combine", "product")
        with self.checking():
            if combine not in ("product", "zip"):
                fail("combine", f"unknown {combine!r}; accepted: product, zip")
        self.design = design = doc.get("design", "monte_carlo")
        with self.checking():
            if design not in DESIGNS:
                fail("design", f"unknown {design!r}; accepted: {', '.join(DESIGNS)}")
            if design != "monte_carlo" and combine != "product":
                fail("design", f"{design} needs combine = \"product\" (its points are its own design)")
        self.timeout = timeout = doc.get("timeout")
        with self.checking():
            if timeout is not None and not (is_number(timeout) and timeout > 0):
                fail("timeout", f"needs a number of seconds > 0, got {timeout!r}")

    def fixed_overrides(self, overrides):
        """[set] with the command line's overrides on top."""
        self.fixed = dict(self.table("set", {}, "must be a table of \"instance.variable\" = value"))
        self.fixed.update(overrides or {})

    def base_scenario(self):
        """The base scenario with the fixed overrides: checks them and gives the model
        descriptions; without it nothing else can be checked."""
        if self.scenario is None or not self.scenario.is_file():
            self.stop_if_wrong()
        try:
            self.base = load_point_scenario(
                self.scenario, {k: override_text(v) for k, v in self.fixed.items()},
                self.native, self.fmus)
        except ConfigurationError as e:
            raise StudyError("\n".join(self.errors + [f"{self.path}: scenario: {e}"])) from None
        self.system = self.base.system
        self.names = {f"{n}.{v.name}" for n, s in self.system.instances.items()
                      for v in s.model_description.modelVariables}

    def variable(self, key, where):
        """(unit, python class, the FMU variable or None for a simulation.* key) of an
        override key; fails for unknown ones."""
        fail = self.fail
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
            spec, var = self.system.variable(key)   # an unknown name: the closest ones suggested
        except ConfigurationError as e:
            fail(where, str(e))
        if not settable(var):
            fail(where, f"{key} cannot be set (causality {var.causality}, variability "
                 f"{var.variability}); accepted: parameters, inputs, start values")
        unit = variable_unit(var)
        return unit, value_class(var.type), var

    def check_value(self, key, value, where):
        unit, cls, var = self.variable(key, where)
        fail = self.fail
        if var is not None:
            # the rule of every value given to an FMU variable (its FMI type's range and its
            # declared min/max), plus the study's own: a number must be finite
            if cls == "float" and not (is_number(value) and math.isfinite(value)):
                fail(where, f"{key} needs a finite number, got {type(value).__name__} {value!r}")
            try:
                checked = coerce(var, value, key)
            except ConfigurationError as e:
                fail(where, str(e))
            # a whole number given to a Real stays as written: the points' keys stay those
            # of earlier runs of the study
            return value if cls == "float" else checked
        if cls == "float":
            ok = is_number(value) and math.isfinite(value)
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

    def signal_unit(self, sig, where):
        """The unit of a signal ("inst.var" or "inst.a - inst.b" of one unit), a number."""
        units = []
        parts = signal_parts(sig)
        if len(parts) > 2:
            self.fail(where, f"{sig!r}: a signal is \"inst.var\" or a difference \"inst.a - inst.b\"")
        for part in parts:
            try:
                _, var = self.system.variable(part)
            except ConfigurationError as e:
                self.fail(where, str(e))
            if value_class(var.type) == "str":
                self.fail(where, f"{part} is a String; only numbers are accepted")
            units.append(variable_unit(var))
        if len(set(units)) > 1:
            self.fail(where, f"{sig!r}: the two signals have different units {units}")
        return units[0]

    def fixed_values(self):
        for key, value in list(self.fixed.items()):
            with self.checking():
                if not isinstance(value, str):   # text from --set was checked by load_scenario
                    self.fixed[key] = self.check_value(key, value, f"set.{key}")

    def random_settings(self):
        rnd = self.doc.get("random", {})
        self.random_ok = True
        with self.checking():
            self.random_ok = False
            self.known_keys("random", rnd, {"samples", "seed", "levels"})
            if not isinstance(rnd, dict):
                self.fail("random", "must be a table with samples = N, seed = N (and levels = N for morris)")
            self.random_ok = True
        rnd = rnd if isinstance(rnd, dict) else {}
        self.samples, self.seed = rnd.get("samples"), rnd.get("seed", 0)
        self.morris_levels = rnd.get("levels", 4)

    def check_random(self):
        """The [random] numbers (checked where a random factor needs them)."""
        fail, samples, seed, design = self.fail, self.samples, self.seed, self.design
        if not self.random_ok:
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
        if design == "morris" and not (isinstance(self.morris_levels, int) and self.morris_levels >= 2
                                       and self.morris_levels % 2 == 0):
            fail("random.levels", f"morris needs an even number of grid levels >= 2, "
                 f"got {self.morris_levels!r}")
        if samples > self.max_points:
            fail("random.samples", f"{samples:,} samples are over the limit of {self.max_points:,} "
                 "points; --max-points N raises it")

    def factors(self):
        """The factors, sizes first (nothing is expanded before the study's size is known);
        each key has one source."""
        raw = self.doc.get("factor", [])
        with self.checking():
            if not isinstance(raw, list) or not raw:
                self.fail("factor", "needs at least one [[factor]] table")
        raw = raw if isinstance(raw, list) else []
        self.factor_list, self.owner = [], {k: "[set]" for k in self.fixed}
        factors, owner = self.factor_list, self.owner
        self.broken = False   # a factor with a mistake: the study's size is unknown
        for i, t in enumerate(raw):
            f = None
            with self.checking():
                f = self.factor(i, t)
                for key in f.keys + sorted({k for table in f.levels.values() for k in table}):
                    if key in owner:
                        self.fail(f"factor {f.name!r}", f"{key} is set by {owner[key]} too; "
                                  "each key has one source")
                    owner[key] = f"factor {f.name!r}"
                factors.append(f)
            self.broken = self.broken or f is None or f not in factors
        design = self.design
        with self.checking():
            if design != "monte_carlo":
                rand = [f for f in factors if f.kind == "random"]
                if len(rand) < 2 and not self.broken:
                    self.fail("design", f"{design} needs at least two random factors, got {len(rand)}")
                grids = [f.name for f in factors if f.kind == "grid"]
                if grids:
                    self.fail("design", f"{design} varies the random factors; make {grids} levels "
                              "(each level is analysed on its own) or random factors")

    def factor(self, i, t):
        """One [[factor]] table as a Factor (its size checked before its values are made)."""
        fail, max_points, design = self.fail, self.max_points, self.design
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
        if any(f.name == name for f in self.factor_list):
            fail(where, "a factor of this name exists already")
        sources = [k for k in ("values", "levels", *GRIDS, *RANDOM_LAWS) if k in t]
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
                checked[level] = {key: self.check_value(key, value, f"{where}.levels.{level}")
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
        elif source in GRIDS:
            values = grid_values(source, t[source], f"{where}.{source}", fail, max_points)
            kind = "grid"
        else:
            self.check_random()
            law = (source, random_law(source, t[source], f"{where}.{source}", fail))
            if design == "morris" and source != "uniform":
                fail(f"{where}.{source}", "morris needs uniform factors (its grid reaches the "
                     "ends of each range)")
            values = (draws(source, law[1], self.samples, (self.seed, i)) if design == "monte_carlo"
                      else [])   # a sensitivity design's columns are made with all its factors
            kind = "random"
        for key in keys:
            values = [self.check_value(key, v, where) for v in values]
        unit = t.get("unit") or self.variable(keys[0], where)[0]
        return Factor(name, list(keys), list(values), kind, unit=unit, law=law)

    def outputs(self) -> Study:
        """[metrics], [diverge], [trace], [figures], [spec]: what is measured and drawn; the Study."""
        doc, fail, checking, system = self.doc, self.fail, self.checking, self.system
        m = doc.get("metrics", {})
        scenario_metrics, signal_stats, units = True, {}, {}
        with checking():
            self.known_keys("metrics", m, {"scenario", "signals"})
            if not isinstance(m, dict):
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
                    wrong = next((s for s in stats if isinstance(s, str) and s not in STATS), "") \
                        if isinstance(stats, list) else ""
                    fail(f"metrics.signals.{sig}", f"needs a list of {', '.join(STATS)}; got {stats!r}"
                         + (closest_names(wrong, STATS) if wrong else ""))
                try:
                    units.update({f"{s}({sig})": self.signal_unit(sig, f"metrics.signals.{sig}")
                                  for s in stats})
                except _Mistake:
                    del signal_stats[sig]
                    raise
        diverge = self.table("diverge", {ERROR: 1.0} if ERROR in self.names else {},
                             "must be a table: \"instance.variable\" = limit")
        for sig, limit in diverge.items():
            with checking():
                self.signal_unit(sig, f"diverge.{sig}")
                if not (is_number(limit) and limit > 0):
                    fail(f"diverge.{sig}", f"needs a limit > 0, got {limit!r}")
        trace = doc.get("trace")
        with checking():
            if trace is not None:
                self.known_keys("trace", trace, {"signals", "points"})
                if (not isinstance(trace, dict)
                        or not isinstance(trace.get("signals"), list) or not trace["signals"]):
                    trace = None
                    fail("trace", "must be a table with signals = [\"instance.variable\", ...] and points = N")
                for sig in trace["signals"]:
                    self.signal_unit(sig, "trace.signals")
                pts = trace.get("points", 200)
                if not isinstance(pts, int) or isinstance(pts, bool) or pts < 2:
                    fail("trace.points", f"needs an integer >= 2, got {pts!r}")
                trace = {"signals": list(trace["signals"]), "points": pts}
        seed, samples = self.seed, self.samples
        study = Study(self.path, doc.get("description", ""), self.scenario, self.fixed,
                      self.factor_list, self.combine, self.timeout,
                      scenario_metrics, dict(signal_stats), dict(diverge),
                      trace if isinstance(trace, dict) else None, [], design=self.design,
                      seed=seed if isinstance(seed, int) else 0, morris_levels=self.morris_levels,
                      samples=samples if isinstance(samples, int) else None,
                      true_error=all(name in self.names for name in TRUE_ERROR))
        # the scenario's metrics as `esoservo run` names and computes them: its [metrics]
        # definition (error, input, windows) or our controller's
        study.metrics_definition = self.base.metrics
        study.scenario_units = scenario_metric_units(self.base.metrics, self.unit_of,
                                                     study.true_error)
        if scenario_metrics is True:
            units.update(study.scenario_units)
        study.units = units
        limits = self.table("spec", {}, "must be a table of metric = upper limit, e.g. "
                            "rms_z1_after_5s = 1e-5, or the run's spec (settling_time, max_error, ...)")
        self.run_spec(study, {k: v for k, v in limits.items() if k in SPEC_KEYS})
        spec_metrics = spec_metric_names(study)   # "spec.max_error": the verdict's values
        study.units.update({f"{SPEC_METRIC}{k}": unit for k, unit in spec_bounds(study)})
        drawable = study.metric_names + spec_metrics
        figs = doc.get("figures", {})
        with checking():
            self.known_keys("figures", figs, {"metrics"})
            if not isinstance(figs, dict):
                fail("figures", "must be a table with metrics = [\"...\"]")
            fm = figs.get("metrics", (spec_metrics or study.metric_names)[:1])
            unknown = [x for x in fm if x not in drawable]
            if unknown:
                fail("figures.metrics", f"unknown {unknown}; the study collects {drawable}"
                     + closest_names(unknown[0], drawable))
            study.figure_metrics = list(fm)
        for name, limit in limits.items():
            if name in SPEC_KEYS:
                continue
            with checking():
                if name not in study.metric_names:
                    fail(f"spec.{name}", f"unknown: neither a metric the study collects "
                         f"({', '.join(study.metric_names)}) nor a key of the run's spec "
                         f"({', '.join(SPEC_KEYS)})" + closest_names(name, [*study.metric_names, *SPEC_KEYS]))
                if not (is_number(limit) and math.isfinite(limit)):
                    fail(f"spec.{name}", f"needs a finite number (the metric's upper limit), got {limit!r}")
                study.spec_limits[name] = float(limit)
        return study

    def unit_of(self, ref):
        """The declared unit of a recorded variable "inst.var", or None."""
        try:
            _, var = self.system.variable(ref)
        except ConfigurationError:
            return None
        return variable_unit(var) or None

    def run_spec(self, study, table):
        """The run's spec: the study's [spec] keys of esoservo.runs.spec (settling_time,
        max_error, ...) or else the base scenario's [spec]; the variables it reads."""
        with self.checking():
            try:
                study.run_spec = (Spec.from_table(table, "spec") if table
                                  else scenario_spec(self.base))
            except SpecError as e:
                self.fail("spec" if table else f"scenario {self.scenario}", str(e))
            if study.run_spec is None:
                return
            where = "spec" if table else f"scenario {self.scenario}: spec"
            if not study.true_error:
                self.fail(where, "bounds the true position error "
                          f"{TRUE_ERROR[0]} - {TRUE_ERROR[1]}; the system has no "
                          + " / ".join(n for n in TRUE_ERROR if n not in self.names))
            definition = self.base.metrics or {}
            study.spec_input = definition.get("input") or (INPUT if INPUT in self.names else None)
            bounded = [k for k in ("max_chatter", "max_voltage") if getattr(study.run_spec, k) is not None]
            if bounded and study.spec_input is None:
                self.fail(where, f"{', '.join(bounded)} bound the input; the system has no "
                          f"{INPUT} and the scenario's [metrics] names no input")

    def records(self, study):
        """What the runs must record: the scenario's record plus what metrics, limits, traces read."""
        needed = [part for sig in [*study.signal_stats, *study.diverge,
                                   *(study.trace["signals"] if study.trace else [])]
                  for part in signal_parts(sig)]
        definition = study.metrics_definition or DEFAULT_SPEC
        if study.scenario_metrics:
            needed += [*definition["error"]] + ([definition["input"]] if definition.get("input") else []) \
                + ([GAIN] if GAIN in self.names else []) + (list(TRUE_ERROR) if study.true_error else [])
        if study.run_spec is not None:
            needed += list(TRUE_ERROR) + ([study.spec_input] if study.spec_input else [])
        record = list(self.base.settings.get("record", []))
        extra = [s for s in dict.fromkeys(needed) if s not in record]
        with self.checking():
            if extra:
                if "simulation.record" in self.owner and self.owner["simulation.record"] != "[set]":
                    self.fail("metrics", f"{extra} must be recorded, but simulation.record is a factor")
                study.fixed["simulation.record"] = record + extra

    def size(self, study):
        """The number of points, before anything is expanded; then a sensitivity design's
        columns, checked as any other values."""
        if self.broken:
            self.stop_if_wrong()
        with self.checking():
            total = study_size(study)
            if total > self.max_points:
                self.fail("(study)", f"{total:,} points ({size_text(study)}) are over the limit of "
                          f"{self.max_points:,}; --max-points N raises it")
        self.stop_if_wrong()
        if self.design != "monte_carlo":
            for f, column in zip([f for f in study.factors if f.kind == "random"],
                                 design_matrix(study).T):
                with self.checking():
                    values = [float(v) for v in column]
                    for key in f.keys:
                        values = [self.check_value(key, v, f"factor {f.name!r}") for v in values]
                    f.values = values
            self.stop_if_wrong()

    def points(self, study):
        """The points, each distinct set of simulation overrides loaded once (step multiples,
        record names ...), the factors' nominal values and the points' keys."""
        study.native, study.fmus = self.native, self.fmus   # the points are checked on these builds
        with self.checking():
            study.points = expand(study, self.fail)   # zip: factors of one length, else a mistake
            self.check_points(study)
        self.stop_if_wrong()
        study.guids = {n: s.model_description.guid for n, s in self.system.instances.items()}
        for f in study.factors:
            if f.keys:
                study.nominal[f.name] = _nominal(self.base, f.keys[0])
        content = scenario_content(load_point_scenario(self.scenario, {}, self.native, self.fmus))
        for p in study.points:
            p.key = point_key(study.guids, content, p.overrides)

    def check_points(self, study):
        seen = set()
        for p in study.points:
            sim = tuple(sorted((k, v) for k, v in p.overrides.items() if k.startswith("simulation.")))
            if sim in seen:
                continue
            seen.add(sim)
            try:
                load_point_scenario(study.scenario, dict(p.overrides), study.native, study.fmus)
            except ConfigurationError as e:
                self.fail(f"point {p.index} ({_describe(p)})", str(e))


def variable_unit(var) -> str:
    """A variable's declared unit ('' for none; the dimensionless "1" is none too: a label
    reads "alpha", not "alpha [1]")."""
    unit = var.unit or (var.declaredType.unit if var.declaredType is not None else "") or ""
    return "" if unit == "1" else unit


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


def _describe(p):
    return ", ".join(f"{k}={v!r}" for k, v in p.values.items())
