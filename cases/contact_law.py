"""The DEM contact law's formulas, SI units throughout: the linear spring-dashpot (durations,
restitution, damping ratio, the stability bound, the visco-elastic form), Hertz–Mindlin (effective
moduli, the Tsuji and clamped dashpots, contact duration, Rayleigh time), the contact parameters per
pair of grain materials and the DEM time step. Pure functions of case values; re-exported by
:mod:`cases.derived`.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import detmath
from .mechanics import particle_mass_range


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
