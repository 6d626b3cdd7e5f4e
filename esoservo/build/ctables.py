"""Write a C header with one FMU's variable table and the call / write rules of esoservo.fmi_layer.rules.

The one C FMI layer of our compiled FMUs (esoservo/fmi_layer/c: the native builds and the
Python builds' wrapper) includes such a header, fmi_rules.h, instead of restating any rule:
it is pure data.

    python -m esoservo.build.ctables esoservo.controller_fmu.interface --fmi 2 -o tables.h

What the header holds (prefix FMI_RULE_ / fmi_rule_; one header per compiled FMU):

* FMI_RULE_FMI_VERSION, FMI_RULE_MODEL_NAME, FMI_RULE_MAX_INTERNAL_STEPS, FMI_RULE_STEP_TIME_TOLERANCE,
  FMI_RULE_INT32_MIN / FMI_RULE_INT32_MAX;
* the states: enum FMI_RULE_INSTANTIATED ... FMI_RULE_FREED (= rules.STATES order), FMI_RULE_N_STATES,
  fmi_rule_state_names[], FMI_RULE_BIT(state);
* the calls: enum FMI_RULE_CALL_<function>, FMI_RULE_N_CALLS, fmi_rule_calls[] = {name, mask of the
  states where it is allowed, the text of those states, the state a successful call leads
  to or -1};
* the variables, indexed by value reference (fmi_rule_variables[vr].vr == vr): name, type
  (FMI_RULE_REAL, FMI_RULE_INTEGER, FMI_RULE_BOOLEAN, FMI_RULE_STRING), the FMI type name, causality, variability, start,
  min/max (has_min/has_max), unit, description, set_mask (states where it may be set) and
  set_rule, an index into fmi_rule_set_rules[][FMI_RULE_N_STATES] (NULL where allowed, else the rule
  of rules.may_set); fmi_rule_known_vrs[type] lists each type's value references for messages;
* the messages as printf formats, fields in the order of rules.CALL_REFUSED etc.:
  FMI_RULE_FMT_CALL_REFUSED (instance, function, state, allowed), FMI_RULE_FMT_SET_REFUSED
  (instance, name, causality, variability, state, rule), FMI_RULE_FMT_UNKNOWN_VR (instance,
  function, vr as %u, type, known); the instantiation lines FMI_RULE_FMT_NAME_EMPTY,
  FMI_RULE_FMT_NAME_NOT_UTF8, FMI_RULE_FMT_NOT_CO_SIMULATION, FMI_RULE_FMT_WRONG_TOKEN,
  FMI_RULE_FMT_NO_EVENT_MODE, FMI_RULE_FMT_REQUIRED_NULL and FMI_RULE_NAME_SHOWN_WHEN_UNUSABLE.

Value references: pythonfmu and pythonfmu3 number the variables in table order from 0;
FMI 3 builds append the independent variable `time` after the table. `fmi_version=3`
adds that row (a native build that numbers differently passes its own `value_references`).
`rows_from_model_description(xml)` reads the same rows from a built FMI 2.0 or 3.0
modelDescription.xml (what build/wrapper.py uses, so any pythonfmu / pythonfmu3 FMU can be
wrapped; for our FMUs it gives the same header as their interface's VARIABLES).
"""
from __future__ import annotations

import argparse
import importlib
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..fmi_layer import rules

