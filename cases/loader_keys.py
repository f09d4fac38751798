"""The checks of one key of a case and the building of one block (:func:`_build_block`): its
name, type, text, length and range against the field declarations of :mod:`cases.schema`, with a
suggestion for an unknown key.

Used by :mod:`cases.loader` (which re-exports these functions) and :mod:`cases.loader_checks`.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from typing import Any, Iterable

from . import limits
from .loader_errors import _NOVALUE, CaseError
from .schema import MAX_LIST_ITEMS, MAX_NAME_CHARS, MAX_TEXT_CHARS, NAME_PATTERN


_NAME_RE = re.compile(rf"^{NAME_PATTERN}$")
_NAME_RULE = (f"a name may use letters, digits, '_' and '-', must start with a letter or digit and have at most "
              f"{MAX_NAME_CHARS} characters (it names a folder of the results and reports)")


def _check_name(file, key: str, value):
    if not isinstance(value, str):
        raise CaseError(file, key, value, "required string")
    if len(value) > MAX_NAME_CHARS or not _NAME_RE.match(value):
        raise CaseError(file, key, value, _NAME_RULE)



def _suggest(key: str, allowed: Iterable[str]) -> str:
    allowed = list(allowed)
    hit = [a for a in allowed if a.startswith(key) or key.startswith(a)]
    hit = hit or difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
    return f"; did you mean '{hit[0]}'?" if hit else f"; allowed keys: {', '.join(sorted(allowed))}"


def _check_type(file, key, value, tname: str):
    optional = tname.startswith("Optional[")
    base = tname[len("Optional["):-1] if optional else tname
    if isinstance(value, dict):
        raise CaseError(file, key, value, f"expected a {base}, got a table")
    if base == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CaseError(file, key, value, "expected a number")
        value = float(value)
        if not math.isfinite(value):
            raise CaseError(file, key, value, "must be finite (NaN and inf are not allowed)")
        return value
    if base == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise CaseError(file, key, value, "expected an integer")
        return value
    if base == "bool":
        if not isinstance(value, bool):
            raise CaseError(file, key, value, "expected true or false")
        return value
    if base == "str":
        if not isinstance(value, str):
            raise CaseError(file, key, value, "expected a string")
        _check_text(file, key, value)
        return value
    if base == "Vec3":
        if (not isinstance(value, list) or len(value) != 3
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise CaseError(file, key, value, "expected a vector of three numbers [x, y, z]")
        if not all(math.isfinite(v) for v in value):
            raise CaseError(file, key, value, "must be finite (NaN and inf are not allowed)")
        return tuple(float(v) for v in value)
    if base == "tuple":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise CaseError(file, key, value, "expected a list of strings")
        for v in value:
            _check_text(file, key, v)
        return tuple(value)
    raise AssertionError(f"schema type {tname} not handled")


def _check_text(file, key, value: str):
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:  # a lone surrogate (an undecodable byte in a command-line override)
        raise CaseError(file, key, value, "must be valid UTF-8 text") from None


def _check_length(file, key, value: str, limit: int, what: str = "string"):
    if len(value) > limit:
        raise CaseError(file, key, value, f"too long: a {what} may have at most {limit:,} characters")


def _check_range(file, key, value, md):
    if value is None:
        return
    if md.get("unit") == "m" and isinstance(value, (float, tuple)) and not isinstance(value, bool):
        vals = value if isinstance(value, tuple) else (value,)
        if any(isinstance(v, float) and not abs(v) <= limits.MAX_LENGTH_M for v in vals):
            raise CaseError(file, key, list(value) if isinstance(value, tuple) else value,
                            f"a length may be at most {limits.MAX_LENGTH_M:g} m in size (cases.limits.MAX_LENGTH_M)")
    if isinstance(value, tuple) and value and isinstance(value[0], float):
        return  # a Vec3: its rules are the cross-checks'
    if isinstance(value, str):
        _check_length(file, key, value, md.get("max_len") or MAX_TEXT_CHARS)
    if isinstance(value, tuple):
        if len(value) > MAX_LIST_ITEMS:
            raise CaseError(file, key, value, f"a list of {len(value)} items; at most {MAX_LIST_ITEMS} are allowed")
        for v in value:
            _check_length(file, key, v, md.get("max_len") or MAX_TEXT_CHARS, "list item")
    if md.get("choices") is not None and value not in md["choices"]:
        raise CaseError(file, key, value, f"must be one of {', '.join(map(repr, md['choices']))}")
    for bound, op, word in (("gt", lambda v, b: v > b, ">"), ("ge", lambda v, b: v >= b, "≥"),
                            ("lt", lambda v, b: v < b, "<"), ("le", lambda v, b: v <= b, "≤")):
        b = md.get(bound)
        if b is not None and not op(value, b):
            raise CaseError(file, key, value, f"must be {word} {b} ({md['unit']})")


def _field_default(f):
    return None if f.default is dataclasses.MISSING else f.default


def _build_block(file, prefix: str, cls, table: Any):
    if not isinstance(table, dict):
        raise CaseError(file, prefix, table, "expected a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in table:
        if k not in fields:
            raise CaseError(file, f"{prefix}.{k}", table[k], "unknown key" + _suggest(k, fields))
    kwargs = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}"
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if name not in table:
            if required:
                raise CaseError(file, key, _NOVALUE, f"missing required key ({f.metadata['doc']}, "
                                                     f"{f.metadata['unit']})")
            continue
        v = _check_type(file, key, table[name], str(f.type))
        _check_range(file, key, v, f.metadata)
        kwargs[name] = v
    # required_if: an optional key that another key's value makes necessary
    for name, f in fields.items():
        rule = f.metadata.get("required_if")
        if rule and table.get(rule[0], _field_default(fields[rule[0]])) == rule[1] and name not in table:
            raise CaseError(file, f"{prefix}.{name}", _NOVALUE,
                            f"required when {prefix}.{rule[0]} = {rule[1]!r} ({f.metadata['doc']})")
    # only_if: a key that belongs to one choice of another key (a model's own parameters)
    for name, f in fields.items():
        rule = f.metadata.get("only_if")
        if rule and name in table:
            chosen = table.get(rule[0], _field_default(fields[rule[0]]))
            if chosen != rule[1]:
                raise CaseError(file, f"{prefix}.{name}", table[name],
                                f"belongs to {prefix}.{rule[0]} = {rule[1]!r}, not to {prefix}.{rule[0]} = "
                                f"{chosen!r}: remove it (a variant that sets {prefix}.{rule[0]} replaces the "
                                f"whole {prefix} table; on the command line, set the whole table: "
                                f"--set '{prefix}={{ {rule[0]} = \"{chosen}\", … }}')")
    return cls(**kwargs)
