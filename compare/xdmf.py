"""XDMF 3 description of a result file's snapshots for ParaView and meshio (no data copy).

``write_xdmf(result.h5)`` writes ``result.xdmf`` beside it::

    Xdmf Version="3.0"
      Domain
        Information Name="granbench" Value="case … units …"    (Name and Value: XDMF 3)
        Grid GridType="Collection" CollectionType="Temporal"
          Grid GridType="Uniform"                                 one per snapshot k
            Time Value="t_k"
            Topology TopologyType="Polyvertex"                    vertex i = point i
            Geometry GeometryType="XYZ"  → name.h5:/snapshots/k/position_m
            Attribute Center="Node" …    → name.h5:/snapshots/k/<field>

Every grid has its OWN Geometry, pointing at that snapshot's ``position_m``, so
the points move from step to step (and the point count may change between
snapshots). One Attribute per snapshot field: velocity and angular velocity as
Vectors, stress as a Tensor, mass/volume/radius/id/colour as Scalars — and
``position_m`` once more as a Vector attribute (the same dataset, not a copy):
meshio's ``TimeSeriesReader`` reads a single mesh (``read_points_cells``: the
first grid's Topology and Geometry) and per step only its Time and Attributes
(``read_data(k)``), so that is where it finds the moving positions; in
ParaView it is an ordinary point array (colour by ``position_m_Z``, say).
``meshio.read`` reads one mesh, never a temporal collection: use
``meshio.xdmf.TimeSeriesReader``.

Every DataItem points into the HDF5 file by a relative path
(``name.h5:/snapshots/00000/velocity_m_s``), so the .xdmf must stay beside its
.h5. The only data not in the result file is the Polyvertex connectivity
(0…N−1), which XDMF readers need explicitly: it goes to a small, compressed
sidecar ``name.xdmf-connectivity.hdf5`` (one int32 index array per distinct point count,
``/polyvertex_N``, shape (N, 1)). Its name ends in ``.hdf5``, not ``.h5``, so no result
glob (``dem-*.h5``) matches it; an export removes the sidecar an earlier version left
under the old name ``name.xdmf.h5`` (docs/DECISIONS.md).

Open the .xdmf in ParaView with the reader "Xdmf3 Reader" (``Xdmf3ReaderT`` in
``paraview.simple``); "Xdmf3 Reader (Top Level Partition)" (``Xdmf3ReaderS``)
and the legacy "Xdmf Reader" read it too (checked with ParaView 5.11). Speed =
mag(velocity_m_s) via the Calculator filter; Point Gaussian representation for
the grains.
"""

from __future__ import annotations

import io
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

from granbench.cases.outputs import check_output, replacing, write_output
from granbench.cases.results import G_SNAPSHOTS, SNAPSHOT_FIELDS

POSITION = "position_m"


def _number_type(dtype) -> tuple[str, str]:
    dt = np.dtype(dtype)
    kind = "Float" if dt.kind == "f" else ("UInt" if dt.kind in "ub" else "Int")
    return kind, str(dt.itemsize)


def _attribute_type(shape) -> str:
    tail = tuple(shape[1:])
    if tail == ():
        return "Scalar"
    if tail == (3,):
        return "Vector"
    if tail == (3, 3):
        return "Tensor"
    return "Matrix"


SIDECAR_SUFFIX = ".xdmf-connectivity.hdf5"   # not .h5: no result glob (dem-*.h5, *.h5) matches it
OLD_SIDECAR_SUFFIX = ".xdmf.h5"              # the name before issue 30: matched dem-*.h5


def sidecar_path(h5_path) -> Path:
    """The connectivity sidecar of a result's XDMF: ``NAME.xdmf-connectivity.hdf5`` beside
    ``NAME.h5``. It ends in ``.hdf5``, not ``.h5``, so that no result glob (``dem-*.h5``,
    ``*-<key>.h5``, ``*.h5`` in a case folder) takes it for a result (docs/DECISIONS.md)."""
    return Path(h5_path).with_suffix(SIDECAR_SUFFIX)


def old_sidecar_path(h5_path) -> Path:
    """Where an export before issue 30 put the sidecar: ``NAME.xdmf.h5``."""
    return Path(h5_path).with_suffix(OLD_SIDECAR_SUFFIX)


def is_sidecar(path) -> bool:
    """Whether ``path`` is an XDMF connectivity sidecar (this name or the old one) rather than a
    result: a regular file whose HDF5 root says it holds Polyvertex connectivity. Reads only its
    root attribute; a file that is not HDF5 is not a sidecar."""
    p = Path(path)
    if not (p.name.endswith(SIDECAR_SUFFIX) or p.name.endswith(OLD_SIDECAR_SUFFIX)):
        return False
    try:
        if not p.is_file() or p.is_symlink():
            return False
        with h5py.File(p, "r") as f:
            doc = f.attrs.get("doc", "")
    except (OSError, ValueError):
        return False
    return (doc.decode() if isinstance(doc, bytes) else str(doc)).startswith("Polyvertex connectivity")


def remove_old_sidecar(h5_path) -> Path | None:
    """Remove the sidecar an earlier export left under the old name (``NAME.xdmf.h5``), so that a
    re-export leaves no stray file a result glob would match; only a regular file that
    :func:`is_sidecar` recognises is removed (anything else of that name is left alone). Returns
    the removed path, or None."""
    old = old_sidecar_path(h5_path)
    if is_sidecar(old):
        old.unlink()
        return old
    return None


def _connectivity_dtype(n: int):
    return np.int32 if n < 2**31 else np.int64


