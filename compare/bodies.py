"""Measures of the bodies cases (rotating drum, bladed mixer, bouncing sphere pairs).

Pure functions: numpy arrays (and the contract's dataclasses) in, numbers out. SI units
throughout (s, m, kg, N, N·m, W; angles in degrees only where the name says ``_deg``).
Lab frame of a bodies case: z up, gravity g_vec = (0, 0, −g) (:attr:`cases.schema.Geometry.gravity`).

Definitions
-----------
- **drive torque** D(t) = −T(t)·â (N·m): T (rows, 3) is the time series ``body_<B>_torque_Nm``,
  the torque of the grains' forces on body B about its centre c = ``Body.centre``, â =
  unit(``Body.axis``). D is what a motor must supply to keep the prescribed rotation: positive
  when the grains resist a rotation at ω > 0 about +â. The body's power P = ω s(t) D (W)
  (what it gives the grains), so P / (ω D) = 1 in the steady window is a consistency check.
- **filter**: the project's declared zero-phase Butterworth low-pass
  (:class:`compare.signals.FilterSpec`, :func:`compare.signals.lowpass`) on the series
  resampled onto a uniform base; its description and cut-off are returned with the values.
- **steady window** [t_s, t_end]: t_s = t_full + settle with t_full = start_time_s + ramp_time_s
  (the latest among the case's rotating bodies) and settle = ``settle_fraction`` (0.25) ×
  (t_end − t_full), t_end = the last row. If the record ends before full speed, the window is the
  final 25 % of the record and is flagged (``full_speed = False``).
- **moment balance**: in the steady state the bed's angular momentum about the axis is constant
  on average, so the torques on the bed about the axis sum to zero: the body's torque on the
  grains, −T·â (action and reaction), plus the gravity torque τ_g·â with
  τ_g = Σ m_i (x_i − c) × g_vec = M (x_cm − c) × g_vec. Hence −T·â + τ_g·â = 0 and the drive
  torque D = −T·â = −τ_g·â =: D_mb (other bodies' torques on the bed neglected: none in the drum).
  For the drum (â = ŷ, g_vec = (0, 0, −g)): ((x − c) × g_vec)_y = (z−c_z)·0 − (x − c_x)(−g)
  = g (x − c_x), so τ_g·ŷ = Σ m_i g (x_i − c_x) = M g (x_cm − c_x) and D = −M g (x_cm − c_x).
  A drum turning at ω > 0 about +y lifts its wall at x < 0, the bed's mass centre moves to
  x_cm < c_x and D = M g |x_cm − c_x| > 0. This is the "M g × horizontal offset" rule.
- **dynamic angle of repose**: points projected onto the plane normal to the axis through c,
  coordinates h = (x − c)·ĥ with ĥ = unit(â × ẑ) (for â = ŷ: ĥ = x̂, h = x − c_x) and
  v = (x − c)·ẑ' (ẑ' the part of ẑ normal to â). The free surface: per column of width
  ``column_width_m`` (≈ 2 d50) along h, the point with the highest top v + r (DEM: r the grain
  radius; MPM: r = 0, the highest material point), kept with its own h. Over the central part
  (surface points with |h − h_mid| ≤ ``central_fraction``/2 × (h_max − h_min)) a least-squares
  line v = a h + b; angle = atan|a| in degrees. Mean ± std (population) over the snapshots in the
  steady window.
- **Froude number** Fr = ω² R / g (1).
- **Lacey mixing index** (P. M. C. Lacey, "Developments in the theory of particle mixing",
  J. Appl. Chem. 4 (1954) 257–268): M = (σ0² − σ²)/(σ0² − σr²). Grains with colour ≥ 0 are
  binned into cubic cells of side ``cell_m`` (default 4 d50) on a grid anchored at ``origin``
  (default: the lower corner of the points' bounding box; the report anchors it at the middle of
  the lattice box, where the initial colour boundary lies, so that the unmixed state gives M = 0);
  cells with at least ``min_count`` (10) grains count. φ_i = colour-1 fraction in cell i, n_i
  its grains, p = Σ n1_i / Σ n_i over the counted cells; σ0² = p(1−p) (fully segregated),
  n̄ = mean n_i = Σ n_i / N_cells, σr² = p(1−p)/n̄ (fully random), σ² = Σ n_i (φ_i − p)² / Σ n_i
  (each cell weighted by its grains, deviations about the overall p). With this weighting a fully
  segregated state (every cell of one colour) gives σ² = p(1−p) exactly, so M = 0 exactly, and a
  random one E[σ²] = σr² exactly whatever the spread of n_i, so M = 1 on average (an equal
  weighting of cells gives neither exactly when the cells hold different numbers of grains).
- **bounces** of a free sphere above a fixed one, and the pairs' restitution and gap:
  :mod:`compare.bounces` (its definitions there; re-exported here).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from granbench.cases.bodies import unit
from granbench.cases.derived import G
from granbench.cases.results import body_column

from . import signals
from .bounces import (Bounce, BounceAnalysis, Flight, _fit_flight, bounce_analysis,  # noqa: F401 (re-exported)
                      flights_of, pair_gap, pair_restitution)

SETTLE_FRACTION = 0.25
COLUMN_DIAMETERS = 2.0           # free-surface column width in d50
CENTRAL_FRACTION = 0.6           # central part of the surface used by the line fit
CELL_DIAMETERS = 4.0             # Lacey cell side in d50
MIN_CELL_COUNT = 10              # grains a Lacey cell must hold to count
LACEY_CITATION = ('P. M. C. Lacey, "Developments in the theory of particle mixing", '
                  "J. Appl. Chem. 4 (1954) 257–268")


# ------------------------------------------------------------------ steady window
@dataclass(frozen=True)
class SteadyWindow:
    """[t_start, t_end] (s) over which steady means are taken, and the rule that made it."""

    t_start: float
    t_end: float
    t_full_speed: float          # start_time_s + ramp_time_s of the driving body (s)
    full_speed: bool             # False: the record ends before full speed (fallback window)
    rule: str

    def contains(self, t) -> np.ndarray:
        t = np.asarray(t, float)
        return (t >= self.t_start - 1e-12) & (t <= self.t_end + 1e-12)


def steady_window(start_time_s: float, ramp_time_s: float, t_end: float, t_begin: float = 0.0,
                  settle_fraction: float = SETTLE_FRACTION) -> SteadyWindow:
    """The steady window (module docstring): from t_full + settle_fraction (t_end − t_full) to
    t_end, t_full = start + ramp; if t_end ≤ t_full, the final 25 % of [t_begin, t_end], flagged."""
    t_full = float(start_time_s) + float(ramp_time_s)
    t_end = float(t_end)
    if t_end > t_full:
        t0 = t_full + settle_fraction * (t_end - t_full)
        rule = (f"from start + ramp ({t_full:.3g} s) + settle, settle = {settle_fraction:g} × (end − "
                f"(start + ramp)), to the end: {t0:.3g}–{t_end:.3g} s")
        return SteadyWindow(t0, t_end, t_full, True, rule)
    t0 = t_end - 0.25 * (t_end - t_begin)
    return SteadyWindow(t0, t_end, t_full, False,
                        f"the record ends before full speed ({t_full:.3g} s): final 25 % of the record, "
                        f"{t0:.3g}–{t_end:.3g} s (not steady)")


def driving_bodies(case) -> list:
    """The case's bodies with motion = rotation, in file order."""
    return [b for b in case.bodies if b.motion == "rotation"]


