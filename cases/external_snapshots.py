"""Reading an import's snapshot file (:mod:`cases.external`'s docstring: "Snapshots"), NPZ or
CSV, into [(time_s, {field: array})] with the fields of :data:`cases.results.SNAPSHOT_FIELDS`,
every array checked (dtype, shape, finite, bounded) and refused with
:class:`cases.external_format.ExternalFormatError` naming the file, the array or cell.

Re-exported by :mod:`cases.external`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from . import external_checks as X     # the bounds and file rules of an import (issue 24)
from .external_csv import _numbers, _read_text, _split, _unit_error
from .external_format import (_COLUMN, INT_FIELDS, MAX_FILE_BYTES, REQUIRED_SNAPSHOT_FIELDS, SNAP_CSV,
                              ExternalError, ExternalFormatError, _hint)
from .results import SNAPSHOT_FIELDS
from .schema import MAX_SNAPSHOTS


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
