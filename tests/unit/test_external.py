"""Importing another code's or an experiment's results (cases/external.py, ``granbench import``,
``granbench export --csv``; issue 13 item 2): the documented CSV format, its errors, the round trip
of our own result through it, unit conversion, finding imports, and their acceptance by compare's
metrics, the sweep table and the baseline check.

Tolerances: the exporter writes every float64 as Python's repr (the shortest decimal that reads back
as the same double) and the NPZ snapshots as the stored float64 arrays, so the imported result holds
bit-identical time series and snapshots and every measure of compare.metrics comes out *equal*
(``==``, NaN = NaN), not merely close. A file in kN/m instead of N goes through F·10³·W on import
and F/W/10³ in compare: one or two roundings, so those measures agree to 1e-12 relative (the
arrival time, interpolated between samples, likewise).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from granbench.cases import external as E
from granbench.cases import load_case
from granbench.cases.results import ResultWriter, read_result
from granbench.compare import baseline as B
from granbench.compare.metrics import metrics_table, run_metrics
from granbench.compare.synthetic import write_synthetic

FORCE_MEASURES = ("peak_kN_m", "t_peak_s", "peak_raw_kN_m", "t_peak_raw_s", "arrival_s", "static_kN_m",
                  "static_std_kN_m", "plateau_start_s", "plateau_end_s", "plateau_found", "impulse_kNs_m",
                  "impulse_impact_kNs_m", "dynamic_static_ratio")
SNAPSHOT_MEASURES = ("runout_m", "deposit_tail_m", "centroid_travel_m", "deposit_centroid_z_m", "impact_depth_m",
                     "impact_speed_m_s", "froude", "front_speed_m_s", "deadzone_length_m", "deadzone_height_m",
                     "deadzone_area_m2", "balance_x", "balance_z", "base_friction_mobilised", "points")
IDENTITY = ("solver", "path", "case_hash", "solver_version")   # what names the run, not what it measured


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """A synthetic chute_40:small DEM result, its export (CSV + NPZ) and the import of both."""
    d = tmp_path_factory.mktemp("ext")
    src, _ = write_synthetic(d / "dem-0000000000000000.h5", "dem", "chute_40:small")
    csv_path, npz, left_out = E.export_csv(src, d / "syn.csv", d / "syn.npz", who="test")
    rep = E.import_external(csv_path, "syn", d / "results", snapshots=npz)
    return {"dir": d, "src": src, "csv": csv_path, "npz": npz, "left_out": left_out, "rep": rep,
            "m_src": run_metrics(src), "m_imp": run_metrics(rep.path)}


HEAD = "# case: chute_40:small\n# code: TestCode\n# version: 1.2\n# who: tester\n"


def write(tmp_path, text, name="f.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def pulse_csv(t, f_kN_m, unit="kN/m", width=None, head=HEAD, extra=""):
    """A force file with the retaining wall's normal force only (f in kN/m, written in ``unit``)."""
    w = width if width is not None else load_case("chute_40:small").geometry.chute_width_m
    scale = {"kN/m": 1.0, "N/m": 1e3, "N": 1e3 * w, "kN": w}[unit]
    rows = "\n".join(f"{float(ti)!r},{float(fi * scale)!r}" for ti, fi in zip(t, f_kN_m))
    return head + extra + f"time [s],retaining normal [{unit}]\n" + rows + "\n"


# ------------------------------------------------------------------ round trip
def test_round_trip_gives_identical_measures(synthetic):
    a, b = synthetic["m_src"], synthetic["m_imp"]
    assert synthetic["left_out"] == []
    assert b["solver"] == "external:syn" and a["solver"] == "dem"
    for k in FORCE_MEASURES + SNAPSHOT_MEASURES:
        assert same(a[k], b[k]), (k, a[k], b[k])
    assert math.isfinite(b["peak_kN_m"]) and math.isfinite(b["runout_m"]) and b["points"] > 0
    differ = [k for k in a if k not in IDENTITY and k not in ("wall_seconds", "steps_per_s")
              and not same(a[k], b.get(k))]
    assert differ == [], differ   # every other metric too (formulas, mass lost, dt, steps, width, filter)


