"""Result file: round trip, incomplete runs never look complete, unknown versions refused."""

import dataclasses
import json
import math
import multiprocessing as mp
import os
import signal

import h5py
import numpy as np
import pytest

from granbench.cases import Case, load_case
from granbench.cases import results as R


def _writer(path, case=None, **kw):
    case = case or load_case("chute_40:small")
    return R.ResultWriter(path, case=case, solver="dem", solver_version="test-1", numerics={"dt_safety": 0.05},
                          dt=6.25e-6, dt_reason="test", channel_width_m=0.15,
                          wall_pressure_edges_m=np.linspace(0, 0.3, 9), **kw)


def _row(t, rng):
    row = {"time_s": t, "kinetic_energy_J": rng.random(), "front_x_m": 0.1 + t, "mass_lost_kg": 0.0,
           "wall_pressure_Pa": rng.random(8), "max_overlap_ratio": 0.01}
    for w in R.WALLS:
        row[f"force_{w}_N"] = rng.normal(size=3)
    return row


def test_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    rows = [_row(0.005 * i, rng) for i in range(600)]  # > 2 chunks
    pts = {"position_m": rng.random((50, 3)), "velocity_m_s": rng.random((50, 3)), "mass_kg": rng.random(50),
           "volume_m3": rng.random(50), "radius_m": rng.random(50), "id": np.arange(50)}
    with _writer(tmp_path / "run.h5", extra={"porosity_achieved": 0.41}) as w:
        for r in rows:
            w.append_timeseries(**r)
        w.write_snapshot(0.0, **pts)
        w.write_snapshot(0.5, **pts)
        w.set_steps(1234)
    assert not (tmp_path / "run.h5.tmp").exists()
    res = R.read_result(tmp_path / "run.h5")
    assert res.completed and res.solver == "dem" and res.attrs["steps"] == 1234
    assert res.attrs["schema_version"] == R.SCHEMA_VERSION
    assert res.attrs["case_hash"] == load_case("chute_40:small").content_hash
    # the reader hands over the validated Case, equal to the one written (source: the result file)
    case = load_case("chute_40:small")
    assert isinstance(res.case, Case) and res.case.content_hash == case.content_hash
    assert dataclasses.replace(res.case, source=case.source) == case
    assert res.case.source == str(tmp_path / "run.h5")
    assert res.case.geometry.gate_x_m == 0.15 and res.case.geometry.inclination_rad == case.geometry.inclination_rad
    assert res.numerics == {"dt_safety": 0.05} and res.extra == {"porosity_achieved": 0.41}
    assert res.attrs["dt_s"] == 6.25e-6 and res.channel_width_m == 0.15
    np.testing.assert_array_equal(res.time_s, [r["time_s"] for r in rows])
    F = np.array([r["force_retaining_N"] for r in rows])
    np.testing.assert_array_equal(res.timeseries["force_retaining_N"], F)
    # derived components with the documented frame: retaining normal = +x, tangential = +z
    np.testing.assert_array_equal(res.timeseries["force_retaining_normal_N"], F[:, 0])
    np.testing.assert_array_equal(res.timeseries["force_retaining_tangential_N"], F[:, 2])
    Fb = np.array([r["force_base_N"] for r in rows])
    np.testing.assert_array_equal(res.timeseries["force_base_normal_N"], -Fb[:, 2])
    assert res.timeseries["wall_pressure_Pa"].shape == (600, 8)
    assert res.units["force_base_N"] == "N" and res.units["time_s"] == "s"
    np.testing.assert_array_equal(res.wall_pressure_edges_m, np.linspace(0, 0.3, 9))
    assert [s.time_s for s in res.snapshots] == [0.0, 0.5]
    for k, v in pts.items():
        np.testing.assert_array_equal(res.snapshots[1][k], v)


