"""The result file: one HDF5 file per solver run (DESIGN.md §4).

Names, units and the schema version are defined here once; both solvers write
through :class:`ResultWriter` and compare reads through :func:`read_result`.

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
import re
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from . import environment
from . import integrity
from .loader import CaseError, case_from_json
from .schema import Case
from .walls import REPORTED, wall

SCHEMA_VERSION = "1.0"
SUPPORTED_VERSIONS = ("1.0",)

G_PROVENANCE = "provenance"
G_TIMESERIES = "timeseries"
G_SNAPSHOTS = "snapshots"

# the walls whose forces a result file carries, in column order, and their frame:
# wall → (outward normal: from the grains into the wall, tangent for the tangential
# component), both from the one wall registry :mod:`cases.walls`
WALLS: tuple[str, ...] = REPORTED
WALL_FRAME: dict[str, tuple[tuple, tuple]] = {w: (wall(w).normal_out, wall(w).tangent) for w in WALLS}

# column → (unit, doc, trailing shape or None for scalar, required)
TIMESERIES: dict[str, tuple[str, str, Any, bool]] = {
    "time_s": ("s", "end of the output interval, time since release", None, True),
    "kinetic_energy_J": ("J", "translational kinetic energy", None, True),
    "kinetic_energy_rot_J": ("J", "rotational kinetic energy (DEM)", None, False),
    "front_x_m": ("m", "largest x of any grain/point (flow front)", None, True),
    "mass_lost_kg": ("kg", "cumulative mass removed after leaving the domain", None, True),
    "wall_pressure_Pa": ("Pa", "normal pressure on the retaining wall per height bin, interval mean", "bins", False),
    "max_overlap_ratio": ("1", "largest overlap / smaller diameter over the interval (DEM)", None, False),
    "neighbour_rebuilds": ("1", "cumulative neighbour-list rebuilds (DEM)", None, False),
    "contacts": ("1", "number of active contacts at the end of the interval (DEM)", None, False),
    "max_cfl": ("1", "largest dt·(c_p + |v|)/dx over the interval (MPM)", None, False),
}
TIMESERIES["tracked_position_m"] = ("m", "position of each tracked (free) grain of a sphere_pairs case", "tracked",
                                    False)
TIMESERIES["tracked_velocity_m_s"] = ("m/s", "velocity of each tracked (free) grain of a sphere_pairs case",
                                      "tracked", False)
for _w in WALLS:
    # required in a chute case (geometry.kind = "chute"), absent in a bodies case
    TIMESERIES[f"force_{_w}_N"] = ("N", f"force by the grains on the {_w} wall, vector, interval mean", 3, True)
WALL_COLUMNS = tuple(f"force_{w}_N" for w in WALLS)

# per-body columns of a bodies case (geometry.kind = "bodies"): body_<name>_<quantity>, one set per
# body of the case (cases.schema.Body), all required there; the torque is about the body's centre
# (its rotation centre: cases.schema.Body.centre), the power is what the body gives the grains
BODY_COLUMNS: dict[str, tuple[str, str, Any]] = {
    "force_N": ("N", "force by the grains on the body, vector, interval mean", 3),
    "torque_Nm": ("N·m", "torque of the grains' forces on the body about its centre, vector, interval mean", 3),
    "power_W": ("W", "power the body gives the grains, Σ F_body→grain · v_body, interval mean", None),
}


def body_column(body: str, quantity: str) -> str:
    """``body_<name>_<quantity>`` (quantity a key of :data:`BODY_COLUMNS`)."""
    if quantity not in BODY_COLUMNS:
        raise KeyError(f"unknown body quantity {quantity!r}; known: {', '.join(BODY_COLUMNS)}")
    return f"body_{body}_{quantity}"


def column_spec(key: str, body_names=()) -> tuple | None:
    """(unit, doc, trailing shape, required) of a time-series column, or None if unknown
    (body columns are known for the names in ``body_names``)."""
    if key in TIMESERIES:
        return TIMESERIES[key]
    for q, (unit, doc, shape) in BODY_COLUMNS.items():
        for b in body_names:
            if key == f"body_{b}_{q}":
                return unit, doc, shape, True
    return None
DERIVED_TIMESERIES = {}
for _w in WALLS:
    DERIVED_TIMESERIES[f"force_{_w}_normal_N"] = ("N", f"normal force on the {_w} wall (compression > 0)")
    DERIVED_TIMESERIES[f"force_{_w}_tangential_N"] = ("N", f"tangential force on the {_w} wall along t")

# snapshot field → (unit, doc, trailing shape, required)
SNAPSHOT_FIELDS: dict[str, tuple[str, str, tuple, bool]] = {
    "position_m": ("m", "point position in the chute frame", (3,), True),
    "velocity_m_s": ("m/s", "point velocity", (3,), True),
    "mass_kg": ("kg", "point mass", (), True),
    "volume_m3": ("m³", "point volume (DEM: sphere solid volume; MPM: current material volume)", (), True),
    "radius_m": ("m", "sphere radius (DEM)", (), False),
    "angular_velocity_rad_s": ("rad/s", "angular velocity (DEM)", (3,), False),
    "stress_Pa": ("Pa", "Cauchy stress, tension positive (MPM)", (3, 3), False),
    "id": ("1", "stable point identifier", (), False),
    "colour": ("1", "grain colour for the mixing index (0, 1; −1: none) (DEM lattice cases)", (), False),
}

_CHUNK_ROWS = 256
CHECKSUM = {"fletcher32": True}          # on every dataset the writer creates
DIGEST_ATTR = "integrity_sha256"          # root attribute: digest of attributes + layout (see attrs_digest)

RECORDED_ATTRS = frozenset({"start_time", "end_time", "wall_seconds", "git_commit", DIGEST_ATTR})
"""Root attributes that say when, where and how fast a run was made — recorded, never part of what
two runs must agree on (with the ``env_*``, ``target_*``, thread-count and timing attributes:
:func:`is_physics_attr`)."""


def is_physics_attr(name: str) -> bool:
    """Whether a root attribute (or a key inside a JSON attribute) is part of a run's answer. Not:
    clock times and wall seconds, rates (``*_per_s``), thread counts, the environment (``env_*``,
    cases.environment), the runner's stamps (``target_*``), the git commit, the digest, and a packing's
    cache bookkeeping (``cached``, ``cache_key``). Two runs of one target in one environment agree
    bitwise on every physics attribute and dataset, whatever the thread count (tests/regression/
    test_determinism.py)."""
    return not (name in RECORDED_ATTRS or name.startswith(("env_", "target_")) or "wall_s" in name
                or name.endswith("per_s") or "threads" in name or name in ("cached", "cache_key"))


def physics_attrs(attrs) -> dict:
    """The physics attributes of a result's root ``attrs`` (:func:`is_physics_attr`); a JSON object
    attribute (e.g. ``dem_packing``) keeps only its physics keys."""
    out = {}
    for k in attrs:
        if not is_physics_attr(k):
            continue
        v = attrs[k]
        if isinstance(v, (str, bytes)):
            text = v.decode() if isinstance(v, bytes) else v
            if text.startswith("{"):
                try:
                    obj = json.loads(text)
                except ValueError:
                    obj = None
                if isinstance(obj, dict):
                    v = {kk: vv for kk, vv in obj.items() if is_physics_attr(kk)}
        out[k] = v.tolist() if isinstance(v, np.ndarray) else v
    return out
UNSEALED_PREFIX = "target_"               # root attributes stamped after close, outside the digest


# a result's solver: a registered solver's name (cases/solvers.py), or "external:<name>" for the results
# of another code or an experiment imported through cases/external.py (name: lower-case letters,
# digits, "_" and "-")
EXTERNAL_PREFIX = "external:"
EXTERNAL_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


def is_external(solver: str) -> bool:
    """Whether ``solver`` names an imported result (``external:<name>``)."""
    return isinstance(solver, str) and solver.startswith(EXTERNAL_PREFIX)


def check_solver(solver: str) -> str:
    """``solver`` if it is a registered solver or ``external:<name>`` with a valid name, else ValueError."""
    from .solvers import names
    if solver in names():
        return solver
    if is_external(solver) and EXTERNAL_NAME.match(solver[len(EXTERNAL_PREFIX):]):
        return solver
    own = ", ".join(repr(n) for n in names())
    raise ValueError(f"solver must be a registered one ({own}) or 'external:<name>' (name: 1-64 of a-z, 0-9, '_', "
                     f"'-', starting with a letter or digit), got {solver!r}")


def _project(F: np.ndarray, d: np.ndarray) -> np.ndarray:
    """F·d of a (T, 3) force history along a unit direction d (3,). A component that is NaN where
    d is 0 does not enter (an imported result that gives only some components: cases/external.py);
    finite data take exactly the plain product F @ d."""
    if np.isnan(F).any():
        F = np.where(np.isnan(F) & (d == 0), 0.0, F)
    return F @ d


class ResultFormatError(ValueError):
    """A file is not a granbench result of a supported schema version."""


class IncompleteResultError(ResultFormatError):
    """A result file whose run did not complete (read it with allow_incomplete=True)."""


def _attr_value_bytes(v) -> bytes:
    if isinstance(v, bytes):
        v = v.decode(errors="surrogateescape")
    if isinstance(v, np.ndarray):
        return f"{v.dtype.str}{v.shape}".encode() + np.ascontiguousarray(v).tobytes()
    if isinstance(v, np.generic):
        v = v.item()
    return f"{type(v).__name__}:{v!r}".encode(errors="surrogateescape")


def attrs_digest(f: h5py.File) -> str:
    """SHA-256 of every attribute (root ones but ``target_*`` and the digest itself) and of the
    layout (object names, dataset shapes and dtypes) of an open result file. Dataset values are
    covered by their fletcher32 checksums instead."""
    h = hashlib.sha256()

    def attrs(obj, root=False):
        for k in sorted(obj.attrs):
            if root and (k == DIGEST_ATTR or k.startswith(UNSEALED_PREFIX)):
                continue
            h.update(k.encode() + b"=" + _attr_value_bytes(obj.attrs[k]) + b";")

    attrs(f, root=True)
    names = []
    f.visit(names.append)
    for name in sorted(names):
        obj = f[name]
        if isinstance(obj, h5py.Dataset):
            h.update(f"D {name} {obj.shape} {obj.dtype.str};".encode())
        else:
            h.update(f"G {name};".encode())
        attrs(obj)
    return h.hexdigest()


def read_root_attrs(path, provenance=("case_json",)) -> dict | None:
    """A result file's root attributes, cheaply (no dataset is read), plus each ``/provenance``
    attribute named in ``provenance`` as ``"_<name>"`` (None where absent); None if the file
    cannot be read. For the runner's staleness checks and the import finder, not for analysis
    (:func:`read_result` checks the integrity)."""
    def text(v):
        return v.decode() if isinstance(v, bytes) else v
    try:
        with h5py.File(path, "r") as f:
            a = {k: text(v) for k, v in f.attrs.items()}
            if G_PROVENANCE in f:
                for k in provenance:
                    a["_" + k] = text(f[G_PROVENANCE].attrs.get(k))
            return a
    except Exception:  # noqa: BLE001 — OSError, KeyError, RuntimeError…: whatever a damaged file raises
        return None


def verify_result(path) -> str | None:
    """None when the file at ``path`` reads back whole: its structure passes
    :func:`cases.integrity.hdf5_refusal` (checked first, before any value is read: no soft or
    external links, no HDF5 external storage or virtual datasets, numeric dtypes, sizes in
    proportion to the file), every dataset carries a fletcher32 checksum and reads back (HDF5
    checks it) and the attribute digest matches; otherwise why not, one line: "refused: …",
    "damaged: …", "written without checksums (…)" for a file of an older writer (never read as
    data: rerun it), "not sealed (…)" for one its writer never closed."""
    path = Path(path)
    if not path.is_file():   # a FIFO would block the open, a device is no result
        return "damaged: no such file" if not path.exists() else "refused: not a regular file"
    try:
        with h5py.File(path, "r") as f:
            bad = integrity.hdf5_refusal(f)
            if bad:
                return f"refused: {bad}"
            unchecked = integrity.unchecked_datasets(f)
            if unchecked:
                return f"{UNCHECKED} (dataset /{unchecked[0]} has no fletcher32 checksum){RERUN}"
            data = {name: f[name][()] for name in integrity.dataset_names(f)}  # OSError on a checksum mismatch
            stored = f.attrs.get(DIGEST_ATTR)
            if stored is None:
                return f"not sealed (no integrity digest: the writer never closed it){RERUN}"
            stored = stored.decode() if isinstance(stored, bytes) else str(stored)
            if attrs_digest(f) != stored:
                return "damaged: the attribute digest does not match (an attribute or the layout changed)"
            try:
                cj = json.loads(f[G_PROVENANCE].attrs["case_json"])
                bodies = tuple(b["name"] for b in cj.get("bodies", ()))
            except (KeyError, TypeError, ValueError):
                return "damaged: no readable /provenance case_json"
            ts = {k: data[f"{G_TIMESERIES}/{k}"] for k in f[G_TIMESERIES]}
            snaps = [(float(f[G_SNAPSHOTS][k].attrs["time_s"]), {n: data[f"{G_SNAPSHOTS}/{k}/{n}"]
                                                                 for n in f[G_SNAPSHOTS][k]})
                     for k in sorted(f[G_SNAPSHOTS])]
            bad = _layout_problem(ts, snaps, f[G_TIMESERIES].attrs.get("wall_pressure_edges_m"), bodies)
            if bad:
                return f"damaged: {bad}"
    except Exception as e:  # noqa: BLE001 — whatever HDF5 raises on a damaged file
        return f"damaged: {type(e).__name__}: {e}"
    return None


UNCHECKED = "written without checksums"
RERUN = ": never read as data; rerun it"


def _layout_problem(ts: dict, snaps: list, edges, bodies: tuple) -> str | None:
    """:func:`cases.integrity.layout_problem` with this module's columns and snapshot fields."""
    return integrity.layout_problem(
        ts, snaps, snapshot_fields=SNAPSHOT_FIELDS, edges=edges,
        column_spec=lambda k: column_spec(k, bodies) or ((*DERIVED_TIMESERIES[k], None, False)
                                                          if k in DERIVED_TIMESERIES else None))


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


