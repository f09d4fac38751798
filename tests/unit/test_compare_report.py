"""Report built from two synthetic result files (DEM + MPM): HTML with embedded
PNGs, Markdown with PNGs beside it, an index; and the `granbench report` CLI on
prepared results, including a failed and a missing solver."""

import dataclasses
import json
import re

import h5py
import pandas as pd
import pytest

from granbench.cli import report as cli_report
from granbench.cases.runner import Target
from granbench.compare import report
from granbench.compare.metrics import metrics_table, wide
from granbench.compare.synthetic import write_synthetic


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("res")
    pd_, td = write_synthetic(d / "dem-a.h5", "dem", seed=1)
    pm_, tm = write_synthetic(d / "mpm-a.h5", "mpm", seed=2, accel_m_s2=2.5, peak_part_kN_m=0.9, static_kN_m=0.2)
    return pd_, pm_, td, tm


def test_report_from_two_synthetic_files(tmp_path, pair):
    pd_, pm_, td, tm = pair
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": pm_})
    page = report.build_case_report(cr, tmp_path)
    idx = report.build_index([cr], tmp_path)
    folder = tmp_path / "chute_40__small"
    assert page == folder / "report.html" and idx == tmp_path / "index.html"
    pngs = sorted(p.name for p in folder.glob("fig_*.png"))
    # the report's five figures and the founding paper's Figs 2–6 (compare/paper_figures.py)
    assert pngs == ["fig_deadzone.png", "fig_fig2_initial.png", "fig_fig3_deformed.png", "fig_fig4_velocity.png",
                    "fig_fig5_bands.png", "fig_fig6_force.png", "fig_force.png", "fig_pressure.png",
                    "fig_profiles.png", "fig_snapshots.png"]
    for p in folder.glob("fig_*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    h = page.read_text()
    assert len(re.findall(r"<img [^>]*src=[\"']data:image/png;base64,", h)) == 10
    assert "The founding paper&#x27;s observations, measured" in h or "The founding paper's observations" in h
    assert "src='fig_" not in h  # self-contained: no external image
    for needle in ("Metrics", "Provenance", "DEM vs MPM discrepancy", "Case summary", "cut-off 20 Hz",
                   "SYNTHETIC", "orientation only", "synthetic-dem-1", "synthetic-mpm-1"):
        assert needle in h, needle
    md = (folder / "report.md").read_text()
    for n in pngs:
        assert f"]({n})" in md
    assert (folder / "metrics.csv").exists()
    csv = pd.read_csv(folder / "metrics.csv")
    assert list(csv.columns) == ["case", "solver", "metric", "value", "text", "unit"]
    assert csv["value"].dtype == "float64"          # numbers only; text entries in their own column
    row = csv.set_index(["solver", "metric"])
    assert row.loc[("dem", "static_kN_m"), "value"] == pytest.approx(0.25, rel=0.05)
    assert row.loc[("dem", "completed"), "value"] == 1.0 and row.loc[("mpm", "points"), "value"] > 0
    assert row.loc[("dem", "case"), "text"] == "chute_40:small" and "Butterworth" in row.loc[("dem", "filter"), "text"]
    assert pd.isna(row.loc[("dem", "filter"), "value"]) and pd.isna(row.loc[("dem", "peak_kN_m"), "text"])
    ih = idx.read_text()
    assert "chute_40__small/report.html" in ih and (tmp_path / "index.md").exists()
    # the metrics recover the synthetic truth (arrival within a sample pair, static within 5 %)
    m = {e.solver: e.analysis.metrics for e in cr.available}
    assert m["dem"]["arrival_s"] == pytest.approx(td["t_arrival"], abs=0.011)
    assert m["mpm"]["arrival_s"] == pytest.approx(tm["t_arrival"], abs=0.011)
    assert m["dem"]["static_kN_m"] == pytest.approx(0.25, rel=0.05)
    assert m["mpm"]["static_kN_m"] == pytest.approx(0.20, rel=0.05)


def test_report_says_plainly_when_a_solver_is_missing(tmp_path, pair):
    pd_, _, _, _ = pair
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": None},
                                       {"mpm": ("failed", "the run failed: worker exited with status 3")})
    page = report.build_case_report(cr, tmp_path)
    h = page.read_text()
    assert "MPM: failed — the run failed: worker exited with status 3" in h
    assert "absent from this report" in h
    assert (tmp_path / "chute_40__small" / "fig_force.png").exists()
    report.build_index([cr], tmp_path)
    assert "failed" in (tmp_path / "index.html").read_text()


