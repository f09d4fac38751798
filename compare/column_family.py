"""The column-collapse family (issue 15, item 3): deposit measures of each run, power-law fits
against the aspect ratio a = H0/L0, and the family report (HTML + Markdown, PNG + SVG figures).

A *column-collapse* run is a chute case with θ = 0, no retaining wall and a gate release
(:func:`column_case_error` says why a case is not one). Every measure is taken from the result
files (DESIGN.md §5: compare never imports a solver):

- **Deposit thickness profile** h(x) (m): the points' mass binned along x (DEM grains and MPM
  material points alike, as :mod:`compare.kinematics`), each point's mass spread over its own
  extent (a DEM grain as a sphere of its radius projects onto x, an MPM point uniformly over its
  length (V/W)^(1/2)), so that bins narrower than a few point spacings do not alias; turned into
  the mass-equivalent thickness h = m_bin / (ρs (1 − n) · W · Δx), ρs(1 − n) the case's bulk density
  and W the model's own channel width (the DEM slot width, the MPM plane-strain thickness). Bins
  of width Δx = L0 / round(L0 / 2 d50) (≈ 2 d50, with the gate x = L0 on a bin edge), over
  [0, chute length]. For a layer of the case's bulk density h is its height; it does not depend
  on where the grains' tops are, so a single grain counts as a thin layer, not as a surface.
- **Runout** L∞(τ) (m): the largest x where h(x) exceeds the threshold τ·L0: the last bin whose h
  is ≥ τ L0, then linear interpolation between its centre and the next bin's centre (the profile
  read as piecewise linear through the bin centres). Default τ = 5 % of L0
  (:data:`DEFAULT_THRESHOLD`); the same at 1 %, 2 % and 10 % is the threshold sensitivity
  (:data:`THRESHOLDS`). A deposit whose last bin above the threshold is the chute's last bin
  "reaches the chute end" and is flagged (its L∞ is a lower bound).
- **Normalised runout** (L∞ − L0)/L0 and **final height** H∞/L0 with H∞ = the top of the deposit:
  the largest z + r over the points of the last snapshot (r: a grain's radius, half an MPM point's
  length), i.e. the maximum of the per-bin top profile t(x) = max_bin (z + r) — for a deposit with a
  flat undisturbed top (a < ~1) that top, otherwise the peak at or near the back wall x = 0. It is
  geometric, not mass-equivalent, because the MPM deposits' points end up crowded (the a = 8
  column: 1.5× more points per area than their own volumes V = V0 det F allow), which inflates the
  mass-equivalent thickness there; the maximum of h(x) is reported beside it. The initial height
  is measured the same way at t = 0 (mean of t(x) over the bins inside [0, L0]) and reported beside
  the nominal H0.
- **Rest criterion**: the translational kinetic energy per mass e = E_k / M (J/kg, M the mass in
  the last snapshot; the same quantity in both solvers — MPM points carry no spin — and the one
  that moves the deposit) stays below :data:`REST_KE_J_KG` = 1e-5 J/kg (an rms speed √(2e) ≈ 4.5 mm/s)
  for all of the last :data:`REST_N_OUTPUTS` = 20 time-series outputs (0.1 s at the library
  case's 5 ms). A deposit that is not at rest is reported as such and its numbers are flagged
  (open markers in the figures, "NOT AT REST" in the table) and left out of the fits. The DEM's
  rotational kinetic energy per mass over the same outputs is reported beside it (grains can keep
  spinning in place: the rolling model leaves the twist about a contact normal free).

**Fits** (:func:`fit_power_law`): y = c a^n by ordinary least squares on (ln a, ln y); the
uncertainties are the standard errors of ln c and n from the covariance s² (XᵀX)⁻¹ with
s² = RSS / (N − 2) (N ≥ 3 points), se(c) = c · se(ln c) (delta method); the band drawn is ± 1
standard error of the fitted line, exp(ln c + n ln a ± √(x₀ᵀ C x₀)), x₀ = (1, ln a). Fitted per
solver over the a range of its runs at rest; split at :data:`A_SPLIT` = 2.3 (the regime change of
the published laws) only where each side has ≥ 3 points.

**Published laws** drawn or tabulated (:data:`PUBLISHED`), with what could be checked:
Balmforth & Kerswell 2005 (J. Fluid Mech. 538, 399–428, "Granular collapse in two dimensions",
rectangular channels): narrow slots (l∞ − L)/L ∼ a^(0.65 ± 0.05), H/h∞ ∼ a^0.5 (so h∞/L ∼ a^0.5);
wide channels a^(0.9 ± 0.1) and H/h∞ ∼ a^0.6; prefactors material-dependent — checked against the
abstract (exponents only: no prefactor there, so these are compared as exponents, not drawn).
Lube, Huppert, Sparks & Freundt 2005 (Phys. Rev. E 72, 041301, "Collapses of two-dimensional
granular columns"): ΔL/L0 ≈ 1.2 a (a < 2.3), ≈ 1.9 a^(2/3) (a > 2.3); H∞/L0 ≈ a (a < 1.15),
≈ a^0.4 (a > 1.15) — numbers the project's developers recalled from that paper, NOT checked
against it (its text is not held by the project); drawn dashed. Lajeunesse, Monnier & Homsy 2005
(Phys. Fluids 17, 103302; "1.2 a below a ≈ 3, a^(2/3) beyond", likewise recalled) could not be
checked either and is not drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from granbench.cases.results import read_result
from granbench.cases.schema import Case
from granbench.cases.solvers import find, order_key

THRESHOLDS = (0.01, 0.02, 0.05, 0.10)     # runout thresholds, fractions of L0 (sensitivity)
DEFAULT_THRESHOLD = 0.05                  # the runout's threshold: h > 5 % of L0
REST_KE_J_KG = 1.0e-5                     # at rest: kinetic energy per mass below this (J/kg) …
REST_N_OUTPUTS = 20                       # … for each of the last N time-series outputs
A_SPLIT = 2.3                             # regime change of the published laws (split fits)
MIN_FIT_POINTS = 3                        # a fit with uncertainties needs N − 2 ≥ 1

QUANTITIES = {"runout": ("(L∞ − L0)/L0", "normalised runout (L∞ − L0)/L0"),
              "height": ("H∞/L0", "normalised final height H∞/L0")}


class NotAColumnCollapse(ValueError):
    """A result or case that the column family cannot measure (the message says why)."""


# ------------------------------------------------------------------ published laws
def _lube_runout(a):
    a = np.asarray(a, float)
    return np.where(a < 2.3, 1.2 * a, 1.9 * a ** (2.0 / 3.0))


def _lube_height(a):
    a = np.asarray(a, float)
    return np.where(a < 1.15, a, a ** 0.4)


PUBLISHED = {
    "runout": [{"label": "Lube et al. 2005 (PRE 72, 041301): 1.2a below a = 2.3, 1.9a^(2/3) above\n"
                         "(recalled, not checked against the paper)", "fn": _lube_runout,
                "checked": False}],
    "height": [{"label": "Lube et al. 2005 (PRE 72, 041301): a below a = 1.15, a^0.4 above\n"
                         "(recalled, not checked against the paper)", "fn": _lube_height,
                "checked": False}],
}
# exponents only (prefactor material-dependent, not in the abstract): checked against the abstract
PUBLISHED_EXPONENTS = {
    "runout": "narrow slot 0.65 ± 0.05, wide channel 0.9 ± 0.1 (Balmforth & Kerswell 2005, JFM 538; abstract)",
    "height": "narrow slot 0.5, wide channel 0.4 (Balmforth & Kerswell 2005, JFM 538: H/h∞ ∼ a^0.5, a^0.6; abstract)",
}


# ------------------------------------------------------------------ the case
def column_case_error(case: Case) -> str | None:
    """Why ``case`` is not a column collapse the family can measure (None: it is one): a chute case
    with θ = 0, no retaining wall and a gate release."""
    g, p = case.geometry, case.preparation
    why = []
    if getattr(g, "kind", "chute") != "chute":
        why.append(f"geometry.kind = {g.kind!r} (needs 'chute')")
    else:
        if g.inclination_deg != 0:
            why.append(f"geometry.inclination_deg = {g.inclination_deg:g} (needs 0: a horizontal base)")
        if g.retaining_wall:
            why.append("geometry.retaining_wall = true (needs false: nothing in the way of the runout)")
    if p.release != "gate":
        why.append(f"preparation.release = {p.release!r} (needs 'gate')")
    if why:
        return (f"{case.label} ({case.source}) is not a column collapse: " + "; ".join(why))
    return None


def bin_width(case: Case) -> float:
    """Δx = L0 / round(L0 / (2 d50)), m (≈ 2 d50, with the gate on a bin edge)."""
    L0 = case.geometry.gate_x_m
    return L0 / max(1, round(L0 / (2.0 * case.material.d50_m)))


def profile_edges(case: Case, dx: float | None = None) -> np.ndarray:
    """Bin edges over [0, chute length] (the last bin may be shorter), m."""
    dx = dx or bin_width(case)
    L = case.geometry.chute_length_m
    n = int(math.floor(L / dx + 1e-9))
    e = dx * np.arange(n + 1)
    return e if e[-1] >= L - 1e-12 else np.append(e, L)


# ------------------------------------------------------------------ measures (pure)
def _cdf(u, kind):
    """Fraction of a point's mass left of u (in half-widths from its centre, u ∈ [−1, 1]):
    "uniform" u ↦ (1 + u)/2; "sphere" the volume of a sphere left of a plane, (2 + 3u − u³)/4."""
    u = np.clip(u, -1.0, 1.0)
    return (2.0 + 3.0 * u - u ** 3) / 4.0 if kind == "sphere" else 0.5 * (1.0 + u)


def thickness_profile(x, mass, edges, rho_bulk: float, width_m: float, half=None, kind: str = "uniform"):
    """Mass-equivalent thickness per bin: (centres m, h m) with h = m_bin / (ρ_bulk W Δx).

    ``half`` (m, per point or one value; None or 0: each point's mass sits at its centre) spreads a
    point's mass over [x − half, x + half]: uniformly (``kind = "uniform"``, an MPM point of length
    2·half) or as a sphere of radius half projects onto x (``kind = "sphere"``, a DEM grain). Mass
    outside the edges is not counted."""
    x = np.asarray(x, float)
    mass = np.asarray(mass, float)
    edges = np.asarray(edges, float)
    dx = np.diff(edges)
    centres = 0.5 * (edges[1:] + edges[:-1])
    hw = np.zeros_like(x) if half is None else np.broadcast_to(np.asarray(half, float), x.shape)
    if not np.any(hw > 0):
        idx = np.searchsorted(edges, x, side="right") - 1
        nb = len(edges) - 1
        ok = (idx >= 0) & (idx < nb)
        m = np.bincount(idx[ok], weights=mass[ok], minlength=nb)
        return centres, m / (rho_bulk * width_m * dx)
    m = np.zeros(len(edges) - 1)
    for s in range(0, len(x), 4096):          # in chunks: a (points × edges) matrix of the CDF
        xs, ws, ms = x[s:s + 4096], np.maximum(hw[s:s + 4096], 1e-300), mass[s:s + 4096]
        F = _cdf((edges[None, :] - xs[:, None]) / ws[:, None], kind)
        m += ms @ np.diff(F, axis=1)
    return centres, m / (rho_bulk * width_m * dx)


def point_half_lengths(snap, solver: str, width_m: float, dim: int | None):
    """(half, kind) of the points of a snapshot: a DEM grain is a sphere of its radius; an MPM (or
    other) point a uniform segment of length ℓ = (V/W)^(1/2) in 2-D, V^(1/3) in 3-D (its volume V);
    (None, "uniform") when neither radius nor volume is stored."""
    f = snap.fields
    if "radius_m" in f:
        return np.asarray(f["radius_m"], float), "sphere"
    if "volume_m3" in f:
        V = np.asarray(f["volume_m3"], float)
        ell = np.sqrt(V / width_m) if dim == 2 else np.cbrt(V)
        return 0.5 * ell, "uniform"
    return None, "uniform"


def top_profile(x, z, edges, half=None):
    """Per bin the top of the points whose centre lies in it, max (z + half) (m; 0 for an empty bin)."""
    x = np.asarray(x, float)
    z = np.asarray(z, float)
    top = z + (0.0 if half is None else np.broadcast_to(np.asarray(half, float), z.shape))
    idx = np.searchsorted(np.asarray(edges, float), x, side="right") - 1
    nb = len(edges) - 1
    ok = (idx >= 0) & (idx < nb)
    out = np.zeros(nb)
    np.maximum.at(out, idx[ok], top[ok])
    return out


def runout_from_profile(centres, h, threshold_m: float) -> tuple[float, bool]:
    """(L∞, reaches_end): the largest x where h exceeds ``threshold_m`` (module doc: last bin with
    h ≥ threshold, linear interpolation towards the next bin centre); NaN if no bin does.
    ``reaches_end``: that bin is the last one (L∞ is then its centre, a lower bound)."""
    c = np.asarray(centres, float)
    h = np.asarray(h, float)
    above = np.nonzero(h >= threshold_m)[0]
    if len(above) == 0:
        return math.nan, False
    k = int(above[-1])
    if k == len(h) - 1:
        return float(c[k]), True
    frac = (h[k] - threshold_m) / (h[k] - h[k + 1])   # h[k+1] < threshold ≤ h[k]: 0 ≤ frac < 1
    return float(c[k] + frac * (c[k + 1] - c[k])), False


def threshold_sensitivity(centres, h, L0: float, thresholds=THRESHOLDS) -> dict:
    """{τ: (L∞(τ L0) − L0)/L0} for each threshold fraction τ of L0."""
    out = {}
    for tau in thresholds:
        L, _ = runout_from_profile(centres, h, tau * L0)
        out[tau] = (L - L0) / L0
    return out


def rest_state(t, ke_J, mass_kg: float, threshold: float = REST_KE_J_KG, n: int = REST_N_OUTPUTS) -> dict:
    """The rest criterion on a time series (module doc): ``at_rest`` when the kinetic energy per
    mass stays below ``threshold`` J/kg for each of the last ``n`` outputs; also the largest value
    over them (``ke_last_max_J_kg``), the window they span (s) and ``rest_since_s``, the time from
    which it stays below (NaN if it never does)."""
    t = np.asarray(t, float)
    e = np.asarray(ke_J, float) / mass_kg if mass_kg > 0 else np.full(len(t), math.nan)
    if len(e) < n:
        return {"at_rest": False, "ke_last_max_J_kg": float(np.nanmax(e)) if len(e) else math.nan,
                "rest_window_s": float(t[-1] - t[0]) if len(t) else 0.0, "rest_since_s": math.nan,
                "rest_note": f"only {len(e)} outputs (< {n})"}
    last = e[-n:]
    above = np.nonzero(~(e < threshold))[0]
    since = math.nan if len(above) and above[-1] == len(e) - 1 else \
        (float(t[above[-1] + 1]) if len(above) else float(t[0]))
    return {"at_rest": bool(np.all(last < threshold)), "ke_last_max_J_kg": float(np.max(last)),
            "rest_window_s": float(t[-1] - t[-n]), "rest_since_s": since, "rest_note": ""}


# ------------------------------------------------------------------ fits
@dataclass(frozen=True)
class PowerLaw:
    """y = c a^n fitted in log–log least squares (module doc); se_* are standard errors."""

    c: float
    n: float
    se_c: float
    se_n: float
    cov: np.ndarray            # covariance of (ln c, n)
    npts: int
    a_min: float
    a_max: float
    rms_log: float             # rms residual of ln y

    def predict(self, a):
        return self.c * np.asarray(a, float) ** self.n

    def band(self, a, k: float = 1.0):
        """(lo, hi): the fitted line ± k standard errors (of the line, in ln y)."""
        la = np.log(np.asarray(a, float))
        var = self.cov[0, 0] + 2 * la * self.cov[0, 1] + la ** 2 * self.cov[1, 1]
        mid = math.log(self.c) + self.n * la
        s = k * np.sqrt(np.maximum(var, 0.0))
        return np.exp(mid - s), np.exp(mid + s)

    def text(self) -> str:
        return f"{self.c:.3g} ± {self.se_c:.2g} · a^({self.n:.3f} ± {self.se_n:.3f})"


def fit_power_law(a, y) -> PowerLaw:
    """OLS fit of ln y = ln c + n ln a; ValueError with fewer than 3 finite positive points."""
    a = np.asarray(a, float)
    y = np.asarray(y, float)
    ok = np.isfinite(a) & np.isfinite(y) & (a > 0) & (y > 0)
    a, y = a[ok], y[ok]
    if len(a) < MIN_FIT_POINTS:
        raise ValueError(f"a power-law fit with uncertainties needs ≥ {MIN_FIT_POINTS} points with a, y > 0 "
                         f"(got {len(a)})")
    X = np.column_stack([np.ones(len(a)), np.log(a)])
    ly = np.log(y)
    beta, *_ = np.linalg.lstsq(X, ly, rcond=None)
    res = ly - X @ beta
    dof = len(a) - 2
    s2 = float(res @ res) / dof
    cov = s2 * np.linalg.inv(X.T @ X)
    c = math.exp(beta[0])
    return PowerLaw(c=c, n=float(beta[1]), se_c=c * math.sqrt(cov[0, 0]), se_n=math.sqrt(cov[1, 1]), cov=cov,
                    npts=len(a), a_min=float(a.min()), a_max=float(a.max()),
                    rms_log=float(np.sqrt(np.mean(res ** 2))))


# ------------------------------------------------------------------ one run
@dataclass
class ColumnRun:
    """The family measures of one result file (module doc); lengths in m."""

    solver: str
    path: str
    case_label: str
    solver_version: str
    completed: bool
    L0_m: float
    H0_m: float                    # nominal (the case)
    H0_measured_m: float           # mean top t(x) over [0, L0] at t = 0
    width_m: float
    dx_m: float
    end_time_s: float
    centres_m: np.ndarray
    h_m: np.ndarray                # final thickness profile
    h0_m: np.ndarray               # initial thickness profile
    runout_m: float                # at DEFAULT_THRESHOLD
    reaches_end: bool
    sensitivity: dict              # τ → (L∞ − L0)/L0
    height_m: float                # H∞: top of the deposit
    height_mass_m: float           # the maximum of the mass-equivalent profile h(x)
    top_m: np.ndarray              # final top profile t(x)
    rest: dict
    mass_lost_kg: float
    flags: list = field(default_factory=list)

    @property
    def a(self) -> float:
        return self.H0_m / self.L0_m

    @property
    def runout_norm(self) -> float:
        return (self.runout_m - self.L0_m) / self.L0_m

    @property
    def height_norm(self) -> float:
        return self.height_m / self.L0_m

    @property
    def at_rest(self) -> bool:
        return bool(self.rest.get("at_rest"))

    @property
    def usable(self) -> bool:
        """At rest and not past the chute end: its numbers enter the fits."""
        return self.at_rest and not self.reaches_end


def measure_run(result, dx: float | None = None, threshold: float = DEFAULT_THRESHOLD,
                thresholds=THRESHOLDS) -> ColumnRun:
    """The family measures of one Result (or result-file path); NotAColumnCollapse if its case is not
    one, ValueError if it has no snapshots."""
    r = read_result(result) if isinstance(result, (str, Path)) else result
    case = r.case
    why = column_case_error(case)
    if why:
        raise NotAColumnCollapse(f"{Path(str(r.path)).name}: {why}")
    if len(r.snapshots) < 2:
        raise ValueError(f"{Path(str(r.path)).name}: needs the t = 0 and a final snapshot (has {len(r.snapshots)})")
    g = case.geometry
    L0 = g.gate_x_m
    dxv = dx or bin_width(case)
    edges = profile_edges(case, dxv)
    rho = case.material.bulk_density_kg_m3
    W = r.channel_width_m
    s0, s1 = r.snapshots[0], r.snapshots[-1]
    dim = (r.numerics or {}).get("dim")
    hw0, kind = point_half_lengths(s0, r.solver, W, dim)
    hw1, _ = point_half_lengths(s1, r.solver, W, dim)
    c, h0 = thickness_profile(s0["position_m"][:, 0], s0["mass_kg"], edges, rho, W, hw0, kind)
    _, h1 = thickness_profile(s1["position_m"][:, 0], s1["mass_kg"], edges, rho, W, hw1, kind)
    top0 = top_profile(s0["position_m"][:, 0], s0["position_m"][:, 2], edges, hw0)
    top1 = top_profile(s1["position_m"][:, 0], s1["position_m"][:, 2], edges, hw1)
    inside = edges[1:] <= L0 + 1e-9
    H0m = float(np.mean(top0[inside])) if inside.any() else math.nan
    L, end = runout_from_profile(c, h1, threshold * L0)
    ts = r.timeseries
    ke = np.asarray(ts["kinetic_energy_J"], float)
    M = float(np.sum(s1["mass_kg"]))
    rest = rest_state(ts["time_s"], ke, M)
    rot = np.asarray(ts["kinetic_energy_rot_J"], float) if "kinetic_energy_rot_J" in ts else None
    rest["ke_rot_last_max_J_kg"] = float(np.max(rot[-REST_N_OUTPUTS:]) / M) if rot is not None and len(rot) \
        and M > 0 else math.nan
    lost = float(ts["mass_lost_kg"][-1]) if "mass_lost_kg" in ts and len(ts["mass_lost_kg"]) else 0.0
    flags = []
    if not rest["at_rest"]:
        flags.append(f"NOT AT REST (KE/M up to {rest['ke_last_max_J_kg']:.2g} J/kg over the last "
                     f"{REST_N_OUTPUTS} outputs; threshold {REST_KE_J_KG:g})")
    if end:
        flags.append("deposit reaches the chute end (L∞ a lower bound)")
    if lost > 0:
        flags.append(f"{lost:.3g} kg left the domain")
    if not r.completed:
        flags.append("run did not complete")
    return ColumnRun(solver=r.solver, path=str(r.path), case_label=str(r.attrs.get("case_label", case.label)),
                     solver_version=str(r.attrs.get("solver_version", "")), completed=bool(r.completed),
                     L0_m=L0, H0_m=g.sample_height_m, H0_measured_m=H0m, width_m=W, dx_m=dxv,
                     end_time_s=float(s1.time_s), centres_m=c, h_m=h1, h0_m=h0, runout_m=L, reaches_end=end,
                     sensitivity=threshold_sensitivity(c, h1, L0, thresholds), height_m=float(np.max(top1)),
                     height_mass_m=float(np.max(h1)), top_m=top1,
                     rest=rest, mass_lost_kg=lost, flags=flags)


# ------------------------------------------------------------------ the family
def family_fits(runs, quantity: str, split: float = A_SPLIT) -> list[dict]:
    """Per solver the fits of ``quantity`` ("runout" or "height") against a over its usable runs:
    rows {solver, range, law (PowerLaw or None), why (when None), points}."""
    out = []
    for solver in sorted({r.solver for r in runs}, key=lambda s: (order_key(s), s)):
        rs = [r for r in runs if r.solver == solver and r.usable]
        ranges = [("all a", rs)]
        lo, hi = [r for r in rs if r.a < split], [r for r in rs if r.a >= split]
        if len(lo) >= MIN_FIT_POINTS and len(hi) >= MIN_FIT_POINTS:
            ranges += [(f"a < {split:g}", lo), (f"a ≥ {split:g}", hi)]
        for name, sel in ranges:
            a = [r.a for r in sel]
            y = [r.runout_norm if quantity == "runout" else r.height_norm for r in sel]
            try:
                law, why = fit_power_law(a, y), ""
            except ValueError as e:
                law, why = None, str(e)
            out.append({"solver": solver, "range": name, "law": law, "why": why, "points": len(sel)})
    return out


def runs_frame(runs) -> pd.DataFrame:
    """The table of every run (units in the headers)."""
    rows = []
    for r in sorted(runs, key=lambda r: (r.solver, r.a)):
        row = {"solver": r.solver.upper(), "a = H0/L0": f"{r.a:.3g}", "H0 (m)": f"{r.H0_m:.4g}",
               "H0 measured (m)": f"{r.H0_measured_m:.4g}", "L∞ (m)": f"{r.runout_m:.4g}",
               "(L∞−L0)/L0": f"{r.runout_norm:.3g}", "H∞/L0 (top)": f"{r.height_norm:.3g}",
               "max h/L0 (mass-equiv.)": f"{r.height_mass_m / r.L0_m:.3g}",
               "at rest? (max KE/M, J/kg)": ("yes" if r.at_rest else "NO") + f" ({r.rest['ke_last_max_J_kg']:.2g})",
               "rotational KE/M (J/kg)": "—" if not math.isfinite(r.rest.get("ke_rot_last_max_J_kg", math.nan))
               else f"{r.rest['ke_rot_last_max_J_kg']:.2g}"}
        for tau in sorted(r.sensitivity):
            row[f"(L−L0)/L0 at {tau * 100:g} %"] = f"{r.sensitivity[tau]:.3g}"
        row["flags"] = "; ".join(r.flags) or "—"
        row["result file"] = Path(r.path).name
        rows.append(row)
    return pd.DataFrame(rows)


def runs_csv_frame(runs) -> pd.DataFrame:
    """Numeric per-run table (runs.csv)."""
    rows = []
    for r in sorted(runs, key=lambda r: (r.solver, r.a)):
        row = {"solver": r.solver, "a": r.a, "H0_m": r.H0_m, "H0_measured_m": r.H0_measured_m, "L0_m": r.L0_m,
               "runout_m": r.runout_m, "runout_norm": r.runout_norm, "height_m": r.height_m,
               "height_mass_equivalent_m": r.height_mass_m,
               "height_norm": r.height_norm, "at_rest": r.at_rest, "ke_last_max_J_kg": r.rest["ke_last_max_J_kg"],
               "ke_rot_last_max_J_kg": r.rest.get("ke_rot_last_max_J_kg", math.nan),
               "rest_since_s": r.rest["rest_since_s"], "reaches_end": r.reaches_end, "mass_lost_kg": r.mass_lost_kg,
               "end_time_s": r.end_time_s, "bin_width_m": r.dx_m, "channel_width_m": r.width_m,
               "solver_version": r.solver_version, "result_file": Path(r.path).name}
        for tau, v in r.sensitivity.items():
            row[f"runout_norm_at_{tau * 100:g}pct"] = v
        rows.append(row)
    return pd.DataFrame(rows)


def fits_frame(runs) -> pd.DataFrame:
    rows = []
    for q, (sym, _) in QUANTITIES.items():
        for f in family_fits(runs, q):
            law = f["law"]
            rows.append({"quantity": sym, "solver": f["solver"].upper(), "a range": f["range"],
                         "points": f["points"],
                         "c ± se": f"{law.c:.3g} ± {law.se_c:.2g}" if law else "—",
                         "n ± se": f"{law.n:.3f} ± {law.se_n:.3f}" if law else "—",
                         "rms of ln y": f"{law.rms_log:.3f}" if law else "—",
                         "a fitted": f"{law.a_min:.3g}–{law.a_max:.3g}" if law else "—",
                         "published exponent": PUBLISHED_EXPONENTS[q],
                         "note": f["why"] or "—"})
    return pd.DataFrame(rows)


# ------------------------------------------------------------------ figures
def _style():
    from . import report as R     # DPI, FONTS, colours and the PNG + SVG writer of every report figure
    return R


def fig_laws(runs):
    """PNG (+ SVG) of :func:`laws_figure`; None without runs."""
    fig = laws_figure(runs)
    return None if fig is None else _style()._png(fig)


def laws_figure(runs):
    """Runout and final height against a (log–log): points, fits ± 1 se, published laws."""
    R = _style()
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 7.2))
    a_all = [r.a for r in runs if r.a > 0]
    if not a_all:
        plt.close(fig)
        return None
    agrid = np.geomspace(min(a_all) / 1.3, max(a_all) * 1.3, 100)
    for ax, q in zip(axes, QUANTITIES):
        sym, longname = QUANTITIES[q]
        for solver in sorted({r.solver for r in runs}):
            rs = sorted([r for r in runs if r.solver == solver], key=lambda r: r.a)
            d = find(solver)
            col, mk = R.COLORS[solver], (d.marker if d is not None else "^")
            y = np.array([r.runout_norm if q == "runout" else r.height_norm for r in rs])
            a = np.array([r.a for r in rs])
            ok = np.array([r.usable for r in rs], bool)
            if q == "runout":      # threshold sensitivity: 10 % … 1 % of L0 as a bar
                lo = np.array([np.nanmin(list(r.sensitivity.values())) for r in rs])
                hi = np.array([np.nanmax(list(r.sensitivity.values())) for r in rs])
                ax.vlines(a, lo, hi, color=col, lw=1.2, alpha=0.6)
            ax.plot(a[ok], y[ok], mk, color=col, ms=7, label=f"{R.NAMES[solver]} runs at rest")
            if (~ok).any():
                ax.plot(a[~ok], y[~ok], mk, mfc="none", color=col, ms=8,
                        label=f"{R.NAMES[solver]}: not at rest / past the end (not fitted)")
            for f in family_fits(runs, q):
                if f["solver"] != solver or f["law"] is None or f["range"] != "all a":
                    continue
                law = f["law"]
                ag = agrid[(agrid >= law.a_min / 1.15) & (agrid <= law.a_max * 1.15)]
                lo_b, hi_b = law.band(ag)
                ax.fill_between(ag, lo_b, hi_b, color=col, alpha=0.15, lw=0)
                ax.plot(ag, law.predict(ag), "-", color=col, lw=1.8,
                        label=f"{R.NAMES[solver]} fit {law.text()} (band ± 1 se)")
        for pub in PUBLISHED[q]:
            ax.plot(agrid, pub["fn"](agrid), "--", color="k", lw=1.2, label=pub["label"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        from matplotlib.ticker import FuncFormatter, NullFormatter
        for axis in (ax.xaxis, ax.yaxis):       # plain numbers (0.5, 1, 2, …), not 2×10⁰
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("aspect ratio a = H0/L0 (1)")
        ax.set_ylabel(f"{longname} (1)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize=9, ncol=1)
        ttl = (f"runout at h > {DEFAULT_THRESHOLD * 100:g} % L0; bars: thresholds "
               f"{min(THRESHOLDS) * 100:g}–{max(THRESHOLDS) * 100:g} % L0") if q == "runout" else \
            "final height: the top of the deposit (largest z + r)"
        ax.set_title(ttl)
    fig.tight_layout()
    return fig


def fig_profiles(runs):
    """PNG (+ SVG) of :func:`profiles_figure`; None without runs."""
    fig = profiles_figure(runs)
    return None if fig is None else _style()._png(fig)


def profiles_figure(runs):
    """Final deposit thickness profiles h(x)/L0 of every run, one column per solver; linear (top)
    and logarithmic (bottom, with the thresholds) thickness axes."""
    R = _style()
    import matplotlib.pyplot as plt
    solvers = sorted({r.solver for r in runs}, key=lambda s: (order_key(s), s))
    if not solvers:
        return None
    fig, axes = plt.subplots(2, len(solvers), figsize=(6.4 * len(solvers), 8.2), squeeze=False)
    cmap = plt.get_cmap("viridis")
    amax = max(r.a for r in runs)
    amin = min(r.a for r in runs)
    for k, solver in enumerate(solvers):
        rs = sorted([r for r in runs if r.solver == solver], key=lambda r: r.a)
        top, bot = axes[0, k], axes[1, k]
        xmax = 1.0
        for r in rs:
            t = 0.0 if amax == amin else math.log(r.a / amin) / math.log(amax / amin)
            col = cmap(0.9 * t)
            xs = r.centres_m / r.L0_m
            hs = r.h_m / r.L0_m
            lab = f"a = {r.a:.3g}: L∞ = {r.runout_m:.3g} m" + ("" if r.usable else " (flagged)")
            for ax in (top, bot):
                ax.plot(xs, hs, "-", color=col, lw=1.5, label=lab if ax is top else None)
                if math.isfinite(r.runout_m):
                    ax.plot([r.runout_m / r.L0_m], [DEFAULT_THRESHOLD], "v", color=col, ms=7)
            far = [v + 1.0 for v in r.sensitivity.values() if math.isfinite(v)]   # (L − L0)/L0 → L/L0
            xmax = max([xmax, *far])          # out to the lowest threshold's runout
        for tau in THRESHOLDS:
            main = tau == DEFAULT_THRESHOLD
            bot.axhline(tau, color="k", lw=1.2 if main else 0.7, ls="-" if main else ":")
            bot.text(0.01, tau, f" {tau * 100:g} % L0", transform=bot.get_yaxis_transform(), va="bottom",
                     fontsize=9)
        top.axhline(DEFAULT_THRESHOLD, color="k", lw=1.0, label=f"runout threshold {DEFAULT_THRESHOLD * 100:g} % L0")
        top.axvline(1.0, color="0.5", lw=0.8, ls="--", label="gate x = L0")
        hmax = max([float(np.max(r.h_m)) / r.L0_m for r in rs] + [0.1])
        top.set_ylim(0, 1.1 * hmax)
        bot.set_yscale("log")
        bot.set_ylim(0.3 * min(THRESHOLDS), 1.5 * hmax)
        for ax in (top, bot):
            ax.set_xlim(0, 1.08 * xmax + 0.3)
            ax.set_xlabel("x / L0 (1)")
            ax.set_ylabel("deposit thickness h / L0 (1)")
            ax.grid(alpha=0.3)
        top.set_title(f"{R.NAMES[solver]}: final deposits (mass-equivalent thickness, bins {rs[0].dx_m * 1e3:.3g} mm)"
                      if rs else R.NAMES[solver])
        bot.set_title(f"{R.NAMES[solver]}: the fronts, log scale, with the thresholds (▼: L∞ at "
                      f"{DEFAULT_THRESHOLD * 100:g} %)")
        top.legend(fontsize=9, loc="upper right")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ the page
def notes(runs) -> list[str]:
    r0 = runs[0] if runs else None
    out = [f"Deposit thickness h(x): mass-equivalent, Σm / (ρs(1−n) W Δx), each grain's mass spread over its "
           f"sphere, each MPM point's over its length; bins Δx = "
           f"{r0.dx_m * 1e3:.3g} mm ≈ 2 d50 with the gate on a bin edge; W = each model's own width "
           + ", ".join(sorted({f'{r.solver.upper()} {r.width_m:g} m' for r in runs})) + "." if r0 else "",
           f"Runout L∞: the largest x where h exceeds {DEFAULT_THRESHOLD * 100:g} % of L0"
           + (f" (= {DEFAULT_THRESHOLD * r0.L0_m * 1e3:.3g} mm for L0 = {r0.L0_m * 1e3:.3g} mm)" if r0 else "")
           + f" (linear interpolation between bin centres); the same at {', '.join(f'{t * 100:g} %' for t in THRESHOLDS)} is shown as the "
           "threshold sensitivity (table columns, bars in the runout figure).",
           "Final height H∞: the top of the deposit, the largest z + r over the final points (r a grain's radius, "
           "half an MPM point's length). Geometric, not mass-equivalent: the MPM deposits' points end up more "
           "crowded than their own volumes allow (up to 1.5× at a = 8), which inflates their mass-equivalent "
           "thickness; the maximum of h(x) is in the table beside it. H0 measured: the mean top over the bins "
           "inside [0, L0] at t = 0; a uses the nominal H0 of the case (the sweep's value).",
           f"At rest: translational kinetic energy per mass below {REST_KE_J_KG:g} J/kg (rms speed "
           f"{math.sqrt(2 * REST_KE_J_KG) * 1e3:.2g} mm/s) for each of the last {REST_N_OUTPUTS} time-series "
           "outputs (the largest value over them in the table, with the DEM's rotational KE/M beside it: grains "
           "may spin in place, the rolling model leaving the twist about a contact normal free). Runs not at rest, or whose deposit reaches the chute "
           "end, are flagged and left out of the fits (open markers).",
           "Fits: ln y = ln c + n ln a by least squares over the runs at rest; ± values are standard errors from "
           "the fit covariance s²(XᵀX)⁻¹, s² = RSS/(N−2) (se(c) = c·se(ln c)); bands ± 1 se of the line. Split at "
           f"a = {A_SPLIT:g} only where each side has ≥ {MIN_FIT_POINTS} points.",
           "Published laws: Balmforth & Kerswell 2005 (J. Fluid Mech. 538, 399–428, rectangular channels) give, in "
           "their abstract, narrow slots (l∞−L)/L ∼ a^(0.65±0.05) and H/h∞ ∼ a^0.5, wide channels a^(0.9±0.1) and "
           "H/h∞ ∼ a^0.6, prefactors material-dependent (checked against the abstract; compared as exponents in "
           "the fit table). The dashed lines are Lube et al. 2005 (Phys. Rev. E 72, 041301) as the developers recall "
           "it (1.2a below a = 2.3, 1.9a^(2/3) beyond; H∞/L0 = a below 1.15, a^0.4 beyond): NOT checked "
           "against the paper. Lajeunesse et al. 2005 (Phys. Fluids 17, 103302): not checked, not drawn.",
           "MPM is 2-D plane strain: it has no side walls, so the DEM slot's side-wall friction has no MPM "
           "counterpart; the same friction angle is used in both (not a calibrated equivalence)."]
    return [n for n in out if n]


def build_family_report(paths, out_dir, title: str | None = None, extra_notes=()) -> Path:
    """Measure every result file in ``paths`` (all of one column-collapse case family), fit, and
    write report.html, report.md, fig_laws.png/svg, fig_profiles.png/svg, runs.csv, fits.csv into
    ``out_dir``; returns the HTML path. NotAColumnCollapse if a file's case is not a column collapse;
    a file that cannot be measured otherwise becomes a line on the page."""
    from . import page as P
    from granbench.cases.results import ResultFormatError
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs, problems = [], []
    for p in paths:
        try:
            runs.append(measure_run(p))
        except NotAColumnCollapse:
            raise
        except (ResultFormatError, OSError, ValueError, KeyError) as e:
            problems.append(f"{Path(str(getattr(p, 'path', p))).name}: not measured ({type(e).__name__}: {e})")
    for old in (*out.glob("fig_*.png"), *out.glob("fig_*.svg")):
        old.unlink()
    figs = []
    for name, fn, cap in (("laws", fig_laws, "Normalised runout (left) and final height (right) against a, log–log: "
                           "points of each solver, power-law fits with ± 1 standard-error bands, the published law "
                           "dashed (labelled with its source and whether it was checked)."),
                          ("profiles", fig_profiles, "Final deposit thickness profiles of every run, one column per "
                           "solver: linear thickness (top) and log thickness (bottom) with the runout thresholds.")):
        try:
            png = fn(runs) if runs else None
        except Exception as e:  # noqa: BLE001 — one broken figure must not lose the page
            import matplotlib.pyplot as plt
            plt.close("all")
            problems.append(f"figure {name} could not be drawn: {type(e).__name__}: {e}")
            continue
        if png is None:
            continue
        (out / f"fig_{name}.png").write_bytes(png)
        if getattr(png, "svg", None):
            (out / f"fig_{name}.svg").write_bytes(png.svg)
        figs.append((name, cap))
    rt, ft = runs_frame(runs), fits_frame(runs)
    runs_csv_frame(runs).to_csv(out / "runs.csv", index=False)
    ft.to_csv(out / "fits.csv", index=False)
    labels = sorted({r.case_label.split(" [")[0] for r in runs})
    title = title or f"granbench column-collapse family — {', '.join(labels) or 'no runs'}"
    prov = pd.DataFrame([{"solver": r.solver.upper(), "a": f"{r.a:.3g}", "case": r.case_label,
                          "solver version": r.solver_version, "completed": r.completed,
                          "end time (s)": f"{r.end_time_s:.3g}", "result file": Path(r.path).name} for r in runs])
    nt = [*notes(runs), *extra_notes]
    flagged = [f"{r.solver.upper()} a = {r.a:.3g}: {'; '.join(r.flags)}" for r in runs if r.flags]
    tables = [("Fitted laws", ft), ("Every run", rt), ("Provenance", prov)]
    status = [(line, False) for line in problems + flagged] + ([("No run could be measured.", False)] if not runs else [])
    blocks = [P.Table(*tables[0])]
    blocks += [P.Figure(name, (out / f"fig_{name}.png").read_bytes(), cap, svg=True) for name, cap in figs]
    blocks += [P.Table(n, df) for n, df in tables[1:]]
    page = P.Page(title, status=status, notes=nt, blocks=blocks,
                  footer="Generated by compare/column_family.py from the result files named in the provenance table; "
                         "numbers as CSV: runs.csv, fits.csv.")
    P.write(page, out)
    return out / "report.html"


def main(argv=None) -> int:
    """``python -m granbench.compare.column_family --out DIR RESULT.h5 …``: the family page from result files."""
    import argparse
    import sys
    ap = argparse.ArgumentParser(prog="python -m granbench.compare.column_family", description=main.__doc__)
    ap.add_argument("results", nargs="+", help="result files (.h5) of one column-collapse family")
    ap.add_argument("--out", required=True, help="folder of the page")
    a = ap.parse_args(argv)
    try:
        path = build_family_report(a.results, a.out)
    except NotAColumnCollapse as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"column family report: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
