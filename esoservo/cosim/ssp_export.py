"""Export a scenario as an SSP 1.0 archive that libcosim, Ecos and our master run unchanged.

    esoservo export-ssp scenarios/case1_ofceso.toml -o case1.ssp [--ssv]
    export_ssp("scenarios/case1_ofceso.toml", "case1.ssp", parameter_files=False)

The archive holds SystemStructure.ssd and the FMUs under resources/ (one copy per FMU
file, however many instances use it). In the .ssd:

* one ssd:Component per instance (type application/x-fmu-sharedlibrary, implementation
  CoSimulation), in the scenario's stepping order (the order our master and libcosim
  see them in), with ssd:Connectors for every input and output of the FMU and for
  every parameter the scenario sets (kind, ssc:Real/Integer/Boolean/String with unit);
* ssd:Connections, with ssc:LinearTransformation where the scenario has factor/offset;
* the scenario's parameters as a ParameterBinding: an inline ssv:ParameterSet, or with
  parameter_files=True a resources/<instance>.ssv file named by `source`. The set is
  named "initialValues": libcosim applies the first set of a component whatever its
  name; Ecos applies a set only when asked for it by name (`ecos simulate
  --parameterSet initialValues`, `EcosSimulation.init(parameter_set="initialValues")`);
* ssd:DefaultExperiment with startTime and stopTime, the step size as libcosim reads it
  (annotation com.opensimulationplatform, osp:FixedStepAlgorithm baseStepSize), and the
  rest of the run settings (algorithm, order, output_interval, record) in our own
  annotation org.esoservo.cosim, so `esoservo run X.ssp` is the scenario's run.
  Ecos takes the step size from its caller.
* ssc:Unit definitions of the units the connectors use, each as the FMU that uses it
  defines it (its model description's UnitDefinitions: SI base-unit exponents, factor,
  offset). A unit no FMU defines is written on its connector without a definition, with
  a warning (an importer cannot convert it); two FMUs defining one unit name differently
  is a ConfigurationError (an SSD has one definition per name).

Library choice: plain xml.etree.ElementTree, ~150 lines. pyssp-standard (0.9.1, PyPI,
"Development Status :: 3 - Alpha") was checked: it pulls in lxml, xmlschema and pint
for what is here a flat list of components, connectors, connections and parameters,
and its Connection reader keeps only the four start/end attributes (no
LinearTransformation, no suppressUnitConversion), so the import side, which needs those
and nested systems, could not use it either; one small module for both directions,
with namespace prefixes exactly as libcosim's parser expects them (ssd:, ssc:, ssv:,
osp: are matched literally there), is less to depend on.
"""
from __future__ import annotations

import os
import re
import warnings
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .errors import ConfigurationError, OutputError
from .values import value_class
from ..base.files import atomic_file
from .outdir import check_folder
from .scenario import load_scenario
from .settings import Scenario
from .ssp import BASE_UNITS, NS, OSP_ANNOTATION, OUR_ANNOTATION

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

_SSC_TYPE = {"float": "Real", "int": "Integer", "bool": "Boolean", "str": "String"}


def _q(prefix, name):
    return f"{{{NS[prefix]}}}{name}"


def _text(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)      # shortest round-trip text
    return str(value)


def _unit(var):
    unit = getattr(var, "unit", None)
    if unit is None and getattr(var, "declaredType", None) is not None:
        unit = getattr(var.declaredType, "unit", None)
    return unit


def _type_elem(parent, var, prefix):
    kind = _SSC_TYPE[value_class(var.type)]
    attrs = {}
    unit = _unit(var)
    if kind == "Real" and unit:
        attrs["unit"] = unit
    return ET.SubElement(parent, _q(prefix, kind), attrs), unit


