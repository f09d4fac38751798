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
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import json
import math
import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Any, Iterable

from . import bodies, derived, limits, solvers
from .schema import (BLOCKS, LIST_BLOCKS, MAX_DESCRIPTION_CHARS, MAX_LIST_ITEMS, MAX_NAME_CHARS, MAX_SNAPSHOTS,
                     MAX_TEXT_CHARS, MAX_TIMESERIES_ROWS, NAME_PATTERN, Case, numerics_blocks,
                     numerics_class)

LIBRARY = Path(__file__).resolve().parent / "library"
TOP_KEYS = {"name", "description", "variants", "numerics", *BLOCKS, *LIST_BLOCKS}
MAX_BODIES = 64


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


def _cross_checks(file, c: Case):
    g, m, n = c.geometry, c.material, c.numerics
    if m.d_min_m > m.d_max_m:
        raise CaseError(file, "material.d_min_m", m.d_min_m, f"must not exceed material.d_max_m = {m.d_max_m}")
    if not (m.d_min_m <= m.d50_m <= m.d_max_m):
        raise CaseError(file, "material.d50_m", m.d50_m, f"must lie in [d_min_m, d_max_m] = [{m.d_min_m}, {m.d_max_m}]")
    _contact_checks(file, c)
    if g.is_chute:
        _chute_checks(file, c)
        _limit_checks(file, c)
    else:
        _bodies_checks(file, c)    # with _limit_checks before it builds the t = 0 sample
    _lattice_prep_checks(file, c)
    k = c.continuum
    if k is not None and k.model == "mohr_coulomb" and k.dilatancy_angle_deg > k.friction_angle_deg:
        raise CaseError(file, "continuum.dilatancy_angle_deg", k.dilatancy_angle_deg,
                        f"must not exceed continuum.friction_angle_deg = {k.friction_angle_deg}")
    if k is not None and k.model == "mu_i" and not k.mu_2 > k.mu_s:
        raise CaseError(file, "continuum.mu_2", k.mu_2, f"must exceed continuum.mu_s = {k.mu_s} "
                        "(μ rises from μs at I → 0 to μ2 at I → ∞)")
    if c.preparation.release == "velocity" and c.preparation.initial_velocity_m_s <= 0:
        raise CaseError(file, "preparation.initial_velocity_m_s", c.preparation.initial_velocity_m_s,
                        "must be > 0 when preparation.release = 'velocity'")
    for k in ("timeseries_interval_s", "snapshot_interval_s"):
        v = getattr(c.output, k)
        if v > c.run.end_time_s:
            raise CaseError(file, f"output.{k}", v, f"must not exceed run.end_time_s = {c.run.end_time_s}")
    _output_checks(file, c)
    r = c.run
    for s in r.solvers:   # what each listed solver's model needs of a valid case (its descriptor)
        check = solvers.descriptor(s).validate
        bad = check(c) if check is not None else None
        if bad is not None:   # (key, value or None for a missing one, rule)
            key, value, rule = bad
            raise CaseError(file, key, NO_VALUE if value is None else value, rule)


def _solvers_of(file, r, family: str):
    """The run block with ``run.solvers`` checked (registered names, each once) or, left out, filled with
    every registered solver that runs the case's family; a list that leaves one of those out needs
    ``run.solver_notes``."""
    default = solvers.default_solvers(family)
    if r.solvers is None:
        return dataclasses.replace(r, solvers=default)
    if not r.solvers:
        raise CaseError(file, "run.solvers", list(r.solvers), "must name at least one solver")
    known = solvers.names()
    for s in r.solvers:
        if s not in known:
            raise CaseError(file, "run.solvers", list(r.solvers), f"unknown solver {s!r}: must be one of "
                            f"{', '.join(repr(k) for k in known)} (the registered solvers)")
        if family not in solvers.descriptor(s).families:
            raise CaseError(file, "run.solvers", list(r.solvers), f"solver {s!r} does not run {family} cases "
                            f"(it runs {', '.join(solvers.descriptor(s).families)})")
    if len(set(r.solvers)) != len(r.solvers):
        raise CaseError(file, "run.solvers", list(r.solvers), "names a solver twice")
    if not set(default) <= set(r.solvers) and not r.solver_notes.strip():
        raise CaseError(file, "run.solver_notes", r.solver_notes,
                        "required when run.solvers leaves a solver out: say why that solver cannot run the case")
    return r


