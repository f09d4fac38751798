"""Derived quantities: pure functions of case values, SI units throughout.

Each function states its formula and, where it is not textbook-obvious, its
source. Both solvers and the compare module take these from here, so that a
formula exists once.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import bodies, detmath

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


# ---------------------------------------------------------- spring-dashpot
def dashpot_coefficient(beta: float, m_eff: float, k: float) -> float:
    """Viscous coefficient c = 2 β √(m_eff k), N·s/m (β: damping ratio)."""
    return 2.0 * beta * math.sqrt(m_eff * k)


def _omegas(k: float, m_eff: float, beta: float) -> tuple[float, float]:
    w0 = math.sqrt(k / m_eff)
    return w0, w0 * math.sqrt(1.0 - beta * beta)


def contact_duration(k: float, m_eff: float, beta: float) -> float:
    """Damped contact duration until the overlap vanishes, s.

    t_c = π / √(k/m_eff − (c/2m_eff)²) = π / (ω0 √(1 − β²)) for c = 2β√(m_eff k).
    """
    return math.pi / _omegas(k, m_eff, beta)[1]


def _clamped_phase(beta: float) -> float:
    """ω_d · t_end when the normal force is clamped at zero.

    With δ(t) = (v0/ω_d) e^(−βω0 t) sin(ω_d t), the force k δ + c δ̇ = −m δ̈
    returns to zero where (a² − ω_d²) sin(ω_d t) = 2 a ω_d cos(ω_d t), a = βω0;
    in units of ω0: φ = atan2(2β√(1−β²), 2β² − 1) ∈ (π/2, π].
    """
    return detmath.atan2(2.0 * beta * math.sqrt(1.0 - beta * beta), 2.0 * beta * beta - 1.0)


def contact_duration_clamped(k: float, m_eff: float, beta: float) -> float:
    """Contact duration when the contact ends as the (clamped) force reaches zero, s: φ/ω_d."""
    return _clamped_phase(beta) / _omegas(k, m_eff, beta)[1]


def restitution_overlap(beta: float) -> float:
    """Normal restitution if the contact lasts until the overlap vanishes.

    e = exp(−π β / √(1 − β²)) (β = 0.3 → 0.372).
    """
    return detmath.exp(-math.pi * beta / math.sqrt(1.0 - beta * beta))


def restitution_clamped(beta: float) -> float:
    """Normal restitution with the force clamped at zero (contact ends when F = 0).

    The separation speed is |δ̇(t_end)|: e = e^(−aφ/ω_d) |cos φ − (a/ω_d) sin φ|
    with a/ω_d = β/√(1−β²), φ from :func:`_clamped_phase`. β = 0.3 → 0.4503.
    This is what the DEM solver implements (no tensile contact force).
    """
    if beta == 0.0:
        return 1.0
    s = math.sqrt(1.0 - beta * beta)
    phi = _clamped_phase(beta)
    r = beta / s
    return detmath.exp(-r * phi) * abs(detmath.cos(phi) - r * detmath.sin(phi))


MIN_RESTITUTION_CLAMPED = 0.1353352832366127
"""e^−2: the restitution of the clamped linear spring-dashpot as β → 1 (critical damping); the
visco-elastic contact form cannot give less (:func:`restitution_clamped`)."""


def damping_ratio_from_restitution(e: float, clamped: bool = False) -> float:
    """Inverse of the restitution functions: β such that e(β) = e.

    Overlap convention: β = −ln e / √(π² + ln² e) (closed form). Clamped
    convention: bisection on the monotone :func:`restitution_clamped`.
    """
    if not 0.0 < e <= 1.0:
        raise ValueError(f"restitution must lie in (0, 1], got {e}")
    if e == 1.0:
        return 0.0
    if clamped and e < MIN_RESTITUTION_CLAMPED:
        raise ValueError(f"restitution {e:g} is below {MIN_RESTITUTION_CLAMPED:.4f}, the least a linear "
                         "spring-dashpot with the force clamped at zero can give (β → 1)")
    if not clamped:
        le = detmath.log(e)
        return -le / math.sqrt(math.pi ** 2 + le * le)
    lo, hi = 0.0, 1.0 - 1e-12
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if restitution_clamped(mid) > e:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def dem_critical_dt(k: float, m_eff: float, beta: float) -> float:
    """Stability bound of the explicit (velocity-Verlet) step for a damped spring, s.

    Δt_crit = (2/ω0) (√(1 + β²) − β), ω0 = √(k/m_eff) (e.g. O'Sullivan & Bray
    2004; Tu & Andrade 2008). Use the smallest effective mass present.
    """
    return 2.0 / math.sqrt(k / m_eff) * (math.sqrt(1.0 + beta * beta) - beta)


def viscoelastic_normal(t_c: float, e_n: float) -> tuple[float, float]:
    """(ω0² = k_n/m_eff in 1/s², β) of the visco-elastic form's normal spring-dashpot.

    The DEM normal force is clamped at zero, so the contact ends when the force (not the
    overlap) returns to zero: β solves :func:`restitution_clamped` (β) = e_n and ω0 makes
    the clamped duration φ(β)/(ω0√(1−β²)) equal t_c. Then k_n = m_eff ω0² and
    c_n = 2β√(m_eff k_n) for each contact's own m_eff (= m1 m2/(m1 + m2); = m for a body, a
    fixed grain counts as a body): every contact lasts t_c and restitutes e_n whatever the
    grains' masses (YADE's ViscElMat does the same without the clamping; its k_n for the
    same (t_c, e_n) is m_eff (π² + ln² e_n)/t_c², which differs from ours through φ)."""
    beta = damping_ratio_from_restitution(e_n, clamped=True)
    w0 = _clamped_phase(beta) / (t_c * math.sqrt(1.0 - beta * beta))  # β = 0: φ = π, half a period
    return w0 * w0, beta


def viscoelastic_tangential(t_c: float, e_t: float) -> tuple[float, float]:
    """(k_s/m_eff in 1/s², the dashpot factor g_t with c_s = g_t √(m_eff k_s)) of the
    visco-elastic form's tangential spring-dashpot, YADE's definition: the tangential spring
    acts on 2/7 m_eff (a sphere's contact point with its rotation), oscillates with damped
    half-period t_c and restitutes e_t (no clamping tangentially): ζ_t = −ln e_t/√(π² + ln² e_t),
    k_s = (2/7) m_eff π²/(t_c² (1 − ζ_t²)), c_s = 2 ζ_t √((2/7) m_eff k_s)."""
    zeta = damping_ratio_from_restitution(e_t, clamped=False)
    w0 = math.pi / (t_c * math.sqrt(1.0 - zeta * zeta))
    return (2.0 / 7.0) * w0 * w0, 2.0 * zeta * math.sqrt(2.0 / 7.0)


def hertz_effective_moduli(E: float, nu: float) -> tuple[float, float]:
    """(E*, G*) in Pa of two grains of the same material (Young's modulus E, Pa; Poisson's ratio ν):
    1/E* = (1 − ν₁²)/E₁ + (1 − ν₂²)/E₂ and 1/G* = 2(2 − ν₁)(1 + ν₁)/E₁ + 2(2 − ν₂)(1 + ν₂)/E₂
    (Johnson 1985 ch. 4 and 7; the LIGGGHTS hertz/mindlin definitions), so E* = E/(2(1 − ν²)) and
    G* = E/(4(2 − ν)(1 + ν)). Against a rigid wall (E₂ → ∞) both are twice these (dem.contact)."""
    return E / (2.0 * (1.0 - nu * nu)), E / (4.0 * (2.0 - nu) * (1.0 + nu))


def tsuji_beta(e: float) -> float:
    """β = ln e / √(ln² e + π²) (≤ 0) of the Tsuji-type Hertz dashpot (LIGGGHTS hertz/mindlin):
    c_n = −2 √(5/6) β √(S_n m*), S_n = 2 E* √(R* δ); c_t likewise with S_t = 8 G* √(R* δ)."""
    le = detmath.log(e)
    return le / math.sqrt(le * le + math.pi * math.pi)


def hertz_clamped_restitution(g: float, n: int = 4000) -> float:
    """Restitution of a Hertz contact with a δ^{1/4} dashpot whose force is clamped at zero, as
    this DEM's contacts are (dem.contact.contact_law). With F = K δ^{3/2} + g √(m* K) δ^{1/4} δ̇
    (K = (4/3) E* √R*, the kernel's c_n = g √(m* k_n) on the secant k_n = K √δ), lengths in
    L = (m* v² / K)^{2/5} and times in L / v make the impact the dimensionless
        x'' = −max(x^{3/2} + g x^{1/4} x', 0),  x(0) = 0, x'(0) = 1,
    whose only parameter is g: the restitution does not depend on the speed, the masses or the
    moduli. The contact ends when the force first returns to zero while rebounding (the damping
    term then outgrows the elastic one, so the force stays clamped until separation, at constant
    speed); returns that −x'. RK4 with step 4/n (the dimensionless contact lasts ≈ 3.2):
    n = 4000 reproduces n = 16000 to 1e-6 over g ∈ [0, 32]."""
    def acc(x, v):
        if x <= 0.0:
            return 0.0
        return -max(x * math.sqrt(x) + g * math.sqrt(math.sqrt(x)) * v, 0.0)

    h = 4.0 / n
    x, v = 0.0, 1.0
    for _ in range(20 * n):
        k1x, k1v = v, acc(x, v)
        k2x, k2v = v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v)
        x += h * (k1x + 2.0 * k2x + 2.0 * k3x + k4x) / 6.0
        v += h * (k1v + 2.0 * k2v + 2.0 * k3v + k4v) / 6.0
        if v < 0.0 and (x <= 0.0 or x * math.sqrt(x) + g * math.sqrt(math.sqrt(x)) * v <= 0.0):
            return -v
    raise RuntimeError(f"hertz_clamped_restitution: no rebound within {20 * 4.0:g} time units (g = {g})")


@functools.lru_cache(maxsize=64)
def hertz_normal_damping(e: float) -> float:
    """The normal dashpot factor g of :func:`hertz_clamped_restitution` (c_n = g √(m* k_n), k_n the
    secant Hertz stiffness) whose clamped contact restitutes e (0 < e ≤ 1) — found by Brent's
    method on g ∈ [0, 200] (e(200) ≈ 7e-5), to 1e-12 in g. Tsuji's coefficient
    −2 √(5/6) β √1.5, β = :func:`tsuji_beta` (e), restitutes e only without the clamp (with it:
    0.397, 0.632, 0.902 for e = 0.3, 0.6, 0.9), so the normal dashpot uses this one."""
    from scipy.optimize import brentq
    if not 0.0 < e <= 1.0:
        raise ValueError(f"restitution {e} outside (0, 1]")
    if e == 1.0:
        return 0.0
    return float(brentq(lambda g: hertz_clamped_restitution(g) - e, 0.0, 200.0, xtol=1e-12))


HERTZ_TC_FACTOR = 2.0 * detmath.pow(15.0 / 16.0, 0.4) * 0.4 * detmath.gamma(0.4) * detmath.gamma(0.5) / detmath.gamma(0.9)
"""2.8683…: t_c = 2 (δ_max/v) ∫₀¹ dx/√(1 − x^{5/2}) with δ_max = (15 m* v²/(16 E* √R*))^{2/5}, the
integral (2/5) B(2/5, 1/2) = 1.4716 (Johnson 1985 §11.4, there rounded to 2.87)."""


def hertz_contact_duration(m_eff: float, r_eff: float, e_eff: float, v: float) -> float:
    """Duration of an elastic Hertz impact at approach speed v (m/s), s:
    t_c = 2.87 (m*² / (R* E*² v))^{1/5} (:data:`HERTZ_TC_FACTOR`; m* kg, R* m, E* Pa)."""
    return HERTZ_TC_FACTOR * detmath.pow(m_eff * m_eff / (r_eff * e_eff * e_eff * v), 0.2)


def rayleigh_time_step(r_min: float, rho: float, E: float, nu: float) -> float:
    """Rayleigh time of the smallest grain, s: π R_min √(ρ/G) / (0.1631 ν + 0.8766), G = E/(2(1 + ν))
    the shear modulus (Li, Xu & Thornton 2005, Powder Technol. 160:219; the usual Hertz DEM step bound)."""
    G_shear = E / (2.0 * (1.0 + nu))
    return math.pi * r_min * math.sqrt(rho / G_shear) / (0.1631 * nu + 0.8766)


def contact_parameters(contact, grain_materials=()) -> dict:
    """The DEM contact law's parameters per pair of grain materials, arrays of shape (M, M)
    (M = 1 + len(grain_materials); material 0 is the contact block itself):

    ``kn_c`` (N/m), ``kn_m`` (1/s²): k_n = kn_c + kn_m·m_eff; ``ks_c``, ``ks_m`` likewise;
    ``gn``, ``gt`` (1): c_n = gn √(m_eff k_n), c_t = gt √(m_eff k_s); ``mu`` (1).

    Hertz–Mindlin (``contact.model = "hertz_mindlin"``, one material): kn_c = (4/3) E* and ks_c = 8 G*
    (Pa, :func:`hertz_effective_moduli`; the kernel multiplies them by √(R* δ), dem.contact.hertz_stiffness),
    gn = :func:`hertz_normal_damping` (e_n): the Tsuji-type δ^{1/4} dashpot c_n = gn √(m* k_n) sized so
    that the contact, its force clamped at zero, restitutes e_n exactly (Tsuji's own −2 √(5/6) β √1.5
    assumes no clamp and restitutes more); gt = −2 √(5/6) β, β = :func:`tsuji_beta` (e_n), the
    LIGGGHTS tangential dashpot c_t = −2 √(5/6) β √(m* S_t), S_t = k_t.

    Stiffness form: kn_c = k_n, ks_c = k_s, gn = gt = 2β (kn_m = ks_m = 0). Visco-elastic form:
    :func:`viscoelastic_normal` and :func:`viscoelastic_tangential`; a contact between two
    materials uses the mean of their restitutions and the smaller friction coefficient (our
    rule: the seed gives none). A body contact uses the grain's own material (a, a) with the
    body's friction.
    """
    if contact.model == "hertz_mindlin":
        es, gs = hertz_effective_moduli(contact.youngs_modulus_Pa, contact.poisson_ratio)
        b = tsuji_beta(contact.restitution_normal)
        one = lambda v: np.full((1, 1), float(v))  # noqa: E731
        return dict(kn_c=one(4.0 / 3.0 * es), kn_m=one(0.0), ks_c=one(8.0 * gs), ks_m=one(0.0),
                    gn=one(hertz_normal_damping(float(contact.restitution_normal))), gt=one(-2.0 * math.sqrt(5.0 / 6.0) * b),
                    mu=one(contact.friction))
    mats = [(contact.restitution_normal, contact.restitution_tangential, contact.friction)]
    mats += [(gm.restitution_normal, gm.restitution_tangential, gm.friction) for gm in grain_materials]
    M = len(mats)
    out = {k: np.zeros((M, M)) for k in ("kn_c", "kn_m", "ks_c", "ks_m", "gn", "gt", "mu")}
    for a in range(M):
        for b in range(M):
            out["mu"][a, b] = min(mats[a][2], mats[b][2])
            if contact.form == "stiffness":
                out["kn_c"][a, b], out["ks_c"][a, b] = contact.kn_N_m, contact.ks_N_m
                out["gn"][a, b] = out["gt"][a, b] = 2.0 * contact.damping_ratio
                continue
            en = 0.5 * (mats[a][0] + mats[b][0])
            et = 0.5 * (mats[a][1] + mats[b][1])
            w2, beta = viscoelastic_normal(contact.contact_time_s, en)
            out["kn_m"][a, b], out["gn"][a, b] = w2, 2.0 * beta
            out["ks_m"][a, b], out["gt"][a, b] = viscoelastic_tangential(contact.contact_time_s, et)
    return out


def dem_time_step(material, contact, dt_safety: float, dt_explicit: float | None = None, grain_materials=()):
    """DEM time step and the constraint that set it.

    Stiffness form — candidates: the damped contact durations t_c of the smallest particle
    against the smallest particle (m_eff = m_min/2) and against a wall (m_eff = m_min),
    normal (k_n) and tangential with rotation (k_s acting on m_eff·2/7 for solid spheres);
    dt = dt_safety · min t_c. Visco-elastic form — every contact lasts t_c by construction
    (:func:`contact_parameters`): dt = dt_safety · t_c. The explicit step must also stay below
    :func:`dem_critical_dt` for the stiffest spring (visco-elastic: ω0 does not depend on the
    mass, the tangential spring on 2/7 m_eff oscillates at its own ω). Returns (dt, reason,
    bound) with ``bound`` the stability limit; raises ValueError if the configured dt exceeds it.
    Hertz–Mindlin: dt = dt_safety · the Rayleigh time of the smallest grain
    (:func:`rayleigh_time_step`), which is also the bound.
    """
    if contact.model == "hertz_mindlin":
        bound = rayleigh_time_step(0.5 * material.d_min_m, material.grain_density_kg_m3, contact.youngs_modulus_Pa,
                                   contact.poisson_ratio)
        if dt_explicit is not None:
            dt, reason = dt_explicit, "explicit numerics.dem.dt_s"
        else:
            dt = dt_safety * bound
            reason = (f"dt_safety {dt_safety:g} × Rayleigh time π R_min √(ρ/G)/(0.1631 ν + 0.8766) = {bound:.4g} s "
                      f"(Hertz–Mindlin, R_min = {0.5 * material.d_min_m:.4g} m)")
        if dt > bound:
            raise ValueError(f"DEM dt {dt:.4g} s exceeds the stability bound {bound:.4g} s (the Rayleigh time of the "
                             "smallest grain, Hertz–Mindlin)")
        return dt, reason, bound
    if contact.form == "visco-elastic":
        p = contact_parameters(contact, grain_materials)
        bound = math.inf
        for w2, g in zip(p["kn_m"].ravel(), p["gn"].ravel()):
            bound = min(bound, dem_critical_dt(w2, 1.0, 0.5 * g))
        for w2, g in zip(p["ks_m"].ravel(), p["gt"].ravel()):
            # tangential: k_s/m_t = ks_m·7/2 on m_t = 2/7 m_eff, damping ratio g/(2√(2/7))
            bound = min(bound, dem_critical_dt(w2 * 3.5, 1.0, 0.5 * g / math.sqrt(2.0 / 7.0)))
        if dt_explicit is not None:
            dt, reason = dt_explicit, "explicit numerics.dem.dt_s"
        else:
            dt = dt_safety * contact.contact_time_s
            reason = f"dt_safety {dt_safety:g} × contact.contact_time_s = {contact.contact_time_s:.4g} s"
        if dt > bound:
            raise ValueError(f"DEM dt {dt:.4g} s exceeds the stability bound {bound:.4g} s "
                             f"(2/ω0·(√(1+β²)−β) of the stiffest contact spring)")
        return dt, reason, bound
    m_min, _ = particle_mass_range(material.d_min_m, material.d_max_m, material.grain_density_kg_m3)
    beta = contact.damping_ratio
    cands = {
        "particle-particle normal": (contact.kn_N_m, m_min / 2.0),
        "particle-wall normal": (contact.kn_N_m, m_min),
        "particle-particle tangential": (contact.ks_N_m, m_min / 2.0 * 2.0 / 7.0),
    }
    tcs = {name: contact_duration(k, m, beta) for name, (k, m) in cands.items()}
    which = min(tcs, key=tcs.get)
    bound = min(dem_critical_dt(k, m, beta) for k, m in cands.values())
    if dt_explicit is not None:
        dt, reason = dt_explicit, "explicit numerics.dem.dt_s"
    else:
        dt = dt_safety * tcs[which]
        reason = f"dt_safety {dt_safety:g} × t_c({which}) = {tcs[which]:.4g} s"
    if dt > bound:
        raise ValueError(f"DEM dt {dt:.4g} s exceeds the stability bound {bound:.4g} s "
                         f"(2/ω0·(√(1+β²)−β) for the smallest mass)")
    return dt, reason, bound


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


# ------------------------------------------------------------------ memory
# What a run holds in memory, estimated from the case before anything is allocated (granbench
# show prints it; the runner refuses a target above its limit). Figures:
#  * DEM, per grain: the loop state of dem.system.System (System.nbytes(); benchmarks/README.md,
#    dem-bed N = 5 000–80 000: 694–705 B/grain = particle arrays 177 B + CSR offsets 16 B + one
#    tangential spring per wall 24 B × 5 walls + Verlet pairs 4.4/grain × 88 B), with this case's
#    wall count, the solver's own per-grain arrays (true mass, volume, id: 24 B) and the pair list
#    twice (a rebuild holds the old and the new one); pairs scale with the skin as ((1 + f)/1.2)³
#    about the measured f = skin_fraction = 0.2. RSS growth measured there: 0.78 kB/grain.
#  * MPM, per material point: the packed point array of mpm.sim.MpmSim (2d + 2d² + 4 floats),
#    held three times (Taichi array, the host copy of export_state and its columns), the slab
#    index (2 int32) and the point ids (int64); per grid node 1 + 2d floats; nodes per axis
#    ceil(extent/dx) + 7 (pad 3 each side), extent as in mpm/solver.py (_geometry).
#  * snapshots: reading a result back (cases.results.read_result, the reports) loads every
#    snapshot: (end_time / snapshot_interval + 1) × points × the row of cases.results.SNAPSHOT_FIELDS
#    the solver writes (DEM 104 B: position, velocity, ω, mass, volume, radius, id; MPM 144 B:
#    position, velocity, stress 3×3, mass, volume, id), and the time series likewise.
#  * a process base of 0.25 GB (interpreter, numpy, numba/Taichi runtime: dem-bed peak RSS
#    163 MiB at N = 5 000; an MPM worker 128 MiB before its first step).
PROCESS_BASE_BYTES = 0.25e9
DEM_GRAIN_BYTES = 185 + 16 + 24          # particle arrays (material index included) + CSR offsets + solver arrays
DEM_WALL_SPRING_BYTES = 24               # per grain and wall
DEM_PAIRS_PER_GRAIN = 4.4                # at skin_fraction 0.2 (dem-bed)
DEM_PAIR_BYTES = 88
DEM_SNAPSHOT_BYTES = 104
MPM_SNAPSHOT_BYTES = 144
TIMESERIES_ROW_FLOATS = 48               # scalars + per-wall force vectors and components


def output_counts(end_time: float, timeseries_interval: float, snapshot_interval: float) -> tuple[int, int]:
    """(time-series rows, snapshots) of a run: one at t = 0 and one per (started) interval."""
    return (math.ceil(end_time / timeseries_interval - 1e-9) + 1,
            math.ceil(end_time / snapshot_interval - 1e-9) + 1)


def _outputs_bytes(case, points: int, snapshot_row: int) -> tuple[float, float]:
    rows, snaps = output_counts(case.run.end_time_s, case.output.timeseries_interval_s,
                                case.output.snapshot_interval_s)
    return float(snaps) * points * snapshot_row, float(rows) * 8 * (TIMESERIES_ROW_FLOATS
                                                                    + case.output.wall_pressure_bins)


def dem_grain_count(case) -> int:
    """Grains of the DEM sample: the sample mass ρs (1 − n) V over the mean grain mass
    ρs π ⟨d³⟩ / 6 of the size distribution (what dem.packing.draw_diameters draws to), or the
    single sphere (and its fixed target) of ``preparation.dem = single_sphere``."""
    if case.preparation.dem == "single_sphere":
        return 2
    if not case.geometry.is_chute:
        return bodies.sample_count(case)   # counted, not built
    m = case.material
    return estimated_particle_count(case.geometry.sample_volume_m3, m.porosity, m.d_min_m, m.d_max_m,
                                    m.size_distribution)


def dem_memory_estimate(case) -> dict:
    """Bytes a DEM run of ``case`` holds: {"total", "grains", "state", "pairs", "snapshots",
    "timeseries", "base"} (counts for "grains"); figures above."""
    n = dem_grain_count(case)
    if case.geometry.is_chute:
        walls = 5 + (1 if case.geometry.retaining_wall else 0)   # base, 2 lateral, gate, back (+ retaining)
    else:
        walls = len(bodies.primitives(case))
    f = case.numerics.dem.skin_fraction
    pairs = DEM_PAIRS_PER_GRAIN * ((1.0 + f) / 1.2) ** 3
    roll = case.contact.rolling_model
    # rolling resistance: a rolling couple per pair (24 B), type C also a rolling spring per pair and per
    # grain and wall (24 B each: dem.system)
    spring = 2 if roll == "elastic_plastic" else 1
    state = float(n) * (DEM_GRAIN_BYTES + spring * DEM_WALL_SPRING_BYTES * walls)
    pair_bytes = 2.0 * n * pairs * (DEM_PAIR_BYTES + {"none": 0, "constant_torque": 24}.get(roll, 48))
    snaps, ts = _outputs_bytes(case, n, DEM_SNAPSHOT_BYTES)
    total = PROCESS_BASE_BYTES + state + pair_bytes + snaps + ts
    return {"total": total, "grains": n, "state": state, "pairs": pair_bytes, "snapshots": snaps,
            "timeseries": ts, "base": PROCESS_BASE_BYTES}


def mpm_point_and_node_counts(case) -> tuple[int, int]:
    """(material points, grid nodes) of the MPM model: the sample box filled with
    ``particles_per_cell`` points per cell per direction (mpm.sim.fill_box), and the grid over
    the chute up to twice the sample or wall height, padded by 3 cells (mpm/solver.py)."""
    g, n = case.geometry, case.numerics.mpm
    dx, dim = n.cell_size_m, n.dim
    h = dx / n.particles_per_cell
    if not g.is_chute:
        # the DEM sample's mass as a bulk bed (volume N π d³/6 / (1 − n)) over the model thickness (a
        # cylinder's length, 2-D) or in 3-D; the grid spans the domain box (x, z; and y in 3-D), padded
        m = case.material
        bulk = dem_grain_count(case) * math.pi * m.d50_m ** 3 / 6.0 / (1.0 - m.porosity)
        lo, hi = g.domain_lo_m, g.domain_hi_m
        if dim == 2:
            thick = n.slice_width_m or next((b.length_m for b in case.bodies if b.kind == "cylinder"), hi[1] - lo[1])
            points = max(int(round(bulk / thick / h ** 2)), 1)
            extents = [hi[0] - lo[0], hi[2] - lo[2]]
        else:
            points = max(int(round(bulk / h ** 3)), 1)
            extents = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
        nodes = 1
        for e in extents:
            nodes *= math.ceil(e / dx) + 2 * 3 + 1
        return points, nodes
    width = n.slice_width_m or g.chute_width_m
    sides = [g.gate_x_m, g.sample_height_m] + ([width] if dim == 3 else [])
    points = 1
    for side in sides:
        points *= max(int(round(side / h)), 1)
    z_top = 2.0 * max(g.sample_height_m, g.wall_height_m or 0.0)
    extents = [g.chute_length_m + dx, z_top + dx] + ([width + 2.0 * dx] if dim == 3 else [])
    nodes = 1
    for e in extents:
        nodes *= math.ceil(e / dx) + 2 * 3 + 1
    return points, nodes


def mpm_memory_estimate(case) -> dict:
    """Bytes an MPM run of ``case`` holds: {"total", "points", "nodes", "state", "grid",
    "snapshots", "timeseries", "base"} (counts for "points" and "nodes"); figures above."""
    n = case.numerics.mpm
    dim = n.dim
    fb = 8 if n.precision == "f64" else 4
    points, nodes = mpm_point_and_node_counts(case)
    state = float(points) * (3 * (2 * dim + 2 * dim * dim + 4) * fb + 2 * 4 + 8)
    grid = float(nodes) * (1 + 2 * dim) * fb
    snaps, ts = _outputs_bytes(case, points, MPM_SNAPSHOT_BYTES)
    total = PROCESS_BASE_BYTES + state + grid + snaps + ts
    return {"total": total, "points": points, "nodes": nodes, "state": state, "grid": grid,
            "snapshots": snaps, "timeseries": ts, "base": PROCESS_BASE_BYTES}


def memory_estimate(case, solver: str) -> dict:
    """The memory estimate of a run of ``case`` by ``solver``: its descriptor's ``memory``
    (:func:`dem_memory_estimate`, :func:`mpm_memory_estimate`); a solver without one: the process
    base alone."""
    from . import solvers
    d = solvers.descriptor(solver)
    if d.memory is None:
        return {"total": PROCESS_BASE_BYTES, "snapshots": 0.0, "timeseries": 0.0, "base": PROCESS_BASE_BYTES,
                "state": 0.0, "unknown": True}
    return d.memory(case)


def describe_memory(est: dict) -> str:
    """One line: total and its parts, e.g. "1.2 GB (1 064 grains: state 0.3 GB, …)"."""
    gb = lambda b: f"{b / 1e9:.3g} GB"  # noqa: E731
    if est.get("unknown"):
        return f"{gb(est['total'])} (the process alone: the solver gives no estimate)"
    if "grains" in est:
        head = f"{est['grains']:,} grains: state {gb(est['state'])}, pairs {gb(est['pairs'])}"
    else:
        head = f"{est['points']:,} points, {est['nodes']:,} grid nodes: points {gb(est['state'])}, grid {gb(est['grid'])}"
    return (f"{gb(est['total'])} ({head}, snapshots {gb(est['snapshots'])}, time series {gb(est['timeseries'])}, "
            f"process {gb(est['base'])})")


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

