"""Reports of the bodies cases from synthetic result files (compare/synthetic_bodies.py): drum
(DEM + MPM), mixer (DEM; MPM not run) and sphere pairs (DEM): files written, the measured angle,
torque, mixing and restitution as planted, PNGs that open; the index and `granbench report`."""

import re

import h5py
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from granbench.cli import report as cli_report
from granbench.cases.runner import Target
from granbench.compare import report, report_bodies as RB
from granbench.compare import synthetic_bodies as S


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    d = tmp_path_factory.mktemp("bodies")
    out = {}
    out["drum_dem"] = S.write_drum(d / "dem-drum.h5", "dem", seed=1)
    out["drum_mpm"] = S.write_drum(d / "mpm-drum.h5", "mpm", seed=2)
    out["mixer"] = S.write_mixer(d / "dem-mixer.h5", seed=3)
    out["pair"] = S.write_sphere_pair(d / "dem-pair.h5")
    out["double"] = S.write_sphere_pair(d / "dem-double.h5", "sphere_pair:double")
    return out


def _pngs_open(folder, names):
    assert sorted(p.name for p in folder.glob("fig_*.png")) == sorted(f"fig_{n}.png" for n in names)
    for n in names:
        with Image.open(folder / f"fig_{n}.png") as im:
            im.verify()
        with Image.open(folder / f"fig_{n}.png") as im:
            assert im.format == "PNG" and im.size[0] > 600 and im.size[1] > 300


def _page_checks(page, n_figs, needles):
    h = page.read_text()
    assert len(re.findall(r"<img [^>]*src=[\"']data:image/png;base64,", h)) == n_figs
    assert "src='fig_" not in h
    for needle in ("Case summary", "Metrics", "Provenance", "SYNTHETIC") + tuple(needles):
        assert needle in h, needle
    md = page.with_name("report.md").read_text()
    assert len(re.findall(r"!\[[^]]*\]\(fig_[a-z0-9_]+\.png\)", md)) == n_figs
    # every figure has its vector twin beside the PNG, linked from the page (issue 13, item 4)
    assert len(re.findall(r"\]\(fig_[a-z0-9_]+\.svg\)", md)) == n_figs
    for name in re.findall(r"\]\((fig_[a-z0-9_]+\.svg)\)", md):
        assert page.with_name(name).read_bytes().lstrip().startswith(b"<?xml"), name
    assert page.with_name("metrics.csv").exists()
    csv = pd.read_csv(page.with_name("metrics.csv"))
    assert list(csv.columns) == ["case", "solver", "metric", "value", "text", "unit"]
    assert csv["value"].dtype == "float64"          # numbers only; text entries in their own column
    assert csv.loc[csv.metric == "solver", "text"].isin(["dem", "mpm"]).all()
    assert csv.loc[csv.metric == "solver", "value"].isna().all()
    assert (csv.loc[csv.metric == "points", "value"] > 0).all()
    return h


def test_drum_report_dem_and_mpm(tmp_path, results):
    (pd_, td), (pm_, tm) = results["drum_dem"], results["drum_mpm"]
    cr = RB.bodies_case_report("drum:small", {"dem": pd_, "mpm": pm_})
    assert cr.kind == "drum" and cr.is_bodies
    page = RB.build_bodies_report(cr, tmp_path)
    folder = tmp_path / "drum__small"
    assert page == folder / "report.html"
    _pngs_open(folder, ("torque", "repose", "mixing"))
    h = _page_checks(page, 3, ("cut-off 20 Hz", "moment balance", "Froude number", "(MPM − DEM)/|DEM|",
                               "synthetic-dem-bodies-1", "synthetic-mpm-bodies-1", "settle = 0.25",
                               "Lacey", "N·m"))
    assert "dynamic angle of repose" in h
    for e, truth in ((cr.entries["dem"], td), (cr.entries["mpm"], tm)):
        m = e.analysis.metrics
        # the surface grains' tops lie on the planted line: the angle is exact
        assert m["repose_deg"] == pytest.approx(truth["angle_deg"], abs=1e-6)
        # the moment balance of the frozen steady bed is the planted plateau itself
        assert m["moment_balance_Nm"] == pytest.approx(truth["drive_torque_Nm"], rel=1e-9)
        # the drive torque: the plateau + 15 % white noise (≈ 330 samples: 0.8 % standard error) + a 5 %
        # 2 Hz ripple over 3.3 periods (≤ 0.5 %): 4 %
        assert m["drive_torque_Nm"] == pytest.approx(truth["drive_torque_Nm"], rel=0.04)
        assert m["drive_torque_Nm"] > 0 and m["mass_centre_offset_m"] < 0     # lifted to x < 0
        assert m["froude"] == pytest.approx(truth["froude"])
        assert m["power_over_torque_omega"] == pytest.approx(1.0, rel=0.01)
        assert m["bed_mass_kg"] == pytest.approx(truth["bed_mass_kg"])
        assert m["window_start_s"] == pytest.approx(0.8 + 0.25 * (3.0 - 0.8))
    kf = cr.key_figures()
    assert set(kf) == {"dem", "mpm"} and kf["dem"]["repose_deg"] == pytest.approx(25.0)
    cells = cr.index_cells()
    assert "N·m" in cells["dem"] and "°" in cells["mpm"]


