"""The measures behind the founding paper's figures (compare.paper_figures: Figs 2–6), on snapshots of
our result files in the chute frame of DESIGN.md §2 (x down the chute along its base towards the
retaining wall, z normal to the base, y across; lengths in m, velocities in m/s, masses in kg, times
in s since release): a snapshot by its time (:func:`nearest_snapshot`, :func:`last_snapshot_before`),
the half size of each point (:func:`point_half_size`, m, shape (N,)), the points matched across two
snapshots (:func:`match_points`), and

- :func:`sample_shape` (Fig. 2): a sample's length, mean and largest height, the irregularity and bulge
  of its top, its centroid (m);
- :func:`front_motion` (Fig. 3): the mean v_x of the front 10 % of the mass and of the rest (m/s), and
  their ratio (1);
- :func:`velocity_field` (Fig. 4): the mass-weighted mean v_x (m/s) per x–z grid cell, shape (nz, nx);
- :func:`band_deformation` (Fig. 5): strips of x followed from one snapshot to another, per strip its
  compression ratio (1) and shear angle (°) (:class:`Bands`).

Point order across snapshots (checked in dem/solver.py and mpm/solver.py ``snapshot``): both
solvers write the arrays of their ACTIVE points in storage order with ``id`` = the point's index
at creation (``np.arange``); the storage order never changes (MPM's slab sort sorts an index list,
not the point arrays; DEM's cell sort likewise), but a point removed from the domain (past the
chute end) drops out of every later snapshot, which shifts the array positions of all points
after it. Points are therefore matched by ``id`` (:func:`match_points`), by index only for a file
without ids holding the same number of points in both snapshots.

Like compare.paper_figures, this module never imports :mod:`compare.report` (the report imports it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kinematics
from .kinematics import weighted_quantile as _wq


FRONT_FRACTION = 0.10
"""Fig. 3/4: the front is the 10 % of the mass furthest down the chute."""
N_STRIPS = 8
"""Fig. 5: number of equal-width x strips over the central 98 % of the mass before impact."""
MIN_STRIP_POINTS = 10
"""Fig. 5: a strip with fewer matched points (before or after) is not measured (its fit is noise)."""
MIN_CELL_FILL = 0.10
"""Fig. 4: a grid cell counts (is drawn and measured) when it holds at least this fraction of the
mass of a cell full of the bulk material, m_cell ≥ 0.1 ρ_bulk W dx dz: one saltating grain does
not make a velocity field."""


def snapshot_times(result) -> np.ndarray:
    """Snapshot times of a result, s (empty array when it has none)."""
    return np.array([s.time_s for s in result.snapshots], float)


def nearest_snapshot(result, t: float):
    """The snapshot whose time is nearest ``t`` (s); None when the result has none or t is NaN."""
    times = snapshot_times(result)
    if len(times) == 0 or not math.isfinite(t):
        return None
    return result.snapshots[int(np.argmin(np.abs(times - t)))]


def last_snapshot_before(result, t: float):
    """The last snapshot at or before ``t`` (s) — "just before impact" for t the first contact,
    as :func:`compare.kinematics.impact_state` picks it; None when there is none or t is NaN."""
    times = snapshot_times(result)
    if len(times) == 0 or not math.isfinite(t):
        return None
    k = np.nonzero(times <= t + 1e-12)[0]
    return result.snapshots[int(k[-1])] if len(k) else None


def point_half_size(snap, result) -> np.ndarray:
    """Half the size of each point, m, shape (N,): a DEM grain's radius (``radius_m``); an MPM
    point's half spacing, ½√(V/W) in plane strain (all points at one y, or ``numerics.dim`` = 2;
    V the point volume, W the model's channel width), ½ V^(1/3) in 3-D."""
    if "radius_m" in snap.fields:
        return np.asarray(snap["radius_m"], float)
    v = np.asarray(snap["volume_m3"], float)
    y = np.asarray(snap["position_m"], float)[:, 1]
    plane = result.numerics.get("dim") == 2 or (len(y) and np.ptp(y) == 0.0)
    if plane:
        return 0.5 * np.sqrt(v / result.channel_width_m)
    return 0.5 * np.cbrt(v)


def match_points(a, b):
    """Indices (ia, ib) of the points present in both snapshots and how they were matched:
    by the ``id`` field when both carry it, else by index when both hold the same number of
    points (see the module docstring), else nothing ("none")."""
    if "id" in a.fields and "id" in b.fields:
        _, ia, ib = np.intersect1d(np.asarray(a["id"]), np.asarray(b["id"]), return_indices=True)
        return ia, ib, "id"
    na, nb = len(a["mass_kg"]), len(b["mass_kg"])
    if na == nb:
        return np.arange(na), np.arange(nb), "index"
    return np.zeros(0, int), np.zeros(0, int), "none"


