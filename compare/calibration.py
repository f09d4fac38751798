"""μ(I) calibration, the analysis side: depth profiles of steady periodic inclined DEM flows, the
μ(I) fit and its report (issue 14, item 4). Reads result files through cases; never imports a solver.

Coarse-graining (one DEM result = one inclination θ; chute frame of the flow case: x downhill,
z normal to the base, gravity g(sin θ, 0, −cos θ))
--------------------------------------------------------------------------------------------------
* **Depth bins** of width Δz (default d50/2) on a fixed grid from z = 0 (the base plane) to above the
  highest grain. Flow depth coordinate ζ = z − z_b with z_b the *base roughness top*: the mean of the
  tops z_i + r_i of the glued grains (identified by their ids through :func:`cases.bodies.sample` of
  the result's case).
* **Solid fraction** φ_k = Σ_i V_ik / (L W Δz), V_ik the exact volume of sphere i between the planes of
  bin k (:func:`slab_volume`, difference of two spherical caps V(h) = π h² (3r − h)/3), L W the
  periodic cell's base area. Glued grains count (they are solid), at zero velocity.
* **Velocity** u_k = Σ_i V_ik v_x,i / Σ_i V_ik: mass-weighted with the same slab fractions (one grain
  density). Time average: Σ over the snapshots of the steady window of both sums, then the ratio
  (a mass-weighted average over space and time), likewise φ.
* **Shear rate** γ̇_k = du/dz by central differences (numpy.gradient) on the time-averaged binned
  profile (no smoothing fit; the time average over ≥ 40 snapshots is what lowers the noise).
* **Stresses from the momentum balance** of a steady, x-invariant flow (exact there: ∂σ_xz/∂z =
  −ρs φ g sin θ, ∂σ_zz/∂z = ρs φ g cos θ, zero at the free surface):
  p(z) = ρs g cos θ ∫_z^top φ dz', τ(z) = tan θ · p(z) (p ≈ −σ_zz: the normal-stress differences of
  dense flows are a few per cent and are not measured here), so μ(z) = τ/p = tan θ at every depth.
  The integral is the exact sum of the bins above plus half of bin k (midpoint rule on bin k).
* **Inertial number** I_k = γ̇_k d / √(p_k / ρs) with d = d50 (the μ(I) continuum's grain_diameter_m).
* **Bins used**: those at least ``exclude_base_d50`` (default 2) d50 above z_b (the layering and
  the slip next to the glued grains) and at least ``exclude_surface_d50`` (default 3) d50 below the
  free surface z_s (where p → 0 and the dilute, saltating top layer is not a dense local rheology).
  z_s: the highest bin centre where φ is at least half the bulk φ (median of the bins between 25 %
  and 75 % of the depth).
* **Steadiness** (per flow): over the last ``window_fraction`` (default 1/3) of the run, the mean
  downslope velocity U of the free grains (mass-weighted, every snapshot) differs between the second
  and the first half of the window by less than ``steady_tol`` (default 5 %) of its mean: "steady"; a
  larger rise: "accelerating"; a larger fall: "decelerating"; a mean free-grain speed below 1 % of
  √(g d50) over the window: "stopped". Only steady flows enter the fit; the others are reported with
  their reason. (U rather than the kinetic energy: KE ∝ U² doubles the relative change and its
  fluctuations, ≈ ±5 % over 1 s in these 1 000-grain flows; the KE trend across the window is
  reported beside it.)
* **x-invariance**: the mass-weighted mean velocity of each of the 4 x-quarters of the cell over the
  window, relative spread (max − min)/mean.
* **Base force check**: the result files do not hold the contact force on the glued grains (they are
  grains, not bodies; only the plane z = 0 under them is a body, and few grains reach it). What
  the files do hold is every grain's velocity, so the force of the base on the flowing grains comes
  from their momentum balance, F = dP/dt − M g (the frictionless side walls push along y only): the
  ratio |F_x|/F_z = tan θ − (dP_x/dt)/(M g cos θ) is reported next to tan θ. This follows from the
  same data as the steadiness (it is not an independent measurement).
* **Contact stresses** (Weinhart/Goldhirsch coarse-graining of Σ f_ij ⊗ r_ij): not possible from what
  the result files hold (no contact forces or branch vectors); stated in the report. The kinetic
  stress ρ⟨u'_z u'_z⟩ is computable from the velocities and is reported as a fraction of p at mid-depth.

Fit: μ(I) = μs + (μ2 − μs)/(I0/I + 1) to every used (I, μ) point (scipy.optimize.curve_fit, bounds
0 < μs < μ2 < 3, I0 > 0); uncertainties: the covariance's standard errors *and* a bootstrap over
inclinations (resampling the steady flows with replacement, B = 400 refits; the points within one
flow share μ = tan θ, so they are not independent and the covariance understates the error; the
bootstrap is the one reported as ±). The band of the figure: the bootstrap's 16–84 % range of μ(I).

Bagnold check per θ: I_θ = the mean of I over the used bins; the profile
u(z) = (2/3)(I_θ/d)√(φ g cos θ)[h^{3/2} − (h − ζ)^{3/2}] with φ the bulk φ and h = z_s − z_b is drawn
against the measured u, and :func:`bagnold_fit` gives the I_θ that fits u(ζ) best (least squares).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granbench.cases.bodies import sample  # noqa: E402
from granbench.cases.derived import G  # noqa: E402
from granbench.cases.results import read_result  # noqa: E402


@dataclass(frozen=True)
class Settings:
    bin_d50: float = 0.5               # bin width / d50
    exclude_base_d50: float = 2.0      # bins closer than this to the base roughness top are left out
    exclude_surface_d50: float = 3.0   # … and closer than this to the free surface
    window_fraction: float = 1.0 / 3.0 # the steady window: this last fraction of the run
    steady_tol: float = 0.05           # relative change of U between the window's halves for "steady"
    stopped_speed: float = 0.01        # mean free speed / √(g d50) below this: "stopped"
    bootstrap: int = 400
    seed: int = 0


# ------------------------------------------------------------------ kernels
def cap_volume(h, r):
    """Volume (m³) of the cap of height h (clipped to [0, 2r]) of a sphere of radius r: π h² (3r − h)/3."""
    h = np.clip(h, 0.0, 2.0 * r)
    return math.pi * h * h * (3.0 * r - h) / 3.0


def slab_volume(zc, r, z_lo, z_hi):
    """Exact volume (m³) of the spheres (centres zc, radii r; shape (N,)) between the planes z_lo and
    z_hi (arrays of shape (K,) or scalars): shape (N, K). The part of a sphere below the plane z is the
    cap of height z − (zc − r)."""
    zc, r = np.asarray(zc, float)[:, None], np.asarray(r, float)[:, None]
    z_lo, z_hi = np.atleast_1d(z_lo)[None, :], np.atleast_1d(z_hi)[None, :]
    return cap_volume(z_hi - (zc - r), r) - cap_volume(z_lo - (zc - r), r)


def bin_sums(z, r, vx, edges):
    """(Σ_i V_ik, Σ_i V_ik v_x,i) per bin k of ``edges`` (K+1,) for one snapshot."""
    w = slab_volume(z, r, edges[:-1], edges[1:])
    return w.sum(axis=0), vx @ w


def profiles(snaps, edges, area):
    """Time- and space-averaged (φ_k, u_k) over ``snaps``, an iterable of (z, r, v_x) arrays of the
    grains (m, m, m/s) of one snapshot each: φ_k = Σ_snap Σ_i V_ik / (n_snap · area · Δz_k) and
    u_k = Σ Σ V_ik v_x,i / Σ Σ V_ik (0 in an empty bin); ``area`` = L W (m²)."""
    edges = np.asarray(edges, float)
    sv, svu, n = np.zeros(len(edges) - 1), np.zeros(len(edges) - 1), 0
    for z, r, vx in snaps:
        v, vu = bin_sums(z, r, vx, edges)
        sv += v
        svu += vu
        n += 1
    phi = sv / (max(n, 1) * area * np.diff(edges))
    return phi, np.divide(svu, sv, out=np.zeros_like(svu), where=sv > 0)


def pressure(phi, dz, rho_s, g_normal):
    """p_k = ρs g_n ∫_{z_k}^{top} φ dz' at bin centres (Pa): the bins above k in full plus half of bin k."""
    phi = np.asarray(phi, float)
    above = np.concatenate([np.cumsum(phi[::-1])[::-1][1:], [0.0]])
    return rho_s * g_normal * dz * (above + 0.5 * phi)