def test_failed_run_is_kept_and_marked_incomplete(tmp_path):
    rng = np.random.default_rng(1)
    with pytest.raises(RuntimeError):
        with _writer(tmp_path / "run.h5") as w:
            w.append_timeseries(**_row(0.0, rng))
            w.append_timeseries(**_row(0.005, rng))
            raise RuntimeError("NaN in velocities at step 99")
    assert not (tmp_path / "run.h5").exists()
    bad = tmp_path / "run.incomplete.h5"
    with pytest.raises(R.IncompleteResultError, match="NaN in velocities"):
        R.read_result(bad)
    res = R.read_result(bad, allow_incomplete=True)
    assert not res.completed and len(res.time_s) == 2  # what was written is kept


def _killed_writer(path):
    rng = np.random.default_rng(2)
    w = _writer(path)
    for i in range(300):
        w.append_timeseries(**_row(0.005 * i, rng))
    w.flush()
    os.kill(os.getpid(), signal.SIGKILL)


def test_killed_run_never_looks_complete(tmp_path):
    p = mp.get_context("fork").Process(target=_killed_writer, args=(tmp_path / "run.h5",))
    p.start()
    p.join(60)
    assert p.exitcode == -signal.SIGKILL
    assert not (tmp_path / "run.h5").exists()
    assert (tmp_path / "run.h5.tmp").exists()
    with pytest.raises(R.IncompleteResultError):
        R.read_result(tmp_path / "run.h5.tmp")


def test_unknown_schema_version_rejected(tmp_path):
    with _writer(tmp_path / "run.h5") as w:
        w.append_timeseries(**_row(0.0, np.random.default_rng(3)))
    with h5py.File(tmp_path / "run.h5", "a") as f:
        f.attrs["schema_version"] = "99.0"
    with pytest.raises(R.ResultFormatError, match="schema version '99.0' is not supported"):
        R.read_result(tmp_path / "run.h5")
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(R.ResultFormatError, match="not a readable HDF5"):
        R.read_result(tmp_path / "junk.h5")


def test_writer_refuses_undeclared_or_missing_columns(tmp_path):
    rng = np.random.default_rng(4)
    w = _writer(tmp_path / "run.h5")
    with pytest.raises(KeyError, match="unknown time-series column"):
        w.append_timeseries(**_row(0.0, rng), force_gate_N=np.zeros(3))
    r = _row(0.0, rng)
    del r["front_x_m"]
    with pytest.raises(KeyError, match="required time-series column"):
        w.append_timeseries(**r)
    with pytest.raises(KeyError, match="required snapshot field"):
        w.write_snapshot(0.0, position_m=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        w.write_snapshot(0.0, position_m=np.zeros((2, 2)), velocity_m_s=np.zeros((2, 3)), mass_kg=np.ones(2),
                         volume_m3=np.ones(2))
    w.close(completed=False, failure="test")


def test_result_case_keeps_its_overrides(tmp_path):
    case = load_case("chute_40:small", ["geometry.inclination_deg=35"])
    with _writer(tmp_path / "run.h5", case=case) as w:
        w.append_timeseries(**_row(0.0, np.random.default_rng(5)))
    res = R.read_result(tmp_path / "run.h5")
    assert res.case.overrides == ("geometry.inclination_deg=35",)
    assert dataclasses.replace(res.case, source=case.source) == case
    assert res.case.geometry.inclination_rad == math.radians(35.0)


@pytest.mark.parametrize("edit, parts", [
    (lambda d: d["material"].update(porosity=1.5), ("material.porosity", "1.5", "must be <")),
    (lambda d: d["geometry"].pop("chute_width_m"), ("geometry.chute_width_m", "required when geometry.kind")),
    (lambda d: d["contact"].update(kn=1.0), ("contact.kn", "unknown key")),
])
def test_stored_case_that_does_not_validate_is_refused(tmp_path, edit, parts):
    """The case a result file carries goes through the loader's validation; an error names the file."""
    path = tmp_path / "run.h5"
    with _writer(path) as w:
        w.append_timeseries(**_row(0.0, np.random.default_rng(6)))
    with h5py.File(path, "a") as f:
        d = json.loads(f["provenance"].attrs["case_json"])
        edit(d)
        f["provenance"].attrs["case_json"] = json.dumps(d)
    with pytest.raises(R.ResultFormatError) as ei:
        R.read_result(path)
    msg = str(ei.value)
    assert str(path) in msg and "case_json" in msg, msg
    for p in parts:
        assert p in msg, msg
    with h5py.File(path, "a") as f:
        f["provenance"].attrs["case_json"] = "{not json"
    with pytest.raises(R.ResultFormatError, match="not valid JSON"):
        R.read_result(path)


def test_wall_columns_come_from_the_wall_registry():
    """WALLS / WALL_FRAME are the registry's reported walls and frames; the column names are pinned."""
    from granbench.cases import walls
    assert R.WALLS == walls.REPORTED
    for w in R.WALLS:
        assert R.WALL_FRAME[w] == (walls.wall(w).normal_out, walls.wall(w).tangent)
    cols = [f"force_{w}_N" for w in R.WALLS]
    assert cols == ["force_base_N", "force_lateral_left_N", "force_lateral_right_N", "force_retaining_N"]
    assert sorted(R.DERIVED_TIMESERIES) == sorted(
        f"force_{w}_{c}_N" for w in ("base", "lateral_left", "lateral_right", "retaining")
        for c in ("normal", "tangential"))
    assert R.WALL_FRAME["base"] == ((0.0, 0.0, -1.0), (1.0, 0.0, 0.0))
    assert R.WALL_FRAME["lateral_left"] == ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0))
    assert R.WALL_FRAME["lateral_right"] == ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0))