def test_round_trip_result_is_bit_identical(synthetic):
    r0, r1 = read_result(synthetic["src"]), read_result(synthetic["rep"].path)
    for k in ("time_s", "force_retaining_N", "force_base_N", "force_retaining_normal_N", "kinetic_energy_J",
              "front_x_m", "mass_lost_kg"):
        assert np.array_equal(r0.timeseries[k], r1.timeseries[k]), k
    assert len(r0.snapshots) == len(r1.snapshots)
    for s0, s1 in zip(r0.snapshots, r1.snapshots):
        assert s0.time_s == s1.time_s
        for f in s0.fields:
            assert np.array_equal(s0[f], s1[f]), f
    assert r1.solver == "external:syn" and r1.attrs["solver_version"] == r0.attrs["solver_version"]
    assert r1.channel_width_m == r0.channel_width_m and r1.attrs["dt_s"] == r0.attrs["dt_s"]
    ext = r1.extra["external"]
    assert ext["code"] == "granbench dem" and ext["who"] == "test" and ext["file"] == "syn.csv"
    assert len(ext["file_sha256"]) == 64 and len(ext["snapshots_sha256"]) == 64
    assert ext["channel_width_from"] == "the file's channel_width_m" and ext["not_given"] == []


def test_forces_only_leaves_snapshot_measures_nan(synthetic, tmp_path):
    rep = E.import_external(synthetic["csv"], "forces", tmp_path / "results")
    m = run_metrics(rep.path)
    for k in FORCE_MEASURES:
        assert same(m[k], synthetic["m_src"][k]), k
    for k in ("runout_m", "centroid_travel_m", "deadzone_length_m", "impact_depth_m", "balance_x"):
        assert math.isnan(m[k]), (k, m[k])
    assert m["points"] == 0 and "combined_kN_m" not in m     # no design estimate without a flow depth
    assert any(x.startswith("snapshots") for x in read_result(rep.path).extra["external"]["not_given"])


def test_snapshot_csv_equals_npz(synthetic, tmp_path):
    r = read_result(synthetic["src"])
    lines = ["# points of the synthetic run", "snapshot_time [s],id,x [m],y [m],z [m],vx [m/s],vy [m/s],vz [m/s],"
             "mass [kg],volume [m3]"]
    for s in r.snapshots:
        for i in range(len(s["mass_kg"])):
            p, v = s["position_m"][i], s["velocity_m_s"][i]
            lines.append(",".join([repr(s.time_s), str(int(s["id"][i])), *map(repr, map(float, p)),
                                   *map(repr, map(float, v)), repr(float(s["mass_kg"][i])),
                                   repr(float(s["volume_m3"][i]))]))
    snap = write(tmp_path, "\n".join(lines) + "\n", "snap.csv")
    rep = E.import_external(synthetic["csv"], "snapcsv", tmp_path / "results", snapshots=snap)
    m = run_metrics(rep.path)
    for k in FORCE_MEASURES + SNAPSHOT_MEASURES:
        assert same(m[k], synthetic["m_imp"][k]), k


