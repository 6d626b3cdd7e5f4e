"""TOML scenario files: a System plus run settings, with command-line overrides.

    extends = "base.toml"   (optional: this file lists only its differences from that one)
    description = "..."
    [simulation]      start_time, stop_time, step_size, algorithm, order, output_interval, record
    [instances.NAME]  fmu = "path relative to this file", step_multiple = 1
    [instances.NAME.parameters]  variable = value
    [[connections]]   from = "a.y", to = "b.u", factor = 1.0, offset = 0.0

Every mistake is a ScenarioError of one line: file, key, what is wrong, what is accepted.
"""

import os
import tomllib

from . import interrupt
from .errors import ConfigurationError, CosimError, ScenarioError
from .values import value_class
from .guard import check_limits
from .master import VALUE_KINDS, output_size, simulate
from .result import result_sink
from .scenario_tables import read_metrics, signal_table
from .settings import (SIMULATION_KEYS, Problems, Scenario, apply_parameter_overrides,
                       apply_simulation_overrides, check_settings, convert_setting, grid_of,
                       short)
from .signals import read_signal_csv
from .ssp import load_ssp, load_ssp_scenario
from .system import System

_TOP = {"extends", "description", "simulation", "instances", "connections", "signals",
        "limits", "metrics", "ssp"}
MAX_EXTENDS = 16     # depth of a chain of `extends`
_INST = {"fmu", "step_multiple", "parameters"}
_CONN = {"from", "to", "factor", "offset"}


def _keys(table, allowed, where, fail):
    for k in table:
        if k not in allowed:
            fail(where, f"unknown key '{short(k)}'; accepted: {', '.join(sorted(allowed))}")


def _read_toml(path, chain):
    """The scenario file's table, with what it `extends` merged under it: tables merge
    key by key, any other value (arrays too) replaces the base's. FMU paths of a base
    are made absolute first, since they are relative to the base's own file."""
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: scenario file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {e.start}); TOML files are UTF-8") from None
    except OSError as e:
        raise ScenarioError(f"{path}: cannot be read: {e.strerror or e}") from None
    base_name = doc.pop("extends", None)
    if base_name is None:
        return doc
    if not isinstance(base_name, str) or not base_name.strip():
        raise ScenarioError(f"{path}: extends: needs the path of a scenario file, relative to "
                            f"this one, got {base_name!r}")
    base_path = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), base_name))
    chain = chain + [os.path.abspath(path)]
    if base_path in chain:
        raise ScenarioError(f"{path}: extends: {base_name} leads back to a file of the chain "
                            f"{' -> '.join(chain + [base_path])}")
    if len(chain) > MAX_EXTENDS:
        raise ScenarioError(f"{path}: extends: more than {MAX_EXTENDS} files in the chain")
    base = _read_toml(base_path, chain)
    folder = os.path.dirname(base_path)
    instances = base.get("instances")
    for table in instances.values() if isinstance(instances, dict) else ():
        if isinstance(table, dict) and isinstance(table.get("fmu"), str):
            table["fmu"] = os.path.normpath(os.path.join(folder, table["fmu"]))
    signals = base.get("signals")
    for table in signals.values() if isinstance(signals, dict) else ():
        if isinstance(table, dict) and isinstance(table.get("csv"), str):
            table["csv"] = os.path.normpath(os.path.join(folder, table["csv"]))
    if isinstance(base.get("ssp"), str):
        base["ssp"] = os.path.normpath(os.path.join(folder, base["ssp"]))
    return _merged(base, doc)


