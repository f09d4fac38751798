"""The Python API (granbench/): load a result as pandas frames, metrics of chute and bodies cases,
run a case through the runner, and `import granbench` from a folder whose compare.py / cases.py
would shadow the project's packages."""

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import granbench
from granbench.cases import Case, load_case
from granbench.cases import results as R
from granbench.compare import synthetic_bodies as SB
from granbench.compare.metrics import run_metrics
from granbench.compare.synthetic import write_synthetic

ROOT = Path(__file__).resolve().parents[2]
EDGES = np.linspace(0.0, 0.3, 9)


def _known_file(path, rows: int = 5):
    """A chute_40:small result with known rows: force_<wall>_N = (i, 10 i, 100 i) + wall number."""
    case = load_case("chute_40:small")
    w = R.ResultWriter(path, case=case, solver="dem", solver_version="test-1", numerics={}, dt=1e-5,
                       dt_reason="test", channel_width_m=0.15, wall_pressure_edges_m=EDGES)
    with w:
        for i in range(rows):
            row = {"time_s": 0.01 * i, "kinetic_energy_J": 2.0 * i, "front_x_m": 0.1 + i, "mass_lost_kg": 0.0,
                   "wall_pressure_Pa": np.arange(8) + 100.0 * i}
            for k, wall in enumerate(R.WALLS):
                row[f"force_{wall}_N"] = np.array([i, 10 * i, 100 * i], float) + k
            w.append_timeseries(**row)
        pts = {"position_m": np.zeros((4, 3)), "velocity_m_s": np.ones((4, 3)), "mass_kg": np.full(4, 0.5),
               "volume_m3": np.full(4, 1e-6)}
        for t in (0.0, 0.02, 0.04):
            w.write_snapshot(t, **{**pts, "position_m": np.full((4, 3), t)})
        w.set_steps(4000)
    return path


@pytest.fixture(scope="module")
def chute(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("api") / "dem-chute.h5", "dem", seed=1)[0]


@pytest.fixture(scope="module")
def drum(tmp_path_factory):
    return SB.write_drum(tmp_path_factory.mktemp("api") / "dem-drum.h5", "dem", seed=1)[0]


