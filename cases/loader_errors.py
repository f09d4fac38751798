"""The error of the case loader: :class:`CaseError`, naming the file, the key, the value and the
rule broken, and :data:`NO_VALUE` for an error about no one value.

Re-exported by :mod:`cases.loader`, whose functions (and those of :mod:`cases.loader_keys` and
:mod:`cases.loader_checks`) raise it.
"""

from __future__ import annotations

from typing import Any


_NOVALUE = object()
NO_VALUE = _NOVALUE     # CaseError(file, key, NO_VALUE, rule): an error about no one value
_MAX_VALUE_REPR = 120   # a value longer than this is shown cut, with its length


def _short_repr(value) -> str:
    if isinstance(value, str) and len(value) > _MAX_VALUE_REPR:
        return repr(value[:60]) + f"… ({len(value)} characters)"
    if isinstance(value, (list, tuple, dict)) and len(value) > 20:
        return f"<{type(value).__name__} of {len(value)} items>"
    r = repr(value)
    return r if len(r) <= _MAX_VALUE_REPR else r[:_MAX_VALUE_REPR] + f"… ({len(r)} characters)"


class CaseError(ValueError):
    """A case file (or override) broke a rule. Attributes name what and where."""

    def __init__(self, file, key: str | None, value: Any, rule: str):
        self.file, self.key, self.value, self.rule = str(file), key, value, rule
        where = f"{self.file}" + (f": key '{key}'" if key else "")
        val = "" if value is _NOVALUE else f" = {_short_repr(value)}"
        # printable whatever came in: a lone surrogate (an undecodable byte of a command-line
        # argument) is shown escaped
        super().__init__(f"{where}{val}: {rule}".encode("utf-8", "backslashreplace").decode("utf-8"))