TYPE_ENUM = {"Real": "FMI_RULE_REAL", "Integer": "FMI_RULE_INTEGER", "Boolean": "FMI_RULE_BOOLEAN", "String": "FMI_RULE_STRING"}
TYPES = tuple(TYPE_ENUM)
TYPE_NAME = {2: {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String"},
             3: {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}}


@dataclass(frozen=True)
class Row:
    """One variable as the C tables see it."""
    vr: int
    name: str
    type: str
    causality: str
    fmi_variability: str
    start: float
    minimum: float | None
    maximum: float | None
    unit: str
    description: str

    @property
    def variability(self):
        return self.fmi_variability


def rows(variables, fmi_version: int = 2, value_references=None) -> list[Row]:
    """The table's variables with their value references (see the module docstring)."""
    if variables and all(isinstance(v, Row) for v in variables):
        out = sorted(variables, key=lambda r: r.vr)
        if [r.vr for r in out] != list(range(len(out))):
            raise ValueError("value references must be 0 .. n-1, one per variable")
        return out
    out = []
    for index, var in enumerate(variables):
        vr = value_references[var.name] if value_references else index
        out.append(Row(vr, var.name, var.type, var.causality, var.fmi_variability, var.start,
                       var.minimum, var.maximum, var.unit, var.description))
    if fmi_version == 3 and not value_references:
        out.append(Row(len(out), "time", "Real", "independent", "continuous", 0.0, None, None,
                       "s", "simulation time"))
    out.sort(key=lambda r: r.vr)
    if [r.vr for r in out] != list(range(len(out))):
        raise ValueError("value references must be 0 .. n-1, one per variable")
    return out


FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


def rows_from_model_description(xml: bytes) -> list[Row]:
    """The variables of an FMI 2.0 or FMI 3.0 modelDescription.xml (any pythonfmu / pythonfmu3
    FMU) as Rows; FMI 3 types Float64 / Int32 / Boolean / String are Real / Integer / ..."""
    from xml.etree import ElementTree
    root = ElementTree.fromstring(xml)
    version = root.get("fmiVersion", "")
    if version.startswith("2"):
        elements = [(sv, sv[0], {"Enumeration": "Integer"}.get(sv[0].tag, sv[0].tag))
                    for sv in root.iter("ScalarVariable")]
    elif version.startswith("3"):
        variables = root.find("ModelVariables")
        elements = [(v, v, FMI3_TYPES.get(v.tag, v.tag)) for v in (variables if variables is not None else [])]
    else:
        raise ValueError(f"fmiVersion {version!r}: only FMI 2.0 and 3.0 model descriptions are read")
    out = []
    for sv, typed, kind in elements:
        if kind not in TYPE_ENUM:
            raise ValueError(f"{sv.get('name')}: unsupported type {typed.tag}")

        def number(key, default=None):
            value = typed.get(key)
            if value is None:
                return default
            if kind == "Boolean":
                return 1.0 if value in ("true", "1") else 0.0
            return float(value)

        out.append(Row(int(sv.get("valueReference")), sv.get("name"), kind,
                       sv.get("causality", "local"), sv.get("variability", "continuous"),
                       0.0 if kind == "String" else number("start", 0.0),
                       None if kind == "String" else number("min"),
                       None if kind == "String" else number("max"),
                       typed.get("unit", ""), sv.get("description", "")))
    return rows(out)


def c_string(text) -> str:
    """A C string literal of `text` (UTF-8; non-ASCII bytes as octal escapes)."""
    if text is None:
        return "NULL"
    out = []
    for byte in str(text).encode("utf-8"):
        ch = chr(byte)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= byte < 127 and ch != "?":     # '?' escaped: no trigraphs
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def c_double(value) -> str:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"non-finite number {value} in a variable table")
    return repr(value)


def c_format(template: str, numeric=(), conversions=None) -> str:
    """A rules message template ('{instance}: ...') as a printf format ('%s: ...'): a field
    is %s, %u if in `numeric`, its conversion in `conversions` (rules.C_CONVERSIONS), or its
    own format spec ({count:.6g} -> %.6g)."""
    conversions = conversions or {}
    escaped = template.replace("%", "%%")

    def field(m):
        name, spec = m.group(1), m.group(2)
        if spec:
            return "%" + spec
        if name in numeric:
            return "%u"
        return conversions.get(name, "%s")
    return re.sub(r"\{(\w+)(?::([^}]+))?\}", field, escaped)


def message_macros() -> list[str]:
    """#define FMI_RULE_FMT_<NAME> for every line of rules.C_MESSAGES."""
    return [f"#define FMI_RULE_FMT_{name} "
            f"{c_string(c_format(getattr(rules, name), conversions=rules.C_CONVERSIONS.get(name)))}"
            for name in rules.C_MESSAGES]


def _ranges(numbers) -> str:
    numbers = sorted(numbers)
    if not numbers:
        return "none"
    parts, start, prev = [], numbers[0], numbers[0]
    for n in numbers[1:] + [None]:
        if n is not None and n == prev + 1:
            prev = n
            continue
        parts.append(str(start) if start == prev else f"{start}-{prev}")
        if n is not None:
            start = prev = n
    return "value references " + ", ".join(parts)


