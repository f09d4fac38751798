"""The founding paper's Figs 2 and 3 (compare.paper_figures) redrawn from our result files: the
sample at release (:func:`fig2_initial`: side view x–z in m; its length, heights and the
irregularity of its top, m) and deformed at t = :data:`PAPER_T_DEFORMED_S` (:func:`fig3_deformed`:
the mean v_x of its front against the rest, m/s). Each returns a
:class:`compare.paper_common.PaperFigure` (figure open, not saved) or None when nothing can be drawn.

Like compare.paper_figures, this module never imports :mod:`compare.report` (the report imports it).
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from .paper_common import (FS, FS_LABEL, PaperFigure, _case, _colours, _draw_chute, _f, _label,  # noqa: E402
                           _missing_note, _name, _no_snap_note, _order, _paper_pair, _style, _verdict, _with_snaps)
from .paper_measures import front_motion, nearest_snapshot, point_half_size, sample_shape, snapshot_times  # noqa: E402


PAPER_T_DEFORMED_S = 0.24
"""The time of the paper's Fig. 3 (s since release)."""


SHAPE_TOL_M = 1e-6
"""Fig. 2: heights or roughnesses differing by less than 1 µm count as equal (rounding, not shape)."""
HOMOGENEOUS_TOL = 0.25
"""Fig. 3: a front/rest mean-v_x ratio within 1 ± 0.25 counts as "deforms homogeneously" and one
above 1.25 as "a front wedge runs ahead" (the paper's words are qualitative; the threshold is ours)."""


def fig2_initial(analyses: dict) -> PaperFigure | None:
    """Paper Fig. 2: the t = 0 sample of each solver overlaid (side view x–z). Measures per
    solver s: ``s_length_m``, ``s_height_mean_m``, ``s_height_max_m``, ``s_top_std_m``,
    ``s_top_bulge_m``, ``s_centroid_x_m``, ``s_centroid_z_m`` (:func:`sample_shape`, top bins of
    width d50) and ``height_diff_m`` = DEM − MPM mean height. Verdict: the paper's "DEM sample
    taller with an irregular top than MPM's box" holds when the DEM mean height and top std both
    exceed MPM's (by more than :data:`SHAPE_TOL_M`), partly when one does."""
    solvers = _order(analyses)
    have = _with_snaps(analyses, solvers)
    if not have:
        return None
    case = _case(analyses, have)
    g = case.geometry
    col = _colours(solvers)
    fig, (ax, axz) = plt.subplots(1, 2, figsize=(10, 4.8), gridspec_kw={"width_ratios": [1, 1.5]})
    meas, parts, shapes = {}, [], {}
    for s in have:
        r = analyses[s].result
        sn = r.snapshots[0]
        hs = point_half_size(sn, r)
        sh = sample_shape(sn, hs, max(case.material.d50_m, 0.005))
        shapes[s] = sh
        for k, v in sh.items():
            if not k.startswith("_"):
                meas[f"{s}_{k}"] = float(v)
        p = sn["position_m"]
        kind = "grains" if "radius_m" in sn.fields else "points"
        if kind == "grains":
            ec = EllipseCollection(2 * hs, 2 * hs, np.zeros(len(hs)), units="xy", offsets=p[:, [0, 2]],
                                   offset_transform=ax.transData, facecolors=col[s], edgecolors="none",
                                   alpha=0.18)
            ec.set_rasterized(True)
            ax.add_collection(ec)
        else:
            ax.scatter(p[:, 0], p[:, 2], s=1.0, color=col[s], alpha=0.5, linewidths=0, rasterized=True)
        x0 = sh["_edges"][0]
        for a in (ax, axz):
            a.add_patch(Rectangle((x0, 0), sh["length_m"], sh["height_max_m"], fill=False, ls="--", lw=1.3,
                                  ec=col[s]))
            a.stairs(np.nan_to_num(sh["_top"]), sh["_edges"], color=col[s], lw=2.2, baseline=None,
                     label=(f"{_name(s)} ({kind}, t = {sn.time_s:.2g} s): top mean {sh['height_mean_m']:.3f} m, "
                            f"std {sh['top_std_m'] * 1e3:.1f} mm") if a is axz else None)
        ax.plot([sh["centroid_x_m"]], [sh["centroid_z_m"]], "+", color=col[s], ms=14, mew=2)
        parts.append(f"{_name(s)} {sh['length_m']:.3f} m long, top {sh['height_mean_m']:.3f} m mean "
                     f"({sh['height_max_m']:.3f} m max, std {sh['top_std_m'] * 1e3:.1f} mm, bulge "
                     f"{sh['top_bulge_m'] * 1e3:+.1f} mm), centroid ({sh['centroid_x_m']:.3f}, "
                     f"{sh['centroid_z_m']:.3f}) m")
    xmax = max(sh["_edges"][-1] for sh in shapes.values())
    zmax = max(sh["height_max_m"] for sh in shapes.values())
    zlo = min(float(np.nanmin(sh["_top"])) for sh in shapes.values())
    for a in (ax, axz):
        a.axvline(g.gate_x_m, color="0.5", ls=":", lw=1.2, label=f"gate x = {g.gate_x_m:g} m" if a is axz else None)
        a.plot([0, g.gate_x_m], [g.sample_height_m] * 2, color="k", ls=":", lw=1.2,
               label=f"case sample box {g.gate_x_m:g} × {g.sample_height_m:g} m" if a is axz else None)
        a.axhline(0, color="0.3", lw=1)
        a.set_xlim(-0.02 * xmax, 1.05 * xmax)
        a.set_xlabel("x along the chute (m)")
        _style(a)
    ax.set_ylim(-0.01 * zmax, 1.1 * zmax)
    ax.set_aspect("equal")
    ax.set_ylabel("z normal to the base (m)")
    ax.set_title("side view, all points across the width", fontsize=FS_LABEL)
    span = max(zmax - zlo, 0.2 * case.material.d50_m, 1e-3)
    axz.set_ylim(zlo - 0.6 * span, zmax + 1.6 * span)
    axz.set_ylabel("top of the sample z (m)")
    axz.set_title("upper surface (vertical scale exaggerated)", fontsize=FS_LABEL)
    axz.legend(fontsize=FS, loc="upper center", ncol=1)
    axz.grid(alpha=0.3)
    fig.suptitle(f"{_label(analyses, have)}: initial sample", fontsize=FS_LABEL)
    fig.tight_layout()
    pair = _paper_pair(shapes)
    if pair:
        d, m = shapes[pair[0]], shapes[pair[1]]
        meas["height_diff_m"] = d["height_mean_m"] - m["height_mean_m"]
        taller = meas["height_diff_m"] > SHAPE_TOL_M
        rougher = d["top_std_m"] > m["top_std_m"] + SHAPE_TOL_M
        verdict = _verdict([taller, rougher])
        tail = (f"; the DEM top is {abs(meas['height_diff_m']) * 1e3:.1f} mm "
                f"{'higher' if meas['height_diff_m'] > 0 else 'lower'} on average and "
                f"{'rougher' if rougher else 'not rougher'} than MPM's, so the paper's "
                f"'DEM sample taller with an irregular top than the MPM box' {verdict}")
    else:
        tail = "; the paper's DEM-vs-MPM difference cannot be checked" + _missing_note(have)
    finding = "At t = 0: " + "; ".join(parts) + tail + _no_snap_note(analyses, solvers) + "."
    caption = ("Initial sample (first snapshot, t = 0 s), side view x–z of all points across the width: DEM "
               "grains drawn at their true radius, MPM points as dots; thick steps: the top of the sample per "
               "x-bin of width d50 (highest point top z + r), dashed box: its length × largest height, +: mass "
               "centroid; lengths in m.")
    return PaperFigure("fig2_initial", "Paper Fig. 2 — initial shape of the sample, DEM vs MPM", fig, caption,
                       finding, meas)


