"""Result integrity: fletcher32 on every dataset (values bitwise unchanged), the attribute digest,
verify_result, and damaged files seen by status / run / export / baseline check / report.

Damage is done on the raw bytes of a finished file, as a bad disk or a stray write would:
20 floats overwritten in the retaining-wall force series (found through the dataset's chunk
offset), or 4 KB of random bytes in the middle of the file.
"""

import h5py
import numpy as np
import pytest

from granbench.cases import load_case
from granbench.cases import results as R
from granbench.cases.runner import Target, run_targets
from tests.fakes.util import case_copy, cli, use_fake


def _write(path, checksum=True, monkeypatch=None):
    if not checksum:
        monkeypatch.setattr(R, "CHECKSUM", {})
    rng = np.random.default_rng(7)
    w = R.ResultWriter(path, case=load_case("chute_40:small"), solver="dem", solver_version="t", numerics={},
                       dt=1e-5, dt_reason="test", channel_width_m=0.15, wall_pressure_edges_m=np.linspace(0, 0.3, 5))
    for i in range(300):
        row = {"time_s": 0.01 * i, "kinetic_energy_J": rng.random(), "front_x_m": 0.1, "mass_lost_kg": 0.0,
               "wall_pressure_Pa": rng.random(4)}
        for wall in R.WALLS:
            row[f"force_{wall}_N"] = rng.normal(size=3)
        w.append_timeseries(**row)
    pts = {"position_m": rng.random((40, 3)), "velocity_m_s": rng.random((40, 3)), "mass_kg": rng.random(40),
           "volume_m3": rng.random(40), "id": np.arange(40)}
    w.write_snapshot(0.0, **pts)
    w.write_snapshot(1.0, **pts)
    w.close(completed=True, steps=10)
    if not checksum:
        monkeypatch.undo()
    return path


def flip_floats(path, dataset="timeseries/force_retaining_N", n=20):
    """Overwrite n float64 values of ``dataset`` in the file's raw bytes (not through HDF5)."""
    with h5py.File(path, "r") as f:
        d = f[dataset]
        off = d.id.get_offset()
        if off is None:  # chunked
            off = d.id.get_chunk_info(0).byte_offset
    with open(path, "r+b") as fh:
        fh.seek(off + 8 * 10)
        fh.write(np.full(n, 1e6).tobytes())


def random_middle(path, n=4096):
    size = path.stat().st_size
    with open(path, "r+b") as fh:
        fh.seek(size // 2)
        fh.write(np.random.default_rng(1).bytes(n))


def test_every_dataset_is_checksummed_and_values_are_bitwise_the_same(tmp_path, monkeypatch):
    a = _write(tmp_path / "a.h5")
    b = _write(tmp_path / "b.h5", checksum=False, monkeypatch=monkeypatch)
    with h5py.File(a) as fa, h5py.File(b) as fb:
        names = []
        fa.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        assert len(names) > 20
        for n in names:
            assert fa[n].fletcher32 and not fb[n].fletcher32, n
            assert fa[n].dtype == fb[n].dtype and fa[n][()].tobytes() == fb[n][()].tobytes(), n
    assert R.verify_result(a) is None
    assert "written without checksums" in R.verify_result(b)   # an older writer's file …
    with pytest.raises(R.ResultFormatError, match="without checksums.*never read as data; rerun it"):
        R.read_result(b)                                        # … is never read as data (issue 24)
    assert R.DIGEST_ATTR not in R.read_result(a).attrs          # integrity metadata, not a result attribute


@pytest.mark.parametrize("damage", [flip_floats, random_middle])
def test_damaged_file_is_named_by_verify_and_read(tmp_path, damage):
    p = _write(tmp_path / "run.h5")
    damage(p)
    why = R.verify_result(p)
    assert why and why.startswith("damaged"), why
    with pytest.raises(R.ResultFormatError) as e:
        R.read_result(p)
    assert str(p) in str(e.value) and "damaged" in str(e.value)


def test_an_attribute_changed_after_close_breaks_the_digest(tmp_path):
    p = _write(tmp_path / "run.h5")
    with h5py.File(p, "a") as f:
        f.attrs["dt_s"] = 2e-5
        f.attrs["target_key"] = "0" * 16        # the runner's stamp is outside the digest
    assert "attribute digest" in R.verify_result(p)
    with pytest.raises(R.ResultFormatError, match="damaged .*attribute digest"):
        R.read_result(p)


def test_writer_removes_a_symlinked_tmp_instead_of_writing_through_it(tmp_path):
    outside = tmp_path / "outside.h5"
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "run.h5.tmp").symlink_to(outside)      # dangling: h5py would create `outside`
    _write(tmp_path / "res" / "run.h5")
    assert not outside.exists() and R.verify_result(tmp_path / "res" / "run.h5") is None


