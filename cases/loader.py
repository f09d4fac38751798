"""Read a case TOML file into a validated :class:`cases.schema.Case`.

Resolution order: the file's base tables → the named variant's tables
(``[variants.NAME.block]``, deep-merged; a variant's ``continuum`` or ``contact`` table that
sets ``model`` replaces the base's) → programmatic overrides
(``block.key=value`` strings, the CLI's ``--set``). Validation runs once on the
result, so an override gets exactly the same checks as the file.

Every problem raises :class:`CaseError` naming the file, the key, the value and
the rule broken. Nothing the physics depends on is defaulted: only the numerics
blocks and a few explicitly optional keys (documented in the schema) have
defaults.

This module reads, merges and builds; :class:`CaseError` is :mod:`cases.loader_errors`', the
checks of one key and the building of one block are :mod:`cases.loader_keys`' and the
cross-checks of a whole case :mod:`cases.loader_checks`' (their names are re-exported here).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import json
import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Any, Iterable

from . import solvers
from .schema import (BLOCKS, LIST_BLOCKS, MAX_DESCRIPTION_CHARS, MAX_LIST_ITEMS, MAX_NAME_CHARS,  # noqa: F401
                     MAX_SNAPSHOTS, MAX_TEXT_CHARS, MAX_TIMESERIES_ROWS, NAME_PATTERN, Case,
                     numerics_blocks, numerics_class)
from .loader_errors import _NOVALUE, NO_VALUE, CaseError  # noqa: F401 (re-exported)
from .loader_keys import (_build_block, _check_length, _check_name, _check_range,  # noqa: F401 (re-exported)
                          _check_text, _check_type, _field_default, _suggest)
from .loader_checks import MAX_BODIES, _cross_checks, _solvers_of  # noqa: F401 (re-exported)

LIBRARY = Path(__file__).resolve().parent / "library"
TOP_KEYS = {"name", "description", "variants", "numerics", *BLOCKS, *LIST_BLOCKS}


# ----------------------------------------------------------------- locating
def resolve_path(spec: str) -> tuple[Path, str | None]:
    """Split ``NAME[:variant]`` or ``path.toml[:variant]`` into (file, variant)."""
    variant = None
    m = re.match(r"^(.*?\.toml|[^:]+):([A-Za-z0-9_\-]+)$", spec)
    if m:
        spec, variant = m.group(1), m.group(2)
    p = Path(spec)
    if p.suffix == ".toml" or "/" in spec or p.exists():
        if not p.exists():
            raise CaseError(spec, None, _NOVALUE, "no such case file")
        if p.is_dir():
            raise CaseError(spec, None, _NOVALUE, "is a directory, not a case file (a TOML file or a library name)")
        return p.resolve(), variant
    lib = LIBRARY / f"{spec}.toml"
    if not lib.exists():
        names = library_names()
        hint = difflib.get_close_matches(spec, names, n=1)
        raise CaseError(spec, None, _NOVALUE, "not a library case or a file"
                        + (f"; did you mean '{hint[0]}'?" if hint else f"; library cases: {', '.join(names)}"))
    return lib, variant


def library_names() -> list[str]:
    return sorted(p.stem for p in LIBRARY.glob("*.toml"))


MAX_CASE_FILE_BYTES = 64 * 2 ** 20   # far above any case (its text keys are bounded: cases.schema)


_NOT_REGULAR = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _open_regular(path):
    """The case file ``path`` opened for reading, if it is a regular file; a FIFO, a device, a
    socket or a directory is refused by what it is before a byte is read (opened non-blocking, so a
    FIFO without a writer never blocks; checked with fstat, so what is read is what was checked)."""
    def refuse(mode):
        what = next((w for test, w in _NOT_REGULAR if test(mode)), "not a regular file")
        raise CaseError(path, None, _NOVALUE, f"is {what}, not a case file (a TOML file or a library name)")

    mode = os.stat(path).st_mode      # a socket cannot even be opened: say what it is first
    if not stat.S_ISREG(mode):
        refuse(mode)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        refuse(mode)
    return os.fdopen(fd, "rb")


def read_toml(path: Path) -> dict:
    try:
        with _open_regular(path) as f:
            data = f.read(MAX_CASE_FILE_BYTES + 1)
            if len(data) > MAX_CASE_FILE_BYTES:
                raise CaseError(path, None, _NOVALUE, f"larger than {MAX_CASE_FILE_BYTES // 2 ** 20} MiB: "
                                                      "not a case file")
    except IsADirectoryError:
        raise CaseError(path, None, _NOVALUE, "is a directory, not a case file") from None
    except OSError as e:
        raise CaseError(path, None, _NOVALUE, f"cannot read the case file ({e.strerror or e})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise CaseError(path, None, _NOVALUE, f"not a text file: byte 0x{data[e.start]:02x} at offset {e.start} "
                                              "is not UTF-8 (a case file is TOML text)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:  # message carries "(at line N, column M)"
        raise CaseError(path, None, _NOVALUE, f"malformed TOML: {e}") from None
    except RecursionError:
        raise CaseError(path, None, _NOVALUE, "malformed TOML: arrays or tables nested too deeply") from None


def _variant_tables(path, raw: dict) -> dict:
    """The file's ``[variants]`` table, checked: every entry a table under a valid name."""
    variants = raw.get("variants", {})
    if not isinstance(variants, dict):
        raise CaseError(path, "variants", variants, "expected a table of named variants ([variants.NAME])")
    for name, table in variants.items():
        _check_name(path, f"variants.{name}", name)
        if not isinstance(table, dict):
            raise CaseError(path, f"variants.{name}", table,
                            "expected a table of blocks to merge ([variants.NAME.block] or NAME = { … })")
    return variants