_CONTACT_FORMS = {"stiffness": ("kn_N_m", "ks_N_m", "damping_ratio"),
                  "visco-elastic": ("contact_time_s", "restitution_normal", "restitution_tangential")}


_LINEAR_ONLY = ("kn_N_m", "ks_N_m", "damping_ratio", "contact_time_s", "restitution_tangential")


def _rolling_checks(file, c: Case):
    """μ_r > 0 with a rolling model, 0 without (rolling_damping: the schema's required_if/only_if)."""
    ct = c.contact
    if ct.rolling_model == "none" and ct.rolling_friction != 0:
        raise CaseError(file, "contact.rolling_friction", ct.rolling_friction,
                        "a non-zero rolling friction needs a rolling model: set contact.rolling_model to "
                        "'constant_torque' or 'elastic_plastic' (it is 'none'), or contact.rolling_friction to 0")
    if ct.rolling_model != "none" and not ct.rolling_friction > 0:
        raise CaseError(file, "contact.rolling_friction", ct.rolling_friction,
                        f"must be > 0 with contact.rolling_model = {ct.rolling_model!r}")


def _hertz_checks(file, c: Case):
    """contact.model = "hertz_mindlin": E, ν (schema: required_if/only_if) and e_n; none of the linear keys."""
    ct = c.contact
    for k in _LINEAR_ONLY:
        if getattr(ct, k) is not None:
            raise CaseError(file, f"contact.{k}", getattr(ct, k),
                            "belongs to contact.model = 'linear', not to 'hertz_mindlin' (which takes "
                            "youngs_modulus_Pa, poisson_ratio and restitution_normal): remove it")
    if ct.restitution_normal is None:
        raise CaseError(file, "contact.restitution_normal", NO_VALUE,
                        "missing: contact.model = 'hertz_mindlin' needs youngs_modulus_Pa, poisson_ratio and "
                        "restitution_normal")
    if c.grain_materials:
        raise CaseError(file, "grain_materials", NO_VALUE, "grain materials need the linear visco-elastic contact "
                        "form, not contact.model = 'hertz_mindlin'")


def _contact_checks(file, c: Case):
    """Exactly one complete contact form; grain materials only with the visco-elastic form."""
    _rolling_checks(file, c)
    if c.contact.model == "hertz_mindlin":
        _hertz_checks(file, c)
        return
    given = {form: [k for k in keys if getattr(c.contact, k) is not None] for form, keys in _CONTACT_FORMS.items()}
    both = [f for f, ks in given.items() if ks]
    if len(both) == 2:
        k = given["visco-elastic"][0]
        raise CaseError(file, f"contact.{k}", getattr(c.contact, k),
                        "the contact block mixes two forms: give either (kn_N_m, ks_N_m, damping_ratio) or "
                        "(contact_time_s, restitution_normal, restitution_tangential), not keys of both "
                        f"(stiffness keys given: {', '.join(given['stiffness'])})")
    if not both:
        raise CaseError(file, "contact.kn_N_m", NO_VALUE, "missing contact parameters: give either (kn_N_m, ks_N_m, "
                        "damping_ratio) or (contact_time_s, restitution_normal, restitution_tangential)")
    form = both[0]
    for k in _CONTACT_FORMS[form]:
        if getattr(c.contact, k) is None:
            raise CaseError(file, f"contact.{k}", NO_VALUE, f"missing: the {form} form needs "
                            f"{', '.join(_CONTACT_FORMS[form])}")
    if form == "visco-elastic":
        emin = derived.MIN_RESTITUTION_CLAMPED
        pairs = [("contact.restitution_normal", c.contact.restitution_normal)]
        pairs += [(f"grain_materials[{i}].restitution_normal", gm.restitution_normal)
                  for i, gm in enumerate(c.grain_materials)]
        for key, e in pairs:
            if e < emin:
                raise CaseError(file, key, e, f"must be ≥ {emin:.4f} = e^-2: the least normal restitution a linear "
                                "spring-dashpot with the normal force clamped at zero can give (β → 1)")
    if c.grain_materials and form != "visco-elastic":
        raise CaseError(file, "grain_materials", NO_VALUE, "grain materials need the visco-elastic contact form "
                        "(contact_time_s, restitution_normal, restitution_tangential)")
    names = [gm.name for gm in c.grain_materials]
    for i, nm in enumerate(names):
        _check_name(file, f"grain_materials[{i}].name", nm)
        if nm in names[:i]:
            raise CaseError(file, f"grain_materials[{i}].name", nm, "a second grain material of that name")


