"""The column-collapse family's measures (issue 15, item 3): deposit measures of each run and
power-law fits against the aspect ratio a = H0/L0; the family report (HTML + Markdown, PNG + SVG
figures) is :mod:`compare.column_report`, both reached through :mod:`compare.column_family`.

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

from granbench.cases.results import read_result
from granbench.cases.schema import Case
from granbench.cases.solvers import order_key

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
