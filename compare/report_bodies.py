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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from granbench.cases.bodies import describe_body, reference_direction, travel, unit  # noqa: E402
from granbench.cases import families  # noqa: E402
from granbench.cases.derived import sphere_mass  # noqa: E402
from granbench.cases.solvers import descriptors, find  # noqa: E402
from granbench.cases.results import body_column  # noqa: E402
from granbench.cases.schema import Case  # noqa: E402

from . import bodies as B  # noqa: E402
from granbench.cases.derived import G  # noqa: E402

from . import signals  # noqa: E402
from .report import (COLORS, NAMES, RUN_PROVENANCE, RUN_PROVENANCE_END, CaseReport, SolverEntry,  # noqa: E402
                     _fmt, _png, _status_lines, folder_name, metrics_csv_frame, mpm_material_row, provenance_rows,
                     render_figures, write_pages)

PAIR_COLORS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")
CONTACT_SCALE_LIMIT = 0.25
"""A bounce whose gravity bound (:func:`_gravity_bound`) exceeds this fraction of e_n² is flagged
and left out of the largest-error figure: gravity acts during every contact, its impulse m g t_c
changes the rebound speed by at most g t_c, so |h_k/h_(k−1) − e_n²| ≤ 2 e_n g t_c / v_in (to first
order in g t_c / v_in); relative to e_n² that is 2 g t_c / (e_n v_in) — 8 % on the first bounce of
the library's sphere_pair (v_in = 0.034 m/s, t_c = 0.1 ms; measured error −1.3 %), growing as the
bounces shrink; beyond 25 % the first-order bound no longer means much."""


# ------------------------------------------------------------------ settings
@dataclass
class BodiesSettings:
    """Every analysis setting of a bodies report (recorded in the provenance table)."""

    filter: signals.FilterSpec = field(default_factory=signals.FilterSpec)
    settle_fraction: float = B.SETTLE_FRACTION
    column_diameters: float = B.COLUMN_DIAMETERS
    central_fraction: float = B.CENTRAL_FRACTION
    cell_diameters: float = B.CELL_DIAMETERS
    min_cell_count: int = B.MIN_CELL_COUNT

    @classmethod
    def of(cls, settings) -> "BodiesSettings":
        """These settings from None, a BodiesSettings, or anything with a ``filter`` (e.g.
        :class:`compare.metrics.Settings`: its FilterSpec is taken, the rest are defaults)."""
        if settings is None:
            return cls()
        if isinstance(settings, cls):
            return settings
        return cls(filter=getattr(settings, "filter", signals.FilterSpec()))


def case_kind(case: Case) -> str:
    """"sphere_pair" | "mixer" | "drum" | "bodies": the case's family (cases/families.py)."""
    return case.family


def drum_body(case):
    return families.drum_body(case)


def lattice_origin(case):
    """The Lacey grid's anchor: the middle of the lattice box (the initial colour boundary lies on a
    cell face there), or None (the grains' bounding box) for other preparations."""
    p = case.preparation
    if p.dem == "lattice" and p.lattice_lo_m is not None:
        return 0.5 * (np.asarray(p.lattice_lo_m, float) + np.asarray(p.lattice_hi_m, float))
    return None


# ------------------------------------------------------------------ analysis of one run
@dataclass
class BodiesAnalysis:
    """One bodies result analysed (definitions: compare/bodies.py)."""

    result: object
    kind: str
    window: B.SteadyWindow
    torques: dict = field(default_factory=dict)     # rotating body name → TorqueAnalysis (drive torque −T·â)
    axial: dict = field(default_factory=dict)       # fixed body with an axis → TorqueAnalysis of T·â
    balance: pd.DataFrame | None = None             # time_s, moment_balance_Nm, offset_m, mass_kg
    repose: pd.DataFrame | None = None              # time_s, angle_deg, columns, in_window
    fits: dict = field(default_factory=dict)        # snapshot index → SurfaceFit
    section_snapshot: int | None = None             # the snapshot drawn in the cross-section
    lacey: pd.DataFrame | None = None               # time_s, lacey (M), cells, n_mean, p
    pairs: list = field(default_factory=list)       # (j, e_n, BounceAnalysis)
    metrics: dict = field(default_factory=dict)


UNITS = {
    "drive_torque_Nm": "N·m", "drive_torque_std_Nm": "N·m", "drive_torque_std_raw_Nm": "N·m",
    "moment_balance_Nm": "N·m", "moment_balance_std_Nm": "N·m", "torque_over_balance": "1",
    "drive_torque_per_length_Nm_m": "N·m/m", "mass_centre_offset_m": "m", "bed_mass_kg": "kg",
    "drive_power_W": "W", "power_over_torque_omega": "1", "repose_deg": "°", "repose_std_deg": "°",
    "repose_snapshots": "1", "froude": "1", "omega_rad_s": "rad/s", "radius_m": "m", "window_start_s": "s",
    "window_end_s": "s", "full_speed_reached": "1", "lacey_start": "1", "lacey_end": "1", "lacey_window": "1",
    "mass_lost_kg": "kg", "points": "1", "reaction_torque_Nm": "N·m", "reaction_over_drive": "1",
    "wall_seconds": "s", "steps": "1", "dt_s": "s", "steps_per_s": "1/s", "cutoff_hz": "Hz",
    "contact_time_s": "s",
}
for _j in range(100):
    UNITS.update({f"pair{_j}_e_n": "1", f"pair{_j}_e_n2": "1", f"pair{_j}_bounces": "1", f"pair{_j}_h0_m": "m",
                  f"pair{_j}_ratio_first": "1", f"pair{_j}_ratio_first_error_pct": "%",
                  f"pair{_j}_ratio_error_max_pct": "%", f"pair{_j}_velocity_ratio_first": "1",
                  f"pair{_j}_velocity_ratio_error_pct": "%", f"pair{_j}_contact_duration_s": "s",
                  f"pair{_j}_bounces_compared": "1"})


def _snap_times(r) -> np.ndarray:
    return np.array([s.time_s for s in r.snapshots])