def _chute_checks(file, c: Case):
    g, m, n = c.geometry, c.material, c.numerics
    for k in ("friction_base", "friction_lateral", "friction_wall"):
        if getattr(m, k) is None:
            raise CaseError(file, f"material.{k}", NO_VALUE, "required when geometry.kind = 'chute'")
    for k in ("domain_lo_m", "domain_hi_m"):
        if getattr(g, k) is not None:
            raise CaseError(file, f"geometry.{k}", list(getattr(g, k)), "given, but geometry.kind = 'chute' "
                            "(the chute's domain follows from its geometry)")
    if g.periodic_x:
        raise CaseError(file, "geometry.periodic_x", True, "periodic boundaries are for geometry.kind = 'bodies' "
                        "(a chute has a back wall and an end)")
    if c.bodies:
        raise CaseError(file, "bodies", NO_VALUE, "bodies beside the chute are not supported yet: use "
                        "geometry.kind = 'bodies'")
    if c.preparation.dem in ("sphere_pairs", "lattice"):
        raise CaseError(file, "preparation.dem", c.preparation.dem, "needs geometry.kind = 'bodies'")
    if c.preparation.dem == "single_sphere" and c.preparation.drop_height_m is None:
        raise CaseError(file, "preparation.drop_height_m", NO_VALUE, "required when preparation.dem = "
                        "'single_sphere' (the gap the sphere falls)")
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


_CHUTE_KEYS = ("chute_length_m", "chute_width_m", "gate_x_m", "sample_height_m",
               "retaining_wall", "wall_x_m", "wall_height_m")
# which optional body keys each kind reads (the rest must be absent)
_BODY_KEYS = {"plane": {"normal"}, "panel": {"edge_u_m", "edge_v_m"},
              "cylinder": {"axis", "radius_m", "length_m", "caps"},
              "blades": {"axis", "radius_m", "length_m", "count", "hub_radius_m", "phase_deg"}}
_SHAPE_KEYS = {"normal", "edge_u_m", "edge_v_m", "axis", "radius_m", "length_m", "caps", "count", "hub_radius_m",
               "phase_deg"}
_BODY_DEFAULTS = {"caps": "both", "hub_radius_m": 0.0, "phase_deg": 0.0}


def _norm(v) -> float:
    return math.sqrt(sum(x * x for x in v))


def _lattice_prep_checks(file, c: Case):
    """preparation.lattice_sizes and lattice_fixed_below_m (a rough base of glued grains): lattice only;
    the height must fix at least one grain and leave at least one free (cases.bodies.sample)."""
    p = c.preparation
    if p.dem != "lattice":
        if p.lattice_sizes != "equal":
            raise CaseError(file, "preparation.lattice_sizes", p.lattice_sizes, f"given, but preparation.dem = "
                            f"{p.dem!r} (it is a key of the 'lattice' preparation)")
        if p.lattice_fixed_below_m is not None:
            raise CaseError(file, "preparation.lattice_fixed_below_m", p.lattice_fixed_below_m, f"given, but "
                            f"preparation.dem = {p.dem!r} (it is a key of the 'lattice' preparation)")
        return
    if p.lattice_fixed_below_m is None:
        return
    z = bodies.sample(c).pos[:, 2]
    nfix = int((z < p.lattice_fixed_below_m).sum())
    if nfix == 0 or nfix == len(z):
        lo_z = float(z.min()) if len(z) else float("nan")
        hi_z = float(z.max()) if len(z) else float("nan")
        raise CaseError(file, "preparation.lattice_fixed_below_m", p.lattice_fixed_below_m,
                        f"fixes {'no' if nfix == 0 else 'every'} grain of the lattice (its centres lie at z = "
                        f"{lo_z:.6g} … {hi_z:.6g} m): it must lie above the lowest and at or below the highest")


