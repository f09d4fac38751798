"""Reports of the bodies cases (geometry.kind = "bodies"): rotating drum, bladed mixer, bouncing
sphere pairs — from their result files, one per solver, DEM and (drum) MPM side by side.

The page has the structure of :func:`compare.report.build_case_report`: title, description,
status per solver, a headline, notes, the case summary, the figures, the metrics (and per-kind
tables), the provenance; ``report.html`` (self-contained), ``report.md`` + ``fig_*.png`` and
``metrics.csv`` (tidy) in ``<out>/<folder>/``. The measures and their definitions are in
:mod:`compare.bodies`; this module only composes, draws and tabulates them.

Kind of a case (:func:`case_kind`): ``sphere_pair`` (preparation.dem = sphere_pairs), ``mixer``
(a blades body), ``drum`` (a rotating cylinder with a horizontal axis), else ``bodies`` (every
rotating body's drive torque only).

The page is composed here from its parts, all re-exported by this module (``report_bodies.UNITS``,
``report_bodies.fig_torque``, ...):

    bodies_analysis  BodiesSettings, BodiesAnalysis, analyse_bodies_run, UNITS, case_kind
    bodies_tables    the case summary, metrics, bounces and provenance tables; the index's key numbers
    bodies_figures   the figures fig_torque … fig_bounce, FIGURES and KIND_FIGURES
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import pandas as pd  # noqa: E402

from granbench.cases.solvers import descriptors  # noqa: E402
from granbench.cases.schema import Case  # noqa: E402

from . import bodies as B  # noqa: E402
from .report import (COLORS, NAMES, RUN_PROVENANCE, RUN_PROVENANCE_END, CaseReport, SolverEntry,  # noqa: E402,F401
                     _fmt, _png, _status_lines, folder_name, metrics_csv_frame, mpm_material_row, provenance_rows,
                     render_figures, write_pages)
# the parts of the bodies report (re-exported: report_bodies.UNITS, report_bodies.fig_torque, ...)
from .bodies_analysis import (CONTACT_SCALE_LIMIT, UNITS, BodiesAnalysis, BodiesSettings,  # noqa: E402,F401
                              analyse_bodies_run, case_kind, drum_body, lattice_origin)
from .bodies_tables import (REL_DIFF, _g, _pm, bodies_case_frame, bounce_frame, index_cells,  # noqa: E402,F401
                            key_figures, metrics_frame, provenance_frame)
from .bodies_figures import (FIGURES, KIND_FIGURES, PAIR_COLORS, fig_bounce, fig_mixing,  # noqa: E402,F401
                             fig_repose, fig_topview, fig_torque)


# ------------------------------------------------------------------ the case report object
@dataclass
class BodiesCaseReport(CaseReport):
    """A :class:`compare.report.CaseReport` of a bodies case: entries' ``analysis`` are
    :class:`BodiesAnalysis`; ``case_hint`` is the case when no result is available."""

    case_hint: Case | None = None
    is_bodies: bool = True

    @property
    def case(self) -> Case | None:
        a = self.available
        return a[0].analysis.result.case if a else self.case_hint

    @property
    def kind(self) -> str:
        return case_kind(self.case) if self.case is not None else "bodies"

    def key_figures(self) -> dict:
        """{solver: {measure: value}} — the index's key numbers (SI units: N·m, °, 1)."""
        return key_figures(self)

    def index_cells(self) -> dict:
        """{solver: one short text} for the index page."""
        return index_cells(self)


def bodies_case_report(label: str, paths: dict, notes: dict | None = None, settings=None,
                       case: Case | None = None) -> BodiesCaseReport:
    """A BodiesCaseReport from {solver: result path or None}; ``notes`` {solver: (status, note)} for
    a solver without a path (status "not run" for a solver the case leaves out of run.solvers);
    unreadable files become a plain note (as :func:`compare.report.case_report_from_paths`)."""
    from granbench.cases.results import IncompleteResultError, ResultFormatError, read_result
    st = BodiesSettings.of(settings)
    notes = notes or {}
    entries = {}
    for s, p in paths.items():
        if p is None:
            status, note = notes.get(s, ("missing", "no result"))
            entries[s] = SolverEntry(s, None, status, note)
            continue
        try:
            r = read_result(p)
            entries[s] = SolverEntry(s, analyse_bodies_run(r, st), "done", "", str(p))
        except IncompleteResultError as e:
            entries[s] = SolverEntry(s, None, "failed", str(e), str(p))
        except (ResultFormatError, OSError, KeyError, ValueError) as e:
            entries[s] = SolverEntry(s, None, "unreadable", f"{type(e).__name__}: {e}", str(p))
    return BodiesCaseReport(label, entries, st, case_hint=case)


