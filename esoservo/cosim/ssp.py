"""SSP (System Structure and Parameterization, 1.0 and the 2.0 files tools write) in our master.

    system, settings = load_ssp("case1.ssp")          # .ssp archive, .ssd file or a folder
    result = simulate(system, **settings)              # settings: stop_time, step_size, ...

What is read (everything else, e.g. geometry, signal dictionaries, is ignored):

* Components (FMUs, `source` relative to the .ssd's folder, inside an archive: the archive)
  of the top system and of nested systems; for a loose .ssd whose FMUs lie beside it
  (not in the folder `source` names, e.g. resources/), the file of that name beside it. Nested systems are flattened: an instance is
  named after its component; when two components share a name, after its path joined
  with "__" (our instance names cannot contain "."). Our master runs FMI Co-Simulation
  only: a component with implementation="ModelExchange" runs as Co-Simulation when its
  FMU has that interface (the Dymola FMUs do), else ConfigurationError.
* Connectors (kind, type, unit) and Connections. Connections through system connectors
  are followed to the component input they end at and the component output they start
  from; connections that end at no component input (to a system output only) are dropped.
  A top-level system input connector is bound to a signal table (see bind_system_inputs),
  or refused: never dropped. A nested system's input that nothing feeds leaves the
  component input at its start value.
* ssc:LinearTransformation on a connection: dst = factor*src + offset, composed along a
  path through system connectors. Unit conversion between connectors whose ssc:Unit
  definitions differ in BaseUnit factor/offset (and suppressUnitConversion is not true)
  is applied too; the same base dimensions are required.
* ParameterBindings of components and systems: inline ssd:ParameterValues with an
  ssv:ParameterSet, or `source` = an .ssv file. All bindings are applied, outer systems
  first, then the component's, each in document order (a later value wins). With a
  `prefix`, only parameters whose names start with it apply, with the prefix removed
  (a system's bindings address "component.variable" below it). Names that are no
  variable of the FMU are a ConfigurationError. ssm parameter mappings are refused.
* DefaultExperiment startTime/stopTime, and the step size from the annotation
  `com.opensimulationplatform` (osp:FixedStepAlgorithm baseStepSize, as libcosim reads it)
  or ours, `org.esoservo.cosim` (esoservo:Simulation with step_size, algorithm, order,
  output_interval, record: what `esoservo export-ssp` writes so a scenario round-trips).

Written with the standard library's ElementTree: see cosim/ssp_export.py for why not
the pyssp-standard package.
"""
from __future__ import annotations

import math
import os
import zipfile
from dataclasses import dataclass, field
from xml.etree import ElementTree as ET

from ..base import tempdirs
from . import archive
from .errors import ConfigurationError
from .settings import (Problems, Scenario, apply_parameter_overrides, apply_simulation_overrides,
                       check_settings)
from .signals import read_signal_csv
from .system import System

MAX_DEPTH = 50    # nesting of ssd:System elements

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "esoservo": "https://esoservo.invalid/SSP/CosimAnnotations",
}
OSP_ANNOTATION = "com.opensimulationplatform"
OUR_ANNOTATION = "org.esoservo.cosim"
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")   # ssc:BaseUnit exponents, in order


