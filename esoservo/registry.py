"""Our FMUs, listed once: every build (esoservo.build, esoservo.build3, esoservo.build_native),
the FMU scripts they generate, the C tables and the file names of the built FMUs come from here.

A model is one subpackage esoservo/<package>/ holding its physics and interface.py (VARIABLES,
MODEL_NAME, DESCRIPTION, DEFAULT_STEP and the hooks esoservo.fmu_support.table_logic calls:
check, create, advance, outputs, internal_steps, SAVED / save / load), plus the C port of that
physics in esoservo/native/models/ for the Python-free builds. The FMI slaves are not written
per model: the builds generate each FMU's script from `Model.interface` over the one FMI 2.0 /
FMI 3.0 slave of `SLAVE`, and the C tables from the same VARIABLES.

A new model or law therefore touches only its own folder and this list:
  * esoservo/<package>/interface.py and its physics, importing our other subpackages relatively
    (`from ..servo.model import X`; the FMU carries them under its bundle name, and the build
    refuses an absolute `esoservo` import);
  * for the native builds, its C port esoservo/native/models/<name>*.c / .h (the model part
    declared by esoservo/native/src/model.h), named in `c_sources`;
  * one `Model(...)` line in MODELS below.
A new law of the controller is a change inside esoservo/controller_fmu (laws.py, interface.py)
and its C port (native/models/esocontroller*.c); nothing here changes unless its Python code
needs another of our subpackages (`uses`) or its C port another file (`c_sources`).

Imports nothing but the standard library: the native builds (no pythonfmu), the master and the
CLI read it, and no code carried inside an FMU does (that code imports only relatively).
"""
from __future__ import annotations

from dataclasses import dataclass

FMI_VERSIONS = (2, 3)
# the file name of a built FMU: <model><SUFFIX[version]>.fmu, the same for the Python and the
# native builds (those go to a native/ folder beside the Python builds)
SUFFIX = {2: "", 3: "_fmi3"}
# the slave class every Python build of an FMI version runs (a module of the bundle, its class)
SLAVE = {2: ("fmu_support.slave", "TableSlave"), 3: ("fmu_support.slave3", "TableSlave3")}
# the subpackage every FMU's Python code needs: the table-driven FMI slaves and their rules
SUPPORT = "fmu_support"
# the C port of esoservo.servo (the motor model both motor-side FMUs share; with the generated
# servo_parameters.h), a model file like the others
SERVO_C = ("models/servo_model.c", "models/servo_model.h")


@dataclass(frozen=True)
class Model:
    name: str              # the FMU's modelName / modelIdentifier (= interface.MODEL_NAME)
    package: str           # esoservo.<package>: interface.py and the physics
    c_sources: tuple       # files under esoservo/native/ of the model's own C port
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
          SERVO_C + ("models/dcmotor.c", "models/dcmotor.h", "models/dcmotor_model.c")),
    Model("ESOController", "controller_fmu",
          SERVO_C + ("models/esocontroller.c", "models/esocontroller.h", "models/esocontroller_model.c")),
    Model("Trajectory", "trajectory_fmu",
          ("models/trajectory.c", "models/trajectory.h", "models/trajectory_model.c")),
)}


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