def test_mixer_report_mixing_and_torque(tmp_path, results):
    px, tx = results["mixer"]
    cr = RB.bodies_case_report("mixer:small", {"dem": px, "mpm": None},
                               {"mpm": ("not run", "the MPM model has no moving-panel contact")})
    assert cr.kind == "mixer"
    page = RB.build_bodies_report(cr, tmp_path)
    folder = tmp_path / "mixer__small"
    _pngs_open(folder, ("torque", "mixing", "topview"))
    h = _page_checks(page, 3, ("MPM: not run: the MPM model has no moving-panel contact", "Lacey",
                               "J. Appl. Chem. 4 (1954)"))
    m = cr.entries["dem"].analysis.metrics
    # segregated halves on a grid anchored at x = 0: M = 0 exactly until the blades start
    assert m["lacey_start"] == pytest.approx(0.0, abs=1e-12)
    assert m["lacey_end"] == pytest.approx(tx["lacey_end_expected"], abs=0.05)
    lc = cr.entries["dem"].analysis.lacey
    assert (np.diff(lc[lc.time_s > 0.6]["lacey"].to_numpy()[:8]) > 0).all()     # mixing proceeds
    # 30 % noise over ≈ 285 samples (1.8 % standard error) and a 10 % blade ripple over ≈ 4 periods: 7 %
    assert m["drive_torque_Nm"] == pytest.approx(tx["drive_torque_Nm"], rel=0.07)
    assert m["reaction_over_drive"] == pytest.approx(1.0, rel=0.1)
    assert "absent from this report" not in h        # a solver left out is "not run", not a failure


@pytest.mark.parametrize("key,spec", [("pair", "sphere_pair"), ("double", "sphere_pair:double")])
def test_sphere_pair_report_restitution(tmp_path, results, key, spec):
    p, truth = results[key]
    cr = RB.bodies_case_report(spec, {"dem": p, "mpm": None}, {"mpm": ("not run", "two spheres")})
    assert cr.kind == "sphere_pair"
    page = RB.build_bodies_report(cr, tmp_path)
    folder = page.parent
    _pngs_open(folder, ("bounce",))
    h = _page_checks(page, 1, ("Bounces", "e_n²", "apex after h_k (µm)", "error (%)"))
    an = cr.entries["dem"].analysis
    assert len(an.pairs) == len(truth["e_n"])
    for (j, e, ba), e_true, apexes in zip(an.pairs, truth["e_n"], truth["apexes"]):
        assert e == pytest.approx(e_true)
        assert len(ba.bounces) == len(apexes) - 1 >= 3
        np.testing.assert_allclose(ba.apexes, apexes, rtol=1e-6)
        np.testing.assert_allclose([b.ratio for b in ba.bounces], e * e, rtol=1e-6)
        np.testing.assert_allclose([b.velocity_ratio for b in ba.bounces], e, rtol=1e-6)
        np.testing.assert_allclose([b.duration for b in ba.bounces], truth["t_c"], rtol=1e-6)
        assert an.metrics[f"pair{j}_ratio_first_error_pct"] == pytest.approx(0.0, abs=1e-4)
    assert h.count("<tr>") > sum(len(a) for a in truth["apexes"])      # the bounce table has a row per bounce


def test_index_mixes_chute_and_bodies_rows(tmp_path, results):
    from granbench.compare.synthetic import write_synthetic
    pc, _ = write_synthetic(tmp_path / "dem-chute.h5", "dem", seed=1)
    chute = report.case_report_from_paths("chute_40:small", {"dem": pc, "mpm": None},
                                          {"mpm": ("missing", "no result")})
    drum = RB.bodies_case_report("drum:small", {"dem": results["drum_dem"][0], "mpm": results["drum_mpm"][0]})
    mixer = RB.bodies_case_report("mixer:small", {"dem": results["mixer"][0], "mpm": None},
                                  {"mpm": ("not run", "no moving-panel contact")})
    idx = report.build_index([chute, drum, mixer], tmp_path)
    h = idx.read_text()
    assert "DEM key measures (bodies cases)" in h and "angle of repose" in h and "Lacey index" in h
    assert "not run" in h
    md = (tmp_path / "index.md").read_text()
    row = next(ln for ln in md.splitlines() if ln.startswith("| chute\\_40:small"))
    assert re.search(r"\| [0-9.]+ \|", row)          # the chute row keeps its peak force
    # without a bodies case the index keeps its six columns (tests/unit/test_compare_report.py)
    report.build_index([chute], tmp_path / "only")
    assert "key measures" not in (tmp_path / "only" / "index.html").read_text()


