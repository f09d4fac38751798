"""Metrics of any set of result files as tidy pandas tables, and the DEM-vs-MPM
discrepancy measures.

- :func:`run_metrics` — one run → dict of metric → value (with the settings used);
- :func:`metrics_table` — many result files → a tidy (long) DataFrame, one row per
  (run, metric) with its unit; :func:`wide` pivots it to one row per run;
- :func:`discrepancy` — relative differences (MPM − DEM) / |DEM| of peak, static,
  arrival, runout and dead-zone size, and the normalised error of one filtered
  force history against the other, ‖F_mpm − F_dem‖₂ / ‖F_dem‖₂ on a common
  time base (and of each against a reference curve, if one is given).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from granbench.cases.derived import G
from granbench.cases.results import IncompleteResultError, ResultFormatError, read_result
from granbench.cases import walls as W

from . import deadzone as DZ
from . import formulas, kinematics, references, signals

UNITS = {
    "peak_kN_m": "kN/m", "t_peak_s": "s", "t_rise90_s": "s", "peak_raw_kN_m": "kN/m", "t_peak_raw_s": "s", "arrival_s": "s",
    "static_kN_m": "kN/m", "static_std_kN_m": "kN/m", "plateau_start_s": "s", "plateau_end_s": "s",
    "plateau_found": "1", "impulse_kNs_m": "kN·s/m", "impulse_impact_kNs_m": "kN·s/m",
    "dynamic_static_ratio": "1", "impact_snapshot_s": "s", "impact_depth_m": "m", "impact_depth_max_m": "m", "impact_speed_m_s": "m/s",
    "froude": "1", "front_speed_m_s": "m/s", "impact_window_x0_m": "m", "impact_window_x1_m": "m",
    "runout_m": "m", "deposit_tail_m": "m", "centroid_travel_m": "m", "deposit_centroid_z_m": "m",
    "deadzone_length_m": "m", "deadzone_height_m": "m",
    "deadzone_area_m2": "m²", "hydrostatic_kN_m": "kN/m", "hydrodynamic_kN_m": "kN/m", "combined_kN_m": "kN/m",
    "combined_band_lo_kN_m": "kN/m", "combined_band_hi_kN_m": "kN/m", "formula_h_m": "m", "formula_v_m_s": "m/s",
    "formula_rho_kg_m3": "kg/m³", "formula_k": "1", "formula_alpha": "1", "measured_peak_kN_m": "kN/m",
    "wall_seconds": "s", "steps": "1", "dt_s": "s", "steps_per_s": "1/s", "channel_width_m": "m",
    "cutoff_hz": "Hz", "points": "1", "peak_over_measured": "1", "balance_x": "1", "balance_z": "1",
    "base_friction_mobilised": "1", "peak_over_combined": "1", "mass_lost_kg": "kg", "static_formula_kN_m": "kN/m",
}


WALL_FORCE_MEASURES = ("peak_kN_m", "t_peak_s", "t_rise90_s", "peak_raw_kN_m", "t_peak_raw_s", "arrival_s",
                       "static_kN_m", "static_std_kN_m", "plateau_start_s", "plateau_end_s", "plateau_found",
                       "impulse_kNs_m", "impulse_impact_kNs_m", "dynamic_static_ratio", "peak_over_measured",
                       "peak_over_combined")
"""The measures taken from the retaining wall's force history: not given (NaN, the reason in
``force_note``) when the case has no retaining wall or the history cannot be measured."""


def not_given(m: dict) -> dict:
    """{metric: why} of the measures of ``m`` that are not given for a stated reason."""
    why = m.get("force_note")
    return {k: why for k in WALL_FORCE_MEASURES if why and k in m} if why else {}


@dataclass
class Settings:
    """Every analysis setting, recorded with the metrics."""

    filter: signals.FilterSpec = field(default_factory=signals.FilterSpec)
    arrival_fraction: float = signals.DEFAULT_ARRIVAL_FRACTION
    plateau_rel_tol: float = signals.DEFAULT_PLATEAU_REL_TOL
    plateau_abs_tol: float = signals.DEFAULT_PLATEAU_ABS_TOL
    min_plateau_s: float = signals.DEFAULT_MIN_PLATEAU_S
    deadzone: DZ.DeadZoneSettings = field(default_factory=DZ.DeadZoneSettings)
    k: float = formulas.K_DEFAULT
    alpha: float = formulas.ALPHA_DEFAULT
    alpha_band: tuple = formulas.ALPHA_BAND


@dataclass
class RunAnalysis:
    """One result analysed: the Result, its force analysis, kinematics and dead zone."""

    result: object
    force: signals.ForceAnalysis
    impact: kinematics.ImpactState
    design: formulas.DesignEstimate | None
    deadzone: pd.DataFrame
    deadzone_settings: DZ.DeadZoneSettings
    deadzones: list
    metrics: dict


def analyse_run(result, settings: Settings = Settings(), with_deadzone: bool = True) -> RunAnalysis:
    """All measures of one run (see each module for the definitions)."""
    t, f = signals.wall_force_kN_m(result, "retaining", "normal")
    case = result.case
    has_wall = bool(case.geometry.retaining_wall)
    # no retaining wall, no wall force: NaN measures with the reason (a bounce case reported a peak of
    # 0.0 kN/m and a plateau "found", issue 30 item 8)
    fa = signals.analyse_force(t, f, settings.filter, settings.arrival_fraction, settings.plateau_rel_tol,
                               settings.plateau_abs_tol, settings.min_plateau_s,
                               not_measured=None if has_wall else "the case has no retaining wall: no wall force "
                                                                  "to measure")
    imp = kinematics.impact_state(result, fa.arrival) if has_wall else None
    rho = kinematics.bulk_density(case)
    design = None
    if imp is not None and math.isfinite(imp.depth_m) and math.isfinite(imp.speed_m_s):
        design = formulas.estimate(imp.depth_m, imp.speed_m_s, rho, case.geometry.inclination_rad,
                                   settings.k, settings.alpha, settings.alpha_band)
    if with_deadzone and has_wall and result.snapshots:
        dz, dzs, zones = DZ.dead_zone_history(result, settings.deadzone)
    else:
        dz, dzs, zones = pd.DataFrame(columns=["time_s", "length_m", "height_m", "area_m2"]), \
            settings.deadzone.resolved(case) if has_wall else settings.deadzone, []
    a = result.attrs
    wall = float(a.get("wall_seconds", math.nan))
    steps = int(a.get("steps", 0))
    npts = len(result.snapshots[0]["mass_kg"]) if result.snapshots else 0
    meas = references.for_case(case)
    m = {"case": a.get("case_label", case.label), "solver": result.solver,
         "overrides": ", ".join(_json_list(a.get("target_overrides_json", "[]"))),
         "solver_version": a.get("solver_version", ""), "case_hash": a.get("case_hash", ""),
         "path": str(result.path), "completed": bool(a.get("completed")),
         **fa.summary(), **(imp.as_dict() if imp else {}),
         "runout_m": kinematics.runout(result), "deposit_tail_m": kinematics.tail_position(result),
         **kinematics.deposit_centroid(result),
         **DZ.final(dz), **(design.as_dict() if design else {}),
         "measured_peak_kN_m": meas.peak_kN_m if meas else math.nan,
         "wall_seconds": wall, "steps": steps, "dt_s": float(a.get("dt_s", math.nan)),
         "steps_per_s": steps / wall if wall and wall > 0 else math.nan,
         "channel_width_m": result.channel_width_m, "points": npts,
         "mass_lost_kg": float(result.timeseries["mass_lost_kg"][-1]) if len(result.timeseries.get("mass_lost_kg", ()))
         else math.nan,
         "cutoff_hz": fa.settings["cutoff_hz"], "filter": fa.settings["filter"],
         "deadzone_settings": dzs.describe() if dzs.cell_m else ""}
    if "note" in fa.settings:   # a force history that cannot be measured (signals.unmeasurable): say why
        m["force_note"] = fa.settings["note"]
        m["plateau_found"] = None   # not "no plateau": no force to look for one in (not given, NaN in the API)
        m["plateau_end_s"] = math.nan
    if len(fa.t):
        t_end = float(fa.t[-1])
        m.update(force_balance(result, t_end - 0.2 * (t_end - float(fa.t[0])), t_end))  # final 20 % of the record
    else:
        m.update(force_balance(result, math.inf, -math.inf))   # no rows: NaN
    m["peak_over_measured"] = m["peak_kN_m"] / meas.peak_kN_m if meas else math.nan
    m["peak_over_combined"] = m["peak_kN_m"] / design.combined_kN_m if design and design.combined_kN_m > 0 \
        else math.nan
    if has_wall and math.isfinite(m.get("deadzone_height_m", math.nan)) and m["deadzone_height_m"] > 0:
        m["static_formula_kN_m"] = formulas.hydrostatic(m["deadzone_height_m"], rho, case.geometry.inclination_rad,
                                                        settings.k) / 1e3
    return RunAnalysis(result, fa, imp, design, dz, dzs, zones, m)


def force_balance(result, t0: float, t1: float) -> dict:
    """At rest the walls carry the grains' weight: Σ_walls F_x / (M g sin θ) and
    Σ_walls F_z / (−M g cos θ) over [t0, t1] should both be 1 (M: mass in the last
    snapshot). Also the mobilised base friction F_base,x / (μ_b F_base,normal):
    |value| ≤ 1 at rest; negative when the base pushes the deposit towards the wall."""
    ts = result.timeseries
    out = {"balance_x": math.nan, "balance_z": math.nan, "base_friction_mobilised": math.nan}
    if not result.snapshots or "time_s" not in ts:
        return out
    t = ts["time_s"]
    sel = (t >= t0) & (t <= t1)
    if not sel.any():
        return out
    M = float(result.snapshots[-1]["mass_kg"].sum())
    th = result.case.geometry.inclination_rad
    tot = sum(ts[f"force_{w}_N"][sel].mean(axis=0) for w in W.REPORTED if f"force_{w}_N" in ts)
    if M > 0 and math.sin(th) > 0:
        out["balance_x"] = float(tot[0] / (M * G * math.sin(th)))
    if M > 0:
        out["balance_z"] = float(tot[2] / (-M * G * math.cos(th)))
    fb = ts.get("force_base_N")
    base = W.wall("base")   # its friction coefficient per solver, from the one wall registry
    mu = base.friction_of(result.case.material, result.solver)   # an imported result: the material's coefficient
    if fb is not None and mu > 0:
        fbn = float(ts["force_base_normal_N"][sel].mean())
        if fbn > 0:
            out["base_friction_mobilised"] = float(fb[sel, 0].mean() / (mu * fbn))
    return out


def run_metrics(path_or_result, settings: Settings = Settings()) -> dict:
    r = read_result(path_or_result) if isinstance(path_or_result, (str, Path)) else path_or_result
    return analyse_run(r, settings).metrics


def metrics_table(paths, settings: Settings = Settings(), skip_unreadable: bool = True) -> pd.DataFrame:
    """Tidy table: one row per (run, metric) — columns case, overrides, solver, path, metric, value, unit.

    Incomplete or unreadable files are skipped (with a row metric="error") when
    ``skip_unreadable``, else the reader's error propagates.
    """
    rows = []
    for p in paths:
        try:
            m = run_metrics(p, settings)
        except (IncompleteResultError, ResultFormatError) as e:
            if not skip_unreadable:
                raise
            rows.append({"case": "", "overrides": "", "solver": "", "path": str(p), "metric": "error",
                         "value": str(e), "unit": ""})
            continue
        ident = {k: m[k] for k in ("case", "overrides", "solver", "path")}
        for k, v in m.items():
            if k in ident:
                continue
            rows.append({**ident, "metric": k, "value": v, "unit": UNITS.get(k, "")})
    return pd.DataFrame(rows, columns=["case", "overrides", "solver", "path", "metric", "value", "unit"])


def wide(tidy: pd.DataFrame) -> pd.DataFrame:
    """One row per run, one column per metric."""
    t = tidy[tidy.metric != "error"]
    return t.pivot_table(index=["case", "overrides", "solver", "path"], columns="metric", values="value",
                         aggfunc="first").reset_index()


def _json_list(text) -> list:
    import json
    try:
        v = json.loads(text) if isinstance(text, str) else list(text)
        return [str(x) for x in v]
    except (ValueError, TypeError):
        return []


def rel_diff(a: float, b: float) -> float:
    """(a − b) / |b|; NaN when b is 0 or either is missing."""
    try:
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        return math.nan
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return math.nan
    return (a - b) / abs(b)


DISCREPANCY_METRICS = ("peak_kN_m", "static_kN_m", "arrival_s", "t_peak_s", "impulse_kNs_m", "runout_m",
                       "deposit_tail_m", "centroid_travel_m", "deposit_centroid_z_m", "deadzone_length_m",
                       "deadzone_height_m", "deadzone_area_m2",
                       "impact_speed_m_s", "impact_depth_m")


def discrepancy(dem: RunAnalysis, mpm: RunAnalysis, reference_curve=None) -> pd.DataFrame:
    """DEM vs MPM: per metric DEM, MPM, MPM − DEM and (MPM − DEM)/|DEM|; plus the
    normalised errors of the filtered force histories (time since release)."""
    rows = []
    for k in DISCREPANCY_METRICS:
        a, b = dem.metrics.get(k, math.nan), mpm.metrics.get(k, math.nan)
        rows.append({"metric": k, "unit": UNITS.get(k, ""), "DEM": a, "MPM": b,
                     "MPM − DEM": (b - a) if all(isinstance(x, (int, float)) for x in (a, b)) else math.nan,
                     "(MPM − DEM)/|DEM|": rel_diff(b, a)})
    e = signals.normalised_error(mpm.force.t, mpm.force.filtered, dem.force.t, dem.force.filtered)
    rows.append({"metric": "force history error ‖F_MPM − F_DEM‖/‖F_DEM‖ (filtered, since release)", "unit": "1",
                 "DEM": math.nan, "MPM": math.nan, "MPM − DEM": math.nan, "(MPM − DEM)/|DEM|": e})
    ta, tb = dem.force.arrival, mpm.force.arrival
    if math.isfinite(ta) and math.isfinite(tb):
        e2 = signals.normalised_error(mpm.force.t - tb, mpm.force.filtered, dem.force.t - ta, dem.force.filtered)
        rows.append({"metric": "force history error, aligned at first contact", "unit": "1", "DEM": math.nan,
                     "MPM": math.nan, "MPM − DEM": math.nan, "(MPM − DEM)/|DEM|": e2})
    if reference_curve is not None:
        tr, fr = reference_curve
        for name, ra in (("DEM", dem), ("MPM", mpm)):
            rows.append({"metric": f"force history error of {name} against the reference curve", "unit": "1",
                         "DEM": math.nan, "MPM": math.nan, "MPM − DEM": math.nan,
                         "(MPM − DEM)/|DEM|": signals.normalised_error(ra.force.t, ra.force.filtered, tr, fr)})
    return pd.DataFrame(rows)


def load(paths):
    """Read result files, skipping unreadable ones: (list of Result, list of (path, error))."""
    ok, bad = [], []
    for p in paths:
        try:
            ok.append(read_result(p))
        except (ResultFormatError, OSError) as e:
            bad.append((str(p), str(e)))
    return ok, bad


def aligned_forces(analyses, by: str = "release", dt: float | None = None) -> pd.DataFrame:
    """Filtered force histories of several runs on one time base (long format):
    columns run, solver, time_s (since release or since first contact), raw_kN_m, filtered_kN_m."""
    frames = []
    for i, ra in enumerate(analyses):
        t0 = ra.force.arrival if by == "contact" else 0.0
        frames.append(pd.DataFrame({"run": i, "solver": ra.result.solver, "time_s": ra.force.t - t0,
                                    "raw_kN_m": ra.force.raw, "filtered_kN_m": ra.force.filtered}))
    df = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    if dt and not df.empty:
        out = []
        lo, hi = df.time_s.min(), df.time_s.max()
        tc = np.arange(lo, hi + 1e-12, dt)
        for (run, solver), g in df.groupby(["run", "solver"]):
            _, r = signals.resample(g.time_s, g.raw_kN_m, t_new=tc)
            _, fl = signals.resample(g.time_s, g.filtered_kN_m, t_new=tc)
            out.append(pd.DataFrame({"run": run, "solver": solver, "time_s": tc, "raw_kN_m": r, "filtered_kN_m": fl}))
        df = pd.concat(out, ignore_index=True)
    return df
