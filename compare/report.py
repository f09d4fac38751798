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
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from granbench.cases import derived  # noqa: E402
from granbench.cases.schema import Case  # noqa: E402

from . import kinematics, metrics, references  # noqa: E402
from . import formulas as FM  # noqa: E402
from granbench.cases.solvers import descriptors, find  # noqa: E402
from . import page as P  # noqa: E402
from .names import COLORS, EXTERNAL_PREFIX, NAMES  # noqa: E402,F401 (re-exported: report.NAMES)
from .page import CSS, md_escape  # noqa: E402,F401 (re-exported: report.md_escape, report.CSS)
from .page import md_table as _md_table  # noqa: E402,F401

DPI = 150              # PNG resolution (issue 13: ≥ 150 dpi for papers); an SVG is written beside each PNG
MIN_FONT_PT = 9.0      # no text in a report figure is smaller (legible at 100 % zoom at DPI)
# every report figure is drawn with these sizes (legends and ticks ≥ MIN_FONT_PT)
FONTS = {"font.size": 10.0, "axes.titlesize": 10.0, "axes.labelsize": 10.0, "xtick.labelsize": 9.5,
         "ytick.labelsize": 9.5, "legend.fontsize": 9.0, "legend.title_fontsize": 9.0, "figure.titlesize": 11.0}
plt.rcParams.update(FONTS)


def solver_order(solvers) -> list:
    """The registered solvers in their order (DEM, MPM), then the others (variants' runs, imported
    results) in the order given."""
    solvers, own = list(solvers), tuple(descriptors())
    return [s for s in own if s in solvers] + [s for s in solvers if s not in own]


@dataclass
class SolverEntry:
    """What the report knows about one solver of one case."""

    solver: str
    analysis: metrics.RunAnalysis | None = None
    status: str = "missing"         # done | missing | failed | stale | unreadable
    note: str = ""                  # why it is not there (plain words)
    path: str = ""
    warning: str = ""               # shown beside a result that is there (e.g. stale)
    members: list = field(default_factory=list)   # ensemble (--seeds N): RunAnalysis of every member
    member_labels: list = field(default_factory=list)   # what varies per member, e.g. "seed 3"


@dataclass
class CaseReport:
    label: str
    entries: dict                    # solver → SolverEntry
    settings: metrics.Settings
    figures: dict = field(default_factory=dict)   # name → (png bytes, caption)
    folder: Path | None = None
    paper: object = None            # the paper's figures (compare.paper_figures), or the error drawing them

    @property
    def solvers(self) -> list:
        """The solvers of this report: DEM, MPM, then imported results."""
        return solver_order(self.entries)

    @property
    def available(self):
        return [self.entries[s] for s in self.solvers if self.entries[s].analysis is not None]

    @property
    def case(self) -> Case | None:
        """The validated Case of the first available result (None if there is none)."""
        a = self.available
        return a[0].analysis.result.case if a else None


def folder_name(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "__", label)


# ------------------------------------------------------------------ figures
class FigureBytes(bytes):
    """The PNG bytes of a report figure, with its vector twin in ``.svg`` (the bytes of an SVG
    file; None when it could not be made). Everything that handles a figure as PNG bytes keeps
    doing so; :func:`render_figures` writes both files."""

    svg: bytes | None = None


def small_texts(fig, min_pt: float = MIN_FONT_PT) -> list:
    """The visible texts of ``fig`` smaller than ``min_pt`` points: ``[(text, size)]``."""
    from matplotlib.text import Text
    out = []
    for t in fig.findobj(Text):
        if t.get_visible() and t.get_text().strip() and t.get_fontsize() < min_pt - 1e-9:
            out.append((t.get_text(), t.get_fontsize()))
    return out


def layout_problems(fig, slack_px: float = 1.0) -> list[str]:
    """What a reader would stumble over in ``fig``'s layout, from matplotlib's drawn text extents
    (display pixels, after a draw): titles (the figure's and every axes'), axis labels and legends
    that overlap one another; a legend that covers points of a line drawn in its own axes; a title
    wider than its axes' column. ``[]`` when none. Extents are shrunk by ``slack_px`` so that boxes
    that only touch do not count. Used by the report tests on every figure of a report."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()

    def box(artist):
        b = artist.get_window_extent(r)
        return b.expanded(1, 1).padded(-slack_px) if b.width > 2 * slack_px and b.height > 2 * slack_px else None

    items = []   # (description, bbox)
    if fig._suptitle is not None and fig._suptitle.get_text().strip():
        items.append((f"figure title {fig._suptitle.get_text()[:50]!r}", box(fig._suptitle)))
    for leg in fig.legends:
        items.append(("figure legend", box(leg)))
    out = []
    for i, ax in enumerate(fig.axes):
        if not ax.get_visible():
            continue
        for t in (ax.title, ax._left_title, ax._right_title):
            if t.get_visible() and t.get_text().strip():
                items.append((f"axes {i} title {t.get_text()[:50]!r}", box(t)))
                tb, ab = t.get_window_extent(r), ax.get_window_extent(r)
                if tb.width > ab.width * 1.15 + 20 and len(fig.axes) > 1:
                    out.append(f"axes {i} title {t.get_text()[:50]!r} is {tb.width / ab.width:.1f}× its axes' width")
        for t, what in ((ax.xaxis.label, "x label"), (ax.yaxis.label, "y label")):
            if t.get_visible() and t.get_text().strip():
                items.append((f"axes {i} {what} {t.get_text()[:40]!r}", box(t)))
        leg = ax.get_legend()
        if leg is not None and leg.get_visible():
            lb = box(leg)
            items.append((f"axes {i} legend", lb))
            inside = lb is not None and ax.bbox.contains((lb.x0 + lb.x1) / 2, (lb.y0 + lb.y1) / 2)
            if inside and not (lb.x0 >= ax.bbox.x0 - 2 and lb.x1 <= ax.bbox.x1 + 2
                               and lb.y0 >= ax.bbox.y0 - 2 and lb.y1 <= ax.bbox.y1 + 2):
                out.append(f"axes {i} legend runs past its axes")
            if inside:   # a legend drawn over its own axes: the curves it names must stay visible
                for ln in ax.get_lines():
                    if not ln.get_visible() or len(ln.get_xydata()) < 2:
                        continue
                    xy = ax.transData.transform(ln.get_xydata())
                    xy = xy[np.isfinite(xy).all(axis=1)]
                    hit = (xy[:, 0] > lb.x0) & (xy[:, 0] < lb.x1) & (xy[:, 1] > lb.y0) & (xy[:, 1] < lb.y1)
                    if hit.any() and ln.get_label() and not str(ln.get_label()).startswith("_"):
                        out.append(f"axes {i} legend covers {int(hit.sum())} point(s) of the line "
                                   f"{str(ln.get_label())[:40]!r}")
    items = [(d, b) for d, b in items if b is not None]
    for a in range(len(items)):
        for b in range(a + 1, len(items)):
            if items[a][1].overlaps(items[b][1]):
                out.append(f"{items[a][0]} overlaps {items[b][0]}")
    return out


def _png(fig) -> FigureBytes:
    """PNG bytes of a figure at :data:`DPI`, reduced to a 256-colour palette (about 3× smaller;
    line plots lose nothing visible), with the SVG of the same figure in ``.svg`` (point clouds
    are drawn rasterized, so the SVG stays small)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    svg = io.BytesIO()
    try:
        fig.savefig(svg, format="svg", dpi=DPI, bbox_inches="tight", metadata={"Date": None})
        svg_bytes = svg.getvalue()
    except Exception:  # noqa: BLE001 — the PNG is the figure; a failed SVG is only missing
        svg_bytes = None
    plt.close(fig)
    png = buf.getvalue()
    try:
        from PIL import Image
        im = Image.open(io.BytesIO(png)).convert("RGB")
        out = io.BytesIO()
        im.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
            out, format="PNG", optimize=True, dpi=(DPI, DPI))
        png = out.getvalue()
    except Exception:  # noqa: BLE001 — Pillow is a matplotlib dependency; fall back to the plain PNG
        pass
    fb = FigureBytes(png)
    fb.svg = svg_bytes
    return fb


