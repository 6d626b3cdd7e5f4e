"""esoservo.registry is the one list of our FMUs: every model package is in it, the builds,
the generated FMU scripts and the slaves name no model of their own, the FMU file names
come from it alone, it imports no FMI library, and every build writes its FMU with mode
0644 under umask 022."""
import ast
import importlib
import os
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from esoservo.base import paths
from esoservo import registry
from layout import module_files

PACKAGE = paths.PACKAGE
# the code that builds our FMUs or runs inside them for every model: it may know the models
# only through the registry (or, inside an FMU, through the INTERFACE the script gives it)
GENERIC = ("build/python_fmi2.py", "build/python_fmi3.py", "build/native.py", "fmi_layer/slave.py",
           "fmi_layer/slave3.py", "fmi_layer/table_logic.py", "build/wrapper.py",
           "build/ctables.py")


def _strings(path: Path, code_only: bool = False):
    """Every string constant of a Python file (f-string pieces included); code_only: not the
    docstrings and command-line help texts (documentation may give an example)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = set()
    if code_only:
        skip = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr)}
        skip |= {id(k.value) for n in ast.walk(tree) if isinstance(n, ast.Call)
                 for k in n.keywords if k.arg == "help"}
    return [node.value for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip]


def test_every_model_package_is_registered_under_its_model_name():
    packages = sorted(m.split(".")[1] for m in module_files() if m.count(".") == 2 and m.endswith(".interface"))
    assert packages == sorted(m.package for m in registry.MODELS.values())
    for name, model in registry.MODELS.items():
        interface = importlib.import_module(model.interface)
        assert interface.MODEL_NAME == name == model.name
        for package in model.packages:
            assert (paths.package_folder(package) / "__init__.py").is_file(), (name, package)
        for source in model.c_sources:
            assert registry.c_source(source).is_file(), (name, source)
        assert set(model.fmi_versions) <= set(registry.FMI_VERSIONS)


def test_no_model_package_writes_its_own_slave():
    """The slave class of each FMU is generated from the registry (build.fmu_script)."""
    for model in registry.MODELS.values():
        assert not (paths.package_folder(model.package) / "slave.py").exists(), model.package


@pytest.mark.parametrize("relative", GENERIC)
def test_the_builds_and_slaves_name_no_model(relative):
    """A new model touches its folder and the registry: the generic code spells no model
    name, model package or interface module of its own."""
    names = {m.name for m in registry.MODELS.values()} | {m.package for m in registry.MODELS.values()}
    found = [(s, n) for s in _strings(PACKAGE / relative, code_only=True) for n in names if n in s]
    assert not found, f"esoservo/{relative} names {found}; take them from esoservo.registry"


def test_the_fmi3_file_name_suffix_has_one_home():
    spelled = [m for m, p in module_files().items() if any(s.startswith("_fmi3") for s in _strings(p))]
    assert spelled == ["esoservo.registry"]


@pytest.mark.parametrize("name", sorted(registry.MODELS))
def test_fmu_file_names_parse_back(name):
    for version in registry.MODELS[name].fmi_versions:
        file_name = registry.fmu_file_name(name, version)
        assert registry.our_fmu_name(file_name) == (name, version)
    assert registry.fmu_file_name(name, 2) == f"{name}.fmu"
    assert registry.fmu_file_name(name, 3) == f"{name}_fmi3.fmu"
    for foreign in (f"{name}.fmux", f"{name}_fmi4.fmu", f"x{name}.fmu", f"{name}_fmi3_fmi3.fmu", name):
        assert registry.our_fmu_name(foreign) is None, foreign
    with pytest.raises(ValueError, match="not one of"):
        registry.fmu_file_name(name, 1)


def test_unknown_models_get_one_line_naming_ours():
    with pytest.raises(ValueError) as info:
        registry.model("DCMotr")
    assert "DCMotr" in str(info.value) and "Trajectory" in str(info.value)
    assert "\n" not in str(info.value)


def test_the_registry_and_the_native_build_import_no_python_fmu_builder():
    """The registry imports nothing of FMI; the native build path never imports pythonfmu or
    pythonfmu3 (a machine may have neither), through the registry or otherwise."""
    code = (
        "import sys\n"
        "import esoservo.registry\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('pythonfmu', 'pythonfmu3', 'fmpy')]\n"
        "assert not bad, bad\n"
        "class Refuse:\n"
        "    def find_spec(self, name, *args):\n"
        "        if name.split('.')[0] in ('pythonfmu', 'pythonfmu3'):\n"
        "            raise ImportError('no ' + name)\n"
        "sys.meta_path.insert(0, Refuse())\n"
        "from esoservo.build import native as build_native\n"
        "for name in esoservo.registry.MODELS:\n"
        "    for v in esoservo.registry.MODELS[name].fmi_versions:\n"
        "        assert build_native.native_path(name, v, '.').name == esoservo.registry.fmu_file_name(name, v)\n"
        "        build_native.native_sources(name, v)\n"
        "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]


def test_native_sources_are_the_layer_plus_the_registered_model_files():
    from esoservo.build import native as build_native
    from esoservo.build.wrapper import layer_files
    generated = {"eso_tables.h", "fmi_rules.h", "saved_layout.h", "model_values.h", "servo_parameters.h",
                 "controller_laws.h", "controller_dispatch.h"}
    for name, model in registry.MODELS.items():
        for version in model.fmi_versions:
            files = set(build_native.native_sources(name, version))
            own = {Path(f).name for f in model.c_sources}
            layer = set(layer_files(version, "physics"))
            assert own <= files and not own & layer
            assert files - own - generated == layer, (name, version, sorted(files - own - generated - layer))


def test_the_fmu_script_is_the_registered_slave_over_the_interface():
    from esoservo.build.python import fmu_script
    for name, model in registry.MODELS.items():
        for version in model.fmi_versions:
            module, cls = registry.SLAVE[version]
            text = fmu_script(model, "bundle_x", version, {"a": 1.0})
            tree = ast.parse(text)
            imports = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                       for a in n.names}
            assert (f"bundle_x.{module}", cls) in imports
            assert (f"bundle_x.{model.package}", "interface") in imports
            classes = [n for n in tree.body if isinstance(n, ast.ClassDef)]
            assert [c.name for c in classes] == [name]
            assert f"class {name}(Fmi{version}Slave):" in text   # what pythonfmu3's loader reads


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_every_build_writes_mode_0644_under_umask_022(tmp_path):
    """Python FMI 2 / FMI 3 builds (with and without the C wrapper) and native FMI 2 / 3."""
    from esoservo.build.python_fmi2 import build_fmu
    from esoservo.build.python_fmi3 import build_fmu3
    from esoservo.build.native import build_native_fmu
    name = "Trajectory"
    old = os.umask(0o022)
    try:
        built = [build_fmu(name, tmp_path / "py2", native=False),
                 build_fmu(name, tmp_path / "py2w", native=True),
                 build_fmu3(name, tmp_path / "py3", native=True),
                 build_native_fmu(name, 2, tmp_path / "native"),
                 build_native_fmu(name, 3, tmp_path / "native")]
    finally:
        os.umask(old)
    assert [p.name for p in built] == [registry.fmu_file_name(name, v) for v in (2, 2, 3, 2, 3)]
    for path in built:
        assert _mode(path) == 0o644, (path, oct(_mode(path)))
        with zipfile.ZipFile(path) as z:
            assert z.testzip() is None
