"""Results of another code or an experiment (DESIGN.md §4: "Results of another code or an
experiment enter through an import into this same format").

The import format is a CSV file of wall-force histories with its provenance in ``# key: value``
lines above the header, and optional snapshots of the points (NPZ or CSV). :func:`import_external`
reads both, checks them and writes an ordinary result file through
:class:`cases.results.ResultWriter` with solver ``external:<name>``, so that compare's one
implementation of every measure (filter, peak, static, arrival, impulse, runout, dead zone, …)
applies to it unchanged. :func:`export_csv` writes one of granbench's own results in exactly this
format (the round trip DEM → CSV → import gives the same measures). :func:`imported_results` finds
the imports of a case in a results folder.

The force file (CSV, UTF-8, comma-separated, one record per line)
-----------------------------------------------------------------
::

    # format: 1
    # case: chute_40:small
    # code: YADE
    # version: 2023.02a
    # who: A. Researcher, Univ. X
    # parameters: {"kn_N_m": 4e5, "damping": 0.3}
    # channel_width_m: 0.15
    time [s],retaining Fx [N],retaining Fz [N],base normal [kN/m]
    0.0,0.0,0.0,0.412
    0.005,0.0,0.0,0.415
    …

- Provenance: lines ``# key: value`` before the header (:data:`KEYS`; required: ``case``,
  ``code``, ``version``, ``who``). Unknown keys, a key given twice or an empty required value are
  errors. A ``#`` line that does not read ``# key: value`` (key: letters, digits, ``_``) is a
  comment.
- The header: the first line that is neither blank nor ``#``. Every column is ``NAME [UNIT]``:

  ==========================================  ===================  ====================================
  column                                      units                meaning
  ==========================================  ===================  ====================================
  ``time [s]``                                s, ms                time since release (required; must
                                                                   increase strictly)
  ``WALL Fx``, ``WALL Fy``, ``WALL Fz``       N, kN, N/m, kN/m     force vector components in the chute
                                                                   frame
  ``WALL normal``, ``WALL tangential``        N, kN, N/m, kN/m     F·n (compression > 0) and F·t with
                                                                   the wall's n, t
  ``kinetic_energy``, ``kinetic_energy_rot``  J                    (optional) kinetic energy
  ``front_x``                                 m                    (optional) largest x of the mass
  ``mass_lost``                               kg                   (optional) mass that left the domain
  ==========================================  ===================  ====================================

  WALL is one of :data:`cases.results.WALLS` (``base``, ``lateral_left``, ``lateral_right``,
  ``retaining``); per wall either vector components or normal/tangential, not both. The retaining
  wall's normal force (``retaining normal`` or ``retaining Fx``) is required; a wall or component
  that is not given is NaN in the result (never zero), listed under "not_given" in its provenance.
  Per-width units (N/m, kN/m) are multiplied by the channel width: the file's ``channel_width_m``
  if it gives one, else the case's ``geometry.chute_width_m`` (the provenance says which); that
  width is also the result's ``channel_width_m``, by which reports divide again.
- Sign convention (cases/results.py, cases/walls.py): the force exerted BY the grains ON the wall,
  summed over the wall, in the chute frame (x down the chute along its base, y across it, z normal
  to the base; base z = 0, lateral walls y = ±W/2, the retaining wall at x = x_wall with outward
  normal n = +x from the grains into it). Normal components: base n = −z, lateral_left n = −y,
  lateral_right n = +y, retaining n = +x; tangents: t = +x (base, lateral walls), t = +z (retaining:
  drag up the wall). A grain mass at rest on the base gives ``base Fz`` < 0, ``base normal`` > 0.
- Every cell a finite number (no NaN, no inf, no empty cell: leave a column out instead).
- The ``case`` line, the files read and the bounds on every line, cell, value and time (at least 3
  rows; times ≥ 0; |value| ≤ 1e15 in SI after conversion; …) are :mod:`cases.external_checks`'.

Snapshots (optional)
--------------------
Positions in the chute frame (m, origin: x = 0 at the back wall behind the sample, y = 0 on the
chute's centre line, z = 0 on the base), velocities in m/s, times since release in s.

- NPZ (``numpy.savez``; read with ``allow_pickle=False``): ``time_s`` (K,), strictly increasing,
  and per snapshot k = 0…K−1 the arrays ``position_m_<k>`` (N_k, 3), ``velocity_m_s_<k>`` (N_k, 3),
  ``mass_kg_<k>`` (N_k,), optionally ``volume_m3_<k>`` (N_k,), ``radius_m_<k>`` (N_k,),
  ``angular_velocity_rad_s_<k>`` (N_k, 3), ``stress_Pa_<k>`` (N_k, 3, 3), ``id_<k>`` (N_k,, integer),
  ``colour_<k>`` (N_k,, integer): the fields of :data:`cases.results.SNAPSHOT_FIELDS`.
- CSV: one row per point and snapshot, rows of one snapshot together, snapshots in increasing
  time; columns ``snapshot_time [s]``, ``x [m]``, ``y [m]``, ``z [m]``, ``vx [m/s]``, ``vy [m/s]``,
  ``vz [m/s]``, ``mass [kg]`` (required), ``id`` (integer), ``volume [m3]``, ``radius [m]``
  (optional). ``#`` lines before the header are comments.

A volume that is not given is NaN (compare does not use it). Errors (a missing key or column, an
unknown unit or wall, a time that does not increase, NaN, a cell that is not a number) raise
:class:`ExternalFormatError` naming the file, the line and column, the key and the value; the
command line exits 2.

Where imports live
------------------
``<results>/external/<case label slug>/<name>-<import hash>.h5``: several codes for one case side
by side, and one code's imports of several override sets (sweep points) too. The case is the one
the file names (``case`` + ``overrides``, or the command line's ``--case`` / ``--set``), loaded and
validated from the library as it is now. The import hash (:func:`import_hash`) is the case's
content hash without its description, reference and granbench's numerics blocks (which another code
does not use, and whose edits cannot change what it computed); :func:`imported_results` matches a
case on it and reports an import of the same case label and overrides whose hash differs as stale,
with the case keys that changed.
"""