# ------------------------------------------------------------------ units and forms
def test_per_width_and_absolute_units_agree(tmp_path):
    t = np.arange(0.0, 1.0 + 1e-9, 0.005)
    from granbench.compare.synthetic import pulse
    f = pulse(t, 0.3, 0.6, 0.25)
    metrics = {}
    for unit in ("kN/m", "N/m", "N", "kN"):
        p = write(tmp_path, pulse_csv(t, f, unit), f"f_{unit.replace('/', '_')}.csv")
        rep = E.import_external(p, f"u-{unit.replace('/', '')}".lower(), tmp_path / "results")
        metrics[unit] = run_metrics(rep.path)
    for unit in ("N/m", "N", "kN"):
        for k in ("peak_kN_m", "t_peak_s", "arrival_s", "static_kN_m", "impulse_kNs_m"):
            assert metrics[unit][k] == pytest.approx(metrics["kN/m"][k], rel=1e-12, abs=1e-15), (unit, k)
    assert metrics["N"]["peak_kN_m"] == pytest.approx(float(f.max()), rel=0.05)   # kN/m, not off by 10³ or W
    for k in ("mass_lost_kg", "balance_x", "runout_m"):     # not given: NaN, never 0
        assert math.isnan(metrics["N"][k]), k
    ext = read_result(rep.path).extra["external"]
    assert "the case's geometry.chute_width_m" in ext["channel_width_from"]
    assert "force_base_N" in ext["not_given"] and "force_retaining_N[y,z]" in ext["not_given"]


def test_normal_tangential_form_equals_vector_form(tmp_path):
    t = np.arange(0.0, 0.5 + 1e-9, 0.01).tolist()
    fn, ft = [100 * math.sin(x) ** 2 for x in t], [10 * x for x in t]
    vec = HEAD + "time [s],retaining Fx [N],retaining Fz [N],base Fx [N],base Fz [N]\n" + "\n".join(
        f"{a!r},{b!r},{c!r},{d!r},{-e!r}" for a, b, c, d, e in zip(t, fn, ft, ft, fn)) + "\n"
    nt = HEAD + "time [s],retaining normal [N],retaining tangential [N],base normal [N],base tangential [N]\n" + \
        "\n".join(f"{a!r},{b!r},{c!r},{d!r},{e!r}" for a, b, c, d, e in zip(t, fn, ft, fn, ft)) + "\n"
    r1 = read_result(E.import_external(write(tmp_path, vec, "v.csv"), "vec", tmp_path / "r").path)
    r2 = read_result(E.import_external(write(tmp_path, nt, "n.csv"), "nt", tmp_path / "r").path)
    for k in ("force_retaining_N", "force_retaining_normal_N", "force_retaining_tangential_N", "force_base_N",
              "force_base_normal_N", "force_base_tangential_N"):
        assert np.array_equal(r1.timeseries[k], r2.timeseries[k], equal_nan=True), k
    ts = r2.timeseries
    assert np.array_equal(ts["force_retaining_normal_N"], fn) and np.array_equal(ts["force_base_normal_N"], fn)
    assert np.isnan(ts["force_retaining_N"][:, 1]).all(), "the lateral component is not given: NaN, never 0"
    assert np.isnan(ts["force_lateral_left_normal_N"]).all() and np.isnan(ts["kinetic_energy_J"]).all()


# ------------------------------------------------------------------ bad input
T2 = "0.0,1.0\n0.01,2.0\n0.02,3.0\n"   # the fewest rows an import takes (cases.external_checks.MIN_ROWS)