# ---------------------------------------------------------------- through the runner and the CLI
@pytest.fixture
def damaged(tmp_path, monkeypatch):
    """A finished fake dem + mpm pair; dem gets 20 floats overwritten, mpm 4 KB of random bytes."""
    use_fake(monkeypatch)
    case, res = case_copy(tmp_path), tmp_path / "res"
    tt = [Target(f"{case}:small", s, results_dir=res) for s in ("dem", "mpm")]
    assert [r["status"] for r in run_targets(tt, quiet=True)] == ["done", "done"]
    flip_floats(tt[0].path)
    random_middle(tt[1].path)
    return case, res, tt


def test_status_and_run_detect_damage_and_rerun(damaged):
    case, res, tt = damaged
    for t in tt:
        st, why = t.state()
        assert st == "stale" and why.startswith(f"{t.path.name}: damaged"), why
    s = cli("status", f"{case}:small", "--results", res)
    lines = [ln for ln in s.stdout.splitlines() if ln.startswith("stale ")]
    assert s.returncode == 0 and len(lines) == 2 and all(": damaged: " in ln for ln in lines), s.stdout
    r = cli("run", f"{case}:small", "--results", res)
    assert r.returncode == 0 and "2 target(s): 2 done" in r.stdout, r.stdout + r.stderr
    assert "damaged" in r.stdout                                          # says why it reruns
    for t in tt:
        assert t.state()[0] == "done" and R.verify_result(t.path) is None
        assert R.read_result(t.path).timeseries["force_retaining_N"].max() < 1e6


def test_readers_fail_with_a_clear_message(damaged, tmp_path):
    case, res, tt = damaged
    for t in tt:
        e = cli("export", t.path)
        assert e.returncode == 2 and "Traceback" not in e.stderr, e.stderr
        assert f"error: {t.path}: damaged" in e.stderr, e.stderr
        assert not t.path.with_suffix(".xdmf").exists()
    # baseline check: the library case in this results folder, damaged → exit 2, nothing run
    lib = Target("chute_40:small", "dem", results_dir=res)
    assert run_targets([lib], quiet=True)[0]["status"] == "done"
    flip_floats(lib.path)
    mtime = lib.path.stat().st_mtime_ns
    b = cli("baseline", "check", "chute_40:small", "--solver", "dem", "--results", res)
    assert b.returncode == 2 and "Traceback" not in b.stderr, b.stdout + b.stderr
    assert f"error: {lib.path}: stale" in b.stderr and "damaged" in b.stderr and "--run" in b.stderr
    assert lib.path.stat().st_mtime_ns == mtime                           # nothing was run
    # report --no-run: the damaged files are not read; the page says why
    out = tmp_path / "reports"
    p = cli("report", f"{case}:small", "--no-run", "--results", res, "--out", out)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stdout + p.stderr
    assert f"warning: {tt[0].path}: damaged" in p.stderr and "without: DEM" in p.stdout, p.stdout + p.stderr
    page = next(out.rglob("report.md")).read_text()
    assert "damaged" in page


def test_baseline_check_runs_nothing_unless_asked(tmp_path, monkeypatch):
    use_fake(monkeypatch)
    res = tmp_path / "res"
    t = Target("chute_40:small", "dem", results_dir=res)
    b = cli("baseline", "check", "chute_40:small", "--solver", "dem", "--results", res)
    assert b.returncode == 2 and "Traceback" not in b.stderr
    assert f"error: {t.path}: missing (no result yet); nothing was run: pass --run" in b.stderr, b.stderr
    assert not res.exists() or not list(res.rglob("*.h5"))
    b = cli("baseline", "check", "chute_40:small", "--solver", "dem", "--results", res, "--run")
    assert b.returncode in (0, 1) and "running chute_40:small / dem: missing" in b.stdout, b.stdout + b.stderr
    assert t.state()[0] == "done"
