"""The dead zone: the region in front of the retaining wall whose time-averaged
speed stays below a threshold.

Method (one definition for DEM particles and MPM points alike):

1. Cells of size ``cell_m`` in the x–z plane (width-averaged) over the box
   x ∈ [x_wall − length_m, x_wall], z ∈ [0, height_m] (defaults: the gate-to-wall
   travel, capped at 4× the wall height, and 1.5× the wall height).
2. For an output time t, the points of every snapshot with time in
   [t − window_s/2, t + window_s/2] are pooled; per cell the time-averaged
   speed is the mass-weighted mean |v| of the pooled points, and the cell is
   occupied when its mean mass per snapshot reaches ``fill_fraction`` of a
   cell full at the case's bulk density.
3. Dead cells: occupied and time-averaged speed < ``threshold_m_s``. The dead
   zone is the 4-connected set of dead cells touching the wall (the column next
   to x_wall), found with ``scipy.ndimage.label``.
4. Measures: length along the base = x_wall − (upstream edge of the dead cells
   in the bottom row, counted continuously from the wall); height at the wall =
   top edge of the dead cells in the wall column, counted continuously from the
   base; area = number of dead cells × cell area (m², per unit width).

Resolution: a cell is dead only when (nearly) all of its mass is slow, so the
measures are biased low by the cells the dead zone's boundary cuts: the length
by up to c·(1 + cot β) with β the slope of the dead zone's surface where it
meets the base, the height by about one cell (tested in
tests/unit/test_compare_deadzone.py). Use cells of 1–2 grain diameters.

The window, threshold, cell size and fill fraction are returned with every
result (``DeadZoneSettings``) and shown in the report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import ndimage

from granbench.cases.schema import Case

DEFAULT_THRESHOLD_M_S = 0.05
DEFAULT_WINDOW_S = 0.10
DEFAULT_FILL_FRACTION = 0.3


@dataclass(frozen=True)
class DeadZoneSettings:
    threshold_m_s: float = DEFAULT_THRESHOLD_M_S
    window_s: float = DEFAULT_WINDOW_S
    cell_m: float | None = None           # default: max(1.5 d50, 0.01 m)
    length_m: float | None = None
    height_m: float | None = None
    fill_fraction: float = DEFAULT_FILL_FRACTION

    def resolved(self, case: Case) -> "DeadZoneSettings":
        """These settings with the case-dependent defaults filled in (needs a retaining wall)."""
        g, m = case.geometry, case.material
        cell = self.cell_m or max(1.5 * m.d50_m, 0.01)
        wall_h = g.wall_height_m or g.sample_height_m
        travel = g.wall_x_m - g.gate_x_m
        length = self.length_m or min(g.wall_x_m, max(travel, cell), 4 * wall_h)
        height = self.height_m or 1.5 * wall_h
        return DeadZoneSettings(self.threshold_m_s, self.window_s, cell, length, height, self.fill_fraction)

    def describe(self) -> str:
        return (f"time-averaged speed < {self.threshold_m_s:g} m/s over a {self.window_s:g} s window, "
                f"cells {self.cell_m * 1e3:.3g} mm, occupied if ≥ {self.fill_fraction:g} of a full cell")


@dataclass(frozen=True)
class DeadZone:
    time_s: float
    length_m: float
    height_m: float
    area_m2: float
    mask: np.ndarray            # (nz, nx) bool, dead-zone cells; x index 0 at x_wall − length
    speed: np.ndarray           # (nz, nx) time-averaged speed, NaN where unoccupied
    x_edges: np.ndarray
    z_edges: np.ndarray


def _cells(case: Case, st: DeadZoneSettings):
    x_wall = case.geometry.wall_x_m
    nx = max(1, int(round(st.length_m / st.cell_m)))
    nz = max(1, int(round(st.height_m / st.cell_m)))
    return np.linspace(x_wall - nx * st.cell_m, x_wall, nx + 1), np.linspace(0.0, nz * st.cell_m, nz + 1)


def dead_zone_at(snapshots, t: float, case: Case, width_m: float, settings: DeadZoneSettings) -> DeadZone:
    """Dead zone at time t from the snapshots within the averaging window."""
    st = settings.resolved(case) if settings.cell_m is None or settings.length_m is None else settings
    xe, ze = _cells(case, st)
    nx, nz = len(xe) - 1, len(ze) - 1
    m_acc = np.zeros((nz, nx))
    p_acc = np.zeros((nz, nx))
    used = [s for s in snapshots if abs(s.time_s - t) <= st.window_s / 2 + 1e-12]
    for s in used:
        x, z = s["position_m"][:, 0], s["position_m"][:, 2]
        ix = np.floor((x - xe[0]) / st.cell_m).astype(int)
        iz = np.floor((z - ze[0]) / st.cell_m).astype(int)
        ok = (ix >= 0) & (ix < nx) & (iz >= 0) & (iz < nz)
        m = s["mass_kg"][ok]
        sp = np.linalg.norm(s["velocity_m_s"][ok], axis=1)
        np.add.at(m_acc, (iz[ok], ix[ok]), m)
        np.add.at(p_acc, (iz[ok], ix[ok]), m * sp)
    nsnap = max(1, len(used))
    rho = case.material.bulk_density_kg_m3
    full = rho * width_m * st.cell_m ** 2
    occupied = m_acc / nsnap >= st.fill_fraction * full
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.where(occupied, p_acc / m_acc, np.nan)
    dead = occupied & (speed < st.threshold_m_s)
    lab, _ = ndimage.label(dead)
    wall_labels = set(np.unique(lab[:, -1])) - {0}
    mask = np.isin(lab, list(wall_labels)) if wall_labels else np.zeros_like(dead)
    # length: continuous run of dead cells in the bottom row from the wall
    row = mask[0, ::-1]
    n_len = int(np.argmin(row)) if not row.all() else len(row)
    col = mask[:, -1]
    n_h = int(np.argmin(col)) if not col.all() else len(col)
    return DeadZone(time_s=float(t), length_m=n_len * st.cell_m, height_m=n_h * st.cell_m,
                    area_m2=float(mask.sum()) * st.cell_m ** 2, mask=mask, speed=speed, x_edges=xe, z_edges=ze)


def dead_zone_history(result, settings: DeadZoneSettings = DeadZoneSettings(), times=None):
    """(DataFrame time_s, length_m, height_m, area_m2; the resolved settings; list of DeadZone)."""
    st = settings.resolved(result.case)
    snaps = result.snapshots
    times = [s.time_s for s in snaps] if times is None else list(times)
    zones = [dead_zone_at(snaps, t, result.case, result.channel_width_m, st) for t in times]
    df = pd.DataFrame({"time_s": [z.time_s for z in zones], "length_m": [z.length_m for z in zones],
                       "height_m": [z.height_m for z in zones], "area_m2": [z.area_m2 for z in zones]})
    return df, st, zones


def final(df: pd.DataFrame) -> dict:
    """Dead-zone size at the last time (NaN if none)."""
    if df.empty:
        return {"deadzone_length_m": math.nan, "deadzone_height_m": math.nan, "deadzone_area_m2": math.nan}
    r = df.iloc[-1]
    return {"deadzone_length_m": float(r.length_m), "deadzone_height_m": float(r.height_m),
            "deadzone_area_m2": float(r.area_m2)}