@pytest.mark.parametrize("text,parts", [
    ("# code: X\n# version: 1\n# who: me\ntime [s],retaining normal [N]\n" + T2, ["key 'case'", "missing required"]),
    (HEAD.replace("# who: tester\n", "") + "time [s],retaining normal [N]\n" + T2, ["key 'who'"]),
    (HEAD + "time [s],retaining normal [lbf]\n" + T2, ["line 5, column 2", "'retaining normal [lbf]'", "'lbf'",
                                                       "[kN/m]"]),
    (HEAD + "time [h],retaining normal [N]\n" + T2, ["column 1", "'h'", "unknown unit"]),
    (HEAD + "time [s],retaining normal [N]\n0.0,1.0\n0.01,2.0\n0.01,3.0\n", ["line 8, column 1", "'0.01'",
                                                                            "increase strictly"]),
    (HEAD + "time [s],retaining normal [N]\n0.0,1.0\n0.01,nan\n", ["line 7, column 2", "'nan'", "NaN"]),
    (HEAD + "time [s],retaining normal [N]\n0.0,1.0\n0.01,abc\n", ["line 7, column 2", "'abc'", "not a number"]),
    (HEAD + "time [s],retaining normal [N]\n0.0,1.0\n0.01,\n", ["line 7, column 2", "empty cell"]),
    (HEAD + "time [s],retaining normal [N]\n0.0,1.0\n0.01\n", ["line 7", "1 cells, the header has 2"]),
    (HEAD + "time [s],retaning normal [N]\n" + T2, ["'retaning'", "unknown wall", "did you mean 'retaining'"]),
    (HEAD + "time [s],retaining Fw [N]\n" + T2, ["'Fw'", "unknown force component"]),
    (HEAD + "time [s],retaining normal\n" + T2, ["column 2", "NAME [UNIT]"]),
    (HEAD + "time [s],base normal [N]\n" + T2, ["retaining wall's normal force", "key 'retaining normal'"]),
    (HEAD + "retaining normal [N]\n" + T2, ["'time [s]'", "missing required column"]),
    (HEAD + "time [s],retaining normal [N],retaining Fz [N]\n0,1,2\n1,2,3\n", ["both as vector", "one form"]),
    (HEAD + "time [s],retaining normal [N],retaining normal [kN]\n0,1,2\n1,2,3\n", ["same quantity as column 2"]),
    (HEAD + "# colour: red\ntime [s],retaining normal [N]\n" + T2, ["line 5", "key 'colour'", "unknown provenance"]),
    (HEAD + "# code: Y\ntime [s],retaining normal [N]\n" + T2, ["line 5", "key 'code'", "given twice"]),
    (HEAD.replace("chute_40:small", "chute_99") + "time [s],retaining normal [N]\n" + T2,
     ["line 1", "key 'case' = 'chute_99'", "does not load"]),
    (HEAD + "# channel_width_m: -1\ntime [s],retaining normal [kN/m]\n" + T2, ["key 'channel_width_m' = '-1'",
                                                                               "> 0"]),
    (HEAD + '# overrides: geometry.inclination_deg=35\ntime [s],retaining normal [N]\n' + T2,
     ["key 'overrides'", "JSON list"]),
    (HEAD + "time [s],retaining normal [N]\n0.0,1.0\n", ["1 data row(s)"]),
    (HEAD + "time [s],retaining normal [N]\n0.0,1.0\n# late\n0.1,2\n", ["line 7", "after the header"]),
])
def test_bad_input_names_file_line_key_and_value(tmp_path, text, parts):
    p = write(tmp_path, text, "bad_input.csv")
    with pytest.raises(E.ExternalFormatError) as e:
        E.import_external(p, "bad", tmp_path / "results")
    msg = str(e.value)
    assert msg.startswith(str(p)), msg
    for part in parts:
        assert part in msg, (part, msg)
    assert not (tmp_path / "results" / "external").exists() or not any((tmp_path / "results").rglob("*.h5"))


@pytest.mark.parametrize("name,part", [("Yade", "a-z, 0-9"), ("my code", "a-z, 0-9"), ("", "a-z, 0-9"),
                                       ("-x", "starting with"), ("dem", "reserved"), ("a" * 65, "1-64")])
def test_bad_name(tmp_path, name, part):
    p = write(tmp_path, HEAD + "time [s],retaining normal [N]\n" + T2)
    with pytest.raises(E.ExternalError, match="key 'name'") as e:
        E.import_external(p, name, tmp_path / "results")
    assert part in str(e.value)


