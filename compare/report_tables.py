"""The chute report's tables, each a pandas DataFrame of text cells (numbers by :func:`_fmt`: 4
significant digits, "—" when missing; relative differences by :func:`_pct`: signed percent):

- :func:`key_numbers_frame`: the headline (the wall force per unit width, kN/m, its times, s, the
  design band) per solver and the experiment's maximum;
- :func:`setup_frame`: each solver's set-up (model, points, resolution, dt, wall time, version);
- :func:`case_frame`: the case summary (angles in degrees, otherwise SI units);
- :func:`metrics_frame`: every metric of :data:`METRIC_ROWS` (units: compare.metrics.UNITS) per solver
  (an ensemble's spread beside it, :func:`ensemble_cell`), and each other solver's relative difference
  to the reference solver (:func:`reference_solver`: DEM), :func:`rel_column`;
- :func:`discrepancy_frame`: the reference solver against another, measure by measure;
- :func:`provenance_frame` through :func:`provenance_rows`: where each result came from (file, commit,
  environment, analysis settings); :data:`RUN_PROVENANCE`, :data:`RUN_PROVENANCE_END`: the rows every
  report shows (the bodies reports too);
- :func:`metrics_csv_frame`: the tidy metrics.csv (:data:`METRICS_CSV_COLUMNS`).

Re-exported by :mod:`compare.report`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from granbench.cases import derived
from granbench.cases.schema import Case
from granbench.cases.solvers import descriptors

from . import metrics, references
from .names import NAMES
from .report_model import CaseReport, SolverEntry, solver_order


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
