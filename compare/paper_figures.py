"""The founding paper's Figs 2–6 (shared/seeds/002, section 4) redrawn from our result files, each
with one measured sentence saying whether the paper's observation holds in our runs.

Frame and units: the chute frame of DESIGN.md §2 (x down the chute along its base towards the
retaining wall, z normal to the base, y across); lengths in m, velocities in m/s, times in s since
release, forces per unit channel width in kN/m (each model's force divided by its own width,
:func:`compare.signals.wall_force_kN_m`, through :class:`compare.metrics.RunAnalysis`), angles in
degrees. Every side view projects all points across the width onto the x–z plane.

The figures and their measures (definitions in each function's docstring):

- Fig. 2 (:func:`fig2_initial`, :func:`sample_shape`): the t = 0 sample — length, mean / largest
  height and irregularity of its upper surface, centroid. Paper: the MPM sample is a regular box,
  the DEM one taller with an irregular, slightly curved top.
- Fig. 3 (:func:`fig3_deformed`, :func:`front_motion`): the snapshot nearest t = 0.24 s — mean
  v_x of the front 10 % of the mass over that of the rest. Paper: DEM deforms homogeneously, a
  front wedge of the MPM sample moves further.
- Fig. 4 (:func:`fig4_velocity`, :func:`velocity_field`): the mass-weighted mean v_x on one x–z
  grid, one colour scale, at a common propagation time, at each solver's first contact and at its
  peak force. Paper: similar thickness, the DEM flow longer with a faster front.
- Fig. 5 (:func:`fig5_bands`, :func:`band_deformation`): strips of x (normal to the base) of the
  last snapshot before first contact, followed by point id to the end — per strip the compression
  ratio of its width along x and the shear angle it acquires. Paper: DEM strips are compressed
  normal to the wall, MPM strips sheared.
- Fig. 6 (:func:`fig6_force`): the normal force on the retaining wall, kN/m, with the experiment's
  measured maximum (:mod:`compare.references`; for a reduced variant for orientation only). Paper
  (θ = 40°): a peak above the static force, higher in MPM; (θ = 30°): a rise to a constant, MPM
  lower; both above the experiment's maximum.

:func:`paper_figures` returns them as :class:`PaperFigure` (figure open, not saved). This module
never imports :mod:`compare.report` (the report imports it).

Point order across snapshots (checked in dem/solver.py and mpm/solver.py ``snapshot``): both
solvers write the arrays of their ACTIVE points in storage order with ``id`` = the point's index
at creation (``np.arange``); the storage order never changes (MPM's slab sort sorts an index list,
not the point arrays; DEM's cell sort likewise), but a point removed from the domain (past the
chute end) drops out of every later snapshot, which shifts the array positions of all points
after it. Points are therefore matched by ``id`` (:func:`match_points`), by index only for a file
without ids holding the same number of points in both snapshots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from . import kinematics, references  # noqa: E402
from granbench.cases.solvers import descriptors
from .names import COLORS, NAMES  # noqa: E402
from .kinematics import weighted_quantile as _wq  # noqa: E402

PAPER_T_DEFORMED_S = 0.24
"""The time of the paper's Fig. 3 (s since release)."""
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
SHAPE_TOL_M = 1e-6
"""Fig. 2: heights or roughnesses differing by less than 1 µm count as equal (rounding, not shape)."""
HOMOGENEOUS_TOL = 0.25
"""Fig. 3: a front/rest mean-v_x ratio within 1 ± 0.25 counts as "deforms homogeneously" and one
above 1.25 as "a front wedge runs ahead" (the paper's words are qualitative; the threshold is ours)."""
SIMILAR_THICKNESS = 0.25
"""Fig. 4: thicknesses within ±25 % of their mean count as "similar" (the paper's word; the
free-surface height of a flow a few grains deep is itself uncertain by about one grain, d50)."""
FS = 9          # legend / tick font size, pt
FS_LABEL = 10   # axis labels and titles, pt