@pytest.mark.parametrize("arrays,parts", [
    ({"time_s": np.array([0.0, 0.0])}, ["key 'time_s'", "increasing strictly"]),
    ({"time_s": np.array([0.0]), "position_m_0": np.zeros((2, 3)), "velocity_m_s_0": np.zeros((2, 3))},
     ["key 'mass_kg_0'", "missing array of snapshot 0"]),
    ({"time_s": np.array([0.0]), "position_m_0": np.zeros((2, 2)), "velocity_m_s_0": np.zeros((2, 3)),
      "mass_kg_0": np.ones(2)}, ["key 'position_m_0'", "shape (2, 2)"]),
    ({"time_s": np.array([0.0]), "position_m_0": np.full((2, 3), np.nan), "velocity_m_s_0": np.zeros((2, 3)),
      "mass_kg_0": np.ones(2)}, ["key 'position_m_0'", "not finite"]),
    ({"time_s": np.array([0.0]), "pos_0": np.zeros((2, 3))}, ["key 'pos_0'", "unknown array"]),
])
def test_bad_snapshot_npz(tmp_path, arrays, parts):
    p = write(tmp_path, HEAD + "time [s],retaining normal [N]\n" + T2)
    z = tmp_path / "s.npz"
    np.savez(z, **arrays)
    with pytest.raises(E.ExternalFormatError) as e:
        E.import_external(p, "snap", tmp_path / "results", snapshots=z)
    for part in [str(z), *parts]:
        assert part in str(e.value), (part, str(e.value))


def test_bad_snapshot_csv(tmp_path):
    p = write(tmp_path, HEAD + "time [s],retaining normal [N]\n" + T2)
    s = write(tmp_path, "snapshot_time [s],x [m],y [m],z [m],vx [m/s],vy [m/s],vz [m/s]\n0,0,0,0,0,0,0\n", "s.csv")
    with pytest.raises(E.ExternalFormatError, match=r"s\.csv.*'mass \[kg\]'"):
        E.import_external(p, "snap", tmp_path / "results", snapshots=s)
    s = write(tmp_path, "snapshot_time [s],x [mm],y [m],z [m],vx [m/s],vy [m/s],vz [m/s],mass [kg]\n", "s.csv")
    with pytest.raises(E.ExternalFormatError, match=r"column 2: key 'x \[mm\]' = 'mm': unknown unit"):
        E.import_external(p, "snap", tmp_path / "results", snapshots=s)
    s = write(tmp_path, "snapshot_time [s],x [m],y [m],z [m],vx [m/s],vy [m/s],vz [m/s],mass [kg]\n"
                        "0.1,0,0,0,0,0,0,1\n0.0,0,0,0,0,0,0,1\n", "s.csv")
    with pytest.raises(E.ExternalFormatError, match=r"line 3, column 1.*snapshot times must increase"):
        E.import_external(p, "snap", tmp_path / "results", snapshots=s)


def test_existing_import_refused_unless_force(tmp_path):
    p = write(tmp_path, HEAD + "time [s],retaining normal [N]\n" + T2)
    first = E.import_external(p, "twice", tmp_path / "results").path
    with pytest.raises(E.ExternalError, match="exists; pass --force"):
        E.import_external(p, "twice", tmp_path / "results")
    assert E.import_external(p, "twice", tmp_path / "results", force=True).path == first
    # the same name for another override set (a sweep point) is another file, not a clash
    other = E.import_external(p, "twice", tmp_path / "results", overrides=["geometry.inclination_deg=35"]).path
    assert other != first and other.parent == first.parent


def test_writer_accepts_only_valid_external_solvers(tmp_path):
    case = load_case("chute_40:small")
    for bad in ("external:", "external:Bad Name", "yade", "external:a/b"):
        with pytest.raises(ValueError, match="external:<name>"):
            ResultWriter(tmp_path / "x.h5", case=case, solver=bad, solver_version="1", numerics={}, dt=1.0,
                         dt_reason="", channel_width_m=0.1)