# ------------------------------------------------------------------ measures
def sample_shape(snap, half_size, bin_m: float) -> dict:
    """Side-view shape of a sample (chute frame, m), from points i with centre (x_i, z_i), mass
    m_i and half-size r_i (:func:`point_half_size`):

    - ``length_m`` L = max(x_i + r_i) − min(x_i − r_i);
    - the top of the sample per x-bin b (n_b = max(3, round(L / bin_m)) equal bins over that
      extent, a point in the bin of its centre): top_b = max(z_i + r_i);
    - ``height_mean_m`` = mean_b top_b, ``height_max_m`` = max_b top_b;
    - ``top_std_m`` = standard deviation of top_b over the bins (0 for a flat box: the
      irregularity of the upper surface);
    - ``top_bulge_m`` = mean top_b of the bins centred in the middle third of L minus that of the
      outer two thirds (> 0: the top is convex, higher in the middle);
    - ``centroid_x_m``, ``centroid_z_m`` = Σ m x / Σ m, Σ m z / Σ m.
    """
    p = np.asarray(snap["position_m"], float)
    r = np.asarray(half_size, float)
    x, z = p[:, 0], p[:, 2]
    x0, x1 = float(np.min(x - r)), float(np.max(x + r))
    L = x1 - x0
    nb = max(3, int(round(L / bin_m))) if bin_m > 0 else 3
    edges = np.linspace(x0, x1, nb + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, nb - 1)
    top = np.full(nb, np.nan)
    np.fmax.at(top, idx, z + r)
    occ = np.isfinite(top)
    centres = 0.5 * (edges[1:] + edges[:-1])
    mid = occ & (centres >= x0 + L / 3) & (centres <= x0 + 2 * L / 3)
    out_ = occ & ~mid
    xc, zc = kinematics.centroid(snap)
    return {"length_m": L, "height_mean_m": float(np.mean(top[occ])), "height_max_m": float(np.max(top[occ])),
            "top_std_m": float(np.std(top[occ])),
            "top_bulge_m": float(np.mean(top[mid]) - np.mean(top[out_])) if mid.any() and out_.any() else math.nan,
            "centroid_x_m": xc, "centroid_z_m": zc, "_edges": edges, "_top": top}


def front_motion(snap, first=None, fraction: float = FRONT_FRACTION) -> dict:
    """How much faster the front of a sample moves than the rest (one snapshot, chute frame).

    x_f = the mass-weighted (1 − fraction) quantile of x; the front is the points with x ≥ x_f
    (the ``fraction`` = 10 % of the mass furthest down the chute), the rest the others.

    - ``front_vx_m_s``, ``rest_vx_m_s``: mass-weighted mean v_x of each, m/s;
    - ``front_ratio`` = front_vx / rest_vx (1: the sample moves as one block, > 1: the front
      runs ahead; NaN when the rest is not moving down the chute, rest_vx ≤ 0);
    - ``vx_cv`` = √(Σ m (v_x − v̄_x)² / Σ m) / v̄_x over all points (0: homogeneous);
    - ``front_x_m`` = x_f, ``length_m`` = x_0.99 − x_0.01 (mass quantiles: the extent of 98 % of
      the mass);
    - with ``first`` (the t = 0 snapshot), the displacement u_x = x(t) − x(0) of the points
      matched by :func:`match_points`: ``disp_ratio`` = mean u_x of the front / of the rest
      (NaN without a match).
    """
    p = np.asarray(snap["position_m"], float)
    v = np.asarray(snap["velocity_m_s"], float)[:, 0]
    m = np.asarray(snap["mass_kg"], float)
    x = p[:, 0]
    xf = _wq(x, m, 1.0 - fraction)
    front = x >= xf
    rest = ~front

    def mean(sel, q):
        return float(np.sum(m[sel] * q[sel]) / np.sum(m[sel])) if np.sum(m[sel]) > 0 else math.nan

    fv, rv = mean(front, v), mean(rest, v)
    vbar = float(np.sum(m * v) / np.sum(m))
    cv = float(math.sqrt(np.sum(m * (v - vbar) ** 2) / np.sum(m)) / vbar) if vbar > 0 else math.nan
    out = {"front_vx_m_s": fv, "rest_vx_m_s": rv, "front_ratio": fv / rv if rv > 0 else math.nan,
           "vx_cv": cv, "front_x_m": xf, "length_m": _wq(x, m, 0.99) - _wq(x, m, 0.01), "disp_ratio": math.nan}
    if first is not None:
        i0, i1, how = match_points(first, snap)
        if how != "none" and len(i1):
            u = np.full(len(x), np.nan)
            u[i1] = x[i1] - np.asarray(first["position_m"], float)[i0, 0]
            ok = np.isfinite(u)
            uf, ur = mean(front & ok, np.nan_to_num(u)), mean(rest & ok, np.nan_to_num(u))
            out["disp_ratio"] = uf / ur if ur > 0 else math.nan
    return out


