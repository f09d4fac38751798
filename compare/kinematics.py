"""Kinematics from snapshots: DEM particles and MPM points are both "points
with mass and velocity" (DESIGN.md §4), binned onto one grid along the chute
and averaged across the width.

Per x-bin of width dx (chute frame, x down the chute, z normal to the base):

- ``mass_kg``            mass of the points whose centre lies in the bin;
- ``depth_mass_m``       mass-equivalent depth  m / (ρ_bulk · W · dx), with ρ_bulk
                         the case's bulk density ρs(1 − n) and W the model's own
                         channel width (so DEM and MPM are on the same footing);
- ``surface_m``          free-surface height: the mass-weighted ``q``-quantile of
                         the points' z in the bin divided by ``q`` (q = 0.95). For a
                         layer of uniform density filling 0 ≤ z ≤ h this is h,
                         and a few saltating grains above it do not move it;
- ``vx_m_s``, ``speed_m_s``  mass-weighted mean of v_x and of |v|.

Front: the x below which ``front_mass_fraction`` (0.99) of the mass lies (a
single grain thrown ahead does not define it). Impact state ("just before
impact"): the last snapshot at or before the first-contact time, over the
window [x_wall − L, x_wall] with L the sample length (gate_x): flow depth =
mean free-surface height of the occupied bins, speed = mass-weighted mean v_x,
Froude number Fr = v / √(g h cos θ).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from granbench.cases.derived import G
from granbench.cases.schema import Case

SURFACE_QUANTILE = 0.95
FRONT_MASS_FRACTION = 0.99


def weighted_quantile(values, weights, q: float) -> float:
    """Quantile q of ``values`` weighted by ``weights`` (midpoint rule on the CDF)."""
    v = np.asarray(values, float)
    w = np.asarray(weights, float)
    if len(v) == 0 or w.sum() <= 0:
        return math.nan
    o = np.argsort(v)
    v, w = v[o], w[o]
    c = (np.cumsum(w) - 0.5 * w) / w.sum()
    return float(np.interp(q, c, v))


@dataclass(frozen=True)
class Grid:
    """Bins along x: edges (m)."""

    edges: np.ndarray

    @classmethod
    def regular(cls, x0: float, x1: float, dx: float) -> "Grid":
        n = max(1, int(round((x1 - x0) / dx)))
        return cls(np.linspace(x0, x1, n + 1))

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    @property
    def dx(self) -> np.ndarray:
        return np.diff(self.edges)


def case_grid(case: Case, dx: float | None = None) -> Grid:
    """A grid over the chute base [0, chute_length] of step dx (default 2·d50, ≥ 10 mm:
    wide enough that a bin always holds a grain when DEM grains touch)."""
    dx = dx or max(2 * case.material.d50_m, 0.01)
    return Grid.regular(0.0, case.geometry.chute_length_m, dx)


def bulk_density(case: Case) -> float:
    """Bulk density ρs(1 − n) of the case's sample, kg/m³."""
    return case.material.bulk_density_kg_m3


