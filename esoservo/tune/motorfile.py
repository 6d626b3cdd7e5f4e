"""The motor file: what a datasheet and the application give (TOML, SI units, radians).

    [motor]     torque_constant N.m/A, resistance Ohm, inductance H (0), rotor_inertia kg.m2,
                viscous_friction N.m.s/rad (0), coulomb_friction N.m (0)
    [load]      inertia kg.m2 (0), torque N.m (0; constant, opposing positive motion)
    [drive]     voltage_limit V, sample_time s (optional: tune proposes one)
    [sensor]    counts_per_rev (optional: ideal position)
    [reference] shape "sine" (amplitude rad, frequency Hz) or "paper"
    [spec]      settling_time s, max_error rad, max_chatter V (optional)

`read_motor_file` reports every mistake at once (MotorFileError, one line each).

Example motors ship with the package (esoservo/tune/motors/, found by name from any folder:
`esoservo tune datasheet_motor`): the datasheet motor of issue 25 and the example of
docs/your_motor.md (issue 15). tune copies the motor file it read into its output folder
(motor.toml), so a shipped one can be edited from there.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from esoservo.base.tomlfile import TomlFileError, read_toml

SHIPPED_MOTORS = Path(__file__).resolve().parent / "motors"   # package data (pyproject.toml)


class MotorFileError(ValueError):
    """Every problem of a motor file, one line each (str(error) joins them with newlines)."""

    def __init__(self, path, problems: list[str]):
        self.problems = [f"{path}: {p}" for p in problems]
        super().__init__("\n".join(self.problems))


# section: {key: (unit, required, default, kind)}; kind "pos" > 0, "nonneg" >= 0, "int", "str"
SCHEMA = {
    "motor": {
        "torque_constant": ("N.m/A", True, None, "pos"),
        "resistance": ("Ohm", True, None, "pos"),
        "inductance": ("H", False, 0.0, "nonneg"),
        "rotor_inertia": ("kg.m2", True, None, "pos"),
        "viscous_friction": ("N.m.s/rad", False, 0.0, "nonneg"),
        "coulomb_friction": ("N.m", False, 0.0, "nonneg"),
    },
    "load": {
        "inertia": ("kg.m2", False, 0.0, "nonneg"),
        "torque": ("N.m", False, 0.0, "real"),
    },
    "drive": {
        "voltage_limit": ("V", True, None, "pos"),
        "sample_time": ("s", False, None, "pos"),
    },
    "sensor": {
        "counts_per_rev": ("counts/rev", False, 0, "int"),
    },
    "reference": {
        "shape": ("", False, "sine", "str"),
        "amplitude": ("rad", False, 1.0, "real"),
        "frequency": ("Hz", False, 1.0, "pos"),
    },
    "spec": {
        "settling_time": ("s", True, None, "pos"),
        "max_error": ("rad", True, None, "pos"),
        "max_chatter": ("V", False, None, "pos"),
    },
}
REQUIRED_SECTIONS = ("motor", "drive", "spec")
SHAPES = ("sine", "paper")


@dataclass(frozen=True)
class MotorFile:
    """A checked motor file, SI units (see the module's docstring for each field's unit)."""
    path: str
    torque_constant: float      # N.m/A
    resistance: float           # Ohm
    inductance: float           # H
    rotor_inertia: float        # kg.m2
    viscous_friction: float     # N.m.s/rad
    coulomb_friction: float     # N.m
    load_inertia: float         # kg.m2
    load_torque: float          # N.m
    voltage_limit: float        # V
    sample_time: float | None   # s
    counts_per_rev: int         # 0 = ideal position
    shape: str                  # "sine" or "paper"
    amplitude: float            # rad
    frequency: float            # Hz
    settling_time: float        # s
    max_error: float            # rad
    max_chatter: float | None   # V
    disturbance: float = 0.0    # N.m, extra constant disturbance (the paper's case 1); not in a file

    @property
    def quantum(self) -> float:
        """One encoder count in rad (0 for an ideal sensor)."""
        return 2.0 * math.pi / self.counts_per_rev if self.counts_per_rev else 0.0


# MotorFile field of each (section, key); the others are named like the key
_FIELD = {("load", "inertia"): "load_inertia", ("load", "torque"): "load_torque"}


def _value(section, key, raw, unit, kind, fail):
    where = f"[{section}] {key}"
    u = f" {unit}" if unit else ""
    if kind == "str":
        if raw not in SHAPES:
            fail(f"{where} = {raw!r}: accepted {' or '.join(map(repr, SHAPES))}")
        return raw
    if kind == "int":
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < 0:
            fail(f"{where} = {raw!r}: needs a whole number of counts per revolution >= 0 "
                 f"(0 or absent: ideal position)")
        return raw
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        fail(f"{where} = {raw!r}: needs a number in{u or ' (no unit)'}")
        return None
    value = float(raw)
    if not math.isfinite(value):
        fail(f"{where} = {raw}{u}: must be finite")
    elif kind == "pos" and not value > 0.0:
        fail(f"{where} = {raw}{u}: must be > 0{u}")
    elif kind == "nonneg" and value < 0.0:
        fail(f"{where} = {raw}{u}: must be >= 0{u}")
    return value


def shipped_motors() -> list[Path]:
    """The example motor files shipped with the package, sorted by name."""
    return sorted(SHIPPED_MOTORS.glob("*.toml"))


def find_motor(path) -> Path:
    """`path` if it exists, else the shipped example motor it names (`datasheet_motor` or
    `datasheet_motor.toml`, a bare name only); else `path` itself (read_motor_file reports it
    missing, naming the shipped ones)."""
    path = Path(path)
    if path.exists() or len(path.parts) != 1:
        return path
    candidate = SHIPPED_MOTORS / (path.name if path.suffix == ".toml" else path.name + ".toml")
    return candidate if candidate.is_file() else path


def read_motor_file(path) -> MotorFile:
    """The checked MotorFile of `path`; MotorFileError with every problem otherwise."""
    problems: list[str] = []
    try:
        doc = read_toml(path)
    except FileNotFoundError:
        names = ", ".join(p.stem for p in shipped_motors())
        raise MotorFileError(path, [f"motor file not found; the shipped example motors (by name, "
                                    f"from any folder): {names}"]) from None
    except TomlFileError as e:
        raise MotorFileError(path, [str(e)]) from None
    for section in doc:
        if section not in SCHEMA:
            problems.append(f"unknown section [{section}]; accepted: "
                            f"{', '.join('[' + s + ']' for s in SCHEMA)}")
    values = {}
    for section, keys in SCHEMA.items():
        table = doc.get(section, {})
        if not isinstance(table, dict):
            problems.append(f"{section} must be a table [{section}]")
            table = {}
        if section in REQUIRED_SECTIONS and section not in doc:
            problems.append(f"missing section [{section}] (with {', '.join(k for k, s in keys.items() if s[1])})")
            table = None
        for key in (table or {}):
            if key not in keys:
                problems.append(f"[{section}] unknown key {key!r}; accepted: {', '.join(keys)}")
        for key, (unit, required, default, kind) in keys.items():
            name = _FIELD.get((section, key), key)
            if table is None:
                values[name] = default
                continue
            if key not in table:
                if required:
                    problems.append(f"[{section}] {key} missing ({unit})")
                values[name] = default
                continue
            values[name] = _value(section, key, table[key], unit, kind, problems.append)
    if not problems:
        if values["shape"] == "paper" and "reference" in doc and \
                {"amplitude", "frequency"} & set(doc["reference"]):
            problems.append("[reference] amplitude and frequency belong to shape \"sine\"; "
                            "shape \"paper\" is atan(sin t)*(1 - exp(-0.01 t^3)) rad")
    if problems:
        raise MotorFileError(path, problems)
    known = {f.name for f in fields(MotorFile)}
    return MotorFile(path=str(path), **{k: v for k, v in values.items() if k in known})
