"""Measures of the bouncing sphere pairs (``preparation.dem = sphere_pairs``): the flights and
bounces of a free sphere above a fixed one, and each pair's restitution and gap. Pure functions,
SI units throughout, as the other bodies measures (:mod:`compare.bodies`, which re-exports these).

Definitions
-----------
- **bounces** of a free sphere above a fixed one: gap(t) = z(t) − z_fixed − 2r (m). Flights are
  the runs of samples with gap > 0, split further at interior local minima of the gap (a bounce
  shorter than a sample interval); each flight with ≥ 3 samples is fitted by a least-squares
  parabola gap = α τ² + β τ + γ (exact for a ballistic flight). Apex h = the vertex value; the
  contact k (between flights k−1 and k) starts at the later root of flight k−1 and ends at the
  earlier root of flight k; h_0 is the drop height (first flight, from rest). Ratios
  h_k/h_(k−1) compare with e_n²; velocity ratios v_out/v_in with e_n, the speeds at gap = 0 from
  the velocity samples nearest the contact, carried ballistically to gap 0 (|v|² + 2 g gap),
  or from the parabolas' slopes without velocities. The bouncing ends at the first flight that
  is not a valid one (fewer than 3 samples above contact, apex ≤ 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granbench.cases import derived
from granbench.cases.derived import G


# ------------------------------------------------------------------ bounces
@dataclass(frozen=True)
class Flight:
    """One ballistic flight: the parabola gap = a τ² + b τ + c, τ = t − t_ref (m, s)."""

    i0: int                      # first and last sample index used
    i1: int
    t_ref: float
    a: float
    b: float
    c: float

    @property
    def apex_t(self) -> float:
        return self.t_ref - self.b / (2.0 * self.a)

    @property
    def apex(self) -> float:
        return self.c - self.b * self.b / (4.0 * self.a)

    @property
    def gravity(self) -> float:
        """−2a: the fitted downward acceleration (m/s²), g for a true ballistic flight."""
        return -2.0 * self.a

    def roots(self) -> tuple[float, float]:
        """(earlier, later) times (s) where the parabola crosses gap = 0."""
        d = self.b * self.b - 4.0 * self.a * self.c
        if d < 0:
            return math.nan, math.nan
        r1, r2 = (-self.b + math.sqrt(d)) / (2 * self.a), (-self.b - math.sqrt(d)) / (2 * self.a)
        lo, hi = min(r1, r2), max(r1, r2)
        return self.t_ref + lo, self.t_ref + hi

    def slope(self, t: float) -> float:
        return 2.0 * self.a * (t - self.t_ref) + self.b


@dataclass(frozen=True)
class Bounce:
    """Contact k (1-based) between flights k−1 and k, and the flight after it."""

    k: int
    t_contact_start: float       # s
    t_contact_end: float         # s
    duration: float              # s
    min_gap: float               # smallest sampled gap during the contact (m; NaN if none sampled)
    apex_before: float           # h_(k−1) (m)
    apex_after: float            # h_k (m)
    ratio: float                 # h_k / h_(k−1)
    v_in: float                  # impact speed at gap 0 (m/s, > 0)
    v_out: float                 # rebound speed at gap 0 (m/s, > 0)
    velocity_ratio: float        # v_out / v_in


@dataclass
class BounceAnalysis:
    """Flights and bounces of one free sphere; h0 the first flight's apex (drop height)."""

    flights: list
    bounces: list
    gap: np.ndarray               # (rows,) m
    t: np.ndarray                 # (rows,) s

    @property
    def h0(self) -> float:
        return self.flights[0].apex if self.flights else math.nan

    @property
    def apexes(self) -> np.ndarray:
        return np.array([f.apex for f in self.flights])