def test_tidy_metrics_table(pair):
    pd_, pm_, _, _ = pair
    t = metrics_table([pd_, pm_, pd_.with_name("nope.h5")])
    assert {"case", "solver", "path", "metric", "value", "unit"} <= set(t.columns)
    assert (t[t.metric == "peak_kN_m"].unit == "kN/m").all()
    assert (t.metric == "error").sum() == 1
    w = wide(t)
    assert sorted(w.solver) == ["dem", "mpm"] and "static_kN_m" in w.columns


def _place(target, solver, **kw):
    p, _ = write_synthetic(target.path, solver, **kw)
    with h5py.File(p, "a") as f:
        f.attrs["target_key"] = target.key
    return p


def test_cli_report_on_prepared_results(tmp_path, capsys):
    rdir, out = tmp_path / "results", tmp_path / "reports"
    dem = Target("chute_40:small", "dem", results_dir=rdir)
    mpm = Target("chute_40:small", "mpm", results_dir=rdir)
    _place(dem, "dem", seed=3)
    mpm.folder.mkdir(parents=True, exist_ok=True)
    mpm.failure_path.write_text(json.dumps({"error": "worker exited with status 3", "log": str(mpm.log_path),
                                            "log_tail": "error: the mpm run stopped: speed 60 m/s"}))
    rc = cli_report.main(["chute_40:small", "--results", str(rdir), "--out", str(out), "--no-run",
                          "--cutoff-hz", "15"])
    o = capsys.readouterr().out
    assert rc == 0 and "index:" in o and "without: MPM failed" in o
    h = (out / "chute_40__small" / "report.html").read_text()
    assert "MPM: failed" in h and "speed 60 m/s" in h and "cut-off 15 Hz" in h
    assert (out / "index.html").exists()


def test_cli_report_bad_arguments(capsys):
    with pytest.raises(SystemExit) as e:
        cli_report.main([])
    assert e.value.code == 2
    with pytest.raises(SystemExit):
        cli_report.main(["chute_40:small", "--solver", "fem"])
    assert "invalid choice" in capsys.readouterr().err
    assert cli_report.main(["no_such_case", "--no-run"]) == 2
    assert "not a library case" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli_report.main(["chute_40:small", "-j", "0"])


def test_granbench_cli_delegates(capsys):
    from granbench.cli import main
    with pytest.raises(SystemExit) as e:
        main(["report", "--help"])
    assert e.value.code == 0 and "granbench report" in capsys.readouterr().out


def test_aligned_forces_on_a_common_time_base(pair):
    from granbench.cases.results import read_result
    from granbench.compare.metrics import aligned_forces, analyse_run, discrepancy
    pd_, pm_, td, tm = pair
    a, b = analyse_run(read_result(pd_)), analyse_run(read_result(pm_))
    df = aligned_forces([a, b], by="contact", dt=0.01)
    g = {s: d for s, d in df.groupby("solver")}
    assert set(g) == {"dem", "mpm"}
    import numpy as np
    np.testing.assert_allclose(g["dem"].time_s.to_numpy(), g["mpm"].time_s.to_numpy())
    # at t − t_contact = 0 both raw forces are near 5 % of their (filtered) peaks: the
    # arrival is read on the raw signal (compare/signals.py); resampling onto the 10 ms
    # base blurs it by up to a sample, hence the ±5 %-of-peak band
    for s, ra in (("dem", a), ("mpm", b)):
        d = g[s]
        f0 = float(np.interp(0.0, d.time_s, d.raw_kN_m))
        assert f0 == pytest.approx(0.05 * ra.force.peak, abs=0.05 * ra.force.peak)
    dis = discrepancy(a, b)
    row = dis[dis.metric == "peak_kN_m"].iloc[0]
    assert row["(MPM − DEM)/|DEM|"] == pytest.approx((b.force.peak - a.force.peak) / a.force.peak)