def test_schema_constants_pinned():
    """Changing a name or unit here breaks every stored result: bump SCHEMA_VERSION with it."""
    assert R.SCHEMA_VERSION == "1.0"
    assert R.WALLS == ("base", "lateral_left", "lateral_right", "retaining")
    assert {k: v[0] for k, v in R.TIMESERIES.items() if v[3]} == {
        "time_s": "s", "kinetic_energy_J": "J", "front_x_m": "m", "mass_lost_kg": "kg",
        "force_base_N": "N", "force_lateral_left_N": "N", "force_lateral_right_N": "N", "force_retaining_N": "N"}
    assert {k for k, v in R.SNAPSHOT_FIELDS.items() if v[3]} == {"position_m", "velocity_m_s", "mass_kg", "volume_m3"}
    assert json.dumps(R.WALL_FRAME["retaining"]) == "[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]"


def test_package_source_hash_follows_the_python_sources(tmp_path):
    from granbench.cases.results import package_source_hash
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "notes.txt").write_text("ignored")
    h = package_source_hash(tmp_path, 16)
    assert len(h) == 16 and package_source_hash(tmp_path, 12) == h[:12]
    (tmp_path / "notes.txt").write_text("still ignored")
    assert package_source_hash(tmp_path, 16) == h
    (tmp_path / "a.py").write_text("x = 2\n")
    assert package_source_hash(tmp_path, 16) != h


def test_git_commit_reads_without_writing_the_index(tmp_path):
    """The provenance stamp runs in every worker beside a user's checkout: a plain ``git status``
    refreshes a stale index (a file touched, content unchanged) by writing .git/index through
    .git/index.lock, which made the user's own ``git commit`` fail; the stamp must leave the index as
    it was (same inode: git replaces the file by renaming the lock over it)."""
    import subprocess
    import time

    def git(*a):
        subprocess.run(["git", "-c", "user.email=t@t", "-c", "user.name=t", *a], cwd=tmp_path, check=True,
                       capture_output=True)
    git("init", "-q")
    (tmp_path / "f").write_text("a\n")
    git("add", "f")
    git("commit", "-qm", "x")
    index = tmp_path / ".git" / "index"
    later = time.time() + 5                       # the file looks changed to git's stat check
    os.utime(tmp_path / "f", (later, later))
    before = index.stat()
    head = R.git_commit(tmp_path)
    assert len(head) == 40 and "+dirty" not in head   # content unchanged: clean
    after = index.stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    (tmp_path / "f").write_text("b\n")
    assert R.git_commit(tmp_path).endswith("+dirty")