# ----------------------------------------------------------------- merging
def _deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


_OVERRIDE_PART = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
MAX_OVERRIDE_PARTS = 3   # block.key, or numerics.<solver>.key: the deepest key of a case


def _override_origin(file, text) -> str:
    return f"{file} (override --set {text})"


def parse_override(text: str, file) -> tuple[list[str], Any]:
    """``"geometry.inclination_deg=35"`` → (["geometry", "inclination_deg"], 35). A text that is not
    ``KEY=VALUE`` with KEY of 1-3 names (letters, digits, ``_``) joined by ``.`` is a CaseError
    naming the override (issue 24 item 14)."""
    if not isinstance(text, str):
        raise CaseError(file, None, text, "an override is a string 'block.key=value'")
    origin = _override_origin(file, text)
    if "=" not in text:
        raise CaseError(origin, text, _NOVALUE, "an override must read block.key=value")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    parts = key.split(".")
    if not key:
        raise CaseError(origin, None, _NOVALUE, "no key before '=': an override reads block.key=value, e.g. "
                                                "geometry.inclination_deg=35")
    if "[" in key or "]" in key:
        block = key.split("[", 1)[0]
        raise CaseError(origin, key, _NOVALUE, f"an entry of a list cannot be set one key at a time: set the whole "
                                               f"list, e.g. --set '{block}=[{{ name = \"…\", … }}, …]' (its other "
                                               "entries as the file has them)")
    if not all(_OVERRIDE_PART.match(p) for p in parts):
        raise CaseError(origin, key, _NOVALUE, "a key is names of letters, digits and '_' joined by '.', "
                                               "e.g. geometry.inclination_deg or numerics.dem.dt_safety")
    if len(parts) > MAX_OVERRIDE_PARTS:
        raise CaseError(origin, key, _NOVALUE, f"a key has at most {MAX_OVERRIDE_PARTS} parts (block.key, or "
                                               "numerics.SOLVER.key)")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word such as release=velocity is a string
    except RecursionError:
        raise CaseError(file, key, raw, "the value is nested too deeply") from None
    return key.split("."), value