def _fit_flight(t, gap, i0, i1) -> Flight | None:
    if i1 - i0 + 1 < 3:
        return None
    tt, gg = t[i0:i1 + 1], gap[i0:i1 + 1]
    tref = float(0.5 * (tt[0] + tt[-1]))
    s = max(float(tt[-1] - tt[0]), 1e-300)
    x = (tt - tref) / s
    A = np.column_stack([x * x, x, np.ones_like(x)])
    (a, b, c), *_ = np.linalg.lstsq(A, gg, rcond=None)
    f = Flight(i0, i1, tref, float(a) / (s * s), float(b) / s, float(c))
    return f if f.a < 0 and f.apex > 0 else None


def flights_of(t, gap) -> list[Flight]:
    """The valid consecutive flights of a gap history (module docstring): runs of gap > 0 split at
    interior local minima (the minimum sample dropped), fitted by parabolas; the list stops at the
    first run that is not a valid flight after the first one."""
    t, gap = np.asarray(t, float), np.asarray(gap, float)
    air = gap > 0
    runs = []
    i, n = 0, len(gap)
    while i < n:
        if not air[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and air[j + 1]:
            j += 1
        lo = i
        for m in range(i + 1, j):
            if gap[m] < gap[m - 1] and gap[m] <= gap[m + 1]:
                runs.append((lo, m - 1))
                lo = m + 1
        runs.append((lo, j))
        i = j + 1
    out = []
    for i0, i1 in runs:
        f = _fit_flight(t, gap, i0, i1)
        if f is None:
            if out:
                break
            continue
        # a flight cut by the end of the record counts only if its apex lies within its samples
        if i1 == n - 1 and not (t[i0] - 1e-12 <= f.apex_t <= t[i1] + 1e-12):
            break
        out.append(f)
    return out


def bounce_analysis(t, gap, vz=None, g: float = G) -> BounceAnalysis:
    """Flights and bounces (module docstring) of a gap history: t (rows,) s, gap (rows,) m, vz
    (rows,) m/s the vertical velocity or None (then speeds from the parabolas' slopes)."""
    t, gap = np.asarray(t, float), np.asarray(gap, float)
    fl = flights_of(t, gap)
    out = []
    for k in range(1, len(fl)):
        f0, f1 = fl[k - 1], fl[k]
        ts, te = f0.roots()[1], f1.roots()[0]
        between = gap[f0.i1 + 1:f1.i0]
        between = between[between <= 0]
        if vz is not None:
            vz = np.asarray(vz, float)
            vin = math.sqrt(max(vz[f0.i1] ** 2 + 2.0 * g * gap[f0.i1], 0.0))
            vout = math.sqrt(max(vz[f1.i0] ** 2 + 2.0 * g * gap[f1.i0], 0.0))
        else:
            vin, vout = abs(f0.slope(ts)), abs(f1.slope(te))
        out.append(Bounce(k, ts, te, te - ts, float(between.min()) if len(between) else math.nan, f0.apex, f1.apex,
                          f1.apex / f0.apex, vin, vout, vout / vin if vin > 0 else math.nan))
    return BounceAnalysis(fl, out, gap, t)


def pair_restitution(case, j: int) -> float:
    """e_n of the contact of pair j (both spheres of grain material j, cases.schema.Preparation):
    j = 0 the contact block's ``restitution_normal`` (visco-elastic form); otherwise the
    restitution of the contact law's (j, j) dashpot from :func:`cases.derived.contact_parameters`
    (the mean-restitution rule), e = restitution_clamped(g_n / 2) (the DEM clamps the normal force
    at zero; also the stiffness form's e_n)."""
    c = case.contact
    if j == 0 and c.form == "visco-elastic":
        return float(c.restitution_normal)
    p = derived.contact_parameters(c, case.grain_materials)
    return float(derived.restitution_clamped(0.5 * float(p["gn"][j, j])))


def pair_gap(case, tracked_position, j: int) -> np.ndarray:
    """gap (rows,) m of pair j's free sphere above its fixed one: z − z_fixed − 2r, the fixed
    sphere at (j·pair_spacing, 0, 0), r = d50/2; tracked_position (rows, k, 3) m."""
    r = 0.5 * case.material.d50_m
    z_fixed = 0.0
    return np.asarray(tracked_position, float)[:, j, 2] - z_fixed - 2.0 * r
