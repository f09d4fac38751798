"""Textbook mechanics of the contract, SI units throughout: gravity, grain masses, the elastic
continuum (moduli, wave speed, the MPM CFL step, earth-pressure coefficients) and a body on an
incline. Pure functions of case values; re-exported by :mod:`cases.derived`, where both solvers
and the compare module find every formula once.
"""

from __future__ import annotations

import math

from . import detmath

G = 9.81
"""Gravitational acceleration, m/s² (the value used by both solvers)."""


# --------------------------------------------------------------------- masses
def bulk_density(grain_density: float, porosity: float) -> float:
    """Bulk density ρ = ρs (1 − n), kg/m³."""
    return grain_density * (1.0 - porosity)


def sphere_mass(diameter: float, grain_density: float) -> float:
    """Mass of a solid sphere m = ρs π d³ / 6, kg."""
    return grain_density * math.pi * (diameter * diameter * diameter) / 6.0


def mean_cubed_diameter(d_min: float, d_max: float, distribution: str) -> float:
    """⟨d³⟩ over the grain-size distribution, m³.

    ``uniform_number``: d uniform in [a, b] by number: ⟨d³⟩ = (b⁴ − a⁴) / (4 (b − a)).
    ``uniform_volume``: each size class carries equal volume, i.e. number density
    ∝ d⁻³: ⟨d³⟩ = (b − a) / ((a⁻² − b⁻²) / 2).
    """
    a, b = d_min, d_max
    if b == a:
        return a * a * a
    if distribution == "uniform_number":
        return ((b * b) * (b * b) - (a * a) * (a * a)) / (4.0 * (b - a))
    if distribution == "uniform_volume":
        return (b - a) / ((1.0 / (a * a) - 1.0 / (b * b)) / 2.0)
    raise ValueError(f"unknown size distribution {distribution!r}")


def particle_mass_range(d_min: float, d_max: float, grain_density: float) -> tuple[float, float]:
    """(m_min, m_max), kg, of the spheres in [d_min, d_max]."""
    return sphere_mass(d_min, grain_density), sphere_mass(d_max, grain_density)


def estimated_particle_count(volume: float, porosity: float, d_min: float, d_max: float,
                             distribution: str) -> int:
    """Number of spheres whose solid volume is (1 − n) V: N = (1 − n) V / (π ⟨d³⟩ / 6)."""
    return int(round((1.0 - porosity) * volume / (math.pi / 6.0 * mean_cubed_diameter(d_min, d_max, distribution))))


def effective_mass(m1: float, m2: float = math.inf) -> float:
    """Reduced mass m1 m2 / (m1 + m2), kg; a wall has m2 = ∞ so m_eff = m1."""
    if math.isinf(m2):
        return m1
    return m1 * m2 / (m1 + m2)


# ------------------------------------------------------------------ continuum
def bulk_modulus(E: float, nu: float) -> float:
    """K = E / (3 (1 − 2ν)), Pa."""
    return E / (3.0 * (1.0 - 2.0 * nu))


def shear_modulus(E: float, nu: float) -> float:
    """G = E / (2 (1 + ν)), Pa."""
    return E / (2.0 * (1.0 + nu))


def constrained_modulus(E: float, nu: float) -> float:
    """P-wave (oedometric) modulus M = K + 4G/3 = E (1 − ν) / ((1 + ν)(1 − 2ν)), Pa."""
    return E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))


def p_wave_speed(M: float, rho: float) -> float:
    """c_p = √(M / ρ), m/s."""
    return math.sqrt(M / rho)


def mpm_cfl_dt(dx: float, c_p: float, v_max: float, cfl: float) -> float:
    """Explicit MPM step Δt = cfl · dx / (c_p + |v|max), s."""
    return cfl * dx / (c_p + v_max)


def k0_jaky(phi_rad: float) -> float:
    """At-rest earth-pressure coefficient K0 = 1 − sin φ (Jáky 1944)."""
    return 1.0 - detmath.sin(phi_rad)


def k0_elastic(nu: float) -> float:
    """Laterally confined elastic column: σh/σv = ν / (1 − ν)."""
    return nu / (1.0 - nu)


def rankine_ka(phi_rad: float) -> float:
    """Active Rankine coefficient Ka = (1 − sin φ) / (1 + sin φ)."""
    s = detmath.sin(phi_rad)
    return (1.0 - s) / (1.0 + s)


def rankine_kp(phi_rad: float) -> float:
    """Passive Rankine coefficient Kp = (1 + sin φ) / (1 − sin φ)."""
    return 1.0 / rankine_ka(phi_rad)


def mc_triaxial_stress_ratio(phi_rad: float) -> float:
    """Mohr-Coulomb q/p at failure in triaxial compression: 6 sin φ / (3 − sin φ)."""
    s = detmath.sin(phi_rad)
    return 6.0 * s / (3.0 - s)


# ------------------------------------------------------------------ incline
def sliding_acceleration(theta_rad: float, mu: float, g: float = G) -> float:
    """Block sliding down an incline: a = g (sin θ − μ cos θ), 0 if it stays put, m/s²."""
    return max(0.0, g * (math.sin(theta_rad) - mu * math.cos(theta_rad)))


def rolling_acceleration(theta_rad: float, mu: float, g: float = G) -> float:
    """Solid sphere on an incline, m/s².

    Rolls without slip, a = (5/7) g sin θ, while μ ≥ (2/7) tan θ; otherwise it
    slides with kinetic friction, a = g (sin θ − μ cos θ).
    """
    if mu >= 2.0 / 7.0 * math.tan(theta_rad):
        return 5.0 / 7.0 * g * math.sin(theta_rad)
    return g * (math.sin(theta_rad) - mu * math.cos(theta_rad))


def slip_time_on_flat(v0: float, mu: float, g: float = G) -> float:
    """Sphere launched sliding without spin on a flat plane: slip ends at t = 2 v0 / (7 μ g), s."""
    return 2.0 * v0 / (7.0 * mu * g)
