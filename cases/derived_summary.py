"""The derived quantities of a case for ``granbench show``: the contact parameters in both forms
and the summary of masses, time steps, bodies, the continuum and the incline, name → (value,
unit). Re-exported by :mod:`cases.derived`.
"""

from __future__ import annotations

import math

from .contact_law import (contact_duration, contact_duration_clamped, contact_parameters, dem_time_step,
                          hertz_contact_duration, hertz_effective_moduli, hertz_normal_damping,
                          rayleigh_time_step, restitution_clamped, restitution_overlap, tsuji_beta)
from .estimates_memory import dem_grain_count
from .mechanics import (G, bulk_modulus, constrained_modulus, k0_jaky, mpm_cfl_dt, p_wave_speed,
                        particle_mass_range, rankine_ka, rankine_kp, shear_modulus, sliding_acceleration,
                        sphere_mass)


# ------------------------------------------------------------------ summary
def contact_summary(case) -> dict:
    """Both forms of the contact parameters for ``granbench show``: name → (value, unit). The
    given form, and the other one it amounts to for two d50 grains (m_eff = m/2) and for a d50
    grain against a wall or body (m_eff = m)."""
    m, c = case.material, case.contact
    md = sphere_mass(m.d50_m, m.grain_density_kg_m3)
    out = {"contact form": (c.form, "")}
    if c.rolling_model != "none":
        eta = f", η_r = {c.rolling_damping:g}" if c.rolling_model == "elastic_plastic" else ""
        out["rolling resistance"] = (f"{c.rolling_model}, μ_r = {c.rolling_friction:g}{eta}", "")
    if c.model == "hertz_mindlin":
        es, gs = hertz_effective_moduli(c.youngs_modulus_Pa, c.poisson_ratio)
        r = 0.5 * m.d50_m
        out.update({
            "E* particle-particle (E/(2(1-ν²)))": (es, "Pa"),
            "G* particle-particle (E/(4(2-ν)(1+ν)))": (gs, "Pa"),
            "Tsuji β = ln e_n/√(ln² e_n + π²) (tangential dashpot)": (tsuji_beta(c.restitution_normal), "1"),
            "normal dashpot g, c_n = g √(m* k_n) (restitutes e_n with the force clamp)": (
                hertz_normal_damping(c.restitution_normal), "1"),
            "elastic t_c particle-particle, d50 at 1 m/s (Hertz)": (hertz_contact_duration(md / 2, r / 2, es, 1.0), "s"),
            "Rayleigh time, d_min": (rayleigh_time_step(0.5 * m.d_min_m, m.grain_density_kg_m3, c.youngs_modulus_Pa,
                                                         c.poisson_ratio), "s"),
        })
        return out
    if c.form == "stiffness":
        beta = c.damping_ratio
        out.update({
            "restitution e_n (force clamped at 0, used)": (restitution_clamped(beta), "1"),
            "restitution (until overlap vanishes)": (restitution_overlap(beta), "1"),
            "t_c particle-particle, d50 (force clamped)": (contact_duration_clamped(c.kn_N_m, md / 2, beta), "s"),
            "t_c particle-wall, d50 (force clamped)": (contact_duration_clamped(c.kn_N_m, md, beta), "s"),
            "t_c particle-particle, d50 (until overlap vanishes)": (contact_duration(c.kn_N_m, md / 2, beta), "s"),
            "t_c particle-wall, d50 (until overlap vanishes)": (contact_duration(c.kn_N_m, md, beta), "s"),
        })
        return out
    p = contact_parameters(c, case.grain_materials)
    names = ["contact block"] + [gm.name for gm in case.grain_materials]
    for a, name in enumerate(names):
        tag = "" if len(names) == 1 else f" [{name}]"
        w2, gn, ks_m, gt = p["kn_m"][a, a], p["gn"][a, a], p["ks_m"][a, a], p["gt"][a, a]
        out.update({
            f"k_n particle-particle, d50{tag}": (w2 * md / 2, "N/m"),
            f"k_n particle-wall, d50{tag}": (w2 * md, "N/m"),
            f"k_s particle-particle, d50{tag}": (ks_m * md / 2, "N/m"),
            f"k_s particle-wall, d50{tag}": (ks_m * md, "N/m"),
            f"damping ratio β normal (clamped e_n){tag}": (0.5 * gn, "1"),
            f"tangential dashpot c_s/√(m_eff k_s){tag}": (gt, "1"),
            f"check: e_n from β (force clamped){tag}": (restitution_clamped(0.5 * gn), "1"),
            f"check: t_c from k_n, β, d50 pair{tag}": (contact_duration_clamped(w2 * md / 2, md / 2, 0.5 * gn), "s"),
        })
    return out