def test_cli_report_runs_missing_targets_and_survives_a_failed_one(tmp_path, monkeypatch, capsys):
    # the runner's fake solver (tests/fakes) stands in for DEM; MPM is a module that raises at once
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_DEM", "tests.fakes.fake_solver")
    mod = tmp_path / "pp"
    mod.mkdir()
    (mod / "gb_crashing_solver.py").write_text(
        "def run(case, out_path, progress=None):\n    raise RuntimeError('deliberate crash for the report test')\n\n\n"
        "def make_model(case, log=None):\n    raise RuntimeError('deliberate crash for the report test')\n")
    monkeypatch.setenv("PYTHONPATH", str(mod))
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_MPM", "gb_crashing_solver")
    import tests.fakes.fake_solver as fs
    rdir, out = tmp_path / "results", tmp_path / "reports"
    rc = cli_report.main(["chute_40:small", "--results", str(rdir), "--out", str(out), "-q", "--timeout", "120"])
    o = capsys.readouterr().out
    assert rc == 0, o
    assert "without: MPM failed" in o
    h = (out / "chute_40__small" / "report.html").read_text()
    assert "DEM: result dem-" in h and "MPM: failed" in h and "deliberate crash" in h
    assert fs.VERSION in h       # the fake solver's version in the provenance table
    assert (out / "chute_40__small" / "fig_force.png").exists()


def test_case_without_a_wall_has_no_force_figure(pair, monkeypatch):
    """A case without a retaining wall (column collapse) gets no empty force plot."""
    pd_, pm_, _, _ = pair
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": pm_})
    assert report.fig_force(cr) is not None
    no_wall = dataclasses.replace(cr.case, geometry=dataclasses.replace(
        cr.case.geometry, retaining_wall=False, wall_x_m=None, wall_height_m=None))
    monkeypatch.setattr(type(cr), "case", property(lambda self: no_wall))
    assert report.fig_force(cr) is None


def test_centroid_metrics_follow_the_synthetic_motion(pair):
    """Synthetic points slide down the chute and stop against the wall: the centroid
    travels forward, and the deposit centroid lies above the base."""
    cr = report.case_report_from_paths("chute_40:small", {"dem": pair[0], "mpm": pair[1]})
    for e in cr.available:
        r, m = e.analysis.result, e.analysis.metrics
        x0 = float((r.snapshots[0]["mass_kg"] * r.snapshots[0]["position_m"][:, 0]).sum() / r.snapshots[0]["mass_kg"].sum())
        x1 = float((r.snapshots[-1]["mass_kg"] * r.snapshots[-1]["position_m"][:, 0]).sum()
                   / r.snapshots[-1]["mass_kg"].sum())
        assert m["centroid_travel_m"] == pytest.approx(x1 - x0, rel=1e-12) and m["centroid_travel_m"] > 0
        assert 0 < m["deposit_centroid_z_m"] < cr.case.geometry.wall_height_m


EVIL = "<script>alert(1)</script> **bold** [link](javascript:x) | pipe"


def test_case_text_is_inert_in_markdown_and_html(tmp_path, case_text):
    """Issue 12 item 13: description, citation, reference notes, label, overrides and failure
    messages are the case's (or a log's) text: escaped in report.md / index.md as in the HTML."""
    from markdown_it import MarkdownIt   # CommonMark renderer (installed with taichi → rich)

    text = case_text.replace('description = "Reduced', f'description = "{EVIL} Reduced', 1)
    text = text.replace('citation = "Impact', f'citation = "{EVIL} Impact', 1)
    text = text.replace('reconstructed = [', f'reconstructed = [\n  "{EVIL}",', 1)
    (tmp_path / "evil.toml").write_text(text)
    spec = f"{tmp_path / 'evil.toml'}:small"
    p, _ = write_synthetic(tmp_path / "dem-evil.h5", "dem", spec=spec, seed=1)
    label = f"evil:small [run.seed=2] {EVIL}"
    cr = report.case_report_from_paths(label, {"dem": p, "mpm": None},
                                       {"mpm": ("failed", f"the run failed: {EVIL}")})
    assert EVIL in cr.case.description
    page = report.build_case_report(cr, tmp_path / "out")
    report.build_index([cr], tmp_path / "out")
    md_files = [page.with_name("report.md"), tmp_path / "out" / "index.md"]
    for f in [page, tmp_path / "out" / "index.html"]:
        h = f.read_text()
        assert "<script" not in h and "&lt;script&gt;" in h and not re.search(r"href=[\"']javascript", h), f
    for f in md_files:
        md = f.read_text()
        assert "<script" not in md and "**bold**" not in md and "[link](" not in md, f
        assert r"\*\*bold\*\*" in md and r"\[link\](javascript:x)" in md and r"\| pipe" in md, f
        rendered = MarkdownIt("commonmark").enable("table").render(md)
        assert "<script" not in rendered and "<strong>bold" not in rendered, f
        assert 'href="javascript' not in rendered, f
        assert "&lt;script&gt;alert(1)&lt;/script&gt; **bold** [link](javascript:x) | pipe" in rendered, f
    md = md_files[0].read_text()
    assert md.count(r"\*\*bold\*\*") == 4      # title (label), description, failure note, reconstructed
    # the Markdown tables keep their shape: a '|' in a cell does not add a column
    rendered = MarkdownIt("commonmark").enable("table").render(md_files[1].read_text())
    assert rendered.count("<th>") == 6 and "pipe</td>" in rendered and "<td>0.8 (full size)</td>" in rendered