# ------------------------------------------------------------------ load: columns, values, dtypes
def test_load_splits_vectors_into_named_scalar_columns(tmp_path):
    r = granbench.load(_known_file(tmp_path / "run.h5"))
    assert isinstance(r, granbench.Run) and isinstance(r.case, Case) and r.case.label == "chute_40:small"
    df = r.timeseries
    assert isinstance(df, pd.DataFrame) and df.index.name == "time_s" and len(df) == 5
    np.testing.assert_allclose(df.index.to_numpy(), 0.01 * np.arange(5))
    assert (df.dtypes == "float64").all()
    expected = {"kinetic_energy_J", "front_x_m", "mass_lost_kg", *(f"wall_pressure_bin{i}_Pa" for i in range(8))}
    for wall in R.WALLS:
        expected |= {f"force_{wall}_x_N", f"force_{wall}_y_N", f"force_{wall}_z_N", f"force_{wall}_normal_N",
                     f"force_{wall}_tangential_N"}
    assert set(df.columns) == expected
    assert not {f"force_{wall}_N" for wall in R.WALLS} & set(df.columns)      # the vectors are split
    i = np.arange(5.0)
    k = R.WALLS.index("retaining")
    np.testing.assert_array_equal(df["force_retaining_x_N"], i + k)
    np.testing.assert_array_equal(df["force_retaining_y_N"], 10 * i + k)
    np.testing.assert_array_equal(df["force_retaining_z_N"], 100 * i + k)
    # the derived columns as stored: retaining normal = +x, tangential = +z
    np.testing.assert_array_equal(df["force_retaining_normal_N"], df["force_retaining_x_N"])
    np.testing.assert_array_equal(df["force_retaining_tangential_N"], df["force_retaining_z_N"])
    np.testing.assert_array_equal(df["wall_pressure_bin3_Pa"], 3 + 100 * i)
    np.testing.assert_array_equal(df["kinetic_energy_J"], 2 * i)
    units = df.attrs["units"]
    assert units["force_retaining_x_N"] == "N" and units["wall_pressure_bin0_Pa"] == "Pa" and units["time_s"] == "s"
    assert set(units) == set(df.columns) | {"time_s"}
    assert df.attrs["source"]["force_retaining_y_N"] == "force_retaining_N[1]"
    assert df.attrs["old_names"]["retaining_Fy_N"] == "force_retaining_y_N"      # for migrating code only
    assert "retaining_Fy_N" not in df
    assert df.attrs["source"]["force_retaining_normal_N"] == "force_retaining_normal_N"
    assert df.attrs["wall_pressure_edges_m"] == pytest.approx(list(EDGES))
    # meta: the root attributes as plain Python values
    m = r.meta
    assert m["solver"] == "dem" and m["solver_version"] == "test-1" and m["completed"] is True
    assert m["steps"] == 4000 and type(m["steps"]) is int and m["dt_s"] == 1e-5 and type(m["dt_s"]) is float
    assert r.channel_width_m == 0.15 and "integrity_sha256" not in m
    # snapshots: one long frame, a row per point per snapshot time (issue 30 item 8: not dicts of arrays)
    sn = r.snapshots
    assert isinstance(sn, pd.DataFrame) and list(sn.index.names) == ["time_s", "point"] and len(sn) == 3 * 4
    assert r.snapshot_times_s == [0.0, 0.02, 0.04]
    assert sorted(sn.columns) == sorted(["position_x_m", "position_y_m", "position_z_m", "velocity_x_m_s",
                                         "velocity_y_m_s", "velocity_z_m_s", "mass_kg", "volume_m3"])
    assert (sn.dtypes == "float64").all() and sn.attrs["units"]["velocity_x_m_s"] == "m/s"
    assert sn.attrs["units"]["position_z_m"] == "m" and sn.attrs["source"]["position_z_m"] == "position_m[2]"
    np.testing.assert_array_equal(sn.xs(0.02, level="time_s")["position_y_m"], 0.02)
    np.testing.assert_array_equal(sn["mass_kg"], 0.5)
    # the nearest one (the earlier on a tie), indexed by point
    t = lambda x: r.snapshot(x).attrs["time_s"]      # noqa: E731
    assert t(0.026) == 0.02 and t(1.0) == 0.04 and t(0.01) == 0.0
    # a huge finite t is past the last snapshot, a huge negative one before the first (before: 1e300
    # rounded every |time − t| to one value and the tie gave t = 0)
    assert [t(x) for x in (1e15, 1e16, 1e300)] == [0.04] * 3
    assert t(-1e300) == 0.0
    one = r.snapshot(0.03)
    assert one.index.name == "point" and len(one) == 4
    np.testing.assert_array_equal(one["position_x_m"], 0.02)


def test_incomplete_files_need_allow_incomplete(tmp_path):
    case = load_case("chute_40:small")
    with pytest.raises(RuntimeError):
        with R.ResultWriter(tmp_path / "x.h5", case=case, solver="dem", solver_version="t", numerics={}, dt=1e-5,
                            dt_reason="t", channel_width_m=0.15):
            raise RuntimeError("stopped")
    bad = tmp_path / "x.incomplete.h5"
    with pytest.raises(R.IncompleteResultError):
        granbench.load(bad)
    r = granbench.load(bad, allow_incomplete=True)
    assert not r.completed and r.timeseries.empty and r.timeseries.index.name == "time_s"
    with pytest.raises(LookupError):
        r.snapshot(0.0)


# ------------------------------------------------------------------ metrics
def test_metrics_of_a_chute_case_are_numeric(chute):
    r = granbench.load(chute)
    m = r.metrics()
    assert list(m.columns) == ["metric", "value", "unit", "note"] and m["value"].dtype == np.float64
    v = m.set_index("metric")
    ref = run_metrics(chute)
    assert v.loc["peak_kN_m", "value"] == pytest.approx(ref["peak_kN_m"]) and v.loc["peak_kN_m", "unit"] == "kN/m"
    assert v.loc["static_kN_m", "value"] == pytest.approx(0.25, rel=0.05)
    assert v.loc["completed", "value"] == 1.0 and v.loc["steps", "value"] == float(ref["steps"])
    assert {"case", "solver", "path", "filter"} <= set(r.info) and not {"case", "filter"} & set(m["metric"])
    assert r.info["case"] == "chute_40:small" and r.info["solver"] == "dem"
    assert len(m) + len(r.info) == len(ref)


