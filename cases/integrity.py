"""Checks that come before any use of a file's contents (DESIGN §4, issue 24).

Rule: nothing is read as data before its checksums, shapes, dtypes and index ranges are
checked. This module holds the checks shared by every kind of file, one function per kind:

- **HDF5 result files** (:mod:`cases.results`): :func:`hdf5_refusal` walks the file's links
  and objects *without reading a value* and refuses soft and external links, datasets with
  HDF5 external storage (values in another file) or virtual datasets (values mapped from other
  files), objects linked twice, non-numeric dtypes and declared sizes out of proportion to the
  file's size; :func:`unchecked_datasets` lists datasets without a fletcher32 checksum (such a
  file is never read as data); :func:`layout_problem` checks what was read against the
  declared layout (dtypes, shapes, equal row counts, finite and ordered times).
- **NumPy ``.npz`` archives** (checkpoint states of :mod:`cases.checkpoint` and the models'
  ``load_state``, the DEM packing cache): :func:`read_npz` refuses symlinks and non-regular
  files, members that are not ``.npy``, object / structured dtypes (``allow_pickle=False``
  throughout), and declared array sizes larger than the archive can hold (checked from the
  ``.npy`` headers before anything is allocated).
- **Caches that carry their own checksum**: :func:`arrays_digest` (SHA-256 over names, dtypes,
  shapes and bytes).

The small array checks (:func:`need_array`, :func:`need_index`, :func:`need_csr`) raise
:class:`IntegrityError` with a message naming the array and the rule; callers add the file.
"""

from __future__ import annotations

import hashlib
import math
import os
import stat
import zipfile
from pathlib import Path

import numpy as np

MAX_NPZ_BYTES = 16 * 2 ** 30      # the most any .npz may declare (a caller may pass less)
MAX_NPZ_MEMBERS = 512
NPZ_EXPANSION = 16                # declared array bytes ≤ 16 × the archive's size + NPZ_SLACK
NPZ_SLACK = 64 * 2 ** 20
H5_EXPANSION = 1000               # declared dataset bytes ≤ 1000 × the file's size + H5_SLACK (gzip of ids)
H5_SLACK = 256 * 2 ** 20
NUMERIC_KINDS = "biuf"


class IntegrityError(ValueError):
    """A file failed a check before use; the message says what and why (callers add the path)."""


