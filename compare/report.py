"""Comparison reports: per case a self-contained HTML page (figures embedded as
base64 PNG) and a Markdown page with the PNGs beside it, plus an index page.

Layout under ``out`` (default reports/)::

    index.html, index.md                    every case, its status and key numbers
    <case_folder>/report.html               self-contained
    <case_folder>/report.md + fig_*.png     Markdown with the figures beside it
    <case_folder>/metrics.csv               the tidy metrics table

A report is built from whatever results exist: a solver whose run is missing or
failed is named as such at the top of the page (with the reason), and its
curves are simply absent from the figures.

The page is composed here from its parts, all re-exported by this module (``report.fig_force``,
``report.metrics_frame``, ``report._png``, ...):

    report_model     SolverEntry, CaseReport, solver_order, folder_name, attach_members
    figure_output    DPI, FONTS, FigureBytes, _png (PNG + SVG), render_figures, the layout checks
    report_figures   the five figures fig_force … fig_deadzone and FIGURES
    report_tables    the tables (key numbers, set-up, case, metrics, discrepancy, provenance, CSV)
    paper_figures    the founding paper's Figs 2–6 (drawn through :func:`paper_figure_specs`)
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from . import metrics, references  # noqa: E402
from . import formulas as FM  # noqa: E402
from granbench.cases.solvers import descriptors, find  # noqa: E402,F401
from . import page as P  # noqa: E402
from .names import COLORS, EXTERNAL_PREFIX, NAMES  # noqa: E402,F401 (re-exported: report.NAMES)
from .page import CSS, md_escape  # noqa: E402,F401 (re-exported: report.md_escape, report.CSS)
from .page import md_table as _md_table  # noqa: E402,F401
# the parts of the report (re-exported: report.DPI, report._png, report.fig_force, report.metrics_frame, ...)
from .figure_output import (DPI, FONTS, MIN_FONT_PT, FigureBytes, _png, layout_problems,  # noqa: E402,F401
                            render_figures, small_texts)
from .report_model import CaseReport, SolverEntry, attach_members, folder_name, solver_order  # noqa: E402,F401
from .report_figures import (FIGURES, ensemble_force_band, fig_deadzone, fig_force, fig_pressure,  # noqa: E402,F401
                             fig_profiles, fig_snapshots, snapshot_times)
from .report_tables import (LABELS, METRIC_ROWS, METRICS_CSV_COLUMNS, REL_DIFF_ROWS,  # noqa: E402,F401
                            RUN_PROVENANCE, RUN_PROVENANCE_END, WALL_LABEL, _env_moved, _fmt, case_frame,
                            discrepancy_frame, ensemble_cell, key_numbers_frame, metrics_csv_frame, metrics_frame,
                            mpm_material_row, provenance_frame, provenance_rows, reference_solver, rel_column,
                            setup_frame)


def _paper(cr: CaseReport):
    """The founding paper's Figs 2–6 for this report (:mod:`compare.paper_figures`), computed once;
    an exception is kept and shown as the figure's caption. Only for a case with a retaining wall."""
    if not (cr.case and cr.case.geometry.retaining_wall and cr.available):
        return []
    if cr.paper is None:
        try:
            from . import paper_figures
            cr.paper = paper_figures.paper_figures({e.solver: e.analysis for e in cr.available})
        except Exception as e:  # noqa: BLE001 — a broken paper figure must not lose the report
            plt.close("all")
            cr.paper = e
    return cr.paper


def paper_figure_specs(cr: CaseReport) -> list:
    """``(name, fn, caption)`` of each paper figure, for :func:`render_figures`."""
    got = _paper(cr)
    if isinstance(got, Exception):
        def fail(_cr, err=got):
            raise err
        return [("paper", fail, "")]
    return [(pf.key, (lambda _cr, pf=pf: _png(pf.fig)), f"{pf.title}. {pf.caption} Measured: {pf.finding}")
            for pf in got]


def paper_findings_frame(cr: CaseReport) -> pd.DataFrame | None:
    """One row per paper figure: the paper's observation checked on our runs, in one sentence."""
    got = _paper(cr)
    if isinstance(got, Exception) or not got:
        return None
    return pd.DataFrame([{"figure": pf.title, "measured in our runs": pf.finding} for pf in got])


