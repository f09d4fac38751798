"""The figures of a bodies report, each ``fig_<name>(cr: BodiesCaseReport)`` → PNG bytes (with its
SVG, compare.figure_output.FigureBytes) or None where it does not apply; :data:`FIGURES` {name: (fn,
caption)} and :data:`KIND_FIGURES`, the figures of each kind of case in page order:

- :func:`fig_torque`: the drive torque (N·m) against time since release (s), raw and filtered, the
  steady window and mean, the drum's moment balance, a fixed body's reaction;
- :func:`fig_repose`: the drum's cross-section (mm) coloured by speed (m/s) with the fitted free
  surface, and its angle of repose (°) over time;
- :func:`fig_mixing`: the Lacey mixing index (1) over time;
- :func:`fig_topview`: the mixer's grains from above (mm) at the start and the end, with the blades;
- :func:`fig_bounce`: the sphere pairs' gap (µm) and vertical velocity (m/s) over time (ms), and each
  bounce's rebound ratio against e_n² (%).

Re-exported by :mod:`compare.report_bodies`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granbench.cases.bodies import reference_direction, travel, unit  # noqa: E402
from granbench.cases.solvers import find  # noqa: E402

from . import bodies as B  # noqa: E402
from .bodies_analysis import _gravity_bound, _rotating, _snap_times, drum_body  # noqa: E402
from .bodies_tables import _pm  # noqa: E402
from .names import COLORS, NAMES  # noqa: E402


if TYPE_CHECKING:  # the annotations only (report_bodies imports this module)
    from .report_bodies import BodiesCaseReport


PAIR_COLORS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")


def _png(fig):
    """The report's PNG + SVG writer, looked up as ``compare.report_bodies._png`` each time a figure is
    finished: the figures lived in compare.report_bodies, and a replacement of ``report_bodies._png``
    (the bodies report tests' spy on every figure) must still see them all."""
    from . import report_bodies
    return report_bodies._png(fig)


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