def velocity_field(snap, x_edges, z_edges, rho_bulk: float, width_m: float, min_fill: float = MIN_CELL_FILL):
    """Mass-weighted mean v_x per x–z grid cell, m/s: (vx, mass), both shape (nz, nx), vx[j, i] =
    Σ m v_x / Σ m over the points whose centre lies in cell (x_edges[i:i+2], z_edges[j:j+2]),
    NaN where the cell holds less than ``min_fill`` × ρ_bulk W dx dz of mass (kg/m³, m)."""
    p = np.asarray(snap["position_m"], float)
    m = np.asarray(snap["mass_kg"], float)
    v = np.asarray(snap["velocity_m_s"], float)[:, 0]
    nx, nz = len(x_edges) - 1, len(z_edges) - 1
    ix = np.searchsorted(x_edges, p[:, 0], side="right") - 1
    iz = np.searchsorted(z_edges, p[:, 2], side="right") - 1
    ok = (ix >= 0) & (ix < nx) & (iz >= 0) & (iz < nz)
    flat = iz[ok] * nx + ix[ok]
    mass = np.bincount(flat, weights=m[ok], minlength=nx * nz).reshape(nz, nx)
    mom = np.bincount(flat, weights=m[ok] * v[ok], minlength=nx * nz).reshape(nz, nx)
    full = rho_bulk * width_m * np.outer(np.diff(z_edges), np.diff(x_edges))
    with np.errstate(invalid="ignore", divide="ignore"):
        vx = np.where(mass >= min_fill * full, mom / mass, np.nan)
    return vx, mass


def _strip_fit(x, z, m):
    """Mass-weighted least-squares line x = x̄ + b (z − z̄) of one strip's points: (b = dx/dz,
    width = (q_0.9 − q_0.1) / 0.8 of the residuals (the width along x of a uniformly filled
    strip, whatever its tilt), bow = −c (z_max − z_min)² / 4 of the quadratic fit x = a + b' z +
    c z² (the offset of its middle from the chord of its ends, > 0 towards the wall), m)."""
    W = m.sum()
    zb, xb = np.sum(m * z) / W, np.sum(m * x) / W
    szz = np.sum(m * (z - zb) ** 2)
    if not szz > 0:
        return math.nan, math.nan, math.nan
    b = float(np.sum(m * (z - zb) * (x - xb)) / szz)
    res = x - xb - b * (z - zb)
    width = (_wq(res, m, 0.9) - _wq(res, m, 0.1)) / 0.8
    bow = math.nan
    if len(np.unique(z)) >= 3:
        zs = (z - zb) / math.sqrt(szz / W)          # scaled for a well-conditioned fit
        A = np.stack([np.ones_like(zs), zs, zs * zs], axis=1) * np.sqrt(m)[:, None]
        coef = np.linalg.lstsq(A, x * np.sqrt(m), rcond=None)[0]
        c = coef[2] / (szz / W)
        bow = float(-c * (z.max() - z.min()) ** 2 / 4)
    return b, float(width), bow


@dataclass
class Bands:
    """The colour bands of Fig. 5: strips of x of the ``before`` snapshot followed to ``after``.

    ``strip`` (N_before,): strip index of each point of the before snapshot (−1: in neither 1 %
    tail's strip, or not measured); ``edges`` (n+1,) the strips' x edges at the before time, m;
    per strip (n,): ``points`` matched and kept, ``width_before_m``, ``width_after_m``,
    ``compression`` = width_after / width_before, ``tilt_before_deg``, ``tilt_after_deg`` =
    atan(b) of the strip's fitted dx/dz, ``shear_deg`` = atan(b_after − b_before), ``bow_after_m``
    (see :func:`_strip_fit`); the medians over the measured strips; ``matched_by`` ("id", "index",
    "none"); ``kept_fraction``: the share of the before snapshot's mass matched and kept (not lost,
    not over the wall) at the after time; ``after_index`` (N_before,): the matching point of the
    after snapshot (−1: none)."""

    strip: np.ndarray
    edges: np.ndarray
    points: np.ndarray
    width_before_m: np.ndarray
    width_after_m: np.ndarray
    compression: np.ndarray
    tilt_before_deg: np.ndarray
    tilt_after_deg: np.ndarray
    shear_deg: np.ndarray
    bow_after_m: np.ndarray
    matched_by: str
    kept_fraction: float
    after_index: np.ndarray

    def _med(self, a):
        a = np.asarray(a, float)
        a = a[np.isfinite(a)]
        return float(np.median(a)) if len(a) else math.nan

    @property
    def median_compression(self) -> float:
        return self._med(self.compression)

    @property
    def median_shear_deg(self) -> float:
        return self._med(self.shear_deg)

    @property
    def median_bow_m(self) -> float:
        return self._med(self.bow_after_m)

    @property
    def measured(self) -> int:
        return int(np.sum(np.isfinite(self.compression)))


