"""TOML scenario files: a System plus run settings, with command-line overrides.

    description = "..."
    [simulation]      start_time, stop_time, step_size, algorithm, order, output_interval, record
    [instances.NAME]  fmu = "path relative to this file", step_multiple = 1
    [instances.NAME.parameters]  variable = value
    [[connections]]   from = "a.y", to = "b.u", factor = 1.0, offset = 0.0

Every mistake is a ScenarioError of one line: file, key, what is wrong, what is accepted.
"""

import os
import tomllib
from dataclasses import dataclass, field

from . import interrupt
from .errors import ConfigurationError, CosimError, ScenarioError
from .fmu import parse_value, value_class
from .master import _KIND, TickGrid, _check_order, output_size, simulate
from .result import CsvSink
from .system import System

_TOP = {"description", "simulation", "instances", "connections"}
_SIM = {"start_time": float, "stop_time": float, "step_size": float, "algorithm": str,
        "order": list, "output_interval": float, "record": list}
_INST = {"fmu", "step_multiple", "parameters"}
_CONN = {"from", "to", "factor", "offset"}


@dataclass
class Scenario:
    """A loaded scenario: `system` plus `settings` (keyword arguments of simulate)."""
    path: str
    description: str
    system: System
    settings: dict = field(default_factory=dict)


def _keys(table, allowed, where, fail):
    for k in table:
        if k not in allowed:
            fail(where, f"unknown key '{k}'; accepted: {', '.join(sorted(allowed))}")


def _convert_sim(key, value, fail, from_text=False):
    kind = _SIM[key]
    where = f"simulation.{key}"
    if from_text:
        if kind is float:
            try:
                return float(value)
            except ValueError:
                fail(where, f"needs a number, got {value!r}")
        if kind is list:
            return [x.strip() for x in value.split(",") if x.strip()]
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(where, f"needs a number, got {type(value).__name__} {value!r}")
        return float(value)
    if kind is list:
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            fail(where, f"needs a list of strings, got {value!r}")
        return list(value)
    if not isinstance(value, str):
        fail(where, f"needs a string, got {value!r}")
    return value


def load_scenario(path, overrides=None):
    """Read a TOML scenario (or an .ssp/.ssd, via cosim.ssp) into a Scenario; `overrides`
    maps "instance.variable" or "simulation.key" to a string value (converted to the
    variable's FMI type)."""
    path = os.fspath(path)
    if path.lower().endswith((".ssp", ".ssd")):   # SSP: see cosim/ssp.py
        from .ssp import load_ssp_scenario
        return load_ssp_scenario(path, overrides)
    base = os.path.dirname(os.path.abspath(path))

    def fail(key, what):
        raise ScenarioError(f"{path}: {key}: {what}")

    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None

    _keys(doc, _TOP, "(top level)", fail)
    description = doc.get("description", "")
    sim = doc.get("simulation", {})
    if not isinstance(sim, dict):
        fail("simulation", "must be a table [simulation]")
    _keys(sim, _SIM, "simulation", fail)
    settings = {k: _convert_sim(k, v, fail) for k, v in sim.items()}

    # split overrides: run settings vs parameters
    param_over = {}
    for key, text in (overrides or {}).items():
        if key.startswith("simulation."):
            k = key.split(".", 1)[1]
            if k not in _SIM:
                fail(f"override {key}", f"unknown key; accepted: "
                     + ", ".join("simulation." + s for s in sorted(_SIM)))
            settings[k] = _convert_sim(k, str(text), fail, from_text=True)
        elif "." in key:
            param_over[key] = str(text)
        else:
            fail(f"override {key}", "expected instance.variable or simulation.key")

    for k in ("stop_time", "step_size"):
        if k not in settings:
            fail(f"simulation.{k}", "missing (a number, seconds)")

    system = System()
    instances = doc.get("instances", {})
    if not isinstance(instances, dict) or not instances:
        fail("instances", "needs at least one [instances.NAME] table with fmu = \"...\"")
    for name, table in instances.items():
        where = f"instances.{name}"
        if not isinstance(table, dict):
            fail(where, "must be a table")
        _keys(table, _INST, where, fail)
        if "fmu" not in table or not isinstance(table["fmu"], str):
            fail(f"{where}.fmu", "missing: path of the FMU file, relative to the scenario file")
        fmu = os.path.normpath(os.path.join(base, table["fmu"]))
        if not os.path.isfile(fmu):
            fail(f"{where}.fmu", f"FMU file not found: {fmu}")
        params = table.get("parameters", {})
        if not isinstance(params, dict):
            fail(f"{where}.parameters", "must be a table of variable = value")
        try:
            system.add(name, fmu, step_multiple=table.get("step_multiple", 1))
        except ConfigurationError as e:
            fail(where, str(e))
        for var, value in params.items():
            try:
                system.set_parameter(name, var, value)
            except ConfigurationError as e:
                fail(f"{where}.parameters.{var}", str(e))

    for key, text in param_over.items():
        try:
            spec, var = system.variable(key)
            value = parse_value(var, text, key)
            system.set_parameter(spec.name, var.name, value)
        except ConfigurationError as e:
            fail(f"override {key}", str(e))

    conns = doc.get("connections", [])
    if not isinstance(conns, list):
        fail("connections", "must be an array of tables [[connections]]")
    for i, c in enumerate(conns):
        where = f"connections[{i}]"
        if not isinstance(c, dict):
            fail(where, "must be a table with from/to")
        _keys(c, _CONN, where, fail)
        for k in ("from", "to"):
            if not isinstance(c.get(k), str):
                fail(f"{where}.{k}", "missing: \"instance.variable\"")
        try:
            system.connect(c["from"], c["to"], c.get("factor", 1.0), c.get("offset", 0.0))
        except ConfigurationError as e:
            fail(where, str(e))

    # check run settings now, so a bad step fails at load time
    try:
        TickGrid(settings.get("start_time", 0.0), settings["stop_time"], settings["step_size"],
                 settings.get("output_interval"))
    except ConfigurationError as e:
        fail("simulation", str(e))
    if "order" in settings:
        try:
            _check_order(system, settings["order"])
        except ConfigurationError as e:
            fail("simulation.order", str(e))
    if settings.get("algorithm", "gauss-seidel").lower() not in ("gauss-seidel", "jacobi"):
        fail("simulation.algorithm", f"unknown {settings['algorithm']!r}; accepted: gauss-seidel, jacobi")
    for ref in settings.get("record", []):
        try:
            system.variable(ref)
        except ConfigurationError as e:
            fail("simulation.record", str(e))
    return Scenario(path, description, system, settings)