def test_md_escape_leaves_plain_text_readable():
    assert report.md_escape("peak force (filtered)") == "peak force (filtered)"     # parentheses are plain text
    assert report.md_escape("# heading") == r"\# heading" and report.md_escape("+ item") == r"\+ item"
    assert report.md_escape("0.25 kN/m") == "0.25 kN/m"
    assert report.md_escape("1. not a list") == r"1\. not a list"
    assert report.md_escape("- not an item\n# nor a heading") == r"\- not an item # nor a heading"
    assert report.md_escape("a & b < c") == "a &amp; b &lt; c"
    assert report.md_escape("-5 m") == "-5 m" and report.md_escape("0.8079") == "0.8079"
    assert report.md_escape("---") == r"\---" and report.md_escape("2) x") == r"2\) x"


def test_index_lists_every_report_in_the_folder(tmp_path, pair):
    """Reports already in the folder (the tracked full-size ones beside a demo's small ones) stay
    linked from the index, marked as not rebuilt."""
    pd_, pm_, _, _ = pair
    (tmp_path / "chute_40").mkdir()
    (tmp_path / "chute_40" / "report.html").write_text("<html></html>")
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": pm_})
    report.build_case_report(cr, tmp_path)
    report.build_index([cr], tmp_path)
    md = (tmp_path / "index.md").read_text()
    html_ = (tmp_path / "index.html").read_text()
    assert "(chute_40__small/report.md)" in md and "- [chute\\_40](chute_40/report.md) ([HTML](chute_40/report.html)) (not rebuilt" in md
    assert 'href="chute_40/report.html"' in html_


# ---------------------------------------------------------------- issue 13, items 4 and 5
def test_figures_for_papers_svg_dpi_fonts_and_one_deadzone_scale(tmp_path, pair, monkeypatch):
    """Every figure: a PNG at report.DPI ≥ 150 with an SVG beside it, and no text smaller than
    report.MIN_FONT_PT (9 pt: at 150 dpi a 9 pt letter is 19 px high in the PNG, legible at 100 %
    zoom); the DEM and MPM dead-zone maps share one colour scale."""
    import io

    from PIL import Image
    pd_, pm_, _, _ = pair
    seen = {}
    real_png = report._png

    def spy(fig):
        seen[fig.number] = (report.small_texts(fig), fig)
        if fig.get_suptitle().find("dead zone") >= 0:
            from matplotlib.collections import QuadMesh
            seen["clims"] = [m.get_clim() for m in fig.findobj(QuadMesh)]
            seen["zlims"] = [m.axes.get_ylim() for m in fig.findobj(QuadMesh) if m.axes.get_xlabel().startswith("x along")]
        return real_png(fig)

    monkeypatch.setattr(report, "_png", spy)
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": pm_})
    page = report.build_case_report(cr, tmp_path)
    folder = page.parent
    assert report.DPI >= 150
    pngs = sorted(folder.glob("fig_*.png"))
    assert len(pngs) >= 5
    for p in pngs:
        im = Image.open(io.BytesIO(p.read_bytes()))
        assert round(im.info["dpi"][0]) == report.DPI, p.name
        svg = p.with_suffix(".svg")
        assert svg.exists() and svg.read_bytes().lstrip().startswith(b"<?xml") and b"<svg" in svg.read_bytes()
    small = {k: v[0] for k, v in seen.items() if k not in ("clims", "zlims") and v[0]}
    assert not small, small
    clims = seen["clims"]
    assert len(clims) >= 2 and len(set(clims)) == 1, clims   # both maps and their colour bars
    zlims = seen["zlims"]   # … and one height: each map cropped to its own deposit differed (issue 30 item 3)
    assert len(zlims) >= 2 and len(set(zlims)) == 1, zlims