def build_xdmf(h5_path) -> tuple[ET.ElementTree, set]:
    """The XDMF tree for a result file (datasets referenced by file name) and the
    point counts whose connectivity the sidecar must hold."""
    h5_path = Path(h5_path)
    ref = h5_path.name
    side = sidecar_path(h5_path).name
    counts = set()
    root = ET.Element("Xdmf", Version="3.0")
    dom = ET.SubElement(root, "Domain")
    with h5py.File(h5_path, "r") as f:
        attrs = dict(f.attrs)

        def text(v):
            return v.decode() if isinstance(v, bytes) else str(v)

        # XDMF 3 (XdmfInformation::populateItem) requires both Name and Value
        ET.SubElement(dom, "Information", Name="granbench", Value=(
            f"case {text(attrs.get('case_label', ''))} solver {text(attrs.get('solver', ''))} "
            f"version {text(attrs.get('solver_version', ''))}; "
            "SI units, chute frame (x down the chute, z normal to the base); field units: "
            + ", ".join(f"{k} [{v[0]}]" for k, v in SNAPSHOT_FIELDS.items())))
        coll = ET.SubElement(dom, "Grid", Name=f"{text(attrs.get('solver', ''))} points", GridType="Collection",
                             CollectionType="Temporal")
        snaps = f[G_SNAPSHOTS] if G_SNAPSHOTS in f else {}
        for k in sorted(snaps, key=lambda s: (len(s), s)):   # 00000 … 99999, 100000
            g = snaps[k]
            pos = g[POSITION]
            n = pos.shape[0]
            grid = ET.SubElement(coll, "Grid", Name=f"snapshot {k}", GridType="Uniform")
            ET.SubElement(grid, "Time", Value=repr(float(g.attrs["time_s"])))
            topo = ET.SubElement(grid, "Topology", TopologyType="Polyvertex", NumberOfElements=str(n),
                                 NodesPerElement="1")
            nt, prec = _number_type(_connectivity_dtype(n))
            conn = ET.SubElement(topo, "DataItem", Dimensions=f"{n} 1", NumberType=nt, Precision=prec,
                                 Format="HDF")
            conn.text = f"{side}:/polyvertex_{n}"
            counts.add(n)
            geo = ET.SubElement(grid, "Geometry", GeometryType="XYZ")     # this snapshot's own positions
            _item(geo, pos, f"{ref}:/{G_SNAPSHOTS}/{k}/{POSITION}")
            for name in sorted(g):   # position_m included: the per-step positions for meshio (see above)
                d = g[name]
                at = ET.SubElement(grid, "Attribute", Name=name, AttributeType=_attribute_type(d.shape),
                                   Center="Node")
                _item(at, d, f"{ref}:/{G_SNAPSHOTS}/{k}/{name}")
    ET.indent(root, space=" ")
    return ET.ElementTree(root), counts


def _item(parent, dset, path: str):
    nt, prec = _number_type(dset.dtype)
    it = ET.SubElement(parent, "DataItem", Dimensions=" ".join(str(s) for s in dset.shape), NumberType=nt,
                       Precision=prec, Format="HDF")
    it.text = path
    return it


def xdmf_path(h5_path) -> Path:
    p = Path(h5_path)
    return p.with_suffix(".xdmf")


def tmp_name(path) -> Path:
    """The fixed temporary name an output of the pair is written under before its rename
    (``NAME.xdmf.tmp``, ``NAME.xdmf-connectivity.hdf5.tmp``: files a target owns, so ``clean``
    knows them)."""
    p = Path(path)
    return p.with_name(p.name + ".tmp")


def write_xdmf(h5_path, out: Path | None = None) -> Path:
    """Write the XDMF file (and its connectivity sidecar, :func:`sidecar_path`) beside ``h5_path``
    (or at ``out``, which must be in the same folder). Both are written by the output rule of
    :mod:`cases.outputs` (regular files, no symlink, never the input itself; a temporary name
    and a rename, removed on any error): a path that breaks it raises
    :class:`cases.outputs.OutputError` (an OSError) naming it. A sidecar of the old name
    (``NAME.xdmf.h5``) is removed once the new pair is in place."""
    h5_path = Path(h5_path)
    out = Path(out) if out else xdmf_path(h5_path)
    side = sidecar_path(h5_path)
    for q in (out, side):   # both checked before either is written (a symlink there is never followed)
        check_output(q, inputs=(h5_path,))
    if Path(os.path.abspath(out)).parent != Path(os.path.abspath(h5_path)).parent:
        raise ValueError(f"the XDMF file must sit beside {h5_path.name} (its DataItems use a relative path)")
    if ":" in h5_path.name:
        raise ValueError(f"{h5_path.name}: an XDMF HDF reference is FILE:/path, so the file name may not hold ':'")
    tree, counts = build_xdmf(h5_path)
    with replacing(side, inputs=(h5_path,), tmp=tmp_name(side)) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["doc"] = f"Polyvertex connectivity for {out.name} (vertex k = point k of {h5_path.name})"
            for n in sorted(counts):
                data = np.arange(n, dtype=_connectivity_dtype(n)).reshape(n, 1)
                f.create_dataset(f"polyvertex_{n}", data=data,
                                 **(dict(compression="gzip", shuffle=True) if n else {}))
    buf = io.BytesIO()
    buf.write(b'<?xml version="1.0" encoding="utf-8"?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n')
    tree.write(buf, encoding="utf-8", xml_declaration=False)
    write_output(out, buf.getvalue(), inputs=(h5_path,), tmp=tmp_name(out))
    remove_old_sidecar(h5_path)   # the .xdmf now names the new sidecar: the old one is stray
    return out
