"""The XDMF written by `granbench export` references the HDF5 datasets (no copy;
the Polyvertex connectivity 0..N−1 sits in a small sidecar name.xdmf.h5):
parsed with xml.etree, every DataItem path exists in the file with the declared
dimensions and number type, and the time collection matches the snapshots."""

import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from cases.cli.export import main as export_main
from compare.synthetic import write_synthetic
from compare.xdmf import write_xdmf


def check_xdmf(xdmf_path, h5_path):
    tree = ET.parse(xdmf_path)
    root = tree.getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    coll = root.find("Domain/Grid")
    assert coll.get("GridType") == "Collection" and coll.get("CollectionType") == "Temporal"
    grids = coll.findall("Grid")
    with h5py.File(h5_path, "r") as f, h5py.File(h5_path.with_suffix(".xdmf.h5"), "r") as side:
        snaps = sorted(f["snapshots"])
        assert len(grids) == len(snaps)
        times = []
        for g, k in zip(grids, snaps):
            times.append(float(g.find("Time").get("Value")))
            assert times[-1] == pytest.approx(f["snapshots"][k].attrs["time_s"])
            topo = g.find("Topology")
            n = f["snapshots"][k]["position_m"].shape[0]
            assert topo.get("TopologyType") == "Polyvertex" and int(topo.get("NumberOfElements")) == n
            assert g.find("Geometry").get("GeometryType") == "XYZ"
            items = g.findall(".//DataItem")
            conn = side[topo.find("DataItem").text.split(":", 1)[1]][()]
            assert conn.shape == (n, 1) and (conn[:, 0] == np.arange(n)).all()
            names = {a.get("Name") for a in g.findall("Attribute")}
            assert names == set(f["snapshots"][k]) - {"position_m"}
            for it in items:
                assert it.get("Format") == "HDF"
                fname, dpath = it.text.strip().split(":", 1)
                # relative: the XDMF sits beside the file; connectivity lives in the small sidecar
                assert fname in (h5_path.name, h5_path.with_suffix(".xdmf.h5").name)
                src = f if fname == h5_path.name else side
                assert dpath in src, dpath
                d = src[dpath]
                assert tuple(int(s) for s in it.get("Dimensions").split()) == d.shape
                assert it.get("NumberType") == ("Float" if d.dtype.kind == "f" else "Int")
                assert int(it.get("Precision")) == d.dtype.itemsize
        assert np.all(np.diff(times) > 0)
    return grids


@pytest.mark.parametrize("solver", ["dem", "mpm"])
def test_xdmf_references_every_snapshot_dataset(tmp_path, solver):
    p, _ = write_synthetic(tmp_path / f"{solver}-k.h5", solver, end_time_s=0.3)
    out = write_xdmf(p)
    assert out == p.with_suffix(".xdmf") and out.exists()
    grids = check_xdmf(out, p)
    types = {a.get("Name"): a.get("AttributeType") for a in grids[0].findall("Attribute")}
    assert types["velocity_m_s"] == "Vector" and types["mass_kg"] == "Scalar"
    if solver == "mpm":
        assert types["stress_Pa"] == "Tensor"
    # no data copied: the XDMF and its connectivity sidecar are small next to the HDF5 file
    assert out.stat().st_size + p.with_suffix(".xdmf.h5").stat().st_size < p.stat().st_size / 2


def test_export_cli(tmp_path, capsys):
    p, _ = write_synthetic(tmp_path / "dem-k.h5", "dem", end_time_s=0.2)
    assert export_main([str(p)]) == 0
    assert "wrote" in capsys.readouterr().out and p.with_suffix(".xdmf").exists()
    assert export_main([str(tmp_path / "nope.h5")]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        export_main([])
    assert e.value.code == 2


def test_meshio_reads_the_time_series_if_installed(tmp_path):
    # optional second reader (meshio is not a dependency): skipped cleanly when absent
    meshio = pytest.importorskip("meshio")
    p, _ = write_synthetic(tmp_path / "mpm-k.h5", "mpm", end_time_s=0.2)
    out = write_xdmf(p)
    with meshio.xdmf.TimeSeriesReader(str(out)) as reader:
        points, cells = reader.read_points_cells()   # meshio keeps the first grid's points
        with h5py.File(p, "r") as f:
            assert points.shape == f["snapshots/00000/position_m"].shape
            assert cells[0].type == "vertex" and len(cells[0].data) == len(points)
            for k in range(reader.num_steps):
                t, point_data, _ = reader.read_data(k)
                assert t == pytest.approx(f[f"snapshots/{k:05d}"].attrs["time_s"])
                assert point_data["velocity_m_s"].shape == f[f"snapshots/{k:05d}/velocity_m_s"].shape