def mu_of_I(I, mu_s, mu_2, I0):
    """μ(I) = μs + (μ2 − μs)/(I0/I + 1) (Jop, Forterre & Pouliquen 2006)."""
    I = np.asarray(I, float)
    return mu_s + (mu_2 - mu_s) / (I0 / I + 1.0)


def I_of_mu(mu, mu_s, mu_2, I0):
    """The inverse: I = I0 (μ − μs)/(μ2 − μ) (the steady-flow I_θ with μ = tan θ)."""
    return I0 * (mu - mu_s) / (mu_2 - mu)


def bagnold_u(zeta, h, I, d, phi, theta_rad):
    """Bagnold profile u(ζ) = (2/3)(I/d)√(φ g cos θ)[h^{3/2} − (h − ζ)^{3/2}] (m/s), ζ ∈ [0, h] from the base:
    from γ̇ = (I/d)√(p/ρs) with p = ρs φ g cos θ (h − ζ) at uniform φ and I."""
    zeta = np.clip(np.asarray(zeta, float), 0.0, h)
    return (2.0 / 3.0) * (I / d) * math.sqrt(phi * G * math.cos(theta_rad)) * (h ** 1.5 - (h - zeta) ** 1.5)


def bagnold_fit(zeta, u, h, d, phi, theta_rad) -> float:
    """The I that makes :func:`bagnold_u` fit u(ζ) best in least squares (linear in I: closed form)."""
    f = bagnold_u(zeta, h, 1.0, d, phi, theta_rad)
    return float(np.dot(f, u) / np.dot(f, f))