def apply_overrides(raw: dict, overrides: Iterable[str], file) -> dict:
    out = copy.deepcopy(raw)
    for text in overrides:
        path, value = parse_override(text, file)
        node = out
        for p in path[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise CaseError(_override_origin(file, text), ".".join(path), value, f"'{p}' is not a table")
        node[path[-1]] = value
    return out


def build_case(raw: dict, file, variant: str | None = None, overrides: tuple = ()) -> Case:
    """Validate a resolved dict (after variant merge and overrides) into a Case."""
    for k in raw:
        if k not in TOP_KEYS:
            raise CaseError(file, k, raw[k], "unknown top-level key" + _suggest(k, TOP_KEYS))
    for k in ("name", "description"):
        if not isinstance(raw.get(k), str):
            raise CaseError(file, k, raw.get(k, _NOVALUE), "required string")
    _check_name(file, "name", raw["name"])
    _check_text(file, "description", raw["description"])
    _check_length(file, "description", raw["description"], MAX_DESCRIPTION_CHARS)
    if variant is not None:
        _check_name(file, "variant", variant)
    blocks = {}
    for b, cls in BLOCKS.items():
        if b == "continuum" and raw.get(b) is None:
            continue  # optional when MPM does not run the case: checked below
        if b not in raw:
            raise CaseError(file, b, _NOVALUE, f"missing required table [{b}]")
        blocks[b] = _build_block(file, b, cls, raw[b])
    blocks["run"] = _solvers_of(file, blocks["run"], blocks["geometry"].kind)
    if "continuum" not in blocks:
        need = [s for s in blocks["run"].solvers if "continuum" in solvers.descriptor(s).reads]
        if need:
            raise CaseError(file, "continuum", _NOVALUE, f"missing required table [continuum] (read by "
                            f"{', '.join(need)}; optional only when run.solvers leaves {' and '.join(need)} out)")
        blocks["continuum"] = None
    lists = {}
    for b, cls in LIST_BLOCKS.items():
        items = raw.get(b, [])
        if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
            raise CaseError(file, b, items, f"expected an array of tables ([[{b}]] entries)")
        if len(items) > MAX_LIST_ITEMS:
            raise CaseError(file, b, items, f"{len(items)} entries; at most {MAX_LIST_ITEMS} are allowed")
        lists[b] = tuple(_build_block(file, f"{b}[{i}]", cls, t) for i, t in enumerate(items))
    num = raw.get("numerics", {})
    if not isinstance(num, dict):
        raise CaseError(file, "numerics", num, "expected a table")
    blocks_of = numerics_blocks()
    for k in num:
        if k not in blocks_of:
            raise CaseError(file, f"numerics.{k}", num[k], "unknown numerics block" + _suggest(k, blocks_of))
    numerics = numerics_class()(**{b: _build_block(file, f"numerics.{b}", cls, num.get(b, {}))
                                   for b, cls in blocks_of.items()})
    case = Case(name=raw["name"], description=raw["description"], numerics=numerics,
                variant=variant, source=str(file), overrides=tuple(overrides), **blocks, **lists)
    _cross_checks(file, case)
    return case


def _override_sets(override: str, key: str | None) -> bool:
    """Whether ``override`` (``k=v``) sets ``key``, or a table or list holding it (``bodies=[…]`` sets
    ``bodies[0].axis``)."""
    k = override.split("=", 1)[0].strip()
    # the key itself, a key inside the table or list it sets, or the table that holds the key it sets
    # (--set a.b.c=1 is refused as "unknown top-level key 'a'": the override's fault, not the variant's)
    return bool(key) and (key == k or key.startswith(k + ".") or key.startswith(k + "[") or k.startswith(key + "."))


MODEL_BLOCKS = ("continuum", "contact")
"""Blocks with a ``model`` key whose models have their own keys: a variant that sets ``model``
replaces the block instead of deep-merging it."""


def load_case(spec: str, overrides: Iterable[str] = ()) -> Case:
    """Load ``NAME[:variant]`` (library) or ``path.toml[:variant]`` with overrides."""
    path, variant = resolve_path(spec)
    raw = read_toml(path)
    variants = _variant_tables(path, raw)
    raw.pop("variants", None)
    if variant is not None:
        if variant not in variants:
            raise CaseError(path, f"variants.{variant}", _NOVALUE, "no such variant"
                            + (_suggest(variant, variants) if variants else "; the file defines none"))
        over = variants[variant]
        for block in MODEL_BLOCKS:
            if isinstance(over.get(block), dict) and "model" in over[block]:
                # a variant that names the block's model brings that model's whole table: the
                # base's keys of another model are not merged in (Continuum's, Contact's docstrings)
                raw = {k: v for k, v in raw.items() if k != block}
        raw = _deep_merge(raw, over)
    overrides = tuple(overrides)
    raw = apply_overrides(raw, overrides, path)
    try:
        return build_case(raw, path, variant, overrides)
    except CaseError as e:
        hit = [o for o in overrides if _override_sets(o, e.key)]
        if hit or variant:
            origin = f"{path} (override --set {hit[-1]})" if hit else f"{path} [variant {variant}]"
            raise CaseError(origin, e.key, e.value, e.rule) from None
        raise


def case_from_json(text: str | bytes, file, overrides: Iterable[str] = ()) -> Case:
    """Rebuild and validate a Case from its canonical JSON (:meth:`Case.to_json`),
    as a result file stores it (``/provenance`` attr ``case_json``).

    The JSON goes through the same validation as a TOML file (:func:`build_case`),
    so a damaged or hand-edited provenance is refused; every error is a
    :class:`CaseError` naming ``file`` (the result file). Keys the canonical form
    writes as ``null`` (optional keys left unset) are treated as absent, and the
    ``variant`` entry becomes the Case's variant, so ``case_from_json(c.to_json(),
    f).content_hash == c.content_hash``. ``source`` is set to ``file``;
    ``overrides`` (not part of the canonical JSON) may be passed back in.
    """
    if isinstance(text, bytes):
        text = text.decode()
    try:
        raw = json.loads(text)
    except (TypeError, ValueError) as e:
        raise CaseError(file, None, _NOVALUE, f"the stored case is not valid JSON ({e})") from None
    if not isinstance(raw, dict):
        raise CaseError(file, None, raw, "the stored case must be a JSON object")
    raw = dict(raw)
    variant = raw.pop("variant", None)
    if variant is not None and not isinstance(variant, str):
        raise CaseError(file, "variant", variant, "expected a string or null")

    def drop_unset(table, classes):
        # only keys whose schema default is None may be written as null
        if not isinstance(table, dict):
            return table
        optional = {f.name for f in dataclasses.fields(classes) if f.default is None}
        return {k: v for k, v in table.items() if not (v is None and k in optional)}

    for b, cls in BLOCKS.items():
        if b in raw:
            raw[b] = drop_unset(raw[b], cls)
    for b, cls in LIST_BLOCKS.items():
        if isinstance(raw.get(b), list):
            raw[b] = [drop_unset(t, cls) for t in raw[b]]
    if isinstance(raw.get("numerics"), dict):
        blocks_of = numerics_blocks()
        raw["numerics"] = {k: (drop_unset(v, blocks_of[k]) if k in blocks_of else v)
                           for k, v in raw["numerics"].items()}
    return build_case(raw, file, variant or None, tuple(overrides))


def list_variants(spec: str) -> list[str]:
    path, _ = resolve_path(spec)
    return sorted(_variant_tables(path, read_toml(path)))