def test_report_content_tables_labels_percent_setup_and_no_paths(tmp_path, pair):
    pd_, pm_, _, _ = pair
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": pm_})
    page = report.build_case_report(cr, tmp_path)
    h = page.read_text()
    md = page.with_name("report.md").read_text()
    # the headline is a small table, with the solver set-up (MPM's dimension) before the first figure
    first_fig = md.index("![")
    for needle in ("## Key numbers", "## Solver set-up", "2-D plane strain", "slice 0.025 m wide"):
        assert needle in md[:first_fig], needle
    kn = report.key_numbers_frame(cr)
    assert list(kn.columns)[:4] == ["quantity", "unit", "DEM", "MPM"] and "experiment" in kn.columns
    assert kn.loc[kn.quantity == "peak force (filtered)", "DEM"].iloc[0] == report._fmt(
        cr.entries["dem"].analysis.metrics["peak_kN_m"])
    # the discrepancy table: labels, not keys; relative differences in percent
    d = report.discrepancy_frame(cr)
    from granbench.compare.metrics import UNITS
    assert "peak force (filtered)" in set(d.quantity) and not set(d.quantity) & set(UNITS)
    a, b = (cr.entries[s].analysis.metrics["peak_kN_m"] for s in ("dem", "mpm"))
    rel = d.loc[d.quantity == "peak force (filtered)", "(MPM − DEM)/|DEM| (%)"].iloc[0]
    assert rel == f"{100 * (b - a) / abs(a):+.3g} %"
    assert "peak_kN_m" not in h and "static_kN_m" not in h
    # the provenance says what the code does: arrival on the raw force
    assert "by the RAW force" in h
    # no folder of this machine, no seed file path in the page or the metrics table
    for text in (h, md, page.with_name("metrics.csv").read_text()):
        assert str(tmp_path) not in text and str(pd_.parent) not in text and "shared/seeds" not in text
    csv = pd.read_csv(page.with_name("metrics.csv"))
    assert csv.loc[csv.metric == "path", "text"].tolist() == [pd_.name, pm_.name]


def test_solver_version_strings_have_one_form():
    """DEM and MPM write '<release>+<12 hex of the solver package source>' (issue 13, item 5)."""
    import granbench.dem.solver
    import granbench.mpm.solver
    from granbench.cases import __version__
    for v in (granbench.dem.solver.DemModel.version, granbench.mpm.solver.MpmModel.version):
        assert re.fullmatch(re.escape(__version__) + r"\+[0-9a-f]{12}", v), v


# ---------------------------------------------------------------- issue 13, item 7: ensembles
def test_ensemble_band_and_cells_are_the_members_statistics(tmp_path, pair):
    """attach_members: the force band is the pointwise min/mean/max of the members' filtered forces
    on the nominal time base; a table cell carries [mean ± sample std, min–max, n] of the metric."""
    import numpy as np
    pd_, pm_, _, _ = pair
    others = [write_synthetic(tmp_path / f"dem-{k}.h5", "dem", seed=10 + k, peak_part_kN_m=0.5 + 0.1 * k)[0]
              for k in range(2)]
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": pm_})
    bad = report.attach_members(cr, "dem", [("seed 1 (nominal)", pd_), ("seed 2", others[0]),
                                            ("seed 3", others[1]), ("seed 4", None)])
    assert bad == [("seed 4", "no result")]
    e = cr.entries["dem"]
    assert len(e.members) == 3 and e.members[0] is e.analysis and "1 ensemble member(s) missing" in e.warning
    t, mean, lo, hi = report.ensemble_force_band(e)
    f = np.array([np.interp(t, m.force.t, m.force.filtered) for m in e.members])
    np.testing.assert_allclose(mean, f.mean(axis=0))
    assert (lo <= mean + 1e-15).all() and (mean <= hi + 1e-15).all() and (hi - lo).max() > 0
    peaks = np.array([m.metrics["peak_kN_m"] for m in e.members])
    cell = report.metrics_frame(cr).set_index("quantity").loc["peak force (filtered)", "DEM"]
    assert cell == (f"{report._fmt(peaks[0])} [{peaks.mean():.4g} ± {peaks.std(ddof=1):.2g}, "
                    f"{peaks.min():.4g}–{peaks.max():.4g}, n 3]")
    assert report.ensemble_force_band(cr.entries["mpm"]) is None      # no ensemble: no band
    page = report.build_case_report(cr, tmp_path / "rep")
    assert "ensemble of 3 runs (seed 1 (nominal), seed 2, seed 3)" in page.read_text()


