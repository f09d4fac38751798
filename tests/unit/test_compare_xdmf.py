"""The XDMF written by `granbench export` is valid XDMF 3 and references the HDF5
datasets (no copy; the Polyvertex connectivity 0..N−1 sits in a small sidecar
name.xdmf-connectivity.hdf5, never matched by a result glob): parsed with xml.etree, every DataItem path exists in the file with
the declared dimensions and number type, every Information has Name and Value,
the time collection matches the snapshots and every step has its own Geometry.
Read back with meshio's TimeSeriesReader (a test dependency), the steps, times,
moving positions and point data equal the snapshots; read with ParaView's Xdmf3
readers (when pvpython is on PATH) the points move between two time steps."""

import json
import os
import shutil
import subprocess
import textwrap
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cli.export import main as export_main
from granbench.cases.results import ResultWriter
from granbench.compare.synthetic import write_synthetic
from granbench.compare.xdmf import sidecar_path, write_xdmf


def check_xdmf(xdmf_path, h5_path):
    tree = ET.parse(xdmf_path)
    root = tree.getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    # XDMF 3 (the Xdmf3 library ParaView uses) aborts on an Information without Name and Value
    for info in root.iter("Information"):
        assert info.get("Name") and info.get("Value") is not None, ET.tostring(info)
    coll = root.find("Domain/Grid")
    assert coll.get("GridType") == "Collection" and coll.get("CollectionType") == "Temporal"
    grids = coll.findall("Grid")
    assert len(list(coll)) == len(grids)   # nothing but the step grids (meshio counts the children as steps)
    with h5py.File(h5_path, "r") as f, h5py.File(sidecar_path(h5_path), "r") as side:
        snaps = sorted(f["snapshots"])
        assert len(grids) == len(snaps)
        times = []
        for g, k in zip(grids, snaps):
            assert g.get("GridType") == "Uniform"
            times.append(float(g.find("Time").get("Value")))
            assert times[-1] == pytest.approx(f["snapshots"][k].attrs["time_s"])
            topo = g.find("Topology")
            n = f["snapshots"][k]["position_m"].shape[0]
            assert topo.get("TopologyType") == "Polyvertex" and int(topo.get("NumberOfElements")) == n
            geo = g.findall("Geometry")
            assert len(geo) == 1 and geo[0].get("GeometryType") == "XYZ"
            # the step's OWN positions, not the first snapshot's
            assert geo[0].find("DataItem").text.strip() == f"{h5_path.name}:/snapshots/{k}/position_m"
            items = g.findall(".//DataItem")
            conn = side[topo.find("DataItem").text.split(":", 1)[1]][()]
            assert conn.shape == (n, 1) and (conn[:, 0] == np.arange(n)).all()
            names = {a.get("Name") for a in g.findall("Attribute")}
            assert names == set(f["snapshots"][k])          # position_m too: meshio's per-step positions
            for a in g.findall("Attribute"):
                assert a.get("Center") == "Node" and len(list(a)) == 1
            for it in items:
                assert it.get("Format") == "HDF"
                fname, dpath = it.text.strip().split(":", 1)
                # relative: the XDMF sits beside the file; connectivity lives in the small sidecar
                assert fname in (h5_path.name, sidecar_path(h5_path).name)
                src = f if fname == h5_path.name else side
                assert dpath in src, dpath
                d = src[dpath]
                assert tuple(int(s) for s in it.get("Dimensions").split()) == d.shape
                assert it.get("NumberType") == ("Float" if d.dtype.kind == "f" else "Int")
                assert int(it.get("Precision")) == d.dtype.itemsize
        assert np.all(np.diff(times) > 0)
    return grids


def write_moving_dem(path):
    """A small DEM result through ResultWriter: 6 grains moving down the chute with
    every optional DEM field, two of them lost before the last snapshot (the point
    count changes, so the connectivity sidecar holds two arrays)."""
    case = load_case("chute_40:small")
    rng = np.random.default_rng(3)
    n = 6
    p0 = rng.random((n, 3)) * 0.1
    with ResultWriter(path, case=case, solver="dem", solver_version="test-1", numerics={}, dt=1e-5,
                      dt_reason="test", channel_width_m=0.2) as w:
        for k, t in enumerate((0.0, 0.1, 0.2)):
            m = n if k < 2 else n - 2
            w.write_snapshot(t, position_m=p0[:m] + [2.0 * t * t, 0.0, -0.1 * t], velocity_m_s=np.tile(
                [4.0 * t, 0.0, -0.1], (m, 1)), mass_kg=np.full(m, 0.01 + k), volume_m3=np.full(m, 4e-6),
                radius_m=np.full(m, 0.007), angular_velocity_rad_s=rng.normal(size=(m, 3)),
                id=np.arange(m) + 10, colour=np.arange(m) % 2)
    return path


