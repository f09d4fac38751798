"""Design formulas for the normal force of a granular flow on a rigid wall,
per unit width (N/m; the report shows kN/m).

- hydrostatic:   F_s = ½ · k · ρ · g · h² · cos θ
- hydrodynamic:  F_d = α · ρ · v² · h
- combined:      F = F_s + F_d

ρ is the flow's bulk density, h the flow depth normal to the base and v the
mean flow speed just before impact (both from :mod:`compare.kinematics`), θ
the chute inclination.

Coefficients (parameters with defaults; the band is what the report shades):

- ``k`` (earth-pressure coefficient of the hydrostatic term), default 1.0:
  the hydrostatic, fluid-like value used with the combined formula in debris-
  flow practice (e.g. Armanini 1997). Jáky's K0 = 1 − sin φ or Rankine's Ka
  (cases.derived) can be passed instead.
- ``alpha`` (dynamic pressure coefficient), default 1.0 — momentum flux of a
  flow stopped by the wall (Armanini 1997); the commonly used range for
  design, ``ALPHA_BAND`` = (1.0, 2.5), runs up to α = 2.5 (the value adopted
  for rigid barriers in Hong Kong practice, Kwan 2012, GEO Report 270; Hungr et
  al. 1984 used 1.5).

These citations are given from the literature as commonly quoted; the project
holds none of those texts (shared/ holds only the founding paper), so treat
them as pointers, not checked quotations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from granbench.cases.derived import G

K_DEFAULT = 1.0
ALPHA_DEFAULT = 1.0
ALPHA_BAND = (1.0, 2.5)
SOURCES = {
    "k": "k = 1: hydrostatic (fluid-like) earth pressure, e.g. Armanini (1997); K0 or Ka may be passed instead",
    "alpha": "α = 1: momentum flux (Armanini 1997); band 1 – 2.5: Hungr et al. (1984) 1.5, Kwan (2012, GEO Report 270) 2.5",
}


def hydrostatic(h: float, rho: float, theta_rad: float, k: float = K_DEFAULT, g: float = G) -> float:
    """F_s = ½ k ρ g h² cos θ, N/m."""
    return 0.5 * k * rho * g * h * h * math.cos(theta_rad)


def hydrodynamic(v: float, h: float, rho: float, alpha: float = ALPHA_DEFAULT) -> float:
    """F_d = α ρ v² h, N/m."""
    return alpha * rho * v * v * h


def combined(h: float, v: float, rho: float, theta_rad: float, k: float = K_DEFAULT,
             alpha: float = ALPHA_DEFAULT, g: float = G) -> float:
    """F = ½ k ρ g h² cos θ + α ρ v² h, N/m."""
    return hydrostatic(h, rho, theta_rad, k, g) + hydrodynamic(v, h, rho, alpha)


@dataclass(frozen=True)
class DesignEstimate:
    """Formula values in kN/m for one impact state, with the inputs and coefficients."""

    h_m: float
    v_m_s: float
    rho_kg_m3: float
    theta_rad: float
    k: float
    alpha: float
    alpha_band: tuple
    hydrostatic_kN_m: float
    hydrodynamic_kN_m: float
    combined_kN_m: float
    band_kN_m: tuple        # combined force at alpha_band[0] and alpha_band[1]

    def as_dict(self) -> dict:
        return {"formula_h_m": self.h_m, "formula_v_m_s": self.v_m_s, "formula_rho_kg_m3": self.rho_kg_m3,
                "formula_k": self.k, "formula_alpha": self.alpha,
                "hydrostatic_kN_m": self.hydrostatic_kN_m, "hydrodynamic_kN_m": self.hydrodynamic_kN_m,
                "combined_kN_m": self.combined_kN_m, "combined_band_lo_kN_m": self.band_kN_m[0],
                "combined_band_hi_kN_m": self.band_kN_m[1]}


def estimate(h: float, v: float, rho: float, theta_rad: float, k: float = K_DEFAULT,
             alpha: float = ALPHA_DEFAULT, alpha_band: tuple = ALPHA_BAND) -> DesignEstimate:
    """The formulas' values (kN/m) for flow depth h (m), speed v (m/s), bulk density
    rho (kg/m³) and chute inclination ``theta_rad`` (rad: ``case.geometry.inclination_rad``)."""
    fs = hydrostatic(h, rho, theta_rad, k) / 1e3
    fd = hydrodynamic(v, h, rho, alpha) / 1e3
    band = tuple(combined(h, v, rho, theta_rad, k, a) / 1e3 for a in alpha_band)
    return DesignEstimate(h, v, rho, theta_rad, k, alpha, tuple(alpha_band), fs, fd, fs + fd, band)
