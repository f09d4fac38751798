"""XDMF description of a result file's snapshots for ParaView (no data copy).

``write_xdmf(result.h5)`` writes ``result.xdmf`` beside it: a temporal
collection with one Uniform grid per snapshot, topology Polyvertex (one
vertex per DEM particle or MPM point), geometry XYZ from
``/snapshots/<k>/position_m`` and one Attribute per snapshot field
(velocity as a Vector, stress as a Tensor, mass/volume/radius/id as Scalars),
every DataItem pointing into the HDF5 file by a relative path
(``name.h5:/snapshots/00000/velocity_m_s``). Open the .xdmf in ParaView with
the "Xdmf3 Reader" (or "XDMF Reader"); speed = mag(velocity_m_s) via the
Calculator filter.

The Polyvertex connectivity (vertex k is point k) is not in the result file,
so it goes to a small sidecar ``name.xdmf.h5`` (one int64 index array per
distinct point count, ``/polyvertex_N``, shape (N, 1)) — no result data is
copied. Readers that require an explicit connectivity (meshio, some XDMF
library versions) need it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

from cases.results import G_SNAPSHOTS, SNAPSHOT_FIELDS


def _number_type(dtype) -> tuple[str, str]:
    dt = np.dtype(dtype)
    kind = "Float" if dt.kind == "f" else ("UInt" if dt.kind == "u" else "Int")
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


def sidecar_path(h5_path) -> Path:
    return Path(h5_path).with_suffix(".xdmf.h5")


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
        info = ET.SubElement(dom, "Information", Name="granbench")
        info.text = (f"case {attrs.get('case_label', '')} solver {attrs.get('solver', '')} "
                     f"version {attrs.get('solver_version', '')}; SI units, chute frame (x down the chute, "
                     f"z normal to the base); field units: "
                     + ", ".join(f"{k} [{v[0]}]" for k, v in SNAPSHOT_FIELDS.items()))
        coll = ET.SubElement(dom, "Grid", Name=f"{attrs.get('solver', '')} points", GridType="Collection",
                             CollectionType="Temporal")
        snaps = f[G_SNAPSHOTS]
        for k in sorted(snaps):
            g = snaps[k]
            n = g["position_m"].shape[0]
            grid = ET.SubElement(coll, "Grid", Name=f"snapshot {k}", GridType="Uniform")
            ET.SubElement(grid, "Time", Value=repr(float(g.attrs["time_s"])))
            topo = ET.SubElement(grid, "Topology", TopologyType="Polyvertex", NumberOfElements=str(n),
                                 NodesPerElement="1")
            conn = ET.SubElement(topo, "DataItem", Dimensions=f"{n} 1", NumberType="Int", Precision="8",
                                 Format="HDF")
            conn.text = f"{side}:/polyvertex_{n}"
            counts.add(n)
            geo = ET.SubElement(grid, "Geometry", GeometryType="XYZ")
            _item(geo, g["position_m"], f"{ref}:/{G_SNAPSHOTS}/{k}/position_m")
            for name in sorted(g):
                if name == "position_m":
                    continue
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


def write_xdmf(h5_path, out: Path | None = None) -> Path:
    """Write the XDMF file (and its connectivity sidecar) beside ``h5_path``
    (or at ``out``, which must be in the same folder)."""
    h5_path = Path(h5_path)
    out = Path(out) if out else xdmf_path(h5_path)
    if out.resolve().parent != h5_path.resolve().parent:
        raise ValueError(f"the XDMF file must sit beside {h5_path.name} (its DataItems use a relative path)")
    tree, counts = build_xdmf(h5_path)
    with h5py.File(sidecar_path(h5_path), "w") as f:
        f.attrs["doc"] = f"Polyvertex connectivity for {out.name} (vertex k = point k of {h5_path.name})"
        for n in sorted(counts):
            f.create_dataset(f"polyvertex_{n}", data=np.arange(n, dtype=np.int64).reshape(n, 1))
    with open(out, "wb") as fh:
        fh.write(b'<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n')
        tree.write(fh, encoding="utf-8", xml_declaration=False)
    return out