def analyse_bodies_run(result, settings: BodiesSettings | None = None) -> BodiesAnalysis:
    """Every measure of one bodies result (compare/bodies.py), with the settings recorded."""
    st = BodiesSettings.of(settings)
    case = result.case
    kind = case_kind(case)
    ts = result.timeseries
    t = np.asarray(ts["time_s"], float)
    win = B.case_steady_window(case, float(t[-1]), float(t[0]), st.settle_fraction)
    an = BodiesAnalysis(result=result, kind=kind, window=win)
    m = an.metrics
    a = result.attrs
    wall = float(a.get("wall_seconds", math.nan))
    steps = int(a.get("steps", 0))
    m.update({"case": a.get("case_label", case.label), "solver": result.solver, "path": str(result.path),
              "solver_version": a.get("solver_version", ""), "completed": bool(a.get("completed")),
              "wall_seconds": wall, "steps": steps, "dt_s": float(a.get("dt_s", math.nan)),
              "steps_per_s": steps / wall if wall and wall > 0 else math.nan,
              "points": len(result.snapshots[0]["mass_kg"]) if result.snapshots else 0,
              "mass_lost_kg": float(ts["mass_lost_kg"][-1]) if "mass_lost_kg" in ts else math.nan,
              "window_start_s": win.t_start, "window_end_s": win.t_end, "full_speed_reached": win.full_speed})
    d50 = case.material.d50_m
    g_vec = case.geometry.gravity
    # ---- torques: every rotating body's drive torque; fixed bodies with an axis: their axial torque
    for b in case.bodies:
        key = body_column(b.name, "torque_Nm")
        if key not in ts:
            continue
        if b.motion == "rotation":
            tt, D = B.drive_torque_series(result, b)
            an.torques[b.name] = B.analyse_torque(tt, D, win, st.filter)
        elif b.axis is not None:
            an.axial[b.name] = B.analyse_torque(t, B.axial_torque(ts[key], b.axis), win, st.filter)
    drive = next((b for b in case.bodies if b.name in an.torques), None)
    if drive is not None:
        ta = an.torques[drive.name]
        m.update(ta.summary())
        m["cutoff_hz"], m["filter"] = ta.cutoff_hz, ta.filter
        w = float(drive.angular_velocity_rad_s)
        m["omega_rad_s"] = w
        m["radius_m"] = float(drive.radius_m) if drive.radius_m else math.nan
        m["froude"] = B.froude(w, drive.radius_m) if drive.radius_m else math.nan
        pk = body_column(drive.name, "power_W")
        if pk in ts:
            sel = win.contains(t)
            pw = float(np.mean(np.asarray(ts[pk], float)[sel])) if sel.any() else math.nan
            m["drive_power_W"] = pw
            m["power_over_torque_omega"] = pw / (w * ta.mean) if w * ta.mean else math.nan
        m["drive_torque_per_length_Nm_m"] = ta.mean / result.channel_width_m
        for name, ax in an.axial.items():
            m["reaction_torque_Nm"] = ax.mean
            m["reaction_over_drive"] = ax.mean / ta.mean if ta.mean else math.nan
            m["reaction_body"] = name
            break
    # ---- drum: moment balance and angle of repose from the snapshots
    snaps = result.snapshots
    times = _snap_times(result)
    if kind == "drum" and snaps:
        drum = drum_body(case)
        c = np.asarray(drum.centre, float)
        rows, rep = [], []
        for i, s in enumerate(snaps):
            pos, mass = s["position_m"], s["mass_kg"]
            rows.append({"time_s": s.time_s, "moment_balance_Nm": B.moment_balance_torque(pos, mass, c, drum.axis, g_vec),
                         "offset_m": B.mass_centre_offset(pos, mass, c, drum.axis), "mass_kg": float(mass.sum())})
            rad = s.fields.get("radius_m")
            fit = B.repose_angle(pos, c, drum.axis, st.column_diameters * d50, rad, st.central_fraction)
            an.fits[i] = fit
            rep.append({"time_s": s.time_s, "angle_deg": fit.angle_deg, "columns": fit.columns})
        an.balance = pd.DataFrame(rows)
        an.repose = pd.DataFrame(rep)
        inw = win.contains(times)
        an.repose["in_window"] = inw
        mb = an.balance[inw]
        rp = an.repose[inw & np.isfinite(an.repose.angle_deg)]
        m["moment_balance_Nm"] = float(mb.moment_balance_Nm.mean()) if len(mb) else math.nan
        m["moment_balance_std_Nm"] = float(mb.moment_balance_Nm.std(ddof=0)) if len(mb) else math.nan
        m["mass_centre_offset_m"] = float(mb.offset_m.mean()) if len(mb) else math.nan
        m["bed_mass_kg"] = float(an.balance.mass_kg.iloc[-1])
        m["torque_over_balance"] = (m.get("drive_torque_Nm", math.nan) / m["moment_balance_Nm"]
                                    if m["moment_balance_Nm"] else math.nan)
        m["repose_deg"] = float(rp.angle_deg.mean()) if len(rp) else math.nan
        m["repose_std_deg"] = float(rp.angle_deg.std(ddof=0)) if len(rp) else math.nan
        m["repose_snapshots"] = int(len(rp))
        idx = np.nonzero(inw)[0]
        an.section_snapshot = int(idx[-1]) if len(idx) else len(snaps) - 1
    # ---- Lacey mixing index over time (lattice cases with colours)
    if snaps and "colour" in snaps[0].fields and (snaps[0]["colour"] >= 0).any():
        origin = lattice_origin(case)
        rows = []
        for s in snaps:
            lc = B.lacey_index(s["position_m"], s["colour"], st.cell_diameters * d50, st.min_cell_count, origin)
            rows.append({"time_s": s.time_s, "lacey": lc.index, "cells": lc.cells, "n_mean": lc.n_mean, "p": lc.p})
        an.lacey = pd.DataFrame(rows)
        t_start = drive.start_time_s if drive is not None else 0.0
        before = an.lacey[an.lacey.time_s <= t_start + 1e-12]
        m["lacey_start"] = float(before["lacey"].iloc[-1]) if len(before) else float(an.lacey["lacey"].iloc[0])
        m["lacey_end"] = float(an.lacey["lacey"].iloc[-1])
        inw = win.contains(an.lacey.time_s.to_numpy())
        m["lacey_window"] = float(an.lacey["lacey"][inw].mean()) if inw.any() else math.nan
    # ---- sphere pairs
    if kind == "sphere_pair" and "tracked_position_m" in ts:
        tp = np.asarray(ts["tracked_position_m"], float)
        tv = np.asarray(ts["tracked_velocity_m_s"], float) if "tracked_velocity_m_s" in ts else None
        t_c = case.contact.contact_time_s
        m["contact_time_s"] = t_c if t_c is not None else math.nan
        for j in range(tp.shape[1]):
            e = B.pair_restitution(case, j)
            ba = B.bounce_analysis(t, B.pair_gap(case, tp, j), None if tv is None else tv[:, j, 2],
                                   -float(g_vec[2]))
            an.pairs.append((j, e, ba))
            m.update(_pair_metrics(j, e, ba, t_c))
    return an


def _gravity_bound(b: B.Bounce, e, t_c) -> float:
    """2 g t_c / (e_n v_in): the bound on |h_k/h_(k−1) ÷ e_n² − 1| that gravity during the contact
    allows (1); t_c the case's contact time (else the measured duration)."""
    tc = t_c if t_c is not None else b.duration
    return 2.0 * G * tc / (e * b.v_in) if b.v_in > 0 and e > 0 else math.nan