def header(variables, fmi_version: int = 2, model_name: str = "", source: str = "",
           value_references=None) -> str:
    """The C header text for `variables` (an interface module's VARIABLES)."""
    if fmi_version not in rules.CALLS:
        raise ValueError(f"FMI version {fmi_version} is not one of {sorted(rules.CALLS)}")
    table = rows(variables, fmi_version, value_references)
    states = rules.STATES
    calls = rules.CALLS[fmi_version]
    transitions = rules.TRANSITIONS[fmi_version]

    def mask(allowed):
        return " | ".join(f"FMI_RULE_BIT(FMI_RULE_{s.upper()})" for s in allowed) or "0u"

    lines = [
        f"/* Generated by build/ctables.py from {source or 'a variable table'} "
        f"for FMI {fmi_version}.0 Co-Simulation.",
        " * Do not edit: change the table or fmi_layer/rules.py and regenerate. */",
        "#ifndef FMI_RULES_H",
        "#define FMI_RULES_H",
        "#include <stddef.h>",
        "",
        f"#define FMI_RULE_FMI_VERSION {fmi_version}",
        f"#define FMI_RULE_MODEL_NAME {c_string(model_name)}",
        f"#define FMI_RULE_MAX_INTERNAL_STEPS {rules.MAX_INTERNAL_STEPS}",
        f"#define FMI_RULE_STEP_TIME_TOLERANCE {rules.STEP_TIME_TOLERANCE!r}",
        f"#define FMI_RULE_INT32_MIN ({rules.INT32_MIN + 1} - 1)",
        f"#define FMI_RULE_INT32_MAX {rules.INT32_MAX}",
        "",
        "/* states (esoservo.fmi_layer.rules.STATES) */",
        "enum { " + ", ".join(f"FMI_RULE_{s.upper()}" for s in states) + ", FMI_RULE_N_STATES };",
        "#define FMI_RULE_BIT(state) (1u << (state))",
        "static const char *const fmi_rule_state_names[FMI_RULE_N_STATES] = {"
        + ", ".join(c_string(s) for s in states) + "};",
        "",
        "/* messages: printf formats of rules.C_MESSAGES (fields: rules.C_CONVERSIONS, else %s) */",
        *message_macros(),
        f"#define FMI_RULE_NAME_SHOWN_WHEN_UNUSABLE {c_string(rules.NAME_SHOWN_WHEN_UNUSABLE)}",
        "#define FMI_RULE_ONLY_CO_SIMULATION(function) "
        + " function ".join(c_string(part) for part in rules.ONLY_CO_SIMULATION.split("{function}")),
        f"#define FMI_RULE_STATUS_KINDS_PROVIDED "
        f"{c_string(', '.join(f'{k} ({f})' for f, k in rules.STATUS_KINDS.items()))}",
        "",
        f"/* calls: the states where each FMI {fmi_version}.0 CS function may be called */",
        "enum { " + ", ".join(f"FMI_RULE_CALL_{name}" for name in calls) + ", FMI_RULE_N_CALLS };",
        "typedef struct { const char *name; unsigned mask; const char *allowed; int next; } fmi_rule_call;",
        "static const fmi_rule_call fmi_rule_calls[FMI_RULE_N_CALLS] = {",
    ]
    for name, allowed in calls.items():
        nxt = transitions.get(name)
        lines.append(f"    {{{c_string(name)}, {mask(allowed)}, "
                     f"{c_string(rules.describe_states(allowed, name))}, "
                     f"{'FMI_RULE_' + nxt.upper() if nxt else -1}}},")
    lines += ["};", ""]

    # write rules: one row per distinct pattern over the states
    patterns: list[tuple] = []
    var_rule = []
    for row in table:
        pattern = tuple(rules.may_set(row, s) for s in states)
        if pattern not in patterns:
            patterns.append(pattern)
        var_rule.append(patterns.index(pattern))
    lines.append("/* rules.may_set: NULL where a write is allowed, else the rule */")
    lines.append(f"static const char *const fmi_rule_set_rules[{len(patterns)}][FMI_RULE_N_STATES] = {{")
    for pattern in patterns:
        lines.append("    {" + ", ".join(c_string(p) for p in pattern) + "},")
    lines += ["};", ""]

    names = TYPE_NAME[fmi_version]
    lines += [
        "enum { " + ", ".join(TYPE_ENUM.values()) + ", FMI_RULE_N_TYPES };",
        "static const char *const fmi_rule_type_names[FMI_RULE_N_TYPES] = {"
        + ", ".join(c_string(names[t]) for t in TYPES) + "};",
        "static const char *const fmi_rule_known_vrs[FMI_RULE_N_TYPES] = {"
        + ", ".join(c_string(_ranges([r.vr for r in table if r.type == t])) for t in TYPES) + "};",
        "typedef struct {",
        "    unsigned vr; const char *name; int type; const char *causality; const char *variability;",
        "    double start; int has_min; double min; int has_max; double max;",
        "    const char *unit; const char *description;",
        "    unsigned set_mask;   /* states where it may be set */",
        "    int set_rule;        /* row of fmi_rule_set_rules */",
        "} fmi_rule_variable;",
        f"#define FMI_RULE_N_VARIABLES {len(table)}",
        "/* the value reference of the independent variable (FMI 3 `time`), or -1 if none */",
        "#define FMI_RULE_VR_INDEPENDENT "
        + str(next((r.vr for r in table if r.causality == "independent"), -1)),
        "static const fmi_rule_variable fmi_rule_variables[FMI_RULE_N_VARIABLES] = {",
    ]
    for row, rule_index in zip(table, var_rule):
        settable = [s for s in states if rules.may_set(row, s) is None]
        lines.append(
            f"    {{{row.vr}, {c_string(row.name)}, {TYPE_ENUM[row.type]}, {c_string(row.causality)}, "
            f"{c_string(row.fmi_variability)}, {c_double(row.start if row.type != 'String' else 0.0)}, "
            f"{int(row.minimum is not None)}, {c_double(row.minimum or 0.0)}, "
            f"{int(row.maximum is not None)}, {c_double(row.maximum or 0.0)}, "
            f"{c_string(row.unit)}, {c_string(row.description)}, {mask(settable)}, {rule_index}}},")
    lines += ["};", ""]

    # what the core checks against the table (fmu_core.c): the parameters and inputs at the
    # end of initialization and in a restored state, the inputs before a step, the Real
    # outputs after it; what the FMU computes (never set), which a backend may cache
    def vr_list(name, vrs, comment):
        return [f"/* {comment} */", f"#define FMI_RULE_N_{name.upper()} {len(vrs)}",
                f"static const unsigned fmi_rule_{name}[{len(vrs)} + 1] = {{"
                + ", ".join(str(v) for v in [*vrs, 0]) + "};"]

    def checked(row):
        return row.type == "Real" or row.minimum is not None or row.maximum is not None
    lines += vr_list("checked_parameters", [r.vr for r in table if r.causality == "parameter" and checked(r)],
                     "parameters that are Real or declare a bound, in table order")
    lines += vr_list("checked_inputs", [r.vr for r in table if r.causality == "input" and checked(r)],
                     "inputs that are Real or declare a bound, in table order")
    lines += vr_list("real_outputs", [r.vr for r in table if r.causality == "output" and r.type == "Real"],
                     "Real outputs: finite after every step")
    for t in TYPES[:3]:
        lines += vr_list(f"computed_{t.lower()}s",
                         [r.vr for r in table if r.type == t and r.causality != "independent"
                          and not any(rules.may_set(r, s) is None for s in states)],
                         f"{t} variables the FMU computes (never set)")
        lines += vr_list(f"all_{t.lower()}s",
                         [r.vr for r in table if r.type == t and r.causality != "independent"],
                         f"every {t} variable but the independent one")
    lines += ["", "#endif /* FMI_RULES_H */", ""]
    return "\n".join(lines)


def write_header(path, interface, fmi_version: int = 2, value_references=None) -> Path:
    """Write the header of `interface` (a module or its dotted name) to `path`, atomically."""
    if isinstance(interface, str):
        interface = importlib.import_module(interface)
    text = header(interface.VARIABLES, fmi_version, getattr(interface, "MODEL_NAME", ""),
                  interface.__name__, value_references)
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".part")
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(text)
    os.replace(tmp, path)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("interface", help="module with VARIABLES, e.g. esoservo.controller_fmu.interface")
    parser.add_argument("--fmi", type=int, choices=sorted(rules.CALLS), default=2)
    parser.add_argument("-o", "--output", required=True)
    args = parser.parse_args(argv)
    write_header(args.output, args.interface, args.fmi)
    return 0


if __name__ == "__main__":
    sys.exit(main())