# ------------------------------------------------------------------ page text
def _head_drum(e, n, m) -> list[str]:
    return [f"{n} drive torque {_pm(m.get('drive_torque_Nm', math.nan), m.get('drive_torque_std_Nm', math.nan))}"
            " N·m against the moment balance "
            f"{_g(m.get('moment_balance_Nm', math.nan))} N·m (ratio {_g(m.get('torque_over_balance', math.nan))}),"
            f" dynamic angle of repose {_pm(m.get('repose_deg', math.nan), m.get('repose_std_deg', math.nan))}°"]


def _head_mixer(e, n, m) -> list[str]:
    return [f"{n} blade drive torque {_pm(m.get('drive_torque_Nm', math.nan), m.get('drive_torque_std_Nm', math.nan))}"
            " N·m, Lacey mixing index "
            f"{_g(m.get('lacey_start', math.nan), '.2f')} when the blades start → "
            f"{_g(m.get('lacey_end', math.nan), '.2f')} at the end"]


def _head_pairs(e, n, m) -> list[str]:
    return [f"{n} pair {j} (e_n {en:.3g}, e_n² {en * en:.4g}): {len(ba.bounces)} bounces, first ratio "
            f"h_1/h_0 {_g(m.get(f'pair{j}_ratio_first', math.nan), '.5g')} (error "
            f"{_g(m.get(f'pair{j}_ratio_first_error_pct', math.nan), '+.2g')} %), largest |error| "
            f"{_g(m.get(f'pair{j}_ratio_error_max_pct', math.nan), '.2g')} % over the "
            f"{m.get(f'pair{j}_bounces_compared', 0)} bounces whose gravity bound is below "
            f"{100 * CONTACT_SCALE_LIMIT:g} %" for j, en, ba in e.analysis.pairs]


def _head_bodies(e, n, m) -> list[str]:
    return [f"{n} drive torque {_g(m.get('drive_torque_Nm', math.nan))} N·m"]


HEADLINES = {"drum": ("Steady state (filtered, window mean)", _head_drum, True),
             "mixer": ("Steady state (filtered, window mean)", _head_mixer, True),
             "sphere_pair": ("Rebound heights against e_n²", _head_pairs, False),
             "bodies": ("Steady state", _head_bodies, False)}
"""Family → (the headline's title, its sentence per solver, whether the Froude number closes it)."""


def headline(cr: BodiesCaseReport) -> str:
    title, part, froude = HEADLINES[cr.kind]
    parts = []
    for e in cr.available:
        parts += part(e, NAMES[e.solver], e.analysis.metrics)
    if not parts:
        return ""
    tail = ""
    if froude:
        fr = next((e.analysis.metrics.get("froude") for e in cr.available), math.nan)
        tail = f"; Froude number ω²R/g = {_g(fr)}"
    return f"{title}: " + "; ".join(parts) + tail + "."


def _note_torque(cr) -> list[str]:
    if not cr.available:
        return []
    w = cr.available[0].analysis.window
    return [f"Drive torque: −T·â, T the torque of the grains' forces on the body about its centre, â its "
            f"unit axis: what a motor must supply. Filter: {cr.settings.filter.describe()}. Steady window: {w.rule}."]


def _note_drum(cr) -> list[str]:
    case, st = cr.case, cr.settings
    notes = ["Moment balance: in the steady state the drum's torque on the bed balances gravity's, so the "
             "drive torque equals −â·Σ m_i (x_i − c) × g = −M g (x_cm − x_c) for the axis along +y (the drum "
             "turning at ω > 0 lifts its wall at x < 0, x_cm < x_c, the torque is positive).",
             f"Dynamic angle of repose: the points projected onto the plane normal to the axis; per column of "
             f"{st.column_diameters:g} d50 the highest grain top z + r (MPM: the highest material point); a "
             f"least-squares line over the central {st.central_fraction:g} of the surface; angle = atan|slope|, "
             "mean ± standard deviation over the snapshots in the steady window."]
    for s, d in descriptors().items():   # a continuum model's thickness (MPM plane strain)
        mp = cr.entries.get(s)
        if d.kind != "continuum" or mp is None or mp.analysis is None:
            continue
        W = mp.analysis.result.channel_width_m
        L = drum_body(case).length_m
        notes.append(f"{d.label} forces, torques and masses are those of its model thickness {W:g} m "
                     + ("(= the drum length: its torques compare directly with DEM's)" if abs(W - L) < 1e-12 else
                        f"(the drum is {L:g} m long: compare the per-unit-width rows)") + ".")
    return notes