def _bodies_checks(file, c: Case):
    """geometry.kind = 'bodies': no chute keys, a domain box, bodies whose shapes make sense and that
    do not cut into the sample at t = 0 (:func:`cases.bodies.overlap_at_start`)."""
    g, m, p = c.geometry, c.material, c.preparation
    for k in _CHUTE_KEYS:
        if getattr(g, k) is not None:
            raise CaseError(file, f"geometry.{k}", getattr(g, k), "a chute key, given but geometry.kind = 'bodies'")
    for k in ("friction_base", "friction_lateral", "friction_wall"):
        if getattr(m, k) is not None:
            raise CaseError(file, f"material.{k}", getattr(m, k), "a chute wall's friction, given but geometry.kind "
                            "= 'bodies' (each body has its own friction)")
    lo, hi = g.domain_lo_m, g.domain_hi_m
    for i in range(3):
        if not lo[i] < hi[i]:
            raise CaseError(file, "geometry.domain_hi_m", list(hi), f"must exceed geometry.domain_lo_m = {list(lo)} "
                            "in every component")
    if p.dem in ("random_settle", "single_sphere"):
        raise CaseError(file, "preparation.dem", p.dem, "needs geometry.kind = 'chute' (use 'lattice' or "
                        "'sphere_pairs' in a bodies geometry)")
    if p.release != "gate" or p.initial_velocity_m_s:
        raise CaseError(file, "preparation.release", p.release, "a bodies geometry releases its grains at rest: "
                        "release must be 'gate' (nothing to remove)")
    if p.dem in ("sphere_pairs", "lattice") and m.d_min_m != m.d_max_m and p.lattice_sizes == "equal":
        raise CaseError(file, "material.d_max_m", m.d_max_m, f"preparation.dem = {p.dem!r} places equal spheres: "
                        f"d_min_m = d50_m = d_max_m required"
                        + (" (or preparation.lattice_sizes = 'distribution')" if p.dem == "lattice" else ""))
    if p.dem == "sphere_pairs":
        if p.drop_height_m is None:
            raise CaseError(file, "preparation.drop_height_m", NO_VALUE, "required when preparation.dem = "
                            "'sphere_pairs' (the gap between the spheres)")
        if p.pairs > 1 and p.pair_spacing_m is None:
            raise CaseError(file, "preparation.pair_spacing_m", NO_VALUE, "required when preparation.pairs > 1")
        if p.pair_spacing_m is not None and p.pair_spacing_m <= m.d_max_m:
            raise CaseError(file, "preparation.pair_spacing_m", p.pair_spacing_m,
                            f"pairs would touch: must exceed the diameter {m.d_max_m} m")
        if p.pairs - 1 > len(c.grain_materials):
            raise CaseError(file, "preparation.pairs", p.pairs, f"pair k uses grain material k: {p.pairs} pairs need "
                            f"{p.pairs - 1} [[grain_materials]] (given: {len(c.grain_materials)})")
    if p.dem == "lattice":
        llo, lhi = p.lattice_lo_m, p.lattice_hi_m
        for i in range(3):
            if not lhi[i] - llo[i] >= m.d_max_m:
                raise CaseError(file, "preparation.lattice_hi_m", list(lhi), "the lattice box must hold at least "
                                f"one grain (d = {m.d_max_m} m) in every direction from lattice_lo_m = {list(llo)}")
            if not (lo[i] <= llo[i] and lhi[i] <= hi[i]):
                raise CaseError(file, "preparation.lattice_hi_m", list(lhi), "the lattice box must lie inside the "
                                f"domain box [{list(lo)}, {list(hi)}]")
    if g.inclination_deg is not None and not g.periodic_x:
        raise CaseError(file, "geometry.inclination_deg", g.inclination_deg, "in a bodies case it tilts gravity for "
                        "an inclined periodic flow (the base plane z = 0 becomes the incline): needs "
                        "geometry.periodic_x = true")
    if g.periodic_x:
        for i, b in enumerate(c.bodies):
            if b.kind != "plane" or abs(b.normal[0]) > 1e-12 * _norm(b.normal):
                raise CaseError(file, f"bodies[{i}]", b.name, "geometry.periodic_x needs every body to be a plane "
                                f"whose normal has no x component (this is a {b.kind}"
                                + (f" with normal {list(b.normal)}" if b.kind == "plane" else "") + ")")
    if len(c.bodies) > MAX_BODIES:
        raise CaseError(file, "bodies", NO_VALUE, f"{len(c.bodies)} bodies; at most {MAX_BODIES} are allowed")
    names = []
    for i, b in enumerate(c.bodies):
        key = f"bodies[{i}]"
        _check_name(file, f"{key}.name", b.name)
        if b.name in names:
            raise CaseError(file, f"{key}.name", b.name, "a second body of that name (names label result columns)")
        names.append(b.name)
        used = _BODY_KEYS[b.kind]
        for k in sorted(_SHAPE_KEYS - used):
            v = getattr(b, k)
            if v is not None and v != _BODY_DEFAULTS.get(k):
                raise CaseError(file, f"{key}.{k}", v, f"not a key of a {b.kind} body (it reads "
                                f"{', '.join(sorted(used))})")
        for k in sorted(used - set(_BODY_DEFAULTS)):
            if getattr(b, k) is None:
                raise CaseError(file, f"{key}.{k}", NO_VALUE, f"required for a {b.kind} body")
        for k in ("normal", "axis"):
            v = getattr(b, k)
            if v is not None and _norm(v) < 1e-12:
                raise CaseError(file, f"{key}.{k}", list(v), "a direction must not be the zero vector")
        if b.kind == "panel":
            for k in ("edge_u_m", "edge_v_m"):
                if _norm(getattr(b, k)) < 1e-9:
                    raise CaseError(file, f"{key}.{k}", list(getattr(b, k)), "a zero-length panel edge")
            u, v = b.edge_u_m, b.edge_v_m
            cross = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
            if _norm(cross) < 1e-9 * _norm(u) * _norm(v):
                raise CaseError(file, f"{key}.edge_v_m", list(v), f"parallel to edge_u_m = {list(u)}: the panel has no area")
            if abs(sum(a * b for a, b in zip(u, v))) > 1e-9 * _norm(u) * _norm(v):
                raise CaseError(file, f"{key}.edge_v_m", list(v), f"panels are rectangles: edge_v_m must be "
                                f"perpendicular to edge_u_m = {list(u)}")
        if b.kind == "blades" and b.hub_radius_m >= b.radius_m:
            raise CaseError(file, f"{key}.hub_radius_m", b.hub_radius_m, f"must be below radius_m = {b.radius_m}")
        if b.motion == "rotation":
            if b.axis is None:
                raise CaseError(file, f"{key}.axis", NO_VALUE, "required for a rotating body (the rotation axis)")
        else:
            for k in ("angular_velocity_rad_s", "centre_m"):
                if getattr(b, k) is not None:
                    raise CaseError(file, f"{key}.{k}", getattr(b, k), f"given, but {key}.motion = {b.motion!r}")
        if b.motion != "translation" and b.velocity_m_s is not None:
            raise CaseError(file, f"{key}.velocity_m_s", list(b.velocity_m_s), f"given, but {key}.motion = {b.motion!r}")
        if b.motion == "fixed" and (b.start_time_s or b.ramp_time_s):
            raise CaseError(file, f"{key}.start_time_s", b.start_time_s, f"given, but {key}.motion = 'fixed'")
    _limit_checks(file, c)
    hit = bodies.overlap_at_start(c)
    if hit is not None:
        i, what = hit
        raise CaseError(file, f"bodies[{i}]", c.bodies[i].name, f"overlaps the sample at t = 0: {what}")


