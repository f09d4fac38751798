"""The tables of a bodies report, each a pandas DataFrame of text cells (numbers by
:func:`compare.report_tables._fmt`): the case summary (:func:`bodies_case_frame`; SI units, angles in
degrees), the metrics per solver with the relative difference to DEM (:func:`metrics_frame`, rows by
kind: :func:`_metric_rows`; units: compare.bodies_analysis.UNITS), the sphere pairs' bounces
(:func:`bounce_frame`: heights in µm, times in ms, errors in %), the provenance
(:func:`provenance_frame`); and the index page's key numbers (:func:`key_figures`: SI units, N·m, °,
1; :func:`index_cells`: one short text per solver), with the number formats :func:`_g` and
:func:`_pm` ("mean ± std").

Re-exported by :mod:`compare.report_bodies`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from granbench.cases.bodies import describe_body
from granbench.cases.derived import sphere_mass
from granbench.cases.schema import Case
from granbench.cases.solvers import descriptors

from . import bodies as B
from .bodies_analysis import CONTACT_SCALE_LIMIT, UNITS, _gravity_bound, _rotating
from .names import NAMES
from .report_tables import RUN_PROVENANCE, RUN_PROVENANCE_END, _fmt, mpm_material_row, provenance_rows


if TYPE_CHECKING:  # the annotations only (report_bodies imports this module)
    from .report_bodies import BodiesCaseReport


_KEYS = {"drum": ("drive_torque_Nm", "drive_torque_std_Nm", "moment_balance_Nm", "repose_deg", "repose_std_deg",
                 "froude"),
         "mixer": ("drive_torque_Nm", "drive_torque_std_Nm", "reaction_torque_Nm", "lacey_start", "lacey_end",
                   "froude"),
         "bodies": ("drive_torque_Nm", "drive_torque_std_Nm")}


def _key_pairs(m) -> dict:
    return {k: v for k, v in m.items() if k.startswith("pair")}


KEY_FIGURES = {"drum": lambda m: {k: m.get(k, math.nan) for k in _KEYS["drum"]},
               "mixer": lambda m: {k: m.get(k, math.nan) for k in _KEYS["mixer"]},
               "bodies": lambda m: {k: m.get(k, math.nan) for k in _KEYS["bodies"]},
               "sphere_pair": _key_pairs}
"""Family → its key figures of one result's metrics (the index page's cells are made of them)."""


def key_figures(cr: BodiesCaseReport) -> dict:
    pick = KEY_FIGURES[cr.kind]
    return {e.solver: pick(e.analysis.metrics) for e in cr.available}


def _g(v, spec=".3g") -> str:
    return format(v, spec) if isinstance(v, (int, float, np.floating)) and math.isfinite(v) else "—"


def _pm(mean, std, spec=".3g") -> str:
    """"mean ± std" (std below 1e-9 of the mean shown as 0: round-off, not scatter)."""
    if isinstance(std, (int, float, np.floating)) and math.isfinite(std) and isinstance(mean, (int, float, np.floating)) \
            and math.isfinite(mean) and abs(std) <= 1e-9 * abs(mean):
        std = 0.0
    return f"{_g(mean, spec)} ± {_g(std, '.2g')}"


def _cell_drum(k, e) -> str:
    return (f"drive torque {_pm(k['drive_torque_Nm'], k['drive_torque_std_Nm'])} N·m "
            f"(moment balance {_g(k['moment_balance_Nm'])} N·m); angle of repose "
            f"{_pm(k['repose_deg'], k['repose_std_deg'])}°; Fr {_g(k['froude'])}")


def _cell_mixer(k, e) -> str:
    return (f"blade drive torque {_pm(k['drive_torque_Nm'], k['drive_torque_std_Nm'])} N·m; "
            f"Lacey index {_g(k['lacey_start'], '.2f')} → {_g(k['lacey_end'], '.2f')}")


def _cell_pairs(k, e) -> str:
    parts = []
    for j, en, ba in e.analysis.pairs:
        r1 = k.get(f"pair{j}_ratio_first", math.nan)
        parts.append(f"pair {j}: h1/h0 {_g(r1, '.4g')} vs e_n² {en * en:.4g} "
                     f"({_g(k.get(f'pair{j}_ratio_first_error_pct', math.nan), '+.2g')} %)")
    return "; ".join(parts)


def _cell_bodies(k, e) -> str:
    return f"drive torque {_g(k.get('drive_torque_Nm', math.nan))} N·m"


INDEX_CELLS = {"drum": _cell_drum, "mixer": _cell_mixer, "sphere_pair": _cell_pairs, "bodies": _cell_bodies}
"""Family → its cell of the index page, from one result's key figures."""


def index_cells(cr: BodiesCaseReport) -> dict:
    out = {}
    kf = key_figures(cr)
    cell = INDEX_CELLS[cr.kind]
    for s, e in cr.entries.items():
        if e.analysis is None:
            out[s] = e.status
            continue
        out[s] = cell(kf.get(s, {}), e) + (" (stale)" if e.warning else "")
    return out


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
    """(metric, what it is) of the metrics table, in table order: the family's (:data:`METRIC_ROWS`)."""
    case = cr.case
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
    return METRIC_ROWS[cr.kind](case, torque)


def _rows_drum(case, torque):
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


def _rows_mixer(case, torque):
    return torque[:3] + [
        ("reaction_torque_Nm", "torque on the fixed vessel about its axis T·â (window mean)"),
        ("reaction_over_drive", "vessel torque / blade drive torque, 1 in a steady state")] + torque[4:6] + [
        ("lacey_start", "Lacey mixing index when the blades start"),
        ("lacey_window", "Lacey mixing index, steady-window mean"), ("lacey_end", "Lacey mixing index at the end"),
        ("froude", "Froude number ω²R/g at the blade tip"), ("omega_rad_s", "angular velocity ω"),
        ("radius_m", "blade tip radius R")] + torque[6:] + [
        ("mass_lost_kg", "mass lost from the domain"), ("points", "grains")]


def _rows_pairs(case, torque):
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


def _rows_bodies(case, torque):
    return torque + [("mass_lost_kg", "mass lost from the domain"), ("points", "points")]


METRIC_ROWS = {"drum": _rows_drum, "mixer": _rows_mixer, "sphere_pair": _rows_pairs, "bodies": _rows_bodies}
"""Family → its metrics table rows (given the case and the drive-torque rows every family with a drive has)."""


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
