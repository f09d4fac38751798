"""The words of the import format (:mod:`cases.external`, whose docstring specifies it): its
version, the provenance keys, the column names and units, the snapshot CSV columns; the errors
of an import (:class:`ExternalError`, :class:`ExternalFormatError`); and where an import is
filed: its name (:func:`check_name`), folder (:func:`slug`, :func:`external_folder`), import
hash (:func:`import_hash`) and file (:func:`external_path`).

Re-exported by :mod:`cases.external`.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import re
from pathlib import Path

from .loader import NO_VALUE, CaseError
from .results import EXTERNAL_NAME

FORMAT_VERSION = "1"
EXTERNAL_DIR = "external"              # <results>/external/<case slug>/<name>-<case hash>.h5
MAX_FILE_BYTES = 512 * 2 ** 20         # a CSV or NPZ file larger than this is refused (read into memory)
RESERVED_WORDS = ("both", "all")        # --solver's words for several solvers


def reserved_names() -> tuple[str, ...]:
    """Names an import cannot take: the registered solvers' (they would read as our own solvers in
    tables and legends) and :data:`RESERVED_WORDS`."""
    from .solvers import names
    return (*names(), *RESERVED_WORDS)

# provenance key → (required, meaning)
KEYS: dict[str, tuple[bool, str]] = {
    "format": (False, f"version of this format (default and only one: {FORMAT_VERSION})"),
    "case": (True, "the granbench case the data are for: library name or TOML path, optionally :variant "
                   "(e.g. chute_40:small); the command line's --case replaces it"),
    "overrides": (False, 'JSON list of case overrides "block.key=value" on top of the case (like --set)'),
    "code": (True, "the code or laboratory that produced the data (e.g. YADE, LIGGGHTS, Anura3D, a flume test)"),
    "version": (True, "its version (release, commit); becomes the result's solver_version"),
    "who": (True, "who ran or measured it"),
    "parameters": (False, "the parameters used: free text or JSON"),
    "notes": (False, "free text"),
    "date": (False, "when it was run or measured (ISO 8601 recommended)"),
    "source": (False, "where the data come from (paper, DOI, file)"),
    "channel_width_m": (False, "the model's channel width, m: per-width forces are multiplied by it and reports "
                               "divide by it (default: the case's geometry.chute_width_m)"),
    "dt_s": (False, "the code's time step, s (default: not given, NaN)"),
    "steps": (False, "time steps taken (integer ≥ 0; default 0)"),
    "wall_seconds": (False, "wall-clock run time, s (default: not given, NaN)"),
    "case_hash": (False, "import hash of the case the data were made for (granbench export writes it); "
                         "a different hash now is recorded and warned about"),
}
REQUIRED_KEYS = tuple(k for k, (req, _) in KEYS.items() if req)

TIME_UNITS = {"s": 1.0, "ms": 1e-3}
# force unit → (factor to N or N/m, per unit channel width)
FORCE_UNITS = {"N": (1.0, False), "kN": (1e3, False), "N/m": (1.0, True), "kN/m": (1e3, True)}
VECTOR = ("Fx", "Fy", "Fz")
PROJECTED = ("normal", "tangential")
COMPONENTS = VECTOR + PROJECTED
# optional scalar column → (result time-series column, units → factor)
SCALARS = {"kinetic_energy": ("kinetic_energy_J", {"J": 1.0}),
           "kinetic_energy_rot": ("kinetic_energy_rot_J", {"J": 1.0}),
           "front_x": ("front_x_m", {"m": 1.0}),
           "mass_lost": ("mass_lost_kg", {"kg": 1.0})}
# the columns a result file requires (cases.results.TIMESERIES) that an import may leave NaN
NAN_IF_ABSENT = ("kinetic_energy_J", "front_x_m", "mass_lost_kg")

# snapshot CSV column → (field, component index or None, units → factor, required)
SNAP_CSV = {"snapshot_time": ("time_s", None, {"s": 1.0}, True),
            "x": ("position_m", 0, {"m": 1.0}, True), "y": ("position_m", 1, {"m": 1.0}, True),
            "z": ("position_m", 2, {"m": 1.0}, True),
            "vx": ("velocity_m_s", 0, {"m/s": 1.0}, True), "vy": ("velocity_m_s", 1, {"m/s": 1.0}, True),
            "vz": ("velocity_m_s", 2, {"m/s": 1.0}, True),
            "mass": ("mass_kg", None, {"kg": 1.0}, True),
            "volume": ("volume_m3", None, {"m3": 1.0, "m^3": 1.0, "m³": 1.0}, False),
            "radius": ("radius_m", None, {"m": 1.0}, False),
            "id": ("id", None, {"": 1.0, "1": 1.0, "-": 1.0}, False)}
REQUIRED_SNAPSHOT_FIELDS = ("position_m", "velocity_m_s", "mass_kg")
INT_FIELDS = ("id", "colour")

_PROV = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_]*)\s*:(.*)$")
_COLUMN = re.compile(r"^\s*([^\[\]]*?)\s*\[\s*([^\[\]]*?)\s*\]\s*$")


class ExternalError(CaseError):
    """An import that cannot be made: bad input (:class:`ExternalFormatError`) or a refusal
    (an existing import, a bad name). Names the file and, where it applies, the line, the column,
    the key and the value. A :class:`cases.loader.CaseError`, so the command line exits 2."""

    def __init__(self, file, rule: str, *, line: int | None = None, column: int | None = None,
                 key: str | None = None, value=NO_VALUE):
        self.file, self.key, self.value, self.rule = str(file), key, value, rule
        self.line, self.column = line, column
        where = self.file + (f", line {line}" if line else "") + (f", column {column}" if column else "")
        if key is not None:
            where += f": key '{key}'"
        val = "" if value is NO_VALUE else f" = {_short(value)}"
        ValueError.__init__(self, f"{where}{val}: {rule}".encode("utf-8", "backslashreplace").decode("utf-8"))


class ExternalFormatError(ExternalError):
    """The file breaks the import format (see the module docstring)."""


def _short(v, limit: int = 80) -> str:
    r = repr(v)
    return r if len(r) <= limit else r[:limit - 3] + "..."


def _hint(word: str, choices) -> str:
    m = difflib.get_close_matches(word, list(choices), n=1)
    return f"; did you mean '{m[0]}'?" if m else ""


def check_name(name: str, file="--name") -> str:
    """The import's NAME if valid (1-64 of a-z, 0-9, ``_``, ``-``, starting with a letter or digit;
    not a registered solver's name, nor both/all), else :class:`ExternalError` naming it."""
    if not isinstance(name, str) or not EXTERNAL_NAME.match(name):
        raise ExternalError(file, "an import name is 1-64 characters of a-z, 0-9, '_' and '-', starting with a "
                                  "letter or digit (e.g. yade, liggghts-2, flume_test)", key="name", value=name)
    if name in reserved_names():
        raise ExternalError(file, f"{name!r} is reserved for granbench's own solvers; name the other code "
                                  "(e.g. yade, anura3d)", key="name", value=name)
    return name