@dataclass
class PaperFigure:
    key: str          # "fig2_initial", "fig3_deformed", "fig4_velocity", "fig5_bands", "fig6_force"
    title: str        # e.g. "Paper Fig. 3 — the deformed sample at t = 0.24 s"
    fig: "matplotlib.figure.Figure"   # NOT closed, NOT saved; the report saves PNG+SVG and closes it
    caption: str      # what is drawn, units, which snapshot times were used
    finding: str      # the ONE measured sentence (numbers with units), incl. "holds"/"does not hold"/"partly"
    measures: dict = field(default_factory=dict)   # the numbers behind the sentence, name → float


# ------------------------------------------------------------------ small helpers
def _order(analyses: dict) -> list:
    """Solvers in drawing order: dem, mpm, then the others as given (None entries dropped)."""
    keys = [k for k, v in analyses.items() if v is not None]
    own = tuple(descriptors())
    return [k for k in own if k in keys] + [k for k in keys if k not in own]


def _paper_pair(keys):
    """(discrete, continuum): the paper's observations set the particle method against the continuum
    one; the first registered solver of each kind (descriptor ``kind``: DEM, MPM) present in ``keys``,
    else None."""
    pick = [next((n for n, d in descriptors().items() if d.kind == kind and n in keys), None)
            for kind in ("discrete", "continuum")]
    return tuple(pick) if all(pick) else None


def _name(solver: str) -> str:
    return NAMES[solver]   # "MPM (small_mu_i)" for mpm:small_mu_i, as the tables say


def _colours(solvers) -> dict:
    """{solver: colour}, the report's own (compare.names.COLORS: a solver is one colour in every figure)."""
    return {s: COLORS[s] for s in solvers}


def _style(ax):
    ax.tick_params(labelsize=FS)
    ax.xaxis.label.set_size(FS_LABEL)
    ax.yaxis.label.set_size(FS_LABEL)


def _verdict(checks) -> str:
    """"holds" when every check passes, "partly holds" when some do, else "does not hold"."""
    checks = [bool(c) for c in checks]
    if checks and all(checks):
        return "holds"
    return "partly holds" if any(checks) else "does not hold"


def _missing_note(solvers) -> str:
    miss = [NAMES[s] for s in descriptors() if s not in solvers]
    return f" (no {' or '.join(miss)} result)" if miss else ""


def _f(v, fmt=".3g") -> str:
    return "n/a" if v is None or not np.isfinite(v) else format(float(v), fmt)


def _m(v) -> str:
    """A length in m, 3 significant digits."""
    return _f(v) + " m"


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


# ------------------------------------------------------------------ figures
def _with_snaps(analyses, solvers):
    return [s for s in solvers if analyses[s].result.snapshots]


def _no_snap_note(analyses, solvers) -> str:
    none = [_name(s) for s in solvers if not analyses[s].result.snapshots]
    return f"; {', '.join(none)} wrote no snapshots (left out)" if none else ""


def _case(analyses, solvers):
    return analyses[solvers[0]].result.case


def _label(analyses, solvers) -> str:
    r = analyses[solvers[0]].result
    return r.attrs.get("case_label", r.case.label)


def _draw_chute(ax, g):
    ax.axhline(0, color="0.3", lw=1)
    if g.retaining_wall:
        ax.plot([g.wall_x_m] * 2, [0, g.wall_height_m], color="k", lw=3)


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