# ------------------------------------------------------------------ pages
def _status_lines(cr: CaseReport) -> list[tuple[str, bool]]:
    out = []
    for s in getattr(cr, "solvers", None) or solver_order(cr.entries):
        e = cr.entries.get(s)
        if e is None:
            continue
        if e.analysis is not None:
            extra = (f"; ensemble of {len(e.members)} runs ({', '.join(e.member_labels)}): each number is the "
                     "nominal run's, with [mean ± standard deviation, min–max, n] of the ensemble beside it"
                     if len(e.members) > 1 else "; ONE realization: its numbers carry no spread between "
                     "realizations (granbench report --seeds N gives it)")
            out.append((f"{NAMES[s]}: result {Path(e.path).name}{extra}", True))
            if e.warning:
                out.append((f"{NAMES[s]}: {e.warning}", False))
            moved = _env_moved(e.analysis.result)
            if moved not in ("—", "no (the report's own)"):
                out.append((f"{NAMES[s]}: made in another environment than this report's ({moved}); its numbers "
                            "are those of that environment (docs/DECISIONS.md: what is bitwise reproducible)", False))
        elif e.status == "not run":  # the case leaves this solver out (run.solvers): its reason
            out.append((f"{NAMES[s]}: not run: {e.note or 'the case leaves this solver out (run.solvers)'}", False))
        else:
            out.append((f"{NAMES[s]}: {e.status} — {e.note or 'no result file'}. "
                        f"Its curves and columns are absent from this report.", False))
    return out


def _notes(cr: CaseReport) -> list[str]:
    notes = []
    case = cr.case
    if case is None:
        return notes
    meas = references.for_case(case)
    if meas is not None:
        notes.append(f"Experiment: {meas.quantity} = {meas.peak_kN_m:g} kN/m; source: {meas.source}; "
                     f"originally {meas.original}; uncertainty {meas.uncertainty}."
                     + ("" if meas.applies else f" This is a reduced variant ({case.variant}): the measured "
                        "value belongs to the full-size test and is drawn for orientation only, not as a target."))
    rec = case.reference.reconstructed
    if rec:
        notes.append("Reconstructed (not given by the source): " + "; ".join(rec) + ".")
    for e in cr.available:
        if e.analysis.result.extra.get("synthetic"):
            notes.append(f"{NAMES[e.solver]} result is SYNTHETIC (compare/synthetic.py), not a solver run.")
    notes.append("Forces are per unit channel width, each model's force divided by its own width "
                 + ", ".join(f"{NAMES[e.solver]} {e.analysis.result.channel_width_m:g} m" for e in cr.available) + ".")
    g = case.geometry
    if g.retaining_wall:
        notes.append(f"Impact state for the design formulas: the last snapshot at or before first contact, over "
                     f"the approach window x ∈ [{g.wall_x_m - g.gate_x_m:.3g}, {g.wall_x_m:.3g}] m "
                     "(one sample length upstream of the wall): h = mean free-surface height of the occupied bins, "
                     "v = mass-weighted mean v_x; ρ = the case's bulk density.")
    notes.append("Design formulas: " + "; ".join(FM.SOURCES.values()) + " — literature pointers, not checked "
                 "against the texts (not held by the project).")
    return notes


def headline(cr: CaseReport) -> str:
    """The line above the key-numbers table (the numbers themselves: :func:`key_numbers_frame`)."""
    return ("Normal force on the retaining wall per unit width, filtered (the key numbers and the solver set-up "
            "are in the two tables below)") if cr.available else ""


def write_pages(folder: Path, title: str, desc: str, status, hl: str, notes, tables, figs, generator: str):
    """Write ``report.html`` (figures embedded) and ``report.md`` (figures as ``fig_<name>.png`` beside
    it) of one case through the one page renderer (:mod:`compare.page`): the title, the description,
    status lines ``(text, ok)``, the headline, notes, the "Key numbers", "Solver set-up" and "Case
    summary" tables, the figures ``(name, png or None, caption)`` (None: the caption says why it is
    missing), then the other tables ``(name, DataFrame)``. Case-provided text is inert (escaped)."""
    order = ["Key numbers", "Solver set-up", "Case summary"]     # before the figures, in this order
    tables = sorted(tables, key=lambda t: order.index(t[0]) if t[0] in order else len(order))
    blocks = [P.Table(n, df) for n, df in tables if n in order]
    blocks += [P.Figure(n, png, cap, svg=bool(getattr(png, "svg", None))) for n, png, cap in figs]
    blocks += [P.Table(n, df) for n, df in tables if n not in order]
    page = P.Page(title, desc, list(status), hl, list(notes), blocks,
                  footer=f"Generated by {generator} from the result files named in the provenance table. "
                         "Metrics as CSV: metrics.csv.")
    return P.write(page, folder)