def _resource_names(system, order):
    """{instance: resources/<name>.fmu}, one entry per distinct FMU file."""
    by_file, taken, out = {}, set(), {}
    for n in order:
        path = os.path.abspath(system.instances[n].fmu_path)
        if path not in by_file:
            stem = Path(path).stem
            name, i = f"{stem}.fmu", 2
            while name in taken:
                name, i = f"{stem}_{i}.fmu", i + 1
            taken.add(name)
            by_file[path] = f"resources/{name}"
        out[n] = by_file[path]
    return out


def _parameter_set(system, name):
    spec = system.instances[name]
    pset = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": "initialValues"})
    params = ET.SubElement(pset, _q("ssv", "Parameters"))
    for var_name, value in spec.parameters.items():
        var = spec.variables[var_name]
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": var_name})
        t, _ = _type_elem(p, var, "ssv")
        t.set("value", _text(value))
    return pset


def ssd_document(system, settings, parameter_files=False, name="system"):
    """(ElementTree of SystemStructure.ssd, {archive path: bytes of extra files},
    {instance: archive path of its FMU})."""
    order = list(settings.get("order") or system.instances)
    resources = _resource_names(system, order)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    sys_elem = ET.SubElement(root, _q("ssd", "System"), {"name": name})
    elements = ET.SubElement(sys_elem, _q("ssd", "Elements"))
    extra, units = {}, {}     # units: name -> [(instance, variable)] of the connectors using it
    for n in order:
        spec = system.instances[n]
        comp = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": n, "type": "application/x-fmu-sharedlibrary", "source": resources[n],
            "implementation": "CoSimulation"})
        conns = ET.SubElement(comp, _q("ssd", "Connectors"))
        for var in spec.model_description.modelVariables:
            if var.causality in ("input", "output") or var.name in spec.parameters:
                if value_class(var.type) == "str" and var.causality != "parameter":
                    continue
                kind = var.causality if var.causality in ("input", "output") else "parameter"
                c = ET.SubElement(conns, _q("ssd", "Connector"), {"name": var.name, "kind": kind})
                _, unit = _type_elem(c, var, "ssc")
                if unit and value_class(var.type) == "float":
                    units.setdefault(unit, []).append((n, var.name))
        if spec.parameters:
            bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            if parameter_files:
                path = f"resources/{n}.ssv"
                ET.SubElement(bindings, _q("ssd", "ParameterBinding"),
                              {"type": "application/x-ssp-parameter-set", "source": path})
                extra[path] = _xml_bytes(ET.ElementTree(_parameter_set(system, n)))
            else:
                binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
                values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
                values.append(_parameter_set(system, n))
    connections = ET.SubElement(sys_elem, _q("ssd", "Connections"))
    for c in system.connections:
        si, sv = c.src.split(".", 1)
        di, dv = c.dst.split(".", 1)
        e = ET.SubElement(connections, _q("ssd", "Connection"), {
            "startElement": si, "startConnector": sv, "endElement": di, "endConnector": dv})
        if c.factor != 1.0 or c.offset != 0.0:
            ET.SubElement(e, _q("ssc", "LinearTransformation"),
                          {"factor": _text(c.factor), "offset": _text(c.offset)})
    definitions = _unit_definitions(system, order, units)
    if definitions:
        ue = ET.SubElement(root, _q("ssd", "Units"))
        for u, (exponents, factor, offset) in sorted(definitions.items()):
            unit = ET.SubElement(ue, _q("ssc", "Unit"), {"name": u})
            attrs = {k: str(x) for k, x in zip(BASE_UNITS, exponents)}
            attrs.update(factor=_text(float(factor)), offset=_text(float(offset)))
            ET.SubElement(unit, _q("ssc", "BaseUnit"), attrs)
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {
        "startTime": _text(float(settings.get("start_time", 0.0))),
        "stopTime": _text(float(settings["stop_time"]))})
    anns = ET.SubElement(de, _q("ssd", "Annotations"))
    osp = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    alg = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"),
                  {"baseStepSize": _text(float(settings["step_size"]))})
    ours = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": OUR_ANNOTATION})
    sim = {"step_size": _text(float(settings["step_size"])),
           "algorithm": settings.get("algorithm", "gauss-seidel"), "order": " ".join(order)}
    if settings.get("output_interval") is not None:
        sim["output_interval"] = _text(float(settings["output_interval"]))
    if settings.get("record"):
        sim["record"] = " ".join(settings["record"])
    ET.SubElement(ours, _q("esoservo", "Simulation"), sim)
    return ET.ElementTree(root), extra, resources