def run_scenario(scenario, out_dir=None, progress=None, *, keep=True, sinks=(),
                 extra_files=None, time_limit=None):
    """Simulate a Scenario (or a path to one).

    With out_dir: the folder is checked and locked before anything runs (OutputError),
    the previous run's files in it are removed, result.csv streams there during the run
    (under a temporary name, renamed at the end), then the `extra_files(result)` ->
    {name: bytes} are written, then run.json, last, naming the files of this run with
    their rows, sizes and sha256. All of this also when the run fails or is interrupted
    (then with the partial result, marked incomplete, and the error re-raised).
    keep: keep the rows in memory for the returned Result (False: memory stays flat).
    sinks: more receivers of the recorded blocks (see `simulate`); time_limit: wall-clock
    seconds (see `simulate`).
    """
    from .outdir import OutputFolder, check_disk

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    s = dict(scenario.settings)
    meta = {"scenario": os.path.abspath(scenario.path), "description": scenario.description}
    stop, step = s.pop("stop_time"), s.pop("step_size")
    s["time_limit"] = time_limit
    if out_dir is None:
        return simulate(scenario.system, stop, step, progress=progress, metadata=meta,
                        sinks=sinks, keep=keep, **s)
    folder = OutputFolder(out_dir)
    check_disk(folder.path, output_size_of(scenario)[2])
    csv = CsvSink(folder.file("result.csv"), before_open=folder.begin)
    with folder, interrupt.deferred():
        try:
            result = simulate(scenario.system, stop, step, progress=progress, metadata=meta,
                              sinks=[csv, *sinks], keep=keep, **s)
        except (CosimError, KeyboardInterrupt) as e:
            partial = getattr(e, "result", None)
            if csv.is_open and partial is not None:
                _finish(folder, csv, partial, extra_files)
            else:
                csv.abort()
            raise
        except BaseException:
            csv.abort()
            raise
        _finish(folder, csv, result, extra_files)
        interrupt.check(result.metadata["stop_time"])  # a signal while the files were written
    return result


def output_size_of(scenario):
    """(rows, columns, CSV bytes (estimate), bytes in memory with keep=True) of a scenario's run."""
    st = scenario.settings
    grid = TickGrid(st.get("start_time", 0.0), st["stop_time"], st["step_size"],
                    st.get("output_interval"))
    kinds = ["f"] + [_KIND[value_class(scenario.system.variable(r)[1].type)]
                     for r in st.get("record", [])]
    return output_size(grid, kinds)


def _finish(folder, csv, result, extra_files):
    """result.csv renamed into place, the extra files, then run.json."""
    complete = bool(result.metadata.get("completed"))
    try:
        folder.files["result.csv"] = csv.finish(complete=complete)
        for name, data in (extra_files(result) if extra_files else {}).items():
            folder.write(name, data, complete=complete)
    finally:
        folder.finish(result.metadata)