from __future__ import annotations

import datetime as _dt
import difflib
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .loader import NO_VALUE, CaseError, load_case
from .schema import MAX_SNAPSHOTS
from .results import (EXTERNAL_NAME, EXTERNAL_PREFIX, SNAPSHOT_FIELDS, WALL_FRAME, WALLS,
                      ResultWriter, read_result, read_root_attrs, verify_result)
from . import external_checks as X     # the bounds and file rules of an import (issue 24)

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


# ------------------------------------------------------------------ reading the force file
@dataclass(frozen=True)
class Column:
    """One parsed header column: kind "time" | "force" | "scalar"; for a force the wall and the
    component; ``target`` the result column; ``factor`` to SI; ``per_width`` (× channel width)."""

    index: int        # 1-based
    text: str
    kind: str
    unit: str
    factor: float
    wall: str = ""
    component: str = ""
    target: str = ""
    per_width: bool = False


@dataclass
class ExternalData:
    """A checked import in memory, in SI units and the chute frame.

    ``time_s`` (T,), s; ``forces_N``: wall → (T, 3) force by the grains on the wall, N, NaN where the
    file gives no component; ``scalars``: result column → (T,) (only those given); ``snapshots``:
    [(time_s, {field: array})]; ``provenance``: what goes into the result's extra_json;
    ``warnings``: notes for the user (a case hash that changed, …)."""

    path: Path
    sha256: str
    keys: dict
    case: object
    channel_width_m: float
    time_s: np.ndarray
    forces_N: dict
    scalars: dict
    columns: tuple
    snapshots: list = field(default_factory=list)
    snapshots_path: Path | None = None
    snapshots_sha256: str = ""
    not_given: list = field(default_factory=list)
    provenance: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)


def _read_text(path: Path) -> tuple[str, str]:
    raw = X.read_regular(path, MAX_FILE_BYTES)   # a directory, device or FIFO is refused by what it is
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ExternalFormatError(path, f"not UTF-8 text (byte {e.start})") from None
    return text, hashlib.sha256(raw).hexdigest()


def _split(path: Path, text: str, with_keys: bool = True):
    """(provenance {key: (value, line)}, header (line, cells), data [(line, cells)])."""
    keys: dict[str, tuple[str, int]] = {}
    header = None
    data: list[tuple[int, list[str]]] = []
    max_rows = X.MAX_TIMESERIES_ROWS if with_keys else X.MAX_SNAPSHOT_CSV_ROWS
    for i, line in X.lines(text):   # one at a time: a file of blank lines costs no list of them
        X.check_line_length(path, i, line)
        if not line.strip():
            continue
        if header is None:
            if line.lstrip().startswith("#"):
                m = _PROV.match(line.strip())
                if m and with_keys:
                    k, v = m.group(1), m.group(2).strip()
                    if k not in KEYS:
                        raise ExternalFormatError(path, "unknown provenance key; known: " + ", ".join(KEYS)
                                                  + _hint(k, KEYS), line=i, key=k, value=v)
                    if k in keys:
                        raise ExternalFormatError(path, f"given twice (first on line {keys[k][1]})", line=i, key=k,
                                                  value=v)
                    keys[k] = (v, i)
                continue
            header = (i, X.cells(path, i, line))
            continue
        if line.lstrip().startswith("#"):
            raise ExternalFormatError(path, "a '#' line after the header: provenance and comments go above it",
                                      line=i, value=line.strip())
        data.append((i, X.cells(path, i, line)))
        if len(data) > max_rows:
            raise ExternalFormatError(path, f"more than {max_rows:,} data rows", line=i)
    if header is None:
        raise ExternalFormatError(path, "no header row (e.g. 'time [s],retaining normal [kN/m]') and no data")
    return keys, header, data


def _unit_error(path, line, col, text, unit, accepted):
    raise ExternalFormatError(path, f"unknown unit [{unit}]; accepted here: "
                              + ", ".join(f"[{u}]" for u in accepted), line=line, column=col, key=text, value=unit)


def _parse_column(path: Path, line: int, index: int, text: str) -> Column:
    m = _COLUMN.match(text)
    if not m:
        raise ExternalFormatError(path, "a column is NAME [UNIT], e.g. 'time [s]', 'retaining Fx [N]', "
                                  "'retaining normal [kN/m]'", line=line, column=index, key=text.strip())
    name, unit = " ".join(m.group(1).split()), m.group(2)
    if name == "time":
        if unit not in TIME_UNITS:
            _unit_error(path, line, index, text.strip(), unit, TIME_UNITS)
        return Column(index, text.strip(), "time", unit, TIME_UNITS[unit], target="time_s")
    if name in SCALARS:
        target, units = SCALARS[name]
        if unit not in units:
            _unit_error(path, line, index, text.strip(), unit, units)
        return Column(index, text.strip(), "scalar", unit, units[unit], target=target)
    parts = name.split(" ")
    if len(parts) == 2 and parts[1] in COMPONENTS:
        wall, comp = parts
        if wall not in WALLS:
            raise ExternalFormatError(path, f"unknown wall {wall!r}; walls: {', '.join(WALLS)}" + _hint(wall, WALLS),
                                      line=line, column=index, key=text.strip(), value=wall)
        if unit not in FORCE_UNITS:
            _unit_error(path, line, index, text.strip(), unit, FORCE_UNITS)
        factor, per_width = FORCE_UNITS[unit]
        return Column(index, text.strip(), "force", unit, factor, wall=wall, component=comp,
                      target=f"force_{wall}_N", per_width=per_width)
    if len(parts) == 2 and parts[0] in WALLS:
        raise ExternalFormatError(path, f"unknown force component {parts[1]!r}; components: {', '.join(COMPONENTS)}"
                                  + _hint(parts[1], COMPONENTS), line=line, column=index, key=text.strip(),
                                  value=parts[1])
    known = ["time", *(f"WALL {c}" for c in COMPONENTS), *SCALARS]
    raise ExternalFormatError(path, f"unknown column {name!r}; columns: {', '.join(known)} (WALL: "
                              f"{', '.join(WALLS)})" + _hint(name, ["time", *SCALARS,
                                                                    *(f"{w} {c}" for w in WALLS for c in COMPONENTS)]),
                              line=line, column=index, key=text.strip(), value=name)


