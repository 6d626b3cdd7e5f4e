"""A motor file given as a dict: written as TOML (atomically) into the tune's output folder,
so that tune reads it with every check of a file and tuning.json names a file that exists."""
from __future__ import annotations

import json
import math
import numbers
from pathlib import Path

MOTOR_FILE = "motor.toml"   # the dict's file in the output folder


def motor_path(motor, out: Path, error) -> Path:
    """The motor file's path: `motor` itself (a path), or out/motor.toml written from the dict
    {section: {key: value}}; error(text) is raised for a dict that is no such table."""
    if not isinstance(motor, dict):
        return Path(motor)
    from esoservo.base.files import atomic_write
    lines = ["# written by esoservo.api.tune from a dict (units: docs/your_motor.md)"]
    for section, table in motor.items():
        if not isinstance(section, str) or not isinstance(table, dict):
            raise error(f"motor[{section!r}] = {str(table)[:40]!r}: accepted: a table "
                        "{key: value}, e.g. motor[\"motor\"] = {\"resistance\": 1.9}")
        lines.append(f"[{section}]")
        for key, value in table.items():
            lines.append(f"{key} = {_toml_value(value, f'motor[{section!r}][{key!r}]', error)}")
    out.mkdir(parents=True, exist_ok=True)
    path = out / MOTOR_FILE
    atomic_write(path, ("\n".join(lines) + "\n").encode())
    return path


def _toml_value(value, where: str, error) -> str:
    """A TOML scalar: a number (a float's shortest exact text), a bool or a string (JSON's
    escapes are TOML's for a basic string)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        value = float(value)
        if not math.isfinite(value):
            return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    raise error(f"{where} = {str(value)[:40]!r}: accepted: a number, a bool or a string")
