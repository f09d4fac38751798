"""The chute report's five figures, each ``fig_<name>(cr: CaseReport)`` → PNG bytes
(:class:`compare.figure_output.FigureBytes`, with its SVG) or None where the figure does not apply,
and :data:`FIGURES`, their ``(name, fn, caption)`` in page order:

- :func:`fig_force`: the normal force on the retaining wall per unit width (kN/m) against time since
  release (s): raw, filtered, peak, static plateau, the experiment's maximum, the design band, an
  ensemble's min–max band (:func:`ensemble_force_band`); right: aligned at first contact;
- :func:`fig_pressure`: the wall pressure per height bin (kPa against z in m) at the peak and at rest;
- :func:`fig_snapshots`: side views (x–z, m) of all points coloured by speed (m/s) at the same times
  (:func:`snapshot_times`, s);
- :func:`fig_profiles`: the free-surface profiles h(x, t) (m) of each solver;
- :func:`fig_deadzone`: the dead zone's length and height (m) and area (cm² per unit width) over time,
  and the time-averaged speed (m/s) shortly after the peak on an x–z map.

The founding paper's Figs 2–6 are drawn by :mod:`compare.paper_figures`. Re-exported by
:mod:`compare.report`.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

from granbench.cases import derived  # noqa: E402
from granbench.cases.solvers import descriptors  # noqa: E402

from . import kinematics, references  # noqa: E402
from .names import COLORS, NAMES  # noqa: E402
from .report_model import CaseReport, SolverEntry  # noqa: E402


def _png(fig):
    """The report's PNG + SVG writer (:func:`compare.figure_output._png`), looked up as
    ``compare.report._png`` each time a figure is finished: the figures lived in compare.report, and a
    replacement of ``report._png`` (the report tests' spy on every figure) must still see them all."""
    from . import report
    return report._png(fig)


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
        x_span = float(zb.x_edges[-1] - zb.x_edges[0])
        narrow = z_hi is not None and x_span < 0.6 * z_hi   # drawn at most about half as wide as high
        if pick:
            # below the axes, clear of the tick and axis labels (the pad is in font sizes; rotated ticks: more)
            ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=5.6 if narrow else 3.9,
                      ncol=2 if len(panel) <= 2 else 1, title="dead-zone outline", title_fontsize=9)
        if z_hi is not None:
            ax.set_ylim(0, z_hi)
        ax.set_aspect("equal", adjustable="box")
        if narrow:   # an equal-aspect map of a short deposit is narrow: its x tick labels ran together
            ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(nbins=3, min_n_ticks=2))
            ax.tick_params(axis="x", labelrotation=90)   # ("0.2250.250" under a small impact block's map)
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