def _merged(base, over):
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def load_scenario(path, overrides=None, signals=None, locate_fmu=None):
    """Read a TOML scenario (or an .ssp/.ssd, via esoservo.cosim.ssp) into a Scenario; `overrides`
    maps "instance.variable" or "simulation.key" to a string value (converted to the
    variable's FMI type); `signals` maps a signal name to a CSV file (relative to the
    current folder) that replaces that [signals.NAME] table's data or, for an SSP, binds
    the system input connectors named like its columns (esoservo.cosim.ssp). `locate_fmu`
    maps each instance's FMU path (resolved against its file) to the file to load, e.g. to
    take FMUs named by files of an installed package from the user's folder instead.

    Every mistake found is one line of the ScenarioError; all are reported at once."""
    path = os.fspath(path)
    if path.lower().endswith((".ssp", ".ssd")):   # SSP: see cosim/ssp.py
        return load_ssp_scenario(path, overrides, signals)
    base = os.path.dirname(os.path.abspath(path))
    problems = Problems(path)
    fail, each = problems.fail, problems.each

    doc = _read_toml(path, [])
    with each():
        _keys(doc, _TOP, "(top level)", fail)
    description = doc.get("description", "")
    sim = doc.get("simulation", {})
    settings = {}
    with each():
        if not isinstance(sim, dict):
            sim = {}
            fail("simulation", "must be a table [simulation]")
    for k, v in sim.items():
        with each():
            _keys({k: v}, SIMULATION_KEYS, "simulation", fail)
            settings[k] = convert_setting(k, v, fail)
    param_over = apply_simulation_overrides(settings, overrides, problems)

    system = System()
    broken = set()      # instances and signals that could not be added: references skipped
    sig_doc = doc.get("signals", {})
    signal_files = dict(signals or {})
    with each():
        if not isinstance(sig_doc, dict):
            sig_doc = {}
            fail("signals", "must be tables [signals.NAME]")
    if "ssp" in doc:   # include: instances, connections and settings of an SSP system
        broken.add(" ssp")   # until it loads: what refers to its instances is not checked
        with each():
            system, ssp_settings = _include_ssp(doc["ssp"], base, sig_doc, signal_files,
                                                fail, problems)
            settings = {**ssp_settings, **settings}
            broken.discard(" ssp")
    else:
        for name in signal_files:
            with each():
                if name not in sig_doc:
                    fail(f"--signal {name}", "the scenario has no [signals." + name + "]; its "
                         f"signals: {', '.join(sig_doc) or 'none'}")
        for name, table in sig_doc.items():
            broken.add(name)
            with each():
                system.add_signal(name, problems.check(
                    signal_table, name, table, base, fail, signal_files.get(name)))
                broken.discard(name)

    instances = doc.get("instances", {})
    with each():
        if not isinstance(instances, dict) or (not instances and "ssp" not in doc):
            instances = {}
            fail("instances", "needs at least one [instances.NAME] table with fmu = \"...\"")
    for name, table in instances.items():
        where = f"instances.{short(name)}"
        broken.add(name)
        with each():
            if not isinstance(table, dict):
                fail(where, "must be a table")
            _keys(table, _INST, where, fail)
            if "fmu" not in table or not isinstance(table["fmu"], str):
                fail(f"{where}.fmu", "missing: path of the FMU file, relative to the scenario file")
            fmu = os.path.normpath(os.path.join(base, table["fmu"]))
            if locate_fmu is not None:
                fmu = locate_fmu(fmu)
            if not os.path.isfile(fmu):
                fail(f"{where}.fmu", f"FMU file not found: {fmu}")
            params = table.get("parameters", {})
            if not isinstance(params, dict):
                fail(f"{where}.parameters", "must be a table of variable = value")
            try:
                system.add(name, fmu, step_multiple=table.get("step_multiple", 1))
            except ConfigurationError as e:
                fail(where, str(e))
            broken.discard(name)
            for var, value in params.items():
                with each():
                    try:
                        system.set_parameter(name, var, value)
                    except ConfigurationError as e:
                        fail(f"{where}.parameters.{short(var)}", str(e))

    def usable(*refs):
        """False when a reference names an instance that failed to load (already reported),
        or, once one failed, names no known instance (it may mean the one that failed)."""
        known = set(system.instances) | set(system.signals)
        return not any(isinstance(r, str) and (r.split(".", 1)[0] in broken or
                                               (broken and r.split(".", 1)[0] not in known))
                       for r in refs)

    apply_parameter_overrides(system, param_over, problems, usable)

    conns = doc.get("connections", [])
    with each():
        if not isinstance(conns, list):
            conns = []
            fail("connections", "must be an array of tables [[connections]]")
    for i, c in enumerate(conns):
        where = f"connections[{i}]"
        with each():
            if not isinstance(c, dict):
                fail(where, "must be a table with from/to")
            _keys(c, _CONN, where, fail)
            for k in ("from", "to"):
                if not isinstance(c.get(k), str):
                    fail(f"{where}.{k}", "missing: \"instance.variable\"")
            if usable(c["from"], c["to"]):
                try:
                    system.connect(c["from"], c["to"], c.get("factor", 1.0), c.get("offset", 0.0))
                except ConfigurationError as e:
                    fail(where, str(e))

    # the run settings checked now, so a bad step fails at load time
    check_settings(system, settings, problems, usable)
    lim_doc = doc.get("limits", {})
    limits = {}
    with each():
        if not isinstance(lim_doc, dict):
            lim_doc = {}
            fail("limits", "must be a table \"instance.variable\" = [low, high]")
    for ref, bounds in lim_doc.items():
        with each():
            if usable(ref):
                limits.update(problems.check(check_limits, system, {ref: bounds}))
    metrics = None
    m_doc = doc.get("metrics")
    m_refs = []
    if isinstance(m_doc, dict):
        err = m_doc.get("error")
        m_refs = [m_doc.get("input")] + (err if isinstance(err, list) else [err])
    with each():
        if usable(*m_refs):
            metrics = read_metrics(doc, system, fail)
    problems.raise_if_any()
    if limits:
        settings["limits"] = limits
    if metrics is not None:   # the metrics' variables must be recorded
        record = settings.setdefault("record", [])
        record += [r for r in metrics["error"] + [metrics["input"]] if r and r not in record]
    return Scenario(path, description, system, settings, metrics)