def fig3_deformed(analyses: dict, t_target: float = PAPER_T_DEFORMED_S) -> PaperFigure | None:
    """Paper Fig. 3: the sample at the snapshot nearest t = 0.24 s, points coloured by v_x.
    Measures per solver s (:func:`front_motion`): ``s_time_s`` (snapshot used), ``s_front_ratio``,
    ``s_front_vx_m_s``, ``s_rest_vx_m_s``, ``s_vx_cv``, ``s_disp_ratio``, ``s_length_m``.
    Verdict: "DEM homogeneous, MPM front wedge faster" holds when |R_DEM − 1| < |R_MPM − 1|,
    |R_DEM − 1| ≤ 0.25 and R_MPM > 1.25 (R = front_ratio, :data:`HOMOGENEOUS_TOL`), partly when
    some of the three do."""
    solvers = _order(analyses)
    have = _with_snaps(analyses, solvers)
    if not have:
        return None
    case = _case(analyses, have)
    g = case.geometry
    meas, parts, fm, snaps = {}, [], {}, {}
    notes = []
    for s in have:
        ra = analyses[s]
        r = ra.result
        times = snapshot_times(r)
        sn = nearest_snapshot(r, t_target)
        snaps[s] = sn
        fm[s] = front_motion(sn, r.snapshots[0])
        meas[f"{s}_time_s"] = sn.time_s
        for k, v in fm[s].items():
            meas[f"{s}_{k}"] = float(v)
        dt = float(np.median(np.diff(times))) if len(times) > 1 else math.inf
        if times[-1] < t_target - 0.5 * dt:
            notes.append(f"{_name(s)}'s snapshots end at {times[-1]:.3g} s, before {t_target:g} s (the last is used)")
        arr = ra.force.arrival
        if math.isfinite(arr) and sn.time_s > arr:
            notes.append(f"{_name(s)} at {sn.time_s:.3g} s is already past its first contact ({arr:.3f} s)")
        parts.append(f"{_name(s)} at {sn.time_s:.3g} s: front-10 % v_x {fm[s]['front_vx_m_s']:.3g} m/s vs rest "
                     f"{fm[s]['rest_vx_m_s']:.3g} m/s (ratio {_f(fm[s]['front_ratio'])}, displacement ratio "
                     f"{_f(fm[s]['disp_ratio'])})")
    vs = np.concatenate([np.asarray(snaps[s]["velocity_m_s"])[:, 0] for s in have])
    vmin, vmax = min(0.0, float(np.min(vs))), max(float(np.max(vs)), 1e-6)
    n = len(solvers)
    x_hi = 1.1 * max(float(np.max(snaps[s]["position_m"][:, 0])) for s in have)
    z_hi = 1.15 * max(float(np.max(analyses[s].result.snapshots[0]["position_m"][:, 2])) for s in have)
    fig, axes = plt.subplots(n, 1, figsize=(9, 0.9 + n * (0.6 + 6.3 * (z_hi + 0.01) / (x_hi + 0.01))),
                             squeeze=False, sharex=True, layout="constrained")
    sc = None
    for ax, s in zip(axes[:, 0], solvers):
        _draw_chute(ax, g)
        if s not in snaps:
            ax.text(0.5, 0.5, f"{_name(s)}: no snapshots", transform=ax.transAxes, ha="center", va="center",
                    color="0.4", fontsize=FS)
        else:
            r = analyses[s].result
            sn, s0 = snaps[s], r.snapshots[0]
            p, p0 = sn["position_m"], s0["position_m"]
            ax.add_patch(Rectangle((p0[:, 0].min(), 0), np.ptp(p0[:, 0]), p0[:, 2].max(), fill=False, ls="--",
                                   ec="0.4", lw=1))
            o = np.argsort(p[:, 1])
            sc = ax.scatter(p[o, 0], p[o, 2], c=sn["velocity_m_s"][o, 0], s=1.5 if len(p) > 2000 else 5,
                            cmap="viridis", vmin=vmin, vmax=vmax, linewidths=0, rasterized=True)
            ax.axvline(fm[s]["front_x_m"], color="k", ls="--", lw=1.2)
            ax.text(fm[s]["front_x_m"], 0.97, " front 10 %\n of the mass", transform=ax.get_xaxis_transform(),
                    va="top", fontsize=FS)
            ax.set_title(f"{_name(s)}, t = {sn.time_s:.3g} s: front/rest mean v_x = {_f(fm[s]['front_ratio'])}",
                         fontsize=FS_LABEL)
        ax.set_aspect("equal")
        ax.set_xlim(-0.01, x_hi)
        ax.set_ylim(-0.01, z_hi)
        ax.set_ylabel("z (m)")
        _style(ax)
    axes[-1, 0].set_xlabel("x along the chute (m)")
    if sc is not None:
        cb = fig.colorbar(sc, ax=axes[:, 0].tolist(), shrink=0.9, pad=0.01)
        cb.set_label("v_x (m/s)", fontsize=FS_LABEL)
        cb.ax.tick_params(labelsize=FS)
    fig.suptitle(f"{_label(analyses, have)}: sample near t = {t_target:g} s (dashed box: the sample at t = 0)",
                 fontsize=FS_LABEL)
    pair = _paper_pair(fm)
    if pair:
        rd, rm = fm[pair[0]]["front_ratio"], fm[pair[1]]["front_ratio"]
        more = abs(rd - 1) < abs(rm - 1)
        homog = abs(rd - 1) <= HOMOGENEOUS_TOL
        wedge = rm > 1 + HOMOGENEOUS_TOL
        verdict = _verdict([more, homog, wedge])
        tail = (f"; DEM is {'more' if more else 'not more'} homogeneous than MPM by this measure, "
                + (f"homogeneous itself (ratio within 1 ± {HOMOGENEOUS_TOL:g})" if homog else
                   f"though not homogeneous itself (ratio outside 1 ± {HOMOGENEOUS_TOL:g})") + ", and "
                f"the MPM front {'does' if wedge else 'does not'} run ahead (ratio > {1 + HOMOGENEOUS_TOL:g}), so "
                f"the paper's 'homogeneous DEM, faster MPM front wedge' {verdict}")
    else:
        tail = "; the DEM-vs-MPM contrast cannot be checked" + _missing_note(have)
    finding = ("Near the paper's t = 0.24 s: " + "; ".join(parts) + tail
               + "".join(f" ({n_})" for n_ in notes) + _no_snap_note(analyses, solvers) + ".")
    caption = (f"Side view x–z at the snapshot nearest t = {t_target:g} s ("
               + ", ".join(f"{_name(s)} {snaps[s].time_s:.3g} s" for s in have)
               + "), points coloured by v_x (m/s, one scale); dashed line: the front 10 % of the mass (x ≥ its "
                 "0.9 mass quantile); dashed box: the sample at t = 0. Ratio = mass-weighted mean v_x of the front "
                 "over that of the rest (1: rigid block).")
    return PaperFigure("fig3_deformed", f"Paper Fig. 3 — the deformed sample at t = {t_target:g} s", fig,
                       caption, finding, meas)