def summary(case) -> dict:
    """Derived quantities of a case for ``granbench show``: name → (value, unit)."""
    g, m, c, k = case.geometry, case.material, case.contact, case.continuum
    rho = m.bulk_density_kg_m3
    mmin, mmax = particle_mass_range(m.d_min_m, m.d_max_m, m.grain_density_kg_m3)
    out = {"bulk density ρs(1−n)": (rho, "kg/m³")}
    if g.is_chute:
        out.update({
            "sample volume": (g.sample_volume_m3, "m³"),
            "sample mass": (rho * g.sample_volume_m3, "kg"),
        })
    out["particle mass range"] = (f"{mmin:.4g} – {mmax:.4g}", "kg")
    out["DEM particle count" + (" (estimated)" if g.is_chute else "")] = (dem_grain_count(case), "1")
    out.update(contact_summary(case))
    try:
        dt, reason, bound = dem_time_step(m, c, case.numerics.dem.dt_safety, case.numerics.dem.dt_s,
                                          case.grain_materials)
        out["DEM dt"] = (dt, "s")
        out["DEM dt set by"] = (reason, "")
        out["DEM stability bound"] = (bound, "s")
    except ValueError as e:  # shown, not hidden: show is a diagnostic
        out["DEM dt"] = (f"ERROR: {e}", "")
    for i, b in enumerate(case.bodies):
        if b.motion == "rotation":
            w = b.angular_velocity_rad_s
            out[f"body {b.name}: speed"] = (f"{w:.4g} rad/s = {w * 30.0 / math.pi:.4g} rpm", "")
            if b.kind in ("cylinder", "blades"):
                out[f"body {b.name}: Froude ω²R/g"] = (w * w * b.radius_m / G, "1")
    if k is not None:
        M = constrained_modulus(k.youngs_modulus_Pa, k.poisson_ratio)
        cp = p_wave_speed(M, rho)
        dx = case.numerics.mpm.cell_size_m
        out.update({
            "MPM K, G": (f"{bulk_modulus(k.youngs_modulus_Pa, k.poisson_ratio):.4g}, "
                         f"{shear_modulus(k.youngs_modulus_Pa, k.poisson_ratio):.4g}", "Pa"),
            "MPM M (constrained)": (M, "Pa"),
            "MPM wave speed c_p": (cp, "m/s"),
            "MPM CFL dt at rest": (mpm_cfl_dt(dx, cp, 0.0, case.numerics.mpm.cfl), "s"),
            "MPM model": (k.summary, ""),
            ("K0 = 1 − sin φ" + (", φ = atan μs" if k.model == "mu_i" else "")): (k0_jaky(k.friction_angle_rad), "1"),
            "Rankine Ka, Kp": (f"{rankine_ka(k.friction_angle_rad):.4g}, {rankine_kp(k.friction_angle_rad):.4g}",
                               "1"),
        })
        if k.model == "mu_i":
            # steady uniform flow exists between these inclinations (the Bagnold regime)
            out["μ(I) friction angles atan μs, atan μ2"] = (
                f"{math.degrees(math.atan(k.mu_s)):.4g}, {math.degrees(math.atan(k.mu_2)):.4g}", "deg")
    if g.is_chute:
        out["sliding acceleration g(sinθ − μb cosθ)"] = (sliding_acceleration(g.inclination_rad, m.friction_base),
                                                         "m/s²")
    if g.retaining_wall:
        out["gate-to-wall travel"] = (g.travel_m, "m")
    from . import solvers
    if set(case.run.solvers) != set(solvers.default_solvers(g.kind)):
        out["solvers"] = (f"{', '.join(case.run.solvers)} only: {case.run.solver_notes}", "")
    return out
