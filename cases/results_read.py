"""Reading a result file back and checking it (:mod:`cases.results`' format): the integrity
digest of its attributes and layout (:func:`attrs_digest`, also sealed by the writer),
:func:`read_root_attrs`, :func:`verify_result`, and :func:`read_result` into a :class:`Result`
with its :class:`Snapshot` list, refusing a damaged or foreign file with
:class:`ResultFormatError`.

Re-exported by :mod:`cases.results`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from . import integrity
from .loader import CaseError, case_from_json
from .schema import Case
from .results_layout import (DERIVED_TIMESERIES, DIGEST_ATTR, G_PROVENANCE, G_SNAPSHOTS, G_TIMESERIES,
                             SNAPSHOT_FIELDS, SUPPORTED_VERSIONS, UNSEALED_PREFIX, column_spec)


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