def _unit_definitions(system, order, used):
    """{unit: (base-unit exponents, factor, offset)} for the units in `used` ({unit:
    [(instance, variable)]}), from the UnitDefinitions of the FMUs' model descriptions.
    A unit no FMU defines: a warning naming it. Two different definitions of one name:
    ConfigurationError."""
    defined = {}   # unit -> (definition, instance whose FMU gave it)
    for n in order:
        for u in system.instances[n].model_description.unitDefinitions:
            if u.name not in used or u.baseUnit is None:
                continue
            b = u.baseUnit
            definition = (tuple(int(getattr(b, k)) for k in BASE_UNITS), float(b.factor),
                          float(b.offset))
            if u.name in defined and defined[u.name][0] != definition:
                raise ConfigurationError(
                    f"unit {u.name!r} is defined differently by the FMUs of {defined[u.name][1]} "
                    f"({defined[u.name][0]}) and {n} ({definition}); an SSP has one definition "
                    "per unit name: make them agree")
            defined.setdefault(u.name, (definition, n))
    for u in sorted(set(used) - set(defined)):
        where = ", ".join(f"{i}.{v}" for i, v in used[u])
        warnings.warn(f"unit {u!r} ({where}) has no UnitDefinition with a BaseUnit in its FMU's "
                      "model description: written on the connectors without an ssc:Unit "
                      "definition, so an importer cannot convert it", UserWarning, stacklevel=3)
    return {u: d for u, (d, _) in defined.items()}


def _xml_bytes(tree):
    ET.indent(tree, "  ")
    return ET.tostring(tree.getroot(), encoding="UTF-8", xml_declaration=True) + b"\n"


def export_ssp(scenario, out_path, parameter_files=False, overrides=None):
    """Write `scenario` (a cosim Scenario or the path of a TOML scenario) as an SSP archive."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario, overrides or {})
    if scenario.system.signals:   # SSP 1.0 has no table sources: refuse rather than drop them
        raise ConfigurationError(
            f"{scenario.path}: signal tables ({', '.join(scenario.system.signals)}) cannot be "
            "exported to SSP; export the system without them and bind its inputs on import "
            "(esoservo run FILE.ssp --signal NAME=FILE.csv)")
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(scenario.path).stem) or "system"
    tree, extra, resources = ssd_document(scenario.system, scenario.settings,
                                          parameter_files, name)
    out_path = Path(out_path)
    _check_target(out_path, scenario)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(out_path, "wb") as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", _xml_bytes(tree))
        written = set()
        for inst, arc in resources.items():
            if arc not in written:
                z.write(scenario.system.instances[inst].fmu_path, arc)
                written.add(arc)
        for arc, data in extra.items():
            z.writestr(arc, data)
    return out_path


def _check_target(out_path: Path, scenario) -> None:
    """OutputError (one line) for an -o that is a folder, lies under a file, or is one of
    the files the archive is made from (the scenario, its FMUs)."""
    if out_path.is_dir():
        raise OutputError(f"-o {out_path} is a folder; give the .ssp file to write")
    check_folder(out_path.parent, "folder of -o")
    if not out_path.exists():
        return
    own = [scenario.path] + [spec.fmu_path for spec in scenario.system.instances.values()]
    for path in own:
        try:
            same = os.path.samefile(out_path, path)
        except OSError:
            continue
        if same:
            raise OutputError(f"-o {out_path} is {path}, one of the scenario's own files; "
                              "give a new file name")
