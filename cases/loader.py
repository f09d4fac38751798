"""Read a case TOML file into a validated :class:`cases.schema.Case`.

Resolution order: the file's base tables → the named variant's tables
(``[variants.NAME.block]``, deep-merged) → programmatic overrides
(``block.key=value`` strings, the CLI's ``--set``). Validation runs once on the
result, so an override gets exactly the same checks as the file.

Every problem raises :class:`CaseError` naming the file, the key, the value and
the rule broken. Nothing the physics depends on is defaulted: only the numerics
blocks and a few explicitly optional keys (documented in the schema) have
defaults.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Iterable

from . import derived
from .schema import (BLOCKS, MAX_DESCRIPTION_CHARS, MAX_LIST_ITEMS, MAX_NAME_CHARS, MAX_SNAPSHOTS, MAX_TEXT_CHARS,
                     MAX_TIMESERIES_ROWS, NAME_PATTERN, NUMERICS_BLOCKS, Case, Numerics)

LIBRARY = Path(__file__).resolve().parent / "library"
TOP_KEYS = {"name", "description", "variants", "numerics", *BLOCKS}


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


def read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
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


_NAME_RE = re.compile(rf"^{NAME_PATTERN}$")
_NAME_RULE = (f"a name may use letters, digits, '_' and '-', must start with a letter or digit and have at most "
              f"{MAX_NAME_CHARS} characters (it names a folder of the results and reports)")


def _check_name(file, key: str, value):
    if not isinstance(value, str):
        raise CaseError(file, key, value, "required string")
    if len(value) > MAX_NAME_CHARS or not _NAME_RE.match(value):
        raise CaseError(file, key, value, _NAME_RULE)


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


def parse_override(text: str, file) -> tuple[list[str], Any]:
    """``"geometry.inclination_deg=35"`` → (["geometry", "inclination_deg"], 35)."""
    if "=" not in text:
        raise CaseError(file, text, _NOVALUE, "an override must read block.key=value")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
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
                raise CaseError(file, ".".join(path), value, f"'{p}' is not a table")
        node[path[-1]] = value
    return out


# --------------------------------------------------------------- validation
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
        if rule and table.get(rule[0], None) == rule[1] and name not in table:
            raise CaseError(file, f"{prefix}.{name}", _NOVALUE,
                            f"required when {prefix}.{rule[0]} = {rule[1]!r} ({f.metadata['doc']})")
    return cls(**kwargs)


def _cross_checks(file, c: Case):
    g, m, n = c.geometry, c.material, c.numerics
    if m.d_min_m > m.d_max_m:
        raise CaseError(file, "material.d_min_m", m.d_min_m, f"must not exceed material.d_max_m = {m.d_max_m}")
    if not (m.d_min_m <= m.d50_m <= m.d_max_m):
        raise CaseError(file, "material.d50_m", m.d50_m, f"must lie in [d_min_m, d_max_m] = [{m.d_min_m}, {m.d_max_m}]")
    if g.gate_x_m >= g.chute_length_m:
        raise CaseError(file, "geometry.gate_x_m", g.gate_x_m,
                        f"the sample box must fit in the chute (gate_x < chute_length_m = {g.chute_length_m})")
    smallest = min(g.gate_x_m, g.chute_width_m, g.sample_height_m)
    if m.d_max_m >= smallest:
        raise CaseError(file, "material.d_max_m", m.d_max_m,
                        f"a grain must fit in the sample box (smallest box side {smallest} m)")
    if g.retaining_wall:
        if g.wall_x_m <= g.gate_x_m:
            raise CaseError(file, "geometry.wall_x_m", g.wall_x_m,
                            f"the retaining wall must stand downstream of the gate (gate_x_m = {g.gate_x_m})")
        if g.wall_x_m > g.chute_length_m:
            raise CaseError(file, "geometry.wall_x_m", g.wall_x_m,
                            f"the retaining wall must stand on the chute (chute_length_m = {g.chute_length_m})")
    else:
        for k in ("wall_x_m", "wall_height_m"):
            if getattr(g, k) is not None:
                raise CaseError(file, f"geometry.{k}", getattr(g, k), "given, but geometry.retaining_wall = false")
    if c.continuum.dilatancy_angle_deg > c.continuum.friction_angle_deg:
        raise CaseError(file, "continuum.dilatancy_angle_deg", c.continuum.dilatancy_angle_deg,
                        f"must not exceed continuum.friction_angle_deg = {c.continuum.friction_angle_deg}")
    if c.preparation.release == "velocity" and c.preparation.initial_velocity_m_s <= 0:
        raise CaseError(file, "preparation.initial_velocity_m_s", c.preparation.initial_velocity_m_s,
                        "must be > 0 when preparation.release = 'velocity'")
    for k in ("timeseries_interval_s", "snapshot_interval_s"):
        v = getattr(c.output, k)
        if v > c.run.end_time_s:
            raise CaseError(file, f"output.{k}", v, f"must not exceed run.end_time_s = {c.run.end_time_s}")
    _output_checks(file, c)
    if n.mpm.cell_size_m > 0.5 * min(g.gate_x_m, g.sample_height_m):
        raise CaseError(file, "numerics.mpm.cell_size_m", n.mpm.cell_size_m,
                        "the sample must span at least two cells in x and z")
    if n.mpm.slice_width_m is not None and n.mpm.slice_width_m > g.chute_width_m:
        raise CaseError(file, "numerics.mpm.slice_width_m", n.mpm.slice_width_m,
                        f"must not exceed geometry.chute_width_m = {g.chute_width_m}")


def _output_checks(file, c: Case):
    """The output schedule against the run: not more rows or snapshots than the bounds of the
    schema (a row and a snapshot at t = 0 and at the end of every interval), and no interval
    shorter than a time step (each output time costs at least one step, so a shorter interval
    only slows the run down and writes more rows than steps). The DEM step is computed from the
    case (:func:`cases.derived.dem_time_step`); MPM cuts its adaptive step to the output times, so
    only an explicit ``numerics.mpm.dt_s`` bounds the interval."""
    end = c.run.end_time_s
    for k, bound, what in (("timeseries_interval_s", MAX_TIMESERIES_ROWS, "time-series rows"),
                           ("snapshot_interval_s", MAX_SNAPSHOTS, "snapshots")):
        v = getattr(c.output, k)
        n = math.ceil(end / v - 1e-9) + 1
        if n > bound:
            raise CaseError(file, f"output.{k}", v, f"run.end_time_s = {end:g} s gives {n:.4g} {what}; at most "
                                                    f"{bound:,} are allowed (interval ≥ {end / (bound - 1):.4g} s)")
    steps = []
    try:
        dt, _, _ = derived.dem_time_step(c.material, c.contact, c.numerics.dem.dt_safety, c.numerics.dem.dt_s)
        steps.append((dt, "the DEM time step"))
    except ValueError:  # a configured dt above the stability bound: the DEM solver refuses it, naming it
        pass
    if c.numerics.mpm.dt_s is not None:
        steps.append((c.numerics.mpm.dt_s, "numerics.mpm.dt_s"))
    for k in ("timeseries_interval_s", "snapshot_interval_s"):
        v = getattr(c.output, k)
        for dt, what in steps:
            if v < dt:
                raise CaseError(file, f"output.{k}", v, f"must not be shorter than {what} ({dt:.4g} s)")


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
        if b not in raw:
            raise CaseError(file, b, _NOVALUE, f"missing required table [{b}]")
        blocks[b] = _build_block(file, b, cls, raw[b])
    num = raw.get("numerics", {})
    if not isinstance(num, dict):
        raise CaseError(file, "numerics", num, "expected a table")
    for k in num:
        if k not in NUMERICS_BLOCKS:
            raise CaseError(file, f"numerics.{k}", num[k], "unknown numerics block" + _suggest(k, NUMERICS_BLOCKS))
    numerics = Numerics(**{b: _build_block(file, f"numerics.{b}", cls, num.get(b, {}))
                           for b, cls in NUMERICS_BLOCKS.items()})
    case = Case(name=raw["name"], description=raw["description"], numerics=numerics,
                variant=variant, source=str(file), overrides=tuple(overrides), **blocks)
    _cross_checks(file, case)
    return case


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
        raw = _deep_merge(raw, variants[variant])
    overrides = tuple(overrides)
    raw = apply_overrides(raw, overrides, path)
    try:
        return build_case(raw, path, variant, overrides)
    except CaseError as e:
        hit = [o for o in overrides if e.key and o.split("=", 1)[0].strip() == e.key]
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
    if isinstance(raw.get("numerics"), dict):
        raw["numerics"] = {k: (drop_unset(v, NUMERICS_BLOCKS[k]) if k in NUMERICS_BLOCKS else v)
                           for k, v in raw["numerics"].items()}
    return build_case(raw, file, variant or None, tuple(overrides))


def list_variants(spec: str) -> list[str]:
    path, _ = resolve_path(spec)
    return sorted(_variant_tables(path, read_toml(path)))
