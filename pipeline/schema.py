"""A small declarative validator for TOML tables: one clear error line per mistake.

Each table is described by a mapping ``key -> Field``.  :func:`check_table` rejects unknown keys
(with a did-you-mean hint), missing required keys, wrong types and out-of-range values, raising
:class:`~pipeline.usererror.UserError` whose location is ``file: table.key``.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Mapping

from pipeline.usererror import UserError

_REQUIRED = object()


@dataclass(frozen=True)
class Field:
    """One key of a table: its type (``float``, ``int``, ``str``, ``bool``, ``list``, ``dict``),
    default (``REQUIRED`` if none), closed bounds and allowed choices, and a short doc."""

    kind: type
    default: Any = _REQUIRED
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    doc: str = ""
    min_exclusive: bool = False

    @property
    def required(self) -> bool:
        return self.default is _REQUIRED


REQUIRED = _REQUIRED


@dataclass(frozen=True)
class Derived:
    """The default of a key that follows another one (e.g. ``[ins] mechanization`` follows
    ``[analysis]``): :func:`check_table` leaves ``None`` for it and the section's resolver fills
    it in; ``doc`` says from what (shown as the default in the generated reference)."""

    doc: str

_KIND_NAMES = {float: "a number", int: "an integer", str: "a string", bool: "true or false",
               list: "an array", dict: "a table"}


def _type_ok(kind: type, value: Any) -> bool:
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


def check_value(field: Field, value: Any, where: str) -> Any:
    """Validate one value against its field; return it normalized (ints to float for floats)."""
    if not _type_ok(field.kind, value):
        raise UserError(f"expected {_KIND_NAMES.get(field.kind, field.kind.__name__)}, got {value!r}", where)
    if field.kind is float:
        value = float(value)
        if not math.isfinite(value):
            raise UserError(f"expected a finite number, got {value!r}", where)
    if field.choices is not None and value not in field.choices:
        raise UserError(f"expected one of {', '.join(map(str, field.choices))}; got {value!r}", where)
    if field.min is not None:
        if field.min_exclusive and not value > field.min:
            raise UserError(f"expected a value > {field.min:g}, got {value!r}", where)
        if not field.min_exclusive and value < field.min:
            raise UserError(f"expected a value >= {field.min:g}, got {value!r}", where)
    if field.max is not None and value > field.max:
        raise UserError(f"expected a value <= {field.max:g}, got {value!r}", where)
    return value


def show_key(key) -> str:
    """A key as an error line shows it: quoted, with control characters escaped (one line)."""
    key = str(key)
    return f"'{key}'" if key.isprintable() else repr(key)


def unknown_key_error(key: str, known, where: str) -> UserError:
    hint = difflib.get_close_matches(str(key), list(known), n=1)
    extra = f" (did you mean '{hint[0]}'?)" if hint else ""
    return UserError(f"unknown key {show_key(key)}{extra}; expected one of: {', '.join(sorted(known))}", where)


def check_table(table: Any, fields: Mapping[str, Field], where: str) -> dict:
    """Validate a table against ``fields``; return a new dict with defaults filled in.

    ``where`` is the location prefix, e.g. ``"scen.toml: initial"``.
    """
    if not isinstance(table, dict):
        raise UserError(f"expected a table, got {type(table).__name__}", where)
    for key in table:
        if key not in fields:
            raise unknown_key_error(key, fields, where)
    out = {}
    for key, field in fields.items():
        loc = (f"{where} {key}" if where.endswith(":") else f"{where}.{key}") if where else key
        if key in table:
            out[key] = check_value(field, table[key], loc)
        elif field.required:
            raise UserError(f"missing required key ({field.doc or _KIND_NAMES.get(field.kind, '')})", loc)
        else:
            out[key] = None if isinstance(field.default, Derived) else field.default
    return out


def describe(fields: Mapping[str, Field]) -> list[tuple[str, str, str, str]]:
    """Rows ``(key, type, default, doc)`` for documentation."""
    rows = []
    for key, f in fields.items():
        default = "required" if f.required else repr(f.default)
        rng = ""
        if f.min is not None or f.max is not None:
            rng = f" [{'' if f.min is None else f'{f.min:g}'}, {'' if f.max is None else f'{f.max:g}'}]"
        if f.choices:
            rng = f" one of {', '.join(map(str, f.choices))}"
        if isinstance(f.default, Derived):
            default = f.default.doc
        rows.append((key, f.kind.__name__ + rng, default, f.doc))
    return rows