def _pair_metrics(j, e, ba: B.BounceAnalysis, t_c) -> dict:
    p = f"pair{j}_"
    out = {p + "e_n": e, p + "e_n2": e * e, p + "bounces": len(ba.bounces), p + "h0_m": ba.h0}
    if ba.bounces:
        b1 = ba.bounces[0]
        out[p + "ratio_first"] = b1.ratio
        out[p + "ratio_first_error_pct"] = 100 * (b1.ratio - e * e) / (e * e)
        out[p + "velocity_ratio_first"] = b1.velocity_ratio
        out[p + "velocity_ratio_error_pct"] = 100 * (b1.velocity_ratio - e) / e
        ok = [b for b in ba.bounces if _gravity_bound(b, e, t_c) < CONTACT_SCALE_LIMIT]
        out[p + "bounces_compared"] = len(ok)
        out[p + "ratio_error_max_pct"] = max((abs(100 * (b.ratio - e * e) / (e * e)) for b in ok), default=math.nan)
        out[p + "contact_duration_s"] = float(np.mean([b.duration for b in ba.bounces]))
    return out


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


# ------------------------------------------------------------------ key figures / index
def key_figures(cr: BodiesCaseReport) -> dict:
    keys = {"drum": ("drive_torque_Nm", "drive_torque_std_Nm", "moment_balance_Nm", "repose_deg", "repose_std_deg",
                     "froude"),
            "mixer": ("drive_torque_Nm", "drive_torque_std_Nm", "reaction_torque_Nm", "lacey_start", "lacey_end",
                      "froude"),
            "bodies": ("drive_torque_Nm", "drive_torque_std_Nm")}
    out = {}
    for e in cr.available:
        m = e.analysis.metrics
        if cr.kind == "sphere_pair":
            out[e.solver] = {k: v for k, v in m.items() if k.startswith("pair")}
        else:
            out[e.solver] = {k: m.get(k, math.nan) for k in keys.get(cr.kind, keys["bodies"])}
    return out


def _g(v, spec=".3g") -> str:
    return format(v, spec) if isinstance(v, (int, float, np.floating)) and math.isfinite(v) else "—"


def _pm(mean, std, spec=".3g") -> str:
    """"mean ± std" (std below 1e-9 of the mean shown as 0: round-off, not scatter)."""
    if isinstance(std, (int, float, np.floating)) and math.isfinite(std) and isinstance(mean, (int, float, np.floating)) \
            and math.isfinite(mean) and abs(std) <= 1e-9 * abs(mean):
        std = 0.0
    return f"{_g(mean, spec)} ± {_g(std, '.2g')}"


def index_cells(cr: BodiesCaseReport) -> dict:
    out = {}
    kf = key_figures(cr)
    for s, e in cr.entries.items():
        if e.analysis is None:
            out[s] = e.status
            continue
        k = kf.get(s, {})
        if cr.kind == "drum":
            txt = (f"drive torque {_pm(k['drive_torque_Nm'], k['drive_torque_std_Nm'])} N·m "
                   f"(moment balance {_g(k['moment_balance_Nm'])} N·m); angle of repose "
                   f"{_pm(k['repose_deg'], k['repose_std_deg'])}°; Fr {_g(k['froude'])}")
        elif cr.kind == "mixer":
            txt = (f"blade drive torque {_pm(k['drive_torque_Nm'], k['drive_torque_std_Nm'])} N·m; "
                   f"Lacey index {_g(k['lacey_start'], '.2f')} → {_g(k['lacey_end'], '.2f')}")
        elif cr.kind == "sphere_pair":
            parts = []
            for j, en, ba in e.analysis.pairs:
                r1 = k.get(f"pair{j}_ratio_first", math.nan)
                parts.append(f"pair {j}: h1/h0 {_g(r1, '.4g')} vs e_n² {en * en:.4g} "
                             f"({_g(k.get(f'pair{j}_ratio_first_error_pct', math.nan), '+.2g')} %)")
            txt = "; ".join(parts)
        else:
            txt = f"drive torque {_g(k.get('drive_torque_Nm', math.nan))} N·m"
        out[s] = txt + (" (stale)" if e.warning else "")
    return out


# ------------------------------------------------------------------ figures
def _rotating(case):
    return [b for b in case.bodies if b.motion == "rotation"]