# ------------------------------------------------------------------ finding imports
def test_imported_results_current_and_stale(tmp_path, case_text):
    case_file = tmp_path / "mychute.toml"
    case_file.write_text(case_text)
    spec = f"{case_file}:small"
    p = write(tmp_path, HEAD.replace("chute_40:small", spec) + "time [s],retaining normal [N]\n" + T2)
    res = tmp_path / "results"
    a = E.import_external(p, "code-a", res).path
    b = E.import_external(p, "code-b", res, overrides=["geometry.inclination_deg=35"]).path
    found = E.imported_results(res, load_case(spec))
    assert dict(found) == {"external:code-a": a} and found.stale == {}
    assert dict(E.imported_results(res, load_case(spec, ["geometry.inclination_deg=35"]))) == {"external:code-b": b}
    # a citation edit does not stale an import; a physics edit does, naming the key
    case_file.write_text(case_text.replace('citation = "', 'citation = "EDITED ', 1))
    assert load_case(spec).reference.citation.startswith("EDITED")
    assert dict(E.imported_results(res, load_case(spec))) == {"external:code-a": a}
    old = load_case(spec).material.friction_base
    case_file.write_text(case_text.replace(f"friction_base = {old}", f"friction_base = {old + 0.1}", 1))
    assert load_case(spec).material.friction_base != old
    found = E.imported_results(res, load_case(spec))
    assert dict(found) == {}
    path, why = found.stale["external:code-a"]
    assert path == a and "material.friction_base" in why and "re-import" in why
    assert "external:code-b" not in found.stale, "another override set is another point, not a stale one"


# ------------------------------------------------------------------ compare, baseline, sweep, CLI
def test_metrics_table_takes_an_import_beside_ours(synthetic):
    tidy = metrics_table([synthetic["src"], synthetic["rep"].path], skip_unreadable=False)
    peaks = tidy[tidy.metric == "peak_kN_m"].set_index("solver").value
    assert set(peaks.index) == {"dem", "external:syn"} and peaks["dem"] == peaks["external:syn"]


def test_interval_check_verdicts():
    base = {"metrics": {"peak_kN_m": {"value": 0.3, "tolerance": 0.03, "unit": "kN/m"},
                        "runout_m": {"value": 0.6, "tolerance": 0.01, "unit": "m"},
                        "static_kN_m": {"value": 0.2, "tolerance": 0.01, "unit": "kN/m"}}}
    rows = {r["metric"]: r for r in B.interval_check({"peak_kN_m": 0.32, "runout_m": math.nan, "static_kN_m": 0.5},
                                                       base)}
    assert rows["peak_kN_m"]["verdict"] == "inside" and rows["peak_kN_m"]["lo"] == pytest.approx(0.27)
    assert rows["runout_m"]["verdict"] == "not given" and rows["static_kN_m"]["verdict"] == "outside"


def test_baseline_check_external_cli(synthetic, tmp_path, capsys):
    from granbench.cli.main import main
    res = tmp_path / "results"
    assert main(["import", str(synthetic["csv"]), "--name", "syn", "--results", str(res)]) == 0
    out = capsys.readouterr().out
    assert "imported" in out and "external:syn" in out and "not given (NaN): snapshots" in out
    code = main(["baseline", "check", "chute_40:small", "--external", "syn", "--solver", "dem", "--results", str(res)])
    out = capsys.readouterr().out
    base = B.load_baseline("chute_40:small", "dem")
    rows = B.interval_check(run_metrics(E.imported_results(res, load_case("chute_40:small"))["external:syn"]), base)
    assert code == int(any(r["verdict"] == "outside" for r in rows))
    assert "against the dem baseline of chute_40:small" in out
    for r in rows:
        assert any(line.split()[0] == r["metric"] and line.rstrip().endswith(r["verdict"]) for line in
                   out.splitlines() if line.strip()), (r, out)
    assert "runout_m" in out and "not given" in out      # forces only: the deposit measures are not given
    assert main(["baseline", "check", "chute_40:small", "--external", "nope", "--solver", "dem",
                 "--results", str(res)]) == 2
    assert "no import external:nope" in capsys.readouterr().err
    assert main(["baseline", "check", "chute_40:small", "--external", "Bad!", "--results", str(res)]) == 2


