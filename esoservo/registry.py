"""Our FMUs, listed once: every build (esoservo.build.python, esoservo.build.native),
the FMU scripts they generate, the C tables and the file names of the built FMUs come from here.

A model is one folder at the repository's top level, <package>/ (installed as esoservo.<package>
by pyproject.toml's package-dir), holding its physics, interface.py (VARIABLES, MODEL_NAME,
DESCRIPTION, DEFAULT_STEP and the hooks esoservo.fmi_layer.table_logic calls: check, create,
advance, outputs, internal_steps, SAVED / save / load) and c/, the C port of that physics for the
Python-free builds. The FMI slaves are not written
per model: the builds generate each FMU's script from `Model.interface` over the one FMI 2.0 /
FMI 3.0 slave of `SLAVE`, and the C tables from the same VARIABLES.

A new model therefore touches only its own folder, this list and pyproject.toml:
  * <package>/interface.py and its physics, importing our other subpackages relatively
    (`from ..servo.model import X`; the FMU carries them under its bundle name, and the build
    refuses an absolute `esoservo` import);
  * for the native builds, its C port <package>/c/<name>*.c / .h (the model part declared by
    esoservo/fmi_layer/c/model.h), named in `c_sources` as "<package>/<file>";
  * one `Model(...)` line in MODELS below;
  * in pyproject.toml, its line in package-dir and in packages, and its c/ files in package-data
    (tests/test_layout.py checks both against this list).
A new law of the controller is a change inside controller_fmu/ (its module in laws/, its line in
laws.LAWS, its C file in c/, taken up by the controller's c_sources below) and its tune object
(esoservo/tune/laws/); nothing here changes.

Imports nothing but the standard library and esoservo.base.paths: the native builds (no pythonfmu), the master and the
CLI read it, and no code carried inside an FMU does (that code imports only relatively).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from esoservo.base.paths import package_folder

FMI_VERSIONS = (2, 3)
# the file name of a built FMU: <model><SUFFIX[version]>.fmu, the same for the Python and the
# native builds (those go to a native/ folder beside the Python builds)
SUFFIX = {2: "", 3: "_fmi3"}
# the slave class every Python build of an FMI version runs (a module of the bundle, its class)
SLAVE = {2: ("fmi_layer.slave", "TableSlave"), 3: ("fmi_layer.slave3", "TableSlave3")}
# the subpackage every FMU's Python code needs: the table-driven FMI slaves and their rules
SUPPORT = "fmi_layer"
# the C port of esoservo.servo (the motor model both motor-side FMUs share; with the generated
# servo_parameters.h), a model file like the others
SERVO_C = ("servo/servo_model.c", "servo/servo_model.h")


@dataclass(frozen=True)
class Model:
    name: str              # the FMU's modelName / modelIdentifier (= interface.MODEL_NAME)
    package: str           # esoservo.<package>: interface.py and the physics
    c_sources: tuple       # its C port: "<package>/<file>", the file in that package's c/ folder
    uses: tuple = ("servo",)            # our other subpackages its Python code imports
    fmi_versions: tuple = FMI_VERSIONS  # the FMI versions it is built for

    @property
    def interface(self) -> str:
        """The interface module (VARIABLES, MODEL_NAME, ...), as an absolute name."""
        return f"esoservo.{self.package}.interface"

    @property
    def packages(self) -> tuple:
        """Our subpackages the FMU's Python code needs (carried inside the Python builds)."""
        return (SUPPORT, *self.uses, self.package)


MODELS = {m.name: m for m in (
    Model("DCMotor", "plant_fmu",
          SERVO_C + ("plant_fmu/dcmotor.c", "plant_fmu/dcmotor.h", "plant_fmu/dcmotor_model.c")),
    # the controller's C port is every file of controller_fmu/c/: the sampled controller
    # (esocontroller*) and one file per law (controller_fmu/laws.LAWS), so a new law adds a file
    Model("ESOController", "controller_fmu",
          SERVO_C + tuple(f"controller_fmu/{f.name}"
                          for f in sorted((package_folder("controller_fmu") / "c").iterdir())
                          if f.suffix in (".c", ".h"))),
    Model("Trajectory", "trajectory_fmu",
          ("trajectory_fmu/trajectory.c", "trajectory_fmu/trajectory.h", "trajectory_fmu/trajectory_model.c")),
)}


def c_source(entry: str) -> Path:
    """The file of a `c_sources` entry "<package>/<file>": <package folder>/c/<file>."""
    package, _, name = entry.partition("/")
    return package_folder(package) / "c" / name


def model(name: str) -> Model:
    """The registered model `name`; ValueError naming the models otherwise."""
    if name not in MODELS:
        raise ValueError(f"unknown FMU {name!r}; we build {sorted(MODELS)}")
    return MODELS[name]


def check_fmi_version(fmi_version: int) -> int:
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"FMI version {fmi_version!r} is not one of {list(FMI_VERSIONS)}")
    return fmi_version


def fmu_file_name(name: str, fmi_version: int = 2) -> str:
    """Model.fmu (FMI 2.0) or Model_fmi3.fmu (FMI 3.0), as every build names them."""
    return f"{name}{SUFFIX[check_fmi_version(fmi_version)]}.fmu"


def our_fmu_name(file_name: str) -> tuple[str, int] | None:
    """(model, FMI version) when `file_name` is the file name of one of our FMUs (see
    fmu_file_name), else None."""
    if not file_name.endswith(".fmu"):
        return None
    stem = file_name[:-len(".fmu")]
    for version in sorted(FMI_VERSIONS, key=lambda v: -len(SUFFIX[v])):   # longest suffix first
        if SUFFIX[version] and not stem.endswith(SUFFIX[version]):
            continue
        name = stem[:len(stem) - len(SUFFIX[version])]
        if name in MODELS and version in MODELS[name].fmi_versions:
            return name, version
    return None