def fig_torque(cr: BodiesCaseReport) -> bytes | None:
    av = [e for e in cr.available if e.analysis.torques]
    if not av:
        return None
    case = cr.case
    fig, ax = plt.subplots(figsize=(11, 4.8))
    tops, lows, raw_max = [], [0.0], 0.0
    for e in av:
        an, c, n = e.analysis, COLORS[e.solver], NAMES[e.solver]
        for k, (name, ta) in enumerate(an.torques.items()):
            ls = "-" if k == 0 else "-."
            ax.plot(ta.t, ta.raw, color=c, lw=0.5, alpha=0.3, ls=ls, label=f"{n} {name}: raw")
            ax.plot(ta.t, ta.filtered, color=c, lw=2.0, ls=ls,
                    label=f"{n} {name}: filtered; steady mean {_pm(ta.mean, ta.std)} N·m")
            ax.hlines(ta.mean, ta.window.t_start, ta.window.t_end, colors="k", linestyles=":", lw=1.5)
            tops.append(float(np.nanmax(ta.filtered)))
            lows.append(float(np.nanmin(ta.filtered)))
            raw_max = max(raw_max, float(np.nanmax(ta.raw)))
        for name, ta in an.axial.items():
            ax.plot(ta.t, ta.filtered, color=c, lw=1.3, ls="--",
                    label=f"{n} {name} (fixed): grains' torque on it about its axis T·â, filtered; "
                          f"steady {ta.mean:.3g} N·m")
            tops.append(float(np.nanmax(ta.filtered)))
        if an.balance is not None:
            mb = an.metrics.get("moment_balance_Nm", math.nan)
            ax.plot(an.balance.time_s, an.balance.moment_balance_Nm, "o", mfc="none", color=c, ms=4,
                    label=f"{n} moment balance −M g (x_cm − x_c) per snapshot; steady "
                          f"{_pm(mb, an.metrics.get('moment_balance_std_Nm', math.nan))} N·m")
            tops.append(float(np.nanmax(an.balance.moment_balance_Nm)))
    w = av[0].analysis.window
    ax.axvspan(w.t_start, w.t_end, color="0.92", zorder=0, label=f"steady window {w.t_start:.3g}–{w.t_end:.3g} s")
    for b in _rotating(case):
        ax.axvline(b.start_time_s, color="0.4", ls="-.", lw=0.8)
        ax.axvline(b.start_time_s + b.ramp_time_s, color="0.4", ls="-.", lw=0.8)
        ax.text(b.start_time_s, 1.0, " start", transform=ax.get_xaxis_transform(), fontsize=9, va="top", color="0.3")
        ax.text(b.start_time_s + b.ramp_time_s, 0.93, " full speed", transform=ax.get_xaxis_transform(), fontsize=9,
                va="top", color="0.3")
    top = 1.3 * max([t for t in tops if math.isfinite(t)] or [1.0])
    low = min(lows)
    low = 1.3 * low if low < 0 else -0.05 * top
    ax.set_ylim(low, top)
    clipped = raw_max > top
    names = ", ".join(av[0].analysis.torques)
    ta0 = next(iter(av[0].analysis.torques.values()))
    ax.set_title(f"{cr.label}: drive torque −T·â of the {names} (what the motor supplies)"
                 + (f" — raw clipped (raw max {raw_max:.3g} N·m)" if clipped else "") + f"\n{ta0.filter}; "
                 f"steady window: {w.rule}", fontsize=9)
    ax.set_xlabel("time since release t (s)")
    ax.set_ylabel("torque about the axis (N·m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.tight_layout()
    return _png(fig)


def fig_repose(cr: BodiesCaseReport) -> bytes | None:
    av = [e for e in cr.available if e.analysis.repose is not None]
    if not av:
        return None
    case = cr.case
    drum = drum_body(case)
    R = float(drum.radius_m)
    fig, axes = plt.subplots(1, len(av) + 1, figsize=(5.0 * len(av) + 5.5, 4.8), layout="constrained",
                             gridspec_kw={"width_ratios": [1] * len(av) + [1.1]})
    axt = axes[-1]
    sc = None
    vmax = 0.0
    for e in av:
        s = e.analysis.result.snapshots[e.analysis.section_snapshot]
        vmax = max(vmax, float(np.percentile(np.linalg.norm(s["velocity_m_s"], axis=1), 99)))
    vmax = vmax or 1.0
    for i, (ax, e) in enumerate(zip(axes[:-1], av)):
        an, n = e.analysis, NAMES[e.solver]
        k = an.section_snapshot
        s = an.result.snapshots[k]
        fit = an.fits[k]
        h, v = B.section_coordinates(s["position_m"], drum.centre, drum.axis)
        sp = np.linalg.norm(s["velocity_m_s"], axis=1)
        th = np.linspace(0, 2 * np.pi, 200)
        ax.plot(R * np.cos(th) * 1e3, R * np.sin(th) * 1e3, color="k", lw=1.5)
        ax.plot([0], [0], "+", color="k", ms=8)
        d = find(e.solver)
        size = 6 if d is not None and d.kind == "discrete" else 4   # grains a little larger than material points
        sc = ax.scatter(h * 1e3, v * 1e3, c=sp, s=size, cmap="viridis", vmin=0, vmax=vmax, linewidths=0, rasterized=True)
        if math.isfinite(fit.angle_deg):
            ax.plot(fit.surface_h * 1e3, fit.surface_v * 1e3, "+", color="tab:orange", ms=6,
                    label="surface: highest top per column")
            hs = np.array([fit.surface_h.min(), fit.surface_h.max()])
            ax.plot(hs * 1e3, fit.line(hs) * 1e3, "--", color="tab:red", lw=1)
            hc = np.array([fit.h_lo, fit.h_hi])
            ax.plot(hc * 1e3, fit.line(hc) * 1e3, "-", color="tab:red", lw=2.5,
                    label=f"fit over the central part: {fit.angle_deg:.1f}°")
        ax.set_aspect("equal")
        ax.set_xlim(-1.05 * R * 1e3, 1.05 * R * 1e3)
        ax.set_ylim(-1.05 * R * 1e3, 1.05 * R * 1e3)
        ax.set_xlabel("x − x_axis (mm)")
        if i == 0:
            ax.set_ylabel("z − z_axis (mm)")
        ax.set_title(f"{n}: cross-section at t = {s.time_s:.2f} s\n(all points along the axis projected)", fontsize=9)
        ax.legend(fontsize=9, loc="upper right")
        ax.grid(alpha=0.2)
    if sc is not None:
        cb = fig.colorbar(sc, ax=axes[len(av) - 1], shrink=0.75, pad=0.02)
        cb.set_label("speed |v| (m/s)")
    w = av[0].analysis.window
    axt.axvspan(w.t_start, w.t_end, color="0.92", zorder=0, label="steady window")
    for e in av:
        rp, c, n = e.analysis.repose, COLORS[e.solver], NAMES[e.solver]
        m = e.analysis.metrics
        axt.plot(rp.time_s, rp.angle_deg, "o-", color=c, ms=3, lw=1,
                 label=f"{n}: {_pm(m['repose_deg'], m['repose_std_deg'])}° in the window")
        axt.hlines(m["repose_deg"], w.t_start, w.t_end, colors=c, linestyles=":", lw=2)
    axt.set_xlabel("time since release t (s)")
    axt.set_ylabel("dynamic angle of repose (°)")
    axt.set_title("angle of the fitted surface over time", fontsize=9)
    axt.grid(alpha=0.3)
    axt.legend(fontsize=9, loc="lower right")
    axt.set_ylim(bottom=0)
    return _png(fig)


def fig_mixing(cr: BodiesCaseReport) -> bytes | None:
    av = [e for e in cr.available if e.analysis.lacey is not None]
    if not av:
        return None
    st = cr.settings
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for e in av:
        lc, c, n = e.analysis.lacey, COLORS[e.solver], NAMES[e.solver]
        m = e.analysis.metrics
        ax.plot(lc.time_s, lc["lacey"], "o-", color=c, ms=3, lw=1.5,
                label=f"{n}: {m['lacey_start']:.2f} at the start of the motion → {m['lacey_end']:.2f} at the end")
    for b in _rotating(cr.case):
        ax.axvline(b.start_time_s, color="0.4", ls="-.", lw=0.8)
        ax.text(b.start_time_s, 0.02, f" {b.name} start", fontsize=9, color="0.3", transform=ax.get_xaxis_transform())
    ax.axhline(0, color="0.5", lw=0.8)
    ax.axhline(1, color="0.5", lw=0.8, ls="--")
    ax.text(ax.get_xlim()[0], 1.01, " random mixture (M = 1)", fontsize=9, color="0.3", va="bottom")
    ax.set_ylim(-0.1, 1.15)
    ax.set_xlabel("time since release t (s)")
    ax.set_ylabel("Lacey mixing index M (1)")
    d50 = cr.case.material.d50_m
    ax.set_title(f"{cr.label}: Lacey mixing index of the two colours, M = (σ0² − σ²)/(σ0² − σr²)\n"
                 f"cubic cells {st.cell_diameters:g} d50 = {st.cell_diameters * d50 * 1e3:.3g} mm holding ≥ "
                 f"{st.min_cell_count} grains, grid anchored at the lattice box's middle", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, loc="center right")
    fig.tight_layout()
    return _png(fig)


def fig_topview(cr: BodiesCaseReport) -> bytes | None:
    e = next((e for e in cr.available if e.analysis.result.snapshots and "colour" in
              e.analysis.result.snapshots[0].fields), None)
    if e is None or cr.kind != "mixer":
        return None
    case = cr.case
    r = e.analysis.result
    blades = next(b for b in case.bodies if b.kind == "blades")
    vessel = next((b for b in case.bodies if b.kind == "cylinder"), None)
    times = _snap_times(r)
    k0 = int(np.nonzero(times <= blades.start_time_s + 1e-12)[0][-1]) if (times <= blades.start_time_s + 1e-12).any() else 0
    picks = [k0, len(times) - 1]
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    a = unit(blades.axis)
    e1 = reference_direction(a)
    e2 = np.cross(a, e1)
    for ax, k in zip(axes, picks):
        s = r.snapshots[k]
        p, col = s["position_m"], s["colour"]
        o = np.argsort(p[:, 2])
        cmap = {0: "tab:purple", 1: "tab:orange", -1: "0.7"}
        ax.scatter(p[o, 0] * 1e3, p[o, 1] * 1e3, c=[cmap[int(x)] for x in col[o]], s=10, linewidths=0, rasterized=True)
        if vessel is not None:
            th = np.linspace(0, 2 * np.pi, 200)
            ax.plot(vessel.radius_m * np.cos(th) * 1e3, vessel.radius_m * np.sin(th) * 1e3, color="k", lw=1.5)
        turn = blades.angular_velocity_rad_s * travel(s.time_s, blades.start_time_s, blades.ramp_time_s)
        c0 = np.asarray(blades.point_m, float)
        for j in range(blades.count):
            phi = math.radians(blades.phase_deg) + 2 * math.pi * j / blades.count + turn
            d = math.cos(phi) * e1 + math.sin(phi) * e2
            p0, p1 = c0 + blades.hub_radius_m * d, c0 + blades.radius_m * d
            ax.plot([p0[0] * 1e3, p1[0] * 1e3], [p0[1] * 1e3, p1[1] * 1e3], color="k", lw=3)
        lc = e.analysis.lacey
        mi = float(lc["lacey"].iloc[k]) if lc is not None else math.nan
        ax.set_title(f"t = {s.time_s:.2f} s: Lacey M = {mi:.2f}", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    axes[0].scatter([], [], c="tab:purple", label="colour 0 (x < 0 at t = 0)")
    axes[0].scatter([], [], c="tab:orange", label="colour 1 (x > 0 at t = 0)")
    axes[0].legend(fontsize=9, loc="lower left")
    fig.suptitle(f"{cr.label}: top view of the {NAMES[e.solver]} grains (seen from above, all heights) and the "
                 f"blades' position", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def fig_bounce(cr: BodiesCaseReport) -> bytes | None:
    e = next((e for e in cr.available if e.analysis.pairs), None)
    if e is None:
        return None
    an = e.analysis
    ts = an.result.timeseries
    tv = ts.get("tracked_velocity_m_s")
    fig = plt.figure(figsize=(12, 6.2))
    gs = fig.add_gridspec(2, 2, width_ratios=[2.2, 1])
    axz, axv, axr = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[:, 1])
    axv.sharex(axz)
    t_c = cr.case.contact.contact_time_s
    t_stop = 0.0
    for j, en, ba in an.pairs:
        c = PAIR_COLORS[j % len(PAIR_COLORS)]
        axz.plot(ba.t * 1e3, ba.gap * 1e6, color=c, lw=1.2, label=f"pair {j} (e_n = {en:.3g}): gap")
        ap = np.array([f.apex_t for f in ba.flights]) * 1e3
        axz.plot(ap, ba.apexes * 1e6, "v", color=c, ms=5,
                 label=f"pair {j}: apexes h_k (parabola fits)")
        kk = np.arange(len(ba.flights))
        axz.plot(ap, ba.h0 * en ** (2 * kk) * 1e6, "_", color="k", ms=12, mew=1.5,
                 label="e_n^(2k) h_0" if j == 0 else None)
        if tv is not None:
            axv.plot(ba.t * 1e3, tv[:, j, 2], color=c, lw=1.0, label=f"pair {j}")
        ks = [b.k for b in ba.bounces]
        e2 = en * en
        axr.plot(ks, [100 * (b.ratio / e2 - 1) for b in ba.bounces], "o-", color=c,
                 label=f"pair {j}: h_k/h_(k−1) ÷ e_n² − 1 (e_n² = {e2:.4g})")
        axr.plot(ks, [100 * (b.velocity_ratio ** 2 / e2 - 1) for b in ba.bounces], "x", color=c, ms=6,
                 label=f"pair {j}: (v_out/v_in)² ÷ e_n² − 1")
        bound = np.array([100 * _gravity_bound(b, en, t_c) for b in ba.bounces])
        axr.plot(ks, bound, ":", color=c, lw=1.2, label=f"pair {j}: ± the gravity bound 2 g t_c/(e_n v_in)")
        axr.plot(ks, -bound, ":", color=c, lw=1.2)
        if ba.flights:
            t_stop = max(t_stop, ba.flights[-1].roots()[1])
    axz.axhline(0, color="0.4", lw=0.8)
    axz.set_ylabel("gap z − z_f − 2r (µm)")
    if math.isfinite(t_stop) and t_stop > 0:
        axz.set_xlim(-0.02 * t_stop * 1e3, min(1.2 * t_stop, float(an.result.time_s[-1])) * 1e3)
    axz.set_title(f"{cr.label}: free sphere over its fixed partner ({NAMES[e.solver]})", fontsize=9)
    axz.legend(fontsize=9, loc="upper right", ncol=2)
    axz.grid(alpha=0.3)
    axv.axhline(0, color="0.4", lw=0.8)
    axv.set_xlabel("time since release t (ms)")
    axv.set_ylabel("vertical velocity v_z (m/s)")
    axv.grid(alpha=0.3)
    if tv is not None:
        axv.legend(fontsize=9, loc="upper right")
    axr.axhline(0, color="k", lw=1)
    axr.set_xlabel("bounce k")
    axr.set_ylabel("relative deviation from e_n² (%)")
    axr.set_title("rebound ratio against e_n², per bounce\n(dotted: ± the bound from gravity during the contact)",
                  fontsize=9)
    axr.grid(alpha=0.3)
    # below its panel: inside, it was wider than the panel and hid the gravity bounds (issue 30 item 3)
    axr.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=1)
    fig.tight_layout()
    return _png(fig)


FIGURES = {
    "torque": (fig_torque, "Drive torque −T·â that the motor supplies to keep the prescribed rotation (T: the "
               "grains' torque on the body about its axis): raw (thin) and low-pass filtered (thick); the dotted "
               "line is the steady mean over the shaded steady window; circles: the moment balance −M g (x_cm − "
               "x_c) of each snapshot (drum); dashed: the torque on a fixed body about its axis (mixer: the "
               "vessel's reaction)."),
    "repose": (fig_repose, "Cross-section of the bed (all points projected onto the plane normal to the axis, "
               "coloured by speed) with the free surface (highest grain top z + r per column of 2 d50; MPM: "
               "the highest material point) and the least-squares line over its central part; right: the "
               "fitted angle over time."),
    "mixing": (fig_mixing, "Lacey mixing index of the two colours over time (0: segregated, 1: random)."),
    "topview": (fig_topview, "Top view of the grains coloured by their colour at the start of stirring and "
                "at the end, with the blades where the prescribed rotation puts them."),
    "bounce": (fig_bounce, "Free sphere above its fixed partner: gap and vertical velocity over time, apex "
               "heights from a parabola fit per flight (▼) against e_n^(2k) h_0 (black ticks); right: the relative "
               "deviation of the ratio of consecutive apex heights (●) and of the squared speed ratio (×) from "
               "e_n², per bounce, with ± the bound 2 g t_c/(e_n v_in) (dotted) that gravity acting during the "
               "contact allows."),
}
KIND_FIGURES = {"drum": ("torque", "repose", "mixing"), "mixer": ("torque", "mixing", "topview"),
                "sphere_pair": ("bounce",), "bodies": ("torque", "mixing")}


# ------------------------------------------------------------------ tables
def bodies_case_frame(case: Case) -> pd.DataFrame:
    """The case summary of a bodies case (angles in degrees as the case file gives them)."""
    g, m, c, k, p = case.geometry, case.material, case.contact, case.continuum, case.preparation
    rows = [("frame", f"lab frame, z up, gravity {tuple(float(x) for x in np.round(g.gravity, 4))}", "m/s²"),
            ("domain box (grains outside are removed)", f"{tuple(g.domain_lo_m)} – {tuple(g.domain_hi_m)}", "m")]
    for b in case.bodies:
        rows.append((f"body {b.name}", describe_body(b), ""))
    rows += [("grain density ρs", m.grain_density_kg_m3, "kg/m³"),
             ("d50 (d_min – d_max)", f"{m.d50_m * 1e3:g} ({m.d_min_m * 1e3:g} – {m.d_max_m * 1e3:g})", "mm")]
    try:
        from granbench.cases.bodies import sample
        n = len(sample(case).pos)
        rows += [("grains at t = 0 (DEM)", n, "1"),
                 ("grain mass in all", n * sphere_mass(m.d50_m, m.grain_density_kg_m3), "kg")]
    except Exception:  # noqa: BLE001 — a summary row never breaks a report
        pass
    if c.form == "visco-elastic":
        rows.append(("DEM contact (visco-elastic)", f"t_c {c.contact_time_s:g} s, e_n {c.restitution_normal:g}, "
                     f"e_t {c.restitution_tangential:g}, φ {c.friction_angle_deg:g}°", ""))
    else:
        rows.append(("DEM contact (stiffness)", f"kn {c.kn_N_m:g} N/m, ks {c.ks_N_m:g} N/m, β {c.damping_ratio:g}, "
                     f"φ {c.friction_angle_deg:g}°", ""))
    for gm in case.grain_materials:
        rows.append((f"grain material {gm.name}", f"e_n {gm.restitution_normal:g}, e_t {gm.restitution_tangential:g}, "
                     f"φ {gm.friction_angle_deg:g}°", ""))
    if k is not None:
        rows.append(mpm_material_row(k))
    if p.dem == "lattice":
        rows.append(("preparation", f"hexagonal lattice in {tuple(p.lattice_lo_m)} – {tuple(p.lattice_hi_m)} m, gap "
                     f"{p.lattice_gap_m * 1e3:g} mm, released at t = 0; colours by {p.colour_axis}", ""))
    elif p.dem == "sphere_pairs":
        rows.append(("preparation", f"{p.pairs} pair(s) of a fixed and a free sphere, drop gap "
                     f"{p.drop_height_m * 1e6:g} µm" + (f", spacing {p.pair_spacing_m:g} m" if p.pairs > 1 else ""), ""))
    for b in case.bodies:
        if b.motion == "rotation" and b.radius_m:
            rows.append((f"Froude number ω²R/g ({b.name})", B.froude(b.angular_velocity_rad_s, b.radius_m), "1"))
    rows += [("simulated time", case.run.end_time_s, "s"),
             ("output every (time series / snapshots)", f"{case.output.timeseries_interval_s:g} / "
              f"{case.output.snapshot_interval_s:g}", "s"),
             ("solvers of the case", ", ".join(case.run.solvers) + (f" ({case.run.solver_notes})"
                                                                    if case.run.solver_notes else ""), "")]
    return pd.DataFrame([{"quantity": a, "value": _fmt(b), "unit": u} for a, b, u in rows])


def _metric_rows(cr: BodiesCaseReport) -> list[tuple[str, str]]:
    case = cr.case
    kind = cr.kind
    rot = [b.name for b in _rotating(case)]
    drv = rot[0] if rot else "body"
    torque = [("drive_torque_Nm", f"steady drive torque −T·â of the {drv} (filtered, window mean)"),
              ("drive_torque_std_Nm", "its standard deviation over the window (filtered)"),
              ("drive_torque_std_raw_Nm", "standard deviation of the raw torque over the window"),
              ("drive_torque_per_length_Nm_m", "drive torque per unit model width (÷ channel width)"),
              ("drive_power_W", f"power the {drv} gives the grains (window mean)"),
              ("power_over_torque_omega", "power / (ω × drive torque), 1 expected"),
              ("window_start_s", "steady window from"), ("window_end_s", "steady window to"),
              ("full_speed_reached", "full speed reached before the end")]
    if kind == "drum":
        return torque[:4] + [
            ("moment_balance_Nm", "moment balance −M g (x_cm − x_c) (window snapshots, mean)"),
            ("moment_balance_std_Nm", "its standard deviation over the snapshots"),
            ("torque_over_balance", "drive torque / moment balance, 1 expected"),
            ("mass_centre_offset_m", "bed mass-centre offset x_cm − x_c (window mean)"),
            ("bed_mass_kg", "bed mass in the model (last snapshot)"),
            ("repose_deg", "dynamic angle of repose (window mean)"),
            ("repose_std_deg", "its standard deviation over the snapshots"),
            ("repose_snapshots", "snapshots in the window"), ("froude", "Froude number ω²R/g"),
            ("omega_rad_s", "angular velocity ω"), ("radius_m", "drum radius R")] + torque[4:] + [
            ("lacey_end", "Lacey mixing index at the end"), ("mass_lost_kg", "mass lost from the domain"),
            ("points", "points (DEM grains / MPM material points)")]
    if kind == "mixer":
        return torque[:3] + [
            ("reaction_torque_Nm", "torque on the fixed vessel about its axis T·â (window mean)"),
            ("reaction_over_drive", "vessel torque / blade drive torque, 1 in a steady state")] + torque[4:6] + [
            ("lacey_start", "Lacey mixing index when the blades start"),
            ("lacey_window", "Lacey mixing index, steady-window mean"), ("lacey_end", "Lacey mixing index at the end"),
            ("froude", "Froude number ω²R/g at the blade tip"), ("omega_rad_s", "angular velocity ω"),
            ("radius_m", "blade tip radius R")] + torque[6:] + [
            ("mass_lost_kg", "mass lost from the domain"), ("points", "grains")]
    if kind == "sphere_pair":
        rows = [("contact_time_s", "contact duration t_c of the case")]
        for j in range(case.preparation.pairs):
            rows += [(f"pair{j}_e_n", f"pair {j}: e_n of its contact"), (f"pair{j}_e_n2", f"pair {j}: e_n²"),
                     (f"pair{j}_bounces", f"pair {j}: bounces measured"),
                     (f"pair{j}_h0_m", f"pair {j}: drop height h_0 (first apex)"),
                     (f"pair{j}_ratio_first", f"pair {j}: first rebound ratio h_1/h_0"),
                     (f"pair{j}_ratio_first_error_pct", f"pair {j}: its error against e_n²"),
                     (f"pair{j}_bounces_compared", f"pair {j}: bounces whose gravity bound is < "
                                                   f"{100 * CONTACT_SCALE_LIMIT:g} % of e_n²"),
                     (f"pair{j}_ratio_error_max_pct", f"pair {j}: largest |error| of h_k/h_(k−1) over those"),
                     (f"pair{j}_velocity_ratio_first", f"pair {j}: first speed ratio v_out/v_in"),
                     (f"pair{j}_velocity_ratio_error_pct", f"pair {j}: its error against e_n"),
                     (f"pair{j}_contact_duration_s", f"pair {j}: mean contact duration (from the flights' roots)")]
        return rows
    return torque + [("mass_lost_kg", "mass lost from the domain"), ("points", "points")]


REL_DIFF = {"drive_torque_Nm", "moment_balance_Nm", "repose_deg", "drive_torque_per_length_Nm_m", "drive_power_W",
            "bed_mass_kg", "mass_centre_offset_m"}


def metrics_frame(cr: BodiesCaseReport) -> pd.DataFrame:
    rows = []
    own = list(descriptors())
    have = [s for s in own if cr.entries.get(s) is not None and cr.entries[s].analysis is not None]
    ref = have[0] if have else None     # the first registered solver with a result (DEM): the reference
    for key, name in _metric_rows(cr):
        row = {"quantity": name, "unit": UNITS.get(key, "")}
        for s in own:
            e = cr.entries.get(s)
            row[NAMES[s]] = _fmt(e.analysis.metrics.get(key, math.nan)) if e and e.analysis else "—"
        for s in have[1:]:
            a, b = (cr.entries[x].analysis.metrics.get(key, math.nan) for x in (ref, s))
            row[f"({NAMES[s]} − {NAMES[ref]})/|{NAMES[ref]}|"] = _fmt((b - a) / abs(a)) if key in REL_DIFF \
                and isinstance(a, float) and a and math.isfinite(a) else "—"
        rows.append(row)
    return pd.DataFrame(rows)


def bounce_frame(cr: BodiesCaseReport) -> pd.DataFrame | None:
    e = next((e for e in cr.available if e.analysis.pairs), None)
    if e is None:
        return None
    t_c = cr.case.contact.contact_time_s
    rows = []
    for j, en, ba in e.analysis.pairs:
        for b in ba.bounces:
            gb = _gravity_bound(b, en, t_c)
            err = (b.ratio - en * en) / (en * en)
            rows.append({"pair": j, "bounce k": b.k, "contact from (ms)": _fmt(b.t_contact_start * 1e3),
                         "contact duration (ms)": _fmt(b.duration * 1e3),
                         "apex before h_(k−1) (µm)": _fmt(b.apex_before * 1e6),
                         "apex after h_k (µm)": _fmt(b.apex_after * 1e6), "h_k/h_(k−1) (1)": _fmt(b.ratio),
                         "e_n² (1)": _fmt(en * en), "error (%)": _fmt(100 * (b.ratio - en * en) / (en * en)),
                         "v_out/v_in (1)": _fmt(b.velocity_ratio), "e_n (1)": _fmt(en),
                         "speed error (%)": _fmt(100 * (b.velocity_ratio - en) / en),
                         "gravity bound 2 g t_c/(e_n v_in) (%)": _fmt(100 * gb),
                         "error within the bound": "yes" if abs(err) <= gb else "NO",
                         f"compared (bound < {100 * CONTACT_SCALE_LIMIT:g} %)": "yes" if gb < CONTACT_SCALE_LIMIT
                         else "no"})
    return pd.DataFrame(rows) if rows else None


def provenance_frame(cr: BodiesCaseReport) -> pd.DataFrame:
    st = cr.settings
    d50 = cr.case.material.d50_m if cr.case else math.nan
    keys = [("file", lambda r, m: Path(m["path"]).name), ("solver", lambda r, m: r.solver),
            ("solver version", lambda r, m: r.attrs.get("solver_version")),
            *RUN_PROVENANCE,
            ("points (DEM grains / MPM points)", lambda r, m: m.get("points")),
            ("model channel width / thickness (m)", lambda r, m: r.channel_width_m),
            *RUN_PROVENANCE_END,
            ("torque filter", lambda r, m: m.get("filter")),
            ("steady window", lambda r, m: f"start + ramp + settle, settle = {st.settle_fraction:g} × (end − "
             f"(start + ramp)): {m['window_start_s']:.4g}–{m['window_end_s']:.4g} s"),
            ("free surface", lambda r, m: f"columns {st.column_diameters:g} d50 = {st.column_diameters * d50 * 1e3:.3g} "
             f"mm, line fitted over the central {st.central_fraction:g} of the surface"),
            ("Lacey cells", lambda r, m: f"cubes of {st.cell_diameters:g} d50 = {st.cell_diameters * d50 * 1e3:.3g} mm, "
             f"≥ {st.min_cell_count} grains, grid anchored at the lattice box's middle")]
    return provenance_rows(cr, keys)


# ------------------------------------------------------------------ page text
def headline(cr: BodiesCaseReport) -> str:
    parts = []
    kind = cr.kind
    for e in cr.available:
        m, n = e.analysis.metrics, NAMES[e.solver]
        if kind == "drum":
            parts.append(f"{n} drive torque {_pm(m.get('drive_torque_Nm', math.nan), m.get('drive_torque_std_Nm', math.nan))}"
                         " N·m against the moment balance "
                         f"{_g(m.get('moment_balance_Nm', math.nan))} N·m (ratio {_g(m.get('torque_over_balance', math.nan))}),"
                         f" dynamic angle of repose {_pm(m.get('repose_deg', math.nan), m.get('repose_std_deg', math.nan))}°")
        elif kind == "mixer":
            parts.append(f"{n} blade drive torque {_pm(m.get('drive_torque_Nm', math.nan), m.get('drive_torque_std_Nm', math.nan))}"
                         " N·m, Lacey mixing index "
                         f"{_g(m.get('lacey_start', math.nan), '.2f')} when the blades start → "
                         f"{_g(m.get('lacey_end', math.nan), '.2f')} at the end")
        elif kind == "sphere_pair":
            for j, en, ba in e.analysis.pairs:
                parts.append(f"{n} pair {j} (e_n {en:.3g}, e_n² {en * en:.4g}): {len(ba.bounces)} bounces, first ratio "
                             f"h_1/h_0 {_g(m.get(f'pair{j}_ratio_first', math.nan), '.5g')} (error "
                             f"{_g(m.get(f'pair{j}_ratio_first_error_pct', math.nan), '+.2g')} %), largest |error| "
                             f"{_g(m.get(f'pair{j}_ratio_error_max_pct', math.nan), '.2g')} % over the "
                             f"{m.get(f'pair{j}_bounces_compared', 0)} bounces whose gravity bound is below "
                             f"{100 * CONTACT_SCALE_LIMIT:g} %")
        else:
            parts.append(f"{n} drive torque {_g(m.get('drive_torque_Nm', math.nan))} N·m")
    if not parts:
        return ""
    head = {"drum": "Steady state (filtered, window mean)", "mixer": "Steady state (filtered, window mean)",
            "sphere_pair": "Rebound heights against e_n²", "bodies": "Steady state"}[kind]
    tail = ""
    if kind in ("drum", "mixer"):
        fr = next((e.analysis.metrics.get("froude") for e in cr.available), math.nan)
        tail = f"; Froude number ω²R/g = {_g(fr)}"
    return f"{head}: " + "; ".join(parts) + tail + "."


def _notes(cr: BodiesCaseReport) -> list[str]:
    case = cr.case
    notes = []
    if case is None:
        return notes
    kind = cr.kind
    st = cr.settings
    rec = case.reference.reconstructed
    notes.append(f"Source: {case.reference.citation}. Measured there: {case.reference.measured}.")
    if rec:
        notes.append("Reconstructed (not given by the source): " + "; ".join(rec) + ".")
    for e in cr.available:
        if e.analysis.result.extra.get("synthetic"):
            notes.append(f"{NAMES[e.solver]} result is SYNTHETIC (compare/synthetic_bodies.py), not a solver run.")
    if kind in ("drum", "mixer", "bodies") and cr.available:
        w = cr.available[0].analysis.window
        notes.append(f"Drive torque: −T·â, T the torque of the grains' forces on the body about its centre, â its "
                     f"unit axis: what a motor must supply. Filter: {st.filter.describe()}. Steady window: {w.rule}.")
    if kind == "drum":
        notes.append("Moment balance: in the steady state the drum's torque on the bed balances gravity's, so the "
                     "drive torque equals −â·Σ m_i (x_i − c) × g = −M g (x_cm − x_c) for the axis along +y (the drum "
                     "turning at ω > 0 lifts its wall at x < 0, x_cm < x_c, the torque is positive).")
        notes.append(f"Dynamic angle of repose: the points projected onto the plane normal to the axis; per column of "
                     f"{st.column_diameters:g} d50 the highest grain top z + r (MPM: the highest material point); a "
                     f"least-squares line over the central {st.central_fraction:g} of the surface; angle = atan|slope|, "
                     "mean ± standard deviation over the snapshots in the steady window.")
        for s, d in descriptors().items():   # a continuum model's thickness (MPM plane strain)
            mp = cr.entries.get(s)
            if d.kind != "continuum" or mp is None or mp.analysis is None:
                continue
            W = mp.analysis.result.channel_width_m
            L = drum_body(case).length_m
            notes.append(f"{d.label} forces, torques and masses are those of its model thickness {W:g} m "
                         + ("(= the drum length: its torques compare directly with DEM's)" if abs(W - L) < 1e-12 else
                            f"(the drum is {L:g} m long: compare the per-unit-width rows)") + ".")
    if any(e.analysis.lacey is not None for e in cr.available):
        notes.append(f"Lacey mixing index M = (σ0² − σ²)/(σ0² − σr²) after {B.LACEY_CITATION}: σ0² = p(1 − p), "
                     f"σr² = p(1 − p)/n̄, σ² = Σ n_i (φ_i − p)²/Σ n_i the grain-weighted variance of the colour-1 "
                     f"fraction φ_i over cubic cells of {st.cell_diameters:g} d50 holding ≥ {st.min_cell_count} grains "
                     "(n̄ their mean count, p the overall fraction); the grid is anchored at the middle of the lattice "
                     "box, where the colours divide at t = 0, so the unmixed state gives M = 0.")
    if kind in ("drum", "mixer"):
        notes.append("Froude number ω²R/g: centrifugal over gravitational acceleration at radius R (the drum wall; "
                     "the mixer's blade tip).")
    if kind == "sphere_pair":
        notes.append("Bounces: the gap z − z_f − 2r of each free sphere above its fixed partner; each flight (samples "
                     "with gap > 0) is fitted by a least-squares parabola; its vertex is the apex h_k, its roots give "
                     "the contact times; speeds at gap 0 from the nearest velocity samples carried ballistically. "
                     "The visco-elastic contact restitutes e_n exactly without gravity, so h_k/h_(k−1) = e_n² up to "
                     "gravity acting during the contact: its impulse changes the rebound speed by at most g t_c, "
                     "so |h_k/h_(k−1) ÷ e_n² − 1| ≤ 2 g t_c/(e_n v_in); bounces where that bound exceeds "
                     f"{100 * CONTACT_SCALE_LIMIT:g} % are flagged and left out of the largest-error figure. e_n of "
                     "pair j ≥ 1: the mean-restitution rule of cases.derived.contact_parameters for its material.")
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