def test_bodies_columns_and_metrics(drum, tmp_path):
    r = granbench.load(drum)
    df = r.timeseries
    raw = r.result.timeseries
    assert {"body_drum_force_x_N", "body_drum_force_y_N", "body_drum_force_z_N", "body_drum_torque_x_Nm",
            "body_drum_torque_y_Nm", "body_drum_torque_z_Nm", "body_drum_power_W"} <= set(df.columns)
    assert not {"body_drum_torque_Nm", "body_drum_force_N", "drum_Tx_Nm"} & set(df.columns)
    np.testing.assert_array_equal(df["body_drum_torque_y_Nm"], raw["body_drum_torque_Nm"][:, 1])
    assert df.attrs["units"]["body_drum_torque_x_Nm"] == "N·m" and (df.dtypes == "float64").all()
    assert df.attrs["old_names"]["drum_Tx_Nm"] == "body_drum_torque_x_Nm"
    m = r.metrics()
    assert m["value"].dtype == np.float64
    v = m.set_index("metric")["value"]
    assert math.isfinite(v["drive_torque_Nm"]) and math.isfinite(v["repose_deg"])
    assert r.info["case"] == "drum:small" and "filter" in r.info
    # sphere pairs: tracked grains per index and component
    pair = granbench.load(SB.write_sphere_pair(tmp_path / "dem-pair.h5", "sphere_pair:double")[0])
    cols = pair.timeseries.columns
    assert {"tracked_position_0_x_m", "tracked_position_1_z_m", "tracked_velocity_0_z_m_s",
            "tracked_velocity_1_x_m_s"} <= set(cols)
    np.testing.assert_array_equal(pair.timeseries["tracked_position_1_z_m"],
                                  pair.result.timeseries["tracked_position_m"][:, 1, 2])
    assert pair.metrics()["value"].dtype == np.float64


# ------------------------------------------------------------------ load_case, run, version
def test_load_case_and_version():
    c = granbench.load_case("bounce", ["run.end_time_s=0.05"])
    assert isinstance(c, Case) and c.run.end_time_s == 0.05
    assert isinstance(granbench.__version__, str) and granbench.__version__[0].isdigit()


def test_a_solver_the_case_leaves_out_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not run with MPM"):
        granbench.run("mixer", "mpm", results=tmp_path)
    assert not any(tmp_path.iterdir())


def test_run_the_real_dem_and_load_it(tmp_path, monkeypatch, capsys):
    res = tmp_path / "results"
    monkeypatch.chdir(tmp_path)       # a relative results folder is the working folder's, not the worker's
    capsys.readouterr()
    p = granbench.run("bounce", "dem", overrides=["run.end_time_s=0.05"], results="results")
    assert capsys.readouterr() == ("", "")   # quiet (the default) means quiet (issue 30: a summary line came out)
    assert p.is_file() and res in p.parents and p.name.startswith("dem-") and p.suffix == ".h5"
    assert granbench.run("bounce", "dem", overrides=["run.end_time_s=0.05"], results=res) == p   # cached
    r = granbench.load(p)
    assert r.completed and r.solver == "dem" and r.meta["target_key"] in p.name
    assert r.timeseries.index[-1] == pytest.approx(0.05, abs=1e-4) and (r.timeseries.dtypes == "float64").all()
    assert r.timeseries["kinetic_energy_J"].iloc[-1] > 0 and "force_retaining_x_N" in r.timeseries
    assert r.metrics()["value"].dtype == np.float64
    v = r.metrics().set_index("metric")   # bounce has no retaining wall: no wall-force measure (it said 0.0 and "found")
    for k in ("peak_kN_m", "static_kN_m", "plateau_found", "plateau_end_s", "arrival_s"):
        assert np.isnan(v.loc[k, "value"]) and "no retaining wall" in v.loc[k, "note"], k
    assert v.loc["steps", "note"] == "" and v.loc["steps", "value"] > 0
    assert isinstance(p, granbench.ResultPath) and p.load().path == r.path