# ------------------------------------------------------------------ one flow
@dataclass
class Flow:
    """The measurement of one inclined flow (one result file)."""

    path: str
    theta_deg: float
    status: str                        # steady | accelerating | decelerating | stopped | unreadable
    why: str
    d50_m: float = float("nan")
    n_grains: int = 0
    n_fixed: int = 0
    wall_s: float = float("nan")
    steps: int = 0
    window_s: tuple = ()
    snapshots_used: int = 0
    ke_change: float = float("nan")    # relative KE change across the window (linear trend)
    u_change: float = float("nan")     # relative change of U, second half of the window vs first
    mean_speed_m_s: float = float("nan")
    x_spread: float = float("nan")     # relative spread of the 4 x-quarters' mean velocity
    base_ratio: float = float("nan")   # |F_x|/F_z of the base force from the momentum balance
    z_base_m: float = float("nan")
    depth_m: float = float("nan")      # h = z_s − z_b
    phi_bulk: float = float("nan")
    kinetic_p_fraction: float = float("nan")
    I_theta: float = float("nan")      # mean I over the used bins
    I_theta_sd: float = float("nan")   # its spread over the bins (sd)
    I_bagnold_fit: float = float("nan")
    z_m: list = field(default_factory=list)       # bin centres (all bins up to the surface + 1 d50)
    phi: list = field(default_factory=list)
    u_m_s: list = field(default_factory=list)
    gamma_dot_1_s: list = field(default_factory=list)
    p_Pa: list = field(default_factory=list)
    I: list = field(default_factory=list)
    used: list = field(default_factory=list)      # bool per bin

    @property
    def depth_d50(self) -> float:
        return self.depth_m / self.d50_m

    @property
    def mu(self) -> float:
        return math.tan(math.radians(self.theta_deg))