def _place(target, writer, *args, **kw):
    p, truth = writer(target.path, *args, **kw)
    with h5py.File(p, "a") as f:
        f.attrs["target_key"] = target.key
    return p, truth


def test_cli_report_on_bodies_cases(tmp_path, monkeypatch, capsys):
    rdir, out = tmp_path / "results", tmp_path / "reports"
    _place(Target("drum:small", "dem", results_dir=rdir), S.write_drum, "dem", seed=4)
    _place(Target("drum:small", "mpm", results_dir=rdir), S.write_drum, "mpm", seed=5)
    _place(Target("mixer:small", "dem", results_dir=rdir), S.write_mixer, seed=6)
    _place(Target("sphere_pair", "dem", results_dir=rdir), S.write_sphere_pair)
    # every result is there: nothing runs, and a solver the case leaves out is never requested
    monkeypatch.setattr(cli_report, "run_targets", lambda todo, **kw: pytest.fail(f"ran {todo}"))
    made = []
    real = cli_report.Target

    def spy(spec, solver, *a, **kw):
        t = real(spec, solver, *a, **kw)
        made.append((t.case.name, solver))
        return t
    monkeypatch.setattr(cli_report, "Target", spy)
    rc = cli_report.main(["drum:small", "mixer:small", "sphere_pair", "--results", str(rdir), "--out", str(out),
                          "-q"])
    o = capsys.readouterr().out
    assert rc == 0, o
    assert ("mixer", "mpm") not in made and ("sphere_pair", "mpm") not in made and ("drum", "mpm") in made
    assert "without: MPM not run" in o
    for folder, figs in (("drum__small", 3), ("mixer__small", 3), ("sphere_pair", 1)):
        page = out / folder / "report.html"
        h = page.read_text()
        assert h.count("<img ") == figs, folder
    mh = (out / "mixer__small" / "report.html").read_text()
    assert "MPM: not run: the MPM model has no moving-panel contact" in mh
    sh = (out / "sphere_pair" / "report.html").read_text()
    assert "MPM: not run: two spheres are not a continuum" in sh
    ih = (out / "index.html").read_text()
    assert "drive torque" in ih and "h1/h0" in ih and "not run" in ih
    # --no-run with a missing DEM result: the report says so, no crash
    rc = cli_report.main(["mixer:small", "--results", str(tmp_path / "empty"), "--out", str(out / "e"), "--no-run"])
    assert rc == 0
    h = (out / "e" / "mixer__small" / "report.html").read_text()
    assert "DEM: missing" in h and "MPM: not run" in h and "Case summary" in h


def test_bodies_figures_have_no_text_under_the_minimum(tmp_path, results, monkeypatch):
    """Every bodies figure (drum, mixer) keeps its text ≥ compare.report.MIN_FONT_PT (legible at
    100 % zoom at compare.report.DPI), as the chute figures do."""
    from granbench.compare import report
    small, seen = {}, []
    real = RB._png

    def spy(fig):
        seen.append(fig)
        got = report.small_texts(fig)
        if got:
            small[fig.get_suptitle() or fig.axes[0].get_title()] = got
        return real(fig)

    monkeypatch.setattr(RB, "_png", spy)
    for key, spec in (("drum_dem", "drum:small"), ("mixer", "mixer:small"), ("pair", "sphere_pair")):
        cr = RB.bodies_case_report(spec, {"dem": results[key][0]})
        RB.build_bodies_report(cr, tmp_path)
    assert len(seen) >= 6 and not small, small      # torque, repose, mixing, topview, bounce, …


def test_bodies_figures_have_a_clear_layout(tmp_path, results, monkeypatch):
    """Issue 30 item 3 for the bodies reports (drum with both solvers, mixer, the sphere pairs):
    no overlapping titles, labels or legends, no legend over a curve it names
    (compare.report.layout_problems); before, the rebound panel's legend hid the gravity bounds."""
    from granbench.compare import report
    seen = {}
    real = RB._png

    def spy(fig):
        seen[(fig.get_suptitle() or fig.axes[0].get_title())[:60]] = report.layout_problems(fig)
        return real(fig)

    monkeypatch.setattr(RB, "_png", spy)
    for spec, paths in (("drum:small", {"dem": results["drum_dem"][0], "mpm": results["drum_mpm"][0]}),
                        ("mixer:small", {"dem": results["mixer"][0]}), ("sphere_pair", {"dem": results["pair"][0]}),
                        ("sphere_pair:double", {"dem": results["double"][0]})):
        RB.build_bodies_report(RB.bodies_case_report(spec, paths), tmp_path)
    assert len(seen) >= 7 and {k: v for k, v in seen.items() if v} == {}, seen
