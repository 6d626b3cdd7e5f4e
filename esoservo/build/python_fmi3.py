"""Build our FMUs as FMI 3.0 Co-Simulation with pythonfmu3, beside the FMI 2 build.

Same physics modules, same interface modules and variable tables as
`esoservo.build`, whose helpers this reuses; the FMI 3 slave is
`esoservo.fmi_layer.slave3.TableSlave3`. The FMUs are written as `<Model>_fmi3.fmu`.

pythonfmu3 0.3.4 writes units, the DefaultExperiment, <Output> and
<InitialUnknown> from what the slave registers; `complete_model_description3`
adds what it cannot express: min/max, start values with 17 significant
digits (it writes 16, which does not round-trip every double), and checks that
every table variable is there with its unit and description.

Module names: pythonfmu and pythonfmu3 both import an FMU's script by module
name into the one interpreter of the host process, so an FMI 2 and an FMI 3
FMU whose modules share a name would run whichever was imported first. The
FMI 3 build bundles under `esoservo3_<model>_<hash>`, a name the FMI 2 build
(`esoservo_<model>_<hash>`) never uses, with the hash over the sources, the
defaults, the build code (this file and `esoservo.build`, whose helpers write
the bundle) and pythonfmu3's version.

`esoservo.fmi_layer.slave3` imports pythonfmu3 only (the state machine it shares with
the FMI 2 slave is `esoservo.fmi_layer.table_logic`), so the FMU carries pythonfmu3,
which its builder embeds, and nothing of pythonfmu. The bundle's __init__ needs
no SCRIPT_GLOBALS (see `_KEEP_GLOBALS` in esoservo.build): pythonfmu3 0.3.4's
instantiation imports the script with PyImport_ImportModule and releases only
the references it owns.
"""
from __future__ import annotations

import tempfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pythonfmu3
from pythonfmu3 import FmuBuilder as Fmu3Builder

from esoservo.build import python_fmi2 as build
from esoservo.base import paths
from esoservo import registry
from esoservo.build.python_fmi2 import (bundle_name, rewrite_model_description, source_and_defaults,
                            package_sources, write_bundle, fmu_script, install_fmu)
from esoservo.fmi_layer.variables import UNITS

_TYPE_TAGS = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def fmu3_path(model: str, dest_dir: Path | None = None) -> Path:
    return paths.fmu_dir(dest_dir) / registry.fmu_file_name(model, 3)


def build_fmu3(model: str, dest_dir: Path | None = None, defaults: dict | None = None,
               native: bool = True) -> Path:
    """Build one of our FMUs (a name of esoservo.registry.MODELS) as FMI 3.0 CS into dest_dir/<model>_fmi3.fmu;
    `defaults` overrides start values. The one C FMI layer (fmi_layer/c, FMI 3.0, forwarding
    backend) goes in front of pythonfmu3's library (a C compiler is needed: CompilerError without
    one); native=False leaves it out, for tests of the build itself only (no FMI rule applied)."""
    source, interface, defaults = source_and_defaults(model, defaults, 3)
    files = package_sources(source.packages)
    # the build code is hashed too: it writes the bundle and the FMU's script
    bundle = bundle_name("esoservo3", model, sorted(files.items()),
                          sorted(defaults.items()), Path(__file__).read_text(),
                          Path(build.__file__).read_text(), pythonfmu3.__version__)
    dest = fmu3_path(model, dest_dir)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="esoservo_build3_") as tmp:
        tmp = Path(tmp)
        bundled = write_bundle(tmp, bundle, files, "")
        script = tmp / f"{bundle}_slave.py"
        script.write_text(fmu_script(source, bundle, 3, defaults))
        built = Fmu3Builder.build_FMU(
            script, dest=tmp / "out", project_files=[bundled],
            # pythonfmu3 0.3.4 writes this one from an unrelated option's value; say it
            canHandleVariableCommunicationStepSize=True,
            canGetAndSetFMUState=True, canSerializeFMUState=True)
        # built is tmp/out/<model>.fmu: never written where the FMI 2 <model>.fmu lives;
        # completed there, then put in place at once (esoservo.build.install_fmu)
        rewrite_model_description(built, lambda xml: complete_model_description3(
            xml, interface, defaults))
        if native:
            build.make_native_loadable(built, interface)
        return install_fmu(built, dest)


def build_all3(dest_dir: Path | None = None, native: bool = True) -> list[Path]:
    return [build_fmu3(model, dest_dir, native=native) for model, source in registry.MODELS.items()
            if 3 in source.fmi_versions]


# ---- model description ---------------------------------------------------------------
def complete_model_description3(xml: bytes, interface, defaults: dict | None = None) -> bytes:
    root = ET.fromstring(xml)
    defaults = defaults or {}
    table = {v.name: v for v in interface.VARIABLES}
    root.set("description", interface.DESCRIPTION)

    units = root.find("UnitDefinitions")
    defined = {u.get("name") for u in units.findall("Unit")} if units is not None else set()
    needed = {v.unit for v in interface.VARIABLES if v.type == "Real"}
    if needed - defined:
        raise RuntimeError(f"pythonfmu3 left out the units {sorted(needed - defined)}")
    for unit in units.findall("Unit"):
        base = unit.find("BaseUnit")
        if {k: int(e) for k, e in base.attrib.items()} != UNITS[unit.get("name")]:
            raise RuntimeError(f"unit {unit.get('name')}: BaseUnit {base.attrib} is not "
                               f"{UNITS[unit.get('name')]}")
    experiment = root.find("DefaultExperiment")
    experiment.set("stepSize", repr(interface.DEFAULT_STEP))

    seen = set()
    for element in root.find("ModelVariables"):
        name = element.get("name")
        if name not in table:
            continue     # the independent variable
        var = table[name]
        seen.add(name)
        if element.tag != _TYPE_TAGS[var.type]:
            raise RuntimeError(f"{name}: written as {element.tag}, the table says {var.type}")
        element.set("description", var.description)
        if var.type == "Real":
            element.set("unit", var.unit)
            if element.get("start") is not None:
                element.set("start", repr(float(defaults.get(name, var.start))))
        if var.type in ("Real", "Integer"):
            if var.minimum is not None:
                element.set("min", repr(var.minimum) if var.type == "Real" else str(int(var.minimum)))
            if var.maximum is not None:
                element.set("max", repr(var.maximum) if var.type == "Real" else str(int(var.maximum)))
    missing = sorted(set(table) - seen)
    if missing:
        raise RuntimeError(f"pythonfmu3 left out the variables {missing}")
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)