def test_import_and_export_cli_exit_codes(synthetic, tmp_path, capsys):
    from granbench.cli.main import main
    res = tmp_path / "results"
    out_csv = tmp_path / "out.csv"
    assert main(["export", str(synthetic["src"]), "--csv", str(out_csv), "--snapshots", str(tmp_path / "o.npz")]) == 0
    assert out_csv.read_text() == synthetic["csv"].read_text().replace("# who: test", "# who: granbench export")
    assert main(["import", str(out_csv), "--name", "cli", "--snapshots", str(tmp_path / "o.npz"),
                 "--results", str(res)]) == 0
    assert main(["import", str(out_csv), "--name", "cli", "--results", str(res)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["import", str(out_csv), "--name", "cli", "--results", str(res), "--force"]) == 0
    bad = write(tmp_path, HEAD + "time [s],retaining normal [N]\n0,1\n0,2\n", "bad.csv")
    assert main(["import", str(bad), "--name", "cli2", "--results", str(res)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {bad}, line 7, column 1") and "increase strictly" in err
    assert main(["import", str(tmp_path / "none.csv"), "--name", "x", "--results", str(res)]) == 2
    assert main(["export", str(tmp_path / "none.h5"), "--csv", str(tmp_path / "n.csv")]) == 2
    with pytest.raises(SystemExit) as e:
        main(["import", str(out_csv)])             # --name is required
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main(["import", "--help"])
    assert e.value.code == 0
    assert "granbench import yade_chute40.csv --name yade" in capsys.readouterr().out
    # --case replaces the file's case key; --set goes on top
    assert main(["import", str(out_csv), "--name", "cli3", "--case",
                 "chute_40:small", "--set", "geometry.inclination_deg=35", "--results", str(res)]) == 0
    hits = E.imported_results(res, load_case("chute_40:small", ["geometry.inclination_deg=35"]))
    assert "external:cli3" in hits
    ext = read_result(hits["external:cli3"]).extra["external"]
    assert ext["case_from"] == "--case" and ext["overrides"] == ["geometry.inclination_deg=35"]
    assert ext["warnings"], "the file's case_hash no longer matches the case with the override: warned"


def test_sweep_external_rows(synthetic, tmp_path, capsys):
    from granbench.cli import sweep as CS
    from granbench.cases.runner import sweep
    res = tmp_path / "results"
    E.import_external(synthetic["csv"], "syn", res, overrides=["geometry.inclination_deg=35"])
    points = sweep.expand(sweep.parse_grid(["geometry.inclination_deg=35,40"]))
    rows = CS.external_rows("chute_40:small", points, ["syn"], res, CS.sweep_metrics)
    (r35,), (r40,) = rows
    assert r35["state"] == "imported" and r35["solver"] == "external:syn"
    assert r35["peak_force_kN_m"] == synthetic["m_imp"]["peak_kN_m"]
    assert r40["state"] == "no import" and math.isnan(r40["peak_force_kN_m"])
    assert "--set geometry.inclination_deg=40" in r40["result"]
    assert CS.main(["chute_40:small", "--grid", "geometry.inclination_deg=35,40", "--solver", "dem", "--dry-run",
                    "--external", "syn", "--results", str(res)]) == 0
    out = capsys.readouterr().out
    assert "imported   external:syn" in out and "no import  external:syn" in out
    assert "2 would run" in out


def test_export_refuses_what_it_cannot_write(synthetic, tmp_path):
    with pytest.raises(E.ExternalError, match=r"\.npz"):
        E.export_csv(synthetic["src"], tmp_path / "a.csv", tmp_path / "a.npy")
    head = synthetic["csv"].read_text().splitlines()[:16]
    keys = dict(line[2:].split(": ", 1) for line in head if line.startswith("# ") and ": " in line)
    assert {"case", "code", "version", "who", "case_hash", "channel_width_m", "dt_s"} <= set(keys)
    assert json.loads(keys["overrides"]) == []