def analyse_flow(path, settings: Settings = Settings()) -> Flow:
    """Coarse-grain one flow's result file (module docstring)."""
    r = read_result(path)
    case = r.case
    theta = float(case.geometry.inclination_deg)
    th = math.radians(theta)
    m = case.material
    d, rho = m.d50_m, m.grain_density_kg_m3
    lo, hi = np.asarray(case.geometry.domain_lo_m), np.asarray(case.geometry.domain_hi_m)
    L, W = hi[0] - lo[0], hi[1] - lo[1]
    fixed_all = sample(case).fixed
    f = Flow(path=str(path), theta_deg=theta, status="", why="", d50_m=d, n_grains=int(len(fixed_all)),
             n_fixed=int(fixed_all.sum()), wall_s=float(r.attrs.get("wall_seconds", float("nan"))),
             steps=int(r.attrs.get("steps", 0)))
    t_end = float(case.run.end_time_s)
    t0 = t_end * (1.0 - settings.window_fraction)
    f.window_s = (t0, t_end)
    ts = r.timeseries
    t, ke = np.asarray(ts["time_s"]), np.asarray(ts["kinetic_energy_J"]) + np.asarray(ts["kinetic_energy_rot_J"])
    sel = t >= t0 - 1e-12
    slope, mean_ke = np.polyfit(t[sel], ke[sel], 1)[0], float(ke[sel].mean())
    f.ke_change = float(slope * (t_end - t0) / mean_ke) if mean_ke > 0 else float("nan")
    snaps = [s for s in r.snapshots if s.time_s >= t0 - 1e-12]
    f.snapshots_used = len(snaps)
    dz = settings.bin_d50 * d
    ztop = max(float((s["position_m"][:, 2] + s["radius_m"]).max()) for s in snaps)
    edges = np.arange(0.0, ztop + dz, dz)
    zc = 0.5 * (edges[1:] + edges[:-1])
    grains = []
    speeds, px, mass_free, quarter = [], [], 0.0, np.zeros((4, 2))
    zb = []
    kin_zz = np.zeros(len(zc))
    for s in snaps:
        ids = s["id"].astype(int)
        fx = fixed_all[ids]
        pos, rad, vel, mass = s["position_m"], s["radius_m"], s["velocity_m_s"], s["mass_kg"]
        grains.append((pos[:, 2], rad, np.where(fx, 0.0, vel[:, 0])))
        free = ~fx
        speeds.append(float(np.average(np.linalg.norm(vel[free], axis=1), weights=mass[free])))
        px.append((s.time_s, float((mass[free] * vel[free, 0]).sum()), float((mass[free] * vel[free, 2]).sum())))
        mass_free = float(mass[free].sum())
        q = np.clip(((np.mod(pos[free, 0] - lo[0], L)) / L * 4).astype(int), 0, 3)
        for k in range(4):
            sel_k = q == k
            quarter[k] += (float((mass[free][sel_k] * vel[free][sel_k, 0]).sum()), float(mass[free][sel_k].sum()))
        zb.append(float((pos[fx, 2] + rad[fx]).mean()))
        # kinetic stress Σ m v_z² / V per bin of the centre (the mean v_z of a steady uniform flow is 0)
        kb = np.clip((pos[free, 2] / dz).astype(int), 0, len(zc) - 1)
        vz = vel[free, 2]
        np.add.at(kin_zz, kb, mass[free] * vz * vz)
    nsn = max(len(snaps), 1)
    phi, u = profiles(grains, edges, L * W)
    f.mean_speed_m_s = float(np.mean(speeds))
    f.z_base_m = float(np.mean(zb))
    qv = quarter[:, 0] / np.maximum(quarter[:, 1], 1e-300)
    f.x_spread = float((qv.max() - qv.min()) / abs(qv.mean())) if abs(qv.mean()) > 0 else float("nan")
    tp, pxs, pzs = (np.array(c) for c in zip(*px))
    U = pxs / mass_free
    first, second = tp < 0.5 * (t0 + t_end), tp >= 0.5 * (t0 + t_end)
    if first.any() and second.any() and abs(U.mean()) > 0:
        f.u_change = float((U[second].mean() - U[first].mean()) / abs(U.mean()))
    dpx = np.polyfit(tp, pxs, 1)[0] if len(tp) > 1 else float("nan")
    dpz = np.polyfit(tp, pzs, 1)[0] if len(tp) > 1 else float("nan")
    Fx = dpx - mass_free * G * math.sin(th)             # force of the base on the flowing grains
    Fz = dpz + mass_free * G * math.cos(th)
    f.base_ratio = float(abs(Fx) / Fz)
    # free surface and bulk φ
    inside = zc > f.z_base_m
    zi = zc[inside]
    top_guess = zi[phi[inside] > 0.05 * phi[inside].max()].max() if inside.any() else f.z_base_m
    mid = (zi > f.z_base_m + 0.25 * (top_guess - f.z_base_m)) & (zi < f.z_base_m + 0.75 * (top_guess - f.z_base_m))
    f.phi_bulk = float(np.median(phi[inside][mid])) if mid.any() else float("nan")
    dense = inside & (phi >= 0.5 * f.phi_bulk)
    zs = float(zc[dense].max()) if dense.any() else f.z_base_m
    f.depth_m = zs - f.z_base_m
    p = pressure(phi, dz, rho, G * math.cos(th))
    gd = np.gradient(u, dz)
    I = np.divide(gd * d, np.sqrt(p / rho), out=np.full_like(gd, np.nan), where=p > 0)
    used = (zc >= f.z_base_m + settings.exclude_base_d50 * d) & (zc <= zs - settings.exclude_surface_d50 * d)
    keep = zc <= zs + d
    mid_bin = int(np.argmin(np.abs(zc - (f.z_base_m + 0.5 * f.depth_m))))
    f.kinetic_p_fraction = float(kin_zz[mid_bin] / (nsn * L * W * dz) / p[mid_bin]) if p[mid_bin] > 0 else float("nan")
    f.z_m, f.phi, f.u_m_s = zc[keep].tolist(), phi[keep].tolist(), u[keep].tolist()
    f.gamma_dot_1_s, f.p_Pa, f.I, f.used = gd[keep].tolist(), p[keep].tolist(), I[keep].tolist(), used[keep].tolist()
    if used.any():
        f.I_theta = float(np.mean(I[used]))
        f.I_theta_sd = float(np.std(I[used]))
    flowing = (zc >= f.z_base_m) & (zc <= zs)
    if flowing.any() and f.depth_m > 0 and np.isfinite(f.phi_bulk):
        f.I_bagnold_fit = bagnold_fit(zc[flowing] - f.z_base_m, u[flowing], f.depth_m, d, f.phi_bulk, th)
    # the verdict
    if f.mean_speed_m_s < settings.stopped_speed * math.sqrt(G * d):
        f.status, f.why = "stopped", (f"mean speed {f.mean_speed_m_s:.3g} m/s < {settings.stopped_speed:g} √(g d50) "
                                      f"over the window: the layer stopped (θ below atan μs)")
    elif not np.isfinite(f.u_change) or abs(f.u_change) > settings.steady_tol:
        f.status = "accelerating" if f.u_change > 0 else "decelerating"
        f.why = (f"mean velocity changed by {100 * f.u_change:+.1f} % between the halves of the window "
                 f"{t0:g}–{t_end:g} s (steady: within ±{100 * settings.steady_tol:g} %; KE trend "
                 f"{100 * f.ke_change:+.1f} %)")
    elif not used.any():
        f.status, f.why = "too thin", "no bins left between the base and surface exclusions"
    else:
        f.status, f.why = "steady", (f"mean velocity changed by {100 * f.u_change:+.1f} % between the halves "
                                     f"of the window {t0:g}–{t_end:g} s (KE trend {100 * f.ke_change:+.1f} %)")
    return f