def case_steady_window(case, t_end: float, t_begin: float = 0.0,
                       settle_fraction: float = SETTLE_FRACTION) -> SteadyWindow:
    """:func:`steady_window` for the latest start + ramp among the case's rotating bodies
    (0 when none rotates)."""
    rot = driving_bodies(case)
    if rot:
        b = max(rot, key=lambda b: b.start_time_s + b.ramp_time_s)
        return steady_window(b.start_time_s, b.ramp_time_s, t_end, t_begin, settle_fraction)
    return steady_window(0.0, 0.0, t_end, t_begin, settle_fraction)


# ------------------------------------------------------------------ drive torque
def drive_torque(torque, axis) -> np.ndarray:
    """D = −T·â (N·m), shape (rows,), from the grains' torque on the body T (rows, 3), N·m, and its
    axis (3,) (any length; normalised here)."""
    return -(np.asarray(torque, float) @ unit(axis))


def axial_torque(torque, axis) -> np.ndarray:
    """T·â (N·m), shape (rows,): the grains' torque on a body about its axis (a fixed body's
    reaction torque; for a vessel around stirring blades it is + the blades' drive torque)."""
    return np.asarray(torque, float) @ unit(axis)


def drive_torque_series(result, body) -> tuple[np.ndarray, np.ndarray]:
    """(t (rows,) s, D (rows,) N·m) of ``body`` (a :class:`cases.schema.Body` of the result's case)
    from the result's time series ``body_<name>_torque_Nm``."""
    ts = result.timeseries
    key = body_column(body.name, "torque_Nm")
    if key not in ts:
        raise KeyError(f"{result.path}: no time series {key!r}")
    return np.asarray(ts["time_s"], float), drive_torque(ts[key], body.axis)


