"""The result file: one HDF5 file per solver run (DESIGN.md §4).

Names, units and the schema version are defined here once; both solvers write
through :class:`ResultWriter` and compare reads through :func:`read_result`. This
module is the writer; the names are :mod:`cases.results_layout`'s and the reader
:mod:`cases.results_read`'s, both re-exported here.

Layout::

    /                      attrs: schema_version, case_name, case_variant, case_hash,
                           solver, solver_version, git_commit, start_time, end_time,
                           wall_seconds, dt_s, dt_reason, steps, completed, failure,
                           channel_width_m
    /provenance            attrs: case_json (canonical case), numerics_json, extra_json
    /timeseries/<column>   one row per output interval (see TIMESERIES)
    /snapshots/<k>         attrs: time_s; datasets per point (see SNAPSHOT_FIELDS)

Wall forces are the force exerted BY the grains ON each wall, in N, in the
chute frame. The writer stores the vector and derives, with the wall's outward
normal n (from the grains into the wall) and tangent t of :data:`WALL_FRAME`,
the normal component F·n (compression positive) and the tangential one F·t.

A bodies case (``geometry.kind = "bodies"``) carries no chute wall columns; instead, per body B of
the case, ``body_B_force_N`` (force by the grains on it, N), ``body_B_torque_Nm`` (their torque about
the body's centre, N·m) and ``body_B_power_W`` (the power the body gives the grains, W), interval
means (:data:`BODY_COLUMNS`).

An imported result (solver ``external:<name>``: another code's or an experiment's, written by
:mod:`cases.external`) has the same layout; a column or force component the other code does not give
is NaN (its /provenance extra_json lists them under "not_given"), and a NaN component where a wall's
n or t is 0 does not enter that wall's normal or tangential force.

A file is written as ``NAME.h5.tmp`` and renamed to ``NAME.h5`` on a completed
close; a failed run is renamed to ``NAME.incomplete.h5`` with ``completed =
False`` and the failure message; a killed run leaves only the ``.tmp`` file.

Integrity (DESIGN §4): every dataset carries HDF5's fletcher32 checksum (the
filter changes the file's bytes, never the values read back), and at close the
writer stores a SHA-256 digest of every attribute and of the layout (object
names, shapes, dtypes) as the root attribute ``integrity_sha256``; the
``target_*`` attributes the runner's worker stamps afterwards are left out of
it. :func:`verify_result` reads everything back and names what is damaged;
:func:`read_result` raises :class:`ResultFormatError` naming the file when a
checksum or the digest does not match.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import subprocess
import time
from pathlib import Path

import h5py
import numpy as np

from . import environment
from .loader import case_from_json
from .results_layout import (BODY_COLUMNS, DERIVED_TIMESERIES, DIGEST_ATTR,  # noqa: F401 (re-exported)
                             EXTERNAL_NAME, EXTERNAL_PREFIX, G_PROVENANCE, G_SNAPSHOTS, G_TIMESERIES,
                             RECORDED_ATTRS, SCHEMA_VERSION, SNAPSHOT_FIELDS, SUPPORTED_VERSIONS, TIMESERIES,
                             UNSEALED_PREFIX, WALL_COLUMNS, WALL_FRAME, WALLS, body_column, check_solver,
                             column_spec, is_external, is_physics_attr, physics_attrs)
from .results_read import (RERUN, UNCHECKED, IncompleteResultError, Result,  # noqa: F401 (re-exported)
                           ResultFormatError, Snapshot, attrs_digest, read_result, read_root_attrs,
                           verify_result)

_CHUNK_ROWS = 256
CHECKSUM = {"fletcher32": True}          # on every dataset the writer creates


def _project(F: np.ndarray, d: np.ndarray) -> np.ndarray:
    """F·d of a (T, 3) force history along a unit direction d (3,). A component that is NaN where
    d is 0 does not enter (an imported result that gives only some components: cases/external.py);
    finite data take exactly the plain product F @ d."""
    if np.isnan(F).any():
        F = np.where(np.isnan(F) & (d == 0), 0.0, F)
    return F @ d


def package_source_hash(folder: Path | str, digits: int = 16) -> str:
    """SHA-256 (first ``digits`` hex) of every ``*.py`` directly in ``folder``, file
    name and bytes in name order: the version of a solver's code that made a result."""
    h = hashlib.sha256()
    for p in sorted(Path(folder).glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:digits]


def solver_version(folder: Path | str) -> str:
    """The version string a solver writes into its results: the project's release and the hash of
    the solver package's source, ``<release>+<12 hex>`` (e.g. ``0.1.0+3f2a…``), the same form for
    DEM and MPM."""
    from . import __version__
    return f"{__version__}+{package_source_hash(folder, 12)}"


