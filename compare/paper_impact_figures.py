"""The founding paper's Figs 4, 5 and 6 (compare.paper_figures) redrawn from our result files: the
x-velocity field (m/s) on one x–z grid (m) during propagation and impact (:func:`fig4_velocity`), the
colour bands before and after the impact with their compression ratio (1) and shear angle (°)
(:func:`fig5_bands`), and the normal force on the retaining wall per unit width (kN/m) against time
since release (s) with the experiment's maximum (:func:`fig6_force`). Each returns a
:class:`compare.paper_common.PaperFigure` (figure open, not saved) or None when nothing can be drawn.

Like compare.paper_figures, this module never imports :mod:`compare.report` (the report imports it).
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import kinematics, references  # noqa: E402
from .paper_common import (FS, FS_LABEL, PaperFigure, _case, _colours, _deg, _deg0, _draw_chute, _f,  # noqa: E402
                           _label, _m, _missing_note, _name, _no_snap_note, _order, _paper_pair, _style, _verdict, _with_snaps)
from .paper_measures import (MIN_CELL_FILL, N_STRIPS, band_deformation, front_motion,  # noqa: E402
                             last_snapshot_before, match_points, nearest_snapshot, snapshot_times, velocity_field)


SIMILAR_THICKNESS = 0.25
"""Fig. 4: thicknesses within ±25 % of their mean count as "similar" (the paper's word; the
free-surface height of a flow a few grains deep is itself uncertain by about one grain, d50)."""


def fig4_velocity(analyses: dict) -> PaperFigure | None:
    """Paper Fig. 4: v_x binned on one x–z grid (cells max(d50, 10 mm) square; a cell counts with
    ≥ 10 % of a full cell's mass, :data:`MIN_CELL_FILL`), one colour scale, at three phases:
    ``prop`` = the common propagation time (each solver's snapshot nearest the last snapshot time
    before the earliest first contact of all solvers), ``contact`` = each solver's snapshot nearest
    its own first contact, ``peak`` = nearest its own peak-force time. Measures per solver s and
    phase p: ``s_p_time_s``, ``s_p_vx_max_m_s`` (largest cell mean), ``s_p_vx_mean_m_s``
    (mass-weighted mean of all points), ``s_p_x_fastest_m`` (x of that cell), ``s_p_front_x_m``
    (99 % mass front); at ``prop`` also ``s_length_m`` (x_0.99 − x_0.01), ``s_thickness_m``
    (mean free-surface height of the bins deeper than d50/2, as
    :func:`compare.kinematics.impact_state` measures the flow depth) and ``s_front_vx_m_s``
    (front 10 %). Verdict: "similar thickness, DEM longer with a faster front" holds when the
    thicknesses are within ±25 % of their mean, L_DEM > L_MPM and front v_x DEM > MPM."""
    solvers = _order(analyses)
    have = _with_snaps(analyses, solvers)
    if not have:
        return None
    case = _case(analyses, have)
    g, mat = case.geometry, case.material
    rho = kinematics.bulk_density(case)
    arrs = [analyses[s].force.arrival for s in have if math.isfinite(analyses[s].force.arrival)]
    ref = analyses[have[0]].result
    times0 = snapshot_times(ref)
    if arrs:
        before = times0[times0 <= min(arrs) + 1e-12]
        t_prop = float(before[-1]) if len(before) else float(times0[0])
    else:
        t_prop = float(times0[-1]) / 2
    phases = [("prop", "propagation"), ("contact", "first contact"), ("peak", "peak force")]
    want = {}
    for s in have:
        fa = analyses[s].force
        want[s] = {"prop": t_prop, "contact": fa.arrival, "peak": fa.t_peak}
    cell = max(mat.d50_m, 0.01)
    x_edges = np.arange(0.0, g.chute_length_m + 0.5 * cell, cell)
    ztop = max(1.3 * g.sample_height_m, (g.wall_height_m or 0) * 1.15)
    z_edges = np.arange(0.0, ztop + 0.5 * cell, cell)
    fields, meas, snaps = {}, {}, {}
    for s in have:
        r = analyses[s].result
        for p, _ in phases:
            sn = nearest_snapshot(r, want[s][p])
            if sn is None:
                continue
            vx, mass = velocity_field(sn, x_edges, z_edges, rho, r.channel_width_m)
            fields[s, p], snaps[s, p] = vx, sn
            m = np.asarray(sn["mass_kg"], float)
            v = np.asarray(sn["velocity_m_s"], float)[:, 0]
            meas[f"{s}_{p}_time_s"] = sn.time_s
            if np.isfinite(vx).any():
                j, i = np.unravel_index(np.nanargmax(vx), vx.shape)
                meas[f"{s}_{p}_vx_max_m_s"] = float(vx[j, i])
                meas[f"{s}_{p}_x_fastest_m"] = float(0.5 * (x_edges[i] + x_edges[i + 1]))
            else:
                meas[f"{s}_{p}_vx_max_m_s"] = meas[f"{s}_{p}_x_fastest_m"] = math.nan
            meas[f"{s}_{p}_vx_mean_m_s"] = float(np.sum(m * v) / np.sum(m))
            meas[f"{s}_{p}_front_x_m"] = kinematics.front_position(sn)
        sn = snaps.get((s, "prop"))
        if sn is not None:
            fm = front_motion(sn)
            df = kinematics.bin_snapshot(sn, kinematics.case_grid(case), rho, r.channel_width_m)
            deep = df.depth_mass_m >= mat.d50_m / 2
            meas[f"{s}_length_m"] = fm["length_m"]
            meas[f"{s}_thickness_m"] = float(df.surface_m[deep].mean()) if deep.any() else math.nan
            meas[f"{s}_front_vx_m_s"] = fm["front_vx_m_s"]
    occ_rows = [int(np.nonzero(np.isfinite(f).any(axis=1))[0][-1]) for f in fields.values() if np.isfinite(f).any()]
    if occ_rows:   # crop the empty sky: two cells above the highest counted cell
        ztop = min(ztop, float(z_edges[min(len(z_edges) - 1, max(occ_rows) + 3)]))
    vals = np.concatenate([f[np.isfinite(f)] for f in fields.values()] or [np.zeros(1)])
    vmin, vmax = min(0.0, float(vals.min())), max(float(vals.max()), 1e-6)
    panel_w = 8.4 / len(solvers)
    fig, axes = plt.subplots(len(phases), len(solvers), squeeze=False, sharex=True, sharey=True,
                             figsize=(10, 0.8 + len(phases) * (0.55 + panel_w * ztop / g.chute_length_m)),
                             layout="constrained")
    im = None
    for j, s in enumerate(solvers):
        for i, (p, pname) in enumerate(phases):
            ax = axes[i, j]
            _draw_chute(ax, g)
            if (s, p) in fields:
                im = ax.pcolormesh(x_edges, z_edges, np.ma.masked_invalid(fields[s, p]), cmap="viridis",
                                   vmin=vmin, vmax=vmax, rasterized=True)
                ax.set_title(f"{_name(s)}, {pname}\nt = {snaps[s, p].time_s:.3g} s, max "   # two lines: three
                             f"{_f(meas[f'{s}_{p}_vx_max_m_s'])} m/s", fontsize=FS)             # columns ran together
            else:
                why = "no snapshots" if s not in have else f"no {pname} time"
                ax.text(0.5, 0.5, f"{_name(s)}: {why}", transform=ax.transAxes, ha="center",
                        va="center", color="0.4", fontsize=FS)
            ax.set_aspect("equal")
            ax.set_xlim(0, g.chute_length_m)
            ax.set_ylim(0, ztop)
            if j == 0:
                ax.set_ylabel("z (m)")
            if i == len(phases) - 1:
                ax.set_xlabel("x along the chute (m)")
            _style(ax)
    if im is not None:
        cb = fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.9, pad=0.01)
        cb.set_label("mass-weighted mean v_x (m/s)", fontsize=FS_LABEL)
        cb.ax.tick_params(labelsize=FS)
    fig.suptitle(f"{_label(analyses, have)}: x-velocity field (cells {cell * 1e3:.3g} mm, all points across the "
                 "width)", fontsize=FS_LABEL)
    parts = [f"{_name(s)} {_m(meas.get(f'{s}_length_m'))} long (98 % of the mass), "
             f"{_m(meas.get(f'{s}_thickness_m'))} thick, front-10 % v_x {_f(meas.get(f'{s}_front_vx_m_s'))} m/s "
             f"(fastest cell {_f(meas.get(f'{s}_prop_vx_max_m_s'))} m/s at x = {_m(meas.get(f'{s}_prop_x_fastest_m'))}"
             f", front at {_m(meas.get(f'{s}_prop_front_x_m'))})" for s in have]
    peaks = [f"{_name(s)} {_f(meas.get(f'{s}_peak_vx_max_m_s'))} m/s at {_f(meas.get(f'{s}_peak_time_s'))} s"
             for s in have]
    if all(k in meas for k in ("dem_length_m", "mpm_length_m")):
        th_d, th_m = meas["dem_thickness_m"], meas["mpm_thickness_m"]
        similar = abs(th_d - th_m) <= SIMILAR_THICKNESS * 0.5 * (th_d + th_m)
        longer = meas["dem_length_m"] > meas["mpm_length_m"]
        faster = meas["dem_front_vx_m_s"] > meas["mpm_front_vx_m_s"]
        meas["thickness_ratio_dem_mpm"] = th_d / th_m if th_m > 0 else math.nan
        meas["length_ratio_dem_mpm"] = meas["dem_length_m"] / meas["mpm_length_m"]
        tail = (f"; thickness {'similar' if similar else 'not similar'} "
                f"(DEM/MPM {_f(meas['thickness_ratio_dem_mpm'])}),"
                f" DEM {'longer' if longer else 'not longer'} (×{_f(meas['length_ratio_dem_mpm'])}) and its front "
                f"{'faster' if faster else 'not faster'}, so the paper's 'similar thickness, longer DEM flow with "
                f"faster front' {_verdict([similar, longer, faster])}")
    else:
        tail = "; the DEM-vs-MPM contrast cannot be checked" + _missing_note(have)
    finding = (f"At the common propagation time {t_prop:.3g} s: " + "; ".join(parts)
               + "; largest cell v_x near the peak force " + ", ".join(peaks) + tail
               + _no_snap_note(analyses, solvers) + ".")
    caption = ("Mass-weighted mean x-velocity v_x (m/s) on one x–z grid of "
               f"{cell * 1e3:.3g} mm cells (a cell is drawn when it holds ≥ {MIN_CELL_FILL:g} of a full cell's "
               "mass ρ_bulk·W·dx·dz), one colour scale for all panels. Rows: the common propagation time (the last "
               "snapshot before the earliest first contact), each solver's own first contact and peak force "
               "(nearest snapshots: " + "; ".join(
                   f"{_name(s)} " + ", ".join(f"{meas[f'{s}_{p}_time_s']:.3g}" for p, _ in phases
                                              if f"{s}_{p}_time_s" in meas) + " s" for s in have) + ").")
    return PaperFigure("fig4_velocity", "Paper Fig. 4 — x-velocity field during propagation and impact", fig,
                       caption, finding, meas)


def fig5_bands(analyses: dict, n_strips: int = N_STRIPS) -> PaperFigure | None:
    """Paper Fig. 5: points coloured by x strips of the last snapshot before first contact, the
    same points (matched by id) at the peak force and at the end. Measures per solver s
    (:func:`band_deformation`, before → end): ``s_before_s``, ``s_after_s``,
    ``s_compression_median``, ``s_shear_deg_median``, ``s_bow_median_m``, ``s_strips_measured``,
    ``s_kept_fraction``, ``s_matched_by_id`` (1/0); before → peak: ``s_peak_compression_median``,
    ``s_peak_shear_deg_median``. Verdict: "DEM compressed, MPM sheared" holds when
    c_DEM < c_MPM and |γ_MPM| > |γ_DEM| (medians over the strips)."""
    solvers = _order(analyses)
    have = _with_snaps(analyses, solvers)
    if not have:
        return None
    case = _case(analyses, have)
    g = case.geometry
    x_max = g.wall_x_m if g.retaining_wall else None
    meas, bands, rows, notes = {}, {}, {}, []
    for s in have:
        ra = analyses[s]
        r = ra.result
        b = last_snapshot_before(r, ra.force.arrival)
        if b is None:
            notes.append(f"{_name(s)} never reaches the wall (no first contact): not banded")
            continue
        a = r.snapshots[-1]
        pk = nearest_snapshot(r, ra.force.t_peak)
        bd = band_deformation(b, a, n_strips, x_max)
        bands[s] = bd
        rows[s] = [("before impact", b), ("peak force", pk), ("end", a)]
        bp = band_deformation(b, pk, n_strips, x_max)
        meas.update({f"{s}_before_s": b.time_s, f"{s}_after_s": a.time_s, f"{s}_peak_s": pk.time_s,
                     f"{s}_compression_median": bd.median_compression, f"{s}_shear_deg_median": bd.median_shear_deg,
                     f"{s}_bow_median_m": bd.median_bow_m, f"{s}_strips_measured": float(bd.measured),
                     f"{s}_kept_fraction": bd.kept_fraction, f"{s}_matched_by_id": float(bd.matched_by == "id"),
                     f"{s}_peak_compression_median": bp.median_compression,
                     f"{s}_peak_shear_deg_median": bp.median_shear_deg})
        if bd.matched_by != "id":
            notes.append(f"{_name(s)} points matched by {bd.matched_by} (no id field)")
        if b.time_s >= a.time_s:
            notes.append(f"{_name(s)}'s last snapshot is the one before impact: no deformation to measure")
    cmap = plt.get_cmap("tab10")
    shown = [s for s in solvers if s in bands] or solvers
    xs = [float(np.min(sn["position_m"][:, 0])) for s in bands for _, sn in rows[s]]
    x_lo = max(0.0, min(xs) - 0.02) if xs else 0.0
    x_hi = (g.wall_x_m + 0.03) if g.retaining_wall else g.chute_length_m
    zs = [float(np.max(sn["position_m"][:, 2])) for s in bands for _, sn in rows[s]]
    z_hi = 1.1 * max(zs) if zs else g.sample_height_m
    panel_w = 8.8 / len(shown)
    fig, axes = plt.subplots(3, len(shown), squeeze=False, sharex=True, sharey=True, layout="constrained",
                             figsize=(10, 0.8 + 3 * (0.55 + panel_w * (z_hi + 0.005) / (x_hi - x_lo))))
    for j, s in enumerate(shown):
        for i in range(3):
            ax = axes[i, j]
            _draw_chute(ax, g)
            if s not in bands:
                ax.text(0.5, 0.5, f"{_name(s)}: no bands", transform=ax.transAxes, ha="center", va="center",
                        color="0.4", fontsize=FS)
                continue
            bd = bands[s]
            what, sn = rows[s][i]
            if i == 0:
                pos, strip = np.asarray(sn["position_m"]), bd.strip
            else:
                ib, ia, _ = match_points(rows[s][0][1], sn)
                pos = np.asarray(sn["position_m"])[ia]
                strip = bd.strip[ib]
            colours = np.where(strip[:, None] >= 0, np.array([cmap(k % 10) for k in np.maximum(strip, 0)]),
                               np.array(matplotlib.colors.to_rgba("0.8")))
            ax.scatter(pos[:, 0], pos[:, 2], c=colours, s=1.5 if len(pos) > 2000 else 5, linewidths=0,
                       rasterized=True)
            if i == 0:
                for e in bd.edges:
                    ax.axvline(e, color="0.6", lw=0.5)
            title = f"{_name(s)}, {what}\nt = {sn.time_s:.3g} s"   # two lines: three columns ran together
            if i > 0:
                bb = bd if i == 2 else band_deformation(rows[s][0][1], sn, n_strips, x_max)
                title += f", median c {_f(bb.median_compression)}, shear {_deg(bb.median_shear_deg)}°"
            ax.set_title(title, fontsize=FS)
            ax.set_aspect("equal")
            ax.set_xlim(x_lo, x_hi)
            ax.set_ylim(-0.005, z_hi)
            if j == 0:
                ax.set_ylabel("z (m)")
            if i == 2:
                ax.set_xlabel("x along the chute (m)")
            _style(ax)
    fig.suptitle(f"{_label(analyses, have)}: colour bands (x strips before impact, followed by point id)",
                 fontsize=FS_LABEL)
    parts = [f"{_name(s)} ({meas[f'{s}_before_s']:.3g} → {meas[f'{s}_after_s']:.3g} s, "
             f"{int(meas[f'{s}_strips_measured'])} strips): width ratio {_f(meas[f'{s}_compression_median'])}, shear "
             f"{_deg(meas[f'{s}_shear_deg_median'])}°, bow {_f(meas[f'{s}_bow_median_m'] * 1e3)} mm" for s in bands]
    pair = _paper_pair(bands)
    if pair:
        cd, cm = meas[f"{pair[0]}_compression_median"], meas[f"{pair[1]}_compression_median"]
        gd, gm = (abs(_deg0(meas[f"{p}_shear_deg_median"])) for p in pair)   # round-off is no shear
        comp, shear = cd < cm, gm > gd
        tail = (f"; DEM {'is' if comp else 'is not'} compressed more than MPM and MPM "
                f"{'is' if shear else 'is not'} sheared more than DEM, so the paper's 'DEM strips compressed "
                f"normal to the wall, MPM strips sheared' {_verdict([comp, shear])}")
    else:
        tail = "; the DEM-vs-MPM contrast cannot be checked" + _missing_note(list(bands))
    finding = ("Strip deformation from just before impact to the end (medians over the strips): "
               + "; ".join(parts or ["no solver has a snapshot before first contact"]) + tail
               + "".join(f" ({n_})" for n_ in notes) + _no_snap_note(analyses, solvers) + ".")
    caption = (f"Points coloured by {n_strips} equal-width x strips (normal to the chute base) of the last snapshot "
               "before first contact (grey: the 1 % mass tails and points lost or over the wall later), the same "
               "points (matched by id) at the snapshot nearest the peak force and at the end; times: "
               + "; ".join(f"{_name(s)} " + ", ".join(f"{sn.time_s:.3g}" for _, sn in rows[s]) + " s" for s in bands)
               + ". Per strip: width ratio = width along x after / before (residual spread about the strip's "
                 "least-squares line x(z)), shear = atan(Δ dx/dz) from the base-normal (> 0: top towards the wall), "
                 "bow = mid-height offset of a quadratic fit from its chord (> 0: towards the wall).")
    return PaperFigure("fig5_bands", "Paper Fig. 5 — colour bands before and after the impact", fig, caption,
                       finding, meas)


def fig6_force(analyses: dict) -> PaperFigure | None:
    """Paper Fig. 6: normal force on the retaining wall per unit width (kN/m) of each solver, raw
    (faint) and filtered (bold, :func:`compare.signals.analyse_force`), with the experiment's
    measured maximum. Measures per solver s: ``s_peak_kN_m``, ``s_t_peak_s``, ``s_static_kN_m``,
    ``s_peak_static_ratio`` and ``s_peak_over_measured``; ``measured_peak_kN_m``,
    ``measured_applies`` (1: full-size case, 0: reduced variant, orientation only). Paper checks,
    by the case's inclination: θ ≥ 35° (its 40° test) a peak above the static force in both
    (peak/static > 1 + the plateau band's relative tolerance) and MPM's peak above DEM's; θ < 35°
    (its 30° test) a rise to a constant (peak/static ≤ 1 + tolerance) in both and MPM's peak below
    DEM's; for a full-size case both peaks above the experiment's maximum."""
    solvers = _order(analyses)
    if not solvers:
        return None
    case = _case(analyses, solvers)
    if not case.geometry.retaining_wall:
        return None
    col = _colours(solvers)
    meas_ref = references.for_case(case)
    fig, ax = plt.subplots(figsize=(9, 4.8))
    meas, parts = {}, []
    tol = None
    for s in solvers:
        fa = analyses[s].force
        tol = fa.settings.get("plateau_rel_tol", 0.1) if tol is None else tol
        ax.plot(fa.t, fa.raw, color=col[s], lw=0.6, alpha=0.3)
        ax.plot(fa.t, fa.filtered, color=col[s], lw=2.0,
                label=f"{_name(s)}: peak {fa.peak:.3g} kN/m at {fa.t_peak:.3f} s, static {fa.static:.3g} kN/m")
        ax.plot([fa.t_peak], [fa.peak], "v", color=col[s], ms=8)
        p = fa.plateau
        ax.hlines(p.value, p.t_start, p.t_end, colors=col[s], linestyles=":", lw=2)
        ratio = fa.peak / p.value if p.value > 0 else math.nan
        meas.update({f"{s}_peak_kN_m": fa.peak, f"{s}_t_peak_s": fa.t_peak, f"{s}_static_kN_m": p.value,
                     f"{s}_peak_static_ratio": ratio,
                     f"{s}_peak_over_measured": fa.peak / meas_ref.peak_kN_m if meas_ref else math.nan})
        parts.append(f"{_name(s)} peak {fa.peak:.3g} kN/m at {fa.t_peak:.3f} s, {_f(ratio)} × its static "
                     f"{p.value:.3g} kN/m" + ("" if p.found else " (plateau not reached)"))
    if meas_ref is not None:
        ax.axhline(meas_ref.peak_kN_m, color="k", ls="--", lw=1.2, label=meas_ref.label())
        meas["measured_peak_kN_m"] = meas_ref.peak_kN_m
        meas["measured_applies"] = float(meas_ref.applies)
    top = max([meas[f"{s}_peak_kN_m"] for s in solvers] + ([meas_ref.peak_kN_m] if meas_ref else []))
    ax.set_ylim(min(0.0, min(float(np.nanmin(analyses[s].force.filtered)) for s in solvers)) - 0.02 * top,
                1.25 * max(top, 1e-6))
    ax.set_xlabel("time since release t (s)")
    ax.set_ylabel("normal force on the retaining wall (kN/m)")
    ax.set_title(f"{_label(analyses, solvers)}: wall normal force per unit width; "
                 f"{analyses[solvers[0]].force.settings.get('filter', '')}", fontsize=FS)
    # below the axes: inside, it covered the DEM plateau of chute_30 (issue 30 item 3)
    ax.legend(fontsize=FS, loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=3.9, ncol=1)
    ax.grid(alpha=0.3)
    _style(ax)
    fig.tight_layout()
    theta = case.geometry.inclination_deg or 0.0
    if meas_ref is not None:
        exp = (f"; the experiment's maximum is {meas_ref.peak_kN_m:g} kN/m"
               + ("" if meas_ref.applies else f" (the full-size test; this reduced variant '{case.variant}' is "
                  "compared with it for orientation only)"))
    else:
        exp = "; no measured maximum for this case"
    if "dem_peak_kN_m" in meas and "mpm_peak_kN_m" in meas:
        rd, rm = meas["dem_peak_static_ratio"], meas["mpm_peak_static_ratio"]
        pd_, pm = meas["dem_peak_kN_m"], meas["mpm_peak_kN_m"]
        lim = 1.0 + tol
        if theta >= 35.0:
            checks = {"a peak above the static force in DEM": rd > lim, "in MPM": rm > lim,
                      "MPM's peak above DEM's": pm > pd_}
            what = f"the paper's 40° observation (a peak above the static force, > {lim:g} ×, in both; MPM higher)"
        else:
            checks = {"a rise to a constant in DEM": rd <= lim, "in MPM": rm <= lim,
                      "MPM's peak below DEM's": pm < pd_}
            what = (f"the paper's 30° observation (a rise to a constant, peak ≤ {lim:g} × static, in both; "
                    "MPM lower)")
        if meas_ref is not None and meas_ref.applies:
            checks["both above the experiment"] = pd_ > meas_ref.peak_kN_m and pm > meas_ref.peak_kN_m
            what = what[:-1] + "; both above the experiment)"
        verdict = _verdict(checks.values())
        failed = [k for k, v in checks.items() if not v]
        tail = f"; {what} {verdict}" + (f" (not met: {', '.join(failed)})" if failed and verdict != "does not hold"
                                        else "")
    else:
        tail = "; the paper's DEM-vs-MPM comparison cannot be checked" + _missing_note(solvers)
    finding = "Normal force on the retaining wall (filtered): " + "; ".join(parts) + exp + tail + "."
    caption = ("Normal force exerted by the grains on the retaining wall per unit channel width (kN/m; each "
               "model's force divided by its own width) against time since release: raw (faint), filtered (bold), "
               "peak (▼), static plateau (dotted, over its window), the experiment's measured maximum (dashed"
               + ("" if meas_ref is None or meas_ref.applies else "; full-size test, orientation only") + ").")
    return PaperFigure("fig6_force", "Paper Fig. 6 — normal force on the retaining wall", fig, caption, finding,
                       meas)
