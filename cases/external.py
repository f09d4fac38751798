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

Modules
-------
This module writes an import (:func:`import_external`), finds the imports of a case
(:func:`imported_results`) and exports our results (:func:`export_csv`); the format's words, its
errors and the filing of an import are :mod:`cases.external_format`'s, the CSV text level
:mod:`cases.external_csv`'s, the force file's reader :mod:`cases.external_read`'s, the snapshot
reader :mod:`cases.external_snapshots`'s and the bounds :mod:`cases.external_checks`' (the public
names of the first four are re-exported here).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .results import (EXTERNAL_PREFIX, SNAPSHOT_FIELDS, WALLS, ResultWriter, read_result, read_root_attrs,
                      verify_result)
from .external_format import (COMPONENTS, EXTERNAL_DIR, FORCE_UNITS, FORMAT_VERSION,  # noqa: F401 (re-exported)
                              IMPORT_HASH_DROPS, INT_FIELDS, KEYS, MAX_FILE_BYTES, NAN_IF_ABSENT, PROJECTED,
                              REQUIRED_KEYS, REQUIRED_SNAPSHOT_FIELDS, RESERVED_WORDS, SCALARS, SNAP_CSV,
                              TIME_UNITS, VECTOR, ExternalError, ExternalFormatError, _import_dict, check_name,
                              external_folder, external_path, import_hash, reserved_names, slug)
from .external_read import Column, ExternalData, read_external  # noqa: F401 (re-exported)
from .external_snapshots import read_snapshots  # noqa: F401 (re-exported)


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