# ------------------------------------------------------------------ one installed name (issue 25)
def _python(code_or_script, cwd, *args, env=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))   # '' (the working folder) still comes first
    return subprocess.run([sys.executable, *args, code_or_script], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.fixture
def users_folder(tmp_path):
    """A user's folder holding modules named like our subpackages: they are the user's own."""
    d = tmp_path / "user"
    d.mkdir()
    for name in ("compare", "cases", "dem", "mpm", "benchmarks"):
        (d / f"{name}.py").write_text(f"MINE = 'the user own {name}.py'\n")
    return d


def test_a_users_modules_and_ours_never_meet(users_folder, chute, drum):
    """The user's compare.py (imported first or later) stays theirs; granbench uses its own."""
    (users_folder / "analysis.py").write_text(textwrap.dedent(f"""
        import matplotlib
        matplotlib.use("svg")
        import compare, cases
        import granbench
        import granbench.compare, granbench.cases
        for path in ({str(chute)!r}, {str(drum)!r}):
            m = granbench.load(path).metrics()
            assert m["value"].dtype == "float64", m.dtypes
        import dem, mpm, benchmarks
        print(compare.MINE, "|", cases.MINE, "|", dem.MINE)
        print(granbench.compare.__file__, granbench.cases.__file__, matplotlib.get_backend())
    """))
    p = _python("analysis.py", users_folder)
    assert p.returncode == 0, p.stderr
    mine, ours = p.stdout.strip().splitlines()
    assert mine == "the user own compare.py | the user own cases.py | the user own dem.py"
    assert ours.split() == [str(ROOT / "compare" / "__init__.py"), str(ROOT / "cases" / "__init__.py"), "svg"]
    assert "Warning" not in p.stderr, p.stderr


def test_the_wheel_installs_one_top_level_package(tmp_path, users_folder, chute):
    """``pip install .`` puts only ``granbench`` into site-packages; installed (not the checkout),
    the subpackages, the case library and the measurements are found inside it."""
    wheels, target = tmp_path / "wheels", tmp_path / "site"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                            "-w", str(wheels), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr
    [whl] = list(wheels.glob("granbench-*.whl"))
    import zipfile
    tops = {n.split("/")[0] for n in zipfile.ZipFile(whl).namelist()}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"granbench"}, tops
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                           str(whl)], capture_output=True, text=True, timeout=300)
    assert inst.returncode == 0, inst.stderr
    installed = {p.name for p in target.iterdir() if not p.name.endswith(".dist-info")}
    assert installed == {"granbench", "bin"} and (target / "bin" / "granbench").is_file(), installed  # + the command
    # -S: no site hooks, so the checkout's editable install is not seen; numpy & co from site-packages
    import numpy
    site = str(Path(numpy.__file__).resolve().parents[1])
    code = textwrap.dedent(f"""
        import compare, granbench, granbench.compare.metrics, granbench.cli
        c = granbench.load_case("chute_40:small")
        r = granbench.load({str(chute)!r})
        print(compare.MINE, "|", c.name, "|", len(r.metrics()) > 0)
        print(granbench.__file__)
        print(granbench.compare.metrics.__file__)
    """)
    p = subprocess.run([sys.executable, "-S", "-c", code], cwd=users_folder, capture_output=True, text=True,
                       timeout=300, env=dict(os.environ, PYTHONPATH=os.pathsep.join([str(target), site])))
    assert p.returncode == 0, p.stderr
    line, init, metrics = p.stdout.strip().splitlines()
    assert line == "the user own compare.py | chute_40 | True"
    assert init == str(target / "granbench" / "__init__.py")
    assert metrics == str(target / "granbench" / "compare" / "metrics.py")