def fig_force(cr: CaseReport) -> bytes | None:
    """Wall-force figure; None for a case without a retaining wall (nothing measures a force)."""
    if cr.case and not cr.case.geometry.retaining_wall:
        return None
    # one legend for both panels below them (figure-wide, three columns): a legend per panel took two
    # thirds of the width with 17 entries and ran into its neighbour's (issue 30 item 3)
    fig, axes = plt.subplots(1, 2, figsize=(12, 6.2), gridspec_kw={"width_ratios": [3, 2]}, layout="constrained")
    ax, ax2 = axes
    st = cr.settings
    meas = references.for_case(cr.case) if cr.case else None
    for e in cr.available:
        fa, c, n = e.analysis.force, COLORS[e.solver], NAMES[e.solver]
        ax.plot(fa.t, fa.raw, color=c, lw=0.6, alpha=0.3)   # one legend entry for all raw curves (below)
        ax.plot(fa.t, fa.filtered, color=c, lw=2.0, label=f"{n} filtered")
        ax.plot([fa.t_peak], [fa.peak], "v", color=c, ms=8, label=f"{n} peak {fa.peak:.3g} kN/m at {fa.t_peak:.3f} s")
        p = fa.plateau
        ax.hlines(p.value, p.t_start, p.t_end, colors=c, linestyles=":", lw=2,
                  label=f"{n} static {p.value:.3g} kN/m ({p.t_start:.2f}–{p.t_end:.2f} s)"
                  + ("" if p.found else ", plateau not reached"))
        d = e.analysis.design
        if d is not None:   # its two bounds as thin dash-dot lines: shaded bands of several solvers hid each other
            ax.hlines(d.band_kN_m, fa.t[0], fa.t[-1], colors=c, linestyles="-.", lw=0.9, alpha=0.8,
                      label=f"{n} design ½kρgh²cosθ + αρv²h, α {d.alpha_band[0]:g}–{d.alpha_band[1]:g}: "
                            f"{d.band_kN_m[0]:.2g}–{d.band_kN_m[1]:.2g} kN/m (both bounds)")
        band = ensemble_force_band(e)
        if band is not None:
            tb, mean, lo_b, hi_b = band
            ax.fill_between(tb, lo_b, hi_b, color=c, alpha=0.2, lw=0,
                            label=f"{n} ensemble of {len(e.members)} (filtered): min–max")
            ax.plot(tb, mean, color=c, lw=1.2, ls="--", label=f"{n} ensemble mean")
        if math.isfinite(fa.arrival):
            ta = fa.arrival
            ax2.plot(fa.t - ta, fa.filtered, color=c, lw=2, label=f"{n} aligned (first contact at {ta:.3f} s)")
    tops = [e.analysis.force.peak for e in cr.available]
    tops += [e.analysis.design.band_kN_m[1] for e in cr.available if e.analysis.design is not None]
    tops += [meas.peak_kN_m] if meas is not None else []
    top = 1.15 * max([t for t in tops if math.isfinite(t)] or [1.0])
    raw_max = max((float(np.nanmax(e.analysis.force.raw)) for e in cr.available), default=0.0)
    clipped = raw_max > top
    lo = min(0.0, min((float(np.nanmin(e.analysis.force.filtered)) for e in cr.available), default=0.0))
    ax.set_ylim(lo - 0.02 * top, top)
    if meas is not None:
        for a in (ax, ax2):
            a.axhline(meas.peak_kN_m, color="k", ls="--", lw=1.2,
                      label=meas.label() if a is ax else None)
    ax.set_xlabel("time since release t (s)")
    ax.set_ylabel("wall normal force (kN/m)")
    fig.suptitle(f"{cr.label}: wall force per unit width" + (f" (raw clipped; raw max {raw_max:.3g} kN/m)"
                 if clipped else "") + "\n" + (cr.available[0].analysis.force.settings["filter"]
                                               if cr.available else st.filter.describe()), fontsize=10)
    ax.set_title("since release", fontsize=10)
    ax.grid(alpha=0.3)
    ax2.set_xlabel("time since first contact t − t_contact (s)")
    ax2.set_ylabel("filtered normal force (kN/m)")
    ax2.set_title(f"aligned at first contact ({st.arrival_fraction:g} × peak)", fontsize=10)
    ax2.grid(alpha=0.3)
    if cr.available:
        ax.plot([], [], color="0.5", lw=0.6, alpha=0.5, label="raw force (pale, in each solver's colour)")
    # both panels' entries (the aligned curves with their first-contact times too): inside the right
    # panel they covered the curves of a real run
    handles, labels = [], []
    for a in (ax, ax2):
        h, lab = a.get_legend_handles_labels()
        handles += h
        labels += lab
    if handles:
        fig.legend(handles, labels, fontsize=9, loc="outside lower center", ncol=2)
    return _png(fig)


