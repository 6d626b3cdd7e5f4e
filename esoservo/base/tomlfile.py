"""The one reader of every TOML file esoservo reads (scenarios, studies, motor files): the
file's table, or TomlFileError of one line saying what is wrong and what is accepted.

tomllib parses arrays and inline tables recursively, so a valid document nested some thousand
levels deep ends in RecursionError; dotted keys and [a.b.c...] headers build tables of any depth
without recursing, which our own readers (extends merging, key checks) would then recurse
into. Neither is a file anyone writes: nesting deeper than MAX_DEPTH is refused here, before
any reader sees the document."""
from __future__ import annotations

import tomllib

MAX_DEPTH = 64   # levels of tables and arrays in one document (ours use at most 4)


class TomlFileError(ValueError):
    """A TOML file that cannot be read as a table: one line, without the file's name (the
    caller says which file, in its own error type)."""


def depth(value) -> int:
    """Levels of tables and arrays in `value` (a scalar: 0), counted without recursion."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, level = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is None:
            continue
        deepest = max(deepest, level)
        if level > MAX_DEPTH:     # enough to refuse: no need to walk the rest
            return level
        stack.extend((child, level + 1) for child in children)
    return deepest


def parse_toml(data: bytes | str) -> dict:
    """The table of a TOML document given as bytes (must be UTF-8) or text."""
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError as e:
            raise TomlFileError(f"not UTF-8 text (byte {e.start}); TOML files are UTF-8") from None
    too_deep = (f"nested deeper than {MAX_DEPTH} levels of tables and arrays; accepted: at most "
                f"{MAX_DEPTH}")
    try:
        doc = tomllib.loads(data)
    except tomllib.TOMLDecodeError as e:
        raise TomlFileError(f"not valid TOML: {e}") from None
    except RecursionError:
        raise TomlFileError(too_deep) from None
    if depth(doc) > MAX_DEPTH:
        raise TomlFileError(too_deep)
    return doc


def read_toml(path) -> dict:
    """The table of the TOML file `path`. FileNotFoundError passes (each caller names what it
    looked for); any other OSError, bad UTF-8, bad TOML or too deep: TomlFileError."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except FileNotFoundError:
        raise
    except IsADirectoryError:
        raise TomlFileError("is a folder, not a TOML file") from None
    except OSError as e:
        raise TomlFileError(f"cannot be read: {e.strerror or e}") from None
    return parse_toml(data)