def fig4_velocity(analyses: dict) -> PaperFigure | None:
    """Paper Fig. 4: v_x binned on one x–z grid (cells max(d50, 10 mm) square; a cell counts with
    ≥ 10 % of a full cell's mass, :data:`MIN_CELL_FILL`), one colour scale, at three phases:
    ``prop`` = the common propagation time (each solver's snapshot nearest the last snapshot time
    before the earliest first contact of all solvers), ``contact`` = each solver's snapshot nearest
    its own first contact, ``peak`` = nearest its own peak-force time. Measures per solver s and
    phase p: ``s_p_time_s``, ``s_p_vx_max_m_s`` (largest cell mean), ``s_p_vx_mean_m_s``
    (mass-weighted mean of all points), ``s_p_x_fastest_m`` (x of that cell), ``s_p_front_x_m``
    (99 % mass front); at ``prop`` also ``s_length_m`` (x_0.99 − x_0.01), ``s_thickness_m``
    (mean free-surface height of the bins deeper than d50/2, as
    :func:`compare.kinematics.impact_state` measures the flow depth) and ``s_front_vx_m_s``
    (front 10 %). Verdict: "similar thickness, DEM longer with a faster front" holds when the
    thicknesses are within ±25 % of their mean, L_DEM > L_MPM and front v_x DEM > MPM."""
    solvers = _order(analyses)
    have = _with_snaps(analyses, solvers)
    if not have:
        return None
    case = _case(analyses, have)
    g, mat = case.geometry, case.material
    rho = kinematics.bulk_density(case)
    arrs = [analyses[s].force.arrival for s in have if math.isfinite(analyses[s].force.arrival)]
    ref = analyses[have[0]].result
    times0 = snapshot_times(ref)
    if arrs:
        before = times0[times0 <= min(arrs) + 1e-12]
        t_prop = float(before[-1]) if len(before) else float(times0[0])
    else:
        t_prop = float(times0[-1]) / 2
    phases = [("prop", "propagation"), ("contact", "first contact"), ("peak", "peak force")]
    want = {}
    for s in have:
        fa = analyses[s].force
        want[s] = {"prop": t_prop, "contact": fa.arrival, "peak": fa.t_peak}
    cell = max(mat.d50_m, 0.01)
    x_edges = np.arange(0.0, g.chute_length_m + 0.5 * cell, cell)
    ztop = max(1.3 * g.sample_height_m, (g.wall_height_m or 0) * 1.15)
    z_edges = np.arange(0.0, ztop + 0.5 * cell, cell)
    fields, meas, snaps = {}, {}, {}
    for s in have:
        r = analyses[s].result
        for p, _ in phases:
            sn = nearest_snapshot(r, want[s][p])
            if sn is None:
                continue
            vx, mass = velocity_field(sn, x_edges, z_edges, rho, r.channel_width_m)
            fields[s, p], snaps[s, p] = vx, sn
            m = np.asarray(sn["mass_kg"], float)
            v = np.asarray(sn["velocity_m_s"], float)[:, 0]
            meas[f"{s}_{p}_time_s"] = sn.time_s
            if np.isfinite(vx).any():
                j, i = np.unravel_index(np.nanargmax(vx), vx.shape)
                meas[f"{s}_{p}_vx_max_m_s"] = float(vx[j, i])
                meas[f"{s}_{p}_x_fastest_m"] = float(0.5 * (x_edges[i] + x_edges[i + 1]))
            else:
                meas[f"{s}_{p}_vx_max_m_s"] = meas[f"{s}_{p}_x_fastest_m"] = math.nan
            meas[f"{s}_{p}_vx_mean_m_s"] = float(np.sum(m * v) / np.sum(m))
            meas[f"{s}_{p}_front_x_m"] = kinematics.front_position(sn)
        sn = snaps.get((s, "prop"))
        if sn is not None:
            fm = front_motion(sn)
            df = kinematics.bin_snapshot(sn, kinematics.case_grid(case), rho, r.channel_width_m)
            deep = df.depth_mass_m >= mat.d50_m / 2
            meas[f"{s}_length_m"] = fm["length_m"]
            meas[f"{s}_thickness_m"] = float(df.surface_m[deep].mean()) if deep.any() else math.nan
            meas[f"{s}_front_vx_m_s"] = fm["front_vx_m_s"]
    occ_rows = [int(np.nonzero(np.isfinite(f).any(axis=1))[0][-1]) for f in fields.values() if np.isfinite(f).any()]
    if occ_rows:   # crop the empty sky: two cells above the highest counted cell
        ztop = min(ztop, float(z_edges[min(len(z_edges) - 1, max(occ_rows) + 3)]))
    vals = np.concatenate([f[np.isfinite(f)] for f in fields.values()] or [np.zeros(1)])
    vmin, vmax = min(0.0, float(vals.min())), max(float(vals.max()), 1e-6)
    panel_w = 8.4 / len(solvers)
    fig, axes = plt.subplots(len(phases), len(solvers), squeeze=False, sharex=True, sharey=True,
                             figsize=(10, 0.8 + len(phases) * (0.55 + panel_w * ztop / g.chute_length_m)),
                             layout="constrained")
    im = None
    for j, s in enumerate(solvers):
        for i, (p, pname) in enumerate(phases):
            ax = axes[i, j]
            _draw_chute(ax, g)
            if (s, p) in fields:
                im = ax.pcolormesh(x_edges, z_edges, np.ma.masked_invalid(fields[s, p]), cmap="viridis",
                                   vmin=vmin, vmax=vmax, rasterized=True)
                ax.set_title(f"{_name(s)}, {pname}\nt = {snaps[s, p].time_s:.3g} s, max "   # two lines: three
                             f"{_f(meas[f'{s}_{p}_vx_max_m_s'])} m/s", fontsize=FS)             # columns ran together
            else:
                why = "no snapshots" if s not in have else f"no {pname} time"
                ax.text(0.5, 0.5, f"{_name(s)}: {why}", transform=ax.transAxes, ha="center",
                        va="center", color="0.4", fontsize=FS)
            ax.set_aspect("equal")
            ax.set_xlim(0, g.chute_length_m)
            ax.set_ylim(0, ztop)
            if j == 0:
                ax.set_ylabel("z (m)")
            if i == len(phases) - 1:
                ax.set_xlabel("x along the chute (m)")
            _style(ax)
    if im is not None:
        cb = fig.colorbar(im, ax=axes.ravel().tolist(), shrink=0.9, pad=0.01)
        cb.set_label("mass-weighted mean v_x (m/s)", fontsize=FS_LABEL)
        cb.ax.tick_params(labelsize=FS)
    fig.suptitle(f"{_label(analyses, have)}: x-velocity field (cells {cell * 1e3:.3g} mm, all points across the "
                 "width)", fontsize=FS_LABEL)
    parts = [f"{_name(s)} {_m(meas.get(f'{s}_length_m'))} long (98 % of the mass), "
             f"{_m(meas.get(f'{s}_thickness_m'))} thick, front-10 % v_x {_f(meas.get(f'{s}_front_vx_m_s'))} m/s "
             f"(fastest cell {_f(meas.get(f'{s}_prop_vx_max_m_s'))} m/s at x = {_m(meas.get(f'{s}_prop_x_fastest_m'))}"
             f", front at {_m(meas.get(f'{s}_prop_front_x_m'))})" for s in have]
    peaks = [f"{_name(s)} {_f(meas.get(f'{s}_peak_vx_max_m_s'))} m/s at {_f(meas.get(f'{s}_peak_time_s'))} s"
             for s in have]
    if all(k in meas for k in ("dem_length_m", "mpm_length_m")):
        th_d, th_m = meas["dem_thickness_m"], meas["mpm_thickness_m"]
        similar = abs(th_d - th_m) <= SIMILAR_THICKNESS * 0.5 * (th_d + th_m)
        longer = meas["dem_length_m"] > meas["mpm_length_m"]
        faster = meas["dem_front_vx_m_s"] > meas["mpm_front_vx_m_s"]
        meas["thickness_ratio_dem_mpm"] = th_d / th_m if th_m > 0 else math.nan
        meas["length_ratio_dem_mpm"] = meas["dem_length_m"] / meas["mpm_length_m"]
        tail = (f"; thickness {'similar' if similar else 'not similar'} "
                f"(DEM/MPM {_f(meas['thickness_ratio_dem_mpm'])}),"
                f" DEM {'longer' if longer else 'not longer'} (×{_f(meas['length_ratio_dem_mpm'])}) and its front "
                f"{'faster' if faster else 'not faster'}, so the paper's 'similar thickness, longer DEM flow with "
                f"faster front' {_verdict([similar, longer, faster])}")
    else:
        tail = "; the DEM-vs-MPM contrast cannot be checked" + _missing_note(have)
    finding = (f"At the common propagation time {t_prop:.3g} s: " + "; ".join(parts)
               + "; largest cell v_x near the peak force " + ", ".join(peaks) + tail
               + _no_snap_note(analyses, solvers) + ".")
    caption = ("Mass-weighted mean x-velocity v_x (m/s) on one x–z grid of "
               f"{cell * 1e3:.3g} mm cells (a cell is drawn when it holds ≥ {MIN_CELL_FILL:g} of a full cell's "
               "mass ρ_bulk·W·dx·dz), one colour scale for all panels. Rows: the common propagation time (the last "
               "snapshot before the earliest first contact), each solver's own first contact and peak force "
               "(nearest snapshots: " + "; ".join(
                   f"{_name(s)} " + ", ".join(f"{meas[f'{s}_{p}_time_s']:.3g}" for p, _ in phases
                                              if f"{s}_{p}_time_s" in meas) + " s" for s in have) + ").")
    return PaperFigure("fig4_velocity", "Paper Fig. 4 — x-velocity field during propagation and impact", fig,
                       caption, finding, meas)