@pytest.mark.parametrize("solver", ["dem", "mpm"])
def test_xdmf_references_every_snapshot_dataset(tmp_path, solver):
    p, _ = write_synthetic(tmp_path / f"{solver}-k.h5", solver, end_time_s=0.3)
    out = write_xdmf(p)
    assert out == p.with_suffix(".xdmf") and out.exists()
    grids = check_xdmf(out, p)
    types = {a.get("Name"): a.get("AttributeType") for a in grids[0].findall("Attribute")}
    assert types["velocity_m_s"] == "Vector" and types["mass_kg"] == "Scalar" and types["position_m"] == "Vector"
    if solver == "mpm":
        assert types["stress_Pa"] == "Tensor"
    # no data copied: the XDMF and its connectivity sidecar are small next to the HDF5 file
    assert out.stat().st_size + sidecar_path(p).stat().st_size < p.stat().st_size / 2


def test_xdmf_of_a_changing_point_count(tmp_path):
    p = write_moving_dem(tmp_path / "dem-k.h5")
    grids = check_xdmf(write_xdmf(p), p)
    types = {a.get("Name"): a.get("AttributeType") for a in grids[0].findall("Attribute")}
    assert types["colour"] == types["id"] == types["radius_m"] == "Scalar"
    assert types["angular_velocity_rad_s"] == "Vector"
    with h5py.File(sidecar_path(p), "r") as side:
        assert sorted(side) == ["polyvertex_4", "polyvertex_6"]