def bin_snapshot(snap, grid: Grid, rho_bulk: float, width_m: float, q: float = SURFACE_QUANTILE,
                 min_depth_m: float = 0.0) -> pd.DataFrame:
    """One snapshot binned along x → DataFrame indexed by bin centre (see module doc).

    Bins whose mass-equivalent depth is below ``min_depth_m`` get surface 0 (a few
    grains thrown over the wall do not make a free surface)."""
    x = snap["position_m"][:, 0]
    z = snap["position_m"][:, 2]
    v = snap["velocity_m_s"]
    m = snap["mass_kg"]
    idx = np.searchsorted(grid.edges, x, side="right") - 1
    nb = len(grid.edges) - 1
    ok = (idx >= 0) & (idx < nb)
    idx, x, z, v, m = idx[ok], x[ok], z[ok], v[ok], m[ok]
    mass = np.bincount(idx, weights=m, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        vx = np.bincount(idx, weights=m * v[:, 0], minlength=nb) / mass
        sp = np.bincount(idx, weights=m * np.linalg.norm(v, axis=1), minlength=nb) / mass
    surf = np.full(nb, np.nan)
    order = np.argsort(idx, kind="stable")
    bounds = np.searchsorted(idx[order], np.arange(nb + 1))
    for b in range(nb):
        sl = order[bounds[b]:bounds[b + 1]]
        if len(sl):
            surf[b] = weighted_quantile(z[sl], m[sl], q) / q
    depth = mass / (rho_bulk * width_m * grid.dx)
    return pd.DataFrame({"x_m": grid.centres, "mass_kg": mass, "depth_mass_m": depth,
                         "surface_m": np.where((mass > 0) & (depth >= min_depth_m), surf, 0.0), "vx_m_s": vx,
                         "speed_m_s": sp})


def profiles(result, grid: Grid | None = None, q: float = SURFACE_QUANTILE,
             min_depth_m: float | None = None) -> pd.DataFrame:
    """All snapshots binned: tidy DataFrame with a ``time_s`` column. Bins holding
    less than ``min_depth_m`` (default d50/4) of mass-equivalent depth count as empty."""
    grid = grid or case_grid(result.case)
    rho = bulk_density(result.case)
    md = result.case.material.d50_m / 4 if min_depth_m is None else min_depth_m
    frames = []
    for s in result.snapshots:
        df = bin_snapshot(s, grid, rho, result.channel_width_m, q, md)
        df.insert(0, "time_s", s.time_s)
        frames.append(df)
    if not frames:
        return pd.DataFrame(columns=["time_s", "x_m", "mass_kg", "depth_mass_m", "surface_m", "vx_m_s", "speed_m_s"])
    return pd.concat(frames, ignore_index=True)


def front_position(snap, fraction: float = FRONT_MASS_FRACTION) -> float:
    """x below which ``fraction`` of the snapshot's mass lies, m."""
    return weighted_quantile(snap["position_m"][:, 0], snap["mass_kg"], fraction)


def front_history(result, fraction: float = FRONT_MASS_FRACTION) -> pd.DataFrame:
    """Front position per snapshot and its velocity (central differences), m and m/s."""
    t = np.array([s.time_s for s in result.snapshots])
    xf = np.array([front_position(s, fraction) for s in result.snapshots])
    vf = np.gradient(xf, t) if len(t) >= 2 else np.full_like(t, np.nan)
    return pd.DataFrame({"time_s": t, "front_x_m": xf, "front_v_m_s": vf})


@dataclass(frozen=True)
class ImpactState:
    time_s: float            # snapshot used
    depth_m: float           # flow depth (mean free-surface height over occupied bins of the window)
    depth_max_m: float       # largest free-surface height in the window (reported, not used by the formulas)
    speed_m_s: float         # mass-weighted mean v_x in the window
    froude: float
    front_speed_m_s: float   # front velocity from the snapshots around that time
    window_m: tuple          # (x0, x1)

    def as_dict(self) -> dict:
        return {"impact_snapshot_s": self.time_s, "impact_depth_m": self.depth_m,
                "impact_depth_max_m": self.depth_max_m,
                "impact_speed_m_s": self.speed_m_s, "froude": self.froude,
                "front_speed_m_s": self.front_speed_m_s, "impact_window_x0_m": self.window_m[0],
                "impact_window_x1_m": self.window_m[1]}


def froude(v: float, h: float, theta_rad: float, g: float = G) -> float:
    """Fr = v / √(g h cos θ)."""
    if not (h > 0):
        return math.nan
    return v / math.sqrt(g * h * math.cos(theta_rad))


def impact_state(result, t_contact: float, window_m: float | None = None, grid: Grid | None = None,
                 min_depth_m: float | None = None) -> ImpactState:
    """Flow depth, mean speed and Fr of the flow arriving at the wall (see module doc).

    ``t_contact``: first-contact (arrival) time, s; the last snapshot at or
    before it is used (the first snapshot if none). Bins with a mass-equivalent
    depth below ``min_depth_m`` (default d50/2) count as empty.
    """
    case = result.case
    g = case.geometry
    x_wall = g.wall_x_m
    L = window_m or g.gate_x_m
    snaps = result.snapshots
    if not snaps:
        nan = math.nan
        return ImpactState(nan, nan, nan, nan, nan, nan, (x_wall - L, x_wall))
    times = np.array([s.time_s for s in snaps])
    k = int(np.nonzero(times <= t_contact + 1e-12)[0][-1]) if math.isfinite(t_contact) and \
        (times <= t_contact + 1e-12).any() else 0
    s = snaps[k]
    grid = grid or case_grid(case)
    df = bin_snapshot(s, grid, bulk_density(case), result.channel_width_m)
    min_depth = case.material.d50_m / 2 if min_depth_m is None else min_depth_m
    win = (df.x_m >= x_wall - L) & (df.x_m <= x_wall) & (df.depth_mass_m >= min_depth)
    h = float(df.surface_m[win].mean()) if win.any() else math.nan
    hmax = float(df.surface_m[win].max()) if win.any() else math.nan
    x = s["position_m"][:, 0]
    sel = (x >= x_wall - L) & (x <= x_wall)
    msel = s["mass_kg"][sel]
    v = float(np.sum(msel * s["velocity_m_s"][sel, 0]) / msel.sum()) if msel.sum() > 0 else math.nan
    fh = front_history(result)
    vf = float(fh.front_v_m_s.iloc[k]) if len(fh) > 1 else math.nan
    return ImpactState(float(times[k]), h, hmax, v, froude(v, h, g.inclination_rad), vf, (x_wall - L, x_wall))


def runout(result, fraction: float = FRONT_MASS_FRACTION) -> float:
    """Front position at the last snapshot (m): the runout of the deposit."""
    if not result.snapshots:
        return math.nan
    return front_position(result.snapshots[-1], fraction)


def centroid(snap) -> tuple[float, float]:
    """Mass centroid (x_c, z_c) of one snapshot in the chute frame, m (x down the
    chute, z normal to the base): x_c = Σ m x / Σ m, z_c = Σ m z / Σ m."""
    m = np.asarray(snap["mass_kg"], float)
    p = np.asarray(snap["position_m"], float)
    if m.sum() <= 0:
        return math.nan, math.nan
    return float(m @ p[:, 0] / m.sum()), float(m @ p[:, 2] / m.sum())


def deposit_centroid(result) -> dict:
    """Where the mass came to rest: centroid travel along the chute and centroid
    height of the deposit, m.

    ``centroid_travel_m`` = x_c(last snapshot) − x_c(first snapshot);
    ``deposit_centroid_z_m`` = z_c(last snapshot) (the deposit's potential energy
    per weight normal to the base). Unlike the 99 % front, which a few grains thrown
    ahead can set, both average over all the mass, so they vary little between
    packings while following the bulk friction: a less frictional material spreads
    further and lies lower (a column collapse is the classic test). Mass that left
    the domain is not in the last snapshot; its loss is recorded separately.
    """
    if not result.snapshots:
        return {"centroid_travel_m": math.nan, "deposit_centroid_z_m": math.nan}
    x0, _ = centroid(result.snapshots[0])
    x1, z1 = centroid(result.snapshots[-1])
    return {"centroid_travel_m": x1 - x0, "deposit_centroid_z_m": z1}


def tail_position(result, fraction: float = 1 - FRONT_MASS_FRACTION) -> float:
    """x above which 99 % of the mass lies at the last snapshot (rear of the deposit), m."""
    if not result.snapshots:
        return math.nan
    return front_position(result.snapshots[-1], fraction)