def fig5_bands(analyses: dict, n_strips: int = N_STRIPS) -> PaperFigure | None:
    """Paper Fig. 5: points coloured by x strips of the last snapshot before first contact, the
    same points (matched by id) at the peak force and at the end. Measures per solver s
    (:func:`band_deformation`, before → end): ``s_before_s``, ``s_after_s``,
    ``s_compression_median``, ``s_shear_deg_median``, ``s_bow_median_m``, ``s_strips_measured``,
    ``s_kept_fraction``, ``s_matched_by_id`` (1/0); before → peak: ``s_peak_compression_median``,
    ``s_peak_shear_deg_median``. Verdict: "DEM compressed, MPM sheared" holds when
    c_DEM < c_MPM and |γ_MPM| > |γ_DEM| (medians over the strips)."""
    solvers = _order(analyses)
    have = _with_snaps(analyses, solvers)
    if not have:
        return None
    case = _case(analyses, have)
    g = case.geometry
    x_max = g.wall_x_m if g.retaining_wall else None
    meas, bands, rows, notes = {}, {}, {}, []
    for s in have:
        ra = analyses[s]
        r = ra.result
        b = last_snapshot_before(r, ra.force.arrival)
        if b is None:
            notes.append(f"{_name(s)} never reaches the wall (no first contact): not banded")
            continue
        a = r.snapshots[-1]
        pk = nearest_snapshot(r, ra.force.t_peak)
        bd = band_deformation(b, a, n_strips, x_max)
        bands[s] = bd
        rows[s] = [("before impact", b), ("peak force", pk), ("end", a)]
        bp = band_deformation(b, pk, n_strips, x_max)
        meas.update({f"{s}_before_s": b.time_s, f"{s}_after_s": a.time_s, f"{s}_peak_s": pk.time_s,
                     f"{s}_compression_median": bd.median_compression, f"{s}_shear_deg_median": bd.median_shear_deg,
                     f"{s}_bow_median_m": bd.median_bow_m, f"{s}_strips_measured": float(bd.measured),
                     f"{s}_kept_fraction": bd.kept_fraction, f"{s}_matched_by_id": float(bd.matched_by == "id"),
                     f"{s}_peak_compression_median": bp.median_compression,
                     f"{s}_peak_shear_deg_median": bp.median_shear_deg})
        if bd.matched_by != "id":
            notes.append(f"{_name(s)} points matched by {bd.matched_by} (no id field)")
        if b.time_s >= a.time_s:
            notes.append(f"{_name(s)}'s last snapshot is the one before impact: no deformation to measure")
    cmap = plt.get_cmap("tab10")
    shown = [s for s in solvers if s in bands] or solvers
    xs = [float(np.min(sn["position_m"][:, 0])) for s in bands for _, sn in rows[s]]
    x_lo = max(0.0, min(xs) - 0.02) if xs else 0.0
    x_hi = (g.wall_x_m + 0.03) if g.retaining_wall else g.chute_length_m
    zs = [float(np.max(sn["position_m"][:, 2])) for s in bands for _, sn in rows[s]]
    z_hi = 1.1 * max(zs) if zs else g.sample_height_m
    panel_w = 8.8 / len(shown)
    fig, axes = plt.subplots(3, len(shown), squeeze=False, sharex=True, sharey=True, layout="constrained",
                             figsize=(10, 0.8 + 3 * (0.55 + panel_w * (z_hi + 0.005) / (x_hi - x_lo))))
    for j, s in enumerate(shown):
        for i in range(3):
            ax = axes[i, j]
            _draw_chute(ax, g)
            if s not in bands:
                ax.text(0.5, 0.5, f"{_name(s)}: no bands", transform=ax.transAxes, ha="center", va="center",
                        color="0.4", fontsize=FS)
                continue
            bd = bands[s]
            what, sn = rows[s][i]
            if i == 0:
                pos, strip = np.asarray(sn["position_m"]), bd.strip
            else:
                ib, ia, _ = match_points(rows[s][0][1], sn)
                pos = np.asarray(sn["position_m"])[ia]
                strip = bd.strip[ib]
            colours = np.where(strip[:, None] >= 0, np.array([cmap(k % 10) for k in np.maximum(strip, 0)]),
                               np.array(matplotlib.colors.to_rgba("0.8")))
            ax.scatter(pos[:, 0], pos[:, 2], c=colours, s=1.5 if len(pos) > 2000 else 5, linewidths=0,
                       rasterized=True)
            if i == 0:
                for e in bd.edges:
                    ax.axvline(e, color="0.6", lw=0.5)
            title = f"{_name(s)}, {what}\nt = {sn.time_s:.3g} s"   # two lines: three columns ran together
            if i > 0:
                bb = bd if i == 2 else band_deformation(rows[s][0][1], sn, n_strips, x_max)
                title += f", median c {_f(bb.median_compression)}, shear {_f(bb.median_shear_deg)}°"
            ax.set_title(title, fontsize=FS)
            ax.set_aspect("equal")
            ax.set_xlim(x_lo, x_hi)
            ax.set_ylim(-0.005, z_hi)
            if j == 0:
                ax.set_ylabel("z (m)")
            if i == 2:
                ax.set_xlabel("x along the chute (m)")
            _style(ax)
    fig.suptitle(f"{_label(analyses, have)}: colour bands (x strips before impact, followed by point id)",
                 fontsize=FS_LABEL)
    parts = [f"{_name(s)} ({meas[f'{s}_before_s']:.3g} → {meas[f'{s}_after_s']:.3g} s, "
             f"{int(meas[f'{s}_strips_measured'])} strips): width ratio {_f(meas[f'{s}_compression_median'])}, shear "
             f"{_f(meas[f'{s}_shear_deg_median'])}°, bow {_f(meas[f'{s}_bow_median_m'] * 1e3)} mm" for s in bands]
    pair = _paper_pair(bands)
    if pair:
        cd, cm = meas[f"{pair[0]}_compression_median"], meas[f"{pair[1]}_compression_median"]
        gd, gm = abs(meas[f"{pair[0]}_shear_deg_median"]), abs(meas[f"{pair[1]}_shear_deg_median"])
        comp, shear = cd < cm, gm > gd
        tail = (f"; DEM {'is' if comp else 'is not'} compressed more than MPM and MPM "
                f"{'is' if shear else 'is not'} sheared more than DEM, so the paper's 'DEM strips compressed "
                f"normal to the wall, MPM strips sheared' {_verdict([comp, shear])}")
    else:
        tail = "; the DEM-vs-MPM contrast cannot be checked" + _missing_note(list(bands))
    finding = ("Strip deformation from just before impact to the end (medians over the strips): "
               + "; ".join(parts or ["no solver has a snapshot before first contact"]) + tail
               + "".join(f" ({n_})" for n_ in notes) + _no_snap_note(analyses, solvers) + ".")
    caption = (f"Points coloured by {n_strips} equal-width x strips (normal to the chute base) of the last snapshot "
               "before first contact (grey: the 1 % mass tails and points lost or over the wall later), the same "
               "points (matched by id) at the snapshot nearest the peak force and at the end; times: "
               + "; ".join(f"{_name(s)} " + ", ".join(f"{sn.time_s:.3g}" for _, sn in rows[s]) + " s" for s in bands)
               + ". Per strip: width ratio = width along x after / before (residual spread about the strip's "
                 "least-squares line x(z)), shear = atan(Δ dx/dz) from the base-normal (> 0: top towards the wall), "
                 "bow = mid-height offset of a quadratic fit from its chord (> 0: towards the wall).")
    return PaperFigure("fig5_bands", "Paper Fig. 5 — colour bands before and after the impact", fig, caption,
                       finding, meas)