def _read_root(path, expected, where):
    """The root element of an XML file, which must be `expected` (local name)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ConfigurationError(f"{where}: not valid XML: {e}") from None
    if _local(root.tag) != expected:
        raise ConfigurationError(f"{where}: root is {_local(root.tag)}, not {expected}")
    return root


def _local(tag):
    return tag.rsplit("}", 1)[-1]


def _children(elem, name):
    """Children with local name `name` (namespace-agnostic: tools differ in prefixes)."""
    return [c for c in list(elem) if _local(c.tag) == name] if elem is not None else []


def _child(elem, name):
    found = _children(elem, name)
    return found[0] if found else None


@dataclass
class _Conn:
    start: tuple        # (path of the element, connector), element path () = the system itself
    end: tuple
    factor: float = 1.0
    offset: float = 0.0
    suppress: bool = False   # suppressUnitConversion="true": no conversion between the units


@dataclass
class _Parsed:
    components: dict = field(default_factory=dict)   # path tuple -> (Element, system path)
    connectors: dict = field(default_factory=dict)   # (path, name) -> (kind, type, unit)
    conns: list = field(default_factory=list)
    params: dict = field(default_factory=dict)       # component path -> {variable: value}
    units: dict = field(default_factory=dict)        # unit name -> (exponents, factor, offset)
    system_inputs: list = field(default_factory=list)  # (connector, dst path, dst var, f, o)


def _number(text, where, kind=float):
    try:
        value = kind(text)
    except (TypeError, ValueError, OverflowError):
        shown = text if text is None or len(text) <= 40 else text[:30] + "..."
        raise ConfigurationError(f"{where}: {shown!r} is not a number") from None
    if kind is float and not math.isfinite(value):
        raise ConfigurationError(f"{where}: {text!r} is not a finite number")
    return value


def _parameter_value(p, where):
    """(value) of an ssv:Parameter element."""
    for t in _TYPE_READERS:
        e = _child(p, t)
        if e is not None:
            return _TYPE_READERS[t](e.get("value"), f"{where} ({t})")
    raise ConfigurationError(f"{where}: no Real/Integer/Boolean/String/Enumeration value")


def _bool(text, where):
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise ConfigurationError(f"{where}: {text!r} is not a Boolean (true/false)")


_TYPE_READERS = {
    "Real": lambda v, w: _number(v, w),
    "Integer": lambda v, w: _number(v, w, int),
    "Boolean": _bool,
    "String": lambda v, w: "" if v is None else v,
    "Enumeration": lambda v, w: v,   # a name; set_parameter needs the number: see below
}


def _read_units(root, parsed):
    for units in [e for e in root.iter() if _local(e.tag) == "Units"]:
        for u in _children(units, "Unit"):
            b = _child(u, "BaseUnit")
            if b is None:
                continue
            where = f"ssc:Unit {u.get('name')!r} BaseUnit"
            dims = tuple(_number(b.get(k, "0"), f"{where} {k}", int)
                         for k in BASE_UNITS)
            factor = _number(b.get("factor", "1"), f"{where} factor")
            offset = _number(b.get("offset", "0"), f"{where} offset")
            if not (math.isfinite(factor) and math.isfinite(offset)) or factor == 0:
                raise ConfigurationError(f"{where}: factor {factor!r} and offset {offset!r} "
                                         "must be finite, the factor non-zero")
            parsed.units.setdefault(u.get("name"), (dims, factor, offset))


def _parameter_sets(binding, base, where):
    """ssv:ParameterSet elements of one ParameterBinding (inline or from its source)."""
    if _children(binding, "ParameterMapping"):
        raise ConfigurationError(f"{where}: ssm parameter mappings are not supported")
    source = binding.get("source")
    if source:
        path = os.path.normpath(os.path.join(base, source))
        if not os.path.isfile(path):
            raise ConfigurationError(f"{where}: parameter file {source} not found ({path})")
        return [_read_root(path, "ParameterSet", f"{where}: {source}")]
    return _children(_child(binding, "ParameterValues"), "ParameterSet")


def _bindings(elem, base, where):
    """[(name, value)] from all ParameterBindings of an element, prefixes applied."""
    out = []
    for i, binding in enumerate(_children(_child(elem, "ParameterBindings"), "ParameterBinding")):
        prefix = binding.get("prefix") or ""
        w = f"{where} ParameterBinding[{i}]"
        for pset in _parameter_sets(binding, base, w):
            for p in _children(_child(pset, "Parameters"), "Parameter"):
                name = p.get("name")
                if not name or not name.startswith(prefix):
                    continue
                out.append((name[len(prefix):], _parameter_value(p, f"{w} parameter {name}")))
    return out


def _read_system(sys_elem, path, base, parsed, inherited):
    """Collect components, connectors, connections and parameters of one (sub)system."""
    where = "System " + ("/".join(path) or sys_elem.get("name", "?"))
    if len(path) > MAX_DEPTH:
        raise ConfigurationError(f"{where[:200]}...: systems nested more than {MAX_DEPTH} deep; "
                                 f"accepted: at most {MAX_DEPTH}")
    for c in _children(_child(sys_elem, "Connectors"), "Connector"):
        parsed.connectors[(path, c.get("name"))] = _connector(c)
    seen = set()
    for elem in list(_child(sys_elem, "Elements") or []):
        name = elem.get("name")
        if name in seen:
            raise ConfigurationError(f"{where}: two elements are named {name!r}; element names "
                                     "must be unique within a system")
        seen.add(name)
    # a system's parameters address "element.variable" below it (or deeper)
    mine = list(inherited) + [(name, v) for name, v in _bindings(sys_elem, base, where)]
    for elem in list(_child(sys_elem, "Elements") or []):
        kind = _local(elem.tag)
        name = elem.get("name")
        if not name:
            raise ConfigurationError(f"{where}: an element has no name")
        sub = path + (name,)
        below = [(n[len(name) + 1:], v) for n, v in mine if n.startswith(name + ".")]
        if kind == "System":
            _read_system(elem, sub, base, parsed, below)
        elif kind == "Component":
            parsed.components[sub] = elem
            for c in _children(_child(elem, "Connectors"), "Connector"):
                parsed.connectors[(sub, c.get("name"))] = _connector(c)
            params = {}
            for n, v in below + _bindings(elem, base, f"Component {'/'.join(sub)}"):
                params[n] = v
            parsed.params[sub] = params
        elif kind == "SignalDictionaryReference":
            continue
        else:
            raise ConfigurationError(f"{where}: element {name} is an ssd:{kind}; supported: "
                                     "Component, System")
    for i, c in enumerate(_children(_child(sys_elem, "Connections"), "Connection")):
        w = f"{where} Connection[{i}]"
        for a in ("startConnector", "endConnector"):
            if not c.get(a):
                raise ConfigurationError(f"{w}: missing {a}")
        start = (path + ((c.get("startElement"),) if c.get("startElement") else ()),
                 c.get("startConnector"))
        end = (path + ((c.get("endElement"),) if c.get("endElement") else ()), c.get("endConnector"))
        factor, offset = 1.0, 0.0
        lt = _child(c, "LinearTransformation")
        if lt is not None:
            factor = _number(lt.get("factor", "1"), f"{w} LinearTransformation factor")
            offset = _number(lt.get("offset", "0"), f"{w} LinearTransformation offset")
        for other in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                      "EnumerationMappingTransformation"):
            if _child(c, other) is not None:
                raise ConfigurationError(f"{w}: ssc:{other} is not supported")
        parsed.conns.append(_Conn(start, end, factor, offset,
                                  c.get("suppressUnitConversion", "false") in ("true", "1")))


def _connector(c):
    kind = c.get("kind")
    typ, unit = None, None
    for t in TYPES:
        e = _child(c, t)
        if e is not None:
            typ, unit = t, e.get("unit")
            break
    return kind, typ, unit


def _unit_map(parsed, src_unit, dst_unit, where):
    """(factor, offset) taking a value in src_unit to dst_unit, from their BaseUnits."""
    if not src_unit or not dst_unit or src_unit == dst_unit:
        return 1.0, 0.0
    a, b = parsed.units.get(src_unit), parsed.units.get(dst_unit)
    if a is None or b is None:
        return 1.0, 0.0   # an undefined unit: nothing to convert with
    if a[0] != b[0]:
        raise ConfigurationError(f"{where}: units {src_unit} and {dst_unit} have different "
                                 "base dimensions")
    # SI = f*x + o  ->  y = (SI - o_b)/f_b
    return a[1] / b[1], (a[2] - b[2]) / b[1]


def _flatten(parsed):
    """[(src component path, src var, dst component path, dst var, factor, offset)]."""
    comps = parsed.components
    into = {}
    for c in parsed.conns:
        into.setdefault(c.end, []).append(c)
    out = []
    for c in parsed.conns:
        if c.end[0] not in comps:
            continue       # ends at a system connector: followed from the far end instead
        chain = [c]
        node = c.start
        seen = {c.end}
        free = False                           # starts at a system connector nobody feeds
        while node[0] not in comps:           # a system connector: who feeds it?
            if node in seen:
                raise ConfigurationError(f"connection loop through system connector {node}")
            seen.add(node)
            feeding = into.get(node, [])
            if not feeding:
                free = True
                # a nested system's unfed input: the component input keeps its start value;
                # a top-level system input is bound to a signal by load_ssp, or refused there
                top_input = (node[0] == () and
                             parsed.connectors.get(node, ("?",))[0] in ("input", "inout"))
                chain = chain if top_input else None
                break
            if len(feeding) > 1:
                raise ConfigurationError(
                    f"system connector {'/'.join(node[0])}.{node[1]} has {len(feeding)} sources")
            chain.append(feeding[0])
            node = feeding[0].start
        if chain is None:
            continue
        factor, offset = 1.0, 0.0
        for link in reversed(chain):          # from the source to the destination
            f, o = link.factor, link.offset
            if not link.suppress:
                su = parsed.connectors.get(link.start, (None, None, None))[2]
                du = parsed.connectors.get(link.end, (None, None, None))[2]
                uf, uo = _unit_map(parsed, su, du, f"connection {link.start} -> {link.end}")
                if (uf, uo) != (1.0, 0.0) and (f, o) != (1.0, 0.0):
                    raise ConfigurationError(
                        f"connection {link.start} -> {link.end}: both a LinearTransformation "
                        "and a unit conversion; not supported")
                if (uf, uo) != (1.0, 0.0):
                    f, o = uf, uo
            factor, offset = f * factor, f * offset + o
        if free:
            parsed.system_inputs.append((node[1], c.end[0], c.end[1], factor, offset))
            continue
        out.append((node[0], node[1], c.end[0], c.end[1], factor, offset))
    return out


def _instance_names(paths):
    """Component paths -> instance names: the component's name, or its path joined with
    "__" when two share a name; characters an instance name cannot have become "_"."""
    leaves = [p[-1] for p in paths]

    def clean(text):
        return "".join(c if c.isalnum() or c in "_-" else "_" for c in text)
    names = {p: clean(p[-1] if leaves.count(p[-1]) == 1 else "__".join(p)) for p in paths}
    clash = sorted({n for n in names.values() if list(names.values()).count(n) > 1})
    if clash:
        raise ConfigurationError(f"components {clash} have the same instance name once their "
                                 "characters are made valid ('.', ' ', ... become '_'); rename one")
    return names


def _read_settings(root):
    settings = {}
    de = _child(root, "DefaultExperiment")
    if de is None:
        return settings
    if de.get("startTime") is not None:
        settings["start_time"] = _number(de.get("startTime"), "DefaultExperiment startTime")
    if de.get("stopTime") is not None:
        settings["stop_time"] = _number(de.get("stopTime"), "DefaultExperiment stopTime")
    for ann in _children(_child(de, "Annotations"), "Annotation"):
        if ann.get("type") == OSP_ANNOTATION:
            for alg in _children(_child(ann, "Algorithm"), "FixedStepAlgorithm"):
                settings["step_size"] = _number(alg.get("baseStepSize"), "osp baseStepSize")
        elif ann.get("type") == OUR_ANNOTATION:
            sim = _child(ann, "Simulation")
            if sim is None:
                continue
            if sim.get("step_size"):
                settings["step_size"] = _number(sim.get("step_size"), "esoservo step_size")
            if sim.get("output_interval"):
                settings["output_interval"] = _number(sim.get("output_interval"),
                                                      "esoservo output_interval")
            if sim.get("algorithm"):
                settings["algorithm"] = sim.get("algorithm")
            for key in ("order", "record"):
                if sim.get(key):
                    settings[key] = sim.get(key).split()
    return settings


def _find_ssd(path, tmp):
    """(ssd file, folder the sources are relative to) for an .ssp, .ssd or a folder."""
    if os.path.isdir(path):
        ssd = os.path.join(path, "SystemStructure.ssd")
        if not os.path.isfile(ssd):
            raise ConfigurationError(f"{path}: folder has no SystemStructure.ssd")
        return ssd
    if not os.path.isfile(path):
        raise ConfigurationError(f"{path}: SSP file not found")
    if zipfile.is_zipfile(path):
        with archive.open_checked(path, "SSP") as z:
            if "SystemStructure.ssd" not in z.namelist():
                raise ConfigurationError(f"{path}: the archive has no SystemStructure.ssd")
        archive.extract(path, tmp, "SSP")
        return os.path.join(tmp, "SystemStructure.ssd")
    return path


def load_ssp(path, extract_to=None, signals=None, bind_inputs=True):
    """(System, settings) from an .ssp archive, an .ssd file (sources relative to its
    folder) or a folder with SystemStructure.ssd.

    An archive is extracted into `extract_to` (default: a new temporary folder, kept for
    the life of the process: the System refers to the FMUs in it). settings holds what the
    SSD says of start_time, stop_time, step_size (and, from our annotation, algorithm,
    order, output_interval, record); default record: every output of every instance.

    signals: {name: esoservo.cosim.signals.SignalTable} added to the system; each top-level system
    input connector is bound to the signal column of its name (see bind_system_inputs).
    A system input left unbound is a ConfigurationError (it is never dropped silently);
    bind_inputs=False leaves them unbound (to look at the system: esoservo.cosim.inspect).
    system.ssp_inputs lists them: (connector, "instance.input", factor, offset).
    """
    path = os.fspath(path)
    tmp = extract_to or _tempdir()
    ssd = _find_ssd(path, tmp)
    base = os.path.dirname(os.path.abspath(ssd))
    root = _read_root(ssd, "SystemStructureDescription", ssd)
    top = _child(root, "System")
    if top is None:
        raise ConfigurationError(f"{ssd}: no ssd:System")
    parsed = _Parsed()
    _read_units(root, parsed)
    _read_system(top, (), base, parsed, [])
    if not parsed.components:
        raise ConfigurationError(f"{ssd}: the system has no components")

    names = _instance_names(list(parsed.components))
    system = System()
    for p, elem in parsed.components.items():
        source = elem.get("source")
        if not source:
            raise ConfigurationError(f"{ssd}: component {'/'.join(p)} has no source")
        ctype = elem.get("type", "application/x-fmu-sharedlibrary")
        if ctype != "application/x-fmu-sharedlibrary":
            raise ConfigurationError(f"{ssd}: component {'/'.join(p)} is of type {ctype}; "
                                     "only FMUs (application/x-fmu-sharedlibrary) run here")
        fmu = os.path.normpath(os.path.join(base, source.replace("file:", "", 1)
                                            if source.startswith("file:") else source))
        if not os.path.isfile(fmu) and os.path.isfile(os.path.join(base, os.path.basename(fmu))):
            fmu = os.path.join(base, os.path.basename(fmu))   # a loose .ssd with its FMUs beside it
        spec = system.add(names[p], fmu)
        variables = spec.variables
        for var, value in parsed.params[p].items():
            if isinstance(value, str) and var in variables and variables[var].type == "Enumeration":
                value = _enum_value(variables[var], value, f"{'/'.join(p)}.{var}")
            system.set_parameter(names[p], var, value)
    for sp, sv, dp, dv, factor, offset in _flatten(parsed):
        system.connect(f"{names[sp]}.{sv}", f"{names[dp]}.{dv}", factor, offset)
    for name, table in (signals or {}).items():
        system.add_signal(name, table)
    if bind_inputs:
        bind_system_inputs(system, parsed, names)
    system.ssp_inputs = [(conn, f"{names[dp]}.{dv}", f, o) for conn, dp, dv, f, o in
                         parsed.system_inputs]

    settings = _read_settings(root)
    settings.setdefault("record", [f"{n}.{v}" for n, spec in system.instances.items()
                                   for v in spec.names_with("output")])
    return system, settings


def _enum_value(var, text, where):
    items = getattr(var.declaredType, "items", None) or []
    for item in items:
        if item.name == text:
            return int(item.value)
    try:
        return int(text)
    except ValueError:
        raise ConfigurationError(f"{where}: {text!r} is no item of the enumeration") from None


def _tempdir():
    """An extraction folder kept for the life of the process (esoservo.base.tempdirs removes it)."""
    return tempdirs.make("ssp")


def load_ssp_scenario(path, overrides=None, signals=None):
    """A cosim Scenario from an .ssp/.ssd (what `load_scenario` returns for those files).

    overrides as for TOML scenarios: "simulation.key" or "instance.variable" -> text.
    signals: {name: CSV file} bound to the system inputs (see bind_system_inputs).
    A missing stop_time or step_size (an SSD without DefaultExperiment stopTime or a
    step-size annotation) is a ScenarioError that says how to give it. The settings
    are checked as for a TOML scenario (esoservo.cosim.settings.check_settings); every mistake
    found is one line of the ScenarioError.
    """
    path = os.fspath(path)
    problems = Problems(path)
    with problems.each():
        system, settings = problems.check(
            lambda: load_ssp(path, signals=_signal_files(signals)))
    problems.raise_if_any()    # nothing to check the rest against
    for name in signals or {}:
        if not any(c.src.startswith(name + ".") for c in system.connections):
            inputs = sorted({conn for conn, *_ in system.ssp_inputs}) or ["none"]
            problems.fail_each(f"--signal {name}", "binds no system input (a system input "
                               "connector is bound to the signal column of its name); the "
                               f"system inputs: {', '.join(inputs)}")
    parameters = apply_simulation_overrides(settings, overrides, problems)
    apply_parameter_overrides(system, parameters, problems)
    check_settings(system, settings, problems, missing={
        k: f"not in the SSD ({where}); give it with --set simulation.{k}=SECONDS"
        for k, where in (("stop_time", "DefaultExperiment stopTime"),
                         ("step_size", f"annotation {OSP_ANNOTATION} baseStepSize"))})
    problems.raise_if_any()
    return Scenario(path, f"SSP {os.path.basename(path)}", system, settings)


def _signal_files(files):
    """{name: SignalTable} from {name: CSV path} (--signal NAME=FILE.csv), all problems."""
    tables, problems = {}, []
    for name, csv_path in (files or {}).items():
        try:
            tables[name] = read_signal_csv(csv_path, where=f"--signal {name}")
        except ConfigurationError as e:
            problems.append(str(e))
    if problems:
        raise ConfigurationError("\n".join(problems))
    return tables


def bind_system_inputs(system, parsed, names):
    """Connect each top-level system input connector C to a signal: the column C of the
    one signal that has it, or the only column of a signal named C. Unbound inputs, and
    signals that bind nothing, are ConfigurationErrors (one line each, all at once)."""
    feeds = {}
    for conn, dp, dv, factor, offset in parsed.system_inputs:
        feeds.setdefault(conn, []).append((f"{names[dp]}.{dv}", factor, offset))
    problems = []
    for conn, targets in feeds.items():
        found = sorted({f"{n}.{conn}" for n, s in system.signals.items() if conn in s.variables}
                       | {f"{conn}.{v}" for n, s in system.signals.items()
                          if n == conn and len(s.variables) == 1 for v in s.variables})
        kind, typ, unit = parsed.connectors.get(((), conn), (None, None, None))
        what = f"system input {conn} ({typ or '?'}{', ' + unit if unit else ''}) feeding " \
               + ", ".join(t for t, _, _ in targets)
        if not found:
            problems.append(f"{what} is bound to nothing; bind it to a table: --signal "
                            f"{conn}=FILE.csv (columns time,{conn}) or a scenario with ssp = "
                            f"\"...\" and a [signals.NAME] that has a column {conn}")
            continue
        if len(found) > 1:
            problems.append(f"{what}: ambiguous, signals {', '.join(found)} all fit; keep one")
            continue
        for dst, factor, offset in targets:
            try:
                system.connect(found[0], dst, factor, offset)
            except ConfigurationError as e:
                problems.append(f"{what}: {e}")
    if problems:
        raise ConfigurationError("\n".join(problems))
