"""Result file: round trip, incomplete runs never look complete, unknown versions refused."""

import json
import multiprocessing as mp
import os
import signal

import h5py
import numpy as np
import pytest

from cases import load_case
from cases import results as R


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
    assert res.case["geometry"]["gate_x_m"] == 0.15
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


def test_schema_constants_pinned():
    """Changing a name or unit here breaks every stored result: bump SCHEMA_VERSION with it."""
    assert R.SCHEMA_VERSION == "1.0"
    assert R.WALLS == ("base", "lateral_left", "lateral_right", "retaining")
    assert {k: v[0] for k, v in R.TIMESERIES.items() if v[3]} == {
        "time_s": "s", "kinetic_energy_J": "J", "front_x_m": "m", "mass_lost_kg": "kg",
        "force_base_N": "N", "force_lateral_left_N": "N", "force_lateral_right_N": "N", "force_retaining_N": "N"}
    assert {k for k, v in R.SNAPSHOT_FIELDS.items() if v[3]} == {"position_m", "velocity_m_s", "mass_kg", "volume_m3"}
    assert json.dumps(R.WALL_FRAME["retaining"]) == "[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]"


def test_output_schedule_writes_t0_and_every_interval():
    s = R.OutputSchedule(0.005, 0.05, 0.1)
    dt, t, rows, snaps = 0.0011, 0.0, [], []
    row, snap = s.due(0.0)
    assert row and snap
    while t < 0.1 - 1e-12:
        t += dt
        row, snap = s.due(t)
        rows += [t] if row else []
        snaps += [t] if snap else []
    assert len(rows) == 20  # one per 5 ms interval after t = 0
    assert np.all(np.diff(rows) > 0.004)
    assert len(snaps) == 2


def test_package_source_hash_follows_the_python_sources(tmp_path):
    from cases.results import package_source_hash
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "notes.txt").write_text("ignored")
    h = package_source_hash(tmp_path, 16)
    assert len(h) == 16 and package_source_hash(tmp_path, 12) == h[:12]
    (tmp_path / "notes.txt").write_text("still ignored")
    assert package_source_hash(tmp_path, 16) == h
    (tmp_path / "a.py").write_text("x = 2\n")
    assert package_source_hash(tmp_path, 16) != h