def fig6_force(analyses: dict) -> PaperFigure | None:
    """Paper Fig. 6: normal force on the retaining wall per unit width (kN/m) of each solver, raw
    (faint) and filtered (bold, :func:`compare.signals.analyse_force`), with the experiment's
    measured maximum. Measures per solver s: ``s_peak_kN_m``, ``s_t_peak_s``, ``s_static_kN_m``,
    ``s_peak_static_ratio`` and ``s_peak_over_measured``; ``measured_peak_kN_m``,
    ``measured_applies`` (1: full-size case, 0: reduced variant, orientation only). Paper checks,
    by the case's inclination: θ ≥ 35° (its 40° test) a peak above the static force in both
    (peak/static > 1 + the plateau band's relative tolerance) and MPM's peak above DEM's; θ < 35°
    (its 30° test) a rise to a constant (peak/static ≤ 1 + tolerance) in both and MPM's peak below
    DEM's; for a full-size case both peaks above the experiment's maximum."""
    solvers = _order(analyses)
    if not solvers:
        return None
    case = _case(analyses, solvers)
    if not case.geometry.retaining_wall:
        return None
    col = _colours(solvers)
    meas_ref = references.for_case(case)
    fig, ax = plt.subplots(figsize=(9, 4.8))
    meas, parts = {}, []
    tol = None
    for s in solvers:
        fa = analyses[s].force
        tol = fa.settings.get("plateau_rel_tol", 0.1) if tol is None else tol
        ax.plot(fa.t, fa.raw, color=col[s], lw=0.6, alpha=0.3)
        ax.plot(fa.t, fa.filtered, color=col[s], lw=2.0,
                label=f"{_name(s)}: peak {fa.peak:.3g} kN/m at {fa.t_peak:.3f} s, static {fa.static:.3g} kN/m")
        ax.plot([fa.t_peak], [fa.peak], "v", color=col[s], ms=8)
        p = fa.plateau
        ax.hlines(p.value, p.t_start, p.t_end, colors=col[s], linestyles=":", lw=2)
        ratio = fa.peak / p.value if p.value > 0 else math.nan
        meas.update({f"{s}_peak_kN_m": fa.peak, f"{s}_t_peak_s": fa.t_peak, f"{s}_static_kN_m": p.value,
                     f"{s}_peak_static_ratio": ratio,
                     f"{s}_peak_over_measured": fa.peak / meas_ref.peak_kN_m if meas_ref else math.nan})
        parts.append(f"{_name(s)} peak {fa.peak:.3g} kN/m at {fa.t_peak:.3f} s, {_f(ratio)} × its static "
                     f"{p.value:.3g} kN/m" + ("" if p.found else " (plateau not reached)"))
    if meas_ref is not None:
        ax.axhline(meas_ref.peak_kN_m, color="k", ls="--", lw=1.2, label=meas_ref.label())
        meas["measured_peak_kN_m"] = meas_ref.peak_kN_m
        meas["measured_applies"] = float(meas_ref.applies)
    top = max([meas[f"{s}_peak_kN_m"] for s in solvers] + ([meas_ref.peak_kN_m] if meas_ref else []))
    ax.set_ylim(min(0.0, min(float(np.nanmin(analyses[s].force.filtered)) for s in solvers)) - 0.02 * top,
                1.25 * max(top, 1e-6))
    ax.set_xlabel("time since release t (s)")
    ax.set_ylabel("normal force on the retaining wall (kN/m)")
    ax.set_title(f"{_label(analyses, solvers)}: wall normal force per unit width; "
                 f"{analyses[solvers[0]].force.settings.get('filter', '')}", fontsize=FS)
    # below the axes: inside, it covered the DEM plateau of chute_30 (issue 30 item 3)
    ax.legend(fontsize=FS, loc="upper center", bbox_to_anchor=(0.5, 0.0), borderaxespad=3.9, ncol=1)
    ax.grid(alpha=0.3)
    _style(ax)
    fig.tight_layout()
    theta = case.geometry.inclination_deg or 0.0
    if meas_ref is not None:
        exp = (f"; the experiment's maximum is {meas_ref.peak_kN_m:g} kN/m"
               + ("" if meas_ref.applies else f" (the full-size test; this reduced variant '{case.variant}' is "
                  "compared with it for orientation only)"))
    else:
        exp = "; no measured maximum for this case"
    if "dem_peak_kN_m" in meas and "mpm_peak_kN_m" in meas:
        rd, rm = meas["dem_peak_static_ratio"], meas["mpm_peak_static_ratio"]
        pd_, pm = meas["dem_peak_kN_m"], meas["mpm_peak_kN_m"]
        lim = 1.0 + tol
        if theta >= 35.0:
            checks = {"a peak above the static force in DEM": rd > lim, "in MPM": rm > lim,
                      "MPM's peak above DEM's": pm > pd_}
            what = f"the paper's 40° observation (a peak above the static force, > {lim:g} ×, in both; MPM higher)"
        else:
            checks = {"a rise to a constant in DEM": rd <= lim, "in MPM": rm <= lim,
                      "MPM's peak below DEM's": pm < pd_}
            what = (f"the paper's 30° observation (a rise to a constant, peak ≤ {lim:g} × static, in both; "
                    "MPM lower)")
        if meas_ref is not None and meas_ref.applies:
            checks["both above the experiment"] = pd_ > meas_ref.peak_kN_m and pm > meas_ref.peak_kN_m
            what = what[:-1] + "; both above the experiment)"
        verdict = _verdict(checks.values())
        failed = [k for k, v in checks.items() if not v]
        tail = f"; {what} {verdict}" + (f" (not met: {', '.join(failed)})" if failed and verdict != "does not hold"
                                        else "")
    else:
        tail = "; the paper's DEM-vs-MPM comparison cannot be checked" + _missing_note(solvers)
    finding = "Normal force on the retaining wall (filtered): " + "; ".join(parts) + exp + tail + "."
    caption = ("Normal force exerted by the grains on the retaining wall per unit channel width (kN/m; each "
               "model's force divided by its own width) against time since release: raw (faint), filtered (bold), "
               "peak (▼), static plateau (dotted, over its window), the experiment's measured maximum (dashed"
               + ("" if meas_ref is None or meas_ref.applies else "; full-size test, orientation only") + ").")
    return PaperFigure("fig6_force", "Paper Fig. 6 — normal force on the retaining wall", fig, caption, finding,
                       meas)


FIGURES = (fig2_initial, fig3_deformed, fig4_velocity, fig5_bands, fig6_force)


def paper_figures(analyses: dict) -> list[PaperFigure]:
    """analyses: solver name ("dem", "mpm", possibly others such as "external:yade") → compare.metrics.RunAnalysis (its .result is the cases.results.Result).
    Returns the figures that can be drawn from what exists (a solver missing → drawn with what is there and the sentence says so; a result without snapshots → the snapshot figures are skipped for it)."""
    analyses = {k: v for k, v in analyses.items() if v is not None}
    out = []
    for fn in FIGURES:
        pf = fn(analyses)
        if pf is not None:
            pf.measures = {k: float(v) for k, v in pf.measures.items()}
            out.append(pf)
    return out