def band_deformation(before, after, n_strips: int = N_STRIPS, x_max: float | None = None,
                     min_points: int = MIN_STRIP_POINTS) -> Bands:
    """Strips normal to the chute base at the ``before`` time and their deformation at ``after``.

    Strips: ``n_strips`` equal-width bins of x over [x_0.01, x_0.99] (mass quantiles of the
    before snapshot; the 1 % tails at either end are in no strip). The points of a strip are
    followed to the after snapshot by :func:`match_points`; those lost or beyond ``x_max`` there
    (over the retaining wall, m) are left out of both times. Per strip, from the mass-weighted
    line x = x̄ + b (z − z̄) fitted at each time (:func:`_strip_fit`):

    - compression ratio c = w_after / w_before, w = (q_0.9 − q_0.1)/0.8 of the residuals about
      the line: the strip's mean width along x (normal to the wall) at a given height, so a tilt
      does not count as widening (c < 1: compressed towards the wall);
    - shear angle γ = atan(b_after − b_before), degrees: the tilt from the base-normal the strip
      acquired (> 0: its top moved towards the wall relative to its base). For a simple shear
      x' = x + z tan γ0 of the points, b_after = b_before + tan γ0 and w is unchanged, so γ = γ0
      and c = 1 exactly; for a pure compression x' = x0 + (x − x0) c0, w_after = c0 w_before and
      b_after = c0 b_before, so c = c0 and γ = atan((c0 − 1) b_before) ≈ 0 (the strips start
      vertical, b_before ≈ 0).

    A strip with fewer than ``min_points`` kept points is not measured (NaN).
    """
    pb = np.asarray(before["position_m"], float)
    mb = np.asarray(before["mass_kg"], float)
    xb, zb = pb[:, 0], pb[:, 2]
    lo, hi = _wq(xb, mb, 0.01), _wq(xb, mb, 0.99)
    edges = np.linspace(lo, hi, n_strips + 1)
    strip = np.searchsorted(edges, xb, side="right") - 1
    strip[xb == hi] = n_strips - 1
    strip[(xb < lo) | (xb > hi)] = -1
    ib, ia, how = match_points(before, after)
    pa = np.asarray(after["position_m"], float)
    after_index = np.full(len(xb), -1)
    after_index[ib] = ia
    keep = after_index >= 0
    if x_max is not None:
        keep[keep] &= pa[after_index[keep], 0] <= x_max
    after_index[~keep] = -1
    nan = np.full(n_strips, np.nan)
    out = {k: nan.copy() for k in ("wb", "wa", "c", "tb", "ta", "g", "bow")}
    npts = np.zeros(n_strips, int)
    for k in range(n_strips):
        sel = (strip == k) & keep
        npts[k] = int(sel.sum())
        if npts[k] < min_points:
            continue
        m = mb[sel]
        b0, w0, _ = _strip_fit(xb[sel], zb[sel], m)
        q = pa[after_index[sel]]
        b1, w1, bow1 = _strip_fit(q[:, 0], q[:, 2], m)
        out["wb"][k], out["wa"][k] = w0, w1
        out["c"][k] = w1 / w0 if w0 > 0 else math.nan
        out["tb"][k], out["ta"][k] = math.degrees(math.atan(b0)), math.degrees(math.atan(b1))
        out["g"][k] = math.degrees(math.atan(b1 - b0))
        out["bow"][k] = bow1
    strip_meas = strip.copy()
    strip_meas[~keep] = -1
    kept = float(mb[keep].sum() / mb.sum()) if mb.sum() > 0 else math.nan
    return Bands(strip=strip_meas, edges=edges, points=npts, width_before_m=out["wb"], width_after_m=out["wa"],
                 compression=out["c"], tilt_before_deg=out["tb"], tilt_after_deg=out["ta"], shear_deg=out["g"],
                 bow_after_m=out["bow"], matched_by=how, kept_fraction=kept, after_index=after_index)