def _limit_checks(file, c: Case):
    """The bounds of :mod:`cases.limits` that a case must meet on any machine: the grains of a
    lattice counted before it is built, and motions (bodies, the release) the solvers can run."""
    for check in (limits.sample_error, limits.motion_error):
        bad = check(c)
        if bad is not None:   # (key, value or None for a missing one, rule)
            key, value, rule = bad
            raise CaseError(file, key, NO_VALUE if value is None else value, rule)


def _output_checks(file, c: Case):
    """The output schedule against the run: not more rows or snapshots than the bounds of the
    schema (a row and a snapshot at t = 0 and at the end of every interval). That no interval is
    shorter than a solver's time step is the solver's own check (its descriptor's ``validate``)."""
    end = c.run.end_time_s
    for k, bound, what in (("timeseries_interval_s", MAX_TIMESERIES_ROWS, "time-series rows"),
                           ("snapshot_interval_s", MAX_SNAPSHOTS, "snapshots")):
        v = getattr(c.output, k)
        n = math.ceil(end / v - 1e-9) + 1
        if n > bound:
            raise CaseError(file, f"output.{k}", v, f"run.end_time_s = {end:g} s gives {n:.4g} {what}; at most "
                                                    f"{bound:,} are allowed (interval ≥ {end / (bound - 1):.4g} s)")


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