def test_export_cli(tmp_path, capsys):
    p, _ = write_synthetic(tmp_path / "dem-k.h5", "dem", end_time_s=0.2)
    assert export_main([str(p)]) == 0
    assert "wrote" in capsys.readouterr().out and p.with_suffix(".xdmf").exists()
    check_xdmf(p.with_suffix(".xdmf"), p)
    assert export_main([str(tmp_path / "nope.h5")]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        export_main([])
    assert e.value.code == 2


def meshio_steps(meshio, xdmf):
    """Every step as meshio's TimeSeriesReader gives it: (t, positions from the step's
    point data, positions from the step's own Geometry, point data), plus the mesh
    read_points_cells returns and the step count.

    meshio reads ONE mesh (read_points_cells: the first grid's Topology and Geometry)
    and per step only Time and Attributes (read_data); the moving positions therefore
    come as the position_m point attribute. The step's own Geometry is read with
    meshio's parser by pointing the reader's mesh_grid at that step's grid."""
    steps = []
    with meshio.xdmf.TimeSeriesReader(str(xdmf)) as reader:
        mesh = reader.read_points_cells()
        for k in range(reader.num_steps):
            t, point_data, _ = reader.read_data(k)
            steps.append([t, point_data.pop("position_m"), None, point_data])
        for k in range(reader.num_steps):
            reader.mesh_grid = reader.collection[k]
            pts, cells = reader.read_points_cells()
            assert cells[0].type == "vertex" and len(cells[0].data) == len(pts)
            steps[k][2] = pts
        return mesh, reader.num_steps, steps


@pytest.mark.parametrize("solver", ["dem", "mpm", "moving-dem"])
def test_meshio_reads_the_moving_time_series(tmp_path, solver):
    meshio = pytest.importorskip("meshio")   # in the test extra (pyproject): meshio>=5.3
    if solver == "moving-dem":
        p = write_moving_dem(tmp_path / "dem-k.h5")
    else:
        p, _ = write_synthetic(tmp_path / f"{solver}-k.h5", solver, end_time_s=0.3)
    (points, cells), num_steps, steps = meshio_steps(meshio, write_xdmf(p))
    with h5py.File(p, "r") as f:
        snaps = [f["snapshots"][k] for k in sorted(f["snapshots"])]
        assert num_steps == len(snaps) == len(steps) >= 3
        np.testing.assert_array_equal(points, snaps[0]["position_m"][()])
        assert cells[0].type == "vertex" and (cells[0].data[:, 0] == np.arange(len(points))).all()
        for (t, pos_data, pos_geo, point_data), g in zip(steps, snaps):
            assert t == pytest.approx(g.attrs["time_s"], rel=0, abs=0)
            np.testing.assert_array_equal(pos_data, g["position_m"][()])
            np.testing.assert_array_equal(pos_geo, g["position_m"][()])
            assert set(point_data) == set(g) - {"position_m"}
            for name, arr in point_data.items():
                np.testing.assert_array_equal(arr, g[name][()], err_msg=name)
    # the points move: every later step differs from the first (and the last from the one before)
    for k in range(1, len(steps)):
        a, b = steps[0][1], steps[k][1]
        assert a.shape != b.shape or not np.allclose(a, b), k
    assert not np.array_equal(steps[-2][2][:len(steps[-1][2])], steps[-1][2])


PVPYTHON_SCRIPT = textwrap.dedent("""
    import json, sys
    from paraview import servermanager
    from paraview.simple import Xdmf3ReaderS, Xdmf3ReaderT
    path = sys.argv[1]
    res = {}
    for ctor in (Xdmf3ReaderS, Xdmf3ReaderT):
        r = ctor(FileName=[path])
        times = list(r.TimestepValues)
        steps = []
        for t in (times[0], times[-1]):
            r.UpdatePipeline(t)
            d = servermanager.Fetch(r)
            pd = d.GetPointData()
            steps.append(dict(t=t, points=d.GetNumberOfPoints(), cells=d.GetNumberOfCells(),
                              bounds=list(d.GetBounds()),
                              arrays={pd.GetArrayName(i): pd.GetArray(i).GetNumberOfComponents()
                                      for i in range(pd.GetNumberOfArrays())}))
        res[ctor.__name__] = dict(times=times, steps=steps)
    print("RESULT " + json.dumps(res))
""")


@pytest.mark.skipif(shutil.which("pvpython") is None,
                    reason="pvpython (ParaView) is not on PATH: the Xdmf3 reader check needs it "
                           "(Debian: apt-get install paraview)")
@pytest.mark.parametrize("solver", ["dem", "mpm", "moving-dem"])
def test_paraview_xdmf3_reader_sees_moving_points(tmp_path, solver):
    if solver == "moving-dem":   # every optional DEM field, and fewer points in the last snapshot
        p = write_moving_dem(tmp_path / "dem-k.h5")
    else:
        p, _ = write_synthetic(tmp_path / f"{solver}-k.h5", solver, end_time_s=0.3)
    out = write_xdmf(p)
    script = tmp_path / "read_xdmf.py"
    script.write_text(PVPYTHON_SCRIPT)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.setdefault("QT_QPA_PLATFORM", "offscreen")
    proc = subprocess.run(["pvpython", str(script), str(out)], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path, env=env)
    tail = (proc.stdout + proc.stderr)[-3000:]
    assert proc.returncode == 0, tail
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert line, tail
    res = json.loads(line[-1][len("RESULT "):])
    with h5py.File(p, "r") as f:
        snaps = [f["snapshots"][k] for k in sorted(f["snapshots"])]
        first, last = snaps[0]["position_m"][()], snaps[-1]["position_m"][()]
        t_all = [g.attrs["time_s"] for g in snaps]
        # components per point: scalars 1, vectors 3, the stress tensor 9
        fields = {name: int(np.prod(d.shape[1:])) for name, d in snaps[0].items()}
    for reader in ("Xdmf3ReaderS", "Xdmf3ReaderT"):
        r = res[reader]
        assert r["times"] == pytest.approx(t_all), reader
        s0, s1 = r["steps"]
        for s, pos in ((s0, first), (s1, last)):
            assert s["points"] == s["cells"] == len(pos), reader
            assert s["bounds"] == pytest.approx([pos[:, 0].min(), pos[:, 0].max(), pos[:, 1].min(),
                                                 pos[:, 1].max(), pos[:, 2].min(), pos[:, 2].max()]), reader
            assert s["arrays"] == fields, reader
        assert s1["bounds"][1] > s0["bounds"][1] + 0.01, reader     # the front moved down the chute


# ---- the sidecar is never taken for a result (issue 30 item 2) ----
def _exported_case_folder(tmp_path, capsys):
    """A case folder with a runner-named DEM result and an MPM one, each exported twice."""
    folder = tmp_path / "chute_40__small"
    folder.mkdir()
    dem, _ = write_synthetic(folder / f"dem-{'0123456789abcdef'}.h5", "dem", seed=1, end_time_s=0.2)
    mpm, _ = write_synthetic(folder / f"mpm-{'fedcba9876543210'}.h5", "mpm", seed=1, end_time_s=0.2)
    for _ in range(2):                                   # a re-export replaces the pair in place
        assert export_main([str(dem), str(mpm)]) == 0
    capsys.readouterr()
    return folder, dem, mpm


def test_result_globs_match_only_results_after_an_export(tmp_path, capsys):
    folder, dem, mpm = _exported_case_folder(tmp_path, capsys)
    key = dem.stem.split("-", 1)[1]
    assert sorted(folder.glob("dem-*.h5")) == [dem]
    assert sorted(folder.glob("mpm-*.h5")) == [mpm]
    assert sorted(folder.glob(f"*-{key}.h5")) == [dem]
    assert sorted(folder.glob("*.h5")) == [dem, mpm]
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [dem.name, mpm.name, dem.with_suffix(".xdmf").name, mpm.with_suffix(".xdmf").name,
         sidecar_path(dem).name, sidecar_path(mpm).name])          # nothing stray, no .tmp
    import granbench
    for p in folder.glob("*-*.h5"):                       # the README's glob, through the Python API
        granbench.load(p)
    # the README's shell line: granbench export results/chute_40__small/dem-*.h5 (its expansion)
    assert export_main(sorted(map(str, folder.glob("dem-*.h5")))) == 0
    assert export_main(sorted(map(str, folder.glob("*.h5")))) == 0
    assert "error" not in capsys.readouterr().err


