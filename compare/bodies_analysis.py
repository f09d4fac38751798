"""One result of a bodies case (rotating drum, bladed mixer, bouncing sphere pairs) analysed:
:func:`analyse_bodies_run` gives a :class:`BodiesAnalysis` with every measure of compare/bodies.py —
drive torques (N·m) over the steady window (s), the drum's moment balance (N·m) and dynamic angle of
repose (°), the Lacey mixing index over time (1), the sphere pairs' bounces (rebound ratios against
e_n², 1; contact durations, s) — and its ``metrics`` ({name: value}, units in :data:`UNITS`), with
the settings used (:class:`BodiesSettings`). The kind of a case: :func:`case_kind`. No drawing.

Re-exported by :mod:`compare.report_bodies`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pandas as pd

from granbench.cases import families
from granbench.cases.derived import G
from granbench.cases.results import body_column
from granbench.cases.schema import Case

from . import bodies as B
from . import signals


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
    snaps = result.snapshots
    x = SimpleNamespace(an=an, m=m, result=result, case=case, st=st, win=win, t=t, ts=ts, snaps=snaps,
                        times=_snap_times(result), d50=d50, g_vec=g_vec, drive=drive)
    for measure in FAMILY_MEASURES[kind]:      # the family's own measures, in this order (metrics.csv rows)
        measure(x)
    return an


# ------------------------------------------------------------------ each family's measures
def _drum_measures(x) -> None:
    """The drum's moment balance and dynamic angle of repose, from the snapshots in the steady window."""
    an, m, case, st, win = x.an, x.m, x.case, x.st, x.win
    snaps, times, d50, g_vec = x.snaps, x.times, x.d50, x.g_vec
    # ---- drum: moment balance and angle of repose from the snapshots
    if snaps:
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


def _lacey_measures(x) -> None:
    """The Lacey mixing index over time (lattice cases with colours), at the start, in the window, at the end."""
    an, m, case, st, win = x.an, x.m, x.case, x.st, x.win
    snaps, d50, drive = x.snaps, x.d50, x.drive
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


def _pair_measures(x) -> None:
    """Each sphere pair's bounces, rebound ratios and their errors against e_n²."""
    an, m, case, t, ts, g_vec = x.an, x.m, x.case, x.t, x.ts, x.g_vec
    # ---- sphere pairs
    if "tracked_position_m" in ts:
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


FAMILY_MEASURES = {"drum": (_drum_measures, _lacey_measures), "mixer": (_lacey_measures,),
                   "bodies": (_lacey_measures,), "sphere_pair": (_lacey_measures, _pair_measures)}
"""Family (cases/families.py) → its measures beyond the torques, in the order they run."""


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


def _rotating(case):
    return [b for b in case.bodies if b.motion == "rotation"]