# ------------------------------------------------------------------ HDF5
def hdf5_refusal(f) -> str | None:
    """Why the open h5py file ``f`` must not be read (one line), or None. Looks at links, object
    kinds, dataset storage, dtypes and declared sizes only: no dataset value is read, so HDF5 never
    opens a file that an external link, external storage or a virtual dataset names."""
    import h5py

    try:
        size = os.fstat(f.id.get_vfd_handle()).st_size
    except (OSError, ValueError, TypeError, AttributeError):
        size = os.stat(f.filename).st_size
    budget = H5_EXPANSION * size + H5_SLACK
    declared = 0
    seen = set()
    todo = [("/", f)]
    while todo:
        gname, g = todo.pop()
        for name in g:  # link names; nothing is resolved until get(..., getlink=True) says it is hard
            path = f"{gname.rstrip('/')}/{name}"
            link = g.get(name, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                return f"{path} is an external link (to {link.filename}:{link.path}): never followed"
            if isinstance(link, h5py.SoftLink):
                return f"{path} is a soft link (to {link.path}): never followed"
            if not isinstance(link, h5py.HardLink):
                return f"{path} is a link of an unknown kind: never followed"
            obj = g[name]
            info = h5py.h5o.get_info(obj.id)
            if info.rc != 1 or info.addr in seen:
                return f"{path} is linked more than once (a result file links every object once)"
            seen.add(info.addr)
            if isinstance(obj, h5py.Group):
                todo.append((path, obj))
            elif isinstance(obj, h5py.Dataset):
                why = _dataset_refusal(obj)
                if why:
                    return f"{path} {why}"
                declared += int(np.prod(obj.shape, dtype=float)) * obj.dtype.itemsize
                if declared > budget:
                    return (f"{path}: the datasets declare {declared:.3g} bytes of values in a file of "
                            f"{size} bytes (more than {H5_EXPANSION}× its size)")
            else:
                return f"{path} is a {type(obj).__name__} (a result file holds groups and datasets only)"
    return None


def _dataset_refusal(d) -> str | None:
    import h5py

    if d.is_virtual:
        return "is a virtual dataset (values mapped from other files)"
    if d.external:
        names = ", ".join(str(e[0].decode(errors="replace") if isinstance(e[0], bytes) else e[0])
                          for e in d.external[:3])
        return f"uses HDF5 external storage (values kept in another file: {names})"
    dt = d.dtype
    if h5py.check_dtype(ref=dt) is not None or h5py.check_dtype(vlen=dt) is not None:
        return f"has dtype {dt} (a reference or variable-length type)"
    if dt.kind not in NUMERIC_KINDS or dt.fields or dt.subdtype:
        return f"has dtype {dt} (a result dataset is numeric)"
    return None


def dataset_names(f) -> list[str]:
    """Every dataset of ``f`` by path (call after :func:`hdf5_refusal`)."""
    import h5py

    out = []
    f.visititems(lambda n, o: out.append(n) if isinstance(o, h5py.Dataset) else None)
    return out


def unchecked_datasets(f) -> list[str]:
    """Names of the datasets of ``f`` without a fletcher32 checksum (call after :func:`hdf5_refusal`)."""
    return [n for n in dataset_names(f) if not f[n].fletcher32]


def layout_problem(ts: dict, snaps, column_spec, snapshot_fields: dict, edges=None) -> str | None:
    """What is wrong with the values read from a result (one line), or None.

    ``ts``: column → array; ``snaps``: [(time_s, {field: array})]; ``column_spec(name)`` →
    (unit, doc, trailing shape, required) or None (unknown); ``snapshot_fields``: field →
    (unit, doc, trailing shape, required). Time-series columns are float64 with one row per
    time, their declared trailing shape ("bins": one per pressure bin, "tracked": equal across the
    tracked columns) and ``time_s`` finite and non-decreasing; snapshot fields have their declared
    dtype (``id`` and ``colour`` int64, the rest float64) and shape (N,) + trailing for one N per
    snapshot, a finite time, finite positions, masses and volumes and ids ≥ 0."""
    if ts and "time_s" not in ts:     # no column at all: a run that stopped before its first row
        return "/timeseries has no time_s column"
    rows = (ts["time_s"].shape[0] if ts["time_s"].ndim else -1) if ts else 0
    tracked = None
    for k, a in ts.items():
        spec = column_spec(k)
        if spec is None:
            return f"/timeseries/{k} is not a declared column"
        if a.dtype != np.float64:
            return f"/timeseries/{k} has dtype {a.dtype} (float64 expected)"
        if a.ndim < 1 or a.shape[0] != rows:
            return f"/timeseries/{k} has shape {a.shape}: {rows} rows expected (as time_s)"
        trail = spec[2]
        if trail is None:
            want = ()
        elif trail == "bins":
            want = (len(edges) - 1,) if edges is not None and len(edges) >= 2 else a.shape[1:2]
        elif trail == "tracked":
            tracked = a.shape[1:2] if tracked is None else tracked
            want = tracked + (3,)
        else:
            want = (trail,) if isinstance(trail, int) else tuple(trail)
        if a.shape[1:] != want:
            return f"/timeseries/{k} has shape {a.shape}: (rows,) + {want} expected"
    t = ts.get("time_s")
    if rows and not np.isfinite(t).all():
        return "/timeseries/time_s holds a non-finite time"
    if rows > 1 and not (np.diff(t) >= 0).all():
        return "/timeseries/time_s is not in increasing order"
    for i, (time_s, fields) in enumerate(snaps):
        where = f"/snapshots/{i:05d}"
        if not math.isfinite(time_s):
            return f"{where} has a non-finite time_s"
        n = None
        for k, a in fields.items():
            if k not in snapshot_fields:
                return f"{where}/{k} is not a declared snapshot field"
            want_dt = np.int64 if k in ("id", "colour") else np.float64
            if a.dtype != want_dt:
                return f"{where}/{k} has dtype {a.dtype} ({np.dtype(want_dt)} expected)"
            n = a.shape[0] if n is None and a.ndim else n
            if a.shape != (n,) + tuple(snapshot_fields[k][2]):
                return f"{where}/{k} has shape {a.shape}: {(n,) + tuple(snapshot_fields[k][2])} expected"
            if k in ("position_m", "mass_kg") and not np.isfinite(a).all():
                return f"{where}/{k} holds a non-finite value"
            # an import may not give volumes: all NaN is its documented "not given"; a mix is damage
            if k == "volume_m3" and not np.isfinite(a).all() and not np.isnan(a).all():
                return f"{where}/{k} holds a non-finite value"
            if k == "id" and a.size and a.min() < 0:
                return f"{where}/id holds a negative id"
    return None


# ------------------------------------------------------------------ .npz
def read_npz(path, max_bytes: int = MAX_NPZ_BYTES) -> dict:
    """The arrays of the ``.npz`` archive at ``path`` as {name: array}, after these checks, each
    an :class:`IntegrityError` naming the member: a regular file, not a symlink (opened with
    O_NOFOLLOW); a zip of at most :data:`MAX_NPZ_MEMBERS` distinct ``NAME.npy`` members; each
    ``.npy`` header (read before its data) of format 1.0 or 2.0 with a plain dtype (bool, integer,
    float, unicode text; never an object or structured dtype: nothing is unpickled) whose declared
    size fits in the member; all together at most ``max_bytes`` and at most
    :data:`NPZ_EXPANSION` × the archive's size (+ :data:`NPZ_SLACK`)."""
    path = Path(path)
    try:
        st = os.lstat(path)
    except OSError as e:
        raise IntegrityError(f"cannot be read ({e.strerror or e})") from None
    if stat.S_ISLNK(st.st_mode):
        raise IntegrityError("is a symlink (never followed)")
    if not stat.S_ISREG(st.st_mode):
        raise IntegrityError("is not a regular file")
    budget = min(int(max_bytes), NPZ_EXPANSION * st.st_size + NPZ_SLACK)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError as e:
        raise IntegrityError(f"cannot be read ({e.strerror or e})") from None
    with os.fdopen(fd, "rb") as fh:
        try:
            return _read_members(fh, budget)
        except IntegrityError:
            raise
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError, NotImplementedError,
                RuntimeError, KeyError) as e:
            raise IntegrityError(f"is not a readable NumPy .npz archive ({type(e).__name__}: {e})") from None