def _include_ssp(ssp, base, sig_doc, signal_files, fail, problems):
    """(System, settings) of the SSP named by `ssp = "..."`, its system inputs bound to
    the scenario's signals (and --signal files)."""
    if not isinstance(ssp, str):
        fail("ssp", "must be the path of an .ssp, .ssd or a folder, relative to the scenario")
    tables = {}
    for name, table in sig_doc.items():
        with problems.each():
            tables[name] = problems.check(signal_table, name, table, base, fail,
                                          signal_files.get(name))
    for name, csv_path in signal_files.items():
        if name not in sig_doc:
            with problems.each():
                tables[name] = problems.check(read_signal_csv, csv_path, "linear",
                                              f"--signal {name}")
    try:
        return load_ssp(os.path.join(base, ssp), signals=tables)
    except ConfigurationError as e:
        fail("ssp", str(e))


def run_scenario(scenario, out_dir=None, progress=None, *, keep=True, sinks=(),
                 extra_files=None, time_limit=None, result_file="result.csv"):
    """Simulate a Scenario (or a path to one).

    With out_dir: the folder is checked and locked before anything runs (OutputError),
    the previous run's files in it are removed, result.csv streams there during the run
    (under a temporary name, renamed at the end), then the `extra_files(result)` ->
    {name: bytes} are written, then run.json, last, naming the files of this run with
    their rows, sizes and sha256. All of this also when the run fails or is interrupted
    (then with the partial result, marked incomplete, and the error re-raised).
    keep: keep the rows in memory for the returned Result (False: memory stays flat).
    sinks: more receivers of the recorded blocks (see `simulate`); time_limit: wall-clock
    seconds (see `simulate`). result_file: the name of the result in out_dir; its
    extension chooses the format (result.RESULT_FORMATS: .csv, .npy).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    s = dict(scenario.settings)
    meta = {"scenario": os.path.abspath(scenario.path), "description": scenario.description}
    stop, step = s.pop("stop_time"), s.pop("step_size")
    s["time_limit"] = time_limit
    if out_dir is None:
        return simulate(scenario.system, stop, step, progress=progress, metadata=meta,
                        sinks=sinks, keep=keep, **s)
    csv = result_sink(result_file)   # the name checked before anything is touched
    folder = check_output(scenario, out_dir)
    csv = result_sink(folder.file(result_file), before_open=folder.begin)
    with folder, interrupt.deferred():
        try:
            result = simulate(scenario.system, stop, step, progress=progress, metadata=meta,
                              sinks=[csv, *sinks], keep=keep, **s)
        except (CosimError, KeyboardInterrupt) as e:
            partial = getattr(e, "result", None)
            if csv.is_open and partial is not None:
                _finish(folder, csv, partial, extra_files, result_file)
            else:
                csv.abort()
            raise
        except BaseException:
            csv.abort()
            raise
        _finish(folder, csv, result, extra_files, result_file)
        interrupt.check(result.metadata["stop_time"])  # a signal while the files were written
    return result


def check_output(scenario, out_dir):
    """The OutputFolder for a run of `scenario` into out_dir, checked (OutputError): a usable
    folder, not in use, with room for the CSV the run will write."""
    from .outdir import OutputFolder, check_disk
    folder = OutputFolder(out_dir)
    check_disk(folder.path, output_size_of(scenario)[2])
    return folder


def output_size_of(scenario):
    """(rows, columns, CSV bytes (estimate), bytes in memory with keep=True) of a scenario's run."""
    st = scenario.settings
    grid = grid_of(st)
    kinds = ["f"] + [VALUE_KINDS[value_class(scenario.system.variable(r)[1].type)]
                     for r in st.get("record", [])]
    return output_size(grid, kinds)


def _finish(folder, csv, result, extra_files, result_file):
    """The result file renamed into place, the extra files, then run.json."""
    complete = bool(result.metadata.get("completed"))
    try:
        folder.files[result_file] = csv.finish(complete=complete)
        for name, data in (extra_files(result) if extra_files else {}).items():
            folder.write(name, data, complete=complete)
    finally:
        folder.finish(result.metadata)
