"""A small TOML writer: the subset a scenario file uses, written the same way every time.

No TOML writer is a dependency of the project, and a scenario needs little:
bare keys, booleans, integers, finite floats, basic strings, (nested) arrays
of those, tables (``[path]``) and arrays of tables (``[[vehicles]]``), and
comments.  Output is deterministic: keys in the order given, floats as
Python's shortest ``repr`` (which TOML reads back to the same double), one
space round ``=``, a blank line before every header.  What TOML cannot hold
(NaN, infinities, a key that is not bare, a control character in a comment)
is an :class:`~bridge.errors.InputError`, never a file that will not load.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from bridge.errors import InputError

__all__ = ["TomlTable", "TomlValue", "toml_document", "toml_value"]

TomlValue = bool | int | float | str | Sequence["TomlValue"]
"""What a key may hold here: a scalar or an array of values (arrays of tables are :class:`TomlTable` s)."""

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


@dataclass(frozen=True)
class TomlTable:
    """One table of a document: ``[name]``, ``[[name]]`` with ``array``, or the top level with ``name`` None.

    ``comment`` lines go above the header (each written as ``# line``).
    """

    name: str | None
    items: tuple[tuple[str, TomlValue], ...]
    array: bool = False
    comment: tuple[str, ...] = ()


def _string(text: str) -> str:
    out = []
    for ch in text:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(value: TomlValue) -> str:
    """``value`` as TOML source: ``true``, ``3``, ``1.5``, ``"text"``, ``[1.0, 2.0]``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(f"TOML value: expected a finite float, got {value!r}")
        text = repr(value + 0.0)  # no negative zero
        return text if any(c in text for c in ".e") else text + ".0"
    if isinstance(value, str):
        return _string(value)
    return "[" + ", ".join(toml_value(v) for v in value) + "]"


def _key(key: str) -> str:
    if not _BARE_KEY.fullmatch(key):
        raise InputError(f"TOML key: expected a bare key (letters, digits, _ and -), got {key!r}")
    return key


def _comment(line: str) -> str:
    if any(ord(ch) < 0x20 or ord(ch) == 0x7F for ch in line):
        raise InputError(f"TOML comment: expected one line without control characters, got {line!r}")
    return f"# {line}".rstrip()


def toml_document(tables: Sequence[TomlTable]) -> str:
    """The tables as one TOML document, in order; a top-level table (name None) must come first."""
    lines: list[str] = []
    for i, table in enumerate(tables):
        if table.name is None and i > 0:
            raise InputError(f"TOML document: the top-level table must come first, got it at position {i}")
        if lines:
            lines.append("")
        lines.extend(_comment(c) for c in table.comment)
        if table.name is not None:
            name = ".".join(_key(part) for part in table.name.split("."))
            lines.append(f"[[{name}]]" if table.array else f"[{name}]")
        lines.extend(f"{_key(key)} = {toml_value(value)}" for key, value in table.items)
    return "\n".join(lines) + "\n"