def _read_members(fh, budget: int) -> dict:
    fmt = np.lib.format
    with zipfile.ZipFile(fh) as z:
        infos = z.infolist()
        names = [i.filename for i in infos]
        if len(infos) > MAX_NPZ_MEMBERS:
            raise IntegrityError(f"has {len(infos)} members (at most {MAX_NPZ_MEMBERS})")
        if len(set(names)) != len(names):
            raise IntegrityError("has two members of the same name")
        total = 0
        for info in infos:
            if not info.filename.endswith(".npy") or "/" in info.filename or info.is_dir():
                raise IntegrityError(f"member {info.filename!r} is not a NAME.npy array")
            with z.open(info) as m:
                version = fmt.read_magic(m)
                if version == (1, 0):
                    shape, _, dtype = fmt.read_array_header_1_0(m)
                elif version == (2, 0):
                    shape, _, dtype = fmt.read_array_header_2_0(m)
                else:
                    raise IntegrityError(f"member {info.filename!r} has .npy format {version} (1.0 or 2.0 expected)")
            name = info.filename[:-4]
            if dtype.hasobject:
                raise IntegrityError(f"array {name!r} is an object array (never unpickled)")
            if dtype.kind not in NUMERIC_KINDS + "U" or dtype.fields or dtype.subdtype:
                raise IntegrityError(f"array {name!r} has dtype {dtype} (bool, integer, float or text expected)")
            nbytes = int(np.prod(shape, dtype=float)) * dtype.itemsize
            if nbytes > info.file_size:
                raise IntegrityError(f"array {name!r} declares shape {shape} ({nbytes} bytes) but its member holds "
                                     f"{info.file_size} bytes")
            total += info.file_size
            if total > budget:
                raise IntegrityError(f"declares {total} bytes of arrays (more than the {budget} this archive may hold)")
        out = {}
        for info in infos:
            with z.open(info) as m:
                out[info.filename[:-4]] = fmt.read_array(m, allow_pickle=False)
        return out