def _numbers(path: Path, header_cells, data, integer_cols=()) -> np.ndarray:
    """The data cells as a (T, C) float array; every cell a finite number (``integer_cols``:
    indices whose cells must be integers)."""
    ncol = len(header_cells)
    out = np.empty((len(data), ncol))
    for r, (line, cells) in enumerate(data):
        if len(cells) != ncol:
            raise ExternalFormatError(path, f"{len(cells)} cells, the header has {ncol}", line=line)
        for c, cell in enumerate(cells):
            s = cell.strip()
            X.check_cell(path, line, c + 1, header_cells[c].strip(), s)
            try:
                v = float(s)
            except ValueError:
                raise ExternalFormatError(path, "not a number" if s else "empty cell (leave the column out "
                                          "instead)", line=line, column=c + 1, key=header_cells[c].strip(),
                                          value=cell) from None
            if not math.isfinite(v):
                raise ExternalFormatError(path, "NaN and inf are not allowed: leave out a column the code does "
                                          "not give", line=line, column=c + 1, key=header_cells[c].strip(),
                                          value=cell)
            if c in integer_cols and not v.is_integer():
                raise ExternalFormatError(path, "not an integer", line=line, column=c + 1,
                                          key=header_cells[c].strip(), value=cell)
            out[r, c] = v
    return out


def _number_key(path, keys, k, *, integer=False, positive=False, nonneg=False):
    if k not in keys:
        return None
    text, line = keys[k]
    try:
        v = int(text) if integer else float(text)
    except ValueError:
        raise ExternalFormatError(path, "not an integer" if integer else "not a number", line=line, key=k,
                                  value=text) from None
    if not math.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
        bound = " > 0" if positive else " ≥ 0" if nonneg else ""
        raise ExternalFormatError(path, "must be a finite number" + bound,
                                  line=line, key=k, value=text)
    return v


def _json_list(path, keys, k) -> list[str]:
    if k not in keys:
        return []
    text, line = keys[k]
    v = X.json_value(path, text, line, k)
    if not isinstance(v, list) or not all(isinstance(x, str) and "=" in x for x in v):
        raise ExternalFormatError(path, 'a JSON list of "block.key=value" strings, e.g. '
                                  '["geometry.inclination_deg=35"]',
                                  line=line, key=k, value=text)
    return v


def _load_the_case(path, keys, case_spec, overrides):
    spec = case_spec if case_spec else keys.get("case", ("", 0))[0]
    line = None if case_spec else keys.get("case", ("", None))[1]
    ovs = [*_json_list(path, keys, "overrides"), *overrides]
    # the file's case line may name the library or a case file beside it, nothing else (--case: any)
    load_spec = spec if case_spec else X.case_line_spec(path, spec, line)
    try:
        case = load_case(load_spec, ovs)
    except CaseError as e:
        raise ExternalFormatError(path, f"the case does not load: {e}", line=line,
                                  key="case" if not case_spec else "--case", value=spec) from None
    if not case.geometry.is_chute:
        raise ExternalFormatError(path, "imports are for chute cases (geometry.kind = 'chute'); a bodies case's "
                                  "torques and powers have no import format yet", line=line, key="case", value=spec)
    return spec, ovs, case