# ------------------------------------------------------------------ the fit
def fit_mu_I(I, mu, p0=None):
    """(params (μs, μ2, I0), their standard errors from the covariance) of μ(I) fitted to the points."""
    from scipy.optimize import curve_fit
    I, mu = np.asarray(I, float), np.asarray(mu, float)
    ok = np.isfinite(I) & np.isfinite(mu) & (I > 0)
    I, mu = I[ok], mu[ok]
    if p0 is None:
        p0 = (max(mu.min() - 0.05, 0.01), mu.max() + 0.1, max(float(np.median(I)), 1e-3))
    popt, pcov = curve_fit(mu_of_I, I, mu, p0=p0, bounds=([0.0, 0.0, 1e-6], [3.0, 3.0, 10.0]), maxfev=20000)
    return popt, np.sqrt(np.diag(pcov))


def fit_flows(flows, settings: Settings = Settings()) -> dict:
    """The fit to every used (I, μ) point of the steady flows, with the covariance errors and the
    bootstrap over inclinations (module docstring). Fewer than 3 steady flows: no fit (``error``)."""
    steady = [f for f in flows if f.status == "steady"]
    out = dict(n_flows=len(steady), angles_used=[f.theta_deg for f in steady],
               angles_left_out={f"{f.theta_deg:g}": f"{f.status}: {f.why}" for f in flows if f.status != "steady"})
    if len(steady) < 3:
        out["error"] = (f"{len(steady)} steady flow(s): a 3-parameter μ(I) fit needs at least 3 inclinations "
                        "that flow steadily")
        return out

    def points(fs):
        I = np.concatenate([np.asarray(f.I)[np.asarray(f.used, bool)] for f in fs])
        mu = np.concatenate([np.full(int(np.sum(f.used)), f.mu) for f in fs])
        return I, mu

    I, mu = points(steady)
    popt, perr = fit_mu_I(I, mu)
    rng = np.random.default_rng(settings.seed)
    boot = []
    for _ in range(settings.bootstrap):
        pick = [steady[k] for k in rng.integers(0, len(steady), len(steady))]
        if len({f.theta_deg for f in pick}) < 3:
            continue                                 # 3 parameters need 3 distinct angles
        try:
            boot.append(fit_mu_I(*points(pick), p0=popt)[0])
        except (RuntimeError, ValueError):
            continue
    boot = np.array(boot)
    out.update(mu_s=float(popt[0]), mu_2=float(popt[1]), I0=float(popt[2]),
               cov_err=dict(mu_s=float(perr[0]), mu_2=float(perr[1]), I0=float(perr[2])),
               n_points=int(len(I)), bootstrap_n=int(len(boot)))
    if len(boot) >= 10:
        sd = boot.std(axis=0)
        out.update(mu_s_err=float(sd[0]), mu_2_err=float(sd[1]), I0_err=float(sd[2]),
                   err_kind=f"bootstrap over inclinations, {len(boot)} refits (sd)")
        out["_boot"] = boot
    else:
        out.update(mu_s_err=float(perr[0]), mu_2_err=float(perr[1]), I0_err=float(perr[2]),
                   err_kind="covariance standard errors (too few distinct angles for a bootstrap)")
    out["residual_rms"] = float(np.sqrt(np.mean((mu_of_I(I, *popt) - mu) ** 2)))
    return out