def git_commit(repo: Path | None = None) -> str:
    """HEAD of the repository holding this package, '+dirty' if modified, else 'unknown'."""
    repo = repo or Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        if not head:
            return "unknown"
        # --no-optional-locks: a plain status refreshes the index and takes .git/index.lock, which made
        # a user's `git commit` beside a run fail ("index.lock exists"); this read writes nothing
        dirty = subprocess.run(["git", "--no-optional-locks", "status", "--porcelain", "--untracked-files=no"],
                               cwd=repo,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def final_path(path: Path | str) -> Path:
    p = Path(path)
    return p if p.suffix == ".h5" else p.with_suffix(".h5")


def tmp_path(path: Path | str) -> Path:
    return final_path(path).with_suffix(".h5.tmp")


def incomplete_path(path: Path | str) -> Path:
    return final_path(path).with_suffix(".incomplete.h5")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


class ResultWriter:
    """Write one run's result file; use as a context manager.

    Parameters: ``path`` (final ``.h5`` name), ``case`` (a :class:`cases.schema.Case`),
    ``solver`` (a registered solver or "external:<name>": :func:`check_solver`), ``solver_version``,
    ``numerics`` (dict of what the solver actually used), ``dt`` (s) and ``dt_reason``, ``channel_width_m`` (the
    model's own width, by which forces are divided per unit width),
    ``wall_pressure_edges_m`` (bin edges over the retaining wall's height, m).
    """

    def __init__(self, path, *, case, solver: str, solver_version: str, numerics: dict,
                 dt: float, dt_reason: str, channel_width_m: float,
                 wall_pressure_edges_m=None, extra: dict | None = None):
        check_solver(solver)
        self.path = final_path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = tmp_path(self.path)
        for p in (self.tmp, incomplete_path(self.path)):
            if p.is_symlink() or p.exists():  # a symlink is removed, never written through
                p.unlink()
        self._t0 = time.time()
        self._f = h5py.File(self.tmp, "w")
        a = self._f.attrs
        a.update(dict(schema_version=SCHEMA_VERSION, case_name=case.name, case_variant=case.variant or "",
                      case_label=case.label, case_hash=case.content_hash, solver=solver,
                      solver_version=str(solver_version), git_commit=git_commit(), start_time=_now(),
                      end_time="", wall_seconds=0.0, dt_s=float(dt), dt_reason=str(dt_reason), steps=0,
                      completed=False, failure="", channel_width_m=float(channel_width_m)))
        if not is_external(solver):   # what made it (cases.environment); an import names its own code
            a.update(environment.describe())
        prov = self._f.create_group(G_PROVENANCE)
        prov.attrs["case_json"] = case.to_json()
        prov.attrs["overrides_json"] = json.dumps(list(case.overrides))
        prov.attrs["numerics_json"] = json.dumps(numerics, sort_keys=True, default=_json_default)
        prov.attrs["extra_json"] = json.dumps(extra or {}, sort_keys=True, default=_json_default)
        ts = self._f.create_group(G_TIMESERIES)
        if wall_pressure_edges_m is not None:
            ts.attrs["wall_pressure_edges_m"] = np.asarray(wall_pressure_edges_m, float)
        self._f.create_group(G_SNAPSHOTS)
        self._set_columns(case)
        self._buf: list[dict] = []
        self._rows = 0
        self._nsnap = 0
        self._closed = False

    def _set_columns(self, case):
        """The columns this case's rows carry: the chute walls' forces (chute) or every body's
        force, torque and power (bodies), besides the solver columns of TIMESERIES."""
        self._bodies = tuple(b.name for b in case.bodies)
        self._required = {k for k, v in TIMESERIES.items() if v[3]}
        if not case.geometry.is_chute:
            self._required -= set(WALL_COLUMNS)
            self._required |= {body_column(b, q) for b in self._bodies for q in BODY_COLUMNS}

    @classmethod
    def reopen(cls, path, tmp, wall_seconds_so_far: float = 0.0) -> "ResultWriter":
        """Continue writing an existing in-progress file ``tmp`` (checkpoint resume).

        ``path`` is the final name the file will get; rows and snapshots already
        in ``tmp`` are kept and new ones appended after them; ``wall_seconds``
        at close counts the earlier attempt's ``wall_seconds_so_far`` too.
        """
        w = cls.__new__(cls)
        w.path, w.tmp = final_path(path), Path(tmp)
        w._t0 = time.time() - float(wall_seconds_so_far)
        w._f = h5py.File(w.tmp, "a")
        w._set_columns(case_from_json(w._f[G_PROVENANCE].attrs["case_json"], w.tmp))
        ts = w._f[G_TIMESERIES]
        w._rows = int(ts["time_s"].shape[0]) if "time_s" in ts else 0
        w._nsnap = len(w._f[G_SNAPSHOTS])
        w._buf = []
        w._closed = False
        if "env_numpy" in w._f.attrs:
            moved = environment.differences(w._f.attrs)
            if moved:   # the run goes on elsewhere: say so beside the first environment's record
                w._f.attrs["env_resumed_in_other"] = "; ".join(moved)
        return w

    # ------------------------------------------------------------ rows
    def append_timeseries(self, **row):
        """Append one row: scalars, or arrays of the declared trailing shape."""
        unknown = sorted(k for k in row if column_spec(k, self._bodies) is None)
        if unknown:
            raise KeyError(f"unknown time-series column(s) {unknown}; declared: {sorted(TIMESERIES)} and "
                           f"body_<name>_{{{','.join(BODY_COLUMNS)}}} for the bodies {list(self._bodies)}")
        if self._buf and set(row) != set(self._buf[0]):
            raise KeyError("every time-series row must carry the same columns "
                           f"(first row: {sorted(self._buf[0])}, this row: {sorted(row)})")
        if not self._buf and self._rows == 0:
            missing = sorted(k for k in self._required if k not in row)
            if missing:
                raise KeyError(f"required time-series column(s) missing: {missing}")
        self._buf.append({k: np.asarray(v, dtype=float) for k, v in row.items()})
        if len(self._buf) >= _CHUNK_ROWS:
            self.flush()

    def flush(self):
        """Write buffered rows to disk (also derives normal/tangential wall forces) and
        flush the HDF5 file, so a copy of ``self.tmp`` taken now is complete."""
        if not self._buf:
            self._f.flush()
            return
        ts = self._f[G_TIMESERIES]
        cols = {k: np.stack([r[k] for r in self._buf]) for k in self._buf[0]}
        for w in WALLS:
            key = f"force_{w}_N"
            if key in cols:
                n, t = (np.asarray(v) for v in WALL_FRAME[w])
                cols[f"force_{w}_normal_N"] = _project(cols[key], n)
                cols[f"force_{w}_tangential_N"] = _project(cols[key], t)
        n_new = len(self._buf)
        for k, v in cols.items():
            if k not in ts:
                unit, doc = (column_spec(k, self._bodies) or DERIVED_TIMESERIES[k])[:2]
                d = ts.create_dataset(k, shape=(0,) + v.shape[1:], maxshape=(None,) + v.shape[1:],
                                      dtype="f8", chunks=(_CHUNK_ROWS,) + v.shape[1:], **CHECKSUM)
                d.attrs["unit"], d.attrs["doc"] = unit, doc
            d = ts[k]
            d.resize(self._rows + n_new, axis=0)
            d[self._rows:] = v
        self._rows += n_new
        self._buf.clear()
        self._f.flush()

    # ------------------------------------------------------------ snapshots
    def write_snapshot(self, time_s: float, **fields):
        """Write the points at ``time_s``: position_m (N,3), velocity_m_s (N,3), mass_kg (N,), …"""
        unknown = set(fields) - set(SNAPSHOT_FIELDS)
        if unknown:
            raise KeyError(f"unknown snapshot field(s) {sorted(unknown)}; declared: {sorted(SNAPSHOT_FIELDS)}")
        missing = [k for k, v in SNAPSHOT_FIELDS.items() if v[3] and k not in fields]
        if missing:
            raise KeyError(f"required snapshot field(s) missing: {missing}")
        n = len(np.asarray(fields["mass_kg"]))
        g = self._f[G_SNAPSHOTS].create_group(f"{self._nsnap:05d}")
        g.attrs["time_s"] = float(time_s)
        for k, v in fields.items():
            unit, doc, shape, _ = SNAPSHOT_FIELDS[k]
            arr = np.asarray(v, dtype=np.int64 if k in ("id", "colour") else float)
            if arr.shape != (n,) + shape:
                raise ValueError(f"snapshot field {k} has shape {arr.shape}, expected {(n,) + shape}")
            d = g.create_dataset(k, data=arr, compression="gzip", compression_opts=4, shuffle=True,
                                 **CHECKSUM)
            d.attrs["unit"], d.attrs["doc"] = unit, doc
        self._nsnap += 1
        self._f.flush()

    # ------------------------------------------------------------ closing
    def close(self, completed: bool = True, steps: int = 0, failure: str = "", attrs: dict | None = None) -> Path:
        """Finish the file; returns its final path (``.h5`` or ``.incomplete.h5``)."""
        if self._closed:
            return self.path if completed else incomplete_path(self.path)
        self.flush()
        a = self._f.attrs
        a["completed"] = bool(completed)
        a["steps"] = int(steps)
        a["failure"] = str(failure)
        a["end_time"] = _now()
        a["wall_seconds"] = time.time() - self._t0
        for k, v in (attrs or {}).items():
            a[k] = v if isinstance(v, (int, float, str, bool, np.ndarray)) else json.dumps(v, default=_json_default)
        a[DIGEST_ATTR] = attrs_digest(self._f)
        self._f.close()
        self._closed = True
        dest = self.path if completed else incomplete_path(self.path)
        os.replace(self.tmp, dest)
        return dest

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self._closed:
            if exc_type is None:
                self.close(completed=True, steps=self._f.attrs["steps"])
            else:
                self.close(completed=False, steps=self._f.attrs["steps"], failure=f"{exc_type.__name__}: {exc}")
        return False

    @property
    def wall_seconds(self) -> float:
        """Wall-clock seconds of this run so far (s), including earlier runs before a resume."""
        return time.time() - self._t0

    def set_steps(self, steps: int):
        self._f.attrs["steps"] = int(steps)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer, np.floating, np.bool_)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")