def test_meshio_reads_the_renamed_sidecar(tmp_path, capsys):
    meshio = pytest.importorskip("meshio")
    folder, dem, _ = _exported_case_folder(tmp_path, capsys)
    assert sidecar_path(dem).suffix != ".h5"
    (points, cells), num_steps, _ = meshio_steps(meshio, dem.with_suffix(".xdmf"))
    assert num_steps >= 2 and cells[0].data.shape == (len(points), 1)


def test_reexport_removes_the_old_sidecar_name(tmp_path, capsys):
    """An export by an earlier version left ``NAME.xdmf.h5``: the next export removes it, and an
    argument list that still names it (a glob expanded before) skips it instead of failing."""
    p, _ = write_synthetic(tmp_path / "dem-0123456789abcdef.h5", "dem", seed=1, end_time_s=0.2)
    old = p.with_suffix(".xdmf.h5")
    with h5py.File(old, "w") as f:                       # the old sidecar's form
        f.attrs["doc"] = f"Polyvertex connectivity for {p.with_suffix('.xdmf').name} (vertex k = point k of {p.name})"
        f.create_dataset("polyvertex_3", data=np.arange(3, dtype=np.int32).reshape(3, 1))
    assert export_main([str(p), str(old)]) == 0
    out = capsys.readouterr()
    assert not old.exists() and "not a result" in out.out + out.err
    assert sorted(tmp_path.glob("*.h5")) == [p]


def test_runner_owns_and_cleans_the_sidecar(tmp_path, capsys, monkeypatch):
    """clean removes the export's pair (the new sidecar name and the old one), and the runner's
    result discovery never lists a sidecar."""
    from granbench.cases.runner import Target
    from granbench.cases.runner.targets import INDEX
    t = Target("chute_40:small", "dem", results_dir=tmp_path / "res")
    t.folder.mkdir(parents=True)
    write_synthetic(t.path, "dem", seed=1, end_time_s=0.2)
    assert export_main([str(t.path)]) == 0
    old = t.path.with_suffix(".xdmf.h5")
    old.write_bytes(b"")
    assert {sidecar_path(t.path).name, old.name} <= set(t.owned_names())
    assert [p for p, _, _ in INDEX.completed(t.folder, "dem")] == [t.path]
    from granbench.cli.main import main
    assert main(["clean", "chute_40:small", "--solver", "dem", "--results", str(tmp_path / "res")]) == 0
    assert list(t.folder.iterdir()) == []