# --------------------------------------------------------------------- reading
@dataclass(frozen=True)
class Snapshot:
    time_s: float
    fields: dict  # name → array

    def __getitem__(self, k):
        return self.fields[k]


@dataclass(frozen=True)
class Result:
    """A result file in memory: attributes, case, time series and snapshots.

    ``case`` is the validated :class:`cases.schema.Case` rebuilt from the stored
    canonical JSON (through the loader's validation, so angles are in radians
    through ``case.geometry.inclination_rad`` etc.); its ``source`` is the result
    file and its ``overrides`` those the run was given.
    """

    path: Path
    attrs: dict
    case: Case
    numerics: dict
    extra: dict
    timeseries: dict
    snapshots: tuple
    wall_pressure_edges_m: np.ndarray | None = None
    units: dict = field(default_factory=dict)

    @property
    def solver(self) -> str:
        return self.attrs["solver"]

    @property
    def completed(self) -> bool:
        return bool(self.attrs["completed"])

    @property
    def channel_width_m(self) -> float:
        return float(self.attrs["channel_width_m"])

    @property
    def time_s(self) -> np.ndarray:
        return self.timeseries["time_s"]


def read_result(path, allow_incomplete: bool = False) -> Result:
    """Read a result file. Refuses unknown schema versions; an incomplete file
    raises :class:`IncompleteResultError` unless ``allow_incomplete``; a damaged
    one (a dataset checksum or the attribute digest not matching, a broken
    structure) raises :class:`ResultFormatError` naming the file: ``FILE: damaged (…)``.
    Nothing is read as data before it is checked (DESIGN §4, :mod:`cases.integrity`): a file
    with a soft or external link, HDF5 external storage, a virtual dataset or a non-numeric
    dataset is refused before any value is read (``FILE: refused (…)``); a file without
    checksums (an older writer's, or a crafted one) or without its integrity digest is never read
    (``FILE: written without checksums …: rerun it``); the values read must fit the declared
    layout (dtypes, shapes, one row per time, finite ordered times)."""
    path = Path(path)
    if path.exists() and not path.is_file():
        raise ResultFormatError(f"{path}: refused (not a regular file)")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise ResultFormatError(f"{path}: not a readable HDF5 file ({e})") from None
    try:
        with f:
            return _read(path, f, allow_incomplete)
    except ResultFormatError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as e:
        raise ResultFormatError(f"{path}: damaged ({type(e).__name__}: {e})") from None


