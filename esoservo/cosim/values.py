"""Values of FMU variables: their Python class by FMI type, and the checks every value given
to a variable passes (scenario files, --set overrides, SSP bindings, study factors).

Works on fmpy's ModelVariable objects (type, min, max, causality, variability, initial) and
imports nothing of fmpy: the checkers of scenarios and studies do not load it for this.
"""

import math

from .errors import ConfigurationError

# Python value class of each FMI type: connections need equal classes.
_FLOAT = {"Real", "Float64", "Float32"}
_BOOL = {"Boolean"}
_STR = {"String"}


def value_class(fmi_type):
    """'float', 'int', 'bool' or 'str' for an FMI 2/3 type name."""
    if fmi_type in _FLOAT:
        return "float"
    if fmi_type in _BOOL:
        return "bool"
    if fmi_type in _STR:
        return "str"
    return "int"


_ACCEPTED = {"float": "a number (float or int)", "int": "an integer",
             "bool": "a boolean (true/false)", "str": "a string"}

# the values each FMI integer type holds (FMI 2.0 Integer and Enumeration: fmi2Integer,
# 32-bit; FMI 3.0 by name). An FMI 3 Enumeration is an Int64 but is given the 32-bit
# range too: a variable does not say its FMI version, and no enumeration needs more.
_INT_RANGES = {
    "Integer": (-2**31, 2**31 - 1), "Enumeration": (-2**31, 2**31 - 1),
    "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1),
    "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
    "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1),
}


def accepted_range(variable):
    """(low, high) a number given to `variable` must lie in: its FMI type's range (integers)
    narrowed by the min/max its model description declares; None where unbounded."""
    cls = value_class(variable.type)
    if cls not in ("int", "float"):
        return None, None
    convert = int if cls == "int" else float
    low, high = _INT_RANGES.get(variable.type, (None, None)) if cls == "int" else (None, None)
    for attr, pick in (("min", max), ("max", min)):
        text = getattr(variable, attr, None)
        if text is None or text == "":
            continue
        try:
            bound = convert(float(text)) if cls == "int" else convert(text)
        except (TypeError, ValueError, OverflowError):
            continue   # an unreadable bound is fmpy's validation's business, not ours
        current = low if attr == "min" else high
        bound = bound if current is None else pick(current, bound)
        if attr == "min":
            low = bound
        else:
            high = bound
    return low, high


def _range_text(low, high):
    if low is not None and high is not None:
        return f"[{low}, {high}]"
    return f">= {low}" if low is not None else f"<= {high}"


def _short(value):
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} characters)"


def coerce(variable, value, where):
    """Check a Python value against the variable's FMI type and declared min/max (a real
    value must also be finite, declared bounds or not); return it converted.

    `where` names the variable in the error, e.g. "plant.m". Every value a scenario,
    a --set override or an SSP parameter binding gives passes through here.
    """
    cls = value_class(variable.type)
    given = value
    ok = False
    if cls == "float":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok:
            try:
                value = float(value)
            except OverflowError:
                raise ConfigurationError(
                    f"{where}: {variable.type} variable needs a number of double range "
                    f"(|x| <= 1.8e308), got {_short(value)}") from None
            if not math.isfinite(value):
                # FMI's Real (IEEE 754 double) holds inf and nan, and a variable without
                # min/max may take any double; refusing them here is our rule (no model of
                # ours has a meaning for them, and a nan only fails later, at initialization)
                low, high = accepted_range(variable)
                bounds = ("" if low is None and high is None else
                          f" in {_range_text(low, high)}" if low is not None and high is not None
                          else f" {_range_text(low, high)}")
                raise ConfigurationError(
                    f"{where}: {_short(given)} is not a finite number; accepted: a finite number"
                    f"{bounds} (esoservo refuses inf and nan for every {variable.type} variable)")
    elif cls == "int":
        ok = isinstance(value, int) and not isinstance(value, bool)
        if isinstance(value, float) and value.is_integer():
            ok, value = True, int(value)
    elif cls == "bool":
        ok = isinstance(value, bool) or (isinstance(value, int) and value in (0, 1))
        value = bool(value) if ok else value
    else:
        ok = isinstance(value, str)
    if not ok:
        accepted = _ACCEPTED[cls]
        if cls == "int":
            accepted += " in " + _range_text(*accepted_range(variable))
        raise ConfigurationError(
            f"{where}: {variable.type} variable needs {accepted}, "
            f"got {type(value).__name__} {_short(value)}")
    low, high = accepted_range(variable)
    if (low is not None and not value >= low) or (high is not None and not value <= high):
        declared = " (its type and declared min/max)" if cls == "int" else " (its declared min/max)"
        raise ConfigurationError(
            f"{where}: {_short(given)} is outside the accepted range{declared} of this "
            f"{variable.type} variable: {_range_text(low, high)}")
    return value


def parse_value(variable, text, where):
    """Convert a command-line string to the variable's FMI type (checked by coerce)."""
    cls = value_class(variable.type)
    try:
        if cls == "float":
            value = float(text)
        elif cls == "int":
            value = int(text)
        elif cls == "bool":
            low = text.strip().lower()
            if low in ("1", "true", "yes", "on"):
                value = True
            elif low in ("0", "false", "no", "off"):
                value = False
            else:
                raise ValueError(text)
        else:
            value = text
    except ValueError:
        accepted = _ACCEPTED[cls]
        if cls == "int":
            accepted += " in " + _range_text(*accepted_range(variable))
        raise ConfigurationError(
            f"{where}: {variable.type} variable needs {accepted}, got {_short(text)}") from None
    return coerce(variable, value, where)


def settable(variable):
    """Whether a parameter/start value may be set on this variable before initialization."""
    if variable.variability == "constant":
        return False
    if variable.causality in ("parameter", "input"):
        return True
    return variable.initial in ("exact", "approx") and variable.causality not in (
        "calculatedParameter", "independent", "output")