def arrays_digest(arrays: dict) -> str:
    """SHA-256 (hex) of named arrays: each name, dtype, shape and C-order bytes, in name order."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}|{a.dtype.str}|{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


# ------------------------------------------------------------------ arrays
def need_array(arrays: dict, name: str, dtype, shape, finite=None):
    """``arrays[name]`` if it exists with exactly ``dtype`` and ``shape`` (None in ``shape``: any
    length on that axis) and, for floats, finite where ``finite`` (a boolean row mask, True: all
    rows, None: all rows) selects; else IntegrityError naming it."""
    if name not in arrays:
        raise IntegrityError(f"array {name!r} is missing")
    a = arrays[name]
    if a.dtype != np.dtype(dtype):
        raise IntegrityError(f"array {name!r} has dtype {a.dtype} ({np.dtype(dtype)} expected)")
    if a.ndim != len(shape) or any(w is not None and s != w for s, w in zip(a.shape, shape)):
        want = "(" + ", ".join("any" if w is None else str(w) for w in shape) + ")"
        raise IntegrityError(f"array {name!r} has shape {a.shape} ({want} expected)")
    if a.dtype.kind == "f" and a.size:
        rows = a if finite is None or finite is True else a[finite]
        if not np.isfinite(rows).all():
            raise IntegrityError(f"array {name!r} holds a non-finite value")
    return a


def need_index(name: str, a, lo: int, hi: int):
    """IntegrityError unless every value of the integer array ``a`` lies in [lo, hi)."""
    if a.size and (int(a.min()) < lo or int(a.max()) >= hi):
        raise IntegrityError(f"array {name!r} holds an index outside [{lo}, {hi}) (range {int(a.min())} … "
                             f"{int(a.max())})")


def need_csr(n: int, pstart, pair_j, pair_i=None):
    """The pair list of ``n`` grains in CSR form (dem.neighbours): ``pstart`` (n + 1) starts at 0,
    never decreases and ends at the pair count; ``pair_j`` in [0, n), above its row's i and
    increasing within a row; ``pair_i`` (if given) the row of each pair."""
    if pstart.shape != (n + 1,) or int(pstart[0]) != 0:
        raise IntegrityError(f"array 'pstart' must have {n + 1} entries starting at 0")
    counts = np.diff(pstart)
    if counts.size and counts.min() < 0:
        raise IntegrityError("array 'pstart' decreases")
    if int(pstart[-1]) != pair_j.shape[0]:
        raise IntegrityError(f"array 'pstart' ends at {int(pstart[-1])}, not at the pair count {pair_j.shape[0]}")
    need_index("pair_j", pair_j, 0, n)
    rows = np.repeat(np.arange(n, dtype=np.int64), counts)
    if pair_i is not None and not np.array_equal(pair_i, rows):
        raise IntegrityError("array 'pair_i' does not match the rows of 'pstart'")
    if pair_j.size:
        if not (pair_j > rows).all():
            raise IntegrityError("array 'pair_j' lists a pair (i, j) with j ≤ i")
        same = rows[1:] == rows[:-1]
        if not (np.diff(pair_j.astype(np.int64))[same] > 0).all():
            raise IntegrityError("array 'pair_j' is not increasing within a row")


def need_json_scalars(d, spec: dict, what: str) -> dict:
    """``d`` if it is a dict with exactly the keys of ``spec`` (name → ("int" | "float", lo, hi)),
    each of that type (a bool is not an int) and finite in [lo, hi]; else IntegrityError."""
    if not isinstance(d, dict):
        raise IntegrityError(f"{what} is not a JSON object")
    missing, unknown = sorted(set(spec) - set(d)), sorted(set(d) - set(spec))
    if missing or unknown:
        raise IntegrityError(f"{what}: " + "; ".join(filter(None, (f"missing {missing}" if missing else "",
                                                                  f"unknown {unknown}" if unknown else ""))))
    for k, (kind, lo, hi) in spec.items():
        v = d[k]
        ok = (isinstance(v, int) and not isinstance(v, bool)) if kind == "int" else \
            (isinstance(v, (int, float)) and not isinstance(v, bool))
        if not ok or not math.isfinite(v) or not lo <= v <= hi:
            raise IntegrityError(f"{what}: {k} = {v!r} is not {'an integer' if kind == 'int' else 'a number'} in "
                                 f"[{lo:g}, {hi:g}]")
    return d