def read_external(csv_path, case_spec: str | None = None, overrides=(), snapshots=None) -> ExternalData:
    """Read and check a force file (and a snapshot file) of the import format.

    ``case_spec`` (the command line's ``--case``) replaces the file's ``case``; ``overrides``
    (``--set``) go after the file's ``overrides``. Raises :class:`ExternalFormatError` naming the
    file, line, column, key and value."""
    path = Path(csv_path)
    text, sha = _read_text(path)
    keys, (hline, hcells), data = _split(path, text)
    if "format" in keys and keys["format"][0] != FORMAT_VERSION:
        raise ExternalFormatError(path, f"unsupported format version; this reader knows {FORMAT_VERSION}",
                                  line=keys["format"][1], key="format", value=keys["format"][0])
    for k in REQUIRED_KEYS:
        if k == "case" and case_spec:
            continue
        if k not in keys or not keys[k][0]:
            raise ExternalFormatError(path, f"missing required provenance line '# {k}: …' ({KEYS[k][1]}); "
                                      f"required: {', '.join(REQUIRED_KEYS)}", line=keys.get(k, (0, None))[1], key=k)
    spec, ovs, case = _load_the_case(path, keys, case_spec, overrides)
    cols = [_parse_column(path, hline, i + 1, c) for i, c in enumerate(hcells)]
    seen: dict[tuple, Column] = {}
    for c in cols:
        ident = (c.kind, c.wall, c.component, c.target)
        if ident in seen:
            raise ExternalFormatError(path, f"the same quantity as column {seen[ident].index} "
                                      f"({seen[ident].text!r})", line=hline, column=c.index, key=c.text)
        seen[ident] = c
    time_cols = [c for c in cols if c.kind == "time"]
    if not time_cols:
        raise ExternalFormatError(path, "missing required column 'time [s]'", line=hline, key="time [s]")
    by_wall: dict[str, dict[str, Column]] = {}
    for c in cols:
        if c.kind == "force":
            by_wall.setdefault(c.wall, {})[c.component] = c
    for w, comps in by_wall.items():
        if set(comps) & set(VECTOR) and set(comps) & set(PROJECTED):
            raise ExternalFormatError(path, f"the {w} wall is given both as vector components ({', '.join(VECTOR)}) "
                                      f"and as {', '.join(PROJECTED)}: give one form per wall", line=hline,
                                      key=", ".join(c.text for c in comps.values()))
    n_ret, _ = (np.asarray(v) for v in WALL_FRAME["retaining"])
    ret = by_wall.get("retaining", {})
    k_ret = int(np.flatnonzero(n_ret)[0])
    if "normal" not in ret and VECTOR[k_ret] not in ret:
        raise ExternalFormatError(path, f"missing required column: the retaining wall's normal force "
                                  f"('retaining normal [UNIT]' or 'retaining {VECTOR[k_ret]} [UNIT]', "
                                  f"UNIT one of {', '.join(FORCE_UNITS)})", line=hline, key="retaining normal")
    X.check_row_count(path, len(data), hline, lower=not data)
    values = _numbers(path, hcells, data)
    tc = time_cols[0]
    t = values[:, tc.index - 1] * tc.factor if tc.factor != 1.0 else values[:, tc.index - 1].copy()
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        r = int(bad[0]) + 1
        raise ExternalFormatError(path, f"time must increase strictly (the row before, line {data[r - 1][0]}, has "
                                  f"{data[r - 1][1][tc.index - 1].strip()})", line=data[r][0], column=tc.index,
                                  key=tc.text, value=data[r][1][tc.index - 1].strip())
    X.check_values(path, t, data, tc.index, tc.text, f"× {tc.factor:g}")
    X.check_times(path, t, data, tc.index, tc.text)
    X.check_row_count(path, len(data), hline)
    width = _number_key(path, keys, "channel_width_m", positive=True)
    X.check_width(path, keys, width)
    width_from = "the file's channel_width_m"
    if width is None:
        width = float(case.geometry.chute_width_m)
        width_from = "the case's geometry.chute_width_m (the file gives no channel_width_m)"
    T = len(t)
    forces, not_given = {}, []
    for w in WALLS:
        F = np.full((T, 3), np.nan)
        comps = by_wall.get(w, {})
        n, tan = (np.asarray(v, float) for v in WALL_FRAME[w])
        for comp, c in comps.items():
            v = values[:, c.index - 1]
            with np.errstate(over="ignore", invalid="ignore"):   # an overflow is refused just below, naming the cell
                v = v * c.factor if c.factor != 1.0 else v.copy()
                if c.per_width:
                    v = v * width
            X.check_values(path, v, data, c.index, c.text, f"[{c.unit}] × {c.factor:g}"
                           + (f" × channel width {width:g} m" if c.per_width else "") + " → N")
            if comp in VECTOR:
                F[:, VECTOR.index(comp)] = v
            else:  # F = Fn n + Ft t: the registry's n and t are axis-aligned unit vectors
                d = n if comp == "normal" else tan
                k = np.flatnonzero(d)
                if len(k) != 1 or abs(d[k[0]]) != 1.0:
                    raise ExternalFormatError(path, f"the {w} wall's {comp} direction {tuple(d)} is not "
                                              "axis-aligned: give Fx, Fy, Fz", line=hline, column=c.index, key=c.text)
                F[:, k[0]] = v * d[k[0]]
        forces[w] = F
        missing = [VECTOR[i][1] for i in range(3) if np.isnan(F[:, i]).all()]
        if len(missing) == 3:
            not_given.append(f"force_{w}_N")
        elif missing:
            not_given.append(f"force_{w}_N[{','.join(missing)}]")
    scalars = {}
    for c in cols:
        if c.kind == "scalar":
            v = values[:, c.index - 1]
            scalars[c.target] = v * c.factor if c.factor != 1.0 else v.copy()
            X.check_values(path, scalars[c.target], data, c.index, c.text, f"[{c.unit}] × {c.factor:g}")
    not_given += [k for k in NAN_IF_ABSENT if k not in scalars]
    dt = _number_key(path, keys, "dt_s", positive=True)
    steps = _number_key(path, keys, "steps", integer=True, nonneg=True)
    wall_s = _number_key(path, keys, "wall_seconds", nonneg=True)
    X.check_bounded_key(path, keys, "dt_s", dt, float(t[-1] - t[0]), " s (the span of the force history)")
    X.check_bounded_key(path, keys, "steps", steps, X.MAX_STEPS)
    X.check_bounded_key(path, keys, "wall_seconds", wall_s, X.MAX_WALL_SECONDS, " s")
    warnings = []
    given_hash = keys.get("case_hash", (None, None))[0]
    if given_hash and given_hash != import_hash(case):
        warnings.append(f"{path}: the file was made for case hash {given_hash}; {case.label} now has "
                        f"{import_hash(case)} (the case was edited since): the import is filed under the current "
                        "case")
    params_text, params_line = keys.get("parameters", ("", 0))
    params = X.json_value(path, params_text, params_line, "parameters", text_ok=True) if params_text else None
    snaps, spath, ssha = [], None, ""
    if snapshots is not None:
        spath = Path(snapshots)
        snaps, ssha = read_snapshots(spath)
        X.check_snapshot_times(spath, snaps, t, path)
        if any(np.isnan(s["volume_m3"]).all() for _, s in snaps):
            not_given.append("snapshots.volume_m3")
    else:
        not_given.append("snapshots (runout, deposit centroid, impact depth and speed, dead zone, force balance "
                         "come out NaN)")
    given = {k: v for k, (v, _) in keys.items()}
    prov = {
        "import_format": FORMAT_VERSION, "code": given["code"], "version": given["version"], "who": given["who"],
        "parameters": params, "notes": given.get("notes", ""), "date": given.get("date", ""),
        "source": given.get("source", ""), "file": path.name, "file_sha256": sha,
        "snapshots_file": spath.name if spath else "", "snapshots_sha256": ssha,
        "case_spec": spec, "case_from": "--case" if case_spec else "the file's case key", "overrides": ovs,
        "case_hash_given": given_hash or "", "import_case_hash": import_hash(case), "columns": [c.text for c in cols],
        "channel_width_m": width, "channel_width_from": width_from,
        "dt_s": "the file's dt_s" if dt is not None else "not given (NaN)",
        "sampling_interval_s": float(np.median(np.diff(t))),
        "not_given": not_given, "warnings": warnings,
        "imported_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    prov["_dt"], prov["_steps"], prov["_wall_seconds"] = dt, steps, wall_s
    return ExternalData(path=path, sha256=sha, keys=given, case=case, channel_width_m=width, time_s=t,
                        forces_N=forces, scalars=scalars, columns=tuple(c.text for c in cols), snapshots=snaps,
                        snapshots_path=spath, snapshots_sha256=ssha, not_given=not_given, provenance=prov,
                        warnings=warnings)


# ------------------------------------------------------------------ snapshots
def read_snapshots(path) -> tuple[list, str]:
    """[(time_s, {field: array})] from an NPZ or CSV snapshot file (module docstring), and the
    file's SHA-256. Fields: those of :data:`cases.results.SNAPSHOT_FIELDS`; ``volume_m3`` NaN
    when not given."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return _read_npz(path)
    if path.suffix.lower() == ".csv":
        return _read_snapshot_csv(path)
    raise ExternalFormatError(path, "a snapshot file is .npz or .csv", key="--snapshots", value=path.suffix)


def _check_field(path, key, name, arr, n=None):
    unit, doc, shape, _ = SNAPSHOT_FIELDS[name]
    if arr.dtype.kind not in "biuf":
        raise ExternalFormatError(path, f"dtype {arr.dtype}: not numeric", key=key)
    if n is None:
        n = arr.shape[0] if arr.ndim else -1
    if arr.shape != (n,) + tuple(shape):
        raise ExternalFormatError(path, f"shape {arr.shape}, expected (N,) + {tuple(shape)} with the snapshot's "
                                  f"N = {n} ({name}: {doc}, {unit})", key=key)
    if name in INT_FIELDS:
        if arr.dtype.kind == "f" and not (np.isfinite(arr).all() and (arr == np.round(arr)).all()):
            raise ExternalFormatError(path, "not integers", key=key)
        X.check_snapshot_values(path, key, name, arr.astype(float))
        return arr.astype(np.int64)
    arr = arr.astype(float)
    if not np.isfinite(arr).all():
        if name == "volume_m3" and np.isnan(arr).all():
            return arr   # not given
        i = int(np.flatnonzero((~np.isfinite(arr.reshape(len(arr), -1))).any(axis=1))[0])
        raise ExternalFormatError(path, f"point {i} is not finite ({arr[i]!r}): NaN and inf are not allowed", key=key)
    X.check_snapshot_values(path, key, name, arr)
    return arr


def _read_npz(path: Path) -> tuple[list, str]:
    raw = X.read_regular(path, MAX_FILE_BYTES)   # read once: what is hashed is what is parsed
    sha = hashlib.sha256(raw).hexdigest()
    z = X.open_npz(path, raw)                    # a zip of .npy members, bounded once expanded
    if not hasattr(z, "files"):
        raise ExternalFormatError(path, "an .npy array, not an NPZ archive of named arrays")
    with z:
        names = set(z.files)
        if "time_s" not in names:
            raise ExternalFormatError(path, "missing array 'time_s' (K,): the snapshot times, s", key="time_s")
        try:
            times = np.asarray(X.npz_array(path, z, "time_s"), float)
        except ExternalError:
            raise
        except (ValueError, TypeError) as e:
            raise ExternalFormatError(path, f"unreadable ({e})", key="time_s") from None
        if times.ndim != 1 or len(times) > MAX_SNAPSHOTS:
            raise ExternalFormatError(path, f"must be a (K,) array of at most {MAX_SNAPSHOTS:,} times",
                                      key="time_s", value=list(times.shape))
        if times.ndim != 1 or not len(times) or not np.isfinite(times).all() or (np.diff(times) <= 0).any():
            raise ExternalFormatError(path, "must be a (K,) array of finite times increasing strictly", key="time_s",
                                      value=times.tolist()[:6])
        K = len(times)
        allowed = {"time_s"} | {f"{f}_{k}" for f in SNAPSHOT_FIELDS for k in range(K)}
        unknown = sorted(names - allowed)
        if unknown:
            raise ExternalFormatError(path, f"unknown array(s) {unknown[:5]}; arrays: time_s and <field>_<k> for "
                                      f"k = 0…{K - 1}, field one of {', '.join(SNAPSHOT_FIELDS)}", key=unknown[0])
        snaps = []
        for k in range(K):
            fields = {}
            for f in REQUIRED_SNAPSHOT_FIELDS:
                if f"{f}_{k}" not in names:
                    raise ExternalFormatError(path, f"missing array of snapshot {k} (t = {times[k]!r} s); required "
                                              f"per snapshot: {', '.join(REQUIRED_SNAPSHOT_FIELDS)}", key=f"{f}_{k}")
            mass = X.npz_array(path, z, f"mass_kg_{k}")
            n = int(mass.shape[0]) if mass.ndim else -1
            for f in SNAPSHOT_FIELDS:
                key = f"{f}_{k}"
                if key in names:
                    fields[f] = _check_field(path, key, f, X.npz_array(path, z, key), n)
            fields.setdefault("volume_m3", np.full(n, np.nan))
            snaps.append((float(times[k]), fields))
    return snaps, sha


def _read_snapshot_csv(path: Path) -> tuple[list, str]:
    text, sha = _read_text(path)
    _, (hline, hcells), data = _split(path, text, with_keys=False)
    cols = {}
    for i, cell in enumerate(hcells):
        s = cell.strip()
        m = _COLUMN.match(s)
        name, unit = (" ".join(m.group(1).split()), m.group(2)) if m else (s, "")
        if name not in SNAP_CSV:
            raise ExternalFormatError(path, f"unknown snapshot column {name!r}; columns: "
                                      + ", ".join(f"{k} [{next(iter(v[2]))}]" if next(iter(v[2])) else k
                                                  for k, v in SNAP_CSV.items()) + _hint(name, SNAP_CSV),
                                      line=hline, column=i + 1, key=s, value=name)
        if not m and name != "id":
            raise ExternalFormatError(path, "a column is NAME [UNIT], e.g. 'x [m]'", line=hline, column=i + 1, key=s)
        if unit not in SNAP_CSV[name][2]:
            _unit_error(path, hline, i + 1, s, unit, [u for u in SNAP_CSV[name][2] if u])
        if name in cols:
            raise ExternalFormatError(path, f"the same column as column {cols[name] + 1}", line=hline, column=i + 1,
                                      key=s)
        cols[name] = i
    for name, (_, _, _, req) in SNAP_CSV.items():
        if req and name not in cols:
            unit = next(iter(SNAP_CSV[name][2]))
            raise ExternalFormatError(path, f"missing required column '{name} [{unit}]'", line=hline,
                                      key=f"{name} [{unit}]")
    if not data:
        raise ExternalFormatError(path, "no data rows", line=hline)
    values = _numbers(path, hcells, data, integer_cols=(cols["id"],) if "id" in cols else ())
    for name, i in cols.items():   # magnitudes; masses, volumes and radii > 0: naming the cell
        X.check_values(path, values[:, i], data, i + 1, hcells[i].strip(), "as written",
                       positive=SNAP_CSV[name][0] in X.POSITIVE_FIELDS)
    t = values[:, cols["snapshot_time"]]
    starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
    bad = np.flatnonzero(np.diff(t[starts]) <= 0)
    if len(bad):
        r = int(starts[bad[0] + 1])
        raise ExternalFormatError(path, "snapshot times must increase strictly, the rows of one snapshot together",
                                  line=data[r][0], column=cols["snapshot_time"] + 1, key=hcells[cols["snapshot_time"]],
                                  value=data[r][1][cols["snapshot_time"]].strip())
    if len(starts) > MAX_SNAPSHOTS:
        raise ExternalFormatError(path, f"{len(starts):,} snapshots; at most {MAX_SNAPSHOTS:,} are allowed",
                                  line=data[int(starts[MAX_SNAPSHOTS])][0])
    snaps = []
    for a, b in zip(starts, [*starts[1:], len(t)]):
        blk = values[a:b]
        n = b - a
        fields = {"position_m": np.empty((n, 3)), "velocity_m_s": np.empty((n, 3))}
        for name, i in cols.items():
            f, comp, units, _ = SNAP_CSV[name]
            if f == "time_s":
                continue
            v = blk[:, i]
            if comp is None:
                fields[f] = v.astype(np.int64) if f == "id" else v.copy()
            else:
                fields[f][:, comp] = v
        fields.setdefault("volume_m3", np.full(n, np.nan))
        snaps.append((float(t[a]), fields))
    return snaps, sha


# ------------------------------------------------------------------ writing the result
@dataclass(frozen=True)
class ImportReport:
    """What :func:`import_external` wrote: the result file, the solver name, the case, the counts,
    what the file does not give and the warnings."""

    path: Path
    solver: str
    case_label: str
    case_hash: str
    rows: int
    snapshots: int
    not_given: tuple
    warnings: tuple


def write_external(data: ExternalData, name: str, results_dir, force: bool = False) -> Path:
    """Write ``data`` as the result file of the import ``name`` (:func:`external_path`) through
    :class:`cases.results.ResultWriter`; an existing import of that name and case is refused
    (:class:`ExternalError`) unless ``force``. Returns the path."""
    path = external_path(results_dir, data.case, name)
    if os.path.lexists(path):
        if path.is_symlink():
            raise ExternalError(path, "is a symbolic link: refusing it (symlinks in a results folder are never "
                                      "followed); remove it")
        if not force:
            raise ExternalError(path, f"an import named {name!r} of {data.case.label} (case hash "
                                      f"{import_hash(data.case)}) exists; pass --force to replace it",
                                key="name", value=name)
    prov = {k: v for k, v in data.provenance.items() if not k.startswith("_")}
    dt, steps, wall_s = data.provenance["_dt"], data.provenance["_steps"], data.provenance["_wall_seconds"]
    solver = EXTERNAL_PREFIX + name
    w = ResultWriter(path, case=data.case, solver=solver, solver_version=data.keys["version"],
                     numerics={"external_code": data.keys["code"], "parameters": prov["parameters"]},
                     dt=math.nan if dt is None else dt,
                     dt_reason=("the external code's time step (the file's dt_s)" if dt is not None
                                else "not given by the external code"),
                     channel_width_m=data.channel_width_m, extra={"external": prov})
    ok = False
    try:
        T = len(data.time_s)
        nan = np.full(T, np.nan)
        cols = {k: data.scalars.get(k, nan) for k in NAN_IF_ABSENT}
        cols.update({k: v for k, v in data.scalars.items() if k not in cols})
        for i in range(T):
            row = {"time_s": data.time_s[i], **{k: v[i] for k, v in cols.items()}}
            for wl, F in data.forces_N.items():
                row[f"force_{wl}_N"] = F[i]
            w.append_timeseries(**row)
        for t, fields in data.snapshots:
            w.write_snapshot(t, **fields)
        ok = True
    finally:
        if not ok:  # nothing half-written stays in the results folder
            bad = w.close(completed=False, failure="import failed")
            if bad.exists() and not bad.is_symlink():
                bad.unlink()
    return w.close(completed=True, steps=int(steps or 0),
                   attrs={"wall_seconds": math.nan if wall_s is None else float(wall_s)})


def import_external(csv_path, name: str, results_dir, case_spec: str | None = None, overrides=(),
                    snapshots=None, force: bool = False) -> ImportReport:
    """Read, check and write one import (``granbench import``): the force file ``csv_path``
    (and ``snapshots``, NPZ or CSV) as the result of solver ``external:<name>`` in
    ``<results_dir>/external/…``. Raises :class:`ExternalError` (a :class:`cases.loader.CaseError`)."""
    check_name(name)
    data = read_external(csv_path, case_spec, overrides, snapshots)
    p = write_external(data, name, results_dir, force)
    return ImportReport(p, EXTERNAL_PREFIX + name, data.case.label, import_hash(data.case), len(data.time_s),
                        len(data.snapshots), tuple(data.not_given), tuple(data.warnings))


# ------------------------------------------------------------------ finding imports
class ImportedResults(dict):
    """solver name (``external:<name>``) → result file of the imports that match a case's
    :func:`import_hash`; ``.stale``: solver name → (path, why) of imports of the same case label and overrides
    whose case hash differs (the case was edited since), or that do not read back whole, for the
    names with no current import."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.stale: dict[str, tuple[Path, str]] = {}


_FILE = re.compile(r"^(.+)-([0-9a-f]{16})\.h5$")


def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _case_changes(old_json: str, case, limit: int = 4) -> str:
    try:
        old = json.loads(old_json)
        for k in IMPORT_HASH_DROPS:
            old.pop(k, None)
        a, b = _flatten(old), _flatten(_import_dict(case))
    except (TypeError, ValueError, AttributeError):
        return ""
    keys = sorted(k for k in set(a) | set(b) if a.get(k, "∅") != b.get(k, "∅"))
    out = [f"{k} {a.get(k, '∅')!r}→{b.get(k, '∅')!r}" for k in keys[:limit]]
    if len(keys) > limit:
        out.append(f"… {len(keys) - limit} more")
    return "; ".join(out)


def _stored_import_hash(case_json: str) -> str | None:
    """:func:`import_hash` of the case a result file stores (its canonical JSON), None if unreadable."""
    try:
        d = json.loads(case_json)
        for k in IMPORT_HASH_DROPS:
            d.pop(k, None)
    except (TypeError, ValueError, AttributeError):
        return None
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def imported_results(results_dir, case) -> ImportedResults:
    """The imports of ``case`` in ``results_dir`` (see :class:`ImportedResults`): solver name
    (``external:<name>``) → result file, for those whose stored case has ``case``'s
    :func:`import_hash` (the case's content without its description, reference and numerics:
    editing a citation does not stale an import), newest first per name; ``.stale``: solver name →
    (path, why) for the names without such an import that have one of the same case label and
    overrides with another hash (why: the case keys that changed) or one that does not read back
    whole (why: the damage). Imports of other override sets (other sweep points) are neither.
    Symlinks are not followed; nothing is unpickled."""
    folder = external_folder(results_dir, case)
    out = ImportedResults()
    if not folder.is_dir() or folder.is_symlink():
        return out
    mine = sorted(case.overrides)
    want = import_hash(case)
    stale: dict[str, tuple[Path, str]] = {}
    files = []
    for p in folder.iterdir():
        m = _FILE.match(p.name)
        if not m or p.is_symlink() or not p.is_file():
            continue
        files.append((p.stat().st_mtime_ns, p.name, p))
    for _, _, p in sorted(files, reverse=True):
        a = read_root_attrs(p, ("case_json", "overrides_json"))
        if a is None or not str(a.get("solver", "")).startswith(EXTERNAL_PREFIX) or not a.get("completed"):
            continue
        solver = a["solver"]
        try:
            ov = sorted(json.loads(a.get("_overrides_json") or "[]"))
        except (TypeError, ValueError):
            ov = None
        have = _stored_import_hash(a.get("_case_json", ""))
        if have == want:
            if solver in out:
                continue
            bad = verify_result(p)
            if bad:   # damaged, or written without checksums: never read as data (docs/DECISIONS.md)
                stale.setdefault(solver, (p, f"{p.name}: {bad}; re-import it"))
                continue
            out[solver] = p
        elif a.get("case_label") == case.label and ov == mine and solver not in stale:
            diff = _case_changes(a.get("_case_json", ""), case)
            stale[solver] = (p, f"the case changed since the import (case hash {have} → {want}"
                                + (f": {diff}" if diff else "") + "); re-import it")
    out.stale = {s: v for s, v in stale.items() if s not in out}
    return out


# ------------------------------------------------------------------ exporting our results
def _r(v) -> str:
    """Shortest text that reads back as the same float64 (Python's repr): an exact round trip."""
    return repr(float(v))


def export_csv(result_path, csv_path, snapshots_path=None, *, who: str | None = None, notes: str = "",
               code: str | None = None) -> tuple[Path, Path | None, list[str]]:
    """Write the granbench result ``result_path`` in the import format: the force file ``csv_path``
    (every wall's vector in N, the kinetic energy, front and mass lost, each value as the shortest
    decimal that reads back as the same float64) and, if ``snapshots_path`` is given, the snapshots
    as NPZ (float64 as stored). Importing the two gives the same measures (compare.metrics) as the
    result itself. Returns (csv path, NPZ path or None, notes about columns left out: a column with a
    non-finite value is left out, so it imports as "not given")."""
    if snapshots_path is not None and Path(snapshots_path).suffix != ".npz":
        raise ExternalError(snapshots_path, "the snapshot file of an export is .npz", key="--snapshots",
                            value=Path(snapshots_path).suffix)
    r = read_result(result_path)
    if not r.case.geometry.is_chute:
        raise ExternalError(result_path, "only chute results have an export format (bodies cases have none yet)")
    csv_path = Path(csv_path)
    a = r.attrs
    ext = r.extra.get("external", {}) if isinstance(r.extra, dict) else {}
    spec = a.get("target_spec") or ext.get("case_spec") or r.case.label
    ts = r.timeseries
    header = ["time [s]"]
    columns = [np.asarray(ts["time_s"], float)]
    left_out = []
    for w in WALLS:
        key = f"force_{w}_N"
        if key not in ts:
            left_out.append(f"{key}: not in the result")
            continue
        F = np.asarray(ts[key], float)
        for i, comp in enumerate(VECTOR):
            if np.isfinite(F[:, i]).all():
                header.append(f"{w} {comp} [N]")
                columns.append(F[:, i])
            else:
                left_out.append(f"{w} {comp}: not finite everywhere (not given)")
    for name, (col, units) in SCALARS.items():
        if col in ts and np.isfinite(ts[col]).all():
            header.append(f"{name} [{next(iter(units))}]")
            columns.append(np.asarray(ts[col], float))
        elif col in ts:
            left_out.append(f"{name}: not finite everywhere (not given)")
    src = Path(result_path)
    lines = [f"# format: {FORMAT_VERSION}",
             "# (granbench external result format: README \"Importing another code's results\")",
             f"# case: {spec}",
             f"# overrides: {json.dumps(list(r.case.overrides))}",
             f"# case_hash: {ext.get('import_case_hash') or import_hash(r.case)}",
             f"# code: {code or ext.get('code') or 'granbench ' + r.solver}",
             f"# version: {a.get('solver_version', '')}",
             f"# who: {who or ext.get('who') or 'granbench export'}",
             f"# date: {a.get('end_time', '')}",
             f"# source: {src.name} (sha256 {hashlib.sha256(src.read_bytes()).hexdigest()}, "
             f"git {a.get('git_commit', '')})",
             f"# parameters: {json.dumps(r.numerics, sort_keys=True)}",
             f"# channel_width_m: {_r(r.channel_width_m)}"]
    if math.isfinite(float(a.get("dt_s", math.nan))):
        lines.append(f"# dt_s: {_r(a['dt_s'])}")
    lines.append(f"# steps: {int(a.get('steps', 0))}")
    if math.isfinite(float(a.get("wall_seconds", math.nan))):
        lines.append(f"# wall_seconds: {_r(a['wall_seconds'])}")
    note = " ".join(x for x in (notes, ("left out: " + "; ".join(left_out)) if left_out else "") if x)
    if note:
        lines.append(f"# notes: {' '.join(note.split())}")
    lines.append(",".join(header))
    data = np.stack(columns, axis=1)
    lines += [",".join(_r(v) for v in row) for row in data]
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = csv_path.with_name(csv_path.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, csv_path)
    npz = None
    if snapshots_path is not None:
        npz = Path(snapshots_path)
        arrays = {"time_s": np.array([s.time_s for s in r.snapshots], float)}
        for k, s in enumerate(r.snapshots):
            for f, v in s.fields.items():
                if f in SNAPSHOT_FIELDS:
                    arrays[f"{f}_{k}"] = np.asarray(v)
        npz.parent.mkdir(parents=True, exist_ok=True)
        tmpz = npz.with_name(npz.stem + ".tmp.npz")
        np.savez_compressed(tmpz, **arrays)
        os.replace(tmpz, npz)
    return csv_path, npz, left_out


def external_info(result) -> dict:
    """The import provenance of a result (``extra_json["external"]``), {} for our own solvers' results."""
    extra = getattr(result, "extra", {}) or {}
    return dict(extra.get("external", {})) if isinstance(extra, dict) else {}


__all__ = ["EXTERNAL_DIR", "FORMAT_VERSION", "KEYS", "ExternalData", "ExternalError", "ExternalFormatError",
           "ImportReport", "ImportedResults", "check_name", "export_csv", "external_folder", "external_info",
           "external_path", "import_external", "imported_results", "read_external", "read_snapshots",
           "write_external"]