def build_case_report(cr: CaseReport, out_dir: Path, progress=None) -> Path:
    """Render figures and write report.html / report.md / fig_*.png / metrics.csv; ``progress(text)``,
    when given, is told each figure (:func:`render_figures`) and then ``tables and pages``."""
    folder = Path(out_dir) / folder_name(cr.label)
    folder.mkdir(parents=True, exist_ok=True)
    for old in (*folder.glob("fig_*.png"), *folder.glob("fig_*.svg")):
        old.unlink()
    cr.folder = folder
    figs = render_figures(cr, folder, (*FIGURES, *paper_figure_specs(cr)), progress) if cr.available else []
    if progress is not None:
        progress("tables and pages")
    title = f"granbench report — {cr.label}"
    status = _status_lines(cr)
    notes = _notes(cr)
    tables = []
    if cr.available:
        tables.append(("Key numbers", key_numbers_frame(cr)))
        tables.append(("Solver set-up", setup_frame(cr)))
    if cr.case:
        tables.append(("Case summary", case_frame(cr.case)))
    if cr.available:
        tables.append(("Metrics", metrics_frame(cr)))
        ref = reference_solver(cr)
        for other in cr.solvers:
            d = discrepancy_frame(cr, other) if ref is not None and other != ref else None
            if d is not None:
                tables.append((f"{NAMES[ref]} vs {NAMES[other]} discrepancy", d))
        findings = paper_findings_frame(cr)
        if findings is not None:
            tables.append(("The founding paper's observations, measured", findings))
        tables.append(("Provenance", provenance_frame(cr)))
        metrics_csv_frame(cr, metrics.UNITS).to_csv(folder / "metrics.csv", index=False)
    desc = cr.case.description if cr.case else ""
    write_pages(folder, title, desc, status, headline(cr), notes, tables, figs, "compare/report.py")
    cr.figures = {n: (p, c) for n, p, c in figs}
    return folder / "report.html"


def _index_row_from_metrics(path: Path, folder: str, every: list) -> dict | None:
    """The index row of a case report already in the folder (not rebuilt now), read from its tidy
    ``metrics.csv``: peak and static wall force per solver (kN/m), the measured maximum; None when the
    file is missing or unreadable (the report is then only linked)."""
    try:
        m = pd.read_csv(path)
        vals = m[m["metric"].isin(["peak_kN_m", "static_kN_m", "measured_peak_kN_m"])]
    except (OSError, ValueError, KeyError, pd.errors.ParserError):
        return None
    if vals.empty:      # a bodies case or a case without a wall: linked, no force columns to fill
        return None
    case = str(m["case"].iloc[0]) if "case" in m and len(m) else folder
    row = {"case": f"{case} (not rebuilt by this command)"}
    got = dict(zip(zip(vals["solver"], vals["metric"]), vals["value"]))
    for s in dict.fromkeys([*every, *vals["solver"]]):
        for metric, col in (("peak_kN_m", "peak"), ("static_kN_m", "static")):
            v = got.get((s, metric))
            row[f"{NAMES[s]} {col} (kN/m)"] = _fmt(float(v)) if v is not None and v == v else (
                "not in this report" if s not in set(vals["solver"]) else "—")
    meas = [v for (s, k), v in got.items() if k == "measured_peak_kN_m" and v == v]
    row["experiment max (kN/m)"] = _fmt(float(meas[0])) if meas else "—"
    return row