@dataclass
class TorqueAnalysis:
    """One torque history (N·m over s) resampled, filtered and averaged over the steady window."""

    t: np.ndarray                 # uniform time base (s)
    raw: np.ndarray               # resampled torque (N·m)
    filtered: np.ndarray          # low-pass filtered (N·m)
    mean: float                   # mean of the filtered torque over the window (N·m)
    std: float                    # std of the filtered torque over the window (N·m)
    std_raw: float                # std of the raw torque over the window (N·m)
    window: SteadyWindow
    filter: str                   # FilterSpec.describe at the sample rate
    cutoff_hz: float | None       # None: no filter applied
    samples: int                  # samples in the window

    def summary(self, prefix: str = "drive_torque") -> dict:
        return {f"{prefix}_Nm": self.mean, f"{prefix}_std_Nm": self.std, f"{prefix}_std_raw_Nm": self.std_raw,
                "window_start_s": self.window.t_start, "window_end_s": self.window.t_end,
                "full_speed_reached": self.window.full_speed}


def analyse_torque(t, torque, window: SteadyWindow, spec: signals.FilterSpec = signals.FilterSpec()) -> TorqueAnalysis:
    """Resample ``torque`` (rows,) N·m onto a uniform base, filter it with ``spec`` (zero-phase) and
    take its mean and standard deviation over ``window``."""
    tu, raw = signals.resample(t, torque)
    fs = 1.0 / signals.uniform_dt(tu)
    filt = signals.lowpass(tu, raw, spec)
    sel = window.contains(tu)
    applied = spec.cutoff_hz is not None and spec.cutoff_hz < 0.5 * fs and len(raw) >= 4
    if sel.any():
        mean, std, std_raw = float(np.mean(filt[sel])), float(np.std(filt[sel])), float(np.std(raw[sel]))
    else:
        mean = std = std_raw = math.nan
    return TorqueAnalysis(tu, raw, filt, mean, std, std_raw, window, spec.describe(fs) if applied else
                          "no filter (cut-off ≥ Nyquist, none, or record too short)",
                          spec.cutoff_hz if applied else None, int(sel.sum()))


# ------------------------------------------------------------------ moment balance
def gravity_torque(pos, mass, centre, axis, gravity=(0.0, 0.0, -G)) -> float:
    """τ_g·â = â · Σ m_i (x_i − c) × g_vec (N·m): the gravity torque on the points about the axis
    through ``centre`` along ``axis``. pos (N, 3) m, mass (N,) kg, centre (3,) m, gravity (3,) m/s².
    For â = ŷ and g_vec = (0, 0, −g): Σ m_i g (x_i − c_x) (module docstring)."""
    pos, mass = np.asarray(pos, float), np.asarray(mass, float)
    first = (mass[:, None] * (pos - np.asarray(centre, float))).sum(axis=0)   # M (x_cm − c)
    return float(unit(axis) @ np.cross(first, np.asarray(gravity, float)))