# ------------------------------------------------------------------ report
COARSE_GRAINING = {
    "bins": "depth bins of width bin_d50 × d50 from z = 0; ζ = z − z_b, z_b = mean top of the glued grains",
    "phi": "exact sphere–slab intersection volumes / (L W Δz), time-averaged over the steady window",
    "u": "mass-weighted (slab volume fractions) mean v_x per bin, sums over the window's snapshots",
    "gamma_dot": "central differences (numpy.gradient) of the time-averaged binned u(z)",
    "stress": "momentum balance of steady x-invariant flow: p = ρs g cosθ ∫φ dz' (above), τ = tanθ p",
    "I": "γ̇ d50 / √(p/ρs)",
    "contact_stress": "not computed: the result files hold no contact forces (Weinhart-style CG impossible)",
    "fit": "scipy.optimize.curve_fit to all used bins of the steady flows; ± = bootstrap over inclinations",
}


def figure(flows, fit, path, title: str):
    """μ vs I (bins per θ, per-θ means, the fit and its band) and u(ζ) with the Bagnold profiles: PNG at
    150 dpi and an SVG twin, the reports' font sizes (compare.report.FONTS: no text under 9 pt)."""
    from .report import FONTS
    plt.rcParams.update(FONTS)
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(16, 6.2))
    cmap = plt.get_cmap("tab10")
    ok = [f for f in flows if f.status in ("steady", "accelerating", "decelerating", "too thin", "stopped")
          and len(f.z_m)]
    for i, f in enumerate(ok):
        c = cmap(i % 10)
        used = np.asarray(f.used, bool)
        I = np.asarray(f.I)
        mk = "o" if f.status == "steady" else "x"
        lab = f"θ = {f.theta_deg:g}° ({f.status})"
        a1.plot(I[used], np.full(used.sum(), f.mu), mk, ms=3, color=c, alpha=0.5)
        if np.isfinite(f.I_theta):
            a1.errorbar([f.I_theta], [f.mu], xerr=[f.I_theta_sd], fmt=mk, ms=8, color=c, label=lab,
                        mfc="white" if f.status != "steady" else c)
        z = np.asarray(f.z_m) - f.z_base_m
        a2.plot(f.u_m_s, z / f.depth_m if f.depth_m > 0 else z, "-", color=c, label=lab)
        if np.isfinite(f.I_theta) and f.depth_m > 0:
            zz = np.linspace(0, f.depth_m, 60)
            a2.plot(bagnold_u(zz, f.depth_m, f.I_theta, f.d50_m, f.phi_bulk, math.radians(f.theta_deg)),
                    zz / f.depth_m, "--", color=c, lw=1)
        a3.plot(f.phi, z / f.depth_m if f.depth_m > 0 else z, "-", color=c, label=lab)
    if "mu_s" in fit:
        Imax = max([np.nanmax(np.asarray(f.I)[np.asarray(f.used, bool)]) for f in ok if any(f.used)] + [0.1])
        Ig = np.linspace(1e-4, 1.2 * Imax, 200)
        a1.plot(Ig, mu_of_I(Ig, fit["mu_s"], fit["mu_2"], fit["I0"]), "k-",
                label=f"fit μs = {fit['mu_s']:.3f}±{fit['mu_s_err']:.3f}, μ2 = {fit['mu_2']:.3f}±{fit['mu_2_err']:.3f}, "
                      f"I0 = {fit['I0']:.3f}±{fit['I0_err']:.3f}")
        boot = fit.get("_boot")
        if boot is not None and len(boot):
            curves = np.array([mu_of_I(Ig, *b) for b in boot])
            a1.fill_between(Ig, np.percentile(curves, 16, axis=0), np.percentile(curves, 84, axis=0), color="k",
                            alpha=0.15, lw=0, label="bootstrap 16–84 %")
    a1.set_xlabel("inertial number I = γ̇ d50 / √(p/ρs)  [1]")
    a1.set_ylabel("μ = τ / p  [1]")
    a1.set_title("μ(I): bins used (small), mean ± sd per θ (large)")
    if a1.get_legend_handles_labels()[0]:
        a1.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    a2.set_xlabel("u_x  [m/s]")
    a2.set_ylabel("ζ / h  [1]  (ζ = z − z_b)")
    a2.set_title("velocity profiles; dashed: Bagnold with I_θ")
    if a2.get_legend_handles_labels()[0]:
        a2.legend(fontsize=9)
    a3.set_xlabel("solid fraction φ  [1]")
    a3.set_ylabel("ζ / h  [1]")
    a3.set_title("solid fraction profiles")
    fig.suptitle(title)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    fig.savefig(Path(path).with_suffix(".svg"))
    plt.close(fig)