def build_index(reports: list[CaseReport], out_dir: Path) -> Path:
    """index.html + index.md across cases: status and key numbers per solver."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    # a bodies case (compare/report_bodies.py: is_bodies, index_cells) shows its key measures in
    # columns of their own; the chute columns stay as they were (and appear alone without one)
    bodies = any(getattr(cr, "is_bodies", False) for cr in reports)
    # DEM, MPM and every imported result of any case: a column pair each
    own = list(descriptors())
    every = solver_order(dict.fromkeys([*own, *(s for cr in reports for s in cr.entries)]))
    for cr in reports:
        row = {"case": cr.label}
        if getattr(cr, "is_bodies", False):
            cells = cr.index_cells()
            for s in every:
                row[f"{NAMES[s]} peak (kN/m)"] = row[f"{NAMES[s]} static (kN/m)"] = "—"
            row["experiment max (kN/m)"] = "—"
            for s in own:
                row[f"{NAMES[s]} key measures (bodies cases)"] = cells.get(s, "not requested")
            rows.append(row)
            continue
        meas = references.for_case(cr.case) if cr.case else None
        for s in every:
            e = cr.entries.get(s)
            if e is None:
                row[f"{NAMES[s]} peak (kN/m)"] = row[f"{NAMES[s]} static (kN/m)"] = "not requested"
            elif e.analysis is None:
                row[f"{NAMES[s]} peak (kN/m)"] = e.status
                row[f"{NAMES[s]} static (kN/m)"] = "—"
            else:
                mark = " (stale)" if e.warning else ""
                row[f"{NAMES[s]} peak (kN/m)"] = _fmt(e.analysis.metrics["peak_kN_m"]) + mark
                row[f"{NAMES[s]} static (kN/m)"] = _fmt(e.analysis.metrics["static_kN_m"]) + mark
        row["experiment max (kN/m)"] = (_fmt(meas.peak_kN_m) + ("" if meas.applies else " (full size)")) \
            if meas else "—"
        if bodies:
            for s in own:
                row[f"{NAMES[s]} key measures (bodies cases)"] = "—"
        rows.append(row)
    # every case report present in the folder is listed: those built now (with their row in the
    # table) and those already there (e.g. the tracked full-size reports beside a demo's small ones),
    # whose row comes from their own metrics.csv, marked as not rebuilt
    built = {folder_name(cr.label) for cr in reports}
    present = sorted(p.parent.name for p in out_dir.glob("*/report.html") if p.parent.name not in built)
    for f in present:
        row = _index_row_from_metrics(out_dir / f / "metrics.csv", f, every)
        if row is not None:
            rows.append(row)
    df = pd.DataFrame(rows).fillna("—")
    note_b = (" Bodies cases (drum, mixer, sphere pairs) show their own key measures instead: steady drive "
              "torque (filtered, steady-window mean) and its moment balance, dynamic angle of repose, Froude "
              "number, Lacey mixing index, rebound ratios against e_n²." if bodies else "")
    links = [(cr.label, f"{folder_name(cr.label)}/report", "") for cr in reports]
    links += [(f, f"{f}/report", "not rebuilt by this command") for f in present]
    page = P.Page("granbench comparison reports", blocks=[P.Links(links), P.Table("Key numbers", df)],
                  footer="Peak = maximum of the filtered normal force on the retaining wall per unit width; static = "
                         "its plateau mean. Experiment values belong to the full-size tests." + note_b)
    P.write(page, out_dir, "index")
    return out_dir / "index.html"


def case_report_from_paths(label: str, paths: dict, notes: dict | None = None,
                           settings: metrics.Settings | None = None) -> CaseReport:
    """A CaseReport from {solver: result path or None}; unreadable files become a plain note."""
    from granbench.cases.results import IncompleteResultError, ResultFormatError, read_result
    settings = settings or metrics.Settings()
    notes = notes or {}
    entries = {}
    for s, p in paths.items():
        if p is None:
            entries[s] = SolverEntry(s, None, notes.get(s, ("missing", ""))[0], notes.get(s, ("", "no result"))[1])
            continue
        try:
            r = read_result(p)
            entries[s] = SolverEntry(s, metrics.analyse_run(r, settings), "done", "", str(p))
        except IncompleteResultError as e:
            entries[s] = SolverEntry(s, None, "failed", str(e), str(p))
        except (ResultFormatError, OSError, KeyError, ValueError) as e:
            entries[s] = SolverEntry(s, None, "unreadable", f"{type(e).__name__}: {e}", str(p))
    return CaseReport(label, entries, settings)
