"""The column-collapse family report (issue 15, item 3): the tables, the figures (PNG + SVG) and
the page (HTML + Markdown) of the runs measured by :mod:`compare.column_measures`, whose module
doc defines every number shown. Re-exported by :mod:`compare.column_family`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from granbench.cases.solvers import find, order_key

from .column_measures import (A_SPLIT, DEFAULT_THRESHOLD, MIN_FIT_POINTS, PUBLISHED, PUBLISHED_EXPONENTS,
                              QUANTITIES, REST_KE_J_KG, REST_N_OUTPUTS, THRESHOLDS, NotAColumnCollapse,
                              family_fits, measure_run)


def runs_frame(runs) -> pd.DataFrame:
    """The table of every run (units in the headers)."""
    rows = []
    for r in sorted(runs, key=lambda r: (r.solver, r.a)):
        row = {"solver": r.solver.upper(), "a = H0/L0": f"{r.a:.3g}", "H0 (m)": f"{r.H0_m:.4g}",
               "H0 measured (m)": f"{r.H0_measured_m:.4g}", "L∞ (m)": f"{r.runout_m:.4g}",
               "(L∞−L0)/L0": f"{r.runout_norm:.3g}", "H∞/L0 (top)": f"{r.height_norm:.3g}",
               "max h/L0 (mass-equiv.)": f"{r.height_mass_m / r.L0_m:.3g}",
               "at rest? (max KE/M, J/kg)": ("yes" if r.at_rest else "NO") + f" ({r.rest['ke_last_max_J_kg']:.2g})",
               "rotational KE/M (J/kg)": "—" if not math.isfinite(r.rest.get("ke_rot_last_max_J_kg", math.nan))
               else f"{r.rest['ke_rot_last_max_J_kg']:.2g}"}
        for tau in sorted(r.sensitivity):
            row[f"(L−L0)/L0 at {tau * 100:g} %"] = f"{r.sensitivity[tau]:.3g}"
        row["flags"] = "; ".join(r.flags) or "—"
        row["result file"] = Path(r.path).name
        rows.append(row)
    return pd.DataFrame(rows)


def runs_csv_frame(runs) -> pd.DataFrame:
    """Numeric per-run table (runs.csv)."""
    rows = []
    for r in sorted(runs, key=lambda r: (r.solver, r.a)):
        row = {"solver": r.solver, "a": r.a, "H0_m": r.H0_m, "H0_measured_m": r.H0_measured_m, "L0_m": r.L0_m,
               "runout_m": r.runout_m, "runout_norm": r.runout_norm, "height_m": r.height_m,
               "height_mass_equivalent_m": r.height_mass_m,
               "height_norm": r.height_norm, "at_rest": r.at_rest, "ke_last_max_J_kg": r.rest["ke_last_max_J_kg"],
               "ke_rot_last_max_J_kg": r.rest.get("ke_rot_last_max_J_kg", math.nan),
               "rest_since_s": r.rest["rest_since_s"], "reaches_end": r.reaches_end, "mass_lost_kg": r.mass_lost_kg,
               "end_time_s": r.end_time_s, "bin_width_m": r.dx_m, "channel_width_m": r.width_m,
               "solver_version": r.solver_version, "result_file": Path(r.path).name}
        for tau, v in r.sensitivity.items():
            row[f"runout_norm_at_{tau * 100:g}pct"] = v
        rows.append(row)
    return pd.DataFrame(rows)


def fits_frame(runs) -> pd.DataFrame:
    rows = []
    for q, (sym, _) in QUANTITIES.items():
        for f in family_fits(runs, q):
            law = f["law"]
            rows.append({"quantity": sym, "solver": f["solver"].upper(), "a range": f["range"],
                         "points": f["points"],
                         "c ± se": f"{law.c:.3g} ± {law.se_c:.2g}" if law else "—",
                         "n ± se": f"{law.n:.3f} ± {law.se_n:.3f}" if law else "—",
                         "rms of ln y": f"{law.rms_log:.3f}" if law else "—",
                         "a fitted": f"{law.a_min:.3g}–{law.a_max:.3g}" if law else "—",
                         "published exponent": PUBLISHED_EXPONENTS[q],
                         "note": f["why"] or "—"})
    return pd.DataFrame(rows)


# ------------------------------------------------------------------ figures
def _style():
    from . import report as R     # DPI, FONTS, colours and the PNG + SVG writer of every report figure
    return R


def fig_laws(runs):
    """PNG (+ SVG) of :func:`laws_figure`; None without runs."""
    fig = laws_figure(runs)
    return None if fig is None else _style()._png(fig)


def laws_figure(runs):
    """Runout and final height against a (log–log): points, fits ± 1 se, published laws."""
    R = _style()
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 7.2))
    a_all = [r.a for r in runs if r.a > 0]
    if not a_all:
        plt.close(fig)
        return None
    agrid = np.geomspace(min(a_all) / 1.3, max(a_all) * 1.3, 100)
    for ax, q in zip(axes, QUANTITIES):
        sym, longname = QUANTITIES[q]
        for solver in sorted({r.solver for r in runs}):
            rs = sorted([r for r in runs if r.solver == solver], key=lambda r: r.a)
            d = find(solver)
            col, mk = R.COLORS[solver], (d.marker if d is not None else "^")
            y = np.array([r.runout_norm if q == "runout" else r.height_norm for r in rs])
            a = np.array([r.a for r in rs])
            ok = np.array([r.usable for r in rs], bool)
            if q == "runout":      # threshold sensitivity: 10 % … 1 % of L0 as a bar
                lo = np.array([np.nanmin(list(r.sensitivity.values())) for r in rs])
                hi = np.array([np.nanmax(list(r.sensitivity.values())) for r in rs])
                ax.vlines(a, lo, hi, color=col, lw=1.2, alpha=0.6)
            ax.plot(a[ok], y[ok], mk, color=col, ms=7, label=f"{R.NAMES[solver]} runs at rest")
            if (~ok).any():
                ax.plot(a[~ok], y[~ok], mk, mfc="none", color=col, ms=8,
                        label=f"{R.NAMES[solver]}: not at rest / past the end (not fitted)")
            for f in family_fits(runs, q):
                if f["solver"] != solver or f["law"] is None or f["range"] != "all a":
                    continue
                law = f["law"]
                ag = agrid[(agrid >= law.a_min / 1.15) & (agrid <= law.a_max * 1.15)]
                lo_b, hi_b = law.band(ag)
                ax.fill_between(ag, lo_b, hi_b, color=col, alpha=0.15, lw=0)
                ax.plot(ag, law.predict(ag), "-", color=col, lw=1.8,
                        label=f"{R.NAMES[solver]} fit {law.text()} (band ± 1 se)")
        for pub in PUBLISHED[q]:
            ax.plot(agrid, pub["fn"](agrid), "--", color="k", lw=1.2, label=pub["label"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        from matplotlib.ticker import FuncFormatter, NullFormatter
        for axis in (ax.xaxis, ax.yaxis):       # plain numbers (0.5, 1, 2, …), not 2×10⁰
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("aspect ratio a = H0/L0 (1)")
        ax.set_ylabel(f"{longname} (1)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize=9, ncol=1)
        ttl = (f"runout at h > {DEFAULT_THRESHOLD * 100:g} % L0; bars: thresholds "
               f"{min(THRESHOLDS) * 100:g}–{max(THRESHOLDS) * 100:g} % L0") if q == "runout" else \
            "final height: the top of the deposit (largest z + r)"
        ax.set_title(ttl)
    fig.tight_layout()
    return fig


def fig_profiles(runs):
    """PNG (+ SVG) of :func:`profiles_figure`; None without runs."""
    fig = profiles_figure(runs)
    return None if fig is None else _style()._png(fig)


def profiles_figure(runs):
    """Final deposit thickness profiles h(x)/L0 of every run, one column per solver; linear (top)
    and logarithmic (bottom, with the thresholds) thickness axes."""
    R = _style()
    import matplotlib.pyplot as plt
    solvers = sorted({r.solver for r in runs}, key=lambda s: (order_key(s), s))
    if not solvers:
        return None
    fig, axes = plt.subplots(2, len(solvers), figsize=(6.4 * len(solvers), 8.2), squeeze=False)
    cmap = plt.get_cmap("viridis")
    amax = max(r.a for r in runs)
    amin = min(r.a for r in runs)
    for k, solver in enumerate(solvers):
        rs = sorted([r for r in runs if r.solver == solver], key=lambda r: r.a)
        top, bot = axes[0, k], axes[1, k]
        xmax = 1.0
        for r in rs:
            t = 0.0 if amax == amin else math.log(r.a / amin) / math.log(amax / amin)
            col = cmap(0.9 * t)
            xs = r.centres_m / r.L0_m
            hs = r.h_m / r.L0_m
            lab = f"a = {r.a:.3g}: L∞ = {r.runout_m:.3g} m" + ("" if r.usable else " (flagged)")
            for ax in (top, bot):
                ax.plot(xs, hs, "-", color=col, lw=1.5, label=lab if ax is top else None)
                if math.isfinite(r.runout_m):
                    ax.plot([r.runout_m / r.L0_m], [DEFAULT_THRESHOLD], "v", color=col, ms=7)
            far = [v + 1.0 for v in r.sensitivity.values() if math.isfinite(v)]   # (L − L0)/L0 → L/L0
            xmax = max([xmax, *far])          # out to the lowest threshold's runout
        for tau in THRESHOLDS:
            main = tau == DEFAULT_THRESHOLD
            bot.axhline(tau, color="k", lw=1.2 if main else 0.7, ls="-" if main else ":")
            bot.text(0.01, tau, f" {tau * 100:g} % L0", transform=bot.get_yaxis_transform(), va="bottom",
                     fontsize=9)
        top.axhline(DEFAULT_THRESHOLD, color="k", lw=1.0, label=f"runout threshold {DEFAULT_THRESHOLD * 100:g} % L0")
        top.axvline(1.0, color="0.5", lw=0.8, ls="--", label="gate x = L0")
        hmax = max([float(np.max(r.h_m)) / r.L0_m for r in rs] + [0.1])
        top.set_ylim(0, 1.1 * hmax)
        bot.set_yscale("log")
        bot.set_ylim(0.3 * min(THRESHOLDS), 1.5 * hmax)
        for ax in (top, bot):
            ax.set_xlim(0, 1.08 * xmax + 0.3)
            ax.set_xlabel("x / L0 (1)")
            ax.set_ylabel("deposit thickness h / L0 (1)")
            ax.grid(alpha=0.3)
        top.set_title(f"{R.NAMES[solver]}: final deposits (mass-equivalent thickness, bins {rs[0].dx_m * 1e3:.3g} mm)"
                      if rs else R.NAMES[solver])
        bot.set_title(f"{R.NAMES[solver]}: the fronts, log scale, with the thresholds (▼: L∞ at "
                      f"{DEFAULT_THRESHOLD * 100:g} %)")
        top.legend(fontsize=9, loc="upper right")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ the page
def notes(runs) -> list[str]:
    r0 = runs[0] if runs else None
    out = [f"Deposit thickness h(x): mass-equivalent, Σm / (ρs(1−n) W Δx), each grain's mass spread over its "
           f"sphere, each MPM point's over its length; bins Δx = "
           f"{r0.dx_m * 1e3:.3g} mm ≈ 2 d50 with the gate on a bin edge; W = each model's own width "
           + ", ".join(sorted({f'{r.solver.upper()} {r.width_m:g} m' for r in runs})) + "." if r0 else "",
           f"Runout L∞: the largest x where h exceeds {DEFAULT_THRESHOLD * 100:g} % of L0"
           + (f" (= {DEFAULT_THRESHOLD * r0.L0_m * 1e3:.3g} mm for L0 = {r0.L0_m * 1e3:.3g} mm)" if r0 else "")
           + f" (linear interpolation between bin centres); the same at {', '.join(f'{t * 100:g} %' for t in THRESHOLDS)} is shown as the "
           "threshold sensitivity (table columns, bars in the runout figure).",
           "Final height H∞: the top of the deposit, the largest z + r over the final points (r a grain's radius, "
           "half an MPM point's length). Geometric, not mass-equivalent: the MPM deposits' points end up more "
           "crowded than their own volumes allow (up to 1.5× at a = 8), which inflates their mass-equivalent "
           "thickness; the maximum of h(x) is in the table beside it. H0 measured: the mean top over the bins "
           "inside [0, L0] at t = 0; a uses the nominal H0 of the case (the sweep's value).",
           f"At rest: translational kinetic energy per mass below {REST_KE_J_KG:g} J/kg (rms speed "
           f"{math.sqrt(2 * REST_KE_J_KG) * 1e3:.2g} mm/s) for each of the last {REST_N_OUTPUTS} time-series "
           "outputs (the largest value over them in the table, with the DEM's rotational KE/M beside it: grains "
           "may spin in place, the rolling model leaving the twist about a contact normal free). Runs not at rest, or whose deposit reaches the chute "
           "end, are flagged and left out of the fits (open markers).",
           "Fits: ln y = ln c + n ln a by least squares over the runs at rest; ± values are standard errors from "
           "the fit covariance s²(XᵀX)⁻¹, s² = RSS/(N−2) (se(c) = c·se(ln c)); bands ± 1 se of the line. Split at "
           f"a = {A_SPLIT:g} only where each side has ≥ {MIN_FIT_POINTS} points.",
           "Published laws: Balmforth & Kerswell 2005 (J. Fluid Mech. 538, 399–428, rectangular channels) give, in "
           "their abstract, narrow slots (l∞−L)/L ∼ a^(0.65±0.05) and H/h∞ ∼ a^0.5, wide channels a^(0.9±0.1) and "
           "H/h∞ ∼ a^0.6, prefactors material-dependent (checked against the abstract; compared as exponents in "
           "the fit table). The dashed lines are Lube et al. 2005 (Phys. Rev. E 72, 041301) as the developers recall "
           "it (1.2a below a = 2.3, 1.9a^(2/3) beyond; H∞/L0 = a below 1.15, a^0.4 beyond): NOT checked "
           "against the paper. Lajeunesse et al. 2005 (Phys. Fluids 17, 103302): not checked, not drawn.",
           "MPM is 2-D plane strain: it has no side walls, so the DEM slot's side-wall friction has no MPM "
           "counterpart; the same friction angle is used in both (not a calibrated equivalence)."]
    return [n for n in out if n]


def build_family_report(paths, out_dir, title: str | None = None, extra_notes=()) -> Path:
    """Measure every result file in ``paths`` (all of one column-collapse case family), fit, and
    write report.html, report.md, fig_laws.png/svg, fig_profiles.png/svg, runs.csv, fits.csv into
    ``out_dir``; returns the HTML path. NotAColumnCollapse if a file's case is not a column collapse;
    a file that cannot be measured otherwise becomes a line on the page."""
    from . import page as P
    from granbench.cases.results import ResultFormatError
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs, problems = [], []
    for p in paths:
        try:
            runs.append(measure_run(p))
        except NotAColumnCollapse:
            raise
        except (ResultFormatError, OSError, ValueError, KeyError) as e:
            problems.append(f"{Path(str(getattr(p, 'path', p))).name}: not measured ({type(e).__name__}: {e})")
    for old in (*out.glob("fig_*.png"), *out.glob("fig_*.svg")):
        old.unlink()
    figs = []
    for name, fn, cap in (("laws", fig_laws, "Normalised runout (left) and final height (right) against a, log–log: "
                           "points of each solver, power-law fits with ± 1 standard-error bands, the published law "
                           "dashed (labelled with its source and whether it was checked)."),
                          ("profiles", fig_profiles, "Final deposit thickness profiles of every run, one column per "
                           "solver: linear thickness (top) and log thickness (bottom) with the runout thresholds.")):
        try:
            png = fn(runs) if runs else None
        except Exception as e:  # noqa: BLE001 — one broken figure must not lose the page
            import matplotlib.pyplot as plt
            plt.close("all")
            problems.append(f"figure {name} could not be drawn: {type(e).__name__}: {e}")
            continue
        if png is None:
            continue
        (out / f"fig_{name}.png").write_bytes(png)
        if getattr(png, "svg", None):
            (out / f"fig_{name}.svg").write_bytes(png.svg)
        figs.append((name, cap))
    rt, ft = runs_frame(runs), fits_frame(runs)
    runs_csv_frame(runs).to_csv(out / "runs.csv", index=False)
    ft.to_csv(out / "fits.csv", index=False)
    labels = sorted({r.case_label.split(" [")[0] for r in runs})
    title = title or f"granbench column-collapse family — {', '.join(labels) or 'no runs'}"
    prov = pd.DataFrame([{"solver": r.solver.upper(), "a": f"{r.a:.3g}", "case": r.case_label,
                          "solver version": r.solver_version, "completed": r.completed,
                          "end time (s)": f"{r.end_time_s:.3g}", "result file": Path(r.path).name} for r in runs])
    nt = [*notes(runs), *extra_notes]
    flagged = [f"{r.solver.upper()} a = {r.a:.3g}: {'; '.join(r.flags)}" for r in runs if r.flags]
    tables = [("Fitted laws", ft), ("Every run", rt), ("Provenance", prov)]
    status = [(line, False) for line in problems + flagged] + ([("No run could be measured.", False)] if not runs else [])
    blocks = [P.Table(*tables[0])]
    blocks += [P.Figure(name, (out / f"fig_{name}.png").read_bytes(), cap, svg=True) for name, cap in figs]
    blocks += [P.Table(n, df) for n, df in tables[1:]]
    page = P.Page(title, status=status, notes=nt, blocks=blocks,
                  footer="Generated by compare/column_family.py from the result files named in the provenance table; "
                         "numbers as CSV: runs.csv, fits.csv.")
    P.write(page, out)
    return out / "report.html"