def flow_rows(flows) -> list[dict]:
    return [dict(theta_deg=f.theta_deg, tan_theta=f.mu, status=f.status, why=f.why, I_theta=f.I_theta,
                 I_theta_sd=f.I_theta_sd, I_bagnold_fit=f.I_bagnold_fit, phi_bulk=f.phi_bulk, depth_d50=f.depth_d50, ke_change=f.ke_change, u_change=f.u_change, mean_speed_m_s=f.mean_speed_m_s,
                 x_spread=f.x_spread, base_ratio=f.base_ratio, kinetic_p_fraction=f.kinetic_p_fraction,
                 n_grains=f.n_grains, n_fixed=f.n_fixed, wall_s=f.wall_s, steps=f.steps,
                 snapshots_used=f.snapshots_used, result=Path(f.path).name) for f in flows]


def write_report(out: Path, flows, fit: dict, provenance: dict, settings: Settings = Settings()) -> dict:
    """calibration.json, calibration.csv (one row per used bin), mu_I.png, index.html and index.md (the one
    page renderer, compare/page.py) in ``out``."""
    import csv

    import pandas as pd

    from . import page as P
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    png = out / "mu_I.png"
    figure(flows, fit, png, f"μ(I) calibration of {provenance.get('case')} from DEM inclined flows")
    public_fit = {k: v for k, v in fit.items() if not k.startswith("_")}
    doc = dict(provenance=provenance, settings=asdict(settings), coarse_graining=COARSE_GRAINING, fit=public_fit,
               flows=flow_rows(flows),
               profiles=[dict(theta_deg=f.theta_deg, z_m=f.z_m, phi=f.phi, u_m_s=f.u_m_s, gamma_dot_1_s=f.gamma_dot_1_s,
                              p_Pa=f.p_Pa, I=f.I, used=f.used) for f in flows])
    (out / "calibration.json").write_text(json.dumps(doc, indent=1, default=float, allow_nan=True))
    with open(out / "calibration.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["theta_deg", "status", "z_m", "zeta_m", "phi", "u_m_s", "gamma_dot_1_s", "p_Pa", "I", "mu", "used"])
        for f in flows:
            for k in range(len(f.z_m)):
                w.writerow([f.theta_deg, f.status, f.z_m[k], f.z_m[k] - f.z_base_m, f.phi[k], f.u_m_s[k],
                            f.gamma_dot_1_s[k], f.p_Pa[k], f.I[k], f.mu, int(f.used[k])])
    table = pd.DataFrame([{
        "θ (°)": f"{f.theta_deg:g}", "tan θ": f"{f.mu:.4f}", "status": f.status,
        "I_θ (mean ± sd over bins)": f"{f.I_theta:.4f} ± {f.I_theta_sd:.4f}", "I (Bagnold fit)": f"{f.I_bagnold_fit:.4f}",
        "φ bulk": f"{f.phi_bulk:.3f}", "h / d50": f"{f.depth_d50:.1f}",
        "U change": "—" if f.status == "stopped" else f"{100 * f.u_change:+.1f} % (KE {100 * f.ke_change:+.1f} %)",
        "mean speed (m/s)": f"{f.mean_speed_m_s:.3f}", "x spread": f"{100 * f.x_spread:.1f} %",
        "|F_x|/F_z base": f"{f.base_ratio:.4f}", "wall (s)": f"{f.wall_s:.0f}", "why": f.why} for f in flows])
    if "mu_s" in fit:
        head = (f"μs = {fit['mu_s']:.4f} ± {fit['mu_s_err']:.4f}, μ2 = {fit['mu_2']:.4f} ± {fit['mu_2_err']:.4f}, "
                f"I0 = {fit['I0']:.4f} ± {fit['I0_err']:.4f} ({fit['err_kind']}; covariance errors "
                f"{fit['cov_err']['mu_s']:.4f}, {fit['cov_err']['mu_2']:.4f}, {fit['cov_err']['I0']:.4f}; "
                f"{fit['n_points']} points, rms residual {fit['residual_rms']:.4f})")
    else:
        head = f"no fit: {fit.get('error', '')}"
    notes = [f"coarse-graining, {k}: {v}" for k, v in COARSE_GRAINING.items()]
    notes += [f"bins used: ≥ {settings.exclude_base_d50:g} d50 above the base roughness top, ≥ "
              f"{settings.exclude_surface_d50:g} d50 below the free surface",
              f"steady window: the last {100 * settings.window_fraction:g} % of the run; steady = mean velocity of the "
              f"window's halves within ±{100 * settings.steady_tol:g} %",
              "base force ratio from the flowing grains' momentum balance (the glued grains' contact forces are not "
              "in the result files); equals tan θ in a steady flow"]
    prov = pd.DataFrame([{"item": str(k), "value": str(v)} for k, v in provenance.items()])
    fig_caption = "μ against I: every used bin of every flow, and the fitted μ(I) law"
    P.write(P.Page(f"μ(I) calibration of {provenance.get('case')}", headline=head, notes=notes,
                   blocks=[P.Figure("mu_I", png.read_bytes(), fig_caption, file=png.name), P.Table("Flows", table),
                           P.Table("Provenance", prov)],
                   footer="Data: calibration.json (fit, flows, profiles), calibration.csv (every bin)."), out, "index")
    return doc