def slug(text: str, limit: int = 120) -> str:
    """A file-name-safe form of a case label: the same rule as :func:`cases.runner.slug`
    (``chute_40:small`` → ``chute_40__small``), so an import's folder reads like its target's."""
    s = re.sub(r"[^A-Za-z0-9_.=,+-]+", "__", text)
    if len(s) > limit:
        s = s[:80] + "~" + hashlib.sha256(text.encode()).hexdigest()[:10]
    return s


IMPORT_HASH_DROPS = ("description", "reference", "numerics")


def _import_dict(case) -> dict:
    d = case.physics_dict()
    for k in IMPORT_HASH_DROPS:
        d.pop(k, None)
    return d


def import_hash(case) -> str:
    """The hash an import of ``case`` is filed and matched under (16 hex): SHA-256 of the canonical
    case without its description, reference and granbench's own numerics blocks (text and solver
    settings that cannot change what another code or an experiment did); every physics, preparation,
    output and run key counts, so a sweep point's import is told apart from the others."""
    return hashlib.sha256(json.dumps(_import_dict(case), sort_keys=True).encode()).hexdigest()[:16]


def external_folder(results_dir, case) -> Path:
    """``<results>/external/<slug(case label)>``: where the imports of ``case`` live."""
    return Path(results_dir) / EXTERNAL_DIR / slug(case.label)


def external_path(results_dir, case, name: str) -> Path:
    """The result file of the import ``name`` of ``case``: ``<folder>/<name>-<import_hash(case)>.h5``."""
    return external_folder(results_dir, case) / f"{check_name(name)}-{import_hash(case)}.h5"