def _read(path: Path, f: h5py.File, allow_incomplete: bool) -> Result:
    a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    ver = a.get("schema_version")
    if ver not in SUPPORTED_VERSIONS:
        raise ResultFormatError(f"{path}: schema version {ver!r} is not supported "
                                f"(this reader knows {', '.join(SUPPORTED_VERSIONS)})")
    bad = integrity.hdf5_refusal(f)   # before any value is read
    if bad:
        raise ResultFormatError(f"{path}: refused ({bad}); nothing of it was read")
    unchecked = integrity.unchecked_datasets(f)
    if unchecked:
        raise ResultFormatError(f"{path}: {UNCHECKED} (dataset /{unchecked[0]} has no fletcher32 checksum: an "
                                f"older writer's file, or not one of ours){RERUN}")
    if not bool(a.get("completed", False)) and not allow_incomplete:
        raise IncompleteResultError(f"{path}: the run did not complete ({a.get('failure') or 'no close'}); "
                                    "pass allow_incomplete=True to read what it wrote")
    if G_PROVENANCE not in f or "case_json" not in f[G_PROVENANCE].attrs:
        raise ResultFormatError(f"{path}: no /{G_PROVENANCE} case_json (not a granbench result file)")
    prov = f[G_PROVENANCE].attrs
    case = _read_case(path, prov)
    stored = a.pop(DIGEST_ATTR, None)
    if stored is None:
        raise ResultFormatError(f"{path}: not sealed (no integrity digest: its writer never closed it){RERUN}")
    if attrs_digest(f) != str(stored):
        raise ResultFormatError(f"{path}: damaged (the attribute digest does not match: an attribute "
                                "or the layout changed after the file was closed)")
    ts_g = f[G_TIMESERIES]
    ts = {k: ts_g[k][()] for k in ts_g}  # an OSError here is a fletcher32 checksum mismatch
    edges = ts_g.attrs.get("wall_pressure_edges_m")
    snaps = []
    for k in sorted(f[G_SNAPSHOTS]):
        g = f[G_SNAPSHOTS][k]
        snaps.append(Snapshot(float(g.attrs["time_s"]), {n: g[n][()] for n in g}))
    bad = _layout_problem(ts, [(s.time_s, s.fields) for s in snaps], edges, tuple(b.name for b in case.bodies))
    if bad:
        raise ResultFormatError(f"{path}: damaged ({bad})")
    units = {k: ts_g[k].attrs["unit"] for k in ts_g}
    return Result(path=path, attrs=a, case=case,
                  numerics=json.loads(prov["numerics_json"]), extra=json.loads(prov["extra_json"]),
                  timeseries=ts, snapshots=tuple(snaps), wall_pressure_edges_m=edges, units=units)


def _read_case(path: Path, prov) -> Case:
    """The validated Case of a result file's provenance; ResultFormatError naming the file."""
    def text(v):
        return v.decode() if isinstance(v, bytes) else v
    try:
        ov = json.loads(text(prov.get("overrides_json", "[]")))
        overrides = tuple(ov) if isinstance(ov, list) and all(isinstance(o, str) for o in ov) else ()
    except (TypeError, ValueError):
        overrides = ()
    try:
        return case_from_json(text(prov["case_json"]), path, overrides)
    except CaseError as e:
        raise ResultFormatError(f"{e} (the case stored in /{G_PROVENANCE} case_json does not validate)") from None