def ensemble_force_band(e: SolverEntry):
    """(t, mean, min, max) of the filtered force (kN/m) over an entry's ensemble members, on the
    nominal run's time base (each member linearly interpolated onto it, held at its last value past
    its end); None without an ensemble of at least two members."""
    members = getattr(e, "members", None) or []
    if len(members) < 2 or e.analysis is None:
        return None
    t = e.analysis.force.t
    f = np.array([np.interp(t, m.force.t, m.force.filtered) for m in members])
    return t, f.mean(axis=0), f.min(axis=0), f.max(axis=0)


def attach_members(cr: CaseReport, solver: str, members, settings: metrics.Settings | None = None) -> list:
    """Give the entry of ``solver`` its ensemble: ``members`` is ``[(label, path)]`` of the runs
    (the nominal run first); each readable one is analysed with the report's settings. Returns the
    ``[(label, why)]`` of members that could not be used (their count is named in the status)."""
    from granbench.cases.results import ResultFormatError, read_result
    e = cr.entries.get(solver)
    if e is None or e.analysis is None:
        return [(lab, "the nominal run is missing") for lab, _ in members]
    settings = settings or cr.settings
    bad = []
    e.members, e.member_labels = [], []
    for lab, path in members:
        if path is None:
            bad.append((lab, "no result"))
            continue
        if str(path) == str(e.path):
            e.members.append(e.analysis)
            e.member_labels.append(lab)
            continue
        try:
            e.members.append(metrics.analyse_run(read_result(path), settings))
            e.member_labels.append(lab)
        except (ResultFormatError, OSError, KeyError, ValueError) as err:
            bad.append((lab, f"{type(err).__name__}: {err}"))
    if len(e.members) < 2:
        e.members, e.member_labels = [], []
    if bad:
        e.warning = ((e.warning + " ") if e.warning else "") + (
            f"{len(bad)} ensemble member(s) missing: " + "; ".join(f"{lab} ({why})" for lab, why in bad))
    return bad


def _pressure_rows(r, t0: float, t1: float):
    ts = r.timeseries
    if "wall_pressure_Pa" not in ts or r.wall_pressure_edges_m is None:
        return None
    t = ts["time_s"]
    sel = (t >= t0) & (t <= t1)
    if not sel.any():
        sel = np.abs(t - 0.5 * (t0 + t1)) == np.min(np.abs(t - 0.5 * (t0 + t1)))
    return ts["wall_pressure_Pa"][sel].mean(axis=0)


