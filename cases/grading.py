"""Grain-size distributions of a case (``material.size_distribution``): drawing diameters.

Shared by the DEM sample preparation (dem.packing.draw_diameters) and the lattice samples of
bodies cases (cases.bodies.sample), so both draw the same sizes from the same variates.
"""

from __future__ import annotations

import numpy as np


def diameters_from_uniform(u, d_min: float, d_max: float, distribution: str):
    """Grain diameters (m) from uniform variates u ∈ [0, 1) by the inverse CDF of the case's size
    distribution: ``uniform_number`` d = d_min + (d_max − d_min) u; ``uniform_volume`` (number
    density ∝ d⁻³, equal volume per size class) d = (a − u (a − b))^(−1/2), a = d_min⁻², b = d_max⁻².
    Products, quotients and square roots only (exact IEEE operations: the same bits on every
    machine, cases.detmath), never ``**`` on arrays. ``u`` a float or an array; same shape back."""
    u = np.asarray(u, float)
    if distribution == "uniform_number":
        return d_min + (d_max - d_min) * u
    if distribution == "uniform_volume":
        a, b = 1.0 / (d_min * d_min), 1.0 / (d_max * d_max)
        return 1.0 / np.sqrt(a - u * (a - b))
    raise ValueError(f"unknown size distribution {distribution!r}")