def _note_lacey(cr) -> list[str]:
    st = cr.settings
    if not any(e.analysis.lacey is not None for e in cr.available):
        return []
    return [f"Lacey mixing index M = (σ0² − σ²)/(σ0² − σr²) after {B.LACEY_CITATION}: σ0² = p(1 − p), "
            f"σr² = p(1 − p)/n̄, σ² = Σ n_i (φ_i − p)²/Σ n_i the grain-weighted variance of the colour-1 "
            f"fraction φ_i over cubic cells of {st.cell_diameters:g} d50 holding ≥ {st.min_cell_count} grains "
            "(n̄ their mean count, p the overall fraction); the grid is anchored at the middle of the lattice "
            "box, where the colours divide at t = 0, so the unmixed state gives M = 0."]


def _note_froude(cr) -> list[str]:
    return ["Froude number ω²R/g: centrifugal over gravitational acceleration at radius R (the drum wall; "
            "the mixer's blade tip)."]


def _note_bounces(cr) -> list[str]:
    return ["Bounces: the gap z − z_f − 2r of each free sphere above its fixed partner; each flight (samples "
            "with gap > 0) is fitted by a least-squares parabola; its vertex is the apex h_k, its roots give "
            "the contact times; speeds at gap 0 from the nearest velocity samples carried ballistically. "
            "The visco-elastic contact restitutes e_n exactly without gravity, so h_k/h_(k−1) = e_n² up to "
            "gravity acting during the contact: its impulse changes the rebound speed by at most g t_c, "
            "so |h_k/h_(k−1) ÷ e_n² − 1| ≤ 2 g t_c/(e_n v_in); bounces where that bound exceeds "
            f"{100 * CONTACT_SCALE_LIMIT:g} % are flagged and left out of the largest-error figure. e_n of "
            "pair j ≥ 1: the mean-restitution rule of cases.derived.contact_parameters for its material."]


NOTES = {"drum": (_note_torque, _note_drum, _note_lacey, _note_froude),
         "mixer": (_note_torque, _note_lacey, _note_froude),
         "bodies": (_note_torque, _note_lacey),
         "sphere_pair": (_note_lacey, _note_bounces)}
"""Family → the notes of its page after the source, in page order."""


def _notes(cr: BodiesCaseReport) -> list[str]:
    case = cr.case
    notes = []
    if case is None:
        return notes
    rec = case.reference.reconstructed
    notes.append(f"Source: {case.reference.citation}. Measured there: {case.reference.measured}.")
    if rec:
        notes.append("Reconstructed (not given by the source): " + "; ".join(rec) + ".")
    for e in cr.available:
        if e.analysis.result.extra.get("synthetic"):
            notes.append(f"{NAMES[e.solver]} result is SYNTHETIC (compare/synthetic_bodies.py), not a solver run.")
    for note in NOTES[cr.kind]:
        notes += note(cr)
    return notes


def _tables(cr: BodiesCaseReport) -> list[tuple[str, pd.DataFrame]]:
    tables = []
    if cr.case is not None:
        tables.append(("Case summary", bodies_case_frame(cr.case)))
    if cr.available:
        tables.append(("Metrics", metrics_frame(cr)))
        bf = bounce_frame(cr)
        if bf is not None:
            tables.append(("Bounces", bf))
        tables.append(("Provenance", provenance_frame(cr)))
    return tables


def build_bodies_report(cr: BodiesCaseReport, out_dir: Path, progress=None) -> Path:
    """Render figures and write report.html / report.md / fig_*.png / metrics.csv of a bodies case
    into ``out_dir/<folder>/``; returns the report.html path. ``progress(text)``, when given, is
    told each figure (``figure i/n NAME``) and then ``tables and pages``."""
    folder = Path(out_dir) / folder_name(cr.label)
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("fig_*.png"):
        old.unlink()
    cr.folder = folder
    figs = []
    if cr.available:
        todo = []
        for name in KIND_FIGURES[cr.kind]:
            fn, caption = FIGURES[name]
            if name == "torque":
                w = cr.available[0].analysis.window
                caption += f" Filter: {cr.settings.filter.describe()}. Steady window: {w.rule}."
            todo.append((name, fn, caption))
        figs = render_figures(cr, folder, todo, progress)
    if progress is not None:
        progress("tables and pages")
    title = f"granbench report — {cr.label}"
    status = _status_lines(cr)
    notes = _notes(cr)
    tables = _tables(cr)
    if cr.available:
        metrics_csv_frame(cr, UNITS).to_csv(folder / "metrics.csv", index=False)
    desc = cr.case.description if cr.case else ""
    write_pages(folder, title, desc, status, headline(cr), notes, tables, figs, "compare/report_bodies.py")
    cr.figures = {n: (p, c) for n, p, c in figs}
    return folder / "report.html"