def test_cli_report_seeds_runs_and_caches_each_member(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_DEM", "tests.fakes.fake_solver")
    from granbench.compare.baseline import ensemble_overrides
    from granbench.cases import load_case
    case = load_case("chute_40:small")
    ov = ensemble_overrides(case, "dem", 3)
    assert [o for _, o in ov] == [("run.seed=2",), ("run.seed=3",)] and case.run.seed not in (2, 3)
    assert len(ensemble_overrides(case, "mpm", 5)) == 2          # MPM: three grid spacings, whatever N
    rdir, out = tmp_path / "results", tmp_path / "reports"
    args = ["chute_40:small", "--solver", "dem", "--seeds", "3", "--results", str(rdir), "--out", str(out), "-q"]
    assert cli_report.main(args) == 0
    o = capsys.readouterr().out
    assert "running 3 missing/stale target(s)" in o
    assert len(list((rdir / "chute_40__small").glob("dem-*.h5"))) == 3
    h = (out / "chute_40__small" / "report.html").read_text()
    assert f"ensemble of 3 runs (seed {case.run.seed} (nominal), seed 2, seed 3)" in h and ", n 3]" in h
    assert cli_report.main(args) == 0                             # cached: nothing runs again
    assert "running" not in capsys.readouterr().out


# ---------------------------------------------------------------- issue 13, item 2: imported results
def test_cli_report_shows_an_imported_result_beside_dem(tmp_path, monkeypatch, capsys):
    """Our DEM result exported in the import format and imported as external:copy appears in the
    report as its own column and curve, with the same measures as the DEM column (the round trip is
    exact: cases/external.py writes every value as its shortest float64 repr)."""
    monkeypatch.setenv("GRANBENCH_SOLVER_MODULE_DEM", "tests.fakes.fake_solver")
    from granbench.cases.external import export_csv, import_external
    rdir, out = tmp_path / "results", tmp_path / "reports"
    args = ["chute_40:small", "--solver", "dem", "--results", str(rdir), "--out", str(out), "-q"]
    assert cli_report.main(args) == 0
    dem = Target("chute_40:small", "dem", results_dir=rdir).path
    csv, npz, _ = export_csv(dem, tmp_path / "copy.csv", tmp_path / "copy.npz", who="test")
    import_external(csv, "copy", rdir, snapshots=npz)
    capsys.readouterr()
    assert cli_report.main(args) == 0
    folder = out / "chute_40__small"
    h = (folder / "report.html").read_text()
    assert "copy (imported): result copy-" in h and "(copy (imported) − DEM)/|DEM| (%)" in h
    csvm = pd.read_csv(folder / "metrics.csv")
    got = csvm.pivot_table(index="metric", columns="solver", values="value", aggfunc="first")
    for m in ("peak_kN_m", "static_kN_m", "arrival_s", "impulse_kNs_m", "runout_m", "deadzone_area_m2"):
        assert got.loc[m, "external:copy"] == got.loc[m, "dem"], m
    # --no-external leaves it out: another report than the one there, so only with --force (issue 30 item 2)
    assert cli_report.main(args + ["--no-external"]) == 2
    assert cli_report.main(args + ["--no-external", "--force"]) == 0
    assert "copy (imported)" not in (folder / "report.html").read_text()


def test_cli_report_says_what_it_builds_in_order(tmp_path, capsys):
    """No silence while the report builds (issue 30 item 3): per case a line before the results
    are read, one per figure (i/n, in order), one for the tables and pages, then the page; -q
    leaves these out and keeps the page lines."""
    rdir, out = tmp_path / "results", tmp_path / "reports"
    for s in ("dem", "mpm"):
        _place(Target("chute_40:small", s, results_dir=rdir), s, seed=4)
    args = ["chute_40:small", "--results", str(rdir), "--out", str(out), "--no-run"]
    assert cli_report.main(args) == 0
    lines = capsys.readouterr().out.splitlines()
    mine = [ln for ln in lines if ln.startswith("report chute_40:small: ")]
    assert mine[0] == "report chute_40:small: reading and analysing 2 result(s)", lines
    figs = [ln for ln in mine if re.match(r"report chute_40:small: figure \d+/\d+ \w+$", ln)]
    n = int(figs[0].split("/")[1].split()[0])
    assert n >= 3 and [ln.split("figure ")[1].split("/")[0] for ln in figs] == [str(i) for i in range(1, n + 1)]
    after = mine[mine.index(figs[-1]) + 1:]
    assert after[0] == "report chute_40:small: tables and pages" and after[1].endswith("report.html"), mine
    assert lines.index(mine[-1]) < lines.index("index of 1 case(s)") < len(lines) - 1
    assert lines[-1].startswith("index: ")
    assert cli_report.main([*args, "-q"]) == 0
    quiet = capsys.readouterr().out.splitlines()
    assert [ln for ln in quiet if ln.startswith("report ")] == [mine[-1]] and quiet[-1].startswith("index: ")


# ---------------------------------------------------------------- issue 30, items 2, 4 and 5
def test_cli_report_never_replaces_another_commands_report(tmp_path, capsys):
    """Before: ``report chute_40 --solver dem --no-run`` into the default --out rewrote the tracked
    paper report and dropped its MPM columns. Each case folder records the command that built it
    (made_by.json); the same choice rebuilds it, another is refused before anything runs or is
    written (exit 2, naming both), unless --force; a report without the record counts as another's."""
    rdir, out = tmp_path / "results", tmp_path / "reports"
    for s in ("dem", "mpm"):
        _place(Target("chute_40:small", s, results_dir=rdir), s, seed=4)
    both = ["chute_40:small", "--results", str(rdir), "--out", str(out), "--no-run", "-q"]
    assert cli_report.main(both) == 0
    folder = out / "chute_40__small"
    made = json.loads((folder / "made_by.json").read_text())
    assert made["command"] == "granbench report " + " ".join(both)
    assert made["what"]["solvers"] == ["dem", "mpm"] and made["what"]["seeds"] == 1
    assert cli_report.main(both) == 0                       # the same choice: rebuilt
    capsys.readouterr()
    before = {p: p.read_bytes() for p in folder.iterdir()}
    assert cli_report.main([*both, "--solver", "dem"]) == 2
    err = capsys.readouterr().err
    assert f"error: --out {out}: {folder} holds a report made by `granbench report chute_40:small" in err
    assert "(solver dem+mpm); this command shows solver dem; nothing was run or written" in err
    assert "--force" in err
    assert {p: p.read_bytes() for p in folder.iterdir()} == before      # not a byte touched
    assert cli_report.main([*both, "--solver", "dem", "--cutoff-hz", "15", "--force"]) == 0
    assert json.loads((folder / "made_by.json").read_text())["what"]["solvers"] == ["dem"]
    assert set(pd.read_csv(folder / "metrics.csv")["solver"]) == {"dem"}     # replaced, as asked
    (folder / "made_by.json").unlink()                      # a report of an earlier version
    assert cli_report.main([*both, "--solver", "dem", "--cutoff-hz", "15"]) == 2
    assert "does not record the command that made it" in capsys.readouterr().err


def test_index_rows_of_reports_not_rebuilt_come_from_their_metrics(tmp_path, pair):
    """Before: the index linked the tracked full-size reports but its table had no row for them.
    Now their peak and static forces per solver come from their own metrics.csv, marked."""
    pd_, pm_, _, _ = pair
    full = report.case_report_from_paths("chute_40", {"dem": pd_, "mpm": pm_})
    report.build_case_report(full, tmp_path)
    small = report.case_report_from_paths("chute_40:small", {"dem": pd_})
    report.build_case_report(small, tmp_path)
    report.build_index([small], tmp_path)
    md = (tmp_path / "index.md").read_text()
    rows = [ln for ln in md.splitlines() if ln.startswith("|")]
    other = [ln for ln in rows if "not rebuilt by this command" in ln]
    assert len(other) == 1, md
    m = pd.read_csv(tmp_path / "chute_40" / "metrics.csv")
    peak = m[(m.solver == "mpm") & (m.metric == "peak_kN_m")]["value"].iloc[0]
    assert report._fmt(float(peak)) in other[0] and "chute" in other[0]
    mine = [ln for ln in rows if "small" in ln and "not rebuilt" not in ln]
    assert len(mine) == 1 and "not requested" in mine[0]     # the small report asked DEM only


def test_the_wall_time_label_says_what_it_counts(tmp_path, pair):
    """Before: "wall time (s)" 73 s beside the runner's 172 s for the same run. The label says it is
    the flow phase (stepping and writing) without the preparation the runner's total includes."""
    pd_, pm_, _, _ = pair
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": pm_})
    table = report.setup_frame(cr).to_string()      # the set-up table of the page (no figures drawn: cheap)
    assert "wall time (s)" not in table
    assert "wall time of the flow phase (s)" in table and "without the preparation" in table
    assert report.WALL_LABEL in [item for item, _ in report.RUN_PROVENANCE]   # the provenance table's row too


def test_every_figure_of_a_three_solver_report_has_a_clear_layout(tmp_path, pair, monkeypatch):
    """Issue 30 item 3: with DEM, MPM and the μ(I) MPM (``mpm:small_mu_i``, as ``make demo``), no
    title, axis label or legend of any figure (the report's and the paper's Figs 2–6) overlaps
    another, no legend covers a curve it names, no panel title is wider than its panel
    (compare.report.layout_problems, from matplotlib's drawn text extents); before, Figs 4 and 5 ran
    their column titles together and fig_force's legends collided. The variant is named "MPM
    (small_mu_i)" everywhere (a figure said "mpm:small_mu_i") and never twice in one label."""
    pd_, pm_, _, _ = pair
    pv_, _ = write_synthetic(tmp_path / "mpm-v.h5", "mpm", seed=3, accel_m_s2=2.2, peak_part_kN_m=0.8,
                             static_kN_m=0.25)
    seen = {}
    real = report._png

    def spy(fig):
        name = (fig.get_suptitle() or fig.axes[0].get_title())[:60]
        seen[name] = report.layout_problems(fig)
        texts = " ".join(t.get_text() for t in fig.findobj(matplotlib.text.Text))
        seen[name] += [f"raw solver key in {t!r}" for t in ("mpm:small_mu_i",) if t in texts]
        return real(fig)

    import matplotlib.text
    monkeypatch.setattr(report, "_png", spy)
    cr = report.case_report_from_paths("chute_40:small", {"dem": pd_, "mpm": pm_, "mpm:small_mu_i": pv_})
    page = report.build_case_report(cr, tmp_path)
    assert len(seen) >= 10, sorted(seen)                       # the report's 5 and the paper's 5
    assert {k: v for k, v in seen.items() if v} == {}
    h = page.read_text()
    assert "MPM (small_mu_i) (small_mu_i)" not in h and "MPM (small_mu_i)" in h
    assert "cannot be checked (no" not in h


def test_the_layout_check_sees_what_a_reader_would():
    """layout_problems is not a test that cannot fail: two panels whose long titles run into each
    other, a legend over its own curve, are reported; a clean figure is not."""
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(6, 3))
    a.set_title("a long title that runs well past the edge of its own panel")
    b.set_title("and another one just as long beside it, into the first")
    x = [i / 50 for i in range(51)]
    a.plot(x, [1 - v for v in x], label="falls from the top left, where the legend goes")
    a.legend(loc="upper left")
    got = report.layout_problems(fig)
    plt.close(fig)
    assert any("overlaps axes 1 title" in g for g in got), got
    assert any("wider" in g or "× its axes' width" in g for g in got), got
    assert any("legend covers" in g for g in got), got
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.set_title("short")
    ax.plot([0, 1], [0, 0.2], label="low")
    ax.set_ylim(0, 1)
    ax.legend(loc="upper right")
    assert report.layout_problems(fig) == []
    plt.close(fig)
