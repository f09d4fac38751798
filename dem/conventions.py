"""The contact convention of a DEM result: the law (linear spring-dashpot, its visco-elastic form
or Hertz–Mindlin) and the rolling resistance, in the words written into the result file's
attributes (dem.solver: ``dem_contact_convention``).
"""

from __future__ import annotations

CONTACT_CONVENTION = ("linear spring-dashpot, normal force clamped at zero (contact ends when it returns to "
                      "zero; e = cases.derived.restitution_clamped(beta)); tangential incremental spring with "
                      "history rotated into the tangent plane, dashpot, Coulomb cap (spring rescaled to the cap); "
                      "walls: same law with m_eff = m; no rolling resistance")
CONTACT_CONVENTION_VE = ("linear spring-dashpot, visco-elastic form: per contact k_n = m_eff w0^2 and c_n = "
                         "2 beta sqrt(m_eff k_n) with (w0, beta) such that the contact lasts t_c and restitutes e_n "
                         "with the normal force clamped at zero (cases.derived.viscoelastic_normal); tangential "
                         "k_s, c_s of YADE's ViscElMat (2/7 m_eff, half-period t_c, restitution e_t); m_eff = m1 m2/"
                         "(m1+m2), = m against a body or a fixed grain; tangential spring with history rotated "
                         "into the tangent plane, Coulomb cap (spring rescaled to the cap); no rolling resistance")

CONTACT_CONVENTION_HM = ("Hertz-Mindlin no-slip: F_n = 4/3 E* sqrt(R*) delta^1.5 + c_n vn, normal force clamped at "
                         "zero, k_t = 8 G* sqrt(R* delta), Tsuji-type delta^(1/4) dashpots: c_n = g sqrt(m* k_n) (k_n the "
                         "secant stiffness) with g sized so that the clamped contact restitutes e_n "
                         "(cases.derived.hertz_normal_damping), c_t = -2 sqrt(5/6) beta sqrt(S_t m*) with "
                         "beta = ln e_n/sqrt(ln^2 e_n + pi^2), S_t = k_t; E* = E/(2(1-nu^2)), "
                         "G* = E/(4(2-nu)(1+nu)) between grains, twice these against a rigid wall; tangential "
                         "incremental spring with history rotated into the tangent plane, Coulomb cap (spring rescaled "
                         "to the cap); no rolling resistance")


def contact_convention(contact):
    """The contact convention written into the result file: the law, then the rolling resistance."""
    base = {"hertz_mindlin": CONTACT_CONVENTION_HM, "visco-elastic": CONTACT_CONVENTION_VE}.get(
        contact.form, CONTACT_CONVENTION)
    if contact.rolling_model == "none":
        return base
    base = base.replace("; no rolling resistance", "")
    mu = f"mu_r = {contact.rolling_friction:g}"
    if contact.rolling_model == "constant_torque":
        roll = (f"rolling resistance type A (Ai et al. 2011), {mu}: M = -min(mu_r R* F_n, I_A |w_r|/dt) w_r/|w_r| on "
                "the rolling part w_r of w_i - w_j (twist free), I_A = (1/I_i + 1/I_j)^-1")
    else:
        roll = (f"rolling resistance type C (Ai et al. 2011), {mu}, eta_r = {contact.rolling_damping:g}: spring "
                "k_r = k_t R*^2 on the rolling part of w_i - w_j (twist free), |M_k| <= mu_r R* F_n, dashpot "
                "2 eta_r sqrt(I_r k_r) below the limit, I_r = (1/(I_i + m_i r_i^2) + 1/(I_j + m_j r_j^2))^-1")
    return f"{base}; {roll}; R* = r_i r_j/(r_i + r_j), = r against a wall"