def fig_pressure(cr: CaseReport) -> bytes | None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), sharey=True)
    any_data = False
    dt_avg = 0.02
    for e in cr.available:
        r, fa = e.analysis.result, e.analysis.force
        edges = r.wall_pressure_edges_m
        pk = _pressure_rows(r, fa.t_peak - dt_avg / 2, fa.t_peak + dt_avg / 2)
        rest = _pressure_rows(r, fa.plateau.t_start, fa.plateau.t_end)
        if pk is None:
            continue
        any_data = True
        c, n = COLORS[e.solver], NAMES[e.solver]
        for ax, p, what in ((axes[0], pk, f"t = {fa.t_peak:.3f} s ± {dt_avg / 2:g} s"),
                            (axes[1], rest, f"mean {fa.plateau.t_start:.2f}–{fa.plateau.t_end:.2f} s")):
            ax.stairs(p / 1e3, edges, orientation="horizontal", color=c, lw=2, baseline=None,
                      label=f"{n} ({what}); ∫p dz = {np.sum(p * np.diff(edges)) / 1e3:.3g} kN/m")
    if not any_data:
        plt.close(fig)
        return None
    case = cr.case
    th = case.geometry.inclination_rad
    rho = kinematics.bulk_density(case)
    for e in cr.available:
        h = e.analysis.metrics.get("deadzone_height_m", math.nan)
        if math.isfinite(h) and h > 0:
            z = np.linspace(0, h, 20)
            axes[1].plot(rho * derived.G * np.cos(th) * (h - z) / 1e3, z, color=COLORS[e.solver], ls=":", lw=1.2,
                         label=f"{NAMES[e.solver]} hydrostatic k=1 over dead-zone height {h:.3g} m")
    axes[0].set_title("at the peak force", fontsize=10)
    axes[1].set_title("at rest (plateau window)", fontsize=10)
    for ax in axes:
        ax.set_xlabel("normal pressure on the retaining wall (kPa)")
        # below the panel: inside, the legends covered the top of the profiles and ran past the axes
        ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=3.9, ncol=1)
        ax.grid(alpha=0.3)
        ax.set_xlim(left=0)
    axes[0].set_ylabel("height above the base z (m)")
    fig.suptitle(f"{cr.label}: wall pressure distribution (interval-mean pressure per height bin)", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def snapshot_times(cr: CaseReport, n: int = 5) -> list[float]:
    """Times shown side by side: release, half-way to contact, contact, peak, end (snapshot times)."""
    av = cr.available
    snap = [e for e in av if e.analysis.result.snapshots]
    if not snap:
        return []
    times = np.array([s.time_s for s in snap[0].analysis.result.snapshots])
    if len(times) == 0:
        return []
    arr = [e.analysis.force.arrival for e in av if math.isfinite(e.analysis.force.arrival)]
    pk = [e.analysis.force.t_peak for e in av]
    ta = float(np.mean(arr)) if arr else times[-1] / 3
    want = [0.0, ta / 2, ta, float(np.mean(pk)) + 0.1, times[-1]]
    out = []
    for w in want[:n]:
        t = float(times[np.argmin(np.abs(times - w))])
        if t not in out:
            out.append(t)
    return out


def _snap_at(r, t):
    if not r.snapshots:
        return None
    times = np.array([s.time_s for s in r.snapshots])
    k = int(np.argmin(np.abs(times - t)))
    return r.snapshots[k] if abs(times[k] - t) <= 0.5 * (np.median(np.diff(times)) if len(times) > 1 else 1) \
        else None


def fig_snapshots(cr: CaseReport) -> bytes | None:
    times = snapshot_times(cr)
    # DEM and MPM (their status where absent), and imported results that carry snapshots
    solvers = [s for s in cr.solvers if s in descriptors() or (cr.entries[s].analysis is not None
                                                              and cr.entries[s].analysis.result.snapshots)]
    if not times:
        return None
    case = cr.case
    g = case.geometry
    vmax = 0.0
    for e in cr.available:
        for t in times:
            s = _snap_at(e.analysis.result, t)
            if s is not None:
                vmax = max(vmax, float(np.percentile(np.linalg.norm(s["velocity_m_s"], axis=1), 99)))
    vmax = vmax or 1.0
    x1 = g.chute_length_m
    ztop = max(g.sample_height_m * 1.5, (g.wall_height_m or 0) * 1.2)
    fig, axes = plt.subplots(len(times), len(solvers), figsize=(6.0 * len(solvers), 1.5 + 1.35 * len(times)),
                             squeeze=False, sharex=True, sharey=True)
    sc = None
    for j, sv in enumerate(solvers):
        e = cr.entries[sv]
        for i, t in enumerate(times):
            ax = axes[i, j]
            if g.retaining_wall:
                ax.plot([g.wall_x_m] * 2, [0, g.wall_height_m], color="k", lw=3)
            ax.axhline(0, color="0.3", lw=1)
            if e.analysis is None:
                ax.text(0.5, 0.5, f"{NAMES[sv]}: {e.status}", transform=ax.transAxes, ha="center", va="center",
                        color="0.4")
            else:
                s = _snap_at(e.analysis.result, t)
                if s is None:
                    ax.text(0.5, 0.5, f"no {NAMES[sv]} snapshot at {t:.2f} s", transform=ax.transAxes,
                            ha="center", va="center", color="0.4")
                else:
                    p = s["position_m"]
                    sp = np.linalg.norm(s["velocity_m_s"], axis=1)
                    o = np.argsort(p[:, 1])  # draw back to front across the width
                    size = 4 if len(p) > 3000 else 7
                    sc = ax.scatter(p[o, 0], p[o, 2], c=sp[o], s=size, cmap="viridis", vmin=0, vmax=vmax,
                                    linewidths=0, rasterized=True)
            ax.set_aspect("equal")
            ax.set_xlim(0, x1)
            ax.set_ylim(-0.01, ztop)
            if i == 0:
                ax.set_title(NAMES[sv] + ("" if e.analysis else f" ({e.status})"), fontsize=10)
            ax.text(0.01, 0.88, f"t = {t:.2f} s", transform=ax.transAxes, fontsize=9)
            if i == len(times) - 1:
                ax.set_xlabel("x along the chute (m)")
            if j == 0:
                ax.set_ylabel("z (m)")
    if sc is not None:
        cb = fig.colorbar(sc, ax=axes, shrink=0.6, pad=0.02)
        cb.set_label("speed |v| (m/s)")
    fig.suptitle(f"{cr.label}: points coloured by speed (side view, all points across the width)", fontsize=10)
    return _png(fig)


def fig_profiles(cr: CaseReport) -> bytes | None:
    solvers = [e for e in cr.available if e.analysis.result.snapshots]
    if not solvers:
        return None
    case = cr.case
    g = case.geometry
    grid = kinematics.case_grid(case)
    fig, axes = plt.subplots(len(solvers), 1, figsize=(10, 2.6 * len(solvers) + 0.6), sharex=True, squeeze=False)
    tmax = max(e.analysis.result.snapshots[-1].time_s for e in solvers) or 1.0
    cmap = plt.get_cmap("plasma")
    for ax, e in zip(axes[:, 0], solvers):
        r = e.analysis.result
        prof = kinematics.profiles(r, grid)
        times = sorted(prof.time_s.unique())
        step = max(1, len(times) // 10)
        for t in times[::step] + ([times[-1]] if (len(times) - 1) % step else []):
            d = prof[prof.time_s == t]
            ax.plot(d.x_m, d.surface_m, color=cmap(0.85 * t / tmax), lw=1.4, label=f"{t:.2f} s")
        if g.retaining_wall:
            ax.plot([g.wall_x_m] * 2, [0, g.wall_height_m], color="k", lw=3)
        ax.set_ylabel("free surface h (m)")
        ax.set_title(f"{NAMES[e.solver]}: free-surface profile h(x, t) (width-averaged, "
                     f"{kinematics.SURFACE_QUANTILE:g}-quantile of z / {kinematics.SURFACE_QUANTILE:g}, "
                     f"bins {grid.dx[0] * 1e3:.3g} mm; bins under d50/4 of material empty)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=9, ncol=1, loc="upper left", bbox_to_anchor=(1.005, 1.0), title="time", title_fontsize=9)
        ax.set_ylim(bottom=0)
    axes[-1, 0].set_xlabel("x along the chute (m)")
    fig.tight_layout()
    return _png(fig)


def fig_deadzone(cr: CaseReport) -> bytes | None:
    av = [e for e in cr.available if not e.analysis.deadzone.empty]
    if not av:
        return None
    # one panel per solver with snapshots (DEM and MPM always shown, an imported result when it has them)
    panel = [s for s in cr.solvers if s in descriptors() or any(e.solver == s for e in av)]
    fig = plt.figure(figsize=(max(12.0, 4.4 * len(panel) + 1.0), 8.0 if len(panel) <= 2 else 9.0))
    gs = fig.add_gridspec(2, 3)
    axl, axh, axa = (fig.add_subplot(gs[0, k]) for k in range(3))
    for e in av:
        d, c, n = e.analysis.deadzone, COLORS[e.solver], NAMES[e.solver]
        axl.plot(d.time_s, d.length_m, color=c, lw=2, label=n)
        axh.plot(d.time_s, d.height_m, color=c, lw=2, label=n)
        axa.plot(d.time_s, d.area_m2 * 1e4, color=c, lw=2, label=n)
    for ax, yl in ((axl, "length along the base (m)"), (axh, "height at the wall (m)"),
                   (axa, "area (cm², per unit width)")):
        ax.set_xlabel("time since release t (s)")
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=9)
    sub = gs[1, :].subgridspec(1, max(2, len(panel)))
    maps, im = [], None
    by = {e.solver: e for e in av}

    def shown(e):    # the zone map drawn: the one nearest to peak + 0.1 s
        zones = e.analysis.deadzones
        times = np.array([z.time_s for z in zones])
        return zones[int(np.argmin(np.abs(times - (e.analysis.force.t_peak + 0.1))))]

    # one colour scale for every solver's map (issue 13): the largest time-averaged speed shown, ≥ 0.5 m/s
    vmax = max([0.5] + [float(np.nanmax(shown(e).speed)) for e in av if e.analysis.deadzones
                        and np.isfinite(shown(e).speed).any()])
    # one height for every map (the highest occupied cell of any, × 1.5): each map cropped to its own
    # deposit gave panels of different heights and z scales side by side (issue 30 item 3)
    tops = []
    for e in av:
        if e.analysis.deadzones:
            occ = np.isfinite(shown(e).speed).any(axis=1)
            if occ.any():
                tops.append(float(shown(e).z_edges[int(np.nonzero(occ)[0][-1]) + 1]))
    z_hi = max(0.1, 1.5 * max(tops)) if tops else None
    for k, sv in enumerate(panel):
        ax = fig.add_subplot(sub[0, k])
        e = by.get(sv)
        if e is None or not e.analysis.deadzones:
            ent = cr.entries.get(sv)
            ax.text(0.5, 0.5, f"{NAMES[sv]}: {ent.status if ent else 'not requested'}", transform=ax.transAxes,
                    ha="center", va="center", color="0.4")
            ax.set_axis_off()
            continue
        zones = e.analysis.deadzones
        times = np.array([z.time_s for z in zones])
        zb = shown(e)
        spd = np.ma.masked_invalid(zb.speed)
        im = ax.pcolormesh(zb.x_edges, zb.z_edges, spd, cmap="viridis", vmin=0, vmax=vmax, rasterized=True)
        xc, zc = 0.5 * (zb.x_edges[1:] + zb.x_edges[:-1]), 0.5 * (zb.z_edges[1:] + zb.z_edges[:-1])
        ta = e.analysis.force.arrival
        later = [z for z in zones if z.mask.any() and (not math.isfinite(ta) or z.time_s >= ta)]
        pick = later[:: max(1, len(later) // 5)] + ([later[-1]] if later and (len(later) - 1) % max(1, len(later) // 5) else [])
        cmap = plt.get_cmap("cool")
        tmax = times[-1] or 1.0
        for z in pick:
            ax.contour(xc, zc, z.mask.astype(float), levels=[0.5], colors=[cmap(z.time_s / tmax)], linewidths=1.5)
            ax.plot([], [], color=cmap(z.time_s / tmax), label=f"{z.time_s:.2f} s: L {z.length_m:.2f}, H {z.height_m:.2f} m")
        if pick:
            # below the axes, clear of the tick and axis labels (the pad is in font sizes)
            ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=3.9,
                      ncol=2 if len(panel) <= 2 else 1, title="dead-zone outline", title_fontsize=9)
        if z_hi is not None:
            ax.set_ylim(0, z_hi)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x along the chute (m)")
        ax.set_ylabel("z (m)")
        ax.set_title(f"{NAMES[e.solver]}: speed at t = {zb.time_s:.2f} s (peak + 0.1 s)", fontsize=9)
        maps.append(ax)
    fig.suptitle(f"{cr.label}: dead zone — {av[0].analysis.deadzone_settings.describe()}\n"
                 "below: time-averaged speed shortly after the peak, with the dead-zone outlines at later times",
                 fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 0.94, 1.0))
    if maps and im is not None:   # one colour bar for every map, beside the last: they share one scale (issue 13)
        cb = fig.colorbar(im, cax=maps[-1].inset_axes([1.04, 0.0, 0.035, 1.0]))
        cb.set_label(f"time-averaged speed\n(m/s; one scale, 0–{vmax:.2g})")
    return _png(fig)


FIGURES = (
    ("force", fig_force, "Normal force on the retaining wall per unit width: raw (faint) and filtered (bold), "
     "peak (▼), static plateau (dotted, window shown), experiment maximum (dashed) and the design-formula band "
     "(its two bounds as dash-dot lines in the solver's colour, from its own impact depth and speed); an ensemble's "
     "min–max band shaded and its mean dashed; right: aligned at first contact. One legend for both panels."),
    ("pressure", fig_pressure, "Pressure on the retaining wall per height bin at the peak force and at rest, "
     "with the hydrostatic pressure of a deposit as high as the dead zone (k = 1) for orientation."),
    ("snapshots", fig_snapshots, "Side view of all points (DEM particles, MPM material points) at the same "
     "times, coloured by speed on one colour scale."),
    ("profiles", fig_profiles, "Free-surface profiles h(x, t) over time (colour = time)."),
    ("deadzone", fig_deadzone, "Dead zone over time (length along the base, height at the wall, area); below, the "
     "time-averaged speed field shortly after the peak with the dead-zone outlines at later times (empty cells white)."),
)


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


# ------------------------------------------------------------------ tables
def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            return "—"
        return f"{v:.4g}"
    if v is None or (isinstance(v, str) and not v):
        return "—"
    return str(v)


METRIC_ROWS = [
    ("peak_kN_m", "peak force (filtered)"), ("t_peak_s", "time of peak"), ("peak_raw_kN_m", "peak force (raw)"),
    ("static_kN_m", "static force (plateau mean)"), ("plateau_start_s", "plateau from"),
    ("plateau_end_s", "plateau to"), ("plateau_found", "plateau reached"),
    ("dynamic_static_ratio", "dynamic / static"), ("arrival_s", "first contact (arrival)"),
    ("impulse_kNs_m", "impulse, whole record"), ("impulse_impact_kNs_m", "impulse, contact → plateau"),
    ("impact_snapshot_s", "impact state from snapshot at"), ("impact_depth_m", "flow depth before impact h (window mean)"),
    ("impact_depth_max_m", "largest depth in the window"),
    ("impact_speed_m_s", "mean speed before impact v"), ("front_speed_m_s", "front speed before impact"),
    ("froude", "Froude number v/√(g h cosθ)"),
    ("hydrostatic_kN_m", "design: hydrostatic ½kρgh²cosθ"), ("hydrodynamic_kN_m", "design: hydrodynamic αρv²h"),
    ("combined_kN_m", "design: sum (k, α defaults)"), ("combined_band_lo_kN_m", "design band, α low"),
    ("combined_band_hi_kN_m", "design band, α high"), ("measured_peak_kN_m", "experiment: measured maximum"),
    ("peak_over_measured", "peak / experiment maximum"), ("peak_over_combined", "peak / design sum (defaults)"),
    ("runout_m", "front at the end (99 % of mass behind)"), ("deposit_tail_m", "deposit tail at the end (1 %)"),
    ("centroid_travel_m", "mass centroid travel, start → end"), ("deposit_centroid_z_m", "deposit centroid height (end)"),
    ("deadzone_length_m", "dead zone length (end)"), ("deadzone_height_m", "dead zone height at wall (end)"),
    ("deadzone_area_m2", "dead zone area (end)"), ("static_formula_kN_m", "hydrostatic over dead-zone height"),
    ("mass_lost_kg", "mass lost over the chute end"),
    ("balance_x", "end (last 20 %): Σ wall F_x / (M g sinθ), 1 at rest"),
    ("balance_z", "end (last 20 %): Σ wall F_z / (−M g cosθ), 1 at rest"),
    ("base_friction_mobilised", "end (last 20 %): base F_x / (μb · base normal)"),
]


REL_DIFF_ROWS = set(metrics.DISCREPANCY_METRICS) | {"peak_raw_kN_m", "dynamic_static_ratio", "froude",
                                                    "impulse_impact_kNs_m", "front_speed_m_s", "combined_kN_m"}
LABELS = dict(METRIC_ROWS)        # metric key → the words a report shows


def _pct(v) -> str:
    """A relative difference (a fraction) as a signed percentage, "—" when missing."""
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "—"
    return f"{100.0 * v:+.3g} %" if math.isfinite(v) else "—"


def rel_column(solver: str, ref: str | None = None) -> str:
    """Header of the column of (X − R)/|R| in percent, R the reference solver (``ref``: the first
    registered one, DEM)."""
    r = NAMES[ref if ref is not None else next(iter(descriptors()))]
    return f"({NAMES[solver]} − {r})/|{r}| (%)"


def reference_solver(cr) -> str | None:
    """The solver the others are compared with: the first registered one (by its descriptor's order:
    DEM) whose result the report has, else None."""
    return next((s for s in descriptors() if cr.entries.get(s) and cr.entries[s].analysis), None)


def _cell(cr: CaseReport, solver: str, key: str) -> str:
    """One metric of one solver as a table cell (an ensemble adds its spread: see ensemble_cell)."""
    e = cr.entries.get(solver)
    if not (e and e.analysis):
        return "—"
    text = _fmt(e.analysis.metrics.get(key, math.nan))
    spread = ensemble_cell(e, key)
    return f"{text} {spread}" if spread else text


def ensemble_cell(e: SolverEntry, key: str) -> str:
    """"(mean ± std, min–max, n)" of ``key`` over an entry's ensemble members; "" without one."""
    members = getattr(e, "members", None) or []
    vals = [m.metrics.get(key) for m in members]
    vals = [float(v) for v in vals if isinstance(v, (int, float, np.floating, np.integer))
            and not isinstance(v, (bool, np.bool_)) and math.isfinite(float(v))]
    if len(members) < 2 or len(vals) < 2:
        return ""
    v = np.array(vals)
    return f"[{v.mean():.4g} ± {v.std(ddof=1):.2g}, {v.min():.4g}–{v.max():.4g}, n {len(v)}]"


def metrics_frame(cr: CaseReport) -> pd.DataFrame:
    """The metrics table: one column per solver (its nominal run; with an ensemble, its spread
    beside it), then each other solver's relative difference to the reference solver (DEM) in percent."""
    sv = cr.solvers
    ref = reference_solver(cr)
    dem = cr.entries.get(ref) if ref else None
    others = [s for s in sv if s != ref] if dem else []
    rows = []
    for key, name in METRIC_ROWS:
        row = {"quantity": name, "unit": metrics.UNITS.get(key, "")}
        for s in sv:
            row[NAMES[s]] = _cell(cr, s, key)
        for s in others:
            e = cr.entries[s]
            row[rel_column(s, ref)] = (_pct(metrics.rel_diff(e.analysis.metrics.get(key), dem.analysis.metrics.get(key)))
                                  if e.analysis and key in REL_DIFF_ROWS else "—")
        rows.append(row)
    return pd.DataFrame(rows)


def key_numbers_frame(cr: CaseReport) -> pd.DataFrame | None:
    """The headline as a small table: the normal force on the retaining wall per unit width
    (filtered) — peak and its time, static plateau, first contact, the design-formula band —
    per solver, and the experiment's measured maximum."""
    av = cr.available
    if not av:
        return None
    meas = references.for_case(cr.case) if cr.case else None
    rows = [("peak force (filtered)", "kN/m", "peak_kN_m"), ("time of peak", "s", "t_peak_s"),
            ("static force (plateau mean)", "kN/m", "static_kN_m"), ("first contact (arrival)", "s", "arrival_s")]
    out = []
    for name, unit, key in rows:
        row = {"quantity": name, "unit": unit}
        for e in av:
            row[NAMES[e.solver]] = _cell(cr, e.solver, key)
            if key == "static_kN_m" and not e.analysis.metrics.get("plateau_found"):
                row[NAMES[e.solver]] += " (plateau not reached)"
        out.append(row)
    row = {"quantity": "design ½kρgh²cosθ + αρv²h (band of α)", "unit": "kN/m"}
    for e in av:
        m = e.analysis.metrics
        row[NAMES[e.solver]] = (f"{m['combined_band_lo_kN_m']:.3g}–{m['combined_band_hi_kN_m']:.3g} "
                                f"(h {m['impact_depth_m']:.3g} m, v {m['impact_speed_m_s']:.3g} m/s, "
                                f"Fr {m['froude']:.3g})" if math.isfinite(m.get("combined_band_lo_kN_m", math.nan))
                                else "—")
    out.append(row)
    df = pd.DataFrame(out)
    if meas is not None:
        df["experiment"] = ([_fmt(meas.peak_kN_m) + ("" if meas.applies else " (full-size test; orientation only)")]
                            + ["—"] * (len(df) - 1))
    return df


def mpm_material_row(k) -> tuple:
    """(quantity, value, unit) of the case's MPM continuum for the case tables: E, ν and the
    plastic model's parameters (Mohr-Coulomb φ, ψ, c or μ(I) μs, μ2, I0, d)."""
    if k.model == "mu_i":
        return ("MPM μ(I): E, ν, μs, μ2, I0, d", f"{k.youngs_modulus_Pa:g} Pa, {k.poisson_ratio:g}, {k.mu_s:.4g}, "
                f"{k.mu_2:.4g}, {k.I0:.4g}, {k.grain_diameter_m * 1e3:g} mm", "")
    return ("MPM E, ν, φ, ψ, c", f"{k.youngs_modulus_Pa:g} Pa, {k.poisson_ratio:g}, {k.friction_angle_deg:g}°, "
            f"{k.dilatancy_angle_deg:g}°, {k.cohesion_Pa:g} Pa", "")


def _setup_model(r) -> str:
    """What a solver modelled, in words (method, dimension, width)."""
    d = descriptors().get(r.solver)
    if d is not None:
        return d.describe_model(r) if d.describe_model else f"{d.label}: {d.method}"
    w = r.channel_width_m
    from granbench.cases.external import external_info
    x = external_info(r)
    who = "; ".join(f"{k} {x[k]}" for k in ("code", "version", "who") if x.get(k))
    return (f"imported result of another code or an experiment ({who or 'no provenance given'}), "
            f"model width {w:g} m" + (f"; not given: {', '.join(x['not_given'])}" if x.get("not_given") else ""))


def setup_frame(cr: CaseReport) -> pd.DataFrame | None:
    """The solver set-up beside the headline: model and dimension, points, resolution, dt and why,
    flow-phase wall time, version."""
    av = cr.available
    if not av:
        return None

    def resolution(r):
        d = descriptors().get(r.solver)
        return d.describe_resolution(r) if d is not None and d.describe_resolution else "—"

    items = [("model", lambda r, m: _setup_model(r)),
             ("points (DEM particles / MPM material points)", lambda r, m: m.get("points") or "— (no snapshots)"),
             ("resolution", lambda r, m: resolution(r)),
             ("time step dt (s)", lambda r, m: r.attrs.get("dt_s")),
             ("dt set by", lambda r, m: r.attrs.get("dt_reason")),
             (WALL_LABEL, lambda r, m: r.attrs.get("wall_seconds")),
             ("solver version", lambda r, m: r.attrs.get("solver_version"))]
    return provenance_rows(cr, items)


# the result's wall_seconds (cases.results.ResultWriter): from the result file's opening after the
# preparation (packing, settling, kernel compilation) to its close, the flow phase's stepping and
# writing; the runner's own total (worker start, preparation, stamping) is longer and is in the log
WALL_LABEL = ("wall time of the flow phase (s): stepping and writing, without the preparation (packing, "
              "settling, compilation) that the runner's total in the log includes")

# provenance rows every report shows (chute and bodies): ``(item, f(result, metrics))``
RUN_PROVENANCE = [
    ("git commit", lambda r, m: r.attrs.get("git_commit")), ("case hash", lambda r, m: r.attrs.get("case_hash")),
    ("target key", lambda r, m: r.attrs.get("target_key", "—")),
    ("dt (s)", lambda r, m: r.attrs.get("dt_s")), ("dt set by", lambda r, m: r.attrs.get("dt_reason")),
    ("steps", lambda r, m: r.attrs.get("steps")), (WALL_LABEL, lambda r, m: r.attrs.get("wall_seconds")),
    ("throughput (steps/s)", lambda r, m: m.get("steps_per_s"))]
def _env(r, keys) -> str:
    """Environment attributes of a result (cases.environment), "—" for an import or an older file."""
    if str(r.solver).startswith("external:") or "env_numpy" not in r.attrs:
        return "—" if str(r.solver).startswith("external:") else "not recorded"
    return ", ".join(f"{k} {r.attrs.get('env_' + k, '?')}" for k in keys)


def _env_moved(r) -> str:
    from granbench.cases.environment import differences
    if str(r.solver).startswith("external:"):
        return "—"
    moved = differences(r.attrs)
    return "; ".join(moved) if moved else "no (the report's own)"


RUN_PROVENANCE_END = [
    ("libraries", lambda r, m: _env(r, ("python", "numpy", "numba", "llvmlite", "taichi", "scipy", "h5py"))),
    ("CPU", lambda r, m: _env(r, ("cpu_model", "numba_cpu", "numpy_simd", "libc"))),
    ("threads", lambda r, m: _env(r, ("threads", "threading_layer"))),
    ("made in another environment than this report", lambda r, m: _env_moved(r)),
    ("started", lambda r, m: r.attrs.get("start_time")), ("completed", lambda r, m: r.completed),
    ("numerics used", lambda r, m: ", ".join(f"{k}={v}" for k, v in sorted(r.numerics.items())))]


def provenance_frame(cr: CaseReport) -> pd.DataFrame:
    keys = [("file", lambda r, m: Path(m["path"]).name), ("solver version", lambda r, m: r.attrs.get("solver_version")),
            *RUN_PROVENANCE,
            ("points × steps / s", lambda r, m: m["points"] * m["steps_per_s"] if m.get("points") else math.nan),
            ("points (DEM particles / MPM points)", lambda r, m: m.get("points")),
            ("model channel width (m)", lambda r, m: r.channel_width_m),
            *RUN_PROVENANCE_END,
            ("force filter", lambda r, m: m.get("filter")),
            ("plateau detection", lambda r, m: f"band ±max({cr.settings.plateau_rel_tol:g}·static, "
             f"{cr.settings.plateau_abs_tol:g}·peak, 3σ), min {cr.settings.min_plateau_s:g} s"),
            ("arrival (first contact)", lambda r, m: f"last upward crossing, before the peak, of "
             f"{cr.settings.arrival_fraction:g} × the filtered peak by the RAW force (the zero-phase filter "
             "would move a sharp onset earlier)"),
            ("dead zone", lambda r, m: m.get("deadzone_settings")),
            ("imported from (other codes)", lambda r, m: _import_source(r)),
            ("design coefficients", lambda r, m: f"k = {cr.settings.k:g}, α = {cr.settings.alpha:g}, "
             f"band α {cr.settings.alpha_band[0]:g}–{cr.settings.alpha_band[1]:g}")]
    return provenance_rows(cr, keys)


def _import_source(r) -> str:
    """An imported result's source: its file, SHA-256, the code's parameters; "—" for our solvers."""
    from granbench.cases.external import external_info
    x = external_info(r)
    if not x:
        return "—"
    par = x.get("parameters")
    par = ", ".join(f"{k}={v}" for k, v in par.items()) if isinstance(par, dict) else str(par or "")
    return (f"{x.get('file', '?')} (sha256 {str(x.get('file_sha256', ''))[:16]}…), imported {x.get('imported_at', '?')}"
            + (f"; source {x['source']}" if x.get("source") else "") + (f"; parameters {par}" if par else ""))


def provenance_rows(cr, keys) -> pd.DataFrame:
    """A provenance table: one row per ``(item, f)`` of ``keys``, one column per solver holding
    ``f(result, metrics)`` of its analysis ("—" where it has none, or where ``f`` fails: a
    provenance cell never breaks a report)."""
    rows = []
    for name, f in keys:
        row = {"item": name}
        for s in getattr(cr, "solvers", None) or solver_order(cr.entries):
            e = cr.entries.get(s)
            if e and e.analysis:
                try:
                    row[NAMES[s]] = _fmt(f(e.analysis.result, e.analysis.metrics))
                except Exception:  # noqa: BLE001 — a provenance cell never breaks a report
                    row[NAMES[s]] = "—"
            else:
                row[NAMES[s]] = "—"
        rows.append(row)
    return pd.DataFrame(rows)


def render_figures(cr, folder: Path, figures, progress=None) -> list:
    """Draw ``figures`` (``(name, fn, caption)``, ``fn(cr)`` → PNG bytes or None when it does not
    apply) into ``folder/fig_<name>.png`` and, where the figure has one (:class:`FigureBytes`), its
    vector twin ``folder/fig_<name>.svg``; returns ``[(name, png or None, caption)]``, a figure that
    fails becoming a caption that says why (one broken figure must not lose the report).
    ``progress(text)``, when given, is told ``figure i/n NAME`` before each figure is drawn."""
    figs = []
    figures = list(figures)
    for i, (name, fn, caption) in enumerate(figures, 1):
        if progress is not None:
            progress(f"figure {i}/{len(figures)} {name}")
        try:
            png = fn(cr)
        except Exception as e:  # noqa: BLE001 — one broken figure must not lose the report
            plt.close("all")
            figs.append((name, None, f"figure '{name}' could not be drawn: {type(e).__name__}: {e}"))
            continue
        if png is not None:
            (folder / f"fig_{name}.png").write_bytes(png)
            svg = getattr(png, "svg", None)
            if svg:
                (folder / f"fig_{name}.svg").write_bytes(svg)
            figs.append((name, png, caption))
    return figs


def case_frame(case: Case) -> pd.DataFrame:
    """The case summary table (angles shown in degrees, as the case file gives them;
    every computation uses the Case's radians)."""
    g, m, c, k = case.geometry, case.material, case.contact, case.continuum
    rho = m.bulk_density_kg_m3
    th = g.inclination_rad
    rows = [
        ("inclination θ", g.inclination_deg, "°"), ("sample (length × width × height)",
         f"{g.gate_x_m:g} × {g.chute_width_m:g} × {g.sample_height_m:g}", "m"),
        ("gate-to-wall travel", g.travel_m, "m"),
        ("retaining wall height", g.wall_height_m, "m"), ("chute length", g.chute_length_m, "m"),
        ("grain density ρs", m.grain_density_kg_m3, "kg/m³"), ("porosity n", m.porosity, "1"),
        ("bulk density ρs(1−n)", rho, "kg/m³"), ("sample mass", rho * g.sample_volume_m3, "kg"),
        ("d50 (d_min – d_max)", f"{m.d50_m * 1e3:g} ({m.d_min_m * 1e3:g} – {m.d_max_m * 1e3:g})", "mm"),
        ("friction base / lateral / wall", f"{m.friction_base:g} / {m.friction_lateral:g} / "
         f"{m.friction_wall:g}", "1"),
        ("DEM kn, ks, damping ratio, φ", f"{c.kn_N_m:g} N/m, {c.ks_N_m:g} N/m, {c.damping_ratio:g}, "
         f"{c.friction_angle_deg:g}°", ""),
        mpm_material_row(k),
        ("sliding acceleration g(sinθ − μb cosθ)", derived.sliding_acceleration(th, m.friction_base), "m/s²"),
        ("K0 = 1 − sin φ; Rankine Ka" + ("; φ = atan μs" if k.model == "mu_i" else ""),
         f"{derived.k0_jaky(k.friction_angle_rad):.3g}; "
         f"{derived.rankine_ka(k.friction_angle_rad):.3g}", "1"),
        ("simulated time", case.run.end_time_s, "s"),
    ]
    return pd.DataFrame([{"quantity": a, "value": _fmt(b), "unit": u} for a, b, u in rows])


def discrepancy_frame(cr: CaseReport, other: str | None = None) -> pd.DataFrame | None:
    """The reference solver (:func:`reference_solver`: DEM) against ``other`` (MPM, or an imported
    result): per measure its label, unit, both values, the difference and the relative difference
    in percent; then the normalised errors of the filtered force histories (in percent). ``other``
    None: the next solver of the report. (compare.metrics.discrepancy names its two runs "DEM" and
    "MPM" in its columns.)"""
    ref = reference_solver(cr)
    if other is None:
        other = next((s for s in cr.solvers if s != ref), None)
    a, b = (cr.entries.get(ref) if ref else None), cr.entries.get(other)
    if ref == other or not (a and b and a.analysis and b.analysis):
        return None
    d = metrics.discrepancy(a.analysis, b.analysis)
    n, rn = NAMES[other], NAMES[ref]
    rows = []
    for _, r in d.iterrows():
        key = r["metric"]
        label = LABELS.get(key, key).replace("MPM", n)   # once: F_MPM → F_MPM (variant), never twice
        if rn != "DEM":
            label = label.replace("DEM", rn)
        rows.append({"quantity": label, "unit": r["unit"] if key in LABELS else "%",
                     rn: _fmt(r["DEM"]) if key in LABELS else "—",
                     n: _fmt(r["MPM"]) if key in LABELS else "—",
                     f"{n} − {rn}": _fmt(r["MPM − DEM"]) if key in LABELS else "—",
                     rel_column(other, ref): _pct(r["(MPM − DEM)/|DEM|"])})
    return pd.DataFrame(rows)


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


METRICS_CSV_COLUMNS = ("case", "solver", "metric", "value", "text", "unit")


def metrics_csv_frame(cr: CaseReport, units: dict) -> pd.DataFrame:
    """The tidy metrics.csv table of a report: one row per (solver, metric), columns
    :data:`METRICS_CSV_COLUMNS`. ``value`` is numeric (float64: booleans 1/0, missing NaN, an
    empty cell in the CSV), ``text`` holds the text entries (case label, path, filter, …; empty
    for a number), so the CSV reads back with a float ``value`` column."""
    rows = []
    for e in cr.available:
        for k, v in e.analysis.metrics.items():
            numeric = isinstance(v, (bool, np.bool_, int, float, np.integer, np.floating))
            if k == "path" and v:     # the file's name, never the folder it sat in on the machine that ran it
                v = Path(str(v)).name
            rows.append({"case": cr.label, "solver": e.solver, "metric": k,
                         "value": float(v) if numeric else math.nan,
                         "text": "" if numeric or v is None else str(v), "unit": units.get(k, "")})
    return pd.DataFrame(rows, columns=list(METRICS_CSV_COLUMNS)).astype({"value": "float64"})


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