def moment_balance_torque(pos, mass, centre, axis, gravity=(0.0, 0.0, -G)) -> float:
    """The drive torque that balances gravity on the bed, D_mb = −τ_g·â (N·m), to compare with
    the steady drive torque −T·â. Drum (â = ŷ): D_mb = −M g (x_cm − c_x) > 0 when the bed is
    lifted to x < c_x."""
    return -gravity_torque(pos, mass, centre, axis, gravity)


def mass_centre_offset(pos, mass, centre, axis, up=(0.0, 0.0, 1.0)) -> float:
    """Horizontal offset h_cm = (x_cm − c)·ĥ (m) of the mass centre from the axis (ĥ of
    :func:`section_axes`; for the drum h_cm = x_cm − c_x)."""
    pos, mass = np.asarray(pos, float), np.asarray(mass, float)
    hh, _ = section_axes(axis, up)
    xcm = (mass[:, None] * pos).sum(axis=0) / mass.sum()
    return float((xcm - np.asarray(centre, float)) @ hh)


# ------------------------------------------------------------------ free surface
def section_axes(axis, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(ĥ, ẑ') of the plane normal to ``axis``: ẑ' = the part of ``up`` normal to â (unit),
    ĥ = â × ẑ' (unit). For â = ŷ, up = ẑ: ĥ = x̂, ẑ' = ẑ."""
    a = unit(axis)
    u = np.asarray(up, float)
    v = u - (u @ a) * a
    if np.linalg.norm(v) < 1e-12:
        raise ValueError("the axis is vertical: no vertical plane normal to it")
    v = v / np.linalg.norm(v)
    return np.cross(a, v), v


def section_coordinates(pos, centre, axis, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(h (N,), v (N,)) in m: points projected onto the plane normal to the axis through ``centre``
    (horizontal coordinate along ĥ and height along ẑ', :func:`section_axes`)."""
    hh, vv = section_axes(axis, up)
    d = np.asarray(pos, float) - np.asarray(centre, float)
    return d @ hh, d @ vv


def free_surface(h, top, column_width_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The free surface of a section: per column of width ``column_width_m`` (m) along h, the
    point with the highest ``top`` (its h and top, m), columns in order of h. Columns are anchored
    at min(h). Shapes (n_columns,)."""
    h, top = np.asarray(h, float), np.asarray(top, float)
    if len(h) == 0:
        return np.zeros(0), np.zeros(0)
    col = np.floor((h - h.min()) / column_width_m).astype(np.int64)
    order = np.lexsort((-top, col))            # by column, highest top first
    first = np.ones(len(order), bool)
    first[1:] = col[order][1:] != col[order][:-1]
    pick = order[first]
    return h[pick], top[pick]


@dataclass(frozen=True)
class SurfaceFit:
    """Straight line v = slope·h + intercept (m) fitted to the central part of a free surface."""

    slope: float                 # dv/dh (1)
    intercept: float             # m
    angle_deg: float             # atan|slope| (deg)
    h_lo: float                  # central part used (m)
    h_hi: float
    columns: int                 # surface points in the fit
    rms_m: float                 # rms residual of the fit (m)
    surface_h: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))   # all surface points
    surface_v: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    def line(self, h) -> np.ndarray:
        return self.slope * np.asarray(h, float) + self.intercept


def fit_surface(h_s, v_s, central_fraction: float = CENTRAL_FRACTION, min_columns: int = 3) -> SurfaceFit:
    """Least-squares line through the surface points (h_s, v_s) (m) whose h lies in the central
    ``central_fraction`` of [min h_s, max h_s]; NaN angle with fewer than ``min_columns`` points."""
    h_s, v_s = np.asarray(h_s, float), np.asarray(v_s, float)
    nan = SurfaceFit(math.nan, math.nan, math.nan, math.nan, math.nan, 0, math.nan, h_s, v_s)
    if len(h_s) < min_columns:
        return nan
    mid, half = 0.5 * (h_s.min() + h_s.max()), 0.5 * central_fraction * (h_s.max() - h_s.min())
    sel = np.abs(h_s - mid) <= half + 1e-12
    if sel.sum() < min_columns:
        return nan
    A = np.column_stack([h_s[sel], np.ones(sel.sum())])
    (a, b), *_ = np.linalg.lstsq(A, v_s[sel], rcond=None)
    res = v_s[sel] - (a * h_s[sel] + b)
    return SurfaceFit(float(a), float(b), math.degrees(math.atan(abs(a))), float(mid - half), float(mid + half),
                      int(sel.sum()), float(np.sqrt(np.mean(res ** 2))), h_s, v_s)


def repose_angle(pos, centre, axis, column_width_m: float, radius=None,
                 central_fraction: float = CENTRAL_FRACTION, up=(0.0, 0.0, 1.0)) -> SurfaceFit:
    """Dynamic angle of repose of one snapshot (module docstring): pos (N, 3) m, radius (N,) m or
    None (MPM: the highest point), the axis through ``centre``. Returns the fit (angle in deg)."""
    h, v = section_coordinates(pos, centre, axis, up)
    top = v + (np.asarray(radius, float) if radius is not None else 0.0)
    hs, vs = free_surface(h, top, column_width_m)
    return fit_surface(hs, vs, central_fraction)


# ------------------------------------------------------------------ Froude
def froude(omega_rad_s: float, radius_m: float, g: float = G) -> float:
    """Fr = ω² R / g (1): centrifugal over gravitational acceleration at the wall."""
    return float(omega_rad_s) ** 2 * float(radius_m) / g


# ------------------------------------------------------------------ Lacey
@dataclass(frozen=True)
class Lacey:
    """Lacey's mixing index of one snapshot and its ingredients (module docstring)."""

    index: float                 # M (1)
    sigma2: float                # σ² (1)
    sigma0_2: float              # p(1 − p)
    sigmar_2: float              # p(1 − p)/n̄
    p: float                     # overall colour-1 fraction in the counted cells
    n_mean: float                # n̄, grains per counted cell
    cells: int                   # counted cells
    grains: int                  # grains in the counted cells


def lacey_index(pos, colour, cell_m: float, min_count: int = MIN_CELL_COUNT, origin=None) -> Lacey:
    """Lacey's M (1) of the coloured grains (colour 0/1; −1 ignored): pos (N, 3) m, colour (N,),
    cubic cells of side ``cell_m`` (m) anchored at ``origin`` (3,) m (default: the lower corner of
    the coloured grains' bounding box), cells with ≥ ``min_count`` grains."""
    pos, colour = np.asarray(pos, float), np.asarray(colour)
    sel = colour >= 0
    nan = Lacey(math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, 0, 0)
    if not sel.any():
        return nan
    p_, c_ = pos[sel], (colour[sel] == 1).astype(float)
    o = p_.min(axis=0) if origin is None else np.asarray(origin, float)
    idx = np.floor((p_ - o) / cell_m).astype(np.int64)
    _, inv = np.unique(idx, axis=0, return_inverse=True)
    inv = inv.ravel()
    n = np.bincount(inv).astype(float)
    n1 = np.bincount(inv, weights=c_)
    keep = n >= min_count
    if not keep.any():
        return nan
    n, n1 = n[keep], n1[keep]
    p = float(n1.sum() / n.sum())
    s0 = p * (1.0 - p)
    nbar = float(n.mean())
    sr = s0 / nbar
    s2 = float(np.sum(n * (n1 / n - p) ** 2) / n.sum())
    idx_m = (s0 - s2) / (s0 - sr) if s0 > sr else math.nan
    return Lacey(float(idx_m), s2, s0, sr, p, nbar, int(keep.sum()), int(n.sum()))


def as_dict(obj) -> dict:
    return asdict(obj)
